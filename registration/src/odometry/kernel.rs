//! Robust kernels: the IRLS weight of a residual, given a scale in the residual's units.

use super::config::KernelKind;

/// A robust kernel turns a residual into its iteratively-reweighted-least-squares weight.
pub trait RobustKernel: Sync {
    /// The weight of residual `r` (1 at r = 0, falling towards 0 for outliers).
    fn weight(&self, r: f64) -> f64;
}

/// Geman-McClure: ρ(r) = r² / (k² + r²) up to a constant, weight (k² / (k² + r²))².
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GemanMcClure {
    /// Scale k, in the residual's units.
    pub scale: f64,
}

impl RobustKernel for GemanMcClure {
    #[inline]
    fn weight(&self, r: f64) -> f64 {
        let k2 = self.scale * self.scale;
        let d = k2 + r * r;
        k2 * k2 / (d * d)
    }
}

/// Tukey's biweight: weight (1 - (r/k)²)² for |r| < k, 0 beyond.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tukey {
    /// Cut-off k, in the residual's units.
    pub scale: f64,
}

impl RobustKernel for Tukey {
    #[inline]
    fn weight(&self, r: f64) -> f64 {
        let u = r / self.scale;
        if u.abs() >= 1.0 {
            0.0
        } else {
            let a = 1.0 - u * u;
            a * a
        }
    }
}

/// A kernel chosen by configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Kernel {
    /// Geman-McClure.
    GemanMcClure(GemanMcClure),
    /// Tukey.
    Tukey(Tukey),
}

impl Kernel {
    /// The kernel of `kind` with `scale`.
    pub fn new(kind: KernelKind, scale: f64) -> Self {
        match kind {
            KernelKind::GemanMcClure => Kernel::GemanMcClure(GemanMcClure { scale }),
            // Tukey's cut-off is conventionally ~4.7 times the scale of Geman-McClure's for the same efficiency.
            KernelKind::Tukey => Kernel::Tukey(Tukey { scale: 3.0 * scale }),
        }
    }
}

impl RobustKernel for Kernel {
    #[inline]
    fn weight(&self, r: f64) -> f64 {
        match self {
            Kernel::GemanMcClure(k) => k.weight(r),
            Kernel::Tukey(k) => k.weight(r),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weights_are_one_at_zero_and_fall_off() {
        for k in [Kernel::new(KernelKind::GemanMcClure, 0.1), Kernel::new(KernelKind::Tukey, 0.1)] {
            assert!((k.weight(0.0) - 1.0).abs() < 1e-12);
            assert!(k.weight(0.05) < 1.0 && k.weight(0.05) > k.weight(0.2));
        }
        assert_eq!(Kernel::new(KernelKind::Tukey, 0.1).weight(0.31), 0.0);
    }
}
