//! The map as MCAP for Foxglove: `/spectramap/map` is a `foxglove.PointCloud` (fields x, y, z,
//! red, green, blue, alpha, temperature, uv_score) and `/spectramap/regions` a
//! `foxglove.SceneUpdate` with one box and one label per region.
//!
//! Encoding: JSON messages (`json` message encoding) with JSON Schema schemas (`jsonschema`),
//! which Foxglove reads natively; the point buffer is base64 in the `data` field, as Foxglove's
//! JSON convention for `bytes` requires. Messages are stamped at the map's start stamp, so the
//! map lines up with the bag it came from.

use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::Path;

use serde_json::{json, Value};

use crate::colour::{ColorMode, Colorizer};
use crate::error::{MapError, Result};
use crate::map::VoxelMap;
use crate::query::{QueryConfig, Region, RegionKind};

/// Topic of the point cloud.
pub const MAP_TOPIC: &str = "/spectramap/map";
/// Topic of the region boxes.
pub const REGIONS_TOPIC: &str = "/spectramap/regions";
/// Frame id of both.
pub const FRAME_ID: &str = "map";

/// foxglove.PackedElementField numeric types.
const UINT8: u32 = 1;
const FLOAT32: u32 = 7;

const TIME: &str =
    r#"{"type":"object","properties":{"sec":{"type":"integer","minimum":0},"nsec":{"type":"integer","minimum":0,"maximum":999999999}}}"#;
const VEC3: &str = r#"{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}}}"#;
const QUAT: &str =
    r#"{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}}}"#;
const COLOR: &str =
    r#"{"type":"object","properties":{"r":{"type":"number"},"g":{"type":"number"},"b":{"type":"number"},"a":{"type":"number"}}}"#;

fn pose_schema() -> String {
    format!(r#"{{"type":"object","properties":{{"position":{VEC3},"orientation":{QUAT}}}}}"#)
}

/// JSON Schema of foxglove.PointCloud.
pub fn point_cloud_schema() -> String {
    format!(
        r#"{{"title":"foxglove.PointCloud","description":"A collection of N-dimensional points, which may contain additional fields with information like normals, intensity, etc.","type":"object","properties":{{"timestamp":{TIME},"frame_id":{{"type":"string"}},"pose":{},"point_stride":{{"type":"integer","minimum":0}},"fields":{{"type":"array","items":{{"type":"object","properties":{{"name":{{"type":"string"}},"offset":{{"type":"integer","minimum":0}},"type":{{"type":"integer"}}}}}}}},"data":{{"type":"string","contentEncoding":"base64"}}}}}}"#,
        pose_schema()
    )
}

/// JSON Schema of foxglove.SceneUpdate (the parts used: cubes and texts).
pub fn scene_update_schema() -> String {
    let pose = pose_schema();
    let empty = r#"{"type":"array","items":{"type":"object"}}"#;
    format!(
        r#"{{"title":"foxglove.SceneUpdate","description":"An update to the entities displayed in a 3D scene","type":"object","properties":{{"deletions":{{"type":"array","items":{{"type":"object","properties":{{"timestamp":{TIME},"type":{{"type":"integer"}},"id":{{"type":"string"}}}}}}}},"entities":{{"type":"array","items":{{"type":"object","properties":{{"timestamp":{TIME},"frame_id":{{"type":"string"}},"id":{{"type":"string"}},"lifetime":{TIME},"frame_locked":{{"type":"boolean"}},"metadata":{{"type":"array","items":{{"type":"object","properties":{{"key":{{"type":"string"}},"value":{{"type":"string"}}}}}}}},"arrows":{empty},"cubes":{{"type":"array","items":{{"type":"object","properties":{{"pose":{pose},"size":{VEC3},"color":{COLOR}}}}}}},"spheres":{empty},"cylinders":{empty},"lines":{empty},"triangles":{empty},"texts":{{"type":"array","items":{{"type":"object","properties":{{"pose":{pose},"billboard":{{"type":"boolean"}},"font_size":{{"type":"number"}},"scale_invariant":{{"type":"boolean"}},"color":{COLOR},"text":{{"type":"string"}}}}}}}},"models":{empty}}}}}}}}}}}"#
    )
}

/// Standard base64 (RFC 4648, with padding).
pub fn base64(data: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::with_capacity(data.len().div_ceil(3) * 4);
    for c in data.chunks(3) {
        let b = [c[0], *c.get(1).unwrap_or(&0), *c.get(2).unwrap_or(&0)];
        let n = (b[0] as u32) << 16 | (b[1] as u32) << 8 | b[2] as u32;
        s.push(A[(n >> 18) as usize & 63] as char);
        s.push(A[(n >> 12) as usize & 63] as char);
        s.push(if c.len() > 1 { A[(n >> 6) as usize & 63] as char } else { '=' });
        s.push(if c.len() > 2 { A[n as usize & 63] as char } else { '=' });
    }
    s
}

fn stamp_json(ns: u64) -> Value {
    json!({"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000})
}

fn identity_pose(p: [f32; 3]) -> Value {
    json!({"position": {"x": p[0], "y": p[1], "z": p[2]}, "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}})
}

/// The foxglove.PointCloud message (JSON) of the map.
pub fn point_cloud_message(map: &VoxelMap, mode: ColorMode, query: &QueryConfig, stamp_ns: u64) -> Value {
    const STRIDE: usize = 24;
    let colorizer = Colorizer::new(map, mode, query);
    let mut data = Vec::with_capacity(map.len() * STRIDE);
    for (i, v) in map.voxels() {
        let p = map.centroid(i, v);
        for c in p {
            data.extend_from_slice(&c.to_le_bytes());
        }
        let c = colorizer.colour(v);
        data.extend_from_slice(&[c[0], c[1], c[2], 255]);
        let t = v.thermal();
        let u = v.uv();
        data.extend_from_slice(&(if t.count > 0 { t.mean_k } else { f32::NAN }).to_le_bytes());
        data.extend_from_slice(&(if u.count > 0 { u.mean_score } else { f32::NAN }).to_le_bytes());
    }
    let field = |name: &str, offset: u32, ty: u32| json!({"name": name, "offset": offset, "type": ty});
    json!({
        "timestamp": stamp_json(stamp_ns),
        "frame_id": FRAME_ID,
        "pose": identity_pose([0.0; 3]),
        "point_stride": STRIDE,
        "fields": [
            field("x", 0, FLOAT32), field("y", 4, FLOAT32), field("z", 8, FLOAT32),
            field("red", 12, UINT8), field("green", 13, UINT8), field("blue", 14, UINT8), field("alpha", 15, UINT8),
            field("temperature", 16, FLOAT32), field("uv_score", 20, FLOAT32)
        ],
        "data": base64(&data),
    })
}

/// The foxglove.SceneUpdate message (JSON) with a translucent box and a label per region.
pub fn scene_update_message(regions: &[Region], stamp_ns: u64) -> Value {
    let entities: Vec<Value> = regions
        .iter()
        .map(|r| {
            let c = [0, 1, 2].map(|k| 0.5 * (r.bbox_min[k] + r.bbox_max[k]));
            let size = [0, 1, 2].map(|k| (r.bbox_max[k] - r.bbox_min[k]).max(0.005));
            let (rgb, label) = match r.kind {
                RegionKind::Uv => ([1.0, 0.0, 0.86], format!("UV #{} {:.0} cm2", r.id, r.area_m2 * 1e4)),
                RegionKind::Heat => ([1.0, 0.45, 0.0], format!("HEAT #{} {:.1} K", r.id, r.peak_temperature_k.unwrap_or(f32::NAN))),
                RegionKind::Unobserved => ([0.5, 0.5, 0.5], format!("BLIND #{} ({})", r.id, r.blind_to.as_deref().unwrap_or("?"))),
            };
            let top = [c[0], r.bbox_min[1] - 0.03, c[2]];
            json!({
                "timestamp": stamp_json(stamp_ns),
                "frame_id": FRAME_ID,
                "id": format!("{}-{}", r.kind.name(), r.id),
                "lifetime": {"sec": 0, "nsec": 0},
                "frame_locked": false,
                "metadata": [
                    {"key": "kind", "value": r.kind.name()},
                    {"key": "area_m2", "value": format!("{:.6}", r.area_m2)},
                    {"key": "surface", "value": r.surface.name()},
                    {"key": "confidence", "value": format!("{:.3}", r.confidence)}
                ],
                "arrows": [], "spheres": [], "cylinders": [], "lines": [], "triangles": [], "models": [],
                "cubes": [{"pose": identity_pose(c), "size": {"x": size[0], "y": size[1], "z": size[2]}, "color": {"r": rgb[0], "g": rgb[1], "b": rgb[2], "a": 0.35}}],
                "texts": [{"pose": identity_pose(top), "billboard": true, "font_size": 14.0, "scale_invariant": true, "color": {"r": rgb[0], "g": rgb[1], "b": rgb[2], "a": 1.0}, "text": label}]
            })
        })
        .collect();
    json!({"deletions": [], "entities": entities})
}

/// The MCAP bytes of the map and its regions.
pub fn mcap_bytes(
    map: &VoxelMap,
    regions: &[Region],
    mode: ColorMode,
    query: &QueryConfig,
) -> std::result::Result<Vec<u8>, mcap::McapError> {
    let stamp = map.meta().start_stamp_ns.unwrap_or(0).max(0) as u64;
    let mut w = mcap::WriteOptions::new().profile("").create(Cursor::new(Vec::new()))?;
    let pc_schema = w.add_schema("foxglove.PointCloud", "jsonschema", point_cloud_schema().as_bytes())?;
    let su_schema = w.add_schema("foxglove.SceneUpdate", "jsonschema", scene_update_schema().as_bytes())?;
    let meta = BTreeMap::new();
    let pc = w.add_channel(pc_schema, MAP_TOPIC, "json", &meta)?;
    let su = w.add_channel(su_schema, REGIONS_TOPIC, "json", &meta)?;
    let header = |channel_id| mcap::records::MessageHeader { channel_id, sequence: 0, log_time: stamp, publish_time: stamp };
    let msg = point_cloud_message(map, mode, query, stamp).to_string();
    w.write_to_known_channel(&header(pc), msg.as_bytes())?;
    let msg = scene_update_message(regions, stamp).to_string();
    w.write_to_known_channel(&header(su), msg.as_bytes())?;
    w.finish()?;
    Ok(w.into_inner().into_inner())
}

/// Writes the map and its regions as MCAP to `path` (atomically).
pub fn write_mcap(map: &VoxelMap, regions: &[Region], path: &Path, mode: ColorMode, query: &QueryConfig) -> Result<()> {
    let err = |reason: String| MapError::Export { path: path.to_path_buf(), reason };
    let bytes = mcap_bytes(map, regions, mode, query).map_err(|e| err(e.to_string()))?;
    sensors::fsutil::write_atomic(path, &bytes).map_err(|e| err(e.to_string()))
}
