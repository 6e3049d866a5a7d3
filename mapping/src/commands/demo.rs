//! `spectramap demo`: on a fresh clone, in one command: simulate a walk and a calibration set,
//! calibrate the rig from the simulated board images, build the map from the simulated log with
//! that calibrated rig, query contaminated regions and heat traces, export and render, and score
//! every stage against the simulator's ground truth.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use clap::Parser;
use sensors::{Rig, Trajectory};

use crate::build_map::{build_map, BuildInput};
use crate::cli::{dispatch, Cli};
use crate::config::SpectramapConfig;
use crate::exit;
use crate::score::{calibration_errors, observed_share, score_observed_regions, CameraError, RegionBox, RegionScore, TruthRow};

/// Arguments of `spectramap demo`.
#[derive(Debug, clap::Args)]
#[command(after_help = "Example:\n  cargo run --release -- demo\n  spectramap demo --scene ward --out maps/ward --frames 200")]
pub struct Args {
    /// The room to simulate: `toilet` or `ward`.
    #[arg(long, default_value = "toilet")]
    pub scene: String,
    /// Output folder (the simulated data, the map, exports, renders and report.md).
    #[arg(long, default_value = "maps/demo")]
    pub out: PathBuf,
    /// RGB-D frames of the walk (30 Hz).
    #[arg(long, default_value_t = 240)]
    pub frames: usize,
    /// Calibration-board views.
    #[arg(long, default_value_t = 25)]
    pub calib_views: usize,
    /// Seed of the simulation.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

/// One stage's wall-clock time.
struct Stage {
    name: &'static str,
    seconds: f64,
}

/// Runs a `spectramap` subcommand in-process, exactly as the command line would.
fn cli(args: &[&str], quiet: bool) -> anyhow::Result<u8> {
    let mut argv = vec!["spectramap"];
    if quiet {
        argv.push("--quiet");
    }
    argv.extend_from_slice(args);
    let parsed = Cli::try_parse_from(&argv).map_err(|e| anyhow::anyhow!("internal command line {argv:?}: {e}"))?;
    dispatch(parsed)
}

fn p(path: &Path) -> &str {
    path.to_str().unwrap_or("")
}

/// Runs `spectramap demo`.
pub fn run(args: Args, quiet: bool) -> anyhow::Result<u8> {
    let t_all = Instant::now();
    let out = &args.out;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let sim_dir = out.join("sim");
    let mut stages = Vec::new();
    let say = |msg: &str| {
        if !quiet {
            eprintln!("demo: {msg}");
        }
    };

    // 1. Simulate the walk and the calibration set.
    say(&format!("simulating {} frames of the {} and {} board views", args.frames, args.scene, args.calib_views));
    let t = Instant::now();
    let (frames, views, seed) = (args.frames.to_string(), args.calib_views.to_string(), args.seed.to_string());
    cli(&["simulate", "--scene", &args.scene, "--frames", &frames, "--seed", &seed, "--calib-views", &views, "--out", p(&sim_dir)], true)?;
    stages.push(Stage { name: "simulate", seconds: t.elapsed().as_secs_f64() });

    // 2. Calibrate the rig from the simulated board images.
    say("calibrating the rig from the board images");
    let t = Instant::now();
    let rig_path = out.join("rig.json");
    let calib = sim_dir.join("calib");
    cli(
        &[
            "calibrate",
            "--board",
            p(&calib.join("board.json")),
            "--rgb",
            p(&calib.join("rgb")),
            "--thermal",
            p(&calib.join("thermal")),
            "--uv",
            p(&calib.join("uv")),
            "--out",
            p(&rig_path),
            "--report",
            p(&out.join("calibration")),
        ],
        true,
    )?;
    stages.push(Stage { name: "calibrate", seconds: t.elapsed().as_secs_f64() });
    let rig = Rig::load(&rig_path)?;
    let true_rig = Rig::load(&sim_dir.join("gt/rig.json"))?;
    let calib_errors = calibration_errors(&rig, &true_rig);

    // 3. Build the map from the log with the calibrated rig.
    say("building the map");
    let t = Instant::now();
    let config = SpectramapConfig::default();
    let (map, traj, summary) = build_map(&BuildInput { log: sim_dir.join("log.mcap"), progress: !quiet }, &rig, &config)?;
    let map_path = out.join("map.smap");
    maps::file::save(&map, &map_path)?;
    traj.save(&out.join("trajectory.tum"))?;
    stages.push(Stage { name: "build", seconds: t.elapsed().as_secs_f64() });
    let gt_traj = Trajectory::load(&sim_dir.join("gt/groundtruth.tum"))?;
    let ate = sensors::trajectory::evaluate(&traj, &gt_traj, 0.005);

    // 4. Query contaminated regions and heat traces; score them against the true regions.
    say("querying contaminated regions and heat traces");
    let t = Instant::now();
    let mut regions = maps::query::contaminated(&map, &config.query);
    regions.extend(maps::query::heat(&map, &config.query));
    let coverage = maps::query::coverage(&map, &config.query);
    // The map's world is the first camera frame; the truth's is the room's.
    let gt_from_map = crate::score::gt_world_from_map(&traj, &gt_traj, 0.005).unwrap_or_else(nalgebra::Isometry3::identity);
    let found: Vec<RegionBox> = regions
        .iter()
        .filter_map(|r| serde_json::to_value(r).ok())
        .filter_map(|v| RegionBox::from_json(&v))
        .map(|r| r.transformed(&gt_from_map))
        .collect();
    let truth_json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(sim_dir.join("gt/regions.json"))?)?;
    let truth: Vec<RegionBox> = truth_json["regions"].as_array().into_iter().flatten().filter_map(RegionBox::from_json).collect();
    let shares: Vec<f64> = truth.iter().map(|t| observed_share(&map, t, &gt_from_map, config.query.min_observations)).collect();
    let (uv_score, uv_rows) = score_observed_regions("uv", &truth, &shares, &found);
    let (heat_score, heat_rows) = score_observed_regions("heat", &truth, &shares, &found);
    let scores = [uv_score, heat_score];
    let truth_rows: Vec<TruthRow> = uv_rows.into_iter().chain(heat_rows).collect();
    std::fs::write(out.join("regions.json"), serde_json::to_string_pretty(&serde_json::json!({ "regions": regions }))?)?;
    stages.push(Stage { name: "query", seconds: t.elapsed().as_secs_f64() });

    // 5. Exports and renders people can look at.
    say("exporting PLY and rendering PNGs");
    let t = Instant::now();
    for mode in ["rgb", "rgb-thermal-uv"] {
        cli(&["export", p(&map_path), "--ply", p(&out.join(format!("map_{mode}.ply"))), "--mode", mode], true)?;
    }
    cli(&["export", p(&map_path), "--regions-csv", p(&out.join("regions.csv"))], true)?;
    for view in ["top", "perspective"] {
        cli(
            &["render", p(&map_path), "--out", p(&out.join(format!("render_{view}.png"))), "--view", view, "--mode", "rgb-thermal-uv"],
            true,
        )?;
    }
    stages.push(Stage { name: "export", seconds: t.elapsed().as_secs_f64() });

    let total = t_all.elapsed().as_secs_f64();
    let report = report_md(&args, &calib_errors, ate.as_ref(), (&scores, &truth_rows), &summary, &coverage, &stages, total, regions.len());
    std::fs::write(out.join("report.md"), &report)?;
    print!("{}", summary_text(&calib_errors, ate.as_ref(), &scores, &summary, total, out));
    Ok(if summary.partial { exit::PARTIAL } else { exit::OK })
}

fn summary_text(
    calib: &[CameraError],
    ate: Option<&sensors::TrajectoryError>,
    scores: &[RegionScore],
    s: &crate::build_map::BuildSummary,
    total: f64,
    out: &Path,
) -> String {
    let mut t = String::from("spectramap demo — every stage scored against the simulator's ground truth\n");
    for c in calib {
        t += &format!(
            "  calibration {:<7} focal {:.2} %  principal point {:.2} px  translation {:.2} mm  rotation {:.3} deg\n",
            c.camera, c.focal_error_pct, c.principal_point_error_px, c.translation_error_mm, c.rotation_error_deg
        );
    }
    match ate {
        Some(e) => {
            t += &format!("  odometry    ATE {:.1} mm over {} frames ({:.1} frames/s build)\n", 1e3 * e.ate_rmse_m, e.matched, s.fps())
        }
        None => t += "  odometry    ATE not available (too few poses matched)\n",
    }
    for r in scores {
        t += &format!(
            "  regions {:<4} {} found; {} of {} true ones observed: precision {:.2}, recall {:.2}, median area error {:.0} %\n",
            r.kind, r.found, r.scored, r.truth, r.precision, r.recall, r.median_area_error_pct
        );
    }
    t += &format!("  {} voxels; {:.1} s in all; outputs and report.md in {}\n", s.voxels, total, out.display());
    t
}

fn report_md(
    args: &Args,
    calib: &[CameraError],
    ate: Option<&sensors::TrajectoryError>,
    (scores, truth_rows): (&[RegionScore], &[TruthRow]),
    s: &crate::build_map::BuildSummary,
    coverage: &maps::query::Coverage,
    stages: &[Stage],
    total: f64,
    n_regions: usize,
) -> String {
    let mut m = format!(
        "# spectramap demo: {} (seed {}, {} frames)\n\nProduced by `spectramap demo --scene {} --frames {} --seed {}`. \
         Everything here was computed from the simulated recording (`sim/log.mcap`) and board images (`sim/calib/`), \
         with the rig calibrated from those images; `sim/gt/` holds the truth it is scored against.\n\n",
        args.scene, args.seed, args.frames, args.scene, args.frames, args.seed
    );
    m += "## Calibration (rig.json vs sim/gt/rig.json)\n\n| camera | focal error % | principal point error px | translation error mm | rotation error deg |\n|---|---|---|---|---|\n";
    for c in calib {
        m += &format!(
            "| {} | {:.3} | {:.2} | {:.2} | {:.3} |\n",
            c.camera, c.focal_error_pct, c.principal_point_error_px, c.translation_error_mm, c.rotation_error_deg
        );
    }
    m += "\n## Odometry (trajectory.tum vs sim/gt/groundtruth.tum)\n\n";
    match ate {
        Some(e) => {
            m += &format!(
                "ATE RMSE {:.2} mm (max {:.2} mm) over {} poses after a rigid alignment; RPE {:.2} mm and {:.3} deg per frame.\n",
                1e3 * e.ate_rmse_m,
                1e3 * e.ate_max_m,
                e.matched,
                1e3 * e.rpe_trans_rmse_m,
                e.rpe_rot_rmse_deg
            )
        }
        None => m += "Too few poses matched the ground truth to score.\n",
    }
    m += &format!(
        "\n{} frames, {} integrated, {} tracking losses; {} voxels ({:.1} MB in memory).\n",
        s.frames,
        s.integrated,
        s.losses.len(),
        s.voxels,
        s.map_bytes as f64 / 1e6
    );
    m += "\n## Regions (regions.json vs sim/gt/regions.json)\n\nA found region matches a true one when its centroid lies inside the true region's box grown by 5 cm. \
          Recall and area error count the true regions the map observed (at least half of their box's face in voxel-sized cells that the camera saw in \
          `min_observations` frames), not warm fixtures (whose far sides are never seen); precision counts every found region. \
          The same rule as `cargo test -p maps --test simulated`.\n\n\
          | kind | true | observed (scored) | found | precision | recall | median area error % |\n|---|---|---|---|---|---|---|\n";
    for r in scores {
        m += &format!(
            "| {} | {} | {} | {} | {:.2} | {:.2} | {:.0} |\n",
            r.kind, r.truth, r.scored, r.found, r.precision, r.recall, r.median_area_error_pct
        );
    }
    m += "\n| true region | kind | label | true cm² | observed % | found regions | found cm² | area error % | scored |\n|---|---|---|---|---|---|---|---|---|\n";
    for t in truth_rows {
        let err =
            if t.found_regions > 0 { format!("{:+.0}", 100.0 * (t.found_area_m2 - t.true_area_m2) / t.true_area_m2) } else { "-".into() };
        m += &format!(
            "| {} | {} | {} | {:.1} | {:.0} | {} | {:.1} | {} | {} |\n",
            t.id,
            t.kind,
            t.label,
            t.true_area_m2 * 1e4,
            100.0 * t.observed_share,
            t.found_regions,
            t.found_area_m2 * 1e4,
            err,
            if t.scored {
                "yes"
            } else if t.label == "warm_fixture" {
                "no (fixture)"
            } else {
                "no (not observed)"
            }
        );
    }
    m += &format!(
        "\n{n_regions} regions in all. Coverage: {:.2} m² of mapped surface, {:.0} % observed by the thermal camera, {:.0} % by the UV camera; \
         {} unobserved patches (`spectramap query map.smap --coverage`).\n",
        coverage.surface_m2,
        coverage.thermal_percent,
        coverage.uv_percent,
        coverage.regions.len()
    );
    m += "\n## Files\n\n- `map.smap`: the voxel map (`spectramap query maps/demo/map.smap --contaminated`)\n- `trajectory.tum`: the rig's path\n\
          - `map_rgb.ply`, `map_rgb-thermal-uv.ply`: voxel centroids with statistics (CloudCompare, Open3D)\n\
          - `render_top.png`, `render_perspective.png`: the map with regions outlined\n- `regions.json`, `regions.csv`: the regions\n\
          - `calibration/`: detection overlays, residuals, coverage and `report.json`\n\n";
    m += "## Time\n\n| stage | seconds |\n|---|---|\n";
    for st in stages {
        m += &format!("| {} | {:.1} |\n", st.name, st.seconds);
    }
    m += &format!("| total | {total:.1} |\n");
    m
}
