//! A frame point's 27-neighbourhood of map voxels, looked up once and reused across the
//! Gauss-Newton iterations of a stage: they move the point by millimetres, so it rarely leaves
//! its voxel, and the 27 hash probes of each nearest-neighbour search are then spent once
//! instead of once an iteration (each the first time a search reaches it). The search over the kept voxels is
//! [`LocalMap::nearest_within`]'s (radius 1): the same voxels in the same order, the same
//! pruning, so the same nearest point.

use nalgebra::Vector3;

use super::local_map::{scan_voxel, LocalMap, MapPoint, Voxel, BOX_MARGIN_VOXELS};
use super::voxel_key::{floor_i32, VoxelKey};

/// Offset code of the centre voxel: `(dx + 1) * 9 + (dy + 1) * 3 + (dz + 1)` for (0, 0, 0).
const CENTRE: u32 = 13;

/// The codes whose x offset is among the set bits of the index (bit 0: dx = -1, ...), and so on
/// for y and z: a slab filter per axis becomes one AND of three masks.
const X_CODES: [u32; 8] = axis_codes(9);
const Y_CODES: [u32; 8] = axis_codes(3);
const Z_CODES: [u32; 8] = axis_codes(1);

const fn axis_codes(stride: u32) -> [u32; 8] {
    let mut out = [0u32; 8];
    let mut bits = 0;
    while bits < 8 {
        let mut code = 0;
        while code < 27 {
            if bits & (1 << (code / stride % 3)) != 0 {
                out[bits] |= 1 << code;
            }
            code += 1;
        }
        bits += 1;
    }
    out
}

/// The map voxels around one voxel, each looked up the first time a search needs it.
#[derive(Debug, Clone, Copy, Default)]
pub struct Neighbourhood<'a> {
    /// The centre voxel's key; `None` until first used.
    key: Option<VoxelKey>,
    /// Offset codes (bits, see [`CENTRE`]) already looked up.
    probed: u32,
    /// The voxels looked up, by offset code (`None`: empty, or not looked up yet).
    voxels: [Option<&'a Voxel>; 27],
}

impl<'a> Neighbourhood<'a> {
    /// The voxel at offset `code` from the centre `key`, looked up in `map` the first time.
    #[inline]
    fn get(&mut self, map: &'a LocalMap, key: &VoxelKey, code: u32) -> Option<&'a Voxel> {
        if self.probed & (1 << code) == 0 {
            self.probed |= 1 << code;
            let (dx, dy, dz) = ((code / 9) as i32 - 1, (code / 3 % 3) as i32 - 1, (code % 3) as i32 - 1);
            self.voxels[code as usize] = map.voxel(&[key[0] + dx, key[1] + dy, key[2] + dz]);
        }
        self.voxels[code as usize]
    }
}

impl LocalMap {
    /// [`LocalMap::nearest_within`] with `radius_voxels` 1, reusing the voxels `hood` looked up
    /// for earlier queries in the same voxel (it starts afresh when `q` is in another one): the
    /// same voxels searched in the same order with the same pruning, so the same point and
    /// distance.
    #[inline]
    pub fn nearest_within_cached<'a>(
        &'a self,
        q: &Vector3<f32>,
        max_dist: f32,
        hood: &mut Neighbourhood<'a>,
    ) -> Option<(&'a MapPoint, f32)> {
        let inv = self.inv_voxel();
        let max_d2 = max_dist * max_dist;
        let qv = q * inv;
        let k = [floor_i32(qv.x), floor_i32(qv.y), floor_i32(qv.z)];
        if hood.key != Some(k) {
            hood.key = Some(k);
            hood.probed = 0;
        }
        let to_voxel2 = inv * inv;
        let limit = max_d2 * to_voxel2;
        // Squared gap from q to the slab at offset -1, 0, +1 along each axis (as `nearest_within`
        // computes it), and which slabs the ball reaches.
        let gaps = |a: usize| {
            let below = ((qv[a] - k[a] as f32) - BOX_MARGIN_VOXELS).max(0.0);
            let above = (((k[a] + 1) as f32 - qv[a]) - BOX_MARGIN_VOXELS).max(0.0);
            let g = [below * below, 0.0, above * above];
            let reach = (g[0] <= limit) as usize | ((0.0 <= limit) as usize) << 1 | ((g[2] <= limit) as usize) << 2;
            (g, reach)
        };
        let ((gx, rx), (gy, ry), (gz, rz)) = (gaps(0), gaps(1), gaps(2));
        let mut best: Option<(&MapPoint, f32)> = None;
        // q's own voxel first, then the reached neighbours by x, y, z offset.
        if let Some(v) = hood.get(self, &k, CENTRE) {
            scan_voxel(v, q, max_d2, &mut best);
        }
        let mut reached = X_CODES[rx] & Y_CODES[ry] & Z_CODES[rz] & !(1 << CENTRE);
        while reached != 0 {
            let code = reached.trailing_zeros();
            reached &= reached - 1;
            let g = (gx[(code / 9) as usize] + gy[(code / 3 % 3) as usize]) + gz[(code % 3) as usize];
            // A box no nearer than the best point (or than max_dist) holds no better point.
            if g > best.map_or(limit, |(_, b)| b * to_voxel2) {
                continue;
            }
            if let Some(v) = hood.get(self, &k, code) {
                scan_voxel(v, q, max_d2, &mut best);
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::Isometry3;

    use super::*;
    use crate::odometry::config::LocalMapConfig;
    use crate::odometry::local_map::test_point;

    #[test]
    fn cached_search_finds_what_the_direct_search_finds() {
        let mut map = LocalMap::new(LocalMapConfig { voxel_size_m: 0.1, ..LocalMapConfig::default() });
        // A wavy surface with holes, so that neighbourhoods are partly empty.
        let mut pts = Vec::new();
        let mut s = 7u32;
        let mut rnd = || {
            s = s.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (s >> 8) as f32 / (1u32 << 24) as f32
        };
        for _ in 0..4000 {
            let (x, y) = (rnd() * 2.0 - 1.0, rnd() * 2.0 - 1.0);
            if (x * 3.0).sin() * (y * 2.0).cos() > 0.6 {
                continue;
            }
            let z = 1.5 + 0.1 * (x * 4.0).sin() + 0.05 * rnd();
            pts.push(test_point(x, y, z));
        }
        map.integrate(&pts, &Isometry3::identity());
        let mut hood = Neighbourhood::default();
        let mut reused = 0;
        let mut base = Vector3::zeros();
        for i in 0..20_000 {
            // Groups of eight queries a few millimetres apart (as over Gauss-Newton iterations),
            // each group somewhere else.
            if i % 8 == 0 {
                base = Vector3::new(rnd() * 2.0 - 1.0, rnd() * 2.0 - 1.0, 1.4 + 0.3 * rnd());
            }
            let q = base + Vector3::new(rnd(), rnd(), rnd()) * 0.004;
            let max_dist = 0.01 + 0.12 * rnd();
            let before = hood.key;
            let a = map.nearest_within(&q, 1, max_dist);
            let b = map.nearest_within_cached(&q, max_dist, &mut hood);
            if before == hood.key {
                reused += 1;
            }
            assert_eq!(a.map(|(p, d)| (p.position, d.to_bits())), b.map(|(p, d)| (p.position, d.to_bits())), "query {i} at {q:?}");
        }
        assert!(reused > 15_000, "the neighbourhood was reused {reused} times");
    }
}
