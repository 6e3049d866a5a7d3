//! Detection and calibration on 24 real thermal images of a heated 4x3 symmetric circle grid
//! (discocal, 640x512, strong lens distortion); OpenCV's findCirclesGrid orders 11 of them.

use std::path::Path;

use sensors::{Board, Pattern};

fn folder() -> Option<&'static Path> {
    // The integration tree sits at /work/main (data at ../../shared); worktrees one level deeper.
    let candidates: [&'static str; 2] = [
        concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/data/discocal_circle_grid/tir"),
        concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data/discocal_circle_grid/tir"),
    ];
    let found = candidates.into_iter().map(Path::new).find(|p| p.is_dir());
    if found.is_none() {
        println!("skipping: the discocal thermal images are absent ({})", candidates[0]);
    }
    found
}

fn board() -> Board {
    Board { pattern: Pattern::SymmetricCircles, pattern_size: [4, 3], spacing_m: 0.09, hole_diameter_m: 0.06 }
}

#[test]
fn real_thermal_detection_rate() {
    let Some(dir) = folder() else { return };
    let views = calib::dataset::load_folder(dir, "thermal").expect("loads");
    let cfg = calib::detect::DetectConfig::default();
    let mut ok = 0;
    for (stem, img) in &views {
        match calib::detect::detect_board(img, &board(), &cfg) {
            Ok(_) => ok += 1,
            Err(r) => println!("{stem}: rejected: {r}"),
        }
    }
    println!("spectramap detected the board in {ok}/{} real thermal images (OpenCV findCirclesGrid: 11/24)", views.len());
    assert!(ok >= 20, "detected only {ok}");

    // Calibrate the thermal camera alone from the same images.
    let input = calib::CalibInput { board: board(), thermal: views, ..Default::default() };
    let result = calib::calibrate_rig(&input, &calib::CalibConfig::default()).expect("calibrates");
    assert!(result.rig.is_none(), "no RGB camera: intrinsics only");
    let th = &result.cameras[&sensors::Spectrum::Thermal];
    let rms = th.extra["rms_px"].as_f64().expect("rms");
    println!(
        "real thermal: fx {:.2} fy {:.2} cx {:.2} cy {:.2} k {:?}, RMS {rms:.3} px over {} views",
        th.camera.fx, th.camera.fy, th.camera.cx, th.camera.cy, th.camera.distortion, th.extra["views_used"]
    );
    assert!(rms < 1.0, "RMS {rms} px");
    assert!((th.camera.fx - th.camera.fy).abs() < 0.05 * th.camera.fx);
}
