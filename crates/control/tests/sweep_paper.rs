//! The paper's Sec. 6.1 numbers from a φz sweep (pinned to 4 significant digits).

use motiongen_control::analysis::sweep;
use motiongen_kinematics::hexapod::HexapodModel;
use nalgebra::Vector5;

const DEG: f64 = std::f64::consts::PI / 180.0;

#[test]
fn sec61_sweep_reproduces_the_paper() {
    let m = HexapodModel::icinco2021();
    let y = Vector5::new(0.05, 0.03, 0.6, 30.0 * DEG, -30.0 * DEG);
    let sw = sweep(&m, &y, -180.0, 180.0, 0.1);
    let at = |phi: f64| {
        let k = sw
            .phi_z_deg
            .iter()
            .position(|p| (p - phi).abs() < 1e-9)
            .unwrap();
        sw.cond[k]
    };
    // cond 107.5 at φz = 0 (4 significant digits).
    assert_eq!(format!("{:.4}", at(0.0)).get(..5), Some("107.4"));
    assert!((at(0.0) - 107.47).abs() < 0.01, "{}", at(0.0));
    // Nearest local minimum 56.1 at about −25°.
    let near = sw
        .minima
        .iter()
        .min_by(|a, b| a.phi_z_deg.abs().partial_cmp(&b.phi_z_deg.abs()).unwrap())
        .unwrap();
    assert!((near.cond - 56.08).abs() < 0.005, "{near:?}");
    assert!((near.phi_z_deg + 24.96).abs() < 0.05, "{near:?}");
    // About 1.8e5 at 33.8°.
    assert!((at(33.8) - 1.815e5).abs() < 0.01e5, "{}", at(33.8));
    // Singularities near −65°, 34°, 64°, 136°.
    println!("singularities {:?}", sw.singularities_deg);
    println!("minima {:?}", sw.minima);
    for want in [-65.0, 34.0, 64.0, 136.0] {
        assert!(
            sw.singularities_deg.iter().any(|s| (s - want).abs() < 1.0),
            "no singularity near {want}: {:?}",
            sw.singularities_deg
        );
    }
    // All leg lengths inside the stroke at every φz.
    assert!(sw.within_limits.iter().all(|&ok| ok));
}
