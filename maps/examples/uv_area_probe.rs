//! Where a simulated walk's UV region areas come from. The toilet walk is fused frame by frame
//! and integrated in the simulator's world; then every UV region that lies on a true stain or
//! drip is taken apart voxel by voxel against the simulator's analytic decal.
//!
//! ```text
//! cargo run --release -p maps --example uv_area_probe -- [--frames N] [--first K] [--skip J] [--every M] [--max-range R] [--max-incidence DEG]
//! cargo run --release -p maps --example uv_area_probe -- --log DIR [--rig RIG.json] [--poses EST.tum] [...]
//! ```
//!
//! Without `--log`: the simulator renders an `N`-frame walk (`--frames`, default 240: the walk of
//! `spectramap demo`'s log; 120 is `maps/tests/simulated.rs`'s) and the frames are fused with the
//! true rig, the skew compensated with the true poses, and integrated at the true
//! `world_from_rgb`, as that test does. With `--log DIR` (a folder `spectramap simulate` wrote,
//! such as the demo's `sim/`): the log is read and synchronised as `spectramap build` reads it,
//! fused with `--rig` (default `DIR/gt/rig.json`), and integrated at `--poses` (default
//! `DIR/gt/groundtruth.tum`; another trajectory, such as the one `spectramap build --trajectory`
//! writes, is moved into the true world by its first pose), the skew compensated with those
//! poses. `--skip J --first K`: integrate frames J..K only; `--every M`: every M-th of them;
//! `--max-range R`: drop the UV observations of points farther than R metres from the RGB
//! camera before integrating (an experiment, not the pipeline); `--max-incidence DEG`: the map's
//! `max_uv_incidence_deg` (default the `MapConfig` default; 90 counts every view), which the
//! probe's own records follow; `--camera-frame`: build the map
//! in the first integrated frame's camera frame, as `spectramap build` does, rather than in the
//! simulator's world (whose floor and walls are axis-aligned).
//!
//! For each true UV decal it prints the true and the found area, and splits the voxels that the
//! area counts (the partial-level contour core) into those whose centroid lies on the true
//! decal (coverage >= 0.5 in the decal's plane: `in`) and the others (`extra`), with the extra
//! ones' median distance from the decal's edge (`dist_mm`; `n`: how many are more than 40 mm
//! out), and for both groups the median UV observation count and highlight ratio, and the
//! median range (m) and incidence angle (deg) of the frames that highlighted them.

use std::collections::HashMap;

use maps::{query, Integrator, MapConfig, QueryConfig, VoxelMap};
use nalgebra::{Isometry3, Point3};
use registration::fusion::{FuseInput, Fuser, FusionConfig, MotionCompensation};
use registration::{flags, FusedCloud};
use sensors::sim::{Decal, RegionKind, SimConfig, Simulator};
use sensors::{Spectrum, Stamp, Trajectory};

fn nearest(stamps: &[Stamp], s: Stamp) -> Option<usize> {
    (0..stamps.len()).min_by_key(|&j| (stamps[j].0 - s.0).abs())
}

/// One frame's observation of one voxel by the UV camera.
#[derive(Debug, Clone, Copy)]
struct Obs {
    /// Points of the voxel the UV camera saw this frame.
    points: u32,
    /// Of those, points flagged UV_HIGHLIGHT.
    highlighted: u32,
    /// Sum of the points' ranges from the RGB camera, metres.
    range_sum: f64,
    /// Sum of the points' incidence angles (normal against the viewing ray), degrees.
    incidence_sum: f64,
}

fn arg<T: std::str::FromStr>(args: &[String], name: &str) -> Option<T> {
    args.iter().position(|a| a == name).and_then(|i| args.get(i + 1)).and_then(|v| v.parse().ok())
}

/// Distance (m) from plane point (s, t) to the nearest point of `decal` with coverage >= 0.5,
/// searched on a 1 mm grid out to 40 mm (None beyond).
fn distance_outside(decal: &Decal, s: f64, t: f64) -> Option<f64> {
    let mut best: Option<f64> = None;
    for i in -40i32..=40 {
        for j in -40i32..=40 {
            let r = ((i * i + j * j) as f64).sqrt() * 1e-3;
            if r > 0.040 || best.is_some_and(|b| r >= b) {
                continue;
            }
            if decal.coverage(s + i as f64 * 1e-3, t + j as f64 * 1e-3) >= 0.5 {
                best = Some(r);
            }
        }
    }
    best
}

fn median(xs: &mut [f64]) -> f64 {
    if xs.is_empty() {
        return f64::NAN;
    }
    xs.sort_by(f64::total_cmp);
    xs[xs.len() / 2]
}

/// The map being built and the per-frame UV observations of the voxels near the true UV decals.
struct Probe {
    map: VoxelMap,
    integ: Integrator,
    obs: HashMap<[i32; 3], Vec<Obs>>,
    uv_boxes: Vec<([f64; 3], [f64; 3])>,
    max_range: f32,
    max_incidence_deg: f64,
    /// The map's frame in the true world: identity, or with `--camera-frame` the first integrated
    /// frame's camera, as in `spectramap build` (set by the first frame).
    world_from_map: Option<Isometry3<f64>>,
    camera_frame: bool,
}

impl Probe {
    /// Records the UV observations of `cloud` near the true decals (after dropping those beyond
    /// the range limit) and integrates it at `world_pose` (true world_from_rgb), in the map's frame.
    fn add(&mut self, cloud: &mut FusedCloud, world_pose: &Isometry3<f64>) -> Result<(), Box<dyn std::error::Error>> {
        let world_from_map = *self.world_from_map.get_or_insert(if self.camera_frame { *world_pose } else { Isometry3::identity() });
        let pose = &(world_from_map.inverse() * world_pose);
        let s = self.map.voxel_size() as f64;
        let mut frame_obs: HashMap<[i32; 3], Obs> = HashMap::new();
        for k in 0..cloud.len() {
            let f = cloud.flags[k];
            if f & flags::SEEN_UV == 0 || !cloud.uv_score[k].is_finite() {
                continue;
            }
            let p = cloud.position[k];
            let range = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
            if range > self.max_range {
                cloud.flags[k] &= !(flags::SEEN_UV | flags::UV_HIGHLIGHT);
                cloud.uv_score[k] = f32::NAN;
                cloud.uv[k] = f32::NAN;
                continue;
            }
            let n = cloud.normal[k];
            let incidence = if n[0].is_finite() {
                let c = -(n[0] * p[0] + n[1] * p[1] + n[2] * p[2]) / range;
                (c.clamp(-1.0, 1.0) as f64).acos().to_degrees()
            } else {
                f64::NAN
            };
            // The map drops these itself (MapConfig::max_uv_incidence_deg); the records follow it.
            if incidence > self.max_incidence_deg {
                continue;
            }
            let m = pose * Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
            let w = world_from_map * m;
            if !self.uv_boxes.iter().any(|(lo, hi)| (0..3).all(|a| w[a] >= lo[a] - 0.05 && w[a] <= hi[a] + 0.05)) {
                continue;
            }
            let v = [0, 1, 2].map(|a| (m[a] / s).floor() as i32);
            let o = frame_obs.entry(v).or_insert(Obs { points: 0, highlighted: 0, range_sum: 0.0, incidence_sum: 0.0 });
            o.points += 1;
            o.highlighted += (f & flags::UV_HIGHLIGHT != 0) as u32;
            o.range_sum += range as f64;
            o.incidence_sum += incidence;
        }
        for (v, o) in frame_obs {
            self.obs.entry(v).or_default().push(o);
        }
        self.integ.integrate(&mut self.map, cloud, pose)?;
        Ok(())
    }
}

/// The frames to integrate: `skip..first` every `every`.
fn picked(i: usize, skip: usize, first: usize, every: usize) -> bool {
    i >= skip && i < first && (i - skip) % every == 0
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let frames: usize = arg(&args, "--frames").unwrap_or(240);
    let first: usize = arg(&args, "--first").unwrap_or(usize::MAX);
    let skip: usize = arg(&args, "--skip").unwrap_or(0);
    let every: usize = arg::<usize>(&args, "--every").unwrap_or(1).max(1);
    let max_range: f32 = arg(&args, "--max-range").unwrap_or(f32::INFINITY);
    let max_incidence_deg: Option<f32> = arg(&args, "--max-incidence");
    let log: Option<std::path::PathBuf> = arg(&args, "--log");
    let scene = sensors::sim::scene_by_name("toilet")?;
    let truth = sensors::sim::ground_truth::regions(&scene);
    let uv_truth: Vec<_> = truth.iter().filter(|t| t.kind == RegionKind::Uv).collect();
    let camera_frame = args.iter().any(|a| a == "--camera-frame");
    // The simulator's world has z up; a first camera frame has y down (the map's default).
    let map_cfg = if camera_frame { MapConfig::default() } else { MapConfig { up: [0.0, 0.0, 1.0], ..MapConfig::default() } };
    let map_cfg = MapConfig { max_uv_incidence_deg: max_incidence_deg.unwrap_or(map_cfg.max_uv_incidence_deg), ..map_cfg };
    let max_incidence_deg = map_cfg.max_uv_incidence_deg as f64;
    let vote = map_cfg.vote_fraction;
    let mut probe = Probe {
        map: VoxelMap::new(map_cfg)?,
        integ: Integrator::new(),
        obs: HashMap::new(),
        uv_boxes: uv_truth.iter().map(|t| (t.bbox_min, t.bbox_max)).collect(),
        max_range,
        max_incidence_deg,
        world_from_map: None,
        camera_frame,
    };
    let mut cloud = FusedCloud::default();
    if let Some(dir) = log {
        // A log written by `spectramap simulate`, read and synchronised as `spectramap build`
        // does, fused with `--rig` (default the true one) and integrated at `--poses` (default the
        // true trajectory; another trajectory, such as the odometry's, is moved into the true
        // world by its first pose), the skew compensated with those poses.
        let rig_path: std::path::PathBuf = arg(&args, "--rig").unwrap_or_else(|| dir.join("gt/rig.json"));
        let rig = sensors::Rig::load(&rig_path)?;
        let gt = Trajectory::load(&dir.join("gt/groundtruth.tum"))?;
        let poses = match arg::<std::path::PathBuf>(&args, "--poses") {
            Some(p) => {
                let est = Trajectory::load(&p)?;
                let (Some(s0), Some(e0)) = (est.stamps.first(), est.world_from_rgb.first()) else { return Err("empty --poses".into()) };
                let g0 = gt.nearest(*s0, 0.005).ok_or("--poses starts where the ground truth has no pose")?.1;
                let gt_from_est = g0 * e0.inverse();
                let mut t = Trajectory::default();
                for (s, p) in est.stamps.iter().zip(&est.world_from_rgb) {
                    t.push(*s, gt_from_est * p);
                }
                t
            }
            None => gt,
        };
        println!(
            "log {}: rig {}, {} poses; integrating frames {skip}..{first} every {every}",
            dir.display(),
            rig_path.display(),
            poses.len()
        );
        let source = sensors::log::open_source(&dir.join("log.mcap"), &sensors::log::Topics::default(), rig.thermal_kelvin_per_count)?;
        let sync = sensors::sync::Synchronizer::new(source, sensors::sync::SyncConfig::default());
        let mut fuser = Fuser::new(&rig, &FusionConfig::default())?;
        for frame in sync {
            if !picked(frame.index, skip, first, every) {
                continue;
            }
            let stamp = frame.rgbd.stamp();
            let Some((_, pose)) = poses.nearest(stamp, 0.005) else { continue };
            let pose = *pose;
            let motion = MotionCompensation::from_trajectory(
                &poses,
                stamp,
                frame.thermal.as_ref().map(|t| t.stamp),
                frame.uv.as_ref().map(|u| u.stamp),
                0.1,
            );
            fuser.fuse((&frame).into(), motion.as_ref(), &mut cloud)?;
            probe.add(&mut cloud, &pose)?;
        }
    } else {
        let sim = Simulator::new(SimConfig { scene: "toilet".into(), frames, ..SimConfig::default() })?;
        println!("walk: {frames} frames, loop {:.2} s; integrating frames {skip}..{first} every {every}", sim.walk_duration_s());
        let mut fuser = Fuser::new(sim.rig(), &FusionConfig::default())?;
        let (mut th_cache, mut uv_cache) = (None, None);
        for i in (0..frames).filter(|&i| picked(i, skip, first, every)) {
            let Some(rgbd) = sim.render_rgbd(i) else { continue };
            let stamp = rgbd.stamp();
            let ti = nearest(sim.stamps(Spectrum::Thermal), stamp);
            let ui = nearest(sim.stamps(Spectrum::Uv), stamp);
            if th_cache.as_ref().map(|(j, _)| Some(*j)) != Some(ti) {
                th_cache = ti.and_then(|j| sim.render_thermal(j).map(|f| (j, f)));
            }
            if uv_cache.as_ref().map(|(j, _)| Some(*j)) != Some(ui) {
                uv_cache = ui.and_then(|j| sim.render_uv(j).map(|f| (j, f)));
            }
            let input = FuseInput { rgbd: &rgbd, thermal: th_cache.as_ref().map(|(_, f)| f), uv: uv_cache.as_ref().map(|(_, f)| f) };
            let at = |s: Option<Stamp>| s.map(|s| sim.world_from_rgb(s));
            let motion = MotionCompensation::from_world_poses(
                &sim.world_from_rgb(stamp),
                at(th_cache.as_ref().map(|(_, f)| f.stamp)).as_ref(),
                at(uv_cache.as_ref().map(|(_, f)| f.stamp)).as_ref(),
            );
            fuser.fuse(input, Some(&motion), &mut cloud)?;
            probe.add(&mut cloud, &sim.world_from_rgb(stamp))?;
        }
    }
    let Probe { map, obs, world_from_map, .. } = probe;
    let world_from_map = world_from_map.unwrap_or_else(Isometry3::identity);
    let to_world = |c: [f32; 3]| {
        let w = world_from_map * Point3::new(c[0] as f64, c[1] as f64, c[2] as f64);
        [w.x as f32, w.y as f32, w.z as f32]
    };

    let cfg = QueryConfig::default();
    let found = query::contaminated(&map, &cfg);
    println!("map: {} voxels, {} UV regions", map.len(), found.len());
    let near = |t: &sensors::sim::GroundTruthRegion, c: [f32; 3]| {
        (0..3).all(|k| c[k] as f64 >= t.bbox_min[k] - 0.05 && c[k] as f64 <= t.bbox_max[k] + 0.05)
    };
    println!(
        "{:<18} {:>7} {:>7} {:>6} | {:>5} {:>5} | extra: {:>4} {:>7} {:>5} {:>5} {:>6} {:>6} | inside: {:>5} {:>5} {:>6} {:>6}",
        "decal", "true", "found", "err%", "in", "extra", "n", "dist_mm", "obs", "ratio", "rng_m", "inc_d", "obs", "ratio", "rng_m", "inc_d"
    );
    for t in &uv_truth {
        let on: Vec<&maps::Region> = found.iter().filter(|f| near(t, to_world(f.centroid))).collect();
        let area: f64 = on.iter().map(|f| f.area_m2).sum();
        let Some(decal) = scene.decals.iter().find(|d| d.id == t.id) else { continue };
        // The voxels the area counts: the partial-level contour core of each region.
        let mut core = Vec::new();
        for r in &on {
            let mut scores: Vec<f32> = r.voxels.iter().filter_map(|v| map.voxel(*v)).map(|x| x.uv().mean_score).collect();
            let k = ((scores.len().max(1) - 1) as f64 * maps::query::region::CONTOUR_PEAK_QUANTILE).round() as usize;
            let peak = *scores.select_nth_unstable_by(k, f32::total_cmp).1;
            let limit = cfg.area_level * peak;
            core.extend(r.voxels.iter().copied().filter(|v| map.voxel(*v).is_some_and(|x| x.uv().mean_score >= limit)));
        }
        let (mut inside, mut extra) = (Vec::new(), Vec::new());
        for v in &core {
            let Some(x) = map.voxel(*v) else { continue };
            let c = to_world(map.centroid(*v, x));
            let p = Point3::new(c[0] as f64, c[1] as f64, c[2] as f64);
            let cov = decal.plane_coords(&p, &decal.normal).map(|(s, t)| (s, t, decal.coverage(s, t)));
            match cov {
                Some((_, _, c)) if c >= 0.5 => inside.push(*v),
                Some((s, t, _)) => extra.push((*v, distance_outside(decal, s, t))),
                None => extra.push((*v, None)),
            }
        }
        // Observation summaries of a set of voxels: median frames, median highlight ratio,
        // median range and incidence of the highlighted frames.
        let summary = |vs: &mut dyn Iterator<Item = [i32; 3]>| {
            let (mut n_obs, mut ratio, mut rng, mut inc) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
            for v in vs {
                if let Some(x) = map.voxel(v) {
                    n_obs.push(x.uv().count as f64);
                    ratio.push(x.uv().highlight_ratio() as f64);
                }
                for o in obs.get(&v).into_iter().flatten() {
                    if o.highlighted as f32 >= vote * o.points as f32 {
                        rng.push(o.range_sum / o.points as f64);
                        inc.push(o.incidence_sum / o.points as f64);
                    }
                }
            }
            (median(&mut n_obs), median(&mut ratio), median(&mut rng), median(&mut inc))
        };
        let mut dists: Vec<f64> = extra.iter().filter_map(|(_, d)| *d).map(|d| 1e3 * d).collect();
        let far = extra.iter().filter(|(_, d)| d.is_none()).count();
        // The columns of the core along the dominant axis of its mean normal: how many of the
        // map's surface voxels of each column (within 3 of the core's) the core holds.
        let mut m = [0f32; 3];
        for n in core.iter().filter_map(|v| map.voxel(*v)).filter_map(|x| x.normal()) {
            (0..3).for_each(|a| m[a] += n[a]);
        }
        let len = (m[0] * m[0] + m[1] * m[1] + m[2] * m[2]).sqrt().max(1e-9);
        let mn = m.map(|c| c / len);
        let k = (0..3).max_by(|a, b| mn[*a].abs().total_cmp(&mn[*b].abs())).unwrap_or(2);
        let expected = 1.0 + (mn[0].abs() + mn[1].abs() + mn[2].abs() - mn[k].abs()) / mn[k].abs();
        let set: std::collections::HashSet<[i32; 3]> = core.iter().copied().collect();
        let mut columns: HashMap<[i32; 3], Vec<i32>> = HashMap::new();
        for v in &core {
            let mut key = *v;
            key[k] = 0;
            columns.entry(key).or_default().push(v[k]);
        }
        let mut pairs: HashMap<(usize, usize, u32), usize> = HashMap::new();
        for (key, pos) in &columns {
            let (lo, hi) = (*pos.iter().min().unwrap_or(&0), *pos.iter().max().unwrap_or(&0));
            let mut total = 0;
            let mut sel_hits = 0u32;
            let mut all_hits = 0u32;
            for p in lo - 3..=hi + 3 {
                let mut v = *key;
                v[k] = p;
                if let Some(x) = map.voxel(v).filter(|x| x.normal().is_none_or(|n| n[0] * mn[0] + n[1] * mn[1] + n[2] * mn[2] >= 0.5)) {
                    total += 1;
                    all_hits += x.hits() as u32;
                    if set.contains(&v) {
                        sel_hits += x.hits() as u32;
                    }
                }
            }
            *pairs.entry((pos.len(), total, (10 * sel_hits / all_hits.max(1)).min(10))).or_default() += 1;
        }
        let mut pairs: Vec<_> = pairs.into_iter().collect();
        pairs.sort_by(|a, b| b.1.cmp(&a.1));
        let top: Vec<String> = pairs.iter().take(8).map(|((n, t, h), c)| format!("{n}/{t} h{h}:{c}")).collect();
        println!(
            "  {}: axis {k}, normal {:.2?}, expected {:.2} voxels a column; (held/total, hits share x10: columns) {}",
            t.id,
            mn,
            expected,
            top.join(" ")
        );
        let e = summary(&mut extra.iter().map(|(v, _)| *v));
        let i = summary(&mut inside.iter().copied());
        println!(
            "{:<18} {:>7.1} {:>7.1} {:>+6.0} | {:>5} {:>5} | extra: {:>4} {:>7.1} {:>5.0} {:>5.2} {:>6.2} {:>6.1} | inside: {:>5.0} {:>5.2} {:>6.2} {:>6.1}",
            t.id,
            t.area_m2 * 1e4,
            area * 1e4,
            100.0 * (area - t.area_m2) / t.area_m2,
            inside.len(),
            extra.len(),
            far,
            median(&mut dists),
            e.0,
            e.1,
            e.2,
            e.3,
            i.0,
            i.1,
            i.2,
            i.3
        );
    }
    Ok(())
}
