//! MCAP record layout (opcode u8, length u64 LE, body): the opcodes and bounds-checked parsers
//! for the record bodies the bag reader needs. Pure functions over bytes; no I/O.

/// The 8 magic bytes at both ends of an MCAP file.
pub const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";
/// Bytes of a record's opcode + length prefix.
pub const RECORD_PREFIX: u64 = 9;
/// Bytes of the footer record (prefix + 20-byte body).
pub const FOOTER_RECORD_LEN: u64 = RECORD_PREFIX + 20;

/// Record opcodes used by the reader.
pub mod op {
    /// Header.
    pub const HEADER: u8 = 0x01;
    /// Footer.
    pub const FOOTER: u8 = 0x02;
    /// Schema.
    pub const SCHEMA: u8 = 0x03;
    /// Channel.
    pub const CHANNEL: u8 = 0x04;
    /// Message.
    pub const MESSAGE: u8 = 0x05;
    /// Chunk.
    pub const CHUNK: u8 = 0x06;
    /// Chunk index.
    pub const CHUNK_INDEX: u8 = 0x08;
    /// Statistics (message counts per channel).
    pub const STATISTICS: u8 = 0x0B;
    /// Data end (the data section stops here).
    pub const DATA_END: u8 = 0x0F;
    /// Highest opcode defined by the spec (0x80 and above are private records).
    pub const LAST_DEFINED: u8 = 0x0F;
}

/// A cursor over a record body; every read is bounds-checked.
#[derive(Debug, Clone)]
pub struct Cursor<'a> {
    b: &'a [u8],
    p: usize,
}

impl<'a> Cursor<'a> {
    /// A cursor at the start of `b`.
    pub fn new(b: &'a [u8]) -> Self {
        Cursor { b, p: 0 }
    }

    /// Bytes consumed so far.
    pub fn pos(&self) -> usize {
        self.p
    }

    /// Bytes left.
    pub fn remaining(&self) -> usize {
        self.b.len() - self.p
    }

    /// The next `n` bytes.
    pub fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        let end = self.p.checked_add(n).filter(|&e| e <= self.b.len())?;
        let s = &self.b[self.p..end];
        self.p = end;
        Some(s)
    }

    /// The rest of the body.
    pub fn rest(&mut self) -> &'a [u8] {
        let s = &self.b[self.p..];
        self.p = self.b.len();
        s
    }

    /// A u8.
    pub fn u8(&mut self) -> Option<u8> {
        self.take(1).map(|b| b[0])
    }

    /// A little-endian u16.
    pub fn u16(&mut self) -> Option<u16> {
        self.take(2).map(|b| u16::from_le_bytes([b[0], b[1]]))
    }

    /// A little-endian u32.
    pub fn u32(&mut self) -> Option<u32> {
        self.take(4).map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    /// A little-endian u64.
    pub fn u64(&mut self) -> Option<u64> {
        let b = self.take(8)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(b);
        Some(u64::from_le_bytes(a))
    }

    /// A u32-length-prefixed UTF-8 string.
    pub fn string(&mut self) -> Option<String> {
        let n = self.u32()? as usize;
        std::str::from_utf8(self.take(n)?).ok().map(str::to_owned)
    }

    /// u32-length-prefixed bytes.
    pub fn bytes32(&mut self) -> Option<&'a [u8]> {
        let n = self.u32()? as usize;
        self.take(n)
    }
}

/// A Schema record.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SchemaRecord {
    /// Schema id.
    pub id: u16,
    /// e.g. `sensor_msgs/msg/Image`.
    pub name: String,
    /// e.g. `ros2msg`.
    pub encoding: String,
}

/// Parses a Schema body.
pub fn parse_schema(body: &[u8]) -> Option<SchemaRecord> {
    let mut c = Cursor::new(body);
    let id = c.u16()?;
    let name = c.string()?;
    let encoding = c.string()?;
    c.bytes32()?;
    Some(SchemaRecord { id, name, encoding })
}

/// A Channel record.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelRecord {
    /// Channel id.
    pub id: u16,
    /// Schema id (0 = none).
    pub schema_id: u16,
    /// Topic name.
    pub topic: String,
    /// e.g. `cdr`.
    pub message_encoding: String,
}

/// Parses a Channel body.
pub fn parse_channel(body: &[u8]) -> Option<ChannelRecord> {
    let mut c = Cursor::new(body);
    let id = c.u16()?;
    let schema_id = c.u16()?;
    let topic = c.string()?;
    let message_encoding = c.string()?;
    c.bytes32()?; // metadata map
    Some(ChannelRecord { id, schema_id, topic, message_encoding })
}

/// A Message record's header (the payload follows it in the body).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MessageRecordHeader {
    /// Channel id.
    pub channel_id: u16,
    /// Sequence number.
    pub sequence: u32,
    /// Log time, ns.
    pub log_time: u64,
    /// Publish time, ns.
    pub publish_time: u64,
}

/// Bytes of a Message body before its payload.
pub const MESSAGE_HEADER_LEN: usize = 2 + 4 + 8 + 8;

/// Parses a Message body into its header and payload.
pub fn parse_message(body: &[u8]) -> Option<(MessageRecordHeader, &[u8])> {
    let mut c = Cursor::new(body);
    let h = MessageRecordHeader { channel_id: c.u16()?, sequence: c.u32()?, log_time: c.u64()?, publish_time: c.u64()? };
    Some((h, c.rest()))
}

/// A Chunk record's header (its compressed records follow).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChunkHeader {
    /// Earliest message log time in the chunk, ns.
    pub message_start_time: u64,
    /// Latest message log time in the chunk, ns.
    pub message_end_time: u64,
    /// Size of the decompressed records.
    pub uncompressed_size: u64,
    /// CRC-32 of the decompressed records (0 = not computed).
    pub uncompressed_crc: u32,
    /// `""`, `zstd` or `lz4`.
    pub compression: String,
    /// Length of the compressed records as stated.
    pub records_len: u64,
    /// Offset of the records in the chunk body.
    pub records_offset: usize,
}

/// Parses the header of a Chunk body (possibly cut short after the header).
pub fn parse_chunk_header(body: &[u8]) -> Option<ChunkHeader> {
    let mut c = Cursor::new(body);
    let message_start_time = c.u64()?;
    let message_end_time = c.u64()?;
    let uncompressed_size = c.u64()?;
    let uncompressed_crc = c.u32()?;
    let n = c.u32()? as usize;
    if n > 16 {
        return None;
    }
    let compression = std::str::from_utf8(c.take(n)?).ok()?.to_owned();
    let records_len = c.u64()?;
    Some(ChunkHeader {
        message_start_time,
        message_end_time,
        uncompressed_size,
        uncompressed_crc,
        compression,
        records_len,
        records_offset: c.pos(),
    })
}

/// Whether bytes at a position look like the start of a real Chunk record (used to resynchronise
/// after garbage): opcode, a length that fits in `room` bytes, a sane header whose records length
/// accounts exactly for the record length, and a known compression.
pub fn plausible_chunk(prefix: &[u8], room: u64) -> bool {
    let mut c = Cursor::new(prefix);
    let (Some(opcode), Some(len)) = (c.u8(), c.u64()) else { return false };
    if opcode != op::CHUNK || len > room {
        return false;
    }
    let Some(h) = parse_chunk_header(c.rest()) else { return false };
    let known = matches!(h.compression.as_str(), "" | "zstd" | "lz4");
    known && h.message_start_time <= h.message_end_time && h.records_offset as u64 + h.records_len == len
}

/// A ChunkIndex record (from the summary).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChunkIndexRecord {
    /// Earliest message log time in the chunk, ns.
    pub message_start_time: u64,
    /// Latest message log time in the chunk, ns.
    pub message_end_time: u64,
    /// File offset of the Chunk record.
    pub chunk_start_offset: u64,
    /// Length of the Chunk record, prefix included.
    pub chunk_length: u64,
}

/// Parses a ChunkIndex body.
pub fn parse_chunk_index(body: &[u8]) -> Option<ChunkIndexRecord> {
    let mut c = Cursor::new(body);
    Some(ChunkIndexRecord {
        message_start_time: c.u64()?,
        message_end_time: c.u64()?,
        chunk_start_offset: c.u64()?,
        chunk_length: c.u64()?,
    })
}

/// Parses a Statistics body: the message count of each channel id.
pub fn parse_statistics(body: &[u8]) -> Option<Vec<(u16, u64)>> {
    let mut c = Cursor::new(body);
    let _message_count = c.u64()?;
    let _schema_count = c.u16()?;
    let _channel_count = c.u32()?;
    let _attachment_count = c.u32()?;
    let _metadata_count = c.u32()?;
    let _chunk_count = c.u32()?;
    let _start = c.u64()?;
    let _end = c.u64()?;
    let n = usize::try_from(c.u32()?).ok()?;
    let mut m = Cursor::new(c.take(n)?);
    let mut counts = Vec::new();
    while m.remaining() > 0 {
        counts.push((m.u16()?, m.u64()?));
    }
    Some(counts)
}

/// The Footer record's body.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Footer {
    /// Offset of the summary section (0 = none).
    pub summary_start: u64,
    /// Offset of the summary offset section (0 = none).
    pub summary_offset_start: u64,
    /// CRC-32 of the summary section through the footer's offset fields (0 = not computed).
    pub summary_crc: u32,
}

/// Parses a Footer body.
pub fn parse_footer(body: &[u8]) -> Option<Footer> {
    let mut c = Cursor::new(body);
    Some(Footer { summary_start: c.u64()?, summary_offset_start: c.u64()?, summary_crc: c.u32()? })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn garbage_never_parses_or_panics() {
        let junk: Vec<u8> = (0..200u32).map(|i| (i.wrapping_mul(2654435761) >> 13) as u8).collect();
        for n in 0..junk.len() {
            let s = &junk[..n];
            let _ = (parse_schema(s), parse_channel(s), parse_message(s), parse_chunk_header(s), parse_chunk_index(s), parse_footer(s));
            assert!(!plausible_chunk(s, 1 << 40));
        }
    }
}
