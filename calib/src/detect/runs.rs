//! Connected regions (4-neighbourhood) of the pixels above a threshold, by run-length labelling:
//! each row is cut into runs of pixels above the threshold, a run joins every run of the row
//! above that shares a column (union-find), and each region's pixel moments are summed per run
//! in closed form. Regions come out in the raster order of their first pixel, the order a
//! flood fill started at every unvisited pixel in raster order finds them, and the sums are
//! exact integers, so the result is the same as summing pixel by pixel in any order.

/// Integer pixel moments of a region: count and sums of u, v, u², v², u v (pixel coordinates).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RegionSums {
    /// Number of pixels.
    pub n: u64,
    /// Sum of u.
    pub sx: u64,
    /// Sum of v.
    pub sy: u64,
    /// Sum of u².
    pub sxx: u64,
    /// Sum of v².
    pub syy: u64,
    /// Sum of u v.
    pub sxy: u64,
}

impl RegionSums {
    /// The sums of the run of pixels `u0..=u1` of row `v`.
    fn run(u0: u64, u1: u64, v: u64) -> Self {
        let n = u1 - u0 + 1;
        // Sums over 0..=k of u and u², differenced.
        let s1 = |k: u64| k * (k + 1) / 2;
        let s2 = |k: u64| k * (k + 1) * (2 * k + 1) / 6;
        let (su, suu) = if u0 == 0 { (s1(u1), s2(u1)) } else { (s1(u1) - s1(u0 - 1), s2(u1) - s2(u0 - 1)) };
        RegionSums { n, sx: su, sy: v * n, sxx: suu, syy: v * v * n, sxy: v * su }
    }

    fn add(&mut self, o: &RegionSums) {
        self.n += o.n;
        self.sx += o.sx;
        self.sy += o.sy;
        self.sxx += o.sxx;
        self.syy += o.syy;
        self.sxy += o.sxy;
    }
}

/// A connected region: its moment sums and whether it touches the image border.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Region {
    /// Pixel moment sums.
    pub sums: RegionSums,
    /// Whether a pixel of the region lies on the image's outermost rows or columns.
    pub border: bool,
}

/// Reusable buffers of [`regions_above`].
#[derive(Debug, Default)]
pub struct RunScratch {
    parent: Vec<usize>,
    regions: Vec<Region>,
    prev: Vec<(usize, usize, usize)>,
    cur: Vec<(usize, usize, usize)>,
}

fn find(parent: &mut [usize], mut i: usize) -> usize {
    while parent[i] != i {
        parent[i] = parent[parent[i]];
        i = parent[i];
    }
    i
}

/// The connected regions (4-neighbourhood) of the pixels of a row-major `w`-wide image `z`
/// with `z > t`, in the raster order of their first pixel, into `out` (cleared first).
pub fn regions_above(z: &[f32], w: usize, t: f32, scratch: &mut RunScratch, out: &mut Vec<Region>) {
    out.clear();
    if w == 0 {
        return;
    }
    let h = z.len() / w;
    let RunScratch { parent, regions, prev, cur } = scratch;
    parent.clear();
    regions.clear();
    prev.clear();
    for (v, row) in z.chunks_exact(w).enumerate() {
        cur.clear();
        let mut u = 0;
        while u < w {
            if !(row[u] > t) {
                u += 1;
                continue;
            }
            let u0 = u;
            while u + 1 < w && row[u + 1] > t {
                u += 1;
            }
            let id = regions.len();
            parent.push(id);
            let border = v == 0 || v + 1 == h || u0 == 0 || u + 1 == w;
            regions.push(Region { sums: RegionSums::run(u0 as u64, u as u64, v as u64), border });
            cur.push((u0, u, id));
            u += 1;
        }
        // Join runs of this row with the runs of the row above that share a column.
        let mut p = 0;
        for &(c0, c1, cid) in cur.iter() {
            while p < prev.len() && prev[p].1 < c0 {
                p += 1;
            }
            let mut q = p;
            while q < prev.len() && prev[q].0 <= c1 {
                let (a, b) = (find(parent, prev[q].2), find(parent, cid));
                if a != b {
                    // The earlier run stays the root, so a region is named by its first run.
                    let (lo, hi) = (a.min(b), a.max(b));
                    parent[hi] = lo;
                    let moved = regions[hi];
                    regions[lo].sums.add(&moved.sums);
                    regions[lo].border |= moved.border;
                }
                q += 1;
            }
        }
        std::mem::swap(prev, cur);
    }
    out.extend((0..regions.len()).filter(|&i| parent[i] == i).map(|i| regions[i]));
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Flood fill from every unvisited pixel in raster order, summing pixel by pixel.
    fn flood(z: &[f32], w: usize, t: f32) -> Vec<Region> {
        let h = z.len() / w;
        let mut seen = vec![false; z.len()];
        let mut out = Vec::new();
        for start in 0..z.len() {
            if seen[start] || !(z[start] > t) {
                continue;
            }
            seen[start] = true;
            let mut stack = vec![start];
            let mut r = Region { sums: RegionSums::default(), border: false };
            while let Some(i) = stack.pop() {
                let (u, v) = ((i % w) as u64, (i / w) as u64);
                r.sums.add(&RegionSums { n: 1, sx: u, sy: v, sxx: u * u, syy: v * v, sxy: u * v });
                r.border |= u == 0 || v == 0 || u as usize == w - 1 || v as usize == h - 1;
                let (u, v) = (u as usize, v as usize);
                let mut next = Vec::new();
                if u > 0 {
                    next.push(i - 1);
                }
                if u + 1 < w {
                    next.push(i + 1);
                }
                if v > 0 {
                    next.push(i - w);
                }
                if v + 1 < h {
                    next.push(i + w);
                }
                for j in next {
                    if !seen[j] && z[j] > t {
                        seen[j] = true;
                        stack.push(j);
                    }
                }
            }
            out.push(r);
        }
        out
    }

    #[test]
    fn runs_find_the_regions_a_flood_fill_finds() {
        // Pseudo-random blobs: U shapes, diagonal touches (not joined), border regions.
        let (w, h) = (157usize, 29usize);
        let mut x = 987_654_321u32;
        let mut z = vec![0.0f32; w * h];
        for p in z.iter_mut() {
            x = x.wrapping_mul(1_103_515_245).wrapping_add(12345);
            *p = ((x >> 16) % 100) as f32 / 100.0;
        }
        let mut scratch = RunScratch::default();
        let mut got = Vec::new();
        for t in [0.2f32, 0.6, 0.8] {
            regions_above(&z, w, t, &mut scratch, &mut got);
            let want = flood(&z, w, t);
            assert!(want.len() > 3, "{} regions at {t}", want.len());
            assert_eq!(got, want, "threshold {t}");
        }
        // A U: two arms joined only by the bottom row are one region, named by the first arm.
        let mut u = vec![0.0f32; 5 * 4];
        for (i, p) in u.iter_mut().enumerate() {
            let (c, r) = (i % 5, i / 5);
            *p = if (r < 3 && (c == 1 || c == 3)) || (r == 2 && c == 2) { 1.0 } else { 0.0 };
        }
        regions_above(&u, 5, 0.5, &mut scratch, &mut got);
        assert_eq!(got, flood(&u, 5, 0.5));
        assert_eq!(got.len(), 1);
        assert_eq!(got[0].sums.n, 7);
    }
}
