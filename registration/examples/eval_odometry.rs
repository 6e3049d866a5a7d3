//! Evaluates the odometry on a real RGB-D sequence: ATE and RPE against its ground truth and
//! the time per frame.
//!
//! `cargo run --release -p registration --example eval_odometry -- <7scenes|tum|folder> <dir> [--frames N] [--out est.tum] [--geometric] [--verbose] [--no-coarse] [--gradient-step PX] [--kernel-fraction F] [--depth-scale S] [--focal F] [--depth-radial K] [--config odometry.toml]`

#[path = "../tests/support/datasets.rs"]
mod datasets;

use std::path::PathBuf;
use std::process::ExitCode;

use registration::odometry::{Odometry, OdometryConfig};
use sensors::trajectory::evaluate;
use sensors::Trajectory;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 3 {
        eprintln!("usage: eval_odometry <7scenes|tum|folder> <dir> [--frames N] [--out est.tum] [--geometric] [--verbose] [--no-coarse] [--gradient-step PX] [--kernel-fraction F] [--depth-scale S] [--focal F] [--depth-radial K] [--config odometry.toml]");
        return ExitCode::from(2);
    }
    let mut frames = usize::MAX;
    let mut out: Option<PathBuf> = None;
    let mut geometric = false;
    let mut verbose = false;
    let mut no_coarse = false;
    let mut gradient_step: Option<usize> = None;
    let mut kernel_fraction: Option<f64> = None;
    let mut depth_scale: Option<f32> = None;
    let mut focal_px: Option<f64> = None;
    let mut depth_radial_k = 0.0f32;
    let mut cfg = OdometryConfig::default();
    let mut it = args[3..].iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--frames" => frames = it.next().and_then(|s| s.parse().ok()).unwrap_or(usize::MAX),
            "--out" => out = it.next().map(PathBuf::from),
            "--geometric" => geometric = true,
            "--verbose" => verbose = true,
            "--no-coarse" => no_coarse = true,
            "--gradient-step" => gradient_step = it.next().and_then(|s| s.parse().ok()),
            "--kernel-fraction" => kernel_fraction = it.next().and_then(|s| s.parse().ok()),
            // Diagnostics of the data model: every depth times S; both focal lengths set to F px.
            "--depth-scale" => depth_scale = it.next().and_then(|s| s.parse().ok()),
            "--focal" => focal_px = it.next().and_then(|s| s.parse().ok()),
            // Every depth times 1 + K·r², r the distance from the principal point over the focal length.
            "--depth-radial" => depth_radial_k = it.next().and_then(|s| s.parse().ok()).unwrap_or(0.0),
            // An `OdometryConfig` in TOML (the `[odometry]` table's fields) replacing the defaults.
            "--config" => match it.next().map(|p| read_config(p)) {
                Some(Ok(c)) => cfg = c,
                Some(Err(e)) => {
                    eprintln!("error: {e}");
                    return ExitCode::from(2);
                }
                None => {
                    eprintln!("--config needs a file");
                    return ExitCode::from(2);
                }
            },
            other => {
                eprintln!("unknown argument {other}");
                return ExitCode::from(2);
            }
        }
    }
    let dir = PathBuf::from(&args[2]);
    let seq = match args[1].as_str() {
        "7scenes" => datasets::seven_scenes(&dir, frames),
        "tum" => datasets::tum_cubeslam(&dir, frames),
        "folder" => datasets::folder(&dir, frames),
        other => Err(format!("unknown dataset kind {other} (7scenes, tum or folder)")),
    };
    let mut seq = match seq {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(1);
        }
    };
    if let Some(s) = depth_scale {
        seq.depth_per_m /= s;
    }
    seq.depth_radial_k = depth_radial_k;
    if let Some(f) = focal_px {
        let c = &seq.camera;
        seq.camera = sensors::PinholeCamera::ideal(c.width, c.height, f, f, c.cx, c.cy);
    }
    let depth_only = seq.frames.iter().all(|f| f.1.is_none());
    if depth_only || geometric {
        cfg.loss.photometric_weight = 0.0;
    }
    if no_coarse {
        cfg.convergence.coarse_iterations = 0;
    }
    if let Some(s) = gradient_step {
        cfg.preprocess.gradient_step_px = s;
    }
    if let Some(k) = kernel_fraction {
        cfg.loss.geometric_kernel_fraction = k;
    }
    if seq.name.starts_with("tum") {
        // Keyframes 0.67 s apart: a wide first search.
        cfg.threshold.initial_m = 0.3;
        cfg.threshold.max_m = 0.5;
    }
    let lut = seq.camera.undistort_lut();
    let start = seq.ground_truth.world_from_rgb[0];
    let mut odo = match Odometry::with_start_pose(cfg, start) {
        // An exported simulated walk is tracked as `spectramap odometry` tracks the bag: with the
        // RGB camera, so the direct photometric term is on (its images are undistorted: the
        // folder's ideal camera is theirs).
        Ok(o) if args[1] == "folder" => o.with_camera(seq.camera.clone()),
        Ok(o) => o,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(1);
        }
    };
    let mut est = Trajectory::default();
    let mut times = Vec::new();
    let mut bad = 0;
    let mut unobservable = 0;
    let mut cpu_total = 0.0;
    for i in 0..seq.frames.len() {
        let cloud = match seq.cloud(&lut, i) {
            Ok(c) => c,
            Err(e) => {
                eprintln!("error: {e}");
                return ExitCode::from(1);
            }
        };
        let cpu0 = process_cpu_seconds();
        let r = odo.track(&cloud);
        if let (Some(a), Some(b)) = (cpu0, process_cpu_seconds()) {
            cpu_total += b - a;
        }
        times.push(r.seconds * 1e3);
        if verbose {
            let gt = seq.ground_truth.world_from_rgb[i];
            let err = (start.inverse() * r.world_from_rgb).translation.vector - (start.inverse() * gt).translation.vector;
            let icp = r.icp.as_ref().map(|x| {
                format!(
                    "fitness {:.3} rmse {:.4} it {} thr {:.3} pts {} degenerate {} std {:.2}mm unobservable {}",
                    x.fitness,
                    x.inlier_rmse,
                    x.iterations,
                    x.threshold_m,
                    x.points,
                    x.degenerate_directions.len(),
                    x.weakest_std_m * 1e3,
                    x.unobservable
                )
            });
            println!("{i} {:?} {} err {:.4} m {:.1} ms", r.quality, icp.unwrap_or_default(), err.norm(), r.seconds * 1e3);
        }
        if r.icp.as_ref().is_some_and(|x| x.unobservable) {
            unobservable += 1;
        }
        if !r.quality.is_good() {
            bad += 1;
            eprintln!("frame {i} ({}): {:?}", r.stamp, r.quality);
        }
        est.push(r.stamp, r.world_from_rgb);
    }
    if let Some(p) = &out {
        if let Err(e) = est.save(p) {
            eprintln!("error: {e}");
            return ExitCode::from(1);
        }
    }
    let mut sorted = times.clone();
    sorted.sort_by(|a, b| a.total_cmp(b));
    let median = sorted[sorted.len() / 2];
    let mean = times.iter().sum::<f64>() / times.len() as f64;
    match evaluate(&est, &seq.ground_truth, 1e-3) {
        Some(e) => println!(
            "{}: {} frames, {} not tracked, ATE RMSE {:.5} m (max {:.5}), RPE {:.5} m / {:.3} deg per frame, odometry {:.2} ms median, {:.2} ms mean per frame",
            seq.name, e.matched, bad, e.ate_rmse_m, e.ate_max_m, e.rpe_trans_rmse_m, e.rpe_rot_rmse_deg, median, mean
        ),
        None => println!("{}: too few frames matched the ground truth", seq.name),
    }
    println!("{unobservable} frames reported unobservable (pose std above [odometry.tracking] max_pose_std_m)");
    println!("odometry CPU time (all threads, from /proc/self/stat): {:.2} ms per frame", cpu_total * 1e3 / times.len().max(1) as f64);
    ExitCode::SUCCESS
}

/// User + system CPU time of this process (all threads) from `/proc/self/stat`, seconds, at
/// the kernel's 100 Hz tick; `None` off Linux.
fn process_cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the parenthesised command name; utime and stime are fields 14 and 15.
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let utime: f64 = f.get(11)?.parse().ok()?;
    let stime: f64 = f.get(12)?.parse().ok()?;
    Some((utime + stime) / 100.0)
}

/// An `OdometryConfig` from a TOML file (missing fields take their defaults).
fn read_config(path: &str) -> Result<OdometryConfig, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{path}: {e}"))?;
    toml::from_str(&text).map_err(|e| format!("{path}: {e}"))
}
