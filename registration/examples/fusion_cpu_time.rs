//! CPU time of one `Fuser::fuse` call on the analytic 640x480 scene, measured as process CPU time
//! (user + system, from /proc/self/stat) so that the figure does not depend on how busy the
//! machine is, and a hash of the cloud (to check that a change kept it bit for bit). Run: `RAYON_NUM_THREADS=1 cargo run --release -p registration --example fusion_cpu_time -- 100`.

#[path = "../tests/scene/mod.rs"]
mod scene;

use registration::fusion::{FuseInput, Fuser, FusionConfig};
use registration::FusedCloud;

/// Process CPU time (user + system) in seconds, from /proc/self/stat (Linux; clock ticks of 10 ms).
fn cpu_seconds() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let after = stat.rsplit(')').next().unwrap_or("");
    let f: Vec<&str> = after.split_whitespace().collect();
    let ticks = |i: usize| f.get(i).and_then(|x| x.parse::<f64>().ok()).unwrap_or(f64::NAN);
    (ticks(11) + ticks(12)) / 100.0 // utime, stime (fields 14, 15 of the file)
}

/// FNV-1a hash of every array of the cloud as raw bits: equal hashes across builds say the
/// cloud did not change (e.g. between the AVX2 and the baseline path, or two commits).
fn cloud_hash(c: &FusedCloud) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    let mut eat = |x: u32| {
        for b in x.to_le_bytes() {
            h = (h ^ b as u64).wrapping_mul(0x0100_0000_01b3);
        }
    };
    for p in c.position.iter().chain(&c.normal) {
        p.iter().for_each(|x| eat(x.to_bits()));
    }
    for v in [&c.temperature, &c.uv, &c.uv_score] {
        v.iter().for_each(|x| eat(x.to_bits()));
    }
    c.rgb.iter().flatten().for_each(|&x| eat(x as u32));
    c.flags.iter().for_each(|&x| eat(x as u32));
    h
}

fn main() {
    let n: usize = std::env::args().nth(1).and_then(|s| s.parse().ok()).unwrap_or(100);
    let rig = scene::rig();
    let sc = scene::Scene::default();
    let (rgbd, t, u) = scene::skewed_frames(&rig, &sc);
    let mut fuser = Fuser::new(&rig, &FusionConfig::default()).expect("fuser");
    let mut cloud = FusedCloud::default();
    let input = FuseInput { rgbd: &rgbd, thermal: Some(&t), uv: Some(&u) };
    fuser.fuse(input, None, &mut cloud).expect("warm-up");
    let (c0, w0) = (cpu_seconds(), std::time::Instant::now());
    for _ in 0..n {
        std::hint::black_box(fuser.fuse(std::hint::black_box(input), None, &mut cloud).expect("fuse"));
    }
    let (cpu, wall) = (cpu_seconds() - c0, w0.elapsed().as_secs_f64());
    println!(
        "{n} fuses on {} rayon threads ({:?}): {:.2} ms CPU per frame, {:.2} ms wall per frame, cloud hash {:016x}",
        rayon::current_num_threads(),
        fuser.simd(),
        cpu * 1e3 / n as f64,
        wall * 1e3 / n as f64,
        cloud_hash(&cloud)
    );
}
