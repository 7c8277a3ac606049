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
