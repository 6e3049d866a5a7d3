//! Bad input gives clear errors naming the camera, file or field, and no rig.

use calib::{calibrate_rig, CalibConfig, CalibError, CalibInput};
use sensors::{Board, Image};

fn blank(w: u32, h: u32) -> Image<f32> {
    Image::filled(w, h, 100.0)
}

#[test]
fn too_few_views_is_refused_with_reasons() {
    let input = CalibInput { thermal: (0..5).map(|i| (format!("{i:03}"), blank(160, 120))).collect(), ..Default::default() };
    let e = calibrate_rig(&input, &CalibConfig::default()).unwrap_err();
    assert!(matches!(e, CalibError::TooFewViews { usable: 0, .. }), "{e}");
    let text = e.to_string();
    assert!(text.contains("thermal") && text.contains("refusing") && text.contains("000"), "{text}");
}

#[test]
fn wrong_size_and_bad_board_are_named() {
    let mut input = CalibInput { thermal: vec![("000".into(), blank(160, 120)), ("001".into(), blank(320, 240))], ..Default::default() };
    let e = calibrate_rig(&input, &CalibConfig::default()).unwrap_err().to_string();
    assert!(e.contains("thermal") && e.contains("001") && e.contains("320x240") && e.contains("160x120"), "{e}");
    input.board = Board { pattern_size: [1, 11], ..Board::default() };
    let e = calibrate_rig(&input, &CalibConfig::default()).unwrap_err().to_string();
    assert!(e.contains("pattern_size"), "{e}");
    let e = calibrate_rig(&CalibInput::default(), &CalibConfig::default()).unwrap_err().to_string();
    assert!(e.contains("no images"), "{e}");
}

#[test]
fn too_few_detected_views_name_the_count_without_a_dangling_list() {
    let rig = sensors::sim::default_rig();
    let set = sensors::sim::calibration_set(&rig, &Board::default(), 2, 1);
    let thermal = set.views.iter().enumerate().map(|(i, v)| (format!("{i:03}"), v.thermal_kelvin.clone())).collect();
    let input = CalibInput { board: set.board.clone(), thermal, ..Default::default() };
    let text = calibrate_rig(&input, &CalibConfig::default()).unwrap_err().to_string();
    assert!(text.contains("only 2 usable views") && text.contains("0 of 2 images rejected by detection"), "{text}");
    assert!(!text.trim_end().ends_with(';'), "{text}");
}
