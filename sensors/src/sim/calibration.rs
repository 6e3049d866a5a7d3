//! The simulated calibration session: ~25 board poses that all three cameras see at once, the
//! rendered views, and the writer for `DIR/calib/{rgb,thermal,uv}/NNN.png` + `board.json`.

use std::io::Cursor;
use std::path::Path;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rayon::prelude::*;
use serde_json::json;

use super::board_render::{board_centre, plate_extent, render_board_view_with, BoardRenderConfig, CalibView, RigPixelRays};
use super::noise::{hash3, SimRng};
use crate::board::Board;
use crate::error::{Result, SensorError};
use crate::frames::Image;
use crate::fsutil::write_atomic;
use crate::rig::{isometry_to_rows, Rig, Spectrum};

/// Nearest board distance from the RGB camera, metres.
const MIN_DISTANCE_M: f64 = 0.45;
/// Farthest board distance from the RGB camera, metres.
const MAX_DISTANCE_M: f64 = 0.9;
/// Largest tilt of the board away from facing the camera, degrees.
const MAX_TILT_DEG: f64 = 40.0;
/// Largest roll of the board about its normal, degrees (keeps OpenCV's ordering unambiguous).
const MAX_ROLL_DEG: f64 = 15.0;
/// Pixels every hole edge must stay inside each image's border.
const BORDER_PX: f64 = 4.0;
/// Attempts per view before falling back to a centred, facing pose.
const MAX_ATTEMPTS: usize = 400;

/// A set of calibration views with their ground truth.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationSet {
    /// The board that was rendered.
    pub board: Board,
    /// The views, in capture order.
    pub views: Vec<CalibView>,
}

/// Whether every hole of `board` at `rgb_from_board` projects well inside every camera of `rig`.
pub fn board_visible_in_all(rig: &Rig, board: &Board, rgb_from_board: &Isometry3<f64>) -> bool {
    let r = 0.5 * board.hole_diameter_m;
    let [x0, y0, x1, y1] = plate_extent(board, 0.0);
    let corners = [
        Point3::new(x0 - r, y0 - r, 0.0),
        Point3::new(x1 + r, y0 - r, 0.0),
        Point3::new(x0 - r, y1 + r, 0.0),
        Point3::new(x1 + r, y1 + r, 0.0),
    ];
    Spectrum::ALL.iter().filter_map(|&s| rig.camera(s)).all(|c| {
        let cam_from_board = c.cam_from_rgb * rgb_from_board;
        corners.iter().chain(board.object_points().iter()).all(|p| {
            let q = cam_from_board * p;
            match c.camera.project(&q) {
                Some(px) => {
                    q.z > 0.1
                        && px.x >= BORDER_PX
                        && px.y >= BORDER_PX
                        && px.x <= c.camera.width as f64 - 1.0 - BORDER_PX
                        && px.y <= c.camera.height as f64 - 1.0 - BORDER_PX
                }
                None => false,
            }
        })
    })
}

/// `n_views` board poses (`rgb_from_board`) that cover the images of all three cameras: distances
/// 0.45-0.9 m, tilts up to 40 deg, board centres spread over a 3x3 grid of image regions.
pub fn calibration_poses(rig: &Rig, board: &Board, n_views: usize, seed: u64) -> Vec<Isometry3<f64>> {
    let centre = board_centre(board);
    let mut poses = Vec::with_capacity(n_views);
    for view in 0..n_views {
        let mut rng = SimRng::keyed(seed, 0xCA11B, view as u64);
        // Stratify: cycle image regions (3x3) and distances so the set covers corners and depths.
        let region = view % 9;
        let target = [(region % 3) as f64 - 1.0, (region / 3) as f64 - 1.0];
        let depth_frac = ((view / 9) as f64 * 0.37 + (view % 9) as f64 * 0.11) % 1.0;
        let mut chosen = None;
        for attempt in 0..MAX_ATTEMPTS {
            // Shrink the target towards the centre and the tilt as attempts fail.
            let shrink = 1.0 - attempt as f64 / MAX_ATTEMPTS as f64;
            let dist = MIN_DISTANCE_M + (MAX_DISTANCE_M - MIN_DISTANCE_M) * (depth_frac + 0.15 * rng.normal()).clamp(0.0, 1.0);
            let tilt = MAX_TILT_DEG.to_radians() * shrink.sqrt();
            let ax = rng.range(-tilt, tilt) + 0.35 * tilt * target[1];
            let ay = rng.range(-tilt, tilt) - 0.35 * tilt * target[0];
            let (ax, ay) = (ax.clamp(-tilt, tilt), ay.clamp(-tilt, tilt));
            let roll = rng.range(-MAX_ROLL_DEG, MAX_ROLL_DEG).to_radians();
            let half_fov = 0.42 * shrink;
            let dir = Vector3::new(target[0] * half_fov + 0.05 * rng.normal(), target[1] * half_fov * 0.75 + 0.05 * rng.normal(), 1.0)
                .normalize();
            let rot = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), ax)
                * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), ay)
                * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), roll);
            let pose =
                Isometry3::from_parts(Translation3::from(dir * dist / dir.z), rot) * Isometry3::translation(-centre.x, -centre.y, 0.0);
            if board_visible_in_all(rig, board, &pose) {
                chosen = Some(pose);
                break;
            }
        }
        let pose = chosen.unwrap_or_else(|| Isometry3::translation(0.0, 0.0, 0.7) * Isometry3::translation(-centre.x, -centre.y, 0.0));
        poses.push(pose);
    }
    poses
}

/// Renders `n_views` views of `board` through `rig` from [`calibration_poses`]; deterministic for `seed`.
pub fn calibration_set(rig: &Rig, board: &Board, n_views: usize, seed: u64) -> CalibrationSet {
    calibration_set_with(rig, board, n_views, seed, &BoardRenderConfig::default())
}

/// [`calibration_set`] with an explicit render configuration.
pub fn calibration_set_with(rig: &Rig, board: &Board, n_views: usize, seed: u64, cfg: &BoardRenderConfig) -> CalibrationSet {
    let poses = calibration_poses(rig, board, n_views, seed);
    let rays = RigPixelRays::new(rig);
    let views = poses
        .par_iter()
        .enumerate()
        .map(|(i, pose)| render_board_view_with(rig, &rays, board, pose, cfg, hash3(seed, 0xB0A2D, i as u64)))
        .collect();
    CalibrationSet { board: board.clone(), views }
}

/// Encodes an image as PNG bytes.
fn png_bytes<P: image::Pixel<Subpixel = S> + image::PixelWithColorType, S: image::Primitive>(
    img: image::ImageBuffer<P, Vec<S>>,
    path: &Path,
) -> Result<Vec<u8>>
where
    [S]: image::EncodableLayout,
{
    let mut buf = Cursor::new(Vec::new());
    img.write_to(&mut buf, image::ImageFormat::Png)
        .map_err(|e| SensorError::BadMessage { what: path.display().to_string(), reason: format!("PNG encoding failed: {e}") })?;
    Ok(buf.into_inner())
}

/// Writes an 8-bit RGB PNG.
pub fn write_rgb_png(path: &Path, img: &Image<[u8; 3]>) -> Result<()> {
    let raw: Vec<u8> = img.data.iter().flatten().copied().collect();
    let buf = image::RgbImage::from_raw(img.width, img.height, raw).ok_or_else(|| SensorError::BadMessage {
        what: path.display().to_string(),
        reason: "image size does not match its pixels".into(),
    })?;
    write_atomic(path, &png_bytes(buf, path)?)
}

/// Writes a 16-bit grey PNG of thermal radiometric counts (kelvin / `kelvin_per_count`).
pub fn write_thermal_png(path: &Path, kelvin: &Image<f32>, kelvin_per_count: f64) -> Result<()> {
    let raw: Vec<u16> = kelvin.data.iter().map(|&k| (k as f64 / kelvin_per_count).round().clamp(0.0, 65535.0) as u16).collect();
    let buf = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_raw(kelvin.width, kelvin.height, raw).ok_or_else(|| {
        SensorError::BadMessage { what: path.display().to_string(), reason: "image size does not match its pixels".into() }
    })?;
    write_atomic(path, &png_bytes(buf, path)?)
}

/// Writes an 8-bit grey PNG of UV counts (clamped to 0-255).
pub fn write_uv_png(path: &Path, counts: &Image<f32>) -> Result<()> {
    let raw: Vec<u8> = counts.data.iter().map(|&c| c.round().clamp(0.0, 255.0) as u8).collect();
    let buf = image::GrayImage::from_raw(counts.width, counts.height, raw).ok_or_else(|| SensorError::BadMessage {
        what: path.display().to_string(),
        reason: "image size does not match its pixels".into(),
    })?;
    write_atomic(path, &png_bytes(buf, path)?)
}

/// Writes `dir/calib/{rgb,thermal,uv}/NNN.png` (RGB 8-bit; thermal 16-bit counts = kelvin /
/// `kelvin_per_count`; UV 8-bit), `dir/calib/board.json`, and the ground-truth board poses
/// `dir/gt/calib_views.json` (`{"views": [{"index", "rgb_from_board": 4x4 row-major}]}`).
pub fn write_calibration_set(set: &CalibrationSet, kelvin_per_count: f64, dir: &Path) -> Result<()> {
    let calib = dir.join("calib");
    for sub in ["rgb", "thermal", "uv"] {
        let d = calib.join(sub);
        std::fs::create_dir_all(&d).map_err(|e| SensorError::io(&d, e))?;
    }
    let gt = dir.join("gt");
    std::fs::create_dir_all(&gt).map_err(|e| SensorError::io(&gt, e))?;
    set.views.par_iter().enumerate().try_for_each(|(i, v)| -> Result<()> {
        let name = format!("{i:03}.png");
        write_rgb_png(&calib.join("rgb").join(&name), &v.rgb)?;
        if !v.thermal_kelvin.is_empty() {
            write_thermal_png(&calib.join("thermal").join(&name), &v.thermal_kelvin, kelvin_per_count)?;
        }
        if !v.uv.is_empty() {
            write_uv_png(&calib.join("uv").join(&name), &v.uv)?;
        }
        Ok(())
    })?;
    set.board.save(&calib.join("board.json"))?;
    let views: Vec<_> =
        set.views.iter().enumerate().map(|(i, v)| json!({"index": i, "rgb_from_board": isometry_to_rows(&v.rgb_from_board)})).collect();
    let text = serde_json::to_string_pretty(&json!({ "views": views }))
        .map_err(|e| SensorError::BadMessage { what: "calib_views.json".into(), reason: e.to_string() })?;
    write_atomic(&gt.join("calib_views.json"), text.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::rig_model::default_rig;

    #[test]
    fn poses_cover_the_images_and_keep_the_board_in_all_cameras() {
        let rig = default_rig();
        let board = Board::default();
        let poses = calibration_poses(&rig, &board, 25, 1);
        assert_eq!(poses.len(), 25);
        let mut spread = [f64::MAX, f64::MIN, f64::MAX, f64::MIN];
        for p in &poses {
            assert!(board_visible_in_all(&rig, &board, p));
            let c = p * board_centre(&board);
            let z = c.coords.norm();
            assert!((0.4..=0.95).contains(&z), "distance {z}");
            let px = rig.rgb.camera.project(&c).expect("in front");
            spread = [spread[0].min(px.x), spread[1].max(px.x), spread[2].min(px.y), spread[3].max(px.y)];
        }
        // Board centres spread across the image, not piled in the middle.
        assert!(spread[1] - spread[0] > 120.0 && spread[3] - spread[2] > 80.0, "{spread:?}");
        assert_eq!(poses, calibration_poses(&rig, &board, 25, 1));
    }

    #[test]
    fn writer_produces_the_folder_layout() {
        let rig = default_rig();
        let board = Board::default();
        let set = calibration_set(&rig, &board, 2, 4);
        let dir = tempfile::tempdir().expect("tempdir");
        write_calibration_set(&set, rig.thermal_kelvin_per_count, dir.path()).expect("writes");
        let th = image::open(dir.path().join("calib/thermal/001.png")).expect("png").into_luma16();
        assert_eq!(th.dimensions(), (160, 120));
        let max = th.pixels().map(|p| p.0[0]).max().expect("pixels");
        assert!(max > 30_500 && max < 32_000, "max counts {max}"); // ~ 36-41 C plate
        assert!(dir.path().join("calib/rgb/000.png").exists() && dir.path().join("calib/uv/001.png").exists());
        assert_eq!(Board::load(&dir.path().join("calib/board.json")).expect("board"), board);
        assert!(dir.path().join("gt/calib_views.json").exists());
    }
}
