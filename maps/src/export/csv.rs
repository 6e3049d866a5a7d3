//! Regions as CSV, one row per region, for reports and spreadsheets.

use std::path::Path;

use crate::error::{MapError, Result};
use crate::query::Region;

/// The CSV header line (without newline).
pub const HEADER: &str = "id,kind,surface,centroid_x,centroid_y,centroid_z,area_m2,bbox_min_x,bbox_min_y,bbox_min_z,bbox_max_x,bbox_max_y,bbox_max_z,voxels,observations,confidence,first_seen_s,last_seen_s,mean_uv_score,max_uv_score,peak_temperature_k,mean_temperature_k,ambient_k,blind_to";

fn opt(x: Option<f32>) -> String {
    x.map(|v| format!("{v:.3}")).unwrap_or_default()
}

/// The regions as CSV text (a header line, then one line per region).
pub fn regions_csv(regions: &[Region]) -> String {
    let mut s = String::from(HEADER);
    s.push('\n');
    for r in regions {
        s.push_str(&format!(
            "{},{},{},{:.4},{:.4},{:.4},{:.6},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{},{},{:.3},{:.3},{:.3},{},{},{},{},{},{}\n",
            r.id,
            r.kind.name(),
            r.surface.name(),
            r.centroid[0],
            r.centroid[1],
            r.centroid[2],
            r.area_m2,
            r.bbox_min[0],
            r.bbox_min[1],
            r.bbox_min[2],
            r.bbox_max[0],
            r.bbox_max[1],
            r.bbox_max[2],
            r.voxel_count,
            r.observations,
            r.confidence,
            r.first_seen_s,
            r.last_seen_s,
            opt(r.mean_uv_score),
            opt(r.max_uv_score),
            opt(r.peak_temperature_k),
            opt(r.mean_temperature_k),
            opt(r.ambient_k),
            r.blind_to.as_deref().unwrap_or(""),
        ));
    }
    s
}

/// Writes the regions as CSV to `path` (atomically).
pub fn write_regions_csv(regions: &[Region], path: &Path) -> Result<()> {
    sensors::fsutil::write_atomic(path, regions_csv(regions).as_bytes())
        .map_err(|e| MapError::Export { path: path.to_path_buf(), reason: e.to_string() })
}
