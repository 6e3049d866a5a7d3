//! Motion compensation across the thermal/UV skew: when the rig's pose is known at the RGB-D
//! stamp and at the thermal (or UV) stamp, a point of the RGB frame at the RGB-D stamp is moved
//! into the RGB frame at the other stamp before it is mapped into that camera.

use nalgebra::Isometry3;
use sensors::{Stamp, Trajectory};

/// Rig motion between the RGB-D stamp and the thermal / UV stamps.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MotionCompensation {
    /// Maps points of the RGB frame at the RGB-D stamp into the RGB frame at the thermal stamp.
    pub rgb_at_thermal_from_rgb: Option<Isometry3<f64>>,
    /// Maps points of the RGB frame at the RGB-D stamp into the RGB frame at the UV stamp.
    pub rgb_at_uv_from_rgb: Option<Isometry3<f64>>,
}

impl MotionCompensation {
    /// From world poses of the RGB camera at the RGB-D stamp and at the thermal / UV stamps.
    pub fn from_world_poses(
        world_from_rgb: &Isometry3<f64>,
        world_from_rgb_at_thermal: Option<&Isometry3<f64>>,
        world_from_rgb_at_uv: Option<&Isometry3<f64>>,
    ) -> Self {
        MotionCompensation {
            rgb_at_thermal_from_rgb: world_from_rgb_at_thermal.map(|w| w.inverse() * world_from_rgb),
            rgb_at_uv_from_rgb: world_from_rgb_at_uv.map(|w| w.inverse() * world_from_rgb),
        }
    }

    /// From a trajectory interpolated at the three stamps (each side is None when a stamp is not
    /// bracketed by poses at most `max_gap_s` seconds apart); None when the RGB-D stamp is not.
    pub fn from_trajectory(traj: &Trajectory, rgbd: Stamp, thermal: Option<Stamp>, uv: Option<Stamp>, max_gap_s: f64) -> Option<Self> {
        let at = |s: Stamp| interpolate(traj, s, max_gap_s);
        let w = at(rgbd)?;
        let th = thermal.and_then(at);
        let u = uv.and_then(at);
        Some(Self::from_world_poses(&w, th.as_ref(), u.as_ref()))
    }
}

/// The pose `world_from_rgb` at `stamp`, linearly interpolated (translation lerp, rotation slerp)
/// between the two poses around it if they are at most `max_gap_s` seconds apart; an exact
/// stamp match is returned as is.
pub fn interpolate(traj: &Trajectory, stamp: Stamp, max_gap_s: f64) -> Option<Isometry3<f64>> {
    let i = traj.stamps.partition_point(|s| *s < stamp);
    if i < traj.len() && traj.stamps[i] == stamp {
        return Some(traj.world_from_rgb[i]);
    }
    if i == 0 || i >= traj.len() {
        return None;
    }
    let (s0, s1) = (traj.stamps[i - 1], traj.stamps[i]);
    let gap = s1.secs_since(s0);
    if !(gap > 0.0 && gap <= max_gap_s) {
        return None;
    }
    let t = stamp.secs_since(s0) / gap;
    let (a, b) = (&traj.world_from_rgb[i - 1], &traj.world_from_rgb[i]);
    let translation = a.translation.vector.lerp(&b.translation.vector, t);
    let rotation = a.rotation.try_slerp(&b.rotation, t, 1e-9).unwrap_or(a.rotation);
    Some(Isometry3::from_parts(translation.into(), rotation))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Point3, Vector3};

    #[test]
    fn a_static_point_maps_to_where_the_moved_camera_sees_it() {
        let mut traj = Trajectory::default();
        traj.push(Stamp(0), Isometry3::identity());
        traj.push(Stamp(100_000_000), Isometry3::new(Vector3::new(0.1, 0.0, 0.0), Vector3::new(0.0, 0.2, 0.0)));
        let m = MotionCompensation::from_trajectory(&traj, Stamp(0), Some(Stamp(50_000_000)), None, 0.2).expect("bracketed");
        assert!(m.rgb_at_uv_from_rgb.is_none());
        let mid = interpolate(&traj, Stamp(50_000_000), 0.2).expect("mid");
        assert!((mid.translation.vector.x - 0.05).abs() < 1e-12 && (mid.rotation.angle() - 0.1).abs() < 1e-9);
        // A world point seen at the RGB-D stamp, mapped by the compensation, equals the point in
        // the camera frame at the thermal stamp.
        let p_rgb = Point3::new(0.3, -0.1, 2.0);
        let p_world = traj.world_from_rgb[0] * p_rgb;
        let want = mid.inverse() * p_world;
        let got = m.rgb_at_thermal_from_rgb.expect("thermal") * p_rgb;
        assert!((got - want).norm() < 1e-12);
        assert!(interpolate(&traj, Stamp(200_000_000), 0.2).is_none());
        assert!(interpolate(&traj, Stamp(50_000_000), 0.05).is_none(), "gap too wide");
    }
}
