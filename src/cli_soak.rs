//! `motiongen soak`: the fault-injection soak of issue 6 (docs/faults.md).
//!
//! One seeded generator of setpoint streams — valid (samples of the Sec. 6.2 milling path,
//! generated target approaches, hold/stop), borderline (near the stroke limits, near the
//! gimbal-lock margin of φy, at a type-II singularity, task velocity/acceleration just over the
//! limits) and malformed (NaN/Inf anywhere, huge values, unknown modes, wrong ABI, repeated or
//! backward sequences, jumps), mixed with stream jitter, stalls and silences — and one checker
//! of the output invariant: every command is finite, inside the q, q̇ and q̈ limits, on the
//! constraint manifold (Φ(q, x) = 0, φz included) and carries a strictly increasing sequence.
//!
//! Two drivers share them:
//! - [`fuzz`] drives [`MotionController`] directly, without IPC, through [`FakeLoop`], a copy of
//!   the daemon loop's intake rules (ABI/mode/finiteness/sequence check via
//!   [`motiongen_daemon::rt_loop::validate`], stale timeout → `controlled_stop`, shutdown stop).
//!   It also feeds malformed setpoints straight to `step` (past the loop's checks) and injects
//!   perturbations of the controller state. `tests/faults_fuzz.rs` runs it at CI size.
//! - [`soak_daemon`] runs the real daemon (`motiongen run`) and client processes that stream the
//!   same generator through iceoryx2; the clients are killed (SIGKILL) and restarted at random.
//!   A monitor checks every command it receives, that the daemon never stops and that its
//!   counters account for every cycle; the run ends with SIGTERM (controlled stop, exit 0).
//!
//! Cold code: this is a test tool, it allocates freely.

use crate::app_config::{self, AppConfig, DEFAULT_CONFIG, DEFAULT_ROBOT};
use crate::cli_daemon::DEMO_SCENARIO;
use motiongen_motion::{codes, InjectedFault, MotionController, MotionEvents};
use motiongen_client::Client;
use motiongen_control::scenario::{parse_scenario, TaskTrajectory};
use motiongen_daemon::clock::{monotonic_ns, sleep_until_ns};
use motiongen_daemon::events::RejectReason;
use motiongen_daemon::rt_loop::{validate, MAX_DRAIN};
use motiongen_daemon::{CycleController, CycleInfo};
use motiongen_ipc::messages::{
    DaemonState, DaemonStatus, JointCommand, SetpointMode, TaskSetpoint, ABI_VERSION,
};
use motiongen_kinematics::hexapod::{HexapodModel, JointLimitArrays, Vector36, NQ};
use nalgebra::{Vector5, Vector6};
use serde_json::json;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

const DEG: f64 = std::f64::consts::PI / 180.0;

/// The Sec. 6.1 hexapod (the robot of the type-II-singular start, Sec. 6.1.2).
pub const SEC61_ROBOT: &str = include_str!("../config/robots/hexapod_icinco2021.toml");

/// Environment variable that makes `motiongen soak` act as a soak client (the child processes of
/// [`soak_daemon`]): value `prefix,seed`.
pub const CLIENT_ENV: &str = "MOTIONGEN_SOAK_CLIENT";

// ---------------------------------------------------------------------------------------------
// Random numbers (splitmix64: small, seedable, no dependency)
// ---------------------------------------------------------------------------------------------

/// A seeded pseudo-random generator (splitmix64).
#[derive(Clone, Debug)]
pub struct Rng(u64);

impl Rng {
    /// From a seed.
    pub fn new(seed: u64) -> Self {
        Self(seed ^ 0x5DEE_CE66_D1CE_4E5B)
    }
    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Uniform in [a, b).
    pub fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.unit()
    }
    /// Uniform integer in [0, n).
    pub fn below(&mut self, n: u64) -> u64 {
        self.next_u64() % n.max(1)
    }
    /// Uniform integer in [a, b].
    pub fn between(&mut self, a: u64, b: u64) -> u64 {
        a + self.below(b - a + 1)
    }
    /// true with probability p.
    pub fn chance(&mut self, p: f64) -> bool {
        self.unit() < p
    }
    /// ±1.
    pub fn sign(&mut self) -> f64 {
        if self.chance(0.5) {
            1.0
        } else {
            -1.0
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Worlds: robot, start pose and gains
// ---------------------------------------------------------------------------------------------

/// A robot/configuration the fuzz runs in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum World {
    /// The shipped `config/motiongen.toml`: Sec. 6.2 hexapod, set-2 gains, full joint space.
    Milling,
    /// Same robot, set-1 gains, joint-limit potential gains, `auto` space, D term from zero
    /// (the authors' first-sample kick), start φz = −30°.
    MillingAltGains,
    /// Sec. 6.1 hexapod started in the type-II singular pose of Sec. 6.1.2 (φz = 33.8°,
    /// cond 1.8e5), set-1 gains: the nullspace motion leaves the singularity.
    Singular,
    /// The same start with the redundancy switched off: φz stays at the singular value.
    SingularFixedPhiZ,
}

impl World {
    /// The order blocks of the fuzz cycle through.
    pub const ROTATION: [World; 6] = [
        World::Milling,
        World::MillingAltGains,
        World::Singular,
        World::SingularFixedPhiZ,
        World::Milling,
        World::Milling,
    ];

    /// Short name.
    pub fn name(self) -> &'static str {
        match self {
            World::Milling => "milling",
            World::MillingAltGains => "milling-alt-gains",
            World::Singular => "singular-start",
            World::SingularFixedPhiZ => "singular-fixed-phi-z",
        }
    }

    /// The config text and robot text of this world.
    pub fn texts(self) -> (String, &'static str) {
        let mut t = DEFAULT_CONFIG.to_string();
        let mut set = |tab: &str, k: &str, v: &str| t = set_key(&t, tab, k, v);
        set("logging", "level", "\"warn\"");
        match self {
            World::Milling => {}
            World::MillingAltGains => {
                set("controller", "k_p", "0.05");
                set("controller", "k_d", "0.01");
                set("controller", "k_v", "0.03");
                set("controller", "k_p_lim", "0.2");
                set("controller", "k_d_lim", "0.05");
                set("controller", "space", "\"auto\"");
                set("controller", "d_term_start", "\"zero\"");
                set("initial", "phi_z_deg", "-30.0");
                set("motion", "on_jump", "\"blend\"");
            }
            World::Singular | World::SingularFixedPhiZ => {
                set("initial", "pose_mm_deg", "[50.0, 30.0, 600.0, 30.0, -30.0]");
                set("initial", "phi_z_deg", "33.8");
                set("controller", "k_p", "0.05");
                set("controller", "k_d", "0.01");
                set("controller", "k_v", "0.03");
                set("controller", "d_term_start", "\"zero\"");
                if self == World::SingularFixedPhiZ {
                    set("controller", "redundancy", "false");
                }
            }
        }
        let robot = match self {
            World::Milling | World::MillingAltGains => DEFAULT_ROBOT,
            World::Singular | World::SingularFixedPhiZ => SEC61_ROBOT,
        };
        (t, robot)
    }

    /// Parsed and validated config of this world.
    pub fn config(self) -> Result<AppConfig, String> {
        let (text, robot) = self.texts();
        app_config::parse(&text, Path::new("soak/motiongen.toml"), &|_| {
            Ok(robot.to_string())
        })
    }

    fn envelope(self) -> (Vector5<f64>, Vector5<f64>) {
        match self {
            World::Milling | World::MillingAltGains => (
                Vector5::new(0.075, -0.06, 0.70, 0.0, 0.0),
                Vector5::new(0.125, 0.10, 0.05, 45.0 * DEG, 45.0 * DEG),
            ),
            World::Singular | World::SingularFixedPhiZ => (
                Vector5::new(0.05, 0.03, 0.60, 30.0 * DEG, -30.0 * DEG),
                Vector5::new(0.05, 0.05, 0.04, 15.0 * DEG, 15.0 * DEG),
            ),
        }
    }
}

/// Replace `key = value` inside `[table]` of a TOML text (one key per line).
pub fn set_key(text: &str, table: &str, key: &str, value: &str) -> String {
    let mut out = String::with_capacity(text.len() + 32);
    let mut in_table = false;
    for line in text.lines() {
        let t = line.trim();
        if t.starts_with('[') {
            in_table = t.trim_matches(|c| c == '[' || c == ']').trim() == table;
        }
        let is_key = in_table
            && t.split_once('=')
                .map(|(k, _)| k.trim() == key)
                .unwrap_or(false);
        if is_key {
            out.push_str(&format!("{key} = {value}\n"));
        } else {
            out.push_str(line);
            out.push('\n');
        }
    }
    out
}

// ---------------------------------------------------------------------------------------------
// The invariant
// ---------------------------------------------------------------------------------------------

/// Counts of the output checks (all violation counts must stay 0).
#[derive(Clone, Debug, Default)]
pub struct InvariantStats {
    /// Commands checked.
    pub commands: u64,
    /// Commands with a NaN/Inf in q, q̇, q̈, θ, θ̇, θ̈, x or h, or a wrong joint count.
    pub non_finite: u64,
    /// Commands with a joint outside its q, q̇ or q̈ limit.
    pub outside_limits: u64,
    /// Commands off the constraint manifold (|Φ(q, x)|∞ > 1e-9) or with θ ≠ q of the legs.
    pub off_manifold: u64,
    /// Sequence numbers not strictly increasing.
    pub sequence_errors: u64,
    /// Largest |Φ(q, x)|∞ seen.
    pub max_residual: f64,
    /// Largest max_i |q̇_i|/q̇_max,i and |q̈_i|/q̈_max,i seen.
    pub max_qd_ratio: f64,
    /// See `max_qd_ratio`.
    pub max_qdd_ratio: f64,
    /// Between consecutive commands: largest max_i |Δq_i|/(q̇_max,i·dt) (finite-difference
    /// velocity over its limit).
    pub max_step_velocity_ratio: f64,
    /// Largest max_i |Δq̇_i|/(q̈_max,i·dt) (finite-difference acceleration over its limit).
    pub max_step_acceleration_ratio: f64,
    /// Consecutive pairs whose finite-difference velocity exceeds the q̇ limit.
    pub step_velocity_over: u64,
    /// Consecutive pairs whose finite-difference acceleration exceeds the q̈ limit by > 1 %.
    pub step_acceleration_over: u64,
    /// Commands per status code (index = code; ≥ 63 in the last slot).
    pub status: Vec<u64>,
    /// The first violation, described.
    pub first_violation: Option<String>,
    /// The largest finite-difference velocity and acceleration steps, described.
    pub worst_steps: Vec<String>,
}

/// Checks every command of one controller's output stream.
pub struct Invariant {
    model: HexapodModel,
    lim: JointLimitArrays<NQ>,
    dt_s: f64,
    prev: Option<JointCommand>,
    /// The statistics.
    pub s: InvariantStats,
}

fn wrap_pi(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    a - t * (a / t).round()
}

impl Invariant {
    /// For `model` at sample time `dt_s`.
    pub fn new(model: &HexapodModel, dt_s: f64) -> Self {
        Self {
            model: *model,
            lim: model.joint_limits(),
            dt_s,
            prev: None,
            s: InvariantStats {
                status: vec![0; 64],
                ..Default::default()
            },
        }
    }

    /// Forget the previous command (a new stream of commands, e.g. after a daemon restart).
    pub fn restart(&mut self) {
        self.prev = None;
    }

    fn violation(&mut self, c: &JointCommand, what: String) {
        if self.s.first_violation.is_none() {
            self.s.first_violation = Some(format!(
                "command {} (cycle {}, status {}, state {}): {what}",
                c.sequence, c.cycle, c.status, c.daemon_state
            ));
        }
    }

    /// Check one command. Returns false on a violation.
    pub fn check(&mut self, c: &JointCommand) -> bool {
        let s = &mut self.s;
        s.commands += 1;
        s.status[(c.status as usize).min(63)] += 1;
        let mut ok = true;
        if let Some(p) = &self.prev {
            if c.sequence <= p.sequence {
                s.sequence_errors += 1;
                ok = false;
                let m = format!("sequence {} after {}", c.sequence, p.sequence);
                self.violation(c, m);
            }
        }
        let s = &mut self.s;
        let finite =
            c.q.iter()
                .chain(&c.qd)
                .chain(&c.qdd)
                .chain(&c.theta)
                .chain(&c.thetad)
                .chain(&c.thetadd)
                .chain(&c.x)
                .all(|v| v.is_finite())
                && c.h.is_finite()
                && c.n_joints as usize == NQ
                && c.n_actuated == 6;
        if !finite {
            s.non_finite += 1;
            self.violation(c, "not finite (or wrong joint count)".into());
            self.prev = Some(*c);
            return false;
        }
        let l = self.lim;
        let mut worst = String::new();
        for i in 0..NQ {
            let rq = c.qd[i].abs() / l.qd_max[i];
            let ra = c.qdd[i].abs() / l.qdd_max[i];
            s.max_qd_ratio = s.max_qd_ratio.max(rq);
            s.max_qdd_ratio = s.max_qdd_ratio.max(ra);
            if c.q[i] < l.q_min[i] || c.q[i] > l.q_max[i] || rq > 1.0 + 1e-9 || ra > 1.0 + 1e-9 {
                worst = format!(
                    "joint {i}: q {} in [{}, {}], |qd|/max {rq}, |qdd|/max {ra}",
                    c.q[i], l.q_min[i], l.q_max[i]
                );
            }
        }
        if !worst.is_empty() {
            s.outside_limits += 1;
            ok = false;
            self.violation(c, worst);
        }
        let s = &mut self.s;
        let q = Vector36::from_column_slice(&c.q);
        let x = Vector6::from_column_slice(&c.x);
        let res = self.model.phi(&q, &x).amax();
        let theta_ok = (0..6).all(|i| {
            c.theta[i] == c.q[6 * i + 2]
                && c.thetad[i] == c.qd[6 * i + 2]
                && c.thetadd[i] == c.qdd[6 * i + 2]
        });
        s.max_residual = s.max_residual.max(res);
        if res.is_nan() || res > 1e-9 || !theta_ok {
            s.off_manifold += 1;
            ok = false;
            self.violation(
                c,
                format!("constraint residual {res:.3e}, theta consistent {theta_ok}"),
            );
        }
        if let Some(p) = self.prev {
            let s = &mut self.s;
            let dt = self.dt_s;
            let (mut rv, mut ra) = (0.0f64, 0.0f64);
            for i in 0..NQ {
                let dq = if i % 6 == 2 {
                    c.q[i] - p.q[i]
                } else {
                    wrap_pi(c.q[i] - p.q[i])
                };
                rv = rv.max(dq.abs() / (l.qd_max[i] * dt));
                ra = ra.max((c.qd[i] - p.qd[i]).abs() / (l.qdd_max[i] * dt));
            }
            if rv > 1.0 && rv > s.max_step_velocity_ratio
                || ra > 1.01 && ra > s.max_step_acceleration_ratio
            {
                if s.worst_steps.len() >= 8 {
                    s.worst_steps.remove(0);
                }
                s.worst_steps.push(format!(
                    "cycle {} status {} (previous {}) state {}: |dq|/(qd_max dt) {rv:.3}, |dqd|/(qdd_max dt) {ra:.3}",
                    c.cycle, c.status, p.status, c.daemon_state
                ));
            }
            s.max_step_velocity_ratio = s.max_step_velocity_ratio.max(rv);
            s.max_step_acceleration_ratio = s.max_step_acceleration_ratio.max(ra);
            s.step_velocity_over += (rv > 1.0) as u64;
            s.step_acceleration_over += (ra > 1.01) as u64;
        }
        self.prev = Some(*c);
        ok
    }

    /// Number of violations of the invariant.
    pub fn violations(&self) -> u64 {
        self.s.non_finite + self.s.outside_limits + self.s.off_manifold + self.s.sequence_errors
    }
}

// ---------------------------------------------------------------------------------------------
// The loop's intake rules, without IPC
// ---------------------------------------------------------------------------------------------

/// Counters of [`FakeLoop`] (the same identities as the daemon's).
#[derive(Clone, Debug, Default)]
pub struct LoopCounters {
    /// Cycles run.
    pub cycles: u64,
    /// `step` calls.
    pub steps: u64,
    /// `controlled_stop` calls.
    pub stops: u64,
    /// Setpoints accepted.
    pub accepted: u64,
    /// Valid setpoints superseded by a newer one in the same cycle.
    pub superseded: u64,
    /// Rejected: ABI version.
    pub rejected_abi: u64,
    /// Rejected: sequence repeated or going back.
    pub rejected_sequence: u64,
    /// Rejected: unknown mode.
    pub rejected_mode: u64,
    /// Rejected: not finite.
    pub rejected_non_finite: u64,
    /// Stale-stream events.
    pub stale_events: u64,
    /// Malformed setpoints handed straight to `step`, past the loop's checks.
    pub bypassed: u64,
}

/// The daemon loop's per-cycle logic (`crates/daemon/src/rt_loop.rs`) without clock and IPC:
/// drain and validate, state machine (idle/tracking/stale/shutting down), one controller call,
/// header. Kept in step with `rt_loop::run` by hand; the intake check itself is the loop's
/// own [`validate`].
pub struct FakeLoop {
    /// Loop state.
    pub state: DaemonState,
    floor: u64,
    last_accepted: u64,
    last_accept_cycle: u64,
    timeout_cycles: u64,
    period_ns: u64,
    cmd_sequence: u64,
    /// Counters.
    pub c: LoopCounters,
}

impl FakeLoop {
    /// With the setpoint timeout in cycles and the period.
    pub fn new(timeout_cycles: u64, period_ns: u64) -> Self {
        Self {
            state: DaemonState::Idle,
            floor: 0,
            last_accepted: 0,
            last_accept_cycle: 0,
            timeout_cycles,
            period_ns,
            cmd_sequence: 0,
            c: LoopCounters::default(),
        }
    }

    /// One cycle: `msgs` arrived since the last one (oldest first); `bypass`, if the loop is
    /// tracking, is handed to `step` instead of the accepted setpoint. Returns
    /// (status code, at rest) — `at_rest` only meaningful for stop cycles.
    pub fn cycle<C: CycleController>(
        &mut self,
        ctl: &mut C,
        msgs: &[TaskSetpoint],
        bypass: Option<&TaskSetpoint>,
        shutdown: bool,
        cmd: &mut JointCommand,
    ) -> (u32, bool) {
        let mut newest: Option<TaskSetpoint> = None;
        for sp in msgs.iter().take(MAX_DRAIN) {
            let floor = newest.map_or(self.floor, |n| n.sequence);
            match validate(sp, floor) {
                Ok(()) => {
                    if newest.is_some() {
                        self.c.superseded += 1;
                    }
                    newest = Some(*sp);
                }
                Err(RejectReason::AbiVersion) => self.c.rejected_abi += 1,
                Err(RejectReason::Sequence) => self.c.rejected_sequence += 1,
                Err(RejectReason::Mode) => self.c.rejected_mode += 1,
                Err(RejectReason::NonFinite) => self.c.rejected_non_finite += 1,
            }
        }
        let cycle = self.c.cycles;
        if shutdown {
            self.state = DaemonState::ShuttingDown;
        }
        let mut accepted = None;
        if self.state != DaemonState::ShuttingDown {
            if let Some(sp) = newest {
                self.floor = sp.sequence;
                self.last_accepted = sp.sequence;
                self.last_accept_cycle = cycle;
                self.c.accepted += 1;
                self.state = DaemonState::Tracking;
                accepted = Some(sp);
            } else if self.state == DaemonState::Tracking
                && cycle - self.last_accept_cycle > self.timeout_cycles
            {
                self.state = DaemonState::Stale;
                self.floor = 0;
                self.c.stale_events += 1;
            }
        }
        let info = CycleInfo {
            cycle,
            release_ns: cycle * self.period_ns,
            period_ns: self.period_ns,
        };
        let (code, at_rest) = if self.state == DaemonState::Tracking {
            self.c.steps += 1;
            let sp = match bypass {
                Some(b) => {
                    self.c.bypassed += 1;
                    Some(b)
                }
                None => accepted.as_ref(),
            };
            (ctl.step(sp, &info, cmd), false)
        } else {
            self.c.stops += 1;
            let s = ctl.controlled_stop(&info, cmd);
            (s.code, s.at_rest)
        };
        self.cmd_sequence += 1;
        cmd.abi_version = ABI_VERSION;
        cmd.status = code;
        cmd.sequence = self.cmd_sequence;
        cmd.cycle = cycle;
        cmd.setpoint_sequence = self.last_accepted;
        cmd.timestamp_ns = info.release_ns;
        cmd.daemon_state = self.state as u32;
        self.c.cycles += 1;
        (code, at_rest)
    }
}

// ---------------------------------------------------------------------------------------------
// The setpoint generator
// ---------------------------------------------------------------------------------------------

/// What the generator produced (per kind), for the report.
#[derive(Clone, Debug, Default)]
pub struct GenCounts {
    /// Messages sent.
    pub messages: u64,
    /// Episodes started, by kind: target, track-milling, track-cosine, track-wall, hold, stop,
    /// silence, garbage.
    pub episodes: [u64; 8],
    /// Targets by class: valid, near stroke limit, near gimbal margin, unreachable, huge,
    /// near/at a type-II singularity.
    pub targets: [u64; 6],
    /// Corrupted samples inside streams, by kind (see `corrupt`).
    pub corruptions: [u64; 13],
    /// Jitter events: dropped, late (two in one cycle), stall, phase slip.
    pub jitter: [u64; 4],
    /// Malformed setpoints handed straight to the controller.
    pub bypass: u64,
    /// Injected controller-state perturbations.
    pub injections: u64,
    /// Client restarts (sequence back to 1).
    pub new_streams: u64,
}

#[derive(Clone, Copy, Debug)]
pub(crate) enum TrackKind {
    Milling { t0_s: f64 },
    Cosine { amp: Vector5<f64>, omega: f64 },
    Wall { v: Vector5<f64>, t_ramp_s: f64 },
}

#[derive(Clone, Copy, Debug)]
pub(crate) enum Episode {
    Idle,
    Target {
        goal: [f64; 5],
        left: u32,
        at_goal: u32,
        then: Option<TrackKind>,
    },
    WaitRest {
        left: u32,
        then: TrackKind,
    },
    Track {
        kind: TrackKind,
        y0: Vector5<f64>,
        k: u64,
        n: u64,
        corrupt: f64,
        jitter: f64,
        stall: u32,
        slip: u32,
        late: bool,
    },
    Hold {
        left: u32,
        stop: bool,
    },
    Silence {
        left: u32,
    },
    Garbage {
        left: u32,
    },
}

/// Static inputs of the generator.
pub struct GenSetup {
    model: HexapodModel,
    dt_s: f64,
    v_max: Vector5<f64>,
    a_max: Vector5<f64>,
    jump_tol: Vector5<f64>,
    gimbal_margin_rad: f64,
    center: Vector5<f64>,
    half: Vector5<f64>,
    milling: Option<(TaskTrajectory, Vec<f64>)>,
    /// Straight-to-controller malformed setpoints and state perturbations (direct drive only).
    direct: bool,
}

impl GenSetup {
    /// For a world's config; `direct`: allow bypass and injections.
    pub fn new(world: World, cfg: &AppConfig, direct: bool) -> Result<Self, String> {
        let (center, half) = world.envelope();
        let milling = match world {
            World::Milling | World::MillingAltGains => {
                let scen = parse_scenario(DEMO_SCENARIO, "embedded milling_bezel_30ms.toml")
                    .map_err(|e| e.to_string())?;
                let traj = TaskTrajectory::from_scenario(&scen).map_err(|e| e.to_string())?;
                let times = match &traj {
                    TaskTrajectory::Multipoint(c) => (0..c.num_segments())
                        .filter_map(|i| c.waypoint_arrival_s(i))
                        .collect(),
                    TaskTrajectory::Static { .. } => vec![0.0],
                };
                Some((traj, times))
            }
            _ => None,
        };
        Ok(Self {
            model: cfg.model,
            dt_s: cfg.motion.controller.dt_s,
            v_max: cfg.motion.task_v_max,
            a_max: cfg.motion.task_a_max,
            jump_tol: cfg.motion.jump_tolerance,
            gimbal_margin_rad: cfg.motion.gimbal_margin_rad,
            center,
            half,
            milling,
            direct,
        })
    }
}

/// Seeded generator of mixed setpoint streams (see the module docs). Feedback: the newest
/// command the daemon produced (the generator starts tracked streams from rest there).
pub struct Generator {
    rng: Rng,
    g: GenSetup,
    seq: u64,
    pub(crate) ep: Episode,
    last_x: [f64; 6],
    still: u32,
    backlog: Option<TaskSetpoint>,
    target_picks: u64,
    /// What was generated.
    pub counts: GenCounts,
}

fn arr(v: &Vector5<f64>) -> [f64; 5] {
    [v[0], v[1], v[2], v[3], v[4]]
}

impl Generator {
    /// A generator with `seed`.
    pub fn new(seed: u64, g: GenSetup) -> Self {
        Self {
            rng: Rng::new(seed),
            g,
            seq: 0,
            ep: Episode::Idle,
            last_x: [f64::NAN; 6],
            still: 0,
            backlog: None,
            target_picks: 0,
            counts: GenCounts::default(),
        }
    }

    fn next_seq(&mut self) -> u64 {
        self.seq += 1;
        self.seq
    }

    fn msg(
        &mut self,
        mode: SetpointMode,
        y: [f64; 5],
        yd: [f64; 5],
        ydd: [f64; 5],
    ) -> TaskSetpoint {
        let s = self.next_seq();
        TaskSetpoint::new(s, monotonic_ns(), mode, y, yd, ydd)
    }

    fn random_pose(&mut self) -> Vector5<f64> {
        let (c, h) = (self.g.center, self.g.half);
        Vector5::from_fn(|i, _| c[i] + h[i] * self.rng.range(-1.0, 1.0))
    }

    /// z such that the longest (or shortest) leg is `target` at (y, φz): bisection.
    fn z_for_leg(&self, y: &Vector5<f64>, phi_z: f64, longest: bool, target: f64) -> f64 {
        let f = |z: f64| {
            let l = self
                .g
                .model
                .leg_lengths_m(&Vector6::new(y[0], y[1], z, y[3], y[4], phi_z));
            if longest {
                l.max() - target
            } else {
                l.min() - target
            }
        };
        let (mut a, mut b) = (0.2, 2.0);
        // Leg lengths grow with z over this range for these robots (base below the platform).
        for _ in 0..60 {
            let m = 0.5 * (a + b);
            if f(m) > 0.0 {
                b = m;
            } else {
                a = m;
            }
        }
        0.5 * (a + b)
    }

    fn pick_target(&mut self, phi_z: f64) -> [f64; 5] {
        let lim = self.g.model.limits;
        // The first targets of a generator take the rare classes once each, then at random.
        const FIRST: [usize; 6] = [3, 2, 1, 4, 5, 0];
        let first = self.target_picks;
        self.target_picks += 1;
        let class = match if first < 6 {
            100 + first
        } else {
            self.rng.below(100)
        } {
            100..=105 => FIRST[first as usize],
            0..=54 => 0,
            55..=69 => 1,
            70..=79 => 2,
            80..=89 => 3,
            90..=94 => 4,
            _ => 5,
        };
        self.counts.targets[class] += 1;
        let mut y = self.random_pose();
        match class {
            1 => {
                let longest = self.rng.chance(0.5);
                let d = self.rng.range(-0.002, 0.002);
                let target = if longest {
                    lim.stroke_max_m - d
                } else {
                    lim.stroke_min_m + d
                };
                y[2] = self.z_for_leg(&y, phi_z, longest, target);
            }
            2 => {
                let m = self.g.gimbal_margin_rad;
                y[4] = self.rng.sign()
                    * (std::f64::consts::FRAC_PI_2 - m + self.rng.range(-0.5, 0.5) * DEG);
            }
            3 => match self.rng.below(3) {
                0 => y[2] += self.rng.sign() * self.rng.range(0.3, 0.8),
                1 => y[0] = self.rng.sign() * self.rng.range(0.6, 2.0),
                _ => y[3] = self.rng.sign() * self.rng.range(70.0, 89.0) * DEG,
            },
            4 => {
                let i = self.rng.below(5) as usize;
                y[i] = self.rng.sign() * 10f64.powf(self.rng.range(3.0, 300.0));
            }
            5 => {
                // The Sec. 6.1.2 singular pose (the φz is the controller's) or near it.
                y = Vector5::new(0.05, 0.03, 0.60, 30.0 * DEG, -30.0 * DEG);
                if self.rng.chance(0.5) {
                    for i in 0..5 {
                        y[i] += self.rng.range(-1e-3, 1e-3);
                    }
                }
            }
            _ => {}
        }
        arr(&y)
    }

    fn new_episode(&mut self, phi_z: f64) {
        let milling = self.g.milling.is_some();
        let r = self.rng.below(100);
        self.ep = match r {
            0..=29 => {
                self.counts.episodes[0] += 1;
                let goal = self.pick_target(phi_z);
                Episode::Target {
                    goal,
                    left: self.rng.between(200, 3000) as u32,
                    at_goal: 0,
                    then: None,
                }
            }
            30..=49 if milling => {
                self.counts.episodes[1] += 1;
                let (traj, times) = self.g.milling.as_ref().unwrap();
                let t0_s = times[self.rng.below(times.len() as u64) as usize];
                let (sp, _) = traj.sample(t0_s);
                Episode::Target {
                    goal: arr(&sp.y),
                    left: 10_000,
                    at_goal: 0,
                    then: Some(TrackKind::Milling { t0_s }),
                }
            }
            30..=64 => {
                self.counts.episodes[2] += 1;
                let omega = self.rng.range(0.5, 20.0);
                let (fv, fa) = (self.rng.range(0.2, 1.08), self.rng.range(0.2, 1.08));
                let amp = Vector5::from_fn(|i, _| {
                    let a = (2.0 * fv * self.g.v_max[i] / omega)
                        .min(2.0 * fa * self.g.a_max[i] / (omega * omega))
                        .min(if i < 3 { 0.1 } else { 0.4 });
                    a * self.rng.range(-1.0, 1.0)
                });
                Episode::WaitRest {
                    left: 3000,
                    then: TrackKind::Cosine { amp, omega },
                }
            }
            65..=74 => {
                self.counts.episodes[3] += 1;
                let f = self.rng.range(0.2, 1.05);
                let u = Vector5::from_fn(|_, _| self.rng.range(-1.0, 1.0));
                let v = Vector5::from_fn(|i, _| u[i] * f * self.g.v_max[i]);
                let t_ramp_s = (0..5)
                    .map(|i| v[i].abs() / (self.g.a_max[i] * self.rng.range(0.5, 1.05)))
                    .fold(self.g.dt_s, f64::max);
                Episode::WaitRest {
                    left: 3000,
                    then: TrackKind::Wall { v, t_ramp_s },
                }
            }
            75..=79 => {
                self.counts.episodes[4] += 1;
                Episode::Hold {
                    left: self.rng.between(10, 600) as u32,
                    stop: false,
                }
            }
            80..=84 => {
                self.counts.episodes[5] += 1;
                Episode::Hold {
                    left: self.rng.between(10, 600) as u32,
                    stop: true,
                }
            }
            85..=94 => {
                self.counts.episodes[6] += 1;
                Episode::Silence {
                    left: self.rng.between(1, 150) as u32,
                }
            }
            _ => {
                self.counts.episodes[7] += 1;
                Episode::Garbage {
                    left: self.rng.between(1, 50) as u32,
                }
            }
        };
    }

    /// A corrupted copy of `sp` (kind index into `GenCounts::corruptions`).
    fn corrupt(&mut self, sp: &mut TaskSetpoint) {
        let k = self.rng.below(13) as usize;
        self.counts.corruptions[k] += 1;
        let field = self.rng.below(15) as usize;
        let put = |sp: &mut TaskSetpoint, v: f64| match field / 5 {
            0 => sp.y[field % 5] = v,
            1 => sp.yd[field % 5] = v,
            _ => sp.ydd[field % 5] = v,
        };
        match k {
            0 => put(sp, f64::NAN),
            1 => put(sp, self.rng.sign() * f64::INFINITY),
            2 => put(sp, self.rng.sign() * 1e300),
            3 => sp.mode = [0, 5, 9, 77, u32::MAX][self.rng.below(5) as usize],
            4 => sp.abi_version = [0, ABI_VERSION + 1, u32::MAX][self.rng.below(3) as usize],
            5 => {
                self.seq -= 1;
                sp.sequence = self.seq; // repeated
            }
            6 => sp.sequence = sp.sequence.saturating_sub(self.rng.between(1, 50)), // back
            7 => {
                let i = self.rng.below(5) as usize;
                sp.y[i] += self.rng.sign() * self.g.jump_tol[i] * self.rng.range(1.5, 100.0);
            }
            8 => {
                let i = self.rng.below(5) as usize;
                sp.yd[i] = self.rng.sign() * self.g.v_max[i] * self.rng.range(1.01, 3.0);
            }
            9 => {
                let i = self.rng.below(5) as usize;
                sp.ydd[i] = self.rng.sign() * self.g.a_max[i] * self.rng.range(1.01, 3.0);
            }
            10 => {
                sp.y[4] = self.rng.sign()
                    * (std::f64::consts::FRAC_PI_2 - 0.5 * self.g.gimbal_margin_rad);
            }
            11 => {
                let i = self.rng.below(5) as usize;
                sp.yd[i] = self.rng.sign() * 1e200;
            }
            _ => {
                // Same sample as a target (mode switch mid-stream).
                sp.mode = SetpointMode::Target as u32;
            }
        }
    }

    fn garbage(&mut self) -> TaskSetpoint {
        let mode = [0, 1, 2, 3, 4, 5, u32::MAX][self.rng.below(7) as usize];
        let mut sp = self.msg(SetpointMode::Track, [0.0; 5], [0.0; 5], [0.0; 5]);
        sp.mode = mode;
        for i in 0..5 {
            let v = match self.rng.below(6) {
                0 => f64::NAN,
                1 => f64::INFINITY,
                2 => -f64::INFINITY,
                3 => 1e300 * self.rng.sign(),
                4 => self.rng.range(-1.0, 1.0),
                _ => 0.0,
            };
            match self.rng.below(3) {
                0 => sp.y[i] = v,
                1 => sp.yd[i] = v,
                _ => sp.ydd[i] = v,
            }
        }
        if self.rng.chance(0.2) {
            sp.abi_version = ABI_VERSION.wrapping_add(self.rng.between(1, 10) as u32);
        }
        sp
    }

    fn track_sample(&self, kind: &TrackKind, y0: &Vector5<f64>, k: u64) -> TaskSetpoint {
        let t = k as f64 * self.g.dt_s;
        let (y, yd, ydd) = match kind {
            TrackKind::Milling { t0_s } => {
                let (traj, _) = self.g.milling.as_ref().unwrap();
                let (sp, _) = traj.sample(t0_s + t);
                (sp.y, sp.yd, sp.ydd)
            }
            TrackKind::Cosine { amp, omega } => {
                let (c, s) = ((omega * t).cos(), (omega * t).sin());
                (
                    y0 + amp * (0.5 * (1.0 - c)),
                    amp * (0.5 * omega * s),
                    amp * (0.5 * omega * omega * c),
                )
            }
            TrackKind::Wall { v, t_ramp_s } => {
                let tr = *t_ramp_s;
                if t < tr {
                    (y0 + v * (0.5 * t * t / tr), v * (t / tr), v / tr)
                } else {
                    (y0 + v * (0.5 * tr + (t - tr)), *v, Vector5::zeros())
                }
            }
        };
        TaskSetpoint::new(
            0,
            monotonic_ns(),
            SetpointMode::Track,
            arr(&y),
            arr(&yd),
            arr(&ydd),
        )
    }

    /// Start a new stream (a restarted client): the sequence starts again at 1.
    pub fn new_stream(&mut self) {
        self.seq = 0;
        self.counts.new_streams += 1;
    }

    /// One cycle: append this cycle's messages to `out` (cleared first). `fb` is the newest
    /// command seen. Returns a malformed setpoint to hand straight to the controller, if any
    /// (direct drive only), and whether to inject a state perturbation.
    pub fn tick(
        &mut self,
        fb: Option<&JointCommand>,
        out: &mut Vec<TaskSetpoint>,
    ) -> (Option<TaskSetpoint>, Option<InjectedFault>) {
        out.clear();
        let (x, status) = fb.map_or(([f64::NAN; 6], 0), |c| (c.x, c.status));
        if x[..5] == self.last_x[..5] {
            self.still += 1;
        } else {
            self.still = 0;
        }
        self.last_x = x;
        let phi_z = if x[5].is_finite() { x[5] } else { 0.0 };
        let mut bypass = None;
        let mut inject = None;
        if self.g.direct {
            if self.rng.chance(0.002) {
                self.counts.bypass += 1;
                bypass = Some(self.garbage());
            }
            if self.rng.chance(0.0005) {
                self.counts.injections += 1;
                inject = Some(match self.rng.below(4) {
                    0 => InjectedFault::PhiZOffset(self.rng.range(-0.5, 0.5)),
                    1 => InjectedFault::PhiZRate(self.rng.range(-50.0, 50.0)),
                    2 => InjectedFault::PhiZOffset(f64::NAN),
                    _ => InjectedFault::TaskState(f64::NAN),
                });
            }
        }
        if let Some(b) = self.backlog.take() {
            out.push(b);
        }
        match self.ep {
            Episode::Idle => {
                self.new_episode(phi_z);
                return (bypass, inject);
            }
            Episode::Target {
                goal,
                left,
                at_goal,
                then,
            } => {
                let at = (0..5).all(|i| (x[i] - goal[i]).abs() < 1e-9);
                let at_goal = if at { at_goal + 1 } else { 0 };
                if left == 0 || at_goal > 20 {
                    self.ep = match then {
                        Some(t) if at_goal > 20 => Episode::WaitRest { left: 100, then: t },
                        _ => Episode::Idle,
                    };
                } else {
                    if self.rng.chance(0.97) {
                        let m = self.msg(SetpointMode::Target, goal, [0.0; 5], [0.0; 5]);
                        out.push(m);
                    }
                    // Retarget mid-way now and then.
                    let goal = if then.is_none() && self.rng.chance(0.0005) {
                        self.counts.targets[0] += 1;
                        arr(&self.random_pose())
                    } else {
                        goal
                    };
                    self.ep = Episode::Target {
                        goal,
                        left: left - 1,
                        at_goal,
                        then,
                    };
                }
            }
            Episode::WaitRest { left, then } => {
                let m = self.msg(SetpointMode::Hold, [0.0; 5], [0.0; 5], [0.0; 5]);
                out.push(m);
                let rest = self.still >= 5 && x.iter().all(|v| v.is_finite());
                if rest
                    && (status == codes::HOLDING
                        || status == codes::OK
                        || status == codes::DEGRADED_SINGULAR)
                {
                    let y0 = Vector5::new(x[0], x[1], x[2], x[3], x[4]);
                    let corrupt = [0.0, 0.0005, 0.003, 0.02][self.rng.below(4) as usize];
                    let jitter = [0.0, 0.002, 0.01, 0.05][self.rng.below(4) as usize];
                    self.ep = Episode::Track {
                        kind: then,
                        y0,
                        k: 0,
                        n: self.rng.between(100, 4000),
                        corrupt,
                        jitter,
                        stall: 0,
                        slip: 0,
                        late: false,
                    };
                } else if left == 0 {
                    self.ep = Episode::Idle;
                } else {
                    self.ep = Episode::WaitRest {
                        left: left - 1,
                        then,
                    };
                }
            }
            Episode::Track {
                kind,
                y0,
                k,
                n,
                corrupt,
                jitter,
                stall,
                slip,
                late,
            } => {
                if k >= n {
                    self.ep = Episode::Idle;
                    return (bypass, inject);
                }
                let (mut stall, mut slip, mut late) = (stall, slip, late);
                let mut send = true;
                if stall > 0 {
                    stall -= 1;
                    send = false;
                } else if self.rng.chance(jitter) {
                    match self.rng.below(4) {
                        0 => {
                            self.counts.jitter[0] += 1;
                            send = false; // lost
                        }
                        1 => {
                            self.counts.jitter[1] += 1;
                            late = true; // arrives with the next one
                            send = false;
                        }
                        2 => {
                            self.counts.jitter[2] += 1;
                            stall = self.rng.between(2, 80) as u32;
                            send = false;
                        }
                        _ => {
                            self.counts.jitter[3] += 1;
                            slip = self.rng.between(1, 200) as u32;
                        }
                    }
                }
                if send {
                    let kk = if slip > 0 {
                        slip -= 1;
                        k.saturating_sub(1)
                    } else {
                        k
                    };
                    if late {
                        late = false;
                        let mut prev = self.track_sample(&kind, &y0, k.saturating_sub(1));
                        prev.sequence = self.next_seq();
                        out.push(prev);
                    }
                    let mut sp = self.track_sample(&kind, &y0, kk);
                    sp.sequence = self.next_seq();
                    if self.rng.chance(corrupt) {
                        self.corrupt(&mut sp);
                    }
                    out.push(sp);
                }
                self.ep = Episode::Track {
                    kind,
                    y0,
                    k: k + 1,
                    n,
                    corrupt,
                    jitter,
                    stall,
                    slip,
                    late,
                };
            }
            Episode::Hold { left, stop } => {
                if left == 0 {
                    self.ep = Episode::Idle;
                } else {
                    let mode = if stop {
                        SetpointMode::Stop
                    } else {
                        SetpointMode::Hold
                    };
                    // y of hold/stop is ignored: put garbage in now and then.
                    let y = if self.rng.chance(0.1) {
                        [1e300, -1e300, 0.0, 7.0, 2.0]
                    } else {
                        [0.0; 5]
                    };
                    let m = self.msg(mode, y, [0.0; 5], [0.0; 5]);
                    out.push(m);
                    self.ep = Episode::Hold {
                        left: left - 1,
                        stop,
                    };
                }
            }
            Episode::Silence { left } => {
                if left == 0 {
                    if self.rng.chance(0.5) {
                        self.new_stream();
                    }
                    self.ep = Episode::Idle;
                } else {
                    self.ep = Episode::Silence { left: left - 1 };
                }
            }
            Episode::Garbage { left } => {
                if left == 0 {
                    self.ep = Episode::Idle;
                } else {
                    let g = self.garbage();
                    out.push(g);
                    self.ep = Episode::Garbage { left: left - 1 };
                }
            }
        }
        if out.len() > 1 && self.rng.chance(0.5) {
            // Deliver the newest one a cycle later instead (two-per-cycle / none-per-cycle).
            self.backlog = out.pop();
        }
        self.counts.messages += out.len() as u64;
        (bypass, inject)
    }
}

// ---------------------------------------------------------------------------------------------
// Direct drive
// ---------------------------------------------------------------------------------------------

/// Result of [`fuzz`].
#[derive(Clone, Debug, Default)]
pub struct FuzzReport {
    /// Seed.
    pub seed: u64,
    /// Cycles run (all blocks, shutdown stops included).
    pub cycles: u64,
    /// Wall time, s.
    pub seconds: f64,
    /// Blocks run per world.
    pub blocks: Vec<(String, u64)>,
    /// Output checks (all blocks).
    pub inv: InvariantStats,
    /// Loop counters (all blocks).
    pub lp: LoopCounters,
    /// Generator counts (all blocks).
    pub gen: GenCounts,
    /// Motion-layer rejections by code (all blocks).
    pub rejections: Vec<u64>,
    /// Shutdowns that did not reach rest within the loop's bound.
    pub shutdowns_incomplete: u64,
    /// Cycles a shutdown stop took, maximum.
    pub max_shutdown_cycles: u64,
    /// Motion-layer fault handling (all blocks).
    pub events: MotionEvents,
    /// Blocks with FROZEN cycles: (block, world, count).
    pub frozen_blocks: Vec<(u64, String, u64)>,
}

impl FuzzReport {
    /// Violations of the invariant (must be 0).
    pub fn violations(&self) -> u64 {
        self.inv.non_finite
            + self.inv.outside_limits
            + self.inv.off_manifold
            + self.inv.sequence_errors
    }
}

fn add_stats(a: &mut InvariantStats, b: &InvariantStats) {
    a.commands += b.commands;
    a.non_finite += b.non_finite;
    a.outside_limits += b.outside_limits;
    a.off_manifold += b.off_manifold;
    a.sequence_errors += b.sequence_errors;
    a.max_residual = a.max_residual.max(b.max_residual);
    a.max_qd_ratio = a.max_qd_ratio.max(b.max_qd_ratio);
    a.max_qdd_ratio = a.max_qdd_ratio.max(b.max_qdd_ratio);
    a.max_step_velocity_ratio = a.max_step_velocity_ratio.max(b.max_step_velocity_ratio);
    a.max_step_acceleration_ratio = a
        .max_step_acceleration_ratio
        .max(b.max_step_acceleration_ratio);
    a.step_velocity_over += b.step_velocity_over;
    a.step_acceleration_over += b.step_acceleration_over;
    if a.status.len() < b.status.len() {
        a.status.resize(b.status.len(), 0);
    }
    for (x, y) in a.status.iter_mut().zip(&b.status) {
        *x += y;
    }
    if a.first_violation.is_none() {
        a.first_violation.clone_from(&b.first_violation);
    }
    a.worst_steps.extend(b.worst_steps.iter().cloned());
}

fn add_loop(a: &mut LoopCounters, b: &LoopCounters) {
    a.cycles += b.cycles;
    a.steps += b.steps;
    a.stops += b.stops;
    a.accepted += b.accepted;
    a.superseded += b.superseded;
    a.rejected_abi += b.rejected_abi;
    a.rejected_sequence += b.rejected_sequence;
    a.rejected_mode += b.rejected_mode;
    a.rejected_non_finite += b.rejected_non_finite;
    a.stale_events += b.stale_events;
    a.bypassed += b.bypassed;
}

fn add_gen(a: &mut GenCounts, b: &GenCounts) {
    a.messages += b.messages;
    for (x, y) in a.episodes.iter_mut().zip(&b.episodes) {
        *x += y;
    }
    for (x, y) in a.targets.iter_mut().zip(&b.targets) {
        *x += y;
    }
    for (x, y) in a.corruptions.iter_mut().zip(&b.corruptions) {
        *x += y;
    }
    for (x, y) in a.jitter.iter_mut().zip(&b.jitter) {
        *x += y;
    }
    a.bypass += b.bypass;
    a.injections += b.injections;
    a.new_streams += b.new_streams;
}

/// Cycles per block of [`fuzz`] (each block: a fresh controller in the next [`World`]).
pub const BLOCK_CYCLES: u64 = 20_000;

/// Run one block: `cycles` cycles of the generator through [`FakeLoop`] into a fresh
/// [`MotionController`] of `world`, then a shutdown stop. `on_command` sees every command.
pub fn fuzz_block(
    world: World,
    seed: u64,
    cycles: u64,
    on_command: &mut dyn FnMut(&JointCommand),
) -> Result<FuzzReport, String> {
    let cfg = world.config()?;
    let mut ctl = MotionController::new(&cfg.model, &cfg.motion)?;
    ctl.warm_up();
    let period_ns = cfg.daemon.loop_.period_ns;
    let timeout = cfg.daemon.loop_.setpoint_timeout_ns / period_ns;
    let mut lp = FakeLoop::new(timeout, period_ns);
    let mut gen = Generator::new(seed, GenSetup::new(world, &cfg, true)?);
    let mut inv = Invariant::new(&cfg.model, cfg.motion.controller.dt_s);
    let mut cmd = JointCommand::EMPTY;
    let mut last: Option<JointCommand> = None;
    let mut msgs = Vec::with_capacity(8);
    let trace = std::env::var_os("MOTIONGEN_FUZZ_TRACE").is_some();
    for _ in 0..cycles {
        let (bypass, inject) = gen.tick(last.as_ref(), &mut msgs);
        if let Some(f) = inject {
            ctl.inject_fault(f);
        }
        lp.cycle(&mut ctl, &msgs, bypass.as_ref(), false, &mut cmd);
        let ok = inv.check(&cmd);
        if trace {
            if let Some(l) = &last {
                let lim = cfg.model.joint_limits();
                let (mut wi, mut wr) = (0, 0.0);
                for i in 0..36 {
                    let r = (cmd.qd[i] - l.qd[i]).abs() / (lim.qdd_max[i] * 1e-3);
                    if r > wr {
                        (wi, wr) = (i, r);
                    }
                }
                if wr > 1.01 {
                    eprintln!(
                        "STEP cycle {} joint {wi} ratio {wr:.2}: qd {} -> {}, qdd {} -> {}, q {} -> {}, h {} -> {}, status {} -> {}, phi_z {} -> {}",
                        cmd.cycle, l.qd[wi], cmd.qd[wi], l.qdd[wi], cmd.qdd[wi], l.q[wi], cmd.q[wi], l.h, cmd.h, l.status, cmd.status, l.x[5], cmd.x[5]
                    );
                }
            }
        }
        if trace && (last.is_none_or(|l| l.status != cmd.status) || !ok) {
            eprintln!(
                "cycle {} status {} state {} ok {ok} ep {:?} msgs {:?} bypass {:?} inject {:?} x {:?}",
                cmd.cycle, cmd.status, cmd.daemon_state, gen.ep,
                msgs.iter().map(|m| (m.mode, m.sequence, m.y)).collect::<Vec<_>>(),
                bypass.map(|b| (b.mode, b.y)), inject, cmd.x
            );
        }
        on_command(&cmd);
        last = Some(cmd);
    }
    // Shutdown (SIGTERM): controlled stop until at rest, bounded as the daemon's.
    let max_stop = cfg.daemon.loop_.max_stop_cycles;
    let mut n = 0;
    let mut rest = false;
    while n < max_stop && !rest {
        let (_, at_rest) = lp.cycle(&mut ctl, &[], None, true, &mut cmd);
        inv.check(&cmd);
        on_command(&cmd);
        rest = at_rest;
        n += 1;
    }
    if rest {
        // At rest means q̇ = q̈ = 0.
        if cmd.qd.iter().chain(&cmd.qdd).any(|v| *v != 0.0) {
            inv.s.outside_limits += 1;
            inv.s
                .first_violation
                .get_or_insert("at_rest reported while moving".into());
        }
    }
    let mut rep = FuzzReport {
        seed,
        cycles: lp.c.cycles,
        blocks: vec![(world.name().to_string(), 1)],
        inv: inv.s,
        lp: lp.c,
        gen: gen.counts,
        rejections: ctl.rejections().to_vec(),
        shutdowns_incomplete: (!rest) as u64,
        max_shutdown_cycles: n,
        events: *ctl.events(),
        ..Default::default()
    };
    rep.lp.cycles = rep.cycles;
    Ok(rep)
}

/// The direct-drive fuzz: `cycles` cycles in blocks of [`BLOCK_CYCLES`] rotating through
/// [`World::ROTATION`], seeds derived from `seed`.
pub fn fuzz(cycles: u64, seed: u64) -> Result<FuzzReport, String> {
    let t0 = Instant::now();
    let mut total = FuzzReport {
        seed,
        inv: InvariantStats {
            status: vec![0; 64],
            ..Default::default()
        },
        rejections: vec![0; 16],
        ..Default::default()
    };
    let mut done = 0;
    let mut b = 0usize;
    while done < cycles {
        let n = BLOCK_CYCLES.min(cycles - done);
        let world = World::ROTATION[b % World::ROTATION.len()];
        let only = std::env::var("MOTIONGEN_FUZZ_ONLY_BLOCK")
            .ok()
            .and_then(|v| v.parse::<usize>().ok());
        if only.is_some_and(|o| o != b) {
            done += n;
            b += 1;
            continue;
        }
        let mut r = fuzz_block(
            world,
            seed.wrapping_mul(1_000_003).wrapping_add(b as u64),
            n,
            &mut |_| {},
        )?;
        if r.events.frozen > 0 {
            total
                .frozen_blocks
                .push((b as u64, world.name().to_string(), r.events.frozen));
        }
        for w in r.inv.worst_steps.iter_mut() {
            *w = format!("block {b} ({}): {w}", world.name());
        }
        if let Some(v) = r.inv.first_violation.as_mut() {
            *v = format!("block {b} ({}): {v}", world.name());
        }
        total.cycles += r.cycles;
        add_stats(&mut total.inv, &r.inv);
        add_loop(&mut total.lp, &r.lp);
        add_gen(&mut total.gen, &r.gen);
        for (x, y) in total.rejections.iter_mut().zip(&r.rejections) {
            *x += y;
        }
        total.shutdowns_incomplete += r.shutdowns_incomplete;
        let (e, f) = (&mut total.events, &r.events);
        e.drift_corrections += f.drift_corrections;
        e.stop_fallbacks += f.stop_fallbacks;
        e.frozen += f.frozen;
        e.slowed_retries += f.slowed_retries;
        e.gate_refusals += f.gate_refusals;
        total.max_shutdown_cycles = total.max_shutdown_cycles.max(r.max_shutdown_cycles);
        match total.blocks.iter_mut().find(|(w, _)| w == world.name()) {
            Some(e) => e.1 += 1,
            None => total.blocks.push((world.name().to_string(), 1)),
        }
        done += n;
        b += 1;
    }
    total.lp.cycles = total.cycles;
    total.seconds = t0.elapsed().as_secs_f64();
    Ok(total)
}

fn nonzero(v: &[u64]) -> serde_json::Value {
    let m: serde_json::Map<String, serde_json::Value> = v
        .iter()
        .enumerate()
        .filter(|(_, n)| **n > 0)
        .map(|(i, n)| (i.to_string(), json!(n)))
        .collect();
    serde_json::Value::Object(m)
}

/// The report as JSON.
pub fn fuzz_json(r: &FuzzReport) -> serde_json::Value {
    let i = &r.inv;
    let l = &r.lp;
    let g = &r.gen;
    json!({
        "mode": "direct", "seed": r.seed, "cycles": r.cycles, "seconds": r.seconds,
        "blocks": r.blocks.iter().map(|(w, n)| json!({"world": w, "count": n})).collect::<Vec<_>>(),
        "invariant": {
            "commands": i.commands, "violations": r.violations(), "non_finite": i.non_finite,
            "outside_limits": i.outside_limits, "off_manifold": i.off_manifold,
            "sequence_errors": i.sequence_errors, "max_residual": i.max_residual,
            "max_qd_ratio": i.max_qd_ratio, "max_qdd_ratio": i.max_qdd_ratio,
            "first_violation": i.first_violation,
        },
        "continuity": {
            "max_step_velocity_ratio": i.max_step_velocity_ratio,
            "max_step_acceleration_ratio": i.max_step_acceleration_ratio,
            "step_velocity_over": i.step_velocity_over,
            "step_acceleration_over": i.step_acceleration_over,
            "worst": i.worst_steps,
        },
        "status_counts": nonzero(&i.status),
        "motion_rejections": nonzero(&r.rejections),
        "loop": {
            "steps": l.steps, "stops": l.stops, "accepted": l.accepted, "superseded": l.superseded,
            "rejected_abi": l.rejected_abi, "rejected_sequence": l.rejected_sequence,
            "rejected_mode": l.rejected_mode, "rejected_non_finite": l.rejected_non_finite,
            "stale_events": l.stale_events, "bypassed": l.bypassed,
        },
        "generator": {
            "messages": g.messages, "episodes": g.episodes, "targets": g.targets,
            "corruptions": g.corruptions, "jitter": g.jitter, "bypass": g.bypass,
            "injections": g.injections, "new_streams": g.new_streams,
        },
        "shutdowns_incomplete": r.shutdowns_incomplete,
        "max_shutdown_cycles": r.max_shutdown_cycles,
        "frozen_blocks": r.frozen_blocks.iter().map(|(b, w, n)| json!({"block": b, "world": w, "frozen": n})).collect::<Vec<_>>(),
        "motion_events": {
            "drift_corrections": r.events.drift_corrections, "stop_fallbacks": r.events.stop_fallbacks,
            "frozen": r.events.frozen, "slowed_retries": r.events.slowed_retries,
            "gate_refusals": r.events.gate_refusals,
        },
    })
}

fn print_fuzz(r: &FuzzReport) {
    let i = &r.inv;
    let l = &r.lp;
    println!(
        "soak (direct, seed {}): {} cycles in {:.1} s over {:?}",
        r.seed, r.cycles, r.seconds, r.blocks
    );
    println!(
        "  invariant: {} commands, {} violations (non-finite {}, outside limits {}, off manifold {}, sequence {}); max residual {:.1e}, max |qd|/limit {:.3}, max |qdd|/limit {:.3}",
        i.commands, r.violations(), i.non_finite, i.outside_limits, i.off_manifold,
        i.sequence_errors, i.max_residual, i.max_qd_ratio, i.max_qdd_ratio
    );
    println!(
        "  between commands: max |dq|/(qd_max dt) {:.3} ({} over), max |dqd|/(qdd_max dt) {:.3} ({} over 1.01)",
        i.max_step_velocity_ratio, i.step_velocity_over, i.max_step_acceleration_ratio, i.step_acceleration_over
    );
    println!(
        "  loop: {} steps, {} stop cycles, accepted {}, superseded {}, rejected abi/seq/mode/non-finite {}/{}/{}/{}, stale {}, bypassed to the controller {}",
        l.steps, l.stops, l.accepted, l.superseded, l.rejected_abi, l.rejected_sequence,
        l.rejected_mode, l.rejected_non_finite, l.stale_events, l.bypassed
    );
    println!("  status codes: {}", nonzero(&i.status));
    println!(
        "  motion-layer rejections by code: {}",
        nonzero(&r.rejections)
    );
    println!(
        "  generator: {} messages, episodes {:?}, targets {:?}, corruptions {:?}, jitter {:?}, injections {}",
        r.gen.messages, r.gen.episodes, r.gen.targets, r.gen.corruptions, r.gen.jitter, r.gen.injections
    );
    println!("  motion layer: {:?}", r.events);
    println!(
        "  shutdown stops: {} incomplete, longest {} cycles",
        r.shutdowns_incomplete, r.max_shutdown_cycles
    );
    if let Some(v) = &i.first_violation {
        println!("  first violation: {v}");
    }
}

// ---------------------------------------------------------------------------------------------
// Through the real daemon
// ---------------------------------------------------------------------------------------------

/// Result of [`soak_daemon`].
#[derive(Clone, Debug, Default)]
pub struct DaemonSoakReport {
    /// Seed.
    pub seed: u64,
    /// Wall time, s.
    pub seconds: f64,
    /// Client processes started.
    pub clients_started: u64,
    /// Clients killed with SIGKILL mid-stream.
    pub clients_killed: u64,
    /// Commands the monitor received and checked.
    pub inv: InvariantStats,
    /// Commands the monitor missed (its own subscriber buffer overflowed).
    pub monitor_gaps: u64,
    /// Longest wall-clock gap between two received commands, ms.
    pub max_gap_ms: f64,
    /// Status records with the daemon not alive (state stopped before SIGTERM).
    pub daemon_down: u64,
    /// The final status record (state Stopped).
    pub final_status: Option<DaemonStatus>,
    /// Daemon exit code.
    pub exit_code: Option<i32>,
    /// Counter identities of the final status hold.
    pub counters_consistent: bool,
    /// Daemon stdout (the final status line).
    pub daemon_stdout: String,
    /// Lines the daemon logged (stderr).
    pub daemon_log_lines: u64,
    /// Its last lines, newest first.
    pub daemon_log_tail: Vec<String>,
}

/// Write a config for the daemon soak: the shipped default with `prefix`, no RT requests.
pub fn write_soak_config(dir: &Path, prefix: &str) -> Result<PathBuf, String> {
    std::fs::create_dir_all(dir.join("robots")).map_err(|e| e.to_string())?;
    std::fs::write(
        dir.join("robots/hexapod_icinco2021_traj.toml"),
        DEFAULT_ROBOT,
    )
    .map_err(|e| e.to_string())?;
    let mut t = DEFAULT_CONFIG.to_string();
    for (tab, k, v) in [
        ("service", "prefix", format!("\"{prefix}\"")),
        ("logging", "level", "\"warn\"".into()),
        ("rt", "loop_priority", "0".into()),
        ("rt", "publisher_priority", "0".into()),
        ("rt", "mlockall", "false".into()),
        ("telemetry", "status_rate_hz", "20.0".into()),
    ] {
        t = set_key(&t, tab, k, &v);
    }
    let p = dir.join("motiongen.toml");
    std::fs::write(&p, t).map_err(|e| e.to_string())?;
    Ok(p)
}

/// The client role of [`soak_daemon`]: connect to `prefix`, stream the generator (no bypass,
/// no injections) at 1 kHz with the newest command as feedback, until killed.
pub fn soak_client(prefix: &str, seed: u64) -> Result<(), String> {
    let cfg = World::Milling.config()?;
    let t0 = Instant::now();
    let client = loop {
        match Client::connect(prefix) {
            Ok(c) => break c,
            Err(e) if t0.elapsed() > Duration::from_secs(10) => {
                return Err(format!("soak client: {e}"))
            }
            Err(_) => std::thread::sleep(Duration::from_millis(5)),
        }
    };
    let mut gen = Generator::new(seed, GenSetup::new(World::Milling, &cfg, false)?);
    let period = cfg.daemon.loop_.period_ns;
    let mut next = monotonic_ns();
    let mut last: Option<JointCommand> = None;
    let mut msgs = Vec::new();
    loop {
        if let Some(c) = client.latest_command() {
            last = Some(c);
        }
        gen.tick(last.as_ref(), &mut msgs);
        for m in &msgs {
            let mut m = *m;
            m.timestamp_ns = monotonic_ns();
            let _ = client.send_setpoint(&m);
        }
        next += period;
        sleep_until_ns(next);
    }
}

/// Run the daemon (`exe run --config`) for `cycles` cycles with client processes made by
/// `spawn_client(seed)`, killed with SIGKILL on average every `kill_every` cycles and restarted
/// after 0..300 ms; then SIGTERM. The monitor (this process) checks every command.
pub fn soak_daemon(
    exe: &Path,
    cycles: u64,
    seed: u64,
    kill_every: u64,
    spawn_client: &dyn Fn(&str, u64) -> std::process::Command,
    progress: bool,
) -> Result<DaemonSoakReport, String> {
    let t_start = Instant::now();
    let mut rng = Rng::new(seed);
    let prefix = format!("motiongen/soak{}x{seed}", std::process::id());
    let dir = std::env::temp_dir().join(format!("motiongen-soak-{}-{seed}", std::process::id()));
    let cfg_path = write_soak_config(&dir, &prefix)?;
    let cfg = app_config::load(&cfg_path)?;
    let err_path = dir.join("daemon.stderr");
    let err_file = std::fs::File::create(&err_path).map_err(|e| e.to_string())?;
    let mut daemon = std::process::Command::new(exe)
        .args(["run", "--config"])
        .arg(&cfg_path)
        .stdout(std::process::Stdio::piped())
        .stderr(err_file)
        .spawn()
        .map_err(|e| format!("starting the daemon: {e}"))?;
    let mut rep = DaemonSoakReport {
        seed,
        inv: Invariant::new(&cfg.model, cfg.motion.controller.dt_s).s,
        ..Default::default()
    };
    let result = (|| -> Result<(), String> {
        let t0 = Instant::now();
        let mut mon = loop {
            match Client::connect_observer(&prefix) {
                Ok(c) => break c,
                Err(e) if t0.elapsed() > Duration::from_secs(15) => {
                    return Err(format!("monitor: cannot connect: {e}"))
                }
                Err(_) => std::thread::sleep(Duration::from_millis(20)),
            }
        };
        let mut inv = Invariant::new(&cfg.model, cfg.motion.controller.dt_s);
        let mut client: Option<std::process::Child> = None;
        let mut next_client_at = Instant::now();
        let mut kill_at_cycle = 0u64;
        let mut first_cycle = None;
        let mut last_seq = 0u64;
        let mut last_rx = Instant::now();
        let mut last_cycle = 0u64;
        let mut last_print = Instant::now();
        loop {
            let mut got = 0;
            let _ = mon.drain_commands(|c| {
                got += 1;
                if last_seq != 0 && c.sequence > last_seq + 1 {
                    rep.monitor_gaps += c.sequence - last_seq - 1;
                }
                last_seq = c.sequence;
                last_cycle = c.cycle;
                first_cycle.get_or_insert(c.cycle);
                inv.check(c);
            });
            let now = Instant::now();
            if got > 0 {
                rep.max_gap_ms = rep.max_gap_ms.max((now - last_rx).as_secs_f64() * 1e3);
                last_rx = now;
            } else if (now - last_rx) > Duration::from_secs(5) {
                return Err("no command from the daemon for 5 s".into());
            }
            if let Some(s) = mon.latest_status() {
                if s.state == DaemonState::Stopped as u32 {
                    rep.daemon_down += 1;
                    return Err("the daemon stopped on its own".into());
                }
            }
            if let Ok(Some(st)) = daemon.try_wait() {
                return Err(format!("the daemon exited on its own: {st}"));
            }
            let elapsed_cycles = last_cycle.saturating_sub(first_cycle.unwrap_or(last_cycle));
            if elapsed_cycles >= cycles {
                break;
            }
            match &mut client {
                None if now >= next_client_at => {
                    let s = seed.wrapping_mul(7919).wrapping_add(rep.clients_started);
                    let c = spawn_client(&prefix, s)
                        .stdin(std::process::Stdio::null())
                        .stdout(std::process::Stdio::null())
                        .spawn()
                        .map_err(|e| format!("starting a client: {e}"))?;
                    rep.clients_started += 1;
                    client = Some(c);
                    kill_at_cycle = last_cycle + 1 + rng.below(2 * kill_every.max(1));
                }
                Some(c) if last_cycle >= kill_at_cycle => {
                    let _ = c.kill(); // SIGKILL
                    let _ = c.wait();
                    rep.clients_killed += 1;
                    client = None;
                    next_client_at = now + Duration::from_millis(rng.below(300));
                }
                _ => {}
            }
            if progress && last_print.elapsed() > Duration::from_secs(2) {
                eprint!(
                    "\r  cycle {elapsed_cycles:8}/{cycles}  clients killed {:4}  commands {:9}  violations {}   ",
                    rep.clients_killed,
                    inv.s.commands,
                    inv.violations()
                );
                last_print = Instant::now();
            }
            std::thread::sleep(Duration::from_micros(500));
        }
        if let Some(mut c) = client.take() {
            let _ = c.kill();
            let _ = c.wait();
            rep.clients_killed += 1;
        }
        // SIGTERM: controlled stop, final status, exit 0.
        // SAFETY: kill(2) on our own child's pid.
        unsafe {
            libc::kill(daemon.id() as i32, libc::SIGTERM);
        }
        let t_term = Instant::now();
        let mut final_status = None;
        while t_term.elapsed() < Duration::from_secs(30) {
            let _ = mon.drain_commands(|c| {
                if last_seq != 0 && c.sequence > last_seq + 1 {
                    rep.monitor_gaps += c.sequence - last_seq - 1;
                }
                last_seq = c.sequence;
                inv.check(c);
            });
            if let Some(s) = mon.latest_status() {
                if s.state == DaemonState::Stopped as u32 {
                    final_status = Some(s);
                }
            }
            if let Ok(Some(_)) = daemon.try_wait() {
                if final_status.is_some() {
                    break;
                }
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        rep.final_status = final_status;
        rep.inv = inv.s;
        Ok(())
    })();
    if progress {
        eprintln!();
    }
    if result.is_err() {
        let _ = daemon.kill();
    }
    let out = daemon.wait_with_output().map_err(|e| e.to_string())?;
    rep.exit_code = out.status.code();
    rep.daemon_stdout = String::from_utf8_lossy(&out.stdout).trim().to_string();
    let err = std::fs::read_to_string(&err_path).unwrap_or_default();
    rep.daemon_log_lines = err.lines().count() as u64;
    rep.daemon_log_tail = err.lines().rev().take(5).map(str::to_string).collect();
    let _ = std::fs::remove_dir_all(&dir);
    rep.seconds = t_start.elapsed().as_secs_f64();
    result?;
    if let Some(s) = &rep.final_status {
        rep.counters_consistent = s.cycles == s.steps + s.skipped_periods
            && s.steps == s.commands_published + s.command_drops + s.publish_errors
            && s.last_command_sequence == s.steps;
    }
    Ok(rep)
}

/// The report as JSON.
pub fn daemon_json(r: &DaemonSoakReport) -> serde_json::Value {
    let i = &r.inv;
    let s = r.final_status.unwrap_or_default();
    json!({
        "mode": "daemon", "seed": r.seed, "seconds": r.seconds,
        "clients_started": r.clients_started, "clients_killed": r.clients_killed,
        "invariant": {
            "commands": i.commands,
            "violations": i.non_finite + i.outside_limits + i.off_manifold + i.sequence_errors,
            "non_finite": i.non_finite, "outside_limits": i.outside_limits,
            "off_manifold": i.off_manifold, "sequence_errors": i.sequence_errors,
            "max_residual": i.max_residual, "first_violation": i.first_violation,
        },
        "status_counts": nonzero(&i.status),
        "monitor_gaps": r.monitor_gaps, "max_gap_ms": r.max_gap_ms,
        "exit_code": r.exit_code, "counters_consistent": r.counters_consistent,
        "daemon_log_lines": r.daemon_log_lines, "daemon_stdout": r.daemon_stdout,
        "final_status": {
            "state": s.state, "cycles": s.cycles, "steps": s.steps,
            "commands_published": s.commands_published, "skipped_periods": s.skipped_periods,
            "command_drops": s.command_drops, "publish_errors": s.publish_errors,
            "last_command_sequence": s.last_command_sequence,
            "setpoints_accepted": s.setpoints_accepted, "rejected_abi": s.rejected_abi,
            "rejected_sequence": s.rejected_sequence, "rejected_mode": s.rejected_mode,
            "rejected_non_finite": s.rejected_non_finite, "stale_events": s.stale_events,
            "overruns_wakeup": s.overruns_wakeup, "overruns_compute": s.overruns_compute,
        },
    })
}

/// Whether the daemon soak passed.
pub fn daemon_ok(r: &DaemonSoakReport) -> bool {
    let i = &r.inv;
    i.non_finite + i.outside_limits + i.off_manifold + i.sequence_errors == 0
        && r.final_status.is_some()
        && r.counters_consistent
        && r.exit_code == Some(0)
}

// ---------------------------------------------------------------------------------------------
// The subcommand
// ---------------------------------------------------------------------------------------------

/// `motiongen soak --cycles N [--seed S] [--kill-clients K] [--json]`: without `--kill-clients`,
/// the direct-drive fuzz for N cycles; with it, N cycles of the real daemon with the client
/// killed and restarted on average every K cycles. (With [`CLIENT_ENV`] set, acts as one of
/// those clients.)
pub fn soak(
    cycles: u64,
    seed: u64,
    kill_client_every: Option<u64>,
    json_out: bool,
) -> Result<(), String> {
    if let Ok(v) = std::env::var(CLIENT_ENV) {
        let (prefix, s) = v.rsplit_once(',').ok_or("bad MOTIONGEN_SOAK_CLIENT")?;
        return soak_client(prefix, s.parse().map_err(|_| "bad seed")?);
    }
    match kill_client_every {
        None => {
            let r = fuzz(cycles, seed)?;
            if json_out {
                println!("{}", fuzz_json(&r));
            } else {
                print_fuzz(&r);
            }
            if r.violations() > 0 || r.shutdowns_incomplete > 0 {
                return Err(format!("{} invariant violations", r.violations()));
            }
            Ok(())
        }
        Some(k) => {
            let exe = std::env::current_exe().map_err(|e| e.to_string())?;
            let e2 = exe.clone();
            let r = soak_daemon(
                &exe,
                cycles,
                seed,
                k,
                &move |prefix, s| {
                    let mut c = std::process::Command::new(&e2);
                    c.args(["soak", "--cycles", "0"])
                        .env(CLIENT_ENV, format!("{prefix},{s}"));
                    c
                },
                !json_out,
            )?;
            if json_out {
                println!("{}", daemon_json(&r));
            } else {
                println!("{:#}", daemon_json(&r));
            }
            if !daemon_ok(&r) {
                return Err("daemon soak failed (see above)".into());
            }
            Ok(())
        }
    }
}
