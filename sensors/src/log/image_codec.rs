//! `sensor_msgs/Image` <-> typed frames: colour (rgb8/bgr8), depth (16UC1 mm / 32FC1 m),
//! thermal (radiometric mono16 counts x kelvin per count) and UV (mono8/mono16 counts).

use super::ros_msgs::{Header, ImageMsg};
use crate::error::{Result, SensorError};
use crate::frames::{ColorFrame, DepthFrame, Image, ThermalFrame, UvFrame};

/// Millimetres per metre of a 16UC1 depth image (the ROS convention).
pub const DEPTH_MM_PER_M: f32 = 1000.0;

fn bad(what: &str, reason: impl Into<String>) -> SensorError {
    SensorError::BadMessage { what: what.to_owned(), reason: reason.into() }
}

fn unknown(what: &str, encoding: &str) -> SensorError {
    SensorError::UnknownEncoding { what: what.to_owned(), encoding: encoding.to_owned() }
}

/// Checks `step` and the data length for `bytes_per_pixel`; returns the row length in bytes.
fn check_layout(msg: &ImageMsg, what: &str, bytes_per_pixel: usize) -> Result<usize> {
    let row = msg.width as usize * bytes_per_pixel;
    let step = msg.step as usize;
    if msg.width == 0 || msg.height == 0 {
        return Err(bad(what, format!("empty image {}x{}", msg.width, msg.height)));
    }
    if step < row {
        return Err(bad(what, format!("step {step} is shorter than a row of {} {} pixels ({row} bytes)", msg.width, msg.encoding)));
    }
    let need = step.checked_mul(msg.height as usize).ok_or_else(|| bad(what, "step x height overflows"))?;
    if msg.data.len() < need {
        return Err(bad(what, format!("data has {} bytes, step {step} x height {} needs {need}", msg.data.len(), msg.height)));
    }
    Ok(step)
}

fn rows<'a>(msg: &'a ImageMsg, step: usize, bpp: usize) -> impl Iterator<Item = &'a [u8]> + 'a {
    let row = msg.width as usize * bpp;
    msg.data.chunks(step).take(msg.height as usize).map(move |r| &r[..row])
}

fn u16_pixels(msg: &ImageMsg, what: &str) -> Result<Vec<u16>> {
    let step = check_layout(msg, what, 2)?;
    let be = msg.is_bigendian != 0;
    let mut out = Vec::with_capacity(msg.width as usize * msg.height as usize);
    for r in rows(msg, step, 2) {
        out.extend(r.chunks_exact(2).map(|p| if be { u16::from_be_bytes([p[0], p[1]]) } else { u16::from_le_bytes([p[0], p[1]]) }));
    }
    Ok(out)
}

fn u8_pixels(msg: &ImageMsg, what: &str) -> Result<Vec<u8>> {
    let step = check_layout(msg, what, 1)?;
    let mut out = Vec::with_capacity(msg.width as usize * msg.height as usize);
    for r in rows(msg, step, 1) {
        out.extend_from_slice(r);
    }
    Ok(out)
}

fn image<T>(msg: &ImageMsg, what: &str, data: Vec<T>) -> Result<Image<T>> {
    Image::from_vec(msg.width, msg.height, data).ok_or_else(|| bad(what, "pixel count disagrees with width x height"))
}

/// A colour frame from an `rgb8` or `bgr8` image; `what` names the topic and stamp in errors.
pub fn decode_color(msg: &ImageMsg, what: &str) -> Result<ColorFrame> {
    let swap = match msg.encoding.as_str() {
        "rgb8" => false,
        "bgr8" => true,
        e => return Err(unknown(what, e)),
    };
    let step = check_layout(msg, what, 3)?;
    let w = msg.width as usize;
    let mut px = vec![[0u8; 3]; w * msg.height as usize];
    // One loop per byte order, over exact row chunks, so that each is a plain (vectorised) copy.
    for (out, r) in px.chunks_exact_mut(w).zip(rows(msg, step, 3)) {
        if swap {
            for (o, p) in out.iter_mut().zip(r.chunks_exact(3)) {
                *o = [p[2], p[1], p[0]];
            }
        } else {
            for (o, p) in out.iter_mut().zip(r.chunks_exact(3)) {
                *o = [p[0], p[1], p[2]];
            }
        }
    }
    Ok(ColorFrame { stamp: msg.header.stamp, image: image(msg, what, px)? })
}

/// A depth frame in metres from `16UC1` (millimetres) or `32FC1` (metres); 0, NaN or negative
/// depth becomes 0 (no depth).
pub fn decode_depth(msg: &ImageMsg, what: &str) -> Result<DepthFrame> {
    let metres: Vec<f32> = match msg.encoding.as_str() {
        "16UC1" | "mono16" => {
            let step = check_layout(msg, what, 2)?;
            let be = msg.is_bigendian != 0;
            let w = msg.width as usize;
            let mut out = vec![0f32; w * msg.height as usize];
            for (o, r) in out.chunks_exact_mut(w).zip(rows(msg, step, 2)) {
                let mm = |p: &[u8]| if be { u16::from_be_bytes([p[0], p[1]]) } else { u16::from_le_bytes([p[0], p[1]]) };
                for (z, p) in o.iter_mut().zip(r.chunks_exact(2)) {
                    *z = mm(p) as f32 / DEPTH_MM_PER_M;
                }
            }
            out
        }
        "32FC1" => {
            let step = check_layout(msg, what, 4)?;
            let be = msg.is_bigendian != 0;
            let mut out = Vec::with_capacity(msg.width as usize * msg.height as usize);
            for r in rows(msg, step, 4) {
                out.extend(r.chunks_exact(4).map(|p| {
                    let b = [p[0], p[1], p[2], p[3]];
                    let z = if be { f32::from_be_bytes(b) } else { f32::from_le_bytes(b) };
                    if DepthFrame::is_valid(z) {
                        z
                    } else {
                        0.0
                    }
                }));
            }
            out
        }
        e => return Err(unknown(what, e)),
    };
    Ok(DepthFrame { stamp: msg.header.stamp, image: image(msg, what, metres)? })
}

/// A thermal frame in kelvin from radiometric `mono16`/`16UC1` counts x `kelvin_per_count`.
/// `mono8` is refused: an 8-bit thermal image is a colour-mapped picture, not a temperature.
pub fn decode_thermal(msg: &ImageMsg, what: &str, kelvin_per_count: f64) -> Result<ThermalFrame> {
    match msg.encoding.as_str() {
        "mono16" | "16UC1" => {}
        "mono8" | "8UC1" => {
            return Err(bad(
                what,
                "thermal image is mono8: not radiometric (an AGC picture, not temperatures); record the Lepton in radiometric mono16 mode",
            ))
        }
        e => return Err(unknown(what, e)),
    }
    if !(kelvin_per_count.is_finite() && kelvin_per_count > 0.0) {
        return Err(bad(what, format!("thermal_kelvin_per_count {kelvin_per_count} is not a positive number")));
    }
    let k = u16_pixels(msg, what)?.into_iter().map(|c| (c as f64 * kelvin_per_count) as f32).collect();
    Ok(ThermalFrame { stamp: msg.header.stamp, kelvin: image(msg, what, k)? })
}

/// A UV frame (intensity in counts) from `mono8` or `mono16`.
pub fn decode_uv(msg: &ImageMsg, what: &str) -> Result<UvFrame> {
    let v: Vec<f32> = match msg.encoding.as_str() {
        "mono8" | "8UC1" => u8_pixels(msg, what)?.into_iter().map(f32::from).collect(),
        "mono16" | "16UC1" => u16_pixels(msg, what)?.into_iter().map(f32::from).collect(),
        e => return Err(unknown(what, e)),
    };
    Ok(UvFrame { stamp: msg.header.stamp, intensity: image(msg, what, v)? })
}

fn mono16_msg(header: Header, width: u32, height: u32, encoding: &str, px: impl Iterator<Item = u16>) -> ImageMsg {
    let mut data = Vec::with_capacity(width as usize * height as usize * 2);
    for p in px {
        data.extend_from_slice(&p.to_le_bytes());
    }
    ImageMsg { header, height, width, encoding: encoding.into(), is_bigendian: 0, step: width * 2, data }
}

fn to_u16(x: f64) -> u16 {
    if x.is_nan() {
        0
    } else {
        x.round().clamp(0.0, u16::MAX as f64) as u16
    }
}

/// An `rgb8` image of a colour frame.
pub fn encode_color(f: &ColorFrame, frame_id: &str) -> ImageMsg {
    let (w, h) = (f.image.width, f.image.height);
    ImageMsg {
        header: Header { stamp: f.stamp, frame_id: frame_id.into() },
        height: h,
        width: w,
        encoding: "rgb8".into(),
        is_bigendian: 0,
        step: w * 3,
        data: f.image.data.iter().flatten().copied().collect(),
    }
}

/// A `16UC1` image (millimetres, rounded; no depth = 0) of a depth frame.
pub fn encode_depth(f: &DepthFrame, frame_id: &str) -> ImageMsg {
    let px = f.image.data.iter().map(|&z| if DepthFrame::is_valid(z) { to_u16(z as f64 * DEPTH_MM_PER_M as f64) } else { 0 });
    mono16_msg(Header { stamp: f.stamp, frame_id: frame_id.into() }, f.image.width, f.image.height, "16UC1", px)
}

/// A radiometric `mono16` image (kelvin / `kelvin_per_count`, rounded, clamped) of a thermal frame.
pub fn encode_thermal(f: &ThermalFrame, frame_id: &str, kelvin_per_count: f64) -> ImageMsg {
    let px = f.kelvin.data.iter().map(|&k| to_u16(k as f64 / kelvin_per_count));
    mono16_msg(Header { stamp: f.stamp, frame_id: frame_id.into() }, f.kelvin.width, f.kelvin.height, "mono16", px)
}

/// A `mono16` image (counts rounded, clamped to 0..65535) of a UV frame.
pub fn encode_uv(f: &UvFrame, frame_id: &str) -> ImageMsg {
    let px = f.intensity.data.iter().map(|&v| to_u16(v as f64));
    mono16_msg(Header { stamp: f.stamp, frame_id: frame_id.into() }, f.intensity.width, f.intensity.height, "mono16", px)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stamp::Stamp;

    #[test]
    fn color_bgr_is_swapped_and_round_trips() {
        let f = ColorFrame { stamp: Stamp(3), image: Image::from_vec(2, 1, vec![[1, 2, 3], [4, 5, 6]]).expect("2x1") };
        let m = encode_color(&f, "rgb_optical_frame");
        assert_eq!(decode_color(&m, "t").expect("rgb8"), f);
        let mut bgr = m.clone();
        bgr.encoding = "bgr8".into();
        assert_eq!(decode_color(&bgr, "t").expect("bgr8").image.data[0], [3, 2, 1]);
    }

    #[test]
    fn depth_16uc1_and_32fc1() {
        let f = DepthFrame { stamp: Stamp(1), image: Image::from_vec(3, 1, vec![1.2344, 0.0, 65.6]).expect("3x1") };
        let m = encode_depth(&f, "rgb_optical_frame");
        let d = decode_depth(&m, "t").expect("16UC1");
        assert_eq!(d.image.data, vec![1.234, 0.0, 65.535]);
        let vals = [1.5f32, f32::NAN, -2.0, 0.25];
        let m32 = ImageMsg {
            header: Header::default(),
            height: 1,
            width: 4,
            encoding: "32FC1".into(),
            is_bigendian: 0,
            step: 16,
            data: vals.iter().flat_map(|v| v.to_le_bytes()).collect(),
        };
        assert_eq!(decode_depth(&m32, "t").expect("32FC1").image.data, vec![1.5, 0.0, 0.0, 0.25]);
    }

    #[test]
    fn thermal_counts_and_mono8_refused() {
        let f = ThermalFrame { stamp: Stamp(1), kelvin: Image::from_vec(2, 1, vec![300.004, 1000.0]).expect("2x1") };
        let m = encode_thermal(&f, "thermal_optical_frame", 0.01);
        assert_eq!(&m.data[..2], &30000u16.to_le_bytes());
        assert_eq!(&m.data[2..], &u16::MAX.to_le_bytes()); // clamped
        let back = decode_thermal(&m, "t", 0.01).expect("mono16");
        assert!((back.kelvin.data[0] - 300.0).abs() < 1e-3);
        let mut m8 = m.clone();
        m8.encoding = "mono8".into();
        let e = decode_thermal(&m8, "/thermal/image_raw @ 1.0", 0.01).expect_err("mono8");
        assert!(e.to_string().contains("/thermal/image_raw @ 1.0") && e.to_string().contains("radiometric"), "{e}");
    }

    #[test]
    fn uv_mono8_and_big_endian_mono16_with_padding() {
        let m = ImageMsg {
            header: Header::default(),
            height: 2,
            width: 1,
            encoding: "mono16".into(),
            is_bigendian: 1,
            step: 4, // 2 bytes of row padding
            data: vec![0x01, 0x02, 9, 9, 0x00, 0x05, 9, 9],
        };
        assert_eq!(decode_uv(&m, "t").expect("mono16").intensity.data, vec![258.0, 5.0]);
        let m8 = ImageMsg { encoding: "mono8".into(), is_bigendian: 0, step: 1, data: vec![7, 200], ..m.clone() };
        assert_eq!(decode_uv(&m8, "t").expect("mono8").intensity.data, vec![7.0, 200.0]);
    }

    #[test]
    fn bad_layouts_name_the_topic() {
        let m = ImageMsg {
            header: Header::default(),
            height: 2,
            width: 2,
            encoding: "rgb8".into(),
            is_bigendian: 0,
            step: 6,
            data: vec![0; 11],
        };
        let e = decode_color(&m, "/camera/color/image_raw @ 2.5").expect_err("short");
        assert!(matches!(e, SensorError::BadMessage { .. }) && e.to_string().contains("/camera/color/image_raw @ 2.5"));
        let m = ImageMsg { step: 5, data: vec![0; 12], ..m };
        assert!(decode_color(&m, "t").is_err());
        let m = ImageMsg { encoding: "yuv422".into(), ..m };
        assert!(matches!(decode_color(&m, "t"), Err(SensorError::UnknownEncoding { .. })));
    }
}
