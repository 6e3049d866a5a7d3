//! Little-endian ROS 2 CDR (XCDR1, `00 01 00 00` encapsulation): a writer and a bounds-checked
//! reader. Each primitive is aligned to its own size, counted from after the 4-byte header.

/// The encapsulation header of little-endian plain CDR, as rclpy and `mcap-ros2-support` write it.
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// Builds a CDR payload (header included).
#[derive(Debug, Clone)]
pub struct CdrWriter {
    buf: Vec<u8>,
}

impl Default for CdrWriter {
    fn default() -> Self {
        Self::with_capacity(64)
    }
}

impl CdrWriter {
    /// A writer with room for `capacity` bytes, the encapsulation header already written.
    pub fn with_capacity(capacity: usize) -> Self {
        let mut buf = Vec::with_capacity(capacity + 4);
        buf.extend_from_slice(&CDR_LE_HEADER);
        CdrWriter { buf }
    }

    fn align(&mut self, n: usize) {
        let pos = self.buf.len() - 4;
        let pad = (n - pos % n) % n;
        self.buf.resize(self.buf.len() + pad, 0);
    }

    /// Writes a `uint8` / `bool` / `byte`.
    pub fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }

    /// Writes a `uint32`.
    pub fn u32(&mut self, v: u32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// Writes an `int32`.
    pub fn i32(&mut self, v: i32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// Writes a `float64`.
    pub fn f64(&mut self, v: f64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// Writes a `string`: u32 length including the NUL, the bytes, the NUL.
    pub fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }

    /// Writes a `uint8[]`: u32 count, then the bytes.
    pub fn bytes(&mut self, b: &[u8]) {
        self.u32(b.len() as u32);
        self.buf.extend_from_slice(b);
    }

    /// Writes a `float64[]` (u32 count, then 8-byte-aligned values).
    pub fn f64_seq(&mut self, v: &[f64]) {
        self.u32(v.len() as u32);
        for &x in v {
            self.f64(x);
        }
    }

    /// Writes a fixed `float64[N]` (no count).
    pub fn f64_array(&mut self, v: &[f64]) {
        for &x in v {
            self.f64(x);
        }
    }

    /// The finished payload.
    pub fn into_bytes(self) -> Vec<u8> {
        self.buf
    }
}

/// Why a CDR payload could not be read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CdrError {
    /// The payload ends before the field.
    #[error("payload ends at byte {len} while reading `{field}` (needs {need} more bytes)")]
    Truncated {
        /// The field being read.
        field: &'static str,
        /// Payload length in bytes.
        len: usize,
        /// Bytes missing.
        need: usize,
    },
    /// The encapsulation header is not little-endian plain CDR.
    #[error("unsupported CDR encapsulation {0:02x?} (want 00 01 00 00, little-endian)")]
    Encapsulation([u8; 4]),
    /// A string is not NUL-terminated UTF-8.
    #[error("field `{0}` is not a NUL-terminated UTF-8 string")]
    BadString(&'static str),
    /// A fixed-size array has the wrong number of elements.
    #[error("field `{field}` has {got} elements, want {want}")]
    BadLength {
        /// The field.
        field: &'static str,
        /// Elements found.
        got: usize,
        /// Elements expected.
        want: usize,
    },
}

/// Reads a CDR payload; every read is bounds-checked (never panics on garbage).
#[derive(Debug, Clone)]
pub struct CdrReader<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> CdrReader<'a> {
    /// A reader over `payload`, checking its little-endian encapsulation header.
    pub fn new(payload: &'a [u8]) -> Result<Self, CdrError> {
        let head: [u8; 4] = payload.get(..4).and_then(|h| h.try_into().ok()).ok_or(CdrError::Truncated {
            field: "encapsulation header",
            len: payload.len(),
            need: 4 - payload.len().min(4),
        })?;
        // 00 01 = CDR_LE; the options bytes are ignored.
        if head[0] != 0 || head[1] != 1 {
            return Err(CdrError::Encapsulation(head));
        }
        Ok(CdrReader { buf: payload, pos: 4 })
    }

    fn align(&mut self, n: usize) {
        let rel = self.pos - 4;
        self.pos += (n - rel % n) % n;
    }

    fn take(&mut self, n: usize, field: &'static str) -> Result<&'a [u8], CdrError> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.buf.len()).ok_or(CdrError::Truncated {
            field,
            len: self.buf.len(),
            need: (self.pos.saturating_add(n)).saturating_sub(self.buf.len()),
        })?;
        let s = &self.buf[self.pos..end];
        self.pos = end;
        Ok(s)
    }

    /// Reads a `uint8`.
    pub fn u8(&mut self, field: &'static str) -> Result<u8, CdrError> {
        Ok(self.take(1, field)?[0])
    }

    /// Reads a `uint32`.
    pub fn u32(&mut self, field: &'static str) -> Result<u32, CdrError> {
        self.align(4);
        let b = self.take(4, field)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    /// Reads an `int32`.
    pub fn i32(&mut self, field: &'static str) -> Result<i32, CdrError> {
        Ok(self.u32(field)? as i32)
    }

    /// Reads a `float64`.
    pub fn f64(&mut self, field: &'static str) -> Result<f64, CdrError> {
        self.align(8);
        let b = self.take(8, field)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(b);
        Ok(f64::from_le_bytes(a))
    }

    /// Reads a `string`.
    pub fn string(&mut self, field: &'static str) -> Result<String, CdrError> {
        let n = self.u32(field)? as usize;
        if n == 0 {
            // Some writers emit a zero length for the empty string.
            return Ok(String::new());
        }
        let b = self.take(n, field)?;
        let (last, body) = b.split_last().ok_or(CdrError::BadString(field))?;
        if *last != 0 {
            return Err(CdrError::BadString(field));
        }
        std::str::from_utf8(body).map(str::to_owned).map_err(|_| CdrError::BadString(field))
    }

    /// Reads a `uint8[]` as a borrowed slice.
    pub fn bytes(&mut self, field: &'static str) -> Result<&'a [u8], CdrError> {
        let n = self.u32(field)? as usize;
        self.take(n, field)
    }

    /// Reads a `float64[]`.
    pub fn f64_seq(&mut self, field: &'static str) -> Result<Vec<f64>, CdrError> {
        let n = self.u32(field)? as usize;
        // Bound the allocation by what the payload can hold.
        if n > self.buf.len() / 8 + 1 {
            return Err(CdrError::Truncated { field, len: self.buf.len(), need: n * 8 });
        }
        (0..n).map(|_| self.f64(field)).collect()
    }

    /// Reads a fixed `float64[N]`.
    pub fn f64_array<const N: usize>(&mut self, field: &'static str) -> Result<[f64; N], CdrError> {
        let mut out = [0.0; N];
        for x in &mut out {
            *x = self.f64(field)?;
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn alignment_counts_from_after_header() {
        let mut w = CdrWriter::default();
        w.u8(7);
        w.f64(1.5);
        let b = w.into_bytes();
        // header (4) + u8 (1) + 7 padding + f64 (8)
        assert_eq!(b.len(), 4 + 8 + 8);
        assert_eq!(&b[..5], &[0, 1, 0, 0, 7]);
        let mut r = CdrReader::new(&b).expect("header");
        assert_eq!(r.u8("a"), Ok(7));
        assert_eq!(r.f64("b"), Ok(1.5));
    }

    #[test]
    fn string_includes_nul() {
        let mut w = CdrWriter::default();
        w.string("ab");
        assert_eq!(w.into_bytes(), vec![0, 1, 0, 0, 3, 0, 0, 0, b'a', b'b', 0]);
    }

    #[test]
    fn garbage_is_an_error_not_a_panic() {
        assert!(CdrReader::new(&[0, 1]).is_err());
        let mut r = CdrReader::new(&[0, 1, 0, 0, 0xff, 0xff, 0xff, 0xff]).expect("header");
        assert!(r.bytes("data").is_err());
        let mut r = CdrReader::new(&[0, 1, 0, 0, 0xff, 0xff, 0xff, 0x7f]).expect("header");
        assert!(r.f64_seq("d").is_err());
    }
}
