//! Fuzzes the damage-tolerant MCAP reader and the frame source on arbitrary bag bytes.
#![no_main]
use libfuzzer_sys::fuzz_target;
use sensors::log::{BagSource, Topics};
use sensors::FrameSource;

fuzz_target!(|data: &[u8]| {
    let path = std::env::temp_dir().join(format!("spectramap-fuzz-{}.mcap", std::process::id()));
    if std::fs::write(&path, data).is_err() {
        return;
    }
    if let Ok(mut src) = BagSource::open(&path, &Topics::default(), 0.01) {
        let mut n = 0;
        while let Some(_m) = src.next_message() {
            n += 1;
            if n > 10_000 {
                break;
            }
        }
        let _ = src.is_partial();
    }
});
