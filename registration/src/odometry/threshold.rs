//! KISS-ICP's adaptive threshold (Vizzo et al. 2023, eqs. 4-5): the correspondence distance is
//! three standard deviations of how far the constant-velocity prediction has been off so far.

use nalgebra::Isometry3;

use super::config::ThresholdConfig;

/// Running statistics of the motion prediction error.
#[derive(Debug, Clone)]
pub struct AdaptiveThreshold {
    cfg: ThresholdConfig,
    sse: f64,
    samples: usize,
}

impl AdaptiveThreshold {
    /// No motion seen yet: the threshold is `initial_m`.
    pub fn new(cfg: ThresholdConfig) -> Self {
        AdaptiveThreshold { cfg, sse: 0.0, samples: 0 }
    }

    /// Records how far the estimated pose ended from the prediction: `deviation` is
    /// `predicted⁻¹ · estimated`.
    pub fn update(&mut self, deviation: &Isometry3<f64>) {
        let theta = deviation.rotation.angle();
        let err = deviation.translation.vector.norm() + 2.0 * self.cfg.range_m * (theta / 2.0).sin();
        if err > self.cfg.min_motion_m {
            self.sse += err * err;
            self.samples += 1;
        }
    }

    /// The correspondence distance for the next frame, metres.
    pub fn value(&self) -> f64 {
        if self.samples == 0 {
            return self.cfg.initial_m;
        }
        (3.0 * (self.sse / self.samples as f64).sqrt()).clamp(self.cfg.min_m, self.cfg.max_m)
    }

    /// The wide threshold used to re-acquire after a tracking loss, metres.
    pub fn initial(&self) -> f64 {
        self.cfg.initial_m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn follows_prediction_error_within_bounds() {
        let mut t = AdaptiveThreshold::new(ThresholdConfig::default());
        assert_eq!(t.value(), 0.15);
        for _ in 0..10 {
            t.update(&Isometry3::translation(0.01, 0.0, 0.0));
        }
        assert!((t.value() - 0.03).abs() < 1e-9, "{}", t.value());
        t.update(&Isometry3::translation(0.0, 0.0, 0.0001)); // below min_motion: ignored
        assert!((t.value() - 0.03).abs() < 1e-9);
    }
}
