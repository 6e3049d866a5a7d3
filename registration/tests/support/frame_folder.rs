//! Test/bench/example helper: a folder of undistorted RGB-D frames with their true poses, the
//! form other odometries read (`bench/odometry_peers.py`), written from fused clouds.
//!
//! Layout: `camera.txt` (one line `width height fx fy cx cy`, an ideal pinhole camera, pixels),
//! `depth/NNNNNN.png` (16-bit, depth along z in units of 1/5000 m as TUM's, 0 where unknown),
//! `rgb/NNNNNN.png` (8-bit RGB, registered to the depth) and `groundtruth.tum`
//! (`stamp tx ty tz qx qy qz qw`, world_from_rgb, one line a frame in frame order).

#![allow(dead_code)]

use std::path::Path;

use nalgebra::{Point2, Point3};
use registration::FusedCloud;
use sensors::PinholeCamera;

/// Depth units per metre of the depth PNGs (TUM's).
pub const DEPTH_PER_M: f32 = 5000.0;

/// The ideal pinhole camera of the exported images: `camera` without its distortion.
pub fn ideal_camera(camera: &PinholeCamera) -> PinholeCamera {
    PinholeCamera::ideal(camera.width, camera.height, camera.fx, camera.fy, camera.cx, camera.cy)
}

/// Writes `camera.txt` and creates `depth/` and `rgb/` under `dir`.
pub fn create(dir: &Path, camera: &PinholeCamera) -> Result<(), String> {
    for sub in ["depth", "rgb"] {
        std::fs::create_dir_all(dir.join(sub)).map_err(|e| format!("{}: {e}", dir.join(sub).display()))?;
    }
    let c = ideal_camera(camera);
    let line = format!("{} {} {} {} {} {}\n", c.width, c.height, c.fx, c.fy, c.cx, c.cy);
    std::fs::write(dir.join("camera.txt"), line).map_err(|e| format!("{}: {e}", dir.join("camera.txt").display()))
}

/// Reads `camera.txt` of a frame folder.
pub fn read_camera(dir: &Path) -> Result<PinholeCamera, String> {
    let path = dir.join("camera.txt");
    let text = std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    let v: Vec<f64> = text.split_whitespace().map(str::parse).collect::<Result<_, _>>().map_err(|e| format!("{}: {e}", path.display()))?;
    match v.as_slice() {
        [w, h, fx, fy, cx, cy] if *w >= 1.0 && *h >= 1.0 && *fx > 0.0 && *fy > 0.0 => {
            Ok(PinholeCamera::ideal(*w as u32, *h as u32, *fx, *fy, *cx, *cy))
        }
        _ => Err(format!("{}: expected `width height fx fy cx cy`, got {:?}", path.display(), text.trim())),
    }
}

/// Writes frame `index` of `cloud` (on the grid of the distorted `camera`) resampled onto the
/// ideal camera's grid: depth and colour interpolated bilinearly where the ray lands, the depth
/// from the nearest source pixel where the four around it are not on one surface.
pub fn write_frame(dir: &Path, index: usize, camera: &PinholeCamera, cloud: &FusedCloud) -> Result<(), String> {
    let (w, h) = (camera.width as usize, camera.height as usize);
    if cloud.width as usize != w || cloud.height as usize != h {
        return Err(format!("cloud {}x{} is not the camera's {w}x{h}", cloud.width, cloud.height));
    }
    let mut depth = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::new(w as u32, h as u32);
    let mut rgb = image::RgbImage::new(w as u32, h as u32);
    for v in 0..h {
        for u in 0..w {
            // The ideal pixel's ray, and where the distorted camera sees it.
            let ray = Point3::new((u as f64 - camera.cx) / camera.fx, (v as f64 - camera.cy) / camera.fy, 1.0);
            let Some(src) = camera.project(&ray) else { continue };
            rgb.put_pixel(u as u32, v as u32, image::Rgb(bilinear_rgb(cloud, src)));
            if let Some(z) = depth_at(cloud, src) {
                depth.put_pixel(u as u32, v as u32, image::Luma([(z * DEPTH_PER_M).round().min(u16::MAX as f32) as u16]));
            }
        }
    }
    let name = format!("{index:06}.png");
    depth.save(dir.join("depth").join(&name)).map_err(|e| format!("{}: {e}", dir.join("depth").join(&name).display()))?;
    rgb.save(dir.join("rgb").join(&name)).map_err(|e| format!("{}: {e}", dir.join("rgb").join(&name).display()))
}

/// Largest relative depth difference among the four source pixels around a ray for their
/// depths to be interpolated (one surface); beyond it the nearest pixel's depth is taken.
const MAX_JUMP_REL: f32 = 0.02;

/// Depth along z of `cloud` at the sub-pixel position `p`, metres: bilinear over the four pixels
/// around it when all have depth on one surface (a plane's depth to second order in the
/// offset, where the nearest pixel's is up to half a pixel's change off), else the nearest
/// pixel's; `None` outside the image or without depth there.
fn depth_at(cloud: &FusedCloud, p: Point2<f64>) -> Option<f32> {
    let (w, h) = (cloud.width as usize, cloud.height as usize);
    let z_at = |x: usize, y: usize| -> Option<f32> {
        let z = cloud.position[y * w + x][2];
        (z.is_finite() && z > 0.0).then_some(z)
    };
    let (x0, y0) = (p.x.floor(), p.y.floor());
    if x0 >= 0.0 && y0 >= 0.0 && x0 + 1.0 < w as f64 && y0 + 1.0 < h as f64 {
        let (x0, y0) = (x0 as usize, y0 as usize);
        if let (Some(a), Some(b), Some(c), Some(d)) = (z_at(x0, y0), z_at(x0 + 1, y0), z_at(x0, y0 + 1), z_at(x0 + 1, y0 + 1)) {
            let (lo, hi) = (a.min(b).min(c).min(d), a.max(b).max(c).max(d));
            if hi - lo <= MAX_JUMP_REL * lo {
                let (fx, fy) = ((p.x - x0 as f64) as f32, (p.y - y0 as f64) as f32);
                let top = a + (b - a) * fx;
                let bottom = c + (d - c) * fx;
                return Some(top + (bottom - top) * fy);
            }
        }
    }
    let (su, sv) = (p.x.round(), p.y.round());
    if su < 0.0 || sv < 0.0 || su >= w as f64 || sv >= h as f64 {
        return None;
    }
    z_at(su as usize, sv as usize)
}

/// The colour of `cloud` at the sub-pixel position `p`, interpolated bilinearly (clamped at the border).
fn bilinear_rgb(cloud: &FusedCloud, p: Point2<f64>) -> [u8; 3] {
    let (w, h) = (cloud.width as usize, cloud.height as usize);
    let x = p.x.clamp(0.0, (w - 1) as f64);
    let y = p.y.clamp(0.0, (h - 1) as f64);
    let (x0, y0) = (x.floor() as usize, y.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (fx, fy) = (x - x0 as f64, y - y0 as f64);
    let at = |xx: usize, yy: usize, c: usize| cloud.rgb[yy * w + xx][c] as f64;
    let mut out = [0u8; 3];
    for (c, o) in out.iter_mut().enumerate() {
        let top = at(x0, y0, c) * (1.0 - fx) + at(x1, y0, c) * fx;
        let bottom = at(x0, y1, c) * (1.0 - fx) + at(x1, y1, c) * fx;
        *o = (top * (1.0 - fy) + bottom * fy).round().clamp(0.0, 255.0) as u8;
    }
    out
}
