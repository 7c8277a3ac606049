//! The serial-arm nullspace controller on the UR5: the criterion really improves while the task
//! error stays at zero (and a controller without nullspace motion does not pass that check),
//! moving tasks are tracked, all limits hold on every sample, bad setpoints fail cleanly.
//!
//! Task tracking is checked against the forward kinematics (independent of Ψ) and the commanded
//! q̇, q̈ against the analytic Jacobian J_x and J̇_x q̇ (independent of eq. 20's Ψ̇ terms).

use motiongen_control::nullspace::{flags, ControllerParams, StepError, StepStatus, TaskSetpoint};
use motiongen_control::serial_controller::{SerialCommand, SerialNullspaceController};
use motiongen_control::trajectory::{MultipointSCurve, SCurveParams};
use motiongen_kinematics::criteria::cond6;
use motiongen_kinematics::rotation::wrap_angle;
use motiongen_kinematics::serial::SerialModel;
use nalgebra::{Isometry3, Vector3, Vector5, Vector6};

/// UR5 with an angled tool: 0.1 m along the flange axis, tilted 0.5 rad about the flange y-axis.
/// (With the identity tool the tool axis is joint 6's axis and cond(J_x) does not depend on φz,
/// see `bare_ur5_criterion_is_flat_along_the_redundancy`.)
fn ur5_angled_tool() -> SerialModel {
    let mut m = SerialModel::ur5();
    m.tool = Isometry3::new(Vector3::new(0.0, 0.0, 0.1), Vector3::new(0.0, 0.5, 0.0));
    m
}

/// A UR5 configuration whose φz is far from the nearest cond optimum.
fn q_start() -> Vector6<f64> {
    Vector6::new(0.05, -1.3, 1.9, -2.0, -0.4, 1.35)
}

fn task_of(x: &Vector6<f64>) -> Vector5<f64> {
    Vector5::new(x[0], x[1], x[2], x[3], x[4])
}

/// The paper's Sec. 6.1.1 gains (K_P = 1, K_D = 0.5, K_v = 0.8), authors' gradient scaling.
fn params() -> ControllerParams {
    ControllerParams {
        k_p: 1.0,
        k_d: 0.5,
        k_v: 0.8,
        ..Default::default()
    }
}

/// Every per-sample check: task error by Ψ and by the forward kinematics, velocity and
/// acceleration consistent with the task (via J_x, J̇_x q̇), all joint limits.
fn check_sample(m: &SerialModel, sp: &TaskSetpoint, out: &SerialCommand, k: usize) {
    let psi = m.psi(&out.q, &sp.y).amax();
    assert!(psi < 1e-9, "k {k}: |Psi| = {psi:e}");
    let x = m.fk_x(&out.q);
    for i in 0..5 {
        let e = if i < 3 {
            x[i] - sp.y[i]
        } else {
            wrap_angle(x[i] - sp.y[i])
        };
        assert!(e.abs() < 1e-9, "k {k}: fk task error [{i}] = {e:e}");
    }
    assert!(
        wrap_angle(out.x[5] - x[5]).abs() < 1e-9,
        "k {k}: reported phi_z"
    );
    let Ok(jx) = m.jacobian_x(&out.q) else {
        panic!("k {k}: J_x failed")
    };
    let xd = jx * out.qd;
    let Ok(jdq) = m.jdot_x_qdot(&out.q, &out.qd) else {
        panic!("k {k}: Jdot_x failed")
    };
    let xdd = jx * out.qdd + jdq;
    for i in 0..5 {
        assert!((xd[i] - sp.yd[i]).abs() < 1e-9, "k {k}: xd[{i}] {}", xd[i]);
        assert!(
            (xdd[i] - sp.ydd[i]).abs() < 1e-7,
            "k {k}: xdd[{i}] {} vs {}",
            xdd[i],
            sp.ydd[i]
        );
    }
    let l = &m.limits;
    for i in 0..6 {
        assert!(
            out.q[i] >= l.q_min_rad[i] && out.q[i] <= l.q_max_rad[i],
            "k {k}: q[{i}] = {}",
            out.q[i]
        );
        assert!(
            out.qd[i].abs() <= l.qd_max_rad_s[i],
            "k {k}: qd[{i}] = {}",
            out.qd[i]
        );
        assert!(
            out.qdd[i].abs() <= l.qdd_max_rad_s2[i],
            "k {k}: qdd[{i}] = {}",
            out.qdd[i]
        );
    }
}

/// Run a static task at the start pose for `n` samples, checking every sample.
fn run_static(
    m: &SerialModel,
    p: &ControllerParams,
    q0: &Vector6<f64>,
    n: usize,
) -> Vec<StepStatus> {
    let sp = TaskSetpoint::at_rest(task_of(&m.fk_x(q0)));
    let mut c = SerialNullspaceController::new(m, p, q0).expect("controller");
    let mut out = SerialCommand::default();
    (0..n)
        .map(|k| {
            let st = c.step(&sp, &mut out).expect("step");
            check_sample(m, &sp, &out, k);
            st
        })
        .collect()
}

#[test]
fn static_task_lowers_cond_while_task_error_stays_zero() {
    let m = ur5_angled_tool();
    let v = run_static(&m, &params(), &q_start(), 5000);
    let (first, last) = (v[0], v[v.len() - 1]);
    for st in v.iter().step_by(500) {
        println!(
            "h {:8.4}  dh/dphiz {:+.3e}  phi_z {:+.4}  rate {:+.4}  flags {}",
            st.h, st.dh_dphiz, st.phi_z_rad, st.phi_z_rate_rad_s, st.active_limits
        );
    }
    assert!(
        last.h < 0.8 * first.h,
        "cond {} -> {}: not improved",
        first.h,
        last.h
    );
    // It settles at a local optimum: small gradient, at rest.
    assert!(last.dh_dphiz.abs() < 1e-2, "dh/dphiz = {}", last.dh_dphiz);
    assert!(last.phi_z_rate_rad_s.abs() < 1e-3);
    assert!(wrap_angle(last.phi_z_rad - first.phi_z_rad).abs() > 0.1);
    // h decreases (up to the small overshoot of the damped PD) on the way.
    let h_max_after = v[1..].iter().map(|s| s.h).fold(0.0, f64::max);
    assert!(h_max_after <= first.h * (1.0 + 1e-6));
}

#[test]
fn without_nullspace_motion_the_criterion_does_not_change() {
    // The reference for the test above: the same run with the redundancy disabled must fail it.
    let m = ur5_angled_tool();
    let p = ControllerParams {
        redundancy_enabled: false,
        ..params()
    };
    let v = run_static(&m, &p, &q_start(), 2000);
    let (first, last) = (v[0], v[v.len() - 1]);
    assert!(
        (last.h - first.h).abs() < 1e-9 * first.h,
        "{} -> {}",
        first.h,
        last.h
    );
    assert!(
        first.dh_dphiz.abs() > 1.0,
        "the start pose must have a gradient"
    );
}

#[test]
fn bare_ur5_criterion_is_flat_along_the_redundancy() {
    // Identity tool: the self-motion is joint 6 alone; J_geo does not depend on q6 and T(φ) not
    // on φz, so ∂cond/∂φz = 0 in closed form. The controller must see that and stay put.
    let m = SerialModel::ur5();
    for q0 in [
        q_start(),
        Vector6::new(-0.7, -1.1, 1.2, -1.4, -1.4, -1.0),
        Vector6::new(0.9, -2.0, 0.7, -2.0, -2.2, 0.5),
    ] {
        let v = run_static(&m, &params(), &q0, 300);
        for st in &v {
            assert!(st.dh_dphiz.abs() < 1e-6, "dh/dphiz = {}", st.dh_dphiz);
        }
        assert!((v[299].h - cond6(&m.jacobian_x(&q0).expect("J_x"))).abs() < 1e-9 * v[299].h);
    }
}

#[test]
fn joint_limit_potential_pushes_away_from_a_limit() {
    // Joint 5 starts in the outer band of a narrowed range; only the limit gains are active.
    let mut m = ur5_angled_tool();
    let q0 = q_start();
    m.limits.q_min_rad[4] = q0[4] - 0.02;
    m.limits.q_max_rad[4] = q0[4] + 0.78;
    let p = ControllerParams {
        k_p: 0.0,
        k_d: 0.0,
        k_v: 0.8,
        k_p_lim: 1.0,
        k_d_lim: 0.2,
        ..Default::default()
    };
    let v = run_static(&m, &p, &q0, 3000);
    assert!(v[0].h_lim > 0.0);
    assert!(
        v[2999].h_lim < 1e-3 * v[0].h_lim,
        "h_lim {} -> {}",
        v[0].h_lim,
        v[2999].h_lim
    );
}

#[test]
fn position_limit_is_never_crossed_while_the_criterion_pulls_towards_it() {
    // Find which way joint 5 moves when cond is optimised, then put its limit 0.05 rad that way.
    let m0 = ur5_angled_tool();
    let q0 = q_start();
    let sp = TaskSetpoint::at_rest(task_of(&m0.fk_x(&q0)));
    let mut c = SerialNullspaceController::new(&m0, &params(), &q0).expect("controller");
    let mut out = SerialCommand::default();
    let mut h_free = f64::INFINITY;
    for _ in 0..3000 {
        h_free = c.step(&sp, &mut out).expect("step").h;
    }
    let dir = (out.q[4] - q0[4]).signum();
    assert!(
        (out.q[4] - q0[4]).abs() > 0.1,
        "joint 5 must move in the free run"
    );
    let mut m = m0;
    if dir > 0.0 {
        m.limits.q_max_rad[4] = q0[4] + 0.05;
    } else {
        m.limits.q_min_rad[4] = q0[4] - 0.05;
    }
    let v = run_static(&m, &params(), &q0, 3000);
    assert!(v.iter().any(|s| s.active_limits & flags::POS_LIMIT != 0));
    // Still an improvement, but less than without the limit.
    assert!(v[2999].h < v[0].h && v[2999].h > h_free);
}

#[test]
fn off_task_start_is_corrected_on_the_first_sample() {
    let m = ur5_angled_tool();
    let y = task_of(&m.fk_x(&q_start()));
    let q0 = q_start() + Vector6::new(0.03, -0.02, 0.04, 0.02, -0.03, 0.01);
    assert!(m.psi(&q0, &y).amax() > 1e-3);
    let sp = TaskSetpoint::at_rest(y);
    let mut c = SerialNullspaceController::new(&m, &params(), &q0).expect("controller");
    let mut out = SerialCommand::default();
    for k in 0..200 {
        c.step(&sp, &mut out).expect("step");
        check_sample(&m, &sp, &out, k);
    }
}

/// Track `traj(t) -> (y, ẏ, ÿ)` for `n` samples from the start pose, checking every sample.
fn run_moving(
    m: &SerialModel,
    traj: impl Fn(f64) -> TaskSetpoint,
    n: usize,
) -> (Vec<StepStatus>, u32) {
    let p = params();
    let mut c = SerialNullspaceController::new(m, &p, &q_start()).expect("controller");
    let mut out = SerialCommand::default();
    let mut all_flags = 0;
    let v = (0..n)
        .map(|k| {
            let sp = traj(k as f64 * p.dt_s);
            let st = c.step(&sp, &mut out).expect("step");
            check_sample(m, &sp, &out, k);
            all_flags |= st.active_limits;
            st
        })
        .collect();
    (v, all_flags)
}

#[test]
fn moving_task_s_curve_line_is_tracked_within_limits() {
    let m = ur5_angled_tool();
    let y0 = task_of(&m.fk_x(&q_start()));
    let y1 = y0 + Vector5::new(0.04, -0.03, 0.02, 0.1, -0.08);
    let sc = SCurveParams::new(Vector5::new(0.1, 0.1, 0.1, 0.5, 0.5), 0.1, 0.02, 1e-3)
        .and_then(|p| MultipointSCurve::new(&[y0, y1, y0], &p))
        .expect("trajectory");
    println!("S-curve duration {:.3} s", sc.duration_s());
    let n = (sc.duration_s() * 1e3) as usize + 1000;
    let (v, f) = run_moving(
        &m,
        |t| {
            let (y, yd, ydd) = sc.sample(t);
            TaskSetpoint { y, yd, ydd }
        },
        n,
    );
    assert_eq!(f & flags::TASK_INFEASIBLE, 0);
    // The redundancy was used while the task moved.
    assert!(v[n - 1].h < 0.8 * v[0].h, "h {} -> {}", v[0].h, v[n - 1].h);
}

#[test]
fn moving_task_smooth_sine_is_tracked_within_limits() {
    let m = ur5_angled_tool();
    let y0 = task_of(&m.fk_x(&q_start()));
    let a = Vector5::new(0.03, 0.02, -0.02, 0.1, 0.08);
    let w = 2.0 * std::f64::consts::PI * 0.5;
    // y = y0 + a(1 − cos ωt): starts at rest.
    let (v, f) = run_moving(
        &m,
        |t| TaskSetpoint {
            y: y0 + a * (1.0 - (w * t).cos()),
            yd: a * (w * (w * t).sin()),
            ydd: a * (w * w * (w * t).cos()),
        },
        4000,
    );
    assert_eq!(f & flags::TASK_INFEASIBLE, 0);
    assert!(v.iter().all(|s| s.h.is_finite()));
}

#[test]
fn high_gains_are_cut_by_the_limits_without_violating_them() {
    // Reduced velocity and acceleration limits, strong gains.
    let mut m = ur5_angled_tool();
    m.limits.qd_max_rad_s = [0.3; 6];
    m.limits.qdd_max_rad_s2 = [3.0; 6];
    let p = ControllerParams {
        k_p: 20.0,
        k_d: 2.0,
        k_v: 0.1,
        ..Default::default()
    };
    let sp = TaskSetpoint::at_rest(task_of(&m.fk_x(&q_start())));
    let mut c = SerialNullspaceController::new(&m, &p, &q_start()).expect("controller");
    let mut out = SerialCommand::default();
    let mut seen = 0;
    for k in 0..2000 {
        let st = c.step(&sp, &mut out).expect("step");
        check_sample(&m, &sp, &out, k);
        seen |= st.active_limits;
    }
    assert_ne!(
        seen & flags::ACC_LIMIT,
        0,
        "acceleration limit never active"
    );
    assert_ne!(seen & flags::VEL_LIMIT, 0, "velocity limit never active");
}

#[test]
fn non_finite_setpoint_is_rejected_and_state_kept() {
    let m = ur5_angled_tool();
    let y = task_of(&m.fk_x(&q_start()));
    let sp = TaskSetpoint::at_rest(y);
    let mut c = SerialNullspaceController::new(&m, &params(), &q_start()).expect("controller");
    let mut out = SerialCommand::default();
    for _ in 0..50 {
        c.step(&sp, &mut out).expect("step");
    }
    let before = c.clone();
    let out_before = out;
    for bad in [
        TaskSetpoint {
            y: Vector5::new(f64::NAN, y[1], y[2], y[3], y[4]),
            ..sp
        },
        TaskSetpoint {
            yd: Vector5::new(0.0, 0.0, f64::INFINITY, 0.0, 0.0),
            ..sp
        },
        TaskSetpoint {
            ydd: Vector5::new(0.0, 0.0, 0.0, 0.0, f64::NAN),
            ..sp
        },
    ] {
        assert_eq!(c.step(&bad, &mut out), Err(StepError::NonFinite));
    }
    assert_eq!(out, out_before);
    assert_eq!(c.q(), before.q());
    assert_eq!(c.qd(), before.qd());
    assert_eq!(c.steps(), before.steps());
    // The next good step is exactly what it would have been without the bad ones.
    let mut ref_c = before;
    let mut ref_out = SerialCommand::default();
    assert_eq!(c.step(&sp, &mut out), ref_c.step(&sp, &mut ref_out));
    assert_eq!(out, ref_out);
}

#[test]
fn gimbal_lock_setpoint_is_rejected() {
    let m = ur5_angled_tool();
    let mut y = task_of(&m.fk_x(&q_start()));
    y[4] = std::f64::consts::FRAC_PI_2;
    let mut c = SerialNullspaceController::new(&m, &params(), &q_start()).expect("controller");
    let mut out = SerialCommand::default();
    assert_eq!(
        c.step(&TaskSetpoint::at_rest(y), &mut out),
        Err(StepError::GimbalLock)
    );
    assert_eq!(c.steps(), 0);
}

#[test]
fn unreachable_setpoint_fails_in_bounded_time_without_touching_the_state() {
    let m = ur5_angled_tool();
    let mut y = task_of(&m.fk_x(&q_start()));
    y[0] += 5.0; // 5 m away: outside the workspace
    let mut c = SerialNullspaceController::new(&m, &params(), &q_start()).expect("controller");
    let mut out = SerialCommand::default();
    assert!(c.step(&TaskSetpoint::at_rest(y), &mut out).is_err());
    assert_eq!(c.q(), &q_start());
    assert_eq!(out, SerialCommand::default());
}

#[test]
fn constructor_rejects_bad_input() {
    let m = ur5_angled_tool();
    let mut q = q_start();
    q[2] = f64::NAN;
    assert!(SerialNullspaceController::new(&m, &params(), &q).is_err());
    q[2] = 7.0; // outside ±2π
    assert!(SerialNullspaceController::new(&m, &params(), &q).is_err());
    let p = ControllerParams {
        dt_s: 0.0,
        ..params()
    };
    assert!(SerialNullspaceController::new(&m, &p, &q_start()).is_err());
}

#[test]
fn leaves_a_wrist_singularity_with_the_papers_gain_sets() {
    // q5 = 1e-3 rad: joints 4 and 6 almost aligned, cond(J_x) ≈ 9e3. Gains: paper Sec. 6.1.1
    // and both sets of Sec. 6.1.2. Every sample within the limits, task error zero.
    let m = ur5_angled_tool();
    let mut q0 = q_start();
    q0[4] = Q5_NEAR_SINGULAR;
    for (k_v, k_p, k_d) in [(0.8, 1.0, 0.5), (0.03, 0.05, 0.01), (0.2, 0.5, 0.03)] {
        let p = ControllerParams {
            k_p,
            k_d,
            k_v,
            ..Default::default()
        };
        let v = run_static(&m, &p, &q0, 10_000);
        assert!(v[0].h > 9e3, "start cond {}", v[0].h);
        let t_below = v.iter().position(|s| s.h < 100.0);
        println!(
            "K_v {k_v} K_p {k_p} K_d {k_d}: cond {:.3e} -> {:.3} (< 100 after {:?} ms)",
            v[0].h, v[9999].h, t_below
        );
        assert!(
            t_below.is_some_and(|k| k < 3000),
            "cond < 100 at {t_below:?}"
        );
        assert!(v[9999].h < 15.0, "final cond {}", v[9999].h);
        assert!(v
            .iter()
            .all(|s| s.active_limits & flags::TASK_INFEASIBLE == 0));
    }
}

const Q5_NEAR_SINGULAR: f64 = 1e-3;

#[test]
fn analytic_gradient_matches_quotient_and_central_difference() {
    // Random UR5 configurations (angled tool), cond(J_x) < 1e4: ∂h/∂φz from the one SVD and
    // J̇_x(q, J₆) against a (Richardson-extrapolated) central difference of h along J₆ = J_x⁻¹e6 (the tangent of the
    // self-motion per unit φz: the curvature terms cancel in a central difference) and against
    // the quotient once its ½h''Δφz bias is removed; both relative to max(|h'|, h·1/rad).
    use motiongen_control::nullspace::GradientMethod;
    let m = ur5_angled_tool();
    let pa = ControllerParams {
        gradient: GradientMethod::Analytic,
        ..params()
    };
    let pq = ControllerParams {
        gradient: GradientMethod::Quotient,
        ..pa
    };
    let ca = SerialNullspaceController::new(&m, &pa, &q_start()).unwrap();
    let cq = SerialNullspaceController::new(&m, &pq, &q_start()).unwrap();
    let mut seed = 14u64;
    let mut rnd = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    };
    let h_of = |q: &Vector6<f64>| cond6(&m.jacobian_x(q).unwrap());
    let (mut n, mut max_fd, mut max_q, mut max_qb) = (0, 0.0f64, 0.0f64, 0.0f64);
    let mut steep = 0;
    while n < 1000 {
        let q = Vector6::from_fn(|_, _| std::f64::consts::PI * rnd());
        let x = m.fk_x(&q);
        if x[4].cos() < 0.1 {
            continue;
        }
        let Ok(jx) = m.jacobian_x(&q) else { continue };
        if cond6(&jx) >= 1e4 {
            continue;
        }
        let y = task_of(&x);
        let (ha, ga) = ca.criterion_gradient_at(&q, &y).unwrap();
        let (hq, gq) = cq.criterion_gradient_at(&q, &y).unwrap();
        // The same h to rounding: σ₆ from a one-sided Jacobi vs the bidiagonal SVD, each with a
        // relative error of a few ε·σ₁/σ₆ = ε·h.
        assert!((ha - hq).abs() <= 4.0 * f64::EPSILON * ha * ha, "{ha} {hq}");
        let j6 = jx.lu().solve(&Vector6::ith(5, 1.0)).unwrap();
        // Central difference with one Richardson step (the arm comes within ~1e-3 rad of a
        // singularity along phi_z at cond < 1e4, where the plain central difference's own
        // truncation error alone is ~1e-6 of h').
        let d = 1e-6;
        let (hp, hm) = (h_of(&(q + j6 * d)), h_of(&(q - j6 * d)));
        let (hp2, hm2) = (h_of(&(q + j6 * (0.5 * d))), h_of(&(q - j6 * (0.5 * d))));
        let fd = (4.0 * (hp2 - hm2) / d - (hp - hm) / (2.0 * d)) / 3.0;
        let scale = fd.abs().max(ha);
        let e_fd = (ga - fd).abs() / scale;
        assert!(e_fd <= 1e-6, "q {q:?} h {ha} analytic {ga} central {fd}");
        // The quotient: h' + ½h''Δφz + h'''Δφz²/6 + …; with the first-order bias removed the
        // rest is ~(Δφz·h''/h')² of h', asserted where that is below 1e-7 (not within
        // ~3000 Δφz of a singularity), counted otherwise.
        let h2 = (hp - 2.0 * hq + hm) / (d * d);
        let bias = 0.5 * h2 * pa.gradient_step_rad;
        let e_qb = (ga + bias - gq).abs() / scale;
        if (h2 * pa.gradient_step_rad / ga).abs() < 3e-4 {
            assert!(e_qb <= 1e-6, "q {q:?} h {ha} analytic {ga} quotient {gq}");
            max_qb = max_qb.max(e_qb);
        } else {
            steep += 1;
        }
        max_fd = max_fd.max(e_fd);
        max_q = max_q.max((ga - gq).abs() / scale);
        n += 1;
    }
    println!(
        "{n} UR5 configurations (cond < 1e4): max |analytic - central|/scale {max_fd:.2e}, \
         |analytic - quotient|/scale {max_q:.2e}, analytic + ½h''Δφz vs quotient {max_qb:.2e} \
         ({steep} steep configurations not compared with the quotient)"
    );
    assert!(steep < n / 10);
}

/// `motiongen sweep` / `ik` for arms (`analysis::sweep_arm`, `optimize_arm_phi_z`): the sweep
/// follows the seed's IK branch (every sample on the task, joints continuous), its minima are
/// stationary points of h (central difference of an independent IK + SVD), and the φz optimum
/// from a start far from it is the sweep's nearest minimum with the task error zero.
#[test]
fn arm_sweep_and_phi_z_optimum_agree_with_finite_differences() {
    use motiongen_control::analysis::{optimize_arm_phi_z, sweep_arm};
    let m = ur5_angled_tool();
    let q0 = q_start();
    let x0 = m.fk_x(&q0);
    let y = task_of(&x0);
    let sw = sweep_arm(&m, &y, &q0, -180.0, 180.0, 1.0);
    assert_eq!(sw.cond.len(), 361);
    assert!(sw.cond.iter().all(|c| c.is_finite()), "IK failed somewhere");
    for k in 0..361 {
        let q = Vector6::from_row_slice(&sw.joints_rad[k]);
        let x = Vector6::new(y[0], y[1], y[2], y[3], y[4], sw.phi_z_deg[k].to_radians());
        assert!(m.phi(&q, &x).amax() < 1e-11, "sample {k} off the task");
        assert!((cond6(&m.jacobian_x(&q).unwrap()) - sw.cond[k]).abs() < 1e-9 * sw.cond[k]);
        if k > 0 {
            let p = Vector6::from_row_slice(&sw.joints_rad[k - 1]);
            assert!((q - p).amax() < 0.3, "sample {k}: the branch changed");
        }
    }
    assert!(!sw.minima.is_empty());
    // h at φz from the IK seeded with the sweep's nearest sample.
    let h_at = |phi_deg: f64| {
        let k = sw
            .phi_z_deg
            .iter()
            .position(|p| (p - phi_deg).abs() <= 0.5)
            .unwrap();
        let seed = Vector6::from_row_slice(&sw.joints_rad[k]);
        let x = Vector6::new(y[0], y[1], y[2], y[3], y[4], phi_deg.to_radians());
        cond6(&m.ik_seeded(&x, &seed, 30).unwrap().jx)
    };
    for mn in &sw.minima {
        let e = 1e-3;
        let d = (h_at(mn.phi_z_deg + e) - h_at(mn.phi_z_deg - e)) / (2.0 * e);
        assert!(
            d.abs() < 1e-3,
            "minimum at {} deg: dh/dphi {d}",
            mn.phi_z_deg
        );
        assert!((h_at(mn.phi_z_deg) - mn.cond).abs() < 1e-9 * mn.cond);
    }
    let start = x0[5];
    let r = optimize_arm_phi_z(&m, &y, &q0, start, 50).unwrap();
    assert!(r.converged, "{r:?}");
    assert!(r.residual < 1e-12);
    assert!(r.h < cond6(&m.jacobian_x(&q0).unwrap()), "h improved");
    let best = sw
        .minima
        .iter()
        .min_by(|a, b| {
            (a.phi_z_deg.to_radians() - r.x[5])
                .abs()
                .total_cmp(&(b.phi_z_deg.to_radians() - r.x[5]).abs())
        })
        .unwrap();
    assert!(
        (best.phi_z_deg - r.x[5].to_degrees()).abs() < 1e-3 && (best.cond - r.h).abs() < 1e-6,
        "optimum {} deg / {} vs the sweep's minimum {best:?}",
        r.x[5].to_degrees(),
        r.h
    );
    eprintln!(
        "UR5 angled tool: h {:.3} at the start phi_z {:.2} deg -> {:.4} at {:.3} deg in {} iterations",
        cond6(&m.jacobian_x(&q0).unwrap()),
        start.to_degrees(),
        r.h,
        r.x[5].to_degrees(),
        r.iterations
    );
}
