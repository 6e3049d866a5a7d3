//! ICP odometry that holds on flat tiled walls: frame-to-local-map registration with
//! point-to-plane and photometric residuals, robust kernels, an adaptive threshold and a
//! constant-velocity prior (KISS-ICP, Vizzo et al. RA-L 2023; Park, Zhou and Koltun ICCV 2017).
//!
//! ```no_run
//! use registration::odometry::{Odometry, OdometryConfig};
//! # fn clouds() -> Vec<registration::FusedCloud> { Vec::new() }
//! let mut odometry = Odometry::new(OdometryConfig::default()).expect("valid config");
//! for cloud in clouds() {
//!     let r = odometry.track(&cloud);
//!     println!("{} {:?} integrated={}", r.stamp, r.world_from_rgb.translation, r.integrated);
//! }
//! ```
//!
//! # Stages (one file each)
//! [`preprocess`] (crop, stride, double voxel downsampling, per-point intensity gradients) →
//! [`threshold`] (correspondence distance from the recent prediction error) →
//! [`gauss_newton`] (coarse-to-fine SE(3) Gauss-Newton against the [`local_map`]) →
//! [`degeneracy`] (weak directions of the geometric Hessian) → quality gate and integration in
//! [`tracker`]. Results and tracking state are in [`result`], all parameters in [`config`].
//!
//! # Why the split?
//! The cost is built from three orthogonal choices, so that adding a term (thermal) or changing
//! the loss never touches the stopping rule or the correspondence search:
//! - *what is compared* — a [`residuals::Residual`] (point-to-plane, photometric, thermal)
//!   gives a value and a Jacobian row for one point pair;
//! - *how outliers are down-weighted* — a [`kernel::RobustKernel`] (Geman-McClure, Tukey)
//!   attached to each residual, with its scale in that residual's units;
//! - *who is paired with whom* — the [`local_map::LocalMap`]'s voxel-neighbourhood nearest
//!   neighbour within the adaptive threshold.
//!
//! Convergence criteria ([`config::ConvergenceCriteria`]) and loss parameters
//! ([`config::LossParams`]) are separate types, as in Open3D's odometry.

pub mod config;
pub mod degeneracy;
pub mod direct;
pub mod error;
pub mod gauss_newton;
pub mod kernel;
pub mod local_map;
pub mod neighbourhood;
pub mod normal_equations;
pub mod preprocess;
pub mod residuals;
pub mod result;
pub mod surface_fit;
pub mod threshold;
pub mod tracker;
pub mod voxel_key;

pub use config::OdometryConfig;
pub use error::{OdometryError, Result};
pub use result::{FrameQuality, IcpResult, TrackResult, TrackingLoss, TrackingState};
pub use tracker::Odometry;
