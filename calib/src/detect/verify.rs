//! The plate between the holes: a placed grid is accepted only when the points half-way between
//! neighbouring holes look like the plate, as the centres of the lattice's squares do.
//!
//! Why: the plate between the holes of a circle grid is itself a lattice of bright spots (dark
//! spots with the other polarity) in the same layout, offset by half a cell. When the holes fail
//! in their own polarity, the other polarity's candidates on the plate can be ordered into a
//! perfect-looking grid — every hole then lies half a step off. What tells them apart: between two
//! neighbouring real holes lies plate (contrast like a square's centre), between two neighbouring
//! plate spots lies plate too (no contrast), while the square's centre is a real hole.

use nalgebra::Point2;
use sensors::{Board, Image};

use super::blobs::Polarity;
use super::grid::board_lattice;
use super::normalise::box3;

/// The median contrast half-way between neighbouring holes must be at least this fraction of the
/// median contrast at the centres of the lattice's squares.
pub const MIN_MIDPOINT_CONTRAST: f64 = 0.4;

/// Bilinear sample of `img` at `p` (pixel centres at integers); `None` outside.
fn sample(img: &Image<f32>, p: Point2<f64>) -> Option<f64> {
    let (w, h) = (img.width as usize, img.height as usize);
    if !(p.x >= 0.0 && p.y >= 0.0 && p.x <= (w - 1) as f64 && p.y <= (h - 1) as f64) {
        return None;
    }
    let (u, v) = (p.x.floor() as usize, p.y.floor() as usize);
    let (u1, v1) = ((u + 1).min(w - 1), (v + 1).min(h - 1));
    let (fx, fy) = (p.x - u as f64, p.y - v as f64);
    let at = |a: usize, b: usize| img.data[b * w + a] as f64;
    Some((1.0 - fy) * ((1.0 - fx) * at(u, v) + fx * at(u1, v)) + fy * ((1.0 - fx) * at(u, v1) + fx * at(u1, v1)))
}

fn median(mut x: Vec<f64>) -> Option<f64> {
    x.sort_by(f64::total_cmp);
    x.get(x.len() / 2).copied()
}

/// Checks that the plate, not a hole, lies between neighbouring holes of a detected grid
/// (`centres` in OpenCV order, pixels): `Err` with the reason otherwise.
pub fn check_plate_between(img: &Image<f32>, centres: &[Point2<f64>], board: &Board, polarity: Polarity) -> Result<(), String> {
    let smooth = box3(img);
    let sign = if polarity == Polarity::DarkOnBright { 1.0 } else { -1.0 };
    let lattice = board_lattice(board);
    let cell: std::collections::HashMap<(i32, i32), usize> = lattice.iter().copied().zip(0..centres.len()).collect();
    let level = |k: usize| sample(&smooth, centres[k]);
    // Signed contrast of a point against the mean of the holes around it: > 0 when it looks like plate.
    let contrast = |p: Point2<f64>, holes: &[usize]| -> Option<f64> {
        let mut s = 0.0;
        for &k in holes {
            s += level(k)?;
        }
        Some(sign * (sample(&smooth, p)? - s / holes.len() as f64))
    };
    let (mut mid, mut square) = (Vec::new(), Vec::new());
    for (&(m, n), &a) in &cell {
        for to in [(m + 1, n), (m, n + 1)] {
            if let Some(&b) = cell.get(&to) {
                mid.extend(contrast(Point2::from((centres[a].coords + centres[b].coords) / 2.0), &[a, b]));
            }
        }
        if let (Some(&b), Some(&c), Some(&d)) = (cell.get(&(m + 1, n)), cell.get(&(m, n + 1)), cell.get(&(m + 1, n + 1))) {
            let centre = Point2::from((centres[a].coords + centres[b].coords + centres[c].coords + centres[d].coords) / 4.0);
            square.extend(contrast(centre, &[a, b, c, d]));
        }
    }
    let (Some(mid), Some(square)) = (median(mid), median(square)) else { return Ok(()) };
    if square > 0.0 && mid >= MIN_MIDPOINT_CONTRAST * square {
        Ok(())
    } else {
        Err(format!(
            "the grid's holes are not separated by plate (contrast half-way between neighbours {mid:.3}, at the squares' centres \
             {square:.3}): it is the plate between the real holes, seen with the other polarity"
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A bright plate with dark discs at `holes` (pixels) of radius `r`.
    fn plate(w: u32, h: u32, holes: &[Point2<f64>], r: f64) -> Image<f32> {
        let mut img = Image::filled(w, h, 10.0f32);
        for v in 0..h as usize {
            for u in 0..w as usize {
                let p = Point2::new(u as f64, v as f64);
                let inside = holes.iter().any(|c| (p - c).norm() < r);
                img.data[v * w as usize + u] = if inside { 20.0 } else { 200.0 };
            }
        }
        img
    }

    #[test]
    fn the_plate_between_the_holes_is_not_taken_for_the_grid() {
        let board = Board::default();
        let s = 12.0;
        let at = |dx: f64| -> Vec<Point2<f64>> {
            board
                .object_points()
                .iter()
                .map(|p| Point2::new(30.0 + dx + p.x / board.spacing_m * s, 30.0 + p.y / board.spacing_m * s))
                .collect()
        };
        let holes = at(0.0);
        let img = plate(200, 180, &holes, 3.5);
        assert!(check_plate_between(&img, &holes, &board, Polarity::DarkOnBright).is_ok());
        // The plate spots one spacing to the right, taken as bright holes on a dark plate.
        let e = check_plate_between(&img, &at(s), &board, Polarity::BrightOnDark).unwrap_err();
        assert!(e.contains("not separated by plate"), "{e}");
    }
}
