//! Path jobs (DESIGN.md §8, `docs/ABI.md` "Path jobs"): the motion layer runs a plan the job
//! thread made ([`motiongen_planning::Plan`]: the task y(t) and the φz reference φz*(t), 1 ms
//! samples) at a feed the client overrides, with the paper's local controller as the inner
//! layer (`NullspaceController::set_reference` every cycle).
//!
//! # Phases
//! - **Approach** (`Approaching`): first a `target` approach to the path's first pose (the
//!   jerk-limited generator at the `[motion]` limits, its feed and retries as for a client's
//!   target) with φz held by the reference at its value at the start; then, at rest there, φz moves to the plan's start
//!   φz*(0) — the way round the plan chose over the map where it starts at the robot's pose
//!   with φz free (`Plan::start_turn`, predicted with the path; φz within
//!   [`PLANNED_TURN_TOL_RAD`] of where it starts), else the shorter way round unless a joint
//!   position limit lies on it (checked every [`ROUTE_STEP_RAD`]), else the longer; the planned
//!   way or neither inside the limits: `Failed`, [`codes::JOB_UNREACHABLE`] — on a
//!   quintic reference (peak rate ≤ [`APPROACH_PHI_RATE`], peak acceleration ≤
//!   [`APPROACH_PHI_ACC`], at least [`APPROACH_MIN_S`]) with h* = ∞ (pure reference tracking).
//!   The path starts once φz is within [`START_PHI_TOL`] of φz*(0) at a rate below
//!   [`START_RATE_TOL`] (or [`START_WAIT_S`] after the quintic ended; the reference law takes up
//!   the rest). Moving φz during the task approach, or leaving it to the paper's local law
//!   there, was tried first: on the way back from the end of the milling path's second segment
//!   the passive joints' velocity budget went to φz and the approach was refused after its
//!   slowest retry (status 11 after 0.6 s).
//! - **Path** (`Running`, `Pausing`, `Paused`): the plan is played on its own time τ, which
//!   advances by the path speed factor ρ: τ_k = τ_{k−1} + ½(ρ_{k−1} + ρ_k)·dt. The task of the
//!   sample is y = y_p(τ), ẏ = ρ·ẏ_p(τ), ÿ = ρ²·ÿ_p(τ) + ρ̇·ẏ_p(τ) (quintic Hermite
//!   interpolation between the plan's samples, exact on its cubic pieces), and the reference
//!   φz* the same way, so the pose stays on the path at any feed. ρ follows the feed as a
//!   jerk-limited rest-to-rest motion ([`OnlineSCurve`] with ρ̇ ≤ [`RATE_V`], ρ̈ ≤ [`RATE_A`],
//!   jerk ≤ [`RATE_A`]/[`RATE_T_JERK`]); a new feed during a change first brings ρ̇ to 0.
//!   A pause is the feed 0 (remembering the feed); at ρ = ρ̇ = 0 the task is at rest on the
//!   path (`Paused`), resume ramps back to the remembered feed.
//! - **End**: at τ = duration the last sample (at rest) is held; the reference is dropped and
//!   the paper's local law goes on (`Holding`). `Done`.
//! - An abort, a `stop` setpoint or the loop's controlled stop: the stop ladder (`stop.rs`),
//!   `Aborted`. A plan sample the gate refuses (the joints cannot follow at this feed change):
//!   the same stop, `Failed` with [`codes::JOB_FOLLOW_FAILED`]. Other setpoints during a job are
//!   refused ([`codes::REJECT_JOB_ACTIVE`]) and the job goes on.
//!
//! Real time: `job` and the per-cycle path step allocate nothing (counted:
//! `tests/faults_fuzz.rs::path_job_cycles_do_not_allocate`); a plan arrives boxed from the job
//! thread and leaves the same way ([`JobAnswer::retired`]), never dropped here. The φz route
//! check at the first pose (up to 74 IK evaluations) is spread over the cycles at rest there,
//! at most [`ROUTE_SAMPLES_PER_CYCLE`] per cycle. Per cycle:
//! one rate-generator step, two Hermite evaluations and one controller attempt (the stop ladder
//! on failure, as for a tracked sample).

use crate::{codes, PointingModel, PointingMotion, TaskMode};
use motiongen_control::nullspace::{PhiZReference, ReferenceGains};
use motiongen_control::trajectory::{OnlineSCurve, SCurveParams};
use motiongen_daemon::{JobAction, JobAnswer, JobProgress, PlanBox};
use motiongen_ipc::{JobState, SetpointMode, TaskSetpoint};
use motiongen_kinematics::rotation::wrap_pi;
use motiongen_planning::{Plan, PlanSample};

use nalgebra::{Vector1, Vector5, Vector6};

/// Largest ρ̇ of a feed change, 1/s (full speed to rest in ≈ 1.2 s).
pub const RATE_V: f64 = 1.0;
/// Largest ρ̈ of a feed change, 1/s².
pub const RATE_A: f64 = 5.0;
/// Jerk time of a feed change (ρ⃛ ≤ RATE_A / RATE_T_JERK), s.
pub const RATE_T_JERK: f64 = 0.1;
/// Peak φz rate of the approach's reference, rad/s.
pub const APPROACH_PHI_RATE: f64 = 0.5;
/// Peak φz acceleration of the approach's reference, rad/s².
pub const APPROACH_PHI_ACC: f64 = 2.0;
/// Shortest φz ramp of an approach, s.
pub const APPROACH_MIN_S: f64 = 0.5;
/// |φz − φz*(0)| below which the path may start, rad.
pub const START_PHI_TOL: f64 = 1e-4;
/// |φ̇z| below which the path may start, rad/s.
pub const START_RATE_TOL: f64 = 1e-3;
/// The path starts at the latest this long after the approach's φz ramp ended, s.
pub const START_WAIT_S: f64 = 2.0;
/// Sample spacing of the approach's φz route check at the first pose, rad (5°).
pub const ROUTE_STEP_RAD: f64 = 5.0 * core::f64::consts::PI / 180.0;
/// Route samples checked per cycle: the check is spread over the cycles at rest on the first
/// pose (the task holds it meanwhile), at most this many IK evaluations per cycle (a half turn:
/// 36 samples, 5 cycles; both ways: 74, 10 cycles). In one cycle the check took a median 204 µs
/// on the UR5 (`bench worst --robot ur5`, each sample a seeded Newton IK), 48–61 µs on the
/// hexapod.
pub const ROUTE_SAMPLES_PER_CYCLE: usize = 8;
/// The reference law without its feedback (ω → 0): φ̈z = φ̈z*, the first fallback of a path
/// sample the gate refuses.
const FEEDFORWARD_ONLY: ReferenceGains = ReferenceGains {
    omega_rad_s: 1e-9,
    avoid_band: 0.25,
};
/// How far φz may be at the start of the turn at the first pose from where the plan's turn
/// starts (`Plan::start_turn`, the robot's φz at submit) for the planned way round to be taken,
/// rad (1°); farther (φz moved since), the shorter way unless a position limit lies on it.
pub const PLANNED_TURN_TOL_RAD: f64 = core::f64::consts::PI / 180.0;
/// How far the task may be from a plan's first pose (the pose at submit) at its start: the
/// commanded pose is held exactly, so only a robot that moved since is refused.
pub const START_POSE_TOL_M: f64 = 1e-9;

/// A plan as the job thread hands it to the motion layer.
#[derive(Clone, Debug)]
pub struct JobPlan {
    /// The plan (task y(t), φz*(t), 1 ms samples).
    pub plan: Plan,
    /// The plan starts at the robot's pose at submit (its first segment is the approach from
    /// there, φz fixed to the φz then): a start needs the task at rest on that pose. Otherwise
    /// (a job with a fixed start φz) the plan starts on the path's first waypoint and the
    /// motion layer approaches it itself.
    pub from_current_pose: bool,
    /// The plan's first segment is the approach the planner prepended (the path's waypoint k is
    /// the plan's k + 1; the status reports s − 1, so the approach runs over s ∈ [−1, 0]).
    pub approach_segment: bool,
}

/// A φz route check under way at a job's first pose, spread over cycles (`route_step`).
#[derive(Clone, Copy, Debug)]
pub(crate) struct RouteCheck {
    /// φz at its start and the end of the way being checked, rad.
    from: f64,
    to: f64,
    /// The way being checked is the longer one.
    far: bool,
    /// Samples of it checked so far.
    k: usize,
}

/// The job held by the motion layer.
#[derive(Clone)]
pub(crate) struct JobRun {
    plan: Option<Box<JobPlan>>,
    id: u64,
    pub(crate) state: JobState,
    result: u32,
    /// Plan time of the last command, s.
    tau_s: f64,
    /// Path speed factor ρ and its rates (position = ρ).
    rate: OnlineSCurve<1>,
    rate_params: SCurveParams<1>,
    /// ρ and ρ̇ of the last command.
    rho: f64,
    rho_dot: f64,
    /// The client's feed (restored by resume).
    feed_set: f64,
    /// Path samples whose reference step the gate refused and that a fallback took.
    pub(crate) fallbacks: u64,
    /// 2π·k added to the plan's φz* (the controller's φz is continuous).
    phi_offset: f64,
    /// Approach: the task has arrived on the first pose and φz is moving (second part).
    phi_phase: bool,
    /// Approach: the φz route check under way at the first pose (None: none).
    pub(crate) route: Option<RouteCheck>,
    /// Approach: φz at its start, the target φz*(0) + offset, ramp length and time into it.
    ramp_from: f64,
    ramp_to: f64,
    ramp_s: f64,
    ramp_t: f64,
}

impl JobRun {
    pub(crate) fn new(dt_s: f64) -> Self {
        let rate_params =
            SCurveParams::new(Vector1::new(RATE_V), RATE_V / RATE_A, RATE_T_JERK, dt_s)
                .expect("constant feed-rate limits are valid");
        Self {
            plan: None,
            id: 0,
            state: JobState::None,
            result: 0,
            tau_s: 0.0,
            rate: OnlineSCurve::new(Vector1::new(1.0), &rate_params)
                .expect("a finite start is valid"),
            rate_params,
            rho: 1.0,
            rho_dot: 0.0,
            feed_set: 1.0,
            fallbacks: 0,
            phi_offset: 0.0,
            phi_phase: false,
            route: None,
            ramp_from: 0.0,
            ramp_to: 0.0,
            ramp_s: 0.0,
            ramp_t: 0.0,
        }
    }

    fn duration(&self) -> f64 {
        self.plan
            .as_ref()
            .and_then(|p| p.plan.samples.last())
            .map_or(0.0, |s| s.t_s)
    }

    /// The plan sampled at τ: (task, φz* triple, h*, s).
    fn sample(&self, tau: f64) -> Option<PlanPoint> {
        let job = self.plan.as_ref()?;
        let plan = &job.plan;
        // With the approach in the plan, its path coordinate runs from −1 (the pose at submit)
        // and the path's waypoints keep their indices.
        let s0 = if job.approach_segment { 1.0 } else { 0.0 };
        let n = plan.samples.len();
        let last = plan.samples.last()?;
        let dt = if n > 1 {
            plan.samples[1].t_s - plan.samples[0].t_s
        } else {
            1.0
        };
        let x = (tau / dt).max(0.0);
        let k = x.floor() as usize;
        if k + 1 >= n {
            return Some((
                task_of(last),
                (last.phi_z, last.phi_z_d, last.phi_z_dd),
                last.cond,
                last.s - s0,
            ));
        }
        let (a, b) = (&plan.samples[k], &plan.samples[k + 1]);
        let f = x - k as f64;
        let task = crate::clock::hermite(&task_of(a), &task_of(b), dt, f);
        let phi = crate::clock::hermite1(
            (a.phi_z, a.phi_z_d, a.phi_z_dd),
            (b.phi_z, b.phi_z_d, b.phi_z_dd),
            dt,
            f,
        );
        Some((
            task,
            phi,
            a.cond + f * (b.cond - a.cond),
            a.s + f * (b.s - a.s) - s0,
        ))
    }

    pub(crate) fn progress(&self) -> JobProgress {
        if self.plan.is_none() {
            return JobProgress {
                job_id: self.id,
                state: self.state,
                result: self.result,
                ..JobProgress::NONE
            };
        }
        let left = (self.duration() - self.tau_s).max(0.0);
        let on_path = matches!(
            self.state,
            JobState::Running | JobState::Pausing | JobState::Paused
        );
        let (feed, remaining_s) = if on_path {
            (
                self.rho,
                if self.rho > 1e-9 {
                    left / self.rho
                } else {
                    f64::INFINITY
                },
            )
        } else if self.state == JobState::Done {
            (self.rho, 0.0)
        } else {
            (
                self.feed_set,
                if self.feed_set > 1e-9 {
                    left / self.feed_set
                } else {
                    f64::INFINITY
                },
            )
        };
        JobProgress {
            job_id: self.id,
            state: self.state,
            result: self.result,
            s: self.sample(self.tau_s).map_or(0.0, |s| s.3),
            remaining_s,
            feed,
        }
    }
}

type TaskState = (Vector5<f64>, Vector5<f64>, Vector5<f64>);
/// A plan sampled at some τ: task, (φz*, φ̇z*, φ̈z*), h*, path parameter s.
type PlanPoint = (TaskState, (f64, f64, f64), f64, f64);

fn task_of(s: &PlanSample) -> TaskState {
    (
        Vector5::from(s.y),
        Vector5::from(s.yd),
        Vector5::from(s.ydd),
    )
}

/// Quintic rest-to-rest blend from `a` to `b` over `len` s at time `t`: (φ, φ̇, φ̈).
fn quintic(a: f64, b: f64, len: f64, t: f64) -> (f64, f64, f64) {
    if t >= len || len <= 0.0 {
        return (b, 0.0, 0.0);
    }
    let u = (t / len).max(0.0);
    let d = b - a;
    let p = u * u * u * (10.0 + u * (-15.0 + 6.0 * u));
    let v = 30.0 * u * u * (1.0 - u) * (1.0 - u) / len;
    let acc = 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u) / (len * len);
    (a + d * p, d * v, d * acc)
}

impl<K: PointingModel<N>, const N: usize> PointingMotion<K, N> {
    /// A path-job action from the loop (see the module docs for what each does).
    pub(crate) fn job_action(&mut self, action: JobAction) -> JobAnswer {
        let ok = |result| JobAnswer {
            result,
            retired: None,
        };
        let active = self.job.state.is_active();
        match action {
            JobAction::Load { job_id, plan } => {
                if active {
                    return JobAnswer {
                        result: codes::JOB_BUSY,
                        retired: Some(plan),
                    };
                }
                let plan = match plan.downcast::<JobPlan>() {
                    Ok(p) => p,
                    Err(other) => {
                        return JobAnswer {
                            result: codes::JOB_NOT_SUPPORTED,
                            retired: Some(other),
                        }
                    }
                };
                let dt = self.p.controller.dt_s;
                let sm = &plan.plan.samples;
                let grid_ok = sm.len() >= 2
                    && sm[0].t_s == 0.0
                    && ((sm[1].t_s - sm[0].t_s) - dt).abs() <= 1e-12;
                if !grid_ok {
                    let back: PlanBox = plan;
                    return JobAnswer {
                        result: codes::JOB_NO_PLAN,
                        retired: Some(back),
                    };
                }
                let old = self.job.plan.replace(plan);
                self.job.id = job_id;
                self.job.state = JobState::Ready;
                self.job.result = 0;
                self.job.tau_s = 0.0;
                self.job.feed_set = 1.0;
                JobAnswer {
                    result: 0,
                    retired: old.map(|p| p as PlanBox),
                }
            }
            JobAction::Start { job_id } => {
                if self.job.plan.is_none() || job_id != self.job.id {
                    return ok(codes::JOB_UNKNOWN_JOB);
                }
                if active {
                    return ok(codes::JOB_WRONG_STATE);
                }
                let Some((first, from_here)) = self
                    .job
                    .plan
                    .as_ref()
                    .and_then(|p| p.plan.samples.first().map(|s| (*s, p.from_current_pose)))
                else {
                    return ok(codes::JOB_UNKNOWN_JOB);
                };
                if from_here {
                    // The plan starts where the robot was at submit: it must still be there.
                    let y0 = Vector5::from(first.y);
                    if (self.y - y0).amax() > START_POSE_TOL_M || !self.at_rest_task() {
                        return ok(codes::JOB_WRONG_STATE);
                    }
                    // The task holds its pose while the φz route is checked and φz moves
                    // (no approach generated).
                    self.mode = TaskMode::Holding;
                }
                self.job.phi_phase = false;
                self.job.route = None;
                self.job.tau_s = 0.0;
                self.job.result = 0;
                self.job.state = JobState::Approaching;
                // A refused goal of an earlier approach must not refuse this one unseen.
                self.refused_goal = None;
                self.checked_goal = None;
                self.pending_target = None;
                self.blending = false;
                ok(0)
            }
            JobAction::Feed { job_id, feed } => {
                if self.job.plan.is_none() || job_id != self.job.id {
                    return ok(codes::JOB_UNKNOWN_JOB);
                }
                if !(feed.is_finite() && (0.0..=1.0).contains(&feed)) {
                    return ok(codes::JOB_BAD_FEED);
                }
                if !(active || self.job.state == JobState::Ready) {
                    return ok(codes::JOB_WRONG_STATE);
                }
                self.job.feed_set = feed;
                if self.job.state == JobState::Running {
                    let _ = self.job.rate.set_target(Vector1::new(feed));
                }
                ok(0)
            }
            JobAction::Pause { job_id } => {
                if self.job.plan.is_none() || job_id != self.job.id {
                    return ok(codes::JOB_UNKNOWN_JOB);
                }
                match self.job.state {
                    JobState::Running => {
                        let _ = self.job.rate.set_target(Vector1::new(0.0));
                        self.job.state = JobState::Pausing;
                        ok(0)
                    }
                    JobState::Pausing | JobState::Paused => ok(0),
                    _ => ok(codes::JOB_WRONG_STATE),
                }
            }
            JobAction::Resume { job_id } => {
                if self.job.plan.is_none() || job_id != self.job.id {
                    return ok(codes::JOB_UNKNOWN_JOB);
                }
                match self.job.state {
                    JobState::Pausing | JobState::Paused => {
                        let _ = self.job.rate.set_target(Vector1::new(self.job.feed_set));
                        self.job.state = JobState::Running;
                        ok(0)
                    }
                    _ => ok(codes::JOB_WRONG_STATE),
                }
            }
            JobAction::Abort { job_id } => {
                if self.job.plan.is_none() || job_id != self.job.id {
                    return ok(codes::JOB_UNKNOWN_JOB);
                }
                match self.job.state {
                    JobState::Ready => {
                        self.job.state = JobState::Aborted;
                        ok(0)
                    }
                    s if s.is_active() => {
                        self.end_job(JobState::Aborted, 0);
                        self.begin_full_stop();
                        ok(0)
                    }
                    _ => ok(codes::JOB_WRONG_STATE),
                }
            }
        }
    }

    /// The job is over: no reference from now on.
    pub(crate) fn end_job(&mut self, state: JobState, result: u32) {
        self.job.state = state;
        self.job.result = result;
        self.ctrl.set_reference(None, ReferenceGains::DEFAULT);
        if matches!(self.mode, TaskMode::Job) {
            self.mode = TaskMode::Holding;
        }
    }

    /// One cycle of an active job (`setpoint`: this period's new setpoint, if any).
    pub(crate) fn job_cycle(&mut self, setpoint: Option<&TaskSetpoint>) -> u32 {
        let mut refused = false;
        if let Some(sp) = setpoint {
            if sp.mode == SetpointMode::Stop as u32 {
                self.end_job(JobState::Aborted, 0);
                self.begin_full_stop();
                return self.run_mode();
            }
            self.reject(codes::REJECT_JOB_ACTIVE);
            refused = true;
        }
        let code = match self.job.state {
            JobState::Approaching => self.job_approach_cycle(),
            _ => self.job_path_cycle(),
        };
        if refused && code == codes::OK {
            codes::REJECT_JOB_ACTIVE
        } else {
            code
        }
    }

    /// One cycle's share of the φz route check at the path's first pose `y0`, from the φz at
    /// its first cycle to φz*(0) (`phi0`, any multiple of 2π): the shorter way round, else the
    /// longer one, each sampled every [`ROUTE_STEP_RAD`] with every joint inside its position
    /// limits (an arm's IK continued from the current joints along the route: the branch the
    /// turn keeps); at most [`ROUTE_SAMPLES_PER_CYCLE`] IK evaluations per call. None while the
    /// check goes on; then the end φz of the route, or None if neither way keeps the joints
    /// inside their limits.
    fn route_step(&mut self, y0: &Vector5<f64>, phi0: f64) -> Option<Option<f64>> {
        let planned = self
            .job
            .plan
            .as_ref()
            .and_then(|p| p.plan.start_turn)
            .filter(|t| (self.ctrl.phi_z_rad() - t.from_rad).abs() <= PLANNED_TURN_TOL_RAD);
        let mut r = match self.job.route {
            Some(r) => r,
            None => {
                let from = self.ctrl.phi_z_rad();
                self.route_seed = self.out.q;
                match planned {
                    // The turn the planner chose over the map (and predicted): that way only.
                    Some(t) => RouteCheck {
                        from,
                        to: t.to_rad,
                        far: true,
                        k: 0,
                    },
                    None => RouteCheck {
                        from,
                        to: from + wrap_pi(phi0 - from),
                        far: false,
                        k: 0,
                    },
                }
            }
        };
        let mut budget = ROUTE_SAMPLES_PER_CYCLE;
        loop {
            let n = ((r.to - r.from).abs() / ROUTE_STEP_RAD).ceil().max(1.0) as usize;
            let mut inside = true;
            while r.k < n {
                if budget == 0 {
                    self.job.route = Some(r);
                    return None;
                }
                budget -= 1;
                r.k += 1;
                let phi = r.from + (r.to - r.from) * r.k as f64 / n as f64;
                let x = Vector6::new(y0[0], y0[1], y0[2], y0[3], y0[4], phi);
                if !self.model.inside_along(&x, &mut self.route_seed) {
                    inside = false;
                    break;
                }
            }
            if inside || r.far {
                self.job.route = None;
                return Some(inside.then_some(r.to));
            }
            let far = if r.to >= r.from {
                r.to - core::f64::consts::TAU
            } else {
                r.to + core::f64::consts::TAU
            };
            r = RouteCheck {
                to: far,
                far: true,
                k: 0,
                ..r
            };
            self.route_seed = self.out.q;
        }
    }

    /// At rest on the first pose: the φz move to `to` (the checked route's end, the plan's start
    /// `phi0` + 2πk) on a quintic.
    fn begin_phi_phase(&mut self, to: f64, phi0: f64) {
        let from = self.ctrl.phi_z_rad();
        let d = (to - from).abs();
        self.job.phi_offset = to - phi0;
        self.job.ramp_from = from;
        self.job.ramp_to = to;
        self.job.ramp_s = if d <= START_PHI_TOL {
            0.0
        } else {
            APPROACH_MIN_S
                .max(1.875 * d / APPROACH_PHI_RATE)
                .max((5.7735 * d / APPROACH_PHI_ACC).sqrt())
        };
        self.job.ramp_t = 0.0;
        self.job.phi_phase = true;
    }

    fn job_approach_cycle(&mut self) -> u32 {
        let dt = self.p.controller.dt_s;
        let Some((task0, phi_start, _, _)) = self.job.sample(0.0) else {
            self.end_job(JobState::Failed, codes::JOB_FOLLOW_FAILED);
            return self.run_mode();
        };
        let y0 = task0.0;
        if !self.job.phi_phase {
            // The task to the first pose, as a client's target (the paper's local law on φz).
            self.ctrl.set_reference(None, ReferenceGains::DEFAULT);
            let code = self.on_target(y0);
            if self.refused_goal.is_some_and(|(g, _)| g == y0) {
                let result = match code {
                    codes::REJECT_WORKSPACE
                    | codes::REJECT_WORKSPACE_PHI_Z
                    | codes::REJECT_GIMBAL_LOCK
                    | codes::REJECT_KINEMATICS => codes::JOB_UNREACHABLE,
                    _ => codes::JOB_FOLLOW_FAILED,
                };
                self.end_job(JobState::Failed, result);
                return code;
            }
            let arrived =
                matches!(self.mode, TaskMode::Holding) && self.y == y0 && self.at_rest_task();
            if arrived {
                match self.route_step(&y0, phi_start.0) {
                    None => {}
                    Some(Some(to)) => self.begin_phi_phase(to, phi_start.0),
                    Some(None) => {
                        self.end_job(JobState::Failed, codes::JOB_UNREACHABLE);
                        return codes::REJECT_WORKSPACE_PHI_Z;
                    }
                }
            } else {
                // Not (or no longer) at rest on the first pose: a check under way starts over
                // from the φz of the next arrival.
                self.job.route = None;
            }
            return if code == codes::TARGET_REACHED || code == codes::HOLDING {
                codes::OK
            } else {
                code
            };
        }
        self.job.ramp_t += dt;
        let (phi, rate, acc) = quintic(
            self.job.ramp_from,
            self.job.ramp_to,
            self.job.ramp_s,
            self.job.ramp_t,
        );
        self.ctrl.set_reference(
            Some(PhiZReference {
                phi_z_rad: phi,
                rate_rad_s: rate,
                acc_rad_s2: acc,
                cond: f64::MAX,
            }),
            ReferenceGains::DEFAULT,
        );
        let code = self.run_mode();
        if !matches!(self.mode, TaskMode::Holding) {
            // The hold with the φz motion failed (a stop runs): the job cannot start.
            self.end_job(JobState::Failed, codes::JOB_FOLLOW_FAILED);
            return code;
        }
        let ramp_done = self.job.ramp_t >= self.job.ramp_s;
        let settled = (self.ctrl.phi_z_rad() - self.job.ramp_to).abs() <= START_PHI_TOL
            && self.ctrl.phi_z_rate_rad_s().abs() <= START_RATE_TOL;
        if ramp_done && (settled || self.job.ramp_t >= self.job.ramp_s + START_WAIT_S) {
            // On the path's first pose at its φz: the path starts with the next cycle.
            self.mode = TaskMode::Job;
            self.job.state = JobState::Running;
            self.job.tau_s = 0.0;
            let f = self.job.feed_set;
            self.job.rate = OnlineSCurve::new(Vector1::new(f), &self.job.rate_params)
                .unwrap_or_else(|_| self.job.rate.clone());
            self.job.rho = f;
            self.job.rho_dot = 0.0;
        }
        if code == codes::TARGET_REACHED || code == codes::HOLDING {
            codes::OK
        } else {
            code
        }
    }

    pub(crate) fn job_path_cycle(&mut self) -> u32 {
        if !matches!(self.mode, TaskMode::Job) {
            // The command left the path (a stop ran): nothing to follow.
            self.end_job(JobState::Failed, codes::JOB_FOLLOW_FAILED);
            return self.run_mode();
        }
        let dt = self.p.controller.dt_s;
        let saved_rate = self.job.rate.clone();
        let r = self.job.rate.step(dt);
        let (rho, rho_dot) = (r.0[0].max(0.0), r.1[0]);
        let end = self.job.duration();
        let tau = (self.job.tau_s + 0.5 * (self.job.rho + rho) * dt).min(end);
        let Some((task_p, phi_p, h_star, _)) = self.job.sample(tau) else {
            self.end_job(JobState::Failed, codes::JOB_FOLLOW_FAILED);
            return self.refuse_and_stop(codes::REJECT_UNSAFE);
        };
        let (y, yd_p, ydd_p) = task_p;
        let task = (y, yd_p * rho, ydd_p * (rho * rho) + yd_p * rho_dot);
        let reference = PhiZReference {
            phi_z_rad: phi_p.0 + self.job.phi_offset,
            rate_rad_s: phi_p.1 * rho,
            acc_rad_s2: phi_p.2 * (rho * rho) + phi_p.1 * rho_dot,
            cond: h_star,
        };
        self.ctrl
            .set_reference(Some(reference), ReferenceGains::DEFAULT);
        let mut r = self.attempt(task, true, false);
        if r.is_err() {
            // The plan's sample with the reference law does not pass the gate (its look-ahead
            // near an acceleration limit): this sample with the paper's local law alone, then
            // with the nullspace motion braked; the task stays the plan's either way.
            self.job.fallbacks += 1;
            // 1. The plan's φ̈z* alone (no correction of the lag this sample).
            self.ctrl.set_reference(Some(reference), FEEDFORWARD_ONLY);
            r = self.attempt(task, true, false);
            if r.is_err() {
                // 2. The paper's local law.
                self.ctrl.set_reference(None, ReferenceGains::DEFAULT);
                r = self.attempt(task, true, false);
            }
            if r.is_err() {
                r = self.attempt(task, false, false);
            }
        }
        match r {
            Ok(()) => {
                self.job.tau_s = tau;
                self.job.rho = rho;
                self.job.rho_dot = rho_dot;
                if tau >= end && self.at_rest_task() {
                    self.end_job(JobState::Done, 0);
                } else if self.job.state == JobState::Pausing && rho == 0.0 && rho_dot == 0.0 {
                    self.job.state = JobState::Paused;
                }
                if self.job.state == JobState::Paused {
                    codes::HOLDING
                } else {
                    codes::OK
                }
            }
            Err(code) => {
                self.job.rate = saved_rate;
                self.end_job(JobState::Failed, codes::JOB_FOLLOW_FAILED);
                self.refuse_and_stop(code)
            }
        }
    }
}
