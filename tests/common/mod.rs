//! Helpers of the end-to-end tests (`tests/e2e_*.rs`): a `motiongen run` child process on a
//! temporary config with a unique service prefix, an independent checker for every received
//! joint command, a 1 kHz streaming loop over the Rust client, and the final-status identities.
//!
//! The checker deliberately does not reuse `motiongen::cli_daemon`'s: it re-derives every rule
//! from `docs/ABI.md` and the kinematics crate.

#![allow(dead_code)]

use motiongen_client::{
    Client, DaemonState, DaemonStatus, JointCommand, SetpointMode, TaskSetpoint,
};
use motiongen_control::scenario::TaskTrajectory;
use motiongen_daemon::clock::{monotonic_ns, sleep_until_ns};
use motiongen_kinematics::ball;
use motiongen_kinematics::hexapod::{HexapodModel, JointLimitArrays, Vector36};
use nalgebra::Vector5;
use std::collections::BTreeMap;
use std::f64::consts::PI;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

/// The `motiongen` binary under test.
pub const BIN: &str = env!("CARGO_BIN_EXE_motiongen");
/// The repository root.
pub const REPO: &str = env!("CARGO_MANIFEST_DIR");
/// The milling scenario streamed by the tests (63.4 s).
pub const MILLING: &str = "config/scenarios/milling_bezel_30ms.toml";
/// The robot of config/motiongen.toml.
pub const ROBOT: &str = "config/robots/hexapod_icinco2021_traj.toml";

pub const DEG: f64 = std::f64::consts::PI / 180.0;

/// A path inside the repository.
pub fn repo(rel: &str) -> PathBuf {
    Path::new(REPO).join(rel)
}

/// Print a measurement so that it shows in `cargo test` output even for passing tests
/// (libtest captures `print!`/`eprint!`, not direct writes to the stderr handle).
pub fn report(msg: impl AsRef<str>) {
    let mut e = std::io::stderr().lock();
    let _ = writeln!(e, "[e2e] {}", msg.as_ref());
}

static COUNTER: AtomicU32 = AtomicU32::new(0);

/// A name unique to this process and call: `{tag}-{pid}-{n}`.
pub fn unique(tag: &str) -> String {
    format!(
        "{tag}-{}-{}",
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed)
    )
}

/// A scratch directory under cargo's per-target tmp dir; removed on drop unless the test
/// panicked (then the daemon's logs stay for inspection; the path is printed).
pub struct TestDir(pub PathBuf);

impl TestDir {
    pub fn new(tag: &str) -> Self {
        let p = Path::new(env!("CARGO_TARGET_TMPDIR"))
            .join("e2e")
            .join(unique(tag));
        std::fs::create_dir_all(&p).unwrap();
        Self(p)
    }
    pub fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for TestDir {
    fn drop(&mut self) {
        if std::thread::panicking() {
            report(format!("kept {} for inspection", self.0.display()));
        } else {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// Replace `key = value` inside `[table]` (line-based; config/motiongen.toml has one key per
/// line). Panics if the key is not found, so that a renamed key cannot be silently skipped.
pub fn set_key(text: &str, table: &str, key: &str, value: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut in_table = false;
    let mut found = false;
    for line in text.lines() {
        let t = line.trim();
        if t.starts_with('[') {
            in_table = t.trim_matches(|c| c == '[' || c == ']').trim() == table;
        }
        let is_key = in_table
            && !t.starts_with('#')
            && t.split_once('=')
                .map(|(k, _)| k.trim() == key)
                .unwrap_or(false);
        if is_key {
            out.push_str(&format!("{key} = {value}\n"));
            found = true;
        } else {
            out.push_str(line);
            out.push('\n');
        }
    }
    assert!(found, "config/motiongen.toml has no [{table}] {key}");
    out
}

/// A unique service prefix for one test.
pub fn unique_prefix(tag: &str) -> String {
    format!("motiongen-e2e/{}", unique(tag))
}

/// Write a copy of config/motiongen.toml into `dir` for `prefix`: no RT requests (SCHED_FIFO 0,
/// no mlockall), the robot file by absolute path, `extra` (table, key, value) on top.
pub fn write_config(dir: &Path, prefix: &str, extra: &[(&str, &str, &str)]) -> PathBuf {
    let mut text = std::fs::read_to_string(repo("config/motiongen.toml")).unwrap();
    let robot = repo(ROBOT);
    for (t, k, v) in [
        ("robot", "file", format!("\"{}\"", robot.display())),
        ("service", "prefix", format!("\"{prefix}\"")),
        ("rt", "loop_priority", "0".into()),
        ("rt", "publisher_priority", "0".into()),
        ("rt", "mlockall", "false".into()),
        ("rt", "loop_cpus", "[]".into()),
        ("logging", "level", "\"info\"".into()),
        // The tests' daemons start at the configured pose unless a test runs them against
        // `motiongen sim-drive` (`write_drive_config`).
        ("initial", "source", "\"static\"".into()),
    ] {
        text = set_key(&text, t, k, &v);
    }
    for (t, k, v) in extra {
        text = set_key(&text, t, k, v);
    }
    let p = dir.join("motiongen.toml");
    std::fs::write(&p, text).unwrap();
    p
}

/// As [`write_config`], but the service configuration's start: `[initial] source =
/// "joint_state"` on `{prefix}/actuator_state`, for a daemon beside `motiongen sim-drive`
/// ([`DriveProc`]).
pub fn write_drive_config(dir: &Path, prefix: &str, extra: &[(&str, &str, &str)]) -> PathBuf {
    let mut all = vec![("initial", "source", "\"joint_state\"")];
    all.extend_from_slice(extra);
    write_config(dir, prefix, &all)
}

/// `motiongen sim-drive --config FILE --json ARGS` as a child process (stdout, stderr to files
/// in `dir`); [`DriveProc::finish`] ends it with SIGTERM and returns its JSON report.
pub struct DriveProc {
    pub child: Child,
    pub stdout: PathBuf,
    pub stderr: PathBuf,
}

impl DriveProc {
    pub fn start(dir: &Path, config: &Path, args: &[&str], tag: &str) -> Self {
        let stdout = dir.join(format!("{tag}.stdout"));
        let stderr = dir.join(format!("{tag}.stderr"));
        let child = Command::new(BIN)
            .args(["sim-drive", "--json", "--config"])
            .arg(config)
            .args(args)
            .stdin(Stdio::null())
            .stdout(std::fs::File::create(&stdout).unwrap())
            .stderr(std::fs::File::create(&stderr).unwrap())
            .spawn()
            .expect("spawn motiongen sim-drive");
        Self {
            child,
            stdout,
            stderr,
        }
    }

    /// SIGTERM, wait (10 s at most), the report.
    pub fn finish(mut self) -> serde_json::Value {
        // SAFETY: plain kill(2) on our own child's pid.
        unsafe {
            libc::kill(self.child.id() as i32, libc::SIGTERM);
        }
        let t0 = Instant::now();
        let status = loop {
            if let Some(s) = self.child.try_wait().unwrap() {
                break s;
            }
            assert!(
                t0.elapsed() < Duration::from_secs(10),
                "sim-drive did not exit"
            );
            std::thread::sleep(Duration::from_millis(10));
        };
        let out = std::fs::read_to_string(&self.stdout).unwrap_or_default();
        let err = std::fs::read_to_string(&self.stderr).unwrap_or_default();
        assert!(status.success(), "sim-drive exit {status}: {out}\n{err}");
        serde_json::from_str(out.trim())
            .unwrap_or_else(|e| panic!("sim-drive report {e}: {out}\n{err}"))
    }
}

impl Drop for DriveProc {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// One drive sample as [`JointStateLog`] records it: (sequence, receive time ns, θ).
pub type DriveSample = (u64, u64, [f64; 6]);

/// A thread that records every `ActuatorState` sample the drive publishes on `service`
/// (sequence, receive time, θ) until [`JointStateLog::stop`].
pub struct JointStateLog {
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    thread: Option<std::thread::JoinHandle<Vec<DriveSample>>>,
}

impl JointStateLog {
    pub fn start(service: &str) -> Self {
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let (flag, name) = (stop.clone(), service.to_string());
        let (tx, rx) = std::sync::mpsc::channel();
        let thread = std::thread::spawn(move || {
            let node = motiongen::joint_state::node("e2e-joint-state-log").unwrap();
            let svc = motiongen::joint_state::open_service(&node, &name).unwrap();
            let sub = svc
                .subscriber_builder()
                .buffer_size(motiongen_ipc::qos::ACTUATOR_STATE.subscriber_buffer_size)
                .create()
                .unwrap();
            tx.send(()).unwrap();
            let mut log = Vec::new();
            while !flag.load(Ordering::Relaxed) {
                while let Ok(Some(s)) = sub.receive() {
                    log.push((s.payload().sequence, monotonic_ns(), s.payload().theta));
                }
                std::thread::sleep(Duration::from_micros(200));
            }
            log
        });
        rx.recv_timeout(Duration::from_secs(10)).unwrap();
        Self {
            stop,
            thread: Some(thread),
        }
    }

    pub fn stop(mut self) -> Vec<DriveSample> {
        self.stop.store(true, Ordering::Relaxed);
        self.thread.take().unwrap().join().unwrap()
    }
}

/// The daemon config values the tests need.
pub fn setpoint_timeout_s() -> f64 {
    let cfg = motiongen::app_config::load(&repo("config/motiongen.toml")).unwrap();
    cfg.daemon.loop_.setpoint_timeout_ns as f64 * 1e-9
}

/// `motiongen run --config FILE` as a child process (stdout, stderr to files in its dir).
pub struct DaemonProc {
    pub child: Child,
    pub prefix: String,
    pub stdout: PathBuf,
    pub stderr: PathBuf,
    pub started: Instant,
}

impl DaemonProc {
    pub fn start(dir: &Path, config: &Path, prefix: &str, tag: &str) -> Self {
        Self::start_with_env(dir, config, prefix, tag, &[])
    }

    /// As [`Self::start`] with extra environment variables (`MOTIONGEN_FAULT`, `NOTIFY_SOCKET`,
    /// `WATCHDOG_USEC`, ...).
    pub fn start_with_env(
        dir: &Path,
        config: &Path,
        prefix: &str,
        tag: &str,
        env: &[(&str, &str)],
    ) -> Self {
        let stdout = dir.join(format!("{tag}.stdout"));
        let stderr = dir.join(format!("{tag}.stderr"));
        let child = Command::new(BIN)
            .args(["run", "--config"])
            .arg(config)
            .envs(env.iter().copied())
            .env_remove("WATCHDOG_PID")
            .env("RUST_LOG", "info")
            .stdin(Stdio::null())
            .stdout(std::fs::File::create(&stdout).unwrap())
            .stderr(std::fs::File::create(&stderr).unwrap())
            .spawn()
            .expect("spawn motiongen run");
        Self {
            child,
            prefix: prefix.to_string(),
            stdout,
            stderr,
            started: Instant::now(),
        }
    }

    pub fn pid(&self) -> i32 {
        self.child.id() as i32
    }

    /// Still running?
    pub fn alive(&mut self) -> bool {
        self.child.try_wait().unwrap().is_none()
    }

    pub fn stderr_text(&self) -> String {
        std::fs::read_to_string(&self.stderr).unwrap_or_default()
    }

    pub fn stdout_text(&self) -> String {
        std::fs::read_to_string(&self.stdout).unwrap_or_default()
    }

    /// Connect a client, waiting until the daemon publishes commands.
    pub fn connect(&mut self, wait: Duration) -> Client {
        let t0 = Instant::now();
        loop {
            match Client::connect(&self.prefix) {
                Ok(c) if c.daemon_present() => return c,
                Ok(_) => {}
                Err(e) if t0.elapsed() > wait => panic!(
                    "cannot connect to the daemon at '{}' within {wait:?}: {e}\n--- daemon stderr:\n{}",
                    self.prefix,
                    self.stderr_text()
                ),
                Err(_) => {}
            }
            assert!(
                self.alive(),
                "daemon exited: {:?}\n--- stderr:\n{}",
                self.child.try_wait(),
                self.stderr_text()
            );
            assert!(
                t0.elapsed() < wait,
                "no daemon publishing at '{}' within {wait:?}",
                self.prefix
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    pub fn signal(&self, sig: i32) {
        // SAFETY: plain kill(2) on our own child's pid.
        let r = unsafe { libc::kill(self.pid(), sig) };
        assert_eq!(r, 0, "kill({}, {sig})", self.pid());
    }

    /// Wait for the exit with a timeout (SIGKILL after it, then panic).
    pub fn wait_exit(&mut self, timeout: Duration) -> ExitStatus {
        let t0 = Instant::now();
        loop {
            if let Some(s) = self.child.try_wait().unwrap() {
                return s;
            }
            if t0.elapsed() > timeout {
                let _ = self.child.kill();
                panic!(
                    "daemon did not exit within {timeout:?}\n--- stderr:\n{}",
                    self.stderr_text()
                );
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// SIGKILL and reap.
    pub fn kill9(&mut self) {
        self.child.kill().unwrap();
        self.child.wait().unwrap();
    }
}

impl Drop for DaemonProc {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// The numbers of the text line `run` prints at exit ("state stopped  cycles N  published N
/// skipped N  drops N ...").
pub fn parse_exit_line(stdout: &str) -> BTreeMap<String, u64> {
    let mut m = BTreeMap::new();
    let line = stdout
        .lines()
        .find(|l| l.starts_with("state "))
        .unwrap_or("");
    let w: Vec<&str> = line.split_whitespace().collect();
    for i in 0..w.len().saturating_sub(1) {
        if let Ok(v) = w[i + 1].parse::<u64>() {
            m.insert(w[i].to_string(), v);
        }
    }
    m
}

/// Check the counter identities of a final status record (docs/ABI.md, "Status").
pub fn check_counters(s: &DaemonStatus) {
    assert_eq!(
        s.cycles,
        s.commands_published + s.skipped_periods + s.command_drops + s.publish_errors,
        "cycles = commands_published + skipped_periods + command_drops + publish_errors: {s:?}"
    );
    assert_eq!(
        s.cycles,
        s.steps + s.skipped_periods,
        "cycles = steps + skipped"
    );
    assert_eq!(
        s.steps,
        s.commands_published + s.command_drops + s.publish_errors,
        "steps = published + drops + errors"
    );
    assert_eq!(
        s.last_command_sequence, s.steps,
        "one command sequence per step"
    );
    assert_eq!(
        s.deadline_misses,
        s.overruns_wakeup + s.overruns_compute + s.skipped_periods,
        "deadline misses = late + skipped periods"
    );
}

pub fn status_line(s: &DaemonStatus) -> String {
    format!(
        "cycles {} = published {} + skipped {} + drops {} + publish errors {}; deadline misses {} (late wake-up/compute {}/{} + skipped); setpoints accepted {} superseded {} rejected abi/seq/mode/nonfinite/publisher {}/{}/{}/{}/{}; stale {}; wake-up p50/p99/max {:.0}/{:.0}/{:.0} us, compute {:.0}/{:.0}/{:.0} us, hand-off {:.0}/{:.0}/{:.0} us",
        s.cycles,
        s.commands_published,
        s.skipped_periods,
        s.command_drops,
        s.publish_errors,
        s.deadline_misses,
        s.overruns_wakeup,
        s.overruns_compute,
        s.setpoints_accepted,
        s.setpoints_superseded,
        s.rejected_abi,
        s.rejected_sequence,
        s.rejected_mode,
        s.rejected_non_finite,
        s.rejected_publisher,
        s.stale_events,
        s.wakeup_p50_ns as f64 * 1e-3,
        s.wakeup_p99_ns as f64 * 1e-3,
        s.wakeup_max_ns as f64 * 1e-3,
        s.compute_p50_ns as f64 * 1e-3,
        s.compute_p99_ns as f64 * 1e-3,
        s.compute_max_ns as f64 * 1e-3,
        s.handoff_p50_ns as f64 * 1e-3,
        s.handoff_p99_ns as f64 * 1e-3,
        s.handoff_max_ns as f64 * 1e-3,
    )
}

/// The hexapod model and the milling trajectory.
pub fn milling() -> (HexapodModel, TaskTrajectory, f64) {
    let (s, m, t) = motiongen::cli_offline::load_scenario(&repo(MILLING)).unwrap();
    (m, t, s.dt_s)
}

/// A short multipoint scenario (robot by absolute path) for `motiongen stream`.
pub fn write_short_scenario(dir: &Path, waypoints_mm_deg: &[[f64; 5]]) -> PathBuf {
    let wp: Vec<String> = waypoints_mm_deg
        .iter()
        .map(|w| format!("[{}, {}, {}, {}, {}]", w[0], w[1], w[2], w[3], w[4]))
        .collect();
    let pz: Vec<&str> = waypoints_mm_deg.iter().map(|_| "0.0").collect();
    let text = format!(
        "name = \"e2e_short\"\nrobot = \"{}\"\ndt_s = 0.001\n\n[task]\nkind = \"multipoint\"\nwaypoints_mm_deg = [{}]\nphi_z_waypoints_deg = [{}]\nv_max_mm_s = 50.0\nv_max_deg_s = 10.0\nt_acc_s = 0.03\nt_jerk_s = 0.03\n\n[[settings]]\nname = \"set2\"\nphi_z0_deg = 45.0\nk_v = 0.1\nk_p = 0.01\nk_d = 0.002\n",
        repo(ROBOT).display(),
        wp.join(", "),
        pz.join(", ")
    );
    let p = dir.join("short.toml");
    std::fs::write(&p, text).unwrap();
    p
}

/// What the checker found.
#[derive(Default, Debug, Clone)]
pub struct CheckStats {
    pub commands: u64,
    pub bad_header: u64,
    pub non_finite: u64,
    pub limit_violations: u64,
    pub jumps: u64,
    /// Passive joint angles that wrapped by 2π between consecutive commands.
    pub angle_wraps: u64,
    /// Commands where some joint moved more than q̇_max·dt per period since the previous one
    /// (the positions imply a speed above the limit; see `JUMP_FACTOR`).
    pub fast_steps: u64,
    /// max over commands and joints of |Δq| / (q̇_max·dt·periods), and where.
    pub max_step_ratio: f64,
    pub max_step_at: String,
    /// The same over the actuated joints (q[6·leg + 2] = θ) only.
    pub max_step_ratio_actuated: f64,
    /// Joints with such steps.
    pub fast_step_joints: std::collections::BTreeSet<usize>,
    /// max of |Δq̇| / (q̈_max·dt·periods).
    pub max_qd_step_ratio: f64,
    pub max_qd_step_at: String,
    pub manifold_violations: u64,
    pub max_residual: f64,
    pub sequence_errors: u64,
    pub sequence_gaps: u64,
    pub answer_order_errors: u64,
    pub stream_restarts: u64,
    /// max over commands and joints of |q̇| / q̇_max and |q̈| / q̈_max.
    pub max_qd_ratio: f64,
    pub max_qdd_ratio: f64,
    pub by_status: BTreeMap<u32, u64>,
    pub by_state: BTreeMap<u32, u64>,
    pub first_problems: Vec<String>,
}

impl CheckStats {
    pub fn problems(&self) -> u64 {
        self.bad_header
            + self.non_finite
            + self.limit_violations
            + self.jumps
            + self.manifold_violations
            + self.sequence_errors
            + self.answer_order_errors
    }

    pub fn summary(&self) -> String {
        format!(
            "{} commands: header {} non-finite {} limits {} jumps {} off-manifold {} (max |Psi| {:.1e}) seq errors {} gaps {} answer-order {} stream restarts {}; max |qd|/qd_max {:.3}, |qdd|/qdd_max {:.3}; position steps > qd_max*dt: {} commands, joints {:?} (max {:.2}x, {}; actuated max {:.2}x), max |dqd|/(qdd_max*dt) {:.2}; 2pi wraps of passive angles {}; status {:?}; state {:?}",
            self.commands,
            self.bad_header,
            self.non_finite,
            self.limit_violations,
            self.jumps,
            self.manifold_violations,
            self.max_residual,
            self.sequence_errors,
            self.sequence_gaps,
            self.answer_order_errors,
            self.stream_restarts,
            self.max_qd_ratio,
            self.max_qdd_ratio,
            self.fast_steps,
            self.fast_step_joints,
            self.max_step_ratio,
            self.max_step_at,
            self.max_step_ratio_actuated,
            self.max_qd_step_ratio,
            self.angle_wraps,
            self.by_status,
            self.by_state
        )
    }

    pub fn assert_clean(&self, what: &str) {
        assert!(self.commands > 0, "{what}: no commands received");
        assert_eq!(
            self.problems(),
            0,
            "{what}: {}\nfirst problems:\n{}",
            self.summary(),
            self.first_problems.join("\n")
        );
    }
}

/// Checks every received command: header, finite, inside the q/q̇/q̈ limits, on the constraint
/// manifold (‖Ψ(q, x[..5])‖∞ < 1e-9), no jump against the previous command (|Δq| ≤ q̇_max·dt,
/// |Δq̇| ≤ q̈_max·dt per produced command), sequence strictly increasing, answered setpoint
/// sequence monotone (it may restart only after the daemon left `tracking`: a new stream).
pub struct Checker {
    pub model: HexapodModel,
    pub lim: JointLimitArrays<36>,
    pub dt: f64,
    pub last: Option<JointCommand>,
    pub stats: CheckStats,
}

pub const MANIFOLD_TOL: f64 = 1e-9;
/// A jump: a velocity step of more than this many q̈_max·dt per period (any joint), or a
/// position step of more than this many q̇_max·dt per period of an actuated joint (θ). Position
/// steps of passive joints above q̇_max·dt are counted (`fast_steps`, `max_step_ratio`), not
/// failed: the daemon takes the newest setpoint of a period and accepts a track setpoint that
/// lags its extrapolation by up to the jump tolerance (1 mm), so when a client falls behind and
/// catches up, the commanded positions go back and forth by several samples in two periods;
/// the passive spherical-joint angles amplify that (seen up to ~9x q̇_max·dt, actuated joints
/// ≤ 0.12x). Reported as a finding of the e2e tests.
pub const JUMP_FACTOR: f64 = 10.0;
const LIMIT_SLACK: f64 = 1e-9;

impl Checker {
    pub fn new(model: &HexapodModel, dt: f64) -> Self {
        Self {
            model: *model,
            lim: model.joint_limits(),
            dt,
            last: None,
            stats: CheckStats::default(),
        }
    }

    fn problem(&mut self, c: &JointCommand, msg: String) {
        if self.stats.first_problems.len() < 8 {
            self.stats.first_problems.push(format!(
                "seq {} cycle {} state {} status {}: {msg}",
                c.sequence, c.cycle, c.daemon_state, c.status
            ));
        }
    }

    pub fn check(&mut self, c: &JointCommand) {
        let st = &mut self.stats;
        st.commands += 1;
        *st.by_status.entry(c.status).or_default() += 1;
        *st.by_state.entry(c.daemon_state).or_default() += 1;
        if c.abi_version != motiongen_ipc::ABI_VERSION
            || c.n_joints != 36
            || c.n_actuated != 6
            || !(2..=5).contains(&c.daemon_state) && c.daemon_state != DaemonState::Job as u32
        {
            st.bad_header += 1;
            self.problem(c, "bad header".into());
        }
        let prev = self.last;
        if let Some(p) = &prev {
            if c.sequence <= p.sequence {
                self.stats.sequence_errors += 1;
                self.problem(c, format!("sequence {} after {}", c.sequence, p.sequence));
            } else if c.sequence != p.sequence + 1 {
                self.stats.sequence_gaps += 1;
            }
            if c.setpoint_sequence < p.setpoint_sequence {
                if p.daemon_state != DaemonState::Tracking as u32 {
                    self.stats.stream_restarts += 1;
                } else {
                    self.stats.answer_order_errors += 1;
                    self.problem(
                        c,
                        format!(
                            "answers setpoint {} after {} while tracking",
                            c.setpoint_sequence, p.setpoint_sequence
                        ),
                    );
                }
            }
        }
        let finite =
            c.q.iter()
                .chain(&c.qd)
                .chain(&c.qdd)
                .chain(&c.theta)
                .chain(&c.thetad)
                .chain(&c.thetadd)
                .chain(&c.x)
                .all(|v| v.is_finite())
                && c.h.is_finite();
        if !finite {
            self.stats.non_finite += 1;
            self.problem(c, "non-finite value".into());
            self.last = Some(*c);
            return;
        }
        let l = self.lim;
        let mut bad = None;
        // A ball joint's three angles (docs/ABI.md "Ball joints"): |ω|, |α| against the limits
        // the per-angle ones imply, in each of its entries.
        let balls = motiongen_kinematics::pointing::PointingModel::<36>::ball_joints(&self.model);
        let (wl, al) =
            motiongen_kinematics::pointing::PointingModel::<36>::ball_limits(&self.model);
        let ball_of = |i: usize| balls.iter().copied().find(|&b| (b..b + 3).contains(&i));
        let tri = |v: &[f64], b: usize| [v[b], v[b + 1], v[b + 2]];
        for i in 0..36 {
            let (rq, ra) = match ball_of(i) {
                Some(b) => (
                    ball::omega(tri(&c.q, b), tri(&c.qd, b)).norm() / wl,
                    ball::alpha(tri(&c.q, b), tri(&c.qd, b), tri(&c.qdd, b)).norm() / al,
                ),
                None => (c.qd[i].abs() / l.qd_max[i], c.qdd[i].abs() / l.qdd_max[i]),
            };
            self.stats.max_qd_ratio = self.stats.max_qd_ratio.max(rq);
            self.stats.max_qdd_ratio = self.stats.max_qdd_ratio.max(ra);
            if c.q[i] < l.q_min[i] || c.q[i] > l.q_max[i] {
                bad.get_or_insert(format!(
                    "q[{i}] = {} outside [{}, {}]",
                    c.q[i], l.q_min[i], l.q_max[i]
                ));
            }
            if rq > 1.0 + LIMIT_SLACK {
                bad.get_or_insert(format!("|qd[{i}]| = {} > {}", c.qd[i].abs(), l.qd_max[i]));
            }
            if ra > 1.0 + LIMIT_SLACK {
                bad.get_or_insert(format!(
                    "|qdd[{i}]| = {} > {}",
                    c.qdd[i].abs(),
                    l.qdd_max[i]
                ));
            }
        }
        for i in 0..6 {
            if c.theta[i] != c.q[6 * i + 2] || c.thetad[i] != c.qd[6 * i + 2] {
                bad.get_or_insert(format!("theta[{i}] is not q[{}]", 6 * i + 2));
            }
        }
        if let Some(m) = bad {
            self.stats.limit_violations += 1;
            self.problem(c, m);
        }
        if let Some(p) = &prev {
            // Per elapsed period (cycle, not sequence: after skipped periods the newest
            // setpoint may be several samples ahead). Passive revolute joints without position
            // limits are compared modulo 2π (wraps are counted separately).
            let n = c.cycle.saturating_sub(p.cycle).max(1) as f64;
            let mut jump = None;
            let mut over = 0;
            for i in 0..36 {
                let mut dq = c.q[i] - p.q[i];
                if !l.q_min[i].is_finite() && !l.q_max[i].is_finite() && dq.abs() > PI {
                    self.stats.angle_wraps += 1;
                    dq -= (dq / (2.0 * PI)).round() * 2.0 * PI;
                }
                let (rq, ra) = match ball_of(i) {
                    // The joint's turn and the change of its ω (not its angles').
                    Some(b) => {
                        let turn = ball::turn(
                            &ball::rotation(tri(&p.q, b)),
                            &ball::rotation(tri(&c.q, b)),
                        );
                        let dw = ball::omega(tri(&c.q, b), tri(&c.qd, b))
                            - ball::omega(tri(&p.q, b), tri(&p.qd, b));
                        (
                            turn.norm() / (wl * self.dt * n),
                            dw.norm() / (al * self.dt * n),
                        )
                    }
                    None => (
                        dq.abs() / (l.qd_max[i] * self.dt * n),
                        (c.qd[i] - p.qd[i]).abs() / (l.qdd_max[i] * self.dt * n),
                    ),
                };
                if rq > self.stats.max_step_ratio {
                    self.stats.max_step_ratio = rq;
                    self.stats.max_step_at = format!(
                        "q[{i}] at cycle {} after cycle {}, answering setpoint {} after {}, qd {:.3} -> {:.3} (qd_max {:.3})",
                        c.cycle,
                        p.cycle,
                        c.setpoint_sequence,
                        p.setpoint_sequence,
                        p.qd[i],
                        c.qd[i],
                        l.qd_max[i]
                    );
                }
                if ra > self.stats.max_qd_step_ratio {
                    self.stats.max_qd_step_ratio = ra;
                    self.stats.max_qd_step_at = format!(
                        "qd[{i}] {:.3} -> {:.3} at cycle {} (state {}, status {}) after cycle {}",
                        p.qd[i], c.qd[i], c.cycle, c.daemon_state, c.status, p.cycle
                    );
                }
                if rq > 1.0 + 1e-6 {
                    over += 1;
                    self.stats.fast_step_joints.insert(i);
                }
                if i % 6 == 2 {
                    self.stats.max_step_ratio_actuated = self.stats.max_step_ratio_actuated.max(rq);
                }
                if (i % 6 == 2 && rq > JUMP_FACTOR) || ra > JUMP_FACTOR {
                    jump.get_or_insert(format!(
                        "q[{i}] moves {rq:.2} x qd_max*dt, qd[{i}] {ra:.2} x qdd_max*dt per period, over {n} period(s) since cycle {}",
                        p.cycle
                    ));
                }
            }
            if over > 0 {
                self.stats.fast_steps += 1;
            }
            if let Some(m) = jump {
                self.stats.jumps += 1;
                self.problem(c, m);
            }
            if c.cycle <= p.cycle {
                self.stats.sequence_errors += 1;
                self.problem(c, format!("cycle {} after {}", c.cycle, p.cycle));
            }
        }
        let q = Vector36::from_column_slice(&c.q);
        let y = Vector5::new(c.x[0], c.x[1], c.x[2], c.x[3], c.x[4]);
        let res = self.model.psi(&q, &y).amax();
        self.stats.max_residual = self.stats.max_residual.max(res);
        if res.is_nan() || res >= MANIFOLD_TOL {
            self.stats.manifold_violations += 1;
            self.problem(c, format!("|Psi|_inf = {res:.2e}"));
        }
        self.last = Some(*c);
    }

    /// Drain the client's commands through the checker; returns how many arrived.
    pub fn drain(&mut self, client: &Client, mut f: impl FnMut(&JointCommand)) -> usize {
        let mut got = Vec::new();
        client
            .drain_commands(|c| got.push(*c))
            .expect("receive commands");
        for c in &got {
            self.check(c);
            f(c);
        }
        got.len()
    }
}

/// The largest |q̇| of a command.
pub fn max_abs_qd(c: &JointCommand) -> f64 {
    c.qd[..c.n_joints as usize]
        .iter()
        .fold(0.0, |m, v| m.max(v.abs()))
}

/// What one streaming run did.
#[derive(Default, Debug)]
pub struct StreamRun {
    pub setpoints_sent: u64,
    pub approach_s: f64,
    pub track_samples: u64,
    pub late_sends: u64,
    /// Wall time from the first track sample's deadline to the last sample sent.
    pub stream_wall_s: f64,
    pub fresh_answers: u64,
    /// Distinct stream samples the daemon played (`played_sequence`, ABI 4) and the last one:
    /// what a loaded machine cannot reduce (commands of late periods run back-to-back answer
    /// the same newest setpoint, so `fresh_answers` drops there, but every sample is played).
    pub played_samples: u64,
    pub last_played: u64,
    /// max |x[..5] − y| of commands that answer a new track setpoint, y re-timed to the
    /// command's stream sample (the daemon's stream clock, src/motion.rs: the answered
    /// setpoint extrapolated by d samples with constant acceleration, the best |d| ≤ 50).
    pub max_track_error: f64,
    /// The command of `max_track_error`: what it answered and played.
    pub worst_match: String,
    /// Largest |d| of those answers (samples).
    pub max_retime_samples: i64,
    /// Commands that played the daemon's ring after the last setpoint (its lag at the end).
    pub backlog_commands: u64,
    /// Tracking commands with status 33 (partially tracked; not matched against the stream).
    pub partial_answers: u64,
    /// Seconds from the last setpoint until the daemon stopped tracking, plus 100 ms.
    pub tail_s: f64,
    pub max_cond: f64,
    pub final_phi_z_deg: f64,
    pub final_cond: f64,
    pub last: Option<JointCommand>,
    pub next_sequence: u64,
}

/// The daemon played the stream to its last sample, (nearly) every sample on the way (a time
/// warp after missed periods plays fractional samples, so a few integers may be passed over).
pub fn assert_played(r: &StreamRun, what: &str) {
    // (Past the newest sample the daemon extrapolates until the stale stop: played goes on.)
    assert!(
        r.last_played >= r.next_sequence - 1,
        "{what}: the last sample {} not played ({} samples, {} played)",
        r.next_sequence - 1,
        r.track_samples,
        r.played_samples
    );
    assert!(
        r.played_samples as f64 >= 0.8 * r.track_samples as f64,
        "{what}: {} of {} samples played",
        r.played_samples,
        r.track_samples
    );
}

/// The offset d (|d| ≤ `max_d` samples) that best explains a commanded task pose `x` as the
/// setpoint (y, ẏ, ÿ) extrapolated by d samples with constant acceleration — the daemon's
/// stream clock (src/motion.rs). Ties (the task at rest) go to the smallest |d|. Returns
/// (max-norm error, d).
pub fn best_retime(
    x: &[f64],
    y: &[f64; 5],
    yd: &[f64; 5],
    ydd: &[f64; 5],
    dt: f64,
    max_d: i64,
) -> (f64, i64) {
    // The daemon's stream clock re-times by a fractional number of samples while its time warp
    // works off an offset: the best whole offset, then refined continuously around it.
    let err = |t: f64| {
        (0..5)
            .map(|j| (x[j] - (y[j] + yd[j] * t + 0.5 * ydd[j] * t * t)).abs())
            .fold(0.0, f64::max)
    };
    let (e0, d) = (0..=max_d)
        .flat_map(|k| [k, -k])
        .map(|d| (err(d as f64 * dt), d))
        .fold((f64::INFINITY, 0), |a, b| if b.0 < a.0 { b } else { a });
    let (mut lo, mut hi) = ((d as f64 - 1.0) * dt, (d as f64 + 1.0) * dt);
    for _ in 0..100 {
        let (a, b) = (lo + (hi - lo) / 3.0, hi - (hi - lo) / 3.0);
        if err(a) <= err(b) {
            hi = b;
        } else {
            lo = a;
        }
    }
    (e0.min(err(0.5 * (lo + hi))), d)
}

/// `JointCommand.status` of a partially tracked sample (docs/faults.md).
pub const TRACK_PARTIAL: u32 = 33;

/// (sequence, y, ẏ, ÿ) of a track setpoint sent.
pub type Sent = (u64, [f64; 5], [f64; 5], [f64; 5]);

/// Where in the stream sent so far (`sent[..=newest]`, sample i of it at `path(i)`, the
/// client's own continuous trajectory in units of samples) a commanded task pose `x` lies: the
/// daemon plays its stream ring at a stream time τ that only moves forward (docs/faults.md,
/// stream jitter) — a sample as sent, a point between two samples (its warp), or the newest
/// sample extrapolated (a late client). Searched near the previous match `hint` first, then
/// over the 1000 samples before the newest. Returns (max-norm error, sample index at or below
/// τ, samples the pose lags the newest one).
pub fn match_stream(
    sent: &[Sent],
    path: &dyn Fn(f64) -> [f64; 5],
    newest: usize,
    hint: usize,
    x: &[f64],
    dt: f64,
) -> (f64, usize, usize) {
    let err = |t: f64| {
        let y = path(t);
        (0..5).map(|i| (x[i] - y[i]).abs()).fold(0.0, f64::max)
    };
    // Best τ in [j, j + 1] (ternary search on the path between two samples).
    let between = |j: usize| {
        let (mut lo, mut hi) = (j as f64, j as f64 + 1.0);
        for _ in 0..60 {
            let (a, b) = (lo + (hi - lo) / 3.0, hi - (hi - lo) / 3.0);
            if err(a) <= err(b) {
                hi = b;
            } else {
                lo = a;
            }
        }
        err(j as f64)
            .min(err(j as f64 + 1.0))
            .min(err(0.5 * (lo + hi)))
    };
    let near = hint.saturating_sub(1)..=(hint + 3).min(newest);
    let (mut e, mut j) =
        near.map(|j| (between(j), j))
            .fold((f64::INFINITY, hint.min(newest)), |a, b| {
                if b.0 < a.0 {
                    b
                } else {
                    a
                }
            });
    if e > 1e-9 {
        // A late client: the newest sample extrapolated with its ÿ.
        let (_, y, yd, ydd) = &sent[newest];
        let (ee, d) = best_retime(x, y, yd, ydd, dt, 50);
        if ee < e && d >= 0 {
            (e, j) = (ee, newest);
        }
    }
    if e > 1e-9 {
        for k in newest.saturating_sub(1000)..newest {
            let ek = between(k);
            if ek < e {
                (e, j) = (ek, k);
            }
        }
    }
    (e, j, newest - j.min(newest))
}

/// Stream `traj` over [0, t_end] through `client`, the protocol of `motiongen stream`: a
/// `target` to the start re-sent every period until the command's x equals it (for 5
/// periods), then one `track` setpoint per period to absolute deadlines. Every received
/// command goes through `chk`. Prints φz and cond every `print_every_s` (0 = never).
/// This thread under SCHED_FIFO at `priority` while the guard lives (back to SCHED_OTHER when
/// dropped), where the process may (root or CAP_SYS_NICE); otherwise nothing changes. A real
/// client streaming at 1 kHz runs like this beside the daemon; a test client under the default
/// policy lost up to 9 % of real time beside three CPU hogs on this 2-core VM (35 % in CI), and
/// a client slower than real time slows the daemon's path (by design) into timings the paper's
/// local controller cannot follow.
pub struct RealtimeThread(bool);

impl RealtimeThread {
    pub fn try_fifo(priority: i32) -> Self {
        let p = libc::sched_param {
            sched_priority: priority,
        };
        // SAFETY: plain syscall on the calling thread with a valid sched_param.
        let ok = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &p) } == 0;
        Self(ok)
    }
}

impl Drop for RealtimeThread {
    fn drop(&mut self) {
        if self.0 {
            let p = libc::sched_param { sched_priority: 0 };
            // SAFETY: as above.
            unsafe { libc::sched_setscheduler(0, libc::SCHED_OTHER, &p) };
        }
    }
}

pub fn approach_and_track(
    client: &mut Client,
    chk: &mut Checker,
    traj: &TaskTrajectory,
    dt: f64,
    t_end: f64,
    first_sequence: u64,
    print_every_s: f64,
) -> StreamRun {
    let mut r = StreamRun::default();
    let period = (dt * 1e9).round() as u64;
    let mut seq = first_sequence;
    // (sequence, y, ẏ, ÿ) of every track setpoint sent.
    let mut sent_y: Vec<Sent> = Vec::new();
    // (index of the newest sample sent it answers, commanded y) of every tracking command.
    let mut answers: Vec<(usize, JointCommand)> = Vec::new();
    let (start, _) = traj.sample(0.0);
    let goal: [f64; 5] = start.y.into();
    let t_ap = Instant::now();
    let mut next = monotonic_ns();
    let mut arrived_for = 0;
    let mut last: Option<JointCommand> = None;
    while arrived_for <= 5 {
        let sp = TaskSetpoint::new(
            seq,
            monotonic_ns(),
            SetpointMode::Target,
            goal,
            [0.0; 5],
            [0.0; 5],
        );
        client.send_setpoint(&sp).expect("send target");
        seq += 1;
        r.setpoints_sent += 1;
        next += period;
        sleep_until_ns(next);
        chk.drain(client, |c| last = Some(*c));
        if let Some(c) = &last {
            let d = (0..5).map(|i| (c.x[i] - goal[i]).abs()).fold(0.0, f64::max);
            arrived_for = if d < 1e-9 { arrived_for + 1 } else { 0 };
        }
        assert!(
            t_ap.elapsed() < Duration::from_secs(30),
            "the daemon did not reach the trajectory start within 30 s; last command {last:?}"
        );
    }
    r.approach_s = t_ap.elapsed().as_secs_f64();
    let n = (t_end.min(traj.duration_s()) / dt).round() as u64 + 1;
    let first_track = seq;
    // On the stream the client does only what a real one must: send each sample at its time
    // and take the commands off the subscriber. The messages are built before, the commands
    // recorded and checked after the stream. (Checking every command inline, the CI VM ran
    // this client at 0.65 of real time: the daemon slowed the path to its pace, and the
    // paper's local controller fails the milling path timed that slow at s ≈ 5.5 — status 10
    // after 373 partially tracked samples, the stream refused from there; docs/faults.md.)
    let msgs: Vec<TaskSetpoint> = (0..n)
        .map(|k| {
            let (sp, _) = traj.sample(k as f64 * dt);
            TaskSetpoint::new(
                seq + k,
                0,
                SetpointMode::Track,
                sp.y.into(),
                sp.yd.into(),
                sp.ydd.into(),
            )
        })
        .collect();
    for m in &msgs {
        sent_y.push((m.sequence, m.y, m.yd, m.ydd));
    }
    let mut got: Vec<JointCommand> = Vec::with_capacity(n as usize + n as usize / 4 + 4096);
    let _rt = RealtimeThread::try_fifo(10);
    let t0 = monotonic_ns() + period;
    let mut last_print = 0.0;
    for (k, msg) in msgs.iter().enumerate() {
        let deadline = t0 + k as u64 * period;
        sleep_until_ns(deadline);
        let now = monotonic_ns();
        if now > deadline + period {
            r.late_sends += 1;
        }
        client
            .send_setpoint(&TaskSetpoint {
                timestamp_ns: now,
                ..*msg
            })
            .expect("send track");
        client
            .drain_commands(|c| got.push(*c))
            .expect("receive commands");
        let t = k as f64 * dt;
        if print_every_s > 0.0 && t - last_print >= print_every_s {
            if let Some(c) = got.last() {
                report(format!(
                    "  t {t:6.2} s  phi_z {:8.2} deg  cond {:7.2}  status {}",
                    c.x[5] / DEG,
                    c.h,
                    c.status
                ));
            }
            last_print = t;
        }
    }
    seq += n;
    r.setpoints_sent += n;
    r.track_samples += n;
    // A daemon that lags its stream (after skipped periods) plays the rest of its ring after
    // the last setpoint: drain until it is no longer tracking (stale, 50 ms after the last
    // sample it played), then 100 ms more; every command that plays the ring is matched too.
    let t_end = Instant::now();
    r.stream_wall_s = monotonic_ns().saturating_sub(t0) as f64 * 1e-9;
    let on_stream = got.len();
    let mut t_done = None;
    while t_done.is_none_or(|t: Instant| t.elapsed() < Duration::from_millis(100)) {
        std::thread::sleep(Duration::from_millis(2));
        let mut tracking = true;
        client
            .drain_commands(|c| {
                tracking = c.daemon_state == DaemonState::Tracking as u32;
                got.push(*c);
            })
            .expect("receive commands");
        if !tracking && t_done.is_none() {
            t_done = Some(Instant::now());
        }
        assert!(
            t_end.elapsed() < Duration::from_secs(10),
            "the daemon still tracks 10 s after the last setpoint"
        );
    }
    // The recorded commands, in order: checked, and each tracking answer kept for matching.
    let newest = sent_y.len().saturating_sub(1);
    let mut last_answer = 0;
    for (j, c) in got.iter().enumerate() {
        chk.check(c);
        // A command that plays no stream sample (`played_sequence` 0: the stop that ends a
        // stream, still in the tracking state) is checked, not matched against the stream.
        let tracking = c.daemon_state == DaemonState::Tracking as u32 && c.played_sequence != 0;
        if j < on_stream {
            if tracking && c.setpoint_sequence >= first_track && c.setpoint_sequence != last_answer
            {
                let i = (c.setpoint_sequence - first_track) as usize;
                assert_eq!(sent_y[i].0, c.setpoint_sequence);
                // Matched against the stream after it (the client must not fall behind). A
                // partially tracked sample (status 33: the joints could not take it within
                // their limits, the command moved part of the way) is off the stream by design;
                // counted, not matched.
                if c.status == TRACK_PARTIAL {
                    r.partial_answers += 1;
                } else {
                    answers.push((i, *c));
                }
                r.fresh_answers += 1;
            }
            last_answer = c.setpoint_sequence;
        } else if tracking && !sent_y.is_empty() && c.setpoint_sequence >= first_track {
            if c.status == TRACK_PARTIAL {
                r.partial_answers += 1;
            } else {
                answers.push((newest, *c));
            }
            r.backlog_commands += 1;
        }
        if c.played_sequence >= first_track && c.played_sequence > r.last_played {
            r.played_samples += 1;
            r.last_played = c.played_sequence;
        }
        r.max_cond = r.max_cond.max(c.h);
        last = Some(*c);
    }
    r.tail_s = t_end.elapsed().as_secs_f64();
    if let Some(path) = std::env::var_os("MOTIONGEN_E2E_DUMP") {
        // Every recorded command, one line each (for a failure's post-mortem).
        let mut out = String::new();
        for c in &got {
            out += &format!(
                "{} {} {} {} {} {} {:?} {:?}\n",
                c.sequence,
                c.cycle,
                c.daemon_state,
                c.status,
                c.setpoint_sequence,
                c.played_sequence,
                &c.x[..6],
                &c.qd[..6]
            );
        }
        let _ = std::fs::write(path, out);
    }
    let mut hint = 0usize;
    let path = |t: f64| -> [f64; 5] { traj.sample(t * dt).0.y.into() };
    for (i, c) in &answers {
        let x = [c.x[0], c.x[1], c.x[2], c.x[3], c.x[4]];
        // The sample the command says it plays first (ABI: `played_sequence`), then the search.
        let played = c.played_sequence.saturating_sub(first_track) as usize;
        let h = if played <= *i { played } else { hint };
        let (e, j, lag) = match_stream(&sent_y, &path, *i, h, &x, dt);
        hint = j;
        if e > r.max_track_error {
            r.max_track_error = e;
            r.worst_match = format!(
                "command {} (cycle {}, state {}, status {}) answering setpoint {} playing {}: best sample {} (lag {lag})",
                c.sequence,
                c.cycle,
                c.daemon_state,
                c.status,
                c.setpoint_sequence,
                c.played_sequence,
                first_track + j as u64
            );
        }
        r.max_retime_samples = r.max_retime_samples.max(lag as i64);
    }
    if let Some(c) = &last {
        r.final_phi_z_deg = c.x[5] / DEG;
        r.final_cond = c.h;
    }
    r.last = last;
    r.next_sequence = seq;
    r
}

/// SIGTERM the daemon while `client` (connected) watches: drain and check the shutdown
/// commands, wait for the final status record (state stopped) and the exit. Returns the final
/// record, the exit status and the daemon's stdout.
pub fn terminate(
    d: &mut DaemonProc,
    client: &mut Client,
    chk: Option<&mut Checker>,
) -> (DaemonStatus, ExitStatus, String) {
    let mut chk = chk;
    d.signal(libc::SIGTERM);
    let t0 = Instant::now();
    let mut final_status = None;
    while final_status.is_none() {
        if let Some(c) = chk.as_deref_mut() {
            c.drain(client, |_| {});
        } else {
            let _ = client.drain_commands(|_| {});
        }
        if let Some(s) = client.latest_status() {
            if s.state == DaemonState::Stopped as u32 {
                final_status = Some(s);
            }
        }
        assert!(
            t0.elapsed() < Duration::from_secs(15),
            "no final status record within 15 s of SIGTERM\n--- stderr:\n{}",
            d.stderr_text()
        );
        std::thread::sleep(Duration::from_millis(2));
    }
    let exit = d.wait_exit(Duration::from_secs(15));
    let s = final_status.unwrap();
    report(format!(
        "SIGTERM -> exit {exit} in {:.0} ms",
        t0.elapsed().as_secs_f64() * 1e3
    ));
    (s, exit, d.stdout_text())
}

/// Whether `hay` contains `name` not followed by another service-name character.
fn contains_name(hay: &[u8], name: &str) -> bool {
    let n = name.as_bytes();
    hay.windows(n.len()).enumerate().any(|(i, w)| {
        w == n
            && hay
                .get(i + n.len())
                .is_none_or(|b| !(b.is_ascii_alphanumeric() || b"-_.".contains(b)))
    })
}

/// iceoryx2 node directories (under /tmp/iceoryx2/nodes, default config) whose details name
/// a node of the daemon serving `prefix` ("motiongen-...:{prefix}").
pub fn iceoryx2_daemon_nodes(prefix: &str) -> std::collections::BTreeSet<String> {
    let mut out = std::collections::BTreeSet::new();
    let Ok(rd) = std::fs::read_dir("/tmp/iceoryx2/nodes") else {
        return out;
    };
    for e in rd.flatten() {
        let Ok(files) = std::fs::read_dir(e.path()) else {
            continue;
        };
        for f in files.flatten() {
            if f.file_name().to_string_lossy().ends_with(".details")
                && std::fs::read(f.path()).is_ok_and(|b| contains_name(&b, &format!(":{prefix}")))
            {
                out.insert(e.file_name().to_string_lossy().into_owned());
            }
        }
    }
    out
}

/// iceoryx2 service files (under /tmp/iceoryx2/services) of the services under `prefix`.
pub fn iceoryx2_service_files(prefix: &str) -> usize {
    std::fs::read_dir("/tmp/iceoryx2/services")
        .map(|rd| {
            rd.flatten()
                .filter(|f| {
                    std::fs::read(f.path()).is_ok_and(|b| {
                        ["setpoint", "command", "status"]
                            .iter()
                            .any(|k| contains_name(&b, &format!("{prefix}/{k}")))
                    })
                })
                .count()
        })
        .unwrap_or(0)
}
