//! Cross-check of the serial-arm kinematics against Orocos KDL, an independent library.
//!
//! `tests/kdl_reference.py` builds the same chain in PyKDL (Debian package `python3-pykdl`, run
//! with `/usr/bin/python3`), draws random joint configurations and prints KDL's forward
//! kinematics, `ChainJntToJacSolver` Jacobian and `ChainJntToJacDotSolver` J̇·q̇ as JSON. We
//! compare `fk`, `jacobian_geo` and `jdot_geo_qdot` on the same q to 1e-12.
//!
//! Like with like: KDL's Jacobian has its reference point at the origin of the chain's end frame
//! and both its linear and angular rows expressed in the chain's base frame (rows vx vy vz wx wy
//! wz); the chain's end frame is our tool frame (flange · tool) and its base frame our robot base
//! frame (the base placement is KDL's first, fixed segment). That is exactly what
//! `jacobian_geo` returns. `ChainJntToJacDotSolver` is used in its hybrid representation (the
//! same reference point and frame).
//!
//! If PyKDL cannot be imported the test prints why and passes; set `MOTIONGEN_REQUIRE_KDL=1`
//! (CI does) to make that a failure instead.

use std::f64::consts::FRAC_PI_2;
use std::io::Write;
use std::path::Path;
use std::process::Command;

use motiongen_kinematics::serial::{DhConvention, SerialModel};
use nalgebra::{Isometry3, Matrix4, Matrix6, Vector3, Vector6};
use serde_json::{json, Value};

const PYTHON: &str = "/usr/bin/python3";
const TOL: f64 = 1e-12;
const N_SAMPLES: usize = 200;

/// Some(reason) if PyKDL is not importable with the system interpreter.
fn pykdl_missing() -> Option<String> {
    match Command::new(PYTHON).args(["-c", "import PyKDL"]).output() {
        Ok(out) if out.status.success() => None,
        Ok(out) => Some(format!(
            "`{PYTHON} -c \"import PyKDL\"` failed: {}",
            String::from_utf8_lossy(&out.stderr)
                .trim()
                .lines()
                .last()
                .unwrap_or("no message")
        )),
        Err(e) => Some(format!("cannot run {PYTHON}: {e}")),
    }
}

fn row_major(iso: &Isometry3<f64>) -> Vec<f64> {
    let m = iso.to_homogeneous();
    (0..4)
        .flat_map(|r| (0..4).map(move |c| (r, c)))
        .map(|(r, c)| m[(r, c)])
        .collect()
}

fn model_json(m: &SerialModel) -> Value {
    json!({
        "convention": match m.convention {
            DhConvention::Standard => "standard",
            DhConvention::Modified => "modified",
        },
        "a_m": m.a_m,
        "alpha_rad": m.alpha_rad,
        "d_m": m.d_m,
        "theta_offset_rad": m.theta_offset_rad,
        "base": row_major(&m.base),
        "tool": row_major(&m.tool),
    })
}

fn numbers(v: &Value, what: &str) -> Result<Vec<f64>, String> {
    let arr = v.as_array().ok_or(format!("{what}: not an array"))?;
    let mut out = Vec::new();
    for x in arr {
        match x {
            Value::Array(_) => out.extend(numbers(x, what)?),
            _ => out.push(x.as_f64().ok_or(format!("{what}: not a number"))?),
        }
    }
    Ok(out)
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    if a.len() != b.len() {
        return f64::NAN;
    }
    // NaN-propagating maximum (f64::max would drop a NaN).
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, |m, d| if d.is_nan() || d > m { d } else { m })
}

/// Run the KDL script for one model and compare; returns the largest errors seen.
fn compare(
    name: &str,
    m: &SerialModel,
    default_model: bool,
    seed: u64,
) -> Result<[f64; 3], String> {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/kdl_reference.py");
    let mut cmd = Command::new(PYTHON);
    cmd.arg(&script).args([
        "--seed",
        &seed.to_string(),
        "--count",
        &N_SAMPLES.to_string(),
    ]);
    if !default_model {
        cmd.args(["--model", &model_json(m).to_string()]);
    }
    let out = cmd
        .output()
        .map_err(|e| format!("{name}: running the script: {e}"))?;
    if !out.status.success() {
        return Err(format!(
            "{name}: kdl_reference.py failed: {}",
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    let doc: Value =
        serde_json::from_slice(&out.stdout).map_err(|e| format!("{name}: bad JSON: {e}"))?;
    let samples = doc["samples"]
        .as_array()
        .ok_or(format!("{name}: no samples"))?;
    if samples.len() != N_SAMPLES {
        return Err(format!(
            "{name}: {} samples, want {N_SAMPLES}",
            samples.len()
        ));
    }
    let mut worst = [0.0f64; 3];
    for (k, s) in samples.iter().enumerate() {
        let q = Vector6::from_column_slice(&numbers(&s["q"], "q")?);
        let qd = Vector6::from_column_slice(&numbers(&s["qd"], "qd")?);
        let fk_kdl = numbers(&s["fk"], "fk")?;
        let jac_kdl = numbers(&s["jacobian"], "jacobian")?;
        let jdq_kdl = numbers(&s["jdot_qdot"], "jdot_qdot")?;

        // Both KDL matrices are row-major; transpose ours to compare element by element.
        let fk: Matrix4<f64> = m.fk(&q).to_homogeneous();
        let j: Matrix6<f64> = m.jacobian_geo(&q);
        let jdq = m.jdot_geo_qdot(&q, &qd);
        let errs = [
            max_abs_diff(fk.transpose().as_slice(), &fk_kdl),
            max_abs_diff(j.transpose().as_slice(), &jac_kdl),
            max_abs_diff(jdq.as_slice(), &jdq_kdl),
        ];
        for (w, e) in worst.iter_mut().zip(errs) {
            *w = w.max(e);
        }
        if errs.iter().any(|e| e.is_nan() || *e > TOL) {
            return Err(format!(
                "{name}: sample {k} q = {q:?}: |fk − KDL| = {:e}, |J_geo − KDL| = {:e}, \
                 |J̇q̇ − KDL| = {:e} (tolerance {TOL:e})\n ours fk {fk}\n KDL fk {fk_kdl:?}\n \
                 ours J {j}\n KDL J {jac_kdl:?}",
                errs[0], errs[1], errs[2]
            ));
        }
    }
    Ok(worst)
}

#[test]
fn serial_kinematics_match_orocos_kdl() -> Result<(), String> {
    if let Some(why) = pykdl_missing() {
        let msg = format!(
            "serial_kdl: SKIPPED the Orocos KDL cross-check: {why}. \
             Install the Debian package python3-pykdl to run it."
        );
        if std::env::var_os("MOTIONGEN_REQUIRE_KDL").is_some_and(|v| v == "1") {
            return Err(format!("{msg} (MOTIONGEN_REQUIRE_KDL=1, so this fails)"));
        }
        // Straight to the process's stderr: libtest captures `eprintln!` of passing tests, and
        // a skip has to be visible in a plain `cargo test` run.
        let _ = writeln!(std::io::stderr(), "{msg}");
        return Ok(());
    }

    let ur5 = SerialModel::ur5();
    // UR5 placed and tooled arbitrarily, with joint offsets.
    let mut ur5_placed = ur5;
    ur5_placed.base = Isometry3::new(Vector3::new(0.3, -0.2, 0.75), Vector3::new(0.4, -1.3, 2.2));
    ur5_placed.tool = Isometry3::new(
        Vector3::new(0.02, -0.01, 0.15),
        Vector3::new(-0.7, 0.5, 0.1),
    );
    ur5_placed.theta_offset_rad = [0.1, -0.2, 0.3, -0.4, 0.5, -0.6];
    // A generic modified-DH arm (KDL: Frame::DH_Craig1989).
    let mut mdh = ur5_placed;
    mdh.convention = DhConvention::Modified;
    mdh.a_m = [0.05, 0.15, 0.6, 0.12, -0.05, 0.03];
    mdh.alpha_rad = [0.3, -FRAC_PI_2, 0.2, -FRAC_PI_2, FRAC_PI_2, -1.1];
    mdh.d_m = [0.4, 0.05, -0.02, 0.55, 0.0, 0.1];

    let cases = [
        ("UR5 (script's built-in model)", ur5, true, 1),
        ("UR5 with base, tool, offsets", ur5_placed, false, 2),
        ("modified-DH arm", mdh, false, 3),
    ];
    for (name, m, default_model, seed) in cases {
        let w = compare(name, &m, default_model, seed)?;
        println!(
            "serial_kdl: {name}: {N_SAMPLES} samples, max |fk − KDL| = {:e}, \
             max |J_geo − KDL| = {:e}, max |J̇q̇ − KDL| = {:e}",
            w[0], w[1], w[2]
        );
    }
    Ok(())
}
