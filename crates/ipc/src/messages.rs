//! The messages of the motiongen ABI and the numeric codes inside them: the daemon's three
//! (setpoint, command, status) and the robot side's [`ActuatorState`] (joint-state input read
//! once at start-up).
//!
//! Every message is `#[repr(C)]`, 8-byte aligned, has no implicit padding (checked at compile
//! time below and field by field in `tests/abi.rs`), starts with `abi_version: u32` and carries
//! a stable iceoryx2 type name. All physical quantities are SI: m, rad, s and their
//! derivatives; times are nanoseconds of `CLOCK_MONOTONIC` on the daemon's machine.
//!
//! No math and no validation beyond "is this code known" lives here: the daemon decides what
//! a valid setpoint is, the controller what a reachable one is.

use core::mem::{align_of, offset_of, size_of};
use iceoryx2::prelude::ZeroCopySend;

/// Version of the message layout. Bumped whenever any message changes size, order or meaning
/// (2: `DaemonStatus.rejected_publisher` appended, 272 → 280 bytes; 3:
/// `DaemonStatus.deadline_misses` appended, 280 → 288 bytes; 4: `TaskSetpoint.flags` (end of
/// stream) 144 → 152, `JointCommand.stream_id`/`played_sequence` 1128 → 1144,
/// `DaemonStatus.stream_id`/`stream_ends` 288 → 304, the [`RobotInfo`] service, status codes
/// 7 and 24, stale only in track mode).
/// The daemon stamps it into every message and into the `motiongen.abi_version` attribute of
/// every service; clients refuse a daemon with another version.
pub const ABI_VERSION: u32 = 6;

/// Capacity of the all-joints arrays (`q`, `qd`, `qdd`): 36 = 6 legs × 6 joints of a 6-UPS
/// hexapod. Only the first `n_joints` entries are valid; the rest are zero.
pub const MAX_JOINTS: usize = 36;
/// Capacity of the actuated-joint arrays (`theta*`). Only the first `n_actuated` are valid.
pub const N_ACTUATED_MAX: usize = 6;
/// Task coordinates y = (r_x, r_y, r_z, φx, φy): position in m, Cardan angles in rad.
pub const N_TASK: usize = 5;
/// Operational coordinates x = (r_x, r_y, r_z, φx, φy, φz).
pub const N_POSE: usize = 6;

/// What a setpoint asks for. Travels as `u32` in [`TaskSetpoint::mode`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u32)]
pub enum SetpointMode {
    /// Follow y, ẏ, ÿ as streamed (one setpoint per cycle expected).
    Track = 1,
    /// y is a goal pose; the daemon generates a jerk-limited approach (ẏ, ÿ ignored).
    Target = 2,
    /// Hold the current pose (y, ẏ, ÿ ignored).
    Hold = 3,
    /// Controlled stop: decelerate to rest within the limits, then hold.
    Stop = 4,
}

impl SetpointMode {
    /// The mode for a raw code, `None` for an unknown one.
    pub const fn from_u32(code: u32) -> Option<Self> {
        match code {
            1 => Some(Self::Track),
            2 => Some(Self::Target),
            3 => Some(Self::Hold),
            4 => Some(Self::Stop),
            _ => None,
        }
    }
}

/// State of the daemon's loop. Travels as `u32` in [`JointCommand::daemon_state`] and
/// [`DaemonStatus::state`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u32)]
pub enum DaemonState {
    /// Services are being created and the controller warmed; no command yet.
    Starting = 1,
    /// Running, but no valid setpoint received yet: controlled stop / hold.
    Idle = 2,
    /// Running and answering a live setpoint stream.
    Tracking = 3,
    /// The setpoint stream went stale (no new setpoint within the timeout): controlled stop,
    /// then hold until a new setpoint arrives.
    Stale = 4,
    /// SIGTERM/SIGINT received: controlled stop before exit.
    ShuttingDown = 5,
    /// The loop has ended; this is the final status.
    Stopped = 6,
    /// Running a path job (approach, path, pause): setpoints other than `stop` are refused
    /// (ABI 5).
    Job = 7,
    /// Before the loop starts: the daemon reads the robot's joint-state service and waits for a
    /// valid measured state at rest (`DaemonStatus.controller_status` holds the reason:
    /// `codes::WAITING_*`). No command is published in this state (ABI 6, no layout change).
    WaitingForRobot = 8,
}

impl DaemonState {
    /// The state for a raw code, `None` for an unknown one.
    pub const fn from_u32(code: u32) -> Option<Self> {
        match code {
            1 => Some(Self::Starting),
            2 => Some(Self::Idle),
            3 => Some(Self::Tracking),
            4 => Some(Self::Stale),
            5 => Some(Self::ShuttingDown),
            6 => Some(Self::Stopped),
            7 => Some(Self::Job),
            8 => Some(Self::WaitingForRobot),
            _ => None,
        }
    }

    /// Lower-case name as printed by tools.
    pub const fn name(self) -> &'static str {
        match self {
            Self::Starting => "starting",
            Self::Idle => "idle",
            Self::Tracking => "tracking",
            Self::Stale => "stale",
            Self::ShuttingDown => "shutting-down",
            Self::Stopped => "stopped",
            Self::Job => "job",
            Self::WaitingForRobot => "waiting-for-robot",
        }
    }
}

/// Bits of [`JointCommand::active_limits`]: which limit handling shaped this command.
/// Set by the controller; bits not listed are reserved and zero.
pub struct ActiveLimits;
impl ActiveLimits {
    /// A joint position limit was active (position-limit nullspace term or clamp).
    pub const POSITION: u32 = 1 << 0;
    /// A joint velocity limit was active.
    pub const VELOCITY: u32 = 1 << 1;
    /// A joint acceleration limit was active (nullspace acceleration scaled or clipped).
    pub const ACCELERATION: u32 = 1 << 2;
    /// The hyperbolic joint-limit potential was non-zero for at least one joint.
    pub const LIMIT_POTENTIAL: u32 = 1 << 3;
    /// The task itself could not be followed within the limits (task acceleration clipped).
    pub const TASK_CLIPPED: u32 = 1 << 4;
}

/// Bits of [`TaskSetpoint::flags`]; bits not listed are reserved and must be zero.
pub struct SetpointFlags;
impl SetpointFlags {
    /// The last sample of a `track` stream: the daemon plays it, then holds there (at rest) or
    /// brakes along the motion (still moving) and goes idle — no stale event, and the stream's
    /// publisher lock is released so that a new stream (any publisher, `sequence` from 1) may
    /// start.
    pub const END_OF_STREAM: u32 = 1 << 0;
    /// Every defined bit.
    pub const ALL: u32 = Self::END_OF_STREAM;
}

/// Kind of robot in [`RobotInfo::kind`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u32)]
pub enum RobotKind {
    /// 6-UPS hexapod: `q` holds 36 joints, leg i (0..6) at `6i..6i+6` = (u1, u2, prismatic
    /// stroke, s1, s2, s3); the actuated stroke of leg i is `q[6i+2]` = `theta[i]`.
    Hexapod6Ups = 1,
    /// Serial 6R arm: `q` holds the 6 joints base to tip, all actuated (`theta = q[0..6]`).
    Serial6R = 2,
}

/// Kind of one joint in [`RobotInfo::joint_kind`].
pub struct JointKind;
impl JointKind {
    /// Revolute: rad, rad/s, rad/s².
    pub const REVOLUTE: u32 = 1;
    /// Prismatic: m, m/s, m/s².
    pub const PRISMATIC: u32 = 2;
    /// One of a ball joint's three consecutive chain angles (rad, rad/s, rad/s², like a
    /// revolute joint): coordinates of one rotation B = Rz(q_a)·Rx(90°)·Rz(q_b)·Rx(90°)·Rz(q_c),
    /// not three pins. The limits in its three entries bound |ω| and |α| of the joint's rotation,
    /// not the angles' rates, and continuity is of B (docs/ABI.md, "Ball joints").
    pub const BALL: u32 = 3;
}

/// Bits of [`DaemonStatus::rt_flags`]: which real-time settings the OS granted.
pub struct RtFlags;
impl RtFlags {
    /// The loop thread runs under SCHED_FIFO with the configured priority.
    pub const SCHED_FIFO: u32 = 1 << 0;
    /// The loop thread is pinned to the configured CPUs.
    pub const AFFINITY: u32 = 1 << 1;
    /// `mlockall(MCL_CURRENT | MCL_FUTURE)` succeeded.
    pub const MLOCKALL: u32 = 1 << 2;
}

/// A pointing-task setpoint, client → daemon, service `{prefix}/setpoint`.
///
/// 152 bytes, 8-byte aligned. The client fills every field; `sequence` must strictly increase
/// over the life of a stream (the daemon ignores and counts repeats and steps backwards).
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
#[type_name("motiongen.TaskSetpoint")]
#[repr(C)]
pub struct TaskSetpoint {
    /// Must equal [`ABI_VERSION`].
    pub abi_version: u32,
    /// A [`SetpointMode`] code.
    pub mode: u32,
    /// Strictly increasing per stream; 0 is never valid (0 means "none" in commands).
    pub sequence: u64,
    /// Client's send time, ns of CLOCK_MONOTONIC (informational; the daemon uses receive time).
    pub timestamp_ns: u64,
    /// Task coordinates y = (r_x, r_y, r_z [m], φx, φy [rad]).
    pub y: [f64; N_TASK],
    /// ẏ: m/s and rad/s.
    pub yd: [f64; N_TASK],
    /// ÿ: m/s² and rad/s².
    pub ydd: [f64; N_TASK],
    /// [`SetpointFlags`] bits (ABI 4).
    pub flags: u32,
    /// Must be zero (ABI 4).
    pub reserved: u32,
}

impl TaskSetpoint {
    /// A setpoint with the current ABI version.
    pub const fn new(
        sequence: u64,
        timestamp_ns: u64,
        mode: SetpointMode,
        y: [f64; N_TASK],
        yd: [f64; N_TASK],
        ydd: [f64; N_TASK],
    ) -> Self {
        Self {
            abi_version: ABI_VERSION,
            mode: mode as u32,
            sequence,
            timestamp_ns,
            y,
            yd,
            ydd,
            flags: 0,
            reserved: 0,
        }
    }

    /// The same setpoint marked as the last sample of its stream ([`SetpointFlags::END_OF_STREAM`]).
    pub const fn end_of_stream(mut self) -> Self {
        self.flags |= SetpointFlags::END_OF_STREAM;
        self
    }

    /// Whether this is the last sample of its stream.
    pub const fn is_end_of_stream(&self) -> bool {
        self.flags & SetpointFlags::END_OF_STREAM != 0
    }

    /// The mode, `None` for an unknown code.
    pub const fn mode(&self) -> Option<SetpointMode> {
        SetpointMode::from_u32(self.mode)
    }
}

/// One joint command, daemon → clients (robot controller, recorders), service `{prefix}/command`,
/// one per executed cycle.
///
/// 1144 bytes, 8-byte aligned. The daemon fills the header (`abi_version` … `wakeup_ns`,
/// `stream_id`); the controller fills the rest.
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
#[type_name("motiongen.JointCommand")]
#[repr(C)]
pub struct JointCommand {
    /// Equals [`ABI_VERSION`].
    pub abi_version: u32,
    /// Controller status/fault code of this step; 0 = ok.
    pub status: u32,
    /// Strictly increasing, +1 per command the loop produced (a gap means a dropped command).
    pub sequence: u64,
    /// Index of the period this command was computed in (0 = first period after start).
    pub cycle: u64,
    /// `sequence` of the newest setpoint the controller had accepted; 0 = none yet.
    pub setpoint_sequence: u64,
    /// Release time of the period (its absolute deadline start), ns CLOCK_MONOTONIC.
    pub timestamp_ns: u64,
    /// A [`DaemonState`] code.
    pub daemon_state: u32,
    /// Number of valid entries in `q`, `qd`, `qdd` (≤ [`MAX_JOINTS`]).
    pub n_joints: u32,
    /// Number of valid entries in `theta`, `thetad`, `thetadd` (≤ [`N_ACTUATED_MAX`]).
    pub n_actuated: u32,
    /// [`ActiveLimits`] bits.
    pub active_limits: u32,
    /// Time from wake-up to the end of the controller step, ns.
    pub compute_ns: u32,
    /// Wake-up latency of this period (actual wake-up − release time), ns, saturated at u32::MAX.
    pub wakeup_ns: u32,
    /// All joint positions q: rad (revolute) or m (prismatic).
    pub q: [f64; MAX_JOINTS],
    /// All joint velocities q̇: rad/s or m/s.
    pub qd: [f64; MAX_JOINTS],
    /// All joint accelerations q̈: rad/s² or m/s².
    pub qdd: [f64; MAX_JOINTS],
    /// Actuated joint positions θ: rad or m.
    pub theta: [f64; N_ACTUATED_MAX],
    /// Actuated joint velocities θ̇.
    pub thetad: [f64; N_ACTUATED_MAX],
    /// Actuated joint accelerations θ̈.
    pub thetadd: [f64; N_ACTUATED_MAX],
    /// Full pose x = (r_x, r_y, r_z [m], φx, φy, φz [rad]) incl. the chosen redundant φz.
    pub x: [f64; N_POSE],
    /// Optimisation criterion h (condition number of the manipulator Jacobian), dimensionless.
    pub h: f64,
    /// The stream `setpoint_sequence` belongs to: +1 each time the daemon accepts the first
    /// setpoint of a new stream (after start, a stale stream or an ended one); 0 = none yet
    /// (ABI 4).
    pub stream_id: u64,
    /// `sequence` of the stream sample this command plays (track mode; samples are played one
    /// per period and may lag `setpoint_sequence`), 0 when no stream sample is played (ABI 4).
    pub played_sequence: u64,
}

impl JointCommand {
    /// All zeros with the current ABI version.
    pub const EMPTY: Self = Self {
        abi_version: ABI_VERSION,
        status: 0,
        sequence: 0,
        cycle: 0,
        setpoint_sequence: 0,
        timestamp_ns: 0,
        daemon_state: DaemonState::Starting as u32,
        n_joints: 0,
        n_actuated: 0,
        active_limits: 0,
        compute_ns: 0,
        wakeup_ns: 0,
        q: [0.0; MAX_JOINTS],
        qd: [0.0; MAX_JOINTS],
        qdd: [0.0; MAX_JOINTS],
        theta: [0.0; N_ACTUATED_MAX],
        thetad: [0.0; N_ACTUATED_MAX],
        thetadd: [0.0; N_ACTUATED_MAX],
        x: [0.0; N_POSE],
        h: 0.0,
        stream_id: 0,
        played_sequence: 0,
    };
}

impl Default for JointCommand {
    fn default() -> Self {
        Self::EMPTY
    }
}

/// Health and counters of the daemon, service `{prefix}/status`, published by a non-real-time
/// thread at the configured rate and once more, with `state = Stopped`, at exit.
///
/// 344 bytes, 8-byte aligned. Counters are totals since start. Identities that hold in the
/// final status (and, up to the commands in flight, in every status):
/// `cycles = steps + skipped_periods`, `steps = commands_published + command_drops +
/// publish_errors`, hence `cycles = commands_published + (skipped_periods + command_drops +
/// publish_errors)`, and `deadline_misses = overruns_wakeup + overruns_compute +
/// skipped_periods`. Latency figures are p50/p99/max since start with ≤ 3.2 % bucket error
/// (max is exact).
#[derive(Clone, Copy, Debug, PartialEq, Default, ZeroCopySend)]
#[type_name("motiongen.DaemonStatus")]
#[repr(C)]
pub struct DaemonStatus {
    /// Equals [`ABI_VERSION`].
    pub abi_version: u32,
    /// A [`DaemonState`] code.
    pub state: u32,
    /// [`RtFlags`] bits: what the OS granted.
    pub rt_flags: u32,
    /// Status code of the controller's most recent step; 0 = ok.
    pub controller_status: u32,
    /// +1 per status message.
    pub sequence: u64,
    /// Time the status was assembled, ns CLOCK_MONOTONIC.
    pub timestamp_ns: u64,
    /// Loop period, ns.
    pub period_ns: u64,
    /// Periods elapsed since the loop started (executed or skipped).
    pub cycles: u64,
    /// Controller steps executed (= commands produced).
    pub steps: u64,
    /// Commands sent on `{prefix}/command`.
    pub commands_published: u64,
    /// Periods not executed because the loop fell behind (skip policy, or beyond the catch-up cap).
    pub skipped_periods: u64,
    /// Commands dropped because the hand-off queue to the publisher thread was full.
    pub command_drops: u64,
    /// Commands the publisher thread failed to loan or send.
    pub publish_errors: u64,
    /// Overruns (step ended after its deadline) attributed to a late wake-up.
    pub overruns_wakeup: u64,
    /// Overruns attributed to compute time.
    pub overruns_compute: u64,
    /// Periods executed late, back-to-back, under the catch-up policy.
    pub catch_up_cycles: u64,
    /// Setpoints accepted.
    pub setpoints_accepted: u64,
    /// Setpoints ignored: wrong `abi_version`.
    pub rejected_abi: u64,
    /// Setpoints ignored: `sequence` not greater than the last accepted one.
    pub rejected_sequence: u64,
    /// Setpoints ignored: unknown `mode`.
    pub rejected_mode: u64,
    /// Setpoints ignored: a NaN or infinite value in y, ẏ or ÿ.
    pub rejected_non_finite: u64,
    /// Valid setpoints superseded by a newer one received in the same cycle.
    pub setpoints_superseded: u64,
    /// Errors returned by the setpoint subscriber.
    pub receive_errors: u64,
    /// Times the setpoint stream went stale (no new setpoint within the timeout).
    pub stale_events: u64,
    /// Log events dropped because the loop's log queue was full.
    pub log_drops: u64,
    /// `sequence` of the last accepted setpoint; 0 = none.
    pub last_setpoint_sequence: u64,
    /// `sequence` of the last command produced; 0 = none.
    pub last_command_sequence: u64,
    /// Wake-up latency (actual wake-up − release time) p50, ns.
    pub wakeup_p50_ns: u64,
    /// Wake-up latency p99, ns.
    pub wakeup_p99_ns: u64,
    /// Wake-up latency max, ns.
    pub wakeup_max_ns: u64,
    /// Compute time (wake-up → step done) p50, ns.
    pub compute_p50_ns: u64,
    /// Compute time p99, ns.
    pub compute_p99_ns: u64,
    /// Compute time max, ns.
    pub compute_max_ns: u64,
    /// Hand-off latency (command enqueued by the loop → sent by the publisher thread) p50, ns.
    pub handoff_p50_ns: u64,
    /// Hand-off latency p99, ns.
    pub handoff_p99_ns: u64,
    /// Hand-off latency max, ns.
    pub handoff_max_ns: u64,
    /// Setpoints ignored: sent by another publisher while the loop is locked onto the live
    /// stream's publisher (ABI 2; appended, so every earlier offset is unchanged).
    pub rejected_publisher: u64,
    /// Deadline misses: periods executed late (`overruns_wakeup + overruns_compute`) plus
    /// periods skipped (`skipped_periods`) — every period whose command was not out by the end
    /// of its own period (ABI 3; appended).
    pub deadline_misses: u64,
    /// Id of the newest stream accepted (as in [`JointCommand::stream_id`]); 0 = none (ABI 4).
    pub stream_id: u64,
    /// Track streams ended by their client ([`SetpointFlags::END_OF_STREAM`]), ABI 4.
    pub stream_ends: u64,
    /// Id of the newest path job submitted; 0 = none (ABI 5).
    pub job_id: u64,
    /// A [`JobState`] code of that job (ABI 5).
    pub job_state: u32,
    /// Result code of that job: 0, or the `codes::JOB_*` reason it was refused or failed.
    pub job_result: u32,
    /// Path parameter of the job's command: waypoint index + fraction of the segment (as in
    /// `motiongen simulate`), ABI 5.
    pub job_s: f64,
    /// Time left on the path at the current feed (the planned remainder / feed; +inf while
    /// paused), s, ABI 5.
    pub job_remaining_s: f64,
    /// Feed override in effect (the path speed's current factor, 0..=1), ABI 5.
    pub job_feed: f64,
}

/// Capacity of a name in [`RobotInfo`] (UTF-8, NUL-padded, at most this many bytes).
pub const NAME_BYTES: usize = 16;

/// What a client needs to check every command without the robot file, daemon → clients,
/// service `{prefix}/robot_info`: published once at start (history 1: a subscriber that
/// connects later receives it too) and again whenever it changes (`sequence` + 1).
///
/// 2152 bytes, 8-byte aligned. Limits are SI (rad or m per joint kind); `±inf` = no limit.
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
#[type_name("motiongen.RobotInfo")]
#[repr(C)]
pub struct RobotInfo {
    /// Equals [`ABI_VERSION`].
    pub abi_version: u32,
    /// A [`RobotKind`] code.
    pub kind: u32,
    /// Valid entries of the per-joint arrays (= `JointCommand::n_joints`).
    pub n_joints: u32,
    /// Valid entries of `actuated_index` (= `JointCommand::n_actuated`).
    pub n_actuated: u32,
    /// +1 per published change; 1 = the first.
    pub sequence: u64,
    /// FNV-1a 64 of the robot file's bytes as loaded.
    pub robot_file_hash: u64,
    /// Loop period = sample time of a track stream, ns.
    pub period_ns: u64,
    /// Index in `q` of actuated joint i (`theta[i] = q[actuated_index[i]]`).
    pub actuated_index: [u32; N_ACTUATED_MAX],
    /// [`JointKind`] per joint.
    pub joint_kind: [u32; MAX_JOINTS],
    /// Lower position limit per joint, rad or m.
    pub q_min: [f64; MAX_JOINTS],
    /// Upper position limit per joint, rad or m.
    pub q_max: [f64; MAX_JOINTS],
    /// Velocity limit |q̇| per joint, rad/s or m/s.
    pub qd_max: [f64; MAX_JOINTS],
    /// Acceleration limit |q̈| per joint, rad/s² or m/s².
    pub qdd_max: [f64; MAX_JOINTS],
    /// Task velocity limit per task axis (m/s, rad/s): track samples and generated motions.
    pub task_v_max: [f64; N_TASK],
    /// Task acceleration limit per task axis (m/s², rad/s²).
    pub task_a_max: [f64; N_TASK],
    /// Largest |y − y_predicted| a track sample may have (m, rad) before it is a jump.
    pub jump_tolerance: [f64; N_TASK],
    /// Robot name (the robot file's name), UTF-8, NUL-padded.
    pub robot_name: [u8; 64],
    /// Daemon version (`motiongen` crate version), UTF-8, NUL-padded.
    pub daemon_version: [u8; 32],
    /// Joint names in `q` order, UTF-8, NUL-padded.
    pub joint_names: [[u8; NAME_BYTES]; MAX_JOINTS],
}

impl RobotInfo {
    /// All zeros (no joints) with the current ABI version.
    pub const EMPTY: Self = Self {
        abi_version: ABI_VERSION,
        kind: 0,
        n_joints: 0,
        n_actuated: 0,
        sequence: 0,
        robot_file_hash: 0,
        period_ns: 0,
        actuated_index: [0; N_ACTUATED_MAX],
        joint_kind: [0; MAX_JOINTS],
        q_min: [0.0; MAX_JOINTS],
        q_max: [0.0; MAX_JOINTS],
        qd_max: [0.0; MAX_JOINTS],
        qdd_max: [0.0; MAX_JOINTS],
        task_v_max: [0.0; N_TASK],
        task_a_max: [0.0; N_TASK],
        jump_tolerance: [0.0; N_TASK],
        robot_name: [0; 64],
        daemon_version: [0; 32],
        joint_names: [[0; NAME_BYTES]; MAX_JOINTS],
    };

    /// Copies `s` into a NUL-padded name field (truncated at a character boundary).
    pub fn put_name(dst: &mut [u8], s: &str) {
        dst.fill(0);
        let mut n = s.len().min(dst.len());
        while !s.is_char_boundary(n) {
            n -= 1;
        }
        dst[..n].copy_from_slice(&s.as_bytes()[..n]);
    }

    /// A NUL-padded name field as text (up to the first NUL; invalid UTF-8 → `None`).
    pub fn name_of(src: &[u8]) -> Option<&str> {
        let n = src.iter().position(|&b| b == 0).unwrap_or(src.len());
        core::str::from_utf8(&src[..n]).ok()
    }
}

/// FNV-1a, 64 bit: the robot file's content hash in [`RobotInfo::robot_file_hash`].
pub const fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut i = 0;
    while i < bytes.len() {
        h ^= bytes[i] as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
        i += 1;
    }
    h
}

/// Measured actuator positions, robot controller → daemon, on the joint-state service
/// (`[initial] joint_state_service` in the daemon config; conventionally
/// `{prefix}/actuator_state`).
///
/// 72 bytes, 8-byte aligned, no padding (the two `u32` fill the first 8 bytes). The daemon reads
/// it only at start-up, before its loop runs: it waits for one valid sample and computes the
/// start pose from `theta` by hexapod forward kinematics. The robot side should publish it
/// periodically (e.g. every cycle of its own loop): iceoryx2 hands the history sample to a newly
/// connected subscriber on the publisher's next send.
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
#[type_name("motiongen.ActuatorState")]
#[repr(C)]
pub struct ActuatorState {
    /// Must equal [`ABI_VERSION`].
    pub abi_version: u32,
    /// Number of valid entries in `theta`; must equal the robot's actuated joints (6).
    pub n_actuated: u32,
    /// +1 per sample (informational).
    pub sequence: u64,
    /// Measurement time, ns CLOCK_MONOTONIC of the publisher's machine (informational).
    pub timestamp_ns: u64,
    /// Measured actuated joint positions θ (hexapod: leg lengths), m; leg order of the robot file.
    pub theta: [f64; N_ACTUATED_MAX],
}

impl ActuatorState {
    /// A sample with the current ABI version and all six entries valid.
    pub const fn new(sequence: u64, timestamp_ns: u64, theta: [f64; N_ACTUATED_MAX]) -> Self {
        Self {
            abi_version: ABI_VERSION,
            n_actuated: N_ACTUATED_MAX as u32,
            sequence,
            timestamp_ns,
            theta,
        }
    }
}

// Layout guards: a change here is an ABI change (bump ABI_VERSION, regenerate docs/ABI.md).
const _: () = assert!(size_of::<TaskSetpoint>() == 152);
const _: () = assert!(offset_of!(TaskSetpoint, flags) == 144);
const _: () = assert!(align_of::<TaskSetpoint>() == 8);
const _: () = assert!(offset_of!(TaskSetpoint, mode) == 4);
const _: () = assert!(offset_of!(TaskSetpoint, sequence) == 8);
const _: () = assert!(offset_of!(TaskSetpoint, timestamp_ns) == 16);
const _: () = assert!(offset_of!(TaskSetpoint, y) == 24);
const _: () = assert!(offset_of!(TaskSetpoint, yd) == 64);
const _: () = assert!(offset_of!(TaskSetpoint, ydd) == 104);

const _: () = assert!(size_of::<JointCommand>() == 1144);
const _: () = assert!(offset_of!(JointCommand, stream_id) == 1128);
const _: () = assert!(align_of::<JointCommand>() == 8);
const _: () = assert!(offset_of!(JointCommand, sequence) == 8);
const _: () = assert!(offset_of!(JointCommand, timestamp_ns) == 32);
const _: () = assert!(offset_of!(JointCommand, daemon_state) == 40);
const _: () = assert!(offset_of!(JointCommand, wakeup_ns) == 60);
const _: () = assert!(offset_of!(JointCommand, q) == 64);
const _: () = assert!(offset_of!(JointCommand, qd) == 352);
const _: () = assert!(offset_of!(JointCommand, qdd) == 640);
const _: () = assert!(offset_of!(JointCommand, theta) == 928);
const _: () = assert!(offset_of!(JointCommand, x) == 1072);
const _: () = assert!(offset_of!(JointCommand, h) == 1120);

const _: () = assert!(size_of::<DaemonStatus>() == 344);
const _: () = assert!(offset_of!(DaemonStatus, stream_ends) == 296);
const _: () = assert!(align_of::<DaemonStatus>() == 8);
const _: () = assert!(offset_of!(DaemonStatus, sequence) == 16);
const _: () = assert!(offset_of!(DaemonStatus, cycles) == 40);
const _: () = assert!(offset_of!(DaemonStatus, wakeup_p50_ns) == 200);
const _: () = assert!(offset_of!(DaemonStatus, handoff_max_ns) == 264);
const _: () = assert!(offset_of!(DaemonStatus, rejected_publisher) == 272);
const _: () = assert!(offset_of!(DaemonStatus, deadline_misses) == 280);

const _: () = assert!(size_of::<RobotInfo>() == 2152);
const _: () = assert!(align_of::<RobotInfo>() == 8);
const _: () = assert!(offset_of!(RobotInfo, actuated_index) == 40);
const _: () = assert!(offset_of!(RobotInfo, q_min) == 208);
const _: () = assert!(offset_of!(RobotInfo, task_v_max) == 1360);
const _: () = assert!(offset_of!(RobotInfo, robot_name) == 1480);
const _: () = assert!(offset_of!(RobotInfo, joint_names) == 1576);

const _: () = assert!(size_of::<ActuatorState>() == 72);
const _: () = assert!(align_of::<ActuatorState>() == 8);
const _: () = assert!(offset_of!(ActuatorState, n_actuated) == 4);
const _: () = assert!(offset_of!(ActuatorState, sequence) == 8);
const _: () = assert!(offset_of!(ActuatorState, timestamp_ns) == 16);
const _: () = assert!(offset_of!(ActuatorState, theta) == 24);

/// Most waypoints a path job may carry ([`JobRequest::waypoints`]).
pub const MAX_JOB_WAYPOINTS: usize = 64;
/// Most segments of a path job (= [`MAX_JOB_WAYPOINTS`] − 1, [`JobReply::max_cond_per_segment`]).
pub const MAX_JOB_SEGMENTS: usize = MAX_JOB_WAYPOINTS - 1;
/// Most samples (one per loop period) a path job's plan may hold: 200 s at the default 1 ms
/// period, 36.8 MB of plan samples. A submit whose path needs more — at its own `v_max` and
/// timing, before any stretch — is refused with `codes::JOB_TOO_LONG` before it is planned,
/// and so is one whose plan grows beyond it while it is planned.
pub const MAX_JOB_SAMPLES: usize = 200_000;
/// Longest time the daemon plans one path job, ms (the default of `[jobs]
/// max_planning_time_ms`, which may only lower it): beyond it the submit is refused with
/// `codes::JOB_PLAN_TIMEOUT`. The milling path plans in ≈ 1.4 s on a 2-core VM.
pub const MAX_JOB_PLANNING_MS: u32 = 60_000;

/// What a [`JobRequest`] asks for. Travels as `u32` in [`JobRequest::kind`] and
/// [`JobReply::kind`] (ABI 5).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u32)]
pub enum JobRequestKind {
    /// Plan a path job (waypoints, limits, optional start φz); answered accepted or refused.
    Submit = 1,
    /// Run the accepted job: approach its start, then the path.
    Start = 2,
    /// Feed override: path speed × `feed` (0..=1), changed jerk-limited; the pose stays on the
    /// path.
    Feed = 3,
    /// Stop on the path inside every limit (feed to 0, remembering the feed).
    Pause = 4,
    /// Continue a paused job at the feed it had.
    Resume = 5,
    /// End the job: controlled stop (task and nullspace motion to rest).
    Abort = 6,
}

impl JobRequestKind {
    /// The kind for a raw code, `None` for an unknown one.
    pub const fn from_u32(code: u32) -> Option<Self> {
        match code {
            1 => Some(Self::Submit),
            2 => Some(Self::Start),
            3 => Some(Self::Feed),
            4 => Some(Self::Pause),
            5 => Some(Self::Resume),
            6 => Some(Self::Abort),
            _ => None,
        }
    }
}

/// Where a path job is. Travels as `u32` in [`DaemonStatus::job_state`] (ABI 5).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u32)]
pub enum JobState {
    /// No job submitted since start (or the last one was replaced).
    None = 0,
    /// The submitted job is being planned (non-real-time thread).
    Planning = 1,
    /// Accepted and planned; waiting for `start`.
    Ready = 2,
    /// Started: approaching the path's first pose (jerk-limited, φz to the plan's start).
    Approaching = 3,
    /// On the path.
    Running = 4,
    /// Pausing: the path speed ramps to 0 on the path.
    Pausing = 5,
    /// Paused at rest on the path.
    Paused = 6,
    /// The path's last pose is reached; the job is over.
    Done = 7,
    /// Aborted by the client (controlled stop), or by a `stop` setpoint.
    Aborted = 8,
    /// The motion layer could not follow the plan (`job_result` says why): controlled stop.
    Failed = 9,
}

impl JobState {
    /// The state for a raw code, `None` for an unknown one.
    pub const fn from_u32(code: u32) -> Option<Self> {
        match code {
            0 => Some(Self::None),
            1 => Some(Self::Planning),
            2 => Some(Self::Ready),
            3 => Some(Self::Approaching),
            4 => Some(Self::Running),
            5 => Some(Self::Pausing),
            6 => Some(Self::Paused),
            7 => Some(Self::Done),
            8 => Some(Self::Aborted),
            9 => Some(Self::Failed),
            _ => None,
        }
    }

    /// Lower-case name as printed by tools.
    pub const fn name(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Planning => "planning",
            Self::Ready => "ready",
            Self::Approaching => "approaching",
            Self::Running => "running",
            Self::Pausing => "pausing",
            Self::Paused => "paused",
            Self::Done => "done",
            Self::Aborted => "aborted",
            Self::Failed => "failed",
        }
    }

    /// The job moves the robot (approach, path, pause ramp or paused on the path): a second
    /// job, a stream or another start is refused.
    pub const fn is_active(self) -> bool {
        matches!(
            self,
            Self::Approaching | Self::Running | Self::Pausing | Self::Paused
        )
    }
}

/// Bits of [`JobRequest::flags`].
pub struct JobFlags;

impl JobFlags {
    /// `start_phi_z` fixes the φz of the path's first pose (otherwise the planner chooses it).
    pub const FIXED_START_PHI_Z: u32 = 1 << 0;
    /// `phi_z_hints` hold one φz per waypoint for the segment timing (the authors' generator
    /// synchronises φz with the other axes; the plan's φz is its own). Otherwise the timing
    /// comes from (r, φx, φy) alone.
    pub const PHI_Z_HINTS: u32 = 1 << 1;
    /// Every defined bit.
    pub const ALL: u32 = Self::FIXED_START_PHI_Z | Self::PHI_Z_HINTS;
}

/// A path-job request, client → daemon job thread, service `{prefix}/job` (ABI 5).
///
/// 3152 bytes, 8-byte aligned. The path is the scenario file's `multipoint` form: the tool
/// moves on straight lines between the waypoints, rest-to-rest per segment, with the authors'
/// jerk-limited timing (v_max, t_acc, t_jerk; a_max = v_max/t_acc, j_max = a_max/t_jerk).
/// Only `Submit` reads the path fields; every kind needs `job_id` (≠ 0) and `request_id`
/// (echoed in the reply).
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
#[type_name("motiongen.JobRequest")]
#[repr(C)]
pub struct JobRequest {
    /// Equals [`ABI_VERSION`].
    pub abi_version: u32,
    /// A [`JobRequestKind`] code.
    pub kind: u32,
    /// Client's number of this request, echoed in [`JobReply::request_id`].
    pub request_id: u64,
    /// The job this request is about (chosen by the client at submit, ≠ 0).
    pub job_id: u64,
    /// Valid waypoints (2..=[`MAX_JOB_WAYPOINTS`]); submit only.
    pub n_waypoints: u32,
    /// [`JobFlags`] bits; submit only.
    pub flags: u32,
    /// Path velocity limit of the position axes, m/s; submit only.
    pub v_max_m_s: f64,
    /// Path velocity limit of the angle axes, rad/s; submit only.
    pub v_max_rad_s: f64,
    /// Acceleration time (a_max = v_max / t_acc), s; submit only.
    pub t_acc_s: f64,
    /// Jerk time (j_max = a_max / t_jerk), s; submit only.
    pub t_jerk_s: f64,
    /// φz of the first waypoint when [`JobFlags::FIXED_START_PHI_Z`] is set, rad.
    pub start_phi_z: f64,
    /// Feed override 0..=1 (`Feed` only).
    pub feed: f64,
    /// Waypoints, 5 values each (r_x, r_y, r_z m, φx, φy rad), waypoint k at [5k, 5k+5).
    pub waypoints: [f64; 5 * MAX_JOB_WAYPOINTS],
    /// φz per waypoint for the segment timing when [`JobFlags::PHI_Z_HINTS`] is set, rad.
    pub phi_z_hints: [f64; MAX_JOB_WAYPOINTS],
}

impl JobRequest {
    /// A request of `kind` for `job_id`, everything else zero.
    pub const fn new(kind: JobRequestKind, request_id: u64, job_id: u64) -> Self {
        Self {
            abi_version: ABI_VERSION,
            kind: kind as u32,
            request_id,
            job_id,
            n_waypoints: 0,
            flags: 0,
            v_max_m_s: 0.0,
            v_max_rad_s: 0.0,
            t_acc_s: 0.0,
            t_jerk_s: 0.0,
            start_phi_z: 0.0,
            feed: 0.0,
            waypoints: [0.0; 5 * MAX_JOB_WAYPOINTS],
            phi_z_hints: [0.0; MAX_JOB_WAYPOINTS],
        }
    }

    /// Waypoint `k` (`None` beyond `n_waypoints` or the capacity).
    pub fn waypoint(&self, k: usize) -> Option<[f64; 5]> {
        if k >= (self.n_waypoints as usize).min(MAX_JOB_WAYPOINTS) {
            return None;
        }
        let mut w = [0.0; 5];
        w.copy_from_slice(&self.waypoints[5 * k..5 * k + 5]);
        Some(w)
    }
}

/// The daemon's answer to one [`JobRequest`], daemon → clients, service `{prefix}/job_reply`
/// (ABI 5). Every request read is answered once (`request_id`, `job_id`, `kind` echoed); a
/// submit is answered when its plan is made (or refused).
///
/// 560 bytes, 8-byte aligned.
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
#[type_name("motiongen.JobReply")]
#[repr(C)]
pub struct JobReply {
    /// Equals [`ABI_VERSION`].
    pub abi_version: u32,
    /// The [`JobRequestKind`] code answered.
    pub kind: u32,
    /// [`JobRequest::request_id`] of the request answered.
    pub request_id: u64,
    /// [`JobRequest::job_id`] of the request answered.
    pub job_id: u64,
    /// 0 = accepted / done; otherwise a job result code (`codes::JOB_*`).
    pub result: u32,
    /// Valid entries of `max_cond_per_segment` (submit: n_waypoints − 1).
    pub n_segments: u32,
    /// Planned duration of the path at feed 1 (approach excluded), s (submit).
    pub planned_duration_s: f64,
    /// Predicted max cond(J_x⁻¹) along the path (submit).
    pub predicted_max_cond: f64,
    /// Time the planner took, s (submit).
    pub planning_time_s: f64,
    /// Predicted max cond(J_x⁻¹) per segment s ∈ [k, k+1] (submit).
    pub max_cond_per_segment: [f64; MAX_JOB_SEGMENTS],
}

impl JobReply {
    /// An answer to `req` with `result`, no plan figures.
    pub const fn to(req: &JobRequest, result: u32) -> Self {
        Self {
            abi_version: ABI_VERSION,
            kind: req.kind,
            request_id: req.request_id,
            job_id: req.job_id,
            result,
            n_segments: 0,
            planned_duration_s: 0.0,
            predicted_max_cond: 0.0,
            planning_time_s: 0.0,
            max_cond_per_segment: [0.0; MAX_JOB_SEGMENTS],
        }
    }
}
const _: () = assert!(size_of::<JobRequest>() == 3152);
const _: () = assert!(size_of::<JobReply>() == 560);
