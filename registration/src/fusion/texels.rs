//! Pass B's copy of the thermal camera's image laid out so that one point's bilinear footprint
//! is read with one contiguous load instead of six to nine scattered ones.
//!
//! The layout is indexed by the footprint codes of `align::TargetCamera::project_row`: the
//! top-left pixel's index `v * (width + 1) + u` in a layout padded by one column, so that a
//! footprint on the last column reads its missing neighbours from the repeated last column (as
//! [`super::align::Footprint::at`] clamps them). The values are copies: sampling them gives the
//! same results bit for bit. (The UV images are read in place: `simd::pair_samples`.)

use rayon::prelude::*;

use super::simd::{self, Simd};

/// Rows per parallel task.
const CHUNK_ROWS: usize = 16;

/// One bilinear footprint of the thermal image with its visibility inputs:
/// `[near, far, d00, d01, d10, d11, d01 - d00, d11 - d10]` (nearest depth of the footprint and
/// farthest depth within the edge radius, metres; the four pixels top-left, top-right,
/// bottom-left, bottom-right, and the top and bottom rows' differences, kelvin). 32 bytes: one
/// AVX load. Pass B reads the differences (the same subtractions it would make) and so every
/// 8th value: an interleaved load group without a gap at its end, which the vectoriser runs
/// without a scalar epilogue.
pub(super) type Texel = [f32; 8];

/// Into `out` (resized to `(width + 1) * height`): the [`Texel`] of every footprint top-left of
/// a `width` x `height` image `data`, with `near` and `far` (per top-left, unpadded, as
/// `visibility::ZBuffer::nearest_in_footprint` and `farthest_near_footprint` make them; `far`
/// None: 0). The padding column is zero (no code points there). The rows run on `simd`.
pub(super) fn thermal_texels(
    simd: Simd,
    data: &[f32],
    near: &[f32],
    far: Option<&[f32]>,
    (width, height): (usize, usize),
    out: &mut Vec<Texel>,
) {
    let (w, h) = (width, height);
    let stride = w + 1;
    out.resize(stride * h, [0.0; 8]);
    if w == 0 || h == 0 || data.len() < w * h || near.len() < w * h || far.is_some_and(|f| f.len() < w * h) {
        out.fill([0.0; 8]);
        return;
    }
    out.par_chunks_mut(CHUNK_ROWS * stride).enumerate().for_each(|(t, rows)| {
        for (k, row) in rows.chunks_exact_mut(stride).enumerate() {
            let v = t * CHUNK_ROWS + k;
            let v1 = (v + 1).min(h - 1);
            let (top, bottom) = (&data[v * w..(v + 1) * w], &data[v1 * w..(v1 + 1) * w]);
            let nr = &near[v * w..(v + 1) * w];
            match far {
                Some(f) => simd::texel_row_far(simd, &mut row[..w], (nr, &f[v * w..(v + 1) * w]), (top, bottom)),
                // No far image: 0 (`nr` only stands in for the row, unread).
                None => simd::texel_row_near(simd, &mut row[..w], (nr, nr), (top, bottom)),
            }
            row[w] = [0.0; 8];
        }
    });
}

/// One row of [`Texel`]s from the row's nearest and far depths (the far ones 0 unless `FAR`)
/// and its top and bottom image rows: the right neighbours read one column on (the last column
/// repeats itself), in a loop without per-column clamping or bounds checks so that it
/// vectorises.
#[inline(always)]
pub(super) fn texel_row<const FAR: bool>(row: &mut [Texel], (near, far): (&[f32], &[f32]), (top, bottom): (&[f32], &[f32])) {
    let w = row.len();
    if w == 0 || near.len() < w || far.len() < w || top.len() < w || bottom.len() < w {
        return;
    }
    let texel = |u: usize, (d00, d01, d10, d11): (f32, f32, f32, f32)| {
        [near[u], if FAR { far[u] } else { 0.0 }, d00, d01, d10, d11, d01 - d00, d11 - d10]
    };
    let (inner, last) = row.split_at_mut(w - 1);
    let (top1, bottom1) = (&top[1..w], &bottom[1..w]);
    for (u, t) in inner.iter_mut().enumerate() {
        *t = texel(u, (top[u], top1[u], bottom[u], bottom1[u]));
    }
    last[0] = texel(w - 1, (top[w - 1], top[w - 1], bottom[w - 1], bottom[w - 1]));
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fusion::align::Footprint;

    #[test]
    fn texels_hold_the_footprints_pixels() {
        let (w, h) = (7usize, 5usize);
        let data: Vec<f32> = (0..w * h).map(|i| ((i * 37) % 29) as f32 * 0.5 + 280.0).collect();
        let near: Vec<f32> = (0..w * h).map(|i| 1.0 + i as f32 * 0.01).collect();
        let far: Vec<f32> = (0..w * h).map(|i| 2.0 + i as f32 * 0.01).collect();
        for simd in [Simd::Baseline, Simd::Avx2] {
            let mut tex = Vec::new();
            thermal_texels(simd, &data, &near, Some(&far), (w, h), &mut tex);
            let s = w + 1;
            for v in 0..h {
                for u in 0..w {
                    let c = v * s + u;
                    let fp = Footprint::from_code(c as u32, w, h, 0.0, 0.0).expect("inside");
                    let [i00, i01, i10, i11] = fp.idx;
                    let (d00, d01, d10, d11) = (data[i00], data[i01], data[i10], data[i11]);
                    assert_eq!(tex[c], [near[i00], far[i00], d00, d01, d10, d11, d01 - d00, d11 - d10], "({u}, {v})");
                }
            }
            // No far image: 0 (no point is farther than it).
            thermal_texels(simd, &data, &near, None, (w, h), &mut tex);
            assert!(tex.iter().all(|t| t[1] == 0.0));
        }
    }
}
