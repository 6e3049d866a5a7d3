//! Connected components of a voxel selection along the surface: two selected voxels are joined
//! when they touch (26-neighbourhood) and their normals agree within an angle, so a stain on the
//! floor and one on the wall beside it stay separate regions.

use crate::block::VoxelIndex;
use crate::hash::KeyMap;
use crate::map::VoxelMap;

/// Groups `selected` voxels (each once) into clusters; each cluster lists its voxels.
/// Neighbours join when both normals are known and their dot product is at least `min_normal_dot`,
/// or when either normal is unknown.
pub fn clusters(map: &VoxelMap, selected: &[VoxelIndex], min_normal_dot: f32) -> Vec<Vec<VoxelIndex>> {
    let n = selected.len();
    let mut at: KeyMap<VoxelIndex, u32> = KeyMap::default();
    at.reserve(n);
    let mut normals: Vec<Option<[f32; 3]>> = Vec::with_capacity(n);
    for (i, v) in selected.iter().enumerate() {
        at.insert(*v, i as u32);
        normals.push(map.voxel(*v).and_then(|x| x.normal()));
    }
    let mut parent: Vec<u32> = (0..n as u32).collect();
    // Half of the 26-neighbourhood is enough: each pair is visited once.
    let mut offsets = Vec::with_capacity(13);
    for dz in -1..=1 {
        for dy in -1..=1 {
            for dx in -1..=1 {
                let o = [dx, dy, dz];
                if (dz, dy, dx) > (0, 0, 0) {
                    offsets.push(o);
                }
            }
        }
    }
    for (i, v) in selected.iter().enumerate() {
        for o in &offsets {
            let q = [v[0] + o[0], v[1] + o[1], v[2] + o[2]];
            if let Some(&j) = at.get(&q) {
                let agree = match (normals[i], normals[j as usize]) {
                    (Some(a), Some(b)) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2] >= min_normal_dot,
                    _ => true,
                };
                if agree {
                    union(&mut parent, i as u32, j);
                }
            }
        }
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
