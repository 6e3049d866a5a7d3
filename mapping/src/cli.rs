//! The `spectramap` command line: one subcommand per task, each in `commands/`.

use std::ffi::OsString;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

use crate::commands;
use crate::exit;

/// spectramap: a room-scale 3D map of what eyes cannot see (UV-fluorescent and heat traces),
/// from an RGB-D + thermal + UV rig.
#[derive(Debug, Parser)]
#[command(name = "spectramap", version, about, long_about = None)]
pub struct Cli {
    /// Print only errors and the final result (no progress bar).
    #[arg(long, global = true)]
    pub quiet: bool,
    /// The task.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Describe a recording: topics, encodings, rates, and how the sync would pair frames.
    Info(commands::info::Args),
    /// Simulate a walk through a room and a calibration set, with ground truth.
    Simulate(commands::simulate::Args),
    /// Calibrate the rig from circle-grid board images.
    Calibrate(commands::calibrate::Args),
    /// Fuse one RGB-D frame with thermal and UV into a coloured point cloud.
    Fuse(commands::fuse::Args),
    /// Track a log with ICP odometry and write the trajectory.
    Odometry(commands::odometry::Args),
    /// Build a multispectral voxel map from a log.
    Build(commands::build::Args),
    /// Ask a map where it is contaminated, where heat traces are, and what was not observed.
    Query(commands::query::Args),
    /// Export a map as PLY, MCAP (Foxglove) or CSV.
    Export(commands::export::Args),
    /// Render a picture of a map with its regions.
    Render(commands::render::Args),
    /// Print the default configuration (spectramap.toml), every field documented.
    Config(commands::config::Args),
    /// Simulate, calibrate, build, query and report, in one command.
    Demo(commands::demo::Args),
}

/// Runs the tool on command-line arguments (the first is the program name) and returns its exit code.
pub fn run<I, T>(args: I) -> ExitCode
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    let cli = match Cli::try_parse_from(args) {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            return ExitCode::from(if e.use_stderr() { exit::USAGE } else { exit::OK });
        }
    };
    init_logging(cli.quiet);
    match dispatch(cli) {
        Ok(code) => ExitCode::from(code),
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(exit::FAILED)
        }
    }
}

/// Runs a parsed command; returns the exit code on success.
pub fn dispatch(cli: Cli) -> anyhow::Result<u8> {
    let quiet = cli.quiet;
    match cli.command {
        Command::Info(a) => commands::info::run(a, quiet),
        Command::Simulate(a) => commands::simulate::run(a, quiet),
        Command::Calibrate(a) => commands::calibrate::run(a, quiet),
        Command::Fuse(a) => commands::fuse::run(a, quiet),
        Command::Odometry(a) => commands::odometry::run(a, quiet),
        Command::Build(a) => commands::build::run(a, quiet),
        Command::Query(a) => commands::query::run(a, quiet),
        Command::Export(a) => commands::export::run(a, quiet),
        Command::Render(a) => commands::render::run(a, quiet),
        Command::Config(a) => commands::config::run(a, quiet),
        Command::Demo(a) => commands::demo::run(a, quiet),
    }
}

fn init_logging(quiet: bool) {
    let default = if quiet { "error" } else { "warn" };
    let filter =
        tracing_subscriber::EnvFilter::try_from_env("SPECTRAMAP_LOG").unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    let _ = tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).with_target(false).try_init();
}
