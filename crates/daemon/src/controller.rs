//! The seam between the daemon's loop and the motion controller.
//!
//! The loop owns timing, setpoint intake, publishing and counting; the controller owns the
//! math. The loop calls exactly one of [`CycleController::step`] or
//! [`CycleController::controlled_stop`] per executed period, on the loop thread, after
//! [`CycleController::warm_up`] ran once on the same thread before the first period.
//!
//! Contract for implementors (DESIGN.md §6): after `warm_up`, `step` and `controlled_stop` do
//! not allocate, lock, log, print or do I/O, and finish in bounded time. They fill the
//! controller part of the command (`n_joints`, `n_actuated`, `q*`, `theta*`, `x`, `h`,
//! `active_limits`); the loop fills the header (`abi_version`, `sequence`, `cycle`,
//! `setpoint_sequence`, `timestamp_ns`, `daemon_state`, `status`, `compute_ns`, `wakeup_ns`).
//! The command buffer is reused across cycles, so a controller may update it incrementally.

use motiongen_ipc::{JobState, JointCommand, TaskSetpoint};

/// A plan made by the daemon's job thread ([`crate::jobs::JobPlanner`]), handed to the loop.
/// Its type is known to the planner and the controller only (the controller downcasts it).
/// It is allocated in the job thread and must be dropped there: a controller gives a plan back
/// (in [`JobAnswer::retired`]) instead of dropping it on the loop thread.
pub type PlanBox = Box<dyn core::any::Any + Send>;

/// One path-job request, job thread → loop → controller ([`CycleController::job`]).
pub enum JobAction {
    /// Hold this planned job (replacing a finished or never-started one).
    Load {
        /// The job's id (≠ 0).
        job_id: u64,
        /// The plan.
        plan: PlanBox,
    },
    /// Run the loaded job.
    Start {
        /// The job's id.
        job_id: u64,
    },
    /// Feed override 0..=1.
    Feed {
        /// The job's id.
        job_id: u64,
        /// Path speed factor.
        feed: f64,
    },
    /// Stop on the path.
    Pause {
        /// The job's id.
        job_id: u64,
    },
    /// Continue a paused job.
    Resume {
        /// The job's id.
        job_id: u64,
    },
    /// Controlled stop, job over.
    Abort {
        /// The job's id.
        job_id: u64,
    },
}

/// The controller's answer to a [`JobAction`].
pub struct JobAnswer {
    /// 0 or a `codes::JOB_*` reason.
    pub result: u32,
    /// A plan the controller no longer holds (the refused one, or the one a load replaced):
    /// the job thread drops it.
    pub retired: Option<PlanBox>,
}

/// Where the controller's job is, read by the loop after every step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JobProgress {
    /// Id of the job held (0 = none).
    pub job_id: u64,
    /// Its state.
    pub state: JobState,
    /// 0 or the reason it failed.
    pub result: u32,
    /// Path parameter (waypoint index + segment fraction).
    pub s: f64,
    /// Planned time left at the current feed, s (+inf at feed 0).
    pub remaining_s: f64,
    /// Feed in effect.
    pub feed: f64,
}

impl JobProgress {
    /// No job.
    pub const NONE: Self = Self {
        job_id: 0,
        state: JobState::None,
        result: 0,
        s: 0.0,
        remaining_s: 0.0,
        feed: 0.0,
    };
}

/// A controller status/fault code as carried in [`JointCommand::status`]; 0 means ok.
/// Codes are the controller's stable numeric error codes (STYLE.md 3).
pub type StatusCode = u32;

/// Result of one controlled-stop cycle.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StopStatus {
    /// The robot is at rest (all joint velocities and accelerations zero): the loop may stop
    /// calling for deceleration; further calls must hold the pose.
    pub at_rest: bool,
    /// Status code of this cycle.
    pub code: StatusCode,
}

/// Inputs of one step besides the setpoint.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CycleInfo {
    /// Period index.
    pub cycle: u64,
    /// Release time of the period, ns CLOCK_MONOTONIC (the sample time of this step).
    pub release_ns: u64,
    /// Loop period, ns (the controller's dt).
    pub period_ns: u64,
}

/// A controller the loop can drive. See the module docs for the real-time contract.
pub trait CycleController {
    /// Runs once on the loop thread before the first period: size and touch every buffer,
    /// run a dummy step if useful. May allocate.
    fn warm_up(&mut self) {}

    /// One control step while a setpoint stream is live. `setpoint` is `Some` when a new,
    /// valid setpoint (newest of this period, ABI-, sequence-, mode- and finiteness-checked by
    /// the loop) arrived this period, `None` when none arrived (extrapolate or keep the last).
    fn step(
        &mut self,
        setpoint: Option<&TaskSetpoint>,
        info: &CycleInfo,
        cmd: &mut JointCommand,
    ) -> StatusCode;

    /// A valid setpoint of the live stream that a newer one of the same period superseded
    /// (called in arrival order, before this period's [`Self::step`], only while the loop is not
    /// shutting down). A controller that buffers the stream (the motion layer's stream ring)
    /// keeps it; the default ignores it. Same real-time contract as `step`.
    fn superseded(&mut self, _setpoint: &TaskSetpoint) {}

    /// Samples of the stream the controller holds and is still playing (a command that lags
    /// its stream, a jitter buffer), in periods at its current rate; 0 once they are played or
    /// while it plays none of them (held at rest, paused). The loop's stale timeout starts only
    /// after them: a stream is stale when no setpoint arrived for `setpoint_timeout` since the
    /// later of the last accepted setpoint and the last period that began with this > 0. While
    /// an end-of-stream sample waits to be played this must reach 0 once it is (the loop ends
    /// the stream then, and never lets it go stale before). Default 0.
    fn pending_samples(&self) -> u64 {
        0
    }

    /// One cycle of a controlled stop: decelerate task and nullspace motion to rest within the
    /// limits, then hold. Called before the first setpoint, after the stream went stale and on
    /// shutdown (a running job ends: aborted).
    fn controlled_stop(&mut self, info: &CycleInfo, cmd: &mut JointCommand) -> StopStatus;

    /// A path-job request, at most one per period, before that period's step (same real-time
    /// contract as `step`; a plan is never dropped here but handed back in
    /// [`JobAnswer::retired`]). The loop answers `Start` itself while a stream is live or the
    /// daemon shuts down. While [`JobProgress::state`] is active the loop calls [`Self::step`]
    /// every period (with the setpoints that arrive: only `stop` may interrupt a job). The
    /// default serves no jobs.
    fn job(&mut self, action: JobAction) -> JobAnswer {
        JobAnswer {
            result: motiongen_ipc::codes::JOB_NOT_SUPPORTED,
            retired: match action {
                JobAction::Load { plan, .. } => Some(plan),
                _ => None,
            },
        }
    }

    /// The job held, read after every period's controller call. Default: none.
    fn job_progress(&self) -> JobProgress {
        JobProgress::NONE
    }
}
