//! Machine-readable layout of the messages: every field's offset, size, C type and unit.
//!
//! The offsets come from `core::mem::offset_of!` on the real structs and every entry is
//! type-checked against its field, so this table cannot drift from the code. `tests/abi.rs`
//! checks that the fields tile each struct without holes and that `docs/ABI.md` contains
//! exactly the table [`markdown`] renders (run it with `MOTIONGEN_BLESS=1` to rewrite the file).
//!
//! [`MESSAGES`] are the three messages of the daemon's own services (what a client of the daemon
//! must declare); [`ACTUATOR_STATE`] is the robot side's start-up input on the joint-state
//! service, kept apart so that client-side layout checks over [`MESSAGES`] stay as they are. The
//! unit tests below check it the way `tests/abi.rs` checks [`MESSAGES`].

use crate::messages::{
    ActuatorState, DaemonStatus, JobReply, JobRequest, JointCommand, RobotInfo, TaskSetpoint,
};
use core::mem::{offset_of, size_of};

/// One field of a message.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Field {
    /// Field name (same in Rust, C and Python clients).
    pub name: &'static str,
    /// Byte offset from the start of the message.
    pub offset: usize,
    /// Size in bytes.
    pub size: usize,
    /// C type, e.g. `uint32_t`, `double[36]`.
    pub c_type: &'static str,
    /// Unit or encoding.
    pub unit: &'static str,
    /// One-line meaning.
    pub doc: &'static str,
}

/// One message: its iceoryx2 type name, size, alignment and fields in order.
#[derive(Clone, Copy, Debug)]
pub struct Message {
    /// Rust/ABI name of the struct.
    pub name: &'static str,
    /// Stable iceoryx2 type name (what `ZeroCopySend::type_name` returns).
    pub type_name: &'static str,
    /// `size_of` in bytes.
    pub size: usize,
    /// `align_of` in bytes.
    pub align: usize,
    /// Fields in memory order.
    pub fields: &'static [Field],
}

macro_rules! message {
    ($s:ident, $tn:literal, { $( $f:ident : $ty:ty => $c:literal, $unit:literal, $doc:literal; )* }) => {{
        // Type-check every entry against the struct: a wrong `$ty` fails to compile.
        #[allow(dead_code)]
        fn typecheck(s: &$s) { $( let _: &$ty = &s.$f; )* }
        Message {
            name: stringify!($s),
            type_name: $tn,
            size: size_of::<$s>(),
            align: core::mem::align_of::<$s>(),
            fields: &[ $( Field {
                name: stringify!($f),
                offset: offset_of!($s, $f),
                size: size_of::<$ty>(),
                c_type: $c,
                unit: $unit,
                doc: $doc,
            }, )* ],
        }
    }};
}

/// The three messages of the daemon's services.
pub const MESSAGES: [Message; 3] = [
    message!(TaskSetpoint, "motiongen.TaskSetpoint", {
        abi_version: u32 => "uint32_t", "-", "must equal ABI_VERSION (6)";
        mode: u32 => "uint32_t", "enum", "1 track, 2 target, 3 hold, 4 stop";
        sequence: u64 => "uint64_t", "count", "strictly increasing per stream, never 0";
        timestamp_ns: u64 => "uint64_t", "ns", "client send time, CLOCK_MONOTONIC (informational)";
        y: [f64; 5] => "double[5]", "m, m, m, rad, rad", "task pose (r_x, r_y, r_z, phi_x, phi_y), Cardan XYZ";
        yd: [f64; 5] => "double[5]", "m/s, rad/s", "task velocity (time derivative of y)";
        ydd: [f64; 5] => "double[5]", "m/s^2, rad/s^2", "task acceleration";
        flags: u32 => "uint32_t", "bits", "1 end of stream (last track sample); other bits 0 (ABI 4)";
        reserved: u32 => "uint32_t", "-", "must be 0 (ABI 4)";
    }),
    message!(JointCommand, "motiongen.JointCommand", {
        abi_version: u32 => "uint32_t", "-", "equals ABI_VERSION (6)";
        status: u32 => "uint32_t", "code", "controller status/fault code of this step, 0 = ok";
        sequence: u64 => "uint64_t", "count", "+1 per command produced; a gap = a dropped command";
        cycle: u64 => "uint64_t", "count", "period index the command was computed in";
        setpoint_sequence: u64 => "uint64_t", "count", "sequence of the newest accepted setpoint, 0 = none";
        timestamp_ns: u64 => "uint64_t", "ns", "release time of the period, CLOCK_MONOTONIC";
        daemon_state: u32 => "uint32_t", "enum", "DaemonState: 1 starting, 2 idle, 3 tracking, 4 stale, 5 shutting-down, 6 stopped, 7 job (ABI 5), 8 waiting-for-robot (status only)";
        n_joints: u32 => "uint32_t", "count", "valid entries in q, qd, qdd";
        n_actuated: u32 => "uint32_t", "count", "valid entries in theta, thetad, thetadd";
        active_limits: u32 => "uint32_t", "bits", "1 position, 2 velocity, 4 acceleration, 8 limit potential, 16 task clipped";
        compute_ns: u32 => "uint32_t", "ns", "wake-up to end of the controller step";
        wakeup_ns: u32 => "uint32_t", "ns", "wake-up latency of this period (saturated)";
        q: [f64; 36] => "double[36]", "rad or m", "all joint positions (first n_joints valid)";
        qd: [f64; 36] => "double[36]", "rad/s or m/s", "all joint velocities";
        qdd: [f64; 36] => "double[36]", "rad/s^2 or m/s^2", "all joint accelerations";
        theta: [f64; 6] => "double[6]", "rad or m", "actuated joint positions (first n_actuated valid)";
        thetad: [f64; 6] => "double[6]", "rad/s or m/s", "actuated joint velocities";
        thetadd: [f64; 6] => "double[6]", "rad/s^2 or m/s^2", "actuated joint accelerations";
        x: [f64; 6] => "double[6]", "m, m, m, rad, rad, rad", "full pose (r_x, r_y, r_z, phi_x, phi_y, phi_z) incl. the chosen phi_z";
        h: f64 => "double", "1", "criterion: condition number of the manipulator Jacobian";
        stream_id: u64 => "uint64_t", "count", "stream setpoint_sequence belongs to: +1 per new stream accepted, 0 = none (ABI 4)";
        played_sequence: u64 => "uint64_t", "count", "sequence of the track sample this command plays, 0 = none (ABI 4)";
    }),
    message!(DaemonStatus, "motiongen.DaemonStatus", {
        abi_version: u32 => "uint32_t", "-", "equals ABI_VERSION (6)";
        state: u32 => "uint32_t", "enum", "DaemonState (see JointCommand.daemon_state)";
        rt_flags: u32 => "uint32_t", "bits", "granted: 1 SCHED_FIFO, 2 CPU affinity, 4 mlockall";
        controller_status: u32 => "uint32_t", "code", "status code of the most recent step";
        sequence: u64 => "uint64_t", "count", "+1 per status message";
        timestamp_ns: u64 => "uint64_t", "ns", "assembly time, CLOCK_MONOTONIC";
        period_ns: u64 => "uint64_t", "ns", "loop period";
        cycles: u64 => "uint64_t", "count", "periods elapsed (executed or skipped)";
        steps: u64 => "uint64_t", "count", "controller steps executed = commands produced";
        commands_published: u64 => "uint64_t", "count", "commands sent";
        skipped_periods: u64 => "uint64_t", "count", "periods not executed (loop fell behind)";
        command_drops: u64 => "uint64_t", "count", "commands dropped: hand-off queue full";
        publish_errors: u64 => "uint64_t", "count", "commands the publisher failed to loan/send";
        overruns_wakeup: u64 => "uint64_t", "count", "step ended after its deadline, cause: late wake-up";
        overruns_compute: u64 => "uint64_t", "count", "step ended after its deadline, cause: compute";
        catch_up_cycles: u64 => "uint64_t", "count", "periods executed late back-to-back (catch-up policy)";
        setpoints_accepted: u64 => "uint64_t", "count", "setpoints accepted";
        rejected_abi: u64 => "uint64_t", "count", "setpoints ignored: wrong abi_version";
        rejected_sequence: u64 => "uint64_t", "count", "setpoints ignored: sequence not increasing";
        rejected_mode: u64 => "uint64_t", "count", "setpoints ignored: unknown mode";
        rejected_non_finite: u64 => "uint64_t", "count", "setpoints ignored: NaN/inf in y, yd, ydd";
        setpoints_superseded: u64 => "uint64_t", "count", "valid setpoints replaced by a newer one in the same cycle";
        receive_errors: u64 => "uint64_t", "count", "setpoint subscriber errors";
        stale_events: u64 => "uint64_t", "count", "times the stream went stale (timeout)";
        log_drops: u64 => "uint64_t", "count", "log events dropped: log queue full";
        last_setpoint_sequence: u64 => "uint64_t", "count", "sequence of the last accepted setpoint";
        last_command_sequence: u64 => "uint64_t", "count", "sequence of the last command produced";
        wakeup_p50_ns: u64 => "uint64_t", "ns", "wake-up latency, median";
        wakeup_p99_ns: u64 => "uint64_t", "ns", "wake-up latency, 99th percentile";
        wakeup_max_ns: u64 => "uint64_t", "ns", "wake-up latency, maximum";
        compute_p50_ns: u64 => "uint64_t", "ns", "compute time, median";
        compute_p99_ns: u64 => "uint64_t", "ns", "compute time, 99th percentile";
        compute_max_ns: u64 => "uint64_t", "ns", "compute time, maximum";
        handoff_p50_ns: u64 => "uint64_t", "ns", "loop enqueue to command sent, median";
        handoff_p99_ns: u64 => "uint64_t", "ns", "loop enqueue to command sent, 99th percentile";
        handoff_max_ns: u64 => "uint64_t", "ns", "loop enqueue to command sent, maximum";
        rejected_publisher: u64 => "uint64_t", "count", "setpoints ignored: another publisher than the live stream's (ABI 2)";
        deadline_misses: u64 => "uint64_t", "count", "periods late (overruns_wakeup + overruns_compute) + periods skipped (ABI 3)";
        stream_id: u64 => "uint64_t", "count", "id of the newest stream accepted, 0 = none (ABI 4)";
        stream_ends: u64 => "uint64_t", "count", "track streams ended by their end-of-stream flag (ABI 4)";
        job_id: u64 => "uint64_t", "count", "id of the newest path job submitted, 0 = none (ABI 5)";
        job_state: u32 => "uint32_t", "enum", "JobState: 0 none, 1 planning, 2 ready, 3 approaching, 4 running, 5 pausing, 6 paused, 7 done, 8 aborted, 9 failed (ABI 5)";
        job_result: u32 => "uint32_t", "code", "0, or the job result code it was refused or failed with (ABI 5)";
        job_s: f64 => "double", "1", "path parameter of the command: waypoint index + fraction of the segment, -1..0 on a planned approach from the robot's pose (ABI 5)";
        job_remaining_s: f64 => "double", "s", "planned time left on the path / feed; +inf while paused (ABI 5)";
        job_feed: f64 => "double", "1", "feed override in effect, 0..1 (ABI 5)";
    }),
];

/// The path-job messages (ABI 5): requests client → daemon, answers daemon → clients.
pub const JOB_MESSAGES: [Message; 2] = [
    message!(JobRequest, "motiongen.JobRequest", {
        abi_version: u32 => "uint32_t", "-", "must equal ABI_VERSION (6)";
        kind: u32 => "uint32_t", "enum", "JobRequestKind: 1 submit, 2 start, 3 feed, 4 pause, 5 resume, 6 abort";
        request_id: u64 => "uint64_t", "count", "client's number of the request, echoed in the reply";
        job_id: u64 => "uint64_t", "count", "the job (chosen by the client at submit), never 0";
        n_waypoints: u32 => "uint32_t", "count", "valid waypoints, 2..=64 (submit)";
        flags: u32 => "uint32_t", "bits", "1 start_phi_z fixes the first pose's phi_z, 2 phi_z_hints valid (submit); other bits 0";
        v_max_m_s: f64 => "double", "m/s", "path velocity limit, position axes (submit)";
        v_max_rad_s: f64 => "double", "rad/s", "path velocity limit, angle axes (submit)";
        t_acc_s: f64 => "double", "s", "acceleration time: a_max = v_max / t_acc (submit)";
        t_jerk_s: f64 => "double", "s", "jerk time: j_max = a_max / t_jerk (submit)";
        start_phi_z: f64 => "double", "rad", "phi_z at the first waypoint if flags bit 1 (submit)";
        feed: f64 => "double", "1", "feed override 0..1 (feed)";
        waypoints: [f64; 320] => "double[320]", "m, m, m, rad, rad", "waypoint k = (r_x, r_y, r_z, phi_x, phi_y) at [5k, 5k+5) (submit)";
        phi_z_hints: [f64; 64] => "double[64]", "rad", "phi_z per waypoint, segment timing only, if flags bit 2 (submit)";
    }),
    message!(JobReply, "motiongen.JobReply", {
        abi_version: u32 => "uint32_t", "-", "equals ABI_VERSION (6)";
        kind: u32 => "uint32_t", "enum", "the request kind answered";
        request_id: u64 => "uint64_t", "count", "request_id of the request answered";
        job_id: u64 => "uint64_t", "count", "job_id of the request answered";
        result: u32 => "uint32_t", "code", "0 accepted / done, else a job result code";
        n_segments: u32 => "uint32_t", "count", "valid entries of max_cond_per_segment (submit)";
        planned_duration_s: f64 => "double", "s", "path duration at feed 1, approach excluded (submit)";
        predicted_max_cond: f64 => "double", "1", "predicted max cond(J_x^-1) on the path (submit)";
        planning_time_s: f64 => "double", "s", "time the planner took (submit)";
        max_cond_per_segment: [f64; 63] => "double[63]", "1", "predicted max cond per segment s in [k, k+1] (submit)";
    }),
];

/// The robot-info message (daemon → clients, once at start and on change; ABI 4).
pub const ROBOT_INFO: Message = message!(RobotInfo, "motiongen.RobotInfo", {
    abi_version: u32 => "uint32_t", "-", "equals ABI_VERSION (6)";
    kind: u32 => "uint32_t", "enum", "RobotKind: 1 hexapod 6-UPS (36 joints), 2 serial 6R (6 joints)";
    n_joints: u32 => "uint32_t", "count", "valid entries of the per-joint arrays (= JointCommand.n_joints)";
    n_actuated: u32 => "uint32_t", "count", "valid entries of actuated_index (= JointCommand.n_actuated)";
    sequence: u64 => "uint64_t", "count", "+1 per published change, 1 = first";
    robot_file_hash: u64 => "uint64_t", "-", "FNV-1a 64 of the robot file's bytes";
    period_ns: u64 => "uint64_t", "ns", "loop period = sample time of a track stream";
    actuated_index: [u32; 6] => "uint32_t[6]", "index", "theta[i] = q[actuated_index[i]]";
    joint_kind: [u32; 36] => "uint32_t[36]", "enum", "per joint: 1 revolute (rad), 2 prismatic (m), 3 ball-joint angle (rad)";
    q_min: [f64; 36] => "double[36]", "rad or m", "lower position limit per joint (-inf = none)";
    q_max: [f64; 36] => "double[36]", "rad or m", "upper position limit per joint (+inf = none)";
    qd_max: [f64; 36] => "double[36]", "rad/s or m/s", "velocity limit per joint";
    qdd_max: [f64; 36] => "double[36]", "rad/s^2 or m/s^2", "acceleration limit per joint";
    task_v_max: [f64; 5] => "double[5]", "m/s, rad/s", "task velocity limit per task axis (r_x, r_y, r_z, phi_x, phi_y)";
    task_a_max: [f64; 5] => "double[5]", "m/s^2, rad/s^2", "task acceleration limit per task axis";
    jump_tolerance: [f64; 5] => "double[5]", "m, rad", "largest |y - y_predicted| of a track sample before it is a jump";
    robot_name: [u8; 64] => "char[64]", "UTF-8", "robot name, NUL-padded";
    daemon_version: [u8; 32] => "char[32]", "UTF-8", "daemon version, NUL-padded";
    joint_names: [[u8; 16]; 36] => "char[36][16]", "UTF-8", "joint names in q order, NUL-padded";
});

/// The joint-state message (robot → daemon, read once at start-up).
pub const ACTUATOR_STATE: Message = message!(ActuatorState, "motiongen.ActuatorState", {
    abi_version: u32 => "uint32_t", "-", "must equal ABI_VERSION (6)";
    n_actuated: u32 => "uint32_t", "count", "valid entries in theta; must be 6 (the hexapod's legs)";
    sequence: u64 => "uint64_t", "count", "+1 per sample (informational)";
    timestamp_ns: u64 => "uint64_t", "ns", "measurement time, publisher's CLOCK_MONOTONIC (informational)";
    theta: [f64; 6] => "double[6]", "m", "measured actuator positions (leg lengths), legs in robot-file order";
});

/// The services table (names, payloads, QoS) and the offsets tables of all messages as
/// Markdown: the generated part of `docs/ABI.md`.
pub fn markdown() -> String {
    use crate::{qos, ServiceKind};
    let mut out = String::new();
    out.push_str("### Services and QoS\n\n");
    out.push_str(
        "| service | payload | writer → reader | history | max subscriber buffer | \
         max borrowed per subscriber | max publishers | max subscribers | max nodes | \
         safe overflow |\n|---|---|---|---:|---:|---:|---:|---:|---:|---|\n",
    );
    for (suffix, payload, flow, q) in [
        (
            ServiceKind::Setpoint,
            MESSAGES[0].name,
            "client → daemon loop",
        ),
        (ServiceKind::Command, MESSAGES[1].name, "daemon → clients"),
        (ServiceKind::Status, MESSAGES[2].name, "daemon → clients"),
        (
            ServiceKind::RobotInfo,
            ROBOT_INFO.name,
            "daemon → clients (start-up and on change)",
        ),
        (
            ServiceKind::Job,
            JOB_MESSAGES[0].name,
            "client → daemon job thread",
        ),
        (
            ServiceKind::JobReply,
            JOB_MESSAGES[1].name,
            "daemon job thread → clients",
        ),
    ]
    .map(|(kind, payload, flow)| (kind.suffix(), payload, flow, qos::of(kind)))
    .into_iter()
    .chain([(
        crate::ACTUATOR_STATE_SUFFIX,
        ACTUATOR_STATE.name,
        "robot → daemon (start-up, read until at rest; name from `[initial] joint_state_service`)",
        qos::ACTUATOR_STATE,
    )]) {
        out.push_str(&format!(
            "| `{{prefix}}/{}` | `{payload}` | {flow} | {} | {} | {} | {} | {} | {} | {} |\n",
            suffix,
            q.history_size,
            q.subscriber_max_buffer_size,
            q.subscriber_max_borrowed_samples,
            q.max_publishers,
            q.max_subscribers,
            q.max_nodes,
            if q.safe_overflow { "yes" } else { "no" },
        ));
    }
    out.push('\n');
    for m in MESSAGES
        .iter()
        .chain([&ROBOT_INFO])
        .chain(JOB_MESSAGES.iter())
        .chain([&ACTUATOR_STATE])
    {
        out.push_str(&format!(
            "### {}\n\niceoryx2 type name `{}`, size {} bytes, alignment {}.\n\n",
            m.name, m.type_name, m.size, m.align
        ));
        out.push_str("| offset | size | field | C type | unit | meaning |\n");
        out.push_str("|---:|---:|---|---|---|---|\n");
        for f in m.fields {
            out.push_str(&format!(
                "| {} | {} | `{}` | `{}` | {} | {} |\n",
                f.offset, f.size, f.name, f.c_type, f.unit, f.doc
            ));
        }
        out.push('\n');
    }
    out.push_str(&crate::codes::markdown());
    out.push_str(&crate::codes::job_markdown());
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use iceoryx2::prelude::ZeroCopySend;

    #[test]
    fn robot_info_fields_tile_the_message() {
        let m = &ROBOT_INFO;
        let mut next = 0;
        for f in m.fields {
            assert_eq!(f.offset, next, "{}.{}: hole or overlap", m.name, f.name);
            next = f.offset + f.size;
        }
        assert_eq!((next, m.size, m.align), (2152, 2152, 8));
        // SAFETY: reading the derive's type name.
        let n = unsafe { <RobotInfo as ZeroCopySend>::type_name() };
        assert_eq!(ROBOT_INFO.type_name, n);
    }

    #[test]
    fn actuator_state_fields_tile_the_message() {
        let m = &ACTUATOR_STATE;
        let mut next = 0;
        for f in m.fields {
            assert_eq!(
                f.offset, next,
                "{}.{}: hole or overlap before it",
                m.name, f.name
            );
            assert_eq!(
                f.offset % f.size.min(8),
                0,
                "{}.{} misaligned",
                m.name,
                f.name
            );
            next = f.offset + f.size;
        }
        assert_eq!(next, m.size);
        assert_eq!((m.size, m.align), (72, 8));
    }

    #[test]
    fn job_messages_tile_without_holes_and_match_their_derives() {
        for (m, n) in JOB_MESSAGES.iter().zip([
            // SAFETY: reading the derives' type names.
            unsafe { <JobRequest as ZeroCopySend>::type_name() },
            unsafe { <JobReply as ZeroCopySend>::type_name() },
        ]) {
            let mut next = 0;
            for f in m.fields {
                assert_eq!(f.offset, next, "{}.{}: hole or overlap", m.name, f.name);
                assert_eq!(f.offset % f.size.min(8), 0, "{}.{}", m.name, f.name);
                next = f.offset + f.size;
            }
            assert_eq!((next, m.align), (m.size, 8), "{}", m.name);
            assert_eq!(m.type_name, n);
        }
        assert_eq!((JOB_MESSAGES[0].size, JOB_MESSAGES[1].size), (3152, 560));
    }

    #[test]
    fn actuator_state_type_name_matches_the_derive() {
        // SAFETY: type_name is unsafe only for implementors; reading it is fine.
        let n = unsafe { <ActuatorState as ZeroCopySend>::type_name() };
        assert_eq!(ACTUATOR_STATE.type_name, n);
    }

    #[test]
    fn markdown_lists_the_joint_state_service_and_message() {
        let md = markdown();
        assert!(md.contains("| `{prefix}/actuator_state` | `ActuatorState` |"));
        assert!(md.contains("### ActuatorState"));
    }
}
