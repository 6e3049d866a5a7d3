//! Alignment accuracy on simulated frames with the ground-truth rig (issue 8): thermal and UV
//! samples of each RGB-D point land within 0.5 RGB px (median) / 1.0 px (95th percentile) of
//! where the simulator's truth puts that surface point in the thermal / UV image, with the rig's
//! motion during the skew compensated from the true poses.
//!
//! The thermal and UV images are replaced by coordinate-encoded images (value = pixel column,
//! then row), so a bilinear sample reads back the sub-pixel position it was taken at.

use nalgebra::Point3;
use registration::fusion::{FuseInput, Fuser, FusionConfig, MotionCompensation};
use registration::{flags, FusedCloud};
use sensors::sim::{SimConfig, Simulator};
use sensors::{Image, Spectrum, ThermalFrame, UvFrame};

/// Offset of the encoded kelvin values (keeps them a plausible temperature).
const KELVIN_OFFSET: f32 = 1000.0;

fn percentile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

#[test]
fn thermal_and_uv_samples_land_where_the_truth_projects() {
    let sim = Simulator::new(SimConfig { frames: 3, seed: 1, ..SimConfig::default() }).expect("toilet scene");
    let rig = sim.rig().clone();
    let rgbd = sim.render_rgbd(0).expect("rgbd");
    let s0 = rgbd.stamp();
    let st = sim.stamps(Spectrum::Thermal)[0];
    let su = sim.stamps(Spectrum::Uv)[0];
    let th_cam = rig.thermal.as_ref().expect("thermal camera").camera.clone();
    let uv_cam = rig.uv.as_ref().expect("uv camera").camera.clone();
    let encode = |w: u32, h: u32, axis: usize, offset: f32| Image {
        width: w,
        height: h,
        data: (0..w * h).map(|i| offset + if axis == 0 { (i % w) as f32 } else { (i / w) as f32 }).collect(),
    };
    let motion =
        MotionCompensation::from_world_poses(&sim.world_from_rgb(s0), Some(&sim.world_from_rgb(st)), Some(&sim.world_from_rgb(su)));
    let mut fuser = Fuser::new(&rig, &FusionConfig::default()).expect("fuser");
    // Sampled positions: [thermal u, thermal v, uv u, uv v] per RGB pixel.
    let n = (rig.rgb.camera.width * rig.rgb.camera.height) as usize;
    let mut sampled = vec![[f32::NAN; 4]; n];
    let mut seen = vec![[false; 2]; n];
    for axis in 0..2 {
        let t = ThermalFrame { stamp: st, kelvin: encode(th_cam.width, th_cam.height, axis, KELVIN_OFFSET) };
        let u = UvFrame { stamp: su, intensity: encode(uv_cam.width, uv_cam.height, axis, 0.0) };
        let mut cloud = FusedCloud::default();
        fuser.fuse(FuseInput { rgbd: &rgbd, thermal: Some(&t), uv: Some(&u) }, Some(&motion), &mut cloud).expect("fuse");
        for i in 0..n {
            sampled[i][axis] = cloud.temperature[i] - KELVIN_OFFSET;
            sampled[i][2 + axis] = cloud.uv[i];
            seen[i] = [cloud.flags[i] & flags::SEEN_THERMAL != 0, cloud.flags[i] & flags::SEEN_UV != 0];
        }
    }
    let truth = sim.truth(Spectrum::Rgb, s0);
    let (th_from_world, uv_from_world) =
        (sim.world_from_camera(Spectrum::Thermal, st).inverse(), sim.world_from_camera(Spectrum::Uv, su).inverse());
    // Thermal / UV pixel errors scaled to RGB pixels by the focal length ratio.
    let (th_scale, uv_scale) = (rig.rgb.camera.fx / th_cam.fx, rig.rgb.camera.fx / uv_cam.fx);
    let (mut err_th, mut err_uv) = (Vec::new(), Vec::new());
    for i in 0..n {
        if truth.object[i] == u32::MAX {
            continue;
        }
        let p = Point3::new(truth.point[i][0] as f64, truth.point[i][1] as f64, truth.point[i][2] as f64);
        if seen[i][0] {
            if let Some(q) = th_cam.project(&(th_from_world * p)) {
                err_th.push(((sampled[i][0] as f64 - q.x).hypot(sampled[i][1] as f64 - q.y)) * th_scale);
            }
        }
        if seen[i][1] {
            if let Some(q) = uv_cam.project(&(uv_from_world * p)) {
                err_uv.push(((sampled[i][2] as f64 - q.x).hypot(sampled[i][3] as f64 - q.y)) * uv_scale);
            }
        }
    }
    assert!(err_th.len() > 10_000 && err_uv.len() > 10_000, "too few points: {} thermal, {} uv", err_th.len(), err_uv.len());
    let (th50, th95) = (percentile(&mut err_th, 0.5), percentile(&mut err_th, 0.95));
    let (uv50, uv95) = (percentile(&mut err_uv, 0.5), percentile(&mut err_uv, 0.95));
    println!(
        "thermal: {} points, median {th50:.3} RGB px, p95 {th95:.3}; uv: {} points, median {uv50:.3}, p95 {uv95:.3}",
        err_th.len(),
        err_uv.len()
    );
    assert!(th50 <= 0.5 && th95 <= 1.0, "thermal median {th50:.3} / p95 {th95:.3} RGB px");
    assert!(uv50 <= 0.5 && uv95 <= 1.0, "uv median {uv50:.3} / p95 {uv95:.3} RGB px");
}

#[test]
fn no_point_hidden_from_the_thermal_camera_gets_a_temperature() {
    let sim = Simulator::new(SimConfig { frames: 3, seed: 1, ..SimConfig::default() }).expect("toilet scene");
    let rig = sim.rig().clone();
    let th_cam = rig.thermal.as_ref().expect("thermal camera").camera.clone();
    let (tw, thh) = (th_cam.width as usize, th_cam.height as usize);
    let mut fuser = Fuser::new(&rig, &FusionConfig::default()).expect("fuser");
    let (mut hidden, mut hidden_seen, mut checked) = (0usize, 0usize, 0usize);
    for frame in 0..2 {
        let rgbd = sim.render_rgbd(frame).expect("rgbd");
        let s0 = rgbd.stamp();
        let st = *sim.stamps(Spectrum::Thermal).iter().min_by_key(|s| (s.0 - s0.0).abs()).expect("a thermal stamp");
        let t = sim.render_thermal(sim.stamps(Spectrum::Thermal).iter().position(|s| *s == st).expect("index")).expect("thermal");
        let motion = MotionCompensation::from_world_poses(&sim.world_from_rgb(s0), Some(&sim.world_from_rgb(st)), None);
        let mut cloud = FusedCloud::default();
        fuser.fuse(FuseInput { rgbd: &rgbd, thermal: Some(&t), uv: None }, Some(&motion), &mut cloud).expect("fuse");
        let truth = sim.truth(Spectrum::Rgb, s0);
        let th_truth = sim.truth(Spectrum::Thermal, st);
        let th_from_world = sim.world_from_camera(Spectrum::Thermal, st).inverse();
        for i in 0..truth.object.len() {
            if truth.object[i] == u32::MAX || cloud.flags[i] & flags::VALID_DEPTH == 0 {
                continue;
            }
            let p = Point3::new(truth.point[i][0] as f64, truth.point[i][1] as f64, truth.point[i][2] as f64);
            let q_cam = th_from_world * p;
            let Some(q) = th_cam.project(&q_cam) else { continue };
            if !(q.x >= 1.0 && q.y >= 1.0 && q.x < tw as f64 - 2.0 && q.y < thh as f64 - 2.0) {
                continue;
            }
            checked += 1;
            // Hidden: all four pixels a bilinear sample reads see a surface clearly nearer (5 cm).
            let (u0, v0) = (q.x.floor() as usize, q.y.floor() as usize);
            let nearer = |u: usize, v: usize| {
                let d = th_truth.depth_m[v * tw + u] as f64;
                d.is_finite() && d < q_cam.z - 0.05
            };
            if (v0..=v0 + 1).all(|v| (u0..=u0 + 1).all(|u| nearer(u, v))) {
                hidden += 1;
                hidden_seen += (cloud.flags[i] & flags::SEEN_THERMAL != 0) as usize;
            }
        }
    }
    println!("{checked} points in the thermal view, {hidden} hidden from it, {hidden_seen} of those got a temperature");
    assert!(hidden >= 50, "the scene shows only {hidden} hidden points; the test sees too little occlusion");
    assert_eq!(hidden_seen, 0, "hidden points that received a temperature");
}
