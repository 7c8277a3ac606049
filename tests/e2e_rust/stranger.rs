//! The integrator's contract (issue 11), tested as a stranger would: a client that knows only
//! `docs/ABI.md` and what the robot-info service says — no robot file, no kinematics. It
//! checks every command against the published limits and against the previous command, and
//! uses only the documented rules: approach with `target` until status 24, stream from there
//! one sample per period with `sequence` = time, resume after its own 100 ms stall at the
//! sequence of the current time, end the stream with the end-of-stream flag (no stale event);
//! then two clients SIGKILLed and a third that connects at once; then the daemon SIGKILLed
//! while that client's stream moves the robot: the drive (`motiongen sim-drive`) stops by
//! itself, the restarted daemon's first command is the drive's measured state (≤ 1e-9 m), it
//! refuses the old stream by name (status 7) and holds, and no drive sample steps.

use super::common::*;
use motiongen_client::{codes, Client, DaemonState, JointCommand, RobotInfo, TaskSetpoint};
use motiongen_client::{RobotKind, SetpointMode};
use motiongen_daemon::clock::{monotonic_ns, sleep_until_ns};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// What a stranger checks on every command, from `RobotInfo` alone (also the arm's e2e test).
pub struct StrangerCheck {
    info: RobotInfo,
    dt: f64,
    last: Option<JointCommand>,
    pub commands: u64,
    pub problems: Vec<String>,
    pub by_status: std::collections::BTreeMap<u32, u64>,
}

impl StrangerCheck {
    pub fn new(info: RobotInfo) -> Self {
        Self {
            info,
            dt: info.period_ns as f64 * 1e-9,
            last: None,
            commands: 0,
            problems: Vec::new(),
            by_status: Default::default(),
        }
    }

    fn problem(&mut self, c: &JointCommand, what: String) {
        if self.problems.len() < 10 {
            self.problems
                .push(format!("command {}: {what}", c.sequence));
        }
    }

    pub fn check(&mut self, c: &JointCommand) {
        self.commands += 1;
        *self.by_status.entry(c.status).or_default() += 1;
        let i = self.info;
        let n = i.n_joints as usize;
        if c.abi_version != motiongen_client::ABI_VERSION || c.n_joints != i.n_joints {
            self.problem(
                c,
                format!("header {} / {} joints", c.abi_version, c.n_joints),
            );
        }
        let slack = |lim: f64| lim * (1.0 + 1e-9) + 1e-12;
        let ball = |k: usize| i.joint_kind[k] == motiongen_ipc::JointKind::BALL;
        for k in 0..n {
            let (q, qd, qdd) = (c.q[k], c.qd[k], c.qdd[k]);
            if !(q.is_finite() && qd.is_finite() && qdd.is_finite()) {
                self.problem(c, format!("joint {k} not finite"));
            } else if q < i.q_min[k] - 1e-12
                || q > i.q_max[k] + 1e-12
                || (!ball(k) && (qd.abs() > slack(i.qd_max[k]) || qdd.abs() > slack(i.qdd_max[k])))
            {
                self.problem(c, format!("joint {k} outside its limits: {q} {qd} {qdd}"));
            }
        }
        // Ball joints: three consecutive entries of kind 3, |ω| and |α| limited (docs/ABI.md
        // "Ball joints").
        let starts = (0..n).filter(|&k| ball(k) && (k == 0 || !ball(k - 1)));
        for k in starts.clone() {
            let (w, a) = (BallAbi::omega(c, k), BallAbi::alpha(c, k));
            if w.norm() > slack(i.qd_max[k]) || a.norm() > slack(i.qdd_max[k]) {
                self.problem(
                    c,
                    format!("ball joint {k}: |w| {} |a| {}", w.norm(), a.norm()),
                );
            }
        }
        for (a, &k) in i.actuated_index[..i.n_actuated as usize].iter().enumerate() {
            if c.theta[a] != c.q[k as usize] {
                self.problem(c, format!("theta[{a}] != q[{k}]"));
            }
        }
        if let Some(p) = self.last {
            if c.sequence != p.sequence + 1 {
                self.problem(c, format!("sequence {} after {}", c.sequence, p.sequence));
            }
            // Consecutive commands are one sample of motion apart (docs/ABI.md "Commands"),
            // also across skipped periods: the velocity changes by what the acceleration limit
            // allows over one sample; the position continues the previous velocity.
            let h = self.dt;
            for k in starts {
                let wp = BallAbi::omega(&p, k);
                let dw = (BallAbi::omega(c, k) - wp).norm();
                if dw > slack(i.qdd_max[k] * h) {
                    self.problem(c, format!("ball joint {k}: |dw| {dw:e} in {h} s"));
                }
                let r = BallAbi::rotvec(&(BallAbi::b(c, k) * BallAbi::b(&p, k).transpose()));
                let dr = (r - wp * h).norm();
                if dr > slack(0.5 * i.qdd_max[k] * h * h) + 1e-9 {
                    self.problem(c, format!("ball joint {k}: rotation step {dr:e} in {h} s"));
                }
            }
            for k in 0..n {
                if ball(k) {
                    continue;
                }
                let dqd = (c.qd[k] - p.qd[k]).abs();
                if dqd > slack(i.qdd_max[k] * h) {
                    self.problem(c, format!("joint {k}: velocity step {dqd:e} in {h} s"));
                }
                let mut dq = c.q[k] - p.q[k] - p.qd[k] * h;
                if i.joint_kind[k] == motiongen_ipc::JointKind::REVOLUTE {
                    // Passive angles may be re-labelled by pi (docs/ABI.md, "Joint order").
                    dq -= (dq / std::f64::consts::PI).round() * std::f64::consts::PI;
                }
                if dq.abs() > slack(0.5 * i.qdd_max[k] * h * h) + 1e-9 {
                    self.problem(c, format!("joint {k}: position step {dq:e} in {h} s"));
                }
            }
        }
        self.last = Some(*c);
    }
}

/// The formulas of docs/ABI.md "Ball joints" (written from the document, not from the
/// daemon's code): B, ω, α of the ball joint whose angles start at entry k.
struct BallAbi;

impl BallAbi {
    fn z(c: &JointCommand, k: usize) -> [nalgebra::Vector3<f64>; 3] {
        let (a, b) = (c.q[k], c.q[k + 1]);
        [
            nalgebra::Vector3::new(0.0, 0.0, 1.0),
            nalgebra::Vector3::new(a.sin(), -a.cos(), 0.0),
            nalgebra::Vector3::new(a.cos() * b.sin(), a.sin() * b.sin(), -b.cos()),
        ]
    }
    fn omega(c: &JointCommand, k: usize) -> nalgebra::Vector3<f64> {
        let z = Self::z(c, k);
        z[0] * c.qd[k] + z[1] * c.qd[k + 1] + z[2] * c.qd[k + 2]
    }
    fn alpha(c: &JointCommand, k: usize) -> nalgebra::Vector3<f64> {
        let z = Self::z(c, k);
        let wa = z[0] * c.qd[k];
        let wb = wa + z[1] * c.qd[k + 1];
        z[0] * c.qdd[k]
            + z[1] * c.qdd[k + 1]
            + z[2] * c.qdd[k + 2]
            + wa.cross(&z[1]) * c.qd[k + 1]
            + wb.cross(&z[2]) * c.qd[k + 2]
    }
    fn b(c: &JointCommand, k: usize) -> nalgebra::Matrix3<f64> {
        let rz = |t: f64| nalgebra::Rotation3::from_axis_angle(&nalgebra::Vector3::z_axis(), t);
        let rx = nalgebra::Rotation3::from_axis_angle(
            &nalgebra::Vector3::x_axis(),
            std::f64::consts::FRAC_PI_2,
        );
        (rz(c.q[k]) * rx * rz(c.q[k + 1]) * rx * rz(c.q[k + 2])).into_inner()
    }
    fn rotvec(r: &nalgebra::Matrix3<f64>) -> nalgebra::Vector3<f64> {
        nalgebra::Rotation3::from_matrix_unchecked(*r).scaled_axis()
    }
}

fn drain(obs: &Client, chk: &mut StrangerCheck, log: &mut Vec<JointCommand>) {
    let _ = obs.drain_commands(|c| {
        chk.check(c);
        log.push(*c);
    });
}

/// Rest-to-rest motion from `a` to `b`: velocity ramps up over `ta` (minimum-jerk profile),
/// cruises for `tc`, ramps down over `ta`; at `t`: (y, ẏ, ÿ). During the cruise ÿ = 0, so the
/// daemon's extrapolation over a client stall there is exact (docs/ABI.md: extrapolated with
/// constant ÿ).
fn ramp_cruise(
    a: [f64; 5],
    b: [f64; 5],
    ta: f64,
    tc: f64,
    t: f64,
) -> ([f64; 5], [f64; 5], [f64; 5]) {
    let p = |s: f64| 10.0 * s.powi(3) - 15.0 * s.powi(4) + 6.0 * s.powi(5);
    let dp = |s: f64| 30.0 * s.powi(2) - 60.0 * s.powi(3) + 30.0 * s.powi(4);
    let ip = |s: f64| 2.5 * s.powi(4) - 3.0 * s.powi(5) + s.powi(6);
    // Unit distance: 0.5·ta + tc + 0.5·ta at velocity 1/(ta + tc).
    let v = 1.0 / (ta + tc);
    let t = t.clamp(0.0, 2.0 * ta + tc);
    let (u, ud, udd) = if t < ta {
        let s = t / ta;
        (v * ta * ip(s), v * p(s), v * dp(s) / ta)
    } else if t < ta + tc {
        (v * (0.5 * ta + (t - ta)), v, 0.0)
    } else {
        let s = (2.0 * ta + tc - t) / ta;
        (1.0 - v * ta * ip(s), v * p(s), -v * dp(s) / ta)
    };
    let mut out = ([0.0; 5], [0.0; 5], [0.0; 5]);
    for i in 0..5 {
        let d = b[i] - a[i];
        out.0[i] = a[i] + d * u;
        out.1[i] = d * ud;
        out.2[i] = d * udd;
    }
    out
}

fn task_of(c: &JointCommand) -> [f64; 5] {
    [c.x[0], c.x[1], c.x[2], c.x[3], c.x[4]]
}

/// Send `target` every period until 5 commands in a row report status 24 at the goal.
fn reach(
    client: &Client,
    chk: &mut StrangerCheck,
    log: &mut Vec<JointCommand>,
    seq: &mut u64,
    goal: [f64; 5],
) -> Duration {
    let t0 = Instant::now();
    let mut next = monotonic_ns();
    let mut reached_for = 0;
    while reached_for < 5 {
        let sp = TaskSetpoint::new(
            *seq,
            monotonic_ns(),
            SetpointMode::Target,
            goal,
            [0.0; 5],
            [0.0; 5],
        );
        client.send_setpoint(&sp).unwrap();
        *seq += 1;
        next += 1_000_000;
        sleep_until_ns(next);
        let before = log.len();
        drain(client, chk, log);
        for c in &log[before..] {
            if c.status == codes::TARGET_REACHED {
                assert_eq!(task_of(c), goal, "status 24 away from the goal");
                reached_for += 1;
            } else {
                reached_for = 0;
            }
        }
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "target not reached in 20 s"
        );
    }
    t0.elapsed()
}

#[test]
fn a_stranger_client_from_the_abi_page_and_the_robot_info() {
    let _beside = super::shared();
    let t_test = Instant::now();
    let dir = TestDir::new("stranger");
    let prefix = unique_prefix("stranger");
    // A stall of 100 ms is inside this deployment's stale timeout (a documented knob).
    // The service configuration's start: the daemon beside a drive, from its measured state.
    let cfg = write_drive_config(
        dir.path(),
        &prefix,
        &[("loop", "setpoint_timeout_ms", "250")],
    );
    // The drive's command timeout for a daemon without SCHED_FIFO on a shared machine (as
    // `motiongen demo` without --rt).
    let drive = DriveProc::start(dir.path(), &cfg, &["--timeout-ms", "100"], "drive");
    let drive_log = JointStateLog::start(&format!("{prefix}/actuator_state"));
    let mut d = DaemonProc::start(dir.path(), &cfg, &prefix, "daemon");
    drop(d.connect(Duration::from_secs(20)));
    let mut client = Client::connect(&prefix).unwrap();

    // 1. Robot info: everything needed to check commands, and true to the robot file.
    let info = client
        .robot_info(Duration::from_secs(10))
        .expect("robot info");
    assert_eq!(info.kind, RobotKind::Hexapod6Ups as u32);
    assert_eq!((info.n_joints, info.n_actuated), (36, 6));
    assert_eq!(info.period_ns, 1_000_000);
    assert_eq!(
        RobotInfo::name_of(&info.joint_names[2]),
        Some("leg0_stroke")
    );
    assert_eq!(
        RobotInfo::name_of(&info.daemon_version),
        Some(env!("CARGO_PKG_VERSION"))
    );
    let (model, _, _) = milling();
    let l = model.joint_limits();
    assert_eq!((info.q_min, info.q_max), (l.q_min, l.q_max));
    // Ball joints (kind 3, the spherical joints' angles) carry the |ω|, |α| limits that the
    // per-angle ones imply (docs/ABI.md "Ball joints"); every other joint its own.
    for k in 0..36 {
        let (v, a) = if k % 6 >= 3 {
            assert_eq!(info.joint_kind[k], motiongen_ipc::JointKind::BALL);
            let v = l.qd_max[k];
            (5f64.sqrt() * v, 5f64.sqrt() * l.qdd_max[k] + 3.0 * v * v)
        } else {
            (l.qd_max[k], l.qdd_max[k])
        };
        assert_eq!((info.qd_max[k], info.qdd_max[k]), (v, a), "joint {k}");
    }
    let robot_bytes = std::fs::read(repo(ROBOT)).unwrap();
    assert_eq!(info.robot_file_hash, motiongen_ipc::fnv1a64(&robot_bytes));
    let mut chk = StrangerCheck::new(info);
    let mut log = Vec::new();

    // 2. Where the task is (the first command), then a target 10 mm away, until status 24.
    let t0 = Instant::now();
    while log.is_empty() {
        drain(&client, &mut chk, &mut log);
        assert!(t0.elapsed() < Duration::from_secs(2));
        std::thread::sleep(Duration::from_millis(2));
    }
    let y0 = task_of(&log[log.len() - 1]);
    let mut goal = y0;
    goal[0] += 0.010;
    let mut seq = 1u64;
    let took = reach(&client, &mut chk, &mut log, &mut seq, goal);
    report(format!(
        "stranger: target reached after {:.3} s",
        took.as_secs_f64()
    ));

    // 3. A 2 s stream from there (40 mm in x, 20 mm in y, 5 deg in phi_x; ramp, cruise, ramp),
    //    one sample per period with sequence = time; a 100 ms stall in the middle of the
    //    cruise, resumed at the sequence of the current time; the last sample flagged end of
    //    stream.
    let mut end = goal;
    end[0] += 0.040;
    end[1] += 0.020;
    end[3] += 5f64.to_radians();
    let (t_s, dt) = (2.0, 1e-3);
    let n = (t_s / dt) as u64;
    let s0 = seq; // sample k has sequence s0 + k, time t_start + k·dt
    let t_start = monotonic_ns() + 1_000_000;
    let mut k = 0u64;
    let mut stalled = false;
    let mut skipped = 0;
    while k <= n {
        sleep_until_ns(t_start + k * 1_000_000);
        let (y, yd, ydd) = ramp_cruise(goal, end, 0.5, t_s - 1.0, k as f64 * dt);
        let mut sp = TaskSetpoint::new(s0 + k, monotonic_ns(), SetpointMode::Track, y, yd, ydd);
        if k == n {
            sp = sp.end_of_stream();
        }
        client.send_setpoint(&sp).unwrap();
        drain(&client, &mut chk, &mut log);
        if !stalled && k == n / 2 {
            stalled = true;
            std::thread::sleep(Duration::from_millis(100));
            // The documented resume: the sample for now, not the one after the last sent.
            let now_k = (monotonic_ns().saturating_sub(t_start)) / 1_000_000;
            skipped = now_k - k;
            k = now_k.min(n);
            continue;
        }
        k += 1;
    }
    seq = s0 + n + 1;
    // Until the daemon has played the last sample and gone idle.
    let t_wait = Instant::now();
    while log
        .last()
        .is_none_or(|c| c.daemon_state != DaemonState::Idle as u32)
    {
        drain(&client, &mut chk, &mut log);
        assert!(
            t_wait.elapsed() < Duration::from_secs(5),
            "the stream did not end"
        );
        std::thread::sleep(Duration::from_millis(2));
    }
    let t_hold = Instant::now();
    while t_hold.elapsed() < Duration::from_millis(300) {
        std::thread::sleep(Duration::from_millis(2));
        drain(&client, &mut chk, &mut log);
    }
    let csv: String = log
        .iter()
        .map(|c| {
            format!(
                "{},{},{},{},{},{},{:.9},{:.9},{:.9},{:.9}\n",
                c.sequence,
                c.cycle,
                c.daemon_state,
                c.status,
                c.setpoint_sequence,
                c.played_sequence,
                c.x[0],
                c.x[1],
                c.x[3],
                c.x[5]
            )
        })
        .collect();
    std::fs::write(dir.path().join("stream.csv"), csv).unwrap();
    let st = fresh_status(&mut client);
    let played_end = log
        .iter()
        .find(|c| c.played_sequence == s0 + n)
        .unwrap_or_else(|| {
            let tail: Vec<_> = log
                .iter()
                .filter(|c| c.setpoint_sequence + 5 >= s0 + n)
                .take(8)
                .map(|c| (c.daemon_state, c.status, c.setpoint_sequence, c.played_sequence))
                .collect();
            panic!(
                "the end sample {} was not played: statuses {:?}, around the end (state, status, setpoint, played): {tail:?}",
                s0 + n,
                chk.by_status
            )
        });
    let last = *log.last().unwrap();
    report(format!(
        "stranger: stream of {} samples, stall 100 ms ({skipped} samples not sent), ended: stale events {}, stream ends {}, statuses {:?}",
        n + 1,
        st.stale_events,
        st.stream_ends,
        chk.by_status
    ));
    assert!(skipped >= 90, "the stall skipped {skipped} samples");
    assert_eq!((st.stale_events, st.stream_ends), (0, 1));
    // At the end sample as sent (within 1e-9: on a loaded VM the command may still be
    // converging onto the stream there — seen 2e-10).
    let near = |a: [f64; 5], b: [f64; 5]| (0..5).all(|i| (a[i] - b[i]).abs() <= 1e-9);
    assert!(
        near(task_of(played_end), end),
        "the end sample: {:?} vs {end:?}",
        task_of(played_end)
    );
    assert!(
        near(task_of(&last), end),
        "held at the end: {:?}",
        task_of(&last)
    );
    assert_eq!(last.status, codes::HOLDING);
    for code in [
        codes::REJECT_JUMP,
        codes::REJECT_UNSAFE,
        codes::REJECT_STREAM_START,
    ] {
        assert_eq!(chk.by_status.get(&code), None, "status {code} seen");
    }
    assert!(chk.problems.is_empty(), "{:#?}", chk.problems);

    // 4. Back to a target after the ended stream: a new stream id, reached again.
    let id_before = last.stream_id;
    let took = reach(&client, &mut chk, &mut log, &mut seq, goal);
    assert!(log.last().unwrap().stream_id > id_before);
    report(format!(
        "stranger: second target reached after {:.3} s",
        took.as_secs_f64()
    ));
    assert!(chk.problems.is_empty(), "{:#?}", chk.problems);
    drop(client);

    // 5. Two clients SIGKILLed while connected (each holding a setpoint publisher slot), then a
    //    third connects at once.
    let mut obs = Client::connect_observer(&prefix).unwrap();
    for round in 0..2 {
        let id0 = fresh_status(&mut obs).stream_id;
        let mut streamer = Command::new(BIN)
            .args(["stream", "--scenario"])
            .arg(repo(MILLING))
            .args(["--prefix", &prefix])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let t0 = Instant::now();
        while fresh_status(&mut obs).stream_id == id0 {
            assert!(
                t0.elapsed() < Duration::from_secs(10),
                "round {round}: not heard"
            );
            assert!(streamer.try_wait().unwrap().is_none());
            std::thread::sleep(Duration::from_millis(10));
        }
        streamer.kill().unwrap();
        streamer.wait().unwrap();
    }
    let third = Client::connect(&prefix).expect("a third client connects right after two crashes");
    // It is heard once the killed stream went stale: a hold, answered with its sequence.
    let t0 = Instant::now();
    let mut s = 1u64;
    let answered = loop {
        let sp = TaskSetpoint::new(
            s,
            monotonic_ns(),
            SetpointMode::Hold,
            [0.0; 5],
            [0.0; 5],
            [0.0; 5],
        );
        third.send_setpoint(&sp).unwrap();
        std::thread::sleep(Duration::from_millis(1));
        if let Some(c) = third.latest_command() {
            if c.setpoint_sequence == s && c.daemon_state == DaemonState::Tracking as u32 {
                break c;
            }
        }
        s += 1;
        assert!(
            t0.elapsed() < Duration::from_secs(5),
            "the third client is not heard"
        );
    };
    report(format!(
        "stranger: third client heard after {:.3} s (stream id {})",
        t0.elapsed().as_secs_f64(),
        answered.stream_id
    ));

    // 6. The third client moves the robot 15 mm away (target until status 24), then streams a
    //    slow motion in y from there (5 mm/s after a 0.5 s rest-to-speed ramp) and the daemon
    //    is SIGKILLed 0.4 s into it, while the robot moves. The drive quick-stops by itself;
    //    the client goes on streaming its motion; the restarted daemon starts exactly where the
    //    drive stands (its first command is the drive's measured state), refuses the old
    //    stream by name (status 7: it does not continue the robot's pose) and holds.
    let mut chk3 = StrangerCheck::new(info);
    let mut log3 = Vec::new();
    let mut away = task_of(&answered);
    away[1] -= 0.015;
    s += 1;
    reach(&third, &mut chk3, &mut log3, &mut s, away);
    assert!(chk3.problems.is_empty(), "{:#?}", chk3.problems);
    let (v_y, t_ramp) = (0.005, 0.5);
    let moving = |t: f64| -> ([f64; 5], [f64; 5], [f64; 5]) {
        // Velocity v_y·s(t/T_r) with the quintic s (zero acceleration at both ends of the
        // ramp); position its integral.
        let tau = (t / t_ramp).min(1.0);
        let (big_s, small_s, ds) = (
            2.5 * tau.powi(4) - 3.0 * tau.powi(5) + tau.powi(6),
            tau.powi(3) * (10.0 - 15.0 * tau + 6.0 * tau * tau),
            30.0 * tau * tau * (1.0 - tau) * (1.0 - tau),
        );
        let (mut y, mut yd, mut ydd) = (away, [0.0; 5], [0.0; 5]);
        y[1] += if t < t_ramp {
            v_y * t_ramp * big_s
        } else {
            v_y * (0.5 * t_ramp + (t - t_ramp))
        };
        yd[1] = v_y * small_s;
        ydd[1] = if t < t_ramp { v_y / t_ramp * ds } else { 0.0 };
        (y, yd, ydd)
    };
    let t_stream = monotonic_ns();
    let mut next = t_stream;
    let mut d2 = None;
    let mut t_kill = 0;
    let mut after = Vec::new();
    let mut before_kill = Vec::new();
    while monotonic_ns() < t_stream + 4_400_000_000 {
        let t = monotonic_ns().saturating_sub(t_stream) as f64 * 1e-9;
        s += 1;
        let (y, yd, ydd) = moving(t);
        let sp = TaskSetpoint::new(s, monotonic_ns(), SetpointMode::Track, y, yd, ydd);
        let _ = third.send_setpoint(&sp);
        next += 1_000_000;
        sleep_until_ns(next);
        if t_kill == 0 && t >= 0.4 {
            let _ = third.drain_commands(|c| before_kill.push(*c));
            d.kill9();
            t_kill = monotonic_ns();
        }
        // Restarted after 200 ms, as systemd's RestartSec would (longer than this drive's
        // 100 ms command timeout: docs/ABI.md "Drive side").
        if d2.is_none() && t_kill != 0 && monotonic_ns() > t_kill + 200_000_000 {
            d2 = Some(DaemonProc::start(dir.path(), &cfg, &prefix, "daemon2"));
        }
        let _ = third.drain_commands(|c| {
            if d2.is_some() {
                after.push(*c)
            } else {
                before_kill.push(*c)
            }
        });
        if let Some(d2) = d2.as_mut() {
            assert!(d2.alive(), "restarted daemon died: {}", d2.stderr_text());
        }
    }
    let mut d2 = d2.expect("the daemon was restarted");
    let last_old = *before_kill.last().expect("commands before the kill");
    assert_eq!(
        last_old.daemon_state,
        DaemonState::Tracking as u32,
        "killed while tracking"
    );
    let moving_at_kill = last_old.thetad[..6]
        .iter()
        .fold(0.0f64, |m, v| m.max(v.abs()));
    // The restarted daemon's commands (its sequence restarts at 1, stamped after the kill).
    let first_new = after
        .iter()
        .position(|c| c.sequence == 1 && c.timestamp_ns > t_kill)
        .expect("commands of the restarted daemon");
    let new = &after[first_new..];
    let chk2 = &mut StrangerCheck::new(info);
    for c in new {
        chk2.check(c);
    }
    // Every command that answers a new sample of the old stream refuses it by name; the
    // others (periods without a new sample) hold.
    let (mut answers, mut refused) = (0, 0);
    for w in new.windows(2) {
        if w[1].setpoint_sequence > w[0].setpoint_sequence {
            answers += 1;
            refused += usize::from(w[1].status == codes::REJECT_STREAM_START);
        }
    }
    let y_init = task_of(&new[0]);
    // The drive's samples: the restarted daemon's first command is the newest one before it.
    std::thread::sleep(Duration::from_millis(50));
    let samples = drive_log.stop();
    let meas = samples
        .iter()
        .rev()
        .find(|x| x.1 < new[0].timestamp_ns)
        .expect("a drive sample before the restarted daemon's first command");
    let dev = (0..6)
        .map(|i| (new[0].theta[i] - meas.2[i]).abs())
        .fold(0.0, f64::max);
    let triples = super::drive::check_drive_samples(&samples, "stranger restart");
    report(format!(
        "stranger: killed while tracking at leg speed {:.2} mm/s; restarted daemon: {} commands, first {:.1} ms after the kill, {dev:.1e} m from the drive's state; {answers} answered a new sample of the old stream, {refused} of them refused it (status 7), statuses {:?}; {triples} drive sample triples consistent",
        moving_at_kill * 1e3,
        new.len(),
        new[0].timestamp_ns.saturating_sub(t_kill) as f64 * 1e-6,
        chk2.by_status
    ));
    assert!(
        moving_at_kill > 1e-4,
        "the robot was not moving at the kill"
    );
    assert!(
        dev <= 1e-9,
        "the restarted daemon's first command is {dev:e} m from the drive's measured state"
    );
    assert!(answers > 1000, "{answers} answers");
    assert_eq!(refused, answers);
    let allowed = [codes::REJECT_STREAM_START, codes::HOLDING, codes::STOPPING];
    assert!(
        new.iter().all(|c| allowed.contains(&c.status)),
        "{:?}",
        chk2.by_status
    );
    // The task never moves (the nullspace motion may still turn phi_z while holding).
    assert!(new.iter().all(|c| task_of(c) == y_init), "the task moved");
    // No step anywhere: the drive's samples across the kill, its quick stop and the restart
    // are consistent sample to sample (checked above), and the drive saw nothing to refuse.
    assert!(triples > 1000, "{triples} drive sample triples");
    assert!(chk2.problems.is_empty(), "{:#?}", chk2.problems);
    // `motiongen status --watch` as a person watching the machine sees it (an observer).
    let out = Command::new(BIN)
        .args(["status", "--watch", "--count", "2", "--prefix", &prefix])
        .output()
        .unwrap();
    let screen = String::from_utf8_lossy(&out.stdout);
    report(format!("stranger: status --watch:\n{screen}"));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for key in [
        "state ",
        "robot hexapod",
        "deadline misses",
        "wake-up p50/p99/max",
        "stream   id",
        "cond",
        "max |qd|/qd_max",
    ] {
        assert!(screen.contains(key), "'{key}' missing in:\n{screen}");
    }
    assert_eq!(screen.matches("motiongen ").count(), 2, "two screens");
    drop(third);
    drop(obs);
    let mut watcher = d2.connect(Duration::from_secs(5));
    let (_st, exit, _) = terminate(&mut d2, &mut watcher, None);
    assert!(exit.success());
    let rep = drive.finish();
    report(format!("stranger: drive: {rep}"));
    assert_eq!(rep["violations"], 0);
    assert_eq!(rep["refused"], 0);
    assert_eq!(rep["instances"], 2);
    assert_eq!(rep["stop_beyond_limits"], 0);
    report(format!(
        "stranger: test took {:.1} s",
        t_test.elapsed().as_secs_f64()
    ));
}

/// A status record at most one status period old (10 Hz default).
fn fresh_status(c: &mut Client) -> motiongen_client::DaemonStatus {
    std::thread::sleep(Duration::from_millis(120));
    c.latest_status().expect("a status record")
}
