//! [`BagSource`]: the rig's frames from a ROS 2 MCAP bag, as a [`FrameSource`].

use std::collections::BTreeMap;
use std::path::Path;

use super::bag_reader::{Damage, RawBagReader, RawMessage};
use super::image_codec::{decode_color, decode_depth, decode_thermal, decode_uv};
use super::ros_msgs::{CameraInfoMsg, ImageMsg};
use super::topics::{InfoOf, TopicRole, Topics};
use crate::error::{Result, SensorError};
use crate::frames::SensorMessage;
use crate::source::FrameSource;
use crate::stamp::Stamp;

/// Frames of a ROS 2 bag in log-time order, streamed chunk by chunk; damaged parts are skipped
/// and reported ([`BagSource::damage`]), camera-info messages are kept ([`BagSource::camera_info`]).
#[derive(Debug)]
pub struct BagSource {
    reader: RawBagReader,
    topics: Topics,
    kelvin_per_count: f64,
    infos: BTreeMap<InfoOf, CameraInfoMsg>,
}

impl BagSource {
    /// Opens the bag at `path`, taking streams from `topics`; thermal counts are scaled by
    /// `thermal_kelvin_per_count` kelvin.
    pub fn open(path: &Path, topics: &Topics, thermal_kelvin_per_count: f64) -> Result<Self> {
        if !(thermal_kelvin_per_count.is_finite() && thermal_kelvin_per_count > 0.0) {
            return Err(SensorError::field(
                path.display().to_string(),
                "thermal_kelvin_per_count",
                format!("{thermal_kelvin_per_count} is not a positive number"),
            ));
        }
        Ok(BagSource {
            reader: RawBagReader::open(path)?,
            topics: topics.clone(),
            kelvin_per_count: thermal_kelvin_per_count,
            infos: BTreeMap::new(),
        })
    }

    /// What could not be read so far: byte offset and what.
    pub fn damage(&self) -> &[Damage] {
        self.reader.damage()
    }

    /// The latest camera info received for a camera's info topic, if any.
    pub fn camera_info(&self, of: InfoOf) -> Option<&CameraInfoMsg> {
        self.infos.get(&of)
    }

    /// The underlying raw reader (channels, indexing).
    pub fn raw(&self) -> &RawBagReader {
        &self.reader
    }

    /// An image whose size disagrees with the latest camera_info of its camera.
    fn size_disagreement(&self, role: TopicRole, img: &ImageMsg, what: &str) -> Option<SensorError> {
        let of = match role {
            TopicRole::Color => InfoOf::Color,
            TopicRole::Depth => InfoOf::Depth,
            TopicRole::Thermal => InfoOf::Thermal,
            TopicRole::Uv => InfoOf::Uv,
            TopicRole::Info(_) => return None,
        };
        let info = self.infos.get(&of).or_else(|| if of == InfoOf::Depth { self.infos.get(&InfoOf::Color) } else { None })?;
        // A camera_info of 0x0 says nothing about the size.
        if info.width == 0 || info.height == 0 || (info.width, info.height) == (img.width, img.height) {
            return None;
        }
        Some(SensorError::SizeMismatch {
            what: what.to_owned(),
            camera: format!("{} (per its camera_info)", of.name()),
            got_w: img.width,
            got_h: img.height,
            want_w: info.width,
            want_h: info.height,
        })
    }

    fn decode(&mut self, m: RawMessage, role: TopicRole) -> Option<Result<SensorMessage>> {
        let what = |stamp: Stamp| format!("{} @ {stamp}", m.channel.topic);
        if m.channel.message_encoding != "cdr" {
            return Some(Err(SensorError::BadMessage {
                what: what(Stamp(m.log_time as i64)),
                reason: format!("message encoding `{}` (want cdr)", m.channel.message_encoding),
            }));
        }
        if let TopicRole::Info(of) = role {
            match CameraInfoMsg::decode(&m.data) {
                Ok(info) => {
                    self.infos.insert(of, info);
                    return None;
                }
                Err(e) => {
                    return Some(Err(SensorError::BadMessage { what: what(Stamp(m.log_time as i64)), reason: format!("CameraInfo: {e}") }))
                }
            }
        }
        let img = match ImageMsg::decode(&m.data) {
            Ok(i) => i,
            Err(e) => return Some(Err(SensorError::BadMessage { what: what(Stamp(m.log_time as i64)), reason: format!("Image: {e}") })),
        };
        let w = what(img.header.stamp);
        if let Some(e) = self.size_disagreement(role, &img, &w) {
            return Some(Err(e));
        }
        Some(match role {
            TopicRole::Color => decode_color(&img, &w).map(SensorMessage::Color),
            TopicRole::Depth => decode_depth(&img, &w).map(SensorMessage::Depth),
            TopicRole::Thermal => decode_thermal(&img, &w, self.kelvin_per_count).map(SensorMessage::Thermal),
            TopicRole::Uv => decode_uv(&img, &w).map(SensorMessage::Uv),
            TopicRole::Info(_) => return None,
        })
    }
}

impl FrameSource for BagSource {
    fn next_message(&mut self) -> Option<Result<SensorMessage>> {
        loop {
            let m = self.reader.next_message()?;
            let Some(role) = self.topics.role(&m.channel.topic) else { continue };
            if let Some(out) = self.decode(m, role) {
                return Some(out);
            }
        }
    }

    fn is_partial(&self) -> bool {
        !self.reader.damage().is_empty()
    }

    fn expected_frames(&self) -> Option<usize> {
        let color = self.reader.message_count(&self.topics.color)?;
        let depth = self.reader.message_count(&self.topics.depth)?;
        usize::try_from(color.min(depth)).ok()
    }
}
