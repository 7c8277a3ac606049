//! The C header of the ABI (`crates/ipc/include/motiongen_abi.h`), rendered from the same tables
//! as `docs/ABI.md` ([`crate::layout`], [`crate::codes`]) — for integrators whose robot
//! controller is C or C++. Every struct carries `_Static_assert`s on its size and every field's
//! offset, so a compiler refuses a header that does not match the Rust layout; `tests/abi.rs`
//! checks the committed file equals [`render`] and compiles it (`MOTIONGEN_BLESS=1` rewrites).
//!
//! Text generation only: nothing here runs in the daemon.

use crate::layout::{Message, ACTUATOR_STATE, JOB_MESSAGES, MESSAGES, ROBOT_INFO};

/// `double[5]` → (`double`, `[5]`); `char[36][16]` → (`char`, `[36][16]`).
fn split_type(c: &str) -> (&str, &str) {
    match c.find('[') {
        Some(i) => (&c[..i], &c[i..]),
        None => (c, ""),
    }
}

fn render_struct(out: &mut String, m: &Message) {
    out.push_str(&format!(
        "/** iceoryx2 type name \"{}\", {} bytes, alignment {}. */\ntypedef struct motiongen_{} {{\n",
        m.type_name, m.size, m.align, m.name
    ));
    for f in m.fields {
        let (t, dims) = split_type(f.c_type);
        out.push_str(&format!(
            "    {t} {}{dims}; /**< {} [{}] */\n",
            f.name, f.doc, f.unit
        ));
    }
    out.push_str(&format!("}} motiongen_{};\n", m.name));
    out.push_str(&format!(
        "MOTIONGEN_STATIC_ASSERT(sizeof(motiongen_{0}) == {1}, \"motiongen_{0} size\");\n",
        m.name, m.size
    ));
    out.push_str(&format!(
        "MOTIONGEN_STATIC_ASSERT(MOTIONGEN_ALIGNOF(motiongen_{0}) == {1}, \"motiongen_{0} alignment\");\n",
        m.name, m.align
    ));
    for f in m.fields {
        out.push_str(&format!(
            "MOTIONGEN_STATIC_ASSERT(offsetof(motiongen_{0}, {1}) == {2}, \"motiongen_{0}.{1} offset\");\n",
            m.name, f.name, f.offset
        ));
    }
    out.push_str(&format!(
        "#define MOTIONGEN_TYPE_NAME_{} \"{}\"\n\n",
        m.name.to_ascii_uppercase(),
        m.type_name
    ));
}

/// The whole header.
pub fn render() -> String {
    use crate::messages::*;
    let mut out = String::new();
    out.push_str(
        "/* motiongen shared-memory ABI — GENERATED from crates/ipc (motiongen_ipc::cheader::render);\n \
         * do not edit: `MOTIONGEN_BLESS=1 cargo test -p motiongen-ipc --test abi` rewrites it.\n \
         * Transport, services and rules: docs/ABI.md. SI units; little-endian; no padding. */\n\
         #ifndef MOTIONGEN_ABI_H\n#define MOTIONGEN_ABI_H\n\n\
         #include <stddef.h>\n#include <stdint.h>\n\n\
         #if defined(__cplusplus)\n\
         #define MOTIONGEN_STATIC_ASSERT(c, m) static_assert(c, m)\n\
         #define MOTIONGEN_ALIGNOF(t) alignof(t)\n\
         extern \"C\" {\n\
         #else\n\
         #define MOTIONGEN_STATIC_ASSERT(c, m) _Static_assert(c, m)\n\
         #define MOTIONGEN_ALIGNOF(t) _Alignof(t)\n\
         #endif\n\n",
    );
    out.push_str(&format!(
        "#define MOTIONGEN_ABI_VERSION {ABI_VERSION}u\n\
         #define MOTIONGEN_ABI_ATTRIBUTE_KEY \"{}\"\n\
         #define MOTIONGEN_MAX_JOINTS {MAX_JOINTS}\n\
         #define MOTIONGEN_N_ACTUATED_MAX {N_ACTUATED_MAX}\n\
         #define MOTIONGEN_N_TASK {N_TASK}\n\
         #define MOTIONGEN_N_POSE {N_POSE}\n\
         #define MOTIONGEN_NAME_BYTES {NAME_BYTES}\n\
         #define MOTIONGEN_MAX_JOB_WAYPOINTS {MAX_JOB_WAYPOINTS}\n\
         #define MOTIONGEN_MAX_JOB_SEGMENTS {MAX_JOB_SEGMENTS}\n\
         #define MOTIONGEN_MAX_JOB_SAMPLES {MAX_JOB_SAMPLES}\n\
         #define MOTIONGEN_MAX_JOB_PLANNING_MS {MAX_JOB_PLANNING_MS}\n\n",
        crate::ABI_ATTRIBUTE_KEY
    ));
    out.push_str("/* Service suffixes: \"{prefix}/<suffix>\". */\n");
    for k in [
        crate::ServiceKind::Setpoint,
        crate::ServiceKind::Command,
        crate::ServiceKind::Status,
        crate::ServiceKind::RobotInfo,
        crate::ServiceKind::Job,
        crate::ServiceKind::JobReply,
    ] {
        out.push_str(&format!(
            "#define MOTIONGEN_SERVICE_{} \"{}\"\n",
            k.suffix().to_ascii_uppercase(),
            k.suffix()
        ));
    }
    out.push('\n');
    let enums: [(&str, &[(&str, u32)]); 9] = [
        (
            "MODE",
            &[
                ("TRACK", SetpointMode::Track as u32),
                ("TARGET", SetpointMode::Target as u32),
                ("HOLD", SetpointMode::Hold as u32),
                ("STOP", SetpointMode::Stop as u32),
            ],
        ),
        ("FLAG", &[("END_OF_STREAM", SetpointFlags::END_OF_STREAM)]),
        (
            "STATE",
            &[
                ("STARTING", DaemonState::Starting as u32),
                ("IDLE", DaemonState::Idle as u32),
                ("TRACKING", DaemonState::Tracking as u32),
                ("STALE", DaemonState::Stale as u32),
                ("SHUTTING_DOWN", DaemonState::ShuttingDown as u32),
                ("STOPPED", DaemonState::Stopped as u32),
                ("JOB", DaemonState::Job as u32),
                ("WAITING_FOR_ROBOT", DaemonState::WaitingForRobot as u32),
            ],
        ),
        (
            "JOB_REQUEST",
            &[
                ("SUBMIT", JobRequestKind::Submit as u32),
                ("START", JobRequestKind::Start as u32),
                ("FEED", JobRequestKind::Feed as u32),
                ("PAUSE", JobRequestKind::Pause as u32),
                ("RESUME", JobRequestKind::Resume as u32),
                ("ABORT", JobRequestKind::Abort as u32),
            ],
        ),
        (
            "JOB_STATE",
            &[
                ("NONE", JobState::None as u32),
                ("PLANNING", JobState::Planning as u32),
                ("READY", JobState::Ready as u32),
                ("APPROACHING", JobState::Approaching as u32),
                ("RUNNING", JobState::Running as u32),
                ("PAUSING", JobState::Pausing as u32),
                ("PAUSED", JobState::Paused as u32),
                ("DONE", JobState::Done as u32),
                ("ABORTED", JobState::Aborted as u32),
                ("FAILED", JobState::Failed as u32),
            ],
        ),
        (
            "JOB_FLAG",
            &[
                ("FIXED_START_PHI_Z", JobFlags::FIXED_START_PHI_Z),
                ("PHI_Z_HINTS", JobFlags::PHI_Z_HINTS),
            ],
        ),
        (
            "ROBOT",
            &[
                ("HEXAPOD_6UPS", RobotKind::Hexapod6Ups as u32),
                ("SERIAL_6R", RobotKind::Serial6R as u32),
            ],
        ),
        (
            "JOINT",
            &[
                ("REVOLUTE", JointKind::REVOLUTE),
                ("PRISMATIC", JointKind::PRISMATIC),
                ("BALL", JointKind::BALL),
            ],
        ),
        (
            "LIMIT",
            &[
                ("POSITION", ActiveLimits::POSITION),
                ("VELOCITY", ActiveLimits::VELOCITY),
                ("ACCELERATION", ActiveLimits::ACCELERATION),
                ("LIMIT_POTENTIAL", ActiveLimits::LIMIT_POTENTIAL),
                ("TASK_CLIPPED", ActiveLimits::TASK_CLIPPED),
            ],
        ),
    ];
    for (group, values) in enums {
        for (name, v) in values {
            out.push_str(&format!("#define MOTIONGEN_{group}_{name} {v}u\n"));
        }
        out.push('\n');
    }
    out.push_str("/* Status codes (JointCommand.status, DaemonStatus.controller_status). */\n");
    for c in crate::codes::CODES {
        out.push_str(&format!(
            "#define MOTIONGEN_STATUS_{} {}u /**< {} */\n",
            c.name, c.code, c.meaning
        ));
    }
    out.push('\n');
    out.push_str("/* Job result codes (JobReply.result, DaemonStatus.job_result). */\n");
    for c in crate::codes::JOB_CODES {
        out.push_str(&format!(
            "#define MOTIONGEN_{} {}u /**< {} */\n",
            c.name, c.code, c.meaning
        ));
    }
    out.push('\n');
    for m in MESSAGES
        .iter()
        .chain([&ROBOT_INFO])
        .chain(JOB_MESSAGES.iter())
        .chain([&ACTUATOR_STATE])
    {
        render_struct(&mut out, m);
    }
    out.push_str("#if defined(__cplusplus)\n}\n#endif\n\n#endif /* MOTIONGEN_ABI_H */\n");
    out
}
