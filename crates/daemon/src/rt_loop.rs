//! The loop thread's steady state: sleep to the absolute release time, drain the setpoint
//! subscriber, run one controller step, hand the command to the publisher, count.
//!
//! Everything here runs on the real-time thread after start-up, so nothing here may allocate,
//! lock a mutex shared with another thread, log, print or do I/O (DESIGN.md §6; proven by
//! `tests/no_alloc.rs`). Cross-thread traffic is limited to single-writer atomics
//! ([`crate::counters`]), two bounded lock-free queues (commands out, log events out) and one
//! `Thread::unpark` per cycle to wake the publisher. Every loop inside is bounded.

use crate::clock::{monotonic_ns, sleep_until_ns};
use crate::config::LoopConfig;
use crate::controller::{CycleController, CycleInfo};
use crate::counters::{add, bump};
use crate::events::{LogEvent, OverrunCause, RateLimiter, RejectReason};
use crate::schedule::Schedule;
use crate::Shared;
use core::sync::atomic::Ordering::{Relaxed, Release};
use motiongen_ipc::{qos, DaemonState, JointCommand, TaskSetpoint, ABI_VERSION};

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

/// Where setpoints come from: non-blocking, newest-last. Implemented for the iceoryx2
/// subscriber; tests may substitute their own.
pub trait SetpointSource {
    /// The next buffered setpoint, `Ok(None)` if there is none, `Err(())` on a receive error.
    #[allow(clippy::result_unit_err)]
    fn try_next(&mut self) -> Result<Option<TaskSetpoint>, ()>;
}

impl SetpointSource
    for iceoryx2::port::subscriber::Subscriber<iceoryx2::prelude::ipc::Service, TaskSetpoint, ()>
{
    #[inline]
    fn try_next(&mut self) -> Result<Option<TaskSetpoint>, ()> {
        match self.receive() {
            Ok(Some(sample)) => Ok(Some(*sample.payload())),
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
    if sp.mode().is_none() {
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
        }
    }
}

/// Loop-thread state between periods.
pub struct LoopState {
    cmd: JointCommand,
    state: DaemonState,
    /// Highest sequence of the live stream (0 after the stream went stale: a new one may start).
    floor: u64,
    /// Last accepted sequence (reported in commands, never reset).
    last_accepted: u64,
    last_accept_ns: u64,
    cmd_sequence: u64,
    stop_cycles: u64,
    at_rest: bool,
    last_status: u32,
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
            last_accepted: 0,
            last_accept_ns: 0,
            cmd_sequence: 0,
            stop_cycles: 0,
            at_rest: false,
            last_status: 0,
            limits: Limiters::new(),
        }
    }
}

/// Take every buffered setpoint (bounded by [`MAX_DRAIN`]) and return the newest valid one.
fn drain<S: SetpointSource>(
    src: &mut S,
    st: &mut LoopState,
    shared: &Shared,
    now_ns: u64,
) -> Option<TaskSetpoint> {
    let c = &shared.counters;
    let mut newest: Option<TaskSetpoint> = None;
    for _ in 0..MAX_DRAIN {
        let sp = match src.try_next() {
            Ok(Some(sp)) => sp,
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
        let floor = newest.map_or(st.floor, |n| n.sequence);
        match validate(&sp, floor) {
            Ok(()) => {
                if newest.is_some() {
                    bump(&c.setpoints_superseded);
                }
                newest = Some(sp);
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

/// Run periods until a requested shutdown has brought the controller to rest (or
/// `max_stop_cycles` have passed). `publisher` is woken after every enqueued command.
pub fn run<C: CycleController, S: SetpointSource>(
    ctl: &mut C,
    src: &mut S,
    shared: &Shared,
    cfg: &LoopConfig,
    publisher: &std::thread::Thread,
) {
    let c = &shared.counters;
    let mut st = LoopState::new();
    let mut sched = Schedule::new(
        monotonic_ns() + cfg.period_ns,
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
    loop {
        sleep_until_ns(sched.next_release_ns());
        let wake_ns = monotonic_ns();
        let w = sched.on_wake(wake_ns);
        if w.skipped > 0 {
            add(&c.skipped_periods, w.skipped);
            if let Some(suppressed) = st.limits.skip.allow(wake_ns) {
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

        let newest = drain(src, &mut st, shared, wake_ns);

        // State transitions.
        if st.state != DaemonState::ShuttingDown && shared.stop.load(Relaxed) {
            st.state = DaemonState::ShuttingDown;
            st.stop_cycles = 0;
            shared
                .events
                .push(LogEvent::ShutdownRequested { cycle: w.cycle }, &c.log_drops);
        }
        let mut accepted = None;
        if st.state != DaemonState::ShuttingDown {
            if let Some(sp) = newest {
                st.floor = sp.sequence;
                st.last_accepted = sp.sequence;
                st.last_accept_ns = wake_ns;
                bump(&c.setpoints_accepted);
                c.last_setpoint_sequence.store(sp.sequence, Relaxed);
                if st.state != DaemonState::Tracking {
                    st.state = DaemonState::Tracking;
                    shared.events.push(
                        LogEvent::StreamActive {
                            cycle: w.cycle,
                            sequence: sp.sequence,
                        },
                        &c.log_drops,
                    );
                }
                accepted = Some(sp);
            } else if st.state == DaemonState::Tracking
                && wake_ns.saturating_sub(st.last_accept_ns) > cfg.setpoint_timeout_ns
            {
                st.state = DaemonState::Stale;
                st.floor = 0;
                bump(&c.stale_events);
                shared.events.push(
                    LogEvent::StreamStale {
                        cycle: w.cycle,
                        last_sequence: st.last_accepted,
                    },
                    &c.log_drops,
                );
            }
        }

        // One bounded controller call.
        let info = CycleInfo {
            cycle: w.cycle,
            release_ns: w.release_ns,
            period_ns: cfg.period_ns,
        };
        let code = if st.state == DaemonState::Tracking {
            st.at_rest = false;
            ctl.step(accepted.as_ref(), &info, &mut st.cmd)
        } else {
            let s = ctl.controlled_stop(&info, &mut st.cmd);
            if s.at_rest && !st.at_rest {
                shared
                    .events
                    .push(LogEvent::AtRest { cycle: w.cycle }, &c.log_drops);
            }
            st.at_rest = s.at_rest;
            s.code
        };
        if st.state == DaemonState::ShuttingDown {
            st.stop_cycles += 1;
        }
        let end_ns = monotonic_ns();
        let compute_ns = end_ns.saturating_sub(wake_ns);

        // Header, hand-off, wake the publisher.
        st.cmd_sequence += 1;
        let cmd = &mut st.cmd;
        cmd.abi_version = ABI_VERSION;
        cmd.status = code;
        cmd.sequence = st.cmd_sequence;
        cmd.cycle = w.cycle;
        cmd.setpoint_sequence = st.last_accepted;
        cmd.timestamp_ns = w.release_ns;
        cmd.daemon_state = st.state as u32;
        cmd.compute_ns = compute_ns.min(u32::MAX as u64) as u32;
        cmd.wakeup_ns = w.wakeup_latency_ns.min(u32::MAX as u64) as u32;
        let stamped = Stamped {
            cmd: *cmd,
            enqueued_ns: end_ns,
        };
        if shared.commands.push(stamped).is_err() {
            bump(&c.command_drops);
            if st.limits.drop.allow(end_ns).is_some() {
                shared.events.push(
                    LogEvent::CommandDropped {
                        sequence: st.cmd_sequence,
                    },
                    &c.log_drops,
                );
            }
        }
        publisher.unpark();

        // Deadline accounting.
        if end_ns > w.deadline_ns {
            let cause = if w.wakeup_latency_ns > cfg.wakeup_budget_ns {
                bump(&c.overruns_wakeup);
                OverrunCause::WakeUp
            } else {
                bump(&c.overruns_compute);
                OverrunCause::Compute
            };
            if let Some(suppressed) = st.limits.overrun.allow(end_ns) {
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
        c.last_command_sequence.store(st.cmd_sequence, Relaxed);
        c.controller_status.store(code, Relaxed);
        c.state.store(st.state as u32, Relaxed);
        if code != st.last_status {
            st.last_status = code;
            shared.events.push(
                LogEvent::ControllerStatus {
                    cycle: w.cycle,
                    code,
                },
                &c.log_drops,
            );
        }

        if st.state == DaemonState::ShuttingDown
            && (st.at_rest || st.stop_cycles >= cfg.max_stop_cycles)
        {
            if !st.at_rest {
                shared.events.push(
                    LogEvent::StopIncomplete {
                        cycles: st.stop_cycles,
                    },
                    &c.log_drops,
                );
            }
            break;
        }
    }
    c.state.store(DaemonState::Stopped as u32, Release);
}
