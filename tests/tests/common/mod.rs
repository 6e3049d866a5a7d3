//! Shared helpers of the end-to-end tests: run the real `spectramap` binary, make a small
//! simulated recording once per test binary.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

/// The `spectramap` CLI under test.
pub fn spectramap() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_spectramap-under-test"));
    c.env("SPECTRAMAP_LOG", "warn");
    c
}

/// Runs the CLI with `args`, returning its output (any exit code).
pub fn run(args: &[&str]) -> Output {
    spectramap().args(args).output().expect("the CLI binary runs")
}

/// Runs the CLI and asserts it exited with `code`; returns stdout.
pub fn run_expect(args: &[&str], code: i32) -> String {
    let out = run(args);
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(code), "spectramap {args:?}\nstdout:\n{stdout}\nstderr:\n{stderr}");
    stdout
}

/// A path as &str (test paths are UTF-8).
pub fn s(p: &Path) -> &str {
    p.to_str().expect("UTF-8 test path")
}

/// Frames of the shared simulated walk: enough to see the stains near the bowl from several views.
pub const SIM_FRAMES: usize = 45;

/// A short simulated toilet walk, made once per test binary: `DIR/log.mcap`, `DIR/gt/...`.
pub fn simulated_walk() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("spectramap-e2e-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let frames = SIM_FRAMES.to_string();
        run_expect(
            &["--quiet", "simulate", "--scene", "toilet", "--frames", &frames, "--seed", "7", "--calib-views", "0", "--out", s(&dir)],
            0,
        );
        dir
    })
}

/// A fresh temporary folder for one test's outputs.
pub fn out_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("spectramap-e2e-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}
