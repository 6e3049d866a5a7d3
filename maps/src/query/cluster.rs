//! Connected components of a voxel selection along the surface: two selected voxels are joined
//! when they touch (26-neighbourhood) and their normals agree within an angle, so a stain on the
//! floor and one on the wall beside it stay separate regions. Optionally, voxels a few voxels
//! apart are joined too when they lie on one surface (normals known and agreeing, the step
//! between them in both tangent planes): that bridges a thin gap in the detection, such as the
//! cooler crease between a hand print's palm and its fingers, without joining across a depth
//! step (a grab bar in front of a wall) or between stains a hand's width apart.

use crate::block::{block_of, local_index, BlockIndex, MaskIter, VoxelIndex, BLOCK_EDGE};
use crate::hash::KeyMap;
use crate::map::VoxelMap;
use crate::query::blockmask::{self, Mask};
use crate::voxel::Voxel;

/// One block's share of the clustering's scratch: its union-find entries and its decoded normals.
type BlockScratch<'s> = (&'s mut [u32], &'s mut [Option<[f32; 3]>]);

/// Largest bridged gap, voxels: the gap search then stays within the neighbouring blocks.
pub const MAX_GAP_VOXELS: u32 = (BLOCK_EDGE - 1) as u32;

/// Largest distance along either voxel's normal, voxel units, of a bridged step: the two voxels
/// lie on one surface (depth noise and the normals' spread are a fraction of a voxel).
const MAX_NORMAL_STEP: f32 = 1.0;

/// How far above the normal-agreement cosine the cosine of a bound on the angle between two
/// blocks' normals must be for every pair of them to agree without testing each pair: well
/// above the f32 rounding of a voxel's dot product (about 1e-7).
const DOT_MARGIN: f64 = 1e-5;

/// Groups `selected` voxels (each once) into clusters; each cluster lists its voxels.
/// Touching neighbours join when both normals are known and their dot product is at least
/// `min_normal_dot`, or when either normal is unknown. With `gap` > 0 (voxels, at most
/// [`MAX_GAP_VOXELS`]), voxels up to `gap + 1` apart on each axis also join when both normals
/// are known, agree, and the step between them is within a voxel of both tangent planes.
///
/// Clusters come in the order of their first voxel in `selected`, and list their voxels in
/// that order. The touching pass works per block, in parallel over blocks (rayon): each block's
/// voxels are labelled from its own mask and normals (by bit masks where every normal of the
/// block lies in a cone narrow enough that every pair agrees, else voxel by voxel), then the
/// pairs across block faces give edges between those labels, and one union-find over the edges
/// merges them.
pub fn clusters(map: &VoxelMap, selected: &[VoxelIndex], min_normal_dot: f32, gap: u32) -> Vec<Vec<VoxelIndex>> {
    clusters_on(has_popcnt(), map, selected, SelIndex::new(selected), min_normal_dot, gap, 1)
}

/// [`clusters`] of a selection in block order (as [`VoxelMap::select`] gives it) given also as
/// its blocks' masks (`blocks`: each block with selected voxels, in the same order), so that
/// the selection need not be indexed voxel by voxel, listing only the clusters of at least
/// `min_voxels` voxels (in the same order): a query that drops small regions need not gather
/// the voxels of the many tiny ones.
pub(crate) fn clusters_of_blocks(
    map: &VoxelMap,
    selected: &[VoxelIndex],
    blocks: &[(BlockIndex, Mask)],
    min_normal_dot: f32,
    gap: u32,
    min_voxels: usize,
) -> Vec<Vec<VoxelIndex>> {
    let index = SelIndex::of_blocks(blocks);
    clusters_on(has_popcnt(), map, selected, index, min_normal_dot, gap, min_voxels)
}

/// Whether this CPU has the POPCNT instruction (the default build targets baseline x86-64,
/// whose `count_ones` is a software popcount of about 15 instructions).
fn has_popcnt() -> bool {
    #[cfg(target_arch = "x86_64")]
    return std::arch::is_x86_feature_detected!("popcnt");
    #[cfg(not(target_arch = "x86_64"))]
    false
}

/// Defines `$name`, which runs `$body` (an always-inlined function of `$args`) compiled with
/// POPCNT where its first argument `popcnt` is set (the caller has checked the CPU), as built
/// otherwise: the per-block passes rank voxels by popcount.
macro_rules! popcnt_dispatch {
    ($(#[$doc:meta])* fn $name:ident($($arg:ident: $ty:ty),*) $(-> $ret:ty)? = $body:ident) => {
        $(#[$doc])*
        #[allow(clippy::too_many_arguments)]
        fn $name(popcnt: bool, $($arg: $ty),*) $(-> $ret)? {
            #[cfg(target_arch = "x86_64")]
            if popcnt {
                #[target_feature(enable = "popcnt")]
                #[allow(clippy::too_many_arguments)]
                fn with_popcnt($($arg: $ty),*) $(-> $ret)? {
                    $body($($arg),*)
                }
                #[allow(unsafe_code)]
                // SAFETY: `popcnt` is set only where `is_x86_feature_detected!("popcnt")` holds.
                return unsafe { with_popcnt($($arg),*) };
            }
            let _ = popcnt;
            $body($($arg),*)
        }
    };
}

popcnt_dispatch! {
    /// [`SelIndex::cone_into`], with POPCNT where `popcnt` is set.
    fn cone_into_on(index: &SelIndex, map: &VoxelMap, bi: usize, out: &mut [Option<[f32; 3]>]) -> (Cone, bool) = cone_into
}

popcnt_dispatch! {
    /// [`label_block`], with POPCNT where `popcnt` is set.
    fn label_block_on(
        index: &SelIndex,
        map: &VoxelMap,
        bi: usize,
        pc: &mut [u32],
        nc: &mut [Option<[f32; 3]>],
        normals_needed: bool,
        whole: bool,
        min_normal_dot: f32
    ) -> Vec<(Mask, u32)> = label_block
}

popcnt_dispatch! {
    /// [`cross_edges`], with POPCNT where `popcnt` is set.
    fn cross_edges_on(
        index: &SelIndex,
        bi: usize,
        near: &[([Option<u32>; 27], u32)],
        parts: &[Vec<(Mask, u32)>],
        parent: &[u32],
        normals: &[Option<[f32; 3]>],
        min_normal_dot: f32,
        out: &mut Vec<(u32, u32)>
    ) = cross_edges
}

/// [`SelIndex::cone_into`] as a function (for [`cone_into_on`]).
#[inline(always)]
fn cone_into(index: &SelIndex, map: &VoxelMap, bi: usize, out: &mut [Option<[f32; 3]>]) -> (Cone, bool) {
    index.cone_into(map, bi, out)
}

/// Labels block `bi` from its own voxels (`pc`: its entries of the union-find forest), by its
/// parts' masks when all its normals agree (`whole`; returns the parts with their roots), else
/// each pair tested; first decodes its normals into `nc` when `normals_needed`.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn label_block(
    index: &SelIndex,
    map: &VoxelMap,
    bi: usize,
    pc: &mut [u32],
    nc: &mut [Option<[f32; 3]>],
    normals_needed: bool,
    whole: bool,
    min_normal_dot: f32,
) -> Vec<(Mask, u32)> {
    let s = &index.sel[bi];
    if normals_needed {
        index.block_normals(map, bi, nc);
    }
    if whole {
        label_by_masks(s, pc)
    } else {
        label_voxel_by_voxel(s, nc, min_normal_dot, pc);
        Vec::new()
    }
}

/// [`clusters_of_blocks`] with `index` the selection's index, the per-block passes compiled
/// with POPCNT where `popcnt` is set (see [`popcnt_dispatch`]).
fn clusters_on(
    popcnt: bool,
    map: &VoxelMap,
    selected: &[VoxelIndex],
    mut index: SelIndex,
    min_normal_dot: f32,
    gap: u32,
    min_voxels: usize,
) -> Vec<Vec<VoxelIndex>> {
    let n = selected.len();
    // Union-find and normals by block-order position (see `SelIndex`); every normal is read
    // when gaps are bridged, else only those of blocks that pair voxel by voxel.
    let (mut parent, normals) = join_touching(popcnt, map, &index, min_normal_dot, gap > 0);
    if gap > 0 && n > 1 {
        bridge_gaps(&mut index, selected, &normals, min_normal_dot, gap.min(MAX_GAP_VOXELS) as i32 + 1, &mut parent);
    }
    // Each position's root. Every link points a higher root at a lower one (and path halving
    // keeps that), so parent[p] <= p: in increasing order, parent[parent[p]] is p's root.
    for p in 0..n {
        parent[p] = parent[parent[p] as usize];
    }
    // Each root's cluster, in order of first appearance in `selected`; the clusters' sizes
    // first, so that each list is allocated once.
    let pos = index.positions_of_selection();
    let mut label: Vec<u32> = vec![u32::MAX; n];
    let mut of: Vec<u32> = Vec::with_capacity(n);
    let mut sizes: Vec<usize> = Vec::new();
    for i in 0..n {
        let r = parent[pos.as_ref().map_or(i, |p| p[i] as usize)] as usize;
        if label[r] == u32::MAX {
            label[r] = sizes.len() as u32;
            sizes.push(0);
        }
        of.push(label[r]);
        sizes[label[r] as usize] += 1;
    }
    // The clusters listed (those of at least `min_voxels`), by label.
    let mut listed: Vec<u32> = Vec::with_capacity(sizes.len());
    let mut out: Vec<Vec<VoxelIndex>> = Vec::new();
    for s in &sizes {
        if *s >= min_voxels {
            listed.push(out.len() as u32);
            out.push(Vec::with_capacity(*s));
        } else {
            listed.push(u32::MAX);
        }
    }
    for (v, l) in selected.iter().zip(&of) {
        if let Some(c) = out.get_mut(listed[*l as usize] as usize) {
            c.push(*v);
        }
    }
    out
}

/// The normals of a block's voxels: none known, or all within `half_angle` (radians) of `axis`.
#[derive(Debug, Clone, Copy)]
enum Cone {
    /// No voxel has a known normal (an unknown normal agrees with every other).
    Free,
    /// Every known normal is within `half_angle` of the unit `axis`.
    Within { axis: [f64; 3], half_angle: f64 },
}

impl Cone {
    /// The cone of `normals` (unknown ones left out).
    fn of(normals: impl Iterator<Item = Option<[f32; 3]>> + Clone) -> Cone {
        let mut sum = [0f64; 3];
        let mut first: Option<[f32; 3]> = None;
        let mut same = true;
        for n in normals.clone().flatten() {
            same &= first.is_none_or(|f| f == n);
            first = first.or(Some(n));
            for k in 0..3 {
                sum[k] += n[k] as f64;
            }
        }
        let Some(first) = first else { return Cone::Free };
        let len = (sum[0] * sum[0] + sum[1] * sum[1] + sum[2] * sum[2]).sqrt();
        if len.is_nan() || len <= 1e-6 {
            return Cone::Within { axis: [0.0, 0.0, 1.0], half_angle: std::f64::consts::PI };
        }
        let axis = sum.map(|c| c / len);
        let cos_to_axis = |n: [f32; 3]| {
            let n = n.map(|c| c as f64);
            (n[0] * axis[0] + n[1] * axis[1] + n[2] * axis[2]) / (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt()
        };
        // One normal throughout (a flat patch) needs one test, not one a voxel.
        let least = if same { cos_to_axis(first) } else { normals.flatten().map(cos_to_axis).fold(1.0, f64::min) };
        Cone::Within { axis, half_angle: least.clamp(-1.0, 1.0).acos() }
    }

    /// Whether every known normal of `self` agrees with every known normal of `other`
    /// (dot product at least `min_normal_dot`), by the bound on the angle between them.
    fn all_agree(&self, other: &Cone, min_normal_dot: f32) -> bool {
        match (self, other) {
            (Cone::Free, _) | (_, Cone::Free) => true,
            (Cone::Within { axis: a, half_angle: ha }, Cone::Within { axis: b, half_angle: hb }) => {
                let between = (a[0] * b[0] + a[1] * b[1] + a[2] * b[2]).clamp(-1.0, 1.0).acos();
                let bound = ha + hb + between;
                bound < std::f64::consts::PI && bound.cos() >= min_normal_dot as f64 + DOT_MARGIN
            }
        }
    }
}

/// Offset `d` (each component -1, 0, 1) of slot `k` of [`SelIndex::near`].
#[inline]
fn slot_offset(k: usize) -> [i32; 3] {
    SLOT_OFFSETS[k]
}

/// [`slot_offset`] of every slot, as a table (the divisions by 3 and 9 showed in the profile).
const SLOT_OFFSETS: [[i32; 3]; 27] = {
    let mut t = [[0i32; 3]; 27];
    let mut k = 0;
    while k < 27 {
        t[k] = [(k % 3) as i32 - 1, (k / 3 % 3) as i32 - 1, (k / 9) as i32 - 1];
        k += 1;
    }
    t
};

/// The slot of [`SelIndex::near`] holding the block itself.
const SELF_SLOT: usize = 13;

/// The offsets within one voxel that come after zero in (z, y, x) order (each pair once).
const HALF: [[i32; 3]; 13] = [
    [1, 0, 0],
    [-1, 1, 0],
    [0, 1, 0],
    [1, 1, 0],
    [-1, -1, 1],
    [0, -1, 1],
    [1, -1, 1],
    [-1, 0, 1],
    [0, 0, 1],
    [1, 0, 1],
    [-1, 1, 1],
    [0, 1, 1],
    [1, 1, 1],
];

/// [`HALF`] as steps of the local index (x + 8 y + 64 z).
const HALF_STEP: [i32; 13] = {
    let mut t = [0i32; 13];
    let mut i = 0;
    while i < 13 {
        t[i] = HALF[i][0] + 8 * HALF[i][1] + 64 * HALF[i][2];
        i += 1;
    }
    t
};

/// Which offsets of [`HALF`] (bit i for offset i) stay inside the block from a voxel on the
/// faces `f`: bit 0 x = 0, bit 1 x = 7, bit 2 y = 0, bit 3 y = 7, bit 4 z = 7 (the offsets
/// never step down in z).
const HALF_INSIDE: [u16; 32] = {
    let mut t = [0u16; 32];
    let mut f = 0;
    while f < 32 {
        let mut i = 0;
        while i < 13 {
            let o = HALF[i];
            let out = (f & 1 != 0 && o[0] < 0)
                || (f & 2 != 0 && o[0] > 0)
                || (f & 4 != 0 && o[1] < 0)
                || (f & 8 != 0 && o[1] > 0)
                || (f & 16 != 0 && o[2] > 0);
            if !out {
                t[f] |= 1 << i;
            }
            i += 1;
        }
        f += 1;
    }
    t
};

/// Which neighbours of local voxel `l` at the offsets of [`HALF`] (bit i for offset i) are set
/// in `mask`, for the offsets that stay inside the block (the others' bits are meaningless: the
/// caller masks them with [`HALF_INSIDE`]). The first four offsets lie in the voxel's slice
/// (bits b + 1, b + 7, b + 8, b + 9 of its word, b = l mod 64), the other nine in the next
/// slice (bits b - 9 ..= b + 9 there, in rows of three).
#[inline(always)]
fn half_neighbours(mask: &Mask, l: u16) -> u16 {
    let (z, b) = ((l >> 6) as usize, (l & 63) as u32);
    let w0 = mask[z] >> b;
    let same = (w0 >> 1 & 1) | (w0 >> 6 & 0b1110);
    let next = match mask.get(z + 1) {
        // The next slice's word with bit b - 9 moved to bit 0.
        Some(&w1) if b >= 9 => w1 >> (b - 9),
        Some(&w1) => w1 << (9 - b),
        None => 0,
    };
    let up = (next & 7) | (next >> 5 & 0b11_1000) | (next >> 10 & 0b1_1100_0000);
    (same | up << 4) as u16
}

/// Whether two normals agree: both known and within the angle, or either unknown.
#[inline]
fn agree(a: Option<[f32; 3]>, b: Option<[f32; 3]>, min_normal_dot: f32) -> bool {
    match (a, b) {
        (Some(a), Some(b)) => dot(a, b) >= min_normal_dot,
        _ => true,
    }
}

/// `v` cut into consecutive pieces of `counts` elements (the blocks' runs in block order).
fn split_by_counts<'a, T>(mut v: &'a mut [T], counts: impl Iterator<Item = usize>) -> Vec<&'a mut [T]> {
    let mut out = Vec::new();
    for c in counts {
        let (a, b) = std::mem::take(&mut v).split_at_mut(c);
        out.push(a);
        v = b;
    }
    out
}

/// Joins every touching pair of selected voxels whose normals agree (see [`clusters`]).
/// Returns the union-find forest over block-order positions and the selected voxels' normals
/// by block-order position: all of them with `all_normals`, else those of the blocks that pair
/// voxel by voxel (the others are left unknown and never read).
fn join_touching(
    popcnt: bool,
    map: &VoxelMap,
    index: &SelIndex,
    min_normal_dot: f32,
    all_normals: bool,
) -> (Vec<u32>, Vec<Option<[f32; 3]>>) {
    use rayon::prelude::*;
    let nb = index.keys.len();
    let n = index.sel.last().map_or(0, |s| (s.base + s.count) as usize);
    // Each block's cone depends on its own voxels only: in parallel over blocks. A block whose
    // normals differ has them decoded on the way (into `normals`, by block-order position).
    let mut normals: Vec<Option<[f32; 3]>> = vec![None; n];
    let counts = || index.sel.iter().map(|s| s.count as usize);
    let (cones, decoded): (Vec<Cone>, Vec<bool>) = split_by_counts(&mut normals, counts())
        .into_par_iter()
        .enumerate()
        .with_min_len(64)
        .map(|(bi, nc)| cone_into_on(popcnt, index, map, bi, nc))
        .unzip();
    // Blocks in which every pair of normals agrees: their voxels join by their parts' masks.
    let whole: Vec<bool> = cones.iter().map(|c| c.all_agree(c, min_normal_dot)).collect();
    // Each block's neighbours, and which of their slots pair by masks (bit k: every voxel pair
    // with slot k is joined by masks, or the slot holds nothing).
    let near: Vec<([Option<u32>; 27], u32)> = (0..nb)
        .into_par_iter()
        .with_min_len(64)
        .map(|bi| {
            let near = index.near(bi);
            let mut by_mask = 0u32;
            for (k, bj) in near.iter().enumerate() {
                let m = match *bj {
                    None => true,
                    Some(bj) => {
                        let bj = bj as usize;
                        whole[bi] && whole[bj] && (k == SELF_SLOT || cones[bi].all_agree(&cones[bj], min_normal_dot))
                    }
                };
                by_mask |= (m as u32) << k;
            }
            (near, by_mask)
        })
        .collect();
    const ALL_SLOTS: u32 = (1 << 27) - 1;
    // Per block, in parallel: its normals where needed, and labels from its own voxels (each
    // voxel's entry of `parent` its label's root, a position in the block); a block joined by
    // masks also lists its parts with their roots.
    let mut parent: Vec<u32> = vec![0; n];
    let pieces: Vec<BlockScratch<'_>> =
        split_by_counts(&mut parent, counts()).into_iter().zip(split_by_counts(&mut normals, counts())).collect();
    let parts: Vec<Vec<(Mask, u32)>> = pieces
        .into_par_iter()
        .enumerate()
        .with_min_len(16)
        .map(|(bi, (pc, nc))| {
            let normals_needed = !decoded[bi] && (all_normals || near[bi].1 != ALL_SLOTS);
            label_block_on(popcnt, index, map, bi, pc, nc, normals_needed, whole[bi], min_normal_dot)
        })
        .collect();
    // The pairs across block faces (each block pair once: the later slots), in parallel over
    // blocks, as edges between the blocks' labels; then one union pass over them.
    let edges: Vec<(u32, u32)> = (0..nb)
        .into_par_iter()
        .with_min_len(16)
        .fold(Vec::new, |mut out, bi| {
            cross_edges_on(popcnt, index, bi, &near, &parts, &parent, &normals, min_normal_dot, &mut out);
            out
        })
        .reduce(Vec::new, |mut a, mut b| {
            a.append(&mut b);
            a
        });
    for (a, b) in edges {
        union(&mut parent, a, b);
    }
    (parent, normals)
}

/// Labels of a block whose voxels all agree: its 26-connected parts, each rooted at its first
/// voxel; `pc` gets each voxel's root (a block-order position). Returns the parts with their roots.
#[inline(always)]
fn label_by_masks(s: &BlockSel, pc: &mut [u32]) -> Vec<(Mask, u32)> {
    let mut masks: Vec<Mask> = Vec::new();
    blockmask::components(&s.mask, &mut masks);
    if masks.len() == 1 {
        pc.fill(s.base);
        return vec![(masks[0], s.base)];
    }
    let mut roots = vec![u32::MAX; masks.len()];
    for (r, l) in MaskIter::new(s.mask).enumerate() {
        let (w, bit) = ((l >> 6) as usize, l & 63);
        let Some(c) = masks.iter().position(|m| m[w] >> bit & 1 == 1) else { continue };
        if roots[c] == u32::MAX {
            roots[c] = s.base + r as u32;
        }
        pc[r] = roots[c];
    }
    masks.into_iter().zip(roots).collect()
}

/// Labels of a block from its voxel pairs inside it, each tested (`nc`: the block's normals in
/// local order); `pc` gets each voxel's root (a block-order position).
#[inline(always)]
fn label_voxel_by_voxel(s: &BlockSel, nc: &[Option<[f32; 3]>], min_normal_dot: f32, pc: &mut [u32]) {
    for (r, p) in pc.iter_mut().enumerate() {
        *p = r as u32;
    }
    for (r, l) in MaskIter::new(s.mask).enumerate() {
        // The offsets whose neighbour lies inside the block, by which faces the voxel is on.
        let (x, y, z) = (l & 7, (l >> 3) & 7, l >> 6);
        let faces =
            (x == 0) as usize | ((x == 7) as usize) << 1 | ((y == 0) as usize) << 2 | ((y == 7) as usize) << 3 | ((z == 7) as usize) << 4;
        // Of those, the ones selected, read from the mask words of the voxel's slice and the
        // next (bit i for offset i of HALF), rather than probed one by one.
        let mut inside = HALF_INSIDE[faces] & half_neighbours(&s.mask, l);
        // The root of r's label, kept across its neighbours (a link makes the lower root the root).
        let mut root = find(pc, r as u32);
        while inside != 0 {
            let o = inside.trailing_zeros() as usize;
            inside &= inside - 1;
            let Some(rq) = s.rank(l as i32 + HALF_STEP[o]) else { continue };
            if agree(nc[r], nc[rq as usize], min_normal_dot) {
                let other = find(pc, rq);
                if other != root {
                    let (lo, hi) = if root < other { (root, other) } else { (other, root) };
                    pc[hi as usize] = lo;
                    root = lo;
                }
            }
        }
    }
    for r in 0..pc.len() as u32 {
        let root = find(pc, r);
        pc[r as usize] = root;
    }
    for p in pc.iter_mut() {
        *p += s.base;
    }
}

/// The offsets within one voxel that lead from a voxel of a block into its neighbour at slot
/// `k` (the components where the slot's offset is nonzero equal it; the others any of -1, 0, 1).
fn offsets_into(k: usize) -> &'static [[i32; 3]] {
    let (offs, n) = &OFFSETS_INTO[k];
    &offs[..*n]
}

/// [`offsets_into`] of every slot: up to 9 offsets each (a face), and how many.
const OFFSETS_INTO: [([[i32; 3]; 9], usize); 27] = {
    let mut t = [([[0i32; 3]; 9], 0usize); 27];
    let mut k = 0;
    while k < 27 {
        let d = SLOT_OFFSETS[k];
        let mut j = 0;
        while j < 27 {
            let o = SLOT_OFFSETS[j];
            if (d[0] == 0 || o[0] == d[0]) && (d[1] == 0 || o[1] == d[1]) && (d[2] == 0 || o[2] == d[2]) && t[k].1 < 9 {
                t[k].0[t[k].1] = o;
                t[k].1 += 1;
            }
            j += 1;
        }
        k += 1;
    }
    t
};

/// Appends the edges (label root, label root) of block `bi`'s touching pairs with its
/// neighbours in the later slots: between the parts of two blocks joined by masks, else each
/// pair of voxels across the face tested. Consecutive repeats are left out.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn cross_edges(
    index: &SelIndex,
    bi: usize,
    near: &[([Option<u32>; 27], u32)],
    parts: &[Vec<(Mask, u32)>],
    parent: &[u32],
    normals: &[Option<[f32; 3]>],
    min_normal_dot: f32,
    out: &mut Vec<(u32, u32)>,
) {
    let (slots, by_mask) = &near[bi];
    let si = &index.sel[bi];
    let mut last = (u32::MAX, u32::MAX);
    let mut push = |e: (u32, u32), out: &mut Vec<(u32, u32)>| {
        if e != last {
            out.push(e);
            last = e;
        }
    };
    for k in SELF_SLOT + 1..27 {
        let Some(bj) = slots[k] else { continue };
        let bj = bj as usize;
        let sj = &index.sel[bj];
        let d = slot_offset(k);
        if by_mask >> k & 1 == 1 {
            for (pa, ra) in &parts[bi] {
                let t = blockmask::touching(pa, d);
                if blockmask::is_empty(&blockmask::and(&t, &sj.mask)) {
                    continue;
                }
                for (pb, rb) in &parts[bj] {
                    if !blockmask::is_empty(&blockmask::and(&t, pb)) {
                        push((*ra, *rb), out);
                    }
                }
            }
            continue;
        }
        // This block's voxels that touch a selected voxel of the other block.
        let cand = blockmask::and(&blockmask::touching(&sj.mask, [-d[0], -d[1], -d[2]]), &si.mask);
        for l in MaskIter::new(cand) {
            let Some(r) = si.rank(l as i32) else { continue };
            let p = (si.base + r) as usize;
            let (x, y, z) = ((l & 7) as i32, ((l >> 3) & 7) as i32, (l >> 6) as i32);
            for o in offsets_into(k) {
                // The neighbour in the other block's local coordinates.
                let q = [x + o[0] - 8 * d[0], y + o[1] - 8 * d[1], z + o[2] - 8 * d[2]];
                if q.iter().any(|c| !(0..8).contains(c)) {
                    continue;
                }
                let Some(rq) = sj.rank(q[0] | q[1] << 3 | q[2] << 6) else { continue };
                let pq = (sj.base + rq) as usize;
                if agree(normals[p], normals[pq], min_normal_dot) {
                    push((parent[p], parent[pq]), out);
                }
            }
        }
    }
}

/// The offsets of the cube of half-width `r` that come after zero in (z, y, x) order: half of
/// the neighbourhood, so each pair is visited once.
fn half_offsets(r: i32) -> impl Iterator<Item = [i32; 3]> {
    (-r..=r)
        .flat_map(move |dz| (-r..=r).flat_map(move |dy| (-r..=r).map(move |dx| [dx, dy, dz])))
        .filter(|o| (o[2], o[1], o[0]) > (0, 0, 0))
}

fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// The slot of [`SelIndex::near`] of block `key` that holds voxel `q`, if `q` lies within one block of it.
#[inline]
fn near_slot(key: BlockIndex, q: VoxelIndex) -> Option<usize> {
    let qb = block_of(q);
    let d = [qb[0] - key[0] + 1, qb[1] - key[1] + 1, qb[2] - key[2] + 1];
    if d.iter().any(|c| !(0..3).contains(c)) {
        return None;
    }
    Some((d[0] + 3 * d[1] + 9 * d[2]) as usize)
}

/// The selected voxels of one block: an occupancy mask and where they start in block order.
struct BlockSel {
    mask: Mask,
    /// Position of the block's first voxel in block order.
    base: u32,
    /// Number of its voxels.
    count: u32,
    /// Its voxels in the words of `mask` before each word (a rank is then one popcount).
    before: [u16; 8],
    /// The component of all its voxels after the touching pass, or `MIXED`.
    root: u32,
}

const MIXED: u32 = u32::MAX;

impl BlockSel {
    /// The rank among the block's selected voxels of local voxel `l` (0..512), if selected.
    #[inline(always)]
    fn rank(&self, l: i32) -> Option<u32> {
        let (w, bit) = ((l >> 6) as usize, l & 63);
        if self.mask[w] >> bit & 1 == 0 {
            return None;
        }
        Some(self.before[w] as u32 + (self.mask[w] & ((1u64 << bit) - 1)).count_ones())
    }
}

/// The first of `voxels`, and whether every one has its stored normal (stops at the first that
/// differs).
fn first_and_same<'a>(mut voxels: impl Iterator<Item = &'a Voxel>) -> (Option<&'a Voxel>, bool) {
    let first = voxels.next();
    let same = first.is_some_and(|f| voxels.all(|x| x.normal == f.normal));
    (first, same)
}

/// A map block with its rank table: a voxel by local index in one popcount.
struct BlockRanks<'a> {
    block: &'a crate::block::Block,
    before: [u32; 8],
}

impl<'a> BlockRanks<'a> {
    #[inline(always)]
    fn new(block: &'a crate::block::Block) -> Self {
        let mut before = [0u32; 8];
        let mut n = 0;
        for (b, m) in before.iter_mut().zip(&block.mask) {
            *b = n;
            n += m.count_ones();
        }
        BlockRanks { block, before }
    }

    /// The voxel at local index `l`, if occupied.
    #[inline(always)]
    fn voxel(&self, l: u16) -> Option<&'a Voxel> {
        let (w, bit) = ((l >> 6) as usize, l & 63);
        let m = self.block.mask[w];
        if m >> bit & 1 == 0 {
            return None;
        }
        self.block.voxels.get((self.before[w] + (m & ((1u64 << bit) - 1)).count_ones()) as usize)
    }
}

/// The selection indexed by block: voxels in (block, local) order and each block's mask, so
/// that a neighbour within one block's distance is found by mask and rank, without hashing.
struct SelIndex {
    /// The selection's position of each voxel in (block, local) order; empty when the selection
    /// is in that order already (grouped by block, local indices increasing, as
    /// [`VoxelMap::select`] returns it), so that no sort is needed.
    perm: Vec<u32>,
    /// Block -> its entry in `keys` and `sel`.
    blocks: KeyMap<BlockIndex, u32>,
    keys: Vec<BlockIndex>,
    sel: Vec<BlockSel>,
}

impl SelIndex {
    fn new(selected: &[VoxelIndex]) -> Self {
        let mut index = Self::grouped(selected).unwrap_or_else(|| Self::sorted(selected));
        index.rank_tables();
        index
    }

    /// The index of a selection in block order from its blocks' masks (see [`clusters_of_blocks`]).
    fn of_blocks(blocks: &[(BlockIndex, Mask)]) -> Self {
        let mut index = SelIndex {
            perm: Vec::new(),
            blocks: KeyMap::default(),
            keys: Vec::with_capacity(blocks.len()),
            sel: Vec::with_capacity(blocks.len()),
        };
        index.blocks.reserve(blocks.len());
        let mut base = 0u32;
        for (b, mask) in blocks {
            let count: u32 = mask.iter().map(|w| w.count_ones()).sum();
            index.blocks.insert(*b, index.sel.len() as u32);
            index.keys.push(*b);
            index.sel.push(BlockSel { mask: *mask, base, count, before: [0; 8], root: MIXED });
            base += count;
        }
        index.rank_tables();
        index
    }

    /// Each block's voxels before each word of its mask.
    fn rank_tables(&mut self) {
        for s in self.sel.iter_mut() {
            let mut n = 0u16;
            for (b, m) in s.before.iter_mut().zip(&s.mask) {
                *b = n;
                n += m.count_ones() as u16;
            }
        }
    }

    /// The index of a selection in any order: its voxels sorted into block order.
    fn sorted(selected: &[VoxelIndex]) -> Self {
        let mut order: Vec<(BlockIndex, u16, u32)> =
            selected.iter().enumerate().map(|(i, v)| (block_of(*v), local_index(*v), i as u32)).collect();
        order.sort_unstable();
        let mut index = SelIndex { perm: Vec::with_capacity(order.len()), blocks: KeyMap::default(), keys: Vec::new(), sel: Vec::new() };
        for (pos, &(b, l, i)) in order.iter().enumerate() {
            index.push(pos as u32, b, l);
            index.perm.push(i);
        }
        index
    }

    /// The index of a selection already in block order (each block's voxels together, local
    /// indices increasing), or None.
    fn grouped(selected: &[VoxelIndex]) -> Option<Self> {
        let mut index = SelIndex { perm: Vec::new(), blocks: KeyMap::default(), keys: Vec::new(), sel: Vec::new() };
        let mut pos = 0;
        while let Some(first) = selected.get(pos) {
            // One block's run: its voxels' bits, local indices increasing.
            let b = block_of(*first);
            if index.blocks.insert(b, index.sel.len() as u32).is_some() {
                return None;
            }
            let mut s = BlockSel { mask: [0; 8], base: pos as u32, count: 0, before: [0; 8], root: MIXED };
            let mut last: i32 = -1;
            for v in &selected[pos..] {
                if block_of(*v) != b {
                    break;
                }
                let l = local_index(*v);
                if l as i32 <= last {
                    return None;
                }
                s.mask[(l >> 6) as usize] |= 1u64 << (l & 63);
                last = l as i32;
                s.count += 1;
            }
            pos += s.count as usize;
            index.keys.push(b);
            index.sel.push(s);
        }
        Some(index)
    }

    /// Adds the voxel at block-order position `pos`, of block `b`, local index `l` (blocks in order).
    fn push(&mut self, pos: u32, b: BlockIndex, l: u16) {
        if self.keys.last() != Some(&b) {
            self.blocks.insert(b, self.sel.len() as u32);
            self.keys.push(b);
            self.sel.push(BlockSel { mask: [0; 8], base: pos, count: 0, before: [0; 8], root: MIXED });
        }
        if let Some(s) = self.sel.last_mut() {
            s.mask[(l >> 6) as usize] |= 1u64 << (l & 63);
            s.count += 1;
        }
    }

    /// The selection's position of the voxel at block-order position `pos`.
    #[inline]
    fn at(&self, pos: u32) -> u32 {
        if self.perm.is_empty() {
            pos
        } else {
            self.perm[pos as usize]
        }
    }

    /// The block-order positions of block `bi`'s voxels.
    fn positions(&self, bi: usize) -> std::ops::Range<u32> {
        let s = &self.sel[bi];
        s.base..s.base + s.count
    }

    /// The normals of block `bi`'s selected voxels in local order (None when unknown or not in
    /// the map) into `out`.
    #[inline(always)]
    fn block_normals(&self, map: &VoxelMap, bi: usize, out: &mut [Option<[f32; 3]>]) {
        let Some(block) = map.block(self.keys[bi]) else { return };
        let s = &self.sel[bi];
        if s.count as usize * 2 >= block.len() && blockmask::is_empty(&blockmask::and_not(&s.mask, &block.mask)) {
            // Most of the block selected, all of the selection in it: one merge walk.
            let mut r = 0;
            for (l, x) in block.iter() {
                if s.mask[(l >> 6) as usize] >> (l & 63) & 1 == 1 {
                    out[r] = x.normal();
                    r += 1;
                }
            }
            return;
        }
        let at = BlockRanks::new(block);
        for (r, l) in MaskIter::new(s.mask).enumerate() {
            out[r] = at.voxel(l).and_then(|x| x.normal());
        }
    }

    /// Each selected voxel's block-order position, by position in the selection; None when
    /// the two orders are the same.
    fn positions_of_selection(&self) -> Option<Vec<u32>> {
        if self.perm.is_empty() {
            return None;
        }
        let mut pos = vec![0u32; self.perm.len()];
        for (p, i) in self.perm.iter().enumerate() {
            pos[*i as usize] = p as u32;
        }
        Some(pos)
    }

    /// The cone of the normals of block `bi`'s selected voxels: from one normal when their stored
    /// normals are all the same (a flat patch), else from each, decoded into `out` (the block's
    /// normals in local order, as [`SelIndex::block_normals`] gives them). Also whether `out`
    /// was filled.
    #[inline(always)]
    fn cone_into(&self, map: &VoxelMap, bi: usize, out: &mut [Option<[f32; 3]>]) -> (Cone, bool) {
        let Some(block) = map.block(self.keys[bi]) else { return (Cone::Free, true) };
        // The selected voxels by rank in the block (a block holds about three times the
        // selection's voxels), up to the first stored normal that differs from the first one's.
        // A selection holding most of the block's voxels walks the block instead.
        let sel = &self.sel[bi];
        let (first, same) = if sel.count as usize * 2 >= block.len() {
            first_and_same(block.iter().filter(|(l, _)| sel.mask[(*l >> 6) as usize] >> (l & 63) & 1 == 1).map(|(_, x)| x))
        } else {
            let at = BlockRanks::new(block);
            first_and_same(MaskIter::new(sel.mask).filter_map(|l| at.voxel(l)))
        };
        match first {
            None => (Cone::Free, false),
            Some(f) if same => (Cone::of(std::iter::once(f.normal())), false),
            Some(_) => {
                self.block_normals(map, bi, out);
                (Cone::of(out.iter().copied()), true)
            }
        }
    }

    /// The 27 blocks around block `bi` (None where nothing is selected), slot `k` at offset [`slot_offset`]`(k)`.
    fn near(&self, bi: usize) -> [Option<u32>; 27] {
        let key = self.keys[bi];
        std::array::from_fn(|k| {
            let d = slot_offset(k);
            self.blocks.get(&[key[0] + d[0], key[1] + d[1], key[2] + d[2]]).copied()
        })
    }

    /// The block-order position of voxel `q` in block `block` (an entry of `sel`), if selected.
    #[inline]
    fn lookup_in(&self, block: Option<u32>, q: VoxelIndex) -> Option<u32> {
        let s = &self.sel[block? as usize];
        Some(s.base + s.rank(local_index(q) as i32)?)
    }

    /// The block-order position of voxel `q`, if selected; `q` lies within one block of block
    /// `key`, whose neighbourhood is `near`.
    #[inline]
    fn lookup(&self, near: &[Option<u32>; 27], key: BlockIndex, q: VoxelIndex) -> Option<u32> {
        self.lookup_in(near[near_slot(key, q)?], q)
    }
}

/// Joins voxels up to `reach` apart on each axis (see [`clusters`]). Bounded cost: the selection
/// is indexed by block (mask and rank, no hashing per offset), and a block whose neighbouring
/// blocks hold a single component, the same as its own, is skipped, so only places where two
/// components come within a block of each other are searched.
fn bridge_gaps(
    index: &mut SelIndex,
    selected: &[VoxelIndex],
    normals: &[Option<[f32; 3]>],
    min_normal_dot: f32,
    reach: i32,
    parent: &mut [u32],
) {
    // Each block's component after the touching pass (MIXED when it holds several).
    for bi in 0..index.keys.len() {
        let mut root = None;
        for p in index.positions(bi) {
            let r = find(parent, p);
            if root.is_some_and(|x| x != r) {
                root = Some(MIXED);
                break;
            }
            root = Some(r);
        }
        index.sel[bi].root = root.unwrap_or(MIXED);
    }
    let index = &*index;
    let offsets: Vec<[i32; 3]> = half_offsets(reach).filter(|o| o.iter().any(|c| c.abs() > 1)).collect();
    for (bi, key) in index.keys.iter().enumerate() {
        let near = index.near(bi);
        let own = index.sel[bi].root;
        let single = own != MIXED && near.iter().flatten().all(|&j| index.sel[j as usize].root == own);
        if single {
            continue;
        }
        for p in index.positions(bi) {
            let i = p;
            let Some(ni) = normals[i as usize] else { continue };
            let v = selected[index.at(p) as usize];
            for o in &offsets {
                let Some(j) = index.lookup(&near, *key, [v[0] + o[0], v[1] + o[1], v[2] + o[2]]) else { continue };
                if find(parent, i) == find(parent, j) {
                    continue;
                }
                let Some(nj) = normals[j as usize] else { continue };
                let step = [o[0] as f32, o[1] as f32, o[2] as f32];
                if dot(ni, nj) >= min_normal_dot && dot(ni, step).abs() <= MAX_NORMAL_STEP && dot(nj, step).abs() <= MAX_NORMAL_STEP {
                    union(parent, i, j);
                }
            }
        }
    }
}

fn find(parent: &mut [u32], mut i: u32) -> u32 {
    while parent[i as usize] != i {
        let p = parent[i as usize];
        parent[i as usize] = parent[p as usize];
        i = p;
    }
    i
}

fn union(parent: &mut [u32], a: u32, b: u32) {
    let (ra, rb) = (find(parent, a), find(parent, b));
    if ra != rb {
        let (lo, hi) = if ra < rb { (ra, rb) } else { (rb, ra) };
        parent[hi as usize] = lo;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::query::test_maps::*;

    /// A square patch of `side` voxels in the plane z = `z`, from (`x0`, `y0`).
    fn patch(x0: i32, y0: i32, z: i32, side: i32) -> Vec<VoxelIndex> {
        (0..side).flat_map(|dy| (0..side).map(move |dx| [x0 + dx, y0 + dy, z])).collect()
    }

    fn sizes(c: &[Vec<VoxelIndex>]) -> Vec<usize> {
        let mut s: Vec<usize> = c.iter().map(|c| c.len()).collect();
        s.sort_unstable();
        s
    }

    #[test]
    fn a_thin_gap_on_one_surface_is_bridged_a_wide_one_is_not() {
        // Palm and finger: 6x6 and 3x3 patches two empty voxels apart, across a block boundary;
        // a third patch five voxels farther.
        let mut vs = patch(0, 0, 4, 6);
        vs.extend(patch(8, 1, 4, 3));
        vs.extend(patch(16, 1, 4, 3));
        let map = map_with(&vs, [0.0, 0.0, -1.0]);
        let dot = 45f32.to_radians().cos();
        assert_eq!(sizes(&clusters(&map, &vs, dot, 0)), vec![9, 9, 36]);
        assert_eq!(sizes(&clusters(&map, &vs, dot, 2)), vec![9, 45]);
        // A gap of five empty voxels is bridged only with a gap setting of at least five.
        assert_eq!(sizes(&clusters(&map, &vs, dot, 4)), vec![9, 45]);
        assert_eq!(sizes(&clusters(&map, &vs, dot, 5)), vec![54]);
    }

    /// Touching clusters by testing every pair of neighbours through a hash of the selection.
    fn clusters_pairwise(map: &VoxelMap, selected: &[VoxelIndex], min_normal_dot: f32) -> Vec<Vec<VoxelIndex>> {
        let at: std::collections::HashMap<VoxelIndex, u32> = selected.iter().enumerate().map(|(i, v)| (*v, i as u32)).collect();
        let normals: Vec<Option<[f32; 3]>> = selected.iter().map(|v| map.voxel(*v).and_then(|x| x.normal())).collect();
        let mut parent: Vec<u32> = (0..selected.len() as u32).collect();
        for (i, v) in selected.iter().enumerate() {
            for o in half_offsets(1) {
                let Some(&j) = at.get(&[v[0] + o[0], v[1] + o[1], v[2] + o[2]]) else { continue };
                let agree = match (normals[i], normals[j as usize]) {
                    (Some(a), Some(b)) => dot(a, b) >= min_normal_dot,
                    _ => true,
                };
                if agree {
                    union(&mut parent, i as u32, j);
                }
            }
        }
        let mut label = vec![u32::MAX; selected.len()];
        let mut out: Vec<Vec<VoxelIndex>> = Vec::new();
        for (i, v) in selected.iter().enumerate() {
            let r = find(&mut parent, i as u32) as usize;
            if label[r] == u32::MAX {
                label[r] = out.len() as u32;
                out.push(Vec::new());
            }
            out[label[r] as usize].push(*v);
        }
        out
    }

    #[test]
    fn block_masks_join_the_same_voxels_as_every_pair_tested() {
        // A 24 x 24 x 4 slab over several blocks, 45 % of it selected: blocks of one flat
        // normal, of normals spread by up to 40 degrees, blocks on either side of a 60 degree
        // fold, and unknown normals here and there.
        let mut seed = 11u64;
        let mut rand = move || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 33) as f32 / (1u64 << 31) as f32
        };
        let (mut vs, mut ns) = (Vec::new(), Vec::new());
        for z in -4i32..0 {
            for y in -8i32..16 {
                for x in -8i32..16 {
                    if rand() > 0.45 {
                        continue;
                    }
                    let n = match (x.div_euclid(8), y.div_euclid(8)) {
                        (-1, _) => [0.0, 0.0, -1.0],
                        (0, _) => {
                            let (a, b) = ((rand() - 0.5) * 0.7, (rand() - 0.5) * 0.7);
                            let l = (a * a + b * b + 1.0f32).sqrt();
                            [a / l, b / l, -1.0 / l]
                        }
                        (_, 1) => [0.0, 0.0, 0.0],
                        _ => [60f32.to_radians().sin(), 0.0, -60f32.to_radians().cos()],
                    };
                    let n = if rand() < 0.05 { [0.0; 3] } else { n };
                    vs.push([x, y, z]);
                    ns.push(n);
                }
            }
        }
        let map = map_with_normals(&vs, &ns);
        // In the map's block order (no sort), and shuffled (sorted into block order inside).
        let in_order = map.select(|_| true);
        let mut shuffled = vs.clone();
        for i in (1..shuffled.len()).rev() {
            shuffled.swap(i, (rand() * i as f32) as usize);
        }
        for deg in [20f32, 45.0, 70.0] {
            let dot = deg.to_radians().cos();
            for sel in [&in_order, &shuffled] {
                let want = clusters_pairwise(&map, sel, dot);
                assert!(want.len() > 1, "{deg}: {} clusters", want.len());
                assert_eq!(clusters(&map, sel, dot, 0), want, "{deg} degrees");
                // The baseline build and the POPCNT one label alike.
                assert_eq!(clusters_on(false, &map, sel, SelIndex::new(sel), dot, 0, 1), want, "{deg} degrees, baseline");
                if has_popcnt() {
                    assert_eq!(clusters_on(true, &map, sel, SelIndex::new(sel), dot, 0, 1), want, "{deg} degrees, popcnt");
                }
                // Listing only the larger clusters keeps them and their order.
                let large: Vec<Vec<VoxelIndex>> = want.iter().filter(|c| c.len() >= 3).cloned().collect();
                assert!(!large.is_empty() && large.len() < want.len(), "{deg}: {} of {}", large.len(), want.len());
                assert_eq!(clusters_on(has_popcnt(), &map, sel, SelIndex::new(sel), dot, 0, 3), large, "{deg} degrees, at least 3");
                if std::ptr::eq(sel, &in_order) {
                    // The same from the selection's block masks.
                    let blocks: Vec<(BlockIndex, Mask)> =
                        map.blocks().map(|(b, x)| (b, *x.mask())).filter(|(_, m)| !blockmask::is_empty(m)).collect();
                    assert_eq!(clusters_of_blocks(&map, sel, &blocks, dot, 0, 3), large, "{deg} degrees, from masks");
                }
            }
        }
    }

    #[test]
    fn a_depth_step_is_not_bridged() {
        // A bar two voxels in front of a wall patch, overlapping it in x and y.
        let wall = patch(0, 0, 10, 6);
        let bar = patch(2, 2, 8, 2);
        let mut vs = wall.clone();
        vs.extend(&bar);
        let map = map_with(&vs, [0.0, 0.0, -1.0]);
        let c = clusters(&map, &vs, 45f32.to_radians().cos(), 3);
        assert_eq!(sizes(&c), vec![4, 36]);
    }
}
