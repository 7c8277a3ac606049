//! The offline subcommands (check, sweep, kin, ik, simulate, map): argument parsing at the edge
//! (mm and deg in, SI inside), human tables and `--json`, CSV and PNG output. File I/O and
//! printing live here and nowhere below.

use motiongen_control::analysis;
use motiongen_control::scenario::{self, ScenarioFile, SimResult, TaskTrajectory};
use motiongen_kinematics::config::{load_robot, RobotModel, RobotSpec};
use motiongen_kinematics::hexapod::HexapodModel;
use nalgebra::{Vector5, Vector6};
use serde_json::json;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};

const DEG: f64 = std::f64::consts::PI / 180.0;

pub type CliResult = Result<(), String>;

/// Parse `n` comma-separated numbers.
pub fn parse_list(s: &str, n: usize, what: &str) -> Result<Vec<f64>, String> {
    let v: Result<Vec<f64>, _> = s.split(',').map(|t| t.trim().parse::<f64>()).collect();
    let v = v.map_err(|e| format!("{what}: '{s}' is not a list of numbers ({e})"))?;
    if v.len() != n {
        return Err(format!(
            "{what}: expected {n} comma-separated values, got {}",
            v.len()
        ));
    }
    if v.iter().any(|x| !x.is_finite()) {
        return Err(format!("{what}: values must be finite"));
    }
    Ok(v)
}

/// A task pose x_mm,y_mm,z_mm,phix_deg,phiy_deg → y (SI).
pub fn parse_task_pose(s: &str) -> Result<Vector5<f64>, String> {
    let v = parse_list(s, 5, "--pose (x_mm,y_mm,z_mm,phix_deg,phiy_deg)")?;
    if (90.0 - v[4].abs()) < 1.0 {
        return Err("--pose: phi_y within 1 deg of +-90 deg (Cardan gimbal lock)".into());
    }
    Ok(Vector5::new(
        v[0] * 1e-3,
        v[1] * 1e-3,
        v[2] * 1e-3,
        v[3] * DEG,
        v[4] * DEG,
    ))
}

pub fn load(path: &Path) -> Result<RobotSpec, String> {
    load_robot(path).map_err(|e| e.to_string())
}

fn hexapod(spec: &RobotSpec, path: &Path) -> Result<HexapodModel, String> {
    spec.model
        .as_hexapod()
        .copied()
        .ok_or_else(|| format!("{}: this command needs a hexapod model", path.display()))
}

fn write_file(path: &Path, text: &str) -> CliResult {
    std::fs::write(path, text).map_err(|e| format!("{}: {e}", path.display()))
}

pub fn check(robot: Option<&Path>, config: Option<&Path>) -> CliResult {
    if robot.is_none() && config.is_none() {
        return Err("check: give --robot FILE and/or --config FILE".into());
    }
    if let Some(p) = robot {
        let spec = load(p)?;
        println!("{}: ok — {} ({})", p.display(), spec.name, spec.description);
        match &spec.model {
            RobotModel::Hexapod(m) => {
                println!("  kind: 6-UPS hexapod, 36 joints (6 actuated prismatic)");
                for i in 0..6 {
                    let a = m.base_points_m[i] * 1e3;
                    let b = m.platform_points_m[i] * 1e3;
                    println!(
                        "  leg {}: A = ({:8.3}, {:8.3}, {:8.3}) mm   B = ({:8.3}, {:8.3}, {:8.3}) mm",
                        i + 1,
                        a.x,
                        a.y,
                        a.z,
                        b.x,
                        b.y,
                        b.z
                    );
                }
                let l = &m.limits;
                println!(
                    "  stroke {:.0}..{:.0} mm, |qd| <= {} m/s, |qdd| <= {} m/s^2; passive |qd| <= {:.1} deg/s, |qdd| <= {:.0} deg/s^2",
                    l.stroke_min_m * 1e3,
                    l.stroke_max_m * 1e3,
                    l.stroke_qd_max_m_s,
                    l.stroke_qdd_max_m_s2,
                    l.passive_qd_max_rad_s / DEG,
                    l.passive_qdd_max_rad_s2 / DEG
                );
                if spec.mounting.upside_down {
                    println!("  mounting: upside down (world placement only)");
                }
            }
            RobotModel::Serial(m) if m.chain.is_some() => {
                println!("  kind: 6R serial arm from a URDF (joint origins and axes)");
                for i in 0..6 {
                    println!(
                        "  joint {}: q in [{:.1}, {:.1}] deg  |qd| <= {:.1} deg/s  |qdd| <= {:.1} deg/s^2",
                        i + 1,
                        m.limits.q_min_rad[i] / DEG,
                        m.limits.q_max_rad[i] / DEG,
                        m.limits.qd_max_rad_s[i] / DEG,
                        m.limits.qdd_max_rad_s2[i] / DEG
                    );
                }
            }
            RobotModel::Serial(m) => {
                println!("  kind: 6R serial arm, {:?} DH", m.convention);
                for i in 0..6 {
                    println!(
                        "  joint {}: a = {:9.5} m  alpha = {:8.3} deg  d = {:9.5} m  q in [{:.1}, {:.1}] deg",
                        i + 1,
                        m.a_m[i],
                        m.alpha_rad[i] / DEG,
                        m.d_m[i],
                        m.limits.q_min_rad[i] / DEG,
                        m.limits.q_max_rad[i] / DEG
                    );
                }
            }
        }
    }
    if let Some(p) = config {
        crate::cli_daemon::check_config(p)?;
    }
    Ok(())
}

pub fn sweep(
    robot: &Path,
    pose: &str,
    (from, to, step): (f64, f64, f64),
    q0: Option<&str>,
    out: Option<&Path>,
    json_out: bool,
) -> CliResult {
    if step.is_nan() || step <= 0.0 || to.is_nan() || from.is_nan() || to <= from {
        return Err("sweep: need --to > --from and --step > 0".into());
    }
    let spec = load(robot)?;
    let y = parse_task_pose(pose)?;
    let (sw, arm) = match &spec.model {
        RobotModel::Hexapod(m) => (analysis::sweep(m, &y, from, to, step), false),
        RobotModel::Serial(m) => {
            let q0 = q0.ok_or_else(|| {
                format!(
                    "{}: a serial arm's sweep needs --q0 q1,..,q6 (rad): the IK branch to follow",
                    robot.display()
                )
            })?;
            let q0 = Vector6::from_column_slice(&parse_list(q0, 6, "--q0")?);
            (analysis::sweep_arm(m, &y, &q0, from, to, step), true)
        }
    };
    let (values, limits_what) = if arm {
        (&sw.joints_rad, "joint limits")
    } else {
        (&sw.leg_lengths_m, "stroke limits")
    };
    if let Some(p) = out {
        let mut s = if arm {
            String::from("phi_z_deg,cond,within_limits,q1_rad,q2_rad,q3_rad,q4_rad,q5_rad,q6_rad\n")
        } else {
            String::from("phi_z_deg,cond,within_limits,l1_m,l2_m,l3_m,l4_m,l5_m,l6_m\n")
        };
        for (k, l) in values.iter().enumerate() {
            let _ = writeln!(
                s,
                "{:.6},{:.9e},{},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6}",
                sw.phi_z_deg[k],
                sw.cond[k],
                sw.within_limits[k] as u8,
                l[0],
                l[1],
                l[2],
                l[3],
                l[4],
                l[5]
            );
        }
        write_file(p, &s)?;
    }
    if json_out {
        let j = json!({
            "phi_z_deg": sw.phi_z_deg,
            "cond": sw.cond.iter().map(|c| if c.is_finite() { *c } else { f64::MAX }).collect::<Vec<_>>(),
            "within_limits": sw.within_limits,
            "minima": sw.minima.iter().map(|m| json!({"phi_z_deg": m.phi_z_deg, "cond": m.cond})).collect::<Vec<_>>(),
            "singularities_deg": sw.singularities_deg,
        });
        println!("{j}");
        return Ok(());
    }
    let at0 = sw
        .phi_z_deg
        .iter()
        .position(|p| p.abs() < 0.5 * step)
        .map(|k| sw.cond[k]);
    let matrix = if arm { "J_x" } else { "J_x^-1" };
    println!(
        "sweep of h = cond({matrix}) over phi_z in [{from}, {to}] deg, step {step} deg ({} samples{})",
        sw.phi_z_deg.len(),
        if arm { ", on the IK branch of --q0" } else { "" }
    );
    if let Some(h) = at0 {
        println!("  cond at phi_z = 0:        {h:.1}");
    }
    let worst = sw
        .phi_z_deg
        .iter()
        .zip(&sw.cond)
        .fold((0.0, 0.0), |a, (p, c)| if *c > a.1 { (*p, *c) } else { a });
    println!(
        "  largest cond:             {:.4e} at phi_z = {:.1} deg",
        worst.1, worst.0
    );
    println!("  local minima:");
    let nearest = sw
        .minima
        .iter()
        .min_by(|a, b| a.phi_z_deg.abs().total_cmp(&b.phi_z_deg.abs()));
    for mn in &sw.minima {
        let tag = if Some(mn) == nearest {
            "  (nearest to 0)"
        } else {
            ""
        };
        println!(
            "    phi_z = {:8.2} deg   cond = {:8.2}{tag}",
            mn.phi_z_deg, mn.cond
        );
    }
    let kind = if arm {
        "singularities"
    } else {
        "type-II singularities"
    };
    println!("  {kind} (sign change of det {matrix}):");
    for s in &sw.singularities_deg {
        println!("    phi_z = {s:8.2} deg");
    }
    let bad = sw.within_limits.iter().filter(|ok| !**ok).count();
    let (lmin, lmax) = values
        .iter()
        .flatten()
        .filter(|v| v.is_finite())
        .fold((f64::MAX, f64::MIN), |a, l| (a.0.min(*l), a.1.max(*l)));
    if arm {
        let failed = sw.cond.iter().filter(|c| !c.is_finite()).count();
        println!(
            "  joints {:.1}..{:.1} deg; IK failed at {failed} samples; samples outside the {limits_what}: {bad}",
            lmin.to_degrees(),
            lmax.to_degrees()
        );
    } else {
        println!(
            "  leg lengths {:.1}..{:.1} mm; samples outside the {limits_what}: {bad}",
            lmin * 1e3,
            lmax * 1e3
        );
    }
    Ok(())
}

fn mat_json<const R: usize, const C: usize>(m: &nalgebra::SMatrix<f64, R, C>) -> serde_json::Value {
    json!((0..R)
        .map(|r| (0..C).map(|c| m[(r, c)]).collect::<Vec<_>>())
        .collect::<Vec<_>>())
}

pub fn kin(robot: &Path, q: Option<&str>, pose: Option<&str>, json_out: bool) -> CliResult {
    let spec = load(robot)?;
    match &spec.model {
        RobotModel::Serial(m) => {
            let q = q.ok_or("kin: a serial arm needs --q q1,..,q6 (rad)")?;
            let v = parse_list(q, 6, "--q")?;
            let qv = nalgebra::Vector6::from_column_slice(&v);
            let iso = m.fk(&qv);
            let t = iso.to_homogeneous();
            let x = m.fk_x(&qv);
            let jg = m.jacobian_geo(&qv);
            let jx = m.jacobian_x(&qv).map_err(|e| e.to_string())?;
            if json_out {
                println!(
                    "{}",
                    json!({"T": mat_json(&t), "cardan_xyz_rad": [x[3], x[4], x[5]], "J_geo": mat_json(&jg), "J_x": mat_json(&jx), "cond_J_x": motiongen_kinematics::criteria::cond6(&jx)})
                );
            } else {
                println!("T (flange incl. tool, base frame) =\n{t:.6}");
                println!(
                    "position = ({:.3}, {:.3}, {:.3}) mm, Cardan XYZ = ({:.4}, {:.4}, {:.4}) deg",
                    x[0] * 1e3,
                    x[1] * 1e3,
                    x[2] * 1e3,
                    x[3] / DEG,
                    x[4] / DEG,
                    x[5] / DEG
                );
                println!("J_geo =\n{jg:.6}J_x (Cardan rates) =\n{jx:.6}");
                println!(
                    "cond(J_x) = {:.4}",
                    motiongen_kinematics::criteria::cond6(&jx)
                );
            }
        }
        RobotModel::Hexapod(m) => {
            let p = pose
                .ok_or("kin: a hexapod needs --pose x_mm,y_mm,z_mm,phix_deg,phiy_deg,phiz_deg")?;
            let v = parse_list(p, 6, "--pose")?;
            let x = Vector6::new(
                v[0] * 1e-3,
                v[1] * 1e-3,
                v[2] * 1e-3,
                v[3] * DEG,
                v[4] * DEG,
                v[5] * DEG,
            );
            let pose = m.ik(&x).map_err(|e| format!("kin: {e}"))?;
            let jinv = m.jx_inv(&pose);
            let h = m.cond(&pose);
            let th = pose.theta_m();
            if json_out {
                println!(
                    "{}",
                    json!({"theta_m": th.as_slice(), "q": pose.q.as_slice(), "J_x_inv": mat_json(&jinv), "cond": h})
                );
            } else {
                println!("leg lengths theta = {:.5} m", th.transpose());
                println!("J_x^-1 (rows: legs; columns r_x, r_y, r_z, phi_x, phi_y, phi_z rates) =\n{jinv:.5}");
                println!("cond(J_x^-1) = {h:.4}");
                for leg in 0..6 {
                    let q = &pose.q.as_slice()[6 * leg..6 * leg + 6];
                    println!(
                        "  leg {}: U ({:8.3}, {:8.3}) deg  P {:.5} m  S ({:8.3}, {:8.3}, {:8.3}) deg",
                        leg + 1,
                        q[0] / DEG,
                        q[1] / DEG,
                        q[2],
                        q[3] / DEG,
                        q[4] / DEG,
                        q[5] / DEG
                    );
                }
            }
        }
    }
    Ok(())
}

pub fn ik(
    robot: &Path,
    pose: &str,
    phi_z_start: f64,
    q0: Option<&str>,
    method: &str,
    json_out: bool,
) -> CliResult {
    crate::cli_ik::ik(robot, pose, phi_z_start, q0, method, json_out)
}

/// Load a scenario file and its robot (path relative to the scenario).
pub fn load_scenario(path: &Path) -> Result<(ScenarioFile, HexapodModel, TaskTrajectory), String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let s =
        scenario::parse_scenario(&text, &path.display().to_string()).map_err(|e| e.to_string())?;
    let robot_path: PathBuf = path.parent().unwrap_or(Path::new(".")).join(&s.robot);
    let spec = load(&robot_path)?;
    let m = hexapod(&spec, &robot_path)?;
    let traj = TaskTrajectory::from_scenario(&s).map_err(|e| e.to_string())?;
    Ok((s, m, traj))
}

fn percentile(sorted: &[u64], p: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let k = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[k] as f64 * 1e-3
}

/// Summary of a run as JSON (also used by the README and tests).
pub fn summary_json(r: &SimResult) -> serde_json::Value {
    let last = r.samples.last();
    let mut c: Vec<u64> = r.samples.iter().map(|s| s.compute_ns).collect();
    c.sort_unstable();
    json!({
        "duration_s": last.map(|s| s.t_s).unwrap_or(0.0),
        "final_phi_z_deg": last.map(|s| s.phi_z_rad / DEG).unwrap_or(0.0),
        "final_cond": last.map(|s| s.cond).unwrap_or(0.0),
        "max_cond": r.samples.iter().map(|s| s.cond).fold(0.0, f64::max),
        "max_residual": r.samples.iter().map(|s| s.residual).fold(0.0, f64::max),
        "max_task_error": r.samples.iter().map(|s| s.task_error).fold(0.0, f64::max),
        "limit_violations": r.limit_violations,
        "task_infeasible_violations": r.task_infeasible_violations,
        "error": r.error.map(|(t, e)| format!("at t = {t:.3} s: {}", e.describe())),
        "time_scaling": r.time_scaling.as_ref().map(|ts| json!({
            "planned_duration_s": ts.planned_duration_s,
            "iterations": ts.iterations,
            "planned_violations": ts.planned_violations,
            "planned_infeasible_violations": ts.planned_infeasible_violations,
            "stretch": ts.stretch,
        })),
        "compute_us": {"median": percentile(&c, 0.5), "p99": percentile(&c, 0.99), "max": percentile(&c, 1.0)},
    })
}

/// One CSV row per sample of a run (t_s, s, φz, cond, θ, θ̇, θ̈, …).
pub fn write_run_csv(path: &Path, r: &SimResult) -> CliResult {
    let f = std::fs::File::create(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut w = std::io::BufWriter::new(f);
    let mut head = String::from("t_s,s,phi_z_deg,cond");
    for k in ["theta", "thetad", "thetadd"] {
        for i in 1..=6 {
            let unit = match k {
                "theta" => "m",
                "thetad" => "m_s",
                _ => "m_s2",
            };
            let _ = write!(head, ",{k}{i}_{unit}");
        }
    }
    head.push_str(",residual,task_error,flags,compute_ns\n");
    w.write_all(head.as_bytes()).map_err(|e| e.to_string())?;
    for s in &r.samples {
        let mut line = format!(
            "{:.3},{:.6},{:.6},{:.6e}",
            s.t_s,
            s.s,
            s.phi_z_rad / DEG,
            s.cond
        );
        for v in [s.cmd.theta(), s.cmd.thetad(), s.cmd.thetadd()] {
            for i in 0..6 {
                let _ = write!(line, ",{:.9}", v[i]);
            }
        }
        let _ = writeln!(
            line,
            ",{:.3e},{:.3e},{},{}",
            s.residual, s.task_error, s.flags, s.compute_ns
        );
        w.write_all(line.as_bytes()).map_err(|e| e.to_string())?;
    }
    w.flush().map_err(|e| e.to_string())
}

/// `p` with `-name` before its extension when several settings write files.
pub fn suffixed(p: &Path, name: &str, many: bool) -> PathBuf {
    if !many {
        return p.to_path_buf();
    }
    let stem = p.file_stem().and_then(|s| s.to_str()).unwrap_or("run");
    let ext = p.extension().and_then(|s| s.to_str()).unwrap_or("csv");
    p.with_file_name(format!("{stem}_{name}.{ext}"))
}

/// Run all (or one) settings of a scenario, as the scenario says (time-scaled or not), the
/// settings in parallel on two threads.
pub fn run_settings(
    s: &ScenarioFile,
    m: &HexapodModel,
    traj: &TaskTrajectory,
    only: Option<&str>,
) -> Result<Vec<(String, SimResult)>, String> {
    run_settings_with(s, m, traj, only, s.time_scaled())
}

/// As [`run_settings`]; `time_scaled = false` runs the plan as given (one run per setting).
pub fn run_settings_with(
    s: &ScenarioFile,
    m: &HexapodModel,
    traj: &TaskTrajectory,
    only: Option<&str>,
    time_scaled: bool,
) -> Result<Vec<(String, SimResult)>, String> {
    let chosen: Vec<&scenario::SettingSpec> = s
        .settings
        .iter()
        .filter(|st| only.is_none_or(|n| n == st.name))
        .collect();
    let run = |st: &scenario::SettingSpec| -> Result<(String, SimResult), String> {
        let r = if time_scaled {
            scenario::simulate_setting(s, m, traj, st)
        } else {
            let p = st.params(s.dt_s)?;
            scenario::simulate(m, traj, &p, st.phi_z0_deg * DEG)
        };
        r.map(|r| (st.name.clone(), r)).map_err(|e| e.to_string())
    };
    // Two workers take the settings in turn (the machines here have two cores).
    let next = std::sync::atomic::AtomicUsize::new(0);
    let mut results: Vec<Option<Result<(String, SimResult), String>>> =
        (0..chosen.len()).map(|_| None).collect();
    std::thread::scope(|sc| {
        let workers: Vec<_> = (0..2)
            .map(|_| {
                sc.spawn(|| {
                    let mut mine = Vec::new();
                    loop {
                        let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        let Some(st) = chosen.get(i) else { break };
                        mine.push((i, run(st)));
                    }
                    mine
                })
            })
            .collect();
        for w in workers {
            if let Ok(mine) = w.join() {
                for (i, r) in mine {
                    results[i] = Some(r);
                }
            }
        }
    });
    let mut out = Vec::new();
    for r in results {
        out.push(r.ok_or("a simulation thread panicked")??);
    }
    if out.is_empty() {
        let names: Vec<&str> = s.settings.iter().map(|x| x.name.as_str()).collect();
        return Err(format!(
            "no setting named '{}' (have: {})",
            only.unwrap_or(""),
            names.join(", ")
        ));
    }
    Ok(out)
}

pub fn simulate(
    path: &Path,
    setting: Option<&str>,
    out: Option<&Path>,
    plot: Option<&Path>,
    json_out: bool,
) -> CliResult {
    let (s, m, traj) = load_scenario(path)?;
    let runs = run_settings(&s, &m, &traj, setting)?;
    let many = runs.len() > 1;
    if let Some(p) = out {
        for (name, r) in &runs {
            write_run_csv(&suffixed(p, name, many), r)?;
        }
    }
    if let Some(p) = plot {
        let series: Vec<crate::plot::RunSeries> = runs
            .iter()
            .map(|(name, r)| crate::plot::RunSeries {
                name: name.clone(),
                t_s: r.samples.iter().map(|x| x.t_s).collect(),
                phi_z_deg: r.samples.iter().map(|x| x.phi_z_rad / DEG).collect(),
                cond: r.samples.iter().map(|x| x.cond).collect(),
            })
            .collect();
        crate::plot::plot_time_series(p, &format!("{}: h(t) and phi_z(t)", s.name), &series)?;
    }
    if json_out {
        if many {
            let mut obj = serde_json::Map::new();
            for (name, r) in &runs {
                obj.insert(name.clone(), summary_json(r));
            }
            println!("{}", serde_json::Value::Object(obj));
        } else {
            println!("{}", summary_json(&runs[0].1));
        }
        return Ok(());
    }
    println!("{} — {}", s.name, s.description);
    println!(
        "{:<8} {:>9} {:>12} {:>11} {:>11} {:>10} {:>10} {:>12} {:>12}",
        "setting",
        "duration",
        "final phi_z",
        "final cond",
        "max cond",
        "residual",
        "violations",
        "step median",
        "step max"
    );
    for (name, r) in &runs {
        let j = summary_json(r);
        println!(
            "{:<8} {:>8.3}s {:>10.2}deg {:>11.2} {:>11.4e} {:>10.1e} {:>10} {:>10.1}us {:>10.1}us",
            name,
            j["duration_s"].as_f64().unwrap_or(0.0),
            j["final_phi_z_deg"].as_f64().unwrap_or(0.0),
            j["final_cond"].as_f64().unwrap_or(0.0),
            j["max_cond"].as_f64().unwrap_or(0.0),
            j["max_residual"].as_f64().unwrap_or(0.0),
            r.limit_violations,
            j["compute_us"]["median"].as_f64().unwrap_or(0.0),
            j["compute_us"]["max"].as_f64().unwrap_or(0.0),
        );
        if let Some((t, e)) = r.error {
            println!("         stopped at t = {t:.3} s: {}", e.describe());
        }
        if r.limit_violations > 0 {
            println!(
                "         {} of the limit violations are samples where the task alone exceeds the joint limits for every phi_z",
                r.task_infeasible_violations
            );
        }
    }
    Ok(())
}

pub fn map(
    path: &Path,
    phi_step: f64,
    samples: usize,
    out: Option<&Path>,
    png: Option<&Path>,
    json_out: bool,
) -> CliResult {
    if !(phi_step > 0.0 && phi_step <= 90.0) || samples < 2 {
        return Err("map: need 0 < --phi-step <= 90 and --samples >= 2".into());
    }
    let (s, m, traj) = load_scenario(path)?;
    let threads = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(2);
    let t0 = std::time::Instant::now();
    let quiet = json_out;
    let progress = |d: usize, n: usize| {
        if !quiet && (d.is_multiple_of(20) || d == n) {
            eprint!(
                "\rmap: {d}/{n} path samples ({:.0} %)",
                100.0 * d as f64 / n as f64
            );
        }
    };
    let pm = analysis::perf_map(&m, &traj, samples, phi_step, threads, &progress);
    let time_s = t0.elapsed().as_secs_f64();
    if !quiet {
        eprintln!();
    }
    if let Some(p) = out {
        let mut txt = String::from("s,phi_z_deg,cond,violation\n");
        let n_phi = pm.phi_deg.len();
        for (i, sv) in pm.s.iter().enumerate() {
            for (j, ph) in pm.phi_deg.iter().enumerate() {
                let _ = writeln!(
                    txt,
                    "{sv:.5},{ph:.3},{:.6e},{}",
                    pm.cond[i * n_phi + j],
                    pm.violation[i * n_phi + j] as u8
                );
            }
        }
        write_file(p, &txt)?;
    }
    if let Some(p) = png {
        // The overlay: φz(s) of the plan as given (the time-scaled runs differ only where a
        // segment was stretched, not visibly here, and take 4–13 runs each).
        let runs = run_settings_with(&s, &m, &traj, None, false)?;
        let mut overlays: Vec<(String, Vec<(f64, f64)>)> = runs
            .iter()
            .map(|(name, r)| {
                (
                    name.clone(),
                    r.samples
                        .iter()
                        .step_by(20)
                        .map(|x| (x.s, x.phi_z_rad / DEG))
                        .collect(),
                )
            })
            .collect();
        // Beside the local settings: the global plan (`motiongen plan`, start φz free).
        let spec = motiongen_planning::PathSpec::from_scenario(&s)
            .map_err(|e| format!("map --png: the global plan: {e}"))?;
        let plan =
            motiongen_planning::plan(&m, &spec, None, &motiongen_planning::PlanOptions::default())
                .map_err(|e| format!("map --png: the global plan: {e} (code {})", e.code()))?;
        if !quiet {
            eprintln!(
                "map: global plan max cond {:.1} ({} samples outside a limit), planned in {:.2} s",
                plan.max_cond, plan.limit_violations, plan.planning_time_s
            );
        }
        overlays.push((
            format!("global plan (max cond {:.0})", plan.max_cond),
            plan.samples
                .iter()
                .step_by(20)
                .map(|x| (x.s, x.phi_z / DEG))
                .collect(),
        ));
        let map = crate::plot::PerfMap {
            s: pm.s.clone(),
            phi_deg: pm.phi_deg.clone(),
            cond: pm.cond.clone(),
            violation: pm.violation.clone(),
        };
        crate::plot::plot_map(
            p,
            &format!("{}: cond(J_x^-1) over s and phi_z", s.name),
            &map,
            &overlays,
        )?;
    }
    if json_out {
        println!(
            "{}",
            json!({"samples": pm.s.len(), "phi_values": pm.phi_deg.len(), "evaluations": pm.evaluations, "time_s": time_s, "threads": threads})
        );
    } else {
        println!(
            "map: {} path samples x {} phi_z values = {} evaluations in {:.3} s on {threads} threads",
            pm.s.len(),
            pm.phi_deg.len(),
            pm.evaluations,
            time_s
        );
    }
    Ok(())
}
