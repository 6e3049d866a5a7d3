//! Synthetic fused clouds for tests and benchmarks: a pinhole RGB-D view of a plane carrying
//! UV discs (stains) and warm discs (hand prints), ray-cast exactly at a known pose.
#![allow(dead_code, missing_docs)]

pub mod sim;

/// utime + stime of this process, seconds (Linux clock ticks of 10 ms; the benchmark examples'
/// CPU time, which a loaded machine inflates less than wall time).
pub fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the parenthesised command name; utime and stime are fields 14 and 15.
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

use nalgebra::{Isometry3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use registration::{flags, FusedCloud};
use sensors::Stamp;

/// A disc on the plane: centre (world, metres) and radius (metres).
#[derive(Clone, Copy)]
pub struct Disc {
    pub center: [f64; 3],
    pub radius: f64,
}

/// A plane n . x = d (n unit, world frame) with stains and warm prints.
#[derive(Clone)]
pub struct Scene {
    pub normal: [f64; 3],
    pub d: f64,
    pub stains: Vec<Disc>,
    pub warm: Vec<Disc>,
    pub ambient_k: f32,
    pub warm_k: f32,
}

impl Scene {
    /// A floor 1.005 m below (mid-voxel, so each floor voxel is one layer) the first camera (y down), a 10 cm stain 2 m ahead and a 6 cm warm print beside it.
    pub fn floor() -> Scene {
        Scene {
            normal: [0.0, -1.0, 0.0],
            d: -1.005,
            stains: vec![Disc { center: [0.0, 1.005, 2.0], radius: 0.10 }],
            warm: vec![Disc { center: [0.4, 1.005, 2.0], radius: 0.06 }],
            ambient_k: 295.0,
            warm_k: 303.0,
        }
    }
}

/// Camera looking from `eye` at `target` (world), ROS optical axes, the image's up as close to `up` as possible.
pub fn look_at(eye: [f64; 3], target: [f64; 3], up: [f64; 3]) -> Isometry3<f64> {
    let z = (Vector3::from(target) - Vector3::from(eye)).normalize();
    let down = -Vector3::from(up);
    let x = z.cross(&down).normalize() * -1.0;
    let x = if x.norm().is_finite() { x } else { Vector3::x() };
    let y = z.cross(&x);
    let r = Rotation3::from_basis_unchecked(&[x, y, z]);
    Isometry3::from_parts(Translation3::from(Vector3::from(eye)), UnitQuaternion::from_rotation_matrix(&r))
}

/// Renders the scene from `world_from_rgb` with a 640x480-style pinhole (`w`x`h`, focal `f`).
/// `uv_hit` decides whether stain points are flagged highlighted (a glancing view may not be).
pub fn render(scene: &Scene, world_from_rgb: &Isometry3<f64>, w: u32, h: u32, f: f64, stamp: Stamp, uv_hit: bool) -> FusedCloud {
    let mut c = FusedCloud::new(w, h);
    c.stamp = stamp;
    let n = Vector3::from(scene.normal);
    let o = world_from_rgb.translation.vector;
    let r = world_from_rgb.rotation;
    let (cx, cy) = (w as f64 / 2.0 - 0.5, h as f64 / 2.0 - 0.5);
    let n_cam = r.inverse() * n;
    for v in 0..h {
        for u in 0..w {
            let i = (v * w + u) as usize;
            let dc = Vector3::new((u as f64 - cx) / f, (v as f64 - cy) / f, 1.0);
            let dw = r * dc;
            let den = n.dot(&dw);
            if den.abs() < 1e-9 {
                continue;
            }
            let t = (scene.d - n.dot(&o)) / den;
            if !(t > 0.05 && t < 8.0) {
                continue;
            }
            let pw = Point3::from(o + dw * t);
            let pc = dc * t;
            let nc = if n_cam.dot(&dc) > 0.0 { -n_cam } else { n_cam };
            c.position[i] = [pc.x as f32, pc.y as f32, pc.z as f32];
            c.normal[i] = [nc.x as f32, nc.y as f32, nc.z as f32];
            c.rgb[i] = [120, 110, 100];
            let inside = |d: &Disc| (pw - Point3::from(d.center)).norm() <= d.radius;
            let stain = scene.stains.iter().any(inside);
            let warm = scene.warm.iter().any(inside);
            let mut fl = flags::VALID_DEPTH | flags::HAS_NORMAL | flags::SEEN_THERMAL | flags::SEEN_UV;
            c.temperature[i] = if warm { scene.warm_k } else { scene.ambient_k };
            if warm {
                fl |= flags::HOT;
            }
            c.uv[i] = if stain { 800.0 } else { 100.0 };
            c.uv_score[i] = if stain { 0.9 } else { 0.1 };
            if stain && uv_hit {
                fl |= flags::UV_HIGHLIGHT;
            }
            c.flags[i] = fl;
        }
    }
    c
}

/// `n` poses on a ring 1 m above the floor around the point (0, 1, 2), all looking at it.
pub fn ring_poses(n: usize, radius: f64) -> Vec<Isometry3<f64>> {
    (0..n)
        .map(|k| {
            let a = k as f64 / n as f64 * std::f64::consts::TAU;
            let eye = [radius * a.cos(), 0.0, 2.0 + radius * a.sin()];
            look_at(eye, [0.2, 1.0, 2.0], [0.0, -1.0, 0.0])
        })
        .collect()
}

/// A 1000 x 1000-point cloud laying one point in each voxel of a 10 m x 10 m floor (1 M voxels),
/// with 1 % of it UV-highlighted (20 cm squares) and 1 % warm.
pub fn floor_grid(stamp: f64, highlight: bool) -> FusedCloud {
    let n = 1000u32;
    let mut c = FusedCloud::new(n, n);
    c.stamp = Stamp::from_secs(stamp);
    for j in 0..n {
        for i in 0..n {
            let k = (j * n + i) as usize;
            let (x, z) = (-5.0 + (i as f32 + 0.5) * 0.01, 0.5 + (j as f32 + 0.5) * 0.01);
            c.position[k] = [x, 1.005, z];
            c.normal[k] = [0.0, -1.0, 0.0];
            c.rgb[k] = [(i % 256) as u8, (j % 256) as u8, 100];
            let stain = (i / 20) % 10 == 0 && (j / 20) % 10 == 0 && (i % 20) < 20 && ((i / 20) * 7 + (j / 20)) % 10 == 0;
            let warm = (i / 20) % 10 == 5 && (j / 20) % 10 == 5;
            c.temperature[k] = if warm { 304.0 } else { 295.0 + ((i * 7 + j * 3) % 10) as f32 * 0.01 };
            c.uv[k] = if stain { 800.0 } else { 100.0 };
            c.uv_score[k] = if stain { 0.9 } else { 0.1 };
            let mut f = flags::VALID_DEPTH | flags::HAS_NORMAL | flags::SEEN_THERMAL | flags::SEEN_UV;
            if warm {
                f |= flags::HOT;
            }
            if stain && highlight {
                f |= flags::UV_HIGHLIGHT;
            }
            c.flags[k] = f;
        }
    }
    c
}

pub fn million_voxel_map() -> maps::VoxelMap {
    let cfg = maps::MapConfig { max_depth_m: 20.0, ..maps::MapConfig::default() };
    let mut map = maps::VoxelMap::new(cfg).expect("config");
    let mut integ = maps::Integrator::new();
    let id = nalgebra::Isometry3::identity();
    for k in 0..4 {
        integ.integrate(&mut map, &floor_grid(k as f64, true), &id).expect("integrate");
    }
    map
}
