//! The criterion case `odometry_640x480/7scenes_depth_only` without criterion, for instruction
//! counts: the first 10 7-Scenes frames tracked (depth only) to fill the local map, then the 11th
//! frame tracked `REPEATS` times, each on a fresh clone of the warmed odometry, as the bench does
//! (the clone is counted; its drop is not, as the bench drops it outside the timing).
//! The count of one bench iteration is the difference of two runs divided by the repeats:
//!
//!     RAYON_NUM_THREADS=1 valgrind --tool=callgrind $CARGO_TARGET_DIR/release/examples/bench_frame_instructions DIR 0
//!     RAYON_NUM_THREADS=1 valgrind --tool=callgrind $CARGO_TARGET_DIR/release/examples/bench_frame_instructions DIR 10
//!
//! (DIR = `/work/shared/data/7scenes_tsdf_demo`). It prints the measured frame's pose, so two
//! versions can also be checked for the same result.

#[path = "../tests/support/datasets.rs"]
mod datasets;

use registration::odometry::{Odometry, OdometryConfig};

/// Frames tracked before the measured one, as `WARM_UP` in `benches/odometry.rs`.
const WARM_UP: usize = 10;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let dir = args.get(1).expect("usage: bench_frame_instructions DIR REPEATS");
    let repeats: usize = args.get(2).and_then(|s| s.parse().ok()).expect("usage: bench_frame_instructions DIR REPEATS");
    let seq = datasets::seven_scenes(std::path::Path::new(dir), WARM_UP + 1).expect("readable 7-Scenes folder");
    let lut = seq.camera.undistort_lut();
    let clouds: Vec<_> = (0..seq.frames.len()).map(|i| seq.cloud(&lut, i).expect("readable frame")).collect();
    let mut cfg = OdometryConfig::default();
    cfg.loss.photometric_weight = 0.0;
    let mut odo = Odometry::new(cfg).expect("valid config");
    for c in &clouds[..WARM_UP] {
        odo.track(c);
    }
    for _ in 0..repeats {
        let mut o = odo.clone();
        let r = o.track(&clouds[WARM_UP]);
        println!("{:?}", r.world_from_rgb);
        // The bench drops the used clone outside its timing: left out of the count likewise.
        std::mem::forget(o);
    }
}
