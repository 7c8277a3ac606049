//! `motiongen demo --robot ur5`: a 6R arm through the real daemon. The UR5 of
//! `config/robots/ur5_spindle.toml` (loaded from `ur5.urdf`, a tilted spindle as the tool)
//! streams the bezel-shaped path of `bench step` (two laps of a 250 mm × 200 mm rectangle with
//! the tool tilted along each edge, ≈ 66 s); every received command is checked as the hexapod
//! demo checks them (finite, limits, task manifold, consecutive steps within q̈_max), and the
//! run is set beside the offline simulation of the same stream by the same motion layer, with
//! and without the nullspace motion — where the redundancy helps the arm. Cold path only: I/O,
//! files, a child process.

use crate::app_config::{self, AppConfig, DaemonModel};
use crate::cli_bench::UR5_LAPS;
use crate::cli_daemon::{set_key, spawn_daemon, stream_demo, CheckedRobot};
use crate::cli_offline::CliResult;
use motiongen_control::scenario::TaskTrajectory;
use motiongen_daemon::{CycleController, CycleInfo};
use motiongen_ipc::messages::{JointCommand, SetpointMode, TaskSetpoint};
use motiongen_kinematics::criteria::cond6;
use motiongen_kinematics::serial::SerialModel;
use motiongen_motion::{ArmMotion, MotionParams};
use nalgebra::Vector6;
use std::path::{Path, PathBuf};
use std::time::Duration;

const DEG: f64 = std::f64::consts::PI / 180.0;

/// The arm's daemon configuration, embedded (`config/motiongen_ur5.toml`).
pub const UR5_CONFIG: &str = include_str!("../config/motiongen_ur5.toml");
/// The arm's robot file, embedded (`config/robots/ur5_spindle.toml`).
pub const UR5_ROBOT: &str = include_str!("../config/robots/ur5_spindle.toml");
/// The URDF it loads, embedded (`config/robots/ur5.urdf`).
pub const UR5_URDF: &str = include_str!("../config/robots/ur5.urdf");

/// The arm's config in a fresh folder (robot file and URDF beside it) for `prefix`, RT requests
/// off unless `keep_rt`; `extra` (table, key, value) on top. Returns (folder, config path).
pub fn write_arm_config(
    dir: &Path,
    prefix: &str,
    keep_rt: bool,
    extra: &[(&str, &str, &str)],
) -> Result<PathBuf, String> {
    std::fs::create_dir_all(dir.join("robots")).map_err(|e| e.to_string())?;
    std::fs::write(dir.join("robots/ur5_spindle.toml"), UR5_ROBOT).map_err(|e| e.to_string())?;
    std::fs::write(dir.join("robots/ur5.urdf"), UR5_URDF).map_err(|e| e.to_string())?;
    let mut text = UR5_CONFIG.to_string();
    text = set_key(&text, "service", "prefix", &format!("\"{prefix}\""));
    if !keep_rt {
        for k in ["loop_priority", "publisher_priority"] {
            text = set_key(&text, "rt", k, "0");
        }
        text = set_key(&text, "rt", "mlockall", "false");
        text = set_key(&text, "rt", "loop_cpus", "[]");
    }
    for (t, k, v) in extra {
        text = set_key(&text, t, k, v);
    }
    let p = dir.join("motiongen.toml");
    std::fs::write(&p, text).map_err(|e| e.to_string())?;
    Ok(p)
}

/// Acceleration time of the streamed UR5 path, s: its 50 mm/s and 10 °/s are reached at
/// 0.5 m/s² and 100 °/s², inside `config/motiongen_ur5.toml`'s task limits (1 m/s², 200 °/s²;
/// the daemon refuses a stream beyond them). `bench step` times the controller alone on a
/// 10 ms version of the path (5 m/s²).
pub const UR5_STREAM_T_ACC_S: f64 = 0.1;
/// Jerk time of the streamed UR5 path, s.
pub const UR5_STREAM_T_JERK_S: f64 = 0.05;

/// The UR5 path of `laps` laps as a streamed task trajectory (`motiongen demo --robot ur5`, the
/// arm's e2e test): the corners of [`crate::cli_bench::ur5_trajectory`] at its speeds with
/// [`UR5_STREAM_T_ACC_S`] and [`UR5_STREAM_T_JERK_S`]; φz (not part of the task) held at the
/// start's.
pub fn ur5_task_trajectory(model: &SerialModel, laps: usize) -> Result<TaskTrajectory, String> {
    use motiongen_control::trajectory::{MultipointSCurve, SCurveParams};
    let phi_z0 = model.fk_x(&Vector6::from_row_slice(&crate::cli_bench::UR5_Q0_RAD))[5];
    let pts: Vec<Vector6<f64>> = crate::cli_bench::ur5_waypoints(model, laps)
        .iter()
        .map(|y| Vector6::new(y[0], y[1], y[2], y[3], y[4], phi_z0))
        .collect();
    let v = crate::cli_bench::ur5_scurve_params::<6>()?
        .limits()
        .v_max()
        .to_owned();
    let params = SCurveParams::new(v, UR5_STREAM_T_ACC_S, UR5_STREAM_T_JERK_S, 1e-3)
        .and_then(|p| p.with_dwell_s(1e-3))
        .map_err(|e| format!("UR5 trajectory parameters: {e:?}"))?;
    let traj =
        MultipointSCurve::new(&pts, &params).map_err(|e| format!("UR5 trajectory: {e:?}"))?;
    Ok(TaskTrajectory::Multipoint(Box::new(traj)))
}

/// An arm config's model and start joints.
pub fn arm_of(cfg: &AppConfig) -> Result<(SerialModel, Vector6<f64>), String> {
    match cfg.model {
        DaemonModel::Arm { model, q0_rad } => Ok((model, q0_rad)),
        DaemonModel::Hexapod(_) => Err(format!("{}: not an arm config", cfg.path.display())),
    }
}

/// What the offline simulation of a stream gives (one entry per 10 ms).
#[derive(Debug, Default, Clone)]
pub struct ArmRun {
    /// Time, s.
    pub t_s: Vec<f64>,
    /// φz, deg.
    pub phi_z_deg: Vec<f64>,
    /// cond(J_x) of the command.
    pub cond: Vec<f64>,
    /// Largest cond(J_x) over every command.
    pub cond_max: f64,
    /// Mean cond(J_x) over every command.
    pub cond_mean: f64,
    /// The last command.
    pub last: Option<JointCommand>,
    /// The first command that played the stream's last sample (`played_sequence`).
    pub at_end: Option<JointCommand>,
    /// Commands whose status was not ok (0), stopping (20) or holding (21).
    pub non_ok: u64,
    /// Time and status of the first such command (the path not followed from there).
    pub first_not_ok: Option<(f64, u32)>,
    /// Largest cond(J_x) before that command (over every command if none).
    pub cond_max_followed: f64,
}

/// The stream of `traj` (one `track` setpoint per period from its start, which must be the
/// arm's start pose) through the arm's motion layer in this process, as the daemon's loop calls
/// it: first `approach_cycles` periods of a `target` setpoint at the path's start (what a
/// client's approach gives the daemon; the nullspace motion runs meanwhile), then the stream,
/// then `stream_delay` + 10 periods without a setpoint (a delayed stream plays out). The
/// nullspace motion on or off. Returned times count from the stream's first sample.
pub fn simulate_arm_stream(
    model: &SerialModel,
    q0: &Vector6<f64>,
    params: &MotionParams,
    traj: &TaskTrajectory,
    redundancy: bool,
    approach_cycles: u64,
) -> Result<ArmRun, String> {
    let mut p = *params;
    p.controller.redundancy_enabled = redundancy;
    let mut ctl = ArmMotion::new_seeded(model, &p, q0)?;
    let dt = p.controller.dt_s;
    let period_ns = (dt * 1e9).round() as u64;
    let n = (traj.duration_s() / dt).round() as u64 + 1;
    let total = n + u64::from(p.stream_delay_samples) + 10;
    let mut cmd = JointCommand::EMPTY;
    let (start, _) = traj.sample(0.0);
    for k in 0..approach_cycles {
        let sp = TaskSetpoint::new(
            k + 1,
            0,
            SetpointMode::Target,
            start.y.into(),
            [0.0; 5],
            [0.0; 5],
        );
        let info = CycleInfo {
            cycle: k,
            release_ns: k * period_ns,
            period_ns,
        };
        ctl.step(Some(&sp), &info, &mut cmd);
    }
    let mut run = ArmRun::default();
    let mut sum = 0.0;
    for k in 0..total {
        let t = k as f64 * dt;
        let msg = (k < n).then(|| {
            let (sp, _) = traj.sample(t);
            TaskSetpoint::new(
                approach_cycles + k + 1,
                0,
                SetpointMode::Track,
                sp.y.into(),
                sp.yd.into(),
                sp.ydd.into(),
            )
        });
        let c = approach_cycles + k;
        let info = CycleInfo {
            cycle: c,
            release_ns: c * period_ns,
            period_ns,
        };
        let code = ctl.step(msg.as_ref(), &info, &mut cmd);
        if cmd.played_sequence == approach_cycles + n && run.at_end.is_none() {
            run.at_end = Some(cmd);
        }
        if !matches!(code, 0 | 20 | 21) {
            run.non_ok += 1;
            run.first_not_ok.get_or_insert((t, code));
        }
        let q = Vector6::from_column_slice(&cmd.q[..6]);
        let c = model
            .jacobian_x(&q)
            .map(|j| cond6(&j))
            .unwrap_or(f64::INFINITY);
        run.cond_max = run.cond_max.max(c);
        if run.first_not_ok.is_none() {
            run.cond_max_followed = run.cond_max_followed.max(c);
        }
        sum += c;
        if k % 10 == 0 {
            run.t_s.push(t);
            run.phi_z_deg.push(cmd.x[5] / DEG);
            run.cond.push(c);
        }
    }
    run.cond_mean = sum / total as f64;
    run.last = Some(cmd);
    Ok(run)
}

/// `motiongen demo --robot ur5` (see the module docs).
pub fn demo_arm(out_dir: &Path, keep_rt: bool) -> CliResult {
    let dir = std::env::temp_dir().join(format!("motiongen-demo-ur5-{}", std::process::id()));
    let prefix = format!("motiongen/demo-ur5-{}", std::process::id());
    let cfg_path = write_arm_config(
        &dir,
        &prefix,
        keep_rt,
        &[
            ("telemetry", "status_rate_hz", "50.0"),
            ("logging", "level", "\"warn\""),
        ],
    )?;
    let cfg = app_config::load(&cfg_path)?;
    let (model, q0) = arm_of(&cfg)?;
    let traj = ur5_task_trajectory(&model, UR5_LAPS)?;
    let c = &cfg.motion.controller;
    println!(
        "motiongen demo --robot ur5: {} (URDF, tilted spindle), bezel path of `bench step` ({:.1} s, {} laps), K_p {}, K_d {}, K_v {}, service '{}'",
        cfg.robot.name,
        traj.duration_s(),
        UR5_LAPS,
        c.k_p,
        c.k_d,
        c.k_v,
        prefix
    );
    let drive = crate::cli_daemon::DemoDrive::start(&cfg_path, keep_rt)?;
    let child = spawn_daemon(&cfg_path)?;
    let (r, exit) = stream_demo(
        child,
        &prefix,
        &dir,
        CheckedRobot::Arm(&model),
        &traj,
        c.dt_s,
        &|client, pid| {
            let info = client
                .robot_info(Duration::from_secs(10))
                .map_err(|e| format!("robot info: {e}"))?;
            println!(
                "daemon running (pid {pid}), robot info: kind {} (6R arm), {} joints, {} actuated; streaming at 1 kHz ...",
                info.kind, info.n_joints, info.n_actuated
            );
            Ok(())
        },
        &mut |t, cmd, _| {
            eprint!(
                "\r  t {t:6.2} s  phi_z {:8.2} deg  cond {:7.2}  status {}   ",
                cmd.x[5] / DEG,
                cmd.h,
                cmd.status
            )
        },
    )?;
    drive.finish()?;
    let on = simulate_arm_stream(&model, &q0, &cfg.motion, &traj, true, 0)?;
    let off = simulate_arm_stream(&model, &q0, &cfg.motion, &traj, false, 0)?;
    let followed = |a: &ArmRun| match a.first_not_ok {
        None => "follows every sample".to_string(),
        Some((t, code)) => format!(
            "leaves the path at t = {t:.2} s (status {code}; {} commands not ok)",
            a.non_ok
        ),
    };
    println!(
        "offline, same stream, same motion layer: with the nullspace motion cond(J_x) max {:.2} / mean {:.2}, {}; with phi_z held max {:.2} (while on the path), {}",
        on.cond_max,
        on.cond_mean,
        followed(&on),
        off.cond_max_followed,
        followed(&off),
    );
    println!(
        "daemon: max cond {:.2}, final phi_z {:.2} deg (offline {:.2} deg)",
        r.max_cond_tracking,
        r.final_phi_z_deg,
        on.last.map_or(f64::NAN, |c| c.x[5] / DEG)
    );
    std::fs::create_dir_all(out_dir).map_err(|e| e.to_string())?;
    let png: PathBuf = out_dir.join("demo_ur5.png");
    crate::plot::plot_time_series(
        &png,
        "motiongen demo --robot ur5: UR5 with a tilted spindle, bezel path",
        &[
            crate::plot::RunSeries {
                name: "daemon (nullspace motion)".into(),
                t_s: r.t_s.clone(),
                phi_z_deg: r.phi_z_deg.clone(),
                cond: r.cond.clone(),
            },
            crate::plot::RunSeries {
                name: "offline, phi_z held".into(),
                t_s: off.t_s.clone(),
                phi_z_deg: off.phi_z_deg.clone(),
                cond: off.cond.clone(),
            },
        ],
    )?;
    println!("plot: {}", png.display());
    let bad = r.invalid_commands + r.limit_violations + r.sequence_errors + r.step_violations;
    if bad > 0 || r.max_residual > 1e-9 || !exit.success() || r.ended_cleanly != Some(true) {
        return Err("demo finished with errors (see above)".into());
    }
    Ok(())
}
