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
