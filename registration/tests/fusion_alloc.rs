//! The fuser does not allocate in steady state: after the first frame, fusing more frames of
//! the same size makes no heap allocation on any thread.
#![allow(unsafe_code)] // a counting global allocator needs `unsafe impl GlobalAlloc`

mod scene;

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use registration::fusion::{FuseInput, Fuser, FusionConfig};
use registration::FusedCloud;

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards every call unchanged to the system allocator; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn steady_state_fusion_makes_no_allocation() {
    let rig = scene::rig();
    let sc = scene::Scene::default();
    let (rgbd, t, u) = scene::skewed_frames(&rig, &sc);
    let mut fuser = Fuser::new(&rig, &FusionConfig::default()).expect("fuser");
    let mut cloud = FusedCloud::default();
    let full = FuseInput { rgbd: &rgbd, thermal: Some(&t), uv: Some(&u) };
    let partial = FuseInput { rgbd: &rgbd, thermal: None, uv: Some(&u) };
    fuser.fuse(full, None, &mut cloud).expect("first frame"); // sizes the cloud, starts rayon
    let before = ALLOCATIONS.load(Ordering::SeqCst);
    for input in [full, partial, full] {
        fuser.fuse(input, None, &mut cloud).expect("fuse");
    }
    let after = ALLOCATIONS.load(Ordering::SeqCst);
    assert_eq!(after - before, 0, "allocations while fusing three frames");
}
