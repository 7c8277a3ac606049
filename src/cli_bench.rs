//! `motiongen bench step|deadline` (and the helpers of `bench worst`, whose body lives in
//! `cli_daemon.rs`): per-step compute time of the real-time controllers over a whole trajectory,
//! and loop wake-up latency side by side with Debian's `cyclictest`.
//!
//! This is a measuring tool at the edge: it allocates, reads the clock, starts processes and
//! prints. It never asserts a time: it reports medians and worst cases, and ratios that were
//! measured in the same run (DESIGN.md §7). Nothing here is used by the daemon's loop.
//!
//! # `bench step`
//! Runs each controller sample by sample over a full streamed trajectory, with
//! `std::time::Instant` read immediately before and after every `step` call (the read itself,
//! ≈20–40 ns with the TSC clock source, is included). Trajectories:
//! - hexapod: the Sec. 6.2 milling trajectory (`config/scenarios/milling_bezel.toml`, robot
//!   `config/robots/hexapod_icinco2021_traj.toml`), 63.1 s, 63 101 samples of 1 ms. The full
//!   joint-space controller runs once per Table 3 setting (set1..set4, pooled into
//!   `hexapod_full`) and once for the non-redundant reference (`ref`, φz held); the actuator-space
//!   variant (`NullspaceSpace::Actuator`) runs with setting set1. Every Table 3 setting runs
//!   with the default gradient ([`ControllerParams::default`]`.gradient`) and, interleaved
//!   sample by sample with it (two controllers, the same setpoints, the order swapped every
//!   sample, so that the machine's load drifts over both alike), with the other one
//!   (`quotient` | `analytic`, `crates/control/src/nullspace.rs`); the pooled medians and p99
//!   are compared as analytic / quotient. The actuator-space, reference and UR5 runs use the
//!   default.
//! - UR5: no paper trajectory exists for it, so [`ur5_trajectory`] builds a comparable one: the
//!   shape of the milling bezel (a 250 mm × 200 mm rectangle around the start pose, the tool
//!   tilted 30° to one side along each edge, the tilt changed at rest at the corners; 45° as in
//!   the milling path winds a UR5 joint past ±360° in the second half), two laps, rest-to-rest
//!   jerk-limited segments with the milling limits (50 mm/s, 10 °/s, 10 ms acceleration and jerk
//!   times, 1 ms samples): about 66 s. The arm carries the angled tool of the serial-controller tests (0.1 m
//!   along the flange axis, tilted 0.5 rad about the flange y-axis) so that cond(J_x) depends on
//!   φz and the nullspace motion has work to do; gains K_P = 1, K_D = 0.5, K_v = 0.8 (Sec. 6.1.1).
//!
//! The ratio to the paper is `paper time / our median` (how many times faster): 0.87 ms per
//! sample for the redundant hexapod, 0.20 ms for the non-redundant one (MATLAB/mex, i5-7500).
//!
//! # `bench deadline`
//! [`bench_deadline_with`] runs `cyclictest` (rt-tests) with the loop's period, SCHED_FIFO
//! priority and CPU, parses its histogram into p50/p99/max wake-up latency, and, if the caller
//! passes one, runs the daemon-loop side through a [`DaemonLoopFn`] closure with the same
//! [`DeadlineOptions`], then prints both side by side with their difference. `--load` puts
//! `stress-ng --cpu 1` on the other core for the whole measurement. `--plan` measures the
//! daemon twice instead of streaming to it: at rest, then at rest while its job thread plans the
//! paper's milling path as path jobs back to back ([`DaemonWorkload`]) — the loop's timing
//! during a plan beside the same loop without one.
//!
//! # `bench worst`
//! `cli_daemon::bench_worst` prices the motion layer's worst cycle (`crates/motion/src/lib.rs`, "the work
//! per cycle is bounded"): the daemon's default config, the demo's 30 ms milling path tracked
//! from its start; at 30 states along the path (every 2 s) the state is cloned and one cycle is
//! timed two ways, each `reps` times: the nominal tracking cycle (next sample); and the worst
//! cycle — a `target` setpoint outside the workspace (every φz sample of the workspace check
//! fails) arriving while tracking, with every gate verdict that would pass forced to "brake not
//! verified" (`InjectedFault::ForceGateUnsafe`; the real verdict, brake verification included,
//! still computed): the tracking attempt, both partial approaches and the four controller rungs
//! of the stop are refused and the verified brake's next sample is published — 7 controller
//! steps, 7 gate verdicts, brake samples verified up to the cycle's budget (80; counted), 3
//! stopping-point IKs and the 73-sample workspace check. Reported: median / p99 / max of each,
//! the controller steps per cycle (counted), and the goal (worst-case median ≤ 250 µs).

use motiongen_control::nullspace::{
    ControllerParams, GradientMethod, JointCommand, NullspaceController, NullspaceSpace,
    TaskSetpoint,
};
use motiongen_control::scenario::{parse_scenario, ScenarioFile, TaskTrajectory};
use motiongen_control::serial_controller::{SerialCommand, SerialNullspaceController};
use motiongen_control::trajectory::{MultipointSCurve, SCurveParams};
use motiongen_kinematics::config::load_robot;
use motiongen_kinematics::hexapod::HexapodModel;
use motiongen_kinematics::serial::SerialModel;
use nalgebra::{Isometry3, SVector, Vector3, Vector5, Vector6};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The paper's time per 1 ms sample of the redundant hexapod (MATLAB/mex on an i5-7500), µs.
pub const PAPER_STEP_US: f64 = 870.0;
/// The paper's time per sample of the non-redundant hexapod, µs.
pub const PAPER_STEP_NONREDUNDANT_US: f64 = 200.0;

const DEG: f64 = std::f64::consts::PI / 180.0;
const SCENARIO: &str = "config/scenarios/milling_bezel.toml";

// ------------------------------------------------------------------------------------------
// Statistics
// ------------------------------------------------------------------------------------------

/// Percentiles of a set of durations, µs (nearest-rank).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepStats {
    /// Number of values.
    pub samples: usize,
    /// Median, µs.
    pub median_us: f64,
    /// 99th percentile, µs.
    pub p99_us: f64,
    /// 99.9th percentile, µs.
    pub p999_us: f64,
    /// Maximum, µs.
    pub max_us: f64,
    /// Number of values above 50 µs (the worst-case goal).
    pub over_50us: usize,
}

/// Nearest-rank percentile `q` ∈ [0, 1] of a sorted slice.
fn rank<T: Copy>(sorted: &[T], q: f64) -> Option<T> {
    if sorted.is_empty() {
        return None;
    }
    let k = ((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
    Some(sorted[k - 1])
}

impl StepStats {
    /// Statistics of per-step times in ns (sorted in place).
    pub fn from_ns(ns: &mut [u64]) -> Self {
        ns.sort_unstable();
        let us = |q: f64| rank(ns, q).unwrap_or(0) as f64 * 1e-3;
        Self {
            samples: ns.len(),
            median_us: us(0.5),
            p99_us: us(0.99),
            p999_us: us(0.999),
            max_us: us(1.0),
            over_50us: ns.len() - ns.partition_point(|&v| v <= 50_000),
        }
    }

    /// The statistics as JSON, with the ratio `paper_us / median`.
    pub fn json(&self, paper_us: f64) -> Value {
        json!({
            "median_us": self.median_us,
            "p99_us": self.p99_us,
            "p999_us": self.p999_us,
            "max_us": self.max_us,
            "ratio_to_paper": paper_us / self.median_us,
            "samples": self.samples,
            "over_50us": self.over_50us,
        })
    }
}

// ------------------------------------------------------------------------------------------
// bench step
// ------------------------------------------------------------------------------------------

/// One controller run over a trajectory.
struct Run {
    label: String,
    /// Per-step compute times, ns (one per successful sample, in order).
    ns: Vec<u64>,
    /// Samples of the trajectory.
    planned: usize,
    /// Where and why the run stopped early (a step error), if it did.
    failure: Option<(f64, &'static str)>,
}

/// Find the repository's `config/` tree: the working directory first, then the source tree
/// this binary was built from.
pub fn repo_file(rel: &str) -> Result<PathBuf, String> {
    let here = PathBuf::from(rel);
    if here.is_file() {
        return Ok(here);
    }
    let built = Path::new(env!("CARGO_MANIFEST_DIR")).join(rel);
    if built.is_file() {
        return Ok(built);
    }
    Err(format!(
        "{rel}: not found in the working directory nor in {} (run from the repository root)",
        env!("CARGO_MANIFEST_DIR")
    ))
}

/// The Sec. 6.2 milling scenario, its hexapod and its trajectory.
fn milling() -> Result<(ScenarioFile, HexapodModel, TaskTrajectory), String> {
    let path = repo_file(SCENARIO)?;
    let text = std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    let s = parse_scenario(&text, &path.display().to_string()).map_err(|e| e.to_string())?;
    let robot_path = path.parent().unwrap_or(Path::new(".")).join(&s.robot);
    let spec = load_robot(&robot_path).map_err(|e| e.to_string())?;
    let model = *spec
        .model
        .as_hexapod()
        .ok_or_else(|| format!("{}: not a hexapod", robot_path.display()))?;
    let traj = TaskTrajectory::from_scenario(&s).map_err(|e| e.to_string())?;
    Ok((s, model, traj))
}

/// Run the hexapod controller over `traj`, timing every step.
fn run_hexapod(
    label: &str,
    model: &HexapodModel,
    traj: &TaskTrajectory,
    params: &ControllerParams,
    phi_z0_rad: f64,
) -> Result<Run, String> {
    let mut c = NullspaceController::new(model, params, phi_z0_rad)
        .map_err(|e| format!("{label}: {}", e.describe()))?;
    let n = (traj.duration_s() / params.dt_s).round() as usize + 1;
    // Setpoints first, so that only the step is between the two clock reads.
    let sps: Vec<TaskSetpoint> = (0..n)
        .map(|k| traj.sample(k as f64 * params.dt_s).0)
        .collect();
    let mut ns = Vec::with_capacity(n);
    let mut out = JointCommand::default();
    let mut failure = None;
    for (k, sp) in sps.iter().enumerate() {
        let t0 = Instant::now();
        let r = c.step(sp, &mut out);
        let dt = t0.elapsed();
        if let Err(e) = r {
            failure = Some((k as f64 * params.dt_s, e.describe()));
            break;
        }
        ns.push(dt.as_nanos() as u64);
    }
    Ok(Run {
        label: label.into(),
        ns,
        planned: n,
        failure,
    })
}

/// [`run_hexapod`] for two parameter sets side by side: both controllers step the same
/// setpoint sequence, alternating sample by sample (the order swapped every sample), so that
/// the machine's load drifts over both alike. A controller whose step fails stops there; the
/// other goes on.
fn run_hexapod_pair(
    label: &str,
    model: &HexapodModel,
    traj: &TaskTrajectory,
    params: [&ControllerParams; 2],
    phi_z0_rad: f64,
) -> Result<[Run; 2], String> {
    let mk = |p: &ControllerParams| {
        NullspaceController::new(model, p, phi_z0_rad)
            .map_err(|e| format!("{label}: {}", e.describe()))
    };
    let mut c = [mk(params[0])?, mk(params[1])?];
    let dt_s = params[0].dt_s;
    let n = (traj.duration_s() / dt_s).round() as usize + 1;
    let sps: Vec<TaskSetpoint> = (0..n).map(|k| traj.sample(k as f64 * dt_s).0).collect();
    let mut runs = [0, 1].map(|_| Run {
        label: label.into(),
        ns: Vec::with_capacity(n),
        planned: n,
        failure: None,
    });
    let mut out = JointCommand::default();
    for (k, sp) in sps.iter().enumerate() {
        for j in [k % 2, 1 - k % 2] {
            if runs[j].failure.is_some() {
                continue;
            }
            let t0 = Instant::now();
            let r = c[j].step(sp, &mut out);
            let dt = t0.elapsed();
            match r {
                Ok(_) => runs[j].ns.push(dt.as_nanos() as u64),
                Err(e) => runs[j].failure = Some((k as f64 * dt_s, e.describe())),
            }
        }
    }
    Ok(runs)
}

/// The UR5 model of the benchmark: manufacturer's DH with the angled tool (see module docs).
pub fn ur5_bench_model() -> SerialModel {
    let mut m = SerialModel::ur5();
    m.tool = Isometry3::new(Vector3::new(0.0, 0.0, 0.1), Vector3::new(0.0, 0.5, 0.0));
    m
}

/// Start configuration of the UR5 run (rad): elbow up, tool pointing down and forward.
pub const UR5_Q0_RAD: [f64; 6] = [0.05, -1.3, 1.9, -2.0, -0.4, 1.35];

/// Tilt of the tool to one side along each edge of the UR5 path, rad.
pub const UR5_TILT_RAD: f64 = 30.0 * DEG;

/// Laps of the UR5 path: two make it about as long as the milling trajectory (≈ 66 s vs 63.1 s).
pub const UR5_LAPS: usize = 2;

/// The UR5's streamed trajectory (see module docs): from the start pose y0 to the rectangle's
/// first corner, then [`UR5_LAPS`] times around the rectangle (x ∈ x0 + [−125, 125] mm,
/// y ∈ y0 + [−100, 100] mm) with the tool tilted by [`UR5_TILT_RAD`] about x, then y, then −x,
/// then −y (one per edge; changed at rest at the corners) back to the first corner.
pub fn ur5_trajectory(model: &SerialModel) -> Result<MultipointSCurve<5>, String> {
    MultipointSCurve::new(&ur5_waypoints(model, UR5_LAPS), &ur5_scurve_params::<5>()?)
        .map_err(|e| format!("UR5 trajectory: {e:?}"))
}

/// The corners of the UR5 path (see [`ur5_trajectory`]) for `laps` laps, from the start pose.
pub fn ur5_waypoints(model: &SerialModel, laps: usize) -> Vec<Vector5<f64>> {
    let q0 = Vector6::from_row_slice(&UR5_Q0_RAD);
    let x0 = model.fk_x(&q0);
    let y0 = Vector5::new(x0[0], x0[1], x0[2], x0[3], x0[4]);
    let a = UR5_TILT_RAD;
    let (dx, dy) = (0.125, 0.1);
    let corner = |sx: f64, sy: f64, tx: f64, ty: f64| {
        y0 + Vector5::new(sx * dx, sy * dy, 0.0, tx * a, ty * a)
    };
    let lap = [
        corner(1.0, 1.0, 1.0, 0.0),
        corner(1.0, 1.0, 0.0, -1.0),
        corner(1.0, -1.0, 0.0, -1.0),
        corner(1.0, -1.0, -1.0, 0.0),
        corner(-1.0, -1.0, -1.0, 0.0),
        corner(-1.0, -1.0, 0.0, 1.0),
        corner(-1.0, 1.0, 0.0, 1.0),
        corner(-1.0, 1.0, 1.0, 0.0),
    ];
    let mut pts = vec![y0, corner(-1.0, 1.0, 1.0, 0.0)];
    for _ in 0..laps {
        pts.extend_from_slice(&lap);
    }
    pts
}

/// The UR5 path's S-curve timing on `N` axes: 50 mm/s, 10 °/s (a 6th axis, φz, likewise),
/// 10 ms acceleration and jerk times, 1 ms samples.
pub fn ur5_scurve_params<const N: usize>() -> Result<SCurveParams<N>, String> {
    let (v, w) = (0.05, 10.0 * DEG);
    let vmax = SVector::<f64, N>::from_fn(|i, _| if i < 3 { v } else { w });
    SCurveParams::new(vmax, 0.01, 0.01, 1e-3)
        .and_then(|p| p.with_dwell_s(1e-3))
        .map_err(|e| format!("UR5 trajectory parameters: {e:?}"))
}

/// Gains of the UR5 run (Sec. 6.1.1, authors' gradient scaling).
pub fn ur5_params() -> ControllerParams {
    ControllerParams {
        k_p: 1.0,
        k_d: 0.5,
        k_v: 0.8,
        ..Default::default()
    }
}

fn run_ur5() -> Result<(Run, f64), String> {
    let m = ur5_bench_model();
    let traj = ur5_trajectory(&m)?;
    let p = ur5_params();
    let q0 = Vector6::from_row_slice(&UR5_Q0_RAD);
    let mut c = SerialNullspaceController::new(&m, &p, &q0)
        .map_err(|e| format!("ur5: {}", e.describe()))?;
    let n = (traj.duration_s() / p.dt_s).round() as usize + 1;
    let sps: Vec<TaskSetpoint> = (0..n)
        .map(|k| {
            let (y, yd, ydd) = traj.sample(k as f64 * p.dt_s);
            TaskSetpoint { y, yd, ydd }
        })
        .collect();
    let mut ns = Vec::with_capacity(n);
    let mut out = SerialCommand::default();
    let mut failure = None;
    for (k, sp) in sps.iter().enumerate() {
        let t0 = Instant::now();
        let r = c.step(sp, &mut out);
        let dt = t0.elapsed();
        if let Err(e) = r {
            failure = Some((k as f64 * p.dt_s, e.describe()));
            break;
        }
        ns.push(dt.as_nanos() as u64);
    }
    Ok((
        Run {
            label: "ur5".into(),
            ns,
            planned: n,
            failure,
        },
        traj.duration_s(),
    ))
}

impl Run {
    /// Statistics of the timed steps (sorts them).
    fn stats(&mut self) -> StepStats {
        StepStats::from_ns(&mut self.ns)
    }

    /// Completion as JSON: samples planned, whether the run reached the end, the error.
    fn completion_json(&self) -> Value {
        json!({
            "planned_samples": self.planned,
            "completed": self.failure.is_none(),
            "stopped_at_s": self.failure.map(|f| f.0),
            "error": self.failure.map(|f| f.1),
        })
    }

    fn json(&mut self, paper_us: f64) -> Value {
        let mut v = self.stats().json(paper_us);
        if let (Value::Object(o), Value::Object(c)) = (&mut v, self.completion_json()) {
            o.extend(c);
        }
        v
    }
}

fn row(label: &str, s: &StepStats, paper_us: f64) -> String {
    format!(
        "{label:<30} {:>7} {:>8.2} {:>8.2} {:>8.2} {:>9.1} {:>6} {:>9.0}x",
        s.samples,
        s.median_us,
        s.p99_us,
        s.p999_us,
        s.max_us,
        s.over_50us,
        paper_us / s.median_us
    )
}

fn print_run(label: &str, r: &mut Run, paper_us: f64) {
    let st = r.stats();
    println!("{}", row(label, &st, paper_us));
    if let Some((t, e)) = r.failure {
        println!(
            "    stopped at t = {t:.3} s ({} of {} samples): {e}",
            r.ns.len(),
            r.planned
        );
    }
}

/// `motiongen bench step [--json]`: every controller over its whole trajectory, per-step
/// compute time median / p99 / p99.9 / max and the ratio to the paper's 0.87 ms per sample
/// (see the module docs for the trajectories and settings). A run whose step fails stops there
/// and is reported with the samples it completed, the time and the error.
pub fn bench_step(json_out: bool) -> Result<(), String> {
    let (s, model, traj) = milling()?;
    let default_gradient = ControllerParams::default().gradient;
    let other_gradient = match default_gradient {
        GradientMethod::Quotient => GradientMethod::Analytic,
        GradientMethod::Analytic => GradientMethod::Quotient,
    };
    let mut full: Vec<Run> = Vec::new();
    let mut full_other: Vec<Run> = Vec::new();
    let mut reference: Option<Run> = None;
    let mut set1: Option<(ControllerParams, f64)> = None;
    for st in &s.settings {
        let p = st.params(s.dt_s)?;
        let p = ControllerParams {
            space: NullspaceSpace::FullJoint,
            gradient: default_gradient,
            ..p
        };
        let phi0 = st.phi_z0_deg * DEG;
        if !p.redundancy_enabled {
            reference = Some(run_hexapod(&st.name, &model, &traj, &p, phi0)?);
            continue;
        }
        if st.name == "set1" {
            set1 = Some((p, phi0));
        }
        // The other gradient interleaved sample by sample: side by side in one run.
        let po = ControllerParams {
            gradient: other_gradient,
            ..p
        };
        let [r, ro] = run_hexapod_pair(&st.name, &model, &traj, [&p, &po], phi0)?;
        full.push(r);
        full_other.push(ro);
    }
    let (p1, phi1) = set1.ok_or("milling scenario has no setting 'set1'")?;
    let act_params = ControllerParams {
        space: NullspaceSpace::Actuator,
        ..p1
    };
    let mut actuator = run_hexapod("actuator set1", &model, &traj, &act_params, phi1)?;
    let (mut ur5, ur5_duration_s) = run_ur5()?;

    let pool = |runs: &[Run]| Run {
        label: "all Table 3".into(),
        ns: runs.iter().flat_map(|r| r.ns.iter().copied()).collect(),
        planned: runs.iter().map(|r| r.planned).sum(),
        failure: runs.iter().find_map(|r| r.failure),
    };
    let mut pooled = pool(&full);
    let mut pooled_other = pool(&full_other);
    let full_stats = pooled.stats();
    let other_stats = pooled_other.stats();
    // Analytic / quotient, whichever is the default.
    let (an, qu) = match default_gradient {
        GradientMethod::Analytic => (&full_stats, &other_stats),
        GradientMethod::Quotient => (&other_stats, &full_stats),
    };
    let (ratio_median, ratio_p99) = (an.median_us / qu.median_us, an.p99_us / qu.p99_us);
    full.sort_by(|a, b| a.label.cmp(&b.label));
    full_other.sort_by(|a, b| a.label.cmp(&b.label));

    if json_out {
        let mut by_setting = serde_json::Map::new();
        for r in &mut full {
            by_setting.insert(r.label.clone(), r.json(PAPER_STEP_US));
        }
        let mut by_setting_other = serde_json::Map::new();
        for r in &mut full_other {
            by_setting_other.insert(r.label.clone(), r.json(PAPER_STEP_US));
        }
        let v = json!({
            "gradient": default_gradient.name(),
            "hexapod_full": pooled.json(PAPER_STEP_US),
            "hexapod_actuator": actuator.json(PAPER_STEP_US),
            "ur5": ur5.json(PAPER_STEP_US),
            "hexapod_full_by_setting": by_setting,
            "hexapod_full_other_gradient": {
                "gradient": other_gradient.name(),
                "all": pooled_other.json(PAPER_STEP_US),
                "by_setting": by_setting_other,
            },
            "analytic_over_quotient": {"median": ratio_median, "p99": ratio_p99},
            "hexapod_reference_nonredundant":
                reference.as_mut().map(|r| r.json(PAPER_STEP_NONREDUNDANT_US)),
            "trajectory_s": {"hexapod": traj.duration_s(), "ur5": ur5_duration_s},
            "paper_us": {"redundant": PAPER_STEP_US, "nonredundant": PAPER_STEP_NONREDUNDANT_US},
        });
        println!("{v}");
        return Ok(());
    }
    println!(
        "per-step compute time (Instant around each step), hexapod: Sec. 6.2 milling, {:.1} s; \
         UR5: bezel-shaped path, {:.1} s; 1 ms samples; gradient (default) {}, {} beside it",
        traj.duration_s(),
        ur5_duration_s,
        default_gradient.name(),
        other_gradient.name()
    );
    println!(
        "{:<30} {:>7} {:>8} {:>8} {:>8} {:>9} {:>6} {:>10}",
        "controller", "samples", "med_us", "p99_us", "p99.9_us", "max_us", ">50us", "paper/med"
    );
    for r in &mut full {
        let label = format!("hexapod full {}", r.label);
        print_run(&label, r, PAPER_STEP_US);
    }
    print_run("hexapod full (all Table 3)", &mut pooled, PAPER_STEP_US);
    for r in &mut full_other {
        let label = format!("  {} {}", other_gradient.name(), r.label);
        print_run(&label, r, PAPER_STEP_US);
    }
    let label = format!("  {} (all Table 3)", other_gradient.name());
    print_run(&label, &mut pooled_other, PAPER_STEP_US);
    print_run("hexapod actuator set1", &mut actuator, PAPER_STEP_US);
    if let Some(r) = &mut reference {
        print_run("hexapod ref (vs 0.20 ms)", r, PAPER_STEP_NONREDUNDANT_US);
    }
    print_run("ur5", &mut ur5, PAPER_STEP_US);
    let verdict = |ok: bool| if ok { "met" } else { "missed" };
    println!(
        "hexapod full, analytic / quotient gradient (same run): median {ratio_median:.3}, \
         p99 {ratio_p99:.3} (issue 14 goal for the whole step: <= 0.5)"
    );
    println!(
        "goal hexapod full: median <= 10 us ({}), worst <= 50 us ({}); this VM loses up to ~20 ms \
         at times, so compare the worst case with cyclictest in the same run",
        verdict(full_stats.median_us <= 10.0),
        verdict(full_stats.max_us <= 50.0),
    );
    Ok(())
}

// ------------------------------------------------------------------------------------------
// bench deadline
// ------------------------------------------------------------------------------------------

/// Settings shared by both sides of `motiongen bench deadline`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DeadlineOptions {
    /// Measuring time of each side, s.
    pub seconds: f64,
    /// Loop period, µs (the daemon's 1 ms).
    pub period_us: u64,
    /// SCHED_FIFO priority (1..=99) of the measuring thread (cyclictest's `-p`).
    pub priority: i32,
    /// CPU the measuring thread is pinned to (cyclictest's `-a`).
    pub cpu: usize,
    /// Run `stress-ng --cpu 1` on another core during the measurement.
    pub load: bool,
    /// Run cyclictest and the daemon loop at the same time (both see the same VM stalls, but
    /// on the same CPU and priority they delay each other by up to one step); otherwise one
    /// after the other, cyclictest first.
    pub concurrent: bool,
    /// Latencies tracked by cyclictest's histogram, µs (larger ones count as overflows; its
    /// exact maximum is still reported).
    pub histogram_max_us: u64,
    /// What the daemon does while it is measured.
    pub workload: DaemonWorkload,
}

/// What the daemon under `bench deadline` does while it is measured.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DaemonWorkload {
    /// A client process streams the milling trajectory (`track`).
    Stream,
    /// The robot at rest, no client (the baseline of [`DaemonWorkload::Plan`]).
    Rest,
    /// The robot at rest while the job thread plans the paper's milling path (10 ms timing) as
    /// path jobs, submitted back to back for the whole measurement (`--plan`).
    Plan,
}

impl Default for DeadlineOptions {
    fn default() -> Self {
        Self {
            seconds: 60.0,
            period_us: 1000,
            priority: 80,
            cpu: 1,
            load: false,
            concurrent: false,
            histogram_max_us: 50_000,
            workload: DaemonWorkload::Stream,
        }
    }
}

/// Latency percentiles, µs.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LatencyStats {
    /// Number of values.
    pub samples: u64,
    /// Median, µs.
    pub p50_us: f64,
    /// 99th percentile, µs.
    pub p99_us: f64,
    /// Maximum, µs.
    pub max_us: f64,
}

/// What the daemon-loop side of the deadline benchmark returns (to be provided by the daemon:
/// its wake-up latency and compute histograms and overrun counters over the run).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DaemonLoopStats {
    /// Wake-up latency: actual wake-up time − absolute deadline it slept to.
    pub wakeup: LatencyStats,
    /// Compute time of one cycle (setpoint intake, step, publish).
    pub compute: LatencyStats,
    /// Overruns where the wake-up latency alone used the period's budget.
    pub overruns_wakeup: u64,
    /// Overruns caused by compute (wake-up in budget, cycle still late).
    pub overruns_compute: u64,
    /// Periods the loop did not execute (it woke after their end).
    pub skipped_periods: u64,
    /// Deadline misses: late periods (both overrun kinds) + skipped periods.
    pub deadline_misses: u64,
    /// The workload it ran.
    pub workload: Option<DaemonWorkload>,
    /// Plans finished during the measurement ([`DaemonWorkload::Plan`]; 0 otherwise).
    pub plans: u64,
    /// Their median and longest planning time (the daemon's `planning_time_s`), s.
    pub planning_p50_s: f64,
    /// See `planning_p50_s`.
    pub planning_max_s: f64,
}

/// The daemon-loop side: runs the real loop (with the milling trajectory streamed by a client
/// process) for `opts.seconds` at `opts.period_us`, `opts.priority` and `opts.cpu`, and returns
/// its statistics. `bench_deadline_with` calls it once, after (or, with `opts.concurrent`,
/// while) cyclictest runs, with `stress-ng` already running if `opts.load`.
pub type DaemonLoopFn<'a> = dyn Fn(&DeadlineOptions) -> Result<DaemonLoopStats, String> + 'a;

/// cyclictest's result, parsed from its `-h` histogram and summary.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CyclictestStats {
    /// Percentiles from the histogram (1 µs buckets); `max_us` is the summary's exact maximum.
    pub latency: LatencyStats,
    /// Mean, µs (summary).
    pub avg_us: f64,
    /// Minimum, µs (summary).
    pub min_us: f64,
    /// Samples above the histogram's range.
    pub overflows: u64,
    /// A percentile fell into the overflow: it is reported as the range's end (a lower bound).
    pub percentile_in_overflow: bool,
}

/// Parse `cyclictest -q -h N` output (one thread): the bucket lines `USEC COUNT` after
/// `# Histogram`, and the `# Total`, `# Min/Avg/Max Latencies`, `# Histogram Overflows` lines.
pub fn parse_cyclictest(text: &str) -> Result<CyclictestStats, String> {
    let mut buckets: Vec<(u64, u64)> = Vec::new();
    let mut in_hist = false;
    let (mut total, mut min, mut avg, mut max, mut overflows) = (None, None, None, None, 0u64);
    let field = |line: &str| -> Option<f64> {
        line.split(':')
            .nth(1)?
            .split_whitespace()
            .next()?
            .parse()
            .ok()
    };
    for line in text.lines() {
        let l = line.trim();
        if l == "# Histogram" {
            in_hist = true;
        } else if let Some(rest) = l.strip_prefix("# ") {
            if rest.starts_with("Total:") {
                total = field(l);
            } else if rest.starts_with("Min Latencies:") {
                min = field(l);
            } else if rest.starts_with("Avg Latencies:") {
                avg = field(l);
            } else if rest.starts_with("Max Latencies:") {
                max = field(l);
            } else if rest.starts_with("Histogram Overflows:") {
                overflows = field(l).unwrap_or(0.0) as u64;
            }
        } else if in_hist {
            let mut it = l.split_whitespace();
            if let (Some(a), Some(b)) = (it.next(), it.next()) {
                if let (Ok(us), Ok(n)) = (a.parse::<u64>(), b.parse::<u64>()) {
                    buckets.push((us, n));
                }
            }
        }
    }
    let max = max.ok_or("cyclictest output has no '# Max Latencies' line")?;
    if buckets.is_empty() {
        return Err("cyclictest output has no histogram".into());
    }
    let in_range: u64 = buckets.iter().map(|b| b.1).sum();
    let count = total.map(|t| t as u64).unwrap_or(in_range + overflows);
    let hist_end = buckets.last().map(|b| b.0 + 1).unwrap_or(0);
    let mut in_overflow = false;
    let mut pct = |q: f64| {
        let k = ((q * count as f64).ceil() as u64).clamp(1, count.max(1));
        let mut acc = 0;
        for &(us, n) in &buckets {
            acc += n;
            if acc >= k {
                return us as f64;
            }
        }
        in_overflow = true;
        hist_end as f64
    };
    let (p50, p99) = (pct(0.5), pct(0.99));
    Ok(CyclictestStats {
        latency: LatencyStats {
            samples: count,
            p50_us: p50,
            p99_us: p99,
            max_us: max,
        },
        avg_us: avg.unwrap_or(f64::NAN),
        min_us: min.unwrap_or(f64::NAN),
        overflows,
        percentile_in_overflow: in_overflow,
    })
}

fn have(tool: &str) -> bool {
    Command::new(tool)
        .arg("--help")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok()
}

/// Start cyclictest (one thread, absolute timer, mlockall) with the options' period, priority,
/// CPU and duration.
fn spawn_cyclictest(o: &DeadlineOptions) -> Result<Child, String> {
    if !have("cyclictest") {
        return Err(
            "cyclictest not found: install Debian's rt-tests (apt-get install rt-tests)".into(),
        );
    }
    let secs = o.seconds.ceil().max(1.0) as u64;
    Command::new("cyclictest")
        .args(["-m", "-q", "-t1"])
        .arg(format!("-a{}", o.cpu))
        .arg(format!("-p{}", o.priority))
        .arg(format!("-i{}", o.period_us))
        .arg(format!("-D{secs}"))
        .arg(format!("-h{}", o.histogram_max_us))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| format!("cannot start cyclictest: {e}"))
}

fn finish_cyclictest(child: Child) -> Result<CyclictestStats, String> {
    let out = child
        .wait_with_output()
        .map_err(|e| format!("cyclictest: {e}"))?;
    if !out.status.success() {
        return Err(format!(
            "cyclictest failed ({}): {} (SCHED_FIFO needs root or CAP_SYS_NICE)",
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        ));
    }
    parse_cyclictest(&String::from_utf8_lossy(&out.stdout))
}

/// `stress-ng --cpu 1` pinned to a CPU other than the measured one; stopped by [`Drop`].
struct Load {
    child: Child,
    cpu: usize,
}

impl Load {
    fn start(o: &DeadlineOptions) -> Result<Self, String> {
        if !have("stress-ng") {
            return Err("stress-ng not found: apt-get install stress-ng".into());
        }
        let ncpu = std::thread::available_parallelism().map_or(2, |n| n.get());
        let cpu = (o.cpu + 1) % ncpu.max(2);
        // The timeout is a backstop: the load is stopped explicitly when the measurement ends.
        let timeout = (2.0 * o.seconds).ceil() as u64 + 30;
        let child = Command::new("stress-ng")
            .args(["--cpu", "1", "--quiet"])
            .arg("--taskset")
            .arg(cpu.to_string())
            .arg("--timeout")
            .arg(format!("{timeout}s"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .map_err(|e| format!("cannot start stress-ng: {e}"))?;
        // Let the worker start before measuring.
        std::thread::sleep(Duration::from_millis(500));
        Ok(Self { child, cpu })
    }
}

impl Drop for Load {
    fn drop(&mut self) {
        // SIGTERM (not SIGKILL): stress-ng then stops its own worker processes.
        let _ = Command::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .status();
        let _ = self.child.wait();
    }
}

fn latency_json(l: &LatencyStats) -> Value {
    json!({"samples": l.samples, "p50_us": l.p50_us, "p99_us": l.p99_us, "max_us": l.max_us})
}

/// `motiongen bench deadline [--seconds N] [--load] [--json]` with the default period (1 ms),
/// priority (80) and CPU (1), cyclictest side only. The daemon-loop side is plugged in with
/// [`bench_deadline_with`].
pub fn bench_deadline(seconds: f64, load: bool, json_out: bool) -> Result<(), String> {
    let opts = DeadlineOptions {
        seconds,
        load,
        ..Default::default()
    };
    bench_deadline_with(&opts, json_out, None)
}

/// The deadline benchmark: cyclictest with `opts`, and, if `daemon_loop` is given, the daemon's
/// loop with the same options (see [`DaemonLoopFn`]); both under `stress-ng` if `opts.load`.
pub fn bench_deadline_with(
    opts: &DeadlineOptions,
    json_out: bool,
    daemon_loop: Option<&DaemonLoopFn<'_>>,
) -> Result<(), String> {
    if !(opts.seconds.is_finite() && opts.seconds > 0.0) {
        return Err("--seconds must be positive".into());
    }
    if !(1..=99).contains(&opts.priority) {
        return Err("priority must be in 1..=99".into());
    }
    let load = if opts.load {
        Some(Load::start(opts)?)
    } else {
        None
    };
    // `--plan`: the daemon at rest without and with plans, one after the other.
    let run_daemon = |f: &DaemonLoopFn<'_>| -> Result<Vec<DaemonLoopStats>, String> {
        let sides: &[DaemonWorkload] = match opts.workload {
            DaemonWorkload::Plan => &[DaemonWorkload::Rest, DaemonWorkload::Plan],
            w => &[w][..],
        };
        sides
            .iter()
            .map(|&workload| {
                f(&DeadlineOptions { workload, ..*opts }).map(|d| DaemonLoopStats {
                    workload: Some(workload),
                    ..d
                })
            })
            .collect()
    };
    let (ct, daemons) = if opts.concurrent {
        let child = spawn_cyclictest(opts)?;
        let d = daemon_loop.map(run_daemon);
        (finish_cyclictest(child)?, d.transpose()?)
    } else {
        let ct = finish_cyclictest(spawn_cyclictest(opts)?)?;
        (ct, daemon_loop.map(run_daemon).transpose()?)
    };
    let daemons = daemons.unwrap_or_default();
    let daemon = daemons.first().copied();
    let load_cpu = load.as_ref().map(|l| l.cpu);
    drop(load);

    if json_out {
        let v = json!({
            "options": {
                "seconds": opts.seconds, "period_us": opts.period_us, "priority": opts.priority,
                "cpu": opts.cpu, "load": opts.load, "load_cpu": load_cpu,
                "concurrent": opts.concurrent,
            },
            "cyclictest": {
                "samples": ct.latency.samples, "p50_us": ct.latency.p50_us,
                "p99_us": ct.latency.p99_us, "max_us": ct.latency.max_us, "avg_us": ct.avg_us,
                "min_us": ct.min_us, "overflows": ct.overflows,
                "percentile_in_overflow": ct.percentile_in_overflow,
            },
            "daemon": daemon.map(|d| daemon_json(&d)),
            "daemon_planning": daemons.get(1).map(daemon_json),
            "difference_us": daemon.map(|d| json!({
                "p50": d.wakeup.p50_us - ct.latency.p50_us,
                "p99": d.wakeup.p99_us - ct.latency.p99_us,
                "max": d.wakeup.max_us - ct.latency.max_us,
            })),
        });
        println!("{v}");
        return Ok(());
    }
    println!(
        "wake-up latency, period {} us, SCHED_FIFO {}, CPU {}, {} s each{}{}",
        opts.period_us,
        opts.priority,
        opts.cpu,
        opts.seconds,
        if opts.concurrent {
            ", concurrent"
        } else {
            ", one after the other"
        },
        match load_cpu {
            Some(c) => format!(", stress-ng --cpu 1 on CPU {c}"),
            None => String::new(),
        }
    );
    println!(
        "{:<26} {:>9} {:>9} {:>9} {:>10}",
        "", "samples", "p50_us", "p99_us", "max_us"
    );
    let line = |name: &str, l: &LatencyStats| {
        println!(
            "{name:<26} {:>9} {:>9.1} {:>9.1} {:>10.1}",
            l.samples, l.p50_us, l.p99_us, l.max_us
        )
    };
    line("cyclictest wake-up", &ct.latency);
    if ct.percentile_in_overflow {
        println!(
            "  (a percentile is above the histogram's {} us: shown as that bound)",
            opts.histogram_max_us
        );
    }
    if daemons.is_empty() {
        println!("daemon loop: not measured (no daemon-loop runner given)");
    }
    for d in &daemons {
        let what = match d.workload {
            Some(DaemonWorkload::Rest) => " (at rest)",
            Some(DaemonWorkload::Plan) => " (planning)",
            _ => "",
        };
        line(&format!("daemon wake-up{what}"), &d.wakeup);
        line(&format!("daemon compute{what}"), &d.compute);
    }
    for d in &daemons {
        let what = match d.workload {
            Some(DaemonWorkload::Rest) => "at rest",
            Some(DaemonWorkload::Plan) => "planning",
            _ => "daemon",
        };
        println!(
            "difference {what} - cyclictest: p50 {:+.1} us, p99 {:+.1} us, max {:+.1} us",
            d.wakeup.p50_us - ct.latency.p50_us,
            d.wakeup.p99_us - ct.latency.p99_us,
            d.wakeup.max_us - ct.latency.max_us
        );
        println!(
            "deadline misses ({what}): {} = late periods {} (wake-up latency) + {} (compute) + skipped periods {}",
            d.deadline_misses, d.overruns_wakeup, d.overruns_compute, d.skipped_periods
        );
        if d.workload == Some(DaemonWorkload::Plan) {
            println!(
                "plans finished while measured: {} (planning time median {:.2} s, max {:.2} s)",
                d.plans, d.planning_p50_s, d.planning_max_s
            );
        }
    }
    Ok(())
}

fn daemon_json(d: &DaemonLoopStats) -> Value {
    json!({
        "workload": d.workload.map(|w| format!("{w:?}").to_lowercase()),
        "wakeup": latency_json(&d.wakeup),
        "compute": latency_json(&d.compute),
        "deadline_misses": d.deadline_misses,
        "overruns_wakeup": d.overruns_wakeup,
        "overruns_compute": d.overruns_compute,
        "skipped_periods": d.skipped_periods,
        "plans": d.plans,
        "planning_p50_s": d.planning_p50_s,
        "planning_max_s": d.planning_max_s,
    })
}

// Also compiled (inert) into the harness-less bench targets that include this file.
#[cfg(test)]
#[allow(unused_imports, dead_code)]
mod tests {
    use super::*;

    const SAMPLE: &str = "# /dev/cpu_dma_latency set to 0us\n# Histogram\n000000 000000\n\
        000001 000000\n000002 000005\n000003 000090\n000004 000004\n000005 000000\n\
        # Total: 000000100\n# Min Latencies: 00002\n# Avg Latencies: 00003\n\
        # Max Latencies: 00009\n# Histogram Overflows: 00001\n\
        # Histogram Overflow at cycle number:\n# Thread 0: 00042\n";

    #[test]
    fn cyclictest_histogram_is_parsed_into_percentiles() {
        let s = parse_cyclictest(SAMPLE).expect("parse");
        assert_eq!(s.latency.samples, 100);
        assert_eq!(s.latency.p50_us, 3.0);
        // 99 values are ≤ 4 µs, the 100th is the overflow.
        assert_eq!(s.latency.p99_us, 4.0);
        assert_eq!(s.latency.max_us, 9.0);
        assert_eq!(s.overflows, 1);
        assert!(!s.percentile_in_overflow);
        assert_eq!(s.min_us, 2.0);
    }

    #[test]
    fn output_without_summary_is_refused() {
        assert!(parse_cyclictest("# Histogram\n000001 000003\n").is_err());
        assert!(parse_cyclictest("").is_err());
    }

    #[test]
    fn nearest_rank_percentiles() {
        let mut v: Vec<u64> = (1..=1000).map(|i| i * 1000).collect();
        let s = StepStats::from_ns(&mut v);
        assert_eq!(s.median_us, 500.0);
        assert_eq!(s.p99_us, 990.0);
        assert_eq!(s.p999_us, 999.0);
        assert_eq!(s.max_us, 1000.0);
        assert_eq!(s.over_50us, 950);
    }
}
