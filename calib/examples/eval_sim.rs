//! Calibrates a simulated calibration set and compares with its ground truth:
//! `cargo run --release -p calib --example eval_sim -- [--config PATH] DIR [DIR ...]` where each DIR
//! holds `calib/{rgb,thermal,uv}`, `calib/board.json` and `gt/rig.json` (as
//! `cargo run -p sensors --example calib_views -- DIR` writes). `--config PATH` reads the
//! `CalibConfig` from a JSON file (fields left out keep their defaults), to compare settings.

use std::path::PathBuf;
use std::time::Instant;

use calib::{calibrate_rig, CalibConfig, CalibInput};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let usage = "usage: eval_sim [--config PATH] DIR [DIR ...]";
    let (mut dirs, mut config_path) = (Vec::new(), None);
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--config" => config_path = Some(args.next().ok_or(usage)?),
            _ if a.starts_with('-') => return Err(format!("unknown option {a}; {usage}").into()),
            _ => dirs.push(PathBuf::from(a)),
        }
    }
    if dirs.is_empty() {
        return Err(usage.into());
    }
    let config: CalibConfig = match &config_path {
        Some(path) => {
            serde_json::from_str(&std::fs::read_to_string(path).map_err(|e| format!("{path}: {e}"))?).map_err(|e| format!("{path}: {e}"))?
        }
        None => CalibConfig::default(),
    };
    for dir in &dirs {
        println!("{}:", dir.display());
        eval(dir, &config)?;
    }
    Ok(())
}

/// Calibrates one simulated set with `config` and prints its errors against the truth.
fn eval(dir: &std::path::Path, config: &CalibConfig) -> Result<(), Box<dyn std::error::Error>> {
    let board = sensors::Board::load(&dir.join("calib/board.json"))?;
    let truth = sensors::Rig::load(&dir.join("gt/rig.json"))?;
    let t0 = Instant::now();
    let input = CalibInput {
        board,
        rgb: calib::dataset::load_folder(&dir.join("calib/rgb"), "rgb")?,
        thermal: calib::dataset::load_folder(&dir.join("calib/thermal"), "thermal")?,
        uv: calib::dataset::load_folder(&dir.join("calib/uv"), "uv")?,
    };
    let t1 = Instant::now();
    let result = calibrate_rig(&input, config)?;
    let t2 = Instant::now();
    println!("{}", calib::evaluate::table(&calib::evaluate::compare(&result, &truth)));
    println!("load {:.2} s, calibrate {:.2} s", (t1 - t0).as_secs_f64(), (t2 - t1).as_secs_f64());
    for c in &result.report.cameras {
        for v in c.views.iter().filter(|v| !v.used) {
            println!("{} {}: {}", c.camera, v.stem, v.reason.as_deref().unwrap_or(""));
        }
    }
    Ok(())
}
