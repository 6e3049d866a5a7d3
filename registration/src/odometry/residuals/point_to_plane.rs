//! The point-to-plane residual `r = n_m · (q - p_m)`, metres.

use nalgebra::Vector3;

use super::{jacobian_of_linear, Linearized, Residual};
use crate::odometry::kernel::Kernel;
use crate::odometry::local_map::MapPoint;
use crate::odometry::preprocess::FramePoint;

/// Point-to-plane distance to the map point's tangent plane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointToPlane {
    /// Robust kernel, metres.
    pub kernel: Kernel,
}

impl Residual for PointToPlane {
    #[inline]
    fn linearize(&self, _source: &FramePoint, q: &Vector3<f64>, target: &MapPoint) -> Option<Linearized> {
        let n = target.normal.cast::<f64>();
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
