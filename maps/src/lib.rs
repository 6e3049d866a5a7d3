//! # maps
//!
//! The multispectral voxel map: per-voxel geometry, temperature and UV-highlight statistics,
//! its `.smap` file format, queries for contamination, heat and coverage, and exports.
//!
//! Storage ([`map::VoxelMap`] of [`block::Block`]s of [`voxel::Voxel`]s) is apart from the code
//! that writes into it ([`integrate::Integrator`]), from persistence ([`file`]), and from what
//! reads it ([`query`], [`export`], [`render`]). Coordinates are metres in the map's world frame
//! (the first RGB camera frame unless a pose says otherwise; ROS optical axes).

pub mod block;
pub mod colour;
pub mod error;
pub mod export;
mod fastmath;
pub mod file;
pub mod half8;
pub mod hash;
pub mod integrate;
mod locate;
pub mod lookup;
pub mod map;
pub mod query;
pub mod render;
pub mod voxel;

pub use block::{Block, BlockIndex, VoxelIndex};
pub use colour::ColorMode;
pub use error::{MapError, Result};
pub use integrate::{IntegrationStats, Integrator};
pub use map::{MapConfig, MapMeta, VoxelMap};
pub use query::{QueryConfig, Region, RegionKind, Surface};
pub use render::{RenderConfig, View};
pub use voxel::{ThermalStats, UvStats, Voxel};
