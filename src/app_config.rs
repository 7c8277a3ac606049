//! `motiongen.toml`: the daemon's full configuration — robot file, initial pose, controller
//! gains, task-space limits of the motion layer, logging — composed with the daemon crate's own
//! sections (`[service]`, `[loop]`, `[rt]`, `[telemetry]`). Typed twice: the raw file (serde,
//! `deny_unknown_fields`, units in every field name) and the validated [`AppConfig`]. Every
//! error names the file, the line and the field. Cold path only.

use motiongen_control::nullspace::{
    ControllerParams, DTermStart, GradientMethod, GradientScale, NullspaceSpace,
};
use motiongen_daemon::config::{RawDaemonConfig, RawLoop, RawRt, RawService, RawTelemetry};
use motiongen_daemon::DaemonConfig;
use motiongen_kinematics::config::{parse_robot_in, RobotModel, RobotSpec};
use motiongen_kinematics::hexapod::{HexapodModel, NQ as HEX_NQ};
use motiongen_kinematics::pointing::PointingModel;
use motiongen_kinematics::serial::SerialModel;
use motiongen_motion::MotionParams;
use nalgebra::{Vector5, Vector6};
use serde::Deserialize;
use std::path::{Path, PathBuf};

const DEG: f64 = std::f64::consts::PI / 180.0;

/// Largest `[motion] stream_delay_ms` (and at most [`MAX_STREAM_DELAY_SAMPLES`] periods).
pub const MAX_STREAM_DELAY_MS: u32 = 200;
/// Largest stream delay in loop periods (a quarter of the daemon's stream ring).
pub const MAX_STREAM_DELAY_SAMPLES: u64 = 256;

/// The default configuration, embedded (also written to `config/motiongen.toml`).
pub const DEFAULT_CONFIG: &str = include_str!("../config/motiongen.toml");
/// The embedded default robot (the Sec. 6.2 hexapod).
pub const DEFAULT_ROBOT: &str = include_str!("../config/robots/hexapod_icinco2021_traj.toml");

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRobot {
    /// Robot model file, relative to this config file.
    file: String,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawInitial {
    /// Where the start comes from: "joint_state" (default: the robot's measured state from
    /// `joint_state_service`, required) or "static" (`pose_mm_deg`/`phi_z_deg`,
    /// `measured_theta_mm` or `joints_deg` as written: offline and explicitly simulated set-ups
    /// only).
    #[serde(default)]
    source: Option<String>,
    /// Start task pose (x_mm, y_mm, z_mm, φx_deg, φy_deg) of a hexapod.
    #[serde(default)]
    pose_mm_deg: Option<[f64; 5]>,
    /// Start φz of a hexapod, deg.
    #[serde(default)]
    phi_z_deg: Option<f64>,
    /// Start joints of an arm, deg (base to tip): the start pose is their forward kinematics,
    /// and the arm's IK stays on their branch.
    #[serde(default)]
    joints_deg: Option<[f64; 6]>,
    /// Measured actuator positions (leg lengths, mm): when given, the start pose is computed
    /// from them by forward kinematics (with `pose_mm_deg`/`phi_z_deg` as the first guess).
    /// Ignored when `joint_state_service` is set (the live measurement takes precedence).
    #[serde(default)]
    measured_theta_mm: Option<[f64; 6]>,
    /// Joint-state service (iceoryx2 publish-subscribe, payload `motiongen.ActuatorState`) to
    /// read the measured actuator positions from at start-up; `{prefix}` is replaced by
    /// `[service] prefix`. When set, the start pose comes from one valid sample of it by forward
    /// kinematics and `motiongen run` refuses to start without one.
    #[serde(default)]
    joint_state_service: Option<String>,
    /// How long start-up waits for a valid joint-state sample at rest (docs/ABI.md
    /// "Joint-state service"), ms.
    #[serde(default = "d_joint_state_timeout")]
    joint_state_timeout_ms: u64,
}

fn d_joint_state_timeout() -> u64 {
    2000
}

/// Where the start pose comes from when a joint-state service is configured.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct JointStateSource {
    /// Full iceoryx2 service name (`{prefix}` already replaced).
    pub service: String,
    /// How long start-up waits for a valid sample at rest, ms.
    pub timeout_ms: u64,
}

/// Where the daemon's start comes from (`[initial] source`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum InitialSource {
    /// The robot's measured state (`joint_state_service`): the service configuration.
    JointState,
    /// The configured pose or joints: offline and explicitly simulated set-ups only.
    Static,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawController {
    k_p: f64,
    k_d: f64,
    k_v: f64,
    #[serde(default)]
    k_p_lim: f64,
    #[serde(default)]
    k_d_lim: f64,
    #[serde(default = "d_space")]
    space: String,
    #[serde(default = "d_thresh")]
    cond_threshold: f64,
    #[serde(default = "d_gscale")]
    gradient_scale: String,
    #[serde(default = "d_gradient")]
    gradient: String,
    #[serde(default = "d_dstart")]
    d_term_start: String,
    #[serde(default = "d_margin")]
    limit_margin: f64,
    #[serde(default = "d_true")]
    redundancy: bool,
}

fn d_space() -> String {
    "full".into()
}
fn d_thresh() -> f64 {
    1e3
}
fn d_gscale() -> String {
    "authors".into()
}
fn d_gradient() -> String {
    ControllerParams::default().gradient.name().into()
}
fn d_dstart() -> String {
    "current".into()
}
fn d_margin() -> f64 {
    0.98
}
fn d_true() -> bool {
    true
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawMotion {
    v_max_mm_s: f64,
    v_max_deg_s: f64,
    a_max_mm_s2: f64,
    a_max_deg_s2: f64,
    t_jerk_s: f64,
    jump_tolerance_mm: f64,
    jump_tolerance_deg: f64,
    gimbal_margin_deg: f64,
    /// "reject" (default) or "blend" (`motion::JumpPolicy`).
    #[serde(default = "d_on_jump")]
    on_jump: String,
    /// Stream delay (jitter buffer) in ms; 0 (default): a sample is played when it arrives.
    #[serde(default)]
    stream_delay_ms: u32,
}

fn d_on_jump() -> String {
    "reject".into()
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLogging {
    /// tracing filter, e.g. "info" or "motiongen=debug".
    #[serde(default = "d_level")]
    level: String,
}

fn d_level() -> String {
    "info".into()
}

/// `[jobs]`: the path-job planner's bounds (docs/ABI.md "Path jobs").
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawJobs {
    /// Longest planning time of one job, ms (default and maximum
    /// `motiongen_ipc::MAX_JOB_PLANNING_MS`).
    #[serde(default)]
    max_planning_time_ms: Option<u64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawApp {
    robot: RawRobot,
    initial: RawInitial,
    controller: RawController,
    motion: RawMotion,
    #[serde(default)]
    logging: Option<RawLogging>,
    #[serde(default)]
    jobs: Option<RawJobs>,
    service: RawService,
    #[serde(rename = "loop")]
    loop_: Option<RawLoop>,
    rt: Option<RawRt>,
    telemetry: Option<RawTelemetry>,
}

/// The validated configuration.
pub struct AppConfig {
    /// Where it was read from.
    pub path: PathBuf,
    /// The robot.
    pub robot: RobotSpec,
    /// The robot the daemon drives.
    pub model: DaemonModel,
    /// Motion-layer parameters.
    pub motion: MotionParams,
    /// Measured actuator positions to start from (m), if configured.
    pub measured_theta_m: Option<Vector6<f64>>,
    /// Joint-state service to start from: `Some` exactly when `[initial] source` is
    /// `joint_state` (then it takes precedence over `measured_theta_m`).
    pub joint_state: Option<JointStateSource>,
    /// `[initial] source`.
    pub initial_source: InitialSource,
    /// A `joint_state_service` that `source = "static"` leaves unread (for a warning at run;
    /// `{prefix}` replaced).
    pub unused_joint_state_service: Option<String>,
    /// The daemon's own settings.
    pub daemon: DaemonConfig,
    /// Log filter.
    pub log_level: String,
    /// Longest planning time of one path job, ms (`[jobs] max_planning_time_ms`).
    pub job_max_planning_ms: u32,
}

/// The robot the daemon drives, with what its motion layer starts from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum DaemonModel {
    /// A 6-UPS hexapod (36 joints, the paper's robot).
    Hexapod(HexapodModel),
    /// A 6R arm and its start joints `[initial] joints_deg` (rad).
    Arm {
        /// The arm.
        model: SerialModel,
        /// Start joints, rad.
        q0_rad: Vector6<f64>,
    },
}

impl AppConfig {
    /// The hexapod of a hexapod config; an error naming the config for an arm (for the
    /// hexapod-only tools: scenario streams, simulate, plan and map, benchmarks).
    pub fn hexapod(&self) -> Result<&HexapodModel, String> {
        match &self.model {
            DaemonModel::Hexapod(m) => Ok(m),
            DaemonModel::Arm { .. } => Err(format!(
                "{}: robot '{}' is a {}; this needs a {}",
                self.path.display(),
                self.robot.name,
                <SerialModel as PointingModel<6>>::KIND,
                <HexapodModel as PointingModel<36>>::KIND,
            )),
        }
    }
}

/// Line (1-based) of `key = ` inside `[table]` of `text`, for error messages: the table's
/// header line where the key is absent (a missing field), 0 if the table is absent too.
fn locate(text: &str, table: &str, key: &str) -> usize {
    let mut in_table = table.is_empty();
    let mut header = 0;
    for (i, line) in text.lines().enumerate() {
        let t = line.trim();
        if t.starts_with('[') {
            in_table = t.trim_matches(|c| c == '[' || c == ']').trim() == table;
            if in_table {
                header = i + 1;
            }
            continue;
        }
        if in_table {
            if let Some((k, _)) = t.split_once('=') {
                if k.trim() == key {
                    return i + 1;
                }
            }
        }
    }
    header
}

fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1;
    (line, column)
}

/// Parse and validate a config text. `robot_text` supplies the robot file's text for a given
/// resolved path (so the embedded default can run without files).
pub fn parse(
    text: &str,
    path: &Path,
    robot_text: &dyn Fn(&Path) -> Result<String, String>,
) -> Result<AppConfig, String> {
    let file = path.display().to_string();
    let raw: RawApp = toml::from_str(text).map_err(|e| {
        let (l, c) = e.span().map_or((0, 0), |s| line_col(text, s.start));
        match e
            .span()
            .and_then(|s| motiongen_kinematics::config::toml_field_at(text, s.start))
        {
            Some(f) => format!("{file}:{l}:{c}: field '{f}': {}", e.message().trim()),
            None => format!("{file}:{l}:{c}: {}", e.message().trim()),
        }
    })?;
    let err = |table: &str, key: &str, msg: String| {
        format!(
            "{file}:{}: field '{table}.{key}': {msg}",
            locate(text, table, key)
        )
    };
    // Robot.
    let robot_path = path
        .parent()
        .unwrap_or(Path::new("."))
        .join(&raw.robot.file);
    let rtext = robot_text(&robot_path).map_err(|e| err("robot", "file", e))?;
    let robot = parse_robot_in(
        &rtext,
        &robot_path.display().to_string(),
        robot_path.parent(),
    )
    .map_err(|e| e.to_string())?;
    // Controller.
    let c = &raw.controller;
    for (k, v) in [
        ("k_p", c.k_p),
        ("k_d", c.k_d),
        ("k_v", c.k_v),
        ("k_p_lim", c.k_p_lim),
        ("k_d_lim", c.k_d_lim),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(err(
                "controller",
                k,
                format!("must be finite and >= 0 (got {v})"),
            ));
        }
    }
    let space = match c.space.as_str() {
        "full" => NullspaceSpace::FullJoint,
        "actuator" => NullspaceSpace::Actuator,
        "auto" => NullspaceSpace::Auto {
            cond_threshold: c.cond_threshold,
        },
        o => {
            return Err(err(
                "controller",
                "space",
                format!("expected full|actuator|auto, got '{o}'"),
            ))
        }
    };
    let gradient_scale = match c.gradient_scale.as_str() {
        "authors" => GradientScale::Authors,
        "minimum_norm" => GradientScale::MinimumNorm,
        o => {
            return Err(err(
                "controller",
                "gradient_scale",
                format!("expected authors|minimum_norm, got '{o}'"),
            ))
        }
    };
    let gradient = GradientMethod::from_name(&c.gradient).ok_or_else(|| {
        err(
            "controller",
            "gradient",
            format!("expected quotient|analytic, got '{}'", c.gradient),
        )
    })?;
    let d_term_start = match c.d_term_start.as_str() {
        "zero" => DTermStart::Zero,
        "current" => DTermStart::Current,
        o => {
            return Err(err(
                "controller",
                "d_term_start",
                format!("expected zero|current, got '{o}'"),
            ))
        }
    };
    if !(c.limit_margin > 0.0 && c.limit_margin <= 1.0) {
        return Err(err(
            "controller",
            "limit_margin",
            format!("must be in (0, 1] (got {})", c.limit_margin),
        ));
    }
    let mut daemon = motiongen_daemon::config::validate(
        RawDaemonConfig {
            service: raw.service,
            loop_: raw.loop_,
            rt: raw.rt,
            telemetry: raw.telemetry,
        },
        path,
    )
    .map_err(|e| {
        // Add the line of the field the daemon crate names.
        let s = e.to_string();
        if let motiongen_daemon::config::ConfigError::Invalid { field, .. } = &e {
            if let Some((t, k)) = field.split_once('.') {
                return s.replacen(
                    &format!("{file}:"),
                    &format!("{file}:{}:", locate(text, t, k)),
                    1,
                );
            }
        }
        s
    })?;
    let controller = ControllerParams {
        dt_s: daemon.loop_.period_ns as f64 * 1e-9,
        k_p: c.k_p,
        k_d: c.k_d,
        k_v: c.k_v,
        k_p_lim: c.k_p_lim,
        k_d_lim: c.k_d_lim,
        space,
        gradient_scale,
        gradient,
        d_term_start,
        limit_margin: c.limit_margin,
        redundancy_enabled: c.redundancy,
        ..Default::default()
    };
    controller
        .validate()
        .map_err(|e| err("controller", "k_p", e.describe().into()))?;
    // Motion.
    let m = &raw.motion;
    for (k, v) in [
        ("v_max_mm_s", m.v_max_mm_s),
        ("v_max_deg_s", m.v_max_deg_s),
        ("a_max_mm_s2", m.a_max_mm_s2),
        ("a_max_deg_s2", m.a_max_deg_s2),
        ("t_jerk_s", m.t_jerk_s),
        ("jump_tolerance_mm", m.jump_tolerance_mm),
        ("jump_tolerance_deg", m.jump_tolerance_deg),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(err(
                "motion",
                k,
                format!("must be finite and > 0 (got {v})"),
            ));
        }
    }
    if !(m.gimbal_margin_deg > 0.0 && m.gimbal_margin_deg < 45.0) {
        return Err(err(
            "motion",
            "gimbal_margin_deg",
            format!("must be in (0, 45) (got {})", m.gimbal_margin_deg),
        ));
    }
    let (v, w) = (m.v_max_mm_s * 1e-3, m.v_max_deg_s * DEG);
    let (a, al) = (m.a_max_mm_s2 * 1e-3, m.a_max_deg_s2 * DEG);
    let (jt, jr) = (m.jump_tolerance_mm * 1e-3, m.jump_tolerance_deg * DEG);
    // A stop from the task's v_max must fit the gate's brake budget (motiongen_motion's
    // brake.rs: a command is published only with its brake to rest verified, at most
    // BRAKE_SAMPLES_PER_CYCLE samples; 4 kept for the ramp's last samples).
    let brake_s = f64::from(motiongen_motion::BRAKE_SAMPLES_PER_CYCLE - 4)
        * daemon.loop_.period_ns as f64
        * 1e-9;
    for (k, v_max, a_max, unit) in [
        ("a_max_mm_s2", m.v_max_mm_s, m.a_max_mm_s2, "mm/s^2"),
        ("a_max_deg_s2", m.v_max_deg_s, m.a_max_deg_s2, "deg/s^2"),
    ] {
        if v_max / a_max > brake_s {
            return Err(err(
                "motion",
                k,
                format!(
                    "a stop from v_max takes {:.0} ms at {a_max} {unit}: it must fit the brake the gate verifies, {:.0} ms (a_max >= {:.0} {unit} at this v_max and loop period)",
                    1e3 * v_max / a_max,
                    1e3 * brake_s,
                    (v_max / brake_s).ceil()
                ),
            ));
        }
    }
    // The stream delay in whole loop periods, kept well inside the stream ring.
    let period_ns = daemon.loop_.period_ns.max(1);
    let delay_ns = u64::from(m.stream_delay_ms) * 1_000_000;
    if m.stream_delay_ms > MAX_STREAM_DELAY_MS
        || delay_ns % period_ns != 0
        || delay_ns / period_ns > MAX_STREAM_DELAY_SAMPLES
    {
        return Err(err(
            "motion",
            "stream_delay_ms",
            format!(
                "must be a whole number of loop periods, at most {MAX_STREAM_DELAY_MS} ms and {MAX_STREAM_DELAY_SAMPLES} periods (got {} ms, period {} us)",
                m.stream_delay_ms,
                period_ns / 1000
            ),
        ));
    }
    let stream_delay_samples = (delay_ns / period_ns) as u32;
    // Initial pose.
    let ini = &raw.initial;
    let (model, initial_x) = match &robot.model {
        RobotModel::Hexapod(model) => {
            if ini.joints_deg.is_some() {
                return Err(err(
                    "initial",
                    "joints_deg",
                    "a hexapod starts from pose_mm_deg and phi_z_deg (joints_deg is for arms)"
                        .into(),
                ));
            }
            let p = ini.pose_mm_deg.ok_or_else(|| {
                err(
                    "initial",
                    "pose_mm_deg",
                    "required for a hexapod (x_mm, y_mm, z_mm, phix_deg, phiy_deg)".into(),
                )
            })?;
            let phi_z_deg = ini
                .phi_z_deg
                .ok_or_else(|| err("initial", "phi_z_deg", "required for a hexapod".into()))?;
            if p.iter().any(|v| !v.is_finite()) || !phi_z_deg.is_finite() {
                return Err(err(
                    "initial",
                    "pose_mm_deg",
                    "values must be finite".into(),
                ));
            }
            if p[4].abs() > 90.0 - m.gimbal_margin_deg {
                return Err(err(
                    "initial",
                    "pose_mm_deg",
                    "phi_y within the gimbal-lock margin".into(),
                ));
            }
            let initial_x = Vector6::new(
                p[0] * 1e-3,
                p[1] * 1e-3,
                p[2] * 1e-3,
                p[3] * DEG,
                p[4] * DEG,
                phi_z_deg * DEG,
            );
            let pose = model
                .ik(&initial_x)
                .map_err(|e| err("initial", "pose_mm_deg", format!("unreachable: {e}")))?;
            let lim = model.joint_limits();
            if (0..36).any(|i| pose.q[i] < lim.q_min[i] || pose.q[i] > lim.q_max[i]) {
                return Err(err(
                    "initial",
                    "pose_mm_deg",
                    "unreachable: a leg stroke is outside its limits at this pose and phi_z".into(),
                ));
            }
            (DaemonModel::Hexapod(*model), initial_x)
        }
        RobotModel::Serial(model) => {
            for (k, given) in [
                ("pose_mm_deg", ini.pose_mm_deg.is_some()),
                ("phi_z_deg", ini.phi_z_deg.is_some()),
                ("measured_theta_mm", ini.measured_theta_mm.is_some()),
            ] {
                if given {
                    return Err(err(
                        "initial",
                        k,
                        "an arm starts from joints_deg (its pose is their forward kinematics)"
                            .into(),
                    ));
                }
            }
            let qd = ini.joints_deg.ok_or_else(|| {
                err(
                    "initial",
                    "joints_deg",
                    "required for an arm (6 joint angles, deg, base to tip)".into(),
                )
            })?;
            if qd.iter().any(|v| !v.is_finite()) {
                return Err(err("initial", "joints_deg", "values must be finite".into()));
            }
            let q0 = Vector6::from_fn(|i, _| qd[i] * DEG);
            if !model.q_inside_limits(&q0) {
                return Err(err(
                    "initial",
                    "joints_deg",
                    "a joint is outside its position limits".into(),
                ));
            }
            let x0 = model.fk_x(&q0);
            if x0[4].abs() > 90.0 * DEG - m.gimbal_margin_deg * DEG {
                return Err(err(
                    "initial",
                    "joints_deg",
                    "the tool's phi_y is within the gimbal-lock margin at these joints".into(),
                ));
            }
            match model.jacobian_x(&q0) {
                Ok(j) if motiongen_kinematics::criteria::cond6(&j) < 1e6 => {}
                _ => {
                    return Err(err(
                        "initial",
                        "joints_deg",
                        "the arm is singular at these joints (cond(J_x) >= 1e6)".into(),
                    ))
                }
            }
            (
                DaemonModel::Arm {
                    model: *model,
                    q0_rad: q0,
                },
                x0,
            )
        }
    };
    let measured_theta_m = raw
        .initial
        .measured_theta_mm
        .map(|t| Vector6::from_fn(|i, _| t[i] * 1e-3));
    if let Some(t) = raw.initial.measured_theta_mm {
        if t.iter().any(|v| !v.is_finite()) {
            return Err(err(
                "initial",
                "measured_theta_mm",
                "values must be finite".into(),
            ));
        }
    }
    let initial_source = match raw.initial.source.as_deref() {
        None | Some("joint_state") => InitialSource::JointState,
        Some("static") => InitialSource::Static,
        Some(o) => {
            return Err(err(
                "initial",
                "source",
                format!("expected \"joint_state\" or \"static\", got \"{o}\""),
            ))
        }
    };
    let unused_joint_state_service = match initial_source {
        InitialSource::Static => raw
            .initial
            .joint_state_service
            .as_ref()
            .map(|n| n.replace("{prefix}", &daemon.service_prefix)),
        InitialSource::JointState => None,
    };
    let js_name = match initial_source {
        InitialSource::Static => None,
        InitialSource::JointState => Some(raw.initial.joint_state_service.as_ref().ok_or_else(|| {
            err(
                "initial",
                "joint_state_service",
                "required: the service starts only from the robot's measured state (e.g. \"{prefix}/actuator_state\", docs/ABI.md \"Joint-state service\"); set [initial] source = \"static\" only for offline and explicitly simulated set-ups".into(),
            )
        })?),
    };
    let joint_state = match js_name {
        None => None,
        Some(name) => {
            let service = name.replace("{prefix}", &daemon.service_prefix);
            if let Err(e) = iceoryx2::prelude::ServiceName::new(&service) {
                return Err(err(
                    "initial",
                    "joint_state_service",
                    format!("'{service}' is not a valid iceoryx2 service name ({e:?})"),
                ));
            }
            let t = raw.initial.joint_state_timeout_ms;
            if !(1..=600_000).contains(&t) {
                return Err(err(
                    "initial",
                    "joint_state_timeout_ms",
                    format!("must be in 1..=600000 (got {t})"),
                ));
            }
            Some(JointStateSource {
                service,
                timeout_ms: t,
            })
        }
    };
    let max_ms = motiongen_ipc::MAX_JOB_PLANNING_MS;
    let job_max_planning_ms = match raw.jobs.as_ref().and_then(|j| j.max_planning_time_ms) {
        None => max_ms,
        Some(t) if (10..=u64::from(max_ms)).contains(&t) => t as u32,
        Some(t) => {
            return Err(err(
                "jobs",
                "max_planning_time_ms",
                format!("must be in 10..={max_ms} (got {t})"),
            ))
        }
    };
    let on_jump = match m.on_jump.as_str() {
        "reject" => motiongen_motion::JumpPolicy::Reject,
        "blend" => motiongen_motion::JumpPolicy::Blend,
        other => {
            return Err(err(
                "motion",
                "on_jump",
                format!("must be \"reject\" or \"blend\" (got \"{other}\")"),
            ))
        }
    };
    let motion = MotionParams {
        controller,
        task_v_max: Vector5::new(v, v, v, w, w),
        task_a_max: Vector5::new(a, a, a, al, al),
        task_t_jerk_s: m.t_jerk_s,
        jump_tolerance: Vector5::new(jt, jt, jt, jr, jr),
        gimbal_margin_rad: m.gimbal_margin_deg * DEG,
        on_jump,
        stream_delay_samples,
        initial_x,
    };
    let info = match &model {
        DaemonModel::Hexapod(h) => robot_info(
            &robot.name,
            h,
            rtext.as_bytes(),
            &motion,
            daemon.loop_.period_ns,
        ),
        DaemonModel::Arm { model: a, .. } => arm_robot_info(
            &robot.name,
            a,
            rtext.as_bytes(),
            &motion,
            daemon.loop_.period_ns,
        ),
    };
    daemon.robot_info = Some(Box::new(info));
    Ok(AppConfig {
        path: path.to_path_buf(),
        robot,
        model,
        motion,
        measured_theta_m,
        joint_state,
        initial_source,
        unused_joint_state_service,
        daemon,
        log_level: raw.logging.map(|l| l.level).unwrap_or_else(d_level),
        job_max_planning_ms,
    })
}

/// Read a config file (robot path relative to it).
pub fn load(path: &Path) -> Result<AppConfig, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    parse(&text, path, &|p| {
        std::fs::read_to_string(p).map_err(|e| format!("{}: {e}", p.display()))
    })
}

/// Names of a 6-UPS leg's joints in `q` order (leg-major: `leg{i}_{name}`).
pub const HEXAPOD_LEG_JOINTS: [&str; 6] = ["u1", "u2", "stroke", "s1", "s2", "s3"];

/// What the daemon's robot-info service publishes for a hexapod: joint order, kinds and the
/// limits the output gate holds every command to (the model's, not the planner's margin), the
/// task limits of the motion layer, the robot file's hash and the daemon version.
pub fn robot_info(
    name: &str,
    model: &HexapodModel,
    robot_file: &[u8],
    motion: &MotionParams,
    period_ns: u64,
) -> motiongen_ipc::RobotInfo {
    use motiongen_ipc::{JointKind, RobotInfo, RobotKind};
    let mut info = info_base(
        RobotKind::Hexapod6Ups,
        &model.joint_limits(),
        robot_file,
        period_ns,
    );
    for leg in 0..6 {
        info.actuated_index[leg] = (6 * leg + 2) as u32;
        for (j, joint) in HEXAPOD_LEG_JOINTS.iter().enumerate() {
            let k = 6 * leg + j;
            info.joint_kind[k] = if j == 2 {
                JointKind::PRISMATIC
            } else if PointingModel::<HEX_NQ>::in_ball_joint(model, k) {
                // The ball joint's |ω| and |α| limits in each of its three entries (docs/ABI.md
                // "Ball joints").
                let (w, a) = PointingModel::<HEX_NQ>::ball_limits(model);
                info.qd_max[k] = w;
                info.qdd_max[k] = a;
                JointKind::BALL
            } else {
                JointKind::REVOLUTE
            };
            RobotInfo::put_name(&mut info.joint_names[k], &format!("leg{leg}_{joint}"));
        }
    }
    put_common(&mut info, name, motion);
    info
}

/// A robot info of `kind` with its joint count, the gate's per-joint limits `l`, the robot
/// file's hash and the period (joint names, kinds and actuated indices are the caller's).
fn info_base<const N: usize>(
    kind: motiongen_ipc::RobotKind,
    l: &motiongen_kinematics::pointing::JointLimitArrays<N>,
    robot_file: &[u8],
    period_ns: u64,
) -> motiongen_ipc::RobotInfo {
    let mut info = motiongen_ipc::RobotInfo::EMPTY;
    info.kind = kind as u32;
    info.n_joints = N as u32;
    info.n_actuated = 6;
    info.robot_file_hash = motiongen_ipc::fnv1a64(robot_file);
    info.period_ns = period_ns;
    info.q_min[..N].copy_from_slice(&l.q_min);
    info.q_max[..N].copy_from_slice(&l.q_max);
    info.qd_max[..N].copy_from_slice(&l.qd_max);
    info.qdd_max[..N].copy_from_slice(&l.qdd_max);
    info
}

/// The robot name, daemon version and the motion layer's task limits of a robot info.
fn put_common(info: &mut motiongen_ipc::RobotInfo, name: &str, motion: &MotionParams) {
    use motiongen_ipc::RobotInfo;
    for i in 0..5 {
        info.task_v_max[i] = motion.task_v_max[i];
        info.task_a_max[i] = motion.task_a_max[i];
        info.jump_tolerance[i] = motion.jump_tolerance[i];
    }
    RobotInfo::put_name(&mut info.robot_name, name);
    RobotInfo::put_name(&mut info.daemon_version, env!("CARGO_PKG_VERSION"));
}

/// What the robot-info service publishes for a 6R arm: 6 revolute joints base to tip
/// (`joint1` … `joint6`), all actuated (θ = q), the gate's limits, task limits, hash, version.
pub fn arm_robot_info(
    name: &str,
    model: &SerialModel,
    robot_file: &[u8],
    motion: &MotionParams,
    period_ns: u64,
) -> motiongen_ipc::RobotInfo {
    use motiongen_ipc::{JointKind, RobotInfo, RobotKind};
    let mut info = info_base(
        RobotKind::Serial6R,
        &model.limits_of(),
        robot_file,
        period_ns,
    );
    for j in 0..6 {
        info.actuated_index[j] = j as u32;
        info.joint_kind[j] = JointKind::REVOLUTE;
        RobotInfo::put_name(&mut info.joint_names[j], &format!("joint{}", j + 1));
    }
    put_common(&mut info, name, motion);
    info
}
