//! Issue 6, faults at the IPC boundary with the real daemon loop and the real motion
//! controller (real iceoryx2 shared memory):
//! - a second setpoint publisher for the same robot (`motiongen run` as a process, its log
//!   read): admitted by `qos::SETPOINT.max_publishers = 2` but ignored while the first client's
//!   stream is live — counted as `rejected_publisher`, logged once — and it takes over after the
//!   first client's stream went stale; a third publisher is refused at connection;
//! - the permissions of the files the daemon creates under /tmp/iceoryx2 and /dev/shm.
//!
//! Wrong ABI version/type at connection, a second daemon, client and daemon SIGKILL and SIGTERM
//! are covered elsewhere (docs/faults.md lists the tests).

mod common;

use motiongen::cli_daemon::build_controller;
use motiongen::cli_soak::World;
use motiongen_client::{Client, ConnectError, ServiceKind};
use motiongen_daemon::Daemon;
use motiongen_ipc::messages::{SetpointMode, TaskSetpoint};
use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant, SystemTime};

fn start(tag: &str) -> (Daemon<motiongen_motion::MotionController>, String) {
    let mut cfg = World::Milling.config().unwrap();
    cfg.daemon.service_prefix = format!("motiongen-test/faults-{tag}-{}", std::process::id());
    cfg.daemon.telemetry.status_rate_hz = 50.0;
    let d = Daemon::start(&cfg.daemon, build_controller(&cfg).unwrap()).expect("daemon");
    (d, cfg.daemon.service_prefix)
}

fn connect(prefix: &str) -> Client {
    let t0 = Instant::now();
    loop {
        match Client::connect(prefix) {
            Ok(c) => return c,
            Err(e) if t0.elapsed() > Duration::from_secs(10) => panic!("connect: {e}"),
            Err(_) => std::thread::sleep(Duration::from_millis(10)),
        }
    }
}

fn hold(seq: u64) -> TaskSetpoint {
    TaskSetpoint::new(seq, 0, SetpointMode::Hold, [0.0; 5], [0.0; 5], [0.0; 5])
}

/// The line the daemon logs once per foreign publisher and locked stream.
const FOREIGN_LINE: &str = "second setpoint publisher ignored";

#[test]
fn a_second_setpoint_publisher_is_ignored_counted_logged_once_and_takes_over_after_stale() {
    let dir = common::TestDir::new("twopub");
    let prefix = common::unique_prefix("twopub");
    let cfg = common::write_config(dir.path(), &prefix, &[]);
    let mut d = common::DaemonProc::start(dir.path(), &cfg, &prefix, "daemon");
    let a = d.connect(Duration::from_secs(20));
    let b = connect(&prefix);
    // A third setpoint publisher is refused at connection.
    match Client::connect(&prefix) {
        Err(e @ ConnectError::Port(ServiceKind::Setpoint)) => println!("third client: {e}"),
        other => panic!("third client: {:?}", other.err()),
    }
    // An observer (no publisher) is still admitted.
    let mut obs = Client::connect_observer(&prefix).expect("observer");
    let timeout_ms = (common::setpoint_timeout_s() * 1e3).round() as u64;

    // Phase 1: A streams sequences 1.., B 1_000_000.. at the same time; A sends first, so A's
    // stream is the one the loop locks onto. Every command answers A, never B.
    let n = 1000;
    let (mut answered_a, mut answered_b) = (0u64, 0u64);
    let mut last_a = 0;
    let t0 = Instant::now();
    a.send_setpoint(&hold(1)).unwrap();
    std::thread::sleep(Duration::from_millis(5));
    for k in 1..n {
        a.send_setpoint(&hold(1 + k)).unwrap();
        b.send_setpoint(&hold(1_000_000 + k)).unwrap();
        obs.drain_commands(|c| {
            assert!(
                c.setpoint_sequence < 1_000_000,
                "command {} answers B's setpoint {} while A streams",
                c.sequence,
                c.setpoint_sequence
            );
            if c.setpoint_sequence > 0 {
                answered_a += 1;
                last_a = last_a.max(c.setpoint_sequence);
            }
        })
        .unwrap();
        pace(t0, k);
    }
    assert!(last_a >= n * 9 / 10, "A's stream answered up to {last_a}");
    let during = obs.latest_status().expect("status");
    assert!(
        // (the status record is up to 1 / status_rate_hz old)
        during.rejected_publisher >= (n - 1) * 7 / 10,
        "B's setpoints counted: {during:?}"
    );
    assert_eq!(during.rejected_sequence, 0, "{during:?}");

    // Phase 2: A stops (as a crashed client would). B streams on: ignored until A's lock is
    // released (timeout; holds never go stale), then B's next setpoint takes over.
    let t1 = Instant::now();
    let mut first_b: Option<Duration> = None;
    let m = 500.max(4 * timeout_ms);
    for k in 0..m {
        b.send_setpoint(&hold(2_000_000 + k)).unwrap();
        obs.drain_commands(|c| {
            if c.setpoint_sequence >= 2_000_000 {
                answered_b += 1;
                first_b.get_or_insert(t1.elapsed());
            } else {
                assert!(c.setpoint_sequence < 1_000_000, "{}", c.setpoint_sequence);
            }
        })
        .unwrap();
        pace(t1, k + 1);
    }
    let first_b = first_b.expect("B took over after A's stream went stale");
    assert!(
        // (A's last setpoint was accepted up to a period before `t1`)
        first_b + Duration::from_millis(5) >= Duration::from_millis(timeout_ms),
        "B answered {first_b:?} after A stopped, before the {timeout_ms} ms timeout"
    );
    assert!(answered_b > m / 2, "B's stream answered {answered_b} times");

    let (s, exit, _) = common::terminate(&mut d, &mut obs, None);
    assert!(exit.success(), "{exit}");
    let log = d.stderr_text();
    let foreign: Vec<&str> = log.lines().filter(|l| l.contains(FOREIGN_LINE)).collect();
    // A streamed holds: its silence is not a stale stream but a released lock (ABI 4).
    let stale: Vec<&str> = log
        .lines()
        .filter(|l| l.contains("client silent"))
        .collect();
    common::report(format!(
        "second publisher: A answered {answered_a}x (up to {last_a}), B took over {:.0} ms \
         after A stopped; accepted {} rejected_publisher {} rejected_sequence {}; log: {foreign:?} \
         {stale:?}",
        first_b.as_secs_f64() * 1e3,
        s.setpoints_accepted,
        s.rejected_publisher,
        s.rejected_sequence
    ));
    // B's setpoints of phase 1 and of phase 2 until the timeout: counted, not as sequence errors.
    assert!(s.rejected_publisher >= during.rejected_publisher + timeout_ms * 8 / 10);
    assert!(s.rejected_publisher < n + timeout_ms * 3, "{s:?}");
    assert_eq!(s.rejected_sequence, 0, "{s:?}");
    assert_eq!(s.stale_events, 0, "{s:?}");
    // Exactly one log line for the episode (not one per second, not one per setpoint); the
    // stale line of A's stream reports how many were ignored.
    assert_eq!(foreign.len(), 1, "{log}");
    assert!(
        stale
            .iter()
            .any(|l| l.contains("foreign_ignored=") && !l.contains("foreign_ignored=0")),
        "{log}"
    );
}

/// Sleep until `t0 + k` ms.
fn pace(t0: Instant, k: u64) {
    let next = t0 + Duration::from_millis(k);
    if let Some(d) = next.checked_duration_since(Instant::now()) {
        std::thread::sleep(d);
    }
}

fn walk(dir: &Path, out: &mut Vec<(PathBuf, std::fs::Metadata)>) {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return;
    };
    for e in rd.flatten() {
        let p = e.path();
        if let Ok(m) = std::fs::symlink_metadata(&p) {
            if m.is_dir() {
                walk(&p, out);
            }
            out.push((p, m));
        }
    }
}

#[test]
fn shared_memory_files_of_the_daemon_are_owner_only() {
    let t0 = SystemTime::now() - Duration::from_secs(1);
    let (daemon, prefix) = start("perm");
    let c = connect(&prefix);
    for k in 0..50 {
        c.send_setpoint(&hold(1 + k)).unwrap();
        std::thread::sleep(Duration::from_millis(1));
    }
    let mut files = Vec::new();
    walk(Path::new("/dev/shm"), &mut files);
    walk(Path::new("/tmp/iceoryx2"), &mut files);
    // SAFETY: plain getter.
    let uid = unsafe { libc::geteuid() };
    let mut seen = 0;
    let mut by_mode = std::collections::BTreeMap::<String, u32>::new();
    for (p, m) in &files {
        let name = p.display().to_string();
        let fresh = m.modified().map(|t| t >= t0).unwrap_or(false);
        if !fresh || !(name.contains("iox2_") || name.starts_with("/tmp/iceoryx2")) {
            continue;
        }
        seen += 1;
        let mode = m.permissions().mode() & 0o7777;
        let kind = if m.is_dir() { "dir" } else { "file" };
        let suffix = if m.is_dir() {
            ""
        } else {
            name.rsplit('.').next().unwrap_or("")
        };
        *by_mode
            .entry(format!("{kind} .{suffix} {mode:04o}"))
            .or_default() += 1;
        assert_eq!(m.uid(), uid, "{name} owned by uid {}", m.uid());
        if name.ends_with(".global_mgmt") {
            // iceoryx2's 16-byte global management segment is deliberately world-accessible
            // (docs/systemd.md); it holds no setpoint or command data.
            assert!(m.len() <= 64, "{name}: {} bytes", m.len());
            continue;
        }
        if m.is_dir() {
            assert_eq!(mode & 0o007, 0, "{name}: {mode:04o}: no access for others");
            assert_eq!(mode & 0o020, 0, "{name}: {mode:04o}: group cannot write");
        } else {
            assert_eq!(mode & 0o077, 0, "{name}: {mode:04o}: owner only");
        }
    }
    drop(c);
    daemon.shutdown();
    println!("{seen} entries created since the daemon started: {by_mode:?}");
    assert!(seen > 5, "found the daemon's files");
}
