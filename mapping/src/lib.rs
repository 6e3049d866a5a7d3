//! # mapping
//!
//! The product a user runs: the pipeline that turns a log into a multispectral voxel map
//! (sync -> fuse -> track -> integrate) and the `spectramap` command-line tool.

pub mod cli;
pub mod commands;
pub mod exit;
pub mod score;
