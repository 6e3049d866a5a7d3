//! A picture of the map: voxels splatted from above (`top`) or from a perspective viewpoint,
//! coloured by mode, contaminated regions outlined in cyan and heat traces in yellow, each
//! labelled by kind and id (`U1`, `H2`), and a temperature colour bar with its range in kelvin.

use std::io::Cursor;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::colour::{warm, ColorMode, Colorizer};
use crate::error::{MapError, Result};
use crate::map::VoxelMap;
use crate::query::{QueryConfig, Region, RegionKind};

/// Where the picture is taken from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum View {
    /// Orthographic, looking down along the map's up direction.
    #[default]
    Top,
    /// A pinhole view from above and in front of the map's centre, 35 degrees down.
    Perspective,
}

/// Settings of the picture.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RenderConfig {
    /// Image width, pixels. Default 1200.
    pub width: u32,
    /// Image height, pixels. Default 900.
    pub height: u32,
    /// Viewpoint. Default `top`.
    pub view: View,
    /// Voxel colouring. Default `rgb-thermal-uv`.
    pub mode: ColorMode,
}

impl Default for RenderConfig {
    fn default() -> Self {
        RenderConfig { width: 1200, height: 900, view: View::Top, mode: ColorMode::RgbThermalUv }
    }
}

const BACKGROUND: [u8; 3] = [28, 28, 32];
const UV_OUTLINE: [u8; 3] = [0, 255, 255];
const HEAT_OUTLINE: [u8; 3] = [255, 230, 0];
const BAR_WIDTH: u32 = 110;

type V3 = [f32; 3];
fn dot(a: V3, b: V3) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: V3, b: V3) -> V3 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
fn norm(a: V3) -> V3 {
    let l = dot(a, a).sqrt();
    if l > 0.0 {
        a.map(|c| c / l)
    } else {
        a
    }
}
fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// A projection of world points to (x, y, depth) in normalised view coordinates.
struct Camera {
    right: V3,
    down: V3,
    forward: V3,
    eye: V3,
    perspective: bool,
}

impl Camera {
    fn project(&self, p: V3) -> Option<(f32, f32, f32)> {
        let d = sub(p, self.eye);
        let z = dot(d, self.forward);
        if self.perspective {
            if z <= 1e-3 {
                return None;
            }
            Some((dot(d, self.right) / z, dot(d, self.down) / z, z))
        } else {
            Some((dot(d, self.right), dot(d, self.down), z))
        }
    }
}

fn camera(map: &VoxelMap, view: View, pts: &[V3]) -> Camera {
    let up = norm(map.meta().up);
    // "Right" is world x made perpendicular to up (world z if x is parallel to up).
    let mut right = sub([1.0, 0.0, 0.0], up.map(|c| c * dot([1.0, 0.0, 0.0], up)));
    if dot(right, right) < 1e-6 {
        right = sub([0.0, 0.0, 1.0], up.map(|c| c * dot([0.0, 0.0, 1.0], up)));
    }
    let right = norm(right);
    let ahead = cross(up, right);
    let n = pts.len().max(1) as f32;
    let c = [0, 1, 2].map(|k| pts.iter().map(|p| p[k]).sum::<f32>() / n);
    let extent = pts.iter().map(|p| dot(sub(*p, c), sub(*p, c))).fold(0.0f32, f32::max).sqrt().max(0.1);
    match view {
        View::Top => Camera {
            right,
            down: ahead.map(|x| -x),
            forward: up.map(|x| -x),
            eye: [c[0] + up[0] * 100.0, c[1] + up[1] * 100.0, c[2] + up[2] * 100.0],
            perspective: false,
        },
        View::Perspective => {
            let a = 35f32.to_radians();
            // Look forward (along `ahead`) and down by 35 degrees, from behind the centre.
            let forward = norm([0, 1, 2].map(|k| ahead[k] * a.cos() - up[k] * a.sin()));
            let eye = [0, 1, 2].map(|k| c[k] - forward[k] * extent * 2.2);
            let down = cross(forward, right);
            Camera { right, down, forward, eye, perspective: true }
        }
    }
}

/// A 3x5 pixel font for labels and the colour bar.
fn glyph(c: char) -> [u8; 5] {
    match c {
        '0' => [7, 5, 5, 5, 7],
        '1' => [2, 6, 2, 2, 7],
        '2' => [7, 1, 7, 4, 7],
        '3' => [7, 1, 7, 1, 7],
        '4' => [5, 5, 7, 1, 1],
        '5' => [7, 4, 7, 1, 7],
        '6' => [7, 4, 7, 5, 7],
        '7' => [7, 1, 1, 1, 1],
        '8' => [7, 5, 7, 5, 7],
        '9' => [7, 5, 7, 1, 7],
        'K' => [5, 5, 6, 5, 5],
        'U' => [5, 5, 5, 5, 7],
        'H' => [5, 5, 7, 5, 5],
        '.' => [0, 0, 0, 0, 2],
        '-' => [0, 0, 7, 0, 0],
        _ => [0; 5],
    }
}

struct Canvas {
    w: u32,
    h: u32,
    px: Vec<[u8; 3]>,
}

impl Canvas {
    fn set(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as u32) < self.w && (y as u32) < self.h {
            self.px[y as usize * self.w as usize + x as usize] = c;
        }
    }
    fn rect(&mut self, x0: i64, y0: i64, w: i64, h: i64, c: [u8; 3]) {
        for y in y0..y0 + h {
            for x in x0..x0 + w {
                self.set(x, y, c);
            }
        }
    }
    fn text(&mut self, x: i64, y: i64, s: &str, scale: i64, c: [u8; 3]) {
        let w = s.chars().count() as i64 * 4 * scale + scale;
        self.rect(x - scale, y - scale, w + scale, 7 * scale, [0, 0, 0]);
        for (i, ch) in s.chars().enumerate() {
            let g = glyph(ch);
            for (row, bits) in g.iter().enumerate() {
                for col in 0..3 {
                    if bits >> (2 - col) & 1 == 1 {
                        self.rect(x + (i as i64 * 4 + col) * scale, y + row as i64 * scale, scale, scale, c);
                    }
                }
            }
        }
    }
}

/// Renders the map with `regions` (any kinds) marked; returns RGB pixels row-major.
pub fn render(map: &VoxelMap, regions: &[Region], cfg: &RenderConfig, query: &QueryConfig) -> (u32, u32, Vec<[u8; 3]>) {
    let (w, h) = (cfg.width.max(64), cfg.height.max(64));
    let mut canvas = Canvas { w, h, px: vec![BACKGROUND; w as usize * h as usize] };
    let colorizer = Colorizer::new(map, cfg.mode, query);
    let voxels: Vec<_> = map.voxels().collect();
    let pts: Vec<V3> = voxels.iter().map(|(i, v)| map.centroid(*i, v)).collect();
    let cam = camera(map, cfg.view, &pts);
    let proj: Vec<Option<(f32, f32, f32)>> = pts.iter().map(|p| cam.project(*p)).collect();
    // Fit the projected points into the image left of the colour bar.
    let (mut lo, mut hi) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
    for (x, y, _) in proj.iter().flatten() {
        lo = [lo[0].min(*x), lo[1].min(*y)];
        hi = [hi[0].max(*x), hi[1].max(*y)];
    }
    let margin = 20.0;
    let avail = [(w - BAR_WIDTH) as f32 - 2.0 * margin, h as f32 - 2.0 * margin];
    let span = [(hi[0] - lo[0]).max(1e-6), (hi[1] - lo[1]).max(1e-6)];
    let scale = (avail[0] / span[0]).min(avail[1] / span[1]);
    let off = [margin + (avail[0] - span[0] * scale) / 2.0, margin + (avail[1] - span[1] * scale) / 2.0];
    let to_px = |x: f32, y: f32| ((x - lo[0]) * scale + off[0], (y - lo[1]) * scale + off[1]);
    let splat = |depth: f32| -> i64 {
        let s = if cam.perspective { map.voxel_size() * scale / depth } else { map.voxel_size() * scale };
        (s.ceil() as i64).clamp(1, 64)
    };
    let mut zbuf = vec![f32::INFINITY; w as usize * h as usize];
    let mut owner = vec![u32::MAX; w as usize * h as usize];
    for (k, ((_, v), p)) in voxels.iter().zip(&proj).enumerate() {
        let Some((x, y, z)) = *p else { continue };
        let (px, py) = to_px(x, y);
        let s = splat(z);
        let c = colorizer.colour(v);
        for yy in (py as i64)..(py as i64 + s) {
            for xx in (px as i64)..(px as i64 + s) {
                if xx < 0 || yy < 0 || xx >= w as i64 || yy >= h as i64 {
                    continue;
                }
                let at = yy as usize * w as usize + xx as usize;
                if z < zbuf[at] {
                    zbuf[at] = z;
                    canvas.px[at] = c;
                    owner[at] = k as u32;
                }
            }
        }
    }
    // Outline and label regions: the visible pixels of their voxels, and the mask's boundary.
    let index: crate::hash::KeyMap<crate::block::VoxelIndex, u32> = voxels.iter().enumerate().map(|(k, (i, _))| (*i, k as u32)).collect();
    for r in regions {
        let colour = match r.kind {
            RegionKind::Uv => UV_OUTLINE,
            RegionKind::Heat => HEAT_OUTLINE,
            RegionKind::Unobserved => [160, 160, 160],
        };
        let members: crate::hash::KeyMap<u32, ()> = r.voxels.iter().filter_map(|v| index.get(v).map(|k| (*k, ()))).collect();
        let inside = |x: i64, y: i64| {
            x >= 0 && y >= 0 && x < w as i64 && y < h as i64 && members.contains_key(&owner[y as usize * w as usize + x as usize])
        };
        let (mut minx, mut miny) = (i64::MAX, i64::MAX);
        let mut edge = Vec::new();
        for y in 0..h as i64 {
            for x in 0..w as i64 {
                if !inside(x, y) {
                    continue;
                }
                minx = minx.min(x);
                miny = miny.min(y);
                if !(inside(x - 1, y) && inside(x + 1, y) && inside(x, y - 1) && inside(x, y + 1)) {
                    edge.push((x, y));
                }
            }
        }
        for (x, y) in edge {
            canvas.rect(x - 1, y - 1, 3, 3, colour);
        }
        if minx != i64::MAX {
            let tag = match r.kind {
                RegionKind::Uv => "U",
                RegionKind::Heat => "H",
                RegionKind::Unobserved => "-",
            };
            canvas.text(minx, (miny - 18).max(2), &format!("{tag}{}", r.id), 3, colour);
        }
    }
    // Temperature colour bar.
    if let Some((tlo, thi)) = colorizer.range() {
        let (x0, y0, bh) = (w as i64 - BAR_WIDTH as i64 + 20, 40i64, h as i64 - 80);
        for y in 0..bh {
            let t = 1.0 - y as f32 / (bh - 1).max(1) as f32;
            canvas.rect(x0, y0 + y, 24, 1, warm(t));
        }
        canvas.text(x0 - 8, y0 - 22, &format!("{thi:.1}K"), 2, [255, 255, 255]);
        canvas.text(x0 - 8, y0 + bh + 8, &format!("{tlo:.1}K"), 2, [255, 255, 255]);
    }
    (w, h, canvas.px)
}

/// PNG bytes of [`render`].
pub fn render_png_bytes(
    map: &VoxelMap,
    regions: &[Region],
    cfg: &RenderConfig,
    query: &QueryConfig,
) -> std::result::Result<Vec<u8>, image::ImageError> {
    let (w, h, px) = render(map, regions, cfg, query);
    let raw: Vec<u8> = px.into_iter().flatten().collect();
    let img = image::RgbImage::from_raw(w, h, raw)
        .ok_or_else(|| image::ImageError::Limits(image::error::LimitError::from_kind(image::error::LimitErrorKind::DimensionError)))?;
    let mut out = Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png)?;
    Ok(out.into_inner())
}

/// Renders the map with its contaminated regions and heat traces to a PNG at `path` (atomically).
pub fn render_png(map: &VoxelMap, path: &Path, cfg: &RenderConfig, query: &QueryConfig) -> Result<Vec<Region>> {
    let mut regions = crate::query::contaminated(map, query);
    regions.extend(crate::query::heat(map, query));
    let err = |reason: String| MapError::Export { path: path.to_path_buf(), reason };
    let png = render_png_bytes(map, &regions, cfg, query).map_err(|e| err(e.to_string()))?;
    sensors::fsutil::write_atomic(path, &png).map_err(|e| err(e.to_string()))?;
    Ok(regions)
}
