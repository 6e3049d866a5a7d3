//! The calibration's least-squares problem: board poses in a reference frame, per-camera
//! intrinsics, and each camera's pose relative to the reference (`cam_from_ref`), fitted to the
//! detected hole centres. Single-camera intrinsics are the special case of one camera fixed at
//! the reference; the rig's joint extrinsics use the RGB camera as the fixed reference.
//!
//! Poses move by left perturbation: `T <- exp(δ) T` with `δ = (δt, δω)` (metres, radians).

use nalgebra::{DVector, Isometry3, Matrix3, Point2, Point3, Vector3};

use crate::lm::{NormalEquations, Problem};
use crate::projection::{project, Intrinsics};

/// One camera's image of the board in one view: all holes in board order, pixels.
#[derive(Debug, Clone)]
pub struct Observation {
    /// Index of the camera.
    pub camera: usize,
    /// Index of the view (board pose).
    pub view: usize,
    /// Hole centres in OpenCV object-point order, pixels.
    pub pixels: Vec<Point2<f64>>,
}

/// The unknowns: per camera intrinsics and `cam_from_ref`, per view `ref_from_board`.
#[derive(Debug, Clone)]
pub struct BundleState {
    /// Intrinsics of each camera.
    pub intrinsics: Vec<Intrinsics>,
    /// `cam_from_ref` of each camera (identity for the reference).
    pub cam_from_ref: Vec<Isometry3<f64>>,
    /// `ref_from_board` of each view.
    pub ref_from_board: Vec<Isometry3<f64>>,
}

/// Which unknowns move.
#[derive(Debug, Clone)]
pub struct Bundle<'a> {
    /// Hole centres in the board frame, metres.
    pub object: &'a [Point3<f64>],
    /// The observations.
    pub observations: &'a [Observation],
    /// Per camera, which of the 9 intrinsics are optimised.
    pub free_intrinsics: Vec<[bool; 9]>,
    /// Per camera, whether `cam_from_ref` is optimised.
    pub free_extrinsics: Vec<bool>,
    /// Number of views.
    pub views: usize,
    /// Per camera, the noise of its hole centres (pixels, per axis): residuals are divided by it,
    /// so each camera weighs by 1/σ² (empty = every camera 1 px, plain least squares).
    pub noise_px: Vec<f64>,
    /// Huber threshold on a hole's residual norm, in units of its camera's `noise_px` (None =
    /// squared loss): beyond it a hole's cost grows linearly, so a few bad holes pull less.
    pub huber: Option<f64>,
    intr_cols: Vec<[Option<usize>; 9]>,
    extr_cols: Vec<Option<usize>>,
    view_cols: Vec<usize>,
    dim: usize,
}

/// exp of a 6-vector perturbation (translation, rotation vector).
fn exp6(d: &[f64]) -> Isometry3<f64> {
    Isometry3::new(Vector3::new(d[0], d[1], d[2]), Vector3::new(d[3], d[4], d[5]))
}

fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

impl<'a> Bundle<'a> {
    /// Lays out the parameters: free intrinsics, free extrinsics, then one pose per view.
    pub fn new(
        object: &'a [Point3<f64>],
        observations: &'a [Observation],
        free_intrinsics: Vec<[bool; 9]>,
        free_extrinsics: Vec<bool>,
        views: usize,
    ) -> Self {
        let mut dim = 0;
        let intr_cols = free_intrinsics
            .iter()
            .map(|f| {
                let mut c = [None; 9];
                for i in 0..9 {
                    if f[i] {
                        c[i] = Some(dim);
                        dim += 1;
                    }
                }
                c
            })
            .collect();
        let extr_cols = free_extrinsics
            .iter()
            .map(|&f| {
                f.then(|| {
                    dim += 6;
                    dim - 6
                })
            })
            .collect();
        let view_cols = (0..views)
            .map(|_| {
                dim += 6;
                dim - 6
            })
            .collect();
        Bundle {
            object,
            observations,
            free_intrinsics,
            free_extrinsics,
            views,
            noise_px: Vec::new(),
            huber: None,
            intr_cols,
            extr_cols,
            view_cols,
            dim,
        }
    }

    /// The same problem with per-camera centre noise `noise_px` (pixels) and an optional Huber
    /// threshold in units of that noise.
    pub fn with_noise(mut self, noise_px: Vec<f64>, huber: Option<f64>) -> Self {
        self.noise_px = noise_px;
        self.huber = huber;
        self
    }

    /// Whether residuals are weighted at all (else plain least squares, bit for bit).
    fn weighted(&self) -> bool {
        self.huber.is_some() || !self.noise_px.is_empty()
    }

    /// Weight on |r|² and cost of one hole's pixel residual `r` seen by camera `c`.
    fn weight_and_cost(&self, c: usize, r: &nalgebra::Vector2<f64>) -> (f64, f64) {
        let sigma = self.noise_px.get(c).copied().unwrap_or(1.0);
        let inv2 = 1.0 / (sigma * sigma);
        let e2 = r.norm_squared() * inv2;
        match self.huber {
            Some(k) if e2 > k * k => {
                let e = e2.sqrt();
                (inv2 * k / e, k * e - 0.5 * k * k)
            }
            _ => (inv2, 0.5 * e2),
        }
    }

    /// Column of intrinsic `i` of camera `c` in the parameter vector, if free.
    pub fn intrinsic_col(&self, c: usize, i: usize) -> Option<usize> {
        self.intr_cols[c][i]
    }

    /// First column of camera `c`'s extrinsic perturbation (δt then δω), if free.
    pub fn extrinsic_col(&self, c: usize) -> Option<usize> {
        self.extr_cols[c]
    }

    /// Pixel residuals (projected - detected) of every observation, in order; `None` for points
    /// behind the camera.
    pub fn residuals(&self, s: &BundleState) -> Vec<Vec<Option<nalgebra::Vector2<f64>>>> {
        self.observations
            .iter()
            .map(|o| {
                let pose = s.cam_from_ref[o.camera] * s.ref_from_board[o.view];
                self.object
                    .iter()
                    .zip(&o.pixels)
                    .map(|(x, px)| project(&s.intrinsics[o.camera], &(pose * x).coords).map(|p| p.uv - px))
                    .collect()
            })
            .collect()
    }
}

impl Problem for Bundle<'_> {
    type State = BundleState;

    fn dim(&self) -> usize {
        self.dim
    }

    fn linearise(&self, s: &BundleState) -> Option<NormalEquations> {
        let mut ne = NormalEquations::new(self.dim);
        let mut cols = Vec::with_capacity(21);
        let mut jac: Vec<[f64; 2]> = Vec::with_capacity(21);
        for o in self.observations {
            let c = &s.cam_from_ref[o.camera];
            let b = &s.ref_from_board[o.view];
            let rc = c.rotation.to_rotation_matrix().into_inner();
            for (x, px) in self.object.iter().zip(&o.pixels) {
                let q = (b * x).coords;
                let p = c.rotation * q + c.translation.vector;
                let pr = project(&s.intrinsics[o.camera], &p)?;
                let r = pr.uv - px;
                cols.clear();
                jac.clear();
                for i in 0..9 {
                    if let Some(col) = self.intr_cols[o.camera][i] {
                        cols.push(col);
                        jac.push([pr.d_intrinsics[(0, i)], pr.d_intrinsics[(1, i)]]);
                    }
                }
                if let Some(col) = self.extr_cols[o.camera] {
                    let jt = pr.d_point;
                    let jr = -pr.d_point * skew(&p);
                    for k in 0..3 {
                        cols.push(col + k);
                        jac.push([jt[(0, k)], jt[(1, k)]]);
                    }
                    for k in 0..3 {
                        cols.push(col + 3 + k);
                        jac.push([jr[(0, k)], jr[(1, k)]]);
                    }
                }
                let col = self.view_cols[o.view];
                let jt = pr.d_point * rc;
                let jr = -jt * skew(&q);
                for k in 0..3 {
                    cols.push(col + k);
                    jac.push([jt[(0, k)], jt[(1, k)]]);
                }
                for k in 0..3 {
                    cols.push(col + 3 + k);
                    jac.push([jr[(0, k)], jr[(1, k)]]);
                }
                if self.weighted() {
                    let (w, cost) = self.weight_and_cost(o.camera, &r);
                    ne.add2_weighted([r.x, r.y], &cols, &jac, w, cost);
                } else {
                    ne.add2([r.x, r.y], &cols, &jac);
                }
            }
        }
        Some(ne)
    }

    fn cost(&self, s: &BundleState) -> Option<f64> {
        let mut cost = 0.0;
        for o in self.observations {
            let pose = s.cam_from_ref[o.camera] * s.ref_from_board[o.view];
            for (x, px) in self.object.iter().zip(&o.pixels) {
                let r = project(&s.intrinsics[o.camera], &(pose * x).coords)?.uv - px;
                cost += if self.weighted() { self.weight_and_cost(o.camera, &r).1 } else { 0.5 * r.norm_squared() };
            }
        }
        Some(cost)
    }

    fn plus(&self, s: &BundleState, d: &DVector<f64>) -> BundleState {
        let mut out = s.clone();
        for (c, cols) in self.intr_cols.iter().enumerate() {
            for i in 0..9 {
                if let Some(col) = cols[i] {
                    out.intrinsics[c][i] += d[col];
                }
            }
        }
        for (c, col) in self.extr_cols.iter().enumerate() {
            if let Some(col) = col {
                out.cam_from_ref[c] = exp6(&d.as_slice()[*col..col + 6]) * s.cam_from_ref[c];
            }
        }
        for (v, &col) in self.view_cols.iter().enumerate() {
            out.ref_from_board[v] = exp6(&d.as_slice()[col..col + 6]) * s.ref_from_board[v];
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lm::{solve, LmCriteria};

    /// A two-camera rig seeing the default board in 12 views: object points, true intrinsics,
    /// true `cam_from_ref`, board poses, exact observations.
    #[allow(clippy::type_complexity)]
    fn two_camera_views() -> (Vec<Point3<f64>>, Vec<Intrinsics>, Vec<Isometry3<f64>>, Vec<Isometry3<f64>>, Vec<Observation>) {
        let object = sensors::Board::default().object_points();
        let truth_k: Vec<Intrinsics> = vec![
            [600.0, 601.0, 321.0, 239.0, 0.08, -0.17, 0.001, -0.0006, 0.06],
            [140.0, 139.8, 80.9, 59.2, -0.28, 0.11, 0.0018, -0.0012, -0.016],
        ];
        let truth_c = vec![Isometry3::identity(), Isometry3::new(Vector3::new(-0.035, -0.006, 0.004), Vector3::new(0.01, -0.026, 0.007))];
        let mut boards = Vec::new();
        let mut obs = Vec::new();
        for v in 0..12 {
            let a = v as f64 * 0.5;
            let b = Isometry3::new(
                Vector3::new(-0.06 + 0.02 * a.sin(), -0.17 + 0.03 * a.cos(), 0.6 + 0.02 * v as f64),
                Vector3::new(0.35 * a.cos(), 0.3 * a.sin(), 0.1 * a.sin()),
            );
            for c in 0..2 {
                let pose = truth_c[c] * b;
                let pixels = object.iter().map(|x| project(&truth_k[c], &(pose * x).coords).expect("visible").uv).collect();
                obs.push(Observation { camera: c, view: v, pixels });
            }
            boards.push(b);
        }
        (object, truth_k, truth_c, boards, obs)
    }

    /// Pseudo-random numbers in [-1, 1) (a fixed LCG, so the test is repeatable).
    fn jitter(seed: &mut u64) -> f64 {
        *seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((*seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }

    /// Principal point error of camera `c` after solving `bundle` from the truth.
    fn pp_error(bundle: &Bundle, k: &[Intrinsics], c: &[Isometry3<f64>], b: &[Isometry3<f64>], cam: usize) -> f64 {
        let start = BundleState { intrinsics: k.to_vec(), cam_from_ref: c.to_vec(), ref_from_board: b.to_vec() };
        let (s, _) = solve(bundle, start, &LmCriteria::default()).expect("valid");
        (s.intrinsics[cam][2] - k[cam][2]).hypot(s.intrinsics[cam][3] - k[cam][3])
    }

    #[test]
    fn a_huber_loss_keeps_one_bad_hole_from_moving_the_principal_point() {
        let (object, k, c, b, mut obs) = two_camera_views();
        let mut seed = 7;
        for o in obs.iter_mut() {
            for p in o.pixels.iter_mut() {
                p.x += 0.02 * jitter(&mut seed);
                p.y += 0.02 * jitter(&mut seed);
            }
        }
        obs[3].pixels[0] += nalgebra::Vector2::new(4.0, -3.0);
        let plain = Bundle::new(&object, &obs, vec![[true; 9]; 2], vec![false, true], b.len());
        let robust = Bundle::new(&object, &obs, vec![[true; 9]; 2], vec![false, true], b.len()).with_noise(vec![0.012; 2], Some(2.0));
        let (e_plain, e_robust) = (pp_error(&plain, &k, &c, &b, 1), pp_error(&robust, &k, &c, &b, 1));
        assert!(e_robust < 0.1 * e_plain, "principal point error {e_robust} px with the Huber loss, {e_plain} px without");
    }

    #[test]
    fn weighting_by_camera_noise_keeps_the_noisy_camera_from_degrading_the_precise_one() {
        let (object, k, c, b, mut obs) = two_camera_views();
        let mut seed = 11;
        for o in obs.iter_mut() {
            let amp = if o.camera == 0 { 0.02 } else { 0.3 };
            for p in o.pixels.iter_mut() {
                p.x += amp * jitter(&mut seed);
                p.y += amp * jitter(&mut seed);
            }
        }
        let plain = Bundle::new(&object, &obs, vec![[true; 9]; 2], vec![false, true], b.len());
        let weighted = Bundle::new(&object, &obs, vec![[true; 9]; 2], vec![false, true], b.len()).with_noise(vec![0.012, 0.17], None);
        let (e_plain, e_weighted) = (pp_error(&plain, &k, &c, &b, 0), pp_error(&weighted, &k, &c, &b, 0));
        assert!(e_weighted < 0.4 * e_plain, "camera 0's principal point error {e_weighted} px weighted, {e_plain} px unweighted");
    }

    #[test]
    fn recovers_a_two_camera_rig_from_points() {
        let (object, truth_k, truth_c, boards, obs) = two_camera_views();
        let bundle = Bundle::new(&object, &obs, vec![[true; 9]; 2], vec![false, true], boards.len());
        let mut k0 = truth_k.clone();
        k0[0][0] *= 1.03;
        k0[1][1] *= 0.97;
        k0[1][4] = 0.0;
        let start = BundleState {
            intrinsics: k0,
            cam_from_ref: vec![Isometry3::identity(), Isometry3::new(Vector3::new(-0.03, 0.0, 0.0), Vector3::zeros())],
            ref_from_board: boards.iter().map(|b| exp6(&[0.01, -0.01, 0.02, 0.02, -0.01, 0.01]) * b).collect(),
        };
        let (s, rep) = solve(&bundle, start, &LmCriteria::default()).expect("valid");
        assert!(rep.cost < 1e-12, "cost {}", rep.cost);
        let d = s.cam_from_ref[1].inverse() * truth_c[1];
        assert!(d.translation.vector.norm() < 1e-6 && d.rotation.angle() < 1e-6);
        assert!((s.intrinsics[1][4] - truth_k[1][4]).abs() < 1e-6);
    }
}
