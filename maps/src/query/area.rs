//! Surface area covered by a set of voxels, from their normals (not voxel count x voxel face).
//!
//! Estimator: project the voxels along the dominant axis `k` of the surface normal `n` and
//! count distinct columns. Each column's footprint (s^2 on the plane normal to `k`) is the
//! projection of a surface patch of area s^2 / |n_k|, so
//!
//! ```text
//! area = s^2 * sum over distinct columns c of 1 / |n_k(c)|
//! ```
//!
//! Counting columns instead of voxels makes the estimate exact for a tilted plane (which
//! crosses 1 + (|n_i| + |n_j|) / |n_k| voxels per column) and insensitive to surface thickness:
//! depth noise or a plane lying exactly on a voxel boundary occupies two layers of voxels, but
//! still one column. For a planar set (the mean normal's length is at least
//! [`PLANAR_AGREEMENT`]) one axis is used for every voxel, from the mean normal; for a curved
//! set each voxel uses its own normal's dominant axis, and columns are distinct per (axis, sign).

use crate::block::VoxelIndex;
use crate::hash::KeyMap;
use crate::map::VoxelMap;

/// A set whose mean unit normal is at least this long is treated as one plane.
pub const PLANAR_AGREEMENT: f32 = 0.7;

/// Area in m^2 of the surface covered by `voxels`, and the area-weighted mean unit normal (None if no voxel has a normal).
pub fn surface_area(map: &VoxelMap, voxels: &[VoxelIndex]) -> (f64, Option<[f32; 3]>) {
    let s = map.voxel_size() as f64;
    let normals: Vec<Option<[f32; 3]>> = voxels.iter().map(|v| map.voxel(*v).and_then(|x| x.normal())).collect();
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
        return (voxels.len() as f64 * s * s, None);
    }
    let len = (m[0] * m[0] + m[1] * m[1] + m[2] * m[2]).sqrt();
    let agreement = len / with_normal as f32;
    let mean = if len > 0.0 { Some(m.map(|c| c / len)) } else { None };
    let dominant = |n: [f32; 3]| -> usize {
        let a = n.map(f32::abs);
        if a[0] >= a[1] && a[0] >= a[2] {
            0
        } else if a[1] >= a[2] {
            1
        } else {
            2
        }
    };
    if let (true, Some(mn)) = (agreement >= PLANAR_AGREEMENT, mean) {
        let k = dominant(mn);
        let mut cols: KeyMap<[i32; 2], ()> = KeyMap::default();
        for v in voxels {
            cols.insert(drop_axis(*v, k), ());
        }
        let area = cols.len() as f64 * s * s / (mn[k].abs() as f64).max(1e-3);
        return (area, mean);
    }
    // Curved: per voxel axis; each distinct (axis, sign, column) adds s^2 / |n_k| of its first voxel.
    let mut cols: KeyMap<[i32; 4], f64> = KeyMap::default();
    let fallback = mean.unwrap_or([0.0, 0.0, 1.0]);
    for (v, n) in voxels.iter().zip(&normals) {
        let n = n.unwrap_or(fallback);
        let k = dominant(n);
        let c = drop_axis(*v, k);
        let key = [k as i32 * 2 + (n[k] >= 0.0) as i32, c[0], c[1], 0];
        cols.entry(key).or_insert(s * s / (n[k].abs() as f64).max(1e-3));
    }
    (cols.values().sum(), mean)
}

fn drop_axis(v: VoxelIndex, k: usize) -> [i32; 2] {
    match k {
        0 => [v[1], v[2]],
        1 => [v[0], v[2]],
        _ => [v[0], v[1]],
    }
}
