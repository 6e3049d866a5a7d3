//! Integration of synthetic fused clouds: areas, ratio statistics with a glancing view, heat
//! traces, coverage and spatial queries.

mod common;

use common::{look_at, render, ring_poses, Scene};
use maps::query::{self, spatial};
use maps::{Integrator, MapConfig, QueryConfig, RegionKind, Surface, VoxelMap};
use sensors::Stamp;

fn build(scene: &Scene, poses: &[nalgebra::Isometry3<f64>]) -> VoxelMap {
    let mut map = VoxelMap::new(MapConfig::default()).unwrap();
    let mut integ = Integrator::new();
    for (k, p) in poses.iter().enumerate() {
        let cloud = render(scene, p, 320, 240, 260.0, Stamp::from_secs(10.0 + k as f64 * 0.1), true);
        let stats = integ.integrate(&mut map, &cloud, p).unwrap();
        assert!(stats.points_integrated > 0);
    }
    map
}

#[test]
fn a_uv_disc_seen_from_many_poses_is_one_region_of_the_right_area() {
    let scene = Scene::floor();
    let map = build(&scene, &ring_poses(12, 0.8));
    let regions = query::contaminated(&map, &QueryConfig::default());
    assert_eq!(regions.len(), 1, "{regions:#?}");
    let r = &regions[0];
    let truth = std::f64::consts::PI * 0.1 * 0.1;
    assert!((r.area_m2 - truth).abs() < 0.1 * truth, "area {} vs {truth}", r.area_m2);
    assert_eq!(r.kind, RegionKind::Uv);
    assert_eq!(r.surface, Surface::Floor);
    assert!((r.centroid[0]).abs() < 0.01 && (r.centroid[1] - 1.0).abs() < 0.01 && (r.centroid[2] - 2.0).abs() < 0.01, "{:?}", r.centroid);
    assert!(r.bbox_min[0] <= -0.09 && r.bbox_max[0] >= 0.09);
    assert!(r.confidence > 0.5 && r.observations >= 10, "{} {}", r.confidence, r.observations);
    assert!(r.mean_uv_score.unwrap() > 0.7 && (r.max_uv_score.unwrap() - 0.9).abs() < 0.01);
    assert!(r.first_seen_s <= 0.01 && r.last_seen_s > 1.0);
}

#[test]
fn tilted_plane_area_is_measured_from_normals() {
    // A wall tilted 30 degrees about the vertical axis, stain of radius 8 cm.
    let a = 30f64.to_radians();
    let n = [-a.sin(), 0.0, -a.cos()];
    let center = [0.0, 0.5, 2.0];
    let d = n[0] * center[0] + n[1] * center[1] + n[2] * center[2];
    let scene = Scene { normal: n, d, stains: vec![common::Disc { center, radius: 0.08 }], warm: vec![], ambient_k: 295.0, warm_k: 300.0 };
    let poses: Vec<_> = (0..8).map(|k| look_at([-0.3 + 0.08 * k as f64, 0.3, 0.6], center, [0.0, -1.0, 0.0])).collect();
    let map = build(&scene, &poses);
    let regions = query::contaminated(&map, &QueryConfig::default());
    assert_eq!(regions.len(), 1);
    let truth = std::f64::consts::PI * 0.08 * 0.08;
    assert!((regions[0].area_m2 - truth).abs() < 0.1 * truth, "area {} vs {truth}", regions[0].area_m2);
    assert_eq!(regions[0].surface, Surface::Wall);
}

#[test]
fn a_stain_on_a_plane_tilted_against_the_grid_keeps_its_area() {
    // A floor as the first camera of a hand-held walk sees it: tilted against every voxel axis,
    // so each voxel column holds two or three voxels of it, and the stain's rim columns are
    // only partly stain (counted whole, this disc came out +10 %; now +3 %).
    let n = {
        let n = [-0.25f64, -0.70, -0.67];
        let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        n.map(|c| c / l)
    };
    let center = [0.05, 0.4, 2.0];
    let d = n[0] * center[0] + n[1] * center[1] + n[2] * center[2];
    let scene = Scene { normal: n, d, stains: vec![common::Disc { center, radius: 0.07 }], warm: vec![], ambient_k: 295.0, warm_k: 300.0 };
    let poses: Vec<_> = (0..8)
        .map(|k| {
            let a = k as f64 * std::f64::consts::TAU / 8.0;
            let eye = [center[0] - 0.7 * n[0] + 0.15 * a.cos(), center[1] - 0.7 * n[1] + 0.1 * a.sin(), center[2] - 0.7 * n[2]];
            look_at(eye, center, [0.0, -1.0, 0.0])
        })
        .collect();
    let map = build(&scene, &poses);
    let regions = query::contaminated(&map, &QueryConfig::default());
    assert_eq!(regions.len(), 1, "{regions:#?}");
    let truth = std::f64::consts::PI * 0.07 * 0.07;
    assert!((regions[0].area_m2 - truth).abs() < 0.06 * truth, "area {} vs {truth}", regions[0].area_m2);
    // The whole detected set (no contour level) is measured the same way.
    let all = query::area::surface_area(&map, &regions[0].voxels).0;
    assert!((all - truth).abs() < 0.12 * truth, "detected area {all} vs {truth}");
}

/// Every view counts, however glancing (the incidence limits off).
fn every_view() -> MapConfig {
    MapConfig { max_uv_incidence_deg: 90.0, max_thermal_incidence_deg: 90.0, ..MapConfig::default() }
}

#[test]
fn ratio_statistics_stay_true_with_many_views_and_one_glancing_view() {
    let scene = Scene::floor();
    let poses = ring_poses(20, 0.6);
    // The default config (the UV incidence limit off): the glancing view is one more observed frame.
    let mut map = VoxelMap::new(MapConfig::default()).unwrap();
    let mut integ = Integrator::new();
    for (k, p) in poses.iter().enumerate() {
        let cloud = render(&scene, p, 320, 240, 260.0, Stamp::from_secs(k as f64 * 0.1), true);
        integ.integrate(&mut map, &cloud, p).unwrap();
    }
    // A glancing view (20 degrees above the floor, full resolution): the stain is in view but
    // too oblique to be highlighted, and many more pixels fall into each voxel.
    let glance = look_at([-1.2, 1.005 - 1.2 * 20f64.to_radians().tan(), 2.0], [0.0, 1.005, 2.0], [0.0, -1.0, 0.0]);
    let cloud = render(&scene, &glance, 640, 480, 525.0, Stamp::from_secs(5.0), false);
    integ.integrate(&mut map, &cloud, &glance).unwrap();
    let centre = map.voxel_index_of([0.005, 1.005, 2.005]);
    let v = map.voxel(centre).expect("stain centre voxel");
    let uv = v.uv();
    // Counted once per frame, no matter how many pixels fell in the voxel.
    assert_eq!(uv.count, 21, "{uv:?}");
    assert_eq!(uv.highlighted, 20);
    assert!((uv.highlight_ratio() - 20.0 / 21.0).abs() < 1e-6);
    assert_eq!(uv.last_seen_s, 5.0);
    let regions = query::contaminated(&map, &QueryConfig::default());
    assert_eq!(regions.len(), 1);
    let truth = std::f64::consts::PI * 0.01;
    assert!((regions[0].area_m2 - truth).abs() < 0.1 * truth, "area {}", regions[0].area_m2);
}

/// The floor scene seen by 12 views from about 31 degrees of incidence and by 20 glancing views
/// (80 degrees, from all around, full resolution) whose UV highlight is smeared 4 cm past the
/// stain's edge and whose thermal camera reads the warm print 1 K above ambient, not HOT (the
/// emissivity falls at grazing angles), integrated with `cfg`.
fn many_views_and_glancing_ones(cfg: MapConfig) -> VoxelMap {
    let scene = Scene::floor();
    let mut map = VoxelMap::new(cfg).unwrap();
    let mut integ = Integrator::new();
    for (k, p) in ring_poses(12, 0.6).iter().enumerate() {
        let cloud = render(&scene, p, 320, 240, 260.0, Stamp::from_secs(k as f64 * 0.1), true);
        integ.integrate(&mut map, &cloud, p).unwrap();
    }
    let (stain, warm) = (scene.stains[0], scene.warm[0]);
    for k in 0..20 {
        let a = k as f64 / 20.0 * std::f64::consts::TAU;
        let (d, elevation) = (1.0, 10f64.to_radians());
        let eye = [stain.center[0] + d * a.cos(), 1.005 - d * elevation.tan(), stain.center[2] + d * a.sin()];
        let pose = look_at(eye, stain.center, [0.0, -1.0, 0.0]);
        let mut cloud = render(&scene, &pose, 640, 480, 525.0, Stamp::from_secs(2.0 + k as f64 * 0.1), true);
        for i in 0..cloud.len() {
            let p = cloud.position[i];
            let w = pose * nalgebra::Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
            let dist = |c: [f64; 3]| ((w.x - c[0]).powi(2) + (w.z - c[2]).powi(2)).sqrt();
            if dist(stain.center) <= stain.radius + 0.04 {
                cloud.flags[i] |= registration::flags::UV_HIGHLIGHT;
                cloud.uv_score[i] = 0.9;
            }
            if dist(warm.center) <= warm.radius {
                cloud.flags[i] &= !registration::flags::HOT;
                cloud.temperature[i] = scene.ambient_k + 1.0;
            }
        }
        integ.integrate(&mut map, &cloud, &pose).unwrap();
    }
    map
}

#[test]
fn glancing_views_neither_smear_a_stain_nor_cool_a_hand_print() {
    let scene = Scene::floor();
    let truth = std::f64::consts::PI * 0.01;
    // Both limits at 70 degrees (the thermal default; UV's default is 90, off): the glancing
    // views update the geometry only.
    let map = many_views_and_glancing_ones(MapConfig { max_uv_incidence_deg: 70.0, ..MapConfig::default() });
    let uv = map.voxel(map.voxel_index_of([0.005, 1.005, 2.005])).expect("stain centre voxel").uv();
    assert_eq!((uv.count, uv.highlighted), (12, 12), "{uv:?}");
    // Just outside the stain, where only the glancing views smeared the highlight.
    let rim = map.voxel(map.voxel_index_of([0.125, 1.005, 2.005])).expect("rim voxel").uv();
    assert_eq!((rim.count, rim.highlighted), (12, 0), "{rim:?}");
    let regions = query::contaminated(&map, &QueryConfig::default());
    assert_eq!(regions.len(), 1, "{regions:#?}");
    assert!((regions[0].area_m2 - truth).abs() < 0.1 * truth, "area {} vs {truth}", regions[0].area_m2);
    let warm = map.voxel(map.voxel_index_of([0.405, 1.005, 2.005])).expect("warm print voxel").thermal();
    assert_eq!((warm.count, warm.hot_count), (12, 12), "{warm:?}");
    assert!((warm.mean_k - scene.warm_k).abs() < 0.01, "{warm:?}");
    let heat = query::heat(&map, &QueryConfig::default());
    eprintln!(
        "limits 70 deg: stain {:.1} cm2 (true {:.1}), print {:.1} cm2, {:.2} K",
        regions[0].area_m2 * 1e4,
        truth * 1e4,
        heat.first().map_or(0.0, |r| r.area_m2 * 1e4),
        warm.mean_k
    );
    assert_eq!(heat.len(), 1, "{heat:#?}");
    let print = std::f64::consts::PI * 0.06 * 0.06;
    assert!((heat[0].area_m2 - print).abs() < 0.15 * print, "heat area {} vs {print}", heat[0].area_m2);

    // Every view counted: the smear is highlighted in most of its frames (a glancing view's
    // pixels lie 1.1 cm apart along its ray, so not every one hits a given voxel), a ratio
    // above tau, and the print's mean is pulled down by more than 3 K.
    let map = many_views_and_glancing_ones(every_view());
    let rim = map.voxel(map.voxel_index_of([0.125, 1.005, 2.005])).expect("rim voxel").uv();
    assert!(rim.count > 12 && rim.highlight_ratio() > QueryConfig::default().tau, "{rim:?}");
    let regions = query::contaminated(&map, &QueryConfig::default());
    assert!(regions.iter().map(|r| r.area_m2).sum::<f64>() > 1.5 * truth, "{regions:#?}");
    let warm = map.voxel(map.voxel_index_of([0.405, 1.005, 2.005])).expect("warm print voxel").thermal();
    eprintln!(
        "every view: stain {:.1} cm2, rim {}/{} frames, print {:.2} K",
        regions.iter().map(|r| r.area_m2).sum::<f64>() * 1e4,
        rim.highlighted,
        rim.count,
        warm.mean_k
    );
    assert!(warm.mean_k < scene.warm_k - 3.0, "{warm:?}");
}

#[test]
fn heat_trace_is_found_against_the_robust_ambient() {
    let scene = Scene::floor();
    let map = build(&scene, &ring_poses(10, 0.8));
    let regions = query::heat(&map, &QueryConfig::default());
    assert_eq!(regions.len(), 1, "{regions:#?}");
    let r = &regions[0];
    assert_eq!(r.kind, RegionKind::Heat);
    assert!((r.ambient_k.unwrap() - 295.0).abs() < 0.01);
    assert!((r.peak_temperature_k.unwrap() - 303.0).abs() < 0.02);
    let truth = std::f64::consts::PI * 0.06 * 0.06;
    assert!((r.area_m2 - truth).abs() < 0.15 * truth, "area {} vs {truth}", r.area_m2);
    assert!((r.centroid[0] - 0.4).abs() < 0.01);
}

#[test]
fn coverage_reports_what_the_cameras_missed() {
    let scene = Scene::floor();
    let poses = ring_poses(6, 0.8);
    // The far floor is seen at more than 70 degrees of incidence, which the default thermal
    // limit would report as blind to the thermal camera; here every view counts.
    let mut map = VoxelMap::new(every_view()).unwrap();
    let mut integ = Integrator::new();
    for (k, p) in poses.iter().enumerate() {
        let mut cloud = render(&scene, p, 320, 240, 260.0, Stamp::from_secs(k as f64), true);
        if k == 0 {
            // The first frame's UV camera saw nothing: the surface only it mapped is UV-blind.
            for f in cloud.flags.iter_mut() {
                *f &= !registration::flags::SEEN_UV;
            }
        }
        integ.integrate(&mut map, &cloud, p).unwrap();
    }
    let cov = query::coverage(&map, &QueryConfig::default());
    assert!(cov.surface_m2 > 0.5, "{}", cov.surface_m2);
    assert!((cov.thermal_percent - 100.0).abs() < 1e-6);
    assert!(cov.uv_percent < 100.0 && cov.uv_percent > 10.0, "{}", cov.uv_percent);
    assert!(!cov.regions.is_empty());
    assert!(cov.regions.iter().all(|r| r.blind_to.as_deref() == Some("uv")));
    // The one-pass areas equal the per-subset computation exactly.
    let all: Vec<_> = map.voxels().map(|(i, _)| i).collect();
    let uv_seen: Vec<_> = map.voxels().filter(|(_, v)| v.uv().count > 0).map(|(i, _)| i).collect();
    let odd: Vec<_> = map.voxels().filter(|(i, _)| i[0] % 2 != 0).map(|(i, _)| i).collect();
    let (surface, sub) = query::area::total_areas(&map, |v| ((v.uv().count > 0) as u8) << 1 | (v.hits() % 2 == 1) as u8);
    assert_eq!(surface, query::area::total_area(&map, all.iter().copied()));
    assert_eq!(sub[1], query::area::total_area(&map, uv_seen.iter().copied()));
    let odd_hits: Vec<_> = map.voxels().filter(|(_, v)| v.hits() % 2 == 1).map(|(i, _)| i).collect();
    assert_eq!(sub[0], query::area::total_area(&map, odd_hits.iter().copied()));
    assert!(!odd.is_empty() && sub[2..].iter().all(|a| *a == 0.0));
    assert_eq!(cov.surface_m2, surface);
    let blind: f64 = cov.regions.iter().map(|r| r.area_m2).sum();
    assert!(
        (blind + cov.uv_observed_m2 - cov.surface_m2).abs() < 0.05 * cov.surface_m2,
        "{blind} + {} vs {}",
        cov.uv_observed_m2,
        cov.surface_m2
    );
}

#[test]
fn spatial_queries_find_voxels_rays_and_nearest_regions() {
    let scene = Scene::floor();
    let map = build(&scene, &ring_poses(8, 0.8));
    let regions = query::contaminated(&map, &QueryConfig::default());
    // Ray from the first camera straight down at the stain centre.
    let hit = spatial::raycast(&map, [0.0, 0.0, 2.0], [0.0, 1.0, 0.0], 5.0).expect("hits the floor");
    assert!((hit.distance_m - 1.0).abs() < 0.011, "{hit:?}");
    assert_eq!(hit.voxel[1], 99.max(hit.voxel[1]));
    assert!(spatial::raycast(&map, [0.0, 0.0, 2.0], [0.0, -1.0, 0.0], 5.0).is_none());
    let in_ball = spatial::voxels_in_sphere(&map, [0.0, 1.0, 2.0], 0.05);
    assert!(in_ball.len() > 50 && in_ball.len() < 200, "{}", in_ball.len());
    let in_box = spatial::voxels_in_box(&map, [-0.05, 0.9, 1.95], [0.05, 1.1, 2.05]);
    assert!(in_box.len() >= 100 && in_box.len() <= 250, "{}", in_box.len());
    assert_eq!(spatial::regions_in_sphere(&regions, [0.0, 1.0, 2.0], 0.01).len(), 1);
    assert!(spatial::regions_in_box(&regions, [1.0, 0.0, 0.0], [2.0, 0.5, 1.0]).is_empty());
    let loc = spatial::RegionLocator::new(&map, &regions);
    let near = loc.nearest([0.5, 1.0, 2.0]).unwrap();
    assert_eq!(near.region_id, 1);
    assert!((near.distance_m - 0.4).abs() < 0.02, "{near:?}");
}
