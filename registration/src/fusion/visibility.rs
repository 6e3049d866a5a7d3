//! Visibility of the RGB camera's points from another camera of the rig: a z-buffer at that
//! camera's resolution (pass 1 splats the nearest depth, pass 2 tests each point against the
//! four pixels it is sampled from), with a tolerance that grows with depth.
//!
//! Pass 1 runs in parallel over rows of the RGB image, each rayon thread splatting into its own
//! buffer (no atomics); [`ZBuffer::merge`] then takes the per-pixel minimum into band 0.

use rayon::prelude::*;

use super::simd::{self, Simd};

/// Pixels per parallel task when clearing and merging.
const CHUNK: usize = 8192;
/// Image rows per parallel task of the footprint filters.
const CHUNK_ROWS: usize = 16;

/// Nearest depths (metres along the target camera's axis) of one camera, one buffer per band.
#[derive(Debug, Default, Clone)]
pub struct ZBuffer {
    width: usize,
    height: usize,
    bands: Vec<Vec<f32>>,
}

impl ZBuffer {
    /// A cleared z-buffer of `width` x `height` pixels with `bands` splat buffers (>= 1).
    pub fn new(width: usize, height: usize, bands: usize) -> Self {
        ZBuffer { width, height, bands: (0..bands.max(1)).map(|_| vec![f32::INFINITY; width * height + 1]).collect() }
    }

    /// The bands' memory, for [`crate::huge_pages::collapse`].
    pub(crate) fn spans(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        self.bands.iter().map(|b| crate::huge_pages::span(b))
    }

    /// Image width in pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Empties every band (no allocation).
    pub fn clear(&mut self) {
        for b in self.bands.iter_mut() {
            b.par_chunks_mut(CHUNK).for_each(|c| c.fill(f32::INFINITY));
        }
    }

    /// The splat buffers, one per band of pass 1: `width * height` pixels row-major and one
    /// more value after them, a sink that takes the splats of points out of view (so that the
    /// splat needs no test per point) and is never read.
    pub fn bands_mut(&mut self) -> &mut [Vec<f32>] {
        &mut self.bands
    }

    /// Takes the per-pixel minimum of all bands into band 0 (call between the two passes).
    pub fn merge(&mut self) {
        if let Some((first, rest)) = self.bands.split_first_mut() {
            if rest.is_empty() {
                return;
            }
            first.par_chunks_mut(CHUNK).enumerate().for_each(|(k, out)| {
                for other in rest.iter() {
                    for (o, x) in out.iter_mut().zip(&other[k * CHUNK..]) {
                        *o = o.min(*x);
                    }
                }
            });
        }
    }

    /// Pass 2: whether a point at sub-pixel (u, v) (inside the image) with depth `z` is the
    /// surface the camera sees there: no nearer point by more than `tol` metres was splatted into
    /// any of the four pixels a bilinear sample at (u, v) reads. Call after [`Self::merge`].
    #[inline]
    pub fn is_visible(&self, u: f32, v: f32, z: f32, tol: f32) -> bool {
        let d = &self.bands[0];
        let (u0, v0) = (u as usize, v as usize);
        let (u1, v1) = ((u0 + 1).min(self.width - 1), (v0 + 1).min(self.height - 1));
        let (r0, r1) = (v0 * self.width, v1 * self.width);
        let zmin = d[r0 + u0].min(d[r0 + u1]).min(d[r1 + u0]).min(d[r1 + u1]);
        z <= zmin + tol
    }

    /// The merged nearest depths, row-major (infinity where none), after [`Self::merge`].
    pub fn depths(&self) -> &[f32] {
        &self.bands[0][..self.width * self.height]
    }

    /// Into `out` (resized to the image): per pixel, the largest nearest-depth recorded within
    /// `radius` pixels (a square window), 0 where none was; after [`Self::merge`]. A point whose
    /// depth is well below it sits at a depth edge within `radius` pixels.
    pub fn farthest_within(&self, radius: usize, out: &mut Vec<f32>, row: &mut Vec<f32>) {
        self.farthest_in_window(Simd::Baseline, (radius, radius), out, row);
    }

    /// Into `out`: per pixel, the largest of [`Self::farthest_within`]`(radius)` over the 2x2
    /// pixels a bilinear footprint with its top-left at that pixel reads (the last column and
    /// row stand for their missing neighbours), i.e. the farthest nearest-depth within `radius`
    /// pixels of that footprint; 0 where none. Pass 2 reads one value per point instead of four.
    pub fn farthest_near_footprint(&self, simd: Simd, radius: usize, out: &mut Vec<f32>, row: &mut Vec<f32>) {
        self.farthest_in_window(simd, (radius, radius + 1), out, row);
    }

    /// The separable max filter of the nearest depths (infinity read as 0) over the window from
    /// `before` pixels before to `after` pixels after each pixel, in both axes, clipped at the
    /// border. The maximum of non-negative values does not depend on the order it is taken in.
    fn farthest_in_window(&self, simd: Simd, (before, after): (usize, usize), out: &mut Vec<f32>, row: &mut Vec<f32>) {
        let (w, h) = (self.width, self.height);
        out.resize(w * h, 0.0);
        row.resize(w * h, 0.0);
        if w == 0 || h == 0 {
            return;
        }
        let depths = self.depths();
        // Horizontal pass into `row`, then vertical into `out`.
        row.par_chunks_mut(CHUNK_ROWS * w)
            .zip(depths.par_chunks(CHUNK_ROWS * w))
            .for_each(|(dst, src)| simd::max_rows(simd, src, w, (before, after), dst));
        let row = &*row;
        out.par_chunks_mut(CHUNK_ROWS * w)
            .enumerate()
            .for_each(|(t, dst)| simd::max_columns(simd, row, (w, t * CHUNK_ROWS), (before, after), dst));
    }

    /// Into `out` (resized to `stride` x height, `stride` >= width): per pixel, the smallest
    /// nearest-depth of the 2x2 pixels a bilinear footprint with its top-left at that pixel
    /// reads (the last column and row stand for their missing neighbours: as
    /// [`crate::fusion::align::Footprint::min`]), in rows of `stride` values (infinity past the
    /// width); after [`Self::merge`]. Pass 2 reads one value per point instead of four.
    pub fn nearest_in_footprint(&self, simd: Simd, stride: usize, out: &mut Vec<f32>) {
        let (w, h) = (self.width, self.height);
        let stride = stride.max(w);
        out.resize(stride * h, f32::INFINITY);
        if w == 0 || h == 0 {
            return;
        }
        let depths = self.depths();
        out.par_chunks_mut(CHUNK_ROWS * stride)
            .enumerate()
            .for_each(|(t, dst)| simd::min_quads(simd, depths, (w, stride, t * CHUNK_ROWS), dst));
    }

    /// [`Self::nearest_in_footprint`]'s values after a [`Self::merge`], into `out`: with two bands
    /// in one pass that reads both (no merged band written and read back; band 0 is then left
    /// unmerged, so [`Self::depths`], [`Self::nearest`] and [`Self::is_visible`] want a
    /// [`Self::merge`] first), else as the two calls.
    pub fn merged_nearest_in_footprint(&mut self, simd: Simd, stride: usize, out: &mut Vec<f32>) {
        let [first, second] = self.bands.as_slice() else {
            self.merge();
            return self.nearest_in_footprint(simd, stride, out);
        };
        let (w, h) = (self.width, self.height);
        let stride = stride.max(w);
        out.resize(stride * h, f32::INFINITY);
        if w == 0 || h == 0 {
            return;
        }
        let (a, b) = (&first[..w * h], &second[..w * h]);
        out.par_chunks_mut(CHUNK_ROWS * stride)
            .enumerate()
            .for_each(|(t, dst)| simd::min_quads2(simd, (a, b), (w, stride, t * CHUNK_ROWS), dst));
    }

    /// The nearest depth recorded at a pixel (infinity if none), after [`Self::merge`].
    pub fn nearest(&self, iu: usize, iv: usize) -> f32 {
        self.bands[0][iv * self.width + iu]
    }
}

/// `a` if it is not below `b`, else `b` (plain comparison, for buffers without NaN).
#[inline(always)]
fn min_of(a: f32, b: f32) -> f32 {
    if b < a {
        b
    } else {
        a
    }
}

/// `a` if it is not above `b`, else `b` (plain comparison, for buffers without NaN).
#[inline(always)]
fn max_of(a: f32, b: f32) -> f32 {
    if b > a {
        b
    } else {
        a
    }
}

/// Rows of [`ZBuffer::nearest_in_footprint`]: into the rows of `out` (`stride` >= `width` values
/// each, image rows from `first`), `min(min(d00, d01), min(d10, d11))` of the `width`-wide image
/// `depths`, infinity past the width.
#[inline(always)]
pub(super) fn min_quads(depths: &[f32], (width, stride, first): (usize, usize, usize), out: &mut [f32]) {
    let w = width;
    let h = depths.len() / w;
    for (k, o) in out.chunks_exact_mut(stride).enumerate() {
        let (o, pad) = o.split_at_mut(w);
        pad.fill(f32::INFINITY);
        let (v0, v1) = (first + k, (first + k + 1).min(h - 1));
        let (r0, r1) = (&depths[v0 * w..(v0 + 1) * w], &depths[v1 * w..(v1 + 1) * w]);
        let quads = o[..w - 1].iter_mut().zip(r0.iter().zip(&r0[1..])).zip(r1.iter().zip(&r1[1..]));
        for ((o, (&a, &b)), (&c, &d)) in quads {
            *o = min_of(min_of(a, b), min_of(c, d));
        }
        o[w - 1] = min_of(min_of(r0[w - 1], r0[w - 1]), min_of(r1[w - 1], r1[w - 1]));
    }
}

/// [`min_quads`] of the per-pixel minimum of two bands `a` and `b` (of `width`-wide rows), without
/// forming it: per footprint the minimum over its four pixels of each band, then of the two
/// (the same value: the bands hold no NaN).
#[inline(always)]
pub(super) fn min_quads2((a, b): (&[f32], &[f32]), (width, stride, first): (usize, usize, usize), out: &mut [f32]) {
    let w = width;
    let h = a.len().min(b.len()) / w;
    for (k, o) in out.chunks_exact_mut(stride).enumerate() {
        let (o, pad) = o.split_at_mut(w);
        pad.fill(f32::INFINITY);
        let (v0, v1) = (first + k, (first + k + 1).min(h - 1));
        let (a0, a1) = (&a[v0 * w..(v0 + 1) * w], &a[v1 * w..(v1 + 1) * w]);
        let (b0, b1) = (&b[v0 * w..(v0 + 1) * w], &b[v1 * w..(v1 + 1) * w]);
        let quads = o[..w - 1].iter_mut().zip(a0.iter().zip(&a0[1..]).zip(a1.iter().zip(&a1[1..])));
        let quads = quads.zip(b0.iter().zip(&b0[1..]).zip(b1.iter().zip(&b1[1..])));
        for ((o, ((&a00, &a01), (&a10, &a11))), ((&b00, &b01), (&b10, &b11))) in quads {
            let qa = min_of(min_of(a00, a01), min_of(a10, a11));
            let qb = min_of(min_of(b00, b01), min_of(b10, b11));
            *o = min_of(qa, qb);
        }
        let qa = min_of(min_of(a0[w - 1], a0[w - 1]), min_of(a1[w - 1], a1[w - 1]));
        let qb = min_of(min_of(b0[w - 1], b0[w - 1]), min_of(b1[w - 1], b1[w - 1]));
        o[w - 1] = min_of(qa, qb);
    }
}

/// Horizontal pass of the farthest-depth filter: per pixel of each `width`-wide row of
/// `depths`, the largest finite depth (infinity read as 0) from `before` pixels before to
/// `after` pixels after it, clipped at the row's ends.
#[inline(always)]
pub(super) fn max_rows(depths: &[f32], width: usize, (before, after): (usize, usize), out: &mut [f32]) {
    let w = width;
    let finite = |d: f32| if d < f32::INFINITY { d } else { 0.0 };
    for (src, dst) in depths.chunks_exact(w).zip(out.chunks_exact_mut(w)) {
        for (o, &d) in dst.iter_mut().zip(src) {
            *o = finite(d);
        }
        for s in 1..=after.min(w - 1) {
            for (o, &d) in dst[..w - s].iter_mut().zip(&src[s..]) {
                *o = max_of(*o, finite(d));
            }
        }
        for s in 1..=before.min(w - 1) {
            for (o, &d) in dst[s..].iter_mut().zip(&src[..w - s]) {
                *o = max_of(*o, finite(d));
            }
        }
    }
}

/// Vertical pass of the farthest-depth filter: into the rows of `out` (image rows from
/// `first`), the largest of the rows of `rows` (`width` wide) from `before` rows above to
/// `after` rows below, clipped at the image's top and bottom.
#[inline(always)]
pub(super) fn max_columns(rows: &[f32], (width, first): (usize, usize), (before, after): (usize, usize), out: &mut [f32]) {
    let w = width;
    let h = rows.len() / w;
    for (k, dst) in out.chunks_exact_mut(w).enumerate() {
        let v = first + k;
        let (lo, hi) = (v.saturating_sub(before), (v + after).min(h - 1));
        dst.copy_from_slice(&rows[lo * w..(lo + 1) * w]);
        for vv in lo + 1..=hi {
            for (o, &d) in dst.iter_mut().zip(&rows[vv * w..(vv + 1) * w]) {
                *o = max_of(*o, d);
            }
        }
    }
}

/// The splat rule, point by point (the fuser computes the same nearest pixel for a whole row in
/// `align::TargetCamera::project_row`): records a point at sub-pixel (u, v) with depth `z` > 0
/// in its nearest pixel of one band's buffer of [`ZBuffer::bands_mut`] (`width` pixels wide,
/// `(band.len() - 1) / width` rows before the sink; an empty buffer ignores every point). NaN
/// positions are ignored.
#[inline(always)]
pub fn splat(band: &mut [f32], width: usize, u: f32, v: f32, z: f32) {
    if width == 0 || band.is_empty() {
        return;
    }
    let height = (band.len() - 1) / width;
    if !(u > -0.5 && v > -0.5 && u < width as f32 && v < height as f32) {
        return;
    }
    // In range (checked above): rounding to the nearest pixel by truncating u + 0.5 >= 0.
    let (iu, iv) = ((u + 0.5) as i32 as usize, (v + 0.5) as i32 as usize);
    if iu < width && iv < height {
        let d = &mut band[iv * width + iu];
        if z < *d {
            *d = z;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearer_surface_hides_farther_points_but_not_itself() {
        let mut zb = ZBuffer::new(8, 6, 2);
        let w = zb.width();
        {
            let bands = zb.bands_mut();
            splat(&mut bands[0], w, 3.2, 2.9, 2.0);
            splat(&mut bands[1], w, 3.4, 3.1, 1.0);
            splat(&mut bands[1], w, -3.0, 100.0, 0.5); // outside: ignored
            splat(&mut bands[1], w, 100.0, 1.0, 0.5);
        }
        zb.merge();
        assert_eq!(zb.nearest(3, 3), 1.0);
        assert!(zb.is_visible(3.1, 3.0, 1.01, 0.02));
        assert!(!zb.is_visible(3.1, 3.0, 2.0, 0.02));
        assert!(zb.is_visible(6.0, 1.0, 5.0, 0.0), "empty pixels hide nothing");
        zb.clear();
        assert!(zb.is_visible(3.1, 3.0, 2.0, 0.0));
    }

    #[test]
    fn farthest_within_sees_the_background_next_to_a_bar() {
        // A bar (1.4 m) two pixels wide in front of a wall (1.5 m); one pixel has no point.
        let mut zb = ZBuffer::new(8, 3, 1);
        let w = zb.width();
        for y in 0..3 {
            for x in 0..8 {
                let z = if x == 3 || x == 4 { 1.4 } else { 1.5 };
                if (x, y) != (7, 0) {
                    splat(&mut zb.bands_mut()[0], w, x as f32, y as f32, z);
                }
            }
        }
        zb.merge();
        let (mut far, mut rows) = (Vec::new(), Vec::new());
        zb.farthest_within(1, &mut far, &mut rows);
        // The bar's pixels see the wall one pixel away; nothing is farther than the wall.
        assert_eq!(far[8 + 3], 1.5);
        assert_eq!(far[8 + 4], 1.5);
        assert!(far.iter().all(|&d| d == 1.5), "{far:?}");
        // Radius 0 is the z-buffer itself, with 0 where no point landed.
        zb.farthest_within(0, &mut far, &mut rows);
        assert_eq!((far[3], far[7]), (1.4, 0.0));
    }

    #[test]
    fn the_two_band_footprint_minimum_is_the_merged_ones() {
        // Two ragged bands (each pixel splatted into one, both or none), in several row tasks.
        let (w, h) = (37usize, 41usize);
        let mut zb = ZBuffer::new(w, h, 2);
        for i in 0..w * h {
            let (u, v, z) = ((i % w) as f32, (i / w) as f32, 1.0 + ((i * 37) % 23) as f32 * 0.05);
            if i % 3 != 0 {
                splat(&mut zb.bands_mut()[i % 2], w, u, v, z);
            }
            if i % 7 == 0 {
                splat(&mut zb.bands_mut()[1 - i % 2], w, u, v, z - 0.01);
            }
        }
        for simd in [Simd::Baseline, Simd::Avx2] {
            let (mut fused, mut want) = (Vec::new(), Vec::new());
            zb.clone().merged_nearest_in_footprint(simd, w + 3, &mut fused);
            let mut merged = zb.clone();
            merged.merge();
            merged.nearest_in_footprint(simd, w + 3, &mut want);
            assert_eq!(fused.len(), (w + 3) * h);
            assert!(want.iter().any(|x| x.is_finite()) && want.iter().any(|x| x.is_infinite()));
            assert_eq!(
                fused.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                want.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                "{simd:?}"
            );
        }
    }

    #[test]
    fn footprint_filters_are_the_min_and_max_over_the_four_pixels() {
        use crate::fusion::align::Footprint;
        // A ragged z-buffer: some pixels empty, depths from a hash.
        let (w, h) = (13usize, 9usize);
        let mut zb = ZBuffer::new(w, h, 1);
        for i in 0..w * h {
            if (i * 7) % 5 != 0 {
                splat(&mut zb.bands_mut()[0], w, (i % w) as f32, (i / w) as f32, 1.0 + ((i * 37) % 23) as f32 * 0.05);
            }
        }
        zb.merge();
        for simd in [Simd::Baseline, Simd::Avx2] {
            let (mut near, mut far, mut far_fp, mut rows) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
            zb.nearest_in_footprint(simd, w + 1, &mut near);
            zb.farthest_within(2, &mut far, &mut rows);
            zb.farthest_near_footprint(simd, 2, &mut far_fp, &mut rows);
            for v in 0..h {
                for u in 0..w {
                    let fp = Footprint::at(w, h, u as f32 + 0.5f32.min((w - 1 - u) as f32), v as f32).expect("inside");
                    assert_eq!(fp.idx[0], v * w + u);
                    assert_eq!(near[v * (w + 1) + u].to_bits(), fp.min(zb.depths()).to_bits(), "({u}, {v})");
                    assert_eq!(far_fp[v * w + u].to_bits(), fp.max(&far).to_bits(), "({u}, {v})");
                }
                assert_eq!(near[v * (w + 1) + w], f32::INFINITY, "padding of row {v}");
            }
        }
    }
}
