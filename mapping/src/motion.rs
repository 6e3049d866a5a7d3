//! The constant-velocity motion model used to compensate the rig's motion across the
//! thermal/UV skew.

use nalgebra::{Isometry3, Translation3};

/// Largest pose gap over which the velocity is trusted, seconds.
const MAX_VELOCITY_GAP_S: f64 = 0.5;

/// Maps points of the RGB frame at a frame's stamp into the RGB frame `skew_s` seconds later,
/// assuming the velocity between `world_from_rgb0` and `world_from_rgb1` (`dt_s` apart) holds.
/// None when the poses are too far apart in time to say.
pub fn skew_motion(world_from_rgb0: &Isometry3<f64>, world_from_rgb1: &Isometry3<f64>, dt_s: f64, skew_s: f64) -> Option<Isometry3<f64>> {
    if !(dt_s > 1e-6 && dt_s <= MAX_VELOCITY_GAP_S) || !skew_s.is_finite() {
        return None;
    }
    // rgb0_from_rgb1: the motion over dt, expressed in the earlier frame.
    let step = world_from_rgb0.inverse() * world_from_rgb1;
    let f = skew_s / dt_s;
    let rot = step.rotation.powf(f);
    let moved = Isometry3::from_parts(Translation3::from(step.translation.vector * f), rot);
    // world_from_rgb(t + skew) = world_from_rgb(t) * moved, so rgb(t+skew)_from_rgb(t) = moved^-1.
    Some(moved.inverse())
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn half_a_step_forward_moves_points_back_by_half_the_motion() {
        let p0 = Isometry3::identity();
        let p1 = Isometry3::translation(0.02, 0.0, 0.0); // 2 cm per 1/30 s
        let m = skew_motion(&p0, &p1, 1.0 / 30.0, 1.0 / 60.0).expect("velocity known");
        let p = m * nalgebra::Point3::new(0.0, 0.0, 1.0);
        assert!((p.coords - Vector3::new(-0.01, 0.0, 1.0)).norm() < 1e-12);
        assert!(skew_motion(&p0, &p1, 3.0, 0.01).is_none());
    }
}
