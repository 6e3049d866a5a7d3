//! Fused clouds of the simulator's toilet walk (the input a real `spectramap build` integrates):
//! each RGB-D frame fused by registration's `Fuser` (default config) with the nearest thermal
//! and UV frames, paired with its ground-truth `world_from_rgb`. Depth has the simulator's noise
//! and holes, so the clouds have depth on most pixels with runs broken by noise.
#![allow(dead_code, missing_docs)]

use nalgebra::Isometry3;
use registration::fusion::{FuseInput, Fuser, FusionConfig};
use registration::FusedCloud;
use sensors::sim::{SimConfig, Simulator};
use sensors::{Spectrum, Stamp};

fn nearest(stamps: &[Stamp], s: Stamp) -> Option<usize> {
    (0..stamps.len()).min_by_key(|&j| (stamps[j].0 - s.0).abs())
}

/// The fused clouds of frames `picks` of a `walk_frames`-frame toilet walk, with their true poses.
pub fn toilet_walk(walk_frames: usize, picks: impl IntoIterator<Item = usize>) -> Vec<(FusedCloud, Isometry3<f64>)> {
    let mut out = Vec::new();
    walk_each("toilet", 1, walk_frames, picks, |cloud, pose| out.push((cloud, pose)));
    out
}

/// Hands `f` the fused cloud and true pose of each frame `picks` of a `walk_frames`-frame walk
/// with seed `seed` through the simulator's scene `scene` (`toilet` or `ward`), one at a time (a
/// long walk's clouds do not fit in memory together). Walks of any seed share the scene's world
/// frame, so they can be integrated into one map.
pub fn walk_each(
    scene: &str,
    seed: u64,
    walk_frames: usize,
    picks: impl IntoIterator<Item = usize>,
    mut f: impl FnMut(FusedCloud, Isometry3<f64>),
) {
    let sim = Simulator::new(SimConfig { scene: scene.into(), frames: walk_frames, seed, ..SimConfig::default() }).expect("simulator");
    let mut fuser = Fuser::new(sim.rig(), &FusionConfig::default()).expect("fuser");
    for i in picks {
        let Some(rgbd) = sim.render_rgbd(i) else { continue };
        let stamp = rgbd.stamp();
        let thermal = nearest(sim.stamps(Spectrum::Thermal), stamp).and_then(|j| sim.render_thermal(j));
        let uv = nearest(sim.stamps(Spectrum::Uv), stamp).and_then(|j| sim.render_uv(j));
        let mut cloud = FusedCloud::default();
        fuser.fuse(FuseInput { rgbd: &rgbd, thermal: thermal.as_ref(), uv: uv.as_ref() }, None, &mut cloud).expect("fuse");
        f(cloud, sim.world_from_rgb(stamp));
    }
}

/// The simulated map config (the simulator's world has z up).
pub fn toilet_map_config() -> maps::MapConfig {
    maps::MapConfig { up: [0.0, 0.0, 1.0], ..maps::MapConfig::default() }
}
