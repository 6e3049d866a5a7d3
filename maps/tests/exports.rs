//! Exports: PLY columns, MCAP messages that Foxglove can decode, CSV rows, and the rendered PNG.

mod common;

use common::{render, ring_poses, Scene};
use maps::export::mcap::base64;
use maps::{export, query, ColorMode, Integrator, MapConfig, QueryConfig, RenderConfig, View, VoxelMap};
use sensors::Stamp;

fn map() -> VoxelMap {
    let scene = Scene::floor();
    let mut map = VoxelMap::new(MapConfig::default()).unwrap();
    let mut integ = Integrator::new();
    for (k, p) in ring_poses(6, 0.8).iter().enumerate() {
        let cloud = render(&scene, p, 200, 150, 160.0, Stamp::from_secs(100.0 + k as f64 * 0.2), true);
        integ.integrate(&mut map, &cloud, p).unwrap();
    }
    map
}

#[test]
fn ply_has_positions_normals_colours_and_statistics() {
    let m = map();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("map.ply");
    export::write_ply(&m, &path, ColorMode::Thermal, &QueryConfig::default()).unwrap();
    let ply = registration::ply::Ply::load(&path).unwrap();
    assert_eq!(ply.vertex_count, m.len());
    for name in
        ["x", "y", "z", "nx", "ny", "nz", "red", "green", "blue", "temperature_k", "uv_score", "uv_ratio", "hot_count", "thermal_count"]
    {
        assert!(ply.column(name).is_some(), "missing {name}");
    }
    let y = ply.column("y").unwrap().to_f32();
    assert!(y.iter().all(|v| (v - 1.005).abs() < 0.006));
    let t = ply.column("temperature_k").unwrap().to_f32();
    assert!(t.iter().any(|v| (v - 303.0).abs() < 0.01) && t.iter().any(|v| (v - 295.0).abs() < 0.01));
}

#[test]
fn mcap_holds_a_point_cloud_and_a_scene_update_in_json() {
    let m = map();
    let regions = query::contaminated(&m, &QueryConfig::default());
    assert_eq!(regions.len(), 1);
    let bytes = export::mcap::mcap_bytes(&m, &regions, ColorMode::RgbThermalUv, &QueryConfig::default()).unwrap();
    let mut seen = Vec::new();
    for msg in mcap::MessageStream::new(&bytes).unwrap() {
        let msg = msg.unwrap();
        assert_eq!(msg.channel.message_encoding, "json");
        let schema = msg.channel.schema.as_ref().unwrap();
        assert_eq!(schema.encoding, "jsonschema");
        let _: serde_json::Value = serde_json::from_slice(&schema.data).unwrap();
        let v: serde_json::Value = serde_json::from_slice(&msg.data).unwrap();
        assert_eq!(msg.log_time, 100_000_000_000);
        seen.push((schema.name.clone(), v));
    }
    assert_eq!(seen.len(), 2);
    let (name, pc) = &seen[0];
    assert_eq!(name, "foxglove.PointCloud");
    assert_eq!(pc["point_stride"], 24);
    let names: Vec<&str> = pc["fields"].as_array().unwrap().iter().map(|f| f["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["x", "y", "z", "red", "green", "blue", "alpha", "temperature", "uv_score"]);
    assert_eq!(pc["data"].as_str().unwrap().len(), (m.len() * 24).div_ceil(3) * 4);
    let (name, su) = &seen[1];
    assert_eq!(name, "foxglove.SceneUpdate");
    let e = &su["entities"][0];
    assert_eq!(e["id"], "uv-1");
    assert!(e["texts"][0]["text"].as_str().unwrap().starts_with("UV #1"));
    assert!(e["cubes"][0]["size"]["x"].as_f64().unwrap() > 0.15);
}

#[test]
fn base64_matches_rfc4648_vectors() {
    assert_eq!(base64(b""), "");
    assert_eq!(base64(b"f"), "Zg==");
    assert_eq!(base64(b"fo"), "Zm8=");
    assert_eq!(base64(b"foo"), "Zm9v");
    assert_eq!(base64(b"foobar"), "Zm9vYmFy");
}

#[test]
fn regions_csv_has_one_row_per_region() {
    let m = map();
    let mut regions = query::contaminated(&m, &QueryConfig::default());
    regions.extend(query::heat(&m, &QueryConfig::default()));
    let csv = export::csv::regions_csv(&regions);
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 1 + regions.len());
    assert_eq!(lines[0], export::csv::HEADER);
    let cols = lines[0].split(',').count();
    assert!(lines.iter().all(|l| l.split(',').count() == cols));
    assert!(lines[1].starts_with("1,uv,floor,"));
    assert!(lines[2].starts_with("1,heat,floor,"));
}

#[test]
fn rendered_png_outlines_regions_and_has_a_colour_bar() {
    let m = map();
    let dir = tempfile::tempdir().unwrap();
    for view in [View::Top, View::Perspective] {
        let path = dir.path().join(format!("{view:?}.png"));
        let cfg = RenderConfig { width: 800, height: 600, view, mode: ColorMode::RgbThermalUv };
        let regions = maps::render::render_png(&m, &path, &cfg, &QueryConfig::default()).unwrap();
        if let Ok(d) = std::env::var("SPECTRAMAP_KEEP_RENDER") {
            let _ = std::fs::copy(&path, std::path::Path::new(&d).join(path.file_name().unwrap()));
        }
        assert_eq!(regions.len(), 2);
        let img = image::open(&path).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), (800, 600));
        let count = |c: [u8; 3]| img.pixels().filter(|p| p.0 == c).count();
        assert!(count([0, 255, 255]) > 50, "{view:?}: no UV outline");
        assert!(count([255, 230, 0]) > 20, "{view:?}: no heat outline");
        assert!(count([255, 0, 220]) > 50, "{view:?}: no contaminated voxels");
        // The colour bar's top is the warm ramp's hottest colour.
        assert!(count(maps::colour::warm(1.0)) >= 24);
    }
}
