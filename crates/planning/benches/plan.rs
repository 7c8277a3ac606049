//! Planning time of the Sec. 6.2 milling path (`config/scenarios/milling_bezel.toml`): the whole
//! `plan` call (map 1062 × 361, DP, smoothing, 1 ms check, time-scaling rounds) with a free
//! start φz and with the Table 3 start of set 1 (−30°), on the cores `PlanOptions::default`
//! finds (2 here); and with the daemon's job options (`limit_margin` 0.9, `job_plan_options` in
//! the binary: 11 rounds instead of 5).
//!
//! `cargo bench -p motiongen-planning --bench plan`

use criterion::{criterion_group, criterion_main, Criterion};
use motiongen_control::scenario::parse_scenario;
use motiongen_kinematics::config::load_robot;
use motiongen_planning::{plan, PathSpec, PlanOptions};
use std::hint::black_box;
use std::path::PathBuf;
use std::time::Duration;

fn repo(p: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(p)
}

fn bench_plan(c: &mut Criterion) {
    let text = std::fs::read_to_string(repo("config/scenarios/milling_bezel.toml"))
        .expect("scenario file");
    let s = parse_scenario(&text, "milling_bezel.toml").expect("scenario");
    let spec = load_robot(&repo("config/robots/hexapod_icinco2021_traj.toml")).expect("robot");
    let m = *spec.model.as_hexapod().expect("hexapod");
    let path = PathSpec::from_scenario(&s).expect("multipoint");
    let opts = PlanOptions::default();
    let mut g = c.benchmark_group("plan");
    g.sample_size(10)
        .measurement_time(Duration::from_secs(20))
        .warm_up_time(Duration::from_secs(2));
    g.bench_function("milling_free_start", |b| {
        b.iter(|| black_box(plan(&m, &path, None, &opts).expect("plans")))
    });
    g.bench_function("milling_start_set1_-30deg", |b| {
        b.iter(|| black_box(plan(&m, &path, Some((-30f64).to_radians()), &opts).expect("plans")))
    });
    let job = PlanOptions {
        limit_margin: 0.9,
        ..PlanOptions::default()
    };
    g.bench_function("milling_free_start_margin_0.9", |b| {
        b.iter(|| black_box(plan(&m, &path, None, &job).expect("plans")))
    });
    g.bench_function("milling_start_set1_-30deg_margin_0.9", |b| {
        b.iter(|| black_box(plan(&m, &path, Some((-30f64).to_radians()), &job).expect("plans")))
    });
    g.finish();
}

criterion_group!(benches, bench_plan);
criterion_main!(benches);
