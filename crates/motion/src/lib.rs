//! The setpoint path of the daemon: setpoint semantics (track, target, hold, stop), the stream
//! clock, controlled stops and the output gate around the x-space nullspace controller
//! ([`PointingController`]) of a pointing robot — generic over the robot's
//! [`PointingModel`]: [`MotionController`] for the 6-UPS hexapod (36 joints, closed-form IK),
//! [`ArmMotion`] for a 6R arm (6 joints, IK by a Newton iteration seeded with the previous
//! command, at most 12 iterations per evaluation; a goal check at most 36 + 12·12).
//! Implements [`CycleController`]; the daemon's loop (`motiongen_daemon::rt_loop`) drives it.
//! The fault model it implements is documented, row by row with its tests, in `docs/faults.md`.
//!
//! One file per concern: `clock.rs` (stream clock and time warp), `track.rs`,
//! `target.rs` (approaches and their feed), `stop.rs` (controlled stops), `brake.rs` (the
//! verified brake), `gate.rs` (the output invariant). This file holds the state, the per-cycle dispatch and the command writer.
//!
//! Rules (DESIGN.md §6): after construction nothing here allocates, locks, logs or does I/O
//! (proven by the counting-allocator tests over every fuzz world and over a path job's cycles,
//! `tests/faults_fuzz.rs`), and
//! the work per cycle is bounded: at most **8 controller steps**, each followed by one gate
//! verdict (Φ and the rule), at most [`BRAKE_SAMPLES_PER_CYCLE`] (80) brake samples verified
//! over all of them (each an IK, the rate function and the rule: `brake.rs`), 3
//! stopping-point IKs, one workspace check of 73 φz samples (a failed tracking attempt and its
//! two partial approaches, then the four controller rungs of the brake in `stop.rs`) and one
//! brake sample published. `motiongen bench worst` forces that path (a target outside the
//! workspace while tracking, every gate verdict that would pass forced to "brake not
//! verified", so the budget is spent; counted: 7 controller steps) and reports its time
//! (BENCHMARKS.md; goal ≤ 250 µs median on the project's VM).
//!
//! # The output invariant
//! Every command written is finite, inside the q, q̇ and q̈ limits, on the constraint manifold
//! (|Φ(q, x)|∞ ≤ 1e-9, φz included) and consistent with the previous command
//! (|Δq − q̇·dt| ≤ ½q̈_max·dt², |Δq̇| ≤ q̈_max·dt): the gate (`gate.rs`) checks each controller
//! output before it is taken, and publishes it only if its brake to rest — a fixed law of the
//! state (`brake.rs`) — is admissible sample by sample; an output that fails is discarded (the
//! controller state is restored from a copy) and the next fallback is tried. There is no
//! relaxed pass and no freeze: the last resort is the next sample of the last command's
//! verified brake, which exists and is admissible by construction (`brake.rs`). Should its
//! re-check fail all the same, it is published and counted ([`codes::BRAKE_BEYOND_LIMITS`],
//! [`MotionEvents::invariant_breaches`]; 0 in the fuzz).
//!
//! # State
//! The task state (y, ẏ, ÿ) is always that of the last command written, and the controller's
//! (φz, φ̇z) must equal that command integrated over one sample. Both are checked at the start
//! of every cycle; a mismatch (a perturbed or corrupted state) is corrected from the last
//! command within that cycle ([`codes::DRIFT_CORRECTED`], [`MotionEvents::drift_corrections`]).
//! q itself is never integrated — it is the closed-form IK of (y, φz) — so it cannot drift off
//! the manifold.
//!
//! # Semantics
//! - `track`: the setpoint, re-timed to the cycle's sample by the stream clock, is the task of
//!   this sample. It must continue the commanded task: |y − y_pred| ≤ `jump_tolerance`,
//!   |ẏ − ẏ_pred| ≤ 2·a_max·dt (y_pred, ẏ_pred: the last task state advanced by one sample with
//!   constant acceleration), |ẏ| ≤ v_max, |ÿ| ≤ a_max; its stopping point (braking at ½·a_max)
//!   must be inside the joint position limits at the current φz; otherwise it is rejected
//!   (counted, status = reason) and a controlled stop follows — or, with `on_jump = "blend"`,
//!   a jump is approached with the generator instead ([`JumpPolicy::Blend`]). A sample that
//!   passes those checks but whose command the gate refuses (a step inside the jump tolerance
//!   that the joints cannot take within one sample) is approached half-way, then by the bare
//!   continuation with its ÿ ([`codes::TRACK_PARTIAL`]); only if that fails too, it is refused.
//! - `target`: y is a goal pose. It is refused if not finite, within the gimbal margin, or if no
//!   φz (72 samples + the current one) puts every joint inside its position limits. Otherwise a
//!   jerk-limited rest-to-rest approach with the configured task limits is generated here
//!   ([`OnlineSCurve`]) and run at a feed that drops where the joints near their velocity limits
//!   and recovers where they are free ([`codes::SLOWED`] while below 1; `target.rs`); from
//!   motion the task first stops. An approach the gate refuses is stopped and restarted at a
//!   lower feed, last with the nullspace motion braked; only that one's refusal refuses the
//!   goal, which then stays refused while it is re-sent. A goal reached is held: re-sending it
//!   reports [`codes::HOLDING`].
//! - `hold`: the task decelerates to rest and stays; the nullspace optimisation goes on.
//! - `stop` (and an unknown mode, which the loop filters anyway): task and nullspace motion
//!   decelerate to rest and stay.
//! - Stream clock (`clock.rs`): a tracked stream is kept in a ring of its samples (every valid
//!   setpoint, superseded ones included) and sampled on the daemon's own sample clock, one
//!   `sequence` per period: samples ahead of the command are played as sent, a late client is
//!   extrapolated with constant acceleration, and a lag after skipped periods is worked off by a
//!   bounded time warp (at most 10 % faster, where the stream cruises); at the stream's rest an
//!   offset is dropped at once.
//! - No new setpoint in a period: `track` plays the ring's next sample (or extrapolates); the
//!   loop calls [`CycleController::controlled_stop`] once the stream is stale.
//! - A controlled stop brakes along the tangent of the current motion within `task_a_max`
//!   (`stop.rs`) and brakes φ̇z within the joint limits. At rest the command has exactly
//!   q̇ = q̈ = 0 and `controlled_stop` reports `at_rest`.

use motiongen_control::nullspace::{
    flags, ControllerParams, JointCommandOf as CtrlCommand, PointingController, StepState,
    StepStatus, TaskSetpoint as CtrlSetpoint,
};
use motiongen_control::trajectory::{OnlineSCurve, SCurveParams};
use motiongen_daemon::{
    CycleController, CycleInfo, JobAction, JobAnswer, JobProgress, StatusCode, StopStatus,
};
use motiongen_ipc::messages::{ActiveLimits, JointCommand, SetpointMode, TaskSetpoint};
use motiongen_kinematics::hexapod::{HexapodModel, NQ as HEX_NQ};
use motiongen_kinematics::pointing::{JointLimitArrays, PointingModel};
use motiongen_kinematics::rotation::wrap_pi;
use motiongen_kinematics::serial::{SerialModel, N_JOINTS};
use nalgebra::{SVector, Vector5, Vector6};

pub use brake::{BrakeStats, BRAKE_SAMPLES_PER_CYCLE};
pub use clock::{GAP_SCAN, MAX_ALIGN_SAMPLES, RATE_MAX, RING_SAMPLES};
use gate::Verdict;
pub use job::JobPlan;

mod brake;
mod clock;
mod gate;
mod job;
mod stop;
mod target;
mod track;

/// Status codes the motion layer reports in [`JointCommand::status`] (0 = ok): the ABI's table
/// ([`motiongen_ipc::codes`], rendered into `docs/ABI.md`). 1..=4 are the controller's
/// [`motiongen_control::nullspace::StepError`] codes for a rejected setpoint (checked below).
pub mod codes {
    pub use motiongen_ipc::codes::*;
}

#[cfg(test)]
mod code_tests {
    use motiongen_control::nullspace::StepError;

    #[test]
    fn the_controller_errors_are_the_abi_codes() {
        for (e, c) in [
            (StepError::NonFinite, super::codes::REJECT_NON_FINITE),
            (StepError::GimbalLock, super::codes::REJECT_GIMBAL_LOCK),
            (StepError::Kinematics, super::codes::REJECT_KINEMATICS),
            (StepError::OutsideWorkspace, super::codes::REJECT_WORKSPACE),
        ] {
            assert_eq!(e.code() as u32, c, "{e:?}");
        }
    }
}

/// What a tracked setpoint that does not continue the commanded task ([`codes::REJECT_JUMP`])
/// leads to (`[motion] on_jump`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum JumpPolicy {
    /// Rejected (counted, status 10) and a controlled stop (the default).
    #[default]
    Reject,
    /// Blended: the task stops (from motion) and approaches the jumped setpoint's pose with the
    /// jerk-limited target generator at the `[motion]` limits; while that approach runs,
    /// further tracked setpoints are not tracked (status [`codes::BLENDING`]); once it has
    /// arrived, the newest tracked setpoint is tracked if it continues from there (a stream at
    /// rest does), or approached in turn. So a stream that keeps moving after a jump is
    /// followed stop-and-go, and tracking resumes where it comes to rest. Never a jump in q.
    /// Samples that are not finite, within the gimbal margin, or outside the workspace are
    /// rejected as under `Reject`.
    Blend,
}

/// Validated parameters of the motion layer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MotionParams {
    /// Nullspace controller parameters (dt must equal the loop period).
    pub controller: ControllerParams,
    /// Task velocity limits (m/s for r, rad/s for φx, φy).
    pub task_v_max: Vector5<f64>,
    /// Task acceleration limits (m/s², rad/s²); also the deceleration of controlled stops.
    pub task_a_max: Vector5<f64>,
    /// Jerk time of generated targets, s.
    pub task_t_jerk_s: f64,
    /// Allowed |y − y_pred| of a tracked setpoint (m for r, rad for angles).
    pub jump_tolerance: Vector5<f64>,
    /// Setpoints with |φy| > 90° − margin are rejected, rad.
    pub gimbal_margin_rad: f64,
    /// What a jump in a tracked stream leads to.
    pub on_jump: JumpPolicy,
    /// Stream delay (a jitter buffer), samples: a tracked stream is played this many samples
    /// behind its newest sample, so client stalls up to about this long cost nothing but the
    /// latency (`clock.rs`, "Delay"). 0 = as soon as a sample arrives.
    pub stream_delay_samples: u32,
    /// Start pose of the platform (y, φz) when no joint state is measured.
    pub initial_x: Vector6<f64>,
}

/// Counts of the motion layer's fault handling (besides [`MotionController::rejections`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct MotionEvents {
    /// Cycles whose state was corrected from the last command ([`codes::DRIFT_CORRECTED`]).
    pub drift_corrections: u64,
    /// Stop cycles that needed a deceleration other than the nominal one.
    pub stop_fallbacks: u64,
    /// Cycles whose command broke the output invariant: the last command's verified brake had
    /// no admissible next sample (`brake.rs`). 0 by construction; the fuzz asserts it.
    pub invariant_breaches: u64,
    /// Target approaches restarted at reduced velocity.
    pub slowed_retries: u64,
    /// Cycles whose output the safety gate refused (each followed by a fallback).
    pub gate_refusals: u64,
    /// Jumps in a tracked stream turned into a generated approach (`on_jump = "blend"`).
    pub jumps_blended: u64,
    /// Tracked samples approached only partially ([`codes::TRACK_PARTIAL`]).
    pub track_partial: u64,
    /// Stop cycles by the brake rung that was published (`stop.rs`; index = rung, the last
    /// entry counts the verified brake's samples).
    pub brake_rungs: [u64; stop::RUNG_SLOTS],
    /// Cycles that checked the next sample of the last command's verified brake (the fuzz's
    /// probe, [`PointingMotion::set_continuation_probe`]).
    pub continuation_probes: u64,
    /// Of those, brake samples the gate did not admit. 0 by construction (`brake.rs`, "Why a
    /// stop always exists"); the fuzz asserts it.
    pub continuation_refused: u64,
}

/// What the task is doing.
#[derive(Clone, Copy, Debug, PartialEq)]
enum TaskMode {
    /// At rest, nullspace optimisation active.
    Holding,
    /// Following the stream.
    Tracking,
    /// Following the generated approach to a target.
    Target,
    /// Decelerating; then holding (nullspace on) or stopped.
    Stopping { then_stop_nullspace: bool },
    /// At rest, nullspace motion stopped too.
    Stopped,
    /// On the path of a job (`job.rs`).
    Job,
}

/// A task state (y, ẏ, ÿ).
type TaskState = (Vector5<f64>, Vector5<f64>, Vector5<f64>);

/// `on_jump = "blend"`: |y − y_pred| (m, rad) below which a tracked setpoint continues a
/// finished approach.
const BLEND_RESUME_TOL: f64 = 1e-9;
/// Slowest retry of a target approach (fraction of the configured task velocity).
const MIN_TARGET_SCALE: f64 = 1.0 / 16.0;
/// A target approach whose joints reach this fraction of a velocity limit despite the feed is
/// stopped and retried slower.
const TARGET_VELOCITY_FRACTION: f64 = 0.97;

/// The motion layer of a pointing robot `K` with `N` joint coordinates: owns the controller, the
/// task state and every buffer. `Clone` for the benchmarks and tests that replay one state
/// (cold; the clone allocates the ring).
#[derive(Clone)]
pub struct PointingMotion<K: PointingModel<N>, const N: usize> {
    ctrl: PointingController<K, N>,
    /// The controller's state before the current attempt (what a refused step puts back).
    backup: StepState<N>,
    model: K,
    limits: JointLimitArrays<N>,
    p: MotionParams,
    /// Task of the last command written.
    y: Vector5<f64>,
    yd: Vector5<f64>,
    ydd: Vector5<f64>,
    mode: TaskMode,
    gen: OnlineSCurve<5>,
    gen_params: SCurveParams<5>,
    /// Goal of the running (or pending) approach.
    target_goal: Option<Vector5<f64>>,
    /// The client's newest request is a `target` (a hold at its goal reports
    /// [`codes::TARGET_REACHED`]).
    target_requested: bool,
    /// Sequence of the live stream's end-of-stream sample (0 = none): played, it ends tracking.
    end_seq: u64,
    /// Stream sample played by this cycle's command (0 = none), for `played_sequence`.
    played: u64,
    /// Feed of a restarted approach (its first rate; 1 = configured).
    target_scale: f64,
    /// Feed of the running approach: generator seconds per second (see `target`).
    feed: f64,
    /// The running approach brakes the nullspace motion (it crawled with it).
    target_ns_paused: bool,
    /// The running approach is the gentlest retry (slowest feed, nullspace braked).
    target_gentlest: bool,
    /// The last goal that passed the goal checks.
    checked_goal: Option<Vector5<f64>>,
    /// The last refused goal and why.
    refused_goal: Option<(Vector5<f64>, u32)>,
    pending_target: Option<Vector5<f64>>,
    /// The last command written (gate-checked).
    out: CtrlCommand<N>,
    /// `out` is a command that was written (continuity is checked against it).
    have_out: bool,
    /// Started from a measured state ([`Self::start_at`]): the next command is that state
    /// at rest, whatever arrives (the setpoint of that period is kept in `deferred`).
    start_hold: bool,
    /// The setpoint that arrived in the start-hold period, handled in the next one unless a
    /// newer one arrives.
    deferred: Option<TaskSetpoint>,
    status: Option<StepStatus>,
    /// The stream clock (sample and rate of the tracked stream).
    clock: clock::StreamClock,
    /// The live stream's samples (`clock.rs`).
    ring: clock::StreamRing,
    /// The running approach (or the stop before it) was started by a blended jump.
    blending: bool,
    /// Counters of rejections by code (read from outside through [`Self::rejections`]).
    rejections: [u64; 16],
    events: MotionEvents,
    /// Benchmark hook ([`InjectedFault::ForceGateUnsafe`]): gate verdicts still to turn
    /// from pass into "brake not verified".
    forced_unsafe: core::cell::Cell<u32>,
    /// The ball joints' rotations and angular velocities of the gate's last candidate, keyed by
    /// its angles (`gate.rs`: the next cycle's previous command is usually that candidate).
    ball_memo: core::cell::RefCell<gate::BallMemo>,
    /// Controller steps run (every attempt, kept or discarded).
    steps_run: u64,
    /// The path job held (`job.rs`).
    job: job::JobRun,
    /// The joints the φz route check at a job's first pose continues its IK from (`job.rs`).
    route_seed: SVector<f64, N>,
    /// The last published command is safe (its brake verified, `brake.rs`).
    out_safe: bool,
    /// Check, at the start of every cycle, that the next sample of the last command's brake is
    /// admissible ([`Self::set_continuation_probe`]).
    probe_continuation: bool,
    /// Samples of the last published command's verified brake (`brake.rs`; 0 at rest).
    out_brake_samples: u32,
    /// Samples of the brake the gate verified for its last safe candidate.
    cand_brake_samples: core::cell::Cell<u32>,
    /// The controller's φz stop bound is engaged ([`Self::follow_brake_length`]).
    phi_z_bound_on: bool,
    /// Brake samples the gate may still verify in this cycle (`brake.rs`).
    brake_budget: core::cell::Cell<u32>,
    /// What the brake verification did ([`Self::brake_stats`]).
    brake_stats: core::cell::Cell<brake::BrakeStats>,
}

/// The hexapod's motion layer (the paper's robot, 36 joints).
pub type MotionController = PointingMotion<HexapodModel, HEX_NQ>;

/// A 6R arm's motion layer (6 joints; x-space controller with a seeded IK).
pub type ArmMotion = PointingMotion<SerialModel, N_JOINTS>;

fn y_of(x: &Vector6<f64>) -> Vector5<f64> {
    Vector5::new(x[0], x[1], x[2], x[3], x[4])
}

fn head5(v: &Vector6<f64>) -> Vector5<f64> {
    y_of(v)
}

impl<K: PointingModel<N>, const N: usize> PointingMotion<K, N> {
    /// Build from a model, parameters and the start pose x0 (platform pose incl. φz); an
    /// iterative IK (arm) starts from zero joints — see [`Self::new_seeded`].
    pub fn new(model: &K, p: &MotionParams) -> Result<Self, String> {
        Self::new_seeded(model, p, &SVector::zeros())
    }

    /// Build with the joints `seed_q` the IK starts from (an arm's start configuration, whose
    /// branch it keeps; x0 = `p.initial_x` must be its pose). A closed-form IK ignores it.
    pub fn new_seeded(
        model: &K,
        p: &MotionParams,
        seed_q: &SVector<f64, N>,
    ) -> Result<Self, String> {
        let mut ctrl = PointingController::new(model, &p.controller, p.initial_x[5])
            .map_err(|e| e.describe().to_string())?;
        ctrl.set_seed(seed_q);
        let y0 = y_of(&p.initial_x);
        model
            .ik_near(&p.initial_x, seed_q)
            .map_err(|e| format!("initial pose: {e}"))?;
        let gen_params = SCurveParams::new(
            SVector::<f64, 5>::from_fn(|i, _| p.task_v_max[i]),
            (p.task_v_max.component_div(&p.task_a_max)).max(),
            p.task_t_jerk_s,
            p.controller.dt_s,
        )
        .map_err(|e| format!("task limits: {e:?}"))?;
        let gen = OnlineSCurve::new(y0, &gen_params).map_err(|e| format!("task limits: {e:?}"))?;
        let mut me = Self {
            backup: ctrl.step_state(),
            ctrl,
            model: *model,
            limits: model.limits_of(),
            p: *p,
            y: y0,
            yd: Vector5::zeros(),
            ydd: Vector5::zeros(),
            mode: TaskMode::Holding,
            gen,
            gen_params,
            target_goal: None,
            target_requested: false,
            end_seq: 0,
            played: 0,
            target_scale: 1.0,
            feed: 1.0,
            target_ns_paused: false,
            target_gentlest: false,
            checked_goal: None,
            refused_goal: None,
            pending_target: None,
            out: CtrlCommand::<N>::default(),
            have_out: false,
            start_hold: false,
            deferred: None,
            status: None,
            clock: clock::StreamClock::START,
            ring: clock::StreamRing::new(),
            blending: false,
            rejections: [0; 16],
            events: MotionEvents::default(),
            forced_unsafe: core::cell::Cell::new(0),
            ball_memo: core::cell::RefCell::new(gate::BallMemo::EMPTY),
            steps_run: 0,
            job: job::JobRun::new(p.controller.dt_s),
            route_seed: SVector::zeros(),
            out_safe: false,
            out_brake_samples: 0,
            cand_brake_samples: core::cell::Cell::new(0),
            phi_z_bound_on: false,
            probe_continuation: false,
            brake_budget: core::cell::Cell::new(brake::BRAKE_SAMPLES_PER_CYCLE),
            brake_stats: core::cell::Cell::new(brake::BrakeStats::default()),
        };
        me.out = me
            .rest_command(y0)
            .map_err(|e| format!("initial pose: {e}"))?;
        Ok(me)
    }

    /// The command holding `y` at rest at the controller's φz (on a copy), gate-checked.
    pub(crate) fn rest_command(&self, y: Vector5<f64>) -> Result<CtrlCommand<N>, String> {
        let mut out = CtrlCommand::<N>::default();
        let mut probe = self.ctrl.clone();
        probe
            .hold_step(&CtrlSetpoint::at_rest(y), &mut out)
            .map_err(|e| e.describe().to_string())?;
        self.brake_budget.set(brake::BRAKE_SAMPLES_PER_CYCLE);
        if self.verdict(&out) != Verdict::Pass {
            return Err("a joint limit is violated there".into());
        }
        Ok(out)
    }
}

impl MotionController {
    /// Start from measured actuator positions θ (hexapod forward kinematics from the
    /// configured initial pose as the guess). Cold path.
    pub fn start_from_theta(
        &mut self,
        model: &HexapodModel,
        theta_m: &Vector6<f64>,
    ) -> Result<(), String> {
        let (x, _) = model
            .forward(theta_m, &self.p.initial_x, 100, 1e-12)
            .map_err(|e| format!("forward kinematics from measured actuators: {e}"))?;
        self.start_at(&x, &SVector::zeros())
    }
}

impl ArmMotion {
    /// Start from measured joint angles q (rad): x0 = FK(q), the IK seeded there. Cold path.
    pub fn start_from_q(&mut self, q: &Vector6<f64>) -> Result<(), String> {
        if !q.iter().all(|v| v.is_finite()) {
            return Err("measured joints not finite".into());
        }
        let x = self.model.fk_x(q);
        self.start_at(&x, q)
    }
}

impl<K: PointingModel<N>, const N: usize> PointingMotion<K, N> {
    /// Hold at rest at the measured pose x (joints seeded with `seed_q`). Cold path.
    fn start_at(&mut self, x: &Vector6<f64>, seed_q: &SVector<f64, N>) -> Result<(), String> {
        let y = y_of(x);
        let saved = self.ctrl.clone();
        self.ctrl.reset(x[5], 0.0);
        self.ctrl.set_seed(seed_q);
        match self.rest_command(y) {
            Ok(out) => {
                // The start state is the previous command: the robot stands there at rest, so
                // the first command is gate-checked against it like every later one (without
                // it a track sample inside the jump tolerance was taken in one step: a
                // 7.5e-5 m step at rest, refused by the drive — issue 25).
                self.out = out;
                self.have_out = true;
                self.out_safe = true;
                self.follow_brake_length(0);
                // And the first command *is* that state (docs/ABI.md "Restarts"): a drive sees
                // its own measured position come back, exactly.
                self.start_hold = true;
                self.deferred = None;
                (self.y, self.yd, self.ydd) = (y, Vector5::zeros(), Vector5::zeros());
                self.mode = TaskMode::Holding;
                Ok(())
            }
            Err(e) => {
                self.ctrl = saved;
                Err(format!("measured start pose: {e}"))
            }
        }
    }

    /// Rejections counted per status code (index = code, codes ≥ 16 in the last slot).
    pub fn rejections(&self) -> &[u64; 16] {
        &self.rejections
    }

    /// Counts of drift corrections, stop fallbacks, freezes, slowed retries, gate refusals.
    pub fn events(&self) -> &MotionEvents {
        &self.events
    }

    /// What the gate's brake verification did so far (`brake.rs`).
    pub fn brake_stats(&self) -> BrakeStats {
        self.brake_stats.get()
    }

    /// The last controller status.
    pub fn last_status(&self) -> Option<&StepStatus> {
        self.status.as_ref()
    }

    /// The current task pose y.
    pub fn task_y(&self) -> Vector5<f64> {
        self.y
    }

    /// The stream sample (fractional; sequence units) the last tracked command played.
    pub fn stream_tau(&self) -> f64 {
        self.clock.tau
    }

    /// The current φz, rad.
    pub fn phi_z_rad(&self) -> f64 {
        self.ctrl.phi_z_rad()
    }

    /// Controller steps run so far (every attempt, kept or discarded; benchmarks count the
    /// work of a cycle with it).
    pub fn controller_steps(&self) -> u64 {
        self.steps_run
    }

    pub(crate) fn reject(&mut self, code: u32) {
        self.rejections[(code as usize).min(15)] += 1;
    }

    /// max_i |q̇_i| / q̇_max,i of the last command, per angle (also at a ball joint): the
    /// headroom the controller plans within (its limits are per angle), for the stream clock's
    /// warp and the approach's feed — not the gate's rule. (A feed on the gate's measure — a
    /// ball joint's |ω| — ran the approaches faster than the per-angle planning can follow: 98
    /// brake breaches in the 10⁷ fuzz instead of 0, session 16; reverted.)
    pub(crate) fn velocity_fraction(&self) -> f64 {
        (0..N)
            .map(|i| self.out.qd[i].abs() / self.limits.qd_max[i])
            .fold(0.0, f64::max)
    }

    /// max_i |q̈_i| / q̈_max,i of the last command, per angle (see [`Self::velocity_fraction`]).
    pub(crate) fn accel_fraction(&self) -> f64 {
        (0..N)
            .map(|i| self.out.qdd[i].abs() / self.limits.qdd_max[i])
            .fold(0.0, f64::max)
    }

    pub(crate) fn at_rest_task(&self) -> bool {
        self.yd.iter().all(|v| *v == 0.0) && self.ydd.iter().all(|v| *v == 0.0)
    }

    pub(crate) fn joints_at_rest(&self) -> bool {
        self.out.qd.iter().all(|v| *v == 0.0) && self.out.qdd.iter().all(|v| *v == 0.0)
    }

    /// Check the state against the last command; correct it from there if it differs.
    /// Returns true if a correction was needed.
    pub(crate) fn sync_state(&mut self) -> bool {
        let dt = self.p.controller.dt_s;
        let o = &self.out;
        let (ty, tyd, tydd) = (head5(&o.x), head5(&o.xd), head5(&o.xdd));
        let mut drift = false;
        if self.y != ty || self.yd != tyd || self.ydd != tydd {
            (self.y, self.yd, self.ydd) = (ty, tyd, tydd);
            drift = true;
        }
        let pz = o.x[5] + o.xd[5] * dt + 0.5 * o.xdd[5] * dt * dt;
        let mut pr = o.xd[5] + o.xdd[5] * dt;
        let (cz, cr) = (self.ctrl.phi_z_rad(), self.ctrl.phi_z_rate_rad_s());
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * (1.0 + b.abs());
        if !(close(cz, pz) && close(cr, pr)) {
            self.ctrl.reset(pz, pr);
            drift = true;
        }
        // A stop of the nullspace motion ends exactly at rest.
        let stopping_ns = matches!(
            self.mode,
            TaskMode::Stopping {
                then_stop_nullspace: true
            } | TaskMode::Stopped
        );
        if stopping_ns && pr != 0.0 && pr.abs() < 1e-9 && self.at_rest_task() {
            pr = 0.0;
            self.ctrl.reset(pz, pr);
        }
        if drift {
            self.events.drift_corrections += 1;
        }
        drift
    }

    /// One controller step for `task`; on success (the gate passes the output and, if
    /// `check_stop_point`, the stopping point is inside the limits) it becomes the command. On
    /// failure the controller state is restored and the reason returned.
    pub(crate) fn attempt(
        &mut self,
        task: TaskState,
        nullspace: bool,
        check_stop_point: bool,
    ) -> Result<(), u32> {
        let (y, yd, ydd) = task;
        if check_stop_point && !self.stopping_point_inside(&y, &yd) {
            return Err(codes::REJECT_STOPPING_POINT);
        }
        let sp = CtrlSetpoint { y, yd, ydd };
        self.steps_run += 1;
        self.backup = self.ctrl.step_state();
        let mut out = CtrlCommand::<N>::default();
        let r = if nullspace {
            self.ctrl.step(&sp, &mut out)
        } else {
            self.ctrl
                .brake_step(&sp, &mut out, stop::BRAKE_LIMIT_MARGIN)
        };
        let verdict = match r {
            Ok(_) => self.verdict(&out),
            Err(_) => Verdict::Fail,
        };
        match r {
            Ok(st) if verdict == Verdict::Pass => {
                self.out = out;
                self.have_out = true;
                self.out_safe = true;
                self.follow_brake_length(self.cand_brake_samples.get());
                self.status = Some(st);
                (self.y, self.yd, self.ydd) = task;
                Ok(())
            }
            Ok(_) => {
                self.ctrl.set_step_state(&self.backup);
                self.events.gate_refusals += 1;
                Err(if verdict == Verdict::Unsafe {
                    stop::NOT_SAFE
                } else {
                    codes::REJECT_UNSAFE
                })
            }
            Err(e) => {
                self.ctrl.set_step_state(&self.backup);
                Err(e.code() as u32)
            }
        }
    }

    /// The cycle of the current mode without a new setpoint.
    pub(crate) fn run_mode(&mut self) -> u32 {
        match self.mode {
            // No new setpoint this period: the ring's next sample, or the stream extrapolated.
            TaskMode::Tracking => self.track_cycle(),
            TaskMode::Target => self.target_cycle(),
            TaskMode::Job => self.job_path_cycle(),
            TaskMode::Holding => {
                let task = (self.y, Vector5::zeros(), Vector5::zeros());
                if self.attempt(task, true, false).is_ok() {
                    if self.target_requested && self.target_goal == Some(self.y) {
                        codes::TARGET_REACHED
                    } else {
                        codes::HOLDING
                    }
                } else {
                    // The nullspace motion cannot go on: brake it (the task is at rest).
                    self.mode = TaskMode::Stopping {
                        then_stop_nullspace: true,
                    };
                    self.stop_cycle(true)
                }
            }
            TaskMode::Stopped => {
                if self.joints_at_rest() && self.at_rest_task() {
                    // Exactly at rest: the same command again (the controller's state is
                    // that pose with φ̇z = 0; nothing to compute).
                    codes::HOLDING
                } else {
                    self.stop_cycle(true)
                }
            }
            TaskMode::Stopping {
                then_stop_nullspace,
            } => self.stop_cycle(then_stop_nullspace),
        }
    }

    pub(crate) fn write(&self, cmd: &mut JointCommand, code: u32) {
        let o = &self.out;
        cmd.played_sequence = self.played;
        cmd.n_joints = N as u32;
        cmd.n_actuated = 6;
        for i in 0..N {
            cmd.q[i] = o.q[i];
            cmd.qd[i] = o.qd[i];
            cmd.qdd[i] = o.qdd[i];
        }
        for (i, &a) in K::ACTUATED.iter().enumerate() {
            cmd.theta[i] = o.q[a];
            cmd.thetad[i] = o.qd[a];
            cmd.thetadd[i] = o.qdd[a];
        }
        for i in 0..6 {
            cmd.x[i] = o.x[i];
        }
        let (h, f) = self
            .status
            .map(|s| (s.h, s.active_limits))
            .unwrap_or((f64::NAN, 0));
        cmd.h = if h.is_finite() { h } else { f64::MAX };
        let mut al = 0;
        if f & flags::ACC_LIMIT != 0 {
            al |= ActiveLimits::ACCELERATION;
        }
        if f & flags::VEL_LIMIT != 0 {
            al |= ActiveLimits::VELOCITY;
        }
        if f & flags::POS_LIMIT != 0 {
            al |= ActiveLimits::POSITION;
        }
        if f & flags::TASK_INFEASIBLE != 0 {
            al |= ActiveLimits::TASK_CLIPPED;
        }
        cmd.active_limits = al;
        cmd.status = if code == codes::OK && f & flags::NEAR_SINGULAR != 0 {
            codes::DEGRADED_SINGULAR
        } else {
            code
        };
    }

    pub(crate) fn finish(&self, drift: bool, code: u32, cmd: &mut JointCommand) -> u32 {
        let code = if drift && (code == codes::OK || code == codes::HOLDING) {
            codes::DRIFT_CORRECTED
        } else {
            code
        };
        self.write(cmd, code);
        cmd.status
    }
}

/// A perturbation of the motion layer's internal state, injected by the fault tests
/// (`tests/faults_*.rs`, `motiongen soak`). Not for production use.
#[doc(hidden)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum InjectedFault {
    /// Add to the controller's φz, rad.
    PhiZOffset(f64),
    /// Set the controller's φ̇z, rad/s.
    PhiZRate(f64),
    /// Overwrite the task state's x coordinate, m.
    TaskState(f64),
    /// The next n gate verdicts that would pass report "admissible, brake not verified"
    /// instead (the real verdict, brake verification included, is still computed, so the cost
    /// is the real one): every tracking attempt, partial approach and brake rung is refused and
    /// the last resort (the verified brake's next sample) runs — the worst case
    /// `motiongen bench worst` times.
    ForceGateUnsafe(u32),
}

impl<K: PointingModel<N>, const N: usize> PointingMotion<K, N> {
    /// Task and nullspace motion to rest (a `stop` setpoint, or the loop's controlled stop); a
    /// stop of that kind already running goes on. Pending and blended targets are dropped.
    fn begin_full_stop(&mut self) {
        if !matches!(
            self.mode,
            TaskMode::Stopped
                | TaskMode::Stopping {
                    then_stop_nullspace: true
                }
        ) {
            self.mode = TaskMode::Stopping {
                then_stop_nullspace: true,
            };
        }
        self.pending_target = None;
        self.blending = false;
    }

    /// Check at the start of every cycle that the next sample of the last published command's
    /// verified brake — what the brake's last rung would publish — is admissible, counting
    /// [`MotionEvents::continuation_probes`] and [`MotionEvents::continuation_refused`] (the
    /// fuzz's check of `brake.rs`' argument; one brake sample per cycle, no other effect: the
    /// published commands are the same).
    #[doc(hidden)]
    pub fn set_continuation_probe(&mut self, on: bool) {
        self.probe_continuation = on;
    }

    /// See [`Self::set_continuation_probe`].
    fn continuation_probe(&mut self) {
        if !(self.have_out && self.out_safe) {
            return;
        }
        let admitted = matches!(self.checked_brake_sample(), Ok((_, true)));
        self.events.continuation_probes += 1;
        if !admitted {
            self.events.continuation_refused += 1;
        }
    }

    /// Inject a state perturbation (tests only).
    #[doc(hidden)]
    pub fn inject_fault(&mut self, f: InjectedFault) {
        match f {
            InjectedFault::PhiZOffset(d) => {
                let (p, r) = (self.ctrl.phi_z_rad(), self.ctrl.phi_z_rate_rad_s());
                self.ctrl.reset(p + d, r);
            }
            InjectedFault::PhiZRate(r) => {
                let p = self.ctrl.phi_z_rad();
                self.ctrl.reset(p, r);
            }
            InjectedFault::TaskState(v) => self.y[0] = v,
            InjectedFault::ForceGateUnsafe(n) => self.forced_unsafe.set(n),
        }
    }
}

impl<K: PointingModel<N>, const N: usize> CycleController for PointingMotion<K, N> {
    fn warm_up(&mut self) {
        // Touch every path once on copies so the loop's first cycles are not cold.
        let mut probe = self.ctrl.clone();
        let sp = CtrlSetpoint::at_rest(self.y);
        let mut out = CtrlCommand::<N>::default();
        for _ in 0..10 {
            let _ = probe.step(&sp, &mut out);
            let _ = probe.hold_step(&sp, &mut out);
        }
        let _ = self.reachable_any_phi_z(&self.y);
        self.brake_budget.set(brake::BRAKE_SAMPLES_PER_CYCLE);
        let _ = self.verdict(&self.out);
    }

    fn step(
        &mut self,
        setpoint: Option<&TaskSetpoint>,
        _info: &CycleInfo,
        cmd: &mut JointCommand,
    ) -> StatusCode {
        self.brake_budget.set(brake::BRAKE_SAMPLES_PER_CYCLE);
        if self.start_hold {
            // The first command after a start from the robot's measured state: that state at
            // rest. A setpoint of this period is handled in the next (unless a newer comes).
            self.start_hold = false;
            self.deferred = setpoint.copied();
            return self.finish(false, codes::HOLDING, cmd);
        }
        let deferred = self.deferred.take();
        let setpoint = setpoint.or(deferred.as_ref());
        let drift = self.sync_state();
        if self.probe_continuation {
            self.continuation_probe();
        }
        self.played = 0;
        if self.job.state.is_active() {
            let code = self.job_cycle(setpoint);
            return self.finish(drift, code, cmd);
        }
        if let Some(sp) = setpoint {
            self.target_requested = sp.mode == SetpointMode::Target as u32;
        }
        let code = match setpoint {
            Some(sp) => match SetpointMode::from_u32(sp.mode) {
                Some(SetpointMode::Track) => self.on_track(sp),
                Some(SetpointMode::Target) => {
                    self.blending = false;
                    self.on_target(Vector5::from_column_slice(&sp.y))
                }
                Some(SetpointMode::Hold) => {
                    if !matches!(self.mode, TaskMode::Holding | TaskMode::Stopping { .. }) {
                        self.mode = TaskMode::Stopping {
                            then_stop_nullspace: false,
                        };
                    }
                    self.pending_target = None;
                    self.blending = false;
                    self.run_mode()
                }
                Some(SetpointMode::Stop) | None => {
                    self.begin_full_stop();
                    self.run_mode()
                }
            },
            None => self.run_mode(),
        };
        self.finish(drift, code, cmd)
    }

    fn job(&mut self, action: JobAction) -> JobAnswer {
        self.job_action(action)
    }

    fn job_progress(&self) -> JobProgress {
        self.job.progress()
    }

    fn superseded(&mut self, sp: &TaskSetpoint) {
        // Kept for the stream clock while tracking (a stream that starts afresh clears the ring).
        if sp.mode == SetpointMode::Track as u32 && matches!(self.mode, TaskMode::Tracking) {
            self.ring.push(sp);
        }
    }

    fn pending_samples(&self) -> u64 {
        if matches!(self.mode, TaskMode::Tracking) {
            self.pending_cycles()
        } else {
            0
        }
    }

    fn controlled_stop(&mut self, _info: &CycleInfo, cmd: &mut JointCommand) -> StopStatus {
        self.brake_budget.set(brake::BRAKE_SAMPLES_PER_CYCLE);
        let drift = self.sync_state();
        if self.job.state.is_active() {
            self.end_job(motiongen_ipc::JobState::Aborted, 0);
        }
        self.begin_full_stop();
        let code = self.run_mode();
        let code = self.finish(drift, code, cmd);
        StopStatus {
            at_rest: self.mode == TaskMode::Stopped && self.joints_at_rest(),
            code,
        }
    }
}
