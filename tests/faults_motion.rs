//! Issue 6, the fault-model rows handled by the motion layer, each driven directly (no IPC)
//! through the real daemon loop on a simulated clock (`cli_soak::SimLoop`: `rt_loop::Loop`, the
//! code of `rt_loop::run`, one period at a time) or straight into `MotionController` where a
//! row is about what gets past the loop. Every command of every test goes through the output
//! invariant check (`cli_soak::Invariant`: finite, q/q̇/q̈ limits, Φ(q, x) = 0, increasing
//! sequence, position and velocity steps within what q̈_max allows over one sample). Table:
//! docs/faults.md.

mod common;

use motiongen::app_config::AppConfig;
use motiongen::cli_soak::{Invariant, SimLoop, World};
use motiongen_daemon::{CycleController, CycleInfo};
use motiongen_ipc::messages::{
    DaemonState, DaemonStatus, JointCommand, SetpointMode, TaskSetpoint, ABI_VERSION,
};
use motiongen_kinematics::hexapod::JointLimitArrays;
use motiongen_motion::{codes, InjectedFault, JumpPolicy, MotionController};

const DEG: f64 = std::f64::consts::PI / 180.0;

struct Rig {
    cfg: AppConfig,
    lim: JointLimitArrays<36>,
    ctl: MotionController,
    lp: SimLoop,
    inv: Invariant,
    /// Assert every command at once (else count, and assert at the end).
    strict: bool,
    cmd: JointCommand,
    seq: u64,
    n: u64,
    log: Vec<JointCommand>,
}

impl Rig {
    fn new(world: World) -> Self {
        Self::with(world, |_| {})
    }

    /// As `new`, with the config changed by `f` first.
    fn with(world: World, f: impl FnOnce(&mut AppConfig)) -> Self {
        let mut cfg = world.config().expect("config");
        f(&mut cfg);
        let mut ctl = MotionController::new(cfg.hexapod().expect("hexapod"), &cfg.motion)
            .expect("controller");
        ctl.warm_up();
        Self {
            lim: cfg.hexapod().expect("hexapod").joint_limits(),
            lp: SimLoop::new(&cfg.daemon.loop_),
            inv: Invariant::new(cfg.hexapod().expect("hexapod"), cfg.motion.controller.dt_s),
            strict: true,
            ctl,
            cfg,
            cmd: JointCommand::EMPTY,
            seq: 0,
            n: 0,
            log: Vec::new(),
        }
    }

    fn dt(&self) -> f64 {
        self.cfg.motion.controller.dt_s
    }

    fn y0(&self) -> [f64; 5] {
        let x = self.cfg.motion.initial_x;
        [x[0], x[1], x[2], x[3], x[4]]
    }

    fn sp(&mut self, mode: SetpointMode, y: [f64; 5], yd: [f64; 5], ydd: [f64; 5]) -> TaskSetpoint {
        self.seq += 1;
        TaskSetpoint::new(self.seq, 0, mode, y, yd, ydd)
    }

    fn check(&mut self) -> JointCommand {
        // One command sequence over loop cycles and direct calls.
        self.n += 1;
        self.cmd.sequence = self.n;
        let c = self.cmd;
        let ok = self.inv.check(&c);
        assert!(
            ok || !self.strict,
            "invariant: {:?}",
            self.inv.s.first_violation
        );
        self.log.push(c);
        c
    }

    /// One period of the real loop with `msgs` arriving.
    fn cycle(&mut self, msgs: &[TaskSetpoint]) -> JointCommand {
        let (c, _) = self.lp.cycle(&mut self.ctl, msgs).expect("the loop runs");
        self.cmd = c;
        self.check()
    }

    /// The loop's counters.
    fn counters(&self) -> DaemonStatus {
        self.lp.status()
    }

    /// One cycle that hands `sp` straight to the controller (past the loop's checks).
    fn direct(&mut self, sp: &TaskSetpoint) -> JointCommand {
        let info = CycleInfo {
            cycle: 0,
            release_ns: 0,
            period_ns: 1_000_000,
        };
        let code = self.ctl.step(Some(sp), &info, &mut self.cmd);
        self.cmd.status = code;
        self.check()
    }

    /// One shutdown (SIGTERM) period of the loop: a controlled stop. The loop ends once at
    /// rest; further calls go to the controller directly (holding at rest).
    fn controlled_stop(&mut self) -> (JointCommand, bool) {
        self.lp.shutdown();
        let at_rest = match self.lp.cycle(&mut self.ctl, &[]) {
            Some((c, at_rest)) => {
                self.cmd = c;
                at_rest
            }
            None => {
                let info = CycleInfo {
                    cycle: 0,
                    release_ns: 0,
                    period_ns: 1_000_000,
                };
                let s = self.ctl.controlled_stop(&info, &mut self.cmd);
                self.cmd.status = s.code;
                s.at_rest
            }
        };
        (self.check(), at_rest)
    }

    /// Approach `goal` with target setpoints (re-sent every cycle) until at rest on it.
    fn approach(&mut self, goal: [f64; 5]) -> usize {
        let mut at = 0;
        for k in 0..20_000 {
            let m = self.sp(SetpointMode::Target, goal, [0.0; 5], [0.0; 5]);
            let c = self.cycle(&[m]);
            if (0..5).all(|i| c.x[i] == goal[i]) {
                at += 1;
                if at > 5 {
                    return k;
                }
            }
        }
        panic!("did not arrive at {goal:?}");
    }

    /// Track y0 + A(1 − cos ωt)/2 for `n` samples from rest at the current pose.
    fn track_cosine(&mut self, amp: [f64; 5], omega: f64, n: usize) -> Vec<u32> {
        let y0 = self.log.last().map(|c| c.x).unwrap();
        let mut codes = Vec::new();
        for k in 0..n {
            let t = k as f64 * self.dt();
            let f = |i: usize| y0[i] + amp[i] * 0.5 * (1.0 - (omega * t).cos());
            let y = [f(0), f(1), f(2), f(3), f(4)];
            let yd = amp.map(|a| a * 0.5 * omega * (omega * t).sin());
            let ydd = amp.map(|a| a * 0.5 * omega * omega * (omega * t).cos());
            let m = self.sp(SetpointMode::Track, y, yd, ydd);
            codes.push(self.cycle(&[m]).status);
        }
        codes
    }

    fn hold(&mut self, n: usize) {
        for _ in 0..n {
            let m = self.sp(SetpointMode::Hold, [0.0; 5], [0.0; 5], [0.0; 5]);
            self.cycle(&[m]);
        }
    }

    /// Consecutive commands: no joint moved farther than its velocity limit allows in a sample.
    fn assert_no_jump_in_q(&self, from: usize) {
        let dt = self.dt();
        let balls = motiongen_kinematics::pointing::PointingModel::<36>::ball_joints(
            self.cfg.hexapod().expect("hexapod"),
        );
        let (wl, al) = motiongen_kinematics::pointing::PointingModel::<36>::ball_limits(
            self.cfg.hexapod().expect("hexapod"),
        );
        let tri = |v: &[f64; 36], b: usize| [v[b], v[b + 1], v[b + 2]];
        for w in self.log[from..].windows(2) {
            // A ball joint (the spherical joints): its rotation turns by at most what its |ω|
            // and |α| limits allow in a sample (its angles may re-label by π: no motion).
            for &b in balls {
                let turn = motiongen_kinematics::ball::turn(
                    &motiongen_kinematics::ball::rotation(tri(&w[0].q, b)),
                    &motiongen_kinematics::ball::rotation(tri(&w[1].q, b)),
                );
                let bound = (wl * dt + 0.5 * al * dt * dt) * (1.0 + 1e-6);
                assert!(
                    turn.norm() <= bound,
                    "ball joint {b} turns {} (bound {bound})",
                    turn.norm()
                );
            }
            for i in 0..36 {
                if balls.iter().any(|&b| (b..b + 3).contains(&i)) {
                    continue;
                }
                let d = if i % 6 == 2 {
                    w[1].q[i] - w[0].q[i]
                } else {
                    let t = std::f64::consts::TAU;
                    let a = w[1].q[i] - w[0].q[i];
                    a - t * (a / t).round()
                };
                let bound =
                    (self.lim.qd_max[i] * dt + 0.5 * self.lim.qdd_max[i] * dt * dt) * (1.0 + 1e-6);
                assert!(
                    d.abs() <= bound,
                    "joint {i} jumps {d} (bound {bound}) from command {} to {} (status {} -> {})",
                    w[0].sequence,
                    w[1].sequence,
                    w[0].status,
                    w[1].status
                );
            }
        }
    }
}

fn max_abs(a: &[f64]) -> f64 {
    a.iter().fold(0.0, |m, v| m.max(v.abs()))
}

#[test]
fn nan_or_inf_in_a_setpoint_is_rejected_counted_and_the_motion_stops() {
    let mut r = Rig::new(World::Milling);
    r.hold(20);
    let codes_seen = r.track_cosine([0.02, 0.0, 0.0, 0.0, 0.0], 5.0, 200);
    assert!(codes_seen.iter().all(|c| *c == codes::OK), "{codes_seen:?}");
    // Through the loop: refused and counted there, the stream is extrapolated meanwhile.
    let mut bad = r.sp(SetpointMode::Track, [f64::NAN; 5], [0.0; 5], [0.0; 5]);
    let c = r.cycle(&[bad]);
    assert_eq!(r.counters().rejected_non_finite, 1);
    assert_eq!(c.status, codes::OK, "extrapolated");
    bad.sequence += 1;
    bad.y = r.log.last().unwrap().x[..5].try_into().unwrap();
    bad.ydd[3] = f64::INFINITY;
    r.cycle(&[bad]);
    assert_eq!(r.counters().rejected_non_finite, 2);
    // Past the loop (defence in depth): rejected by the motion layer, counted, controlled stop.
    let from = r.log.len() - 1;
    for (field, v) in [
        (0usize, f64::NAN),
        (7, f64::INFINITY),
        (12, f64::NEG_INFINITY),
    ] {
        let mut sp = r.sp(SetpointMode::Track, [0.0; 5], [0.0; 5], [0.0; 5]);
        sp.y = r.log.last().unwrap().x[..5].try_into().unwrap();
        match field / 5 {
            0 => sp.y[field % 5] = v,
            1 => sp.yd[field % 5] = v,
            _ => sp.ydd[field % 5] = v,
        }
        let c = r.direct(&sp);
        assert_eq!(c.status, codes::REJECT_NON_FINITE);
    }
    assert_eq!(r.ctl.rejections()[codes::REJECT_NON_FINITE as usize], 3);
    // A NaN target goal too.
    let sp = r.sp(SetpointMode::Target, [f64::NAN; 5], [0.0; 5], [0.0; 5]);
    assert_eq!(r.direct(&sp).status, codes::REJECT_NON_FINITE);
    // The stop that follows decelerates to rest.
    let mut rest = false;
    for _ in 0..2000 {
        let (c, at_rest) = r.controlled_stop();
        assert!(c.x.iter().all(|v| v.is_finite()));
        if at_rest {
            rest = true;
            break;
        }
    }
    assert!(rest, "controlled stop reached rest");
    r.assert_no_jump_in_q(from);
}

#[test]
fn target_outside_the_workspace_is_refused_with_the_reason() {
    let mut r = Rig::new(World::Milling);
    r.hold(20);
    let before = *r.log.last().unwrap();
    let y0 = r.y0();
    for goal in [
        [y0[0], y0[1], y0[2] + 0.6, y0[3], y0[4]], // every leg far beyond its stroke
        [1.5, y0[1], y0[2], y0[3], y0[4]],
        [y0[0], y0[1], 1e300, y0[3], y0[4]], // huge
    ] {
        let n0 = r.ctl.rejections()[codes::REJECT_WORKSPACE as usize];
        for _ in 0..50 {
            let m = r.sp(SetpointMode::Target, goal, [0.0; 5], [0.0; 5]);
            let c = r.cycle(&[m]);
            assert_eq!(c.status, codes::REJECT_WORKSPACE, "goal {goal:?}");
        }
        // Counted once while the same goal is re-sent; the robot did not move its task.
        assert_eq!(r.ctl.rejections()[codes::REJECT_WORKSPACE as usize], n0 + 1);
        assert_eq!(r.log.last().unwrap().x[..5], before.x[..5]);
    }
    // A reachable goal afterwards is approached normally.
    let goal = [y0[0] + 0.02, y0[1], y0[2], y0[3], y0[4]];
    r.approach(goal);
    r.assert_no_jump_in_q(0);
}

fn wall_stream(r: &mut Rig, continue_after_refusal: bool) -> (usize, u32, f64) {
    r.hold(20);
    let lim = r.cfg.hexapod().expect("hexapod").limits;
    let y0 = r.log.last().unwrap().x;
    // Straight up (+z) at 80 mm/s after a ramp at the task acceleration limit, for 5 s: the
    // longest leg reaches the 1.2 m stroke limit after ~ 0.3 m.
    let (v, a) = (0.08, r.cfg.motion.task_a_max[2]);
    let tr = v / a;
    let mut refused_at = None;
    for k in 0..5000 {
        let t = k as f64 * r.dt();
        let (s, sd, sdd) = if t < tr {
            (0.5 * a * t * t, a * t, a)
        } else {
            (0.5 * a * tr * tr + v * (t - tr), v, 0.0)
        };
        let m = r.sp(
            SetpointMode::Track,
            [y0[0], y0[1], y0[2] + s, y0[3], y0[4]],
            [0.0, 0.0, sd, 0.0, 0.0],
            [0.0, 0.0, sdd, 0.0, 0.0],
        );
        let msgs = if refused_at.is_some() && !continue_after_refusal {
            vec![]
        } else {
            vec![m]
        };
        let c = r.cycle(&msgs);
        let longest = (0..6).map(|i| c.theta[i]).fold(0.0, f64::max);
        assert!(longest <= lim.stroke_max_m, "stroke {longest}");
        if refused_at.is_none() && c.status != codes::OK {
            refused_at = Some((k, c.status, longest));
        }
    }
    refused_at.expect("the stream was refused")
}

#[test]
fn tracked_stream_into_a_stroke_limit_stops_before_it() {
    // The client goes silent after the refusal: stale, controlled stop, stopped.
    let mut r = Rig::new(World::Milling);
    let (k, code, longest) = wall_stream(&mut r, false);
    println!(
        "refused after {k} samples with status {code}, longest leg {longest:.4} m; {:?}",
        r.ctl.events()
    );
    assert_eq!(code, codes::REJECT_STOPPING_POINT);
    let last = r.log.last().unwrap();
    assert!(
        last.qd.iter().chain(&last.qdd).all(|v| *v == 0.0),
        "at rest"
    );
    assert_eq!(r.ctl.events().invariant_breaches, 0);
    r.assert_no_jump_in_q(0);
    // The client keeps streaming into the wall: every further sample is refused (it does not
    // continue the stopped pose: status 7) and the robot stays stopped, nullspace motion included (a refusal does not
    // restart the nullspace motion beside the limit it stopped for) — inside every limit.
    let mut r = Rig::new(World::Milling);
    let (k, code, _) = wall_stream(&mut r, true);
    println!(
        "continuing stream: refused after {k} samples with status {code}; {:?}, rejections {:?}",
        r.ctl.events(),
        r.ctl.rejections()
    );
    assert_eq!(code, codes::REJECT_STOPPING_POINT);
    assert!(r.ctl.rejections()[codes::REJECT_STREAM_START as usize] > 1000);
}

#[test]
fn jumps_are_rejected_and_never_become_a_jump_in_q() {
    let mut r = Rig::new(World::Milling);
    r.hold(20);
    let (v, a, tol) = (
        r.cfg.motion.task_v_max,
        r.cfg.motion.task_a_max,
        r.cfg.motion.jump_tolerance,
    );
    let dt = r.dt();
    let y = r.log.last().unwrap().x;
    let y5: [f64; 5] = y[..5].try_into().unwrap();
    type Case<'a> = (&'a str, [f64; 5], [f64; 5], [f64; 5], u32);
    // From a hold each sample is a stream start: one that does not continue the task is
    // refused as such (7); one beyond the task limits is a jump (10).
    let (start, jump) = (codes::REJECT_STREAM_START, codes::REJECT_JUMP);
    let cases: [Case; 5] = [
        (
            "position beyond the jump tolerance",
            [y5[0] + 1.5 * tol[0], y5[1], y5[2], y5[3], y5[4]],
            [0.0; 5],
            [0.0; 5],
            start,
        ),
        (
            "angle beyond the jump tolerance",
            [y5[0], y5[1], y5[2], y5[3] + 1.5 * tol[3], y5[4]],
            [0.0; 5],
            [0.0; 5],
            start,
        ),
        (
            "velocity step beyond 2 a_max dt",
            y5,
            [0.0, 2.5 * a[1] * dt, 0.0, 0.0, 0.0],
            [0.0; 5],
            start,
        ),
        (
            "velocity over v_max",
            y5,
            [0.0, 0.0, 1.01 * v[2], 0.0, 0.0],
            [0.0; 5],
            jump,
        ),
        (
            "acceleration over a_max",
            y5,
            [0.0; 5],
            [0.0, 0.0, 0.0, 1.01 * a[3], 0.0],
            jump,
        ),
    ];
    for (what, yy, yd, ydd, code) in cases {
        let n0 = r.ctl.rejections()[code as usize];
        let m = r.sp(SetpointMode::Track, yy, yd, ydd);
        let c = r.cycle(&[m]);
        assert_eq!(c.status, code, "{what}");
        assert_eq!(r.ctl.rejections()[code as usize], n0 + 1, "{what}");
        r.hold(30);
    }
    // A jump in the middle of a moving stream: rejected, controlled stop, no jump in q.
    let from = r.log.len();
    r.track_cosine([0.0, 0.03, 0.0, 0.0, 0.0], 4.0, 300);
    let last = *r.log.last().unwrap();
    let mut m = r.sp(
        SetpointMode::Track,
        last.x[..5].try_into().unwrap(),
        [0.0; 5],
        [0.0; 5],
    );
    m.y[0] += 5e-3;
    assert_eq!(r.cycle(&[m]).status, codes::REJECT_JUMP);
    for _ in 0..200 {
        let c = r.cycle(&[]);
        assert!(c.status == codes::STOPPING || c.status == codes::HOLDING || c.status == codes::OK);
    }
    r.assert_no_jump_in_q(from);
}

#[test]
fn phi_y_within_the_gimbal_margin_is_rejected() {
    let mut r = Rig::new(World::Milling);
    r.hold(20);
    let m_deg = r.cfg.motion.gimbal_margin_rad / DEG;
    let y0 = r.y0();
    for phi_y_deg in [90.0 - m_deg + 0.01, -(90.0 - m_deg + 0.5), 90.0] {
        let goal = [y0[0], y0[1], y0[2], y0[3], phi_y_deg * DEG];
        let m = r.sp(SetpointMode::Target, goal, [0.0; 5], [0.0; 5]);
        assert_eq!(
            r.cycle(&[m]).status,
            codes::REJECT_GIMBAL_LOCK,
            "{phi_y_deg}"
        );
        let m = r.sp(SetpointMode::Track, goal, [0.0; 5], [0.0; 5]);
        assert_eq!(
            r.cycle(&[m]).status,
            codes::REJECT_GIMBAL_LOCK,
            "{phi_y_deg}"
        );
        r.hold(20);
    }
    assert!(r.ctl.rejections()[codes::REJECT_GIMBAL_LOCK as usize] >= 6);
}

#[test]
fn stale_stream_controlled_stop_within_the_acceleration_limits_then_hold() {
    let mut r = Rig::new(World::Milling);
    r.hold(20);
    r.track_cosine([0.03, -0.02, 0.0, 0.0, 0.0], 4.0, 350);
    let moving = *r.log.last().unwrap();
    assert!(max_abs(&moving.qd) > 0.01, "moving when the stream stops");
    let from = r.log.len() - 1;
    let timeout = r.cfg.daemon.loop_.setpoint_timeout_ns / r.cfg.daemon.loop_.period_ns;
    let mut stale_at = None;
    let mut rest_at = None;
    for k in 0..3000 {
        let c = r.cycle(&[]);
        if stale_at.is_none() && c.daemon_state == DaemonState::Stale as u32 {
            stale_at = Some(k);
        }
        if rest_at.is_none() && stale_at.is_some() && c.qd.iter().chain(&c.qdd).all(|v| *v == 0.0) {
            rest_at = Some(k);
        }
    }
    let stale_at = stale_at.expect("went stale");
    let rest_at = rest_at.expect("reached rest");
    println!(
        "stale after {stale_at} silent cycles (timeout {timeout}), at rest {} cycles later",
        rest_at - stale_at
    );
    assert_eq!(stale_at as u64, timeout);
    // The task decelerated within task_a_max: second differences of x ≤ a_max·dt².
    let dt = r.dt();
    let a = r.cfg.motion.task_a_max;
    for w in r.log[from..].windows(3) {
        for i in 0..5 {
            let d2 = w[2].x[i] - 2.0 * w[1].x[i] + w[0].x[i];
            assert!(
                d2.abs() <= a[i] * dt * dt * (1.0 + 1e-6) + 1e-15,
                "axis {i}: {d2}"
            );
        }
    }
    // Then it holds: q constant, rates zero.
    let rest = r.log[from + rest_at + 1];
    for c in &r.log[from + rest_at + 1..] {
        assert_eq!(c.q, rest.q);
        assert!(c.qd.iter().all(|v| *v == 0.0));
    }
    assert_eq!(r.counters().stale_events, 1);
    r.assert_no_jump_in_q(from);
}

#[test]
fn repeated_or_backward_sequences_unknown_modes_and_wrong_abi_are_ignored_and_counted() {
    let mut r = Rig::new(World::Milling);
    r.hold(20);
    r.track_cosine([0.02, 0.0, 0.0, 0.0, 0.0], 5.0, 100);
    r.hold(200);
    let last = *r.log.last().unwrap();
    let y: [f64; 5] = last.x[..5].try_into().unwrap();
    let good = r.sp(SetpointMode::Track, y, [0.0; 5], [0.0; 5]);
    r.cycle(&[good]);
    let mut repeated = good;
    repeated.y[0] += 0.1; // would be a jump if it got through
    let mut back = repeated;
    back.sequence -= 50;
    let mut mode = repeated;
    mode.sequence += 1;
    mode.mode = 9;
    let mut abi = repeated;
    abi.sequence += 2;
    abi.abi_version = ABI_VERSION + 1;
    let before = r.counters();
    for m in [repeated, back, mode, abi] {
        let c = r.cycle(&[m]);
        assert_eq!(c.status, codes::OK, "ignored: the stream is extrapolated");
    }
    assert_eq!(r.counters().rejected_sequence, before.rejected_sequence + 2);
    assert_eq!(r.counters().rejected_mode, before.rejected_mode + 1);
    assert_eq!(r.counters().rejected_abi, before.rejected_abi + 1);
    assert_eq!(r.ctl.rejections()[codes::REJECT_JUMP as usize], 0);
    // An unknown mode that reaches the controller anyway is a stop.
    let mut m = r.sp(SetpointMode::Track, y, [0.0; 5], [0.0; 5]);
    m.mode = 77;
    assert_eq!(r.direct(&m).status, codes::STOPPING);
}

#[test]
fn start_in_a_type_ii_singularity_outputs_finite_limited_and_degraded() {
    for world in [World::Singular, World::SingularFixedPhiZ] {
        let mut r = Rig::new(world);
        let y = r.y0();
        let mut h = Vec::new();
        for _ in 0..3000 {
            let m = r.sp(SetpointMode::Track, y, [0.0; 5], [0.0; 5]);
            let c = r.cycle(&[m]);
            h.push((c.h, c.status));
        }
        println!(
            "{}: cond at start {:.3e}, after 3 s {:.3e}; statuses {:?}",
            world.name(),
            h[0].0,
            h.last().unwrap().0,
            {
                let mut s: Vec<u32> = h.iter().map(|x| x.1).collect();
                s.dedup();
                s
            }
        );
        assert!(h[0].0 > 1e4, "starts singular");
        assert_eq!(h[0].1, codes::DEGRADED_SINGULAR);
        assert!(h
            .iter()
            .all(|x| x.1 == codes::OK || x.1 == codes::DEGRADED_SINGULAR));
        match world {
            World::Singular => assert!(h.last().unwrap().0 < 1e3, "leaves the singularity"),
            _ => assert!(
                h.iter().all(|x| x.1 == codes::DEGRADED_SINGULAR),
                "stays singular"
            ),
        }
    }
}

#[test]
fn trajectory_through_a_type_ii_singularity_stays_finite_and_limited() {
    // φz fixed at the singular value; the task moves back and forth through the singular pose.
    let mut r = Rig::new(World::SingularFixedPhiZ);
    let y = r.y0();
    let m = r.sp(SetpointMode::Track, y, [0.0; 5], [0.0; 5]);
    r.cycle(&[m]);
    let from = r.log.len();
    let amp = [0.0, 0.0, 0.0, 0.0, 4.0 * DEG];
    // 1 − cos: the path leaves the singular start pose and comes back through it.
    let codes_seen = r.track_cosine(amp, 3.0, 4000);
    let mut s = codes_seen.clone();
    s.sort();
    s.dedup();
    let hmax = r.log[from..].iter().map(|c| c.h).fold(0.0, f64::max);
    println!(
        "statuses {s:?}, max cond {hmax:.3e}, motion events {:?}",
        r.ctl.events()
    );
    assert!(hmax > 1e4, "went through the singular region");
    assert!(codes_seen.contains(&codes::DEGRADED_SINGULAR));
}

#[test]
fn injected_constraint_drift_is_corrected_within_one_cycle() {
    let mut r = Rig::new(World::Milling);
    r.hold(20);
    r.track_cosine([0.02, 0.0, 0.0, 0.0, 0.0], 5.0, 150);
    for f in [
        InjectedFault::PhiZOffset(0.3),
        InjectedFault::PhiZOffset(f64::NAN),
        InjectedFault::PhiZRate(40.0),
        InjectedFault::TaskState(f64::NAN),
        InjectedFault::TaskState(0.5),
    ] {
        let before = *r.log.last().unwrap();
        let n0 = r.ctl.events().drift_corrections;
        r.ctl.inject_fault(f);
        let c = r.cycle(&[]); // extrapolating the stream
        assert_eq!(c.status, codes::DRIFT_CORRECTED, "{f:?}");
        assert_eq!(r.ctl.events().drift_corrections, n0 + 1);
        // φz continues from the last command (one sample of its motion), q without a jump.
        assert!(
            (c.x[5] - before.x[5]).abs() < 1e-3,
            "{f:?}: {} -> {}",
            before.x[5],
            c.x[5]
        );
        let c = r.cycle(&[]);
        assert_eq!(c.status, codes::OK, "{f:?}: back to normal");
    }
    r.assert_no_jump_in_q(0);
}

#[test]
fn shutdown_brings_the_motion_to_rest_then_holds() {
    let mut r = Rig::new(World::Milling);
    r.hold(20);
    let y0 = r.y0();
    // Moving along a target approach when the shutdown (SIGTERM) arrives.
    for _ in 0..300 {
        let m = r.sp(
            SetpointMode::Target,
            [y0[0] + 0.1, y0[1] - 0.05, y0[2], y0[3], y0[4]],
            [0.0; 5],
            [0.0; 5],
        );
        r.cycle(&[m]);
    }
    assert!(max_abs(&r.log.last().unwrap().qd) > 0.01);
    let from = r.log.len() - 1;
    let mut n = 0;
    loop {
        let (c, at_rest) = r.controlled_stop();
        n += 1;
        assert_eq!(c.daemon_state, DaemonState::ShuttingDown as u32);
        if at_rest {
            assert!(c.qd.iter().chain(&c.qdd).all(|v| *v == 0.0));
            break;
        }
        assert!(n < r.cfg.daemon.loop_.max_stop_cycles as usize);
    }
    println!("at rest after {n} stop cycles");
    r.assert_no_jump_in_q(from);
    for _ in 0..50 {
        let (c, at_rest) = r.controlled_stop();
        assert!(at_rest && c.qd.iter().all(|v| *v == 0.0));
    }
}

/// Stream jitter (issue 4): the loop hands over only the newest setpoint of a period, so a
/// client two samples ahead in one period, or one late, used to make the commanded task step
/// by two samples or step back (session 1, bug 2). With the stream clock (src/motion.rs) every
/// command is the stream re-timed to the cycle's sample: each command's pose is exactly the
/// constant-acceleration extrapolation of the setpoint it answers by an integer number of
/// samples, no joint moves farther than its velocity limit allows, and the offset is dropped
/// at the next rest.
#[test]
fn stream_jitter_never_steps_the_task_by_two_samples_or_back() {
    let mut r = Rig::new(World::Milling);
    r.hold(20);
    let y0 = r.log.last().unwrap().x;
    let dt = r.dt();
    // A rest-to-rest cycloid over 1.5 s, then rest: y = y0 + A(τ − sin(2πτ)/2π), τ = t/T.
    let (amp, period_s) = ([0.0, 0.03, 0.0, 0.0, 0.05], 1.5);
    let w = 2.0 * std::f64::consts::PI / period_s;
    let moving = (period_s / dt).round() as usize;
    let sample = |k: usize| {
        let t = if k >= moving { period_s } else { k as f64 * dt };
        let f = |i: usize| y0[i] + amp[i] * (t / period_s - (w * t).sin() / (w * period_s));
        let y = [f(0), f(1), f(2), f(3), f(4)];
        let (c, sn) = if k >= moving {
            (1.0, 0.0)
        } else {
            ((w * t).cos(), (w * t).sin())
        };
        let yd = amp.map(|a| a / period_s * (1.0 - c));
        let ydd = amp.map(|a| a / period_s * w * sn);
        (y, yd, ydd)
    };
    // Delivery pattern per period, repeating (13 samples in 13 periods): in time ×5, nothing
    // (late) then two at once, two at once (early) then nothing, in time, a burst of 3, then
    // nothing twice.
    let n = moving + 200;
    let first = r.seq + 1;
    let msgs: Vec<TaskSetpoint> = (0..n)
        .map(|k| {
            let (y, yd, ydd) = sample(k);
            r.sp(SetpointMode::Track, y, yd, ydd)
        })
        .collect();
    let pattern: [usize; 13] = [1, 1, 1, 1, 1, 0, 2, 2, 0, 1, 3, 0, 0];
    let from = r.log.len();
    let (mut next, mut p, mut offsets) = (0usize, 0usize, std::collections::BTreeMap::new());
    let mut max_err = 0.0_f64;
    while next < n {
        let take = pattern[p % pattern.len()].min(n - next);
        p += 1;
        let c = r.cycle(&msgs[next..next + take]);
        next += take;
        assert_eq!(c.status, codes::OK, "command {}", c.sequence);
        // The answered setpoint, re-timed by the best integer offset.
        let m = &msgs[(c.setpoint_sequence - first) as usize];
        let (e, d) = common::best_retime(&c.x[..5], &m.y, &m.yd, &m.ydd, dt, 10);
        max_err = max_err.max(e);
        *offsets.entry(d).or_insert(0usize) += 1;
    }
    println!("stream jitter: offsets (samples: commands) {offsets:?}, max error {max_err:.1e}");
    assert!(max_err < 1e-12, "{max_err}");
    assert!(
        offsets.keys().any(|&d| d != 0),
        "the pattern must shift the stream"
    );
    // Smooth: consecutive commands integrate (q̇, q̈) — no two-sample step, no step back.
    r.assert_no_jump_in_q(from);
    for w in r.log[from..].windows(2) {
        for i in 0..36 {
            let d = w[1].q[i] - w[0].q[i] - 0.5 * (w[0].qd[i] + w[1].qd[i]) * dt;
            assert!(
                d.abs() < 1e-6,
                "joint {i}: {d} at command {}",
                w[1].sequence
            );
        }
    }
    // At rest again the offset is dropped: the last command answers the last setpoint as sent.
    let last = *r.log.last().unwrap();
    assert_eq!(last.setpoint_sequence, msgs[n - 1].sequence);
    assert!((0..5).all(|i| (last.x[i] - msgs[n - 1].y[i]).abs() < 1e-15));
}

/// `[motion] on_jump = "blend"`: a jump in a tracked stream is not rejected but approached with
/// the jerk-limited generator (status 32 while it runs); a stream that keeps moving is followed
/// stop-and-go, and tracking resumes where it rests. Never a jump in q, and no REJECT_JUMP.
#[test]
fn with_on_jump_blend_jumps_are_approached_by_the_generator_never_a_jump_in_q() {
    let mut r = Rig::with(World::Milling, |c| c.motion.on_jump = JumpPolicy::Blend);
    r.hold(20);
    let from = r.log.len();
    let y0 = r.log.last().unwrap().x;
    let dt = r.dt();
    let jumps0 = r.ctl.rejections()[codes::REJECT_JUMP as usize];
    // 1. At rest, the stream re-based 5 mm away and holding there.
    let goal = [y0[0] + 5e-3, y0[1], y0[2], y0[3], y0[4]];
    let mut seen = std::collections::BTreeSet::new();
    let mut arrived = None;
    for k in 0..5000 {
        let m = r.sp(SetpointMode::Track, goal, [0.0; 5], [0.0; 5]);
        let c = r.cycle(&[m]);
        seen.insert(c.status);
        if c.status == codes::OK && (0..5).all(|i| c.x[i] == goal[i]) {
            arrived = Some(k);
            break;
        }
    }
    println!("blend at rest: statuses {seen:?}, tracking again after {arrived:?} cycles");
    assert!(seen.contains(&codes::BLENDING), "{seen:?}");
    assert!(
        arrived.is_some(),
        "tracking did not resume at the jumped pose"
    );
    // 2. A moving stream (rest-to-rest cycloid, 1.5 s) that jumps by 5 mm at 0.5 s and goes on,
    // then rests: followed stop-and-go, tracked again at its final pose.
    let y1 = r.log.last().unwrap().x;
    let (amp, period_s) = ([0.0, 0.03, 0.0, 0.0, 0.05], 1.5);
    let w = 2.0 * std::f64::consts::PI / period_s;
    let moving = (period_s / dt).round() as usize;
    let mut seen = std::collections::BTreeSet::new();
    let mut last = JointCommand::EMPTY;
    for k in 0..moving + 6000 {
        let t = if k >= moving { period_s } else { k as f64 * dt };
        let (c, sn) = if k >= moving {
            (1.0, 0.0)
        } else {
            ((w * t).cos(), (w * t).sin())
        };
        let off = if k >= 500 { 5e-3 } else { 0.0 };
        let f = |i: usize| y1[i] + amp[i] * (t / period_s - (w * t).sin() / (w * period_s));
        let y = [f(0) + off, f(1), f(2), f(3), f(4)];
        let yd = amp.map(|a| a / period_s * (1.0 - c));
        let ydd = amp.map(|a| a / period_s * w * sn);
        let m = r.sp(SetpointMode::Track, y, yd, ydd);
        last = r.cycle(&[m]);
        seen.insert(last.status);
    }
    let end = [y1[0] + 5e-3, y1[1] + amp[1], y1[2], y1[3], y1[4] + amp[4]];
    println!(
        "blend in motion: statuses {seen:?}; {} jumps blended; last status {} at {:?}",
        r.ctl.events().jumps_blended,
        last.status,
        &last.x[..5]
    );
    assert!(seen.contains(&codes::BLENDING), "{seen:?}");
    assert_eq!(last.status, codes::OK, "tracking resumed at rest");
    assert!(
        (0..5).all(|i| (last.x[i] - end[i]).abs() < 1e-12),
        "{:?}",
        &last.x[..5]
    );
    assert_eq!(
        r.ctl.rejections()[codes::REJECT_JUMP as usize],
        jumps0,
        "blended, not rejected"
    );
    assert!(!seen.contains(&codes::REJECT_JUMP));
    r.assert_no_jump_in_q(from);
}

/// Approach the milling path's start with `rate` target setpoints per period (consecutive
/// sequences from the rig's counter), until 5 commands in a row sit exactly at the goal.
fn approach_path_start(r: &mut Rig, goal: [f64; 5], rate: u64) {
    let mut at = 0;
    for _ in 0..20_000 {
        let msgs: Vec<TaskSetpoint> = (0..rate)
            .map(|_| r.sp(SetpointMode::Target, goal, [0.0; 5], [0.0; 5]))
            .collect();
        let c = r.cycle(&msgs);
        at = if (0..5).all(|i| c.x[i] == goal[i]) {
            at + 1
        } else {
            0
        };
        if at > 5 {
            return;
        }
    }
    panic!("did not arrive at the path start");
}

/// Issue 13: a client publishing at 10× the loop rate (10 kHz) that numbers its samples by time,
/// as docs/ABI.md says (`sequence` = the 1 ms sample its state belongs to: ten messages per
/// sequence, the first at the sample's own time, the rest 0.1-0.9 ms later, the client's phase
/// 0.3 ms off the loop's). The daemon takes the first of each sequence and ignores the other
/// nine (`rejected_sequence`): the whole milling path streams, every command passes the
/// invariant sample to sample, and the commands are **bit-identical** to those of a 1 kHz
/// client sending one sample per period.
#[test]
fn a_10_khz_client_numbering_by_time_streams_the_milling_path_exactly_as_a_1_khz_client() {
    let (_, traj, dt) = common::milling();
    const RATE: u64 = 10;
    const PHASE: u64 = 3; // the client's 0.1 ms ticks the loop's period starts late by
    let sub = dt / RATE as f64;
    let goal: [f64; 5] = traj.sample(0.0).0.y.into();
    let n = (traj.duration_s() / dt).round() as u64; // samples 0..=n
    let mut runs = Vec::new();
    for rate in [1, RATE] {
        let mut r = Rig::new(World::Milling);
        r.hold(20);
        approach_path_start(&mut r, goal, rate);
        let base = r.seq + 1; // the sequence of path sample 0
        let from = r.log.len();
        // Loop period p receives the client's ticks 10p - PHASE ..= 10p + 9 - PHASE (at 1 kHz:
        // sample p only). Tick j of sample k is the state at k·dt + j·sub, sequence base + k.
        for p in 0..=n + 1 {
            let msgs: Vec<TaskSetpoint> = if rate == 1 {
                (p <= n).then_some(p).into_iter().collect::<Vec<_>>()
            } else {
                (0..RATE)
                    .filter_map(|i| (RATE * p + i).checked_sub(PHASE))
                    .filter(|tick| tick / RATE <= n)
                    .collect()
            }
            .into_iter()
            .map(|tick| {
                let (k, j) = if rate == 1 {
                    (tick, 0)
                } else {
                    (tick / RATE, tick % RATE)
                };
                let t = k as f64 * dt + j as f64 * sub;
                let (sp, _) = traj.sample(t);
                TaskSetpoint::new(
                    base + k,
                    0,
                    SetpointMode::Track,
                    sp.y.into(),
                    sp.yd.into(),
                    sp.ydd.into(),
                )
            })
            .collect();
            r.cycle(&msgs);
        }
        // The last sample again (one per period, at rest) until the nullspace motion settles.
        let (end, _) = traj.sample(traj.duration_s());
        for k in n + 2..n + 200 {
            let m = TaskSetpoint::new(
                base + k,
                0,
                SetpointMode::Track,
                end.y.into(),
                [0.0; 5],
                [0.0; 5],
            );
            r.cycle(&[m]);
        }
        let s = r.counters();
        let last = *r.log.last().unwrap();
        let statuses: std::collections::BTreeMap<u32, u64> =
            r.log[from..].iter().fold(Default::default(), |mut m, c| {
                *m.entry(c.status).or_insert(0) += 1;
                m
            });
        println!(
            "{rate} kHz client numbering by time: {} commands, statuses {statuses:?}; accepted {}, rejected_sequence {}, superseded {}; invariant violations {}; final x {:?}",
            r.log.len() - from,
            s.setpoints_accepted,
            s.rejected_sequence,
            s.setpoints_superseded,
            r.inv.violations(),
            &last.x
        );
        assert_eq!(r.inv.violations(), 0, "{:?}", r.inv.s.first_violation);
        assert!(
            (0..5).all(|i| (last.x[i] - end.y[i]).abs() < 1e-12),
            "ends at the path's end: {:?} vs {:?}",
            &last.x[..5],
            end.y
        );
        assert!(
            statuses
                .keys()
                .all(|c| [codes::OK, codes::DEGRADED_SINGULAR].contains(c)),
            "{statuses:?}"
        );
        if rate == RATE {
            // Nine of every ten ignored (the first sequence's earlier ticks are too).
            assert!(
                s.rejected_sequence >= (RATE - 1) * n,
                "rejected_sequence {} for {n} samples",
                s.rejected_sequence
            );
        }
        runs.push(r.log[from..].to_vec());
    }
    let (a, b) = (&runs[0], &runs[1]);
    assert_eq!(a.len(), b.len());
    for (k, (x, y)) in a.iter().zip(b).enumerate() {
        assert!(
            x.q == y.q && x.qd == y.qd && x.qdd == y.qdd && x.x == y.x && x.status == y.status,
            "command {k} differs between the 1 kHz and the 10 kHz client"
        );
    }
}

/// Issue 13: a client publishing at 10 kHz that numbers every 0.1 ms sample with `sequence` + 1
/// (out of the ABI: it runs ahead of its own path ten times) gets a clear refusal — its samples
/// do not continue the commanded task (status 10, `REJECT_JUMP`, counted) — and never an unsafe
/// command: every command passes the invariant sample to sample, the task stops inside the
/// limits and comes to rest. (Superseded: nine of every ten samples arrive in the same period.)
#[test]
fn a_10_khz_client_numbering_every_0_1_ms_is_refused_and_only_safe_commands_go_out() {
    let mut r = Rig::new(World::Milling);
    let (_, traj, dt) = common::milling();
    const RATE: u64 = 10;
    let sub = dt / RATE as f64;
    r.hold(20);
    let goal: [f64; 5] = traj.sample(0.0).0.y.into();
    approach_path_start(&mut r, goal, RATE);
    let from = r.log.len();
    let n = (traj.duration_s() / sub).round() as u64 + 1;
    let mut statuses = std::collections::BTreeMap::new();
    let mut k = 0;
    while k < n {
        let msgs: Vec<TaskSetpoint> = (k..(k + RATE).min(n))
            .map(|j| {
                let (sp, _) = traj.sample(j as f64 * sub);
                r.sp(
                    SetpointMode::Track,
                    sp.y.into(),
                    sp.yd.into(),
                    sp.ydd.into(),
                )
            })
            .collect();
        k += RATE;
        let c = r.cycle(&msgs);
        *statuses.entry(c.status).or_insert(0u64) += 1;
    }
    // The client falls silent: the daemon ends at rest whatever it did before.
    for _ in 0..2_000 {
        r.cycle(&[]);
    }
    let last = *r.log.last().unwrap();
    let s = r.counters();
    let i = &r.inv.s;
    println!(
        "10 kHz client numbering every 0.1 ms: {} commands, statuses {statuses:?}; superseded {}, accepted {}, jump rejections {}; invariant: {} violations (outside limits {}, position steps {}, velocity jumps {}, velocity steps {}), max |dqd|/(qdd_max dt) {:.3}; motion events {:?}",
        r.log.len() - from,
        s.setpoints_superseded,
        s.setpoints_accepted,
        r.ctl.rejections()[codes::REJECT_JUMP as usize],
        r.inv.violations(),
        i.outside_limits,
        i.position_steps,
        i.velocity_jumps,
        i.velocity_steps,
        i.max_step_acceleration_ratio,
        r.ctl.events()
    );
    assert_eq!(
        r.inv.violations(),
        0,
        "first violation: {:?}",
        r.inv.s.first_violation
    );
    assert_eq!(r.ctl.events().invariant_breaches, 0);
    assert!(
        r.ctl.rejections()[codes::REJECT_JUMP as usize] > 0
            && statuses.contains_key(&codes::REJECT_JUMP),
        "the client was told: {statuses:?}"
    );
    assert!(s.setpoints_superseded >= 9 * (n / RATE) - 10, "{s:?}");
    assert!(
        last.qd.iter().all(|v| *v == 0.0) && last.qdd.iter().all(|v| *v == 0.0),
        "at rest at the end"
    );
}

/// Issue 25 item 9 (an outside client): with the jitter buffer (`[motion] stream_delay_ms` =
/// 30), an end-of-stream flag at rest was never honoured — the daemon stayed `tracking` with the
/// playback 30 samples short of the end, `stream_ends` 0, no stale event, a second client's
/// target ignored (`rejected_publisher`). Now, as with delay 0: at rest on the target (status
/// 24), 1 000 samples of that pose with the end flag on the last; the last sample is played
/// (`played_sequence`), the state goes idle within the delay, `stream_ends` 1, no stale event,
/// and a second client's target is taken.
#[test]
fn with_a_stream_delay_an_end_of_stream_at_rest_is_played_and_the_stream_ends() {
    use motiongen_daemon::rt_loop::PublisherKey;
    for delay in [0u32, 30] {
        let mut r = Rig::with(World::Milling, |c| c.motion.stream_delay_samples = delay);
        let x = r.y0();
        let y0 = [x[0] + 0.001, x[1], x[2], x[3], x[4]];
        let mut reached = false;
        for _ in 0..5_000 {
            let m = r.sp(SetpointMode::Target, y0, [0.0; 5], [0.0; 5]);
            if r.cycle(&[m]).status == codes::TARGET_REACHED {
                reached = true;
                break;
            }
        }
        assert!(reached, "delay {delay}: status 24 reached");
        let mut last_seq = 0;
        for k in 0..999 {
            let m = r.sp(SetpointMode::Track, y0, [0.0; 5], [0.0; 5]);
            let c = r.cycle(&[m]);
            assert_eq!(
                c.daemon_state,
                DaemonState::Tracking as u32,
                "delay {delay}, sample {k}"
            );
        }
        // The end sample, then silence: the buffered samples are played, then the stream ends.
        let mut m = Some(
            r.sp(SetpointMode::Track, y0, [0.0; 5], [0.0; 5])
                .end_of_stream(),
        );
        if let Some(e) = &m {
            last_seq = e.sequence;
        }
        let mut ended_at = None;
        for k in 0..200u32 {
            let c = r.cycle(m.take().as_slice());
            if c.daemon_state == DaemonState::Idle as u32 {
                assert_eq!(
                    c.played_sequence, last_seq,
                    "delay {delay}: the end sample played"
                );
                ended_at = Some(k);
                break;
            }
        }
        let s = r.counters();
        println!(
            "delay {delay}: ended {ended_at:?} cycles after the end sample; stream_ends {}, stale_events {}",
            s.stream_ends, s.stale_events
        );
        let ended_at = ended_at.unwrap_or_else(|| panic!("delay {delay}: still tracking: {s:?}"));
        assert!(
            ended_at <= delay + 1,
            "delay {delay}: ended after {ended_at} cycles"
        );
        assert_eq!((s.stream_ends, s.stale_events), (1, 0), "delay {delay}");
        // A second client's target is taken (the lock is released).
        let goal = [y0[0] + 0.002, y0[1], y0[2], y0[3], y0[4]];
        let mut taken = false;
        for k in 0..5_000u64 {
            let m = TaskSetpoint::new(k + 1, 0, SetpointMode::Target, goal, [0.0; 5], [0.0; 5]);
            r.lp.publish(PublisherKey(2), &[m]);
            let c = r.cycle(&[]);
            if c.status == codes::TARGET_REACHED && c.x[0] == goal[0] {
                taken = true;
                break;
            }
        }
        assert!(
            taken,
            "delay {delay}: the second client's target: {:?}",
            r.counters()
        );
        assert_eq!(r.counters().rejected_publisher, 0, "delay {delay}");
    }
}

/// Issue 25 item 9 (an outside client): with the jitter buffer the stale timeout came 50 ms
/// after the last arrival (16–29 samples extrapolated) instead of after the buffered samples
/// were played, as docs/ABI.md "Delay" states. On the published commands: a client streaming a
/// motion falls silent; the buffered samples are played (`played_sequence` reaches the newest
/// received), and the stale event comes `setpoint_timeout_ms` after that — as it comes that long
/// after the last arrival without a delay, where nothing is buffered.
#[test]
fn with_a_stream_delay_the_stale_timeout_starts_after_the_buffered_samples_are_played() {
    for delay in [0u32, 30] {
        let mut r = Rig::with(World::Milling, |c| c.motion.stream_delay_samples = delay);
        r.hold(20);
        r.track_cosine([0.03, -0.02, 0.0, 0.0, 0.0], 4.0, 400);
        let newest = r.seq;
        let timeout = r.cfg.daemon.loop_.setpoint_timeout_ns / r.cfg.daemon.loop_.period_ns;
        // Without a delay the newest sample was played when it arrived (silent cycle "−1").
        let streamed = r.log.last().map_or(0, |c| c.played_sequence);
        let (mut played_at, mut stale_at, mut extrapolated) =
            ((streamed >= newest).then_some(-1i64), None, 0u64);
        for k in 0..3_000i64 {
            let c = r.cycle(&[]);
            if c.daemon_state == DaemonState::Stale as u32 {
                stale_at = Some(k);
                break;
            }
            if c.played_sequence >= newest && played_at.is_none() {
                played_at = Some(k);
            }
            if c.played_sequence > newest {
                extrapolated += 1;
            }
        }
        let stale_at = stale_at.expect("went stale");
        let played_at = played_at.expect("the buffer was played");
        println!(
            "delay {delay}: buffer played at silent cycle {played_at}, stale at {stale_at} (timeout {timeout}), {extrapolated} commands extrapolated past the newest sample"
        );
        assert_eq!(
            stale_at - played_at,
            timeout as i64 + 1,
            "delay {delay}: the stale timeout counts from the end of the buffer"
        );
        assert_eq!(r.counters().stale_events, 1);
        r.assert_no_jump_in_q(0);
    }
}

/// One job action through the real loop (as the job thread hands it over): the loop's answer.
fn job_action(r: &mut Rig, action: motiongen_daemon::controller::JobAction) -> u32 {
    r.lp.shared
        .jobs_in
        .push((1, action))
        .unwrap_or_else(|_| panic!("the job queue is free"));
    r.cycle(&[]);
    let (_, answer) = r.lp.shared.jobs_out.pop().expect("answered in that period");
    drop(answer.retired);
    answer.result
}

/// Issue 25 item 9 (an outside client): at the default pose after the daemon idled, the job
/// `[x0, x0 + 10 mm in x]` (50 mm/s, 10 °/s, 10 ms) was planned with a free start φz, and the
/// motion layer turned φz at rest to it the shorter way round — through a type-II singularity
/// the reply's predicted max cond (52.1) did not show: cond 5.1·10⁵, 20 commands with status 30.
/// Planned by the daemon's job planner and run through the real loop: every command of the job
/// (approach and path) has h ≤ the predicted max cond (+1 %: the prediction samples the turn
/// every 0.1° and the path at the plan's 1 ms samples; the controller tracks the plan's φz*
/// within a few 1e-4 rad), and none has status 30.
#[test]
fn a_jobs_start_turn_is_planned_over_the_map_and_stays_inside_the_predicted_cond() {
    use motiongen::job_planner::HexapodJobPlanner;
    use motiongen_daemon::controller::JobAction;
    use motiongen_daemon::{JobContext, JobPlanner};
    use motiongen_ipc::{JobRequest, JobRequestKind, JobState};
    let mut r = Rig::new(World::Milling);
    for _ in 0..500 {
        r.cycle(&[]);
    }
    let c = *r.log.last().unwrap();
    assert!(c.qd.iter().all(|v| *v == 0.0), "idle at rest");
    let mut req = JobRequest::new(JobRequestKind::Submit, 1, 7);
    req.n_waypoints = 2;
    req.waypoints[..5].copy_from_slice(&c.x[..5]);
    req.waypoints[5..10].copy_from_slice(&c.x[..5]);
    req.waypoints[5] += 0.010;
    (req.v_max_m_s, req.v_max_rad_s) = (0.05, 10.0 * DEG);
    (req.t_acc_s, req.t_jerk_s) = (0.01, 0.01);
    let model = *r.cfg.hexapod().expect("hexapod");
    let mut planner = HexapodJobPlanner::new(
        &model,
        r.cfg.motion.task_v_max,
        r.cfg.motion.controller.dt_s,
    );
    let now = JobContext {
        x: c.x,
        theta: c.theta,
        at_rest: true,
    };
    let planned = planner.plan(&req, &now).expect("planned");
    let predicted = planned.reply.predicted_max_cond;
    assert_eq!(
        job_action(
            &mut r,
            JobAction::Load {
                job_id: 7,
                plan: planned.plan
            }
        ),
        0
    );
    let from = r.log.len();
    assert_eq!(job_action(&mut r, JobAction::Start { job_id: 7 }), 0);
    let mut state = JobState::Approaching;
    for _ in 0..30_000 {
        r.cycle(&[]);
        state = JobState::from_u32(r.counters().job_state).expect("a job state");
        if !state.is_active() {
            break;
        }
    }
    let job = &r.log[from..];
    let (max_h, at) =
        job.iter().enumerate().fold(
            (0.0f64, 0),
            |m, (k, c)| if c.h > m.0 { (c.h, k) } else { m },
        );
    let singular = job
        .iter()
        .filter(|c| c.status == codes::DEGRADED_SINGULAR)
        .count();
    let phi = (job[0].x[5], job.last().unwrap().x[5]);
    println!(
        "predicted max cond {predicted:.1}; job: {} commands, max h {max_h:.1} at command {at} (phi_z {:.1} deg), phi_z {:.1} -> {:.1} deg, {singular} with status 30, final state {state:?}",
        job.len(),
        job[at].x[5] / DEG,
        phi.0 / DEG,
        phi.1 / DEG
    );
    assert_eq!(state, JobState::Done);
    assert_eq!(singular, 0, "commands with status 30");
    assert!(
        max_h <= predicted * 1.01,
        "max h {max_h:.1} beyond the predicted {predicted:.1}"
    );
}

/// docs/ABI.md's numbers on ring overflow, gaps, re-synchronisation and job limits ("Limits of
/// a stream, in numbers", "Job limits") are the code's constants.
#[test]
fn the_abi_pages_stream_numbers_are_the_codes() {
    use motiongen_ipc::qos::SETPOINT;
    let doc = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/ABI.md"))
        .expect("docs/ABI.md");
    let said = |text: String| assert!(doc.contains(&text), "docs/ABI.md should say {text:?}");
    said(format!(
        "up to {} per publisher",
        SETPOINT.subscriber_buffer_size
    ));
    said(format!(
        "{} per period in all,\n    `rt_loop::MAX_DRAIN`",
        motiongen_daemon::rt_loop::MAX_DRAIN
    ));
    said(format!(
        "up to {} samples (`GAP_SCAN`)",
        motiongen_motion::GAP_SCAN
    ));
    said(format!(
        "keeps {} samples (`RING_SAMPLES`)",
        motiongen_motion::RING_SAMPLES
    ));
    said(format!(
        "at most {} samples (`MAX_ALIGN_SAMPLES`)",
        motiongen_motion::MAX_ALIGN_SAMPLES
    ));
    said(format!(
        "at most {} %",
        ((motiongen_motion::RATE_MAX - 1.0) * 100.0).round()
    ));
    said(format!(
        "2..={} waypoints (`MAX_JOB_WAYPOINTS`;\n{} segments",
        motiongen_ipc::MAX_JOB_WAYPOINTS,
        motiongen_ipc::MAX_JOB_SEGMENTS
    ));
}

/// Issue 25 item 9 (the intermittent status 11 after a joint-state restart), found by
/// `motiongen soak --kill-daemon`: a daemon started from the measured actuators took, as its
/// very first command, a track sample 75 µm from the robot (inside the 0.2 mm jump tolerance:
/// an old client's stream going on after the restart) in one step — the gate had no previous
/// command to check it against, so the drive saw a 7.5e-5 m step at rest and refused the
/// instance. The start state is the previous command: the first command stays within one
/// sample of it (|Δθ| ≤ ½·q̈_max·T², |θ̇| ≤ q̈_max·T) — the first command is the measured
/// state itself (≤ 1e-9 m, at rest) — and the stream is approached partially. Fails before
/// the fix (command 0 steps 4.2e-5 m on leg 0).
#[test]
fn the_first_command_after_a_start_from_measured_actuators_continues_them() {
    let mut r = Rig::new(World::Milling);
    let model = *r.cfg.hexapod().expect("hexapod");
    let mut x = r.cfg.motion.initial_x;
    x[1] += 0.005;
    x[5] += 3.0 * DEG;
    let theta = model.ik(&x).expect("ik").theta_m();
    r.ctl
        .start_from_theta(&model, &theta)
        .expect("start from the measured legs");
    let y = [x[0] + 75e-6, x[1], x[2], x[3], x[4]];
    let (dt, lim) = (r.dt(), r.lim);
    let mut prev: (nalgebra::Vector6<f64>, nalgebra::Vector6<f64>) =
        (theta, nalgebra::Vector6::zeros());
    let mut statuses = std::collections::BTreeSet::new();
    for k in 0..200 {
        let m = r.sp(SetpointMode::Track, y, [0.0; 5], [0.0; 5]);
        let c = r.cycle(&[m]);
        if k == 0 {
            // The first command is the measured state at rest, exactly (docs/ABI.md
            // "Restarts"); the sample of that period is handled in the next.
            let dev = (0..6)
                .map(|i| (c.theta[i] - theta[i]).abs())
                .fold(0.0, f64::max);
            assert!(
                dev <= 1e-9,
                "first command {dev:e} m from the measured legs"
            );
            assert!(c.thetad[..6].iter().all(|v| *v == 0.0));
            assert_eq!(c.status, codes::HOLDING);
        } else {
            statuses.insert(c.status);
        }
        for i in 0..6 {
            let a = lim.qdd_max[6 * i + 2];
            let (p, v) = (prev.0[i], prev.1[i]);
            let step = c.theta[i] - p - v * dt;
            assert!(
                step.abs() <= 0.5 * a * dt * dt * (1.0 + 1e-6) + 1e-12,
                "command {k}, leg {i}: {step:e} m beyond the previous sample (status {})",
                c.status
            );
            assert!((c.thetad[i] - v).abs() <= a * dt * (1.0 + 1e-6) + 1e-12);
        }
        prev = (
            nalgebra::Vector6::from_column_slice(&c.theta[..6]),
            nalgebra::Vector6::from_column_slice(&c.thetad[..6]),
        );
    }
    // Never a step: the sample, 75 µm away at rest, is approached partially (status 33)
    // — at zero velocity no single sample may close that gap, so the daemon holds where the
    // robot stands — and never refused by the gate (11).
    assert!(
        statuses
            .iter()
            .all(|c| [codes::OK, codes::TRACK_PARTIAL].contains(c)),
        "statuses {statuses:?}"
    );
    assert!(!statuses.contains(&codes::REJECT_UNSAFE), "{statuses:?}");
}
