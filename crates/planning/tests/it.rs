//! Integration tests of the planner (one test binary).

use motiongen_control::scenario::{parse_scenario, ScenarioFile};
use motiongen_kinematics::config::load_robot;
use motiongen_kinematics::hexapod::HexapodModel;
use motiongen_planning::{plan, PathSpec, PlanOptions};
use std::path::PathBuf;

fn repo(p: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(p)
}

fn milling(file: &str) -> (ScenarioFile, HexapodModel, PathSpec) {
    let text = std::fs::read_to_string(repo(file)).expect("scenario file");
    let s = parse_scenario(&text, file).expect("scenario");
    let spec = load_robot(&repo("config/robots/hexapod_icinco2021_traj.toml")).expect("robot");
    let m = *spec.model.as_hexapod().expect("hexapod");
    let p = PathSpec::from_scenario(&s).expect("multipoint");
    (s, m, p)
}

#[test]
fn explore() {
    let (s, m, path) = milling("config/scenarios/milling_bezel.toml");
    let opts = PlanOptions::default();
    let starts: Vec<Option<f64>> = std::iter::once(None)
        .chain(s.settings.iter().map(|st| Some(st.phi_z0_deg.to_radians())))
        .collect();
    for st in starts {
        let p = plan(&m, &path, st, &opts).expect("plans");
        println!(
            "start {:?}: max {:.1} grid {:.1} [2,7] {:.1} per-seg {:?} viol {} ratio {:.3} dur {:.3}/{:.3} stretch {:?} rounds {} time {:.3} (map {:.3}) grid {:?}",
            st.map(f64::to_degrees), p.max_cond, p.grid_max_cond, p.max_cond_on(2.0, 7.0),
            p.max_cond_per_segment.iter().map(|v| v.round()).collect::<Vec<_>>(),
            p.limit_violations, p.max_limit_ratio, p.duration_s, p.unscaled_duration_s,
            p.stretch, p.rounds, p.planning_time_s, p.map_time_s, p.grid_size
        );
        let maxdd = p
            .samples
            .iter()
            .fold(0.0f64, |a, x| a.max(x.phi_z_dd.abs()));
        let maxd = p.samples.iter().fold(0.0f64, |a, x| a.max(x.phi_z_d.abs()));
        println!(
            "   max phi_z_d {:.1} deg/s, max phi_z_dd {:.1} deg/s2",
            maxd.to_degrees(),
            maxdd.to_degrees()
        );
    }
}

#[test]
fn explore_speed() {
    use motiongen_planning::grid::{cond6_jacobi, CellEvaluator, WarmCond};
    use nalgebra::Vector6;
    let (_s, m, _path) = milling("config/scenarios/milling_bezel.toml");
    let ev = CellEvaluator::new(&m);
    let xs: Vec<Vector6<f64>> = (0..20000)
        .map(|k| {
            Vector6::new(
                -0.05,
                0.04,
                0.7,
                45f64.to_radians(),
                0.0,
                ((k % 360) as f64 - 180.0).to_radians(),
            )
        })
        .collect();
    let t = std::time::Instant::now();
    let mut acc = 0.0;
    let mut wc = WarmCond::new();
    for x in &xs {
        acc += ev.h(x, &mut wc).min(1e6);
    }
    println!("evaluator {:.2} us", t.elapsed().as_secs_f64() / 2e4 * 1e6);
    let t = std::time::Instant::now();
    for x in &xs {
        acc += m.cond_at(x).map(|v| v.0).unwrap_or(0.0).min(1e6);
    }
    println!("cond_at {:.2} us", t.elapsed().as_secs_f64() / 2e4 * 1e6);
    let t = std::time::Instant::now();
    for x in &xs {
        let p = m.ik(x).unwrap();
        let r = m.rates(&p, &Vector6::repeat(0.01)).unwrap();
        acc += r.qd[0] + cond6_jacobi(&m.jx_inv(&p)).min(1e6);
    }
    println!(
        "ik+rates+jacobi {:.2} us",
        t.elapsed().as_secs_f64() / 2e4 * 1e6
    );
    let t = std::time::Instant::now();
    for x in &xs {
        let p = m.ik(x).unwrap();
        acc += p.q[0];
    }
    println!("ik {:.2} us {acc}", t.elapsed().as_secs_f64() / 2e4 * 1e6);
}

#[test]
fn explore_cond_speed() {
    use motiongen_planning::grid::cond6_jacobi;
    use nalgebra::Vector6;
    let (_s, m, _path) = milling("config/scenarios/milling_bezel.toml");
    let js: Vec<_> = (0..20000)
        .map(|k| {
            let x = Vector6::new(
                -0.05,
                0.04,
                0.7,
                45f64.to_radians(),
                0.0,
                ((k % 360) as f64 - 180.0).to_radians(),
            );
            m.jx_inv(&m.ik(&x).unwrap())
        })
        .collect();
    let mut acc = 0.0;
    let t = std::time::Instant::now();
    for j in &js {
        acc += cond6_jacobi(j).min(1e6);
    }
    println!("jacobi {:.2} us", t.elapsed().as_secs_f64() / 2e4 * 1e6);
    let t = std::time::Instant::now();
    for j in &js {
        acc += motiongen_kinematics::criteria::cond6(j).min(1e6);
    }
    println!("svd {:.2} us", t.elapsed().as_secs_f64() / 2e4 * 1e6);
    let t = std::time::Instant::now();
    for j in &js {
        let e = (j.transpose() * j).symmetric_eigenvalues();
        acc += (e.max() / e.min()).sqrt().min(1e6);
    }
    println!(
        "symeig {:.2} us {acc}",
        t.elapsed().as_secs_f64() / 2e4 * 1e6
    );
}

#[test]
fn explore_worst() {
    let (_s, m, path) = milling("config/scenarios/milling_bezel.toml");
    let opts = PlanOptions {
        max_rounds: 1,
        ..Default::default()
    };
    for st in [None, Some(45f64.to_radians())] {
        let p = plan(&m, &path, st, &opts).expect("plans");
        let mut v: Vec<_> = p.samples.iter().collect();
        v.sort_by(|a, b| b.limit_ratio.total_cmp(&a.limit_ratio));
        let mut last_t = -1.0;
        let mut shown = 0;
        for x in v {
            if (x.t_s - last_t).abs() < 0.2 {
                continue;
            }
            last_t = x.t_s;
            println!(
                "t {:.3} s {:.4} ratio {:.3} phi {:.2} phid {:.2} phidd {:.1} cond {:.1}",
                x.t_s,
                x.s,
                x.limit_ratio,
                x.phi_z.to_degrees(),
                x.phi_z_d.to_degrees(),
                x.phi_z_dd.to_degrees(),
                x.cond
            );
            shown += 1;
            if shown > 12 {
                break;
            }
        }
        let dd: Vec<_> = p
            .samples
            .iter()
            .filter(|x| x.phi_z_dd.abs().to_degrees() > 200.0)
            .map(|x| (x.t_s * 1000.0).round() / 1000.0)
            .collect();
        println!(
            "phidd>200: {} samples, first {:?}",
            dd.len(),
            &dd[..dd.len().min(20)]
        );
    }
}

#[test]
fn explore_diag() {
    let (_s, m, path) = milling("config/scenarios/milling_bezel.toml");
    let opts = PlanOptions {
        max_rounds: 1,
        ..Default::default()
    };
    for st in [None, Some(45f64.to_radians())] {
        let p = plan(&m, &path, st, &opts).expect("plans");
        let mut v: Vec<_> = p.samples.iter().collect();
        v.sort_by(|a, b| b.limit_ratio.total_cmp(&a.limit_ratio));
        let mut shown: Vec<f64> = vec![];
        for x in v {
            if shown.iter().any(|t| (x.t_s - t).abs() < 0.2) {
                continue;
            }
            shown.push(x.t_s);
            let xx = nalgebra::Vector6::new(x.y[0], x.y[1], x.y[2], x.y[3], x.y[4], x.phi_z);
            let pose = m.ik(&xx).unwrap();
            let xd = nalgebra::Vector6::new(x.yd[0], x.yd[1], x.yd[2], x.yd[3], x.yd[4], x.phi_z_d);
            let xdd = nalgebra::Vector6::new(
                x.ydd[0], x.ydd[1], x.ydd[2], x.ydd[3], x.ydd[4], x.phi_z_dd,
            );
            let r = m.rates(&pose, &xd).unwrap();
            let qdd = r.jtilde_inv * xdd + r.qdd_vp;
            let lim = m.joint_limits();
            let (mut wi, mut wr, mut kind) = (0, 0.0, "");
            for i in 0..36 {
                let a = r.qd[i].abs() / lim.qd_max[i];
                let b = qdd[i].abs() / lim.qdd_max[i];
                if a > wr {
                    wr = a;
                    wi = i;
                    kind = "qd";
                }
                if b > wr {
                    wr = b;
                    wi = i;
                    kind = "qdd";
                }
            }
            let s5: Vec<String> = (0..6)
                .map(|l| {
                    format!(
                        "{:.0}/{:.0}",
                        pose.q[6 * l + 1].to_degrees(),
                        pose.q[6 * l + 4].to_degrees()
                    )
                })
                .collect();
            let j6max = (0..36)
                .filter(|i| i % 6 != 2)
                .map(|i| r.jtilde_inv[(i, 5)].abs())
                .fold(0.0, f64::max);
            println!("T {:.3} s {:.4} ratio {:.3} phi {:.1} phid {:.1} phidd {:.0} cond {:.0} joint {wi} {kind} q2/q5 {:?} J6 {:.2}", x.t_s, x.s, x.limit_ratio, x.phi_z.to_degrees(), x.phi_z_d.to_degrees(), x.phi_z_dd.to_degrees(), x.cond, s5, j6max);
            if shown.len() > 6 {
                break;
            }
        }
    }
}

#[test]
fn explore2() {
    let (s, m, path) = milling("config/scenarios/milling_bezel.toml");
    let env = |k: &str, d: f64| {
        std::env::var(k)
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(d)
    };
    let mut opts = PlanOptions::default();
    opts.passive_margin_deg = env("PM", opts.passive_margin_deg);
    opts.tube_slack = env("SL", opts.tube_slack);
    opts.max_rounds = env("RO", opts.max_rounds as f64) as usize;
    opts.max_phi_rate_deg_s = env("RATE", opts.max_phi_rate_deg_s);
    opts.smoothing_sigma_s = env("SIG", opts.smoothing_sigma_s);
    opts.fairing_iterations = env("FAIR", opts.fairing_iterations as f64) as usize;
    opts.rate_margin = env("RM", opts.rate_margin);
    opts.rate_stride = env("STR", opts.rate_stride as f64) as usize;
    let starts: Vec<Option<f64>> = std::iter::once(None)
        .chain(
            s.settings
                .iter()
                .skip(1)
                .take(3)
                .map(|st| Some(st.phi_z0_deg.to_radians())),
        )
        .collect();
    for st in starts {
        let p = plan(&m, &path, st, &opts).expect("plans");
        let maxdd = p
            .samples
            .iter()
            .fold(0.0f64, |a, x| a.max(x.phi_z_dd.abs()));
        let worst = p
            .samples
            .iter()
            .max_by(|a, b| a.limit_ratio.total_cmp(&b.limit_ratio))
            .unwrap();
        println!(
            "S {:?}: max {:.1} grid {:.1} [2,7] {:.1} seg {:?} viol {} ratio {:.3}@{:.3} dur {:.3} stretch {:?} rounds {} time {:.2} map {:.2} dd {:.0}",
            st.map(|v| v.to_degrees().round()), p.max_cond, p.grid_max_cond, p.max_cond_on(2.0, 7.0),
            p.max_cond_per_segment.iter().map(|v| v.round()).collect::<Vec<_>>(),
            p.limit_violations, p.max_limit_ratio, worst.t_s, p.duration_s,
            p.stretch.iter().map(|v| (v * 100.0).round() / 100.0).collect::<Vec<_>>(), p.rounds, p.planning_time_s, p.map_time_s, maxdd.to_degrees()
        );
    }
}

#[test]
fn explore_dd() {
    let (_s, m, path) = milling("config/scenarios/milling_bezel.toml");
    let opts = PlanOptions {
        max_rounds: 1,
        ..Default::default()
    };
    let p = plan(&m, &path, None, &opts).expect("plans");
    let mut v: Vec<_> = p.samples.iter().collect();
    v.sort_by(|a, b| b.phi_z_dd.abs().total_cmp(&a.phi_z_dd.abs()));
    let mut shown: Vec<f64> = vec![];
    for x in v {
        if shown.iter().any(|t| (x.t_s - t).abs() < 0.3) {
            continue;
        }
        shown.push(x.t_s);
        if shown.len() > 10 {
            break;
        }
        let k0 = (x.t_s * 1000.0).round() as usize;
        let seq: Vec<String> = (k0.saturating_sub(150)..(k0 + 150).min(p.samples.len()))
            .step_by(30)
            .map(|k| format!("{:.2}", p.samples[k].phi_z.to_degrees()))
            .collect();
        println!(
            "DD t {:.3} s {:.4} dd {:.0} d {:.1} ratio {:.2} phi seq {:?}",
            x.t_s,
            x.s,
            x.phi_z_dd.to_degrees(),
            x.phi_z_d.to_degrees(),
            x.limit_ratio,
            seq
        );
    }
}

#[test]
fn explore_class() {
    let (_s, m, path) = milling("config/scenarios/milling_bezel.toml");
    let env = |k: &str, d: f64| {
        std::env::var(k)
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(d)
    };
    let opts = PlanOptions {
        max_rounds: env("RO", 1.0) as usize,
        ..Default::default()
    };
    for st in [None, Some(45f64.to_radians())] {
        let p = plan(&m, &path, st, &opts).expect("plans");
        let mut segs = vec![[0usize; 3]; 7];
        let mut vel_where: Vec<(f64, f64, f64)> = vec![];
        for x in &p.samples {
            if x.limit_ratio <= 1.0 {
                continue;
            }
            let k = (x.s.floor() as usize).min(6);
            let frac = x.s - k as f64;
            let ramp = frac < 0.002 || frac > 0.998;
            let c = if x.vel_ratio > 1.0 {
                0
            } else if ramp {
                1
            } else {
                2
            };
            segs[k][c] += 1;
            if c != 1 && vel_where.last().is_none_or(|l| (x.s - l.0).abs() > 0.02) {
                let xx = nalgebra::Vector6::new(x.y[0], x.y[1], x.y[2], x.y[3], x.y[4], x.phi_z);
                let pose = m.ik(&xx).unwrap();
                let xd =
                    nalgebra::Vector6::new(x.yd[0], x.yd[1], x.yd[2], x.yd[3], x.yd[4], x.phi_z_d);
                let r = m.rates(&pose, &xd).unwrap();
                let lim = m.joint_limits();
                let qdr = (0..36)
                    .map(|i| r.qd[i].abs() / lim.qd_max[i])
                    .fold(0.0, f64::max);
                let vpr = (0..36)
                    .map(|i| r.qdd_vp[i].abs() / lim.qdd_max[i])
                    .fold(0.0, f64::max);
                println!(
                    "C    s {:.3} phi {:.1} phid {:.1} ratio {:.2} qd {:.2} vp {:.2}",
                    x.s,
                    x.phi_z.to_degrees(),
                    x.phi_z_d.to_degrees(),
                    x.limit_ratio,
                    qdr,
                    vpr
                );
                vel_where.push((x.s, x.phi_z.to_degrees(), x.limit_ratio));
            }
        }
        println!(
            "C {:?} viol {} [vel, ramp-acc, other-acc] per seg {:?} stretch {:?}",
            st.map(f64::to_degrees),
            p.limit_violations,
            segs,
            p.stretch
        );
        println!(
            "C   where {:?}",
            vel_where
                .iter()
                .map(|v| format!("s{:.3} phi{:.0} r{:.2}", v.0, v.1, v.2))
                .collect::<Vec<_>>()
        );
    }
}
