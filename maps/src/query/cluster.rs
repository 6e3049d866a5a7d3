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
    let normals: Vec<Option<[f32; 3]>> = selected.iter().map(|v| map.voxel(*v).and_then(|x| x.normal())).collect();
    let mut index = SelIndex::new(selected);
    let mut parent: Vec<u32> = (0..n as u32).collect();
    // Touching neighbours, found through the block index (a hash probe per neighbour of a
    // million-voxel selection misses the cache nearly every time).
    let touch: Vec<[i32; 3]> = half_offsets(1).collect();
    for bi in 0..index.keys.len() {
        let near = index.near(bi);
        let key = index.keys[bi];
        for &(_, _, i) in index.voxels(bi) {
            let v = selected[i as usize];
            for o in &touch {
                let Some(j) = index.lookup(&near, key, [v[0] + o[0], v[1] + o[1], v[2] + o[2]]) else { continue };
                let agree = match (normals[i as usize], normals[j as usize]) {
                    (Some(a), Some(b)) => dot(a, b) >= min_normal_dot,
                    _ => true,
                };
                if agree {
                    union(&mut parent, i, j);
                }
            }
        }
    }
    if gap > 0 && n > 1 {
        bridge_gaps(&mut index, selected, &normals, min_normal_dot, gap.min(MAX_GAP_VOXELS) as i32 + 1, &mut parent);
    }
    // Each root's cluster, in order of first appearance (a root is a position in `selected`).
    let mut label: Vec<u32> = vec![u32::MAX; n];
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

/// The selection indexed by block: voxels in (block, local) order and each block's mask, so
/// that a neighbour within one block's distance is found by mask and rank, without hashing.
struct SelIndex {
    /// (block, local index, position in the selection), sorted.
    order: Vec<(BlockIndex, u16, u32)>,
    /// Block -> its entry in `keys` and `sel`.
    blocks: KeyMap<BlockIndex, u32>,
    keys: Vec<BlockIndex>,
    sel: Vec<BlockSel>,
}

impl SelIndex {
    fn new(selected: &[VoxelIndex]) -> Self {
        let mut order: Vec<(BlockIndex, u16, u32)> =
            selected.iter().enumerate().map(|(i, v)| (block_of(*v), local_index(*v), i as u32)).collect();
        order.sort_unstable();
        let mut blocks: KeyMap<BlockIndex, u32> = KeyMap::default();
        let mut sel: Vec<BlockSel> = Vec::new();
        let mut keys: Vec<BlockIndex> = Vec::new();
        for (pos, &(b, l, _)) in order.iter().enumerate() {
            if keys.last() != Some(&b) {
                blocks.insert(b, sel.len() as u32);
                keys.push(b);
                sel.push(BlockSel { mask: [0; 8], base: pos as u32, root: MIXED });
            }
            if let Some(s) = sel.last_mut() {
                s.mask[(l >> 6) as usize] |= 1u64 << (l & 63);
            }
        }
        SelIndex { order, blocks, keys, sel }
    }

    /// The entries of block `bi` in `order`.
    fn voxels(&self, bi: usize) -> &[(BlockIndex, u16, u32)] {
        let s = &self.sel[bi];
        let count: u32 = s.mask.iter().map(|m| m.count_ones()).sum();
        &self.order[s.base as usize..(s.base + count) as usize]
    }

    /// The 27 blocks around block `bi` (None where nothing is selected).
    fn near(&self, bi: usize) -> [Option<u32>; 27] {
        let key = self.keys[bi];
        let mut near: [Option<u32>; 27] = [None; 27];
        for (k, slot) in near.iter_mut().enumerate() {
            let d = [(k % 3) as i32 - 1, (k / 3 % 3) as i32 - 1, (k / 9) as i32 - 1];
            *slot = self.blocks.get(&[key[0] + d[0], key[1] + d[1], key[2] + d[2]]).copied();
        }
        near
    }

    /// The selection's position of voxel `q`, if selected; `q` lies within one block of block
    /// `key`, whose neighbourhood is `near`.
    #[inline]
    fn lookup(&self, near: &[Option<u32>; 27], key: BlockIndex, q: VoxelIndex) -> Option<u32> {
        let qb = block_of(q);
        let d = [qb[0] - key[0] + 1, qb[1] - key[1] + 1, qb[2] - key[2] + 1];
        if d.iter().any(|c| !(0..3).contains(c)) {
            return None;
        }
        let s = &self.sel[near[(d[0] + 3 * d[1] + 9 * d[2]) as usize]? as usize];
        let l = local_index(q);
        let (w, bit) = ((l >> 6) as usize, l & 63);
        if s.mask[w] >> bit & 1 == 0 {
            return None;
        }
        let rank = s.mask[..w].iter().map(|m| m.count_ones()).sum::<u32>() + (s.mask[w] & ((1u64 << bit) - 1)).count_ones();
        self.order.get((s.base + rank) as usize).map(|e| e.2)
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
        for &(_, _, i) in index.voxels(bi) {
            let r = find(parent, i);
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
        for &(_, _, i) in index.voxels(bi) {
            let Some(ni) = normals[i as usize] else { continue };
            let v = selected[i as usize];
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
