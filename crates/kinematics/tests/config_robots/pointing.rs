//! `PointingModel` (crate::pointing) checked independently of its implementation: the 6R arm's
//! seeded Newton IK against FK (accuracy, iteration count, branch), its J̃x⁻¹ and velocity
//! product against finite differences of the IK along a path, the criterion matrix's φz
//! derivative and the gradient of h against central differences, and its residual, branch,
//! limit and check rules; for the hexapod, that the trait delegates to the closed-form model.
//!
//! The arm is the UR5 with an angled tool (0.1 m along the flange axis, tilted 0.5 rad about the
//! flange y-axis): with the identity tool the tool axis is joint 6's and cond(J_x) does not
//! depend on φz.

use std::f64::consts::PI;

use motiongen_kinematics::criteria::{cond6, cond6_with_derivative};
use motiongen_kinematics::hexapod::{HexapodModel, NQ};
use motiongen_kinematics::pointing::{ArmPose, PointingModel};
use motiongen_kinematics::rotation::wrap_angle;
use motiongen_kinematics::serial::SerialModel;
use motiongen_kinematics::KinError;
use nalgebra::{Isometry3, Matrix6, SVector, Vector3, Vector6};

type Arm = SerialModel;
type Hex = HexapodModel;

/// Tiny LCG (Knuth's MMIX constants), top 53 bits: deterministic samples.
struct Lcg(u64);

impl Lcg {
    fn unit(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Uniform in [lo, hi).
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
    /// Each component uniform in [−s, s).
    fn vec<const N: usize>(&mut self, s: f64) -> SVector<f64, N> {
        SVector::<f64, N>::from_fn(|_, _| self.range(-s, s))
    }
}

/// UR5 with a tool whose axis is not joint 6's axis.
fn ur5_angled_tool() -> SerialModel {
    let mut m = SerialModel::ur5();
    m.tool = Isometry3::new(Vector3::new(0.0, 0.0, 0.1), Vector3::new(0.0, 0.5, 0.0));
    m
}

fn cond_jx(m: &SerialModel, q: &Vector6<f64>) -> f64 {
    m.jacobian_x(q).map_or(f64::INFINITY, |j| cond6(&j))
}

/// A random q in [−π, π)⁶ (inside the ±2π limits) with cond(J_x) ≤ `cond_max` and the Cardan
/// angles of its FK pose away from gimbal lock (|cos φy| ≥ 0.1); and its FK pose.
fn regular_sample(m: &SerialModel, rng: &mut Lcg, cond_max: f64) -> (Vector6<f64>, Vector6<f64>) {
    loop {
        let q = rng.vec::<6>(PI);
        let x = m.fk_x(&q);
        if x[4].cos() >= 0.1 && cond_jx(m, &q) <= cond_max {
            return (q, x);
        }
    }
}

/// The UR5's three singularities are well away: elbow (|sin q3| ≥ 0.2), wrist (|sin q5| ≥ 0.2)
/// and shoulder (the point on joint 5's axis at least 0.15 m from the plane of joint 1's axis
/// it is offset from by d2 + d3 + d4). cond(J_x) alone (mixed units) does not say this: at
/// cond ≈ 100 another IK branch can be a few tenths of a radian away.
fn away_from_singularities(m: &SerialModel, q: &Vector6<f64>) -> bool {
    let p = m.joint_frames(q).point_m[4];
    let lateral = m.d_m[1] + m.d_m[2] + m.d_m[3];
    let shoulder = (p.x * p.x + p.y * p.y - lateral * lateral).max(0.0).sqrt();
    q[2].sin().abs() >= 0.2 && q[4].sin().abs() >= 0.2 && shoulder >= 0.15
}

/// [`regular_sample`] that is also [`away_from_singularities`].
fn far_sample(m: &SerialModel, rng: &mut Lcg, cond_max: f64) -> (Vector6<f64>, Vector6<f64>) {
    loop {
        let (q, x) = regular_sample(m, rng, cond_max);
        if away_from_singularities(m, &q) {
            return (q, x);
        }
    }
}

fn ik(m: &SerialModel, x: &Vector6<f64>, seed: &Vector6<f64>) -> ArmPose {
    <Arm as PointingModel<6>>::ik_near(m, x, seed)
        .unwrap_or_else(|e| panic!("IK of {x:?} from {seed:?}: {e}"))
}

/// Pose difference with the angles wrapped.
fn x_diff(a: &Vector6<f64>, b: &Vector6<f64>) -> f64 {
    let d = a - b;
    (0..6)
        .map(|i| if i < 3 { d[i] } else { wrap_angle(d[i]) }.abs())
        .fold(0.0, f64::max)
}

fn e6(s: f64) -> Vector6<f64> {
    Vector6::new(0.0, 0.0, 0.0, 0.0, 0.0, s)
}

// ----------------------------------------------------------------------------------------------
// 6R arm
// ----------------------------------------------------------------------------------------------

#[test]
fn arm_ik_seeded_returns_the_fk_pose() {
    let m = ur5_angled_tool();
    let mut rng = Lcg(1);
    let (mut worst_q, mut worst_r) = (0.0f64, 0.0f64);
    let (mut n_far, mut n_near, mut n_other) = (0, 0, 0);
    while n_far < 200 {
        let (q, x) = regular_sample(&m, &mut rng, 1e4);
        // One 1 ms step of motion away (1e-4 rad per joint): back to q within 3 Newton
        // iterations, at any cond(J_x) ≤ 1e4.
        let seed = q + rng.vec::<6>(1e-4);
        let p3 = m
            .ik_seeded(&x, &seed, 3)
            .unwrap_or_else(|e| panic!("q {q:?}: 3 iterations from 1e-4 rad: {e}"));
        assert!((p3.q - q).amax() <= 1e-9, "q {q:?}: {:?}", p3.q - q);
        assert!(<Arm as PointingModel<6>>::residual_amax(&m, &p3.q, &x) <= 1e-12);
        // A seed up to 0.05 rad per joint away.
        let seed = q + rng.vec::<6>(0.05);
        let res = <Arm as PointingModel<6>>::ik_near(&m, &x, &seed);
        if !away_from_singularities(&m, &q) {
            // Near a singularity another branch may be closer than Newton's basin: whatever
            // the IK returns is a solution of x (counted when it is not q).
            n_near += 1;
            match res {
                Ok(p) => {
                    assert!(<Arm as PointingModel<6>>::residual_amax(&m, &p.q, &x) <= 1e-12);
                    assert!(x_diff(&m.fk_x(&p.q), &x) <= 1e-10);
                    n_other += usize::from((p.q - q).amax() > 1e-9);
                }
                Err(_) => n_other += 1,
            }
            continue;
        }
        n_far += 1;
        let p = res.unwrap_or_else(|e| panic!("IK of {x:?} from {seed:?}: {e}"));
        let dq = (p.q - q).amax();
        let r = <Arm as PointingModel<6>>::residual_amax(&m, &p.q, &x);
        assert!(dq <= 1e-9, "q {q:?}: |q_ik − q| = {dq:e}");
        assert!(r <= 1e-12, "q {q:?}: residual {r:e}");
        (worst_q, worst_r) = (worst_q.max(dq), worst_r.max(r));
        // The pose carries what the IK was asked and what it found.
        assert_eq!(<Arm as PointingModel<6>>::pose_x(&p), &x);
        assert_eq!(<Arm as PointingModel<6>>::pose_q(&p), &p.q);
        assert_eq!(p.jx, m.jacobian_x(&p.q).unwrap());
    }
    eprintln!(
        "IK: worst |q − q_fk| {worst_q:e}, worst residual {worst_r:e}; near a singularity \
         {n_other} of {n_near} seeds 0.05 rad away ended elsewhere"
    );
}

/// `max_iter` counts Newton iterations: 0 takes none (the seed itself must already be a
/// solution), 1 takes one.
#[test]
fn arm_ik_max_iter_counts_newton_steps() {
    let m = ur5_angled_tool();
    let mut rng = Lcg(11);
    for _ in 0..50 {
        let (q, x) = regular_sample(&m, &mut rng, 1e3);
        // The exact solution as the seed: accepted without a step.
        let p0 = m.ik_seeded(&x, &q, 0).expect("exact seed, no step");
        assert_eq!(p0.q, q);
        // A seed 1e-7 rad off: one Newton step lands at ~1e-14, zero steps leave it at 1e-7.
        let seed = q + rng.vec::<6>(1e-7);
        assert_eq!(
            m.ik_seeded(&x, &seed, 0).map(|p| p.q),
            Err(KinError::NoConvergence),
            "q {q:?}: max_iter = 0 must not step"
        );
        let p1 = m.ik_seeded(&x, &seed, 1).expect("one step from 1e-7 rad");
        assert!((p1.q - q).amax() <= 1e-9);
    }
}

/// Elbow flip of the UR5 (joints 2, 3, 4 parallel, link lengths |a2|, |a3|): q3' = −q3,
/// q2' = q2 + 2ψ with ψ = atan2(|a3| sin q3, |a2| + |a3| cos q3), q4' = q4 + 2q3 − 2ψ (so that
/// q2 + q3 + q4 is kept); the same FK. Angles wrapped into (−π, π].
fn elbow_flip(m: &SerialModel, q: &Vector6<f64>) -> Vector6<f64> {
    let (a2, a3) = (m.a_m[1].abs(), m.a_m[2].abs());
    let psi = (a3 * q[2].sin()).atan2(a2 + a3 * q[2].cos());
    let mut f = *q;
    f[1] = wrap_angle(q[1] + 2.0 * psi);
    f[2] = -q[2];
    f[3] = wrap_angle(q[3] + 2.0 * q[2] - 2.0 * psi);
    f
}

#[test]
fn arm_ik_stays_on_the_seed_branch() {
    let m = ur5_angled_tool();
    let mut rng = Lcg(2);
    let mut n = 0;
    while n < 100 {
        let (q, x) = far_sample(&m, &mut rng, 1e4);
        if q[2].abs() < 0.6 {
            continue; // the two elbow branches must be well apart
        }
        let qf = elbow_flip(&m, &q);
        if cond_jx(&m, &qf) > 1e4 || !away_from_singularities(&m, &qf) {
            continue;
        }
        n += 1;
        // The other branch has the same FK (an independent check of the flip) and is another
        // branch by the rule.
        let xf = m.fk_x(&qf);
        assert!(x_diff(&xf, &x) <= 1e-10, "flip FK: {:?}", xf - x);
        assert!(!<Arm as PointingModel<6>>::same_branch(&qf, &q));
        // From a seed on either branch, the IK stays on it.
        for (want, what) in [(q, "seed branch"), (qf, "flipped branch")] {
            let seed = want + rng.vec::<6>(0.05);
            let p = ik(&m, &x, &seed);
            assert!(
                (p.q - want).amax() <= 1e-9,
                "{what}: q {q:?}: got {:?}, want {want:?}",
                p.q
            );
            assert!((p.q - seed).amax() <= 0.06);
            assert!(<Arm as PointingModel<6>>::same_branch(&p.q, &seed));
            assert!(x_diff(&m.fk_x(&p.q), &x) <= 1e-10);
        }
        // And the two solutions differ: the elbow joint has the other sign.
        let pa = ik(&m, &x, &q);
        let pb = ik(&m, &x, &qf);
        assert!((pa.q[2] - pb.q[2]).abs() >= 1.2);
        assert!(pa.q[2] * pb.q[2] < 0.0);
    }
}

#[test]
fn arm_joint_rates_match_finite_differences() {
    let m = ur5_angled_tool();
    let mut rng = Lcg(3);
    let (mut e1, mut e2) = (0.0f64, 0.0f64);
    for _ in 0..100 {
        let (q, x) = far_sample(&m, &mut rng, 1e3);
        let xd = rng.vec::<6>(1.0);
        let xdd = rng.vec::<6>(1.0);
        let p = ik(&m, &x, &q);
        let r = <Arm as PointingModel<6>>::joint_rates(&m, &p, &xd).unwrap();
        assert_eq!(r.qd, r.jtilde_inv * xd);
        // q̇ against the central difference of q(x + h·ẋ).
        let h = 1e-6;
        let q_at = |x: Vector6<f64>| ik(&m, &x, &q).q;
        let qd_fd = (q_at(x + xd * h) - q_at(x - xd * h)) / (2.0 * h);
        let err = (r.qd - qd_fd).amax() / r.qd.amax();
        assert!(err <= 1e-6, "q {q:?}: qd {:?} fd {qd_fd:?}", r.qd);
        e1 = e1.max(err);
        // q̈ = J̃x⁻¹ẍ + J̃̇x⁻¹ẋ against the second central difference along
        // x(t) = x + ẋt + ½ẍt², h = 1e-4 with one Richardson step (h/2): at |q̇| ~ 10 rad/s
        // per unit ẋ the plain difference's h²·q⁗/12 alone is ~1e-5 of q̈ (it falls by 4 per
        // halving of h).
        let path = |t: f64| x + xd * t + xdd * (0.5 * t * t);
        let d2 = |h: f64| (q_at(path(h)) - p.q * 2.0 + q_at(path(-h))) / (h * h);
        let qdd_fd = (d2(0.5e-4) * 4.0 - d2(1e-4)) / 3.0;
        let qdd = r.jtilde_inv * xdd + r.qdd_vp;
        let err = (qdd - qdd_fd).amax() / qdd.amax().max(r.qd.amax());
        assert!(err <= 1e-5, "q {q:?}: qdd {qdd:?} fd {qdd_fd:?}");
        e2 = e2.max(err);
        // J̃x⁻¹ alone, and it is the inverse of J_x.
        let ji = <Arm as PointingModel<6>>::jtilde_inv_of(&m, &p).unwrap();
        assert!((ji - r.jtilde_inv).amax() <= 1e-12 * ji.amax());
        assert!((r.jtilde_inv * p.jx - Matrix6::identity()).amax() <= 1e-9);
    }
    eprintln!("joint rates: worst relative error qd {e1:e}, qdd {e2:e}");
}

#[test]
fn arm_criterion_derivative_matches_finite_differences() {
    let m = ur5_angled_tool();
    let mut rng = Lcg(4);
    let (mut n, mut skipped) = (0, 0);
    let (mut e_dm, mut e_dh) = (0.0f64, 0.0f64);
    while n < 200 {
        let (q, x) = far_sample(&m, &mut rng, 1e3);
        let p = ik(&m, &x, &q);
        let jm = <Arm as PointingModel<6>>::criterion_matrix(&m, &p);
        assert_eq!(jm, p.jx);
        let dm = <Arm as PointingModel<6>>::criterion_matrix_dphiz(&m, &p);
        // The step's form, given ∂q/∂φz = J_x⁻¹e6: the same matrix.
        let j6 = p.jx.lu().solve(&e6(1.0)).unwrap();
        let dm_given = <Arm as PointingModel<6>>::criterion_matrix_dphiz_given(&m, &p, &j6);
        assert_eq!(dm_given, dm);
        // ∂J_x/∂φz (y held) against the central difference of J_x(IK(x ± h·e6)).
        let h = 1e-6;
        let (pp, pm) = (ik(&m, &(x + e6(h)), &q), ik(&m, &(x - e6(h)), &q));
        let dm_fd = (<Arm as PointingModel<6>>::criterion_matrix(&m, &pp)
            - <Arm as PointingModel<6>>::criterion_matrix(&m, &pm))
            / (2.0 * h);
        let err = (dm - dm_fd).amax() / dm.amax().max(jm.amax());
        assert!(err <= 1e-6, "q {q:?}: dJ/dφz {dm:?} fd {dm_fd:?}");
        e_dm = e_dm.max(err);
        // h = cond(J_x) and ∂h/∂φz from the one SVD, against criterion_near.
        let (hc, dh) = cond6_with_derivative(&jm, &dm);
        let h0 = <Arm as PointingModel<6>>::criterion_near(&m, &x, &q).unwrap();
        assert!((hc - h0).abs() <= 1e-12 * h0, "h {hc} vs {h0}");
        assert!((h0 - cond6(&p.jx)).abs() <= 1e-12 * h0);
        let Some(dh) = dh else {
            skipped += 1; // repeated extreme singular value: no derivative
            continue;
        };
        let fd = (<Arm as PointingModel<6>>::criterion_near(&m, &(x + e6(h)), &q).unwrap()
            - <Arm as PointingModel<6>>::criterion_near(&m, &(x - e6(h)), &q).unwrap())
            / (2.0 * h);
        let err = (dh - fd).abs() / dh.abs().max(h0);
        assert!(err <= 1e-5, "q {q:?}: h {h0} dh/dφz {dh} fd {fd}");
        e_dh = e_dh.max(err);
        n += 1;
    }
    assert!(skipped <= 10, "{skipped} samples without a derivative");
    eprintln!("criterion: worst relative error dJ/dφz {e_dm:e}, dh/dφz {e_dh:e}");
}

#[test]
fn arm_residual_and_branch_rules() {
    let m = ur5_angled_tool();
    let mut rng = Lcg(5);
    for _ in 0..50 {
        let (q, x) = regular_sample(&m, &mut rng, 1e4);
        // Residual: 0 at the FK pose; a joint turned by 0.1 rad turns the tool by 0.1 rad.
        let r0 = <Arm as PointingModel<6>>::residual_amax(&m, &q, &x);
        assert!(r0 <= 1e-13, "{r0:e}");
        for i in 0..6 {
            let qp = q + Vector6::ith(i, 0.1);
            let r = <Arm as PointingModel<6>>::residual_amax(&m, &qp, &x);
            assert!(r > 1e-3, "joint {i}: residual {r:e}");
            // Branch rule: small changes keep the branch, a 1.5 rad change of any joint does not.
            assert!(<Arm as PointingModel<6>>::same_branch(&qp, &q));
            let qf = q + Vector6::ith(i, 1.5);
            assert!(!<Arm as PointingModel<6>>::same_branch(&qf, &q));
            assert!(!<Arm as PointingModel<6>>::same_branch(&q, &qf));
        }
        assert!(<Arm as PointingModel<6>>::same_branch(&q, &q));
        assert!(<Arm as PointingModel<6>>::same_branch(
            &(q + Vector6::repeat(0.1)),
            &q
        ));
    }
    // Joint layout.
    assert_eq!(<Arm as PointingModel<6>>::ACTUATED, [0, 1, 2, 3, 4, 5]);
    assert_eq!(<Arm as PointingModel<6>>::KIND, "6R arm");
    for i in 0..6 {
        assert!(!<Arm as PointingModel<6>>::is_prismatic(i));
        assert!(!<Arm as PointingModel<6>>::is_euler_middle(i));
    }
    // Limits.
    let l = <Arm as PointingModel<6>>::limits_of(&m);
    assert_eq!(l.q_min, m.limits.q_min_rad);
    assert_eq!(l.q_max, m.limits.q_max_rad);
    assert_eq!(l.qd_max, m.limits.qd_max_rad_s);
    assert_eq!(l.qdd_max, m.limits.qdd_max_rad_s2);
    // Model check.
    assert_eq!(<Arm as PointingModel<6>>::check(&m), Ok(()));
    assert_eq!(
        <Arm as PointingModel<6>>::check(&SerialModel::ur5()),
        Ok(())
    );
    let bad = |f: &dyn Fn(&mut SerialModel)| {
        let mut b = m;
        f(&mut b);
        <Arm as PointingModel<6>>::check(&b)
    };
    assert!(bad(&|b| b.limits.q_min_rad[2] = b.limits.q_max_rad[2]).is_err());
    assert!(bad(&|b| b.limits.q_min_rad[0] = 7.0).is_err());
    assert!(bad(&|b| b.limits.q_max_rad[5] = f64::NAN).is_err());
    assert!(bad(&|b| b.limits.qd_max_rad_s[4] = 0.0).is_err());
    assert!(bad(&|b| b.limits.qd_max_rad_s[1] = -1.0).is_err());
    assert!(bad(&|b| b.limits.qdd_max_rad_s2[3] = f64::INFINITY).is_err());
    assert!(bad(&|b| b.limits.qdd_max_rad_s2[0] = f64::NAN).is_err());
    // Workspace check: inside at an FK pose from a nearby seed; outside once a joint of the IK
    // solution is beyond a (tightened) limit, or when the pose is out of reach.
    let mut rng = Lcg(55);
    for _ in 0..50 {
        let (q, x) = far_sample(&m, &mut rng, 1e3);
        let seed = q + rng.vec::<6>(0.02);
        assert!(<Arm as PointingModel<6>>::inside_at(&m, &x, &seed));
        for i in 0..6 {
            let mut t = m;
            t.limits.q_min_rad[i] = q[i] - 0.3;
            t.limits.q_max_rad[i] = q[i] + 0.3;
            assert!(<Arm as PointingModel<6>>::inside_at(&t, &x, &seed));
            t.limits.q_max_rad[i] = q[i] - 0.1;
            assert!(!<Arm as PointingModel<6>>::inside_at(&t, &x, &seed), "{i}");
            t.limits.q_min_rad[i] = q[i] + 0.1;
            t.limits.q_max_rad[i] = q[i] + 0.3;
            assert!(!<Arm as PointingModel<6>>::inside_at(&t, &x, &seed), "{i}");
        }
        let far = x + Vector6::new(3.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        assert!(!<Arm as PointingModel<6>>::inside_at(&m, &far, &seed));
    }
}

#[test]
fn arm_non_finite_inputs_are_refused() {
    let m = ur5_angled_tool();
    let mut rng = Lcg(6);
    let (q, x) = regular_sample(&m, &mut rng, 1e3);
    for i in 0..6 {
        let mut xn = x;
        xn[i] = f64::NAN;
        let mut qn = q;
        qn[i] = f64::NAN;
        assert_eq!(
            <Arm as PointingModel<6>>::ik_near(&m, &xn, &q).map(|p| p.q),
            Err(KinError::NonFinite)
        );
        assert_eq!(
            <Arm as PointingModel<6>>::ik_near(&m, &x, &qn).map(|p| p.q),
            Err(KinError::NonFinite)
        );
        assert!(!<Arm as PointingModel<6>>::inside_at(&m, &xn, &q));
        // "How far off the manifold" is never a small number for a NaN input.
        let rx = <Arm as PointingModel<6>>::residual_amax(&m, &q, &xn);
        let rq = <Arm as PointingModel<6>>::residual_amax(&m, &qn, &x);
        assert_eq!(rx, f64::INFINITY, "x[{i}] = NaN: residual {rx}");
        assert_eq!(rq, f64::INFINITY, "q[{i}] = NaN: residual {rq}");
    }
}

// ----------------------------------------------------------------------------------------------
// Hexapod
// ----------------------------------------------------------------------------------------------

fn hex_poses() -> Vec<Vector6<f64>> {
    let deg = PI / 180.0;
    let mut v = vec![
        Vector6::new(0.0, 0.0, 0.7, 0.0, 0.0, 0.0),
        Vector6::new(0.0, 0.0, 0.7, 5.0 * deg, -3.0 * deg, 10.0 * deg),
        Vector6::new(0.05, -0.03, 0.75, -10.0 * deg, 8.0 * deg, -30.0 * deg),
    ];
    let mut rng = Lcg(7);
    for _ in 0..20 {
        v.push(Vector6::new(
            rng.range(-0.1, 0.1),
            rng.range(-0.1, 0.1),
            rng.range(0.55, 0.85),
            rng.range(-25.0, 25.0) * deg,
            rng.range(-25.0, 25.0) * deg,
            rng.range(-90.0, 90.0) * deg,
        ));
    }
    v
}

#[test]
fn hexapod_pointing_model_delegates() {
    let m = HexapodModel::icinco2021();
    let mut rng = Lcg(8);
    assert_eq!(<Hex as PointingModel<NQ>>::check(&m), Ok(()));
    assert_eq!(<Hex as PointingModel<NQ>>::limits_of(&m), m.joint_limits());
    assert_eq!(<Hex as PointingModel<NQ>>::KIND, "6-UPS hexapod");
    assert_eq!(<Hex as PointingModel<NQ>>::ACTUATED, [2, 8, 14, 20, 26, 32]);
    for i in 0..NQ {
        let actuated = <Hex as PointingModel<NQ>>::ACTUATED.contains(&i);
        assert_eq!(<Hex as PointingModel<NQ>>::is_prismatic(i), actuated, "{i}");
        assert_eq!(
            <Hex as PointingModel<NQ>>::is_euler_middle(i),
            i % 6 == 1 || i % 6 == 4,
            "{i}"
        );
    }
    let (mut e_qd, mut e_dm) = (0.0f64, 0.0f64);
    for x in hex_poses() {
        let want = m.ik_closed_axes(&x).unwrap();
        // The seed is ignored by the closed-form IK (the joint axes in closed form).
        let seed = rng.vec::<NQ>(1.0);
        let p = <Hex as PointingModel<NQ>>::ik_near(&m, &x, &seed).unwrap();
        assert_eq!(p, want);
        assert_eq!(<Hex as PointingModel<NQ>>::pose_q(&p), &want.q);
        assert_eq!(<Hex as PointingModel<NQ>>::pose_x(&p), &x);
        let xd = rng.vec::<6>(0.5);
        let r = <Hex as PointingModel<NQ>>::joint_rates(&m, &p, &xd).unwrap();
        assert_eq!(r, m.rates(&p, &xd).unwrap());
        assert_eq!(
            <Hex as PointingModel<NQ>>::jtilde_inv_of(&m, &p).unwrap(),
            m.jtilde_inv(&p).unwrap()
        );
        let jm = <Hex as PointingModel<NQ>>::criterion_matrix(&m, &p);
        assert_eq!(jm, m.jx_inv(&p));
        let dm = <Hex as PointingModel<NQ>>::criterion_matrix_dphiz(&m, &p);
        assert_eq!(dm, m.jx_inv_dphiz(&p));
        let hn = <Hex as PointingModel<NQ>>::criterion_near(&m, &x, &seed).unwrap();
        assert_eq!(hn, m.cond_at(&x).unwrap().0);
        assert!((hn - cond6(&jm)).abs() <= 1e-12 * hn);
        assert!(<Hex as PointingModel<NQ>>::residual_amax(&m, &p.q, &x) <= 1e-12);
        assert!(<Hex as PointingModel<NQ>>::same_branch(&p.q, &p.q));
        assert!(<Hex as PointingModel<NQ>>::inside_at(&m, &x, &seed));
        // Cross-checks against central differences of the IK: q̇ = J̃x⁻¹ẋ (passive angles
        // wrapped) and ∂J_x⁻¹/∂φz.
        let h = 1e-6;
        let (qp, qm) = (
            m.ik(&(x + xd * h)).unwrap().q,
            m.ik(&(x - xd * h)).unwrap().q,
        );
        let qd_fd = SVector::<f64, NQ>::from_fn(|i, _| {
            let d = qp[i] - qm[i];
            let d = if <Hex as PointingModel<NQ>>::is_prismatic(i) {
                d
            } else {
                wrap_angle(d)
            };
            d / (2.0 * h)
        });
        let err = (r.qd - qd_fd).amax() / r.qd.amax();
        assert!(err <= 1e-6, "x {x:?}: qd error {err:e}");
        e_qd = e_qd.max(err);
        let (pp, pm) = (m.ik(&(x + e6(h))).unwrap(), m.ik(&(x - e6(h))).unwrap());
        let dm_fd = (m.jx_inv(&pp) - m.jx_inv(&pm)) / (2.0 * h);
        let err = (dm - dm_fd).amax() / dm.amax().max(jm.amax());
        assert!(err <= 1e-7, "x {x:?}: dJ/dφz error {err:e}");
        e_dm = e_dm.max(err);
        // A nearby pose is on the same branch.
        let near = m.ik(&(x + rng.vec::<6>(0.01))).unwrap();
        assert!(<Hex as PointingModel<NQ>>::same_branch(&near.q, &p.q));
    }
    // A NaN input is never a small residual.
    let x = hex_poses()[1];
    let q = m.ik(&x).unwrap().q;
    for i in 0..6 {
        let mut xn = x;
        xn[i] = f64::NAN;
        let r = <Hex as PointingModel<NQ>>::residual_amax(&m, &q, &xn);
        assert_eq!(r, f64::INFINITY, "x[{i}] = NaN");
    }
    for i in 0..NQ {
        let mut qn = q;
        qn[i] = f64::NAN;
        let r = <Hex as PointingModel<NQ>>::residual_amax(&m, &qn, &x);
        assert_eq!(r, f64::INFINITY, "q[{i}] = NaN");
    }
    // Out of the stroke range: legs too short.
    let low = Vector6::new(0.0, 0.0, 0.3, 0.0, 0.0, 0.0);
    assert!(!<Hex as PointingModel<NQ>>::inside_at(
        &m,
        &low,
        &SVector::zeros()
    ));
    eprintln!("hexapod: worst relative error qd {e_qd:e}, dJx⁻¹/dφz {e_dm:e}");
}
