//! The planner on a 6R arm: the UR5 with the tilted spindle of `config/robots/ur5_spindle.toml`,
//! from the start joints of `config/motiongen_ur5.toml`, one lap of the daemon's UR5 rectangle
//! (`motiongen demo --robot ur5`: the tool tilted 30° to a side along each edge). Checked
//! independently of the planner's seed map: the plan replayed by a sequential IK from the
//! start joints (each sample solved from the one before, as the daemon's motion layer does)
//! stays on the predicted branch, inside every limit, with the planned cond; and the plan's
//! cond against the same path with φz held at its start value.

use super::repo;
use motiongen_kinematics::config::load_robot;
use motiongen_kinematics::criteria::cond6;
use motiongen_kinematics::pointing::PointingModel;
use motiongen_kinematics::serial::SerialModel;
use motiongen_planning::{plan, plan_from, PathSpec, Plan, PlanError, PlanOptions, StartJoints};
use nalgebra::{Vector5, Vector6};

const DEG: f64 = std::f64::consts::PI / 180.0;
/// `config/motiongen_ur5.toml`'s `[initial] joints_deg`, rad.
const Q0: [f64; 6] = [0.05, -1.3, 1.9, -2.0, -0.4, 1.35];

fn arm() -> SerialModel {
    *load_robot(&repo("config/robots/ur5_spindle.toml"))
        .expect("robot file")
        .model
        .as_serial()
        .expect("an arm")
}

/// The start pose, the rectangle's first corner and one lap (x0 ± 125 mm, y0 ± 100 mm, tilt
/// 30° about x, −y, −x, y edge by edge), 50 mm/s, 10 °/s, 100 ms acceleration, 50 ms jerk.
fn lap(m: &SerialModel) -> PathSpec {
    let x0 = m.fk_x(&Vector6::from(Q0));
    let y0 = Vector5::new(x0[0], x0[1], x0[2], x0[3], x0[4]);
    let a = 30.0 * DEG;
    let c = |sx: f64, sy: f64, tx: f64, ty: f64| {
        y0 + Vector5::new(sx * 0.125, sy * 0.1, 0.0, tx * a, ty * a)
    };
    let waypoints = vec![
        y0,
        c(-1.0, 1.0, 1.0, 0.0),
        c(1.0, 1.0, 1.0, 0.0),
        c(1.0, 1.0, 0.0, -1.0),
        c(1.0, -1.0, 0.0, -1.0),
        c(1.0, -1.0, -1.0, 0.0),
        c(-1.0, -1.0, -1.0, 0.0),
        c(-1.0, -1.0, 0.0, 1.0),
        c(-1.0, 1.0, 0.0, 1.0),
        c(-1.0, 1.0, 1.0, 0.0),
    ];
    let n = waypoints.len();
    PathSpec {
        waypoints,
        phi_z_hints_rad: vec![0.0; n],
        v_max_m_s: 0.05,
        v_max_rad_s: 10.0 * DEG,
        t_acc_s: 0.1,
        t_jerk_s: 0.05,
        dt_s: 1e-3,
    }
}

/// The daemon's job options (10 % headroom on every q̇, q̈ limit).
fn job_options() -> PlanOptions {
    PlanOptions {
        limit_margin: 0.9,
        ..PlanOptions::default()
    }
}

fn start(m: &SerialModel) -> StartJoints<6> {
    StartJoints {
        q: Vector6::from(Q0),
        phi_z_rad: m.fk_x(&Vector6::from(Q0))[5],
    }
}

/// Sequential IK along `samples` (y, φz of each) from Q0: (max cond, samples off the branch or
/// unsolved, samples with a joint outside its position limit, worst |Δq| between samples, rad).
fn replay(m: &SerialModel, xs: impl Iterator<Item = Vector6<f64>>) -> (f64, usize, usize, f64) {
    let mut q = Vector6::from(Q0);
    let (mut max_cond, mut lost, mut outside, mut max_dq) = (0.0f64, 0, 0, 0.0f64);
    for x in xs {
        match m.ik_seeded(&x, &q, 20) {
            Ok(p) if SerialModel::same_branch(&p.q, &q) => {
                max_dq = max_dq.max((p.q - q).amax());
                q = p.q;
                max_cond = max_cond.max(cond6(&p.jx));
                outside += usize::from(!m.q_inside_limits(&p.q));
            }
            _ => lost += 1,
        }
    }
    (max_cond, lost, outside, max_dq)
}

fn x_of(y: &[f64; 5], phi: f64) -> Vector6<f64> {
    Vector6::new(y[0], y[1], y[2], y[3], y[4], phi)
}

#[test]
fn an_arm_path_is_planned_on_its_branch_inside_every_limit() {
    let m = arm();
    let path = lap(&m);
    let st = start(&m);
    let p: Plan = plan_from(&m, &path, Some(st.phi_z_rad), Some(&st), &job_options())
        .expect("the UR5 lap plans");
    eprintln!(
        "UR5 lap: {:.2} s (unstretched {:.2} s), max cond {:.2}, max limit ratio {:.3}, {} \
         violations, {} rounds, planned in {:.2} s (map {:.2} s), stretch {:?}",
        p.duration_s,
        p.unscaled_duration_s,
        p.max_cond,
        p.max_limit_ratio,
        p.limit_violations,
        p.rounds,
        p.planning_time_s,
        p.map_time_s,
        p.stretch
    );
    assert_eq!(p.limit_violations, 0);
    assert!(p.max_limit_ratio <= 1.0, "{}", p.max_limit_ratio);
    assert!((p.start_phi_z_rad - st.phi_z_rad).abs() < 1e-12);

    // The daemon's way: each sample's IK from the last one's joints, from Q0.
    let (cond_max, lost, outside, max_dq) =
        replay(&m, p.samples.iter().map(|s| x_of(&s.y, s.phi_z)));
    eprintln!("replayed: max cond {cond_max:.2}, {lost} lost, {outside} outside, max |dq| {max_dq:.2e} rad");
    assert_eq!((lost, outside), (0, 0));
    assert!(max_dq < 0.01, "a branch jump between samples: {max_dq} rad");
    assert!(
        (cond_max - p.max_cond).abs() <= 1e-6 * p.max_cond,
        "planned {} vs replayed {}",
        p.max_cond,
        cond_max
    );
    // Sample by sample: the plan's cond is the replay's (the same branch everywhere).
    let mut q = Vector6::from(Q0);
    for s in &p.samples {
        let pose = m.ik_seeded(&x_of(&s.y, s.phi_z), &q, 20).expect("solves");
        q = pose.q;
        let c = cond6(&pose.jx);
        assert!(
            (c - s.cond).abs() <= 1e-6 * c,
            "t {}: {} vs {}",
            s.t_s,
            c,
            s.cond
        );
    }

    // The same timing with φz held at its start value: the plan's worst cond is lower.
    let (held_max, held_lost, held_outside, _) =
        replay(&m, p.samples.iter().map(|s| x_of(&s.y, st.phi_z_rad)));
    eprintln!("phi_z held: max cond {held_max:.2}, {held_lost} lost, {held_outside} outside");
    assert!(
        held_lost > 0 || held_outside > 0 || p.max_cond < held_max,
        "planned {} vs held {}",
        p.max_cond,
        held_max
    );
}

#[test]
fn an_arm_is_not_planned_without_its_joints() {
    let m = arm();
    let path = lap(&m);
    let opts = PlanOptions {
        columns: 40,
        ..job_options()
    };
    let no = |r: Result<Plan, PlanError>| r.map(|_| ()).unwrap_err();
    assert_eq!(no(plan(&m, &path, None, &opts)), PlanError::NoStartJoints);
    let mut st = start(&m);
    st.q[2] = f64::NAN;
    assert_eq!(
        no(plan_from(&m, &path, None, Some(&st), &opts)),
        PlanError::NoStartJoints
    );
    // Joints of another pose (the base turned 2.5 rad): the IK from them does not reach the
    // first pose within a radian of each joint.
    let mut other = start(&m);
    other.q[0] += 2.5;
    assert_eq!(
        no(plan_from(&m, &path, None, Some(&other), &opts)),
        PlanError::NoStartJoints
    );
    // A waypoint out of reach (2 m away).
    let mut far = path.clone();
    far.waypoints[3][0] += 2.0;
    assert_eq!(
        no(plan_from(&m, &far, None, Some(&start(&m)), &opts)),
        PlanError::UnreachableWaypoint
    );
}
