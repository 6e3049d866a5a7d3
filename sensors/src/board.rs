//! The multispectral circle-grid calibration board (`board.json`), with OpenCV's semantics so
//! results compare one to one: a white plate with circular holes, heated from behind, a black
//! box behind the holes.

use std::path::Path;

use nalgebra::Point3;
use serde::{Deserialize, Serialize};

use crate::error::{Result, SensorError};

/// How the holes are laid out (OpenCV's `CALIB_CB_ASYMMETRIC_GRID` / `CALIB_CB_SYMMETRIC_GRID`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Pattern {
    /// Odd rows shifted by one spacing: no 180-degree ambiguity in ordering.
    AsymmetricCircles,
    /// A plain rectangular grid of holes.
    SymmetricCircles,
}

/// The board: layout, hole spacing and hole diameter in metres.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Board {
    /// Layout of the holes.
    pub pattern: Pattern,
    /// `[points_per_row, rows]`, as OpenCV's `patternSize`.
    pub pattern_size: [u32; 2],
    /// Hole spacing `s` in metres (OpenCV's square size).
    pub spacing_m: f64,
    /// Hole diameter in metres.
    pub hole_diameter_m: f64,
}

impl Default for Board {
    /// The simulator's and the demo's board: asymmetric 4 x 11, 35 mm spacing, 22 mm holes.
    fn default() -> Self {
        Board { pattern: Pattern::AsymmetricCircles, pattern_size: [4, 11], spacing_m: 0.035, hole_diameter_m: 0.022 }
    }
}

impl Board {
    /// Number of holes.
    pub fn len(&self) -> usize {
        (self.pattern_size[0] * self.pattern_size[1]) as usize
    }

    /// Whether the board has no holes.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Hole centres in the board frame (metres, z = 0), in OpenCV's order: i over rows, j over
    /// points in a row; asymmetric ((2j + i % 2) s, i s, 0), symmetric (j s, i s, 0).
    pub fn object_points(&self) -> Vec<Point3<f64>> {
        let [per_row, rows] = self.pattern_size;
        let s = self.spacing_m;
        let mut pts = Vec::with_capacity(self.len());
        for i in 0..rows {
            for j in 0..per_row {
                let x = match self.pattern {
                    Pattern::AsymmetricCircles => (2 * j + i % 2) as f64 * s,
                    Pattern::SymmetricCircles => j as f64 * s,
                };
                pts.push(Point3::new(x, i as f64 * s, 0.0));
            }
        }
        pts
    }

    /// Checks the numbers make a board; `file` names the source in errors.
    pub fn validate(&self, file: &str) -> Result<()> {
        let [a, b] = self.pattern_size;
        if a < 2 || b < 2 || a * b > 10_000 {
            return Err(SensorError::field(file, "pattern_size", format!("[{a}, {b}] must be at least [2, 2] and at most 10000 holes")));
        }
        if !(self.spacing_m.is_finite() && self.spacing_m > 0.0 && self.spacing_m < 10.0) {
            return Err(SensorError::field(file, "spacing_m", format!("must be a positive length in metres, got {}", self.spacing_m)));
        }
        let min_gap = match self.pattern {
            Pattern::AsymmetricCircles => self.spacing_m * std::f64::consts::SQRT_2,
            Pattern::SymmetricCircles => self.spacing_m,
        };
        if !(self.hole_diameter_m.is_finite() && self.hole_diameter_m > 0.0 && self.hole_diameter_m < min_gap) {
            return Err(SensorError::field(
                file,
                "hole_diameter_m",
                format!("must be positive and smaller than the hole-to-hole distance {min_gap} m, got {}", self.hole_diameter_m),
            ));
        }
        Ok(())
    }

    /// Reads and validates `board.json`.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| SensorError::io(path, e))?;
        let file = path.display().to_string();
        let b: Board = serde_json::from_str(&text).map_err(|e| SensorError::BadJson { file: file.clone(), reason: e.to_string() })?;
        b.validate(&file)?;
        Ok(b)
    }

    /// Writes `board.json`.
    pub fn save(&self, path: &Path) -> Result<()> {
        let text = serde_json::to_string_pretty(self).expect("a board always serialises");
        crate::fsutil::write_atomic(path, text.as_bytes())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn object_points_follow_opencv() {
        let b = Board::default();
        let p = b.object_points();
        assert_eq!(p.len(), 44);
        assert_eq!(p[0], Point3::new(0.0, 0.0, 0.0));
        assert!((p[4].x - 0.035).abs() < 1e-12 && (p[4].y - 0.035).abs() < 1e-12); // row 1 shifted
        assert!((p[1].x - 0.07).abs() < 1e-12);
        let s = Board { pattern: Pattern::SymmetricCircles, pattern_size: [4, 3], spacing_m: 0.09, hole_diameter_m: 0.06 };
        assert_eq!(s.object_points()[5], Point3::new(0.09, 0.09, 0.0));
    }

    #[test]
    fn bad_pattern_is_named() {
        let e = serde_json::from_str::<Board>(r#"{"pattern":"hex","pattern_size":[4,11],"spacing_m":0.03,"hole_diameter_m":0.01}"#)
            .unwrap_err();
        assert!(e.to_string().contains("hex"));
        let b = Board { hole_diameter_m: 0.5, ..Board::default() };
        assert!(b.validate("board.json").unwrap_err().to_string().contains("hole_diameter_m"));
    }
}
