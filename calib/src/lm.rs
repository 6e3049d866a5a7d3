//! A small dense Levenberg-Marquardt solver over a manifold state, fed with sparse residual
//! blocks so building the normal equations costs O(residuals x block²), not O(residuals x params²).

use nalgebra::{DMatrix, DVector};

/// Stopping rules of the solver.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct LmCriteria {
    /// Most iterations (default 100).
    pub max_iterations: usize,
    /// Stop when the cost falls by less than this fraction in an accepted step (default 1e-12).
    pub relative_cost_tol: f64,
    /// Initial damping relative to the largest diagonal of JᵀJ (default 1e-4).
    pub initial_lambda: f64,
}

impl Default for LmCriteria {
    fn default() -> Self {
        LmCriteria { max_iterations: 100, relative_cost_tol: 1e-12, initial_lambda: 1e-4 }
    }
}

/// The normal equations JᵀJ δ = -Jᵀr of one linearisation, with the cost ½ Σ r².
#[derive(Debug, Clone)]
pub struct NormalEquations {
    /// JᵀJ.
    pub jtj: DMatrix<f64>,
    /// Jᵀr.
    pub jtr: DVector<f64>,
    /// ½ Σ r².
    pub cost: f64,
    /// Number of scalar residuals.
    pub residuals: usize,
}

impl NormalEquations {
    /// Empty equations over `n` parameters.
    pub fn new(n: usize) -> Self {
        NormalEquations { jtj: DMatrix::zeros(n, n), jtr: DVector::zeros(n), cost: 0.0, residuals: 0 }
    }

    /// Adds a 2-row residual `r` whose Jacobian has columns `cols` (parameter indices) with
    /// values `j[row][k]`.
    pub fn add2(&mut self, r: [f64; 2], cols: &[usize], j: &[[f64; 2]]) {
        self.cost += 0.5 * (r[0] * r[0] + r[1] * r[1]);
        self.residuals += 2;
        for (a, &ca) in cols.iter().enumerate() {
            self.jtr[ca] += j[a][0] * r[0] + j[a][1] * r[1];
            for (b, &cb) in cols.iter().enumerate().skip(a) {
                let v = j[a][0] * j[b][0] + j[a][1] * j[b][1];
                self.jtj[(ca, cb)] += v;
                if a != b {
                    self.jtj[(cb, ca)] += v;
                }
            }
        }
    }

    /// Adds a 2-row residual `r` with weight `w` on its squared norm (JᵀWJ, JᵀWr) and its
    /// contribution `cost` to the objective (½ w |r|² for a plain weight; a robust loss's value).
    pub fn add2_weighted(&mut self, r: [f64; 2], cols: &[usize], j: &[[f64; 2]], w: f64, cost: f64) {
        self.cost += cost;
        self.residuals += 2;
        for (a, &ca) in cols.iter().enumerate() {
            self.jtr[ca] += w * (j[a][0] * r[0] + j[a][1] * r[1]);
            for (b, &cb) in cols.iter().enumerate().skip(a) {
                let v = w * (j[a][0] * j[b][0] + j[a][1] * j[b][1]);
                self.jtj[(ca, cb)] += v;
                if a != b {
                    self.jtj[(cb, ca)] += v;
                }
            }
        }
    }
}

/// A least-squares problem the solver can minimise.
pub trait Problem {
    /// The state (a point on the problem's manifold).
    type State: Clone;
    /// Number of parameters of a step.
    fn dim(&self) -> usize;
    /// The normal equations at `state`; `None` if the state is invalid (a point behind a camera).
    fn linearise(&self, state: &Self::State) -> Option<NormalEquations>;
    /// ½ Σ r² at `state`; `None` if invalid.
    fn cost(&self, state: &Self::State) -> Option<f64>;
    /// The state moved by `delta`.
    fn plus(&self, state: &Self::State, delta: &DVector<f64>) -> Self::State;
}

/// What the solver did.
#[derive(Debug, Clone)]
pub struct LmReport {
    /// Iterations run.
    pub iterations: usize,
    /// Final ½ Σ r².
    pub cost: f64,
    /// The normal equations at the solution (for covariances).
    pub normal: NormalEquations,
}

/// Minimises the problem from `state`; `None` if the start is invalid.
pub fn solve<P: Problem>(problem: &P, mut state: P::State, criteria: &LmCriteria) -> Option<(P::State, LmReport)> {
    let n = problem.dim();
    let mut ne = problem.linearise(&state)?;
    let max_diag = (0..n).map(|i| ne.jtj[(i, i)]).fold(0.0, f64::max).max(1e-12);
    let mut lambda = criteria.initial_lambda * max_diag;
    let mut iterations = 0;
    while iterations < criteria.max_iterations {
        iterations += 1;
        let mut a = ne.jtj.clone();
        for i in 0..n {
            a[(i, i)] += lambda * (ne.jtj[(i, i)].max(1e-9 * max_diag));
        }
        let Some(chol) = a.cholesky() else {
            lambda *= 10.0;
            continue;
        };
        let delta = chol.solve(&(-&ne.jtr));
        let candidate = problem.plus(&state, &delta);
        match problem.cost(&candidate) {
            Some(c) if c < ne.cost => {
                let gain = (ne.cost - c) / ne.cost.max(1e-300);
                state = candidate;
                let Some(next) = problem.linearise(&state) else { break };
                ne = next;
                lambda = (lambda / 3.0).max(1e-15 * max_diag);
                if gain < criteria.relative_cost_tol {
                    break;
                }
            }
            _ => {
                lambda *= 4.0;
                if lambda > 1e12 * max_diag {
                    break;
                }
            }
        }
    }
    let cost = ne.cost;
    Some((state, LmReport { iterations, cost, normal: ne }))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Fits y = a exp(b x) to exact data.
    struct Exp {
        xs: Vec<f64>,
        ys: Vec<f64>,
    }

    impl Problem for Exp {
        type State = [f64; 2];
        fn dim(&self) -> usize {
            2
        }
        fn linearise(&self, s: &[f64; 2]) -> Option<NormalEquations> {
            let mut ne = NormalEquations::new(2);
            for (x, y) in self.xs.iter().zip(&self.ys) {
                let e = (s[1] * x).exp();
                ne.add2([s[0] * e - y, 0.0], &[0, 1], &[[e, 0.0], [s[0] * x * e, 0.0]]);
            }
            Some(ne)
        }
        fn cost(&self, s: &[f64; 2]) -> Option<f64> {
            Some(self.xs.iter().zip(&self.ys).map(|(x, y)| 0.5 * (s[0] * (s[1] * x).exp() - y).powi(2)).sum())
        }
        fn plus(&self, s: &[f64; 2], d: &DVector<f64>) -> [f64; 2] {
            [s[0] + d[0], s[1] + d[1]]
        }
    }

    #[test]
    fn fits_an_exponential() {
        let xs: Vec<f64> = (0..20).map(|i| i as f64 * 0.1).collect();
        let ys = xs.iter().map(|x| 2.5 * (-1.3 * x).exp()).collect();
        let (s, rep) = solve(&Exp { xs, ys }, [1.0, 0.0], &LmCriteria::default()).expect("valid");
        assert!((s[0] - 2.5).abs() < 1e-8 && (s[1] + 1.3).abs() < 1e-8, "{s:?} after {}", rep.iterations);
    }
}
