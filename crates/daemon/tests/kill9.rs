//! SIGKILL robustness with real processes (the test binary re-runs itself as the child):
//! - a daemon killed with SIGKILL leaves stale iceoryx2 resources; a new daemon on the same
//!   prefix still starts, and a client that stayed connected is served again;
//! - a client killed with SIGKILL mid-stream: the daemon goes stale, performs its controlled
//!   stop and keeps running; a new client resumes with a fresh sequence.

mod common;

use common::*;
use motiongen_daemon::Daemon;
use motiongen_ipc::DaemonState;
use std::time::{Duration, Instant};

/// Entry point of the child processes; does nothing when run directly.
#[test]
#[ignore]
fn child_entry() {
    let Some((role, prefix)) = child_role() else {
        return;
    };
    match role.as_str() {
        "daemon" => {
            let mut cfg = test_config("unused");
            cfg.service_prefix = prefix;
            let _d = Daemon::start(&cfg, EchoController::new(no_hook)).expect("child daemon");
            loop {
                std::thread::sleep(Duration::from_secs(1));
            }
        }
        "client" => {
            let client = connect(&prefix);
            let mut sink = Vec::new();
            stream(&client, 1, u64::MAX / 2, &mut sink);
        }
        _ => {}
    }
}

fn wait_until(what: &str, mut f: impl FnMut() -> bool) {
    let t0 = Instant::now();
    while !f() {
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "timed out waiting for {what}"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

#[test]
fn daemon_restarts_after_sigkill_despite_stale_shared_memory() {
    let prefix = format!("motiongen-test/kill9-daemon-{}", std::process::id());
    let mut child = spawn_child("daemon", &prefix, &[]);
    let client = connect(&prefix);
    wait_until("child daemon", || client.daemon_present());
    let mut cmds = Vec::new();
    stream(&client, 1, 100, &mut cmds);
    assert!(
        cmds.iter().any(|c| c.setpoint_sequence > 0),
        "child answered"
    );

    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();

    let mut cfg = test_config("unused");
    cfg.service_prefix = prefix.clone();
    let daemon = Daemon::start(&cfg, EchoController::new(no_hook))
        .unwrap_or_else(|e| panic!("restart after SIGKILL failed: {e}"));
    cmds.clear();
    // The old client is still connected: after the dead daemon's stale stream timeout it
    // resumes, with a fresh sequence, and the new daemon answers it.
    stream(&client, 1, 200, &mut cmds);
    let answered: Vec<_> = cmds
        .iter()
        .filter(|c| c.daemon_state == DaemonState::Tracking as u32)
        .collect();
    assert!(answered.len() > 100, "{} answered commands", answered.len());
    assert!(answered
        .iter()
        .all(|c| c.x[..5] == setpoint(c.setpoint_sequence).y));
    // Independent client from scratch, too.
    let fresh = connect(&prefix);
    assert!(fresh.daemon_present());
    let (status, _) = daemon.shutdown();
    assert_eq!(status.state, DaemonState::Stopped as u32);
}

#[test]
fn client_killed_mid_stream_daemon_stops_and_serves_a_new_client() {
    let cfg = test_config("kill9-client");
    let daemon = Daemon::start(&cfg, EchoController::new(no_hook)).expect("daemon");
    let mut child = spawn_child("client", &cfg.service_prefix, &[]);
    wait_until("child client streaming", || {
        daemon
            .counters()
            .state
            .load(std::sync::atomic::Ordering::Relaxed)
            == DaemonState::Tracking as u32
            && daemon
                .counters()
                .setpoints_accepted
                .load(std::sync::atomic::Ordering::Relaxed)
                > 200
    });
    child.kill().unwrap(); // SIGKILL mid-stream
    child.wait().unwrap();
    let killed_at = Instant::now();
    wait_until("stale stream", || {
        daemon
            .counters()
            .stale_events
            .load(std::sync::atomic::Ordering::Relaxed)
            == 1
    });
    let detected_after = killed_at.elapsed();
    // Detected one timeout after the last setpoint (generous bound for a shared VM).
    let timeout = Duration::from_nanos(cfg.loop_.setpoint_timeout_ns);
    assert!(
        detected_after < timeout + Duration::from_secs(1),
        "{detected_after:?}"
    );
    // The controlled stop finishes and the daemon keeps running.
    let client = connect(&cfg.service_prefix);
    let mut cmds = Vec::new();
    collect_for(&client, Duration::from_millis(100), &mut cmds);
    assert!(!daemon.loop_finished());
    assert!(cmds
        .iter()
        .all(|c| c.daemon_state == DaemonState::Stale as u32));
    assert!(cmds.last().unwrap().qd.iter().all(|&v| v == 0.0), "at rest");
    // A new client resumes.
    cmds.clear();
    stream(&client, 1, 200, &mut cmds);
    assert!(cmds
        .iter()
        .any(|c| c.daemon_state == DaemonState::Tracking as u32 && c.setpoint_sequence > 100));
    let (s, _) = daemon.shutdown();
    assert_eq!(s.stale_events, 1);
    assert_eq!(
        s.cycles,
        s.commands_published + s.skipped_periods + s.command_drops + s.publish_errors
    );
}
