//! Integration tests of the planner (one test binary): the DP against brute force, the milling
//! plan's figures, an independent sample-by-sample limit check (IK recomputed, q̇ and q̈ by
//! finite differences of the samples), C² continuity of φz*, and the named errors.

use motiongen_control::scenario::{parse_scenario, ScenarioFile};
use motiongen_kinematics::config::load_robot;
use motiongen_kinematics::hexapod::{HexapodModel, NQ};
use motiongen_planning::dp::{solve, DpProblem};
use motiongen_planning::grid::y_at_s;
use motiongen_planning::{plan, PathSpec, Plan, PlanError, PlanOptions};
use nalgebra::{Vector5, Vector6};
use std::path::PathBuf;
use std::sync::OnceLock;

#[path = "it/arm.rs"]
mod arm;

fn repo(p: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(p)
}

fn scenario(file: &str) -> (ScenarioFile, HexapodModel) {
    let text = std::fs::read_to_string(repo(file)).expect("scenario file");
    let s = parse_scenario(&text, file).expect("scenario");
    let spec = load_robot(&repo("config/robots/hexapod_icinco2021_traj.toml")).expect("robot");
    (s, *spec.model.as_hexapod().expect("hexapod"))
}

const MILLING: &str = "config/scenarios/milling_bezel.toml";

/// The free-start milling plan, planned once for the tests that inspect it.
fn free_plan() -> &'static (HexapodModel, PathSpec, Plan) {
    static P: OnceLock<(HexapodModel, PathSpec, Plan)> = OnceLock::new();
    P.get_or_init(|| {
        let (s, m) = scenario(MILLING);
        let path = PathSpec::from_scenario(&s).expect("multipoint");
        let p = plan(&m, &path, None, &PlanOptions::default()).expect("plans");
        (m, path, p)
    })
}

fn lcg(seed: &mut u64) -> f64 {
    *seed = seed
        .wrapping_mul(6_364_136_223_846_793_005)
        .wrapping_add(1_442_695_040_888_963_407);
    (*seed >> 11) as f64 / (1u64 << 53) as f64
}

/// Every row sequence of a grid with |Δrow| ≤ reach, as (rows, max h, Σ w·h); paths through an
/// excluded cell are left out.
fn all_paths(
    h: &[f64],
    n_phi: usize,
    w: &[f64],
    reach: usize,
    start: Option<usize>,
) -> Vec<(Vec<usize>, f64, f64)> {
    let n_s = h.len() / n_phi;
    let mut out = Vec::new();
    let mut stack: Vec<Vec<usize>> = match start {
        Some(j) => vec![vec![j]],
        None => (0..n_phi).map(|j| vec![j]).collect(),
    };
    while let Some(p) = stack.pop() {
        let i = p.len() - 1;
        if !h[i * n_phi + p[i]].is_finite() {
            continue;
        }
        if p.len() == n_s {
            let mx = p
                .iter()
                .enumerate()
                .map(|(i, &j)| h[i * n_phi + j])
                .fold(0.0, f64::max);
            let int = p
                .iter()
                .enumerate()
                .map(|(i, &j)| w[i] * h[i * n_phi + j])
                .sum();
            out.push((p, mx, int));
            continue;
        }
        let j = p[i];
        for jn in j.saturating_sub(reach)..=(j + reach).min(n_phi - 1) {
            let mut q = p.clone();
            q.push(jn);
            stack.push(q);
        }
    }
    out
}

#[test]
fn dp_equals_brute_force_minimax_on_small_grids() {
    let mut seed = 11;
    let (n_s, n_phi) = (6, 5);
    for case in 0..300 {
        let reach = 1 + case % 2;
        // Few distinct values, so that ties in the maximum are common.
        let h: Vec<f64> = (0..n_s * n_phi)
            .map(|_| {
                let r = lcg(&mut seed);
                if r < 0.12 {
                    f64::INFINITY
                } else {
                    (1.0 + (r * 8.0).floor()) * 10.0
                }
            })
            .collect();
        let w: Vec<f64> = (0..n_s).map(|_| 0.5 + lcg(&mut seed)).collect();
        let reach_v = vec![reach; n_s - 1];
        for start in [None, Some(case % n_phi)] {
            let sol = solve(&DpProblem {
                h: &h,
                n_phi,
                weights: &w,
                reach: &reach_v,
                start,
                rates: None,
            });
            let paths = all_paths(&h, n_phi, &w, reach, start);
            let Some(sol) = sol else {
                assert!(
                    paths.is_empty(),
                    "case {case}: the DP found no path, brute force {}",
                    paths.len()
                );
                continue;
            };
            let best_max = paths.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
            assert_eq!(sol.max_h, best_max, "case {case} {start:?}: minimax");
            // Brute-force suffix values B*(i, j): min over continuations of their max h.
            let mut bstar = vec![f64::INFINITY; n_s * n_phi];
            for j in 0..n_phi {
                for i in 0..n_s {
                    for p in all_paths(&h[i * n_phi..], n_phi, &w[i..], reach, Some(j)) {
                        bstar[i * n_phi + j] = bstar[i * n_phi + j].min(p.1);
                    }
                }
            }
            // The DP's objective: every suffix from column i + 1 is the best achievable from
            // the row at column i; among such paths, the smallest integral.
            let suffix_ok = |p: &Vec<usize>| {
                (0..n_s - 1).all(|i| {
                    let j = p[i];
                    let best = (j.saturating_sub(reach)..=(j + reach).min(n_phi - 1))
                        .map(|jn| bstar[(i + 1) * n_phi + jn])
                        .fold(f64::INFINITY, f64::min);
                    let m = (i + 1..n_s)
                        .map(|k| h[k * n_phi + p[k]])
                        .fold(0.0, f64::max);
                    m == best
                })
            };
            let best_first = match start {
                Some(j) => bstar[j],
                None => best_max,
            };
            let best_int = paths
                .iter()
                .filter(|p| p.1 == best_first && suffix_ok(&p.0))
                .map(|p| p.2)
                .fold(f64::INFINITY, f64::min);
            assert!(
                suffix_ok(&sol.rows),
                "case {case}: a suffix of the DP path is not minimax"
            );
            assert!(
                (sol.integral - best_int).abs() <= 1e-9 * best_int,
                "case {case}: integral {} vs {best_int}",
                sol.integral
            );
            if let Some(j) = start {
                assert_eq!(sol.rows[0], j);
            }
        }
    }
}

/// A row of figures for one start.
fn figures(name: &str, p: &Plan) -> String {
    format!(
        "{name}: start {:.1} deg, max cond {:.1} (grid {:.1}), s in [2,7] {:.1}, per segment {:?}, \
         {} samples outside a limit (max ratio {:.3}), duration {:.3} s (as given {:.3} s), \
         stretch {:?}, {} rounds, planning {:.2} s (map {:.2} s)",
        p.start_phi_z_rad.to_degrees(),
        p.max_cond,
        p.grid_max_cond,
        p.max_cond_on(2.0, 7.0),
        p.max_cond_per_segment.iter().map(|v| v.round()).collect::<Vec<_>>(),
        p.limit_violations,
        p.max_limit_ratio,
        p.duration_s,
        p.unscaled_duration_s,
        p.stretch.iter().map(|v| (v * 100.0).round() / 100.0).collect::<Vec<_>>(),
        p.rounds,
        p.planning_time_s,
        p.map_time_s
    )
}

/// The local method's max cond per segment (issue 10, `motiongen simulate`, set 1 … set 4):
/// s ∈ [1, 2] 315–316, s ∈ [5, 6] 546–548.
const LOCAL_1_2: f64 = 315.0;
const LOCAL_5_6: f64 = 546.0;

#[test]
fn milling_plan_free_start() {
    let (s, _) = scenario(MILLING);
    // The paper's timing: 10 ms acceleration and jerk times.
    match &s.task {
        motiongen_control::scenario::TaskSpec::Multipoint {
            t_acc_s, t_jerk_s, ..
        } => {
            assert_eq!((*t_acc_s, *t_jerk_s), (0.01, 0.01));
        }
        _ => panic!("multipoint expected"),
    }
    let (_, _, p) = free_plan();
    println!("{}", figures("free start", p));
    assert_eq!(p.limit_violations, 0);
    assert!(p.max_limit_ratio <= 1.0);
    assert_eq!(p.max_cond_per_segment.len(), 7);
    assert!(p.max_cond.is_finite());
    // Not the issue's ≤ 150: the map's corridors at s ≈ 1.5 and s ≈ 5.4 that give 145 need
    // passive-joint rates above 45 °/s (see the README of this crate's report). What the plan
    // must still do: beat the local method where it meets its dead end.
    assert!(
        p.max_cond_per_segment[5] < LOCAL_5_6,
        "{:?}",
        p.max_cond_per_segment
    );
    assert!(p.max_cond_per_segment[1] <= LOCAL_1_2 * 1.01);
    assert!(p.duration_s >= p.unscaled_duration_s && p.duration_s < p.unscaled_duration_s + 1.0);
}

#[test]
fn milling_plan_table3_starts() {
    let (s, m) = scenario(MILLING);
    let path = PathSpec::from_scenario(&s).expect("multipoint");
    let mut seen: Vec<f64> = Vec::new();
    for st in &s.settings {
        if seen.contains(&st.phi_z0_deg) {
            continue;
        }
        seen.push(st.phi_z0_deg);
        let p = plan(
            &m,
            &path,
            Some(st.phi_z0_deg.to_radians()),
            &PlanOptions::default(),
        )
        .expect("plans");
        println!(
            "{}",
            figures(&format!("{} (phi_z0 {} deg)", st.name, st.phi_z0_deg), &p)
        );
        assert!((p.samples[0].phi_z - st.phi_z0_deg.to_radians()).abs() < 1e-12);
        assert_eq!(p.limit_violations, 0, "{}", st.name);
        assert!(p.max_cond_per_segment[5] < LOCAL_5_6, "{}", st.name);
    }
}

/// docs/faults.md ("Gaps and findings"): segments 0–1 alone (waypoints 0–2, 14 s) from a fixed
/// start φz. With 1062 columns on 14 s the rate bound ⌊ω_max·Δt/step⌋ was 0 rows per column:
/// the DP could never leave the start row (45°: max cond 2.5·10⁶ through the singularity at
/// s ≈ 1.6; −30° and 90°: `NoFeasiblePath`), and the free start was the best constant row
/// (370). The planner now takes fewer columns on a short path (`MIN_REACH_ROWS`): every
/// Table 3 start gives the free start's figure, starts exactly at its φz, inside every limit.
#[test]
fn fixed_start_on_segments_0_1_leaves_its_row() {
    let (s, m) = scenario(MILLING);
    let mut path = PathSpec::from_scenario(&s).expect("multipoint");
    path.waypoints.truncate(3);
    path.phi_z_hints_rad.truncate(3);
    let opts = PlanOptions::default();
    let free = plan(&m, &path, None, &opts).expect("free start plans");
    println!("{}", figures("segments 0-1, free start", &free));
    assert_eq!(free.limit_violations, 0);
    // The local settings' 315 on s ∈ [1, 2]; the whole-path plan's 312 there.
    assert!(free.max_cond < LOCAL_1_2, "free start {}", free.max_cond);
    let mut starts: Vec<f64> = s.settings.iter().map(|x| x.phi_z0_deg).collect();
    starts.sort_by(f64::total_cmp);
    starts.dedup();
    for deg in starts {
        let start = deg.to_radians();
        let p =
            plan(&m, &path, Some(start), &opts).unwrap_or_else(|e| panic!("start {deg} deg: {e}"));
        println!("{}", figures(&format!("segments 0-1, start {deg} deg"), &p));
        assert!((p.samples[0].phi_z - start).abs() < 1e-12, "start {deg}");
        assert_eq!(p.start_phi_z_rad, p.samples[0].phi_z);
        assert_eq!(p.limit_violations, 0, "start {deg}");
        assert!(
            p.max_cond <= 1.05 * free.max_cond,
            "start {deg}: max cond {} vs free {}",
            p.max_cond,
            free.max_cond
        );
        // The map's minimax from the start cell is the free start's (the corridor is reached).
        assert!(p.grid_max_cond <= 1.01 * free.grid_max_cond, "start {deg}");
    }
}

/// Milling segment 0 alone (5 s) with the daemon's job options (`limit_margin` 0.9) from the
/// Table 3 starts: on the fewer columns of a short path the DP turns φz at full rate from −30°
/// and 90° (47 and 53 samples outside a limit); the planner then also plans on the dense grid
/// (φz held: max cond 89.2 and 99.2, inside every limit) and returns the better plan.
#[test]
fn short_path_falls_back_to_the_dense_grid_when_the_coarse_plan_leaves_a_limit() {
    let (s, m) = scenario(MILLING);
    let mut path = PathSpec::from_scenario(&s).expect("multipoint");
    path.waypoints.truncate(2);
    path.phi_z_hints_rad.truncate(2);
    let opts = PlanOptions {
        limit_margin: 0.9,
        ..PlanOptions::default()
    };
    for deg in [-30.0f64, 45.0, 90.0] {
        let p = plan(&m, &path, Some(deg.to_radians()), &opts).expect("plans");
        println!("{}", figures(&format!("segment 0, start {deg} deg"), &p));
        assert_eq!(p.limit_violations, 0, "start {deg}");
        assert!((p.samples[0].phi_z - deg.to_radians()).abs() < 1e-12);
        assert!(p.max_cond < 100.0, "start {deg}: {}", p.max_cond);
    }
}

/// The check's reuse between rounds (`verify::check_all_reusing`): with the previous round's
/// samples of the same inputs every sample is taken over; with φz* changed after t = 8 s the
/// samples before are taken over and the result equals a full check of the new reference
/// (limit ratios, velocity ratios, violations exactly; cond to the warm start's rounding).
#[test]
fn the_check_reuses_exactly_the_unchanged_samples() {
    use motiongen_planning::smooth::QuinticHermite;
    use motiongen_planning::verify::{check_all, check_all_reusing};
    let (s, m) = scenario(MILLING);
    let mut path = PathSpec::from_scenario(&s).expect("multipoint");
    path.waypoints.truncate(3);
    path.phi_z_hints_rad.truncate(3);
    let timing = path.timing(&[1.5, 2.5]).expect("timing");
    let knots: Vec<f64> = (0..=300)
        .map(|i| timing.duration_s() * i as f64 / 300.0)
        .collect();
    let x1: Vec<f64> = knots
        .iter()
        .map(|&t| (30.0 + 10.0 * (0.2 * t).sin()).to_radians())
        .collect();
    let phi1 = QuinticHermite::through(&knots, &x1);
    let full1 = check_all(&m, &timing, &phi1, path.dt_s, 2);
    assert_eq!(full1.reused, 0);
    let again = check_all_reusing(&m, &timing, &phi1, path.dt_s, 2, &full1.samples, None);
    assert_eq!(again.reused, full1.samples.len());
    assert_eq!(again.samples, full1.samples);
    assert_eq!(again.violations, full1.violations);
    let x2: Vec<f64> = knots
        .iter()
        .zip(&x1)
        .map(|(&t, &x)| if t > 8.0 { x + 0.02 } else { x })
        .collect();
    let phi2 = QuinticHermite::through(&knots, &x2);
    let full2 = check_all(&m, &timing, &phi2, path.dt_s, 2);
    let part2 = check_all_reusing(&m, &timing, &phi2, path.dt_s, 3, &full1.samples, None);
    println!(
        "{} samples, {} taken over, {} / {} outside a limit",
        full2.samples.len(),
        part2.reused,
        part2.violations,
        full2.violations
    );
    assert!(part2.reused > 7000 && part2.reused < full2.samples.len() - 5000);
    assert_eq!(part2.violations, full2.violations);
    assert_eq!(part2.worst_ratio, full2.worst_ratio);
    for (a, b) in part2.samples.iter().zip(&full2.samples) {
        assert_eq!(
            (a.t_s, a.phi_z, a.limit_ratio, a.vel_ratio),
            (b.t_s, b.phi_z, b.limit_ratio, b.vel_ratio)
        );
        assert!(
            (a.cond - b.cond).abs() <= 1e-9 * b.cond,
            "{} vs {}",
            a.cond,
            b.cond
        );
    }
    // A sparse check (the intermediate rounds'): the ramp windows densely, every 8th sample
    // elsewhere. What it evaluates equals the full check; what it skips is marked and neither
    // counted nor taken over; a full check after it takes over what it evaluated and equals
    // the full check again.
    use motiongen_planning::verify::{evaluated, Sparse};
    let windows: Vec<(f64, f64)> = (0..2)
        .flat_map(|k| {
            let t0 = timing.waypoint_arrival_s(k).unwrap();
            let t1 = timing.waypoint_arrival_s(k + 1).unwrap();
            [(t0, t0 + 0.1), (t1 - 0.1, t1)]
        })
        .collect();
    let sparse = Sparse {
        stride: 8,
        windows,
        refine_above: f64::INFINITY,
    };
    let sp = check_all_reusing(&m, &timing, &phi2, path.dt_s, 2, &[], Some(&sparse));
    let n_eval = sp.samples.iter().filter(|x| evaluated(x)).count();
    println!(
        "sparse: {n_eval} of {} evaluated, {} / {} outside a limit",
        sp.samples.len(),
        sp.violations,
        full2.violations
    );
    assert!(n_eval > sp.samples.len() / 8 && n_eval < sp.samples.len() / 6);
    assert!(sp.violations <= full2.violations);
    for (a, b) in sp.samples.iter().zip(&full2.samples) {
        if evaluated(a) {
            assert_eq!((a.t_s, a.s, a.phi_z), (b.t_s, b.s, b.phi_z));
            assert_eq!((a.limit_ratio, a.vel_ratio), (b.limit_ratio, b.vel_ratio));
        } else {
            // Skipped: no results, and no inputs unless it preceded an evaluated sample.
            assert!(a.cond.is_nan() && a.vel_ratio.is_nan());
            assert!(a.t_s.is_nan() || (a.t_s, a.s, a.phi_z) == (b.t_s, b.s, b.phi_z));
        }
    }
    for k in 0..sp.samples.len() {
        let t = k as f64 * path.dt_s;
        let dense = sparse.windows.iter().any(|w| w.0 <= t && t <= w.1);
        assert!(
            !dense || evaluated(&sp.samples[k]),
            "sample {k} in a ramp window skipped"
        );
    }
    // With the refinement around samples above 0.9 of a limit (the planner's margin): every
    // violation of the full check is found, each with the full check's ratio.
    let refined = Sparse {
        refine_above: 0.9,
        ..sparse.clone()
    };
    let sr = check_all_reusing(&m, &timing, &phi2, path.dt_s, 2, &[], Some(&refined));
    let n_ref = sr.samples.iter().filter(|x| evaluated(x)).count();
    println!(
        "refined: {n_ref} evaluated, {} outside a limit",
        sr.violations
    );
    assert_eq!(sr.violations, full2.violations);
    assert!(n_ref < sp.samples.len() / 4);
    for (a, b) in sr.samples.iter().zip(&full2.samples) {
        if evaluated(a) {
            assert_eq!((a.limit_ratio, a.vel_ratio), (b.limit_ratio, b.vel_ratio));
        }
    }
    let after_none = check_all_reusing(&m, &timing, &phi2, path.dt_s, 2, &sp.samples, None);
    // Every evaluated sample is taken over, except where its predecessor (skipped) lies in
    // the block before (1024 samples per block): its inputs are not known there.
    let blocks = sp.samples.len().div_ceil(1024);
    assert!(after_none.reused <= n_eval && after_none.reused + blocks >= n_eval);
    assert_eq!(after_none.violations, full2.violations);
    for (a, b) in after_none.samples.iter().zip(&full2.samples) {
        assert_eq!((a.limit_ratio, a.vel_ratio), (b.limit_ratio, b.vel_ratio));
    }
}

/// Unwrap the revolute joints (atan2 angles) along the samples.
fn unwrap(prev: &[f64; NQ], q: &mut [f64; NQ]) {
    for i in 0..NQ {
        if i % 6 != 2 {
            q[i] += ((prev[i] - q[i]) / std::f64::consts::TAU).round() * std::f64::consts::TAU;
        }
    }
}

#[test]
fn every_sample_inside_the_limits_by_finite_differences() {
    let (m, path, p) = free_plan();
    let lim = m.joint_limits();
    let dt = path.dt_s;
    // Recompute q = IK(y, φz*) at every sample, independently of the planner's rates.
    let mut qs: Vec<[f64; NQ]> = Vec::with_capacity(p.samples.len());
    for (k, x) in p.samples.iter().enumerate() {
        assert!((x.t_s - k as f64 * dt).abs() < 1e-9);
        // The task is on the straight line of its segment.
        let y = Vector5::from_column_slice(&x.y);
        assert!(
            (y - y_at_s(&path.waypoints, x.s)).amax() < 1e-9,
            "t {}",
            x.t_s
        );
        let pose = m
            .ik(&Vector6::new(
                x.y[0], x.y[1], x.y[2], x.y[3], x.y[4], x.phi_z,
            ))
            .expect("IK at every sample");
        let mut q = [0.0; NQ];
        q.copy_from_slice(pose.q.as_slice());
        if let Some(prev) = qs.last() {
            unwrap(prev, &mut q);
        }
        for (i, v) in q.iter().enumerate() {
            assert!(
                *v >= lim.q_min[i] && *v <= lim.q_max[i],
                "t {} joint {i} position",
                x.t_s
            );
        }
        qs.push(q);
    }
    // Central differences: q̇ and q̈ averaged over ±1 ms. The plan keeps 2 % of each limit free
    // (limit_margin 0.98); the finite differences must stay inside the limits themselves.
    let (mut worst_qd, mut worst_qdd) = (0.0f64, 0.0f64);
    for w in qs.windows(3) {
        let (a, b, c) = (&w[0], &w[1], &w[2]);
        for i in 0..NQ {
            let qd = (c[i] - a[i]) / (2.0 * dt);
            let qdd = (c[i] - 2.0 * b[i] + a[i]) / (dt * dt);
            worst_qd = worst_qd.max(qd.abs() / lim.qd_max[i]);
            worst_qdd = worst_qdd.max(qdd.abs() / lim.qdd_max[i]);
        }
    }
    println!("finite differences over {} samples: max |qd|/qd_max {worst_qd:.4}, max |qdd|/qdd_max {worst_qdd:.4}", qs.len());
    assert!(worst_qd <= 1.0 && worst_qdd <= 1.0);
    // Start and end at rest.
    assert!(qs[1].iter().zip(&qs[0]).all(|(a, b)| (a - b).abs() < 1e-6));
}

#[test]
fn phi_z_reference_is_c2() {
    let (_, path, p) = free_plan();
    let dt = path.dt_s;
    let s = &p.samples;
    let max_dd = s.iter().fold(0.0f64, |a, x| a.max(x.phi_z_dd.abs()));
    let max_d = s.iter().fold(0.0f64, |a, x| a.max(x.phi_z_d.abs()));
    let mut max_jump_dd = 0.0f64;
    for k in 1..s.len() - 1 {
        // Velocity and acceleration are the derivatives of the samples…
        let fd_d = (s[k + 1].phi_z - s[k - 1].phi_z) / (2.0 * dt);
        let fd_dd = (s[k + 1].phi_z - 2.0 * s[k].phi_z + s[k - 1].phi_z) / (dt * dt);
        assert!(
            (fd_d - s[k].phi_z_d).abs() < 1e-3 * max_d.max(1.0),
            "t {}",
            s[k].t_s
        );
        // (The difference quotient differs from φ̈ by at most about the change of φ̈ over the
        // stencil: the jerk is bounded, not zero.)
        let jump = (s[k + 1].phi_z_dd - s[k].phi_z_dd)
            .abs()
            .max((s[k].phi_z_dd - s[k - 1].phi_z_dd).abs());
        assert!(
            (fd_dd - s[k].phi_z_dd).abs() <= jump + 1e-6,
            "t {}: {fd_dd} vs {}",
            s[k].t_s,
            s[k].phi_z_dd
        );
        // …and have no jumps: |Δφ̇| ≤ max|φ̈|·dt, |Δφ̈| bounded (a bounded jerk).
        assert!((s[k + 1].phi_z_d - s[k].phi_z_d).abs() <= max_dd * dt * 1.01);
        max_jump_dd = max_jump_dd.max((s[k + 1].phi_z_dd - s[k].phi_z_dd).abs());
    }
    println!(
        "phi_z*: max |rate| {:.1} deg/s, max |acc| {:.1} deg/s^2, max |acc step| per 1 ms {:.2} deg/s^2",
        max_d.to_degrees(),
        max_dd.to_degrees(),
        max_jump_dd.to_degrees()
    );
    // Continuous acceleration: no 1 ms step of φ̈ comes near its range (a jump would). The
    // jerk is largest on the short knot intervals next to a waypoint column (~14 % measured).
    assert!(max_jump_dd <= 0.2 * max_dd, "{max_jump_dd} vs {max_dd}");
    let (first, last) = (s[0], s[s.len() - 1]);
    assert_eq!((first.phi_z_d, first.phi_z_dd), (0.0, 0.0));
    assert_eq!((last.phi_z_d, last.phi_z_dd), (0.0, 0.0));
}

#[test]
fn bad_inputs_give_their_named_errors() {
    let (s, m) = scenario(MILLING);
    let good = PathSpec::from_scenario(&s).expect("multipoint");
    // Small grids: the errors are found before or in the first round.
    let opts = PlanOptions {
        columns: 60,
        phi_step_deg: 5.0,
        max_rounds: 1,
        ..Default::default()
    };
    let err = |p: &PathSpec, st: Option<f64>, o: &PlanOptions| {
        plan(&m, p, st, o).map(|_| ()).unwrap_err()
    };
    let mut p = good.clone();
    p.waypoints.clear();
    p.phi_z_hints_rad.clear();
    assert_eq!(err(&p, None, &opts), PlanError::EmptyPath);
    let mut p = good.clone();
    p.waypoints.truncate(1);
    p.phi_z_hints_rad.truncate(1);
    assert_eq!(err(&p, None, &opts), PlanError::TooFewWaypoints);
    let mut p = good.clone();
    p.waypoints[3][1] = f64::NAN;
    assert_eq!(err(&p, None, &opts), PlanError::NonFiniteWaypoint);
    let mut p = good.clone();
    p.phi_z_hints_rad[2] = f64::INFINITY;
    assert_eq!(err(&p, None, &opts), PlanError::NonFiniteWaypoint);
    let mut p = good.clone();
    p.phi_z_hints_rad.pop();
    assert_eq!(err(&p, None, &opts), PlanError::HintsMismatch);
    for bad in [0.0, -1.0, f64::NAN] {
        let mut p = good.clone();
        p.v_max_m_s = bad;
        assert_eq!(err(&p, None, &opts), PlanError::InvalidLimits);
        let mut p = good.clone();
        p.t_jerk_s = bad;
        assert_eq!(err(&p, None, &opts), PlanError::InvalidLimits);
    }
    assert_eq!(err(&good, Some(f64::NAN), &opts), PlanError::NonFiniteStart);
    assert_eq!(
        err(&good, Some(f64::INFINITY), &opts),
        PlanError::NonFiniteStart
    );
    // Unreachable: 3 m away (every leg beyond its 1.2 m stroke), and in the gimbal lock.
    let mut p = good.clone();
    p.waypoints[4][2] = 3.0;
    assert_eq!(err(&p, None, &opts), PlanError::UnreachableWaypoint);
    let mut p = good.clone();
    p.waypoints[2][4] = std::f64::consts::FRAC_PI_2;
    assert_eq!(err(&p, None, &opts), PlanError::UnreachableWaypoint);
    // A start φz that puts a leg outside its stroke at the first waypoint (found by a sweep).
    let y0 = good.waypoints[0];
    let bad_start = (0..360)
        .map(|d| (d as f64 - 180.0).to_radians())
        .find(|&phi| {
            !m.cond_at(&Vector6::new(y0[0], y0[1], y0[2], y0[3], y0[4], phi))
                .is_ok_and(|v| v.1)
        });
    if let Some(phi) = bad_start {
        assert_eq!(err(&good, Some(phi), &opts), PlanError::StartInfeasible);
    }
    // With φz frozen (a rate bound of 0.001 °/s: no row change between columns) a fixed
    // start must stay put for the whole path; some starts cannot.
    let frozen = PlanOptions {
        max_phi_rate_deg_s: 1e-3,
        ..opts
    };
    let no_path = (0..24).any(|d| {
        let phi = (d as f64 * 15.0 - 180.0).to_radians();
        matches!(
            plan(&m, &good, Some(phi), &frozen),
            Err(PlanError::NoFeasiblePath)
        )
    });
    assert!(no_path, "no start gave NoFeasiblePath with a frozen phi_z");
    for o in [
        PlanOptions { columns: 1, ..opts },
        PlanOptions {
            phi_step_deg: 0.0,
            ..opts
        },
        PlanOptions {
            limit_margin: 1.5,
            ..opts
        },
        PlanOptions { threads: 0, ..opts },
        PlanOptions {
            max_phi_rate_deg_s: f64::NAN,
            ..opts
        },
    ] {
        assert_eq!(err(&good, None, &o), PlanError::InvalidOptions);
    }
    // A static scenario is not a path.
    let (st, _) = scenario("config/scenarios/static_case1.toml");
    assert_eq!(PathSpec::from_scenario(&st), Err(PlanError::NotMultipoint));
    // Codes are stable and distinct.
    let all = [
        PlanError::EmptyPath,
        PlanError::TooFewWaypoints,
        PlanError::NonFiniteWaypoint,
        PlanError::HintsMismatch,
        PlanError::InvalidLimits,
        PlanError::NonFiniteStart,
        PlanError::UnreachableWaypoint,
        PlanError::StartInfeasible,
        PlanError::NoFeasiblePath,
        PlanError::InvalidOptions,
        PlanError::NotMultipoint,
    ];
    for (k, e) in all.iter().enumerate() {
        assert_eq!(e.code() as usize, k + 1);
        assert!(!e.describe().is_empty());
    }
}

/// Why the plan does not reach the 150 / 225: without the per-cell rate intervals
/// (only |Δφz| ≤ ω_max·Δt, the estimate model) the DP finds the map's 145-corridor, but
/// following it needs passive-joint velocities above 45 °/s in the cruise phases, where no
/// stretching of the acceleration phases helps (the velocity part of the limit ratio > 1).
#[test]
fn the_map_corridor_below_150_breaks_the_passive_velocity_limits() {
    let (s, m) = scenario(MILLING);
    let path = PathSpec::from_scenario(&s).expect("multipoint");
    let opts = PlanOptions {
        rate_stride: 0,
        max_rounds: 1,
        ..Default::default()
    };
    for start in [None, Some(45f64.to_radians())] {
        let p = plan(&m, &path, start, &opts).expect("plans");
        let vel_bound = p.samples.iter().filter(|x| x.vel_ratio > 1.0).count();
        let worst_vel = p.samples.iter().fold(0.0f64, |a, x| a.max(x.vel_ratio));
        println!(
            "without the rate model, start {:?}: {} ; samples with |qd| (or the velocity-product qdd) beyond a limit: {vel_bound}, worst ratio {worst_vel:.2}",
            start.map(f64::to_degrees),
            figures("", &p)
        );
        assert!(vel_bound > 0);
        if start.is_none() {
            assert!(p.grid_max_cond <= 150.0, "{}", p.grid_max_cond);
        } else {
            assert!(p.max_cond_on(2.0, 7.0) <= 225.0);
        }
    }
}

/// The local layer on the plan (issue 10 item 2): set2's controller, with φz*(t) of the free-start
/// plan as its reference, runs the milling path with the plan's conditioning — max h within 2 %
/// of the plan's (the local set2 alone: 547), every command inside every q, q̇, q̈ limit, the task
/// tracked exactly, φz on the plan — and from a start 10° off the plan it joins it (the
/// tracking law) without leaving a limit.
#[test]
fn the_local_layer_follows_the_plan() {
    use motiongen_control::nullspace::ReferenceGains;
    use motiongen_control::scenario::simulate_with;
    use motiongen_planning::simulate_plan;
    let (m, _, p) = free_plan();
    let (s, _) = scenario(MILLING);
    let set2 = s.settings.iter().find(|x| x.name == "set2").expect("set2");
    let params = set2.params(s.dt_s).expect("params");
    let r = simulate_plan(m, p, &params, ReferenceGains::DEFAULT).expect("runs");
    assert!(r.error.is_none(), "{:?}", r.error);
    let max_cond = r.samples.iter().fold(0.0f64, |a, x| a.max(x.cond));
    let max_task = r.samples.iter().fold(0.0f64, |a, x| a.max(x.task_error));
    let max_dev = r
        .samples
        .iter()
        .zip(&p.samples)
        .fold(0.0f64, |a, (x, y)| a.max((x.phi_z_rad - y.phi_z).abs()));
    println!(
        "on the plan: max cond {max_cond:.1} (plan {:.1}), {} limit violations, max task error {max_task:.1e}, max |phi_z - phi_z*| {:.2e} deg",
        p.max_cond,
        r.limit_violations,
        max_dev.to_degrees()
    );
    assert_eq!(r.samples.len(), p.samples.len());
    assert_eq!(r.limit_violations, 0);
    assert!(max_task < 1e-9, "task error {max_task:e}");
    assert!(
        max_cond <= 1.02 * p.max_cond,
        "max cond {max_cond} vs plan {}",
        p.max_cond
    );
    assert!(
        max_dev.to_degrees() < 0.5,
        "phi_z off the plan by {} deg",
        max_dev.to_degrees()
    );

    // 10° off the plan at the start (at rest): the tracking law brings φz onto it.
    let off = 10f64.to_radians();
    let r = simulate_with(
        m,
        p.samples.len(),
        &params,
        p.start_phi_z_rad + off,
        ReferenceGains::DEFAULT,
        |k| {
            let x = &p.samples[k];
            (x.task_setpoint(), x.s, Some(x.phi_z_reference()))
        },
    )
    .expect("runs");
    assert!(r.error.is_none(), "{:?}", r.error);
    let dev_after = |t: f64| {
        r.samples
            .iter()
            .zip(&p.samples)
            .filter(|(x, _)| x.t_s >= t)
            .fold(0.0f64, |a, (x, y)| a.max((x.phi_z_rad - y.phi_z).abs()))
            .to_degrees()
    };
    let max_cond = r.samples.iter().fold(0.0f64, |a, x| a.max(x.cond));
    println!(
        "10 deg off: max |phi_z - phi_z*| after 0.5 s {:.3} deg, after 2 s {:.2e} deg; max cond {max_cond:.1}; {} limit violations",
        dev_after(0.5),
        dev_after(2.0),
        r.limit_violations
    );
    assert_eq!(r.limit_violations, 0);
    assert!(
        dev_after(2.0) < 0.5,
        "not on the plan 2 s later: {} deg",
        dev_after(2.0)
    );
    assert!(max_cond <= 1.02 * p.max_cond, "max cond {max_cond}");
}

/// The two bounds of every planning call (crate docs "Bounds"): a path whose timing needs more
/// samples than allowed is refused before anything is computed (v_max = 1e-6 m/s on the
/// milling path: ≈ 10⁸ samples of 184 bytes, 18 GB, were it planned), and a planning time limit
/// ends the milling plan (≈ 1.4 s unbounded) soon after the limit, inside the map, a round or
/// a check, with the planner's worker threads joined.
#[test]
fn sample_and_time_bounds_refuse_by_name_before_allocating_and_soon_after_the_limit() {
    let (s, m) = scenario(MILLING);
    let good = PathSpec::from_scenario(&s).expect("multipoint");
    let mut slow = good.clone();
    slow.v_max_m_s = 1e-6;
    slow.v_max_rad_s = 1e-6;
    let bounded = PlanOptions {
        max_samples: 200_000,
        ..Default::default()
    };
    let t0 = std::time::Instant::now();
    assert_eq!(
        plan(&m, &slow, None, &bounded).map(|_| ()),
        Err(PlanError::TooManySamples)
    );
    let refuse_s = t0.elapsed().as_secs_f64();
    // The milling path itself (63 237 samples) is below the bound; 60 000 is below it.
    let tight = PlanOptions {
        max_samples: 60_000,
        ..Default::default()
    };
    assert_eq!(
        plan(&m, &good, None, &tight).map(|_| ()),
        Err(PlanError::TooManySamples)
    );
    // Time: the limits below the unbounded planning time end it with TimeLimit.
    let mut ends = Vec::new();
    for limit_s in [0.02, 0.3] {
        let opts = PlanOptions {
            max_planning_time_s: limit_s,
            ..Default::default()
        };
        let t0 = std::time::Instant::now();
        let r = plan(&m, &good, None, &opts).map(|_| ());
        let took = t0.elapsed().as_secs_f64();
        assert_eq!(r, Err(PlanError::TimeLimit), "limit {limit_s} s");
        ends.push((limit_s, took));
    }
    println!(
        "refused 1e-6 m/s in {:.2} ms; time limits (limit s, ended after s): {ends:?}",
        refuse_s * 1e3
    );
    assert!(refuse_s < 0.1, "{refuse_s} s");
    for (limit, took) in ends {
        assert!(took >= limit, "ended before its limit: {took} < {limit}");
        // Generous for a noisy 2-core VM: one block (a few ms) plus scheduling.
        assert!(took < limit + 0.5, "ended {took} s after a {limit} s limit");
    }
    // Invalid bounds are options errors.
    for o in [
        PlanOptions {
            max_samples: 1,
            ..Default::default()
        },
        PlanOptions {
            max_planning_time_s: 0.0,
            ..Default::default()
        },
        PlanOptions {
            max_planning_time_s: f64::NAN,
            ..Default::default()
        },
    ] {
        assert_eq!(
            plan(&m, &good, None, &o).map(|_| ()),
            Err(PlanError::InvalidOptions)
        );
    }
}
