//! Offline analysis over the redundant coordinate: φz sweeps of the criterion (local minima,
//! type-II singularities as refined sign changes of det J_x⁻¹, stroke-limit violations) and the
//! performance map of the paper's Fig. 5a (cond over path progress s and φz), computed on all
//! cores with scoped threads.
//!
//! Offline tools: they allocate their result vectors; no I/O.

use crate::scenario::TaskTrajectory;
use motiongen_kinematics::hexapod::HexapodModel;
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
    /// Leg lengths at each sample, m.
    pub leg_lengths_m: Vec<[f64; 6]>,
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
pub fn golden_min(m: &HexapodModel, y: &Vector5<f64>, mut a: f64, mut b: f64) -> Minimum {
    let g = 0.5 * (5f64.sqrt() - 1.0);
    let mut c = b - g * (b - a);
    let mut d = a + g * (b - a);
    let mut fc = h_at(m, y, c);
    let mut fd = h_at(m, y, d);
    for _ in 0..80 {
        if (b - a).abs() < 1e-9 {
            break;
        }
        if fc < fd {
            b = d;
            d = c;
            fd = fc;
            c = b - g * (b - a);
            fc = h_at(m, y, c);
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + g * (b - a);
            fd = h_at(m, y, d);
        }
    }
    let x = 0.5 * (a + b);
    Minimum {
        phi_z_deg: x,
        cond: h_at(m, y, x),
    }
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
