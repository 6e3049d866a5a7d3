//! A hole's moment ellipse: the ellipse of a blob's weighted-pixel covariance (2 sigma, which for
//! a uniform disc is its rim), as the centre refinements and fits use it.

use nalgebra::Matrix2;

/// Thinnest semi-axis of a usable moment ellipse, pixels.
const MIN_SEMI_AXIS_PX: f64 = 0.3;

/// The moment ellipse of a hole with weighted-pixel covariance `cov` (px²): the inverse of its
/// shape matrix (so that `d' inv d = 1` on the rim) and its major and minor semi-axes (pixels);
/// `None` when the shape is singular or thinner than 0.3 px.
#[inline]
pub fn moment_ellipse(cov: &Matrix2<f64>) -> Option<(Matrix2<f64>, f64, f64)> {
    let shape = cov * 4.0;
    let inv = shape.try_inverse()?;
    let eig = shape.symmetric_eigenvalues();
    let (a_max, a_min) = (eig[0].max(eig[1]).sqrt(), eig[0].min(eig[1]).sqrt());
    (a_min > MIN_SEMI_AXIS_PX).then_some((inv, a_max, a_min))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_disc_s_ellipse_has_its_radius_and_a_sliver_has_none() {
        // A uniform disc of radius r has variance r²/4 per axis.
        let r = 3.0;
        let (inv, a_max, a_min) = moment_ellipse(&Matrix2::new(r * r / 4.0, 0.0, 0.0, r * r / 4.0)).expect("a disc");
        assert!((a_max - r).abs() < 1e-12 && (a_min - r).abs() < 1e-12);
        assert!((inv[(0, 0)] - 1.0 / (r * r)).abs() < 1e-12);
        assert!(moment_ellipse(&Matrix2::new(4.0, 0.0, 0.0, 0.01)).is_none());
    }
}
