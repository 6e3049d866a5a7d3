//! Integrating one fused frame into the map at a pose: every point with depth is moved into the
//! world frame and binned into runs of consecutive points that share a voxel, the runs are
//! grouped by block, and each touched block folds its runs into its voxels once per frame.
//! Blocks are updated in parallel (rayon), each by exactly one task: no locks on the hot path.

use std::ops::Range;

use nalgebra::Isometry3;
use rayon::prelude::*;
use registration::{flags, FusedCloud};

use crate::block::{Block, BlockIndex, MaskIter, BLOCK_SHIFT, BLOCK_VOXELS};
use crate::error::{MapError, Result};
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
    /// Rotation world_from_rgb (for normals).
    r: [[f32; 3]; 3],
    /// Rotation divided by the voxel size: RGB-frame metres to world voxel units.
    g: [[f32; 3]; 3],
    /// Translation divided by the voxel size, voxel units.
    gt: [f32; 3],
    /// Points farther than this (RGB-frame z, metres) are skipped.
    max_depth: f32,
}

/// Grid coordinates must stay below this magnitude (voxel units) for the i32 block keys.
const LIMIT: f32 = (1u32 << 28) as f32;

impl Xf {
    /// Voxel-grid coordinates (continuous, voxel units) of an RGB-frame point, or None to skip it.
    #[inline(always)]
    fn grid(&self, p: [f32; 3]) -> Option<[f32; 3]> {
        if !(p[2] > 0.0 && p[2] <= self.max_depth) {
            return None;
        }
        // A NaN or infinite x or y makes g NaN or infinite, which the range test below rejects.
        let r = &self.g;
        let g = [
            r[0][0] * p[0] + r[0][1] * p[1] + r[0][2] * p[2] + self.gt[0],
            r[1][0] * p[0] + r[1][1] * p[1] + r[1][2] * p[2] + self.gt[1],
            r[2][0] * p[0] + r[2][1] * p[1] + r[2][2] * p[2] + self.gt[2],
        ];
        if g[0].abs() < LIMIT && g[1].abs() < LIMIT && g[2].abs() < LIMIT {
            Some(g)
        } else {
            None
        }
    }
}

/// `r * n` for a 3x3 row-major rotation.
#[inline]
fn rotate(r: &[[f32; 3]; 3], n: [f32; 3]) -> [f32; 3] {
    [
        r[0][0] * n[0] + r[0][1] * n[1] + r[0][2] * n[2],
        r[1][0] * n[0] + r[1][1] * n[1] + r[1][2] * n[2],
        r[2][0] * n[0] + r[2][1] * n[1] + r[2][2] * n[2],
    ]
}

/// Points per binning chunk: fixed, so the work split never depends on the thread count.
const CHUNK: usize = 8192;
/// log2 of [`CHUNK`]: a run's global id is `chunk << CHUNK_SHIFT | index in chunk`.
const CHUNK_SHIFT: u32 = 13;
/// Slot marker: the run's block did not exist when it was binned (resolved before the fold).
const MISSING: u32 = u32::MAX;

/// 1.5 * 2^23: adding it to an f32 of magnitude below 2^22 rounds it to an integer held in the
/// low mantissa bits.
const ROUND_MAGIC: f32 = 12_582_912.0;
/// Grid coordinates below this magnitude take the branch-free floor.
const FAST_LIMIT: f32 = (1u32 << 22) as f32;

/// `x.floor() as i32` for |x| < 2^28 without the libm call (`floor` is not inlined without
/// SSE4.1) and, below 2^22, without the saturating float-to-int cast either: the rounding
/// trick gives round(x) from the bits, then one comparison turns it into floor(x).
#[inline(always)]
fn floor_i32(x: f32) -> i32 {
    if x.abs() < FAST_LIMIT {
        let r = ((x + ROUND_MAGIC).to_bits() as i32).wrapping_sub(ROUND_MAGIC.to_bits() as i32);
        r - ((r as f32) > x) as i32
    } else {
        let t = x as i32;
        t - ((t as f32) > x) as i32
    }
}

/// The sums of one run of consecutive points (image order, inside one chunk) that fell into
/// the same voxel: pixels next to each other usually do, so the per-block fold reads one
/// record per run instead of seven arrays per point.
#[derive(Debug, Clone, Copy, Default)]
struct Run {
    /// Slot of the voxel's block in the map (or MISSING until resolved).
    slot: u32,
    /// Local index of the voxel inside its block.
    local: u16,
    /// Points in the run (a chunk has at most 8192).
    points: u16,
    /// Sum of the points' offsets from the voxel's minimum corner, voxel units.
    offset_sum: [f32; 3],
    /// Sum of the usable unit normals, RGB camera frame.
    normal_sum: [f32; 3],
    /// Points with a usable normal.
    normal_points: u16,
    /// Points the thermal camera observed.
    thermal_points: u16,
    /// Of those, points flagged HOT.
    hot_points: u16,
    /// Points the UV camera observed.
    uv_points: u16,
    /// Of those, points flagged UV_HIGHLIGHT.
    highlight_points: u16,
    /// Sum of the RGB colours.
    rgb_sum: [u32; 3],
    /// Sum of the observed temperatures, kelvin.
    temperature_sum: f64,
    /// Sum of the observed UV intensities.
    uv_sum: f32,
    /// Sum of the observed UV scores.
    uv_score_sum: f32,
    /// Largest observed UV score (-inf when none).
    uv_score_max: f32,
}

/// One chunk's binning output, kept between frames.
#[derive(Debug, Default)]
struct ChunkRuns {
    /// The chunk's runs in image order.
    runs: Vec<Run>,
    /// Runs whose block is not in the map yet: (index in `runs`, block key), in image order.
    missing: Vec<(u32, BlockIndex)>,
    /// Points of the chunk not integrated.
    skipped: u32,
}

/// Folds fused clouds into a [`VoxelMap`].
#[derive(Debug, Default)]
pub struct Integrator {
    /// Per chunk of [`CHUNK`] points: its runs, kept between frames.
    chunks: Vec<ChunkRuns>,
    /// Per block slot: this frame's run count, then the write cursor (zero outside a frame).
    slot_count: Vec<u32>,
    /// Touched block slots, ascending, with the start of their runs in `order`.
    touched: Vec<(u32, u32)>,
    /// Global run ids grouped by block (in `touched` order), in image order within a block.
    order: Vec<u32>,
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
        let cfg = &map.meta.config;
        let inv_s = 1.0 / map.voxel_size() as f64;
        let xf = Xf {
            r: [
                [m[(0, 0)] as f32, m[(0, 1)] as f32, m[(0, 2)] as f32],
                [m[(1, 0)] as f32, m[(1, 1)] as f32, m[(1, 2)] as f32],
                [m[(2, 0)] as f32, m[(2, 1)] as f32, m[(2, 2)] as f32],
            ],
            g: [
                [(m[(0, 0)] * inv_s) as f32, (m[(0, 1)] * inv_s) as f32, (m[(0, 2)] * inv_s) as f32],
                [(m[(1, 0)] * inv_s) as f32, (m[(1, 1)] * inv_s) as f32, (m[(1, 2)] * inv_s) as f32],
                [(m[(2, 0)] * inv_s) as f32, (m[(2, 1)] * inv_s) as f32, (m[(2, 2)] * inv_s) as f32],
            ],
            gt: [(m[(0, 3)] * inv_s) as f32, (m[(1, 3)] * inv_s) as f32, (m[(2, 3)] * inv_s) as f32],
            max_depth: cfg.max_depth_m,
        };
        let params = UpdateParams { recency_time_constant_s: cfg.recency_time_constant_s, vote_fraction: cfg.vote_fraction };
        let n = cloud.len();

        // 1. Transform and bin every point, in parallel over fixed chunks, into runs of
        //    consecutive points in one voxel; blocks are looked up read-only and the ones not
        //    in the map yet are noted.
        let chunks = n.div_ceil(CHUNK);
        self.chunks.resize_with(chunks, ChunkRuns::default);
        let index = &map.index;
        self.chunks[..chunks].par_iter_mut().enumerate().for_each(|(c, out)| {
            let range = c * CHUNK..((c + 1) * CHUNK).min(n);
            bin_chunk(cloud, &xf, range, |key| index.get(&key).copied(), out);
        });

        // 2. Allocate the new blocks in a short sequential step (chunk order: deterministic)
        //    and give their runs the slots.
        for ch in &mut self.chunks[..chunks] {
            for &(r, key) in &ch.missing {
                let slot = map.block_slot(key) as u32;
                if let Some(run) = ch.runs.get_mut(r as usize) {
                    run.slot = slot;
                }
            }
        }

        // 3. Group the runs by block: a counting sort over the touched slots.
        self.slot_count.resize(map.blocks.len(), 0);
        self.touched.clear();
        let mut runs = 0usize;
        let mut skipped = 0usize;
        for ch in &self.chunks[..chunks] {
            skipped += ch.skipped as usize;
            runs += ch.runs.len();
            for run in &ch.runs {
                let c = &mut self.slot_count[run.slot as usize];
                if *c == 0 {
                    self.touched.push((run.slot, 0));
                }
                *c += 1;
            }
        }
        self.touched.sort_unstable();
        let mut start = 0u32;
        for t in self.touched.iter_mut() {
            t.1 = start;
            let c = &mut self.slot_count[t.0 as usize];
            start += *c;
            *c = t.1;
        }
        self.order.resize(runs, 0);
        for (ci, ch) in self.chunks[..chunks].iter().enumerate() {
            for (j, run) in ch.runs.iter().enumerate() {
                let c = &mut self.slot_count[run.slot as usize];
                self.order[*c as usize] = ((ci as u32) << CHUNK_SHIFT) | j as u32;
                *c += 1;
            }
        }
        for &(s, _) in &self.touched {
            self.slot_count[s as usize] = 0;
        }

        // 4. Hand each touched block to exactly one task.
        let mut jobs: Vec<(&mut Block, BlockIndex, &[u32])> = Vec::with_capacity(self.touched.len());
        let mut blocks = map.blocks.iter_mut().zip(map.keys.iter());
        let mut at = 0usize;
        for (k, &(s, begin)) in self.touched.iter().enumerate() {
            let end = self.touched.get(k + 1).map_or(runs, |t| t.1 as usize);
            // `nth` on a slice iterator skips in O(1).
            if let Some((block, key)) = blocks.nth(s as usize - at) {
                jobs.push((block, *key, &self.order[begin as usize..end]));
            }
            at = s as usize + 1;
        }
        let blocks_touched = jobs.len();
        let all = &self.chunks[..chunks];
        let r = &xf.r;
        let voxels = jobs
            .into_par_iter()
            .map(|(block, key, ids)| SCRATCH.with(|s| integrate_block(block, key, ids, all, r, &params, t_s, &mut s.borrow_mut())))
            .sum();
        map.meta.frames_integrated += 1;
        Ok(IntegrationStats { points_integrated: n - skipped, points_skipped: skipped, voxels_updated: voxels, blocks_touched })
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

/// Bins the points `range` of `cloud` into `out`: runs of consecutive points in one voxel, each
/// with its block's slot from `lookup`; runs of blocks `lookup` does not know get MISSING and
/// are listed in `out.missing`.
fn bin_chunk(cloud: &FusedCloud, xf: &Xf, range: Range<usize>, lookup: impl Fn(BlockIndex) -> Option<u32>, out: &mut ChunkRuns) {
    out.runs.clear();
    out.missing.clear();
    let (a, b) = (range.start, range.end);
    let (Some(flags), Some(position), Some(normal), Some(rgb), Some(temperature), Some(uv), Some(uv_score)) = (
        cloud.flags.get(a..b),
        cloud.position.get(a..b),
        cloud.normal.get(a..b),
        cloud.rgb.get(a..b),
        cloud.temperature.get(a..b),
        cloud.uv.get(a..b),
        cloud.uv_score.get(a..b),
    ) else {
        // check_cloud has verified every field's length; nothing to bin otherwise.
        out.skipped = (b - a) as u32;
        return;
    };
    let mut integrated = 0u32;
    let mut cur = Run::default();
    let mut cur_key: Option<BlockIndex> = None;
    let mut last_block: Option<(BlockIndex, u32)> = None;
    for j in 0..flags.len() {
        let f = flags[j];
        if f & flags::VALID_DEPTH == 0 {
            continue;
        }
        let Some(g) = xf.grid(position[j]) else { continue };
        let v = [floor_i32(g[0]), floor_i32(g[1]), floor_i32(g[2])];
        let key = [v[0] >> BLOCK_SHIFT, v[1] >> BLOCK_SHIFT, v[2] >> BLOCK_SHIFT];
        let local = ((v[0] & 7) | ((v[1] & 7) << 3) | ((v[2] & 7) << 6)) as u16;
        if cur_key != Some(key) || cur.local != local {
            if cur_key.is_some() {
                out.runs.push(cur);
            }
            let slot = match last_block {
                Some((k, s)) if k == key => s,
                _ => {
                    let s = lookup(key).unwrap_or(MISSING);
                    last_block = Some((key, s));
                    s
                }
            };
            if slot == MISSING {
                out.missing.push((out.runs.len() as u32, key));
            }
            cur = Run { slot, local, uv_score_max: f32::NEG_INFINITY, ..Run::default() };
            cur_key = Some(key);
        }
        integrated += 1;
        cur.points += 1;
        cur.offset_sum[0] += g[0] - v[0] as f32;
        cur.offset_sum[1] += g[1] - v[1] as f32;
        cur.offset_sum[2] += g[2] - v[2] as f32;
        if f & flags::HAS_NORMAL != 0 {
            let n = normal[j];
            if n[0].is_finite() && n[1].is_finite() && n[2].is_finite() {
                cur.normal_points += 1;
                cur.normal_sum[0] += n[0];
                cur.normal_sum[1] += n[1];
                cur.normal_sum[2] += n[2];
            }
        }
        let c = rgb[j];
        cur.rgb_sum[0] += c[0] as u32;
        cur.rgb_sum[1] += c[1] as u32;
        cur.rgb_sum[2] += c[2] as u32;
        let t = temperature[j];
        if f & flags::SEEN_THERMAL != 0 && t.is_finite() {
            cur.thermal_points += 1;
            cur.temperature_sum += t as f64;
            cur.hot_points += (f & flags::HOT != 0) as u16;
        }
        let sc = uv_score[j];
        if f & flags::SEEN_UV != 0 && sc.is_finite() {
            let u = uv[j];
            cur.uv_points += 1;
            cur.uv_sum += if u.is_finite() { u } else { 0.0 };
            cur.uv_score_sum += sc;
            cur.uv_score_max = cur.uv_score_max.max(sc);
            cur.highlight_points += (f & flags::UV_HIGHLIGHT != 0) as u16;
        }
    }
    if cur_key.is_some() {
        out.runs.push(cur);
    }
    out.skipped = flags.len() as u32 - integrated;
}

thread_local! {
    /// Per-thread per-voxel frame aggregates of the block being integrated (512 entries).
    static SCRATCH: std::cell::RefCell<Vec<FrameSample>> = std::cell::RefCell::new(vec![FrameSample::default(); BLOCK_VOXELS]);
}

/// Folds one block's runs (global run ids, in image order) into its voxels; returns the voxels updated.
#[allow(clippy::too_many_arguments)]
fn integrate_block(
    block: &mut Block,
    key: BlockIndex,
    ids: &[u32],
    chunks: &[ChunkRuns],
    world_from_rgb: &[[f32; 3]; 3],
    params: &UpdateParams,
    t_s: f32,
    scratch: &mut [FrameSample],
) -> usize {
    let mut add = [0u64; 8];
    for &id in ids {
        let Some(run) = chunks.get((id >> CHUNK_SHIFT) as usize).and_then(|c| c.runs.get((id & (CHUNK as u32 - 1)) as usize)) else {
            continue;
        };
        let l = run.local as usize;
        let Some(s) = scratch.get_mut(l) else { continue };
        let (w, b) = (l >> 6, 1u64 << (l & 63));
        if add[w] & b == 0 {
            add[w] |= b;
            *s = FrameSample { uv_score_max: f32::NEG_INFINITY, ..Default::default() };
        }
        fold(s, run);
    }
    block.occupy(&add);
    let mut voxels = 0;
    for local in MaskIter::new(add) {
        let s = &mut scratch[local as usize];
        if s.uv_points == 0 {
            s.uv_score_max = 0.0;
        }
        // Normals were summed in the RGB frame: one rotation per voxel.
        s.normal_sum = rotate(world_from_rgb, s.normal_sum);
        let seed = (key[0] as u32 as u64) ^ ((key[1] as u32 as u64) << 21) ^ ((key[2] as u32 as u64) << 42) ^ ((local as u64) << 52);
        if let Some(v) = block.get_mut(local) {
            v.update(s, t_s, params, seed);
            voxels += 1;
        }
    }
    voxels
}

/// Adds one run's sums to its voxel's frame aggregate.
#[inline]
fn fold(s: &mut FrameSample, r: &Run) {
    s.points += r.points as u32;
    for k in 0..3 {
        s.offset_sum[k] += r.offset_sum[k];
        s.normal_sum[k] += r.normal_sum[k];
        s.rgb_sum[k] += r.rgb_sum[k] as f32;
    }
    s.normal_points += r.normal_points as u32;
    s.thermal_points += r.thermal_points as u32;
    s.temperature_sum += r.temperature_sum;
    s.hot_points += r.hot_points as u32;
    s.uv_points += r.uv_points as u32;
    s.uv_sum += r.uv_sum as f64;
    s.uv_score_sum += r.uv_score_sum as f64;
    s.uv_score_max = s.uv_score_max.max(r.uv_score_max);
    s.highlight_points += r.highlight_points as u32;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floor_matches_std_across_the_grid_range() {
        let mut xs = vec![0.0f32, -0.0, 0.5, -0.5, 1.0, -1.0, 0.999_999_9, -0.999_999_9, 4_194_303.5, -4_194_303.5, 4_194_304.0, -4_194_305.0];
        xs.extend([1.0e7f32, -1.0e7, 2.6e8, -2.6e8, 123.456, -123.456, 1e-30, -1e-30]);
        let mut x = -5000.0f32;
        while x < 5000.0 {
            xs.push(x);
            x += 0.013_7;
        }
        for x in xs {
            assert_eq!(floor_i32(x), x.floor() as i32, "floor({x})");
        }
    }
}
