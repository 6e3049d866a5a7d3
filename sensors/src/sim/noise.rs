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
    pub fn next(&mut self) -> f64 {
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

/// Smooth 2D value noise in `[0, 1)`: lattice values at integer points, smoothstep between.
#[inline]
pub fn value_noise2(x: f64, y: f64, seed: u64) -> f64 {
    let (xf, yf) = (x.floor(), y.floor());
    let (i, j) = (xf as i64, yf as i64);
    let (tx, ty) = (x - xf, y - yf);
    let (sx, sy) = (tx * tx * (3.0 - 2.0 * tx), ty * ty * (3.0 - 2.0 * ty));
    let a = lattice01(i, j, seed);
    let b = lattice01(i + 1, j, seed);
    let c = lattice01(i, j + 1, seed);
    let d = lattice01(i + 1, j + 1, seed);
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
            (0..40_000).map(|_| s.next()).collect::<Vec<f64>>()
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
    fn value_noise_is_continuous_and_bounded() {
        for k in 0..1000 {
            let x = k as f64 * 0.0137 - 3.0;
            let n = value_noise2(x, 0.5 * x, 3);
            assert!((0.0..1.0).contains(&n));
            assert!((n - value_noise2(x + 1e-6, 0.5 * x, 3)).abs() < 1e-4);
        }
    }
}
