//! Start-up from measured actuator positions through the joint-state service (issue 4, item 5),
//! with the real `motiongen run` process:
//!
//! - `starts_from_the_published_actuator_state`: a publisher in this test sends
//!   `motiongen.ActuatorState` samples (the leg lengths of a known pose, from the IK) on
//!   `{prefix}/actuator_state`; the daemon, configured with `[initial] joint_state_service`,
//!   starts there by forward kinematics: the first commands the Rust client receives hold that
//!   pose, not `[initial] pose_mm_deg`. SIGTERM: clean exit.
//! - `refuses_to_start_without_a_publisher`: no publisher, short timeout: `motiongen run` exits
//!   non-zero and names the service and the reason.
//! - `refuses_to_start_from_an_out_of_stroke_sample`: a publisher whose sample violates the
//!   stroke limits: refused with the rejected sample's reason.

use iceoryx2::prelude::*;
use motiongen_client::Client;
use motiongen_ipc::{qos, ActuatorState};
use motiongen_kinematics::config::parse_robot;
use motiongen_kinematics::hexapod::HexapodModel;
use nalgebra::Vector6;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

const DEG: f64 = std::f64::consts::PI / 180.0;
const ROBOT: &str = "hexapod_icinco2021_traj.toml";

fn repo(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
}

fn model() -> HexapodModel {
    let text = std::fs::read_to_string(repo(&format!("config/robots/{ROBOT}"))).unwrap();
    *parse_robot(&text, ROBOT)
        .unwrap()
        .model
        .as_hexapod()
        .unwrap()
}

fn unique_prefix(tag: &str) -> String {
    let t = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .subsec_nanos();
    format!("motiongen/test-js-{tag}-{}-{t}", std::process::id())
}

/// A temp dir with `motiongen.toml` (copied from config/motiongen.toml: unique prefix, no RT
/// requests, the `[initial]` joint-state lines replaced by `initial_extra`) and the robot file
/// next to it.
struct TestDir(PathBuf);

impl TestDir {
    fn new(tag: &str, prefix: &str, initial_extra: &[&str]) -> Self {
        let dir =
            std::env::temp_dir().join(format!("motiongen-e2e-js-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(dir.join("robots")).unwrap();
        std::fs::copy(
            repo(&format!("config/robots/{ROBOT}")),
            dir.join("robots").join(ROBOT),
        )
        .unwrap();
        let text = std::fs::read_to_string(repo("config/motiongen.toml")).unwrap();
        let mut out = String::new();
        let mut table = String::new();
        for line in text.lines() {
            let t = line.trim();
            if t.starts_with('[') {
                table = t.trim_matches(|c| c == '[' || c == ']').to_string();
                out.push_str(line);
                out.push('\n');
                if table == "initial" {
                    for l in initial_extra {
                        out.push_str(l);
                        out.push('\n');
                    }
                }
                continue;
            }
            let key = t.split_once('=').map(|(k, _)| k.trim()).unwrap_or("");
            if table == "initial" && key.starts_with("joint_state_") {
                continue;
            }
            let replaced = match (table.as_str(), key) {
                ("service", "prefix") => Some(format!("prefix = \"{prefix}\"")),
                ("rt", "loop_priority") => Some("loop_priority = 0".into()),
                ("rt", "publisher_priority") => Some("publisher_priority = 0".into()),
                ("rt", "mlockall") => Some("mlockall = false".into()),
                _ => None,
            };
            out.push_str(replaced.as_deref().unwrap_or(line));
            out.push('\n');
        }
        std::fs::write(dir.join("motiongen.toml"), out).unwrap();
        Self(dir)
    }

    fn config(&self) -> PathBuf {
        self.0.join("motiongen.toml")
    }
}

impl Drop for TestDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// `motiongen run` with stderr collected by a thread (so a chatty log never blocks it).
struct Daemon {
    child: Child,
    stderr: Option<std::thread::JoinHandle<String>>,
}

impl Daemon {
    fn start(cfg: &Path) -> Self {
        let mut child = Command::new(env!("CARGO_BIN_EXE_motiongen"))
            .args(["run", "--config"])
            .arg(cfg)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start motiongen run");
        let mut err = child.stderr.take().unwrap();
        let stderr = Some(std::thread::spawn(move || {
            let mut s = String::new();
            let _ = err.read_to_string(&mut s);
            s
        }));
        Self { child, stderr }
    }

    /// Wait for the exit (at most `limit`), then return its status and stderr.
    fn wait(&mut self, limit: Duration) -> (ExitStatus, String) {
        let t0 = Instant::now();
        let status = loop {
            if let Some(s) = self.child.try_wait().unwrap() {
                break s;
            }
            if t0.elapsed() > limit {
                let _ = self.child.kill();
                break self.child.wait().unwrap();
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        let err = self.stderr.take().unwrap().join().unwrap();
        (status, err)
    }

    fn sigterm(&self) {
        unsafe {
            libc::kill(self.child.id() as i32, libc::SIGTERM);
        }
    }
}

impl Drop for Daemon {
    fn drop(&mut self) {
        if self.stderr.is_some() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// The robot side: a thread publishing `sample` every 5 ms on `service` (iceoryx2 ports are
/// not `Send`, so everything lives in the thread) until dropped.
struct Publisher {
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<u64>>,
}

impl Publisher {
    fn start(service: &str, theta: [f64; 6]) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let (name, flag) = (service.to_string(), stop.clone());
        let thread = std::thread::spawn(move || {
            let node = NodeBuilder::new()
                .signal_handling_mode(SignalHandlingMode::Disabled)
                .create::<ipc::Service>()
                .unwrap();
            let q = qos::ACTUATOR_STATE;
            let svc = node
                .service_builder(&ServiceName::new(&name).unwrap())
                .publish_subscribe::<ActuatorState>()
                .history_size(q.history_size)
                .subscriber_max_buffer_size(q.subscriber_max_buffer_size)
                .subscriber_max_borrowed_samples(q.subscriber_max_borrowed_samples)
                .max_publishers(q.max_publishers)
                .max_subscribers(q.max_subscribers)
                .max_nodes(q.max_nodes)
                .enable_safe_overflow(q.safe_overflow)
                .open_or_create_with_attributes(&motiongen_ipc::abi_attribute())
                .unwrap();
            let publisher = svc.publisher_builder().create().unwrap();
            let mut seq = 0;
            ready_tx.send(()).unwrap();
            while !flag.load(Ordering::Relaxed) {
                seq += 1;
                publisher
                    .send_copy(ActuatorState::new(seq, 0, theta))
                    .unwrap();
                std::thread::sleep(Duration::from_millis(5));
            }
            seq
        });
        ready_rx.recv_timeout(Duration::from_secs(10)).unwrap();
        Self {
            stop,
            thread: Some(thread),
        }
    }
}

impl Drop for Publisher {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn connect(prefix: &str, limit: Duration) -> Client {
    let t0 = Instant::now();
    loop {
        match Client::connect(prefix) {
            Ok(c) => return c,
            Err(e) if t0.elapsed() > limit => panic!("cannot connect to '{prefix}': {e}"),
            Err(_) => std::thread::sleep(Duration::from_millis(20)),
        }
    }
}

#[test]
fn starts_from_the_published_actuator_state() {
    let m = model();
    // A pose different from `[initial] pose_mm_deg` = (-50, 40, 700 mm, 45, 0 deg), phi_z 45.
    let x = Vector6::new(-0.020, 0.015, 0.720, 38.0 * DEG, 4.0 * DEG, 40.0 * DEG);
    let pose = m.ik(&x).unwrap();
    let theta = pose.theta_m();
    let lim = m.joint_limits();
    assert!(
        (0..36).all(|i| pose.q[i] >= lim.q_min[i] && pose.q[i] <= lim.q_max[i]),
        "test pose inside the joint limits"
    );
    let prefix = unique_prefix("ok");
    let service = format!("{prefix}/actuator_state");
    let dir = TestDir::new(
        "ok",
        &prefix,
        &[
            "joint_state_service = \"{prefix}/actuator_state\"",
            "joint_state_timeout_ms = 5000",
        ],
    );
    let publisher = Publisher::start(&service, theta.into());
    let mut d = Daemon::start(&dir.config());
    let client = connect(&prefix, Duration::from_secs(20));
    // The first commands the client receives (history 1 + the next ones).
    let mut cmds = Vec::new();
    let t0 = Instant::now();
    while cmds.len() < 20 && t0.elapsed() < Duration::from_secs(10) {
        client.drain_commands(|c| cmds.push(*c)).unwrap();
        std::thread::sleep(Duration::from_millis(1));
    }
    drop(publisher);
    d.sigterm();
    let (status, err) = d.wait(Duration::from_secs(20));
    assert!(status.success(), "daemon exit {status}\nstderr:\n{err}");
    assert!(
        cmds.len() >= 20,
        "only {} commands\nstderr:\n{err}",
        cmds.len()
    );
    let first = &cmds[0];
    let mut max_dev = 0.0f64;
    for c in &cmds {
        for i in 0..6 {
            let dev = (c.x[i] - x[i]).abs();
            max_dev = max_dev.max(dev);
            assert!(
                dev < 1e-9,
                "command {} (cycle {}): x[{i}] = {} but the measured pose has {} (|d| {dev:.2e})\nstderr:\n{err}",
                c.sequence,
                c.cycle,
                c.x[i],
                x[i]
            );
        }
    }
    // And not the configured initial pose.
    let initial = [-0.050, 0.040, 0.700, 45.0 * DEG, 0.0, 45.0 * DEG];
    let d_init = (0..6)
        .map(|i| (first.x[i] - initial[i]).abs())
        .fold(0.0, f64::max);
    assert!(
        d_init > 1e-3,
        "started at the configured pose: {:?}",
        first.x
    );
    assert!(
        err.contains("start pose from the joint-state service"),
        "stderr:\n{err}"
    );
    println!(
        "joint-state start: {} commands from sequence {} (cycle {}): max |x - x_measured| {max_dev:.2e}; {:.1} mm / {:.2} deg from [initial] pose_mm_deg",
        cmds.len(),
        first.sequence,
        first.cycle,
        (0..3).map(|i| (first.x[i] - initial[i]).abs()).fold(0.0, f64::max) * 1e3,
        (3..6).map(|i| (first.x[i] - initial[i]).abs()).fold(0.0, f64::max) / DEG,
    );
}

#[test]
fn refuses_to_start_without_a_publisher() {
    let prefix = unique_prefix("none");
    let dir = TestDir::new(
        "none",
        &prefix,
        &[
            "joint_state_service = \"{prefix}/actuator_state\"",
            "joint_state_timeout_ms = 300",
        ],
    );
    let t0 = Instant::now();
    let mut d = Daemon::start(&dir.config());
    let (status, err) = d.wait(Duration::from_secs(30));
    let service = format!("{prefix}/actuator_state");
    assert!(
        !status.success(),
        "daemon started without a joint state: {status}\n{err}"
    );
    assert!(
        status.code().is_some(),
        "killed, not exited: {status}\n{err}"
    );
    assert!(
        err.contains(&format!("joint-state service '{service}'")),
        "stderr:\n{err}"
    );
    assert!(
        err.contains("no sample received within 300 ms"),
        "stderr:\n{err}"
    );
    assert!(err.contains("refusing to start"), "stderr:\n{err}");
    println!(
        "no publisher: exit {status} after {:.0} ms: {}",
        t0.elapsed().as_secs_f64() * 1e3,
        err.lines()
            .filter(|l| l.contains("error"))
            .collect::<Vec<_>>()
            .join(" | ")
    );
    // Nothing served under the prefix.
    assert!(Client::connect(&prefix).is_err());
}

#[test]
fn refuses_to_start_from_an_out_of_stroke_sample() {
    let m = model();
    let mut theta: [f64; 6] = m
        .ik(&Vector6::new(
            -0.05,
            0.04,
            0.70,
            45.0 * DEG,
            0.0,
            45.0 * DEG,
        ))
        .unwrap()
        .theta_m()
        .into();
    theta[3] = m.limits.stroke_max_m + 0.01;
    let prefix = unique_prefix("stroke");
    let service = format!("{prefix}/js");
    let dir = TestDir::new(
        "stroke",
        &prefix,
        &[
            &format!("joint_state_service = \"{service}\""),
            "joint_state_timeout_ms = 500",
        ],
    );
    let _publisher = Publisher::start(&service, theta);
    let mut d = Daemon::start(&dir.config());
    let (status, err) = d.wait(Duration::from_secs(30));
    assert!(
        !status.success(),
        "daemon started from an invalid sample: {status}\n{err}"
    );
    assert!(
        err.contains(&format!("joint-state service '{service}'")),
        "stderr:\n{err}"
    );
    assert!(err.contains("theta[3]"), "stderr:\n{err}");
    assert!(err.contains("outside the stroke limits"), "stderr:\n{err}");
    println!(
        "out-of-stroke sample: exit {status}: {}",
        err.lines()
            .filter(|l| l.contains("error"))
            .collect::<Vec<_>>()
            .join(" | ")
    );
}
