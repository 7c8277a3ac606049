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
    let ArmDaemon {
        _dir,
        cfg,
        model,
        q0,
        mut d,
        client,
        ..
    } = ArmDaemon::start("arm", ("motion", "stream_delay_ms", "30"));
    let traj = motiongen::cli_arm::ur5_task_trajectory(&model, 1).expect("path");
    let dt = cfg.motion.controller.dt_s;

    // The robot info says what an arm's command holds (docs/ABI.md, "Joint order").
    let info = client
        .robot_info(Duration::from_secs(10))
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
    let worst_fk = worst_fk_residual(&model, &log);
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

/// Path jobs on the arm through the real daemon (issue 12: "path jobs once they exist"): a job
/// client written from docs/ABI.md submits the UR5 lap from where the arm stands (its first
/// waypoint: φz free, turned there at rest), starts it and watches it to the end; then two
/// edges from a corner the arm is not at (the approach planned as the first segment), aborted
/// on the way: a controlled stop to rest. A waypoint out of reach is refused by name. Every
/// command passes the stranger's checks and the arm's FK; every command of a running job is on
/// the waypoints' polyline.
#[test]
fn an_arm_runs_path_jobs_through_the_real_daemon() {
    use motiongen_client::{JobClient, JobRequestKind, JobSpec, JobState};
    let _g = shared();
    let ArmDaemon {
        _dir,
        prefix,
        model,
        mut d,
        client,
        ..
    } = ArmDaemon::start("armjobs", ("telemetry", "status_rate_hz", "50.0"));
    let info = client
        .robot_info(Duration::from_secs(10))
        .expect("robot info");
    let mut jobs = JobClient::connect(&prefix).expect("job services");
    let mut w = ArmWatch {
        client,
        chk: StrangerCheck::new(info),
        log: Vec::new(),
    };
    let t0 = Instant::now();
    while w.log.is_empty() {
        assert!(t0.elapsed() < Duration::from_secs(5), "no commands");
        std::thread::sleep(Duration::from_millis(10));
        w.pump();
    }
    let mut lap: Vec<[f64; 5]> = motiongen::cli_bench::ur5_waypoints(&model, 1)
        .iter()
        .map(|w| [w[0], w[1], w[2], w[3], w[4]])
        .collect();
    // The lap from where the arm stands: the config's start joints are given to 1e-6°, so its
    // pose is a few nm from the FK of the path's nominal start joints; a first waypoint that
    // far away would be planned with a (nanometre) approach segment and a fixed φz.
    let here = w.log.last().expect("commands").x;
    lap[0] = [here[0], here[1], here[2], here[3], here[4]];
    let spec = JobSpec {
        waypoints: lap.clone(),
        v_max_m_s: 0.05,
        v_max_rad_s: 10f64.to_radians(),
        t_acc_s: 0.1,
        t_jerk_s: 0.05,
        start_phi_z: None,
        phi_z_hints: None,
    };
    let cond_of = |c: &JointCommand| {
        let q = Vector6::from_column_slice(&c.q[..6]);
        model
            .jacobian_x(&q)
            .map(|j| motiongen_kinematics::criteria::cond6(&j))
            .unwrap_or(f64::INFINITY)
    };

    // A waypoint 2 m away: refused by name, no motion.
    let mut far = spec.clone();
    far.waypoints[3][0] += 2.0;
    let r = w.submit(&prefix, 9, &far);
    assert_eq!(r.result, codes::JOB_UNREACHABLE, "{r:?}");

    // 1. The lap from where the arm stands.
    let r = w.submit(&prefix, 1, &spec);
    assert_eq!(r.result, 0, "refused: {r:?}");
    assert_eq!(r.n_segments as usize, lap.len() - 1);
    let from = w.log.len();
    let started = jobs
        .simple(JobRequestKind::Start, 1, ANSWER_WAIT)
        .expect("answer");
    assert_eq!(started.result, 0);
    w.until(JobState::Done, Duration::from_secs(120));
    w.pump();
    let run = &w.log[from..];
    let job_state = motiongen_client::DaemonState::Job as u32;
    let on_job: Vec<&JointCommand> = run.iter().filter(|c| c.daemon_state == job_state).collect();
    let lap_y: Vec<nalgebra::Vector5<f64>> =
        lap.iter().map(|w| nalgebra::Vector5::from(*w)).collect();
    let on_path = on_job
        .iter()
        .map(|c| super::jobs::off_path(&lap_y, c))
        .fold(0.0, f64::max);
    let cond_max = on_job.iter().map(|c| cond_of(c)).fold(0.0, f64::max);
    let last = *w.log.last().expect("commands");
    report(format!(
        "arm job: planned {:.2} s in {:.2} s, predicted max cond {:.2}, commanded max cond \
         {cond_max:.2}, {} job commands, off the path <= {on_path:.1e}",
        r.planned_duration_s,
        r.planning_time_s,
        r.predicted_max_cond,
        on_job.len()
    ));
    assert!(
        on_job.len() as f64 >= r.planned_duration_s / 1e-3,
        "the whole plan played"
    );
    assert!(on_path <= 1e-9, "a job command off the path by {on_path:e}");
    assert!(
        cond_max <= 1.05 * r.predicted_max_cond,
        "commanded cond {cond_max} vs predicted {}",
        r.predicted_max_cond
    );
    let end = lap[lap.len() - 1];
    assert!(
        (0..5).all(|i| (last.x[i] - end[i]).abs() <= 1e-9),
        "{:?}",
        &last.x[..5]
    );

    // 2. Two edges from the rectangle's opposite corner (the approach planned from here),
    // aborted on the way.
    let part = JobSpec {
        waypoints: lap[4..=6].to_vec(),
        ..spec.clone()
    };
    let r = w.submit(&prefix, 2, &part);
    assert_eq!(r.result, 0, "refused: {r:?}");
    assert_eq!(
        r.n_segments, 2,
        "the approach is not one of the path's segments"
    );
    assert_eq!(
        jobs.simple(JobRequestKind::Start, 2, ANSWER_WAIT)
            .expect("answer")
            .result,
        0
    );
    w.until(JobState::Running, Duration::from_secs(30));
    let t_run = Instant::now();
    while t_run.elapsed() < Duration::from_millis(1500) {
        w.pump();
        std::thread::sleep(Duration::from_millis(5));
    }
    assert_eq!(
        jobs.simple(JobRequestKind::Abort, 2, ANSWER_WAIT)
            .expect("answer")
            .result,
        0
    );
    w.until(JobState::Aborted, Duration::from_secs(5));
    let t0 = Instant::now();
    loop {
        w.pump();
        let c = w.log.last().expect("commands");
        if c.qd[..6].iter().all(|v| *v == 0.0) && c.daemon_state == DaemonState::Idle as u32 {
            break;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "no rest after the abort"
        );
        std::thread::sleep(Duration::from_millis(10));
    }

    // Every command: the stranger's rules and the arm's FK.
    assert!(w.chk.problems.is_empty(), "{:#?}", w.chk.problems);
    let worst_fk = worst_fk_residual(&model, &w.log);
    assert!(worst_fk <= 1e-9, "FK residual {worst_fk:e}");
    report(format!(
        "arm jobs: {} commands, statuses {:?}, FK residual {worst_fk:.1e}",
        w.log.len(),
        w.chk.by_status
    ));
    d.signal(libc::SIGTERM);
    let exit = d.wait_exit(Duration::from_secs(20));
    assert!(exit.success(), "daemon exit {exit}\n{}", d.stderr_text());
}

const PLAN_WAIT: Duration = Duration::from_secs(60);
const ANSWER_WAIT: Duration = Duration::from_secs(5);

/// The job test's client: every command drained, checked and kept.
struct ArmWatch {
    client: motiongen_client::Client,
    chk: StrangerCheck,
    log: Vec<JointCommand>,
}

impl ArmWatch {
    /// Drain and check the commands; the job's state and result as the status record has them.
    fn pump(&mut self) -> Option<(motiongen_client::JobState, u32)> {
        let (chk, log) = (&mut self.chk, &mut self.log);
        self.client
            .drain_commands(|c| {
                chk.check(c);
                log.push(*c);
            })
            .expect("receive");
        self.client.latest_status().map(|s| {
            (
                motiongen_client::JobState::from_u32(s.job_state)
                    .unwrap_or(motiongen_client::JobState::None),
                s.job_result,
            )
        })
    }

    /// Pump until the job is in `want` (or panic after `limit`).
    fn until(&mut self, want: motiongen_client::JobState, limit: Duration) {
        let t0 = Instant::now();
        loop {
            let st = self.pump();
            if st.is_some_and(|s| s.0 == want) {
                return;
            }
            assert!(
                t0.elapsed() < limit,
                "job state {want:?} not reached: {st:?}"
            );
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// Submit `spec` as job `id`: the submit blocks while the daemon plans (a second or so), so
    /// it runs on its own thread with its own job client while this one drains every command
    /// (none may be lost: the checks compare consecutive commands).
    fn submit(
        &mut self,
        prefix: &str,
        id: u64,
        spec: &motiongen_client::JobSpec,
    ) -> motiongen_client::JobReply {
        let (prefix, spec) = (prefix.to_string(), spec.clone());
        let h = std::thread::spawn(move || {
            motiongen_client::JobClient::connect(&prefix)
                .expect("job services")
                .submit(id, &spec, PLAN_WAIT)
                .expect("answer")
        });
        while !h.is_finished() {
            self.pump();
            std::thread::sleep(Duration::from_millis(2));
        }
        h.join().expect("submit thread")
    }
}

/// The arm daemon of a test: `motiongen run` on the embedded arm config (one extra key, info
/// logging), connected.
struct ArmDaemon {
    _dir: TestDir,
    prefix: String,
    cfg: motiongen::app_config::AppConfig,
    model: motiongen_kinematics::serial::SerialModel,
    q0: Vector6<f64>,
    d: DaemonProc,
    client: motiongen_client::Client,
}

impl ArmDaemon {
    fn start(name: &str, extra: (&str, &str, &str)) -> Self {
        let dir = TestDir::new(name);
        let prefix = unique_prefix(name);
        let cfg_path = motiongen::cli_arm::write_arm_config(
            dir.path(),
            &prefix,
            false,
            &[
                extra,
                ("logging", "level", "\"info\""),
                ("initial", "source", "\"static\""),
            ],
        )
        .expect("arm config");
        let cfg = motiongen::app_config::load(&cfg_path).expect("arm config loads");
        let (model, q0) = motiongen::cli_arm::arm_of(&cfg).expect("an arm");
        let mut d = DaemonProc::start(dir.path(), &cfg_path, &prefix, name);
        let client = d.connect(Duration::from_secs(10));
        Self {
            _dir: dir,
            prefix,
            cfg,
            model,
            q0,
            d,
            client,
        }
    }
}

/// The largest |Φ(q, x)|∞ of the commands by the arm's FK (NaN counts as infinite).
fn worst_fk_residual(
    model: &motiongen_kinematics::serial::SerialModel,
    log: &[JointCommand],
) -> f64 {
    log.iter()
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
        .fold(0.0, f64::max)
}
