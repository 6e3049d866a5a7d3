//! What a user asks of a new recording before mapping it (`spectramap info`): per topic the
//! count, encoding, resolution, rate and time span; camera_info present or not; the pairing the
//! sync would make; and what is missing for a full map.
//!
//! The pairing is computed by the real [`Synchronizer`] over the recording's stamps (frames
//! without pixels), so it is exactly what `build` will pair, without decoding a single image.

use std::collections::{BTreeMap, VecDeque};
use std::path::Path;

use serde::Serialize;

use super::bag_reader::RawBagReader;
use super::ros_msgs::{CameraInfoMsg, ImageMeta, CAMERA_INFO_SCHEMA_NAME, IMAGE_SCHEMA_NAME};
use super::topics::{InfoOf, TopicRole, Topics};
use crate::dataset::{self, Stream};
use crate::error::{Result, SensorError};
use crate::frames::{ColorFrame, DepthFrame, Image, SensorMessage, ThermalFrame, UvFrame};
use crate::source::FrameSource;
use crate::stamp::Stamp;
use crate::sync::{SyncConfig, SyncStats, Synchronizer};

/// One topic (or dataset stream) of a recording.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TopicInfo {
    /// Messages (frames).
    pub count: usize,
    /// Image encoding of the first message (`rgb8`, `16UC1`, ...; for datasets the PNG type), or null.
    pub encoding: Option<String>,
    /// Image width of the first message, pixels.
    pub width: Option<u32>,
    /// Image height of the first message, pixels.
    pub height: Option<u32>,
    /// Mean rate over the span, Hz (0 for fewer than two messages).
    pub rate_hz: f64,
    /// First stamp, seconds since the epoch.
    pub start_s: f64,
    /// Last stamp, seconds since the epoch.
    pub end_s: f64,
    /// Time span, seconds.
    pub span_s: f64,
    /// Message type (`sensor_msgs/msg/Image`, ...), or the dataset list file.
    pub schema: String,
    /// What the mapper uses it for (`color`, `depth`, `thermal`, `uv`, `color_info`, ...), or null.
    pub role: Option<String>,
}

/// A camera's intrinsics as found in the recording.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CameraInfoSummary {
    /// The info topic looked for.
    pub topic: String,
    /// Whether a message arrived on it.
    pub present: bool,
    /// Width, height, fx, fy, cx, cy of the latest message.
    pub intrinsics: Option<[f64; 6]>,
    /// Distortion model and coefficient count, e.g. `plumb_bob (5)`.
    pub distortion: Option<String>,
}

/// The sync pairing with its warnings.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SyncInfo {
    /// Pairing and skews.
    #[serde(flatten)]
    pub stats: SyncStats,
    /// The sync's warnings, as sentences.
    pub warnings: Vec<String>,
}

/// Everything `spectramap info` reports.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LogInfo {
    /// The recording.
    pub path: String,
    /// `mcap` or `dataset`.
    pub kind: String,
    /// Per topic (dataset: per stream list), by name.
    pub topics: BTreeMap<String, TopicInfo>,
    /// Camera info per camera (`color`, `depth`, `thermal`, `uv`).
    pub camera_info: BTreeMap<String, CameraInfoSummary>,
    /// The pairing the sync would make.
    pub sync: SyncInfo,
    /// What is missing for a full multispectral map, as sentences.
    pub missing: Vec<String>,
    /// Unreadable parts of the log (byte offset and what).
    pub damage: Vec<String>,
    /// Whether part of the log was unreadable.
    pub partial: bool,
    /// Disagreements between the recording and a rig file, if one was checked (empty = agrees).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rig_check: Option<Vec<String>>,
}

/// camera_info focal lengths may differ from the rig's by this fraction before it is reported.
pub const RIG_FOCAL_TOLERANCE: f64 = 0.02;
/// camera_info principal points may differ from the rig's by this many pixels before it is reported.
pub const RIG_CENTRE_TOLERANCE_PX: f64 = 5.0;

impl LogInfo {
    /// Compares image sizes and camera_info intrinsics with `rig` and records what disagrees.
    pub fn check_rig(&mut self, rig: &crate::rig::Rig, topics: &Topics) {
        use crate::rig::Spectrum;
        let mut out = Vec::new();
        let streams = [
            ("color", &topics.color, Spectrum::Rgb),
            ("depth", &topics.depth, Spectrum::Rgb),
            ("thermal", &topics.thermal, Spectrum::Thermal),
            ("uv", &topics.uv, Spectrum::Uv),
        ];
        for (name, topic, s) in streams {
            let key = if self.kind == "dataset" { name.replace("color", "rgb") } else { topic.clone() };
            let Some(t) = self.topics.get(&key) else { continue };
            let Some(cam) = rig.camera(s).map(|c| &c.camera) else {
                out.push(format!("{key} has {} frames but the rig has no {} camera", t.count, s.name()));
                continue;
            };
            if let (Some(w), Some(h)) = (t.width, t.height) {
                if (w, h) != (cam.width, cam.height) {
                    out.push(format!("{key} images are {w}x{h} but the rig's {} camera is {}x{}", s.name(), cam.width, cam.height));
                }
            }
            let Some(ci) = self.camera_info.get(name) else { continue };
            let Some([_, _, fx, fy, cx, cy]) = ci.intrinsics else { continue };
            let off_f = |a: f64, b: f64| (a - b).abs() > RIG_FOCAL_TOLERANCE * b.abs();
            if off_f(fx, cam.fx)
                || off_f(fy, cam.fy)
                || (cx - cam.cx).abs() > RIG_CENTRE_TOLERANCE_PX
                || (cy - cam.cy).abs() > RIG_CENTRE_TOLERANCE_PX
            {
                out.push(format!(
                    "{} says fx {fx} fy {fy} cx {cx} cy {cy}; the rig's {} camera has fx {} fy {} cx {} cy {}",
                    ci.topic,
                    s.name(),
                    cam.fx,
                    cam.fy,
                    cam.cx,
                    cam.cy
                ));
            }
        }
        self.rig_check = Some(out);
    }
}

#[derive(Default)]
struct Acc {
    count: usize,
    first: Option<(Option<String>, Option<u32>, Option<u32>)>,
    start: Option<Stamp>,
    end: Option<Stamp>,
    schema: String,
    role: Option<String>,
}

impl Acc {
    fn see(&mut self, t: Stamp) {
        self.count += 1;
        self.start = Some(self.start.map_or(t, |s| s.min(t)));
        self.end = Some(self.end.map_or(t, |e| e.max(t)));
    }

    fn finish(self) -> TopicInfo {
        let (encoding, width, height) = self.first.unwrap_or((None, None, None));
        let (s, e) = (self.start.unwrap_or_default(), self.end.unwrap_or_default());
        let span_s = e.secs_since(s);
        let rate_hz = if self.count > 1 && span_s > 0.0 { (self.count - 1) as f64 / span_s } else { 0.0 };
        TopicInfo {
            count: self.count,
            encoding,
            width,
            height,
            rate_hz,
            start_s: s.secs(),
            end_s: e.secs(),
            span_s,
            schema: self.schema,
            role: self.role,
        }
    }
}

fn role_name(r: TopicRole) -> String {
    match r {
        TopicRole::Color => "color".into(),
        TopicRole::Depth => "depth".into(),
        TopicRole::Thermal => "thermal".into(),
        TopicRole::Uv => "uv".into(),
        TopicRole::Info(of) => format!("{}_info", of.name()),
    }
}

/// A frame without pixels: only its stamp matters to the sync.
fn stamp_only(role: TopicRole, t: Stamp) -> Option<SensorMessage> {
    let e = || Image { width: 0, height: 0, data: Vec::new() };
    Some(match role {
        TopicRole::Color => SensorMessage::Color(ColorFrame { stamp: t, image: Image { width: 0, height: 0, data: Vec::new() } }),
        TopicRole::Depth => SensorMessage::Depth(DepthFrame { stamp: t, image: e() }),
        TopicRole::Thermal => SensorMessage::Thermal(ThermalFrame { stamp: t, kelvin: e() }),
        TopicRole::Uv => SensorMessage::Uv(UvFrame { stamp: t, intensity: e() }),
        TopicRole::Info(_) => return None,
    })
}

/// Yields stamp-only frames in recording order (no re-sorting: disorder is the sync's to report).
struct Stamps(VecDeque<SensorMessage>);

impl FrameSource for Stamps {
    fn next_message(&mut self) -> Option<Result<SensorMessage>> {
        self.0.pop_front().map(Ok)
    }
}

/// Describes the recording at `path` (an MCAP bag, or a dataset folder) under `topics`.
pub fn describe(path: &Path, topics: &Topics, sync: &SyncConfig) -> Result<LogInfo> {
    if path.is_dir() {
        describe_dataset(path, topics, sync)
    } else {
        describe_bag(path, topics, sync)
    }
}

fn describe_bag(path: &Path, topics: &Topics, sync: &SyncConfig) -> Result<LogInfo> {
    let mut reader = RawBagReader::open(path)?;
    let mut acc: BTreeMap<String, Acc> = BTreeMap::new();
    let mut infos: BTreeMap<InfoOf, CameraInfoMsg> = BTreeMap::new();
    let mut frames = VecDeque::new();
    let mut unreadable = Vec::new();
    while let Some(m) = reader.next_message() {
        let role = topics.role(&m.channel.topic);
        let a = acc.entry(m.channel.topic.clone()).or_insert_with(|| Acc {
            schema: m.channel.schema_name.clone(),
            role: role.map(role_name),
            ..Acc::default()
        });
        let mut t = Stamp(m.log_time as i64);
        match m.channel.schema_name.as_str() {
            IMAGE_SCHEMA_NAME => match ImageMeta::decode(&m.data) {
                Ok(meta) => {
                    t = meta.header.stamp;
                    a.first.get_or_insert((Some(meta.encoding), Some(meta.width), Some(meta.height)));
                }
                Err(e) => {
                    unreadable.push(format!("{} @ {t}: {e}", m.channel.topic));
                    continue;
                }
            },
            CAMERA_INFO_SCHEMA_NAME => match CameraInfoMsg::decode(&m.data) {
                Ok(ci) => {
                    t = ci.header.stamp;
                    a.first.get_or_insert((None, Some(ci.width), Some(ci.height)));
                    if let Some(TopicRole::Info(of)) = role {
                        infos.insert(of, ci);
                    }
                }
                Err(e) => {
                    unreadable.push(format!("{} @ {t}: {e}", m.channel.topic));
                    continue;
                }
            },
            _ => {}
        }
        a.see(t);
        if let Some(f) = role.and_then(|r| stamp_only(r, t)) {
            frames.push_back(f);
        }
    }
    let camera_info = [InfoOf::Color, InfoOf::Depth, InfoOf::Thermal, InfoOf::Uv]
        .into_iter()
        .map(|of| {
            let topic = match of {
                InfoOf::Color => &topics.color_info,
                InfoOf::Depth => &topics.depth_info,
                InfoOf::Thermal => &topics.thermal_info,
                InfoOf::Uv => &topics.uv_info,
            };
            let ci = infos.get(&of);
            let summary = CameraInfoSummary {
                topic: topic.clone(),
                present: ci.is_some(),
                intrinsics: ci.map(|c| [c.width as f64, c.height as f64, c.k[0], c.k[4], c.k[2], c.k[5]]),
                distortion: ci.map(|c| format!("{} ({})", c.distortion_model, c.d.len())),
            };
            (of.name().to_owned(), summary)
        })
        .collect();
    let damage: Vec<String> = reader.damage().iter().map(|d| d.to_string()).chain(unreadable).collect();
    let topics_out: BTreeMap<String, TopicInfo> = acc.into_iter().map(|(k, a)| (k, a.finish())).collect();
    finish(path, "mcap", topics, topics_out, camera_info, frames, sync, damage)
}

fn dataset_encoding(path: &Path) -> Option<(String, u32, u32)> {
    use image::ImageDecoder;
    let reader = image::ImageReader::open(path).ok()?.with_guessed_format().ok()?;
    let format = reader.format().map(|f| format!("{f:?}").to_lowercase()).unwrap_or_else(|| "?".into());
    let dec = reader.into_decoder().ok()?;
    let (w, h) = dec.dimensions();
    Some((format!("{format} {:?}", dec.color_type()), w, h))
}

fn describe_dataset(dir: &Path, topics: &Topics, sync: &SyncConfig) -> Result<LogInfo> {
    let mut out = BTreeMap::new();
    let mut lists = BTreeMap::new();
    for s in Stream::ALL {
        let Some(entries) = dataset::read_list(dir, s)? else { continue };
        let mut a = Acc { schema: format!("{}.txt", s.name()), role: Some(s.name().replace("rgb", "color")), ..Acc::default() };
        if let Some(e) = entries.first() {
            let (enc, w, h) = dataset_encoding(&dir.join(&e.path)).map_or((None, None, None), |(e, w, h)| (Some(e), Some(w), Some(h)));
            a.first = Some((enc, w, h));
        }
        for e in &entries {
            a.see(e.stamp);
        }
        out.insert(s.name().to_owned(), a.finish());
        lists.insert(s, entries);
    }
    if !lists.contains_key(&Stream::Color) {
        return Err(SensorError::BadLog { path: dir.to_owned(), reason: "no rgb.txt: not a TUM RGB-D dataset folder".into() });
    }
    // The same frames, in the order the dataset source yields them (colour+depth associated).
    let none = Vec::new();
    let (c, d) = (lists.get(&Stream::Color).unwrap_or(&none), lists.get(&Stream::Depth).unwrap_or(&none));
    let mut items: Vec<(Stamp, TopicRole)> = Vec::new();
    for (i, j) in dataset::associate(c, d, dataset::ASSOCIATE_MAX_DIFF_S) {
        items.push((c[i].stamp, TopicRole::Color));
        items.push((d[j].stamp, TopicRole::Depth));
    }
    for (s, role) in [(Stream::Thermal, TopicRole::Thermal), (Stream::Uv, TopicRole::Uv)] {
        items.extend(lists.get(&s).into_iter().flatten().map(|e| (e.stamp, role)));
    }
    items.sort();
    let frames = items.into_iter().filter_map(|(t, r)| stamp_only(r, t)).collect();
    let camera_info = [InfoOf::Color, InfoOf::Depth, InfoOf::Thermal, InfoOf::Uv]
        .into_iter()
        .map(|of| {
            (
                of.name().to_owned(),
                CameraInfoSummary {
                    topic: "(dataset folders carry no camera_info)".into(),
                    present: false,
                    intrinsics: None,
                    distortion: None,
                },
            )
        })
        .collect();
    let names = Topics { color: "rgb".into(), depth: "depth".into(), thermal: "thermal".into(), uv: "uv".into(), ..topics.clone() };
    finish(dir, "dataset", &names, out, camera_info, frames, sync, Vec::new())
}

#[allow(clippy::too_many_arguments)]
fn finish(
    path: &Path,
    kind: &str,
    topics: &Topics,
    topic_infos: BTreeMap<String, TopicInfo>,
    camera_info: BTreeMap<String, CameraInfoSummary>,
    frames: VecDeque<SensorMessage>,
    sync: &SyncConfig,
    damage: Vec<String>,
) -> Result<LogInfo> {
    let mut s = Synchronizer::new(Box::new(Stamps(frames)), sync.clone()).with_topics(topics);
    for _ in s.by_ref() {}
    let stats = s.stats();
    let warnings: Vec<String> = s.warnings().iter().map(|w| w.to_string()).collect();
    let mut missing = Vec::new();
    let has = |t: &str| topic_infos.get(t).is_some_and(|i| i.count > 0);
    if !has(&topics.color) {
        missing.push(format!("no colour topic ({}): nothing can be mapped", topics.color));
    }
    if !has(&topics.depth) {
        missing.push(format!("no depth topic ({}): nothing can be mapped", topics.depth));
    }
    if !has(&topics.thermal) {
        missing.push(format!("no thermal topic ({}): maps will have no temperature", topics.thermal));
    } else if topic_infos.get(&topics.thermal).and_then(|i| i.encoding.as_deref()).is_some_and(|e| e == "mono8" || e.contains("L8")) {
        missing.push(format!("thermal topic {} is 8-bit: not radiometric, maps will have no temperature", topics.thermal));
    }
    if !has(&topics.uv) {
        missing.push(format!("no UV topic ({}): maps will have no UV fluorescence", topics.uv));
    }
    if kind == "mcap" {
        for (name, ci) in &camera_info {
            let needed = match name.as_str() {
                "color" => has(&topics.color),
                "thermal" => has(&topics.thermal),
                "uv" => has(&topics.uv),
                _ => false,
            };
            if needed && !ci.present {
                missing.push(format!("no camera_info on {} ({name}): its intrinsics must come from the rig file", ci.topic));
            }
        }
    }
    if stats.rgbd_frames > 0 && has(&topics.thermal) && stats.with_thermal == 0 {
        missing.push(format!("no RGB-D frame has a thermal frame within {} s: check the clocks", sync.max_thermal_skew_s));
    }
    let image_like: Vec<&String> =
        topic_infos.iter().filter(|(_, i)| i.role.is_none() && i.schema == IMAGE_SCHEMA_NAME).map(|(k, _)| k).collect();
    if !image_like.is_empty() && missing.iter().any(|m| m.starts_with("no ")) {
        let list: Vec<&str> = image_like.iter().map(|s| s.as_str()).collect();
        missing.push(format!("image topics not used under the current topic names: {} (remap them, e.g. --topic-color)", list.join(", ")));
    }
    Ok(LogInfo {
        path: path.display().to_string(),
        kind: kind.into(),
        topics: topic_infos,
        camera_info,
        sync: SyncInfo { stats, warnings },
        missing,
        partial: !damage.is_empty(),
        damage,
        rig_check: None,
    })
}

impl LogInfo {
    /// A human-readable report, like `ros2 bag info` but about what the mapper needs.
    pub fn to_text(&self) -> String {
        use std::fmt::Write;
        let mut o = String::new();
        let _ = writeln!(o, "{} ({})", self.path, self.kind);
        let _ = writeln!(o, "{:<44} {:>6} {:>8} {:>10} {:>8} {:>9}  role", "topic", "count", "encoding", "size", "rate Hz", "span s");
        for (t, i) in &self.topics {
            let size = match (i.width, i.height) {
                (Some(w), Some(h)) => format!("{w}x{h}"),
                _ => "-".into(),
            };
            let _ = writeln!(
                o,
                "{:<44} {:>6} {:>8} {:>10} {:>8.2} {:>9.2}  {}",
                t,
                i.count,
                i.encoding.as_deref().unwrap_or("-"),
                size,
                i.rate_hz,
                i.span_s,
                i.role.as_deref().unwrap_or("(unused)")
            );
        }
        let _ = writeln!(o, "camera_info:");
        for (n, c) in &self.camera_info {
            match c.intrinsics {
                Some([w, h, fx, fy, cx, cy]) => {
                    let _ = writeln!(
                        o,
                        "  {n:<8} {}: {w}x{h} fx {fx} fy {fy} cx {cx} cy {cy}, {}",
                        c.topic,
                        c.distortion.as_deref().unwrap_or("")
                    );
                }
                None => {
                    let _ = writeln!(o, "  {n:<8} {}: absent", c.topic);
                }
            }
        }
        let s = &self.sync.stats;
        let _ = writeln!(
            o,
            "sync: {} RGB-D frames (depth skew median {:.1} ms, max {:.1} ms)",
            s.rgbd_frames,
            s.rgbd_skew.median_s * 1e3,
            s.rgbd_skew.max_s * 1e3
        );
        let _ = writeln!(
            o,
            "  with thermal: {} (skew median {:.1} ms, max {:.1} ms)",
            s.with_thermal,
            s.thermal_skew.median_s * 1e3,
            s.thermal_skew.max_s * 1e3
        );
        let _ = writeln!(
            o,
            "  with UV:      {} (skew median {:.1} ms, max {:.1} ms)",
            s.with_uv,
            s.uv_skew.median_s * 1e3,
            s.uv_skew.max_s * 1e3
        );
        for w in &self.sync.warnings {
            let _ = writeln!(o, "  warning: {w}");
        }
        for d in &self.damage {
            let _ = writeln!(o, "damaged: {d}");
        }
        for m in &self.missing {
            let _ = writeln!(o, "missing: {m}");
        }
        match &self.rig_check {
            Some(v) if v.is_empty() => {
                let _ = writeln!(o, "rig: image sizes and camera_info agree with the rig file");
            }
            Some(v) => v.iter().for_each(|m| {
                let _ = writeln!(o, "rig: {m}");
            }),
            None => {}
        }
        if self.missing.is_empty() && self.damage.is_empty() {
            let _ = writeln!(o, "ready to map: colour, depth, thermal and UV all present");
        }
        o
    }
}
