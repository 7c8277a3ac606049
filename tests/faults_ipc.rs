//! Issue 6, faults at the IPC boundary with the real daemon loop and the real motion
//! controller (in-process, real iceoryx2 shared memory):
//! - a second setpoint publisher for the same robot: what actually happens with
//!   `qos::SETPOINT.max_publishers = 2` (admitted; the loop merges both streams by sequence
//!   number and refuses the lower one as `rejected_sequence`; a third publisher is refused at
//!   connection);
//! - the permissions of the files the daemon creates under /tmp/iceoryx2 and /dev/shm.
//!
//! Wrong ABI version/type at connection, a second daemon, client and daemon SIGKILL and SIGTERM
//! are covered elsewhere (docs/faults.md lists the tests).

use motiongen::cli_daemon::build_controller;
use motiongen::cli_soak::World;
use motiongen_client::{Client, ConnectError, ServiceKind};
use motiongen_daemon::Daemon;
use motiongen_ipc::messages::{SetpointMode, TaskSetpoint};
use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant, SystemTime};

fn start(tag: &str) -> (Daemon<motiongen::motion::MotionController>, String) {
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

#[test]
fn a_second_setpoint_publisher_is_admitted_and_merged_by_sequence_a_third_is_refused() {
    let (daemon, prefix) = start("twopub");
    let a = connect(&prefix);
    let b = connect(&prefix);
    // A third setpoint publisher is refused at connection.
    match Client::connect(&prefix) {
        Err(e @ ConnectError::Port(ServiceKind::Setpoint)) => println!("third client: {e}"),
        other => panic!("third client: {:?}", other.err()),
    }
    // An observer (no publisher) is still admitted.
    let obs = Client::connect_observer(&prefix).expect("observer");
    // A streams sequences 1.., B 1_000_000.. at the same time.
    let n = 1000;
    let t0 = Instant::now();
    for k in 0..n {
        a.send_setpoint(&hold(1 + k)).unwrap();
        b.send_setpoint(&hold(1_000_000 + k)).unwrap();
        let next = t0 + Duration::from_millis(k + 1);
        if let Some(d) = next.checked_duration_since(Instant::now()) {
            std::thread::sleep(d);
        }
    }
    let last = obs.latest_command().expect("commands");
    let (s, _) = daemon.shutdown();
    println!(
        "accepted {} superseded {} rejected_sequence {}; last answered setpoint {}",
        s.setpoints_accepted, s.setpoints_superseded, s.rejected_sequence, last.setpoint_sequence
    );
    // B's higher sequence numbers win; A's are refused as "not increasing" and counted.
    assert!(
        last.setpoint_sequence >= 1_000_000,
        "B's stream is the one answered"
    );
    assert!(
        s.rejected_sequence >= n * 9 / 10,
        "A's setpoints counted: {s:?}"
    );
    assert!(s.setpoints_accepted + s.setpoints_superseded <= n + 1);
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
