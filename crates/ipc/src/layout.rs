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

use crate::messages::{ActuatorState, DaemonStatus, JointCommand, TaskSetpoint};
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
        abi_version: u32 => "uint32_t", "-", "must equal ABI_VERSION (3)";
        mode: u32 => "uint32_t", "enum", "1 track, 2 target, 3 hold, 4 stop";
        sequence: u64 => "uint64_t", "count", "strictly increasing per stream, never 0";
        timestamp_ns: u64 => "uint64_t", "ns", "client send time, CLOCK_MONOTONIC (informational)";
        y: [f64; 5] => "double[5]", "m, m, m, rad, rad", "task pose (r_x, r_y, r_z, phi_x, phi_y), Cardan XYZ";
        yd: [f64; 5] => "double[5]", "m/s, rad/s", "task velocity (time derivative of y)";
        ydd: [f64; 5] => "double[5]", "m/s^2, rad/s^2", "task acceleration";
    }),
    message!(JointCommand, "motiongen.JointCommand", {
        abi_version: u32 => "uint32_t", "-", "equals ABI_VERSION (3)";
        status: u32 => "uint32_t", "code", "controller status/fault code of this step, 0 = ok";
        sequence: u64 => "uint64_t", "count", "+1 per command produced; a gap = a dropped command";
        cycle: u64 => "uint64_t", "count", "period index the command was computed in";
        setpoint_sequence: u64 => "uint64_t", "count", "sequence of the newest accepted setpoint, 0 = none";
        timestamp_ns: u64 => "uint64_t", "ns", "release time of the period, CLOCK_MONOTONIC";
        daemon_state: u32 => "uint32_t", "enum", "DaemonState: 1 starting, 2 idle, 3 tracking, 4 stale, 5 shutting-down, 6 stopped";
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
    }),
    message!(DaemonStatus, "motiongen.DaemonStatus", {
        abi_version: u32 => "uint32_t", "-", "equals ABI_VERSION (3)";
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
    }),
];

/// The joint-state message (robot → daemon, read once at start-up).
pub const ACTUATOR_STATE: Message = message!(ActuatorState, "motiongen.ActuatorState", {
    abi_version: u32 => "uint32_t", "-", "must equal ABI_VERSION (3)";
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
    ]
    .map(|(kind, payload, flow)| (kind.suffix(), payload, flow, qos::of(kind)))
    .into_iter()
    .chain([(
        crate::ACTUATOR_STATE_SUFFIX,
        ACTUATOR_STATE.name,
        "robot → daemon (start-up only; name from `[initial] joint_state_service`)",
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
    for m in MESSAGES.iter().chain([&ACTUATOR_STATE]) {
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
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use iceoryx2::prelude::ZeroCopySend;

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
