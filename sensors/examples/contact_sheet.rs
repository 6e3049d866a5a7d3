//! Renders a contact sheet of simulated frames, one row per frame: RGB | thermal | UV | depth.
//!
//! `cargo run --release -p sensors --example contact_sheet -- SCENE OUT.png [FRAMES] [ROWS] [SEED]`

use std::path::PathBuf;
use std::time::Instant;

use sensors::sim::{SimConfig, Simulator};
use sensors::Spectrum;

/// A false-colour ramp (black-purple-red-yellow-white) for t in 0-1.
fn iron(t: f32) -> [u8; 3] {
    let t = t.clamp(0.0, 1.0);
    let r = (t * 1.6).min(1.0);
    let g = ((t - 0.35) * 1.7).clamp(0.0, 1.0);
    let b = if t < 0.3 { t * 2.0 } else { ((0.5 - t) * 2.0).max(0.0) + ((t - 0.8) * 5.0).max(0.0) };
    [(r * 255.0) as u8, (g * 255.0) as u8, (b.min(1.0) * 255.0) as u8]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let scene = args.next().unwrap_or_else(|| "toilet".into());
    let out = PathBuf::from(args.next().unwrap_or_else(|| "contact_sheet.png".into()));
    let frames: usize = args.next().map(|s| s.parse()).transpose()?.unwrap_or(300);
    let rows: usize = args.next().map(|s| s.parse()).transpose()?.unwrap_or(4);
    let seed: u64 = args.next().map(|s| s.parse()).transpose()?.unwrap_or(1);
    let sim = Simulator::new(SimConfig { scene, frames, seed, ..SimConfig::default() })?;
    let (tw, th) = (320u32, 240u32);
    let mut sheet = image::RgbImage::new(tw * 4, th * rows as u32);
    let started = Instant::now();
    for r in 0..rows {
        let i = r * frames.max(1) / rows.max(1);
        let stamp = sim.stamps(Spectrum::Rgb)[i];
        let rgbd = sim.render_rgbd(i).ok_or("frame out of range")?;
        let nearest = |s: Spectrum| {
            let st = sim.stamps(s);
            (0..st.len()).min_by_key(|&k| (st[k].0 - stamp.0).abs()).unwrap_or(0)
        };
        let thermal = sim.render_thermal(nearest(Spectrum::Thermal)).ok_or("no thermal")?;
        let uv = sim.render_uv(nearest(Spectrum::Uv)).ok_or("no uv")?;
        for y in 0..th {
            for x in 0..tw {
                let (u, v) = ((x * 2) as usize, (y * 2) as usize);
                sheet.put_pixel(x, r as u32 * th + y, image::Rgb(*rgbd.color.image.at(u, v)));
                let tk = *thermal.kelvin.at((x / 2) as usize, (y / 2) as usize);
                sheet.put_pixel(tw + x, r as u32 * th + y, image::Rgb(iron((tk - 293.15) / 25.0)));
                let c = (*uv.intensity.at(u, v) * 3.0).min(255.0) as u8;
                sheet.put_pixel(2 * tw + x, r as u32 * th + y, image::Rgb([c / 2, c / 3, c]));
                let z = *rgbd.depth.image.at(u, v);
                let d = if z > 0.0 { 255 - ((z / 3.5).min(1.0) * 230.0) as u8 } else { 0 };
                sheet.put_pixel(3 * tw + x, r as u32 * th + y, image::Rgb([d, d, d]));
            }
        }
    }
    let per_row = started.elapsed().as_secs_f64() / rows as f64;
    sheet.save(&out)?;
    println!("wrote {} ({} rows, {:.3} s per RGB-D + thermal + UV triple)", out.display(), rows, per_row);
    Ok(())
}
