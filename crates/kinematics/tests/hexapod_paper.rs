//! The paper's Sec. 6.1 numbers and DESIGN.md §3 debugging values, from the parametric model.

use motiongen_kinematics::hexapod::HexapodModel;
use nalgebra::Vector6;

const DEG: f64 = std::f64::consts::PI / 180.0;

fn pose(phiz_deg: f64) -> Vector6<f64> {
    Vector6::new(0.05, 0.03, 0.6, 30.0 * DEG, -30.0 * DEG, phiz_deg * DEG)
}

#[test]
fn leg_lengths_and_first_row() {
    let m = HexapodModel::icinco2021();
    let p = m.ik(&pose(0.0)).unwrap();
    let want = [0.76400, 0.87098, 0.79865, 0.82999, 0.68929, 0.68567];
    let th = p.theta_m();
    for i in 0..6 {
        assert!(
            (th[i] - want[i]).abs() < 6e-6,
            "leg {i}: {} vs {}",
            th[i],
            want[i]
        );
    }
    let j = m.jx_inv(&p);
    let row = [-0.49319, -0.08285, 0.86597, -0.07569, -0.18639, 0.07067];
    for c in 0..6 {
        assert!(
            (j[(0, c)] - row[c]).abs() < 6e-6,
            "col {c}: {} vs {}",
            j[(0, c)],
            row[c]
        );
    }
    let h = m.cond(&p);
    assert!((h - 107.5).abs() < 0.05, "cond {h}");
}
