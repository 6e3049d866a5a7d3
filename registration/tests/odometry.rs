//! Odometry against simulated ground truth: a walk through a tiled room ending in front of one
//! flat wall, a pure flat-wall slide where point-to-plane alone is degenerate, and a burst of
//! empty depth frames from which tracking must recover.

#[path = "support/scene.rs"]
mod scene;

use nalgebra::Isometry3;
use registration::odometry::{FrameQuality, Odometry, OdometryConfig, TrackingState};
use registration::FusedCloud;
use scene::{render_all, room_walk, wall_slide, Scene};
use sensors::trajectory::evaluate;
use sensors::{PinholeCamera, Trajectory};

fn camera() -> PinholeCamera {
    PinholeCamera::ideal(160, 120, 130.0, 130.0, 79.5, 59.5)
}

fn test_config() -> OdometryConfig {
    let mut cfg = OdometryConfig::default();
    cfg.preprocess.pixel_stride = 1;
    cfg
}

fn run(cfg: OdometryConfig, clouds: &[FusedCloud], start: Isometry3<f64>) -> (Trajectory, Vec<registration::odometry::TrackResult>) {
    let mut odo = Odometry::with_start_pose(cfg, start).expect("valid config");
    let mut traj = Trajectory::default();
    let mut results = Vec::new();
    for c in clouds {
        let r = odo.track(c);
        traj.push(r.stamp, r.world_from_rgb);
        results.push(r);
    }
    (traj, results)
}

#[test]
fn room_walk_ending_at_a_flat_wall_stays_within_a_centimetre() {
    let cam = camera();
    let gt = room_walk(60, 15.0);
    let clouds = render_all(&Scene::room(), &cam, &gt);
    let (est, results) = run(test_config(), &clouds, gt.world_from_rgb[0]);
    let e = evaluate(&est, &gt, 1e-3).expect("stamps match");
    println!("room walk: {e:?}");
    assert!(results.iter().all(|r| r.quality.is_good()), "{:?}", results.iter().map(|r| r.quality).collect::<Vec<_>>());
    assert!(e.ate_rmse_m < 0.01, "ATE {} m", e.ate_rmse_m);
}

#[test]
fn photometric_term_holds_the_slide_along_a_flat_wall() {
    let cam = camera();
    let gt = wall_slide(30, 15.0);
    let clouds = render_all(&Scene::flat_wall(), &cam, &gt);
    let (est, results) = run(test_config(), &clouds, gt.world_from_rgb[0]);
    let e = evaluate(&est, &gt, 1e-3).expect("stamps match");
    let end_err =
        (est.world_from_rgb.last().expect("poses").translation.vector - gt.world_from_rgb.last().expect("poses").translation.vector).norm();
    println!("wall, photometric: {e:?}, end error {end_err} m");
    // The wall leaves translation along it and rotation about its normal to the appearance.
    let tracked: Vec<_> = results.iter().filter_map(|r| r.icp.as_ref()).collect();
    assert!(tracked.iter().all(|i| i.degenerate_directions.len() >= 3), "degeneracy not reported");
    assert!(
        tracked.iter().all(|i| i.degenerate_directions.iter().all(|d| d.constrained_by_appearance)),
        "{:?}",
        tracked.iter().map(|i| &i.degenerate_directions).collect::<Vec<_>>()
    );
    assert!(end_err < 0.01, "photometric odometry slid {end_err} m");

    // Geometry alone: the same frames, photometric term off; the slide goes unobserved.
    let mut geo = test_config();
    geo.loss.photometric_weight = 0.0;
    let (est_g, results_g) = run(geo, &clouds, gt.world_from_rgb[0]);
    let end_err_g = (est_g.world_from_rgb.last().expect("poses").translation.vector
        - gt.world_from_rgb.last().expect("poses").translation.vector)
        .norm();
    println!("wall, geometric only: end error {end_err_g} m");
    assert!(results_g.iter().filter_map(|r| r.icp.as_ref()).all(|i| i.degenerate_directions.iter().all(|d| !d.constrained_by_appearance)));
    assert!(end_err_g > 5.0 * end_err.max(0.002), "geometric ICP should slide on a flat wall: {end_err_g} vs {end_err}");
}

#[test]
fn tracking_loss_after_empty_depth_frames_is_reported_and_recovered() {
    let cam = camera();
    let gt = room_walk(40, 15.0);
    let mut clouds = render_all(&Scene::room(), &cam, &gt);
    for c in &mut clouds[15..20] {
        let (w, h, s) = (c.width, c.height, c.stamp);
        c.resize(w, h);
        c.stamp = s;
    }
    let mut odo = Odometry::with_start_pose(test_config(), gt.world_from_rgb[0]).expect("valid config");
    let mut est = Trajectory::default();
    let mut points_before = 0;
    for (i, c) in clouds.iter().enumerate() {
        let r = odo.track(c);
        if i == 14 {
            points_before = odo.map().point_count();
        }
        if (15..20).contains(&i) {
            assert!(!r.integrated, "frame {i} integrated");
            assert!(matches!(r.quality, FrameQuality::TooFewPoints { .. }));
            assert_eq!(r.state, TrackingState::Lost { since: clouds[15].stamp });
            assert_eq!(odo.map().point_count(), points_before, "nothing may be integrated while lost");
        } else {
            assert!(r.integrated, "frame {i}: {:?}", r.quality);
            assert_eq!(r.state, TrackingState::Tracking);
            est.push(r.stamp, r.world_from_rgb);
        }
    }
    let losses = odo.losses();
    assert_eq!(losses.len(), 1);
    assert_eq!(losses[0].start, clouds[15].stamp);
    assert_eq!(losses[0].last_failed, clouds[19].stamp);
    assert_eq!(losses[0].recovered, Some(clouds[20].stamp));
    assert_eq!(losses[0].frames, 5);
    let e = evaluate(&est, &gt, 1e-3).expect("stamps match");
    println!("after recovery: {e:?}");
    assert!(e.ate_rmse_m < 0.015, "ATE {} m", e.ate_rmse_m);
}

#[test]
fn a_long_loss_restarts_the_local_map_and_tracking_resumes() {
    let cam = camera();
    let gt = room_walk(50, 15.0);
    let mut clouds = render_all(&Scene::room(), &cam, &gt);
    // 20 frames without depth: longer than `max_lost_frames` (15).
    for c in &mut clouds[10..30] {
        let (w, h, s) = (c.width, c.height, c.stamp);
        c.resize(w, h);
        c.stamp = s;
    }
    let cfg = test_config();
    assert_eq!(cfg.tracking.max_lost_frames, 15);
    let mut odo = Odometry::with_start_pose(cfg, gt.world_from_rgb[0]).expect("valid config");
    let mut after = Trajectory::default();
    let mut truth = Trajectory::default();
    for (i, c) in clouds.iter().enumerate() {
        let r = odo.track(c);
        if (10..30).contains(&i) {
            assert!(!r.integrated, "frame {i} integrated while lost");
        } else {
            assert!(r.integrated, "frame {i}: {:?}", r.quality);
            assert_eq!(r.state, TrackingState::Tracking);
        }
        if i == 30 {
            assert_eq!(r.quality, FrameQuality::First, "the first frame after the loss starts a new map");
        }
        if i >= 30 {
            after.push(r.stamp, r.world_from_rgb);
            truth.push(gt.stamps[i], gt.world_from_rgb[i]);
        }
    }
    let losses = odo.losses();
    assert_eq!(losses.len(), 1);
    assert_eq!(losses[0].frames, 20);
    assert!(losses[0].map_reset);
    assert_eq!(losses[0].recovered, Some(clouds[30].stamp));
    // The poses after the restart are consistent among themselves (aligned as a whole).
    let e = evaluate(&after, &truth, 1e-3).expect("stamps match");
    assert!(e.ate_rmse_m < 0.015, "ATE after the restart {} m", e.ate_rmse_m);
}
