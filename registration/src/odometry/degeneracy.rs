//! Degeneracy of a registration from the eigenvalues of the point-to-plane Hessian (Zhang,
//! Kaess and Singh, ICRA 2016): a direction whose eigenvalue is small next to the largest one is
//! one in which the geometry does not hold the pose (sliding along a flat wall). Rotations are
//! scaled by the scene range so that the six axes are comparable (metres of arc).

use nalgebra::{Matrix6, SymmetricEigen, Vector6};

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
    let s = Vector6::new(1.0, 1.0, 1.0, 1.0 / range_m, 1.0 / range_m, 1.0 / range_m);
    let scale = |h: &Matrix6<f64>| Matrix6::from_fn(|i, j| h[(i, j)] * s[i] * s[j]);
    let hg = scale(hessian_geometric);
    let hf = scale(hessian);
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
    }
}
