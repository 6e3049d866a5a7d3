//! Align + fuse one 640x480 RGB-D frame with a 160x120 thermal and a 640x480 UV frame (the
//! analytic wall-and-box scene of the tests). Run:
//! `cargo bench -p registration --bench fusion` (2 cores) and
//! `RAYON_NUM_THREADS=1 cargo bench -p registration --bench fusion` (one core).

#![allow(missing_docs)] // criterion_group! generates an undocumented pub fn

#[path = "../tests/scene/mod.rs"]
mod scene;

use criterion::{criterion_group, criterion_main, Criterion};
use registration::fusion::{FuseInput, Fuser, FusionConfig};
use registration::FusedCloud;

fn fuse_frame(c: &mut Criterion) {
    let rig = scene::rig();
    let sc = scene::Scene::default();
    let (rgbd, t, u) = scene::skewed_frames(&rig, &sc);
    let mut fuser = Fuser::new(&rig, &FusionConfig::default()).expect("fuser");
    let mut cloud = FusedCloud::default();
    let input = FuseInput { rgbd: &rgbd, thermal: Some(&t), uv: Some(&u) };
    fuser.fuse(input, None, &mut cloud).expect("warm-up");
    let threads = rayon::current_num_threads();
    c.bench_function(&format!("fuse_640x480_thermal_uv_{threads}threads"), |b| {
        b.iter(|| fuser.fuse(std::hint::black_box(input), None, &mut cloud).expect("fuse"))
    });
    let rgbd_only = FuseInput { rgbd: &rgbd, thermal: None, uv: None };
    c.bench_function(&format!("fuse_640x480_depth_only_{threads}threads"), |b| {
        b.iter(|| fuser.fuse(std::hint::black_box(rgbd_only), None, &mut cloud).expect("fuse"))
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(60).measurement_time(std::time::Duration::from_secs(4));
    targets = fuse_frame
}
criterion_main!(benches);
