//! Path jobs through the real daemon (`motiongen run` as a process) from the Rust client
//! (`JobClient`, issue 10 item 3): bad jobs refused by name with no motion; the first segments
//! of the paper's milling path (its own 10 ms timing) submitted, planned, started, run at feed
//! 50 % (same path, twice the time), paused on the path, resumed to the end, submitted again
//! from there (the approach planned as its first segment) and aborted — every command checked by the e2e checker and against the path's own straight
//! segments.

use super::common::*;
use motiongen_client::{
    codes, Client, DaemonState, JobClient, JobReply, JobRequest, JobRequestKind, JobSpec, JobState,
    JointCommand,
};
use motiongen_control::scenario::parse_scenario;
use motiongen_planning::PathSpec;
use nalgebra::Vector5;
use std::time::{Duration, Instant};

/// The paper's milling path with its own 10 ms acceleration/jerk times.
const PAPER_MILLING: &str = "config/scenarios/milling_bezel.toml";
const PLAN_WAIT: Duration = Duration::from_secs(60);
const ANSWER_WAIT: Duration = Duration::from_secs(5);

/// The milling path's waypoints 0..=n (SI), with its φz hints and the paper's timing.
fn milling_job(n_segments: usize) -> (JobSpec, PathSpec) {
    milling_part(0, n_segments)
}

/// Waypoints `first..=first + n_segments` of the milling path.
fn milling_part(first: usize, n_segments: usize) -> (JobSpec, PathSpec) {
    let text = std::fs::read_to_string(repo(PAPER_MILLING)).unwrap();
    let sc = parse_scenario(&text, PAPER_MILLING).unwrap();
    let mut p = PathSpec::from_scenario(&sc).unwrap();
    p.waypoints = p.waypoints[first..=first + n_segments].to_vec();
    p.phi_z_hints_rad = p.phi_z_hints_rad[first..=first + n_segments].to_vec();
    let spec = JobSpec {
        waypoints: p
            .waypoints
            .iter()
            .map(|w| [w[0], w[1], w[2], w[3], w[4]])
            .collect(),
        v_max_m_s: p.v_max_m_s,
        v_max_rad_s: p.v_max_rad_s,
        t_acc_s: p.t_acc_s,
        t_jerk_s: p.t_jerk_s,
        start_phi_z: None,
        phi_z_hints: Some(p.phi_z_hints_rad.clone()),
    };
    (spec, p)
}

/// Distance of a command's task pose from the polyline of the waypoints (m and rad as one).
pub(super) fn off_path(waypoints: &[Vector5<f64>], c: &JointCommand) -> f64 {
    let y = Vector5::new(c.x[0], c.x[1], c.x[2], c.x[3], c.x[4]);
    waypoints
        .windows(2)
        .map(|w| {
            let d = w[1] - w[0];
            let t = ((y - w[0]).dot(&d) / d.norm_squared()).clamp(0.0, 1.0);
            (y - (w[0] + d * t)).norm()
        })
        .fold(f64::INFINITY, f64::min)
}

fn at(c: &JointCommand, y: &Vector5<f64>) -> bool {
    (0..5).all(|i| (c.x[i] - y[i]).abs() < 1e-9)
}

/// Commands, checked, with the job's status as last seen.
struct Watch {
    client: Client,
    check: Checker,
    cmds: Vec<JointCommand>,
}

impl Watch {
    fn pump(&mut self) {
        let (check, cmds) = (&mut self.check, &mut self.cmds);
        self.client
            .drain_commands(|c| {
                check.check(c);
                cmds.push(*c);
            })
            .unwrap();
    }

    fn job_state(&mut self) -> Option<(JobState, u32, f64)> {
        self.client.latest_status().map(|s| {
            (
                JobState::from_u32(s.job_state).unwrap_or(JobState::None),
                s.job_result,
                s.job_s,
            )
        })
    }

    /// The status record read right after an accepted reply (docs/ABI.md "Replies and the
    /// status record"): it must already show `job_id` in one of `allowed` (the state the
    /// request leads to, or a later one). Before the rule existed the newest record still said
    /// `planning` after a submit's reply (the README's `demo` failed on it on a slower VM).
    fn after_reply(&mut self, job_id: u64, what: &str, allowed: &[JobState]) {
        let s = self.client.latest_status().expect("a status record");
        let state = JobState::from_u32(s.job_state).unwrap_or(JobState::None);
        assert!(
            s.job_id == job_id && allowed.contains(&state),
            "{what}: the status record after the reply shows job {} {state:?} (sequence {})",
            s.job_id,
            s.sequence
        );
    }

    /// Pump until the status shows `want` (or panic after `limit`).
    fn until(&mut self, want: JobState, limit: Duration) {
        let t0 = Instant::now();
        loop {
            self.pump();
            if self.job_state().is_some_and(|s| s.0 == want) {
                return;
            }
            assert!(
                t0.elapsed() < limit,
                "job state {want:?} not reached in {limit:?}: {:?}",
                self.job_state()
            );
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}

fn refused(jobs: &mut JobClient, req: JobRequest, code: u32, what: &str) {
    let r = jobs.request(req, PLAN_WAIT).expect("answer");
    assert_eq!(r.result, code, "{what}: {r:?}");
}

use JobState::{Aborted, Approaching, Done, Failed, Paused, Pausing, Ready, Running};
/// What the status may show after an accepted submit / start / pause / resume or abort.
const AFTER_SUBMIT: &[JobState] = &[
    Ready,
    Approaching,
    Running,
    Pausing,
    Paused,
    Done,
    Aborted,
    Failed,
];
const AFTER_START: &[JobState] = &[Approaching, Running, Pausing, Paused, Done, Aborted, Failed];
const AFTER_PAUSE: &[JobState] = &[Pausing, Paused, Done, Aborted, Failed];
const AFTER_ABORT: &[JobState] = &[Aborted, Failed];

fn accepted(r: &JobReply) {
    assert_eq!(r.result, 0, "refused: {r:?}");
    assert!(r.planned_duration_s > 0.0 && r.predicted_max_cond.is_finite());
}

#[test]
fn path_jobs_through_the_real_daemon_from_the_rust_client() {
    let _g = super::shared();
    let dir = TestDir::new("e2e-jobs");
    let prefix = unique_prefix("jobs");
    let cfg = write_config(
        dir.path(),
        &prefix,
        // Slow on purpose: a reply must not outrun the status record at any rate.
        &[("telemetry", "status_rate_hz", "2.0")],
    );
    let mut d = DaemonProc::start(dir.path(), &cfg, &prefix, "daemon");
    let client = d.connect(Duration::from_secs(20));
    let (model, _, dt) = milling();
    let mut w = Watch {
        client,
        check: Checker::new(&model, dt),
        cmds: Vec::new(),
    };
    let mut jobs = JobClient::connect(&prefix).expect("job services");

    // --- Bad jobs: refused by name, no motion.
    let t0 = Instant::now();
    while w.cmds.is_empty() {
        assert!(t0.elapsed() < Duration::from_secs(5), "no commands");
        std::thread::sleep(Duration::from_millis(10));
        w.pump();
    }
    let x0 = w.cmds.last().map(|c| c.x).expect("commands");
    let (good, path1) = milling_job(1);
    let mut bad = good.clone();
    bad.waypoints[1][2] = f64::NAN;
    refused(
        &mut jobs,
        bad.request(0, 1),
        codes::JOB_NON_FINITE,
        "NaN waypoint",
    );
    let mut bad = good.clone();
    bad.waypoints.truncate(1);
    refused(
        &mut jobs,
        bad.request(0, 1),
        codes::JOB_WAYPOINT_COUNT,
        "one waypoint",
    );
    let mut many = good.request(0, 1);
    many.n_waypoints = 65;
    refused(&mut jobs, many, codes::JOB_WAYPOINT_COUNT, "65 waypoints");
    let mut bad = good.clone();
    bad.v_max_m_s = 0.0;
    refused(
        &mut jobs,
        bad.request(0, 1),
        codes::JOB_BAD_LIMITS,
        "zero velocity",
    );
    let mut bad = good.clone();
    bad.t_jerk_s = -0.01;
    refused(
        &mut jobs,
        bad.request(0, 1),
        codes::JOB_BAD_LIMITS,
        "negative jerk time",
    );
    let mut bad = good.clone();
    bad.waypoints[1][2] = 2.0; // 2 m above the base: out of reach
    refused(
        &mut jobs,
        bad.request(0, 1),
        codes::JOB_UNREACHABLE,
        "unreachable waypoint",
    );
    refused(&mut jobs, good.request(0, 0), codes::JOB_BAD_ID, "job id 0");
    let mut flags = good.request(0, 1);
    flags.flags |= 1 << 7;
    refused(&mut jobs, flags, codes::JOB_BAD_FLAGS, "unknown flag");
    let mut abi = good.request(0, 1);
    abi.abi_version = 4;
    refused(&mut jobs, abi, codes::JOB_BAD_ABI, "old ABI");
    refused(
        &mut jobs,
        JobRequest::new(JobRequestKind::Start, 0, 99),
        codes::JOB_UNKNOWN_JOB,
        "start without an accepted job",
    );
    std::thread::sleep(Duration::from_millis(100));
    w.pump();
    let moved = w
        .cmds
        .iter()
        .map(|c| (0..6).map(|i| (c.x[i] - x0[i]).abs()).fold(0.0, f64::max))
        .fold(0.0, f64::max);
    assert!(moved < 1e-6, "a refused job moved the robot by {moved}");
    assert!(w
        .cmds
        .iter()
        .all(|c| c.daemon_state != DaemonState::Job as u32));

    // --- One segment at feed 50 %: the path of feed 100 %, twice the planned time.
    let r = jobs.submit(1, &good, PLAN_WAIT).expect("answer");
    accepted(&r);
    w.after_reply(1, "submit 1", AFTER_SUBMIT);
    report(format!(
        "1 segment: planned {:.3} s, max cond {:.1}, planning {:.2} s",
        r.planned_duration_s, r.predicted_max_cond, r.planning_time_s
    ));
    assert_eq!(r.n_segments, 1);
    assert_eq!(jobs.feed(1, 0.5, ANSWER_WAIT).unwrap().result, 0);
    let second = jobs.submit(2, &good, PLAN_WAIT).unwrap();
    accepted(&second); // replaces the ready job 1
    w.after_reply(2, "submit 2", AFTER_SUBMIT);
    assert_eq!(
        jobs.simple(JobRequestKind::Start, 1, ANSWER_WAIT)
            .unwrap()
            .result,
        codes::JOB_UNKNOWN_JOB
    );
    assert_eq!(jobs.feed(2, 0.5, ANSWER_WAIT).unwrap().result, 0);
    let from = w.cmds.len();
    assert_eq!(
        jobs.simple(JobRequestKind::Start, 2, ANSWER_WAIT)
            .unwrap()
            .result,
        0
    );
    w.after_reply(2, "start 2", AFTER_START);
    let busy = jobs.submit(3, &good, PLAN_WAIT).unwrap();
    assert_eq!(busy.result, codes::JOB_BUSY, "a job while another runs");
    w.until(JobState::Done, Duration::from_secs(120));
    std::thread::sleep(Duration::from_millis(50));
    w.pump();
    let run = &w.cmds[from..];
    let (y0, y1) = (path1.waypoints[0], path1.waypoints[1]);
    let start = run.iter().rposition(|c| at(c, &y0)).expect("at the start");
    let end = run.iter().position(|c| at(c, &y1)).expect("at the end");
    let on_path = run[start..=end]
        .iter()
        .map(|c| off_path(&path1.waypoints, c))
        .fold(0.0, f64::max);
    let took = (end - start) as f64 * dt;
    report(format!(
        "feed 50 %: {took:.3} s on the path for {:.3} s planned, off the path ≤ {on_path:.2e}",
        second.planned_duration_s
    ));
    assert!(on_path <= 1e-6, "pose off the path by {on_path}");
    let ratio = took / second.planned_duration_s;
    assert!((ratio - 2.0).abs() < 0.02, "feed 50 %: time ratio {ratio}");

    // --- Two segments: pause on the path, resume, done at the last waypoint.
    let (two, path2) = milling_job(2);
    let r = jobs.submit(4, &two, PLAN_WAIT).unwrap();
    accepted(&r);
    w.after_reply(4, "submit 4", AFTER_SUBMIT);
    assert_eq!(r.n_segments, 2);
    let from = w.cmds.len();
    assert_eq!(
        jobs.simple(JobRequestKind::Start, 4, ANSWER_WAIT)
            .unwrap()
            .result,
        0
    );
    w.after_reply(4, "start 4", AFTER_START);
    w.until(JobState::Running, Duration::from_secs(30));
    std::thread::sleep(Duration::from_millis(2500));
    assert_eq!(
        jobs.simple(JobRequestKind::Pause, 4, ANSWER_WAIT)
            .unwrap()
            .result,
        0
    );
    w.after_reply(4, "pause 4", AFTER_PAUSE);
    w.until(JobState::Paused, Duration::from_secs(10));
    std::thread::sleep(Duration::from_millis(300));
    w.pump();
    let paused = *w.cmds.last().unwrap();
    assert!(paused.qd.iter().all(|v| v.abs() < 1e-12) || paused.status == codes::HOLDING);
    assert!(
        off_path(&path2.waypoints, &paused) < 1e-6,
        "paused off the path"
    );
    let (_, _, s_paused) = w.job_state().unwrap();
    // On the plan: its path (0..2) or the approach from the robot's pose at submit that the
    // planner may put in front of it (-1..0; here the robot stood at the end of job 3).
    assert!(
        s_paused > -1.0 && s_paused < 2.0,
        "paused at s = {s_paused}"
    );
    assert_eq!(
        jobs.simple(JobRequestKind::Resume, 4, ANSWER_WAIT)
            .unwrap()
            .result,
        0
    );
    w.after_reply(4, "resume 4", AFTER_START);
    assert_eq!(
        jobs.simple(JobRequestKind::Resume, 4, ANSWER_WAIT)
            .unwrap()
            .result,
        codes::JOB_WRONG_STATE,
        "resume a running job"
    );
    w.until(JobState::Done, Duration::from_secs(60));
    std::thread::sleep(Duration::from_millis(50));
    w.pump();
    let run = &w.cmds[from..];
    let start = run
        .iter()
        .position(|c| at(c, &path2.waypoints[0]))
        .expect("at the start");
    let on_path = run[start..]
        .iter()
        .map(|c| off_path(&path2.waypoints, c))
        .fold(0.0, f64::max);
    assert!(on_path <= 1e-6, "pose off the path by {on_path}");
    assert!(at(w.cmds.last().unwrap(), &path2.waypoints[2]));

    // --- The next part of the milling path from where the robot stands (its first waypoint:
    // φz turned there at rest), started, and aborted: a controlled stop. (The way back from
    // here to the milling path's start fails: docs/faults.md, "path jobs".)
    let (next, _) = milling_part(2, 1);
    let r = jobs.submit(5, &next, PLAN_WAIT).unwrap();
    accepted(&r);
    w.after_reply(5, "submit 5", AFTER_SUBMIT);
    assert_eq!(r.n_segments, 1);
    assert_eq!(
        jobs.simple(JobRequestKind::Start, 5, ANSWER_WAIT)
            .unwrap()
            .result,
        0
    );
    w.until(JobState::Running, Duration::from_secs(60));
    std::thread::sleep(Duration::from_millis(1000));
    assert_eq!(
        jobs.simple(JobRequestKind::Abort, 5, ANSWER_WAIT)
            .unwrap()
            .result,
        0
    );
    w.after_reply(5, "abort 5", AFTER_ABORT);
    w.until(JobState::Aborted, Duration::from_secs(5));
    let t0 = Instant::now();
    loop {
        w.pump();
        let c = w.cmds.last().unwrap();
        if c.qd.iter().all(|v| *v == 0.0) && c.daemon_state == DaemonState::Idle as u32 {
            break;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "no rest after the abort"
        );
        std::thread::sleep(Duration::from_millis(10));
    }

    // Every command of the session inside the limits, on the manifold, without jumps.
    w.check.stats.assert_clean("path jobs");
    d.signal(libc::SIGTERM);
    let exit = d.wait_exit(Duration::from_secs(20));
    assert!(exit.success(), "daemon exit {exit}\n{}", d.stderr_text());
}
