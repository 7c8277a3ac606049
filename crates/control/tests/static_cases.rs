//! Sec. 6.1 static cases: the nullspace controller alone (ẏ = ÿ = 0).

use motiongen_control::nullspace::*;
use motiongen_kinematics::hexapod::HexapodModel;
use nalgebra::Vector5;

const DEG: f64 = std::f64::consts::PI / 180.0;

fn y0() -> Vector5<f64> {
    Vector5::new(0.05, 0.03, 0.6, 30.0 * DEG, -30.0 * DEG)
}

fn run(params: ControllerParams, phi0_deg: f64, seconds: f64) -> Vec<(f64, f64, f64, u32)> {
    let m = HexapodModel::icinco2021();
    let mut c = NullspaceController::new(&m, &params, phi0_deg * DEG).unwrap();
    let sp = TaskSetpoint::at_rest(y0());
    let mut out = JointCommand::default();
    let n = (seconds / params.dt_s).round() as usize;
    let lim = m.joint_limits();
    let mut v = Vec::with_capacity(n);
    for k in 0..n {
        let st = c.step(&sp, &mut out).unwrap();
        for i in 0..36 {
            assert!(
                out.qd[i].abs() <= lim.qd_max[i] * (1.0 + 1e-9),
                "k {k} qd[{i}] = {}",
                out.qd[i]
            );
            assert!(
                out.qdd[i].abs() <= lim.qdd_max[i] * (1.0 + 1e-9),
                "k {k} qdd[{i}] = {}",
                out.qdd[i]
            );
            assert!(out.q[i] >= lim.q_min[i] && out.q[i] <= lim.q_max[i]);
        }
        assert!(m.psi(&out.q, &y0()).amax() < 1e-9);
        v.push((
            k as f64 * params.dt_s,
            st.phi_z_rad / DEG,
            st.h,
            st.active_limits,
        ));
    }
    v
}

fn case1() -> ControllerParams {
    ControllerParams {
        k_p: 1.0,
        k_d: 0.5,
        k_v: 0.8,
        space: NullspaceSpace::Auto {
            cond_threshold: 1e3,
        },
        d_term_start: DTermStart::Zero,
        ..Default::default()
    }
}

#[test]
fn case1_converges_to_local_optimum() {
    let v = run(case1(), 0.0, 10.0);
    for (t, phi, h, _) in v.iter().step_by(250) {
        println!("t {t:.3} phi {phi:.3} h {h:.3}");
    }
    let last = v.last().unwrap();
    assert!((last.1 + 25.0).abs() < 1.5, "final phi {}", last.1);
    assert!((last.2 - 56.08).abs() < 0.1, "final h {}", last.2);
}

#[test]
fn case2_full_joint_space_leaves_singularity() {
    for (kv, kp, kd) in [(0.03, 0.05, 0.01), (0.2, 0.5, 0.03)] {
        let p = ControllerParams {
            k_p: kp,
            k_d: kd,
            k_v: kv,
            space: NullspaceSpace::FullJoint,
            d_term_start: DTermStart::Zero,
            ..Default::default()
        };
        let v = run(p, 33.8, 10.0);
        for (t, phi, h, f) in v.iter().step_by(250) {
            println!("t {t:.3} phi {phi:.3} h {h:.3} flags {f}");
        }
        assert!(v[0].2 > 1e5);
        let t_below = v.iter().find(|s| s.2 < 1000.0).map(|s| s.0).unwrap();
        assert!(t_below < 2.0, "cond < 1000 only at {t_below}");
    }
}

#[test]
fn case1_p_only_oscillates_without_decaying() {
    let p = ControllerParams {
        k_d: 0.0,
        k_v: 0.0,
        ..case1()
    };
    let v = run(p, 0.0, 10.0);
    // Peak-to-peak amplitude of φz in two 3 s windows after the first, velocity-limited swing
    // (the clipped velocity removes energy once; afterwards nothing damps the motion).
    let amp = |a: f64, b: f64| {
        let w: Vec<f64> = v
            .iter()
            .filter(|s| s.0 >= a && s.0 < b)
            .map(|s| s.1)
            .collect();
        let mx = w.iter().cloned().fold(f64::MIN, f64::max);
        let mn = w.iter().cloned().fold(f64::MAX, f64::min);
        mx - mn
    };
    let (a0, a1) = (amp(2.0, 5.0), amp(7.0, 10.0));
    println!("p-only amplitude early {a0:.2} deg, late {a1:.2} deg");
    assert!(a0 > 4.0, "no oscillation: {a0}");
    assert!(a1 > 0.97 * a0, "decays: {a0} -> {a1}");
    // It crosses the optimum again and again (not settling on one side).
    let crossings = v
        .windows(2)
        .filter(|w| (w[0].1 + 24.96).signum() != (w[1].1 + 24.96).signum())
        .count();
    assert!(crossings >= 6, "{crossings} crossings");
}

#[test]
fn actuator_space_is_unusable_at_the_singular_pose() {
    // Sec. 6.1.2: a scheme that needs J_x = (J_x⁻¹)⁻¹ cannot leave a type-II singularity. At
    // the singularity itself (the refined zero of det J_x⁻¹ near 33.8° that the sweep test
    // finds) J_x does not exist: the actuator-space scheme has no nullspace motion to give and
    // stays, while the full-joint-space scheme, which needs only Ψ_q and J̃x⁻¹, leaves. Found
    // on the way (recorded in the notes): at the printed 33.8° (cond 1.8e5) J_x is still
    // computable in double precision, and with one redundant coordinate the actuator-space
    // nullspace motion is the full-joint one rescaled, so there it leaves too.
    let full = ControllerParams {
        k_p: 0.05,
        k_d: 0.01,
        k_v: 0.03,
        space: NullspaceSpace::FullJoint,
        d_term_start: DTermStart::Zero,
        ..Default::default()
    };
    let act = ControllerParams {
        space: NullspaceSpace::Actuator,
        ..full
    };
    let phi_sing = 33.836927885082815;
    let vf = run(full, phi_sing, 2.0);
    let va = run(act, phi_sing, 2.0);
    let min_f = vf.iter().map(|s| s.2).fold(f64::MAX, f64::min);
    let min_a = va.iter().map(|s| s.2).fold(f64::MAX, f64::min);
    let moved_a = va
        .iter()
        .map(|s| (s.1 - phi_sing).abs())
        .fold(0.0, f64::max);
    println!("start cond {:.3e}; min cond within 2 s: full {min_f:.1}, actuator {min_a:.3e} (moved {moved_a:.2e} deg)", vf[0].2);
    assert!(vf[0].2 >= 1e12, "not at the singularity: {}", vf[0].2);
    assert!(min_f < 1000.0);
    assert!(min_a >= 1e6, "actuator space left the singularity: {min_a}");
    assert!(moved_a < 1e-6);
}

#[test]
fn task_acceleration_equals_dense_eq20() {
    // q̈_T = (I − n nᵀ)·a₀ used by the controller equals −Ψ_q^#(Ψ̇_q q̇ + Ψ̇_y ẏ + Ψ_y ÿ)
    // computed densely from the paper's Ψ at random moving states.
    use motiongen_kinematics::hexapod::Vector36;
    use nalgebra::{SMatrix, Vector6};
    let m = HexapodModel::icinco2021();
    let mut seed = 11u64;
    let mut rnd = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    };
    for _ in 0..20 {
        let x = Vector6::new(
            0.05 * rnd(),
            0.05 * rnd(),
            0.65 + 0.1 * rnd(),
            0.4 * rnd(),
            0.4 * rnd(),
            1.0 * rnd(),
        );
        let xd = Vector6::from_fn(|_, _| 0.2 * rnd());
        let ydd = Vector5::from_fn(|_, _| rnd());
        let pose = m.ik(&x).unwrap();
        let jt = m.jtilde_inv(&pose).unwrap();
        let (qd, qdd0) = m.joint_rates(&pose, &xd).unwrap();
        let xdd = Vector6::new(ydd[0], ydd[1], ydd[2], ydd[3], ydd[4], 0.0);
        let a0: Vector36 = jt * xdd + qdd0;
        let j6: Vector36 = jt.column(5).into_owned();
        let qdd_t = a0 - j6 * (j6.dot(&a0) / j6.norm_squared());
        let y = Vector5::new(x[0], x[1], x[2], x[3], x[4]);
        let yd = Vector5::new(xd[0], xd[1], xd[2], xd[3], xd[4]);
        let (pq, py) = m.psi_derivatives(&pose.q, &y);
        let rhs = m.psi_dot_terms(&pose.q, &qd, &y, &yd) + py * ydd;
        let gram: SMatrix<f64, 35, 35> = pq * pq.transpose();
        let dense: Vector36 = -(pq.transpose() * gram.cholesky().unwrap().solve(&rhs));
        assert!(
            (dense - qdd_t).amax() < 1e-7 * (1.0 + dense.amax()),
            "{}",
            (dense - qdd_t).amax()
        );
    }
}

#[test]
fn analytic_gradient_falls_back_to_the_quotient_at_the_singularity() {
    // At the type-II singularity (cond ≥ 1e12: σ₆ is rounding noise, ∂h/∂φz not defined) the
    // analytic setting takes the quotient with its fallbacks: the same h, gradient and step as
    // the authors' setting, and the controller still leaves. Away from it, the two differ (the
    // analytic path is really used) by no more than the quotient's O(Δφz) bias.
    use nalgebra::Vector6;
    let m = HexapodModel::icinco2021();
    let pq = ControllerParams {
        gradient: GradientMethod::Quotient,
        ..case1()
    };
    let pa = ControllerParams {
        gradient: GradientMethod::Analytic,
        ..case1()
    };
    let ca = NullspaceController::new(&m, &pa, 0.0).unwrap();
    let cq = NullspaceController::new(&m, &pq, 0.0).unwrap();
    let x_at = |phi_deg: f64| {
        let y = y0();
        Vector6::new(y[0], y[1], y[2], y[3], y[4], phi_deg * DEG)
    };
    let phi_sing = 33.836927885082815;
    let (ha, ga) = ca.criterion_gradient_at(&x_at(phi_sing)).unwrap();
    let (hq, gq) = cq.criterion_gradient_at(&x_at(phi_sing)).unwrap();
    println!("at the singularity: h {ha:.3e}, dh/dphi_z analytic {ga:.6e} quotient {gq:.6e}");
    assert!(ha >= ANALYTIC_COND_MAX);
    assert_eq!((ha, ga.to_bits()), (hq, gq.to_bits()));
    assert!(ga.is_finite());
    let (mut oa, mut oq) = (JointCommand::default(), JointCommand::default());
    let mut sa = NullspaceController::new(&m, &pa, phi_sing * DEG).unwrap();
    let mut sq = NullspaceController::new(&m, &pq, phi_sing * DEG).unwrap();
    let sp = TaskSetpoint::at_rest(y0());
    assert_eq!(sa.step(&sp, &mut oa), sq.step(&sp, &mut oq));
    assert_eq!(oa, oq);
    // Close to it but below the threshold (cond 1.8e5 at the printed 33.8°) the analytic value
    // is used; it agrees with a central difference to 1e-6 and with the quotient up to its bias.
    for phi in [0.0, -25.0, 33.8, 60.0] {
        let (h, ga) = ca.criterion_gradient_at(&x_at(phi)).unwrap();
        let (_, gq) = cq.criterion_gradient_at(&x_at(phi)).unwrap();
        let d = 1e-7;
        let hc = |p: f64| m.cond_at(&x_at(phi + p / DEG)).unwrap().0;
        let fd = (hc(d) - hc(-d)) / (2.0 * d);
        println!("phi {phi}: h {h:.4} analytic {ga:.9e} central {fd:.9e} quotient {gq:.9e}");
        assert_ne!(ga.to_bits(), gq.to_bits());
        assert!((ga - fd).abs() <= 1e-6 * fd.abs().max(h), "{phi}");
    }
}
