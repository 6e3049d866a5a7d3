//! Integrating one fused frame into the map at a pose: every point with depth is moved into the
//! world frame and binned into runs of consecutive points that share a voxel, the runs are
//! grouped by block, and each touched block folds its runs into its voxels once per frame.
//! Blocks are updated in parallel (rayon), each by exactly one task: no locks on the hot path.

use std::ops::Range;

use nalgebra::Isometry3;
use rayon::prelude::*;
use registration::{flags, FusedCloud};

use crate::block::{Block, BlockIndex, BLOCK_SHIFT, BLOCK_VOXELS};
use crate::error::{MapError, Result};
use crate::fastmath::{floor4, floor4_exact, floor_i32};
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
    /// The columns of `g` and then `gt` as 4-lane vectors (last lane 0), for the binning pass.
    cols: [[f32; 4]; 4],
    /// Points farther than this (RGB-frame z, metres) are skipped.
    max_depth: f32,
}

/// Grid coordinates must stay below this magnitude (voxel units) for the i32 block keys.
const LIMIT: f32 = (1u32 << 28) as f32;

impl Xf {
    /// Voxel-grid coordinates of an RGB-frame point (any point; lane 3 is 0), lane by lane so
    /// it compiles to a few SIMD multiply-adds.
    #[inline(always)]
    fn grid4(&self, p: [f32; 3]) -> [f32; 4] {
        let c = &self.cols;
        let mut g = [0f32; 4];
        for l in 0..4 {
            g[l] = c[0][l] * p[0] + c[1][l] * p[1] + c[2][l] * p[2] + c[3][l];
        }
        g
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
    /// Per point: its voxel, or NO_VOXEL when it is not integrated (scratch).
    vox: Vec<[i32; 4]>,
    /// Per point: its offset from its voxel's minimum corner, voxel units (scratch).
    frac: Vec<[f32; 4]>,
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
        let mut xf = Xf {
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
            cols: [[0.0; 4]; 4],
            max_depth: cfg.max_depth_m,
        };
        for c in 0..3 {
            xf.cols[c] = [xf.g[0][c], xf.g[1][c], xf.g[2][c], 0.0];
        }
        xf.cols[3] = [xf.gt[0], xf.gt[1], xf.gt[2], 0.0];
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

        // 3. Group the runs by block: a counting sort over the touched slots. (Every run has a
        //    slot by now; one without would be left out rather than index out of bounds.)
        self.slot_count.resize(map.blocks.len(), 0);
        self.touched.clear();
        let mut skipped = 0usize;
        for ch in &self.chunks[..chunks] {
            skipped += ch.skipped as usize;
            for run in &ch.runs {
                let Some(c) = self.slot_count.get_mut(run.slot as usize) else { continue };
                if *c == 0 {
                    self.touched.push((run.slot, 0));
                }
                *c += 1;
            }
        }
        self.touched.sort_unstable();
        let mut runs = 0u32;
        for t in self.touched.iter_mut() {
            t.1 = runs;
            if let Some(c) = self.slot_count.get_mut(t.0 as usize) {
                runs += *c;
                *c = t.1;
            }
        }
        let runs = runs as usize;
        self.order.resize(runs, 0);
        for (ci, ch) in self.chunks[..chunks].iter().enumerate() {
            for (j, run) in ch.runs.iter().enumerate() {
                let Some(c) = self.slot_count.get_mut(run.slot as usize) else { continue };
                if let Some(o) = self.order.get_mut(*c as usize) {
                    *o = ((ci as u32) << CHUNK_SHIFT) | j as u32;
                }
                *c += 1;
            }
        }
        for &(s, _) in &self.touched {
            if let Some(c) = self.slot_count.get_mut(s as usize) {
                *c = 0;
            }
        }

        // 4. Hand each touched block to exactly one task.
        let mut jobs: Vec<(&mut Block, BlockIndex, &[u32])> = Vec::with_capacity(self.touched.len());
        let mut blocks = map.blocks.iter_mut().zip(map.keys.iter());
        let mut at = 0usize;
        for (k, &(s, begin)) in self.touched.iter().enumerate() {
            let end = self.touched.get(k + 1).map_or(runs, |t| t.1 as usize);
            // `nth` on a slice iterator skips in O(1); slots are ascending and distinct.
            let Some(skip) = (s as usize).checked_sub(at) else { continue };
            if let (Some((block, key)), Some(ids)) = (blocks.nth(skip), self.order.get(begin as usize..end)) {
                jobs.push((block, *key, ids));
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

/// Marks a point that is not integrated in [`ChunkRuns::vox`].
const NO_VOXEL: [i32; 4] = [i32::MIN; 4];

/// The arrays of one chunk of the cloud (every field the same length).
struct ChunkFields<'a> {
    flags: &'a [u8],
    normal: &'a [[f32; 3]],
    rgb: &'a [[u8; 3]],
    temperature: &'a [f32],
    uv: &'a [f32],
    uv_score: &'a [f32],
}

/// Bins the points `range` of `cloud` into `out`: runs of consecutive points in one voxel, each
/// with its block's slot from `lookup`; runs of blocks `lookup` does not know get MISSING and
/// are listed in `out.missing`. Three tight loops rather than one (the fused loop kept too many
/// sums live and spilled them): the voxel of every point, the run boundaries, each run's sums.
#[inline(never)]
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
    let fields = ChunkFields { flags, normal, rgb, temperature, uv, uv_score };
    let len = flags.len();
    out.vox.resize(len, NO_VOXEL);
    out.frac.resize(len, [0.0; 4]);
    let (vox, frac) = (&mut out.vox[..len], &mut out.frac[..len]);

    // 1. The voxel of every point and its offset inside it.
    let mut integrated = 0u32;
    for ((v, o), (&f, &p)) in vox.iter_mut().zip(frac.iter_mut()).zip(flags.iter().zip(position)) {
        // Depth in (0, max_depth] and |g| in range, evaluated without branches (`&`, not `&&`):
        // a NaN or infinite coordinate makes g NaN or infinite, which fails the range tests.
        let g = xf.grid4(p);
        let in_depth = (f & flags::VALID_DEPTH != 0) & (p[2] > 0.0) & (p[2] <= xf.max_depth);
        *v = if in_depth & floor4_exact(g) {
            let (c, rem) = floor4(g);
            *o = rem;
            integrated += 1;
            c
        } else if in_depth & (g[0].abs() < LIMIT) & (g[1].abs() < LIMIT) & (g[2].abs() < LIMIT) {
            let c = [floor_i32(g[0]), floor_i32(g[1]), floor_i32(g[2]), 0];
            *o = [g[0] - c[0] as f32, g[1] - c[1] as f32, g[2] - c[2] as f32, 0.0];
            integrated += 1;
            c
        } else {
            NO_VOXEL
        };
    }
    out.skipped = len as u32 - integrated;

    // 2. Runs: maximal stretches of integrated points in one voxel (skipped points between them
    //    do not break a run), summed in one pass.
    let vox = &out.vox[..len];
    let frac = &out.frac[..len];
    let mut last_block: Option<(BlockIndex, u32)> = None;
    // `cur` starts as a value no point has (NO_VOXEL's last lane differs), so the common case
    // (same voxel as the previous point) is one comparison.
    const NO_RUN: [i32; 4] = [i32::MIN, i32::MIN, i32::MIN, 1];
    let mut cur = NO_RUN;
    let mut run = Run::default();
    for k in 0..len {
        let v = vox[k];
        if v != cur {
            if v == NO_VOXEL {
                continue;
            }
            if cur != NO_RUN {
                out.runs.push(run);
            }
            run = start_run(v, &mut last_block, &lookup, out.runs.len(), &mut out.missing);
            cur = v;
        }
        add_point(&mut run, &fields, frac, k);
    }
    if cur != NO_RUN {
        out.runs.push(run);
    }
}

/// An empty run for voxel `v`, with its block's slot (`last` caches the previous block's lookup);
/// a block `lookup` does not know gets MISSING and the run (to be stored at `index`) is listed
/// in `missing`.
#[inline(always)]
fn start_run(
    v: [i32; 4],
    last: &mut Option<(BlockIndex, u32)>,
    lookup: &impl Fn(BlockIndex) -> Option<u32>,
    index: usize,
    missing: &mut Vec<(u32, BlockIndex)>,
) -> Run {
    let key = [v[0] >> BLOCK_SHIFT, v[1] >> BLOCK_SHIFT, v[2] >> BLOCK_SHIFT];
    let slot = match *last {
        Some((k, s)) if k == key => s,
        _ => new_block(key, last, lookup),
    };
    if slot == MISSING {
        missing.push((index as u32, key));
    }
    let local = ((v[0] & 7) | ((v[1] & 7) << 3) | ((v[2] & 7) << 6)) as u16;
    Run { slot, local, uv_score_max: f32::NEG_INFINITY, ..Run::default() }
}

/// The slot of block `key` for a run that starts in a block other than the previous run's
/// (kept out of line: a block spans many runs).
#[inline(never)]
fn new_block(key: BlockIndex, last: &mut Option<(BlockIndex, u32)>, lookup: &impl Fn(BlockIndex) -> Option<u32>) -> u32 {
    let s = lookup(key).unwrap_or(MISSING);
    *last = Some((key, s));
    s
}

/// Adds point `k` of the chunk to `run`.
#[inline(always)]
#[allow(clippy::eq_op)] // `x - x` on purpose: 0 for a finite x, NaN for an infinite or NaN one.
fn add_point(run: &mut Run, f: &ChunkFields, frac: &[[f32; 4]], k: usize) {
    let (Some(o), Some(&fl), Some(n), Some(c), Some(&t), Some(&u), Some(&sc)) =
        (frac.get(k), f.flags.get(k), f.normal.get(k), f.rgb.get(k), f.temperature.get(k), f.uv.get(k), f.uv_score.get(k))
    else {
        return;
    };
    run.points += 1;
    run.offset_sum = [run.offset_sum[0] + o[0], run.offset_sum[1] + o[1], run.offset_sum[2] + o[2]];
    run.rgb_sum = [run.rgb_sum[0] + c[0] as u32, run.rgb_sum[1] + c[1] as u32, run.rgb_sum[2] + c[2] as u32];
    // x - x is 0 for a finite x and NaN otherwise: one test for "all three finite".
    if fl & flags::HAS_NORMAL != 0 && (n[0] - n[0]) + (n[1] - n[1]) + (n[2] - n[2]) == 0.0 {
        run.normal_points += 1;
        run.normal_sum = [run.normal_sum[0] + n[0], run.normal_sum[1] + n[1], run.normal_sum[2] + n[2]];
    }
    if fl & flags::SEEN_THERMAL != 0 && t.is_finite() {
        run.thermal_points += 1;
        run.temperature_sum += t as f64;
        run.hot_points += (fl & flags::HOT != 0) as u16;
    }
    if fl & flags::SEEN_UV != 0 && sc.is_finite() {
        run.uv_points += 1;
        run.uv_sum += if u.is_finite() { u } else { 0.0 };
        run.uv_score_sum += sc;
        run.uv_score_max = run.uv_score_max.max(sc);
        run.highlight_points += (fl & flags::UV_HIGHLIGHT != 0) as u16;
    }
}

thread_local! {
    /// Per-thread per-voxel frame aggregates of the block being integrated (512 entries).
    static SCRATCH: std::cell::RefCell<Vec<FrameSample>> = std::cell::RefCell::new(vec![FrameSample::default(); BLOCK_VOXELS]);
}

/// Folds one block's runs (global run ids, in image order) into its voxels; returns the voxels updated.
#[allow(clippy::too_many_arguments)]
#[inline(never)]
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
    // Walk the block's occupied voxels in order, so a voxel's position in the block's storage
    // is a running count (no popcount per voxel: x86-64 without POPCNT does it in software).
    let mut voxels = 0;
    let mask = block.mask;
    let mut idx = 0usize;
    for (w, (&m, &a)) in mask.iter().zip(add.iter()).enumerate() {
        let mut rest = m;
        while rest != 0 {
            let bit = rest.trailing_zeros();
            rest &= rest - 1;
            idx += 1;
            if a >> bit & 1 == 0 {
                continue;
            }
            let local = ((w as u16) << 6) | bit as u16;
            let (Some(s), Some(v)) = (scratch.get_mut(local as usize), block.voxels.get_mut(idx - 1)) else { continue };
            if s.uv_points == 0 {
                s.uv_score_max = 0.0;
            }
            // Normals were summed in the RGB frame: one rotation per voxel.
            s.normal_sum = rotate(world_from_rgb, s.normal_sum);
            let seed = (key[0] as u32 as u64) ^ ((key[1] as u32 as u64) << 21) ^ ((key[2] as u32 as u64) << 42) ^ ((local as u64) << 52);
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
