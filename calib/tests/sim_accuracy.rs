//! Accuracy on a small simulated calibration set against the simulator's ground truth
//! (`sensors::sim::default_rig`). The full 25-view evaluation is `examples/eval_sim.rs`.

use calib::evaluate::{compare, table};
use calib::{calibrate_rig, CalibConfig, CalibInput};
use sensors::sim::{calibration_set, default_rig};
use sensors::{Board, Image};

fn luma(img: &Image<[u8; 3]>) -> Image<f32> {
    Image {
        width: img.width,
        height: img.height,
        data: img.data.iter().map(|p| 0.299 * p[0] as f32 + 0.587 * p[1] as f32 + 0.114 * p[2] as f32).collect(),
    }
}

#[test]
fn simulated_rig_is_recovered() {
    let rig = default_rig();
    let board = Board::default();
    let set = calibration_set(&rig, &board, 12, 11);
    let mut input = CalibInput { board, ..Default::default() };
    for (i, v) in set.views.iter().enumerate() {
        let stem = format!("{i:03}");
        input.rgb.push((stem.clone(), luma(&v.rgb)));
        input.thermal.push((stem.clone(), v.thermal_kelvin.clone()));
        input.uv.push((stem, v.uv.clone()));
    }
    let result = calibrate_rig(&input, &CalibConfig::default()).expect("calibrates");
    let rows = compare(&result, &rig);
    println!("{}", table(&rows));
    for r in &rows {
        match r.camera.as_str() {
            "rgb" | "uv" => {
                // The targets.
                assert!(r.rms_px <= 0.15, "{}: RMS {}", r.camera, r.rms_px);
                assert!(r.focal_error_pct <= 0.5, "{}: focal {} %", r.camera, r.focal_error_pct);
                assert!(r.detection_rate >= 0.95, "{}: detection {}", r.camera, r.detection_rate);
            }
            _ => {
                // Thermal: the targets; on this 12-view set the detector finds all 12 views,
                // RMS 0.048 px, focal 0.012 %, t 0.28 mm, R 0.098 deg (docs/calibration.md, session 6).
                assert!(r.rms_px <= 0.2, "thermal RMS {}", r.rms_px);
                assert!(r.focal_error_pct <= 0.5, "thermal focal {} %", r.focal_error_pct);
                assert!(r.detection_rate >= 0.95, "thermal detection {}", r.detection_rate);
            }
        }
        if r.camera == "rgb" {
            // The issue asks for 1 px; with each camera weighted by its own centre noise in the joint
            // step this set gives RMS 0.015 px and 0.00 px (0.022 px and 0.19 px unweighted,
            // docs/calibration.md, session 6), so the bounds are tighter than the issue's.
            assert!(r.principal_point_error_px <= 0.1, "rgb principal point {} px", r.principal_point_error_px);
            assert!(r.rms_px <= 0.02, "rgb RMS {} px", r.rms_px);
        }
        if r.camera == "uv" {
            assert!(r.translation_error_mm.expect("joint") <= 2.0 && r.rotation_error_deg.expect("joint") <= 0.2, "{r:?}");
        }
        if r.camera == "thermal" {
            assert!(r.translation_error_mm.expect("joint") <= 2.0 && r.rotation_error_deg.expect("joint") <= 0.2, "{r:?}");
        }
    }
}
