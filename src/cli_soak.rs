//! `motiongen soak`: the fault-injection soak of issue 6 (docs/faults.md).
//!
//! One seeded generator of setpoint streams — valid (samples of the Sec. 6.2 milling path,
//! generated target approaches, hold/stop), borderline (near the stroke limits, near the
//! gimbal-lock margin of φy, at a type-II singularity, task velocity/acceleration just over the
//! limits) and malformed (NaN/Inf anywhere, huge values, unknown modes, wrong ABI, repeated or
//! backward sequences, jumps), mixed with stream jitter, stalls and silences — and one checker
//! of the output invariant ([`Invariant`]): every command is finite, inside the q, q̇ and q̈
//! limits, on the constraint manifold (Φ(q, x) = 0, φz included), carries a strictly increasing
//! sequence, and follows the previous command by one sample within what q̈_max allows (position
//! step and velocity step).
//!
//! Two drivers share them:
//! - [`fuzz`] runs the **real daemon loop** ([`motiongen_daemon::rt_loop::run`]) on a simulated
//!   clock ([`SimClock`]) with a simulated setpoint subscriber ([`Inbox`]) and no IPC, driving
//!   [`MotionController`] through [`Scripted`], which also feeds malformed setpoints straight to
//!   `step` (past the loop's checks) and injects perturbations of the controller state. The
//!   world runs while the loop sleeps: it checks every command the loop enqueued, and the
//!   client publishes at 1×, 2×, 10× or 0.5× the loop rate, in bursts or with stalls, while the
//!   loop itself wakes late now and then (skipped periods) or overruns ([`ClientTiming`],
//!   [`ROTATION`]). In the [`JOB_BLOCKS`] the world also plays the job thread (path jobs
//!   loaded, started, fed, paused, resumed, aborted through the loop's job queues).
//!   [`SimLoop`] runs the same loop one period at a time for the fault tests. The same fuzz
//!   runs a 6R arm ([`World::Ur5`], [`ARM_BLOCKS`], [`fuzz_arm`]; `--world ur5
//!   motiongen soak`): [`Scripted`], the [`Invariant`] and the generator are generic over the
//!   robot, the hexapod's blocks unchanged.
//!   `tests/faults_fuzz.rs` runs the fuzz at CI size and proves its cycles allocation-free.
//! - [`soak_daemon`] runs the real daemon (`motiongen run`) and client processes that stream the
//!   same generator through iceoryx2; the clients are killed (SIGKILL) and restarted at random.
//!   A monitor checks every command it receives, that the daemon never stops and that its
//!   counters account for every cycle; the run ends with SIGTERM (controlled stop, exit 0).
//!
//! Cold code: this is a test tool, it allocates freely — except in what runs during the
//! simulated loop's periods ([`Scripted`], [`SimSource`]), which the allocation test counts.

use crate::app_config::{self, AppConfig, DaemonModel, DEFAULT_CONFIG, DEFAULT_ROBOT};
use crate::cli_daemon::DEMO_SCENARIO;
use core::sync::atomic::Ordering::Relaxed;
use motiongen_client::Client;
use motiongen_control::scenario::{parse_scenario, TaskTrajectory};
use motiongen_daemon::clock::{monotonic_ns, sleep_until_ns, SimClock, SimWorld};
use motiongen_daemon::config::{LoopConfig, OverrunPolicy};
use motiongen_daemon::events::LogEvent;
use motiongen_daemon::rt_loop::{self, PublisherKey, SetpointSource};
use motiongen_daemon::{CycleController, CycleInfo, Shared, StatusCode, StopStatus};
use motiongen_ipc::messages::{
    DaemonState, DaemonStatus, JointCommand, SetpointMode, TaskSetpoint, ABI_VERSION,
};
use motiongen_ipc::qos;
use motiongen_kinematics::ball;
use motiongen_kinematics::hexapod::{HexapodModel, JointLimitArrays, Vector36, NQ};
use motiongen_kinematics::pointing::PointingModel;
use motiongen_kinematics::serial::SerialModel;
use motiongen_motion::{
    codes, ArmMotion, BrakeStats, InjectedFault, MotionController, MotionEvents, PointingMotion,
};
use nalgebra::{Vector5, Vector6};
use serde_json::json;
use std::cell::{Cell, RefCell};
use std::collections::VecDeque;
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
    /// A 6R arm: the UR5 with the tilted spindle of `config/motiongen_ur5.toml` (the embedded
    /// [`crate::cli_arm::UR5_CONFIG`], its robot file and URDF), started at its configured
    /// joints; its valid streams are the UR5 path ([`crate::cli_arm::ur5_task_trajectory`]).
    /// Not in [`ROTATION`]: its blocks are [`ARM_BLOCKS`].
    Ur5,
}

impl World {
    /// Short name.
    pub fn name(self) -> &'static str {
        match self {
            World::Milling => "milling",
            World::MillingAltGains => "milling-alt-gains",
            World::Singular => "singular-start",
            World::SingularFixedPhiZ => "singular-fixed-phi-z",
            World::Ur5 => "ur5",
        }
    }

    /// The world of a [`Self::name`].
    pub fn from_name(s: &str) -> Option<Self> {
        [
            World::Milling,
            World::MillingAltGains,
            World::Singular,
            World::SingularFixedPhiZ,
            World::Ur5,
        ]
        .into_iter()
        .find(|w| w.name() == s)
    }

    /// The config text and robot text of this world (the UR5's robot file also needs its URDF
    /// beside it: [`Self::config`] loads the three from a temporary folder).
    pub fn texts(self) -> (String, &'static str) {
        if self == World::Ur5 {
            let t = set_key(crate::cli_arm::UR5_CONFIG, "logging", "level", "\"warn\"");
            // A simulated world: the configured start, explicitly.
            let t = set_key(&t, "initial", "source", "\"static\"");
            return (t, crate::cli_arm::UR5_ROBOT);
        }
        let mut t = DEFAULT_CONFIG.to_string();
        let mut set = |tab: &str, k: &str, v: &str| t = set_key(&t, tab, k, v);
        set("logging", "level", "\"warn\"");
        // A simulated world: the configured start, explicitly.
        set("initial", "source", "\"static\"");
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
            World::Ur5 => unreachable!("returned above"),
        }
        let robot = match self {
            World::Milling | World::MillingAltGains => DEFAULT_ROBOT,
            World::Singular | World::SingularFixedPhiZ => SEC61_ROBOT,
            World::Ur5 => crate::cli_arm::UR5_ROBOT,
        };
        (t, robot)
    }

    /// Parsed and validated config of this world.
    pub fn config(self) -> Result<AppConfig, String> {
        if self == World::Ur5 {
            return ur5_config();
        }
        let (text, robot) = self.texts();
        app_config::parse(&text, Path::new("soak/motiongen.toml"), &|_| {
            Ok(robot.to_string())
        })
    }

    /// The task-space box of the generator's random poses and valid targets in this world (its
    /// config `cfg`): (centre, half-widths) in (x, y, z, φx, φy), m and rad.
    pub fn envelope(self, cfg: &AppConfig) -> (Vector5<f64>, Vector5<f64>) {
        match self {
            World::Ur5 => {
                // Around the start pose (FK of the configured joints), as far as the UR5 path
                // goes in x and y (its rectangle is ±125 mm × ±100 mm, the tool tilted 20°).
                let x0 = cfg.motion.initial_x;
                (
                    Vector5::new(x0[0], x0[1], x0[2], x0[3], x0[4]),
                    Vector5::new(0.12, 0.10, 0.05, 20.0 * DEG, 20.0 * DEG),
                )
            }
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

/// The UR5 world's config, loaded from a fresh temporary folder (`motiongen-fuzz-ur5-<pid>-<n>`
/// in the temporary directory: the config, its robot file and the URDF beside it, as the robot
/// file names it), which is removed again once loaded.
fn ur5_config() -> Result<AppConfig, String> {
    static N: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let pid = std::process::id();
    let n = N.fetch_add(1, Relaxed);
    let dir = std::env::temp_dir().join(format!("motiongen-fuzz-ur5-{pid}-{n}"));
    let r = crate::cli_arm::write_arm_config(
        &dir,
        &format!("motiongen/fuzz-ur5-{pid}"),
        false,
        &[
            ("logging", "level", "\"warn\""),
            ("initial", "source", "\"static\""),
        ],
    )
    .and_then(|p| app_config::load(&p));
    let _ = std::fs::remove_dir_all(&dir);
    r.map_err(|e| format!("the UR5 world's config: {e}"))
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
    /// Consecutive commands (sequence k−1, k) whose position step is not what the previous
    /// velocity and an acceleration within the limit give over one sample, for some joint:
    /// |q_k − q_{k−1} − q̇_{k−1}·dt| > ½·q̈_max·dt²·(1 + 1e-9) (revolute Δq wrapped to (−π, π]).
    pub position_steps: u64,
    /// Consecutive commands whose velocity step exceeds what the acceleration limit allows over
    /// one sample, for some joint: |q̇_k − q̇_{k−1}| > q̈_max·dt·(1 + 1e-9).
    pub velocity_jumps: u64,
    /// Of `velocity_jumps`: a command with q̇ = 0 after a moving one (a stop published as a
    /// velocity step).
    pub velocity_steps: u64,
    /// Consecutive pairs not checked against each other (a command missing between them: the
    /// daemon soak's monitor missed one).
    pub unpaired: u64,
    /// Largest |Φ(q, x)|∞ seen.
    pub max_residual: f64,
    /// Largest max_i |q̇_i|/q̇_max,i and |q̈_i|/q̈_max,i seen.
    pub max_qd_ratio: f64,
    /// See `max_qd_ratio`.
    pub max_qdd_ratio: f64,
    /// Between consecutive commands: largest max_i |Δq_i|/(q̇_max,i·dt) (finite-difference
    /// velocity over its limit).
    pub max_step_velocity_ratio: f64,
    /// Largest max_i |Δq̇_i|/(q̈_max,i·dt) (finite-difference acceleration over its limit; a
    /// violation above 1 + 1e-9).
    pub max_step_acceleration_ratio: f64,
    /// Largest max_i |q_k − q_{k−1} − q̇_{k−1}·dt| / (½·q̈_max,i·dt²) (a violation above 1 + 1e-9).
    pub max_position_step_ratio: f64,
    /// Consecutive pairs whose finite-difference velocity exceeds the q̇ limit.
    pub step_velocity_over: u64,
    /// Consecutive pairs whose finite-difference acceleration exceeds the q̈ limit by > 1 %.
    pub step_acceleration_over: u64,
    /// Commands per status code (index = code; ≥ 63 in the last slot).
    pub status: Vec<u64>,
    /// The first violation, described.
    pub first_violation: Option<String>,
    /// The largest consecutive-command steps, described (the newest 8 records).
    pub worst_steps: Vec<String>,
}

impl InvariantStats {
    /// Violations of the invariant (must be 0): every kind counted once per command.
    pub fn violations(&self) -> u64 {
        self.non_finite
            + self.outside_limits
            + self.off_manifold
            + self.sequence_errors
            + self.position_steps
            + self.velocity_jumps
    }
}

/// Checks every command of one controller's output stream: each command finite, inside the q,
/// q̇, q̈ limits, on the constraint manifold, with an increasing sequence; and each against the
/// previous one (when their sequences are consecutive): the position step within what q̇_{k−1}
/// and q̈_max allow over one sample, the velocity step within q̈_max·dt (tolerance 1e-9
/// relative, no exception). The one checker of the fuzz, the daemon soak and the fault tests.
///
/// A ball joint (a hexapod's spherical joint, `SphericalJoint::Ball`) is checked on its
/// rotation B, angular velocity ω and acceleration α (`motiongen_kinematics::ball`, from the
/// command's three angles, rates and accelerations) against the ball limits (ω_max, α_max) its
/// angles' limits imply (`ball::limits_from_angles`): |ω| ≤ ω_max, |α| ≤ α_max,
/// |turn(B_{k−1} → B_k) − ω_{k−1}·dt| ≤ ½α_max·dt², |ω_k − ω_{k−1}| ≤ α_max·dt; its angles' own
/// rates are not limited.
pub struct Invariant {
    robot: CheckedModel,
    /// Joint coordinates of the robot (36 for the hexapod, 6 for an arm).
    n: usize,
    /// Limits of joint i in entry i < `n`.
    lim: JointLimitArrays<NQ>,
    /// Joint i is prismatic (its Δq is not wrapped).
    prismatic: [bool; NQ],
    /// The first angle of each ball joint.
    balls: &'static [usize],
    /// Joint i is one of a ball joint's angles.
    in_ball: [bool; NQ],
    /// (|ω| max, |α| max) of the ball joints.
    ball_lim: (f64, f64),
    /// `MOTIONGEN_FUZZ_TRACE_CYCLES=a-b`: print every command of cycles a..=b checked (status,
    /// pose, each ball joint's q5, |ω|, |α|, each leg's stroke q/q̇/q̈, the universal joints' q̇)
    /// to stderr — the replay aid for a block a report names (docs/faults.md).
    trace: Option<(u64, u64)>,
    dt_s: f64,
    prev: Option<JointCommand>,
    /// The statistics.
    pub s: InvariantStats,
}

/// The robot an [`Invariant`] checks commands of.
#[derive(Clone, Copy, Debug)]
enum CheckedModel {
    /// A 6-UPS hexapod: Φ(q, x) of its 36 joints, θ = the legs' strokes.
    Hexapod(HexapodModel),
    /// A 6R arm: Φ(q, x) by its FK ([`PointingModel::residual_amax`]), θ = q.
    Arm(SerialModel),
}

/// Entries b..b+3 of a joint array.
fn tri(v: &[f64], b: usize) -> [f64; 3] {
    [v[b], v[b + 1], v[b + 2]]
}

/// (|ω|/q̇_max, |α|/q̈_max) of the ball joint that joint i belongs to.
fn ball_ratios(balls: &[usize], (wl, al): (f64, f64), c: &JointCommand, i: usize) -> (f64, f64) {
    let b = balls
        .iter()
        .copied()
        .find(|&b| (b..b + 3).contains(&i))
        .unwrap_or(i);
    let (q, qd, qdd) = (tri(&c.q, b), tri(&c.qd, b), tri(&c.qdd, b));
    (
        ball::omega(q, qd).norm() / wl,
        ball::alpha(q, qd, qdd).norm() / al,
    )
}

fn wrap_pi(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    a - t * (a / t).round()
}

/// Relative tolerance of the sample-to-sample bounds.
const STEP_TOL: f64 = 1.0 + 1e-9;

impl Invariant {
    /// For `model` at sample time `dt_s`.
    pub fn new(model: &HexapodModel, dt_s: f64) -> Self {
        let mut inv = Self::with(
            CheckedModel::Hexapod(*model),
            NQ,
            model.joint_limits(),
            core::array::from_fn(<HexapodModel as PointingModel<NQ>>::is_prismatic),
            dt_s,
        );
        inv.balls = PointingModel::<NQ>::ball_joints(model);
        inv.ball_lim = PointingModel::<NQ>::ball_limits(model);
        for &b in inv.balls {
            inv.in_ball[b..b + 3].fill(true);
        }
        inv
    }

    /// For a 6R arm `model` at sample time `dt_s` (6 joints, all revolute: Δq wrapped).
    pub fn new_arm(model: &SerialModel, dt_s: f64) -> Self {
        let l = PointingModel::<6>::limits_of(model);
        let mut lim = JointLimitArrays::<NQ> {
            q_min: [f64::NEG_INFINITY; NQ],
            q_max: [f64::INFINITY; NQ],
            qd_max: [f64::INFINITY; NQ],
            qdd_max: [f64::INFINITY; NQ],
        };
        lim.q_min[..6].copy_from_slice(&l.q_min);
        lim.q_max[..6].copy_from_slice(&l.q_max);
        lim.qd_max[..6].copy_from_slice(&l.qd_max);
        lim.qdd_max[..6].copy_from_slice(&l.qdd_max);
        let mut prismatic = [false; NQ];
        for (i, p) in prismatic.iter_mut().enumerate().take(6) {
            *p = <SerialModel as PointingModel<6>>::is_prismatic(i);
        }
        Self::with(CheckedModel::Arm(*model), 6, lim, prismatic, dt_s)
    }

    /// For the robot of a daemon config (hexapod or arm).
    pub fn for_config(cfg: &AppConfig) -> Self {
        let dt = cfg.motion.controller.dt_s;
        match &cfg.model {
            DaemonModel::Hexapod(m) => Self::new(m, dt),
            DaemonModel::Arm { model, .. } => Self::new_arm(model, dt),
        }
    }

    fn with(
        robot: CheckedModel,
        n: usize,
        lim: JointLimitArrays<NQ>,
        prismatic: [bool; NQ],
        dt_s: f64,
    ) -> Self {
        Self {
            robot,
            n,
            lim,
            prismatic,
            balls: &[],
            in_ball: [false; NQ],
            ball_lim: (f64::INFINITY, f64::INFINITY),
            trace: std::env::var("MOTIONGEN_FUZZ_TRACE_CYCLES")
                .ok()
                .and_then(|v| {
                    let (a, b) = v.split_once('-')?;
                    Some((a.parse().ok()?, b.parse().ok()?))
                }),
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
        if let Some((a, b)) = self.trace {
            if c.cycle >= a && c.cycle <= b {
                let mut line = format!(
                    "TRACE cycle {} status {} state {} x {:.6?} |",
                    c.cycle, c.status, c.daemon_state, &c.x
                );
                for &bj in self.balls {
                    let (q, qd, qdd) = (tri(&c.q, bj), tri(&c.qd, bj), tri(&c.qdd, bj));
                    line += &format!(
                        " b{bj}: q5 {:.4} w {:.4} a {:.3}",
                        q[1],
                        ball::omega(q, qd).norm(),
                        ball::alpha(q, qd, qdd).norm()
                    );
                }
                let lv = (0..6)
                    .map(|k| {
                        let j = 6 * k + 2;
                        format!("{:.7}/{:.3}/{:.2}", c.q[j], c.qd[j], c.qdd[j])
                    })
                    .collect::<Vec<_>>()
                    .join(" ");
                let uv = (0..6)
                    .map(|k| format!("{:.3}/{:.3}", c.qd[6 * k], c.qd[6 * k + 1]))
                    .collect::<Vec<_>>()
                    .join(" ");
                eprintln!("{line} | legs {lv} | U {uv}");
            }
        }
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
                && c.n_joints as usize == self.n
                && c.n_actuated == 6;
        if !finite {
            s.non_finite += 1;
            self.violation(c, "not finite (or wrong joint count)".into());
            self.prev = None; // nothing to compare the next one with
            return false;
        }
        let l = self.lim;
        let mut worst = String::new();
        for i in 0..self.n {
            let (rq, ra) = if self.in_ball[i] {
                ball_ratios(self.balls, self.ball_lim, c, i)
            } else {
                (c.qd[i].abs() / l.qd_max[i], c.qdd[i].abs() / l.qdd_max[i])
            };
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
        let x = Vector6::from_column_slice(&c.x);
        let (res, theta_ok) = match &self.robot {
            CheckedModel::Hexapod(m) => {
                let q = Vector36::from_column_slice(&c.q);
                let res = m.phi(&q, &x).amax();
                let theta_ok = (0..6).all(|i| {
                    c.theta[i] == c.q[6 * i + 2]
                        && c.thetad[i] == c.qd[6 * i + 2]
                        && c.thetadd[i] == c.qdd[6 * i + 2]
                });
                (res, theta_ok)
            }
            CheckedModel::Arm(m) => {
                let q = Vector6::from_column_slice(&c.q[..6]);
                // ∞ for a NaN in any component (not nalgebra's amax).
                let res = PointingModel::<6>::residual_amax(m, &q, &x);
                let theta_ok = (0..6).all(|i| {
                    c.theta[i] == c.q[i] && c.thetad[i] == c.qd[i] && c.thetadd[i] == c.qdd[i]
                });
                (res, theta_ok)
            }
        };
        s.max_residual = s.max_residual.max(res);
        if res.is_nan() || res > 1e-9 || !theta_ok {
            s.off_manifold += 1;
            ok = false;
            self.violation(
                c,
                format!("constraint residual {res:.3e}, theta consistent {theta_ok}"),
            );
        }
        match self.prev {
            Some(p) if c.sequence == p.sequence + 1 => ok &= self.check_pair(&p, c),
            Some(_) => self.s.unpaired += 1,
            None => {}
        }
        self.prev = Some(*c);
        ok
    }

    /// The sample-to-sample part of [`Self::check`]: `c` follows `p` by one sample.
    fn check_pair(&mut self, p: &JointCommand, c: &JointCommand) -> bool {
        let s = &mut self.s;
        let l = self.lim;
        let dt = self.dt_s;
        // Per joint: finite-difference velocity ratio (statistics), velocity-step and
        // position-step ratios (violations above 1 + 1e-9), and the worst joint of each.
        let (mut rv, mut ra, mut rp) = (0.0f64, 0.0f64, 0.0f64);
        let (mut ja, mut jp) = (0usize, 0usize);
        let (wl, al) = self.ball_lim;
        for &b in self.balls {
            let r = ball::step_ratios(
                (tri(&p.q, b), tri(&p.qd, b)),
                (tri(&c.q, b), tri(&c.qd, b)),
                dt,
                al,
            );
            rv = rv.max(r.turn.norm() / (wl * dt));
            if r.velocity > ra {
                (ra, ja) = (r.velocity, b);
            }
            if r.position > rp {
                (rp, jp) = (r.position, b);
            }
        }
        for i in 0..self.n {
            if self.in_ball[i] {
                continue;
            }
            let dq = if self.prismatic[i] {
                c.q[i] - p.q[i]
            } else {
                wrap_pi(c.q[i] - p.q[i])
            };
            rv = rv.max(dq.abs() / (l.qd_max[i] * dt));
            let a = (c.qd[i] - p.qd[i]).abs() / (l.qdd_max[i] * dt);
            if a > ra {
                (ra, ja) = (a, i);
            }
            let d = (dq - p.qd[i] * dt).abs() / (0.5 * l.qdd_max[i] * dt * dt);
            if d > rp {
                (rp, jp) = (d, i);
            }
        }
        let mut ok = true;
        if rp > STEP_TOL {
            s.position_steps += 1;
            ok = false;
        }
        if ra > STEP_TOL {
            s.velocity_jumps += 1;
            ok = false;
            let stopped = c.qd.iter().all(|v| *v == 0.0);
            if stopped && p.qd.iter().any(|v| *v != 0.0) {
                s.velocity_steps += 1;
            }
        }
        if (rv > 1.0 && rv > s.max_step_velocity_ratio)
            || (ra > STEP_TOL && ra > s.max_step_acceleration_ratio)
            || (rp > STEP_TOL && rp > s.max_position_step_ratio)
        {
            if s.worst_steps.len() >= 8 {
                s.worst_steps.remove(0);
            }
            s.worst_steps.push(format!(
                "cycle {} status {} (previous {}) state {}: |dq|/(qd_max dt) {rv:.3}, |dqd|/(qdd_max dt) {ra:.3} (joint {ja}), |dq - qd dt|/(qdd_max dt^2/2) {rp:.3} (joint {jp})",
                c.cycle, c.status, p.status, c.daemon_state
            ));
        }
        s.max_step_velocity_ratio = s.max_step_velocity_ratio.max(rv);
        s.max_step_acceleration_ratio = s.max_step_acceleration_ratio.max(ra);
        s.max_position_step_ratio = s.max_position_step_ratio.max(rp);
        s.step_velocity_over += (rv > 1.0) as u64;
        s.step_acceleration_over += (ra > 1.01) as u64;
        if !ok {
            let m = format!(
                "step from command {}: joint {ja} qd {} -> {} (|dqd|/(qdd_max dt) {ra:.3}), joint {jp} q {} -> {} with qd {} (|dq - qd dt|/(qdd_max dt^2/2) {rp:.3}); status {} -> {}",
                p.sequence, p.qd[ja], c.qd[ja], p.q[jp], c.q[jp], p.qd[jp], p.status, c.status
            );
            self.violation(c, m);
        }
        ok
    }

    /// Number of violations of the invariant.
    pub fn violations(&self) -> u64 {
        self.s.violations()
    }
}

// ---------------------------------------------------------------------------------------------
// The real loop on a simulated clock
// ---------------------------------------------------------------------------------------------

/// Counters of the loop as the fuzz reports them: the daemon's own counters
/// ([`motiongen_daemon::counters::Counters`], read after the block) plus the controller calls
/// the fuzz's wrapper saw.
#[derive(Clone, Debug, Default)]
pub struct LoopCounters {
    /// Periods elapsed (executed or skipped).
    pub cycles: u64,
    /// Periods executed (= commands produced).
    pub executed: u64,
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
    /// Ignored: another publisher than the live stream's.
    pub rejected_publisher: u64,
    /// Stale-stream events.
    pub stale_events: u64,
    /// Periods skipped.
    pub skipped_periods: u64,
    /// Overruns (late periods), wake-up / compute.
    pub overruns_wakeup: u64,
    /// See `overruns_wakeup`.
    pub overruns_compute: u64,
    /// Late periods executed back-to-back (catch-up policy).
    pub catch_up_cycles: u64,
    /// Deadline misses (late + skipped periods).
    pub deadline_misses: u64,
    /// Malformed setpoints handed straight to `step`, past the loop's checks.
    pub bypassed: u64,
}

impl LoopCounters {
    fn from_status(s: &DaemonStatus) -> Self {
        Self {
            cycles: s.cycles,
            executed: s.steps,
            accepted: s.setpoints_accepted,
            superseded: s.setpoints_superseded,
            rejected_abi: s.rejected_abi,
            rejected_sequence: s.rejected_sequence,
            rejected_mode: s.rejected_mode,
            rejected_non_finite: s.rejected_non_finite,
            rejected_publisher: s.rejected_publisher,
            stale_events: s.stale_events,
            skipped_periods: s.skipped_periods,
            overruns_wakeup: s.overruns_wakeup,
            overruns_compute: s.overruns_compute,
            catch_up_cycles: s.catch_up_cycles,
            deadline_misses: s.deadline_misses,
            ..Default::default()
        }
    }
}

/// A fresh [`Shared`] for a simulated loop (nobody else reads it).
pub fn sim_shared(cfg: &LoopConfig) -> Shared {
    let mut c = cfg.clone();
    c.log_queue_capacity = c.log_queue_capacity.max(16);
    c.command_queue_capacity = c.command_queue_capacity.max(4);
    Shared::new(&c)
}

/// Per-publisher buffer of the setpoint subscriber (iceoryx2 keeps the newest this many per
/// connection; safe overflow drops the oldest).
const SUB_BUFFER: usize = qos::SETPOINT.subscriber_buffer_size;

/// What the simulated clients published since the loop last drained: the iceoryx2 subscriber's
/// buffers in one preallocated queue, with the same overflow rule (newest
/// [`qos::SETPOINT`]`.subscriber_buffer_size` per publisher kept). Publishing within capacity
/// does not allocate.
pub struct Inbox {
    q: VecDeque<(PublisherKey, TaskSetpoint)>,
    /// Setpoints lost to a full subscriber buffer (oldest dropped).
    pub overflow: u64,
}

impl Default for Inbox {
    fn default() -> Self {
        Self::new()
    }
}

impl Inbox {
    /// Empty, room for every publisher's buffer.
    pub fn new() -> Self {
        Self {
            q: VecDeque::with_capacity(SUB_BUFFER * qos::SETPOINT.max_publishers + 1),
            overflow: 0,
        }
    }

    /// `key` publishes `sp`.
    pub fn publish(&mut self, key: PublisherKey, sp: TaskSetpoint) {
        if self.q.iter().filter(|(k, _)| *k == key).count() >= SUB_BUFFER {
            if let Some(i) = self.q.iter().position(|(k, _)| *k == key) {
                self.q.remove(i);
                self.overflow += 1;
            }
        }
        if self.q.len() == self.q.capacity() {
            // More publishers than the service allows: the oldest is lost.
            self.q.pop_front();
            self.overflow += 1;
        }
        self.q.push_back((key, sp));
    }

    /// Buffered setpoints.
    pub fn len(&self) -> usize {
        self.q.len()
    }

    /// Nothing buffered.
    pub fn is_empty(&self) -> bool {
        self.q.is_empty()
    }
}

/// The loop's [`SetpointSource`] over an [`Inbox`].
pub struct SimSource<'a>(pub &'a RefCell<Inbox>);

impl SetpointSource for SimSource<'_> {
    fn try_next(&mut self) -> Result<Option<(PublisherKey, TaskSetpoint)>, ()> {
        Ok(self.0.borrow_mut().q.pop_front())
    }
}

/// What the fuzz world scripts for the next controller call (set during the loop's sleep,
/// taken by [`Scripted`] in the next period).
#[derive(Default)]
pub struct Script {
    /// A malformed setpoint to hand straight to `step` instead of the loop's (if tracking).
    pub bypass: Cell<Option<TaskSetpoint>>,
    /// A perturbation of the controller state, applied before the next call.
    pub inject: Cell<Option<InjectedFault>>,
    /// Simulated compute time of the next call, ns (added to the simulated clock).
    pub compute_ns: Cell<u64>,
    /// `step` calls.
    pub steps: Cell<u64>,
    /// `controlled_stop` calls.
    pub stops: Cell<u64>,
    /// Setpoints handed past the loop's checks.
    pub bypassed: Cell<u64>,
    /// `at_rest` of the most recent `controlled_stop`.
    pub at_rest: Cell<bool>,
}

/// The fuzz's [`CycleController`]: the real motion layer of a robot ([`MotionController`] of
/// the hexapod by default, [`ArmMotion`] of a 6R arm) plus what the world scripts per cycle
/// (malformed setpoints past the loop's checks, state perturbations, compute time).
/// Allocation-free: everything it adds is `Cell`s.
pub struct Scripted<'a, K: PointingModel<N> = HexapodModel, const N: usize = NQ> {
    /// The motion controller.
    pub ctl: PointingMotion<K, N>,
    /// The script.
    pub script: &'a Script,
    /// The simulated clock's time (advanced by the scripted compute time).
    pub time: &'a Cell<u64>,
}

impl<K: PointingModel<N>, const N: usize> Scripted<'_, K, N> {
    #[inline]
    fn before(&mut self) {
        if let Some(f) = self.script.inject.take() {
            self.ctl.inject_fault(f);
        }
    }
    #[inline]
    fn after(&self) {
        let dt = self.script.compute_ns.take();
        self.time.set(self.time.get() + dt);
    }
}

impl<K: PointingModel<N>, const N: usize> CycleController for Scripted<'_, K, N> {
    fn warm_up(&mut self) {
        self.ctl.warm_up();
    }

    fn step(
        &mut self,
        setpoint: Option<&TaskSetpoint>,
        info: &CycleInfo,
        cmd: &mut JointCommand,
    ) -> StatusCode {
        self.before();
        let s = self.script;
        s.steps.set(s.steps.get() + 1);
        let code = match s.bypass.take() {
            Some(b) => {
                s.bypassed.set(s.bypassed.get() + 1);
                self.ctl.step(Some(&b), info, cmd)
            }
            None => self.ctl.step(setpoint, info, cmd),
        };
        self.after();
        code
    }

    fn superseded(&mut self, setpoint: &TaskSetpoint) {
        self.ctl.superseded(setpoint)
    }

    fn pending_samples(&self) -> u64 {
        self.ctl.pending_samples()
    }

    fn job(
        &mut self,
        action: motiongen_daemon::controller::JobAction,
    ) -> motiongen_daemon::controller::JobAnswer {
        self.ctl.job(action)
    }

    fn job_progress(&self) -> motiongen_daemon::controller::JobProgress {
        self.ctl.job_progress()
    }

    fn controlled_stop(&mut self, info: &CycleInfo, cmd: &mut JointCommand) -> StopStatus {
        self.before();
        let s = self.script;
        s.stops.set(s.stops.get() + 1);
        s.bypass.set(None); // only meaningful while tracking
        let r = self.ctl.controlled_stop(info, cmd);
        s.at_rest.set(r.at_rest);
        self.after();
        r
    }
}

/// Simulated time at which every simulated loop starts (any value; far from 0).
pub const SIM_T0_NS: u64 = 1_000_000_000_000;

/// The real daemon loop ([`rt_loop::Loop`], the code of [`rt_loop::run`]) executed one period at
/// a time on a simulated clock, for tests that choose each period's input after looking at the
/// previous command: what arrives per period, from which publisher, how late the loop wakes.
pub struct SimLoop {
    /// The loop's shared state (counters, command queue).
    pub shared: Shared,
    /// The loop's configuration.
    pub cfg: LoopConfig,
    lp: Option<rt_loop::Loop>,
    clock: StepClock,
    inbox: RefCell<Inbox>,
    /// The publisher of [`Self::cycle`]'s messages.
    pub key: PublisherKey,
    thread: std::thread::Thread,
}

/// The clock of [`SimLoop`]: on time, or late by what the harness asked for the next wake-up.
struct StepClock {
    now: u64,
    late_ns: u64,
}

impl motiongen_daemon::clock::Clock for StepClock {
    fn now_ns(&mut self) -> u64 {
        self.now
    }
    fn sleep_until_ns(&mut self, deadline_ns: u64) {
        self.now = self.now.max(deadline_ns) + std::mem::take(&mut self.late_ns);
    }
}

/// Records the `at_rest` of the controller's stop calls for [`SimLoop::cycle`].
struct Observed<'c, C> {
    inner: &'c mut C,
    at_rest: bool,
}

impl<C: CycleController> CycleController for Observed<'_, C> {
    fn warm_up(&mut self) {
        self.inner.warm_up()
    }
    fn step(
        &mut self,
        sp: Option<&TaskSetpoint>,
        info: &CycleInfo,
        cmd: &mut JointCommand,
    ) -> StatusCode {
        self.at_rest = false;
        self.inner.step(sp, info, cmd)
    }
    fn superseded(&mut self, sp: &TaskSetpoint) {
        self.inner.superseded(sp)
    }
    fn pending_samples(&self) -> u64 {
        self.inner.pending_samples()
    }
    fn job(
        &mut self,
        action: motiongen_daemon::controller::JobAction,
    ) -> motiongen_daemon::JobAnswer {
        self.inner.job(action)
    }
    fn job_progress(&self) -> motiongen_daemon::JobProgress {
        self.inner.job_progress()
    }
    fn controlled_stop(&mut self, info: &CycleInfo, cmd: &mut JointCommand) -> StopStatus {
        let r = self.inner.controlled_stop(info, cmd);
        self.at_rest = r.at_rest;
        r
    }
}

impl SimLoop {
    /// A loop with `cfg` (of the world's daemon config), not started yet.
    pub fn new(cfg: &LoopConfig) -> Self {
        Self {
            shared: sim_shared(cfg),
            cfg: cfg.clone(),
            lp: None,
            clock: StepClock {
                now: SIM_T0_NS,
                late_ns: 0,
            },
            inbox: RefCell::new(Inbox::new()),
            key: PublisherKey(1),
            thread: std::thread::current(),
        }
    }

    /// The next wake-up comes `ns` late (≥ one period: the loop skips or catches up periods).
    pub fn wake_late(&mut self, ns: u64) {
        self.clock.late_ns = ns;
    }

    /// Ask for the shutdown (SIGTERM): the next periods are a controlled stop, and the loop ends
    /// at rest.
    pub fn shutdown(&self) {
        self.shared.stop.store(true, Relaxed);
    }

    /// `msgs` (oldest first) are published by `key` before the next period.
    pub fn publish(&mut self, key: PublisherKey, msgs: &[TaskSetpoint]) {
        let mut b = self.inbox.borrow_mut();
        for m in msgs {
            b.publish(key, *m);
        }
    }

    /// Whether the loop has ended (a shutdown completed).
    pub fn finished(&self) -> bool {
        self.lp.is_none() && self.shared.counters.loop_done.load(Relaxed)
    }

    /// One period of the real loop with `msgs` (oldest first) arriving from [`Self::key`]:
    /// returns the period's command and, for a controlled-stop period, whether the controller
    /// reported rest. `None` once the loop has ended (a shutdown completed).
    pub fn cycle<C: CycleController>(
        &mut self,
        ctl: &mut C,
        msgs: &[TaskSetpoint],
    ) -> Option<(JointCommand, bool)> {
        if self.finished() {
            return None;
        }
        self.publish(self.key, msgs);
        let lp = self
            .lp
            .get_or_insert_with(|| rt_loop::Loop::start(&mut self.clock, &self.shared, &self.cfg));
        let mut obs = Observed {
            inner: ctl,
            at_rest: false,
        };
        let go_on = lp.period(
            &mut obs,
            &mut SimSource(&self.inbox),
            &mut self.clock,
            &self.shared,
            &self.cfg,
            &self.thread,
        );
        if !go_on {
            if let Some(l) = self.lp.take() {
                l.finish(&self.shared);
            }
            self.shared.counters.loop_done.store(true, Relaxed);
        }
        let mut cmd = None;
        while let Some(s) = self.shared.commands.pop() {
            cmd = Some(s.cmd);
        }
        while self.shared.events.pop().is_some() {}
        cmd.map(|c| (c, obs.at_rest))
    }

    /// The loop's counters as a status record.
    pub fn status(&self) -> DaemonStatus {
        self.shared.counters.snapshot(self.clock.now)
    }
}

/// How the simulated client publishes, relative to the loop's period (plus the generator's own
/// stream jitter: lost, late, stalled samples, phase slips, two in one period).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ClientTiming {
    /// One setpoint per period.
    Nominal,
    /// Twice the loop rate: two setpoints per period, consecutive sequences, samples dt/2 apart.
    Double,
    /// Ten times the loop rate (10 kHz).
    Tenfold,
    /// Half the loop rate: one setpoint every other period, samples 2·dt apart.
    Half,
    /// Bursts: the client's setpoints are held back 1–8 periods, then arrive together (the
    /// subscriber keeps the newest 16 per publisher); 2× the loop rate.
    Bursty,
    /// Client stalls of 5–40 ms, then resumes either continuing the stream where it stopped
    /// (late from then on) or jumping ahead to the wall-clock sample; more late wake-ups of the
    /// loop (skipped periods) and compute overruns; catch-up policy in odd blocks.
    Stalling,
}

impl ClientTiming {
    /// Client ticks per `den` loop periods: (num, den).
    pub fn rate(self) -> (u64, u64) {
        match self {
            ClientTiming::Nominal | ClientTiming::Stalling => (1, 1),
            ClientTiming::Double | ClientTiming::Bursty => (2, 1),
            ClientTiming::Tenfold => (10, 1),
            ClientTiming::Half => (1, 2),
        }
    }

    /// Short name.
    pub fn name(self) -> &'static str {
        match self {
            ClientTiming::Nominal => "1x",
            ClientTiming::Double => "2x",
            ClientTiming::Tenfold => "10x",
            ClientTiming::Half => "0.5x",
            ClientTiming::Bursty => "bursts",
            ClientTiming::Stalling => "stalls",
        }
    }

    /// Every mode.
    pub const ALL: [ClientTiming; 6] = [
        ClientTiming::Nominal,
        ClientTiming::Double,
        ClientTiming::Tenfold,
        ClientTiming::Half,
        ClientTiming::Bursty,
        ClientTiming::Stalling,
    ];
}

/// Timing events the fuzz world produced (per kind), for the report.
#[derive(Clone, Debug, Default)]
pub struct TimingCounts {
    /// Late wake-ups of the loop injected (0.3–4 periods).
    pub late_wakeups: u64,
    /// Compute stalls injected (0.5–2 periods).
    pub compute_stalls: u64,
    /// Client stalls resumed continuing the stream, and jumping ahead to the wall clock.
    pub client_stalls: [u64; 2],
    /// Bursts.
    pub bursts: u64,
    /// Setpoints lost to a full subscriber buffer.
    pub overflow: u64,
    /// Setpoints sent by a second (foreign) publisher.
    pub foreign: u64,
}

/// The foreign publisher of the fuzz (a second client).
const FOREIGN: PublisherKey = PublisherKey(0xF0E1_0000);

/// The simulated world of one fuzz block, run by the [`SimClock`] while the real loop sleeps:
/// checks every command the loop enqueued, then runs the client(s) up to the next wake-up.
struct FuzzWorld<'a, 'f> {
    shared: &'a Shared,
    inbox: &'a RefCell<Inbox>,
    script: &'a Script,
    gen: Generator,
    inv: Invariant,
    rng: Rng,
    timing: ClientTiming,
    period_ns: u64,
    tick_ns: u64,
    next_tick_ns: u64,
    stall_until_ns: u64,
    stall_continue: bool,
    burst_until_ns: u64,
    held: Vec<TaskSetpoint>,
    msgs: Vec<TaskSetpoint>,
    stream: u64,
    last: Option<JointCommand>,
    sleeps: u64,
    cycles: u64,
    counts: TimingCounts,
    incomplete: bool,
    on_command: &'f mut dyn FnMut(&JointCommand),
    window: Option<&'f dyn Fn(bool)>,
    trace: bool,
    jobs: Option<JobFuzz>,
}

impl FuzzWorld<'_, '_> {
    fn key(&self) -> PublisherKey {
        PublisherKey(0x100 + self.stream as u128)
    }

    /// Check and record every command the loop enqueued since the last sleep.
    fn collect(&mut self) {
        while let Some(s) = self.shared.commands.pop() {
            let c = s.cmd;
            let ok = self.inv.check(&c);
            if self.trace && (self.last.is_none_or(|l| l.status != c.status) || !ok) {
                eprintln!(
                    "cycle {} status {} state {} ok {ok} ep {:?} x {:?}",
                    c.cycle, c.status, c.daemon_state, self.gen.ep, c.x
                );
            }
            (self.on_command)(&c);
            self.last = Some(c);
        }
        while let Some(e) = self.shared.events.pop() {
            if matches!(e, LogEvent::StopIncomplete { .. }) {
                self.incomplete = true;
            }
        }
    }

    /// Run the client(s) for every client tick before `wake_ns`.
    fn clients(&mut self, wake_ns: u64) {
        let direct_scale = self.gen.g.rate;
        while self.next_tick_ns < wake_ns {
            let t = self.next_tick_ns;
            self.next_tick_ns += self.tick_ns;
            if self.jobs.as_ref().is_some_and(|j| j.quiet) {
                // A job holds the robot: the stream's samples pass unsent, but for a stray one
                // now and then (refused during a job, or a `stop`, which aborts it).
                self.gen.now_ns = t;
                self.gen.tick(self.last.as_ref(), &mut self.msgs);
                if self.rng.chance(1.0 / 3000.0) {
                    let key = self.key();
                    let mut inbox = self.inbox.borrow_mut();
                    for m in &self.msgs {
                        inbox.publish(key, *m);
                    }
                }
                continue;
            }
            if t < self.stall_until_ns {
                if !self.stall_continue {
                    // Jumping ahead: the stream's samples pass, nothing is sent.
                    self.gen.now_ns = t;
                    self.gen.tick(self.last.as_ref(), &mut self.msgs);
                }
                continue;
            }
            match self.timing {
                ClientTiming::Stalling if self.rng.chance(1.0 / 1500.0) => {
                    self.stall_until_ns = t + self.rng.between(5, 40) * 1_000_000;
                    self.stall_continue = self.rng.chance(0.5);
                    self.counts.client_stalls[!self.stall_continue as usize] += 1;
                    continue;
                }
                ClientTiming::Bursty
                    if t >= self.burst_until_ns && self.rng.chance(1.0 / 400.0) =>
                {
                    self.burst_until_ns = t + self.rng.between(1, 8) * self.period_ns;
                    self.counts.bursts += 1;
                }
                _ => {}
            }
            if self.rng.chance(0.0002 / direct_scale) {
                // A second client publishes (ignored while the stream is live; may take the
                // lock when none is).
                self.counts.foreign += 1;
                let sp = TaskSetpoint::new(
                    1 + self.rng.below(1000),
                    t,
                    SetpointMode::Hold,
                    [0.0; 5],
                    [0.0; 5],
                    [0.0; 5],
                );
                self.inbox.borrow_mut().publish(FOREIGN, sp);
            }
            self.gen.now_ns = t;
            let new_streams = self.gen.counts.new_streams;
            let (bypass, inject) = self.gen.tick(self.last.as_ref(), &mut self.msgs);
            if self.gen.counts.new_streams != new_streams {
                self.stream += 1; // a restarted client is a new publisher
            }
            if bypass.is_some() {
                self.script.bypass.set(bypass);
            }
            if inject.is_some() {
                self.script.inject.set(inject);
            }
            let key = self.key();
            if t < self.burst_until_ns {
                self.held.extend_from_slice(&self.msgs);
            } else {
                let mut inbox = self.inbox.borrow_mut();
                for m in self.held.drain(..).chain(self.msgs.iter().copied()) {
                    inbox.publish(key, m);
                }
            }
        }
        if self.next_tick_ns >= self.burst_until_ns && !self.held.is_empty() {
            let key = self.key();
            let mut inbox = self.inbox.borrow_mut();
            for m in self.held.drain(..) {
                inbox.publish(key, m);
            }
        }
    }
}

impl SimWorld for FuzzWorld<'_, '_> {
    fn sleep(&mut self, _now_ns: u64, deadline_ns: u64) -> u64 {
        if let Some(w) = self.window {
            w(false);
        }
        self.collect();
        self.sleeps += 1;
        let mut wake = deadline_ns;
        if self.sleeps > self.cycles {
            self.shared.stop.store(true, Relaxed);
        } else {
            let stalling = self.timing == ClientTiming::Stalling;
            let f = if stalling { 10.0 } else { 1.0 };
            if self.rng.chance(0.0005 * f) {
                self.counts.late_wakeups += 1;
                wake += (self.rng.range(0.3, 4.0) * self.period_ns as f64) as u64;
            }
            if self.rng.chance(0.0003 * f) {
                self.counts.compute_stalls += 1;
                let c = (self.rng.range(0.5, 2.0) * self.period_ns as f64) as u64;
                self.script.compute_ns.set(c);
            }
            if let Some(j) = self.jobs.as_mut() {
                j.period(self.shared);
            }
            self.clients(wake);
        }
        if let Some(w) = self.window {
            w(true);
        }
        wake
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

/// The robot of a generator (its robot-specific targets: near a limit, near a singularity).
#[derive(Clone, Copy, Debug)]
enum GenRobot {
    Hexapod(HexapodModel),
    /// A 6R arm and its start joints.
    Arm {
        model: SerialModel,
        q0: Vector6<f64>,
    },
}

/// Static inputs of the generator.
pub struct GenSetup {
    robot: GenRobot,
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
    /// Generator ticks (client samples) per loop period: episode lengths scale with it, so an
    /// episode lasts as long in time at any client rate.
    rate: f64,
}

impl GenSetup {
    /// For a world's config; `direct`: allow bypass and injections.
    pub fn new(world: World, cfg: &AppConfig, direct: bool) -> Result<Self, String> {
        let (center, half) = world.envelope(cfg);
        let traj = match world {
            World::Ur5 => {
                // The arm's "milling" path: the UR5 path of `motiongen demo --robot ur5`.
                let (model, _) = crate::cli_arm::arm_of(cfg)?;
                Some(crate::cli_arm::ur5_task_trajectory(&model, 1)?)
            }
            World::Milling | World::MillingAltGains => {
                let scen = parse_scenario(DEMO_SCENARIO, "embedded milling_bezel_30ms.toml")
                    .map_err(|e| e.to_string())?;
                Some(TaskTrajectory::from_scenario(&scen).map_err(|e| e.to_string())?)
            }
            _ => None,
        };
        // The path and its waypoint arrival times.
        let milling = traj.map(|traj| {
            let times = match &traj {
                TaskTrajectory::Multipoint(c) => (0..c.num_segments())
                    .filter_map(|i| c.waypoint_arrival_s(i))
                    .collect(),
                TaskTrajectory::Static { .. } => vec![0.0],
            };
            (traj, times)
        });
        let robot = match &cfg.model {
            DaemonModel::Hexapod(m) => GenRobot::Hexapod(*m),
            DaemonModel::Arm { model, q0_rad } => GenRobot::Arm {
                model: *model,
                q0: *q0_rad,
            },
        };
        Ok(Self {
            robot,
            dt_s: cfg.motion.controller.dt_s,
            v_max: cfg.motion.task_v_max,
            a_max: cfg.motion.task_a_max,
            jump_tol: cfg.motion.jump_tolerance,
            gimbal_margin_rad: cfg.motion.gimbal_margin_rad,
            center,
            half,
            milling,
            direct,
            rate: 1.0,
        })
    }

    /// The client publishes `num` samples per `den` loop periods (sample time dt·den/num).
    pub fn with_rate(mut self, num: u64, den: u64) -> Self {
        self.rate = num as f64 / den as f64;
        self.dt_s /= self.rate;
        self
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
    last_fb_sequence: u64,
    /// Publication time of this tick's setpoints (their `timestamp_ns`), set by the driver.
    pub now_ns: u64,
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
            last_fb_sequence: 0,
            now_ns: 0,
            counts: GenCounts::default(),
        }
    }

    /// A duration of between `a` and `b` loop periods, in ticks.
    fn dur(&mut self, a: u64, b: u64) -> u32 {
        let n = self.rng.between(a, b) as f64 * self.g.rate;
        (n.round() as u32).max(1)
    }

    /// `n` loop periods in ticks.
    fn periods(&self, n: u64) -> u32 {
        ((n as f64 * self.g.rate).round() as u32).max(1)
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
        TaskSetpoint::new(s, self.now_ns, mode, y, yd, ydd)
    }

    fn random_pose(&mut self) -> Vector5<f64> {
        let (c, h) = (self.g.center, self.g.half);
        Vector5::from_fn(|i, _| c[i] + h[i] * self.rng.range(-1.0, 1.0))
    }

    /// z such that the longest (or shortest) leg of `model` is `target` at (y, φz): bisection.
    fn z_for_leg(
        model: &HexapodModel,
        y: &Vector5<f64>,
        phi_z: f64,
        longest: bool,
        target: f64,
    ) -> f64 {
        let f = |z: f64| {
            let l = model.leg_lengths_m(&Vector6::new(y[0], y[1], z, y[3], y[4], phi_z));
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
        match (class, self.g.robot) {
            (1, GenRobot::Hexapod(model)) => {
                let lim = model.limits;
                let longest = self.rng.chance(0.5);
                let d = self.rng.range(-0.002, 0.002);
                let target = if longest {
                    lim.stroke_max_m - d
                } else {
                    lim.stroke_min_m + d
                };
                y[2] = Self::z_for_leg(&model, &y, phi_z, longest, target);
            }
            (1, GenRobot::Arm { model, q0 }) => {
                // The pose of the start joints with one joint at (±2 mrad) a position limit. The
                // UR5's are a full turn each way, so this is the pose of that joint near 0: a
                // large reorientation of the arm, which the IK from the current joints reaches
                // on its own branch (or the target is refused) — an arm in the envelope cannot
                // come near a position limit.
                let l = PointingModel::<6>::limits_of(&model);
                let j = self.rng.below(6) as usize;
                let d = self.rng.range(-0.002, 0.002);
                let mut q = q0;
                q[j] = if self.rng.chance(0.5) {
                    l.q_max[j] - d
                } else {
                    l.q_min[j] + d
                };
                let x = model.fk_x(&q);
                y = Vector5::new(x[0], x[1], x[2], x[3], x[4]);
            }
            (2, _) => {
                let m = self.g.gimbal_margin_rad;
                y[4] = self.rng.sign()
                    * (std::f64::consts::FRAC_PI_2 - m + self.rng.range(-0.5, 0.5) * DEG);
            }
            (3, _) => match self.rng.below(3) {
                0 => y[2] += self.rng.sign() * self.rng.range(0.3, 0.8),
                1 => y[0] = self.rng.sign() * self.rng.range(0.6, 2.0),
                _ => y[3] = self.rng.sign() * self.rng.range(70.0, 89.0) * DEG,
            },
            (4, _) => {
                let i = self.rng.below(5) as usize;
                y[i] = self.rng.sign() * 10f64.powf(self.rng.range(3.0, 300.0));
            }
            (5, GenRobot::Arm { model, q0 }) => {
                // The arm's wrist singularity (joint 5 at 0: axes 4 and 6 aligned) from the
                // start joints, or near it.
                let mut q = q0;
                q[4] = if self.rng.chance(0.5) {
                    self.rng.range(-1e-3, 1e-3)
                } else {
                    0.0
                };
                let x = model.fk_x(&q);
                y = Vector5::new(x[0], x[1], x[2], x[3], x[4]);
            }
            (5, _) => {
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
                    left: self.dur(200, 3000),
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
                    left: self.periods(10_000),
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
                    left: self.periods(3000),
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
                    left: self.periods(3000),
                    then: TrackKind::Wall { v, t_ramp_s },
                }
            }
            75..=79 => {
                self.counts.episodes[4] += 1;
                Episode::Hold {
                    left: self.dur(10, 600),
                    stop: false,
                }
            }
            80..=84 => {
                self.counts.episodes[5] += 1;
                Episode::Hold {
                    left: self.dur(10, 600),
                    stop: true,
                }
            }
            85..=94 => {
                self.counts.episodes[6] += 1;
                Episode::Silence {
                    left: self.dur(1, 150),
                }
            }
            _ => {
                self.counts.episodes[7] += 1;
                Episode::Garbage {
                    left: self.dur(1, 50),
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
            self.now_ns,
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
        // Counters of feedback (still, at goal) advance once per new command, whatever the
        // client's rate.
        let seq = fb.map_or(0, |c| c.sequence);
        let fresh = seq != self.last_fb_sequence;
        self.last_fb_sequence = seq;
        if fresh {
            if x[..5] == self.last_x[..5] {
                self.still += 1;
            } else {
                self.still = 0;
            }
        }
        self.last_x = x;
        let phi_z = if x[5].is_finite() { x[5] } else { 0.0 };
        let mut bypass = None;
        let mut inject = None;
        if self.g.direct {
            let r = self.g.rate;
            if self.rng.chance(0.002 / r) {
                self.counts.bypass += 1;
                bypass = Some(self.garbage());
            }
            if self.rng.chance(0.0005 / r) {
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
                let at_goal = match (at, fresh) {
                    (false, _) => 0,
                    (true, true) => at_goal + 1,
                    (true, false) => at_goal,
                };
                if left == 0 || at_goal > 20 {
                    self.ep = match then {
                        Some(t) if at_goal > 20 => Episode::WaitRest {
                            left: self.periods(100),
                            then: t,
                        },
                        _ => Episode::Idle,
                    };
                } else {
                    if self.rng.chance(0.97) {
                        let m = self.msg(SetpointMode::Target, goal, [0.0; 5], [0.0; 5]);
                        out.push(m);
                    }
                    // Retarget mid-way now and then.
                    let goal = if then.is_none() && self.rng.chance(0.0005 / self.g.rate) {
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
                        n: self.dur(100, 4000) as u64,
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
                            stall = self.dur(2, 80);
                            send = false;
                        }
                        _ => {
                            self.counts.jitter[3] += 1;
                            slip = self.dur(1, 200);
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
// Direct drive: the real loop, a simulated clock, no IPC
// ---------------------------------------------------------------------------------------------

/// One block of the fuzz: a robot world, a client timing, an overrun policy.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Block {
    /// Robot, start pose, gains.
    pub world: World,
    /// How the client publishes.
    pub timing: ClientTiming,
    /// The loop's overrun policy is catch-up (else skip).
    pub catch_up: bool,
    /// The world also plays the job thread: path jobs loaded, started, fed, paused, resumed
    /// and aborted at random beside the streams ([`JobCounts`]; the Sec. 6.2 hexapod worlds and
    /// the UR5: [`fuzz_job_plan`]).
    pub jobs: bool,
}

impl Block {
    /// "world/timing[/catch-up][/jobs]".
    pub fn name(&self) -> String {
        format!(
            "{}/{}{}{}",
            self.world.name(),
            self.timing.name(),
            if self.catch_up { "/catch-up" } else { "" },
            if self.jobs { "/jobs" } else { "" }
        )
    }
}

/// The order blocks of the fuzz cycle through: every robot world at 1×, then the client
/// timings (2×, 10×, 0.5×, bursts, stalls with both policies) in the milling and singular
/// worlds.
pub const ROTATION: [Block; 12] = {
    const fn b(world: World, timing: ClientTiming, catch_up: bool) -> Block {
        Block {
            world,
            timing,
            catch_up,
            jobs: false,
        }
    }
    use ClientTiming::*;
    [
        b(World::Milling, Nominal, false),
        b(World::Milling, Tenfold, false),
        b(World::MillingAltGains, Nominal, false),
        b(World::Milling, Double, false),
        b(World::Singular, Nominal, false),
        b(World::Milling, Half, false),
        b(World::SingularFixedPhiZ, Nominal, false),
        b(World::Milling, Bursty, false),
        b(World::Milling, Stalling, true),
        b(World::MillingAltGains, Tenfold, false),
        b(World::Singular, Stalling, false),
        b(World::MillingAltGains, Bursty, true),
    ]
};

/// The blocks of the 6R-arm fuzz ([`World::Ur5`], [`fuzz_arm`]): the UR5 at every client
/// timing (1×, 2×, 10×, 0.5×, bursts, stalls with both overrun policies), then with path jobs
/// (stalls and bursts, as [`JOB_BLOCKS`]). Apart from [`ROTATION`], whose block numbers the
/// long runs compare (docs/faults.md).
pub const ARM_BLOCKS: [Block; 9] = {
    const fn b(timing: ClientTiming, catch_up: bool, jobs: bool) -> Block {
        Block {
            world: World::Ur5,
            timing,
            catch_up,
            jobs,
        }
    }
    use ClientTiming::*;
    [
        b(Nominal, false, false),
        b(Double, false, false),
        b(Tenfold, false, false),
        b(Half, false, false),
        b(Bursty, true, false),
        b(Stalling, false, false),
        b(Stalling, true, false),
        b(Stalling, false, true),
        b(Bursty, true, true),
    ]
};

/// Blocks with path jobs ([`Block::jobs`]): both Sec. 6.2 worlds, the client at 1×, in bursts
/// and with stalls (a stalled stream goes stale: the daemon idles, a job can start).
pub const JOB_BLOCKS: [Block; 3] = [
    Block {
        world: World::Milling,
        timing: ClientTiming::Stalling,
        catch_up: false,
        jobs: true,
    },
    Block {
        world: World::MillingAltGains,
        timing: ClientTiming::Nominal,
        catch_up: true,
        jobs: true,
    },
    Block {
        world: World::Milling,
        timing: ClientTiming::Bursty,
        catch_up: true,
        jobs: true,
    },
];

/// What the job side of a fuzz block did ([`Block::jobs`]).
#[derive(Clone, Debug, Default)]
pub struct JobCounts {
    /// Actions handed to the loop, by kind: load, start, feed, pause, resume, abort.
    pub actions: [u64; 6],
    /// Actions the loop or the controller refused (any `codes::JOB_*` ≠ 0).
    pub refused: u64,
    /// Jobs seen on the path (running), done, aborted, failed.
    pub running: u64,
    /// See `running`.
    pub done: u64,
    /// See `running`.
    pub aborted: u64,
    /// See `running`.
    pub failed: u64,
}

impl JobCounts {
    /// Add `other`'s counts to these.
    pub fn add(&mut self, other: &JobCounts) {
        for (x, y) in self.actions.iter_mut().zip(&other.actions) {
            *x += y;
        }
        self.refused += other.refused;
        self.running += other.running;
        self.done += other.done;
        self.aborted += other.aborted;
        self.failed += other.failed;
    }
}

/// The plan the job blocks of `world` load, planned once per process with the daemon's job
/// options (start φz free: the motion layer approaches the first waypoint itself, then turns φz
/// at rest). The hexapod: the paper's milling path, its first segment at the paper's 10 ms
/// timing. The UR5: the first two edges of its rectangle (`cli_bench::ur5_waypoints`, 50 mm/s,
/// 100 ms acceleration time) from the world's start joints.
pub fn fuzz_job_plan(world: World) -> Result<&'static motiongen_motion::JobPlan, String> {
    type Slot = std::sync::OnceLock<Result<motiongen_motion::JobPlan, String>>;
    static PLAN: Slot = std::sync::OnceLock::new();
    static ARM_PLAN: Slot = std::sync::OnceLock::new();
    if world == World::Ur5 {
        return ARM_PLAN
            .get_or_init(arm_job_plan)
            .as_ref()
            .map_err(|e| e.clone());
    }
    PLAN.get_or_init(|| {
        let cfg = World::Milling.config()?;
        let sc = parse_scenario(
            crate::cli_daemon::PAPER_SCENARIO,
            "embedded milling_bezel.toml",
        )
        .map_err(|e| e.to_string())?;
        let mut path =
            motiongen_planning::PathSpec::from_scenario(&sc).map_err(|e| e.to_string())?;
        path.waypoints.truncate(2);
        path.phi_z_hints_rad.truncate(2);
        path.dt_s = cfg.motion.controller.dt_s;
        let plan = motiongen_planning::plan(
            cfg.hexapod()?,
            &path,
            None,
            &crate::job_planner::job_plan_options(),
        )
        .map_err(|e| format!("the fuzz's job plan: {e}"))?;
        Ok(motiongen_motion::JobPlan {
            plan,
            from_current_pose: false,
            approach_segment: false,
        })
    })
    .as_ref()
    .map_err(|e| e.clone())
}

/// The UR5 world's job plan ([`fuzz_job_plan`]).
fn arm_job_plan() -> Result<motiongen_motion::JobPlan, String> {
    let cfg = World::Ur5.config()?;
    let (model, q0) = crate::cli_arm::arm_of(&cfg)?;
    let waypoints = crate::cli_bench::ur5_waypoints(&model, 1)[..3].to_vec();
    let path = motiongen_planning::PathSpec {
        phi_z_hints_rad: vec![0.0; waypoints.len()],
        waypoints,
        v_max_m_s: 0.05,
        v_max_rad_s: 10f64.to_radians(),
        t_acc_s: crate::cli_arm::UR5_STREAM_T_ACC_S,
        t_jerk_s: crate::cli_arm::UR5_STREAM_T_JERK_S,
        dt_s: cfg.motion.controller.dt_s,
    };
    let start = motiongen_planning::StartJoints {
        q: q0,
        phi_z_rad: model.fk_x(&q0)[5],
    };
    let plan = motiongen_planning::plan_from(
        &model,
        &path,
        None,
        Some(&start),
        &crate::job_planner::job_plan_options(),
    )
    .map_err(|e| format!("the UR5 fuzz's job plan: {e}"))?;
    Ok(motiongen_motion::JobPlan {
        plan,
        from_current_pose: false,
        approach_segment: false,
    })
}

/// The job thread's part in a fuzz block.
struct JobFuzz {
    plan: &'static motiongen_motion::JobPlan,
    rng: Rng,
    job_id: u64,
    token: u64,
    in_flight: bool,
    last_state: u32,
    counts: JobCounts,
    /// A job is ready or active: the streaming client falls silent (its stream goes stale, the
    /// daemon idles and a start can take), sending only a stray setpoint now and then.
    quiet: bool,
}

impl JobFuzz {
    /// One period of the job thread: take the loop's answer (dropping a retired plan here, in
    /// the world's code), follow the job's state, maybe hand the loop one action.
    fn period(&mut self, shared: &Shared) {
        use motiongen_daemon::controller::JobAction;
        use motiongen_ipc::JobState;
        while let Some((_, answer)) = shared.jobs_out.pop() {
            self.in_flight = false;
            if answer.result != 0 {
                self.counts.refused += 1;
            }
            drop(answer.retired);
        }
        let code = shared.counters.job_state.load(Relaxed);
        if code != self.last_state {
            self.last_state = code;
            match JobState::from_u32(code) {
                Some(JobState::Running) => self.counts.running += 1,
                Some(JobState::Done) => self.counts.done += 1,
                Some(JobState::Aborted) => self.counts.aborted += 1,
                Some(JobState::Failed) => self.counts.failed += 1,
                _ => {}
            }
        }
        let state = JobState::from_u32(code).unwrap_or(JobState::None);
        self.quiet = state == JobState::Ready || state.is_active();
        if self.in_flight {
            return;
        }
        let id = self.job_id;
        let r = &mut self.rng;
        let (kind, action) = if !state.is_active() {
            if state == JobState::Ready && r.chance(1.0 / 100.0) {
                (1, JobAction::Start { job_id: id })
            } else if state != JobState::Ready && r.chance(1.0 / 1500.0) {
                self.job_id += 1;
                let plan: motiongen_daemon::controller::PlanBox = Box::new(self.plan.clone());
                (
                    0,
                    JobAction::Load {
                        job_id: self.job_id,
                        plan,
                    },
                )
            } else if r.chance(1.0 / 20_000.0) {
                // A client with a wrong or stale id.
                (1, JobAction::Start { job_id: id + 1 })
            } else {
                return;
            }
        } else if r.chance(1.0 / 800.0) {
            let feed = match r.below(4) {
                0 => 0.0,
                1 => 1.0,
                _ => r.range(0.0, 1.0),
            };
            (2, JobAction::Feed { job_id: id, feed })
        } else if r.chance(1.0 / 3000.0) {
            (3, JobAction::Pause { job_id: id })
        } else if r.chance(1.0 / 1500.0) {
            (4, JobAction::Resume { job_id: id })
        } else if r.chance(1.0 / 12_000.0) {
            (5, JobAction::Abort { job_id: id })
        } else {
            return;
        };
        self.token += 1;
        match shared.jobs_in.push((self.token, action)) {
            Ok(()) => {
                self.in_flight = true;
                self.counts.actions[kind] += 1;
            }
            Err((_, a)) => drop(a),
        }
    }
}

/// Result of [`fuzz`].
#[derive(Clone, Debug, Default)]
pub struct FuzzReport {
    /// Seed.
    pub seed: u64,
    /// Periods elapsed (all blocks, shutdown stops and skipped periods included).
    pub cycles: u64,
    /// Wall time, s.
    pub seconds: f64,
    /// Blocks run per kind ([`Block::name`]).
    pub blocks: Vec<(String, u64)>,
    /// Output checks (all blocks).
    pub inv: InvariantStats,
    /// Loop counters (all blocks).
    pub lp: LoopCounters,
    /// Generator counts (all blocks).
    pub gen: GenCounts,
    /// Client and loop timing events (all blocks).
    pub timing: TimingCounts,
    /// Motion-layer rejections by code (all blocks).
    pub rejections: Vec<u64>,
    /// Shutdowns that did not reach rest within the loop's bound.
    pub shutdowns_incomplete: u64,
    /// Periods a shutdown stop took, maximum.
    pub max_shutdown_cycles: u64,
    /// Motion-layer fault handling (all blocks).
    pub events: MotionEvents,
    /// The gate's brake verification (all blocks).
    pub brakes: BrakeStats,
    /// Blocks whose motion layer published a brake that breaks the invariant:
    /// (block, kind, count).
    pub breach_blocks: Vec<(u64, String, u64)>,
    /// The job side of the job blocks ([`Block::jobs`]).
    pub jobs: JobCounts,
}

impl FuzzReport {
    /// Violations of the invariant (must be 0).
    pub fn violations(&self) -> u64 {
        self.inv.violations()
    }
}

fn add_stats(a: &mut InvariantStats, b: &InvariantStats) {
    a.commands += b.commands;
    a.non_finite += b.non_finite;
    a.outside_limits += b.outside_limits;
    a.off_manifold += b.off_manifold;
    a.sequence_errors += b.sequence_errors;
    a.position_steps += b.position_steps;
    a.velocity_jumps += b.velocity_jumps;
    a.velocity_steps += b.velocity_steps;
    a.unpaired += b.unpaired;
    a.max_residual = a.max_residual.max(b.max_residual);
    a.max_qd_ratio = a.max_qd_ratio.max(b.max_qd_ratio);
    a.max_qdd_ratio = a.max_qdd_ratio.max(b.max_qdd_ratio);
    a.max_step_velocity_ratio = a.max_step_velocity_ratio.max(b.max_step_velocity_ratio);
    a.max_step_acceleration_ratio = a
        .max_step_acceleration_ratio
        .max(b.max_step_acceleration_ratio);
    a.max_position_step_ratio = a.max_position_step_ratio.max(b.max_position_step_ratio);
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
    a.executed += b.executed;
    a.steps += b.steps;
    a.stops += b.stops;
    a.accepted += b.accepted;
    a.superseded += b.superseded;
    a.rejected_abi += b.rejected_abi;
    a.rejected_sequence += b.rejected_sequence;
    a.rejected_mode += b.rejected_mode;
    a.rejected_non_finite += b.rejected_non_finite;
    a.rejected_publisher += b.rejected_publisher;
    a.stale_events += b.stale_events;
    a.skipped_periods += b.skipped_periods;
    a.overruns_wakeup += b.overruns_wakeup;
    a.overruns_compute += b.overruns_compute;
    a.catch_up_cycles += b.catch_up_cycles;
    a.deadline_misses += b.deadline_misses;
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

fn add_timing(a: &mut TimingCounts, b: &TimingCounts) {
    a.late_wakeups += b.late_wakeups;
    a.compute_stalls += b.compute_stalls;
    a.client_stalls[0] += b.client_stalls[0];
    a.client_stalls[1] += b.client_stalls[1];
    a.bursts += b.bursts;
    a.overflow += b.overflow;
    a.foreign += b.foreign;
}

fn add_events(e: &mut MotionEvents, f: &MotionEvents) {
    e.drift_corrections += f.drift_corrections;
    e.stop_fallbacks += f.stop_fallbacks;
    e.invariant_breaches += f.invariant_breaches;
    e.slowed_retries += f.slowed_retries;
    e.gate_refusals += f.gate_refusals;
    e.jumps_blended += f.jumps_blended;
    e.track_partial += f.track_partial;
    for (a, b) in e.brake_rungs.iter_mut().zip(&f.brake_rungs) {
        *a += b;
    }
    e.continuation_probes += f.continuation_probes;
    e.continuation_refused += f.continuation_refused;
}

/// Cycles per block of [`fuzz`] (each block: a fresh controller and loop, the next [`Block`]).
pub const BLOCK_CYCLES: u64 = 20_000;

/// Run one block: the real daemon loop ([`rt_loop::run`]) on a simulated clock, driving a fresh
/// [`MotionController`] of `block.world` (wrapped in [`Scripted`]) for `cycles` executed
/// periods of the generator's streams at the block's client timing, then a shutdown stop.
/// `on_command` sees every command (after the invariant checked it). `window`, if given, is
/// called with `true` when the loop's code starts running (world code done) and `false` when
/// the world's code starts (the allocation test counts in between).
pub fn fuzz_block(
    block: Block,
    seed: u64,
    cycles: u64,
    on_command: &mut dyn FnMut(&JointCommand),
    window: Option<&dyn Fn(bool)>,
) -> Result<FuzzReport, String> {
    let mut cfg = block.world.config()?;
    // Both policies, whatever the configured default: skip in even blocks, catch-up in odd.
    cfg.daemon.loop_.overrun_policy = if block.catch_up {
        OverrunPolicy::CatchUp { max_cycles: 4 }
    } else {
        OverrunPolicy::Skip
    };
    match cfg.model {
        DaemonModel::Hexapod(m) => {
            let ctl = MotionController::new(&m, &cfg.motion)?;
            run_block(block, seed, cycles, on_command, window, &cfg, ctl)
        }
        DaemonModel::Arm { model, q0_rad } => {
            let ctl = ArmMotion::new_seeded(&model, &cfg.motion, &q0_rad)?;
            run_block(block, seed, cycles, on_command, window, &cfg, ctl)
        }
    }
}

/// [`fuzz_block`] with the world's config `cfg` and a fresh motion layer `motion` of its robot.
fn run_block<K: PointingModel<N>, const N: usize>(
    block: Block,
    seed: u64,
    cycles: u64,
    on_command: &mut dyn FnMut(&JointCommand),
    window: Option<&dyn Fn(bool)>,
    cfg: &AppConfig,
    motion: PointingMotion<K, N>,
) -> Result<FuzzReport, String> {
    let lc = cfg.daemon.loop_.clone();
    let time = Cell::new(SIM_T0_NS);
    let script = Script::default();
    let mut ctl = Scripted {
        ctl: motion,
        script: &script,
        time: &time,
    };
    ctl.warm_up();
    // Every cycle also checks that the next sample of the last command's verified brake is
    // admissible (brake.rs): one more brake sample per cycle, the same commands
    // (MOTIONGEN_FUZZ_PROBE=0 turns it off).
    ctl.ctl
        .set_continuation_probe(std::env::var("MOTIONGEN_FUZZ_PROBE").as_deref() != Ok("0"));
    let shared = sim_shared(&lc);
    let inbox = RefCell::new(Inbox::new());
    let (num, den) = block.timing.rate();
    let gen = Generator::new(
        seed,
        GenSetup::new(block.world, cfg, true)?.with_rate(num, den),
    );
    let tick_ns = lc.period_ns * den / num;
    let world = FuzzWorld {
        shared: &shared,
        inbox: &inbox,
        script: &script,
        gen,
        inv: Invariant::for_config(cfg),
        rng: Rng::new(seed ^ 0x7157_11AE),
        timing: block.timing,
        period_ns: lc.period_ns,
        tick_ns,
        // The client's ticks fall half a tick before the loop's releases.
        next_tick_ns: SIM_T0_NS + lc.period_ns - tick_ns / 2,
        stall_until_ns: 0,
        stall_continue: false,
        burst_until_ns: 0,
        held: Vec::with_capacity(4096),
        msgs: Vec::with_capacity(64),
        stream: 0,
        last: None,
        sleeps: 0,
        cycles,
        counts: TimingCounts::default(),
        incomplete: false,
        on_command,
        window,
        trace: std::env::var_os("MOTIONGEN_FUZZ_TRACE").is_some(),
        jobs: if block.jobs {
            Some(JobFuzz {
                plan: fuzz_job_plan(block.world)?,
                rng: Rng::new(seed ^ 0x10B5_F022),
                job_id: 0,
                token: 0,
                in_flight: false,
                last_state: 0,
                counts: JobCounts::default(),
                quiet: false,
            })
        } else {
            None
        },
    };
    let mut clock = SimClock::new(&time, world);
    let me = std::thread::current();
    if let Some(w) = window {
        w(true);
    }
    rt_loop::run(
        &mut ctl,
        &mut SimSource(&inbox),
        &mut clock,
        &shared,
        &lc,
        &me,
    );
    if let Some(w) = window {
        w(false);
    }
    let mut world = clock.world;
    world.collect(); // the last period's command
    let mut inv = world.inv;
    let rest = script.at_rest.get() && !world.incomplete;
    if let Some(c) = &world.last {
        // At rest means q̇ = q̈ = 0.
        if rest && c.qd.iter().chain(&c.qdd).any(|v| *v != 0.0) {
            inv.s.outside_limits += 1;
            inv.s
                .first_violation
                .get_or_insert("at_rest reported while moving".into());
        }
    }
    let status = shared.counters.snapshot(time.get());
    let mut lp = LoopCounters::from_status(&status);
    lp.steps = script.steps.get();
    lp.stops = script.stops.get();
    lp.bypassed = script.bypassed.get();
    let mut timing = world.counts;
    timing.overflow = inbox.borrow().overflow;
    Ok(FuzzReport {
        seed,
        cycles: status.cycles,
        blocks: vec![(block.name(), 1)],
        inv: inv.s,
        lp,
        gen: world.gen.counts,
        timing,
        rejections: ctl.ctl.rejections().to_vec(),
        shutdowns_incomplete: (!rest) as u64,
        max_shutdown_cycles: status.steps.saturating_sub(cycles),
        events: *ctl.ctl.events(),
        brakes: ctl.ctl.brake_stats(),
        jobs: world.jobs.map(|j| j.counts).unwrap_or_default(),
        ..Default::default()
    })
}

/// Add block `b`'s report `r` (block kind `name`) into `total`.
fn add_block(total: &mut FuzzReport, b: u64, name: &str, mut r: FuzzReport) {
    if r.events.invariant_breaches > 0 {
        total
            .breach_blocks
            .push((b, name.to_string(), r.events.invariant_breaches));
    }
    for w in r.inv.worst_steps.iter_mut() {
        *w = format!("block {b} ({name}): {w}");
    }
    if let Some(v) = r.inv.first_violation.as_mut() {
        *v = format!("block {b} ({name}): {v}");
    }
    total.cycles += r.cycles;
    add_stats(&mut total.inv, &r.inv);
    add_loop(&mut total.lp, &r.lp);
    add_gen(&mut total.gen, &r.gen);
    add_timing(&mut total.timing, &r.timing);
    for (x, y) in total.rejections.iter_mut().zip(&r.rejections) {
        *x += y;
    }
    total.shutdowns_incomplete += r.shutdowns_incomplete;
    add_events(&mut total.events, &r.events);
    total.brakes.verified += r.brakes.verified;
    total.brakes.samples += r.brakes.samples;
    total.brakes.phi_z_bound_engaged += r.brakes.phi_z_bound_engaged;
    total.brakes.longest = total.brakes.longest.max(r.brakes.longest);
    total.brakes.budget_exhausted += r.brakes.budget_exhausted;
    total.jobs.add(&r.jobs);
    total.max_shutdown_cycles = total.max_shutdown_cycles.max(r.max_shutdown_cycles);
    match total.blocks.iter_mut().find(|(w, _)| w == name) {
        Some(e) => e.1 += 1,
        None => total.blocks.push((name.to_string(), 1)),
    }
}

/// The direct-drive fuzz: `cycles` executed periods in blocks of [`BLOCK_CYCLES`] rotating
/// through [`ROTATION`], seeds derived from `seed`. `MOTIONGEN_FUZZ_ONLY_BLOCK=b` runs block b
/// only (to replay a report's block).
pub fn fuzz(cycles: u64, seed: u64) -> Result<FuzzReport, String> {
    fuzz_rotation(cycles, seed, &ROTATION)
}

/// The direct-drive fuzz of the 6R arm: as [`fuzz`], rotating through [`ARM_BLOCKS`] (block b
/// has the seed `seed·1000003 + b`, as in [`fuzz`]).
pub fn fuzz_arm(cycles: u64, seed: u64) -> Result<FuzzReport, String> {
    fuzz_rotation(cycles, seed, &ARM_BLOCKS)
}

/// [`fuzz`] over the blocks `rotation`.
pub fn fuzz_rotation(cycles: u64, seed: u64, rotation: &[Block]) -> Result<FuzzReport, String> {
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
    let only = std::env::var("MOTIONGEN_FUZZ_ONLY_BLOCK")
        .ok()
        .and_then(|v| v.parse::<u64>().ok());
    let mut done = 0;
    let mut b = 0u64;
    while done < cycles {
        let n = BLOCK_CYCLES.min(cycles - done);
        let block = rotation[b as usize % rotation.len()];
        if only.is_none_or(|o| o == b) {
            let r = fuzz_block(
                block,
                seed.wrapping_mul(1_000_003).wrapping_add(b),
                n,
                &mut |_| {},
                None,
            )?;
            add_block(&mut total, b, &block.name(), r);
        }
        done += n;
        b += 1;
    }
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

/// The invariant part of a report as JSON (fuzz and daemon soak).
fn invariant_json(i: &InvariantStats) -> serde_json::Value {
    json!({
        "commands": i.commands, "violations": i.violations(), "non_finite": i.non_finite,
        "outside_limits": i.outside_limits, "off_manifold": i.off_manifold,
        "sequence_errors": i.sequence_errors, "position_steps": i.position_steps,
        "velocity_jumps": i.velocity_jumps, "velocity_steps": i.velocity_steps,
        "unpaired": i.unpaired, "max_residual": i.max_residual,
        "max_qd_ratio": i.max_qd_ratio, "max_qdd_ratio": i.max_qdd_ratio,
        "first_violation": i.first_violation,
    })
}

/// The sample-to-sample ratios of a report as JSON.
fn continuity_json(i: &InvariantStats) -> serde_json::Value {
    json!({
        "max_step_velocity_ratio": i.max_step_velocity_ratio,
        "max_step_acceleration_ratio": i.max_step_acceleration_ratio,
        "max_position_step_ratio": i.max_position_step_ratio,
        "step_velocity_over": i.step_velocity_over,
        "step_acceleration_over": i.step_acceleration_over,
        "worst": i.worst_steps,
    })
}

/// The report as JSON.
pub fn fuzz_json(r: &FuzzReport) -> serde_json::Value {
    let l = &r.lp;
    let g = &r.gen;
    let t = &r.timing;
    let e = &r.events;
    json!({
        "mode": "direct", "seed": r.seed, "cycles": r.cycles, "seconds": r.seconds,
        "blocks": r.blocks.iter().map(|(w, n)| json!({"block": w, "count": n})).collect::<Vec<_>>(),
        "invariant": invariant_json(&r.inv),
        "continuity": continuity_json(&r.inv),
        "status_counts": nonzero(&r.inv.status),
        "motion_rejections": nonzero(&r.rejections),
        "loop": {
            "cycles": l.cycles, "executed": l.executed, "steps": l.steps, "stops": l.stops,
            "accepted": l.accepted, "superseded": l.superseded,
            "rejected_abi": l.rejected_abi, "rejected_sequence": l.rejected_sequence,
            "rejected_mode": l.rejected_mode, "rejected_non_finite": l.rejected_non_finite,
            "rejected_publisher": l.rejected_publisher, "stale_events": l.stale_events,
            "skipped_periods": l.skipped_periods, "overruns_wakeup": l.overruns_wakeup,
            "overruns_compute": l.overruns_compute, "catch_up_cycles": l.catch_up_cycles,
            "deadline_misses": l.deadline_misses, "bypassed": l.bypassed,
        },
        "generator": {
            "messages": g.messages, "episodes": g.episodes, "targets": g.targets,
            "corruptions": g.corruptions, "jitter": g.jitter, "bypass": g.bypass,
            "injections": g.injections, "new_streams": g.new_streams,
        },
        "timing": {
            "late_wakeups": t.late_wakeups, "compute_stalls": t.compute_stalls,
            "client_stalls_continue_wallclock": t.client_stalls, "bursts": t.bursts,
            "subscriber_overflow": t.overflow, "foreign_setpoints": t.foreign,
        },
        "shutdowns_incomplete": r.shutdowns_incomplete,
        "max_shutdown_cycles": r.max_shutdown_cycles,
        "breach_blocks": r.breach_blocks.iter().map(|(b, w, n)| json!({"block": b, "kind": w, "invariant_breaches": n})).collect::<Vec<_>>(),
        "motion_events": {
            "drift_corrections": e.drift_corrections, "stop_fallbacks": e.stop_fallbacks,
            "invariant_breaches": e.invariant_breaches, "slowed_retries": e.slowed_retries,
            "gate_refusals": e.gate_refusals, "jumps_blended": e.jumps_blended,
            "track_partial": e.track_partial, "brake_rungs": e.brake_rungs,
            "continuation_probes": e.continuation_probes,
            "continuation_refused": e.continuation_refused,
        },
        "brake_verification": {
            "verified": r.brakes.verified, "samples": r.brakes.samples, "phi_z_bound_engaged": r.brakes.phi_z_bound_engaged, "longest_samples": r.brakes.longest,
            "budget_exhausted": r.brakes.budget_exhausted,
            "budget_samples_per_cycle": motiongen_motion::BRAKE_SAMPLES_PER_CYCLE,
        },
    })
}

fn print_fuzz(r: &FuzzReport) {
    let i = &r.inv;
    let l = &r.lp;
    println!(
        "soak (direct: the real loop on a simulated clock, seed {}): {} periods ({} executed) in {:.1} s over {:?}",
        r.seed, r.cycles, l.executed, r.seconds, r.blocks
    );
    println!(
        "  invariant: {} commands, {} violations (non-finite {}, outside limits {}, off manifold {}, sequence {}, position steps {}, velocity jumps {} of which velocity steps to rest {}); max residual {:.1e}, max |qd|/limit {:.3}, max |qdd|/limit {:.3}",
        i.commands, r.violations(), i.non_finite, i.outside_limits, i.off_manifold,
        i.sequence_errors, i.position_steps, i.velocity_jumps, i.velocity_steps,
        i.max_residual, i.max_qd_ratio, i.max_qdd_ratio
    );
    println!(
        "  between commands: max |dq|/(qd_max dt) {:.3} ({} over), max |dqd|/(qdd_max dt) {:.3} ({} over 1.01), max |dq - qd dt|/(qdd_max dt^2/2) {:.3}",
        i.max_step_velocity_ratio, i.step_velocity_over, i.max_step_acceleration_ratio,
        i.step_acceleration_over, i.max_position_step_ratio
    );
    println!(
        "  loop: {} steps, {} stop cycles, accepted {}, superseded {}, rejected abi/seq/mode/non-finite/publisher {}/{}/{}/{}/{}, stale {}, bypassed to the controller {}",
        l.steps, l.stops, l.accepted, l.superseded, l.rejected_abi, l.rejected_sequence,
        l.rejected_mode, l.rejected_non_finite, l.rejected_publisher, l.stale_events, l.bypassed
    );
    println!(
        "  deadlines: {} misses = late {} (wake-up) + {} (compute) + skipped {}; catch-up {}; timing {:?}",
        l.deadline_misses, l.overruns_wakeup, l.overruns_compute, l.skipped_periods,
        l.catch_up_cycles, r.timing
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
    println!("  brake verification: {:?}", r.brakes);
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
pub fn write_soak_config(dir: &Path, prefix: &str, world: World) -> Result<PathBuf, String> {
    let common = [
        ("logging", "level", "\"warn\"".to_string()),
        ("rt", "loop_priority", "0".into()),
        ("rt", "publisher_priority", "0".into()),
        ("rt", "mlockall", "false".into()),
        ("telemetry", "status_rate_hz", "20.0".into()),
        ("initial", "source", "\"static\"".into()),
    ];
    if world == World::Ur5 {
        let extra: Vec<(&str, &str, &str)> = common
            .iter()
            .map(|(t, k, v)| (*t, *k, v.as_str()))
            .collect();
        return crate::cli_arm::write_arm_config(dir, prefix, false, &extra);
    }
    if world != World::Milling {
        return Err(format!(
            "the daemon soak runs the milling or the ur5 world, not {}",
            world.name()
        ));
    }
    std::fs::create_dir_all(dir.join("robots")).map_err(|e| e.to_string())?;
    std::fs::write(
        dir.join("robots/hexapod_icinco2021_traj.toml"),
        DEFAULT_ROBOT,
    )
    .map_err(|e| e.to_string())?;
    let mut t = DEFAULT_CONFIG.to_string();
    t = set_key(&t, "service", "prefix", &format!("\"{prefix}\""));
    for (tab, k, v) in &common {
        t = set_key(&t, tab, k, v);
    }
    let p = dir.join("motiongen.toml");
    std::fs::write(&p, t).map_err(|e| e.to_string())?;
    Ok(p)
}

/// The value of [`CLIENT_ENV`] for a soak client of `world` on `prefix` with `seed`.
pub fn client_env(prefix: &str, seed: u64, world: World) -> String {
    format!("{prefix},{seed},{}", world.name())
}

/// (prefix, seed, world) of a [`CLIENT_ENV`] value.
pub fn parse_client_env(v: &str) -> Result<(String, u64, World), String> {
    let mut it = v.rsplitn(3, ',');
    let (w, s, p) = (it.next(), it.next(), it.next());
    match (
        p,
        s.and_then(|s| s.parse().ok()),
        w.and_then(World::from_name),
    ) {
        (Some(p), Some(s), Some(w)) => Ok((p.to_string(), s, w)),
        _ => Err(format!("bad {CLIENT_ENV} value '{v}' (prefix,seed,world)")),
    }
}

/// The client role of [`soak_daemon`]: connect to `prefix`, stream the generator (no bypass,
/// no injections) at 1 kHz with the newest command as feedback, until killed.
pub fn soak_client(prefix: &str, seed: u64, world: World) -> Result<(), String> {
    let cfg = world.config()?;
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
    let mut gen = Generator::new(seed, GenSetup::new(world, &cfg, false)?);
    let period = cfg.daemon.loop_.period_ns;
    let mut next = monotonic_ns();
    let mut last: Option<JointCommand> = None;
    let mut msgs = Vec::new();
    loop {
        if let Some(c) = client.latest_command() {
            last = Some(c);
        }
        gen.now_ns = monotonic_ns();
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
    world: World,
    cycles: u64,
    seed: u64,
    kill_every: u64,
    spawn_client: &dyn Fn(&str, u64) -> std::process::Command,
    progress: bool,
) -> Result<DaemonSoakReport, String> {
    let t_start = Instant::now();
    let mut rng = Rng::new(seed);
    let w = world.name();
    let prefix = format!("motiongen/soak{}x{seed}{w}", std::process::id());
    let dir =
        std::env::temp_dir().join(format!("motiongen-soak-{}-{seed}-{w}", std::process::id()));
    let cfg_path = write_soak_config(&dir, &prefix, world)?;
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
        inv: Invariant::for_config(&cfg).s,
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
        let mut inv = Invariant::for_config(&cfg);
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
        "invariant": invariant_json(i),
        "continuity": continuity_json(i),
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
            "deadline_misses": s.deadline_misses,
        },
    })
}

/// Whether the daemon soak passed.
pub fn daemon_ok(r: &DaemonSoakReport) -> bool {
    let i = &r.inv;
    i.violations() == 0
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
    world: &str,
    json_out: bool,
) -> Result<(), String> {
    if let Ok(v) = std::env::var(CLIENT_ENV) {
        let (prefix, s, w) = parse_client_env(&v)?;
        return soak_client(&prefix, s, w);
    }
    let world = match World::from_name(world) {
        Some(w @ (World::Milling | World::Ur5)) => w,
        _ => return Err(format!("--world: expected milling or ur5, got '{world}'")),
    };
    match kill_client_every {
        None => {
            // `--world ur5`: the 6R arm's blocks ([`ARM_BLOCKS`]) instead of [`ROTATION`].
            let arm = world == World::Ur5;
            let r = if arm {
                fuzz_arm(cycles, seed)?
            } else {
                fuzz(cycles, seed)?
            };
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
                world,
                cycles,
                seed,
                k,
                &move |prefix, s| {
                    let mut c = std::process::Command::new(&e2);
                    c.args(["soak", "--cycles", "0"])
                        .env(CLIENT_ENV, client_env(prefix, s, world));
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
