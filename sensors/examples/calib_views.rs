//! Writes a simulated calibration set: `cargo run -p sensors --example calib_views -- OUT_DIR [N_VIEWS] [SEED]`.

use std::path::PathBuf;

use sensors::sim::{calibration_set, default_rig, write_calibration_set};
use sensors::Board;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let out = PathBuf::from(args.next().ok_or("usage: calib_views OUT_DIR [N_VIEWS] [SEED]")?);
    let n: usize = args.next().map(|s| s.parse()).transpose()?.unwrap_or(25);
    let seed: u64 = args.next().map(|s| s.parse()).transpose()?.unwrap_or(1);
    let rig = default_rig();
    let set = calibration_set(&rig, &Board::default(), n, seed);
    write_calibration_set(&set, rig.thermal_kelvin_per_count, &out)?;
    rig.save(&out.join("gt").join("rig.json"))?;
    println!("wrote {} views to {}", set.views.len(), out.display());
    Ok(())
}
