//! motiongen-ipc: the shared-memory ABI between the motiongen daemon and its clients.
//!
//! What lives here: the `#[repr(C)]` messages ([`TaskSetpoint`], [`JointCommand`],
//! [`DaemonStatus`], [`RobotInfo`], and the start-up input [`ActuatorState`]) with their stable iceoryx2 type names and the ABI version, the numeric
//! codes carried inside them, the service names derived from a per-robot prefix
//! ([`ServiceNames`]), the quality-of-service settings both sides must agree on ([`qos`]) and a
//! machine-readable description of every field ([`layout`]) from which `docs/ABI.md` is checked,
//! and the robot side's numbers ([`drive`]: the at-rest rule, the drive bridge's timeouts).
//!
//! What may not live here: math, clocks, threads, I/O or anything that allocates on a hot path.
//! The daemon and the clients depend on this crate; it depends on nothing of theirs.

pub mod cheader;
pub mod codes;
pub mod drive;
pub mod layout;
pub mod messages;
pub mod names;
pub mod qos;

pub use messages::{
    fnv1a64, ActiveLimits, ActuatorState, DaemonState, DaemonStatus, JobFlags, JobReply,
    JobRequest, JobRequestKind, JobState, JointCommand, JointKind, RobotInfo, RobotKind, RtFlags,
    SetpointFlags, SetpointMode, TaskSetpoint, ABI_VERSION, MAX_JOB_PLANNING_MS, MAX_JOB_SAMPLES,
    MAX_JOB_SEGMENTS, MAX_JOB_WAYPOINTS, MAX_JOINTS, NAME_BYTES, N_ACTUATED_MAX, N_POSE, N_TASK,
};
pub use names::{
    abi_attribute, NameError, ServiceKind, ServiceNames, ABI_ATTRIBUTE_KEY, ACTUATOR_STATE_SUFFIX,
    ROBOT_INFO_SUFFIX,
};
