//! The output gate: the one place that decides whether a controller output may be published,
//! and the stopping-point check of a moving task. May not change any state (its brake budget
//! and counters excepted).
//!
//! # The rule (DESIGN.md §6, the output invariant)
//! A candidate command c is **admissible** after the last published command p when
//! - every value is finite; every q inside [q_min, q_max], |q̇| ≤ q̇_max, |q̈| ≤ q̈_max;
//! - it is on the constraint manifold: |Φ(q, x)|∞ ≤ 1e-9 (φz included);
//! - it is **consistent with p** joint by joint: |Δq − q̇_p·dt| ≤ ½·q̈_max·dt² and
//!   |q̇_c − q̇_p| ≤ q̈_max·dt (Δq of a revolute joint wrapped to (−π, π]; no exception, not even
//!   at a passive joint's representation singularity): the position step is what p's velocity
//!   and an acceleration within q̈_max give over one sample, the velocity step what q̈_max
//!   allows. A candidate that is not admissible is never published ([`Verdict::Fail`]).
//!
//! A candidate is **safe** when it is admissible and its brake is verified: every sample of the
//! brake to rest that the state law of `brake.rs` gives from it is admissible after the one
//! before it — this same rule, sample by sample, up to rest, within the cycle's budget of
//! [`super::BRAKE_SAMPLES_PER_CYCLE`] brake samples. Only safe candidates are published
//! ([`Verdict::Pass`]; an admissible one whose brake is not verified is [`Verdict::Unsafe`]).
//! Why that makes a stop always exist — the brake's next sample is itself safe, and a stop
//! cycle without a safe rung publishes it — is argued in `brake.rs`: no margins, no spare, no
//! relaxed pass, no velocity step. The fuzz checks the argument on every cycle
//! ([`MotionEvents::continuation_refused`], asserted 0).
//!
//! On the manifold, a brake sample's joints are the IK's of its pose: Φ is evaluated only near a
//! passive joint's representation singularity (a middle Euler angle within [`IK_CHECK_RAD`] of
//! 0 or ±π), where the IK's outer angles carry rounding of about ε/|sin q| (session 17 found a
//! sample 1.3e-9 off at |sin q5| ≈ 1e-7); a controller output's Φ is always evaluated.
//!
//! **Ball joints** (a hexapod's spherical joints, `SphericalJoint::Ball`, the default): their
//! three chain angles are coordinates of one rotation B, so the rule applies to the joint's
//! physical motion instead of to each angle: |ω| ≤ ω_max and |α| ≤ α_max (ω, α of the rotation
//! relative to the leg, `motiongen_kinematics::ball`; the limits are those the per-angle limits
//! imply, `PointingModel::ball_limits`), and consistency |turn(B_p → B_c) − ω_p·dt| ≤
//! ½·α_max·dt², |ω_c − ω_p| ≤ α_max·dt. Their angles' own rates (unbounded near q5 = 0/π) and
//! the IK's re-labelling by π as a joint passes through are then no motion and pass; no guard
//! band is kept at their singularity.
//!
//! The gate and the checkers of the fuzz, the soak and the e2e tests are separate code that
//! state the same rule; this one is the one that acts.

use super::*;
use motiongen_kinematics::ball;
use motiongen_kinematics::pointing::MAX_BALL_JOINTS;
use nalgebra::{Matrix3, Vector3};

/// A ball joint's three angles (or their rates) starting at index `b`.
#[inline]
pub(crate) fn triple<const N: usize>(v: &SVector<f64, N>, b: usize) -> [f64; 3] {
    [v[b], v[b + 1], v[b + 2]]
}

/// A ball joint's rotation and angular velocity in a command: what its consistency rule
/// compares.
#[derive(Clone, Copy)]
pub(crate) struct BallPose {
    rotation: Matrix3<f64>,
    omega: Vector3<f64>,
}

impl BallPose {
    pub(crate) const ZERO: Self = Self {
        rotation: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        omega: Vector3::new(0.0, 0.0, 0.0),
    };

    pub(crate) fn of<const N: usize>(c: &CtrlCommand<N>, b: usize) -> Self {
        let (rotation, omega) = ball::rotation_and_omega(triple(&c.q, b), triple(&c.qd, b));
        Self { rotation, omega }
    }
}

/// The ball joints' rotations and axes of one command's angles
/// (`motiongen_kinematics::ball::rotation_and_axes`), as a brake sample computes them once for
/// its φ̈z and for the rule.
pub(crate) type BallFrames = [(Matrix3<f64>, [Vector3<f64>; 3]); MAX_BALL_JOINTS];

/// [`BallFrames`] before any is computed.
pub(crate) const NO_BALL_FRAMES: BallFrames = [(
    Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    [Vector3::new(0.0, 0.0, 0.0); 3],
); MAX_BALL_JOINTS];

/// The bits of a ball joint's angles and rates in a command: the memo's key.
fn ball_key<const N: usize>(c: &CtrlCommand<N>, b: usize) -> [u64; 6] {
    [
        c.q[b].to_bits(),
        c.q[b + 1].to_bits(),
        c.q[b + 2].to_bits(),
        c.qd[b].to_bits(),
        c.qd[b + 1].to_bits(),
        c.qd[b + 2].to_bits(),
    ]
}

/// The ball joints' [`BallPose`]s of the gate's last candidate, keyed by the bits of their
/// angles and rates. The next cycle's previous command is usually that candidate (the one a
/// tracking cycle published), so its rotations are not evaluated twice; on any other command
/// the key differs and they are evaluated afresh — the memo changes no verdict, only its cost.
#[derive(Clone, Copy)]
pub(crate) struct BallMemo {
    key: [Option<[u64; 6]>; MAX_BALL_JOINTS],
    pose: [BallPose; MAX_BALL_JOINTS],
}

impl BallMemo {
    pub(crate) const EMPTY: Self = Self {
        key: [None; MAX_BALL_JOINTS],
        pose: [BallPose::ZERO; MAX_BALL_JOINTS],
    };

    /// Ball joint number `j` (starting at angle `b`) of `c`, from the memo where its key matches.
    fn pose_of<const N: usize>(&self, j: usize, c: &CtrlCommand<N>, b: usize) -> BallPose {
        if self.key[j] == Some(ball_key(c, b)) {
            self.pose[j]
        } else {
            BallPose::of(c, b)
        }
    }
}

/// Largest |Φ(q, x)|∞ the gate accepts.
pub(crate) const MANIFOLD_TOL: f64 = 1e-9;
/// Distance (rad) of a passive joint's middle Euler angle (universal q2, spherical q5) from 0
/// or ±π below which the gate evaluates Φ of a brake sample too (there |sin q| < this;
/// see [`PointingMotion::admissible`]).
pub(crate) const IK_CHECK_RAD: f64 = 1e-4;

/// `q` is within [`IK_CHECK_RAD`] of a multiple of π (no sine: the test runs on 12 angles of
/// every brake sample).
fn near_k_pi(q: f64) -> bool {
    let pi = core::f64::consts::PI;
    (q - pi * (q / pi).round()).abs() < IK_CHECK_RAD
}
/// Relative slack of the q̇ and q̈ limits (rounding only).
pub(crate) const LIMIT_SLACK: f64 = 1e-12;
/// A safe command's brake does not move a passive joint's middle angle (universal q2;
/// spherical q5 only where the spherical joints are gimbals — a ball joint is checked on its
/// rotation and passes) closer to 0 or π once |sin| is below this (≈ 1.1°). There the IK's branch
/// (q2, q5 ∈ (0, π)) re-labels the outer angles by π as the joint passes through, which the
/// invariant refuses like any other step, and their Euler rates grow as 1/|sin|: the motion is
/// braked before, moving out of the band is always allowed. A stopgap: IK branch continuity
/// from the previous command would let the joint pass (open, session-3 note).
pub(crate) const PASSIVE_GUARD_SIN: f64 = 0.02;
/// The stopping point of a moving task is computed braking at this fraction of `task_a_max`
/// (twice the nominal distance: slack for the nullspace motion during the stop).
pub(crate) const STOPPING_POINT_DECEL: f64 = 0.5;

/// What the gate says of a candidate command.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Verdict {
    /// Admissible and its brake verified to rest (safe): publish.
    Pass,
    /// Admissible, but its brake is not verified (`brake.rs`): not published.
    Unsafe,
    /// Not admissible: never published.
    Fail,
}

impl<K: PointingModel<N>, const N: usize> PointingMotion<K, N> {
    pub(crate) fn q_inside(&self, q: &SVector<f64, N>) -> bool {
        let l = &self.limits;
        (0..N).all(|i| q[i] >= l.q_min[i] && q[i] <= l.q_max[i])
    }

    /// The rule of the module docs: `c` is admissible after `prev` (the previous command and
    /// its ball joints; `None`: the first command, no consistency to check). Writes `c`'s ball
    /// joints to `cand`. `from_ik`: `c` is a brake sample — its joints are the IK's of its pose,
    /// so Φ is evaluated only near a passive joint's representation singularity
    /// ([`IK_CHECK_RAD`]), otherwise always — with its ball joints' [`BallFrames`] (the same
    /// function of the same angles the check would evaluate: the same verdict).
    pub(crate) fn admissible(
        &self,
        c: &CtrlCommand<N>,
        prev: Option<(&CtrlCommand<N>, &[BallPose; MAX_BALL_JOINTS])>,
        cand: &mut [BallPose; MAX_BALL_JOINTS],
        from_ik: Option<&BallFrames>,
    ) -> bool {
        let l = &self.limits;
        let dt = self.p.controller.dt_s;
        let s = 1.0 + LIMIT_SLACK;
        for i in 0..N {
            let (q, qd, qdd) = (c.q[i], c.qd[i], c.qdd[i]);
            if !(q.is_finite() && qd.is_finite() && qdd.is_finite())
                || q < l.q_min[i]
                || q > l.q_max[i]
            {
                return false;
            }
            if self.model.in_ball_joint(i) {
                // Checked on the joint's rotation below.
                continue;
            }
            if qd.abs() > l.qd_max[i] * s || qdd.abs() > l.qdd_max[i] * s {
                return false;
            }
            if let Some((p, _)) = prev {
                let d = if K::is_prismatic(i) {
                    q - p.q[i]
                } else {
                    wrap_pi(q - p.q[i])
                };
                if (d - p.qd[i] * dt).abs() > 0.5 * l.qdd_max[i] * dt * dt
                    || (qd - p.qd[i]).abs() > l.qdd_max[i] * dt
                {
                    return false;
                }
            }
        }
        let (wl, al) = self.model.ball_limits();
        let balls = self.model.ball_joints();
        if balls.len() > MAX_BALL_JOINTS {
            // Not a model this gate was built for (`PointingModel::ball_joints`): publish nothing.
            return false;
        }
        for (j, &b) in balls.iter().enumerate() {
            let m = match from_ik {
                Some(f) => ball::motion_of(&f[j].0, &f[j].1, triple(&c.qd, b), triple(&c.qdd, b)),
                None => ball::motion(triple(&c.q, b), triple(&c.qd, b), triple(&c.qdd, b)),
            };
            let (r, w) = (m.rotation, m.omega);
            if w.norm() > wl * s || m.alpha.norm() > al * s {
                return false;
            }
            if let Some((_, pb)) = prev {
                let bp = &pb[j];
                if (ball::turn(&bp.rotation, &r) - bp.omega * dt).norm() > 0.5 * al * dt * dt
                    || (w - bp.omega).norm() > al * dt
                {
                    return false;
                }
            }
            cand[j] = BallPose {
                rotation: r,
                omega: w,
            };
        }
        if !(c.x.iter().chain(c.xd.iter()).chain(c.xdd.iter())).all(|v| v.is_finite()) {
            return false;
        }
        // Near a passive joint's representation singularity the IK's outer angles carry
        // rounding of about ε/|sin q| (their sum is what the rotation fixes there): its joints
        // miss the manifold by that much (1.3e-9 at |sin q5| ≈ 1e-7, the fuzz's block 2 of
        // session 17). Elsewhere the IK's error is below 1e-12.
        let check_phi =
            from_ik.is_none() || (0..N).any(|i| K::is_euler_middle(i) && near_k_pi(c.q[i]));
        // (`residual_amax` is +∞ for a NaN residual, never NaN.)
        !(check_phi && self.model.residual_amax(&c.q, &c.x) > MANIFOLD_TOL)
    }

    /// The last published command's ball joints ([`BallPose`]s), from the memo where it holds
    /// them: what the rule compares a next command with.
    pub(crate) fn out_ball_poses(&self) -> [BallPose; MAX_BALL_JOINTS] {
        let mut poses = [BallPose::ZERO; MAX_BALL_JOINTS];
        let memo = self.ball_memo.borrow();
        for (j, &b) in self
            .model
            .ball_joints()
            .iter()
            .take(MAX_BALL_JOINTS)
            .enumerate()
        {
            poses[j] = memo.pose_of(j, &self.out, b);
        }
        poses
    }

    /// The gate (see the module docs).
    pub(crate) fn verdict(&self, c: &CtrlCommand<N>) -> Verdict {
        let prev_balls = self.out_ball_poses();
        let prev = self.have_out.then_some((&self.out, &prev_balls));
        let mut cand = [BallPose::ZERO; MAX_BALL_JOINTS];
        if !self.admissible(c, prev, &mut cand, None) {
            return Verdict::Fail;
        }
        {
            let mut memo = self.ball_memo.borrow_mut();
            for (j, &b) in self.model.ball_joints().iter().enumerate() {
                memo.key[j] = Some(ball_key(c, b));
                memo.pose[j] = cand[j];
            }
        }
        let Some(samples) = self.brake_verified(c, &cand) else {
            return Verdict::Unsafe;
        };
        self.cand_brake_samples.set(samples);
        let forced = self.forced_unsafe.get();
        if forced > 0 {
            // The benchmark hook (`InjectedFault::ForceGateUnsafe`).
            self.forced_unsafe.set(forced - 1);
            return Verdict::Unsafe;
        }
        Verdict::Pass
    }

    /// Whether the stopping point of a task moving at ẏ from y (each axis braking at
    /// [`STOPPING_POINT_DECEL`]·`task_a_max`) is inside the joint position limits, on the same IK
    /// branch, at the current φz. (Taking φz where the stop would leave it instead,
    /// φz + ½·φ̇z·T over the task's stopping time T, cleared the 10⁷ fuzz's block 106, but blocks 338 (a
    /// blend) and 496 (a stream start) then moved next to a stroke limit and had no admissible
    /// brake rung: 3 breaches instead of 1, docs/faults.md; reverted.)
    pub(crate) fn stopping_point_inside(&self, y: &Vector5<f64>, yd: &Vector5<f64>) -> bool {
        if yd.iter().all(|v| *v == 0.0) {
            return true;
        }
        let a = &self.p.task_a_max;
        let yb = Vector5::from_fn(|i, _| {
            y[i] + yd[i] * yd[i].abs() / (2.0 * STOPPING_POINT_DECEL * a[i])
        });
        let x = Vector6::new(yb[0], yb[1], yb[2], yb[3], yb[4], self.ctrl.phi_z_rad());
        match self.model.ik_joints_near(&x, &self.out.q) {
            // Inside the limits, and on the same IK branch (no passive joint flips by ~π on
            // the way: the spherical joints' own singularity; `PointingModel::same_branch`).
            Ok(q) => self.q_inside(&q) && K::same_branch(&q, &self.out.q),
            Err(_) => false,
        }
    }
}
