//! The README's main command as a test (issue 25 item 2): `motiongen demo` and `motiongen demo
//! --robot ur5` as processes, exactly as a new user runs them, each beside two busy threads
//! (a CPU load on both cores of the CI VM). Asserted: exit 0 — which `demo` gives only when the
//! job ended `done` at the last waypoint (hexapod) or the stream was followed to its end (arm),
//! with 0 invalid commands, 0 outside a limit, 0 sequence errors, 0 steps beyond q̈_max and the
//! daemon's own exit 0 — and, read back from its output, those counts as printed, and the
//! simulated drive's line (the daemon ran beside `motiongen sim-drive`, started from its
//! state: one instance followed, 0 violations, 0 refused).
//!
//! On a slower 2-core VM the hexapod demo failed 3 of 3 runs before the reply/status ordering
//! of docs/ABI.md ("Replies and the status record"): it read `planning` after the start reply.

use super::common::*;
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering::Relaxed};
use std::sync::Arc;
use std::time::Instant;

/// Two threads that spin until dropped: a CPU load on both cores.
struct Load {
    stop: Arc<AtomicBool>,
    threads: Vec<std::thread::JoinHandle<u64>>,
}

impl Load {
    fn both_cores() -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let threads = (0..2)
            .map(|_| {
                let stop = stop.clone();
                std::thread::spawn(move || {
                    let mut x = 0u64;
                    while !stop.load(Relaxed) {
                        for _ in 0..10_000 {
                            x = std::hint::black_box(x.wrapping_mul(6364136223846793005) + 1);
                        }
                    }
                    x
                })
            })
            .collect();
        Self { stop, threads }
    }
}

impl Drop for Load {
    fn drop(&mut self) {
        self.stop.store(true, Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

/// The counts of the demo's "received N commands: …" line.
fn received_line(stdout: &str) -> (u64, u64, u64) {
    let line = stdout
        .lines()
        .find(|l| l.contains("received ") && l.contains(" commands: "))
        .unwrap_or_else(|| panic!("no 'received … commands' line in:\n{stdout}"));
    let num = |after: &str| -> u64 {
        let rest = if after.is_empty() {
            &line[line.find("received ").unwrap() + "received ".len()..]
        } else {
            &line[line
                .find(after)
                .unwrap_or_else(|| panic!("{after} in {line}"))
                + after.len()..]
        };
        rest.trim_start()
            .split(|c: char| !c.is_ascii_digit())
            .next()
            .and_then(|d| d.parse().ok())
            .unwrap_or_else(|| panic!("a number after '{after}' in {line}"))
    };
    (num(""), num("commands:"), num("invalid,"))
}

fn run_demo(args: &[&str], what: &str) {
    let _g = super::exclusive();
    let dir = TestDir::new(&format!("demo-{what}"));
    let load = Load::both_cores();
    let t0 = Instant::now();
    let out = Command::new(env!("CARGO_BIN_EXE_motiongen"))
        .arg("demo")
        .args(args)
        .arg("--out")
        .arg(dir.path())
        .stdin(Stdio::null())
        .output()
        .expect("motiongen demo runs");
    drop(load);
    let took = t0.elapsed();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "motiongen demo {args:?} beside a 2-core load: {}\nstdout:\n{stdout}\nstderr:\n{stderr}",
        out.status
    );
    let (n, invalid, outside) = received_line(&stdout);
    report(format!(
        "demo {what} beside two busy threads: exit 0 in {:.1} s, {n} commands, {invalid} invalid, {outside} outside a limit",
        took.as_secs_f64()
    ));
    assert!(n > 30_000, "{what}: only {n} commands");
    assert_eq!((invalid, outside), (0, 0), "{what}:\n{stdout}");
    if what == "ur5" {
        assert!(
            stdout.contains("stream end: ended by its end-of-stream flag"),
            "{what}: the stream did not end by its flag:\n{stdout}"
        );
    }
    assert!(
        stdout.contains("daemon exit: exit status: 0"),
        "{what}: the daemon's own exit:\n{stdout}"
    );
    // The deployment shape: the daemon ran beside the simulated drive, which followed one
    // daemon instance from start to end and found nothing to refuse.
    let drive = stdout
        .lines()
        .find(|l| l.starts_with("simulated drive: "))
        .unwrap_or_else(|| panic!("{what}: no 'simulated drive:' line in:\n{stdout}"));
    report(format!("demo {what}: {drive}"));
    assert!(
        drive.contains("from 1 daemon instance(s), 0 violations, 0 refused"),
        "{what}: {drive}"
    );
    assert!(
        dir.path()
            .join(if what == "ur5" {
                "demo_ur5.png"
            } else {
                "demo.png"
            })
            .exists(),
        "{what}: no plot"
    );
}

#[test]
fn the_readme_demo_runs_to_done_beside_a_two_core_load() {
    run_demo(&[], "hexapod");
}

#[test]
fn the_readme_arm_demo_runs_to_its_end_beside_a_two_core_load() {
    run_demo(&["--robot", "ur5"], "ur5");
}
