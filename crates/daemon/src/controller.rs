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

use motiongen_ipc::{JointCommand, TaskSetpoint};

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

    /// Samples of the stream the controller holds but has not played yet (a command that lags
    /// its stream). The loop's stale timeout starts only after them: a stream is stale when no
    /// setpoint arrived for `setpoint_timeout` plus this many periods. Default 0.
    fn pending_samples(&self) -> u64 {
        0
    }

    /// One cycle of a controlled stop: decelerate task and nullspace motion to rest within the
    /// limits, then hold. Called before the first setpoint, after the stream went stale and on
    /// shutdown.
    fn controlled_stop(&mut self, info: &CycleInfo, cmd: &mut JointCommand) -> StopStatus;
}
