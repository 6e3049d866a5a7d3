//! Small helpers that place analytic shapes, so the room files read like a floor plan.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

use super::fields::Material;
use super::scene::{SceneObject, Shape};

/// A box centred at `centre` with half extents `half` (metres), axis-aligned.
pub fn cuboid(name: &str, centre: [f64; 3], half: [f64; 3], material: Material) -> SceneObject {
    SceneObject {
        name: name.into(),
        shape: Shape::Cuboid { half },
        world_from_local: Isometry3::translation(centre[0], centre[1], centre[2]),
        material,
    }
}

/// A box from its min and max corners (metres), axis-aligned.
pub fn cuboid_between(name: &str, min: [f64; 3], max: [f64; 3], material: Material) -> SceneObject {
    let c = [0.5 * (min[0] + max[0]), 0.5 * (min[1] + max[1]), 0.5 * (min[2] + max[2])];
    let h = [0.5 * (max[0] - min[0]), 0.5 * (max[1] - min[1]), 0.5 * (max[2] - min[2])];
    cuboid(name, c, h, material)
}

/// A cylinder of `radius` from point `a` to point `b` (metres).
pub fn cylinder(name: &str, a: [f64; 3], b: [f64; 3], radius: f64, material: Material) -> SceneObject {
    let (pa, pb) = (Point3::from(a), Point3::from(b));
    let axis = pb - pa;
    let rot = UnitQuaternion::rotation_between(&Vector3::y(), &axis)
        .unwrap_or_else(|| UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI));
    let centre = nalgebra::center(&pa, &pb);
    SceneObject {
        name: name.into(),
        shape: Shape::Cylinder { half_height: 0.5 * axis.norm(), radius },
        world_from_local: Isometry3::from_parts(Translation3::from(centre.coords), rot),
        material,
    }
}

/// A ball of `radius` at `centre` (metres).
pub fn ball(name: &str, centre: [f64; 3], radius: f64, material: Material) -> SceneObject {
    SceneObject {
        name: name.into(),
        shape: Shape::Ball { radius },
        world_from_local: Isometry3::translation(centre[0], centre[1], centre[2]),
        material,
    }
}

/// The six 10 cm slabs bounding a room interior `[0, size]` (walls west/east along x, south/north along y).
pub fn room_shell(size: [f64; 3], walls: Material, floor: Material, ceiling: Material) -> Vec<SceneObject> {
    let [x, y, z] = size;
    let t = 0.1;
    vec![
        cuboid_between("wall_west", [-t, -t, -t], [0.0, y + t, z + t], walls),
        cuboid_between("wall_east", [x, -t, -t], [x + t, y + t, z + t], walls),
        cuboid_between("wall_south", [0.0, -t, -t], [x, 0.0, z + t], walls),
        cuboid_between("wall_north", [0.0, y, -t], [x, y + t, z + t], walls),
        cuboid_between("floor", [0.0, 0.0, -t], [x, y, 0.0], floor),
        cuboid_between("ceiling", [0.0, 0.0, z], [x, y, z + t], ceiling),
    ]
}
