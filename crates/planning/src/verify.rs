//! The sample-by-sample feasibility check of a plan: at every 1 ms sample t_k = k·dt the task
//! setpoint (y, ẏ, ÿ) of the (stretched) S-curve and (φz, φ̇z, φ̈z) of the reference give
//! q = IK(y, φz), q̇ = J̃x⁻¹·(ẏ, φ̇z) and q̈ = J̃x⁻¹·(ÿ, φ̈z) + J̃̇x⁻¹·ẋ (the model's `rates`,
//! the same terms `NullspaceController::eval_task` uses), checked against every joint's q, q̇
//! and q̈ limit, and consecutive samples against the output gate's consistency rule (the mean
//! acceleration over each sample, [`step_ratio`]). The samples are split over scoped threads.

use crate::grid::WarmCond;
use crate::smooth::QuinticHermite;
use crate::PlanSample;
use motiongen_control::trajectory::MultipointSCurve;
use motiongen_kinematics::hexapod::{HexapodModel, JointLimitArrays, NQ};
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
}

struct Chunk {
    worst: Vec<f64>,
    violations: usize,
}

/// Joint positions and velocities of a sample (for the sample-to-sample check).
type Joints = ([f64; NQ], [f64; NQ]);

/// The output gate's consistency rule between consecutive samples (`motiongen_motion`'s
/// `gate.rs`): |Δq − q̇_{k−1}·dt| ≤ ½·q̈_max·dt² and |q̇_k − q̇_{k−1}| ≤ q̈_max·dt, as a ratio
/// (≤ 1 passes). Pointwise q̈ inside its limit is not enough: where q̈ peaks between two
/// samples (10 ms jerk phases), the mean acceleration over the sample exceeds it.
fn step_ratio(lim: &JointLimitArrays<NQ>, prev: &Joints, cur: &Joints, dt: f64) -> f64 {
    let mut r = 0.0f64;
    for i in 0..NQ {
        let mut d = cur.0[i] - prev.0[i];
        if i % 6 != 2 {
            d = d.sin().atan2(d.cos());
        }
        r = r
            .max((d - prev.1[i] * dt).abs() / (0.5 * lim.qdd_max[i] * dt * dt))
            .max((cur.1[i] - prev.1[i]).abs() / (lim.qdd_max[i] * dt));
    }
    r
}

/// Evaluate one sample: (sample, limit ratio, outside a limit).
fn eval_sample(
    model: &HexapodModel,
    lim: &JointLimitArrays<NQ>,
    timing: &MultipointSCurve<6>,
    phi: &QuinticHermite,
    t: f64,
    wc: &mut WarmCond,
) -> (PlanSample, usize, f64, f64, bool, Option<Joints>) {
    let (p, v, a) = timing.sample(t);
    let (seg, s) = timing.segment_at(t);
    let (pz, pzd, pzdd) = phi.eval(t);
    let f = |x: &Vector6<f64>| [x[0], x[1], x[2], x[3], x[4]];
    let mut smp = PlanSample {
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
    };
    let x = Vector6::new(p[0], p[1], p[2], p[3], p[4], pz);
    let xd = Vector6::new(v[0], v[1], v[2], v[3], v[4], pzd);
    let xdd = Vector6::new(a[0], a[1], a[2], a[3], a[4], pzdd);
    let Ok(pose) = model.ik(&x) else {
        return (smp, seg, f64::INFINITY, f64::INFINITY, true, None);
    };
    smp.cond = wc.cond(&model.jx_inv(&pose));
    let Ok(r) = model.rates(&pose, &xd) else {
        return (smp, seg, f64::INFINITY, f64::INFINITY, true, None);
    };
    let qdd = r.jtilde_inv * xdd + r.qdd_vp;
    let mut ratio = 0.0f64;
    let mut vel = 0.0f64;
    let mut outside = false;
    for i in 0..NQ {
        outside |= !(pose.q[i] >= lim.q_min[i] && pose.q[i] <= lim.q_max[i]);
        vel = vel
            .max(r.qd[i].abs() / lim.qd_max[i])
            .max(r.qdd_vp[i].abs() / lim.qdd_max[i]);
        ratio = ratio
            .max(r.qd[i].abs() / lim.qd_max[i])
            .max(qdd[i].abs() / lim.qdd_max[i]);
    }
    if !ratio.is_finite() {
        outside = true;
    }
    smp.limit_ratio = if outside { f64::INFINITY } else { ratio };
    smp.vel_ratio = vel;
    let bad = outside || ratio > 1.0 + LIMIT_TOL;
    let joints = (
        core::array::from_fn(|i| pose.q[i]),
        core::array::from_fn(|i| r.qd[i]),
    );
    (smp, seg, smp.limit_ratio, vel, bad, Some(joints))
}

/// Check every sample t_k = k·dt, k = 0..=round(T/dt), of `timing` with the reference `phi`.
pub fn check_all(
    model: &HexapodModel,
    timing: &MultipointSCurve<6>,
    phi: &QuinticHermite,
    dt_s: f64,
    threads: usize,
) -> Check {
    let n = (timing.duration_s() / dt_s).round() as usize + 1;
    let n_seg = timing.num_segments();
    let lim = model.joint_limits();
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

    let per = n.div_ceil(threads.max(1)).max(1);
    let chunks: Vec<Chunk> = std::thread::scope(|sc| {
        let handles: Vec<_> = samples
            .chunks_mut(per)
            .enumerate()
            .map(|(c, out)| {
                let lim = &lim;
                sc.spawn(move || {
                    let mut ch = Chunk {
                        worst: vec![0.0; n_seg],
                        violations: 0,
                    };
                    let mut wc = WarmCond::new();
                    // The sample before this chunk, for the first step check.
                    let mut prev = (c > 0)
                        .then(|| {
                            let t = (c * per - 1) as f64 * dt_s;
                            eval_sample(model, lim, timing, phi, t, &mut wc).5
                        })
                        .flatten();
                    for (i, o) in out.iter_mut().enumerate() {
                        let t = (c * per + i) as f64 * dt_s;
                        let (mut smp, seg, mut ratio, _vel, mut bad, joints) =
                            eval_sample(model, lim, timing, phi, t, &mut wc);
                        if let (Some(p), Some(j)) = (&prev, &joints) {
                            let sr = step_ratio(lim, p, j, dt_s);
                            if sr > ratio && ratio.is_finite() {
                                ratio = sr;
                                smp.limit_ratio = sr;
                                bad |= sr > 1.0 + LIMIT_TOL;
                            }
                        }
                        prev = joints;
                        *o = smp;
                        if let Some(w) = ch.worst.get_mut(seg) {
                            *w = w.max(ratio);
                        }
                        ch.violations += bad as usize;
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
    }
}

/// y of a sample as a vector.
pub fn y_of(s: &PlanSample) -> Vector5<f64> {
    Vector5::from_column_slice(&s.y)
}
