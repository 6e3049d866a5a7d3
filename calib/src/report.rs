//! The calibration report: `report.json` (RMS per view and camera, parameter uncertainties,
//! rejected views with reasons), and per camera a PNG of each view with detected centres and
//! scaled residual vectors, and a coverage image of where in the frame the holes fell.

use std::collections::BTreeMap;
use std::path::Path;

use image::{Rgb, RgbImage};
use imageproc::drawing::{draw_filled_circle_mut, draw_hollow_circle_mut, draw_line_segment_mut};
use sensors::{Board, Image, Spectrum};
use serde::Serialize;

use crate::detect::Polarity;
use crate::error::{CalibError, Result};
use crate::pipeline::{CalibInput, CalibResult};

/// Residual vectors are drawn this many times longer than they are.
pub const RESIDUAL_SCALE: f64 = 20.0;

/// One view of one camera in the report.
#[derive(Debug, Clone, Serialize)]
pub struct ViewReport {
    /// File stem.
    pub stem: String,
    /// Whether the board was detected.
    pub detected: bool,
    /// The polarity it was detected with.
    pub polarity: Option<Polarity>,
    /// Whether the view is in the final calibration.
    pub used: bool,
    /// Its RMS reprojection error, pixels (used or dropped views).
    pub rms_px: Option<f64>,
    /// Why it was rejected or dropped.
    pub reason: Option<String>,
}

/// One camera in the report.
#[derive(Debug, Clone, Serialize)]
pub struct CameraReport {
    /// `rgb`, `thermal` or `uv`.
    pub camera: String,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Images given.
    pub images: usize,
    /// Images where the board was detected.
    pub detected: usize,
    /// Views in the final calibration.
    pub used: usize,
    /// Final RMS reprojection error (joint when there was a joint step), pixels.
    pub rms_px: f64,
    /// RMS of this camera's intrinsics-only calibration, pixels.
    pub intrinsics_only_rms_px: f64,
    /// fx, fy, cx, cy (pixels), k1, k2, p1, p2, k3.
    pub intrinsics: BTreeMap<String, f64>,
    /// Standard deviation of each intrinsic.
    pub std: BTreeMap<String, f64>,
    /// Standard deviation of cam_from_rgb's translation (x, y, z), metres.
    pub cam_from_rgb_std_translation_m: Option<[f64; 3]>,
    /// Standard deviation of cam_from_rgb's rotation (about x, y, z), degrees.
    pub cam_from_rgb_std_rotation_deg: Option<[f64; 3]>,
    /// Every view.
    pub views: Vec<ViewReport>,
}

/// The whole report (`report.json`).
#[derive(Debug, Clone, Serialize)]
pub struct CalibReport {
    /// The board.
    pub board: Board,
    /// Whether the cameras were refined jointly with cam_from_rgb.
    pub joint: bool,
    /// Per camera.
    pub cameras: Vec<CameraReport>,
}

fn grey_to_rgb(img: &Image<f32>) -> RgbImage {
    let (lo, hi) = img.data.iter().fold((f32::MAX, f32::MIN), |(a, b), &x| (a.min(x), b.max(x)));
    let scale = if hi > lo { 255.0 / (hi - lo) } else { 0.0 };
    RgbImage::from_fn(img.width, img.height, |u, v| {
        let g = ((img.data[(v * img.width + u) as usize] - lo) * scale) as u8;
        Rgb([g, g, g])
    })
}

fn save(img: &RgbImage, path: &Path) -> Result<()> {
    let mut buf = std::io::Cursor::new(Vec::new());
    img.write_to(&mut buf, image::ImageFormat::Png).map_err(|e| CalibError::Write { path: path.into(), reason: e.to_string() })?;
    sensors::fsutil::write_atomic(path, buf.get_ref())?;
    Ok(())
}

/// Writes `dir/report.json`, `dir/<camera>/<stem>.png` and `dir/<camera>_coverage.png`.
pub fn write_report(dir: &Path, input: &CalibInput, result: &CalibResult) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| CalibError::Write { path: dir.into(), reason: e.to_string() })?;
    let text = serde_json::to_string_pretty(&result.report)
        .map_err(|e| CalibError::Write { path: dir.join("report.json"), reason: e.to_string() })?;
    sensors::fsutil::write_atomic(&dir.join("report.json"), text.as_bytes())?;
    for (s, overlays) in &result.overlays {
        let sub = dir.join(s.name());
        std::fs::create_dir_all(&sub).map_err(|e| CalibError::Write { path: sub.clone(), reason: e.to_string() })?;
        let views = input.views(*s);
        let (w, h) = views.first().map(|v| (v.1.width, v.1.height)).unwrap_or((1, 1));
        let big = w.max(h) >= 400;
        let mut coverage = RgbImage::from_pixel(w, h, Rgb([16, 16, 16]));
        for (k, ov) in overlays.iter().enumerate() {
            let Some((_, img)) = views.iter().find(|(st, _)| *st == ov.stem) else { continue };
            let mut canvas = grey_to_rgb(img);
            let colour = Rgb([(80 + (k * 53) % 176) as u8, (80 + (k * 97) % 176) as u8, (80 + (k * 151) % 176) as u8]);
            for (i, c) in ov.centres.iter().enumerate() {
                let (x, y) = (c.x as f32, c.y as f32);
                let ring = Rgb([40, 220, 40]);
                draw_hollow_circle_mut(&mut canvas, (x.round() as i32, y.round() as i32), if big { 4 } else { 1 }, ring);
                if let Some(r) = ov.residuals.get(i) {
                    let end = (x + (r.x * RESIDUAL_SCALE) as f32, y + (r.y * RESIDUAL_SCALE) as f32);
                    draw_line_segment_mut(&mut canvas, (x, y), end, Rgb([255, 40, 40]));
                }
                draw_filled_circle_mut(&mut coverage, (x.round() as i32, y.round() as i32), if big { 3 } else { 0 }, colour);
            }
            save(&canvas, &sub.join(format!("{}.png", ov.stem)))?;
        }
        save(&coverage, &dir.join(format!("{}_coverage.png", s.name())))?;
    }
    Ok(())
}

/// The report's cameras by spectrum name, for quick lookups.
pub fn camera_report<'a>(report: &'a CalibReport, s: Spectrum) -> Option<&'a CameraReport> {
    report.cameras.iter().find(|c| c.camera == s.name())
}
