//! Issue 6, the output invariant under random setpoint streams: a seeded property test that
//! drives `MotionController` directly (no IPC) through `cli_soak::FakeLoop` — the daemon loop's
//! intake rules — with valid, borderline and malformed setpoints mixed, malformed setpoints
//! handed straight to the controller past the loop's checks, and injected perturbations of the
//! controller state. Every command must be finite, inside the q, q̇ and q̈ limits, on the
//! constraint manifold and carry a strictly increasing sequence number.
//!
//! Size: `MOTIONGEN_FUZZ_CYCLES` (default 100 000), seed `MOTIONGEN_FUZZ_SEED` (default 1).
//! The long run is `motiongen soak --cycles 1000000` (docs/faults.md).

use motiongen::cli_soak::{fuzz, fuzz_json};

fn env_u64(k: &str, d: u64) -> u64 {
    std::env::var(k)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(d)
}

#[test]
fn every_command_is_finite_limited_on_the_manifold_and_sequenced() {
    let cycles = env_u64("MOTIONGEN_FUZZ_CYCLES", 100_000);
    let seed = env_u64("MOTIONGEN_FUZZ_SEED", 1);
    let r = fuzz(cycles, seed).expect("fuzz runs");
    println!("{:#}", fuzz_json(&r));
    assert_eq!(
        r.violations(),
        0,
        "first violation: {:?}",
        r.inv.first_violation
    );
    assert_eq!(
        r.shutdowns_incomplete, 0,
        "a shutdown stop did not reach rest"
    );
    assert!(r.inv.commands >= cycles);
    assert!(r.inv.max_residual <= 1e-9);
    // The mix was exercised: every corruption and jitter kind, every target class, malformed
    // setpoints past the loop, state perturbations, stale streams and client restarts.
    let g = &r.gen;
    assert!(g.corruptions.iter().all(|n| *n > 0), "{:?}", g.corruptions);
    assert!(g.jitter.iter().all(|n| *n > 0), "{:?}", g.jitter);
    assert!(g.targets.iter().all(|n| *n > 0), "{:?}", g.targets);
    assert!(g.bypass > 0 && g.injections > 0 && g.new_streams > 0);
    assert!(r.lp.stale_events > 0 && r.lp.rejected_abi > 0 && r.lp.rejected_sequence > 0);
    assert!(r.events.drift_corrections >= g.injections / 2);
    println!(
        "motion events: {:?} (frozen = last-resort stops with a velocity step, see docs/faults.md)",
        r.events
    );
}
