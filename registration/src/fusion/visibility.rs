//! Visibility of the RGB camera's points from another camera of the rig: a z-buffer at that
//! camera's resolution (pass 1 splats the nearest depth, pass 2 tests each point against the
//! four pixels it is sampled from), with a tolerance that grows with depth.
//!
//! Pass 1 runs in parallel over horizontal bands of the RGB image, each splatting into its own
//! buffer (no atomics); [`ZBuffer::merge`] then takes the per-pixel minimum into band 0.

use rayon::prelude::*;

/// Pixels per parallel task when clearing and merging.
const CHUNK: usize = 8192;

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
        ZBuffer { width, height, bands: (0..bands.max(1)).map(|_| vec![f32::INFINITY; width * height]).collect() }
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

    /// The splat buffers, one per band of pass 1.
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
        &self.bands[0]
    }

    /// Into `out` (resized to the image): per pixel, the largest nearest-depth recorded within
    /// `radius` pixels (a square window), 0 where none was; after [`Self::merge`]. A point whose
    /// depth is well below it sits at a depth edge within `radius` pixels.
    pub fn farthest_within(&self, radius: usize, out: &mut Vec<f32>, row: &mut Vec<f32>) {
        let (w, h) = (self.width, self.height);
        let depths = &self.bands[0];
        out.resize(w * h, 0.0);
        row.resize(w * h, 0.0);
        let finite = |d: f32| if d < f32::INFINITY { d } else { 0.0 };
        let max = |a: f32, b: f32| if b > a { b } else { a };
        // Horizontal pass into `row`, then vertical into `out` (a separable max filter).
        for y in 0..h {
            let src = &depths[y * w..(y + 1) * w];
            let dst = &mut row[y * w..(y + 1) * w];
            for (x, d) in dst.iter_mut().enumerate() {
                let (a, b) = (x.saturating_sub(radius), (x + radius + 1).min(w));
                *d = src[a..b].iter().fold(0.0, |m, &v| max(m, finite(v)));
            }
        }
        for y in 0..h {
            let (a, b) = (y.saturating_sub(radius), (y + radius + 1).min(h));
            let dst = &mut out[y * w..(y + 1) * w];
            dst.fill(0.0);
            for yy in a..b {
                for (o, &v) in dst.iter_mut().zip(&row[yy * w..(yy + 1) * w]) {
                    *o = max(*o, v);
                }
            }
        }
    }

    /// The nearest depth recorded at a pixel (infinity if none), after [`Self::merge`].
    pub fn nearest(&self, iu: usize, iv: usize) -> f32 {
        self.bands[0][iv * self.width + iu]
    }
}

/// The splat rule, point by point (the fuser computes the same nearest pixel for a whole row in
/// `align::TargetCamera::project_row`): records a point at sub-pixel (u, v) with depth `z` > 0
/// in its nearest pixel of one band's buffer (`width` pixels wide, `band.len() / width` rows; an empty buffer ignores every
/// point). NaN positions are ignored.
#[inline(always)]
pub fn splat(band: &mut [f32], width: usize, u: f32, v: f32, z: f32) {
    if width == 0 {
        return;
    }
    let height = band.len() / width;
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
}
