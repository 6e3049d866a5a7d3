//! Renders a simulated walk into a bag, as `spectramap simulate --calib-views 0` does, without
//! building the whole workspace (for profiling the simulator):
//! `cargo run --release -p sensors --example sim_log -- toilet 300 1 /tmp/log.mcap [sequential]`
//! (`sequential`: render and write on one thread, for comparison with the overlapped writer).

use std::path::PathBuf;

use sensors::log::{BagWriter, Topics};
use sensors::sim::{write_log, SimConfig, Simulator};
use sensors::{FrameSource, Spectrum};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let scene = args.first().cloned().unwrap_or_else(|| "toilet".into());
    let frames: usize = args.get(1).map(|s| s.parse()).transpose()?.unwrap_or(300);
    let seed: u64 = args.get(2).map(|s| s.parse()).transpose()?.unwrap_or(1);
    let out = args.get(3).map(PathBuf::from).unwrap_or_else(|| PathBuf::from("sim_log.mcap"));
    let mut sim = Simulator::new(SimConfig { scene, frames, seed, ..SimConfig::default() })?;
    let rig = sim.rig().clone();
    let mut bag = BagWriter::create(&out, &Topics::default(), rig.thermal_kelvin_per_count)?;
    if let Some(&first) = sim.stamps(Spectrum::Rgb).first() {
        for s in Spectrum::ALL {
            if let Some(c) = rig.camera(s) {
                bag.write_camera_info(s, &c.camera, first)?;
            }
        }
    }
    let t0 = std::time::Instant::now();
    let total = sim.remaining();
    let n = if args.get(4).map(String::as_str) == Some("sequential") {
        let mut n = 0u64;
        while let Some(m) = sim.next_message() {
            bag.write(&m?)?;
            n += 1;
        }
        bag.finish()?;
        n
    } else {
        write_log(&mut sim, bag, |_| {})?
    };
    println!("{n} of {total} messages in {:.2} s -> {}", t0.elapsed().as_secs_f64(), out.display());
    Ok(())
}
