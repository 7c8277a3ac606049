//! The robot side's contract, in numbers: what a joint-state writer publishes, when the daemon
//! calls the robot "at rest" before it starts, and what a drive bridge does when the daemon's
//! commands stop or come from another daemon instance (`docs/ABI.md`, "Joint-state service" and
//! "Drive side"). [`markdown`] renders the tables of both sections; `tests/abi.rs` checks that
//! the page carries exactly them, so the numbers a bridge is written from are the code's.
//!
//! Only constants and their rendering live here: the daemon's start-up reader
//! (`motiongen::joint_state`) and the simulated drive (`motiongen::sim_drive`) apply them. No
//! math beyond a unit conversion, no I/O.

use crate::ABI_VERSION;

/// Window of the at-rest rule, ns: the daemon's start-up looks at the joint-state samples it
/// received in the last 50 ms.
pub const REST_WINDOW_NS: u64 = 50_000_000;
/// Fewest valid samples inside [`REST_WINDOW_NS`] for "at rest" (a writer must publish at
/// 100 Hz or faster; every period is the rule, 1 kHz).
pub const REST_MIN_SAMPLES: usize = 5;
/// At rest: every prismatic actuator's samples in the window lie within this band, m
/// (max − min). Below the half-sample position step a drive accepts at q̈_max (10 µm for the
/// hexapod's 20 m/s² legs at 1 kHz), so the daemon's first command — the newest sample — is a
/// continuous start for the drive.
pub const REST_TOLERANCE_M: f64 = 1e-6;
/// At rest: the same band for revolute actuators, rad (a few counts of a 20-bit encoder;
/// below ½·q̈_max·T² = 7.5 µrad of the UR5's 15 rad/s² joints at 1 kHz).
pub const REST_TOLERANCE_RAD: f64 = 5e-6;

/// A drive bridge quick-stops when no new command has arrived for this many loop periods
/// (20 ms at 1 kHz). Twice the daemon's default `[loop] max_catch_up_cycles` (10): a daemon
/// that wakes up late runs up to that many periods back-to-back and loses nothing, so a drive
/// that stopped earlier would stop a daemon that is only late; a dead one is detected within
/// 20 periods.
pub const COMMAND_TIMEOUT_PERIODS: u64 = 20;
/// The drive's quick-stop deceleration as a fraction of each actuator's q̈_max (1 = the limit
/// the daemon's commands respect; a drive's quick-stop deceleration object, CiA 402 0x6085).
pub const QUICK_STOP_DECEL_FRACTION: f64 = 1.0;

/// One row of the drive-side table.
#[derive(Clone, Copy, Debug)]
pub struct Rule {
    /// What is bounded.
    pub what: &'static str,
    /// The number, rendered.
    pub value: &'static str,
    /// The constant in this module.
    pub constant: &'static str,
}

fn fmt_g(v: f64) -> String {
    format!("{v:e}")
}

/// The joint-state writer's numbers (part of `docs/ABI.md`, "Joint-state service").
pub fn joint_state_markdown() -> String {
    let mut out = String::from("| what | value | constant |\n|---|---|---|\n");
    let rows = [
        (
            "`ActuatorState.abi_version` and the service attribute `motiongen.abi_version`"
                .to_string(),
            format!("{ABI_VERSION} (`\"{ABI_VERSION}\"`)"),
            "`motiongen_ipc::ABI_VERSION`",
        ),
        (
            "at-rest window: the samples received in the last".to_string(),
            format!("{} ms", REST_WINDOW_NS / 1_000_000),
            "`drive::REST_WINDOW_NS`",
        ),
        (
            "fewest valid samples in the window (a writer publishes at ≥ 100 Hz; every period is the rule)"
                .to_string(),
            REST_MIN_SAMPLES.to_string(),
            "`drive::REST_MIN_SAMPLES`",
        ),
        (
            "at rest: max − min of every prismatic actuator over the window at most".to_string(),
            format!("{} m", fmt_g(REST_TOLERANCE_M)),
            "`drive::REST_TOLERANCE_M`",
        ),
        (
            "at rest: max − min of every revolute actuator over the window at most".to_string(),
            format!("{} rad", fmt_g(REST_TOLERANCE_RAD)),
            "`drive::REST_TOLERANCE_RAD`",
        ),
    ];
    for (what, value, constant) in rows {
        out.push_str(&format!("| {what} | {value} | {constant} |\n"));
    }
    out
}

/// The drive side's numbers (part of `docs/ABI.md`, "Drive side").
pub fn markdown() -> String {
    let mut out = String::from("| what | value | constant |\n|---|---|---|\n");
    let rows = [
        (
            "commands stop: quick stop after no new command for",
            format!(
                "{COMMAND_TIMEOUT_PERIODS} periods ({} ms at the 1 kHz default)",
                COMMAND_TIMEOUT_PERIODS
            ),
            "`drive::COMMAND_TIMEOUT_PERIODS`",
        ),
        (
            "quick-stop deceleration per actuator, fraction of its `qdd_max`",
            format!("{QUICK_STOP_DECEL_FRACTION}"),
            "`drive::QUICK_STOP_DECEL_FRACTION`",
        ),
        (
            "another daemon instance: the command's iceoryx2 publisher id differs from the followed one, or its `sequence` is not above the last",
            "any such command".to_string(),
            "—",
        ),
        (
            "a new instance is followed from rest only if its first command continues the measured state: \\|θ − θ_meas − θ̇_meas·T\\| ≤ ½·`qdd_max`·T², \\|θ̇ − θ̇_meas\\| ≤ `qdd_max`·T",
            "T = 1 period".to_string(),
            "—",
        ),
    ];
    for (what, value, constant) in rows {
        out.push_str(&format!("| {what} | {value} | {constant} |\n"));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rest_tolerances_are_continuous_starts_for_the_reference_drives() {
        // ½·q̈_max·T² at 1 kHz: the hexapod's legs (20 m/s²), the UR5's joints (15 rad/s²).
        let t = 1e-3;
        assert!(REST_TOLERANCE_M < 0.5 * 20.0 * t * t);
        assert!(REST_TOLERANCE_RAD < 0.5 * 15.0 * t * t);
        assert!(markdown().contains("20 periods"));
        assert!(joint_state_markdown().contains(&format!("| {ABI_VERSION} (")));
    }
}
