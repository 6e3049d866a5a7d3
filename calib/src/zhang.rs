//! Closed-form start: board-to-image homographies (normalised DLT), Zhang's intrinsics with the
//! principal point at the image centre and no skew (the constrained form OpenCV's
//! `initIntrinsicParams2D` uses, which is far less noise-sensitive than the full closed form),
//! and each view's board pose from its homography.

use nalgebra::{DMatrix, Isometry3, Matrix3, Point2, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

/// The homography taking board (X, Y) in metres to pixels; `None` if degenerate.
pub fn homography(object: &[Point3<f64>], pixels: &[Point2<f64>]) -> Option<Matrix3<f64>> {
    let n = object.len().min(pixels.len());
    if n < 4 {
        return None;
    }
    let norm = |pts: &[(f64, f64)]| {
        let m = pts.len() as f64;
        let (mx, my) = pts.iter().fold((0.0, 0.0), |a, p| (a.0 + p.0 / m, a.1 + p.1 / m));
        let d = pts.iter().map(|p| ((p.0 - mx).powi(2) + (p.1 - my).powi(2)).sqrt()).sum::<f64>() / m;
        let s = if d > 0.0 { std::f64::consts::SQRT_2 / d } else { 1.0 };
        Matrix3::new(s, 0.0, -s * mx, 0.0, s, -s * my, 0.0, 0.0, 1.0)
    };
    let obj: Vec<(f64, f64)> = object[..n].iter().map(|p| (p.x, p.y)).collect();
    let img: Vec<(f64, f64)> = pixels[..n].iter().map(|p| (p.x, p.y)).collect();
    let (to, ti) = (norm(&obj), norm(&img));
    let mut a = DMatrix::zeros(2 * n, 9);
    for k in 0..n {
        let o = to * Vector3::new(obj[k].0, obj[k].1, 1.0);
        let i = ti * Vector3::new(img[k].0, img[k].1, 1.0);
        let (x, y, u, v) = (o.x / o.z, o.y / o.z, i.x / i.z, i.y / i.z);
        let r0 = [x, y, 1.0, 0.0, 0.0, 0.0, -u * x, -u * y, -u];
        let r1 = [0.0, 0.0, 0.0, x, y, 1.0, -v * x, -v * y, -v];
        for c in 0..9 {
            a[(2 * k, c)] = r0[c];
            a[(2 * k + 1, c)] = r1[c];
        }
    }
    // The null vector of A: the eigenvector of AᵀA with the smallest eigenvalue.
    let ata = a.transpose() * &a;
    let eig = ata.symmetric_eigen();
    let (imin, _) = eig.eigenvalues.iter().enumerate().min_by(|a, b| a.1.total_cmp(b.1))?;
    let h = eig.eigenvectors.column(imin);
    let hn = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]);
    let hm = ti.try_inverse()? * hn * to;
    let s = hm[(2, 2)];
    (s.abs() > 1e-15).then(|| hm / s)
}

/// Focal lengths (fx, fy) from homographies with the principal point `(cx, cy)` fixed and no
/// skew: Zhang's two constraints per view, linear in (1/fx², 1/fy²).
pub fn focal_from_homographies(hs: &[Matrix3<f64>], cx: f64, cy: f64) -> Option<(f64, f64)> {
    let mut a = nalgebra::DMatrix::zeros(2 * hs.len(), 2);
    let mut b = nalgebra::DVector::zeros(2 * hs.len());
    for (k, h) in hs.iter().enumerate() {
        // Shift the principal point to the origin.
        let t = Matrix3::new(1.0, 0.0, -cx, 0.0, 1.0, -cy, 0.0, 0.0, 1.0) * h;
        let (h1, h2) = (t.column(0), t.column(1));
        // h1ᵀ ω h2 = 0 and h1ᵀ ω h1 = h2ᵀ ω h2 with ω = diag(1/fx², 1/fy², 1).
        a[(2 * k, 0)] = h1[0] * h2[0];
        a[(2 * k, 1)] = h1[1] * h2[1];
        b[2 * k] = -h1[2] * h2[2];
        a[(2 * k + 1, 0)] = h1[0] * h1[0] - h2[0] * h2[0];
        a[(2 * k + 1, 1)] = h1[1] * h1[1] - h2[1] * h2[1];
        b[2 * k + 1] = -(h1[2] * h1[2] - h2[2] * h2[2]);
    }
    let x = a.clone().svd(true, true).solve(&b, 1e-18).ok()?;
    (x[0] > 0.0 && x[1] > 0.0).then(|| (1.0 / x[0].sqrt(), 1.0 / x[1].sqrt()))
}

/// The board pose (`cam_from_board`) from a homography and the camera matrix.
pub fn pose_from_homography(h: &Matrix3<f64>, k: &Matrix3<f64>) -> Option<Isometry3<f64>> {
    let m = k.try_inverse()? * h;
    let lambda = 1.0 / m.column(0).norm();
    let mut r1 = m.column(0) * lambda;
    let mut r2 = m.column(1) * lambda;
    let mut t = m.column(2) * lambda;
    if t.z < 0.0 {
        r1 = -r1;
        r2 = -r2;
        t = -t;
    }
    let r3 = r1.cross(&r2);
    let r = Matrix3::from_columns(&[r1.into_owned(), r2.into_owned(), r3]);
    let svd = r.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let mut rot = u * vt;
    if rot.determinant() < 0.0 {
        rot = -rot;
    }
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(rot));
    Some(Isometry3::from_parts(Translation3::from(Vector3::new(t[0], t[1], t[2])), q))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_focal_and_pose_from_ideal_views() {
        let k = Matrix3::new(520.0, 0.0, 320.0, 0.0, 515.0, 240.0, 0.0, 0.0, 1.0);
        let obj = sensors::Board::default().object_points();
        let mut hs = Vec::new();
        let mut poses = Vec::new();
        for v in 0..5 {
            let a = v as f64;
            let pose = Isometry3::new(Vector3::new(-0.05, -0.15, 0.7), Vector3::new(0.3 * a.cos(), 0.3 * a.sin(), 0.1));
            let px: Vec<Point2<f64>> = obj
                .iter()
                .map(|p| {
                    let q = k * (pose * p).coords;
                    Point2::new(q.x / q.z, q.y / q.z)
                })
                .collect();
            hs.push(homography(&obj, &px).expect("h"));
            poses.push(pose);
        }
        let (fx, fy) = focal_from_homographies(&hs, 320.0, 240.0).expect("focal");
        assert!((fx - 520.0).abs() < 1e-4 && (fy - 515.0).abs() < 1e-4, "{fx} {fy}");
        let p = pose_from_homography(&hs[2], &k).expect("pose");
        let d = p.inverse() * poses[2];
        assert!(d.translation.vector.norm() < 1e-6 && d.rotation.angle() < 1e-6);
    }
}
