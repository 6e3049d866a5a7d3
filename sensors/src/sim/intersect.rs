//! Analytic ray intersection of the scene's shapes in `f64`: world-axis-aligned boxes by the slab
//! test, rotated boxes, cylinders and balls in their local frames. A scene has a few dozen large
//! shapes, so every ray tests every shape's world box ([`PrimitiveSet`]: `f32` slab tests eight
//! boxes at a time, which the compiler vectorises, on boxes padded so the test is conservative)
//! and only the boxes it enters within the best distance so far get the exact `f64` test. This
//! replaced parry3d's BVH and its GJK cylinder cast, which cost ~3600 instructions a ray (see
//! `docs/simulator.md`, ## Speed).
//!
//! Shapes are solid: a ray starting inside one hits it at distance 0 (as parry's `solid = true`).

use nalgebra::{Isometry3, Point3, Vector3};

use super::scene::Shape;

/// A ray with its per-axis reciprocal direction, for slab tests.
#[derive(Debug, Clone, Copy)]
pub struct RayF64 {
    /// Start, world metres.
    pub origin: Point3<f64>,
    /// Unit direction, world.
    pub dir: Vector3<f64>,
    /// `1 / dir` per axis (infinite along axes the ray is parallel to).
    pub inv_dir: Vector3<f64>,
}

impl RayF64 {
    /// The ray from `origin` along unit `dir`.
    #[inline]
    pub fn new(origin: Point3<f64>, dir: Vector3<f64>) -> Self {
        RayF64 { origin, dir, inv_dir: dir.map(|c| 1.0 / c) }
    }
}

/// Entry and exit distances of a ray through the box `[lo, hi]` with the axis it enters by,
/// clipped to `[0, max_m]`; `None` if it misses.
#[inline]
fn slab(o: &Point3<f64>, inv: &Vector3<f64>, lo: &[f64; 3], hi: &[f64; 3], max_m: f64) -> Option<(f64, f64, usize)> {
    let (mut t0, mut t1, mut axis) = (f64::NEG_INFINITY, f64::INFINITY, usize::MAX);
    for k in 0..3 {
        let a = (lo[k] - o[k]) * inv[k];
        let b = (hi[k] - o[k]) * inv[k];
        // `f64::min/max` drop a NaN (0 * inf: the ray lies in a slab plane), so it does not constrain.
        let (near, far) = (a.min(b), a.max(b));
        if near > t0 {
            t0 = near;
            axis = k;
        }
        t1 = t1.min(far);
    }
    (t0 <= t1 && t1 >= 0.0 && t0 <= max_m).then_some((t0, t1, axis))
}

/// Nearest hit of a ray with one shape: distance (metres) and outward unit normal (world).
pub type ShapeHit = (f64, Vector3<f64>);

/// One shape prepared for ray casting: its world box and what the exact test needs.
#[derive(Debug, Clone)]
pub struct Primitive {
    /// World axis-aligned bounding box, minimum corner, metres.
    pub lo: [f64; 3],
    /// World axis-aligned bounding box, maximum corner, metres.
    pub hi: [f64; 3],
    kind: Kind,
}

#[derive(Debug, Clone)]
enum Kind {
    /// A box whose local axes are the world axes: the bounding box is the shape.
    AxisBox,
    /// A rotated box with half extents in metres.
    Box { local_from_world: Isometry3<f64>, world_from_local: Isometry3<f64>, half: [f64; 3] },
    /// A cylinder along local y.
    Cylinder { local_from_world: Isometry3<f64>, world_from_local: Isometry3<f64>, half_height: f64, radius: f64 },
    /// A ball.
    Ball { centre: Point3<f64>, radius: f64 },
}

impl Primitive {
    /// Prepares `shape` placed at `world_from_local`.
    pub fn new(shape: &Shape, world_from_local: &Isometry3<f64>) -> Self {
        let half = match *shape {
            Shape::Cuboid { half } => half,
            Shape::Cylinder { half_height, radius } => [radius, half_height, radius],
            Shape::Ball { radius } => [radius; 3],
        };
        // World box of the local box (exact for boxes, conservative for cylinders and balls).
        let r = world_from_local.rotation.to_rotation_matrix();
        let c = world_from_local.translation.vector;
        let mut lo = [0.0; 3];
        let mut hi = [0.0; 3];
        for i in 0..3 {
            let ext: f64 = (0..3).map(|j| r[(i, j)].abs() * half[j]).sum();
            lo[i] = c[i] - ext;
            hi[i] = c[i] + ext;
        }
        let local_from_world = world_from_local.inverse();
        let axis_aligned = world_from_local.rotation.angle() == 0.0;
        let kind = match *shape {
            Shape::Cuboid { .. } if axis_aligned => Kind::AxisBox,
            Shape::Cuboid { half } => Kind::Box { local_from_world, world_from_local: *world_from_local, half },
            Shape::Cylinder { half_height, radius } => {
                Kind::Cylinder { local_from_world, world_from_local: *world_from_local, half_height, radius }
            }
            Shape::Ball { radius } => Kind::Ball { centre: Point3::from(c), radius },
        };
        if let Kind::AxisBox = kind {
            // The box itself: no padding, so its faces are exact.
            return Primitive { lo, hi, kind };
        }
        let pad = 1e-9;
        Primitive { lo: lo.map(|v| v - pad), hi: hi.map(|v| v + pad), kind }
    }

    /// The nearest hit of `ray` with this shape within `max_m` metres.
    #[inline]
    pub fn cast(&self, ray: &RayF64, max_m: f64) -> Option<ShapeHit> {
        let (t0, _, axis) = slab(&ray.origin, &ray.inv_dir, &self.lo, &self.hi, max_m)?;
        match &self.kind {
            Kind::AxisBox => {
                if t0 <= 0.0 || axis == usize::MAX {
                    return Some((0.0, -ray.dir));
                }
                let mut n = Vector3::zeros();
                n[axis] = -ray.dir[axis].signum();
                Some((t0, n))
            }
            Kind::Box { local_from_world, world_from_local, half } => {
                let o = local_from_world * ray.origin;
                let d = local_from_world * ray.dir;
                let lo = half.map(|h| -h);
                let (t0, _, axis) = slab(&o, &d.map(|c| 1.0 / c), &lo, half, max_m)?;
                if t0 <= 0.0 || axis == usize::MAX {
                    return Some((0.0, -ray.dir));
                }
                let mut n = Vector3::zeros();
                n[axis] = -d[axis].signum();
                Some((t0, world_from_local * n))
            }
            Kind::Cylinder { local_from_world, world_from_local, half_height, radius } => {
                let o = local_from_world * ray.origin;
                let d = local_from_world * ray.dir;
                let (t, n) = cylinder_local(&o, &d, *half_height, *radius, max_m)?;
                Some((t, world_from_local * n))
            }
            Kind::Ball { centre, radius } => {
                let oc = ray.origin - centre;
                let b = oc.dot(&ray.dir);
                let c = oc.norm_squared() - radius * radius;
                if c <= 0.0 {
                    return Some((0.0, -ray.dir));
                }
                let disc = b * b - c;
                if disc < 0.0 {
                    return None;
                }
                let t = -b - disc.sqrt();
                (t >= 0.0 && t <= max_m).then(|| (t, (oc + ray.dir * t) / *radius))
            }
        }
    }
}

/// Boxes tested together by one vectorised slab test.
const LANES: usize = 8;

/// Padding of the `f32` culling boxes, metres: far more than the `f32` rounding of a ray at 20 m
/// (~1e-6 m), so a box the exact test hits is never culled.
const CULL_PAD_M: f32 = 1e-4;

/// World boxes of [`LANES`] primitives, structure of arrays (unused lanes hold a box far away).
#[derive(Debug, Clone)]
struct BoxLanes {
    lo: [[f32; LANES]; 3],
    hi: [[f32; LANES]; 3],
}

/// Packs the world boxes of `prims` (visited in order) into [`LANES`]-wide culling boxes.
fn pack_lanes<'a>(prims: impl ExactSizeIterator<Item = &'a Primitive>) -> Vec<BoxLanes> {
    let far = 1e30f32;
    let mut lanes: Vec<BoxLanes> = Vec::with_capacity(prims.len().div_ceil(LANES));
    for (i, p) in prims.enumerate() {
        if i % LANES == 0 {
            lanes.push(BoxLanes { lo: [[far; LANES]; 3], hi: [[far; LANES]; 3] });
        }
        let (b, l) = (lanes.len() - 1, i % LANES);
        for k in 0..3 {
            lanes[b].lo[k][l] = p.lo[k] as f32 - CULL_PAD_M;
            lanes[b].hi[k][l] = p.hi[k] as f32 + CULL_PAD_M;
        }
    }
    lanes
}

/// Nearest hit over the primitives `prim(i)` packed in `lanes`; `global(i)` is the index reported.
#[inline]
fn cast_lanes<'a>(
    lanes: &[BoxLanes],
    n: usize,
    prim: impl Fn(usize) -> &'a Primitive,
    global: impl Fn(usize) -> u32,
    ray: &RayF64,
    max_m: f64,
) -> Option<(f64, Vector3<f64>, u32)> {
    let o = ray.origin.coords.map(|c| c as f32);
    let inv = ray.inv_dir.map(|c| c as f32);
    let mut best: Option<(f64, Vector3<f64>, u32)> = None;
    let mut reach = max_m;
    for (c, b) in lanes.iter().enumerate() {
        let mut near = [f32::NEG_INFINITY; LANES];
        let mut far = [f32::INFINITY; LANES];
        // Plain comparisons (not `f32::min`) so this compiles to packed min/max; a NaN (0 * inf,
        // the ray in a slab plane) leaves `near` and `far` as they were: conservative.
        for k in 0..3 {
            for l in 0..LANES {
                let t0 = (b.lo[k][l] - o[k]) * inv[k];
                let t1 = (b.hi[k][l] - o[k]) * inv[k];
                let (lo, hi) = if t0 < t1 { (t0, t1) } else { (t1, t0) };
                near[l] = if lo > near[l] { lo } else { near[l] };
                far[l] = if hi < far[l] { hi } else { far[l] };
            }
        }
        let limit = reach as f32 + 1e-3;
        let mut mask = 0u32;
        for l in 0..LANES {
            mask |= ((near[l] <= far[l] && far[l] >= 0.0 && near[l] <= limit) as u32) << l;
        }
        while mask != 0 {
            let l = mask.trailing_zeros() as usize;
            mask &= mask - 1;
            let i = c * LANES + l;
            if i >= n {
                break;
            }
            if let Some((t, nrm)) = prim(i).cast(ray, reach) {
                if best.is_none_or(|bh| t < bh.0) {
                    best = Some((t, nrm, global(i)));
                    reach = t;
                }
            }
        }
    }
    best
}

/// The shapes of a scene prepared for nearest-hit ray casting.
#[derive(Debug, Clone, Default)]
pub struct PrimitiveSet {
    prims: Vec<Primitive>,
    lanes: Vec<BoxLanes>,
}

impl PrimitiveSet {
    /// Prepares the shapes, in order (hits are reported by index into `prims`).
    pub fn new(prims: Vec<Primitive>) -> Self {
        let lanes = pack_lanes(prims.iter());
        PrimitiveSet { prims, lanes }
    }

    /// Number of primitives.
    pub fn len(&self) -> usize {
        self.prims.len()
    }

    /// Whether there are no primitives.
    pub fn is_empty(&self) -> bool {
        self.prims.is_empty()
    }

    /// The primitives, in order.
    pub fn primitives(&self) -> &[Primitive] {
        &self.prims
    }

    /// The nearest hit of `ray` within `max_m` metres: distance, outward unit normal, primitive
    /// index (the first primitive wins a tie).
    pub fn cast(&self, ray: &RayF64, max_m: f64) -> Option<(f64, Vector3<f64>, u32)> {
        cast_lanes(&self.lanes, self.prims.len(), |i| &self.prims[i], |i| i as u32, ray, max_m)
    }

    /// The primitives with the given indices (ascending), cast together; hits report indices into this set.
    pub fn subset(&self, indices: Vec<u32>) -> PrimitiveSubset<'_> {
        let lanes = pack_lanes(indices.iter().map(|&i| &self.prims[i as usize]));
        PrimitiveSubset { set: self, indices, lanes }
    }
}

/// Some primitives of a [`PrimitiveSet`] (e.g. those a bundle of rays can reach), cast together.
#[derive(Debug, Clone)]
pub struct PrimitiveSubset<'a> {
    set: &'a PrimitiveSet,
    indices: Vec<u32>,
    lanes: Vec<BoxLanes>,
}

impl PrimitiveSubset<'_> {
    /// As [`PrimitiveSet::cast`] over the subset (indices are those of the whole set).
    #[inline]
    pub fn cast(&self, ray: &RayF64, max_m: f64) -> Option<(f64, Vector3<f64>, u32)> {
        cast_lanes(&self.lanes, self.indices.len(), |i| &self.set.prims[self.indices[i] as usize], |i| self.indices[i], ray, max_m)
    }
}

/// A room's shell (walls, floor, ceiling: world-axis-aligned boxes outside the air volume that
/// cover its whole boundary): a ray from inside the room hits it where it leaves the room's box,
/// found with three divisions instead of a slab test per wall.
#[derive(Debug, Clone)]
pub struct RoomShell {
    lo: [f64; 3],
    hi: [f64; 3],
    /// Per face (axis k, low side at `2k`, high side at `2k + 1`): the shell boxes lying on it.
    faces: [Vec<u32>; 6],
    /// Whether each primitive of the set is part of the shell.
    is_shell: Vec<bool>,
}

impl RoomShell {
    /// The shell of the room `[lo, hi]` among `set`'s primitives (`None` if none lies on its boundary).
    pub fn new(set: &PrimitiveSet, lo: [f64; 3], hi: [f64; 3]) -> Option<Self> {
        let eps = 1e-9;
        let mut faces: [Vec<u32>; 6] = Default::default();
        let mut is_shell = vec![false; set.len()];
        for (i, p) in set.prims.iter().enumerate() {
            if !matches!(p.kind, Kind::AxisBox) {
                continue;
            }
            for k in 0..3 {
                if (p.hi[k] - lo[k]).abs() < eps {
                    faces[2 * k].push(i as u32);
                    is_shell[i] = true;
                } else if (p.lo[k] - hi[k]).abs() < eps {
                    faces[2 * k + 1].push(i as u32);
                    is_shell[i] = true;
                }
            }
        }
        is_shell.iter().any(|&s| s).then_some(RoomShell { lo, hi, faces, is_shell })
    }

    /// Whether primitive `i` is part of the shell.
    pub fn contains_primitive(&self, i: usize) -> bool {
        self.is_shell.get(i).copied().unwrap_or(false)
    }

    /// Whether a point is strictly inside the room's air volume.
    pub fn inside(&self, p: &Point3<f64>) -> bool {
        (0..3).all(|k| p[k] > self.lo[k] && p[k] < self.hi[k])
    }

    /// Where a ray from inside the room leaves it (within `max_m` metres) and the shell box it hits
    /// there: distance, unit normal, primitive index; `None` where no shell box covers the exit point.
    #[inline]
    pub fn exit(&self, set: &PrimitiveSet, ray: &RayF64, max_m: f64) -> Option<(f64, Vector3<f64>, u32)> {
        let (mut t, mut face) = (f64::INFINITY, usize::MAX);
        for k in 0..3 {
            let d = ray.dir[k];
            let (tk, f) = if d > 0.0 {
                ((self.hi[k] - ray.origin[k]) * ray.inv_dir[k], 2 * k + 1)
            } else if d < 0.0 {
                ((self.lo[k] - ray.origin[k]) * ray.inv_dir[k], 2 * k)
            } else {
                continue;
            };
            if tk < t {
                (t, face) = (tk, f);
            }
        }
        if face == usize::MAX {
            return None;
        }
        let k = face / 2;
        let p = ray.origin + ray.dir * t;
        let on = |i: &&u32| {
            let b = &set.prims[**i as usize];
            (0..3).all(|m| m == k || (b.lo[m] <= p[m] && p[m] <= b.hi[m]))
        };
        let &i = self.faces[face].iter().find(on)?;
        // The box's own slab test, so distance and normal are bit for bit those of a full cast.
        let (t, n) = set.prims[i as usize].cast(ray, max_m)?;
        Some((t, n, i))
    }
}

/// Ray against the solid cylinder `x^2 + z^2 <= r^2, |y| <= h` in its local frame.
fn cylinder_local(o: &Point3<f64>, d: &Vector3<f64>, h: f64, r: f64, max_m: f64) -> Option<ShapeHit> {
    let radial2 = o.x * o.x + o.z * o.z;
    if radial2 <= r * r && o.y.abs() <= h {
        return Some((0.0, -d));
    }
    let mut best: Option<ShapeHit> = None;
    let mut take = |t: f64, n: Vector3<f64>| {
        if t >= 0.0 && t <= max_m && best.is_none_or(|(bt, _)| t < bt) {
            best = Some((t, n));
        }
    };
    // The side: (ox + t dx)^2 + (oz + t dz)^2 = r^2, entering root.
    let a = d.x * d.x + d.z * d.z;
    if a > 1e-18 {
        let b = o.x * d.x + o.z * d.z;
        let c = radial2 - r * r;
        let disc = b * b - a * c;
        if disc >= 0.0 {
            let t = (-b - disc.sqrt()) / a;
            let y = o.y + t * d.y;
            if y.abs() <= h {
                take(t, Vector3::new((o.x + t * d.x) / r, 0.0, (o.z + t * d.z) / r));
            }
        }
    }
    // The caps at y = +-h.
    if d.y.abs() > 1e-18 {
        for sign in [-1.0, 1.0] {
            let t = (sign * h - o.y) / d.y;
            let (x, z) = (o.x + t * d.x, o.z + t * d.z);
            if x * x + z * z <= r * r {
                take(t, Vector3::new(0.0, sign, 0.0));
            }
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::noise::SimRng;
    use nalgebra::{Translation3, UnitQuaternion};
    use parry3d::query::{Ray, RayCast};

    fn glam(v: &Vector3<f64>) -> parry3d::math::Vector {
        parry3d::math::Vector::new(v.x as f32, v.y as f32, v.z as f32)
    }

    /// parry3d's own cast of the same shape, as the reference.
    fn parry_cast(shape: &Shape, pose: &Isometry3<f64>, o: &Point3<f64>, d: &Vector3<f64>) -> Option<(f64, Vector3<f64>)> {
        let p: parry3d::math::Pose = pose.cast::<f32>().into();
        let ray = Ray::new(glam(&o.coords), glam(d));
        let hit = match *shape {
            Shape::Cuboid { half } => parry3d::shape::Cuboid::new(glam(&Vector3::from(half))).cast_ray_and_get_normal(&p, &ray, 20.0, true),
            Shape::Cylinder { half_height, radius } => {
                parry3d::shape::Cylinder::new(half_height as f32, radius as f32).cast_ray_and_get_normal(&p, &ray, 20.0, true)
            }
            Shape::Ball { radius } => parry3d::shape::Ball::new(radius as f32).cast_ray_and_get_normal(&p, &ray, 20.0, true),
        }?;
        Some((hit.time_of_impact as f64, Vector3::new(hit.normal.x as f64, hit.normal.y as f64, hit.normal.z as f64)))
    }

    #[test]
    fn analytic_casts_agree_with_parry3d() {
        let rot = UnitQuaternion::from_euler_angles(0.3, -0.5, 0.9);
        let shapes = [
            (Shape::Cuboid { half: [0.3, 0.2, 0.5] }, Isometry3::translation(1.0, 0.5, 0.2)),
            (Shape::Cuboid { half: [0.3, 0.2, 0.5] }, Isometry3::from_parts(Translation3::new(1.0, 0.5, 0.2), rot)),
            (Shape::Cylinder { half_height: 0.4, radius: 0.15 }, Isometry3::from_parts(Translation3::new(0.8, -0.2, 0.4), rot)),
            (Shape::Cylinder { half_height: 0.02, radius: 0.2 }, Isometry3::translation(1.0, 0.0, 0.0)),
            (Shape::Ball { radius: 0.25 }, Isometry3::translation(1.2, 0.1, -0.1)),
        ];
        let mut rng = SimRng::new(3);
        for (shape, pose) in &shapes {
            let prim = Primitive::new(shape, pose);
            let (mut hits, mut misses, mut disagree) = (0, 0, 0);
            for _ in 0..4000 {
                let o = Point3::new(rng.range(-1.0, -0.2), rng.range(-0.8, 0.8), rng.range(-0.8, 0.8));
                let target = pose.translation.vector + Vector3::new(rng.range(-0.6, 0.6), rng.range(-0.6, 0.6), rng.range(-0.6, 0.6));
                let d = (target - o.coords).normalize();
                let mine = prim.cast(&RayF64::new(o, d), 20.0);
                let theirs = parry_cast(shape, pose, &o, &d);
                let local = |t: f64| pose.inverse() * (o + d * t);
                match (mine, theirs) {
                    (Some((t, n)), Some((tp, np))) => {
                        // Ours lies exactly on the surface where the ray enters.
                        assert!(signed_gap(shape, &local(t)).abs() < 1e-9, "{shape:?}: off the surface");
                        assert!(signed_gap(shape, &local(t - 1e-6)) > 0.0, "{shape:?}: not the entry point");
                        assert!((n.norm() - 1.0).abs() < 1e-9 && n.dot(&d) < 0.0);
                        if n.dot(&d) < -0.2 && !near_edge(shape, &local(t)) {
                            assert!((t - tp).abs() < 1e-4, "{shape:?}: distance {t} vs parry {tp}");
                            assert!(n.dot(&np) > 0.999, "{shape:?}: normal {n:?} vs parry {np:?}");
                        } else {
                            // Grazing or at an edge: parry's f32 GJK stops within a few mm of the surface,
                            // possibly far along the ray, and its normal there is a blend.
                            assert!(signed_gap(shape, &local(tp)).abs() < 5e-3, "{shape:?}: parry's grazing hit is off");
                        }
                        hits += 1;
                    }
                    (None, None) => misses += 1,
                    (Some((t, n)), None) => {
                        assert!(signed_gap(shape, &local(t)).abs() < 1e-9 && n.dot(&d) > -0.2, "{shape:?}: parry misses {t} {n:?}");
                        disagree += 1;
                    }
                    (None, Some((tp, _))) => {
                        assert!(signed_gap(shape, &local(tp)) < 5e-3, "{shape:?}: we miss parry's hit at {tp}");
                        disagree += 1;
                    }
                }
            }
            assert!(hits > 100 && misses > 100, "{shape:?}: {hits} hits {misses} misses");
            assert!(disagree < 40, "{shape:?}: {disagree} grazing rays disagree");
        }
    }

    /// Signed gap of a local point to the shape (0 on the surface, positive outside), metres.
    fn signed_gap(shape: &Shape, p: &Point3<f64>) -> f64 {
        match *shape {
            Shape::Cuboid { half } => (0..3).map(|k| p[k].abs() - half[k]).fold(f64::MIN, f64::max),
            Shape::Cylinder { half_height, radius } => ((p.x * p.x + p.z * p.z).sqrt() - radius).max(p.y.abs() - half_height),
            Shape::Ball { radius } => p.coords.norm() - radius,
        }
    }

    /// Whether a local point is within 5 mm (parry's GJK tolerance on grazing rays) of an edge or
    /// silhouette of the shape.
    fn near_edge(shape: &Shape, p: &Point3<f64>) -> bool {
        let eps = 5e-3;
        match *shape {
            Shape::Cuboid { half } => (0..3).filter(|&k| (p[k].abs() - half[k]).abs() < eps).count() >= 2,
            Shape::Cylinder { half_height, radius } => {
                let r = (p.x * p.x + p.z * p.z).sqrt();
                ((r - radius).abs() < eps && (p.y.abs() - half_height).abs() < eps) || (r - radius).abs() < eps
            }
            Shape::Ball { radius } => (p.coords.norm() - radius).abs() < eps,
        }
    }

    #[test]
    fn the_culled_set_finds_the_same_nearest_hit_as_testing_every_shape() {
        let scene = crate::sim::toilet::toilet();
        let prims: Vec<Primitive> = scene.objects.iter().map(|o| Primitive::new(&o.shape, &o.world_from_local)).collect();
        let set = PrimitiveSet::new(prims.clone());
        let mut rng = SimRng::new(9);
        for _ in 0..20_000 {
            let o = Point3::new(rng.range(0.1, 1.9), rng.range(0.1, 2.4), rng.range(0.1, 2.4));
            let d = Vector3::new(rng.normal(), rng.normal(), rng.normal()).normalize();
            let ray = RayF64::new(o, d);
            let mut brute: Option<(f64, Vector3<f64>, u32)> = None;
            for (i, p) in prims.iter().enumerate() {
                if let Some((t, n)) = p.cast(&ray, 20.0) {
                    if brute.is_none_or(|b| t < b.0) {
                        brute = Some((t, n, i as u32));
                    }
                }
            }
            assert_eq!(set.cast(&ray, 20.0), brute, "ray from {o:?} along {d:?}");
        }
    }

    #[test]
    fn rays_from_inside_hit_at_zero() {
        let prim = Primitive::new(&Shape::Cylinder { half_height: 0.5, radius: 0.2 }, &Isometry3::identity());
        let hit = prim.cast(&RayF64::new(Point3::new(0.05, 0.1, 0.0), Vector3::x()), 10.0).expect("inside");
        assert_eq!(hit.0, 0.0);
        let boxed = Primitive::new(&Shape::Cuboid { half: [1.0; 3] }, &Isometry3::identity());
        assert_eq!(boxed.cast(&RayF64::new(Point3::origin(), Vector3::y()), 10.0).map(|h| h.0), Some(0.0));
        assert!(boxed.cast(&RayF64::new(Point3::new(3.0, 0.0, 0.0), Vector3::x()), 10.0).is_none());
    }
}
