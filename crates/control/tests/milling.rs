//! Sec. 6.2: the milling trajectory with the reference (φz ≡ 30°) and the Table 3 settings.

use motiongen_control::scenario::*;
use motiongen_kinematics::hexapod::{HexapodLimits, HexapodModel};

fn scenario() -> ScenarioFile {
    let p = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config/scenarios/milling_bezel.toml"
    );
    parse_scenario(&std::fs::read_to_string(p).unwrap(), p).unwrap()
}

#[test]
fn milling_reference_and_settings() {
    let s = scenario();
    let model = HexapodModel::parametric(0.6, 0.15, 0.1, HexapodLimits::ICINCO2021);
    let traj = TaskTrajectory::from_scenario(&s).unwrap();
    assert!(
        (traj.duration_s() - 63.1).abs() < 0.1,
        "{}",
        traj.duration_s()
    );
    let mut ref_37 = f64::INFINITY;
    for st in &s.settings {
        let p = st.params(s.dt_s).unwrap();
        let r = simulate(&model, &traj, &p, st.phi_z0_deg.to_radians()).unwrap();
        let max_in = |a: f64, b: f64| {
            r.samples
                .iter()
                .filter(|x| x.s >= a && x.s <= b)
                .map(|x| x.cond)
                .fold(0.0, f64::max)
        };
        let max_res = r.samples.iter().map(|x| x.residual).fold(0.0, f64::max);
        let max_te = r.samples.iter().map(|x| x.task_error).fold(0.0, f64::max);
        println!(
            "{}: err {:?} n {} viol {} max cond [1,2] {:.1} [3.5,3.9] {:.1} [5,6] {:.1} res {:.2e} te {:.2e} final phi {:.1}",
            st.name,
            r.error,
            r.samples.len(),
            r.limit_violations,
            max_in(1.0, 2.0),
            max_in(3.5, 3.9),
            max_in(5.0, 6.0),
            max_res,
            max_te,
            r.samples.last().unwrap().phi_z_rad.to_degrees()
        );
        assert!(r.error.is_none());
        if st.name == "ref" {
            ref_37 = max_in(3.5, 3.9);
        }
        println!(
            "  violations where the task alone is infeasible: {}",
            r.task_infeasible_violations
        );
        assert_eq!(
            r.limit_violations, r.task_infeasible_violations,
            "{}",
            st.name
        );
        assert!(max_res < 1e-9 && max_te < 1e-9);
        if st.name == "ref" {
            assert!(max_in(1.0, 2.0) > 1e4);
        } else {
            assert!(max_in(1.0, 2.0) < 1e3, "{}", st.name);
            // s ≈ 3.7: every setting stays below the reference ("avoided").
            assert!(max_in(3.5, 3.9) < ref_37, "{}", st.name);
        }
    }
}
