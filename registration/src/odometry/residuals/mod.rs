//! Residuals between a registered frame point and its map correspondence, each linearised
//! with respect to a left perturbation `δ = (t, ω)` of `world_from_rgb`
//! (`q ← q + t + ω × q`, so `∂q/∂δ = [I | -[q]×]`).
//!
//! - [`point_to_plane`]: the distance of the point to the map point's tangent plane (or, symmetric,
//!   to the plane of the mean of both normals), metres.
//! - [`photometric`]: Park, Zhou and Koltun (ICCV 2017) eq. 12, the intensity of the frame point
//!   against the map point's intensity carried along its tangent-plane gradient, for the RGB
//!   intensity or the temperature.

pub mod photometric;
pub mod point_to_plane;

use nalgebra::{Matrix3, Vector3, Vector6};

use super::kernel::Kernel;
use super::local_map::MapPoint;
use super::preprocess::FramePoint;

pub use photometric::{Channel, Photometric};
pub use point_to_plane::PointToPlane;

/// One linearised residual: value and its Jacobian row.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Linearized {
    /// Residual in the residual's own units.
    pub r: f64,
    /// ∂r/∂δ, δ = (translation, rotation).
    pub j: Vector6<f64>,
    /// Whitening factor of this pair: its residual counts as `scale · r` (1 when every pair of
    /// the term has the same noise).
    pub scale: f64,
}

/// A residual term of the registration cost.
pub trait Residual: Sync {
    /// The residual of frame point `source` moved to `q` (world, metres) by a pose of rotation
    /// `world_rot_rgb` against map point `target`, or `None` when this pair carries no
    /// information for this term.
    fn linearize(&self, source: &FramePoint, q: &Vector3<f64>, world_rot_rgb: &Matrix3<f64>, target: &MapPoint) -> Option<Linearized>;
    /// The squared weight multiplying this term's information (units² of metres per residual unit).
    fn weight2(&self) -> f64;
    /// The robust kernel, in the residual's units.
    fn kernel(&self) -> Kernel;
    /// Whether this is the geometric term (its Hessian is analysed for degeneracy on its own).
    fn is_geometric(&self) -> bool {
        false
    }
}

/// `∂r/∂δ` of a residual `r = g · q`: `[g, q × g]`.
#[inline]
pub(crate) fn jacobian_of_linear(g: &Vector3<f64>, q: &Vector3<f64>) -> Vector6<f64> {
    let c = q.cross(g);
    Vector6::new(g.x, g.y, g.z, c.x, c.y, c.z)
}
