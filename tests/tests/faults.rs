//! Bad input and faults, end to end: cut-off and corrupted bags, hostile frames, broken rig,
//! config and map files. Each gives a clear message, no panic, and nothing saved is lost.

mod common;

use common::{out_dir, run, run_expect, s, simulated_walk};
use sensors::log::{BagSource, BagWriter, Topics};
use sensors::{FrameSource, SensorMessage, Stamp};

fn stderr_of(args: &[&str]) -> (Option<i32>, String, String) {
    let out = run(args);
    (out.status.code(), String::from_utf8_lossy(&out.stdout).into_owned(), String::from_utf8_lossy(&out.stderr).into_owned())
}

fn rig() -> std::path::PathBuf {
    simulated_walk().join("gt/rig.json")
}

#[test]
fn a_bag_cut_off_mid_chunk_still_builds_a_map_and_says_partial() {
    let dir = out_dir("cut");
    let bytes = std::fs::read(simulated_walk().join("log.mcap")).expect("log");
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).expect("write");
    let map = dir.join("cut.smap");
    let (code, stdout, stderr) = stderr_of(&["--quiet", "build", s(&cut), "--rig", s(&rig()), "--out", s(&map)]);
    assert_eq!(code, Some(mapping::exit::PARTIAL as i32), "stdout:\n{stdout}\nstderr:\n{stderr}");
    assert!(map.exists(), "the map of what could be read is saved");
    assert!(format!("{stdout}{stderr}").contains("byte "), "the warning names the byte offset:\n{stdout}\n{stderr}");
    run_expect(&["query", s(&map), "--contaminated", "--json"], 0);
}

#[test]
fn a_corrupted_chunk_is_skipped_and_the_rest_is_used() {
    let dir = out_dir("flip");
    let mut bytes = std::fs::read(simulated_walk().join("log.mcap")).expect("log");
    let mid = bytes.len() / 2;
    for b in &mut bytes[mid..mid + 64] {
        *b ^= 0x5a;
    }
    let bad = dir.join("flipped.mcap");
    std::fs::write(&bad, &bytes).expect("write");
    let map = dir.join("flipped.smap");
    let (code, stdout, stderr) = stderr_of(&["--quiet", "build", s(&bad), "--rig", s(&rig()), "--out", s(&map)]);
    assert_eq!(code, Some(mapping::exit::PARTIAL as i32), "stdout:\n{stdout}\nstderr:\n{stderr}");
    assert!(map.exists());
}

/// Rewrites the simulated log with hostile frames: all-zero depth for a burst, thermal stamps
/// repeating and going backwards, and a thermal stream that stops.
fn hostile_log(path: &std::path::Path) {
    let rig = sensors::Rig::load(&rig()).expect("rig");
    let mut src = BagSource::open(&simulated_walk().join("log.mcap"), &Topics::default(), rig.thermal_kelvin_per_count).expect("open");
    let mut w = BagWriter::create(path, &Topics::default(), rig.thermal_kelvin_per_count).expect("create");
    let (mut depth_i, mut thermal_i) = (0usize, 0usize);
    let mut last_thermal: Option<Stamp> = None;
    while let Some(m) = src.next_message() {
        let mut m = m.expect("the simulated log decodes");
        match &mut m {
            SensorMessage::Depth(d) => {
                if (10..14).contains(&depth_i) {
                    d.image.data.iter_mut().for_each(|z| *z = 0.0);
                }
                depth_i += 1;
            }
            SensorMessage::Thermal(t) => {
                thermal_i += 1;
                if thermal_i == 3 {
                    if let Some(prev) = last_thermal {
                        t.stamp = prev; // a repeated stamp
                    }
                }
                if thermal_i == 5 {
                    t.stamp = Stamp(t.stamp.0 - 400_000_000); // backwards
                }
                if thermal_i > 8 {
                    continue; // the thermal stream stops
                }
                last_thermal = Some(t.stamp);
            }
            _ => {}
        }
        w.write(&m).expect("write");
    }
    w.finish().expect("finish");
}

#[test]
fn hostile_frames_are_reported_and_the_usable_rest_is_mapped() {
    let dir = out_dir("hostile");
    let log = dir.join("hostile.mcap");
    hostile_log(&log);
    let map = dir.join("hostile.smap");
    let (code, stdout, stderr) = stderr_of(&["--quiet", "build", s(&log), "--rig", s(&rig()), "--out", s(&map)]);
    assert_eq!(code, Some(0), "stdout:\n{stdout}\nstderr:\n{stderr}");
    let all = format!("{stdout}{stderr}");
    assert!(all.contains("/thermal/image_raw"), "warnings name the thermal topic:\n{all}");
    assert!(map.exists());
}

#[test]
fn a_rig_with_a_missing_or_nonsense_field_is_refused_with_the_field_named() {
    let dir = out_dir("badrig");
    let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(rig()).expect("rig")).expect("json");
    v["cameras"]["thermal"]["fx"] = serde_json::json!(-140.0);
    let bad = dir.join("rig.json");
    std::fs::write(&bad, v.to_string()).expect("write");
    let map = dir.join("m.smap");
    let (code, _, stderr) = stderr_of(&["--quiet", "build", s(&simulated_walk().join("log.mcap")), "--rig", s(&bad), "--out", s(&map)]);
    assert_eq!(code, Some(1));
    assert!(stderr.contains("cameras.thermal.fx"), "{stderr}");
    assert!(!map.exists(), "nothing written on a refused rig");

    v["cameras"]["thermal"]["fx"] = serde_json::json!(140.0);
    v["cameras"]["uv"].as_object_mut().expect("uv").remove("cam_from_rgb");
    std::fs::write(&bad, v.to_string()).expect("write");
    let (code, _, stderr) = stderr_of(&["--quiet", "build", s(&simulated_walk().join("log.mcap")), "--rig", s(&bad), "--out", s(&map)]);
    assert_eq!(code, Some(1));
    assert!(stderr.contains("cameras.uv.cam_from_rgb"), "{stderr}");
}

#[test]
fn a_wrong_typed_config_field_is_refused_with_the_field_named() {
    let dir = out_dir("badcfg");
    let cfg = dir.join("s.toml");
    std::fs::write(&cfg, "[fusion]\nmax_depth_m = \"far\"\n").expect("write");
    let (code, _, stderr) = stderr_of(&[
        "--quiet",
        "build",
        s(&simulated_walk().join("log.mcap")),
        "--rig",
        s(&rig()),
        "--out",
        s(&dir.join("m.smap")),
        "--config",
        s(&cfg),
    ]);
    assert_eq!(code, Some(1));
    assert!(stderr.contains("max_depth_m") && stderr.contains("s.toml"), "{stderr}");
}

#[test]
fn a_damaged_map_is_refused_and_a_failed_rebuild_keeps_the_old_map() {
    let dir = out_dir("badmap");
    let map = dir.join("m.smap");
    run_expect(&["--quiet", "build", s(&simulated_walk().join("log.mcap")), "--rig", s(&rig()), "--out", s(&map)], 0);
    let good = std::fs::read(&map).expect("map");

    let flipped = dir.join("flipped.smap");
    let mut bytes = good.clone();
    let i = bytes.len() / 2;
    bytes[i] ^= 0x01;
    std::fs::write(&flipped, &bytes).expect("write");
    let (code, _, stderr) = stderr_of(&["query", s(&flipped), "--contaminated"]);
    assert_eq!(code, Some(1));
    let lower = stderr.to_lowercase();
    assert!(stderr.contains("flipped.smap") && (lower.contains("checksum") || lower.contains("crc")), "{stderr}");

    let cut = dir.join("cut.smap");
    std::fs::write(&cut, &good[..good.len() / 3]).expect("write");
    let (code, _, stderr) = stderr_of(&["query", s(&cut), "--contaminated"]);
    assert_eq!(code, Some(1));
    assert!(stderr.contains("cut.smap"), "{stderr}");

    // A rebuild that fails (missing log) leaves the good map untouched.
    let (code, _, _) = stderr_of(&["--quiet", "build", s(&dir.join("no-such.mcap")), "--rig", s(&rig()), "--out", s(&map)]);
    assert_eq!(code, Some(1));
    assert_eq!(std::fs::read(&map).expect("map"), good);
}
