//! Writes a small synthetic ROS 2 bag with all four streams and camera_info for each camera, to
//! check our bags with other tools: `cargo run -p sensors --example write_bag -- out.mcap`, then
//! `python3 tools/check_bag.py out.mcap` or `spectramap info out.mcap`.

use std::path::PathBuf;

use sensors::frames::{ColorFrame, DepthFrame, Image, SensorMessage, ThermalFrame, UvFrame};
use sensors::log::{BagWriter, Topics};
use sensors::{PinholeCamera, Spectrum, Stamp};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::env::args_os().nth(1).map(PathBuf::from).unwrap_or_else(|| PathBuf::from("synthetic.mcap"));
    let t0 = 1_700_000_000_000_000_000i64;
    let mut w = BagWriter::create(&out, &Topics::default(), 0.01)?;
    let rgb = PinholeCamera::ideal(640, 480, 615.0, 615.0, 320.0, 240.0);
    let thermal = PinholeCamera::ideal(160, 120, 150.0, 150.0, 80.0, 60.0).with_distortion([-0.3, 0.1, 0.0, 0.0, 0.0]);
    let uv = PinholeCamera::ideal(640, 480, 600.0, 600.0, 320.0, 240.0);
    for (s, c) in [(Spectrum::Rgb, &rgb), (Spectrum::Thermal, &thermal), (Spectrum::Uv, &uv)] {
        w.write_camera_info(s, c, Stamp(t0))?;
    }
    let mut msgs = Vec::new();
    for i in 0..90i64 {
        let t = Stamp(t0 + i * 33_333_333);
        let color = (0..640 * 480).map(|k| [(k % 640 / 3) as u8, (k / 640 / 2) as u8, (i * 2) as u8]).collect();
        let depth = (0..640 * 480).map(|k| 1.0 + (k % 640) as f32 * 0.002).collect();
        let glow = (0..640 * 480).map(|k| if (k % 640) > 300 && (k % 640) < 340 { 3000.0 } else { 120.0 }).collect();
        msgs.push(SensorMessage::Color(ColorFrame { stamp: t, image: Image::from_vec(640, 480, color).ok_or("size")? }));
        msgs.push(SensorMessage::Depth(DepthFrame { stamp: t, image: Image::from_vec(640, 480, depth).ok_or("size")? }));
        msgs.push(SensorMessage::Uv(UvFrame { stamp: Stamp(t.0 + 2_000_000), intensity: Image::from_vec(640, 480, glow).ok_or("size")? }));
    }
    let mut k = 0i64;
    while k * 114_942_529 < 90 * 33_333_333 {
        let kelvin = (0..160 * 120).map(|p| 293.15 + if p % 160 > 70 && p % 160 < 90 { 15.0 } else { 0.0 }).collect();
        msgs.push(SensorMessage::Thermal(ThermalFrame {
            stamp: Stamp(t0 + k * 114_942_529),
            kelvin: Image::from_vec(160, 120, kelvin).ok_or("size")?,
        }));
        k += 1;
    }
    msgs.sort_by_key(|m| m.stamp());
    for m in &msgs {
        w.write(m)?;
    }
    w.finish()?;
    println!("wrote {} frames to {}", msgs.len(), out.display());
    Ok(())
}
