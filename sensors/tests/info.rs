//! `sensors::log::info`: what `spectramap info` reports, on the real TUM bag, on a bag we write
//! and on a dataset folder.

use std::path::Path;

use sensors::dataset::DatasetWriter;
use sensors::frames::{ColorFrame, DepthFrame, Image, SensorMessage, ThermalFrame};
use sensors::log::info::describe;
use sensors::log::{BagWriter, Topics};
use sensors::sync::SyncConfig;
use sensors::{PinholeCamera, Spectrum, Stamp};

const TUM_BAG: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/data/tum_fr3_cabinet_mcap/tum_fr3_cabinet_keyframes.mcap");

#[test]
fn info_on_the_tum_bag_reports_58_frames_per_image_topic() {
    let path = Path::new(TUM_BAG);
    if !path.exists() {
        println!("skipping: {TUM_BAG} is absent");
        return;
    }
    let topics = Topics {
        color: "/camera/rgb/image_color".into(),
        depth: "/camera/depth_registered/image_raw".into(),
        color_info: "/camera/rgb/camera_info".into(),
        ..Topics::default()
    };
    let info = describe(path, &topics, &SyncConfig::default()).expect("describe");
    let c = &info.topics["/camera/rgb/image_color"];
    assert_eq!((c.count, c.encoding.as_deref(), c.width, c.height), (58, Some("rgb8"), Some(640), Some(480)));
    let d = &info.topics["/camera/depth_registered/image_raw"];
    assert_eq!((d.count, d.encoding.as_deref()), (58, Some("16UC1")));
    assert!((c.span_s - (1_341_841_317.250_6 - 1_341_841_278.842_7)).abs() < 0.01, "span {}", c.span_s);
    assert!((c.rate_hz - 57.0 / c.span_s).abs() < 1e-9);
    assert_eq!(info.topics["/tf"].count, 58);
    assert!(info.camera_info["color"].present);
    assert_eq!(info.camera_info["color"].intrinsics, Some([640.0, 480.0, 535.4, 539.2, 320.1, 247.6]));
    assert_eq!(info.sync.stats.rgbd_frames, 58);
    assert_eq!(info.sync.stats.with_thermal, 0);
    assert!(info.missing.iter().any(|m| m.contains("no thermal topic") && m.contains("no temperature")), "{:?}", info.missing);
    assert!(!info.partial);
    let json = serde_json::to_value(&info).expect("json");
    assert_eq!(json["topics"]["/camera/rgb/image_color"]["count"], 58);
    assert_eq!(json["topics"]["/camera/rgb/image_color"]["encoding"], "rgb8");
    assert!(json["sync"]["rgbd_frames"].is_number());

    // Checked against rigs: the TUM intrinsics agree, a 320x240 rig with another focal length does not.
    let mut checked = info.clone();
    checked.check_rig(&sensors::Rig::rgbd_only(PinholeCamera::ideal(640, 480, 535.4, 539.2, 320.1, 247.6)), &topics);
    assert_eq!(checked.rig_check, Some(vec![]));
    checked.check_rig(&sensors::Rig::rgbd_only(PinholeCamera::ideal(320, 240, 270.0, 270.0, 160.0, 120.0)), &topics);
    let v = checked.rig_check.expect("checked");
    assert!(v.iter().any(|m| m.contains("/camera/rgb/image_color images are 640x480 but the rig's rgb camera is 320x240")), "{v:?}");
    assert!(v.iter().any(|m| m.contains("/camera/rgb/camera_info says fx 535.4")), "{v:?}");

    // Under the default topic names nothing is used, and info says which topics to remap.
    let plain = describe(path, &Topics::default(), &SyncConfig::default()).expect("describe");
    assert!(plain.missing.iter().any(|m| m.contains("/camera/rgb/image_color") && m.contains("remap")), "{:?}", plain.missing);
}

fn walk(n: usize) -> Vec<SensorMessage> {
    let t0 = 1_700_000_000_000_000_000i64;
    let mut v = Vec::new();
    for i in 0..n as i64 {
        let t = Stamp(t0 + i * 33_333_333);
        v.push(SensorMessage::Color(ColorFrame { stamp: t, image: Image::filled(8, 6, [9, 9, 9]) }));
        v.push(SensorMessage::Depth(DepthFrame { stamp: Stamp(t.0 + 1_000_000), image: Image::filled(8, 6, 1.5) }));
    }
    // Lepton at 8.7 Hz
    let mut k = 0i64;
    while k * 114_942_529 < n as i64 * 33_333_333 {
        v.push(SensorMessage::Thermal(ThermalFrame { stamp: Stamp(t0 + k * 114_942_529), kelvin: Image::filled(4, 3, 301.0) }));
        k += 1;
    }
    v.sort_by_key(|m| m.stamp());
    v
}

#[test]
fn info_on_a_written_bag_and_dataset_folder() {
    let dir = tempfile::tempdir().expect("tempdir");
    let bag = dir.path().join("walk.mcap");
    let mut w = BagWriter::create(&bag, &Topics::default(), 0.01).expect("create");
    let cam = PinholeCamera::ideal(4, 3, 4.0, 4.0, 2.0, 1.5);
    w.write_camera_info(Spectrum::Thermal, &cam, Stamp(1_700_000_000_000_000_000)).expect("info");
    let msgs = walk(60);
    for m in &msgs {
        w.write(m).expect("write");
    }
    w.finish().expect("finish");
    let info = describe(&bag, &Topics::default(), &SyncConfig::default()).expect("describe");
    assert_eq!(info.topics["/thermal/image_raw"].encoding.as_deref(), Some("mono16"));
    assert!((info.topics["/thermal/image_raw"].rate_hz - 8.7).abs() < 0.01);
    assert!((info.topics["/camera/color/image_raw"].rate_hz - 30.0).abs() < 0.01);
    let s = &info.sync.stats;
    assert_eq!((s.rgbd_frames, s.with_thermal, s.with_uv), (60, 60, 0));
    assert!(s.thermal_skew.max_s <= 0.0575 && s.thermal_skew.median_s > 0.01);
    assert!(info.camera_info["thermal"].present && !info.camera_info["color"].present);
    assert!(info.missing.iter().any(|m| m.contains("no UV topic")));
    assert!(info.missing.iter().any(|m| m.contains("/camera/color/camera_info")));

    let folder = dir.path().join("walk");
    let mut d = DatasetWriter::create(&folder, 0.01).expect("create");
    for m in &msgs {
        d.write(m).expect("write");
    }
    d.finish().expect("finish");
    let info = describe(&folder, &Topics::default(), &SyncConfig::default()).expect("describe");
    assert_eq!(info.kind, "dataset");
    assert_eq!(info.topics["rgb"].count, 60);
    assert_eq!((info.topics["depth"].width, info.topics["depth"].height), (Some(8), Some(6)));
    assert_eq!(info.sync.stats.with_thermal, 60);
    assert!(info.missing.iter().any(|m| m.contains("no UV topic (uv)")), "{:?}", info.missing);
}
