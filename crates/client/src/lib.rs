//! motiongen-client: talk to a running motiongen daemon over iceoryx2 shared memory.
//!
//! [`Client::connect`] opens the daemon's three services under a prefix, after checking that
//! they exist and carry this crate's ABI version and message types; then
//! [`Client::send_setpoint`] streams setpoints, [`Client::latest_command`] /
//! [`Client::drain_commands`] read joint commands and [`Client::latest_status`] the status.
//!
//! Not real-time: connecting allocates and does I/O; `send_setpoint` allocates a few bytes per
//! call inside iceoryx2 0.10. Use it from client processes and tools, never from the daemon's
//! loop. The client's iceoryx2 node installs no signal handlers, so Ctrl-C behaves as usual.

use core::fmt;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::attribute::{AttributeKey, AttributeValue};
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory;
use iceoryx2::service::port_factory::PortFactory as _;

pub use iceoryx2::port::{ReceiveError, SendError};
pub use motiongen_ipc::{
    codes, DaemonState, DaemonStatus, JointCommand, RobotInfo, RobotKind, ServiceKind,
    SetpointFlags, SetpointMode, TaskSetpoint, ABI_VERSION,
};
use motiongen_ipc::{qos, NameError, ServiceNames, ABI_ATTRIBUTE_KEY};

/// Why [`Client::connect`] failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ConnectError {
    /// The prefix is not a valid service prefix.
    Prefix(NameError),
    /// The client's iceoryx2 node could not be created.
    Node,
    /// The service does not exist: no daemon (or client) has it open under this prefix.
    NotRunning(ServiceKind),
    /// The service's ABI version differs from this client's ([`ABI_VERSION`]); `daemon` is the
    /// service's version, `None` if it carries no readable version (not a motiongen service).
    AbiMismatch {
        /// Which service.
        kind: ServiceKind,
        /// The service's version.
        daemon: Option<u32>,
    },
    /// Same ABI version but a different payload type name or size.
    TypeMismatch {
        /// Which service.
        kind: ServiceKind,
        /// Payload size the service declares, bytes.
        found_size: usize,
    },
    /// iceoryx2 refused to open the service.
    Open {
        /// Which service.
        kind: ServiceKind,
        /// iceoryx2's reason.
        error: PublishSubscribeOpenError,
    },
    /// A port (publisher or subscriber) could not be created, e.g. the service's maximum
    /// number of publishers or subscribers is reached.
    Port(ServiceKind),
}

impl fmt::Display for ConnectError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::Prefix(e) => write!(f, "{e}"),
            Self::Node => write!(f, "cannot create an iceoryx2 node"),
            Self::NotRunning(k) => write!(
                f,
                "no motiongen daemon is serving this prefix (service '{}' does not exist)",
                k.suffix()
            ),
            Self::AbiMismatch {
                kind,
                daemon: Some(v),
            } => write!(
                f,
                "ABI mismatch on service '{}': the daemon speaks ABI version {v}, this client \
                 version {ABI_VERSION}; use matching motiongen versions",
                kind.suffix()
            ),
            Self::AbiMismatch { kind, daemon: None } => write!(
                f,
                "service '{}' carries no motiongen ABI version: not a motiongen daemon",
                kind.suffix()
            ),
            Self::TypeMismatch { kind, found_size } => write!(
                f,
                "message type mismatch on service '{}': the daemon's payload is {found_size} bytes \
                 or has another type name than this client's",
                kind.suffix()
            ),
            Self::Open { kind, error } => {
                write!(f, "cannot open service '{}': {error:?}", kind.suffix())
            }
            Self::Port(k) => write!(
                f,
                "cannot create a port on service '{}' (too many clients connected?)",
                k.suffix()
            ),
        }
    }
}

impl std::error::Error for ConnectError {}

type Factory<T> = PortFactory<ipc::Service, T, ()>;

/// A connection to one daemon. Not `Send` (iceoryx2 `ipc::Service` ports are single-threaded).
pub struct Client {
    names: ServiceNames,
    /// `None` for an observer ([`Client::connect_observer`]).
    setpoints: Option<Publisher<ipc::Service, TaskSetpoint, ()>>,
    commands: Subscriber<ipc::Service, JointCommand, ()>,
    status: Subscriber<ipc::Service, DaemonStatus, ()>,
    last_status: Option<DaemonStatus>,
    command_service: Factory<JointCommand>,
    _services: (Factory<TaskSetpoint>, Factory<DaemonStatus>),
    _node: Node<ipc::Service>,
}

/// Check that the service exists and carries our ABI version and payload type.
fn check_service<T: ZeroCopySend>(
    names: &ServiceNames,
    kind: ServiceKind,
) -> Result<ServiceName, ConnectError> {
    let name =
        ServiceName::new(names.get(kind)).map_err(|_| ConnectError::Prefix(NameError::TooLong))?;
    let details = <ipc::Service as iceoryx2::service::Service>::details(
        &name,
        Config::global_config(),
        MessagingPattern::PublishSubscribe,
    )
    .ok()
    .flatten()
    .ok_or(ConnectError::NotRunning(kind))?;
    let key = AttributeKey::try_from(ABI_ATTRIBUTE_KEY).map_err(|_| ConnectError::Node)?;
    let version = details
        .static_details
        .attributes()
        .key_value(&key, 0)
        .and_then(|v: &AttributeValue| v.to_string().parse::<u32>().ok());
    if version != Some(ABI_VERSION) {
        return Err(ConnectError::AbiMismatch {
            kind,
            daemon: version,
        });
    }
    let payload = details
        .static_details
        .publish_subscribe()
        .message_type_details()
        .payload;
    // SAFETY: type_name is unsafe only for implementors; reading it is fine.
    let ours = unsafe { <T as ZeroCopySend>::type_name() };
    if *payload.type_name() != ours || payload.size() != core::mem::size_of::<T>() {
        return Err(ConnectError::TypeMismatch {
            kind,
            found_size: payload.size(),
        });
    }
    Ok(name)
}

/// A client node named `name` without signal handlers, after cleaning up dead nodes: a crashed
/// client's ports hold the services' publisher slots until its dead node is cleaned up (the
/// daemon also does it every second).
fn client_node(name: &str) -> Result<Node<ipc::Service>, ConnectError> {
    let node = NodeName::new(name)
        .ok()
        .and_then(|n| {
            NodeBuilder::new()
                .name(&n)
                .signal_handling_mode(SignalHandlingMode::Disabled)
                .create::<ipc::Service>()
                .ok()
        })
        .ok_or(ConnectError::Node)?;
    let _ = node.try_cleanup_dead_nodes();
    Ok(node)
}

fn open<T: ZeroCopySend + core::fmt::Debug>(
    node: &Node<ipc::Service>,
    names: &ServiceNames,
    kind: ServiceKind,
) -> Result<Factory<T>, ConnectError> {
    let name = check_service::<T>(names, kind)?;
    node.service_builder(&name)
        .publish_subscribe::<T>()
        .open_with_attributes(&motiongen_ipc::abi_attribute())
        .map_err(|error| match error {
            PublishSubscribeOpenError::DoesNotExist => ConnectError::NotRunning(kind),
            PublishSubscribeOpenError::IncompatibleTypes => ConnectError::TypeMismatch {
                kind,
                found_size: 0,
            },
            PublishSubscribeOpenError::IncompatibleAttributes => {
                ConnectError::AbiMismatch { kind, daemon: None }
            }
            error => ConnectError::Open { kind, error },
        })
}

impl Client {
    /// Connect to the daemon serving `prefix` (e.g. `"motiongen/hexapod"`) as a setpoint
    /// source: this takes one of the setpoint service's publisher slots.
    pub fn connect(prefix: &str) -> Result<Self, ConnectError> {
        Self::connect_with(prefix, true)
    }

    /// Connect as an observer: commands and status only, no setpoint publisher (so monitors
    /// such as `motiongen status --watch` do not use up the publisher slots).
    /// [`Self::send_setpoint`] then fails with `ConnectionBrokenSinceSenderNoLongerExists`.
    pub fn connect_observer(prefix: &str) -> Result<Self, ConnectError> {
        Self::connect_with(prefix, false)
    }

    fn connect_with(prefix: &str, publish: bool) -> Result<Self, ConnectError> {
        let names = ServiceNames::new(prefix).map_err(ConnectError::Prefix)?;
        let node = client_node("motiongen-client")?;
        let command_service: Factory<JointCommand> = open(&node, &names, ServiceKind::Command)?;
        let setpoint_service: Factory<TaskSetpoint> = open(&node, &names, ServiceKind::Setpoint)?;
        let status_service: Factory<DaemonStatus> = open(&node, &names, ServiceKind::Status)?;
        let setpoints = if publish {
            Some(
                setpoint_service
                    .publisher_builder()
                    .create()
                    .map_err(|_| ConnectError::Port(ServiceKind::Setpoint))?,
            )
        } else {
            None
        };
        let commands = command_service
            .subscriber_builder()
            .buffer_size(qos::COMMAND.subscriber_buffer_size)
            .create()
            .map_err(|_| ConnectError::Port(ServiceKind::Command))?;
        let status = status_service
            .subscriber_builder()
            .buffer_size(qos::STATUS.subscriber_buffer_size)
            .create()
            .map_err(|_| ConnectError::Port(ServiceKind::Status))?;
        Ok(Self {
            names,
            setpoints,
            commands,
            status,
            last_status: None,
            command_service,
            _services: (setpoint_service, status_service),
            _node: node,
        })
    }

    /// The service names in use.
    pub fn names(&self) -> &ServiceNames {
        &self.names
    }

    /// Whether a daemon currently publishes commands (the command service has a publisher).
    pub fn daemon_present(&self) -> bool {
        self.command_service.dynamic_config().number_of_publishers() > 0
    }

    /// Send one setpoint as given (the caller sets `sequence`, strictly increasing; see
    /// [`TaskSetpoint::new`] for one with the right ABI version).
    pub fn send_setpoint(&self, sp: &TaskSetpoint) -> Result<(), SendError> {
        match &self.setpoints {
            Some(p) => p.send_copy(*sp).map(|_| ()),
            None => Err(SendError::ConnectionBrokenSinceSenderNoLongerExists),
        }
    }

    /// Hand every received command, oldest first, to `f`; returns how many. Stops at the first
    /// receive error and returns it.
    pub fn drain_commands(&self, mut f: impl FnMut(&JointCommand)) -> Result<usize, ReceiveError> {
        let mut n = 0;
        while let Some(sample) = self.commands.receive()? {
            f(sample.payload());
            n += 1;
        }
        Ok(n)
    }

    /// The newest command received since the last call, `None` if none arrived (older ones are
    /// discarded; a receive error ends the drain early; use [`Self::drain_commands`] to see
    /// every command and every error).
    pub fn latest_command(&self) -> Option<JointCommand> {
        let mut newest = None;
        let _ = self.drain_commands(|c| newest = Some(*c));
        newest
    }

    /// The daemon's robot description (`{prefix}/robot_info`): joint order, kinds, every limit
    /// the daemon holds its commands to, task limits, robot-file hash, daemon version. Waits up
    /// to `wait` for the sample (a late subscriber receives it within one status period).
    pub fn robot_info(&self, wait: std::time::Duration) -> Result<RobotInfo, ConnectError> {
        let service: Factory<RobotInfo> = open(&self._node, &self.names, ServiceKind::RobotInfo)?;
        let sub = service
            .subscriber_builder()
            .buffer_size(qos::ROBOT_INFO.subscriber_buffer_size)
            .create()
            .map_err(|_| ConnectError::Port(ServiceKind::RobotInfo))?;
        let t0 = std::time::Instant::now();
        loop {
            let mut newest = None;
            while let Ok(Some(s)) = sub.receive() {
                newest = Some(*s.payload());
            }
            if let Some(info) = newest {
                return Ok(info);
            }
            if t0.elapsed() >= wait {
                return Err(ConnectError::NotRunning(ServiceKind::RobotInfo));
            }
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
    }

    /// The newest status record received so far (kept across calls), `None` before the first.
    pub fn latest_status(&mut self) -> Option<DaemonStatus> {
        while let Ok(Some(sample)) = self.status.receive() {
            self.last_status = Some(*sample.payload());
        }
        self.last_status
    }
}

pub use motiongen_ipc::{
    JobFlags, JobReply, JobRequest, JobRequestKind, JobState, MAX_JOB_SEGMENTS, MAX_JOB_WAYPOINTS,
};

/// Why a [`JobClient`] request got no answer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JobError {
    /// The request could not be sent.
    Send(SendError),
    /// No answer within the timeout (a submit is answered once its plan is made: seconds).
    Timeout,
}

impl fmt::Display for JobError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Send(e) => write!(f, "job request not sent: {e:?}"),
            Self::Timeout => write!(f, "no answer to the job request within the timeout"),
        }
    }
}

impl std::error::Error for JobError {}

/// A path job as a client describes it (SI units; see `docs/ABI.md`, "Path jobs").
#[derive(Clone, Debug, PartialEq)]
pub struct JobSpec {
    /// Waypoints (r_x, r_y, r_z m, φx, φy rad), 2..=[`MAX_JOB_WAYPOINTS`].
    pub waypoints: Vec<[f64; 5]>,
    /// Path velocity limit of the position axes, m/s.
    pub v_max_m_s: f64,
    /// Path velocity limit of the angle axes, rad/s.
    pub v_max_rad_s: f64,
    /// Acceleration time, s.
    pub t_acc_s: f64,
    /// Jerk time, s.
    pub t_jerk_s: f64,
    /// Fixed φz at the first waypoint, rad (`None`: the planner chooses).
    pub start_phi_z: Option<f64>,
    /// φz per waypoint for the segment timing only (`None`: timing from r, φx, φy).
    pub phi_z_hints: Option<Vec<f64>>,
}

impl JobSpec {
    /// The submit request of this job (waypoints beyond the capacity are cut; the daemon
    /// refuses a count outside 2..=64 by `n_waypoints`).
    pub fn request(&self, request_id: u64, job_id: u64) -> JobRequest {
        let mut r = JobRequest::new(JobRequestKind::Submit, request_id, job_id);
        r.n_waypoints = self.waypoints.len() as u32;
        for (k, w) in self.waypoints.iter().take(MAX_JOB_WAYPOINTS).enumerate() {
            r.waypoints[5 * k..5 * k + 5].copy_from_slice(w);
        }
        r.v_max_m_s = self.v_max_m_s;
        r.v_max_rad_s = self.v_max_rad_s;
        r.t_acc_s = self.t_acc_s;
        r.t_jerk_s = self.t_jerk_s;
        if let Some(p) = self.start_phi_z {
            r.flags |= JobFlags::FIXED_START_PHI_Z;
            r.start_phi_z = p;
        }
        if let Some(h) = &self.phi_z_hints {
            r.flags |= JobFlags::PHI_Z_HINTS;
            for (k, v) in h.iter().take(MAX_JOB_WAYPOINTS).enumerate() {
                r.phi_z_hints[k] = *v;
            }
        }
        r
    }
}

/// Path jobs of one daemon: requests on `{prefix}/job`, answers from `{prefix}/job_reply`.
/// Not real-time (allocates, sleeps while waiting for an answer). Not `Send`.
pub struct JobClient {
    requests: Publisher<ipc::Service, JobRequest, ()>,
    replies: Subscriber<ipc::Service, JobReply, ()>,
    next_request: u64,
    _services: (Factory<JobRequest>, Factory<JobReply>),
    _node: Node<ipc::Service>,
}

impl JobClient {
    /// Open the job services of the daemon serving `prefix` (ABI and types checked as by
    /// [`Client::connect`]).
    pub fn connect(prefix: &str) -> Result<Self, ConnectError> {
        let names = ServiceNames::new(prefix).map_err(ConnectError::Prefix)?;
        let node = client_node("motiongen-job-client")?;
        let req: Factory<JobRequest> = open(&node, &names, ServiceKind::Job)?;
        let rep: Factory<JobReply> = open(&node, &names, ServiceKind::JobReply)?;
        let replies = rep
            .subscriber_builder()
            .buffer_size(qos::JOB_REPLY.subscriber_buffer_size)
            .create()
            .map_err(|_| ConnectError::Port(ServiceKind::JobReply))?;
        let requests = req
            .publisher_builder()
            .create()
            .map_err(|_| ConnectError::Port(ServiceKind::Job))?;
        Ok(Self {
            requests,
            replies,
            next_request: 1,
            _services: (req, rep),
            _node: node,
        })
    }

    /// Send `req` (its `request_id` replaced by this client's next number) and wait up to
    /// `timeout` for its answer. Answers to other requests are skipped.
    ///
    /// Ordering (docs/ABI.md "Replies and the status record"): the daemon sends a reply only
    /// after a status record showing its effect, so [`Client::latest_status`] called after this
    /// returns shows the job in the state the reply leads to, or a later one.
    pub fn request(
        &mut self,
        mut req: JobRequest,
        timeout: std::time::Duration,
    ) -> Result<JobReply, JobError> {
        req.request_id = self.next_request;
        self.next_request += 1;
        while let Ok(Some(_)) = self.replies.receive() {}
        self.requests.send_copy(req).map_err(JobError::Send)?;
        let t0 = std::time::Instant::now();
        loop {
            while let Ok(Some(s)) = self.replies.receive() {
                let r = *s.payload();
                if r.request_id == req.request_id && r.job_id == req.job_id {
                    return Ok(r);
                }
            }
            if t0.elapsed() >= timeout {
                return Err(JobError::Timeout);
            }
            std::thread::sleep(std::time::Duration::from_millis(2));
        }
    }

    /// Send `req` (its `request_id` replaced by this client's next number) without waiting
    /// for the answer; returns the request id (a load generator, or a client that reads the
    /// answers itself).
    pub fn send(&mut self, mut req: JobRequest) -> Result<u64, JobError> {
        req.request_id = self.next_request;
        self.next_request += 1;
        self.requests.send_copy(req).map_err(JobError::Send)?;
        while let Ok(Some(_)) = self.replies.receive() {}
        Ok(req.request_id)
    }

    /// Submit `job` as `job_id` and wait for the plan (accepted: `result` 0 with the plan's
    /// figures; refused: a `codes::JOB_*` reason).
    pub fn submit(
        &mut self,
        job_id: u64,
        job: &JobSpec,
        timeout: std::time::Duration,
    ) -> Result<JobReply, JobError> {
        self.request(job.request(0, job_id), timeout)
    }

    /// A request of `kind` without payload (start, pause, resume, abort).
    pub fn simple(
        &mut self,
        kind: JobRequestKind,
        job_id: u64,
        timeout: std::time::Duration,
    ) -> Result<JobReply, JobError> {
        self.request(JobRequest::new(kind, 0, job_id), timeout)
    }

    /// Feed override 0..=1.
    pub fn feed(
        &mut self,
        job_id: u64,
        feed: f64,
        timeout: std::time::Duration,
    ) -> Result<JobReply, JobError> {
        let mut r = JobRequest::new(JobRequestKind::Feed, 0, job_id);
        r.feed = feed;
        self.request(r, timeout)
    }
}

/// What the owner of a job learns from one status record ([`JobWatch::update`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JobProgress {
    /// The daemon has the job, in this (active or ready) state.
    Active(JobState),
    /// The job ended: `done`, `aborted` or `failed`, with the record's `job_result`.
    Ended {
        /// The end state.
        state: JobState,
        /// `codes::JOB_*` (0 for done).
        result: u32,
    },
    /// The daemon restarted while the job was active: the job existed only in the old
    /// instance's memory, so it is over — failed with
    /// [`motiongen_ipc::codes::JOB_DAEMON_RESTARTED`]. A restarted daemon never resumes it.
    DaemonRestarted,
    /// The record shows another job (this one was replaced after it ended, or never seen).
    Other,
}

/// The owner's view of one job across status records, restarts of the daemon included
/// (docs/ABI.md "Restarts"). A restarted daemon's status record starts again at `sequence` 1
/// and `cycles` 0 and shows `job_id` 0: any of these after the job was seen means the daemon
/// that had the job is gone. Feed it every status record you read (or the newest one, as
/// [`Client::latest_status`] gives it); once [`JobProgress::DaemonRestarted`], it stays so.
#[derive(Clone, Copy, Debug)]
pub struct JobWatch {
    job_id: u64,
    last_sequence: u64,
    last_cycles: u64,
    seen: bool,
    restarted: bool,
}

impl JobWatch {
    /// Watch `job_id` (after its submit or start reply).
    pub const fn new(job_id: u64) -> Self {
        Self {
            job_id,
            last_sequence: 0,
            last_cycles: 0,
            seen: false,
            restarted: false,
        }
    }

    /// The job's progress by status record `s`.
    pub fn update(&mut self, s: &DaemonStatus) -> JobProgress {
        if self.restarted {
            return JobProgress::DaemonRestarted;
        }
        let went_back = self.last_sequence != 0
            && (s.sequence < self.last_sequence || s.cycles < self.last_cycles);
        let forgotten = self.seen && s.job_id == 0;
        self.last_sequence = s.sequence;
        self.last_cycles = s.cycles;
        if went_back || forgotten {
            self.restarted = true;
            return JobProgress::DaemonRestarted;
        }
        if s.job_id != self.job_id {
            return JobProgress::Other;
        }
        self.seen = true;
        match JobState::from_u32(s.job_state) {
            Some(st @ (JobState::Done | JobState::Aborted | JobState::Failed)) => {
                JobProgress::Ended {
                    state: st,
                    result: s.job_result,
                }
            }
            Some(st) => JobProgress::Active(st),
            None => JobProgress::Other,
        }
    }
}

#[cfg(test)]
mod job_watch_tests {
    use super::*;

    fn rec(sequence: u64, cycles: u64, job_id: u64, state: JobState) -> DaemonStatus {
        DaemonStatus {
            sequence,
            cycles,
            job_id,
            job_state: state as u32,
            ..Default::default()
        }
    }

    #[test]
    fn a_restart_ends_the_job_by_name_and_stays_ended() {
        let mut w = JobWatch::new(7);
        assert_eq!(
            w.update(&rec(10, 1000, 7, JobState::Running)),
            JobProgress::Active(JobState::Running)
        );
        // The restarted daemon's first records: sequence and cycles start again, no job.
        assert_eq!(
            w.update(&rec(1, 5, 0, JobState::None)),
            JobProgress::DaemonRestarted
        );
        // Later records of the new daemon (even a sequence above the old one) do not revive it.
        assert_eq!(
            w.update(&rec(50, 9000, 7, JobState::Running)),
            JobProgress::DaemonRestarted
        );
    }

    #[test]
    fn a_restart_seen_late_is_still_seen() {
        // The owner read nothing while the new daemon published 100 records: the newest shows
        // a higher sequence but job_id 0.
        let mut w = JobWatch::new(3);
        w.update(&rec(20, 2000, 3, JobState::Approaching));
        assert_eq!(
            w.update(&rec(120, 12_000, 0, JobState::None)),
            JobProgress::DaemonRestarted
        );
        // Cycles going back alone is a restart too.
        let mut w = JobWatch::new(3);
        w.update(&rec(20, 2000, 3, JobState::Running));
        assert_eq!(
            w.update(&rec(21, 100, 3, JobState::Running)),
            JobProgress::DaemonRestarted
        );
    }

    #[test]
    fn done_and_other_jobs() {
        let mut w = JobWatch::new(3);
        assert_eq!(
            w.update(&rec(5, 500, 2, JobState::Done)),
            JobProgress::Other
        );
        assert_eq!(
            w.update(&rec(6, 600, 3, JobState::Failed)),
            JobProgress::Ended {
                state: JobState::Failed,
                result: 0
            }
        );
        let mut w = JobWatch::new(4);
        assert_eq!(
            w.update(&rec(6, 600, 4, JobState::Done)),
            JobProgress::Ended {
                state: JobState::Done,
                result: 0
            }
        );
    }
}
