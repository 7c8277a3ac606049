//! A 6R arm through the real daemon (issue 12): `motiongen run` on the arm config
//! (`config/motiongen_ur5.toml`: the UR5 of `ur5.urdf` with a tilted spindle), a Rust client
//! that approaches the start with `target` and streams one lap of the bezel path at 1 kHz.
//! Checked on every received command: the stranger's rules from the robot info alone (finite,
//! joint count, limits, θ = q, consecutive commands one sample of motion apart), the arm's own
//! FK (|Φ(q, x)| ≤ 1e-9), the task against the stream the client sent (every tracking command
//! on the client's path), and the end: the path's last pose, and φz equal to the offline
//! simulation of the same stream by the same motion layer.

use super::common::*;
use super::shared;
use super::stranger::StrangerCheck;
use motiongen_client::{codes, DaemonState, JointCommand, RobotKind, SetpointMode, TaskSetpoint};
use motiongen_daemon::clock::{monotonic_ns, sleep_until_ns};
use motiongen_kinematics::pointing::PointingModel;
use nalgebra::Vector6;
use std::time::{Duration, Instant};

#[test]
fn an_arm_streams_its_path_through_the_real_daemon() {
    let _g = shared();
    let dir = TestDir::new("arm");
    let prefix = unique_prefix("arm");
    let cfg_path = motiongen::cli_arm::write_arm_config(
        dir.path(),
        &prefix,
        false,
        &[
            ("motion", "stream_delay_ms", "30"),
            ("logging", "level", "\"info\""),
        ],
    )
    .expect("arm config");
    let cfg = motiongen::app_config::load(&cfg_path).expect("arm config loads");
    let (model, q0) = motiongen::cli_arm::arm_of(&cfg).expect("an arm");
    let traj = motiongen::cli_arm::ur5_task_trajectory(&model, 1).expect("path");
    let dt = cfg.motion.controller.dt_s;
    let mut d = DaemonProc::start(dir.path(), &cfg_path, &prefix, "arm");
    let client = d.connect(Duration::from_secs(10));

    // The robot info says what an arm's command holds (docs/ABI.md, "Joint order").
    let info = client
        .robot_info(Duration::from_secs(2))
        .expect("robot info");
    assert_eq!(info.kind, RobotKind::Serial6R as u32);
    assert_eq!((info.n_joints, info.n_actuated), (6, 6));
    assert_eq!(&info.actuated_index[..6], &[0, 1, 2, 3, 4, 5]);
    let lim = model.limits_of();
    for k in 0..6 {
        assert_eq!(
            motiongen_client::RobotInfo::name_of(&info.joint_names[k]),
            Some(format!("joint{}", k + 1).as_str())
        );
        assert_eq!(
            (
                info.q_min[k],
                info.q_max[k],
                info.qd_max[k],
                info.qdd_max[k]
            ),
            (lim.q_min[k], lim.q_max[k], lim.qd_max[k], lim.qdd_max[k])
        );
    }
    let mut chk = StrangerCheck::new(info);
    let mut log: Vec<JointCommand> = Vec::new();

    // 1. Approach the path's start with `target` until status 24.
    let (start, _) = traj.sample(0.0);
    let goal: [f64; 5] = start.y.into();
    let mut seq = 1u64;
    let t_ap = Instant::now();
    let mut next = monotonic_ns();
    loop {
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
        next += 1_000_000;
        sleep_until_ns(next);
        let mut reached = false;
        client
            .drain_commands(|c| {
                chk.check(c);
                log.push(*c);
                reached |= c.status == codes::TARGET_REACHED;
            })
            .expect("receive");
        if reached {
            break;
        }
        assert!(
            t_ap.elapsed() < Duration::from_secs(20),
            "no status 24 within 20 s"
        );
    }

    // 2. One lap, one `track` sample per period to absolute deadlines.
    let n = (traj.duration_s() / dt).round() as u64 + 1;
    let first = seq;
    let sent: Vec<Sent> = (0..n)
        .map(|k| {
            let (sp, _) = traj.sample(k as f64 * dt);
            (first + k, sp.y.into(), sp.yd.into(), sp.ydd.into())
        })
        .collect();
    let on_stream_from = log.len();
    let _rt = RealtimeThread::try_fifo(10);
    let t0 = monotonic_ns() + 1_000_000;
    for (k, s) in sent.iter().enumerate() {
        sleep_until_ns(t0 + k as u64 * 1_000_000);
        let sp = TaskSetpoint::new(s.0, monotonic_ns(), SetpointMode::Track, s.1, s.2, s.3);
        client.send_setpoint(&sp).expect("send track");
        client.drain_commands(|c| log.push(*c)).expect("receive");
    }
    // The daemon plays its stream 30 ms behind and then goes stale: drain until it stops.
    let t_end = Instant::now();
    loop {
        std::thread::sleep(Duration::from_millis(5));
        let mut tracking = true;
        client
            .drain_commands(|c| {
                tracking = c.daemon_state == DaemonState::Tracking as u32;
                log.push(*c);
            })
            .expect("receive");
        if !tracking || t_end.elapsed() > Duration::from_secs(5) {
            break;
        }
    }
    std::thread::sleep(Duration::from_millis(100));
    client.drain_commands(|c| log.push(*c)).expect("receive");
    for c in &log[on_stream_from..] {
        chk.check(c);
    }

    // Every command: the stranger's rules and the arm's FK.
    assert!(chk.problems.is_empty(), "{:#?}", chk.problems);
    let worst_fk = log
        .iter()
        .map(|c| {
            let q = Vector6::from_column_slice(&c.q[..6]);
            let x = Vector6::from_column_slice(&c.x);
            let r = model.phi(&q, &x).amax();
            if r.is_nan() {
                f64::INFINITY
            } else {
                r
            }
        })
        .fold(0.0, f64::max);
    assert!(worst_fk <= 1e-9, "FK residual {worst_fk:e}");
    // Every tracking command on the client's path (the stream clock plays the samples as sent,
    // between two of them while a time warp works off a lag, or extrapolates a late client).
    let path = |tau: f64| -> [f64; 5] {
        let (sp, _) = traj.sample(tau.clamp(0.0, (n - 1) as f64) * dt);
        sp.y.into()
    };
    let (mut worst, mut tracked, mut hint, mut partial) = (0.0f64, 0u64, 0usize, 0u64);
    for c in &log[on_stream_from..] {
        if c.played_sequence < first || c.daemon_state != DaemonState::Tracking as u32 {
            continue;
        }
        if c.status == TRACK_PARTIAL {
            partial += 1;
            continue;
        }
        let newest = (c.setpoint_sequence.max(first) - first).min(n - 1) as usize;
        let (e, j, _) = match_stream(&sent, &path, newest, hint, &c.x, dt);
        hint = j;
        worst = worst.max(e);
        tracked += 1;
    }
    report(format!(
        "arm e2e: {} commands, {tracked} tracking ({partial} partial), worst distance to the \
         client's path {worst:.1e} m/rad, FK residual {worst_fk:.1e}; statuses {:?}",
        log.len(),
        chk.by_status
    ));
    assert!(
        tracked as f64 >= 0.9 * n as f64,
        "{tracked} of {n} samples tracked"
    );
    assert!(
        worst <= 1e-7,
        "a tracking command off the client's path by {worst:e}"
    );

    // The end: at rest on the path's last pose, φz as the offline simulation has it.
    let last = *log.last().expect("commands");
    let (end, _) = traj.sample(traj.duration_s());
    let end: [f64; 5] = end.y.into();
    assert!(
        (0..5).all(|i| (last.x[i] - end[i]).abs() <= 1e-9),
        "final pose {:?} vs the path's end {end:?}",
        &last.x[..5]
    );
    assert!(last.qd[..6].iter().all(|v| *v == 0.0), "at rest");
    // The offline run gets what the daemon got: as many periods of the approach's `target`
    // as the daemon answered (the nullspace motion runs during them), then the stream.
    let answered_target =
        |c: &&JointCommand| c.setpoint_sequence >= 1 && c.setpoint_sequence < first;
    let c0 = log
        .iter()
        .find(answered_target)
        .expect("target answers")
        .sequence;
    let c1 = log
        .iter()
        .rev()
        .find(answered_target)
        .expect("target answers")
        .sequence;
    let approach_cycles = c1 - c0 + 1;
    let sim = motiongen::cli_arm::simulate_arm_stream(
        &model,
        &q0,
        &cfg.motion,
        &traj,
        true,
        approach_cycles,
    )
    .expect("offline simulation");
    // Compared where both played the stream's last sample (after it the daemon's stale stop
    // brakes the nullspace motion, the offline run does not go stale).
    let s = sim.at_end.expect("the offline run played the last sample");
    let e = *log
        .iter()
        .find(|c| c.played_sequence == first + n - 1)
        .expect("the daemon played the last sample");
    assert_eq!(sim.first_not_ok, None, "the offline run follows the path");
    let st = client_status(&mut d);
    let dphi = (e.x[5] - s.x[5]).abs();
    let dq = (0..6).map(|i| (e.q[i] - s.q[i]).abs()).fold(0.0, f64::max);
    report(format!(
        "at the last sample: phi_z daemon {:.6} deg, offline {:.6} deg, |dq| {dq:.1e} rad \
         ({approach_cycles} approach periods); daemon skipped {} periods, {} late",
        e.x[5].to_degrees(),
        s.x[5].to_degrees(),
        st.0,
        st.1
    ));
    // The same inputs in the same order give the same motion. A period the loop ran late or
    // skipped (a loaded machine: CI saw 33 late periods and φz 4e-3 rad apart) changes what the
    // stream clock plays in it (a lag worked off by a time warp) and so the history a little.
    let tol = if st.0 == 0 && st.1 == 0 {
        1e-9
    } else {
        2f64.to_radians()
    };
    assert!(
        dphi <= tol,
        "final phi_z differs from the offline run by {dphi:e} rad"
    );
    d.signal(libc::SIGTERM);
    let exit = d.wait_exit(Duration::from_secs(10));
    assert!(exit.success(), "daemon exit {exit}");
}

/// (skipped periods, deadline misses) from the daemon's status record.
fn client_status(d: &mut DaemonProc) -> (u64, u64) {
    let mut obs = motiongen_client::Client::connect_observer(&d.prefix).expect("observer");
    let t0 = Instant::now();
    loop {
        if let Some(s) = obs.latest_status() {
            return (s.skipped_periods, s.deadline_misses);
        }
        assert!(t0.elapsed() < Duration::from_secs(2), "no status record");
        std::thread::sleep(Duration::from_millis(20));
    }
}
