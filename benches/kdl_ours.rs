//! Our side of the Orocos KDL comparison (`benches/kdl/run.sh` runs it alternately with
//! `benches/kdl/kdl_bench.cpp`): the same UR5 chain (manufacturer's DH + the angled tool of
//! `motiongen bench step`), the same seeded joint configurations q and twists v (the same
//! xorshift64* generator), the same batching and timing method. Prints one JSON object.
//!
//! Measured per call, in batches of `BATCH` calls (time per call = batch time / BATCH):
//! - `fk`: `SerialModel::fk` (tool pose);
//! - `jac`: `SerialModel::jacobian_geo` (tool point, base frame: KDL's `JntToJac`);
//! - `fk_jac_lu`: fk + jacobian_geo + q̇ = J⁻¹v by LU (what a regular 6 × 6 pinv reduces to);
//! - `fk_jac_svd`: fk + jacobian_geo + q̇ = J^+v by nalgebra's SVD (the same kind of solve as
//!   KDL's `ChainIkSolverVel_pinv`, which also recomputes J inside);
//! - `step`: one `SerialNullspaceController::step` (Newton correction, eq. 20 task acceleration,
//!   nullspace direction, the two-evaluation gradient of cond(J_x), limits) along the UR5
//!   trajectory of `motiongen bench step`, timed per step (no batches: it carries state);
//! - `step_x`: one `ArmController::step` — the x-space controller the daemon runs for arms
//!   (seeded Newton IK of (y, φz), J_x⁻¹, J̇_x q̇, the gradient, limits) — along the same
//!   trajectory (`step_x_errors`: steps it refused, e.g. a joint limit; timed all the same).
//!
//! Checksums of fk positions and Jacobian entries let `run.sh` check that both sides computed
//! the same thing.
//!
//! `cargo bench --bench kdl_ours -- [--n N] [--rounds R]`

mod common;

#[allow(dead_code)]
#[path = "../src/cli_bench.rs"]
mod cli_bench;

use common::Rng;
use motiongen_control::nullspace::TaskSetpoint;
use motiongen_control::serial_controller::{SerialCommand, SerialNullspaceController};
use nalgebra::{Matrix6, Vector6};
use serde_json::json;
use std::hint::black_box;
use std::time::Instant;

const BATCH: usize = 64;
/// Same seed as `kdl_bench.cpp`.
const SEED: u64 = 0x00c0_ffee_1234_5678;

fn stats(mut v: Vec<f64>) -> serde_json::Value {
    v.sort_by(f64::total_cmp);
    let r = |q: f64| v[((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1];
    json!({"median_ns": r(0.5), "p99_ns": r(0.99), "max_ns": r(1.0), "batches": v.len()})
}

/// Time `f(i)` over all inputs in batches; returns ns per call of each batch.
fn batched(n: usize, rounds: usize, mut f: impl FnMut(usize)) -> Vec<f64> {
    let mut out = Vec::with_capacity(rounds * n / BATCH);
    for _ in 0..rounds {
        for b in 0..n / BATCH {
            let t0 = Instant::now();
            for i in b * BATCH..(b + 1) * BATCH {
                f(i);
            }
            out.push(t0.elapsed().as_nanos() as f64 / BATCH as f64);
        }
    }
    out
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let arg = |name: &str, def: usize| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .and_then(|s| s.parse().ok())
            .unwrap_or(def)
    };
    let n = arg("--n", 4096) / BATCH * BATCH;
    let rounds = arg("--rounds", 20);

    let m = cli_bench::ur5_bench_model();
    let mut rng = Rng(SEED);
    let pi = std::f64::consts::PI;
    let mut qs = Vec::with_capacity(n);
    let mut vs = Vec::with_capacity(n);
    for _ in 0..n {
        qs.push(Vector6::from_fn(|_, _| rng.uniform(-pi, pi)));
        vs.push(Vector6::from_fn(|_, _| rng.uniform(-1.0, 1.0)));
    }

    // Checksums (outside the timing).
    let (mut ck_fk, mut ck_jac) = (0.0, 0.0);
    for q in &qs {
        let t = m.fk(q).translation.vector;
        ck_fk += t.x + t.y + t.z;
        ck_jac += m.jacobian_geo(q).sum();
    }

    let mut sink = 0.0;
    let fk = batched(n, rounds, |i| {
        sink += black_box(m.fk(black_box(&qs[i]))).translation.vector.x;
    });
    let jac = batched(n, rounds, |i| {
        sink += black_box(m.jacobian_geo(black_box(&qs[i])))[(0, 0)];
    });
    let fk_jac_lu = batched(n, rounds, |i| {
        let q = black_box(&qs[i]);
        let t = m.fk(q);
        let j: Matrix6<f64> = m.jacobian_geo(q);
        let qd = j.lu().solve(black_box(&vs[i])).unwrap_or_default();
        sink += black_box(t.translation.vector.x + qd[0]);
    });
    let fk_jac_svd = batched(n, rounds, |i| {
        let q = black_box(&qs[i]);
        let t = m.fk(q);
        let j: Matrix6<f64> = m.jacobian_geo(q);
        let qd = j
            .svd(true, true)
            .solve(black_box(&vs[i]), 1e-5)
            .unwrap_or_default();
        sink += black_box(t.translation.vector.x + qd[0]);
    });

    // The controller along the UR5 trajectory.
    let traj = cli_bench::ur5_trajectory(&m).expect("UR5 trajectory");
    let p = cli_bench::ur5_params();
    let q0 = Vector6::from_row_slice(&cli_bench::UR5_Q0_RAD);
    let mut c = SerialNullspaceController::new(&m, &p, &q0).expect("controller");
    let mut out = SerialCommand::default();
    let steps = (traj.duration_s() / p.dt_s).round() as usize + 1;
    // Each step timed along the trajectory; returns the times and the steps that returned Err.
    let along = |step: &mut dyn FnMut(&TaskSetpoint) -> bool| {
        let mut ns = Vec::with_capacity(steps);
        let mut errors = 0u64;
        for k in 0..steps {
            let (y, yd, ydd) = traj.sample(k as f64 * p.dt_s);
            let sp = TaskSetpoint { y, yd, ydd };
            let t0 = Instant::now();
            let ok = step(black_box(&sp));
            ns.push(t0.elapsed().as_nanos() as f64);
            errors += u64::from(!ok);
        }
        (ns, errors)
    };
    let (step_ns, step_errors) = along(&mut |sp| c.step(sp, &mut out).is_ok());
    assert_eq!(step_errors, 0, "UR5 step failed");
    let mut cx = motiongen_control::nullspace::ArmController::new(&m, &p, m.fk_x(&q0)[5])
        .expect("x-space controller");
    cx.set_seed(&q0);
    let mut outx = motiongen_control::nullspace::JointCommandOf::<6>::default();
    let (step_x_ns, step_x_errors) = along(&mut |sp| cx.step(sp, &mut outx).is_ok());
    black_box(sink);

    let v = json!({
        "impl": "motiongen",
        "n": n, "rounds": rounds, "batch": BATCH,
        "fk": stats(fk), "jac": stats(jac),
        "fk_jac_lu": stats(fk_jac_lu), "fk_jac_svd": stats(fk_jac_svd),
        "step": stats(step_ns),
        "step_x": stats(step_x_ns), "step_x_errors": step_x_errors,
        "checksum": {"fk": ck_fk, "jac": ck_jac},
    });
    println!("{v}");
}
