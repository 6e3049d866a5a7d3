//! The `ward` scene: a 5 x 4 x 3 m hospital room with two beds (frame, mattress, pillow, rails),
//! a bedside cabinet at each, a radiator under the window wall, a hand-rub dispenser, warm
//! hand prints on rails and cabinets, and UV stains on the floor and a drip down a cabinet.

use nalgebra::{Point3, Vector3};

use super::builder::{cuboid_between, cylinder, room_shell};
use super::fields::{Decal, DecalKind, Material};
use super::scene::Scene;
use super::toilet::AMBIENT_KELVIN;

fn decal(id: &str, kind: DecalKind, origin: [f64; 3], normal: [f64; 3], up: [f64; 3], size: f64, seed: u64) -> Decal {
    Decal { id: id.into(), kind, origin: Point3::from(origin), normal: Vector3::from(normal), up: Vector3::from(up), size_m: size, seed }
}

/// One bed with its head against the north wall (y = 4) centred at `x`.
fn bed(prefix: &str, x: f64, objects: &mut Vec<super::scene::SceneObject>) {
    let frame = Material::paint([0.75, 0.76, 0.78]);
    let sheet = Material { uv_fluorescence: 0.08, ..Material::paint([0.92, 0.94, 0.96]) };
    objects.extend([
        cuboid_between(&format!("{prefix}_frame"), [x - 0.48, 2.0, 0.25], [x + 0.48, 3.95, 0.5], frame),
        cuboid_between(&format!("{prefix}_mattress"), [x - 0.45, 2.02, 0.5], [x + 0.45, 3.93, 0.66], sheet),
        cuboid_between(&format!("{prefix}_pillow"), [x - 0.33, 3.5, 0.66], [x + 0.33, 3.88, 0.76], sheet),
        cuboid_between(&format!("{prefix}_headboard"), [x - 0.5, 3.95, 0.2], [x + 0.5, 4.0, 1.1], frame),
        cuboid_between(&format!("{prefix}_base"), [x - 0.4, 2.2, 0.0], [x + 0.4, 3.8, 0.25], Material::paint([0.35, 0.36, 0.38])),
        cylinder(&format!("{prefix}_rail"), [x + 0.5, 2.4, 0.8], [x + 0.5, 3.4, 0.8], 0.015, Material::paint([0.7, 0.7, 0.72])),
        cuboid_between(&format!("{prefix}_cabinet"), [x + 0.62, 3.5, 0.0], [x + 1.07, 3.95, 0.8], Material::wood([0.62, 0.47, 0.3])),
    ]);
}

/// Builds the ward scene.
pub fn ward() -> Scene {
    let (w, d, h) = (5.0, 4.0, 3.0);
    let walls = Material::paint([0.82, 0.85, 0.78]);
    let floor = Material { uv_fluorescence: 0.02, ..Material::tiles([0.5, 0.55, 0.6], 0.5) };
    let mut objects = room_shell([w, d, h], walls, floor, Material::paint([0.92, 0.92, 0.9]));
    bed("bed_a", 1.2, &mut objects);
    bed("bed_b", 3.4, &mut objects);
    objects.extend([
        // Tiled splash-back on the south wall where the basin would be: a flat tiled wall.
        cuboid_between("splash_tiles", [2.0, 0.0, 0.8], [4.6, 0.01, 2.2], Material::tiles([0.85, 0.86, 0.88], 0.15)),
        cuboid_between("radiator", [0.0, 0.6, 0.2], [0.08, 1.8, 0.8], Material::paint([0.92, 0.92, 0.9]).warm(20.0, 8.0)),
        cuboid_between("dispenser", [1.2, 0.0, 1.1], [1.32, 0.1, 1.35], Material::paint([0.9, 0.9, 0.92])),
        cuboid_between("chair_seat", [2.3, 2.3, 0.42], [2.75, 2.75, 0.47], Material::paint([0.2, 0.35, 0.55])),
        cuboid_between("chair_back", [2.3, 2.7, 0.47], [2.75, 2.75, 0.9], Material::paint([0.2, 0.35, 0.55])),
        cylinder("chair_leg", [2.52, 2.52, 0.0], [2.52, 2.52, 0.42], 0.03, Material::paint([0.4, 0.4, 0.42])),
    ]);
    let decals = vec![
        decal(
            "hand_cabinet_a",
            DecalKind::HandPrint { kelvin_at_start: 306.15, cooling_tau_s: 120.0 },
            [2.27, 3.72, 0.55],
            [1.0, 0.0, 0.0],
            [0.0, 0.0, 1.0],
            0.18,
            21,
        ),
        decal(
            "hand_footboard_b",
            DecalKind::HandPrint { kelvin_at_start: 304.65, cooling_tau_s: 150.0 },
            [3.3, 2.0, 0.4],
            [0.0, -1.0, 0.0],
            [0.0, 0.0, 1.0],
            0.18,
            22,
        ),
        decal(
            "hand_wall_east",
            DecalKind::HandPrint { kelvin_at_start: 302.65, cooling_tau_s: 100.0 },
            [5.0, 2.2, 1.3],
            [-1.0, 0.0, 0.0],
            [0.0, 0.0, 1.0],
            0.18,
            23,
        ),
        decal("stain_floor_a", DecalKind::Stain { strength: 0.9 }, [1.9, 2.6, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0], 0.12, 31),
        decal("stain_floor_b", DecalKind::Stain { strength: 0.7 }, [3.0, 1.6, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0], 0.09, 32),
        decal("drip_cabinet_b", DecalKind::Drip { strength: 0.8 }, [4.47, 3.6, 0.7], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0], 0.35, 33),
    ];
    let look_targets = vec![
        Point3::new(1.2, 3.0, 0.6),
        Point3::new(2.27, 3.7, 0.5),
        Point3::new(1.9, 2.6, 0.05),
        Point3::new(3.3, 2.0, 0.4),
        Point3::new(4.5, 3.6, 0.5),
        Point3::new(4.95, 2.2, 1.3),
        Point3::new(3.3, 0.0, 1.5),
        Point3::new(0.05, 1.2, 0.6),
    ];
    Scene::new(
        "ward",
        objects,
        decals,
        [Point3::origin(), Point3::new(w, d, h)],
        AMBIENT_KELVIN,
        Point3::new(2.5, 2.0, 2.95),
        look_targets,
        (Point3::new(3.3, 0.01, 1.5), Vector3::y()),
    )
}
