//! ROS 2 `sensor_msgs/msg/Image` and `sensor_msgs/msg/CameraInfo` (with `std_msgs/Header`,
//! `builtin_interfaces/Time`, `sensor_msgs/RegionOfInterest`): CDR encode/decode, byte-identical
//! to the ROS 2 Python tooling, and their `ros2msg` schema texts for MCAP.

use super::cdr::{CdrError, CdrReader, CdrWriter};
use crate::stamp::Stamp;

/// Schema name of the image message.
pub const IMAGE_SCHEMA_NAME: &str = "sensor_msgs/msg/Image";
/// Schema name of the camera-info message.
pub const CAMERA_INFO_SCHEMA_NAME: &str = "sensor_msgs/msg/CameraInfo";

const SEPARATOR: &str = "================================================================================";

const TIME_MSG: &str = "int32 sec\nuint32 nanosec\n";
const HEADER_MSG: &str = "builtin_interfaces/Time stamp\nstring frame_id\n";
const ROI_MSG: &str = "uint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\nbool do_rectify\n";

/// The `ros2msg` schema text of `sensor_msgs/msg/Image` (dependencies after 80 `=` lines).
pub fn image_schema() -> String {
    format!(
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\nuint8 is_bigendian\nuint32 step\nuint8[] data\n\
         {SEPARATOR}\nMSG: std_msgs/Header\n{HEADER_MSG}{SEPARATOR}\nMSG: builtin_interfaces/Time\n{TIME_MSG}"
    )
}

/// The `ros2msg` schema text of `sensor_msgs/msg/CameraInfo` (dependencies after 80 `=` lines).
pub fn camera_info_schema() -> String {
    format!(
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\nfloat64[] d\nfloat64[9] k\nfloat64[9] r\nfloat64[12] p\n\
         uint32 binning_x\nuint32 binning_y\nsensor_msgs/RegionOfInterest roi\n\
         {SEPARATOR}\nMSG: std_msgs/Header\n{HEADER_MSG}{SEPARATOR}\nMSG: builtin_interfaces/Time\n{TIME_MSG}\
         {SEPARATOR}\nMSG: sensor_msgs/RegionOfInterest\n{ROI_MSG}"
    )
}

/// `std_msgs/Header`: capture stamp and coordinate frame.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Header {
    /// Capture stamp (`builtin_interfaces/Time`, nanoseconds since the epoch).
    pub stamp: Stamp,
    /// Coordinate frame, e.g. `rgb_optical_frame`.
    pub frame_id: String,
}

impl Header {
    fn encode(&self, w: &mut CdrWriter) {
        let (sec, nanosec) = self.stamp.to_ros();
        w.i32(sec);
        w.u32(nanosec);
        w.string(&self.frame_id);
    }

    fn decode(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        let sec = r.i32("header.stamp.sec")?;
        let nanosec = r.u32("header.stamp.nanosec")?;
        let frame_id = r.string("header.frame_id")?;
        Ok(Header { stamp: Stamp::from_ros(sec, nanosec), frame_id })
    }
}

/// `sensor_msgs/msg/Image`: an uncompressed image.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct ImageMsg {
    /// Stamp and frame.
    pub header: Header,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// Pixel encoding (`rgb8`, `16UC1`, ...).
    pub encoding: String,
    /// Non-zero if multi-byte pixels are big-endian.
    pub is_bigendian: u8,
    /// Row length in bytes.
    pub step: u32,
    /// Pixel bytes, `step * height` of them.
    pub data: Vec<u8>,
}

impl ImageMsg {
    /// CDR payload (with encapsulation header).
    pub fn encode(&self) -> Vec<u8> {
        let mut w = CdrWriter::with_capacity(self.data.len() + 64 + self.encoding.len() + self.header.frame_id.len());
        self.header.encode(&mut w);
        w.u32(self.height);
        w.u32(self.width);
        w.string(&self.encoding);
        w.u8(self.is_bigendian);
        w.u32(self.step);
        w.bytes(&self.data);
        w.into_bytes()
    }

    /// Decodes a CDR payload; never panics on garbage.
    pub fn decode(payload: &[u8]) -> Result<Self, CdrError> {
        let mut r = CdrReader::new(payload)?;
        let header = Header::decode(&mut r)?;
        Ok(ImageMsg {
            header,
            height: r.u32("height")?,
            width: r.u32("width")?,
            encoding: r.string("encoding")?,
            is_bigendian: r.u8("is_bigendian")?,
            step: r.u32("step")?,
            data: r.bytes("data")?.to_vec(),
        })
    }
}

/// An image message's header, size and encoding, without its pixels.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct ImageMeta {
    /// Stamp and frame.
    pub header: Header,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// Pixel encoding.
    pub encoding: String,
    /// Row length in bytes.
    pub step: u32,
    /// Bytes of pixel data present.
    pub data_len: usize,
}

impl ImageMeta {
    /// Decodes everything but the pixels (which are only measured); never panics on garbage.
    pub fn decode(payload: &[u8]) -> Result<Self, CdrError> {
        let mut r = CdrReader::new(payload)?;
        let header = Header::decode(&mut r)?;
        let height = r.u32("height")?;
        let width = r.u32("width")?;
        let encoding = r.string("encoding")?;
        r.u8("is_bigendian")?;
        let step = r.u32("step")?;
        let data_len = r.bytes("data")?.len();
        Ok(ImageMeta { header, height, width, encoding, step, data_len })
    }
}

/// `sensor_msgs/RegionOfInterest`.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct RegionOfInterest {
    /// Leftmost pixel column.
    pub x_offset: u32,
    /// Topmost pixel row.
    pub y_offset: u32,
    /// Rows (0 = full image).
    pub height: u32,
    /// Columns (0 = full image).
    pub width: u32,
    /// Whether a sub-window is to be rectified.
    pub do_rectify: bool,
}

/// `sensor_msgs/msg/CameraInfo`: intrinsics of a camera.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CameraInfoMsg {
    /// Stamp and frame.
    pub header: Header,
    /// Image rows.
    pub height: u32,
    /// Image columns.
    pub width: u32,
    /// `plumb_bob` (k1 k2 p1 p2 k3) for this rig.
    pub distortion_model: String,
    /// Distortion coefficients.
    pub d: Vec<f64>,
    /// Camera matrix, row-major 3x3 (pixels).
    pub k: [f64; 9],
    /// Rectification rotation, row-major 3x3.
    pub r: [f64; 9],
    /// Projection matrix, row-major 3x4 (pixels).
    pub p: [f64; 12],
    /// Horizontal binning (0 or 1 = none).
    pub binning_x: u32,
    /// Vertical binning (0 or 1 = none).
    pub binning_y: u32,
    /// Region of interest.
    pub roi: RegionOfInterest,
}

impl CameraInfoMsg {
    /// CDR payload (with encapsulation header).
    pub fn encode(&self) -> Vec<u8> {
        let mut w = CdrWriter::with_capacity(512);
        self.header.encode(&mut w);
        w.u32(self.height);
        w.u32(self.width);
        w.string(&self.distortion_model);
        w.f64_seq(&self.d);
        w.f64_array(&self.k);
        w.f64_array(&self.r);
        w.f64_array(&self.p);
        w.u32(self.binning_x);
        w.u32(self.binning_y);
        w.u32(self.roi.x_offset);
        w.u32(self.roi.y_offset);
        w.u32(self.roi.height);
        w.u32(self.roi.width);
        w.u8(self.roi.do_rectify as u8);
        w.into_bytes()
    }

    /// Decodes a CDR payload; never panics on garbage.
    pub fn decode(payload: &[u8]) -> Result<Self, CdrError> {
        let mut r = CdrReader::new(payload)?;
        let header = Header::decode(&mut r)?;
        Ok(CameraInfoMsg {
            header,
            height: r.u32("height")?,
            width: r.u32("width")?,
            distortion_model: r.string("distortion_model")?,
            d: r.f64_seq("d")?,
            k: r.f64_array("k")?,
            r: r.f64_array("r")?,
            p: r.f64_array("p")?,
            binning_x: r.u32("binning_x")?,
            binning_y: r.u32("binning_y")?,
            roi: RegionOfInterest {
                x_offset: r.u32("roi.x_offset")?,
                y_offset: r.u32("roi.y_offset")?,
                height: r.u32("roi.height")?,
                width: r.u32("roi.width")?,
                do_rectify: r.u8("roi.do_rectify")? != 0,
            },
        })
    }

    /// The camera-info of a pinhole camera (plumb_bob, identity R, P = [K | 0]).
    pub fn from_camera(cam: &crate::camera::PinholeCamera, header: Header) -> Self {
        CameraInfoMsg {
            header,
            height: cam.height,
            width: cam.width,
            distortion_model: "plumb_bob".into(),
            d: cam.distortion.to_vec(),
            k: [cam.fx, 0.0, cam.cx, 0.0, cam.fy, cam.cy, 0.0, 0.0, 1.0],
            r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            p: [cam.fx, 0.0, cam.cx, 0.0, 0.0, cam.fy, cam.cy, 0.0, 0.0, 0.0, 1.0, 0.0],
            binning_x: 0,
            binning_y: 0,
            roi: RegionOfInterest::default(),
        }
    }

    /// The pinhole camera this message describes (plumb_bob or no distortion; up to 5 coefficients).
    pub fn to_camera(&self) -> Result<crate::camera::PinholeCamera, String> {
        let model = self.distortion_model.as_str();
        if !(model.is_empty() || model == "plumb_bob" || model == "rational_polynomial" && self.d.iter().skip(5).all(|&x| x == 0.0)) {
            return Err(format!("distortion_model `{model}` is not plumb_bob"));
        }
        if self.d.len() > 5 && self.d.iter().skip(5).any(|&x| x != 0.0) {
            return Err(format!("{} distortion coefficients; plumb_bob has 5", self.d.len()));
        }
        let mut dist = [0.0; 5];
        for (o, &v) in dist.iter_mut().zip(&self.d) {
            *o = v;
        }
        let (fx, fy, cx, cy) = (self.k[0], self.k[4], self.k[2], self.k[5]);
        if !(fx > 0.0 && fy > 0.0 && cx.is_finite() && cy.is_finite()) {
            return Err(format!("camera matrix k has fx {fx}, fy {fy}: not a calibrated camera"));
        }
        Ok(crate::camera::PinholeCamera::ideal(self.width, self.height, fx, fy, cx, cy).with_distortion(dist))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample_image() -> ImageMsg {
        ImageMsg {
            header: Header { stamp: Stamp(1_341_841_278_842_700_000), frame_id: "rgb_optical_frame".into() },
            height: 2,
            width: 3,
            encoding: "rgb8".into(),
            is_bigendian: 0,
            step: 9,
            data: (0..18).collect(),
        }
    }

    #[test]
    fn image_round_trip_and_layout() {
        let m = sample_image();
        let b = m.encode();
        assert_eq!(&b[..4], &[0, 1, 0, 0]);
        // sec, nanosec, frame_id (4 + 18), pad 2, h, w, encoding (4 + 5), is_bigendian, pad 2, step, count, data
        let expected_len = 4 + 4 + 4 + 4 + 18 + 2 + 4 + 4 + 4 + 5 + 1 + 2 + 4 + 4 + 18;
        assert_eq!(b.len(), expected_len);
        assert_eq!(ImageMsg::decode(&b), Ok(m));
    }

    #[test]
    fn camera_info_round_trip_and_alignment() {
        let cam = crate::camera::PinholeCamera::ideal(160, 120, 100.0, 101.0, 80.0, 60.0).with_distortion([-0.1, 0.01, 0.001, -0.002, 0.0]);
        let m = CameraInfoMsg::from_camera(&cam, Header { stamp: Stamp(5), frame_id: "thermal_optical_frame".into() });
        let b = m.encode();
        let back = CameraInfoMsg::decode(&b).expect("decode");
        assert_eq!(back, m);
        assert_eq!(back.to_camera().expect("camera"), cam);
        // header: 4+4+(4+22) = 34 -> h at 36, w 40, model "plumb_bob" 4+10 = 44..58, d count at 60,
        // first double aligned to 8 -> 64 (relative offsets).
        let rel = |abs: usize| abs + 4;
        assert_eq!(&b[rel(60)..rel(64)], &5u32.to_le_bytes());
        assert_eq!(&b[rel(64)..rel(72)], &(-0.1f64).to_le_bytes());
    }

    #[test]
    fn truncated_payloads_are_errors() {
        let b = sample_image().encode();
        for n in 0..b.len() {
            assert!(ImageMsg::decode(&b[..n]).is_err(), "prefix {n} decoded");
        }
        let c = CameraInfoMsg::default().encode();
        for n in 0..c.len() {
            assert!(CameraInfoMsg::decode(&c[..n]).is_err(), "prefix {n} decoded");
        }
    }

    #[test]
    fn schemas_list_dependencies() {
        let s = camera_info_schema();
        assert!(s.contains(&format!("\n{}\nMSG: sensor_msgs/RegionOfInterest\n", "=".repeat(80))));
        assert!(image_schema().contains("MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"));
    }
}
