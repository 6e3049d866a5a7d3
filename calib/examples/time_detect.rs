//! Times the detector on one image per camera folder: `time_detect DIR/calib STEM`.

use std::path::PathBuf;
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut a = std::env::args().skip(1);
    let dir = PathBuf::from(a.next().ok_or("usage: time_detect CALIB_DIR STEM")?);
    let stem = a.next().unwrap_or_else(|| "000".into());
    let board = sensors::Board::load(&dir.join("board.json"))?;
    for cam in ["rgb", "thermal", "uv"] {
        let img = calib::dataset::load_grey(&dir.join(cam).join(format!("{stem}.png")))?;
        let t = Instant::now();
        let r = calib::detect::detect_board(&img, &board, &calib::detect::DetectConfig::default());
        println!("{cam}: {:.3} s: {:?}", t.elapsed().as_secs_f64(), r.as_ref().map(|d| d.centres[0]).map_err(|e| e.clone()));
    }
    Ok(())
}
