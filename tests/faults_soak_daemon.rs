//! Issue 6 (and issue 12 for the arm), soak through the real daemon: `motiongen run` as a process, soak clients (this test
//! binary re-run as a child, streaming `cli_soak`'s generator — valid, borderline and malformed
//! setpoints — through iceoryx2) killed with SIGKILL and restarted at random; an observer checks
//! every command it receives (finite, limits, manifold, sequence), that the daemon never stops,
//! and at the end (SIGTERM) that it exits 0 with a final status whose counters account for
//! every cycle.
//!
//! CI size: 12 000 cycles, a kill on average every 1000 (≈ 12 kills). The long run (≥ 100
//! kills): `MOTIONGEN_SOAK_CYCLES=300000 MOTIONGEN_SOAK_KILL_EVERY=2000 cargo test --release
//! --test faults_soak_daemon -- --nocapture`, or `motiongen soak --cycles 300000
//! --kill-clients 2000 [--world ur5]` (docs/faults.md).
//!
//! And the daemon itself killed and restarted beside the simulated drive (issue 25 item 5):
//! `restarted_daemons_start_from_the_drive_and_nothing_steps`, the long run `motiongen soak
//! --kill-daemon 2000 --cycles 300000`.

use motiongen::cli_soak::{
    client_env, daemon_json, daemon_ok, parse_client_env, soak_client, soak_daemon, World,
    CLIENT_ENV,
};

fn env_u64(k: &str, d: u64) -> u64 {
    std::env::var(k)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(d)
}

/// Entry point of the client processes; does nothing when run directly.
#[test]
#[ignore]
fn child_entry() {
    if let Ok(v) = std::env::var(CLIENT_ENV) {
        let (prefix, seed, world) = parse_client_env(&v).unwrap();
        soak_client(&prefix, seed, world).unwrap();
    }
}

#[test]
fn the_daemon_survives_client_kills_and_its_counters_account_for_every_cycle() {
    soak_world(World::Milling);
}

/// The same soak with the 6R arm (issue 12): `config/motiongen_ur5.toml` and the UR5 world's
/// generator (its path, envelope and target classes, `cli_soak::World::Ur5`).
#[test]
fn the_arm_daemon_survives_client_kills_and_its_counters_account_for_every_cycle() {
    soak_world(World::Ur5);
}

fn soak_world(world: World) {
    let cycles = env_u64("MOTIONGEN_SOAK_CYCLES", 12_000);
    let kill_every = env_u64("MOTIONGEN_SOAK_KILL_EVERY", 1_000);
    let seed = env_u64("MOTIONGEN_SOAK_SEED", 7);
    let me = std::env::current_exe().unwrap();
    let r = soak_daemon(
        std::path::Path::new(env!("CARGO_BIN_EXE_motiongen")),
        world,
        cycles,
        seed,
        kill_every,
        &|prefix, s| {
            let mut c = std::process::Command::new(&me);
            c.args(["--exact", "child_entry", "--ignored", "--nocapture"])
                .env(CLIENT_ENV, client_env(prefix, s, world));
            c
        },
        false,
    )
    .expect("soak ran");
    println!("world {}", world.name());
    println!("{:#}", daemon_json(&r));
    println!("daemon stdout: {}", r.daemon_stdout);
    let i = &r.inv;
    assert_eq!(
        i.non_finite + i.outside_limits + i.off_manifold + i.sequence_errors,
        0,
        "{:?}",
        i.first_violation
    );
    assert!(
        r.clients_killed >= (cycles / kill_every) / 3,
        "{} kills",
        r.clients_killed
    );
    assert_eq!(r.exit_code, Some(0), "daemon exit after SIGTERM");
    let s = r.final_status.expect("final status");
    assert!(r.counters_consistent, "{s:?}");
    assert!(s.cycles >= cycles);
    // After a kill the lock is released (stale if the client was streaming `track`, silent
    // after a target/hold/stop) and the next client is served as a new stream.
    assert!(
        s.stream_id > r.clients_killed / 2 && s.stale_events <= s.stream_id,
        "{} kills, streams after kills: {s:?}",
        r.clients_killed
    );
    assert!(
        r.max_gap_ms < 2000.0,
        "command stream paused {} ms",
        r.max_gap_ms
    );
    assert!(daemon_ok(&r));
}

/// Issue 25 item 5, CI size: `motiongen soak --kill-daemon` in-process — the real daemon beside
/// the real `motiongen sim-drive`, a client streaming and running path jobs in turn, the daemon
/// SIGKILLed on average every 3000 of its commands and restarted after 200 ms (the unit waits
/// 1 s; the long run in docs/faults.md uses that). Asserted: no command breaks the invariant,
/// no drive sample steps (consecutive samples within q̇_max/q̈_max across every quick stop and
/// restart), every restarted daemon's first command is the drive's measured state, the drive
/// refused nothing, and every client whose stream or job the kill cut learned of it by name.
#[test]
fn restarted_daemons_start_from_the_drive_and_nothing_steps() {
    use motiongen::soak_restart::{soak_restarts, RestartSoakOptions};
    let o = RestartSoakOptions {
        kill_every: env_u64("MOTIONGEN_RESTART_KILL_EVERY", 3000),
        cycles: env_u64("MOTIONGEN_RESTART_CYCLES", 21_000),
        seed: 3,
        restart_delay_ms: 200,
        drive_timeout_ms: 100,
        progress: false,
    };
    let r = soak_restarts(std::path::Path::new(env!("CARGO_BIN_EXE_motiongen")), o)
        .expect("the restart soak runs");
    let j = r.json();
    println!("restart soak: {j}");
    assert!(r.problems().is_empty(), "{:?}\n{j:#}", r.problems());
    assert!(r.restarts >= 5, "{} restarts", r.restarts);
    assert_eq!((r.violations, r.jumps), (0, 0), "{j:#}");
    assert_eq!(r.restarts_from_drive_state, r.restarts, "{j:#}");
    assert!(r.max_first_command_dev <= 1e-9);
    assert!(r.drive_samples_checked > 10_000, "{j:#}");
    // Each kill ended the drive's following by its own timeout, inside its limits.
    let by_cause = &j["drive"]["quick_stops_by_cause"];
    assert!(by_cause["timeout"].as_u64().unwrap() >= r.restarts, "{j:#}");
    assert_eq!(by_cause["invalid_command"], 0, "{j:#}");
    assert!(j["drive"]["max_stop_decel_ratio"].as_f64().unwrap() <= 1.0 + 1e-12);
    // The kills hit streams and jobs, and their owners were told.
    let c = &j["client"];
    let told = c["streams_told"].as_u64().unwrap() + c["jobs_told"].as_u64().unwrap();
    assert!(told >= 1, "{j:#}");
    assert!(
        c["streams_done"].as_u64().unwrap() + c["jobs_done"].as_u64().unwrap() >= 1,
        "{j:#}"
    );
}
