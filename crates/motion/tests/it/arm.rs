//! A 6R arm (the UR5 of `config/robots/ur5_spindle.toml`, loaded from its URDF, with the tilted
//! spindle) in the motion layer: the same modes and the same output invariant as the hexapod,
//! every command checked by an independent statement of it (the arm's own FK residual, not the
//! gate's code), the task error against what was streamed, and the nullspace motion's effect on
//! cond(J_x) against the same path with the redundancy switched off.

use crate::common::DT;
use motiongen_control::nullspace::ControllerParams;
use motiongen_control::trajectory::{MultipointSCurve, SCurveParams};
use motiongen_daemon::JobAction;
use motiongen_daemon::{CycleController, CycleInfo};
use motiongen_ipc::messages::{JointCommand, SetpointMode, TaskSetpoint};
use motiongen_ipc::JobState;
use motiongen_kinematics::config::load_robot;
use motiongen_kinematics::criteria::cond6;
use motiongen_kinematics::serial::SerialModel;
use motiongen_motion::{codes, ArmMotion, JobPlan, JumpPolicy, MotionParams};
use motiongen_planning::{plan_from, PathSpec, PlanOptions, StartJoints};
use nalgebra::{Vector5, Vector6};

const DEG: f64 = std::f64::consts::PI / 180.0;

/// The start joints of `config/motiongen_ur5.toml` (rad): elbow up, tool down and forward.
pub const Q0: [f64; 6] = [0.05, -1.3, 1.9, -2.0, -0.4, 1.35];

/// The UR5 with the spindle, from the robot file the daemon's arm config names.
pub fn arm() -> SerialModel {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config/robots/ur5_spindle.toml"
    );
    *load_robot(std::path::Path::new(path))
        .expect("robot file")
        .model
        .as_serial()
        .expect("arm")
}

/// `config/motiongen_ur5.toml`'s motion parameters.
pub fn arm_params(m: &SerialModel, redundancy: bool) -> MotionParams {
    let (v, w, a, al) = (0.1, 20.0 * DEG, 1.4, 280.0 * DEG);
    MotionParams {
        controller: ControllerParams {
            k_p: 1.0,
            k_d: 0.5,
            k_v: 0.8,
            redundancy_enabled: redundancy,
            ..ControllerParams::default()
        },
        task_v_max: Vector5::new(v, v, v, w, w),
        task_a_max: Vector5::new(a, a, a, al, al),
        task_t_jerk_s: 0.03,
        jump_tolerance: Vector5::new(2e-4, 2e-4, 2e-4, 0.05 * DEG, 0.05 * DEG),
        gimbal_margin_rad: 5.0 * DEG,
        on_jump: JumpPolicy::Reject,
        stream_delay_samples: 0,
        initial_x: m.fk_x(&Vector6::from_row_slice(&Q0)),
    }
}

/// The output invariant for an arm, restated: finite, inside the q, q̇, q̈ limits, on the
/// manifold (|Φ(q, x)|∞ ≤ 1e-9 by the arm's FK), consistent with the previous command.
struct ArmChecker {
    m: SerialModel,
    prev: Option<JointCommand>,
    violations: u64,
    first: Option<String>,
}

impl ArmChecker {
    fn bad(&mut self, what: String) {
        self.violations += 1;
        self.first.get_or_insert(what);
    }

    fn check(&mut self, c: &JointCommand) {
        let l = self.m.limits;
        let tol = 1.0 + 1e-9;
        if c.n_joints != 6 || c.n_actuated != 6 {
            self.bad(format!(
                "n_joints {} n_actuated {}",
                c.n_joints, c.n_actuated
            ));
        }
        for i in 0..6 {
            let ok = c.q[i].is_finite()
                && c.qd[i].is_finite()
                && c.qdd[i].is_finite()
                && c.q[i] >= l.q_min_rad[i]
                && c.q[i] <= l.q_max_rad[i]
                && c.qd[i].abs() <= l.qd_max_rad_s[i] * tol
                && c.qdd[i].abs() <= l.qdd_max_rad_s2[i] * tol
                && c.theta[i] == c.q[i];
            if !ok {
                self.bad(format!("status {}: joint {i} outside a limit", c.status));
            }
        }
        let q = Vector6::from_row_slice(&c.q[..6]);
        let x = Vector6::from_column_slice(&c.x);
        let res = self.m.phi(&q, &x).amax();
        if res.is_nan() || res > 1e-9 {
            self.bad(format!("status {}: residual {res:e}", c.status));
        }
        if let Some(p) = self.prev {
            for i in 0..6 {
                let rp =
                    (c.q[i] - p.q[i] - p.qd[i] * DT).abs() / (0.5 * l.qdd_max_rad_s2[i] * DT * DT);
                let rv = (c.qd[i] - p.qd[i]).abs() / (l.qdd_max_rad_s2[i] * DT);
                if rp > tol || rv > tol {
                    self.bad(format!(
                        "status {}: joint {i} step ratios {rp:.4} / {rv:.4}",
                        c.status
                    ));
                }
            }
        }
        self.prev = Some(*c);
    }
}

struct ArmRig {
    ctl: ArmMotion,
    cmd: JointCommand,
    cycle: u64,
    check: ArmChecker,
}

impl ArmRig {
    fn new(redundancy: bool) -> Self {
        let m = arm();
        let mut ctl = ArmMotion::new_seeded(
            &m,
            &arm_params(&m, redundancy),
            &Vector6::from_row_slice(&Q0),
        )
        .expect("arm motion layer");
        ctl.warm_up();
        Self {
            ctl,
            cmd: JointCommand::EMPTY,
            cycle: 0,
            check: ArmChecker {
                m,
                prev: None,
                violations: 0,
                first: None,
            },
        }
    }

    fn info(&self) -> CycleInfo {
        CycleInfo {
            cycle: self.cycle,
            release_ns: self.cycle * 1_000_000,
            period_ns: 1_000_000,
        }
    }

    fn step(&mut self, sp: Option<&TaskSetpoint>) -> u32 {
        let info = self.info();
        let code = self.ctl.step(sp, &info, &mut self.cmd);
        self.cycle += 1;
        self.check.check(&self.cmd);
        code
    }

    fn stop(&mut self) -> (u32, bool) {
        let info = self.info();
        let s = self.ctl.controlled_stop(&info, &mut self.cmd);
        self.cycle += 1;
        self.check.check(&self.cmd);
        (s.code, s.at_rest)
    }

    fn cond(&self) -> f64 {
        let q = Vector6::from_row_slice(&self.cmd.q[..6]);
        cond6(&self.check.m.jacobian_x(&q).expect("jacobian"))
    }
}

/// The corners of one lap of a 200 mm × 160 mm rectangle around the start pose, the tool tilted
/// by 20° about x, then y, then −x, then −y along the edges, from and back to the start pose.
fn arm_corners(m: &SerialModel) -> Vec<Vector5<f64>> {
    let x0 = m.fk_x(&Vector6::from_row_slice(&Q0));
    let y0 = Vector5::new(x0[0], x0[1], x0[2], x0[3], x0[4]);
    let a = 20.0 * DEG;
    let (dx, dy) = (0.1, 0.08);
    let c = |sx: f64, sy: f64, tx: f64, ty: f64| {
        y0 + Vector5::new(sx * dx, sy * dy, 0.0, tx * a, ty * a)
    };
    vec![
        y0,
        c(-1.0, 1.0, 1.0, 0.0),
        c(1.0, 1.0, 1.0, 0.0),
        c(1.0, 1.0, 0.0, -1.0),
        c(1.0, -1.0, 0.0, -1.0),
        c(1.0, -1.0, -1.0, 0.0),
        c(-1.0, -1.0, -1.0, 0.0),
        c(-1.0, -1.0, 0.0, 1.0),
        c(-1.0, 1.0, 0.0, 1.0),
        y0,
    ]
}

/// [`arm_corners`] at 50 mm/s and 10 °/s, 50 ms acceleration and 20 ms jerk time (the tool
/// tilt changed at rest at the corners).
const ARM_V: (f64, f64, f64, f64) = (0.05, 10.0 * DEG, 0.05, 0.02);

/// The lap as a stream.
pub fn arm_path(m: &SerialModel) -> MultipointSCurve<5> {
    let (v, w, t_acc, t_jerk) = ARM_V;
    let p = SCurveParams::new(Vector5::new(v, v, v, w, w), t_acc, t_jerk, DT)
        .and_then(|p| p.with_dwell_s(DT))
        .expect("parameters");
    MultipointSCurve::new(&arm_corners(m), &p).expect("path")
}

/// The lap as a path job's path.
fn arm_job_path(m: &SerialModel) -> PathSpec {
    let (v, w, t_acc, t_jerk) = ARM_V;
    let waypoints = arm_corners(m);
    PathSpec {
        phi_z_hints_rad: vec![0.0; waypoints.len()],
        waypoints,
        v_max_m_s: v,
        v_max_rad_s: w,
        t_acc_s: t_acc,
        t_jerk_s: t_jerk,
        dt_s: DT,
    }
}

/// Streams the path (one `track` setpoint per cycle) through a fresh rig; returns the rig, the
/// largest |Ψ| of a command against the streamed task, the largest and the mean cond(J_x) and
/// the number of commands whose status was not ok (0) or degraded (20).
fn stream(redundancy: bool) -> (ArmRig, f64, f64, f64, u64) {
    let mut rig = ArmRig::new(redundancy);
    let traj = arm_path(&rig.check.m);
    let n = (traj.duration_s() / DT).ceil() as u64 + 1;
    let (mut task_err, mut cond_max, mut cond_sum, mut not_ok) = (0.0f64, 0.0f64, 0.0, 0u64);
    for k in 0..n {
        let (p, v, a) = traj.sample((k as f64 * DT).min(traj.duration_s()));
        let (y, yd, ydd): ([f64; 5], [f64; 5], [f64; 5]) = (p.into(), v.into(), a.into());
        let sp = TaskSetpoint::new(k + 1, 0, SetpointMode::Track, y, yd, ydd);
        let code = rig.step(Some(&sp));
        if code == codes::OK || code == codes::DEGRADED_SINGULAR {
            let q = Vector6::from_row_slice(&rig.cmd.q[..6]);
            task_err = task_err.max(rig.check.m.psi(&q, &Vector5::from(y)).amax());
        } else {
            if not_ok == 0 {
                eprintln!("redundancy {redundancy}: first status {code} at cycle {k}");
            }
            not_ok += 1;
        }
        let c = rig.cond();
        cond_max = cond_max.max(c);
        cond_sum += c;
    }
    (rig, task_err, cond_max, cond_sum / n as f64, not_ok)
}

#[test]
fn an_arm_tracks_a_stream_inside_the_invariant_and_its_redundancy_lowers_cond() {
    let (rig, err_on, max_on, mean_on, not_ok_on) = stream(true);
    assert_eq!(rig.check.violations, 0, "{:?}", rig.check.first);
    assert_eq!(not_ok_on, 0, "every sample tracked");
    // The arm's nullspace motion runs φz fast enough for its brake to grow past half the
    // budget: the φz stop bound engages (and every sample is still tracked).
    let st = rig.ctl.brake_stats();
    assert!(st.phi_z_bound_engaged > 0, "{st:?}");
    eprintln!("UR5 stream: {st:?}");
    assert!(err_on <= 1e-9, "task error {err_on:e}");
    // The stream ends at rest at the start pose.
    let traj = arm_path(&rig.check.m);
    let end: [f64; 5] = traj.sample(traj.duration_s()).0.into();
    let ty = rig.ctl.task_y();
    assert!((0..5).all(|i| (ty[i] - end[i]).abs() < 1e-12), "{ty:?}");
    // With φz held the same path may need more than the joints can give (then a sample is
    // approached only partly, status 33): the invariant holds all the same.
    let (rig_off, err_off, max_off, mean_off, not_ok_off) = stream(false);
    assert_eq!(rig_off.check.violations, 0, "{:?}", rig_off.check.first);
    assert!(
        err_off <= 1e-9,
        "task error {err_off:e} on the tracked samples"
    );
    eprintln!(
        "UR5 spindle path: cond max {max_on:.2} / mean {mean_on:.2} with the nullspace motion, \
         {max_off:.2} / {mean_off:.2} with phi_z held ({not_ok_off} samples not tracked \
         exactly); final phi_z {:.2} deg",
        rig.ctl.phi_z_rad() / DEG
    );
    assert!(
        mean_on < 0.9 * mean_off && max_on < max_off,
        "the nullspace motion must lower cond: mean {mean_on} vs {mean_off}, max {max_on} vs {max_off}"
    );
}

#[test]
fn an_arm_approaches_a_target_holds_it_and_stops_at_rest() {
    let mut rig = ArmRig::new(true);
    let x0 = rig.check.m.fk_x(&Vector6::from_row_slice(&Q0));
    let goal = [
        x0[0] + 0.12,
        x0[1] - 0.08,
        x0[2] + 0.05,
        x0[3] + 0.2,
        x0[4] - 0.1,
    ];
    let sp = TaskSetpoint::new(1, 0, SetpointMode::Target, goal, [0.0; 5], [0.0; 5]);
    let mut reached = None;
    for k in 0..20_000u64 {
        // An approach the gate refuses is stopped and restarted slower (status 11 in that
        // cycle, `slowed_retries`); only a refused goal ends it.
        let code = rig.step(Some(&sp));
        assert_ne!(code, codes::REJECT_WORKSPACE, "cycle {k}: goal refused");
        if code == codes::TARGET_REACHED {
            reached = Some(k);
            break;
        }
    }
    let k = reached.expect("the target was not reached in 20 s");
    assert!(k < 8_000, "approach took {k} cycles");
    let ty = rig.ctl.task_y();
    assert!(
        (0..5).all(|i| (ty[i] - goal[i]).abs() < 1e-12),
        "{ty:?} vs {goal:?}"
    );
    // A new goal, then a stop from motion: rest within the limits.
    let g2 = [x0[0], x0[1], x0[2], x0[3], x0[4]];
    let sp2 = TaskSetpoint::new(2, 0, SetpointMode::Target, g2, [0.0; 5], [0.0; 5]);
    for _ in 0..600 {
        rig.step(Some(&sp2));
    }
    assert!(rig.cmd.qd[..6].iter().any(|v| v.abs() > 1e-3), "moving");
    let mut at_rest = false;
    for _ in 0..5_000 {
        let (_, r) = rig.stop();
        if r {
            at_rest = true;
            break;
        }
    }
    assert!(at_rest, "the controlled stop did not reach rest");
    assert!(rig.cmd.qd[..6].iter().all(|v| *v == 0.0));
    assert_eq!(rig.check.violations, 0, "{:?}", rig.check.first);
}

#[test]
fn an_arm_refuses_unreachable_and_bad_setpoints_without_an_unsafe_command() {
    let mut rig = ArmRig::new(true);
    let x0 = rig.check.m.fk_x(&Vector6::from_row_slice(&Q0));
    // 3 m away: outside the UR5's reach.
    let far = [x0[0] + 3.0, x0[1], x0[2], x0[3], x0[4]];
    let sp = TaskSetpoint::new(1, 0, SetpointMode::Target, far, [0.0; 5], [0.0; 5]);
    let code = rig.step(Some(&sp));
    assert_eq!(code, codes::REJECT_WORKSPACE);
    // Not finite.
    let nan = [f64::NAN, x0[1], x0[2], x0[3], x0[4]];
    let sp = TaskSetpoint::new(2, 0, SetpointMode::Track, nan, [0.0; 5], [0.0; 5]);
    let code = rig.step(Some(&sp));
    assert_eq!(code, codes::REJECT_NON_FINITE);
    // A stream that starts 50 mm away from the task: refused (7), a controlled stop (at rest
    // already).
    let jump = [x0[0] + 0.05, x0[1], x0[2], x0[3], x0[4]];
    let sp = TaskSetpoint::new(3, 0, SetpointMode::Track, jump, [0.0; 5], [0.0; 5]);
    let code = rig.step(Some(&sp));
    assert_eq!(code, codes::REJECT_STREAM_START);
    for _ in 0..100 {
        rig.step(None);
    }
    assert_eq!(rig.check.violations, 0, "{:?}", rig.check.first);
    let q = rig.cmd.q[..6].to_vec();
    assert!(
        q.iter().zip(Q0).all(|(a, b)| (a - b).abs() < 0.5),
        "the arm stayed near its start: {q:?}"
    );
}

/// Path jobs on the arm: the lap planned from the start joints (the daemon's job options) with
/// the start φz fixed at the robot's and with it free (the motion layer turns φz at rest at the
/// first pose first), loaded and run through the motion layer as the loop runs it; every
/// command checked by the arm's invariant, the pose against the waypoints' polyline itself.
#[test]
fn an_arm_runs_planned_jobs_on_its_path_inside_the_invariant() {
    let m = arm();
    let path = arm_job_path(&m);
    let q0 = Vector6::from_row_slice(&Q0);
    let st = StartJoints {
        q: q0,
        phi_z_rad: m.fk_x(&q0)[5],
    };
    let opts = PlanOptions {
        limit_margin: 0.9,
        ..PlanOptions::default()
    };
    for (name, start) in [("fixed", Some(st.phi_z_rad)), ("free", None)] {
        let p = plan_from(&m, &path, start, Some(&st), &opts).expect("the lap plans");
        assert_eq!(p.limit_violations, 0, "{name}");
        let mut rig = ArmRig::new(true);
        let plan = Box::new(JobPlan {
            plan: p.clone(),
            from_current_pose: true,
            approach_segment: false,
        });
        let load = rig.ctl.job(JobAction::Load { job_id: 3, plan });
        assert_eq!(load.result, 0);
        assert_eq!(rig.ctl.job(JobAction::Start { job_id: 3 }).result, 0);
        let (mut cond_max, mut off, mut cycles, mut approach) = (0.0f64, 0.0f64, 0u64, 0u64);
        let limit = (p.duration_s / DT) as u64 + 20_000;
        loop {
            let code = rig.step(None);
            assert!(
                !(1..=11).contains(&code),
                "{name}: cycle {cycles}: status {code}"
            );
            let pr = rig.ctl.job_progress();
            match pr.state {
                JobState::Approaching => approach += 1,
                JobState::Running | JobState::Done => {
                    off = off.max(crate::job::off_path(&path, &rig.ctl.task_y()));
                    cond_max = cond_max.max(rig.cond());
                }
                _ => {}
            }
            cycles += 1;
            if !pr.state.is_active() {
                assert_eq!((pr.state, pr.result), (JobState::Done, 0), "{name}");
                break;
            }
            assert!(cycles < limit, "{name}: the job did not end: {pr:?}");
        }
        eprintln!(
            "UR5 job ({name} start phi_z): plan {:.2} s, start phi_z {:.1} deg, max cond {:.2} \
             (commanded {cond_max:.2}), {approach} approach cycles, off the path {off:.1e}",
            p.duration_s,
            p.start_phi_z_rad / DEG,
            p.max_cond
        );
        assert_eq!(rig.check.violations, 0, "{name}: {:?}", rig.check.first);
        assert!(off < 1e-9, "{name}: off the path by {off:e}");
        let end = path.waypoints[path.waypoints.len() - 1];
        assert!((rig.ctl.task_y() - end).amax() < 1e-12, "{name}");
        // The local layer follows the plan's φz*: the commanded cond is the planned one.
        assert!(
            cond_max <= 1.02 * p.max_cond,
            "{name}: commanded cond {cond_max} vs plan {}",
            p.max_cond
        );
    }
}

/// A job whose start φz is half a turn from the arm's: the φz route at the first pose (36
/// samples of 5°, checked ≤ `ROUTE_SAMPLES_PER_CYCLE` per cycle while the task holds the pose,
/// the IK continued along it) is found, φz turned there at rest, and the path started at φz*(0)
/// (mod 2π); every command inside the arm's invariant.
#[test]
fn an_arm_job_turns_half_a_turn_at_its_first_pose_before_the_path() {
    let m = arm();
    let mut path = arm_job_path(&m);
    path.waypoints.truncate(2);
    path.phi_z_hints_rad.truncate(2);
    let q0 = Vector6::from_row_slice(&Q0);
    let phi0 = m.fk_x(&q0)[5];
    let st = StartJoints {
        q: q0,
        phi_z_rad: phi0,
    };
    let start = phi0 + std::f64::consts::PI;
    let start = start.sin().atan2(start.cos());
    let opts = PlanOptions {
        limit_margin: 0.9,
        ..PlanOptions::default()
    };
    let p = plan_from(&m, &path, Some(start), Some(&st), &opts).expect("plans");
    assert_eq!(p.limit_violations, 0);
    let mut rig = ArmRig::new(true);
    let plan = Box::new(JobPlan {
        plan: p.clone(),
        from_current_pose: false,
        approach_segment: false,
    });
    assert_eq!(rig.ctl.job(JobAction::Load { job_id: 5, plan }).result, 0);
    assert_eq!(rig.ctl.job(JobAction::Start { job_id: 5 }).result, 0);
    let mut cycles = 0u64;
    while rig.ctl.job_progress().state == JobState::Approaching {
        let code = rig.step(None);
        assert!(!(1..=11).contains(&code), "cycle {cycles}: status {code}");
        cycles += 1;
        assert!(cycles < 20_000, "no start: {:?}", rig.ctl.job_progress());
    }
    assert_eq!(rig.ctl.job_progress().state, JobState::Running);
    let d = rig.ctl.phi_z_rad() - p.start_phi_z_rad;
    let off = (d.sin().atan2(d.cos())).abs();
    assert!(off < 1e-3, "phi_z at the start {off} rad from phi_z*(0)");
    eprintln!(
        "half-turn job start: {cycles} cycles from phi_z {:.1} deg to {:.1} deg",
        phi0.to_degrees(),
        rig.ctl.phi_z_rad().to_degrees()
    );
    assert_eq!(rig.check.violations, 0, "{:?}", rig.check.first);
}
