//! Renders the multispectral calibration board as each camera of the rig sees it.
//!
//! The board is a white plate with circular holes, heated from behind, with a black box behind
//! the holes: RGB sees a white plate with dark holes, thermal a warm plate (35-45 C) with cold
//! holes (the box at ~22 C), UV a faintly fluorescing plate with dark holes. Every pixel is
//! supersampled (`supersample` x `supersample` rays through the distorted camera model, each
//! intersected with the board plane and tested against the holes), so edges are anti-aliased
//! and the hole centres are where the camera model puts them.

use nalgebra::{Isometry3, Matrix2, Point2, Point3, Vector2, Vector3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::noise::{fbm2, floor_fast, hash3, lattice01, round_fast};
use super::sensor_models::{rgb_response, thermal_response, uv_response, SensorModelConfig};
use crate::board::{Board, Pattern};
use crate::camera::PinholeCamera;
use crate::frames::Image;
use crate::rig::{Rig, Spectrum};

/// How the board and its surroundings look in each spectrum.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct BoardRenderConfig {
    /// Rays per pixel along each axis (default 4, i.e. 16 rays per pixel).
    pub supersample: u32,
    /// Plate margin around the outer hole centres, in hole spacings (default 1.0).
    pub margin_spacings: f64,
    /// Plate temperature at its centre, kelvin (default 314.15, 41 C).
    pub plate_centre_kelvin: f64,
    /// Plate temperature at its rim, kelvin (default 309.15, 36 C).
    pub plate_rim_kelvin: f64,
    /// Temperature of the black box seen through the holes, kelvin (default 295.45).
    pub box_kelvin: f64,
    /// Ambient (background) temperature, kelvin (default 295.15, 22 C).
    pub ambient_kelvin: f64,
    /// Peak-to-peak temperature structure of the background, kelvin (default 1.5).
    pub background_structure_kelvin: f64,
    /// Linear RGB counts of the white plate under the lamp (default 215).
    pub plate_rgb_counts: f64,
    /// Linear RGB counts of the black box seen through a hole (default 14).
    pub hole_rgb_counts: f64,
    /// UV counts of the plate's faint fluorescence (default 34).
    pub plate_uv_counts: f64,
    /// UV counts of the background (little natural UV indoors) (default 5).
    pub background_uv_counts: f64,
    /// Distance of the background clutter behind the rig, metres along the RGB z axis (default 2.4).
    pub background_distance_m: f64,
    /// Camera noise and optics.
    pub sensors: SensorModelConfig,
}

impl Default for BoardRenderConfig {
    fn default() -> Self {
        BoardRenderConfig {
            supersample: 4,
            margin_spacings: 1.0,
            plate_centre_kelvin: 314.15,
            plate_rim_kelvin: 309.15,
            box_kelvin: 295.45,
            ambient_kelvin: 295.15,
            background_structure_kelvin: 1.5,
            plate_rgb_counts: 215.0,
            hole_rgb_counts: 14.0,
            plate_uv_counts: 34.0,
            background_uv_counts: 5.0,
            background_distance_m: 2.4,
            sensors: SensorModelConfig::default(),
        }
    }
}

/// What the rays of one pixel hit: fractions of plate, hole and background (they sum to 1).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PixelCoverage {
    /// Fraction of rays hitting the plate.
    pub plate: f32,
    /// Fraction of rays passing through a hole (seeing the box).
    pub hole: f32,
    /// Fraction of rays missing the board (seeing the background).
    pub background: f32,
    /// Mean squared distance from the board centre of the plate hits, as a fraction of the plate's half-diagonal squared.
    pub plate_r2: f32,
    /// Background texture coordinate: the ray's hit on the backdrop, RGB frame x, y in metres.
    pub backdrop: [f32; 2],
}

/// The board's plate outline in the board frame (metres): `[x_min, y_min, x_max, y_max]`.
pub fn plate_extent(board: &Board, margin_spacings: f64) -> [f64; 4] {
    let [per_row, rows] = board.pattern_size;
    let s = board.spacing_m;
    let x_max = match board.pattern {
        Pattern::AsymmetricCircles => (2 * (per_row - 1) + 1) as f64 * s,
        Pattern::SymmetricCircles => (per_row - 1) as f64 * s,
    };
    let y_max = (rows - 1) as f64 * s;
    let m = margin_spacings * s;
    [-m, -m, x_max + m, y_max + m]
}

/// The centre of the hole pattern in the board frame (metres, z = 0).
pub fn board_centre(board: &Board) -> Point3<f64> {
    let [x0, y0, x1, y1] = plate_extent(board, 0.0);
    Point3::new(0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.0)
}

/// Whether a point `(x, y)` of the board plane (metres) lies inside a hole.
pub fn in_hole(board: &Board, x: f64, y: f64) -> bool {
    let s = board.spacing_m;
    let r2 = (0.5 * board.hole_diameter_m).powi(2);
    let [per_row, rows] = board.pattern_size;
    let i = round_fast(y / s);
    if i < 0.0 || i >= rows as f64 {
        return false;
    }
    let j = match board.pattern {
        Pattern::AsymmetricCircles => round_fast((x / s - (i as u32 % 2) as f64) / 2.0),
        Pattern::SymmetricCircles => round_fast(x / s),
    };
    if j < 0.0 || j >= per_row as f64 {
        return false;
    }
    let hx = match board.pattern {
        Pattern::AsymmetricCircles => (2.0 * j + (i as u32 % 2) as f64) * s,
        Pattern::SymmetricCircles => j * s,
    };
    (x - hx).powi(2) + (y - i * s).powi(2) <= r2
}

/// The pixel-centre rays of a camera for supersampled rendering, computed once per camera: the
/// undistorted normalised coordinates of each pixel centre (Newton undistortion) and the local
/// inverse Jacobian of the distortion there, for the sub-pixel rays.
#[derive(Debug, Clone)]
pub struct PixelRays {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Undistorted normalised coordinates `(x/z, y/z)` of pixel `(u, v)` at `v * width + u`.
    pub centre: Vec<Vector2<f64>>,
    /// Inverse of the distortion's Jacobian at each pixel centre (identity where singular).
    pub j_inv: Vec<Matrix2<f64>>,
}

impl PixelRays {
    /// The rays of every pixel centre of `camera`.
    pub fn new(camera: &PinholeCamera) -> Self {
        let (w, h) = (camera.width as usize, camera.height as usize);
        let px: Vec<(Vector2<f64>, Matrix2<f64>)> = (0..w * h)
            .into_par_iter()
            .map(|i| {
                let xc = camera.pixel_to_normalized(Point2::new((i % w) as f64, (i / w) as f64));
                (xc, camera.distort_jacobian(xc).try_inverse().unwrap_or_else(Matrix2::identity))
            })
            .collect();
        PixelRays {
            width: camera.width,
            height: camera.height,
            centre: px.iter().map(|p| p.0).collect(),
            j_inv: px.iter().map(|p| p.1).collect(),
        }
    }
}

/// Traces `supersample`^2 rays per pixel of `camera` against the board at `cam_from_board`;
/// `rgb_from_cam` places the camera in the rig for the background backdrop.
pub fn board_coverage(
    board: &Board,
    camera: &PinholeCamera,
    cam_from_board: &Isometry3<f64>,
    rgb_from_cam: &Isometry3<f64>,
    cfg: &BoardRenderConfig,
) -> Image<PixelCoverage> {
    board_coverage_with(board, camera, &PixelRays::new(camera), cam_from_board, rgb_from_cam, cfg)
}

/// [`board_coverage`] with the camera's [`PixelRays`] computed beforehand (shared by many views).
pub fn board_coverage_with(
    board: &Board,
    camera: &PinholeCamera,
    rays: &PixelRays,
    cam_from_board: &Isometry3<f64>,
    rgb_from_cam: &Isometry3<f64>,
    cfg: &BoardRenderConfig,
) -> Image<PixelCoverage> {
    let ss = cfg.supersample.max(1) as usize;
    let (w, h) = (camera.width as usize, camera.height as usize);
    if w == 0 || h == 0 {
        return Image { width: camera.width, height: camera.height, data: Vec::new() };
    }
    if rays.width != camera.width || rays.height != camera.height {
        return board_coverage(board, camera, cam_from_board, rgb_from_cam, cfg);
        // rays of another camera
    }
    let board_from_cam = cam_from_board.inverse();
    let origin = board_from_cam.translation.vector;
    let extent = plate_extent(board, cfg.margin_spacings);
    let centre = board_centre(board);
    let half_diag2 = ((extent[2] - extent[0]).powi(2) + (extent[3] - extent[1]).powi(2)) / 4.0;
    let rgb_origin = rgb_from_cam.translation.vector;
    let inv_n = 1.0 / (ss * ss) as f32;
    let mut data = vec![PixelCoverage::default(); w * h];
    data.par_chunks_mut(w).enumerate().for_each(|(v, row)| {
        for (u, cov) in row.iter_mut().enumerate() {
            // One Newton undistortion per pixel centre, then the local inverse Jacobian for the
            // sub-pixel rays (second-order error, < 1e-4 px over half a pixel).
            let xc = rays.centre[v * w + u];
            let j_inv = rays.j_inv[v * w + u];
            let mut r2_sum = 0.0f64;
            for a in 0..ss {
                for b in 0..ss {
                    let du = (b as f64 + 0.5) / ss as f64 - 0.5;
                    let dv = (a as f64 + 0.5) / ss as f64 - 0.5;
                    let xn = xc + j_inv * Vector2::new(du / camera.fx, dv / camera.fy);
                    let d = board_from_cam.rotation * Vector3::new(xn.x, xn.y, 1.0);
                    let t = if d.z.abs() > 1e-12 { -origin.z / d.z } else { -1.0 };
                    if t <= 0.0 {
                        cov.background += inv_n;
                        continue;
                    }
                    let p = origin + t * d;
                    if p.x < extent[0] || p.x > extent[2] || p.y < extent[1] || p.y > extent[3] {
                        cov.background += inv_n;
                    } else if in_hole(board, p.x, p.y) {
                        cov.hole += inv_n;
                    } else {
                        cov.plate += inv_n;
                        r2_sum += ((p.x - centre.x).powi(2) + (p.y - centre.y).powi(2)) / half_diag2;
                    }
                }
            }
            let n_plate = round_fast((cov.plate / inv_n) as f64);
            cov.plate_r2 = if n_plate > 0.0 { (r2_sum / n_plate) as f32 } else { 0.0 };
            let d_rgb = rgb_from_cam.rotation * Vector3::new(xc.x, xc.y, 1.0);
            let t = if d_rgb.z > 0.05 { (cfg.background_distance_m - rgb_origin.z) / d_rgb.z } else { cfg.background_distance_m * 20.0 };
            cov.backdrop = [(rgb_origin.x + t * d_rgb.x) as f32, (rgb_origin.y + t * d_rgb.y) as f32];
        }
    });
    Image { width: camera.width, height: camera.height, data }
}

/// Background clutter colour (linear counts) at backdrop point `(x, y)` metres: shelves, boxes and posters.
fn clutter_rgb(x: f64, y: f64, seed: u64) -> [f64; 3] {
    let cell = 0.23;
    let (i, j) = (floor_fast(x / cell) as i64, floor_fast(y / (cell * 0.7)) as i64);
    let k = hash3(seed, i as u64, j as u64);
    let base = [lattice01(i, j, k), lattice01(i, j, k ^ 1), lattice01(i, j, k ^ 2)];
    let shade = 0.5 + 0.5 * fbm2(x * 6.0, y * 6.0, seed ^ 0xC1);
    let level = 40.0 + 110.0 * lattice01(i, j, seed ^ 0x77);
    [level * (0.5 + 0.5 * base[0]) * shade, level * (0.5 + 0.5 * base[1]) * shade, level * (0.5 + 0.5 * base[2]) * shade]
}

/// The RGB image of the board (8-bit sRGB-ish counts) from coverage, with lamp shading by the board's tilt.
pub fn render_board_rgb(cov: &Image<PixelCoverage>, cam_from_board: &Isometry3<f64>, cfg: &BoardRenderConfig, seed: u64) -> Image<[u8; 3]> {
    let normal = cam_from_board.rotation * Vector3::new(0.0, 0.0, -1.0);
    let lamp = Vector3::new(-0.3, -0.4, -1.0).normalize();
    let lambert = 0.75 + 0.25 * normal.dot(&lamp).max(0.0);
    let linear: Vec<[f32; 3]> = cov
        .data
        .par_iter()
        .map(|c| {
            let bg = clutter_rgb(c.backdrop[0] as f64, c.backdrop[1] as f64, seed ^ 0xB6);
            let plate = cfg.plate_rgb_counts * lambert;
            let mut px = [0f32; 3];
            for ch in 0..3 {
                let tint = [1.0, 0.99, 0.96][ch];
                px[ch] = (c.plate as f64 * plate * tint + c.hole as f64 * cfg.hole_rgb_counts + c.background as f64 * bg[ch]) as f32;
            }
            px
        })
        .collect();
    let img = Image { width: cov.width, height: cov.height, data: linear };
    rgb_response(&img, &cfg.sensors, seed)
}

/// The thermal image of the board in kelvin: warm plate with a radial gradient, cold holes, structured background.
pub fn render_board_thermal(cov: &Image<PixelCoverage>, cfg: &BoardRenderConfig, seed: u64) -> Image<f32> {
    let data = cov
        .data
        .par_iter()
        .map(|c| {
            let plate = cfg.plate_rim_kelvin + (cfg.plate_centre_kelvin - cfg.plate_rim_kelvin) * (1.0 - c.plate_r2 as f64).max(0.0);
            let bg = cfg.ambient_kelvin
                + cfg.background_structure_kelvin * (fbm2(c.backdrop[0] as f64 * 1.5, c.backdrop[1] as f64 * 1.5, seed ^ 0x7E) - 0.5);
            (c.plate as f64 * plate + c.hole as f64 * cfg.box_kelvin + c.background as f64 * bg) as f32
        })
        .collect();
    let img = Image { width: cov.width, height: cov.height, data };
    thermal_response(&img, &cfg.sensors, seed)
}

/// The UV image of the board in 8-bit counts: faint plate fluorescence, dark holes, shot noise.
pub fn render_board_uv(cov: &Image<PixelCoverage>, cfg: &BoardRenderConfig, seed: u64) -> Image<f32> {
    let data = cov
        .data
        .par_iter()
        .map(|c| {
            let bg = cfg.background_uv_counts * (0.5 + fbm2(c.backdrop[0] as f64 * 3.0, c.backdrop[1] as f64 * 3.0, seed ^ 0x0F));
            (c.plate as f64 * cfg.plate_uv_counts * (1.0 - 0.2 * c.plate_r2 as f64) + c.background as f64 * bg) as f32
        })
        .collect();
    let img = Image { width: cov.width, height: cov.height, data };
    uv_response(&img, &cfg.sensors, seed)
}

/// One view of the board by all three cameras of the rig, with its ground-truth pose.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibView {
    /// The RGB image (8-bit RGB).
    pub rgb: Image<[u8; 3]>,
    /// The thermal image, kelvin.
    pub thermal_kelvin: Image<f32>,
    /// The UV image, 8-bit counts as floats.
    pub uv: Image<f32>,
    /// Ground truth: maps board points (metres, board frame) into the RGB camera frame.
    pub rgb_from_board: Isometry3<f64>,
}

/// The [`PixelRays`] of each camera of a rig (RGB, thermal, UV), computed once for many views.
#[derive(Debug, Clone)]
pub struct RigPixelRays {
    /// Per [`Spectrum`] in [`Spectrum::ALL`] order; `None` for a camera the rig lacks.
    pub cameras: [Option<PixelRays>; 3],
}

impl RigPixelRays {
    /// The pixel rays of every camera of `rig`.
    pub fn new(rig: &Rig) -> Self {
        RigPixelRays { cameras: Spectrum::ALL.map(|s| rig.camera(s).map(|c| PixelRays::new(&c.camera))) }
    }

    fn get(&self, s: Spectrum) -> Option<&PixelRays> {
        let i = Spectrum::ALL.iter().position(|&x| x == s)?;
        self.cameras[i].as_ref()
    }
}

/// Renders the board at `rgb_from_board` in every camera of `rig` (a rig without thermal or UV
/// gets empty images for them); `seed` fixes the noise.
pub fn render_board_view(rig: &Rig, board: &Board, rgb_from_board: &Isometry3<f64>, cfg: &BoardRenderConfig, seed: u64) -> CalibView {
    render_board_view_with(rig, &RigPixelRays::new(rig), board, rgb_from_board, cfg, seed)
}

/// [`render_board_view`] with the rig's [`RigPixelRays`] computed beforehand (same images).
pub fn render_board_view_with(
    rig: &Rig,
    rays: &RigPixelRays,
    board: &Board,
    rgb_from_board: &Isometry3<f64>,
    cfg: &BoardRenderConfig,
    seed: u64,
) -> CalibView {
    let cov_of = |s: Spectrum| {
        rig.camera(s).map(|c| {
            let cam_from_board = c.cam_from_rgb * rgb_from_board;
            let cov = match rays.get(s) {
                Some(r) => board_coverage_with(board, &c.camera, r, &cam_from_board, &c.cam_from_rgb.inverse(), cfg),
                None => board_coverage(board, &c.camera, &cam_from_board, &c.cam_from_rgb.inverse(), cfg),
            };
            (cov, cam_from_board)
        })
    };
    let empty = || Image { width: 0, height: 0, data: Vec::new() };
    let rgb = match cov_of(Spectrum::Rgb) {
        Some((cov, pose)) => render_board_rgb(&cov, &pose, cfg, hash3(seed, 1, 0)),
        None => Image { width: 0, height: 0, data: Vec::new() },
    };
    let thermal_kelvin = cov_of(Spectrum::Thermal).map(|(cov, _)| render_board_thermal(&cov, cfg, hash3(seed, 2, 0))).unwrap_or_else(empty);
    let uv = cov_of(Spectrum::Uv).map(|(cov, _)| render_board_uv(&cov, cfg, hash3(seed, 3, 0))).unwrap_or_else(empty);
    CalibView { rgb, thermal_kelvin, uv, rgb_from_board: *rgb_from_board }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    fn facing(board: &Board, z: f64) -> Isometry3<f64> {
        let c = board_centre(board);
        Isometry3::from_parts(Translation3::new(0.0, 0.0, z), UnitQuaternion::identity()) * Isometry3::translation(-c.x, -c.y, 0.0)
    }

    #[test]
    fn holes_follow_the_object_points() {
        let b = Board::default();
        for p in b.object_points() {
            assert!(in_hole(&b, p.x, p.y));
            assert!(in_hole(&b, p.x + 0.0105, p.y));
            assert!(!in_hole(&b, p.x + 0.0115, p.y));
        }
        assert!(!in_hole(&b, 0.035, 0.0)); // between holes of row 0
    }

    #[test]
    fn coverage_is_exact_at_a_hole_centre_and_antialiased_at_its_edge() {
        let b = Board::default();
        let cam = PinholeCamera::from_hfov(160, 120, 50f64.to_radians()).with_distortion([-0.2, 0.05, 0.001, 0.0, 0.0]);
        let cfg = BoardRenderConfig::default();
        let pose = facing(&b, 0.6);
        let cov = board_coverage(&b, &cam, &pose, &Isometry3::identity(), &cfg);
        let total: f32 = cov.data.iter().map(|c| c.plate + c.hole + c.background).sum();
        assert!((total - cov.len() as f32).abs() < 1e-2);
        // The pixel nearest a projected hole centre sees only the hole.
        let p = b.object_points()[17];
        let uv = cam.project(&(pose * p)).expect("in front");
        let c = cov.at(uv.x.round() as usize, uv.y.round() as usize);
        assert!(c.hole > 0.99, "{c:?}");
        // Some pixels are partly covered (anti-aliased edges).
        assert!(cov.data.iter().any(|c| c.hole > 0.2 && c.hole < 0.8));
    }

    #[test]
    fn each_spectrum_has_its_polarity() {
        let b = Board::default();
        let rig = super::super::rig_model::default_rig();
        let pose = facing(&b, 0.6);
        let view = render_board_view(&rig, &b, &pose, &BoardRenderConfig::default(), 3);
        let th_cam = &rig.thermal.as_ref().expect("thermal");
        let centre_th = th_cam.camera.project(&(th_cam.cam_from_rgb * pose * b.object_points()[21])).expect("visible");
        let hole_t = *view.thermal_kelvin.at(centre_th.x.round() as usize, centre_th.y.round() as usize);
        let plate_pt = b.object_points()[21] + Vector3::new(0.0, 0.0175, 0.0);
        let plate_th = th_cam.camera.project(&(th_cam.cam_from_rgb * pose * plate_pt)).expect("visible");
        let plate_t = *view.thermal_kelvin.at(plate_th.x.round() as usize, plate_th.y.round() as usize);
        assert!(plate_t > 306.0 && hole_t < 302.0, "plate {plate_t} K hole {hole_t} K");
        let rgb_hole = rig.rgb.camera.project(&(pose * b.object_points()[21])).expect("visible");
        let rgb_plate = rig.rgb.camera.project(&(pose * plate_pt)).expect("visible");
        let h = view.rgb.at(rgb_hole.x.round() as usize, rgb_hole.y.round() as usize);
        let p = view.rgb.at(rgb_plate.x.round() as usize, rgb_plate.y.round() as usize);
        assert!(p[0] > 150 && h[0] < 50, "plate {p:?} hole {h:?}");
        let uv_cam = rig.uv.as_ref().expect("uv");
        let uv_hole = uv_cam.camera.project(&(uv_cam.cam_from_rgb * pose * b.object_points()[21])).expect("visible");
        let uv_plate = uv_cam.camera.project(&(uv_cam.cam_from_rgb * pose * plate_pt)).expect("visible");
        let win = |img: &Image<f32>, c: Point2<f64>| -> f32 {
            let mut s = 0.0;
            for dv in -2i64..=2 {
                for du in -2i64..=2 {
                    s += img.at((c.x.round() as i64 + du) as usize, (c.y.round() as i64 + dv) as usize);
                }
            }
            s / 25.0
        };
        assert!(win(&view.uv, uv_plate) > win(&view.uv, uv_hole) + 15.0);
    }
}
