//! The integrator (runs, counting sort, per-block fold) against a plain per-point reference:
//! a cloud with every kind of point the integrator must skip or only partly use (no depth, NaN
//! or infinite positions, beyond the depth limit, NaN normals, thermal or UV flags with NaN
//! values, mixed HOT / UV_HIGHLIGHT votes, glancing normals), integrated twice at two poses so that the second
//! frame both revisits blocks and creates new ones.

use std::collections::HashMap;

use maps::{Integrator, MapConfig, VoxelMap};
use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use registration::{flags, FusedCloud};
use sensors::Stamp;

/// A small deterministic generator (64-bit LCG), uniform in [0, 1).
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> f32 {
        self.0 = self.0.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        (self.0 >> 40) as f32 / (1u64 << 24) as f32
    }
}

/// A 64x48 cloud of a bumpy surface about 1 m ahead, with a sprinkling of bad points.
fn cloud(seed: u64, stamp: f64) -> FusedCloud {
    let (w, h) = (64u32, 48u32);
    let mut c = FusedCloud::new(w, h);
    c.stamp = Stamp::from_secs(stamp);
    let mut r = Lcg(seed);
    for v in 0..h {
        for u in 0..w {
            let i = (v * w + u) as usize;
            let z = 1.0 + 0.03 * r.next();
            c.position[i] = [(u as f32 - 32.0) * 0.004 * z, (v as f32 - 24.0) * 0.004 * z, z];
            c.normal[i] = [0.0, 0.0, -1.0];
            c.rgb[i] = [(r.next() * 255.0) as u8, 100, 200];
            c.temperature[i] = 295.0 + 10.0 * r.next();
            c.uv[i] = 100.0 + 900.0 * r.next();
            c.uv_score[i] = r.next();
            let mut f = flags::VALID_DEPTH | flags::HAS_NORMAL | flags::SEEN_THERMAL | flags::SEEN_UV;
            if r.next() < 0.4 {
                f |= flags::HOT;
            }
            if r.next() < 0.4 {
                f |= flags::UV_HIGHLIGHT;
            }
            match (r.next() * 20.0) as u32 {
                0 => f &= !flags::VALID_DEPTH,
                1 => c.position[i][0] = f32::NAN,
                2 => c.position[i][1] = f32::INFINITY,
                3 => c.position[i][2] = 50.0,
                4 => c.normal[i] = [f32::NAN; 3],
                5 => c.temperature[i] = f32::NAN,
                6 => c.uv_score[i] = f32::NAN,
                7 => c.uv[i] = f32::NAN,
                8 => f &= !flags::SEEN_THERMAL,
                9 => f &= !(flags::SEEN_UV | flags::HAS_NORMAL),
                // Seen at about 80 degrees of incidence (past the test's 70-degree limits: no
                // thermal or UV observation) and at about 60 (kept).
                10 => c.normal[i] = [-(80f32.to_radians().sin()), 0.0, -(80f32.to_radians().cos())],
                11 => c.normal[i] = [0.0, 60f32.to_radians().sin(), -(60f32.to_radians().cos())],
                _ => {}
            }
            c.flags[i] = f;
        }
    }
    c
}

/// What the reference expects of one voxel after all frames.
#[derive(Default, Debug)]
struct Expect {
    hits: u32,
    frames: u32,
    t_frames: u32,
    t_hot: u32,
    t_sum_of_means: f64,
    uv_frames: u32,
    uv_lit: u32,
    uv_max: f32,
}

/// The per-point reference: each frame, group the usable points by voxel, then count frames.
/// Also returns per frame (points integrated, points skipped) and the UV observations dropped as glancing.
fn reference(frames: &[(FusedCloud, Isometry3<f64>)], cfg: &MapConfig) -> (HashMap<[i32; 3], Expect>, Vec<(usize, usize)>, usize) {
    let mut out: HashMap<[i32; 3], Expect> = HashMap::new();
    let mut counts = Vec::new();
    let mut glancing = 0usize;
    for (c, pose) in frames {
        #[derive(Default)]
        struct Frame {
            n: u32,
            t: Vec<f32>,
            hot: u32,
            uv: u32,
            lit: u32,
            max: f32,
        }
        let mut per: HashMap<[i32; 3], Frame> = HashMap::new();
        let mut skipped = 0;
        for i in 0..c.len() {
            let p = c.position[i];
            let ok = c.flags[i] & flags::VALID_DEPTH != 0 && p[2] > 0.0 && p[2] <= cfg.max_depth_m && p.iter().all(|x| x.is_finite());
            if !ok {
                skipped += 1;
                continue;
            }
            let w = pose * nalgebra::Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
            let v = [w.x, w.y, w.z].map(|x| (x as f32 / cfg.voxel_size_m).floor() as i32);
            let e = per.entry(v).or_insert_with(|| Frame { max: f32::NEG_INFINITY, ..Frame::default() });
            e.n += 1;
            let f = c.flags[i];
            // The incidence limits (MapConfig::max_*_incidence_deg), against the RGB camera's ray.
            let n = c.normal[i];
            let has_normal = f & flags::HAS_NORMAL != 0 && n.iter().all(|x| x.is_finite());
            let incidence = |limit: f32| {
                let d = (n[0] as f64 * p[0] as f64 + n[1] as f64 * p[1] as f64 + n[2] as f64 * p[2] as f64).abs();
                let r = p.iter().map(|&x| x as f64 * x as f64).sum::<f64>().sqrt();
                has_normal && (d / r).acos().to_degrees() > limit as f64
            };
            if f & flags::SEEN_THERMAL != 0 && c.temperature[i].is_finite() && !incidence(cfg.max_thermal_incidence_deg) {
                e.t.push(c.temperature[i]);
                e.hot += (f & flags::HOT != 0) as u32;
            }
            let seen_uv = f & flags::SEEN_UV != 0 && c.uv_score[i].is_finite();
            glancing += (seen_uv && incidence(cfg.max_uv_incidence_deg)) as usize;
            if seen_uv && !incidence(cfg.max_uv_incidence_deg) {
                e.uv += 1;
                e.lit += (f & flags::UV_HIGHLIGHT != 0) as u32;
                e.max = e.max.max(c.uv_score[i]);
            }
        }
        counts.push((c.len() - skipped, skipped));
        for (v, fr) in per {
            let e = out.entry(v).or_default();
            e.hits += fr.n;
            e.frames += 1;
            if !fr.t.is_empty() {
                e.t_frames += 1;
                e.t_hot += (fr.hot as f32 >= cfg.vote_fraction * fr.t.len() as f32) as u32;
                e.t_sum_of_means += fr.t.iter().map(|&t| t as f64).sum::<f64>() / fr.t.len() as f64;
            }
            if fr.uv > 0 {
                e.uv_frames += 1;
                e.uv_lit += (fr.lit as f32 >= cfg.vote_fraction * fr.uv as f32) as u32;
                e.uv_max = e.uv_max.max(fr.max);
            }
        }
    }
    (out, counts, glancing)
}

#[test]
fn integrator_matches_a_per_point_reference() {
    // Both incidence limits on (70 degrees; the UV one is off by default), so the glancing
    // points of the cloud are dropped from both spectra.
    let cfg = MapConfig { max_uv_incidence_deg: 70.0, max_thermal_incidence_deg: 70.0, ..MapConfig::default() };
    let pose0 = Isometry3::identity();
    // Half a block to the side and slightly turned: some blocks revisited, some new.
    let pose1 = Isometry3::from_parts(Translation3::new(0.05, 0.0, 0.0), UnitQuaternion::from_euler_angles(0.0, 0.05, 0.0));
    let frames = vec![(cloud(1, 0.0), pose0), (cloud(2, 0.5), pose1)];
    let mut map = VoxelMap::new(cfg.clone()).expect("config");
    let mut integ = Integrator::new();
    let mut stats = Vec::new();
    for (c, p) in &frames {
        stats.push(integ.integrate(&mut map, c, p).expect("integrate"));
    }
    let (want, counts, glancing) = reference(&frames, &cfg);
    assert!(glancing > 100, "the cloud should carry many glancing UV observations: {glancing}");
    for (s, (integrated, skipped)) in stats.iter().zip(&counts) {
        assert_eq!((s.points_integrated, s.points_skipped), (*integrated, *skipped));
    }
    assert!(counts.iter().all(|c| c.1 > 100), "the cloud should carry many bad points: {counts:?}");
    // Voxels on a boundary may differ by the f32 vs f64 transform; they must be rare.
    let mut boundary = 0usize;
    for (v, e) in &want {
        let Some(x) = map.voxel(*v) else {
            boundary += 1;
            continue;
        };
        if x.hits() as u32 != e.hits {
            boundary += 1;
            continue;
        }
        let t = x.thermal();
        let u = x.uv();
        assert_eq!((t.count as u32, t.hot_count as u32), (e.t_frames, e.t_hot), "voxel {v:?} thermal counts");
        assert_eq!((u.count as u32, u.highlighted as u32), (e.uv_frames, e.uv_lit), "voxel {v:?} UV counts");
        if e.t_frames > 0 {
            let mean = e.t_sum_of_means / e.t_frames as f64;
            assert!((t.mean_k as f64 - mean).abs() < 1e-3, "voxel {v:?} mean {} vs {mean}", t.mean_k);
        }
        if e.uv_frames > 0 {
            assert!((u.max_score - e.uv_max).abs() <= 1e-3 * e.uv_max.max(1.0), "voxel {v:?} max score {} vs {}", u.max_score, e.uv_max);
        }
    }
    let revisited = want.values().filter(|e| e.frames == 2).count();
    assert!(revisited * 4 >= want.len(), "only {revisited} of {} voxels were seen in both frames", want.len());
    assert!(boundary * 100 <= want.len(), "{boundary} of {} voxels differ in their points", want.len());
    assert_eq!(map.len(), map.voxels().count());
    assert!(map.len() >= want.len() - boundary, "{} voxels in the map, {} expected", map.len(), want.len());
}
