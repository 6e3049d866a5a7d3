//! Test/bench/example helper (not part of the product, which uses `registration::fusion`):
//! an RGB-D image pair to a `FusedCloud` through a pinhole camera's `UndistortLut`, with
//! normals from neighbouring pixels.

#![allow(dead_code)]

use registration::cloud::{flags, FusedCloud};
use sensors::{Stamp, UndistortLut};

/// Largest relative depth difference between neighbours used for a normal.
const NORMAL_MAX_JUMP: f32 = 0.05;
/// Pixel offset of the central differences giving a normal (wide enough to see past Kinect depth quantisation).
const NORMAL_STEP: usize = 3;

/// `depth` in metres (0 or NaN invalid) and `rgb`, row-major on the LUT's grid, to a fused cloud.
pub fn cloud_from_rgbd(lut: &UndistortLut, depth: &[f32], rgb: Option<&[[u8; 3]]>, stamp: Stamp) -> FusedCloud {
    let (w, h) = (lut.width as usize, lut.height as usize);
    let mut c = FusedCloud::new(lut.width, lut.height);
    c.stamp = stamp;
    for v in 0..h {
        for u in 0..w {
            let i = v * w + u;
            let z = depth[i];
            if let Some(rgb) = rgb {
                c.rgb[i] = rgb[i];
            }
            if z.is_finite() && z > 0.0 {
                c.position[i] = lut.unproject(u, v, z);
                c.flags[i] |= flags::VALID_DEPTH;
            }
        }
    }
    let at = |c: &FusedCloud, u: usize, v: usize| -> Option<[f32; 3]> {
        let p = c.position[v * w + u];
        p[2].is_finite().then_some(p)
    };
    let mut normals = vec![[f32::NAN; 3]; w * h];
    let k = NORMAL_STEP;
    for v in k..h.saturating_sub(k) {
        for u in k..w.saturating_sub(k) {
            let Some(p) = at(&c, u, v) else { continue };
            let (Some(a), Some(b), Some(d), Some(e)) = (at(&c, u + k, v), at(&c, u - k, v), at(&c, u, v + k), at(&c, u, v - k)) else {
                continue;
            };
            if [a, b, d, e].iter().any(|q| (q[2] - p[2]).abs() > NORMAL_MAX_JUMP * p[2] * k as f32) {
                continue;
            }
            let du = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
            let dv = [d[0] - e[0], d[1] - e[1], d[2] - e[2]];
            let mut n = [du[1] * dv[2] - du[2] * dv[1], du[2] * dv[0] - du[0] * dv[2], du[0] * dv[1] - du[1] * dv[0]];
            let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
            if !(len > 0.0) {
                continue;
            }
            let facing = n[0] * p[0] + n[1] * p[1] + n[2] * p[2];
            let s = if facing > 0.0 { -1.0 / len } else { 1.0 / len };
            n = [n[0] * s, n[1] * s, n[2] * s];
            normals[v * w + u] = n;
        }
    }
    for (i, n) in normals.into_iter().enumerate() {
        if n[0].is_finite() {
            c.normal[i] = n;
            c.flags[i] |= flags::HAS_NORMAL;
        }
    }
    c
}

/// Replaces `cloud`'s normals by the fuser's (`registration::fusion::normals::normal_at`: central
/// differences `step` pixels apart, one-sided across a depth edge), as `spectramap odometry` gets
/// them from the fusion of a bag's frames.
pub fn with_fusion_normals(cloud: &mut FusedCloud, step: usize, max_jump_rel: f32) {
    let (w, h) = (cloud.width as usize, cloud.height as usize);
    for v in 0..h {
        for u in 0..w {
            let i = v * w + u;
            cloud.flags[i] &= !flags::HAS_NORMAL;
            cloud.normal[i] = [f32::NAN; 3];
            if let Some(n) = registration::fusion::normals::normal_at(&cloud.position, w, h, u, v, step, max_jump_rel) {
                cloud.normal[i] = n;
                cloud.flags[i] |= flags::HAS_NORMAL;
            }
        }
    }
}
