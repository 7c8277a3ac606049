//! `motiongen_daemon::run` as a real process (the test binary re-runs itself): READY=1 only
//! once the loop runs, WATCHDOG=1 while the loop's heartbeat advances and not once it stalls,
//! SIGTERM → controlled stop, STOPPING=1, final status published, exit code 0.

mod common;

use common::*;
use motiongen_ipc::DaemonState;
use std::os::unix::net::UnixDatagram;
use std::process::Child;
use std::time::{Duration, Instant};

/// Entry point of the child processes; does nothing when run directly.
#[test]
#[ignore]
fn child_entry() {
    let Some((role, prefix)) = child_role() else {
        return;
    };
    let mut cfg = test_config("unused");
    cfg.service_prefix = prefix;
    fn stall_after_300(calls: u64) {
        if calls > 300 {
            loop {
                std::hint::spin_loop();
            }
        }
    }
    let hook = if role == "stall" {
        stall_after_300
    } else {
        no_hook
    };
    let status = motiongen_daemon::run(&cfg, EchoController::new(hook)).expect("run");
    assert_eq!(status.state, DaemonState::Stopped as u32);
    std::process::exit(0);
}

fn spawn(role: &str, prefix: &str, socket: &std::path::Path) -> Child {
    // spawn_child removes WATCHDOG_PID, so the child takes WATCHDOG_USEC as its own.
    spawn_child(
        role,
        prefix,
        &[
            ("NOTIFY_SOCKET", socket.as_os_str()),
            ("WATCHDOG_USEC", "100000".as_ref()),
        ],
    )
}

fn recv_all(sock: &UnixDatagram, for_: Duration) -> Vec<String> {
    let mut out = Vec::new();
    let t0 = Instant::now();
    let mut buf = [0u8; 256];
    while t0.elapsed() < for_ {
        if let Ok(n) = sock.recv(&mut buf) {
            out.push(String::from_utf8_lossy(&buf[..n]).into_owned());
        }
    }
    out
}

fn socket(name: &str) -> (UnixDatagram, std::path::PathBuf) {
    let path = std::env::temp_dir().join(format!("mg-{name}-{}.sock", std::process::id()));
    let _ = std::fs::remove_file(&path);
    let sock = UnixDatagram::bind(&path).unwrap();
    sock.set_read_timeout(Some(Duration::from_millis(20)))
        .unwrap();
    (sock, path)
}

#[test]
fn ready_watchdog_and_sigterm() {
    let (sock, path) = socket("notify");
    let prefix = format!("motiongen-test/notify-{}", std::process::id());
    let mut child = spawn("run", &prefix, &path);
    // Nothing but READY first, and READY only when the loop runs (a client sees commands).
    let mut msgs = Vec::new();
    let t0 = Instant::now();
    while !msgs.iter().any(|m| m == "READY=1") {
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "no READY=1: {msgs:?}"
        );
        msgs.extend(recv_all(&sock, Duration::from_millis(50)));
    }
    let mut client = connect(&prefix);
    assert!(client.daemon_present());
    let msgs = recv_all(&sock, Duration::from_millis(500));
    let feeds = msgs.iter().filter(|m| *m == "WATCHDOG=1").count();
    assert!(
        feeds >= 3,
        "watchdog fed {feeds} times in 500 ms at a 50 ms interval"
    );
    assert!(client.latest_command().is_some());

    // SIGTERM: controlled stop, STOPPING=1, final status, exit 0.
    // SAFETY: plain kill(2) on our child's pid.
    assert_eq!(unsafe { libc::kill(child.id() as i32, libc::SIGTERM) }, 0);
    let code = child.wait().unwrap();
    assert!(code.success(), "child exit: {code:?}");
    let msgs = recv_all(&sock, Duration::from_millis(50));
    assert!(msgs.iter().any(|m| m == "STOPPING=1"), "{msgs:?}");
    let mut last = Vec::new();
    client.drain_commands(|c| last.push(*c)).unwrap();
    let last_cmd = last.last().expect("commands during the stop");
    assert_eq!(last_cmd.daemon_state, DaemonState::ShuttingDown as u32);
    let st = client.latest_status().expect("final status");
    assert_eq!(st.state, DaemonState::Stopped as u32);
    let _ = std::fs::remove_file(&path);
}

#[test]
fn watchdog_is_not_fed_when_the_loop_stalls() {
    let (sock, path) = socket("stall");
    let prefix = format!("motiongen-test/stall-{}", std::process::id());
    let mut child = spawn("stall", &prefix, &path);
    let mut msgs = Vec::new();
    let t0 = Instant::now();
    while !msgs.iter().any(|m| m == "READY=1") {
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "no READY=1: {msgs:?}"
        );
        msgs.extend(recv_all(&sock, Duration::from_millis(50)));
    }
    // The loop stalls after ~300 ms; give the supervisor a moment, then listen.
    std::thread::sleep(Duration::from_millis(600));
    let _ = recv_all(&sock, Duration::from_millis(100));
    let msgs = recv_all(&sock, Duration::from_millis(500));
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(
        !msgs.iter().any(|m| m == "WATCHDOG=1"),
        "watchdog fed while the loop was stalled: {msgs:?}"
    );
    let _ = std::fs::remove_file(&path);
}
