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
/// No candidate met the output invariant: the brake along the current motion was published
/// anyway (counted in the motion layer's `invariant_breaches`).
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
    Code { code: REJECT_JUMP, name: "REJECT_JUMP", class: Class::Refused, meaning: "a track sample jumps: position beyond the jump tolerance, velocity or acceleration beyond the task limits" },
    Code { code: REJECT_UNSAFE, name: "REJECT_UNSAFE", class: Class::Refused, meaning: "the controller's output would leave a joint limit: discarded, controlled stop" },
    Code { code: DRIFT_CORRECTED, name: "DRIFT_CORRECTED", class: Class::Degraded, meaning: "the controller state did not match the last command and was corrected from it" },
    Code { code: STOPPING, name: "STOPPING", class: Class::Stop, meaning: "controlled stop in progress (task decelerating along its motion)" },
    Code { code: HOLDING, name: "HOLDING", class: Class::Stop, meaning: "task at rest (phi_z may still move until the nullspace motion settles)" },
    Code { code: RETIRED_22, name: "RETIRED_22", class: Class::Retired, meaning: "retired (was FROZEN); never sent" },
    Code { code: BRAKE_BEYOND_LIMITS, name: "BRAKE_BEYOND_LIMITS", class: Class::Stop, meaning: "no candidate met the output invariant: the brake along the current motion was sent anyway" },
    Code { code: TARGET_REACHED, name: "TARGET_REACHED", class: Class::Stop, meaning: "the target is reached: task pose = goal exactly, at rest (phi_z may still settle); replaces 21 while a reached target is held" },
    Code { code: DEGRADED_SINGULAR, name: "DEGRADED_SINGULAR", class: Class::Degraded, meaning: "near a type-II singularity: outputs finite and inside the limits, quality degraded" },
    Code { code: SLOWED, name: "SLOWED", class: Class::Degraded, meaning: "a target approach runs below the configured task velocity (the joints could not follow it)" },
    Code { code: BLENDING, name: "BLENDING", class: Class::Degraded, meaning: "on_jump = blend: a jumped track sample is approached with the jerk-limited generator" },
    Code { code: TRACK_PARTIAL, name: "TRACK_PARTIAL", class: Class::Degraded, meaning: "a track sample not reachable within the joint limits this sample: the command moved part of the way" },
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
