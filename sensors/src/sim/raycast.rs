//! Ray casts a camera's image of a scene: per pixel the true depth, surface point, normal,
//! albedo-times-light, temperature and UV fluorescence (rayon across rows).

use nalgebra::{Isometry3, Point2, Point3, Vector3};
use rayon::prelude::*;

use super::fields::{sample_surface, FieldMask};
use super::scene::Scene;
use crate::camera::PinholeCamera;

/// Side of the square image tiles whose rays are culled together, pixels.
const TILE: usize = 8;

/// Farthest distance a ray is traced, metres.
pub const MAX_RAY_M: f64 = 20.0;

/// Unit viewing rays of every pixel centre of a camera (camera frame), computed once.
#[derive(Debug, Clone)]
pub struct RayLut {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Unit ray for pixel (u, v) at `v * width + u`.
    pub dirs: Vec<Vector3<f64>>,
}

impl RayLut {
    /// The rays of `camera` (undistorted with its own model).
    pub fn new(camera: &PinholeCamera) -> Self {
        let w = camera.width as usize;
        let n = w * camera.height as usize;
        let dirs = (0..n).into_par_iter().map(|i| camera.ray(Point2::new((i % w) as f64, (i / w) as f64))).collect();
        RayLut { width: camera.width, height: camera.height, dirs }
    }
}

/// Which surface quantities to evaluate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Channels {
    /// Shaded RGB radiance.
    pub rgb: bool,
    /// Temperature.
    pub thermal: bool,
    /// UV fluorescence under the rig's UV torch.
    pub uv: bool,
}

/// Ground truth of one camera image: what each pixel's ray hits and what the surface emits.
#[derive(Debug, Clone, PartialEq)]
pub struct TruthImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// True depth along the optical axis, metres (NaN where the ray hits nothing).
    pub depth_m: Vec<f32>,
    /// Cosine of the angle between the ray and the surface normal (0 where nothing is hit).
    pub cos_incidence: Vec<f32>,
    /// World point hit, metres.
    pub point: Vec<[f32; 3]>,
    /// Index of the object hit (`u32::MAX` where nothing is hit).
    pub object: Vec<u32>,
    /// Shaded linear RGB radiance, 0-1 (zeros when not requested).
    pub rgb: Vec<[f32; 3]>,
    /// Surface temperature, kelvin (NaN when not requested).
    pub kelvin: Vec<f32>,
    /// UV fluorescence strength 0-1 times the UV torch irradiance (1 at 1 m, normal incidence).
    pub uv: Vec<f32>,
}

/// Ray casts `scene` from a camera at `world_from_cam` at simulation time `t_s` seconds.
pub fn render_truth(scene: &Scene, lut: &RayLut, world_from_cam: &Isometry3<f64>, t_s: f64, ch: Channels) -> TruthImage {
    let (w, h) = (lut.width as usize, lut.height as usize);
    let origin = Point3::from(world_from_cam.translation.vector);
    let fwd = world_from_cam.rotation * Vector3::z();
    type Px = (f32, f32, [f32; 3], u32, [f32; 3], f32, f32);
    let miss: Px = (f32::NAN, 0.0, [0.0; 3], u32::MAX, [0.0; 3], f32::NAN, 0.0);
    let mut px: Vec<Px> = vec![miss; w * h];
    // Tiles of TILE x TILE pixels: each tile's rays lie in a narrow cone, so only the shapes that
    // cone reaches are tested (Scene::bundle); same hits as casting every ray against every shape.
    px.par_chunks_mut((w * TILE).max(1)).enumerate().for_each(|(band, rows)| {
        let v0 = band * TILE;
        let band_h = rows.len() / w.max(1);
        let mut dirs: Vec<Vector3<f64>> = Vec::with_capacity(TILE * TILE);
        for u0 in (0..w).step_by(TILE) {
            let tile_w = TILE.min(w - u0);
            dirs.clear();
            for dv in 0..band_h {
                for du in 0..tile_w {
                    dirs.push(world_from_cam.rotation * lut.dirs[(v0 + dv) * w + u0 + du]);
                }
            }
            let axis = dirs.iter().sum::<Vector3<f64>>().try_normalize(1e-12).unwrap_or_else(|| dirs[0]);
            let cos_half = dirs.iter().map(|d| d.dot(&axis)).fold(1.0f64, f64::min);
            let bundle = scene.bundle(&origin, &axis, cos_half.clamp(-1.0, 1.0).acos());
            for (k, &dir) in dirs.iter().enumerate() {
                let out = &mut rows[(k / tile_w) * w + u0 + k % tile_w];
                let Some(hit) = bundle.cast(&dir, MAX_RAY_M) else {
                    continue;
                };
                let obj = &scene.objects[hit.object as usize];
                let s = sample_surface(
                    &obj.material,
                    &obj.world_from_local,
                    hit.object as u64 * 7919 + 17,
                    bundle.decals(),
                    scene.ambient_kelvin,
                    &hit.point,
                    &hit.normal,
                    t_s,
                    FieldMask { albedo: ch.rgb, kelvin: ch.thermal, uv: ch.uv },
                );
                let cos_i = (-dir.dot(&hit.normal)).max(0.0);
                let rgb = if ch.rgb {
                    let to_light = scene.light - hit.point;
                    let dl2 = to_light.norm_squared().max(0.25);
                    let direct = (hit.normal.dot(&to_light.normalize())).max(0.0) * 2.2 / dl2;
                    let shade = 0.35 + 0.65 * direct.min(1.4);
                    s.albedo.map(|a| (a * shade) as f32)
                } else {
                    [0.0; 3]
                };
                let uv = if ch.uv { (s.uv * cos_i / hit.distance.max(0.3).powi(2)) as f32 } else { 0.0 };
                let kelvin = if ch.thermal { s.kelvin as f32 } else { f32::NAN };
                let z = (hit.distance * dir.dot(&fwd)) as f32;
                *out = (z, cos_i as f32, hit.point.coords.map(|c| c as f32).into(), hit.object, rgb, kelvin, uv);
            }
        }
    });
    TruthImage {
        width: lut.width,
        height: lut.height,
        depth_m: px.par_iter().map(|p| p.0).collect(),
        cos_incidence: px.par_iter().map(|p| p.1).collect(),
        point: px.par_iter().map(|p| p.2).collect(),
        object: px.par_iter().map(|p| p.3).collect(),
        rgb: px.par_iter().map(|p| p.4).collect(),
        kelvin: px.par_iter().map(|p| p.5).collect(),
        uv: px.par_iter().map(|p| p.6).collect(),
    }
}
