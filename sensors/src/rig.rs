//! The rig: the RGB-D reference camera and the thermal and UV cameras mounted beside it.
//!
//! The rig file is JSON with a fixed schema that other tools read:
//! `{"reference": "rgb", "cameras": {"rgb": {...}, "thermal": {..., "cam_from_rgb": 4x4}, "uv": {...}},
//!   "thermal_kelvin_per_count": 0.01}`. `cam_from_rgb` maps points in the RGB frame into the
//! camera's frame (`p_cam = cam_from_rgb * p_rgb`, the paper's C^uv_rgb), row-major, metres.
//! Extra fields (uncertainties, RMS, provenance) survive a load/save round trip.

use std::path::Path;

use nalgebra::{Isometry3, Matrix3, Matrix4, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde_json::{json, Map, Value};

use crate::camera::PinholeCamera;
use crate::error::{Result, SensorError};

/// Largest |R Rᵀ - I| entry accepted for a rotation in a rig file.
const ORTHONORMAL_TOL: f64 = 1e-4;

/// The three spectra of the rig.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Spectrum {
    /// The colour camera of the RGB-D sensor (the reference frame; depth is aligned to it).
    Rgb,
    /// The radiometric long-wave infrared camera.
    Thermal,
    /// The UV camera.
    Uv,
}

impl Spectrum {
    /// All spectra, reference first.
    pub const ALL: [Spectrum; 3] = [Spectrum::Rgb, Spectrum::Thermal, Spectrum::Uv];

    /// The name used in rig files and folders (`rgb`, `thermal`, `uv`).
    pub fn name(self) -> &'static str {
        match self {
            Spectrum::Rgb => "rgb",
            Spectrum::Thermal => "thermal",
            Spectrum::Uv => "uv",
        }
    }
}

impl std::fmt::Display for Spectrum {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// One camera of the rig: its intrinsics and where it sits relative to the RGB camera.
#[derive(Debug, Clone, PartialEq)]
pub struct RigCamera {
    /// Intrinsics and distortion.
    pub camera: PinholeCamera,
    /// Maps points in the RGB frame into this camera's frame (identity for the RGB camera).
    pub cam_from_rgb: Isometry3<f64>,
    /// Extra fields of this camera's JSON object, kept as they were (uncertainties, RMS, ...).
    pub extra: Map<String, Value>,
}

impl RigCamera {
    /// A camera at `cam_from_rgb` with no extra fields.
    pub fn new(camera: PinholeCamera, cam_from_rgb: Isometry3<f64>) -> Self {
        RigCamera { camera, cam_from_rgb, extra: Map::new() }
    }
}

/// The multispectral rig: RGB (reference) plus optional thermal and UV cameras.
#[derive(Debug, Clone, PartialEq)]
pub struct Rig {
    /// The colour camera; depth is aligned to it; its frame is the rig's frame.
    pub rgb: RigCamera,
    /// The thermal camera, if the rig has one.
    pub thermal: Option<RigCamera>,
    /// The UV camera, if the rig has one.
    pub uv: Option<RigCamera>,
    /// Kelvin per radiometric count of the thermal camera (FLIR Lepton TLinear: 0.01).
    pub thermal_kelvin_per_count: f64,
    /// Extra top-level fields, kept as they were (provenance, ...).
    pub extra: Map<String, Value>,
}

/// Kelvin per count of a FLIR Lepton 3.5 in TLinear high-resolution mode.
pub const LEPTON_KELVIN_PER_COUNT: f64 = 0.01;

impl Rig {
    /// A rig of just an RGB-D camera.
    pub fn rgbd_only(rgb: PinholeCamera) -> Self {
        Rig {
            rgb: RigCamera::new(rgb, Isometry3::identity()),
            thermal: None,
            uv: None,
            thermal_kelvin_per_count: LEPTON_KELVIN_PER_COUNT,
            extra: Map::new(),
        }
    }

    /// The camera of a spectrum, if the rig has it.
    pub fn camera(&self, s: Spectrum) -> Option<&RigCamera> {
        match s {
            Spectrum::Rgb => Some(&self.rgb),
            Spectrum::Thermal => self.thermal.as_ref(),
            Spectrum::Uv => self.uv.as_ref(),
        }
    }

    /// Mutable access to the camera of a spectrum.
    pub fn camera_mut(&mut self, s: Spectrum) -> Option<&mut RigCamera> {
        match s {
            Spectrum::Rgb => Some(&mut self.rgb),
            Spectrum::Thermal => self.thermal.as_mut(),
            Spectrum::Uv => self.uv.as_mut(),
        }
    }

    /// Reads and validates a rig JSON file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| SensorError::io(path, e))?;
        Self::from_json_str(&text, &path.display().to_string())
    }

    /// Writes the rig JSON file atomically (temporary file, then rename).
    pub fn save(&self, path: &Path) -> Result<()> {
        let text = serde_json::to_string_pretty(&self.to_json()).expect("a rig always serialises");
        crate::fsutil::write_atomic(path, text.as_bytes())
    }

    /// Parses and validates rig JSON; `file` names the source in errors.
    pub fn from_json_str(text: &str, file: &str) -> Result<Self> {
        let v: Value = serde_json::from_str(text).map_err(|e| SensorError::BadJson { file: file.into(), reason: e.to_string() })?;
        Self::from_json(&v, file)
    }

    /// Builds and validates a rig from a parsed JSON value; `file` names the source in errors.
    pub fn from_json(v: &Value, file: &str) -> Result<Self> {
        let root = obj(v, file, "<root>")?;
        if let Some(r) = root.get("reference") {
            if r.as_str() != Some("rgb") {
                return Err(SensorError::field(file, "reference", format!("must be \"rgb\", got {r}")));
            }
        }
        let cams = obj(req(root, file, "", "cameras")?, file, "cameras")?;
        for k in cams.keys() {
            if !["rgb", "thermal", "uv"].contains(&k.as_str()) {
                return Err(SensorError::field(file, format!("cameras.{k}"), "unknown camera (expected rgb, thermal, uv)"));
            }
        }
        let rgb = parse_camera(req(cams, file, "cameras", "rgb")?, file, "cameras.rgb", false)?;
        let thermal = cams.get("thermal").map(|c| parse_camera(c, file, "cameras.thermal", true)).transpose()?;
        let uv = cams.get("uv").map(|c| parse_camera(c, file, "cameras.uv", true)).transpose()?;
        let thermal_kelvin_per_count = match root.get("thermal_kelvin_per_count") {
            Some(x) => num(x, file, "thermal_kelvin_per_count")?,
            None if thermal.is_some() => {
                return Err(SensorError::field(file, "thermal_kelvin_per_count", "missing (needed with a thermal camera)"))
            }
            None => LEPTON_KELVIN_PER_COUNT,
        };
        if !(thermal_kelvin_per_count > 0.0 && thermal_kelvin_per_count.is_finite()) {
            return Err(SensorError::field(file, "thermal_kelvin_per_count", format!("must be positive, got {thermal_kelvin_per_count}")));
        }
        let extra = root
            .iter()
            .filter(|(k, _)| !["reference", "cameras", "thermal_kelvin_per_count"].contains(&k.as_str()))
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect();
        Ok(Rig { rgb, thermal, uv, thermal_kelvin_per_count, extra })
    }

    /// The rig as its JSON document.
    pub fn to_json(&self) -> Value {
        let mut cams = Map::new();
        for s in Spectrum::ALL {
            if let Some(c) = self.camera(s) {
                cams.insert(s.name().into(), camera_json(c, s != Spectrum::Rgb));
            }
        }
        let mut root = Map::new();
        root.insert("reference".into(), json!("rgb"));
        root.insert("cameras".into(), Value::Object(cams));
        root.insert("thermal_kelvin_per_count".into(), json!(self.thermal_kelvin_per_count));
        for (k, v) in &self.extra {
            root.insert(k.clone(), v.clone());
        }
        Value::Object(root)
    }

    /// OpenCV FileStorage YAML for one camera: `camera_matrix`, `distortion_coefficients`, and
    /// `R`, `T` (cam_from_rgb, as `cv::stereoCalibrate` returns them with RGB as the first camera).
    pub fn opencv_yaml(&self, s: Spectrum) -> Option<String> {
        let c = self.camera(s)?;
        let k = &c.camera;
        let r = c.cam_from_rgb.rotation.to_rotation_matrix();
        let t = c.cam_from_rgb.translation.vector;
        let mat = |name: &str, rows: usize, cols: usize, data: &[f64]| {
            let d: Vec<String> = data.iter().map(|x| format!("{x:.17e}")).collect();
            format!("{name}: !!opencv-matrix\n   rows: {rows}\n   cols: {cols}\n   dt: d\n   data: [ {} ]\n", d.join(", "))
        };
        let rm = r.matrix();
        let mut out = String::from("%YAML:1.0\n---\n");
        out += &format!("camera_name: {}\nimage_width: {}\nimage_height: {}\n", s.name(), k.width, k.height);
        out += &mat("camera_matrix", 3, 3, &[k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0]);
        out += &mat("distortion_coefficients", 1, 5, &k.distortion);
        let rd: Vec<f64> = (0..3).flat_map(|i| (0..3).map(move |j| rm[(i, j)])).collect();
        out += &mat("R", 3, 3, &rd);
        out += &mat("T", 3, 1, &[t.x, t.y, t.z]);
        Some(out)
    }

    /// Parses one camera back from the OpenCV YAML that [`Self::opencv_yaml`] writes.
    pub fn camera_from_opencv_yaml(text: &str, file: &str) -> Result<RigCamera> {
        let scalar = |key: &str| -> Result<f64> {
            text.lines()
                .find_map(|l| l.trim().strip_prefix(&format!("{key}:")).map(|r| r.trim().to_string()))
                .ok_or_else(|| SensorError::field(file, key, "missing"))?
                .parse::<f64>()
                .map_err(|e| SensorError::field(file, key, e.to_string()))
        };
        let matrix = |key: &str, n: usize| -> Result<Vec<f64>> {
            let start = text.find(&format!("\n{key}:")).ok_or_else(|| SensorError::field(file, key, "missing"))?;
            let rest = &text[start..];
            let open = rest.find("data:").and_then(|i| rest[i..].find('[').map(|j| i + j + 1));
            let open = open.ok_or_else(|| SensorError::field(file, key, "no `data: [...]`"))?;
            let close = rest[open..].find(']').ok_or_else(|| SensorError::field(file, key, "unterminated data"))?;
            let vals: std::result::Result<Vec<f64>, _> = rest[open..open + close].split(',').map(|s| s.trim().parse::<f64>()).collect();
            let vals = vals.map_err(|e| SensorError::field(file, format!("{key}.data"), e.to_string()))?;
            if vals.len() != n {
                return Err(SensorError::field(file, format!("{key}.data"), format!("expected {n} numbers, got {}", vals.len())));
            }
            Ok(vals)
        };
        let k = matrix("camera_matrix", 9)?;
        let d = matrix("distortion_coefficients", 5)?;
        let r = matrix("R", 9)?;
        let t = matrix("T", 3)?;
        let camera = PinholeCamera {
            width: scalar("image_width")? as u32,
            height: scalar("image_height")? as u32,
            fx: k[0],
            fy: k[4],
            cx: k[2],
            cy: k[5],
            distortion: [d[0], d[1], d[2], d[3], d[4]],
        };
        camera.validate(file, "camera_matrix")?;
        let m = Matrix4::new(r[0], r[1], r[2], t[0], r[3], r[4], r[5], t[1], r[6], r[7], r[8], t[2], 0.0, 0.0, 0.0, 1.0);
        Ok(RigCamera::new(camera, isometry_from_matrix(&m, file, "R")?))
    }

    /// ROS `camera_info` YAML (camera_calibration_parsers format) for one camera.
    pub fn ros_camera_info_yaml(&self, s: Spectrum) -> Option<String> {
        let k = &self.camera(s)?.camera;
        let list = |d: &[f64]| d.iter().map(|x| format!("{x}")).collect::<Vec<_>>().join(", ");
        Some(format!(
            "image_width: {}\nimage_height: {}\ncamera_name: {}\ncamera_matrix:\n  rows: 3\n  cols: 3\n  data: [{}]\n\
             distortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [{}]\n\
             rectification_matrix:\n  rows: 3\n  cols: 3\n  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]\n\
             projection_matrix:\n  rows: 3\n  cols: 4\n  data: [{}]\n",
            k.width,
            k.height,
            s.name(),
            list(&[k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0]),
            list(&k.distortion),
            list(&[k.fx, 0.0, k.cx, 0.0, 0.0, k.fy, k.cy, 0.0, 0.0, 0.0, 1.0, 0.0]),
        ))
    }
}

/// A row-major 4x4 rigid transform as nested JSON arrays.
pub fn isometry_to_rows(iso: &Isometry3<f64>) -> Value {
    let m = iso.to_homogeneous();
    Value::Array((0..4).map(|i| json!([m[(i, 0)], m[(i, 1)], m[(i, 2)], m[(i, 3)]])).collect())
}

/// Checks a homogeneous 4x4 matrix is rigid (orthonormal, right-handed, last row 0 0 0 1).
pub fn isometry_from_matrix(m: &Matrix4<f64>, file: &str, field: &str) -> Result<Isometry3<f64>> {
    let r: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into_owned();
    let err = (r * r.transpose() - Matrix3::identity()).abs().max();
    if !err.is_finite() || err > ORTHONORMAL_TOL {
        return Err(SensorError::field(file, field, format!("rotation is not orthonormal (|R R^T - I| = {err:.2e})")));
    }
    if r.determinant() < 0.0 {
        return Err(SensorError::field(file, field, "rotation is a reflection (det R < 0)"));
    }
    let last = m.fixed_view::<1, 4>(3, 0);
    if (last[0].abs() + last[1].abs() + last[2].abs() + (last[3] - 1.0).abs()) > 1e-9 {
        return Err(SensorError::field(file, field, "last row must be [0, 0, 0, 1]"));
    }
    let t = Vector3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]);
    if !t.iter().all(|x| x.is_finite()) {
        return Err(SensorError::field(file, field, "translation is not finite"));
    }
    let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    Ok(Isometry3::from_parts(Translation3::from(t), rot))
}

fn camera_json(c: &RigCamera, mounted: bool) -> Value {
    let k = &c.camera;
    let mut o = Map::new();
    o.insert("width".into(), json!(k.width));
    o.insert("height".into(), json!(k.height));
    o.insert("fx".into(), json!(k.fx));
    o.insert("fy".into(), json!(k.fy));
    o.insert("cx".into(), json!(k.cx));
    o.insert("cy".into(), json!(k.cy));
    o.insert("distortion".into(), json!(k.distortion));
    if mounted {
        o.insert("cam_from_rgb".into(), isometry_to_rows(&c.cam_from_rgb));
    }
    for (key, v) in &c.extra {
        o.insert(key.clone(), v.clone());
    }
    Value::Object(o)
}

const CAMERA_KEYS: [&str; 8] = ["width", "height", "fx", "fy", "cx", "cy", "distortion", "cam_from_rgb"];

fn parse_camera(v: &Value, file: &str, prefix: &str, mounted: bool) -> Result<RigCamera> {
    let o = obj(v, file, prefix)?;
    let f = |k: &str| -> Result<f64> { num(req(o, file, prefix, k)?, file, &format!("{prefix}.{k}")) };
    let size = |k: &str| -> Result<u32> {
        let x = req(o, file, prefix, k)?;
        x.as_u64()
            .filter(|&n| n > 0 && n <= 1 << 16)
            .map(|n| n as u32)
            .ok_or_else(|| SensorError::field(file, format!("{prefix}.{k}"), format!("must be a positive whole number of pixels, got {x}")))
    };
    let dist = req(o, file, prefix, "distortion")?;
    let arr =
        dist.as_array().ok_or_else(|| SensorError::field(file, format!("{prefix}.distortion"), "must be an array [k1, k2, p1, p2, k3]"))?;
    if !(arr.len() == 5 || arr.len() == 4) {
        return Err(SensorError::field(
            file,
            format!("{prefix}.distortion"),
            format!("expected 5 coefficients [k1, k2, p1, p2, k3], got {}", arr.len()),
        ));
    }
    let mut distortion = [0.0; 5];
    for (i, x) in arr.iter().enumerate() {
        distortion[i] = num(x, file, &format!("{prefix}.distortion[{i}]"))?;
    }
    let camera = PinholeCamera {
        width: size("width")?,
        height: size("height")?,
        fx: f("fx")?,
        fy: f("fy")?,
        cx: f("cx")?,
        cy: f("cy")?,
        distortion,
    };
    camera.validate(file, prefix)?;
    let cam_from_rgb = if mounted {
        let field = format!("{prefix}.cam_from_rgb");
        let rows = req(o, file, prefix, "cam_from_rgb")?
            .as_array()
            .filter(|r| r.len() == 4 || r.len() == 3)
            .ok_or_else(|| SensorError::field(file, &field, "must be a 4x4 row-major matrix"))?;
        let mut m = Matrix4::identity();
        for (i, row) in rows.iter().enumerate() {
            let row = row
                .as_array()
                .filter(|r| r.len() == 4)
                .ok_or_else(|| SensorError::field(file, format!("{field}[{i}]"), "each row must hold 4 numbers"))?;
            for (j, x) in row.iter().enumerate() {
                m[(i, j)] = num(x, file, &format!("{field}[{i}][{j}]"))?;
            }
        }
        isometry_from_matrix(&m, file, &field)?
    } else {
        Isometry3::identity()
    };
    let extra = o.iter().filter(|(k, _)| !CAMERA_KEYS.contains(&k.as_str())).map(|(k, v)| (k.clone(), v.clone())).collect();
    Ok(RigCamera { camera, cam_from_rgb, extra })
}

fn obj<'a>(v: &'a Value, file: &str, field: &str) -> Result<&'a Map<String, Value>> {
    v.as_object().ok_or_else(|| SensorError::field(file, field, format!("must be an object, got {}", type_name(v))))
}

fn req<'a>(o: &'a Map<String, Value>, file: &str, prefix: &str, key: &str) -> Result<&'a Value> {
    let full = if prefix.is_empty() { key.to_string() } else { format!("{prefix}.{key}") };
    o.get(key).ok_or_else(|| SensorError::field(file, full, "missing"))
}

fn num(v: &Value, file: &str, field: &str) -> Result<f64> {
    v.as_f64().ok_or_else(|| SensorError::field(file, field, format!("must be a number, got {}", type_name(v))))
}

fn type_name(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn example() -> Rig {
        let rgb = PinholeCamera::ideal(640, 480, 615.0, 615.0, 320.0, 240.0).with_distortion([0.1, -0.2, 0.001, 0.0, 0.05]);
        let th = PinholeCamera::ideal(160, 120, 147.0, 147.0, 80.0, 60.0).with_distortion([-0.3, 0.1, 0.0, 0.001, 0.0]);
        let pose = Isometry3::new(Vector3::new(-0.035, 0.012, 0.004), Vector3::new(0.01, -0.02, 0.005));
        let mut rig = Rig::rgbd_only(rgb.clone());
        rig.thermal = Some(RigCamera::new(th, pose));
        rig.uv = Some(RigCamera::new(rgb, pose.inverse()));
        rig.thermal.as_mut().expect("set").extra.insert("rms_px".into(), json!(0.12));
        rig
    }

    #[test]
    fn json_round_trip_keeps_extras() {
        let rig = example();
        let text = serde_json::to_string(&rig.to_json()).expect("json");
        let back = Rig::from_json_str(&text, "mem").expect("parses");
        assert_eq!(back.thermal.as_ref().expect("th").extra["rms_px"], json!(0.12));
        let d = back.thermal.expect("th").cam_from_rgb.inverse() * rig.thermal.as_ref().expect("th").cam_from_rgb;
        assert!(d.translation.vector.norm() < 1e-12 && d.rotation.angle() < 1e-9);
    }

    #[test]
    fn opencv_yaml_round_trip() {
        let rig = example();
        let y = rig.opencv_yaml(Spectrum::Thermal).expect("has thermal");
        let c = Rig::camera_from_opencv_yaml(&y, "th.yaml").expect("parses");
        assert_eq!(c.camera, rig.thermal.as_ref().expect("th").camera);
        let d = c.cam_from_rgb.inverse() * rig.thermal.as_ref().expect("th").cam_from_rgb;
        assert!(d.translation.vector.norm() < 1e-12 && d.rotation.angle() < 1e-9);
        assert!(rig.ros_camera_info_yaml(Spectrum::Rgb).expect("rgb").contains("distortion_model: plumb_bob"));
    }

    #[test]
    fn errors_name_the_field() {
        let mut v = example().to_json();
        v["cameras"]["thermal"].as_object_mut().expect("obj").remove("fy");
        let e = Rig::from_json(&v, "rig.json").unwrap_err().to_string();
        assert!(e.contains("rig.json") && e.contains("cameras.thermal.fy") && e.contains("missing"), "{e}");

        let mut v = example().to_json();
        v["cameras"]["uv"]["fx"] = json!("615");
        let e = Rig::from_json(&v, "rig.json").unwrap_err().to_string();
        assert!(e.contains("cameras.uv.fx") && e.contains("a string"), "{e}");

        let mut v = example().to_json();
        v["cameras"]["uv"]["cam_from_rgb"][0][0] = json!(1.5);
        let e = Rig::from_json(&v, "rig.json").unwrap_err().to_string();
        assert!(e.contains("cameras.uv.cam_from_rgb") && e.contains("orthonormal"), "{e}");

        let e = Rig::from_json_str("{\"cameras\": ", "rig.json").unwrap_err().to_string();
        assert!(e.contains("not valid JSON"), "{e}");
    }
}
