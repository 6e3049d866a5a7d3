//! Bags: write -> read equality, the real TUM bag written by the ROS 2 Python tooling, merging of
//! overlapping chunks, and damage (cut-off bag, flipped bytes, garbage record length).

use std::path::{Path, PathBuf};

use sensors::frames::{ColorFrame, DepthFrame, Image, SensorMessage, ThermalFrame, UvFrame};
use sensors::log::ros_msgs::{CameraInfoMsg, ImageMsg};
use sensors::log::topics::InfoOf;
use sensors::log::{BagSource, BagWriter, RawBagReader, Topics};
use sensors::{FrameSource, PinholeCamera, Spectrum, Stamp};

const TUM_BAG: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/data/tum_fr3_cabinet_mcap/tum_fr3_cabinet_keyframes.mcap");

fn tum_topics() -> Topics {
    Topics {
        color: "/camera/rgb/image_color".into(),
        depth: "/camera/depth_registered/image_raw".into(),
        color_info: "/camera/rgb/camera_info".into(),
        ..Topics::default()
    }
}

/// Deterministic frames: `n` RGB-D frames at 30 Hz, thermal at ~8.7 Hz, UV at 30 Hz.
fn frames(n: usize) -> Vec<SensorMessage> {
    let (w, h) = (40u32, 30u32);
    let t0 = 1_700_000_000_000_000_000i64;
    let mut out = Vec::new();
    for i in 0..n {
        let t = Stamp(t0 + i as i64 * 33_333_333);
        let px = |k: usize| ((k * 7 + i * 13) % 251) as u8;
        let color = Image::from_vec(w, h, (0..(w * h) as usize).map(|k| [px(k), px(k + 1), px(k + 2)]).collect()).expect("size");
        let depth = Image::from_vec(
            w,
            h,
            (0..(w * h) as usize).map(|k| if k % 17 == 0 { 0.0 } else { 0.5 + ((k + i) % 300) as f32 * 0.001 }).collect(),
        )
        .expect("size");
        out.push(SensorMessage::Color(ColorFrame { stamp: t, image: color }));
        out.push(SensorMessage::Depth(DepthFrame { stamp: t, image: depth }));
        out.push(SensorMessage::Uv(UvFrame {
            stamp: Stamp(t.0 + 1_000_000),
            intensity: Image::from_vec(w, h, (0..(w * h) as usize).map(|k| ((k + i) % 4000) as f32).collect()).expect("size"),
        }));
        if i % 3 == 0 {
            let k =
                Image::from_vec(w / 4, h / 4, (0..((w / 4) * (h / 4)) as usize).map(|k| 290.0 + ((k + i) % 50) as f32 * 0.25).collect())
                    .expect("size");
            out.push(SensorMessage::Thermal(ThermalFrame { stamp: Stamp(t.0 + 5_000_000), kelvin: k }));
        }
    }
    out
}

fn write_bag(dir: &Path, msgs: &[SensorMessage], chunk: u64) -> PathBuf {
    let path = dir.join("walk.mcap");
    let mut w = BagWriter::create_with_chunk_size(&path, &Topics::default(), 0.01, chunk).expect("create");
    let cam = PinholeCamera::ideal(10, 7, 9.0, 9.0, 5.0, 3.5).with_distortion([-0.2, 0.05, 0.0, 0.0, 0.0]);
    w.write_camera_info(Spectrum::Thermal, &cam, msgs[0].stamp()).expect("info");
    for m in msgs {
        w.write(m).expect("write");
    }
    w.finish().expect("finish");
    path
}

fn read_all(path: &Path) -> (Vec<SensorMessage>, BagSource) {
    let mut src = BagSource::open(path, &Topics::default(), 0.01).expect("open");
    let mut out = Vec::new();
    while let Some(m) = src.next_message() {
        out.push(m.expect("decodes"));
    }
    (out, src)
}

/// What a message should read back as (16UC1 depth keeps millimetres, thermal keeps 0.01 K).
fn quantised(m: &SensorMessage) -> SensorMessage {
    match m {
        SensorMessage::Depth(d) => {
            let mut d = d.clone();
            d.image.data.iter_mut().for_each(|z| *z = (*z * 1000.0).round() / 1000.0);
            SensorMessage::Depth(d)
        }
        SensorMessage::Thermal(t) => {
            let mut t = t.clone();
            t.kelvin.data.iter_mut().for_each(|k| *k = (((*k as f64 / 0.01).round()) * 0.01) as f32);
            SensorMessage::Thermal(t)
        }
        other => other.clone(),
    }
}

fn sorted(msgs: &[SensorMessage]) -> Vec<SensorMessage> {
    let mut v: Vec<SensorMessage> = msgs.iter().map(quantised).collect();
    v.sort_by_key(|m| m.stamp());
    v
}

#[test]
fn write_then_read_gives_the_same_frames() {
    let dir = tempfile::tempdir().expect("tempdir");
    let msgs = frames(30);
    let path = write_bag(dir.path(), &msgs, 32 * 1024);
    let (got, src) = read_all(&path);
    assert!(src.raw().is_indexed());
    assert!(!src.is_partial(), "{:?}", src.damage());
    assert_eq!(got, sorted(&msgs));
    // The summary's statistics say how many RGB-D frames there are (for the build's ETA).
    assert_eq!(src.expected_frames(), Some(30));
    assert_eq!(src.raw().message_count("/thermal/image_raw"), Some(10));
    let info = src.camera_info(InfoOf::Thermal).expect("thermal camera info");
    assert_eq!(info.header.frame_id, "thermal_optical_frame");
    assert_eq!(info.to_camera().expect("camera").distortion[0], -0.2);
}

#[test]
fn overlapping_chunks_are_merged_in_time_order() {
    let dir = tempfile::tempdir().expect("tempdir");
    let msgs = frames(24);
    // One stream after the other: chunks overlap in time.
    let mut by_stream: Vec<SensorMessage> = msgs.iter().filter(|m| matches!(m, SensorMessage::Color(_))).cloned().collect();
    by_stream.extend(msgs.iter().filter(|m| !matches!(m, SensorMessage::Color(_))).cloned());
    let path = write_bag(dir.path(), &by_stream, 16 * 1024);
    let (got, src) = read_all(&path);
    assert!(!src.is_partial());
    let stamps: Vec<Stamp> = got.iter().map(|m| m.stamp()).collect();
    assert!(stamps.windows(2).all(|w| w[0] <= w[1]), "not in time order");
    assert_eq!(got.len(), msgs.len());
}

#[test]
fn cut_off_bag_yields_what_precedes_the_cut() {
    let dir = tempfile::tempdir().expect("tempdir");
    let msgs = frames(30);
    let path = write_bag(dir.path(), &msgs, 32 * 1024);
    let bytes = std::fs::read(&path).expect("read");
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 6 / 10]).expect("write");
    let (got, src) = read_all(&cut);
    assert!(src.is_partial());
    assert!(!src.raw().is_indexed());
    assert!(src.damage().iter().any(|d| d.what.contains("cut off")), "{:?}", src.damage());
    let want = sorted(&msgs);
    assert!(got.len() > want.len() / 3 && got.len() < want.len(), "{} of {}", got.len(), want.len());
    assert_eq!(got[..], want[..got.len()], "what is read is exactly the start of the walk");
}

fn chunk_offsets(bytes: &[u8]) -> Vec<u64> {
    let summary = mcap::Summary::read(bytes).expect("summary").expect("has summary");
    let mut v: Vec<u64> = summary.chunk_indexes.iter().map(|c| c.chunk_start_offset).collect();
    v.sort();
    v
}

#[test]
fn corrupted_chunk_costs_only_that_chunk() {
    let dir = tempfile::tempdir().expect("tempdir");
    let msgs = frames(30);
    let path = write_bag(dir.path(), &msgs, 32 * 1024);
    let mut bytes = std::fs::read(&path).expect("read");
    let offsets = chunk_offsets(&bytes);
    assert!(offsets.len() >= 4, "{} chunks", offsets.len());
    let bad = offsets[1] as usize;
    for b in &mut bytes[bad + 200..bad + 216] {
        *b ^= 0x5a;
    }
    let broken = dir.path().join("flipped.mcap");
    std::fs::write(&broken, &bytes).expect("write");
    let (got, src) = read_all(&broken);
    assert!(src.is_partial());
    assert_eq!(src.damage().len(), 1, "{:?}", src.damage());
    assert_eq!(src.damage()[0].offset, offsets[1]);
    let want = sorted(&msgs);
    assert!(got.len() < want.len() && got.len() > want.len() / 2);
    assert!(got.iter().all(|m| want.contains(m)));
    assert_eq!(got.last(), want.last(), "messages after the damage are read");
}

#[test]
fn garbage_record_length_without_summary_resynchronises() {
    let dir = tempfile::tempdir().expect("tempdir");
    let msgs = frames(30);
    let path = write_bag(dir.path(), &msgs, 32 * 1024);
    let mut bytes = std::fs::read(&path).expect("read");
    let offsets = chunk_offsets(&bytes);
    let bad = offsets[2] as usize;
    bytes[bad + 1..bad + 9].copy_from_slice(&0x00ff_ffff_ffffu64.to_le_bytes());
    let n = bytes.len();
    bytes[n - 1] ^= 0xff; // spoil the closing magic: no summary, linear scan
    let broken = dir.path().join("garbage.mcap");
    std::fs::write(&broken, &bytes).expect("write");
    let (got, src) = read_all(&broken);
    assert!(!src.raw().is_indexed());
    assert!(src.is_partial());
    assert!(src.damage().iter().any(|d| d.offset == offsets[2]), "{:?}", src.damage());
    let want = sorted(&msgs);
    assert!(got.len() < want.len() && got.len() > want.len() / 2, "{} of {}", got.len(), want.len());
    assert_eq!(got.last(), want.last(), "messages after the damage are read");
}

#[test]
fn random_damage_never_panics() {
    let dir = tempfile::tempdir().expect("tempdir");
    let msgs = frames(9);
    let path = write_bag(dir.path(), &msgs, 8 * 1024);
    let clean = std::fs::read(&path).expect("read");
    let mut x = 0x9e37_79b9_7f4a_7c15u64;
    for round in 0..40 {
        let mut bytes = clean.clone();
        for _ in 0..(1 + round % 5) {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let i = (x % bytes.len() as u64) as usize;
            bytes[i] = (x >> 32) as u8;
        }
        if round % 4 == 3 {
            bytes.truncate((x % bytes.len() as u64) as usize);
        }
        let p = dir.path().join(format!("r{round}.mcap"));
        std::fs::write(&p, &bytes).expect("write");
        if let Ok(mut src) = BagSource::open(&p, &Topics::default(), 0.01) {
            while src.next_message().is_some() {}
        }
    }
}

#[test]
fn reads_the_tum_bag_written_by_the_ros2_python_tooling() {
    let path = Path::new(TUM_BAG);
    if !path.exists() {
        println!("skipping: {TUM_BAG} is absent");
        return;
    }
    let mut src = BagSource::open(path, &tum_topics(), 0.01).expect("open");
    let (mut colors, mut depths) = (0, 0);
    let mut first_depth = None;
    while let Some(m) = src.next_message() {
        match m.expect("decodes") {
            SensorMessage::Color(c) => {
                assert_eq!((c.image.width, c.image.height), (640, 480));
                colors += 1;
            }
            SensorMessage::Depth(d) => {
                depths += 1;
                first_depth.get_or_insert(d);
            }
            other => panic!("unexpected {other:?}"),
        }
    }
    assert_eq!((colors, depths), (58, 58));
    assert!(!src.is_partial(), "{:?}", src.damage());
    let d = first_depth.expect("depth");
    assert!((d.stamp.secs() - 1_341_841_278.842_7).abs() < 1e-3, "first stamp {}", d.stamp);
    let mut valid: Vec<f32> = d.image.data.iter().copied().filter(|&z| z > 0.0).collect();
    valid.sort_by(f32::total_cmp);
    let median = valid[valid.len() / 2];
    assert!((1.0..1.8).contains(&median), "median depth {median} m");
    let info = src.camera_info(InfoOf::Color).expect("camera info");
    let cam = info.to_camera().expect("pinhole");
    assert_eq!((cam.fx, cam.fy, cam.cx, cam.cy), (535.4, 539.2, 320.1, 247.6));
}

#[test]
fn our_cdr_is_byte_identical_to_the_python_tooling() {
    let path = Path::new(TUM_BAG);
    if !path.exists() {
        println!("skipping: {TUM_BAG} is absent");
        return;
    }
    let mut raw = RawBagReader::open(path).expect("open");
    let (mut images, mut infos) = (0, 0);
    while let Some(m) = raw.next_message() {
        match m.channel.schema_name.as_str() {
            "sensor_msgs/msg/Image" => {
                let msg = ImageMsg::decode(&m.data).expect("image");
                assert_eq!(msg.encode(), m.data, "{} re-encodes differently", m.channel.topic);
                images += 1;
            }
            "sensor_msgs/msg/CameraInfo" => {
                let msg = CameraInfoMsg::decode(&m.data).expect("info");
                assert_eq!(msg.encode(), m.data, "{} re-encodes differently", m.channel.topic);
                infos += 1;
            }
            _ => {}
        }
    }
    assert_eq!((images, infos), (116, 58));
}

/// Writes the frames with the mcap crate directly, with the given chunk compression.
fn write_with_compression(path: &Path, msgs: &[SensorMessage], compression: Option<mcap::Compression>, chunked: bool) {
    use sensors::log::image_codec::{encode_color, encode_depth, encode_thermal, encode_uv};
    use sensors::log::ros_msgs::image_schema;
    let file = std::io::BufWriter::new(std::fs::File::create(path).expect("create"));
    let mut w = mcap::WriteOptions::new()
        .profile("ros2")
        .compression(compression)
        .chunk_size(Some(20_000))
        .use_chunks(chunked)
        .create(file)
        .expect("writer");
    let schema = w.add_schema("sensor_msgs/msg/Image", "ros2msg", image_schema().as_bytes()).expect("schema");
    let t = Topics::default();
    let mut ids = std::collections::HashMap::new();
    for (i, m) in msgs.iter().enumerate() {
        let (topic, img) = match m {
            SensorMessage::Color(f) => (&t.color, encode_color(f, "rgb_optical_frame")),
            SensorMessage::Depth(f) => (&t.depth, encode_depth(f, "rgb_optical_frame")),
            SensorMessage::Thermal(f) => (&t.thermal, encode_thermal(f, "thermal_optical_frame", 0.01)),
            SensorMessage::Uv(f) => (&t.uv, encode_uv(f, "uv_optical_frame")),
        };
        let id = *ids.entry(topic.clone()).or_insert_with(|| w.add_channel(schema, topic, "cdr", &Default::default()).expect("channel"));
        let time = m.stamp().0 as u64;
        let header = mcap::records::MessageHeader { channel_id: id, sequence: i as u32, log_time: time, publish_time: time };
        w.write_to_known_channel(&header, &img.encode()).expect("write");
    }
    w.finish().expect("finish");
}

#[test]
fn lz4_uncompressed_and_unchunked_bags_read() {
    let dir = tempfile::tempdir().expect("tempdir");
    let msgs = frames(12);
    for (name, c, chunked) in [
        ("lz4", Some(mcap::Compression::Lz4), true),
        ("none", None, true),
        ("zstd", Some(mcap::Compression::Zstd), true),
        ("unchunked", None, false),
    ] {
        let path = dir.path().join(format!("{name}.mcap"));
        write_with_compression(&path, &msgs, c, chunked);
        let (got, src) = read_all(&path);
        assert!(!src.is_partial(), "{name}: {:?}", src.damage());
        assert_eq!(got, sorted(&msgs), "{name}");
        // The same without the summary: the linear scan.
        let bytes = std::fs::read(&path).expect("read");
        let cut = dir.path().join(format!("{name}-cut.mcap"));
        std::fs::write(&cut, &bytes[..bytes.len() - 1]).expect("write");
        let (got, src) = read_all(&cut);
        assert!(!src.raw().is_indexed());
        assert_eq!(got, sorted(&msgs), "{name} linear");
    }
}

#[test]
fn images_disagreeing_with_their_camera_info_are_errors_and_the_stream_goes_on() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("sizes.mcap");
    let mut w = BagWriter::create(&path, &Topics::default(), 0.01).expect("create");
    let t = 1_700_000_000_000_000_000i64;
    w.write_camera_info(Spectrum::Thermal, &PinholeCamera::ideal(160, 120, 150.0, 150.0, 80.0, 60.0), Stamp(t)).expect("info");
    for (i, (wd, ht)) in [(160u32, 120u32), (80, 60), (160, 120)].into_iter().enumerate() {
        let f = ThermalFrame { stamp: Stamp(t + 1 + i as i64), kelvin: Image::filled(wd, ht, 300.0) };
        w.write(&SensorMessage::Thermal(f)).expect("write");
    }
    w.finish().expect("finish");
    let mut src = BagSource::open(&path, &Topics::default(), 0.01).expect("open");
    let results: Vec<_> = std::iter::from_fn(|| src.next_message()).collect();
    assert_eq!(results.len(), 3);
    assert!(results[0].is_ok() && results[2].is_ok());
    let e = results[1].as_ref().expect_err("80x60 against 160x120").to_string();
    assert!(e.contains("/thermal/image_raw @ 1700000000.000000") && e.contains("80x60") && e.contains("160x120"), "{e}");
}

#[test]
fn garbage_uncompressed_size_is_damage_not_a_huge_allocation() {
    let dir = tempfile::tempdir().expect("tempdir");
    let msgs = frames(30);
    let path = write_bag(dir.path(), &msgs, 32 * 1024);
    let mut bytes = std::fs::read(&path).expect("read");
    let offsets = chunk_offsets(&bytes);
    // Chunk body: start u64, end u64, uncompressed_size u64 (after the 9-byte record prefix).
    let at = offsets[1] as usize + 9 + 16;
    bytes[at..at + 8].copy_from_slice(&((1u64 << 30) - 1).to_le_bytes());
    let broken = dir.path().join("size.mcap");
    std::fs::write(&broken, &bytes).expect("write");
    let (got, src) = read_all(&broken);
    assert_eq!(src.damage().len(), 1, "{:?}", src.damage());
    assert_eq!(src.damage()[0].offset, offsets[1]);
    assert!(src.damage()[0].what.contains("header says 1073741823"), "{}", src.damage()[0]);
    assert_eq!(got.last(), sorted(&msgs).last());
}
