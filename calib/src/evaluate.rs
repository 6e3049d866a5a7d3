//! Errors of a calibration against ground truth (the simulator's rig): focal length and
//! principal point errors per camera, cam_from_rgb translation and rotation errors, detection rate.

use sensors::{Rig, Spectrum};
use serde::Serialize;

use crate::pipeline::CalibResult;
use crate::report::camera_report;

/// One camera's errors against ground truth.
#[derive(Debug, Clone, Serialize)]
pub struct CameraErrors {
    /// `rgb`, `thermal` or `uv`.
    pub camera: String,
    /// Detected views / images.
    pub detection_rate: f64,
    /// Final RMS reprojection error, pixels.
    pub rms_px: f64,
    /// Relative focal length error max(|Δfx|/fx, |Δfy|/fy), percent.
    pub focal_error_pct: f64,
    /// Principal point error |Δ(cx, cy)|, pixels.
    pub principal_point_error_px: f64,
    /// cam_from_rgb translation error, millimetres (None for RGB or without a joint step).
    pub translation_error_mm: Option<f64>,
    /// cam_from_rgb rotation error, degrees.
    pub rotation_error_deg: Option<f64>,
}

/// Compares the calibrated cameras with the true rig.
pub fn compare(result: &CalibResult, truth: &Rig) -> Vec<CameraErrors> {
    let mut out = Vec::new();
    for s in Spectrum::ALL {
        let (Some(got), Some(want)) = (result.cameras.get(&s), truth.camera(s)) else { continue };
        let (g, w) = (&got.camera, &want.camera);
        let rep = camera_report(&result.report, s);
        let joint = result.report.joint && s != Spectrum::Rgb;
        let d = got.cam_from_rgb.inverse() * want.cam_from_rgb;
        out.push(CameraErrors {
            camera: s.name().into(),
            detection_rate: rep.map(|r| r.detected as f64 / r.images.max(1) as f64).unwrap_or(0.0),
            rms_px: rep.map(|r| r.rms_px).unwrap_or(f64::NAN),
            focal_error_pct: 100.0 * ((g.fx - w.fx).abs() / w.fx).max((g.fy - w.fy).abs() / w.fy),
            principal_point_error_px: ((g.cx - w.cx).powi(2) + (g.cy - w.cy).powi(2)).sqrt(),
            translation_error_mm: joint
                .then(|| 1000.0 * (got.cam_from_rgb.translation.vector - want.cam_from_rgb.translation.vector).norm()),
            rotation_error_deg: joint.then(|| d.rotation.angle().to_degrees()),
        });
    }
    out
}

/// The errors as a Markdown table.
pub fn table(rows: &[CameraErrors]) -> String {
    let mut s =
        String::from("| camera | detected | RMS px | focal err % | pp err px | t err mm | R err deg |\n|---|---|---|---|---|---|---|\n");
    let opt = |x: Option<f64>, p: usize| x.map(|v| format!("{v:.p$}")).unwrap_or_else(|| "-".into());
    for r in rows {
        s += &format!(
            "| {} | {:.0} % | {:.3} | {:.3} | {:.2} | {} | {} |\n",
            r.camera,
            100.0 * r.detection_rate,
            r.rms_px,
            r.focal_error_pct,
            r.principal_point_error_px,
            opt(r.translation_error_mm, 2),
            opt(r.rotation_error_deg, 3)
        );
    }
    s
}
