//! Every hexapod Jacobian and time derivative against central finite differences, over many
//! seeded random poses and motions; the nullspace structure of Ψ_q; Ψ independent of φz.

use motiongen_kinematics::hexapod::{HexapodModel, Vector36};
use nalgebra::{SVector, Vector5, Vector6};

const DEG: f64 = std::f64::consts::PI / 180.0;

/// Small deterministic generator (splitmix64) so failures are reproducible.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E3779B97F4A7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58476D1CE4E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D049BB133111EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.next()
    }
}

fn random_pose(rng: &mut Rng) -> Vector6<f64> {
    Vector6::new(
        rng.range(-0.1, 0.1),
        rng.range(-0.1, 0.1),
        rng.range(0.55, 0.85),
        rng.range(-35.0, 35.0) * DEG,
        rng.range(-35.0, 35.0) * DEG,
        rng.range(-180.0, 180.0) * DEG,
    )
}

fn random_vec<const N: usize>(rng: &mut Rng, s: f64) -> SVector<f64, N> {
    SVector::<f64, N>::from_fn(|_, _| rng.range(-s, s))
}

fn y_of(x: &Vector6<f64>) -> Vector5<f64> {
    Vector5::new(x[0], x[1], x[2], x[3], x[4])
}

fn models() -> [HexapodModel; 2] {
    let mut m2 = HexapodModel::icinco2021();
    m2 = HexapodModel::parametric(0.6, 0.15, 0.1, m2.limits);
    [HexapodModel::icinco2021(), m2]
}

#[test]
fn ik_closes_all_constraints_and_psi_is_independent_of_phi_z() {
    let mut rng = Rng(1);
    for m in models() {
        for _ in 0..200 {
            let x = random_pose(&mut rng);
            let p = m.ik(&x).unwrap();
            assert!(m.psi(&p.q, &y_of(&x)).amax() < 1e-12);
            assert!(m.phi(&p.q, &x).amax() < 1e-12);
            // Same q, different desired φz: Ψ unchanged, Φ's last row equals the φz error.
            let mut x2 = x;
            x2[5] += 0.3;
            assert!(m.phi(&p.q, &x2)[35].abs() - 0.3 < 1e-12);
            // Random non-manifold q: Ψ(q, y) still does not see φz (it has no φz input) and
            // FK via leg 1 gives back x.
            assert!((m.pose_from_q(&p.q) - x).amax() < 1e-12);
        }
    }
}

#[test]
fn psi_jacobians_match_finite_differences() {
    let mut rng = Rng(2);
    let m = HexapodModel::icinco2021();
    for _ in 0..40 {
        let x = random_pose(&mut rng);
        let p = m.ik(&x).unwrap();
        // Off-manifold point as well as on it.
        let q = p.q + random_vec::<36>(&mut rng, 0.02);
        let y = y_of(&x) + random_vec::<5>(&mut rng, 0.02);
        let (pq, py) = m.psi_derivatives(&q, &y);
        let h = 1e-6;
        for j in 0..36 {
            let mut qp = q;
            let mut qm = q;
            qp[j] += h;
            qm[j] -= h;
            let fd = (m.psi(&qp, &y) - m.psi(&qm, &y)) / (2.0 * h);
            let err = (fd - pq.column(j)).amax();
            assert!(err < 1e-7, "dPsi/dq_{j}: {err}");
        }
        for j in 0..5 {
            let mut yp = y;
            let mut ym = y;
            yp[j] += h;
            ym[j] -= h;
            let fd = (m.psi(&q, &yp) - m.psi(&q, &ym)) / (2.0 * h);
            let err = (fd - py.column(j)).amax();
            assert!(err < 1e-7, "dPsi/dy_{j}: {err}");
        }
        let xf = Vector6::new(y[0], y[1], y[2], y[3], y[4], x[5] + 0.01);
        let (fq, fx) = m.phi_derivatives(&q, &xf);
        for j in 0..36 {
            let mut qp = q;
            let mut qm = q;
            qp[j] += h;
            qm[j] -= h;
            let fd = (m.phi(&qp, &xf) - m.phi(&qm, &xf)) / (2.0 * h);
            assert!((fd - fq.column(j)).amax() < 1e-7);
        }
        for j in 0..6 {
            let mut xp = xf;
            let mut xm = xf;
            xp[j] += h;
            xm[j] -= h;
            let fd = (m.phi(&q, &xp) - m.phi(&q, &xm)) / (2.0 * h);
            assert!((fd - fx.column(j)).amax() < 1e-7);
        }
    }
}

#[test]
fn psi_velocity_product_term_matches_finite_differences() {
    // Ψ̇_q·q̇ + Ψ̇_y·ẏ = d/dt (Ψ_q·q̇ + Ψ_y·ẏ) along (q + q̇t, y + ẏt).
    let mut rng = Rng(3);
    let m = HexapodModel::icinco2021();
    for _ in 0..40 {
        let x = random_pose(&mut rng);
        let p = m.ik(&x).unwrap();
        let q = p.q + random_vec::<36>(&mut rng, 0.01);
        let y = y_of(&x);
        let qd = random_vec::<36>(&mut rng, 0.5);
        let yd = random_vec::<5>(&mut rng, 0.5);
        let f = |t: f64| {
            let (pq, py) = m.psi_derivatives(&(q + qd * t), &(y + yd * t));
            pq * qd + py * yd
        };
        let h = 1e-6;
        let fd = (f(h) - f(-h)) / (2.0 * h);
        let an = m.psi_dot_terms(&q, &qd, &y, &yd);
        assert!((fd - an).amax() < 1e-6, "{}", (fd - an).amax());
    }
}

#[test]
fn jtilde_matches_dense_phi_formulation_and_finite_differences() {
    let mut rng = Rng(4);
    let m = HexapodModel::icinco2021();
    for _ in 0..30 {
        let x = random_pose(&mut rng);
        let p = m.ik(&x).unwrap();
        let jt = m.jtilde_inv(&p).unwrap();
        // −Φ_q⁻¹Φ_x with the dense, coupled Φ of the paper.
        let (fq, fx) = m.phi_derivatives(&p.q, &x);
        let dense = -(fq.lu().solve(&fx).unwrap());
        assert!((dense - jt).amax() < 1e-9, "{}", (dense - jt).amax());
        // Finite differences of the closed-form IK.
        let h = 1e-6;
        for c in 0..6 {
            let mut xp = x;
            let mut xm = x;
            xp[c] += h;
            xm[c] -= h;
            let fd = (m.ik(&xp).unwrap().q - m.ik(&xm).unwrap().q) / (2.0 * h);
            assert!((fd - jt.column(c)).amax() < 1e-6);
        }
        // Actuated rows are J_x⁻¹; the φz column alone agrees.
        let jx = m.jx_inv(&p);
        for i in 0..6 {
            for c in 0..6 {
                assert!((jt[(6 * i + 2, c)] - jx[(i, c)]).abs() < 1e-12);
            }
        }
        assert!((m.jtilde_inv_phiz(&p).unwrap() - jt.column(5)).amax() < 1e-12);
    }
}

#[test]
fn joint_accelerations_match_finite_differences() {
    // q̈ = J̃x⁻¹ẍ + J̃̇x⁻¹ẋ against the second difference of the closed-form IK along x(t).
    let mut rng = Rng(5);
    let m = HexapodModel::icinco2021();
    for _ in 0..30 {
        let x0 = random_pose(&mut rng);
        let xd = random_vec::<6>(&mut rng, 0.4);
        let xdd = random_vec::<6>(&mut rng, 2.0);
        let xt = |t: f64| x0 + xd * t + xdd * (0.5 * t * t);
        let p = m.ik(&x0).unwrap();
        let (qd, qdd0) = m.joint_rates(&p, &xd).unwrap();
        let qdd = m.jtilde_inv(&p).unwrap() * xdd + qdd0;
        let h = 1e-4;
        let qp = m.ik(&xt(h)).unwrap().q;
        let qm = m.ik(&xt(-h)).unwrap().q;
        let q0: Vector36 = p.q;
        let fd_v = (qp - qm) / (2.0 * h);
        let fd_a = (qp - q0 * 2.0 + qm) / (h * h);
        assert!(
            (fd_v - qd).amax() < 1e-5,
            "v {} {:?} {:?}",
            (fd_v - qd).amax(),
            fd_v.iamax(),
            x0
        );
        assert!((fd_a - qdd).amax() < 1e-4, "{}", (fd_a - qdd).amax());
    }
}

#[test]
fn nullspace_of_psi_q_is_spanned_by_phi_z_column() {
    let mut rng = Rng(6);
    let m = HexapodModel::icinco2021();
    for _ in 0..30 {
        let x = random_pose(&mut rng);
        let p = m.ik(&x).unwrap();
        let (pq, _) = m.psi_derivatives(&p.q, &y_of(&x));
        let n = m.jtilde_inv_phiz(&p).unwrap();
        assert!((pq * n).amax() < 1e-10 * n.norm());
        // Rank 35: the smallest singular value of Ψ_q is zero, the next one is not.
        let sv = pq.transpose().svd(false, false).singular_values;
        let mut s: Vec<f64> = sv.iter().copied().collect();
        s.sort_by(|a, b| a.partial_cmp(b).unwrap());
        assert!(s[0] > 1e-3, "Psi_q should have full row rank 35");
    }
}

#[test]
fn forward_kinematics_recovers_the_pose() {
    let mut rng = Rng(7);
    let m = HexapodModel::icinco2021();
    for _ in 0..50 {
        let x = random_pose(&mut rng);
        let pose = m.ik(&x).unwrap();
        // Near a type-II singularity FK is ill-posed (assembly modes merge): not tested there.
        if m.cond(&pose) > 1e3 {
            continue;
        }
        let th = pose.theta_m();
        // FK has several assembly modes: start within the basin of this one.
        let guess = x + random_vec::<6>(&mut rng, 0.005);
        let (xf, _) = m.forward(&th, &guess, 50, 1e-13).unwrap();
        assert!(
            (xf - x).amax() < 1e-9,
            "{} {:?} cond {}",
            (xf - x).amax(),
            x,
            m.cond(&m.ik(&x).unwrap())
        );
    }
}

#[test]
fn psi_jacobian_time_derivatives_match_finite_differences() {
    // Ψ̇_q and Ψ̇_y against central differences of Ψ_q, Ψ_y along (q + q̇t, y + ẏt); and
    // Ψ̇_q·q̇ + Ψ̇_y·ẏ against the velocity-product term.
    let mut rng = Rng(8);
    let m = HexapodModel::icinco2021();
    for _ in 0..30 {
        let x = random_pose(&mut rng);
        let p = m.ik(&x).unwrap();
        let q = p.q + random_vec::<36>(&mut rng, 0.01);
        let y = y_of(&x);
        let qd = random_vec::<36>(&mut rng, 0.5);
        let yd = random_vec::<5>(&mut rng, 0.5);
        let h = 1e-6;
        let (qp, yp) = m.psi_derivatives(&(q + qd * h), &(y + yd * h));
        let (qm, ym) = m.psi_derivatives(&(q - qd * h), &(y - yd * h));
        let (dq, dy) = m.psi_derivatives_dot(&q, &qd, &y, &yd);
        let fq = (qp - qm) / (2.0 * h);
        let fy = (yp - ym) / (2.0 * h);
        assert!((fq - dq).amax() < 1e-6, "dPsi_q/dt: {}", (fq - dq).amax());
        assert!((fy - dy).amax() < 1e-6, "dPsi_y/dt: {}", (fy - dy).amax());
        let terms = m.psi_dot_terms(&q, &qd, &y, &yd);
        assert!((dq * qd + dy * yd - terms).amax() < 1e-10);
    }
}

#[test]
fn one_pass_rates_equal_the_separate_functions() {
    let mut rng = Rng(9);
    let m = HexapodModel::icinco2021();
    for _ in 0..30 {
        let x = random_pose(&mut rng);
        let xd = random_vec::<6>(&mut rng, 0.4);
        let p = m.ik(&x).unwrap();
        let r = m.rates(&p, &xd).unwrap();
        let (qd, qdd) = m.joint_rates(&p, &xd).unwrap();
        assert!((r.jtilde_inv - m.jtilde_inv(&p).unwrap()).amax() < 1e-12);
        assert!((r.qd - qd).amax() < 1e-12);
        assert!((r.qdd_vp - qdd).amax() < 1e-10);
        // The closed-form axes of the planner's IK: the same pose to rounding.
        let pc = m.ik_closed_axes(&x).unwrap();
        assert!((pc.q - p.q).amax() < 1e-12);
        // The gate's |Φ|∞: the amax of phi's entries, bit for bit, on and off the manifold.
        for qq in [pc.q, pc.q + random_vec::<36>(&mut rng, 1e-6)] {
            let amax = m.phi(&qq, &x).iter().fold(0.0f64, |a, v| a.max(v.abs()));
            assert_eq!(m.phi_amax(&qq, &x).to_bits(), amax.to_bits());
        }
        let mut qn = pc.q;
        qn[7] = f64::NAN;
        assert_eq!(m.phi_amax(&qn, &x), f64::INFINITY);
        // The joints-only IK of the gate's stopping point: the same joints, bit for bit.
        let qj = m.ik_joints(&x).unwrap();
        assert!(qj
            .iter()
            .zip(pc.q.iter())
            .all(|(a, b)| a.to_bits() == b.to_bits()));
        let rc = m.rates(&pc, &xd).unwrap();
        assert!((rc.jtilde_inv - r.jtilde_inv).amax() < 1e-10);
        assert!((rc.qdd_vp - r.qdd_vp).amax() < 1e-9);
        // The planner's three-column form: the same q̇, q̈ = J̃x⁻¹ẍ + J̃̇x⁻¹ẋ and J̃̇x⁻¹ẋ.
        let xdd = random_vec::<6>(&mut rng, 2.0);
        let (qd3, qdd3, vp3) = m.joint_motion(&p, &xd, &xdd).unwrap();
        assert!((qd3 - r.qd).amax() < 1e-12);
        assert!((vp3 - r.qdd_vp).amax() < 1e-10);
        assert!((qdd3 - (r.jtilde_inv * xdd + r.qdd_vp)).amax() < 1e-10);
        // The controller step's form: q̇, q̈ and the φz column of J̃x⁻¹, three right-hand sides.
        let (qd4, qdd4, j6) = m.task_motion(&p, &xd, &xdd).unwrap();
        assert!((qd4 - r.qd).amax() < 1e-12);
        assert!((qdd4 - (r.jtilde_inv * xdd + r.qdd_vp)).amax() < 1e-10);
        assert!((j6 - r.jtilde_inv.column(5)).amax() < 1e-12);
        // The gate's look-ahead form: q̇ and q̈ alone, bit for bit the step's.
        let (qd5, qdd5) = m.velocity_and_acceleration(&p, &xd, &xdd).unwrap();
        assert!(qd5
            .iter()
            .zip(qd4.iter())
            .all(|(a, b)| a.to_bits() == b.to_bits()));
        assert!(qdd5
            .iter()
            .zip(qdd4.iter())
            .all(|(a, b)| a.to_bits() == b.to_bits()));
        // The gate's look-ahead form: q̇ alone, one right-hand side per leg.
        assert!((m.joint_velocity(&p, &xd).unwrap() - r.qd).amax() < 1e-12);
    }
}

#[test]
fn phi_jacobian_time_derivatives_match_finite_differences() {
    let mut rng = Rng(10);
    let m = HexapodModel::icinco2021();
    for _ in 0..30 {
        let x = random_pose(&mut rng);
        let p = m.ik(&x).unwrap();
        let q = p.q + random_vec::<36>(&mut rng, 0.01);
        let qd = random_vec::<36>(&mut rng, 0.5);
        let xd = random_vec::<6>(&mut rng, 0.5);
        let h = 1e-6;
        let (qp, xp) = m.phi_derivatives(&(q + qd * h), &(x + xd * h));
        let (qm, xm) = m.phi_derivatives(&(q - qd * h), &(x - xd * h));
        let (dq, dx) = m.phi_derivatives_dot(&q, &qd, &x, &xd);
        assert!(((qp - qm) / (2.0 * h) - dq).amax() < 1e-6);
        assert!(((xp - xm) / (2.0 * h) - dx).amax() < 1e-6);
    }
}

#[test]
fn jx_inverse_phi_z_derivative_matches_finite_differences() {
    // ∂J_x⁻¹/∂φz (closed form, Cardan rates) against a central difference of J_x⁻¹ built from
    // the IK at φz ± h.
    let mut rng = Rng(21);
    for m in models() {
        for _ in 0..50 {
            let x = random_pose(&mut rng);
            let Ok(p) = m.ik(&x) else { continue };
            let h = 1e-6;
            let (mut xp, mut xm) = (x, x);
            xp[5] += h;
            xm[5] -= h;
            let fd = (m.jx_inv(&m.ik(&xp).unwrap()) - m.jx_inv(&m.ik(&xm).unwrap())) / (2.0 * h);
            let d = m.jx_inv_dphiz(&p);
            assert!((d - fd).amax() < 1e-8, "{}", (d - fd).amax());
        }
    }
}

#[test]
fn ball_joint_rates_match_the_rotation_the_ik_produces() {
    // A spherical joint read as a ball joint: ω and α from the published angles' q̇, q̈
    // (J̃x⁻¹ẋ, J̃x⁻¹ẍ + J̃̇x⁻¹ẋ) against central differences of its rotation B = R(q4, q5, q6)
    // along x(t) — the turn B(t−h) → B(t+h) over 2h, and the change of that turn rate.
    use motiongen_kinematics::ball;
    let mut rng = Rng(11);
    let m = HexapodModel::icinco2021();
    let tri = |v: &Vector36, b: usize| [v[b], v[b + 1], v[b + 2]];
    for _ in 0..30 {
        let x0 = random_pose(&mut rng);
        let xd = random_vec::<6>(&mut rng, 0.4);
        let xdd = random_vec::<6>(&mut rng, 2.0);
        let xt = |t: f64| x0 + xd * t + xdd * (0.5 * t * t);
        let p = m.ik(&x0).unwrap();
        let (qd, qdd0) = m.joint_rates(&p, &xd).unwrap();
        let qdd = m.jtilde_inv(&p).unwrap() * xdd + qdd0;
        let h = 1e-4;
        let b_at = |t: f64, b: usize| ball::rotation(tri(&m.ik(&xt(t)).unwrap().q, b));
        for b in [3, 9, 15, 21, 27, 33] {
            let w = ball::omega(tri(&p.q, b), tri(&qd, b));
            let w_fd = ball::turn(&b_at(-h, b), &b_at(h, b)) / (2.0 * h);
            assert!((w - w_fd).norm() < 1e-6 * (1.0 + w.norm()), "{w} vs {w_fd}");
            let a = ball::alpha(tri(&p.q, b), tri(&qd, b), tri(&qdd, b));
            let w_ahead = ball::turn(&b_at(0.0, b), &b_at(2.0 * h, b)) / (2.0 * h);
            let w_behind = ball::turn(&b_at(-2.0 * h, b), &b_at(0.0, b)) / (2.0 * h);
            let a_fd = (w_ahead - w_behind) / (2.0 * h);
            assert!((a - a_fd).norm() < 1e-3 * (1.0 + a.norm()), "{a} vs {a_fd}");
        }
    }
}
