//! Hole centre from the rim's gradients: a least-squares ellipse fitted as a dual conic to the
//! tangent lines that every rim pixel's image gradient defines (Ouellet and Hébert, "Precise
//! ellipse estimation without contour point extraction", 2009).
//!
//! A pixel with gradient `g` at `p` defines the line through `p` normal to `g`; on a blurred
//! ellipse's rim these lines are tangent to the ellipse's iso-contours, all of which share the
//! ellipse's centre. The dual conic `C*` (tangent lines `l` satisfy `lᵀ C* l = 0`) is linear in
//! its five free entries, so the fit is one 5x5 least-squares solve weighted by `|g|²`; the
//! ellipse's centre is `C*`'s third column over its corner entry. Only the pixels in a band around
//! the rim whose gradient points along the ellipse's normal count, so neighbouring holes and the
//! plate's edge do not pull the centre.

use nalgebra::{Matrix2, Matrix5, Point2, Vector2, Vector5};
use sensors::Image;

use super::ellipse::moment_ellipse;

/// Half-width of the band around the rim where gradients are used, pixels (the optics' blur
/// spreads an edge over about two sigmas each side).
const BAND_PX: f64 = 2.5;

/// Smallest |cos| between a pixel's gradient and the ellipse's normal there for it to count.
const MIN_NORMAL_ALIGNMENT: f64 = 0.7;

/// Fewest gradient pixels a fit needs.
const MIN_PIXELS: usize = 12;

/// The centre (pixels) of the ellipse fitted to the gradients of `img` around a hole whose
/// centroid is `centre` and whose weighted-pixel covariance is `cov` (px²; a filled ellipse of
/// semi-axes a, b has eigenvalues a²/4, b²/4), using pixels within `max_reach_px` of `centre`.
/// `None` when the hole's band leaves the image, too few pixels have a rim-like gradient, the
/// system is singular, or the fitted centre lies further than `max_shift_px` from `centre`.
pub fn ellipse_centre(
    img: &Image<f32>,
    centre: Point2<f64>,
    cov: &Matrix2<f64>,
    max_reach_px: f64,
    neighbours: &[Point2<f64>],
    max_shift_px: f64,
) -> Option<Point2<f64>> {
    let (w, h) = (img.width as i64, img.height as i64);
    let (inv, a_max, a_min) = moment_ellipse(cov)?;
    let rho_out = 1.0 + BAND_PX / a_min;
    let rho_in = (1.0 - BAND_PX / a_min).max(0.0);
    let reach = if neighbours.is_empty() { (rho_out * a_max).min(max_reach_px) } else { rho_out * a_max };
    let r = reach.ceil() as i64 + 1;
    let (cu, cv) = (centre.x.round() as i64, centre.y.round() as i64);
    if cu - r < 1 || cv - r < 1 || cu + r > w - 2 || cv + r > h - 2 {
        return None;
    }
    let at = |u: i64, v: i64| img.data[(v * w + u) as usize] as f64;
    let (mut m, mut b) = (Matrix5::<f64>::zeros(), Vector5::<f64>::zeros());
    let mut n = 0usize;
    for v in cv - r..=cv + r {
        for u in cu - r..=cu + r {
            let d = Vector2::new(u as f64, v as f64) - centre.coords;
            let rho = (d.transpose() * inv * d)[0].sqrt();
            let inside = if neighbours.is_empty() {
                d.norm() <= max_reach_px
            } else {
                neighbours.iter().all(|q| {
                    let n = q.coords - centre.coords;
                    d.dot(&n).abs() <= 0.5 * n.norm_squared()
                })
            };
            if rho < rho_in || rho > rho_out || !inside {
                continue;
            }
            // Sobel gradient (central difference smoothed across it).
            let gx =
                (at(u + 1, v - 1) + 2.0 * at(u + 1, v) + at(u + 1, v + 1) - at(u - 1, v - 1) - 2.0 * at(u - 1, v) - at(u - 1, v + 1)) / 8.0;
            let gy =
                (at(u - 1, v + 1) + 2.0 * at(u, v + 1) + at(u + 1, v + 1) - at(u - 1, v - 1) - 2.0 * at(u, v - 1) - at(u + 1, v - 1)) / 8.0;
            let g = Vector2::new(gx, gy);
            let g2 = g.norm_squared();
            let normal = inv * d;
            if g2 <= 0.0 || normal.norm() <= 0.0 {
                continue;
            }
            if g.dot(&normal).abs() < MIN_NORMAL_ALIGNMENT * g2.sqrt() * normal.norm() {
                continue;
            }
            // The tangent line (a, b, c) through d normal to g, |(a, b)| = 1, in coordinates centred on `centre`.
            let gn = g / g2.sqrt();
            let (la, lb) = (gn.x, gn.y);
            let lc = -(la * d.x + lb * d.y);
            let row = Vector5::new(la * la, la * lb, lb * lb, la * lc, lb * lc);
            m += g2 * row * row.transpose();
            b += g2 * row * (-lc * lc);
            n += 1;
        }
    }
    if n < MIN_PIXELS {
        return None;
    }
    let theta = m.cholesky()?.solve(&b);
    let c = Vector2::new(0.5 * theta[3], 0.5 * theta[4]);
    // The point conic's 2x2 part must be that of an ellipse (dual conic A C - B²/4 - ... > 0 up to scale).
    let dual = nalgebra::Matrix3::new(
        theta[0],
        0.5 * theta[1],
        0.5 * theta[3],
        0.5 * theta[1],
        theta[2],
        0.5 * theta[4],
        0.5 * theta[3],
        0.5 * theta[4],
        1.0,
    );
    let point = dual.try_inverse()?;
    let q = Matrix2::new(point[(0, 0)], point[(0, 1)], point[(1, 0)], point[(1, 1)]);
    let ellipse = q.determinant().partial_cmp(&0.0) == Some(std::cmp::Ordering::Greater);
    if !ellipse || !c.iter().all(|x| x.is_finite()) || c.norm() > max_shift_px {
        return None;
    }
    Some(centre + c)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A dark ellipse (semi-axes `a`, `b`, rotated by `phi`) on a bright plate with a vertical
    /// ramp, anti-aliased by 8x8 supersampling and blurred by a 3x3 box.
    fn ellipse_image(c: (f64, f64), a: f64, b: f64, phi: f64) -> Image<f32> {
        let (w, h) = (64u32, 48u32);
        let (cs, sn) = (phi.cos(), phi.sin());
        let mut cover = vec![0f32; (w * h) as usize];
        for v in 0..h {
            for u in 0..w {
                let mut k = 0;
                for i in 0..8 {
                    for j in 0..8 {
                        let x = u as f64 + (j as f64 + 0.5) / 8.0 - 0.5 - c.0;
                        let y = v as f64 + (i as f64 + 0.5) / 8.0 - 0.5 - c.1;
                        let (p, q) = (cs * x + sn * y, -sn * x + cs * y);
                        if (p / a).powi(2) + (q / b).powi(2) <= 1.0 {
                            k += 1;
                        }
                    }
                }
                cover[(v * w + u) as usize] = k as f32 / 64.0;
            }
        }
        let at = |u: i64, v: i64| cover[(v.clamp(0, h as i64 - 1) * w as i64 + u.clamp(0, w as i64 - 1)) as usize];
        let data = (0..(w * h) as i64)
            .map(|i| {
                let (u, v) = (i % w as i64, i / w as i64);
                let mut s = 0.0;
                for dv in -1..=1 {
                    for du in -1..=1 {
                        s += at(u + du, v + dv);
                    }
                }
                200.0 + 0.5 * v as f32 - 180.0 * s / 9.0
            })
            .collect();
        Image { width: w, height: h, data }
    }

    #[test]
    fn centre_of_a_tilted_blurred_ellipse_is_recovered() {
        let (c, a, b, phi) = ((31.37, 22.81), 9.0, 5.0, 0.6f64);
        let img = ellipse_image(c, a, b, phi);
        // Covariance of the filled ellipse, and a start 0.4 px off.
        let r = Matrix2::new(phi.cos(), -phi.sin(), phi.sin(), phi.cos());
        let cov = r * Matrix2::new(a * a / 4.0, 0.0, 0.0, b * b / 4.0) * r.transpose();
        let got = ellipse_centre(&img, Point2::new(c.0 + 0.3, c.1 - 0.25), &cov, 20.0, &[], 2.0).expect("fit");
        let err = (got - Point2::new(c.0, c.1)).norm();
        assert!(err < 0.02, "centre {got} is {err:.4} px off");
    }

    #[test]
    fn flat_image_gives_no_centre() {
        let img = Image { width: 40, height: 40, data: vec![100.0; 1600] };
        assert!(ellipse_centre(&img, Point2::new(20.0, 20.0), &(Matrix2::identity() * 4.0), 10.0, &[], 2.0).is_none());
    }
}
