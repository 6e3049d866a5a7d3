//! Simulator speed: one RGB-D, thermal and UV image of the toilet walk (full and fast modes),
//! and one calibration-board view of all three cameras.
//!
//! `cargo bench -p sensors --bench sim`

use criterion::{criterion_group, criterion_main, Criterion};
use sensors::sim::board_render::{board_centre, render_board_view, BoardRenderConfig};
use sensors::sim::{default_rig, RenderMode, SimConfig, Simulator};
use sensors::Board;

fn frames(c: &mut Criterion) {
    let mut g = c.benchmark_group("sim_toilet");
    g.sample_size(10);
    for mode in [RenderMode::Full, RenderMode::Fast] {
        let sim = Simulator::new(SimConfig { frames: 300, render: mode, ..SimConfig::default() }).expect("toilet");
        let tag = format!("{mode:?}").to_lowercase();
        g.bench_function(format!("rgbd_640x480_{tag}"), |b| b.iter(|| sim.render_rgbd(100)));
        g.bench_function(format!("uv_640x480_{tag}"), |b| b.iter(|| sim.render_uv(100)));
        if mode == RenderMode::Full {
            g.bench_function("thermal_160x120", |b| b.iter(|| sim.render_thermal(30)));
        }
    }
    g.finish();
}

fn board(c: &mut Criterion) {
    let rig = default_rig();
    let board = Board::default();
    let ctr = board_centre(&board);
    let pose = nalgebra::Isometry3::translation(0.0, 0.0, 0.6) * nalgebra::Isometry3::translation(-ctr.x, -ctr.y, 0.0);
    let cfg = BoardRenderConfig::default();
    let mut g = c.benchmark_group("sim_board");
    g.sample_size(10);
    g.bench_function("view_rgb_thermal_uv_4x4ss", |b| b.iter(|| render_board_view(&rig, &board, &pose, &cfg, 1)));
    g.finish();
}

criterion_group!(benches, frames, board);
criterion_main!(benches);
