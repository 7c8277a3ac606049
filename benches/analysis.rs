//! Offline analysis: a φz sweep at the Sec. 6.1 pose (−180°..180° in 0.1° steps, 3601 points,
//! with minima and singularity refinement) and the performance map of Fig. 5a over the Sec. 6.2
//! milling trajectory (1062 path samples × 361 φz values, `perf_map` on 2 threads).
//!
//! `cargo bench --bench analysis`

mod common;

use common::{repo, y_sec61};
use criterion::{criterion_group, criterion_main, Criterion};
use motiongen_control::analysis::{perf_map, sweep};
use motiongen_control::scenario::{parse_scenario, TaskTrajectory};
use motiongen_kinematics::config::load_robot;
use motiongen_kinematics::hexapod::HexapodModel;
use std::hint::black_box;
use std::time::Duration;

fn phi_sweep(c: &mut Criterion) {
    let m = HexapodModel::icinco2021();
    let y = y_sec61();
    let s = sweep(&m, &y, -180.0, 180.0, 0.1);
    assert_eq!(s.phi_z_deg.len(), 3601);
    let mut g = c.benchmark_group("analysis");
    g.bench_function("sweep_3601", |b| {
        b.iter(|| black_box(sweep(&m, black_box(&y), -180.0, 180.0, 0.1)))
    });
    g.finish();
}

fn map(c: &mut Criterion) {
    let text = std::fs::read_to_string(repo("config/scenarios/milling_bezel.toml"))
        .expect("scenario file");
    let s = parse_scenario(&text, "milling_bezel.toml").expect("scenario");
    let spec = load_robot(&repo("config/robots/hexapod_icinco2021_traj.toml")).expect("robot");
    let m = *spec.model.as_hexapod().expect("hexapod");
    let traj = TaskTrajectory::from_scenario(&s).expect("trajectory");
    let d = perf_map(&m, &traj, 1062, 1.0, 2, &|_, _| {});
    assert_eq!(d.evaluations, 1062 * 361);
    let mut g = c.benchmark_group("analysis");
    g.sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(8));
    g.bench_function("perf_map_1062x361_2threads", |b| {
        b.iter(|| black_box(perf_map(&m, &traj, 1062, 1.0, 2, &|_, _| {})))
    });
    g.finish();
}

fn config() -> Criterion {
    Criterion::default()
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(4))
}

criterion_group! {
    name = benches;
    config = config();
    targets = phi_sweep, map
}
criterion_main!(benches);
