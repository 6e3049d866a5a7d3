//! Connected components of a voxel selection along the surface: two selected voxels are joined
//! when they touch (26-neighbourhood) and their normals agree within an angle, so a stain on the
//! floor and one on the wall beside it stay separate regions. Optionally, voxels a few voxels
//! apart are joined too when they lie on one surface (normals known and agreeing, the step
//! between them in both tangent planes): that bridges a thin gap in the detection, such as the
//! cooler crease between a hand print's palm and its fingers, without joining across a depth
//! step (a grab bar in front of a wall) or between stains a hand's width apart.

use crate::block::{block_of, local_index, BlockIndex, VoxelIndex, BLOCK_EDGE};
use crate::hash::KeyMap;
use crate::map::VoxelMap;

/// Largest bridged gap, voxels: the gap search then stays within the neighbouring blocks.
pub const MAX_GAP_VOXELS: u32 = (BLOCK_EDGE - 1) as u32;

/// Largest distance along either voxel's normal, voxel units, of a bridged step: the two voxels
/// lie on one surface (depth noise and the normals' spread are a fraction of a voxel).
const MAX_NORMAL_STEP: f32 = 1.0;

/// Groups `selected` voxels (each once) into clusters; each cluster lists its voxels.
/// Touching neighbours join when both normals are known and their dot product is at least
/// `min_normal_dot`, or when either normal is unknown. With `gap` > 0 (voxels, at most
/// [`MAX_GAP_VOXELS`]), voxels up to `gap + 1` apart on each axis also join when both normals
/// are known, agree, and the step between them is within a voxel of both tangent planes.
pub fn clusters(map: &VoxelMap, selected: &[VoxelIndex], min_normal_dot: f32, gap: u32) -> Vec<Vec<VoxelIndex>> {
    let n = selected.len();
    let mut at: KeyMap<VoxelIndex, u32> = KeyMap::default();
    at.reserve(n);
    let mut normals: Vec<Option<[f32; 3]>> = Vec::with_capacity(n);
    for (i, v) in selected.iter().enumerate() {
        at.insert(*v, i as u32);
        normals.push(map.voxel(*v).and_then(|x| x.normal()));
    }
    let mut parent: Vec<u32> = (0..n as u32).collect();
    for (i, v) in selected.iter().enumerate() {
        for o in half_offsets(1) {
            let q = [v[0] + o[0], v[1] + o[1], v[2] + o[2]];
            if let Some(&j) = at.get(&q) {
                let agree = match (normals[i], normals[j as usize]) {
                    (Some(a), Some(b)) => dot(a, b) >= min_normal_dot,
                    _ => true,
                };
                if agree {
                    union(&mut parent, i as u32, j);
                }
            }
        }
    }
    if gap > 0 && n > 1 {
        bridge_gaps(selected, &normals, min_normal_dot, gap.min(MAX_GAP_VOXELS) as i32 + 1, &mut parent);
    }
    let mut label: KeyMap<u32, usize> = KeyMap::default();
    let mut out: Vec<Vec<VoxelIndex>> = Vec::new();
    for (i, v) in selected.iter().enumerate() {
        let r = find(&mut parent, i as u32);
        let c = *label.entry(r).or_insert_with(|| {
            out.push(Vec::new());
            out.len() - 1
        });
        out[c].push(*v);
    }
    out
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

/// The selected voxels of one block: an occupancy mask and where they start in block order.
struct BlockSel {
    mask: [u64; 8],
    /// Position of the block's first voxel in the block-ordered list.
    base: u32,
    /// The component of all its voxels after the touching pass, or `MIXED`.
    root: u32,
}

const MIXED: u32 = u32::MAX;

/// Joins voxels up to `reach` apart on each axis (see [`clusters`]). Bounded cost: the selection
/// is indexed by block (mask and rank, no hashing per offset), and a block whose neighbouring
/// blocks hold a single component, the same as its own, is skipped, so only places where two
/// components come within a block of each other are searched.
fn bridge_gaps(selected: &[VoxelIndex], normals: &[Option<[f32; 3]>], min_normal_dot: f32, reach: i32, parent: &mut [u32]) {
    // Voxels in (block, local) order, and each block's mask.
    let mut order: Vec<(BlockIndex, u16, u32)> =
        selected.iter().enumerate().map(|(i, v)| (block_of(*v), local_index(*v), i as u32)).collect();
    order.sort_unstable();
    let mut blocks: KeyMap<BlockIndex, u32> = KeyMap::default();
    let mut sel: Vec<BlockSel> = Vec::new();
    let mut keys: Vec<BlockIndex> = Vec::new();
    for (pos, &(b, l, i)) in order.iter().enumerate() {
        if keys.last() != Some(&b) {
            blocks.insert(b, sel.len() as u32);
            keys.push(b);
            sel.push(BlockSel { mask: [0; 8], base: pos as u32, root: find(parent, i) });
        }
        if let Some(s) = sel.last_mut() {
            s.mask[(l >> 6) as usize] |= 1u64 << (l & 63);
            if s.root != MIXED && find(parent, i) != s.root {
                s.root = MIXED;
            }
        }
    }
    let offsets: Vec<[i32; 3]> = half_offsets(reach).filter(|o| o.iter().any(|c| c.abs() > 1)).collect();
    for (bi, key) in keys.iter().enumerate() {
        // The 27 blocks around this one (None where nothing is selected).
        let mut near: [Option<u32>; 27] = [None; 27];
        let mut single = sel[bi].root != MIXED;
        for (k, slot) in near.iter_mut().enumerate() {
            let d = [(k % 3) as i32 - 1, (k / 3 % 3) as i32 - 1, (k / 9) as i32 - 1];
            *slot = blocks.get(&[key[0] + d[0], key[1] + d[1], key[2] + d[2]]).copied();
            if let Some(j) = *slot {
                single &= sel[j as usize].root == sel[bi].root;
            }
        }
        if single {
            continue;
        }
        let start = sel[bi].base as usize;
        let count: u32 = sel[bi].mask.iter().map(|m| m.count_ones()).sum();
        for &(_, _, i) in &order[start..start + count as usize] {
            let Some(ni) = normals[i as usize] else { continue };
            let v = selected[i as usize];
            for o in &offsets {
                let q = [v[0] + o[0], v[1] + o[1], v[2] + o[2]];
                let qb = block_of(q);
                let d = [qb[0] - key[0] + 1, qb[1] - key[1] + 1, qb[2] - key[2] + 1];
                let Some(sj) = near[(d[0] + 3 * d[1] + 9 * d[2]) as usize] else { continue };
                let s = &sel[sj as usize];
                let l = local_index(q);
                let (w, bit) = ((l >> 6) as usize, l & 63);
                if s.mask[w] >> bit & 1 == 0 {
                    continue;
                }
                let rank = s.mask[..w].iter().map(|m| m.count_ones()).sum::<u32>() + (s.mask[w] & ((1u64 << bit) - 1)).count_ones();
                let j = order[(s.base + rank) as usize].2;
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
    use crate::block::{block_of, local_index};
    use crate::map::MapConfig;

    /// A map whose voxels `vs` all have the unit normal `n`.
    fn map_with(vs: &[VoxelIndex], n: [f32; 3]) -> VoxelMap {
        let mut map = VoxelMap::new(MapConfig::default()).unwrap();
        for v in vs {
            let slot = map.block_slot(block_of(*v));
            let l = local_index(*v);
            let mut add = [0u64; 8];
            add[(l >> 6) as usize] = 1 << (l & 63);
            let b = &mut map.blocks[slot];
            b.occupy(&add);
            let x = b.get_mut(l).unwrap();
            x.normal = n.map(|c| (c * 32767.0) as i16);
        }
        map
    }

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
