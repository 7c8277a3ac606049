//! Side-by-side cost of the two ways to publish a command from the 1 kHz loop, in one run:
//!
//! - direct: the loop itself calls `loan_uninit → write_payload → send` (allocates 48 B/call);
//! - hand-off (the daemon's design): the loop pushes into the bounded `ArrayQueue` and unparks
//!   the publisher thread, which runs the daemon's own `publisher::run`.
//!
//! Reports, per 1 ms cycle, the loop-side cost of each and the hand-off latency (loop enqueue →
//! `send` returned on the publisher thread). Both services have one subscriber drained by a
//! reader thread. Run: `cargo run --release -p motiongen-daemon --example publish_cost [cycles] [publisher-fifo]`.

use crossbeam::queue::ArrayQueue;
use iceoryx2::prelude::*;
use motiongen_daemon::clock::{monotonic_ns, sleep_until_ns};
use motiongen_daemon::counters::Counters;
use motiongen_daemon::events::EventQueue;
use motiongen_daemon::histogram::{AtomicHistogram, Percentiles};
use motiongen_daemon::rt_loop::Stamped;
use motiongen_daemon::Shared;
use motiongen_ipc::JointCommand;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

fn node() -> Node<ipc::Service> {
    NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .expect("node")
}

fn service(
    node: &Node<ipc::Service>,
    name: &str,
) -> iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, JointCommand, ()>
{
    node.service_builder(&ServiceName::new(name).expect("name"))
        .publish_subscribe::<JointCommand>()
        .subscriber_max_buffer_size(256)
        .history_size(1)
        .open_or_create()
        .expect("service")
}

fn show(what: &str, p: Percentiles) {
    println!(
        "{what:<44} median {:>7} ns   p99 {:>7} ns   max {:>8} ns   (n = {})",
        p.p50, p.p99, p.max, p.count
    );
}

fn main() {
    let cycles: u64 = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(5000);
    let publisher_fifo = std::env::args().nth(2).as_deref() == Some("publisher-fifo");
    let pid = std::process::id();
    let direct_name = format!("motiongen-bench/direct-{pid}");
    let handoff_name = format!("motiongen-bench/handoff-{pid}");

    let shared = Arc::new(Shared {
        counters: Counters::default(),
        events: EventQueue::new(16),
        commands: ArrayQueue::new(64),
        stop: AtomicBool::new(false),
        telemetry_stop: AtomicBool::new(false),
        jobs_in: ArrayQueue::new(1),
        jobs_out: ArrayQueue::new(1),
        status_barrier: Default::default(),
    });

    // Publisher thread: the daemon's own code.
    let (s, n) = (shared.clone(), handoff_name.clone());
    let (tx, rx) = std::sync::mpsc::channel();
    let publisher_thread = std::thread::spawn(move || {
        if publisher_fifo && motiongen_daemon::rt::set_current_thread_fifo(79).is_err() {
            eprintln!("publisher SCHED_FIFO refused");
        }
        let node = node();
        let svc = service(&node, &n);
        let p = svc.publisher_builder().create().expect("publisher");
        tx.send(()).ok();
        motiongen_daemon::publisher::run(&p, &s);
    });
    rx.recv().expect("publisher ready");

    // Reader thread: one subscriber per service, drained every millisecond.
    let done = Arc::new(AtomicBool::new(false));
    let (d, n1, n2) = (done.clone(), direct_name.clone(), handoff_name.clone());
    let reader = std::thread::spawn(move || {
        let node = node();
        let (a, b) = (service(&node, &n1), service(&node, &n2));
        let (sa, sb) = (
            a.subscriber_builder()
                .buffer_size(256)
                .create()
                .expect("sub"),
            b.subscriber_builder()
                .buffer_size(256)
                .create()
                .expect("sub"),
        );
        let mut n = 0u64;
        while !d.load(Ordering::Relaxed) {
            while let Ok(Some(_)) = sa.receive() {
                n += 1;
            }
            while let Ok(Some(_)) = sb.receive() {
                n += 1;
            }
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        n
    });

    // "Loop" thread = this thread.
    let fifo = motiongen_daemon::rt::set_current_thread_fifo(80).is_ok();
    let node = node();
    let direct_svc = service(&node, &direct_name);
    let direct = direct_svc.publisher_builder().create().expect("publisher");
    let publisher_handle = publisher_thread.thread().clone();
    let (direct_cost, handoff_cost) = (AtomicHistogram::new(), AtomicHistogram::new());
    let mut cmd = JointCommand::EMPTY;
    let period = 1_000_000;
    let mut release = monotonic_ns() + period;
    for k in 0..cycles + 200 {
        sleep_until_ns(release);
        release += period;
        cmd.sequence = k + 1;
        // Alternate the order so neither variant always runs first in the cycle.
        let run_direct = |cmd: JointCommand| {
            let t = monotonic_ns();
            let ok = match direct.loan_uninit() {
                Ok(s) => s.write_payload(cmd).send().is_ok(),
                Err(_) => false,
            };
            (monotonic_ns() - t, ok)
        };
        let run_handoff = |cmd: JointCommand| {
            let t = monotonic_ns();
            let ok = shared
                .commands
                .push(Stamped {
                    cmd,
                    enqueued_ns: t,
                })
                .is_ok();
            publisher_handle.unpark();
            (monotonic_ns() - t, ok)
        };
        let ((dc, dok), (hc, hok)) = if k % 2 == 0 {
            let a = run_direct(cmd);
            (a, run_handoff(cmd))
        } else {
            let b = run_handoff(cmd);
            (run_direct(cmd), b)
        };
        assert!(dok && hok, "publish failed");
        if k == 199 {
            // Drop the warm-up (first sends connect the ports) once the publisher is idle.
            while shared.counters.commands_published.load(Ordering::Relaxed) < 200 {
                std::thread::yield_now();
            }
            std::thread::sleep(std::time::Duration::from_micros(200));
            shared.counters.handoff.reset();
        }
        if k >= 200 {
            direct_cost.record(dc);
            handoff_cost.record(hc);
        }
    }
    shared.counters.loop_done.store(true, Ordering::Release);
    publisher_handle.unpark();
    publisher_thread.join().expect("publisher");
    done.store(true, Ordering::Relaxed);
    let received = reader.join().expect("reader");

    println!(
        "{cycles} cycles at 1 kHz (+200 warm-up), loop thread SCHED_FIFO: {fifo}, \
         publisher thread SCHED_FIFO: {publisher_fifo}, samples received by the reader: {received}"
    );
    show(
        "direct loan+write+send on the loop",
        direct_cost.percentiles(),
    );
    show(
        "hand-off push+unpark on the loop",
        handoff_cost.percentiles(),
    );
    show(
        "hand-off latency enqueue -> sent",
        shared.counters.handoff.percentiles(),
    );
}
