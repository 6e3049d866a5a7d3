//! # Logs: ROS 2 bags in MCAP and TUM-style dataset folders
//!
//! - [`cdr`]: little-endian ROS 2 CDR, writer and bounds-checked reader.
//! - [`ros_msgs`]: `sensor_msgs/Image` and `sensor_msgs/CameraInfo` messages and schema texts.
//! - [`image_codec`]: images <-> typed frames (colour, depth in metres, thermal in kelvin, UV).
//! - [`topics`]: which topic carries which stream ([`Topics`], the `[topics]` config section).
//! - [`bag_writer`]: [`BagWriter`], MCAP output (profile `ros2`, zstd chunks).
//! - [`records`]: MCAP record layout and body parsers (no I/O).
//! - [`bag_reader`]: [`RawBagReader`], streaming, damage-tolerant messages in log-time order.
//! - [`bag_source`]: [`BagSource`], the rig's frames from a bag.
//! - [`info`]: what `spectramap info` reports about a recording.

pub mod bag_reader;
pub mod bag_source;
pub mod bag_writer;
pub mod cdr;
pub mod image_codec;
pub mod info;
pub mod records;
pub mod ros_msgs;
pub mod topics;

pub use bag_reader::{Damage, RawBagReader};
pub use bag_source::BagSource;
pub use bag_writer::BagWriter;
pub use topics::Topics;

use std::path::Path;

use crate::error::{Result, SensorError};
use crate::source::FrameSource;

/// Opens a recording as a frame source: a dataset folder (TUM layout) if `path` is a directory,
/// else an MCAP bag; thermal counts are scaled by `thermal_kelvin_per_count` kelvin.
pub fn open_source(path: &Path, topics: &Topics, thermal_kelvin_per_count: f64) -> Result<Box<dyn FrameSource>> {
    if path.is_dir() {
        Ok(Box::new(crate::dataset::DatasetSource::open(path, thermal_kelvin_per_count)?))
    } else if path.exists() {
        Ok(Box::new(BagSource::open(path, topics, thermal_kelvin_per_count)?))
    } else {
        Err(SensorError::io(path, std::io::Error::new(std::io::ErrorKind::NotFound, "no such recording (MCAP file or dataset folder)")))
    }
}
