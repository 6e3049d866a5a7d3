//! # The multispectral simulator
//!
//! A simulated rig in simulated rooms with ground truth for every stage, so that calibration,
//! fusion, odometry and mapping can be tested against the truth. See `docs/simulator.md`.
//!
//! - [`default_rig`]: the simulated RGB-D + thermal + UV rig (fixed, deterministic).
//! - [`Simulator`] (a [`crate::source::FrameSource`]) built from a [`SimConfig`]: yields colour,
//!   depth, thermal and UV messages in stamp order on independent clocks, each rendered at the
//!   rig pose of its own capture time. Ground truth: [`Simulator::trajectory`] (`world_from_rgb`),
//!   [`Simulator::rig`], [`Simulator::regions`] ([`GroundTruthRegion`]), [`Simulator::truth`]
//!   (per-pixel true depth, points, kelvin, UV: [`TruthImage`]), [`Simulator::world_from_camera`].
//! - [`Scene`] by name ([`scene_by_name`]: `toilet`, `ward`): analytic shapes ray cast analytically ([`intersect`]),
//!   with albedo, temperature and UV-fluorescence fields ([`fields`]).
//! - [`calibration_set`] / [`write_calibration_set`]: the circle-grid board seen by all three
//!   cameras from ~25 poses, each spectrum with its own polarity, plus the true board poses;
//!   [`board_render::render_board_view`] renders one view at a given pose.
//! - [`write_log`]: renders a walk into a ROS 2 bag, compression overlapped with rendering.
//! - [`write_ground_truth`]: `DIR/gt/{groundtruth.tum, rig.json, regions.json}`.
//!
//! World frame: x, y horizontal along the room's walls, z up, origin at a floor corner. Cameras:
//! ROS optical (z forward, x right, y down); poses `a_from_b`; metres, kelvin, seconds.

pub mod board_render;
pub mod builder;
pub mod calibration;
pub mod fields;
pub mod ground_truth;
pub mod intersect;
pub mod log_writer;
pub mod noise;
pub mod raycast;
pub mod rig_model;
pub mod scene;
pub mod sensor_models;
pub mod simulator;
pub mod toilet;
pub mod walk;
pub mod ward;

pub use board_render::{render_board_view, BoardRenderConfig, CalibView};
pub use calibration::{calibration_poses, calibration_set, calibration_set_with, write_calibration_set, CalibrationSet};
pub use fields::{Decal, DecalKind, Material};
pub use ground_truth::{load_regions, write_ground_truth, GroundTruthRegion, RegionKind};
pub use log_writer::write_log;
pub use raycast::TruthImage;
pub use rig_model::default_rig;
pub use scene::Scene;
pub use sensor_models::SensorModelConfig;
pub use simulator::{scene_by_name, RenderMode, SimConfig, Simulator};
pub use walk::{Walk, WalkConfig};

#[cfg(test)]
mod tests;
