//! Integration from simulated frames at ground-truth poses: the simulator's toilet walk is fused
//! frame by frame (registration's fuser, nearest thermal and UV frames, the skew compensated
//! with the true poses) and integrated at the true `world_from_rgb`; the map's contaminated
//! regions and heat traces must match the simulator's ground-truth stains, drips and hand prints
//! (recall >= 0.9, precision >= 0.9, area within 20 %, one region per decal). Recall and area are scored on the decals
//! the walk showed the camera (at least half their area observed in 3 frames); the two floor
//! stains the walk never sees are for the coverage query to report as blind.
//!
//! A found region matches a true one when its centroid lies inside the true bounding box grown
//! by 5 cm (the rule `spectramap demo` scores with); the area compared is the sum of the found
//! regions on a true region.

use maps::{query, Integrator, MapConfig, QueryConfig, Region, VoxelMap};
use registration::fusion::{FuseInput, Fuser, FusionConfig, MotionCompensation};
use registration::FusedCloud;
use sensors::sim::{GroundTruthRegion, SimConfig, Simulator};
use sensors::{Spectrum, Stamp};

const MARGIN_M: f64 = 0.05;

fn nearest(stamps: &[Stamp], s: Stamp) -> Option<usize> {
    (0..stamps.len()).min_by_key(|&j| (stamps[j].0 - s.0).abs())
}

fn near(t: &GroundTruthRegion, c: [f32; 3]) -> bool {
    (0..3).all(|k| c[k] as f64 >= t.bbox_min[k] - MARGIN_M && c[k] as f64 <= t.bbox_max[k] + MARGIN_M)
}

fn build(frames: usize) -> (Simulator, VoxelMap) {
    let sim = Simulator::new(SimConfig { scene: "toilet".into(), frames, ..SimConfig::default() }).expect("simulator");
    let rig = sim.rig().clone();
    let mut fuser = Fuser::new(&rig, &FusionConfig::default()).expect("fuser");
    // The simulator's world has z up.
    let mut map = VoxelMap::new(MapConfig { up: [0.0, 0.0, 1.0], ..MapConfig::default() }).expect("map");
    let mut integ = Integrator::new();
    let mut cloud = FusedCloud::default();
    let (mut th_cache, mut uv_cache) = (None, None);
    for i in 0..frames {
        let Some(rgbd) = sim.render_rgbd(i) else { continue };
        let stamp = rgbd.stamp();
        let ti = nearest(sim.stamps(Spectrum::Thermal), stamp);
        let ui = nearest(sim.stamps(Spectrum::Uv), stamp);
        if th_cache.as_ref().map(|(j, _)| Some(*j)) != Some(ti) {
            th_cache = ti.and_then(|j| sim.render_thermal(j).map(|f| (j, f)));
        }
        if uv_cache.as_ref().map(|(j, _)| Some(*j)) != Some(ui) {
            uv_cache = ui.and_then(|j| sim.render_uv(j).map(|f| (j, f)));
        }
        let input = FuseInput { rgbd: &rgbd, thermal: th_cache.as_ref().map(|(_, f)| f), uv: uv_cache.as_ref().map(|(_, f)| f) };
        // The rig moves between the RGB-D, thermal and UV stamps: compensate with the true poses,
        // as the pipeline does with the odometry's.
        let at = |s: Option<Stamp>| s.map(|s| sim.world_from_rgb(s));
        let motion = MotionCompensation::from_world_poses(
            &sim.world_from_rgb(stamp),
            at(th_cache.as_ref().map(|(_, f)| f.stamp)).as_ref(),
            at(uv_cache.as_ref().map(|(_, f)| f.stamp)).as_ref(),
        );
        fuser.fuse(input, Some(&motion), &mut cloud).expect("fuse");
        integ.integrate(&mut map, &cloud, &sim.world_from_rgb(stamp)).expect("integrate");
    }
    (sim, map)
}

/// Recall and area are scored on the decals the walk let the camera observe; precision counts a
/// found region right when it lies on any true region of its kind (warm fixtures included).
fn score(
    kind: &str,
    decals: &[&GroundTruthRegion],
    all: &[&GroundTruthRegion],
    found: &[Region],
) -> (f64, f64, Vec<(String, f64, f64, usize)>) {
    let tp = found.iter().filter(|f| all.iter().any(|t| near(t, f.centroid))).count();
    let precision = if found.is_empty() { 1.0 } else { tp as f64 / found.len() as f64 };
    let mut hit = 0;
    let mut areas = Vec::new();
    for t in decals {
        let on: Vec<&Region> = found.iter().filter(|f| near(t, f.centroid)).collect();
        let a: f64 = on.iter().map(|f| f.area_m2).sum();
        if a > 0.0 {
            hit += 1;
        }
        areas.push((format!("{kind}:{}", t.id), t.area_m2, a, on.len()));
    }
    let recall = if decals.is_empty() { 1.0 } else { hit as f64 / decals.len() as f64 };
    (recall, precision, areas)
}

/// Voxels in a true region's box (grown by 1 cm) that the thermal (heat) or UV camera observed
/// in at least `min` frames.
fn observed_voxels(map: &VoxelMap, t: &GroundTruthRegion, min: u32) -> usize {
    let vs = maps::query::spatial::voxels_in_box(map, t.bbox_min.map(|c| c as f32 - 0.01), t.bbox_max.map(|c| c as f32 + 0.01));
    vs.iter()
        .filter_map(|i| map.voxel(*i))
        .filter(|v| match t.kind {
            sensors::sim::RegionKind::Heat => v.thermal().count as u32 >= min,
            _ => v.uv().count as u32 >= min,
        })
        .count()
}

/// A decal is scored when the camera observed at least this share of its true area (1 cm voxels).
const OBSERVED_SHARE: f64 = 0.5;

/// The map of the first 120 frames of the toilet walk, built once per test binary.
fn shared() -> &'static (Simulator, VoxelMap) {
    static MAP: std::sync::OnceLock<(Simulator, VoxelMap)> = std::sync::OnceLock::new();
    MAP.get_or_init(|| build(120))
}

/// Scores one kind of region (`Uv` or `Heat`) of the shared map; returns (recall, precision,
/// per-decal (id, true area, found area, regions on it)) after printing them.
fn evaluate(kind: sensors::sim::RegionKind) -> (f64, f64, Vec<(String, f64, f64, usize)>) {
    let (sim, map) = shared();
    let truth = sim.regions();
    let cfg = QueryConfig::default();
    let found = match kind {
        sensors::sim::RegionKind::Heat => query::heat(map, &cfg),
        _ => query::contaminated(map, &cfg),
    };
    let all: Vec<&GroundTruthRegion> = truth.iter().filter(|t| t.kind == kind).collect();
    // Stains, drips and hand prints that the walk showed the camera; the others are the coverage
    // query's business (blind, not clean).
    let scored: Vec<&GroundTruthRegion> = all
        .iter()
        .filter(|t| {
            let n = observed_voxels(map, t, cfg.min_observations);
            let ok = t.label != "warm_fixture" && n as f64 * 1e-4 >= OBSERVED_SHARE * t.area_m2;
            if !ok {
                eprintln!("  not scored: {} ({}, {} observed voxels for {:.1} cm2)", t.id, t.label, n, t.area_m2 * 1e4);
            }
            ok
        })
        .copied()
        .collect();
    assert!(scored.len() >= 3, "the walk should show most decals: {} of {}", scored.len(), all.len());
    let name = if kind == sensors::sim::RegionKind::Heat { "heat" } else { "uv" };
    let (recall, precision, areas) = score(name, &scored, &all, &found);
    eprintln!("map: {} voxels; {name} recall {recall:.2} precision {precision:.2}", map.len());
    for (id, t, f, pieces) in &areas {
        eprintln!("  {id}: true {:.1} cm2, found {:.1} cm2 ({:+.0} %) in {pieces} region(s)", t * 1e4, f * 1e4, 100.0 * (f - t) / t);
    }
    for r in &found {
        eprintln!("  found {} #{}: {:.1} cm2 at {:?} on {:?}", r.kind.name(), r.id, r.area_m2 * 1e4, r.centroid, r.surface);
    }
    (recall, precision, areas)
}

/// The bounds: recall and precision >= 0.9, every scored area within 20 %; and each
/// scored decal found as one region.
fn assert_found(kind: sensors::sim::RegionKind) {
    let (recall, precision, areas) = evaluate(kind);
    assert!(recall >= 0.9 && precision >= 0.9, "{kind:?} recall {recall} precision {precision}");
    for (id, t, f, pieces) in &areas {
        assert!((f - t).abs() <= 0.2 * t, "{id}: area {f} vs true {t}");
        // One region per decal: a hand print's palm and fingers are not separate traces.
        assert!(*pieces == 1, "{id}: found as {pieces} regions");
    }
}

#[test]
fn simulated_stains_are_found_with_their_areas() {
    assert_found(sensors::sim::RegionKind::Uv);
}

#[test]
fn simulated_hand_prints_are_found_with_their_areas() {
    assert_found(sensors::sim::RegionKind::Heat);
}
