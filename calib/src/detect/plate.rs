//! The hole-free plate under a hole, for its depth: linear interpolation across the hole along
//! the board's axes.
//!
//! Why: the grey closing estimates the plate under a hole from the brightest level every window
//! around it reaches. Next to the plate's blurred edge that level is the ramp's, lower than the
//! plate under the hole's edge-side half, so the hole looks shallower there and its centroid
//! moves away from the edge (0.5-0.9 px on 160x120 thermal views, where the edge is a few pixels
//! from the outer holes). The plate's edges run along the board's X and Y axes, and a blurred
//! straight edge is constant along itself: interpolating the image across the hole along the
//! axis parallel to the edge gives the plate under the hole, ramp included. Across the edge the
//! chord of the concave ramp lies below it, so of the two axes the higher estimate is taken
//! (on the open plate both give the plate's own level).

use nalgebra::{Matrix2, Point2, Vector2};
use sensors::{Board, Image, Pattern};

/// Unit image directions of the board's X and Y axes at each hole (OpenCV order), from the
/// neighbouring holes along each axis (`centres` in OpenCV order, pixels); `None` where a
/// direction cannot be formed.
pub fn board_axes_at(board: &Board, centres: &[Point2<f64>]) -> Vec<Option<[Vector2<f64>; 2]>> {
    let [per_row, rows] = board.pattern_size;
    let (per_row, rows) = (per_row as usize, rows as usize);
    // Holes aligned along board Y: the next row for a symmetric grid, two rows on for an asymmetric one.
    let dy = match board.pattern {
        Pattern::SymmetricCircles => 1,
        Pattern::AsymmetricCircles => 2,
    };
    let at = |i: usize, j: usize| centres.get(i * per_row + j).copied();
    let along = |a: Option<Point2<f64>>, here: Point2<f64>, b: Option<Point2<f64>>| -> Option<Vector2<f64>> {
        let d = match (a, b) {
            (Some(a), Some(b)) => b - a,
            (None, Some(b)) => b - here,
            (Some(a), None) => here - a,
            (None, None) => return None,
        };
        (d.norm() > 1e-9).then(|| d.normalize())
    };
    (0..rows)
        .flat_map(|i| (0..per_row).map(move |j| (i, j)))
        .map(|(i, j)| {
            let here = at(i, j)?;
            let x = along(j.checked_sub(1).and_then(|j| at(i, j)), here, (j + 1 < per_row).then(|| at(i, j + 1)).flatten())?;
            let y = along(i.checked_sub(dy).and_then(|i| at(i, j)), here, (i + dy < rows).then(|| at(i + dy, j)).flatten())?;
            Some([x, y])
        })
        .take(centres.len())
        .collect()
}

/// Bilinear sample of `img` at `p` (pixel centres at integers); `None` outside the image.
pub fn sample(img: &Image<f32>, p: Point2<f64>) -> Option<f64> {
    let (w, h) = (img.width as usize, img.height as usize);
    if w == 0 || h == 0 || !(p.x >= 0.0 && p.y >= 0.0 && p.x <= (w - 1) as f64 && p.y <= (h - 1) as f64) {
        return None;
    }
    // Truncation is the floor here (both are >= 0), without a call to libm's floor.
    let (u, v) = (p.x as usize, p.y as usize);
    let (u1, v1) = ((u + 1).min(w - 1), (v + 1).min(h - 1));
    let (fx, fy) = (p.x - u as f64, p.y - v as f64);
    let px = |a: usize, b: usize| img.data[b * w + a] as f64;
    Some((1.0 - fy) * ((1.0 - fx) * px(u, v) + fx * px(u1, v)) + fy * ((1.0 - fx) * px(u, v1) + fx * px(u1, v1)))
}

/// A hole's footprint and the board's axes there, for [`plate_under`].
#[derive(Debug, Clone, Copy)]
pub struct Footprint {
    /// Hole centre, pixels.
    pub centre: Vector2<f64>,
    /// Inverse of the hole's shape matrix (4 x covariance), so `dᵀ inv d = 1` on its rim.
    pub inv_shape: Matrix2<f64>,
    /// The footprint's boundary in units of the rim (`dᵀ inv d = rho²`), outside the blurred hole.
    pub rho: f64,
    /// Unit image directions of the board's X and Y axes.
    pub axes: [Vector2<f64>; 2],
}

/// The plate level under pixel `p` (inside the footprint) of the smoothed image: the image
/// interpolated linearly between the two points where the line through `p` along each board axis
/// leaves the footprint, the higher of the two axes (`dark` holes; the lower for bright ones).
/// `None` when no axis has both points inside the image.
pub fn plate_under(smooth: &Image<f32>, f: &Footprint, p: Point2<f64>, dark: bool) -> Option<f64> {
    let d = p.coords - f.centre;
    let mut best: Option<f64> = None;
    for e in f.axes {
        // (d + t e)ᵀ inv (d + t e) = rho²
        let a = (e.transpose() * f.inv_shape * e)[0];
        let b = (d.transpose() * f.inv_shape * e)[0];
        let c = (d.transpose() * f.inv_shape * d)[0] - f.rho * f.rho;
        let disc = b * b - a * c;
        if !(a > 0.0 && disc > 0.0) {
            continue;
        }
        let (t1, t2) = ((-b - disc.sqrt()) / a, (-b + disc.sqrt()) / a);
        let (Some(i1), Some(i2)) = (sample(smooth, p + t1 * e), sample(smooth, p + t2 * e)) else { continue };
        let level = if t2 - t1 > 1e-9 { (t2 * i1 - t1 * i2) / (t2 - t1) } else { 0.5 * (i1 + i2) };
        best = Some(match best {
            None => level,
            Some(b) if dark => b.max(level),
            Some(b) => b.min(level),
        });
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plate_next_to_a_blurred_edge_is_interpolated_along_it() {
        // A plate whose edge runs along x at y = 0 with a ramp 200 * (1 - exp(-y / 2)), no hole.
        let (w, h) = (30u32, 30u32);
        let mut img = Image::filled(w, h, 0.0f32);
        for v in 0..h as usize {
            for u in 0..w as usize {
                img.data[v * w as usize + u] = (200.0 * (1.0 - (-(v as f64) / 2.0).exp())) as f32;
            }
        }
        let f = Footprint {
            centre: Vector2::new(15.0, 5.0),
            inv_shape: Matrix2::identity() / 4.0,
            rho: 1.5,
            axes: [Vector2::new(1.0, 0.0), Vector2::new(0.0, 1.0)],
        };
        for v in [3.0, 4.0, 5.0, 6.0, 7.0] {
            let p = Point2::new(15.5, v);
            let got = plate_under(&img, &f, p, true).expect("inside");
            let want = sample(&img, p).expect("inside");
            assert!((got - want).abs() < 1e-3, "y {v}: plate {got} vs {want}");
        }
    }

    #[test]
    fn axes_follow_rows_and_columns() {
        let board = Board::default();
        let centres: Vec<Point2<f64>> = board.object_points().iter().map(|p| Point2::new(10.0 + 400.0 * p.y, 20.0 + 400.0 * p.x)).collect();
        let axes = board_axes_at(&board, &centres);
        assert_eq!(axes.len(), board.len());
        for a in axes {
            let [x, y] = a.expect("axes");
            assert!((x - Vector2::new(0.0, 1.0)).norm() < 1e-9 && (y - Vector2::new(1.0, 0.0)).norm() < 1e-9, "{x} {y}");
        }
    }
}
