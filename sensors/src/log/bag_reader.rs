//! Streams the messages of an MCAP bag in log-time order, chunk by chunk, tolerating damage.
//!
//! The reader parses MCAP records itself (opcode u8, length u64, body) so that a bag cut off
//! mid-chunk, a chunk with a bad CRC or bad compression, or a garbage record length costs only
//! the messages that are really unreadable: each damage is recorded with its byte offset and the
//! scan resynchronises on the next plausible chunk.
//!
//! Order: with an intact summary the chunk index gives every chunk's start time and offset; chunks
//! are loaded in start-time order and their messages merged through a heap, a chunk being loaded
//! only once the heap's earliest message is later than the chunk's start, so memory is bounded by
//! the chunks that overlap in time. Without a summary (a cut-off bag) the chunks are discovered by
//! a linear scan and merged the same way, which is exact whenever chunks start in file order.

use std::cmp::Reverse;
use std::collections::{BinaryHeap, HashMap};
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use super::records::{self, op, ChunkHeader, FOOTER_RECORD_LEN, MAGIC, RECORD_PREFIX};
use crate::error::{Result, SensorError};

/// A channel of the bag: topic, schema and message encoding.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelInfo {
    /// Topic name.
    pub topic: String,
    /// Schema name, e.g. `sensor_msgs/msg/Image` (empty if the channel has none).
    pub schema_name: String,
    /// Message encoding, e.g. `cdr`.
    pub message_encoding: String,
}

/// One message as stored in the bag.
#[derive(Debug, Clone)]
pub struct RawMessage {
    /// Its channel.
    pub channel: Arc<ChannelInfo>,
    /// Log time in nanoseconds since the epoch.
    pub log_time: u64,
    /// Payload (CDR for ROS 2 bags).
    pub data: Vec<u8>,
}

/// A part of the bag that could not be read.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Damage {
    /// Byte offset in the file where the damage was found.
    pub offset: u64,
    /// What is wrong.
    pub what: String,
}

impl std::fmt::Display for Damage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "byte {}: {}", self.offset, self.what)
    }
}

/// Where the next chunk comes from.
#[derive(Debug)]
enum Plan {
    /// From the summary's chunk index, sorted by start time (reversed: pop from the end).
    Indexed(Vec<(u64, u64)>),
    /// From a linear scan at this offset.
    Linear { pos: u64 },
}

/// Something that holds messages: a chunk or a top-level message record, and its start time.
#[derive(Debug, Clone, Copy)]
struct Unit {
    offset: u64,
    start_time: u64,
}

struct Pending {
    log_time: u64,
    order: u64,
    channel_id: u16,
    data: Vec<u8>,
}

impl PartialEq for Pending {
    fn eq(&self, o: &Self) -> bool {
        (self.log_time, self.order) == (o.log_time, o.order)
    }
}
impl Eq for Pending {}
impl PartialOrd for Pending {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Pending {
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        (self.log_time, self.order).cmp(&(o.log_time, o.order))
    }
}

/// Largest chunk (decompressed) the reader accepts, bytes; beyond it a length is taken as garbage.
pub const MAX_CHUNK_BYTES: u64 = 1 << 30;
/// Largest summary section the reader accepts, bytes (a bag of 10^5 chunks has a few MB).
pub const MAX_SUMMARY_BYTES: u64 = 64 << 20;
const RESYNC_WINDOW: usize = 1 << 20;
const RESYNC_PEEK: usize = 64;

/// A damage-tolerant, streaming reader of an MCAP file's messages in log-time order.
pub struct RawBagReader {
    path: PathBuf,
    file: File,
    len: u64,
    plan: Plan,
    lookahead: Option<Unit>,
    heap: BinaryHeap<Reverse<Pending>>,
    order: u64,
    schemas: HashMap<u16, String>,
    channel_records: HashMap<u16, records::ChannelRecord>,
    channels: HashMap<u16, Arc<ChannelInfo>>,
    /// Messages per channel id, from the summary's statistics record.
    message_counts: HashMap<u16, u64>,
    damage: Vec<Damage>,
    indexed: bool,
    end_seen: bool,
}

impl std::fmt::Debug for RawBagReader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RawBagReader")
            .field("path", &self.path)
            .field("len", &self.len)
            .field("damage", &self.damage)
            .finish_non_exhaustive()
    }
}

impl RawBagReader {
    /// Opens an MCAP file: checks the magic, reads the summary if it is intact.
    pub fn open(path: &Path) -> Result<Self> {
        let mut file = File::open(path).map_err(|e| SensorError::io(path, e))?;
        let len = file.metadata().map_err(|e| SensorError::io(path, e))?.len();
        let mut magic = [0u8; 8];
        if len < 8 || file.read_exact(&mut magic).is_err() || &magic != MAGIC {
            return Err(SensorError::BadLog {
                path: path.to_owned(),
                reason: "not an MCAP file (the first 8 bytes are not the MCAP magic)".into(),
            });
        }
        let mut r = RawBagReader {
            path: path.to_owned(),
            file,
            len,
            plan: Plan::Linear { pos: 8 },
            lookahead: None,
            heap: BinaryHeap::new(),
            order: 0,
            schemas: HashMap::new(),
            channel_records: HashMap::new(),
            channels: HashMap::new(),
            message_counts: HashMap::new(),
            damage: Vec::new(),
            indexed: false,
            end_seen: false,
        };
        match r.read_summary() {
            Ok(Some(mut chunks)) if !chunks.is_empty() => {
                chunks.sort_by_key(|&(t, off)| Reverse((t, off)));
                r.plan = Plan::Indexed(chunks);
                r.indexed = true;
            }
            Ok(_) => {}
            Err(why) => tracing::warn!("{}: summary unusable ({why}); reading the bag linearly", path.display()),
        }
        Ok(r)
    }

    /// Messages on `topic` according to the summary's statistics, when the bag has them.
    pub fn message_count(&self, topic: &str) -> Option<u64> {
        let mut ids = self.channel_records.values().filter(|c| c.topic == topic).map(|c| c.id).peekable();
        ids.peek()?;
        let mut total = 0;
        for id in ids {
            total += *self.message_counts.get(&id)?;
        }
        Some(total)
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Whether the chunk index of an intact summary drives the reading (else a linear scan).
    pub fn is_indexed(&self) -> bool {
        self.indexed
    }

    /// The damage found so far (byte offset and what).
    pub fn damage(&self) -> &[Damage] {
        &self.damage
    }

    /// The channels seen so far, by id.
    pub fn channels(&self) -> impl Iterator<Item = (u16, &Arc<ChannelInfo>)> {
        self.channels.iter().map(|(&k, v)| (k, v))
    }

    fn note(&mut self, offset: u64, what: impl Into<String>) {
        self.end_seen |= offset >= self.len;
        let d = Damage { offset, what: what.into() };
        tracing::warn!("{}: {d}", self.path.display());
        self.damage.push(d);
    }

    fn read_at(&mut self, offset: u64, n: u64) -> std::io::Result<Vec<u8>> {
        let n = n.min(self.len.saturating_sub(offset));
        self.file.seek(SeekFrom::Start(offset))?;
        let mut buf = vec![0u8; n as usize];
        self.file.read_exact(&mut buf)?;
        Ok(buf)
    }

    /// The chunk index of the summary (start time, offset), or `None` if there is no summary.
    fn read_summary(&mut self) -> std::result::Result<Option<Vec<(u64, u64)>>, String> {
        let tail = FOOTER_RECORD_LEN + 8;
        if self.len < 8 + tail {
            return Ok(None);
        }
        let footer_pos = self.len - tail;
        let t = self.read_at(footer_pos, tail).map_err(|e| e.to_string())?;
        if &t[t.len() - 8..] != MAGIC || t[0] != op::FOOTER {
            return Ok(None);
        }
        let footer = records::parse_footer(&t[RECORD_PREFIX as usize..]).ok_or("footer unreadable")?;
        if footer.summary_start == 0 {
            return Ok(None);
        }
        if footer.summary_start < 8 || footer.summary_start > footer_pos {
            return Err(format!("summary offset {} is outside the file", footer.summary_start));
        }
        if footer_pos - footer.summary_start > MAX_SUMMARY_BYTES {
            return Err(format!("summary section of {} bytes is implausible", footer_pos - footer.summary_start));
        }
        let summary = self.read_at(footer.summary_start, footer_pos - footer.summary_start).map_err(|e| e.to_string())?;
        if footer.summary_crc != 0 {
            let mut h = crc32fast::Hasher::new();
            h.update(&summary);
            h.update(&t[..RECORD_PREFIX as usize + 16]);
            if h.finalize() != footer.summary_crc {
                return Err("summary CRC mismatch".into());
            }
        }
        let mut c = records::Cursor::new(&summary);
        let mut chunks = Vec::new();
        while c.remaining() > 0 {
            let (opcode, n) = (c.u8().ok_or("record cut")?, c.u64().ok_or("record cut")?);
            let body = c.take(usize::try_from(n).map_err(|_| "record length")?).ok_or("summary record runs past the footer")?;
            match opcode {
                op::SCHEMA => self.add_schema(body),
                op::CHANNEL => self.add_channel(body),
                op::CHUNK_INDEX => {
                    let ci = records::parse_chunk_index(body).ok_or("chunk index unreadable")?;
                    if ci.chunk_start_offset < 8 || ci.chunk_start_offset.saturating_add(ci.chunk_length) > self.len {
                        return Err(format!("chunk index points outside the file (offset {})", ci.chunk_start_offset));
                    }
                    chunks.push((ci.message_start_time, ci.chunk_start_offset));
                }
                op::STATISTICS => {
                    // Only a hint (for progress): an unreadable one is ignored.
                    if let Some(counts) = records::parse_statistics(body) {
                        self.message_counts = counts.into_iter().collect();
                    }
                }
                _ => {}
            }
        }
        Ok(Some(chunks))
    }

    fn add_schema(&mut self, body: &[u8]) {
        if let Some(s) = records::parse_schema(body) {
            self.schemas.insert(s.id, s.name);
            // Channels seen before their schema get their name now.
            let ids: Vec<u16> = self.channel_records.values().filter(|c| c.schema_id == s.id).map(|c| c.id).collect();
            for id in ids {
                self.resolve_channel(id);
            }
        }
    }

    fn add_channel(&mut self, body: &[u8]) {
        if let Some(c) = records::parse_channel(body) {
            let id = c.id;
            self.channel_records.insert(id, c);
            self.resolve_channel(id);
        }
    }

    fn resolve_channel(&mut self, id: u16) {
        if let Some(c) = self.channel_records.get(&id) {
            let schema_name = self.schemas.get(&c.schema_id).cloned().unwrap_or_default();
            let info = ChannelInfo { topic: c.topic.clone(), schema_name, message_encoding: c.message_encoding.clone() };
            if self.channels.get(&id).map(|x| **x != info).unwrap_or(true) {
                self.channels.insert(id, Arc::new(info));
            }
        }
    }

    /// The next message in log-time order, or `None` at the end (damage is skipped and recorded).
    pub fn next_message(&mut self) -> Option<RawMessage> {
        loop {
            if self.lookahead.is_none() {
                self.lookahead = self.next_unit();
            }
            let load = match (&self.lookahead, self.heap.peek()) {
                (Some(u), Some(Reverse(p))) => u.start_time <= p.log_time,
                (Some(_), None) => true,
                (None, _) => false,
            };
            if load {
                if let Some(u) = self.lookahead.take() {
                    self.load_unit(u);
                }
                continue;
            }
            let Reverse(p) = self.heap.pop()?;
            match self.channels.get(&p.channel_id) {
                Some(ch) => return Some(RawMessage { channel: ch.clone(), log_time: p.log_time, data: p.data }),
                None => {
                    let what = format!("message on unknown channel {} at log time {}", p.channel_id, p.log_time);
                    self.note(0, what);
                }
            }
        }
    }

    /// The next chunk (or top-level message) to load.
    fn next_unit(&mut self) -> Option<Unit> {
        match &mut self.plan {
            Plan::Indexed(list) => list.pop().map(|(start_time, offset)| Unit { offset, start_time }),
            Plan::Linear { .. } => self.scan(),
        }
    }

    /// Linear scan: handles schemas and channels, stops at the next chunk or message record.
    fn scan(&mut self) -> Option<Unit> {
        loop {
            let Plan::Linear { pos } = self.plan else { return None };
            if pos >= self.len {
                if !self.end_seen {
                    self.end_seen = true;
                    self.note(self.len, "bag ends without a data-end record or footer: it was cut off");
                }
                return None;
            }
            if pos + RECORD_PREFIX > self.len {
                self.end_seen = true;
                self.note(pos, format!("bag is cut off: {} stray bytes at the end and no footer", self.len - pos));
                self.plan = Plan::Linear { pos: self.len };
                return None;
            }
            let prefix = match self.read_at(pos, RECORD_PREFIX + RESYNC_PEEK as u64) {
                Ok(p) => p,
                Err(e) => {
                    self.note(pos, format!("read failed: {e}"));
                    self.plan = Plan::Linear { pos: self.len };
                    return None;
                }
            };
            let opcode = prefix[0];
            let mut n8 = [0u8; 8];
            n8.copy_from_slice(&prefix[1..9]);
            let n = u64::from_le_bytes(n8);
            let room = self.len - pos - RECORD_PREFIX;
            let known = (op::HEADER..=op::LAST_DEFINED).contains(&opcode) || opcode >= 0x80;
            if opcode == op::CHUNK {
                let header = records::parse_chunk_header(&prefix[RECORD_PREFIX as usize..]);
                match header {
                    Some(h) if h.records_offset as u64 + h.records_len == n => {
                        // A chunk cut off by the end of the file is salvaged, then the scan ends.
                        self.plan = Plan::Linear { pos: if n > room { self.len } else { pos + RECORD_PREFIX + n } };
                        self.end_seen |= n > room; // load_chunk reports the cut
                        return Some(Unit { offset: pos, start_time: h.message_start_time });
                    }
                    None if n > room && prefix.len() < RECORD_PREFIX as usize + RESYNC_PEEK => {
                        self.end_seen = true;
                        self.note(pos, "bag is cut off inside a chunk header");
                        self.plan = Plan::Linear { pos: self.len };
                        return None;
                    }
                    _ => {
                        self.note(pos, format!("chunk header disagrees with its record length {n}: garbage length or corrupted header"));
                        self.plan = Plan::Linear { pos: self.resync(pos + 1) };
                        continue;
                    }
                }
            }
            if !known || n > room || n > MAX_CHUNK_BYTES {
                let what = if n > room {
                    format!("record (opcode 0x{opcode:02x}) claims {n} bytes but only {room} remain: garbage length or cut-off bag")
                } else {
                    format!("garbage record (opcode 0x{opcode:02x}, length {n})")
                };
                self.note(pos, what);
                self.plan = Plan::Linear { pos: self.resync(pos + 1) };
                continue;
            }
            let next = pos + RECORD_PREFIX + n;
            self.plan = Plan::Linear { pos: next };
            match opcode {
                op::MESSAGE => {
                    let start_time = records::parse_message(&prefix[9..]).map(|(h, _)| h.log_time).unwrap_or(0);
                    return Some(Unit { offset: pos, start_time });
                }
                op::SCHEMA | op::CHANNEL => match self.read_at(pos + RECORD_PREFIX, n) {
                    Ok(body) if opcode == op::SCHEMA => self.add_schema(&body),
                    Ok(body) => self.add_channel(&body),
                    Err(e) => self.note(pos, format!("read failed: {e}")),
                },
                op::DATA_END | op::FOOTER => {
                    // The summary that follows repeats what the data section held.
                    self.end_seen = true;
                    self.plan = Plan::Linear { pos: self.len };
                    return None;
                }
                _ => {}
            }
        }
    }

    /// The offset of the next plausible chunk (or data-end record) at or after `from`, else the end.
    fn resync(&mut self, from: u64) -> u64 {
        let mut at = from;
        while at < self.len {
            let Ok(win) = self.read_at(at, (RESYNC_WINDOW + RESYNC_PEEK) as u64) else { return self.len };
            let scan_to = win.len().min(RESYNC_WINDOW);
            for i in 0..scan_to {
                let here = at + i as u64;
                let room = self.len - here;
                let peek = &win[i..(i + RESYNC_PEEK).min(win.len())];
                if peek[0] == op::CHUNK && records::plausible_chunk(peek, room.saturating_sub(RECORD_PREFIX)) {
                    return here;
                }
                if peek[0] == op::DATA_END && peek.len() >= 13 && peek[1..9] == 4u64.to_le_bytes() {
                    return here;
                }
            }
            if win.len() <= RESYNC_WINDOW {
                break;
            }
            at += RESYNC_WINDOW as u64;
        }
        self.len
    }

    fn push(&mut self, log_time: u64, channel_id: u16, data: Vec<u8>) {
        self.order += 1;
        self.heap.push(Reverse(Pending { log_time, order: self.order, channel_id, data }));
    }

    fn load_unit(&mut self, u: Unit) {
        let prefix = match self.read_at(u.offset, RECORD_PREFIX) {
            Ok(p) if p.len() == RECORD_PREFIX as usize => p,
            _ => return self.note(u.offset, "record prefix cut off"),
        };
        let mut n8 = [0u8; 8];
        n8.copy_from_slice(&prefix[1..9]);
        let n = u64::from_le_bytes(n8);
        let room = self.len.saturating_sub(u.offset + RECORD_PREFIX);
        match prefix[0] {
            op::MESSAGE if n <= room => match self.read_at(u.offset + RECORD_PREFIX, n) {
                Ok(body) => match records::parse_message(&body) {
                    Some((h, data)) => {
                        let data = data.to_vec();
                        self.push(h.log_time, h.channel_id, data)
                    }
                    None => self.note(u.offset, "message record unreadable"),
                },
                Err(e) => self.note(u.offset, format!("read failed: {e}")),
            },
            op::CHUNK => self.load_chunk(u.offset, n, room),
            other => self.note(u.offset, format!("expected a chunk, found opcode 0x{other:02x} (chunk index points at garbage)")),
        }
    }

    fn load_chunk(&mut self, offset: u64, n: u64, room: u64) {
        let cut = n > room;
        if n > MAX_CHUNK_BYTES {
            return self.note(offset, format!("chunk length {n} is garbage"));
        }
        let body = match self.read_at(offset + RECORD_PREFIX, n.min(room)) {
            Ok(b) => b,
            Err(e) => return self.note(offset, format!("read failed: {e}")),
        };
        let Some(h) = records::parse_chunk_header(&body) else {
            return self
                .note(offset, if cut { "bag is cut off inside a chunk header".to_owned() } else { "chunk header unreadable".to_owned() });
        };
        let stored = &body[h.records_offset.min(body.len())..];
        if !cut && h.records_offset as u64 + h.records_len != n {
            return self.note(offset, format!("chunk records length {} disagrees with the chunk record length {n}", h.records_len));
        }
        if h.uncompressed_size > MAX_CHUNK_BYTES {
            return self.note(offset, format!("chunk uncompressed size {} is garbage", h.uncompressed_size));
        }
        let (records, complete) = match decompress(&h, stored, cut) {
            Ok(r) => r,
            Err(e) => return self.note(offset, format!("{} chunk does not decompress: {e}", display_compression(&h.compression))),
        };
        if complete && h.uncompressed_crc != 0 && crc32fast::hash(&records) != h.uncompressed_crc {
            return self.note(
                offset,
                format!("chunk CRC mismatch (stored {:08x}, computed {:08x})", h.uncompressed_crc, crc32fast::hash(&records)),
            );
        }
        let got = self.parse_chunk_records(offset, &records, complete);
        if cut {
            self.note(offset, format!("bag is cut off inside this chunk ({} of {n} bytes present); salvaged {got} messages", room));
        }
    }

    /// Parses the records of a decompressed chunk; returns how many messages it queued.
    fn parse_chunk_records(&mut self, offset: u64, records: &[u8], complete: bool) -> usize {
        let mut c = records::Cursor::new(records);
        let mut count = 0;
        while c.remaining() > 0 {
            let at = c.pos();
            let (Some(opcode), Some(n)) = (c.u8(), c.u64()) else { break };
            let Some(body) = usize::try_from(n).ok().and_then(|n| c.take(n)) else {
                if complete {
                    self.note(offset, format!("record inside the chunk at {at} claims {n} bytes, past the chunk end"));
                }
                break;
            };
            match opcode {
                op::SCHEMA => self.add_schema(body),
                op::CHANNEL => self.add_channel(body),
                op::MESSAGE => match records::parse_message(body) {
                    Some((h, data)) => {
                        self.push(h.log_time, h.channel_id, data.to_vec());
                        count += 1;
                    }
                    None => self.note(offset, format!("message record inside the chunk at {at} unreadable")),
                },
                _ => {}
            }
        }
        count
    }
}

fn display_compression(c: &str) -> &str {
    if c.is_empty() {
        "uncompressed"
    } else {
        c
    }
}

/// Decompresses a chunk's records; for a cut-off chunk, as much as the present bytes give.
/// Returns the records and whether they are complete.
fn decompress(h: &ChunkHeader, stored: &[u8], cut: bool) -> std::result::Result<(Vec<u8>, bool), String> {
    let size = h.uncompressed_size as usize;
    match (h.compression.as_str(), cut) {
        ("", false) => Ok((stored.to_vec(), true)),
        ("", true) => Ok((stored.to_vec(), false)),
        ("zstd", false) => {
            // The frame's own content size, when it records one, must agree before `size` bytes
            // are allocated; otherwise decode as a stream so a garbage size allocates nothing.
            let out = match zstd::zstd_safe::get_frame_content_size(stored) {
                Ok(Some(n)) if n != h.uncompressed_size => return Err(format!("zstd frame holds {n} bytes, chunk header says {size}")),
                Ok(Some(_)) => zstd::bulk::decompress(stored, size).map_err(|e| e.to_string())?,
                // A plausible expansion: decode in one call into exactly `size` bytes.
                _ if size <= stored.len().saturating_mul(64) => zstd::bulk::decompress(stored, size).map_err(|e| e.to_string())?,
                _ => {
                    let mut out = Vec::with_capacity(size.min(stored.len().saturating_mul(64)));
                    zstd::stream::read::Decoder::with_buffer(stored)
                        .and_then(|d| d.take(h.uncompressed_size + 1).read_to_end(&mut out))
                        .map_err(|e| e.to_string())?;
                    out
                }
            };
            if out.len() != size {
                return Err(format!("gives {} bytes, header says {size}", out.len()));
            }
            Ok((out, true))
        }
        ("lz4", false) => {
            // lz4 expands at most ~255x: a garbage size must not become a huge allocation.
            let mut out = Vec::with_capacity(size.min(stored.len().saturating_mul(255)));
            lz4::Decoder::new(stored).and_then(|mut d| d.read_to_end(&mut out)).map_err(|e| e.to_string())?;
            if out.len() != size {
                return Err(format!("gives {} bytes, header says {size}", out.len()));
            }
            Ok((out, true))
        }
        ("zstd", true) => {
            let mut out = Vec::new();
            if let Ok(mut d) = zstd::stream::read::Decoder::new(stored) {
                let _ = d.read_to_end(&mut out);
            }
            Ok((out, false))
        }
        ("lz4", true) => {
            let mut out = Vec::new();
            if let Ok(mut d) = lz4::Decoder::new(stored) {
                let _ = d.read_to_end(&mut out);
            }
            Ok((out, false))
        }
        (other, _) => Err(format!("unknown compression `{other}`")),
    }
}
