//! The loop thread's steady state: sleep to the absolute release time, drain the setpoint
//! subscriber, run one controller step, hand the command to the publisher, count.
//!
//! Everything here runs on the real-time thread after start-up, so nothing here may allocate,
//! lock a mutex shared with another thread, log, print or do I/O (DESIGN.md §6; proven by
//! `tests/no_alloc.rs`). Cross-thread traffic is limited to single-writer atomics
//! ([`crate::counters`]), two bounded lock-free queues (commands out, log events out) and one
//! `Thread::unpark` per cycle to wake the publisher. Every loop inside is bounded.

use crate::clock::Clock;
use crate::config::LoopConfig;
use crate::controller::{CycleController, CycleInfo, JobAction, JobAnswer, JobProgress};
use crate::counters::{add, bump, Counters};
use crate::events::{
    ChangeLimiter, LogEvent, OverrunCause, RateLimiter, RejectReason, TokenBucket,
};
use crate::schedule::Schedule;
use crate::Shared;
use core::sync::atomic::Ordering::{Relaxed, Release};
use motiongen_ipc::{
    codes, qos, DaemonState, JointCommand, SetpointFlags, SetpointMode, TaskSetpoint, ABI_VERSION,
};

/// Upper bound of setpoints taken from the subscriber in one period: every connection's buffer.
pub const MAX_DRAIN: usize = qos::SETPOINT.subscriber_buffer_size * qos::SETPOINT.max_publishers;

/// Frequent log events are let through at most once per second.
const LOG_INTERVAL_NS: u64 = 1_000_000_000;

/// A command with the time the loop enqueued it (for the hand-off latency).
#[derive(Clone, Copy, Debug)]
pub struct Stamped {
    /// The command.
    pub cmd: JointCommand,
    /// CLOCK_MONOTONIC ns at enqueue.
    pub enqueued_ns: u64,
}

/// Who sent a setpoint: the raw value of the iceoryx2 publisher port id (`UniquePublisherId`,
/// system-wide unique, from the sample header). `Copy`, compared by value, no allocation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct PublisherKey(pub u128);

/// Where setpoints come from: non-blocking, newest-last, each with its publisher. Implemented
/// for the iceoryx2 subscriber; tests may substitute their own.
pub trait SetpointSource {
    /// The next buffered setpoint and its publisher, `Ok(None)` if there is none, `Err(())` on
    /// a receive error.
    #[allow(clippy::result_unit_err)]
    fn try_next(&mut self) -> Result<Option<(PublisherKey, TaskSetpoint)>, ()>;
}

impl SetpointSource
    for iceoryx2::port::subscriber::Subscriber<iceoryx2::prelude::ipc::Service, TaskSetpoint, ()>
{
    #[inline]
    fn try_next(&mut self) -> Result<Option<(PublisherKey, TaskSetpoint)>, ()> {
        match self.receive() {
            Ok(Some(sample)) => Ok(Some((
                PublisherKey(sample.header().publisher_id().value()),
                *sample.payload(),
            ))),
            Ok(None) => Ok(None),
            Err(_) => Err(()),
        }
    }
}

/// Check one setpoint against the ABI and against `floor` (the highest sequence seen in the
/// live stream; 0 = a new stream may start at any sequence ≥ 1).
#[inline]
pub fn validate(sp: &TaskSetpoint, floor: u64) -> Result<(), RejectReason> {
    if sp.abi_version != ABI_VERSION {
        return Err(RejectReason::AbiVersion);
    }
    if sp.mode().is_none() || sp.flags & !SetpointFlags::ALL != 0 || sp.reserved != 0 {
        return Err(RejectReason::Mode);
    }
    let finite = |a: &[f64]| a.iter().all(|v| v.is_finite());
    if !(finite(&sp.y) && finite(&sp.yd) && finite(&sp.ydd)) {
        return Err(RejectReason::NonFinite);
    }
    if sp.sequence == 0 || sp.sequence <= floor {
        return Err(RejectReason::Sequence);
    }
    Ok(())
}

struct Limiters {
    overrun: RateLimiter,
    skip: RateLimiter,
    reject: [RateLimiter; 4],
    drop: RateLimiter,
    receive: RateLimiter,
    foreign: RateLimiter,
    status: ChangeLimiter,
    /// Job starts and state changes: every one of a client's job is on record; a client
    /// that cycles jobs at the loop's rate is held to 10 lines per second (counted).
    job: TokenBucket,
}

impl Limiters {
    const fn new() -> Self {
        let r = RateLimiter::new(LOG_INTERVAL_NS);
        Self {
            overrun: r,
            skip: r,
            reject: [r; 4],
            drop: r,
            receive: r,
            foreign: r,
            status: ChangeLimiter::new(LOG_INTERVAL_NS, 0),
            job: TokenBucket::new(20, 10.0),
        }
    }
}

/// Loop-thread state between periods.
pub struct LoopState {
    cmd: JointCommand,
    state: DaemonState,
    /// Highest sequence of the live stream (0 after the stream went stale: a new one may start).
    floor: u64,
    /// Publisher of the live stream: set by its first accepted setpoint, cleared together with
    /// `floor` when the stream goes stale. Setpoints of any other publisher are ignored.
    owner: Option<PublisherKey>,
    /// The foreign publisher last logged during this lock (one log line per foreign publisher).
    foreign: Option<PublisherKey>,
    /// Setpoints of other publishers ignored during this lock (reported when it ends).
    foreign_ignored: u64,
    /// Last accepted sequence (reported in commands, never reset).
    last_accepted: u64,
    /// Mode of the last accepted setpoint (`track` streams go stale; the others never do).
    last_mode: u32,
    /// The live track stream's end-of-stream sample was accepted: the state turns idle, without
    /// a stale event, once the controller has played it out.
    ending: bool,
    /// Idle after an ended stream or a silent target/hold/stop client: the controller goes on
    /// running its own mode (finish an approach, hold) instead of a controlled stop.
    finishing: bool,
    /// Id of the live (or last) stream; +1 per new stream.
    stream_id: u64,
    last_accept_ns: u64,
    /// Release time of the last period that began with samples still to play
    /// (`CycleController::pending_samples` > 0): the stale timeout counts from the later of
    /// this and `last_accept_ns`, i.e. from the end of the buffered samples.
    playing_ns: u64,
    cmd_sequence: u64,
    stop_cycles: u64,
    at_rest: bool,
    /// The job (id, state) last seen after a step, for the transition events.
    last_job: (u64, motiongen_ipc::JobState),
    limits: Limiters,
}

impl Default for LoopState {
    fn default() -> Self {
        Self::new()
    }
}

impl LoopState {
    /// Initial state: idle, nothing accepted yet.
    pub const fn new() -> Self {
        Self {
            cmd: JointCommand::EMPTY,
            state: DaemonState::Idle,
            floor: 0,
            owner: None,
            foreign: None,
            foreign_ignored: 0,
            last_accepted: 0,
            last_mode: 0,
            ending: false,
            finishing: false,
            stream_id: 0,
            last_accept_ns: 0,
            playing_ns: 0,
            cmd_sequence: 0,
            stop_cycles: 0,
            at_rest: false,
            last_job: (0, motiongen_ipc::JobState::None),
            limits: Limiters::new(),
        }
    }
}

/// Take every buffered setpoint (bounded by [`MAX_DRAIN`]) and return the newest valid one
/// with its publisher; every valid one it supersedes goes to `superseded` (in arrival order).
///
/// Publisher lock: while a stream is live (`st.owner` set), a setpoint from any other publisher
/// is ignored before any other check and counted in `rejected_publisher`; the first one of each
/// foreign publisher per lock is logged (rate-limited). Without a live stream, the first valid
/// setpoint of this drain picks the publisher: later ones from others are ignored the same way,
/// so one cycle never mixes two streams.
fn drain<S: SetpointSource>(
    src: &mut S,
    st: &mut LoopState,
    shared: &Shared,
    now_ns: u64,
    mut superseded: impl FnMut(&TaskSetpoint),
) -> Option<(PublisherKey, TaskSetpoint)> {
    let c = &shared.counters;
    let mut newest: Option<(PublisherKey, TaskSetpoint)> = None;
    for _ in 0..MAX_DRAIN {
        let (key, sp) = match src.try_next() {
            Ok(Some(next)) => next,
            Ok(None) => break,
            Err(()) => {
                bump(&c.receive_errors);
                if st.limits.receive.allow(now_ns).is_some() {
                    shared.events.push(
                        LogEvent::ReceiveError {
                            cycle: c.heartbeat.load(Relaxed),
                        },
                        &c.log_drops,
                    );
                }
                break;
            }
        };
        if let Some(owner) = st.owner.or(newest.map(|n| n.0)) {
            if key != owner {
                bump(&c.rejected_publisher);
                st.foreign_ignored += 1;
                if st.foreign != Some(key) {
                    // Logged once per foreign publisher and lock; a second episode within the
                    // rate limit's interval is logged when the interval has passed.
                    if let Some(suppressed) = st.limits.foreign.allow(now_ns) {
                        st.foreign = Some(key);
                        shared.events.push(
                            LogEvent::ForeignPublisher {
                                cycle: c.heartbeat.load(Relaxed),
                                publisher: key.0,
                                owner: owner.0,
                                sequence: sp.sequence,
                                suppressed,
                            },
                            &c.log_drops,
                        );
                    }
                }
                continue;
            }
        }
        let floor = newest.map_or(st.floor, |n| n.1.sequence);
        match validate(&sp, floor) {
            Ok(()) => {
                if let Some((_, old)) = &newest {
                    bump(&c.setpoints_superseded);
                    superseded(old);
                }
                newest = Some((key, sp));
            }
            Err(reason) => {
                let (counter, i) = match reason {
                    RejectReason::AbiVersion => (&c.rejected_abi, 0),
                    RejectReason::Sequence => (&c.rejected_sequence, 1),
                    RejectReason::Mode => (&c.rejected_mode, 2),
                    RejectReason::NonFinite => (&c.rejected_non_finite, 3),
                };
                bump(counter);
                if let Some(suppressed) = st.limits.reject[i].allow(now_ns) {
                    shared.events.push(
                        LogEvent::SetpointRejected {
                            sequence: sp.sequence,
                            reason,
                            suppressed,
                        },
                        &c.log_drops,
                    );
                }
            }
        }
    }
    newest
}

/// Accept this cycle's newest valid setpoint (locking onto its publisher if no stream is
/// live), or detect the stale timeout (which also releases the lock): no valid setpoint for
/// `timeout_ns` since the later of the last accepted one and the last period that began with
/// samples still to play (`LoopState::playing_ns`). Not while shutting down.
fn accept_or_stale(
    st: &mut LoopState,
    shared: &Shared,
    newest: Option<(PublisherKey, TaskSetpoint)>,
    cycle: u64,
    now_ns: u64,
    timeout_ns: u64,
) -> Option<TaskSetpoint> {
    let c = &shared.counters;
    if st.state == DaemonState::ShuttingDown {
        return None;
    }
    if let Some((key, sp)) = newest {
        st.owner = Some(key);
        st.floor = sp.sequence;
        st.last_accepted = sp.sequence;
        st.last_mode = sp.mode;
        st.ending = sp.mode == SetpointMode::Track as u32 && sp.is_end_of_stream();
        st.last_accept_ns = now_ns;
        bump(&c.setpoints_accepted);
        c.last_setpoint_sequence.store(sp.sequence, Relaxed);
        if st.state == DaemonState::Job {
            // A job runs: the controller hears the setpoint (a stop aborts the job, the rest
            // are refused); no stream starts.
            return Some(sp);
        }
        if st.state != DaemonState::Tracking {
            st.state = DaemonState::Tracking;
            st.finishing = false;
            st.stream_id += 1;
            c.stream_id.store(st.stream_id, Relaxed);
            shared.events.push(
                LogEvent::StreamActive {
                    cycle,
                    sequence: sp.sequence,
                },
                &c.log_drops,
            );
        }
        Some(sp)
    } else {
        let since = st.last_accept_ns.max(st.playing_ns);
        let silent = now_ns.saturating_sub(since) > timeout_ns;
        if st.state == DaemonState::Tracking
            && silent
            && !st.ending
            && st.last_mode != SetpointMode::Track as u32
        {
            // A target, hold or stop never goes stale: release the lock, finish the command.
            shared.events.push(
                LogEvent::ClientSilent {
                    cycle,
                    last_sequence: st.last_accepted,
                    foreign_ignored: st.foreign_ignored,
                },
                &c.log_drops,
            );
            release(st, DaemonState::Idle);
            st.finishing = true;
        } else if st.state == DaemonState::Tracking && silent && !st.ending {
            st.state = DaemonState::Stale;
            st.floor = 0;
            st.owner = None;
            st.foreign = None;
            bump(&c.stale_events);
            shared.events.push(
                LogEvent::StreamStale {
                    cycle,
                    last_sequence: st.last_accepted,
                    foreign_ignored: st.foreign_ignored,
                },
                &c.log_drops,
            );
            st.foreign_ignored = 0;
        }
        None
    }
}

/// The end of a stream's lock: no live stream, a new one (any publisher, any sequence) may start.
/// The job fields of the status record (the status thread reads them).
fn store_job(c: &Counters, job: &JobProgress) {
    c.job_id.store(job.job_id, Relaxed);
    c.job_state.store(job.state as u32, Relaxed);
    c.job_result.store(job.result, Relaxed);
    c.job_s.store(job.s.to_bits(), Relaxed);
    c.job_remaining_s.store(job.remaining_s.to_bits(), Relaxed);
    c.job_feed.store(job.feed.to_bits(), Relaxed);
}

fn release(st: &mut LoopState, state: DaemonState) {
    st.state = state;
    st.floor = 0;
    st.owner = None;
    st.foreign = None;
    st.foreign_ignored = 0;
    st.ending = false;
}

/// Run periods until a requested shutdown has brought the controller to rest (or
/// `max_stop_cycles` have passed). `publisher` is woken after every enqueued command. Time is
/// read and slept on only through `clock` (the daemon: [`crate::clock::Monotonic`]; the fuzz
/// and tests: a [`crate::clock::SimClock`]).
///
/// Deadline accounting, per period: a period executed after its deadline (its command
/// enqueued after the end of the period) is an overrun, attributed to the wake-up
/// (`overruns_wakeup`, wake-up latency over `wakeup_budget_ns`) or to compute
/// (`overruns_compute`); a period not executed at all is skipped (`skipped_periods`); every
/// such period is one `deadline_misses` (= overruns + skipped).
pub fn run<C: CycleController, S: SetpointSource, K: Clock>(
    ctl: &mut C,
    src: &mut S,
    clock: &mut K,
    shared: &Shared,
    cfg: &LoopConfig,
    publisher: &std::thread::Thread,
) {
    let mut l = Loop::start(clock, shared, cfg);
    while l.period(ctl, src, clock, shared, cfg, publisher) {}
    // The state stays `ShuttingDown` here: the daemon marks it `Stopped` once the publisher has
    // sent the last command (a status record saying stopped has every command counted).
}

/// The loop as a value: [`run`] is `start`, `period` until it returns false, `finish`. Public
/// so that a test harness can execute the loop's periods one at a time (between them it may
/// look at the command and the counters and choose what arrives next); the daemon and the fuzz
/// call [`run`]. Pass the same `shared`, `cfg` and clock to every call.
pub struct Loop {
    st: LoopState,
    sched: Schedule,
}

impl Loop {
    /// State `Idle`, the first release one period from now.
    pub fn start<K: Clock>(clock: &mut K, shared: &Shared, cfg: &LoopConfig) -> Self {
        let c = &shared.counters;
        let st = LoopState::new();
        let sched = Schedule::new(
            clock.now_ns() + cfg.period_ns,
            cfg.period_ns,
            cfg.overrun_policy,
        );
        c.state.store(st.state as u32, Relaxed);
        shared.events.push(
            LogEvent::LoopStarted {
                period_ns: cfg.period_ns,
            },
            &c.log_drops,
        );
        Self { st, sched }
    }

    /// The state after the loop has left (`Stopped`), for a driver without a publisher thread
    /// (the soak); the daemon sets it after its publisher has drained the queue.
    pub fn finish(self, shared: &Shared) {
        shared
            .counters
            .state
            .store(DaemonState::Stopped as u32, Release);
    }

    /// One job action: the loop answers a start itself while a stream is live or the daemon shuts
    /// down; otherwise the controller does, and a started job puts the loop in `Job`.
    fn job_action<C: CycleController>(
        &mut self,
        ctl: &mut C,
        action: JobAction,
        cycle: u64,
        shared: &Shared,
    ) -> JobAnswer {
        let refuse = |result, action: JobAction| JobAnswer {
            result,
            retired: match action {
                JobAction::Load { plan, .. } => Some(plan),
                _ => None,
            },
        };
        if self.st.state == DaemonState::ShuttingDown || shared.stop.load(Relaxed) {
            return refuse(codes::JOB_SHUTTING_DOWN, action);
        }
        let start = matches!(action, JobAction::Start { .. });
        if start && self.st.state == DaemonState::Tracking {
            return refuse(codes::JOB_STREAM_ACTIVE, action);
        }
        let answer = ctl.job(action);
        if start && answer.result == 0 && ctl.job_progress().state.is_active() {
            release(&mut self.st, DaemonState::Job);
            self.st.finishing = false;
            let job = ctl.job_progress();
            let now_ns = cycle.saturating_mul(shared.counters.period_ns.load(Relaxed));
            if let Some(suppressed) = self.st.limits.job.allow(now_ns) {
                shared.events.push(
                    LogEvent::JobStarted {
                        cycle,
                        job_id: job.job_id,
                        suppressed,
                    },
                    &shared.counters.log_drops,
                );
            }
        }
        answer
    }

    /// The job's state after this period's step: a change to running, pausing, paused, done,
    /// aborted or failed is one [`LogEvent::JobState`] (the start is
    /// [`LogEvent::JobStarted`], from the start action; ready comes from the job thread's
    /// accepted reply), rate-limited like every job event.
    fn job_transition(
        &mut self,
        job: &crate::JobProgress,
        cycle: u64,
        now_ns: u64,
        shared: &Shared,
    ) {
        use motiongen_ipc::JobState as J;
        let key = (job.job_id, job.state);
        if key == self.st.last_job {
            return;
        }
        self.st.last_job = key;
        let logged = matches!(
            job.state,
            J::Running | J::Pausing | J::Paused | J::Done | J::Aborted | J::Failed
        );
        if !logged || job.job_id == 0 {
            return;
        }
        if let Some(suppressed) = self.st.limits.job.allow(now_ns) {
            shared.events.push(
                LogEvent::JobState {
                    cycle,
                    job_id: job.job_id,
                    state: job.state,
                    result: job.result,
                    suppressed,
                },
                &shared.counters.log_drops,
            );
        }
    }

    /// One period: sleep to its release, drain, one controller call, hand-off, count. Returns
    /// false when a requested shutdown has completed (at rest, or `max_stop_cycles` passed).
    #[inline]
    pub fn period<C: CycleController, S: SetpointSource, K: Clock>(
        &mut self,
        ctl: &mut C,
        src: &mut S,
        clock: &mut K,
        shared: &Shared,
        cfg: &LoopConfig,
        publisher: &std::thread::Thread,
    ) -> bool {
        let c = &shared.counters;
        clock.sleep_until_ns(self.sched.next_release_ns());
        let wake_ns = clock.now_ns();
        #[cfg(feature = "fault-injection")]
        if crate::fault::hit(crate::ThreadKind::Loop, wake_ns) {
            return false;
        }
        let w = self.sched.on_wake(wake_ns);
        if w.skipped > 0 {
            add(&c.skipped_periods, w.skipped);
            add(&c.deadline_misses, w.skipped);
            if let Some(suppressed) = self.st.limits.skip.allow(wake_ns) {
                shared.events.push(
                    LogEvent::PeriodsSkipped {
                        cycle: w.cycle,
                        count: w.skipped,
                        suppressed,
                    },
                    &c.log_drops,
                );
            }
        }
        if w.catch_up {
            bump(&c.catch_up_cycles);
        }
        c.heartbeat.store(w.cycle, Relaxed);

        let live = self.st.state != DaemonState::ShuttingDown && !shared.stop.load(Relaxed);
        let newest = drain(src, &mut self.st, shared, wake_ns, |sp| {
            if live {
                ctl.superseded(sp)
            }
        });

        // State transitions.
        if self.st.state != DaemonState::ShuttingDown && shared.stop.load(Relaxed) {
            self.st.state = DaemonState::ShuttingDown;
            self.st.stop_cycles = 0;
            shared
                .events
                .push(LogEvent::ShutdownRequested { cycle: w.cycle }, &c.log_drops);
        }
        // While the controller still plays samples it received (a lagging command, the jitter
        // buffer) the client is not silent yet: the stale timeout starts after the last of them
        // (docs/ABI.md, "Delay"). Re-estimating the backlog every period instead (timeout +
        // pending·T from the last arrival) let the time spent playing count against the
        // timeout: with a 30 ms buffer the stream went stale 50 ms after the last arrival, 20 ms
        // after the buffer ran out (issue 25).
        if ctl.pending_samples() > 0 {
            self.st.playing_ns = wake_ns;
        }
        let accepted = accept_or_stale(
            &mut self.st,
            shared,
            newest,
            w.cycle,
            wake_ns,
            cfg.setpoint_timeout_ns,
        );

        // At most one job action, answered before the step.
        if let Some((token, action)) = shared.jobs_in.pop() {
            let answer = self.job_action(ctl, action, w.cycle, shared);
            // The state the action left is in the counters before the answer is: the job
            // thread answers only after a status record taken later was published
            // (docs/ABI.md "Replies and the status record"); the queue's push is the release.
            store_job(c, &ctl.job_progress());
            c.state.store(self.st.state as u32, Relaxed);
            if let Err((_, a)) = shared.jobs_out.push((token, answer)) {
                // The queue holds more answers than the job thread has asked for: impossible
                // (one action in flight); never drop a plan on this thread.
                core::mem::forget(a);
            }
        }

        // One bounded controller call.
        let info = CycleInfo {
            cycle: w.cycle,
            release_ns: w.release_ns,
            period_ns: cfg.period_ns,
        };
        let own_mode = matches!(self.st.state, DaemonState::Tracking | DaemonState::Job)
            || (self.st.state == DaemonState::Idle && self.st.finishing);
        let code = if own_mode {
            self.st.at_rest = false;
            let code = ctl.step(accepted.as_ref(), &info, &mut self.st.cmd);
            if self.st.state == DaemonState::Tracking
                && self.st.ending
                && ctl.pending_samples() == 0
            {
                // The client's last sample is played: the stream ends here, not stale.
                release(&mut self.st, DaemonState::Idle);
                self.st.finishing = true;
                bump(&c.stream_ends);
                shared.events.push(
                    LogEvent::StreamEnded {
                        cycle: w.cycle,
                        last_sequence: self.st.last_accepted,
                    },
                    &c.log_drops,
                );
            }
            code
        } else {
            let s = ctl.controlled_stop(&info, &mut self.st.cmd);
            if s.at_rest && !self.st.at_rest {
                shared
                    .events
                    .push(LogEvent::AtRest { cycle: w.cycle }, &c.log_drops);
            }
            self.st.at_rest = s.at_rest;
            s.code
        };
        if self.st.state == DaemonState::ShuttingDown {
            self.st.stop_cycles += 1;
        }
        let job = ctl.job_progress();
        // Job events are rate-limited on the loop's own time (cycle × period), as in
        // `job_action`.
        self.job_transition(&job, w.cycle, w.cycle.saturating_mul(cfg.period_ns), shared);
        if self.st.state == DaemonState::Job && !job.state.is_active() {
            // The job is over (done, aborted or failed): the controller finishes its stop or
            // holds the path's end, as after a stream.
            release(&mut self.st, DaemonState::Idle);
            self.st.finishing = true;
        }
        store_job(c, &job);
        for i in 0..6 {
            c.cmd_x[i].store(self.st.cmd.x[i].to_bits(), Relaxed);
            c.cmd_theta[i].store(self.st.cmd.theta[i].to_bits(), Relaxed);
        }
        let rest = self
            .st
            .cmd
            .qd
            .iter()
            .chain(&self.st.cmd.qdd)
            .all(|v| *v == 0.0);
        c.cmd_at_rest.store(rest, Relaxed);
        c.cmd_valid.store(true, Release);
        let end_ns = clock.now_ns();
        let compute_ns = end_ns.saturating_sub(wake_ns);

        // Header, hand-off, wake the publisher.
        self.st.cmd_sequence += 1;
        let cmd = &mut self.st.cmd;
        cmd.abi_version = ABI_VERSION;
        cmd.status = code;
        cmd.sequence = self.st.cmd_sequence;
        cmd.cycle = w.cycle;
        cmd.setpoint_sequence = self.st.last_accepted;
        cmd.stream_id = self.st.stream_id;
        cmd.timestamp_ns = w.release_ns;
        cmd.daemon_state = self.st.state as u32;
        cmd.compute_ns = compute_ns.min(u32::MAX as u64) as u32;
        cmd.wakeup_ns = w.wakeup_latency_ns.min(u32::MAX as u64) as u32;
        let stamped = Stamped {
            cmd: *cmd,
            enqueued_ns: end_ns,
        };
        if shared.commands.push(stamped).is_err() {
            bump(&c.command_drops);
            if self.st.limits.drop.allow(end_ns).is_some() {
                shared.events.push(
                    LogEvent::CommandDropped {
                        sequence: self.st.cmd_sequence,
                    },
                    &c.log_drops,
                );
            }
        }
        publisher.unpark();

        // Deadline accounting.
        if end_ns > w.deadline_ns {
            bump(&c.deadline_misses);
            let cause = if w.wakeup_latency_ns > cfg.wakeup_budget_ns {
                bump(&c.overruns_wakeup);
                OverrunCause::WakeUp
            } else {
                bump(&c.overruns_compute);
                OverrunCause::Compute
            };
            if let Some(suppressed) = self.st.limits.overrun.allow(end_ns) {
                shared.events.push(
                    LogEvent::Overrun {
                        cycle: w.cycle,
                        cause,
                        wakeup_ns: w.wakeup_latency_ns,
                        compute_ns,
                        suppressed,
                    },
                    &c.log_drops,
                );
            }
        }
        c.wakeup.record(w.wakeup_latency_ns);
        c.compute.record(compute_ns);
        add(&c.cycles, 1 + w.skipped);
        bump(&c.steps);
        c.last_command_sequence.store(self.st.cmd_sequence, Relaxed);
        c.controller_status.store(code, Relaxed);
        c.state.store(self.st.state as u32, Relaxed);
        if let Some(suppressed) = self.st.limits.status.update(code, end_ns) {
            shared.events.push(
                LogEvent::ControllerStatus {
                    cycle: w.cycle,
                    code,
                    suppressed,
                },
                &c.log_drops,
            );
        }

        if self.st.state == DaemonState::ShuttingDown
            && (self.st.at_rest || self.st.stop_cycles >= cfg.max_stop_cycles)
        {
            if !self.st.at_rest {
                shared.events.push(
                    LogEvent::StopIncomplete {
                        cycles: self.st.stop_cycles,
                    },
                    &c.log_drops,
                );
            }
            return false;
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::counters::Counters;
    use crate::events::EventQueue;
    use core::sync::atomic::AtomicBool;
    use crossbeam::queue::ArrayQueue;
    use motiongen_ipc::SetpointMode;

    const MS: u64 = 1_000_000;
    const TIMEOUT: u64 = 50 * MS;
    const A: PublisherKey = PublisherKey(0xa);
    const B: PublisherKey = PublisherKey(0xb);

    /// The setpoints buffered for one cycle, oldest first.
    struct Fake(Vec<(PublisherKey, TaskSetpoint)>);

    impl SetpointSource for Fake {
        fn try_next(&mut self) -> Result<Option<(PublisherKey, TaskSetpoint)>, ()> {
            Ok((!self.0.is_empty()).then(|| self.0.remove(0)))
        }
    }

    fn shared() -> Shared {
        Shared {
            counters: Counters::default(),
            events: EventQueue::new(1024),
            commands: ArrayQueue::new(4),
            stop: AtomicBool::new(false),
            telemetry_stop: AtomicBool::new(false),
            jobs_in: ArrayQueue::new(4),
            jobs_out: ArrayQueue::new(4),
            status_barrier: Default::default(),
        }
    }

    fn sp(seq: u64) -> TaskSetpoint {
        TaskSetpoint::new(seq, 0, SetpointMode::Track, [0.0; 5], [0.0; 5], [0.0; 5])
    }

    #[test]
    fn silence_after_a_hold_is_not_stale_it_releases_the_lock_and_carries_the_command_on() {
        let sh = shared();
        let mut st = LoopState::new();
        let mut src = Fake(vec![(
            A,
            TaskSetpoint::new(7, 0, SetpointMode::Hold, [0.0; 5], [0.0; 5], [0.0; 5]),
        )]);
        let newest = drain(&mut src, &mut st, &sh, 0, |_| {});
        assert_eq!(
            accept_or_stale(&mut st, &sh, newest, 0, 0, TIMEOUT).map(|s| s.sequence),
            Some(7)
        );
        assert_eq!((st.state, st.stream_id), (DaemonState::Tracking, 1));
        let mut k = 1;
        while st.state == DaemonState::Tracking {
            assert_eq!(cycle(&mut st, &sh, k, &[]), None);
            k += 1;
        }
        assert_eq!(k, 52, "released once more than the timeout passed");
        assert_eq!(st.state, DaemonState::Idle);
        assert!(st.finishing && st.owner.is_none() && st.floor == 0);
        assert_eq!(sh.counters.stale_events.load(Relaxed), 0);
        assert!(events(&sh).contains(&LogEvent::ClientSilent {
            cycle: 51,
            last_sequence: 7,
            foreign_ignored: 0,
        }));
        // Another publisher, from sequence 1: a new stream.
        assert_eq!(cycle(&mut st, &sh, k, &[(B, 1)]), Some(1));
        assert_eq!(
            (st.state, st.stream_id, st.finishing),
            (DaemonState::Tracking, 2, false)
        );
    }

    #[test]
    fn unknown_flags_or_reserved_bits_are_rejected_as_mode_errors() {
        let mut a = sp(1);
        a.flags = 2;
        assert_eq!(validate(&a, 0), Err(RejectReason::Mode));
        let mut b = sp(1);
        b.reserved = 1;
        assert_eq!(validate(&b, 0), Err(RejectReason::Mode));
        assert_eq!(validate(&sp(1).end_of_stream(), 0), Ok(()));
    }

    /// One cycle's intake at `ms`: the sequence of the accepted setpoint, if any.
    fn cycle(
        st: &mut LoopState,
        sh: &Shared,
        ms: u64,
        msgs: &[(PublisherKey, u64)],
    ) -> Option<u64> {
        sh.counters.heartbeat.store(ms, Relaxed);
        let mut src = Fake(msgs.iter().map(|&(k, s)| (k, sp(s))).collect());
        let newest = drain(&mut src, st, sh, ms * MS, |_| {});
        accept_or_stale(st, sh, newest, ms, ms * MS, TIMEOUT).map(|s| s.sequence)
    }

    fn events(sh: &Shared) -> Vec<LogEvent> {
        core::iter::from_fn(|| sh.events.pop()).collect()
    }

    #[test]
    fn a_second_publisher_is_ignored_while_the_first_streams_then_takes_over_after_stale() {
        let sh = shared();
        let mut st = LoopState::new();
        // A streams 1.., B 1_000_000.. in the same cycles: A's first setpoint locks the loop.
        for k in 0..100 {
            let got = cycle(&mut st, &sh, k, &[(A, 1 + k), (B, 1_000_000 + k)]);
            assert_eq!(got, Some(1 + k), "cycle {k}");
        }
        // B alone, with higher sequences, while A is live: still ignored.
        for k in 100..120 {
            assert_eq!(cycle(&mut st, &sh, k, &[(B, 1_000_000 + k)]), None);
            assert_eq!(st.state, DaemonState::Tracking);
        }
        let c = &sh.counters;
        assert_eq!(c.rejected_publisher.load(Relaxed), 120);
        assert_eq!(c.rejected_sequence.load(Relaxed), 0);
        assert_eq!(c.setpoints_accepted.load(Relaxed), 100);
        // Exactly one foreign-publisher event for the episode.
        let ev = events(&sh);
        let foreign: Vec<_> = ev
            .iter()
            .filter(|e| matches!(e, LogEvent::ForeignPublisher { .. }))
            .collect();
        assert_eq!(
            foreign,
            [&LogEvent::ForeignPublisher {
                cycle: 0,
                publisher: B.0,
                owner: A.0,
                sequence: 1_000_000,
                suppressed: 0,
            }]
        );
        // A's last accept was at 99 ms: stale once more than 50 ms passed (150 ms), which
        // releases the lock...
        let mut k = 120;
        while st.state == DaemonState::Tracking {
            assert_eq!(cycle(&mut st, &sh, k, &[(B, 1_000_000 + k)]), None);
            k += 1;
        }
        assert_eq!(k, 151);
        assert_eq!(st.state, DaemonState::Stale);
        let ev = events(&sh);
        assert!(ev.contains(&LogEvent::StreamStale {
            cycle: 150,
            last_sequence: 100,
            foreign_ignored: 151,
        }));
        // ... and B's next setpoint takes over; now A is the foreign one.
        assert_eq!(cycle(&mut st, &sh, 151, &[(B, 2_000_000)]), Some(2_000_000));
        assert_eq!(st.owner, Some(B));
        // A's episode starts 152 ms after B's was logged: held back by the 1 s rate limit,
        // then logged once, with the held-back count.
        for k in 152..1_500 {
            let got = cycle(&mut st, &sh, k, &[(B, 2_000_000 + k), (A, 101 + k)]);
            assert_eq!(got, Some(2_000_000 + k));
        }
        assert_eq!(c.rejected_publisher.load(Relaxed), 151 + 1_348);
        let foreign: Vec<_> = events(&sh)
            .into_iter()
            .filter(|e| matches!(e, LogEvent::ForeignPublisher { .. }))
            .collect();
        assert_eq!(
            foreign,
            [LogEvent::ForeignPublisher {
                cycle: 1_000,
                publisher: A.0,
                owner: B.0,
                sequence: 1_101,
                suppressed: 848,
            }]
        );
    }

    #[test]
    fn without_a_live_stream_the_first_valid_setpoint_of_a_drain_picks_the_publisher() {
        let sh = shared();
        let mut st = LoopState::new();
        // B's invalid setpoint does not lock; A's valid one does; B's later one is foreign.
        let mut bad = sp(5);
        bad.mode = 0;
        let mut src = Fake(vec![(B, bad), (A, sp(3)), (B, sp(9)), (A, sp(4))]);
        let newest = drain(&mut src, &mut st, &sh, 0, |_| {});
        assert_eq!(newest.map(|n| (n.0, n.1.sequence)), Some((A, 4)));
        let c = &sh.counters;
        assert_eq!(c.rejected_mode.load(Relaxed), 1);
        assert_eq!(c.rejected_publisher.load(Relaxed), 1);
        assert_eq!(c.setpoints_superseded.load(Relaxed), 1);
    }

    /// A world for the real [`run`] on a [`crate::clock::SimClock`]: one setpoint per period,
    /// wake-up delays per cycle, shutdown after `until` cycles; records the commands.
    struct World<'a> {
        sh: &'a Shared,
        inbox: &'a core::cell::RefCell<Vec<(PublisherKey, TaskSetpoint)>>,
        sleeps: u64,
        late_ns: fn(u64) -> u64,
        until: u64,
        cmds: Vec<JointCommand>,
    }

    impl crate::clock::SimWorld for World<'_> {
        fn sleep(&mut self, _now: u64, deadline: u64) -> u64 {
            while let Some(s) = self.sh.commands.pop() {
                self.cmds.push(s.cmd);
            }
            self.sleeps += 1;
            self.inbox.borrow_mut().push((A, sp(self.sleeps)));
            if self.sleeps == self.until {
                self.sh.stop.store(true, Relaxed);
            }
            deadline + (self.late_ns)(self.sleeps)
        }
    }

    struct Inbox<'a>(&'a core::cell::RefCell<Vec<(PublisherKey, TaskSetpoint)>>);

    impl SetpointSource for Inbox<'_> {
        fn try_next(&mut self) -> Result<Option<(PublisherKey, TaskSetpoint)>, ()> {
            let mut v = self.0.borrow_mut();
            Ok((!v.is_empty()).then(|| v.remove(0)))
        }
    }

    /// Steps; a compute stall of 1.5 periods (simulated time) in step 20.
    struct Ctl<'a> {
        time: &'a core::cell::Cell<u64>,
        steps: u64,
    }

    impl CycleController for Ctl<'_> {
        fn step(&mut self, _: Option<&TaskSetpoint>, _: &CycleInfo, _: &mut JointCommand) -> u32 {
            self.steps += 1;
            if self.steps == 20 {
                self.time.set(self.time.get() + 3 * MS / 2);
            }
            0
        }
        fn controlled_stop(&mut self, _: &CycleInfo, _: &mut JointCommand) -> crate::StopStatus {
            crate::StopStatus {
                at_rest: true,
                code: 0,
            }
        }
    }

    #[test]
    fn skipped_and_late_periods_are_deadline_misses_in_the_real_loop_on_a_simulated_clock() {
        for policy in [
            crate::config::OverrunPolicy::Skip,
            crate::config::OverrunPolicy::CatchUp { max_cycles: 2 },
        ] {
            let mut sh = shared();
            sh.commands = ArrayQueue::new(16);
            let inbox = core::cell::RefCell::new(Vec::new());
            let time = core::cell::Cell::new(5_000 * MS);
            // Wake-ups: on time, except 3.5 periods late for period 9 and 0.3 late for
            // period 39 (late, but done inside its period: no miss); step 20 computes 1.5
            // periods (a compute overrun).
            let world = World {
                sh: &sh,
                inbox: &inbox,
                sleeps: 0,
                late_ns: |k| match k {
                    10 => 7 * MS / 2,
                    40 => 3 * MS / 10,
                    _ => 0,
                },
                until: 100,
                cmds: Vec::new(),
            };
            let mut clock = crate::clock::SimClock::new(&time, world);
            let mut ctl = Ctl {
                time: &time,
                steps: 0,
            };
            let cfg = LoopConfig {
                period_ns: MS,
                setpoint_timeout_ns: TIMEOUT,
                wakeup_budget_ns: MS / 2,
                overrun_policy: policy,
                ..crate::DaemonConfig::default().loop_
            };
            run(
                &mut ctl,
                &mut Inbox(&inbox),
                &mut clock,
                &sh,
                &cfg,
                &std::thread::current(),
            );
            let s = sh.counters.snapshot(0);
            println!("{policy:?}: {s:?}");
            assert_eq!(
                s.deadline_misses,
                s.overruns_wakeup + s.overruns_compute + s.skipped_periods
            );
            assert_eq!(s.cycles, s.steps + s.skipped_periods);
            assert_eq!(s.overruns_compute, 1, "the stalled step");
            match policy {
                crate::config::OverrunPolicy::Skip => {
                    // Periods 10..=12 skipped; period 13 runs 0.5 late, inside its period.
                    assert_eq!(s.skipped_periods, 3);
                    assert_eq!(s.overruns_wakeup, 0);
                    assert_eq!(s.catch_up_cycles, 0);
                }
                crate::config::OverrunPolicy::CatchUp { .. } => {
                    // One skipped beyond the cap, two late periods back-to-back.
                    assert_eq!(s.skipped_periods, 1);
                    assert_eq!(s.catch_up_cycles, 2);
                    assert_eq!(s.overruns_wakeup, 2);
                }
            }
            assert_eq!(s.deadline_misses, 4, "3 + 1 and 1 + 2 + 1");
            // Every command was enqueued and popped by the world, in sequence; the cycle index
            // jumps by the skipped periods.
            let cmds = &clock.world.cmds;
            assert!(cmds.windows(2).all(|w| w[1].sequence == w[0].sequence + 1));
            let jumps: u64 = cmds.windows(2).map(|w| w[1].cycle - w[0].cycle - 1).sum();
            assert!(jumps <= s.skipped_periods);
        }
    }
}
