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

/// Focal length bound, percent (issue: 0.5 %). This set gives 0.008 / 0.012 / 0.016 % (RGB, thermal, UV); the six
/// 25-view sets of docs/calibration.md session 7 at most 0.023 / 0.072 / 0.037 %.
const FOCAL_PCT: f64 = 0.1;
/// cam_from_rgb translation bound, millimetres (issue: 2 mm). This set: thermal 0.28, UV 0.03 mm; the six 25-view
/// sets at most 0.64 and 0.20 mm. (Rotation: thermal keeps the 0.2 deg, measured 0.098; UV 0.020, bounded
/// at 0.1 deg.)
const T_MM: f64 = 1.0;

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
                assert!(r.focal_error_pct <= FOCAL_PCT, "{}: focal {} %", r.camera, r.focal_error_pct);
                assert!(r.detection_rate >= 0.95, "{}: detection {}", r.camera, r.detection_rate);
            }
            _ => {
                // Thermal: the targets; on this 12-view set the detector finds all 12 views,
                // RMS 0.048 px (bounded at 0.1 px, issue 0.2; the six 25-view sets of session 7 at most 0.077 px),
                // focal 0.012 %, t 0.28 mm, R 0.098 deg (docs/calibration.md, session 6).
                assert!(r.rms_px <= 0.1, "thermal RMS {}", r.rms_px);
                assert!(r.focal_error_pct <= FOCAL_PCT, "thermal focal {} %", r.focal_error_pct);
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
            assert!(r.translation_error_mm.expect("joint") <= T_MM && r.rotation_error_deg.expect("joint") <= 0.1, "{r:?}");
        }
        if r.camera == "thermal" {
            assert!(r.translation_error_mm.expect("joint") <= T_MM && r.rotation_error_deg.expect("joint") <= 0.2, "{r:?}");
        }
    }
}
