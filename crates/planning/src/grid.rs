//! The planner's performance map: h = cond(J_x⁻¹) on a grid of path columns s_i × φz values,
//! with every cell whose pose puts a joint outside its position limit (or where the IK fails)
//! marked excluded (h = +∞). The same quantity as `motiongen_control::analysis::perf_map`
//! (Cardan-rate J_x⁻¹, 2-norm condition number), but at given path coordinates s (the path's
//! geometry, independent of its timing, so the map survives a re-timing) and with a faster
//! condition number ([`cond6_jacobi`], one-sided Jacobi instead of nalgebra's bidiagonal SVD;
//! equal to `criteria::cond6` to 1e-9 relative below cond 10⁴, tested).
//!
//! Cold code: allocates its result and runs on scoped threads.

use crate::model::{PlanModel, SeedMap};
use crate::Deadline;
use motiongen_kinematics::hexapod::{HexapodModel, HexapodPose, JointLimitArrays, NQ};
use motiongen_kinematics::rotation::{cardan_rate_matrix, cardan_xyz_to_matrix, skew};
use nalgebra::{Matrix6, SVector, Vector3, Vector5, Vector6};

pub use motiongen_kinematics::criteria::{cond6_jacobi, WarmCond};

/// The task pose at path coordinate s (segment k = ⌊s⌋ spans s ∈ [k, k + 1]): the straight line
/// between waypoints k and k + 1, as the multipoint S-curve moves (its segments are straight
/// lines with one shared normalised profile). `waypoints` must hold at least two entries.
pub fn y_at_s(waypoints: &[Vector5<f64>], s: f64) -> Vector5<f64> {
    let n_seg = waypoints.len() - 1;
    let s = s.clamp(0.0, n_seg as f64);
    let k = (s.floor() as usize).min(n_seg - 1);
    let u = s - k as f64;
    waypoints[k] + (waypoints[k + 1] - waypoints[k]) * u
}

/// Evaluates h and the position limits at poses x, the fast way where it is exact.
#[derive(Clone, Copy, Debug)]
pub struct CellEvaluator {
    model: HexapodModel,
    limits: JointLimitArrays<NQ>,
    /// Some passive joint has a finite position limit: the full IK is needed to check it.
    passive_limited: bool,
    /// Cells where a universal or spherical joint is closer than this (as sin of the angle) to
    /// its own singular configuration are excluded (0 = none).
    min_passive_sin: f64,
    /// First universal-joint axis of each leg (base frame).
    base_axes: [Vector3<f64>; 6],
    /// Coupling-frame z axis of each leg (platform frame): the spherical joint's last axis.
    platform_axes: [Vector3<f64>; 6],
}

impl CellEvaluator {
    /// For `model` (its joint limits included), no passive-joint margin.
    pub fn new(model: &HexapodModel) -> Self {
        Self::with_passive_margin(model, 0.0)
    }

    /// With a margin `margin_rad` to the singular configurations of the passive joints: the
    /// universal joint's middle angle q2 and the spherical joint's middle angle q5 within
    /// `margin_rad` of 0 or π (the leg along the base-fixed first axis, or along the platform
    /// coupling axis) make the cell excluded. There the passive joints' rates grow as
    /// 1/sin(q2), 1/sin(q5) and no timing keeps them inside their q̇, q̈ limits. sin(q2) and
    /// sin(q5) are |u × a| and |u × n| for the leg direction u and those axes.
    pub fn with_passive_margin(model: &HexapodModel, margin_rad: f64) -> Self {
        let limits = model.joint_limits();
        // Limits on the middle angles q2 (universal) and q5 (spherical) alone are checked in
        // closed form on the fast path: q2 = atan2(|a × u|, −a·u), q5 = atan2(|u × n|, −u·n)
        // (the IK's branches; the leg axis z3 is u). Any other passive limit needs the IK.
        let passive_limited = (0..NQ).any(|i| {
            !matches!(i % 6, 1 | 2 | 4)
                && (limits.q_min[i].is_finite() || limits.q_max[i].is_finite())
        });
        let ez = Vector3::z();
        Self {
            model: *model,
            limits,
            passive_limited,
            min_passive_sin: margin_rad.clamp(0.0, core::f64::consts::FRAC_PI_2).sin(),
            base_axes: core::array::from_fn(|i| model.base_frames[i] * ez),
            platform_axes: core::array::from_fn(|i| model.platform_frames[i] * ez),
        }
    }

    /// h = cond(J_x⁻¹) at x, +∞ where the IK fails or a joint is outside its position limit.
    /// Without passive position limits only the leg lengths are needed (as `cond_at`).
    pub fn h(&self, x: &Vector6<f64>, wc: &mut WarmCond) -> f64 {
        if !x.iter().all(|v| v.is_finite()) {
            return f64::INFINITY;
        }
        if self.passive_limited {
            let Ok(pose) = self.model.ik_closed_axes(x) else {
                return f64::INFINITY;
            };
            for i in 0..NQ {
                if !(pose.q[i] >= self.limits.q_min[i] && pose.q[i] <= self.limits.q_max[i]) {
                    return f64::INFINITY;
                }
                if (i % 6 == 1 || i % 6 == 4) && pose.q[i].sin().abs() < self.min_passive_sin {
                    return f64::INFINITY;
                }
            }
            return wc.cond(&self.model.jx_inv(&pose));
        }
        let phi = Vector3::new(x[3], x[4], x[5]);
        if phi.y.cos().abs() < 1e-6 {
            return f64::INFINITY;
        }
        let r = Vector3::new(x[0], x[1], x[2]);
        let rp = cardan_xyz_to_matrix(&phi);
        let t = cardan_rate_matrix(&phi);
        let lim = &self.model.limits;
        let mut j = Matrix6::zeros();
        for i in 0..6 {
            let rb = rp * self.model.platform_points_m[i];
            let l = r + rb - self.model.base_points_m[i];
            let len = l.norm();
            if !(len >= lim.stroke_min_m && len <= lim.stroke_max_m) || len < 1e-9 {
                return f64::INFINITY;
            }
            let u = l / len;
            let n = rp * self.platform_axes[i];
            let a = &self.base_axes[i];
            let (s2, s5) = (u.cross(a).norm(), u.cross(&n).norm());
            if s2 < self.min_passive_sin || s5 < self.min_passive_sin {
                return f64::INFINITY;
            }
            let (k2, k5) = (6 * i + 1, 6 * i + 4);
            if self.limits.q_min[k2].is_finite() || self.limits.q_max[k2].is_finite() {
                let q2 = s2.atan2(-a.dot(&u));
                if !(q2 >= self.limits.q_min[k2] && q2 <= self.limits.q_max[k2]) {
                    return f64::INFINITY;
                }
            }
            if self.limits.q_min[k5].is_finite() || self.limits.q_max[k5].is_finite() {
                let q5 = s5.atan2(-u.dot(&n));
                if !(q5 >= self.limits.q_min[k5] && q5 <= self.limits.q_max[k5]) {
                    return f64::INFINITY;
                }
            }
            let m = t.transpose() * rb.cross(&u);
            for c in 0..3 {
                j[(i, c)] = u[c];
                j[(i, 3 + c)] = m[c];
            }
        }
        wc.cond(&j)
    }
}

/// h over path columns × φz values.
#[derive(Clone, Debug, Default)]
pub struct CondGrid {
    /// Path coordinate of each column.
    pub s: Vec<f64>,
    /// φz of each row, rad.
    pub phi_rad: Vec<f64>,
    /// h, row-major [i_s · n_phi + j_phi]; +∞ = excluded (joint limit, IK failure).
    pub h: Vec<f64>,
}

impl CondGrid {
    /// Number of φz rows.
    pub fn n_phi(&self) -> usize {
        self.phi_rad.len()
    }

    /// h at column i, row j.
    pub fn at(&self, i: usize, j: usize) -> f64 {
        self.h[i * self.phi_rad.len() + j]
    }

    /// Number of cell evaluations.
    pub fn evaluations(&self) -> usize {
        self.h.len()
    }
}

/// Evaluate the grid on `threads` threads. An unseeded model (the hexapod): blocks of columns
/// taken in turn. A seeded one (an arm, `crate::model` module docs): `start` holds the joints at
/// the path's first pose and their φz; the first column is continued along φz from the row
/// nearest that φz (mod 2π) both ways round, then every row along the columns (blocks of rows
/// taken in turn), each cell solved from its predecessor's joints. Without `start` a seeded
/// model's map is all excluded. Returns the map and (seeded models) every cell's joints.
/// Once `deadline` has passed the threads take no further block (the grid is then incomplete:
/// the planner refuses it, `PlanError::TimeLimit`).
#[allow(clippy::too_many_arguments)]
pub fn compute_grid<M: PlanModel<N>, const N: usize>(
    model: &M,
    waypoints: &[Vector5<f64>],
    s: &[f64],
    phi_rad: &[f64],
    passive_margin_rad: f64,
    start: Option<(&SVector<f64, N>, f64)>,
    threads: usize,
    deadline: Deadline,
) -> (CondGrid, SeedMap<N>) {
    let n_phi = phi_rad.len();
    let mut h = vec![f64::INFINITY; s.len() * n_phi];
    let cells = model.cells(passive_margin_rad);
    let x_at = |i: usize, j: usize| {
        let y = y_at_s(waypoints, s[i]);
        Vector6::new(y[0], y[1], y[2], y[3], y[4], phi_rad[j])
    };
    let mut seeds = SeedMap::none();
    if M::SEEDED {
        seeds = SeedMap {
            s: s.to_vec(),
            phi0_rad: phi_rad.first().copied().unwrap_or(0.0),
            step_rad: if n_phi > 1 {
                phi_rad[1] - phi_rad[0]
            } else {
                1.0
            },
            n_phi,
            q: vec![SVector::from_element(f64::NAN); s.len() * n_phi],
        };
        if let (Some((q0, phi0)), false) = (start, s.is_empty() || n_phi == 0) {
            seeded_grid(
                model,
                &cells,
                &x_at,
                (q0, phi0),
                &mut h,
                &mut seeds,
                threads,
                deadline,
            );
        }
    } else if n_phi > 0 {
        let blocks = std::sync::Mutex::new(
            h.chunks_mut(COLUMN_BLOCK * n_phi)
                .zip(s.chunks(COLUMN_BLOCK)),
        );
        let zero = SVector::<f64, N>::zeros();
        std::thread::scope(|sc| {
            for _ in 0..threads.max(1).min(s.len().div_ceil(COLUMN_BLOCK)) {
                let (cells, blocks, zero) = (&cells, &blocks, &zero);
                sc.spawn(move || {
                    let mut wc = WarmCond::new();
                    while !deadline.passed() {
                        let next = blocks.lock().map(|mut it| it.next());
                        let Ok(Some((hc, sc_s))) = next else { break };
                        for (i, &si) in sc_s.iter().enumerate() {
                            let y = y_at_s(waypoints, si);
                            for (j, &p) in phi_rad.iter().enumerate() {
                                let x = Vector6::new(y[0], y[1], y[2], y[3], y[4], p);
                                hc[i * n_phi + j] = model.cell(cells, &x, zero, &mut wc).0;
                            }
                        }
                    }
                });
            }
        });
    }
    (
        CondGrid {
            s: s.to_vec(),
            phi_rad: phi_rad.to_vec(),
            h,
        },
        seeds,
    )
}

/// Rows per block of a seeded map's continuation along the columns.
const ROW_BLOCK: usize = 8;

/// The seeded map of [`compute_grid`]: the first column by continuation along φz, then each
/// row along s.
#[allow(clippy::too_many_arguments)]
fn seeded_grid<M: PlanModel<N>, const N: usize>(
    model: &M,
    cells: &M::Cells,
    x_at: &(dyn Fn(usize, usize) -> Vector6<f64> + Sync),
    (q0, phi0): (&SVector<f64, N>, f64),
    h: &mut [f64],
    seeds: &mut SeedMap<N>,
    threads: usize,
    deadline: Deadline,
) {
    let n_phi = seeds.n_phi;
    let n_s = seeds.s.len();
    let mut wc = WarmCond::new();
    // The row nearest φz0 modulo 2π.
    let wrap = |a: f64| a.sin().atan2(a.cos());
    let j0 = (0..n_phi)
        .min_by(|&a, &b| {
            let da = wrap(x_at(0, a)[5] - phi0).abs();
            let db = wrap(x_at(0, b)[5] - phi0).abs();
            da.total_cmp(&db)
        })
        .unwrap_or(0);
    let (h0, first) = model.cell(cells, &x_at(0, j0), q0, &mut wc);
    let Some(first) = first else {
        return;
    };
    h[j0] = h0;
    seeds.q[j0] = first;
    for dir in [1isize, -1] {
        let mut seed = first;
        let mut j = j0 as isize + dir;
        while (0..n_phi as isize).contains(&j) {
            let ju = j as usize;
            let (hv, q) = model.cell(cells, &x_at(0, ju), &seed, &mut wc);
            h[ju] = hv;
            if let Some(q) = q {
                seeds.q[ju] = q;
                seed = q;
            }
            j += dir;
        }
    }
    // Along s, row by row, each from its own first cell, else the nearest one in the first
    // column that has joints.
    let starts: Vec<Option<SVector<f64, N>>> = (0..n_phi)
        .map(|j| seeds.nearest_in_column(0, j, n_phi).copied())
        .collect();
    let out = std::sync::Mutex::new((h, &mut seeds.q));
    let next_block = std::sync::atomic::AtomicUsize::new(0);
    std::thread::scope(|sc| {
        for _ in 0..threads.max(1).min(n_phi.div_ceil(ROW_BLOCK)) {
            let (out, next_block, starts) = (&out, &next_block, &starts);
            sc.spawn(move || {
                let mut wc = WarmCond::new();
                let mut row: Vec<(f64, SVector<f64, N>)> = Vec::with_capacity(n_s);
                while !deadline.passed() {
                    let b = next_block.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    if b * ROW_BLOCK >= n_phi {
                        break;
                    }
                    let rows = b * ROW_BLOCK..((b + 1) * ROW_BLOCK).min(n_phi);
                    for (j, start) in rows.clone().zip(&starts[rows]) {
                        let Some(mut seed) = *start else {
                            continue;
                        };
                        row.clear();
                        for i in 1..n_s {
                            let (hv, q) = model.cell(cells, &x_at(i, j), &seed, &mut wc);
                            let qv = q.unwrap_or(SVector::from_element(f64::NAN));
                            if let Some(q) = q {
                                seed = q;
                            }
                            row.push((hv, qv));
                        }
                        if let Ok(mut o) = out.lock() {
                            for (k, (hv, qv)) in row.iter().enumerate() {
                                let c = (k + 1) * n_phi + j;
                                o.0[c] = *hv;
                                o.1[c] = *qv;
                            }
                        }
                    }
                }
            });
        }
    });
}

/// q̇ at φ̇z = 0 and ∂q/∂φz (the 6th column of J̃x⁻¹) at `pose` for the task velocity
/// `xd` (its φ̇z ignored): per leg one LU of the leg Jacobian and two right-hand sides, the
/// coupling-point twist (v, ω) = (ṙ + ω × R·b, T·φ̇) and the 6th column of the twist map
/// (−[R·b]×·T·e₃, T·e₃) — the two columns of `HexapodModel::rates` the rate intervals need,
/// without its other five and the velocity-product term. None where a leg is singular.
pub(crate) fn hexapod_qd_and_phiz_column(
    pose: &HexapodPose,
    xd: &Vector6<f64>,
) -> Option<([f64; NQ], [f64; NQ])> {
    let t = &pose.t_rate;
    let omega = t * Vector3::new(xd[3], xd[4], 0.0);
    let rd = Vector3::new(xd[0], xd[1], xd[2]);
    let tz = t.column(2).into_owned();
    let (mut qd, mut col) = ([0.0; NQ], [0.0; NQ]);
    for leg in 0..6 {
        let rb = pose.rb_m[leg];
        let v = rd + omega.cross(&rb);
        let top = -(skew(&rb) * tz);
        let mut rhs = nalgebra::SMatrix::<f64, 6, 2>::new(
            v.x, top.x, v.y, top.y, v.z, top.z, omega.x, tz.x, omega.y, tz.y, omega.z, tz.z,
        );
        if !pose.leg_jacobian(leg).lu().solve_mut(&mut rhs) {
            return None;
        }
        for r in 0..6 {
            qd[6 * leg + r] = rhs[(r, 0)];
            col[6 * leg + r] = rhs[(r, 1)];
        }
    }
    Some((qd, col))
}

/// Columns per block of the parallel map and rate intervals: threads take blocks in turn.
const COLUMN_BLOCK: usize = 16;

/// Per cell, the interval of φ̇z (rad/s) in which every joint's |q̇| = |J̃x⁻¹·(ẏ, φ̇z)| stays
/// within `margin`·q̇_max at the task velocity ẏ of its column: (lo, hi), lo > hi where none.
/// Evaluated on every column and every `stride`-th row (the velocity field is smooth in φz
/// where the cell is not excluded) and copied to the rows in between from the nearest one;
/// excluded cells get an empty interval. Each evaluation is a full IK and the two columns of
/// J̃x⁻¹ it needs (`PlanModel::qd_and_phiz_column`; a seeded model's IK from the cell's joints
/// in `seeds`, cells without joints get an empty interval). Columns in blocks taken by
/// `threads` threads.
#[allow(clippy::too_many_arguments)]
pub fn rate_bounds<M: PlanModel<N>, const N: usize>(
    model: &M,
    grid: &CondGrid,
    seeds: &SeedMap<N>,
    waypoints: &[Vector5<f64>],
    yd: &[Vector5<f64>],
    margin: f64,
    stride: usize,
    threads: usize,
    deadline: Deadline,
) -> Vec<(f32, f32)> {
    let n_phi = grid.n_phi();
    let n_s = grid.s.len();
    let stride = stride.max(1);
    let lim = model.limits_of();
    let mut out = vec![(1.0f32, -1.0f32); n_s * n_phi];
    if n_phi == 0 {
        return out;
    }
    let coarse_rows: Vec<usize> = (0..n_phi).step_by(stride).collect();
    let blocks = std::sync::Mutex::new(out.chunks_mut(COLUMN_BLOCK * n_phi).enumerate());
    std::thread::scope(|sc| {
        for _ in 0..threads.max(1).min(n_s.div_ceil(COLUMN_BLOCK)) {
            let (lim, coarse_rows, blocks) = (&lim, &coarse_rows, &blocks);
            sc.spawn(move || {
                let mut cache: Vec<(f32, f32)> = vec![(1.0, -1.0); coarse_rows.len()];
                while !deadline.passed() {
                    let next = blocks.lock().map(|mut it| it.next());
                    let Ok(Some((c, oc))) = next else { break };
                    let i0 = c * COLUMN_BLOCK;
                    for li in 0..oc.len() / n_phi {
                        let i = i0 + li;
                        let y = y_at_s(waypoints, grid.s[i]);
                        let v = yd[i];
                        let xd = Vector6::new(v[0], v[1], v[2], v[3], v[4], 0.0);
                        for (k, &j) in coarse_rows.iter().enumerate() {
                            cache[k] = (1.0, -1.0);
                            if !grid.at(i, j).is_finite() {
                                continue;
                            }
                            let x = Vector6::new(y[0], y[1], y[2], y[3], y[4], grid.phi_rad[j]);
                            let seed = match seeds.at(i, j) {
                                Some(q) => *q,
                                None if seeds.is_empty() => SVector::zeros(),
                                None => continue,
                            };
                            let Ok(pose) = model.plan_ik(&x, &seed) else {
                                continue;
                            };
                            let Some((qd, col)) = model.qd_and_phiz_column(&pose, &xd) else {
                                continue;
                            };
                            let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
                            for q in 0..N {
                                let (a, b) = (qd[q], col[q]);
                                let m = margin * lim.qd_max[q];
                                if b.abs() < 1e-12 {
                                    if a.abs() > m {
                                        lo = f64::INFINITY;
                                    }
                                    continue;
                                }
                                let (p1, p2) = ((-m - a) / b, (m - a) / b);
                                lo = lo.max(p1.min(p2));
                                hi = hi.min(p1.max(p2));
                            }
                            cache[k] = (lo.max(-1e3) as f32, hi.min(1e3) as f32);
                        }
                        for j in 0..n_phi {
                            if !grid.at(i, j).is_finite() {
                                continue;
                            }
                            let k = ((j + stride / 2) / stride).min(coarse_rows.len() - 1);
                            oc[li * n_phi + j] = cache[k];
                        }
                    }
                }
            });
        }
    });
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use motiongen_kinematics::criteria::cond6;

    #[test]
    fn jacobi_cond_equals_the_svd_cond() {
        // Deterministic pseudo-random matrices, and J_x⁻¹ of the Sec. 6.1 robot over φz
        // (through its type-II singularities).
        let mut seed: u64 = 7;
        let mut next = || {
            seed = seed
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        for _ in 0..500 {
            let m = Matrix6::from_fn(|_, _| next());
            let (a, b) = (cond6_jacobi(&m), cond6(&m));
            assert!((a - b).abs() <= 1e-9 * b, "{a} vs {b}");
        }
        let model = HexapodModel::icinco2021();
        for k in 0..3600 {
            let phi = (-180.0 + 0.1 * k as f64).to_radians();
            let x = Vector6::new(
                0.05,
                0.03,
                0.6,
                30f64.to_radians(),
                -30f64.to_radians(),
                phi,
            );
            let pose = model.ik(&x).expect("reachable");
            let j = model.jx_inv(&pose);
            let (a, b) = (cond6_jacobi(&j), cond6(&j));
            if b < 1e4 {
                assert!((a - b).abs() <= 1e-9 * b, "phi {phi}: {a} vs {b}");
            } else {
                assert!(a > 0.5e4, "phi {phi}: {a} vs {b}");
            }
            let (hc, ok) = model.cond_at(&x).expect("reachable");
            let e = CellEvaluator::new(&model).h(&x, &mut WarmCond::new());
            if ok {
                assert!(hc >= 1e4 || (e - hc).abs() <= 1e-9 * hc, "{e} vs {hc}");
            } else {
                assert!(e.is_infinite());
            }
        }
        // The passive-joint margin: |u × a|, |u × n| are sin(q2), sin(q5) of the IK.
        for k in 0..360 {
            let phi = (-180.0 + k as f64).to_radians();
            let x = Vector6::new(
                0.05,
                0.03,
                0.6,
                30f64.to_radians(),
                -30f64.to_radians(),
                phi,
            );
            let pose = model.ik(&x).expect("reachable");
            let min_sin = (0..6)
                .flat_map(|l| [pose.q[6 * l + 1].sin(), pose.q[6 * l + 4].sin()])
                .fold(1.0f64, f64::min);
            let (h, _) = model.cond_at(&x).expect("reachable");
            for margin in [0.05f64, 0.3, 0.6] {
                let e =
                    CellEvaluator::with_passive_margin(&model, margin).h(&x, &mut WarmCond::new());
                if min_sin < margin.sin() - 1e-9 {
                    assert!(e.is_infinite(), "{phi}: {min_sin} < sin {margin}");
                } else if min_sin > margin.sin() + 1e-9
                    && h.is_finite()
                    && model.cond_at(&x).expect("ok").1
                {
                    assert!(e.is_finite(), "{phi}: {min_sin} > sin {margin}");
                }
            }
        }
        // Deflection limits on q2/q5 (closed form on the fast path) exclude exactly the cells
        // where the IK's q2 or q5 is outside them.
        let mut lm = model;
        lm.limits.universal_deflection_max_rad = 75f64.to_radians();
        lm.limits.spherical_deflection_max_rad = 80f64.to_radians();
        let jl = lm.joint_limits();
        let ev = CellEvaluator::new(&lm);
        let (mut inside, mut outside) = (0, 0);
        for k in 0..360 {
            let phi = (-180.0 + k as f64).to_radians();
            let x = Vector6::new(
                0.05,
                0.03,
                0.6,
                30f64.to_radians(),
                -30f64.to_radians(),
                phi,
            );
            let pose = lm.ik(&x).expect("reachable");
            let ok = (0..NQ).all(|i| pose.q[i] >= jl.q_min[i] && pose.q[i] <= jl.q_max[i]);
            let e = ev.h(&x, &mut WarmCond::new());
            assert_eq!(ok, e.is_finite(), "phi {phi}");
            if ok {
                inside += 1;
            } else {
                outside += 1;
            }
        }
        assert!(inside > 0 && outside > 0, "{inside} / {outside}");
        // Warm-started along a sweep: the same values.
        let mut wc = WarmCond::new();
        for k in 0..3600 {
            let phi = (-180.0 + 0.1 * k as f64).to_radians();
            let x = Vector6::new(
                0.05,
                0.03,
                0.6,
                30f64.to_radians(),
                -30f64.to_radians(),
                phi,
            );
            let j = model.jx_inv(&model.ik(&x).expect("reachable"));
            let (a, b) = (wc.cond(&j), cond6(&j));
            if b < 1e4 {
                assert!((a - b).abs() <= 1e-9 * b, "warm, phi {phi}: {a} vs {b}");
            }
        }
        assert!(cond6_jacobi(&Matrix6::zeros()).is_infinite());
        let mut nan = Matrix6::identity();
        nan[(2, 3)] = f64::NAN;
        assert!(cond6_jacobi(&nan).is_infinite());
    }

    #[test]
    fn y_at_s_is_the_straight_line() {
        let w = [Vector5::zeros(), Vector5::repeat(1.0), Vector5::repeat(3.0)];
        assert_eq!(y_at_s(&w, 0.0), w[0]);
        assert_eq!(y_at_s(&w, 0.5), Vector5::repeat(0.5));
        assert_eq!(y_at_s(&w, 1.0), w[1]);
        assert_eq!(y_at_s(&w, 1.5), Vector5::repeat(2.0));
        assert_eq!(y_at_s(&w, 2.0), w[2]);
        assert_eq!(y_at_s(&w, 9.0), w[2]);
    }
}
