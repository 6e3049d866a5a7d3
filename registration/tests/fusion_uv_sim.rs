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

#[test]
fn fusing_the_first_toilet_frame_highlights_points_on_the_stains() {
    use registration::fusion::{FuseInput, Fuser};
    use registration::{cloud::flags, FusedCloud};
    let sim = Simulator::new(SimConfig { frames: 2, seed: 1, ..SimConfig::default() }).expect("toilet scene");
    let rgbd = sim.render_rgbd(0).expect("rgbd frame");
    let uv = sim.render_uv(0).expect("uv frame");
    let mut fuser = Fuser::new(sim.rig(), &FusionConfig::default()).expect("fuser");
    let mut cloud = FusedCloud::default();
    let stats = fuser.fuse(FuseInput { rgbd: &rgbd, thermal: None, uv: Some(&uv) }, None, &mut cloud).expect("fuse");
    // Which RGB pixels see a decal (within 3 px, for the blur at stain edges and the skew).
    let truth = sim.truth(Spectrum::Rgb, rgbd.stamp());
    let (w, h) = (truth.width as usize, truth.height as usize);
    let on_decal: Vec<bool> = (0..w * h)
        .map(|i| {
            truth.object[i] != u32::MAX && {
                let p = nalgebra::Point3::new(truth.point[i][0] as f64, truth.point[i][1] as f64, truth.point[i][2] as f64);
                sim.scene().decals.iter().any(|d| d.uv_at(&p, &d.normal) > 0.0)
            }
        })
        .collect();
    let near_decal = |u: usize, v: usize| {
        (v.saturating_sub(3)..(v + 4).min(h)).any(|vv| (u.saturating_sub(3)..(u + 4).min(w)).any(|uu| on_decal[vv * w + uu]))
    };
    let (mut hits, mut on_stain) = (0usize, 0usize);
    for (i, f) in cloud.flags.iter().enumerate() {
        if f & flags::UV_HIGHLIGHT != 0 {
            hits += 1;
            on_stain += near_decal(i % w, i / w) as usize;
        }
    }
    println!("{} UV-highlighted points (threshold {:?}), {on_stain} of them on a stain", stats.uv_highlight, stats.thresholds.uv);
    assert_eq!(hits, stats.uv_highlight);
    assert!(hits > 1000, "only {hits} points UV-highlighted");
    assert!(on_stain as f64 >= 0.97 * hits as f64, "{on_stain} of {hits} highlighted points on a stain");
}
