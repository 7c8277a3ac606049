//! Start-up, supervision and shutdown of the daemon's threads.
//!
//! [`Daemon::start`] does everything that may allocate or fail: it validates names, locks
//! memory, cleans up iceoryx2 resources of dead nodes (a daemon killed with SIGKILL leaves
//! them), creates the three services, spawns the publisher, telemetry and loop threads (each
//! creates its own node and port) and returns once the loop has executed its first period.
//! [`Daemon::start_prepared`] builds the controller in between — after the status service is up,
//! before the loop exists — so that a daemon waiting for the robot's measured state says so in
//! its status record (`waiting-for-robot`) and publishes no command meanwhile.
//! [`Daemon::shutdown`] requests the controlled stop and joins everything, releasing all iceoryx2
//! resources. [`run`] adds what the binary needs: signals, sd_notify READY/WATCHDOG/STOPPING,
//! and the supervision of every thread ([`crate::supervise`]): the watchdog is fed only while
//! all four heartbeats advance, and a thread that ends on its own stops the daemon with a
//! non-zero exit naming it.

use crate::clock::Monotonic;
use crate::config::DaemonConfig;
use crate::controller::{CycleController, JobAction, JobAnswer};
use crate::counters::Counters;
use crate::error::StartError;
use crate::events::EventQueue;
use crate::jobs::{JobDesk, JobPlanner};
use crate::notify::{watchdog_interval, Notifier};
use crate::rt::{self, RtRefusal};
use crate::rt_loop::Stamped;
use crate::services::{create_node, open_or_create, Factory};
use crate::signals::TerminationSignals;
use crate::supervise::{Heartbeats, ThreadKind};
use crate::{publisher, rt_loop, telemetry};
use core::sync::atomic::{
    AtomicBool,
    Ordering::{Acquire, Relaxed, Release},
};
use crossbeam::queue::ArrayQueue;
use iceoryx2::prelude::*;
use motiongen_ipc::{
    DaemonState, DaemonStatus, JobReply, JobRequest, JointCommand, RobotInfo, RtFlags, ServiceKind,
    ServiceNames, TaskSetpoint,
};
use std::sync::mpsc;
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Stack prefaulted by the loop thread before its first period.
const LOOP_STACK_PREFAULT: usize = 256 * 1024;
/// How long [`Daemon::start`] waits for the first period.
const START_TIMEOUT: Duration = Duration::from_secs(10);
/// Capacity of the job hand-off queues (the job thread has one action in flight at a time).
const JOB_QUEUE: usize = 4;

/// State shared by the daemon's threads. Preallocated at start-up; see [`Counters`] for who
/// writes what.
pub struct Shared {
    /// Counters and histograms.
    pub counters: Counters,
    /// Loop → telemetry log events.
    pub events: EventQueue,
    /// Loop → publisher commands.
    pub commands: ArrayQueue<Stamped>,
    /// Set by the supervisor: controlled stop, then exit.
    pub stop: AtomicBool,
    /// Set by the supervisor after the loop and publisher ended: publish the final status.
    pub telemetry_stop: AtomicBool,
    /// Job thread → loop: path-job actions (token, action); the loop takes one per period.
    pub jobs_in: ArrayQueue<(u64, JobAction)>,
    /// Loop → job thread: the answers (token, answer).
    pub jobs_out: ArrayQueue<(u64, JobAnswer)>,
    /// Job thread → telemetry: "publish a status record taken after my reply's cause".
    pub status_barrier: crate::telemetry::StatusBarrier,
}

impl Shared {
    /// Fresh counters, empty queues of the loop config's capacities, no stop requested.
    pub fn new(cfg: &crate::config::LoopConfig) -> Self {
        Self {
            counters: Counters::default(),
            events: EventQueue::new(cfg.log_queue_capacity),
            commands: ArrayQueue::new(cfg.command_queue_capacity),
            stop: AtomicBool::new(false),
            telemetry_stop: AtomicBool::new(false),
            jobs_in: ArrayQueue::new(JOB_QUEUE),
            jobs_out: ArrayQueue::new(JOB_QUEUE),
            status_barrier: Default::default(),
        }
    }
}

/// Sets `loop_done` and wakes the publisher when the loop thread leaves, even by panic.
struct LoopExit<'a> {
    shared: &'a Shared,
    publisher: std::thread::Thread,
}

impl Drop for LoopExit<'_> {
    fn drop(&mut self) {
        self.shared.counters.loop_done.store(true, Release);
        self.publisher.unpark();
    }
}

/// A running daemon. Not `Send`: it keeps the services open from the creating thread.
pub struct Daemon<C> {
    shared: Arc<Shared>,
    names: ServiceNames,
    loop_thread: Option<JoinHandle<C>>,
    publisher_thread: Option<JoinHandle<()>>,
    telemetry_thread: Option<JoinHandle<DaemonStatus>>,
    job_thread: Option<JoinHandle<()>>,
    /// iceoryx2 nodes of dead processes removed at start (a previous daemon that died leaves
    /// its nodes; so do crashed clients).
    dead_nodes_cleaned: u64,
    // Dropped last: the services stay alive until every thread's ports are gone.
    _services: Services,
    _node: Node<ipc::Service>,
}

/// The daemon's services, held by the supervisor for the daemon's lifetime.
type Services = (
    Factory<TaskSetpoint>,
    Factory<JointCommand>,
    Factory<DaemonStatus>,
    Factory<JobRequest>,
    Factory<JobReply>,
);

type Ready<T> = mpsc::SyncSender<Result<T, StartError>>;

fn log_refusal(r: RtRefusal) {
    tracing::warn!("{r}");
}

impl<C: CycleController + Send + 'static> Daemon<C> {
    /// Start the daemon with `cfg`, driving `controller` on the loop thread; path jobs are
    /// answered [`motiongen_ipc::codes::JOB_NOT_SUPPORTED`].
    pub fn start(cfg: &DaemonConfig, controller: C) -> Result<Self, StartError> {
        Self::start_with_planner(cfg, controller, None)
    }

    /// As [`Self::start`], with a job thread that plans submitted path jobs with `planner`.
    pub fn start_with_planner(
        cfg: &DaemonConfig,
        controller: C,
        planner: Option<Box<dyn JobPlanner>>,
    ) -> Result<Self, StartError> {
        Self::start_prepared(cfg, planner, None, |_| {
            Ok::<_, core::convert::Infallible>(controller)
        })
        .map_err(|e| match e {
            PrepareError::Start(e) => e,
            PrepareError::Prepare(never) => match never {},
        })
    }

    /// Start the daemon whose controller `prepare` builds while the status service is already
    /// up: services, publisher, telemetry and job threads first, then `prepare` (it may wait —
    /// for the robot's measured state — and say why through the [`StartupWait`]: the status
    /// record then shows `waiting-for-robot` with the reason), then the loop. No command is
    /// published before `prepare` returns. An `Err` from it stops the threads (final status
    /// record, state `stopped`, the last reason kept) and is returned as
    /// [`PrepareError::Prepare`]. `signals`, if given, lets `prepare` notice SIGTERM/SIGINT
    /// ([`StartupWait::sleep`]).
    pub fn start_prepared<E>(
        cfg: &DaemonConfig,
        planner: Option<Box<dyn JobPlanner>>,
        signals: Option<&TerminationSignals>,
        prepare: impl FnOnce(&StartupWait<'_>) -> Result<C, E>,
    ) -> Result<Self, PrepareError<E>> {
        let names = ServiceNames::new(&cfg.service_prefix).map_err(StartError::Prefix)?;
        let shared = Arc::new(Shared::new(&cfg.loop_));
        let c = &shared.counters;
        c.period_ns.store(cfg.loop_.period_ns, Relaxed);
        c.state
            .store(motiongen_ipc::DaemonState::Starting as u32, Relaxed);

        if cfg.rt.mlockall {
            match rt::lock_memory() {
                Ok(()) => {
                    c.rt_flags.fetch_or(RtFlags::MLOCKALL, Relaxed);
                }
                Err(r) => log_refusal(r),
            }
        }

        let node = create_node(&format!("motiongen-daemon:{}", names.prefix()))?;
        let cleanup = node.try_cleanup_dead_nodes();
        if cleanup.cleanups > 0 || cleanup.failed_cleanups > 0 {
            tracing::info!(
                cleaned = cleanup.cleanups,
                failed = cleanup.failed_cleanups,
                "removed iceoryx2 resources of dead nodes"
            );
        }
        let sp: Factory<TaskSetpoint> = open_or_create(&node, &names, ServiceKind::Setpoint)?;
        let cmd: Factory<JointCommand> = open_or_create(&node, &names, ServiceKind::Command)?;
        let st: Factory<DaemonStatus> = open_or_create(&node, &names, ServiceKind::Status)?;
        let jobs: Factory<JobRequest> = open_or_create(&node, &names, ServiceKind::Job)?;
        let replies: Factory<JobReply> = open_or_create(&node, &names, ServiceKind::JobReply)?;
        if cmd.dynamic_config().number_of_publishers() > 0 {
            return Err(StartError::AnotherDaemon.into());
        }

        let mut daemon = Self {
            shared: shared.clone(),
            names: names.clone(),
            loop_thread: None,
            publisher_thread: None,
            telemetry_thread: None,
            job_thread: None,
            dead_nodes_cleaned: cleanup.cleanups,
            _services: (sp, cmd, st, jobs, replies),
            _node: node,
        };

        // Publisher thread.
        let (tx, rx) = mpsc::sync_channel(1);
        let (s, n, prio) = (shared.clone(), names.clone(), cfg.rt.publisher_priority);
        let handle = std::thread::Builder::new()
            .name("mg-publisher".into())
            .spawn(move || publisher_thread(&s, &n, prio, tx))
            .map_err(|_| StartError::Thread)?;
        let publisher_handle = handle.thread().clone();
        daemon.publisher_thread = Some(handle);
        if let Some(r) = wait_ready(&rx)? {
            log_refusal(r);
        }

        // Telemetry thread.
        let (tx, rx) = mpsc::sync_channel(1);
        let period = Duration::from_secs_f64(1.0 / cfg.telemetry.status_rate_hz);
        let (s, n, info) = (shared.clone(), names.clone(), cfg.robot_info.clone());
        daemon.telemetry_thread = Some(
            std::thread::Builder::new()
                .name("mg-telemetry".into())
                .spawn(move || telemetry_thread(&s, &n, period, info, tx))
                .map_err(|_| StartError::Thread)?,
        );
        wait_ready(&rx)?;

        // Job thread.
        let (tx, rx) = mpsc::sync_channel(1);
        let (s, n) = (shared.clone(), names.clone());
        daemon.job_thread = Some(
            std::thread::Builder::new()
                .name("mg-jobs".into())
                .spawn(move || job_thread(&s, &n, planner, tx))
                .map_err(|_| StartError::Thread)?,
        );
        wait_ready(&rx)?;

        // The controller (e.g. from the robot's measured state), with the status service up.
        let wait = StartupWait {
            shared: &shared,
            signals,
        };
        let controller = match prepare(&wait) {
            Ok(c) => c,
            // Dropping the daemon stops the threads and publishes the final status.
            Err(e) => return Err(PrepareError::Prepare(e)),
        };
        c.state
            .store(motiongen_ipc::DaemonState::Starting as u32, Relaxed);

        // Loop thread.
        let (tx, rx) = mpsc::sync_channel(1);
        let (s, n, lc, rtc) = (shared.clone(), names, cfg.loop_.clone(), cfg.rt.clone());
        daemon.loop_thread = Some(
            std::thread::Builder::new()
                .name("mg-loop".into())
                .spawn(move || loop_thread(controller, &s, &n, &lc, &rtc, publisher_handle, tx))
                .map_err(|_| StartError::Thread)?,
        );
        wait_ready(&rx)?.into_iter().flatten().for_each(log_refusal);

        let t0 = Instant::now();
        while daemon.shared.counters.steps.load(Relaxed) == 0 {
            if t0.elapsed() > START_TIMEOUT || daemon.shared.counters.loop_done.load(Acquire) {
                return Err(StartError::LoopNotRunning.into());
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        #[cfg(feature = "fault-injection")]
        crate::fault::arm_from_env();
        Ok(daemon)
    }
}

/// Why [`Daemon::start_prepared`] failed: the daemon's own start-up, or the caller's `prepare`.
#[derive(Debug)]
pub enum PrepareError<E> {
    /// Services, threads or the loop's first period failed.
    Start(StartError),
    /// `prepare` refused (e.g. no valid measured state in time); the daemon published its final
    /// status and released everything.
    Prepare(E),
}

impl<E> From<StartError> for PrepareError<E> {
    fn from(e: StartError) -> Self {
        Self::Start(e)
    }
}

impl<E: core::fmt::Display> core::fmt::Display for PrepareError<E> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Start(e) => write!(f, "{e}"),
            Self::Prepare(e) => write!(f, "{e}"),
        }
    }
}

/// What the start-up's `prepare` step sees of the starting daemon: it reports why it waits (the
/// status record shows state `waiting-for-robot` and the reason as `controller_status`) and
/// sleeps in a way that notices SIGTERM/SIGINT. Cold path (before the loop exists).
pub struct StartupWait<'a> {
    shared: &'a Shared,
    signals: Option<&'a TerminationSignals>,
}

impl StartupWait<'_> {
    /// The daemon waits for the robot because of `reason` (a `codes::WAITING_*` code): the
    /// next status record says so.
    pub fn waiting(&self, reason: u32) {
        let c = &self.shared.counters;
        c.controller_status.store(reason, Relaxed);
        c.state
            .store(motiongen_ipc::DaemonState::WaitingForRobot as u32, Release);
    }

    /// Sleep for `d`; `Err(signal)` as soon as SIGTERM or SIGINT arrives (then stop waiting).
    pub fn sleep(&self, d: Duration) -> Result<(), i32> {
        match self.signals {
            Some(s) => s.wait(d).map_or(Ok(()), Err),
            None => {
                std::thread::sleep(d);
                Ok(())
            }
        }
    }
}

impl<C> Daemon<C> {
    /// The service names in use.
    pub fn names(&self) -> &ServiceNames {
        &self.names
    }

    /// Live counters (for supervision and tests).
    pub fn counters(&self) -> &Counters {
        &self.shared.counters
    }

    /// Ask the loop for a controlled stop followed by exit (non-blocking).
    pub fn request_stop(&self) {
        self.shared.stop.store(true, Relaxed);
    }

    /// Whether the loop thread has left its loop.
    pub fn loop_finished(&self) -> bool {
        self.shared.counters.loop_done.load(Acquire)
    }

    /// A thread that has ended (the loop first), or `None` while all four run.
    pub fn ended_thread(&self) -> Option<ThreadKind> {
        fn done<T>(h: &Option<JoinHandle<T>>) -> bool {
            h.as_ref().is_none_or(JoinHandle::is_finished)
        }
        if self.loop_finished() || done(&self.loop_thread) {
            Some(ThreadKind::Loop)
        } else if done(&self.publisher_thread) {
            Some(ThreadKind::Publisher)
        } else if done(&self.telemetry_thread) {
            Some(ThreadKind::Telemetry)
        } else if done(&self.job_thread) {
            Some(ThreadKind::Jobs)
        } else {
            None
        }
    }

    /// iceoryx2 nodes of dead processes removed at start.
    pub fn dead_nodes_cleaned(&self) -> u64 {
        self.dead_nodes_cleaned
    }

    /// Controlled stop, join all threads, publish and return the final status and the
    /// controller (`None` if the loop thread panicked).
    pub fn shutdown(mut self) -> (DaemonStatus, Option<C>) {
        self.stop_threads()
    }

    fn stop_threads(&mut self) -> (DaemonStatus, Option<C>) {
        self.request_stop();
        let ctl = self.loop_thread.take().and_then(|h| h.join().ok());
        // A loop that never started leaves loop_done unset; the publisher must still end.
        self.shared.counters.loop_done.store(true, Release);
        if let Some(h) = self.publisher_thread.take() {
            h.thread().unpark();
            let _ = h.join();
        }
        // Only now is every command counted (published, dropped or failed): stopped.
        self.shared
            .counters
            .state
            .store(DaemonState::Stopped as u32, Release);
        self.shared.telemetry_stop.store(true, Release);
        if let Some(h) = self.job_thread.take() {
            let _ = h.join();
        }
        let status = self
            .telemetry_thread
            .take()
            .and_then(|h| h.join().ok())
            .unwrap_or_else(|| self.shared.counters.snapshot(crate::clock::monotonic_ns()));
        (status, ctl)
    }
}

impl<C> Drop for Daemon<C> {
    fn drop(&mut self) {
        if self.loop_thread.is_some()
            || self.publisher_thread.is_some()
            || self.telemetry_thread.is_some()
            || self.job_thread.is_some()
        {
            self.stop_threads();
        }
    }
}

fn wait_ready<T>(rx: &mpsc::Receiver<Result<T, StartError>>) -> Result<T, StartError> {
    rx.recv().map_err(|_| StartError::Thread)?
}

fn publisher_thread(
    shared: &Shared,
    names: &ServiceNames,
    priority: Option<i32>,
    ready: Ready<Option<RtRefusal>>,
) {
    let refusal = priority.and_then(|p| rt::set_current_thread_fifo(p).err());
    let setup = || -> Result<_, StartError> {
        let node = create_node(&format!("motiongen-publisher:{}", names.prefix()))?;
        let service: Factory<JointCommand> = open_or_create(&node, names, ServiceKind::Command)?;
        let publisher =
            service
                .publisher_builder()
                .create()
                .map_err(|error| StartError::Publisher {
                    kind: ServiceKind::Command,
                    error,
                })?;
        Ok((node, service, publisher))
    };
    match setup() {
        Ok((_node, _service, p)) => {
            if ready.send(Ok(refusal)).is_ok() {
                publisher::run(&p, shared);
            }
        }
        Err(e) => {
            let _ = ready.send(Err(e));
        }
    }
}

fn telemetry_thread(
    shared: &Shared,
    names: &ServiceNames,
    period: Duration,
    info: Option<Box<RobotInfo>>,
    ready: Ready<()>,
) -> DaemonStatus {
    let setup = || -> Result<_, StartError> {
        let node = create_node(&format!("motiongen-telemetry:{}", names.prefix()))?;
        let service: Factory<DaemonStatus> = open_or_create(&node, names, ServiceKind::Status)?;
        let publisher =
            service
                .publisher_builder()
                .create()
                .map_err(|error| StartError::Publisher {
                    kind: ServiceKind::Status,
                    error,
                })?;
        let robot = match info {
            Some(mut info) => {
                let service: Factory<RobotInfo> =
                    open_or_create(&node, names, ServiceKind::RobotInfo)?;
                let p = service.publisher_builder().create().map_err(|error| {
                    StartError::Publisher {
                        kind: ServiceKind::RobotInfo,
                        error,
                    }
                })?;
                info.abi_version = motiongen_ipc::ABI_VERSION;
                info.sequence = 1;
                if p.send_copy(*info).is_err() {
                    tracing::warn!("robot info publish failed");
                }
                Some((service, p))
            }
            None => None,
        };
        Ok((node, service, publisher, robot))
    };
    match setup() {
        Ok((node, _service, p, robot)) => {
            if ready.send(Ok(())).is_ok() {
                return telemetry::run(&p, robot.as_ref().map(|r| &r.1), &node, shared, period);
            }
        }
        Err(e) => {
            let _ = ready.send(Err(e));
        }
    }
    shared.counters.snapshot(crate::clock::monotonic_ns())
}

fn job_thread(
    shared: &Shared,
    names: &ServiceNames,
    planner: Option<Box<dyn JobPlanner>>,
    ready: Ready<()>,
) {
    let setup = || -> Result<_, StartError> {
        let node = create_node(&format!("motiongen-jobs:{}", names.prefix()))?;
        let requests: Factory<JobRequest> = open_or_create(&node, names, ServiceKind::Job)?;
        let subscriber = requests
            .subscriber_builder()
            .buffer_size(motiongen_ipc::qos::JOB.subscriber_buffer_size)
            .create()
            .map_err(StartError::Subscriber)?;
        let replies: Factory<JobReply> = open_or_create(&node, names, ServiceKind::JobReply)?;
        let publisher =
            replies
                .publisher_builder()
                .create()
                .map_err(|error| StartError::Publisher {
                    kind: ServiceKind::JobReply,
                    error,
                })?;
        Ok((node, requests, subscriber, replies, publisher))
    };
    match setup() {
        Ok((_node, _requests, subscriber, _replies, publisher)) => {
            if ready.send(Ok(())).is_ok() {
                let mut desk = JobDesk::new(shared, planner);
                crate::jobs::serve(&mut desk, &subscriber, &publisher);
            }
        }
        Err(e) => {
            let _ = ready.send(Err(e));
        }
    }
}

fn loop_thread<C: CycleController>(
    mut controller: C,
    shared: &Shared,
    names: &ServiceNames,
    cfg: &crate::config::LoopConfig,
    rtc: &crate::config::RtConfig,
    publisher: std::thread::Thread,
    ready: Ready<[Option<RtRefusal>; 2]>,
) -> C {
    let _exit = LoopExit {
        shared,
        publisher: publisher.clone(),
    };
    let c = &shared.counters;
    let mut refusals = [None, None];
    rt::minimize_timer_slack();
    if !rtc.loop_cpus.is_empty() {
        match rt::pin_current_thread(&rtc.loop_cpus) {
            Ok(()) => {
                c.rt_flags.fetch_or(RtFlags::AFFINITY, Relaxed);
            }
            Err(r) => refusals[0] = Some(r),
        }
    }
    if let Some(p) = rtc.loop_priority {
        match rt::set_current_thread_fifo(p) {
            Ok(()) => {
                c.rt_flags.fetch_or(RtFlags::SCHED_FIFO, Relaxed);
            }
            Err(r) => refusals[1] = Some(r),
        }
    }
    let setup = || -> Result<_, StartError> {
        let node = create_node(&format!("motiongen-loop:{}", names.prefix()))?;
        let service: Factory<TaskSetpoint> = open_or_create(&node, names, ServiceKind::Setpoint)?;
        let subscriber = service
            .subscriber_builder()
            .buffer_size(motiongen_ipc::qos::SETPOINT.subscriber_buffer_size)
            .create()
            .map_err(StartError::Subscriber)?;
        Ok((node, service, subscriber))
    };
    match setup() {
        Ok((_node, _service, mut subscriber)) => {
            controller.warm_up();
            rt::prefault_stack(LOOP_STACK_PREFAULT);
            if ready.send(Ok(refusals)).is_ok() {
                rt_loop::run(
                    &mut controller,
                    &mut subscriber,
                    &mut Monotonic,
                    shared,
                    cfg,
                    &publisher,
                );
            }
        }
        Err(e) => {
            let _ = ready.send(Err(e));
        }
    }
    controller
}

/// Run the daemon until SIGTERM or SIGINT, as the `motiongen run` binary does: block the
/// signals, start, send `READY=1` once the loop runs, feed the watchdog only while every
/// thread's heartbeat advances ([`crate::supervise`]), and on a signal perform the controlled
/// stop and return the final status. A thread that ends on its own also stops the daemon (a
/// controlled stop where the loop still runs) and returns [`StartError::LoopEnded`] or
/// [`StartError::ThreadEnded`]: `motiongen run` then exits 2, which `Restart=on-failure`
/// restarts.
pub fn run<C: CycleController + Send + 'static>(
    cfg: &DaemonConfig,
    controller: C,
) -> Result<DaemonStatus, StartError> {
    run_with_planner(cfg, controller, None)
}

/// As [`run`], planning path jobs with `planner` ([`Daemon::start_with_planner`]).
pub fn run_with_planner<C: CycleController + Send + 'static>(
    cfg: &DaemonConfig,
    controller: C,
    planner: Option<Box<dyn JobPlanner>>,
) -> Result<DaemonStatus, StartError> {
    run_prepared(cfg, planner, |_| {
        Ok::<_, core::convert::Infallible>(controller)
    })
    .map_err(|e| match e {
        PrepareError::Start(e) => e,
        PrepareError::Prepare(never) => match never {},
    })
}

/// As [`run_with_planner`], the controller built by `prepare` with the status service up
/// ([`Daemon::start_prepared`]; SIGTERM/SIGINT while it waits are seen by
/// [`StartupWait::sleep`]). systemd hears `STATUS=waiting for the robot` meanwhile and
/// `READY=1` only once the loop runs.
pub fn run_prepared<C: CycleController + Send + 'static, E>(
    cfg: &DaemonConfig,
    planner: Option<Box<dyn JobPlanner>>,
    prepare: impl FnOnce(&StartupWait<'_>) -> Result<C, E>,
) -> Result<DaemonStatus, PrepareError<E>> {
    let signals = TerminationSignals::block().map_err(|_| StartError::Thread)?;
    let notifier = Notifier::from_env();
    notifier.notify("STATUS=waiting for the robot's measured state");
    let daemon = Daemon::start_prepared(cfg, planner, Some(&signals), prepare)?;
    notifier.notify("STATUS=running");
    tracing::info!(
        prefix = daemon.names().prefix(),
        pid = std::process::id(),
        version = env!("CARGO_PKG_VERSION"),
        dead_nodes_cleaned = daemon.dead_nodes_cleaned(),
        "daemon ready"
    );
    notifier.notify("READY=1");

    let watchdog = watchdog_interval().map(|d| d / 2);
    let every = watchdog.unwrap_or(crate::supervise::DEFAULT_INTERVAL);
    let mut beats = Heartbeats::new(daemon.counters());
    let mut last_check = Instant::now();
    let mut ended = None;
    loop {
        if let Some(sig) = signals.wait(Duration::from_millis(20)) {
            tracing::info!(
                signal = sig,
                cause = "signal",
                "termination signal: controlled stop"
            );
            break;
        }
        if let Some(k) = daemon.ended_thread() {
            tracing::error!(
                thread = k.name(),
                cause = "thread_ended",
                "the {} thread ended on its own: controlled stop, exit non-zero",
                k.name()
            );
            ended = Some(k);
            break;
        }
        if last_check.elapsed() >= every {
            last_check = Instant::now();
            let health = beats.check(
                daemon.counters(),
                crate::clock::monotonic_ns(),
                |k, stalled| {
                    if stalled {
                        tracing::error!(
                            thread = k.name(),
                            watchdog = watchdog.is_some(),
                            "{} heartbeat stalled: not feeding the watchdog",
                            k.name()
                        );
                    } else {
                        tracing::info!(thread = k.name(), "{} heartbeat advancing again", k.name());
                    }
                },
            );
            if watchdog.is_some() && health.all_alive() {
                notifier.notify("WATCHDOG=1");
            }
        }
    }
    notifier.notify("STOPPING=1");
    let shared = daemon.shared.clone();
    let (status, _) = daemon.shutdown();
    let (c, j) = (&status, &shared.counters);
    tracing::info!(
        cycles = c.cycles,
        published = c.commands_published,
        skipped = c.skipped_periods,
        deadline_misses = c.deadline_misses,
        job_requests = j.job_requests.load(Relaxed),
        job_refused = j.job_refused.load(Relaxed),
        job_log_suppressed = j.job_log_suppressed.load(Relaxed),
        log_drops = c.log_drops,
        exit = ended.map_or("ok", |k| k.name()),
        "daemon stopped"
    );
    match ended {
        // Exit non-zero so that systemd's Restart=on-failure restarts the service.
        Some(ThreadKind::Loop) => Err(StartError::LoopEnded.into()),
        Some(k) => Err(StartError::ThreadEnded(k).into()),
        None => Ok(status),
    }
}
