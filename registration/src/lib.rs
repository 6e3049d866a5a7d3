//! # registration
//!
//! Cross-spectral alignment and fusion of one RGB-D + thermal + UV frame into a
//! [`FusedCloud`] (the paper's eqs. 1-7, with visibility and motion compensation), and ICP
//! odometry of fused clouds against a local map.

pub mod cloud;
pub mod fusion;
mod huge_pages;
pub mod odometry;
pub mod ply;

pub use cloud::{flags, FusedCloud};
