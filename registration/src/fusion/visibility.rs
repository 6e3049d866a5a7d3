//! Visibility of the RGB camera's points from another camera of the rig: a z-buffer at that
//! camera's resolution (pass 1 splats the nearest depth, pass 2 tests each point against the
//! four pixels it is sampled from), with a tolerance that grows with depth.

use std::sync::atomic::{AtomicU32, Ordering};

use rayon::prelude::*;

/// Depth of an empty z-buffer pixel (as f32 bits; positive floats order like their bits).
const EMPTY: u32 = 0x7f80_0000; // +inf

/// A z-buffer of nearest depths (metres along the target camera's axis), shared across threads.
#[derive(Debug, Default)]
pub struct ZBuffer {
    width: usize,
    height: usize,
    depth: Vec<AtomicU32>,
}

impl ZBuffer {
    /// A cleared z-buffer of `width` x `height` pixels.
    pub fn new(width: usize, height: usize) -> Self {
        ZBuffer { width, height, depth: (0..width * height).map(|_| AtomicU32::new(EMPTY)).collect() }
    }

    /// Empties every pixel (no allocation).
    pub fn clear(&mut self) {
        self.depth.par_chunks_mut(4096).for_each(|c| c.iter_mut().for_each(|d| *d.get_mut() = EMPTY));
    }

    /// Pass 1: records a point at sub-pixel (u, v) with depth `z` > 0 in its nearest pixel.
    #[inline]
    pub fn splat(&self, u: f32, v: f32, z: f32) {
        if !(u > -0.5 && v > -0.5) {
            return;
        }
        let (iu, iv) = ((u + 0.5) as usize, (v + 0.5) as usize);
        if iu < self.width && iv < self.height {
            self.depth[iv * self.width + iu].fetch_min(z.to_bits(), Ordering::Relaxed);
        }
    }

    /// The nearest depth recorded at a pixel (infinity if none).
    #[inline]
    pub fn nearest(&self, iu: usize, iv: usize) -> f32 {
        f32::from_bits(self.depth[iv * self.width + iu].load(Ordering::Relaxed))
    }

    /// Pass 2: whether a point at sub-pixel (u, v) (inside the image) with depth `z` is the
    /// surface the camera sees there: no nearer point by more than `tol` metres was splatted into
    /// any of the four pixels a bilinear sample at (u, v) reads.
    #[inline]
    pub fn is_visible(&self, u: f32, v: f32, z: f32, tol: f32) -> bool {
        let (u0, v0) = (u as usize, v as usize);
        let (u1, v1) = ((u0 + 1).min(self.width - 1), (v0 + 1).min(self.height - 1));
        let zmin = self.nearest(u0, v0).min(self.nearest(u1, v0)).min(self.nearest(u0, v1)).min(self.nearest(u1, v1));
        z <= zmin + tol
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearer_surface_hides_farther_points_but_not_itself() {
        let mut zb = ZBuffer::new(8, 6);
        zb.splat(3.2, 2.9, 2.0);
        zb.splat(3.4, 3.1, 1.0);
        assert_eq!(zb.nearest(3, 3), 1.0);
        assert!(zb.is_visible(3.1, 3.0, 1.01, 0.02));
        assert!(!zb.is_visible(3.1, 3.0, 2.0, 0.02));
        assert!(zb.is_visible(6.0, 1.0, 5.0, 0.0), "empty pixels hide nothing");
        zb.clear();
        assert!(zb.is_visible(3.1, 3.0, 2.0, 0.0));
        zb.splat(-3.0, 100.0, 1.0); // outside: ignored
    }
}
