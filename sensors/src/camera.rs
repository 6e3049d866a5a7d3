//! The pinhole camera with OpenCV's radial-tangential ("plumb_bob") distortion.
//!
//! Conventions: ROS optical frame (z forward, x right, y down), pixel centres at integer
//! coordinates (OpenCV's convention), distortion `[k1, k2, p1, p2, k3]` applied to normalised
//! image coordinates `(x/z, y/z)` exactly as `cv::projectPoints` does.

use nalgebra::{Matrix2, Matrix3, Point2, Point3, Vector2, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::{Result, SensorError};

/// OpenCV's plumb_bob distortion coefficients `[k1, k2, p1, p2, k3]` (dimensionless).
pub type Distortion = [f64; 5];

/// Iterations of the Newton inverse of the distortion (converges in 3-6 on real lenses).
const UNDISTORT_MAX_ITERS: usize = 30;
/// Stop when the distortion residual is below this in normalised units (~1e-7 px at f = 500 px).
const UNDISTORT_TOL: f64 = 1e-12;

/// A pinhole camera: image size in pixels, focal lengths and principal point in pixels, and
/// plumb_bob distortion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PinholeCamera {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Focal length along x in pixels.
    pub fx: f64,
    /// Focal length along y in pixels.
    pub fy: f64,
    /// Principal point x in pixels.
    pub cx: f64,
    /// Principal point y in pixels.
    pub cy: f64,
    /// Distortion `[k1, k2, p1, p2, k3]`.
    pub distortion: Distortion,
}

impl PinholeCamera {
    /// A camera without distortion.
    pub fn ideal(width: u32, height: u32, fx: f64, fy: f64, cx: f64, cy: f64) -> Self {
        PinholeCamera { width, height, fx, fy, cx, cy, distortion: [0.0; 5] }
    }

    /// A distortion-free camera with square pixels, centred, with horizontal field of view `hfov_rad`.
    pub fn from_hfov(width: u32, height: u32, hfov_rad: f64) -> Self {
        let f = width as f64 / 2.0 / (hfov_rad / 2.0).tan();
        Self::ideal(width, height, f, f, (width as f64 - 1.0) / 2.0, (height as f64 - 1.0) / 2.0)
    }

    /// This camera with the given distortion.
    pub fn with_distortion(mut self, distortion: Distortion) -> Self {
        self.distortion = distortion;
        self
    }

    /// The 3x3 camera matrix K.
    pub fn k(&self) -> Matrix3<f64> {
        Matrix3::new(self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0)
    }

    /// Whether the camera has any non-zero distortion coefficient.
    pub fn is_distorted(&self) -> bool {
        self.distortion.iter().any(|&d| d != 0.0)
    }

    /// Checks that the intrinsics make sense; `file` and `prefix` name the fields in errors.
    pub fn validate(&self, file: &str, prefix: &str) -> Result<()> {
        let bad = |f: &str, why: String| Err(SensorError::field(file, format!("{prefix}.{f}"), why));
        if self.width == 0 || self.height == 0 {
            return bad("width", format!("image size {}x{} must be positive", self.width, self.height));
        }
        for (name, v) in [("fx", self.fx), ("fy", self.fy)] {
            if !(v.is_finite() && v > 0.0) {
                return bad(name, format!("focal length must be a positive number of pixels, got {v}"));
            }
        }
        for (name, v, lim) in [("cx", self.cx, self.width), ("cy", self.cy, self.height)] {
            if !v.is_finite() || v < -(lim as f64) || v > 2.0 * lim as f64 {
                return bad(name, format!("principal point {v} is far outside the {lim}-pixel image"));
            }
        }
        if let Some(i) = self.distortion.iter().position(|d| !d.is_finite()) {
            return bad("distortion", format!("coefficient {i} is not finite"));
        }
        Ok(())
    }

    /// Applies the plumb_bob distortion to normalised coordinates `(x/z, y/z)`.
    pub fn distort(&self, xn: Vector2<f64>) -> Vector2<f64> {
        let [k1, k2, p1, p2, k3] = self.distortion;
        let (x, y) = (xn.x, xn.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        Vector2::new(x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x), y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y)
    }

    /// The Jacobian of [`Self::distort`] with respect to the normalised coordinates.
    pub fn distort_jacobian(&self, xn: Vector2<f64>) -> Matrix2<f64> {
        let [k1, k2, p1, p2, k3] = self.distortion;
        let (x, y) = (xn.x, xn.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        let dradial_dr2 = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2);
        Matrix2::new(
            radial + 2.0 * x * x * dradial_dr2 + 2.0 * p1 * y + 6.0 * p2 * x,
            2.0 * x * y * dradial_dr2 + 2.0 * p1 * x + 2.0 * p2 * y,
            2.0 * x * y * dradial_dr2 + 2.0 * p1 * x + 2.0 * p2 * y,
            radial + 2.0 * y * y * dradial_dr2 + 6.0 * p1 * y + 2.0 * p2 * x,
        )
    }

    /// Inverts [`Self::distort`] by Newton's method: distorted normalised coordinates to ideal ones.
    pub fn undistort(&self, xd: Vector2<f64>) -> Vector2<f64> {
        if !self.is_distorted() {
            return xd;
        }
        let mut xn = xd;
        for _ in 0..UNDISTORT_MAX_ITERS {
            let r = self.distort(xn) - xd;
            if r.norm_squared() < UNDISTORT_TOL * UNDISTORT_TOL {
                break;
            }
            let step = match self.distort_jacobian(xn).try_inverse() {
                Some(j_inv) => j_inv * r,
                None => r, // fixed-point step where the Jacobian is singular
            };
            xn -= step;
        }
        xn
    }

    /// Normalised (undistorted) coordinates to a pixel, applying distortion.
    pub fn normalized_to_pixel(&self, xn: Vector2<f64>) -> Point2<f64> {
        let d = self.distort(xn);
        Point2::new(self.fx * d.x + self.cx, self.fy * d.y + self.cy)
    }

    /// A pixel to undistorted normalised coordinates `(x/z, y/z)`.
    pub fn pixel_to_normalized(&self, uv: Point2<f64>) -> Vector2<f64> {
        self.undistort(Vector2::new((uv.x - self.cx) / self.fx, (uv.y - self.cy) / self.fy))
    }

    /// Projects a point in this camera's frame (metres) to a pixel; `None` behind the camera.
    pub fn project(&self, p: &Point3<f64>) -> Option<Point2<f64>> {
        if p.z <= 0.0 {
            return None;
        }
        Some(self.normalized_to_pixel(Vector2::new(p.x / p.z, p.y / p.z)))
    }

    /// The point at depth `z` metres (along the optical axis) seen at pixel `uv` (the paper's eq. 1).
    pub fn unproject(&self, uv: Point2<f64>, z: f64) -> Point3<f64> {
        let xn = self.pixel_to_normalized(uv);
        Point3::new(xn.x * z, xn.y * z, z)
    }

    /// The unit-length viewing ray through pixel `uv`, in the camera frame.
    pub fn ray(&self, uv: Point2<f64>) -> Vector3<f64> {
        let xn = self.pixel_to_normalized(uv);
        Vector3::new(xn.x, xn.y, 1.0).normalize()
    }

    /// Whether a pixel position lies inside the image (with pixel centres at integers).
    pub fn contains(&self, uv: Point2<f64>) -> bool {
        uv.x >= -0.5 && uv.y >= -0.5 && uv.x < self.width as f64 - 0.5 && uv.y < self.height as f64 - 0.5
    }

    /// The precomputed undistortion of every pixel of this camera.
    pub fn undistort_lut(&self) -> UndistortLut {
        UndistortLut::new(self)
    }
}

/// Per-pixel undistorted normalised coordinates `(x/z, y/z)` of a camera, row-major, so that a
/// depth image unprojects with one multiply per pixel.
#[derive(Debug, Clone)]
pub struct UndistortLut {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// `[x/z, y/z]` for pixel (u, v) at index `v * width + u`.
    pub normalized: Vec<[f32; 2]>,
}

impl UndistortLut {
    /// Computes the lookup for every pixel of `camera`.
    pub fn new(camera: &PinholeCamera) -> Self {
        let (w, h) = (camera.width as usize, camera.height as usize);
        let mut normalized = Vec::with_capacity(w * h);
        for v in 0..h {
            for u in 0..w {
                let xn = camera.pixel_to_normalized(Point2::new(u as f64, v as f64));
                normalized.push([xn.x as f32, xn.y as f32]);
            }
        }
        UndistortLut { width: camera.width, height: camera.height, normalized }
    }

    /// The point at depth `z` metres seen at pixel (u, v), in the camera frame.
    #[inline]
    pub fn unproject(&self, u: usize, v: usize, z: f32) -> [f32; 3] {
        let [x, y] = self.normalized[v * self.width as usize + u];
        [x * z, y * z, z]
    }
}

/// Remap table that undistorts whole images: for each pixel of the ideal (undistorted) image
/// with the same K, the position in the distorted source image to sample.
#[derive(Debug, Clone)]
pub struct UndistortMap {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Source pixel `[u, v]` for each destination pixel, row-major.
    pub source: Vec<[f32; 2]>,
}

impl UndistortMap {
    /// Builds the map for `camera` (the equivalent of `cv::initUndistortRectifyMap` with R = I, P = K).
    pub fn new(camera: &PinholeCamera) -> Self {
        let (w, h) = (camera.width as usize, camera.height as usize);
        let mut source = Vec::with_capacity(w * h);
        for v in 0..h {
            for u in 0..w {
                let xn = Vector2::new((u as f64 - camera.cx) / camera.fx, (v as f64 - camera.cy) / camera.fy);
                let p = camera.normalized_to_pixel(xn);
                source.push([p.x as f32, p.y as f32]);
            }
        }
        UndistortMap { width: camera.width, height: camera.height, source }
    }

    /// Undistorts a single-channel `f32` image by bilinear sampling (NaN outside the source).
    pub fn apply(&self, src: &crate::frames::Image<f32>) -> crate::frames::Image<f32> {
        let data = self.source.iter().map(|&[u, v]| src.bilinear(u, v).unwrap_or(f32::NAN)).collect();
        crate::frames::Image { width: self.width, height: self.height, data }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn d435_like() -> PinholeCamera {
        PinholeCamera::ideal(640, 480, 615.0, 615.5, 321.3, 238.7).with_distortion([0.12, -0.25, 0.001, -0.0007, 0.09])
    }

    fn lepton_like() -> PinholeCamera {
        PinholeCamera::ideal(160, 120, 147.0, 147.2, 80.4, 59.1).with_distortion([-0.31, 0.12, 0.0015, 0.002, -0.02])
    }

    #[test]
    fn undistort_inverts_distort_to_1e4_px_over_the_whole_image() {
        for cam in [d435_like(), lepton_like()] {
            let mut worst = 0.0f64;
            for v in (0..cam.height).step_by(3) {
                for u in (0..cam.width).step_by(3) {
                    let px = Point2::new(u as f64, v as f64);
                    let back = cam.normalized_to_pixel(cam.pixel_to_normalized(px));
                    worst = worst.max((back - px).norm());
                }
            }
            assert!(worst < 1e-4, "worst round trip {worst} px");
        }
    }

    #[test]
    fn project_unproject_round_trip() {
        let cam = d435_like();
        let p = Point3::new(0.31, -0.22, 1.7);
        let uv = cam.project(&p).expect("in front");
        let back = cam.unproject(uv, p.z);
        assert!((back - p).norm() < 1e-9);
        assert!(cam.project(&Point3::new(0.0, 0.0, -1.0)).is_none());
    }

    #[test]
    fn distortion_matches_opencv_reference_values() {
        // cv2.projectPoints([[0.3,-0.2,1.0]], 0, 0, K=I, D=[0.1,-0.05,0.001,0.002,0.01]) -> (0.3123318, -0.2082752)
        let cam = PinholeCamera::ideal(1, 1, 1.0, 1.0, 0.0, 0.0).with_distortion([0.1, -0.05, 0.001, 0.002, 0.01]);
        let d = cam.distort(Vector2::new(0.3, -0.2));
        let r2: f64 = 0.13;
        let radial = 1.0 + 0.1 * r2 - 0.05 * r2 * r2 + 0.01 * r2 * r2 * r2;
        let ex = 0.3 * radial + 2.0 * 0.001 * 0.3 * -0.2 + 0.002 * (r2 + 2.0 * 0.09);
        let ey = -0.2 * radial + 0.001 * (r2 + 2.0 * 0.04) + 2.0 * 0.002 * 0.3 * -0.2;
        assert!((d.x - ex).abs() < 1e-15 && (d.y - ey).abs() < 1e-15);
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let cam = lepton_like();
        let x = Vector2::new(0.21, -0.17);
        let j = cam.distort_jacobian(x);
        let h = 1e-7;
        for c in 0..2 {
            let mut dx = Vector2::zeros();
            dx[c] = h;
            let num = (cam.distort(x + dx) - cam.distort(x - dx)) / (2.0 * h);
            assert!((num - j.column(c)).norm() < 1e-6);
        }
    }

    #[test]
    fn lut_agrees_with_unproject() {
        let cam = lepton_like();
        let lut = cam.undistort_lut();
        let p = lut.unproject(13, 101, 2.0);
        let q = cam.unproject(Point2::new(13.0, 101.0), 2.0);
        assert!((p[0] as f64 - q.x).abs() < 1e-5 && (p[1] as f64 - q.y).abs() < 1e-5);
    }

    #[test]
    fn validate_names_the_field() {
        let mut cam = d435_like();
        cam.fx = -3.0;
        let e = cam.validate("rig.json", "cameras.rgb").unwrap_err().to_string();
        assert!(e.contains("cameras.rgb.fx"), "{e}");
    }
}
