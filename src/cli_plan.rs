//! `motiongen plan`: the global φz plan of a scenario's multipoint path (motiongen-planning),
//! as JSON or a human summary, and the plan's 1 ms samples as CSV. Argument checks (deg in, SI
//! inside) and file output live here; the planning itself is `motiongen_planning::plan`.

use motiongen::cli_offline::load_scenario;
use motiongen_planning::{plan as make_plan, PathSpec, Plan, PlanOptions};
use serde_json::json;
use std::fmt::Write as _;
use std::path::Path;

const DEG: f64 = std::f64::consts::PI / 180.0;

/// One CSV row per 1 ms sample: t_s, s, the task (mm, deg) and φz* (deg) with its rates,
/// cond and the limit ratios.
fn csv(p: &Plan) -> String {
    let mut txt = String::from(
        "t_s,s,x_mm,y_mm,z_mm,phi_x_deg,phi_y_deg,phi_z_deg,phi_z_d_deg_s,phi_z_dd_deg_s2,cond,limit_ratio\n",
    );
    for x in &p.samples {
        let _ = writeln!(
            txt,
            "{:.3},{:.6},{:.4},{:.4},{:.4},{:.5},{:.5},{:.5},{:.4},{:.3},{:.4},{:.4}",
            x.t_s,
            x.s,
            x.y[0] * 1e3,
            x.y[1] * 1e3,
            x.y[2] * 1e3,
            x.y[3] / DEG,
            x.y[4] / DEG,
            x.phi_z / DEG,
            x.phi_z_d / DEG,
            x.phi_z_dd / DEG,
            x.cond,
            x.limit_ratio
        );
    }
    txt
}

/// `motiongen plan --scenario F [--start-phi-z DEG] [--out plan.csv] [--json]`.
pub fn plan(
    scenario: &Path,
    start_phi_z_deg: Option<f64>,
    out: Option<&Path>,
    json_out: bool,
) -> Result<(), String> {
    if start_phi_z_deg.is_some_and(|v| !v.is_finite()) {
        return Err("plan: --start-phi-z must be a finite angle in deg".into());
    }
    let (s, m, _traj) = load_scenario(scenario)?;
    let path = PathSpec::from_scenario(&s).map_err(|e| format!("plan: {e}"))?;
    let opts = PlanOptions::default();
    let p = make_plan(&m, &path, start_phi_z_deg.map(|d| d * DEG), &opts)
        .map_err(|e| format!("plan: {e} (code {})", e.code()))?;
    if let Some(f) = out {
        std::fs::write(f, csv(&p)).map_err(|e| format!("{}: {e}", f.display()))?;
    }
    let max_2_7 = p.max_cond_on(2.0, 7.0);
    if json_out {
        println!(
            "{}",
            json!({
                "duration_s": p.duration_s,
                "max_cond": p.max_cond,
                "max_cond_per_segment": p.max_cond_per_segment,
                "planning_time_s": p.planning_time_s,
                "limit_violations": p.limit_violations,
                "unscaled_duration_s": p.unscaled_duration_s,
                "max_cond_s2_7": max_2_7,
                "grid_max_cond": p.grid_max_cond,
                "max_limit_ratio": p.max_limit_ratio,
                "start_phi_z_deg": p.start_phi_z_rad / DEG,
                "stretch": p.stretch,
                "rounds": p.rounds,
                "map_time_s": p.map_time_s,
                "grid": [p.grid_size.0, p.grid_size.1],
                "samples": p.samples.len(),
            })
        );
    } else {
        println!(
            "{}: global phi_z plan ({} samples of 1 ms)",
            s.name,
            p.samples.len()
        );
        println!(
            "  start phi_z {:.1} deg ({}), duration {:.3} s (as given {:.3} s), {} round(s), {:.2} s planning ({:.2} s map {} x {})",
            p.start_phi_z_rad / DEG,
            if start_phi_z_deg.is_some() { "fixed" } else { "chosen" },
            p.duration_s,
            p.unscaled_duration_s,
            p.rounds,
            p.planning_time_s,
            p.map_time_s,
            p.grid_size.0,
            p.grid_size.1
        );
        println!(
            "  max cond {:.1} (grid {:.1}), on s in [2,7] {:.1}; samples outside a q/qd/qdd limit: {} (max ratio {:.3})",
            p.max_cond, p.grid_max_cond, max_2_7, p.limit_violations, p.max_limit_ratio
        );
        let segs: Vec<String> = p
            .max_cond_per_segment
            .iter()
            .enumerate()
            .map(|(k, v)| format!("[{k},{}] {v:.0}", k + 1))
            .collect();
        println!("  max cond per segment: {}", segs.join(", "));
        let st: Vec<String> = p.stretch.iter().map(|f| format!("{f:.2}")).collect();
        println!("  stretch per segment: {}", st.join(", "));
        if let Some(f) = out {
            println!("  wrote {}", f.display());
        }
    }
    Ok(())
}

/// `motiongen simulate --scenario F [--setting NAME] --global [--out F.csv] [--json]`: each
/// chosen setting planned globally with its own φz0 as the fixed start, then its controller run
/// on the plan with φz*(t) as the reference (`motiongen_planning::simulate_plan`, the law in
/// `motiongen_control::nullspace`); beside it the setting's local run on the same path. Output:
/// per setting the local and the global max cond (whole path and per waypoint segment), limit
/// violations and task error.
pub fn simulate_global(
    scenario: &Path,
    setting: Option<&str>,
    out: Option<&Path>,
    json_out: bool,
) -> Result<(), String> {
    use motiongen::cli_offline::{run_settings_with, suffixed, summary_json, write_run_csv};
    use motiongen_control::nullspace::ReferenceGains;
    let (s, m, traj) = load_scenario(scenario)?;
    let path = PathSpec::from_scenario(&s).map_err(|e| format!("simulate --global: {e}"))?;
    let chosen: Vec<_> = s
        .settings
        .iter()
        .filter(|st| setting.is_none_or(|n| n == st.name))
        .collect();
    if chosen.is_empty() {
        return Err(format!(
            "{}: no setting '{}'",
            scenario.display(),
            setting.unwrap_or("")
        ));
    }
    let locals = run_settings_with(&s, &m, &traj, setting, false)?;
    let n_seg = path.waypoints.len() - 1;
    let per_segment = |r: &motiongen_control::scenario::SimResult| -> Vec<f64> {
        (0..n_seg)
            .map(|k| {
                r.samples
                    .iter()
                    .filter(|x| x.s >= k as f64 && x.s <= (k + 1) as f64)
                    .fold(0.0f64, |a, x| a.max(x.cond))
            })
            .collect()
    };
    let mut rows = serde_json::Map::new();
    for st in &chosen {
        let params = st.params(s.dt_s)?;
        if !params.redundancy_enabled {
            // The non-redundant reference holds φz: there is nothing to plan.
            rows.insert(
                st.name.clone(),
                json!({"global": null, "note": "no redundancy (phi_z held): not planned"}),
            );
            continue;
        }
        let p = make_plan(
            &m,
            &path,
            Some(st.phi_z0_deg * DEG),
            &PlanOptions::default(),
        )
        .map_err(|e| {
            format!(
                "simulate --global {}: plan: {e} (code {})",
                st.name,
                e.code()
            )
        })?;
        let r = motiongen_planning::simulate_plan(&m, &p, &params, ReferenceGains::DEFAULT)
            .map_err(|e| format!("simulate --global {}: {e}", st.name))?;
        if let Some(f) = out {
            write_run_csv(&suffixed(f, &st.name, chosen.len() > 1), &r)?;
        }
        let local = locals
            .iter()
            .find(|(n, _)| *n == st.name)
            .map(|(_, r)| r)
            .ok_or("local run missing")?;
        let mut g = summary_json(&r);
        g["max_cond_per_segment"] = json!(per_segment(&r));
        g["plan_max_cond"] = json!(p.max_cond);
        g["planning_time_s"] = json!(p.planning_time_s);
        let mut l = summary_json(local);
        l["max_cond_per_segment"] = json!(per_segment(local));
        rows.insert(st.name.clone(), json!({"global": g, "local": l}));
    }
    if json_out {
        println!("{}", serde_json::Value::Object(rows));
        return Ok(());
    }
    println!(
        "{}: each setting on its global plan (start phi_z = its phi_z0) vs its local run",
        s.name
    );
    for (name, v) in &rows {
        if v["global"].is_null() {
            println!("  {name:<6} {}", v["note"].as_str().unwrap_or(""));
            continue;
        }
        let f = |k: &str, w: &str| v[w][k].as_f64().unwrap_or(f64::NAN);
        let segs = |w: &str| -> String {
            v[w]["max_cond_per_segment"]
                .as_array()
                .map(|a| {
                    a.iter()
                        .map(|x| format!("{:.0}", x.as_f64().unwrap_or(f64::NAN)))
                        .collect::<Vec<_>>()
                        .join("/")
                })
                .unwrap_or_default()
        };
        println!(
            "  {name:<6} local  max cond {:>7.1}  per segment {}  violations {}",
            f("max_cond", "local"),
            segs("local"),
            v["local"]["limit_violations"]
        );
        println!(
            "  {name:<6} global max cond {:>7.1}  per segment {}  violations {}  task error {:.1e}  (plan {:.1}, planned in {:.2} s)",
            f("max_cond", "global"),
            segs("global"),
            v["global"]["limit_violations"],
            f("max_task_error", "global"),
            f("plan_max_cond", "global"),
            f("planning_time_s", "global")
        );
    }
    Ok(())
}
