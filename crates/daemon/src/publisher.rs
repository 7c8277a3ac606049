//! The command publisher thread: pops finished commands from the hand-off queue and publishes
//! them with iceoryx2's `loan_uninit → write_payload → send`.
//!
//! Why a separate thread: in iceoryx2 0.10 every `loan_uninit()` (and so every `send_copy`)
//! heap-allocates the sample's shared state (an `Rc`, 48 bytes, measured by
//! `tests/loan_alloc.rs`), which the loop thread may not do. This thread may allocate; it never
//! blocks the loop: the queue is bounded and lock-free, the loop only pushes and unparks it, and
//! the services use safe overflow so `send` never waits for a slow subscriber.
//! The price is the hand-off latency (enqueue → sent), recorded per command in the `handoff`
//! histogram and reported in every status record.

use crate::clock::monotonic_ns;
use crate::counters::bump;
use crate::Shared;
use core::sync::atomic::Ordering::Acquire;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::ipc;
use motiongen_ipc::JointCommand;
use std::time::Duration;

/// The typed command publisher.
pub type CommandPublisher = Publisher<ipc::Service, JointCommand, ()>;

/// Publish everything queued; returns how many commands were taken.
pub fn publish_pending(publisher: &CommandPublisher, shared: &Shared) -> usize {
    let c = &shared.counters;
    let mut n = 0;
    while let Some(s) = shared.commands.pop() {
        let sent = match publisher.loan_uninit() {
            Ok(sample) => sample.write_payload(s.cmd).send().is_ok(),
            Err(_) => false,
        };
        bump(if sent {
            &c.commands_published
        } else {
            &c.publish_errors
        });
        c.handoff
            .record(monotonic_ns().saturating_sub(s.enqueued_ns));
        n += 1;
    }
    n
}

/// Thread body: publish on every unpark until the loop is done and the queue is empty; one
/// `publisher_beat` per pass (the supervisor's heartbeat).
pub fn run(publisher: &CommandPublisher, shared: &Shared) {
    loop {
        // Read `loop_done` before draining: every command pushed before it was set is drained.
        let done = shared.counters.loop_done.load(Acquire);
        #[cfg(feature = "fault-injection")]
        if crate::fault::hit(crate::ThreadKind::Publisher, monotonic_ns()) {
            return;
        }
        publish_pending(publisher, shared);
        bump(&shared.counters.publisher_beat);
        if done {
            return;
        }
        // The loop unparks us after every push; the timeout is only a safety net.
        std::thread::park_timeout(Duration::from_millis(20));
    }
}
