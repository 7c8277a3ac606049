//! The status codes of [`crate::JointCommand::status`] and [`crate::DaemonStatus::controller_status`]:
//! one table, rendered into `docs/ABI.md` by [`markdown`] (checked by `tests/abi.rs`), so that
//! the page a client is written from cannot drift from what the daemon sends.
//!
//! Only numbers and their meaning live here; the motion layer (`crates/motion`) decides when
//! each is sent and re-exports these constants as `motiongen_motion::codes`.

/// Everything nominal.
pub const OK: u32 = 0;
/// Setpoint rejected: not finite (the loop rejects these first).
pub const REJECT_NON_FINITE: u32 = 1;
/// Setpoint rejected: φy within the gimbal-lock margin.
pub const REJECT_GIMBAL_LOCK: u32 = 2;
/// Setpoint rejected: the kinematics fail there.
pub const REJECT_KINEMATICS: u32 = 3;
/// Setpoint rejected: outside the workspace — no φz puts every joint inside its position limits
/// there.
pub const REJECT_WORKSPACE: u32 = 4;
/// Tracked setpoint rejected: a joint position limit is violated at the current φz (another φz
/// would meet the limits, but the redundancy cannot get there within a sample).
pub const REJECT_WORKSPACE_PHI_Z: u32 = 5;
/// Setpoint rejected: its stopping point (braking at the task acceleration limit) is outside
/// the joint position limits at the current φz — the motion would run into a stroke limit.
pub const REJECT_STOPPING_POINT: u32 = 6;
/// The first sample of a track stream does not continue the commanded task (pose within the
/// jump tolerance, velocity within one sample's acceleration): e.g. an old client's stream after
/// a daemon restart. Refused, the daemon holds; approach with `target` first (ABI 4).
pub const REJECT_STREAM_START: u32 = 7;
/// Setpoint refused: a path job runs (only `stop` is heard during a job; it aborts the job).
/// ABI 5.
pub const REJECT_JOB_ACTIVE: u32 = 8;
/// Setpoint rejected: it jumps (position, velocity or acceleration beyond the task limits).
pub const REJECT_JUMP: u32 = 10;
/// The controller's output failed the safety gate (a limit would be exceeded): discarded,
/// controlled stop.
pub const REJECT_UNSAFE: u32 = 11;
/// The controller state did not match the last command (perturbed / corrupted) and was
/// corrected from it this cycle.
pub const DRIFT_CORRECTED: u32 = 12;
/// Controlled stop in progress (task decelerating).
pub const STOPPING: u32 = 20;
/// Holding at rest (the task; the nullspace motion may still move φz until it settles).
pub const HOLDING: u32 = 21;
/// Retired (was FROZEN: the last pose held with zero rates, a velocity step). Never sent.
pub const RETIRED_22: u32 = 22;
/// The next sample of the last command's verified brake — the stop that always exists — failed
/// its re-check (not possible while every published command is safe; never seen in the fuzz):
/// published anyway, counted in the motion layer's `invariant_breaches`.
pub const BRAKE_BEYOND_LIMITS: u32 = 23;
/// A `target` is reached: the task pose equals the goal exactly and is at rest. Sent every
/// period while the goal is held (φz may still move until the nullspace motion settles; q̇ = 0
/// exactly once it has). Replaces 21 while holding a reached target (ABI 4).
pub const TARGET_REACHED: u32 = 24;
/// Near a type-II singularity: outputs finite and limited, quality degraded.
pub const DEGRADED_SINGULAR: u32 = 30;
/// A target approach runs at reduced task velocity (the joints could not follow the configured
/// one).
pub const SLOWED: u32 = 31;
/// `on_jump = "blend"`: a tracked setpoint that jumped is being approached with the
/// jerk-limited generator instead of being tracked.
pub const BLENDING: u32 = 32;
/// A tracked setpoint was not consistent with the last command within the joint limits (jitter
/// or a step inside the jump tolerance, a corner the joints cannot take at this speed): the
/// command moved part of the way towards it this sample.
pub const TRACK_PARTIAL: u32 = 33;
/// Waiting for the robot (state `waiting-for-robot`, before the loop starts; in
/// `DaemonStatus.controller_status` only, never in a command): no joint-state sample received
/// yet.
pub const WAITING_NO_JOINT_STATE: u32 = 40;
/// Waiting for the robot: the joint-state samples received are not valid (wrong
/// `abi_version` or `n_actuated`, not finite, outside the actuators' position limits).
pub const WAITING_INVALID_JOINT_STATE: u32 = 41;
/// Waiting for the robot: the measured actuators still move (not at rest by the rule of
/// `crate::drive`, e.g. a drive finishing its quick stop).
pub const WAITING_ROBOT_MOVING: u32 = 42;

/// What a client does with a command carrying the code.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Class {
    /// Normal operation.
    Ok,
    /// The command is safe and follows the request, with a degraded quality or speed.
    Degraded,
    /// The request was refused; the daemon stops or holds.
    Refused,
    /// A stop / hold in progress or done.
    Stop,
    /// Never sent.
    Retired,
    /// The daemon waits for the robot before its loop starts (status record only).
    Waiting,
}

/// One row of the code table.
#[derive(Clone, Copy, Debug)]
pub struct Code {
    /// The number.
    pub code: u32,
    /// Constant name.
    pub name: &'static str,
    /// Class.
    pub class: Class,
    /// Meaning, one line.
    pub meaning: &'static str,
}

/// Every code, ascending.
pub const CODES: &[Code] = &[
    Code { code: OK, name: "OK", class: Class::Ok, meaning: "everything nominal" },
    Code { code: REJECT_NON_FINITE, name: "REJECT_NON_FINITE", class: Class::Refused, meaning: "setpoint not finite (the loop drops these before the controller: counted in rejected_non_finite)" },
    Code { code: REJECT_GIMBAL_LOCK, name: "REJECT_GIMBAL_LOCK", class: Class::Refused, meaning: "phi_y within the gimbal-lock margin of +-90 deg" },
    Code { code: REJECT_KINEMATICS, name: "REJECT_KINEMATICS", class: Class::Refused, meaning: "the kinematics fail at the setpoint" },
    Code { code: REJECT_WORKSPACE, name: "REJECT_WORKSPACE", class: Class::Refused, meaning: "outside the workspace: no phi_z puts every joint inside its position limits" },
    Code { code: REJECT_WORKSPACE_PHI_Z, name: "REJECT_WORKSPACE_PHI_Z", class: Class::Refused, meaning: "a joint position limit is violated at the current phi_z (another phi_z would do, not reachable within a sample)" },
    Code { code: REJECT_STOPPING_POINT, name: "REJECT_STOPPING_POINT", class: Class::Refused, meaning: "braking from the setpoint at the task deceleration would leave the joint position limits" },
    Code { code: REJECT_STREAM_START, name: "REJECT_STREAM_START", class: Class::Refused, meaning: "the first sample of a track stream does not continue the commanded task (pose within the jump tolerance, velocity within one sample): approach with target first" },
    Code { code: REJECT_JOB_ACTIVE, name: "REJECT_JOB_ACTIVE", class: Class::Refused, meaning: "a path job runs: track, target and hold setpoints are refused (stop aborts the job); ABI 5" },
    Code { code: REJECT_JUMP, name: "REJECT_JUMP", class: Class::Refused, meaning: "a track sample jumps: position beyond the jump tolerance, velocity or acceleration beyond the task limits" },
    Code { code: REJECT_UNSAFE, name: "REJECT_UNSAFE", class: Class::Refused, meaning: "the controller's output would leave a joint limit: discarded, controlled stop" },
    Code { code: DRIFT_CORRECTED, name: "DRIFT_CORRECTED", class: Class::Degraded, meaning: "the controller state did not match the last command and was corrected from it" },
    Code { code: STOPPING, name: "STOPPING", class: Class::Stop, meaning: "controlled stop in progress (task decelerating along its motion)" },
    Code { code: HOLDING, name: "HOLDING", class: Class::Stop, meaning: "task at rest (phi_z may still move until the nullspace motion settles)" },
    Code { code: RETIRED_22, name: "RETIRED_22", class: Class::Retired, meaning: "retired (was FROZEN); never sent" },
    Code { code: BRAKE_BEYOND_LIMITS, name: "BRAKE_BEYOND_LIMITS", class: Class::Stop, meaning: "the next sample of the last command's verified brake failed its re-check (not possible while every published command is safe; never seen): sent anyway and counted" },
    Code { code: TARGET_REACHED, name: "TARGET_REACHED", class: Class::Stop, meaning: "the target is reached: task pose = goal exactly, at rest (phi_z may still settle); replaces 21 while a reached target is held" },
    Code { code: DEGRADED_SINGULAR, name: "DEGRADED_SINGULAR", class: Class::Degraded, meaning: "near a type-II singularity: outputs finite and inside the limits, quality degraded" },
    Code { code: SLOWED, name: "SLOWED", class: Class::Degraded, meaning: "a target approach runs below the configured task velocity (the joints could not follow it)" },
    Code { code: BLENDING, name: "BLENDING", class: Class::Degraded, meaning: "on_jump = blend: a jumped track sample is approached with the jerk-limited generator" },
    Code { code: TRACK_PARTIAL, name: "TRACK_PARTIAL", class: Class::Degraded, meaning: "a track sample not reachable within the joint limits this sample: the command moved part of the way" },
    Code { code: WAITING_NO_JOINT_STATE, name: "WAITING_NO_JOINT_STATE", class: Class::Waiting, meaning: "state waiting-for-robot (status only, no command yet): no joint-state sample received" },
    Code { code: WAITING_INVALID_JOINT_STATE, name: "WAITING_INVALID_JOINT_STATE", class: Class::Waiting, meaning: "state waiting-for-robot: the joint-state samples are not valid (abi_version, n_actuated, not finite, outside the position limits)" },
    Code { code: WAITING_ROBOT_MOVING, name: "WAITING_ROBOT_MOVING", class: Class::Waiting, meaning: "state waiting-for-robot: the measured actuators still move (not at rest, see \"Drive side\")" },
];

/// The row of `code`, `None` for an unknown one.
pub fn describe(code: u32) -> Option<&'static Code> {
    CODES.iter().find(|c| c.code == code)
}

/// The code table as Markdown (part of the generated section of `docs/ABI.md`).
pub fn markdown() -> String {
    let mut out = String::from(
        "### Status codes\n\n`JointCommand.status` and `DaemonStatus.controller_status`.\n\n\
         | code | name | class | meaning |\n|---:|---|---|---|\n",
    );
    for c in CODES {
        let class = match c.class {
            Class::Ok => "ok",
            Class::Degraded => "degraded",
            Class::Refused => "refused",
            Class::Stop => "stop / hold",
            Class::Retired => "retired",
            Class::Waiting => "waiting",
        };
        out.push_str(&format!(
            "| {} | `{}` | {class} | {} |\n",
            c.code, c.name, c.meaning
        ));
    }
    out.push('\n');
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_are_ascending_and_unique() {
        for w in CODES.windows(2) {
            assert!(w[0].code < w[1].code, "{} then {}", w[0].code, w[1].code);
        }
        assert_eq!(
            describe(TARGET_REACHED).map(|c| c.name),
            Some("TARGET_REACHED")
        );
        assert!(describe(99).is_none());
    }
}

/// Job result codes ([`crate::JobReply::result`], [`crate::DaemonStatus::job_result`], ABI 5):
/// 0 = accepted / done.
pub const JOB_OK: u32 = 0;
/// The request's `abi_version` is not [`crate::ABI_VERSION`].
pub const JOB_BAD_ABI: u32 = 1;
/// Unknown `kind`.
pub const JOB_UNKNOWN_KIND: u32 = 2;
/// `job_id` is 0.
pub const JOB_BAD_ID: u32 = 3;
/// Fewer than 2 or more than [`crate::MAX_JOB_WAYPOINTS`] waypoints.
pub const JOB_WAYPOINT_COUNT: u32 = 4;
/// A waypoint, a limit or the start φz is NaN or infinite.
pub const JOB_NON_FINITE: u32 = 5;
/// A velocity limit, acceleration or jerk time ≤ 0, or above the daemon's task limits.
pub const JOB_BAD_LIMITS: u32 = 6;
/// A waypoint is outside the workspace (no φz puts every joint inside its limits, or the
/// gimbal lock), or the fixed start φz is infeasible there.
pub const JOB_UNREACHABLE: u32 = 7;
/// The planner found no plan inside every joint limit.
pub const JOB_NO_PLAN: u32 = 8;
/// Another job is planning or moving the robot.
pub const JOB_BUSY: u32 = 9;
/// No accepted job with this `job_id` (start, feed, pause, resume or abort).
pub const JOB_UNKNOWN_JOB: u32 = 10;
/// A setpoint stream is live: the job does not start (end or stop the stream first).
pub const JOB_STREAM_ACTIVE: u32 = 11;
/// The feed is not finite or outside 0..=1.
pub const JOB_BAD_FEED: u32 = 12;
/// The request does not fit the job's state (start twice, resume a running job, pause a
/// finished one, …).
pub const JOB_WRONG_STATE: u32 = 13;
/// Unknown `flags` bits.
pub const JOB_BAD_FLAGS: u32 = 14;
/// The motion layer could not follow the plan (`job_result` only; the job failed): the command
/// stopped in a controlled stop.
pub const JOB_FOLLOW_FAILED: u32 = 15;
/// The daemon is shutting down.
pub const JOB_SHUTTING_DOWN: u32 = 16;
/// This daemon serves no path jobs (no planner for its robot).
pub const JOB_NOT_SUPPORTED: u32 = 17;
/// The path needs more than [`crate::MAX_JOB_SAMPLES`] plan samples (its duration at the
/// loop period; e.g. a tiny `v_max`): refused before it is planned or allocated.
pub const JOB_TOO_LONG: u32 = 18;
/// Planning took longer than the daemon's bound (`[jobs] max_planning_time_ms`, at most
/// [`crate::MAX_JOB_PLANNING_MS`]): no plan.
pub const JOB_PLAN_TIMEOUT: u32 = 19;
/// The daemon restarted while the job was active: the job lived only in the old instance's
/// memory and is over — failed, never resumed. Never sent by a daemon: the client's verdict
/// when the status record shows a restarted daemon (its `sequence` or `cycles` went back, or
/// `job_id` 0 after the job was seen): `motiongen_client::JobWatch`, Python `JobWatch`.
pub const JOB_DAEMON_RESTARTED: u32 = 20;

/// One row of the job result table.
#[derive(Clone, Copy, Debug)]
pub struct JobCode {
    /// The number.
    pub code: u32,
    /// Constant name.
    pub name: &'static str,
    /// Meaning, one line.
    pub meaning: &'static str,
}

/// Every job result code, ascending.
pub const JOB_CODES: &[JobCode] = &[
    JobCode { code: JOB_OK, name: "JOB_OK", meaning: "accepted / done" },
    JobCode { code: JOB_BAD_ABI, name: "JOB_BAD_ABI", meaning: "abi_version is not this daemon's" },
    JobCode { code: JOB_UNKNOWN_KIND, name: "JOB_UNKNOWN_KIND", meaning: "unknown request kind" },
    JobCode { code: JOB_BAD_ID, name: "JOB_BAD_ID", meaning: "job_id is 0" },
    JobCode { code: JOB_WAYPOINT_COUNT, name: "JOB_WAYPOINT_COUNT", meaning: "fewer than 2 or more than 64 waypoints" },
    JobCode { code: JOB_NON_FINITE, name: "JOB_NON_FINITE", meaning: "a waypoint, limit or start phi_z is NaN or infinite" },
    JobCode { code: JOB_BAD_LIMITS, name: "JOB_BAD_LIMITS", meaning: "a velocity limit, acceleration or jerk time <= 0, or above the daemon's task limits" },
    JobCode { code: JOB_UNREACHABLE, name: "JOB_UNREACHABLE", meaning: "a waypoint outside the workspace (or gimbal lock), or the fixed start phi_z infeasible there" },
    JobCode { code: JOB_NO_PLAN, name: "JOB_NO_PLAN", meaning: "no plan inside every joint limit was found" },
    JobCode { code: JOB_BUSY, name: "JOB_BUSY", meaning: "another job is planning or moving the robot" },
    JobCode { code: JOB_UNKNOWN_JOB, name: "JOB_UNKNOWN_JOB", meaning: "no accepted job with this job_id" },
    JobCode { code: JOB_STREAM_ACTIVE, name: "JOB_STREAM_ACTIVE", meaning: "a setpoint stream is live: end or stop it first" },
    JobCode { code: JOB_BAD_FEED, name: "JOB_BAD_FEED", meaning: "feed not finite or outside 0..1" },
    JobCode { code: JOB_WRONG_STATE, name: "JOB_WRONG_STATE", meaning: "the request does not fit the job's state (start twice, resume a running job, ...)" },
    JobCode { code: JOB_BAD_FLAGS, name: "JOB_BAD_FLAGS", meaning: "unknown flags bits" },
    JobCode { code: JOB_FOLLOW_FAILED, name: "JOB_FOLLOW_FAILED", meaning: "the motion layer could not follow the plan: controlled stop (job_result of a failed job)" },
    JobCode { code: JOB_SHUTTING_DOWN, name: "JOB_SHUTTING_DOWN", meaning: "the daemon is shutting down" },
    JobCode { code: JOB_NOT_SUPPORTED, name: "JOB_NOT_SUPPORTED", meaning: "this daemon serves no path jobs" },
    JobCode { code: JOB_TOO_LONG, name: "JOB_TOO_LONG", meaning: "the path needs more than MAX_JOB_SAMPLES (200000) plan samples at the loop period: refused before planning" },
    JobCode { code: JOB_PLAN_TIMEOUT, name: "JOB_PLAN_TIMEOUT", meaning: "planning took longer than the daemon's bound ([jobs] max_planning_time_ms, at most MAX_JOB_PLANNING_MS = 60000)" },
    JobCode { code: JOB_DAEMON_RESTARTED, name: "JOB_DAEMON_RESTARTED", meaning: "client-side verdict, never sent: the daemon restarted while the job was active (status sequence or cycles went back, or job_id 0): the job failed, it is never resumed" },
];

/// The row of a job result code, `None` for an unknown one.
pub fn job_describe(code: u32) -> Option<&'static JobCode> {
    JOB_CODES.iter().find(|c| c.code == code)
}

/// The constant name of a job result code (`"unknown"` for an unknown one), for log lines.
pub fn job_name(code: u32) -> &'static str {
    job_describe(code).map_or("unknown", |c| c.name)
}

/// The job result table as Markdown (part of the generated section of `docs/ABI.md`).
pub fn job_markdown() -> String {
    let mut out = String::from(
        "### Job result codes\n\n`JobReply.result` and `DaemonStatus.job_result` (ABI 5).\n\n\
         | code | name | meaning |\n|---:|---|---|\n",
    );
    for c in JOB_CODES {
        out.push_str(&format!("| {} | `{}` | {} |\n", c.code, c.name, c.meaning));
    }
    out.push('\n');
    out
}
