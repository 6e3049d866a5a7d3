//! Trajectories of the rig (world_from_rgb per stamp) in TUM format, and their accuracy:
//! absolute trajectory error after a rigid Umeyama alignment (no scale) and relative pose error.

use std::path::Path;

use nalgebra::{Isometry3, Matrix3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};

use crate::error::{Result, SensorError};
use crate::stamp::Stamp;

/// A timed sequence of rig poses, `world_from_rgb`, metres.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Trajectory {
    /// Stamps, one per pose, increasing.
    pub stamps: Vec<Stamp>,
    /// Poses mapping the RGB camera frame into the world.
    pub world_from_rgb: Vec<Isometry3<f64>>,
}

impl Trajectory {
    /// Appends one pose.
    pub fn push(&mut self, stamp: Stamp, world_from_rgb: Isometry3<f64>) {
        self.stamps.push(stamp);
        self.world_from_rgb.push(world_from_rgb);
    }

    /// Number of poses.
    pub fn len(&self) -> usize {
        self.stamps.len()
    }

    /// Whether the trajectory has no pose.
    pub fn is_empty(&self) -> bool {
        self.stamps.is_empty()
    }

    /// The TUM text: one `stamp tx ty tz qx qy qz qw` line per pose (stamp in seconds).
    pub fn to_tum(&self) -> String {
        let mut s = String::with_capacity(self.len() * 96);
        for (t, p) in self.stamps.iter().zip(&self.world_from_rgb) {
            let v = p.translation.vector;
            let q = p.rotation.quaternion();
            s += &format!("{:.9} {:.9} {:.9} {:.9} {:.9} {:.9} {:.9} {:.9}\n", t.secs(), v.x, v.y, v.z, q.i, q.j, q.k, q.w);
        }
        s
    }

    /// Parses TUM text (`#` comments and blank lines ignored; tabs or spaces); `file` names it in errors.
    pub fn from_tum(text: &str, file: &str) -> Result<Self> {
        let mut traj = Trajectory::default();
        for (n, line) in text.lines().enumerate() {
            let line = line.trim();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            let vals: std::result::Result<Vec<f64>, _> = line.split_whitespace().map(str::parse::<f64>).collect();
            let vals = vals.map_err(|e| SensorError::field(file, format!("line {}", n + 1), e.to_string()))?;
            if vals.len() != 8 {
                return Err(SensorError::field(
                    file,
                    format!("line {}", n + 1),
                    format!("expected 8 numbers (stamp tx ty tz qx qy qz qw), got {}", vals.len()),
                ));
            }
            let q = Quaternion::new(vals[7], vals[4], vals[5], vals[6]);
            if !(q.norm() > 0.5 && q.norm() < 1.5) || vals.iter().any(|v| !v.is_finite()) {
                return Err(SensorError::field(file, format!("line {}", n + 1), "quaternion is not unit length or values are not finite"));
            }
            let pose = Isometry3::from_parts(Translation3::new(vals[1], vals[2], vals[3]), UnitQuaternion::from_quaternion(q));
            traj.push(Stamp::from_secs(vals[0]), pose);
        }
        Ok(traj)
    }

    /// Reads a TUM trajectory file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| SensorError::io(path, e))?;
        Self::from_tum(&text, &path.display().to_string())
    }

    /// Writes the TUM trajectory file atomically.
    pub fn save(&self, path: &Path) -> Result<()> {
        crate::fsutil::write_atomic(path, self.to_tum().as_bytes())
    }

    /// The pose nearest in time to `stamp` within `tol_s` seconds, if any.
    pub fn nearest(&self, stamp: Stamp, tol_s: f64) -> Option<(usize, &Isometry3<f64>)> {
        let i = self.stamps.partition_point(|s| *s < stamp);
        let cands = [i.checked_sub(1), (i < self.len()).then_some(i)];
        cands
            .into_iter()
            .flatten()
            .map(|j| (j, self.stamps[j].secs_since(stamp).abs()))
            .filter(|&(_, d)| d <= tol_s)
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(j, _)| (j, &self.world_from_rgb[j]))
    }
}

/// Accuracy of an estimated trajectory against ground truth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrajectoryError {
    /// Number of poses matched by stamp.
    pub matched: usize,
    /// Absolute trajectory error, RMSE of positions after rigid alignment, metres.
    pub ate_rmse_m: f64,
    /// Largest position error after alignment, metres.
    pub ate_max_m: f64,
    /// Relative pose error between consecutive matched poses: translation RMSE, metres.
    pub rpe_trans_rmse_m: f64,
    /// Relative pose error between consecutive matched poses: rotation RMSE, degrees.
    pub rpe_rot_rmse_deg: f64,
}

/// Poses of `est` and `gt` matched by stamp within `tol_s` seconds.
fn matched(est: &Trajectory, gt: &Trajectory, tol_s: f64) -> Vec<(Isometry3<f64>, Isometry3<f64>)> {
    est.stamps.iter().zip(&est.world_from_rgb).filter_map(|(s, e)| gt.nearest(*s, tol_s).map(|(_, g)| (*e, *g))).collect()
}

fn positions(pairs: &[(Isometry3<f64>, Isometry3<f64>)]) -> (Vec<Point3<f64>>, Vec<Point3<f64>>) {
    pairs.iter().map(|(e, g)| (Point3::from(e.translation.vector), Point3::from(g.translation.vector))).unzip()
}

/// The rigid transform `gt_world_from_est_world` that best aligns `est` with `gt` (Umeyama over
/// positions matched within `tol_s` seconds); `None` with fewer than 3 matches.
pub fn alignment(est: &Trajectory, gt: &Trajectory, tol_s: f64) -> Option<Isometry3<f64>> {
    let pairs = matched(est, gt, tol_s);
    if pairs.len() < 3 {
        return None;
    }
    let (a, b) = positions(&pairs);
    Some(umeyama_rigid(&a, &b))
}

/// Compares `est` with `gt`, matching stamps within `tol_s` seconds; `None` with fewer than 3 matches.
pub fn evaluate(est: &Trajectory, gt: &Trajectory, tol_s: f64) -> Option<TrajectoryError> {
    let finite = |p: &Isometry3<f64>| p.translation.vector.iter().chain(p.rotation.coords.iter()).all(|v| v.is_finite());
    // A non-finite pose would stall the SVD; such poses are left out.
    let pairs: Vec<_> = matched(est, gt, tol_s).into_iter().filter(|(e, g)| finite(e) && finite(g)).collect();
    if pairs.len() < 3 {
        return None;
    }
    let (a, b) = positions(&pairs);
    let gt_from_est = umeyama_rigid(&a, &b);
    let errs: Vec<f64> = a.iter().zip(&b).map(|(p, q)| (gt_from_est * p - q).norm()).collect();
    let ate_rmse_m = (errs.iter().map(|e| e * e).sum::<f64>() / errs.len() as f64).sqrt();
    let ate_max_m = errs.iter().cloned().fold(0.0, f64::max);
    let (mut st, mut sr) = (0.0, 0.0);
    for w in pairs.windows(2) {
        let de = w[0].0.inverse() * w[1].0;
        let dg = w[0].1.inverse() * w[1].1;
        let d = dg.inverse() * de;
        st += d.translation.vector.norm_squared();
        sr += d.rotation.angle().to_degrees().powi(2);
    }
    let n = (pairs.len() - 1) as f64;
    Some(TrajectoryError {
        matched: pairs.len(),
        ate_rmse_m,
        ate_max_m,
        rpe_trans_rmse_m: (st / n).sqrt(),
        rpe_rot_rmse_deg: (sr / n).sqrt(),
    })
}

/// The rigid transform `b_from_a` minimising Σ|T a_i - b_i|² (Umeyama 1991, scale fixed to 1).
pub fn umeyama_rigid(a: &[Point3<f64>], b: &[Point3<f64>]) -> Isometry3<f64> {
    let n = a.len().max(1) as f64;
    let ca = a.iter().fold(Vector3::zeros(), |s, p| s + p.coords) / n;
    let cb = b.iter().fold(Vector3::zeros(), |s, p| s + p.coords) / n;
    let mut cov = Matrix3::zeros();
    for (p, q) in a.iter().zip(b) {
        cov += (q.coords - cb) * (p.coords - ca).transpose();
    }
    let svd = cov.svd(true, true);
    let (Some(u), Some(vt)) = (svd.u, svd.v_t) else { return Isometry3::identity() };
    let mut s = Matrix3::identity();
    if (u * vt).determinant() < 0.0 {
        s[(2, 2)] = -1.0;
    }
    let r = u * s * vt;
    let rot = UnitQuaternion::from_matrix(&r);
    let t = cb - rot * ca;
    Isometry3::from_parts(Translation3::from(t), rot)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn walk(n: usize) -> Trajectory {
        let mut t = Trajectory::default();
        for i in 0..n {
            let a = i as f64 * 0.05;
            t.push(
                Stamp::from_secs(100.0 + i as f64 / 30.0),
                Isometry3::new(Vector3::new(a.cos(), a.sin(), 0.1 * a), Vector3::new(0.0, a, 0.02 * a)),
            );
        }
        t
    }

    #[test]
    fn tum_round_trip() {
        let t = walk(20);
        let back = Trajectory::from_tum(&t.to_tum(), "mem").expect("parses");
        assert_eq!(back.len(), 20);
        for (p, q) in t.world_from_rgb.iter().zip(&back.world_from_rgb) {
            assert!((p.inverse() * q).translation.vector.norm() < 1e-8);
        }
        assert!(Trajectory::from_tum("1 2 3", "x.tum").unwrap_err().to_string().contains("line 1"));
    }

    #[test]
    fn ate_is_zero_for_a_rigidly_moved_copy_and_sees_noise() {
        let gt = walk(50);
        let mut est = gt.clone();
        let off = Isometry3::new(Vector3::new(1.0, -2.0, 0.5), Vector3::new(0.3, 0.1, -0.2));
        for p in &mut est.world_from_rgb {
            *p = off * *p;
        }
        let e = evaluate(&est, &gt, 0.001).expect("matches");
        assert_eq!(e.matched, 50);
        assert!(e.ate_rmse_m < 1e-9 && e.rpe_trans_rmse_m < 1e-9, "{e:?}");
        est.world_from_rgb[10].translation.vector.x += 0.01;
        let e = evaluate(&est, &gt, 0.001).expect("matches");
        assert!(e.ate_rmse_m > 1e-4);
    }

    #[test]
    fn non_finite_poses_are_left_out_of_the_scores() {
        let gt = walk(30);
        let mut est = gt.clone();
        est.world_from_rgb[7].translation.vector.x = f64::NAN;
        est.world_from_rgb[8].translation.vector.y = f64::INFINITY;
        let e = evaluate(&est, &gt, 0.001).expect("matches");
        assert_eq!(e.matched, 28);
        assert!(e.ate_rmse_m < 1e-9, "{e:?}");
    }
}
