//! Fusing a frame gives the same cloud bit for bit whatever the number of threads (pass 1 splats
//! the minimum depth per pixel, which does not depend on which thread's buffer took a point; the
//! UV preprocessing's row tasks and pass 2's row tasks are fixed by the image, not by the
//! scheduling), with and without motion compensation and with a missing camera, also when a
//! fuser made under one pool runs under a pool of more threads (its splat buffers then shared).

#[path = "support/cloud_bits.rs"]
mod cloud_bits;
mod scene;
use cloud_bits::bits;

use nalgebra::{Isometry3, Vector3};
use registration::fusion::{FuseInput, Fuser, FusionConfig, FusionStats, MotionCompensation};
use registration::FusedCloud;

#[test]
fn the_cloud_does_not_depend_on_the_thread_count() {
    let rig = scene::rig();
    let sc = scene::Scene::default();
    let (rgbd, t, u) = scene::skewed_frames(&rig, &sc);
    let moved = Isometry3::new(Vector3::new(0.01, -0.005, 0.002), Vector3::new(0.0, 0.004, -0.002));
    let motion = MotionCompensation { rgb_at_thermal_from_rgb: Some(moved), rgb_at_uv_from_rgb: Some(moved.inverse()) };
    let inputs = [
        (FuseInput { rgbd: &rgbd, thermal: Some(&t), uv: Some(&u) }, None),
        (FuseInput { rgbd: &rgbd, thermal: Some(&t), uv: Some(&u) }, Some(&motion)),
        (FuseInput { rgbd: &rgbd, thermal: None, uv: Some(&u) }, None),
    ];
    let run = |threads: usize| -> Vec<(Vec<u32>, FusionStats)> {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("thread pool");
        pool.install(|| {
            let mut fuser = Fuser::new(&rig, &FusionConfig::default()).expect("fuser");
            let mut cloud = FusedCloud::default();
            inputs
                .iter()
                .map(|(input, m)| {
                    let stats = fuser.fuse(*input, *m, &mut cloud).expect("fuse");
                    (bits(&cloud), stats)
                })
                .collect()
        })
    };
    let one = run(1);
    assert!(one[0].1.seen_thermal > 100_000 && one[0].1.seen_uv > 100_000, "{:?}", one[0].1);
    assert!(one[1].1.thermal_motion_compensated && one[1].1.uv_motion_compensated);
    for threads in [2, 3, 5] {
        let other = run(threads);
        for (k, (a, b)) in one.iter().zip(&other).enumerate() {
            assert_eq!(a.1, b.1, "stats of input {k} on {threads} threads");
            assert!(a.0 == b.0, "cloud of input {k} differs on {threads} threads");
        }
    }
}

#[test]
fn a_fuser_made_under_two_threads_gives_the_same_cloud_under_five() {
    let rig = scene::rig();
    let sc = scene::Scene::default();
    let (rgbd, t, u) = scene::skewed_frames(&rig, &sc);
    let input = FuseInput { rgbd: &rgbd, thermal: Some(&t), uv: Some(&u) };
    let pool = |n: usize| rayon::ThreadPoolBuilder::new().num_threads(n).build().expect("thread pool");
    let (one, five) = (pool(1), pool(5));
    let mut fuser = pool(2).install(|| Fuser::new(&rig, &FusionConfig::default()).expect("fuser"));
    let mut cloud = FusedCloud::default();
    let stats_five = five.install(|| fuser.fuse(input, None, &mut cloud).expect("fuse"));
    let bits_five = bits(&cloud);
    let stats_one = one.install(|| fuser.fuse(input, None, &mut cloud).expect("fuse"));
    assert!(stats_one.seen_thermal > 100_000 && stats_one.seen_uv > 100_000, "{stats_one:?}");
    assert_eq!(stats_one, stats_five);
    assert!(bits(&cloud) == bits_five, "the cloud differs between 5 threads and 1");
}
