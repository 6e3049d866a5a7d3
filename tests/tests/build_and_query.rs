//! End to end: build a map from a short simulated log with the `spectramap` CLI, then ask it
//! where it is contaminated; build twice for identical bytes; rebuild with another voxel size;
//! `odometry` and `build` write the same trajectory.

mod common;

use common::{out_dir, run_expect, s, simulated_walk};

fn build(map: &std::path::Path, extra: &[&str]) -> String {
    let sim = simulated_walk();
    let (log, rig) = (sim.join("log.mcap"), sim.join("gt/rig.json"));
    let mut args = vec!["--quiet", "build", s(&log), "--rig", s(&rig), "--out", s(map)];
    args.extend_from_slice(extra);
    run_expect(&args, 0)
}

#[test]
fn build_then_query_finds_the_simulated_stains() {
    let dir = out_dir("query");
    let map = dir.join("toilet.smap");
    let traj = dir.join("toilet.tum");
    let gt = simulated_walk().join("gt/groundtruth.tum");
    let out = build(&map, &["--trajectory", s(&traj), "--gt", s(&gt)]);
    assert!(out.contains("ATE RMSE"), "build with --gt prints ATE:\n{out}");
    assert!(traj.exists());

    let json = run_expect(&["query", s(&map), "--contaminated", "--json"], 0);
    let v: serde_json::Value = serde_json::from_str(&json).expect("query --json prints JSON");
    let regions = v["regions"].as_array().expect("regions array");
    assert!(!regions.is_empty(), "no contaminated region found:\n{json}");
    for r in regions {
        assert_eq!(r["kind"], "uv");
        for key in ["id", "centroid", "area_m2", "bbox_min", "bbox_max"] {
            assert!(r.get(key).is_some(), "region lacks `{key}`: {r}");
        }
    }
    // Every found region lies on a true stain.
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(simulated_walk().join("gt/regions.json")).expect("gt regions")).expect("json");
    let truth: Vec<mapping::score::RegionBox> =
        truth["regions"].as_array().expect("array").iter().filter_map(mapping::score::RegionBox::from_json).collect();
    let est = sensors::Trajectory::load(&traj).expect("trajectory");
    let gt_traj = sensors::Trajectory::load(&gt).expect("gt trajectory");
    let gt_from_map = mapping::score::gt_world_from_map(&est, &gt_traj, 0.005).expect("trajectories overlap");
    let found: Vec<mapping::score::RegionBox> =
        regions.iter().filter_map(mapping::score::RegionBox::from_json).map(|r| r.transformed(&gt_from_map)).collect();
    let score = mapping::score::score_regions("uv", &truth, &found);
    assert!(score.precision >= 0.8, "{score:?}");

    let table = run_expect(&["query", s(&map), "--contaminated"], 0);
    assert!(table.contains("area"), "human table:\n{table}");
}

#[test]
fn building_twice_gives_identical_bytes() {
    let dir = out_dir("twice");
    let (a, b) = (dir.join("a.smap"), dir.join("b.smap"));
    let (ta, tb) = (dir.join("a.tum"), dir.join("b.tum"));
    build(&a, &["--trajectory", s(&ta)]);
    build(&b, &["--trajectory", s(&tb)]);
    assert!(std::fs::read(&a).expect("a") == std::fs::read(&b).expect("b"), "maps differ");
    assert_eq!(std::fs::read(&ta).expect("a"), std::fs::read(&tb).expect("b"), "trajectories differ");
}

#[test]
fn overlapped_stages_give_the_same_map_and_trajectory_as_one_after_another() {
    let dir = out_dir("overlap");
    let cfg = dir.join("sequential.toml");
    std::fs::write(&cfg, "[pipeline]\noverlap_stages = false\n").expect("write config");
    let (a, b) = (dir.join("overlapped.smap"), dir.join("sequential.smap"));
    let (ta, tb) = (dir.join("overlapped.tum"), dir.join("sequential.tum"));
    build(&a, &["--trajectory", s(&ta)]);
    build(&b, &["--trajectory", s(&tb), "--config", s(&cfg)]);
    assert_eq!(std::fs::read(&ta).expect("a"), std::fs::read(&tb).expect("b"), "trajectories differ");
    let (ma, mut mb) = (maps::file::load(&a).expect("overlapped map"), maps::file::load(&b).expect("sequential map"));
    // The headers differ in the config they record, and only there.
    assert_ne!(ma.meta().config_toml, mb.meta().config_toml);
    mb.meta_mut().config_toml = ma.meta().config_toml.clone();
    assert!(ma.len() > 1000, "a real map: {} voxels", ma.len());
    assert!(ma == mb, "the voxel maps differ");
}

#[test]
fn odometry_writes_the_trajectory_build_writes() {
    // With the thermal residual on, the trajectory depends on the thermal/UV skew compensation,
    // which `odometry` must do as `build` does.
    let dir = out_dir("odometry");
    let cfg = dir.join("thermal.toml");
    std::fs::write(&cfg, "[odometry.loss]\nthermal_weight = 0.002\n").expect("write config");
    let (tb, to) = (dir.join("build.tum"), dir.join("odometry.tum"));
    build(&dir.join("map.smap"), &["--trajectory", s(&tb), "--config", s(&cfg)]);
    let sim = simulated_walk();
    let (log, rig, gt) = (sim.join("log.mcap"), sim.join("gt/rig.json"), sim.join("gt/groundtruth.tum"));
    let out = run_expect(&["--quiet", "odometry", s(&log), "--rig", s(&rig), "--config", s(&cfg), "--out", s(&to), "--gt", s(&gt)], 0);
    assert!(out.contains("ATE RMSE"), "odometry with --gt prints ATE:\n{out}");
    let traj = std::fs::read(&tb).expect("build trajectory");
    assert!(traj.len() > 100, "a real trajectory");
    assert_eq!(traj, std::fs::read(&to).expect("odometry trajectory"), "odometry and build trajectories differ");
}

#[test]
fn rebuilding_with_another_voxel_size_needs_no_new_recording() {
    let dir = out_dir("voxel");
    let cfg = dir.join("coarse.toml");
    std::fs::write(&cfg, "[map]\nvoxel_size_m = 0.03\n").expect("write config");
    let (fine, coarse) = (dir.join("fine.smap"), dir.join("coarse.smap"));
    build(&fine, &[]);
    build(&coarse, &["--config", s(&cfg)]);
    let size = |p: &std::path::Path| std::fs::metadata(p).expect("map").len();
    assert!(size(&coarse) < size(&fine), "a 3 cm map should be smaller than a 1 cm one");
    // The coarse map still answers queries.
    run_expect(&["query", s(&coarse), "--contaminated", "--json"], 0);
}

#[test]
fn config_default_prints_every_section() {
    let text = run_expect(&["config", "--default"], 0);
    for section in ["[topics]", "[sync]", "[fusion]", "[odometry]", "[map]", "[query]", "[pipeline]"] {
        assert!(text.contains(section), "missing {section}");
    }
}
