//! Surface normals from the organised cloud of the depth image: the cross product of central
//! differences along the image rows and columns, skipping neighbours across depth edges.

use crate::cloud::flags;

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

/// The normals of row `v` of an organised `width` x `height` cloud into `out` (NaN where
/// [`normal_at`] gives none), adding [`flags::HAS_NORMAL`] to `flags` where there is one;
/// bit for bit [`normal_at`], with [`normal_at_fast`]'s shortcut inlined over the interior.
pub fn normals_row(
    position: &[[f32; 3]],
    width: usize,
    height: usize,
    v: usize,
    step: usize,
    max_jump_rel: f32,
    out: &mut [[f32; 3]],
    flags: &mut [u8],
) {
    let (w, s) = (width, step);
    let mut put = |u: usize, n: Option<[f32; 3]>, out: &mut [[f32; 3]]| {
        out[u] = n.unwrap_or([f32::NAN; 3]);
        if n.is_some() {
            flags[u] |= flags::HAS_NORMAL;
        }
    };
    if !(v >= s && v + s < height && w > 2 * s) {
        for u in 0..w {
            put(u, normal_at(position, w, height, u, v, s, max_jump_rel), out);
        }
        return;
    }
    for u in (0..s).chain(w - s..w) {
        put(u, normal_at(position, w, height, u, v, s, max_jump_rel), out);
    }
    let row = &position[v * w..(v + 1) * w];
    let (up, down) = (&position[(v - s) * w..(v - s + 1) * w], &position[(v + s) * w..(v + s + 1) * w]);
    let inner = row[s..w - s].iter().zip(row[..w - 2 * s].iter().zip(&row[2 * s..])).zip(up[s..w - s].iter().zip(&down[s..w - s]));
    for (k, ((&p, (&left, &right)), (&up, &down))) in inner.enumerate() {
        let max_jump = max_jump_rel * p[2];
        // False for a NaN depth on either side, so such pixels take the general path.
        let on = |q: [f32; 3]| (q[2] - p[2]).abs() <= max_jump;
        let n = if on(right) & on(left) & on(down) & on(up) {
            let dx = [right[0] - left[0], right[1] - left[1], right[2] - left[2]];
            let dy = [down[0] - up[0], down[1] - up[1], down[2] - up[2]];
            facing_unit_normal(p, dx, dy)
        } else {
            normal_at(position, w, height, s + k, v, s, max_jump_rel)
        };
        put(s + k, n, out);
    }
}

/// [`normal_at`] with a fast path for the common case, a pixel at least `step` pixels inside
/// the image whose four neighbours all lie on its surface (plain central differences); the
/// result is bit for bit that of [`normal_at`].
#[inline(always)]
pub fn normal_at_fast(
    position: &[[f32; 3]],
    width: usize,
    height: usize,
    u: usize,
    v: usize,
    step: usize,
    max_jump_rel: f32,
) -> Option<[f32; 3]> {
    if u >= step && u + step < width && v >= step && v + step < height {
        let i = v * width + u;
        let p = position[i];
        let max_jump = max_jump_rel * p[2];
        let (right, left, down, up) = (position[i + step], position[i - step], position[i + step * width], position[i - step * width]);
        // False for a NaN depth on either side, so such pixels take the general path.
        let on = |q: [f32; 3]| (q[2] - p[2]).abs() <= max_jump;
        if on(right) & on(left) & on(down) & on(up) {
            let dx = [right[0] - left[0], right[1] - left[1], right[2] - left[2]];
            let dy = [down[0] - up[0], down[1] - up[1], down[2] - up[2]];
            return facing_unit_normal(p, dx, dy);
        }
    }
    normal_at(position, width, height, u, v, step, max_jump_rel)
}

/// The unit normal `dx x dy` at point `p`, turned to face the camera; `None` if degenerate.
#[inline(always)]
fn facing_unit_normal(p: [f32; 3], dx: [f32; 3], dy: [f32; 3]) -> Option<[f32; 3]> {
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
        // The fast path gives the general path's result bit for bit, inside, at the border
        // and next to a hole.
        let mut holed = pos.clone();
        holed[3 * w + 6] = [f32::NAN; 3];
        for p in [&pos, &holed] {
            for v in 0..h {
                for u in 0..w {
                    let (a, b) = (normal_at_fast(p, w, h, u, v, 2, 0.05), normal_at(p, w, h, u, v, 2, 0.05));
                    assert_eq!(a.map(|n| n.map(f32::to_bits)), b.map(|n| n.map(f32::to_bits)), "({u}, {v})");
                }
                let (mut row, mut fl) = (vec![[0.0f32; 3]; w], vec![0u8; w]);
                normals_row(p, w, h, v, 2, 0.05, &mut row, &mut fl);
                for u in 0..w {
                    let want = normal_at(p, w, h, u, v, 2, 0.05);
                    assert_eq!(want.is_some(), fl[u] & flags::HAS_NORMAL != 0);
                    assert_eq!(row[u].map(f32::to_bits), want.unwrap_or([f32::NAN; 3]).map(f32::to_bits), "row ({u}, {v})");
                }
            }
        }
        let want = [0.5f32, 0.0, -1.0];
        let l = (want[0] * want[0] + want[2] * want[2]).sqrt();
        for k in 0..3 {
            assert!((n[k] - want[k] / l).abs() < 1e-4, "{n:?}");
        }
        // Corner pixel: one-sided differences still work.
        assert!(normal_at(&pos, w, h, 0, 0, 2, 0.05).is_some());
        // An isolated point has no normal.
        let mut lone = vec![[f32::NAN; 3]; w * h];
        lone[40] = [0.0, 0.0, 1.0];
        assert!(normal_at(&lone, w, h, 4, 4, 1, 0.05).is_none());
    }
}
