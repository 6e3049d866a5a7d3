//! Fuzzes the CDR decoder of sensor_msgs/Image and CameraInfo and the image-to-frame decoders.
#![no_main]
use libfuzzer_sys::fuzz_target;
use sensors::log::image_codec::{decode_color, decode_depth, decode_thermal, decode_uv};
use sensors::log::ros_msgs::{CameraInfoMsg, ImageMsg};

fuzz_target!(|data: &[u8]| {
    if let Ok(msg) = ImageMsg::decode(data) {
        let _ = decode_color(&msg, "fuzz");
        let _ = decode_depth(&msg, "fuzz");
        let _ = decode_thermal(&msg, "fuzz", 0.01);
        let _ = decode_uv(&msg, "fuzz");
    }
    if let Ok(info) = CameraInfoMsg::decode(data) {
        let _ = info.to_camera();
    }
});
