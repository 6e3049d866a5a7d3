//! Writes the rig's messages as a ROS 2 bag in MCAP (profile `ros2`, `ros2msg` schemas, `cdr`
//! messages, zstd chunks), which `ros2 bag`, Foxglove and the `mcap` CLI open.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use mcap::records::MessageHeader;
use mcap::{Compression, WriteOptions, Writer};

use super::image_codec::{encode_color, encode_depth, encode_thermal, encode_uv};
use super::ros_msgs::{camera_info_schema, image_schema, CameraInfoMsg, Header, CAMERA_INFO_SCHEMA_NAME, IMAGE_SCHEMA_NAME};
use super::topics::{frame_id, Topics};
use crate::camera::PinholeCamera;
use crate::error::{Result, SensorError};
use crate::frames::SensorMessage;
use crate::rig::Spectrum;
use crate::stamp::Stamp;

/// Target uncompressed size of a chunk in bytes (a few frames; bounds the reader's memory).
pub const CHUNK_SIZE_BYTES: u64 = 4 * 1024 * 1024;

/// A ROS 2 MCAP bag being written. The file appears at its path only when [`BagWriter::finish`]
/// succeeds (it is written beside it as `<name>.part` until then), so a failed run never leaves a
/// half bag where a good one was.
pub struct BagWriter {
    writer: Writer<BufWriter<File>>,
    path: PathBuf,
    part: PathBuf,
    topics: Topics,
    kelvin_per_count: f64,
    image_schema: u16,
    info_schema: u16,
    channels: HashMap<String, u16>,
    sequence: HashMap<u16, u32>,
}

impl std::fmt::Debug for BagWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BagWriter").field("path", &self.path).field("topics", &self.topics).finish_non_exhaustive()
    }
}

fn mcap_err(path: &Path, e: mcap::McapError) -> SensorError {
    match e {
        mcap::McapError::Io(io) => SensorError::io(path, io),
        other => SensorError::BadLog { path: path.to_owned(), reason: other.to_string() },
    }
}

impl BagWriter {
    /// Starts a bag at `path` with the rig's `topics`; thermal frames are written as radiometric
    /// mono16 counts of `thermal_kelvin_per_count` kelvin.
    pub fn create(path: &Path, topics: &Topics, thermal_kelvin_per_count: f64) -> Result<BagWriter> {
        Self::create_with_chunk_size(path, topics, thermal_kelvin_per_count, CHUNK_SIZE_BYTES)
    }

    /// As [`BagWriter::create`], with chunks of about `chunk_size_bytes` (uncompressed) each.
    pub fn create_with_chunk_size(path: &Path, topics: &Topics, thermal_kelvin_per_count: f64, chunk_size_bytes: u64) -> Result<BagWriter> {
        if !(thermal_kelvin_per_count.is_finite() && thermal_kelvin_per_count > 0.0) {
            return Err(SensorError::field(
                path.display().to_string(),
                "thermal_kelvin_per_count",
                format!("{thermal_kelvin_per_count} is not a positive number"),
            ));
        }
        let mut name = path.file_name().map(|n| n.to_os_string()).unwrap_or_else(|| "bag.mcap".into());
        name.push(".part");
        let part = path.with_file_name(name);
        let file = File::create(&part).map_err(|e| SensorError::io(&part, e))?;
        let mut writer = WriteOptions::new()
            .profile("ros2")
            .library(concat!("spectramap-sensors ", env!("CARGO_PKG_VERSION")))
            .compression(Some(Compression::Zstd))
            .chunk_size(Some(chunk_size_bytes))
            .create(BufWriter::new(file))
            .map_err(|e| mcap_err(&part, e))?;
        let image_schema = writer.add_schema(IMAGE_SCHEMA_NAME, "ros2msg", image_schema().as_bytes()).map_err(|e| mcap_err(&part, e))?;
        let info_schema =
            writer.add_schema(CAMERA_INFO_SCHEMA_NAME, "ros2msg", camera_info_schema().as_bytes()).map_err(|e| mcap_err(&part, e))?;
        Ok(BagWriter {
            writer,
            path: path.to_owned(),
            part,
            topics: topics.clone(),
            kelvin_per_count: thermal_kelvin_per_count,
            image_schema,
            info_schema,
            channels: HashMap::new(),
            sequence: HashMap::new(),
        })
    }

    fn channel(&mut self, topic: &str, schema: u16) -> Result<u16> {
        if let Some(&id) = self.channels.get(topic) {
            return Ok(id);
        }
        let id = self.writer.add_channel(schema, topic, "cdr", &BTreeMap::new()).map_err(|e| mcap_err(&self.part, e))?;
        self.channels.insert(topic.to_owned(), id);
        Ok(id)
    }

    fn put(&mut self, topic: &str, schema: u16, stamp: Stamp, payload: &[u8]) -> Result<()> {
        let t = u64::try_from(stamp.0).map_err(|_| SensorError::BadMessage {
            what: format!("{topic} @ {stamp}"),
            reason: "stamp before 1970 cannot be an MCAP log time".into(),
        })?;
        let channel_id = self.channel(topic, schema)?;
        let seq = self.sequence.entry(channel_id).or_insert(0);
        *seq = seq.wrapping_add(1);
        let header = MessageHeader { channel_id, sequence: *seq, log_time: t, publish_time: t };
        self.writer.write_to_known_channel(&header, payload).map_err(|e| mcap_err(&self.part, e))
    }

    /// Writes one frame on its topic (log time = publish time = the frame's stamp).
    pub fn write(&mut self, msg: &SensorMessage) -> Result<()> {
        let (topic, image) = match msg {
            SensorMessage::Color(f) => (self.topics.color.clone(), encode_color(f, frame_id(Spectrum::Rgb))),
            SensorMessage::Depth(f) => (self.topics.depth.clone(), encode_depth(f, frame_id(Spectrum::Rgb))),
            SensorMessage::Thermal(f) => {
                (self.topics.thermal.clone(), encode_thermal(f, frame_id(Spectrum::Thermal), self.kelvin_per_count))
            }
            SensorMessage::Uv(f) => (self.topics.uv.clone(), encode_uv(f, frame_id(Spectrum::Uv))),
        };
        let schema = self.image_schema;
        self.put(&topic, schema, msg.stamp(), &image.encode())
    }

    /// Writes a camera's intrinsics as `sensor_msgs/CameraInfo` on its info topic (for RGB also on
    /// the depth info topic, since depth is aligned to colour).
    pub fn write_camera_info(&mut self, s: Spectrum, cam: &PinholeCamera, stamp: Stamp) -> Result<()> {
        let payload = CameraInfoMsg::from_camera(cam, Header { stamp, frame_id: frame_id(s).into() }).encode();
        let schema = self.info_schema;
        let topic = self.topics.info_topic(s).to_owned();
        self.put(&topic, schema, stamp, &payload)?;
        if s == Spectrum::Rgb {
            let depth_info = self.topics.depth_info.clone();
            self.put(&depth_info, schema, stamp, &payload)?;
        }
        Ok(())
    }

    /// Writes the summary and footer, flushes, and moves the bag to its path.
    pub fn finish(mut self) -> Result<()> {
        self.writer.finish().map_err(|e| mcap_err(&self.part, e))?;
        let buf = self.writer.into_inner();
        let file = buf.into_inner().map_err(|e| SensorError::io(&self.part, e.into_error()))?;
        file.sync_all().map_err(|e| SensorError::io(&self.part, e))?;
        std::fs::rename(&self.part, &self.path).map_err(|e| SensorError::io(&self.path, e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frames::{ColorFrame, Image, ThermalFrame};

    #[test]
    fn writes_a_bag_the_mcap_crate_reads() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("w.mcap");
        let mut w = BagWriter::create(&path, &Topics::default(), 0.01).expect("create");
        let cam = PinholeCamera::ideal(4, 2, 3.0, 3.0, 2.0, 1.0);
        w.write_camera_info(Spectrum::Rgb, &cam, Stamp(10)).expect("info");
        w.write(&SensorMessage::Color(ColorFrame { stamp: Stamp(20), image: Image::filled(4, 2, [1, 2, 3]) })).expect("color");
        w.write(&SensorMessage::Thermal(ThermalFrame { stamp: Stamp(30), kelvin: Image::filled(4, 2, 300.0) })).expect("thermal");
        assert!(!path.exists(), "the bag appears only on finish");
        w.finish().expect("finish");
        let bytes = std::fs::read(&path).expect("read");
        let msgs: Vec<_> = mcap::MessageStream::new(&bytes).expect("stream").collect::<std::result::Result<_, _>>().expect("messages");
        let topics: Vec<&str> = msgs.iter().map(|m| m.channel.topic.as_str()).collect();
        assert_eq!(
            topics,
            ["/camera/color/camera_info", "/camera/aligned_depth_to_color/camera_info", "/camera/color/image_raw", "/thermal/image_raw"]
        );
        assert_eq!(msgs[2].log_time, 20);
        let schema = msgs[2].channel.schema.as_ref().expect("schema");
        assert_eq!((schema.name.as_str(), schema.encoding.as_str()), ("sensor_msgs/msg/Image", "ros2msg"));
        assert_eq!(msgs[2].channel.message_encoding, "cdr");
    }
}
