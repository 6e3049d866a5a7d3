//! Accuracy of one-frame fusion on an analytic scene that knows the truth exactly: thermal and
//! UV data land where they belong in the RGB image, and no hidden point gets a temperature.

mod scene;

use nalgebra::{Isometry3, Point3, Vector3};
use registration::fusion::{FuseInput, Fuser, FusionConfig, MotionCompensation};
use registration::{flags, FusedCloud};
use sensors::{Stamp, ThermalFrame, UvFrame};

fn percentile(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * p).round() as usize]
}

/// Fuses coordinate-encoded thermal and UV images and returns, for the thermal and the UV
/// camera, the RGB-pixel displacement of every point that camera observed and that the ground
/// truth says it sees.
fn displacements(thermal_pose: Isometry3<f64>, motion: Option<MotionCompensation>) -> [Vec<f64>; 2] {
    let rig = scene::rig();
    let sc = scene::Scene::default();
    let rgbd = scene::rgbd(&rig, &sc, Stamp(0));
    let th_cam = rig.thermal.as_ref().expect("thermal");
    let uv_cam = rig.uv.as_ref().expect("uv");
    let th = scene::coordinate_images(&rig, &th_cam.camera, &thermal_pose, &sc);
    let uv = scene::coordinate_images(&rig, &uv_cam.camera, &uv_cam.cam_from_rgb, &sc);
    let mut fuser = Fuser::new(&rig, &FusionConfig::default()).expect("fuser");
    let mut clouds = [FusedCloud::default(), FusedCloud::default()];
    for k in 0..2 {
        let t = ThermalFrame { stamp: Stamp(20_000_000), kelvin: th[k].clone() };
        let u = UvFrame { stamp: Stamp(-5_000_000), intensity: uv[k].clone() };
        fuser.fuse(FuseInput { rgbd: &rgbd, thermal: Some(&t), uv: Some(&u) }, motion.as_ref(), &mut clouds[k]).expect("fuse");
    }
    let centre = |pose: &Isometry3<f64>| Point3::from(pose.inverse().translation.vector);
    let (c_th, c_uv) = (centre(&thermal_pose), centre(&uv_cam.cam_from_rgb));
    let (w, c) = (rig.rgb.camera.width as usize, &clouds[0]);
    let mut out = [Vec::new(), Vec::new()];
    for i in c.valid_indices() {
        let p = c.position[i];
        let x = Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
        let (u, v) = ((i % w) as f64, (i / w) as f64);
        for (k, (bit, centre)) in [(flags::SEEN_THERMAL, c_th), (flags::SEEN_UV, c_uv)].into_iter().enumerate() {
            if !c.has(i, bit) || sc.hidden_from(&centre, &x) {
                continue;
            }
            let (su, sv) = if k == 0 { (clouds[0].temperature[i], clouds[1].temperature[i]) } else { (clouds[0].uv[i], clouds[1].uv[i]) };
            out[k].push(((su as f64 - u).powi(2) + (sv as f64 - v).powi(2)).sqrt());
        }
    }
    out
}

#[test]
fn thermal_and_uv_land_within_half_a_pixel_median_one_pixel_p95() {
    let rig = scene::rig();
    let pose = rig.thermal.as_ref().expect("thermal").cam_from_rgb;
    let [mut th, mut uv] = displacements(pose, None);
    assert!(th.len() > 150_000 && uv.len() > 150_000, "too few points seen: {} thermal, {} uv", th.len(), uv.len());
    for (name, d) in [("thermal", &mut th), ("uv", &mut uv)] {
        let (median, p95) = (percentile(d, 0.5), percentile(d, 0.95));
        println!("{name}: {} points, median {median:.4} px, p95 {p95:.4} px, max {:.3} px", d.len(), d[d.len() - 1]);
        assert!(median <= 0.5 && p95 <= 1.0, "{name}: median {median} px, p95 {p95} px");
    }
}

#[test]
fn motion_during_the_thermal_skew_is_compensated() {
    let rig = scene::rig();
    // The rig turned 0.6 degrees and moved 1.5 cm between the RGB-D and thermal stamps.
    let rgb_then_from_rgb = Isometry3::new(Vector3::new(0.015, -0.004, 0.002), Vector3::new(0.002, 0.01, -0.001));
    let pose = rig.thermal.as_ref().expect("thermal").cam_from_rgb * rgb_then_from_rgb;
    let motion = MotionCompensation { rgb_at_thermal_from_rgb: Some(rgb_then_from_rgb), rgb_at_uv_from_rgb: None };
    let [mut with, _] = displacements(pose, Some(motion));
    let (median, p95) = (percentile(&mut with, 0.5), percentile(&mut with, 0.95));
    assert!(median <= 0.5 && p95 <= 1.0, "compensated: median {median} px, p95 {p95} px");
    // Without compensation the same frames are misaligned by several pixels.
    let [mut without, _] = displacements(pose, None);
    let median_without = percentile(&mut without, 0.5);
    assert!(median_without > 3.0, "uncompensated median {median_without} px");
}

#[test]
fn no_hidden_point_receives_a_temperature_or_uv() {
    let rig = scene::rig();
    let sc = scene::Scene::default();
    let rgbd = scene::rgbd(&rig, &sc, Stamp(0));
    let th_pose = rig.thermal.as_ref().expect("thermal").cam_from_rgb;
    let uv_pose = rig.uv.as_ref().expect("uv").cam_from_rgb;
    let t = scene::thermal(&rig, &sc, &th_pose, Stamp(0));
    let u = scene::uv(&rig, &sc, &uv_pose, Stamp(0));
    let mut fuser = Fuser::new(&rig, &FusionConfig::default()).expect("fuser");
    let mut cloud = FusedCloud::default();
    let stats = fuser.fuse(FuseInput { rgbd: &rgbd, thermal: Some(&t), uv: Some(&u) }, None, &mut cloud).expect("fuse");
    let centre = |pose: &Isometry3<f64>| Point3::from(pose.inverse().translation.vector);
    let th_cam = registration::fusion::align::TargetCamera::new(&rig.thermal.as_ref().expect("thermal").camera, &th_pose);
    let (mut hidden, mut leaked, mut visible, mut seen, mut hidden_uv, mut leaked_uv) = (0, 0, 0, 0, 0, 0);
    for i in cloud.valid_indices() {
        let p = cloud.position[i];
        let x = Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
        let in_view = th_cam.project(p).is_some_and(|q| th_cam.contains(q[0], q[1]));
        if sc.hidden_from(&centre(&th_pose), &x) {
            hidden += in_view as usize;
            if cloud.has(i, flags::SEEN_THERMAL) || cloud.temperature[i].is_finite() {
                leaked += 1;
            }
        } else if in_view {
            visible += 1;
            seen += cloud.has(i, flags::SEEN_THERMAL) as usize;
        }
        if sc.hidden_from(&centre(&uv_pose), &x) {
            hidden_uv += 1;
            if cloud.has(i, flags::SEEN_UV) || cloud.uv[i].is_finite() {
                leaked_uv += 1;
            }
        }
    }
    println!("thermal: {hidden} hidden, {leaked} leaked; {seen} of {visible} visible seen; uv: {hidden_uv} hidden, {leaked_uv} leaked; {stats:?}");
    assert!(hidden > 2000 && hidden_uv > 2000, "the scene must have occlusion: {hidden} / {hidden_uv} hidden points");
    assert_eq!(leaked, 0, "hidden points with a temperature");
    assert_eq!(leaked_uv, 0, "hidden points with a UV value");
    assert!(seen as f64 >= 0.95 * visible as f64, "only {seen} of {visible} visible points observed");
    // Every observed temperature is the wall's or the box's (bilinear mixes only at the box's
    // own silhouette). The wall fills most of the view, so the auto threshold (ambient + 3 K)
    // sees no hot trace; a fixed 300 K threshold makes the warm wall hot and the box not.
    for i in cloud.valid_indices().filter(|&i| cloud.has(i, flags::SEEN_THERMAL)) {
        let k = cloud.temperature[i];
        assert!((scene::BOX_K - 1e-3..=scene::WALL_K + 1e-3).contains(&k), "temperature {k}");
    }
    assert_eq!(stats.thresholds.ambient_k, Some(scene::WALL_K));
    assert_eq!(stats.hot, 0);
    let mut fixed = FusionConfig::default();
    fixed.highlight.thermal_mode = registration::fusion::ThresholdMode::Fixed;
    fixed.highlight.thermal_threshold_k = 300.0;
    let mut fuser = Fuser::new(&rig, &fixed).expect("fuser");
    let stats_fixed = fuser.fuse(FuseInput { rgbd: &rgbd, thermal: Some(&t), uv: Some(&u) }, None, &mut cloud).expect("fuse");
    let wall_seen = cloud.valid_indices().filter(|&i| cloud.has(i, flags::SEEN_THERMAL) && cloud.temperature[i] == scene::WALL_K).count();
    assert!(stats_fixed.hot >= wall_seen && stats_fixed.hot < stats_fixed.seen_thermal, "{stats_fixed:?}");
    // The bright UV square on the wall is highlighted, and little else is.
    assert!(stats.uv_highlight > 100, "{stats:?}");
    let off_trace = cloud.valid_indices().filter(|&i| cloud.has(i, flags::UV_HIGHLIGHT)).filter(|&i| {
        let p = cloud.position[i];
        !((0.32..0.48).contains(&p[0]) && (-0.33..-0.17).contains(&p[1]))
    });
    let off: Vec<usize> = off_trace.collect();
    let sample: Vec<(usize, usize, f32)> = off.iter().step_by(20).map(|&i| (i % 640, i / 640, cloud.uv_score[i])).collect();
    assert!(off.len() * 10 < stats.uv_highlight, "{} UV highlights off the trace, e.g. {sample:?}", off.len());
}

#[test]
fn bad_points_stay_rgb_only_and_wrong_sizes_are_named() {
    let rig = scene::rig();
    let sc = scene::Scene::default();
    let mut rgbd = scene::rgbd(&rig, &sc, Stamp(0));
    for z in rgbd.depth.image.data.iter_mut().take(640 * 10) {
        *z = 0.0; // first ten rows without depth
    }
    rgbd.depth.image.data[640 * 20 + 5] = f32::NAN;
    let pose = rig.thermal.as_ref().expect("thermal").cam_from_rgb;
    let t = scene::thermal(&rig, &sc, &pose, Stamp(30_000_000));
    let mut fuser = Fuser::new(&rig, &FusionConfig::default()).expect("fuser");
    let mut cloud = FusedCloud::default();
    let stats = fuser.fuse(FuseInput { rgbd: &rgbd, thermal: Some(&t), uv: None }, None, &mut cloud).expect("fuse");
    assert_eq!(stats.with_depth, 640 * 470 - 1);
    assert!((stats.thermal_skew_s.expect("thermal used") - 0.03).abs() < 1e-12);
    assert_eq!((stats.uv_skew_s, stats.seen_uv), (None, 0));
    for i in [0usize, 640 * 9 + 100, 640 * 20 + 5] {
        assert_eq!(cloud.flags[i], 0);
        assert!(cloud.position[i][2].is_nan() && cloud.temperature[i].is_nan());
        assert_eq!(cloud.rgb[i], rgbd.color.image.data[i]);
    }
    assert!(cloud.has(640 * 240 + 320, flags::VALID_DEPTH | flags::HAS_NORMAL | flags::SEEN_THERMAL));
    let n = cloud.normal[640 * 240 + 320];
    assert!(n[2] < -0.9, "box front faces the camera: {n:?}");

    let small = ThermalFrame { stamp: Stamp(0), kelvin: sensors::Image::filled(80, 60, 300.0) };
    let e = fuser.fuse(FuseInput { rgbd: &rgbd, thermal: Some(&small), uv: None }, None, &mut cloud).unwrap_err().to_string();
    assert!(e.contains("thermal image is 80x60") && e.contains("160x120"), "{e}");
}
