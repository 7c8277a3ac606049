//! Daemon-side subcommands: `run` (the service), `status`, `stream` (a client that streams a
//! scenario's task trajectory at 1 kHz and checks every answer) and `demo` (daemon + client on
//! the embedded Sec. 6.2 hexapod). Process, file and terminal I/O live here, never in the loop.

use crate::app_config::{self, AppConfig, DaemonModel, DEFAULT_CONFIG, DEFAULT_ROBOT};
use crate::cli_bench;
use crate::cli_offline::{load_scenario, CliResult};
use crate::joint_state::ActuatorRange;
use motiongen_client::Client;
use motiongen_control::scenario::{parse_scenario, TaskTrajectory};
use motiongen_daemon::clock::{monotonic_ns, sleep_until_ns};
use motiongen_ipc::messages::{
    DaemonState, DaemonStatus, JointCommand, SetpointMode, TaskSetpoint,
};
use motiongen_kinematics::config::parse_robot;
use motiongen_kinematics::hexapod::HexapodModel;
use motiongen_motion::{ArmMotion, MotionController};
use nalgebra::Vector5;
use serde_json::json;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

const DEG: f64 = std::f64::consts::PI / 180.0;

/// The scenario the demo streams (embedded).
pub const DEMO_SCENARIO: &str = include_str!("../config/scenarios/milling_bezel_30ms.toml");
/// The paper's milling path with its own 10 ms acceleration and jerk times (`demo`'s path job).
pub const PAPER_SCENARIO: &str = include_str!("../config/scenarios/milling_bezel.toml");

pub fn check_config(p: &Path) -> CliResult {
    let cfg = app_config::load(p)?;
    println!(
        "{}: ok — robot '{}', service prefix '{}', period {} us, start pose x = ({:.1}, {:.1}, {:.1}) mm, ({:.2}, {:.2}, {:.2}) deg",
        p.display(),
        cfg.robot.name,
        cfg.daemon.service_prefix,
        cfg.daemon.loop_.period_ns / 1000,
        cfg.motion.initial_x[0] * 1e3,
        cfg.motion.initial_x[1] * 1e3,
        cfg.motion.initial_x[2] * 1e3,
        cfg.motion.initial_x[3] / DEG,
        cfg.motion.initial_x[4] / DEG,
        cfg.motion.initial_x[5] / DEG
    );
    Ok(())
}

fn init_logging(level: &str) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(level));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_target(false)
        .try_init();
}

/// The actuators' position limits a joint-state sample is checked against: the hexapod's
/// strokes (m), an arm's joints (rad).
pub fn actuator_range(cfg: &AppConfig) -> ActuatorRange {
    match &cfg.model {
        DaemonModel::Hexapod(m) => ActuatorRange {
            min: [m.limits.stroke_min_m; 6],
            max: [m.limits.stroke_max_m; 6],
            unit: "m",
            what: "stroke",
        },
        DaemonModel::Arm { model, .. } => ActuatorRange {
            min: model.limits.q_min_rad,
            max: model.limits.q_max_rad,
            unit: "rad",
            what: "joint",
        },
    }
}

/// Build the motion controller of a hexapod config (cold path), at rest at the measured
/// actuator positions `measured` (m; forward kinematics with `pose_mm_deg`/`phi_z_deg` as the
/// first guess) or, without them, as `[initial] source = "static"` says: `measured_theta_mm`
/// (the same forward kinematics) or `pose_mm_deg`/`phi_z_deg`. A config whose source is the
/// joint-state service needs `measured` (`motiongen run` reads it).
pub fn build_controller_at(
    cfg: &AppConfig,
    measured: Option<&nalgebra::Vector6<f64>>,
) -> Result<MotionController, String> {
    let model = cfg.hexapod()?;
    let mut c = MotionController::new(model, &cfg.motion)?;
    match (measured, &cfg.joint_state) {
        (Some(theta), _) => c.start_from_theta(model, theta)?,
        (None, Some(src)) => return Err(needs_robot(cfg, src)),
        (None, None) => {
            if let Some(theta) = cfg.measured_theta_m {
                c.start_from_theta(model, &theta)?;
                tracing::info!("start pose from [initial] measured_theta_mm (forward kinematics)");
            }
        }
    }
    Ok(c)
}

/// [`build_controller_at`] of a `source = "static"` config.
pub fn build_controller(cfg: &AppConfig) -> Result<MotionController, String> {
    build_controller_at(cfg, None)
}

fn needs_robot(cfg: &AppConfig, src: &crate::app_config::JointStateSource) -> String {
    format!(
        "{}: [initial] source = \"joint_state\": the start is read from '{}' by `motiongen run`",
        cfg.path.display(),
        src.service
    )
}

/// Build the motion layer of an arm config (cold path): at rest at the measured joints
/// `measured` (rad, on the IK branch of `[initial] joints_deg`), or at `joints_deg` for
/// `source = "static"`.
pub fn build_arm_controller_at(
    cfg: &AppConfig,
    measured: Option<&nalgebra::Vector6<f64>>,
) -> Result<ArmMotion, String> {
    let DaemonModel::Arm { model, q0_rad } = &cfg.model else {
        return Err(format!("{}: not an arm config", cfg.path.display()));
    };
    let mut c = ArmMotion::new_seeded(model, &cfg.motion, q0_rad)?;
    match (measured, &cfg.joint_state) {
        (Some(q), _) => c.start_from_q(q)?,
        (None, Some(src)) => return Err(needs_robot(cfg, src)),
        (None, None) => {}
    }
    Ok(c)
}

/// [`build_arm_controller_at`] of a `source = "static"` config.
pub fn build_arm_controller(cfg: &AppConfig) -> Result<ArmMotion, String> {
    build_arm_controller_at(cfg, None)
}

/// The daemon's start-up step for `cfg` (inside [`motiongen_daemon::run_prepared`], the status
/// service up): from the joint-state service, read until the robot is at rest (status
/// `waiting-for-robot` meanwhile) and build the controller there; refused by name. A static
/// config builds at once.
fn prepared<C>(
    cfg: &AppConfig,
    wait: &motiongen_daemon::StartupWait<'_>,
    build: impl FnOnce(&AppConfig, Option<&nalgebra::Vector6<f64>>) -> Result<C, String>,
) -> Result<C, String> {
    let Some(src) = &cfg.joint_state else {
        if let Some(name) = &cfg.unused_joint_state_service {
            tracing::warn!(
                service = %name,
                "[initial] source = \"static\": the joint-state service is not read; the daemon starts at the configured pose (offline and simulated set-ups only)"
            );
        }
        return build(cfg, None);
    };
    let refuse = |why: String| {
        format!(
            "start-up from joint-state service '{}' failed: {why}; refusing to start",
            src.service
        )
    };
    if cfg.measured_theta_m.is_some() {
        tracing::warn!(
            service = %src.service,
            "[initial] measured_theta_mm ignored: joint_state_service takes precedence"
        );
    }
    let (theta, seq) =
        crate::joint_state::read_at_rest(src, &actuator_range(cfg), wait).map_err(refuse)?;
    let c = build(cfg, Some(&theta)).map_err(refuse)?;
    tracing::info!(
        service = %src.service,
        sample = seq,
        theta = ?theta.as_slice(),
        "start pose from the joint-state service (measured, at rest)"
    );
    Ok(c)
}

/// The path-job planner of a config's robot (hexapod or arm) and task limits.
pub fn job_planner(cfg: &AppConfig) -> Result<Box<dyn motiongen_daemon::JobPlanner>, String> {
    let (v, dt) = (cfg.motion.task_v_max, cfg.motion.controller.dt_s);
    let ms = cfg.job_max_planning_ms;
    Ok(match &cfg.model {
        DaemonModel::Hexapod(m) => Box::new(
            crate::job_planner::HexapodJobPlanner::new(m, v, dt).with_max_planning_time_ms(ms),
        ),
        DaemonModel::Arm { model, .. } => Box::new(
            crate::job_planner::ArmJobPlanner::new(model, v, dt).with_max_planning_time_ms(ms),
        ),
    })
}

/// `motiongen run --config FILE`.
pub fn run(config: &Path) -> CliResult {
    // Any panic on any thread ends the service at once, named on stderr (the journal).
    motiongen_daemon::supervise::install_panic_hook();
    let cfg = app_config::load(config)?;
    init_logging(&cfg.log_level);
    tracing::info!(
        config = %config.display(),
        robot = %cfg.robot.name,
        prefix = %cfg.daemon.service_prefix,
        "starting"
    );
    let planner = Some(job_planner(&cfg)?);
    let refused = |e: motiongen_daemon::PrepareError<String>| match e {
        motiongen_daemon::PrepareError::Prepare(why) => why,
        motiongen_daemon::PrepareError::Start(e) => format!("daemon: {e}"),
    };
    let st = match cfg.model {
        DaemonModel::Hexapod(_) => motiongen_daemon::run_prepared(&cfg.daemon, planner, |w| {
            prepared(&cfg, w, build_controller_at)
        })
        .map_err(refused)?,
        DaemonModel::Arm { .. } => motiongen_daemon::run_prepared(&cfg.daemon, planner, |w| {
            prepared(&cfg, w, build_arm_controller_at)
        })
        .map_err(refused)?,
    };
    print_status(&st, false);
    Ok(())
}

fn state_name(s: u32) -> &'static str {
    DaemonState::from_u32(s)
        .map(|d| d.name())
        .unwrap_or("unknown")
}

fn job_state_name(s: u32) -> &'static str {
    motiongen_ipc::JobState::from_u32(s)
        .map(|j| j.name())
        .unwrap_or("unknown")
}

fn status_json(s: &DaemonStatus) -> serde_json::Value {
    json!({
        "state": state_name(s.state), "controller_status": s.controller_status, "rt_flags": s.rt_flags,
        "cycles": s.cycles, "steps": s.steps, "commands_published": s.commands_published,
        "skipped_periods": s.skipped_periods, "command_drops": s.command_drops, "publish_errors": s.publish_errors,
        "deadline_misses": s.deadline_misses, "overruns_wakeup": s.overruns_wakeup, "overruns_compute": s.overruns_compute, "catch_up_cycles": s.catch_up_cycles,
        "setpoints_accepted": s.setpoints_accepted, "rejected_abi": s.rejected_abi, "rejected_sequence": s.rejected_sequence,
        "rejected_mode": s.rejected_mode, "rejected_publisher": s.rejected_publisher, "rejected_non_finite": s.rejected_non_finite,
        "setpoints_superseded": s.setpoints_superseded, "stale_events": s.stale_events, "log_drops": s.log_drops,
        "stream_id": s.stream_id, "stream_ends": s.stream_ends,
        "job": {"id": s.job_id, "state": job_state_name(s.job_state), "result": s.job_result,
                "s": s.job_s, "remaining_s": s.job_remaining_s, "feed": s.job_feed},
        "wakeup_ns": {"p50": s.wakeup_p50_ns, "p99": s.wakeup_p99_ns, "max": s.wakeup_max_ns},
        "compute_ns": {"p50": s.compute_p50_ns, "p99": s.compute_p99_ns, "max": s.compute_max_ns},
        "handoff_ns": {"p50": s.handoff_p50_ns, "p99": s.handoff_p99_ns, "max": s.handoff_max_ns},
    })
}

pub fn print_status(s: &DaemonStatus, json_out: bool) {
    if json_out {
        println!("{}", status_json(s));
        return;
    }
    println!(
        "state {}  cycles {}  published {}  skipped {}  drops {}  deadline-misses {} (late: wake-up/compute {}/{}, skipped {})  setpoints {} (rejected: abi {}, seq {}, mode {}, non-finite {}, other publisher {})  stale {}  streams {} (ended {})  controller status {}",
        state_name(s.state),
        s.cycles,
        s.commands_published,
        s.skipped_periods,
        s.command_drops,
        s.deadline_misses,
        s.overruns_wakeup,
        s.overruns_compute,
        s.skipped_periods,
        s.setpoints_accepted,
        s.rejected_abi,
        s.rejected_sequence,
        s.rejected_mode,
        s.rejected_non_finite,
        s.rejected_publisher,
        s.stale_events,
        s.stream_id,
        s.stream_ends,
        s.controller_status
    );
    println!(
        "  wake-up latency p50/p99/max {:.1}/{:.1}/{:.1} us   compute {:.1}/{:.1}/{:.1} us   hand-off {:.1}/{:.1}/{:.1} us",
        s.wakeup_p50_ns as f64 * 1e-3,
        s.wakeup_p99_ns as f64 * 1e-3,
        s.wakeup_max_ns as f64 * 1e-3,
        s.compute_p50_ns as f64 * 1e-3,
        s.compute_p99_ns as f64 * 1e-3,
        s.compute_max_ns as f64 * 1e-3,
        s.handoff_p50_ns as f64 * 1e-3,
        s.handoff_p99_ns as f64 * 1e-3,
        s.handoff_max_ns as f64 * 1e-3
    );
    if s.job_id != 0 {
        println!(
            "  job {} {}  result {}  s {:.3}  remaining {:.1} s  feed {:.2}",
            s.job_id,
            job_state_name(s.job_state),
            s.job_result,
            s.job_s,
            s.job_remaining_s,
            s.job_feed
        );
    }
}

fn prefix_of(config: Option<&Path>, prefix: Option<&str>) -> Result<String, String> {
    if let Some(p) = prefix {
        return Ok(p.to_string());
    }
    match config {
        Some(c) => Ok(app_config::load(c)?.daemon.service_prefix),
        None => {
            let d = app_config::parse(DEFAULT_CONFIG, Path::new("config/motiongen.toml"), &|_| {
                Ok(DEFAULT_ROBOT.to_string())
            })?;
            Ok(d.daemon.service_prefix)
        }
    }
}

pub fn connect(prefix: &str, wait: Duration) -> Result<Client, String> {
    connect_as(prefix, wait, true)
}

fn connect_as(prefix: &str, wait: Duration, publish: bool) -> Result<Client, String> {
    let t0 = Instant::now();
    loop {
        let c = if publish {
            Client::connect(prefix)
        } else {
            Client::connect_observer(prefix)
        };
        match c {
            Ok(c) => return Ok(c),
            Err(e) if t0.elapsed() >= wait => {
                return Err(format!("cannot connect to the daemon at '{prefix}': {e}"))
            }
            Err(_) => std::thread::sleep(Duration::from_millis(50)),
        }
    }
}

/// `motiongen status`.
pub fn status(
    config: Option<&Path>,
    prefix: Option<&str>,
    watch: bool,
    json_out: bool,
) -> CliResult {
    let prefix = prefix_of(config, prefix)?;
    let mut c = connect_as(&prefix, Duration::from_secs(2), false)?;
    let t0 = Instant::now();
    loop {
        let s = loop {
            if let Some(s) = c.latest_status() {
                break s;
            }
            if t0.elapsed() > Duration::from_secs(3) {
                return Err("no status record received within 3 s".into());
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        print_status(&s, json_out);
        if !watch {
            return Ok(());
        }
        std::thread::sleep(Duration::from_millis(500));
    }
}

/// `motiongen status --watch`: a live one-screen view from the status record, the newest
/// command and the robot info (an observer: it takes no setpoint publisher slot).
pub fn watch(config: Option<&Path>, prefix: Option<&str>, count: Option<u64>) -> CliResult {
    use std::io::IsTerminal;
    let prefix = prefix_of(config, prefix)?;
    let mut c = connect_as(&prefix, Duration::from_secs(2), false)?;
    let info = c.robot_info(Duration::from_secs(1)).ok();
    let tty = std::io::stdout().is_terminal();
    let (mut prev, mut last_cmd): (Option<(Instant, DaemonStatus)>, Option<JointCommand>) =
        (None, None);
    let mut screens = 0u64;
    let t0 = Instant::now();
    loop {
        std::thread::sleep(Duration::from_millis(if screens == 0 { 150 } else { 500 }));
        if let Some(cmd) = c.latest_command() {
            last_cmd = Some(cmd);
        }
        let Some(s) = c.latest_status() else {
            if t0.elapsed() > Duration::from_secs(3) {
                return Err("no status record received within 3 s".into());
            }
            continue;
        };
        let now = Instant::now();
        let screen = watch_screen(
            &prefix,
            &s,
            prev.as_ref(),
            last_cmd.as_ref(),
            info.as_ref(),
            now,
        );
        if tty {
            print!("\x1b[H\x1b[2J");
        }
        println!("{screen}");
        prev = Some((now, s));
        screens += 1;
        if count.is_some_and(|n| screens >= n) || s.state == DaemonState::Stopped as u32 {
            return Ok(());
        }
    }
}

/// One screen of `status --watch` (pure: the caller prints it).
fn watch_screen(
    prefix: &str,
    s: &DaemonStatus,
    prev: Option<&(Instant, DaemonStatus)>,
    cmd: Option<&JointCommand>,
    info: Option<&motiongen_ipc::RobotInfo>,
    now: Instant,
) -> String {
    use motiongen_ipc::RobotInfo;
    let us = |ns: u64| ns as f64 * 1e-3;
    let period_s = s.period_ns as f64 * 1e-9;
    let mut o = String::new();
    let robot = info
        .and_then(|i| RobotInfo::name_of(&i.robot_name).map(str::to_string))
        .unwrap_or_else(|| "?".into());
    let version = info
        .and_then(|i| RobotInfo::name_of(&i.daemon_version).map(str::to_string))
        .unwrap_or_default();
    o.push_str(&format!(
        "motiongen {version} at '{prefix}'  robot {robot}  state {}  up {:.1} s  controller status {} ({})\n",
        state_name(s.state),
        s.cycles as f64 * period_s,
        s.controller_status,
        motiongen_ipc::codes::describe(s.controller_status).map_or("unknown", |c| c.name)
    ));
    let (rate, misses_now) = match prev {
        Some((t, p)) => {
            let dt = now.duration_since(*t).as_secs_f64().max(1e-3);
            (
                (s.commands_published - p.commands_published) as f64 / dt,
                s.deadline_misses - p.deadline_misses,
            )
        }
        None => (f64::NAN, 0),
    };
    o.push_str(&format!(
        "loop     {:.0} commands/s  deadline misses {} (+{misses_now} since last screen; late wake-up {}, compute {}, skipped {})  catch-up {}  drops {}\n",
        rate, s.deadline_misses, s.overruns_wakeup, s.overruns_compute, s.skipped_periods,
        s.catch_up_cycles, s.command_drops
    ));
    o.push_str(&format!(
        "latency  wake-up p50/p99/max {:.0}/{:.0}/{:.0} us   compute {:.0}/{:.0}/{:.0} us   hand-off {:.0}/{:.0}/{:.0} us\n",
        us(s.wakeup_p50_ns), us(s.wakeup_p99_ns), us(s.wakeup_max_ns),
        us(s.compute_p50_ns), us(s.compute_p99_ns), us(s.compute_max_ns),
        us(s.handoff_p50_ns), us(s.handoff_p99_ns), us(s.handoff_max_ns)
    ));
    o.push_str(&format!(
        "stream   id {}  setpoints accepted {}  last {}  ended {}  stale {}  rejected abi/seq/mode/non-finite/publisher {}/{}/{}/{}/{}\n",
        s.stream_id, s.setpoints_accepted, s.last_setpoint_sequence, s.stream_ends, s.stale_events,
        s.rejected_abi, s.rejected_sequence, s.rejected_mode, s.rejected_non_finite, s.rejected_publisher
    ));
    match cmd {
        Some(c) => {
            let lag = if c.played_sequence > 0 {
                format!("{}", c.setpoint_sequence.saturating_sub(c.played_sequence))
            } else {
                "-".into()
            };
            o.push_str(&format!(
                "motion   x {:.2} {:.2} {:.2} mm  phi {:.2} {:.2} {:.2} deg  cond {:.1}  played {} (lag {lag} samples)  status {}\n",
                c.x[0] * 1e3, c.x[1] * 1e3, c.x[2] * 1e3,
                c.x[3].to_degrees(), c.x[4].to_degrees(), c.x[5].to_degrees(),
                c.h, c.played_sequence, c.status
            ));
            if let Some(i) = info {
                let n = (c.n_joints as usize).min(i.n_joints as usize);
                let (mut v, mut a, mut jv, mut ja) = (0.0f64, 0.0f64, 0, 0);
                let ball = |k: usize| i.joint_kind[k] == motiongen_ipc::JointKind::BALL;
                for k in 0..n {
                    let (fv, fa) = if ball(k) {
                        // A ball joint's |ω|, |α| (its three entries, from the first one).
                        let b = (k.saturating_sub(2)..=k)
                            .rev()
                            .find(|&j| j == 0 || !ball(j - 1))
                            .unwrap_or(k);
                        let b = if ball(b) { b } else { k };
                        let t = |v: &[f64; 36]| [v[b], v[b + 1], v[b + 2]];
                        (
                            motiongen_kinematics::ball::omega(t(&c.q), t(&c.qd)).norm()
                                / i.qd_max[k],
                            motiongen_kinematics::ball::alpha(t(&c.q), t(&c.qd), t(&c.qdd)).norm()
                                / i.qdd_max[k],
                        )
                    } else {
                        (c.qd[k].abs() / i.qd_max[k], c.qdd[k].abs() / i.qdd_max[k])
                    };
                    if fv > v {
                        (v, jv) = (fv, k);
                    }
                    if fa > a {
                        (a, ja) = (fa, k);
                    }
                }
                let name = |k: usize| {
                    RobotInfo::name_of(&i.joint_names[k])
                        .unwrap_or("?")
                        .to_string()
                };
                o.push_str(&format!(
                    "joints   max |qd|/qd_max {:.2} ({})  max |qdd|/qdd_max {:.2} ({})  active limits {:#x}\n",
                    v, name(jv), a, name(ja), c.active_limits
                ));
            }
        }
        None => o.push_str("motion   no command received yet\n"),
    }
    o
}

/// What the client saw while streaming.
#[derive(Default)]
pub struct StreamReport {
    pub setpoints_sent: u64,
    pub commands_received: u64,
    pub invalid_commands: u64,
    pub limit_violations: u64,
    pub max_residual: f64,
    pub sequence_errors: u64,
    /// Consecutive commands (sequence k, k+1) whose position or velocity step exceeds what
    /// q̈_max allows over one period (|Δq − q̇·dt| ≤ ½q̈_max·dt², |Δq̇| ≤ q̈_max·dt).
    pub step_violations: u64,
    pub answer_order_errors: u64,
    pub max_cond_tracking: f64,
    pub final_phi_z_deg: f64,
    pub final_cond: f64,
    pub nonzero_status: u64,
    /// The daemon's status after the stream: it ended by its end flag (`stream_ends` + 1) and
    /// did not go stale meanwhile (`stale_events` unchanged). `None`: no status record told.
    pub ended_cleanly: Option<bool>,
    pub t_s: Vec<f64>,
    pub phi_z_deg: Vec<f64>,
    pub cond: Vec<f64>,
}

/// The robot a streaming client checks the daemon's commands against.
#[derive(Clone, Copy)]
pub enum CheckedRobot<'a> {
    /// The 6-UPS hexapod (36 joints; the strokes are prismatic).
    Hexapod(&'a HexapodModel),
    /// A 6R arm (6 revolute joints).
    Arm(&'a motiongen_kinematics::serial::SerialModel),
}

/// The client's statement of the output invariant (DESIGN.md §6) on every received command:
/// finite, the robot's joint count, inside the q, q̇, q̈ limits, on the task manifold (|Ψ(q, y)|
/// reported), and consistent with the previous command where the two are consecutive. The
/// one checker of the demos, `motiongen stream` and `motiongen sim-drive`.
pub struct Checker<'a> {
    robot: CheckedRobot<'a>,
    n: usize,
    lim: motiongen_kinematics::hexapod::JointLimitArrays<36>,
    dt_s: f64,
    prev: Option<JointCommand>,
    last_seq: u64,
    last_answer: u64,
}

impl<'a> Checker<'a> {
    /// A checker for `robot`'s commands at the loop period `dt_s`.
    pub fn new(robot: CheckedRobot<'a>, dt_s: f64) -> Self {
        use motiongen_kinematics::pointing::PointingModel;
        let (n, lim) = match robot {
            CheckedRobot::Hexapod(m) => (36, m.joint_limits()),
            CheckedRobot::Arm(m) => {
                let l = m.limits_of();
                let mut lim = motiongen_kinematics::hexapod::JointLimitArrays {
                    q_min: [0.0; 36],
                    q_max: [0.0; 36],
                    qd_max: [0.0; 36],
                    qdd_max: [0.0; 36],
                };
                lim.q_min[..6].copy_from_slice(&l.q_min);
                lim.q_max[..6].copy_from_slice(&l.q_max);
                lim.qd_max[..6].copy_from_slice(&l.qd_max);
                lim.qdd_max[..6].copy_from_slice(&l.qdd_max);
                (6, lim)
            }
        };
        Self {
            robot,
            n,
            lim,
            dt_s,
            prev: None,
            last_seq: 0,
            last_answer: 0,
        }
    }

    fn prismatic(&self, i: usize) -> bool {
        matches!(self.robot, CheckedRobot::Hexapod(_)) && i % 6 == 2
    }

    /// Check `c` (after the previous one) and count what it breaks in `r`.
    pub fn check(&mut self, c: &JointCommand, r: &mut StreamReport) {
        r.commands_received += 1;
        if c.sequence <= self.last_seq {
            r.sequence_errors += 1;
        }
        self.last_seq = c.sequence;
        // The first command a new client sees may be the previous stream's (history): the
        // order of answered setpoints is checked from the second command on.
        if r.commands_received > 1 && c.setpoint_sequence < self.last_answer {
            r.answer_order_errors += 1;
        }
        self.last_answer = c.setpoint_sequence;
        if c.status != 0 && c.status != 21 && c.status != 20 {
            r.nonzero_status += 1;
            if std::env::var_os("MOTIONGEN_DEBUG").is_some() && r.nonzero_status < 5 {
                eprintln!(
                    "status {} at cycle {} daemon_state {}",
                    c.status, c.cycle, c.daemon_state
                );
            }
        }
        let n = self.n;
        let finite = c.q[..n]
            .iter()
            .chain(&c.qd[..n])
            .chain(&c.qdd[..n])
            .chain(&c.x)
            .all(|v| v.is_finite());
        if !finite || c.n_joints as usize != n {
            r.invalid_commands += 1;
            self.prev = None;
            return;
        }
        let l = &self.lim;
        // A ball joint's angles (a hexapod's spherical joints, docs/ABI.md "Ball joints"): its
        // |ω| and |α| are limited, and consecutive commands are compared on its rotation.
        use motiongen_kinematics::ball;
        use motiongen_kinematics::pointing::PointingModel;
        let (balls, (wl, al)) = match self.robot {
            CheckedRobot::Hexapod(m) => (
                PointingModel::<36>::ball_joints(m),
                PointingModel::<36>::ball_limits(m),
            ),
            CheckedRobot::Arm(_) => (&[][..], (f64::INFINITY, f64::INFINITY)),
        };
        let in_ball = |i: usize| balls.iter().any(|&b| (b..b + 3).contains(&i));
        let tri = |v: &[f64; 36], b: usize| [v[b], v[b + 1], v[b + 2]];
        let bad = (0..n).any(|i| {
            c.q[i] < l.q_min[i]
                || c.q[i] > l.q_max[i]
                || (!in_ball(i)
                    && (c.qd[i].abs() > l.qd_max[i] * (1.0 + 1e-9)
                        || c.qdd[i].abs() > l.qdd_max[i] * (1.0 + 1e-9)))
        }) || balls.iter().any(|&b| {
            ball::omega(tri(&c.q, b), tri(&c.qd, b)).norm() > wl * (1.0 + 1e-9)
                || ball::alpha(tri(&c.q, b), tri(&c.qd, b), tri(&c.qdd, b)).norm()
                    > al * (1.0 + 1e-9)
        });
        r.limit_violations += bad as u64;
        let y = Vector5::new(c.x[0], c.x[1], c.x[2], c.x[3], c.x[4]);
        let res = match self.robot {
            CheckedRobot::Hexapod(m) => m
                .psi(
                    &motiongen_kinematics::hexapod::Vector36::from_column_slice(&c.q),
                    &y,
                )
                .amax(),
            CheckedRobot::Arm(m) => m
                .psi(&nalgebra::Vector6::from_column_slice(&c.q[..6]), &y)
                .amax(),
        };
        r.max_residual = r
            .max_residual
            .max(if res.is_nan() { f64::INFINITY } else { res });
        if let Some(p) = self.prev.filter(|p| p.sequence + 1 == c.sequence) {
            let (dt, tol) = (self.dt_s, 1.0 + 1e-9);
            let step_bad = balls.iter().any(|&b| {
                let r = ball::step_ratios(
                    (tri(&p.q, b), tri(&p.qd, b)),
                    (tri(&c.q, b), tri(&c.qd, b)),
                    dt,
                    al,
                );
                r.position > tol || r.velocity > tol
            }) || (0..n).filter(|&i| !in_ball(i)).any(|i| {
                let mut d = c.q[i] - p.q[i];
                if !self.prismatic(i) {
                    d = d.sin().atan2(d.cos());
                }
                (d - p.qd[i] * dt).abs() > 0.5 * l.qdd_max[i] * dt * dt * tol
                    || (c.qd[i] - p.qd[i]).abs() > l.qdd_max[i] * dt * tol
            });
            r.step_violations += step_bad as u64;
        }
        self.prev = Some(*c);
    }
}

fn drain(
    client: &Client,
    chk: &mut Checker,
    r: &mut StreamReport,
    last: &mut Option<JointCommand>,
) {
    let _ = client.drain_commands(|c| {
        chk.check(c, r);
        *last = Some(*c);
    });
}

/// Stream `traj` to the daemon: first a `target` approach to its start, then every sample as
/// `track` at the daemon's period. `progress(t_s, last command)` is called about twice a second.
pub fn stream_trajectory(
    client: &mut Client,
    robot: CheckedRobot,
    traj: &TaskTrajectory,
    dt_s: f64,
    progress: &mut dyn FnMut(f64, &JointCommand, Option<DaemonStatus>),
) -> Result<StreamReport, String> {
    let mut r = StreamReport::default();
    let mut chk = Checker::new(robot, dt_s);
    let mut last: Option<JointCommand> = None;
    let period_ns = (dt_s * 1e9).round() as u64;
    let mut seq = 0u64;
    let (start, _) = traj.sample(0.0);
    let goal: [f64; 5] = start.y.into();
    // 1. Approach the start with a target setpoint (re-sent every period so the stream is live).
    let t_ap = Instant::now();
    let mut next = monotonic_ns();
    let mut arrived_for = 0;
    loop {
        seq += 1;
        let sp = TaskSetpoint::new(
            seq,
            monotonic_ns(),
            SetpointMode::Target,
            goal,
            [0.0; 5],
            [0.0; 5],
        );
        client
            .send_setpoint(&sp)
            .map_err(|e| format!("send: {e:?}"))?;
        r.setpoints_sent += 1;
        next += period_ns;
        sleep_until_ns(next);
        drain(client, &mut chk, &mut r, &mut last);
        if let Some(c) = &last {
            // The generated approach ends at rest exactly on the goal (the legs may still move:
            // the nullspace optimisation goes on).
            let d = (0..5).map(|i| (c.x[i] - goal[i]).abs()).fold(0.0, f64::max);
            if d < 1e-9 {
                arrived_for += 1;
            } else {
                arrived_for = 0;
            }
        }
        if arrived_for > 5 {
            break;
        }
        if t_ap.elapsed() > Duration::from_secs(60) {
            return Err("the daemon did not reach the trajectory start within 60 s".into());
        }
    }
    // 2. Track the trajectory; the last sample carries the end-of-stream flag.
    let before = client.latest_status();
    let n = (traj.duration_s() / dt_s).round() as u64 + 1;
    let t0 = monotonic_ns() + period_ns;
    let mut last_progress = Instant::now();
    let mut status = None;
    for k in 0..n {
        let t = k as f64 * dt_s;
        let (sp, _) = traj.sample(t);
        seq += 1;
        let mut msg = TaskSetpoint::new(
            seq,
            monotonic_ns(),
            SetpointMode::Track,
            sp.y.into(),
            sp.yd.into(),
            sp.ydd.into(),
        );
        if k + 1 == n {
            msg.flags = motiongen_ipc::messages::SetpointFlags::END_OF_STREAM;
        }
        sleep_until_ns(t0 + k * period_ns);
        client
            .send_setpoint(&msg)
            .map_err(|e| format!("send: {e:?}"))?;
        r.setpoints_sent += 1;
        drain(client, &mut chk, &mut r, &mut last);
        if let Some(c) = &last {
            if k % 10 == 0 {
                r.t_s.push(t);
                r.phi_z_deg.push(c.x[5] / DEG);
                r.cond.push(c.h);
            }
            r.max_cond_tracking = r.max_cond_tracking.max(c.h);
            if last_progress.elapsed() > Duration::from_millis(500) {
                if let Some(s) = client.latest_status() {
                    status = Some(s);
                }
                progress(t, c, status);
                last_progress = Instant::now();
            }
        }
    }
    // 3. Let the last answers arrive: a daemon that lags the stream (after skipped periods)
    // plays the rest of its stream ring first; wait until it stops tracking (up to 10 s),
    // then 100 ms.
    let t_end = Instant::now();
    let mut t_done: Option<Instant> = None;
    while t_done.is_none_or(|t| t.elapsed() < Duration::from_millis(100)) {
        std::thread::sleep(Duration::from_millis(5));
        drain(client, &mut chk, &mut r, &mut last);
        let tracking = last
            .as_ref()
            .is_some_and(|c| c.daemon_state == DaemonState::Tracking as u32);
        if t_done.is_none() && (!tracking || t_end.elapsed() > Duration::from_secs(10)) {
            t_done = Some(Instant::now());
        }
    }
    if let Some(c) = &last {
        r.final_phi_z_deg = c.x[5] / DEG;
        r.final_cond = c.h;
    }
    // 4. How the stream ended, from the status record (published at its own rate: wait up to
    // 2 s for the record that counts the end, or the stale event).
    let (ends0, stale0) = before.map_or((0, 0), |s| (s.stream_ends, s.stale_events));
    let t_status = Instant::now();
    while t_status.elapsed() < Duration::from_secs(2) {
        if let Some(s) = client.latest_status() {
            if s.stream_ends > ends0 || s.stale_events > stale0 {
                r.ended_cleanly = Some(s.stream_ends > ends0 && s.stale_events == stale0);
                break;
            }
        }
        std::thread::sleep(Duration::from_millis(5));
        drain(client, &mut chk, &mut r, &mut last);
    }
    Ok(r)
}

fn report_json(r: &StreamReport) -> serde_json::Value {
    json!({
        "setpoints_sent": r.setpoints_sent, "commands_received": r.commands_received,
        "invalid_commands": r.invalid_commands, "limit_violations": r.limit_violations,
        "step_violations": r.step_violations,
        "max_residual": r.max_residual, "sequence_errors": r.sequence_errors,
        "answer_order_errors": r.answer_order_errors, "ended_cleanly": r.ended_cleanly, "max_cond": r.max_cond_tracking,
        "final_phi_z_deg": r.final_phi_z_deg, "final_cond": r.final_cond, "nonzero_status": r.nonzero_status,
    })
}

pub fn print_report(r: &StreamReport) {
    println!(
        "streamed {} setpoints, received {} commands: {} invalid, {} outside a limit, {} steps beyond q-ddot limits, max constraint residual {:.1e}, sequence errors {}, answer-order errors {}, non-ok status {}",
        r.setpoints_sent,
        r.commands_received,
        r.invalid_commands,
        r.limit_violations,
        r.step_violations,
        r.max_residual,
        r.sequence_errors,
        r.answer_order_errors,
        r.nonzero_status
    );
    println!(
        "stream end: {}",
        match r.ended_cleanly {
            Some(true) => "ended by its end-of-stream flag (no stale event)",
            Some(false) => "went stale (the client fell behind by more than the stale timeout)",
            None => "not seen in the status record within 2 s",
        }
    );
    println!(
        "max cond while tracking {:.1}; final phi_z {:.2} deg, cond {:.2}",
        r.max_cond_tracking, r.final_phi_z_deg, r.final_cond
    );
}

fn live_line(t: f64, c: &JointCommand, s: Option<DaemonStatus>) {
    let (ov, cyc) = s
        .map(|s| (s.deadline_misses, s.cycles))
        .unwrap_or((0, c.cycle));
    eprint!(
        "\r  t {t:6.2} s  cycle {cyc:7}  deadline misses {ov:4}  phi_z {:8.2} deg  cond {:8.1}   ",
        c.x[5] / DEG,
        c.h
    );
}

/// `motiongen stream --scenario FILE`.
pub fn stream(
    scenario: &Path,
    config: Option<&Path>,
    prefix: Option<&str>,
    json_out: bool,
) -> CliResult {
    let (s, model, traj) = load_scenario(scenario)?;
    let prefix = prefix_of(config, prefix)?;
    let mut client = connect(&prefix, Duration::from_secs(5))?;
    let quiet = json_out;
    let r = stream_trajectory(
        &mut client,
        CheckedRobot::Hexapod(&model),
        &traj,
        s.dt_s,
        &mut |t, c, st| {
            if !quiet {
                live_line(t, c, st)
            }
        },
    )?;
    if !quiet {
        eprintln!();
    }
    if json_out {
        println!("{}", report_json(&r));
    } else {
        print_report(&r);
    }
    if r.invalid_commands + r.limit_violations + r.sequence_errors + r.step_violations > 0 {
        return Err("the daemon sent commands that failed the client's checks".into());
    }
    if r.ended_cleanly != Some(true) {
        return Err("the stream did not end by its end-of-stream flag (see above)".into());
    }
    Ok(())
}

/// Replace `key = value` inside `[table]` of a TOML text (line-based; the embedded default
/// config has one key per line).
pub fn set_key(text: &str, table: &str, key: &str, value: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut in_table = false;
    for line in text.lines() {
        let t = line.trim();
        if t.starts_with('[') {
            in_table = t.trim_matches(|c| c == '[' || c == ']').trim() == table;
        }
        if in_table
            && t.split_once('=')
                .map(|(k, _)| k.trim() == key)
                .unwrap_or(false)
        {
            out.push_str(&format!("{key} = {value}\n"));
        } else {
            out.push_str(line);
            out.push('\n');
        }
    }
    out
}

/// `motiongen demo`.
pub fn demo(setting: &str, out_dir: &Path, keep_rt: bool, stream: bool) -> CliResult {
    if stream {
        return demo_stream(setting, out_dir, keep_rt);
    }
    demo_job(setting, out_dir, keep_rt)
}

/// A demo config in a temporary folder: the embedded default with the setting's gains and
/// start φz, a unique prefix, RT requests off unless `keep_rt`. Returns (folder, config path,
/// prefix).
fn demo_config(
    st: &motiongen_control::scenario::SettingSpec,
    keep_rt: bool,
) -> Result<(PathBuf, PathBuf, String), String> {
    let dir = std::env::temp_dir().join(format!("motiongen-demo-{}", std::process::id()));
    std::fs::create_dir_all(dir.join("robots")).map_err(|e| e.to_string())?;
    std::fs::write(
        dir.join("robots/hexapod_icinco2021_traj.toml"),
        DEFAULT_ROBOT,
    )
    .map_err(|e| e.to_string())?;
    let prefix = format!("motiongen/demo{}", std::process::id());
    let mut text = DEFAULT_CONFIG.to_string();
    for (t, k, v) in [
        ("controller", "k_p", st.k_p.to_string()),
        ("controller", "k_d", st.k_d.to_string()),
        ("controller", "k_v", st.k_v.to_string()),
        ("controller", "redundancy", st.redundancy.to_string()),
        ("initial", "phi_z_deg", st.phi_z0_deg.to_string()),
        ("service", "prefix", format!("\"{prefix}\"")),
        ("telemetry", "status_rate_hz", "50.0".to_string()),
        ("logging", "level", "\"warn\"".to_string()),
    ] {
        text = set_key(&text, t, k, &v);
    }
    if !keep_rt {
        for k in ["loop_priority", "publisher_priority"] {
            text = set_key(&text, "rt", k, "0");
        }
        text = set_key(&text, "rt", "mlockall", "false");
    }
    let cfg_path = dir.join("motiongen.toml");
    std::fs::write(&cfg_path, &text).map_err(|e| e.to_string())?;
    Ok((dir, cfg_path, prefix))
}

/// `motiongen run --config cfg_path` as a child process of this binary, stdout piped (its
/// final status line).
pub fn spawn_daemon(cfg_path: &Path) -> Result<std::process::Child, String> {
    let exe = std::env::current_exe().map_err(|e| e.to_string())?;
    std::process::Command::new(exe)
        .args(["run", "--config"])
        .arg(cfg_path)
        .stdout(std::process::Stdio::piped())
        .spawn()
        .map_err(|e| format!("starting the daemon: {e}"))
}

/// The demos' simulated drive: `motiongen sim-drive --config cfg_path --json` as a child
/// process, started before the daemon so that the daemon starts from its measured state (the
/// deployment shape: daemon beside a drive). Without `--rt` the demo's daemon runs without
/// SCHED_FIFO on a shared machine, so its drive allows [`DEMO_DRIVE_TIMEOUT_MS`] without a
/// command instead of the contract's `motiongen_ipc::drive::COMMAND_TIMEOUT_PERIODS`.
pub struct DemoDrive {
    child: Option<std::process::Child>,
}

/// The demo drive's command timeout without `--rt`, ms.
pub const DEMO_DRIVE_TIMEOUT_MS: u32 = 100;

impl DemoDrive {
    /// Start the drive of the daemon config `cfg_path`.
    pub fn start(cfg_path: &Path, keep_rt: bool) -> Result<Self, String> {
        let exe = std::env::current_exe().map_err(|e| e.to_string())?;
        let mut cmd = std::process::Command::new(exe);
        cmd.args(["sim-drive", "--json", "--config"]).arg(cfg_path);
        if !keep_rt {
            cmd.args(["--timeout-ms", &DEMO_DRIVE_TIMEOUT_MS.to_string()]);
        }
        let child = cmd
            .stdout(std::process::Stdio::piped())
            .spawn()
            .map_err(|e| format!("starting the simulated drive: {e}"))?;
        Ok(Self { child: Some(child) })
    }

    /// Stop the drive (SIGTERM), print its report, and `Err` if it saw a violation or stopped
    /// following the daemon (a quick stop other than the one after the daemon's exit).
    pub fn finish(mut self) -> Result<(), String> {
        let Some(child) = self.child.take() else {
            return Ok(());
        };
        // SAFETY: kill(2) on our own child's pid.
        unsafe {
            libc::kill(child.id() as i32, libc::SIGTERM);
        }
        let out = child.wait_with_output().map_err(|e| e.to_string())?;
        let text = String::from_utf8_lossy(&out.stdout);
        let rep: serde_json::Value = serde_json::from_str(text.trim())
            .map_err(|e| format!("the simulated drive's report: {e}: {text}"))?;
        let n = |k: &str| rep[k].as_u64().unwrap_or(u64::MAX);
        println!(
            "simulated drive: {} commands followed from {} daemon instance(s), {} violations, {} refused, {} quick stop(s), max gap between commands {:.1} ms",
            n("followed"),
            n("instances"),
            n("violations"),
            n("refused"),
            n("quick_stops"),
            rep["max_gap_ms"].as_f64().unwrap_or(f64::NAN)
        );
        if n("violations") + n("refused") > 0 || n("instances") != 1 {
            return Err(format!("the simulated drive saw problems: {rep}"));
        }
        Ok(())
    }
}

impl Drop for DemoDrive {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// The path job of `path` as a client submits it: its waypoints, limits and φz timing hints,
/// start φz free.
fn job_spec(path: &motiongen_planning::PathSpec) -> motiongen_client::JobSpec {
    motiongen_client::JobSpec {
        waypoints: path
            .waypoints
            .iter()
            .map(|w| [w[0], w[1], w[2], w[3], w[4]])
            .collect(),
        v_max_m_s: path.v_max_m_s,
        v_max_rad_s: path.v_max_rad_s,
        t_acc_s: path.t_acc_s,
        t_jerk_s: path.t_jerk_s,
        start_phi_z: None,
        phi_z_hints: Some(path.phi_z_hints_rad.clone()),
    }
}

/// `motiongen demo` (default): the paper's milling path at its own 10 ms timing as one path
/// job through the real daemon — submitted, planned by the daemon (global φz*), started, every
/// command checked as the streaming demo checks them; then max cond per segment of the
/// executed job beside the paper's local method on the same path (offline, setting `setting`).
fn demo_job(setting: &str, out_dir: &Path, keep_rt: bool) -> CliResult {
    use motiongen_client::{JobClient, JobRequestKind, JobState};
    let scen =
        parse_scenario(PAPER_SCENARIO, "embedded milling_bezel.toml").map_err(|e| e.to_string())?;
    let st = scen
        .settings
        .iter()
        .find(|x| x.name == setting)
        .ok_or_else(|| format!("--setting: no setting '{setting}' in the milling scenario"))?;
    let path = motiongen_planning::PathSpec::from_scenario(&scen).map_err(|e| e.to_string())?;
    let traj = TaskTrajectory::from_scenario(&scen).map_err(|e| e.to_string())?;
    let robot = parse_robot(DEFAULT_ROBOT, "embedded hexapod_icinco2021_traj.toml")
        .map_err(|e| e.to_string())?;
    let model = *robot
        .model
        .as_hexapod()
        .ok_or("embedded robot is not a hexapod")?;
    let (dir, cfg_path, prefix) = demo_config(st, keep_rt)?;
    println!(
        "motiongen demo: Sec. 6.2 hexapod, milling path ({} waypoints, 10 ms acceleration/jerk times as in the paper) as a path job; inner layer: setting {} (K_p {}, K_d {}, K_v {}); service '{}'",
        path.waypoints.len(),
        st.name,
        st.k_p,
        st.k_d,
        st.k_v,
        prefix
    );
    let drive = DemoDrive::start(&cfg_path, keep_rt)?;
    let child = spawn_daemon(&cfg_path)?;
    let n_seg = path.waypoints.len() - 1;
    let result = (|| {
        let mut client = connect_as(&prefix, Duration::from_secs(10), false)?;
        let mut jobs = JobClient::connect(&prefix).map_err(|e| e.to_string())?;
        let spec = job_spec(&path);
        // Submit once the daemon commands (it waits for the drive's state at rest first, and a
        // request sent before its job thread subscribed would be lost: no history).
        let t_up = Instant::now();
        while client.latest_command().is_none() {
            if t_up.elapsed() > Duration::from_secs(10) {
                return Err("the daemon published no command within 10 s".into());
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        println!(
            "daemon running (pid {}); submitting the job ...",
            child.id()
        );
        let reply = jobs
            .submit(1, &spec, Duration::from_secs(120))
            .map_err(|e| e.to_string())?;
        if reply.result != 0 {
            return Err(format!(
                "the daemon refused the job: result {} ({})",
                reply.result,
                motiongen_ipc::codes::JOB_CODES
                    .iter()
                    .find(|c| c.code == reply.result)
                    .map_or("?", |c| c.name)
            ));
        }
        println!(
            "accepted: planned {:.3} s on the path, predicted max cond {:.1}, planned in {:.2} s",
            reply.planned_duration_s, reply.predicted_max_cond, reply.planning_time_s
        );
        let start = jobs
            .simple(JobRequestKind::Start, 1, Duration::from_secs(5))
            .map_err(|e| e.to_string())?;
        if start.result != 0 {
            return Err(format!("start refused: result {}", start.result));
        }
        let mut r = StreamReport::default();
        let mut chk = Checker::new(CheckedRobot::Hexapod(&model), path.dt_s);
        let mut last: Option<JointCommand> = None;
        let mut per_seg = vec![0.0f64; n_seg];
        // docs/ABI.md "Replies and the status record": the status read after the start reply
        // shows the job started (or later), so the job is over when it is no longer active.
        let mut status = client.latest_status();
        let mut state = status.map_or(JobState::None, |s| {
            JobState::from_u32(s.job_state).unwrap_or(JobState::None)
        });
        let mut s_now = 0.0f64;
        let t0 = Instant::now();
        let mut last_progress = Instant::now();
        while state.is_active() {
            std::thread::sleep(Duration::from_millis(5));
            let _ = client.drain_commands(|c| {
                chk.check(c, &mut r);
                if state == JobState::Running {
                    let k = (s_now.floor().max(0.0) as usize).min(n_seg - 1);
                    per_seg[k] = per_seg[k].max(c.h);
                    r.max_cond_tracking = r.max_cond_tracking.max(c.h);
                    if c.cycle % 10 == 0 {
                        r.t_s.push(t0.elapsed().as_secs_f64());
                        r.phi_z_deg.push(c.x[5] / DEG);
                        r.cond.push(c.h);
                    }
                }
                last = Some(*c);
            });
            if let Some(s) = client.latest_status() {
                state = JobState::from_u32(s.job_state).unwrap_or(JobState::None);
                s_now = s.job_s;
                status = Some(s);
            }
            if last_progress.elapsed() > Duration::from_millis(500) {
                if let (Some(c), Some(s)) = (&last, status) {
                    eprint!(
                        "\r  {:11}  s {:5.2}  remaining {:6.1} s  deadline misses {:4}  phi_z {:8.2} deg  cond {:8.1}   ",
                        state.name(),
                        s.job_s,
                        s.job_remaining_s,
                        s.deadline_misses,
                        c.x[5] / DEG,
                        c.h
                    );
                }
                last_progress = Instant::now();
            }
            if t0.elapsed() > Duration::from_secs(300) {
                return Err("the job did not finish within 300 s".into());
            }
        }
        eprintln!();
        std::thread::sleep(Duration::from_millis(100));
        let _ = client.drain_commands(|c| {
            chk.check(c, &mut r);
            last = Some(*c);
        });
        if let Some(c) = &last {
            r.final_phi_z_deg = c.x[5] / DEG;
            r.final_cond = c.h;
        }
        if state != JobState::Done {
            let why = status.map_or(0, |s| s.job_result);
            return Err(format!("the job ended {} (result {why})", state.name()));
        }
        let end = path.waypoints[n_seg];
        let at_end = last.is_some_and(|c| (0..5).all(|i| (c.x[i] - end[i]).abs() < 1e-9));
        if !at_end {
            return Err("the job ended away from the last waypoint".into());
        }
        Ok::<_, String>((r, per_seg, reply, client.latest_status()))
    })();
    unsafe {
        libc::kill(child.id() as i32, libc::SIGTERM);
    }
    let output = child.wait_with_output().map_err(|e| e.to_string())?;
    let drive_ok = drive.finish();
    let _ = std::fs::remove_dir_all(&dir);
    let (r, per_seg, reply, status) = result?;
    drive_ok?;
    println!(
        "received {} commands: {} invalid, {} outside a limit, max constraint residual {:.1e}, sequence errors {}",
        r.commands_received, r.invalid_commands, r.limit_violations, r.max_residual, r.sequence_errors
    );
    if let Some(s) = status {
        print_status(&s, false);
    }
    // The paper's local method on the same path, offline (its own time scaling where the
    // joints cannot follow the 10 ms corners).
    let local = crate::cli_offline::run_settings_with(&scen, &model, &traj, Some(&st.name), true)?;
    let local_seg: Vec<f64> = local
        .first()
        .map(|(_, lr)| {
            (0..n_seg)
                .map(|k| {
                    lr.samples
                        .iter()
                        .filter(|x| x.s >= k as f64 && x.s <= (k + 1) as f64)
                        .fold(0.0f64, |a, x| a.max(x.cond))
                })
                .collect()
        })
        .unwrap_or_default();
    println!("max cond per segment s in [k, k+1]   (paper Fig. 5/6, Table 3)");
    println!(
        "  segment   local {:>5} (offline)   planned   executed job",
        st.name
    );
    for (k, job_max) in per_seg.iter().enumerate() {
        println!(
            "  {k}         {:>10.1}              {:>8.1}  {:>8.1}",
            local_seg.get(k).copied().unwrap_or(f64::NAN),
            reply.max_cond_per_segment[k],
            job_max
        );
    }
    println!(
        "daemon exit: {} — final status:\n{}",
        output.status,
        String::from_utf8_lossy(&output.stdout).trim_end()
    );
    std::fs::create_dir_all(out_dir).map_err(|e| e.to_string())?;
    let png: PathBuf = out_dir.join("demo.png");
    crate::plot::plot_time_series(
        &png,
        "motiongen demo: the milling path as a path job (10 ms timing)",
        &[crate::plot::RunSeries {
            name: format!("daemon job, inner layer {}", st.name),
            t_s: r.t_s.clone(),
            phi_z_deg: r.phi_z_deg.clone(),
            cond: r.cond.clone(),
        }],
    )?;
    println!("plot: {}", png.display());
    if r.invalid_commands + r.limit_violations + r.sequence_errors + r.step_violations > 0
        || !output.status.success()
    {
        return Err("demo finished with errors (see above)".into());
    }
    Ok(())
}

/// `motiongen demo --stream`: the 30 ms substitute path streamed from this process.
fn demo_stream(setting: &str, out_dir: &Path, keep_rt: bool) -> CliResult {
    let scen = parse_scenario(DEMO_SCENARIO, "embedded milling_bezel_30ms.toml")
        .map_err(|e| e.to_string())?;
    let st = scen
        .settings
        .iter()
        .find(|x| x.name == setting)
        .ok_or_else(|| format!("--setting: no setting '{setting}' in the milling scenario"))?;
    let traj = TaskTrajectory::from_scenario(&scen).map_err(|e| e.to_string())?;
    let robot = parse_robot(DEFAULT_ROBOT, "embedded hexapod_icinco2021_traj.toml")
        .map_err(|e| e.to_string())?;
    let model = *robot
        .model
        .as_hexapod()
        .ok_or("embedded robot is not a hexapod")?;
    let (dir, cfg_path, prefix) = demo_config(st, keep_rt)?;
    let cfg = app_config::load(&cfg_path)?;
    println!(
        "motiongen demo: Sec. 6.2 hexapod, milling path ({} s, 30 ms acceleration/jerk times), setting {} (K_p {}, K_d {}, K_v {}, phi_z0 {} deg), service '{}'",
        (traj.duration_s() * 1000.0).round() / 1000.0,
        st.name,
        st.k_p,
        st.k_d,
        st.k_v,
        st.phi_z0_deg,
        prefix
    );
    let drive = DemoDrive::start(&cfg_path, keep_rt)?;
    let child = spawn_daemon(&cfg_path)?;
    let (r, exit) = stream_demo(
        child,
        &prefix,
        &dir,
        CheckedRobot::Hexapod(&model),
        &traj,
        cfg.motion.controller.dt_s,
        &|_, pid| {
            println!("daemon running (pid {pid}); streaming from this process at 1 kHz ...");
            Ok(())
        },
        &mut |t, c, s| live_line(t, c, s),
    )?;
    drive.finish()?;
    std::fs::create_dir_all(out_dir).map_err(|e| e.to_string())?;
    let png: PathBuf = out_dir.join("demo.png");
    crate::plot::plot_time_series(
        &png,
        &format!(
            "motiongen demo: executed milling trajectory (setting {})",
            st.name
        ),
        &[crate::plot::RunSeries {
            name: format!("daemon, {}", st.name),
            t_s: r.t_s.clone(),
            phi_z_deg: r.phi_z_deg.clone(),
            cond: r.cond.clone(),
        }],
    )?;
    println!("plot: {}", png.display());
    if r.invalid_commands + r.limit_violations + r.sequence_errors + r.step_violations > 0
        || !exit.success()
        || r.ended_cleanly != Some(true)
    {
        return Err("demo finished with errors (see above)".into());
    }
    Ok(())
}

/// The streaming demos' common part: connect to the demo daemon `child` on `prefix`,
/// `announce` (the client, the daemon's pid), stream `traj` checking every command against
/// `robot` with `progress`, then SIGTERM (controlled stop and exit), remove the demo's folder
/// `dir`, print the client's report, the last status record and the daemon's final status
/// line. Returns the report and the daemon's exit status.
#[allow(clippy::too_many_arguments)]
pub fn stream_demo(
    child: std::process::Child,
    prefix: &str,
    dir: &Path,
    robot: CheckedRobot,
    traj: &TaskTrajectory,
    dt_s: f64,
    announce: &dyn Fn(&Client, u32) -> Result<(), String>,
    progress: &mut dyn FnMut(f64, &JointCommand, Option<DaemonStatus>),
) -> Result<(StreamReport, std::process::ExitStatus), String> {
    let result = (|| {
        let mut client = connect(prefix, Duration::from_secs(10))?;
        announce(&client, child.id())?;
        let r = stream_trajectory(&mut client, robot, traj, dt_s, progress)?;
        eprintln!();
        let status = client.latest_status();
        Ok::<_, String>((r, status))
    })();
    // SAFETY: kill(2) on our own child's pid (SIGTERM: controlled stop and exit).
    unsafe {
        libc::kill(child.id() as i32, libc::SIGTERM);
    }
    let output = child.wait_with_output().map_err(|e| e.to_string())?;
    let _ = std::fs::remove_dir_all(dir);
    let (r, status) = result?;
    print_report(&r);
    if let Some(s) = status {
        print_status(&s, false);
    }
    println!(
        "daemon exit: {} — final status:\n{}",
        output.status,
        String::from_utf8_lossy(&output.stdout).trim_end()
    );
    Ok((r, output.status))
}

/// The daemon side of `motiongen bench deadline`: the real daemon (`motiongen run`, with
/// `opts`' period, SCHED_FIFO priority and CPU) while a separate client process streams the
/// milling trajectory to it, for `opts.seconds`; returns the daemon's own wake-up and compute
/// percentiles and overrun counts from its status record.
pub fn deadline_daemon_side(
    opts: &crate::cli_bench::DeadlineOptions,
) -> Result<crate::cli_bench::DaemonLoopStats, String> {
    use crate::cli_bench::{DaemonLoopStats, LatencyStats};
    let dir = std::env::temp_dir().join(format!("motiongen-bench-{}", std::process::id()));
    std::fs::create_dir_all(dir.join("robots")).map_err(|e| e.to_string())?;
    std::fs::write(
        dir.join("robots/hexapod_icinco2021_traj.toml"),
        DEFAULT_ROBOT,
    )
    .map_err(|e| e.to_string())?;
    std::fs::create_dir_all(dir.join("scenarios")).map_err(|e| e.to_string())?;
    std::fs::write(dir.join("scenarios/milling.toml"), DEMO_SCENARIO).map_err(|e| e.to_string())?;
    let prefix = format!("motiongen/bench{}", std::process::id());
    let mut text = DEFAULT_CONFIG.to_string();
    for (t, k, v) in [
        ("service", "prefix", format!("\"{prefix}\"")),
        ("loop", "period_us", opts.period_us.to_string()),
        ("rt", "loop_priority", opts.priority.to_string()),
        (
            "rt",
            "publisher_priority",
            (opts.priority - 1).max(1).to_string(),
        ),
        ("rt", "loop_cpus", format!("[{}]", opts.cpu)),
        ("logging", "level", "\"warn\"".to_string()),
        // A benchmark beside a streaming client, no robot: the configured start, explicitly.
        ("initial", "source", "\"static\"".to_string()),
    ] {
        text = set_key(&text, t, k, &v);
    }
    let cfg_path = dir.join("motiongen.toml");
    std::fs::write(&cfg_path, &text).map_err(|e| e.to_string())?;
    let exe = std::env::current_exe().map_err(|e| e.to_string())?;
    let mut daemon = std::process::Command::new(&exe)
        .args(["run", "--config"])
        .arg(&cfg_path)
        .stdout(std::process::Stdio::null())
        .spawn()
        .map_err(|e| format!("starting the daemon: {e}"))?;
    let result = (|| {
        use crate::cli_bench::DaemonWorkload;
        let mut watcher = connect_as(&prefix, Duration::from_secs(10), false)?;
        let mut client = match opts.workload {
            DaemonWorkload::Stream => Some(
                std::process::Command::new(&exe)
                    .args(["stream", "--json", "--prefix", &prefix, "--scenario"])
                    .arg(dir.join("scenarios/milling.toml"))
                    .stdout(std::process::Stdio::null())
                    .spawn()
                    .map_err(|e| format!("starting the client: {e}"))?,
            ),
            DaemonWorkload::Rest | DaemonWorkload::Plan => None,
        };
        // `Plan`: the paper's 10 ms milling path submitted as path jobs, one after the other
        // (each replaces the accepted one; none is started), until the measurement ends.
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let planner = (opts.workload == DaemonWorkload::Plan).then(|| {
            let (stop, prefix) = (stop.clone(), prefix.clone());
            std::thread::spawn(move || -> Result<Vec<f64>, String> {
                let scen = parse_scenario(PAPER_SCENARIO, "embedded milling_bezel.toml")
                    .map_err(|e| e.to_string())?;
                let path = motiongen_planning::PathSpec::from_scenario(&scen)
                    .map_err(|e| e.to_string())?;
                let spec = job_spec(&path);
                let mut jobs =
                    motiongen_client::JobClient::connect(&prefix).map_err(|e| e.to_string())?;
                let mut times = Vec::new();
                for id in 1u64.. {
                    if stop.load(std::sync::atomic::Ordering::Relaxed) {
                        break;
                    }
                    let r = jobs
                        .submit(id, &spec, Duration::from_secs(120))
                        .map_err(|e| e.to_string())?;
                    if r.result != 0 {
                        return Err(format!("the daemon refused the job: result {}", r.result));
                    }
                    times.push(r.planning_time_s);
                }
                Ok(times)
            })
        });
        std::thread::sleep(Duration::from_secs_f64(opts.seconds));
        let s = watcher.latest_status();
        stop.store(true, std::sync::atomic::Ordering::Relaxed);
        if let Some(c) = client.as_mut() {
            let _ = c.kill();
            let _ = c.wait();
        }
        let mut times = match planner {
            Some(h) => h.join().map_err(|_| "the planning client panicked")??,
            None => Vec::new(),
        };
        let s = s.ok_or("no status record from the daemon")?;
        times.sort_by(f64::total_cmp);
        let l = |p50: u64, p99: u64, max: u64| LatencyStats {
            samples: s.cycles,
            p50_us: p50 as f64 * 1e-3,
            p99_us: p99 as f64 * 1e-3,
            max_us: max as f64 * 1e-3,
        };
        Ok(DaemonLoopStats {
            wakeup: l(s.wakeup_p50_ns, s.wakeup_p99_ns, s.wakeup_max_ns),
            compute: l(s.compute_p50_ns, s.compute_p99_ns, s.compute_max_ns),
            overruns_wakeup: s.overruns_wakeup,
            overruns_compute: s.overruns_compute,
            skipped_periods: s.skipped_periods,
            deadline_misses: s.deadline_misses,
            workload: Some(opts.workload),
            // (A plan still running when the status was read is counted if it finished.)
            plans: times.len() as u64,
            planning_p50_s: times.get(times.len() / 2).copied().unwrap_or(0.0),
            planning_max_s: times.last().copied().unwrap_or(0.0),
        })
    })();
    unsafe {
        libc::kill(daemon.id() as i32, libc::SIGTERM);
    }
    let _ = daemon.wait();
    let _ = std::fs::remove_dir_all(&dir);
    result
}

// ------------------------------------------------------------------------------------------
// bench cycle
// ------------------------------------------------------------------------------------------

/// The world of `bench cycle`: the 30 ms milling path's samples, one `track` setpoint per
/// period into the simulated subscriber, and the wall time from each wake-up of the loop to its
/// next sleep (the whole cycle: intake, motion layer with gate and stream clock, step, counters,
/// header, hand-off to the publisher queue).
struct CycleWorld<'a> {
    shared: &'a motiongen_daemon::Shared,
    inbox: &'a std::cell::RefCell<crate::cli_soak::Inbox>,
    setpoints: &'a [motiongen_ipc::messages::TaskSetpoint],
    next: usize,
    woke: Option<Instant>,
    cycle_ns: Vec<u64>,
    not_tracking: u64,
    after: u64,
}

impl motiongen_daemon::clock::SimWorld for CycleWorld<'_> {
    fn sleep(&mut self, _now_ns: u64, deadline_ns: u64) -> u64 {
        let t = Instant::now();
        let streaming = self.next > 0 && self.next < self.setpoints.len();
        if let Some(w) = self.woke.take() {
            if streaming {
                self.cycle_ns.push((t - w).as_nanos() as u64);
            }
        }
        while let Some(s) = self.shared.commands.pop() {
            let c = s.cmd.status;
            if streaming
                && c != motiongen_motion::codes::OK
                && c != motiongen_motion::codes::DEGRADED_SINGULAR
            {
                self.not_tracking += 1;
            }
        }
        while self.shared.events.pop().is_some() {}
        if let Some(sp) = self.setpoints.get(self.next) {
            let sp = motiongen_ipc::messages::TaskSetpoint {
                timestamp_ns: deadline_ns,
                ..*sp
            };
            self.inbox
                .borrow_mut()
                .publish(motiongen_daemon::rt_loop::PublisherKey(1), sp);
            self.next += 1;
        } else {
            self.after += 1;
            if self.after > 100 {
                self.shared
                    .stop
                    .store(true, std::sync::atomic::Ordering::Relaxed);
            }
        }
        self.woke = Some(Instant::now());
        deadline_ns
    }
}

/// The daemon's default configuration (embedded robot) and the demo's 30 ms milling path
/// (`config/scenarios/milling_bezel_30ms.toml`): what `bench cycle` and `bench worst` run.
fn default_config_and_30ms_path() -> Result<(AppConfig, TaskTrajectory), String> {
    let cfg = app_config::parse(DEFAULT_CONFIG, Path::new("config/motiongen.toml"), &|_| {
        Ok(DEFAULT_ROBOT.to_string())
    })?;
    let path = cli_bench::repo_file("config/scenarios/milling_bezel_30ms.toml")?;
    let text = std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    let sc = parse_scenario(&text, &path.display().to_string()).map_err(|e| e.to_string())?;
    let traj = TaskTrajectory::from_scenario(&sc).map_err(|e| e.to_string())?;
    Ok((cfg, traj))
}

/// `motiongen bench cycle [--rounds N] [--json]`: the daemon's whole cycle beside the bare
/// controller step, in the same run. The daemon's default configuration; the 30 ms milling
/// path (`config/scenarios/milling_bezel_30ms.toml`) streamed one `track` setpoint per period
/// from the default initial pose (its first rest pose). One side is the real loop
/// (`rt_loop::run`) on a simulated clock with the simulated subscriber of the fuzz, timed by
/// wall clock from each wake-up to the next sleep; the other is `NullspaceController::step`
/// alone over the same samples with the same parameters. The two alternate `rounds` times;
/// reported per round and pooled: median / p99 / max and the ratio cycle / step of the medians.
pub fn bench_cycle(rounds: usize, json_out: bool) -> CliResult {
    use motiongen_control::nullspace::{JointCommand as StepCmd, NullspaceController};
    use motiongen_ipc::messages::{SetpointMode, TaskSetpoint as Sp};
    if rounds == 0 {
        return Err("bench cycle: --rounds must be at least 1".into());
    }
    let (cfg, traj) = default_config_and_30ms_path()?;
    let dt = cfg.motion.controller.dt_s;
    let n = (traj.duration_s() / dt).round() as usize + 1;
    let task: Vec<_> = (0..n).map(|k| traj.sample(k as f64 * dt).0).collect();
    let setpoints: Vec<Sp> = task
        .iter()
        .enumerate()
        .map(|(k, s)| {
            Sp::new(
                k as u64 + 1,
                0,
                SetpointMode::Track,
                s.y.into(),
                s.yd.into(),
                s.ydd.into(),
            )
        })
        .collect();
    let lc = cfg.daemon.loop_.clone();
    let phi0 = cfg.motion.initial_x[5];
    let mut cycles_all = Vec::new();
    let mut steps_all = Vec::new();
    let mut per_round = Vec::new();
    for round in 0..rounds {
        // The loop side.
        let mut ctl = MotionController::new(cfg.hexapod()?, &cfg.motion)?;
        motiongen_daemon::CycleController::warm_up(&mut ctl);
        let shared = crate::cli_soak::sim_shared(&lc);
        let inbox = std::cell::RefCell::new(crate::cli_soak::Inbox::new());
        let time = std::cell::Cell::new(crate::cli_soak::SIM_T0_NS);
        let world = CycleWorld {
            shared: &shared,
            inbox: &inbox,
            setpoints: &setpoints,
            next: 0,
            woke: None,
            cycle_ns: Vec::with_capacity(n + 200),
            not_tracking: 0,
            after: 0,
        };
        let mut clock = motiongen_daemon::clock::SimClock::new(&time, world);
        motiongen_daemon::rt_loop::run(
            &mut ctl,
            &mut crate::cli_soak::SimSource(&inbox),
            &mut clock,
            &shared,
            &lc,
            &std::thread::current(),
        );
        let w = clock.world;
        if w.not_tracking > 0 {
            return Err(format!(
                "bench cycle: round {round}: {} commands while streaming were not tracking (status not 0/30)",
                w.not_tracking
            ));
        }
        // The step side.
        let mut c = NullspaceController::new(cfg.hexapod()?, &cfg.motion.controller, phi0)
            .map_err(|e| format!("bench cycle: {}", e.describe()))?;
        let mut out = StepCmd::default();
        let mut step_ns = Vec::with_capacity(n);
        for sp in &task {
            let t0 = Instant::now();
            let r = c.step(sp, &mut out);
            step_ns.push(t0.elapsed().as_nanos() as u64);
            r.map_err(|e| format!("bench cycle: the step failed: {}", e.describe()))?;
        }
        let mut cyc = w.cycle_ns;
        cycles_all.extend_from_slice(&cyc);
        steps_all.extend_from_slice(&step_ns);
        let a = cli_bench::StepStats::from_ns(&mut cyc);
        let b = cli_bench::StepStats::from_ns(&mut step_ns);
        per_round.push((a, b));
    }
    let a = cli_bench::StepStats::from_ns(&mut cycles_all);
    let b = cli_bench::StepStats::from_ns(&mut steps_all);
    let j = |s: &cli_bench::StepStats| json!({"samples": s.samples, "median_us": s.median_us, "p99_us": s.p99_us, "max_us": s.max_us});
    if json_out {
        println!(
            "{}",
            json!({
                "path": "config/scenarios/milling_bezel_30ms.toml",
                "rounds": per_round.iter().map(|(a, b)| json!({"cycle": j(a), "step": j(b), "ratio_median": a.median_us / b.median_us})).collect::<Vec<_>>(),
                "cycle": j(&a),
                "step": j(&b),
                "ratio_median": a.median_us / b.median_us,
                "ratio_p99": a.p99_us / b.p99_us,
                "goal_ratio_median": 1.5,
            })
        );
        return Ok(());
    }
    println!(
        "daemon cycle (real loop, simulated clock, in-process) vs controller step, 30 ms milling path, {} samples, {rounds} round(s) alternating",
        n
    );
    println!(
        "{:<22} {:>9} {:>10} {:>10} {:>10}",
        "", "samples", "median_us", "p99_us", "max_us"
    );
    let line = |name: &str, s: &cli_bench::StepStats| {
        println!(
            "{name:<22} {:>9} {:>10.2} {:>10.2} {:>10.1}",
            s.samples, s.median_us, s.p99_us, s.max_us
        )
    };
    for (k, (a, b)) in per_round.iter().enumerate() {
        line(&format!("round {} cycle", k + 1), a);
        line(&format!("round {} step", k + 1), b);
    }
    line("cycle, all rounds", &a);
    line("step, all rounds", &b);
    println!(
        "cycle / step: median {:.2}x, p99 {:.2}x (goal: median <= 1.5x)",
        a.median_us / b.median_us,
        a.p99_us / b.p99_us
    );
    Ok(())
}

// ------------------------------------------------------------------------------------------
// bench worst
// ------------------------------------------------------------------------------------------

/// The worst-case goal of the motion layer's cycle (issue 13), µs.
pub const WORST_CYCLE_GOAL_US: f64 = 250.0;

/// `motiongen bench worst [--reps N] [--json]` (see `src/cli_bench.rs`, module docs).
pub fn bench_worst(reps: usize, robot: &str, json_out: bool) -> Result<(), String> {
    let (runs, mut job_start, what) = match robot {
        "hexapod" => {
            let (cfg, traj) = default_config_and_30ms_path()?;
            let mut ctl = MotionController::new(cfg.hexapod()?, &cfg.motion)?;
            let fresh = ctl.clone();
            // 2 m up: no φz reaches it.
            let outside = [0.0, 0.0, 2.0, 0.0, 0.0];
            (
                worst_runs(&mut ctl, &traj, cfg.motion.controller.dt_s, outside, reps)?,
                job_start_runs(&fresh, cfg.hexapod()?, None, reps)?,
                "default config, 30 ms milling path",
            )
        }
        "ur5" => {
            let dir =
                std::env::temp_dir().join(format!("motiongen-bench-ur5-{}", std::process::id()));
            let cfg_path = crate::cli_arm::write_arm_config(
                &dir,
                "motiongen/bench-ur5",
                false,
                &[("initial", "source", "\"static\"")],
            )?;
            let cfg = app_config::load(&cfg_path);
            let _ = std::fs::remove_dir_all(&dir);
            let cfg = cfg?;
            let (model, q0) = crate::cli_arm::arm_of(&cfg)?;
            let traj = crate::cli_arm::ur5_task_trajectory(&model, 1)?;
            let mut ctl = ArmMotion::new_seeded(&model, &cfg.motion, &q0)?;
            let fresh = ctl.clone();
            let x0 = cfg.motion.initial_x;
            // 3 m away: beyond the UR5's reach (the IK from the current joints runs its cap).
            let outside = [x0[0] + 3.0, x0[1], x0[2], x0[3], x0[4]];
            (
                worst_runs(&mut ctl, &traj, cfg.motion.controller.dt_s, outside, reps)?,
                job_start_runs(&fresh, &model, Some(q0), reps)?,
                "UR5 arm config, one lap of the UR5 path",
            )
        }
        o => return Err(format!("--robot: expected hexapod or ur5, got '{o}'")),
    };
    let WorstRuns {
        mut nominal,
        mut worst,
        steps_min,
        steps_max,
        brake_min,
        brake_max,
        worst_status,
        states,
    } = runs;
    let nom = cli_bench::StepStats::from_ns(&mut nominal);
    let wst = cli_bench::StepStats::from_ns(&mut worst);
    let js = cli_bench::StepStats::from_ns(&mut job_start);
    let met = wst.median_us <= WORST_CYCLE_GOAL_US;
    if json_out {
        println!(
            "{}",
            json!({
                "robot": robot, "states": states, "reps": reps,
                "nominal": nom.json(cli_bench::PAPER_STEP_US), "worst": wst.json(cli_bench::PAPER_STEP_US),
                "worst_controller_steps": {"min": steps_min, "max": steps_max},
                "worst_brake_samples": {"min": brake_min, "max": brake_max},
                "job_start_slowest_cycle": js.json(cli_bench::PAPER_STEP_US),
                "worst_status": worst_status,
                "goal_worst_median_us": WORST_CYCLE_GOAL_US, "goal_met": met,
            })
        );
        return Ok(());
    }
    println!("motion-layer cycle, {what}: {states} states x {reps} reps");
    println!(
        "{:<44} {:>7} {:>8} {:>8} {:>8}",
        "cycle", "samples", "med_us", "p99_us", "max_us"
    );
    for (label, st) in [
        ("nominal tracking (next sample)", nom),
        ("worst: target outside + every gate refused", wst),
        ("job start, slowest cycle (180 deg route)", js),
    ] {
        println!(
            "{label:<44} {:>7} {:>8.1} {:>8.1} {:>8.1}",
            st.samples, st.median_us, st.p99_us, st.max_us
        );
    }
    println!(
        "worst cycle: {steps_min}..{steps_max} controller steps, {brake_min}..{brake_max} brake \
         samples verified, status {worst_status:?}; \
         worst/nominal median {:.1}x; goal worst median <= {WORST_CYCLE_GOAL_US} us: {}",
        wst.median_us / nom.median_us,
        if met { "met" } else { "missed" }
    );
    Ok(())
}

/// A path job's start timed cycle by cycle (`bench worst`): a two-waypoint job (5 mm along x
/// from the robot's pose) with a fixed start φz half a turn from the robot's, planned once
/// (`start_q`: an arm's start joints), then per rep loaded into a copy of `fresh` (at rest at
/// its initial pose) and started; every cycle until the job runs is timed and the slowest kept
/// — the one that checks the φz route at the first pose (the half turn sampled every 5°: ≤ 37
/// IK evaluations, 74 if that way is blocked; an arm's IK continued along it).
fn job_start_runs<K: motiongen_planning::PlanModel<N>, const N: usize>(
    fresh: &motiongen_motion::PointingMotion<K, N>,
    model: &K,
    start_q: Option<nalgebra::SVector<f64, N>>,
    reps: usize,
) -> Result<Vec<u64>, String> {
    use motiongen_daemon::{CycleController, CycleInfo, JobAction};
    use motiongen_ipc::JobState;
    let x0 = fresh.task_y();
    let phi_now = fresh.phi_z_rad();
    let w0 = nalgebra::Vector5::new(x0[0], x0[1], x0[2], x0[3], x0[4]);
    let w1 = w0 + nalgebra::Vector5::new(0.005, 0.0, 0.0, 0.0, 0.0);
    let path = motiongen_planning::PathSpec {
        waypoints: vec![w0, w1],
        phi_z_hints_rad: vec![0.0; 2],
        v_max_m_s: 0.01,
        v_max_rad_s: 0.1,
        t_acc_s: 0.1,
        t_jerk_s: 0.05,
        dt_s: 1e-3,
    };
    let joints = start_q.map(|q| motiongen_planning::StartJoints {
        q,
        phi_z_rad: phi_now,
    });
    let start = phi_now + core::f64::consts::PI;
    let start = start.sin().atan2(start.cos());
    let plan = motiongen_planning::plan_from(
        model,
        &path,
        Some(start),
        joints.as_ref(),
        &crate::job_planner::job_plan_options(),
    )
    .map_err(|e| format!("bench worst: the job start's plan: {e}"))?;
    let job = motiongen_motion::JobPlan {
        plan,
        from_current_pose: false,
        approach_segment: false,
    };
    let mut slowest = Vec::with_capacity(reps);
    let mut cmd = motiongen_ipc::messages::JointCommand::EMPTY;
    for _ in 0..reps {
        let mut c = fresh.clone();
        let loaded = c.job(JobAction::Load {
            job_id: 1,
            plan: Box::new(job.clone()),
        });
        if loaded.result != 0 || c.job(JobAction::Start { job_id: 1 }).result != 0 {
            return Err("bench worst: the job start's plan was refused".into());
        }
        let mut worst = 0u64;
        for cycle in 0..20_000u64 {
            let info = CycleInfo {
                cycle,
                release_ns: cycle * 1_000_000,
                period_ns: 1_000_000,
            };
            let t0 = Instant::now();
            c.step(None, &info, &mut cmd);
            worst = worst.max(t0.elapsed().as_nanos() as u64);
            if c.job_progress().state != JobState::Approaching {
                break;
            }
        }
        if c.job_progress().state != JobState::Running {
            return Err(format!(
                "bench worst: the job did not start: {:?}",
                c.job_progress()
            ));
        }
        slowest.push(worst);
    }
    Ok(slowest)
}

/// What [`worst_runs`] measured.
struct WorstRuns {
    nominal: Vec<u64>,
    worst: Vec<u64>,
    steps_min: u64,
    steps_max: u64,
    /// Brake samples verified per worst cycle.
    brake_min: u64,
    brake_max: u64,
    worst_status: std::collections::BTreeMap<u32, u64>,
    states: usize,
}

/// `bench worst` on one robot's motion layer: to the path's start (target), then along the
/// path; at every 2000th sample `reps` times the next cycle from a copy of that state, once
/// nominal (the next sample) and once the worst path (a target `outside` the workspace with
/// every gate verdict forced to "brake not verified": failed attempt, whole brake ladder, new
/// target's workspace check).
fn worst_runs<K: motiongen_kinematics::pointing::PointingModel<N>, const N: usize>(
    ctl: &mut motiongen_motion::PointingMotion<K, N>,
    traj: &TaskTrajectory,
    dt: f64,
    outside: [f64; 5],
    reps: usize,
) -> Result<WorstRuns, String> {
    use motiongen_daemon::{CycleController, CycleInfo};
    use motiongen_ipc::messages::{JointCommand as Cmd, SetpointMode, TaskSetpoint as Sp};
    use motiongen_motion::InjectedFault;
    ctl.warm_up();
    let mut cmd = Cmd::EMPTY;
    let mut cycle = 0u64;
    let mut step =
        |c: &mut motiongen_motion::PointingMotion<K, N>, sp: Option<&Sp>, cmd: &mut Cmd| {
            let info = CycleInfo {
                cycle,
                release_ns: cycle * 1_000_000,
                period_ns: 1_000_000,
            };
            cycle += 1;
            c.step(sp, &info, cmd)
        };
    let (start, _) = traj.sample(0.0);
    let goal: [f64; 5] = start.y.into();
    let mut seq = 0u64;
    let mut arrived = 0;
    while arrived < 5 {
        seq += 1;
        let sp = Sp::new(seq, 0, SetpointMode::Target, goal, [0.0; 5], [0.0; 5]);
        step(ctl, Some(&sp), &mut cmd);
        let d = (0..5)
            .map(|i| (cmd.x[i] - goal[i]).abs())
            .fold(0.0, f64::max);
        arrived = if d < 1e-9 { arrived + 1 } else { 0 };
        if seq > 60_000 {
            return Err("bench worst: the path start was not reached".into());
        }
    }
    let sample = |seq: u64, k: u64| {
        let (s, _) = traj.sample(k as f64 * dt);
        Sp::new(
            seq,
            0,
            SetpointMode::Track,
            s.y.into(),
            s.yd.into(),
            s.ydd.into(),
        )
    };
    let n = (traj.duration_s() / dt).round() as u64;
    let mut r = WorstRuns {
        nominal: Vec::new(),
        worst: Vec::new(),
        steps_min: u64::MAX,
        steps_max: 0,
        brake_min: u64::MAX,
        brake_max: 0,
        worst_status: Default::default(),
        states: 0,
    };
    for k in 0..n {
        seq += 1;
        let code = step(ctl, Some(&sample(seq, k)), &mut cmd);
        if code != motiongen_motion::codes::OK && code != motiongen_motion::codes::DEGRADED_SINGULAR
        {
            return Err(format!(
                "bench worst: the path was not tracked (sample {k}: status {code})"
            ));
        }
        if k % 2000 != 1000 {
            continue;
        }
        r.states += 1;
        for _ in 0..reps {
            let mut c = ctl.clone();
            let mut out = cmd;
            let next = sample(seq + 1, k + 1);
            let t0 = Instant::now();
            step(&mut c, Some(&next), &mut out);
            r.nominal.push(t0.elapsed().as_nanos() as u64);

            let mut c = ctl.clone();
            let mut out = cmd;
            c.inject_fault(InjectedFault::ForceGateUnsafe(u32::MAX));
            let target = Sp::new(
                seq + 1,
                0,
                SetpointMode::Target,
                outside,
                [0.0; 5],
                [0.0; 5],
            );
            let (s0, b0) = (c.controller_steps(), c.brake_stats().samples);
            let t0 = Instant::now();
            let code = step(&mut c, Some(&target), &mut out);
            r.worst.push(t0.elapsed().as_nanos() as u64);
            let steps = c.controller_steps() - s0;
            r.steps_min = r.steps_min.min(steps);
            r.steps_max = r.steps_max.max(steps);
            let brake = c.brake_stats().samples - b0;
            r.brake_min = r.brake_min.min(brake);
            r.brake_max = r.brake_max.max(brake);
            *r.worst_status.entry(code).or_insert(0u64) += 1;
        }
    }
    Ok(r)
}
