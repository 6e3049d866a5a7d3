//! The simulator as a [`FrameSource`]: independent camera clocks, each image rendered at the
//! rig's pose at that camera's own capture time, sensor models applied, ground truth on demand.

use nalgebra::Isometry3;
use serde::{Deserialize, Serialize};

use super::ground_truth::{regions, GroundTruthRegion};
use super::noise::{hash3, NormalStream};
use super::raycast::{render_truth, Channels, RayLut, TruthImage};
use super::rig_model::default_rig;
use super::scene::Scene;
use super::sensor_models::{gaussian_blur, rgb_response, thermal_response, uv_response, SensorModelConfig};
use super::walk::{Walk, WalkConfig};
use crate::error::{Result, SensorError};
use crate::frames::{ColorFrame, DepthFrame, Image, RgbdFrame, SensorMessage, ThermalFrame, UvFrame};
use crate::rig::{Rig, Spectrum};
use crate::source::FrameSource;
use crate::stamp::Stamp;
use crate::trajectory::Trajectory;
use rayon::prelude::*;

/// How much work each image costs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum RenderMode {
    /// One ray per pixel of every camera (the default).
    #[default]
    Full,
    /// For long benchmark walks: RGB-D and UV ray cast on every second row and column and
    /// filled in by nearest neighbour (about 4x cheaper; depth truth is then blocky).
    Fast,
}

/// The simulation: scene, length, clocks, walk and sensor models.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SimConfig {
    /// Scene name, `toilet` or `ward` (default `toilet`).
    pub scene: String,
    /// Number of RGB-D frames (default 300).
    pub frames: usize,
    /// Seed of the walk and all noise (default 1).
    pub seed: u64,
    /// RGB-D frame rate, hertz (default 30).
    pub rgbd_hz: f64,
    /// UV frame rate, hertz (default 30, on its own clock).
    pub uv_hz: f64,
    /// Thermal frame rate, hertz (default 8.7, FLIR Lepton).
    pub thermal_hz: f64,
    /// UV clock offset after the RGB-D clock, seconds (default 0.0113).
    pub uv_offset_s: f64,
    /// Thermal clock offset after the RGB-D clock, seconds (default 0.047).
    pub thermal_offset_s: f64,
    /// Stamp of the first RGB-D frame, seconds since the epoch (default 1.7e9).
    pub start_secs: f64,
    /// Duration of one loop of the walk, seconds; 0 means "the length of the log, at least 8 s, and
    /// no faster than the walk's pace limits" (default 0).
    pub walk_duration_s: f64,
    /// The walk's shape.
    pub walk: WalkConfig,
    /// Noise and optics.
    pub sensors: SensorModelConfig,
    /// UV counts of a fully fluorescent surface 1 m from the UV torch at normal incidence (default 70).
    pub uv_counts_at_1m: f64,
    /// Full or fast rendering (default full).
    pub render: RenderMode,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            scene: "toilet".into(),
            frames: 300,
            seed: 1,
            rgbd_hz: 30.0,
            uv_hz: 30.0,
            thermal_hz: 8.7,
            uv_offset_s: 0.0113,
            thermal_offset_s: 0.047,
            start_secs: 1.7e9,
            walk_duration_s: 0.0,
            walk: WalkConfig::default(),
            sensors: SensorModelConfig::default(),
            uv_counts_at_1m: 70.0,
            render: RenderMode::Full,
        }
    }
}

/// A scene by name: `toilet` or `ward`.
pub fn scene_by_name(name: &str) -> Result<Scene> {
    match name {
        "toilet" => Ok(super::toilet::toilet()),
        "ward" => Ok(super::ward::ward()),
        other => Err(SensorError::field("<sim config>", "scene", format!("unknown scene `{other}` (expected toilet or ward)"))),
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Event {
    Color(usize),
    Depth(usize),
    Thermal(usize),
    Uv(usize),
}

/// The simulator: yields the rig's messages in stamp order, rendering each on demand.
pub struct Simulator {
    cfg: SimConfig,
    scene: Scene,
    rig: Rig,
    walk: Walk,
    luts: [RayLut; 3],
    rgbd_stamps: Vec<Stamp>,
    thermal_stamps: Vec<Stamp>,
    uv_stamps: Vec<Stamp>,
    events: Vec<(Stamp, Event)>,
    next: usize,
    pending_depth: Option<DepthFrame>,
}

impl std::fmt::Debug for Simulator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Simulator").field("scene", &self.scene.name).field("frames", &self.cfg.frames).field("next", &self.next).finish()
    }
}

/// The stamp `t` seconds after `start` seconds since the epoch, exact to the nanosecond.
fn stamp_at(start: f64, t: f64) -> Stamp {
    Stamp(Stamp::from_secs(start).0 + (t * 1e9).round() as i64)
}

fn clock(start: f64, offset: f64, hz: f64, end: f64) -> Vec<Stamp> {
    let mut v = Vec::new();
    let mut k = 0usize;
    loop {
        let t = offset + k as f64 / hz;
        if t > end {
            break;
        }
        v.push(stamp_at(start, t));
        k += 1;
    }
    v
}

impl Simulator {
    /// A simulator for `cfg` with the [`default_rig`].
    pub fn new(cfg: SimConfig) -> Result<Self> {
        Self::with_rig(cfg, default_rig())
    }

    /// A simulator for `cfg` with a given rig (it must have thermal and UV cameras).
    pub fn with_rig(cfg: SimConfig, rig: Rig) -> Result<Self> {
        let scene = scene_by_name(&cfg.scene)?;
        for (name, hz) in [("rgbd_hz", cfg.rgbd_hz), ("uv_hz", cfg.uv_hz), ("thermal_hz", cfg.thermal_hz)] {
            if !(hz.is_finite() && hz > 0.0) {
                return Err(SensorError::field("<sim config>", name, format!("must be a positive rate in hertz, got {hz}")));
            }
        }
        let (Some(th), Some(uv)) = (rig.thermal.as_ref(), rig.uv.as_ref()) else {
            return Err(SensorError::field("<rig>", "cameras", "the simulator needs thermal and uv cameras"));
        };
        let luts = [RayLut::new(&rig.rgb.camera), RayLut::new(&th.camera), RayLut::new(&uv.camera)];
        let log_s = cfg.frames.saturating_sub(1) as f64 / cfg.rgbd_hz;
        let walk = Walk::new(&scene, 1.0, cfg.seed, &cfg.walk);
        let walk_s = if cfg.walk_duration_s > 0.0 {
            cfg.walk_duration_s
        } else {
            (log_s + 1.0 / cfg.rgbd_hz).max(8.0).max(walk.min_physical_duration_s())
        };
        let walk = walk.with_duration(walk_s);
        let rgbd_stamps: Vec<Stamp> = (0..cfg.frames).map(|i| stamp_at(cfg.start_secs, i as f64 / cfg.rgbd_hz)).collect();
        let (thermal_stamps, uv_stamps) = if cfg.frames == 0 {
            (Vec::new(), Vec::new())
        } else {
            (clock(cfg.start_secs, cfg.thermal_offset_s, cfg.thermal_hz, log_s), clock(cfg.start_secs, cfg.uv_offset_s, cfg.uv_hz, log_s))
        };
        let mut events: Vec<(Stamp, Event)> = Vec::new();
        for (i, s) in rgbd_stamps.iter().enumerate() {
            events.push((*s, Event::Color(i)));
            events.push((*s, Event::Depth(i)));
        }
        events.extend(thermal_stamps.iter().enumerate().map(|(i, s)| (*s, Event::Thermal(i))));
        events.extend(uv_stamps.iter().enumerate().map(|(i, s)| (*s, Event::Uv(i))));
        events.sort_by_key(|e| e.0);
        Ok(Simulator { cfg, scene, rig, walk, luts, rgbd_stamps, thermal_stamps, uv_stamps, events, next: 0, pending_depth: None })
    }

    /// The configuration.
    pub fn config(&self) -> &SimConfig {
        &self.cfg
    }

    /// Duration of one loop of the walk, seconds (the log may cover less or more than one loop).
    pub fn walk_duration_s(&self) -> f64 {
        self.walk.duration_s()
    }

    /// The ground-truth rig.
    pub fn rig(&self) -> &Rig {
        &self.rig
    }

    /// The scene.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// Stamps of the RGB-D, thermal and UV frames.
    pub fn stamps(&self, s: Spectrum) -> &[Stamp] {
        match s {
            Spectrum::Rgb => &self.rgbd_stamps,
            Spectrum::Thermal => &self.thermal_stamps,
            Spectrum::Uv => &self.uv_stamps,
        }
    }

    /// Simulation time of a stamp, seconds since the first RGB-D frame.
    pub fn sim_time(&self, stamp: Stamp) -> f64 {
        stamp.secs_since(Stamp::from_secs(self.cfg.start_secs))
    }

    /// Ground truth `world_from_rgb` at any stamp.
    pub fn world_from_rgb(&self, stamp: Stamp) -> Isometry3<f64> {
        self.walk.pose(self.sim_time(stamp))
    }

    /// Ground truth `world_from_cam` of a camera at any stamp.
    pub fn world_from_camera(&self, s: Spectrum, stamp: Stamp) -> Isometry3<f64> {
        let cam_from_rgb = self.rig.camera(s).map(|c| c.cam_from_rgb).unwrap_or_else(Isometry3::identity);
        self.world_from_rgb(stamp) * cam_from_rgb.inverse()
    }

    /// Ground-truth trajectory: `world_from_rgb` at every RGB-D stamp.
    pub fn trajectory(&self) -> Trajectory {
        let mut t = Trajectory::default();
        for s in &self.rgbd_stamps {
            t.push(*s, self.world_from_rgb(*s));
        }
        t
    }

    /// Ground-truth UV and heat regions of the scene (world frame).
    pub fn regions(&self) -> Vec<GroundTruthRegion> {
        regions(&self.scene)
    }

    fn lut(&self, s: Spectrum) -> &RayLut {
        &self.luts[match s {
            Spectrum::Rgb => 0,
            Spectrum::Thermal => 1,
            Spectrum::Uv => 2,
        }]
    }

    /// Noise-free ground truth of camera `s` at `stamp`: true depth, temperature, UV, points.
    pub fn truth(&self, s: Spectrum, stamp: Stamp) -> TruthImage {
        let ch = Channels { rgb: s == Spectrum::Rgb, thermal: s == Spectrum::Thermal, uv: s == Spectrum::Uv };
        render_truth(&self.scene, self.lut(s), &self.world_from_camera(s, stamp), self.sim_time(stamp), ch)
    }

    fn truth_for_render(&self, s: Spectrum, stamp: Stamp) -> TruthImage {
        if self.cfg.render == RenderMode::Fast && s != Spectrum::Thermal {
            let full = self.lut(s);
            let (w, h) = (full.width as usize, full.height as usize);
            let (hw, hh) = (w.div_ceil(2), h.div_ceil(2));
            let dirs = (0..hh)
                .flat_map(|v| (0..hw).map(move |u| (u, v)))
                .map(|(u, v)| full.dirs[(2 * v).min(h - 1) * w + (2 * u).min(w - 1)])
                .collect();
            let half = RayLut { width: hw as u32, height: hh as u32, dirs };
            let ch = Channels { rgb: s == Spectrum::Rgb, thermal: false, uv: s == Spectrum::Uv };
            let t = render_truth(&self.scene, &half, &self.world_from_camera(s, stamp), self.sim_time(stamp), ch);
            let idx: Vec<usize> = (0..h).flat_map(|v| (0..w).map(move |u| (v / 2) * hw + u / 2)).collect();
            return TruthImage {
                width: w as u32,
                height: h as u32,
                depth_m: idx.iter().map(|&i| t.depth_m[i]).collect(),
                cos_incidence: idx.iter().map(|&i| t.cos_incidence[i]).collect(),
                point: idx.iter().map(|&i| t.point[i]).collect(),
                object: idx.iter().map(|&i| t.object[i]).collect(),
                rgb: idx.iter().map(|&i| t.rgb[i]).collect(),
                kelvin: idx.iter().map(|&i| t.kelvin[i]).collect(),
                uv: idx.iter().map(|&i| t.uv[i]).collect(),
            };
        }
        self.truth(s, stamp)
    }

    /// The RGB-D frame `i` with its sensor models (colour and aligned depth).
    pub fn render_rgbd(&self, i: usize) -> Option<RgbdFrame> {
        let stamp = *self.rgbd_stamps.get(i)?;
        let t = self.truth_for_render(Spectrum::Rgb, stamp);
        let (w, h) = (t.width, t.height);
        let linear: Vec<[f32; 3]> = t.rgb.par_iter().map(|p| p.map(|c| 255.0 * c.clamp(0.0, 1.0).powf(1.0 / 2.2))).collect();
        let color = rgb_response(&Image { width: w, height: h, data: linear }, &self.cfg.sensors, hash3(self.cfg.seed, 0xC0, i as u64));
        let depth = depth_response(&t, &self.cfg.sensors, hash3(self.cfg.seed, 0xDE, i as u64));
        Some(RgbdFrame { color: ColorFrame { stamp, image: color }, depth: DepthFrame { stamp, image: depth } })
    }

    /// The thermal frame `i` (kelvin) with optical blur and NETD.
    pub fn render_thermal(&self, i: usize) -> Option<ThermalFrame> {
        let stamp = *self.thermal_stamps.get(i)?;
        let t = self.truth(Spectrum::Thermal, stamp);
        let k: Vec<f32> = t.kelvin.par_iter().map(|&k| if k.is_finite() { k } else { self.scene.ambient_kelvin as f32 }).collect();
        let img = Image { width: t.width, height: t.height, data: k };
        Some(ThermalFrame { stamp, kelvin: thermal_response(&img, &self.cfg.sensors, hash3(self.cfg.seed, 0x7E, i as u64)) })
    }

    /// The UV frame `i` (8-bit counts) with blur, dark level, shot and read noise.
    pub fn render_uv(&self, i: usize) -> Option<UvFrame> {
        let stamp = *self.uv_stamps.get(i)?;
        let t = self.truth_for_render(Spectrum::Uv, stamp);
        let expected: Vec<f32> = t.uv.par_iter().map(|&u| u * self.cfg.uv_counts_at_1m as f32).collect();
        let img = Image { width: t.width, height: t.height, data: expected };
        Some(UvFrame { stamp, intensity: uv_response(&img, &self.cfg.sensors, hash3(self.cfg.seed, 0x0F, i as u64)) })
    }

    /// Number of messages left to yield.
    pub fn remaining(&self) -> usize {
        self.events.len() - self.next
    }
}

/// Depth sensor model: range limits, holes at depth edges and grazing angles, sigma = k z^2 noise.
pub fn depth_response(t: &TruthImage, cfg: &SensorModelConfig, seed: u64) -> Image<f32> {
    let (w, h) = (t.width as usize, t.height as usize);
    if w == 0 || h == 0 {
        return Image { width: t.width, height: t.height, data: Vec::new() };
    }
    let cos_max = cfg.depth_max_incidence_deg.to_radians().cos() as f32;
    // Smooth the noise a little (structured-light depth is spatially correlated); one stream per row.
    let mut white = vec![0.0f32; w * h];
    white.par_chunks_mut(w).enumerate().for_each(|(v, row)| {
        let mut rng = NormalStream::keyed(seed, 0xD1, v as u64);
        row.iter_mut().for_each(|x| *x = rng.sample() as f32);
    });
    let corr = gaussian_blur(&Image { width: t.width, height: t.height, data: white }, 0.7);
    let gain = 1.0 / 0.4; // keeps unit variance after the 0.7 px blur (1 / sqrt(4 pi sigma^2))
    let mut out = vec![0.0f32; w * h];
    out.par_chunks_mut(w).enumerate().for_each(|(v, row)| {
        let mut rng = NormalStream::keyed(seed, 0xD0, v as u64);
        for (u, px) in row.iter_mut().enumerate() {
            let i = v * w + u;
            let z = t.depth_m[i];
            let drop = rng.uniform() < 0.002;
            if !z.is_finite() || z < cfg.depth_min_m as f32 || z > cfg.depth_max_m as f32 || t.cos_incidence[i] < cos_max || drop {
                continue;
            }
            let jump = cfg.depth_edge_jump_fraction as f32 * z;
            let edge = [(u.wrapping_sub(1), v), (u + 1, v), (u, v.wrapping_sub(1)), (u, v + 1)].iter().any(|&(uu, vv)| {
                uu < w && vv < h && {
                    let zn = t.depth_m[vv * w + uu];
                    !zn.is_finite() || (zn - z).abs() > jump
                }
            });
            if edge {
                continue;
            }
            let sigma = (cfg.depth_sigma_per_z2 * (z as f64).powi(2)) as f32;
            *px = z + sigma * corr.data[i] * gain;
        }
    });
    Image { width: t.width, height: t.height, data: out }
}

impl FrameSource for Simulator {
    fn next_message(&mut self) -> Option<Result<SensorMessage>> {
        let (_, ev) = *self.events.get(self.next)?;
        self.next += 1;
        let msg = match ev {
            Event::Color(i) => {
                let f = self.render_rgbd(i)?;
                self.pending_depth = Some(f.depth);
                SensorMessage::Color(f.color)
            }
            Event::Depth(i) => match self.pending_depth.take() {
                Some(d) => SensorMessage::Depth(d),
                None => SensorMessage::Depth(self.render_rgbd(i)?.depth),
            },
            Event::Thermal(i) => SensorMessage::Thermal(self.render_thermal(i)?),
            Event::Uv(i) => SensorMessage::Uv(self.render_uv(i)?),
        };
        Some(Ok(msg))
    }
}
