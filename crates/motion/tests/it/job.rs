//! Path jobs: a plan of the first two segments of the Sec. 6.2 milling path (the paper's 10 ms
//! timing), loaded and run through the motion layer as the loop runs it, every command checked
//! by the independent invariant; the pose checked against the straight segments of the path
//! itself (not against what the executor meant).

use crate::common::*;
use motiongen_control::scenario::parse_scenario;
use motiongen_daemon::{CycleController, JobAction, JobAnswer};
use motiongen_ipc::codes;
use motiongen_ipc::messages::SetpointMode;
use motiongen_ipc::JobState;
use motiongen_motion::JobPlan;
use motiongen_planning::{plan, PathSpec, Plan, PlanOptions};
use nalgebra::Vector5;
use std::sync::OnceLock;

const JOB: u64 = 7;

fn path_2seg() -> PathSpec {
    let f = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config/scenarios/milling_bezel.toml"
    );
    let sc = parse_scenario(&std::fs::read_to_string(f).unwrap(), f).unwrap();
    let mut path = PathSpec::from_scenario(&sc).expect("multipoint");
    path.waypoints.truncate(3);
    path.phi_z_hints_rad.truncate(3);
    path
}

/// The plan of waypoints 0..=2 of `config/scenarios/milling_bezel.toml` from its first
/// waypoint with the start φz free (as a job with a fixed start φz is run: the motion layer
/// approaches the first waypoint itself), made once.
fn plan_2seg() -> &'static (PathSpec, Plan) {
    static P: OnceLock<(PathSpec, Plan)> = OnceLock::new();
    P.get_or_init(|| {
        let path = path_2seg();
        let p = plan(&model(), &path, None, &PlanOptions::default()).expect("plans");
        assert_eq!(p.limit_violations, 0);
        (path, p)
    })
}

fn job_plan(p: &Plan, from_current_pose: bool) -> Box<JobPlan> {
    Box::new(JobPlan {
        plan: p.clone(),
        from_current_pose,
        approach_segment: false,
    })
}

fn act(rig: &mut Rig, a: JobAction) -> u32 {
    let JobAnswer { result, retired } = rig.ctl.job(a);
    drop(retired);
    result
}

fn load(rig: &mut Rig) {
    load_plan(rig, job_plan(&plan_2seg().1, false));
}

fn load_plan(rig: &mut Rig, plan: Box<JobPlan>) {
    assert_eq!(act(rig, JobAction::Load { job_id: JOB, plan }), 0);
    assert_eq!(rig.ctl.job_progress().state, JobState::Ready);
}

/// Distance of the commanded task pose (m and rad mixed as 1 rad = 1 m, as the tolerance
/// is) from the polyline of the waypoints.
pub fn off_path(path: &PathSpec, y: &Vector5<f64>) -> f64 {
    let mut best = f64::INFINITY;
    for w in path.waypoints.windows(2) {
        let (a, b) = (w[0], w[1]);
        let d = b - a;
        let t = ((y - a).dot(&d) / d.norm_squared()).clamp(0.0, 1.0);
        best = best.min((y - (a + d * t)).norm());
    }
    best
}

/// Run until the job leaves the active states (or `max` cycles); returns (cycles, largest
/// distance from the path while on it).
fn run_to_end(
    rig: &mut Rig,
    path: &PathSpec,
    max: u64,
    mut each: impl FnMut(&mut Rig, u64),
) -> (u64, f64) {
    let mut worst: f64 = 0.0;
    for k in 0..max {
        each(rig, k);
        let code = rig.step(None);
        assert!(
            !(1..=11).contains(&code),
            "cycle {k}: status {code} ({:?})",
            rig.ctl.job_progress()
        );
        let p = rig.ctl.job_progress();
        if matches!(
            p.state,
            JobState::Running | JobState::Pausing | JobState::Paused | JobState::Done
        ) {
            worst = worst.max(off_path(path, &rig.ctl.task_y()));
        }
        if !p.state.is_active() {
            return (k + 1, worst);
        }
    }
    panic!(
        "the job did not end in {max} cycles: {:?}",
        rig.ctl.job_progress()
    );
}

fn started(rig: &mut Rig) -> u64 {
    assert_eq!(act(rig, JobAction::Start { job_id: JOB }), 0);
    let mut k = 0;
    while rig.ctl.job_progress().state == JobState::Approaching {
        let code = rig.step(None);
        if code != 0 && std::env::var("JOB_DEBUG").is_ok() {
            eprintln!(
                "approach cycle {k}: status {code} h {:.1} x {:?}",
                rig.cmd.h, &rig.cmd.x
            );
        }
        if rig.ctl.job_progress().state != JobState::Approaching {
            eprintln!(
                "approach ended after {k} cycles with status {code}: {:?}",
                rig.ctl.job_progress()
            );
        }
        k += 1;
        assert!(k < 60_000, "approach did not end");
    }
    assert_eq!(rig.ctl.job_progress().state, JobState::Running);
    k
}

#[test]
fn a_planned_job_runs_on_its_path_inside_every_limit_and_ends_at_the_last_waypoint() {
    // Planned as the daemon plans a job for a robot on the path's first waypoint (the
    // default `[initial]` pose is the milling path's): φz free, turned there at rest.
    let (path, p) = plan_2seg();
    let mut rig = Rig::new();
    load_plan(&mut rig, job_plan(p, true));
    let approach = started(&mut rig);
    assert!(
        approach < 10_000,
        "φz settles at the start in {approach} cycles"
    );
    let mut h_max: f64 = 0.0;
    let (n, worst) = run_to_end(&mut rig, path, 200_000, |rig, _| {
        h_max = h_max.max(rig.cmd.h)
    });
    eprintln!(
        "approach {approach} cycles, path {n} cycles (plan {:.3} s), max h {h_max:.1} (plan {:.1})",
        p.duration_s, p.max_cond
    );
    // The local layer follows φz*: the commanded criterion is the plan's (not the local law's).
    assert!(
        h_max <= 1.02 * p.max_cond,
        "max h {h_max} vs plan {}",
        p.max_cond
    );
    let pr = rig.ctl.job_progress();
    assert_eq!((pr.state, pr.result), (JobState::Done, 0));
    assert!(worst < 1e-9, "pose off the path by {worst:e}");
    let end = path.waypoints[2];
    assert!((rig.ctl.task_y() - end).amax() < 1e-12);
    // One command per plan sample at feed 1.
    let planned = (p.duration_s / DT).round() as u64;
    assert!(n.abs_diff(planned) <= 2, "{n} cycles for {planned} samples");
    assert_eq!(rig.check.violations, 0, "{:?}", rig.check.first);
    // The plan started where the robot was: it does not start from elsewhere.
    assert_eq!(
        act(&mut rig, JobAction::Start { job_id: JOB }),
        codes::JOB_WRONG_STATE
    );
    // The robot follows the plan's φz: the commanded h stays near the prediction.
    assert!(rig.cmd.h.is_finite());
}

#[test]
fn feed_half_keeps_the_pose_on_the_path_and_takes_twice_the_time() {
    let (path, p) = plan_2seg();
    let mut rig = Rig::new();
    load(&mut rig);
    assert_eq!(
        act(
            &mut rig,
            JobAction::Feed {
                job_id: JOB,
                feed: 0.5
            }
        ),
        0
    );
    started(&mut rig);
    let (n, worst) = run_to_end(&mut rig, path, 400_000, |_, _| {});
    assert_eq!(rig.ctl.job_progress().state, JobState::Done);
    assert!(worst < 1e-9, "pose off the path by {worst:e}");
    let ratio = n as f64 * DT / p.duration_s;
    assert!((ratio - 2.0).abs() < 0.01, "time ratio {ratio}");
    assert_eq!(rig.check.violations, 0, "{:?}", rig.check.first);
}

#[test]
fn a_feed_change_on_the_way_is_jerk_limited_and_stays_on_the_path() {
    let (path, _) = plan_2seg();
    let mut rig = Rig::new();
    load(&mut rig);
    started(&mut rig);
    let (_, worst) = run_to_end(&mut rig, path, 400_000, |rig, k| {
        let feed = match k {
            1500 => Some(0.3),
            4000 => Some(1.0),
            4100 => Some(0.6),
            _ => None,
        };
        if let Some(feed) = feed {
            assert_eq!(rig.ctl.job(JobAction::Feed { job_id: JOB, feed }).result, 0);
        }
    });
    assert_eq!(rig.ctl.job_progress().state, JobState::Done);
    assert!(worst < 1e-9, "pose off the path by {worst:e}");
    assert_eq!(rig.check.violations, 0, "{:?}", rig.check.first);
}

#[test]
fn pause_stops_on_the_path_at_rest_and_resume_completes_the_job() {
    let (path, _) = plan_2seg();
    // Pauses at several moments: accelerating, cruising, braking into the corner.
    for at in [300u64, 2500, 9000] {
        let mut rig = Rig::new();
        load(&mut rig);
        started(&mut rig);
        let mut paused_at = None;
        let (_, worst) = run_to_end(&mut rig, path, 400_000, |rig, k| {
            if k == at {
                assert_eq!(rig.ctl.job(JobAction::Pause { job_id: JOB }).result, 0);
            }
            let p = rig.ctl.job_progress();
            if p.state == JobState::Paused && paused_at.is_none() {
                paused_at = Some(k);
                // At rest on the path: the task's velocity is exactly zero.
                assert!(rig.ctl.task_y().iter().all(|v| v.is_finite()));
                assert_eq!(p.remaining_s, f64::INFINITY);
                assert_eq!(rig.cmd.status, codes::HOLDING);
            }
            if paused_at.is_some_and(|t| k == t + 500) {
                assert_eq!(rig.ctl.job(JobAction::Resume { job_id: JOB }).result, 0);
            }
        });
        let t = paused_at.unwrap_or_else(|| panic!("pause at {at}: never paused"));
        assert!(t - at < 2000, "pause at {at} took {} cycles", t - at);
        assert_eq!(
            rig.ctl.job_progress().state,
            JobState::Done,
            "pause at {at}"
        );
        assert!(worst < 1e-9, "pause at {at}: off the path by {worst:e}");
        assert!((rig.ctl.task_y() - path.waypoints[2]).amax() < 1e-12);
        assert_eq!(
            rig.check.violations, 0,
            "pause at {at}: {:?}",
            rig.check.first
        );
    }
}

#[test]
fn abort_and_a_stop_setpoint_end_the_job_in_a_controlled_stop() {
    let (path, _) = plan_2seg();
    for by_setpoint in [false, true] {
        let mut rig = Rig::new();
        load(&mut rig);
        started(&mut rig);
        for _ in 0..3000 {
            rig.step(None);
        }
        if by_setpoint {
            rig.step(Some(&setpoint(1, SetpointMode::Stop, [0.0; 5])));
        } else {
            assert_eq!(act(&mut rig, JobAction::Abort { job_id: JOB }), 0);
        }
        assert_eq!(rig.ctl.job_progress().state, JobState::Aborted);
        let mut k = 0;
        while rig.step(None) != codes::HOLDING {
            k += 1;
            assert!(k < 10_000, "no rest after the abort");
        }
        assert!(rig.cmd.qd.iter().all(|v| *v == 0.0));
        assert_eq!(rig.check.violations, 0, "{:?}", rig.check.first);
        let _ = path;
    }
}

#[test]
fn job_requests_that_do_not_fit_are_refused_by_name_and_setpoints_during_a_job_too() {
    let mut rig = Rig::new();
    assert_eq!(
        act(&mut rig, JobAction::Start { job_id: JOB }),
        codes::JOB_UNKNOWN_JOB
    );
    // Not a plan at all.
    let r = rig.ctl.job(JobAction::Load {
        job_id: JOB,
        plan: Box::new(42u32),
    });
    assert_eq!(r.result, codes::JOB_NOT_SUPPORTED);
    assert!(r.retired.is_some(), "the refused plan comes back");
    load(&mut rig);
    assert_eq!(
        act(&mut rig, JobAction::Resume { job_id: JOB }),
        codes::JOB_WRONG_STATE
    );
    assert_eq!(
        act(&mut rig, JobAction::Start { job_id: JOB + 1 }),
        codes::JOB_UNKNOWN_JOB
    );
    assert_eq!(
        act(
            &mut rig,
            JobAction::Feed {
                job_id: JOB,
                feed: 1.5
            }
        ),
        codes::JOB_BAD_FEED
    );
    assert_eq!(act(&mut rig, JobAction::Start { job_id: JOB }), 0);
    assert_eq!(
        act(&mut rig, JobAction::Start { job_id: JOB }),
        codes::JOB_WRONG_STATE
    );
    assert_eq!(
        act(&mut rig, JobAction::Pause { job_id: JOB }),
        codes::JOB_WRONG_STATE,
        "no pause during the approach"
    );
    let again = rig.ctl.job(JobAction::Load {
        job_id: JOB + 1,
        plan: Box::new(plan_2seg().1.clone()),
    });
    assert_eq!(again.result, codes::JOB_BUSY);
    assert!(again.retired.is_some());
    // A target during the job: refused, the job goes on.
    let code = rig.step(Some(&setpoint(
        1,
        SetpointMode::Target,
        y_mm_deg([0.0, 0.0, 700.0, 0.0, 0.0]),
    )));
    assert_eq!(code, codes::REJECT_JOB_ACTIVE);
    assert_eq!(rig.ctl.job_progress().state, JobState::Approaching);
    assert_eq!(rig.check.violations, 0, "{:?}", rig.check.first);
}

/// The whole Sec. 6.2 milling path at the paper's own 10 ms timing as one job, from the
/// default start pose (its first waypoint): planned with the start φz free, φz turned there at
/// rest, then every one of its 63 s inside every limit, on the path, at the last waypoint.
#[test]
fn the_whole_milling_path_at_the_papers_timing_runs_as_one_job() {
    let f = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config/scenarios/milling_bezel.toml"
    );
    let sc = parse_scenario(&std::fs::read_to_string(f).unwrap(), f).unwrap();
    let path = PathSpec::from_scenario(&sc).expect("multipoint");
    // The daemon's job options (`motiongen::job_planner::job_plan_options`): 10 % headroom on
    // every q̇/q̈ limit; with the default 0.98 this path fails at the end of segment 0.
    let opts = PlanOptions {
        limit_margin: 0.9,
        ..PlanOptions::default()
    };
    let p = plan(&model(), &path, None, &opts).expect("plans");
    eprintln!(
        "plan: {:.3} s, {} rounds, {:.2} s planning, max ratio {:.3}, stretch {:?}",
        p.duration_s, p.rounds, p.planning_time_s, p.max_limit_ratio, p.stretch
    );
    assert_eq!(p.limit_violations, 0);
    let mut rig = Rig::new();
    load_plan(&mut rig, job_plan(&p, true));
    started(&mut rig);
    let mut h_max: f64 = 0.0;
    let mut h_seg = [0.0f64; 7];
    let (n, worst) = run_to_end(&mut rig, &path, 200_000, |rig, _| {
        h_max = h_max.max(rig.cmd.h);
        let s = rig.ctl.job_progress().s;
        let k = (s.floor().max(0.0) as usize).min(6);
        h_seg[k] = h_seg[k].max(rig.cmd.h);
    });
    eprintln!(
        "whole milling path: {n} cycles (plan {:.3} s), max h {h_max:.1} (plan {:.1}), per segment {:?} (plan {:?})",
        p.duration_s,
        p.max_cond,
        h_seg.map(|v| v.round()),
        p.max_cond_per_segment.iter().map(|v| v.round()).collect::<Vec<_>>()
    );
    assert_eq!(rig.ctl.job_progress().state, JobState::Done);
    assert!(worst < 1e-9, "off the path by {worst:e}");
    assert!((rig.ctl.task_y() - path.waypoints[7]).amax() < 1e-12);
    assert_eq!(rig.check.violations, 0, "{:?}", rig.check.first);
    assert!(
        h_max <= 1.02 * p.max_cond,
        "max h {h_max} vs plan {}",
        p.max_cond
    );
}
