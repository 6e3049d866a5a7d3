//! Detection on simulated views that were once refused.

use calib::detect::{detect_board, DetectConfig};
use sensors::sim::{calibration_set, default_rig, write_calibration_set};
use sensors::Board;

/// Seed 6's RGB view 001 (`calib_views DIR 25 6`): a dark background patch in line with the board's
/// edge holes made a second hole set of equal support, and the view was refused as "the grid fits
/// the board in 2 ways". The hole set that lies on one plane (homography) is now taken; every
/// centre must be where the true pose projects that hole (holes 22 px apart, so a shifted
/// placement would be off by a whole step).
#[test]
fn a_background_patch_in_line_with_the_board_does_not_make_the_grid_ambiguous() {
    let rig = default_rig();
    let board = Board::default();
    let set = calibration_set(&rig, &board, 25, 6);
    let dir = tempfile::tempdir().expect("tempdir");
    write_calibration_set(&set, rig.thermal_kelvin_per_count, dir.path()).expect("write");
    let images = calib::dataset::load_folder(&dir.path().join("calib/rgb"), "rgb").expect("load");
    let (stem, img) = &images[1];
    assert_eq!(stem, "001");
    let d = detect_board(img, &board, &DetectConfig::default()).expect("view 001 detected");
    let pose = set.views[1].rgb_from_board;
    let worst = board
        .object_points()
        .iter()
        .zip(&d.centres)
        .map(|(o, c)| (rig.rgb.camera.project(&(pose * o)).expect("in front") - c).norm())
        .fold(0.0, f64::max);
    assert!(worst < 1.0, "worst centre {worst} px from the true projection");
}
