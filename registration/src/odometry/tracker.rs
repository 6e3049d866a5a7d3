//! The odometry driver: preprocess → predict → threshold → coarse-to-fine registration →
//! quality gate → integrate, as in KISS-ICP's `RegisterFrame`, plus tracking-loss handling.
//! The integration of an accepted frame runs at the start of the next frame, beside its
//! preprocessing, so that the map update (one core per map) overlaps parallel work.

use std::time::Instant;

use nalgebra::{Isometry3, Vector3, Vector6};
use sensors::{PinholeCamera, Stamp};

use super::config::KernelKind;
use super::config::{OdometryConfig, TrackingConfig};
use super::degeneracy::{degenerate_directions, unobservable_directions};
use super::direct::{luma_image, select_points, DirectPoint, DirectReference, DirectTerm, ImagePyramid, Selection};
use super::error::Result;
use super::gauss_newton::{Alignment, GaussNewton, MotionPrior};
use super::kernel::Kernel;
use super::local_map::LocalMap;
use super::preprocess::{Preprocessed, Preprocessor};
use super::residuals::{Channel, Photometric, PointToPlane, Residual};
use super::result::{FrameQuality, IcpResult, TrackResult, TrackingLoss, TrackingState};
use super::threshold::AdaptiveThreshold;
use crate::cloud::FusedCloud;

/// Largest gap between frames over which the constant-velocity model is trusted, seconds.
const MAX_PREDICTION_GAP_S: f64 = 2.0;

/// Frame-to-local-map ICP odometry.
#[derive(Debug, Clone)]
pub struct Odometry {
    cfg: OdometryConfig,
    preprocessor: Preprocessor,
    map: LocalMap,
    /// The same map on a coarser voxel grid, for the coarse stage's wider reach.
    coarse_map: LocalMap,
    threshold: AdaptiveThreshold,
    start: Isometry3<f64>,
    /// Last two trusted poses with their stamps (newest last).
    trusted: Vec<(Stamp, Isometry3<f64>)>,
    state: TrackingState,
    losses: Vec<TrackingLoss>,
    /// The RGB camera, for the direct photometric term.
    camera: Option<PinholeCamera>,
    /// The last integrated frame's image pyramid and pose (the direct term's reference).
    reference: Option<DirectReference>,
    /// The last accepted frame, not yet added to the local maps: it is integrated at the start of
    /// the next [`Odometry::track`], beside that frame's preprocessing (which does not read the
    /// maps), so that the one-core map update overlaps parallel work. Every registration still
    /// sees every accepted frame before it.
    pending: Option<PendingFrame>,
}

/// An accepted frame's points and pose, waiting to be added to the local maps.
#[derive(Debug, Clone)]
struct PendingFrame {
    frame: Preprocessed,
    world_from_rgb: Isometry3<f64>,
}

impl PendingFrame {
    /// Adds the frame to the fine map and its registration points to the coarse map, side by side.
    fn integrate(self, map: &mut LocalMap, coarse_map: &mut LocalMap) {
        let (frame, pose) = (&self.frame, &self.world_from_rgb);
        rayon::join(|| map.integrate(&frame.map_points, pose), || coarse_map.integrate(&frame.register_points, pose));
    }
}

impl Odometry {
    /// An odometry whose world frame is the first RGB-D frame's camera frame.
    pub fn new(cfg: OdometryConfig) -> Result<Self> {
        Self::with_start_pose(cfg, Isometry3::identity())
    }

    /// An odometry whose first RGB-D frame sits at `world_from_rgb`.
    pub fn with_start_pose(cfg: OdometryConfig, world_from_rgb: Isometry3<f64>) -> Result<Self> {
        cfg.validate()?;
        Ok(Odometry {
            preprocessor: Preprocessor::new(
                cfg.preprocess.clone(),
                cfg.local_map.voxel_size_m,
                cfg.loss.photometric_weight > 0.0 || cfg.loss.thermal_weight > 0.0,
            ),
            map: LocalMap::new(cfg.local_map.clone()),
            coarse_map: LocalMap::new(coarse_map_config(&cfg)),
            threshold: AdaptiveThreshold::new(cfg.threshold.clone()),
            start: world_from_rgb,
            trusted: Vec::with_capacity(2),
            state: TrackingState::Initializing,
            losses: Vec::new(),
            camera: None,
            reference: None,
            pending: None,
            cfg,
        })
    }

    /// The same odometry with the RGB camera the frames come from, which turns on the direct
    /// photometric term (`[odometry.direct]`, when its weight is positive).
    pub fn with_camera(mut self, camera: PinholeCamera) -> Self {
        self.camera = Some(camera);
        self
    }

    /// The local map, with every accepted frame integrated (the last one is added now if it was
    /// still pending).
    pub fn map(&mut self) -> &LocalMap {
        if let Some(p) = self.pending.take() {
            p.integrate(&mut self.map, &mut self.coarse_map);
        }
        &self.map
    }

    /// The tracking state.
    pub fn state(&self) -> TrackingState {
        self.state
    }

    /// Every tracking loss so far, with its stamps.
    pub fn losses(&self) -> &[TrackingLoss] {
        &self.losses
    }

    /// Tracks one fused frame: its pose in the world, the registration's quality, and whether it
    /// was added to the local map.
    pub fn track(&mut self, cloud: &FusedCloud) -> TrackResult {
        // One hand-over to the thread pool a frame: called from outside it, each of the frame's
        // two dozen parallel sections (preprocessing, every Gauss-Newton iteration) would be
        // queued to the pool while this thread sleeps until it is done; run on a worker, they
        // are split on the spot and the worker takes part.
        rayon::scope(|_| self.track_on_worker(cloud))
    }

    fn track_on_worker(&mut self, cloud: &FusedCloud) -> TrackResult {
        let t0 = Instant::now();
        let stamp = cloud.stamp;
        // 1. Downsample: fine points for the map, coarser ones to register.
        // The direct term's pyramid and textured pixels are built on the other core meanwhile.
        // The grey image, when the preprocessing or the direct term reads it.
        let luma = if self.preprocessor.reads_luma() || self.direct_enabled() { luma_image(cloud) } else { Vec::new() };
        let (w, h) = (cloud.width as usize, cloud.height as usize);
        // The last accepted frame joins the local maps meanwhile (it only has to be there before
        // the registration below).
        let direct = &self.cfg.direct;
        let direct_enabled = self.direct_enabled();
        let preprocessor = &self.preprocessor;
        let pending = self.pending.take();
        let (map, coarse_map) = (&mut self.map, &mut self.coarse_map);
        let ((frame, (pyramid, direct_points)), ()) = rayon::join(
            || {
                rayon::join(
                    || preprocessor.preprocess_with_luma(cloud, &luma),
                    || {
                        let pyramid = direct_enabled.then(|| ImagePyramid::from_luma(w, h, &luma, direct.levels)).flatten();
                        let points = match &pyramid {
                            Some(p) => select_points(cloud, p, &Selection::new(direct)),
                            None => Vec::new(),
                        };
                        (pyramid, points)
                    },
                )
            },
            || {
                if let Some(p) = pending {
                    p.integrate(map, coarse_map);
                }
            },
        );
        // 2. Predict the pose with the constant-velocity model.
        let predicted = self.predict(stamp);
        let mut result = TrackResult {
            stamp,
            world_from_rgb: predicted,
            icp: None,
            quality: FrameQuality::TooFewPoints { points: frame.register_points.len() },
            integrated: false,
            state: self.state,
            seconds: 0.0,
        };
        if frame.register_points.len() < self.cfg.tracking.min_points {
            self.fail(stamp, &mut result);
        } else if self.map.is_empty() || self.lost_too_long() {
            if self.lost_too_long() {
                // The rig has moved on while lost: start a new local map where it is believed to be.
                self.map.clear();
                self.coarse_map.clear();
                self.reference = None;
                if let Some(loss) = self.losses.last_mut() {
                    loss.map_reset = true;
                }
            }
            // First frame with depth (or first after the map was lost): start the map here.
            let pose = if self.trusted.is_empty() { self.start } else { predicted };
            self.accept(stamp, pose, frame, FrameQuality::First, &mut result);
            self.set_reference(pyramid, pose);
        } else {
            // 3. Threshold from the recent motion; wide when re-acquiring after a loss.
            let recovering = matches!(self.state, TrackingState::Lost { .. });
            let threshold = if recovering { self.threshold.initial() } else { self.threshold.value() };
            // 4. Coarse-to-fine registration against the local map.
            let (alignment, iterations) = self.register(&frame, &direct_points, predicted, threshold, recovering);
            let icp = self.icp_result(&alignment, iterations, threshold);
            let pose = alignment.world_from_rgb;
            let quality = match divergence(&predicted, &pose) {
                Some(moved_m) => FrameQuality::Diverged { moved_m },
                None => match self.trusted.last().and_then(|(s, p)| implausible(&self.cfg.tracking, stamp.secs_since(*s), p, &pose)) {
                    Some(q) => q,
                    None => judge(&self.cfg.tracking, &icp),
                },
            };
            result.icp = Some(icp);
            if quality.is_good() {
                if !recovering {
                    self.threshold.update(&(predicted.inverse() * pose));
                }
                // 5. Integrate the frame into the local map.
                self.accept(stamp, pose, frame, quality, &mut result);
                self.set_reference(pyramid, pose);
            } else {
                result.quality = quality;
                self.fail(stamp, &mut result);
            }
        }
        result.state = self.state;
        result.seconds = t0.elapsed().as_secs_f64();
        result
    }

    /// Whether tracking has been lost for `max_lost_frames` frames or more.
    fn lost_too_long(&self) -> bool {
        let max = self.cfg.tracking.max_lost_frames;
        max > 0 && matches!(self.state, TrackingState::Lost { .. }) && self.losses.last().is_some_and(|l| l.frames >= max)
    }

    fn direct_enabled(&self) -> bool {
        self.camera.is_some() && self.cfg.direct.weight > 0.0
    }

    fn set_reference(&mut self, pyramid: Option<ImagePyramid>, world_from_rgb: Isometry3<f64>) {
        self.reference = pyramid.map(|pyramid| DirectReference { pyramid, world_from_rgb });
    }

    /// Takes the frame at `pose` as tracked: it joins the local maps before the next registration.
    fn accept(&mut self, stamp: Stamp, mut pose: Isometry3<f64>, frame: Preprocessed, quality: FrameQuality, result: &mut TrackResult) {
        // Thousands of compositions must not let the rotation drift off the unit sphere.
        pose.rotation.renormalize();
        self.pending = Some(PendingFrame { frame, world_from_rgb: pose });
        if self.trusted.len() == 2 {
            self.trusted.remove(0);
        }
        self.trusted.push((stamp, pose));
        if let TrackingState::Lost { .. } = self.state {
            if let Some(loss) = self.losses.last_mut() {
                loss.recovered = Some(stamp);
            }
        }
        self.state = TrackingState::Tracking;
        result.world_from_rgb = pose;
        result.quality = quality;
        result.integrated = true;
    }

    fn fail(&mut self, stamp: Stamp, result: &mut TrackResult) {
        match self.state {
            TrackingState::Lost { .. } => {
                if let Some(loss) = self.losses.last_mut() {
                    loss.last_failed = stamp;
                    loss.frames += 1;
                }
            }
            TrackingState::Tracking => {
                self.state = TrackingState::Lost { since: stamp };
                self.losses.push(TrackingLoss { start: stamp, last_failed: stamp, recovered: None, frames: 1, map_reset: false });
            }
            TrackingState::Initializing => {}
        }
        if self.trusted.is_empty() {
            result.world_from_rgb = self.start;
        }
    }

    /// Constant velocity: the last trusted motion, scaled to the time since the last trusted frame.
    fn predict(&self, stamp: Stamp) -> Isometry3<f64> {
        match self.trusted.as_slice() {
            [] => self.start,
            [(_, p)] => *p,
            [(s0, p0), (s1, p1)] => {
                let dt_prev = s1.secs_since(*s0);
                let dt = stamp.secs_since(*s1);
                let delta = p0.inverse() * p1; // rgb0_from_rgb1, in the body frame
                let scale = if dt_prev > 0.0 && dt > 0.0 && dt <= MAX_PREDICTION_GAP_S { dt / dt_prev } else { 1.0 };
                let p = p1 * scale_motion(&delta, scale.min(10.0));
                if is_finite_pose(&p) {
                    p
                } else {
                    *p1
                }
            }
            _ => self.start,
        }
    }

    fn register(
        &self,
        frame: &Preprocessed,
        direct_points: &[DirectPoint],
        predicted: Isometry3<f64>,
        threshold: f64,
        recovering: bool,
    ) -> (Alignment, usize) {
        let l = &self.cfg.loss;
        let geometric_scale = |thr: f64| (thr * l.geometric_kernel_fraction).max(l.min_geometric_kernel_m);
        let photometric = Photometric {
            channel: Channel::Intensity,
            weight: l.photometric_weight,
            kernel: Kernel::new(l.photometric_kernel, l.photometric_kernel_scale),
        };
        let thermal = Photometric {
            channel: Channel::Temperature,
            weight: l.thermal_weight,
            kernel: Kernel::new(l.photometric_kernel, l.thermal_kernel_k),
        };
        let prior = (!recovering && l.prior_translation_weight + l.prior_rotation_weight > 0.0).then(|| {
            let (t, r) = (l.prior_translation_weight, l.prior_rotation_weight);
            MotionPrior { predicted, information: Vector6::new(t, t, t, r, r, r) }
        });
        // Depth noise grows with z²: pairs are whitened relative to the frame's median depth.
        let noise_reference_m = if l.depth_noise_weighting { median_depth(&frame.register_points) } else { 0.0 };
        let crit = &self.cfg.convergence;
        let mut pose = predicted;
        let mut iterations = 0;
        // The direct photometric term against the last integrated frame's image, if any.
        let direct = match (&self.camera, &self.reference) {
            (Some(camera), Some(reference)) if !recovering && !direct_points.is_empty() => Some(DirectTerm::new(
                camera,
                reference,
                direct_points,
                self.cfg.direct.weight,
                Kernel::new(KernelKind::GemanMcClure, self.cfg.direct.kernel_scale),
            )),
            _ => None,
        };
        let levels = direct.as_ref().map_or(1, |d| self.cfg.direct.levels.min(reference_levels(d)));
        // Coarse stage: fewer points against the coarse map, twice the threshold, so that the
        // 27-neighbourhood reaches further; the direct term on the coarsest image.
        if crit.coarse_iterations > 0 && !frame.coarse_points.is_empty() && !self.coarse_map.is_empty() {
            let thr = (2.0 * threshold).min(self.cfg.threshold.max_m.max(threshold));
            let p2p = PointToPlane {
                kernel: Kernel::new(l.geometric_kernel, geometric_scale(thr)),
                symmetric: l.symmetric_point_to_plane,
                noise_reference_m,
            };
            let terms = residual_set(&p2p, &photometric, &thermal);
            let gn = GaussNewton {
                map: &self.coarse_map,
                residuals: &terms,
                prior,
                min_update: crit.min_update,
                direct: direct.as_ref().map(|d| (d, levels - 1)),
            };
            let a = gn.align(&frame.coarse_points, pose, thr, 1, crit.coarse_iterations);
            iterations += a.iterations;
            if a.correspondences >= 6 {
                pose = a.world_from_rgb;
            }
        }
        // Fine stage: the 27-neighbourhood of the fine map; with the direct term once per
        // pyramid level, coarse to fine.
        let radius = 1;
        let p2p = PointToPlane {
            kernel: Kernel::new(l.geometric_kernel, geometric_scale(threshold)),
            symmetric: l.symmetric_point_to_plane,
            noise_reference_m,
        };
        let terms = residual_set(&p2p, &photometric, &thermal);
        let Some(direct) = &direct else {
            let gn = GaussNewton { map: &self.map, residuals: &terms, prior, min_update: crit.min_update, direct: None };
            let a = gn.align(&frame.register_points, pose, threshold, radius, crit.fine_iterations);
            iterations += a.iterations;
            return (a, iterations);
        };
        let per_level = crit.fine_iterations.div_ceil(levels).max(3);
        let mut last = None;
        for level in (0..levels).rev() {
            let gn = GaussNewton { map: &self.map, residuals: &terms, prior, min_update: crit.min_update, direct: Some((direct, level)) };
            let a = gn.align(&frame.register_points, pose, threshold, radius, per_level);
            iterations += a.iterations;
            pose = a.world_from_rgb;
            last = Some(a);
        }
        let a = last.unwrap_or_else(|| {
            GaussNewton { map: &self.map, residuals: &terms, prior, min_update: crit.min_update, direct: None }.align(
                &frame.register_points,
                pose,
                threshold,
                radius,
                crit.fine_iterations,
            )
        });
        (a, iterations)
    }

    fn icp_result(&self, a: &Alignment, iterations: usize, threshold: f64) -> IcpResult {
        let fitness = if a.points == 0 { 0.0 } else { a.correspondences as f64 / a.points as f64 };
        let inlier_rmse = if a.correspondences == 0 { f64::INFINITY } else { (a.geometric_sse / a.correspondences as f64).sqrt() };
        let range = self.observability_range();
        let (weakest_std_m, _) = unobservable_directions(&a.hessian, range, inlier_rmse, f64::INFINITY);
        IcpResult {
            rgb_from_map: a.world_from_rgb.inverse(),
            fitness,
            inlier_rmse,
            iterations,
            degenerate_directions: degenerate_directions(&a.hessian_geometric, &a.hessian, range, self.cfg.tracking.degeneracy_ratio),
            threshold_m: threshold,
            points: a.points,
            weakest_std_m,
            unobservable: self.cfg.tracking.max_pose_std_m > 0.0 && weakest_std_m > self.cfg.tracking.max_pose_std_m,
        }
    }

    /// Range that turns rotations into metres of arc for the degeneracy measures, metres.
    fn observability_range(&self) -> f64 {
        self.cfg.threshold.range_m.min(self.cfg.preprocess.max_range_m) / 2.0
    }
}

/// Median depth of `points`, metres (0 when there are none).
fn median_depth(points: &[super::preprocess::FramePoint]) -> f64 {
    let mut z: Vec<f32> = points.iter().map(|p| p.position.z).collect();
    if z.is_empty() {
        return 0.0;
    }
    let mid = z.len() / 2;
    let (_, m, _) = z.select_nth_unstable_by(mid, f32::total_cmp);
    *m as f64
}

/// Pyramid levels of the direct term's reference image.
fn reference_levels(term: &DirectTerm<'_>) -> usize {
    term.reference.pyramid.levels().max(1)
}

/// The coarse map: voxels `coarse_voxel_factor` times the fine ones, otherwise the same.
fn coarse_map_config(cfg: &OdometryConfig) -> super::config::LocalMapConfig {
    let mut c = cfg.local_map.clone();
    c.voxel_size_m *= cfg.preprocess.coarse_voxel_factor;
    c
}

/// The active residual terms: point-to-plane always, photometric and thermal when weighted.
fn residual_set<'a>(p2p: &'a PointToPlane, photometric: &'a Photometric, thermal: &'a Photometric) -> Vec<&'a dyn Residual> {
    let mut v: Vec<&dyn Residual> = vec![p2p];
    if photometric.weight > 0.0 {
        v.push(photometric);
    }
    if thermal.weight > 0.0 {
        v.push(thermal);
    }
    v
}

/// Farthest a registration may end from the prediction, metres and radians: beyond that the
/// solution has run off (no hand-held rig moves so between frames the prediction got wrong).
const MAX_CORRECTION_M: f64 = 0.5;
const MAX_CORRECTION_RAD: f64 = 0.6;

/// Whether every number of a pose is finite.
fn is_finite_pose(p: &Isometry3<f64>) -> bool {
    p.translation.vector.iter().chain(p.rotation.coords.iter()).all(|v| v.is_finite())
}

/// `Some(distance from the prediction)` when a registered pose has run off.
fn divergence(predicted: &Isometry3<f64>, pose: &Isometry3<f64>) -> Option<f64> {
    if !is_finite_pose(pose) {
        return Some(f64::INFINITY);
    }
    let d = predicted.inverse() * pose;
    let moved = d.translation.vector.norm();
    (moved > MAX_CORRECTION_M || d.rotation.angle() > MAX_CORRECTION_RAD).then_some(moved)
}

/// `ImplausibleMotion` when going from `last` (the last trusted pose) to `pose` in `dt` seconds
/// is faster than `cfg` believes a hand-held rig moves (None when it is not, or `dt` is unknown).
fn implausible(cfg: &TrackingConfig, dt: f64, last: &Isometry3<f64>, pose: &Isometry3<f64>) -> Option<FrameQuality> {
    if !(dt > 0.0) {
        return None;
    }
    let d = last.inverse() * pose;
    let speed_mps = d.translation.vector.norm() / dt;
    let turn_deg_s = d.rotation.angle().to_degrees() / dt;
    let too_fast = cfg.max_speed_mps > 0.0 && speed_mps > cfg.max_speed_mps;
    let too_quick = cfg.max_turn_deg_s > 0.0 && turn_deg_s > cfg.max_turn_deg_s;
    (too_fast || too_quick).then_some(FrameQuality::ImplausibleMotion { speed_mps, turn_deg_s })
}

/// The quality gate of a registration.
fn judge(cfg: &TrackingConfig, icp: &IcpResult) -> FrameQuality {
    if icp.fitness < cfg.min_fitness {
        FrameQuality::PoorFitness { fitness: icp.fitness }
    } else if !(icp.inlier_rmse <= cfg.max_inlier_rmse_m) {
        FrameQuality::HighRmse { inlier_rmse: icp.inlier_rmse }
    } else {
        FrameQuality::Good
    }
}

/// `delta` scaled along its screw by `s` (translation and rotation angle times `s`).
fn scale_motion(delta: &Isometry3<f64>, s: f64) -> Isometry3<f64> {
    if (s - 1.0).abs() < 1e-9 {
        return *delta;
    }
    let t: Vector3<f64> = delta.translation.vector * s;
    Isometry3::new(t, delta.rotation.scaled_axis() * s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_registration_far_from_the_prediction_or_not_finite_has_diverged() {
        let p = Isometry3::translation(1.0, 2.0, 0.5);
        assert_eq!(divergence(&p, &(p * Isometry3::translation(0.05, 0.0, 0.0))), None);
        assert!(divergence(&p, &(p * Isometry3::translation(0.8, 0.0, 0.0))).is_some());
        assert!(divergence(&p, &(p * Isometry3::rotation(Vector3::new(0.0, 1.0, 0.0)))).is_some());
        assert_eq!(divergence(&p, &Isometry3::translation(f64::NAN, 0.0, 0.0)), Some(f64::INFINITY));
    }

    #[test]
    fn a_motion_faster_than_a_hand_held_rig_is_implausible() {
        let cfg = TrackingConfig::default();
        let p = Isometry3::translation(1.0, 2.0, 0.5);
        // A walk (1.2 m/s) and a quick look round (135 deg/s) at 30 Hz are believable.
        let walk = p * Isometry3::new(Vector3::new(0.04, 0.0, 0.0), Vector3::new(0.0, 4.5f64.to_radians(), 0.0));
        assert_eq!(implausible(&cfg, 1.0 / 30.0, &p, &walk), None);
        // 20 degrees in one frame (600 deg/s) or 15 cm (4.5 m/s) are not.
        let spin = p * Isometry3::rotation(Vector3::new(0.0, 20f64.to_radians(), 0.0));
        assert!(matches!(implausible(&cfg, 1.0 / 30.0, &p, &spin), Some(FrameQuality::ImplausibleMotion { .. })));
        let jump = p * Isometry3::translation(0.15, 0.0, 0.0);
        assert!(matches!(implausible(&cfg, 1.0 / 30.0, &p, &jump), Some(FrameQuality::ImplausibleMotion { .. })));
        // The same motions spread over a second (keyframes) are, and 0 turns the check off.
        assert_eq!(implausible(&cfg, 1.0, &p, &spin), None);
        let off = TrackingConfig { max_speed_mps: 0.0, max_turn_deg_s: 0.0, ..cfg };
        assert_eq!(implausible(&off, 1.0 / 30.0, &p, &spin), None);
        // Unknown time between the frames: no judgement.
        assert_eq!(implausible(&cfg, 0.0, &p, &spin), None);
    }
}
