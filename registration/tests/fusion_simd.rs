//! The AVX2 row kernels (`registration::fusion::simd`) give the same cloud and stats bit for
//! bit as the baseline (SSE2) build, on the analytic wall-and-box scene (with and without
//! motion compensation, with a missing camera) and on simulated toilet frames (real thermal and
//! UV images, noise, occlusion, pixels without depth). On a CPU without AVX2 both runs take the
//! baseline path and the test says so.

#[path = "support/cloud_bits.rs"]
mod cloud_bits;
mod scene;
use cloud_bits::bits;

use nalgebra::{Isometry3, Vector3};
use registration::fusion::{FuseInput, Fuser, FusionConfig, FusionStats, MotionCompensation, Simd};
use registration::FusedCloud;
use sensors::sim::{SimConfig, Simulator};
use sensors::{Rig, Spectrum};

/// Fuses every input on `simd` with one fuser (buffers reused from frame to frame, as in use).
fn fuse_all(rig: &Rig, simd: Simd, inputs: &[(FuseInput<'_>, Option<&MotionCompensation>)]) -> Vec<(Vec<u32>, FusionStats)> {
    let mut fuser = Fuser::new(rig, &FusionConfig::default()).expect("fuser");
    let used = fuser.set_simd(simd);
    assert_eq!(used, simd.effective());
    let mut cloud = FusedCloud::default();
    inputs
        .iter()
        .map(|(input, motion)| {
            let stats = fuser.fuse(*input, *motion, &mut cloud).expect("fuse");
            (bits(&cloud), stats)
        })
        .collect()
}

fn assert_same(what: &str, a: &[(Vec<u32>, FusionStats)], b: &[(Vec<u32>, FusionStats)]) {
    assert_eq!(a.len(), b.len());
    for (k, (x, y)) in a.iter().zip(b).enumerate() {
        assert_eq!(x.1, y.1, "{what}: stats of input {k}");
        let first = x.0.iter().zip(&y.0).position(|(p, q)| p != q);
        assert!(first.is_none() && x.0.len() == y.0.len(), "{what}: cloud of input {k} differs first at word {first:?}");
    }
}

fn note_path() {
    if Simd::Avx2.effective() != Simd::Avx2 {
        println!("this CPU has no AVX2: both runs took the baseline path");
    }
}

#[test]
fn avx2_and_baseline_fuse_the_analytic_scene_identically() {
    note_path();
    let rig = scene::rig();
    let sc = scene::Scene::default();
    let (rgbd, t, u) = scene::skewed_frames(&rig, &sc);
    let moved = Isometry3::new(Vector3::new(0.01, -0.005, 0.002), Vector3::new(0.0, 0.004, -0.002));
    let motion = MotionCompensation { rgb_at_thermal_from_rgb: Some(moved), rgb_at_uv_from_rgb: Some(moved.inverse()) };
    let inputs = [
        (FuseInput { rgbd: &rgbd, thermal: Some(&t), uv: Some(&u) }, None),
        (FuseInput { rgbd: &rgbd, thermal: Some(&t), uv: Some(&u) }, Some(&motion)),
        (FuseInput { rgbd: &rgbd, thermal: None, uv: Some(&u) }, None),
        (FuseInput { rgbd: &rgbd, thermal: Some(&t), uv: None }, None),
    ];
    let base = fuse_all(&rig, Simd::Baseline, &inputs);
    assert!(base[0].1.seen_thermal > 100_000 && base[0].1.occluded_thermal > 1_000, "{:?}", base[0].1);
    assert_same("analytic scene", &base, &fuse_all(&rig, Simd::Avx2, &inputs));
}

#[test]
fn avx2_and_baseline_fuse_simulated_frames_identically() {
    note_path();
    let sim = Simulator::new(SimConfig { frames: 3, seed: 1, ..SimConfig::default() }).expect("toilet scene");
    let frames: Vec<_> = (0..2)
        .map(|i| {
            let rgbd = sim.render_rgbd(i).expect("rgbd");
            // The thermal camera runs slower than the RGB-D one: its first frames pair with both.
            let thermal = sim.render_thermal(i.min(sim.stamps(Spectrum::Thermal).len() - 1)).expect("thermal");
            let uv = sim.render_uv(i).expect("uv");
            let s0 = rgbd.stamp();
            let motion = MotionCompensation::from_world_poses(
                &sim.world_from_rgb(s0),
                Some(&sim.world_from_rgb(thermal.stamp)),
                Some(&sim.world_from_rgb(uv.stamp)),
            );
            (rgbd, thermal, uv, motion)
        })
        .collect();
    let inputs: Vec<_> = frames
        .iter()
        .flat_map(|(rgbd, t, u, m)| {
            [(FuseInput { rgbd, thermal: Some(t), uv: Some(u) }, Some(m)), (FuseInput { rgbd, thermal: Some(t), uv: Some(u) }, None)]
        })
        .collect();
    let base = fuse_all(sim.rig(), Simd::Baseline, &inputs);
    let s = &base[0].1;
    assert!(s.with_depth < s.pixels && s.seen_thermal > 10_000 && s.seen_uv > 10_000 && s.uv_highlight > 100, "{s:?}");
    assert_same("toilet sim", &base, &fuse_all(sim.rig(), Simd::Avx2, &inputs));
}
