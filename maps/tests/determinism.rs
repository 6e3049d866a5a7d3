//! Integration is bit-identical whatever rayon's thread count and scheduling.

mod common;

use maps::{Integrator, MapConfig, VoxelMap};
use sensors::Stamp;

fn build_with_threads(threads: usize) -> Vec<([i32; 3], maps::Voxel)> {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("thread pool");
    pool.install(|| {
        let scene = common::Scene::floor();
        let mut map = VoxelMap::new(MapConfig::default()).expect("config");
        let mut integ = Integrator::new();
        for (k, p) in common::ring_poses(6, 0.8).iter().enumerate() {
            let cloud = common::render(&scene, p, 200, 150, 165.0, Stamp::from_secs(k as f64 * 0.2), true);
            integ.integrate(&mut map, &cloud, p).expect("integrate");
        }
        map.voxels().map(|(v, x)| (v, *x)).collect()
    })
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
