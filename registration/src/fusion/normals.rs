//! Surface normals from the organised cloud of the depth image: the cross product of central
//! differences along the image rows and columns, skipping neighbours across depth edges.

use super::simd::{self, Simd};
use crate::cloud::flags;

/// Pixels per block of [`normals_row`]'s interior pass. Each block pays about 350 instructions
/// of set-up (its fifteen sub-slices and the vector loop's checks); 160 against 64 saves 0.7 M
/// a 640x480 frame, 320 saves less (a block with one edge pixel scans all its pixels again).
const NORMAL_BLOCK: usize = 160;

/// The unit normal at pixel (u, v) of an organised `width` x `height` cloud (RGB frame, metres),
/// facing the camera; `None` without enough valid neighbours on the same surface.
/// `step` is the pixel offset of the differences, `max_jump_rel` the largest depth change
/// (as a fraction of the depth) a neighbour may have to count as the same surface.
#[inline]
pub fn normal_at(
    position: &[[f32; 3]],
    width: usize,
    height: usize,
    u: usize,
    v: usize,
    step: usize,
    max_jump_rel: f32,
) -> Option<[f32; 3]> {
    let p = position[v * width + u];
    if !p[2].is_finite() {
        return None;
    }
    let max_jump = max_jump_rel * p[2];
    let near = |uu: usize, vv: usize| -> Option<[f32; 3]> {
        let q = position[vv * width + uu];
        (q[2].is_finite() && (q[2] - p[2]).abs() <= max_jump).then_some(q)
    };
    // One-sided difference when a side is missing or across an edge.
    let diff = |a: Option<[f32; 3]>, b: Option<[f32; 3]>| -> Option<[f32; 3]> {
        let (a, b) = match (a, b) {
            (Some(a), Some(b)) => (a, b),
            (Some(a), None) => (a, p),
            (None, Some(b)) => (p, b),
            (None, None) => return None,
        };
        Some([a[0] - b[0], a[1] - b[1], a[2] - b[2]])
    };
    let right = (u + step < width).then(|| near(u + step, v)).flatten();
    let left = (u >= step).then(|| near(u - step, v)).flatten();
    let down = (v + step < height).then(|| near(u, v + step)).flatten();
    let up = (v >= step).then(|| near(u, v - step)).flatten();
    let dx = diff(right, left)?;
    let dy = diff(down, up)?;
    facing_unit_normal(p, dx, dy)
}

/// An organised cloud as the normals read it: the depth and ray planes it was unprojected
/// from (SoA, so that a row's normals vectorise) and the points themselves for the general case.
#[derive(Debug, Clone, Copy)]
pub struct RowsAround<'a> {
    /// Depth per pixel, metres (NaN without valid depth).
    pub depth_m: &'a [f32],
    /// x/z of each pixel's ray (the undistortion LUT).
    pub ray_x: &'a [f32],
    /// y/z of each pixel's ray.
    pub ray_y: &'a [f32],
    /// The points `[ray_x * z, ray_y * z, z]`, metres (NaN without valid depth).
    pub position: &'a [[f32; 3]],
    /// Image width in pixels.
    pub width: usize,
    /// Image height in pixels.
    pub height: usize,
}

/// The normals of row `v` of an organised cloud into `out` (NaN where [`normal_at`] gives
/// none), adding [`flags::HAS_NORMAL`] to `flags` where there is one; bit for bit
/// [`normal_at`]. Over the interior (and the rows within `step` of the top or bottom, with the
/// one-sided vertical difference), a branch-free pass takes central differences with each
/// neighbour off the pixel's surface replaced by the pixel itself ([`normal_at`]'s one-sided
/// difference); the border columns take [`normal_at`]. `simd`: the instruction set of that pass
/// ([`simd::normals_block`]; the same bits on every one).
#[inline(always)]
pub fn normals_row<'a>(
    cloud: &RowsAround<'a>,
    v: usize,
    (step, max_jump_rel): (usize, f32),
    simd: Simd,
    out: &mut [[f32; 3]],
    flags: &mut [u8],
) {
    let (w, h, s, position) = (cloud.width, cloud.height, step, cloud.position);
    let general = |u: usize| normal_at(position, w, h, u, v, s, max_jump_rel).unwrap_or([f32::NAN; 3]);
    // Within `step` of the top (bottom) row, the neighbour above (below) is missing and
    // `normal_at` takes the one-sided difference from the pixel itself: the same as the
    // central difference with that neighbour replaced by the pixel's own row.
    if (v >= s || v + s < h) && w > 2 * s {
        let n = w - 2 * s;
        let (up_row, dn_row) = (if v >= s { v - s } else { v }, if v + s < h { v + s } else { v });
        let (c, l, r, up, dn) = ((v, s), (v, 0), (v, 2 * s), (up_row, s), (dn_row, s));
        fn plane(p: &[f32], w: usize, n: usize, (row, shift): (usize, usize)) -> &[f32] {
            &p[row * w + shift..row * w + shift + n]
        }
        let plane = |p, at| plane(p, w, n, at);
        let (z, x, y) = (cloud.depth_m, cloud.ray_x, cloud.ray_y);
        let (zc, zl, zr, zu, zd) = (plane(z, c), plane(z, l), plane(z, r), plane(z, up), plane(z, dn));
        let (xc, xl, xr, xu, xd) = (plane(x, c), plane(x, l), plane(x, r), plane(x, up), plane(x, dn));
        let (yc, yl, yr, yu, yd) = (plane(y, c), plane(y, l), plane(y, r), plane(y, up), plane(y, dn));
        let inner = &mut out[s..w - s];
        let inner_flags = &mut flags[s..w - s];
        // In blocks: the branch-free pass, which gives `normal_at`'s normal (or none) for every
        // interior pixel. The rows of each plane around row v, from column 0 (for the vector
        // pass).
        let row = |p: &'a [f32], r: usize| &p[r * w..(r + 1) * w];
        let rows = [
            [row(z, up_row), row(z, v), row(z, dn_row)],
            [row(x, up_row), row(x, v), row(x, dn_row)],
            [row(y, up_row), row(y, v), row(y, dn_row)],
        ];
        let mut start = 0;
        while start < n {
            let end = (start + NORMAL_BLOCK).min(n);
            let m = end - start;
            let (block, block_flags) = (&mut inner[start..start + m], &mut inner_flags[start..start + m]);
            // Under AVX2 eight pixels at a time, the rest here (the same bits).
            let done = simd::normals_block(simd, (&rows, s), start, max_jump_rel, block, block_flags);
            if done < m {
                fn sub(p: &[f32], start: usize, m: usize) -> &[f32] {
                    &p[start..start + m]
                }
                let sub = |p| sub(p, start + done, m - done);
                let planes = InteriorPlanes {
                    z: [sub(zc), sub(zl), sub(zr), sub(zu), sub(zd)],
                    x: [sub(xc), sub(xl), sub(xr), sub(xu), sub(xd)],
                    y: [sub(yc), sub(yl), sub(yr), sub(yu), sub(yd)],
                };
                interior_normals(&planes, max_jump_rel, &mut block[done..], &mut block_flags[done..]);
            }
            start = end;
        }
        for u in (0..s).chain(w - s..w) {
            out[u] = border_normal(cloud, (u, v), s, max_jump_rel).unwrap_or_else(|| general(u));
            flags[u] |= if out[u][0].is_nan() { 0 } else { flags::HAS_NORMAL };
        }
    } else {
        for ((o, f), u) in out.iter_mut().zip(flags.iter_mut()).zip(0..) {
            *o = general(u);
            *f |= if o[0].is_nan() { 0 } else { flags::HAS_NORMAL };
        }
    }
}

/// The planes of one block of [`normals_row`]'s branch-free pass: depth and the two ray
/// components at the pixels and at their neighbours, each `[centre, left, right, up, down]`
/// (the same length).
pub(crate) struct InteriorPlanes<'a> {
    /// Depth, metres (NaN without valid depth).
    pub(crate) z: [&'a [f32]; 5],
    /// x/z of the rays.
    pub(crate) x: [&'a [f32]; 5],
    /// y/z of the rays.
    pub(crate) y: [&'a [f32]; 5],
}

/// The branch-free pass of [`normals_row`] over one block of interior pixels: per pixel
/// [`normal_at`]'s normal, bit for bit (central differences, a neighbour off the pixel's surface
/// replaced by the pixel itself; NaN where there is none), and [`flags::HAS_NORMAL`] added where
/// there is one. [`simd::normals_block`] computes the same bits eight pixels at a time.
#[inline(always)]
pub(crate) fn interior_normals(planes: &InteriorPlanes<'_>, max_jump_rel: f32, block: &mut [[f32; 3]], block_flags: &mut [u8]) {
    let [zc, zl, zr, zu, zd] = planes.z;
    let [xc, xl, xr, xu, xd] = planes.x;
    let [yc, yl, yr, yu, yd] = planes.y;
    let m = block.len().min(block_flags.len()).min(zc.len());
    for k in 0..m {
        let zp = zc[k];
        let p = [xc[k] * zp, yc[k] * zp, zp];
        let point = |x: &[f32], y: &[f32], z: &[f32]| [x[k] * z[k], y[k] * z[k], z[k]];
        let (left, right, up, down) = (point(xl, yl, zl), point(xr, yr, zr), point(xu, yu, zu), point(xd, yd, zd));
        let max_jump = max_jump_rel * zp;
        // False for a NaN depth on either side. A neighbour off the pixel's surface is replaced
        // by the pixel itself (`normal_at`'s one-sided difference); none where both neighbours
        // along a direction are off.
        let on = |q: [f32; 3]| (q[2] - zp).abs() <= max_jump;
        let (on_r, on_l, on_d, on_u) = (on(right), on(left), on(down), on(up));
        let ok = (on_r | on_l) & (on_d | on_u);
        let or_p = |q: [f32; 3], on: bool| if on { q } else { p };
        let (right, left, down, up) = (or_p(right, on_r), or_p(left, on_l), or_p(down, on_d), or_p(up, on_u));
        let dx = [right[0] - left[0], right[1] - left[1], right[2] - left[2]];
        let dy = [down[0] - up[0], down[1] - up[1], down[2] - up[2]];
        let nrm = match facing_unit_normal(p, dx, dy) {
            Some(n) if ok => n,
            _ => [f32::NAN; 3],
        };
        block[k] = nrm;
        block_flags[k] |= if nrm[0].is_nan() { 0 } else { flags::HAS_NORMAL };
    }
}

/// [`normal_at`] for a pixel near the image border whose neighbours inside the image all lie on
/// its surface: a neighbour beyond the border replaced by the pixel itself (`normal_at`'s
/// one-sided difference), the same arithmetic; `None` where that does not hold (then
/// [`normal_at`] decides).
#[inline(always)]
fn border_normal(cloud: &RowsAround<'_>, (u, v): (usize, usize), s: usize, max_jump_rel: f32) -> Option<[f32; 3]> {
    let (w, h, position) = (cloud.width, cloud.height, cloud.position);
    let p = *position.get(v * w + u)?;
    let at = |uu: usize, vv: usize| position.get(vv * w + uu).copied();
    let left = if u >= s { at(u - s, v)? } else { p };
    let right = if u + s < w { at(u + s, v)? } else { p };
    let up = if v >= s { at(u, v - s)? } else { p };
    let down = if v + s < h { at(u, v + s)? } else { p };
    let max_jump = max_jump_rel * p[2];
    // False for a NaN depth (of the pixel too).
    let on = |q: [f32; 3]| (q[2] - p[2]).abs() <= max_jump;
    if !(on(left) & on(right) & on(up) & on(down)) {
        return None;
    }
    let dx = [right[0] - left[0], right[1] - left[1], right[2] - left[2]];
    let dy = [down[0] - up[0], down[1] - up[1], down[2] - up[2]];
    facing_unit_normal(p, dx, dy)
}

/// The unit normal `dx x dy` at point `p`, turned to face the camera; `None` if degenerate.
#[inline(always)]
pub(crate) fn facing_unit_normal(p: [f32; 3], dx: [f32; 3], dy: [f32; 3]) -> Option<[f32; 3]> {
    let mut n = [dx[1] * dy[2] - dx[2] * dy[1], dx[2] * dy[0] - dx[0] * dy[2], dx[0] * dy[1] - dx[1] * dy[0]];
    let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
    if !(len > 0.0) {
        return None;
    }
    // Face the camera: the normal points against the viewing ray.
    let s = if n[0] * p[0] + n[1] * p[1] + n[2] * p[2] > 0.0 { -1.0 / len } else { 1.0 / len };
    for c in n.iter_mut() {
        *c *= s;
    }
    Some(n)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Asserts that `normals_row` gives `normal_at`'s normals bit for bit (and the flag) on every
    /// row of the cloud made from `depth` and the rays, for steps 1-4 (1-3 take the AVX2 kernel's
    /// constant offsets, 4 the portable pass) on both paths; returns how many pixels have a
    /// normal and how many have none.
    fn rows_match_normal_at(depth: &[f32], (ray_x, ray_y): (&[f32], &[f32]), (w, h): (usize, usize)) -> (usize, usize) {
        // The points exactly as pass 1 makes them from depth and rays.
        let points: Vec<[f32; 3]> = (0..w * h).map(|i| [ray_x[i] * depth[i], ray_y[i] * depth[i], depth[i]]).collect();
        let cloud = RowsAround { depth_m: depth, ray_x, ray_y, position: &points, width: w, height: h };
        let (mut with, mut without) = (0, 0);
        for (v, simd, step) in (0..h).flat_map(|v| [1, 2, 3, 4].into_iter().flat_map(move |s| [(v, Simd::Baseline, s), (v, Simd::Avx2, s)]))
        {
            let (mut row, mut fl) = (vec![[0.0f32; 3]; w], vec![0u8; w]);
            normals_row(&cloud, v, (step, 0.05), simd, &mut row, &mut fl);
            for u in 0..w {
                let want = normal_at(&points, w, h, u, v, step, 0.05);
                (with, without) = if want.is_some() { (with + 1, without) } else { (with, without + 1) };
                assert_eq!(want.is_some(), fl[u] & flags::HAS_NORMAL != 0, "({u}, {v}) {simd:?} step {step}");
                assert_eq!(row[u].map(f32::to_bits), want.unwrap_or([f32::NAN; 3]).map(f32::to_bits), "({u}, {v}) {simd:?} step {step}");
            }
        }
        (with, without)
    }

    #[test]
    fn plane_normal_faces_the_camera_and_edges_are_skipped() {
        // A plane z = 2 + 0.5 x seen by a unit-focal camera on a 9x9 grid.
        let (w, h) = (9usize, 9usize);
        let mut pos = vec![[f32::NAN; 3]; w * h];
        for v in 0..h {
            for u in 0..w {
                let (xn, yn) = ((u as f32 - 4.0) * 0.05, (v as f32 - 4.0) * 0.05);
                let z = 2.0 / (1.0 - 0.5 * xn);
                pos[v * w + u] = [xn * z, yn * z, z];
            }
        }
        let n = normal_at(&pos, w, h, 4, 4, 2, 0.05).expect("normal");
        let want = [0.5f32, 0.0, -1.0];
        let l = (want[0] * want[0] + want[2] * want[2]).sqrt();
        for k in 0..3 {
            assert!((n[k] - want[k] / l).abs() < 1e-4, "{n:?}");
        }
        // normals_row gives normal_at's result bit for bit, inside, at the border and next
        // to a hole.
        let mut holed = pos.clone();
        holed[3 * w + 6] = [f32::NAN; 3];
        holed[6 * w + 2][2] += 0.5; // a depth edge
        for p in [&pos, &holed] {
            let depth: Vec<f32> = p.iter().map(|q| q[2]).collect();
            let ray_x: Vec<f32> = p.iter().map(|q| q[0] / q[2]).collect();
            let ray_y: Vec<f32> = p.iter().map(|q| q[1] / q[2]).collect();
            // The points exactly as pass 1 makes them from depth and rays.
            let points: Vec<[f32; 3]> = (0..w * h).map(|i| [ray_x[i] * depth[i], ray_y[i] * depth[i], depth[i]]).collect();
            let cloud = RowsAround { depth_m: &depth, ray_x: &ray_x, ray_y: &ray_y, position: &points, width: w, height: h };
            for (v, simd) in (0..h).flat_map(|v| [(v, Simd::Baseline), (v, Simd::Avx2)]) {
                let (mut row, mut fl) = (vec![[0.0f32; 3]; w], vec![0u8; w]);
                normals_row(&cloud, v, (2, 0.05), simd, &mut row, &mut fl);
                for u in 0..w {
                    let want = normal_at(&points, w, h, u, v, 2, 0.05);
                    assert_eq!(want.is_some(), fl[u] & flags::HAS_NORMAL != 0, "({u}, {v})");
                    assert_eq!(row[u].map(f32::to_bits), want.unwrap_or([f32::NAN; 3]).map(f32::to_bits), "({u}, {v})");
                }
            }
        }
        // Rows wider than a block of the interior pass: holes and an edge in later blocks.
        {
            let (w, h) = (400usize, 7usize);
            let mut depth: Vec<f32> = (0..w * h).map(|i| 0.9 + 0.002 * (i % w) as f32 + 0.001 * (i / w) as f32).collect();
            for i in [3 * w + 70, 2 * w + 131, 3 * w + 250, 2 * w + 341] {
                depth[i] = f32::NAN;
            }
            for d in depth[4 * w + 300..5 * w].iter_mut() {
                *d += 0.4; // a depth edge from column 300 of row 4 (the third block)
            }
            let ray_x: Vec<f32> = (0..w * h).map(|i| ((i % w) as f32 - 200.0) * 0.002).collect();
            let ray_y: Vec<f32> = (0..w * h).map(|i| ((i / w) as f32 - 3.0) * 0.004).collect();
            rows_match_normal_at(&depth, (&ray_x, &ray_y), (w, h));
        }
        // Dense edges and holes: every combination of neighbours on and off the pixel's surface
        // (a depth jump on about a third of the pixels, a hole on a tenth), steps 1-4, both paths.
        {
            let (w, h) = (203usize, 11usize);
            let mut state = 0x9e37_79b9_7f4a_7c15u64;
            let mut rnd = || {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                (state >> 40) as u32 % 1000
            };
            let depth: Vec<f32> = (0..w * h)
                .map(|i| match rnd() {
                    0..=99 => f32::NAN,
                    100..=399 => 1.3 + 0.001 * (i % w) as f32,
                    _ => 1.0 + 0.0015 * (i % w) as f32 + 0.0007 * (i / w) as f32,
                })
                .collect();
            let ray_x: Vec<f32> = (0..w * h).map(|i| ((i % w) as f32 - 100.0) * 0.003).collect();
            let ray_y: Vec<f32> = (0..w * h).map(|i| ((i / w) as f32 - 5.0) * 0.003).collect();
            let (with, without) = rows_match_normal_at(&depth, (&ray_x, &ray_y), (w, h));
            assert!(with > 5000 && without > 1000, "{with} with a normal, {without} without");
        }
        // Corner pixel: one-sided differences still work.
        assert!(normal_at(&pos, w, h, 0, 0, 2, 0.05).is_some());
        // An isolated point has no normal.
        let mut lone = vec![[f32::NAN; 3]; w * h];
        lone[40] = [0.0, 0.0, 1.0];
        assert!(normal_at(&lone, w, h, 4, 4, 1, 0.05).is_none());
    }
}
