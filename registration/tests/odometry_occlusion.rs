//! The long ward walk's first slip (docs/odometry.md, session 5): looking down at the floor
//! between the ward's boxes, the direct photometric term used pixels on the boxes' outlines,
//! where the colour next to the edge belongs to whichever surface is in front from each
//! viewpoint; the pose slid by about half a millimetre a frame. Pixels near a depth jump are now
//! left out (`[odometry.direct] edge_margin_px`). Release-built like the other simulated tests.

use registration::fusion::{FuseInput, Fuser, FusionConfig};
use registration::odometry::{Odometry, OdometryConfig};
use registration::FusedCloud;
use sensors::sim::simulator::{SimConfig, Simulator};
use sensors::sim::RenderMode;
use sensors::trajectory::{evaluate, TrajectoryError};
use sensors::Trajectory;

/// First and last frame (exclusive) of the stretch, in `bench/long_walk.sh`'s 5,000-frame walk.
const STRETCH: (usize, usize) = (1600, 1660);

/// Tracks the stretch of the long walk (ward, seed 3, fast rendering, one 166.7 s loop) from
/// its true first pose with `cfg` and the RGB camera (the direct term on); (frames not tracked,
/// score against the truth).
fn track_stretch(cfg: &OdometryConfig) -> (usize, TrajectoryError) {
    let sim_cfg = SimConfig {
        scene: "ward".into(),
        frames: STRETCH.1,
        seed: 3,
        render: RenderMode::Fast,
        walk_duration_s: 5000.0 / 30.0,
        ..SimConfig::default()
    };
    let sim = Simulator::new(sim_cfg).expect("ward scene");
    let mut fuser = Fuser::new(sim.rig(), &FusionConfig::default()).expect("fuser");
    let mut cloud = FusedCloud::default();
    let mut odo: Option<Odometry> = None;
    let mut est = Trajectory::default();
    let mut bad = 0;
    for i in STRETCH.0..STRETCH.1 {
        let rgbd = sim.render_rgbd(i).expect("frame in range");
        fuser.fuse(FuseInput { rgbd: &rgbd, thermal: None, uv: None }, None, &mut cloud).expect("fuse");
        let o = odo.get_or_insert_with(|| {
            Odometry::with_start_pose(cfg.clone(), sim.world_from_rgb(cloud.stamp))
                .expect("valid config")
                .with_camera(sim.rig().rgb.camera.clone())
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
fn the_direct_term_does_not_slide_along_occlusion_boundaries() {
    let (bad, with_margin) = track_stretch(&OdometryConfig::default());
    let mut edges_kept = OdometryConfig::default();
    edges_kept.direct.edge_margin_px = 0;
    let (_, without) = track_stretch(&edges_kept);
    println!("ward floor between boxes, frames {STRETCH:?}: edge margin {with_margin:?}; none {without:?}");
    assert_eq!(bad, 0, "frames not tracked");
    assert!(with_margin.ate_rmse_m < 0.003, "ATE {} m", with_margin.ate_rmse_m);
    assert!(without.ate_rmse_m > 2.0 * with_margin.ate_rmse_m, "the edge pixels no longer make a difference: {without:?}");
}
