//! Fixed-size log events: the only way the loop thread "logs".
//!
//! The loop pushes [`LogEvent`]s (small `Copy` values) into a bounded, preallocated crossbeam
//! `ArrayQueue`; the telemetry thread pops them and turns them into `tracing` lines
//! ([`emit`]). A full queue drops the event and counts it (`log_drops`): the loop never waits,
//! formats or allocates for logging. Frequent events are rate-limited at the source
//! ([`RateLimiter`]), their exact totals are in the counters.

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
    /// No new setpoint within the timeout: controlled stop.
    StreamStale {
        /// Period index.
        cycle: u64,
        /// Last accepted sequence.
        last_sequence: u64,
    },
    /// The controller reported rest after a controlled stop.
    AtRest {
        /// Period index.
        cycle: u64,
    },
    /// The controller's status code changed.
    ControllerStatus {
        /// Period index.
        cycle: u64,
        /// New code (0 = ok).
        code: u32,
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
        } => tracing::warn!(
            cycle,
            last_sequence,
            "setpoint stream stale: controlled stop"
        ),
        LogEvent::AtRest { cycle } => tracing::info!(cycle, "at rest, holding"),
        LogEvent::ControllerStatus { cycle, code } => {
            if code == 0 {
                tracing::info!(cycle, code, "controller status ok")
            } else {
                tracing::warn!(cycle, code, "controller status changed")
            }
        }
        LogEvent::ShutdownRequested { cycle } => {
            tracing::info!(cycle, "termination requested: controlled stop")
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
