//! Position-level IK with nullspace optimisation (paper eq. 6) on the Sec. 6.1 hexapod pose and
//! on the UR5. Every optimisation test also checks, independently of the optimiser, that the
//! criterion really went down while the task residual stayed at zero (STYLE.md 7): Ψ and h are
//! recomputed here from the returned and observed q with the kinematics crate.

use motiongen_control::pose_opt::*;
use motiongen_kinematics::hexapod::{HexapodModel, Vector36};
use motiongen_kinematics::serial::SerialModel;
use nalgebra::{Isometry3, Vector3, Vector5, Vector6};

const DEG: f64 = std::f64::consts::PI / 180.0;
const TASK_RES: f64 = 1e-12;

fn y_sec61() -> Vector5<f64> {
    Vector5::new(0.05, 0.03, 0.6, 30.0 * DEG, -30.0 * DEG)
}

fn x_of(y: &Vector5<f64>, phi_z: f64) -> Vector6<f64> {
    Vector6::new(y[0], y[1], y[2], y[3], y[4], phi_z)
}

fn hex_cond(m: &HexapodModel, y: &Vector5<f64>, phi_z: f64) -> f64 {
    m.cond_at(&x_of(y, phi_z))
        .map(|r| r.0)
        .unwrap_or(f64::INFINITY)
}

fn wrap(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    a - t * ((a + 0.5 * t) / t).floor()
}

/// Small deterministic generator (xorshift64*), no external crate.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let v = self.0.wrapping_mul(0x2545_f491_4f6c_dd1d);
        (v >> 11) as f64 / (1u64 << 53) as f64
    }
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
}

/// What the observer saw: (φz, h, ‖Ψ‖∞ recomputed here, h recomputed here).
type Trace = Vec<(f64, f64, f64, f64)>;

/// Run one hexapod method from φz0 and check the invariants every run must meet: the task
/// residual of the final and of every accepted q (recomputed) < 1e-12, h strictly decreasing
/// along accepted steps and equal to an independent evaluation, h_final < h_start.
fn run_hex(
    opt: &mut HexapodPoseOptimizer,
    y: &Vector5<f64>,
    phi0: f64,
    method: Method,
) -> (PoseResult<36>, Trace, f64) {
    let m = *opt.model();
    let q0 = m.ik(&x_of(y, phi0)).expect("IK at start").q;
    let h_start = hex_cond(&m, y, phi0);
    let mut trace = Trace::new();
    let r = opt
        .optimize_observed(y, &q0, method, &mut |it: &PoseIterate<36>| {
            let res = m.psi(&it.q, y).amax();
            let phi = m.pose_from_q(&it.q)[5];
            trace.push((it.phi_z_rad, it.h, res, hex_cond(&m, y, phi)));
        })
        .expect("optimisation");
    check_hex_result(&m, y, &r, h_start, method);
    for w in trace.windows(2) {
        assert!(
            w[1].1 < w[0].1,
            "{method:?}: h rose along accepted steps: {w:?}"
        );
    }
    for (phi, h, res, h_ind) in &trace {
        assert!(
            *res < TASK_RES,
            "{method:?}: iterate off the manifold: {res:e}"
        );
        assert!(
            (h - h_ind).abs() <= 1e-9 * h_ind,
            "{method:?}: reported h {h} vs independent {h_ind} at phi {phi}"
        );
    }
    (r, trace, h_start)
}

fn check_hex_result(m: &HexapodModel, y: &Vector5<f64>, r: &PoseResult<36>, h0: f64, k: Method) {
    let res = m.psi(&r.q, y).amax();
    assert!(res < TASK_RES, "{k:?}: final residual {res:e}");
    assert!(
        r.residual < TASK_RES && r.max_residual < TASK_RES,
        "{k:?}: {r:?}"
    );
    // x and q describe the same pose, and h belongs to it.
    let xq = m.pose_from_q(&r.q);
    assert!(
        (xq - r.x).map(wrap).amax() < 1e-10,
        "{k:?}: x {} vs q {}",
        r.x,
        xq
    );
    let h_ind = hex_cond(m, y, r.x[5]);
    assert!(
        (r.h - h_ind).abs() <= 1e-9 * h_ind,
        "{k:?}: h {} vs {h_ind}",
        r.h
    );
    assert!(r.h < h0, "{k:?}: criterion not lowered: {} -> {}", h0, r.h);
    assert!(r.converged, "{k:?}: not converged: {r:?}");
}

fn report(tag: &str, k: Method, h0: f64, r: &PoseResult<36>) {
    println!(
        "{tag} {k:?}: h {h0:.4} -> {:.6}, phi_z {:.4} deg, iterations {}, steps {}+{} rejected, \
         evaluations {}, residual {:.1e}",
        r.h,
        r.x[5] / DEG,
        r.iterations,
        r.accepted_steps,
        r.rejected_steps,
        r.evaluations,
        r.max_residual
    );
}

const METHODS: [Method; 3] = [Method::Newton, Method::NewtonGeneral, Method::Search];

#[test]
fn sec61_from_phi_z_0_all_methods_reach_the_local_minimum_56_08() {
    let m = HexapodModel::icinco2021();
    let y = y_sec61();
    let mut opt = HexapodPoseOptimizer::new(&m, &PoseOptParams::default()).expect("params");
    // Independent reference: a 0.01° sweep of cond_at around the paper's optimum.
    let (mut phi_ref, mut h_ref) = (0.0, f64::INFINITY);
    for i in 0..=2000 {
        let phi = (-35.0 + 0.01 * i as f64) * DEG;
        let h = hex_cond(&m, &y, phi);
        if h < h_ref {
            (phi_ref, h_ref) = (phi, h);
        }
    }
    let mut phis = Vec::new();
    for k in METHODS {
        let (r, trace, h0) = run_hex(&mut opt, &y, 0.0, k);
        report("phi_z0=0", k, h0, &r);
        assert_eq!(
            format!("{h0:.1}"),
            "107.5",
            "start criterion (paper: 107.5)"
        );
        assert_eq!(format!("{:.2}", r.h), "56.08", "{k:?}: optimum h {}", r.h);
        assert!(
            (r.x[5] / DEG + 25.0).abs() < 0.5,
            "{k:?}: phi_z {}",
            r.x[5] / DEG
        );
        assert!(
            (r.x[5] - phi_ref).abs() < 0.02 * DEG,
            "{k:?}: vs sweep {}",
            phi_ref / DEG
        );
        assert!(
            r.h <= h_ref * (1.0 + 1e-9),
            "{k:?}: h {} above sweep min {h_ref}",
            r.h
        );
        if k != Method::Search {
            assert!(r.accepted_steps >= 5 && trace.len() == r.accepted_steps as usize + 1);
            // |Δφz| ≤ 2° per accepted step (the step bound), up to the manifold correction.
            for w in trace.windows(2) {
                assert!(
                    wrap(w[1].0 - w[0].0).abs() <= 2.0 * DEG * 1.01,
                    "step {w:?}"
                );
            }
        }
        phis.push(r.x[5]);
    }
    for a in &phis {
        for b in &phis {
            assert!((a - b).abs() < 0.5 * DEG, "methods disagree: {phis:?}");
        }
    }
    // The per-joint scheme costs n_q + 1 evaluations per gradient, the φz quotient 2.
    let rn = opt.optimize(&y, &m.ik(&x_of(&y, 0.0)).expect("ik").q, Method::Newton);
    let rg = opt.optimize(
        &y,
        &m.ik(&x_of(&y, 0.0)).expect("ik").q,
        Method::NewtonGeneral,
    );
    let (rn, rg) = (rn.expect("newton"), rg.expect("general"));
    assert!(
        rg.evaluations > 10 * rn.evaluations,
        "{} vs {}",
        rg.evaluations,
        rn.evaluations
    );
}

#[test]
fn sec61_from_the_singular_start_each_method_moves_out_to_a_regular_optimum() {
    let m = HexapodModel::icinco2021();
    let y = y_sec61();
    let mut opt = HexapodPoseOptimizer::new(&m, &PoseOptParams::default()).expect("params");
    let phi0 = 33.8 * DEG;
    let h0 = hex_cond(&m, &y, phi0);
    assert!(
        h0 > 1.7e5 && h0 < 1.9e5,
        "cond at 33.8 deg = {h0} (paper: 1.8e5)"
    );
    let mut phis = Vec::new();
    for k in METHODS {
        let (r, _, h_start) = run_hex(&mut opt, &y, phi0, k);
        report("phi_z0=33.8", k, h_start, &r);
        assert!(r.h < 100.0, "{k:?}: still near-singular: {}", r.h);
        // A local minimum: the independent sweep ±0.5° around it finds nothing lower.
        for i in -50..=50 {
            let h = hex_cond(&m, &y, r.x[5] + 0.01 * i as f64 * DEG);
            assert!(h >= r.h * (1.0 - 1e-9), "{k:?}: not a local minimum");
        }
        phis.push(r.x[5]);
    }
    for a in &phis {
        for b in &phis {
            assert!((a - b).abs() < 0.5 * DEG, "methods disagree: {phis:?}");
        }
    }
}

#[test]
fn newton_corrects_a_start_off_the_manifold_first() {
    let m = HexapodModel::icinco2021();
    let y = y_sec61();
    let mut opt = HexapodPoseOptimizer::new(&m, &PoseOptParams::default()).expect("params");
    let mut q0 = m.ik(&x_of(&y, 0.0)).expect("ik").q;
    let mut rng = Rng(7);
    for i in 0..36 {
        q0[i] += rng.uniform(-2e-3, 2e-3);
    }
    assert!(m.psi(&q0, &y).amax() > 1e-4);
    for k in [Method::Newton, Method::NewtonGeneral] {
        let r = opt.optimize(&y, &q0, k).expect("optimisation");
        assert!(r.converged && r.max_residual < TASK_RES, "{k:?}: {r:?}");
        assert!(m.psi(&r.q, &y).amax() < TASK_RES);
        assert_eq!(format!("{:.2}", r.h), "56.08", "{k:?}");
    }
}

/// Random configurations on the hexapod's manifold, away from singularities.
fn hex_samples(n: usize) -> Vec<(Vector5<f64>, Vector36)> {
    let m = HexapodModel::icinco2021();
    let mut rng = Rng(0x5eed);
    let mut out = Vec::new();
    while out.len() < n {
        let y = Vector5::new(
            rng.uniform(-0.1, 0.1),
            rng.uniform(-0.1, 0.1),
            rng.uniform(0.5, 0.8),
            rng.uniform(-35.0, 35.0) * DEG,
            rng.uniform(-35.0, 35.0) * DEG,
        );
        let phi = rng.uniform(-90.0, 90.0) * DEG;
        let Ok(pose) = m.ik(&x_of(&y, phi)) else {
            continue;
        };
        if hex_cond(&m, &y, phi) > 300.0 {
            continue;
        }
        out.push((y, pose.q));
    }
    out
}

#[test]
fn eq15_hexapod_projected_gradients_agree() {
    let m = HexapodModel::icinco2021();
    let mut opt = HexapodPoseOptimizer::new(&m, &PoseOptParams::default()).expect("params");
    let mut worst = 0.0f64;
    for (y, q) in hex_samples(40) {
        let a = opt
            .projected_gradient(&y, &q, GradientScheme::PerJoint)
            .expect("per-joint");
        let b = opt
            .projected_gradient(&y, &q, GradientScheme::PhiZQuotient)
            .expect("phi_z");
        assert_eq!((a.evaluations, b.evaluations), (37, 2));
        // Independent ∂h/∂φz: central difference of cond_at along φz. The forward quotient
        // with Δφz = 1e-6 is off by about Δφz·|h''|/2, h'' from the same three points.
        let phi = m.pose_from_q(&q)[5];
        let d = 1e-4;
        let (hp, h0, hm) = (
            hex_cond(&m, &y, phi + d),
            hex_cond(&m, &y, phi),
            hex_cond(&m, &y, phi - d),
        );
        let dh_ref = (hp - hm) / (2.0 * d);
        let tol = 2.0 * 0.5e-6 * ((hp - 2.0 * h0 + hm) / (d * d)).abs() + 1e-6 * a.h;
        assert!(
            (b.dh_dphi_z - dh_ref).abs() < tol,
            "{} {dh_ref} {tol}",
            b.dh_dphi_z
        );
        // Independent N·h_qᵀ: central per-joint differences of cond_of_q, projected with
        // N = n·nᵀ (n = J̃₆/‖J̃₆‖, DESIGN.md §2; not the optimiser's dense N). The optimiser's
        // forward quotient (Δq = 1e-6) is off by Δq·|∂²h/∂q_i²|/2 per joint.
        let pose = m.ik(&m.pose_from_q(&q)).expect("ik");
        let j6 = m.jtilde_inv_phiz(&pose).expect("J6");
        let nvec = j6 / j6.norm();
        let (mut g_ref, mut g_err) = (Vector36::zeros(), Vector36::zeros());
        let dq = 1e-4;
        let hq = m.cond_of_q(&q);
        for i in 0..36 {
            let mut qp = q;
            qp[i] += dq;
            let mut qm = q;
            qm[i] -= dq;
            let (fp, fm) = (m.cond_of_q(&qp), m.cond_of_q(&qm));
            g_ref[i] = (fp - fm) / (2.0 * dq);
            g_err[i] = 0.5e-6 * ((fp - 2.0 * hq + fm) / (dq * dq)).abs();
        }
        let ng_ref = nvec * nvec.dot(&g_ref);
        let bound = nvec.abs() * nvec.abs().dot(&g_err);
        for k in 0..36 {
            let tol_k = 2.0 * bound[k] + 1e-6 * ng_ref.amax();
            assert!(
                (a.n_g[k] - ng_ref[k]).abs() < tol_k,
                "per-joint N h_q [{k}]"
            );
        }
        // N·h_qᵀ = N·h*_qᵀ (eq. 15, first part) to the accuracy of the forward quotients ...
        let err = (a.n_g - b.n_g).amax() / a.n_g.amax();
        worst = worst.max(err);
        assert!(err < 1e-3, "N h_q vs N h*_q: rel. error {err:e}");
        // ... while h*_q ≠ h_q (second part): the difference lies in the range of Ψ_qᵀ.
        assert!((a.g - b.g).amax() > 1e-2 * a.g.amax(), "h_q == h*_q?");
    }
    println!("eq. 15 hexapod: worst relative difference {worst:.2e}");
}

/// The UR5 with an angled, offset spindle: with the bare flange the tool axis is joint 6's
/// axis, the redundancy is q6 alone and cond(J_x) does not change along it (see the test below).
fn ur5_with_tool() -> SerialModel {
    let mut m = SerialModel::ur5();
    m.tool = Isometry3::new(
        Vector3::new(0.0, 0.05, 0.15),
        Vector3::new(30.0 * DEG, 0.0, 0.0),
    );
    m
}

fn task_of(x: &Vector6<f64>) -> Vector5<f64> {
    Vector5::new(x[0], x[1], x[2], x[3], x[4])
}

fn ur5_cond(m: &SerialModel, q: &Vector6<f64>) -> f64 {
    let j = m.jacobian_x(q).expect("J_x");
    motiongen_kinematics::criteria::cond6(&j)
}

#[test]
fn eq15_serial_projected_gradients_agree() {
    let m = ur5_with_tool();
    let mut opt = SerialPoseOptimizer::new(&m, &PoseOptParams::default()).expect("params");
    let mut rng = Rng(42);
    let (mut n, mut worst) = (0, 0.0f64);
    while n < 40 {
        let q = Vector6::from_fn(|_, _| rng.uniform(-3.0, 3.0));
        let x = m.fk_x(&q);
        if x[4].cos() < 0.2 || ur5_cond(&m, &q) > 200.0 {
            continue;
        }
        let y = task_of(&x);
        let a = opt
            .projected_gradient(&y, &q, GradientScheme::PerJoint)
            .expect("per-joint");
        let b = opt
            .projected_gradient(&y, &q, GradientScheme::PhiZQuotient)
            .expect("phi_z");
        assert_eq!((a.evaluations, b.evaluations), (7, 2));
        let norm = a.n_g.amax().max(1e-3 * a.h);
        let err = (a.n_g - b.n_g).amax() / norm;
        worst = worst.max(err);
        assert!(err < 1e-4, "N h_q vs N h*_q: rel. error {err:e} at {q}");
        assert!((a.g - b.g).amax() > 1e-2 * a.g.amax(), "h_q == h*_q?");
        n += 1;
    }
    println!("eq. 15 UR5: worst relative difference {worst:.2e}");
}

#[test]
fn bare_ur5_criterion_is_invariant_along_the_redundancy() {
    let m = SerialModel::ur5();
    let mut opt = SerialPoseOptimizer::new(&m, &PoseOptParams::default()).expect("params");
    let q0 = Vector6::new(0.3, -1.2, 1.5, -0.8, 1.2, 0.4);
    let y = task_of(&m.fk_x(&q0));
    let g = opt
        .projected_gradient(&y, &q0, GradientScheme::PerJoint)
        .expect("gradient");
    assert!(
        g.dh_dphi_z.abs() < 1e-6 * g.h,
        "dh/dphi_z = {}",
        g.dh_dphi_z
    );
    // The optimiser says so at once and does not wander.
    let r = opt.optimize(&y, &q0, Method::Newton).expect("newton");
    assert!(
        r.converged && r.accepted_steps == 0 && r.rejected_steps == 0,
        "{r:?}"
    );
}

#[test]
fn ur5_newton_with_both_gradient_schemes_lowers_the_condition_number() {
    let m = ur5_with_tool();
    let mut opt = SerialPoseOptimizer::new(&m, &PoseOptParams::default()).expect("params");
    for q0 in [
        Vector6::new(0.0, -1.0, 1.0, 0.5, 0.5, 0.0),
        Vector6::new(1.0, -2.0, 2.0, -1.5, -1.0, 2.0),
    ] {
        let y = task_of(&m.fk_x(&q0));
        let h0 = ur5_cond(&m, &q0);
        let mut phis = Vec::new();
        for k in [Method::Newton, Method::NewtonGeneral] {
            let mut trace: Vec<(f64, f64, f64)> = Vec::new();
            let r = opt
                .optimize_observed(&y, &q0, k, &mut |it: &PoseIterate<6>| {
                    trace.push((it.h, m.psi(&it.q, &y).amax(), ur5_cond(&m, &it.q)));
                })
                .expect("optimisation");
            println!(
                "UR5 {k:?}: cond {h0:.4} -> {:.6}, phi_z {:.3} -> {:.3} deg, iterations {}, \
                 steps {}+{} rejected, evaluations {}, residual {:.1e}",
                r.h,
                m.fk_x(&q0)[5] / DEG,
                r.x[5] / DEG,
                r.iterations,
                r.accepted_steps,
                r.rejected_steps,
                r.evaluations,
                r.max_residual
            );
            assert!(r.converged, "{k:?}: {r:?}");
            assert!(m.psi(&r.q, &y).amax() < TASK_RES && r.max_residual < TASK_RES);
            let h_ind = ur5_cond(&m, &r.q);
            assert!((r.h - h_ind).abs() <= 1e-9 * h_ind);
            assert!(r.h < 0.95 * h0, "{k:?}: cond {h0} -> {}", r.h);
            for w in trace.windows(2) {
                assert!(w[1].0 < w[0].0, "{k:?}: h rose: {w:?}");
            }
            for (h, res, h_i) in &trace {
                assert!(*res < TASK_RES && (h - h_i).abs() <= 1e-9 * h_i);
            }
            // The tool axis did not move: same task, only φz changed.
            let xf = m.fk_x(&r.q);
            assert!((task_of(&xf) - y).amax() < 1e-12);
            phis.push(r.x[5]);
        }
        assert!(
            (phis[0] - phis[1]).abs() < 0.5 * DEG,
            "schemes disagree: {phis:?}"
        );
    }
}

#[test]
fn caps_and_errors() {
    let m = HexapodModel::icinco2021();
    let y = y_sec61();
    let q0 = m.ik(&x_of(&y, 0.0)).expect("ik").q;
    let capped = PoseOptParams {
        max_iterations: 3,
        ..Default::default()
    };
    let mut opt = HexapodPoseOptimizer::new(&m, &capped).expect("params");
    for k in METHODS {
        let r = opt.optimize(&y, &q0, k).expect("capped run");
        assert!(!r.converged, "{k:?} converged within 3 iterations?");
        assert!(
            r.h < hex_cond(&m, &y, 0.0) && r.residual < TASK_RES,
            "{k:?}: {r:?}"
        );
    }
    let mut nan = q0;
    nan[4] = f64::NAN;
    assert_eq!(
        opt.optimize(&y, &nan, Method::Newton),
        Err(PoseOptError::NonFinite)
    );
    let mut y_lock = y;
    y_lock[4] = 90.0 * DEG;
    assert_eq!(
        opt.optimize(&y_lock, &q0, Method::Search),
        Err(PoseOptError::GimbalLock)
    );
    let bad = PoseOptParams {
        max_step_rad: 0.0,
        ..Default::default()
    };
    assert_eq!(
        HexapodPoseOptimizer::new(&m, &bad).err(),
        Some(PoseOptError::InvalidParams)
    );
    let s = SerialModel::ur5();
    let mut sopt = SerialPoseOptimizer::new(&s, &PoseOptParams::default()).expect("params");
    let qs = Vector6::new(0.3, -1.2, 1.5, -0.8, 1.2, 0.4);
    assert_eq!(
        sopt.optimize(&task_of(&s.fk_x(&qs)), &qs, Method::Search),
        Err(PoseOptError::MethodUnsupported)
    );
    assert_ne!(
        PoseOptError::NonFinite.code(),
        PoseOptError::MethodUnsupported.code()
    );
}
