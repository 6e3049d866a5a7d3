//! # mapping
//!
//! The product a user runs: the pipeline that turns a log into a multispectral voxel map
//! (sync -> fuse -> track -> integrate) and the `spectramap` command-line tool.

pub mod build_map;
pub mod cli;
pub mod commands;
pub mod config;
pub mod exit;
pub mod motion;
pub mod overlap;
pub mod pipeline;
pub mod score;
pub mod toml_doc;
