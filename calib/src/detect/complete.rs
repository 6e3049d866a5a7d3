//! Completing a partly grown lattice and checking a finished one, both with local homographies:
//! a missing hole's position is predicted by the homography (or, with few neighbours, the affine
//! map) fitted to the ordered holes within two or three lattice steps of it, so the prediction
//! follows lens distortion and perspective locally. A candidate — also a weak one, found only at
//! relaxed thresholds — is taken only when it sits within a small fraction of the predicted local
//! spacing of that prediction; and a finished grid is accepted only when every hole sits where
//! its neighbours (without it) predict.

use std::collections::HashMap;

use nalgebra::{Matrix2, Matrix3, Point2, Point3, Vector2, Vector3};

use super::blobs::Blob;

/// A hole taken during completion must lie within this fraction of the predicted local spacing.
pub const COMPLETE_TOLERANCE: f64 = 0.25;
/// In a finished grid every refined hole centre must lie within this fraction of the local
/// spacing of where its neighbours predict it.
pub const CONSISTENCY_TOLERANCE: f64 = 0.3;
/// The same for the candidates' (unrefined, noisier) centres when a grid is ordered.
pub const ORDER_TOLERANCE: f64 = 0.4;
/// A completed hole's area may differ from its neighbours' median by at most this factor (loose:
/// a small hole's merged candidate often takes its area from a coarse scale's halo; the position
/// is what matters, and two holes blurred into one sit half a step from either prediction).
const COMPLETE_AREA_RATIO: f64 = 10.0;

/// A local map from lattice cells to pixels.
enum LocalMap {
    Homography(Matrix3<f64>),
    Affine(Matrix2<f64>, Vector2<f64>),
}

impl LocalMap {
    fn apply(&self, m: f64, n: f64) -> Option<Point2<f64>> {
        match self {
            LocalMap::Homography(h) => {
                let p = h * Vector3::new(m, n, 1.0);
                (p.z.abs() > 1e-12).then(|| Point2::new(p.x / p.z, p.y / p.z))
            }
            LocalMap::Affine(a, t) => Some(Point2::from(a * Vector2::new(m, n) + t)),
        }
    }
}

/// Least-squares affine map from lattice cells to pixels; `None` when the cells are collinear.
fn affine(cells: &[(f64, f64)], pix: &[Point2<f64>]) -> Option<LocalMap> {
    let k = cells.len() as f64;
    let om = cells.iter().fold(Vector2::zeros(), |s, c| s + Vector2::new(c.0, c.1)) / k;
    let im = pix.iter().fold(Vector2::zeros(), |s, p| s + p.coords) / k;
    let (mut soo, mut sio) = (Matrix2::zeros(), Matrix2::zeros());
    for (c, p) in cells.iter().zip(pix) {
        let (o, i) = (Vector2::new(c.0, c.1) - om, p.coords - im);
        soo += o * o.transpose();
        sio += i * o.transpose();
    }
    if soo.symmetric_eigenvalues().min() < 0.2 * k / 4.0 {
        return None;
    }
    let a = sio * soo.try_inverse()?;
    Some(LocalMap::Affine(a, im - a * om))
}

/// Fits the local map at `at` from the ordered cells within `radius` lattice steps (Chebyshev),
/// leaving `at` itself out: a homography with six or more cells spread in two directions, an
/// affine map with three to five. Cells are taken relative to `at`, so the map's origin is `at`.
fn local_map(cells: &HashMap<(i32, i32), usize>, pts: &[&Blob], at: (i32, i32), radius: i32) -> Option<LocalMap> {
    let mut near: Vec<((i32, i32), usize)> = cells
        .iter()
        .filter(|(&c, _)| c != at && (c.0 - at.0).abs() <= radius && (c.1 - at.1).abs() <= radius)
        .map(|(&c, &k)| (c, k))
        .collect();
    near.sort();
    if near.len() < 3 {
        return None;
    }
    let lat: Vec<(f64, f64)> = near.iter().map(|&(c, _)| ((c.0 - at.0) as f64, (c.1 - at.1) as f64)).collect();
    let pix: Vec<Point2<f64>> = near.iter().map(|&(_, k)| pts[k].centre).collect();
    let aff = affine(&lat, &pix)?;
    if near.len() < 6 {
        return Some(aff);
    }
    let obj: Vec<Point3<f64>> = lat.iter().map(|&(m, n)| Point3::new(m, n, 0.0)).collect();
    Some(crate::zhang::homography(&obj, &pix).map(LocalMap::Homography).unwrap_or(aff))
}

/// Where the neighbours of cell `at` predict its hole, and the local spacing there (the shorter
/// of the two predicted lattice steps), pixels.
pub fn predict(cells: &HashMap<(i32, i32), usize>, pts: &[&Blob], at: (i32, i32)) -> Option<(Point2<f64>, f64)> {
    let map = local_map(cells, pts, at, 2).or_else(|| local_map(cells, pts, at, 3))?;
    let p = map.apply(0.0, 0.0)?;
    let s1 = (map.apply(1.0, 0.0)? - p).norm().min((map.apply(-1.0, 0.0)? - p).norm());
    let s2 = (map.apply(0.0, 1.0)? - p).norm().min((map.apply(0.0, -1.0)? - p).norm());
    let step = s1.min(s2);
    (p.x.is_finite() && p.y.is_finite() && step.is_finite() && step > 0.0).then_some((p, step))
}

/// Grows `cells` (lattice cell to index into `pool`) by local-homography prediction: every empty
/// cell next to the lattice whose predicted position is inside the image gets the nearest unused
/// candidate of `pool` within [`COMPLETE_TOLERANCE`] of the predicted spacing, unless its area
/// is far from its neighbours'; repeated until nothing is added or the lattice has `max_cells` cells.
pub fn complete(cells: &mut HashMap<(i32, i32), usize>, pool: &[&Blob], width: u32, height: u32, max_cells: usize) {
    // First drop holes that are not where their neighbours predict them: their cells are
    // searched again.
    let mut doubtful: Vec<(i32, i32)> = cells
        .iter()
        .filter(|(&c, &k)| predict(cells, pool, c).is_some_and(|(p, step)| (pool[k].centre - p).norm() > CONSISTENCY_TOLERANCE * step))
        .map(|(&c, _)| c)
        .collect();
    doubtful.sort();
    for c in doubtful {
        cells.remove(&c);
    }
    let mut used = vec![false; pool.len()];
    for &k in cells.values() {
        used[k] = true;
    }
    loop {
        let mut frontier: Vec<((i32, i32), usize)> = Vec::new();
        for &(m, n) in cells.keys() {
            for to in [(m + 1, n), (m - 1, n), (m, n + 1), (m, n - 1)] {
                if cells.contains_key(&to) || frontier.iter().any(|f| f.0 == to) {
                    continue;
                }
                let support = [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)]
                    .iter()
                    .filter(|d| cells.contains_key(&(to.0 + d.0, to.1 + d.1)))
                    .count();
                frontier.push((to, support));
            }
        }
        // Best-supported cells first, then a fixed order (deterministic).
        frontier.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
        let mut added = false;
        for (to, _) in frontier {
            if cells.len() >= max_cells {
                return;
            }
            let Some((p, step)) = predict(cells, pool, to) else { continue };
            if p.x < 0.0 || p.y < 0.0 || p.x > width as f64 - 1.0 || p.y > height as f64 - 1.0 {
                continue;
            }
            let Some(area) = neighbour_area(cells, pool, to) else { continue };
            let tol = COMPLETE_TOLERANCE * step;
            let hit = pool
                .iter()
                .enumerate()
                .filter(|&(k, b)| !used[k] && b.area < COMPLETE_AREA_RATIO * area && b.area * COMPLETE_AREA_RATIO > area)
                .map(|(k, b)| (k, (b.centre - p).norm()))
                .filter(|&(_, d)| d < tol)
                .min_by(|x, y| x.1.total_cmp(&y.1));
            if let Some((k, _)) = hit {
                used[k] = true;
                cells.insert(to, k);
                added = true;
            }
        }
        if !added {
            return;
        }
    }
}

/// The median area of the holes next to cell `at` (its eight neighbours), px².
pub fn neighbour_area(cells: &HashMap<(i32, i32), usize>, pool: &[&Blob], at: (i32, i32)) -> Option<f64> {
    let mut areas: Vec<f64> = [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)]
        .iter()
        .filter_map(|d| cells.get(&(at.0 + d.0, at.1 + d.1)))
        .map(|&k| pool[k].area)
        .collect();
    areas.sort_by(f64::total_cmp);
    areas.get(areas.len() / 2).copied()
}

/// The hole of a placed grid furthest from where its neighbours predict it: `(board hole index,
/// offset px, local spacing px)` when it exceeds `tolerance` (a fraction of the spacing, e.g.
/// [`CONSISTENCY_TOLERANCE`]).
pub fn worst_inconsistency(
    cells: &HashMap<(i32, i32), usize>,
    pts: &[&Blob],
    order: &[(i32, i32)],
    tolerance: f64,
) -> Option<(usize, f64, f64)> {
    let mut worst: Option<(usize, f64, f64)> = None;
    for (i, &c) in order.iter().enumerate() {
        let (Some(&k), Some((p, step))) = (cells.get(&c), predict(cells, pts, c)) else { continue };
        let off = (pts[k].centre - p).norm();
        if off > tolerance * step && worst.is_none_or(|w| off / step > w.1 / w.2) {
            worst = Some((i, off, step));
        }
    }
    worst
}
