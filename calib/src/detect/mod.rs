//! Circle-grid detection: local normalisation, polarity-aware blob candidates, robust grid
//! ordering and sub-pixel hole centres.
//!
//! [`detect_board`] runs the stages for one image and either returns the hole centres in
//! OpenCV's object-point order or says why the view is rejected. Both polarities are tried, so
//! the same code serves RGB and UV (dark holes on white paper) and thermal (cold holes in a
//! heated plate, or the reverse with a cold plate).

pub mod blobs;
pub mod complete;
pub mod edge_fit;
pub mod ellipse;
pub mod grid;
pub mod model_fit;
pub mod normalise;
pub mod plate;
pub mod runs;
pub mod upsample;
pub mod verify;

use nalgebra::{Matrix2, Point2};
use sensors::{Board, Image};
use serde::{Deserialize, Serialize};

pub use blobs::Polarity;

/// Two score peaks inside one candidate closer than this (pixels) are one hole's noise, not two holes.
const SPLIT_MIN_SEPARATION_PX: f64 = 2.0;

/// A candidate this many times smaller than its neighbours' median area is only part of its hole.
const SMALL_CANDIDATE_FACTOR: f64 = 2.0;

/// A hole that took its neighbour's shape is refined this many times [`DetectConfig::refine_iterations`].
const GROWN_ITERATIONS_FACTOR: usize = 3;

/// Holes within this multiple of the nearest one's distance bound a hole's refinement window.
const NEIGHBOUR_REACH: f64 = 2.5;

/// An edge-fitted centre further than this (pixels) from the hole-depth centroid is not used.
const EDGE_FIT_MAX_SHIFT_PX: f64 = 1.0;

/// Farthest the blurred-ellipse model fit may move a small hole's centre, pixels.
const MODEL_FIT_MAX_SHIFT_PX: f64 = 1.0;

/// Settings of the detector.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default)]
pub struct DetectConfig {
    /// Smallest hole area in pixels (default 3: a 160x120 thermal camera's holes are a few pixels wide).
    pub min_area_px: f64,
    /// Hole-score thresholds (1 = a hole's full depth; default [0.35, 0.5, 0.65]).
    pub thresholds: Vec<f32>,
    /// Iterations of the weighted-centroid refinement (default 4).
    pub refine_iterations: usize,
    /// Smallest peak hole score of a weak candidate (a local maximum of the score, see
    /// [`blobs::find_peaks`]), used only to fill holes of a partly ordered grid exactly where its
    /// neighbours predict them (default 0.2; 0 turns weak candidates off).
    pub weak_min_score: f32,
    /// Smallest weak candidate's area in pixels (default 2).
    pub weak_min_area_px: f64,
    /// Smallest peak hole score at the finest scale that splits a candidate covering two such
    /// peaks into them (two small holes blurred together at a coarse scale, see
    /// [`blobs::split_merged`]) (default 0.5; 0 turns splitting off).
    pub split_min_score: f32,
    /// Whether a hole's depth is taken below the plate interpolated across it along the board's
    /// axes (true, the default; see [`plate`]) rather than below the grey closing, which makes
    /// holes next to the plate's blurred edge look shallower on the edge's side.
    pub plate_along_axes: bool,
    /// Holes whose contrast is below this multiple of the image's pixel noise get their centre
    /// from an ellipse fitted to the rim's gradients ([`edge_fit`]) instead of the hole-depth
    /// centroid (which stays the start and the fallback): at a low signal-to-noise ratio the
    /// noise of the pixels inside the hole moves the centroid, the rim fit does not use them
    /// (default 20; measured on the simulator's views: ~12 for the UV camera, ~80-120 for RGB
    /// and thermal; 0 turns the fit off).
    pub edge_fit_max_snr: f64,
    /// Where the rim's ellipse fit applies ([`Self::edge_fit_max_snr`]), the weight of its centre
    /// against the hole-depth centroid's (default 0.5: the two estimators' errors are partly
    /// independent, so their mean is closer to the truth than either; measured on six simulated
    /// sets with `examples/detect_vs_truth.rs`, UV centre error 0.073 -> 0.065 px per axis, see
    /// docs/calibration.md; 1 takes the fit alone, as before).
    pub edge_fit_weight: f64,
    /// Whether a hole whose ellipse reaches beyond half the distance to its nearest neighbour is
    /// refined over its cell between the neighbouring holes (true, the default) rather than over
    /// a circle of that radius, which on a foreshortened board cuts the hole's ends off (see
    /// [`blobs::refine_centre_between`]). Measured with `examples/detect_vs_truth.rs`: RGB centre
    /// error 0.024 -> 0.017 px, thermal 0.100 -> 0.096 px, UV unchanged (docs/calibration.md).
    pub window_between_neighbours: bool,
    /// Whether a small image where the board is not found is searched again upsampled (see
    /// [`upsample`]; default true).
    pub upsample_small: bool,
    /// Holes whose minor semi-axis is at most this (pixels) are "small": their blurred dips
    /// reach their neighbours' and the plate edge's, so the plate under them is interpolated from
    /// nearer their rim (0.4 of the free gap to the nearest hole). Default 2; the calibration
    /// uses [`crate::CalibConfig::thermal_small_hole_px`] for the thermal camera.
    pub small_hole_px: f64,
    /// Which small holes (minor semi-axis under [`blobs::LARGE_HOLE_SEMI_AXIS_PX`]) get their
    /// centre from a blurred-ellipse model fitted to their pixels, with the neighbouring holes
    /// and, on the board's outline, the plate's edges ([`model_fit`]), where the fit converges
    /// and moves the centre by under a pixel; the hole-depth centroid is the start and the
    /// fallback. Default `off`; the calibration uses [`crate::CalibConfig::thermal_hole_model_fit`]
    /// for the thermal camera.
    pub hole_model_fit: HoleModelFit,
}

/// Which holes [`DetectConfig::hole_model_fit`] applies to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HoleModelFit {
    /// None: every centre is the hole-depth centroid.
    Off,
    /// The board's four corner holes, when small.
    CornerHoles,
    /// The holes on the board's outline (first and last row, first and last in each row), when small.
    EdgeHoles,
    /// Every small hole.
    SmallHoles,
}

impl Default for DetectConfig {
    fn default() -> Self {
        DetectConfig {
            min_area_px: 3.0,
            thresholds: vec![0.35, 0.5, 0.65],
            refine_iterations: 4,
            weak_min_score: 0.2,
            weak_min_area_px: 2.0,
            split_min_score: 0.5,
            plate_along_axes: true,
            edge_fit_max_snr: 20.0,
            edge_fit_weight: 0.5,
            window_between_neighbours: true,
            upsample_small: true,
            small_hole_px: 2.0,
            hole_model_fit: HoleModelFit::Off,
        }
    }
}

/// A detected board: hole centres in OpenCV's object-point order.
#[derive(Debug, Clone, PartialEq)]
pub struct Detection {
    /// Sub-pixel hole centres (area centroids of the imaged holes), pixels.
    pub centres: Vec<Point2<f64>>,
    /// Each hole's pixel covariance (px²), i.e. its imaged ellipse.
    pub shapes: Vec<Matrix2<f64>>,
    /// The polarity the board was found with.
    pub polarity: Polarity,
}

/// Finds the board in a grey image (any scale: 8-bit, 16-bit counts, kelvin). `Err` holds the
/// rejection reason in words.
/// A small image (larger side at most [`upsample::MAX_SIDE_PX`]) where no stage finds the board
/// gets a second look at [`upsample::FACTOR`] times the resolution ([`upsample`]); its detection passes the same
/// checks there and is mapped back, else the native rejection reason is kept.
pub fn detect_board(img: &Image<f32>, board: &Board, config: &DetectConfig) -> Result<Detection, String> {
    if img.width < 8 || img.height < 8 {
        return Err(format!("image {}x{} is too small", img.width, img.height));
    }
    let native = detect_native(img, board, config);
    match native {
        Err(reason) if config.upsample_small && img.width.max(img.height) <= upsample::MAX_SIDE_PX => {
            let k = upsample::FACTOR;
            // Pixel sizes of the settings scale with the image (the minimum areas stay: they bound noise, not holes).
            let scaled = DetectConfig { small_hole_px: config.small_hole_px * k as f64, ..config.clone() };
            detect_native(&upsample::upsample(img, k), board, &scaled).map(|d| upsample::to_original(d, k)).map_err(|_| reason)
        }
        other => other,
    }
}

/// [`detect_board`] at the image's own resolution.
fn detect_native(img: &Image<f32>, board: &Board, config: &DetectConfig) -> Result<Detection, String> {
    let windows = normalise::default_half_windows(img.width, img.height);
    let limits = blobs::BlobLimits {
        min_area: config.min_area_px,
        max_area: (img.width as f64 * img.height as f64) / board.len() as f64,
        thresholds: config.thresholds.clone(),
    };
    let mut reasons = Vec::new();
    for polarity in Polarity::BOTH {
        let scores = normalise::hole_scores(img, &windows, polarity == Polarity::DarkOnBright);
        // Stages, each tried only when the ones before fail: the strong candidates alone; with the
        // weak ones that may fill predicted holes; with blobs of two holes split into them.
        let plain = blobs::find_blobs(&scores, &limits);
        let mut weak_peaks = None;
        for stage in 0..3 {
            let cands = match stage {
                0 | 1 => plain.clone(),
                _ if config.split_min_score > 0.0 => {
                    let split = split_candidates(plain.clone(), &scores, &windows, &limits, config);
                    if split == plain {
                        break;
                    }
                    split
                }
                _ => break,
            };
            let mut weak = Vec::new();
            if stage > 0 {
                if config.weak_min_score <= 0.0 && stage == 1 {
                    continue;
                }
                if config.weak_min_score > 0.0 {
                    weak = weak_peaks
                        .get_or_insert_with(|| blobs::find_peaks(&scores, config.weak_min_score, config.weak_min_area_px, limits.max_area))
                        .clone();
                    weak.retain(|w| cands.iter().all(|c| (c.centre - w.centre).norm() > 1.0));
                }
            }
            // With weak candidates, a grid one hole short may also search the image where it predicts that hole.
            let rescue = |p: Point2<f64>, step: f64, area: f64| rescue_hole(img, polarity, &cands, p, step, area, config);
            let no_rescue = |_: Point2<f64>, _: f64, _: f64| None;
            let rescue: &grid::Rescue = if stage > 0 { &rescue } else { &no_rescue };
            match grid::order_grid_rescued(&cands, &weak, board, img.width, img.height, rescue) {
                Ok((order, rescued)) => {
                    let (n_c, n_w) = (cands.len(), weak.len());
                    let ordered: Vec<&blobs::Blob> = order
                        .iter()
                        .map(|&k| {
                            if k < n_c {
                                &cands[k]
                            } else if k < n_c + n_w {
                                &weak[k - n_c]
                            } else {
                                &rescued[k - n_c - n_w]
                            }
                        })
                        .collect();
                    let detection = refine_all(img, board, polarity, &ordered, config)
                        .and_then(|d| check_consistency(d, board))
                        .and_then(|d| verify::check_plate_between(img, &d.centres, board, polarity).map(|_| d));
                    match detection {
                        Ok(d) => return Ok(d),
                        // A later stage or the other polarity may still find the board.
                        Err(e) => reasons.push((usize::MAX, e)),
                    }
                }
                Err(f) => {
                    let found = match f {
                        grid::GridFailure::TooFewCandidates { .. } => 0,
                        grid::GridFailure::PartlyOutside { found } | grid::GridFailure::Incomplete { found } => found,
                        grid::GridFailure::Ambiguous { .. } | grid::GridFailure::Inconsistent { .. } => usize::MAX,
                    };
                    reasons.push((found, f.describe(board.len())));
                }
            }
        }
    }
    // Report the more informative failure (a whole grid rejected, else the larger partial grid).
    reasons.sort_by_key(|(found, _)| std::cmp::Reverse(*found));
    Err(reasons.into_iter().next().map(|(_, r)| r).unwrap_or_else(|| "no board found".into()))
}

/// Strong hole candidates `cands` of one polarity's hole scores (one image per half-window of
/// `windows`) with the blobs that cover two finest-scale score peaks split into them.
pub fn split_candidates(
    cands: Vec<blobs::Blob>,
    scores: &[Image<f32>],
    windows: &[usize],
    limits: &blobs::BlobLimits,
    config: &DetectConfig,
) -> Vec<blobs::Blob> {
    let peaks = blobs::find_peaks(scores, config.split_min_score, limits.min_area, limits.max_area);
    let finest = windows.last().copied().unwrap_or(3) as f64;
    blobs::split_merged(cands, &peaks, finest, SPLIT_MIN_SEPARATION_PX)
}

/// A rescued hole's depth must be at least this fraction of the median depth at the strong candidates.
const RESCUE_MIN_CONTRAST: f64 = 0.1;

/// Searches the image for the one hole a partly ordered grid misses, at its predicted position
/// `p` (local spacing `step`, neighbours' median area `area`, pixels): the refined centroid of the
/// hole depth there, if it stays within [`complete::COMPLETE_TOLERANCE`] of the spacing from the
/// prediction and the hole is at least [`RESCUE_MIN_CONTRAST`] as deep as the typical candidate.
/// A corner hole cut by the plate's blurred edge shows a dip of ~15 % and no candidate.
fn rescue_hole(
    img: &Image<f32>,
    polarity: Polarity,
    cands: &[blobs::Blob],
    p: Point2<f64>,
    step: f64,
    area: f64,
    config: &DetectConfig,
) -> Option<blobs::Blob> {
    let r = (area / std::f64::consts::PI).sqrt().max(0.5);
    let depth = normalise::hole_depth_padded(img, (1.5 * r + 3.0).ceil() as usize, polarity == Polarity::DarkOnBright);
    let mut typical: Vec<f64> = cands.iter().filter_map(|c| plate::sample(&depth, c.centre)).collect();
    typical.sort_by(f64::total_cmp);
    let typical = typical.get(typical.len() / 2).copied()?;
    let start = blobs::Blob { centre: p, area, cov: Matrix2::identity() * (r * r / 4.0), support: 0 };
    let found = blobs::refine_centre(&depth, &start, 0.5 * step, config.refine_iterations)?;
    let ok = (found.centre - p).norm() <= complete::COMPLETE_TOLERANCE * step && found.contrast >= RESCUE_MIN_CONTRAST * typical;
    ok.then_some(blobs::Blob { centre: found.centre, area, cov: found.cov, support: 0 })
}

/// Accepts a refined detection only when every hole centre lies where the local homography of
/// its neighbours puts it (within [`complete::CONSISTENCY_TOLERANCE`] of the local spacing).
fn check_consistency(d: Detection, board: &Board) -> Result<Detection, String> {
    let target = grid::board_lattice(board);
    let pts: Vec<blobs::Blob> =
        d.centres.iter().map(|&c| blobs::Blob { centre: c, area: 1.0, cov: Matrix2::identity(), support: 0 }).collect();
    let refs: Vec<&blobs::Blob> = pts.iter().collect();
    let cells = target.iter().copied().zip(0..pts.len()).collect();
    match complete::worst_inconsistency(&cells, &refs, &target, complete::CONSISTENCY_TOLERANCE) {
        None => Ok(d),
        Some((hole, offset_px, step_px)) => Err(grid::GridFailure::Inconsistent { hole, offset_px, step_px }.describe(board.len())),
    }
}

/// A copy of each ordered hole whose area is far above its nearest ordered neighbours' (a small
/// hole's candidate that took its size from a coarse scale's halo) with its shape scaled down to
/// theirs, so the refinement window does not reach into the plate around it; and of each whose
/// area is far below theirs (a corner hole whose candidate covers only the part away from the
/// plate's corner) with the median neighbour's shape, so the window covers the whole hole, among
/// large holes only ([`blobs::LARGE_HOLE_SEMI_AXIS_PX`]; a few pixels wide, a candidate's size is
/// noise and blur, and a neighbour's larger window takes in the plate's and the next holes' dips:
/// with the rule ungated, thermal centre error over all detected views rose on seeds 5 and 6 of
/// the six simulated sets, 0.051 -> 0.053 and 0.048 -> 0.056 px).
/// The second vector marks the holes that took a neighbour's shape.
fn with_neighbour_shapes(ordered: &[&blobs::Blob]) -> (Vec<blobs::Blob>, Vec<bool>) {
    ordered
        .iter()
        .map(|b| {
            let mut out = (*b).clone();
            let mut grown = false;
            if let Some(m) = median_neighbour(ordered, b) {
                if b.area > 2.5 * m.area {
                    out.cov *= m.area / b.area;
                    out.area = m.area;
                } else if b.area * SMALL_CANDIDATE_FACTOR < m.area && m.minor_semi_axis() >= blobs::LARGE_HOLE_SEMI_AXIS_PX {
                    out.cov = m.cov;
                    out.area = m.area;
                    grown = true;
                }
            }
            (out, grown)
        })
        .unzip()
}

/// How far (pixels) refinement may move a candidate `b` that kept its own shape before it counts
/// as "not a clean hole": half its hole's radius and a pixel, the hole's radius being the
/// candidate's own or, for a candidate under half the area of its median neighbour `median`
/// (only part of its hole, at any size: in a steep upsampled thermal view a hole's candidate can
/// cover a tenth of it and lie 2 px off its centre), the neighbour's. (A candidate that took its
/// neighbour's shape, `with_neighbour_shapes`, may move up to its major semi-axis and a pixel.)
fn refine_move_limit(b: &blobs::Blob, median: Option<&blobs::Blob>) -> f64 {
    let hole_radius = median.filter(|m| b.area * SMALL_CANDIDATE_FACTOR < m.area).map_or(b.radius(), |m| m.radius());
    0.5 * hole_radius.max(1.0) + 1.0
}

/// Of the 4 ordered holes nearest to `b`, the one of median area.
fn median_neighbour<'a>(ordered: &[&'a blobs::Blob], b: &blobs::Blob) -> Option<&'a blobs::Blob> {
    let mut near: Vec<(f64, &blobs::Blob)> =
        ordered.iter().filter(|o| !std::ptr::eq(**o, b)).map(|o| ((o.centre - b.centre).norm(), *o)).collect();
    near.sort_by(|x, y| x.0.total_cmp(&y.0));
    let mut by_area: Vec<&blobs::Blob> = near.iter().take(4).map(|x| x.1).collect();
    by_area.sort_by(|x, y| x.area.total_cmp(&y.area));
    by_area.get(by_area.len() / 2).copied()
}

/// Sub-pixel centres of ordered holes, on the hole-depth image at a square just larger than the holes.
fn refine_all(
    img: &Image<f32>,
    board: &Board,
    polarity: Polarity,
    ordered: &[&blobs::Blob],
    config: &DetectConfig,
) -> Result<Detection, String> {
    let (shaped, grown) = with_neighbour_shapes(ordered);
    let ordered: Vec<&blobs::Blob> = shaped.iter().collect();
    let mut radii: Vec<f64> = ordered.iter().map(|b| 2.0 * b.cov.symmetric_eigenvalues().max().max(0.0).sqrt()).collect();
    radii.sort_by(f64::total_cmp);
    let r_big = radii.last().copied().unwrap_or(2.0);
    let dark = polarity == Polarity::DarkOnBright;
    let depth = normalise::hole_depth_padded(img, (1.5 * r_big + 3.0).ceil() as usize, dark);
    let smooth = normalise::box3(img);
    let noise = normalise::pixel_noise(img, &smooth);
    let axes = plate::board_axes_at(board, &ordered.iter().map(|b| b.centre).collect::<Vec<_>>());
    let mut centres = Vec::with_capacity(ordered.len());
    let mut shapes = Vec::with_capacity(ordered.len());
    for (k, b) in ordered.iter().enumerate() {
        let nearest =
            ordered.iter().enumerate().filter(|&(j, _)| j != k).map(|(_, o)| (o.centre - b.centre).norm()).fold(f64::INFINITY, f64::min);
        let along = axes.get(k).copied().flatten().filter(|_| config.plate_along_axes).map(|axes| blobs::AlongAxes {
            smooth: &smooth,
            axes,
            dark,
            small_hole_px: config.small_hole_px,
        });
        // Only where the circle of half the nearest distance cuts the hole's own ellipse (elsewhere it is kept).
        let a_max = 2.0 * b.cov.symmetric_eigenvalues().max().max(0.0).sqrt();
        let neighbours: Vec<Point2<f64>> = if config.window_between_neighbours && 0.5 * nearest < a_max {
            ordered
                .iter()
                .enumerate()
                .filter(|&(j, o)| j != k && (o.centre - b.centre).norm() <= NEIGHBOUR_REACH * nearest)
                .map(|(_, o)| o.centre)
                .collect()
        } else {
            Vec::new()
        };
        // A grown window starts off the hole's centre: it needs more steps to get there.
        let iterations = if grown[k] { GROWN_ITERATIONS_FACTOR * config.refine_iterations } else { config.refine_iterations };
        let r = blobs::refine_centre_between(&depth, along, b, 0.5 * nearest, &neighbours, iterations).ok_or_else(|| {
            format!(
                "hole {k} at ({:.1}, {:.1}) px (area {:.0} px) is too close to the image border or has no contrast",
                b.centre.x, b.centre.y, b.area
            )
        })?;
        let max_move = if grown[k] { a_max + 1.0 } else { refine_move_limit(b, median_neighbour(&ordered, b)) };
        if (r.centre - b.centre).norm() > max_move {
            return Err(format!(
                "hole {k} at ({:.1}, {:.1}) px moved {:.1} px while refining: not a clean hole",
                b.centre.x,
                b.centre.y,
                (r.centre - b.centre).norm()
            ));
        }
        let mut centre = r.centre;
        if r.contrast < config.edge_fit_max_snr * noise {
            if let Some(c) = edge_fit::ellipse_centre(img, r.centre, &r.cov, 0.5 * nearest, &neighbours, EDGE_FIT_MAX_SHIFT_PX) {
                let w = config.edge_fit_weight.clamp(0.0, 1.0);
                centre = Point2::from(c.coords * w + r.centre.coords * (1.0 - w));
            }
        }
        centres.push(centre);
        shapes.push(r.cov);
    }
    model_fit_small_holes(img, board, dark, config.hole_model_fit, &mut centres, &shapes);
    Ok(Detection { centres, shapes, polarity })
}

/// Replaces the centres of the small holes [`DetectConfig::hole_model_fit`] selects by the
/// blurred-ellipse model's ([`model_fit`]), the other holes' dips in the window modelled at
/// their refined centres and shapes, where the fit is accepted.
fn model_fit_small_holes(
    img: &Image<f32>,
    board: &Board,
    dark: bool,
    which: HoleModelFit,
    centres: &mut [Point2<f64>],
    shapes: &[Matrix2<f64>],
) {
    let [per_row, rows] = [board.pattern_size[0] as usize, board.pattern_size[1] as usize];
    let corners = [0, per_row - 1, per_row * (rows - 1), per_row * rows - 1];
    let refined: Vec<(Point2<f64>, Matrix2<f64>)> = centres.iter().copied().zip(shapes.iter().copied()).collect();
    for (k, cov) in shapes.iter().enumerate() {
        let chosen = match which {
            HoleModelFit::Off => false,
            HoleModelFit::CornerHoles => corners.contains(&k),
            HoleModelFit::EdgeHoles => k % per_row == 0 || k % per_row + 1 == per_row || k < per_row || k >= per_row * (rows - 1),
            HoleModelFit::SmallHoles => true,
        };
        if !chosen || 2.0 * cov.symmetric_eigenvalues().min().max(0.0).sqrt() >= blobs::LARGE_HOLE_SEMI_AXIS_PX {
            continue;
        }
        let others: Vec<(Point2<f64>, Matrix2<f64>)> = refined.iter().enumerate().filter(|&(j, _)| j != k).map(|(_, o)| *o).collect();
        let edges = plate_edges_at(board, &refined, k);
        if let Some(c) = model_fit::hole_centre(img, refined[k].0, cov, &others, &edges, dark, MODEL_FIT_MAX_SHIFT_PX) {
            centres[k] = c;
        }
    }
}

/// The plate's two edges nearest corner hole `k` (OpenCV order; `refined` the holes' centres and
/// shapes, pixels): each edge's outward unit normal in the image and its distance from the hole
/// (pixels), starting from a margin of one hole spacing beyond the outermost holes (the fit
/// frees it). Empty when the board's axes cannot be formed there.
fn plate_edges_at(board: &Board, refined: &[(Point2<f64>, Matrix2<f64>)], k: usize) -> Vec<(nalgebra::Vector2<f64>, f64)> {
    let centres: Vec<Point2<f64>> = refined.iter().map(|r| r.0).collect();
    let Some([x_dir, y_dir]) = plate::board_axes_at(board, &centres).get(k).copied().flatten() else {
        return Vec::new();
    };
    let [per_row, rows] = [board.pattern_size[0] as usize, board.pattern_size[1] as usize];
    let (i, j) = (k / per_row, k % per_row);
    let asym = board.pattern == sensors::Pattern::AsymmetricCircles;
    let (dx, dy) = if asym { (2.0, 2usize) } else { (1.0, 1usize) };
    let at = |i: usize, j: usize| centres.get(i * per_row + j).copied();
    // Spacings in pixels along each axis, from the neighbours along it.
    let sx = at(i, if j == 0 { 1 } else { j - 1 }).map(|q| (q - centres[k]).norm() / dx);
    let sy = at(if i == 0 { dy } else { i.saturating_sub(dy) }, j).map(|q| (q - centres[k]).norm() / dy as f64);
    let (Some(sx), Some(sy)) = (sx, sy) else { return Vec::new() };
    let perp = |a: nalgebra::Vector2<f64>, out: nalgebra::Vector2<f64>| {
        let n = nalgebra::Vector2::new(-a.y, a.x);
        if n.dot(&out) < 0.0 {
            -n
        } else {
            n
        }
    };
    // Along X the asymmetric grid's outermost holes are in the other rows when this row is shifted the other way.
    let odd = i % 2 == 1;
    let mut edges = Vec::new();
    if j == 0 || j + 1 == per_row {
        let x_out = if j == 0 { -x_dir } else { x_dir };
        let x_extra = if asym && ((j == 0 && odd) || (j + 1 == per_row && !odd)) { 1.0 } else { 0.0 };
        edges.push((perp(y_dir, x_out), (1.0 + x_extra) * sx));
    }
    if i == 0 || i + 1 == rows {
        let y_out = if i == 0 { -y_dir } else { y_dir };
        edges.push((perp(x_dir, y_out), sy));
    }
    edges
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The default board's holes under a mild perspective, 35 px per spacing unit.
    fn centres(board: &Board) -> Vec<Point2<f64>> {
        board
            .object_points()
            .iter()
            .map(|p| {
                let (x, y) = (p.x * 1000.0, p.y * 1000.0);
                let w = 1.0 + 0.0006 * x;
                Point2::new(300.0 + x / w, 100.0 + y / w)
            })
            .collect()
    }

    fn blob_at(x: f64, y: f64, r: f64) -> blobs::Blob {
        blobs::Blob { centre: Point2::new(x, y), area: std::f64::consts::PI * r * r, cov: Matrix2::identity() * (r * r / 4.0), support: 1 }
    }

    #[test]
    fn a_partial_candidate_takes_its_neighbours_shape_only_when_holes_are_large() {
        // A row of 8 px holes 30 px apart, the third candidate only a 3 px sliver of its hole.
        let mut row: Vec<blobs::Blob> = (0..5).map(|i| blob_at(30.0 * i as f64, 0.0, 8.0)).collect();
        row[2] = blob_at(60.0, -5.0, 3.0);
        let refs: Vec<&blobs::Blob> = row.iter().collect();
        let (shaped, grown) = with_neighbour_shapes(&refs);
        assert_eq!(grown, [false, false, true, false, false]);
        assert_eq!(shaped[2].cov, row[1].cov);
        assert_eq!(shaped[2].centre, row[2].centre);
        // Thermal-sized holes (3 px, a 1.2 px candidate) keep their own shape.
        let mut small: Vec<blobs::Blob> = (0..5).map(|i| blob_at(8.0 * i as f64, 0.0, 3.0)).collect();
        small[2] = blob_at(16.0, -1.0, 1.2);
        let refs: Vec<&blobs::Blob> = small.iter().collect();
        let (shaped, grown) = with_neighbour_shapes(&refs);
        assert!(grown.iter().all(|g| !g));
        assert_eq!(shaped[2].cov, small[2].cov);
    }

    #[test]
    fn a_candidate_under_half_its_neighbours_area_may_move_by_half_their_radius() {
        // Thermal-sized holes upsampled (radius ~4 px): a 25 px² candidate beside 50 px² holes is
        // only part of its hole and may move 0.5 * 4.0 + 1 px; one at 0.7 of their area keeps its own bound.
        let row: Vec<blobs::Blob> = (0..5).map(|i| blob_at(14.0 * i as f64, 0.0, 4.0)).collect();
        let part = blob_at(28.0, -1.0, (25.0 / std::f64::consts::PI).sqrt());
        let refs: Vec<&blobs::Blob> = row.iter().filter(|b| b.centre.x != 28.0).chain([&part]).collect();
        let limit = refine_move_limit(&part, median_neighbour(&refs, &part));
        assert!((limit - (0.5 * 4.0 + 1.0)).abs() < 1e-9, "{limit}");
        let most = blob_at(28.0, -1.0, 4.0 * 0.7f64.sqrt());
        let refs: Vec<&blobs::Blob> = row.iter().filter(|b| b.centre.x != 28.0).chain([&most]).collect();
        let limit = refine_move_limit(&most, median_neighbour(&refs, &most));
        assert!((limit - (0.5 * most.radius() + 1.0)).abs() < 1e-9, "{limit}");
        // Without neighbours, the candidate's own radius.
        assert!((refine_move_limit(&part, None) - (0.5 * part.radius() + 1.0)).abs() < 1e-9);
    }

    #[test]
    fn refined_grid_with_a_stray_hole_is_rejected_as_inconsistent() {
        let board = Board::default();
        let good = centres(&board);
        let det =
            |c: Vec<Point2<f64>>| Detection { shapes: vec![Matrix2::identity(); c.len()], centres: c, polarity: Polarity::DarkOnBright };
        assert!(check_consistency(det(good.clone()), &board).is_ok());
        // Hole 17 a third of the local spacing (~49 px) off: rejected, naming the hole.
        let mut bad = good;
        bad[17].x += 17.0;
        let e = check_consistency(det(bad), &board).unwrap_err();
        assert!(e.contains("not consistent") && e.contains("hole 17"), "{e}");
    }
}
