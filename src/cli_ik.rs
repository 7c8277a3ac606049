//! `motiongen ik`: position-level IK with nullspace optimisation of φz (paper eq. 6) on the
//! robot file's model; prints φz, cond, iterations, evaluations, residual and time. A serial
//! arm needs its start joints (`--q0`, the IK branch to stay on) and is optimised by
//! [`motiongen_control::analysis::optimize_arm_phi_z`] (`--method newton` only).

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
    q0: Option<&str>,
    method: &str,
    json_out: bool,
) -> CliResult {
    let spec = load(robot)?;
    let y = parse_task_pose(pose)?;
    if let RobotModel::Serial(m) = &spec.model {
        return ik_arm(m, robot, &y, phi_z_start_deg, q0, method, json_out);
    }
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
        return Err(format!("{}: unknown robot kind", robot.display()));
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

/// `motiongen ik` for a 6R arm: from `--q0` at (y, φz_start), φz optimised for cond(J_x).
fn ik_arm(
    m: &motiongen_kinematics::serial::SerialModel,
    robot: &Path,
    y: &nalgebra::Vector5<f64>,
    phi_z_start_deg: f64,
    q0: Option<&str>,
    method: &str,
    json_out: bool,
) -> CliResult {
    if method != "newton" {
        return Err(format!(
            "--method: a serial arm is optimised by newton only (got '{method}')"
        ));
    }
    let q0 = q0.ok_or_else(|| {
        format!(
            "{}: a serial arm's ik needs --q0 q1,..,q6 (rad): the IK branch to stay on",
            robot.display()
        )
    })?;
    let q0 = Vector6::from_column_slice(&crate::cli_offline::parse_list(q0, 6, "--q0")?);
    let mut best = f64::INFINITY;
    let mut res = None;
    for _ in 0..5 {
        let t0 = std::time::Instant::now();
        let r =
            motiongen_control::analysis::optimize_arm_phi_z(m, y, &q0, phi_z_start_deg * DEG, 50)
                .map_err(|e| format!("ik: start pose: {e}"))?;
        best = best.min(t0.elapsed().as_secs_f64() * 1e6);
        res = Some(r);
    }
    let r = res.ok_or("ik: no result")?;
    let phi = r.x[5] / DEG;
    let q_deg: Vec<f64> = r.q.iter().map(|v| v / DEG).collect();
    if json_out {
        println!(
            "{}",
            json!({"phi_z_deg": phi, "cond": r.h, "iterations": r.iterations, "q_deg": q_deg,
                   "residual": r.residual, "converged": r.converged, "time_us": best})
        );
    } else {
        println!(
            "ik (newton on dh/dphi_z, arm) from phi_z = {phi_z_start_deg} deg: phi_z = {phi:.3} deg, cond = {:.4}, {} iterations, residual {:.1e}, converged {}, {best:.1} us (best of 5)\n  q = {:.3?} deg",
            r.h, r.iterations, r.residual, r.converged, q_deg
        );
    }
    Ok(())
}
