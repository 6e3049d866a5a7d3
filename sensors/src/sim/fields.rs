//! Surface fields of the simulated rooms: RGB albedo (paint, tiles with grout lines and colour
//! variation, wood), temperature (ambient, warm pipes and radiators, cooling hand prints) and
//! UV fluorescence (stains and drip streaks that leave the RGB albedo untouched).

use nalgebra::{Isometry3, Point3, Vector3};

use super::noise::{fbm2, floor_fast, hash3, lattice01, value_noise2};

/// RGB reflectance pattern of a surface, in linear reflectance 0-1 per channel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Albedo {
    /// Matte paint or plastic with faint mottling.
    Paint {
        /// Base reflectance.
        rgb: [f64; 3],
    },
    /// Square tiles with grout lines; each tile's colour varies slightly.
    Tiles {
        /// Tile reflectance.
        rgb: [f64; 3],
        /// Grout reflectance.
        grout_rgb: [f64; 3],
        /// Tile pitch, metres.
        tile_m: f64,
        /// Grout line width, metres.
        grout_m: f64,
        /// Relative tile-to-tile brightness variation (0-1).
        variation: f64,
    },
    /// Wood grain (door, cabinet).
    Wood {
        /// Mean reflectance.
        rgb: [f64; 3],
    },
}

/// The material of an object: albedo, temperature relative to ambient and UV fluorescence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Material {
    /// RGB reflectance pattern.
    pub albedo: Albedo,
    /// Surface temperature above ambient at the object's centre height, kelvin.
    pub kelvin_above_ambient: f64,
    /// Temperature increase per metre of height above the object's centre, kelvin per metre (radiators).
    pub kelvin_per_m_up: f64,
    /// Native UV fluorescence of the surface, 0-1 (white paper and some plastics glow faintly).
    pub uv_fluorescence: f64,
}

impl Material {
    /// A matte surface at ambient temperature with no fluorescence.
    pub fn paint(rgb: [f64; 3]) -> Self {
        Material { albedo: Albedo::Paint { rgb }, kelvin_above_ambient: 0.0, kelvin_per_m_up: 0.0, uv_fluorescence: 0.01 }
    }

    /// Tiles of the given colour and pitch at ambient temperature.
    pub fn tiles(rgb: [f64; 3], tile_m: f64) -> Self {
        Material {
            albedo: Albedo::Tiles { rgb, grout_rgb: [0.55, 0.53, 0.5], tile_m, grout_m: 0.004, variation: 0.12 },
            kelvin_above_ambient: 0.0,
            kelvin_per_m_up: 0.0,
            uv_fluorescence: 0.015,
        }
    }

    /// Wood at ambient temperature.
    pub fn wood(rgb: [f64; 3]) -> Self {
        Material { albedo: Albedo::Wood { rgb }, kelvin_above_ambient: 0.0, kelvin_per_m_up: 0.0, uv_fluorescence: 0.01 }
    }

    /// This material warmer than ambient by `kelvin`, with `per_m_up` kelvin per metre of height.
    pub fn warm(mut self, kelvin: f64, per_m_up: f64) -> Self {
        self.kelvin_above_ambient = kelvin;
        self.kelvin_per_m_up = per_m_up;
        self
    }
}

/// 2D surface coordinates (metres) of a local point on a shape, for texturing.
pub fn surface_coords(local_p: &Point3<f64>, local_n: &Vector3<f64>, world_offset: &Vector3<f64>) -> (f64, f64) {
    let (ax, ay, az) = (local_n.x.abs(), local_n.y.abs(), local_n.z.abs());
    let q = local_p.coords + world_offset;
    if ax >= ay && ax >= az {
        (q.y, q.z)
    } else if ay >= az {
        (q.x, q.z)
    } else {
        (q.x, q.y)
    }
}

/// Linear RGB reflectance of `albedo` at surface coordinates `(a, b)` metres; `seed` varies the pattern per object.
pub fn albedo_at(albedo: &Albedo, a: f64, b: f64, seed: u64) -> [f64; 3] {
    match *albedo {
        Albedo::Paint { rgb } => {
            let m = 0.94 + 0.12 * fbm2(a * 8.0, b * 8.0, seed);
            rgb.map(|c| (c * m).min(1.0))
        }
        Albedo::Tiles { rgb, grout_rgb, tile_m, grout_m, variation } => {
            let (i, j) = (floor_fast(a / tile_m), floor_fast(b / tile_m));
            let (fa, fb) = (a - i * tile_m, b - j * tile_m);
            let half = grout_m / 2.0;
            if fa < half || fa > tile_m - half || fb < half || fb > tile_m - half {
                let m = 0.9 + 0.2 * value_noise2(a * 300.0, b * 300.0, seed ^ 0x6);
                return grout_rgb.map(|c| c * m);
            }
            let k = hash3(seed, i as i64 as u64, j as i64 as u64);
            let tone = 1.0 + variation * (2.0 * lattice01(i as i64, j as i64, k) - 1.0);
            let hue = [lattice01(0, 0, k ^ 1), lattice01(0, 0, k ^ 2), lattice01(0, 0, k ^ 3)].map(|h| 1.0 + 0.05 * (2.0 * h - 1.0));
            let sheen = 0.97 + 0.06 * fbm2(a * 25.0, b * 25.0, seed ^ 0x3);
            [0, 1, 2].map(|c| (rgb[c] * tone * hue[c] * sheen).clamp(0.0, 1.0))
        }
        Albedo::Wood { rgb } => {
            let grain = 0.5 + 0.5 * (b * 140.0 + 6.0 * fbm2(a * 3.0, b * 0.7, seed)).sin();
            let m = 0.82 + 0.25 * grain * fbm2(a * 40.0, b * 2.0, seed ^ 0x9);
            rgb.map(|c| (c * m).min(1.0))
        }
    }
}

/// What a decal is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DecalKind {
    /// A warm hand print: `kelvin_at_start` at simulation time 0, cooling exponentially to ambient with `cooling_tau_s`.
    HandPrint {
        /// Peak temperature at simulation time 0, kelvin (29-33 C).
        kelvin_at_start: f64,
        /// Time constant of the exponential cooling, seconds.
        cooling_tau_s: f64,
    },
    /// An irregular UV-fluorescent stain of the given strength (0-1).
    Stain {
        /// Fluorescence strength, 0-1.
        strength: f64,
    },
    /// UV-fluorescent drip streaks running down from the decal's origin.
    Drip {
        /// Fluorescence strength, 0-1.
        strength: f64,
    },
}

/// A decal laid flat on a surface: origin on the surface, outward normal, `up` tangent, size.
#[derive(Debug, Clone, PartialEq)]
pub struct Decal {
    /// Stable identifier, used as the ground-truth region id.
    pub id: String,
    /// Hand print, stain or drip.
    pub kind: DecalKind,
    /// Centre (top for drips) on the surface, world metres.
    pub origin: Point3<f64>,
    /// Outward unit surface normal, world.
    pub normal: Vector3<f64>,
    /// Unit tangent pointing "up" in the decal (fingers; drips run along minus this).
    pub up: Vector3<f64>,
    /// Overall size (radius for stains, length for drips and hands), metres.
    pub size_m: f64,
    /// Seed of the decal's irregular shape.
    pub seed: u64,
}

/// Largest distance from the decal plane at which a surface point still takes the decal, metres.
const DECAL_THICKNESS_M: f64 = 0.02;

#[inline]
fn smoothstep(e0: f64, e1: f64, x: f64) -> f64 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// Soft inside-ness of the ellipse centred `(cx, cy)`, radii `(rx, ry)`, rotated by `ang` radians; 1 inside.
fn ellipse(s: f64, t: f64, cx: f64, cy: f64, rx: f64, ry: f64, ang: f64, soft_m: f64) -> f64 {
    let (ds, dt) = (s - cx, t - cy);
    let (c, sn) = (ang.cos(), ang.sin());
    let (x, y) = (c * ds + sn * dt, -sn * ds + c * dt);
    let r = ((x / rx).powi(2) + (y / ry).powi(2)).sqrt();
    let edge = soft_m / rx.min(ry);
    1.0 - smoothstep(1.0 - edge, 1.0 + edge, r)
}

impl Decal {
    /// The right-pointing tangent (`up x normal`).
    pub fn right(&self) -> Vector3<f64> {
        self.up.cross(&self.normal)
    }

    /// A sphere (centre, radius in metres) holding every point [`Decal::plane_coords`] accepts:
    /// outside it the decal adds nothing.
    pub fn bounding_sphere(&self) -> (Point3<f64>, f64) {
        let orthonormal =
            (self.up.norm() - 1.0).abs() < 1e-9 && (self.normal.norm() - 1.0).abs() < 1e-9 && self.up.dot(&self.normal).abs() < 1e-9;
        if !orthonormal {
            return (self.origin, f64::INFINITY); // the patch is not a square on an orthonormal frame: no bound
        }
        let reach = 1.5 * self.size_m;
        // |s|, |t| <= reach on unit tangents and |n . d| <= thickness, plus rounding slack.
        (self.origin, (2.0 * reach * reach + DECAL_THICKNESS_M * DECAL_THICKNESS_M).sqrt() * (1.0 + 1e-9) + 1e-9)
    }

    /// Decal-plane coordinates `(s right, t up)` of a world point, if it lies on the decal's surface patch.
    pub fn plane_coords(&self, p: &Point3<f64>, surface_normal: &Vector3<f64>) -> Option<(f64, f64)> {
        let d = p - self.origin;
        if d.dot(&self.normal).abs() > DECAL_THICKNESS_M || surface_normal.dot(&self.normal) < 0.5 {
            return None;
        }
        let (s, t) = (d.dot(&self.right()), d.dot(&self.up));
        let reach = 1.5 * self.size_m;
        (s.abs() <= reach && t.abs() <= reach).then_some((s, t))
    }

    /// How much of the decal covers plane point `(s, t)` metres: 0 outside, 1 fully inside.
    pub fn coverage(&self, s: f64, t: f64) -> f64 {
        let l = self.size_m;
        match self.kind {
            DecalKind::HandPrint { .. } => {
                // Palm plus four fingers and a thumb; `size_m` is the hand length (~0.18 m).
                let k = l / 0.18;
                let soft = 0.003;
                let mut c = ellipse(s, t, 0.0, -0.02 * k, 0.042 * k, 0.05 * k, 0.0, soft);
                let fingers =
                    [(-0.031, 0.052, 0.030, -0.12), (-0.011, 0.062, 0.037, -0.04), (0.010, 0.062, 0.039, 0.03), (0.030, 0.052, 0.033, 0.1)];
                for (fx, fy, len, ang) in fingers {
                    c = c.max(ellipse(s, t, fx * k, (fy + len * 0.9) * k, 0.0095 * k, len * k, ang, soft));
                }
                c.max(ellipse(s, t, 0.055 * k, -0.005 * k, 0.011 * k, 0.032 * k, -0.7, soft))
            }
            DecalKind::Stain { .. } => {
                let rho2 = (s * s + t * t) / (l * l);
                let v = fbm2(s / (0.45 * l), t / (0.45 * l), self.seed) - 0.55 * rho2;
                smoothstep(0.18, 0.26, v) * (0.7 + 0.3 * value_noise2(s * 60.0, t * 60.0, self.seed ^ 0x5))
            }
            DecalKind::Drip { .. } => {
                // A blob at the origin and 3-5 streaks of different lengths running down (t < 0).
                let mut c = ellipse(s, t, 0.0, 0.0, 0.18 * l, 0.07 * l, 0.0, 0.004);
                let n = 3 + (self.seed % 3) as usize;
                for k in 0..n {
                    let x0 = (k as f64 / (n - 1) as f64 - 0.5) * 0.3 * l;
                    let len = l * (0.45 + 0.55 * lattice01(k as i64, 0, self.seed));
                    let down = -t;
                    if down < 0.0 || down > len {
                        continue;
                    }
                    let wobble = 0.01 * l * (value_noise2(down * 30.0, k as f64, self.seed) - 0.5);
                    let width = 0.012 * l.max(0.1) * (1.0 - 0.6 * down / len) + 0.002;
                    let across = (s - x0 - wobble).abs();
                    let head = 1.0 - smoothstep(len - 0.01, len, down);
                    c = c.max((1.0 - smoothstep(width * 0.7, width, across)) * head);
                }
                c
            }
        }
    }

    /// Ground-truth fluorescence strength (0-1) this decal adds at a surface point.
    pub fn uv_at(&self, p: &Point3<f64>, n: &Vector3<f64>) -> f64 {
        let strength = match self.kind {
            DecalKind::Stain { strength } | DecalKind::Drip { strength } => strength,
            DecalKind::HandPrint { .. } => return 0.0,
        };
        self.plane_coords(p, n).map(|(s, t)| strength * self.coverage(s, t)).unwrap_or(0.0)
    }

    /// Ground-truth temperature rise (kelvin) this decal adds at a surface point at simulation time `t_s`.
    pub fn kelvin_rise_at(&self, p: &Point3<f64>, n: &Vector3<f64>, ambient_kelvin: f64, t_s: f64) -> f64 {
        let DecalKind::HandPrint { kelvin_at_start, cooling_tau_s } = self.kind else { return 0.0 };
        self.plane_coords(p, n)
            .map(|(s, t)| self.coverage(s, t) * (kelvin_at_start - ambient_kelvin) * (-t_s.max(0.0) / cooling_tau_s).exp())
            .unwrap_or(0.0)
    }
}

/// The surface quantities of one hit, in ground-truth units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceSample {
    /// Linear RGB reflectance, 0-1.
    pub albedo: [f64; 3],
    /// Temperature, kelvin.
    pub kelvin: f64,
    /// UV fluorescence strength, 0-1.
    pub uv: f64,
}

/// Which surface fields [`sample_surface`] evaluates (the others are left at ambient / zero).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FieldMask {
    /// RGB albedo.
    pub albedo: bool,
    /// Temperature (material plus hand prints).
    pub kelvin: bool,
    /// UV fluorescence (material plus stains and drips).
    pub uv: bool,
}

/// Evaluates the fields of an object's material and the decals at a world point and normal
/// (`decals` may leave out decals that cannot reach the point, see [`Decal::bounding_sphere`]);
/// only the fields in `want` are computed (albedo zeros, kelvin ambient, uv 0 otherwise).
pub fn sample_surface(
    material: &Material,
    world_from_local: &Isometry3<f64>,
    object_seed: u64,
    decals: &[&Decal],
    ambient_kelvin: f64,
    p: &Point3<f64>,
    n: &Vector3<f64>,
    t_s: f64,
    want: FieldMask,
) -> SurfaceSample {
    let albedo = if want.albedo {
        let local_p = world_from_local.inverse_transform_point(p);
        let local_n = world_from_local.inverse_transform_vector(n);
        let (a, b) = surface_coords(&local_p, &local_n, &world_from_local.translation.vector);
        albedo_at(&material.albedo, a, b, object_seed)
    } else {
        [0.0; 3]
    };
    let mut kelvin = ambient_kelvin;
    if want.kelvin {
        let height = p.z - world_from_local.translation.vector.z;
        kelvin = ambient_kelvin + material.kelvin_above_ambient + material.kelvin_per_m_up * height;
        for d in decals {
            kelvin += d.kelvin_rise_at(p, n, ambient_kelvin, t_s);
        }
    }
    let mut uv = 0.0;
    if want.uv {
        uv = material.uv_fluorescence;
        for d in decals {
            uv += d.uv_at(p, n);
        }
    }
    SurfaceSample { albedo, kelvin, uv: uv.min(1.0) }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wall_decal(kind: DecalKind, size: f64) -> Decal {
        Decal { id: "d".into(), kind, origin: Point3::new(0.0, 1.0, 1.0), normal: -Vector3::y(), up: Vector3::z(), size_m: size, seed: 11 }
    }

    #[test]
    fn hand_print_is_warm_inside_and_cools() {
        let d = wall_decal(DecalKind::HandPrint { kelvin_at_start: 305.15, cooling_tau_s: 120.0 }, 0.18);
        let n = -Vector3::y();
        let palm = Point3::new(0.0, 1.0, 0.98);
        let outside = Point3::new(0.3, 1.0, 1.0);
        assert!((d.kelvin_rise_at(&palm, &n, 295.15, 0.0) - 10.0).abs() < 1e-6);
        assert!((d.kelvin_rise_at(&palm, &n, 295.15, 120.0) - 10.0 / std::f64::consts::E).abs() < 1e-6);
        assert_eq!(d.kelvin_rise_at(&outside, &n, 295.15, 0.0), 0.0);
        // A finger is warm, the air above the finger tips is not.
        assert!(d.coverage(-0.011, 0.09) > 0.9);
        assert!(d.coverage(0.0, 0.16) < 0.1);
    }

    #[test]
    fn stains_are_irregular_and_bounded() {
        let d = wall_decal(DecalKind::Stain { strength: 0.8 }, 0.1);
        let mut inside = 0;
        for i in -40..=40 {
            for j in -40..=40 {
                let c = d.coverage(i as f64 * 0.004, j as f64 * 0.004);
                if c > 0.5 {
                    inside += 1;
                }
                if (i * i + j * j) as f64 * 0.004f64.powi(2) > (0.12f64).powi(2) {
                    assert!(c < 1e-9);
                }
            }
        }
        assert!(inside > 50, "stain too small: {inside} cells");
    }

    #[test]
    fn decals_add_nothing_outside_their_bounding_sphere() {
        let mut rng = crate::sim::noise::SimRng::new(4);
        for d in crate::sim::toilet::toilet().decals {
            let (c, r) = d.bounding_sphere();
            assert!(r.is_finite() && r < 1.0, "{}: radius {r}", d.id);
            for _ in 0..20_000 {
                let p = c + Vector3::new(rng.range(-1.2, 1.2), rng.range(-1.2, 1.2), rng.range(-1.2, 1.2)) * r;
                if d.plane_coords(&p, &d.normal).is_some() {
                    assert!((p - c).norm() <= r, "{} accepts {p:?} outside its sphere", d.id);
                }
            }
        }
    }

    #[test]
    fn tiles_have_grout_and_variation() {
        let a = Albedo::Tiles { rgb: [0.8; 3], grout_rgb: [0.5; 3], tile_m: 0.15, grout_m: 0.004, variation: 0.12 };
        let grout = albedo_at(&a, 0.15, 0.07, 1);
        let t1 = albedo_at(&a, 0.07, 0.07, 1);
        let t2 = albedo_at(&a, 0.22, 0.07, 1);
        assert!(grout[0] < 0.6 && t1[0] > 0.6);
        assert!((t1[0] - t2[0]).abs() > 1e-3);
    }
}
