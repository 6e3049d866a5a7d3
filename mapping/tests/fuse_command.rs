//! `spectramap fuse` end to end: an MCAP log of the analytic wall-and-box scene in, a PLY that
//! names every property and a PNG out.

#[path = "../../registration/tests/scene/mod.rs"]
mod scene;

use clap::Parser;
use mapping::cli::{dispatch, Cli};
use registration::ply::{Column, Ply};
use sensors::log::{BagWriter, Topics};
use sensors::{SensorMessage, Stamp};

const T0: i64 = 1_700_000_000_000_000_000;

fn write_log(dir: &std::path::Path) -> (std::path::PathBuf, std::path::PathBuf) {
    let rig = scene::rig();
    let sc = scene::Scene::default();
    let rig_path = dir.join("rig.json");
    rig.save(&rig_path).expect("rig");
    let log = dir.join("walk.mcap");
    let mut w = BagWriter::create(&log, &Topics::default(), rig.thermal_kelvin_per_count).expect("bag");
    for k in 0..3i64 {
        let s = Stamp(T0 + k * 33_000_000);
        let f = scene::rgbd(&rig, &sc, s);
        w.write(&SensorMessage::Color(f.color)).expect("colour");
        w.write(&SensorMessage::Depth(f.depth)).expect("depth");
        let th = scene::thermal(&rig, &sc, &rig.thermal.as_ref().expect("th").cam_from_rgb, Stamp(s.0 + 4_000_000));
        w.write(&SensorMessage::Thermal(th)).expect("thermal");
        let uv = scene::uv(&rig, &sc, &rig.uv.as_ref().expect("uv").cam_from_rgb, Stamp(s.0 - 2_000_000));
        w.write(&SensorMessage::Uv(uv)).expect("uv");
    }
    w.finish().expect("finish");
    (log, rig_path)
}

fn run(args: &[&str]) -> anyhow::Result<u8> {
    let mut all = vec!["spectramap", "--quiet", "fuse"];
    all.extend_from_slice(args);
    dispatch(Cli::try_parse_from(all)?)
}

#[test]
fn fuse_writes_a_ply_with_every_property_and_a_png() {
    let dir = tempfile::tempdir().expect("tmp");
    let (log, rig) = write_log(dir.path());
    let out = dir.path().join("frame.ply");
    let png = dir.path().join("frame.png");
    let s = |p: &std::path::Path| p.display().to_string();
    let code = run(&[&s(&log), "--rig", &s(&rig), "--frame", "1", "--mode", "rgb-thermal-uv", "--out", &s(&out), "--png", &s(&png)])
        .expect("fuse runs");
    assert_eq!(code, mapping::exit::OK);

    let ply = Ply::load(&out).expect("PLY reads back");
    let names: Vec<&str> = ply.columns.iter().map(|(n, _)| n.as_str()).collect();
    for want in [
        "x",
        "y",
        "z",
        "nx",
        "ny",
        "nz",
        "red",
        "green",
        "blue",
        "temperature",
        "uv",
        "uv_score",
        "flags",
        "seen_thermal",
        "seen_uv",
        "hot",
        "uv_highlight",
    ] {
        assert!(names.contains(&want), "missing property {want} in {names:?}");
    }
    assert_eq!(ply.vertex_count, 640 * 480, "every pixel of the scene has depth");
    let header = ply.header();
    assert!(
        header.contains("format binary_little_endian 1.0") && header.contains("property float x") && header.contains("property uchar red")
    );
    let Some(Column::F32(t)) = ply.column("temperature") else { panic!("temperature is float") };
    let observed = t.iter().filter(|k| k.is_finite()).count();
    assert!(observed > 290_000 && observed < t.len(), "hidden points have NaN temperature: {observed} of {}", t.len());
    assert!(t.iter().filter(|k| k.is_finite()).all(|k| (294.0..=311.0).contains(k)), "temperatures in kelvin");
    let Some(Column::F32(z)) = ply.column("z") else { panic!("z is float") };
    assert!(z.iter().all(|z| (1.29..3.0).contains(z)), "metres in the RGB frame");

    let img = image::open(&png).expect("PNG reads").to_rgb8();
    assert_eq!((img.width(), img.height()), (640, 480));
}

#[test]
fn out_of_range_frame_and_bad_mode_are_clear_errors() {
    let dir = tempfile::tempdir().expect("tmp");
    let (log, rig) = write_log(dir.path());
    let out = dir.path().join("frame.ply");
    let s = |p: &std::path::Path| p.display().to_string();
    let e = run(&[&s(&log), "--rig", &s(&rig), "--frame", "7", "--out", &s(&out)]).unwrap_err().to_string();
    assert!(e.contains("--frame 7 is out of range") && e.contains("3 RGB-D frames"), "{e}");
    assert!(!out.exists(), "nothing written on failure");
    let e = run(&[&s(&log), "--rig", &s(&rig), "--frame", "0", "--mode", "infrared", "--out", &s(&out)]).unwrap_err().to_string();
    assert!(e.contains("rgb-thermal-uv"), "{e}");
    let e = run(&[&s(&log), "--rig", "/nonexistent/rig.json", "--frame", "0", "--out", &s(&out)]).unwrap_err();
    assert!(format!("{e:#}").contains("/nonexistent/rig.json"), "{e:#}");
}
