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
//! trusts any field; every allocation is bounded by the file's size. The header's config may
//! lack fields added since version 1 (the voxel layout did not change): a map saved before the
//! incidence limits (`max_uv_incidence_deg`, `max_thermal_incidence_deg`) existed loads with
//! them at 90 degrees, the setting it was integrated with, not at today's default.

use std::io::Write;
use std::path::Path;

use rayon::prelude::*;

use crate::block::{Block, BlockIndex};
use crate::error::{MapError, Result};
use crate::map::{MapMeta, VoxelMap};
use crate::voxel::{Voxel, VOXEL_BYTES};

/// The first 8 bytes of every `.smap` file.
pub const MAGIC: [u8; 8] = *b"SMAP\0\r\n\x1a";
/// The format version this build writes and reads.
pub const FORMAT_VERSION: u32 = 1;
const PREAMBLE: usize = 8 + 4 + 8;
/// `MapConfig` fields added after format version 1 was fixed (session 7): a header's config
/// without them was integrated with every view counted, so they load as 90 degrees.
const PRE_INCIDENCE_FIELDS: [&str; 2] = ["max_uv_incidence_deg", "max_thermal_incidence_deg"];
const BLOCK_FIXED: usize = 12 + 64;

/// Bytes per CRC task: the checksum is computed over fixed slices in parallel and combined in
/// file order, so it never depends on the thread count.
const CRC_CHUNK: usize = 4 << 20;

/// CRC-32 of `bytes` (the same value as `crc32fast::hash`), over fixed slices in parallel.
fn crc32(bytes: &[u8]) -> u32 {
    let parts: Vec<crc32fast::Hasher> = bytes
        .par_chunks(CRC_CHUNK)
        .map(|c| {
            let mut h = crc32fast::Hasher::new();
            h.update(c);
            h
        })
        .collect();
    let mut all = crc32fast::Hasher::new();
    for p in &parts {
        all.combine(p);
    }
    all.finalize()
}

/// Bytes of blocks encoded per piece when streaming a map out (at least one block per piece).
const STREAM_PIECE: usize = 4 << 20;

/// Encodes the map into its `.smap` bytes (the same bytes [`encode_to`] streams).
pub fn encode(map: &VoxelMap) -> Vec<u8> {
    let mut out = Vec::with_capacity(encoded_len(map));
    // Writing into a Vec cannot fail.
    let _ = encode_to(map, &mut out);
    out
}

/// Length of the map's `.smap` encoding, bytes.
pub fn encoded_len(map: &VoxelMap) -> usize {
    let header = header_json(map);
    PREAMBLE + 4 + header.len() + 8 + map.blocks.iter().map(block_len).sum::<usize>() + 4
}

fn header_json(map: &VoxelMap) -> Vec<u8> {
    serde_json::to_vec(&map.meta).unwrap_or_else(|_| b"{}".to_vec())
}

fn block_len(b: &Block) -> usize {
    BLOCK_FIXED + b.voxels.len() * VOXEL_BYTES
}

/// Streams the map's `.smap` bytes to `out` in pieces of about 4 MiB, so a save never holds the
/// whole file in memory: the blocks of each piece are encoded in parallel into one reused buffer
/// (each into its own slice), and the CRC-32 is updated as each piece passes.
pub fn encode_to(map: &VoxelMap, out: &mut dyn Write) -> std::io::Result<()> {
    let header = header_json(map);
    let head_len = PREAMBLE + 4 + header.len() + 8;
    let body_len = head_len - PREAMBLE + map.blocks.iter().map(block_len).sum::<usize>();
    let mut head = Vec::with_capacity(head_len);
    head.extend_from_slice(&MAGIC);
    head.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    head.extend_from_slice(&(body_len as u64).to_le_bytes());
    head.extend_from_slice(&(header.len() as u32).to_le_bytes());
    head.extend_from_slice(&header);
    head.extend_from_slice(&(map.blocks.len() as u64).to_le_bytes());
    let mut crc = crc32fast::Hasher::new();
    crc.update(&head);
    out.write_all(&head)?;
    let mut piece: Vec<u8> = Vec::new();
    let mut first = 0usize;
    while first < map.blocks.len() {
        let mut last = first;
        let mut len = 0usize;
        while let Some(b) = map.blocks.get(last) {
            let n = block_len(b);
            if last > first && len + n > STREAM_PIECE {
                break;
            }
            len += n;
            last += 1;
        }
        piece.clear();
        piece.resize(len, 0);
        let mut slices: Vec<&mut [u8]> = Vec::with_capacity(last - first);
        let mut rest = &mut piece[..];
        for b in &map.blocks[first..last] {
            let (s, r) = rest.split_at_mut(block_len(b));
            slices.push(s);
            rest = r;
        }
        slices.into_par_iter().zip(map.keys[first..last].par_iter().zip(map.blocks[first..last].par_iter())).with_min_len(64).for_each(
            |(s, (key, block))| {
                encode_block(s, key, block);
            },
        );
        crc.update(&piece);
        out.write_all(&piece)?;
        first = last;
    }
    out.write_all(&crc.finalize().to_le_bytes())
}

/// Writes one block (index, mask, voxels) into `s`, which is exactly its size.
fn encode_block(s: &mut [u8], key: &BlockIndex, block: &Block) {
    let (fixed, voxels) = s.split_at_mut(BLOCK_FIXED.min(s.len()));
    for (i, c) in key.iter().enumerate() {
        fixed[4 * i..4 * i + 4].copy_from_slice(&c.to_le_bytes());
    }
    for (i, w) in block.mask.iter().enumerate() {
        fixed[12 + 8 * i..20 + 8 * i].copy_from_slice(&w.to_le_bytes());
    }
    for (b, v) in voxels.chunks_exact_mut(VOXEL_BYTES).zip(block.voxels.iter()) {
        if let Ok(b) = <&mut [u8; VOXEL_BYTES]>::try_from(b) {
            v.encode_into(b);
        }
    }
}

/// Saves the map to `path` atomically, streaming the encoding into the temporary file.
pub fn save(map: &VoxelMap, path: &Path) -> Result<()> {
    save_via(map, path, |w| Box::new(w))
}

/// Saves the map to `path` atomically, streaming the encoded bytes through the writer `wrap`
/// makes around the temporary file. Tests use it to simulate a writer failing part-way:
/// whatever happens, `path` keeps its previous content unless the whole new file was written
/// and synced.
pub fn save_via(map: &VoxelMap, path: &Path, wrap: impl for<'a> FnOnce(&'a mut dyn Write) -> Box<dyn Write + 'a>) -> Result<()> {
    sensors::fsutil::write_atomic_with(path, |w| {
        let mut out = wrap(w);
        encode_to(map, &mut *out)?;
        out.flush()
    })
    .map_err(|e| match e {
        sensors::SensorError::Io { path, cause } => MapError::Io { path, cause },
        other => MapError::io(path, std::io::Error::other(other.to_string())),
    })
}

/// Loads a map from `path`, refusing (with the reason) a file that is not a map, of another
/// version, truncated or corrupted.
pub fn load(path: &Path) -> Result<VoxelMap> {
    let (bytes, crc) = read_with_crc(path)?;
    decode_checked(&bytes, path, crc)
}

/// Reads the whole file in fixed slices in parallel (positional reads), taking the CRC-32 of
/// everything but the last 4 bytes while each slice is still in cache.
#[cfg(unix)]
fn read_with_crc(path: &Path) -> Result<(Vec<u8>, Option<u32>)> {
    use std::os::unix::fs::FileExt;
    let file = std::fs::File::open(path).map_err(|e| MapError::io(path, e))?;
    let len = file.metadata().map_err(|e| MapError::io(path, e))?.len();
    let len = usize::try_from(len).map_err(|_| MapError::io(path, std::io::Error::other(format!("{len} bytes do not fit in memory"))))?;
    let content = len.saturating_sub(4);
    let mut bytes = vec![0u8; len];
    let parts: Vec<std::io::Result<crc32fast::Hasher>> = bytes
        .par_chunks_mut(CRC_CHUNK)
        .enumerate()
        .map(|(i, chunk)| {
            let at = i * CRC_CHUNK;
            file.read_exact_at(chunk, at as u64)?;
            let mut h = crc32fast::Hasher::new();
            h.update(&chunk[..content.saturating_sub(at).min(chunk.len())]);
            Ok(h)
        })
        .collect();
    let mut all = crc32fast::Hasher::new();
    for p in parts {
        all.combine(&p.map_err(|e| MapError::io(path, e))?);
    }
    Ok((bytes, Some(all.finalize())))
}

/// Reads the whole file (the checksum is taken later).
#[cfg(not(unix))]
fn read_with_crc(path: &Path) -> Result<(Vec<u8>, Option<u32>)> {
    Ok((std::fs::read(path).map_err(|e| MapError::io(path, e))?, None))
}

/// Decodes `.smap` bytes (`path` is only used in messages).
pub fn decode(bytes: &[u8], path: &Path) -> Result<VoxelMap> {
    decode_checked(bytes, path, None)
}

/// Decodes `.smap` bytes whose CRC-32 (of all but the last 4 bytes) may already be known.
fn decode_checked(bytes: &[u8], path: &Path, crc: Option<u32>) -> Result<VoxelMap> {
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
    let computed = crc.unwrap_or_else(|| crc32(content));
    if saved != computed {
        return Err(MapError::Checksum { path: p(), saved, computed });
    }
    let mut r = Reader { b: content, at: PREAMBLE, path };
    let header_len = r.u32()? as usize;
    let header = r.take(header_len, "header")?;
    let mut meta: serde_json::Value =
        serde_json::from_slice(header).map_err(|e| r.err(PREAMBLE as u64 + 4, format!("header is not valid map metadata JSON: {e}")))?;
    if let Some(cfg) = meta.get_mut("config").and_then(|c| c.as_object_mut()) {
        // Maps written before the incidence limits existed counted every view: that is the
        // config they were integrated with, not today's default.
        for field in PRE_INCIDENCE_FIELDS {
            cfg.entry(field).or_insert(serde_json::json!(90.0));
        }
    }
    let meta: MapMeta =
        serde_json::from_value(meta).map_err(|e| r.err(PREAMBLE as u64 + 4, format!("header is not valid map metadata JSON: {e}")))?;
    meta.config.validate().map_err(|e| r.err(PREAMBLE as u64 + 4, format!("header config: {e}")))?;
    let block_count = r.u64()?;
    let remaining = (content.len() - r.at) as u64;
    if block_count > remaining / BLOCK_FIXED as u64 {
        return Err(r.err(r.at as u64 - 8, format!("block count {block_count} cannot fit in the {remaining} bytes left")));
    }
    let mut map = VoxelMap::new(meta.config.clone()).map_err(|e| r.err(PREAMBLE as u64 + 4, format!("header config: {e}")))?;
    map.meta = meta;
    // Walk the block headers (index, mask) to find where each block's voxels are; then decode
    // the voxels of all blocks in parallel; then insert the blocks in file order.
    let mut spans: Vec<(u64, BlockIndex, [u64; 8], usize)> = Vec::with_capacity(block_count as usize);
    for _ in 0..block_count {
        let at = r.at as u64;
        let key = [r.i32()?, r.i32()?, r.i32()?];
        let mut mask = [0u64; 8];
        for w in mask.iter_mut() {
            *w = r.u64()?;
        }
        let n: u32 = mask.iter().map(|w| w.count_ones()).sum();
        let start = r.at;
        r.take(n as usize * VOXEL_BYTES, "voxels")?;
        spans.push((at, key, mask, start));
    }
    if r.at != content.len() {
        return Err(r.err(r.at as u64, format!("{} unexpected bytes after the last block", content.len() - r.at)));
    }
    let decoded: Vec<Vec<Voxel>> = spans
        .par_iter()
        .with_min_len(64)
        .map(|&(_, _, mask, start)| {
            let n: u32 = mask.iter().map(|w| w.count_ones()).sum();
            let raw = content.get(start..start + n as usize * VOXEL_BYTES).unwrap_or(&[]);
            let mut voxels = Vec::with_capacity(n as usize);
            voxels.extend(raw.chunks_exact(VOXEL_BYTES).filter_map(|c| <&[u8; VOXEL_BYTES]>::try_from(c).ok()).map(Voxel::decode));
            voxels
        })
        .collect();
    map.blocks.reserve_exact(block_count as usize);
    map.keys.reserve_exact(block_count as usize);
    map.index.reserve(block_count as usize);
    for ((at, key, mask, _), voxels) in spans.into_iter().zip(decoded) {
        let block = Block::from_parts(mask, voxels).ok_or_else(|| r.err(at, "block voxel count disagrees with its mask".into()))?;
        if map.block(key).is_some() {
            return Err(r.err(at, format!("block {key:?} appears twice")));
        }
        map.insert_block(key, block);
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
