//! Preprocessing of one fused cloud (KISS-ICP's double downsampling): crop by range, pick
//! pixels on a stride, keep one point per voxel of a fine grid (the points added to the map)
//! and of coarser grids (the points registered), with each point's normal, intensity and
//! tangent-plane intensity and temperature gradients (Park et al. 2017, eq. 10): from central
//! differences on the image grid, or (`normal_radius_px` > 0) from a plane fitted over an image
//! window around the point (`surface_fit`).

use nalgebra::{Matrix3, Vector3};
use rayon::prelude::*;

use super::config::PreprocessConfig;
use super::direct::luma_image;
use super::surface_fit::{fit_surface, Window};
use super::voxel_key::{voxel_key, VoxelHashMap, VoxelKey};
use crate::cloud::{flags, FusedCloud};

/// One point of a frame in the RGB camera frame, with what the residuals need.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FramePoint {
    /// Position, metres.
    pub position: Vector3<f32>,
    /// Unit normal facing the camera (NaN when unknown).
    pub normal: Vector3<f32>,
    /// Grey intensity in [0, 1] (3x3 box mean of the RGB luma, or the window's least-squares fit);
    /// NaN from a preprocessor without an appearance term (`texture` false, central differences).
    pub intensity: f32,
    /// Intensity gradient in the tangent plane, per metre (zero when it cannot be estimated, or
    /// from a preprocessor without an appearance term).
    pub gradient: Vector3<f32>,
    /// Temperature, kelvin (NaN when the thermal camera did not see the point).
    pub temperature: f32,
    /// Temperature gradient in the tangent plane, kelvin per metre (zero when unknown).
    pub temperature_gradient: Vector3<f32>,
}

impl FramePoint {
    /// Whether the point has a usable normal.
    #[inline]
    pub fn has_normal(&self) -> bool {
        self.normal.x.is_finite()
    }
}

/// One frame after preprocessing.
#[derive(Debug, Clone, Default)]
pub struct Preprocessed {
    /// Points on the fine grid, with normals: what is added to the local map.
    pub map_points: Vec<FramePoint>,
    /// Points on the registration grid, then the strongest-textured fine points.
    pub register_points: Vec<FramePoint>,
    /// Points on the coarse grid (first coarse-to-fine stage).
    pub coarse_points: Vec<FramePoint>,
}

/// The preprocessing stage: crop, stride, double voxel downsampling, gradients.
#[derive(Debug, Clone)]
pub struct Preprocessor {
    cfg: PreprocessConfig,
    map_voxel_m: f32,
    texture: bool,
}

impl Preprocessor {
    /// A preprocessor for a map whose voxels are `map_voxel_m` metres.
    /// `texture`: whether an appearance term (photometric or thermal) reads the points: then the
    /// strongly textured points are added, and every point gets its intensity and gradients;
    /// without one they are left out (NaN intensity, zero gradients) as nothing reads them.
    pub fn new(cfg: PreprocessConfig, map_voxel_m: f64, texture: bool) -> Self {
        Preprocessor { cfg, map_voxel_m: map_voxel_m as f32, texture }
    }

    /// Whether [`Self::preprocess_with_luma`] reads the grey image (only with an appearance term).
    pub fn reads_luma(&self) -> bool {
        self.texture
    }

    /// Preprocesses one fused cloud.
    pub fn preprocess(&self, cloud: &FusedCloud) -> Preprocessed {
        let luma = if self.reads_luma() { luma_image(cloud) } else { Vec::new() };
        self.preprocess_with_luma(cloud, &luma)
    }

    /// Preprocesses one fused cloud whose grey image ([`luma_image`], one value per pixel) is
    /// already computed (the direct term's pyramid is built from the same image); `luma` may be
    /// empty when [`Self::reads_luma`] is false.
    pub fn preprocess_with_luma(&self, cloud: &FusedCloud, luma: &[f32]) -> Preprocessed {
        let Some(grid) = Grid::new(cloud, luma, self.texture) else { return Preprocessed::default() };
        let (w, h) = (grid.w, grid.h);
        let stride = self.cfg.pixel_stride.max(1);
        let (rmin, rmax) = (self.cfg.min_range_m as f32, self.cfg.max_range_m as f32);
        let inv_fine = 1.0 / (self.map_voxel_m * self.cfg.map_voxel_factor as f32);
        let picked = first_pixel_per_voxel(&grid, stride, (rmin, rmax), inv_fine);
        let window = Window {
            radius_px: self.cfg.normal_radius_px,
            step_px: self.cfg.gradient_step_px.max(1),
            max_jump_rel: self.cfg.max_depth_jump as f32,
        };
        let map_points: Vec<FramePoint> = if window.radius_px == 0 {
            // Normals from the fused cloud, gradients from central differences.
            // Fixed chunks in order, as below.
            picked
                .par_chunks(1024)
                .flat_map_iter(|chunk| chunk.iter().filter_map(|&i| grid.frame_point(i, window.step_px, window.max_jump_rel, self.texture)))
                .collect()
        } else {
            // Fixed chunks in order: the same points whatever thread fitted which chunk.
            picked
                .par_chunks(512)
                .flat_map_iter(|chunk| chunk.iter().filter_map(|&i| fit_surface(cloud, w, h, i % w, i / w, &window)))
                .collect()
        };
        let mut register_points = downsample(&map_points, self.map_voxel_m * self.cfg.register_voxel_factor as f32);
        let coarse_points = downsample(&register_points, self.map_voxel_m * self.cfg.coarse_voxel_factor as f32);
        if self.texture && self.cfg.max_texture_points > 0 {
            let g2 = (self.cfg.min_texture_gradient * self.cfg.min_texture_gradient) as f32;
            let mut textured: Vec<&FramePoint> = map_points.iter().filter(|p| p.gradient.norm_squared() >= g2).collect();
            if textured.len() > self.cfg.max_texture_points {
                // An even spread over the image rather than the strongest edges only.
                let step = textured.len() as f64 / self.cfg.max_texture_points as f64;
                textured = (0..self.cfg.max_texture_points).map(|k| textured[(k as f64 * step) as usize]).collect();
            }
            register_points.extend(textured.into_iter().copied());
        }
        Preprocessed { map_points, register_points, coarse_points }
    }
}

/// Sampled rows per band of [`first_pixel_per_voxel`]'s parallel pass.
const BAND_ROWS: usize = 16;

/// The pixels (indices, in raster order) that are the first, in raster order over the rows and
/// columns on `stride`, of their voxel of edge `1 / inv_voxel` metres among the points whose depth
/// is within `range` (metres). Bands of rows find their own first pixels in parallel; one pass over
/// the bands in order then keeps those whose voxel no earlier band holds, which is the same list
/// as one raster scan.
fn first_pixel_per_voxel(grid: &Grid, stride: usize, range: (f32, f32), inv_voxel: f32) -> Vec<usize> {
    let (w, h) = (grid.w, grid.h);
    let rows = h.div_ceil(stride);
    let bands: Vec<Vec<(VoxelKey, usize)>> = (0..rows.div_ceil(BAND_ROWS))
        .into_par_iter()
        .map(|b| {
            let mut seen: VoxelHashMap<()> = VoxelHashMap::default();
            // One voxel per eight sampled pixels, as the whole frame reserved before.
            seen.reserve(w * BAND_ROWS / (stride * 8));
            let mut first = Vec::with_capacity(seen.capacity());
            for r in b * BAND_ROWS..((b + 1) * BAND_ROWS).min(rows) {
                let v = r * stride;
                // Neighbouring pixels mostly fall in the same voxel: that one is already held.
                let mut last_key = None;
                for u in (0..w).step_by(stride) {
                    let i = v * w + u;
                    let Some(p) = grid.point(i) else { continue };
                    if !(p.z >= range.0 && p.z <= range.1) {
                        continue;
                    }
                    let key = voxel_key(&p, inv_voxel);
                    if last_key == Some(key) {
                        continue;
                    }
                    last_key = Some(key);
                    if seen.insert(key, ()).is_none() {
                        first.push((key, i));
                    }
                }
            }
            first
        })
        .collect();
    merge_bands(&bands)
}

/// The bands' first pixels, in band order, whose voxel no earlier band holds.
fn merge_bands(bands: &[Vec<(VoxelKey, usize)>]) -> Vec<usize> {
    let mut held: VoxelHashMap<()> = VoxelHashMap::default();
    held.reserve(bands.iter().map(Vec::len).sum());
    let mut picked = Vec::with_capacity(held.capacity());
    for &(key, i) in bands.iter().flatten() {
        if held.insert(key, ()).is_none() {
            picked.push(i);
        }
    }
    picked
}

/// One point per voxel of edge `voxel_m` (the first one met), KISS-ICP's `VoxelDownsample`.
pub fn downsample(points: &[FramePoint], voxel_m: f32) -> Vec<FramePoint> {
    let inv = 1.0 / voxel_m;
    let mut seen: VoxelHashMap<()> = VoxelHashMap::default();
    seen.reserve(points.len() / 4);
    points.iter().filter(|p| seen.insert(voxel_key(&p.position, inv), ()).is_none()).copied().collect()
}

/// Read access to the organised cloud with the derived per-pixel quantities.
struct Grid<'a> {
    cloud: &'a FusedCloud,
    /// Grey intensity per pixel, [0, 1].
    luma: &'a [f32],
    w: usize,
    h: usize,
}

impl<'a> Grid<'a> {
    /// The grid of `cloud`; `luma` (one value per pixel) may be empty when not `shading`, as
    /// only the intensities read it.
    fn new(cloud: &'a FusedCloud, luma: &'a [f32], shading: bool) -> Option<Self> {
        let (w, h) = (cloud.width as usize, cloud.height as usize);
        let n = w * h;
        let ok = n > 0
            && [cloud.position.len(), cloud.normal.len(), cloud.rgb.len(), cloud.temperature.len(), cloud.flags.len()]
                .iter()
                .all(|&l| l == n)
            && (luma.len() == n || (!shading && luma.is_empty()));
        ok.then_some(Grid { cloud, luma, w, h })
    }

    #[inline]
    fn point(&self, i: usize) -> Option<Vector3<f32>> {
        if self.cloud.flags[i] & flags::VALID_DEPTH == 0 {
            return None;
        }
        let [x, y, z] = self.cloud.position[i];
        (x.is_finite() && y.is_finite() && z.is_finite() && z > 0.0).then(|| Vector3::new(x, y, z))
    }

    /// Mean luma over the 3x3 neighbourhood of pixel (u, v) (clamped at the border).
    #[inline]
    fn intensity(&self, u: usize, v: usize) -> f32 {
        if u >= 1 && v >= 1 && u + 1 < self.w && v + 1 < self.h {
            // Interior: the nine pixels added in the same order as the general loop below.
            let i = (v - 1) * self.w + u - 1;
            let mut s = 0.0f32;
            for row in [i, i + self.w, i + 2 * self.w] {
                let r = &self.luma[row..row + 3];
                s += r[0];
                s += r[1];
                s += r[2];
            }
            return s / 9.0;
        }
        let (u0, u1) = (u.saturating_sub(1), (u + 1).min(self.w - 1));
        let (v0, v1) = (v.saturating_sub(1), (v + 1).min(self.h - 1));
        let mut s = 0.0;
        for vv in v0..=v1 {
            for l in &self.luma[vv * self.w + u0..=vv * self.w + u1] {
                s += l;
            }
        }
        s / ((v1 - v0 + 1) * (u1 - u0 + 1)) as f32
    }

    /// The neighbour `d` pixels away along (du, dv), if it is on a continuous surface.
    fn neighbour(&self, u: usize, v: usize, du: isize, dv: isize, z: f32, jump: f32) -> Option<(usize, usize, Vector3<f32>)> {
        let uu = u as isize + du;
        let vv = v as isize + dv;
        if uu < 0 || vv < 0 || uu >= self.w as isize || vv >= self.h as isize {
            return None;
        }
        let (uu, vv) = (uu as usize, vv as usize);
        let p = self.point(vv * self.w + uu)?;
        ((p.z - z).abs() <= jump * z).then_some((uu, vv, p))
    }

    /// The frame point of pixel `i`; `shading`: with its intensity and intensity/temperature
    /// gradients (else NaN intensity and zero gradients, and the image neighbours are looked up only
    /// when the cloud has no normal there).
    fn frame_point(&self, i: usize, step: usize, jump: f32, shading: bool) -> Option<FramePoint> {
        let p = self.point(i)?;
        let unshaded = |normal: Vector3<f32>| FramePoint {
            position: p,
            normal,
            intensity: f32::NAN,
            gradient: Vector3::zeros(),
            temperature: self.cloud.temperature[i],
            temperature_gradient: Vector3::zeros(),
        };
        if !shading {
            let normal = Vector3::from(self.cloud.normal[i]);
            if self.cloud.flags[i] & flags::HAS_NORMAL != 0 && normal.x.is_finite() {
                // The neighbours below serve only the gradients and a missing normal.
                return Some(unshaded(normal));
            }
        }
        let (u, v) = (i % self.w, i / self.w);
        let s = step as isize;
        let nb = [
            self.neighbour(u, v, s, 0, p.z, jump),
            self.neighbour(u, v, -s, 0, p.z, jump),
            self.neighbour(u, v, 0, s, p.z, jump),
            self.neighbour(u, v, 0, -s, p.z, jump),
        ];
        // Central differences where both sides exist, else one-sided.
        let diff = |a: Option<(usize, usize, Vector3<f32>)>,
                    b: Option<(usize, usize, Vector3<f32>)>|
         -> Option<((usize, usize, Vector3<f32>), (usize, usize, Vector3<f32>))> {
            match (a, b) {
                (Some(a), Some(b)) => Some((a, b)),
                (Some(a), None) => Some((a, (u, v, p))),
                (None, Some(b)) => Some(((u, v, p), b)),
                _ => None,
            }
        };
        let du = diff(nb[0], nb[1]);
        let dv = diff(nb[2], nb[3]);
        let mut normal = Vector3::from(self.cloud.normal[i]);
        let has_normal = self.cloud.flags[i] & flags::HAS_NORMAL != 0 && normal.x.is_finite();
        if !has_normal {
            normal = match (du, dv) {
                (Some((a, b)), Some((c, d))) => {
                    let n = (a.2 - b.2).cross(&(c.2 - d.2));
                    let len = n.norm();
                    if len > 0.0 {
                        let n = n / len;
                        if n.dot(&p) > 0.0 {
                            -n
                        } else {
                            n
                        }
                    } else {
                        Vector3::repeat(f32::NAN)
                    }
                }
                _ => Vector3::repeat(f32::NAN),
            };
        }
        if !shading {
            return Some(unshaded(normal));
        }
        let intensity = self.intensity(u, v);
        let temperature = self.cloud.temperature[i];
        let mut gradient = Vector3::zeros();
        let mut temperature_gradient = Vector3::zeros();
        if let (Some((a, b)), Some((c, d)), true) = (du, dv, normal.x.is_finite()) {
            let e1 = a.2 - b.2;
            let e2 = c.2 - d.2;
            let m = Matrix3::from_rows(&[e1.transpose(), e2.transpose(), normal.transpose()]);
            let det = m.determinant();
            if det.abs() > 0.1 * e1.norm() * e2.norm() {
                if let Some(mi) = m.try_inverse() {
                    let di1 = self.intensity(a.0, a.1) - self.intensity(b.0, b.1);
                    let di2 = self.intensity(c.0, c.1) - self.intensity(d.0, d.1);
                    gradient = mi * Vector3::new(di1, di2, 0.0);
                    if temperature.is_finite() {
                        let t = |q: (usize, usize, Vector3<f32>)| self.cloud.temperature[q.1 * self.w + q.0];
                        let (ta, tb, tc, td) = (t(a), t(b), t(c), t(d));
                        if ta.is_finite() && tb.is_finite() && tc.is_finite() && td.is_finite() {
                            temperature_gradient = mi * Vector3::new(ta - tb, tc - td, 0.0);
                        }
                    }
                }
            }
        }
        Some(FramePoint { position: p, normal, intensity, gradient, temperature, temperature_gradient })
    }
}
