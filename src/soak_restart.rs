//! `motiongen soak --kill-daemon K`: death and restart, measured (issue 25 item 5,
//! docs/faults.md "Daemon restarts").
//!
//! The real daemon (`motiongen run`, the shipped config: it starts from the joint-state
//! service) beside the real simulated drive (`motiongen sim-drive`, its own process, so it
//! outlives every daemon) and one client thread that alternates track streams and path jobs.
//! The daemon is SIGKILLed after a random number of its commands (uniform in [K/2, 3K/2]),
//! whatever the client is doing, and started again after a delay, as systemd's
//! `Restart=on-failure` with `RestartSec` does. A monitor checks, independently of the drive:
//!
//! - every command with the soak's [`Invariant`] (per daemon instance: a restarted daemon
//!   counts its `sequence` from 1) — `violations`;
//! - every sample the drive publishes (`ActuatorState`, one `sequence` per sample of motion):
//!   consecutive samples within q̇_max and q̈_max of each other, across every stop and restart
//!   — `jumps`;
//! - each restarted daemon's first command against the drive's newest sample before it
//!   (≤ 1e-9) — `restarts_from_drive_state`;
//! - that the client owning a stream or a job when the daemon died was told by name: a stream
//!   by status 7 (`REJECT_STREAM_START`) on the new daemon's answer to its next sample, a job by
//!   [`motiongen_client::JobWatch`] (`JOB_DAEMON_RESTARTED`).
//!
//! A test tool: it allocates and sleeps freely. What it may not do: touch the daemon other
//! than through its documented services, signals and config.

use crate::app_config;
use crate::cli_soak::{set_key, write_soak_config, Invariant, Rng, World};
use crate::sim_drive::DriveLimits;
use motiongen_client::{
    codes, Client, DaemonState, JobClient, JobProgress, JobSpec, JobState, JobWatch, JointCommand,
    SetpointMode, TaskSetpoint,
};
use motiongen_daemon::clock::{monotonic_ns, sleep_until_ns};
use serde_json::json;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicU8, Ordering::Relaxed};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Options of the restart soak.
#[derive(Clone, Copy, Debug)]
pub struct RestartSoakOptions {
    /// Mean number of commands between kills.
    pub kill_every: u64,
    /// Commands to run in all (all daemon instances together).
    pub cycles: u64,
    /// Seed of the kill points and the client's motions.
    pub seed: u64,
    /// Delay between the kill and the restart, ms (the unit's `RestartSec=1s`: 1000).
    pub restart_delay_ms: u64,
    /// The drive's command timeout, ms (the daemons here run without SCHED_FIFO on a shared
    /// machine, as `motiongen demo` does without `--rt`).
    pub drive_timeout_ms: u64,
    /// Print a line per restart to stderr.
    pub progress: bool,
}

/// Which activity the client was in (for classifying the kills).
const IDLE: u8 = 0;
const STREAMING: u8 = 1;
const IN_JOB: u8 = 2;

/// What the client thread counts.
#[derive(Default)]
struct ClientCounts {
    activity: AtomicU8,
    streams_done: AtomicU64,
    streams_interrupted: AtomicU64,
    streams_told: AtomicU64,
    streams_resumed: AtomicU64,
    jobs_done: AtomicU64,
    jobs_ended_otherwise: AtomicU64,
    jobs_refused: AtomicU64,
    jobs_told: AtomicU64,
    job_requests_unanswered: AtomicU64,
    errors: AtomicU64,
    last_error: std::sync::Mutex<String>,
}

impl ClientCounts {
    fn error(&self, e: String) {
        self.errors.fetch_add(1, Relaxed);
        if let Ok(mut g) = self.last_error.lock() {
            *g = e;
        }
    }
}

/// The soak's result (`--json`: [`RestartSoakReport::json`]).
#[derive(Clone, Debug, Default)]
pub struct RestartSoakReport {
    pub seed: u64,
    pub seconds: f64,
    /// Daemons killed and started again.
    pub restarts: u64,
    /// … while the client streamed / ran a job / neither.
    pub kills_streaming: u64,
    pub kills_in_job: u64,
    pub kills_idle: u64,
    /// Commands received and checked (all instances).
    pub commands: u64,
    /// Commands failing the invariant.
    pub violations: u64,
    /// Drive sample pairs/triples beyond q̇_max or q̈_max.
    pub jumps: u64,
    /// Drive sample triples checked.
    pub drive_samples_checked: u64,
    /// Longest gap between two commands of one instance, ms.
    pub max_gap_ms: f64,
    /// Restarted daemons whose first command was the drive's newest sample (≤ 1e-9).
    pub restarts_from_drive_state: u64,
    /// Largest first-command deviation from that sample, m or rad.
    pub max_first_command_dev: f64,
    /// Restarts whose first command the monitor did not receive (its buffer overflowed).
    pub first_command_missed: u64,
    /// Longest kill → first command of the new daemon, ms (restart delay included).
    pub max_restart_ms: f64,
    /// The drive's report (`motiongen sim-drive --json`).
    pub drive: serde_json::Value,
    /// Client-side counts.
    pub client: serde_json::Value,
    /// Commands per status code (all instances), code → count.
    pub status: std::collections::BTreeMap<u64, u64>,
    /// Restarts whose first command was not the drive's rest (the first ten, with details).
    pub start_deviations: Vec<String>,
    /// First invariant violation, if any.
    pub first_violation: Option<String>,
    /// First drive jump, if any.
    pub first_jump: Option<String>,
}

impl RestartSoakReport {
    /// The report as one JSON object.
    pub fn json(&self) -> serde_json::Value {
        let dq = |k: &str| self.drive.get(k).cloned().unwrap_or(json!(null));
        json!({
            "seed": self.seed, "seconds": self.seconds,
            "restarts": self.restarts, "commands": self.commands,
            "violations": self.violations, "jumps": self.jumps,
            "max_gap_ms": self.max_gap_ms,
            "drive_quick_stops": dq("quick_stops"),
            "restarts_from_drive_state": self.restarts_from_drive_state,
            "max_first_command_dev": self.max_first_command_dev,
            "max_restart_ms": self.max_restart_ms,
            "first_command_missed": self.first_command_missed,
            "kills": {"streaming": self.kills_streaming, "in_job": self.kills_in_job, "idle": self.kills_idle},
            "drive_samples_checked": self.drive_samples_checked,
            "drive": self.drive, "client": self.client,
            "status": self.status.iter().map(|(k, v)| (k.to_string(), json!(v))).collect::<serde_json::Map<_, _>>(),
            "first_violation": self.first_violation, "first_jump": self.first_jump,
            "start_deviations": self.start_deviations,
        })
    }

    /// Whether the soak passed: no violation, no jump, every restart from the drive's state,
    /// the drive never refused or flagged a command, no client error (a stream or job that no
    /// daemon answered or ended within 60 s — a restart it was not told of).
    pub fn problems(&self) -> Vec<String> {
        let mut p = Vec::new();
        let n = |v: &serde_json::Value, k: &str| v.get(k).and_then(|x| x.as_u64()).unwrap_or(0);
        if self.violations > 0 {
            p.push(format!("{} invariant violations", self.violations));
        }
        if self.jumps > 0 {
            p.push(format!("{} drive jumps", self.jumps));
        }
        if self.restarts_from_drive_state != self.restarts {
            p.push(format!(
                "{} of {} restarts started from the drive's state",
                self.restarts_from_drive_state, self.restarts
            ));
        }
        for k in ["violations", "refused", "stop_beyond_limits"] {
            if n(&self.drive, k) > 0 {
                p.push(format!("the drive counted {} {k}", n(&self.drive, k)));
            }
        }
        let c = &self.client;
        if n(c, "errors") > 0 {
            p.push(format!(
                "client errors: {} (last: {})",
                n(c, "errors"),
                c["last_error"]
            ));
        }
        p
    }
}

/// The soak's daemon config: the client soak's ([`write_soak_config`]: the shipped default
/// with `prefix`, no RT requests) but starting from the joint-state service, as the service
/// configuration does, logging at info (the start pose each daemon read is on record) and a
/// 50 Hz status record.
fn write_config(dir: &Path, prefix: &str) -> Result<PathBuf, String> {
    let p = write_soak_config(dir, prefix, World::Milling)?;
    let mut t = std::fs::read_to_string(&p).map_err(|e| e.to_string())?;
    for (tab, k, v) in [
        ("logging", "level", "\"info\""),
        ("telemetry", "status_rate_hz", "50.0"),
        ("initial", "source", "\"joint_state\""),
    ] {
        t = set_key(&t, tab, k, v);
    }
    std::fs::write(&p, t).map_err(|e| e.to_string())?;
    Ok(p)
}

fn spawn_daemon(exe: &Path, cfg: &Path, log: &Path) -> Result<Child, String> {
    let err = std::fs::File::create(log).map_err(|e| e.to_string())?;
    Command::new(exe)
        .args(["run", "--config"])
        .arg(cfg)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(err)
        .spawn()
        .map_err(|e| format!("starting the daemon: {e}"))
}

/// The drive-sample checker: consecutive `ActuatorState` samples (by sequence) within the
/// actuators' q̇ and q̈ limits (the bounds of the e2e drive tests).
struct DriveCheck {
    lim: DriveLimits,
    dt: f64,
    prev: Option<(u64, [f64; 6])>,
    prev2: Option<(u64, [f64; 6])>,
    checked: u64,
    jumps: u64,
    first: Option<String>,
}

impl DriveCheck {
    fn push(&mut self, seq: u64, th: [f64; 6]) {
        if self.prev.is_some_and(|(s, _)| s == seq) {
            return; // holding: the same sample again
        }
        if let Some((s1, p1)) = self.prev {
            if seq == s1 + 1 {
                for i in 0..6 {
                    let v = (th[i] - p1[i]).abs() / self.dt;
                    let mut bad = !th[i].is_finite()
                        || v > self.lim.qd_max[i] + self.lim.qdd_max[i] * self.dt;
                    if let Some((s2, p2)) = self.prev2 {
                        if s1 == s2 + 1 {
                            let dd = (th[i] - 2.0 * p1[i] + p2[i]).abs();
                            bad |= dd
                                > 2.0 * self.lim.qdd_max[i] * self.dt * self.dt * (1.0 + 1e-6)
                                    + 1e-12;
                        }
                    }
                    if bad {
                        self.jumps += 1;
                        self.first.get_or_insert(format!(
                            "drive sample {seq} actuator {i}: {} after {} (speed {v:.4})",
                            th[i], p1[i]
                        ));
                    }
                }
                self.checked += 1;
            }
        }
        self.prev2 = self.prev;
        self.prev = Some((seq, th));
    }
}

/// Add one daemon instance's invariant counts to the report.
fn add_instance(rep: &mut RestartSoakReport, inv: &Invariant) {
    rep.violations += inv.s.violations();
    for (code, n) in inv.s.status.iter().enumerate() {
        if *n > 0 {
            *rep.status.entry(code as u64).or_default() += n;
        }
    }
}

/// Run the restart soak (see the module docs).
pub fn soak_restarts(exe: &Path, o: RestartSoakOptions) -> Result<RestartSoakReport, String> {
    if o.kill_every < 10 {
        return Err("--kill-daemon: K must be at least 10 commands".into());
    }
    let t_start = Instant::now();
    let mut rng = Rng::new(o.seed);
    let prefix = format!("motiongen/restart{}x{}", std::process::id(), o.seed);
    let dir = std::env::temp_dir().join(format!(
        "motiongen-restart-{}-{}",
        std::process::id(),
        o.seed
    ));
    let cfg_path = write_config(&dir, &prefix)?;
    let cfg = app_config::load(&cfg_path)?;
    let dt = cfg.daemon.loop_.period_ns as f64 * 1e-9;
    let drive_out = dir.join("drive.stdout");
    let mut drive = Command::new(exe)
        .args(["sim-drive", "--json", "--config"])
        .arg(&cfg_path)
        .args(["--timeout-ms", &o.drive_timeout_ms.to_string()])
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(&drive_out).map_err(|e| e.to_string())?)
        .stderr(Stdio::inherit())
        .spawn()
        .map_err(|e| format!("starting the simulated drive: {e}"))?;
    let mut rep = RestartSoakReport {
        seed: o.seed,
        ..Default::default()
    };
    let counts = Arc::new(ClientCounts::default());
    let stop = Arc::new(AtomicBool::new(false));
    let mut daemon: Option<Child> = None;
    let mut client_thread = None;
    let result = (|| -> Result<(), String> {
        // The drive's samples, read from the joint-state service it publishes.
        let node = crate::joint_state::node("motiongen-restart-soak")?;
        let js_name = crate::sim_drive::joint_state_service(&cfg);
        let t0 = Instant::now();
        let js = loop {
            match crate::joint_state::open_service(&node, &js_name) {
                Ok(s) => break s,
                Err(e) if t0.elapsed() > Duration::from_secs(10) => return Err(e),
                Err(_) => std::thread::sleep(Duration::from_millis(10)),
            }
        };
        let js_sub = js
            .subscriber_builder()
            .buffer_size(motiongen_ipc::qos::ACTUATOR_STATE.subscriber_buffer_size)
            .create()
            .map_err(|e| format!("joint-state subscriber: {e:?}"))?;
        let mut dcheck = DriveCheck {
            lim: DriveLimits::of(&cfg),
            dt,
            prev: None,
            prev2: None,
            checked: 0,
            jumps: 0,
            first: None,
        };
        let mut n_daemon = 0u32;
        let log = |n: u32| dir.join(format!("daemon{n}.stderr"));
        daemon = Some(spawn_daemon(exe, &cfg_path, &log(n_daemon))?);
        let t0 = Instant::now();
        let mon = loop {
            match Client::connect_observer(&prefix) {
                Ok(c) => break c,
                Err(e) if t0.elapsed() > Duration::from_secs(15) => {
                    return Err(format!("monitor: cannot connect: {e}"))
                }
                Err(_) => std::thread::sleep(Duration::from_millis(10)),
            }
        };
        {
            let (c, s, p) = (counts.clone(), stop.clone(), prefix.clone());
            let seed = o.seed;
            client_thread = Some(
                std::thread::Builder::new()
                    .name("soak-client".into())
                    .spawn(move || client_loop(&p, seed, dt, &c, &s))
                    .map_err(|e| e.to_string())?,
            );
        }
        let pick = |rng: &mut Rng| (o.kill_every as f64 * rng.range(0.5, 1.5)).round() as u64;
        let mut inv = Invariant::for_config(&cfg);
        let mut instance_cmds = 0u64;
        let mut kill_after = pick(&mut rng);
        let mut last_seq = 0u64;
        let mut last_rx: Option<Instant> = None;
        let mut newest_drive: Option<[f64; 6]> = None;
        let (mut hold, mut hold_frozen): (Option<[f64; 6]>, bool) = (None, false);
        // Set at a kill: (kill time, spawn time once restarted).
        let mut awaiting_first: Option<(Instant, u64)> = None;
        let mut restart_at: Option<Instant> = None;
        let mut last_cmd_at = Instant::now();
        loop {
            while let Ok(Some(s)) = js_sub.receive() {
                let a = *s.payload();
                let mut th = [0.0; 6];
                th.copy_from_slice(&a.theta[..6]);
                dcheck.push(a.sequence, th);
                // The drive's rest before the new daemon's first command: after the spawn, the
                // θ it holds (repeated exactly); frozen once it moves again (it follows the new
                // daemon — the monitor may read those samples before that daemon's commands).
                if let Some((_, t_spawn_ns)) = awaiting_first {
                    if t_spawn_ns != u64::MAX && !hold_frozen {
                        if newest_drive == Some(th) {
                            hold = Some(th);
                        } else if hold.is_some() {
                            hold_frozen = true;
                        }
                    }
                }
                newest_drive = Some(th);
            }
            let mut cmds: Vec<JointCommand> = Vec::new();
            let _ = mon.drain_commands(|c| cmds.push(*c));
            for c in &cmds {
                if let Some((t_kill, t_spawn_ns)) = awaiting_first {
                    // The killed daemon's last commands may still arrive; the new one
                    // counts from 1 and was stamped after its spawn.
                    if c.timestamp_ns < t_spawn_ns {
                        continue;
                    }
                    awaiting_first = None;
                    let hold_seen = hold.is_some();
                    if c.sequence != 1 {
                        rep.first_command_missed += 1;
                    }
                    let meas = hold.or(newest_drive).unwrap_or([f64::NAN; 6]);
                    (hold, hold_frozen) = (None, false);
                    let dev = (0..6)
                        .map(|i| (c.theta[i] - meas[i]).abs())
                        .fold(0.0, f64::max);
                    rep.max_first_command_dev = rep.max_first_command_dev.max(dev);
                    if dev <= 1e-9 && c.sequence == 1 {
                        rep.restarts_from_drive_state += 1;
                    } else if rep.start_deviations.len() < 10 {
                        let used = std::fs::read_to_string(log(n_daemon))
                            .unwrap_or_default()
                            .lines()
                            .filter(|l| l.contains("start pose") || l.contains("at rest"))
                            .map(str::to_string)
                            .collect::<Vec<_>>();
                        rep.start_deviations.push(format!(
                            "daemon {n_daemon}: first command (sequence {}, status {}, state {}) θ {:?} θ̇ {:?}; the drive's rest θ {meas:?} (hold seen: {}); daemon log: {used:?}",
                            c.sequence,
                            c.status,
                            c.daemon_state,
                            &c.theta[..6],
                            &c.thetad[..6],
                            hold_seen,
                        ));
                    }
                    rep.max_restart_ms =
                        rep.max_restart_ms.max(t_kill.elapsed().as_secs_f64() * 1e3);
                    inv = Invariant::for_config(&cfg);
                    instance_cmds = 0;
                    last_rx = None;
                    kill_after = pick(&mut rng);
                } else if last_seq != 0 && c.sequence <= last_seq {
                    continue; // a stale sample of a previous instance
                }
                last_seq = c.sequence;
                let now = Instant::now();
                if let Some(t) = last_rx {
                    rep.max_gap_ms = rep.max_gap_ms.max((now - t).as_secs_f64() * 1e3);
                }
                last_rx = Some(now);
                last_cmd_at = now;
                inv.check(c);
                rep.commands += 1;
                instance_cmds += 1;
            }
            if inv.s.violations() > 0 && rep.first_violation.is_none() {
                rep.first_violation = inv.s.first_violation.clone();
            }
            // Restart after the delay, as systemd does.
            if let Some(at) = restart_at {
                if Instant::now() >= at {
                    restart_at = None;
                    n_daemon += 1;
                    let t_spawn = monotonic_ns();
                    daemon = Some(spawn_daemon(exe, &cfg_path, &log(n_daemon))?);
                    if let Some((t_kill, _)) = awaiting_first {
                        awaiting_first = Some((t_kill, t_spawn));
                    }
                }
            }
            if let Some(d) = daemon.as_mut() {
                if let Ok(Some(st)) = d.try_wait() {
                    let tail = std::fs::read_to_string(log(n_daemon)).unwrap_or_default();
                    return Err(format!("daemon {n_daemon} exited on its own: {st}\n{tail}"));
                }
            }
            if awaiting_first.is_none() && last_cmd_at.elapsed() > Duration::from_secs(10) {
                return Err("no command from the daemon for 10 s".into());
            }
            if let Some((t_kill, _)) = awaiting_first {
                if t_kill.elapsed() > Duration::from_secs(30) {
                    let tail = std::fs::read_to_string(log(n_daemon)).unwrap_or_default();
                    return Err(format!(
                        "the restarted daemon {n_daemon} published no command within 30 s\n{tail}"
                    ));
                }
            }
            if awaiting_first.is_none() && rep.commands >= o.cycles {
                break;
            }
            if awaiting_first.is_none() && instance_cmds >= kill_after {
                // SIGKILL whatever the daemon is doing.
                match counts.activity.load(Relaxed) {
                    STREAMING => rep.kills_streaming += 1,
                    IN_JOB => rep.kills_in_job += 1,
                    _ => rep.kills_idle += 1,
                }
                if let Some(mut d) = daemon.take() {
                    let _ = d.kill();
                    let _ = d.wait();
                }
                add_instance(&mut rep, &inv);
                inv = Invariant::for_config(&cfg);
                rep.restarts += 1;
                awaiting_first = Some((Instant::now(), u64::MAX));
                restart_at = Some(Instant::now() + Duration::from_millis(o.restart_delay_ms));
                if o.progress {
                    eprintln!(
                        "restart {}: killed after {instance_cmds} commands ({} in all), {:.0} s",
                        rep.restarts,
                        rep.commands,
                        t_start.elapsed().as_secs_f64()
                    );
                }
            }
            std::thread::sleep(Duration::from_micros(500));
        }
        add_instance(&mut rep, &inv);
        rep.jumps = dcheck.jumps;
        rep.drive_samples_checked = dcheck.checked;
        rep.first_jump = dcheck.first.clone();
        Ok(())
    })();
    stop.store(true, Relaxed);
    if let Some(t) = client_thread {
        let _ = t.join();
    }
    // The last daemon: a controlled stop (SIGTERM), then the drive.
    if let Some(mut d) = daemon.take() {
        // SAFETY: kill(2) on our own child's pid.
        unsafe {
            libc::kill(d.id() as i32, libc::SIGTERM);
        }
        let _ = d.wait();
    }
    std::thread::sleep(Duration::from_millis(200));
    // SAFETY: as above.
    unsafe {
        libc::kill(drive.id() as i32, libc::SIGTERM);
    }
    let _ = drive.wait();
    let text = std::fs::read_to_string(&drive_out).unwrap_or_default();
    rep.drive = serde_json::from_str(text.trim()).unwrap_or(json!({"unreadable": text}));
    let c = &counts;
    let g = |a: &AtomicU64| a.load(Relaxed);
    rep.client = json!({
        "streams_done": g(&c.streams_done), "streams_interrupted": g(&c.streams_interrupted),
        "streams_told": g(&c.streams_told), "streams_resumed": g(&c.streams_resumed),
        "jobs_done": g(&c.jobs_done), "jobs_told": g(&c.jobs_told),
        "jobs_ended_otherwise": g(&c.jobs_ended_otherwise), "jobs_refused": g(&c.jobs_refused),
        "job_requests_unanswered": g(&c.job_requests_unanswered),
        "errors": g(&c.errors),
        "last_error": c.last_error.lock().map(|s| s.clone()).unwrap_or_default(),
    });
    rep.seconds = t_start.elapsed().as_secs_f64();
    let _ = std::fs::remove_dir_all(&dir);
    result.map(|()| rep)
}

/// The client thread: streams and path jobs in turn, each from where the robot stands, until
/// `stop`. It learns of a restart only as a client can (see the module docs).
fn client_loop(prefix: &str, seed: u64, dt: f64, c: &ClientCounts, stop: &AtomicBool) {
    let t0 = Instant::now();
    let client = loop {
        match Client::connect(prefix) {
            Ok(cl) => break cl,
            Err(e) if t0.elapsed() > Duration::from_secs(15) => {
                c.error(format!("client: cannot connect: {e}"));
                return;
            }
            Err(_) => std::thread::sleep(Duration::from_millis(10)),
        }
    };
    let mut client = client;
    let mut jobs = match JobClient::connect(prefix) {
        Ok(j) => j,
        Err(e) => {
            c.error(format!("job client: {e}"));
            return;
        }
    };
    let mut rng = Rng::new(seed ^ 0xC11E);
    let mut seq = 0u64;
    let mut job_id = 0u64;
    let mut episode = 0u64;
    while !stop.load(Relaxed) {
        c.activity.store(IDLE, Relaxed);
        let Some(c0) = wait_idle(&client, stop) else {
            break;
        };
        let sign = if rng.unit() < 0.5 { -1.0 } else { 1.0 };
        let r = if episode.is_multiple_of(2) {
            stream_episode(&client, c0, sign, dt, &mut seq, c, stop)
        } else {
            job_id += 1;
            job_episode(&mut client, &mut jobs, c0, sign, job_id, c, stop)
        };
        if let Err(e) = r {
            c.error(e);
        }
        episode += 1;
    }
    c.activity.store(IDLE, Relaxed);
}

/// Wait for a live daemon that no stream or job owns (idle or stale, a command within 20 ms).
fn wait_idle(client: &Client, stop: &AtomicBool) -> Option<JointCommand> {
    let mut last = None;
    let mut since = None;
    while !stop.load(Relaxed) {
        let _ = client.drain_commands(|x| last = Some(*x));
        if let Some(x) = last {
            let fresh = monotonic_ns().saturating_sub(x.timestamp_ns) < 20_000_000;
            let calm = x.daemon_state == DaemonState::Idle as u32
                || x.daemon_state == DaemonState::Stale as u32;
            if fresh && calm {
                // 50 ms of it: the new daemon's job thread is up by then.
                let s = *since.get_or_insert_with(Instant::now);
                if s.elapsed() > Duration::from_millis(50) {
                    return Some(x);
                }
            } else {
                since = None;
            }
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    None
}

/// The quintic rest-to-rest blend s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ and its first two derivatives in τ.
fn quintic(tau: f64) -> (f64, f64, f64) {
    let t = tau.clamp(0.0, 1.0);
    (
        t * t * t * (10.0 - 15.0 * t + 6.0 * t * t),
        30.0 * t * t * (1.0 - t) * (1.0 - t),
        60.0 * t * (1.0 - t) * (1.0 - 2.0 * t),
    )
}

/// One track stream: 15 mm out in x and back (1 s each way, rest to rest), the end flag on
/// the last sample. If the daemon goes silent or restarts meanwhile, the client keeps
/// streaming (the path's samples, then its last one) until a new daemon answers: status 7
/// (told) or accepted (resumed — only where its pose is within the jump tolerance of the
/// robot's).
fn stream_episode(
    client: &Client,
    c0: JointCommand,
    sign: f64,
    dt: f64,
    seq: &mut u64,
    c: &ClientCounts,
    stop: &AtomicBool,
) -> Result<(), String> {
    c.activity.store(STREAMING, Relaxed);
    let x0 = [c0.x[0], c0.x[1], c0.x[2], c0.x[3], c0.x[4]];
    let (amp, leg_s) = (0.015 * sign, 1.0);
    let n = (2.0 * leg_s / dt).round() as u64 + 1;
    let sample = |k: u64| -> ([f64; 5], [f64; 5], [f64; 5]) {
        let t = (k.min(n - 1)) as f64 * dt;
        let (tau, back) = if t <= leg_s {
            (t / leg_s, false)
        } else {
            ((t - leg_s) / leg_s, true)
        };
        let (s, ds, dds) = quintic(tau);
        let (s, ds, dds) = if back {
            (1.0 - s, -ds, -dds)
        } else {
            (s, ds, dds)
        };
        let mut y = x0;
        y[0] += amp * s;
        let mut yd = [0.0; 5];
        yd[0] = amp * ds / leg_s;
        let mut ydd = [0.0; 5];
        ydd[0] = amp * dds / (leg_s * leg_s);
        (y, yd, ydd)
    };
    let period_ns = (dt * 1e9).round() as u64;
    let mut next = monotonic_ns();
    let mut last_cmd_seq = c0.sequence;
    let mut last_cmd_at = Instant::now();
    let mut broken = false; // the daemon went silent or restarted
    let mut restarted = false;
    let mut end_seq = 0;
    let t_begin = Instant::now();
    let mut k = 0u64;
    loop {
        if stop.load(Relaxed) {
            return Ok(());
        }
        if k < n || broken {
            let (y, yd, ydd) = sample(k);
            *seq += 1;
            let mut sp = TaskSetpoint::new(*seq, monotonic_ns(), SetpointMode::Track, y, yd, ydd);
            if k + 1 == n && !broken {
                sp = sp.end_of_stream();
                end_seq = *seq;
            }
            let _ = client.send_setpoint(&sp);
            k += 1;
        }
        next += period_ns;
        sleep_until_ns(next);
        if monotonic_ns() > next + 100 * period_ns {
            next = monotonic_ns();
        }
        let mut outcome = None;
        let _ = client.drain_commands(|x| {
            if x.sequence < last_cmd_seq {
                restarted = true;
            }
            last_cmd_seq = x.sequence;
            last_cmd_at = Instant::now();
            if restarted && outcome.is_none() && x.setpoint_sequence != 0 {
                // The new daemon's answer to a sample of this stream.
                // (Its first command is the robot's state, status HOLDING, whatever arrived:
                // no answer yet.)
                if x.status == codes::REJECT_STREAM_START {
                    outcome = Some(true);
                } else if x.daemon_state == DaemonState::Tracking as u32
                    && (x.status == codes::OK || x.status == codes::TRACK_PARTIAL)
                {
                    outcome = Some(false);
                }
            }
            if !broken && end_seq != 0 && x.setpoint_sequence >= end_seq {
                let tracking = x.daemon_state == DaemonState::Tracking as u32;
                if !tracking && outcome.is_none() {
                    outcome = Some(false);
                }
            }
        });
        if restarted && !broken {
            broken = true;
        }
        if !broken && last_cmd_at.elapsed() > Duration::from_millis(50) {
            broken = true;
        }
        match outcome {
            Some(told) if broken => {
                c.streams_interrupted.fetch_add(1, Relaxed);
                if told {
                    c.streams_told.fetch_add(1, Relaxed);
                } else {
                    c.streams_resumed.fetch_add(1, Relaxed);
                }
                return Ok(());
            }
            Some(_) => {
                c.streams_done.fetch_add(1, Relaxed);
                return Ok(());
            }
            None => {}
        }
        if t_begin.elapsed() > Duration::from_secs(60) {
            return Err("a stream got no answer from any daemon within 60 s".into());
        }
    }
}

/// One path job: 15 mm in x, 15 mm in y and straight back, from where the robot stands
/// (20 mm/s; a closed path, so the soak does not wander off); submit, start, watch the status
/// with [`JobWatch`] until it ends or the daemon restarted.
fn job_episode(
    client: &mut Client,
    jobs: &mut JobClient,
    c0: JointCommand,
    sign: f64,
    job_id: u64,
    c: &ClientCounts,
    stop: &AtomicBool,
) -> Result<(), String> {
    c.activity.store(IN_JOB, Relaxed);
    let x0 = [c0.x[0], c0.x[1], c0.x[2], c0.x[3], c0.x[4]];
    let mut w1 = x0;
    w1[0] += 0.015 * sign;
    let mut w2 = w1;
    w2[1] += 0.015 * sign;
    let spec = JobSpec {
        waypoints: vec![x0, w1, w2, x0],
        v_max_m_s: 0.02,
        v_max_rad_s: 0.2,
        t_acc_s: 0.1,
        t_jerk_s: 0.02,
        start_phi_z: None,
        phi_z_hints: None,
    };
    let mut watch = JobWatch::new(job_id);
    // Every status record read from here on goes through the watch.
    if let Some(s) = client.latest_status() {
        watch.update(&s);
    }
    let reply = match jobs.submit(job_id, &spec, Duration::from_secs(10)) {
        Ok(r) => r,
        Err(_) => {
            c.job_requests_unanswered.fetch_add(1, Relaxed);
            return Ok(());
        }
    };
    if reply.result != codes::JOB_OK {
        c.jobs_refused.fetch_add(1, Relaxed);
        return Ok(());
    }
    match jobs.simple(
        motiongen_client::JobRequestKind::Start,
        job_id,
        Duration::from_secs(5),
    ) {
        Ok(r) if r.result == codes::JOB_OK => {}
        Ok(_) => {
            c.jobs_refused.fetch_add(1, Relaxed);
            return Ok(());
        }
        Err(_) => {
            c.job_requests_unanswered.fetch_add(1, Relaxed);
        }
    }
    let t0 = Instant::now();
    while !stop.load(Relaxed) {
        if let Some(s) = client.latest_status() {
            match watch.update(&s) {
                JobProgress::DaemonRestarted => {
                    c.jobs_told.fetch_add(1, Relaxed);
                    return Ok(());
                }
                JobProgress::Ended { state, .. } => {
                    if state == JobState::Done {
                        c.jobs_done.fetch_add(1, Relaxed);
                    } else {
                        c.jobs_ended_otherwise.fetch_add(1, Relaxed);
                    }
                    return Ok(());
                }
                JobProgress::Active(_) | JobProgress::Other => {}
            }
        }
        if t0.elapsed() > Duration::from_secs(60) {
            return Err(format!("job {job_id}: no end within 60 s"));
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    Ok(())
}
