//! A second look at small images: the detector run on the image upsampled [`FACTOR`] times, for boards
//! whose holes are closer together than the finest hole-score window (3 px) can separate.
//!
//! On a steep board in a 160x120 thermal image, neighbouring holes can be 3 px apart and still
//! show a plate ridge between them of 15 noise sigmas or more, yet the finest top-hat merges
//! them. Bilinear upsampling adds no information; it only lets the same stages work at a smaller
//! pixel size (a third at [`FACTOR`] 3). Centres and shapes are mapped back to the original pixels.

use nalgebra::{Point2, Vector2};
use sensors::Image;

use super::Detection;

/// Images whose larger side is at most this (pixels) get the upsampled second look.
pub const MAX_SIDE_PX: u32 = 320;

/// The upsampling factor. Measured on the simulator's 25 thermal views (`examples/detect_vs_truth.rs`,
/// docs/calibration.md), of the two the native pass rejects: at 2x view 012 orders 42 of 44
/// holes, at 3x all (0.21 px RMS from the true centres), at 4x a refined hole moves too far.
pub const FACTOR: usize = 3;

/// The image upsampled `k` times by bilinear interpolation: output pixel `(U, V)` samples the input at
/// `((U + 0.5) / k - 0.5, (V + 0.5) / k - 0.5)` (pixel centres at integers), clamped to the image.
pub fn upsample(img: &Image<f32>, k: usize) -> Image<f32> {
    let (w, h) = (img.width as usize, img.height as usize);
    let (ow, oh) = (k * w, k * h);
    let kf = k as f64;
    let mut data = Vec::with_capacity(ow * oh);
    for v in 0..oh {
        let y = ((v as f64 + 0.5) / kf - 0.5).clamp(0.0, (h - 1) as f64);
        let (y0, fy) = (y as usize, y - (y as usize) as f64);
        let y1 = (y0 + 1).min(h - 1);
        for u in 0..ow {
            let x = ((u as f64 + 0.5) / kf - 0.5).clamp(0.0, (w - 1) as f64);
            let (x0, fx) = (x as usize, x - (x as usize) as f64);
            let x1 = (x0 + 1).min(w - 1);
            let at = |xx: usize, yy: usize| img.data[yy * w + xx] as f64;
            let top = at(x0, y0) * (1.0 - fx) + at(x1, y0) * fx;
            let bottom = at(x0, y1) * (1.0 - fx) + at(x1, y1) * fx;
            data.push((top * (1.0 - fy) + bottom * fy) as f32);
        }
    }
    Image { width: ow as u32, height: oh as u32, data }
}

/// A detection on the image upsampled `k` times ([`upsample`]) mapped back to the original image's pixels.
pub fn to_original(d: Detection, k: usize) -> Detection {
    let k = k as f64;
    let shift = Vector2::new(0.5 - 0.5 / k, 0.5 - 0.5 / k);
    Detection {
        centres: d.centres.iter().map(|c| Point2::from(c.coords / k - shift)).collect(),
        shapes: d.shapes.iter().map(|s| s / (k * k)).collect(),
        polarity: d.polarity,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn upsampling_keeps_positions_under_the_mapping_back() {
        // A linear ramp in x and y: the upsampled image's value at (U, V) is the ramp at the mapped point.
        let img = Image { width: 6, height: 5, data: (0..30).map(|i| ((i % 6) * 10 + (i / 6) * 100) as f32).collect() };
        let up = upsample(&img, 3);
        assert_eq!((up.width, up.height), (18, 15));
        for (u, v) in [(3usize, 2usize), (5, 7), (8, 4), (13, 11)] {
            let (x, y) = ((u as f64 + 0.5) / 3.0 - 0.5, (v as f64 + 0.5) / 3.0 - 0.5);
            assert!((up.data[v * 18 + u] as f64 - (10.0 * x + 100.0 * y)).abs() < 1e-3);
        }
        // Original pixel (2, 3) is covered by upsampled pixels 6..=8 and 9..=11, centred on (7, 10).
        let d = Detection {
            centres: vec![Point2::new(7.0, 10.0)],
            shapes: vec![nalgebra::Matrix2::identity() * 9.0],
            polarity: super::super::Polarity::DarkOnBright,
        };
        let back = to_original(d, 3);
        assert!((back.centres[0] - Point2::new(2.0, 3.0)).norm() < 1e-12);
        assert_eq!(back.shapes[0], nalgebra::Matrix2::identity());
    }
}
