//! Local contrast normalisation by morphological top-hat: a grey closing (dilate, then erode)
//! with a square larger than a hole fills the holes with the plate's own level, wherever the plate
//! is (vignetted corners, next to its dark edge, on a warm background). `closing - I` is then the
//! depth of each hole below its own surroundings, divided by the deepest value nearby, so a hole
//! scores about 1 at its centre and 0.5 on its (blurred) rim whatever the contrast.

use sensors::Image;

/// The contrast floor, as a fraction of the image's robust grey range (1st to 99th percentile).
const MIN_CONTRAST_FRACTION: f64 = 0.1;
/// ... and as a multiple of the measured pixel noise.
const MIN_CONTRAST_NOISE: f64 = 8.0;

/// Running max (`max`) or min of a row-major `w` x `h` image over a window of half-width `r`
/// along rows (`horizontal`) or columns, the window truncated at the image border.
///
/// van Herk / Gil-Werman: the line, padded by `r` identity elements (-inf for max, +inf for min)
/// at each end, is cut into blocks of `k = 2 r + 1`; `g` is the running extreme from each block's
/// start, `h` from each block's end, and a window `[i, i + k - 1]` is `op(h[i], g[i + k - 1])`:
/// three comparisons per pixel whatever `r`. The result is an element of the window, so it equals
/// any other exact sliding extreme. Columns are processed a whole row at a time (vectorised).
fn sliding(img: &Image<f32>, r: usize, max: bool, horizontal: bool) -> Image<f32> {
    if max {
        sliding_op(img, r, f32::NEG_INFINITY, |a: f32, b: f32| if a > b { a } else { b }, horizontal)
    } else {
        sliding_op(img, r, f32::INFINITY, |a: f32, b: f32| if a < b { a } else { b }, horizontal)
    }
}

fn sliding_op<F: Fn(f32, f32) -> f32 + Copy>(img: &Image<f32>, r: usize, id: f32, op: F, horizontal: bool) -> Image<f32> {
    let (w, h) = (img.width as usize, img.height as usize);
    if w == 0 || h == 0 || r == 0 {
        return img.clone();
    }
    let k = 2 * r + 1;
    // Built row by row, so no buffer is filled before it is written.
    let mut out: Vec<f32> = Vec::with_capacity(w * h);
    if horizontal {
        let m = w + 2 * r;
        let (mut xp, mut g, mut hb) = (vec![id; m], vec![id; m], vec![id; m]);
        for row in img.data.chunks_exact(w) {
            xp[r..r + w].copy_from_slice(row);
            for ((x, gb), hbb) in xp.chunks(k).zip(g.chunks_mut(k)).zip(hb.chunks_mut(k)) {
                let mut acc = id;
                for (gj, &xj) in gb.iter_mut().zip(x) {
                    acc = op(acc, xj);
                    *gj = acc;
                }
                let mut acc = id;
                for (hj, &xj) in hbb.iter_mut().zip(x).rev() {
                    acc = op(acc, xj);
                    *hj = acc;
                }
            }
            out.extend(hb[..w].iter().zip(&g[k - 1..k - 1 + w]).map(|(&a, &b)| op(a, b)));
        }
    } else {
        // Padded row j is image row j - r (identity rows outside). Block q holds padded rows
        // [q k, q k + k); an output row i of block q needs `hb` of block q and `g` of block q + 1
        // (row i + k - 1), except i = q k, whose window is block q itself.
        let m = h + 2 * r;
        let ident = vec![id; w];
        let row = |j: usize| if j < r || j >= h + r { &ident[..] } else { &img.data[(j - r) * w..(j - r + 1) * w] };
        let fill = |buf: &mut Vec<f32>, start: usize, forward: bool| {
            buf.clear();
            let end = (start + k).min(m);
            for j in start..end {
                buf.extend_from_slice(row(j));
            }
            let rows = end - start;
            if forward {
                for j in 1..rows {
                    let (prev, cur) = buf[(j - 1) * w..(j + 1) * w].split_at_mut(w);
                    for (c, p) in cur.iter_mut().zip(prev.iter()) {
                        *c = op(*p, *c);
                    }
                }
            } else {
                for j in (0..rows.saturating_sub(1)).rev() {
                    let (cur, next) = buf[j * w..(j + 2) * w].split_at_mut(w);
                    for (c, n) in cur.iter_mut().zip(next.iter()) {
                        *c = op(*n, *c);
                    }
                }
            }
        };
        let mut hb: Vec<f32> = Vec::with_capacity(k * w);
        let mut g: Vec<f32> = Vec::with_capacity(k * w);
        let mut q = 0;
        while q * k < h {
            fill(&mut hb, q * k, false);
            if (q + 1) * k < m {
                fill(&mut g, (q + 1) * k, true);
            }
            for i in q * k..((q + 1) * k).min(h) {
                let a = &hb[(i - q * k) * w..(i - q * k + 1) * w];
                if i == q * k {
                    out.extend_from_slice(a);
                } else {
                    let b = &g[(i - q * k - 1) * w..(i - q * k) * w];
                    out.extend(a.iter().zip(b).map(|(&x, &y)| op(x, y)));
                }
            }
            q += 1;
        }
    }
    Image { width: img.width, height: img.height, data: out }
}

fn filter2(img: &Image<f32>, r: usize, max: bool) -> Image<f32> {
    sliding(&sliding(img, r, max, true), r, max, false)
}

/// A 3x3 box blur (edges clamped): cuts the sensor noise before holes are cut out.
pub fn box3(img: &Image<f32>) -> Image<f32> {
    let (w, h) = (img.width as usize, img.height as usize);
    let mut out = img.clone();
    let d = &img.data;
    // Border pixels, clamped; the sum runs over rows -1, 0, 1 and in each over columns -1, 0, 1,
    // the same order as the interior below so every pixel gets the same rounding.
    let clamped = |u: usize, v: usize| {
        let mut s = 0.0f32;
        for dv in [-1i64, 0, 1] {
            for du in [-1i64, 0, 1] {
                let uu = (u as i64 + du).clamp(0, w as i64 - 1) as usize;
                let vv = (v as i64 + dv).clamp(0, h as i64 - 1) as usize;
                s += d[vv * w + uu];
            }
        }
        s / 9.0
    };
    for v in 0..h {
        if v == 0 || v + 1 == h || w < 3 {
            for u in 0..w {
                out.data[v * w + u] = clamped(u, v);
            }
            continue;
        }
        out.data[v * w] = clamped(0, v);
        out.data[v * w + w - 1] = clamped(w - 1, v);
        let (a, b, c) = (&d[(v - 1) * w..v * w], &d[v * w..(v + 1) * w], &d[(v + 1) * w..(v + 2) * w]);
        let dst = &mut out.data[v * w + 1..(v + 1) * w - 1];
        for (i, o) in dst.iter_mut().enumerate() {
            let mut s = 0.0f32;
            s += a[i];
            s += a[i + 1];
            s += a[i + 2];
            s += b[i];
            s += b[i + 1];
            s += b[i + 2];
            s += c[i];
            s += c[i + 1];
            s += c[i + 2];
            *o = s / 9.0;
        }
    }
    out
}

/// The contrast floor of an image: the larger of a fraction of its robust range and a multiple
/// of its pixel noise (median absolute deviation from the 3x3 mean).
fn contrast_floor(img: &Image<f32>, smooth: &Image<f32>) -> f32 {
    let step = (img.data.len() / 20_000).max(1);
    let mut sample: Vec<f32> = img.data.iter().step_by(step).copied().filter(|x| x.is_finite()).collect();
    sample.sort_by(f32::total_cmp);
    let range = match sample.len() {
        0 => 1.0,
        n => sample[n - 1 - n / 100] - sample[n / 100],
    };
    let noise = median_deviation(img, smooth) * 1.4826 / 3.0; // after the 3x3 blur
    ((range as f64 * MIN_CONTRAST_FRACTION).max(noise as f64 * MIN_CONTRAST_NOISE)).max(1e-6) as f32
}

/// Median absolute deviation of `img` from its 3x3 mean `smooth` (grey units), on a sample of
/// about 20,000 pixels.
fn median_deviation(img: &Image<f32>, smooth: &Image<f32>) -> f32 {
    let step = (img.data.len() / 20_000).max(1);
    let mut dev: Vec<f32> = img.data.iter().zip(&smooth.data).step_by(step).map(|(a, b)| (a - b).abs()).collect();
    dev.sort_by(f32::total_cmp);
    dev.get(dev.len() / 2).copied().unwrap_or(0.0)
}

/// The image's pixel noise, 1 sigma in grey units, from the median absolute deviation of each
/// pixel from its 3x3 mean `smooth` (`box3(img)`; that deviation has 8/9 of the pixel variance).
pub fn pixel_noise(img: &Image<f32>, smooth: &Image<f32>) -> f64 {
    median_deviation(img, smooth) as f64 * 1.4826 * (9.0f64 / 8.0).sqrt()
}

/// Hole scores at several square half-sizes (pixels): `sign * (closing - I)` (dark holes) or
/// `I - opening` (bright holes, `dark = false`), divided by the largest score nearby (floored).
pub fn hole_scores(img: &Image<f32>, half_windows: &[usize], dark: bool) -> Vec<Image<f32>> {
    let smooth = box3(img);
    let floor = contrast_floor(img, &smooth);
    half_windows
        .iter()
        .map(|&r| {
            let depth = depth_of_smooth(&smooth, r, dark);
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
    depth_of_smooth(&box3(img), r, dark)
}

/// [`hole_depth`] of an image already smoothed by [`box3`].
fn depth_of_smooth(smooth: &Image<f32>, r: usize, dark: bool) -> Image<f32> {
    let closed = if dark { filter2(&filter2(smooth, r, true), r, false) } else { filter2(&filter2(smooth, r, false), r, true) };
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
    fn sliding_extremes_match_a_direct_scan() {
        // A pseudo-random image with ties; half-widths from 1 to beyond the image's size.
        let (w, h) = (23u32, 17u32);
        let mut img = Image::filled(w, h, 0.0f32);
        let mut x = 12345u32;
        for p in img.data.iter_mut() {
            x = x.wrapping_mul(1_103_515_245).wrapping_add(12345);
            *p = ((x >> 16) % 13) as f32;
        }
        for r in [1usize, 2, 3, 5, 8, 16, 30] {
            for max in [true, false] {
                let got = filter2(&img, r, max);
                for v in 0..h as i64 {
                    for u in 0..w as i64 {
                        let mut want = if max { f32::NEG_INFINITY } else { f32::INFINITY };
                        for vv in (v - r as i64).max(0)..=(v + r as i64).min(h as i64 - 1) {
                            for uu in (u - r as i64).max(0)..=(u + r as i64).min(w as i64 - 1) {
                                let p = *img.at(uu as usize, vv as usize);
                                want = if max { want.max(p) } else { want.min(p) };
                            }
                        }
                        assert_eq!(*got.at(u as usize, v as usize), want, "r {r} max {max} at ({u}, {v})");
                    }
                }
            }
        }
    }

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
