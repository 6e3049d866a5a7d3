//! Surface area covered by a set of voxels, from their normals (not voxel count x voxel face).
//!
//! Estimator: project the voxels along the dominant axis `k` of the surface normal `n` and
//! count the surface's crossings of each column. Each crossing's footprint (s^2 on the plane
//! normal to `k`) is the projection of a surface patch of area s^2 / |n_k|, so
//!
//! ```text
//! area = s^2 * sum over crossings c of 1 / |n_k(c)|
//! ```
//!
//! A crossing is a run of voxels in one column whose positions along `k` are at most
//! [`RUN_GAP`] voxels apart. Counting crossings instead of voxels makes the estimate exact for a
//! tilted plane (which fills 1 + (|n_i| + |n_j|) / |n_k| voxels per column) and insensitive to
//! surface thickness (depth noise, or a plane lying exactly on a voxel boundary, fills two
//! layers but is one crossing), while stacked surfaces (a table top above the floor) stay two
//! crossings. For a planar set (the mean normal's length is at least [`PLANAR_AGREEMENT`]) one
//! axis and one normal serve every voxel; otherwise each voxel uses its own normal's dominant
//! axis and crossings are counted per (axis, normal sign).
//!
//! A region is part of a surface, and a column of a tilted surface holds several voxels, each
//! covering a piece of the column's patch (and depth noise adds layers that cover the same
//! pieces again). So in [`surface_area`] a crossing of a set of voxels counts for the share of
//! its column's patch that the set holds, measured by the points that fell there: the hits of
//! the crossing's voxels over the hits of the whole surface's voxels in that run of the column
//! (the map's occupied voxels along it with normals within [`RUN_NORMAL_AGREEMENT`] of the
//! crossing's, followed at either end while they are at most [`RUN_GAP`] apart). Counting the
//! whole patch whenever any of its voxels was in the set grew every region by a rim up to a
//! voxel wide on a surface tilted against the grid: the simulated floor stains came out
//! +33..+53 % in a map built in the first camera's frame (as `spectramap build` builds it)
//! against +9..+12 % in a grid aligned with the floor, the same frames and poses. For a set that
//! holds the whole surface the share is 1 and the estimate is the crossings count above. Hit
//! counts saturate at 65,535 points, after which the share leans towards the saturated voxels.
//! [`total_area`] and [`total_areas`] (coverage: the whole mapped surface and what each camera
//! saw of it) count whole crossings.

use crate::block::{block_of, local_index, Block, BlockIndex, MaskIter, VoxelIndex, BLOCK_SHIFT};
use crate::hash::KeyMap;
use crate::lookup::VoxelLookup;
use crate::map::VoxelMap;
use crate::query::blockmask::{self, Mask};
use crate::voxel::Voxel;

/// One chunk of a parallel read: each voxel as found in the map, its normal, its hits.
type ReadChunk<'m> = (Vec<Option<&'m Voxel>>, Vec<Option<[f32; 3]>>, Vec<u16>);

/// A set whose mean unit normal is at least this long is treated as one plane.
pub const PLANAR_AGREEMENT: f32 = 0.7;
/// Voxels of one column at most this far apart along it belong to one crossing of the surface.
pub const RUN_GAP: i32 = 2;
/// A map voxel belongs to the surface of a crossing (for the share of the column's patch a set
/// holds) when its normal, if known, has at least this cosine with the crossing's.
pub const RUN_NORMAL_AGREEMENT: f32 = 0.5;
/// How far beyond its own voxels a crossing's run is followed along the column, voxels.
const MAX_RUN_EXTENSION: i32 = 16;

fn dominant(n: [f32; 3]) -> usize {
    let a = n.map(f32::abs);
    if a[0] >= a[1] && a[0] >= a[2] {
        0
    } else if a[1] >= a[2] {
        1
    } else {
        2
    }
}

/// Packs (axis, sign, the two other coordinates, the coordinate along the axis) so that sorting
/// groups columns and orders each column along its axis.
fn column_key(v: VoxelIndex, k: usize, positive: bool) -> u64 {
    let (i, j) = match k {
        0 => (v[1], v[2]),
        1 => (v[0], v[2]),
        _ => (v[0], v[1]),
    };
    let b = |x: i32, bits: u32| ((x as i64 + (1i64 << (bits - 1))) as u64) & ((1u64 << bits) - 1);
    ((k as u64 * 2 + positive as u64) << 61) | (b(i, 20) << 41) | (b(j, 20) << 21) | b(v[k], 21)
}

/// The bits of a column key that name its voxel's block (class, i / 8, j / 8, position / 8):
/// the low three bits of i, j and the position cleared.
const BLOCK_OF_KEY: u64 = !((7u64 << 41) | (7u64 << 21) | 7);

/// The column of a key inside its block column, 0..64 (i mod 8, j mod 8).
#[inline]
fn column_in_block(key: u64) -> usize {
    ((((key >> 41) & 7) << 3) | ((key >> 21) & 7)) as usize
}

/// `entries` ordered by `key` (a [`column_key`]), so that each column's entries are together
/// and in order along it, without a comparison sort in the common case: the entries are cut
/// into runs of one block (a selection in block order gives one run a block), the runs ordered
/// by block, and each block column's entries (in parallel) put in column order by a counting
/// sort over its 64 columns, which keeps each column in order along it when every run was (a
/// block's voxels in local order are); a block column that is not then in key order is sorted.
fn sort_by_column<T: Copy + Send + Sync>(entries: &[T], key: impl Fn(&T) -> u64 + Sync) -> Vec<T> {
    use rayon::prelude::*;
    // (block, start, end) of each run of entries of one block.
    let mut runs: Vec<(u64, usize, usize)> = Vec::new();
    for (i, e) in entries.iter().enumerate() {
        let b = key(e) & BLOCK_OF_KEY;
        match runs.last_mut() {
            Some(r) if r.0 == b => r.2 = i + 1,
            _ => runs.push((b, i, i + 1)),
        }
    }
    // By block, ties in their order (each run starts at its own index): the stable order.
    runs.sort_unstable_by_key(|r| (r.0, r.1));
    let mut out: Vec<T> = Vec::with_capacity(entries.len());
    // Where each block column starts in `out` (class, i / 8 and j / 8 equal).
    let mut groups: Vec<usize> = Vec::new();
    for (k, r) in runs.iter().enumerate() {
        if k > 0 && runs[k - 1].0 >> 21 != r.0 >> 21 {
            groups.push(out.len());
        }
        out.extend_from_slice(&entries[r.1..r.2]);
    }
    let mut slices: Vec<&mut [T]> = Vec::with_capacity(groups.len() + 1);
    let mut rest = &mut out[..];
    let mut done = 0;
    for end in groups {
        let (a, b) = rest.split_at_mut(end - done);
        slices.push(a);
        rest = b;
        done = end;
    }
    slices.push(rest);
    slices.par_iter_mut().with_min_len(64).for_each_init(Vec::new, |scratch, s| {
        if s.len() < 2 {
            return;
        }
        let mut start = [0u32; 65];
        for e in s.iter() {
            start[column_in_block(key(e)) + 1] += 1;
        }
        for c in 0..64 {
            start[c + 1] += start[c];
        }
        scratch.clear();
        scratch.extend_from_slice(s);
        for e in scratch.iter() {
            let c = column_in_block(key(e));
            if let Some(slot) = s.get_mut(start[c] as usize) {
                *slot = *e;
            }
            start[c] += 1;
        }
        if !s.windows(2).all(|w| key(&w[0]) < key(&w[1])) {
            s.sort_unstable_by_key(&key);
        }
    });
    out
}

/// Sum of `weight` over the crossings among `entries` (column key, weight of that voxel), in
/// the order of [`sort_by_column`].
fn crossings_area(entries: Vec<(u64, f32)>) -> f64 {
    let entries = sort_by_column(&entries, |e| e.0);
    let mut area = 0f64;
    let mut prev: Option<u64> = None;
    let low = (1u64 << 21) - 1;
    for (key, w) in entries {
        let new_run = match prev {
            Some(p) => (p >> 21) != (key >> 21) || (key & low) - (p & low) > RUN_GAP as u64,
            None => true,
        };
        if new_run {
            area += w as f64;
        }
        prev = Some(key);
    }
    area
}

/// Area in m^2 of the surface covered by `voxels`, a part of the map's surface (each crossing
/// counts for the share of its column's patch the set holds: see the module's doc), and the mean
/// unit normal (None if no voxel has a normal).
pub fn surface_area(map: &VoxelMap, voxels: &[VoxelIndex]) -> (f64, Option<[f32; 3]>) {
    surface_area_visiting(map, voxels, |_, _| {})
}

/// Sets of at least this many voxels are read from the map in parallel (see [`surface_area_visiting`]).
const PARALLEL_READ_VOXELS: usize = 32_768;
/// Voxels a parallel read takes at a time.
const READ_CHUNK_VOXELS: usize = 8_192;

/// A unit normal's largest component is at least 1 / sqrt(3), so no crossing counts more than
/// sqrt(3) voxel faces; rounded up well past the f32 rounding of the weights.
const MAX_FACES_PER_CROSSING: f64 = 1.7321;

/// An upper bound of [`surface_area`] of `count` voxels of edge `voxel_size_m`, m^2: each voxel
/// starts at most one crossing, and a crossing counts at most [`MAX_FACES_PER_CROSSING`] voxel
/// faces of its column's patch (its share of it being at most 1).
pub fn max_surface_area(count: usize, voxel_size_m: f32) -> f64 {
    let s2 = voxel_size_m as f64 * voxel_size_m as f64;
    count as f64 * s2 * MAX_FACES_PER_CROSSING
}

/// [`surface_area`], calling `visit` with each of `voxels` that is in the map (in order) on the
/// way, so that a caller reads the voxels in the same pass.
pub(crate) fn surface_area_visiting(
    map: &VoxelMap,
    voxels: &[VoxelIndex],
    mut visit: impl FnMut(VoxelIndex, &Voxel),
) -> (f64, Option<[f32; 3]>) {
    let s2 = map.voxel_size() * map.voxel_size();
    let mut lookup = VoxelLookup::new(map);
    let mut normals: Vec<Option<[f32; 3]>> = Vec::with_capacity(voxels.len());
    let mut hits: Vec<u16> = Vec::with_capacity(voxels.len());
    if voxels.len() >= PARALLEL_READ_VOXELS {
        // A large set (one region can hold most of a map) is read in parallel over chunks, each
        // with its own cursor; `visit` then sees the voxels in order, as below.
        use rayon::prelude::*;
        let chunks: Vec<ReadChunk<'_>> = voxels
            .par_chunks(READ_CHUNK_VOXELS)
            .map(|c| {
                let mut lookup = VoxelLookup::new(map);
                let found: Vec<Option<&Voxel>> = c.iter().map(|v| lookup.get(*v)).collect();
                let normals = found.iter().map(|x| x.and_then(|x| x.normal())).collect();
                let hits = found.iter().map(|x| x.map_or(0, |x| x.hits())).collect();
                (found, normals, hits)
            })
            .collect();
        let mut at = voxels.iter();
        for (found, n, h) in &chunks {
            // `found` first, so that the zip ends without taking a voxel of the next chunk.
            for (x, v) in found.iter().zip(at.by_ref()) {
                if let Some(x) = x {
                    visit(*v, x);
                }
            }
            normals.extend_from_slice(n);
            hits.extend_from_slice(h);
        }
    } else {
        for v in voxels {
            let x = lookup.get(*v);
            if let Some(x) = x {
                visit(*v, x);
            }
            normals.push(x.and_then(|x| x.normal()));
            hits.push(x.map_or(0, |x| x.hits()));
        }
    }
    let mut m = [0f32; 3];
    let mut with_normal = 0usize;
    for n in normals.iter().flatten() {
        for k in 0..3 {
            m[k] += n[k];
        }
        with_normal += 1;
    }
    if with_normal == 0 {
        // No orientation at all: one voxel face per voxel is the best we can say.
        return (voxels.len() as f64 * s2 as f64, None);
    }
    let len = (m[0] * m[0] + m[1] * m[1] + m[2] * m[2]).sqrt();
    let mean = if len > 0.0 { Some(m.map(|c| c / len)) } else { None };
    let planar = len / with_normal as f32 >= PLANAR_AGREEMENT;
    let fallback = mean.unwrap_or([0.0, 0.0, 1.0]);
    // A planar set's whole columns, counted by block (see `whole_columns`); the other voxels
    // by their crossings below.
    let (whole, rest) = if planar { whole_columns(&mut lookup, voxels, dominant(fallback)) } else { (0, None) };
    // (column key, patch weight, the voxel's position in `voxels`).
    // (column key, patch weight, the voxel's position in `voxels`); a large set's in parallel
    // (collected in order).
    let entry = |(i, (v, n)): (usize, (&VoxelIndex, &Option<[f32; 3]>))| {
        let n = if planar { fallback } else { n.unwrap_or(fallback) };
        let k = dominant(n);
        let key = if planar { column_key(*v, k, true) } else { column_key(*v, k, n[k] >= 0.0) };
        (key, s2 / n[k].abs().max(1e-3), i as u32)
    };
    let keep = |(i, _): &(usize, _)| rest.as_ref().is_none_or(|r| r[*i]);
    let entries: Vec<(u64, f32, u32)> = if voxels.len() >= PARALLEL_READ_VOXELS {
        use rayon::prelude::*;
        voxels.par_iter().zip(&normals).enumerate().filter(keep).map(entry).collect()
    } else {
        voxels.iter().zip(&normals).enumerate().filter(keep).map(entry).collect()
    };
    let entries = sort_by_column(&entries, |e| e.0);
    let k = dominant(fallback);
    let mut area = whole as f64 * (s2 / fallback[k].abs().max(1e-3)) as f64;
    let set = SetVoxels { voxels, normals: &normals, hits: &hits, planar, fallback };
    if entries.len() >= PARALLEL_READ_VOXELS {
        // Each crossing's term is independent of the others': computed in parallel over pieces
        // of the entries cut between columns (each piece its own cursor), then added to the
        // area in order, as below, so the sum is the same bit for bit.
        use rayon::prelude::*;
        let mut cuts = vec![0];
        let mut at = READ_CHUNK_VOXELS;
        while at < entries.len() {
            while at < entries.len() && entries[at].0 >> 21 == entries[at - 1].0 >> 21 {
                at += 1;
            }
            cuts.push(at);
            at += READ_CHUNK_VOXELS;
        }
        cuts.push(entries.len());
        cuts.dedup();
        let terms: Vec<Vec<f64>> = cuts
            .par_windows(2)
            .map(|w| {
                let mut terms = Vec::new();
                crossing_terms(&mut VoxelLookup::new(map), &set, &entries[w[0]..w[1]], &mut terms);
                terms
            })
            .collect();
        for t in terms.iter().flatten() {
            area += t;
        }
    } else {
        let mut terms = Vec::new();
        crossing_terms(&mut lookup, &set, &entries, &mut terms);
        for t in &terms {
            area += t;
        }
    }
    (area, mean)
}

/// What [`crossing_terms`] reads of a set of voxels: the voxels, their normals and hits (by
/// position in `voxels`), whether the set is planar, and its fallback normal.
struct SetVoxels<'a> {
    voxels: &'a [VoxelIndex],
    normals: &'a [Option<[f32; 3]>],
    hits: &'a [u16],
    planar: bool,
    fallback: [f32; 3],
}

/// Appends to `out` each crossing's term of [`surface_area_visiting`]'s area (its patch weight
/// times the share of the column's patch the set holds, m^2), in order, for `entries` (column
/// key, weight, position in the set) sorted by [`sort_by_column`] and holding whole columns.
fn crossing_terms(lookup: &mut VoxelLookup, set: &SetVoxels, entries: &[(u64, f32, u32)], out: &mut Vec<f64>) {
    let low = (1u64 << 21) - 1;
    let mut start = 0;
    let mut positions: Vec<i32> = Vec::new();
    while start < entries.len() {
        // One crossing: entries[start..end], one column, each step at most RUN_GAP.
        let mut end = start + 1;
        while end < entries.len()
            && (entries[end].0 >> 21) == (entries[start].0 >> 21)
            && (entries[end].0 & low) - (entries[end - 1].0 & low) <= RUN_GAP as u64
        {
            end += 1;
        }
        let run = &entries[start..end];
        let k = (run[0].0 >> 62) as usize;
        let first = run[0].2 as usize;
        let normal = if set.planar { set.fallback } else { set.normals[first].unwrap_or(set.fallback) };
        positions.clear();
        positions.extend(run.iter().map(|e| set.voxels[e.2 as usize][k]));
        let held: u64 = run.iter().map(|e| set.hits[e.2 as usize] as u64).sum();
        let total = held + surface_hits_beside(lookup, set.voxels[first], k, &positions, normal);
        out.push(run[0].1 as f64 * if total == 0 { 1.0 } else { held as f64 / total as f64 });
        start = end;
    }
}

/// The crossings along axis `k` of the columns of a set of `voxels` in which the set holds
/// every map voxel of the column's block and none within two voxels of the block's faces
/// across the axis, and, when some voxels are not in such columns, which ones (by position in
/// `voxels`). Such a column's crossings lie inside its block with no map voxel beside them, so
/// each counts for its whole patch: counted by bit masks, a block at a time.
fn whole_columns(lookup: &mut VoxelLookup, voxels: &[VoxelIndex], k: usize) -> (u64, Option<Vec<bool>>) {
    // The set's blocks (in order of first appearance) and each voxel's block.
    let mut index: KeyMap<BlockIndex, u32> = KeyMap::default();
    let mut sets: Vec<(BlockIndex, Mask)> = Vec::new();
    let mut of: Vec<u32> = Vec::with_capacity(voxels.len());
    let mut last: Option<(BlockIndex, u32)> = None;
    for v in voxels {
        let b = block_of(*v);
        let at = match last {
            Some((key, at)) if key == b => at,
            _ => {
                let at = *index.entry(b).or_insert_with(|| {
                    sets.push((b, [0; 8]));
                    sets.len() as u32 - 1
                });
                last = Some((b, at));
                at
            }
        };
        let l = local_index(*v);
        sets[at as usize].1[(l >> 6) as usize] |= 1u64 << (l & 63);
        of.push(at);
    }
    let mut whole = 0u64;
    let mut all_whole = true;
    // Per block, the set's voxels left to the crossing walk.
    let left: Vec<Mask> = sets
        .iter()
        .map(|(b, set)| {
            let map = lookup.mask(*b).copied().unwrap_or([0; 8]);
            let differs: Mask = std::array::from_fn(|z| set[z] ^ map[z]);
            let bad = blockmask::columns_of(&blockmask::or(&differs, &blockmask::and(set, &blockmask::ends(k))), k);
            let good = blockmask::and_not(set, &bad);
            let (up1, up2) = (blockmask::shift_up(&good, k, 1), blockmask::shift_up(&good, k, 2));
            whole += (0..8).map(|z| (good[z] & !up1[z] & !up2[z]).count_ones() as u64).sum::<u64>();
            let left = blockmask::and(set, &bad);
            all_whole &= blockmask::is_empty(&left);
            left
        })
        .collect();
    if all_whole {
        return (whole, Some(vec![false; voxels.len()]));
    }
    let rest = voxels
        .iter()
        .zip(&of)
        .map(|(v, at)| {
            let l = local_index(*v);
            left[*at as usize][(l >> 6) as usize] >> (l & 63) & 1 == 1
        })
        .collect();
    (whole, Some(rest))
}

/// The occupied voxels of a block (`mask`) along axis `k` through voxel `v` of it: bit `p` for
/// the voxel at `p` (0..8) along the axis.
fn column_bits(mask: &[u64; 8], v: VoxelIndex, k: usize) -> u32 {
    let (x, y, z) = ((v[0] & 7) as u32, (v[1] & 7) as u32, (v[2] & 7) as usize);
    match k {
        0 => ((mask[z] >> (8 * y)) & 0xff) as u32,
        // Bit x of each byte gathered into the top byte.
        1 => (((mask[z] >> x) & 0x0101_0101_0101_0101).wrapping_mul(0x0102_0408_1020_4080) >> 56) as u32,
        _ => (0..8).fold(0, |a, w| a | (((mask[w] >> (x + 8 * y)) & 1) as u32) << w),
    }
}

/// The hits (points) of the map's voxels of the surface with `normal` in the column of `at`
/// along axis `k` that are not at `positions` (the crossing's own, sorted) but lie between them
/// or continue their run at either end (steps of at most [`RUN_GAP`], at most
/// [`MAX_RUN_EXTENSION`] beyond).
fn surface_hits_beside(lookup: &mut VoxelLookup, at: VoxelIndex, k: usize, positions: &[i32], normal: [f32; 3]) -> u64 {
    let (Some(&lo), Some(&hi)) = (positions.first(), positions.last()) else { return 0 };
    // Within one block, one look at the column's bits tells whether any map voxel lies between
    // the crossing's voxels or within a step of its ends (if none, there is nothing to walk).
    let kb = at[k] >> BLOCK_SHIFT;
    if (lo - RUN_GAP) >> BLOCK_SHIFT == kb && (hi + RUN_GAP) >> BLOCK_SHIFT == kb {
        if let Some(mask) = lookup.mask(block_of(at)) {
            let base = kb << BLOCK_SHIFT;
            let window = ((1u32 << (hi + RUN_GAP - base + 1)) - 1) & !((1u32 << (lo - RUN_GAP - base)) - 1);
            let own = positions.iter().fold(0u32, |a, p| a | 1 << (p - base));
            if column_bits(mask, at, k) & window & !own == 0 {
                return 0;
            }
        }
    }
    let mut hits = |p: i32| {
        let mut v = at;
        v[k] = p;
        lookup
            .get(v)
            .filter(|x| x.normal().is_none_or(|n| n[0] * normal[0] + n[1] * normal[1] + n[2] * normal[2] >= RUN_NORMAL_AGREEMENT))
            .map(|x| x.hits() as u64)
    };
    let mut sum: u64 = 0;
    for w in positions.windows(2) {
        for p in w[0] + 1..w[1] {
            sum += hits(p).unwrap_or(0);
        }
    }
    for dir in [-1i32, 1] {
        let mut end = if dir < 0 { lo } else { hi };
        let limit = end + dir * MAX_RUN_EXTENSION;
        // Step to the nearest surface voxel at most RUN_GAP on, while within the limit.
        'run: loop {
            for d in 1..=RUN_GAP {
                let p = end + dir * d;
                if (p - limit) * dir > 0 {
                    break 'run;
                }
                if let Some(h) = hits(p) {
                    sum += h;
                    end = p;
                    continue 'run;
                }
            }
            break;
        }
    }
    sum
}

/// A map block whose crossings can be counted by bit masks: every voxel has the same stored
/// normal, hence one column axis `k` and one patch weight `w` (m^2), and none lies within two
/// voxels of the block's faces across that axis, so no crossing of its voxels reaches another
/// block. None for any other block.
fn uniform_block(block: &Block, s2: f32) -> Option<(usize, f32)> {
    let first = block.voxels.first()?;
    if block.voxels.iter().any(|x| x.normal != first.normal) {
        return None;
    }
    let n = first.normal().unwrap_or([0.0, 0.0, 1.0]);
    let k = dominant(n);
    if !blockmask::is_empty(&blockmask::and(&block.mask, &blockmask::ends(k))) {
        return None;
    }
    Some((k, s2 / n[k].abs().max(1e-3)))
}

/// Crossings along axis `k` of the voxels `m` of a block with none near its faces across `k`.
fn crossings_in_block(m: &Mask, k: usize) -> u64 {
    let (up1, up2) = (blockmask::shift_up(m, k, 1), blockmask::shift_up(m, k, 2));
    (0..8).map(|z| (m[z] & !up1[z] & !up2[z]).count_ones() as u64).sum()
}

/// Area in m^2 of the whole surface covered by `voxels` when they need not form one region
/// (coverage): each voxel uses its own normal (the planar shortcut does not apply). The voxels
/// of uniform blocks count by bit masks, the rest by their crossings in a walk over the sorted
/// column entries, summed in that order; [`total_areas`] counts the same crossings with the same
/// weights by block and sums them exactly (see [`Units`]), so the two agree bit for bit. Voxels
/// not in the map (the normal of an unknown voxel is taken along z) all go by their crossings.
pub fn total_area(map: &VoxelMap, voxels: impl Iterator<Item = VoxelIndex>) -> f64 {
    let s2 = map.voxel_size() * map.voxel_size();
    let voxels: Vec<VoxelIndex> = voxels.collect();
    let mut lookup = VoxelLookup::new(map);
    let all_in_map = voxels.iter().all(|v| lookup.get(*v).is_some());
    let uniform: Vec<Option<(usize, f32)>> =
        if all_in_map { map.blocks.iter().map(|b| uniform_block(b, s2)).collect() } else { vec![None; map.blocks.len()] };
    // The set's voxels in uniform blocks, by block slot.
    let mut masks: Vec<Mask> = vec![[0; 8]; map.blocks.len()];
    let mut entries: Vec<(u64, f32)> = Vec::new();
    for v in &voxels {
        let slot = map.index.get(&block_of(*v)).map(|s| *s as usize);
        if let Some(slot) = slot.filter(|s| uniform[*s].is_some()) {
            let l = local_index(*v);
            masks[slot][(l >> 6) as usize] |= 1u64 << (l & 63);
            continue;
        }
        let n = lookup.get(*v).and_then(|x| x.normal()).unwrap_or([0.0, 0.0, 1.0]);
        let k = dominant(n);
        entries.push((column_key(*v, k, n[k] >= 0.0), s2 / n[k].abs().max(1e-3)));
    }
    let mut area = 0f64;
    for (m, u) in masks.iter().zip(&uniform) {
        if let Some((k, w)) = u {
            area += *w as f64 * crossings_in_block(m, *k) as f64;
        }
    }
    area + crossings_area(entries)
}

/// Patch weights (m^2) as whole numbers of one unit, 2^-8 of the last place of the voxel face s2
/// (f32), so that they sum exactly in integers, hence in any order. A weight is s2 / |n_k|, n_k
/// the largest component of a unit normal (at most 1, up to its rounding), so it is at least
/// s2 / 2 and a whole number of half last places of s2: a whole number of units, below 2^43
/// (|n_k| >= 1e-3). The sequential f64 sum of the same weights is exact too while it stays under
/// 2^53 half last places (over 1e8 crossings), so both give the same f64, bit for bit.
#[derive(Debug, Clone, Copy)]
struct Units {
    /// Units per m^2 (a power of two).
    per_m2: f64,
    /// m^2 per unit.
    m2: f64,
}

impl Units {
    /// The units of the weights of voxel face `s2` (m^2).
    fn new(s2: f32) -> Units {
        // The last place of an f32 is 2^(exponent - 23) (subnormals: 2^-149).
        let exponent = ((s2.to_bits() >> 23) & 0xff) as i32;
        let e = exponent.max(1) - 127 - 23 - 8;
        Units { per_m2: 2f64.powi(-e), m2: 2f64.powi(e) }
    }

    /// Weight `w` (m^2) in units (exact for any weight of at least s2 / 256).
    #[inline]
    fn of(&self, w: f32) -> u64 {
        // Through i64: a weight is far below 2^63 units, and the signed conversion is one
        // instruction on x86-64 (the unsigned one is not).
        (w as f64 * self.per_m2) as i64 as u64
    }

    /// `n` units in m^2 (one rounding, none below 2^53 units).
    fn area(&self, n: u128) -> f64 {
        n as f64 * self.m2
    }
}

/// Column classes of a voxel: its normal's dominant axis `k` and the sign of that component, as
/// `2 k + (n_k >= 0)` (the class of [`column_key`]).
const CLASSES: usize = 6;

/// What [`total_areas`] keeps of one map block after counting its crossings inside it.
struct BlockCrossings {
    /// Weight units of the crossings that start in the block whatever the block before it
    /// holds: of all voxels, and of each subset.
    all: u64,
    sub: [u64; 8],
    /// The block's voxels by column class (empty for a block counted by masks, whose voxels keep
    /// off its faces across their axis and so never continue a crossing of the next block).
    class: [Mask; CLASSES],
    /// The block's voxels in each subset.
    subsets: [Mask; 8],
    /// Voxels at positions 0 and 1 along their class's axis that start a crossing of some set
    /// inside the block: (local index, class, the sets: bit 8 all voxels, bit `s` subset `s`,
    /// weight units). Each starts those crossings unless the block before it along the axis
    /// holds a voxel of its class one or two before it (in that set).
    candidates: Vec<(u16, u8, u16, u64)>,
}

/// The voxels at positions 0 and 1 along axis `k` of a block.
#[inline]
fn low_layers(k: usize) -> Mask {
    match k {
        0 => [0x0303_0303_0303_0303; 8],
        1 => [0xffff; 8],
        _ => [u64::MAX, u64::MAX, 0, 0, 0, 0, 0, 0],
    }
}

/// The voxels of `m` with no voxel of `m` one or two before them along axis `k` in the block.
#[inline]
fn starts_in_block(m: &Mask, k: usize) -> Mask {
    let (up1, up2) = (blockmask::shift_up(m, k, 1), blockmask::shift_up(m, k, 2));
    std::array::from_fn(|z| m[z] & !up1[z] & !up2[z])
}

/// The crossings of one map block's voxels inside it, in weight units (see [`Units`]): a voxel
/// starts a crossing of a set when no voxel of the set with the same column class lies one or
/// two voxels before it along the class's axis (by bit masks); those at positions 0 and 1 are
/// left to [`total_areas`] to check against the block before. `weight`: scratch, by local index.
fn block_crossings(block: &Block, s2: f32, units: &Units, subsets: &impl Fn(&Voxel) -> u8, weight: &mut [f32; 512]) -> BlockCrossings {
    let mut out = BlockCrossings { all: 0, sub: [0; 8], class: [[0; 8]; CLASSES], subsets: [[0; 8]; 8], candidates: Vec::new() };
    if let Some((k, w)) = uniform_block(block, s2) {
        let mut sub = [[0u64; 8]; 8];
        for (l, x) in block.iter() {
            let m = subsets(x);
            for (s, mask) in sub.iter_mut().enumerate() {
                mask[(l >> 6) as usize] |= ((m >> s & 1) as u64) << (l & 63);
            }
        }
        let q = units.of(w);
        out.all = q * crossings_in_block(&block.mask, k);
        out.sub = sub.map(|m| q * crossings_in_block(&m, k));
        // (Its class masks stay empty: see `class`.)
        out.subsets = sub;
        return out;
    }
    // Each voxel's class (as [`column_key`] gives it: the axis of [`dominant`] and the sign of
    // that component), weight and subsets, a mask word at a time.
    let mut used = 0u8;
    let mut voxels = block.voxels.iter();
    for (word, &mask) in block.mask.iter().enumerate() {
        let mut bits = mask;
        while bits != 0 {
            let b = bits.trailing_zeros();
            bits &= bits - 1;
            let Some(x) = voxels.next() else { break };
            let n = x.normal().unwrap_or([0.0, 0.0, 1.0]);
            let a = n.map(f32::abs);
            let (k, nk) = if a[0] >= a[1] && a[0] >= a[2] {
                (0, n[0])
            } else if a[1] >= a[2] {
                (1, n[1])
            } else {
                (2, n[2])
            };
            let bit = 1u64 << b;
            out.class[2 * k + (nk >= 0.0) as usize][word] |= bit;
            weight[word << 6 | b as usize] = s2 / nk.abs().max(1e-3);
            let mut m = subsets(x);
            used |= m;
            while m != 0 {
                out.subsets[m.trailing_zeros() as usize][word] |= bit;
                m &= m - 1;
            }
        }
    }
    let sum = |m: &Mask| MaskIter::new(*m).map(|l| units.of(weight[l as usize])).sum::<u64>();
    for (c, cm) in out.class.iter().enumerate() {
        if blockmask::is_empty(cm) {
            continue;
        }
        let k = c / 2;
        let low = low_layers(k);
        // This class's starts in the block: of all voxels (entry 8) and of each subset used;
        // those in the low layers become candidates, the others count now.
        let mut starts = [[0u64; 8]; 9];
        starts[8] = starts_in_block(cm, k);
        let mut bits = used;
        while bits != 0 {
            let s = bits.trailing_zeros() as usize;
            bits &= bits - 1;
            starts[s] = starts_in_block(&blockmask::and(cm, &out.subsets[s]), k);
        }
        let mut candidates = [0u64; 8];
        for (s, m) in starts.iter().enumerate() {
            if s < 8 && used >> s & 1 == 0 {
                continue;
            }
            candidates = blockmask::or(&candidates, &blockmask::and(m, &low));
            let sure = sum(&blockmask::and_not(m, &low));
            if s == 8 {
                out.all += sure;
            } else {
                out.sub[s] += sure;
            }
        }
        for l in MaskIter::new(candidates) {
            let (word, bit) = ((l >> 6) as usize, 1u64 << (l & 63));
            let mut sets = ((starts[8][word] & bit != 0) as u16) << 8;
            let mut bits = used;
            while bits != 0 {
                let s = bits.trailing_zeros() as usize;
                bits &= bits - 1;
                sets |= ((starts[s][word] & bit != 0) as u16) << s;
            }
            out.candidates.push((l, c as u8, sets, units.of(weight[l as usize])));
        }
    }
    out
}

/// Areas in m^2 (as [`total_area`] computes them) of the whole surface covered by the map's
/// voxels and of up to eight subsets of it at once: bit `s` of `subsets(voxel)` puts a voxel in
/// subset `s`. Each block's crossings are counted by bit masks ([`block_crossings`]), in
/// parallel over blocks; then, in parallel too, the candidates at each block's low faces
/// against the block before. Weights add up as whole numbers of units ([`Units`]), exactly and
/// so in any order: each figure equals [`total_area`] over that subset, bit for bit, with no
/// sort and no sequential pass over the voxels.
pub fn total_areas(map: &VoxelMap, subsets: impl Fn(&Voxel) -> u8 + Sync) -> (f64, [f64; 8]) {
    BlockTotals::count(map, subsets).areas(map)
}

/// [`total_areas`] in its two passes, so that a caller can read each block's subsets (the
/// pass over the voxels) before the areas are summed.
pub(crate) struct BlockTotals {
    units: Units,
    /// By block slot of the map.
    counted: Vec<BlockCrossings>,
}

impl BlockTotals {
    /// The pass over every block's voxels (in parallel over blocks).
    pub(crate) fn count(map: &VoxelMap, subsets: impl Fn(&Voxel) -> u8 + Sync) -> BlockTotals {
        use rayon::prelude::*;
        let s2 = map.voxel_size() * map.voxel_size();
        let units = Units::new(s2);
        let counted = map
            .blocks
            .par_iter()
            .with_min_len(64)
            .map_init(|| Box::new([0f32; 512]), |weight, block| block_crossings(block, s2, &units, &subsets, weight))
            .collect();
        BlockTotals { units, counted }
    }

    /// The voxels of the block at `slot` (of the map counted) in subset `s` (0..8).
    pub(crate) fn subset(&self, slot: usize, s: usize) -> &Mask {
        &self.counted[slot].subsets[s]
    }

    /// The areas of [`total_areas`] (the candidates at the blocks' low faces checked, in
    /// parallel over blocks, and the sums) of `map`, the map counted.
    pub(crate) fn areas(&self, map: &VoxelMap) -> (f64, [f64; 8]) {
        use rayon::prelude::*;
        let (units, counted) = (&self.units, &self.counted);
        let add = |a: (u128, [u128; 8]), b: (u128, [u128; 8])| (a.0 + b.0, std::array::from_fn(|s| a.1[s] + b.1[s]));
        let (all, sub) = map
            .keys
            .par_iter()
            .zip(counted.par_iter())
            .with_min_len(64)
            .map(|(key, b)| {
                let mut all = b.all as u128;
                let mut sub = b.sub.map(|x| x as u128);
                // The blocks before this one along each axis (looked up once each).
                let mut before: [Option<Option<&BlockCrossings>>; 3] = [None; 3];
                for &(l, c, sets, w) in &b.candidates {
                    let k = c as usize / 2;
                    let prev = *before[k].get_or_insert_with(|| {
                        let mut p = *key;
                        p[k] -= 1;
                        map.index.get(&p).map(|slot| &counted[*slot as usize])
                    });
                    // Its voxels one or two before `l` (positions 7 and 6 there), in each set.
                    let mut kill = 0u16;
                    if let Some(prev) = prev {
                        let shift = 3 * k as u32;
                        let p = (l >> shift) & 7;
                        for &q in if p == 0 { &[7u16, 6][..] } else { &[7u16][..] } {
                            let lq = l - (p << shift) + (q << shift);
                            let (word, bit) = ((lq >> 6) as usize, 1u64 << (lq & 63));
                            if prev.class[c as usize][word] & bit == 0 {
                                continue;
                            }
                            kill |= 1 << 8;
                            let mut bits = sets as u8;
                            while bits != 0 {
                                let s = bits.trailing_zeros() as usize;
                                bits &= bits - 1;
                                kill |= ((prev.subsets[s][word] & bit != 0) as u16) << s;
                            }
                        }
                    }
                    let live = sets & !kill;
                    all += (live >> 8 & 1) as u128 * w as u128;
                    let mut bits = live as u8;
                    while bits != 0 {
                        let s = bits.trailing_zeros() as usize;
                        bits &= bits - 1;
                        sub[s] += w as u128;
                    }
                }
                (all, sub)
            })
            .reduce(|| (0, [0; 8]), add);
        (units.area(all), sub.map(|n| units.area(n)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::query::test_maps::*;

    /// A xorshift64 generator from `seed` (non-zero): the tests' reproducible random numbers.
    fn xorshift(mut seed: u64) -> impl FnMut() -> u64 {
        move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            seed
        }
    }

    /// A 20 x 20 patch facing -z, in the layers `zs`.
    fn patch(zs: &[i32]) -> Vec<VoxelIndex> {
        zs.iter().flat_map(|&z| (0..20).flat_map(move |y| (0..20).map(move |x| [x - 6, y - 3, z]))).collect()
    }

    #[test]
    fn a_flat_patch_is_one_crossing_a_column_by_masks_or_by_walking_its_columns() {
        // One layer inside its blocks (masks), on a block face (walked), two layers inside
        // (masks, one run a column) and two layers across a block face (walked).
        for zs in [&[12][..], &[8], &[11, 12], &[7, 8]] {
            let vs = patch(zs);
            let map = map_with(&vs, [0.0, 0.0, -1.0]);
            let s2 = (map.voxel_size() * map.voxel_size()) as f64;
            let want = 400.0 * s2;
            let (area, normal) = surface_area(&map, &vs);
            assert!((area - want).abs() < 1e-9 * want, "{zs:?}: {area} vs {want}");
            assert_eq!(normal, Some([0.0, 0.0, -1.0]));
            // The same in the whole-map totals, and each subset equal to the per-set figure.
            let (all, sub) = total_areas(&map, |v| (v.hits() == 0) as u8);
            assert!((all - want).abs() < 1e-9 * want, "{zs:?}: {all}");
            assert_eq!(sub[0], total_area(&map, vs.iter().copied()));
            // Half the patch: the other half's columns are no longer the set's.
            let half: Vec<VoxelIndex> = vs.iter().copied().filter(|v| v[0] < 4).collect();
            let (area, _) = surface_area(&map, &half);
            assert!((area - want / 2.0).abs() < 1e-9 * want, "{zs:?}: half {area}");
        }
    }

    #[test]
    fn the_block_counted_totals_equal_the_sorted_column_walk() {
        // A slab 3-6 voxels thick over 4 x 4 x 3 blocks, so that columns along every axis cross
        // block faces, with random normals (a few unknown) and one block of a single normal;
        // three subsets by the stored normals.
        let mut next = xorshift(0x9e37_79b9_7f4a_7c15u64);
        let (mut vs, mut ns) = (Vec::new(), Vec::new());
        for z in -8..16 {
            for y in -16..16 {
                for x in -16..16 {
                    let surface = (x + 2 * y) / 5 - z;
                    if !(0..=(3 + (x & 3))).contains(&surface) || next() % 4 == 0 {
                        continue;
                    }
                    let n = if (x >> 3, y >> 3, z >> 3) == (0, 0, 0) {
                        [0.0, 0.6, -0.8]
                    } else if next() % 17 == 0 {
                        [0.0; 3]
                    } else {
                        let n = [0, 1, 2].map(|_| (next() % 2001) as f32 / 1000.0 - 1.0);
                        let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt().max(1e-6);
                        n.map(|c| c / len)
                    };
                    vs.push([x, y, z]);
                    ns.push(n);
                }
            }
        }
        let map = map_with_normals(&vs, &ns);
        let subsets = |x: &Voxel| (x.normal[0] > 0) as u8 | ((x.normal[1] % 3 == 0) as u8) << 1 | ((x.normal[2] & 4 != 0) as u8) << 5;
        let (all, sub) = total_areas(&map, subsets);
        assert!(all > 0.0);
        assert_eq!(all, total_area(&map, vs.iter().copied()));
        for s in 0..8 {
            let of: Vec<VoxelIndex> = vs.iter().copied().filter(|v| map.voxel(*v).is_some_and(|x| subsets(x) >> s & 1 == 1)).collect();
            assert_eq!(sub[s], total_area(&map, of.iter().copied()), "subset {s}");
            assert_eq!(of.is_empty(), sub[s] == 0.0, "subset {s}");
        }
    }

    #[test]
    fn no_set_of_voxels_exceeds_its_maximum_surface_area() {
        // Sets of 1-40 voxels, scattered (each voxel its own crossing) or in a line, with the
        // normals that weigh a crossing most (the cube diagonals) and random ones.
        let mut next = xorshift(0x2545_f491_4f6c_dd1du64);
        let s3 = 1.0 / 3f32.sqrt();
        let diagonals: Vec<[f32; 3]> = (0..8).map(|i| [0, 1, 2].map(|k| if i >> k & 1 == 1 { -s3 } else { s3 })).collect();
        let mut tightest = 0f64;
        for trial in 0..400 {
            let count = 1 + (next() % 40) as usize;
            let scattered = trial % 2 == 0;
            let vs: Vec<VoxelIndex> = (0..count)
                .map(|i| if scattered { [0, 1, 2].map(|_| (next() % 200) as i32 - 100) } else { [i as i32, 3, -5] })
                .collect::<std::collections::BTreeSet<_>>()
                .into_iter()
                .collect();
            let ns: Vec<[f32; 3]> = vs
                .iter()
                .map(|_| {
                    if trial % 4 < 2 {
                        diagonals[(next() % 8) as usize]
                    } else {
                        let n = [0, 1, 2].map(|_| (next() % 2001) as f32 / 1000.0 - 1.0);
                        let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt().max(1e-6);
                        n.map(|c| c / len)
                    }
                })
                .collect();
            let map = map_with_normals(&vs, &ns);
            let (area, _) = surface_area(&map, &vs);
            let bound = max_surface_area(vs.len(), map.voxel_size());
            assert!(area <= bound, "trial {trial}: {} voxels, area {area} > {bound}", vs.len());
            tightest = tightest.max(area / bound);
        }
        // The diagonals reach the bound to within its rounding.
        assert!(tightest > 0.9999, "largest area / bound {tightest}");
    }
}
