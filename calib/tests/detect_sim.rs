//! Detection on simulated views that were once refused.

use calib::detect::{detect_board, DetectConfig};
use nalgebra::{Isometry3, Point2};
use sensors::sim::{calibration_set, default_rig, write_calibration_set, CalibrationSet};
use sensors::{Board, Image, PinholeCamera};

/// The simulated calibration set of `seed` (25 views, the default board), written and read back
/// as `spectramap calibrate` reads it, and view `index`'s image from `camera`'s folder.
fn simulated_view(seed: u64, camera: &str, index: usize) -> (CalibrationSet, Image<f32>) {
    let rig = default_rig();
    let set = calibration_set(&rig, &Board::default(), 25, seed);
    let dir = tempfile::tempdir().expect("tempdir");
    write_calibration_set(&set, rig.thermal_kelvin_per_count, dir.path()).expect("write");
    let mut images = calib::dataset::load_folder(&dir.path().join("calib").join(camera), camera).expect("load");
    let (stem, img) = images.swap_remove(index);
    assert_eq!(stem, format!("{index:03}"));
    (set, img)
}

/// Largest distance (pixels) between the detected `centres` and where `camera` at `cam_from_board`
/// projects the board's holes.
fn worst_centre_px(board: &Board, camera: &PinholeCamera, cam_from_board: &Isometry3<f64>, centres: &[Point2<f64>]) -> f64 {
    board
        .object_points()
        .iter()
        .zip(centres)
        .map(|(o, c)| (camera.project(&(cam_from_board * o)).expect("in front") - c).norm())
        .fold(0.0, f64::max)
}

/// Seed 6's RGB view 001 (`calib_views DIR 25 6`): a dark background patch in line with the board's
/// edge holes made a second hole set of equal support, and the view was refused as "the grid fits
/// the board in 2 ways". The hole set that lies on one plane (homography) is now taken; every
/// centre must be where the true pose projects that hole (holes 22 px apart, so a shifted
/// placement would be off by a whole step).
#[test]
fn a_background_patch_in_line_with_the_board_does_not_make_the_grid_ambiguous() {
    let (rig, board) = (default_rig(), Board::default());
    let (set, img) = simulated_view(6, "rgb", 1);
    let d = detect_board(&img, &board, &DetectConfig::default()).expect("view 001 detected");
    let worst = worst_centre_px(&board, &rig.rgb.camera, &set.views[1].rgb_from_board, &d.centres);
    assert!(worst < 1.0, "worst centre {worst} px from the true projection");
}

/// Seed 5's thermal view 008 (`calib_views DIR 25 5`): a steep board whose holes are 4.4 px apart
/// along one diagonal, ordered only in the image upsampled 3x, where hole 41's candidate covers
/// half of it and its refinement moves 2.5 px (0.8 native px) to the hole's centre; it was refused
/// as "moved while refining: not a clean hole". A candidate under half its neighbours' area may
/// now move by half their radius and a pixel; every centre must be where the true pose projects it.
#[test]
fn a_steep_thermal_view_whose_candidate_covers_part_of_a_hole_is_detected() {
    let (rig, board) = (default_rig(), Board::default());
    let (set, img) = simulated_view(5, "thermal", 8);
    let calib_config = calib::CalibConfig::default();
    let config = DetectConfig {
        small_hole_px: calib_config.thermal_small_hole_px,
        hole_model_fit: calib_config.thermal_hole_model_fit,
        ..DetectConfig::default()
    };
    let d = detect_board(&img, &board, &config).expect("view 008 detected");
    let thermal = rig.thermal.as_ref().expect("thermal camera");
    let worst = worst_centre_px(&board, &thermal.camera, &(thermal.cam_from_rgb * set.views[8].rgb_from_board), &d.centres);
    // Neighbouring holes are 4.4 px apart: a shifted placement would be off by that much.
    assert!(worst < 1.0, "worst centre {worst} px from the true projection");
}
