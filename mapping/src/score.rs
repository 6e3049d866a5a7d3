//! Scoring a run against the simulator's ground truth: calibration errors per camera, and
//! precision / recall / area error of the regions a map query found.

use nalgebra::Vector3;
use sensors::rig::{Rig, Spectrum};
use serde::Serialize;

/// How far a found region's centroid may lie outside a true region's box and still match it, metres.
const MATCH_MARGIN_M: f64 = 0.05;

/// The rigid transform from the map's world (the first RGB-D frame's camera frame) into the
/// truth's world: the true pose of the first estimated frame times the inverse of its estimated
/// pose. (A Umeyama fit over a short, nearly straight walk leaves the roll about the path free.)
pub fn gt_world_from_map(est: &sensors::Trajectory, gt: &sensors::Trajectory, tol_s: f64) -> Option<nalgebra::Isometry3<f64>> {
    let (stamp, est0) = (est.stamps.first()?, est.world_from_rgb.first()?);
    let (_, gt0) = gt.nearest(*stamp, tol_s)?;
    Some(gt0 * est0.inverse())
}

/// Calibration error of one camera against the true rig.
#[derive(Debug, Clone, Serialize)]
pub struct CameraError {
    /// Which camera.
    pub camera: String,
    /// Largest relative focal length error, percent.
    pub focal_error_pct: f64,
    /// Principal point error, pixels.
    pub principal_point_error_px: f64,
    /// cam_from_rgb translation error, millimetres (0 for the RGB camera).
    pub translation_error_mm: f64,
    /// cam_from_rgb rotation error, degrees (0 for the RGB camera).
    pub rotation_error_deg: f64,
}

/// Compares every camera of `est` that `truth` also has.
pub fn calibration_errors(est: &Rig, truth: &Rig) -> Vec<CameraError> {
    Spectrum::ALL
        .iter()
        .filter_map(|&s| {
            let (e, t) = (est.camera(s)?, truth.camera(s)?);
            let (ke, kt) = (&e.camera, &t.camera);
            let d = t.cam_from_rgb * e.cam_from_rgb.inverse();
            Some(CameraError {
                camera: s.name().into(),
                focal_error_pct: 100.0 * ((ke.fx - kt.fx).abs() / kt.fx).max((ke.fy - kt.fy).abs() / kt.fy),
                principal_point_error_px: ((ke.cx - kt.cx).powi(2) + (ke.cy - kt.cy).powi(2)).sqrt(),
                translation_error_mm: 1000.0 * (e.cam_from_rgb.translation.vector - t.cam_from_rgb.translation.vector).norm(),
                rotation_error_deg: d.rotation.angle().to_degrees(),
            })
        })
        .collect()
}

/// A region reduced to what scoring needs (true or found), in world coordinates.
#[derive(Debug, Clone, PartialEq)]
pub struct RegionBox {
    /// `uv` or `heat`.
    pub kind: String,
    /// Centroid, metres.
    pub centroid: Vector3<f64>,
    /// Area, square metres.
    pub area_m2: f64,
    /// Box minimum corner, metres.
    pub bbox_min: Vector3<f64>,
    /// Box maximum corner, metres.
    pub bbox_max: Vector3<f64>,
}

impl RegionBox {
    /// Reads `{"kind", "centroid", "area_m2", "bbox_min", "bbox_max"}` from a JSON region object.
    pub fn from_json(v: &serde_json::Value) -> Option<Self> {
        let vec3 = |k: &str| -> Option<Vector3<f64>> {
            let a = v.get(k)?.as_array()?;
            Some(Vector3::new(a.first()?.as_f64()?, a.get(1)?.as_f64()?, a.get(2)?.as_f64()?))
        };
        Some(RegionBox {
            kind: v.get("kind")?.as_str()?.to_string(),
            centroid: vec3("centroid")?,
            area_m2: v.get("area_m2")?.as_f64()?,
            bbox_min: vec3("bbox_min")?,
            bbox_max: vec3("bbox_max")?,
        })
    }

    /// The region moved by a rigid transform (its box grown to hold the moved corners).
    pub fn transformed(&self, t: &nalgebra::Isometry3<f64>) -> Self {
        let (lo, hi) = (self.bbox_min, self.bbox_max);
        let mut bmin = Vector3::repeat(f64::INFINITY);
        let mut bmax = Vector3::repeat(f64::NEG_INFINITY);
        for k in 0..8 {
            let c = Vector3::new(
                if k & 1 == 0 { lo.x } else { hi.x },
                if k & 2 == 0 { lo.y } else { hi.y },
                if k & 4 == 0 { lo.z } else { hi.z },
            );
            let m = t.transform_point(&c.into()).coords;
            bmin = bmin.inf(&m);
            bmax = bmax.sup(&m);
        }
        RegionBox {
            kind: self.kind.clone(),
            centroid: t.transform_point(&self.centroid.into()).coords,
            area_m2: self.area_m2,
            bbox_min: bmin,
            bbox_max: bmax,
        }
    }

    fn near(&self, p: &Vector3<f64>) -> bool {
        (0..3).all(|i| p[i] >= self.bbox_min[i] - MATCH_MARGIN_M && p[i] <= self.bbox_max[i] + MATCH_MARGIN_M)
    }
}

/// Detection quality of one kind of region.
#[derive(Debug, Clone, Serialize)]
pub struct RegionScore {
    /// `uv` or `heat`.
    pub kind: String,
    /// True regions.
    pub truth: usize,
    /// Found regions.
    pub found: usize,
    /// Fraction of found regions that lie on a true region.
    pub precision: f64,
    /// Fraction of true regions that some found region lies on.
    pub recall: f64,
    /// Median of |found area - true area| / true area over matched true regions (summing the
    /// found regions on each), percent.
    pub median_area_error_pct: f64,
}

/// Scores found regions of `kind` against true ones: a found region matches a true region when
/// its centroid lies inside the true box grown by 5 cm.
pub fn score_regions(kind: &str, truth: &[RegionBox], found: &[RegionBox]) -> RegionScore {
    let truth: Vec<&RegionBox> = truth.iter().filter(|r| r.kind == kind).collect();
    let found: Vec<&RegionBox> = found.iter().filter(|r| r.kind == kind).collect();
    let true_pos = found.iter().filter(|f| truth.iter().any(|t| t.near(&f.centroid))).count();
    let mut area_errs = Vec::new();
    let mut hit = 0;
    for t in &truth {
        let on: Vec<&&RegionBox> = found.iter().filter(|f| t.near(&f.centroid)).collect();
        if !on.is_empty() {
            hit += 1;
            let a: f64 = on.iter().map(|f| f.area_m2).sum();
            area_errs.push(100.0 * (a - t.area_m2).abs() / t.area_m2.max(1e-9));
        }
    }
    area_errs.sort_by(f64::total_cmp);
    let ratio = |a: usize, b: usize| if b == 0 { 1.0 } else { a as f64 / b as f64 };
    RegionScore {
        kind: kind.into(),
        truth: truth.len(),
        found: found.len(),
        precision: ratio(true_pos, found.len()),
        recall: ratio(hit, truth.len()),
        median_area_error_pct: area_errs.get(area_errs.len() / 2).copied().unwrap_or(f64::NAN),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn r(kind: &str, c: [f64; 3], half: f64, area: f64) -> RegionBox {
        let c = Vector3::from(c);
        RegionBox { kind: kind.into(), centroid: c, area_m2: area, bbox_min: c.add_scalar(-half), bbox_max: c.add_scalar(half) }
    }

    #[test]
    fn precision_and_recall_count_matches() {
        let truth =
            vec![r("uv", [0.0, 0.0, 0.0], 0.05, 0.01), r("uv", [1.0, 0.0, 0.0], 0.05, 0.01), r("heat", [0.0, 1.0, 0.0], 0.05, 0.01)];
        let found = vec![r("uv", [0.01, 0.0, 0.0], 0.04, 0.011), r("uv", [3.0, 0.0, 0.0], 0.04, 0.01)];
        let s = score_regions("uv", &truth, &found);
        assert_eq!((s.truth, s.found), (2, 2));
        assert!((s.precision - 0.5).abs() < 1e-12 && (s.recall - 0.5).abs() < 1e-12);
        assert!((s.median_area_error_pct - 10.0).abs() < 1e-6);
        let h = score_regions("heat", &truth, &found);
        assert_eq!(h.recall, 0.0);
        assert_eq!(h.precision, 1.0);
    }
}
