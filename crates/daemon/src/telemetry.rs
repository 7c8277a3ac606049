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
use core::sync::atomic::AtomicU64;
use core::sync::atomic::Ordering::{AcqRel, Acquire, Release};
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::ipc;
use iceoryx2::prelude::Node;
use motiongen_ipc::{DaemonState, DaemonStatus, RobotInfo};
use std::sync::OnceLock;
use std::time::Duration;

/// The typed status publisher.
pub type StatusPublisher = Publisher<ipc::Service, DaemonStatus, ()>;

/// The typed robot-info publisher.
pub type RobotInfoPublisher = Publisher<ipc::Service, RobotInfo, ()>;

/// Interval of the dead-node cleanup.
pub const CLEANUP_INTERVAL: Duration = Duration::from_secs(1);

/// Longest sleep between two drains of the event queue.
const TICK: Duration = Duration::from_millis(10);

/// "A status record taken after this point": how the job thread orders its replies after the
/// status record (docs/ABI.md, "Replies and the status record").
///
/// The job thread [`requests`](Self::request) a ticket after the loop's answer (whose queue
/// pop made the loop's counter stores visible to it) and sends its reply only once
/// [`served`](Self::served) says a record with that ticket was published. The telemetry thread
/// reads `wanted` (acquire: it synchronises with the request's release) *before* it takes the
/// snapshot, so that record shows the loop's state after the action, or a later one. The
/// status sample is sent before the reply, so a client that has the reply and then reads the
/// status service finds that record or a newer one (iceoryx2 delivers at send; the status
/// buffer drops its oldest samples, never the newest).
#[derive(Debug, Default)]
pub struct StatusBarrier {
    wanted: AtomicU64,
    served: AtomicU64,
    thread: OnceLock<std::thread::Thread>,
}

impl StatusBarrier {
    /// Ask for a status record taken after this call; wakes the telemetry thread. Returns the
    /// ticket to wait for with [`Self::served`].
    pub fn request(&self) -> u64 {
        let ticket = self.wanted.fetch_add(1, AcqRel) + 1;
        if let Some(t) = self.thread.get() {
            t.unpark();
        }
        ticket
    }

    /// Whether a status record for `ticket` (or a later one) has been published.
    pub fn served(&self, ticket: u64) -> bool {
        self.served.load(Acquire) >= ticket
    }
}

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
    let barrier = &shared.status_barrier;
    let _ = barrier.thread.set(std::thread::current());
    let mut served = 0u64;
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
        // Read before the snapshot (see StatusBarrier).
        let wanted = barrier.wanted.load(Acquire);
        let now = monotonic_ns();
        if last || now >= next_ns || wanted > served {
            sequence += 1;
            let mut s = shared.counters.snapshot(now);
            s.sequence = sequence;
            if last {
                s.state = DaemonState::Stopped as u32;
            }
            if publisher.send_copy(s).is_err() {
                tracing::warn!("status publish failed");
            }
            served = wanted;
            barrier.served.store(wanted, Release);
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
        if barrier.wanted.load(Acquire) == served {
            // Woken early by StatusBarrier::request (or spuriously: the loop re-checks).
            std::thread::park_timeout(TICK.min(status_period));
        }
    }
}
