//! Blob candidates: connected regions of a locally normalised image below (dark holes) or above
//! (bright holes) a z-score threshold, kept when they look like a filled ellipse; and the
//! sub-pixel centre of a hole as the intensity-weighted centroid over an elliptical window with a
//! fitted background plane (robust to vignetting and blur).

use nalgebra::{Matrix2, Point2, Vector2};
use sensors::Image;

use super::ellipse::moment_ellipse;
use super::runs::{regions_above, Region, RegionSums, RunScratch};

/// Which way the holes contrast with the plate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Polarity {
    /// Dark holes on a bright plate (RGB, UV, and thermal with a heated plate).
    DarkOnBright,
    /// Bright holes on a dark plate.
    BrightOnDark,
}

impl Polarity {
    /// Both polarities, the usual one first.
    pub const BOTH: [Polarity; 2] = [Polarity::DarkOnBright, Polarity::BrightOnDark];
}

/// Holes whose moment ellipse has a minor semi-axis of at least this (pixels) are "large": a
/// fragment inside their ellipse is part of them (see [`find_blobs`]'s merge), and a candidate of
/// under half their area is only part of its hole (see `detect::with_neighbour_shapes`). Holes of a
/// few pixels (the thermal camera's) are not: their blurred ellipses reach the next holes.
pub const LARGE_HOLE_SEMI_AXIS_PX: f64 = 4.0;

/// A blob candidate: centre and shape in pixels.
#[derive(Debug, Clone, PartialEq)]
pub struct Blob {
    /// Centre in pixels (pixel centres at integers).
    pub centre: Point2<f64>,
    /// Area in pixels.
    pub area: f64,
    /// Covariance of the blob's pixels (px²); a filled ellipse of semi-axes a, b has eigenvalues a²/4, b²/4.
    pub cov: Matrix2<f64>,
    /// In how many thresholds and scales the blob was found.
    pub support: usize,
}

impl Blob {
    /// The minor semi-axis of the blob's moment ellipse, pixels.
    pub fn minor_semi_axis(&self) -> f64 {
        2.0 * self.cov.symmetric_eigenvalues().min().max(0.0).sqrt()
    }

    /// Whether point `p` (pixels) lies inside the blob's moment ellipse (semi-axes twice the
    /// square roots of the covariance's eigenvalues).
    pub fn ellipse_holds(&self, p: Point2<f64>) -> bool {
        let d = p - self.centre;
        (self.cov * 4.0).try_inverse().is_some_and(|inv| (d.transpose() * inv * d)[0] <= 1.0)
    }

    /// Radius of the circle of the same area, pixels.
    pub fn radius(&self) -> f64 {
        (self.area / std::f64::consts::PI).sqrt()
    }
}

/// Limits on blob candidates.
#[derive(Debug, Clone)]
pub struct BlobLimits {
    /// Smallest area in pixels.
    pub min_area: f64,
    /// Largest area in pixels.
    pub max_area: f64,
    /// z-score thresholds (positive; applied with the polarity's sign).
    pub thresholds: Vec<f32>,
}

/// Finds blob candidates in hole-score images (one per window size, see
/// [`super::normalise::hole_scores`]).
pub fn find_blobs(scores: &[Image<f32>], limits: &BlobLimits) -> Vec<Blob> {
    let mut raw = Vec::new();
    let mut scratch = RunScratch::default();
    let mut regions = Vec::new();
    for z in scores {
        for &t in &limits.thresholds {
            regions_above(&z.data, z.width as usize, t, &mut scratch, &mut regions);
            components(&regions, limits, &mut raw);
        }
    }
    merge(raw)
}

/// The connected regions (4-neighbourhood, see [`regions_above`]) that pass the shape tests.
fn components(regions: &[Region], limits: &BlobLimits, out: &mut Vec<Blob>) {
    for r in regions {
        let m = Moments::from_sums(&r.sums);
        if r.border || m.n < limits.min_area || m.n > limits.max_area {
            continue;
        }
        let (centre, cov) = m.centre_and_cov();
        if !is_elliptic(m.n, &cov) {
            continue;
        }
        out.push(Blob { centre, area: m.n, cov, support: 1 });
    }
}

/// Running first and second moments of a region's pixels.
#[derive(Debug, Clone, Copy, Default)]
struct Moments {
    n: f64,
    sx: f64,
    sy: f64,
    sxx: f64,
    syy: f64,
    sxy: f64,
}

impl Moments {
    /// The moments of a region's exact integer sums (exact in f64 below 2^53, like pixel-by-pixel sums).
    fn from_sums(s: &RegionSums) -> Self {
        Moments { n: s.n as f64, sx: s.sx as f64, sy: s.sy as f64, sxx: s.sxx as f64, syy: s.syy as f64, sxy: s.sxy as f64 }
    }

    /// Adds pixel (u, v).
    fn add(&mut self, u: usize, v: usize) {
        let (x, y) = (u as f64, v as f64);
        self.n += 1.0;
        self.sx += x;
        self.sy += y;
        self.sxx += x * x;
        self.syy += y * y;
        self.sxy += x * y;
    }

    /// Centroid and covariance (pixel-quantised: plus the 1/12 px² of a unit square); needs n > 0.
    fn centre_and_cov(&self) -> (Point2<f64>, Matrix2<f64>) {
        let n = self.n;
        let (mx, my) = (self.sx / n, self.sy / n);
        let cxy = self.sxy / n - mx * my;
        (Point2::new(mx, my), Matrix2::new(self.sxx / n - mx * mx + 1.0 / 12.0, cxy, cxy, self.syy / n - my * my + 1.0 / 12.0))
    }
}

/// Whether a region of `area` pixels with covariance `cov` fills the ellipse its moments describe.
fn is_elliptic(area: f64, cov: &Matrix2<f64>) -> bool {
    let eig = cov.symmetric_eigenvalues();
    let (l1, l2) = (eig[0].max(eig[1]), eig[0].min(eig[1]));
    if l2 <= 0.0 {
        return false;
    }
    let (a, b) = (2.0 * l1.sqrt(), 2.0 * l2.sqrt());
    let fill = area / (std::f64::consts::PI * a * b);
    let (lo, hi) = if area < 20.0 { (0.45, 1.8) } else { (0.75, 1.25) };
    (lo..=hi).contains(&fill) && b / a > 0.15
}

/// A hasher for [`merge`]'s integer cell keys (multiply-rotate, as in rustc's FxHash): the keys
/// are not adversarial, so SipHash's cost buys nothing. The buckets' contents and the order they
/// are visited in do not depend on the hasher.
#[derive(Default)]
struct CellHasher(u64);

impl std::hash::Hasher for CellHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(b as u64);
        }
    }
    fn write_u64(&mut self, x: u64) {
        self.0 = (self.0.rotate_left(5) ^ x).wrapping_mul(0x517c_c1b7_2722_0a95);
    }
    fn write_i64(&mut self, x: i64) {
        self.write_u64(x as u64);
    }
}

/// Merges candidates of all thresholds and scales whose centres fall inside each other
/// (bucketed on a grid so noisy images with many small regions stay fast).
fn merge(mut raw: Vec<Blob>) -> Vec<Blob> {
    raw.sort_by(|a, b| b.area.total_cmp(&a.area));
    let cell = raw.iter().map(|b| 0.5 * b.radius()).fold(8.0, f64::max);
    let key = |p: &Point2<f64>| ((p.x / cell).floor() as i64, (p.y / cell).floor() as i64);
    let mut buckets: std::collections::HashMap<(i64, i64), Vec<usize>, std::hash::BuildHasherDefault<CellHasher>> =
        std::collections::HashMap::default();
    let mut groups: Vec<Vec<Blob>> = Vec::new();
    for b in raw {
        let r = b.radius();
        let (kx, ky) = key(&b.centre);
        let mut hit = None;
        let mut inside_bigger = false;
        'search: for dx in -2..=2 {
            for dy in -2..=2 {
                for &g in buckets.get(&(kx + dx, ky + dy)).map(|v| v.as_slice()).unwrap_or(&[]) {
                    let head = &groups[g][0];
                    let dist = (head.centre - b.centre).norm();
                    if dist < 0.6 * head.radius().min(r).max(1.0) && b.area > 0.25 * head.area {
                        hit = Some(g);
                        break 'search;
                    }
                    // A fragment inside a much larger blob (part of a big hole seen at a small scale):
                    // for a large foreshortened hole, inside its ellipse, which reaches further than
                    // its radius along the long axis (small holes keep the radius: their blurred
                    // ellipses take in the next holes' fragments).
                    let large = head.minor_semi_axis() >= LARGE_HOLE_SEMI_AXIS_PX;
                    if b.area <= 0.25 * head.area && (dist < head.radius() || (large && head.ellipse_holds(b.centre))) {
                        inside_bigger = true;
                    }
                }
            }
        }
        match hit {
            Some(g) => groups[g].push(b),
            None if inside_bigger => {}
            None => {
                buckets.entry((kx, ky)).or_default().push(groups.len());
                groups.push(vec![b]);
            }
        }
    }
    groups
        .into_iter()
        .map(|mut g| {
            g.sort_by(|a, b| a.area.total_cmp(&b.area));
            let mid = g.len() / 2;
            let mut best = g[mid].clone();
            best.support = g.len();
            best
        })
        .collect()
}

/// Weak candidates: every local maximum of the hole score at the finest scale (the last of
/// `scores`, whose small window follows the smallest holes) of at
/// least `min_score`, with the pixels reached from it by never-rising scores above half its
/// peak. Unlike thresholded regions these separate two holes blurred into one region, and they
/// find holes too shallow for the thresholds; they are only used to fill holes exactly where a
/// partly ordered grid predicts them (support 0).
pub fn find_peaks(scores: &[Image<f32>], min_score: f32, min_area: f64, max_area: f64) -> Vec<Blob> {
    let Some(finest) = scores.last() else { return Vec::new() };
    let (w, h) = (finest.width as usize, finest.height as usize);
    let z = &finest.data;
    let mut out = Vec::new();
    let mut owner = vec![usize::MAX; w * h];
    for v in 1..h.saturating_sub(1) {
        for u in 1..w.saturating_sub(1) {
            let i = v * w + u;
            let peak = z[i];
            if peak < min_score {
                continue;
            }
            let is_max = [i - w - 1, i - w, i - w + 1, i - 1, i + 1, i + w - 1, i + w, i + w + 1]
                .iter()
                .all(|&j| z[j] < peak || (z[j] == peak && j > i));
            if !is_max {
                continue;
            }
            let id = out.len();
            let mut stack = vec![i];
            owner[i] = id;
            let mut m = Moments::default();
            let mut border = false;
            while let Some(k) = stack.pop() {
                let (ku, kv) = (k % w, k / w);
                m.add(ku, kv);
                if ku == 0 || kv == 0 || ku == w - 1 || kv == h - 1 {
                    border = true;
                    continue;
                }
                for j in [k - 1, k + 1, k - w, k + w] {
                    if owner[j] != id && z[j] >= 0.5 * peak && z[j] <= z[k] {
                        owner[j] = id;
                        stack.push(j);
                    }
                }
            }
            if border || m.n < min_area || m.n > max_area {
                out.push(None);
                continue;
            }
            let (centre, cov) = m.centre_and_cov();
            out.push(Some(Blob { centre, area: m.n, cov, support: 0 }));
        }
    }
    out.into_iter().flatten().collect()
}

/// Replaces every candidate that covers two or more `peaks` (local maxima of the finest scale's
/// score, see [`find_peaks`]) by those peaks: two small holes blurred together at a coarse scale
/// give one region between them, half a lattice step from either hole, while the finest scale
/// still separates them. Only candidates whose minor semi-axis is at most `max_minor_px` (the
/// finest scale's half-window, so that one hole of that width has a single peak there) are
/// split. A peak counts when its centre lies inside the candidate's moment ellipse and at least
/// `min_separation_px` from the candidate's other counted peaks; peaks already within 1 px of a
/// kept candidate are not added twice. Split peaks get support 1.
pub fn split_merged(cands: Vec<Blob>, peaks: &[Blob], max_minor_px: f64, min_separation_px: f64) -> Vec<Blob> {
    let mut out: Vec<Blob> = Vec::with_capacity(cands.len());
    let mut added: Vec<Blob> = Vec::new();
    for c in cands {
        let minor = 2.0 * c.cov.symmetric_eigenvalues().min().max(0.0).sqrt();
        let Some(inv) = (c.cov * 4.0).try_inverse().filter(|_| minor <= max_minor_px) else {
            out.push(c);
            continue;
        };
        let mut inside: Vec<&Blob> = Vec::new();
        for p in peaks {
            let d = p.centre - c.centre;
            if (d.transpose() * inv * d)[0] <= 1.0 && inside.iter().all(|q| (q.centre - p.centre).norm() >= min_separation_px) {
                inside.push(p);
            }
        }
        if inside.len() >= 2 {
            added.extend(inside.into_iter().map(|p| Blob { support: 1, ..p.clone() }));
        } else {
            out.push(c);
        }
    }
    for p in added {
        if out.iter().all(|c| (c.centre - p.centre).norm() > 1.0) {
            out.push(p);
        }
    }
    out
}

/// For small holes the interpolation points lie this fraction of the free gap to the nearest
/// hole beyond the rim.
const SMALL_HOLE_GAP_FRACTION: f64 = 0.4;

/// The boundary (in units of the hole's semi-axes) where the plate under a hole is sampled:
/// the refinement window's `hole_out`, or for small holes (minor semi-axis at most
/// `small_hole_px`, see [`super::DetectConfig::small_hole_px`]) the rim plus a fraction of the
/// free gap to the nearest hole (`2 max_reach_px` away) when that is closer.
fn plate_footprint(hole_out: f64, a_min: f64, a_max: f64, max_reach_px: f64, small_hole_px: f64) -> f64 {
    if a_min > small_hole_px {
        return hole_out;
    }
    let gap = 2.0 * max_reach_px - 2.0 * a_max;
    (1.0 + (SMALL_HOLE_GAP_FRACTION * gap).max(0.5) / a_min).min(hole_out)
}

/// The refined centre of one hole.
#[derive(Debug, Clone, PartialEq)]
pub struct Refined {
    /// Sub-pixel centre (area centroid of the imaged hole), pixels.
    pub centre: Point2<f64>,
    /// Covariance of the hole's weighted pixels (px²).
    pub cov: Matrix2<f64>,
    /// Plate-minus-hole contrast in grey units.
    pub contrast: f64,
}

/// Refines a hole centre: the centroid of the hole's depth below its surroundings (see
/// [`super::normalise::hole_depth`], holes positive), weighted by `depth / contrast` clamped to
/// [0, 1], over the hole's ellipse grown by 1.5 px of blur (and within `max_reach_px` of the
/// centre, half the way to the nearest neighbour), iterated. The depth is zero on the
/// plate and off the plate, so neither vignetting nor the plate's edge pulls the centre. `None`
/// if the hole leaves the image or has no contrast.
pub fn refine_centre(depth: &Image<f32>, start: &Blob, max_reach_px: f64, iterations: usize) -> Option<Refined> {
    refine_centre_on(depth, None, start, max_reach_px, iterations)
}

/// The plate under a hole interpolated along the board's axes (see [`super::plate`]).
#[derive(Debug, Clone, Copy)]
pub struct AlongAxes<'a> {
    /// The 3x3-smoothed image (the one the hole depth is computed on).
    pub smooth: &'a Image<f32>,
    /// Unit image directions of the board's X and Y axes at the hole.
    pub axes: [Vector2<f64>; 2],
    /// Dark holes on a bright plate.
    pub dark: bool,
    /// Holes whose minor semi-axis is at most this (pixels) sample the plate nearer their rim.
    pub small_hole_px: f64,
}

/// [`refine_centre`] with the hole's depth taken, where `plate` is given, below the plate
/// interpolated across the hole along the board's axes (the closing's `depth` where the
/// interpolation leaves the image).
pub fn refine_centre_on(
    depth: &Image<f32>,
    plate: Option<AlongAxes>,
    start: &Blob,
    max_reach_px: f64,
    iterations: usize,
) -> Option<Refined> {
    refine_centre_between(depth, plate, start, max_reach_px, &[], iterations)
}

/// [`refine_centre_on`] with the window bounded by the neighbouring holes' centres `neighbours`
/// (pixels) instead of a circle of `max_reach_px` when they are given: a pixel counts when it is
/// nearer the hole's current centre than any neighbour's and than that neighbour's mirror image
/// through the centre (the hole's Voronoi cell made point-symmetric, so a hole on the board's
/// edge is bounded on its outer side as on its inner one, and the window stays centred on the
/// estimate). On a foreshortened board the nearest neighbour lies along the ellipse's minor axis;
/// a circle of half that distance cuts the hole's ends off along its major axis, where the
/// centroid then follows the noise inside the hole. `max_reach_px` still sets the plate's
/// footprint for small holes.
pub fn refine_centre_between(
    depth: &Image<f32>,
    plate: Option<AlongAxes>,
    start: &Blob,
    max_reach_px: f64,
    neighbours: &[Point2<f64>],
    iterations: usize,
) -> Option<Refined> {
    let (w, h) = (depth.width as i64, depth.height as i64);
    let mut c = start.centre.coords;
    let mut cov = start.cov;
    let mut contrast = 0.0;
    for _ in 0..iterations.max(1) {
        let (inv, a_max, a_min) = moment_ellipse(&cov)?;
        let hole_out = 1.1 + 1.5 / a_min;
        let reach = if neighbours.is_empty() { (hole_out * a_max).min(max_reach_px) } else { hole_out * a_max };
        // The hole itself must be inside the image (its ellipse's extent along each image axis, plus
        // a pixel); its blur tail may be clipped.
        let shape = cov * 4.0;
        let (edge_x, edge_y) = (shape[(0, 0)].max(0.0).sqrt() + 1.0, shape[(1, 1)].max(0.0).sqrt() + 1.0);
        if c.x - edge_x < 0.0 || c.y - edge_y < 0.0 || c.x + edge_x > (w - 1) as f64 || c.y + edge_y > (h - 1) as f64 {
            return None;
        }
        let r = reach.ceil() as i64 + 1;
        let (cu, cv) = (c.x.round() as i64, c.y.round() as i64);
        let mut pix = Vec::new();
        for v in (cv - r).max(0)..=(cv + r).min(h - 1) {
            for u in (cu - r).max(0)..=(cu + r).min(w - 1) {
                let d = Vector2::new(u as f64, v as f64) - c;
                let rho = (d.transpose() * inv * d)[0].sqrt();
                let inside = if neighbours.is_empty() {
                    d.norm() <= max_reach_px
                } else {
                    neighbours.iter().all(|q| {
                        let n = q.coords - c;
                        d.dot(&n).abs() <= 0.5 * n.norm_squared()
                    })
                };
                if rho <= hole_out && inside {
                    let closing = depth.data[(v * w + u) as usize] as f64;
                    let x = match plate {
                        None => closing,
                        Some(pl) => {
                            let rho = plate_footprint(hole_out, a_min, a_max, max_reach_px, pl.small_hole_px);
                            let f = super::plate::Footprint { centre: c, inv_shape: inv, rho, axes: pl.axes };
                            let here = pl.smooth.data[(v * w + u) as usize] as f64;
                            let pt = Point2::new(u as f64, v as f64);
                            match super::plate::plate_under(pl.smooth, &f, pt, pl.dark) {
                                Some(level) => (if pl.dark { level - here } else { here - level }).max(0.0),
                                None => closing,
                            }
                        }
                    };
                    pix.push((d, rho, x));
                }
            }
        }
        let core = pix.iter().filter(|p| p.1 <= 1.0 || p.0.norm() <= 1.0).map(|p| p.2).fold(f64::NEG_INFINITY, f64::max);
        contrast = core;
        if !(contrast.is_finite() && contrast > 0.0) {
            return None;
        }
        let (mut sw, mut s) = (0.0, Vector2::zeros());
        let mut sc = Matrix2::zeros();
        for (d, _, x) in &pix {
            let wgt = (x / contrast).clamp(0.0, 1.0);
            sw += wgt;
            s += wgt * d;
            sc += wgt * d * d.transpose();
        }
        if sw <= 0.5 {
            return None;
        }
        let mean = s / sw;
        let new_cov = sc / sw - mean * mean.transpose() + Matrix2::identity() / 12.0;
        c += mean;
        if new_cov.determinant() > 0.0 {
            cov = new_cov;
        }
    }
    Some(Refined { centre: Point2::from(c), cov, contrast })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detect::normalise::hole_scores;

    /// A disc of radius `r` at `c`, anti-aliased by 8x8 supersampling, on a sloped background.
    fn disc(w: u32, h: u32, c: (f64, f64), r: f64) -> Image<f32> {
        let mut img = Image::filled(w, h, 0.0f32);
        for v in 0..h as usize {
            for u in 0..w as usize {
                let mut cover = 0.0;
                for sy in 0..8 {
                    for sx in 0..8 {
                        let x = u as f64 - 0.5 + (sx as f64 + 0.5) / 8.0;
                        let y = v as f64 - 0.5 + (sy as f64 + 0.5) / 8.0;
                        if (x - c.0).powi(2) + (y - c.1).powi(2) < r * r {
                            cover += 1.0 / 64.0;
                        }
                    }
                }
                let bg = 150.0 + 1.5 * u as f64; // vignetting-like slope
                img.data[v * w as usize + u] = (bg * (1.0 - 0.7 * cover)) as f32;
            }
        }
        img
    }

    #[test]
    fn a_blob_of_two_small_holes_is_split_into_their_peaks() {
        let b = |x: f64, y: f64, sxx: f64, syy: f64| Blob {
            centre: Point2::new(x, y),
            area: 10.0,
            cov: Matrix2::new(sxx, 0.0, 0.0, syy),
            support: 3,
        };
        // Two holes 4 px apart seen as one elongated blob, and a lone hole with one peak.
        let merged = b(10.0, 10.0, 5.0, 0.8);
        let lone = b(30.0, 10.0, 0.8, 0.8);
        let peaks = vec![b(8.0, 10.0, 0.7, 0.7), b(12.0, 10.1, 0.7, 0.7), b(30.2, 10.0, 0.7, 0.7), b(30.0, 11.0, 0.5, 0.5)];
        let out = split_merged(vec![merged.clone(), lone.clone()], &peaks, 3.0, 2.0);
        assert_eq!(out.len(), 3, "{out:?}");
        assert_eq!(out[0], lone, "a hole with peaks closer than the separation stays");
        assert!(out[1..].iter().all(|p| p.support == 1 && (p.centre.y - 10.0).abs() < 0.2));
        // A blob wider than the finest scale's half-window is one big hole: never split.
        let wide = b(10.0, 10.0, 5.0, 4.0);
        assert_eq!(split_merged(vec![wide.clone()], &peaks, 3.0, 2.0), vec![wide]);
    }

    /// A grey image (200) of dark ellipses (down to 20) with semi-axes 8 px along x and 3 px along
    /// y at `centres`, 8x8 supersampled, plus a deterministic grey noise of +-`noise`.
    fn flat_ellipses(w: usize, h: usize, centres: &[(f64, f64)], noise: f64) -> Image<f32> {
        let mut img = Image::filled(w as u32, h as u32, 0.0f32);
        for v in 0..h {
            for u in 0..w {
                let mut cover = 0.0;
                for sy in 0..8 {
                    for sx in 0..8 {
                        let x = u as f64 - 0.5 + (sx as f64 + 0.5) / 8.0;
                        let y = v as f64 - 0.5 + (sy as f64 + 0.5) / 8.0;
                        if centres.iter().any(|c| ((x - c.0) / 8.0).powi(2) + ((y - c.1) / 3.0).powi(2) < 1.0) {
                            cover += 1.0 / 64.0;
                        }
                    }
                }
                let grain = (((u * 7919 + v * 104_729) % 61) as f64 / 30.0 - 1.0) * noise;
                img.data[v * w + u] = (200.0 - 180.0 * cover + grain) as f32;
            }
        }
        img
    }

    #[test]
    fn a_foreshortened_hole_is_refined_over_its_cell_between_the_neighbours() {
        // Dark ellipses (semi-axes 8 px along x, 3 px along y) stacked 9 px apart along y, as on a
        // board seen at a steep angle, with deterministic +-3 grey noise; the middle one is refined.
        let centres = [(23.3, 14.6), (23.3, 23.6), (23.3, 32.6)];
        let img = flat_ellipses(48, 48, &centres, 3.0);
        let depth = crate::detect::normalise::hole_depth(&img, 12, true);
        let truth = Point2::new(centres[1].0, centres[1].1);
        let start = Blob { centre: Point2::new(23.9, 23.8), area: 75.0, cov: Matrix2::new(16.0, 0.0, 0.0, 2.25), support: 3 };
        let others = [Point2::new(centres[0].0, centres[0].1), Point2::new(centres[2].0, centres[2].1)];
        let between = refine_centre_between(&depth, None, &start, 4.5, &others, 4).expect("refines");
        let err = (between.centre - truth).norm();
        assert!(err < 0.05, "centre error {err} px over the cell between the neighbours");
        // The circle of half the nearest distance (4.5 px) leaves the hole's ends out: its x stays near the start.
        let circle = refine_centre_on(&depth, None, &start, 4.5, 4).expect("refines");
        assert!((circle.centre.x - truth.x).abs() > 2.0 * err, "circle {} vs cell {}", circle.centre, between.centre);
    }

    #[test]
    fn a_flat_hole_near_the_bottom_border_is_refined_while_inside_the_image() {
        // A dark ellipse (semi-axes 8 px along x, 3 px along y) whose centre is 5.6 px above the
        // last row: inside the image, though its major semi-axis is longer than that.
        let ellipse = |cy: f64| flat_ellipses(48, 30, &[(23.3, cy)], 0.0);
        let start = |cy: f64| Blob { centre: Point2::new(23.0, cy), area: 75.0, cov: Matrix2::new(16.0, 0.0, 0.0, 2.25), support: 3 };
        let depth = crate::detect::normalise::hole_depth(&ellipse(23.4), 12, true);
        let r = refine_centre_between(&depth, None, &start(23.4), 12.0, &[], 4).expect("a hole inside the image is refined");
        assert!((r.centre - Point2::new(23.3, 23.4)).norm() < 0.1, "{}", r.centre);
        // Cut by the border (centre 1.6 px above the last row): refused.
        let depth = crate::detect::normalise::hole_depth(&ellipse(27.4), 12, true);
        assert!(refine_centre_between(&depth, None, &start(27.4), 12.0, &[], 4).is_none());
    }

    #[test]
    fn a_fragment_at_a_large_foreshortened_holes_end_is_part_of_it() {
        // A hole with semi-axes 4.5 px (x) and 8.6 px (y) and a 16 px² fragment 7.9 px along its long
        // axis, past its equal-area radius (6.2 px) but inside its ellipse: one candidate, the hole.
        let hole = Blob {
            centre: Point2::new(180.4, 130.3),
            area: 122.0,
            cov: Matrix2::new(4.5f64.powi(2) / 4.0, 0.0, 0.0, 8.6f64.powi(2) / 4.0),
            support: 1,
        };
        let tip = Blob {
            centre: Point2::new(180.4, 122.4),
            area: 16.0,
            cov: Matrix2::identity() * (16.0 / std::f64::consts::PI / 4.0),
            support: 1,
        };
        assert!(tip.centre.y < hole.centre.y - hole.radius());
        let out = merge(vec![hole.clone(), tip.clone()]);
        assert_eq!(out.len(), 1);
        assert_eq!(out[0].centre, hole.centre);
        // Small holes (a minor semi-axis under 4 px) keep the radius test: the fragment stays its own candidate.
        let small = Blob { cov: hole.cov / 4.0, area: hole.area / 4.0, ..hole.clone() };
        let near = Blob { centre: Point2::new(180.4, 126.35), area: 3.0, ..tip };
        assert!(near.centre.y < small.centre.y - small.radius() && small.ellipse_holds(near.centre));
        assert_eq!(merge(vec![small, near]).len(), 2);
    }

    #[test]
    fn small_disc_centre_is_sub_pixel() {
        let c = (20.37, 17.81);
        let img = disc(40, 36, c, 2.6);
        let limits = BlobLimits { min_area: 3.0, max_area: 400.0, thresholds: vec![0.35, 0.5, 0.65] };
        let blobs = find_blobs(&hole_scores(&img, &[6, 4], true), &limits);
        assert_eq!(blobs.len(), 1, "{blobs:?}");
        assert!(find_blobs(&hole_scores(&img, &[6, 4], false), &limits).iter().all(|b| (b.centre - blobs[0].centre).norm() > 2.0));
        let depth = crate::detect::normalise::hole_depth(&img, 6, true);
        let r = refine_centre(&depth, &blobs[0], 8.0, 4).expect("refines");
        let err = (r.centre - Point2::new(c.0, c.1)).norm();
        assert!(err < 0.05, "centre error {err} px");
    }
}
