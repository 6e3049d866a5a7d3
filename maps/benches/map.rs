//! Voxel map figures (docs/performance.md, "Voxel map"):
//! integration of one 640x480 (307,200-point) fused frame (exact views of a floor, and frames
//! of the simulator's toilet walk fused by registration's `Fuser`: what a build integrates); save and load of a 1 M-voxel map;
//! one query over 1 M voxels; and bytes per occupied voxel (printed, not timed).
//!
//! `cargo bench -p maps --bench map`
#![allow(missing_docs)] // criterion_group! generates an undocumented pub fn

#[path = "../tests/common/mod.rs"]
mod common;

use std::hint::black_box;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion};
use maps::{file, query, Integrator, MapConfig, QueryConfig, VoxelMap};
use registration::FusedCloud;
use sensors::Stamp;

fn bench_integrate(c: &mut Criterion) {
    let scene = common::Scene::floor();
    let poses = common::ring_poses(8, 0.8);
    let mut map = VoxelMap::new(MapConfig::default()).expect("config");
    let mut integ = Integrator::new();
    let clouds: Vec<FusedCloud> =
        poses.iter().enumerate().map(|(k, p)| common::render(&scene, p, 640, 480, 525.0, Stamp::from_secs(k as f64 * 0.1), true)).collect();
    for (cl, p) in clouds.iter().zip(&poses) {
        integ.integrate(&mut map, cl, p).expect("integrate");
    }
    let valid = clouds[0].valid_count();
    eprintln!(
        "integration frame: {} points ({} with depth); warm map {} voxels, {:.1} bytes/voxel",
        clouds[0].len(),
        valid,
        map.len(),
        map.memory_bytes() as f64 / map.len() as f64
    );
    let mut k = 0usize;
    c.bench_function("integrate_frame_640x480", |b| {
        b.iter(|| {
            k = (k + 1) % clouds.len();
            black_box(integ.integrate(&mut map, &clouds[k], &poses[k]).expect("integrate"))
        })
    });
}

fn bench_integrate_sim(c: &mut Criterion) {
    // Every 10th frame of the 300-frame toilet walk at its true pose; the map is warmed with all of them.
    let input = common::sim::toilet_walk(300, (0..300).step_by(10));
    let mut map = VoxelMap::new(common::sim::toilet_map_config()).expect("config");
    let mut integ = Integrator::new();
    let mut last = None;
    for (cl, p) in &input {
        last = Some(integ.integrate(&mut map, cl, p).expect("integrate"));
    }
    eprintln!("simulated toilet walk: {} frames, warm map {} voxels; last frame {:?}", input.len(), map.len(), last);
    let mut k = 0usize;
    c.bench_function("integrate_sim_frame_640x480", |b| {
        b.iter(|| {
            k = (k + 1) % input.len();
            black_box(integ.integrate(&mut map, &input[k].0, &input[k].1).expect("integrate"))
        })
    });
}

fn bench_file_and_queries(c: &mut Criterion) {
    let map = common::million_voxel_map();
    eprintln!(
        "1M map: {} voxels in {} blocks, {:.2} bytes/voxel in memory",
        map.len(),
        map.block_count(),
        map.memory_bytes() as f64 / map.len() as f64
    );
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("million.smap");
    file::save(&map, &path).expect("save");
    eprintln!("1M map file: {} bytes", std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0));
    let mut g = c.benchmark_group("map_1m");
    g.sample_size(10).measurement_time(Duration::from_secs(8));
    g.bench_function("save", |b| b.iter(|| file::save(black_box(&map), &path).expect("save")));
    g.bench_function("load", |b| b.iter(|| black_box(file::load(&path).expect("load"))));
    let q = QueryConfig::default();
    let n = query::contaminated(&map, &q).len();
    let h = query::heat(&map, &q).len();
    eprintln!("1M map: {n} contaminated regions, {h} heat traces");
    g.bench_function("query_contaminated", |b| b.iter(|| black_box(query::contaminated(&map, &q))));
    g.bench_function("query_heat", |b| b.iter(|| black_box(query::heat(&map, &q))));
    g.bench_function("query_coverage", |b| b.iter(|| black_box(query::coverage(&map, &q))));
    g.finish();
}

criterion_group!(benches, bench_integrate, bench_integrate_sim, bench_file_and_queries);
criterion_main!(benches);
