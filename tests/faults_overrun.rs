//! Issue 6, deadline-overrun bursts through the real daemon loop (in-process, real iceoryx2):
//! the motion controller is wrapped in a `CycleController` that busy-waits 3.5 ms in chosen
//! cycles (the injection goes through the controller seam, so the loop needs no test hook;
//! `crates/daemon/tests/no_alloc.rs` stalls its echo controller the same way). For both
//! overrun policies: the overruns are counted, the policy is applied (skip: `skipped_periods`;
//! catch-up: `catch_up_cycles`, late periods run back-to-back), the counters add up, and the
//! commands — all inside the limits — advance by exactly one sample of motion each, so a burst
//! produces no catch-up motion: no finite-difference velocity or acceleration beyond the limits.

use motiongen::cli_daemon::build_controller;
use motiongen::cli_soak::{Invariant, World};
use motiongen_client::Client;
use motiongen_daemon::config::OverrunPolicy;
use motiongen_daemon::{CycleController, CycleInfo, Daemon, StatusCode, StopStatus};
use motiongen_ipc::messages::{DaemonState, JointCommand, SetpointMode, TaskSetpoint};
use motiongen_motion::MotionController;
use std::sync::atomic::{AtomicU64, Ordering::Relaxed};
use std::time::{Duration, Instant};

/// Cycles still to stall (shared with the loop thread; one per policy test, run one at a time).
static STALL: [AtomicU64; 2] = [AtomicU64::new(0), AtomicU64::new(0)];
const STALL_NS: u64 = 3_500_000;

struct Stalling {
    inner: MotionController,
    slot: usize,
}

impl Stalling {
    fn maybe_stall(&self) {
        let s = &STALL[self.slot];
        let n = s.load(Relaxed);
        if n > 0 {
            s.store(n - 1, Relaxed);
            let t0 = motiongen_daemon::clock::monotonic_ns();
            while motiongen_daemon::clock::monotonic_ns() - t0 < STALL_NS {
                std::hint::spin_loop();
            }
        }
    }
}

impl CycleController for Stalling {
    fn warm_up(&mut self) {
        self.inner.warm_up();
    }
    fn step(
        &mut self,
        sp: Option<&TaskSetpoint>,
        info: &CycleInfo,
        cmd: &mut JointCommand,
    ) -> StatusCode {
        let c = self.inner.step(sp, info, cmd);
        self.maybe_stall();
        c
    }
    fn controlled_stop(&mut self, info: &CycleInfo, cmd: &mut JointCommand) -> StopStatus {
        let s = self.inner.controlled_stop(info, cmd);
        self.maybe_stall();
        s
    }
}

fn run(policy: OverrunPolicy, slot: usize, tag: &str) {
    let mut cfg = World::Milling.config().unwrap();
    cfg.daemon.service_prefix =
        format!("motiongen-test/faults-overrun-{tag}-{}", std::process::id());
    cfg.daemon.loop_.overrun_policy = policy;
    cfg.daemon.telemetry.status_rate_hz = 50.0;
    let ctl = Stalling {
        inner: build_controller(&cfg).unwrap(),
        slot,
    };
    let daemon = Daemon::start(&cfg.daemon, ctl).expect("daemon starts");
    let t0 = Instant::now();
    let client = loop {
        match Client::connect(&cfg.daemon.service_prefix) {
            Ok(c) => break c,
            Err(e) if t0.elapsed() > Duration::from_secs(10) => panic!("connect: {e}"),
            Err(_) => std::thread::sleep(Duration::from_millis(10)),
        }
    };
    let x0 = cfg.motion.initial_x;
    let goal = [x0[0] + 0.12, x0[1] - 0.08, x0[2] + 0.02, x0[3], x0[4]];
    let mut cmds: Vec<JointCommand> = Vec::new();
    let mut seq = 0;
    let period = Duration::from_millis(1);
    let t_start = Instant::now();
    let mut bursts = 0;
    for k in 0..2500u32 {
        seq += 1;
        let sp = TaskSetpoint::new(
            seq,
            motiongen_daemon::clock::monotonic_ns(),
            SetpointMode::Target,
            goal,
            [0.0; 5],
            [0.0; 5],
        );
        client.send_setpoint(&sp).unwrap();
        client.drain_commands(|c| cmds.push(*c)).unwrap();
        // Bursts of 3 and 8 consecutive stalled cycles while the platform moves.
        if k == 600 || k == 1400 {
            STALL[slot].store(if k == 600 { 3 } else { 8 }, Relaxed);
            bursts += 1;
        }
        if let Some(d) = (t_start + period * (k + 1)).checked_duration_since(Instant::now()) {
            std::thread::sleep(d);
        }
    }
    let (s, _) = daemon.shutdown();
    std::thread::sleep(Duration::from_millis(20));
    client.drain_commands(|c| cmds.push(*c)).unwrap();

    // Every command inside the limits, on the manifold; consecutive ones one sample apart.
    let mut inv = Invariant::new(cfg.hexapod().expect("hexapod"), cfg.motion.controller.dt_s);
    let mut gaps = 0;
    for w in cmds.windows(2) {
        if w[1].sequence != w[0].sequence + 1 {
            gaps += 1;
        }
    }
    for c in &cmds {
        assert!(inv.check(c), "{:?}", inv.s.first_violation);
    }
    let moving = cmds
        .iter()
        .filter(|c| c.qd.iter().any(|v| v.abs() > 1e-3))
        .count();
    println!(
        "{tag}: {} commands ({moving} moving), {gaps} gaps; overruns compute/wake-up {}/{}, skipped {}, catch-up {}, cycles {}, steps {}; max |dq|/(qd_max dt) {:.3}, max |dqd|/(qdd_max dt) {:.3}",
        cmds.len(), s.overruns_compute, s.overruns_wakeup, s.skipped_periods, s.catch_up_cycles,
        s.cycles, s.steps, inv.s.max_step_velocity_ratio, inv.s.max_step_acceleration_ratio
    );
    assert_eq!(gaps, 0, "the client saw every command");
    assert!(moving > 1000, "the platform moved during the bursts");
    assert!(
        s.overruns_compute + s.overruns_wakeup >= bursts,
        "overruns counted: {s:?}"
    );
    match policy {
        OverrunPolicy::Skip => {
            assert!(s.skipped_periods >= 3 * bursts, "{s:?}");
            assert_eq!(s.catch_up_cycles, 0);
            // The skipped periods are visible as jumps of the cycle index. Periods skipped
            // before the client's first command (a VM stall while it connects) show in that
            // command's cycle + 1 − sequence (cycles count from 0, sequences from 1; a skip
            // advances only the cycle).
            let jumps: u64 = cmds.windows(2).map(|w| w[1].cycle - w[0].cycle - 1).sum();
            let before = cmds[0].cycle + 1 - cmds[0].sequence;
            assert_eq!(
                before + jumps,
                s.skipped_periods,
                "cycle jumps (+ {before} before the first command seen) = skipped periods"
            );
        }
        OverrunPolicy::CatchUp { .. } => {
            assert!(s.catch_up_cycles >= 3 * bursts, "{s:?}");
            assert!(cmds.windows(2).all(|w| w[1].cycle == w[0].cycle + 1) || s.skipped_periods > 0);
        }
    }
    assert_eq!(s.cycles, s.steps + s.skipped_periods);
    assert_eq!(
        s.steps,
        s.commands_published + s.command_drops + s.publish_errors
    );
    assert_eq!(s.state, DaemonState::Stopped as u32);
    // No burst of catch-up motion: one sample of motion per command, within the limits.
    assert!(
        inv.s.max_step_velocity_ratio <= 1.0 + 1e-6,
        "{}",
        inv.s.max_step_velocity_ratio
    );
    assert!(
        inv.s.max_step_acceleration_ratio <= 1.05,
        "{}",
        inv.s.max_step_acceleration_ratio
    );
}

#[test]
fn overrun_bursts_skip_policy() {
    run(OverrunPolicy::Skip, 0, "skip");
}

#[test]
fn overrun_bursts_catch_up_policy() {
    run(OverrunPolicy::CatchUp { max_cycles: 10 }, 1, "catchup");
}
