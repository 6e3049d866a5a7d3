//! The fused multispectral cloud of one RGB-D frame: a struct of arrays, organised on the RGB
//! image grid (one entry per RGB pixel, row-major), in the RGB camera frame.

use sensors::Stamp;

/// Per-point flag bits of a [`FusedCloud`].
pub mod flags {
    /// The pixel has a valid depth, so the point has a position and normal.
    pub const VALID_DEPTH: u8 = 1 << 0;
    /// The thermal camera observed the point (in its view and not hidden by nearer surfaces).
    pub const SEEN_THERMAL: u8 = 1 << 1;
    /// The UV camera observed the point.
    pub const SEEN_UV: u8 = 1 << 2;
    /// The point's temperature is above the hot threshold (eq. 7, thermal).
    pub const HOT: u8 = 1 << 3;
    /// The point's UV score is above the UV threshold (eq. 7, UV).
    pub const UV_HIGHLIGHT: u8 = 1 << 4;
    /// The point has a usable surface normal.
    pub const HAS_NORMAL: u8 = 1 << 5;
}

/// One frame's fused cloud. Every vector has `width * height` entries; entries without valid
/// depth have NaN position and normal and only carry their RGB colour ("bad points").
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FusedCloud {
    /// RGB image width in pixels.
    pub width: u32,
    /// RGB image height in pixels.
    pub height: u32,
    /// Stamp of the RGB-D frame.
    pub stamp: Stamp,
    /// Position in the RGB camera frame, metres (NaN without depth).
    pub position: Vec<[f32; 3]>,
    /// Unit surface normal in the RGB camera frame, facing the camera (NaN where unknown).
    pub normal: Vec<[f32; 3]>,
    /// Colour of the RGB camera.
    pub rgb: Vec<[u8; 3]>,
    /// Temperature in kelvin as the thermal camera saw it (NaN when not observed).
    pub temperature: Vec<f32>,
    /// UV intensity as sampled from the UV image, in its own units (NaN when not observed).
    pub uv: Vec<f32>,
    /// Processed UV value (sharpened, normalised) that the UV threshold is applied to (NaN when not observed).
    pub uv_score: Vec<f32>,
    /// [`flags`] bits.
    pub flags: Vec<u8>,
    /// Thermal stamp minus RGB-D stamp used for this frame, seconds (None without thermal).
    pub thermal_skew_s: Option<f64>,
    /// UV stamp minus RGB-D stamp used for this frame, seconds (None without UV).
    pub uv_skew_s: Option<f64>,
}

impl FusedCloud {
    /// An empty cloud sized for a `width` x `height` RGB image (all entries without depth).
    pub fn new(width: u32, height: u32) -> Self {
        let mut c = FusedCloud::default();
        c.resize(width, height);
        c
    }

    /// Resizes every array for a `width` x `height` image and resets all entries, reusing the
    /// allocations (no allocation when the size is unchanged).
    pub fn resize(&mut self, width: u32, height: u32) {
        let n = width as usize * height as usize;
        self.width = width;
        self.height = height;
        let nan3 = [f32::NAN; 3];
        reset(&mut self.position, n, nan3);
        reset(&mut self.normal, n, nan3);
        reset(&mut self.rgb, n, [0, 0, 0]);
        reset(&mut self.temperature, n, f32::NAN);
        reset(&mut self.uv, n, f32::NAN);
        reset(&mut self.uv_score, n, f32::NAN);
        reset(&mut self.flags, n, 0);
        // The arrays on huge pages, also across their boundaries (see `huge_pages`).
        use crate::huge_pages::{collapse, span};
        let (p, nrm, c) = (span(&self.position), span(&self.normal), span(&self.rgb));
        let (t, u, s, f) = (span(&self.temperature), span(&self.uv), span(&self.uv_score), span(&self.flags));
        collapse(vec![p, nrm, c, t, u, s, f]);
        self.thermal_skew_s = None;
        self.uv_skew_s = None;
    }

    /// Number of entries (pixels).
    pub fn len(&self) -> usize {
        self.flags.len()
    }

    /// Whether the cloud has no entries.
    pub fn is_empty(&self) -> bool {
        self.flags.is_empty()
    }

    /// Whether entry `i` has all of the flag bits in `mask`.
    #[inline]
    pub fn has(&self, i: usize, mask: u8) -> bool {
        self.flags[i] & mask == mask
    }

    /// Indices of entries with valid depth, in row-major order.
    pub fn valid_indices(&self) -> impl Iterator<Item = usize> + '_ {
        self.flags.iter().enumerate().filter(|(_, f)| **f & flags::VALID_DEPTH != 0).map(|(i, _)| i)
    }

    /// Number of entries with valid depth.
    pub fn valid_count(&self) -> usize {
        self.flags.iter().filter(|f| **f & flags::VALID_DEPTH != 0).count()
    }
}

fn reset<T: Copy>(v: &mut Vec<T>, n: usize, value: T) {
    v.clear();
    v.resize(n, value);
}
