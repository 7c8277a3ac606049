//! Quality-of-service settings of the services (iceoryx2 publish-subscribe).
//!
//! The daemon creates its three services with exactly these settings; clients only open them and
//! create ports within them. The joint-state service ([`ACTUATOR_STATE`]) is opened or created
//! by whichever side comes first, the robot's publisher or the daemon at start-up, with these
//! settings. All services use iceoryx2's *safe overflow*: a full
//! subscriber buffer drops its oldest sample, so a slow reader never blocks a writer (the
//! daemon's command publisher in particular never waits for a client).

/// Settings of one publish-subscribe service, as documented in `docs/ABI.md`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ServiceQos {
    /// Samples a late-joining subscriber can receive from before it connected.
    pub history_size: usize,
    /// Upper bound of a subscriber's receive buffer (in samples).
    pub subscriber_max_buffer_size: usize,
    /// Buffer the motiongen side's own subscriber asks for.
    pub subscriber_buffer_size: usize,
    /// Samples a subscriber may hold (borrow) at once.
    pub subscriber_max_borrowed_samples: usize,
    /// Publishers the service admits at once.
    pub max_publishers: usize,
    /// Subscribers the service admits at once.
    pub max_subscribers: usize,
    /// Nodes (processes or in-process nodes) that may open the service at once.
    pub max_nodes: usize,
    /// Oldest sample is overwritten when a subscriber buffer is full.
    pub safe_overflow: bool,
}

/// `{prefix}/setpoint`: clients publish, the daemon's loop subscribes; the loop drains its
/// buffer every cycle and keeps the newest valid setpoint.
///
/// One stream is served at a time: the loop locks onto the publisher (iceoryx2 port id from
/// the sample header) of the first setpoint it accepts and ignores every other publisher's
/// setpoints (counted as `rejected_publisher`, logged once) until that stream goes stale
/// (`setpoint_timeout_ms`); then the next publisher to send a valid setpoint takes over.
/// `max_publishers` is 2, not 1, for that hand-over: a crashed client's port stays registered
/// until iceoryx2's dead-node cleanup, and the second slot lets its replacement connect and
/// take over after the stale timeout. A second live client is admitted but ignored; a third
/// is refused at connection. More slots would only admit more ignored clients (and raise
/// the loop's per-cycle drain bound, `subscriber_buffer_size × max_publishers`). The buffer
/// holds 64 samples: a loop that wakes up to 64 ms late still finds every setpoint the client
/// sent meanwhile (the motion layer keeps them all in its stream ring); on the loaded 2-core VMs
/// wake-ups of 26 ms were seen, and 16 lost samples there.
pub const SETPOINT: ServiceQos = ServiceQos {
    history_size: 0,
    subscriber_max_buffer_size: 64,
    subscriber_buffer_size: 64,
    subscriber_max_borrowed_samples: 2,
    max_publishers: 2,
    max_subscribers: 2,
    max_nodes: 16,
    safe_overflow: true,
};

/// `{prefix}/command`: the daemon publishes one sample per executed cycle; the robot controller
/// and recorders subscribe. History 1 gives a late subscriber the newest command at once; a
/// subscriber that reads less often than every 1 ms keeps up to 256 commands.
pub const COMMAND: ServiceQos = ServiceQos {
    history_size: 1,
    subscriber_max_buffer_size: 256,
    subscriber_buffer_size: 256,
    subscriber_max_borrowed_samples: 2,
    max_publishers: 1,
    max_subscribers: 8,
    max_nodes: 16,
    safe_overflow: true,
};

/// `{prefix}/status`: the daemon publishes at its status rate; tools subscribe. History 1 so that
/// `motiongen status` sees the newest record immediately.
pub const STATUS: ServiceQos = ServiceQos {
    history_size: 1,
    subscriber_max_buffer_size: 4,
    subscriber_buffer_size: 4,
    subscriber_max_borrowed_samples: 2,
    max_publishers: 1,
    max_subscribers: 8,
    max_nodes: 16,
    safe_overflow: true,
};

/// `{prefix}/robot_info`: the daemon publishes [`crate::RobotInfo`] once at start and on
/// change; history 1 hands it to every subscriber that connects later (the daemon's telemetry
/// thread refreshes its connections at the status rate, so a late subscriber receives it within
/// one status period).
pub const ROBOT_INFO: ServiceQos = ServiceQos {
    history_size: 1,
    subscriber_max_buffer_size: 2,
    subscriber_buffer_size: 2,
    subscriber_max_borrowed_samples: 2,
    max_publishers: 1,
    max_subscribers: 8,
    max_nodes: 16,
    safe_overflow: true,
};

/// Joint-state service (`[initial] joint_state_service`, conventionally
/// `{prefix}/actuator_state`): the robot controller publishes [`crate::ActuatorState`]
/// periodically; the daemon subscribes once at start-up, before its loop runs, and takes the
/// newest valid sample. History 1 gives the daemon's late subscriber the newest sample on the
/// publisher's next send; one publisher (the robot), a few readers (daemon, tools).
pub const ACTUATOR_STATE: ServiceQos = ServiceQos {
    history_size: 1,
    subscriber_max_buffer_size: 4,
    subscriber_buffer_size: 4,
    subscriber_max_borrowed_samples: 2,
    max_publishers: 1,
    max_subscribers: 8,
    max_nodes: 16,
    safe_overflow: true,
};

/// `{prefix}/job`: clients publish path-job requests, the daemon's job thread (not the loop)
/// subscribes. No history (an old request is never replayed to a restarted daemon); a buffer of
/// 16 requests, two publishers (a client and, e.g., an operator's abort tool).
pub const JOB: ServiceQos = ServiceQos {
    history_size: 0,
    subscriber_max_buffer_size: 16,
    subscriber_buffer_size: 16,
    subscriber_max_borrowed_samples: 2,
    max_publishers: 2,
    max_subscribers: 2,
    max_nodes: 16,
    safe_overflow: true,
};

/// `{prefix}/job_reply`: the daemon's job thread answers every request; clients subscribe
/// before they send (no history: a late subscriber does not see older answers).
pub const JOB_REPLY: ServiceQos = ServiceQos {
    history_size: 0,
    subscriber_max_buffer_size: 16,
    subscriber_buffer_size: 16,
    subscriber_max_borrowed_samples: 2,
    max_publishers: 1,
    max_subscribers: 8,
    max_nodes: 16,
    safe_overflow: true,
};

/// The settings of a service kind.
pub const fn of(kind: crate::ServiceKind) -> ServiceQos {
    match kind {
        crate::ServiceKind::Setpoint => SETPOINT,
        crate::ServiceKind::Command => COMMAND,
        crate::ServiceKind::Status => STATUS,
        crate::ServiceKind::RobotInfo => ROBOT_INFO,
        crate::ServiceKind::Job => JOB,
        crate::ServiceKind::JobReply => JOB_REPLY,
    }
}
