//! The `.smap` file: a versioned, checksummed binary image of a [`VoxelMap`].
//!
//! Layout (all integers little-endian):
//!
//! | bytes | field |
//! |---|---|
//! | 8 | magic `SMAP\0\r\n\x1a` |
//! | 4 | format version (u32, currently 1) |
//! | 8 | body length in bytes (u64) |
//! | body | header length (u32), header (UTF-8 JSON of [`MapMeta`]: voxel size, up, start stamp, frames integrated, rig, source hash, config TOML, creation time), block count (u64), then per block: index (3 x i32), occupancy mask (8 x u64), one 56-byte record per set bit ([`Voxel::encode`]) |
//! | 4 | CRC-32 of everything before it |
//!
//! Writes are atomic (temporary file, fsync, rename): an interrupted save leaves the previous
//! map intact. Loading checks magic, version, length and checksum, in that order, before it
//! trusts any field; every allocation is bounded by the file's size.

use std::io::Write;
use std::path::Path;

use crate::block::Block;
use crate::error::{MapError, Result};
use crate::map::{MapMeta, VoxelMap};
use crate::voxel::{Voxel, VOXEL_BYTES};

/// The first 8 bytes of every `.smap` file.
pub const MAGIC: [u8; 8] = *b"SMAP\0\r\n\x1a";
/// The format version this build writes and reads.
pub const FORMAT_VERSION: u32 = 1;
const PREAMBLE: usize = 8 + 4 + 8;
const BLOCK_FIXED: usize = 12 + 64;

/// Encodes the map into its `.smap` bytes.
pub fn encode(map: &VoxelMap) -> Vec<u8> {
    let header = serde_json::to_vec(&map.meta).unwrap_or_else(|_| b"{}".to_vec());
    let body_len = 4 + header.len() + 8 + map.blocks.len() * BLOCK_FIXED + map.len() * VOXEL_BYTES;
    let mut out = Vec::with_capacity(PREAMBLE + body_len + 4);
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&(body_len as u64).to_le_bytes());
    out.extend_from_slice(&(header.len() as u32).to_le_bytes());
    out.extend_from_slice(&header);
    out.extend_from_slice(&(map.blocks.len() as u64).to_le_bytes());
    for (key, block) in map.keys.iter().zip(&map.blocks) {
        for c in key {
            out.extend_from_slice(&c.to_le_bytes());
        }
        for w in block.mask {
            out.extend_from_slice(&w.to_le_bytes());
        }
        for v in &block.voxels {
            v.encode(&mut out);
        }
    }
    let crc = crc32fast::hash(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    out
}

/// Saves the map to `path` atomically.
pub fn save(map: &VoxelMap, path: &Path) -> Result<()> {
    save_via(map, path, |w, bytes| w.write_all(bytes))
}

/// Saves the map to `path` atomically, writing the encoded bytes through `write` (which
/// receives the temporary file). Tests use it to simulate a writer failing part-way: whatever
/// happens, `path` keeps its previous content unless the whole new file was written and synced.
pub fn save_via(map: &VoxelMap, path: &Path, write: impl FnOnce(&mut dyn Write, &[u8]) -> std::io::Result<()>) -> Result<()> {
    let bytes = encode(map);
    sensors::fsutil::write_atomic_with(path, |w| write(w, &bytes)).map_err(|e| match e {
        sensors::SensorError::Io { path, cause } => MapError::Io { path, cause },
        other => MapError::io(path, std::io::Error::other(other.to_string())),
    })
}

/// Loads a map from `path`, refusing (with the reason) a file that is not a map, of another
/// version, truncated or corrupted.
pub fn load(path: &Path) -> Result<VoxelMap> {
    let bytes = std::fs::read(path).map_err(|e| MapError::io(path, e))?;
    decode(&bytes, path)
}

/// Decodes `.smap` bytes (`path` is only used in messages).
pub fn decode(bytes: &[u8], path: &Path) -> Result<VoxelMap> {
    let p = || path.to_path_buf();
    if bytes.len() < 8 || bytes[..8] != MAGIC {
        return Err(MapError::BadMagic { path: p(), found: bytes[..bytes.len().min(8)].to_vec(), expected: MAGIC.to_vec() });
    }
    if bytes.len() < PREAMBLE + 4 {
        return Err(MapError::Truncated { path: p(), expected: (PREAMBLE + 4) as u64, actual: bytes.len() as u64 });
    }
    let version = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]);
    if version != FORMAT_VERSION {
        return Err(MapError::UnsupportedVersion { path: p(), found: version, supported: FORMAT_VERSION });
    }
    let mut body_len = [0u8; 8];
    body_len.copy_from_slice(&bytes[12..20]);
    let body_len = u64::from_le_bytes(body_len);
    let expected = body_len.saturating_add((PREAMBLE + 4) as u64);
    if expected != bytes.len() as u64 {
        return Err(MapError::Truncated { path: p(), expected, actual: bytes.len() as u64 });
    }
    let (content, tail) = bytes.split_at(bytes.len() - 4);
    let saved = u32::from_le_bytes([tail[0], tail[1], tail[2], tail[3]]);
    let computed = crc32fast::hash(content);
    if saved != computed {
        return Err(MapError::Checksum { path: p(), saved, computed });
    }
    let mut r = Reader { b: content, at: PREAMBLE, path };
    let header_len = r.u32()? as usize;
    let header = r.take(header_len, "header")?;
    let meta: MapMeta =
        serde_json::from_slice(header).map_err(|e| r.err(PREAMBLE as u64 + 4, format!("header is not valid map metadata JSON: {e}")))?;
    meta.config.validate().map_err(|e| r.err(PREAMBLE as u64 + 4, format!("header config: {e}")))?;
    let block_count = r.u64()?;
    let remaining = (content.len() - r.at) as u64;
    if block_count > remaining / BLOCK_FIXED as u64 {
        return Err(r.err(r.at as u64 - 8, format!("block count {block_count} cannot fit in the {remaining} bytes left")));
    }
    let mut map = VoxelMap::new(meta.config.clone()).map_err(|e| r.err(PREAMBLE as u64 + 4, format!("header config: {e}")))?;
    map.meta = meta;
    map.blocks.reserve_exact(block_count as usize);
    map.keys.reserve_exact(block_count as usize);
    for _ in 0..block_count {
        let at = r.at as u64;
        let key = [r.i32()?, r.i32()?, r.i32()?];
        let mut mask = [0u64; 8];
        for w in mask.iter_mut() {
            *w = r.u64()?;
        }
        let n: u32 = mask.iter().map(|w| w.count_ones()).sum();
        let raw = r.take(n as usize * VOXEL_BYTES, "voxels")?;
        let voxels: Vec<Voxel> = raw
            .chunks_exact(VOXEL_BYTES)
            .map(|c| {
                let mut a = [0u8; VOXEL_BYTES];
                a.copy_from_slice(c);
                Voxel::decode(&a)
            })
            .collect();
        let block = Block::from_parts(mask, voxels).ok_or_else(|| r.err(at, "block voxel count disagrees with its mask".into()))?;
        if map.block(key).is_some() {
            return Err(r.err(at, format!("block {key:?} appears twice")));
        }
        map.insert_block(key, block);
    }
    if r.at != content.len() {
        return Err(r.err(r.at as u64, format!("{} unexpected bytes after the last block", content.len() - r.at)));
    }
    Ok(map)
}

struct Reader<'a> {
    b: &'a [u8],
    at: usize,
    path: &'a Path,
}

impl Reader<'_> {
    fn err(&self, offset: u64, reason: String) -> MapError {
        MapError::Malformed { path: self.path.to_path_buf(), offset, reason }
    }
    fn take(&mut self, n: usize, what: &str) -> Result<&[u8]> {
        if self.b.len() - self.at < n {
            return Err(self.err(self.at as u64, format!("{what}: needs {n} bytes, {} left", self.b.len() - self.at)));
        }
        let s = &self.b[self.at..self.at + n];
        self.at += n;
        Ok(s)
    }
    fn u32(&mut self) -> Result<u32> {
        let s = self.take(4, "u32")?;
        Ok(u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
    }
    fn i32(&mut self) -> Result<i32> {
        Ok(self.u32()? as i32)
    }
    fn u64(&mut self) -> Result<u64> {
        let s = self.take(8, "u64")?;
        let mut a = [0u8; 8];
        a.copy_from_slice(s);
        Ok(u64::from_le_bytes(a))
    }
}
