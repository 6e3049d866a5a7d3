//! Fuzzes the `.smap` map loader on arbitrary bytes.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = maps::file::decode(data, std::path::Path::new("fuzz.smap"));
});
