//! The sample-by-sample feasibility check of a plan: at every 1 ms sample t_k = k·dt the task
//! setpoint (y, ẏ, ÿ) of the (stretched) S-curve and (φz, φ̇z, φ̈z) of the reference give
//! q = IK(y, φz), q̇ = J̃x⁻¹·(ẏ, φ̇z) and q̈ = J̃x⁻¹·(ÿ, φ̈z) + J̃̇x⁻¹·ẋ (the model's
//! `joint_motion`: the terms of `rates`, which `NullspaceController::eval_task` uses, without
//! forming J̃x⁻¹), checked against every joint's q, q̇
//! and q̈ limit, and consecutive samples against the output gate's consistency rule (the mean
//! acceleration over each sample, [`step_ratio`]). The samples are split into blocks that
//! scoped threads take in turn (a thread the machine preempts delays one block, not half the
//! check).
//!
//! # Reuse between planning rounds ([`check_all_reusing`])
//! A sample is a deterministic function of its inputs: t, s, (y, ẏ, ÿ) of the timing and
//! (φz, φ̇z, φ̈z) of the reference; its step ratio also of the sample before. Where a round
//! changes neither (the segments before the first newly stretched one, φz* unchanged there),
//! the previous round's sample is taken as it was: a sample whose own inputs and whose
//! predecessor's inputs are bit-identical to the previous round's at the same index is copied
//! (its cond, limit ratio and velocity ratio included), every other sample is evaluated. The
//! result equals a full check (up to the rounding of the warm-started condition number, which
//! depends on the block boundaries anyway).
//!
//! # Sparse checks of the intermediate rounds ([`Sparse`])
//! A round whose check finds violations is followed by another round; it needs the violations
//! (where, how far above the margin), not every sample. Such a check may evaluate only the
//! samples inside the ramp windows of every segment (where q̈ peaks: all of them, for the
//! stretch factors) and every `stride`-th sample elsewhere (with its predecessor, for the step
//! ratio): q̇ and the velocity-product term, the cruise's violations, change smoothly over a few
//! ms. The samples it skips carry no inputs (t = NaN) and `limit_ratio` = NaN, count as
//! neither violation nor reusable, and are never part of a returned plan: the planner confirms a round by a full
//! check (which takes over the sparse check's evaluated samples) before it returns it.

use crate::grid::WarmCond;
use crate::model::{PlanModel, SeedMap};
use crate::smooth::QuinticHermite;
use crate::{Deadline, PlanSample};
use motiongen_control::trajectory::MultipointSCurve;
use motiongen_kinematics::pointing::JointLimitArrays;
use nalgebra::{Vector5, Vector6};

/// Relative tolerance of the limit comparison (as `scenario::simulate`).
pub const LIMIT_TOL: f64 = 1e-9;

/// The check of all samples.
#[derive(Clone, Debug, Default)]
pub struct Check {
    /// Every sample.
    pub samples: Vec<PlanSample>,
    /// Worst limit ratio per segment (max over its samples and joints of |q̇|/q̇_max and
    /// |q̈|/q̈_max; +∞ where a sample had no IK solution or a position outside its limit).
    pub worst_ratio: Vec<f64>,
    /// Samples outside some q, q̇ or q̈ limit (or without an IK solution).
    pub violations: usize,
    /// Samples taken over from the previous round's check ([`check_all_reusing`]).
    pub reused: usize,
}

struct Chunk {
    worst: Vec<f64>,
    violations: usize,
}

/// Joint positions and velocities of a sample (for the sample-to-sample check).
type Joints<const N: usize> = ([f64; N], [f64; N]);

/// The output gate's consistency rule between consecutive samples (`motiongen_motion`'s
/// `gate.rs`): |Δq − q̇_{k−1}·dt| ≤ ½·q̈_max·dt² and |q̇_k − q̇_{k−1}| ≤ q̈_max·dt, as a ratio
/// (≤ 1 passes). Pointwise q̈ inside its limit is not enough: where q̈ peaks between two
/// samples (10 ms jerk phases), the mean acceleration over the sample exceeds it.
fn step_ratio<M: PlanModel<N>, const N: usize>(
    lim: &JointLimitArrays<N>,
    prev: &Joints<N>,
    cur: &Joints<N>,
    dt: f64,
) -> f64 {
    let mut r = 0.0f64;
    for i in 0..N {
        let mut d = cur.0[i] - prev.0[i];
        if !M::is_prismatic(i) {
            d = d.sin().atan2(d.cos());
        }
        r = r
            .max((d - prev.1[i] * dt).abs() / (0.5 * lim.qdd_max[i] * dt * dt))
            .max((cur.1[i] - prev.1[i]).abs() / (lim.qdd_max[i] * dt));
    }
    r
}

/// Evaluate one sample from its inputs ([`sample_inputs`]): (sample, segment, limit ratio,
/// velocity ratio, outside a limit, joints). A seeded model's IK starts from the joints of the
/// map cell nearest the sample (`SeedMap::near`).
fn eval_sample<M: PlanModel<N>, const N: usize>(
    model: &M,
    seeds: &SeedMap<N>,
    lim: &JointLimitArrays<N>,
    (mut smp, seg): (PlanSample, usize),
    wc: &mut WarmCond,
) -> (PlanSample, usize, f64, f64, bool, Option<Joints<N>>) {
    let (p, v, a) = (smp.y, smp.yd, smp.ydd);
    let (pz, pzd, pzdd) = (smp.phi_z, smp.phi_z_d, smp.phi_z_dd);
    let x = Vector6::new(p[0], p[1], p[2], p[3], p[4], pz);
    let xd = Vector6::new(v[0], v[1], v[2], v[3], v[4], pzd);
    let xdd = Vector6::new(a[0], a[1], a[2], a[3], a[4], pzdd);
    let Ok(pose) = model.plan_ik(&x, &seeds.near(smp.s, pz)) else {
        return (smp, seg, f64::INFINITY, f64::INFINITY, true, None);
    };
    smp.cond = wc.cond(&model.criterion_matrix(&pose));
    let Ok((qd, qdd, qdd_vp)) = model.joint_motion_of(&pose, &xd, &xdd) else {
        return (smp, seg, f64::INFINITY, f64::INFINITY, true, None);
    };
    let q = M::pose_q(&pose);
    let mut ratio = 0.0f64;
    let mut vel = 0.0f64;
    let mut outside = false;
    for i in 0..N {
        outside |= !(q[i] >= lim.q_min[i] && q[i] <= lim.q_max[i]);
        vel = vel
            .max(qd[i].abs() / lim.qd_max[i])
            .max(qdd_vp[i].abs() / lim.qdd_max[i]);
        ratio = ratio
            .max(qd[i].abs() / lim.qd_max[i])
            .max(qdd[i].abs() / lim.qdd_max[i]);
    }
    if !ratio.is_finite() {
        outside = true;
    }
    smp.limit_ratio = if outside { f64::INFINITY } else { ratio };
    smp.vel_ratio = vel;
    let bad = outside || ratio > 1.0 + LIMIT_TOL;
    let joints = (
        core::array::from_fn(|i| q[i]),
        core::array::from_fn(|i| qd[i]),
    );
    (smp, seg, smp.limit_ratio, vel, bad, Some(joints))
}

/// [`eval_sample`] and the step ratio against the predecessor's joints (where known):
/// (sample, limit ratio, outside a limit, joints).
fn eval_with_step<M: PlanModel<N>, const N: usize>(
    model: &M,
    seeds: &SeedMap<N>,
    lim: &JointLimitArrays<N>,
    input: (PlanSample, usize),
    prev_joints: &Option<Joints<N>>,
    dt_s: f64,
    wc: &mut WarmCond,
) -> (PlanSample, f64, bool, Option<Joints<N>>) {
    let (mut smp, _, mut ratio, _vel, mut bad, joints) = eval_sample(model, seeds, lim, input, wc);
    if let (Some(p), Some(j)) = (prev_joints, &joints) {
        let sr = step_ratio::<M, N>(lim, p, j, dt_s);
        if sr > ratio && ratio.is_finite() {
            ratio = sr;
            smp.limit_ratio = sr;
            bad |= sr > 1.0 + LIMIT_TOL;
        }
    }
    (smp, ratio, bad, joints)
}

/// What a block of a check needs to evaluate a sample.
struct BlockCtx<'a, M: PlanModel<N>, const N: usize> {
    model: &'a M,
    seeds: &'a SeedMap<N>,
    lim: &'a JointLimitArrays<N>,
    timing: &'a MultipointSCurve<6>,
    phi: &'a QuinticHermite,
    dt_s: f64,
    /// Index of the block's first sample.
    k0: usize,
}

impl<M: PlanModel<N>, const N: usize> BlockCtx<'_, M, N> {
    /// Evaluate the samples of `out[a..b]` a sparse check skipped, in order (the refinement
    /// around a sample above the margin), counting them into `ch`.
    fn fill_skipped(
        &self,
        out: &mut [PlanSample],
        (a, b): (usize, usize),
        ch: &mut Chunk,
        wc: &mut WarmCond,
    ) {
        let mut pj: Option<Joints<N>> = None;
        let mut known = false;
        for i in a..b.min(out.len()) {
            if evaluated(&out[i]) {
                known = false;
                continue;
            }
            let k = self.k0 + i;
            if k > 0 && !known {
                let pin = sample_inputs(self.timing, self.phi, (k - 1) as f64 * self.dt_s);
                pj = eval_sample(self.model, self.seeds, self.lim, pin, wc).5;
            }
            let input = sample_inputs(self.timing, self.phi, k as f64 * self.dt_s);
            let seg = input.1;
            let (smp, ratio, bad, joints) =
                eval_with_step(self.model, self.seeds, self.lim, input, &pj, self.dt_s, wc);
            out[i] = smp;
            pj = joints;
            known = true;
            if let Some(w) = ch.worst.get_mut(seg) {
                *w = w.max(ratio);
            }
            ch.violations += bad as usize;
        }
    }
}

/// Which samples a sparse check evaluates (module docs): all inside `windows` (time intervals,
/// s), every `stride`-th (and its predecessor) elsewhere, and all within `stride` of a sample
/// above `refine_above`.
#[derive(Clone, Debug, Default)]
pub struct Sparse {
    /// Evaluate every `stride`-th sample outside the windows (≥ 1; 1: all).
    pub stride: usize,
    /// Closed time intervals [t0, t1] evaluated densely, s, sorted by t0.
    pub windows: Vec<(f64, f64)>,
    /// Limit ratio above which the samples within `stride` of a sample (in its block) are
    /// evaluated too, so that a violation's extent is found as a full check finds it.
    pub refine_above: f64,
}

impl Sparse {
    fn wants(&self, k: usize, t: f64) -> bool {
        if self.stride <= 1 || k.is_multiple_of(self.stride) {
            return true;
        }
        let i = self.windows.partition_point(|w| w.1 < t);
        self.windows.get(i).is_some_and(|w| w.0 <= t)
    }
}

/// Whether a sample of a check was evaluated (a sparse check leaves `limit_ratio` NaN where
/// it skipped one).
pub fn evaluated(s: &PlanSample) -> bool {
    !s.limit_ratio.is_nan()
}

/// Check every sample t_k = k·dt, k = 0..=⌈T/dt⌉ (the last one at rest at or after the end), of
/// `timing` with the reference `phi`.
pub fn check_all<M: PlanModel<N>, const N: usize>(
    model: &M,
    timing: &MultipointSCurve<6>,
    phi: &QuinticHermite,
    dt_s: f64,
    threads: usize,
) -> Check {
    check_all_reusing(model, timing, phi, dt_s, threads, &[], None)
}

/// Samples per block of the parallel check.
const BLOCK: usize = 1024;

/// The inputs of a sample (t, s, y, ẏ, ÿ, φz, φ̇z, φ̈z) and its segment.
fn sample_inputs(
    timing: &MultipointSCurve<6>,
    phi: &QuinticHermite,
    t: f64,
) -> (PlanSample, usize) {
    let (p, v, a) = timing.sample(t);
    let (seg, s) = timing.segment_at(t);
    let (pz, pzd, pzdd) = phi.eval(t);
    let f = |x: &Vector6<f64>| [x[0], x[1], x[2], x[3], x[4]];
    (
        PlanSample {
            t_s: t,
            s,
            y: f(&p),
            yd: f(&v),
            ydd: f(&a),
            phi_z: pz,
            phi_z_d: pzd,
            phi_z_dd: pzdd,
            cond: f64::INFINITY,
            limit_ratio: f64::INFINITY,
            vel_ratio: f64::INFINITY,
        },
        seg,
    )
}

/// The same inputs, bit for bit.
fn same_inputs(a: &PlanSample, b: &PlanSample) -> bool {
    let bits = |x: &PlanSample| {
        let mut v = [0u64; 20];
        v[0] = x.t_s.to_bits();
        v[1] = x.s.to_bits();
        for i in 0..5 {
            v[2 + i] = x.y[i].to_bits();
            v[7 + i] = x.yd[i].to_bits();
            v[12 + i] = x.ydd[i].to_bits();
        }
        v[17] = x.phi_z.to_bits();
        v[18] = x.phi_z_d.to_bits();
        v[19] = x.phi_z_dd.to_bits();
        v
    };
    bits(a) == bits(b)
}

/// As [`check_all`], taking over the samples of `prev` (the previous round's check of the same
/// path, same model and `dt_s`; empty: none) where the inputs are unchanged and `prev`
/// evaluated them (module docs); with `sparse`, only the samples it wants are evaluated.
pub fn check_all_reusing<M: PlanModel<N>, const N: usize>(
    model: &M,
    timing: &MultipointSCurve<6>,
    phi: &QuinticHermite,
    dt_s: f64,
    threads: usize,
    prev: &[PlanSample],
    sparse: Option<&Sparse>,
) -> Check {
    check_seeded(
        model,
        &SeedMap::none(),
        timing,
        phi,
        dt_s,
        threads,
        prev,
        sparse,
        Deadline::NONE,
    )
}

/// The samples of a check of `timing` at `dt_s`: t_k = k·dt, k = 0..n, the last one at or
/// after the end. What a plan of that timing holds (and allocates): the planner refuses a
/// timing with more than `PlanOptions::max_samples` before it allocates them.
pub fn sample_count(timing: &MultipointSCurve<6>, dt_s: f64) -> usize {
    sample_count_of(timing.duration_s(), dt_s)
}

/// [`sample_count`] of a duration (saturating: a duration too long for `usize` samples gives
/// `usize::MAX`).
pub fn sample_count_of(duration_s: f64, dt_s: f64) -> usize {
    let k = (duration_s / dt_s).ceil().max(0.0);
    if k >= (usize::MAX / 2) as f64 {
        return usize::MAX;
    }
    let mut n = k as usize + 1;
    if ((n - 1) as f64 * dt_s) < duration_s {
        n += 1;
    }
    n
}

/// As [`check_all_reusing`], a seeded model's samples solved from the map's joints `seeds`
/// (`SeedMap::near`; an unseeded model ignores them). Once `deadline` has passed the threads
/// take no further block: the check is then incomplete and the caller must not use it (the
/// planner returns [`crate::PlanError::TimeLimit`]).
#[allow(clippy::too_many_arguments)]
pub fn check_seeded<M: PlanModel<N>, const N: usize>(
    model: &M,
    seeds: &SeedMap<N>,
    timing: &MultipointSCurve<6>,
    phi: &QuinticHermite,
    dt_s: f64,
    threads: usize,
    prev: &[PlanSample],
    sparse: Option<&Sparse>,
    deadline: Deadline,
) -> Check {
    // The last sample at or after the end (at rest there: the timing is clamped), so that a
    // plan ends exactly at rest whatever the rounding of its duration.
    let n = sample_count(timing, dt_s);
    let n_seg = timing.num_segments();
    let lim = model.limits_of();
    let empty = PlanSample {
        t_s: 0.0,
        s: 0.0,
        y: [0.0; 5],
        yd: [0.0; 5],
        ydd: [0.0; 5],
        phi_z: 0.0,
        phi_z_d: 0.0,
        phi_z_dd: 0.0,
        cond: 0.0,
        limit_ratio: 0.0,
        vel_ratio: 0.0,
    };
    let mut samples = vec![empty; n];
    // What a sparse check leaves where it skips: no inputs (t = NaN never matches) and no
    // results.
    let skipped = PlanSample {
        t_s: f64::NAN,
        cond: f64::NAN,
        limit_ratio: f64::NAN,
        vel_ratio: f64::NAN,
        ..empty
    };
    let reused = std::sync::atomic::AtomicUsize::new(0);
    let blocks = std::sync::Mutex::new(samples.chunks_mut(BLOCK).enumerate());
    let workers = threads.max(1).min(n.div_ceil(BLOCK));
    let chunks: Vec<Chunk> = std::thread::scope(|sc| {
        let handles: Vec<_> = (0..workers)
            .map(|_| {
                let (lim, blocks, reused) = (&lim, &blocks, &reused);
                sc.spawn(move || {
                    let mut ch = Chunk {
                        worst: vec![0.0; n_seg],
                        violations: 0,
                    };
                    let mut wc = WarmCond::new();
                    while !deadline.passed() {
                        let next = blocks.lock().map(|mut it| it.next());
                        let Ok(Some((c, out))) = next else { break };
                        let k0 = c * BLOCK;
                        // Whether a sample's inputs are unchanged (its own: it can be taken
                        // over if `prev` evaluated it; its predecessor's: the step ratio then
                        // is unchanged too), and the predecessor's joints (None: not
                        // evaluated here, or no IK solution).
                        let unchanged = |k: usize, x: &PlanSample| {
                            prev.get(k).is_some_and(|p| same_inputs(p, x))
                        };
                        // `None`: the sample before was skipped by a sparse check without
                        // computing its inputs.
                        let mut prev_same = None;
                        let mut prev_joints: Option<Joints<N>> = None;
                        let mut prev_known = false;
                        let ctx = BlockCtx {
                            model,
                            seeds,
                            lim,
                            timing,
                            phi,
                            dt_s,
                            k0,
                        };
                        // Samples before this index are evaluated densely (refinement).
                        let mut dense_until = 0;
                        for i in 0..out.len() {
                            let k = k0 + i;
                            let t = k as f64 * dt_s;
                            if i >= dense_until && sparse.is_some_and(|sp| !sp.wants(k, t)) {
                                // Skipped by the sparse check: neither evaluated nor (no
                                // inputs) taken over by the next check.
                                out[i] = skipped;
                                prev_same = None;
                                prev_known = false;
                                continue;
                            }
                            let (inp, seg) = sample_inputs(timing, phi, t);
                            let same = unchanged(k, &inp);
                            // The predecessor's inputs, where this block skipped it.
                            let mut before = None;
                            let before_same = k == 0
                                || *prev_same.get_or_insert_with(|| {
                                    let b = sample_inputs(timing, phi, (k - 1) as f64 * dt_s);
                                    let u = unchanged(k - 1, &b.0);
                                    before = Some(b);
                                    u
                                });
                            let reusable = same && before_same && evaluated(&prev[k]);
                            let (ratio, bad) = if reusable {
                                out[i] = prev[k];
                                reused.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                                prev_known = false;
                                (out[i].limit_ratio, out[i].limit_ratio > 1.0 + LIMIT_TOL)
                            } else {
                                if k > 0 && !prev_known {
                                    let pin = before.unwrap_or_else(|| {
                                        sample_inputs(timing, phi, (k - 1) as f64 * dt_s)
                                    });
                                    if i > 0 && !evaluated(&out[i - 1]) {
                                        // Its inputs (not its results) for the next round.
                                        out[i - 1] = PlanSample {
                                            cond: f64::NAN,
                                            limit_ratio: f64::NAN,
                                            vel_ratio: f64::NAN,
                                            ..pin.0
                                        };
                                    }
                                    prev_joints = eval_sample(model, seeds, lim, pin, &mut wc).5;
                                }
                                let (smp, ratio, bad, joints) = eval_with_step(
                                    model,
                                    seeds,
                                    lim,
                                    (inp, seg),
                                    &prev_joints,
                                    dt_s,
                                    &mut wc,
                                );
                                prev_joints = joints;
                                prev_known = true;
                                out[i] = smp;
                                (ratio, bad)
                            };
                            prev_same = Some(same);
                            if let Some(w) = ch.worst.get_mut(seg) {
                                *w = w.max(ratio);
                            }
                            ch.violations += bad as usize;
                            if let Some(sp) = sparse.filter(|sp| ratio > sp.refine_above) {
                                // Refinement: the skipped samples before it, and the next
                                // `stride` ones.
                                let a = i.saturating_sub(sp.stride);
                                ctx.fill_skipped(out, (a, i), &mut ch, &mut wc);
                                dense_until = dense_until.max(i + 1 + sp.stride);
                            }
                        }
                    }
                    ch
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join().unwrap_or(Chunk {
                    worst: vec![f64::INFINITY; n_seg],
                    violations: usize::MAX / 4,
                })
            })
            .collect()
    });
    let mut worst = vec![0.0f64; n_seg];
    let mut violations = 0;
    for ch in chunks {
        for (w, c) in worst.iter_mut().zip(&ch.worst) {
            *w = w.max(*c);
        }
        violations += ch.violations;
    }
    Check {
        samples,
        worst_ratio: worst,
        violations,
        reused: reused.into_inner(),
    }
}

/// y of a sample as a vector.
pub fn y_of(s: &PlanSample) -> Vector5<f64> {
    Vector5::from_column_slice(&s.y)
}
