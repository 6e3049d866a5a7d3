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
    /// The region's id as text (a true region's name, a found region's number; empty if none).
    pub id: String,
    /// The true region's label (`stain`, `drip`, `hand_print`, `warm_fixture`, ...; empty if none).
    pub label: String,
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
        let text = |k: &str| match v.get(k) {
            Some(serde_json::Value::String(s)) => s.clone(),
            Some(serde_json::Value::Number(n)) => n.to_string(),
            _ => String::new(),
        };
        Some(RegionBox {
            id: text("id"),
            label: text("label"),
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
            id: self.id.clone(),
            label: self.label.clone(),
            kind: self.kind.clone(),
            centroid: t.transform_point(&self.centroid.into()).coords,
            area_m2: self.area_m2,
            bbox_min: bmin,
            bbox_max: bmax,
        }
    }

    fn near(&self, p: &Vector3<f64>) -> bool {
        self.contains_grown(p, MATCH_MARGIN_M)
    }

    fn contains_grown(&self, p: &Vector3<f64>, margin_m: f64) -> bool {
        (0..3).all(|i| p[i] >= self.bbox_min[i] - margin_m && p[i] <= self.bbox_max[i] + margin_m)
    }
}

/// A true region is scored for recall and area when the map observed at least this share of its
/// box's face (as `maps/tests/simulated.rs` scores, there by voxel count): what the walk never showed is the coverage query's
/// business (blind, not clean).
pub const OBSERVED_SHARE: f64 = 0.5;

/// How far outside a true region's box a voxel centroid may lie and still count as observing it, metres.
const OBSERVED_MARGIN_M: f64 = 0.01;

/// The share of `truth`'s face that `map` observed: the true box (in the truth's world) is seen
/// along its thinnest axis as a grid of voxel-sized cells; a cell is observed when a voxel the
/// thermal (`heat`) or UV camera observed in at least `min_observations` frames has its
/// centroid, moved by `gt_from_map`, in that cell and within 1 cm of the box off the face. In
/// [0, 1].
pub fn observed_share(map: &maps::VoxelMap, truth: &RegionBox, gt_from_map: &nalgebra::Isometry3<f64>, min_observations: u32) -> f64 {
    let in_map = truth.transformed(&gt_from_map.inverse());
    let grow = |c: Vector3<f64>, d: f64| [(c.x + d) as f32, (c.y + d) as f32, (c.z + d) as f32];
    let m = OBSERVED_MARGIN_M;
    let candidates = maps::query::spatial::voxels_in_box(map, grow(in_map.bbox_min, -m), grow(in_map.bbox_max, m));
    let extent = truth.bbox_max - truth.bbox_min;
    let thin = extent.imin();
    let (a, b) = match thin {
        0 => (1, 2),
        1 => (0, 2),
        _ => (0, 1),
    };
    let cell = map.voxel_size() as f64;
    let cells = |axis: usize| ((extent[axis] / cell).ceil() as usize).max(1);
    let (na, nb) = (cells(a), cells(b));
    let mut seen = vec![false; na * nb];
    for (i, v) in candidates.iter().filter_map(|&i| map.voxel(i).map(|v| (i, v))) {
        let count = if truth.kind == "heat" { v.thermal().count } else { v.uv().count };
        if (count as u32) < min_observations {
            continue;
        }
        let c = map.centroid(i, v);
        let p = gt_from_map.transform_point(&nalgebra::Point3::new(c[0] as f64, c[1] as f64, c[2] as f64)).coords;
        let off = (truth.bbox_min[thin] - p[thin]).max(p[thin] - truth.bbox_max[thin]);
        let (ua, ub) = ((p[a] - truth.bbox_min[a]) / cell, (p[b] - truth.bbox_min[b]) / cell);
        if off > m || ua < 0.0 || ub < 0.0 || ua >= na as f64 || ub >= nb as f64 {
            continue;
        }
        seen[ua as usize * nb + ub as usize] = true;
    }
    seen.iter().filter(|&&s| s).count() as f64 / seen.len() as f64
}

/// How one true region fared in a scoring.
#[derive(Debug, Clone, Serialize)]
pub struct TruthRow {
    /// The true region's id.
    pub id: String,
    /// Its label (`warm_fixture`s count for precision only).
    pub label: String,
    /// `uv` or `heat`.
    pub kind: String,
    /// True area, square metres.
    pub true_area_m2: f64,
    /// Share of the true box's face the map observed, 0-1 (see [`observed_share`]).
    pub observed_share: f64,
    /// Whether it counts for recall and area error.
    pub scored: bool,
    /// Summed area of the found regions on it, square metres (0 when none).
    pub found_area_m2: f64,
    /// Number of found regions on it.
    pub found_regions: usize,
}

/// Scores found regions of `kind` against the true regions that the map observed: recall and
/// the area error run over the true regions (not warm fixtures) with `shares[i]` >=
/// [`OBSERVED_SHARE`] (`shares` parallel to `truth`); a found region is right (precision) when
/// it lies on any true region of its kind. Also returns one row per true region of `kind`.
pub fn score_observed_regions(kind: &str, truth: &[RegionBox], shares: &[f64], found: &[RegionBox]) -> (RegionScore, Vec<TruthRow>) {
    let (mut score, mut area_errs, rows) =
        tally(kind, truth, shares, found, |t, share| t.label != "warm_fixture" && share >= OBSERVED_SHARE);
    score.median_area_error_pct = median(&mut area_errs);
    (score, rows)
}

/// Matches found regions of `kind` to true ones; recall and the area errors (percent, returned
/// unsorted) run over the true regions `scored(region, share)` accepts (`shares` parallel to
/// `truth`, 0 where missing). The score's median area error is left NaN for the caller.
fn tally(
    kind: &str,
    truth: &[RegionBox],
    shares: &[f64],
    found: &[RegionBox],
    scored: impl Fn(&RegionBox, f64) -> bool,
) -> (RegionScore, Vec<f64>, Vec<TruthRow>) {
    let rows: Vec<(&RegionBox, f64)> =
        truth.iter().zip(shares.iter().copied().chain(std::iter::repeat(0.0))).filter(|(t, _)| t.kind == kind).collect();
    let found: Vec<&RegionBox> = found.iter().filter(|r| r.kind == kind).collect();
    let true_pos = found.iter().filter(|f| rows.iter().any(|(t, _)| t.near(&f.centroid))).count();
    let mut area_errs = Vec::new();
    let (mut hit, mut n_scored) = (0, 0);
    let mut out = Vec::new();
    for (t, share) in &rows {
        let on: Vec<&&RegionBox> = found.iter().filter(|f| t.near(&f.centroid)).collect();
        let a: f64 = on.iter().map(|f| f.area_m2).sum();
        let is_scored = scored(t, *share);
        if is_scored {
            n_scored += 1;
            if !on.is_empty() {
                hit += 1;
                area_errs.push(100.0 * (a - t.area_m2).abs() / t.area_m2.max(1e-9));
            }
        }
        out.push(TruthRow {
            id: t.id.clone(),
            label: t.label.clone(),
            kind: kind.into(),
            true_area_m2: t.area_m2,
            observed_share: *share,
            scored: is_scored,
            found_area_m2: a,
            found_regions: on.len(),
        });
    }
    let ratio = |a: usize, b: usize| if b == 0 { 1.0 } else { a as f64 / b as f64 };
    let score = RegionScore {
        kind: kind.into(),
        truth: rows.len(),
        scored: n_scored,
        found: found.len(),
        precision: ratio(true_pos, found.len()),
        recall: ratio(hit, n_scored),
        median_area_error_pct: f64::NAN,
    };
    (score, area_errs, out)
}

/// The median (mean of the middle two for an even count); NaN when empty.
fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => v[n / 2],
        n => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

/// Detection quality of one kind of region.
#[derive(Debug, Clone, Serialize)]
pub struct RegionScore {
    /// `uv` or `heat`.
    pub kind: String,
    /// True regions.
    pub truth: usize,
    /// True regions counted for recall and area error (all of them for [`score_regions`];
    /// the observed ones, not warm fixtures, for [`score_observed_regions`]).
    pub scored: usize,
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
    let (mut score, mut area_errs, _) = tally(kind, truth, &[], found, |_, _| true);
    area_errs.sort_by(f64::total_cmp);
    score.median_area_error_pct = area_errs.get(area_errs.len() / 2).copied().unwrap_or(f64::NAN);
    score
}

#[cfg(test)]
mod tests {
    use super::*;

    fn r(kind: &str, c: [f64; 3], half: f64, area: f64) -> RegionBox {
        let c = Vector3::from(c);
        RegionBox {
            id: String::new(),
            label: String::new(),
            kind: kind.into(),
            centroid: c,
            area_m2: area,
            bbox_min: c.add_scalar(-half),
            bbox_max: c.add_scalar(half),
        }
    }

    #[test]
    fn observed_scoring_leaves_out_blind_and_fixture_regions_from_recall_and_area() {
        let mut fixture = r("heat", [2.0, 0.0, 0.0], 0.05, 0.05);
        fixture.label = "warm_fixture".into();
        let truth = vec![r("heat", [0.0, 0.0, 0.0], 0.05, 0.01), r("heat", [1.0, 0.0, 0.0], 0.05, 0.01), fixture];
        let found = vec![r("heat", [0.0, 0.0, 0.0], 0.04, 0.012), r("heat", [2.0, 0.0, 0.0], 0.04, 0.02)];
        // The second true region was not observed; the fixture's far side never is.
        let (s, rows) = score_observed_regions("heat", &truth, &[0.9, 0.1, 0.4], &found);
        assert_eq!((s.truth, s.scored, s.found), (3, 1, 2));
        assert_eq!((s.precision, s.recall), (1.0, 1.0));
        assert!((s.median_area_error_pct - 20.0).abs() < 1e-6);
        assert_eq!(rows.iter().map(|r| r.scored).collect::<Vec<_>>(), [true, false, false]);
        assert_eq!(rows[2].found_regions, 1);
        // Without the observation rule the blind region costs recall and the fixture's area counts.
        let all = score_regions("heat", &truth, &found);
        assert!((all.recall - 2.0 / 3.0).abs() < 1e-12);
    }

    #[test]
    fn the_median_of_an_even_count_is_the_mean_of_the_middle_two() {
        assert_eq!(median(&mut [4.0, 1.0, 3.0, 2.0]), 2.5);
        assert_eq!(median(&mut [5.0, 1.0, 3.0]), 3.0);
        assert!(median(&mut []).is_nan());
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
