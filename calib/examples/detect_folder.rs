//! Runs the board detector on every image of one folder and prints, per image, the result or the
//! rejection reason, then the detection rate: `cargo run --release -p calib --example detect_folder
//! -- BOARD_JSON DIR [--centres]` (e.g. `/tmp/simcal/calib/board.json /tmp/simcal/calib/thermal`).
//! With `--centres` every detected centre is printed at full precision (pixels), so the output
//! of two builds can be compared with `diff` to show a change left the detections bit-identical.

use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut a = std::env::args().skip(1);
    let board = sensors::Board::load(&PathBuf::from(a.next().ok_or("usage: detect_folder BOARD_JSON DIR")?))?;
    let dir = PathBuf::from(a.next().ok_or("usage: detect_folder BOARD_JSON DIR")?);
    let centres = a.next().is_some_and(|s| s == "--centres");
    let images = calib::dataset::load_folder(&dir, "camera")?;
    let mut found = 0;
    for (stem, img) in &images {
        match calib::detect::detect_board(img, &board, &calib::detect::DetectConfig::default()) {
            Ok(d) => {
                found += 1;
                println!("{stem}: ok ({:?})", d.polarity);
                if centres {
                    for (c, s) in d.centres.iter().zip(&d.shapes) {
                        println!("  {:?} {:?} {:?} {:?} {:?}", c.x, c.y, s[(0, 0)], s[(0, 1)], s[(1, 1)]);
                    }
                }
            }
            Err(e) => println!("{stem}: {e}"),
        }
    }
    println!("detected {found} of {} ({:.1} %)", images.len(), 100.0 * found as f64 / images.len().max(1) as f64);
    Ok(())
}
