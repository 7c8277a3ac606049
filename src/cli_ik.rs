//! `motiongen ik`: position-level IK with nullspace optimisation of φz (paper eq. 6) on the
//! robot file's model; prints φz, cond, iterations, evaluations, residual and time.

use crate::cli_offline::{load, parse_task_pose, CliResult};
use motiongen_control::pose_opt::{HexapodPoseOptimizer, Method, PoseOptParams};
use motiongen_kinematics::config::RobotModel;
use nalgebra::Vector6;
use serde_json::json;
use std::path::Path;

const DEG: f64 = std::f64::consts::PI / 180.0;

pub fn ik(
    robot: &Path,
    pose: &str,
    phi_z_start_deg: f64,
    method: &str,
    json_out: bool,
) -> CliResult {
    let spec = load(robot)?;
    let y = parse_task_pose(pose)?;
    let method = match method {
        "newton" => Method::Newton,
        "newton-general" => Method::NewtonGeneral,
        "search" => Method::Search,
        other => {
            return Err(format!(
                "--method: expected newton|newton-general|search, got '{other}'"
            ))
        }
    };
    let RobotModel::Hexapod(m) = &spec.model else {
        return Err(format!(
            "{}: `motiongen ik` needs a start configuration for serial arms; use a hexapod model",
            robot.display()
        ));
    };
    let x0 = Vector6::new(y[0], y[1], y[2], y[3], y[4], phi_z_start_deg * DEG);
    let q0 = m.ik(&x0).map_err(|e| format!("ik: start pose: {e}"))?.q;
    let mut opt =
        HexapodPoseOptimizer::new(m, &PoseOptParams::default()).map_err(|e| format!("{e:?}"))?;
    // Best of several runs: the first one warms caches; report the fastest (a shared VM).
    let mut best = f64::INFINITY;
    let mut res = None;
    for _ in 0..5 {
        let t0 = std::time::Instant::now();
        let r = opt
            .optimize(&y, &q0, method)
            .map_err(|e| format!("ik: {e:?}"))?;
        best = best.min(t0.elapsed().as_secs_f64() * 1e6);
        res = Some(r);
    }
    let r = res.ok_or("ik: no result")?;
    let phi = r.x[5] / DEG;
    if json_out {
        println!(
            "{}",
            json!({"phi_z_deg": phi, "cond": r.h, "iterations": r.iterations, "evaluations": r.evaluations,
                   "residual": r.residual, "converged": r.converged, "time_us": best})
        );
    } else {
        println!(
            "ik ({method:?}) from phi_z = {phi_z_start_deg} deg: phi_z = {phi:.3} deg, cond = {:.4}, {} iterations, {} evaluations, residual {:.1e}, converged {}, {best:.1} us (best of 5)",
            r.h, r.iterations, r.evaluations, r.residual, r.converged
        );
    }
    Ok(())
}
