//! A small binary little-endian PLY writer (and reader) of one `vertex` element with named
//! scalar properties, column by column. CloudCompare, Open3D and MeshLab read what it writes.
//!
//! ```
//! use registration::ply::{Ply, Column};
//! let mut ply = Ply::new(2);
//! ply.add("x", Column::F32(vec![0.0, 1.0])).unwrap();
//! ply.add("red", Column::U8(vec![255, 0])).unwrap();
//! let mut bytes = Vec::new();
//! ply.write_to(&mut bytes).unwrap();
//! let back = Ply::read_from(&mut bytes.as_slice()).unwrap();
//! assert_eq!(back.column("red"), Some(&Column::U8(vec![255, 0])));
//! ```

use std::io::{BufRead, Read, Write};
use std::path::Path;

/// Errors of reading or writing PLY files.
#[derive(Debug, thiserror::Error)]
pub enum PlyError {
    /// A column's length differs from the vertex count.
    #[error("PLY property `{name}` has {len} values but the element has {expected} vertices")]
    LengthMismatch {
        /// Property name.
        name: String,
        /// Values given.
        len: usize,
        /// Vertex count of the element.
        expected: usize,
    },
    /// A property name is empty, has whitespace, or is used twice.
    #[error("PLY property name `{0}` is empty, contains whitespace or is already used")]
    BadName(String),
    /// The header could not be parsed or uses a feature this reader does not support.
    #[error("{file}: bad PLY header: {reason}")]
    BadHeader {
        /// File (or `<stream>`).
        file: String,
        /// What is wrong.
        reason: String,
    },
    /// The file ended before all vertices were read.
    #[error("{file}: PLY body is truncated ({reason})")]
    Truncated {
        /// File (or `<stream>`).
        file: String,
        /// Details.
        reason: String,
    },
    /// Saving failed (the message names the file); an older file at the path is untouched.
    #[error(transparent)]
    Save(#[from] sensors::SensorError),
    /// An I/O error on a file.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
}

/// Result alias of the PLY module.
pub type Result<T> = std::result::Result<T, PlyError>;

/// A column of one scalar property, one value per vertex.
#[derive(Debug, Clone, PartialEq)]
pub enum Column {
    /// `float` (32-bit IEEE).
    F32(Vec<f32>),
    /// `uchar` (8-bit unsigned).
    U8(Vec<u8>),
    /// `uint` (32-bit unsigned).
    U32(Vec<u32>),
}

impl Column {
    /// Number of values.
    pub fn len(&self) -> usize {
        match self {
            Column::F32(v) => v.len(),
            Column::U8(v) => v.len(),
            Column::U32(v) => v.len(),
        }
    }

    /// Whether the column has no values.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The PLY type name (`float`, `uchar`, `uint`).
    pub fn type_name(&self) -> &'static str {
        match self {
            Column::F32(_) => "float",
            Column::U8(_) => "uchar",
            Column::U32(_) => "uint",
        }
    }

    fn size(&self) -> usize {
        match self {
            Column::F32(_) | Column::U32(_) => 4,
            Column::U8(_) => 1,
        }
    }

    fn write_value(&self, i: usize, out: &mut Vec<u8>) {
        match self {
            Column::F32(v) => out.extend_from_slice(&v[i].to_le_bytes()),
            Column::U8(v) => out.push(v[i]),
            Column::U32(v) => out.extend_from_slice(&v[i].to_le_bytes()),
        }
    }

    /// The values as f32 (u8/u32 converted), e.g. for checks in tests.
    pub fn to_f32(&self) -> Vec<f32> {
        match self {
            Column::F32(v) => v.clone(),
            Column::U8(v) => v.iter().map(|&x| x as f32).collect(),
            Column::U32(v) => v.iter().map(|&x| x as f32).collect(),
        }
    }
}

/// One PLY `vertex` element: a vertex count, header comments and named columns in file order.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Ply {
    /// Number of vertices.
    pub vertex_count: usize,
    /// `comment` lines of the header (without the `comment ` prefix).
    pub comments: Vec<String>,
    /// Properties in file order: name and values.
    pub columns: Vec<(String, Column)>,
}

impl Ply {
    /// An empty element of `vertex_count` vertices.
    pub fn new(vertex_count: usize) -> Self {
        Ply { vertex_count, comments: Vec::new(), columns: Vec::new() }
    }

    /// Adds a header comment (newlines are replaced by spaces).
    pub fn comment(&mut self, text: impl Into<String>) -> &mut Self {
        self.comments.push(text.into().replace(['\n', '\r'], " "));
        self
    }

    /// Appends a property column; its length must equal the vertex count.
    pub fn add(&mut self, name: &str, column: Column) -> Result<&mut Self> {
        if name.is_empty() || name.chars().any(char::is_whitespace) || self.column(name).is_some() {
            return Err(PlyError::BadName(name.to_string()));
        }
        if column.len() != self.vertex_count {
            return Err(PlyError::LengthMismatch { name: name.into(), len: column.len(), expected: self.vertex_count });
        }
        self.columns.push((name.to_string(), column));
        Ok(self)
    }

    /// Appends three f32 columns (e.g. `x y z`) from 3-vectors.
    pub fn add_vec3(&mut self, names: [&str; 3], values: &[[f32; 3]]) -> Result<&mut Self> {
        for (k, name) in names.iter().enumerate() {
            self.add(name, Column::F32(values.iter().map(|p| p[k]).collect()))?;
        }
        Ok(self)
    }

    /// Appends three u8 columns (e.g. `red green blue`) from colours.
    pub fn add_rgb(&mut self, names: [&str; 3], values: &[[u8; 3]]) -> Result<&mut Self> {
        for (k, name) in names.iter().enumerate() {
            self.add(name, Column::U8(values.iter().map(|p| p[k]).collect()))?;
        }
        Ok(self)
    }

    /// The column of a property, if present.
    pub fn column(&self, name: &str) -> Option<&Column> {
        self.columns.iter().find(|(n, _)| n == name).map(|(_, c)| c)
    }

    /// The header text (ends with `end_header\n`).
    pub fn header(&self) -> String {
        let mut h = String::from("ply\nformat binary_little_endian 1.0\n");
        for c in &self.comments {
            h.push_str(&format!("comment {c}\n"));
        }
        h.push_str(&format!("element vertex {}\n", self.vertex_count));
        for (name, col) in &self.columns {
            h.push_str(&format!("property {} {}\n", col.type_name(), name));
        }
        h.push_str("end_header\n");
        h
    }

    /// Writes the file to a stream.
    pub fn write_to(&self, w: &mut impl Write) -> std::io::Result<()> {
        w.write_all(self.header().as_bytes())?;
        let row: usize = self.columns.iter().map(|(_, c)| c.size()).sum();
        // Write in chunks of rows to keep the buffer small.
        const ROWS_PER_CHUNK: usize = 4096;
        let mut buf = Vec::with_capacity(row * ROWS_PER_CHUNK.min(self.vertex_count.max(1)));
        for start in (0..self.vertex_count).step_by(ROWS_PER_CHUNK) {
            buf.clear();
            for i in start..(start + ROWS_PER_CHUNK).min(self.vertex_count) {
                for (_, c) in &self.columns {
                    c.write_value(i, &mut buf);
                }
            }
            w.write_all(&buf)?;
        }
        Ok(())
    }

    /// Writes the file atomically (a temporary file beside it, then rename), so an older file at
    /// `path` survives any failure.
    pub fn save(&self, path: &Path) -> Result<()> {
        Ok(sensors::fsutil::write_atomic_with(path, |w| self.write_to(w))?)
    }

    /// Reads a binary little-endian PLY file with a single `vertex` element of scalar properties.
    pub fn load(path: &Path) -> Result<Self> {
        let file = std::fs::File::open(path).map_err(|e| PlyError::Io { path: path.display().to_string(), source: e })?;
        Self::read_named(&mut std::io::BufReader::new(file), &path.display().to_string())
    }

    /// Reads from a stream (see [`Self::load`]).
    pub fn read_from(r: &mut impl BufRead) -> Result<Self> {
        Self::read_named(r, "<stream>")
    }

    fn read_named(r: &mut impl BufRead, file: &str) -> Result<Self> {
        let bad = |reason: String| PlyError::BadHeader { file: file.into(), reason };
        let mut line = String::new();
        let mut next = |line: &mut String| -> Result<()> {
            line.clear();
            let n = r.read_line(line).map_err(|e| PlyError::Io { path: file.into(), source: e })?;
            if n == 0 {
                return Err(PlyError::BadHeader { file: file.into(), reason: "file ends inside the header".into() });
            }
            Ok(())
        };
        next(&mut line)?;
        if line.trim_end() != "ply" {
            return Err(bad("does not start with `ply`".into()));
        }
        let mut ply = Ply::default();
        let mut types: Vec<(String, &'static str)> = Vec::new();
        let mut seen_vertex = false;
        loop {
            next(&mut line)?;
            let words: Vec<&str> = line.split_whitespace().collect();
            match words.as_slice() {
                ["format", "binary_little_endian", "1.0"] => {}
                ["format", other, ..] => return Err(bad(format!("format `{other}` is not supported (binary_little_endian only)"))),
                ["comment", ..] => ply.comments.push(line.trim_end().trim_start_matches("comment").trim_start().to_string()),
                ["obj_info", ..] => {}
                ["element", "vertex", n] => {
                    if seen_vertex {
                        return Err(bad("two vertex elements".into()));
                    }
                    seen_vertex = true;
                    ply.vertex_count = n.parse().map_err(|_| bad(format!("vertex count `{n}` is not a number")))?;
                }
                ["element", other, ..] => return Err(bad(format!("element `{other}` is not supported (vertex only)"))),
                ["property", "list", ..] => return Err(bad("list properties are not supported".into())),
                ["property", ty, name] => {
                    if !seen_vertex {
                        return Err(bad(format!("property `{name}` before `element vertex`")));
                    }
                    let t = match *ty {
                        "float" | "float32" => "float",
                        "uchar" | "uint8" => "uchar",
                        "uint" | "uint32" => "uint",
                        other => return Err(bad(format!("property type `{other}` of `{name}` is not supported"))),
                    };
                    types.push((name.to_string(), t));
                }
                ["end_header"] => break,
                [] => {}
                _ => return Err(bad(format!("unexpected header line `{}`", line.trim_end()))),
            }
        }
        let n = ply.vertex_count;
        let row: usize = types.iter().map(|(_, t)| if *t == "uchar" { 1 } else { 4 }).sum();
        let total = row.checked_mul(n).ok_or_else(|| bad(format!("vertex count {n} is too large")))?;
        let mut body = Vec::new();
        r.take(total as u64).read_to_end(&mut body).map_err(|e| PlyError::Io { path: file.into(), source: e })?;
        if body.len() < total {
            return Err(PlyError::Truncated { file: file.into(), reason: format!("{} of {total} bytes", body.len()) });
        }
        let mut cols: Vec<Column> = types
            .iter()
            .map(|(_, t)| match *t {
                "float" => Column::F32(Vec::with_capacity(n)),
                "uchar" => Column::U8(Vec::with_capacity(n)),
                _ => Column::U32(Vec::with_capacity(n)),
            })
            .collect();
        let mut off = 0;
        for _ in 0..n {
            for c in cols.iter_mut() {
                match c {
                    Column::F32(v) => {
                        v.push(f32::from_le_bytes([body[off], body[off + 1], body[off + 2], body[off + 3]]));
                        off += 4;
                    }
                    Column::U32(v) => {
                        v.push(u32::from_le_bytes([body[off], body[off + 1], body[off + 2], body[off + 3]]));
                        off += 4;
                    }
                    Column::U8(v) => {
                        v.push(body[off]);
                        off += 1;
                    }
                }
            }
        }
        ply.columns = types.into_iter().map(|(name, _)| name).zip(cols).collect();
        Ok(ply)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_keeps_names_types_values_and_nan() {
        let mut ply = Ply::new(3);
        ply.comment("made by a test");
        ply.add_vec3(["x", "y", "z"], &[[1.0, 2.0, 3.0], [f32::NAN, -0.5, 1e-3], [0.0; 3]]).expect("xyz");
        ply.add_rgb(["red", "green", "blue"], &[[1, 2, 3], [4, 5, 6], [7, 8, 9]]).expect("rgb");
        ply.add("count", Column::U32(vec![7, 0, u32::MAX])).expect("count");
        let mut bytes = Vec::new();
        ply.write_to(&mut bytes).expect("write");
        let header = ply.header();
        assert!(header.contains("property float x\n") && header.contains("property uchar red\n"));
        assert_eq!(bytes.len(), header.len() + 3 * (12 + 3 + 4));
        let back = Ply::read_from(&mut bytes.as_slice()).expect("read");
        assert_eq!(back.vertex_count, 3);
        assert_eq!(back.comments, vec!["made by a test".to_string()]);
        let names: Vec<&str> = back.columns.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(names, ["x", "y", "z", "red", "green", "blue", "count"]);
        let Some(Column::F32(x)) = back.column("x") else { panic!("x is float") };
        assert_eq!(x[0], 1.0);
        assert!(x[1].is_nan());
        assert_eq!(back.column("count"), Some(&Column::U32(vec![7, 0, u32::MAX])));
        assert_eq!(back.column("blue"), Some(&Column::U8(vec![3, 6, 9])));
    }

    #[test]
    fn rejects_wrong_lengths_and_names() {
        let mut ply = Ply::new(2);
        assert!(matches!(ply.add("x", Column::F32(vec![1.0])), Err(PlyError::LengthMismatch { .. })));
        ply.add("x", Column::F32(vec![1.0, 2.0])).expect("ok");
        assert!(matches!(ply.add("x", Column::U8(vec![1, 2])), Err(PlyError::BadName(_))));
        assert!(matches!(ply.add("a b", Column::U8(vec![1, 2])), Err(PlyError::BadName(_))));
    }

    #[test]
    fn truncated_and_ascii_files_are_clear_errors() {
        let mut ply = Ply::new(4);
        ply.add("x", Column::F32(vec![1.0; 4])).expect("x");
        let mut bytes = Vec::new();
        ply.write_to(&mut bytes).expect("write");
        bytes.truncate(bytes.len() - 3);
        let e = Ply::read_from(&mut bytes.as_slice()).unwrap_err().to_string();
        assert!(e.contains("truncated"), "{e}");
        let ascii = b"ply\nformat ascii 1.0\nelement vertex 0\nend_header\n";
        let e = Ply::read_from(&mut ascii.as_slice()).unwrap_err().to_string();
        assert!(e.contains("ascii"), "{e}");
    }

    #[test]
    fn save_then_load_from_disk() {
        let dir = tempfile::tempdir().expect("tmp");
        let path = dir.path().join("a.ply");
        let mut ply = Ply::new(1);
        ply.add("temperature", Column::F32(vec![300.5])).expect("t");
        ply.save(&path).expect("save");
        let back = Ply::load(&path).expect("load");
        assert_eq!(back, ply);
    }
}
