//! Fuzzes the rig JSON parser and validator (and the OpenCV YAML camera parser).
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = sensors::Rig::from_json_str(text, "fuzz.json");
        let _ = sensors::Rig::camera_from_opencv_yaml(text, "fuzz.yaml");
    }
});
