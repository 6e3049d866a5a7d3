//! Binary PLY of voxel centroids with normals, colours of the chosen mode, and the statistics as
//! scalar properties (written with the workspace's `registration::ply` writer, atomically).

use std::path::Path;

use registration::ply::{Column, Ply};

use crate::colour::{ColorMode, Colorizer};
use crate::error::{MapError, Result};
use crate::map::VoxelMap;
use crate::query::QueryConfig;

/// The PLY of a map: one vertex per occupied voxel.
pub fn map_ply(map: &VoxelMap, mode: ColorMode, query: &QueryConfig) -> std::result::Result<Ply, registration::ply::PlyError> {
    let colorizer = Colorizer::new(map, mode, query);
    let n = map.len();
    let mut pos = Vec::with_capacity(n);
    let mut nrm = Vec::with_capacity(n);
    let mut rgb = Vec::with_capacity(n);
    let nan = f32::NAN;
    let mut cols: Vec<(&str, Vec<f32>)> = [
        "hits",
        "temperature_k",
        "temperature_std_k",
        "temperature_min_k",
        "temperature_max_k",
        "temperature_recent_k",
        "thermal_count",
        "hot_count",
        "hot_ratio",
        "thermal_first_seen_s",
        "thermal_last_seen_s",
        "uv_intensity",
        "uv_score",
        "uv_score_max",
        "uv_count",
        "uv_highlighted",
        "uv_ratio",
        "uv_first_seen_s",
        "uv_last_seen_s",
    ]
    .into_iter()
    .map(|name| (name, Vec::with_capacity(n)))
    .collect();
    for (i, v) in map.voxels() {
        pos.push(map.centroid(i, v));
        nrm.push(v.normal().unwrap_or([0.0; 3]));
        rgb.push(colorizer.colour(v));
        let t = v.thermal();
        let u = v.uv();
        let ts = t.count > 0;
        let us = u.count > 0;
        let vals = [
            v.hits() as f32,
            if ts { t.mean_k } else { nan },
            if ts { t.variance_k2.sqrt() } else { nan },
            if ts { t.min_k } else { nan },
            if ts { t.max_k } else { nan },
            if ts { t.recent_mean_k } else { nan },
            t.count as f32,
            t.hot_count as f32,
            t.hot_ratio(),
            if ts { t.first_seen_s } else { nan },
            if ts { t.last_seen_s } else { nan },
            if us { u.mean_intensity } else { nan },
            if us { u.mean_score } else { nan },
            if us { u.max_score } else { nan },
            u.count as f32,
            u.highlighted as f32,
            u.highlight_ratio(),
            if us { u.first_seen_s } else { nan },
            if us { u.last_seen_s } else { nan },
        ];
        for (c, x) in cols.iter_mut().zip(vals) {
            c.1.push(x);
        }
    }
    let mut ply = Ply::new(n);
    ply.comment(format!(
        "spectramap voxel map, voxel size {} m, colour mode {:?}, world frame = first RGB camera frame",
        map.voxel_size(),
        mode
    ));
    ply.add_vec3(["x", "y", "z"], &pos)?;
    ply.add_vec3(["nx", "ny", "nz"], &nrm)?;
    ply.add_rgb(["red", "green", "blue"], &rgb)?;
    for (name, c) in cols {
        ply.add(name, Column::F32(c))?;
    }
    Ok(ply)
}

/// Writes the map as a binary PLY to `path` (atomically).
pub fn write_ply(map: &VoxelMap, path: &Path, mode: ColorMode, query: &QueryConfig) -> Result<()> {
    let err = |e: registration::ply::PlyError| MapError::Export { path: path.to_path_buf(), reason: e.to_string() };
    map_ply(map, mode, query).map_err(err)?.save(path).map_err(err)
}
