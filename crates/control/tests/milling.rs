//! Sec. 6.2: the milling trajectory with the reference (φz ≡ 30°) and the Table 3 settings,
//! as planned (the paper's 10 ms acceleration and jerk times) and time-scaled where the joints
//! cannot follow (`task.time_scaling = "joint_limits"`, `simulate_time_scaled`).

use motiongen_control::scenario::*;
use motiongen_kinematics::hexapod::{HexapodLimits, HexapodModel};

fn scenario() -> ScenarioFile {
    let p = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config/scenarios/milling_bezel.toml"
    );
    parse_scenario(&std::fs::read_to_string(p).unwrap(), p).unwrap()
}

fn max_cond_in(r: &SimResult, a: f64, b: f64) -> f64 {
    r.samples
        .iter()
        .filter(|x| x.s >= a && x.s <= b)
        .map(|x| x.cond)
        .fold(0.0, f64::max)
}

#[test]
fn milling_reference_and_settings() {
    let s = scenario();
    assert!(
        s.time_scaled(),
        "the shipped scenario asks for time scaling"
    );
    let model = HexapodModel::parametric(0.6, 0.15, 0.1, HexapodLimits::ICINCO2021);
    let traj = TaskTrajectory::from_scenario(&s).unwrap();
    assert!(
        (traj.duration_s() - 63.1).abs() < 0.1,
        "{}",
        traj.duration_s()
    );
    let lim = model.joint_limits();
    // The settings are independent: two at a time (the machine has two cores).
    let runs: Vec<(String, SimResult)> = std::thread::scope(|sc| {
        let hs: Vec<_> = s
            .settings
            .iter()
            .map(|st| {
                let (model, traj, s) = (&model, &traj, &s);
                sc.spawn(move || {
                    (
                        st.name.clone(),
                        simulate_setting(s, model, traj, st).unwrap(),
                    )
                })
            })
            .collect();
        hs.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let ref_37 = max_cond_in(&runs.iter().find(|r| r.0 == "ref").unwrap().1, 3.5, 3.9);
    for (name, r) in &runs {
        let ts = r.time_scaling.as_ref().unwrap();
        let max_res = r.samples.iter().map(|x| x.residual).fold(0.0, f64::max);
        let max_te = r.samples.iter().map(|x| x.task_error).fold(0.0, f64::max);
        let dur = r.samples.last().unwrap().t_s;
        println!(
            "{name}: planned {:.3} s: {} samples outside a limit ({} flagged task-infeasible); \
             time-scaled in {} runs, stretch {:?}: {dur:.3} s, {} outside; max cond [1,2] {:.1} \
             [3.5,3.9] {:.1}; res {max_res:.2e} te {max_te:.2e}; final phi {:.2}",
            ts.planned_duration_s,
            ts.planned_violations,
            ts.planned_infeasible_violations,
            ts.iterations,
            ts.stretch,
            r.limit_violations,
            max_cond_in(r, 1.0, 2.0),
            max_cond_in(r, 3.5, 3.9),
            r.samples.last().unwrap().phi_z_rad.to_degrees()
        );
        assert!(r.error.is_none());
        // As planned, every violation is one the controller flagged "task alone infeasible":
        // no φ̈z could meet every limit there.
        assert_eq!(
            ts.planned_violations, ts.planned_infeasible_violations,
            "{name}"
        );
        // Time-scaled: no sample outside a limit, checked here independently of the flag.
        assert_eq!(r.limit_violations, 0, "{name}");
        for x in &r.samples {
            for i in 0..36 {
                assert!(x.cmd.q[i] >= lim.q_min[i] && x.cmd.q[i] <= lim.q_max[i]);
                assert!(
                    x.cmd.qd[i].abs() <= lim.qd_max[i] * (1.0 + 1e-9),
                    "{name} {}",
                    x.t_s
                );
                assert!(
                    x.cmd.qdd[i].abs() <= lim.qdd_max[i] * (1.0 + 1e-9),
                    "{name} {}",
                    x.t_s
                );
            }
        }
        // The feed override costs at most a few tenths of a second over the plan.
        assert!(
            dur >= ts.planned_duration_s && dur < ts.planned_duration_s + 0.2,
            "{name} {dur}"
        );
        assert!(max_res < 1e-9 && max_te < 1e-9);
        if name == "ref" {
            assert!(max_cond_in(r, 1.0, 2.0) > 1e4);
        } else {
            assert!(max_cond_in(r, 1.0, 2.0) < 1e3, "{name}");
            // s ≈ 3.7: every setting stays below the reference ("avoided").
            assert!(max_cond_in(r, 3.5, 3.9) < ref_37, "{name}");
        }
    }
}

/// splitmix64 in [0, 1): reproducible random poses.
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
}

#[test]
fn analytic_gradient_matches_quotient_and_central_difference_on_the_milling_path() {
    use motiongen_control::nullspace::{
        ControllerParams, GradientMethod, JointCommand, NullspaceController, TaskSetpoint,
    };
    use nalgebra::Vector6;
    let s = scenario();
    let model = HexapodModel::parametric(0.6, 0.15, 0.1, HexapodLimits::ICINCO2021);
    let traj = TaskTrajectory::from_scenario(&s).unwrap();
    let pa = ControllerParams {
        gradient: GradientMethod::Analytic,
        ..Default::default()
    };
    let pq = ControllerParams {
        gradient: GradientMethod::Quotient,
        ..pa
    };
    let mut ca = NullspaceController::new(&model, &pa, 0.0).unwrap();
    let cq = NullspaceController::new(&model, &pq, 0.0).unwrap();
    let h_of = |x: &Vector6<f64>| model.cond_at(x).unwrap().0;
    let mut rng = Rng(14);
    let (mut n, mut max_fd, mut max_q, mut max_q_bias) = (0, 0.0f64, 0.0f64, 0.0f64);
    let mut steps_checked = 0;
    let mut out = JointCommand::default();
    while n < 2000 {
        let t = rng.next() * traj.duration_s();
        let phi_z = (rng.next() * 2.0 - 1.0) * std::f64::consts::PI;
        let sp = traj.sample(t).0;
        let y = sp.y;
        let x = Vector6::new(y[0], y[1], y[2], y[3], y[4], phi_z);
        let Ok((ha, ga)) = ca.criterion_gradient_at(&x) else {
            continue;
        };
        // Away from singularities (the quotient's own truncation error grows like
        // Δφz/distance there, and h itself carries a relative rounding error of ε·h).
        if ha.is_nan() || ha >= 1e4 {
            continue;
        }
        n += 1;
        let (hq, gq) = cq.criterion_gradient_at(&x).unwrap();
        // The same h up to rounding: σ₆ from a one-sided Jacobi vs the bidiagonal SVD, each
        // with a relative error of a few ε·σ₁/σ₆ = ε·h, so h agrees to a few ε·h².
        assert!((ha - hq).abs() <= 4.0 * f64::EPSILON * ha * ha, "{ha} {hq}");
        // Central difference of h with δ = 1e-6 rad: truncation O(δ²·h'''), rounding
        // ≈ ε·h²/δ, both far below 1e-6 relative here. The scale is max(|∂h/∂φz|, h·1/rad)
        // so that a stationary point (h' = 0) does not turn rounding into a relative error.
        let d = 1e-6;
        let (mut xp, mut xm) = (x, x);
        xp[5] += d;
        xm[5] -= d;
        let fd = (h_of(&xp) - h_of(&xm)) / (2.0 * d);
        let scale = fd.abs().max(ha);
        let e_fd = (ga - fd).abs() / scale;
        assert!(
            e_fd <= 1e-6,
            "t {t} phi_z {phi_z} h {ha} analytic {ga} central {fd}"
        );
        // The forward quotient is biased by ½h''Δφz (Δφz = gradient_step_rad): with h'' from a
        // second central difference, quotient = analytic + ½h''Δφz to 1e-6 (the raw difference
        // is reported: up to a few 1e-4 of the scale).
        let h2 = (h_of(&xp) - 2.0 * ha + h_of(&xm)) / (d * d);
        let bias = 0.5 * h2 * pa.gradient_step_rad;
        let e_q = (ga - gq).abs() / scale;
        let e_qb = (ga + bias - gq).abs() / scale;
        assert!(
            e_qb <= 1e-6,
            "t {t} phi_z {phi_z} h {ha} analytic {ga} quotient {gq} bias {bias}"
        );
        max_fd = max_fd.max(e_fd);
        max_q = max_q.max(e_q);
        max_q_bias = max_q_bias.max(e_qb);
        // The step reports the same gradient (state reset to this φz, at rest).
        if steps_checked < 200 {
            ca.reset(phi_z, 0.0);
            if let Ok(st) = ca.step(&TaskSetpoint::at_rest(y), &mut out) {
                assert_eq!(
                    (st.h.to_bits(), st.dh_dphiz.to_bits()),
                    (ha.to_bits(), ga.to_bits())
                );
                steps_checked += 1;
            }
        }
    }
    println!(
        "{n} poses (cond < 1e4): max |analytic - central|/scale {max_fd:.2e}, \
         max |analytic - quotient|/scale {max_q:.2e}, analytic + ½h''Δφz vs \
         quotient {max_q_bias:.2e}; {steps_checked} steps report the same h and ∂h/∂φz"
    );
    assert!(steps_checked >= 100);
}
