//! One controller step, along the streamed trajectories of `motiongen bench step`: the hexapod
//! full-joint-space controller (Table 3 setting set1) and its actuator-space variant on the
//! Sec. 6.2 milling trajectory, and the UR5 controller on the bezel-shaped path of
//! `src/cli_bench.rs`. Each iteration is the next sample of the trajectory; at its end, or after
//! a failed step, the controller is reset to its start state outside the timed region (the
//! actuator-space variant fails at t = 12.301 s of the milling trajectory, so it is measured
//! over the first 12.3 s only; `motiongen bench step` reports that failure).
//!
//! `cargo bench --bench controller`

mod common;

#[allow(dead_code)]
#[path = "../src/cli_bench.rs"]
mod cli_bench;

use common::{repo, DEG};
use criterion::{criterion_group, criterion_main, Criterion};
use motiongen_control::nullspace::{
    ControllerParams, JointCommand, NullspaceController, NullspaceSpace, TaskSetpoint,
};
use motiongen_control::scenario::{parse_scenario, TaskTrajectory};
use motiongen_control::serial_controller::{SerialCommand, SerialNullspaceController};
use motiongen_kinematics::config::load_robot;
use nalgebra::Vector6;
use std::hint::black_box;
use std::time::{Duration, Instant};

/// Milling setpoints and the set1 parameters and start φz.
fn milling_set1() -> (
    motiongen_kinematics::hexapod::HexapodModel,
    Vec<TaskSetpoint>,
    ControllerParams,
    f64,
) {
    let path = repo("config/scenarios/milling_bezel.toml");
    let text = std::fs::read_to_string(&path).expect("scenario file");
    let s = parse_scenario(&text, "milling_bezel.toml").expect("scenario");
    let spec = load_robot(&repo("config/robots/hexapod_icinco2021_traj.toml")).expect("robot");
    let model = *spec.model.as_hexapod().expect("hexapod");
    let traj = TaskTrajectory::from_scenario(&s).expect("trajectory");
    let st = s
        .settings
        .iter()
        .find(|st| st.name == "set1")
        .expect("set1");
    let p = st.params(s.dt_s).expect("params");
    let n = (traj.duration_s() / s.dt_s).round() as usize + 1;
    let sps = (0..n).map(|k| traj.sample(k as f64 * s.dt_s).0).collect();
    (model, sps, p, st.phi_z0_deg * DEG)
}

/// Time `iters` consecutive steps of `ctrl` along `sps`, restarting from `fresh` at the end.
macro_rules! step_along {
    ($ctrl:expr, $fresh:expr, $sps:expr, $k:expr, $out:expr, $iters:expr) => {{
        let mut total = Duration::ZERO;
        for _ in 0..$iters {
            if *$k == $sps.len() {
                *$ctrl = $fresh.clone();
                *$k = 0;
            }
            let t0 = Instant::now();
            let r = $ctrl.step(black_box(&$sps[*$k]), $out);
            total += t0.elapsed();
            // A failed step (the actuator-space variant leaves the stroke limits at
            // t = 12.301 s on this trajectory) ends the pass: restart from the beginning.
            *$k = if black_box(r).is_ok() {
                *$k + 1
            } else {
                $sps.len()
            };
        }
        total
    }};
}

fn hexapod(c: &mut Criterion) {
    let (model, sps, p, phi0) = milling_set1();
    let mut g = c.benchmark_group("step");
    for (name, space) in [
        ("hexapod_full_set1", NullspaceSpace::FullJoint),
        ("hexapod_actuator_set1", NullspaceSpace::Actuator),
    ] {
        let params = ControllerParams { space, ..p };
        let fresh = NullspaceController::new(&model, &params, phi0).expect("controller");
        let mut ctrl = fresh.clone();
        let mut out = JointCommand::default();
        let mut k = 0usize;
        g.bench_function(name, |b| {
            b.iter_custom(|iters| step_along!(&mut ctrl, fresh, sps, &mut k, &mut out, iters))
        });
    }
    g.finish();
}

fn ur5(c: &mut Criterion) {
    let m = cli_bench::ur5_bench_model();
    let traj = cli_bench::ur5_trajectory(&m).expect("UR5 trajectory");
    let p = cli_bench::ur5_params();
    let n = (traj.duration_s() / p.dt_s).round() as usize + 1;
    let sps: Vec<TaskSetpoint> = (0..n)
        .map(|k| {
            let (y, yd, ydd) = traj.sample(k as f64 * p.dt_s);
            TaskSetpoint { y, yd, ydd }
        })
        .collect();
    let q0 = Vector6::from_row_slice(&cli_bench::UR5_Q0_RAD);
    let fresh = SerialNullspaceController::new(&m, &p, &q0).expect("controller");
    let mut ctrl = fresh.clone();
    let mut out = SerialCommand::default();
    let mut k = 0usize;
    let mut g = c.benchmark_group("step");
    g.bench_function("ur5", |b| {
        b.iter_custom(|iters| step_along!(&mut ctrl, fresh, sps, &mut k, &mut out, iters))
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
    targets = hexapod, ur5
}
criterion_main!(benches);
