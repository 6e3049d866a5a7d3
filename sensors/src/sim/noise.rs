//! Deterministic randomness for the simulator: a seeded generator for sensor noise and
//! lattice value noise for procedural surface fields (tiles, stains, background clutter).
//!
//! Everything is a pure function of the seed, so a seed reproduces every byte.

/// SplitMix64: a small, fast, seedable generator (Steele, Lea and Flood 2014).
#[derive(Debug, Clone)]
pub struct SimRng {
    state: u64,
}

impl SimRng {
    /// A generator for `seed`.
    pub fn new(seed: u64) -> Self {
        SimRng { state: seed ^ 0x9E37_79B9_7F4A_7C15 }
    }

    /// A generator for a stream keyed by `(seed, a, b)` (e.g. a frame and a row).
    pub fn keyed(seed: u64, a: u64, b: u64) -> Self {
        SimRng::new(hash3(seed, a, b))
    }

    /// The next 64 random bits.
    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        mix(self.state)
    }

    /// Uniform in `[0, 1)`.
    #[inline]
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in `[lo, hi)`.
    #[inline]
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// Standard normal (Box-Muller).
    #[inline]
    pub fn normal(&mut self) -> f64 {
        let u1 = self.uniform().max(1e-300);
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

/// Standard normal samples for per-pixel sensor noise: Marsaglia's polar method, two samples per
/// accepted pair (one `ln` and one `sqrt`, no trigonometry: ~3x cheaper than [`SimRng::normal`]).
#[derive(Debug, Clone)]
pub struct NormalStream {
    rng: SimRng,
    spare: Option<f64>,
}

impl NormalStream {
    /// A stream keyed by `(seed, a, b)` (e.g. a frame and a row).
    pub fn keyed(seed: u64, a: u64, b: u64) -> Self {
        NormalStream { rng: SimRng::keyed(seed, a, b), spare: None }
    }

    /// The next standard normal sample.
    #[inline]
    pub fn sample(&mut self) -> f64 {
        if let Some(z) = self.spare.take() {
            return z;
        }
        loop {
            let x = 2.0 * self.rng.uniform() - 1.0;
            let y = 2.0 * self.rng.uniform() - 1.0;
            let r2 = x * x + y * y;
            if r2 > 0.0 && r2 < 1.0 {
                let f = (-2.0 * r2.ln() / r2).sqrt();
                self.spare = Some(y * f);
                return x * f;
            }
        }
    }

    /// Uniform in `[0, 1)` from the same stream.
    #[inline]
    pub fn uniform(&mut self) -> f64 {
        self.rng.uniform()
    }
}

/// The SplitMix64 finaliser: a bijective 64-bit mix.
#[inline]
pub fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Hash of three integers to 64 bits.
#[inline]
pub fn hash3(a: u64, b: u64, c: u64) -> u64 {
    mix(mix(mix(a).wrapping_add(b)).wrapping_add(c))
}

/// Hash of a lattice point and a seed to `[0, 1)`.
#[inline]
pub fn lattice01(i: i64, j: i64, seed: u64) -> f64 {
    (hash3(seed, i as u64, j as u64) >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// Largest magnitude below which an `f64` can have a fractional part (2^52).
const FRACTIONAL_LIMIT: f64 = 4_503_599_627_370_496.0;

/// `x.floor()`, bit for bit, without the libm call (x86-64 without SSE4.1 has no rounding instruction).
#[inline]
pub fn floor_fast(x: f64) -> f64 {
    if x.abs() < FRACTIONAL_LIMIT {
        let t = (x as i64) as f64; // truncation toward zero, exact here
        let f = if t > x { t - 1.0 } else { t };
        // keep the sign of zero as floor does (-0.5 floors to -1, -0.0 stays -0.0)
        if f == 0.0 {
            0.0f64.copysign(x)
        } else {
            f
        }
    } else {
        x // integral already, infinite or NaN
    }
}

/// `x.round()` (half away from zero), bit for bit, without the libm call.
#[inline]
pub fn round_fast(x: f64) -> f64 {
    if x.abs() < FRACTIONAL_LIMIT {
        let t = (x as i64) as f64;
        let frac = x - t; // exact
        let r = if frac >= 0.5 {
            t + 1.0
        } else if frac <= -0.5 {
            t - 1.0
        } else {
            t
        };
        if r == 0.0 {
            0.0f64.copysign(x)
        } else {
            r
        }
    } else {
        x
    }
}

/// Smooth 2D value noise in `[0, 1)`: lattice values at integer points, smoothstep between.
#[inline]
pub fn value_noise2(x: f64, y: f64, seed: u64) -> f64 {
    let (xf, yf) = (floor_fast(x), floor_fast(y));
    let (i, j) = (xf as i64, yf as i64);
    let (tx, ty) = (x - xf, y - yf);
    let (sx, sy) = (tx * tx * (3.0 - 2.0 * tx), ty * ty * (3.0 - 2.0 * ty));
    // The four corners' `lattice01` values, sharing the partial hashes of the seed and the column.
    let unit = |z: u64| (z >> 11) as f64 * (1.0 / (1u64 << 53) as f64);
    let ms = mix(seed);
    let (ci, ci1) = (mix(ms.wrapping_add(i as u64)), mix(ms.wrapping_add((i + 1) as u64)));
    let a = unit(mix(ci.wrapping_add(j as u64)));
    let b = unit(mix(ci1.wrapping_add(j as u64)));
    let c = unit(mix(ci.wrapping_add((j + 1) as u64)));
    let d = unit(mix(ci1.wrapping_add((j + 1) as u64)));
    let top = a + (b - a) * sx;
    let bot = c + (d - c) * sx;
    top + (bot - top) * sy
}

/// Fractal (4-octave) value noise in about `[0, 1)`; `x, y` in units of the coarsest feature.
pub fn fbm2(x: f64, y: f64, seed: u64) -> f64 {
    let mut sum = 0.0;
    let mut amp = 0.5;
    let mut freq = 1.0;
    let mut norm = 0.0;
    for octave in 0..4u64 {
        sum += amp * value_noise2(x * freq, y * freq, seed.wrapping_add(octave * 0x51ED));
        norm += amp;
        amp *= 0.5;
        freq *= 2.03;
    }
    sum / norm
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn generator_is_reproducible_and_roughly_normal() {
        let mut a = SimRng::new(7);
        let mut b = SimRng::new(7);
        let xs: Vec<f64> = (0..20_000).map(|_| a.normal()).collect();
        let ys: Vec<f64> = (0..20_000).map(|_| b.normal()).collect();
        assert_eq!(xs, ys);
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / xs.len() as f64;
        assert!(mean.abs() < 0.03 && (var - 1.0).abs() < 0.05, "mean {mean} var {var}");
    }

    #[test]
    fn polar_normals_are_reproducible_and_normal() {
        let draw = || {
            let mut s = NormalStream::keyed(7, 1, 2);
            (0..40_000).map(|_| s.sample()).collect::<Vec<f64>>()
        };
        let xs = draw();
        assert_eq!(xs, draw());
        let n = xs.len() as f64;
        let mean = xs.iter().sum::<f64>() / n;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
        let kurt = xs.iter().map(|x| (x - mean).powi(4)).sum::<f64>() / n / (var * var);
        assert!(mean.abs() < 0.02 && (var - 1.0).abs() < 0.03 && (kurt - 3.0).abs() < 0.15, "mean {mean} var {var} kurtosis {kurt}");
        let within_1sigma = xs.iter().filter(|x| x.abs() < 1.0).count() as f64 / n;
        assert!((within_1sigma - 0.6827).abs() < 0.01, "{within_1sigma}");
    }

    #[test]
    fn value_noise_corners_are_the_lattice_values() {
        for (x, y) in [(0.0, 0.0), (3.0, -2.0), (-7.0, 11.0)] {
            assert_eq!(value_noise2(x, y, 9), lattice01(x as i64, y as i64, 9));
        }
        let (x, y) = (2.25, -3.5);
        let (sx, sy) = (0.25f64 * 0.25 * (3.0 - 0.5), 0.5f64 * 0.5 * (3.0 - 1.0));
        let top = lattice01(2, -4, 9) + (lattice01(3, -4, 9) - lattice01(2, -4, 9)) * sx;
        let bot = lattice01(2, -3, 9) + (lattice01(3, -3, 9) - lattice01(2, -3, 9)) * sx;
        assert_eq!(value_noise2(x, y, 9), top + (bot - top) * sy);
    }

    #[test]
    fn fast_floor_and_round_match_std_bit_for_bit() {
        let mut rng = SimRng::new(5);
        let mut xs: Vec<f64> = vec![0.0, -0.0, 0.5, -0.5, 1.5, -1.5, 2.5, 0.49999999999999994, -0.49999999999999994, 1e300, -1e300];
        xs.extend([f64::INFINITY, f64::NEG_INFINITY, 4503599627370495.5, -4503599627370495.5, 1e-310, -1e-310]);
        for _ in 0..100_000 {
            let scale = 10f64.powi((rng.uniform() * 20.0) as i32 - 6);
            xs.push((rng.uniform() - 0.5) * scale);
            xs.push(((rng.uniform() - 0.5) * 200.0).round() + 0.5 * (rng.uniform() < 0.5) as i32 as f64);
        }
        for x in xs {
            assert_eq!(floor_fast(x).to_bits(), x.floor().to_bits(), "floor {x:e}");
            assert_eq!(round_fast(x).to_bits(), x.round().to_bits(), "round {x:e}");
        }
        assert!(floor_fast(f64::NAN).is_nan() && round_fast(f64::NAN).is_nan());
    }

    #[test]
    fn value_noise_is_continuous_and_bounded() {
        for k in 0..1000 {
            let x = k as f64 * 0.0137 - 3.0;
            let n = value_noise2(x, 0.5 * x, 3);
            assert!((0.0..1.0).contains(&n));
            assert!((n - value_noise2(x + 1e-6, 0.5 * x, 3)).abs() < 1e-4);
        }
    }
}
