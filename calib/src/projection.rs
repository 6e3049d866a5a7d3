//! The pinhole + plumb_bob projection with its analytic Jacobians, as the optimiser needs them.
//!
//! Intrinsics are packed as `[fx, fy, cx, cy, k1, k2, p1, p2, k3]` (pixels, dimensionless), the
//! same model as [`sensors::PinholeCamera`] and OpenCV's `projectPoints`.

use nalgebra::{Matrix2x3, Point2, SMatrix, Vector3};
use sensors::PinholeCamera;

/// Packed intrinsics `[fx, fy, cx, cy, k1, k2, p1, p2, k3]`.
pub type Intrinsics = [f64; 9];
/// Names of the packed intrinsics, in order.
pub const INTRINSIC_NAMES: [&str; 9] = ["fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3"];

/// Packs a camera's intrinsics.
pub fn pack(c: &PinholeCamera) -> Intrinsics {
    let [k1, k2, p1, p2, k3] = c.distortion;
    [c.fx, c.fy, c.cx, c.cy, k1, k2, p1, p2, k3]
}

/// Unpacks intrinsics into a camera of the given image size.
pub fn unpack(k: &Intrinsics, width: u32, height: u32) -> PinholeCamera {
    PinholeCamera { width, height, fx: k[0], fy: k[1], cx: k[2], cy: k[3], distortion: [k[4], k[5], k[6], k[7], k[8]] }
}

/// A projected point with the Jacobians of the pixel with respect to the intrinsics and to the
/// point in the camera frame.
pub struct Projection {
    /// The pixel.
    pub uv: Point2<f64>,
    /// d pixel / d intrinsics (2x9).
    pub d_intrinsics: SMatrix<f64, 2, 9>,
    /// d pixel / d point in the camera frame (2x3, per metre).
    pub d_point: Matrix2x3<f64>,
}

/// Projects a point in the camera frame (metres); `None` behind or too close to the camera.
pub fn project(k: &Intrinsics, p: &Vector3<f64>) -> Option<Projection> {
    if p.z <= 1e-6 {
        return None;
    }
    let [fx, fy, cx, cy, k1, k2, p1, p2, k3] = *k;
    let (x, y) = (p.x / p.z, p.y / p.z);
    let r2 = x * x + y * y;
    let (r4, r6) = (r2 * r2, r2 * r2 * r2);
    let radial = 1.0 + k1 * r2 + k2 * r4 + k3 * r6;
    let dx = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
    let dy = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
    let uv = Point2::new(fx * dx + cx, fy * dy + cy);

    let mut d_intrinsics = SMatrix::<f64, 2, 9>::zeros();
    d_intrinsics[(0, 0)] = dx;
    d_intrinsics[(1, 1)] = dy;
    d_intrinsics[(0, 2)] = 1.0;
    d_intrinsics[(1, 3)] = 1.0;
    let ddist = [[x * r2, y * r2], [x * r4, y * r4], [2.0 * x * y, r2 + 2.0 * y * y], [r2 + 2.0 * x * x, 2.0 * x * y], [x * r6, y * r6]];
    for (i, d) in ddist.iter().enumerate() {
        d_intrinsics[(0, 4 + i)] = fx * d[0];
        d_intrinsics[(1, 4 + i)] = fy * d[1];
    }
    // d distorted / d normalised, then d normalised / d point.
    let drad = k1 + 2.0 * k2 * r2 + 3.0 * k3 * r4;
    let a = radial + 2.0 * x * x * drad + 2.0 * p1 * y + 6.0 * p2 * x;
    let b = 2.0 * x * y * drad + 2.0 * p1 * x + 2.0 * p2 * y;
    let d = radial + 2.0 * y * y * drad + 6.0 * p1 * y + 2.0 * p2 * x;
    let iz = 1.0 / p.z;
    let dn = Matrix2x3::new(iz, 0.0, -x * iz, 0.0, iz, -y * iz);
    let dd = nalgebra::Matrix2::new(fx * a, fx * b, fy * b, fy * d);
    Some(Projection { uv, d_intrinsics, d_point: dd * dn })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_the_camera_and_finite_differences() {
        let k: Intrinsics = [500.0, 505.0, 320.0, 240.0, 0.1, -0.2, 0.001, -0.002, 0.05];
        let p = Vector3::new(0.21, -0.13, 0.8);
        let cam = unpack(&k, 640, 480);
        let pr = project(&k, &p).expect("in front");
        let want = cam.project(&nalgebra::Point3::from(p)).expect("in front");
        assert!((pr.uv - want).norm() < 1e-9);
        let h = 1e-7;
        for i in 0..9 {
            let mut k2 = k;
            k2[i] += h;
            let num = (project(&k2, &p).expect("ok").uv - pr.uv) / h;
            assert!((num - pr.d_intrinsics.column(i)).norm() < 1e-3 * (1.0 + num.norm()), "intrinsic {i}");
        }
        for i in 0..3 {
            let mut p2 = p;
            p2[i] += h;
            let num = (project(&k, &p2).expect("ok").uv - pr.uv) / h;
            assert!((num - pr.d_point.column(i)).norm() < 1e-3 * (1.0 + num.norm()), "point {i}");
        }
    }
}
