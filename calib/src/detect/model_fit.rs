//! Hole centre from a parametric image model fitted to a small hole's pixels: a plane in (u, v)
//! (the plate's level and its gradient, which the plate's blurred edges and the heater produce)
//! plus an amplitude times the hole and its neighbouring holes as blurred ellipses, all inside a
//! blurred plate mask whose edges (where the hole is on the board's outline) have free offsets,
//! with a free level off the plate; fitted by Levenberg-Marquardt (numeric Jacobian for the
//! centre, scale, blur and edge offsets, analytic for the linear levels). Each ellipse keeps its
//! hole's moment shape up to one shared scale; the neighbours stay at their given centres.
//!
//! The blurred ellipse is the error function of the signed distance to the ellipse's rim, the
//! distance approximated to first order from the ellipse's Mahalanobis radius (exact on the rim).

use nalgebra::{Matrix2, Point2, SMatrix, SVector, Vector2};
use sensors::Image;

use super::ellipse::moment_ellipse;

/// Number of model parameters: centre offset (2), shape scale, blur sigma, amplitude, plane (3),
/// the level off the plate, and the offsets of up to two plate edges.
const N: usize = 11;

/// Indices of the parameters the model is not linear in (numeric Jacobian).
const NONLINEAR: [usize; 6] = [0, 1, 2, 3, 9, 10];

/// Most Levenberg-Marquardt steps.
const MAX_STEPS: usize = 30;

/// The fit has converged when a step moves the centre by less than this (pixels).
const CONVERGED_PX: f64 = 1e-4;

/// Pixels beyond the moment ellipse's rim that take part, pixels (about two blur sigmas).
const BAND_PX: f64 = 2.5;

/// Fewest pixels a fit needs.
const MIN_PIXELS: usize = 16;

/// Bounds on the fitted blur sigma (pixels) and shape scale for the fit to be accepted.
const SIGMA_RANGE: (f64, f64) = (0.1, 3.0);
const SCALE_RANGE: (f64, f64) = (0.3, 3.0);

/// The centre (pixels) of the model fitted to `img` around a hole whose refined centre is
/// `centre` and whose weighted-pixel covariance is `cov` (px²), with the other holes `others`
/// (centres in pixels, covariances in px²) modelled where their dips reach the window, and the
/// plate's `edges` near the hole (outward unit normal in the image, starting distance from
/// `centre` in pixels; at most two). The window is the hole's ellipse grown by 2.5 px, or with
/// edges a circle reaching 2.5 px beyond the farthest edge's start. `dark`: the hole is below the
/// plate. `None` when the window leaves the image, the fit does not converge, its blur, scale or
/// amplitude are implausible, or it moves the centre by `max_shift_px` or more.
pub fn hole_centre(
    img: &Image<f32>,
    centre: Point2<f64>,
    cov: &Matrix2<f64>,
    others: &[(Point2<f64>, Matrix2<f64>)],
    edges: &[(Vector2<f64>, f64)],
    dark: bool,
    max_shift_px: f64,
) -> Option<Point2<f64>> {
    let (w, h) = (img.width as i64, img.height as i64);
    let (inv0, a_max, a_min) = moment_ellipse(cov)?;
    let rho_out = 1.0 + BAND_PX / a_min;
    let edges = &edges[..edges.len().min(2)];
    let edge_reach = edges.iter().map(|e| e.1 + BAND_PX).fold(0.0, f64::max);
    let reach = (rho_out * a_max).max(edge_reach);
    let r = reach.ceil() as i64 + 1;
    let (cu, cv) = (centre.x.round() as i64, centre.y.round() as i64);
    if cu - r < 0 || cv - r < 0 || cu + r > w - 1 || cv + r > h - 1 {
        return None;
    }
    let mut pix: Vec<(Vector2<f64>, f64)> = Vec::new();
    for v in cv - r..=cv + r {
        for u in cu - r..=cu + r {
            let d = Vector2::new(u as f64, v as f64) - centre.coords;
            let rho = (d.transpose() * inv0 * d)[0].sqrt();
            if (edges.is_empty() && rho <= rho_out) || (!edges.is_empty() && d.norm() <= reach) {
                pix.push((d, img.data[(v * w + u) as usize] as f64));
            }
        }
    }
    if pix.len() < MIN_PIXELS {
        return None;
    }
    // The neighbouring holes whose blurred dips reach the window, relative to the start centre.
    let near: Vec<(Vector2<f64>, Matrix2<f64>)> = others
        .iter()
        .filter_map(|(q, qcov)| {
            let qa = 2.0 * qcov.symmetric_eigenvalues().max().max(0.0).sqrt();
            let d = q.coords - centre.coords;
            let inv = (qcov * 4.0).try_inverse()?;
            (d.norm() > 1e-6 && d.norm() <= reach + qa + BAND_PX).then_some((d, inv))
        })
        .collect();
    let normals: Vec<Vector2<f64>> = edges.iter().map(|e| e.0).collect();
    let m = Model { inv0, near: &near, normals: &normals };
    // Start: the centre as given, the moment shape, a sigma of a pixel; amplitude and plane by
    // linear least squares with those fixed.
    let mut p = SVector::<f64, N>::zeros();
    p[2] = 1.0;
    p[3] = 1.0;
    for (i, e) in edges.iter().enumerate() {
        p[9 + i] = e.1;
    }
    linear_part(&pix, &m, &mut p)?;
    let mut cost = cost_of(&pix, &m, &p);
    let mut lambda = 1e-3;
    let mut converged = false;
    for _ in 0..MAX_STEPS {
        let (jtj, jtr) = normal_equations(&pix, &m, &p);
        let mut damped = jtj;
        for i in 0..N {
            damped[(i, i)] += lambda * jtj[(i, i)].max(1e-12);
        }
        let Some(step) = damped.cholesky().map(|c| c.solve(&jtr)) else {
            lambda *= 10.0;
            continue;
        };
        let trial = p - step;
        let trial_cost = cost_of(&pix, &m, &trial);
        if trial_cost.is_finite() && trial_cost < cost {
            let moved = Vector2::new(step[0], step[1]).norm();
            p = trial;
            cost = trial_cost;
            lambda = (lambda * 0.3).max(1e-9);
            if moved < CONVERGED_PX {
                converged = true;
                break;
            }
        } else {
            lambda *= 10.0;
            if lambda > 1e8 {
                // No step lowers the cost: at the minimum to numerical precision.
                converged = true;
                break;
            }
        }
    }
    let amplitude_ok = if dark { p[4] < 0.0 } else { p[4] > 0.0 };
    let shift = Vector2::new(p[0], p[1]);
    let plausible = (SIGMA_RANGE.0..=SIGMA_RANGE.1).contains(&p[3].abs())
        && (SCALE_RANGE.0..=SCALE_RANGE.1).contains(&p[2])
        && amplitude_ok
        && shift.norm() < max_shift_px;
    (converged && plausible).then(|| Point2::from(centre.coords + shift))
}

/// The model's unit hole profile at offset `d` (pixels, from the start centre): 1 inside the
/// ellipse of inverse shape `inv0 / scale²` centred at `c`, 0 outside, blurred by `sigma`.
fn profile(d: &Vector2<f64>, inv0: &Matrix2<f64>, c: Vector2<f64>, scale: f64, sigma: f64) -> f64 {
    let inv = inv0 / (scale * scale);
    let e = d - c;
    let m = inv * e;
    let rho = e.dot(&m).max(0.0).sqrt();
    let g = m.norm();
    // Signed distance to the rim: (rho - 1) / |grad rho|, |grad rho| = |M e| / rho.
    let dist = if g > 1e-12 { (rho - 1.0) * rho / g } else { -1.0 / inv.symmetric_eigenvalues().max().sqrt() };
    0.5 * erfc(dist / (std::f64::consts::SQRT_2 * sigma.abs().max(1e-3)))
}

/// The fixed part of the model: the hole's moment shape and its neighbours' (offsets from the
/// start centre, pixels, and inverse shapes), which share the hole's amplitude, scale and blur;
/// and the outward unit normals of the plate edges near the hole.
struct Model<'a> {
    inv0: Matrix2<f64>,
    near: &'a [(Vector2<f64>, Matrix2<f64>)],
    normals: &'a [Vector2<f64>],
}

impl Model<'_> {
    /// Sum of the unit profiles of the hole at `c` and of its neighbours, at offset `d`.
    fn holes(&self, d: &Vector2<f64>, c: Vector2<f64>, scale: f64, sigma: f64) -> f64 {
        profile(d, &self.inv0, c, scale, sigma) + self.near.iter().map(|(q, inv)| profile(d, inv, *q, scale, sigma)).sum::<f64>()
    }

    /// The blurred plate mask at offset `d`: 1 on the plate, 0 beyond its edges.
    fn plate(&self, d: &Vector2<f64>, p: &SVector<f64, N>) -> f64 {
        let s = std::f64::consts::SQRT_2 * p[3].abs().max(1e-3);
        self.normals.iter().enumerate().map(|(i, n)| 0.5 * erfc((n.dot(d) - p[9 + i]) / s)).product()
    }

    /// The linear parameters' basis at offset `d`: amplitude, plane (3), level off the plate.
    fn basis(&self, d: &Vector2<f64>, p: &SVector<f64, N>) -> [f64; 5] {
        let m = self.plate(d, p);
        let h = self.holes(d, Vector2::new(p[0], p[1]), p[2], p[3]);
        [m * h, m, m * d.x, m * d.y, 1.0 - m]
    }

    /// Model value at offset `d`.
    fn value(&self, d: &Vector2<f64>, p: &SVector<f64, N>) -> f64 {
        let b = self.basis(d, p);
        (0..5).map(|i| b[i] * p[4 + i]).sum()
    }
}

fn cost_of(pix: &[(Vector2<f64>, f64)], m: &Model, p: &SVector<f64, N>) -> f64 {
    pix.iter().map(|(d, x)| (m.value(d, p) - x).powi(2)).sum()
}

/// JᵀJ and Jᵀr of the residuals model - pixel (parameters of absent edges get a unit diagonal).
fn normal_equations(pix: &[(Vector2<f64>, f64)], m: &Model, p: &SVector<f64, N>) -> (SMatrix<f64, N, N>, SVector<f64, N>) {
    let mut jtj = SMatrix::<f64, N, N>::zeros();
    let mut jtr = SVector::<f64, N>::zeros();
    let hstep = 1e-5;
    for (d, x) in pix {
        let mut j = SVector::<f64, N>::zeros();
        for &k in &NONLINEAR {
            if k >= 9 && k - 9 >= m.normals.len() {
                continue;
            }
            let (mut q, mut qm) = (*p, *p);
            q[k] += hstep;
            qm[k] -= hstep;
            j[k] = (m.value(d, &q) - m.value(d, &qm)) / (2.0 * hstep);
        }
        let b = m.basis(d, p);
        for i in 0..5 {
            j[4 + i] = b[i];
        }
        let r = (0..5).map(|i| b[i] * p[4 + i]).sum::<f64>() - x;
        jtj += j * j.transpose();
        jtr += j * r;
    }
    for i in m.normals.len()..2 {
        jtj[(9 + i, 9 + i)] = 1.0;
    }
    if m.normals.is_empty() {
        jtj[(8, 8)] = 1.0;
    }
    (jtj, jtr)
}

/// Sets the amplitude, plane and off-plate level of `p` by linear least squares with the other
/// parameters fixed.
fn linear_part(pix: &[(Vector2<f64>, f64)], m: &Model, p: &mut SVector<f64, N>) -> Option<()> {
    let k = if m.normals.is_empty() { 4 } else { 5 };
    let mut ata = nalgebra::DMatrix::<f64>::zeros(k, k);
    let mut atb = nalgebra::DVector::<f64>::zeros(k);
    for (d, x) in pix {
        let b = m.basis(d, p);
        for i in 0..k {
            atb[i] += b[i] * x;
            for l in 0..k {
                ata[(i, l)] += b[i] * b[l];
            }
        }
    }
    let s = ata.cholesky()?.solve(&atb);
    for i in 0..k {
        p[4 + i] = s[i];
    }
    Some(())
}

/// The complementary error function (Abramowitz and Stegun 7.1.26, absolute error below 1.5e-7).
fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.327_591_1 * z);
    let poly = t * (0.254_829_592 + t * (-0.284_496_736 + t * (1.421_413_741 + t * (-1.453_152_027 + t * 1.061_405_429))));
    let e = poly * (-z * z).exp();
    if x >= 0.0 {
        e
    } else {
        2.0 - e
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A disc of radius `r` at `c`, 400 below a tilted plate, on that plate (600 off the plate,
    /// for u beyond `edge_u`), box-filtered over 8x8 sub-pixels and blurred by a 3x3 binomial
    /// kernel, with deterministic noise.
    fn small_hole_by_edge(c: (f64, f64), r: f64, edge_u: f64, noise: f64) -> Image<f32> {
        let (w, h) = (24usize, 24usize);
        let mut sharp = vec![0.0f64; w * h];
        for v in 0..h {
            for u in 0..w {
                let mut sum = 0.0;
                for sv in 0..8 {
                    for su in 0..8 {
                        let (pu, pv) = (u as f64 - 0.5 + (su as f64 + 0.5) / 8.0, v as f64 - 0.5 + (sv as f64 + 0.5) / 8.0);
                        let (x, y) = (pu - c.0, pv - c.1);
                        let plate = 1000.0 + 4.0 * pu + 2.0 * pv;
                        sum += if pu > edge_u {
                            600.0
                        } else if x * x + y * y <= r * r {
                            plate - 400.0
                        } else {
                            plate
                        };
                    }
                }
                sharp[v * w + u] = sum / 64.0;
            }
        }
        let k = [1.0, 2.0, 1.0];
        let mut data = vec![0.0f32; w * h];
        let mut seed = 12345u64;
        for v in 0..h {
            for u in 0..w {
                let mut s = 0.0;
                for (dv, kv) in k.iter().enumerate() {
                    for (du, ku) in k.iter().enumerate() {
                        let (uu, vv) = ((u + du).clamp(1, w) - 1, (v + dv).clamp(1, h) - 1);
                        s += kv * ku * sharp[vv * w + uu];
                    }
                }
                seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                let n = ((seed >> 33) as f64 / (1u64 << 31) as f64 - 0.5) * 2.0 * noise;
                data[v * w + u] = (s / 16.0 + n) as f32;
            }
        }
        Image { width: w as u32, height: h as u32, data }
    }

    fn small_hole(c: (f64, f64), r: f64, noise: f64) -> Image<f32> {
        small_hole_by_edge(c, r, f64::INFINITY, noise)
    }

    #[test]
    fn a_hole_next_to_the_plates_blurred_edge_is_centred_when_the_edge_is_modelled() {
        let truth = (11.7, 12.2);
        // The plate ends 4 px beyond the hole's centre, 1.5 px beyond its rim.
        let img = small_hole_by_edge(truth, 2.5, truth.0 + 4.0, 2.0);
        let cov = Matrix2::identity() * (2.5f64 * 2.5 / 4.0);
        let start = Point2::new(11.5, 12.0);
        let edge = [(Vector2::new(1.0, 0.0), 3.5)];
        let c = hole_centre(&img, start, &cov, &[], &edge, true, 1.0).expect("fit converges");
        assert!((c - Point2::new(truth.0, truth.1)).norm() < 0.03, "fitted {c:?}, truth {truth:?}");
    }

    #[test]
    fn a_small_blurred_hole_on_a_tilted_plate_is_centred_to_a_fiftieth_of_a_pixel() {
        let truth = (11.7, 12.2);
        let img = small_hole(truth, 2.5, 5.0);
        let cov = Matrix2::identity() * (2.5f64 * 2.5 / 4.0);
        let start = Point2::new(12.2, 11.8);
        let c = hole_centre(&img, start, &cov, &[], &[], true, 1.0).expect("fit converges");
        assert!((c.x - truth.0).abs() < 0.02 && (c.y - truth.1).abs() < 0.02, "fitted {c:?}, truth {truth:?}");
    }

    #[test]
    fn a_hole_of_the_other_polarity_is_refused() {
        let img = small_hole((11.7, 12.2), 2.5, 0.0);
        let cov = Matrix2::identity() * (2.5f64 * 2.5 / 4.0);
        assert!(hole_centre(&img, Point2::new(11.7, 12.2), &cov, &[], &[], false, 1.0).is_none());
    }
}
