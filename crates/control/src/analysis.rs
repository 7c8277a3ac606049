//! Offline analysis over the redundant coordinate: φz sweeps of the criterion (local minima,
//! type-II singularities as refined sign changes of det J_x⁻¹, stroke-limit violations) and the
//! performance map of the paper's Fig. 5a (cond over path progress s and φz), computed on all
//! cores with scoped threads.
//!
//! For 6R arms ([`sweep_arm`], [`optimize_arm_phi_z`]) the IK is the seeded Newton iteration of
//! [`SerialModel::ik_seeded`], continued from sample to sample from a start configuration
//! (an arm has up to 8 IK branches: the one of the seed is followed).
//!
//! Offline tools: they allocate their result vectors; no I/O.

use crate::scenario::TaskTrajectory;
use motiongen_kinematics::criteria::{cond6, cond6_with_derivative};
use motiongen_kinematics::hexapod::HexapodModel;
use motiongen_kinematics::pointing::{PointingModel, ARM_GOAL_IK_MAX_ITER, ARM_IK_MAX_ITER};
use motiongen_kinematics::serial::SerialModel;
use nalgebra::{Vector5, Vector6};

const DEG: f64 = std::f64::consts::PI / 180.0;

/// A local minimum of h over φz.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Minimum {
    /// φz of the minimum, deg.
    pub phi_z_deg: f64,
    /// h there.
    pub cond: f64,
}

/// Result of a sweep.
#[derive(Clone, Debug, Default)]
pub struct Sweep {
    /// Sampled φz, deg.
    pub phi_z_deg: Vec<f64>,
    /// h = cond(J_x⁻¹) at each sample (+∞ where the IK fails).
    pub cond: Vec<f64>,
    /// All leg lengths within the stroke limits.
    pub within_limits: Vec<bool>,
    /// Leg lengths at each sample, m (hexapod; an arm's sweep fills `joints_rad` instead).
    pub leg_lengths_m: Vec<[f64; 6]>,
    /// Joint angles at each sample, rad (arm; NaN where the IK failed).
    pub joints_rad: Vec<[f64; 6]>,
    /// Local minima, refined by golden-section search.
    pub minima: Vec<Minimum>,
    /// Type-II singularities (sign changes of det J_x⁻¹), refined by bisection, deg.
    pub singularities_deg: Vec<f64>,
}

fn pose(y: &Vector5<f64>, phi_z_rad: f64) -> Vector6<f64> {
    Vector6::new(y[0], y[1], y[2], y[3], y[4], phi_z_rad)
}

fn h_at(m: &HexapodModel, y: &Vector5<f64>, phi_deg: f64) -> f64 {
    m.cond_at(&pose(y, phi_deg * DEG))
        .map(|v| v.0)
        .unwrap_or(f64::INFINITY)
}

fn det_at(m: &HexapodModel, y: &Vector5<f64>, phi_deg: f64) -> f64 {
    m.det_jx_inv_at(&pose(y, phi_deg * DEG)).unwrap_or(f64::NAN)
}

/// Golden-section search for a minimum of h on [a, b] (deg), bounded iterations.
pub fn golden_min(m: &HexapodModel, y: &Vector5<f64>, a: f64, b: f64) -> Minimum {
    golden(&|p| h_at(m, y, p), a, b)
}

/// Sweep h over φz ∈ [from, to] with `step` (deg) at task pose y.
pub fn sweep(
    m: &HexapodModel,
    y: &Vector5<f64>,
    from_deg: f64,
    to_deg: f64,
    step_deg: f64,
) -> Sweep {
    let n = (((to_deg - from_deg) / step_deg).round() as usize) + 1;
    let mut out = Sweep::default();
    let mut dets = Vec::with_capacity(n);
    for k in 0..n {
        let phi = from_deg + k as f64 * step_deg;
        let x = pose(y, phi * DEG);
        let (h, ok) = m.cond_at(&x).unwrap_or((f64::INFINITY, false));
        let l = m.leg_lengths_m(&x);
        out.phi_z_deg.push(phi);
        out.cond.push(h);
        out.within_limits.push(ok);
        out.leg_lengths_m.push([l[0], l[1], l[2], l[3], l[4], l[5]]);
        dets.push(det_at(m, y, phi));
    }
    for k in 1..n.saturating_sub(1) {
        let (a, b, c) = (out.cond[k - 1], out.cond[k], out.cond[k + 1]);
        if b < a && b <= c && b.is_finite() {
            out.minima
                .push(golden_min(m, y, out.phi_z_deg[k - 1], out.phi_z_deg[k + 1]));
        }
    }
    for k in 1..n {
        let (d0, d1) = (dets[k - 1], dets[k]);
        if d0.is_finite() && d1.is_finite() && d0.signum() != d1.signum() {
            let (mut a, mut b) = (out.phi_z_deg[k - 1], out.phi_z_deg[k]);
            let mut fa = d0;
            for _ in 0..60 {
                let c = 0.5 * (a + b);
                let fc = det_at(m, y, c);
                if fc.signum() == fa.signum() {
                    a = c;
                    fa = fc;
                } else {
                    b = c;
                }
            }
            out.singularities_deg.push(0.5 * (a + b));
        }
    }
    out
}

/// h = cond(J_x) of an arm at (y, φz) by the IK seeded with `seed`, and the joints (None where
/// the IK fails).
fn arm_h(
    m: &SerialModel,
    y: &Vector5<f64>,
    phi_deg: f64,
    seed: &Vector6<f64>,
    iters: usize,
) -> Option<(f64, Vector6<f64>, f64)> {
    let p = m.ik_seeded(&pose(y, phi_deg * DEG), seed, iters).ok()?;
    Some((cond6(&p.jx), p.q, p.jx.determinant()))
}

/// Sweep h = cond(J_x) of a 6R arm over φz ∈ [from, to] (deg, `step`) at task pose y on the IK
/// branch of `seed`: the IK at the sample nearest to the seed's own φz (FK) from the seed, then
/// continued sample by sample both ways. `within_limits`: every joint inside its limits;
/// singularities: sign changes of det J_x (refined by bisection); minima refined by golden
/// section, seeded from their neighbours.
pub fn sweep_arm(
    m: &SerialModel,
    y: &Vector5<f64>,
    seed: &Vector6<f64>,
    from_deg: f64,
    to_deg: f64,
    step_deg: f64,
) -> Sweep {
    let n = (((to_deg - from_deg) / step_deg).round() as usize) + 1;
    let mut out = Sweep {
        phi_z_deg: (0..n).map(|k| from_deg + k as f64 * step_deg).collect(),
        cond: vec![f64::INFINITY; n],
        within_limits: vec![false; n],
        joints_rad: vec![[f64::NAN; 6]; n],
        ..Default::default()
    };
    let mut dets = vec![f64::NAN; n];
    let phi_seed = m.fk_x(seed)[5] / DEG;
    let wrapped = |p: f64| p - 360.0 * ((p - phi_seed) / 360.0).round();
    let k0 = (0..n)
        .min_by(|a, b| {
            (wrapped(out.phi_z_deg[*a]) - phi_seed)
                .abs()
                .total_cmp(&(wrapped(out.phi_z_deg[*b]) - phi_seed).abs())
        })
        .unwrap_or(0);
    let mut put = |k: usize, seed: &Vector6<f64>, iters: usize| -> Option<Vector6<f64>> {
        let (h, q, det) = arm_h(m, y, out.phi_z_deg[k], seed, iters)?;
        out.cond[k] = h;
        out.within_limits[k] = m.q_inside_limits(&q);
        out.joints_rad[k] = [q[0], q[1], q[2], q[3], q[4], q[5]];
        dets[k] = det;
        Some(q)
    };
    if let Some(q0) = put(k0, seed, ARM_GOAL_IK_MAX_ITER) {
        // Continued both ways from k0, each sample seeded with its neighbour's joints.
        let up: &mut dyn Iterator<Item = usize> = &mut (k0 + 1..n);
        let down: &mut dyn Iterator<Item = usize> = &mut (0..k0).rev();
        for side in [up, down] {
            let mut q = q0;
            for k in side {
                match put(k, &q, ARM_IK_MAX_ITER) {
                    Some(v) => q = v,
                    None => break,
                }
            }
        }
    }
    let joints = |k: usize| Vector6::from_row_slice(&out.joints_rad[k]);
    for k in 1..n.saturating_sub(1) {
        let (a, b, c) = (out.cond[k - 1], out.cond[k], out.cond[k + 1]);
        if b < a && b <= c && b.is_finite() {
            let sk = joints(k);
            let h = |p: f64| arm_h(m, y, p, &sk, ARM_IK_MAX_ITER).map_or(f64::INFINITY, |v| v.0);
            out.minima
                .push(golden(&h, out.phi_z_deg[k - 1], out.phi_z_deg[k + 1]));
        }
    }
    for k in 1..n {
        let (d0, d1) = (dets[k - 1], dets[k]);
        if d0.is_finite() && d1.is_finite() && d0.signum() != d1.signum() {
            let sk = joints(k - 1);
            let det = |p: f64| arm_h(m, y, p, &sk, ARM_IK_MAX_ITER).map_or(f64::NAN, |v| v.2);
            let (mut a, mut b) = (out.phi_z_deg[k - 1], out.phi_z_deg[k]);
            for _ in 0..60 {
                let c = 0.5 * (a + b);
                let fc = det(c);
                if fc.is_nan() {
                    break;
                }
                if fc.signum() == d0.signum() {
                    a = c;
                } else {
                    b = c;
                }
            }
            out.singularities_deg.push(0.5 * (a + b));
        }
    }
    out
}

/// Golden-section search for a minimum of `h` on [a, b] (deg), bounded iterations.
pub fn golden(h: &dyn Fn(f64) -> f64, mut a: f64, mut b: f64) -> Minimum {
    let g = 0.5 * (5f64.sqrt() - 1.0);
    let mut c = b - g * (b - a);
    let mut d = a + g * (b - a);
    let (mut fc, mut fd) = (h(c), h(d));
    for _ in 0..80 {
        if (b - a).abs() < 1e-9 {
            break;
        }
        if fc < fd {
            b = d;
            d = c;
            fd = fc;
            c = b - g * (b - a);
            fc = h(c);
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + g * (b - a);
            fd = h(d);
        }
    }
    let x = 0.5 * (a + b);
    Minimum {
        phi_z_deg: x,
        cond: h(x),
    }
}

/// Result of [`optimize_arm_phi_z`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmPoseOpt {
    /// The pose x with the optimised φz (m, rad).
    pub x: Vector6<f64>,
    /// Its joints, rad.
    pub q: Vector6<f64>,
    /// h = cond(J_x) there.
    pub h: f64,
    /// Iterations (each: one IK from the previous joints and one SVD).
    pub iterations: usize,
    /// |Φ(q, x)|∞ of the result.
    pub residual: f64,
    /// |∂h/∂φz| fell below 1e-8 (a stationary point) within the cap.
    pub converged: bool,
}

/// Position-level IK of a 6R arm at task pose y with φz optimised for h = cond(J_x) (the paper's
/// eq. 6 for the arm): from `phi_z_start_rad` (IK seeded with `seed`), Newton on ∂h/∂φz = 0
/// with the analytic derivative ([`cond6_with_derivative`] of J_x and ∂J_x/∂φz) and its secant
/// for the second derivative, steps bounded to 10° and backtracked until h decreases, at most
/// `max_iter` iterations; each IK is seeded with the previous joints (the seed's branch).
pub fn optimize_arm_phi_z(
    m: &SerialModel,
    y: &Vector5<f64>,
    seed: &Vector6<f64>,
    phi_z_start_rad: f64,
    max_iter: usize,
) -> Result<ArmPoseOpt, motiongen_kinematics::KinError> {
    let eval = |phi: f64, seed: &Vector6<f64>, iters: usize| {
        let p = m.ik_seeded(&pose(y, phi), seed, iters)?;
        let dj = m.criterion_matrix_dphiz(&p);
        let (h, dh) = cond6_with_derivative(&p.jx, &dj);
        Ok::<_, motiongen_kinematics::KinError>((p, h, dh.unwrap_or(f64::NAN)))
    };
    let (mut p, mut h, mut dh) = eval(phi_z_start_rad, seed, ARM_GOAL_IK_MAX_ITER)?;
    let mut phi = phi_z_start_rad;
    let (mut prev_phi, mut prev_dh) = (f64::NAN, f64::NAN);
    let max_step = 10.0 * DEG;
    let mut iterations = 0;
    let mut converged = false;
    while iterations < max_iter {
        if !dh.is_finite() {
            break;
        }
        if dh.abs() < 1e-8 {
            converged = true;
            break;
        }
        iterations += 1;
        let curv = (dh - prev_dh) / (phi - prev_phi);
        let mut step = if curv.is_finite() && curv > 0.0 {
            -dh / curv
        } else {
            -dh.signum() * 1.0 * DEG
        };
        step = step.clamp(-max_step, max_step);
        let mut taken = false;
        for _ in 0..20 {
            if let Ok((pn, hn, dhn)) = eval(phi + step, &p.q, ARM_IK_MAX_ITER) {
                if hn <= h {
                    (prev_phi, prev_dh) = (phi, dh);
                    phi += step;
                    (p, h, dh) = (pn, hn, dhn);
                    taken = true;
                    break;
                }
            }
            step *= 0.5;
        }
        if !taken {
            converged = dh.abs() < 1e-6 * h.max(1.0);
            break;
        }
    }
    Ok(ArmPoseOpt {
        x: p.x,
        q: p.q,
        h,
        iterations,
        residual: m.phi(&p.q, &p.x).amax(),
        converged,
    })
}

/// The performance map over a trajectory.
#[derive(Clone, Debug, Default)]
pub struct PerfMapData {
    /// Path progress of each column.
    pub s: Vec<f64>,
    /// φz of each row, deg.
    pub phi_deg: Vec<f64>,
    /// cond, row-major [i_s · n_phi + j_phi].
    pub cond: Vec<f64>,
    /// Stroke-limit violation, same layout.
    pub violation: Vec<bool>,
    /// Number of IK + criterion evaluations.
    pub evaluations: usize,
}

/// Compute the map at `n_s` equally spaced times along `traj` and φz ∈ [−180, 180] with
/// `phi_step_deg`, on `threads` threads.
pub fn perf_map(
    m: &HexapodModel,
    traj: &TaskTrajectory,
    n_s: usize,
    phi_step_deg: f64,
    threads: usize,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> PerfMapData {
    let n_phi = ((360.0 / phi_step_deg).round() as usize) + 1;
    let phi_deg: Vec<f64> = (0..n_phi)
        .map(|j| -180.0 + j as f64 * phi_step_deg)
        .collect();
    let dur = traj.duration_s();
    let ts: Vec<f64> = (0..n_s)
        .map(|i| dur * i as f64 / (n_s.max(2) - 1) as f64)
        .collect();
    let samples: Vec<(Vector5<f64>, f64)> = ts
        .iter()
        .map(|&t| {
            let (sp, s) = traj.sample(t);
            (sp.y, s)
        })
        .collect();
    let mut cond = vec![0.0; n_s * n_phi];
    let mut viol = vec![false; n_s * n_phi];
    let threads = threads.max(1);
    let rows_per = n_s.div_ceil(threads);
    let done = std::sync::atomic::AtomicUsize::new(0);
    std::thread::scope(|sc| {
        for ((cchunk, vchunk), schunk) in cond
            .chunks_mut(rows_per * n_phi)
            .zip(viol.chunks_mut(rows_per * n_phi))
            .zip(samples.chunks(rows_per))
        {
            let phi_deg = &phi_deg;
            let done = &done;
            sc.spawn(move || {
                for (i, (y, _)) in schunk.iter().enumerate() {
                    for (j, p) in phi_deg.iter().enumerate() {
                        let (h, ok) = m
                            .cond_at(&pose(y, p * DEG))
                            .unwrap_or((f64::INFINITY, false));
                        cchunk[i * n_phi + j] = h;
                        vchunk[i * n_phi + j] = !ok;
                    }
                    let d = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
                    progress(d, n_s);
                }
            });
        }
    });
    PerfMapData {
        s: samples.iter().map(|v| v.1).collect(),
        phi_deg,
        cond,
        violation: viol,
        evaluations: n_s * n_phi,
    }
}
