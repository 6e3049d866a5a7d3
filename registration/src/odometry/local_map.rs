//! The local map: a voxel hash of recent points in the world frame (KISS-ICP's `VoxelHashMap`),
//! a few points per voxel, each with its normal, intensity and intensity gradient. Voxels far
//! from the rig or not refreshed for a while are dropped, and the number of voxels is capped,
//! so the cost of a frame does not grow with the length of the walk.

use nalgebra::{Isometry3, Vector3};

use super::config::LocalMapConfig;
use super::preprocess::FramePoint;
use super::voxel_key::{floor_i32, voxel_key, VoxelHashMap, VoxelKey};

/// One point of the local map, in the world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapPoint {
    /// Position, metres.
    pub position: Vector3<f32>,
    /// Unit surface normal.
    pub normal: Vector3<f32>,
    /// Grey intensity in [0, 1].
    pub intensity: f32,
    /// Intensity gradient in the tangent plane, per metre.
    pub gradient: Vector3<f32>,
    /// Temperature, kelvin (NaN when unknown).
    pub temperature: f32,
    /// Temperature gradient in the tangent plane, kelvin per metre.
    pub temperature_gradient: Vector3<f32>,
    /// Depth it was seen at, metres (its noise grows with it).
    pub depth: f32,
}

/// How much nearer than computed a neighbour voxel's box is taken to be, voxel edges (4 µm of a
/// 4 cm voxel): far above the rounding of the single-precision distances, so that a skipped
/// voxel can never hold a point nearer than the best one found.
pub(super) const BOX_MARGIN_VOXELS: f32 = 1e-4;

/// Largest search radius, voxels, that [`LocalMap::nearest_within`] prunes voxel by voxel
/// (beyond it, it scans every voxel as [`LocalMap::nearest`] does).
const MAX_FAST_RADIUS: i32 = 3;

/// Keeps in `best` the point of `v` nearest to `q` if it is nearer than `best` and within `max_d2`.
#[inline]
pub(super) fn scan_voxel<'a>(v: &'a Voxel, q: &Vector3<f32>, max_d2: f32, best: &mut Option<(&'a MapPoint, f32)>) {
    for (i, p) in v.positions.iter().enumerate() {
        let d2 = (p - q).norm_squared();
        if d2 <= max_d2 && best.is_none_or(|(_, b)| d2 < b) {
            *best = Some((&v.points[i], d2));
        }
    }
}

/// One voxel of the local map: its points, nearest-neighbour data first.
#[derive(Debug)]
pub(super) struct Voxel {
    /// The points' positions alone, contiguous (12 bytes each): what the nearest-neighbour scan
    /// reads, a cache line or two per voxel instead of the whole points.
    positions: Vec<Vector3<f32>>,
    /// The points, in the same order as `positions`.
    points: Vec<MapPoint>,
    /// How many frame points each point averages, in the same order as `points` (empty when the
    /// map keeps points as first seen, `max_point_observations` <= 1).
    observations: Vec<u32>,
    /// Index of the integrated frame that last touched the voxel.
    last_frame: u64,
}

/// A copy with the same spare room: a voxel's lists are made with room for the voxel's points
/// (`Vec::clone` would keep only their length), so a cloned map takes new points as the original
/// does, without growing a list per point.
impl Clone for Voxel {
    fn clone(&self) -> Self {
        fn with_room<T: Clone>(v: &Vec<T>) -> Vec<T> {
            let mut c = Vec::with_capacity(v.capacity());
            c.extend_from_slice(v);
            c
        }
        Voxel {
            positions: with_room(&self.positions),
            points: with_room(&self.points),
            observations: with_room(&self.observations),
            last_frame: self.last_frame,
        }
    }
}

/// Least cosine between a map point's normal and a new observation's for the two to be
/// averaged (about 45 degrees): beyond, the new point is on another surface or the other side.
const MIN_AVERAGE_NORMAL_COS: f32 = 0.7;

/// Moves map point `m`, seen `n` times, along its normal toward the running mean of its
/// observations and `new` (up to `max_obs`, after which new points weigh 1/`max_obs`), and
/// averages its normal the same way: depth noise and quantisation average out, as in a TSDF,
/// without blurring the points along the surface.
fn average_into(m: &mut MapPoint, n: &mut u32, new: &MapPoint, max_obs: u32) {
    if m.normal.dot(&new.normal) < MIN_AVERAGE_NORMAL_COS {
        return;
    }
    *n = (*n + 1).min(max_obs);
    let w = 1.0 / *n as f32;
    let off = m.normal.dot(&(new.position - m.position));
    m.position += m.normal * (off * w);
    let normal = m.normal * (1.0 - w) + new.normal * w;
    if let Some(u) = normal.try_normalize(1e-6) {
        m.normal = u;
    }
}

/// The voxel hash of recent points.
#[derive(Debug, Clone)]
pub struct LocalMap {
    cfg: LocalMapConfig,
    inv_voxel: f32,
    /// Points closer than this to an existing point of their voxel are not added, metres.
    min_spacing2: f32,
    voxels: VoxelHashMap<Voxel>,
    frames: u64,
}

impl LocalMap {
    /// An empty map.
    pub fn new(cfg: LocalMapConfig) -> Self {
        let vs = cfg.voxel_size_m as f32;
        let spacing = vs / (cfg.max_points_per_voxel as f32).sqrt();
        LocalMap { inv_voxel: 1.0 / vs, min_spacing2: spacing * spacing, cfg, voxels: VoxelHashMap::default(), frames: 0 }
    }

    /// Edge of a voxel, metres.
    pub fn voxel_size(&self) -> f32 {
        1.0 / self.inv_voxel
    }

    /// Whether the map holds no point.
    pub fn is_empty(&self) -> bool {
        self.voxels.is_empty()
    }

    /// Number of occupied voxels.
    pub fn voxel_count(&self) -> usize {
        self.voxels.len()
    }

    /// Number of points.
    pub fn point_count(&self) -> usize {
        self.voxels.values().map(|v| v.points.len()).sum()
    }

    /// Number of frames integrated so far.
    pub fn frames_integrated(&self) -> u64 {
        self.frames
    }

    /// Drops every point (after the map can no longer be trusted).
    pub fn clear(&mut self) {
        self.voxels.clear();
    }

    /// Adds a frame's points (RGB frame, with normals) seen from `world_from_rgb`, then drops far,
    /// old and surplus voxels.
    pub fn integrate(&mut self, points: &[FramePoint], world_from_rgb: &Isometry3<f64>) {
        self.frames += 1;
        let frame = self.frames;
        let pose = world_from_rgb.cast::<f32>();
        let rot = pose.rotation;
        let max_pts = self.cfg.max_points_per_voxel;
        let max_obs = self.cfg.max_point_observations;
        for p in points.iter().filter(|p| p.has_normal()) {
            let position = pose * nalgebra::Point3::from(p.position);
            let mp = MapPoint {
                position: position.coords,
                normal: rot * p.normal,
                intensity: p.intensity,
                gradient: rot * p.gradient,
                temperature: p.temperature,
                temperature_gradient: rot * p.temperature_gradient,
                depth: p.position.z,
            };
            let voxel = self.voxels.entry(voxel_key(&mp.position, self.inv_voxel)).or_insert_with(|| Voxel {
                positions: Vec::with_capacity(max_pts.min(8)),
                points: Vec::with_capacity(max_pts.min(8)),
                observations: if max_obs > 1 { Vec::with_capacity(max_pts.min(8)) } else { Vec::new() },
                last_frame: frame,
            });
            voxel.last_frame = frame;
            if max_obs <= 1 {
                // Points as first seen (KISS-ICP): a new point only where none is within the spacing.
                if voxel.points.len() < max_pts && voxel.positions.iter().all(|q| (q - mp.position).norm_squared() >= self.min_spacing2) {
                    voxel.positions.push(mp.position);
                    voxel.points.push(mp);
                }
                continue;
            }
            // The voxel's point within the spacing nearest to the new one, if any, averages it.
            let mut near: Option<(usize, f32)> = None;
            for (i, q) in voxel.positions.iter().enumerate() {
                let d2 = (q - mp.position).norm_squared();
                if d2 < self.min_spacing2 && near.is_none_or(|(_, b)| d2 < b) {
                    near = Some((i, d2));
                }
            }
            match near {
                None if voxel.points.len() < max_pts => {
                    voxel.positions.push(mp.position);
                    voxel.points.push(mp);
                    voxel.observations.push(1);
                }
                Some((i, _)) => {
                    average_into(&mut voxel.points[i], &mut voxel.observations[i], &mp, max_obs);
                    voxel.positions[i] = voxel.points[i].position;
                }
                None => {}
            }
        }
        self.prune(&world_from_rgb.translation.vector.cast::<f32>());
    }

    /// Drops voxels farther than the configured distance from `origin`, older than the
    /// configured age, and the oldest ones beyond the voxel cap.
    fn prune(&mut self, origin: &Vector3<f32>) {
        let max_d2 = (self.cfg.max_distance_m * self.cfg.max_distance_m) as f32;
        let frame = self.frames;
        let max_age = self.cfg.max_age_frames;
        let vs = self.voxel_size();
        self.voxels.retain(|k, v| {
            let c = Vector3::new(k[0] as f32 + 0.5, k[1] as f32 + 0.5, k[2] as f32 + 0.5) * vs;
            frame - v.last_frame <= max_age && (c - origin).norm_squared() <= max_d2
        });
        if self.voxels.len() > self.cfg.max_voxels {
            let mut ages: Vec<u64> = self.voxels.values().map(|v| v.last_frame).collect();
            let excess = self.voxels.len() - self.cfg.max_voxels;
            let (_, cut, _) = ages.select_nth_unstable(excess);
            let cut = *cut;
            let older = self.voxels.values().filter(|v| v.last_frame < cut).count();
            let mut ties_to_drop = excess - older;
            self.voxels.retain(|_, v| {
                if v.last_frame < cut {
                    false
                } else if v.last_frame == cut && ties_to_drop > 0 {
                    ties_to_drop -= 1;
                    false
                } else {
                    true
                }
            });
        }
    }

    /// The map point nearest to `q` (world, metres) among the voxels within `radius_voxels` of
    /// its voxel (1: the 27-neighbourhood), with its squared distance.
    #[inline]
    pub fn nearest(&self, q: &Vector3<f32>, radius_voxels: i32) -> Option<(&MapPoint, f32)> {
        let k = voxel_key(q, self.inv_voxel);
        let mut best: Option<(&MapPoint, f32)> = None;
        let r = radius_voxels.max(0);
        for dx in -r..=r {
            for dy in -r..=r {
                for dz in -r..=r {
                    let key: VoxelKey = [k[0] + dx, k[1] + dy, k[2] + dz];
                    if let Some(v) = self.voxels.get(&key) {
                        for p in &v.points {
                            let d2 = (p.position - q).norm_squared();
                            if best.is_none_or(|(_, b)| d2 < b) {
                                best = Some((p, d2));
                            }
                        }
                    }
                }
            }
        }
        best
    }

    /// The map point nearest to `q` (world, metres) that lies within `max_dist` metres of it,
    /// searched in the voxels within `radius_voxels` of `q`'s voxel: the same answer as
    /// [`LocalMap::nearest`] filtered by `max_dist`, but only the voxels that the ball of radius
    /// `max_dist` reaches are looked up, `q`'s own voxel first, and a neighbour voxel is skipped
    /// unhashed when its box is farther from `q` than the best point found so far.
    #[inline]
    pub fn nearest_within(&self, q: &Vector3<f32>, radius_voxels: i32, max_dist: f32) -> Option<(&MapPoint, f32)> {
        let r = radius_voxels.max(0);
        let max_d2 = max_dist * max_dist;
        if r > MAX_FAST_RADIUS {
            return self.nearest(q, r).filter(|(_, d2)| *d2 <= max_d2);
        }
        // q in voxel units (so `k` is `voxel_key(q)`), and squared distances in voxel edges².
        let qv = q * self.inv_voxel;
        let k = [floor_i32(qv.x), floor_i32(qv.y), floor_i32(qv.z)];
        let to_voxel2 = self.inv_voxel * self.inv_voxel;
        let limit = max_d2 * to_voxel2;
        // Per axis: the voxel coordinates within the radius whose slab the ball reaches, with the
        // squared gap from q to the slab (taken BOX_MARGIN_VOXELS nearer than computed).
        let axis = |a: usize| {
            let mut out = [(0i32, 0.0f32); 2 * MAX_FAST_RADIUS as usize + 1];
            let mut n = 0;
            for c in k[a] - r..=k[a] + r {
                // Only the slab face toward the query can be the nearer one (the query lies in slab
                // k[a]): the same value as the larger of both face distances, without comparing them.
                let g = match c.cmp(&k[a]) {
                    std::cmp::Ordering::Less => ((qv[a] - (c + 1) as f32) - BOX_MARGIN_VOXELS).max(0.0),
                    std::cmp::Ordering::Equal => 0.0,
                    std::cmp::Ordering::Greater => ((c as f32 - qv[a]) - BOX_MARGIN_VOXELS).max(0.0),
                };
                if g * g <= limit {
                    out[n] = (c, g * g);
                    n += 1;
                }
            }
            (out, n)
        };
        let ((xs, nx), (ys, ny), (zs, nz)) = (axis(0), axis(1), axis(2));
        let mut best: Option<(&MapPoint, f32)> = None;
        // q's own voxel first: its nearest point usually rules the neighbours out.
        if let Some(v) = self.voxels.get(&k) {
            scan_voxel(v, q, max_d2, &mut best);
        }
        for &(x, gx) in &xs[..nx] {
            for &(y, gy) in &ys[..ny] {
                let gxy = gx + gy;
                for &(z, gz) in &zs[..nz] {
                    // A box no nearer than the best point (or than max_dist) holds no better point.
                    if gxy + gz > best.map_or(limit, |(_, b)| b * to_voxel2) || [x, y, z] == k {
                        continue;
                    }
                    if let Some(v) = self.voxels.get(&[x, y, z]) {
                        scan_voxel(v, q, max_d2, &mut best);
                    }
                }
            }
        }
        best
    }

    /// One over the voxel edge, 1/metres.
    pub(super) fn inv_voxel(&self) -> f32 {
        self.inv_voxel
    }

    /// The voxel at `key`, if it holds points.
    #[inline]
    pub(super) fn voxel(&self, key: &VoxelKey) -> Option<&Voxel> {
        self.voxels.get(key)
    }

    /// Every point of the map (for display and export).
    pub fn points(&self) -> impl Iterator<Item = &MapPoint> + '_ {
        self.voxels.values().flat_map(|v| v.points.iter())
    }
}

/// A frame point at (x, y, z) metres facing the camera, grey, with no temperature: for tests.
#[cfg(test)]
pub(super) fn test_point(x: f32, y: f32, z: f32) -> FramePoint {
    FramePoint {
        position: Vector3::new(x, y, z),
        normal: Vector3::new(0.0, 0.0, -1.0),
        intensity: 0.5,
        gradient: Vector3::zeros(),
        temperature: f32::NAN,
        temperature_gradient: Vector3::zeros(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use super::test_point as pt;

    #[test]
    fn nearest_finds_the_closest_point_and_far_voxels_are_dropped() {
        let cfg = LocalMapConfig { voxel_size_m: 0.1, max_distance_m: 1.0, ..Default::default() };
        let mut map = LocalMap::new(cfg);
        map.integrate(&[pt(0.0, 0.0, 0.5), pt(0.3, 0.0, 0.5)], &Isometry3::identity());
        let (p, d2) = map.nearest(&Vector3::new(0.02, 0.0, 0.5), 1).expect("a neighbour");
        assert!((p.position.x - 0.0).abs() < 1e-6 && (d2 - 0.0004).abs() < 1e-6);
        assert!(map.nearest(&Vector3::new(0.6, 0.0, 0.5), 1).is_none());
        // Moving the rig 2 m away drops everything that was seen.
        map.integrate(&[], &Isometry3::translation(2.0, 0.0, 0.0));
        assert!(map.is_empty());
    }

    #[test]
    fn nearest_within_is_nearest_filtered_by_the_distance() {
        let cfg = LocalMapConfig { voxel_size_m: 0.04, max_distance_m: 10.0, max_points_per_voxel: 8, ..Default::default() };
        let mut map = LocalMap::new(cfg);
        // A pseudo-random cloud in a 0.4 m cube (a fixed LCG: the test is deterministic).
        let mut state = 12345u64;
        let mut next = || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((state >> 40) as f32) / (1u64 << 24) as f32 * 0.4 - 0.2
        };
        let cloud: Vec<FramePoint> = (0..4000).map(|_| pt(next(), next(), next())).collect();
        map.integrate(&cloud, &Isometry3::identity());
        for _ in 0..3000 {
            let q = Vector3::new(next(), next(), next());
            for (radius, max_dist) in [(1, 0.01), (1, 0.02), (1, 0.035), (1, 0.06), (1, 0.2), (0, 0.03), (2, 0.07)] {
                let all = map.nearest(&q, radius).filter(|(_, d2)| *d2 <= max_dist * max_dist);
                let within = map.nearest_within(&q, radius, max_dist);
                assert_eq!(all.map(|(p, d)| (p.position, d)), within.map(|(p, d)| (p.position, d)), "q {q:?} r {radius} d {max_dist}");
            }
        }
    }

    #[test]
    fn averaged_points_move_along_their_normal_to_the_mean_of_their_observations() {
        let at = |x: f32, z: f32| pt(x, 0.0, z);
        let kept = |max_point_observations| {
            let cfg = LocalMapConfig { voxel_size_m: 0.1, max_distance_m: 10.0, max_point_observations, ..Default::default() };
            let mut map = LocalMap::new(cfg);
            // One surface point seen at depth 0.50, then at 0.51 and 0.52, 1 mm to the side.
            for (x, z) in [(0.05, 0.50), (0.051, 0.51), (0.049, 0.52)] {
                map.integrate(&[at(x, z)], &Isometry3::identity());
            }
            map.points().map(|p| p.position).collect::<Vec<_>>()
        };
        // As first seen: the later observations are within the spacing and dropped.
        let first = kept(0);
        assert_eq!(first.len(), 1);
        assert!((first[0].z - 0.50).abs() < 1e-6);
        // Averaged: the depth is the mean (normal along z), the position along the surface stays.
        let mean = kept(16);
        assert_eq!(mean.len(), 1);
        assert!((mean[0].z - 0.51).abs() < 1e-5 && (mean[0].x - 0.05).abs() < 1e-6, "{:?}", mean[0]);
        // Capped at 2 observations: each new one weighs a half (0.50 -> 0.505 -> 0.5125).
        let capped = kept(2);
        assert!((capped[0].z - 0.5125).abs() < 1e-5, "{:?}", capped[0]);
    }

    #[test]
    fn voxel_cap_keeps_the_newest() {
        let cfg = LocalMapConfig { voxel_size_m: 0.1, max_voxels: 5, max_distance_m: 100.0, ..Default::default() };
        let mut map = LocalMap::new(cfg);
        for i in 0..20 {
            map.integrate(&[pt(i as f32 * 0.1 + 0.05, 0.05, 0.05)], &Isometry3::identity());
        }
        assert_eq!(map.voxel_count(), 5);
        assert!(map.nearest(&Vector3::new(1.95, 0.05, 0.05), 1).is_some());
        assert!(map.nearest(&Vector3::new(0.05, 0.05, 0.05), 1).is_none());
    }
}
