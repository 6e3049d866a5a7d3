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
        Some(Linearized { r, j: jacobian_of_linear(&n, q) })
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
