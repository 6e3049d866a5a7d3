//! UV highlighting on the simulator's toilet scene, against its per-pixel truth: most pixels of
//! the visible stains and drips are highlighted by the default configuration, almost no pixel of
//! a clean surface is.

use registration::fusion::highlight::ThresholdPicker;
use registration::fusion::uv_preprocess::UvPreprocessor;
use registration::fusion::FusionConfig;
use sensors::sim::{SimConfig, Simulator};
use sensors::Spectrum;

/// A pixel is a stain pixel when the decals add at least this fluorescence strength (0-1).
const STAIN_STRENGTH: f64 = 0.3;
/// ... and the stain's expected signal is at least this many counts above the dark level.
const STAIN_MIN_COUNTS: f32 = 5.0;
/// Stain pixels are eroded, clean pixels kept this far (pixels) from any decal.
const ERODE_PX: usize = 2;
const CLEAN_MARGIN_PX: usize = 6;

struct Outcome {
    stain: usize,
    stain_hit: usize,
    clean: usize,
    clean_hit: usize,
}

fn evaluate(sim: &Simulator, frame: usize) -> Outcome {
    let uv = sim.render_uv(frame).expect("uv frame");
    let truth = sim.truth(Spectrum::Uv, uv.stamp);
    let (w, h) = (truth.width as usize, truth.height as usize);
    let counts_at_1m = sim.config().uv_counts_at_1m as f32;
    // Per pixel: the decals' fluorescence strength at the surface point seen.
    let strength: Vec<f64> = (0..w * h)
        .map(|i| {
            if truth.object[i] == u32::MAX {
                return 0.0;
            }
            let p = nalgebra::Point3::new(truth.point[i][0] as f64, truth.point[i][1] as f64, truth.point[i][2] as f64);
            sim.scene().decals.iter().map(|d| d.uv_at(&p, &d.normal)).fold(0.0, f64::max)
        })
        .collect();
    let all_within = |u: usize, v: usize, r: usize, pred: &dyn Fn(usize) -> bool| {
        (v.saturating_sub(r)..(v + r + 1).min(h)).all(|vv| (u.saturating_sub(r)..(u + r + 1).min(w)).all(|uu| pred(vv * w + uu)))
    };
    let is_stain = |i: usize| strength[i] >= STAIN_STRENGTH && truth.uv[i] * counts_at_1m >= STAIN_MIN_COUNTS;
    let is_clean = |i: usize| truth.object[i] != u32::MAX && strength[i] == 0.0;

    let cfg = FusionConfig::default();
    let mut pre = UvPreprocessor::new(w, h, &cfg.uv);
    pre.process(&uv.intensity.data);
    let thr = ThresholdPicker::new(w * h).uv(&cfg.highlight, pre.score()).expect("a UV threshold");
    let score = pre.score();
    let mut o = Outcome { stain: 0, stain_hit: 0, clean: 0, clean_hit: 0 };
    for v in 0..h {
        for u in 0..w {
            let i = v * w + u;
            if all_within(u, v, ERODE_PX, &is_stain) {
                o.stain += 1;
                o.stain_hit += (score[i] > thr) as usize;
            } else if all_within(u, v, CLEAN_MARGIN_PX, &is_clean) {
                o.clean += 1;
                o.clean_hit += (score[i] > thr) as usize;
            }
        }
    }
    o
}

#[test]
fn default_uv_highlighting_finds_the_toilet_stains_and_not_the_clean_tiles() {
    let sim = Simulator::new(SimConfig { frames: 4, seed: 1, ..SimConfig::default() }).expect("toilet scene");
    for frame in 0..2 {
        let o = evaluate(&sim, frame);
        println!("frame {frame}: {} of {} stain pixels highlighted, {} of {} clean pixels", o.stain_hit, o.stain, o.clean_hit, o.clean);
        assert!(o.stain > 500, "frame {frame}: only {} true stain pixels in view; the test sees too little", o.stain);
        assert!(o.stain_hit as f64 >= 0.8 * o.stain as f64, "frame {frame}: {} of {} stain pixels highlighted", o.stain_hit, o.stain);
        assert!((o.clean_hit as f64) <= 0.002 * o.clean as f64, "frame {frame}: {} of {} clean pixels highlighted", o.clean_hit, o.clean);
    }
}
