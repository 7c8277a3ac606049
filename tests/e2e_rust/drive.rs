//! The drive side (issue 25, items 3 and 4), with the real `motiongen run` beside the real
//! `motiongen sim-drive`:
//!
//! - `the_drive_quick_stops_inside_its_limits_when_the_daemon_is_killed_mid_motion`: the daemon
//!   moves the robot (a 40 mm target) and is SIGKILLed at speed; the drive's own published
//!   samples (`ActuatorState`, one sequence per sample of motion) stay consistent sample to
//!   sample and end at rest within the timeout plus the braking time.
//! - `a_daemon_started_while_the_drive_moves_waits_until_it_is_at_rest`: the drive brakes slowly
//!   (1 % of q̈_max) after the kill; a daemon started meanwhile says `waiting-for-robot` (reason
//!   42, moving) and publishes nothing, then starts exactly at the measured state once at rest.
//! - `a_second_daemon_instance_is_refused_by_the_drive`: a drive with a long timeout still
//!   follows the killed daemon when its successor sends: the successor's commands are refused
//!   (another publisher id) and the drive quick-stops, then follows it from rest because its
//!   first command continues the measured state.

use super::common::*;
use motiongen_client::{Client, DaemonState, JointCommand, SetpointMode, TaskSetpoint};
use motiongen_daemon::clock::{monotonic_ns, sleep_until_ns};
use std::time::{Duration, Instant};

/// The legs' limits (the drive's actuators): stroke, q̇, q̈.
fn leg_limits() -> ([f64; 2], f64, f64) {
    let (m, _, _) = milling();
    let l = m.joint_limits();
    ([l.q_min[2], l.q_max[2]], l.qd_max[2], l.qdd_max[2])
}

/// Consecutive drive samples (by sequence, each one period of motion apart): finite, inside
/// the stroke, speed within q̇_max, second difference within 2·q̈_max·T² (constant acceleration
/// over each sample, the acceleration itself within q̈_max). Returns the checked triples.
pub fn check_drive_samples(log: &[(u64, u64, [f64; 6])], what: &str) -> usize {
    let ([lo, hi], vmax, amax) = leg_limits();
    let dt = 1e-3;
    let mut seq: Vec<&(u64, u64, [f64; 6])> = Vec::new();
    for s in log {
        if seq.last().is_none_or(|p| p.0 != s.0) {
            seq.push(s);
        }
    }
    let mut triples = 0;
    for w in seq.windows(3) {
        let (a, b, c) = (w[0], w[1], w[2]);
        for i in 0..6 {
            assert!(
                c.2[i].is_finite() && c.2[i] >= lo && c.2[i] <= hi,
                "{what}: sample {} leg {i} = {}",
                c.0,
                c.2[i]
            );
        }
        if b.0 != a.0 + 1 || c.0 != b.0 + 1 {
            continue;
        }
        triples += 1;
        for i in 0..6 {
            let v = (c.2[i] - b.2[i]).abs() / dt;
            let dd = (c.2[i] - 2.0 * b.2[i] + a.2[i]).abs();
            assert!(
                v <= vmax + amax * dt,
                "{what}: sample {} leg {i}: speed {v} m/s",
                c.0
            );
            assert!(
                dd <= 2.0 * amax * dt * dt * (1.0 + 1e-6) + 1e-12,
                "{what}: samples {}..{} leg {i}: second difference {dd:e} m (a step; bound {:e})",
                a.0,
                c.0,
                2.0 * amax * dt * dt
            );
        }
    }
    triples
}

/// Send `target` setpoints toward `goal` every period for `for_ms`, returning the commands.
fn target_for(client: &Client, goal: [f64; 5], seq: &mut u64, for_ms: u64) -> Vec<JointCommand> {
    let mut cmds = Vec::new();
    let mut next = monotonic_ns();
    for _ in 0..for_ms {
        *seq += 1;
        let sp = TaskSetpoint::new(
            *seq,
            monotonic_ns(),
            SetpointMode::Target,
            goal,
            [0.0; 5],
            [0.0; 5],
        );
        let _ = client.send_setpoint(&sp);
        next += 1_000_000;
        sleep_until_ns(next);
        let _ = client.drain_commands(|c| cmds.push(*c));
    }
    cmds
}

/// The first command of the running daemon (waits up to `limit`).
fn first_command(client: &Client, limit: Duration) -> JointCommand {
    let t0 = Instant::now();
    loop {
        let mut got = None;
        let _ = client.drain_commands(|c| {
            got.get_or_insert(*c);
        });
        if let Some(c) = got {
            return c;
        }
        assert!(t0.elapsed() < limit, "no command within {limit:?}");
        std::thread::sleep(Duration::from_millis(1));
    }
}

fn max_leg_speed(c: &JointCommand) -> f64 {
    c.thetad[..6].iter().fold(0.0f64, |m, v| m.max(v.abs()))
}

/// Start a drive and a daemon on a fresh prefix; move the task 40 mm in x with a target and
/// SIGKILL the daemon once a leg moves faster than 50 mm/s. Returns (dir, prefix, config,
/// drive, the log of the drive's samples, the killed daemon's last command).
fn kill_mid_motion(
    tag: &str,
    drive_args: &[&str],
) -> (
    TestDir,
    String,
    std::path::PathBuf,
    DriveProc,
    JointStateLog,
    JointCommand,
) {
    let dir = TestDir::new(tag);
    let prefix = unique_prefix(tag);
    let cfg = write_drive_config(dir.path(), &prefix, &[]);
    let drive = DriveProc::start(dir.path(), &cfg, drive_args, "drive");
    let log = JointStateLog::start(&format!("{prefix}/actuator_state"));
    let mut d = DaemonProc::start(dir.path(), &cfg, &prefix, "daemon-a");
    let client = d.connect(Duration::from_secs(20));
    let c0 = first_command(&client, Duration::from_secs(10));
    let mut goal = [c0.x[0], c0.x[1], c0.x[2], c0.x[3], c0.x[4]];
    goal[0] += 0.040;
    let mut seq = 0;
    let t0 = Instant::now();
    let last = loop {
        let cmds = target_for(&client, goal, &mut seq, 5);
        if let Some(c) = cmds.iter().rev().find(|c| max_leg_speed(c) > 0.05) {
            break *c;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(5),
            "the robot does not move"
        );
    };
    d.kill9();
    drop(client);
    (dir, prefix, cfg, drive, log, last)
}

#[test]
fn the_drive_quick_stops_inside_its_limits_when_the_daemon_is_killed_mid_motion() {
    let _beside = super::shared();
    let (_dir, _prefix, _cfg, drive, log, last) = kill_mid_motion("drive-kill", &[]);
    let t_kill = monotonic_ns();
    std::thread::sleep(Duration::from_millis(400));
    let samples = log.stop();
    let rep = drive.finish();
    report(format!(
        "drive kill: the daemon was killed at leg speed {:.1} mm/s; drive: {rep}",
        max_leg_speed(&last) * 1e3
    ));
    let triples = check_drive_samples(&samples, "drive kill");
    // At rest in the end: the last 100 samples identical.
    let tail = &samples[samples.len() - 100..];
    assert!(
        tail.iter().all(|s| s.2 == tail[0].2),
        "the drive is not at rest 400 ms after the kill"
    );
    // It stopped by itself within the timeout plus the braking time (v / q̈_max) and the
    // scheduling slack of this shared machine.
    let ([_, _], _, amax) = leg_limits();
    let rest_from = samples
        .iter()
        .position(|s| s.2 == tail[0].2)
        .map(|i| samples[i].1)
        .unwrap();
    let stop_ms = rest_from.saturating_sub(t_kill) as f64 * 1e-6;
    let brake_ms = max_leg_speed(&last) / amax * 1e3;
    report(format!(
        "drive kill: {triples} consecutive sample triples checked; at rest {stop_ms:.1} ms after the kill (timeout {} periods + braking {brake_ms:.1} ms)",
        motiongen_ipc::drive::COMMAND_TIMEOUT_PERIODS
    ));
    assert!(triples > 200, "{triples} triples");
    assert!(
        stop_ms < 20.0 + brake_ms + 150.0,
        "at rest only after {stop_ms:.1} ms"
    );
    assert_eq!(rep["violations"], 0);
    assert_eq!(rep["refused"], 0);
    assert_eq!(rep["stop_beyond_limits"], 0);
    assert!(rep["quick_stops_by_cause"]["timeout"].as_u64().unwrap() >= 1);
    assert!(rep["max_stop_decel_ratio"].as_f64().unwrap() <= 1.0 + 1e-12);
    assert!(
        rep["max_stop_decel_ratio"].as_f64().unwrap() > 0.5,
        "it braked from speed"
    );
}

#[test]
fn a_daemon_started_while_the_drive_moves_waits_until_it_is_at_rest() {
    let _beside = super::shared();
    // The drive brakes at 1 % of q̈_max (0.2 m/s²): from ≥ 50 mm/s that takes ≥ 250 ms.
    let (dir, prefix, cfg, drive, log, last) =
        kill_mid_motion("drive-wait", &["--quick-stop-decel", "0.01"]);
    let t_b = monotonic_ns();
    let mut b = DaemonProc::start(dir.path(), &cfg, &prefix, "daemon-b");
    let mut obs = {
        let t0 = Instant::now();
        loop {
            if let Ok(c) = Client::connect_observer(&prefix) {
                break c;
            }
            assert!(t0.elapsed() < Duration::from_secs(5), "no services");
            std::thread::sleep(Duration::from_millis(2));
        }
    };
    // Until the restarted daemon's first command: every status record says why it waits.
    let (mut waiting, mut reasons) = (0u64, std::collections::BTreeSet::new());
    let mut first = None;
    let t0 = Instant::now();
    let mut stale_cmds = 0u64;
    while first.is_none() {
        let _ = obs.drain_commands(|c| {
            // The killed daemon's last command may come as history; the new one counts from 1.
            if c.sequence == 1 && c.timestamp_ns > t_b {
                first.get_or_insert(*c);
            } else if first.is_none() {
                stale_cmds += 1;
            }
        });
        if let Some(s) = obs.latest_status() {
            if s.state == DaemonState::WaitingForRobot as u32 {
                waiting += 1;
                reasons.insert(s.controller_status);
            }
        }
        assert!(b.alive(), "daemon B exited: {}", b.stderr_text());
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "daemon B never started"
        );
        std::thread::sleep(Duration::from_millis(1));
    }
    let first = first.unwrap();
    std::thread::sleep(Duration::from_millis(100));
    let samples = log.stop();
    let rep = drive.finish();
    let waited_ms = first.timestamp_ns.saturating_sub(t_b) as f64 * 1e-6;
    report(format!(
        "drive wait: killed at {:.1} mm/s; daemon B waited {waited_ms:.0} ms (status waiting-for-robot seen {waiting} times, reasons {reasons:?}); drive: {rep}",
        max_leg_speed(&last) * 1e3
    ));
    assert!(waiting > 0, "no waiting-for-robot status");
    assert!(
        reasons.contains(&motiongen_ipc::codes::WAITING_ROBOT_MOVING),
        "{reasons:?}"
    );
    // B's first command is the drive's sample at that time (the drive holds at rest then).
    let meas = samples
        .iter()
        .rev()
        .find(|s| s.1 < first.timestamp_ns)
        .expect("a drive sample before the first command");
    let dev = (0..6)
        .map(|i| (first.theta[i] - meas.2[i]).abs())
        .fold(0.0, f64::max);
    assert!(
        dev <= 1e-9,
        "first command {dev:e} m from the measured state"
    );
    // And the drive had come to rest before it: the 50 samples before are identical.
    let i = samples.iter().position(|s| s.0 == meas.0).unwrap();
    let before: Vec<_> = samples[..=i].iter().rev().take(50).collect();
    assert!(
        before.iter().all(|s| s.2 == meas.2),
        "started before the drive was at rest"
    );
    assert_eq!(first.abi_version, motiongen_ipc::ABI_VERSION);
    check_drive_samples(&samples, "drive wait");
    assert_eq!(rep["violations"], 0);
    assert_eq!(rep["instances"], 2);
    assert!(rep["max_stop_decel_ratio"].as_f64().unwrap() <= 0.01 + 1e-12);
    let _ = stale_cmds;
    let mut watcher = b.connect(Duration::from_secs(5));
    let (_st, exit, _) = terminate(&mut b, &mut watcher, None);
    assert!(exit.success());
}

#[test]
fn a_second_daemon_instance_is_refused_by_the_drive() {
    let _beside = super::shared();
    // A drive that waits 5 s for commands: daemon A is killed at rest and its successor B
    // sends well inside that, while the drive still follows A.
    let dir = TestDir::new("drive-second");
    let prefix = unique_prefix("drive-second");
    let cfg = write_drive_config(dir.path(), &prefix, &[]);
    let drive = DriveProc::start(dir.path(), &cfg, &["--timeout-ms", "5000"], "drive");
    let log = JointStateLog::start(&format!("{prefix}/actuator_state"));
    let mut a = DaemonProc::start(dir.path(), &cfg, &prefix, "daemon-a");
    let client = a.connect(Duration::from_secs(20));
    first_command(&client, Duration::from_secs(10));
    std::thread::sleep(Duration::from_millis(200));
    drop(client);
    a.kill9();
    let t_b = monotonic_ns();
    let mut b = DaemonProc::start(dir.path(), &cfg, &prefix, "daemon-b");
    let client = b.connect(Duration::from_secs(20));
    let c = first_command(&client, Duration::from_secs(10));
    std::thread::sleep(Duration::from_millis(300));
    let samples = log.stop();
    let rep = drive.finish();
    report(format!(
        "second instance: B up {:.0} ms after A's kill; drive: {rep}",
        c.timestamp_ns.saturating_sub(t_b) as f64 * 1e-6
    ));
    // B's first command came from another publisher while A was followed: refused, quick stop.
    assert_eq!(rep["quick_stops_by_cause"]["foreign_instance"], 1);
    assert_eq!(rep["quick_stops_by_cause"]["timeout"], 0);
    assert!(rep["refused"].as_u64().unwrap() >= 1);
    assert_eq!(rep["violations"], 0);
    // Then B was followed from rest: its commands continue the measured state.
    assert_eq!(rep["instances"], 2);
    check_drive_samples(&samples, "second instance");
    let mut watcher = b.connect(Duration::from_secs(5));
    let (_st, exit, _) = terminate(&mut b, &mut watcher, None);
    assert!(exit.success());
}
