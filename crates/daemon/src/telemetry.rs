//! The telemetry thread: turns the loop's log events into `tracing` lines and publishes the
//! status record at the configured rate, and once more, final, at shutdown. It also keeps the
//! robot-info service's connections fresh (a late subscriber receives the history sample) and
//! removes dead iceoryx2 nodes' resources every [`CLEANUP_INTERVAL`] (a crashed client's ports
//! would otherwise hold the service's publisher slots).
//!
//! Not real-time: it may allocate, format and block on the log sink; the loop never waits for
//! it (a full event queue only costs counted drops). One `telemetry_beat` per pass (at least
//! every 10 ms): a thread blocked on its log sink stops the watchdog feed
//! ([`crate::supervise`]).

use crate::clock::monotonic_ns;
use crate::Shared;
use core::sync::atomic::Ordering::Acquire;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::ipc;
use iceoryx2::prelude::Node;
use motiongen_ipc::{DaemonState, DaemonStatus, RobotInfo};
use std::time::Duration;

/// The typed status publisher.
pub type StatusPublisher = Publisher<ipc::Service, DaemonStatus, ()>;

/// The typed robot-info publisher.
pub type RobotInfoPublisher = Publisher<ipc::Service, RobotInfo, ()>;

/// Interval of the dead-node cleanup.
pub const CLEANUP_INTERVAL: Duration = Duration::from_secs(1);

/// Longest sleep between two drains of the event queue.
const TICK: Duration = Duration::from_millis(10);

/// Thread body; returns the final status once `shared.telemetry_stop` is set.
pub fn run(
    publisher: &StatusPublisher,
    robot_info: Option<&RobotInfoPublisher>,
    node: &Node<ipc::Service>,
    shared: &Shared,
    status_period: Duration,
) -> DaemonStatus {
    let period_ns = status_period.as_nanos() as u64;
    let mut sequence = 0u64;
    let mut next_ns = monotonic_ns();
    let mut next_cleanup_ns = next_ns;
    loop {
        let last = shared.telemetry_stop.load(Acquire);
        #[cfg(feature = "fault-injection")]
        if crate::fault::hit(crate::ThreadKind::Telemetry, monotonic_ns()) {
            return shared.counters.snapshot(monotonic_ns());
        }
        crate::counters::bump(&shared.counters.telemetry_beat);
        while let Some(ev) = shared.events.pop() {
            crate::events::emit(&ev);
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
            if let Some(p) = robot_info {
                // Hands the history sample to subscribers that connected since.
                let _ = p.update_connections();
            }
            next_ns = now + period_ns;
            if last {
                return s;
            }
        }
        if now >= next_cleanup_ns {
            let c = node.try_cleanup_dead_nodes();
            if c.cleanups > 0 {
                tracing::info!(
                    cleaned = c.cleanups,
                    failed = c.failed_cleanups,
                    "removed iceoryx2 resources of dead nodes"
                );
            }
            next_cleanup_ns = now + CLEANUP_INTERVAL.as_nanos() as u64;
        }
        std::thread::sleep(TICK.min(status_period));
    }
}
