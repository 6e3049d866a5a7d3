//! One camera's intrinsics: Zhang's closed-form start, Levenberg-Marquardt over fx, fy, cx, cy,
//! k1, k2, p1, p2, k3 and every board pose, outlier views dropped, the perspective bias of the
//! hole centroids removed, and parameter standard deviations from the final Jacobian.

use nalgebra::{Isometry3, Matrix3, Point2, Point3, Vector2};

use crate::bias::centroid_offset;
use crate::bundle::{Bundle, BundleState, Observation};
use crate::config::CalibConfig;
use crate::error::{CalibError, Result};
use crate::lm::{solve, LmReport};
use crate::projection::Intrinsics;
use crate::zhang;

/// One camera's detections: `(file stem, hole centres in board order)` per view.
pub type ViewPoints = Vec<(String, Vec<Point2<f64>>)>;

/// A view dropped by the calibration, with why.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct DroppedView {
    /// File stem.
    pub stem: String,
    /// The view's RMS when dropped, pixels.
    pub rms_px: f64,
    /// Why.
    pub reason: String,
}

/// A calibrated camera.
#[derive(Debug, Clone)]
pub struct IntrinsicsResult {
    /// Packed intrinsics `[fx, fy, cx, cy, k1, k2, p1, p2, k3]`.
    pub intrinsics: Intrinsics,
    /// Standard deviation of each intrinsic (same units).
    pub std: Intrinsics,
    /// Per used view: stem, `cam_from_board`, raw detections.
    pub views: Vec<(String, Isometry3<f64>, Vec<Point2<f64>>)>,
    /// Per used view: stem and RMS reprojection error, pixels.
    pub view_rms: Vec<(String, f64)>,
    /// RMS reprojection error over all used views, pixels.
    pub rms_px: f64,
    /// Views dropped as outliers.
    pub dropped: Vec<DroppedView>,
    /// The measured noise of the hole centres (pixels per axis, [`centre_noise`]) at the solution.
    pub noise_px: f64,
}

/// Detections minus the predicted perspective bias of each hole at the current estimate.
pub fn debias(
    object: &[Point3<f64>],
    radius_m: f64,
    k: &Intrinsics,
    cam_from_board: &Isometry3<f64>,
    raw: &[Point2<f64>],
) -> Vec<Point2<f64>> {
    object.iter().zip(raw).map(|(x, p)| p - centroid_offset(k, cam_from_board, x, radius_m).unwrap_or_else(Vector2::zeros)).collect()
}

/// Per observation RMS of a solved bundle, pixels.
pub fn observation_rms(bundle: &Bundle, s: &BundleState) -> Vec<f64> {
    bundle
        .residuals(s)
        .iter()
        .map(|rs| {
            let (sum, n) = rs.iter().fold((0.0, 0usize), |(a, n), r| match r {
                Some(r) => (a + r.norm_squared(), n + 1),
                None => (a + 1e6, n + 1),
            });
            (sum / n.max(1) as f64).sqrt()
        })
        .collect()
}

/// Smallest centre noise [`centre_noise`] reports, pixels (exact synthetic data would give 0).
pub const MIN_NOISE_PX: f64 = 1e-3;

/// Per camera (`cameras` of them), the noise of its hole centres at a solution, pixels per axis:
/// the median residual norm / sqrt(2 ln 2) (the median of a 2-D isotropic Gaussian's norm), so
/// a few bad holes do not set it; at least [`MIN_NOISE_PX`].
pub fn centre_noise(bundle: &Bundle, s: &BundleState, cameras: usize) -> Vec<f64> {
    let mut norms: Vec<Vec<f64>> = vec![Vec::new(); cameras];
    for (o, rs) in bundle.observations.iter().zip(bundle.residuals(s)) {
        norms[o.camera].extend(rs.iter().flatten().map(|r| r.norm()));
    }
    norms
        .into_iter()
        .map(|mut n| {
            if n.is_empty() {
                return 1.0;
            }
            n.sort_by(f64::total_cmp);
            (n[n.len() / 2] / (2.0 * std::f64::consts::LN_2).sqrt()).max(MIN_NOISE_PX)
        })
        .collect()
}

/// Standard deviations of the free parameters: sqrt(diag(σ² (JᵀJ)⁻¹)), σ² = Σr² / (m - n).
pub fn parameter_std(rep: &LmReport) -> Option<nalgebra::DVector<f64>> {
    let n = rep.normal.jtj.nrows();
    let dof = rep.normal.residuals.saturating_sub(n).max(1) as f64;
    let sigma2 = 2.0 * rep.cost / dof;
    let inv = rep.normal.jtj.clone().cholesky()?.inverse();
    Some(nalgebra::DVector::from_iterator(n, (0..n).map(|i| (sigma2 * inv[(i, i)]).max(0.0).sqrt())))
}

/// Calibrates one camera from its views. `camera` names it in errors.
pub fn calibrate_intrinsics(
    camera: &str,
    object: &[Point3<f64>],
    radius_m: f64,
    views: &ViewPoints,
    width: u32,
    height: u32,
    cfg: &CalibConfig,
) -> Result<IntrinsicsResult> {
    let fail = |reason: String| CalibError::Failed { camera: camera.into(), reason };
    if views.len() < cfg.min_views {
        return Err(CalibError::TooFewViews { camera: camera.into(), usable: views.len(), needed: cfg.min_views, detail: String::new() });
    }
    // Zhang's start with the principal point at the image centre.
    let (cx, cy) = ((width as f64 - 1.0) / 2.0, (height as f64 - 1.0) / 2.0);
    let hs: Vec<Matrix3<f64>> = views
        .iter()
        .map(|(s, p)| zhang::homography(object, p).ok_or_else(|| fail(format!("view {s}: degenerate homography"))))
        .collect::<Result<_>>()?;
    let (fx, fy) = zhang::focal_from_homographies(&hs, cx, cy).unwrap_or((width as f64, width as f64));
    let k = Matrix3::new(fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0);
    let mut poses: Vec<Isometry3<f64>> =
        hs.iter().map(|h| zhang::pose_from_homography(h, &k).unwrap_or_else(Isometry3::identity)).collect();
    let mut intr: Intrinsics = [fx, fy, cx, cy, 0.0, 0.0, 0.0, 0.0, 0.0];

    let mut active: Vec<usize> = (0..views.len()).collect();
    let mut dropped = Vec::new();
    let mut corrected: Vec<Vec<Point2<f64>>> = views.iter().map(|(_, p)| p.clone()).collect();
    let stage_masks = [[true, true, true, true, true, true, false, false, false], [true; 9]];
    let mut round = 0;
    let mut bias_rounds = 0;
    // The centres' noise, measured after each round; it sets the Huber threshold of the next.
    let mut noise: Option<f64> = None;
    let huber = (cfg.huber_k > 0.0).then_some(cfg.huber_k);
    loop {
        round += 1;
        let obs: Vec<Observation> =
            active.iter().enumerate().map(|(i, &v)| Observation { camera: 0, view: i, pixels: corrected[v].clone() }).collect();
        let mut state = BundleState {
            intrinsics: vec![intr],
            cam_from_ref: vec![Isometry3::identity()],
            ref_from_board: active.iter().map(|&v| poses[v]).collect(),
        };
        let mut last = None;
        for (stage, mask) in stage_masks.iter().enumerate() {
            if stage == 0 && round > 1 {
                continue;
            }
            let mut bundle = Bundle::new(object, &obs, vec![*mask], vec![false], active.len());
            if let (Some(n), Some(_)) = (noise, huber) {
                bundle = bundle.with_noise(vec![n], huber);
            }
            let (s, rep) = solve(&bundle, state, &cfg.lm).ok_or_else(|| fail("a board pose put holes behind the camera".into()))?;
            state = s;
            last = Some(rep);
        }
        intr = state.intrinsics[0];
        for (i, &v) in active.iter().enumerate() {
            poses[v] = state.ref_from_board[i];
        }
        let mut bundle = Bundle::new(object, &obs, vec![[true; 9]], vec![false], active.len());
        if let (Some(n), Some(_)) = (noise, huber) {
            bundle = bundle.with_noise(vec![n], huber);
        }
        let rms = observation_rms(&bundle, &state);
        let measured = centre_noise(&bundle, &state, 1)[0];
        noise = Some(measured);
        let mut sorted = rms.clone();
        sorted.sort_by(f64::total_cmp);
        let median = sorted[sorted.len() / 2];
        let limit = (cfg.outlier_factor * median).max(cfg.outlier_min_px);
        let worst = rms.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).map(|(i, &r)| (i, r));
        if let Some((i, r)) = worst.filter(|&(_, r)| r > limit && dropped.len() < cfg.max_outlier_rounds) {
            let v = active.remove(i);
            dropped.push(DroppedView {
                stem: views[v].0.clone(),
                rms_px: r,
                reason: format!("outlier: RMS {r:.3} px > {limit:.3} px ({}x the median {median:.3} px)", cfg.outlier_factor),
            });
            if active.len() < cfg.min_views {
                let detail = dropped.iter().map(|d| format!("{}: {}", d.stem, d.reason)).collect::<Vec<_>>().join("; ");
                return Err(CalibError::TooFewViews { camera: camera.into(), usable: active.len(), needed: cfg.min_views, detail });
            }
            continue;
        }
        // Remove the perspective bias of the centroids at this estimate, then refine once more.
        if cfg.correct_perspective_bias && bias_rounds < 3 {
            bias_rounds += 1;
            let before = corrected.clone();
            for &v in &active {
                corrected[v] = debias(object, radius_m, &intr, &poses[v], &views[v].1);
            }
            let moved = active.iter().flat_map(|&v| before[v].iter().zip(&corrected[v]).map(|(a, b)| (a - b).norm())).fold(0.0, f64::max);
            if moved > 1e-4 {
                continue;
            }
        }
        let rep = last.ok_or_else(|| fail("no optimisation ran".into()))?;
        let std_all = parameter_std(&rep).ok_or_else(|| fail("the normal equations are singular (views too similar?)".into()))?;
        let mut std = [0.0; 9];
        for (i, s) in std.iter_mut().enumerate() {
            *s = bundle.intrinsic_col(0, i).map(|c| std_all[c]).unwrap_or(0.0);
        }
        let total = rms.iter().map(|r| r * r).sum::<f64>() / rms.len() as f64;
        return Ok(IntrinsicsResult {
            intrinsics: intr,
            std,
            views: active.iter().map(|&v| (views[v].0.clone(), poses[v], views[v].1.clone())).collect(),
            view_rms: active.iter().zip(&rms).map(|(&v, &r)| (views[v].0.clone(), r)).collect(),
            rms_px: total.sqrt(),
            dropped,
            noise_px: measured,
        });
    }
}
