//! Integrating one fused frame into the map at a pose: every point with depth is moved into the
//! world frame, binned by block, and each touched block folds its points into its voxels once
//! per frame. Blocks are updated in parallel (rayon), each by exactly one task: no locks on the
//! hot path.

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

/// Points per binning chunk: fixed, so the work split never depends on the thread count.
const CHUNK: usize = 8192;
/// Slot marker: the point is not integrated.
const SKIP: u32 = u32::MAX;
/// Slot marker: the point's block did not exist when the point was binned.
const MISSING: u32 = u32::MAX - 1;

/// `x.floor() as i32` for |x| < 2^28 without the libm call (`floor` is not inlined without SSE4.1).
#[inline]
fn floor_i32(x: f32) -> i32 {
    let t = x as i32;
    t - ((t as f32) > x) as i32
}

/// Folds fused clouds into a [`VoxelMap`].
#[derive(Debug, Default)]
pub struct Integrator {
    /// Per point: the slot of its block in the map (or SKIP / MISSING), kept between frames.
    point_slot: Vec<u32>,
    /// Per point: its voxel's local index inside the block.
    point_local: Vec<u16>,
    /// Per chunk: keys of blocks not yet in the map, in first-seen order (may repeat).
    chunk_missing: Vec<Vec<BlockIndex>>,
    /// Per block slot: this frame's point count, then the write cursor (zero outside a frame).
    slot_count: Vec<u32>,
    /// Touched block slots, ascending, with the start of their points in `order`.
    touched: Vec<(u32, u32)>,
    /// Point indices grouped by block (in `touched` order), ascending within a block.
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
        let xf = Xf {
            r: [
                [m[(0, 0)] as f32, m[(0, 1)] as f32, m[(0, 2)] as f32],
                [m[(1, 0)] as f32, m[(1, 1)] as f32, m[(1, 2)] as f32],
                [m[(2, 0)] as f32, m[(2, 1)] as f32, m[(2, 2)] as f32],
            ],
            t: [m[(0, 3)] as f32, m[(1, 3)] as f32, m[(2, 3)] as f32],
            inv_s: 1.0 / map.voxel_size(),
            max_depth: cfg.max_depth_m,
        };
        let params = UpdateParams { recency_time_constant_s: cfg.recency_time_constant_s, vote_fraction: cfg.vote_fraction };
        let n = cloud.len();

        // 1. Transform and bin every point, in parallel over fixed chunks: its block's slot
        //    (looked up read-only) and its local voxel; blocks not in the map yet are noted.
        self.point_slot.resize(n, SKIP);
        self.point_local.resize(n, 0);
        let chunks = n.div_ceil(CHUNK);
        self.chunk_missing.resize_with(chunks, Vec::new);
        let index = &map.index;
        self.point_slot[..n]
            .par_chunks_mut(CHUNK)
            .zip(self.point_local[..n].par_chunks_mut(CHUNK))
            .zip(self.chunk_missing.par_iter_mut())
            .enumerate()
            .for_each(|(c, ((slots, locals), missing))| {
                missing.clear();
                bin_points(cloud, &xf, c * CHUNK, slots, locals, |key| index.get(&key).copied(), Some(missing));
            });

        // 2. Allocate the new blocks in a short sequential step (chunk order: deterministic),
        //    then resolve the points that were waiting for them.
        let mut any_missing = false;
        for missing in &self.chunk_missing[..chunks] {
            for &key in missing {
                map.block_slot(key);
                any_missing = true;
            }
        }
        if any_missing {
            let index = &map.index;
            self.point_slot[..n].par_chunks_mut(CHUNK).zip(self.point_local[..n].par_chunks_mut(CHUNK)).enumerate().for_each(
                |(c, (slots, locals))| {
                    if slots.contains(&MISSING) {
                        bin_points(cloud, &xf, c * CHUNK, slots, locals, |key| index.get(&key).copied(), None);
                    }
                },
            );
        }

        // 3. Group the point indices by block: a counting sort over the touched slots.
        let slots = &self.point_slot[..n];
        self.slot_count.resize(map.blocks.len(), 0);
        self.touched.clear();
        let mut points = 0usize;
        for &s in slots {
            if s < MISSING {
                let c = &mut self.slot_count[s as usize];
                if *c == 0 {
                    self.touched.push((s, 0));
                }
                *c += 1;
                points += 1;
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
        self.order.resize(points, 0);
        for (i, &s) in slots.iter().enumerate() {
            if s < MISSING {
                let c = &mut self.slot_count[s as usize];
                self.order[*c as usize] = i as u32;
                *c += 1;
            }
        }
        for &(s, _) in &self.touched {
            self.slot_count[s as usize] = 0;
        }

        // 4. Hand each touched block to exactly one task.
        let mut jobs: Vec<(&mut Block, BlockIndex, &[u32])> = Vec::with_capacity(self.touched.len());
        let mut next = self.touched.iter().peekable();
        for (slot, (block, key)) in map.blocks.iter_mut().zip(map.keys.iter()).enumerate() {
            match next.peek() {
                Some(&&(s, begin)) if s as usize == slot => {
                    next.next();
                    let end = next.peek().map_or(points, |t| t.1 as usize);
                    jobs.push((block, *key, &self.order[begin as usize..end]));
                }
                Some(_) => {}
                None => break,
            }
        }
        let blocks_touched = jobs.len();
        let locals = &self.point_local[..n];
        let voxels = jobs
            .into_par_iter()
            .map(|(block, key, pts)| {
                SCRATCH.with(|s| integrate_block(block, key, pts, locals, cloud, &xf, &params, t_s, &mut s.borrow_mut()))
            })
            .sum();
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

/// Bins the points `start..start + slots.len()`: the slot of each point's block (from `lookup`),
/// SKIP for points not integrated, MISSING for blocks `lookup` does not know (their keys go to
/// `missing`); with `missing` None only MISSING entries are revisited.
fn bin_points(
    cloud: &FusedCloud,
    xf: &Xf,
    start: usize,
    slots: &mut [u32],
    locals: &mut [u16],
    lookup: impl Fn(BlockIndex) -> Option<u32>,
    mut missing: Option<&mut Vec<BlockIndex>>,
) {
    let mut last: Option<(BlockIndex, u32)> = None;
    for (j, (slot, local)) in slots.iter_mut().zip(locals.iter_mut()).enumerate() {
        if missing.is_none() && *slot != MISSING {
            continue;
        }
        let i = start + j;
        *slot = SKIP;
        if cloud.flags[i] & flags::VALID_DEPTH == 0 {
            continue;
        }
        let Some(g) = xf.grid(cloud.position[i]) else { continue };
        let v = [floor_i32(g[0]), floor_i32(g[1]), floor_i32(g[2])];
        let key = [v[0] >> BLOCK_SHIFT, v[1] >> BLOCK_SHIFT, v[2] >> BLOCK_SHIFT];
        *local = ((v[0] & 7) | ((v[1] & 7) << 3) | ((v[2] & 7) << 6)) as u16;
        *slot = match last {
            Some((k, s)) if k == key => s,
            _ => {
                let s = match lookup(key) {
                    Some(s) => s,
                    None => {
                        if let Some(m) = missing.as_deref_mut() {
                            m.push(key);
                        }
                        MISSING
                    }
                };
                last = Some((key, s));
                s
            }
        };
    }
}

thread_local! {
    /// Per-thread per-voxel frame aggregates of the block being integrated (512 entries).
    static SCRATCH: std::cell::RefCell<Vec<FrameSample>> = std::cell::RefCell::new(vec![FrameSample::default(); BLOCK_VOXELS]);
}

/// Folds one block's points (ascending point indices) into its voxels; returns the voxels updated.
#[allow(clippy::too_many_arguments)]
fn integrate_block(
    block: &mut Block,
    key: BlockIndex,
    pts: &[u32],
    locals: &[u16],
    cloud: &FusedCloud,
    xf: &Xf,
    params: &UpdateParams,
    t_s: f32,
    scratch: &mut [FrameSample],
) -> usize {
    let mut add = [0u64; 8];
    let base = [key[0] << BLOCK_SHIFT, key[1] << BLOCK_SHIFT, key[2] << BLOCK_SHIFT];
    for &i in pts {
        let i = i as usize;
        let l = locals[i] as usize;
        let Some(s) = scratch.get_mut(l) else { continue };
        let (w, b) = (l >> 6, 1u64 << (l & 63));
        if add[w] & b == 0 {
            add[w] |= b;
            *s = FrameSample { uv_score_max: f32::NEG_INFINITY, ..Default::default() };
        }
        let corner =
            [(base[0] | (l as i32 & 7)) as f32, (base[1] | ((l as i32 >> 3) & 7)) as f32, (base[2] | ((l as i32 >> 6) & 7)) as f32];
        accumulate(s, i, cloud, xf, corner);
    }
    block.occupy(&add);
    let mut voxels = 0;
    for local in MaskIter::new(add) {
        let s = &mut scratch[local as usize];
        if s.uv_points == 0 {
            s.uv_score_max = 0.0;
        }
        let seed = (key[0] as u32 as u64) ^ ((key[1] as u32 as u64) << 21) ^ ((key[2] as u32 as u64) << 42) ^ ((local as u64) << 52);
        if let Some(v) = block.get_mut(local) {
            v.update(s, t_s, params, seed);
            voxels += 1;
        }
    }
    voxels
}

/// Adds point `i` to its voxel's frame aggregate (the voxel's minimum corner is `corner`, voxel units).
#[inline]
fn accumulate(s: &mut FrameSample, i: usize, cloud: &FusedCloud, xf: &Xf, corner: [f32; 3]) {
    s.points += 1;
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
