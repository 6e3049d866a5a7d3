//! The rig's joint calibration: one optimisation over all cameras and all views, with board
//! poses in the RGB frame, every camera's intrinsics, and `cam_from_rgb` of the thermal and UV
//! cameras. The start composes, for each view both cameras saw, the two board poses (the
//! paper's eq. 6: cam_from_rgb = cam_from_board · rgb_from_board⁻¹) and averages them.

use std::collections::BTreeMap;

use nalgebra::{Isometry3, Point2, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};

use crate::bundle::{Bundle, BundleState, Observation};
use crate::config::CalibConfig;
use crate::error::{CalibError, Result};
use crate::intrinsics::{centre_noise, debias, observation_rms, parameter_std, DroppedView, IntrinsicsResult};
use crate::lm::solve;
use crate::projection::Intrinsics;

/// The joint solution.
#[derive(Debug, Clone)]
pub struct JointResult {
    /// Per camera (input order): intrinsics.
    pub intrinsics: Vec<Intrinsics>,
    /// Per camera: intrinsics standard deviations.
    pub intrinsics_std: Vec<Intrinsics>,
    /// Per camera: `cam_from_rgb` (identity for camera 0, the RGB camera).
    pub cam_from_rgb: Vec<Isometry3<f64>>,
    /// Per camera: standard deviations of `cam_from_rgb`'s translation (metres) and rotation
    /// (radians, about x, y, z of the camera frame).
    pub cam_from_rgb_std: Vec<([f64; 3], [f64; 3])>,
    /// Per camera: (stem, RMS px, residual vectors px) of every used view.
    pub views: Vec<Vec<(String, f64, Vec<nalgebra::Vector2<f64>>)>>,
    /// Per camera: RMS over its used views, pixels.
    pub rms_px: Vec<f64>,
    /// Per camera: views dropped as outliers in the joint step.
    pub dropped: Vec<Vec<DroppedView>>,
    /// `rgb_from_board` of every view, by stem.
    pub rgb_from_board: BTreeMap<String, Isometry3<f64>>,
}

/// The mean of rigid transforms (translations averaged, rotations by the normalised quaternion sum).
fn mean_pose(ps: &[Isometry3<f64>]) -> Option<Isometry3<f64>> {
    let first = ps.first()?.rotation;
    let mut q = Quaternion::new(0.0, 0.0, 0.0, 0.0);
    let mut t = Vector3::zeros();
    for p in ps {
        let r = p.rotation.into_inner();
        q += if r.dot(&first.into_inner()) < 0.0 { -r } else { r };
        t += p.translation.vector;
    }
    Some(Isometry3::from_parts(Translation3::from(t / ps.len() as f64), UnitQuaternion::from_quaternion(q)))
}

/// Jointly refines `cams` (camera 0 must be the RGB camera); `names` name them in errors.
pub fn calibrate_joint(
    names: &[&str],
    object: &[Point3<f64>],
    radius_m: f64,
    cams: &[&IntrinsicsResult],
    cfg: &CalibConfig,
) -> Result<JointResult> {
    let fail = |reason: String| CalibError::Failed { camera: "rig".into(), reason };
    let rgb = cams[0];
    let rgb_pose: BTreeMap<&str, Isometry3<f64>> = rgb.views.iter().map(|(s, p, _)| (s.as_str(), *p)).collect();
    // Start: eq. 6 per shared view, averaged.
    let mut cam_from_rgb = vec![Isometry3::identity()];
    for (c, r) in cams.iter().enumerate().skip(1) {
        let per_view: Vec<Isometry3<f64>> =
            r.views.iter().filter_map(|(s, p, _)| rgb_pose.get(s.as_str()).map(|b| p * b.inverse())).collect();
        let start = mean_pose(&per_view).ok_or_else(|| CalibError::Failed {
            camera: names[c].into(),
            reason: format!(
                "no view where both {} and {} detected the board: cannot place {} relative to rgb (images pair by file stem)",
                names[0], names[c], names[c]
            ),
        })?;
        cam_from_rgb.push(start);
    }
    // Views: every stem any camera used; board pose from RGB where it saw it.
    let mut rgb_from_board: BTreeMap<String, Isometry3<f64>> = BTreeMap::new();
    for (c, r) in cams.iter().enumerate() {
        for (s, p, _) in &r.views {
            rgb_from_board.entry(s.clone()).or_insert_with(|| if c == 0 { *p } else { cam_from_rgb[c].inverse() * p });
        }
    }
    let stems: Vec<String> = rgb_from_board.keys().cloned().collect();
    let view_index: BTreeMap<&str, usize> = stems.iter().enumerate().map(|(i, s)| (s.as_str(), i)).collect();
    let raw: Vec<Vec<(usize, &Vec<Point2<f64>>)>> =
        cams.iter().map(|r| r.views.iter().map(|(s, _, px)| (view_index[s.as_str()], px)).collect()).collect();

    let mut state = BundleState {
        intrinsics: cams.iter().map(|r| r.intrinsics).collect(),
        cam_from_ref: cam_from_rgb,
        ref_from_board: stems.iter().map(|s| rgb_from_board[s]).collect(),
    };
    let mut excluded: Vec<Vec<usize>> = vec![Vec::new(); cams.len()];
    let mut dropped: Vec<Vec<DroppedView>> = vec![Vec::new(); cams.len()];
    let free_extr: Vec<bool> = (0..cams.len()).map(|c| c != 0).collect();
    // Each camera's centre noise: from its own calibration first, then from the joint residuals.
    let mut noise: Vec<f64> = cams.iter().map(|r| r.noise_px).collect();
    let huber = (cfg.huber_k > 0.0).then_some(cfg.huber_k);
    for round in 0.. {
        let obs: Vec<Observation> = raw
            .iter()
            .enumerate()
            .flat_map(|(c, vs)| {
                let st = &state;
                let ex = &excluded[c];
                vs.iter().filter(move |(v, _)| !ex.contains(v)).map(move |(v, px)| {
                    let pixels = if cfg.correct_perspective_bias {
                        debias(object, radius_m, &st.intrinsics[c], &(st.cam_from_ref[c] * st.ref_from_board[*v]), px)
                    } else {
                        (*px).clone()
                    };
                    Observation { camera: c, view: *v, pixels }
                })
            })
            .collect();
        let mut bundle = Bundle::new(object, &obs, vec![[true; 9]; cams.len()], free_extr.clone(), stems.len());
        if cfg.noise_weighting || huber.is_some() {
            let sigma = if cfg.noise_weighting { noise.clone() } else { vec![noise.iter().sum::<f64>() / noise.len() as f64; cams.len()] };
            bundle = bundle.with_noise(sigma, huber);
        }
        let (s, rep) = solve(&bundle, state.clone(), &cfg.lm).ok_or_else(|| fail("a board pose put holes behind a camera".into()))?;
        state = s;
        noise = centre_noise(&bundle, &state, cams.len());
        let rms = observation_rms(&bundle, &state);
        // Outliers per camera.
        let mut any = false;
        for c in 0..cams.len() {
            let mine: Vec<(usize, f64)> = obs.iter().zip(&rms).filter(|(o, _)| o.camera == c).map(|(o, &r)| (o.view, r)).collect();
            let mut sorted: Vec<f64> = mine.iter().map(|m| m.1).collect();
            sorted.sort_by(f64::total_cmp);
            let median = sorted[sorted.len() / 2];
            let limit = (cfg.outlier_factor * median).max(cfg.outlier_min_px);
            if let Some(&(v, r)) = mine.iter().filter(|m| m.1 > limit).max_by(|a, b| a.1.total_cmp(&b.1)) {
                if dropped[c].len() < cfg.max_outlier_rounds && mine.len() > cfg.min_views {
                    excluded[c].push(v);
                    dropped[c].push(DroppedView {
                        stem: stems[v].clone(),
                        rms_px: r,
                        reason: format!("joint outlier: RMS {r:.3} px > {limit:.3} px"),
                    });
                    any = true;
                }
            }
        }
        if any && round < 10 {
            continue;
        }
        if round < 1 {
            continue; // one more pass with the centroid bias at the joint estimate
        }
        let std_all = parameter_std(&rep).ok_or_else(|| fail("the joint normal equations are singular".into()))?;
        let res = bundle.residuals(&state);
        let mut views = vec![Vec::new(); cams.len()];
        for ((o, r), rs) in obs.iter().zip(&rms).zip(&res) {
            views[o.camera].push((stems[o.view].clone(), *r, rs.iter().map(|x| x.unwrap_or_else(nalgebra::Vector2::zeros)).collect()));
        }
        let rms_px = views.iter().map(|vs| (vs.iter().map(|v| v.1 * v.1).sum::<f64>() / vs.len().max(1) as f64).sqrt()).collect();
        let intrinsics_std = (0..cams.len())
            .map(|c| {
                let mut s = [0.0; 9];
                for (i, x) in s.iter_mut().enumerate() {
                    *x = bundle.intrinsic_col(c, i).map(|k| std_all[k]).unwrap_or(0.0);
                }
                s
            })
            .collect();
        let cam_from_rgb_std = (0..cams.len())
            .map(|c| match bundle.extrinsic_col(c) {
                Some(k) => ([std_all[k], std_all[k + 1], std_all[k + 2]], [std_all[k + 3], std_all[k + 4], std_all[k + 5]]),
                None => ([0.0; 3], [0.0; 3]),
            })
            .collect();
        return Ok(JointResult {
            intrinsics: state.intrinsics.clone(),
            intrinsics_std,
            cam_from_rgb: state.cam_from_ref.clone(),
            cam_from_rgb_std,
            views,
            rms_px,
            dropped,
            rgb_from_board: stems.iter().cloned().zip(state.ref_from_board.iter().copied()).collect(),
        });
    }
    Err(fail("the joint optimisation did not settle".into()))
}
