//! The `.smap` file: bit-for-bit round trip, corruption and truncation refused with a clear
//! message, and an interrupted save leaves the previous map intact.

mod common;

use std::io::Write;

use common::{render, ring_poses, Scene};
use maps::file;
use maps::{Integrator, MapConfig, MapError, VoxelMap};
use sensors::Stamp;

fn small_map(frames: usize) -> VoxelMap {
    let scene = Scene::floor();
    let mut map = VoxelMap::new(MapConfig::default()).unwrap();
    map.meta_mut().source_hash = Some("0123abcd".into());
    map.meta_mut().config_toml = Some("[map]\nvoxel_size_m = 0.01\n".into());
    map.meta_mut().rig = Some(serde_json::json!({"rgb": {"fx": 525.0}}));
    let mut integ = Integrator::new();
    for (k, p) in ring_poses(frames, 0.8).iter().enumerate() {
        let cloud = render(&scene, p, 160, 120, 130.0, Stamp::from_secs(k as f64 * 0.25), true);
        integ.integrate(&mut map, &cloud, p).unwrap();
    }
    map
}

#[test]
fn a_map_round_trips_through_the_file_bit_for_bit() {
    let map = small_map(4);
    assert!(map.len() > 1000);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("room.smap");
    file::save(&map, &path).unwrap();
    let back = file::load(&path).unwrap();
    assert_eq!(back, map);
    assert_eq!(file::encode(&back), std::fs::read(&path).unwrap());
    assert_eq!(back.meta().frames_integrated, 4);
    assert_eq!(back.meta().source_hash.as_deref(), Some("0123abcd"));
}

#[test]
fn every_single_flipped_byte_is_detected() {
    let map = small_map(2);
    let bytes = file::encode(&map);
    let p = std::path::Path::new("flip.smap");
    // Every byte of the preamble and header, and a stride through the blocks.
    let positions: Vec<usize> = (0..200).chain((200..bytes.len()).step_by(97)).chain([bytes.len() - 1]).collect();
    for i in positions {
        let mut b = bytes.clone();
        b[i] ^= 0x10;
        let e = file::decode(&b, p).expect_err("corruption accepted");
        let msg = e.to_string();
        assert!(msg.contains("flip.smap"), "{msg}");
        assert!(
            matches!(
                e,
                MapError::Checksum { .. } | MapError::BadMagic { .. } | MapError::UnsupportedVersion { .. } | MapError::Truncated { .. }
            ),
            "byte {i}: {e}"
        );
    }
}

#[test]
fn a_truncated_file_is_refused_with_its_lengths() {
    let map = small_map(2);
    let bytes = file::encode(&map);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("cut.smap");
    for cut in [0, 5, 12, 19, 20, 100, bytes.len() / 2, bytes.len() - 1] {
        std::fs::write(&path, &bytes[..cut]).unwrap();
        let e = file::load(&path).expect_err("truncated file accepted");
        let msg = e.to_string();
        assert!(msg.contains("cut.smap"), "{msg}");
        if cut >= 20 {
            assert!(matches!(e, MapError::Truncated { actual, .. } if actual == cut as u64), "{msg}");
            assert!(msg.contains("truncated"), "{msg}");
        }
    }
}

#[test]
fn a_wrong_version_or_foreign_file_is_refused() {
    let mut bytes = file::encode(&small_map(1));
    bytes[8] = 9;
    let e = file::decode(&bytes, std::path::Path::new("v.smap")).unwrap_err();
    assert!(matches!(e, MapError::UnsupportedVersion { found: 9, supported: 1, .. }), "{e}");
    let e = file::decode(b"PK\x03\x04 this is a zip", std::path::Path::new("z.smap")).unwrap_err();
    assert!(e.to_string().contains("not a spectramap map"), "{e}");
}

/// `bytes` (an encoded map) with its header JSON replaced by `edit(header)`, lengths and
/// checksum fixed up: what an older build that wrote a different header would have saved.
fn with_header(bytes: &[u8], edit: impl Fn(&mut serde_json::Value)) -> Vec<u8> {
    let len = u32::from_le_bytes(bytes[20..24].try_into().unwrap()) as usize;
    let mut header: serde_json::Value = serde_json::from_slice(&bytes[24..24 + len]).unwrap();
    edit(&mut header);
    let header = serde_json::to_vec(&header).unwrap();
    let rest = &bytes[24 + len..bytes.len() - 4];
    let mut out = bytes[..12].to_vec();
    out.extend_from_slice(&((4 + header.len() + rest.len()) as u64).to_le_bytes());
    out.extend_from_slice(&(header.len() as u32).to_le_bytes());
    out.extend_from_slice(&header);
    out.extend_from_slice(rest);
    let crc = crc32fast::hash(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    out
}

#[test]
fn a_map_saved_before_the_incidence_limits_loads_with_every_view_counted() {
    let map = small_map(2);
    let bytes = file::encode(&map);
    // The rewrite itself (keys re-ordered by serde_json) keeps the map.
    assert_eq!(file::decode(&with_header(&bytes, |_| {}), std::path::Path::new("same.smap")).unwrap(), map);
    let old = with_header(&bytes, |h| {
        let cfg = h["config"].as_object_mut().unwrap();
        cfg.remove("max_uv_incidence_deg").unwrap();
        cfg.remove("max_thermal_incidence_deg").unwrap();
    });
    let back = file::decode(&old, std::path::Path::new("old.smap")).unwrap();
    let cfg = &back.meta().config;
    assert_eq!((cfg.max_uv_incidence_deg, cfg.max_thermal_incidence_deg), (90.0, 90.0));
    assert_eq!(back.len(), map.len());
    assert!(back.voxels().zip(map.voxels()).all(|(a, b)| a == b));
    // A header whose limit is out of range is refused, naming the field.
    let bad = with_header(&bytes, |h| h["config"]["max_uv_incidence_deg"] = serde_json::json!(120.0));
    let e = file::decode(&bad, std::path::Path::new("bad.smap")).unwrap_err();
    assert!(e.to_string().contains("map.max_uv_incidence_deg") && e.to_string().contains("bad.smap"), "{e}");
}

#[test]
fn a_huge_block_count_does_not_allocate() {
    // A file whose checksum is valid but whose block count is absurd is refused, not allocated.
    let map = VoxelMap::new(MapConfig::default()).unwrap();
    let mut b = file::encode(&map);
    let n = b.len();
    let at = n - 4 - 8;
    b[at..n - 4].copy_from_slice(&u64::MAX.to_le_bytes());
    let crc = crc32fast::hash(&b[..n - 4]);
    b[n - 4..].copy_from_slice(&crc.to_le_bytes());
    let e = file::decode(&b, std::path::Path::new("big.smap")).unwrap_err();
    assert!(matches!(e, MapError::Malformed { .. }), "{e}");
}

/// A writer that fails after `limit` bytes, like a full disk or a killed process.
struct FailAfter<'a> {
    inner: &'a mut dyn Write,
    left: usize,
}

impl Write for FailAfter<'_> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        if self.left == 0 {
            return Err(std::io::Error::new(std::io::ErrorKind::StorageFull, "disk full (simulated)"));
        }
        let n = buf.len().min(self.left);
        self.left -= n;
        self.inner.write(&buf[..n])
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

#[test]
fn an_interrupted_save_leaves_the_previous_map_intact() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("room.smap");
    let old = small_map(1);
    file::save(&old, &path).unwrap();
    let before = std::fs::read(&path).unwrap();
    let new = small_map(3);
    let total = file::encode(&new).len();
    for limit in [0, 1, 20, 1000, total / 2, total - 1] {
        let r = file::save_via(&new, &path, |w| Box::new(FailAfter { inner: w, left: limit }));
        let e = r.expect_err("the failing writer must fail the save");
        assert!(e.to_string().contains("room.smap"), "{e}");
        assert_eq!(std::fs::read(&path).unwrap(), before, "previous map changed after failing at {limit}");
        assert_eq!(file::load(&path).unwrap(), old);
    }
    // No temporary files left behind.
    let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(names.len(), 1, "{names:?}");
    file::save(&new, &path).unwrap();
    assert_eq!(file::load(&path).unwrap(), new);
}

#[test]
fn memory_per_occupied_voxel_is_at_most_64_bytes() {
    let map = small_map(6);
    let per = map.memory_bytes() as f64 / map.len() as f64;
    assert!(per <= 64.0, "{per:.1} bytes per voxel over {} voxels in {} blocks", map.len(), map.block_count());
}

#[test]
fn a_map_larger_than_one_streamed_piece_round_trips_bit_for_bit() {
    // 1 M voxels: a 57 MB file, streamed in ~14 pieces of 4 MiB.
    let map = common::million_voxel_map();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("big.smap");
    file::save(&map, &path).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(bytes.len(), file::encoded_len(&map));
    assert!(bytes == file::encode(&map), "streamed save and in-memory encoding differ");
    assert!(file::load(&path).unwrap() == map, "loaded map differs");
}
