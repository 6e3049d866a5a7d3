//! The local surface around one pixel of the organised cloud: a plane fitted to the depth
//! samples of an image window (its normal, and the pixel's point moved onto it, which takes most
//! of the depth noise out), and least-squares fits of intensity and temperature over the same
//! samples in the plane's tangent coordinates (Park, Zhou & Koltun 2017, eq. 10: the gradient
//! of a colour function on the tangent plane, from the neighbours rather than from two pixels).

use nalgebra::{Matrix3, Vector3};

use super::preprocess::FramePoint;
use crate::cloud::{flags, FusedCloud};

/// The image window a surface is fitted over.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Window {
    /// Half-width of the window, pixels.
    pub radius_px: usize,
    /// Pixel step between the samples.
    pub step_px: usize,
    /// Largest depth difference to the centre a sample may have, as a fraction of the depth.
    pub max_jump_rel: f32,
}

/// Fewest samples a fit needs.
const MIN_SAMPLES: usize = 6;

/// Grey intensity in [0, 1] of an RGB pixel.
#[inline]
fn luma(rgb: [u8; 3]) -> f32 {
    (0.299 * rgb[0] as f32 + 0.587 * rgb[1] as f32 + 0.114 * rgb[2] as f32) * (1.0 / 255.0)
}

/// The valid point at flat index `i`, RGB frame, metres.
#[inline]
pub fn point_at(cloud: &FusedCloud, i: usize) -> Option<Vector3<f32>> {
    if cloud.flags[i] & flags::VALID_DEPTH == 0 {
        return None;
    }
    let [x, y, z] = cloud.position[i];
    (x.is_finite() && y.is_finite() && z.is_finite() && z > 0.0).then(|| Vector3::new(x, y, z))
}

/// The frame point of pixel (u, v) of `cloud` (`width` x `height`, already checked to be
/// consistent): plane, denoised position, intensity and temperature with their tangent-plane
/// gradients. `None` when the pixel has no depth or too few samples on the same surface.
pub fn fit_surface(cloud: &FusedCloud, width: usize, height: usize, u: usize, v: usize, win: &Window) -> Option<FramePoint> {
    let i0 = v * width + u;
    let p0 = point_at(cloud, i0)?;
    let r = win.radius_px as isize;
    let s = win.step_px.max(1);
    let max_jump = win.max_jump_rel * p0.z;
    let (u0, u1) = ((u as isize - r).max(0) as usize, ((u as isize + r) as usize).min(width - 1));
    let (v0, v1) = ((v as isize - r).max(0) as usize, ((v as isize + r) as usize).min(height - 1));
    // Samples on a lattice through the centre pixel, so that the centre is always one of them.
    let first = |lo: usize, c: usize| c - ((c - lo) / s) * s;
    let samples = || {
        (first(v0, v).min(v)..=v1).step_by(s).flat_map(move |vv| {
            (first(u0, u).min(u)..=u1).step_by(s).filter_map(move |uu| {
                let j = vv * width + uu;
                let q = point_at(cloud, j)?;
                ((q.z - p0.z).abs() <= max_jump).then(|| (j, (q - p0).cast::<f64>()))
            })
        })
    };
    // 1. The plane: centroid and covariance of the samples, relative to the centre point.
    let mut n = 0usize;
    let mut sum = Vector3::<f64>::zeros();
    let mut sum2 = Matrix3::<f64>::zeros();
    for (_, d) in samples() {
        n += 1;
        sum += d;
        sum2 += d * d.transpose();
    }
    if n < MIN_SAMPLES {
        return None;
    }
    let mean = sum / n as f64;
    let cov = sum2 / n as f64 - mean * mean.transpose();
    let view = -p0.cast::<f64>().normalize();
    let normal = smallest_eigenvector(&cov, &view)?;
    let normal = if normal.dot(&view) < 0.0 { -normal } else { normal };
    // The centre point moved onto the plane along the normal.
    let offset = normal * normal.dot(&mean);
    let position = p0 + offset.cast::<f32>();
    // 2. Intensity and temperature: c ≈ c0 + g1 t1 + g2 t2 over tangent coordinates (t1, t2).
    let e1 = normal.cross(&if normal.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() }).normalize();
    let e2 = normal.cross(&e1);
    let mut intensity = LinearFit::default();
    let mut temperature = LinearFit::default();
    for (j, d) in samples() {
        let d = d - offset;
        let t = (d.dot(&e1), d.dot(&e2));
        intensity.add(t, luma(cloud.rgb[j]) as f64);
        let k = cloud.temperature[j];
        if k.is_finite() {
            temperature.add(t, k as f64);
        }
    }
    let (i0v, gi) = intensity.solve().unwrap_or((luma(cloud.rgb[i0]) as f64, (0.0, 0.0)));
    let to3 = |g: (f64, f64)| (e1 * g.0 + e2 * g.1).cast::<f32>();
    let (temp, temperature_gradient) = if cloud.temperature[i0].is_finite() {
        match temperature.solve() {
            Some((t0, g)) => (t0 as f32, to3(g)),
            None => (cloud.temperature[i0], Vector3::zeros()),
        }
    } else {
        (f32::NAN, Vector3::zeros())
    };
    Some(FramePoint {
        position,
        normal: normal.cast::<f32>(),
        intensity: i0v as f32,
        gradient: to3(gi),
        temperature: temp,
        temperature_gradient,
    })
}

/// The unit eigenvector of the smallest eigenvalue of a symmetric positive semi-definite 3x3
/// matrix, by power iteration on its adjugate (whose largest eigenvalue is the product of the
/// other two), started from `seed`; `None` when the samples do not span a plane.
fn smallest_eigenvector(c: &Matrix3<f64>, seed: &Vector3<f64>) -> Option<Vector3<f64>> {
    let adj = adjugate(c);
    let scale = c.trace();
    if !(scale > 0.0) {
        return None;
    }
    let mut x = *seed;
    for _ in 0..6 {
        let y = adj * x;
        let len = y.norm();
        if !(len > 1e-30) {
            // The seed is orthogonal to the answer: try the adjugate's largest column.
            let col = (0..3).map(|k| adj.column(k).into_owned()).max_by(|a, b| a.norm_squared().total_cmp(&b.norm_squared()))?;
            let l = col.norm();
            if !(l > 1e-30) {
                return None;
            }
            x = col / l;
            continue;
        }
        x = y / len;
    }
    // A line rather than a plane: the two smallest eigenvalues are both tiny.
    let lambda = (c * x).dot(&x);
    let rest = scale - lambda;
    (rest > 1e-12 && lambda <= 0.5 * rest).then_some(x)
}

fn adjugate(m: &Matrix3<f64>) -> Matrix3<f64> {
    let c = |r0: usize, r1: usize, c0: usize, c1: usize| m[(r0, c0)] * m[(r1, c1)] - m[(r0, c1)] * m[(r1, c0)];
    Matrix3::new(
        c(1, 2, 1, 2),
        -c(0, 2, 1, 2),
        c(0, 1, 1, 2),
        -c(1, 2, 0, 2),
        c(0, 2, 0, 2),
        -c(0, 1, 0, 2),
        c(1, 2, 0, 1),
        -c(0, 2, 0, 1),
        c(0, 1, 0, 1),
    )
}

/// Least squares of `c = c0 + g1 t1 + g2 t2` over accumulated samples.
#[derive(Debug, Default, Clone, Copy)]
struct LinearFit {
    n: f64,
    t1: f64,
    t2: f64,
    t11: f64,
    t12: f64,
    t22: f64,
    c: f64,
    ct1: f64,
    ct2: f64,
}

impl LinearFit {
    #[inline]
    fn add(&mut self, t: (f64, f64), c: f64) {
        self.n += 1.0;
        self.t1 += t.0;
        self.t2 += t.1;
        self.t11 += t.0 * t.0;
        self.t12 += t.0 * t.1;
        self.t22 += t.1 * t.1;
        self.c += c;
        self.ct1 += c * t.0;
        self.ct2 += c * t.1;
    }

    /// (c0, (g1, g2)), or `None` with too few or collinear samples.
    fn solve(&self) -> Option<(f64, (f64, f64))> {
        if self.n < MIN_SAMPLES as f64 {
            return None;
        }
        let a = Matrix3::new(self.n, self.t1, self.t2, self.t1, self.t11, self.t12, self.t2, self.t12, self.t22);
        let x = a.cholesky()?.solve(&Vector3::new(self.c, self.ct1, self.ct2));
        x.iter().all(|v| v.is_finite()).then_some((x[0], (x[1], x[2])))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A `w` x `h` organised cloud of the plane z = z0 + a x, with intensity 0.5 + k x.
    fn tilted(w: usize, h: usize, z0: f32, a: f32, k: f32) -> FusedCloud {
        let mut c = FusedCloud::default();
        c.width = w as u32;
        c.height = h as u32;
        let f = 300.0f32;
        for v in 0..h {
            for u in 0..w {
                // Ray through (u, v); intersect z = z0 + a x.
                let (rx, ry) = ((u as f32 - w as f32 / 2.0) / f, (v as f32 - h as f32 / 2.0) / f);
                let z = z0 / (1.0 - a * rx);
                let x = rx * z;
                c.position.push([x, ry * z, z]);
                c.normal.push([f32::NAN; 3]);
                let i = ((0.5 + k * x).clamp(0.0, 1.0) * 255.0) as u8;
                c.rgb.push([i, i, i]);
                c.temperature.push(300.0 + 10.0 * x);
                c.uv.push(f32::NAN);
                c.flags.push(flags::VALID_DEPTH);
            }
        }
        c
    }

    #[test]
    fn plane_normal_and_gradients_of_a_tilted_plane() {
        let cloud = tilted(64, 48, 1.0, 0.5, 2.0);
        let win = Window { radius_px: 6, step_px: 2, max_jump_rel: 0.05 };
        let p = fit_surface(&cloud, 64, 48, 32, 24, &win).expect("a fit");
        // Plane z - 0.5 x = 1: normal ∝ (0.5, 0, -1), facing the camera.
        let expect = Vector3::new(0.5f32, 0.0, -1.0).normalize();
        assert!((p.normal - expect).norm() < 1e-3, "normal {:?}", p.normal);
        // d(temperature)/dx = 10 K/m along the plane's x direction: projected into the plane.
        let along = Vector3::new(1.0f32, 0.0, 0.5).normalize();
        assert!((p.temperature_gradient.dot(&along) - 10.0 * along.x).abs() < 0.05, "{:?}", p.temperature_gradient);
        assert!(p.temperature_gradient.dot(&p.normal).abs() < 1e-3);
        assert!((p.gradient.dot(&along) - 2.0 * along.x).abs() < 0.2, "{:?}", p.gradient);
    }

    #[test]
    fn noisy_depth_is_pulled_onto_the_plane() {
        let mut cloud = tilted(64, 48, 1.0, 0.0, 0.0);
        // Deterministic +-3 mm noise along the rays.
        for (k, p) in cloud.position.iter_mut().enumerate() {
            let e = if (k * 7919) % 3 == 0 {
                1.003
            } else if (k * 104729) % 2 == 0 {
                0.997
            } else {
                1.0
            };
            for c in p.iter_mut() {
                *c *= e;
            }
        }
        let win = Window { radius_px: 6, step_px: 1, max_jump_rel: 0.05 };
        let mut worst = 0.0f32;
        let mut raw = 0.0f32;
        for (u, v) in [(20, 20), (30, 24), (40, 30), (33, 17)] {
            let p = fit_surface(&cloud, 64, 48, u, v, &win).expect("a fit");
            worst = worst.max((p.position.z - 1.0).abs());
            raw = raw.max((cloud.position[v * 64 + u][2] - 1.0).abs());
            assert!(p.normal.z < -0.999);
        }
        assert!(worst < 0.001 && raw > 0.002, "fitted {worst}, raw {raw}");
    }

    #[test]
    fn too_few_samples_give_none() {
        let mut cloud = tilted(16, 16, 1.0, 0.0, 0.0);
        for f in cloud.flags.iter_mut() {
            *f = 0;
        }
        cloud.flags[8 * 16 + 8] = flags::VALID_DEPTH;
        let win = Window { radius_px: 4, step_px: 1, max_jump_rel: 0.05 };
        assert!(fit_surface(&cloud, 16, 16, 8, 8, &win).is_none());
    }
}
