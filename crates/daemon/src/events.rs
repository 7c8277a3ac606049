//! Fixed-size log events: the only way the loop thread "logs".
//!
//! The loop pushes [`LogEvent`]s (small `Copy` values) into a bounded, preallocated crossbeam
//! `ArrayQueue`; the telemetry thread pops them and turns them into `tracing` lines
//! ([`emit`]). A full queue drops the event and counts it (`log_drops`): the loop never waits,
//! formats or allocates for logging. Frequent events are rate-limited at the source
//! ([`RateLimiter`], [`TokenBucket`]), their exact totals are in the counters.
//!
//! **On record** (issue 25 item 8): every job transition the loop sees — started, running,
//! pausing, paused, done, aborted, failed, with the job's result — is one event
//! ([`LogEvent::JobStarted`], [`LogEvent::JobState`]); every controlled stop the loop begins
//! names its cause in the line's `cause` field (`stream_stale`, `shutdown`; a job's abort or
//! failure in its `JobState` line); the controller's status changes carry the code's name.

use crate::counters::bump;
use core::sync::atomic::AtomicU64;
use crossbeam::queue::ArrayQueue;

/// Why a setpoint was ignored.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RejectReason {
    /// `abi_version` differs from the daemon's.
    AbiVersion,
    /// `sequence` not greater than the last accepted (or a newer one in the same cycle).
    Sequence,
    /// Unknown `mode` code.
    Mode,
    /// NaN or infinity in y, ẏ or ÿ.
    NonFinite,
}

/// What made a step end after its deadline.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OverrunCause {
    /// The thread woke later than the configured wake-up budget.
    WakeUp,
    /// Wake-up was on time; the step itself took too long.
    Compute,
}

/// One log event from the loop thread.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LogEvent {
    /// The loop entered its first period.
    LoopStarted {
        /// Period, ns.
        period_ns: u64,
    },
    /// A step ended after its deadline.
    Overrun {
        /// Period index.
        cycle: u64,
        /// Attributed cause.
        cause: OverrunCause,
        /// Wake-up latency, ns.
        wakeup_ns: u64,
        /// Compute time, ns.
        compute_ns: u64,
        /// Overruns not logged since the previous event of this kind.
        suppressed: u64,
    },
    /// The loop fell behind and skipped periods.
    PeriodsSkipped {
        /// Period index resumed at.
        cycle: u64,
        /// Periods skipped.
        count: u64,
        /// Skip events not logged since the previous one.
        suppressed: u64,
    },
    /// A setpoint was ignored.
    SetpointRejected {
        /// Its sequence number.
        sequence: u64,
        /// Why.
        reason: RejectReason,
        /// Rejections not logged since the previous event of this kind.
        suppressed: u64,
    },
    /// First valid setpoint after start, or after the stream went stale.
    StreamActive {
        /// Period index.
        cycle: u64,
        /// Sequence of the setpoint.
        sequence: u64,
    },
    /// No new setpoint within the timeout: controlled stop. Also ends the lock onto the
    /// stream's publisher.
    StreamStale {
        /// Period index.
        cycle: u64,
        /// Last accepted sequence.
        last_sequence: u64,
        /// Setpoints of other publishers ignored while this stream was live.
        foreign_ignored: u64,
    },
    /// The client ended its track stream (end-of-stream flag) and the controller has played it
    /// out: no stale event; the lock onto the publisher is released (ABI 4).
    StreamEnded {
        /// Period index.
        cycle: u64,
        /// Sequence of the last sample.
        last_sequence: u64,
    },
    /// A path job started (ABI 5): the loop runs it until it is done, aborted or failed.
    JobStarted {
        /// Period index.
        cycle: u64,
        /// The job's id.
        job_id: u64,
        /// Job events held back by the rate limit since the previous one.
        suppressed: u64,
    },
    /// The loop's job changed state after its start (running, pausing, paused, done, aborted,
    /// failed; the end states with the job's result code).
    JobState {
        /// Period index.
        cycle: u64,
        /// The job's id.
        job_id: u64,
        /// Its new state.
        state: motiongen_ipc::JobState,
        /// Its result code (`codes::JOB_*`, 0 = none / ok).
        result: u32,
        /// Job events held back by the rate limit since the previous one.
        suppressed: u64,
    },
    /// The last accepted setpoint was a `target`, `hold` or `stop` and the timeout passed
    /// without another: not a fault (those never go stale); the lock onto the publisher is
    /// released and the daemon finishes the command (ABI 4).
    ClientSilent {
        /// Period index.
        cycle: u64,
        /// Last accepted sequence.
        last_sequence: u64,
        /// Setpoints of other publishers ignored while this client held the lock.
        foreign_ignored: u64,
    },
    /// A setpoint from another publisher than the live stream's arrived: it and every further
    /// one from a publisher other than the stream's are ignored and counted
    /// (`rejected_publisher`) until the stream goes stale. Once per foreign publisher and
    /// locked stream; the total ignored is reported by the stream's [`LogEvent::StreamStale`].
    ForeignPublisher {
        /// Period index.
        cycle: u64,
        /// iceoryx2 port id of the ignored publisher.
        publisher: u128,
        /// iceoryx2 port id of the live stream's publisher.
        owner: u128,
        /// Sequence of the first ignored setpoint.
        sequence: u64,
        /// Foreign setpoints whose event was held back by the rate limit since the previous
        /// event of this kind.
        suppressed: u64,
    },
    /// The controller reported rest after a controlled stop.
    AtRest {
        /// Period index.
        cycle: u64,
    },
    /// The controller's status code changed (rate-limited by [`ChangeLimiter`]: the newest
    /// code, at most once per interval).
    ControllerStatus {
        /// Period index.
        cycle: u64,
        /// New code (0 = ok).
        code: u32,
        /// Status changes not logged since the previous event of this kind.
        suppressed: u64,
    },
    /// A termination request reached the loop: controlled stop, then exit.
    ShutdownRequested {
        /// Period index.
        cycle: u64,
    },
    /// The controlled stop did not reach rest within the configured number of cycles.
    StopIncomplete {
        /// Stop cycles executed.
        cycles: u64,
    },
    /// The hand-off queue to the publisher was full; the command was dropped.
    CommandDropped {
        /// Its sequence number.
        sequence: u64,
    },
    /// The setpoint subscriber returned an error.
    ReceiveError {
        /// Period index.
        cycle: u64,
    },
}

/// Bounded queue of log events (see the module docs).
pub struct EventQueue {
    queue: ArrayQueue<LogEvent>,
}

impl EventQueue {
    /// Preallocate room for `capacity` events. Cold path.
    pub fn new(capacity: usize) -> Self {
        Self {
            queue: ArrayQueue::new(capacity.max(1)),
        }
    }

    /// Push without waiting; a full queue counts a drop in `drops`.
    #[inline]
    pub fn push(&self, ev: LogEvent, drops: &AtomicU64) {
        if self.queue.push(ev).is_err() {
            bump(drops);
        }
    }

    /// Pop the oldest event (telemetry side).
    pub fn pop(&self) -> Option<LogEvent> {
        self.queue.pop()
    }
}

/// At most one event per `interval_ns`; counts the ones held back.
#[derive(Clone, Copy, Debug)]
pub struct RateLimiter {
    interval_ns: u64,
    last_ns: Option<u64>,
    suppressed: u64,
}

impl RateLimiter {
    /// A limiter letting one event through per `interval_ns`.
    pub const fn new(interval_ns: u64) -> Self {
        Self {
            interval_ns,
            last_ns: None,
            suppressed: 0,
        }
    }

    /// `Some(suppressed_since_last)` if an event may be emitted at `now_ns`.
    #[inline]
    pub fn allow(&mut self, now_ns: u64) -> Option<u64> {
        match self.last_ns {
            Some(t) if now_ns.saturating_sub(t) < self.interval_ns => {
                self.suppressed += 1;
                None
            }
            _ => {
                self.last_ns = Some(now_ns);
                let s = self.suppressed;
                self.suppressed = 0;
                Some(s)
            }
        }
    }
}

/// A token bucket: bursts of up to `burst` events pass at once, then `per_s` per second on
/// average; the ones held back are counted and handed to the next event let through. `Copy`,
/// no allocation: usable on the loop thread.
#[derive(Clone, Copy, Debug)]
pub struct TokenBucket {
    burst: f64,
    per_ns: f64,
    tokens: f64,
    last_ns: Option<u64>,
    suppressed: u64,
}

impl TokenBucket {
    /// Full: `burst` events may pass at once; refilled at `per_s`.
    pub const fn new(burst: u32, per_s: f64) -> Self {
        Self {
            burst: burst as f64,
            per_ns: per_s * 1e-9,
            tokens: burst as f64,
            last_ns: None,
            suppressed: 0,
        }
    }

    /// `Some(suppressed_since_last)` if an event may pass at `now_ns`, else `None` (counted).
    #[inline]
    pub fn allow(&mut self, now_ns: u64) -> Option<u64> {
        if let Some(t) = self.last_ns {
            let dt = now_ns.saturating_sub(t) as f64;
            self.tokens = (self.tokens + dt * self.per_ns).min(self.burst);
        }
        self.last_ns = Some(now_ns);
        if self.tokens >= 1.0 {
            self.tokens -= 1.0;
            let s = self.suppressed;
            self.suppressed = 0;
            Some(s)
        } else {
            self.suppressed += 1;
            None
        }
    }

    /// Events held back since the last one let through.
    pub fn pending(&self) -> u64 {
        self.suppressed
    }

    /// Take the held-back count (after reporting it in a summary line).
    pub fn take_pending(&mut self) -> u64 {
        core::mem::take(&mut self.suppressed)
    }
}

/// Reports changes of a code (the controller status) at most once per `interval_ns`, always
/// ending on the newest value: a change inside the interval is held back and counted; once the
/// interval has passed, the code in force then is reported (if it differs from the last one
/// reported) with the number of changes held back. A code that flips and flips back inside the
/// interval produces no line, only counts.
#[derive(Clone, Copy, Debug)]
pub struct ChangeLimiter {
    interval_ns: u64,
    last_ns: Option<u64>,
    logged: u32,
    current: u32,
    changes: u64,
}

impl ChangeLimiter {
    /// Nothing reported yet; `initial` is the code that needs no report.
    pub const fn new(interval_ns: u64, initial: u32) -> Self {
        Self {
            interval_ns,
            last_ns: None,
            logged: initial,
            current: initial,
            changes: 0,
        }
    }

    /// Feed the code of this cycle; `Some(suppressed)` if the change to `code` is to be
    /// reported now (`suppressed`: changes held back since the previous report).
    #[inline]
    pub fn update(&mut self, code: u32, now_ns: u64) -> Option<u64> {
        if code != self.current {
            self.current = code;
            self.changes += 1;
        }
        if self.current == self.logged {
            return None;
        }
        match self.last_ns {
            Some(t) if now_ns.saturating_sub(t) < self.interval_ns => None,
            _ => {
                self.last_ns = Some(now_ns);
                self.logged = self.current;
                let s = self.changes.saturating_sub(1);
                self.changes = 0;
                Some(s)
            }
        }
    }
}

/// Turn one event into a `tracing` line (telemetry thread only).
pub fn emit(ev: &LogEvent) {
    match *ev {
        LogEvent::LoopStarted { period_ns } => {
            tracing::info!(period_ns, "loop running")
        }
        LogEvent::Overrun {
            cycle,
            cause,
            wakeup_ns,
            compute_ns,
            suppressed,
        } => tracing::warn!(
            cycle,
            ?cause,
            wakeup_ns,
            compute_ns,
            suppressed,
            "deadline overrun"
        ),
        LogEvent::PeriodsSkipped {
            cycle,
            count,
            suppressed,
        } => tracing::warn!(
            cycle,
            count,
            suppressed,
            "loop fell behind, periods skipped"
        ),
        LogEvent::SetpointRejected {
            sequence,
            reason,
            suppressed,
        } => tracing::warn!(sequence, ?reason, suppressed, "setpoint ignored"),
        LogEvent::StreamActive { cycle, sequence } => {
            tracing::info!(cycle, sequence, "setpoint stream active")
        }
        LogEvent::StreamStale {
            cycle,
            last_sequence,
            foreign_ignored,
        } => tracing::warn!(
            cycle,
            last_sequence,
            foreign_ignored,
            cause = "stream_stale",
            "setpoint stream stale: controlled stop"
        ),
        LogEvent::StreamEnded {
            cycle,
            last_sequence,
        } => tracing::info!(cycle, last_sequence, "setpoint stream ended by the client"),
        LogEvent::JobStarted {
            cycle,
            job_id,
            suppressed,
        } => tracing::info!(cycle, job_id, suppressed, "path job started"),
        LogEvent::JobState {
            cycle,
            job_id,
            state,
            result,
            suppressed,
        } => {
            let (state, result_name) = (state.name(), motiongen_ipc::codes::job_name(result));
            match state {
                "failed" => tracing::error!(
                    cycle,
                    job_id,
                    state,
                    result,
                    result_name,
                    cause = "job_failed",
                    suppressed,
                    "path job failed: controlled stop"
                ),
                "aborted" => tracing::warn!(
                    cycle,
                    job_id,
                    state,
                    result,
                    result_name,
                    cause = "job_aborted",
                    suppressed,
                    "path job aborted: controlled stop"
                ),
                "done" => tracing::info!(
                    cycle,
                    job_id,
                    state,
                    result,
                    result_name,
                    suppressed,
                    "path job done"
                ),
                _ => tracing::info!(cycle, job_id, state, suppressed, "path job {state}"),
            }
        }
        LogEvent::ClientSilent {
            cycle,
            last_sequence,
            foreign_ignored,
        } => tracing::info!(
            cycle,
            last_sequence,
            foreign_ignored,
            "client silent after a target/hold/stop: publisher lock released, command carried on"
        ),
        LogEvent::ForeignPublisher {
            cycle,
            publisher,
            owner,
            sequence,
            suppressed,
        } => tracing::warn!(
            cycle,
            publisher = %format_args!("{publisher:x}"),
            owner = %format_args!("{owner:x}"),
            sequence,
            suppressed,
            "second setpoint publisher ignored while another one streams (counted in rejected_publisher until the stream goes stale)"
        ),
        LogEvent::AtRest { cycle } => tracing::info!(cycle, "at rest, holding"),
        LogEvent::ControllerStatus {
            cycle,
            code,
            suppressed,
        } => {
            let name = motiongen_ipc::codes::describe(code).map_or("unknown", |c| c.name);
            if code == 0 {
                tracing::info!(cycle, code, name, suppressed, "controller status ok")
            } else {
                tracing::warn!(cycle, code, name, suppressed, "controller status changed")
            }
        }
        LogEvent::ShutdownRequested { cycle } => {
            tracing::info!(
                cycle,
                cause = "shutdown",
                "termination requested: controlled stop"
            )
        }
        LogEvent::StopIncomplete { cycles } => tracing::error!(
            cycles,
            "controlled stop did not reach rest within the configured cycles"
        ),
        LogEvent::CommandDropped { sequence } => {
            tracing::warn!(sequence, "hand-off queue full: command dropped")
        }
        LogEvent::ReceiveError { cycle } => {
            tracing::warn!(cycle, "setpoint subscriber receive error")
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn a_token_bucket_passes_its_burst_then_its_rate_and_counts_the_rest() {
        let mut b = TokenBucket::new(5, 10.0);
        // 10 kHz for 2 s: 5 at once, then one every 100 ms (t = 0.1 … 1.9 s).
        let mut passed = Vec::new();
        for k in 0..20_000u64 {
            if let Some(s) = b.allow(k * MS / 10) {
                passed.push((k, s));
            }
        }
        assert_eq!(passed.len(), 5 + 19, "{passed:?}");
        assert!(passed[5..].iter().all(|p| p.0 % 1000 == 0));
        assert!(passed[..5].iter().all(|p| p.1 == 0));
        let total: u64 = passed.iter().map(|p| p.1).sum::<u64>() + b.pending();
        assert_eq!(total + passed.len() as u64, 20_000);
        let held = b.pending();
        assert!(held > 0);
        assert_eq!((b.take_pending(), b.pending()), (held, 0));
    }

    #[test]
    fn status_changes_alternating_every_few_cycles_give_one_line_per_second_ending_on_the_newest() {
        // A client streaming rejected setpoints: the code alternates 0 / 6 every 3 cycles for
        // 3 s at 1 kHz, then stays 6.
        let mut lim = ChangeLimiter::new(1_000 * MS, 0);
        let mut lines = Vec::new();
        let (mut changes, mut since_line, mut prev) = (0u64, 0u64, 0u32);
        for k in 0..4_000u64 {
            let code = if k < 3_000 && (k / 3) % 2 == 0 { 0 } else { 6 };
            if code != prev {
                changes += 1;
                since_line += 1;
                prev = code;
            }
            if let Some(suppressed) = lim.update(code, k * MS) {
                // Every change since the previous line is this line or in its count.
                assert_eq!(suppressed + 1, since_line, "cycle {k}");
                since_line = 0;
                lines.push((k, code, suppressed));
            }
        }
        assert_eq!(changes, 999);
        // Without the limiter: 999 lines; with it: one per second, the first one at once.
        assert_eq!(lines.len(), 3, "{lines:?}");
        assert_eq!(lines[0], (3, 6, 0));
        for w in lines.windows(2) {
            assert!(w[1].0 - w[0].0 >= 1_000, "{lines:?}");
        }
        // The log ends on the code in force (6); what came after its line netted to no change.
        assert_eq!(lines.last().unwrap().1, 6);
        assert_eq!(since_line % 2, 0);
    }

    #[test]
    fn a_single_status_change_is_logged_at_once_and_a_flip_back_inside_the_interval_only_counts() {
        let mut lim = ChangeLimiter::new(1_000 * MS, 0);
        assert_eq!(lim.update(0, 0), None);
        assert_eq!(lim.update(4, MS), Some(0));
        assert_eq!(lim.update(4, 2 * MS), None);
        // 4 → 0 → 4 inside the interval: nothing to report (the log already says 4).
        assert_eq!(lim.update(0, 3 * MS), None);
        assert_eq!(lim.update(4, 4 * MS), None);
        assert_eq!(lim.update(4, 2_000 * MS), None);
        // The next real change reports the two held back.
        assert_eq!(lim.update(0, 2_001 * MS), Some(2));
        // A change inside the interval waits for it, then reports the code in force.
        assert_eq!(lim.update(5, 2_002 * MS), None);
        assert_eq!(lim.update(5, 3_000 * MS), None);
        assert_eq!(lim.update(5, 3_001 * MS), Some(0));
    }
}
