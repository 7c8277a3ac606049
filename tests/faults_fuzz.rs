//! Issue 6 / 13, the output invariant under random setpoint streams: a seeded property test that
//! runs the **real daemon loop** (`rt_loop::run`) on a simulated clock, without IPC, driving
//! `MotionController` (`cli_soak::fuzz`): valid, borderline and malformed setpoints mixed, a
//! client at 1×, 2×, 10× and 0.5× the loop rate, in bursts, with stalls and resumes, a second
//! publisher now and then, late wake-ups of the loop (skipped periods) and compute overruns,
//! malformed setpoints handed straight to the controller past the loop's checks, and injected
//! perturbations of the controller state. Every command must be finite, inside the q, q̇ and q̈
//! limits, on the constraint manifold, carry a strictly increasing sequence number and follow
//! the previous one within what q̈_max allows over one sample.
//!
//! Size: `MOTIONGEN_FUZZ_CYCLES` (default 240 000: one pass of the rotation), seed `MOTIONGEN_FUZZ_SEED` (default 1).
//! The long run is `motiongen soak --cycles 10000000` (docs/faults.md).
//!
//! Also here (one test binary less to link): the allocation proof of the fuzz's cycles — a
//! counting global allocator counts every allocation on the test thread while the loop's code
//! runs (the loop, `Scripted` + `MotionController`: every step, stop, fallback and target
//! check), in every block kind of the rotation; the simulated world's own code (generator,
//! checker, report) runs outside the counted window. Likewise the path-job cycles (start, φz
//! turn, path, feed, pause, resume, a refused setpoint, abort; the plan loaded outside).
//!
//! And the same fuzz for a 6R arm (`cli_soak::ARM_BLOCKS`, the UR5 with the tilted spindle of
//! `config/motiongen_ur5.toml`): the same loop, generator and invariant, the arm's motion layer
//! (`ArmMotion`) at every client timing, its cycles counted by the allocator too. Size:
//! `MOTIONGEN_FUZZ_UR5_CYCLES` per block (default 40 000; allocation test
//! `MOTIONGEN_FUZZ_UR5_ALLOC_CYCLES`, default 10 000). Longer: `motiongen soak --world ur5
//! --cycles N`.

#[path = "../crates/daemon/tests/common/counting.rs"]
mod counting;

use motiongen::cli_soak::{
    fuzz, fuzz_block, fuzz_json, FuzzReport, World, ARM_BLOCKS, JOB_BLOCKS, ROTATION,
};

#[global_allocator]
static ALLOC: counting::Counting = counting::Counting;

fn env_u64(k: &str, d: u64) -> u64 {
    std::env::var(k)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(d)
}

#[test]
fn every_command_is_finite_limited_on_the_manifold_sequenced_and_continuous() {
    let cycles = env_u64("MOTIONGEN_FUZZ_CYCLES", 240_000);
    let seed = env_u64("MOTIONGEN_FUZZ_SEED", 1);
    let r = fuzz(cycles, seed).expect("fuzz runs");
    println!("{:#}", fuzz_json(&r));
    let i = &r.inv;
    println!(
        "violations {} (non-finite {}, outside limits {}, off manifold {}, sequence {}, position steps {}, velocity jumps {}, velocity steps {}); motion events {:?}",
        r.violations(), i.non_finite, i.outside_limits, i.off_manifold, i.sequence_errors,
        i.position_steps, i.velocity_jumps, i.velocity_steps, r.events
    );
    // Every executed period produced a command, and every one was checked.
    assert_eq!(r.inv.commands, r.lp.executed);
    assert!(r.lp.executed >= cycles);
    assert_eq!(r.lp.cycles, r.lp.executed + r.lp.skipped_periods);
    assert_eq!(
        r.lp.deadline_misses,
        r.lp.overruns_wakeup + r.lp.overruns_compute + r.lp.skipped_periods
    );
    assert!(r.inv.max_residual <= 1e-9);
    // The mix was exercised: every corruption and jitter kind, every target class, malformed
    // setpoints past the loop, state perturbations, stale streams and client restarts, every
    // client timing, late and skipped periods.
    let g = &r.gen;
    assert!(g.corruptions.iter().all(|n| *n > 0), "{:?}", g.corruptions);
    assert!(g.jitter.iter().all(|n| *n > 0), "{:?}", g.jitter);
    assert!(g.targets.iter().all(|n| *n > 0), "{:?}", g.targets);
    assert!(g.bypass > 0 && g.injections > 0 && g.new_streams > 0);
    assert!(r.lp.stale_events > 0 && r.lp.rejected_abi > 0 && r.lp.rejected_sequence > 0);
    assert!(r.lp.rejected_publisher > 0 && r.lp.superseded > 0);
    assert!(r.lp.skipped_periods > 0 && r.lp.overruns_compute > 0);
    let t = &r.timing;
    assert!(
        t.late_wakeups > 0 && t.compute_stalls > 0 && t.bursts > 0,
        "{t:?}"
    );
    assert!(t.client_stalls.iter().all(|n| *n > 0), "{t:?}");
    assert!(r.blocks.len() >= 10, "{:?}", r.blocks);
    assert!(r.events.drift_corrections >= g.injections / 2);
    assert_eq!(
        r.violations(),
        0,
        "first violation: {:?}",
        r.inv.first_violation
    );
    assert_eq!(r.inv.velocity_steps, 0, "a velocity step to rest");
    assert_eq!(
        r.shutdowns_incomplete, 0,
        "a shutdown stop did not reach rest"
    );
    // Every cycle after a safe command probed that command's continuation (the brake's last
    // rung, run and discarded): the gate admitted every one — the successor the look-ahead
    // promised exists (gate.rs, "Why a safe command has an admissible successor").
    assert!(r.events.continuation_probes > cycles / 2, "{:?}", r.events);
    assert_eq!(r.events.continuation_refused, 0, "{:?}", r.events);
}

/// Blocks of the 10⁷-cycle run (`motiongen soak --cycles 10000000`, seed 1) that published
/// invariant breaches on commits e1412bd / 22ea24a (session 6) — milling 12 (8 breaches), milling-alt-gains 146 (27),
/// singular-start 136 (2), 472 (1), 496 (5), singular-fixed-φz 438 (2), milling
/// stalls/catch-up 248 (2), and singular-start 364 (4 on 0b99359) — replayed exactly (same block
/// kind and seed as the long run): the brake's φz planned within 90 % of the q̈ limits and the
/// coupled braking distance of the nullspace motion (`NullspaceController::step`) leave none.
/// Later runs' breach blocks too (docs/faults.md): milling 108, 228 (the spherical joints'
/// representation singularity, sessions 6–7), singular-start 190 and 454 (type II), 106 (ball
/// joints, session 14), milling-alt-gains 338 (a blend next to a stroke limit, session 16).
#[test]
fn the_long_runs_former_breach_blocks_are_clean() {
    let seed = 1u64;
    for b in [
        12u64, 106, 108, 136, 146, 190, 228, 248, 338, 364, 438, 454, 472, 496,
    ] {
        let block = ROTATION[b as usize % ROTATION.len()];
        let r = fuzz_block(
            block,
            seed.wrapping_mul(1_000_003).wrapping_add(b),
            20_000,
            &mut |_| {},
            None,
        )
        .expect("block runs");
        println!(
            "block {b} ({}): {} commands, {} violations, {} breaches, brake rungs {:?}",
            block.name(),
            r.inv.commands,
            r.violations(),
            r.events.invariant_breaches,
            r.events.brake_rungs
        );
        assert_eq!(
            (r.violations(), r.events.invariant_breaches),
            (0, 0),
            "block {b}: first violation {:?}",
            r.inv.first_violation
        );
        assert!(r.events.continuation_probes > 0);
        assert_eq!(
            r.events.continuation_refused, 0,
            "block {b}: {:?}",
            r.events
        );
    }
}

/// The 6R arm in the fuzz (`cli_soak::ARM_BLOCKS`): the UR5 world at 1×, 2×, 10×, 0.5×, in
/// bursts and with stalls (both overrun policies), the arm's own streams (the UR5 path, targets
/// in an envelope around its start pose, near-singular and far targets) mixed with the same
/// malformed setpoints, jitter, late wake-ups, compute stalls and state perturbations as the
/// hexapod's: every command keeps the invariant, no velocity step, no breach, every shutdown
/// reaches rest.
#[test]
fn the_ur5_world_keeps_the_invariant_at_every_client_rate() {
    let n = env_u64("MOTIONGEN_FUZZ_UR5_CYCLES", 40_000);
    let seed = env_u64("MOTIONGEN_FUZZ_SEED", 1);
    let mut failures = Vec::new();
    let (mut commands, mut executed, mut targets) = (0u64, 0u64, [0u64; 6]);
    let mut episodes = [0u64; 8];
    for (b, block) in ARM_BLOCKS.iter().enumerate() {
        let r = fuzz_block(
            *block,
            seed.wrapping_mul(1_000_003).wrapping_add(b as u64),
            n,
            &mut |_| {},
            None,
        )
        .expect("block runs");
        let i = &r.inv;
        eprintln!(
            "ur5 block {b} ({}): {} periods, {} commands, {} violations (non-finite {}, outside limits {}, off manifold {}, sequence {}, position steps {}, velocity jumps {}), {} velocity steps, {} breaches, shutdown incomplete {}; max residual {:.1e}, max |qd|/limit {:.3}, max |qdd|/limit {:.3}, max position-step ratio {:.3}, max velocity-step ratio {:.3}; targets {:?}, episodes {:?}, injections {}, bypassed {}, stale {}, skipped {}; rejections {:?}; events {:?}; status {:?}",
            block.name(),
            r.cycles,
            i.commands,
            r.violations(),
            i.non_finite,
            i.outside_limits,
            i.off_manifold,
            i.sequence_errors,
            i.position_steps,
            i.velocity_jumps,
            i.velocity_steps,
            r.events.invariant_breaches,
            r.shutdowns_incomplete,
            i.max_residual,
            i.max_qd_ratio,
            i.max_qdd_ratio,
            i.max_position_step_ratio,
            i.max_step_acceleration_ratio,
            r.gen.targets,
            r.gen.episodes,
            r.gen.injections,
            r.lp.bypassed,
            r.lp.stale_events,
            r.lp.skipped_periods,
            r.rejections.iter().enumerate().filter(|(_, n)| **n > 0).collect::<Vec<_>>(),
            r.events,
            i.status.iter().enumerate().filter(|(_, n)| **n > 0).collect::<Vec<_>>()
        );
        if let Some(v) = &i.first_violation {
            eprintln!("  first violation: {v}");
        }
        for w in &i.worst_steps {
            eprintln!("  worst step: {w}");
        }
        assert_eq!(i.commands, r.lp.executed, "every command checked");
        assert!(r.lp.executed >= n);
        commands += i.commands;
        executed += r.lp.executed;
        for (x, y) in targets.iter_mut().zip(&r.gen.targets) {
            *x += y;
        }
        for (x, y) in episodes.iter_mut().zip(&r.gen.episodes) {
            *x += y;
        }
        if r.violations() > 0
            || i.velocity_steps > 0
            || r.events.invariant_breaches > 0
            || r.events.continuation_refused > 0
            || r.shutdowns_incomplete > 0
            || i.max_residual > 1e-9
        {
            failures.push(format!(
                "block {b} ({}): {} violations, {} velocity steps, {} breaches, {} shutdowns incomplete; first {:?}",
                block.name(),
                r.violations(),
                i.velocity_steps,
                r.events.invariant_breaches,
                r.shutdowns_incomplete,
                i.first_violation
            ));
        }
    }
    eprintln!(
        "ur5: {} blocks, {commands} commands ({executed} executed periods), targets {targets:?}, episodes {episodes:?}, {} failing",
        ARM_BLOCKS.len(),
        failures.len()
    );
    // The mix was exercised: every target class, the UR5 path and the other stream kinds.
    assert!(targets.iter().all(|n| *n > 0), "{targets:?}");
    assert!(episodes.iter().all(|n| *n > 0), "{episodes:?}");
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// The UR5 world's envelope (the box of its random poses and valid targets, ±120 mm / ±100 mm /
/// ±50 mm and ±20° in φx, φy around the start pose) is inside what the arm reaches: every corner
/// passes the motion layer's goal check from the start joints.
#[test]
fn the_ur5_envelope_is_reachable_from_the_start_joints() {
    use motiongen_kinematics::pointing::PointingModel;
    let cfg = World::Ur5.config().expect("the UR5 world's config");
    let (model, q0) = motiongen::cli_arm::arm_of(&cfg).expect("an arm");
    let (c, h) = World::Ur5.envelope(&cfg);
    let phi_z0 = cfg.motion.initial_x[5];
    let mut bad = Vec::new();
    for k in 0..32u32 {
        let y = nalgebra::Vector5::from_fn(|i, _| {
            c[i] + h[i] * if (k >> i) & 1 == 1 { 1.0 } else { -1.0 }
        });
        if !model.reachable_any_phi_z(&y, phi_z0, &q0) {
            bad.push(y);
        }
    }
    eprintln!(
        "ur5 envelope: centre {c:?}, half {h:?}: {} of 32 corners unreachable",
        bad.len()
    );
    assert!(bad.is_empty(), "unreachable corners: {bad:?}");
}

#[test]
fn the_fuzz_cycles_do_not_allocate_in_any_block_kind() {
    let n = env_u64("MOTIONGEN_FUZZ_ALLOC_CYCLES", 20_000);
    let window = |on: bool| counting::set_counting(on);
    let mut failures = Vec::new();
    let mut all = FuzzReport::default();
    // The hexapod's rotation, then the arm's blocks (fewer cycles: they are slower).
    let n_arm = env_u64("MOTIONGEN_FUZZ_UR5_ALLOC_CYCLES", 10_000);
    for (b, block) in ROTATION.iter().chain(ARM_BLOCKS.iter()).enumerate() {
        let n = if b < ROTATION.len() { n } else { n_arm };
        counting::reset();
        let r =
            fuzz_block(*block, 77 + b as u64, n, &mut |_| {}, Some(&window)).expect("block runs");
        counting::set_counting(false);
        let count = counting::count();
        println!(
            "{}: {} periods, {count} allocations; events {:?}",
            block.name(),
            r.cycles,
            r.events
        );
        if count > 0 {
            failures.push(format!("{}: {}", block.name(), counting::report()));
        }
        all.lp.stops += r.lp.stops;
        all.lp.bypassed += r.lp.bypassed;
        all.lp.skipped_periods += r.lp.skipped_periods;
        all.lp.catch_up_cycles += r.lp.catch_up_cycles;
        all.events.stop_fallbacks += r.events.stop_fallbacks;
        all.events.gate_refusals += r.events.gate_refusals;
        all.events.drift_corrections += r.events.drift_corrections;
        for (x, y) in all.gen.targets.iter_mut().zip(&r.gen.targets) {
            *x += y;
        }
    }
    // The counted window covered the interesting paths.
    println!(
        "covered: {:?} {:?} {:?}",
        all.lp, all.events, all.gen.targets
    );
    assert!(
        all.gen.targets.iter().all(|n| *n > 0),
        "{:?}",
        all.gen.targets
    );
    assert!(all.lp.stops > 0 && all.lp.bypassed > 0 && all.lp.skipped_periods > 0);
    assert!(all.lp.catch_up_cycles > 0);
    assert!(all.events.gate_refusals > 0 && all.events.drift_corrections > 0);
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
}

/// Path jobs in the fuzz: the world also plays the job thread (`cli_soak::JOB_BLOCKS`, and the
/// UR5's job blocks of `ARM_BLOCKS` with the first two edges of its rectangle) — a plan
/// of milling segment 0 loaded, started, fed 0–100 %, paused, resumed and aborted at random, a
/// start with a wrong id now and then — beside the generator's streams (refused during a job;
/// a `stop` aborts it), late wake-ups, compute stalls and injected perturbations. Every command
/// keeps the invariant, no velocity step, and the loop's code allocates nothing (counted as in
/// the test above; the plan is cloned and dropped in the world's code).
#[test]
fn path_jobs_in_the_fuzz_keep_the_invariant_and_do_not_allocate() {
    let n = env_u64("MOTIONGEN_FUZZ_JOB_CYCLES", 40_000);
    let window = |on: bool| counting::set_counting(on);
    let mut jobs = motiongen::cli_soak::JobCounts::default();
    let mut failures = Vec::new();
    // The hexapod's job blocks, then the UR5's (`ARM_BLOCKS` with jobs).
    let blocks = JOB_BLOCKS
        .iter()
        .chain(ARM_BLOCKS.iter().filter(|b| b.jobs));
    let mut arm_jobs = motiongen::cli_soak::JobCounts::default();
    for (b, block) in blocks.enumerate() {
        counting::reset();
        let r =
            fuzz_block(*block, 31 + b as u64, n, &mut |_| {}, Some(&window)).expect("block runs");
        counting::set_counting(false);
        let count = counting::count();
        let j = &r.jobs;
        println!(
            "{}: {} periods, {count} allocations, {} violations, {} velocity steps, {} breaches; jobs: actions load/start/feed/pause/resume/abort {:?}, refused {}, running {}, done {}, aborted {}, failed {}; status {:?}",
            block.name(),
            r.cycles,
            r.violations(),
            r.inv.velocity_steps,
            r.events.invariant_breaches,
            j.actions,
            j.refused,
            j.running,
            j.done,
            j.aborted,
            j.failed,
            r.inv.status.iter().enumerate().filter(|(_, n)| **n > 0).collect::<Vec<_>>()
        );
        if count > 0 {
            failures.push(format!("{}: {}", block.name(), counting::report()));
        }
        if r.violations() > 0 || r.inv.velocity_steps > 0 {
            failures.push(format!(
                "{}: {} violations, first {:?}",
                block.name(),
                r.violations(),
                r.inv.first_violation
            ));
        }
        jobs.add(j);
        if block.world == motiongen::cli_soak::World::Ur5 {
            arm_jobs.add(j);
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
    // The arm's jobs ran too: on the path, and to an end.
    assert!(arm_jobs.running > 0, "{arm_jobs:?}");
    assert!(
        arm_jobs.done + arm_jobs.aborted + arm_jobs.failed > 0,
        "{arm_jobs:?}"
    );
    // The job side was exercised: every action kind, jobs on the path, jobs ended.
    assert!(jobs.actions.iter().all(|n| *n > 0), "{jobs:?}");
    assert!(jobs.running > 0 && jobs.refused > 0, "{jobs:?}");
    assert!(jobs.done + jobs.aborted + jobs.failed > 0, "{jobs:?}");
}

/// The path-job cycles allocate nothing either: a plan of milling segment 0 (the daemon's job
/// options) is loaded outside the counted window (it arrives boxed from the job thread), then
/// start (φz turned at rest), the path, a feed change, pause, resume, a refused setpoint and an
/// abort down to rest run inside it — every action and every step as the loop calls them.
#[test]
fn path_job_cycles_do_not_allocate() {
    use motiongen_control::scenario::parse_scenario;
    use motiongen_daemon::{CycleController, CycleInfo, JobAction};
    use motiongen_ipc::{JobState, JointCommand, SetpointMode, TaskSetpoint};
    use motiongen_motion::{JobPlan, MotionController};
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let cfg = motiongen::app_config::load(&root.join("config/motiongen.toml")).expect("config");
    let f = root.join("config/scenarios/milling_bezel.toml");
    let sc = parse_scenario(&std::fs::read_to_string(&f).unwrap(), "milling_bezel.toml").unwrap();
    let mut path = motiongen_planning::PathSpec::from_scenario(&sc).unwrap();
    path.waypoints.truncate(2);
    path.phi_z_hints_rad.truncate(2);
    let plan = motiongen_planning::plan(
        cfg.hexapod().expect("hexapod"),
        &path,
        None,
        &motiongen::job_planner::job_plan_options(),
    )
    .expect("plans");
    let mut ctl =
        MotionController::new(cfg.hexapod().expect("hexapod"), &cfg.motion).expect("controller");
    ctl.warm_up();
    let boxed = Box::new(JobPlan {
        plan,
        from_current_pose: true,
        approach_segment: false,
    });
    let loaded = ctl.job(JobAction::Load {
        job_id: 3,
        plan: boxed,
    });
    assert_eq!(loaded.result, 0);
    let mut cmd = JointCommand::EMPTY;
    let info = CycleInfo {
        cycle: 0,
        release_ns: 0,
        period_ns: 1_000_000,
    };
    let target = TaskSetpoint::new(
        1,
        0,
        SetpointMode::Target,
        [0.0, 0.0, 0.7, 0.0, 0.0],
        [0.0; 5],
        [0.0; 5],
    );
    let mut results = [0u32; 5];
    let mut cycles = 0u64;
    counting::reset();
    counting::set_counting(true);
    results[0] = ctl.job(JobAction::Start { job_id: 3 }).result;
    while ctl.job_progress().state == JobState::Approaching && cycles < 20_000 {
        ctl.step(None, &info, &mut cmd);
        cycles += 1;
    }
    for _ in 0..1000 {
        ctl.step(None, &info, &mut cmd);
    }
    results[1] = ctl
        .job(JobAction::Feed {
            job_id: 3,
            feed: 0.5,
        })
        .result;
    for _ in 0..500 {
        ctl.step(None, &info, &mut cmd);
    }
    ctl.step(Some(&target), &info, &mut cmd);
    results[2] = ctl.job(JobAction::Pause { job_id: 3 }).result;
    let mut k = 0;
    while ctl.job_progress().state != JobState::Paused && k < 5000 {
        ctl.step(None, &info, &mut cmd);
        k += 1;
    }
    results[3] = ctl.job(JobAction::Resume { job_id: 3 }).result;
    for _ in 0..500 {
        ctl.step(None, &info, &mut cmd);
    }
    results[4] = ctl.job(JobAction::Abort { job_id: 3 }).result;
    for _ in 0..3000 {
        ctl.step(None, &info, &mut cmd);
    }
    counting::set_counting(false);
    let count = counting::count();
    println!(
        "path job: {cycles} approach cycles, results {results:?}, final state {:?}, {count} allocations",
        ctl.job_progress().state
    );
    assert_eq!(results, [0; 5], "every action accepted");
    assert_eq!(ctl.job_progress().state, JobState::Aborted);
    assert!(cmd.qd.iter().all(|v| *v == 0.0), "at rest after the abort");
    assert_eq!(count, 0, "{}", counting::report());
}
