//! The paper's eqs. 1-3 in f32: points of the RGB frame mapped into a thermal or UV camera
//! (`p_cam = cam_from_rgb * p_rgb`), projected with that camera's distortion, and its image
//! sampled bilinearly at its own resolution.

use nalgebra::{Isometry3, Point2};
use sensors::PinholeCamera;

/// Margin on the image-corner radius beyond which the distortion polynomial is not trusted
/// (it folds back far outside the calibrated field of view).
const FOV_MARGIN: f64 = 1.3;

/// A camera of the rig ready for fast projection of RGB-frame points (f32, row-major rigid map).
#[derive(Debug, Clone, Copy)]
pub struct TargetCamera {
    /// Image width in pixels.
    pub width: usize,
    /// Image height in pixels.
    pub height: usize,
    fx: f32,
    fy: f32,
    cx: f32,
    cy: f32,
    k: [f32; 5],
    /// Largest squared normalised radius a projected point may have.
    r2_max: f32,
    /// Rotation rows and translation of cam_from_rgb (metres).
    r: [[f32; 3]; 3],
    t: [f32; 3],
    /// Width and height as f32, and the outermost pixel centres (width - 1, height - 1).
    wf: f32,
    hf: f32,
    umax: f32,
    vmax: f32,
}

/// Footprint code of a point a camera cannot sample (see [`TargetCamera::project_row`]).
pub const NOT_IN_VIEW: u32 = u32::MAX;
/// Bound on a target image's padded size, (width + 1) * (height + 1) pixels: its indices are
/// carried exactly in f32 and fit a footprint code.
pub const MAX_TARGET_PIXELS: usize = 1 << 23;

/// One RGB row projected into a target camera by [`TargetCamera::project_row`]: per point the
/// footprint code (the top-left pixel's index `v * (width + 1) + u` in the camera's padded
/// layout, [`NOT_IN_VIEW`] if not sampleable),
/// the nearest-pixel index for the z-buffer splat ([`NOT_IN_VIEW`] if outside), the bilinear
/// weights a, b and the depth z along the camera's axis (metres).
#[derive(Debug)]
pub struct ProjectedRow<'a> {
    /// Footprint codes.
    pub code: &'a mut [u32],
    /// Nearest-pixel indices.
    pub splat: &'a mut [u32],
    /// Weight of the right column.
    pub a: &'a mut [f32],
    /// Weight of the lower row.
    pub b: &'a mut [f32],
    /// Depth along the camera's optical axis, metres (meaningless where both the code and the
    /// splat index are [`NOT_IN_VIEW`]).
    pub z: &'a mut [f32],
}

impl TargetCamera {
    /// A target camera with intrinsics `camera` sitting at `cam_from_rgb`.
    pub fn new(camera: &PinholeCamera, cam_from_rgb: &Isometry3<f64>) -> Self {
        let (w, h) = (camera.width as f64, camera.height as f64);
        let r2_max = [(-0.5, -0.5), (w - 0.5, -0.5), (-0.5, h - 0.5), (w - 0.5, h - 0.5)]
            .iter()
            .map(|&(u, v)| camera.pixel_to_normalized(Point2::new(u, v)).norm_squared())
            .fold(0.0f64, f64::max)
            * FOV_MARGIN
            * FOV_MARGIN;
        let mut c = TargetCamera {
            width: camera.width as usize,
            height: camera.height as usize,
            fx: camera.fx as f32,
            fy: camera.fy as f32,
            cx: camera.cx as f32,
            cy: camera.cy as f32,
            k: camera.distortion.map(|d| d as f32),
            r2_max: r2_max as f32,
            r: [[0.0; 3]; 3],
            t: [0.0; 3],
            wf: camera.width as f32,
            hf: camera.height as f32,
            umax: camera.width.saturating_sub(1) as f32,
            vmax: camera.height.saturating_sub(1) as f32,
        };
        c.set_pose(cam_from_rgb);
        c
    }

    /// Row stride of the footprint codes (the padded layout): width + 1 pixels.
    pub fn stride(&self) -> usize {
        self.width + 1
    }

    /// Replaces cam_from_rgb (e.g. with motion compensation folded in).
    pub fn set_pose(&mut self, cam_from_rgb: &Isometry3<f64>) {
        let m = cam_from_rgb.to_homogeneous();
        for i in 0..3 {
            for j in 0..3 {
                self.r[i][j] = m[(i, j)] as f32;
            }
            self.t[i] = m[(i, 3)] as f32;
        }
    }

    /// Projects a point of the RGB frame (metres) to `[u, v, z]`: the pixel in this camera (with
    /// distortion) and the depth along its optical axis; `None` behind the camera or outside the
    /// trusted field of view.
    #[inline(always)]
    pub fn project(&self, p: [f32; 3]) -> Option<[f32; 3]> {
        match self.project_unmasked(p) {
            (q, true) => Some(q),
            _ => None,
        }
    }

    /// [`Self::project`] without branches: `[u, v, z]`, or NaN in all three where `project`
    /// gives `None` (also for a NaN point), so that a row of points projects in a tight loop.
    #[inline(always)]
    pub fn project_or_nan(&self, p: [f32; 3]) -> [f32; 3] {
        match self.project_unmasked(p) {
            (q, true) => q,
            _ => [f32::NAN; 3],
        }
    }

    /// The projection `[u, v, z]` of [`Self::project`] and whether it is valid (in front of the
    /// camera and inside the trusted field of view); the values are meaningless when it is not.
    #[inline(always)]
    fn project_unmasked(&self, p: [f32; 3]) -> ([f32; 3], bool) {
        // Eq. 2 and the distortion by fused multiply-adds (one rounding each, fewer operations
        // and shorter dependency chains), the same in every SIMD path (`simd`).
        let (x, y, z) = (self.axis(0, p), self.axis(1, p), self.axis(2, p));
        let iz = 1.0 / z;
        let (xn, yn) = (x * iz, y * iz);
        let r2 = xn.mul_add(xn, yn * yn);
        let [k1, k2, p1, p2, k3] = self.k;
        let radial = r2.mul_add(r2.mul_add(r2.mul_add(k3, k2), k1), 1.0);
        let xy2 = 2.0 * xn * yn;
        let xd = xn.mul_add(radial, p1.mul_add(xy2, p2 * (2.0 * xn).mul_add(xn, r2)));
        let yd = yn.mul_add(radial, p2.mul_add(xy2, p1 * (2.0 * yn).mul_add(yn, r2)));
        ([self.fx.mul_add(xd, self.cx), self.fy.mul_add(yd, self.cy), z], z > 0.0 && r2 <= self.r2_max)
    }

    /// Coordinate `i` of cam_from_rgb applied to `p` (metres): `r[i][0] * p[0] + (r[i][1] *
    /// p[1] + (r[i][2] * p[2] + t[i]))`, each product added by one fused multiply-add.
    #[inline(always)]
    fn axis(&self, i: usize, p: [f32; 3]) -> f32 {
        let r = &self.r[i];
        r[0].mul_add(p[0], r[1].mul_add(p[1], r[2].mul_add(p[2], self.t[i])))
    }

    /// Eqs. 1-3 for one row of RGB pixels given by depth (metres, NaN without valid depth) and
    /// the rays of the undistortion LUT (x/z, y/z): projects every point and precomputes what
    /// the z-buffer splat and the bilinear sampling need, without branches, so that the
    /// compiler vectorises the row. Same arithmetic as [`Self::project_or_nan`] and
    /// [`Footprint::at`]; the target image's padded size must be below [`MAX_TARGET_PIXELS`].
    #[inline(always)]
    pub fn project_row(&self, depth_m: &[f32], ray_x: &[f32], ray_y: &[f32], out: ProjectedRow<'_>) {
        self.project_row_floored::<false>(depth_m, ray_x, ray_y, out, NOT_IN_VIEW)
    }

    /// [`Self::project_row`], its floors by the float adder (`ROUND` false: [`floor_small`]) or
    /// by the rounding instruction (`ROUND` true: [`floor_rounded`], for kernels compiled with
    /// SSE4.1, where it is one instruction instead of five); the same results bit for bit.
    /// `outside`: the splat index of a point outside the image ([`NOT_IN_VIEW`] for
    /// [`Self::project_row`]; the splat buffer's sink for pass A, which then needs no clamp).
    #[inline(always)]
    pub(super) fn project_row_floored<const ROUND: bool>(
        &self,
        depth_m: &[f32],
        ray_x: &[f32],
        ray_y: &[f32],
        out: ProjectedRow<'_>,
        outside: u32,
    ) {
        let n = depth_m.len().min(ray_x.len()).min(ray_y.len()).min(out.code.len()).min(out.splat.len());
        let n = n.min(out.a.len()).min(out.b.len()).min(out.z.len());
        let (rx, ry, zs) = (&ray_x[..n], &ray_y[..n], &depth_m[..n]);
        let (code, splat, a, b, z) = (&mut out.code[..n], &mut out.splat[..n], &mut out.a[..n], &mut out.b[..n], &mut out.z[..n]);
        for k in 0..n {
            let (u, v, zc, s) = self.project_point::<ROUND>(zs[k], rx[k], ry[k], outside);
            (code[k], a[k], b[k]) = self.footprint_of::<ROUND>(u, v);
            (z[k], splat[k]) = (zc, s);
        }
    }

    /// [`Self::project_row_floored`] without the footprints: per point the sub-pixel position
    /// (u NaN where the projection is not valid, so that [`Self::footprint_row`] finds it out of
    /// view), the splat index and the depth. Pass A stores u and v (8 bytes a point) instead of
    /// the code and weights (12 bytes), and pass B decodes them by [`Self::footprint_row`] into
    /// the same bits.
    #[inline(always)]
    pub(super) fn project_row_uv<const ROUND: bool>(
        &self,
        (depth_m, ray_x, ray_y): (&[f32], &[f32], &[f32]),
        (u, v, splat, z): (&mut [f32], &mut [f32], &mut [u32], &mut [f32]),
        outside: u32,
    ) {
        let n = depth_m.len().min(ray_x.len()).min(ray_y.len()).min(u.len()).min(v.len()).min(splat.len()).min(z.len());
        let (rx, ry, zs) = (&ray_x[..n], &ray_y[..n], &depth_m[..n]);
        let (u, v, splat, z) = (&mut u[..n], &mut v[..n], &mut splat[..n], &mut z[..n]);
        for k in 0..n {
            (u[k], v[k], z[k], splat[k]) = self.project_point::<ROUND>(zs[k], rx[k], ry[k], outside);
        }
    }

    /// The constants of [`footprint_row`]: the width, and the outermost pixel centres
    /// (width - 1, height - 1), as f32.
    pub(super) fn footprint_constants(&self) -> (f32, f32, f32) {
        (self.wf, self.umax, self.vmax)
    }

    /// One point of [`Self::project_row_floored`]: (u, v, z, splat index), u NaN where the
    /// projection is not valid.
    #[inline(always)]
    fn project_point<const ROUND: bool>(&self, d: f32, rx: f32, ry: f32, outside: u32) -> (f32, f32, f32, u32) {
        let floor_small = if ROUND { floor_rounded } else { floor_small };
        let ([u, v, zc], valid) = self.project_unmasked([rx * d, ry * d, d]);
        // Nearest pixel for the splat: floor(u + 0.5), u + 0.5 > 0. Under `ROUND` the plain
        // floor (without `floor_rounded`'s + 0.0): the index is used only where u > -0.5,
        // v > -0.5, where u + 0.5 and v + 0.5 are above zero (exact sums) and floor to +0.0
        // or more; elsewhere a -0.0 compares as +0.0 in the tests below.
        let (iu, iv) = if ROUND { ((u + 0.5).floor(), (v + 0.5).floor()) } else { (floor_small(u + 0.5), floor_small(v + 0.5)) };
        // (u < width follows from iu < width: floor(u + 0.5) < width, an integer, holds only
        // where the rounded u + 0.5, not below u, is below it, and `floor_small` past 2^23
        // stays above 2^23 - 2, beyond every width below MAX_TARGET_PIXELS; the same for v.)
        let near = valid & (u > -0.5) & (v > -0.5) & (iu < self.wf) & (iv < self.hf);
        let splat = if near { small_to_u32(iv * self.wf + iu) } else { outside };
        (if valid { u } else { f32::NAN }, v, zc, splat)
    }

    /// The footprint code and weights a, b at (u, v) (u NaN: not valid).
    #[inline(always)]
    fn footprint_of<const ROUND: bool>(&self, u: f32, v: f32) -> (u32, f32, f32) {
        footprint_at::<ROUND>(self.footprint_constants(), u, v)
    }

    /// The depth along the camera's optical axis (metres) of each point of a row given as
    /// depth (metres) and rays (x/z, y/z), bit for bit as [`Self::project_row`] computes it, so
    /// that pass B recomputes it instead of reading it back from memory.
    #[inline(always)]
    pub fn depth_row(&self, depth_m: &[f32], ray_x: &[f32], ray_y: &[f32], out: &mut [f32]) {
        for (((o, &d), &x), &y) in out.iter_mut().zip(depth_m).zip(ray_x).zip(ray_y) {
            *o = self.axis(2, [x * d, y * d, d]);
        }
    }

    /// The third rotation row and translation of cam_from_rgb (metres): [`Self::depth_row`]'s
    /// `r[0] * (x * d) + (r[1] * (y * d) + (r[2] * d + t))` (fused multiply-adds), for kernels
    /// that compute it in registers.
    pub(super) fn depth_coefficients(&self) -> ([f32; 3], f32) {
        (self.r[2], self.t[2])
    }

    /// Whether a sub-pixel position can be sampled bilinearly (inside the outermost pixel centres).
    #[inline]
    pub fn contains(&self, u: f32, v: f32) -> bool {
        u >= 0.0 && v >= 0.0 && u <= (self.width - 1) as f32 && v <= (self.height - 1) as f32
    }
}

/// The footprint codes and weights a, b of a row of sub-pixel positions from
/// [`TargetCamera::project_row_uv`] in a camera with [`TargetCamera::footprint_constants`]
/// `camera`: bit for bit [`TargetCamera::project_row_floored`]'s (the weights meaningless where
/// the code is [`NOT_IN_VIEW`]). `simd::texel_samples` and `simd::pair_samples` decode the same
/// bits in registers.
#[inline(always)]
pub(super) fn footprint_row(camera: (f32, f32, f32), (u, v): (&[f32], &[f32]), (code, a, b): (&mut [u32], &mut [f32], &mut [f32])) {
    let n = u.len().min(v.len()).min(code.len()).min(a.len()).min(b.len());
    let (u, v, code, a, b) = (&u[..n], &v[..n], &mut code[..n], &mut a[..n], &mut b[..n]);
    for k in 0..n {
        (code[k], a[k], b[k]) = footprint_at::<false>(camera, u[k], v[k]);
    }
}

/// The footprint code and weights a, b at (u, v) (u NaN: not valid) in a camera with
/// [`TargetCamera::footprint_constants`] (wf, umax, vmax).
#[inline(always)]
fn footprint_at<const ROUND: bool>((wf, umax, vmax): (f32, f32, f32), u: f32, v: f32) -> (u32, f32, f32) {
    let floor_small = if ROUND { floor_rounded } else { floor_small };
    // Bilinear footprint (inside the outermost pixel centres; NaN fails every test).
    let inside = (u >= 0.0) & (v >= 0.0) & (u <= umax) & (v <= vmax);
    // All in f32 (SSE2 has no packed 32-bit multiply or unsigned compare); the pixel
    // indices are integers below 2^23, exact in f32, and only used where in range.
    let (u0, v0) = (floor_small(u), floor_small(v));
    // The padded layout's index v0 * (width + 1) + u0 (integers below 2^23: exact).
    let code = if inside { small_to_u32(v0 * wf + (v0 + u0)) } else { NOT_IN_VIEW };
    (code, u - u0, v - v0)
}

/// 2^23: adding it to 0 <= x < 2^23 rounds x to an integer held in the mantissa.
const MAGIC: f32 = 8_388_608.0;

/// floor(x) for 0 <= x < 2^23 by the float adder instead of a float-to-int conversion, so
/// that it vectorises cheaply; exact in that range (+0.0 for -0.0), meaningless outside.
#[inline(always)]
fn floor_small(x: f32) -> f32 {
    let r = (x + MAGIC) - MAGIC;
    if r > x {
        r - 1.0
    } else {
        r
    }
}

/// [`floor_small`] by `f32::floor` (one `roundps` where SSE4.1 is enabled, a library call
/// otherwise) plus +0.0, so that -0.0 floors to +0.0 as there: the same bits for 0 <= x < 2^23
/// (and -0.0), meaningless outside.
#[inline(always)]
fn floor_rounded(x: f32) -> f32 {
    x.floor() + 0.0
}

/// An integer-valued 0 <= x < 2^23 as u32, through the mantissa bits of x + 2^23.
#[inline(always)]
fn small_to_u32(x: f32) -> u32 {
    (x + MAGIC).to_bits().wrapping_sub(MAGIC.to_bits())
}

/// The four pixels of a `width`-wide image a bilinear sample at sub-pixel (u, v) reads, and
/// the weights of the right and lower ones: computed once per point and camera, used for the
/// visibility test and for every image sampled there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Footprint {
    /// Row-major indices of the top-left, top-right, bottom-left and bottom-right pixels.
    pub idx: [usize; 4],
    /// Weight of the right column, in [0, 1).
    pub a: f32,
    /// Weight of the bottom row, in [0, 1).
    pub b: f32,
}

impl Footprint {
    /// The footprint at (u, v) in a `width` x `height` image (both >= 1); `None` unless (u, v)
    /// lies inside the outermost pixel centres (also for NaN).
    #[inline(always)]
    pub fn at(width: usize, height: usize, u: f32, v: f32) -> Option<Footprint> {
        if !(u >= 0.0 && v >= 0.0 && u <= (width - 1) as f32 && v <= (height - 1) as f32) {
            return None;
        }
        // u, v are in [0, width - 1] x [0, height - 1] (checked above): truncation is floor, and
        // the i32 cast (cheaper than one to usize) cannot saturate for any image size in use.
        let (u0, v0) = (u as i32 as usize, v as i32 as usize);
        let (u1, v1) = ((u0 + 1).min(width - 1), (v0 + 1).min(height - 1));
        let (r0, r1) = (v0 * width, v1 * width);
        Some(Footprint { idx: [r0 + u0, r0 + u1, r1 + u0, r1 + u1], a: u - u0 as f32, b: v - v0 as f32 })
    }

    /// The footprint in a `width` x `height` image of a code made by
    /// [`TargetCamera::project_row`] (a padded-layout index) with weights `a`, `b`; `None` for
    /// [`NOT_IN_VIEW`] or a code outside the image. (Pass B reads codes through its texels,
    /// `super::texels`; this is the reference decoding.)
    pub fn from_code(code: u32, width: usize, height: usize, a: f32, b: f32) -> Option<Footprint> {
        let (u0, v0) = (code as usize % (width + 1), code as usize / (width + 1));
        if code == NOT_IN_VIEW || u0 >= width || v0 >= height {
            return None;
        }
        let (u1, v1) = ((u0 + 1).min(width - 1), (v0 + 1).min(height - 1));
        let (r0, r1) = (v0 * width, v1 * width);
        Some(Footprint { idx: [r0 + u0, r0 + u1, r1 + u0, r1 + u1], a, b })
    }

    /// Bilinear sample of `data` (the image the footprint was made for); NaN when any of the
    /// four pixels is NaN. Same arithmetic as [`bilinear`].
    #[inline(always)]
    pub fn sample(&self, data: &[f32]) -> f32 {
        let [i00, i01, i10, i11] = self.idx;
        let top = data[i00] + self.a * (data[i01] - data[i00]);
        let bottom = data[i10] + self.a * (data[i11] - data[i10]);
        top + self.b * (bottom - top)
    }

    /// The smallest of the four pixels of `data`, which holds no NaN (a z-buffer: plain
    /// comparisons, without `f32::min`'s NaN handling).
    #[inline(always)]
    pub fn min(&self, data: &[f32]) -> f32 {
        let [i00, i01, i10, i11] = self.idx;
        let min = |a: f32, b: f32| if b < a { b } else { a };
        min(min(data[i00], data[i01]), min(data[i10], data[i11]))
    }

    /// The largest of the four pixels of `data`, which holds no NaN.
    #[inline(always)]
    pub fn max(&self, data: &[f32]) -> f32 {
        let [i00, i01, i10, i11] = self.idx;
        let max = |a: f32, b: f32| if b > a { b } else { a };
        max(max(data[i00], data[i01]), max(data[i10], data[i11]))
    }
}

/// Bilinear sample of a row-major `width`-wide image at (u, v), pixel centres at integers; the
/// caller guarantees [`TargetCamera::contains`]. NaN when any of the four neighbours is NaN.
#[inline]
pub fn bilinear(data: &[f32], width: usize, height: usize, u: f32, v: f32) -> f32 {
    let (u0, v0) = (u as usize, v as usize); // u, v >= 0, so truncation is floor
    let (u1, v1) = ((u0 + 1).min(width - 1), (v0 + 1).min(height - 1));
    let (a, b) = (u - u0 as f32, v - v0 as f32);
    let (r0, r1) = (v0 * width, v1 * width);
    let top = data[r0 + u0] + a * (data[r0 + u1] - data[r0 + u0]);
    let bottom = data[r1 + u0] + a * (data[r1 + u1] - data[r1 + u0]);
    top + b * (bottom - top)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Point3, Vector3};

    #[test]
    fn f32_projection_matches_the_f64_camera_model() {
        let cam = PinholeCamera::ideal(160, 120, 147.0, 147.2, 80.4, 59.1).with_distortion([-0.31, 0.12, 0.0015, 0.002, -0.02]);
        let pose = Isometry3::new(Vector3::new(-0.04, 0.01, 0.003), Vector3::new(0.01, -0.02, 0.005));
        let t = TargetCamera::new(&cam, &pose);
        for p in [[0.1f32, -0.2, 1.5], [-0.5, 0.3, 2.0], [0.0, 0.0, 0.7]] {
            let q = pose * Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
            let want = cam.project(&q).expect("in front");
            let got = t.project(p).expect("in view");
            assert!((got[0] as f64 - want.x).abs() < 1e-3 && (got[1] as f64 - want.y).abs() < 1e-3, "{got:?} vs {want}");
            assert!((got[2] as f64 - q.z).abs() < 1e-5);
        }
        assert!(t.project([0.0, 0.0, -1.0]).is_none());
        assert!(t.project([100.0, 0.0, 0.1]).is_none(), "far outside the field of view");
    }

    #[test]
    fn branch_free_projection_and_footprint_match_the_checked_ones() {
        let cam = PinholeCamera::ideal(160, 120, 147.0, 147.2, 80.4, 59.1).with_distortion([-0.31, 0.12, 0.0015, 0.002, -0.02]);
        let pose = Isometry3::new(Vector3::new(-0.04, 0.01, 0.003), Vector3::new(0.01, -0.02, 0.005));
        let t = TargetCamera::new(&cam, &pose);
        let data: Vec<f32> = (0..160 * 120).map(|i| ((i * 37) % 101) as f32 * 0.5).collect();
        for p in [[0.1f32, -0.2, 1.5], [-0.5, 0.3, 2.0], [0.0, 0.0, 0.7], [0.0, 0.0, -1.0], [100.0, 0.0, 0.1], [f32::NAN; 3]] {
            let q = t.project_or_nan(p);
            match t.project(p) {
                Some(want) => assert_eq!(q, want),
                None => assert!(q.iter().all(|x| x.is_nan())),
            }
            let fp = Footprint::at(t.width, t.height, q[0], q[1]);
            assert_eq!(fp.is_some(), t.contains(q[0], q[1]));
            if let Some(fp) = fp {
                assert_eq!(fp.sample(&data).to_bits(), bilinear(&data, t.width, t.height, q[0], q[1]).to_bits());
            }
        }
        // project_row gives the same projection, footprint and splat pixel as the per-point code.
        let (rays_x, rays_y): (Vec<f32>, Vec<f32>) = (0..400).map(|k| (-0.9 + 0.0045 * k as f32, 0.7 - 0.0035 * k as f32)).unzip();
        let depth: Vec<f32> = (0..400).map(|k| if k % 37 == 0 { f32::NAN } else { 0.3 + 0.01 * k as f32 }).collect();
        let (mut code, mut splat, mut a, mut b, mut z) =
            (vec![0u32; 400], vec![0u32; 400], vec![0.0f32; 400], vec![0.0f32; 400], vec![0.0f32; 400]);
        t.project_row(&depth, &rays_x, &rays_y, ProjectedRow { code: &mut code, splat: &mut splat, a: &mut a, b: &mut b, z: &mut z });
        let mut z_again = vec![0.0f32; 400];
        t.depth_row(&depth, &rays_x, &rays_y, &mut z_again);
        assert_eq!(z_again.iter().map(|x| x.to_bits()).collect::<Vec<_>>(), z.iter().map(|x| x.to_bits()).collect::<Vec<_>>());
        let (mut sampled, mut splatted) = (0, 0);
        for k in 0..400 {
            let q = t.project_or_nan([rays_x[k] * depth[k], rays_y[k] * depth[k], depth[k]]);
            if code[k] != NOT_IN_VIEW || splat[k] != NOT_IN_VIEW {
                assert_eq!(q[2].to_bits(), z[k].to_bits());
            }
            let want = Footprint::at(t.width, t.height, q[0], q[1]);
            let got = Footprint::from_code(code[k], t.width, t.height, a[k], b[k]);
            assert_eq!(
                got.map(|f| (f.idx, f.a.to_bits(), f.b.to_bits())),
                want.map(|f| (f.idx, f.a.to_bits(), f.b.to_bits())),
                "{k}: {q:?}"
            );
            let near = q[0] > -0.5 && q[1] > -0.5 && ((q[0] + 0.5) as usize) < t.width && ((q[1] + 0.5) as usize) < t.height;
            let want_splat = if near { ((q[1] + 0.5) as usize * t.width + (q[0] + 0.5) as usize) as u32 } else { NOT_IN_VIEW };
            assert_eq!(splat[k], want_splat, "{k}: {q:?}");
            sampled += want.is_some() as usize;
            splatted += near as usize;
        }
        assert!(sampled > 100 && sampled < 390 && splatted >= sampled, "{sampled} sampled, {splatted} splatted");
        let fp = Footprint::at(5, 4, 4.0, 3.0).expect("corner centre");
        assert_eq!(fp.idx, [19, 19, 19, 19]);
        assert!(Footprint::at(5, 4, 4.01, 1.0).is_none() && Footprint::at(5, 4, -0.01, 1.0).is_none());
    }

    #[test]
    fn pass_a_positions_decode_to_the_projected_footprints() {
        let cam = PinholeCamera::ideal(160, 120, 147.0, 147.2, 80.4, 59.1).with_distortion([-0.31, 0.12, 0.0015, 0.002, -0.02]);
        let pose = Isometry3::new(Vector3::new(-0.04, 0.01, 0.003), Vector3::new(0.01, -0.02, 0.005));
        let t = TargetCamera::new(&cam, &pose);
        let n = 403;
        let (rays_x, rays_y): (Vec<f32>, Vec<f32>) = (0..n).map(|k| (-0.9 + 0.0045 * k as f32, 0.7 - 0.0035 * k as f32)).unzip();
        let depth: Vec<f32> = (0..n)
            .map(|k| {
                if k % 37 == 0 {
                    f32::NAN
                } else if k % 41 == 0 {
                    -1.0
                } else {
                    0.3 + 0.01 * k as f32
                }
            })
            .collect();
        let (mut code, mut splat, mut a, mut b, mut z) = (vec![0u32; n], vec![0u32; n], vec![0.0f32; n], vec![0.0f32; n], vec![0.0f32; n]);
        t.project_row(&depth, &rays_x, &rays_y, ProjectedRow { code: &mut code, splat: &mut splat, a: &mut a, b: &mut b, z: &mut z });
        let bits = |x: &[f32]| x.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        for round in [false, true] {
            let (mut u, mut v, mut splat2, mut z2) = (vec![0.0f32; n], vec![0.0f32; n], vec![0u32; n], vec![0.0f32; n]);
            let out = (&mut u[..], &mut v[..], &mut splat2[..], &mut z2[..]);
            if round {
                t.project_row_uv::<true>((&depth, &rays_x, &rays_y), out, NOT_IN_VIEW);
            } else {
                t.project_row_uv::<false>((&depth, &rays_x, &rays_y), out, NOT_IN_VIEW);
            }
            assert_eq!((&splat2, bits(&z2)), (&splat, bits(&z)));
            let (mut code2, mut a2, mut b2) = (vec![0u32; n], vec![0.0f32; n], vec![0.0f32; n]);
            footprint_row(t.footprint_constants(), (&u, &v), (&mut code2, &mut a2, &mut b2));
            assert_eq!(code2, code, "round {round}");
            for k in (0..n).filter(|&k| code[k] != NOT_IN_VIEW) {
                assert_eq!((a2[k].to_bits(), b2[k].to_bits()), (a[k].to_bits(), b[k].to_bits()), "round {round}, {k}");
            }
        }
        assert!(code.iter().filter(|&&c| c != NOT_IN_VIEW).count() > 100 && code.contains(&NOT_IN_VIEW));
    }

    #[test]
    fn floor_small_is_floor() {
        for x in [0.0f32, -0.0, 0.25, 0.5, 0.75, 1.0, 2.5, 3.5, 3.0, 2.9999998, 639.5, 639.99994, 4096.5, 8_388_607.0] {
            let f = floor_small(x);
            assert_eq!(f.to_bits(), floor_rounded(x).to_bits(), "{x}");
            // The f32 is that of the integer (so -0.0 floors to +0.0, as `x as u32 as f32` does).
            assert_eq!(f.to_bits(), (x.floor() as u32 as f32).to_bits(), "{x}");
            assert_eq!(small_to_u32(f), x.floor() as u32, "{x}");
        }
    }

    #[test]
    fn bilinear_is_exact_on_a_plane() {
        let (w, h) = (5usize, 4usize);
        let data: Vec<f32> = (0..w * h).map(|i| (i % w) as f32 * 2.0 + (i / w) as f32 * 3.0).collect();
        assert!((bilinear(&data, w, h, 1.25, 2.5) - (2.5 + 7.5)).abs() < 1e-5);
        assert!((bilinear(&data, w, h, 4.0, 3.0) - 17.0).abs() < 1e-5);
    }
}
