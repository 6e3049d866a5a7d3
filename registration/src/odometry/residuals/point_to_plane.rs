//! The point-to-plane residual `r = n · (q - p_m)`, metres: `n` the map point's normal, or
//! (symmetric, Rusinkiewicz, "A Symmetric Objective Function for ICP", SIGGRAPH 2019) the mean
//! of the map point's and the moved frame point's normals.

use nalgebra::{Matrix3, Vector3};

use super::{jacobian_of_linear, Linearized, Residual};
use crate::odometry::kernel::Kernel;
use crate::odometry::local_map::MapPoint;
use crate::odometry::preprocess::FramePoint;

/// Point-to-plane distance to the map point's tangent plane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointToPlane {
    /// Robust kernel, metres.
    pub kernel: Kernel,
    /// Whether the plane's normal is the mean of both points' normals (symmetric ICP).
    pub symmetric: bool,
    /// Depth at which a pair counts fully, metres: a pair whose frame and map points were seen at
    /// depths `z_f`, `z_m` is whitened by `reference² · sqrt(2 / (z_f⁴ + z_m⁴))`, as depth noise
    /// grows with `z²` (structured light, Khoshelham and Elberink 2012); 0 weights every pair alike.
    pub noise_reference_m: f64,
}

impl Residual for PointToPlane {
    #[inline]
    fn linearize(&self, source: &FramePoint, q: &Vector3<f64>, world_rot_rgb: &Matrix3<f64>, target: &MapPoint) -> Option<Linearized> {
        let mut n = target.normal.cast::<f64>();
        if self.symmetric && source.has_normal() {
            let ns = world_rot_rgb * source.normal.cast::<f64>();
            let sum = if ns.dot(&n) >= 0.0 { n + ns } else { n - ns };
            let len = sum.norm();
            if len > 1e-6 {
                n = sum / len;
            }
        }
        let r = n.dot(&(q - target.position.cast::<f64>()));
        let scale = if self.noise_reference_m > 0.0 { noise_scale(self.noise_reference_m, source.position.z, target.depth) } else { 1.0 };
        Some(Linearized { r, j: jacobian_of_linear(&n, q), scale })
    }

    fn weight2(&self) -> f64 {
        1.0
    }

    fn kernel(&self) -> Kernel {
        self.kernel
    }

    fn is_geometric(&self) -> bool {
        true
    }
}

/// Whitening factor of a pair seen at depths `z_frame` and `z_map`: depth noise grows with z², so
/// the pair's variance with `z_frame⁴ + z_map⁴`; 1 when both are at `reference_m`.
#[inline]
fn noise_scale(reference_m: f64, z_frame: f32, z_map: f32) -> f64 {
    let (a, b) = (z_frame as f64, z_map as f64);
    let v = a.powi(4) + b.powi(4);
    if v > 0.0 && v.is_finite() {
        reference_m * reference_m * (2.0 / v).sqrt()
    } else {
        1.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::odometry::config::KernelKind;

    fn source(normal: Vector3<f32>) -> FramePoint {
        FramePoint {
            position: Vector3::zeros(),
            normal,
            intensity: 0.5,
            gradient: Vector3::zeros(),
            temperature: f32::NAN,
            temperature_gradient: Vector3::zeros(),
        }
    }

    #[test]
    fn a_pair_seen_farther_counts_less_as_depth_noise_grows_with_z_squared() {
        // Both points at the reference depth: full weight; both twice as far: a quarter of the
        // residual (noise four times larger); only one twice as far: in between.
        assert!((noise_scale(1.5, 1.5, 1.5) - 1.0).abs() < 1e-12);
        assert!((noise_scale(1.5, 3.0, 3.0) - 0.25).abs() < 1e-12);
        let one = noise_scale(1.5, 1.5, 3.0);
        assert!((one - (2.0f64 / 17.0).sqrt()).abs() < 1e-9, "{one}");
        // Unknown depth (non-finite): no whitening.
        assert_eq!(noise_scale(1.5, f32::NAN, 1.0), 1.0);
    }

    #[test]
    fn the_symmetric_plane_is_the_mean_of_both_normals_whatever_their_sides() {
        let target = MapPoint {
            position: Vector3::zeros(),
            normal: Vector3::new(0.0, 0.0, -1.0),
            intensity: 0.5,
            gradient: Vector3::zeros(),
            temperature: f32::NAN,
            temperature_gradient: Vector3::zeros(),
            depth: 1.0,
        };
        let q = Vector3::new(0.1, 0.0, 0.02);
        let id = Matrix3::identity();
        let kernel = Kernel::new(KernelKind::GemanMcClure, 0.01);
        let (plain, sym) = (
            PointToPlane { kernel, symmetric: false, noise_reference_m: 0.0 },
            PointToPlane { kernel, symmetric: true, noise_reference_m: 0.0 },
        );
        let tilted = source(Vector3::new(0.6, 0.0, -0.8));
        let r = |res: &PointToPlane, s: &FramePoint, rot: &Matrix3<f64>| res.linearize(s, &q, rot, &target).expect("a residual");
        // The map point's plane alone: r = n_m · q.
        assert!((r(&plain, &tilted, &id).r + 0.02).abs() < 1e-12);
        // The mean of (0, 0, -1) and (0.6, 0, -0.8), normalised: (1, 0, -3) / sqrt(10).
        let n = Vector3::new(1.0, 0.0, -3.0) / 10f64.sqrt();
        let l = r(&sym, &tilted, &id);
        assert!((l.r - n.dot(&q)).abs() < 1e-6, "{}", l.r);
        assert!((l.j.fixed_rows::<3>(0) - n).norm() < 1e-6);
        // A frame normal on the other side of the surface gives the same plane.
        assert!((r(&sym, &source(Vector3::new(-0.6, 0.0, 0.8)), &id).r - l.r).abs() < 1e-6);
        // The frame normal is rotated into the world first: a frame normal that the rotation
        // turns onto the map normal leaves the map point's plane.
        let rot = *nalgebra::Rotation3::rotation_between(&Vector3::new(0.6, 0.0, -0.8), &Vector3::new(0.0, 0.0, -1.0))
            .expect("a rotation")
            .matrix();
        assert!((r(&sym, &tilted, &rot).r + 0.02).abs() < 1e-6);
        // Without a frame normal the symmetric residual is the plain one.
        assert_eq!(r(&sym, &source(Vector3::repeat(f32::NAN)), &id).r, r(&plain, &tilted, &id).r);
    }
}
