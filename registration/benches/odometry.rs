//! Time per 640x480 frame of the odometry alone (preprocessing, registration, integration),
//! on the real 7-Scenes depth frames (depth only), a ray-cast textured room (with the Park
//! photometric term, no camera) and the simulator's toilet walk with the RGB camera (the direct
//! term on, as in `spectramap build`). `cargo bench -p registration --bench odometry`.
#![allow(missing_docs)] // criterion_group! generates an undocumented pub fn

#[path = "../tests/support/datasets.rs"]
mod datasets;
#[path = "../tests/support/scene.rs"]
mod scene;

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use registration::fusion::{FuseInput, Fuser, FusionConfig};
use registration::odometry::{Odometry, OdometryConfig, TrackResult};
use registration::FusedCloud;
use sensors::sim::simulator::{SimConfig, Simulator};
use sensors::PinholeCamera;

/// Frames tracked before the measured one (to fill the local map).
const WARM_UP: usize = 10;

/// The shared data folder: `$SPECTRAMAP_DATA` if set, else the first `shared/data` found walking
/// up from the crate (the repository's checkout or a git worktree of it, e.g. `/work/wt/NAME`).
fn shared_data() -> std::path::PathBuf {
    if let Some(d) = std::env::var_os("SPECTRAMAP_DATA") {
        return d.into();
    }
    let crate_dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    crate_dir.ancestors().map(|a| a.join("shared/data")).find(|d| d.is_dir()).unwrap_or_else(|| crate_dir.join("../../shared/data"))
}

fn warm(cfg: OdometryConfig, clouds: &[FusedCloud]) -> Odometry {
    let mut odo = Odometry::new(cfg).expect("valid config");
    for c in clouds {
        odo.track(c);
    }
    odo
}

/// Tracks `frame` with a clone of the warmed odometry and hands the clone back with the result,
/// so that criterion drops it outside the timing: freeing a cloned local map is the bench's
/// set-up, not odometry work (a tracker keeps its map from frame to frame).
fn track_once(mut odo: Odometry, frame: &FusedCloud) -> (TrackResult, Odometry) {
    let result = odo.track(frame);
    (result, odo)
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("odometry_640x480");
    group.sample_size(30);
    let dir = shared_data().join("7scenes_tsdf_demo");
    match datasets::seven_scenes(&dir, WARM_UP + 1) {
        Ok(seq) => {
            let lut = seq.camera.undistort_lut();
            let clouds: Vec<FusedCloud> = (0..seq.frames.len()).map(|i| seq.cloud(&lut, i).expect("readable frame")).collect();
            let mut cfg = OdometryConfig::default();
            cfg.loss.photometric_weight = 0.0;
            let odo = warm(cfg, &clouds[..WARM_UP]);
            let frame = &clouds[WARM_UP];
            group.bench_function("7scenes_depth_only", |b| b.iter_batched(|| odo.clone(), |o| track_once(o, frame), BatchSize::LargeInput));
        }
        Err(e) => println!("skipping 7scenes: {e} (the shared data is absent)"),
    }
    let cam = PinholeCamera::ideal(640, 480, 525.0, 525.0, 319.5, 239.5);
    let traj = scene::room_walk(60, 15.0);
    let clouds: Vec<FusedCloud> =
        traj.stamps.iter().zip(&traj.world_from_rgb).take(WARM_UP + 1).map(|(s, p)| scene::Scene::room().render(&cam, p, *s)).collect();
    let odo = {
        let mut o = Odometry::with_start_pose(OdometryConfig::default(), traj.world_from_rgb[0]).expect("valid config");
        for c in &clouds[..WARM_UP] {
            o.track(c);
        }
        o
    };
    let frame = &clouds[WARM_UP];
    group.bench_function("sim_room_photometric", |b| b.iter_batched(|| odo.clone(), |o| track_once(o, frame), BatchSize::LargeInput));
    // The simulated toilet walk of the 300-frame build, with the RGB camera: the direct term on.
    let sim = Simulator::new(SimConfig { frames: 300, ..SimConfig::default() }).expect("default simulator");
    let mut fuser = Fuser::new(sim.rig(), &FusionConfig::default()).expect("simulator rig");
    let clouds: Vec<FusedCloud> = (0..=WARM_UP)
        .map(|i| {
            let rgbd = sim.render_rgbd(i).expect("frame in the walk");
            let mut cloud = FusedCloud::default();
            fuser.fuse(FuseInput { rgbd: &rgbd, thermal: None, uv: None }, None, &mut cloud).expect("fusable frame");
            cloud
        })
        .collect();
    let start = sim.world_from_rgb(clouds[0].stamp);
    let odo = {
        let mut o =
            Odometry::with_start_pose(OdometryConfig::default(), start).expect("valid config").with_camera(sim.rig().rgb.camera.clone());
        for c in &clouds[..WARM_UP] {
            o.track(c);
        }
        o
    };
    let frame = &clouds[WARM_UP];
    group.bench_function("sim_toilet_direct", |b| b.iter_batched(|| odo.clone(), |o| track_once(o, frame), BatchSize::LargeInput));
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
