//! TUM RGB-D dataset folders, extended with thermal and UV: a [`FrameSource`] and a writer.
//!
//! Layout: `rgb.txt` and `depth.txt` list `stamp path` lines (`#` comments; stamps in seconds);
//! colour images are PNG/JPEG, depth is a 16-bit PNG of [`DEPTH_UNITS_PER_M`] units per metre
//! (0 = no depth). `thermal.txt` + `thermal/` hold 16-bit PNG radiometric counts, `uv.txt` + `uv/`
//! 8- or 16-bit PNG intensities. Colour and depth are associated as TUM's `associate.py` does:
//! nearest stamps within [`ASSOCIATE_MAX_DIFF_S`], each frame used at most once.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use image::{DynamicImage, ImageBuffer, Luma, Rgb};

use crate::error::{Result, SensorError};
use crate::frames::{ColorFrame, DepthFrame, Image, SensorMessage, ThermalFrame, UvFrame};
use crate::source::FrameSource;
use crate::stamp::Stamp;

/// Depth PNG units per metre in the TUM RGB-D layout.
pub const DEPTH_UNITS_PER_M: f32 = 5000.0;
/// Largest colour-depth stamp difference that `associate.py` pairs, seconds.
pub const ASSOCIATE_MAX_DIFF_S: f64 = 0.02;

/// Which stream a list file describes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Stream {
    /// `rgb.txt`.
    Color,
    /// `depth.txt`.
    Depth,
    /// `thermal.txt`.
    Thermal,
    /// `uv.txt`.
    Uv,
}

impl Stream {
    /// All streams.
    pub const ALL: [Stream; 4] = [Stream::Color, Stream::Depth, Stream::Thermal, Stream::Uv];

    /// The list file's stem (`rgb`, `depth`, `thermal`, `uv`), also the image folder's name.
    pub fn name(self) -> &'static str {
        match self {
            Stream::Color => "rgb",
            Stream::Depth => "depth",
            Stream::Thermal => "thermal",
            Stream::Uv => "uv",
        }
    }
}

/// One line of a list file.
#[derive(Debug, Clone, PartialEq)]
pub struct Entry {
    /// Capture stamp.
    pub stamp: Stamp,
    /// The image file, relative to the dataset folder.
    pub path: PathBuf,
}

/// Parses a TUM stamp in seconds (`1305031102.175304`) exactly to nanoseconds.
pub fn parse_stamp(s: &str) -> Option<Stamp> {
    let (neg, s) = match s.strip_prefix('-') {
        Some(r) => (true, r),
        None => (false, s),
    };
    let (int, frac) = s.split_once('.').unwrap_or((s, ""));
    if int.is_empty() || !int.bytes().all(|b| b.is_ascii_digit()) || !frac.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    let secs: i64 = int.parse().ok()?;
    let mut ns: i64 = 0;
    for (i, b) in frac.bytes().take(9).enumerate() {
        ns += (b - b'0') as i64 * 10i64.pow(8 - i as u32);
    }
    let t = secs.checked_mul(1_000_000_000)?.checked_add(ns)?;
    Some(Stamp(if neg { -t } else { t }))
}

/// Formats a stamp as TUM does (seconds, 6 decimals).
pub fn format_stamp(s: Stamp) -> String {
    format!("{}.{:06}", s.0.div_euclid(1_000_000_000), s.0.rem_euclid(1_000_000_000) / 1000)
}

/// Reads a list file (`stamp path` lines); a missing file is `Ok(None)`.
pub fn read_list(dir: &Path, stream: Stream) -> Result<Option<Vec<Entry>>> {
    let file = dir.join(format!("{}.txt", stream.name()));
    let text = match fs::read_to_string(&file) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(SensorError::io(&file, e)),
    };
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let mut parts = line.split_whitespace();
        let (Some(t), Some(p)) = (parts.next(), parts.next()) else {
            return Err(SensorError::BadLog { path: file.clone(), reason: format!("line {}: expected `stamp path`", n + 1) });
        };
        let stamp = parse_stamp(t).ok_or_else(|| SensorError::BadLog {
            path: file.clone(),
            reason: format!("line {}: `{t}` is not a stamp in seconds", n + 1),
        })?;
        out.push(Entry { stamp, path: PathBuf::from(p) });
    }
    out.sort_by_key(|e| e.stamp);
    Ok(Some(out))
}

/// Pairs colour and depth entries as `associate.py`: candidate pairs within `max_diff_s`, taken
/// greedily by smallest difference, each entry at most once; returns (colour, depth) index pairs
/// sorted by colour stamp.
pub fn associate(color: &[Entry], depth: &[Entry], max_diff_s: f64) -> Vec<(usize, usize)> {
    let max_ns = (max_diff_s * 1e9) as i64;
    let mut cands = Vec::new();
    for (i, c) in color.iter().enumerate() {
        // Depth is sorted: only the window within max_diff can match.
        let lo = depth.partition_point(|d| d.stamp.0 < c.stamp.0 - max_ns);
        for (j, d) in depth.iter().enumerate().skip(lo) {
            let diff = (d.stamp.0 - c.stamp.0).abs();
            if d.stamp.0 > c.stamp.0 + max_ns {
                break;
            }
            cands.push((diff, i, j));
        }
    }
    cands.sort();
    let (mut used_c, mut used_d) = (vec![false; color.len()], vec![false; depth.len()]);
    let mut pairs = Vec::new();
    for (_, i, j) in cands {
        if !used_c[i] && !used_d[j] {
            used_c[i] = true;
            used_d[j] = true;
            pairs.push((i, j));
        }
    }
    pairs.sort();
    pairs
}

/// Frames of a dataset folder in stamp order, each image read only when it is yielded.
#[derive(Debug)]
pub struct DatasetSource {
    dir: PathBuf,
    kelvin_per_count: f64,
    queue: std::collections::VecDeque<(Stamp, Stream, PathBuf)>,
    unpaired_color: usize,
}

impl DatasetSource {
    /// Opens a dataset folder (needs `rgb.txt` and `depth.txt`; thermal and UV lists are optional);
    /// thermal counts are scaled by `thermal_kelvin_per_count` kelvin.
    pub fn open(dir: &Path, thermal_kelvin_per_count: f64) -> Result<Self> {
        let need = |s: Stream| -> Result<Vec<Entry>> {
            read_list(dir, s)?.ok_or_else(|| SensorError::BadLog {
                path: dir.to_owned(),
                reason: format!("no {}.txt: not a TUM RGB-D dataset folder", s.name()),
            })
        };
        let color = need(Stream::Color)?;
        let depth = need(Stream::Depth)?;
        let pairs = associate(&color, &depth, ASSOCIATE_MAX_DIFF_S);
        let mut items: Vec<(Stamp, Stream, PathBuf)> = Vec::new();
        for &(i, j) in &pairs {
            items.push((color[i].stamp, Stream::Color, color[i].path.clone()));
            items.push((depth[j].stamp, Stream::Depth, depth[j].path.clone()));
        }
        for s in [Stream::Thermal, Stream::Uv] {
            for e in read_list(dir, s)?.unwrap_or_default() {
                items.push((e.stamp, s, e.path));
            }
        }
        items.sort_by_key(|(t, s, _)| (*t, *s));
        Ok(DatasetSource {
            dir: dir.to_owned(),
            kelvin_per_count: thermal_kelvin_per_count,
            queue: items.into(),
            unpaired_color: color.len() - pairs.len(),
        })
    }

    /// Colour frames for which no depth frame lay within 20 ms (they are not yielded).
    pub fn unpaired_color(&self) -> usize {
        self.unpaired_color
    }

    fn load(&self, stamp: Stamp, stream: Stream, rel: &Path) -> Result<SensorMessage> {
        let path = self.dir.join(rel);
        let what = format!("{} @ {stamp}", path.display());
        let img = image::open(&path).map_err(|e| SensorError::BadMessage { what: what.clone(), reason: e.to_string() })?;
        let (w, h) = (img.width(), img.height());
        let wrong = |want: &str| SensorError::UnknownEncoding { what: what.clone(), encoding: format!("{:?} (want {want})", img.color()) };
        fn image<T>(w: u32, h: u32, data: Vec<T>, what: &str) -> Result<Image<T>> {
            Image::from_vec(w, h, data).ok_or_else(|| SensorError::BadMessage { what: what.to_owned(), reason: "pixel count".into() })
        }
        Ok(match stream {
            Stream::Color => {
                let rgb = img.to_rgb8();
                SensorMessage::Color(ColorFrame { stamp, image: image(w, h, rgb.pixels().map(|p| p.0).collect(), &what)? })
            }
            Stream::Depth => {
                let DynamicImage::ImageLuma16(d) = &img else { return Err(wrong("16-bit grey depth PNG")) };
                SensorMessage::Depth(DepthFrame {
                    stamp,
                    image: image(w, h, d.as_raw().iter().map(|&u| u as f32 / DEPTH_UNITS_PER_M).collect(), &what)?,
                })
            }
            Stream::Thermal => {
                let DynamicImage::ImageLuma16(t) = &img else {
                    return Err(SensorError::BadMessage {
                        what,
                        reason: format!("thermal image is {:?}: not radiometric; thermal/ needs 16-bit grey PNG counts", img.color()),
                    });
                };
                let k = self.kelvin_per_count;
                SensorMessage::Thermal(ThermalFrame {
                    stamp,
                    kelvin: image(w, h, t.as_raw().iter().map(|&c| (c as f64 * k) as f32).collect(), &what)?,
                })
            }
            Stream::Uv => match &img {
                DynamicImage::ImageLuma8(u) => {
                    SensorMessage::Uv(UvFrame { stamp, intensity: image(w, h, u.as_raw().iter().map(|&c| c as f32).collect(), &what)? })
                }
                DynamicImage::ImageLuma16(u) => {
                    SensorMessage::Uv(UvFrame { stamp, intensity: image(w, h, u.as_raw().iter().map(|&c| c as f32).collect(), &what)? })
                }
                _ => return Err(wrong("8- or 16-bit grey PNG")),
            },
        })
    }
}

impl FrameSource for DatasetSource {
    fn next_message(&mut self) -> Option<Result<SensorMessage>> {
        let (stamp, stream, rel) = self.queue.pop_front()?;
        Some(self.load(stamp, stream, &rel))
    }

    fn expected_frames(&self) -> Option<usize> {
        // Colour and depth images still queued, each RGB-D frame needing one of both.
        let count = |s: Stream| self.queue.iter().filter(|q| q.1 == s).count();
        Some(count(Stream::Color).min(count(Stream::Depth)))
    }
}

/// Writes frames as a dataset folder (16-bit PNG depth at 5000 per metre, thermal as counts).
#[derive(Debug)]
pub struct DatasetWriter {
    dir: PathBuf,
    kelvin_per_count: f64,
    lists: [Vec<String>; 4],
}

impl DatasetWriter {
    /// Creates (or reuses) the folder `dir`; thermal frames are stored as counts of
    /// `thermal_kelvin_per_count` kelvin.
    pub fn create(dir: &Path, thermal_kelvin_per_count: f64) -> Result<Self> {
        if !(thermal_kelvin_per_count.is_finite() && thermal_kelvin_per_count > 0.0) {
            return Err(SensorError::field(
                dir.display().to_string(),
                "thermal_kelvin_per_count",
                format!("{thermal_kelvin_per_count} is not a positive number"),
            ));
        }
        for s in Stream::ALL {
            let d = dir.join(s.name());
            fs::create_dir_all(&d).map_err(|e| SensorError::io(&d, e))?;
        }
        Ok(DatasetWriter { dir: dir.to_owned(), kelvin_per_count: thermal_kelvin_per_count, lists: Default::default() })
    }

    /// Writes one frame's PNG and remembers its list line.
    pub fn write(&mut self, msg: &SensorMessage) -> Result<()> {
        let u16px = |x: f64| if x.is_nan() { 0 } else { x.round().clamp(0.0, 65535.0) as u16 };
        let (stream, img): (Stream, DynamicImage) = match msg {
            SensorMessage::Color(f) => {
                let buf =
                    ImageBuffer::<Rgb<u8>, _>::from_raw(f.image.width, f.image.height, f.image.data.iter().flatten().copied().collect());
                (Stream::Color, buf.map(DynamicImage::ImageRgb8).ok_or_else(|| self.bad("colour frame size"))?)
            }
            SensorMessage::Depth(f) => {
                let px = f
                    .image
                    .data
                    .iter()
                    .map(|&z| if DepthFrame::is_valid(z) { u16px(z as f64 * DEPTH_UNITS_PER_M as f64) } else { 0 })
                    .collect();
                let buf = ImageBuffer::<Luma<u16>, _>::from_raw(f.image.width, f.image.height, px);
                (Stream::Depth, buf.map(DynamicImage::ImageLuma16).ok_or_else(|| self.bad("depth frame size"))?)
            }
            SensorMessage::Thermal(f) => {
                let px = f.kelvin.data.iter().map(|&k| u16px(k as f64 / self.kelvin_per_count)).collect();
                let buf = ImageBuffer::<Luma<u16>, _>::from_raw(f.kelvin.width, f.kelvin.height, px);
                (Stream::Thermal, buf.map(DynamicImage::ImageLuma16).ok_or_else(|| self.bad("thermal frame size"))?)
            }
            SensorMessage::Uv(f) => {
                let px = f.intensity.data.iter().map(|&v| u16px(v as f64)).collect();
                let buf = ImageBuffer::<Luma<u16>, _>::from_raw(f.intensity.width, f.intensity.height, px);
                (Stream::Uv, buf.map(DynamicImage::ImageLuma16).ok_or_else(|| self.bad("UV frame size"))?)
            }
        };
        let stamp = format_stamp(msg.stamp());
        let rel = format!("{}/{stamp}.png", stream.name());
        let path = self.dir.join(&rel);
        img.save_with_format(&path, image::ImageFormat::Png)
            .map_err(|e| SensorError::BadLog { path: path.clone(), reason: e.to_string() })?;
        self.lists[stream as usize].push(format!("{stamp} {rel}"));
        Ok(())
    }

    fn bad(&self, what: &str) -> SensorError {
        SensorError::BadLog { path: self.dir.clone(), reason: format!("{what} disagrees with its pixel count") }
    }

    /// Writes the list files (atomically; empty thermal/UV lists are not written).
    pub fn finish(self) -> Result<()> {
        for s in Stream::ALL {
            let lines = &self.lists[s as usize];
            if lines.is_empty() && matches!(s, Stream::Thermal | Stream::Uv) {
                continue;
            }
            let mut text = Vec::new();
            let _ = writeln!(text, "# {} images\n# timestamp filename", s.name());
            for l in lines {
                let _ = writeln!(text, "{l}");
            }
            crate::fsutil::write_atomic(&self.dir.join(format!("{}.txt", s.name())), &text)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn e(t: f64) -> Entry {
        Entry { stamp: Stamp::from_secs(t), path: PathBuf::new() }
    }

    #[test]
    fn stamps_parse_exactly() {
        assert_eq!(parse_stamp("1305031102.175304"), Some(Stamp(1_305_031_102_175_304_000)));
        assert_eq!(parse_stamp("12"), Some(Stamp(12_000_000_000)));
        assert_eq!(parse_stamp("1.x"), None);
        assert_eq!(format_stamp(Stamp(1_305_031_102_175_304_999)), "1305031102.175304");
    }

    #[test]
    fn association_is_greedy_nearest_within_20ms() {
        let c = [e(1.0), e(1.033), e(1.066), e(2.0)];
        let d = [e(1.030), e(1.040), e(1.07), e(2.5)];
        // 1.033-1.030 (3 ms) wins first; 1.0 has nothing within 20 ms; 1.066-1.07; 2.0 unmatched.
        assert_eq!(associate(&c, &d, 0.02), vec![(1, 0), (2, 2)]);
    }

    #[test]
    fn writer_and_source_round_trip() {
        let dir = tempfile::tempdir().expect("tempdir");
        let mut w = DatasetWriter::create(dir.path(), 0.01).expect("create");
        let t = Stamp(1_000_000_000_000);
        let msgs = vec![
            SensorMessage::Color(ColorFrame { stamp: t, image: Image::from_vec(2, 1, vec![[1, 2, 3], [4, 5, 6]]).expect("2x1") }),
            SensorMessage::Depth(DepthFrame {
                stamp: Stamp(t.0 + 5_000_000),
                image: Image::from_vec(2, 1, vec![1.2346, 0.0]).expect("2x1"),
            }),
            SensorMessage::Thermal(ThermalFrame {
                stamp: Stamp(t.0 + 6_000_000),
                kelvin: Image::from_vec(1, 1, vec![300.5]).expect("1x1"),
            }),
            SensorMessage::Uv(UvFrame { stamp: Stamp(t.0 + 7_000_000), intensity: Image::from_vec(1, 1, vec![812.0]).expect("1x1") }),
        ];
        for m in &msgs {
            w.write(m).expect("write");
        }
        w.finish().expect("finish");
        let mut src = DatasetSource::open(dir.path(), 0.01).expect("open");
        let mut got = Vec::new();
        while let Some(m) = src.next_message() {
            got.push(m.expect("frame"));
        }
        assert_eq!(got.len(), 4);
        assert_eq!(got[0], msgs[0]);
        let SensorMessage::Depth(d) = &got[1] else { panic!("depth second") };
        assert!((d.image.data[0] - 1.2346).abs() < 1e-4 && d.image.data[1] == 0.0);
        let SensorMessage::Thermal(th) = &got[2] else { panic!("thermal third") };
        assert!((th.kelvin.data[0] - 300.5).abs() < 1e-3);
        assert_eq!(got[3], msgs[3]);
    }

    #[test]
    fn missing_lists_and_bad_lines_are_named() {
        let dir = tempfile::tempdir().expect("tempdir");
        let e = DatasetSource::open(dir.path(), 0.01).expect_err("empty folder");
        assert!(e.to_string().contains("rgb.txt"), "{e}");
        fs::write(dir.path().join("rgb.txt"), "# c\nnot-a-stamp rgb/x.png\n").expect("write");
        fs::write(dir.path().join("depth.txt"), "").expect("write");
        let e = DatasetSource::open(dir.path(), 0.01).expect_err("bad line");
        assert!(e.to_string().contains("rgb.txt") && e.to_string().contains("line 2"), "{e}");
    }
}
