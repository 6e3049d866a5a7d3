//! The hand-held walk: a smooth closed path around the room that looks at the scene's points of
//! interest from 0.6-2 m, with a stretch facing one flat tiled wall, plus small hand shake.
//! Poses are `world_from_rgb` (ROS optical RGB frame in the scene's world frame).

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use super::noise::SimRng;
use super::scene::Scene;

/// Shape of the walk.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct WalkConfig {
    /// Eye height above the floor, metres (default 1.35).
    pub eye_height_m: f64,
    /// Preferred distance from a point of interest, metres (default 1.0; kept within 0.6-2).
    pub view_distance_m: f64,
    /// Distance from the flat wall during the flat-wall stretch, metres (default 0.8).
    pub flat_wall_distance_m: f64,
    /// Clearance kept from the walls, metres (default 0.35).
    pub wall_clearance_m: f64,
    /// Hand-shake translation amplitude, metres (default 0.002).
    pub shake_m: f64,
    /// Hand-shake rotation amplitude, degrees (default 0.25).
    pub shake_deg: f64,
    /// Fastest the rig is carried along the smooth path, metres per second (default 1.2, a normal
    /// walking pace): a loop that would be faster is stretched in time (and a short log then covers
    /// only part of it).
    pub max_speed_mps: f64,
    /// Fastest the rig turns along the smooth path, degrees per second (default 135, a brisk turn
    /// of a hand-held camera); a loop that would turn faster is stretched in time likewise.
    pub max_turn_deg_s: f64,
}

impl Default for WalkConfig {
    fn default() -> Self {
        WalkConfig {
            eye_height_m: 1.35,
            view_distance_m: 1.0,
            flat_wall_distance_m: 0.8,
            wall_clearance_m: 0.35,
            shake_m: 0.002,
            shake_deg: 0.25,
            max_speed_mps: 1.2,
            max_turn_deg_s: 135.0,
        }
    }
}

/// A closed walk through eye/target key points, traversed once in `duration_s` seconds.
#[derive(Debug, Clone)]
pub struct Walk {
    eyes: Vec<Point3<f64>>,
    targets: Vec<Point3<f64>>,
    duration_s: f64,
    shake: [(f64, f64, [f64; 6]); 4],
    cfg: WalkConfig,
}

fn catmull_rom(p: &[Point3<f64>], u: f64) -> Point3<f64> {
    let n = p.len();
    let seg = u.floor() as i64;
    let t = u - seg as f64;
    let at = |k: i64| p[k.rem_euclid(n as i64) as usize].coords;
    let (p0, p1, p2, p3) = (at(seg - 1), at(seg), at(seg + 1), at(seg + 2));
    let t2 = t * t;
    let t3 = t2 * t;
    Point3::from(0.5 * (2.0 * p1 + (-p0 + p2) * t + (2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3) * t2 + (-p0 + 3.0 * p1 - 3.0 * p2 + p3) * t3))
}

/// `world_from_rgb` of an optical-frame camera at `eye` looking at `target` with world z up.
pub fn look_at(eye: &Point3<f64>, target: &Point3<f64>) -> Isometry3<f64> {
    let f = (target - eye).normalize();
    let mut r = f.cross(&Vector3::z());
    if r.norm() < 1e-6 {
        r = Vector3::x();
    }
    let r = r.normalize();
    let d = f.cross(&r);
    let rot = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[r, d, f]));
    Isometry3::from_parts(Translation3::from(eye.coords), UnitQuaternion::from_rotation_matrix(&rot))
}

impl Walk {
    /// The walk through `scene` lasting `duration_s` seconds, deterministic for `seed`.
    pub fn new(scene: &Scene, duration_s: f64, seed: u64, cfg: &WalkConfig) -> Self {
        let mut rng = SimRng::keyed(seed, 0x3A1C, 0);
        let [lo, hi] = scene.room;
        let c = cfg.wall_clearance_m;
        let clamp =
            |p: Point3<f64>| Point3::new(p.x.clamp(lo.x + c, hi.x - c), p.y.clamp(lo.y + c, hi.y - c), p.z.clamp(lo.z + 0.9, hi.z - 0.3));
        let centre = Point3::new(0.5 * (lo.x + hi.x), 0.5 * (lo.y + hi.y), cfg.eye_height_m);
        let (mut eyes, mut targets) = (Vec::new(), Vec::new());
        let (wall_c, wall_n) = scene.flat_wall;
        for target in &scene.look_targets {
            let is_wall = (target - wall_c).norm() < 1e-6;
            if is_wall {
                // The flat-wall stretch: three key points sliding along the wall, facing it squarely.
                let along = wall_n.cross(&Vector3::z()).normalize();
                for k in [-1.0, 0.0, 1.0] {
                    let t = wall_c + along * (0.12 * k);
                    let e = t + wall_n * cfg.flat_wall_distance_m;
                    eyes.push(clamp(Point3::new(e.x, e.y, t.z + 0.02 * rng.normal())));
                    targets.push(t);
                }
                continue;
            }
            let mut dir = centre - target;
            dir.z = 0.0;
            let dir = if dir.norm() > 1e-6 { dir.normalize() } else { Vector3::x() };
            let dist = (cfg.view_distance_m + 0.15 * rng.normal()).clamp(0.6, 2.0);
            let mut e = target + dir * dist;
            e.z = cfg.eye_height_m + 0.08 * rng.normal();
            let e = clamp(e);
            eyes.push(e);
            targets.push(target + Vector3::new(0.05 * rng.normal(), 0.05 * rng.normal(), 0.03 * rng.normal()));
        }
        if eyes.is_empty() {
            eyes.push(centre);
            targets.push(centre + Vector3::x());
        }
        let mut shake = [(0.0, 0.0, [0.0; 6]); 4];
        for (k, s) in shake.iter_mut().enumerate() {
            let freq = [1.3, 2.9, 4.7, 7.1][k] * (1.0 + 0.1 * rng.normal());
            let amp = [1.0, 0.6, 0.35, 0.2][k];
            let mut phases = [0.0; 6];
            for p in phases.iter_mut() {
                *p = rng.range(0.0, std::f64::consts::TAU);
            }
            *s = (freq, amp, phases);
        }
        Walk { eyes, targets, duration_s: duration_s.max(1e-3), shake, cfg: cfg.clone() }
    }

    /// The duration of one loop, seconds.
    pub fn duration_s(&self) -> f64 {
        self.duration_s
    }

    /// The shortest loop duration, seconds, at which the smooth path stays within the walk's
    /// `max_speed_mps` and `max_turn_deg_s` (0 when neither limit is positive).
    pub fn min_physical_duration_s(&self) -> f64 {
        const STEPS_PER_KEY: usize = 64;
        let n = self.eyes.len();
        let steps = n * STEPS_PER_KEY;
        let du = n as f64 / steps as f64;
        let (mut max_dp, mut max_da) = (0.0f64, 0.0f64);
        let pose_at = |u: f64| look_at(&catmull_rom(&self.eyes, u), &catmull_rom(&self.targets, u));
        let mut prev = pose_at(0.0);
        for k in 1..=steps {
            let next = pose_at(k as f64 * du);
            max_dp = max_dp.max((next.translation.vector - prev.translation.vector).norm() / du);
            max_da = max_da.max(prev.rotation.angle_to(&next.rotation).to_degrees() / du);
            prev = next;
        }
        // u runs over n key points per loop: d/dt = d/du * n / duration.
        let mut d: f64 = 0.0;
        if self.cfg.max_speed_mps > 0.0 {
            d = d.max(max_dp * n as f64 / self.cfg.max_speed_mps);
        }
        if self.cfg.max_turn_deg_s > 0.0 {
            d = d.max(max_da * n as f64 / self.cfg.max_turn_deg_s);
        }
        d
    }

    /// The same walk traversed once in `duration_s` seconds.
    pub fn with_duration(mut self, duration_s: f64) -> Self {
        self.duration_s = duration_s.max(1e-3);
        self
    }

    /// The smooth (shake-free) pose at walk time `t_s` seconds.
    pub fn smooth_pose(&self, t_s: f64) -> Isometry3<f64> {
        let u = (t_s / self.duration_s).rem_euclid(1.0) * self.eyes.len() as f64;
        look_at(&catmull_rom(&self.eyes, u), &catmull_rom(&self.targets, u))
    }

    /// `world_from_rgb` at walk time `t_s` seconds, with hand shake.
    pub fn pose(&self, t_s: f64) -> Isometry3<f64> {
        let mut dt = Vector3::zeros();
        let mut dr = Vector3::zeros();
        for (freq, amp, ph) in &self.shake {
            let w = std::f64::consts::TAU * freq * t_s;
            for i in 0..3 {
                dt[i] += amp * (w + ph[i]).sin();
                dr[i] += amp * (w + ph[3 + i]).sin();
            }
        }
        let norm = 1.0 / 2.15;
        let shake = Isometry3::new(dt * norm * self.cfg.shake_m, dr * norm * self.cfg.shake_deg.to_radians());
        self.smooth_pose(t_s) * shake
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn walk_is_smooth_looks_at_things_and_faces_the_flat_wall() {
        let scene = crate::sim::toilet::toilet();
        let walk = Walk::new(&scene, 20.0, 1, &WalkConfig::default());
        let mut faced_wall = false;
        let dt = 1.0 / 30.0;
        for i in 0..600 {
            let t = i as f64 * dt;
            let (a, b) = (walk.pose(t), walk.pose(t + dt));
            let step = a.inverse() * b;
            assert!(step.translation.vector.norm() < 0.05, "jump at {t}: {}", step.translation.vector.norm());
            assert!(step.rotation.angle() < 0.1, "turn at {t}");
            let eye = a.translation.vector;
            assert!(eye.x > 0.3 && eye.x < 1.7 && eye.y > 0.3 && eye.y < 2.2);
            let fwd = a.rotation * Vector3::z();
            if fwd.dot(&-scene.flat_wall.1) > 0.97 {
                faced_wall = true;
            }
        }
        assert!(faced_wall);
        assert_eq!(walk.pose(3.3), Walk::new(&scene, 20.0, 1, &WalkConfig::default()).pose(3.3));
    }

    #[test]
    fn a_loop_stretched_to_its_physical_duration_keeps_to_the_pace_limits() {
        let cfg = WalkConfig::default();
        for scene in [crate::sim::toilet::toilet(), crate::sim::ward::ward()] {
            let fast = Walk::new(&scene, 1.0, 1, &cfg);
            let d = fast.min_physical_duration_s();
            assert!(d > 1.0, "a 1 s loop of a room must break the pace limits");
            let walk = fast.with_duration(d);
            let dt = 1.0 / 240.0;
            let (mut v, mut w) = (0.0f64, 0.0f64);
            for i in 0..(d / dt) as usize {
                let (a, b) = (walk.smooth_pose(i as f64 * dt), walk.smooth_pose((i + 1) as f64 * dt));
                v = v.max((b.translation.vector - a.translation.vector).norm() / dt);
                w = w.max(a.rotation.angle_to(&b.rotation).to_degrees() / dt);
            }
            assert!(v <= cfg.max_speed_mps * 1.02 && w <= cfg.max_turn_deg_s * 1.02, "speed {v} m/s, turn {w} deg/s");
            assert!(v >= cfg.max_speed_mps * 0.9 || w >= cfg.max_turn_deg_s * 0.9, "one limit binds: {v} m/s, {w} deg/s");
        }
    }
}
