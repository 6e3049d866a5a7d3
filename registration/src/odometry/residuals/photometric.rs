//! The photometric residual of Park, Zhou and Koltun, "Colored Point Cloud Registration
//! Revisited" (ICCV 2017), eq. 12: the map point's intensity continued along its tangent-plane
//! gradient `d_m` to the moved point, minus the frame point's intensity,
//! `r = C_m + d_m · (q - p_m) - C_s`. As `d_m` lies in the tangent plane, this equals the paper's
//! projection onto that plane. The same residual on temperature is the optional thermal term.

use nalgebra::{Matrix3, Vector3};

use super::{jacobian_of_linear, Linearized, Residual};
use crate::odometry::kernel::Kernel;
use crate::odometry::local_map::MapPoint;
use crate::odometry::preprocess::FramePoint;

/// Which per-point quantity the photometric residual compares.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Channel {
    /// RGB luma in [0, 1].
    Intensity,
    /// Temperature, kelvin.
    Temperature,
}

/// The photometric (or thermal) residual.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Photometric {
    /// Compared quantity.
    pub channel: Channel,
    /// Weight, metres per unit of the channel.
    pub weight: f64,
    /// Robust kernel, in units of the channel.
    pub kernel: Kernel,
}

impl Residual for Photometric {
    #[inline]
    fn linearize(&self, source: &FramePoint, q: &Vector3<f64>, _world_rot_rgb: &Matrix3<f64>, target: &MapPoint) -> Option<Linearized> {
        let (cs, cm, d) = match self.channel {
            Channel::Intensity => (source.intensity, target.intensity, target.gradient),
            Channel::Temperature => (source.temperature, target.temperature, target.temperature_gradient),
        };
        if !(cs.is_finite() && cm.is_finite()) || d == Vector3::zeros() {
            return None;
        }
        let d = d.cast::<f64>();
        let r = cm as f64 + d.dot(&(q - target.position.cast::<f64>())) - cs as f64;
        Some(Linearized { r, j: jacobian_of_linear(&d, q), scale: 1.0 })
    }

    fn weight2(&self) -> f64 {
        self.weight * self.weight
    }

    fn kernel(&self) -> Kernel {
        self.kernel
    }
}
