//! Long-lived frame buffers (the fused cloud, the fuser's planes and z-buffers) moved onto 2 MiB
//! transparent huge pages where Linux allows it: a 640x480 frame streams some 40 MB through
//! these buffers, and with 4 KiB pages every 4 KiB of each stream takes a TLB entry (the second
//! level holds about 2048: 8 MiB). The machine's default policy (`madvise` in
//! `/sys/kernel/mm/transparent_hugepage/enabled`) gives huge pages to no memory unasked, so the
//! buffers are collapsed once they are allocated and filled (`MADV_COLLAPSE`, Linux 6.1 on: the
//! kernel copies their pages into huge ones, each address keeping its contents). Advice only:
//! where the kernel declines (older kernels, other systems, no free huge pages) the buffers stay
//! on 4 KiB pages and work the same.

/// Buffers smaller than this are left alone.
const MIN_BYTES: usize = 1 << 20;
/// The page size the ranges are rounded to.
const PAGE: usize = 4096;
/// The size of a huge page.
const HUGE: usize = 2 << 20;

/// The whole 4 KiB pages a buffer touches, as a byte range for [`collapse`] (empty for a buffer
/// below 1 MiB).
pub(crate) fn span<T>(v: &[T]) -> (usize, usize) {
    let bytes = std::mem::size_of_val(v);
    if bytes < MIN_BYTES {
        return (0, 0);
    }
    let start = v.as_ptr() as usize & !(PAGE - 1);
    (start, (v.as_ptr() as usize + bytes).div_ceil(PAGE) * PAGE)
}

/// Moves the buffers `spans` (from [`span`]) onto huge pages where they are not yet: buffers
/// that lie next to each other (as the allocator places large ones) are taken as one range, so
/// that a 2 MiB block across two of them moves too. Returns how many bytes the kernel
/// collapsed (0 where it declined).
pub(crate) fn collapse(mut spans: Vec<(usize, usize)>) -> usize {
    spans.retain(|&(a, b)| b > a);
    spans.sort_unstable();
    let mut merged: Vec<(usize, usize)> = Vec::with_capacity(spans.len());
    for (a, b) in spans {
        match merged.last_mut() {
            Some(last) if a <= last.1 => last.1 = last.1.max(b),
            _ => merged.push((a, b)),
        }
    }
    let mut done = 0;
    for (a, b) in merged {
        // The whole 2 MiB blocks of the range (the kernel collapses no other).
        let (a, b) = (a.div_ceil(HUGE) * HUGE, b / HUGE * HUGE);
        if b > a && advise_collapse(a, b - a) {
            done += b - a;
        }
    }
    done
}

/// `madvise(addr, len, MADV_COLLAPSE)`: whether the kernel did it.
#[cfg(target_os = "linux")]
fn advise_collapse(addr: usize, len: usize) -> bool {
    #[allow(unsafe_code)]
    // SAFETY: the range lies in this process's own buffers (whole pages of allocations made by
    // the caller); `MADV_COLLAPSE` replaces their pages by huge pages holding the same bytes
    // (every address keeps its contents, also under concurrent access) and writes no other
    // memory; a range it cannot collapse gives an error and is left as it was.
    unsafe {
        libc::madvise(addr as *mut libc::c_void, len, libc::MADV_COLLAPSE) == 0
    }
}

/// Huge pages are asked for on Linux only.
#[cfg(not(target_os = "linux"))]
fn advise_collapse(_addr: usize, _len: usize) -> bool {
    false
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn collapsed_buffers_keep_their_contents() {
        let a: Vec<u32> = (0..3u32 << 20).collect();
        let b: Vec<f32> = (0..1u32 << 20).map(|x| x as f32 * 0.5).collect();
        let small = vec![7u8; 100];
        assert_eq!(span(&small), (0, 0));
        let (s, e) = span(&a);
        assert!(s % PAGE == 0 && e % PAGE == 0 && s <= a.as_ptr() as usize && e >= a.as_ptr() as usize + 4 * a.len());
        let done = collapse(vec![span(&a), span(&b), span(&small)]);
        assert!(done % HUGE == 0);
        assert!(a.iter().enumerate().all(|(i, &x)| x == i as u32));
        assert!(b.iter().enumerate().all(|(i, &x)| x == i as f32 * 0.5));
        assert!(small.iter().all(|&x| x == 7));
    }
}
