//! The `toilet` scene: a 2.0 x 2.5 x 2.5 m tiled washroom with a toilet (bowl, seat, cistern),
//! a sink on its pedestal, a wooden door, a radiator with a towel rail in front of it, a warm
//! pipe, a grab bar in front of a hand print, cooling hand prints, and UV stains and drips
//! around the bowl and on the floor.

use nalgebra::{Point3, Vector3};

use super::builder::{cuboid_between, cylinder, room_shell};
use super::fields::{Decal, DecalKind, Material};
use super::scene::Scene;

/// Ambient temperature of the rooms, kelvin (22 C).
pub const AMBIENT_KELVIN: f64 = 295.15;

fn hand(id: &str, origin: [f64; 3], normal: [f64; 3], celsius: f64, tau_s: f64, seed: u64) -> Decal {
    Decal {
        id: id.into(),
        kind: DecalKind::HandPrint { kelvin_at_start: celsius + 273.15, cooling_tau_s: tau_s },
        origin: Point3::from(origin),
        normal: Vector3::from(normal),
        up: Vector3::z(),
        size_m: 0.18,
        seed,
    }
}

fn stain(id: &str, origin: [f64; 3], normal: [f64; 3], up: [f64; 3], radius: f64, strength: f64, seed: u64) -> Decal {
    Decal {
        id: id.into(),
        kind: DecalKind::Stain { strength },
        origin: Point3::from(origin),
        normal: Vector3::from(normal),
        up: Vector3::from(up),
        size_m: radius,
        seed,
    }
}

fn drip(id: &str, origin: [f64; 3], normal: [f64; 3], length: f64, strength: f64, seed: u64) -> Decal {
    Decal {
        id: id.into(),
        kind: DecalKind::Drip { strength },
        origin: Point3::from(origin),
        normal: Vector3::from(normal),
        up: Vector3::z(),
        size_m: length,
        seed,
    }
}

/// Builds the toilet scene.
pub fn toilet() -> Scene {
    let (w, d, h) = (2.0, 2.5, 2.5);
    let wall_tiles = Material::tiles([0.78, 0.80, 0.82], 0.15);
    let floor_tiles = Material { uv_fluorescence: 0.02, ..Material::tiles([0.45, 0.42, 0.40], 0.3) };
    let ceiling = Material::paint([0.9, 0.9, 0.88]);
    let porcelain = Material { uv_fluorescence: 0.04, ..Material::paint([0.93, 0.93, 0.92]) };
    let chrome = Material::paint([0.6, 0.62, 0.65]);
    let mut objects = room_shell([w, d, h], wall_tiles, floor_tiles, ceiling);
    objects.extend([
        // Toilet against the north wall, centred at x = 1.0.
        cylinder("bowl", [1.0, 2.12, 0.0], [1.0, 2.12, 0.40], 0.19, porcelain),
        cylinder("seat", [1.0, 2.10, 0.40], [1.0, 2.10, 0.43], 0.205, Material::paint([0.95, 0.95, 0.95])),
        cuboid_between("cistern", [0.79, 2.31, 0.43], [1.21, 2.5, 0.85], porcelain),
        // Sink on the east wall.
        cuboid_between("sink", [1.56, 0.95, 0.72], [2.0, 1.5, 0.86], porcelain),
        cylinder("sink_pedestal", [1.82, 1.22, 0.0], [1.82, 1.22, 0.72], 0.075, porcelain),
        cylinder("tap", [1.93, 1.22, 0.86], [1.93, 1.22, 0.96], 0.012, chrome),
        // Door in the south wall.
        cuboid_between("door", [0.15, 0.0, 0.0], [0.95, 0.04, 2.05], Material::wood([0.55, 0.38, 0.22])),
        cylinder("door_handle", [0.85, 0.04, 1.02], [0.85, 0.10, 1.02], 0.011, chrome),
        // Radiator on the west wall and a towel rail 6 cm in front of it (occluder).
        cuboid_between("radiator", [0.0, 1.55, 0.25], [0.07, 2.2, 0.8], Material::paint([0.92, 0.92, 0.9]).warm(18.0, 10.0)),
        cylinder("towel_rail", [0.13, 1.5, 0.62], [0.13, 2.25, 0.62], 0.012, chrome),
        // Warm hot-water pipe running up the east wall.
        cylinder("hot_pipe", [1.975, 1.8, 0.0], [1.975, 1.8, 2.5], 0.016, Material::paint([0.85, 0.85, 0.85]).warm(21.0, 0.0)),
        // Grab bar 7 cm in front of the east wall, in front of a hand print (occluder).
        cylinder("grab_bar", [1.93, 0.35, 1.12], [1.93, 0.85, 1.12], 0.016, chrome),
        // Waste bin in the north-west corner.
        cylinder("bin", [0.25, 2.25, 0.0], [0.25, 2.25, 0.32], 0.12, Material::paint([0.3, 0.33, 0.36])),
    ]);
    let decals = vec![
        hand("hand_east_wall", [2.0, 0.60, 1.12], [-1.0, 0.0, 0.0], 33.0, 180.0, 1),
        hand("hand_door", [0.70, 0.04, 1.20], [0.0, 1.0, 0.0], 31.0, 120.0, 2),
        hand("hand_cistern", [0.92, 2.31, 0.66], [0.0, -1.0, 0.0], 30.0, 90.0, 3),
        hand("hand_north_wall", [1.55, 2.5, 1.25], [0.0, -1.0, 0.0], 29.5, 150.0, 4),
        stain("stain_floor_left", [0.78, 1.86, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0], 0.11, 0.9, 11),
        stain("stain_floor_right", [1.26, 1.84, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0], 0.08, 0.8, 12),
        stain("stain_floor_front", [1.02, 1.62, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0], 0.06, 0.7, 13),
        stain("stain_floor_sink", [1.62, 1.22, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0], 0.09, 0.6, 14),
        drip("drip_bowl_front", [1.0, 1.93, 0.36], [0.0, -1.0, 0.0], 0.26, 0.9, 15),
        drip("drip_north_wall", [1.36, 2.5, 0.62], [0.0, -1.0, 0.0], 0.34, 0.8, 16),
    ];
    let look_targets = vec![
        Point3::new(1.0, 2.1, 0.35),   // toilet
        Point3::new(1.45, 2.4, 0.9),   // north wall drip and hand print
        Point3::new(1.8, 1.2, 0.8),    // sink
        Point3::new(1.95, 0.6, 1.1),   // grab bar and hand print
        Point3::new(0.6, 0.05, 1.1),   // door
        Point3::new(0.0, 0.75, 1.3),   // flat west wall
        Point3::new(0.05, 1.85, 0.55), // radiator behind the towel rail
        Point3::new(1.0, 1.8, 0.05),   // floor stains
    ];
    Scene::new(
        "toilet",
        objects,
        decals,
        [Point3::origin(), Point3::new(w, d, h)],
        AMBIENT_KELVIN,
        Point3::new(1.0, 1.25, 2.45),
        look_targets,
        (Point3::new(0.0, 0.75, 1.3), Vector3::x()),
    )
}
