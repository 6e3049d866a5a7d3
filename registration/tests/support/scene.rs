//! Test/bench helper: a ray-cast synthetic scene of axis-aligned boxes with tiled, textured
//! faces (a bathroom-like room, or one flat wall), rendered to fused clouds with exact poses.

#![allow(dead_code)]

use nalgebra::{Isometry3, Point3, Vector3};
use registration::cloud::FusedCloud;
use sensors::{PinholeCamera, Stamp, Trajectory};

#[path = "rgbd.rs"]
mod rgbd;
pub use rgbd::cloud_from_rgbd;

/// An axis-aligned box; `inside` boxes are rooms seen from within.
#[derive(Debug, Clone, Copy)]
pub struct SceneBox {
    /// Lower corner, metres.
    pub min: Vector3<f64>,
    /// Upper corner, metres.
    pub max: Vector3<f64>,
    /// Seen from the inside (a room) rather than the outside (an object).
    pub inside: bool,
}

/// A scene of boxes with tiled texture on every face.
#[derive(Debug, Clone)]
pub struct Scene {
    /// The boxes.
    pub boxes: Vec<SceneBox>,
    /// Tile edge, metres.
    pub tile_m: f64,
    /// Standard deviation-like amplitude of the deterministic depth noise, metres.
    pub depth_noise_m: f64,
}

fn hash(a: i64, b: i64, c: i64) -> f64 {
    let mut x = (a as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (b as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ (c as u64).wrapping_mul(0x1656_67B1_9E37_79F9);
    x ^= x >> 31;
    x = x.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x ^= x >> 29;
    (x >> 11) as f64 / (1u64 << 53) as f64
}

impl Scene {
    /// A 4 x 3 x 2.5 m room with a cabinet, a bathtub-like block and a shelf.
    pub fn room() -> Self {
        let b = |min: [f64; 3], max: [f64; 3], inside| SceneBox { min: Vector3::from(min), max: Vector3::from(max), inside };
        Scene {
            boxes: vec![
                b([-2.0, -1.5, -1.5], [2.0, 1.0, 1.5], true),
                b([-1.9, 0.2, 0.6], [-1.2, 1.0, 1.4], false),
                b([0.5, 0.4, 0.8], [1.9, 1.0, 1.45], false),
                b([1.2, -0.6, -1.45], [1.9, -0.5, -0.6], false),
            ],
            tile_m: 0.15,
            depth_noise_m: 0.001,
        }
    }

    /// One flat tiled wall at z = 1.2 m, far wider than the view: geometry alone cannot hold
    /// sliding along it.
    pub fn flat_wall() -> Self {
        Scene {
            boxes: vec![SceneBox { min: Vector3::new(-50.0, -50.0, 1.2), max: Vector3::new(50.0, 50.0, 2.0), inside: false }],
            tile_m: 0.15,
            depth_noise_m: 0.001,
        }
    }

    /// Distance along the unit ray and the face (axis, side) hit, if any.
    fn cast(&self, o: &Vector3<f64>, d: &Vector3<f64>) -> Option<(f64, usize, usize, usize)> {
        let mut best: Option<(f64, usize, usize, usize)> = None;
        for (bi, b) in self.boxes.iter().enumerate() {
            let (mut tn, mut tf) = (f64::NEG_INFINITY, f64::INFINITY);
            let (mut an, mut af) = (0, 0);
            for a in 0..3 {
                if d[a].abs() < 1e-12 {
                    if o[a] < b.min[a] || o[a] > b.max[a] {
                        tn = f64::INFINITY;
                    }
                    continue;
                }
                let t1 = (b.min[a] - o[a]) / d[a];
                let t2 = (b.max[a] - o[a]) / d[a];
                let (lo, hi) = if t1 < t2 { (t1, t2) } else { (t2, t1) };
                if lo > tn {
                    tn = lo;
                    an = a;
                }
                if hi < tf {
                    tf = hi;
                    af = a;
                }
            }
            if tn > tf {
                continue;
            }
            let (t, axis) = if b.inside { (tf, af) } else { (tn, an) };
            if t > 1e-6 && best.is_none_or(|x| t < x.0) {
                best = Some((t, axis, bi, if d[axis] > 0.0 { 1 } else { 0 }));
            }
        }
        best
    }

    /// Grey level of the tiled texture at world point `p` on a face normal to `axis`.
    fn texture(&self, p: &Vector3<f64>, axis: usize, face: usize) -> f64 {
        let (a, b) = match axis {
            0 => (p.y, p.z),
            1 => (p.x, p.z),
            _ => (p.x, p.y),
        };
        let (ta, tb) = ((a / self.tile_m).floor(), (b / self.tile_m).floor());
        let (fa, fb) = (a / self.tile_m - ta, b / self.tile_m - tb);
        if fa < 0.06 || fb < 0.06 {
            return 0.2; // grout
        }
        let shade = 0.35 + 0.5 * hash(ta as i64, tb as i64, face as i64);
        let speckle = 0.08 * (a * 41.0).sin() * (b * 37.0).sin();
        (shade + speckle).clamp(0.0, 1.0)
    }

    /// Renders the view of `camera` at `world_from_cam` as a fused cloud stamped `stamp`.
    pub fn render(&self, camera: &PinholeCamera, world_from_cam: &Isometry3<f64>, stamp: Stamp) -> FusedCloud {
        let (w, h) = (camera.width as usize, camera.height as usize);
        let lut = camera.undistort_lut();
        let mut depth = vec![0.0f32; w * h];
        let mut rgb = vec![[0u8; 3]; w * h];
        let o = world_from_cam.translation.vector;
        for v in 0..h {
            for u in 0..w {
                let [xn, yn] = lut.normalized[v * w + u];
                let dc = Vector3::new(xn as f64, yn as f64, 1.0);
                let dw = world_from_cam.rotation * dc.normalize();
                let Some((t, axis, bi, side)) = self.cast(&o, &dw) else { continue };
                let p = o + dw * t;
                let z = t / dc.norm();
                let noise = self.depth_noise_m * (hash(u as i64, v as i64, stamp.0) - 0.5) * 3.4;
                depth[v * w + u] = (z + noise) as f32;
                let g = (self.texture(&p, axis, bi * 6 + axis * 2 + side) * 255.0).round() as u8;
                rgb[v * w + u] = [g, g, g];
            }
        }
        cloud_from_rgbd(&lut, &depth, Some(&rgb), stamp)
    }
}

/// A camera looking along `look` from `eye` with the image's y axis as close to world `down` as possible.
pub fn look_at(eye: Vector3<f64>, target: Vector3<f64>, down: Vector3<f64>) -> Isometry3<f64> {
    let z = (target - eye).normalize();
    let x = down.cross(&z).normalize();
    let y = z.cross(&x);
    let r = nalgebra::Rotation3::from_basis_unchecked(&[x, y, z]);
    Isometry3::from_parts(nalgebra::Translation3::from(eye), nalgebra::UnitQuaternion::from_rotation_matrix(&r))
}

/// A smooth walk of `n` poses at `hz` through the room, ending with a stretch close to and
/// facing one flat wall (the +x wall), sliding along it.
pub fn room_walk(n: usize, hz: f64) -> Trajectory {
    let mut t = Trajectory::default();
    let down = Vector3::new(0.0, 1.0, 0.0);
    for i in 0..n {
        let s = i as f64 / (n - 1).max(1) as f64;
        let a_end = Vector3::new(0.4, -0.2 + 0.05 * 6.0f64.sin(), -0.1);
        let (eye, yaw, dy) = if s < 0.5 {
            // Across the room, turning.
            let a = s / 0.5;
            (Vector3::new(-0.8 + 1.2 * a, -0.2 + 0.05 * (a * 6.0).sin(), -0.6 + 0.5 * a), -0.6 + 1.9 * a, 0.1)
        } else if s < 0.7 {
            // Up to 0.8 m from the +x wall (x = 2), turning to face it.
            let b = (s - 0.5) / 0.2;
            (a_end + (Vector3::new(1.2, -0.2, -0.1) - a_end) * b, 1.3 + (std::f64::consts::FRAC_PI_2 - 1.3) * b, 0.1 - 0.05 * b)
        } else {
            // Facing the flat wall, sliding along it.
            let c = (s - 0.7) / 0.3;
            (Vector3::new(1.2, -0.2, -0.1 - 0.6 * c), std::f64::consts::FRAC_PI_2, 0.05)
        };
        let target = eye + Vector3::new(yaw.sin(), dy, yaw.cos());
        t.push(Stamp::from_secs(1000.0 + i as f64 / hz), look_at(eye, target, down));
    }
    t
}

/// `n` poses at `hz` facing the flat wall from 0.9 m and sliding parallel to it (x then y), with a slow roll.
pub fn wall_slide(n: usize, hz: f64) -> Trajectory {
    let mut t = Trajectory::default();
    for i in 0..n {
        let a = i as f64 / hz;
        let eye = Vector3::new(0.25 * a, 0.05 * (a * 3.0).sin(), 0.3);
        let roll = 0.05 * a;
        let pose = Isometry3::new(eye, Vector3::new(0.0, 0.0, roll));
        t.push(Stamp::from_secs(1000.0 + a), pose);
    }
    t
}

/// Renders every pose of `traj`.
pub fn render_all(scene: &Scene, camera: &PinholeCamera, traj: &Trajectory) -> Vec<FusedCloud> {
    traj.stamps.iter().zip(&traj.world_from_rgb).map(|(s, p)| scene.render(camera, p, *s)).collect()
}

/// The point `p` of the world seen by a camera (unused helper kept for debugging renders).
pub fn world_point(world_from_cam: &Isometry3<f64>, p: Point3<f64>) -> Point3<f64> {
    world_from_cam * p
}
