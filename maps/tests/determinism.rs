//! Integration is bit-identical whatever rayon's thread count and scheduling.

mod common;

use maps::{Integrator, MapConfig, VoxelMap};
use sensors::Stamp;

fn build_with_threads(threads: usize) -> Vec<([i32; 3], maps::Voxel)> {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("thread pool");
    pool.install(|| floor_views(Integrator::new()))
}

/// The floor's six ring views integrated by `integ` into a fresh map: its voxels in map order.
fn floor_views(mut integ: Integrator) -> Vec<([i32; 3], maps::Voxel)> {
    let scene = common::Scene::floor();
    let mut map = VoxelMap::new(MapConfig::default()).expect("config");
    for (k, p) in common::ring_poses(6, 0.8).iter().enumerate() {
        let cloud = common::render(&scene, p, 200, 150, 165.0, Stamp::from_secs(k as f64 * 0.2), true);
        integ.integrate(&mut map, &cloud, p).expect("integrate");
    }
    map.voxels().map(|(v, x)| (v, *x)).collect()
}

#[test]
fn integration_is_bit_identical_for_any_thread_count() {
    let one = build_with_threads(1);
    assert!(one.len() > 1000, "the test scene should fill many voxels, got {}", one.len());
    for threads in [2, 3, 5] {
        let other = build_with_threads(threads);
        assert_eq!(one.len(), other.len(), "{threads} threads: voxel count differs");
        for (a, b) in one.iter().zip(&other) {
            assert_eq!(a.0, b.0, "{threads} threads: voxel order differs");
            // Compare bit patterns (PartialEq on f32 would accept -0 == 0).
            assert_eq!(format!("{:?}", a.1), format!("{:?}", b.1), "{threads} threads: voxel {:?} differs", a.0);
        }
    }
}

/// The floor views integrated with the binning and the fold on `simd`.
fn build_on(simd: registration::fusion::Simd) -> Vec<([i32; 3], maps::Voxel)> {
    let mut integ = Integrator::new();
    integ.set_simd(simd);
    floor_views(integ)
}

#[test]
fn integration_is_bit_identical_on_avx2_and_baseline() {
    use registration::fusion::Simd;
    if Simd::Avx2.effective() != Simd::Avx2 {
        eprintln!("this CPU has no AVX2: only the baseline path runs");
    }
    let base = build_on(Simd::Baseline);
    let avx2 = build_on(Simd::Avx2);
    assert!(base.len() > 1000, "the test scene should fill many voxels, got {}", base.len());
    assert_eq!(base.len(), avx2.len(), "voxel count differs");
    for (a, b) in base.iter().zip(&avx2) {
        assert_eq!(a.0, b.0, "voxel order differs");
        assert_eq!(format!("{:?}", a.1), format!("{:?}", b.1), "voxel {:?} differs", a.0);
    }
}
