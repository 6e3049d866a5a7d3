//! Ground-truth regions of a scene (UV stains and drips, heat traces: hand prints and warm
//! fixtures) computed from the analytic fields by sampling the surfaces, and the writers of
//! `DIR/gt/{groundtruth.tum, rig.json, regions.json}`.

use std::path::Path;

use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

use super::fields::DecalKind;
use super::scene::{Scene, Shape};
use crate::error::{Result, SensorError};
use crate::fsutil::write_atomic;
use crate::rig::Rig;
use crate::trajectory::Trajectory;

/// Sampling pitch of decals when measuring their regions, metres.
const SAMPLE_PITCH_M: f64 = 0.002;
/// A decal sample counts as inside its region above this coverage.
const INSIDE_COVERAGE: f64 = 0.5;
/// Fixtures warmer than ambient by more than this are heat regions, kelvin.
const WARM_FIXTURE_K: f64 = 3.0;

/// What a ground-truth region is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RegionKind {
    /// UV-fluorescent trace (stain, drip).
    Uv,
    /// Heat trace (hand print, warm pipe or radiator).
    Heat,
}

/// One ground-truth region in the world frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GroundTruthRegion {
    /// Stable identifier (`stain_floor_left`, `hand_door`, `radiator`, ...).
    pub id: String,
    /// `uv` or `heat`.
    pub kind: RegionKind,
    /// Centroid of the region's surface, world metres.
    pub centroid: [f64; 3],
    /// Surface area, square metres.
    pub area_m2: f64,
    /// Minimum corner of the world axis-aligned bounding box, metres.
    pub bbox_min: [f64; 3],
    /// Maximum corner of the world axis-aligned bounding box, metres.
    pub bbox_max: [f64; 3],
    /// What made it: `hand_print`, `stain`, `drip` or `warm_fixture`.
    pub label: String,
    /// For hand prints: peak temperature at simulation time 0, kelvin; for fixtures their temperature.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kelvin: Option<f64>,
}

/// Accumulates sampled surface points into a region.
struct Accum {
    n: usize,
    sum: Vector3<f64>,
    lo: Vector3<f64>,
    hi: Vector3<f64>,
}

impl Accum {
    fn new() -> Self {
        Accum { n: 0, sum: Vector3::zeros(), lo: Vector3::repeat(f64::MAX), hi: Vector3::repeat(f64::MIN) }
    }

    fn add(&mut self, p: &Point3<f64>) {
        self.n += 1;
        self.sum += p.coords;
        self.lo = self.lo.inf(&p.coords);
        self.hi = self.hi.sup(&p.coords);
    }
}

/// The scene's ground-truth regions: each decal sampled on a 2 mm grid and projected onto the
/// real surface by a short ray cast; warm fixtures from their shapes.
pub fn regions(scene: &Scene) -> Vec<GroundTruthRegion> {
    let mut out = Vec::new();
    for d in &scene.decals {
        let (kind, label, kelvin) = match d.kind {
            DecalKind::HandPrint { kelvin_at_start, .. } => (RegionKind::Heat, "hand_print", Some(kelvin_at_start)),
            DecalKind::Stain { .. } => (RegionKind::Uv, "stain", None),
            DecalKind::Drip { .. } => (RegionKind::Uv, "drip", None),
        };
        let reach = 1.5 * d.size_m;
        let steps = (reach / SAMPLE_PITCH_M).ceil() as i64;
        let right = d.right();
        let mut acc = Accum::new();
        for i in -steps..=steps {
            for j in -steps..=steps {
                let (s, t) = (i as f64 * SAMPLE_PITCH_M, j as f64 * SAMPLE_PITCH_M);
                if d.coverage(s, t) <= INSIDE_COVERAGE {
                    continue;
                }
                let on_plane = d.origin + right * s + d.up * t;
                let start = on_plane + d.normal * 0.05;
                if let Some(hit) = scene.cast(&start, &-d.normal, 0.1) {
                    if d.plane_coords(&hit.point, &hit.normal).is_some() {
                        // On flat surfaces keep the exact analytic point (the f32 cast is ~1e-7 m off).
                        let p = if (hit.point - on_plane).norm() < 1e-4 { on_plane } else { hit.point };
                        acc.add(&p);
                    }
                }
            }
        }
        if acc.n == 0 {
            continue;
        }
        out.push(GroundTruthRegion {
            id: d.id.clone(),
            kind,
            centroid: (acc.sum / acc.n as f64).into(),
            area_m2: acc.n as f64 * SAMPLE_PITCH_M * SAMPLE_PITCH_M,
            bbox_min: acc.lo.into(),
            bbox_max: acc.hi.into(),
            label: label.into(),
            kelvin,
        });
    }
    for o in &scene.objects {
        if o.material.kelvin_above_ambient <= WARM_FIXTURE_K {
            continue;
        }
        let [lo, hi] = scene.room;
        let on_boundary = |p: &Point3<f64>, n: &Vector3<f64>| {
            (0..3).any(|k| n[k].abs() > 0.9 && ((p[k] - lo[k]).abs() < 1e-3 || (p[k] - hi[k]).abs() < 1e-3))
        };
        let (area, (bmin, bmax)) = match o.shape {
            Shape::Cuboid { half } => {
                let mut area = 0.0;
                for k in 0..3 {
                    for sign in [-1.0, 1.0] {
                        let mut n = Vector3::zeros();
                        n[k] = sign;
                        let c = o.world_from_local * Point3::from(n.component_mul(&Vector3::from(half)));
                        let nw = o.world_from_local.rotation * n;
                        if !on_boundary(&c, &nw) {
                            area += 4.0 * half[(k + 1) % 3] * half[(k + 2) % 3];
                        }
                    }
                }
                (area, shape_bbox(o))
            }
            Shape::Cylinder { half_height, radius } => (2.0 * std::f64::consts::PI * radius * 2.0 * half_height, shape_bbox(o)),
            Shape::Ball { radius } => (4.0 * std::f64::consts::PI * radius * radius, shape_bbox(o)),
        };
        let c = o.world_from_local.translation.vector;
        out.push(GroundTruthRegion {
            id: o.name.clone(),
            kind: RegionKind::Heat,
            centroid: [c.x, c.y, c.z],
            area_m2: area,
            bbox_min: bmin,
            bbox_max: bmax,
            label: "warm_fixture".into(),
            kelvin: Some(scene.ambient_kelvin + o.material.kelvin_above_ambient),
        });
    }
    out
}

/// World axis-aligned box of an object from its local corners (cylinders by their bounding box).
fn shape_bbox(o: &super::scene::SceneObject) -> ([f64; 3], [f64; 3]) {
    let half = match o.shape {
        Shape::Cuboid { half } => half,
        Shape::Cylinder { half_height, radius } => [radius, half_height, radius],
        Shape::Ball { radius } => [radius; 3],
    };
    let mut lo = Vector3::repeat(f64::MAX);
    let mut hi = Vector3::repeat(f64::MIN);
    for k in 0..8 {
        let s = Vector3::new(if k & 1 == 0 { -1.0 } else { 1.0 }, if k & 2 == 0 { -1.0 } else { 1.0 }, if k & 4 == 0 { -1.0 } else { 1.0 });
        let p = o.world_from_local * Point3::from(s.component_mul(&Vector3::from(half)));
        lo = lo.inf(&p.coords);
        hi = hi.sup(&p.coords);
    }
    (lo.into(), hi.into())
}

/// Writes `regions.json`: `{"regions": [{"id", "kind", "centroid", "area_m2", "bbox_min", "bbox_max", "label", ...}]}`.
pub fn write_regions(path: &Path, regions: &[GroundTruthRegion]) -> Result<()> {
    let text = serde_json::to_string_pretty(&serde_json::json!({ "regions": regions }))
        .map_err(|e| SensorError::BadMessage { what: path.display().to_string(), reason: e.to_string() })?;
    write_atomic(path, text.as_bytes())
}

/// Reads `regions.json`.
pub fn load_regions(path: &Path) -> Result<Vec<GroundTruthRegion>> {
    #[derive(Deserialize)]
    struct File {
        regions: Vec<GroundTruthRegion>,
    }
    let text = std::fs::read_to_string(path).map_err(|e| SensorError::io(path, e))?;
    let f: File =
        serde_json::from_str(&text).map_err(|e| SensorError::BadJson { file: path.display().to_string(), reason: e.to_string() })?;
    Ok(f.regions)
}

/// Writes `dir/gt/{groundtruth.tum, rig.json, regions.json}`.
pub fn write_ground_truth(dir: &Path, trajectory: &Trajectory, rig: &Rig, regions: &[GroundTruthRegion]) -> Result<()> {
    let gt = dir.join("gt");
    std::fs::create_dir_all(&gt).map_err(|e| SensorError::io(&gt, e))?;
    trajectory.save(&gt.join("groundtruth.tum"))?;
    rig.save(&gt.join("rig.json"))?;
    write_regions(&gt.join("regions.json"), regions)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn toilet_regions_are_where_the_decals_are() {
        let scene = crate::sim::toilet::toilet();
        let r = regions(&scene);
        let hand = r.iter().find(|r| r.id == "hand_door").expect("hand on the door");
        assert_eq!(hand.kind, RegionKind::Heat);
        // A hand print is ~0.01-0.02 m^2 and lies on the door face (y = 0.04).
        assert!(hand.area_m2 > 0.008 && hand.area_m2 < 0.025, "area {}", hand.area_m2);
        assert!((hand.bbox_min[1] - 0.04).abs() < 1e-3 && (hand.bbox_max[1] - 0.04).abs() < 1e-3);
        let stain = r.iter().find(|r| r.id == "stain_floor_left").expect("stain");
        assert_eq!(stain.kind, RegionKind::Uv);
        assert!(stain.centroid[2].abs() < 1e-3 && stain.area_m2 > 0.003);
        assert!(r.iter().any(|r| r.id == "radiator" && r.label == "warm_fixture"));
        let dir = tempfile::tempdir().expect("tmp");
        write_regions(&dir.path().join("regions.json"), &r).expect("writes");
        let back = load_regions(&dir.path().join("regions.json")).expect("reads");
        assert_eq!(back.len(), r.len());
        for (a, b) in back.iter().zip(&r) {
            assert_eq!((&a.id, a.kind, &a.label), (&b.id, b.kind, &b.label));
            assert!((a.area_m2 - b.area_m2).abs() < 1e-12 && (0..3).all(|k| (a.centroid[k] - b.centroid[k]).abs() < 1e-12));
        }
    }
}
