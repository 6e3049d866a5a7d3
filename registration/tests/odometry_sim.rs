//! Odometry on a short simulated walk through the toilet scene: RGB-D frames from
//! `sensors::sim::Simulator`, fused with the true rig by `registration::fusion::Fuser`, tracked
//! from the true first pose, scored against the simulator's trajectory.

use registration::fusion::{FuseInput, Fuser, FusionConfig};
use registration::odometry::{Odometry, OdometryConfig};
use registration::FusedCloud;
use sensors::sim::simulator::{SimConfig, Simulator};
use sensors::trajectory::{evaluate, TrajectoryError};
use sensors::Trajectory;

/// Renders `cfg`'s RGB-D frames, fuses them with the true rig, tracks them with the default
/// odometry from the true first pose; (frames not tracked, score against the truth).
fn track_walk(cfg: SimConfig) -> (usize, TrajectoryError) {
    let frames = cfg.frames;
    let sim = Simulator::new(cfg).expect("toilet scene");
    let mut fuser = Fuser::new(sim.rig(), &FusionConfig::default()).expect("fuser");
    let mut cloud = FusedCloud::default();
    let mut odo: Option<Odometry> = None;
    let mut est = Trajectory::default();
    let mut bad = 0;
    for i in 0..frames {
        let rgbd = sim.render_rgbd(i).expect("frame in range");
        fuser.fuse(FuseInput { rgbd: &rgbd, thermal: None, uv: None }, None, &mut cloud).expect("fuse");
        let o = odo.get_or_insert_with(|| {
            Odometry::with_start_pose(OdometryConfig::default(), sim.world_from_rgb(cloud.stamp)).expect("valid config")
        });
        let r = o.track(&cloud);
        if !r.quality.is_good() {
            bad += 1;
        }
        est.push(r.stamp, r.world_from_rgb);
    }
    (bad, evaluate(&est, &sim.trajectory(), 1e-3).expect("stamps match the truth"))
}

#[test]
fn simulated_toilet_walk_of_40_frames_tracks_within_a_few_millimetres() {
    let (bad, e) = track_walk(SimConfig { frames: 40, seed: 1, ..SimConfig::default() });
    println!("simulated toilet walk, 40 frames: {bad} not tracked, {e:?}");
    assert_eq!(bad, 0, "frames not tracked");
    assert!(e.ate_rmse_m < BOUND_M, "ATE {} m", e.ate_rmse_m);
}

/// The ATE bound this walk is held to, metres (measured: 1.5 mm RMSE, 3.7 mm max, all 40 frames tracked).
const BOUND_M: f64 = 0.003;

/// 120 frames of the toilet walk at a third of the simulator's default speed (a 24 s loop: up to
/// ~10 mm and 1.2 deg per frame), fused with the true rig and tracked with the defaults.
/// Measured 4.1 mm RMSE, all frames tracked; before the accepted rotations were renormalised the
/// same walk gave 291 mm with 8 frames lost (docs/odometry.md).
#[test]
fn simulated_walk_at_hand_held_speed_tracks_within_a_centimetre() {
    let (bad, e) = track_walk(SimConfig { frames: 120, seed: 1, walk_duration_s: 24.0, ..SimConfig::default() });
    println!("simulated toilet walk at hand-held speed, 120 frames: {bad} not tracked, {e:?}");
    assert_eq!(bad, 0, "frames not tracked");
    assert!(e.ate_rmse_m < 0.01, "ATE {} m", e.ate_rmse_m);
}
