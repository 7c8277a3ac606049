//! Test fixtures: an allocation-free echo controller and helpers to stream setpoints.
#![allow(dead_code)]

use motiongen_client::Client;
use motiongen_daemon::config::DaemonConfig;
use motiongen_daemon::{CycleController, CycleInfo, StatusCode, StopStatus};
use motiongen_ipc::{JointCommand, SetpointMode, TaskSetpoint};
use std::time::{Duration, Instant};

/// Cycles a controlled stop takes from motion to rest in [`EchoController`].
pub const STOP_CYCLES: u32 = 20;

/// Echoes the newest setpoint into the command (`x[..5] = y`, `x[5] = 0.25`, `q[i] = y[0] + i`),
/// decelerates over [`STOP_CYCLES`] cycles in a controlled stop. Calls `hook(steps)` after
/// every step/stop call, on the loop thread.
pub struct EchoController {
    pub last: Option<TaskSetpoint>,
    pub steps: u64,
    pub stop_calls: u64,
    pub stop_left: u32,
    pub warmed: bool,
    pub hook: fn(u64),
}

impl EchoController {
    pub fn new(hook: fn(u64)) -> Self {
        Self {
            last: None,
            steps: 0,
            stop_calls: 0,
            stop_left: 0,
            warmed: false,
            hook,
        }
    }
}

impl CycleController for EchoController {
    fn warm_up(&mut self) {
        self.warmed = true;
    }

    fn step(
        &mut self,
        setpoint: Option<&TaskSetpoint>,
        _info: &CycleInfo,
        cmd: &mut JointCommand,
    ) -> StatusCode {
        if let Some(sp) = setpoint {
            self.last = Some(*sp);
        }
        let y = self.last.map_or([0.0; 5], |s| s.y);
        cmd.n_joints = 36;
        cmd.n_actuated = 6;
        cmd.x[..5].copy_from_slice(&y);
        cmd.x[5] = 0.25;
        for (i, q) in cmd.q.iter_mut().enumerate() {
            *q = y[0] + i as f64;
        }
        cmd.qd = [0.1; 36];
        cmd.h = 10.0;
        self.steps += 1;
        self.stop_left = STOP_CYCLES;
        (self.hook)(self.steps + self.stop_calls);
        0
    }

    fn controlled_stop(&mut self, _info: &CycleInfo, cmd: &mut JointCommand) -> StopStatus {
        self.stop_calls += 1;
        self.stop_left = self.stop_left.saturating_sub(1);
        let scale = self.stop_left as f64 / STOP_CYCLES as f64;
        cmd.qd = [0.1 * scale; 36];
        (self.hook)(self.steps + self.stop_calls);
        StopStatus {
            at_rest: self.stop_left == 0,
            code: 0,
        }
    }
}

pub fn no_hook(_: u64) {}

/// A config with a prefix unique to this process and test.
pub fn test_config(test: &str) -> DaemonConfig {
    let mut cfg = DaemonConfig {
        service_prefix: format!("motiongen-test/{test}-{}", std::process::id()),
        ..DaemonConfig::default()
    };
    cfg.telemetry.status_rate_hz = 50.0;
    cfg
}

pub fn setpoint(sequence: u64) -> TaskSetpoint {
    let s = sequence as f64 * 1e-6;
    TaskSetpoint::new(
        sequence,
        motiongen_daemon::clock::monotonic_ns(),
        SetpointMode::Track,
        [0.05 + s, 0.03, 0.6, 0.5, -0.5],
        [0.001, 0.0, 0.0, 0.0, 0.0],
        [0.0; 5],
    )
}

/// Stream setpoints `first..first+count` at 1 kHz, collecting every command received.
pub fn stream(client: &Client, first: u64, count: u64, out: &mut Vec<JointCommand>) {
    let period = Duration::from_millis(1);
    let t0 = Instant::now();
    for k in 0..count {
        client.send_setpoint(&setpoint(first + k)).expect("send");
        client.drain_commands(|c| out.push(*c)).expect("receive");
        let next = t0 + period * (k as u32 + 1);
        if let Some(d) = next.checked_duration_since(Instant::now()) {
            std::thread::sleep(d);
        }
    }
}

/// Keep collecting commands for `d`.
pub fn collect_for(client: &Client, d: Duration, out: &mut Vec<JointCommand>) {
    let t0 = Instant::now();
    while t0.elapsed() < d {
        client.drain_commands(|c| out.push(*c)).expect("receive");
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// Connect, retrying while the daemon's services come up.
pub fn connect(prefix: &str) -> Client {
    let t0 = Instant::now();
    loop {
        match Client::connect(prefix) {
            Ok(c) => return c,
            Err(e) if t0.elapsed() > Duration::from_secs(10) => panic!("connect: {e}"),
            Err(e) => {
                eprintln!("connect retry: {e}");
                std::thread::sleep(Duration::from_millis(10))
            }
        }
    }
}

/// Environment variables that tell a re-executed test binary which child it is.
pub const CHILD_ROLE: &str = "MOTIONGEN_TEST_CHILD_ROLE";
/// Service prefix for the child.
pub const CHILD_PREFIX: &str = "MOTIONGEN_TEST_CHILD_PREFIX";

/// Re-run this test binary as a child process executing its ignored `child_entry` test with
/// `role` and `prefix` (plus `env`). libtest's own threads predate any signal mask the child
/// sets up, which the SIGTERM tests rely on.
pub fn spawn_child(
    role: &str,
    prefix: &str,
    env: &[(&str, &std::ffi::OsStr)],
) -> std::process::Child {
    let mut cmd = std::process::Command::new(std::env::current_exe().unwrap());
    cmd.args(["--exact", "child_entry", "--ignored", "--nocapture"])
        .env(CHILD_ROLE, role)
        .env(CHILD_PREFIX, prefix)
        .env_remove("WATCHDOG_PID");
    for (k, v) in env {
        cmd.env(k, v);
    }
    cmd.spawn().expect("spawn child")
}

/// `(role, prefix)` when running as a child, `None` when run directly.
pub fn child_role() -> Option<(String, String)> {
    Some((
        std::env::var(CHILD_ROLE).ok()?,
        std::env::var(CHILD_PREFIX).ok()?,
    ))
}

/// Poll `f` every 5 ms until it holds; panic after 10 s.
pub fn wait_until(what: &str, mut f: impl FnMut() -> bool) {
    let t0 = Instant::now();
    while !f() {
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "timed out waiting for {what}"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}
