//! The Sec. 6.1 position-level pose optimisation (eq. 6) to convergence, for each method: from
//! φz = 0 at r = (0.05, 0.03, 0.6) m, φx = 30°, φy = −30° (cond 107.5) to the nearest minimum
//! (56.1 at φz ≈ −25°). The paper needs 394 Newton iterations, 226 ms.
//!
//! `cargo bench --bench pose_opt`

mod common;

use common::{pose, y_sec61};
use criterion::{criterion_group, criterion_main, Criterion};
use motiongen_control::pose_opt::{HexapodPoseOptimizer, Method, PoseOptParams};
use motiongen_kinematics::hexapod::HexapodModel;
use std::hint::black_box;
use std::time::Duration;

fn pose_opt(c: &mut Criterion) {
    let m = HexapodModel::icinco2021();
    let y = y_sec61();
    let q0 = m.ik(&pose(&y, 0.0)).expect("IK at the start pose").q;
    // ≈30 kB of matrices: on the heap, not the bench thread's stack.
    let mut opt = Box::new(HexapodPoseOptimizer::new(&m, &PoseOptParams::default()).expect("opt"));
    let mut g = c.benchmark_group("pose_opt_sec61");
    for (name, method) in [
        ("newton", Method::Newton),
        ("newton_general", Method::NewtonGeneral),
        ("search", Method::Search),
    ] {
        let r = opt.optimize(&y, &q0, method).expect("optimisation");
        assert!(r.converged, "{name}: not converged");
        eprintln!(
            "pose_opt {name}: h = {:.4} at phi_z = {:.3} deg, {} iterations, {} evaluations",
            r.h,
            r.x[5].to_degrees(),
            r.iterations,
            r.evaluations
        );
        g.bench_function(name, |b| {
            b.iter(|| black_box(opt.optimize(black_box(&y), black_box(&q0), method)))
        });
    }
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
    targets = pose_opt
}
criterion_main!(benches);
