//! Accumulation of Gauss-Newton normal equations `H = Σ w J Jᵀ`, `b = Σ w J r` over 6-DoF
//! Jacobian rows (translation, rotation), keeping only the lower triangle of the symmetric `H`:
//! 21 multiply-adds per residual instead of a full 6x6 outer product (36 multiplies and 36 adds).

use nalgebra::{Matrix6, Vector6};

/// Entries of the lower triangle of a 6x6 matrix, row by row.
const LOWER: usize = 21;

/// The lower triangle of a symmetric 6x6 matrix, stored row by row (`(0,0), (1,0), (1,1), (2,0) …`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SymMatrix6([f64; LOWER]);

impl Default for SymMatrix6 {
    fn default() -> Self {
        SymMatrix6([0.0; LOWER])
    }
}

impl SymMatrix6 {
    /// Adds `(j_r · w) · j_c` to entry `(r, c)` for `c <= r`: the same products, in the same order
    /// of operands, as the lower triangle of `(j w) jᵀ`.
    #[inline]
    pub fn add_weighted_outer(&mut self, j: &[f64; 6], w: f64) {
        let mut k = 0;
        for r in 0..6 {
            let jr = j[r] * w;
            for jc in &j[..=r] {
                self.0[k] += jr * jc;
                k += 1;
            }
        }
    }

    /// [`SymMatrix6::add_weighted_outer`] into `self` and `other` alike, each product computed
    /// once (the same bits in both as two separate calls would give).
    #[inline]
    pub fn add_weighted_outer_twice(&mut self, other: &mut SymMatrix6, j: &[f64; 6], w: f64) {
        let mut k = 0;
        for r in 0..6 {
            let jr = j[r] * w;
            for jc in &j[..=r] {
                let t = jr * jc;
                self.0[k] += t;
                other.0[k] += t;
                k += 1;
            }
        }
    }

    /// Adds `(j_r · j_c) · w` to entry `(r, c)` for `c <= r`: the lower triangle of `(j jᵀ) w`.
    #[inline]
    pub fn add_outer_weighted(&mut self, j: &[f64; 6], w: f64) {
        let mut k = 0;
        for r in 0..6 {
            for jc in &j[..=r] {
                self.0[k] += j[r] * jc * w;
                k += 1;
            }
        }
    }

    /// Adds another accumulated triangle entry by entry.
    #[inline]
    pub fn add(&mut self, o: &SymMatrix6) {
        for (a, b) in self.0.iter_mut().zip(&o.0) {
            *a += b;
        }
    }

    /// The full symmetric matrix (the upper triangle mirrored from the lower one).
    pub fn to_matrix(&self) -> Matrix6<f64> {
        let mut m = Matrix6::zeros();
        let mut k = 0;
        for r in 0..6 {
            for c in 0..=r {
                m[(r, c)] = self.0[k];
                m[(c, r)] = self.0[k];
                k += 1;
            }
        }
        m
    }
}

/// The 6-vector `b = Σ (j w) r`, accumulated in the same order of operands as `(j w) r`.
#[inline]
pub fn add_weighted(b: &mut [f64; 6], j: &[f64; 6], w: f64, r: f64) {
    for (bk, jk) in b.iter_mut().zip(j) {
        *bk += jk * w * r;
    }
}

/// A 6-vector as nalgebra's.
pub fn to_vector(b: &[f64; 6]) -> Vector6<f64> {
    Vector6::from_column_slice(b)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_triangle_matches_the_full_outer_products_bit_for_bit() {
        let rows = [[0.3, -1.2, 0.7, 2.5, -0.01, 0.4], [1.0e-3, 5.0, -2.0, 0.25, 3.3, -7.0], [0.9, 0.1, 0.2, -0.3, 0.4, 0.5]];
        let (mut tri, mut tri2) = (SymMatrix6::default(), SymMatrix6::default());
        let (mut twice_a, mut twice_b) = (SymMatrix6::default(), SymMatrix6::default());
        let (mut full, mut full2) = (Matrix6::<f64>::zeros(), Matrix6::<f64>::zeros());
        let (mut b, mut full_b) = ([0.0; 6], Vector6::<f64>::zeros());
        for (i, j) in rows.iter().enumerate() {
            let (w, r) = (0.37 + i as f64, -0.02 * i as f64 + 0.011);
            let jv = Vector6::from_column_slice(j);
            tri.add_weighted_outer(j, w);
            twice_a.add_weighted_outer_twice(&mut twice_b, j, w);
            full += (jv * w) * jv.transpose();
            tri2.add_outer_weighted(j, w);
            full2 += jv * jv.transpose() * w;
            add_weighted(&mut b, j, w, r);
            full_b += (jv * w) * r;
        }
        let (m, m2) = (tri.to_matrix(), tri2.to_matrix());
        assert_eq!(twice_a, tri);
        assert_eq!(twice_b, tri);
        for r in 0..6 {
            for c in 0..=r {
                assert_eq!(m[(r, c)].to_bits(), full[(r, c)].to_bits(), "({r}, {c})");
                assert_eq!(m2[(r, c)].to_bits(), full2[(r, c)].to_bits(), "({r}, {c})");
                assert_eq!(m[(c, r)], m[(r, c)]);
            }
        }
        assert_eq!(to_vector(&b), full_b);
    }
}
