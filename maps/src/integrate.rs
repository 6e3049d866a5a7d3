//! Integrating one fused frame into the map at a pose: every point with depth is moved into the
//! world frame, binned by block, and each touched block folds its points into its voxels once
//! per frame. Blocks are updated in parallel (rayon), each by exactly one task: no locks on the
//! hot path.

use nalgebra::Isometry3;
use rayon::prelude::*;
use registration::{flags, FusedCloud};

use crate::block::{Block, BlockIndex, MaskIter, BLOCK_SHIFT, BLOCK_VOXELS};
use crate::error::{MapError, Result};
use crate::hash::KeyMap;
use crate::map::VoxelMap;
use crate::voxel::{FrameSample, UpdateParams};

/// Largest cloud (points) the integrator takes: point indices are packed into 23 bits.
pub const MAX_CLOUD_POINTS: usize = 1 << 23;

/// What one integration did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct IntegrationStats {
    /// Points folded into voxels.
    pub points_integrated: usize,
    /// Points without depth, farther than `max_depth_m`, or outside the grid's range.
    pub points_skipped: usize,
    /// Voxels updated (each once).
    pub voxels_updated: usize,
    /// Blocks touched.
    pub blocks_touched: usize,
}

/// The rigid transform of one frame, as f32 rows, plus what binning needs.
#[derive(Clone, Copy)]
struct Xf {
    r: [[f32; 3]; 3],
    t: [f32; 3],
    inv_s: f32,
    max_depth: f32,
}

impl Xf {
    #[inline]
    fn point(&self, p: [f32; 3]) -> [f32; 3] {
        let r = &self.r;
        [
            r[0][0] * p[0] + r[0][1] * p[1] + r[0][2] * p[2] + self.t[0],
            r[1][0] * p[0] + r[1][1] * p[1] + r[1][2] * p[2] + self.t[1],
            r[2][0] * p[0] + r[2][1] * p[1] + r[2][2] * p[2] + self.t[2],
        ]
    }
    #[inline]
    fn vector(&self, n: [f32; 3]) -> [f32; 3] {
        let r = &self.r;
        [
            r[0][0] * n[0] + r[0][1] * n[1] + r[0][2] * n[2],
            r[1][0] * n[0] + r[1][1] * n[1] + r[1][2] * n[2],
            r[2][0] * n[0] + r[2][1] * n[1] + r[2][2] * n[2],
        ]
    }
    /// Voxel-grid coordinates (continuous, voxel units) of an RGB-frame point, or None to skip it.
    #[inline]
    fn grid(&self, p: [f32; 3]) -> Option<[f32; 3]> {
        if !(p[2] > 0.0 && p[2] <= self.max_depth) || !p[0].is_finite() || !p[1].is_finite() {
            return None;
        }
        let w = self.point(p);
        let g = [w[0] * self.inv_s, w[1] * self.inv_s, w[2] * self.inv_s];
        const LIMIT: f32 = (1u32 << 28) as f32;
        if g.iter().all(|c| c.abs() < LIMIT) {
            Some(g)
        } else {
            None
        }
    }
}

/// Folds fused clouds into a [`VoxelMap`].
#[derive(Debug, Default)]
pub struct Integrator {
    chunk_bins: Vec<Vec<(BlockIndex, Vec<u32>)>>,
}

impl Integrator {
    /// A new integrator (it keeps scratch buffers between frames).
    pub fn new() -> Self {
        Integrator::default()
    }

    /// Integrates `cloud` (RGB camera frame) at pose `world_from_rgb`; voxel times are the cloud's
    /// stamp relative to the map's start (set by the first frame).
    pub fn integrate(&mut self, map: &mut VoxelMap, cloud: &FusedCloud, world_from_rgb: &Isometry3<f64>) -> Result<IntegrationStats> {
        check_cloud(cloud)?;
        let m = world_from_rgb.to_homogeneous();
        if m.iter().any(|v| !v.is_finite()) {
            return Err(MapError::BadPose { name: "world_from_rgb".into() });
        }
        if map.meta.start_stamp_ns.is_none() {
            map.meta.start_stamp_ns = Some(cloud.stamp.0);
        }
        let t_s = map.seconds_since_start(cloud.stamp) as f32;
        let cfg = map.meta.config.clone();
        let xf = Xf {
            r: [[m[(0, 0)] as f32, m[(0, 1)] as f32, m[(0, 2)] as f32], [m[(1, 0)] as f32, m[(1, 1)] as f32, m[(1, 2)] as f32], [m[(2, 0)] as f32, m[(2, 1)] as f32, m[(2, 2)] as f32]],
            t: [m[(0, 3)] as f32, m[(1, 3)] as f32, m[(2, 3)] as f32],
            inv_s: 1.0 / map.voxel_size(),
            max_depth: cfg.max_depth_m,
        };
        let params = UpdateParams { recency_time_constant_s: cfg.recency_time_constant_s, vote_fraction: cfg.vote_fraction };

        // 1. Bin the points by block, in parallel over chunks of the image.
        let n = cloud.len();
        let chunks = (rayon::current_num_threads() * 2).clamp(1, 64);
        let chunk_len = n.div_ceil(chunks).max(1);
        let mut chunk_bins = std::mem::take(&mut self.chunk_bins);
        chunk_bins.resize_with(n.div_ceil(chunk_len), Vec::new);
        chunk_bins.par_iter_mut().enumerate().for_each(|(c, bins)| {
            bins.clear();
            let start = c * chunk_len;
            bin_points(cloud, &xf, start, (start + chunk_len).min(n), bins);
        });

        // 2. Merge the chunks' bins per block (allocating blocks first, serially).
        let mut slot_of: KeyMap<usize, usize> = KeyMap::default();
        let mut work: Vec<(usize, BlockIndex, Vec<u32>)> = Vec::new();
        for bins in chunk_bins.iter_mut() {
            for (key, list) in bins.drain(..) {
                let slot = map.block_slot(key);
                match slot_of.get(&slot) {
                    Some(&w) => work[w].2.extend_from_slice(&list),
                    None => {
                        slot_of.insert(slot, work.len());
                        work.push((slot, key, list));
                    }
                }
            }
        }
        self.chunk_bins = chunk_bins;
        work.sort_unstable_by_key(|w| w.0);

        // 3. Hand each touched block to exactly one task.
        let mut jobs: Vec<(&mut Block, BlockIndex, Vec<u32>)> = Vec::with_capacity(work.len());
        let mut work_iter = work.into_iter().peekable();
        for (slot, block) in map.blocks.iter_mut().enumerate() {
            match work_iter.peek() {
                Some(w) if w.0 == slot => {
                    if let Some((_, key, list)) = work_iter.next() {
                        jobs.push((block, key, list));
                    }
                }
                Some(_) => {}
                None => break,
            }
        }
        let blocks_touched = jobs.len();
        let (points, voxels) = jobs
            .into_par_iter()
            .map_init(Scratch::default, |scratch, (block, key, list)| integrate_block(block, key, &list, cloud, &xf, &params, t_s, scratch))
            .reduce(|| (0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
        map.meta.frames_integrated += 1;
        Ok(IntegrationStats { points_integrated: points, points_skipped: n - points, voxels_updated: voxels, blocks_touched })
    }
}

fn check_cloud(c: &FusedCloud) -> Result<()> {
    let n = c.width as usize * c.height as usize;
    let bad = |reason: String| Err(MapError::BadCloud { stamp: c.stamp, reason });
    if n > MAX_CLOUD_POINTS {
        return bad(format!("{} points is more than the {MAX_CLOUD_POINTS} the integrator takes", n));
    }
    for (name, len) in [
        ("position", c.position.len()),
        ("normal", c.normal.len()),
        ("rgb", c.rgb.len()),
        ("temperature", c.temperature.len()),
        ("uv", c.uv.len()),
        ("uv_score", c.uv_score.len()),
        ("flags", c.flags.len()),
    ] {
        if len != n {
            return bad(format!("field `{name}` has {len} entries, the {}x{} grid needs {n}", c.width, c.height));
        }
    }
    Ok(())
}

/// Bins points `start..end` by block: one list of (point index << 9 | local voxel index) per block.
fn bin_points(cloud: &FusedCloud, xf: &Xf, start: usize, end: usize, bins: &mut Vec<(BlockIndex, Vec<u32>)>) {
    let mut lookup: KeyMap<BlockIndex, usize> = KeyMap::default();
    let mut last: Option<(BlockIndex, usize)> = None;
    for i in start..end {
        if cloud.flags[i] & flags::VALID_DEPTH == 0 {
            continue;
        }
        let Some(g) = xf.grid(cloud.position[i]) else { continue };
        let v = [g[0].floor() as i32, g[1].floor() as i32, g[2].floor() as i32];
        let key = [v[0] >> BLOCK_SHIFT, v[1] >> BLOCK_SHIFT, v[2] >> BLOCK_SHIFT];
        let local = ((v[0] & 7) | ((v[1] & 7) << 3) | ((v[2] & 7) << 6)) as u32;
        let b = match last {
            Some((k, b)) if k == key => b,
            _ => {
                let b = *lookup.entry(key).or_insert_with(|| {
                    bins.push((key, Vec::new()));
                    bins.len() - 1
                });
                last = Some((key, b));
                b
            }
        };
        bins[b].1.push((i as u32) << 9 | local);
    }
}

#[derive(Default)]
struct Scratch {
    counts: Vec<u32>,
    order: Vec<u32>,
}

/// Folds one block's points into its voxels; returns (points, voxels updated).
fn integrate_block(block: &mut Block, key: BlockIndex, list: &[u32], cloud: &FusedCloud, xf: &Xf, params: &UpdateParams, t_s: f32, s: &mut Scratch) -> (usize, usize) {
    // Counting sort by local voxel index.
    s.counts.clear();
    s.counts.resize(BLOCK_VOXELS + 1, 0);
    let mut add = [0u64; 8];
    for &e in list {
        let l = (e & 511) as usize;
        s.counts[l + 1] += 1;
        add[l >> 6] |= 1 << (l & 63);
    }
    for l in 0..BLOCK_VOXELS {
        s.counts[l + 1] += s.counts[l];
    }
    s.order.clear();
    s.order.resize(list.len(), 0);
    {
        let mut next = s.counts.clone();
        for &e in list {
            let l = (e & 511) as usize;
            s.order[next[l] as usize] = e >> 9;
            next[l] += 1;
        }
    }
    block.occupy(&add);
    let base = [key[0] << BLOCK_SHIFT, key[1] << BLOCK_SHIFT, key[2] << BLOCK_SHIFT];
    let mut voxels = 0;
    for local in MaskIter::new(add) {
        let l = local as usize;
        let pts = &s.order[s.counts[l] as usize..s.counts[l + 1] as usize];
        let corner = [(base[0] | (l as i32 & 7)) as f32, (base[1] | ((l as i32 >> 3) & 7)) as f32, (base[2] | ((l as i32 >> 6) & 7)) as f32];
        let sample = frame_sample(pts, cloud, xf, corner);
        let seed = (key[0] as u32 as u64) ^ ((key[1] as u32 as u64) << 21) ^ ((key[2] as u32 as u64) << 42) ^ ((local as u64) << 52);
        if let Some(v) = block.get_mut(local) {
            v.update(&sample, t_s, params, seed);
            voxels += 1;
        }
    }
    (list.len(), voxels)
}

/// Aggregates one frame's points of one voxel (whose minimum corner is `corner`, voxel units).
#[inline]
fn frame_sample(pts: &[u32], cloud: &FusedCloud, xf: &Xf, corner: [f32; 3]) -> FrameSample {
    let mut s = FrameSample { points: pts.len() as u32, uv_score_max: f32::NEG_INFINITY, ..Default::default() };
    for &i in pts {
        let i = i as usize;
        let f = cloud.flags[i];
        if let Some(g) = xf.grid(cloud.position[i]) {
            for k in 0..3 {
                s.offset_sum[k] += g[k] - corner[k];
            }
        }
        if f & flags::HAS_NORMAL != 0 {
            let n = cloud.normal[i];
            if n.iter().all(|c| c.is_finite()) {
                let w = xf.vector(n);
                s.normal_points += 1;
                for k in 0..3 {
                    s.normal_sum[k] += w[k];
                }
            }
        }
        let c = cloud.rgb[i];
        for k in 0..3 {
            s.rgb_sum[k] += c[k] as f32;
        }
        let t = cloud.temperature[i];
        if f & flags::SEEN_THERMAL != 0 && t.is_finite() {
            s.thermal_points += 1;
            s.temperature_sum += t as f64;
            s.hot_points += (f & flags::HOT != 0) as u32;
        }
        let (u, sc) = (cloud.uv[i], cloud.uv_score[i]);
        if f & flags::SEEN_UV != 0 && sc.is_finite() {
            s.uv_points += 1;
            s.uv_sum += if u.is_finite() { u as f64 } else { 0.0 };
            s.uv_score_sum += sc as f64;
            s.uv_score_max = s.uv_score_max.max(sc);
            s.highlight_points += (f & flags::UV_HIGHLIGHT != 0) as u32;
        }
    }
    if s.uv_points == 0 {
        s.uv_score_max = 0.0;
    }
    s
}
