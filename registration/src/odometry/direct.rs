//! Direct photometric alignment against the previous frame's image (Kerl, Sturm & Cremers,
//! "Robust Odometry Estimation for RGB-D Cameras", ICRA 2013; Open3D's hybrid RGB-D term): each
//! textured pixel of the current frame, with its depth, is moved by the pose, projected into the
//! reference frame's grey image through the RGB camera (with its distortion) and compared with the
//! intensity found there, on a coarse-to-fine image pyramid. On a flat tiled wall, where
//! point-to-plane ICP can slide, the grout lines and tile tones hold the slide.

use nalgebra::{Isometry3, Matrix6, Vector3, Vector6};
use rayon::prelude::*;
use sensors::PinholeCamera;

use super::kernel::{Kernel, RobustKernel};
use super::normal_equations::{to_vector, SymMatrix6};
use super::residuals::jacobian_of_linear;
use super::surface_fit::point_at;
use crate::cloud::FusedCloud;

/// Points per parallel work item.
const CHUNK: usize = 256;

/// The RGB camera in single precision, for projecting into the reference image.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Camera32 {
    fx: f32,
    fy: f32,
    cx: f32,
    cy: f32,
    d: [f32; 5],
    distorted: bool,
}

impl Camera32 {
    fn new(c: &PinholeCamera) -> Self {
        let d = c.distortion.map(|v| v as f32);
        Camera32 { fx: c.fx as f32, fy: c.fy as f32, cx: c.cx as f32, cy: c.cy as f32, d, distorted: c.is_distorted() }
    }

    /// Pixel coordinates (full resolution) of a point in the camera frame.
    #[inline]
    fn project(&self, p: &Vector3<f32>) -> (f32, f32) {
        let (mut x, mut y) = (p.x / p.z, p.y / p.z);
        if self.distorted {
            let [k1, k2, p1, p2, k3] = self.d;
            let r2 = x * x + y * y;
            let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
            let xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
            let yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
            x = xd;
            y = yd;
        }
        (self.fx * x + self.cx, self.fy * y + self.cy)
    }
}

/// One level of a grey-image pyramid with its central-difference gradients (per level pixel).
#[derive(Debug, Clone, Default)]
struct Level {
    w: usize,
    h: usize,
    luma: Vec<f32>,
    /// Per pixel (intensity, gx, gy, 0): one 16-byte record, so that a bilinear sample reads two
    /// cache lines rather than six.
    px: Vec<[f32; 4]>,
}

impl Level {
    fn from_luma(w: usize, h: usize, luma: Vec<f32>) -> Self {
        let mut px: Vec<[f32; 4]> = luma.iter().map(|&l| [l, 0.0, 0.0, 0.0]).collect();
        if w >= 3 {
            for v in 1..h.saturating_sub(1) {
                let (up, row, down) = (&luma[(v - 1) * w..v * w], &luma[v * w..(v + 1) * w], &luma[(v + 1) * w..(v + 2) * w]);
                // Zipped slices rather than indices: no bounds checks in the loop.
                let inner = px[v * w + 1..(v + 1) * w - 1].iter_mut().zip(row.windows(3)).zip(up[1..].iter().zip(&down[1..]));
                for ((out, r), (a, b)) in inner {
                    out[1] = 0.5 * (r[2] - r[0]);
                    out[2] = 0.5 * (b - a);
                }
            }
        }
        Level { w, h, luma, px }
    }

    /// The next coarser level: 2x2 means.
    fn half(&self) -> Self {
        let (w, h) = (self.w / 2, self.h / 2);
        let mut luma = vec![0.0; w * h];
        for v in 0..h {
            let (top, bottom) = (&self.luma[2 * v * self.w..], &self.luma[(2 * v + 1) * self.w..]);
            for (u, out) in luma[v * w..(v + 1) * w].iter_mut().enumerate() {
                *out = 0.25 * (top[2 * u] + top[2 * u + 1] + bottom[2 * u] + bottom[2 * u + 1]);
            }
        }
        Level::from_luma(w, h, luma)
    }

    /// Bilinear (intensity, gx, gy) at level pixel (u, v); `None` outside the interior.
    #[inline]
    fn sample(&self, u: f32, v: f32) -> Option<(f32, f32, f32)> {
        if !(u >= 1.0 && v >= 1.0 && u < (self.w - 2) as f32 && v < (self.h - 2) as f32) {
            return None;
        }
        let (u0, v0) = (u as usize, v as usize);
        let (a, b) = (u - u0 as f32, v - v0 as f32);
        let i = v0 * self.w + u0;
        let (p00, p01, p10, p11) = (self.px[i], self.px[i + 1], self.px[i + self.w], self.px[i + self.w + 1]);
        let bil = |c: usize| {
            let top = p00[c] + a * (p01[c] - p00[c]);
            let bottom = p10[c] + a * (p11[c] - p10[c]);
            top + b * (bottom - top)
        };
        Some((bil(0), bil(1), bil(2)))
    }

    /// Bilinear intensity at level pixel (u, v), clamped to the image.
    fn sample_clamped(&self, u: f32, v: f32) -> f32 {
        let u = u.clamp(0.0, (self.w - 1) as f32 - 1e-3);
        let v = v.clamp(0.0, (self.h - 1) as f32 - 1e-3);
        let (u0, v0) = (u as usize, v as usize);
        let (a, b) = (u - u0 as f32, v - v0 as f32);
        let (u1, v1) = ((u0 + 1).min(self.w - 1), (v0 + 1).min(self.h - 1));
        let px = |uu: usize, vv: usize| self.luma[vv * self.w + uu];
        let top = px(u0, v0) + a * (px(u1, v0) - px(u0, v0));
        let bottom = px(u0, v1) + a * (px(u1, v1) - px(u0, v1));
        top + b * (bottom - top)
    }
}

/// A grey-image pyramid of one RGB-D frame (level 0 is the full image, lightly smoothed).
#[derive(Debug, Clone, Default)]
pub struct ImagePyramid {
    levels: Vec<Level>,
}

/// Grey intensity in [0, 1] of an RGB pixel.
#[inline]
pub fn luma(rgb: [u8; 3]) -> f32 {
    (0.299 * rgb[0] as f32 + 0.587 * rgb[1] as f32 + 0.114 * rgb[2] as f32) * (1.0 / 255.0)
}

/// The grey image in [0, 1] of a fused cloud's RGB colours, row-major.
pub fn luma_image(cloud: &FusedCloud) -> Vec<f32> {
    cloud.rgb.iter().map(|&c| luma(c)).collect()
}

impl ImagePyramid {
    /// The pyramid of a fused cloud's RGB image, `levels` levels (at least 1).
    pub fn from_cloud(cloud: &FusedCloud, levels: usize) -> Option<Self> {
        Self::from_luma(cloud.width as usize, cloud.height as usize, &luma_image(cloud), levels)
    }

    /// The pyramid of a `w` x `h` grey image (row-major, in [0, 1]: [`luma_image`]), `levels`
    /// levels (at least 1).
    pub fn from_luma(w: usize, h: usize, raw: &[f32], levels: usize) -> Option<Self> {
        if w < 8 || h < 8 || raw.len() != w * h {
            return None;
        }
        // 3-tap binomial smoothing in each direction against pixel noise and aliasing.
        let mut tmp = vec![0.0f32; w * h];
        for (row, out) in raw.chunks_exact(w).zip(tmp.chunks_exact_mut(w)) {
            out[0] = row[0];
            out[w - 1] = row[w - 1];
            for (o, r) in out[1..w - 1].iter_mut().zip(row.windows(3)) {
                *o = 0.25 * r[0] + 0.5 * r[1] + 0.25 * r[2];
            }
        }
        let mut smooth = vec![0.0f32; w * h];
        smooth[..w].copy_from_slice(&tmp[..w]);
        smooth[(h - 1) * w..].copy_from_slice(&tmp[(h - 1) * w..]);
        for v in 1..h - 1 {
            let (up, row, down) = (&tmp[(v - 1) * w..v * w], &tmp[v * w..(v + 1) * w], &tmp[(v + 1) * w..(v + 2) * w]);
            for (out, ((a, r), b)) in smooth[v * w..(v + 1) * w].iter_mut().zip(up.iter().zip(row).zip(down)) {
                *out = 0.25 * a + 0.5 * r + 0.25 * b;
            }
        }
        let mut pyr = vec![Level::from_luma(w, h, smooth)];
        for _ in 1..levels.max(1) {
            let next = pyr[pyr.len() - 1].half();
            if next.w < 8 || next.h < 8 {
                break;
            }
            pyr.push(next);
        }
        Some(ImagePyramid { levels: pyr })
    }

    /// Number of levels.
    pub fn levels(&self) -> usize {
        self.levels.len()
    }
}

/// One textured pixel of the current frame: its point (RGB frame, metres) and its intensity at
/// each pyramid level.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DirectPoint {
    /// Position in the current RGB frame, metres.
    pub position: Vector3<f32>,
    /// Intensity at levels 0, 1, 2 (the pixel's value in the current pyramid).
    pub intensity: [f32; 3],
}

/// How [`select_points`] picks the direct term's pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Selection {
    /// Smallest level-1 intensity gradient of a used pixel, per half-resolution pixel.
    pub min_gradient: f32,
    /// Most pixels used.
    pub max_points: usize,
    /// Pixels with a depth jump within this many pixels are not used (0: no check).
    pub edge_margin_px: usize,
    /// Relative depth difference that counts as a jump.
    pub max_depth_jump: f32,
}

impl Selection {
    /// The selection of `[odometry.direct]`.
    pub fn new(cfg: &super::config::DirectConfig) -> Self {
        Selection {
            min_gradient: cfg.min_gradient as f32,
            max_points: cfg.max_points,
            edge_margin_px: cfg.edge_margin_px,
            max_depth_jump: cfg.max_depth_jump as f32,
        }
    }
}

/// Whether the depth around pixel (u, v) (at `depth`) is continuous: the eight pixels `r` away
/// have depth within `max_jump` (relative) of it. Off the image counts as continuous.
fn depth_continuous(cloud: &FusedCloud, w: usize, h: usize, u: usize, v: usize, depth: f32, r: usize, max_jump: f32) -> bool {
    if r == 0 {
        return true;
    }
    let (u, v, r) = (u as isize, v as isize, r as isize);
    let limit = max_jump * depth;
    for (du, dv) in [(-r, -r), (0, -r), (r, -r), (-r, 0), (r, 0), (-r, r), (0, r), (r, r)] {
        let (nu, nv) = (u + du, v + dv);
        if nu < 0 || nv < 0 || nu >= w as isize || nv >= h as isize {
            continue;
        }
        match point_at(cloud, nv as usize * w + nu as usize) {
            Some(p) if (p.z - depth).abs() <= limit => {}
            _ => return false,
        }
    }
    true
}

/// Picks up to `max_points` pixels with depth whose level-1 gradient is strongest, spread over
/// the image (one candidate per 4x4 cell), with their intensities in `pyramid`. Pixels near a
/// depth jump are left out: at an occlusion boundary the colour seen next to the edge belongs
/// to whichever surface is in front from each viewpoint, so such pixels pull the pose along the
/// boundary (on a floor seen between boxes the walk slid by centimetres).
pub fn select_points(cloud: &FusedCloud, pyramid: &ImagePyramid, sel: &Selection) -> Vec<DirectPoint> {
    let (min_gradient, max_points) = (sel.min_gradient, sel.max_points);
    let (w, h) = (cloud.width as usize, cloud.height as usize);
    let Some(l1) = pyramid.levels.get(1).or(pyramid.levels.first()) else { return Vec::new() };
    let f1 = if pyramid.levels.len() > 1 { 2 } else { 1 };
    let mut candidates: Vec<(f32, usize)> = Vec::new();
    for cv in (0..h.saturating_sub(4)).step_by(4) {
        for cu in (0..w.saturating_sub(4)).step_by(4) {
            // The cell's pixel with the strongest gradient.
            let mut best = (0.0f32, usize::MAX);
            for v in (cv..cv + 4).step_by(2) {
                for u in (cu..cu + 4).step_by(2) {
                    let (lu, lv) = (u / f1, v / f1);
                    let k = lv.min(l1.h - 1) * l1.w + lu.min(l1.w - 1);
                    let [_, gx, gy, _] = l1.px[k];
                    let g = gx * gx + gy * gy;
                    if g > best.0 {
                        best = (g, v * w + u);
                    }
                }
            }
            if best.1 == usize::MAX || best.0 < min_gradient * min_gradient {
                continue;
            }
            let Some(p) = point_at(cloud, best.1) else { continue };
            if depth_continuous(cloud, w, h, best.1 % w, best.1 / w, p.z, sel.edge_margin_px, sel.max_depth_jump) {
                candidates.push(best);
            }
        }
    }
    if max_points == 0 {
        return Vec::new();
    }
    if candidates.len() > max_points {
        // The strongest, ties broken by pixel index (a total order: the same set as a full sort
        // would keep), back in pixel order.
        candidates.select_nth_unstable_by(max_points - 1, |a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
        candidates.truncate(max_points);
        candidates.sort_unstable_by_key(|c| c.1);
    }
    candidates
        .into_iter()
        .filter_map(|(_, i)| {
            let p = point_at(cloud, i)?;
            let (u, v) = (i % w, i / w);
            let mut intensity = [0.0; 3];
            for (l, slot) in intensity.iter_mut().enumerate() {
                let l = l.min(pyramid.levels.len() - 1);
                let lev = &pyramid.levels[l];
                // The pixel's centre in level coordinates, where the reference is sampled too.
                let f = (1u32 << l) as f32;
                let (lu, lv) = ((u as f32 + 0.5) / f - 0.5, (v as f32 + 0.5) / f - 0.5);
                *slot = lev.sample_clamped(lu, lv);
            }
            Some(DirectPoint { position: p, intensity })
        })
        .collect()
}

/// The reference frame of the direct term: its pyramid, pose and the RGB camera.
#[derive(Debug, Clone)]
pub struct DirectReference {
    /// The reference frame's pyramid.
    pub pyramid: ImagePyramid,
    /// `world_from_rgb` of the reference frame.
    pub world_from_rgb: Isometry3<f64>,
}

/// The normal equations of the direct term at one pose.
#[derive(Debug, Clone, Copy)]
pub struct DirectNormal {
    /// J^T W J (translation, rotation).
    pub h: Matrix6<f64>,
    /// J^T W r.
    pub b: Vector6<f64>,
    /// Points that projected inside the reference image.
    pub n: usize,
}

impl DirectNormal {
    fn zero() -> Self {
        DirectNormal { h: Matrix6::zeros(), b: Vector6::zeros(), n: 0 }
    }
}

/// One chunk's sums of the direct term (lower triangle of `H`).
#[derive(Clone, Default)]
struct DirectAccum {
    h: SymMatrix6,
    b: [f64; 6],
    n: usize,
}

impl DirectAccum {
    fn merge(mut self, o: DirectAccum) -> Self {
        self.h.add(&o.h);
        for (a, b) in self.b.iter_mut().zip(&o.b) {
            *a += b;
        }
        self.n += o.n;
        self
    }
}

/// The direct photometric term: current points against a reference image.
pub struct DirectTerm<'a> {
    camera: Camera32,
    /// The reference frame.
    pub reference: &'a DirectReference,
    /// The current frame's textured points.
    pub points: &'a [DirectPoint],
    /// Metres of point-to-plane residual one unit of intensity is worth.
    pub weight: f64,
    /// Robust kernel on the intensity residual.
    pub kernel: Kernel,
}

impl<'a> DirectTerm<'a> {
    /// Half the sum of squared intensity residuals at a pose (for tests).
    #[cfg(test)]
    fn energy(&self, world_from_rgb: &Isometry3<f64>, level: usize) -> f64 {
        use nalgebra::Point3;
        let img = &self.reference.pyramid.levels[level];
        let f = (1u32 << level) as f32;
        let ref_from_world = self.reference.world_from_rgb.inverse().cast::<f32>();
        let pose = world_from_rgb.cast::<f32>();
        let mut e = 0.0;
        for p in self.points {
            let pr = (ref_from_world * (pose * Point3::from(p.position))).coords;
            let (u, v) = self.camera.project(&pr);
            if let Some((i, _, _)) = img.sample((u + 0.5) / f - 0.5, (v + 0.5) / f - 0.5) {
                let r = (i - p.intensity[level]) as f64;
                e += 0.5 * r * r;
            }
        }
        e
    }

    /// A direct term for `camera` (the RGB camera of the frames).
    pub fn new(camera: &PinholeCamera, reference: &'a DirectReference, points: &'a [DirectPoint], weight: f64, kernel: Kernel) -> Self {
        DirectTerm { camera: Camera32::new(camera), reference, points, weight, kernel }
    }

    /// Normal equations at `world_from_rgb` on pyramid `level` (clamped to the pyramid).
    pub fn linearize(&self, world_from_rgb: &Isometry3<f64>, level: usize) -> DirectNormal {
        let levels = &self.reference.pyramid.levels;
        if levels.is_empty() {
            return DirectNormal::zero();
        }
        let level = level.min(levels.len() - 1).min(2);
        let img = &levels[level];
        let f = (1u32 << level) as f32;
        // Rotation matrices, built once per linearisation.
        let ref_from_world = self.reference.world_from_rgb.inverse();
        let (rot, trans) = (world_from_rgb.rotation.to_rotation_matrix().cast::<f32>(), world_from_rgb.translation.vector.cast::<f32>());
        let (ref_rot_w, ref_trans_w) =
            (ref_from_world.rotation.to_rotation_matrix().cast::<f32>(), ref_from_world.translation.vector.cast::<f32>());
        let ref_rot = self.reference.world_from_rgb.rotation.to_rotation_matrix().cast::<f32>();
        let w2 = self.weight * self.weight;
        let cam = &self.camera;
        let acc = self
            .points
            .par_chunks(CHUNK)
            .map(|chunk| {
                let mut acc = DirectAccum::default();
                for p in chunk {
                    let q = rot * p.position + trans;
                    let pr = ref_rot_w * q + ref_trans_w;
                    if !(pr.z > 0.05) {
                        continue;
                    }
                    let (u, v) = cam.project(&pr);
                    // Level pixel centres: (u + 0.5) / f - 0.5.
                    let (lu, lv) = ((u + 0.5) / f - 0.5, (v + 0.5) / f - 0.5);
                    let Some((i_ref, gx, gy)) = img.sample(lu, lv) else { continue };
                    let r = (i_ref - p.intensity[level]) as f64;
                    // d(intensity)/d(point in the reference frame), pinhole part of the projection.
                    let iz = 1.0 / pr.z;
                    let (gu, gv) = (gx * cam.fx / f, gy * cam.fy / f);
                    let d_ref = Vector3::new(gu * iz, gv * iz, -(gu * pr.x + gv * pr.y) * iz * iz);
                    let d_world = (ref_rot * d_ref).cast::<f64>();
                    let j = jacobian_of_linear(&d_world, &q.cast::<f64>());
                    let wk = self.kernel.weight(r) * w2;
                    let j: [f64; 6] = j.into();
                    acc.h.add_outer_weighted(&j, wk);
                    let wr = wk * r;
                    for (bk, jk) in acc.b.iter_mut().zip(&j) {
                        *bk += jk * wr;
                    }
                    acc.n += 1;
                }
                acc
            })
            .collect::<Vec<_>>()
            .into_iter()
            .fold(DirectAccum::default(), DirectAccum::merge);
        DirectNormal { h: acc.h.to_matrix(), b: to_vector(&acc.b), n: acc.n }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cloud::flags;
    use crate::odometry::config::KernelKind;
    use nalgebra::Point3;

    #[test]
    fn the_gradient_points_downhill_towards_the_true_slide() {
        let cam = PinholeCamera::ideal(160, 120, 120.0, 120.0, 79.5, 59.5);
        let reference = DirectReference {
            pyramid: ImagePyramid::from_cloud(&plane_view(&cam, &Isometry3::identity()), 3).expect("pyramid"),
            world_from_rgb: Isometry3::identity(),
        };
        // The current camera sits 1 cm to the right: its points, moved by the truth, land on the same texture.
        let cur = plane_view(&cam, &Isometry3::translation(0.01, 0.0, 0.0));
        let pyr = ImagePyramid::from_cloud(&cur, 3).expect("pyramid");
        let pts = select_points(&cur, &pyr, &test_selection(2000));
        assert!(pts.len() > 200, "{} points", pts.len());
        let term = DirectTerm::new(&cam, &reference, &pts, 1.0, Kernel::new(KernelKind::GemanMcClure, 0.2));
        let truth = Isometry3::translation(0.01, 0.0, 0.0);
        // Gauss-Newton from the identity along x alone moves towards +1 cm.
        let mut x = 0.0f64;
        for _ in 0..10 {
            let ne = term.linearize(&Isometry3::translation(x, 0.0, 0.0), 0);
            x -= ne.b[0] / ne.h[(0, 0)];
        }
        assert!((x - truth.translation.x).abs() < 1e-3, "x = {x}");
    }

    fn test_selection(max_points: usize) -> Selection {
        Selection { min_gradient: 0.005, max_points, edge_margin_px: 4, max_depth_jump: 0.05 }
    }

    /// The floor-like plane z = 1 (world) seen by `cam` at `world_from_cam`, textured in world x, y.
    fn plane_view(cam: &PinholeCamera, world_from_cam: &Isometry3<f64>) -> FusedCloud {
        let (w, h) = (cam.width as usize, cam.height as usize);
        let mut c = FusedCloud::default();
        c.width = w as u32;
        c.height = h as u32;
        for v in 0..h {
            for u in 0..w {
                let ray_c = cam.ray(nalgebra::Point2::new(u as f64, v as f64));
                let o = world_from_cam.translation.vector;
                let d = world_from_cam.rotation * ray_c;
                let t = (1.0 - o.z) / d.z;
                let pw = o + d * t;
                let pc = world_from_cam.inverse() * Point3::from(pw);
                let tex = 0.5 + 0.2 * (pw.x * 31.0).sin() + 0.15 * (pw.y * 23.0 + 0.3 * pw.x * 17.0).cos();
                let g = (tex.clamp(0.0, 1.0) * 255.0).round() as u8;
                c.position.push([pc.x as f32, pc.y as f32, pc.z as f32]);
                c.normal.push([f32::NAN; 3]);
                c.rgb.push([g, g, g]);
                c.temperature.push(f32::NAN);
                c.uv.push(f32::NAN);
                c.flags.push(flags::VALID_DEPTH);
            }
        }
        c
    }

    #[test]
    fn six_dof_direct_alignment_converges_to_the_true_pose_through_a_distorted_camera() {
        let cam = PinholeCamera::ideal(320, 240, 230.0, 230.0, 160.3, 119.6).with_distortion([0.08, -0.17, 0.0009, -0.0006, 0.06]);
        let a = Isometry3::new(nalgebra::Vector3::new(0.1, 0.0, 0.2), nalgebra::Vector3::new(0.05, -0.1, 0.02));
        let delta = Isometry3::new(nalgebra::Vector3::new(0.03, -0.01, 0.005), nalgebra::Vector3::new(0.01, 0.06, -0.02));
        let b = a * delta;
        let reference =
            DirectReference { pyramid: ImagePyramid::from_cloud(&plane_view(&cam, &a), 3).expect("pyramid"), world_from_rgb: a };
        let cur = plane_view(&cam, &b);
        let pyr = ImagePyramid::from_cloud(&cur, 3).expect("pyramid");
        let pts = select_points(&cur, &pyr, &test_selection(3000));
        let term = DirectTerm::new(&cam, &reference, &pts, 1.0, Kernel::new(KernelKind::GemanMcClure, 0.2));
        let mut pose = Isometry3::new(nalgebra::Vector3::new(0.006, 0.004, -0.003), nalgebra::Vector3::new(0.004, -0.003, 0.005)) * b;
        for level in [2, 1, 0] {
            for _ in 0..8 {
                let ne = term.linearize(&pose, level);
                let dx = ne.h.cholesky().expect("positive definite").solve(&(-ne.b));
                pose = Isometry3::new(dx.fixed_rows::<3>(0).into_owned(), dx.fixed_rows::<3>(3).into_owned()) * pose;
            }
        }
        assert!(term.energy(&pose, 0) <= 1.01 * term.energy(&b, 0) + 1e-9);
        let e = pose.inverse() * b;
        assert!(e.translation.vector.norm() < 5e-4 && e.rotation.angle() < 5e-4, "error {:?} {}", e.translation.vector, e.rotation.angle());
    }
}
