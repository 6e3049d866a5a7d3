//! Compares one camera's detected hole centres with the simulator's ground truth, view by view:
//! `cargo run --release -p calib --example detect_vs_truth -- DIR [rgb|thermal|uv] [-v] [--config PATH]
//! [--csv PATH] [--dump STEM/HOLE]` where DIR is a simulated calibration set (`cargo run -p sensors --example calib_views -- DIR`).
//!
//! The truth of a hole is the area centroid of its imaged rim (projected with the true intrinsics,
//! distortion and pose), i.e. what a perfect centroid detector returns. Per detected view it prints
//! the RMS and worst centre error (px), and over all views the RMS of holes next to the plate's
//! edge (first or last row, first or last hole of a row) and of inner holes. For rejected views it
//! prints the reason and, with `-v`, which holes have no candidate within a third of the spacing
//! and which candidates lie on no hole. With `-v` and `--dump STEM/HOLE` it prints the image and
//! its hole depth around that hole.
//!
//! Detector settings for comparisons: `--config PATH` reads a `CalibConfig` JSON (fields left out
//! keep their defaults; e.g. `{"detect": {"window_between_neighbours": false, "edge_fit_max_snr": 0,
//! "upsample_small": false, "refine_iterations": 4}, "thermal_small_hole_px": 2}`), and the camera's
//! detector settings are derived from it as `calibrate_rig` does (the thermal camera takes
//! `thermal_small_hole_px` and `thermal_hole_model_fit`). `--csv PATH` writes every hole's truth and detection
//! (`stem,hole,truth_x,truth_y,det_x,det_y`, NaN for a rejected view), as
//! `bench/calib_vs_opencv.py --centres` does.

use std::path::PathBuf;

use calib::bias::centroid_offset;
use calib::detect::{blobs, detect_board, normalise, DetectConfig};
use nalgebra::{Isometry3, Matrix4, Point2};
use sensors::rig::isometry_from_matrix;
use sensors::{Board, Rig, Spectrum};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let usage = "usage: detect_vs_truth DIR [rgb|thermal|uv] [-v] [--config PATH] [--csv PATH] [--dump STEM/HOLE]";
    let (mut positional, mut verbose, mut config_path, mut csv_path, mut dump_at) = (Vec::new(), false, None, None, None);
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "-v" => verbose = true,
            "--config" => config_path = Some(args.next().ok_or(usage)?),
            "--csv" => csv_path = Some(args.next().ok_or(usage)?),
            "--dump" => dump_at = Some(args.next().ok_or(usage)?),
            _ if a.starts_with('-') => return Err(format!("unknown option {a}; {usage}").into()),
            _ => positional.push(a),
        }
    }
    let mut positional = positional.into_iter();
    let dir = PathBuf::from(positional.next().ok_or(usage)?);
    let camera = positional.next().unwrap_or_else(|| "thermal".into());
    let spectrum = match camera.as_str() {
        "rgb" => Spectrum::Rgb,
        "thermal" => Spectrum::Thermal,
        "uv" => Spectrum::Uv,
        _ => return Err(usage.into()),
    };
    let board = Board::load(&dir.join("calib/board.json"))?;
    let rig = Rig::load(&dir.join("gt/rig.json"))?;
    let cam = rig.camera(spectrum).ok_or("camera missing from the ground-truth rig")?;
    let k = {
        let c = &cam.camera;
        let d = c.distortion;
        [c.fx, c.fy, c.cx, c.cy, d[0], d[1], d[2], d[3], d[4]]
    };
    let views: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("gt/calib_views.json"))?)?;
    let views = views["views"].as_array().ok_or("calib_views.json: no views")?;
    let images = calib::dataset::load_folder(&dir.join("calib").join(&camera), &camera)?;
    let calib_config: calib::CalibConfig = match &config_path {
        Some(path) => {
            serde_json::from_str(&std::fs::read_to_string(path).map_err(|e| format!("{path}: {e}"))?).map_err(|e| format!("{path}: {e}"))?
        }
        None => calib::CalibConfig::default(),
    };
    let mut config: DetectConfig = calib_config.detect.clone();
    if spectrum == Spectrum::Thermal {
        config.small_hole_px = calib_config.thermal_small_hole_px;
        config.hole_model_fit = calib_config.thermal_hole_model_fit;
    }
    let (mut edge_sq, mut edge_n, mut inner_sq, mut inner_n, mut found) = (0.0, 0usize, 0.0, 0usize, 0usize);
    let [per_row, rows] = board.pattern_size;
    // With --csv PATH, every hole's truth and detection (NaN when rejected): stem,hole,tx,ty,dx,dy.
    let mut csv = match &csv_path {
        Some(p) => Some(std::io::BufWriter::new(std::fs::File::create(p).map_err(|e| format!("{p}: {e}"))?)),
        None => None,
    };
    for (i, (stem, img)) in images.iter().enumerate() {
        let rows_json = views.get(i).map(|v| &v["rgb_from_board"]).ok_or("fewer poses than images")?;
        let m: Vec<f64> = rows_json
            .as_array()
            .ok_or("bad pose")?
            .iter()
            .flat_map(|r| r.as_array().into_iter().flatten())
            .filter_map(|x| x.as_f64())
            .collect();
        let rgb_from_board = isometry_from_matrix(&Matrix4::from_row_slice(&m), "calib_views.json", "rgb_from_board")?;
        let cam_from_board: Isometry3<f64> = cam.cam_from_rgb * rgb_from_board;
        let truth: Vec<Point2<f64>> = board
            .object_points()
            .iter()
            .map(|p| {
                let c = cam.camera.project(&(cam_from_board * p)).unwrap_or(Point2::new(f64::NAN, f64::NAN));
                c + centroid_offset(&k, &cam_from_board, p, 0.5 * board.hole_diameter_m).unwrap_or_default()
            })
            .collect();
        let spacing = (truth[0] - truth[1]).norm() / 2.0;
        let det = detect_board(img, &board, &config);
        if let Some(f) = csv.as_mut() {
            use std::io::Write;
            for (h, t) in truth.iter().enumerate() {
                let d = det.as_ref().ok().map(|d| d.centres[h]).unwrap_or(Point2::new(f64::NAN, f64::NAN));
                writeln!(f, "{stem},{h},{},{},{},{}", t.x, t.y, d.x, d.y)?;
            }
        }
        match det {
            Ok(d) => {
                found += 1;
                let errs: Vec<f64> = d.centres.iter().zip(&truth).map(|(a, b)| (a - b).norm()).collect();
                let rms = (errs.iter().map(|e| e * e).sum::<f64>() / errs.len() as f64).sqrt();
                let (worst, w) = errs.iter().enumerate().fold((0, 0.0), |a, (k, &e)| if e > a.1 { (k, e) } else { a });
                println!("{stem}: ok  rms {rms:.3} px  worst hole {worst} {w:.3} px  spacing {spacing:.1} px");
                if rms > 1.0 {
                    println!("    WRONG ORDER: detected hole -> nearest true hole (px):");
                    for (h, c) in d.centres.iter().enumerate() {
                        let (t, e) = truth.iter().enumerate().map(|(t, p)| (t, (c - p).norm())).fold((0, f64::INFINITY), |a, b| {
                            if b.1 < a.1 {
                                b
                            } else {
                                a
                            }
                        });
                        print!(" {h}->{t} ({e:.1})");
                    }
                    println!();
                    diagnose(img, &board, &truth, spacing, &config);
                    continue;
                }
                for (h, e) in errs.iter().enumerate() {
                    let (r, j) = (h / per_row as usize, h % per_row as usize);
                    let edge = r == 0 || r + 1 == rows as usize || j == 0 || j + 1 == per_row as usize;
                    if edge {
                        edge_sq += e * e;
                        edge_n += 1;
                    } else {
                        inner_sq += e * e;
                        inner_n += 1;
                    }
                    if verbose && *e > 0.4 {
                        let dv = d.centres[h] - truth[h];
                        println!("    hole {h} (row {r}, {j}) off ({:+.2}, {:+.2}) px", dv.x, dv.y);
                        if dump_at.as_deref() == Some(format!("{stem}/{h}").as_str()) {
                            dump(img, truth[h]);
                        }
                    }
                }
            }
            Err(e) => {
                println!("{stem}: REJECTED ({e})  spacing {spacing:.1} px");
                if verbose {
                    diagnose(img, &board, &truth, spacing, &config);
                }
            }
        }
    }
    println!("detected {found} of {}", images.len());
    println!(
        "centre error RMS: edge holes {:.3} px ({edge_n}), inner holes {:.3} px ({inner_n})",
        (edge_sq / edge_n.max(1) as f64).sqrt(),
        (inner_sq / inner_n.max(1) as f64).sqrt()
    );
    Ok(())
}

/// Prints the holes without a strong or weak candidate near them and the strong candidates on no hole.
fn diagnose(img: &sensors::Image<f32>, board: &Board, truth: &[Point2<f64>], spacing: f64, config: &DetectConfig) {
    let windows = normalise::default_half_windows(img.width, img.height);
    let limits = blobs::BlobLimits {
        min_area: config.min_area_px,
        max_area: (img.width as f64 * img.height as f64) / board.len() as f64,
        thresholds: config.thresholds.clone(),
    };
    let scores = normalise::hole_scores(img, &windows, true);
    let unsplit = blobs::find_blobs(&scores, &limits);
    let cands = calib::detect::split_candidates(unsplit.clone(), &scores, &windows, &limits, config);
    let weak = blobs::find_peaks(&scores, config.weak_min_score, config.weak_min_area_px, limits.max_area);
    let near = |set: &[blobs::Blob], p: Point2<f64>| set.iter().map(|b| (b.centre - p).norm()).fold(f64::INFINITY, f64::min);
    for (h, &t) in truth.iter().enumerate() {
        let (ds, dw) = (near(&cands, t), near(&weak, t));
        if ds > spacing / 3.0 {
            println!("    hole {h} at ({:.1}, {:.1}): nearest strong {ds:.2} px, weak {dw:.2} px", t.x, t.y);
        } else if ds > 0.5 {
            println!("    hole {h} at ({:.1}, {:.1}): strong candidate {ds:.2} px off", t.x, t.y);
        }
    }
    for b in &cands {
        let d = truth.iter().map(|t| (b.centre - t).norm()).fold(f64::INFINITY, f64::min);
        if d > spacing / 4.0 && d < 3.0 * spacing && inside_board(b.centre, truth, spacing) {
            let new = if unsplit.iter().any(|u| (u.centre - b.centre).norm() < 0.01) { "" } else { " (split)" };
            println!(
                "    strong candidate{new} at ({:.1}, {:.1}) area {:.0} support {} is {d:.2} px from any hole",
                b.centre.x, b.centre.y, b.area, b.support
            );
        }
    }
}

/// Whether a point is within two spacings of some hole (near the board, not in the background).
fn inside_board(p: Point2<f64>, truth: &[Point2<f64>], spacing: f64) -> bool {
    truth.iter().any(|t| (p - t).norm() < 2.0 * spacing)
}

/// Prints the image and its padded hole depth around `at` (debugging aid, `DUMP=stem/hole`).
fn dump(img: &sensors::Image<f32>, at: Point2<f64>) {
    let depth = normalise::hole_depth_padded(img, 6, true);
    let (cu, cv) = (at.x.round() as i64, at.y.round() as i64);
    println!("    truth ({:.2}, {:.2}); image | depth, rows {}..", at.x, at.y, cv - 6);
    for v in cv - 6..=cv + 6 {
        let mut line = String::new();
        for u in cu - 6..=cu + 6 {
            let ok = u >= 0 && v >= 0 && u < img.width as i64 && v < img.height as i64;
            line += &if ok { format!("{:6.1}", img.data[(v * img.width as i64 + u) as usize]) } else { "     .".into() };
        }
        line += " |";
        for u in cu - 6..=cu + 6 {
            let ok = u >= 0 && v >= 0 && u < img.width as i64 && v < img.height as i64;
            line += &if ok { format!("{:5.1}", depth.data[(v * img.width as i64 + u) as usize]) } else { "    .".into() };
        }
        println!("    {line}");
    }
}
