//! Traces the odometry frame by frame on a simulated walk: per frame the registration's quality,
//! the error of the prediction and of the estimate against the simulator's truth, so that a
//! failure can be seen where it starts.
//!
//! `cargo run --release -p registration --example trace_sim_odometry -- [--scene toilet|ward] [--frames N] [--seed S] [--geometric] [--photometric-weight W] [--direct-weight W] [--direct-kernel K] [--edge-margin PX] [--normal-radius PX] [--texture-gradient G] [--no-coarse] [--no-prior] [--no-noise] [--no-vignetting] [--duration S] [--fine-iterations N] [--start K] [--stop N] [--fast] [--cache DIR] [--out est.tum] [--export-frames DIR] [--quiet]`
//!
//! `--cache DIR` keeps each fused frame in `DIR` (raw little-endian arrays, one file per scene,
//! walk length, seed and frame) and reads it from there on later runs, so that the odometry alone can
//! be timed or profiled (`valgrind --tool=callgrind`) without the simulator's rendering;
//! `--stop N` tracks only the first N frames of the walk (whose speed is set by `--frames`);
//! `--start K` starts tracking at frame K from its true pose (frames before it are not rendered), so
//! that a failure deep into a long walk can be traced without the frames before it; `--fast`
//! renders as `spectramap simulate --fast` does (RGB-D ray cast at half resolution);
//! `--export-frames DIR` also writes every tracked frame, undistorted, with its true pose as a
//! frame folder (`tests/support/frame_folder.rs`), which `bench/odometry_peers.py --folder DIR`
//! and `eval_odometry folder DIR` read, so that other odometries run on the same frames.

#[path = "../tests/support/frame_folder.rs"]
mod frame_folder;

use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use nalgebra::Isometry3;
use registration::fusion::{FuseInput, Fuser, FusionConfig};
use registration::odometry::{Odometry, OdometryConfig};
use registration::FusedCloud;
use sensors::sim::simulator::{SimConfig, Simulator};
use sensors::trajectory::evaluate;
use sensors::Trajectory;

fn main() -> ExitCode {
    let mut sim_cfg = SimConfig { frames: 120, ..SimConfig::default() };
    let mut cfg = OdometryConfig::default();
    let mut quiet = false;
    let mut stop = usize::MAX;
    let mut start = 0usize;
    let mut cache: Option<PathBuf> = None;
    let mut out: Option<PathBuf> = None;
    let mut export: Option<PathBuf> = None;
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut it = args.iter();
    while let Some(a) = it.next() {
        let mut value = || it.next().cloned().unwrap_or_default();
        match a.as_str() {
            "--scene" => sim_cfg.scene = value(),
            "--frames" => sim_cfg.frames = value().parse().unwrap_or(120),
            "--seed" => sim_cfg.seed = value().parse().unwrap_or(1),
            "--geometric" => cfg.loss.photometric_weight = 0.0,
            "--photometric-weight" => cfg.loss.photometric_weight = value().parse().unwrap_or(0.05),
            "--direct-weight" => cfg.direct.weight = value().parse().unwrap_or(0.1),
            "--edge-margin" => cfg.direct.edge_margin_px = value().parse().unwrap_or(0),
            "--direct-kernel" => cfg.direct.kernel_scale = value().parse().unwrap_or(0.05),
            "--normal-radius" => cfg.preprocess.normal_radius_px = value().parse().unwrap_or(6),
            "--texture-gradient" => cfg.preprocess.min_texture_gradient = value().parse().unwrap_or(3.0),
            "--no-coarse" => cfg.convergence.coarse_iterations = 0,
            "--quiet" => quiet = true,
            "--stop" => stop = value().parse().unwrap_or(usize::MAX),
            "--start" => start = value().parse().unwrap_or(0),
            "--fast" => sim_cfg.render = sensors::sim::RenderMode::Fast,
            "--cache" => cache = Some(PathBuf::from(value())),
            "--out" => out = Some(PathBuf::from(value())),
            "--export-frames" => export = Some(PathBuf::from(value())),
            "--duration" => sim_cfg.walk_duration_s = value().parse().unwrap_or(0.0),
            "--no-noise" => {
                sim_cfg.sensors.depth_sigma_per_z2 = 0.0;
                sim_cfg.sensors.rgb_noise_counts = 0.0;
            }
            "--no-vignetting" => sim_cfg.sensors.rgb_vignetting = 0.0,
            "--no-prior" => {
                cfg.loss.prior_translation_weight = 0.0;
                cfg.loss.prior_rotation_weight = 0.0;
            }
            "--fine-iterations" => cfg.convergence.fine_iterations = value().parse().unwrap_or(15),
            // An `OdometryConfig` in TOML (the `[odometry]` table's fields) replacing the defaults;
            // flags after it still apply.
            "--config" => match read_config(&value()) {
                Ok(c) => cfg = c,
                Err(e) => {
                    eprintln!("error: {e}");
                    return ExitCode::from(2);
                }
            },
            other => {
                eprintln!("unknown argument {other}");
                return ExitCode::from(2);
            }
        }
    }
    let sim = match Simulator::new(sim_cfg.clone()) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(1);
        }
    };
    let mut fuser = match Fuser::new(sim.rig(), &FusionConfig::default()) {
        Ok(f) => f,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(1);
        }
    };
    let mut cloud = FusedCloud::default();
    let mut truth = Trajectory::default();
    if let Some(dir) = &export {
        if let Err(e) = frame_folder::create(dir, &sim.rig().rgb.camera) {
            eprintln!("error: {e}");
            return ExitCode::from(1);
        }
    }
    if let Some(n) = std::env::var("TRACE_ORACLE").ok().and_then(|v| v.parse::<usize>().ok()) {
        oracle(&sim, &mut fuser, n, &cfg);
        return ExitCode::SUCCESS;
    }
    let mut odo: Option<Odometry> = None;
    let mut est = Trajectory::default();
    let mut prev_gt: Option<Isometry3<f64>> = None;
    let mut prev_est: Option<Isometry3<f64>> = None;
    let mut bad = 0;
    let mut unobservable = 0;
    let mut ms = Vec::new();
    let mut cpu_s = 0.0;
    for i in start..sim_cfg.frames.min(stop) {
        let cached = cache.as_ref().map(|d| {
            let fast = if sim_cfg.render == sensors::sim::RenderMode::Fast { "_fast" } else { "" };
            d.join(format!("{}_{}_{}{fast}_{i:04}.cloud", sim_cfg.scene, sim_cfg.frames, sim_cfg.seed))
        });
        let rgbd = match cached.as_deref().and_then(|f| read_cloud(f).ok()) {
            Some(c) => {
                cloud = c;
                None
            }
            None => {
                let Some(rgbd) = sim.render_rgbd(i) else { break };
                if let Err(e) = fuser.fuse(FuseInput { rgbd: &rgbd, thermal: None, uv: None }, None, &mut cloud) {
                    eprintln!("frame {i}: {e}");
                    continue;
                }
                if let Some(f) = &cached {
                    if let Err(e) = write_cloud(f, &cloud) {
                        eprintln!("cannot cache {}: {e}", f.display());
                    }
                }
                Some(rgbd)
            }
        };
        let gt = sim.world_from_rgb(cloud.stamp);
        if let Some(dir) = &export {
            if let Err(e) = frame_folder::write_frame(dir, truth.stamps.len(), &sim.rig().rgb.camera, &cloud) {
                eprintln!("error: frame {i}: {e}");
                return ExitCode::from(1);
            }
            truth.push(cloud.stamp, gt);
        }
        if std::env::var("TRACE_PROJ").is_ok() && i == 0 {
            let cam = &sim.rig().rgb.camera;
            let w = cloud.width as usize;
            let mut worst = 0.0f64;
            for (k, p) in cloud.position.iter().enumerate().step_by(97) {
                if !p[2].is_finite() {
                    continue;
                }
                if let Some(uv) = cam.project(&nalgebra::Point3::new(p[0] as f64, p[1] as f64, p[2] as f64)) {
                    let e = ((uv.x - (k % w) as f64).powi(2) + (uv.y - (k / w) as f64).powi(2)).sqrt();
                    worst = worst.max(e);
                }
            }
            println!("    reprojection of the cloud's pixels: worst {worst:.3} px; distortion {:?}", cam.distortion);
        }
        if let (Some(rgbd), true) = (&rgbd, std::env::var("TRACE_DUMP").ok().and_then(|v| v.parse::<usize>().ok()) == Some(i)) {
            let img = &rgbd.color.image;
            let rgb: Vec<u8> = img.data.iter().flat_map(|p| *p).collect();
            let _ = image::RgbImage::from_raw(img.width, img.height, rgb).map(|im| im.save(format!("/tmp/frame_{i}.png")));
            let d = &rgbd.depth.image;
            let g: Vec<u8> =
                d.data.iter().map(|z| if z.is_finite() && *z > 0.0 { (255.0 - z * 80.0).clamp(0.0, 255.0) as u8 } else { 0 }).collect();
            let _ = image::GrayImage::from_raw(d.width, d.height, g).map(|im| im.save(format!("/tmp/depth_{i}.png")));
        }
        let o = odo.get_or_insert_with(|| {
            Odometry::with_start_pose(cfg.clone(), gt).expect("valid config").with_camera(sim.rig().rgb.camera.clone())
        });
        if std::env::var("TRACE_GRADIENTS").is_ok() && i % 10 == 5 {
            let pre = registration::odometry::preprocess::Preprocessor::new(cfg.preprocess.clone(), cfg.local_map.voxel_size_m, true);
            let f = pre.preprocess(&cloud);
            let mut g: Vec<f32> = f.map_points.iter().map(|p| p.gradient.norm()).collect();
            g.sort_by(|a, b| a.total_cmp(b));
            let q = |x: f64| g.get(((g.len() as f64 - 1.0) * x) as usize).copied().unwrap_or(0.0);
            println!(
                "    gradients of {} map points (per m): p50 {:.2} p90 {:.2} p99 {:.2} max {:.2}; register {} coarse {}",
                g.len(),
                q(0.5),
                q(0.9),
                q(0.99),
                q(1.0),
                f.register_points.len(),
                f.coarse_points.len()
            );
        }
        let cpu0 = process_cpu_seconds();
        let r = o.track(&cloud);
        if let (Some(a), Some(b)) = (cpu0, process_cpu_seconds()) {
            cpu_s += b - a;
        }
        ms.push(r.seconds * 1e3);
        if r.icp.as_ref().is_some_and(|x| x.unobservable) {
            unobservable += 1;
        }
        if !r.quality.is_good() {
            bad += 1;
        }
        if !quiet {
            let err = r.world_from_rgb.inverse() * gt;
            let rel = match (prev_est, prev_gt) {
                (Some(pe), Some(pg)) => (pe.inverse() * r.world_from_rgb).inverse() * (pg.inverse() * gt),
                _ => Isometry3::identity(),
            };
            let motion = prev_gt.map(|p| p.inverse() * gt).unwrap_or_else(Isometry3::identity);
            let icp = r
                .icp
                .as_ref()
                .map(|x| {
                    format!(
                        "fit {:.2} rmse {:.1}mm it {:2} thr {:.1}cm pts {} std {:.2}mm{} degen {}",
                        x.fitness,
                        x.inlier_rmse * 1e3,
                        x.iterations,
                        x.threshold_m * 1e2,
                        x.points,
                        x.weakest_std_m * 1e3,
                        if x.unobservable { " UNOBSERVABLE" } else { "" },
                        x.degenerate_directions
                            .iter()
                            .map(|d| format!(
                                "[{}{:.3}/{:.3}]",
                                if d.constrained_by_appearance { "+" } else { "-" },
                                d.eigenvalue_ratio,
                                d.full_ratio
                            ))
                            .collect::<Vec<_>>()
                            .join("")
                    )
                })
                .unwrap_or_default();
            println!(
                "{i:3} motion {:5.1}mm {:4.2}deg | err {:6.1}mm {:5.2}deg rel {:5.2}mm {:5.3}deg | {} {:?}",
                motion.translation.vector.norm() * 1e3,
                motion.rotation.angle().to_degrees(),
                err.translation.vector.norm() * 1e3,
                err.rotation.angle().to_degrees(),
                rel.translation.vector.norm() * 1e3,
                rel.rotation.angle().to_degrees(),
                icp,
                r.quality
            );
        }
        prev_gt = Some(gt);
        prev_est = Some(r.world_from_rgb);
        est.push(r.stamp, r.world_from_rgb);
    }
    if let Some(dir) = &export {
        if let Err(e) = truth.save(&dir.join("groundtruth.tum")) {
            eprintln!("error: {}: {e}", dir.join("groundtruth.tum").display());
            return ExitCode::from(1);
        }
    }
    if let Some(path) = &out {
        if let Err(e) = est.save(path) {
            eprintln!("cannot write {}: {e}", path.display());
        }
    }
    let tracked = ms.len();
    ms.sort_by(|a, b| a.total_cmp(b));
    println!("track CPU time (all threads, from /proc/self/stat): {:.2} ms per frame", cpu_s * 1e3 / tracked.max(1) as f64);
    match evaluate(&est, &sim.trajectory(), 1e-3) {
        Some(e) => println!(
            "{} {} frames seed {}: {bad} not tracked, {unobservable} unobservable, ATE RMSE {:.2} mm (max {:.2}), RPE {:.2} mm / {:.3} deg per frame, track {:.1} ms median",
            sim_cfg.scene,
            e.matched,
            sim_cfg.seed,
            e.ate_rmse_m * 1e3,
            e.ate_max_m * 1e3,
            e.rpe_trans_rmse_m * 1e3,
            e.rpe_rot_rmse_deg,
            ms.get(ms.len() / 2).copied().unwrap_or(0.0)
        ),
        None => println!("too few frames matched the truth"),
    }
    ExitCode::SUCCESS
}

/// Direct term alone between frames n-1 and n with the true poses: where does Gauss-Newton go
/// from the truth, and what is the energy there?
fn oracle(sim: &Simulator, fuser: &mut Fuser, n: usize, cfg: &OdometryConfig) {
    use registration::odometry::direct::{select_points, DirectReference, DirectTerm, ImagePyramid, Selection};
    use registration::odometry::kernel::Kernel;
    let mut clouds = Vec::new();
    for i in [n - 1, n] {
        let rgbd = sim.render_rgbd(i).expect("frame");
        let mut c = FusedCloud::default();
        fuser.fuse(FuseInput { rgbd: &rgbd, thermal: None, uv: None }, None, &mut c).expect("fuse");
        clouds.push(c);
    }
    let a = sim.world_from_rgb(clouds[0].stamp);
    let b = sim.world_from_rgb(clouds[1].stamp);
    let reference = DirectReference { pyramid: ImagePyramid::from_cloud(&clouds[0], 3).expect("pyramid"), world_from_rgb: a };
    let pyr = ImagePyramid::from_cloud(&clouds[1], 3).expect("pyramid");
    let pts = select_points(&clouds[1], &pyr, &Selection::new(&cfg.direct));
    let term = DirectTerm::new(
        &sim.rig().rgb.camera,
        &reference,
        &pts,
        1.0,
        Kernel::new(registration::odometry::config::KernelKind::GemanMcClure, cfg.direct.kernel_scale),
    );
    let mut pose = b;
    for level in [2usize, 1, 0] {
        for _ in 0..10 {
            let ne = term.linearize(&pose, level);
            let Some(c) = ne.h.cholesky() else { break };
            let dx = c.solve(&(-ne.b));
            pose = Isometry3::new(dx.fixed_rows::<3>(0).into_owned(), dx.fixed_rows::<3>(3).into_owned()) * pose;
        }
        let e = pose.inverse() * b;
        println!(
            "level {level}: {} points, moved from the truth by {:.2} mm {:.3} deg",
            pts.len(),
            e.translation.vector.norm() * 1e3,
            e.rotation.angle().to_degrees()
        );
    }
}

/// User + system CPU time of this process (all threads) from `/proc/self/stat`, seconds.
fn process_cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

/// Writes the fields of a fused cloud the odometry reads (raw little-endian arrays).
fn write_cloud(path: &Path, c: &FusedCloud) -> std::io::Result<()> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir)?;
    }
    let mut b: Vec<u8> = Vec::new();
    b.extend(c.width.to_le_bytes());
    b.extend(c.height.to_le_bytes());
    b.extend(c.stamp.0.to_le_bytes());
    let f32s = |b: &mut Vec<u8>, v: &mut dyn Iterator<Item = f32>| v.for_each(|x| b.extend(x.to_le_bytes()));
    f32s(&mut b, &mut c.position.iter().flatten().copied());
    f32s(&mut b, &mut c.normal.iter().flatten().copied());
    b.extend(c.rgb.iter().flatten());
    f32s(&mut b, &mut c.temperature.iter().copied());
    f32s(&mut b, &mut c.uv.iter().copied());
    f32s(&mut b, &mut c.uv_score.iter().copied());
    b.extend(&c.flags);
    std::fs::File::create(path)?.write_all(&b)
}

/// Reads a cloud written by [`write_cloud`].
fn read_cloud(path: &Path) -> std::io::Result<FusedCloud> {
    let mut b = Vec::new();
    std::fs::File::open(path)?.read_to_end(&mut b)?;
    let bad = || std::io::Error::new(std::io::ErrorKind::InvalidData, format!("{}: truncated cloud", path.display()));
    let mut at = 0usize;
    let mut take = |n: usize| -> std::io::Result<&[u8]> {
        let s = b.get(at..at + n).ok_or_else(bad)?;
        at += n;
        Ok(s)
    };
    let u32_of = |s: &[u8]| u32::from_le_bytes([s[0], s[1], s[2], s[3]]);
    let width = u32_of(take(4)?);
    let height = u32_of(take(4)?);
    let st = take(8)?;
    let stamp = i64::from_le_bytes([st[0], st[1], st[2], st[3], st[4], st[5], st[6], st[7]]);
    let n = width as usize * height as usize;
    let floats = |s: &[u8]| -> Vec<f32> { s.chunks_exact(4).map(|q| f32::from_le_bytes([q[0], q[1], q[2], q[3]])).collect() };
    let triples = |v: Vec<f32>| -> Vec<[f32; 3]> { v.chunks_exact(3).map(|q| [q[0], q[1], q[2]]).collect() };
    let position = triples(floats(take(12 * n)?));
    let normal = triples(floats(take(12 * n)?));
    let rgb = take(3 * n)?.chunks_exact(3).map(|q| [q[0], q[1], q[2]]).collect();
    let temperature = floats(take(4 * n)?);
    let uv = floats(take(4 * n)?);
    let uv_score = floats(take(4 * n)?);
    let flags = take(n)?.to_vec();
    Ok(FusedCloud {
        width,
        height,
        stamp: sensors::Stamp(stamp),
        position,
        normal,
        rgb,
        temperature,
        uv,
        uv_score,
        flags,
        ..FusedCloud::default()
    })
}

/// An `OdometryConfig` from a TOML file (missing fields take their defaults).
fn read_config(path: &str) -> Result<OdometryConfig, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{path}: {e}"))?;
    toml::from_str(&text).map_err(|e| format!("{path}: {e}"))
}
