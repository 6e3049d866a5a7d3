//! Circle-grid detection: local normalisation, polarity-aware blob candidates, robust grid
//! ordering and sub-pixel hole centres.
//!
//! [`detect_board`] runs the stages for one image and either returns the hole centres in
//! OpenCV's object-point order or says why the view is rejected. Both polarities are tried, so
//! the same code serves RGB and UV (dark holes on white paper) and thermal (cold holes in a
//! heated plate, or the reverse with a cold plate).

pub mod blobs;
pub mod grid;
pub mod normalise;

use nalgebra::{Matrix2, Point2};
use serde::{Deserialize, Serialize};
use sensors::{Board, Image};

pub use blobs::Polarity;

/// Settings of the detector.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default)]
pub struct DetectConfig {
    /// Smallest hole area in pixels (default 3: a 160x120 thermal camera's holes are a few pixels wide).
    pub min_area_px: f64,
    /// z-score thresholds of the locally normalised image (default [0.4, 0.8, 1.2]).
    pub thresholds: Vec<f32>,
    /// Iterations of the weighted-centroid refinement (default 4).
    pub refine_iterations: usize,
    /// Largest refinement window, in hole radii (default 2.5).
    pub max_window: f64,
}

impl Default for DetectConfig {
    fn default() -> Self {
        DetectConfig { min_area_px: 3.0, thresholds: vec![0.4, 0.8, 1.2], refine_iterations: 4, max_window: 2.5 }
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
pub fn detect_board(img: &Image<f32>, board: &Board, config: &DetectConfig) -> Result<Detection, String> {
    if img.width < 8 || img.height < 8 {
        return Err(format!("image {}x{} is too small", img.width, img.height));
    }
    let windows = normalise::default_half_windows(img.width, img.height);
    let z = normalise::normalise_multiscale(img, &windows);
    let limits = blobs::BlobLimits {
        min_area: config.min_area_px,
        max_area: (img.width as f64 * img.height as f64) / board.len() as f64,
        thresholds: config.thresholds.clone(),
    };
    let mut reasons = Vec::new();
    for polarity in Polarity::BOTH {
        let cands = blobs::find_blobs(&z, polarity, &limits);
        match grid::order_grid(&cands, board, img.width, img.height) {
            Ok(order) => {
                let ordered: Vec<&blobs::Blob> = order.iter().map(|&k| &cands[k]).collect();
                return refine_all(img, polarity, &ordered, config);
            }
            Err(f) => reasons.push((f.clone(), f.describe(board.len()))),
        }
    }
    // Report the more informative failure (the larger partial grid).
    let found = |f: &grid::GridFailure| match f {
        grid::GridFailure::TooFewCandidates { .. } => 0,
        grid::GridFailure::PartlyOutside { found } | grid::GridFailure::Incomplete { found } => *found,
        grid::GridFailure::Ambiguous { .. } => usize::MAX,
    };
    reasons.sort_by_key(|(f, _)| std::cmp::Reverse(found(f)));
    Err(reasons.into_iter().next().map(|(_, r)| r).unwrap_or_else(|| "no board found".into()))
}

/// Sub-pixel centres of ordered holes; the window of each is half the way to its nearest neighbour.
fn refine_all(img: &Image<f32>, polarity: Polarity, ordered: &[&blobs::Blob], config: &DetectConfig) -> Result<Detection, String> {
    let mut centres = Vec::with_capacity(ordered.len());
    let mut shapes = Vec::with_capacity(ordered.len());
    for (k, b) in ordered.iter().enumerate() {
        let inv = (b.cov * 4.0).try_inverse().ok_or_else(|| format!("hole {k} has a degenerate shape"))?;
        let nearest = ordered
            .iter()
            .enumerate()
            .filter(|&(j, _)| j != k)
            .map(|(_, o)| {
                let d = o.centre - b.centre;
                (d.transpose() * inv * d)[0].sqrt()
            })
            .fold(f64::INFINITY, f64::min);
        let window = (0.5 * nearest).clamp(1.2, config.max_window);
        let r = blobs::refine_centre(img, polarity, b, window, config.refine_iterations)
            .ok_or_else(|| format!("hole {k} at ({:.1}, {:.1}) px is too close to the image border or has no contrast", b.centre.x, b.centre.y))?;
        if (r.centre - b.centre).norm() > 0.5 * b.radius().max(1.0) + 1.0 {
            return Err(format!("hole {k} at ({:.1}, {:.1}) px moved {:.1} px while refining: not a clean hole", b.centre.x, b.centre.y, (r.centre - b.centre).norm()));
        }
        centres.push(r.centre);
        shapes.push(r.cov);
    }
    Ok(Detection { centres, shapes, polarity })
}
