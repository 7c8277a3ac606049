//! The loop thread allocates nothing in steady state, with real iceoryx2 publish/subscribe:
//! a counting global allocator counts allocations on the loop thread only (the controller's
//! hook switches counting on and off from the loop thread itself) while a client streams
//! valid and invalid setpoints, the stream goes stale and resumes, and a forced overrun makes
//! the loop skip periods. A failure prints the count, the sizes and where the first one came from.
//!
//! A second phase measures the one known exception: a *new* setpoint publisher connecting makes
//! iceoryx2's `receive()` map the new connection on the loop thread.

mod common;
#[path = "common/counting.rs"]
mod counting;

use common::*;
use motiongen_daemon::Daemon;
use std::sync::atomic::{AtomicBool, Ordering::Relaxed};
use std::time::Duration;

#[global_allocator]
static ALLOC: counting::Counting = counting::Counting;

static WANT_COUNTING: AtomicBool = AtomicBool::new(false);
static STALL_ONCE: AtomicBool = AtomicBool::new(false);

/// Runs on the loop thread inside every controller call.
fn hook(_calls: u64) {
    counting::set_counting(WANT_COUNTING.load(Relaxed));
    if STALL_ONCE.swap(false, Relaxed) {
        // Overrun and miss ~3 periods, without allocating.
        let t0 = motiongen_daemon::clock::monotonic_ns();
        while motiongen_daemon::clock::monotonic_ns() - t0 < 3_500_000 {
            std::hint::spin_loop();
        }
    }
}

fn settle() {
    // Let the loop pass through a few controller calls so that the hook applied the flag.
    std::thread::sleep(Duration::from_millis(20));
}

#[test]
fn loop_thread_does_not_allocate_in_steady_state() {
    let mut cfg = test_config("noalloc");
    // Catch-up capped at 1 period: the ~3.5-period stall below runs one late period
    // back-to-back and skips the rest, so both overrun paths run inside the counting window.
    cfg.loop_.overrun_policy = motiongen_daemon::config::OverrunPolicy::CatchUp { max_cycles: 1 };
    let daemon = Daemon::start(&cfg, EchoController::new(hook)).expect("daemon starts");
    let client = connect(&cfg.service_prefix);
    let mut cmds = Vec::new();
    // Warm-up: the connection is established, every code path ran once.
    stream(&client, 1, 300, &mut cmds);

    counting::reset();
    WANT_COUNTING.store(true, Relaxed);
    settle();
    stream(&client, 301, 300, &mut cmds);
    let mut bad = setpoint(601);
    bad.abi_version = 7;
    client.send_setpoint(&bad).unwrap();
    client.send_setpoint(&setpoint(100)).unwrap();
    bad = setpoint(602);
    bad.mode = 0;
    client.send_setpoint(&bad).unwrap();
    bad = setpoint(603);
    bad.y[0] = f64::INFINITY;
    client.send_setpoint(&bad).unwrap();
    STALL_ONCE.store(true, Relaxed);
    stream(&client, 604, 300, &mut cmds);
    collect_for(&client, Duration::from_millis(150), &mut cmds); // stale → controlled stop
    stream(&client, 1, 300, &mut cmds); // a new stream
    WANT_COUNTING.store(false, Relaxed);
    settle();
    let steady = counting::count();
    let steady_report = counting::report();

    // Phase 2: a new setpoint publisher connects while counting.
    counting::reset();
    WANT_COUNTING.store(true, Relaxed);
    settle();
    let second = connect(&cfg.service_prefix);
    stream(&second, 1_000, 100, &mut cmds);
    WANT_COUNTING.store(false, Relaxed);
    settle();
    let on_connect = counting::count();
    let on_connect_sizes = counting::sizes();
    drop(second);

    let (status, _) = daemon.shutdown();
    println!(
        "steady state: {steady} allocations on the loop thread over {} cycles; \
         a new publisher connecting: {on_connect} allocations, sizes {on_connect_sizes:?}",
        status.cycles
    );
    // The window really covered the interesting paths.
    assert!(status.rejected_abi >= 1 && status.rejected_sequence >= 1);
    assert!(status.rejected_mode >= 1 && status.rejected_non_finite >= 1);
    assert!(status.stale_events >= 1, "{status:?}");
    assert!(status.skipped_periods >= 1, "{status:?}");
    assert!(status.catch_up_cycles >= 1, "{status:?}");
    assert!(
        status.overruns_wakeup + status.overruns_compute >= 1,
        "{status:?}"
    );
    assert_eq!(
        status.deadline_misses,
        status.overruns_wakeup + status.overruns_compute + status.skipped_periods,
        "{status:?}"
    );
    assert_eq!(
        status.last_setpoint_sequence, 1_099,
        "the second client was heard"
    );
    assert_eq!(
        steady, 0,
        "loop thread allocated in steady state: {steady_report}"
    );
}
