//! Reading speed of a ROS 2 MCAP bag: raw messages (chunk decompression + record parsing) and
//! decoded frames (plus CDR + pixel conversion), on 60 RGB-D frame pairs at 640x480 with
//! 8.7 Hz 160x120 thermal, written by our BagWriter (zstd chunks).
//! Run: `cargo bench -p sensors --bench bag_read`.

// criterion_group! generates undocumented items.
#![allow(missing_docs)]

use std::path::Path;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use sensors::frames::{ColorFrame, DepthFrame, Image, SensorMessage, ThermalFrame};
use sensors::log::{BagSource, BagWriter, RawBagReader, Topics};
use sensors::{FrameSource, Stamp};

const PAIRS: i64 = 60;

fn write(path: &Path) {
    let mut w = BagWriter::create(path, &Topics::default(), 0.01).expect("create");
    let t0 = 1_700_000_000_000_000_000i64;
    let mut msgs = Vec::new();
    for i in 0..PAIRS {
        let t = Stamp(t0 + i * 33_333_333);
        // Smooth gradients with a little texture: compresses like a real indoor scene, not like noise.
        let color = (0..640 * 480).map(|k: i64| [((k % 640) / 3 + i) as u8, ((k / 640) / 2) as u8, ((k * 7919) % 17) as u8]).collect();
        let depth = (0..640 * 480).map(|k: i64| 1.0 + (k % 640) as f32 * 0.003 + ((k * 31) % 7) as f32 * 0.001).collect();
        msgs.push(SensorMessage::Color(ColorFrame { stamp: t, image: Image::from_vec(640, 480, color).expect("size") }));
        msgs.push(SensorMessage::Depth(DepthFrame { stamp: t, image: Image::from_vec(640, 480, depth).expect("size") }));
    }
    let mut k = 0;
    while k * 114_942_529 < PAIRS * 33_333_333 {
        let kelvin = (0..160 * 120).map(|p: i64| 293.0 + (p % 160) as f32 * 0.05).collect();
        msgs.push(SensorMessage::Thermal(ThermalFrame {
            stamp: Stamp(t0 + k * 114_942_529),
            kelvin: Image::from_vec(160, 120, kelvin).expect("size"),
        }));
        k += 1;
    }
    msgs.sort_by_key(|m| m.stamp());
    for m in &msgs {
        w.write(m).expect("write");
    }
    w.finish().expect("finish");
}

fn bench(c: &mut Criterion) {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("bench.mcap");
    write(&path);
    let file_bytes = std::fs::metadata(&path).expect("metadata").len();
    let mut raw_bytes = 0u64;
    let mut r = RawBagReader::open(&path).expect("open");
    while let Some(m) = r.next_message() {
        raw_bytes += m.data.len() as u64;
    }
    eprintln!("bag: {file_bytes} bytes on disk, {raw_bytes} bytes of messages, {} RGB-D pairs", PAIRS);

    let mut g = c.benchmark_group("bag_read");
    g.sample_size(10);
    g.throughput(Throughput::Bytes(raw_bytes));
    g.bench_function("raw_messages", |b| {
        b.iter(|| {
            let mut r = RawBagReader::open(&path).expect("open");
            let mut n = 0usize;
            while let Some(m) = r.next_message() {
                n += m.data.len();
            }
            n
        })
    });
    g.bench_function("decoded_frames", |b| {
        b.iter(|| {
            let mut s = BagSource::open(&path, &Topics::default(), 0.01).expect("open");
            let mut n = 0usize;
            while let Some(m) = s.next_message() {
                n += usize::from(m.is_ok());
            }
            n
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
