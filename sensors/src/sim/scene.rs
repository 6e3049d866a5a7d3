//! A scene: analytic shapes (cuboids, cylinders, balls) with materials and decals, ray cast
//! analytically in `f64` ([`super::intersect`]). World frame: x and y horizontal along the room's walls, z up,
//! origin at a floor corner of the room; metres.

use nalgebra::{Isometry3, Point3, Vector3};

use super::fields::{Decal, Material};
use super::intersect::{Primitive, PrimitiveSet, PrimitiveSubset, RayF64, RoomShell};

/// One analytic shape in its own local frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// A box with the given half extents along local x, y, z (metres).
    Cuboid {
        /// Half extents in metres.
        half: [f64; 3],
    },
    /// A cylinder along local y with half height and radius in metres.
    Cylinder {
        /// Half height along local y, metres.
        half_height: f64,
        /// Radius, metres.
        radius: f64,
    },
    /// A ball of the given radius in metres.
    Ball {
        /// Radius in metres.
        radius: f64,
    },
}

/// An object of the scene: a shape placed in the world with a material.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneObject {
    /// Human-readable name (`wall_north`, `bowl`, ...).
    pub name: String,
    /// The shape in its local frame.
    pub shape: Shape,
    /// Where the shape sits: maps local points to world points.
    pub world_from_local: Isometry3<f64>,
    /// Albedo, temperature and fluorescence of its surface.
    pub material: Material,
}

/// A ray hit on the scene's surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Distance along the (unit) ray, metres.
    pub distance: f64,
    /// The world point hit, metres.
    pub point: Point3<f64>,
    /// Outward unit surface normal in the world frame.
    pub normal: Vector3<f64>,
    /// Index of the object in [`Scene::objects`].
    pub object: u32,
}

/// A room: objects, decals (hand prints, stains, drips), ambient temperature and lights.
pub struct Scene {
    /// The scene's name (`toilet`, `ward`).
    pub name: String,
    /// The objects (walls, floor, fixtures).
    pub objects: Vec<SceneObject>,
    /// Hand prints, stains and drip streaks laid on the surfaces.
    pub decals: Vec<Decal>,
    /// Room interior: `[min, max]` corners of the air volume, metres.
    pub room: [Point3<f64>; 2],
    /// Ambient air and wall temperature, kelvin.
    pub ambient_kelvin: f64,
    /// The ceiling light position, world metres.
    pub light: Point3<f64>,
    /// Points of interest the hand-held walk looks at (world metres), in visiting order.
    pub look_targets: Vec<Point3<f64>>,
    /// A flat tiled wall patch without fixtures the walk faces for a while: (centre, inward normal).
    pub flat_wall: (Point3<f64>, Vector3<f64>),
    prims: PrimitiveSet,
    shell: Option<RoomShell>,
}

impl std::fmt::Debug for Scene {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Scene").field("name", &self.name).field("objects", &self.objects.len()).field("decals", &self.decals.len()).finish()
    }
}

impl Scene {
    /// Builds the scene and prepares its shapes for ray casting.
    pub fn new(
        name: &str,
        objects: Vec<SceneObject>,
        decals: Vec<Decal>,
        room: [Point3<f64>; 2],
        ambient_kelvin: f64,
        light: Point3<f64>,
        look_targets: Vec<Point3<f64>>,
        flat_wall: (Point3<f64>, Vector3<f64>),
    ) -> Self {
        let prims = PrimitiveSet::new(objects.iter().map(|o| Primitive::new(&o.shape, &o.world_from_local)).collect());
        let shell = RoomShell::new(&prims, room[0].coords.into(), room[1].coords.into());
        Scene { name: name.into(), objects, decals, room, ambient_kelvin, light, look_targets, flat_wall, prims, shell }
    }

    /// The nearest surface hit by the ray from `origin` along unit `dir` within `max_m` metres.
    pub fn cast(&self, origin: &Point3<f64>, dir: &Vector3<f64>, max_m: f64) -> Option<Hit> {
        let (distance, n, object) = self.prims.cast(&RayF64::new(*origin, *dir), max_m)?;
        Some(hit(origin, dir, distance, n, object))
    }

    /// A caster for rays from `origin` whose directions all lie within `half_angle` radians of
    /// unit `axis` (an image tile): only the shapes that cone can reach are tested, and from
    /// inside the room the shell is found analytically. Same hits as [`Scene::cast`].
    pub fn bundle(&self, origin: &Point3<f64>, axis: &Vector3<f64>, half_angle: f64) -> RayBundle<'_> {
        let inside = self.shell.as_ref().filter(|s| s.inside(origin));
        let reachable = |i: usize, p: &Primitive| {
            if inside.is_some_and(|s| s.contains_primitive(i)) {
                return false; // found by the shell's exit test
            }
            // The box's bounding sphere against the cone (conservative).
            let c = Vector3::from(std::array::from_fn::<f64, 3, _>(|k| 0.5 * (p.lo[k] + p.hi[k])));
            let r = 0.5 * (0..3).map(|k| (p.hi[k] - p.lo[k]).powi(2)).sum::<f64>().sqrt() + 1e-6;
            let v = c - origin.coords;
            let dist = v.norm();
            if dist <= r {
                return true;
            }
            let angle = (axis.dot(&v) / dist).clamp(-1.0, 1.0).acos();
            angle <= half_angle + (r / dist).asin() + 1e-6
        };
        let indices = self.prims.primitives().iter().enumerate().filter(|(i, p)| reachable(*i, p)).map(|(i, _)| i as u32).collect();
        // Decals whose bounding sphere the cone reaches (the others add exactly nothing).
        let decals = self
            .decals
            .iter()
            .filter(|d| {
                let (c, r) = d.bounding_sphere();
                let v = c - origin;
                let dist = v.norm();
                dist <= r || (axis.dot(&v) / dist).clamp(-1.0, 1.0).acos() <= half_angle + (r / dist).asin() + 1e-6
            })
            .collect();
        RayBundle { scene: self, origin: *origin, inside: inside.is_some(), subset: self.prims.subset(indices), decals }
    }
}

/// The hit record of a ray at `distance` on object `object` with outward normal `n`.
fn hit(origin: &Point3<f64>, dir: &Vector3<f64>, distance: f64, n: Vector3<f64>, object: u32) -> Hit {
    let normal = if n.dot(dir) > 0.0 { -n } else { n };
    Hit { distance, point: origin + dir * distance, normal: normal.normalize(), object }
}

/// Casts the rays of one image tile ([`Scene::bundle`]).
#[derive(Debug, Clone)]
pub struct RayBundle<'a> {
    scene: &'a Scene,
    origin: Point3<f64>,
    inside: bool,
    subset: PrimitiveSubset<'a>,
    decals: Vec<&'a Decal>,
}

impl RayBundle<'_> {
    /// The decals the bundle's rays can reach (in scene order).
    pub fn decals(&self) -> &[&Decal] {
        &self.decals
    }

    /// The nearest surface hit along unit `dir` (inside the bundle's cone) within `max_m` metres.
    #[inline]
    pub fn cast(&self, dir: &Vector3<f64>, max_m: f64) -> Option<Hit> {
        let ray = RayF64::new(self.origin, *dir);
        let shell = match (&self.scene.shell, self.inside) {
            (Some(shell), true) => match shell.exit(&self.scene.prims, &ray, max_m) {
                Some(h) => Some(h),
                None => return self.scene.cast(&self.origin, dir, max_m), // a gap in the shell
            },
            _ => None,
        };
        let reach = shell.map_or(max_m, |h| h.0);
        let fixture = self.subset.cast(&ray, reach);
        // Ties go to the lower index, as in a cast over every shape.
        let best = match (shell, fixture) {
            (Some(s), Some(f)) => Some(if f.0 < s.0 || (f.0 == s.0 && f.2 < s.2) { f } else { s }),
            (s, f) => f.or(s),
        };
        let (distance, n, object) = best?;
        Some(hit(&self.origin, dir, distance, n, object))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::fields::Material;

    #[test]
    fn casts_hit_the_nearest_shape_with_its_normal() {
        let objs = vec![
            SceneObject {
                name: "wall".into(),
                shape: Shape::Cuboid { half: [0.05, 2.0, 2.0] },
                world_from_local: Isometry3::translation(3.05, 0.0, 0.0),
                material: Material::paint([0.8; 3]),
            },
            SceneObject {
                name: "ball".into(),
                shape: Shape::Ball { radius: 0.25 },
                world_from_local: Isometry3::translation(2.0, 0.0, 0.0),
                material: Material::paint([0.5; 3]),
            },
        ];
        let s = Scene::new(
            "t",
            objs,
            vec![],
            [Point3::origin(), Point3::new(3.0, 1.0, 1.0)],
            295.15,
            Point3::new(0.0, 0.0, 1.0),
            vec![],
            (Point3::origin(), Vector3::x()),
        );
        let h = s.cast(&Point3::origin(), &Vector3::x(), 10.0).expect("hits");
        assert_eq!(h.object, 1);
        assert!((h.distance - 1.75).abs() < 1e-5 && (h.normal + Vector3::x()).norm() < 1e-5);
        let d = Vector3::new(1.0, 0.5, 0.0).normalize();
        let h = s.cast(&Point3::origin(), &d, 10.0).expect("hits");
        assert_eq!(h.object, 0);
        assert!((h.point.x - 3.0).abs() < 1e-5);
        assert!(s.cast(&Point3::origin(), &-Vector3::x(), 10.0).is_none());
    }

    #[test]
    fn tile_bundles_hit_exactly_what_casting_every_shape_hits() {
        let mut rng = crate::sim::noise::SimRng::new(21);
        for scene in [crate::sim::toilet::toilet(), crate::sim::ward::ward()] {
            let [lo, hi] = scene.room;
            let (mut rays, mut fixtures) = (0, 0);
            for _ in 0..60 {
                let o = Point3::new(rng.range(lo.x + 0.2, hi.x - 0.2), rng.range(lo.y + 0.2, hi.y - 0.2), rng.range(0.3, hi.z - 0.3));
                let axis = Vector3::new(rng.normal(), rng.normal(), rng.normal()).normalize();
                let half = rng.range(0.005, 0.08);
                let bundle = scene.bundle(&o, &axis, half);
                for _ in 0..200 {
                    // A direction within `half` of the axis.
                    let side = axis.cross(&Vector3::new(rng.normal(), rng.normal(), rng.normal())).normalize();
                    let d = nalgebra::UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(side), rng.range(0.0, half)) * axis;
                    let all = scene.cast(&o, &d, 20.0);
                    assert_eq!(bundle.cast(&d, 20.0), all, "{} from {o:?} along {d:?}", scene.name);
                    rays += 1;
                    fixtures += all.is_some_and(|h| h.object >= 6) as usize;
                }
            }
            assert!(fixtures > rays / 20, "{}: only {fixtures} of {rays} rays hit a fixture", scene.name);
        }
    }
}
