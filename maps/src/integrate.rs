//! Integrating one fused frame into the map at a pose: every point with depth is moved into the
//! world frame and binned into runs of consecutive points that share a voxel, the runs are
//! grouped by block, and each touched block folds its runs into its voxels once per frame.
//! A point's thermal and UV observations are dropped when the angle between its normal and the
//! RGB camera's ray exceeds the map's incidence limits (its geometry is still integrated).
//! Blocks are updated in parallel (rayon), each by exactly one task: no locks on the hot path.

use std::ops::Range;

use nalgebra::Isometry3;
use rayon::prelude::*;
use registration::fusion::Simd;
use registration::{flags, FusedCloud};

use crate::block::{Block, BlockIndex, BLOCK_SHIFT, BLOCK_VOXELS};
use crate::error::{MapError, Result};
use crate::half8::{F16c, Half8, SoftHalf};
use crate::locate::{locate, Glance, Grid, Located, PointTests, NO_VOXEL};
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
    /// The columns of `g` and then `gt` as 4-lane vectors, and the depth limit, for the binning pass.
    grid: Grid,
    /// Which spectral observations are too glancing to count.
    glance: Glance,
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
const CHUNK: usize = 16384;
/// Bits of a chunk-local index (records and blocks of a chunk number at most [`CHUNK`]).
const LOCAL_BITS: u32 = 14;
/// Slot marker: the block did not exist when the chunk was binned (resolved before the fold).
const MISSING: u32 = u32::MAX;
/// log2 of the slots of a chunk's voxel and block tables: at least twice [`CHUNK`], so a probe always ends.
const TABLE_BITS: u32 = 15;

/// The sums of the points of one chunk (image order) that fell into one voxel: depth noise
/// breaks runs of neighbouring pixels into pieces of one or two points, so each point is added
/// to its voxel's record of the chunk (found through [`TagTable`]), and the per-block fold reads
/// one record per voxel and chunk.
#[derive(Debug, Clone, Copy, Default)]
struct Run {
    /// The voxel's block, as an index into the chunk's block list.
    block: u16,
    /// Local index of the voxel inside its block.
    local: u16,
    /// Points in the record (a chunk has at most 16,384).
    points: u16,
    /// Sum of the points' offsets from the voxel's minimum corner, voxel units (lane 3 sums
    /// the offsets' lane 3, which is 0: four lanes, so a point's offset is one vector add).
    offset_sum: [f32; 4],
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

/// One block a chunk's points fell into.
#[derive(Debug, Clone, Copy)]
struct ChunkBlock {
    /// The block's key.
    key: BlockIndex,
    /// Its slot in the map (MISSING until the block is allocated).
    slot: u32,
    /// Start of its records in [`ChunkRuns::order`].
    start: u32,
    /// Number of its records.
    len: u32,
}

/// An open-addressing index from keys to positions (below 2^16) in a list the caller owns,
/// emptied in O(1) per use by a generation tag (slot = generation << 16 | position), so the
/// 32,768-slot table is not reset every chunk and frame. The slots are a fixed-size array, so
/// a probe's index needs no bounds check.
#[derive(Debug)]
struct TagTable {
    slots: Box<[u32; 1 << TABLE_BITS]>,
    generation: u32,
}

impl Default for TagTable {
    fn default() -> Self {
        TagTable { slots: Box::new([0; 1 << TABLE_BITS]), generation: 0 }
    }
}

impl TagTable {
    /// Empties the table.
    fn clear(&mut self) {
        if self.generation >= 0xFFFF {
            self.slots.fill(0);
            self.generation = 0;
        }
        self.generation += 1;
    }

    /// The position of the entry whose key `is` accepts, probing from `hash`'s top bits, or
    /// `next` (inserted) if there is none: (position, inserted).
    #[inline(always)]
    fn find_or_insert(&mut self, hash: u32, next: u32, is: impl Fn(u32) -> bool) -> (u32, bool) {
        let mask = (1usize << TABLE_BITS) - 1;
        let mut i = (hash >> (32 - TABLE_BITS)) as usize;
        // At most CHUNK entries in twice as many slots: an empty slot is always found.
        for _ in 0..=mask {
            let e = &mut self.slots[i];
            if *e >> 16 != self.generation {
                *e = self.generation << 16 | next;
                return (next, true);
            }
            let at = *e & 0xFFFF;
            if is(at) {
                return (at, false);
            }
            i = (i + 1) & mask;
        }
        (next, true)
    }
}

/// Hash of three grid coordinates (multiplicative; the table uses the top bits).
#[inline(always)]
fn hash3(x: i32, y: i32, z: i32) -> u32 {
    (x as u32).wrapping_mul(0x9E37_79B1) ^ (y as u32).wrapping_mul(0x85EB_CA77) ^ (z as u32).wrapping_mul(0xC2B2_AE3D)
}

/// One chunk's binning output, kept between frames.
#[derive(Debug, Default)]
struct ChunkRuns {
    /// One record per voxel the chunk's points fell into, in order of first appearance.
    runs: Vec<Run>,
    /// The blocks of those voxels, in order of first appearance.
    blocks: Vec<ChunkBlock>,
    /// Record indices grouped by block (in `blocks` order), in order of appearance within a block.
    order: Vec<u16>,
    /// Points of the chunk not integrated.
    skipped: u32,
}

/// Per-thread scratch of the binning pass: one set per rayon worker rather than per chunk, so
/// its 768 KiB stay in the core's cache from one chunk to the next instead of being fetched
/// cold for every chunk of every frame.
#[derive(Debug, Default)]
struct BinScratch {
    /// Voxel -> record index.
    voxel_table: TagTable,
    /// Block key -> index in the chunk's blocks.
    block_table: TagTable,
    /// Per point: its voxel, or NO_VOXEL when it is not integrated.
    vox: Vec<[i32; 4]>,
    /// Per point: its offset from its voxel's minimum corner, voxel units.
    frac: Vec<[f32; 4]>,
    /// Per point: its flags as the second binning loop uses them (see [`crate::locate`]).
    usable: Vec<u8>,
    /// Per record of the chunk: its voxel (lane 3 is 0), for the voxel table's comparisons (kept
    /// here, not in the records, which are read again by the fold).
    keys: Vec<[i32; 4]>,
}

thread_local! {
    /// This thread's binning scratch.
    static BIN_SCRATCH: std::cell::RefCell<BinScratch> = std::cell::RefCell::new(BinScratch::default());
}

/// Folds fused clouds into a [`VoxelMap`].
#[derive(Debug)]
pub struct Integrator {
    /// Per chunk of [`CHUNK`] points: its records, kept between frames.
    chunks: Vec<ChunkRuns>,
    /// Every (block slot, chunk, chunk block) of the frame as `slot << 32 | chunk << 13 | block`, sorted.
    segments: Vec<u64>,
    /// The instruction set the binning and the fold run on (the map is the same either way).
    simd: Simd,
}

impl Default for Integrator {
    fn default() -> Self {
        Integrator { chunks: Vec::new(), segments: Vec::new(), simd: Simd::detect() }
    }
}

impl Integrator {
    /// A new integrator (it keeps scratch buffers between frames), on the best instruction set
    /// of the CPU unless `SPECTRAMAP_SIMD=baseline` (as the fuser: [`Simd::detect`]).
    pub fn new() -> Self {
        Integrator::default()
    }

    /// Runs the binning and the fold on `simd` (AVX2 only where the CPU has it); the map is the
    /// same bit for bit either way. For comparisons and tests.
    pub fn set_simd(&mut self, simd: Simd) {
        self.simd = simd;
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
            grid: Grid { cols: [[0.0; 4]; 4], max_depth: cfg.max_depth_m },
            glance: Glance::new(cfg.max_thermal_incidence_deg, cfg.max_uv_incidence_deg),
        };
        for c in 0..3 {
            xf.grid.cols[c] = [xf.g[0][c], xf.g[1][c], xf.g[2][c], 0.0];
        }
        xf.grid.cols[3] = [xf.gt[0], xf.gt[1], xf.gt[2], 0.0];
        let params = UpdateParams { recency_time_constant_s: cfg.recency_time_constant_s, vote_fraction: cfg.vote_fraction };
        let n = cloud.len();

        // 1. Transform and bin every point, in parallel over fixed chunks, into one record per
        //    voxel and chunk, grouped by block; blocks are looked up read-only and the ones not
        //    in the map yet are noted.
        let chunks = n.div_ceil(CHUNK);
        self.chunks.resize_with(chunks, ChunkRuns::default);
        let index = &map.index;
        let avx2 = self.simd.effective() == Simd::Avx2;
        self.chunks[..chunks].par_iter_mut().enumerate().for_each(|(c, out)| {
            let range = c * CHUNK..((c + 1) * CHUNK).min(n);
            BIN_SCRATCH.with(|s| bin_chunk_on(avx2, cloud, &xf, range, &|key| index.get(&key).copied(), out, &mut s.borrow_mut()));
            group_by_block(out);
        });

        // 2. Allocate the new blocks in a short sequential step (chunk order, then order of
        //    first appearance: deterministic), and list every chunk's blocks by slot.
        self.segments.clear();
        let mut skipped = 0usize;
        for (c, ch) in self.chunks[..chunks].iter_mut().enumerate() {
            skipped += ch.skipped as usize;
            for (j, b) in ch.blocks.iter_mut().enumerate() {
                if b.slot == MISSING {
                    b.slot = map.block_slot(b.key) as u32;
                }
                self.segments.push((b.slot as u64) << 32 | (c as u64) << LOCAL_BITS | j as u64);
            }
        }
        // 3. Group them by block: one sort of a few thousand keys (chunk order within a block).
        self.segments.sort_unstable();

        // 4. Hand each touched block to exactly one task, with its segments.
        let mut jobs: Vec<(&mut Block, BlockIndex, &[u64])> = Vec::new();
        let mut blocks = map.blocks.iter_mut().zip(map.keys.iter());
        let mut at = 0usize;
        let mut rest = &self.segments[..];
        while let Some(&first) = rest.first() {
            let s = (first >> 32) as usize;
            let n = rest.iter().take_while(|&&g| (g >> 32) as usize == s).count();
            let (segs, tail) = rest.split_at(n);
            rest = tail;
            // `nth` on a slice iterator skips in O(1); slots are ascending and distinct.
            let Some(skip) = s.checked_sub(at) else { continue };
            if let Some((block, key)) = blocks.nth(skip) {
                jobs.push((block, *key, segs));
            }
            at = s + 1;
        }
        let blocks_touched = jobs.len();
        let all = &self.chunks[..chunks];
        // The fold on AVX2 needs F16C too (every AVX2 CPU has it); otherwise it runs as built.
        let f16c = if avx2 { F16c::detect() } else { None };
        let r = &xf.r;
        let voxels = jobs
            .into_par_iter()
            .map(|(block, key, segs)| {
                SCRATCH.with(|s| integrate_block_on(f16c, block, key, segs, all, r, &params, t_s, &mut s.borrow_mut()))
            })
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

/// What the second binning loop reads of one chunk's points (every field the same length):
/// their usable flags (see [`crate::locate`]) instead of the cloud's flags and positions.
struct PointSums<'a> {
    usable: &'a [u8],
    normal: &'a [[f32; 3]],
    rgb: &'a [[u8; 3]],
    temperature: &'a [f32],
    uv: &'a [f32],
    uv_score: &'a [f32],
}

/// [`bin_chunk`] compiled for AVX2 where `avx2` is set (the caller has checked the CPU), as
/// built otherwise: the same operations (no FMA), VEX-encoded.
fn bin_chunk_on(
    avx2: bool,
    cloud: &FusedCloud,
    xf: &Xf,
    range: Range<usize>,
    lookup: &dyn Fn(BlockIndex) -> Option<u32>,
    out: &mut ChunkRuns,
    scratch: &mut BinScratch,
) {
    #[cfg(target_arch = "x86_64")]
    if avx2 {
        #[target_feature(enable = "avx2")]
        fn avx2(
            cloud: &FusedCloud,
            xf: &Xf,
            range: Range<usize>,
            lookup: &dyn Fn(BlockIndex) -> Option<u32>,
            out: &mut ChunkRuns,
            scratch: &mut BinScratch,
        ) {
            bin_chunk(true, cloud, xf, range, lookup, out, scratch)
        }
        #[allow(unsafe_code)]
        // SAFETY: `avx2` is set only where `is_x86_feature_detected!("avx2")` holds.
        unsafe {
            avx2(cloud, xf, range, lookup, out, scratch)
        };
        return;
    }
    bin_chunk(false, cloud, xf, range, lookup, out, scratch)
}

/// Bins the points `range` of `cloud` into `out`: one record per voxel the points fell into,
/// each with its block (an entry of `out.blocks` with the slot from `lookup`; MISSING for blocks
/// `lookup` does not know). Two tight loops rather than one (the fused loop kept too many sums
/// live and spilled them): the voxel and usable flags of every point ([`locate`]), then each
/// point added to its voxel's record. `avx2`: locate with the AVX2 kernels. Always inlined, into
/// [`bin_chunk_on`]'s two versions.
#[inline(always)]
fn bin_chunk(
    avx2: bool,
    cloud: &FusedCloud,
    xf: &Xf,
    range: Range<usize>,
    lookup: &dyn Fn(BlockIndex) -> Option<u32>,
    out: &mut ChunkRuns,
    scratch: &mut BinScratch,
) {
    out.runs.clear();
    out.blocks.clear();
    scratch.voxel_table.clear();
    scratch.block_table.clear();
    scratch.keys.clear();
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
    let len = flags.len();
    scratch.vox.resize(len, NO_VOXEL);
    scratch.frac.resize(len, [0.0; 4]);
    scratch.usable.resize(len, 0);

    // 1. The voxel of every point, its offset inside it, and which of its observations count
    //    (the normal and incidence tests), four points at a time: the per-point loop below
    //    needs neither the positions nor the tests' branches.
    let tests = PointTests { flags, position, normal, temperature, uv_score };
    let mut located = Located { vox: &mut scratch.vox[..len], frac: &mut scratch.frac[..len], usable: &mut scratch.usable[..len] };
    let integrated = locate(&tests, &xf.grid, xf.glance, &mut located, avx2);
    out.skipped = len as u32 - integrated;

    // 2. Every integrated point added to its voxel's record, in place: depth noise breaks runs
    //    into pieces of one or two points, so summing a run in registers and copying the
    //    72-byte record in and out at every voxel change cost more than it saved. The record
    //    of a new voxel is found through the voxel table (created on first sight). Every field
    //    is re-sliced to the chunk's length, so the per-point loads need no bounds checks.
    let (Some(vox), Some(frac), Some(usable), Some(normal), Some(rgb), Some(temperature), Some(uv), Some(uv_score)) = (
        scratch.vox.get(..len),
        scratch.frac.get(..len),
        scratch.usable.get(..len),
        normal.get(..len),
        rgb.get(..len),
        temperature.get(..len),
        uv.get(..len),
        uv_score.get(..len),
    ) else {
        return;
    };
    let fields = PointSums { usable, normal, rgb, temperature, uv, uv_score };
    let mut state = Records {
        runs: &mut out.runs,
        blocks: &mut out.blocks,
        keys: &mut scratch.keys,
        voxel_table: &mut scratch.voxel_table,
        block_table: &mut scratch.block_table,
        last_block: None,
    };
    // Each voxel change finds the record, then the inner loop adds the points that follow in
    // the same voxel (the common case: one comparison a point).
    let mut k = 0;
    while let Some(&v) = vox.get(k) {
        if v == NO_VOXEL {
            k += 1;
            continue;
        }
        let at = state.record(v, &lookup);
        // `record` returns an index into `runs`: the else is never taken.
        let Some(run) = state.runs.get_mut(at) else { return };
        loop {
            add_point(run, &fields, frac, k);
            k += 1;
            match vox.get(k) {
                Some(w) if *w == v => {}
                _ => break,
            }
        }
    }
}

/// A chunk's records and blocks while it is being binned.
struct Records<'a> {
    runs: &'a mut Vec<Run>,
    keys: &'a mut Vec<[i32; 4]>,
    blocks: &'a mut Vec<ChunkBlock>,
    voxel_table: &'a mut TagTable,
    block_table: &'a mut TagTable,
    /// The previous new record's block: (key, index in `blocks`).
    last_block: Option<(BlockIndex, u16)>,
}

impl Records<'_> {
    /// The index of voxel `v`'s record, creating it (empty) on first sight.
    #[inline(always)]
    fn record(&mut self, v: [i32; 4], lookup: &impl Fn(BlockIndex) -> Option<u32>) -> usize {
        let keys = &*self.keys;
        let (at, new) = self.voxel_table.find_or_insert(hash3(v[0], v[1], v[2]), keys.len() as u32, |i| keys.get(i as usize) == Some(&v));
        if new {
            self.new_record(v, lookup);
        }
        at as usize
    }

    /// Appends an empty record for voxel `v`, finding or adding its block. Inlined, so that it
    /// is compiled for the binning's instruction set (out of line it cost 0.1 M less on the
    /// baseline path in session 9, and 1.0 M more on the AVX2 one here).
    #[inline(always)]
    fn new_record(&mut self, v: [i32; 4], lookup: &impl Fn(BlockIndex) -> Option<u32>) {
        let key = [v[0] >> BLOCK_SHIFT, v[1] >> BLOCK_SHIFT, v[2] >> BLOCK_SHIFT];
        let block = match self.last_block {
            Some((k, b)) if k == key => b,
            _ => {
                let blocks = &*self.blocks;
                let (b, new) = self.block_table.find_or_insert(hash3(key[0], key[1], key[2]), blocks.len() as u32, |i| {
                    blocks.get(i as usize).is_some_and(|b| b.key == key)
                });
                if new {
                    let slot = lookup(key).unwrap_or(MISSING);
                    self.blocks.push(ChunkBlock { key, slot, start: 0, len: 0 });
                }
                self.last_block = Some((key, b as u16));
                b as u16
            }
        };
        if let Some(b) = self.blocks.get_mut(block as usize) {
            b.len += 1;
        }
        let local = ((v[0] & 7) | ((v[1] & 7) << 3) | ((v[2] & 7) << 6)) as u16;
        self.keys.push(v);
        self.runs.push(Run { block, local, uv_score_max: f32::NEG_INFINITY, ..Run::default() });
    }
}

/// Groups a binned chunk's records by block (a counting sort: `blocks[b].start/len` delimit
/// block `b`'s records in `order`, in order of appearance).
fn group_by_block(ch: &mut ChunkRuns) {
    let mut start = 0u32;
    for b in ch.blocks.iter_mut() {
        b.start = start;
        start += b.len;
        b.len = 0;
    }
    ch.order.clear();
    ch.order.resize(ch.runs.len(), 0);
    for (i, r) in ch.runs.iter().enumerate() {
        if let Some(b) = ch.blocks.get_mut(r.block as usize) {
            if let Some(o) = ch.order.get_mut((b.start + b.len) as usize) {
                *o = i as u16;
            }
            b.len += 1;
        }
    }
}

/// Adds point `k` of the chunk to `run`; its normal, thermal and UV observations as its usable
/// flags say (see [`crate::locate`]).
#[inline(always)]
fn add_point(run: &mut Run, f: &PointSums, frac: &[[f32; 4]], k: usize) {
    let (Some(o), Some(&fl), Some(n), Some(c), Some(&t), Some(&u), Some(&sc)) =
        (frac.get(k), f.usable.get(k), f.normal.get(k), f.rgb.get(k), f.temperature.get(k), f.uv.get(k), f.uv_score.get(k))
    else {
        return;
    };
    run.points += 1;
    run.offset_sum = [run.offset_sum[0] + o[0], run.offset_sum[1] + o[1], run.offset_sum[2] + o[2], run.offset_sum[3] + o[3]];
    run.rgb_sum = [run.rgb_sum[0] + c[0] as u32, run.rgb_sum[1] + c[1] as u32, run.rgb_sum[2] + c[2] as u32];
    if fl & flags::HAS_NORMAL != 0 {
        run.normal_points += 1;
        run.normal_sum = [run.normal_sum[0] + n[0], run.normal_sum[1] + n[1], run.normal_sum[2] + n[2]];
    }
    if fl & flags::SEEN_THERMAL != 0 {
        run.thermal_points += 1;
        run.temperature_sum += t as f64;
        // A branch, not `+= flag as u16`: the compiler packed that and the count above into
        // one two-lane vector add (8 instructions a point).
        if fl & flags::HOT != 0 {
            run.hot_points += 1;
        }
    }
    if fl & flags::SEEN_UV != 0 {
        run.uv_points += 1;
        run.uv_sum += if u.is_finite() { u } else { 0.0 };
        run.uv_score_sum += sc;
        // `sc` is finite here and the record's maximum starts at -inf and only ever takes such
        // scores, so neither is NaN and one compare gives `f32::max`'s result (the old value
        // when they are equal) without its NaN fix-ups.
        if sc > run.uv_score_max {
            run.uv_score_max = sc;
        }
        run.highlight_points += (fl & flags::UV_HIGHLIGHT != 0) as u16;
    }
}

thread_local! {
    /// Per-thread per-voxel frame aggregates of the block being integrated (512 entries).
    /// A fixed-size array, so a local index (below 512 by construction) needs no bounds check.
    static SCRATCH: std::cell::RefCell<Box<[FrameSample; BLOCK_VOXELS]>> = std::cell::RefCell::new(Box::new([FrameSample::default(); BLOCK_VOXELS]));
}

/// [`integrate_block`] compiled for AVX2 and F16C where `f16c` is some (the caller has found
/// both on the CPU), with the f16 conversions in one F16C instruction each; otherwise as built,
/// with the `half` crate's conversions (the same bits).
#[allow(clippy::too_many_arguments)]
fn integrate_block_on(
    f16c: Option<F16c>,
    block: &mut Block,
    key: BlockIndex,
    segments: &[u64],
    chunks: &[ChunkRuns],
    world_from_rgb: &[[f32; 3]; 3],
    params: &UpdateParams,
    t_s: f32,
    scratch: &mut [FrameSample; BLOCK_VOXELS],
) -> usize {
    #[cfg(target_arch = "x86_64")]
    if let Some(f16c) = f16c {
        #[target_feature(enable = "avx2,f16c")]
        #[allow(clippy::too_many_arguments)]
        fn avx2(
            f16c: F16c,
            block: &mut Block,
            key: BlockIndex,
            segments: &[u64],
            chunks: &[ChunkRuns],
            world_from_rgb: &[[f32; 3]; 3],
            params: &UpdateParams,
            t_s: f32,
            scratch: &mut [FrameSample; BLOCK_VOXELS],
        ) -> usize {
            integrate_block(f16c, block, key, segments, chunks, world_from_rgb, params, t_s, scratch)
        }
        #[allow(unsafe_code)]
        // SAFETY: `f16c` is some only where the CPU has AVX2 (`Simd::effective`) and F16C (`F16c::detect`).
        return unsafe { avx2(f16c, block, key, segments, chunks, world_from_rgb, params, t_s, scratch) };
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = f16c;
    integrate_block(SoftHalf, block, key, segments, chunks, world_from_rgb, params, t_s, scratch)
}

/// Folds one block's records (its segments: chunk and chunk block, in chunk order) into its
/// voxels; returns the voxels updated. Always inlined, into [`integrate_block_on`]'s two versions.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn integrate_block<H: Half8>(
    conv: H,
    block: &mut Block,
    key: BlockIndex,
    segments: &[u64],
    chunks: &[ChunkRuns],
    world_from_rgb: &[[f32; 3]; 3],
    params: &UpdateParams,
    t_s: f32,
    scratch: &mut [FrameSample; BLOCK_VOXELS],
) -> usize {
    let mut add = [0u64; 8];
    for &g in segments {
        let c = (g as u32 >> LOCAL_BITS) as usize;
        let j = (g as u32 & ((1 << LOCAL_BITS) - 1)) as usize;
        let Some(ch) = chunks.get(c) else { continue };
        let Some(cb) = ch.blocks.get(j) else { continue };
        let Some(ids) = ch.order.get(cb.start as usize..(cb.start + cb.len) as usize) else { continue };
        for &id in ids {
            let Some(run) = ch.runs.get(id as usize) else { continue };
            let l = run.local as usize & (BLOCK_VOXELS - 1);
            let s = &mut scratch[l];
            let (w, b) = (l >> 6, 1u64 << (l & 63));
            if add[w] & b == 0 {
                add[w] |= b;
                *s = first_sample(run);
            } else {
                fold(s, run);
            }
        }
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
            let s = &mut scratch[local as usize & (BLOCK_VOXELS - 1)];
            let Some(v) = block.voxels.get_mut(idx - 1) else { continue };
            if s.uv_points == 0 {
                s.uv_score_max = 0.0;
            }
            // Normals were summed in the RGB frame: one rotation per voxel.
            s.normal_sum = rotate(world_from_rgb, s.normal_sum);
            let seed = (key[0] as u32 as u64) ^ ((key[1] as u32 as u64) << 21) ^ ((key[2] as u32 as u64) << 42) ^ ((local as u64) << 52);
            v.update_with(s, t_s, params, seed, conv);
            voxels += 1;
        }
    }
    voxels
}

/// The frame aggregate of a voxel's first run: exactly what [`fold`] makes of it on an empty
/// aggregate (`0.0 + x` kept: it turns -0.0 into +0.0), without reading one.
#[inline]
fn first_sample(r: &Run) -> FrameSample {
    FrameSample {
        points: r.points as u32,
        offset_sum: [r.offset_sum[0], r.offset_sum[1], r.offset_sum[2]].map(|x| 0.0 + x),
        normal_points: r.normal_points as u32,
        normal_sum: r.normal_sum.map(|x| 0.0 + x),
        rgb_sum: r.rgb_sum.map(|x| 0.0 + x as f32),
        thermal_points: r.thermal_points as u32,
        temperature_sum: 0.0 + r.temperature_sum,
        hot_points: r.hot_points as u32,
        uv_points: r.uv_points as u32,
        uv_sum: 0.0 + r.uv_sum as f64,
        uv_score_sum: 0.0 + r.uv_score_sum as f64,
        uv_score_max: f32::NEG_INFINITY.max(r.uv_score_max),
        highlight_points: r.highlight_points as u32,
    }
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
    fn first_sample_is_fold_on_an_empty_aggregate() {
        let runs = [
            Run::default(),
            Run { uv_score_max: f32::NEG_INFINITY, ..Run::default() },
            Run {
                points: 3,
                offset_sum: [-0.0, 0.25, 2.5, 0.0],
                normal_sum: [-0.0, -0.5, 1.0e-30],
                normal_points: 2,
                thermal_points: 1,
                hot_points: 1,
                uv_points: 2,
                highlight_points: 1,
                rgb_sum: [0, 255, 765],
                temperature_sum: -0.0,
                uv_sum: -0.0,
                uv_score_sum: 1.5,
                uv_score_max: 0.75,
                ..Run::default()
            },
        ];
        for r in &runs {
            let mut s = FrameSample { uv_score_max: f32::NEG_INFINITY, ..Default::default() };
            fold(&mut s, r);
            // Debug tells -0.0 from 0.0, which `==` does not.
            assert_eq!(format!("{:?}", first_sample(r)), format!("{s:?}"));
        }
    }

    #[test]
    fn tag_table_holds_a_full_chunk_even_when_every_hash_collides() {
        let mut t = TagTable::default();
        for round in 0..3u32 {
            t.clear();
            let keys: Vec<u32> = (0..CHUNK as u32).map(|k| k * 7 + round).collect();
            for (i, &k) in keys.iter().enumerate() {
                // Same hash for every key: each insert probes past all earlier ones.
                let (at, new) = t.find_or_insert(if i % 2 == 0 { 0 } else { hash3(k as i32, 0, 0) }, i as u32, |j| keys[j as usize] == k);
                assert!(new && at == i as u32, "key {k}: {at} {new}");
            }
            for (i, &k) in keys.iter().enumerate().step_by(97) {
                let (at, new) = t.find_or_insert(if i % 2 == 0 { 0 } else { hash3(k as i32, 0, 0) }, u32::MAX, |j| keys[j as usize] == k);
                assert!(!new && at == i as u32, "key {k} found at {at}");
            }
        }
        // The generation wraps without stale entries surviving.
        t.generation = 0xFFFE;
        t.clear();
        t.clear();
        let (_, new) = t.find_or_insert(0, 0, |_| true);
        assert!(new, "a cleared table is empty");
    }
}
