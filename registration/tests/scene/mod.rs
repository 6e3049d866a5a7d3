//! An analytic test scene that knows the truth exactly: a slanted wall behind a box, seen by a
//! rig of an RGB-D camera, a Lepton-like thermal camera and a UV camera a few cm beside it.
//! Depth is ray-plane / ray-box intersection; thermal and UV images are rendered by casting each
//! of their pixels' rays into the same scene. Shared by the tests and the fusion benchmark.
#![allow(dead_code)]

use nalgebra::{Isometry3, Point2, Point3, Vector3};
use sensors::{ColorFrame, DepthFrame, Image, PinholeCamera, RgbdFrame, Rig, RigCamera, Stamp, ThermalFrame, UvFrame};

/// Wall temperature, kelvin.
pub const WALL_K: f32 = 310.0;
/// Box temperature, kelvin.
pub const BOX_K: f32 = 295.0;

/// What a ray hits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Surface {
    /// The slanted wall `z = 2.5 + 0.15 x` (RGB frame at the RGB-D stamp).
    Wall,
    /// The box x in [-0.25, 0.15], y in [-0.2, 0.25], z in [1.3, 1.6].
    Box,
}

/// The scene, in the RGB frame at the RGB-D stamp (metres).
#[derive(Debug, Clone)]
pub struct Scene {
    /// Wall: points X with n . X = d.
    pub wall_n: Vector3<f64>,
    /// Wall offset.
    pub wall_d: f64,
    /// Box min corner.
    pub box_min: Vector3<f64>,
    /// Box max corner.
    pub box_max: Vector3<f64>,
}

impl Default for Scene {
    fn default() -> Self {
        Scene {
            wall_n: Vector3::new(-0.15, 0.0, 1.0),
            wall_d: 2.5,
            box_min: Vector3::new(-0.25, -0.2, 1.3),
            box_max: Vector3::new(0.15, 0.25, 1.6),
        }
    }
}

impl Scene {
    /// The nearest hit along `o + t d` (t > 0): distance t and surface.
    pub fn hit(&self, o: &Point3<f64>, d: &Vector3<f64>) -> Option<(f64, Surface)> {
        let mut best: Option<(f64, Surface)> = None;
        let den = self.wall_n.dot(d);
        if den.abs() > 1e-12 {
            let t = (self.wall_d - self.wall_n.dot(&o.coords)) / den;
            if t > 1e-9 {
                best = Some((t, Surface::Wall));
            }
        }
        let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
        for k in 0..3 {
            if d[k].abs() < 1e-15 {
                if o[k] < self.box_min[k] || o[k] > self.box_max[k] {
                    t0 = f64::INFINITY;
                }
                continue;
            }
            let (a, b) = ((self.box_min[k] - o[k]) / d[k], (self.box_max[k] - o[k]) / d[k]);
            t0 = t0.max(a.min(b));
            t1 = t1.min(a.max(b));
        }
        if t0 <= t1 && t0 > 1e-9 && best.is_none_or(|(t, _)| t0 < t) {
            best = Some((t0, Surface::Box));
        }
        best
    }

    /// Whether point `x` is hidden from a camera centred at `c` by another part of the scene.
    pub fn hidden_from(&self, c: &Point3<f64>, x: &Point3<f64>) -> bool {
        let d = x - c;
        let dist = d.norm();
        match self.hit(c, &(d / dist)) {
            Some((t, _)) => t < dist - 1e-3,
            None => false,
        }
    }
}

/// The rig of the tests: distorted RGB 640x480, thermal 160x120 4.5 cm to the left, UV 640x480
/// 5 cm to the right, each slightly rotated.
pub fn rig() -> Rig {
    let rgb = PinholeCamera::ideal(640, 480, 615.0, 615.5, 321.3, 238.7).with_distortion([0.12, -0.25, 0.001, -0.0007, 0.09]);
    let th = PinholeCamera::ideal(160, 120, 147.0, 147.2, 80.4, 59.1).with_distortion([-0.31, 0.12, 0.0015, 0.002, -0.02]);
    let uv = PinholeCamera::ideal(640, 480, 600.0, 600.0, 318.0, 242.0).with_distortion([-0.1, 0.05, 0.0005, 0.0, 0.0]);
    let mut rig = Rig::rgbd_only(rgb);
    rig.thermal = Some(RigCamera::new(th, Isometry3::new(Vector3::new(0.045, -0.012, 0.003), Vector3::new(0.01, -0.02, 0.005))));
    rig.uv = Some(RigCamera::new(uv, Isometry3::new(Vector3::new(-0.05, -0.015, -0.002), Vector3::new(-0.008, 0.012, 0.003))));
    rig
}

/// The default scene's three frames as the fusion tests and benchmark take them: RGB-D at 0 s,
/// thermal 10 ms later and UV 5 ms earlier, each rendered from its camera of `rig`.
pub fn skewed_frames(rig: &Rig, scene: &Scene) -> (RgbdFrame, ThermalFrame, UvFrame) {
    let rgbd = self::rgbd(rig, scene, Stamp(0));
    let t = thermal(rig, scene, &rig.thermal.as_ref().expect("thermal").cam_from_rgb, Stamp(10_000_000));
    let u = uv(rig, scene, &rig.uv.as_ref().expect("uv").cam_from_rgb, Stamp(-5_000_000));
    (rgbd, t, u)
}

/// The RGB-D frame of the scene: exact depth of each RGB pixel's ray, colour by surface.
pub fn rgbd(rig: &Rig, scene: &Scene, stamp: Stamp) -> RgbdFrame {
    let cam = &rig.rgb.camera;
    let (w, h) = (cam.width, cam.height);
    let mut depth = Vec::with_capacity((w * h) as usize);
    let mut colour = Vec::with_capacity((w * h) as usize);
    for v in 0..h {
        for u in 0..w {
            let xn = cam.pixel_to_normalized(Point2::new(u as f64, v as f64));
            let d = Vector3::new(xn.x, xn.y, 1.0);
            match scene.hit(&Point3::origin(), &d) {
                Some((t, s)) => {
                    depth.push(t as f32); // d has z = 1, so t is the depth
                    colour.push(if s == Surface::Wall { [200, 190, 170] } else { [90, 60, 40] });
                }
                None => {
                    depth.push(0.0);
                    colour.push([0, 0, 0]);
                }
            }
        }
    }
    RgbdFrame {
        color: ColorFrame { stamp, image: Image { width: w, height: h, data: colour } },
        depth: DepthFrame { stamp, image: Image { width: w, height: h, data: depth } },
    }
}

/// Renders an image of camera `camera` posed at `cam_from_rgb` (mapping the RGB frame at the
/// RGB-D stamp into the camera) with `value(hit point in the RGB frame, surface)`; NaN where
/// its ray hits nothing.
pub fn render(
    camera: &PinholeCamera,
    cam_from_rgb: &Isometry3<f64>,
    scene: &Scene,
    value: impl Fn(&Point3<f64>, Surface) -> f32,
) -> Image<f32> {
    let rgb_from_cam = cam_from_rgb.inverse();
    let o = Point3::from(rgb_from_cam.translation.vector);
    let mut data = Vec::with_capacity((camera.width * camera.height) as usize);
    for v in 0..camera.height {
        for u in 0..camera.width {
            let xn = camera.pixel_to_normalized(Point2::new(u as f64, v as f64));
            let d = rgb_from_cam.rotation * Vector3::new(xn.x, xn.y, 1.0);
            data.push(match scene.hit(&o, &d) {
                Some((t, s)) => value(&(o + d * t), s),
                None => f32::NAN,
            });
        }
    }
    Image { width: camera.width, height: camera.height, data }
}

/// Thermal frame of surface temperatures.
pub fn thermal(rig: &Rig, scene: &Scene, cam_from_rgb: &Isometry3<f64>, stamp: Stamp) -> ThermalFrame {
    let cam = &rig.thermal.as_ref().expect("rig has thermal").camera;
    ThermalFrame { stamp, kelvin: render(cam, cam_from_rgb, scene, |_, s| if s == Surface::Wall { WALL_K } else { BOX_K }) }
}

/// UV frame of a smooth pattern with a bright square trace on the wall.
pub fn uv(rig: &Rig, scene: &Scene, cam_from_rgb: &Isometry3<f64>, stamp: Stamp) -> UvFrame {
    let cam = &rig.uv.as_ref().expect("rig has uv").camera;
    let img = render(cam, cam_from_rgb, scene, |x, s| {
        let trace = s == Surface::Wall && (0.35..0.45).contains(&x.x) && (-0.3..-0.2).contains(&x.y);
        20.0 + 5.0 * (x.x * 3.0).sin() as f32 + if trace { 40.0 } else { 0.0 }
    });
    UvFrame { stamp, intensity: img }
}

/// Coordinate-encoded images of a camera: each pixel holds the RGB pixel coordinate (u or v) at
/// which the RGB camera sees the surface point that pixel sees, so sampling them at a fused
/// point gives back where the data came from in the RGB image.
pub fn coordinate_images(rig: &Rig, camera: &PinholeCamera, cam_from_rgb: &Isometry3<f64>, scene: &Scene) -> [Image<f32>; 2] {
    let rgb = &rig.rgb.camera;
    let coord = |k: usize| {
        render(camera, cam_from_rgb, scene, |x, _| match rgb.project(x) {
            Some(p) => p[k] as f32,
            None => f32::NAN,
        })
    };
    [coord(0), coord(1)]
}
