//! The simulated rig: an RGB-D camera (the reference), a FLIR-Lepton-like thermal camera a few
//! centimetres to its right and a UV camera to its left, each with its own distortion.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde_json::json;

use crate::camera::PinholeCamera;
use crate::rig::{Rig, RigCamera, LEPTON_KELVIN_PER_COUNT};

/// Focal length in pixels of a camera `width` pixels wide with horizontal field of view `hfov_deg`.
fn focal_for_hfov(width: u32, hfov_deg: f64) -> f64 {
    width as f64 / 2.0 / (hfov_deg.to_radians() / 2.0).tan()
}

/// `cam_from_rgb` for a camera whose centre sits at `centre_in_rgb` (metres, RGB frame) and whose
/// axes are the RGB axes rotated by `roll, pitch, yaw` degrees (about the RGB z, x, y axes).
fn mount(centre_in_rgb: Vector3<f64>, roll_deg: f64, pitch_deg: f64, yaw_deg: f64) -> Isometry3<f64> {
    let rot = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), yaw_deg.to_radians())
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), pitch_deg.to_radians())
        * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), roll_deg.to_radians());
    let rgb_from_cam = Isometry3::from_parts(Translation3::from(centre_in_rgb), rot);
    rgb_from_cam.inverse()
}

/// The simulator's rig, fixed and deterministic: RGB-D 640x480 HFOV 69 deg; thermal 160x120
/// HFOV 57 deg, 3.5 cm right, 1.5 deg yaw; UV 640x480 HFOV 55 deg, 4 cm left, -1.2 deg yaw.
pub fn default_rig() -> Rig {
    let f_rgb = focal_for_hfov(640, 69.0);
    let rgb = PinholeCamera::ideal(640, 480, f_rgb, f_rgb * 1.0007, 321.7, 238.4).with_distortion([0.082, -0.171, 0.0009, -0.0006, 0.061]);
    let f_th = focal_for_hfov(160, 57.0);
    let thermal = PinholeCamera::ideal(160, 120, f_th, f_th * 0.9985, 80.9, 59.2).with_distortion([-0.284, 0.113, 0.0018, -0.0012, -0.016]);
    let f_uv = focal_for_hfov(640, 55.0);
    let uv = PinholeCamera::ideal(640, 480, f_uv, f_uv * 1.0012, 317.6, 243.1).with_distortion([0.113, -0.238, -0.0012, 0.0008, 0.097]);

    let mut rig = Rig::rgbd_only(rgb);
    rig.thermal = Some(RigCamera::new(thermal, mount(Vector3::new(0.035, 0.006, -0.004), 0.4, -0.6, 1.5)));
    rig.uv = Some(RigCamera::new(uv, mount(Vector3::new(-0.040, 0.004, -0.002), -0.3, 0.5, -1.2)));
    rig.thermal_kelvin_per_count = LEPTON_KELVIN_PER_COUNT;
    rig.extra.insert("provenance".into(), json!("spectramap simulator ground truth (sensors::sim::default_rig)"));
    rig
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rig::Spectrum;

    #[test]
    fn rig_matches_the_spec_and_round_trips() {
        let rig = default_rig();
        let th = rig.camera(Spectrum::Thermal).expect("thermal");
        let hfov = 2.0 * (80.0 / th.camera.fx).atan();
        assert!((hfov.to_degrees() - 57.0).abs() < 1e-9);
        // The thermal camera's centre in the RGB frame is 3.5 cm to the right.
        let centre = th.cam_from_rgb.inverse().translation.vector;
        assert!((centre.x - 0.035).abs() < 1e-12);
        let back = Rig::from_json(&rig.to_json(), "mem").expect("valid");
        let d = back.uv.as_ref().expect("uv").cam_from_rgb.inverse() * rig.uv.as_ref().expect("uv").cam_from_rgb;
        assert!(d.translation.vector.norm() < 1e-12 && d.rotation.angle() < 1e-9);
    }
}
