//! # sensors
//!
//! The rig and what it records: camera models (pinhole + OpenCV radial-tangential distortion),
//! the multispectral rig (RGB reference, thermal, UV), typed frames with capture stamps, time
//! sync, logs (ROS 2 bags in MCAP, TUM-style dataset folders), trajectories, and the simulator.
//!
//! Conventions: ROS optical frames (z forward, x right, y down); poses named `a_from_b`;
//! metres, kelvin and seconds.

pub mod board;
pub mod camera;
pub mod dataset;
pub mod error;
pub mod frames;
pub mod fsutil;
pub mod log;
pub mod rig;
pub mod sim;
pub mod source;
pub mod stamp;
pub mod sync;
pub mod trajectory;

pub use board::{Board, Pattern};
pub use camera::{Distortion, PinholeCamera, UndistortLut, UndistortMap};
pub use error::{Result, SensorError};
pub use frames::{ColorFrame, DepthFrame, Image, RgbdFrame, SensorMessage, SyncedFrame, ThermalFrame, UvFrame};
pub use rig::{Rig, RigCamera, Spectrum};
pub use source::{FrameSource, VecSource};
pub use stamp::Stamp;
pub use trajectory::{Trajectory, TrajectoryError};
