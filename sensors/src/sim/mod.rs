//! # The multispectral simulator
//!
//! A simulated rig in simulated rooms with ground truth for every stage, so that calibration,
//! fusion, odometry and mapping can be tested against the truth.
//!
//! - [`default_rig`]: the simulated RGB-D + thermal + UV rig (fixed, deterministic).
//! - [`calibration_set`] / [`write_calibration_set`]: the circle-grid board seen by all three
//!   cameras from ~25 poses, each spectrum with its own polarity, plus the true board poses.
//! - [`board_render::render_board_view`]: one view of the board at a given pose.
//!
//! Frames: ROS optical (z forward, x right, y down); poses `a_from_b`; metres, kelvin, seconds.

pub mod board_render;
pub mod calibration;
pub mod noise;
pub mod rig_model;
pub mod sensor_models;

pub use board_render::{render_board_view, BoardRenderConfig, CalibView};
pub use calibration::{calibration_poses, calibration_set, calibration_set_with, write_calibration_set, CalibrationSet};
pub use rig_model::default_rig;
pub use sensor_models::SensorModelConfig;
pub mod builder;
pub mod fields;
pub mod raycast;
pub mod scene;
pub mod toilet;
pub mod walk;
pub mod ward;
pub mod ground_truth;
pub mod simulator;

pub use fields::{Decal, DecalKind, Material};
pub use ground_truth::{load_regions, write_ground_truth, GroundTruthRegion, RegionKind};
pub use raycast::TruthImage;
pub use scene::Scene;
pub use simulator::{scene_by_name, RenderMode, SimConfig, Simulator};
pub use walk::{Walk, WalkConfig};

#[cfg(test)]
mod tests;
