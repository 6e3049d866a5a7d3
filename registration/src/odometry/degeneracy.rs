//! Degeneracy of a registration from the eigenvalues of the point-to-plane Hessian (Zhang,
//! Kaess and Singh, ICRA 2016): a direction whose eigenvalue is small next to the largest one is
//! one in which the geometry does not hold the pose (sliding along a flat wall). Rotations are
//! scaled by the scene range so that the six axes are comparable (metres of arc).
//!
//! Ratios alone do not tell a frame that slides from one that holds (both have weak directions
//! on a flat wall), so the absolute measure is the pose's standard deviation along each
//! eigenvector of the full cost (residual RMS over the square root of the curvature). Where it
//! exceeds a bound the data cannot place the pose and the frame is reported unobservable.
//! (Solution remapping, which would keep the motion prediction along such directions, was tried
//! in session 7 and not kept: see docs/odometry.md.)

use nalgebra::{Matrix6, SymmetricEigen, Vector6};

/// The six axes scaled to metres: translation as is, rotation times `range_m`.
fn axis_scale(range_m: f64) -> Vector6<f64> {
    Vector6::new(1.0, 1.0, 1.0, 1.0 / range_m, 1.0 / range_m, 1.0 / range_m)
}

/// The Hessian of a cost over (translation, rotation) in the scaled axes of `axis_scale`.
fn scaled(h: &Matrix6<f64>, s: &Vector6<f64>) -> Matrix6<f64> {
    Matrix6::from_fn(|i, j| h[(i, j)] * s[i] * s[j])
}

/// The pose's observability under the cost of Hessian `hessian` (all terms, no prior) whose
/// residuals have RMS `sigma_m`: the standard deviation along the least constrained direction,
/// metres (of arc at `range_m` for rotations; infinite when the cost is flat there), and the
/// unit directions (scaled axes) whose standard deviation exceeds `max_std_m`.
pub fn unobservable_directions(hessian: &Matrix6<f64>, range_m: f64, sigma_m: f64, max_std_m: f64) -> (f64, Vec<Vector6<f64>>) {
    let e = SymmetricEigen::new(scaled(hessian, &axis_scale(range_m)));
    let std = |l: f64| if l > 0.0 { sigma_m / l.sqrt() } else { f64::INFINITY };
    let weakest = std(e.eigenvalues.min());
    let dirs = (0..6).filter(|&k| std(e.eigenvalues[k]) > max_std_m).map(|k| e.eigenvectors.column(k).into_owned()).collect();
    (weakest, dirs)
}

/// One weakly constrained direction of the pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DegenerateDirection {
    /// Unit direction: translation (metres) then rotation times the scene range (metres of arc).
    pub direction: [f64; 6],
    /// Its eigenvalue over the largest eigenvalue of the scaled geometric Hessian.
    pub eigenvalue_ratio: f64,
    /// Curvature of the full cost (with the photometric/thermal terms) along it, over the
    /// largest eigenvalue of the scaled geometric Hessian.
    pub full_ratio: f64,
    /// Whether the photometric/thermal terms constrain it (`full_ratio` at least three times
    /// `eigenvalue_ratio` and at least a tenth of the degeneracy ratio).
    pub constrained_by_appearance: bool,
}

/// The weak directions of `hessian_geometric` (ratio below `ratio`), checked against `hessian`;
/// `range_m` scales rotations.
pub fn degenerate_directions(
    hessian_geometric: &Matrix6<f64>,
    hessian: &Matrix6<f64>,
    range_m: f64,
    ratio: f64,
) -> Vec<DegenerateDirection> {
    let s = axis_scale(range_m);
    let hg = scaled(hessian_geometric, &s);
    let hf = scaled(hessian, &s);
    let eg = SymmetricEigen::new(hg);
    let max_g = eg.eigenvalues.max();
    if !(max_g > 0.0) {
        return Vec::new();
    }
    let mut out = Vec::new();
    for k in 0..6 {
        let r = eg.eigenvalues[k] / max_g;
        if r < ratio {
            let v = eg.eigenvectors.column(k).into_owned();
            let full = (v.transpose() * hf * v)[(0, 0)] / max_g;
            let r = r.max(0.0);
            out.push(DegenerateDirection {
                direction: [v[0], v[1], v[2], v[3], v[4], v[5]],
                eigenvalue_ratio: r,
                full_ratio: full,
                constrained_by_appearance: full >= 3.0 * r && full >= 0.1 * ratio,
            });
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn a_plane_leaves_three_directions_free() {
        // Points on the plane z = 2 with normal -z: translation x, y and rotation about z are free.
        let mut h = Matrix6::zeros();
        for i in 0..10 {
            for j in 0..10 {
                let q = Vector3::new(i as f64 * 0.1 - 0.5, j as f64 * 0.1 - 0.5, 2.0);
                let n = Vector3::new(0.0, 0.0, -1.0);
                let c = q.cross(&n);
                let jv = Vector6::new(n.x, n.y, n.z, c.x, c.y, c.z);
                h += jv * jv.transpose();
            }
        }
        let d = degenerate_directions(&h, &h, 2.0, 0.02);
        assert_eq!(d.len(), 3, "{d:?}");
        assert!(d.iter().all(|x| !x.constrained_by_appearance));
        // With 1 mm residuals those three are not placed at all: the slide along the plane (x, y)
        // and the turn about its normal (z) exceed a 2 mm bound; the others do not (the tilts,
        // held by 100 points within 0.5 m of the centre, are placed to about 0.7 mm of arc).
        let (weakest, dirs) = unobservable_directions(&h, 2.0, 0.001, 0.002);
        assert!(weakest > 1.0, "{weakest}");
        assert_eq!(dirs.len(), 3);
        for v in &dirs {
            assert!(v[2].abs() < 1e-9 && v[3].abs() < 1e-9 && v[4].abs() < 1e-9, "{v:?}");
        }
        // Adding 100 to the diagonal holds every direction; the weakest is the turn about z, whose
        // curvature in metres of arc at 2 m is 100 / 2^2 = 25: std 1 mm / 5 = 0.2 mm, below 0.5 m.
        let (w, none) = unobservable_directions(&(h + Matrix6::identity() * 100.0), 2.0, 0.001, 0.5);
        assert!(none.is_empty() && (w - 2e-4).abs() < 1e-9, "{w}");
    }
}
