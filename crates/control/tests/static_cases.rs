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
            assert!(out.qd[i].abs() <= lim.qd_max[i] * (1.0 + 1e-9), "k {k} qd[{i}] = {}", out.qd[i]);
            assert!(out.qdd[i].abs() <= lim.qdd_max[i] * (1.0 + 1e-9), "k {k} qdd[{i}] = {}", out.qdd[i]);
            assert!(out.q[i] >= lim.q_min[i] && out.q[i] <= lim.q_max[i]);
        }
        assert!(m.psi(&out.q, &y0()).amax() < 1e-9);
        v.push((k as f64 * params.dt_s, st.phi_z_rad / DEG, st.h, st.active_limits));
    }
    v
}

fn case1() -> ControllerParams {
    ControllerParams {
        k_p: 1.0,
        k_d: 0.5,
        k_v: 0.8,
        space: NullspaceSpace::Auto { cond_threshold: 1e3 },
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
