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

pub mod bag_reader;
pub mod bag_source;
pub mod bag_writer;
pub mod cdr;
pub mod image_codec;
pub mod records;
pub mod ros_msgs;
pub mod topics;

pub use bag_reader::{Damage, RawBagReader};
pub use bag_source::BagSource;
pub use bag_writer::BagWriter;
pub use topics::Topics;
