//! The telemetry thread: turns the loop's log events into `tracing` lines and publishes the
//! status record at the configured rate, and once more, final, at shutdown.
//!
//! Not real-time: it may allocate, format and block on the log sink; the loop never waits for
//! it (a full event queue only costs counted drops).

use crate::clock::monotonic_ns;
use crate::events::emit;
use crate::Shared;
use core::sync::atomic::Ordering::Acquire;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::ipc;
use motiongen_ipc::{DaemonState, DaemonStatus};
use std::time::Duration;

/// The typed status publisher.
pub type StatusPublisher = Publisher<ipc::Service, DaemonStatus, ()>;

/// Longest sleep between two drains of the event queue.
const TICK: Duration = Duration::from_millis(10);

/// Thread body; returns the final status once `shared.telemetry_stop` is set.
pub fn run(publisher: &StatusPublisher, shared: &Shared, status_period: Duration) -> DaemonStatus {
    let period_ns = status_period.as_nanos() as u64;
    let mut sequence = 0u64;
    let mut next_ns = monotonic_ns();
    loop {
        let last = shared.telemetry_stop.load(Acquire);
        while let Some(ev) = shared.events.pop() {
            emit(&ev);
        }
        let now = monotonic_ns();
        if last || now >= next_ns {
            sequence += 1;
            let mut s = shared.counters.snapshot(now);
            s.sequence = sequence;
            if last {
                s.state = DaemonState::Stopped as u32;
            }
            if publisher.send_copy(s).is_err() {
                tracing::warn!("status publish failed");
            }
            next_ns = now + period_ns;
            if last {
                return s;
            }
        }
        std::thread::sleep(TICK.min(status_period));
    }
}
