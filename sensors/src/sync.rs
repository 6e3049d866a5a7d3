//! Time sync: pairs colour with depth into RGB-D frames, and each RGB-D frame with the nearest
//! thermal and UV frames within a skew, streaming over a [`FrameSource`] with a bounded look-ahead.
//!
//! Thermal runs at 8.7 Hz against 30 Hz RGB-D, so most RGB-D frames reuse a thermal frame (up to
//! ~60 ms old); a thermal or UV frame may be paired with several RGB-D frames. Stamps going
//! backwards or repeating, gaps longer than [`SyncConfig::max_gap_s`], colour frames without depth
//! and unreadable messages are reported as [`SyncWarning`]s, and the skews are summarised in
//! [`SyncStats`].

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};

use crate::frames::{ColorFrame, DepthFrame, RgbdFrame, SensorMessage, SyncedFrame, ThermalFrame, UvFrame};
use crate::log::Topics;
use crate::source::FrameSource;
use crate::stamp::Stamp;

/// How far apart in time frames may be and still be paired.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SyncConfig {
    /// Largest |depth - colour| stamp difference for an RGB-D pair, seconds. Default 0.02.
    pub max_rgbd_skew_s: f64,
    /// Largest |thermal - RGB-D| stamp difference, seconds. Default 0.07 (8.7 Hz thermal).
    pub max_thermal_skew_s: f64,
    /// Largest |UV - RGB-D| stamp difference, seconds. Default 0.02.
    pub max_uv_skew_s: f64,
    /// A stream silent for longer than this is reported as a gap, seconds. Default 1.0.
    pub max_gap_s: f64,
}

impl Default for SyncConfig {
    fn default() -> Self {
        SyncConfig { max_rgbd_skew_s: 0.02, max_thermal_skew_s: 0.07, max_uv_skew_s: 0.02, max_gap_s: 1.0 }
    }
}

/// One of the rig's streams.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum StreamKind {
    /// Colour images.
    Color,
    /// Depth images.
    Depth,
    /// Thermal images.
    Thermal,
    /// UV images.
    Uv,
}

impl StreamKind {
    fn of(m: &SensorMessage) -> Self {
        match m {
            SensorMessage::Color(_) => StreamKind::Color,
            SensorMessage::Depth(_) => StreamKind::Depth,
            SensorMessage::Thermal(_) => StreamKind::Thermal,
            SensorMessage::Uv(_) => StreamKind::Uv,
        }
    }

    fn index(self) -> usize {
        self as usize
    }

    /// The stream's topic under `topics`.
    pub fn topic(self, topics: &Topics) -> &str {
        match self {
            StreamKind::Color => &topics.color,
            StreamKind::Depth => &topics.depth,
            StreamKind::Thermal => &topics.thermal,
            StreamKind::Uv => &topics.uv,
        }
    }
}

/// Something the sync noticed in the recording.
#[derive(Debug, Clone, PartialEq)]
pub enum SyncWarning {
    /// A frame whose stamp is not later than the previous one on its topic (dropped).
    OutOfOrder {
        /// Topic.
        topic: String,
        /// Stamp of the dropped frame.
        stamp: Stamp,
        /// Stamp of the frame before it.
        previous: Stamp,
    },
    /// A topic silent for longer than `max_gap_s` (reported once per gap).
    Gap {
        /// Topic.
        topic: String,
        /// Last stamp before the gap.
        from: Stamp,
        /// First stamp after the gap (or the end of the log if the stream never resumed).
        to: Stamp,
        /// Whether the stream resumed.
        resumed: bool,
    },
    /// A colour frame with no depth frame within `max_rgbd_skew_s` (dropped).
    ColorWithoutDepth {
        /// Topic.
        topic: String,
        /// Stamp of the colour frame.
        stamp: Stamp,
    },
    /// A message the source could not read (skipped).
    Unreadable {
        /// The source's error.
        reason: String,
    },
}

impl std::fmt::Display for SyncWarning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SyncWarning::OutOfOrder { topic, stamp, previous } if stamp == previous => {
                write!(f, "{topic} @ {stamp}: stamp repeats the previous frame's; frame dropped")
            }
            SyncWarning::OutOfOrder { topic, stamp, previous } => {
                write!(
                    f,
                    "{topic} @ {stamp}: stamp goes back {:.3} s before the previous frame ({previous}); frame dropped",
                    previous.secs_since(*stamp)
                )
            }
            SyncWarning::Gap { topic, from, to, resumed: true } => {
                write!(f, "{topic}: no frames for {:.2} s, from {from} to {to}", to.secs_since(*from))
            }
            SyncWarning::Gap { topic, from, to, resumed: false } => {
                write!(f, "{topic}: stream stops at {from}, {:.2} s before the log ends at {to}", to.secs_since(*from))
            }
            SyncWarning::ColorWithoutDepth { topic, stamp } => {
                write!(f, "{topic} @ {stamp}: no depth frame within the RGB-D skew; colour frame dropped")
            }
            SyncWarning::Unreadable { reason } => write!(f, "{reason}"),
        }
    }
}

/// Median and maximum of |skew| over the paired frames, seconds.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct SkewStats {
    /// Paired frames.
    pub count: usize,
    /// Median |skew|, seconds (0 if none).
    pub median_s: f64,
    /// Largest |skew|, seconds (0 if none).
    pub max_s: f64,
}

impl SkewStats {
    fn from(mut v: Vec<f64>) -> Self {
        if v.is_empty() {
            return SkewStats::default();
        }
        v.sort_by(f64::total_cmp);
        let n = v.len();
        let median_s = if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) };
        SkewStats { count: n, median_s, max_s: v[n - 1] }
    }
}

/// What the sync paired.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct SyncStats {
    /// RGB-D frames yielded.
    pub rgbd_frames: usize,
    /// RGB-D frames with a thermal partner.
    pub with_thermal: usize,
    /// RGB-D frames with a UV partner.
    pub with_uv: usize,
    /// |depth - colour| skew.
    pub rgbd_skew: SkewStats,
    /// |thermal - RGB-D| skew.
    pub thermal_skew: SkewStats,
    /// |UV - RGB-D| skew.
    pub uv_skew: SkewStats,
}

/// Pairs a source's frames into [`SyncedFrame`]s (an iterator); see the module docs.
pub struct Synchronizer {
    source: Box<dyn FrameSource>,
    config: SyncConfig,
    topics: Topics,
    colors: VecDeque<ColorFrame>,
    depths: VecDeque<DepthFrame>,
    ready: VecDeque<RgbdFrame>,
    thermals: VecDeque<ThermalFrame>,
    uvs: VecDeque<UvFrame>,
    last: [Option<Stamp>; 4],
    now: Option<Stamp>,
    exhausted: bool,
    index: usize,
    warnings: Vec<SyncWarning>,
    skews: [Vec<f64>; 3],
}

impl std::fmt::Debug for Synchronizer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Synchronizer").field("config", &self.config).field("index", &self.index).finish_non_exhaustive()
    }
}

fn ns(s: f64) -> i64 {
    (s * 1e9).round() as i64
}

/// The frame in `buf` nearest to `t` within `max_ns`, by a stamp accessor.
fn nearest<T: Clone>(buf: &VecDeque<T>, t: Stamp, max_ns: i64, stamp: impl Fn(&T) -> Stamp) -> Option<T> {
    buf.iter().map(|f| ((stamp(f).0 - t.0).abs(), f)).filter(|(d, _)| *d <= max_ns).min_by_key(|(d, _)| *d).map(|(_, f)| f.clone())
}

impl Synchronizer {
    /// Wraps `source`; warnings name the default topics (see [`Synchronizer::with_topics`]).
    pub fn new(source: Box<dyn FrameSource>, config: SyncConfig) -> Self {
        Synchronizer {
            source,
            config,
            topics: Topics::default(),
            colors: VecDeque::new(),
            depths: VecDeque::new(),
            ready: VecDeque::new(),
            thermals: VecDeque::new(),
            uvs: VecDeque::new(),
            last: [None; 4],
            now: None,
            exhausted: false,
            index: 0,
            warnings: Vec::new(),
            skews: Default::default(),
        }
    }

    /// Names topics as `topics` does in warnings.
    pub fn with_topics(mut self, topics: &Topics) -> Self {
        self.topics = topics.clone();
        self
    }

    /// Warnings so far (out-of-order stamps, gaps, colour without depth, unreadable messages).
    pub fn warnings(&self) -> &[SyncWarning] {
        &self.warnings
    }

    /// Pairing and skew statistics of the frames yielded so far.
    pub fn stats(&self) -> SyncStats {
        SyncStats {
            rgbd_frames: self.index,
            with_thermal: self.skews[1].len(),
            with_uv: self.skews[2].len(),
            rgbd_skew: SkewStats::from(self.skews[0].clone()),
            thermal_skew: SkewStats::from(self.skews[1].clone()),
            uv_skew: SkewStats::from(self.skews[2].clone()),
        }
    }

    /// Whether the wrapped source found part of the log unreadable.
    pub fn is_partial(&self) -> bool {
        self.source.is_partial()
    }

    /// The wrapped source.
    pub fn source(&self) -> &dyn FrameSource {
        self.source.as_ref()
    }

    fn warn(&mut self, w: SyncWarning) {
        tracing::warn!("{w}");
        self.warnings.push(w);
    }

    /// Takes one message from the source; false at the end.
    fn pull(&mut self) -> bool {
        let m = match self.source.next_message() {
            None => {
                self.exhausted = true;
                self.close_gaps();
                return false;
            }
            Some(Err(e)) => {
                self.warn(SyncWarning::Unreadable { reason: e.to_string() });
                return true;
            }
            Some(Ok(m)) => m,
        };
        let kind = StreamKind::of(&m);
        let t = m.stamp();
        if let Some(prev) = self.last[kind.index()] {
            if t <= prev {
                let topic = kind.topic(&self.topics).to_owned();
                self.warn(SyncWarning::OutOfOrder { topic, stamp: t, previous: prev });
                return true;
            }
            if t.secs_since(prev) > self.config.max_gap_s {
                let topic = kind.topic(&self.topics).to_owned();
                self.warn(SyncWarning::Gap { topic, from: prev, to: t, resumed: true });
            }
        }
        self.last[kind.index()] = Some(t);
        self.now = Some(self.now.map_or(t, |n| n.max(t)));
        match m {
            SensorMessage::Color(c) => self.colors.push_back(c),
            SensorMessage::Depth(d) => self.depths.push_back(d),
            SensorMessage::Thermal(f) => self.thermals.push_back(f),
            SensorMessage::Uv(f) => self.uvs.push_back(f),
        }
        true
    }

    /// At the end: streams that stopped more than `max_gap_s` before the log's end.
    fn close_gaps(&mut self) {
        let Some(end) = self.now else { return };
        for kind in [StreamKind::Color, StreamKind::Depth, StreamKind::Thermal, StreamKind::Uv] {
            if let Some(last) = self.last[kind.index()] {
                if end.secs_since(last) > self.config.max_gap_s {
                    let topic = kind.topic(&self.topics).to_owned();
                    self.warn(SyncWarning::Gap { topic, from: last, to: end, resumed: false });
                }
            }
        }
    }

    /// Whether nothing later than `t` can still arrive within `skew_s`.
    fn settled(&self, t: Stamp, skew_s: f64) -> bool {
        self.exhausted || self.now.is_some_and(|n| n.0 > t.0 + ns(skew_s))
    }

    /// Pairs settled colour frames with depth.
    fn pair_rgbd(&mut self) {
        let max = ns(self.config.max_rgbd_skew_s);
        while let Some(c) = self.colors.front() {
            if !self.settled(c.stamp, self.config.max_rgbd_skew_s) {
                break;
            }
            let t = c.stamp;
            let best = self.depths.iter().enumerate().map(|(i, d)| ((d.stamp.0 - t.0).abs(), i)).filter(|(d, _)| *d <= max).min();
            let Some(c) = self.colors.pop_front() else { break };
            match best {
                Some((_, i)) => {
                    // Depth frames up to the chosen one are used or too old for later colour frames.
                    let depth = self.depths.drain(..=i).next_back();
                    if let Some(depth) = depth {
                        self.skews[0].push(depth.stamp.secs_since(c.stamp).abs());
                        self.ready.push_back(RgbdFrame { color: c, depth });
                    }
                }
                None => {
                    let topic = self.topics.color.clone();
                    self.warn(SyncWarning::ColorWithoutDepth { topic, stamp: t });
                }
            }
            let horizon = t.0 - max;
            while self.depths.front().is_some_and(|d| d.stamp.0 < horizon) {
                self.depths.pop_front();
            }
        }
        if self.exhausted && self.colors.is_empty() {
            self.depths.clear();
        }
    }

    /// The next synced frame, or `None` at the end of the source.
    pub fn next_frame(&mut self) -> Option<SyncedFrame> {
        let look = self.config.max_thermal_skew_s.max(self.config.max_uv_skew_s);
        loop {
            self.pair_rgbd();
            if let Some(front) = self.ready.front() {
                if self.settled(front.stamp(), look) {
                    let rgbd = self.ready.pop_front()?;
                    return Some(self.emit(rgbd));
                }
            }
            if self.exhausted {
                if self.ready.is_empty() && self.colors.is_empty() {
                    return None;
                }
                continue;
            }
            self.prune_partners();
            self.pull();
        }
    }

    /// Drops thermal and UV frames that no RGB-D frame still to come can be paired with, so the
    /// buffers stay bounded even when colour or depth is missing for a long stretch.
    fn prune_partners(&mut self) {
        let Some(now) = self.now else { return };
        let earliest = [self.ready.front().map(|f| f.stamp()), self.colors.front().map(|c| c.stamp)].into_iter().flatten().min();
        // A colour frame not yet seen has a stamp of at least `now - max_rgbd_skew`.
        let horizon = earliest.unwrap_or(Stamp(now.0 - ns(self.config.max_rgbd_skew_s))).0;
        let (tmax, umax) = (ns(self.config.max_thermal_skew_s), ns(self.config.max_uv_skew_s));
        while self.thermals.front().is_some_and(|f| f.stamp.0 < horizon - tmax) {
            self.thermals.pop_front();
        }
        while self.uvs.front().is_some_and(|f| f.stamp.0 < horizon - umax) {
            self.uvs.pop_front();
        }
    }

    fn emit(&mut self, rgbd: RgbdFrame) -> SyncedFrame {
        let t = rgbd.stamp();
        let (tmax, umax) = (ns(self.config.max_thermal_skew_s), ns(self.config.max_uv_skew_s));
        let thermal = nearest(&self.thermals, t, tmax, |f| f.stamp);
        let uv = nearest(&self.uvs, t, umax, |f| f.stamp);
        // Later RGB-D frames are later than t: older frames can never be paired again.
        while self.thermals.front().is_some_and(|f| f.stamp.0 < t.0 - tmax) {
            self.thermals.pop_front();
        }
        while self.uvs.front().is_some_and(|f| f.stamp.0 < t.0 - umax) {
            self.uvs.pop_front();
        }
        if let Some(f) = &thermal {
            self.skews[1].push(f.stamp.secs_since(t).abs());
        }
        if let Some(f) = &uv {
            self.skews[2].push(f.stamp.secs_since(t).abs());
        }
        let index = self.index;
        self.index += 1;
        SyncedFrame { index, rgbd, thermal, uv }
    }
}

impl Iterator for Synchronizer {
    type Item = SyncedFrame;

    fn next(&mut self) -> Option<SyncedFrame> {
        self.next_frame()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frames::Image;
    use crate::source::VecSource;

    const MS: i64 = 1_000_000;

    fn color(ms: i64) -> SensorMessage {
        SensorMessage::Color(ColorFrame { stamp: Stamp(ms * MS), image: Image::filled(1, 1, [0, 0, 0]) })
    }
    fn depth(ms: i64) -> SensorMessage {
        SensorMessage::Depth(DepthFrame { stamp: Stamp(ms * MS), image: Image::filled(1, 1, 1.0) })
    }
    fn thermal(ms: i64) -> SensorMessage {
        SensorMessage::Thermal(ThermalFrame { stamp: Stamp(ms * MS), kelvin: Image::filled(1, 1, 300.0) })
    }
    fn uv(ms: i64) -> SensorMessage {
        SensorMessage::Uv(UvFrame { stamp: Stamp(ms * MS), intensity: Image::filled(1, 1, 9.0) })
    }

    /// A source that yields exactly in the given order (VecSource sorts, which would hide disorder).
    struct Ordered(VecDeque<SensorMessage>);
    impl FrameSource for Ordered {
        fn next_message(&mut self) -> Option<crate::Result<SensorMessage>> {
            self.0.pop_front().map(Ok)
        }
    }

    fn run(msgs: Vec<SensorMessage>) -> (Vec<SyncedFrame>, Synchronizer) {
        let mut s = Synchronizer::new(Box::new(Ordered(msgs.into())), SyncConfig::default());
        let frames: Vec<SyncedFrame> = s.by_ref().collect();
        (frames, s)
    }

    #[test]
    fn pairs_nearest_thermal_and_uv_within_skew() {
        let mut msgs = Vec::new();
        for i in 0..30 {
            msgs.push(color(1000 + i * 33));
            msgs.push(depth(1000 + i * 33 + 2));
            msgs.push(uv(1000 + i * 33 + 5));
        }
        for k in 0..9 {
            msgs.push(thermal(1000 + k * 115));
        }
        let mut s = Synchronizer::new(Box::new(VecSource::new(msgs)), SyncConfig::default());
        let frames: Vec<SyncedFrame> = s.by_ref().collect();
        assert_eq!(frames.len(), 30);
        assert!(frames.iter().enumerate().all(|(i, f)| f.index == i));
        for f in &frames {
            let t = f.rgbd.stamp().0 / MS;
            let th = f.thermal.as_ref().expect("every frame within 57.5 ms of a thermal frame").stamp.0 / MS;
            // nearest of the 115 ms grid
            let want = 1000 + ((t - 1000) as f64 / 115.0).round() as i64 * 115;
            assert_eq!(th, want.min(1000 + 8 * 115), "frame at {t}");
            assert_eq!(f.uv.as_ref().expect("uv").stamp.0 / MS, t + 5);
            assert_eq!(f.rgbd.depth.stamp.0 / MS, t + 2);
        }
        let st = s.stats();
        assert_eq!((st.rgbd_frames, st.with_uv), (30, 30));
        assert!(st.thermal_skew.max_s <= 0.0575 + 1e-9 && st.thermal_skew.median_s > 0.0);
        assert!((st.uv_skew.median_s - 0.005).abs() < 1e-9);
        assert!(s.warnings().is_empty(), "{:?}", s.warnings());
    }

    #[test]
    fn no_partner_beyond_the_skew() {
        let (frames, s) = run(vec![color(0), depth(0), thermal(80), uv(30), color(500), depth(500)]);
        assert_eq!(frames.len(), 2);
        assert!(frames[0].thermal.is_none() && frames[0].uv.is_none());
        assert_eq!(s.stats().with_thermal, 0);
    }

    #[test]
    fn thermal_backwards_and_repeats_are_dropped_and_named() {
        let (frames, s) = run(vec![thermal(100), color(100), depth(100), thermal(100), thermal(60), color(133), depth(133), thermal(200)]);
        assert_eq!(frames.len(), 2);
        let w: Vec<String> = s.warnings().iter().map(|w| w.to_string()).collect();
        assert_eq!(w.len(), 2, "{w:?}");
        assert!(w[0].contains("/thermal/image_raw @ 0.100000") && w[0].contains("repeats"), "{w:?}");
        assert!(w[1].contains("/thermal/image_raw @ 0.060000") && w[1].contains("goes back"), "{w:?}");
    }

    #[test]
    fn a_gap_is_reported_once_with_its_stamps() {
        let mut msgs = vec![thermal(0)];
        for i in 0..340 {
            msgs.push(color(i * 33));
            msgs.push(depth(i * 33));
        }
        msgs.push(thermal(11_000)); // 11 s without thermal, then it resumes
        let (frames, s) = run(VecSource::new(msgs).collect_all());
        assert_eq!(frames.len(), 340);
        let gaps: Vec<&SyncWarning> = s.warnings().iter().filter(|w| matches!(w, SyncWarning::Gap { .. })).collect();
        assert_eq!(gaps.len(), 1, "{gaps:?}");
        assert_eq!(
            gaps[0],
            &SyncWarning::Gap { topic: "/thermal/image_raw".into(), from: Stamp(0), to: Stamp(11_000 * MS), resumed: true }
        );
    }

    #[test]
    fn a_stream_that_stops_is_reported_at_the_end() {
        let mut msgs = vec![uv(0)];
        for i in 0..100 {
            msgs.push(color(i * 33));
            msgs.push(depth(i * 33));
        }
        let (_, s) = run(VecSource::new(msgs).collect_all());
        assert!(s.warnings().iter().any(|w| matches!(w, SyncWarning::Gap { resumed: false, from: Stamp(0), .. })), "{:?}", s.warnings());
    }

    #[test]
    fn colour_without_depth_is_reported() {
        let (frames, s) = run(vec![color(0), depth(1), color(33), color(66), depth(66)]);
        assert_eq!(frames.len(), 2);
        assert_eq!(s.warnings(), &[SyncWarning::ColorWithoutDepth { topic: "/camera/color/image_raw".into(), stamp: Stamp(33 * MS) }]);
        assert!((s.stats().rgbd_skew.max_s - 0.001).abs() < 1e-12);
    }

    #[test]
    fn buffers_stay_bounded_without_rgbd() {
        let mut msgs: Vec<SensorMessage> = (0..2000).map(|i| thermal(i * 115)).collect();
        msgs.extend((0..2000).map(|i| uv(i * 33)));
        let mut s = Synchronizer::new(Box::new(VecSource::new(msgs)), SyncConfig::default());
        while !s.exhausted {
            s.prune_partners();
            s.pull();
            assert!(s.thermals.len() <= 2 && s.uvs.len() <= 3, "{} thermal, {} uv buffered", s.thermals.len(), s.uvs.len());
        }
        assert!(s.next_frame().is_none());
    }

    impl VecSource {
        fn collect_all(mut self) -> Vec<SensorMessage> {
            let mut v = Vec::new();
            while let Some(Ok(m)) = self.next_message() {
                v.push(m);
            }
            v
        }
    }
}
