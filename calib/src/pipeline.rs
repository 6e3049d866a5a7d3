//! `calibrate_rig`: the calibration as the method reads — detect the board in every image of
//! every camera, calibrate each camera's intrinsics, then refine all cameras and their
//! `cam_from_rgb` together, and assemble the rig with its quality measures.

use std::collections::BTreeMap;

use nalgebra::{Isometry3, Point2, Vector2};
use rayon::prelude::*;
use sensors::{Board, Image, Rig, RigCamera, Spectrum};
use serde_json::json;

use crate::config::CalibConfig;
use crate::dataset::Views;
use crate::detect::{detect_board, DetectConfig, Detection};
use crate::error::{CalibError, Result};
use crate::extrinsics::calibrate_joint;
use crate::intrinsics::{calibrate_intrinsics, IntrinsicsResult, ViewPoints};
use crate::projection::{unpack, Intrinsics, INTRINSIC_NAMES};
use crate::report::{CalibReport, CameraReport, ViewReport};

/// What to calibrate: the board and each camera's grey images by file stem (empty = no such camera).
#[derive(Debug, Clone, Default)]
pub struct CalibInput {
    /// The board all cameras see.
    pub board: Board,
    /// RGB images (grey), `(stem, image)`.
    pub rgb: Views,
    /// Thermal images (any grey scale: counts or kelvin), `(stem, image)`.
    pub thermal: Views,
    /// UV images (grey), `(stem, image)`.
    pub uv: Views,
}

impl CalibInput {
    /// The images of one camera.
    pub fn views(&self, s: Spectrum) -> &Views {
        match s {
            Spectrum::Rgb => &self.rgb,
            Spectrum::Thermal => &self.thermal,
            Spectrum::Uv => &self.uv,
        }
    }
}

/// One view of one camera as drawn in the report: detected centres and final residuals (px).
#[derive(Debug, Clone)]
pub struct ViewOverlay {
    /// File stem.
    pub stem: String,
    /// Detected hole centres, pixels (empty when not detected).
    pub centres: Vec<Point2<f64>>,
    /// Projected minus detected, pixels (empty when the view was not used).
    pub residuals: Vec<Vector2<f64>>,
}

/// The calibration's outcome.
#[derive(Debug, Clone)]
pub struct CalibResult {
    /// The rig, when an RGB camera was calibrated (the rig's reference); `None` for a run
    /// without RGB, whose cameras are in `cameras` with identity `cam_from_rgb`.
    pub rig: Option<Rig>,
    /// Every calibrated camera with its `extra` fields (rms_px, std, ...).
    pub cameras: BTreeMap<Spectrum, RigCamera>,
    /// Quality measures, rejected and dropped views.
    pub report: CalibReport,
    /// Per camera, what the report images draw.
    pub overlays: BTreeMap<Spectrum, Vec<ViewOverlay>>,
}

impl CalibResult {
    /// The JSON document `--out` writes: the rig JSON, or for a run without RGB the same schema's
    /// `cameras` object with `"reference": null` (not loadable as a rig, which needs RGB).
    pub fn to_json(&self) -> serde_json::Value {
        match &self.rig {
            Some(r) => r.to_json(),
            None => {
                let mut cams = serde_json::Map::new();
                for (s, c) in &self.cameras {
                    let k = &c.camera;
                    let mut o = json!({"width": k.width, "height": k.height, "fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy, "distortion": k.distortion});
                    if let Some(m) = o.as_object_mut() {
                        m.extend(c.extra.clone());
                    }
                    cams.insert(s.name().into(), o);
                }
                json!({"reference": null, "cameras": cams, "note": "intrinsics only: no RGB camera was calibrated, so no cam_from_rgb", "provenance": provenance()})
            }
        }
    }
}

fn provenance() -> serde_json::Value {
    json!({"tool": "spectramap calibrate", "version": env!("CARGO_PKG_VERSION"), "method": "circle-grid detection, Zhang start, LM intrinsics, joint LM extrinsics"})
}

/// Detects the board in every image of one camera (in parallel).
fn detect_all(views: &Views, board: &Board, cfg: &DetectConfig) -> Vec<(String, std::result::Result<Detection, String>)> {
    views.par_iter().map(|(stem, img): &(String, Image<f32>)| (stem.clone(), detect_board(img, board, cfg))).collect()
}

fn std_map(std: &Intrinsics) -> serde_json::Value {
    let m: serde_json::Map<String, serde_json::Value> = INTRINSIC_NAMES.iter().zip(std).map(|(n, s)| (n.to_string(), json!(s))).collect();
    serde_json::Value::Object(m)
}

/// Calibrates the cameras that have images. Refuses (an error naming the camera and why)
/// rather than returning a poor calibration.
pub fn calibrate_rig(input: &CalibInput, cfg: &CalibConfig) -> Result<CalibResult> {
    let board = &input.board;
    board.validate("board")?;
    let object = board.object_points();
    let radius = 0.5 * board.hole_diameter_m;
    let present: Vec<Spectrum> = Spectrum::ALL.into_iter().filter(|&s| !input.views(s).is_empty()).collect();
    if present.is_empty() {
        return Err(CalibError::NoImages);
    }

    // 1. Detection, every camera, every view.
    let mut detections = BTreeMap::new();
    let mut sizes = BTreeMap::new();
    for &s in &present {
        let v = input.views(s);
        let (w, h) = (v[0].1.width, v[0].1.height);
        if let Some((stem, img)) = v.iter().find(|(_, i)| (i.width, i.height) != (w, h)) {
            return Err(CalibError::SizeMismatch {
                camera: s.name().into(),
                file: stem.clone(),
                got_w: img.width,
                got_h: img.height,
                want_w: w,
                want_h: h,
            });
        }
        sizes.insert(s, (w, h));
        let detect = match s {
            Spectrum::Thermal => {
                DetectConfig { small_hole_px: cfg.thermal_small_hole_px, hole_model_fit: cfg.thermal_hole_model_fit, ..cfg.detect.clone() }
            }
            _ => cfg.detect.clone(),
        };
        detections.insert(s, detect_all(v, board, &detect));
    }

    // 2. Intrinsics per camera.
    let mut intr: BTreeMap<Spectrum, IntrinsicsResult> = BTreeMap::new();
    for &s in &present {
        let found: ViewPoints =
            detections[&s].iter().filter_map(|(stem, d)| d.as_ref().ok().map(|d| (stem.clone(), d.centres.clone()))).collect();
        let (w, h) = sizes[&s];
        let r = calibrate_intrinsics(s.name(), &object, radius, &found, w, h, cfg).map_err(|e| match e {
            CalibError::TooFewViews { camera, usable, needed, detail } => {
                let rejected: Vec<String> =
                    detections[&s].iter().filter_map(|(stem, d)| d.as_ref().err().map(|r| format!("{stem}: {r}"))).take(8).collect();
                let detail = [
                    detail,
                    format!(
                        "{} of {} images rejected by detection{}",
                        detections[&s].len() - found.len(),
                        detections[&s].len(),
                        if rejected.is_empty() { String::new() } else { format!(": {}", rejected.join("; ")) }
                    ),
                ]
                .into_iter()
                .filter(|x| !x.is_empty())
                .collect::<Vec<_>>()
                .join(". ");
                CalibError::TooFewViews { camera, usable, needed, detail }
            }
            e => e,
        })?;
        tracing::info!("{s}: {} views, RMS {:.3} px", r.views.len(), r.rms_px);
        intr.insert(s, r);
    }

    // 3. Joint refinement with RGB as the reference, when RGB and another camera are present.
    let mut cameras: BTreeMap<Spectrum, RigCamera> = BTreeMap::new();
    let mut cam_reports = Vec::new();
    let mut overlays = BTreeMap::new();
    let joint_order: Vec<Spectrum> = present.clone();
    let joint = if present.contains(&Spectrum::Rgb) && present.len() > 1 {
        let names: Vec<&str> = joint_order.iter().map(|s| s.name()).collect();
        let cams: Vec<&IntrinsicsResult> = joint_order.iter().map(|s| &intr[s]).collect();
        Some(calibrate_joint(&names, &object, radius, &cams, cfg)?)
    } else {
        None
    };
    for (ci, &s) in joint_order.iter().enumerate() {
        let (w, h) = sizes[&s];
        let ir = &intr[&s];
        let (k, std, pose, rms, view_res, dropped_joint, pose_std) = match &joint {
            Some(j) => (
                j.intrinsics[ci],
                j.intrinsics_std[ci],
                j.cam_from_rgb[ci],
                j.rms_px[ci],
                j.views[ci].clone(),
                j.dropped[ci].clone(),
                Some(j.cam_from_rgb_std[ci]),
            ),
            None => {
                let res = ir
                    .views
                    .iter()
                    .zip(&ir.view_rms)
                    .map(|((stem, p, px), (_, r))| {
                        let d = crate::intrinsics::debias(&object, radius, &ir.intrinsics, p, px);
                        let res = object
                            .iter()
                            .zip(&d)
                            .map(|(x, o)| {
                                crate::projection::project(&ir.intrinsics, &(p * x).coords).map(|q| q.uv - o).unwrap_or_else(Vector2::zeros)
                            })
                            .collect();
                        (stem.clone(), *r, res)
                    })
                    .collect();
                (ir.intrinsics, ir.std, Isometry3::identity(), ir.rms_px, res, Vec::new(), None)
            }
        };
        let mut rc = RigCamera::new(unpack(&k, w, h), pose);
        rc.extra.insert("rms_px".into(), json!(rms));
        rc.extra.insert("std".into(), std_map(&std));
        rc.extra.insert("views_used".into(), json!(view_res.len()));
        if let (Some((t, r)), true) = (pose_std, s != Spectrum::Rgb) {
            rc.extra.insert("cam_from_rgb_std".into(), json!({"translation_m": t, "rotation_deg": r.map(f64::to_degrees)}));
        }
        // Report.
        let used: BTreeMap<&str, (f64, &Vec<Vector2<f64>>)> = view_res.iter().map(|(st, r, res)| (st.as_str(), (*r, res))).collect();
        let mut views = Vec::new();
        let mut ov = Vec::new();
        for (stem, d) in &detections[&s] {
            let dropped = ir.dropped.iter().chain(&dropped_joint).find(|x| &x.stem == stem);
            let (rms_v, reason) = match (d, used.get(stem.as_str()), dropped) {
                (Err(r), _, _) => (None, Some(format!("not detected: {r}"))),
                (Ok(_), Some((r, _)), _) => (Some(*r), None),
                (Ok(_), None, Some(x)) => (Some(x.rms_px), Some(x.reason.clone())),
                (Ok(_), None, None) => (None, Some("not used".into())),
            };
            views.push(ViewReport {
                stem: stem.clone(),
                detected: d.is_ok(),
                polarity: d.as_ref().ok().map(|d| d.polarity),
                used: used.contains_key(stem.as_str()),
                rms_px: rms_v,
                reason,
            });
            ov.push(ViewOverlay {
                stem: stem.clone(),
                centres: d.as_ref().map(|d| d.centres.clone()).unwrap_or_default(),
                residuals: used.get(stem.as_str()).map(|(_, r)| (*r).clone()).unwrap_or_default(),
            });
        }
        overlays.insert(s, ov);
        cam_reports.push(CameraReport {
            camera: s.name().into(),
            width: w,
            height: h,
            images: detections[&s].len(),
            detected: detections[&s].iter().filter(|d| d.1.is_ok()).count(),
            used: view_res.len(),
            rms_px: rms,
            intrinsics_only_rms_px: ir.rms_px,
            intrinsics: INTRINSIC_NAMES.iter().zip(&k).map(|(n, v)| (n.to_string(), *v)).collect(),
            std: INTRINSIC_NAMES.iter().zip(&std).map(|(n, v)| (n.to_string(), *v)).collect(),
            cam_from_rgb_std_translation_m: pose_std.filter(|_| s != Spectrum::Rgb).map(|p| p.0),
            cam_from_rgb_std_rotation_deg: pose_std.filter(|_| s != Spectrum::Rgb).map(|p| p.1.map(f64::to_degrees)),
            views,
        });
        cameras.insert(s, rc);
    }
    let rig = cameras.get(&Spectrum::Rgb).map(|rgb| {
        let mut rig = Rig::rgbd_only(rgb.camera.clone());
        rig.rgb = rgb.clone();
        rig.thermal = cameras.get(&Spectrum::Thermal).cloned();
        rig.uv = cameras.get(&Spectrum::Uv).cloned();
        rig.extra.insert("provenance".into(), provenance());
        rig.extra.insert("board".into(), serde_json::to_value(board).unwrap_or_default());
        rig
    });
    let report = CalibReport { board: board.clone(), joint: joint.is_some(), cameras: cam_reports };
    Ok(CalibResult { rig, cameras, report, overlays })
}
