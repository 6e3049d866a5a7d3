//! One file per `spectramap` subcommand: its clap `Args` (with an example in `--help`) and `run`.

pub mod build;
pub mod calibrate;
pub mod config;
pub mod demo;
pub mod export;
pub mod fuse;
pub mod info;
pub mod inputs;
pub mod odometry;
pub mod query;
pub mod render;
pub mod simulate;
