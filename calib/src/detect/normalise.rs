//! Local contrast normalisation by morphological top-hat: a grey closing (dilate, then erode)
//! with a square larger than a hole fills the holes with the plate's own level, wherever the plate
//! is (vignetted corners, next to its dark edge, on a warm background). `closing - I` is then the
//! depth of each hole below its own surroundings, divided by the deepest value nearby, so a hole
//! scores about 1 at its centre and 0.5 on its (blurred) rim whatever the contrast.

use std::collections::VecDeque;

use sensors::Image;

/// The contrast floor, as a fraction of the image's robust grey range (1st to 99th percentile).
const MIN_CONTRAST_FRACTION: f64 = 0.1;
/// ... and as a multiple of the measured pixel noise.
const MIN_CONTRAST_NOISE: f64 = 8.0;

/// Sliding max (or min with `max = false`) of half-width `r` along rows (`horizontal`) or columns.
fn sliding(img: &Image<f32>, r: usize, max: bool, horizontal: bool) -> Image<f32> {
    let (w, h) = (img.width as usize, img.height as usize);
    let (len, lines) = if horizontal { (w, h) } else { (h, w) };
    let idx = |line: usize, k: usize| if horizontal { line * w + k } else { k * w + line };
    let better = |a: f32, b: f32| if max { a >= b } else { a <= b };
    let mut out = img.clone();
    let mut dq: VecDeque<usize> = VecDeque::new();
    for line in 0..lines {
        dq.clear();
        let mut next = 0;
        for k in 0..len {
            let hi = (k + r).min(len - 1);
            while next <= hi {
                let x = img.data[idx(line, next)];
                while dq.back().is_some_and(|&b| better(x, img.data[idx(line, b)])) {
                    dq.pop_back();
                }
                dq.push_back(next);
                next += 1;
            }
            while dq.front().is_some_and(|&f| f + r < k) {
                dq.pop_front();
            }
            if let Some(&f) = dq.front() {
                out.data[idx(line, k)] = img.data[idx(line, f)];
            }
        }
    }
    out
}

fn filter2(img: &Image<f32>, r: usize, max: bool) -> Image<f32> {
    sliding(&sliding(img, r, max, true), r, max, false)
}

/// A 3x3 box blur (edges clamped): cuts the sensor noise before holes are cut out.
pub fn box3(img: &Image<f32>) -> Image<f32> {
    let (w, h) = (img.width as usize, img.height as usize);
    let mut out = img.clone();
    for v in 0..h {
        for u in 0..w {
            let mut s = 0.0;
            for dv in [-1i64, 0, 1] {
                for du in [-1i64, 0, 1] {
                    let uu = (u as i64 + du).clamp(0, w as i64 - 1) as usize;
                    let vv = (v as i64 + dv).clamp(0, h as i64 - 1) as usize;
                    s += img.data[vv * w + uu];
                }
            }
            out.data[v * w + u] = s / 9.0;
        }
    }
    out
}

/// The contrast floor of an image: the larger of a fraction of its robust range and a multiple
/// of its pixel noise (median absolute deviation from the 3x3 mean).
fn contrast_floor(img: &Image<f32>) -> f32 {
    let step = (img.data.len() / 20_000).max(1);
    let mut sample: Vec<f32> = img.data.iter().step_by(step).copied().filter(|x| x.is_finite()).collect();
    sample.sort_by(f32::total_cmp);
    let range = match sample.len() {
        0 => 1.0,
        n => sample[n - 1 - n / 100] - sample[n / 100],
    };
    let smooth = box3(img);
    let mut dev: Vec<f32> = img.data.iter().zip(&smooth.data).step_by(step).map(|(a, b)| (a - b).abs()).collect();
    dev.sort_by(f32::total_cmp);
    let noise = dev.get(dev.len() / 2).copied().unwrap_or(0.0) * 1.4826 / 3.0; // after the 3x3 blur
    ((range as f64 * MIN_CONTRAST_FRACTION).max(noise as f64 * MIN_CONTRAST_NOISE)).max(1e-6) as f32
}

/// Hole scores at several square half-sizes (pixels): `sign * (closing - I)` (dark holes) or
/// `I - opening` (bright holes, `dark = false`), divided by the largest score nearby (floored).
pub fn hole_scores(img: &Image<f32>, half_windows: &[usize], dark: bool) -> Vec<Image<f32>> {
    let floor = contrast_floor(img);
    half_windows
        .iter()
        .map(|&r| {
            let depth = hole_depth(img, r, dark);
            let peak = filter2(&depth, r, true);
            let mut out = depth.clone();
            for (o, p) in out.data.iter_mut().zip(&peak.data) {
                *o /= p.max(floor);
            }
            out
        })
        .collect()
}

/// Depth of the holes below their surroundings: `closing - I` for dark holes, `I - opening` for
/// bright ones (of the 3x3-smoothed image), with a square of half-size `r` pixels larger than a hole.
pub fn hole_depth(img: &Image<f32>, r: usize, dark: bool) -> Image<f32> {
    let smooth = box3(img);
    let closed = if dark { filter2(&filter2(&smooth, r, true), r, false) } else { filter2(&filter2(&smooth, r, false), r, true) };
    let mut depth = smooth.clone();
    for (d, (c, x)) in depth.data.iter_mut().zip(closed.data.iter().zip(&smooth.data)) {
        *d = if dark { c - x } else { x - c }.max(0.0);
    }
    depth
}

/// [`hole_depth`] of the image surrounded by a margin of `2 r + 2` pixels of its darkest
/// (dark holes) or brightest value: the background strip between a plate and the image border is
/// then not filled by the closing's truncated windows, so it does not look like a hole.
pub fn hole_depth_padded(img: &Image<f32>, r: usize, dark: bool) -> Image<f32> {
    let m = 2 * r + 2;
    let (w, h) = (img.width as usize, img.height as usize);
    let fill =
        img.data.iter().copied().fold(if dark { f32::INFINITY } else { f32::NEG_INFINITY }, |a, b| if dark { a.min(b) } else { a.max(b) });
    let fill = if fill.is_finite() { fill } else { 0.0 };
    let (pw, ph) = (w + 2 * m, h + 2 * m);
    let mut padded = Image::filled(pw as u32, ph as u32, fill);
    for v in 0..h {
        padded.data[(v + m) * pw + m..(v + m) * pw + m + w].copy_from_slice(&img.data[v * w..(v + 1) * w]);
    }
    let depth = hole_depth(&padded, r, dark);
    let mut out = Image::filled(img.width, img.height, 0.0f32);
    for v in 0..h {
        out.data[v * w..(v + 1) * w].copy_from_slice(&depth.data[(v + m) * pw + m..(v + m) * pw + m + w]);
    }
    out
}

/// Square half-sizes for an image: from a sixth of the larger side down to 3 pixels, so both
/// large holes (hundreds of pixels) and a 160x120 thermal camera's few-pixel holes are covered.
pub fn default_half_windows(width: u32, height: u32) -> Vec<usize> {
    let big = width.max(height) as usize;
    let mut out = Vec::new();
    let mut r = (big / 6).max(3);
    while r >= 3 {
        out.push(r);
        r /= 2;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn holes_score_high_next_to_a_dark_edge_and_under_vignetting() {
        // A plate on a dark background, brightness ramping 80 -> 200, a hole 2 px from its edge.
        let (w, h) = (64u32, 48u32);
        let mut img = Image::filled(w, h, 10.0f32);
        for v in 8..40usize {
            for u in 10..60usize {
                let base = 80.0 + 120.0 * u as f32 / w as f32;
                let hole = (u as f32 - 15.0).powi(2) + (v as f32 - 24.0).powi(2) < 9.0;
                img.data[v * w as usize + u] = if hole { 20.0 } else { base };
            }
        }
        let s = &hole_scores(&img, &[8], true)[0];
        assert!(*s.at(15, 24) > 0.8, "hole score {}", s.at(15, 24));
        assert!(*s.at(40, 20) < 0.1 && *s.at(3, 3) < 0.1, "plate {} background {}", s.at(40, 20), s.at(3, 3));
    }

    #[test]
    fn padded_depth_ignores_the_strip_between_plate_and_border() {
        // A bright plate starting 3 px below the image's top border, a hole 4 px under its edge.
        let (w, h) = (40u32, 30u32);
        let mut img = Image::filled(w, h, 10.0f32);
        for v in 3..28usize {
            for u in 5..35usize {
                let hole = (u as f32 - 20.0).powi(2) + (v as f32 - 9.0).powi(2) < 4.0;
                img.data[v * w as usize + u] = if hole { 10.0 } else { 200.0 };
            }
        }
        let plain = hole_depth(&img, 6, true);
        let padded = hole_depth_padded(&img, 6, true);
        assert!(*plain.at(20, 1) > 100.0, "the truncated closing fills the strip: {}", plain.at(20, 1));
        assert!(*padded.at(20, 1) < 1.0, "strip depth {}", padded.at(20, 1));
        assert!(*padded.at(20, 9) > 150.0, "hole depth {}", padded.at(20, 9));
    }
}
