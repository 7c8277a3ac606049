//! The output gate: the one place that decides whether a controller output may be published,
//! and the stopping-point check of a moving task. May not change any state.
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
//! A candidate is **safe** when it is admissible and its one-sample look-ahead is inside the
//! limits too: q + q̇·dt + ½q̈·dt² inside [q_min, q_max] and |q̇ + q̈·dt| within
//! [`NEXT_VELOCITY_MARGIN`] of q̇_max — so that the next sample's continuation of it is
//! admissible. Normal operation publishes only safe candidates; the brake's last rungs may
//! publish an admissible one that is not ([`Verdict::Lookahead`], counted).
//!
//! # Why a safe command has an admissible successor
//! The look-ahead is exact, not a Taylor estimate: it evaluates the state the brake's last rung
//! (`stop.rs`, rung 5: the task and φz accelerations kept) publishes one sample later — the
//! pose x' = x + ẋ·dt + ½ẍ·dt² by the same IK, q̇' and q̈' by the same rate function from
//! (ẋ + ẍ·dt, ẍ) the controller's step uses — and requires of it what admissibility requires,
//! with 1 % to spare: q' inside the position limits, |q̇'| ≤ 0.995·q̇_max, |q̈'| ≤ 0.99·q̈_max
//! (a ball joint: |ω'|, |α'|), the position and velocity steps from this command within
//! 0.99 of their bounds. q' is on the manifold because the IK put it there — to rounding, which
//! grows as ε/|sin q5| near a ball joint's representation singularity, so within
//! |sin q5| < [`BALL_IK_CHECK_SIN`] its Φ is evaluated too (≤ ½ of the tolerance; session 17
//! found a continuation 1.3e-9 off at |sin q5| ≈ 1e-7 this way). So after a safe
//! command the ladder always has an admissible rung, whatever the next setpoint: the
//! published sequence can leave the safe set only through a cycle in which no rung is safe
//! ([`MotionEvents::lookahead_fallbacks`]), and an invariant breach
//! ([`MotionEvents::invariant_breaches`]) needs such a cycle right before it. (The spare 1 %
//! covers the rounding between the look-ahead's evaluation and the rung's: the same
//! functions on inputs that differ in the last bits.) The fuzz checks the argument itself:
//! every cycle after a safe command runs that rung on the controller's state and discards it
//! ([`PointingMotion::set_continuation_probe`]) and counts any the gate refuses
//! ([`MotionEvents::continuation_refused`], asserted 0).
//!
//! What is **not** proven: that a cycle without a safe rung never comes (0 in every 10⁷-cycle
//! fuzz since session 16, docs/faults.md, but measured) — a stop from such a state has no
//! admissible continuation guaranteed.
//!
//! **Ball joints** (a hexapod's spherical joints, `SphericalJoint::Ball`, the default): their
//! three chain angles are coordinates of one rotation B, so the rule applies to the joint's
//! physical motion instead of to each angle: |ω| ≤ ω_max and |α| ≤ α_max (ω, α of the rotation
//! relative to the leg, `motiongen_kinematics::ball`; the limits are those the per-angle limits
//! imply, `PointingModel::ball_limits`), and consistency |turn(B_p → B_c) − ω_p·dt| ≤
//! ½·α_max·dt², |ω_c − ω_p| ≤ α_max·dt; the look-ahead likewise. Their angles' own rates
//! (unbounded near q5 = 0/π) and the IK's re-labelling by π as a joint passes through are then
//! no motion and pass; no guard band is kept at their singularity.
//!
//! The gate and the checkers of the fuzz, the soak and the e2e tests are separate code that
//! state the same rule; this one is the one that acts.

use super::*;
use motiongen_kinematics::ball;
use motiongen_kinematics::pointing::MAX_BALL_JOINTS;
use nalgebra::{Matrix3, Vector3};

/// A ball joint's three angles (or their rates) starting at index `b`.
#[inline]
fn triple<const N: usize>(v: &SVector<f64, N>, b: usize) -> [f64; 3] {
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
    const ZERO: Self = Self {
        rotation: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        omega: Vector3::new(0.0, 0.0, 0.0),
    };

    fn of<const N: usize>(c: &CtrlCommand<N>, b: usize) -> Self {
        let (rotation, omega) = ball::rotation_and_omega(triple(&c.q, b), triple(&c.qd, b));
        Self { rotation, omega }
    }
}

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
/// |sin q5| of a ball joint below which the look-ahead evaluates the continuation's Φ
/// ([`PointingMotion::continuation_admissible`]).
pub(crate) const BALL_IK_CHECK_SIN: f64 = 1e-4;
/// Share of [`MANIFOLD_TOL`] the look-ahead allows the continuation's Φ where it checks it (the
/// next cycle's evaluation of the same pose may round differently by as much again).
pub(crate) const LOOKAHEAD_MANIFOLD_SHARE: f64 = 0.5;
/// Relative slack of the q̇ and q̈ limits (rounding only).
pub(crate) const LIMIT_SLACK: f64 = 1e-12;
/// Fraction of the q̇ limits the look-ahead allows for q̇ + q̈·dt (the manifold velocity one
/// sample later differs from it by O(dt²)).
pub(crate) const NEXT_VELOCITY_MARGIN: f64 = 0.995;
/// Fraction of the one-sample step bounds the exact look-ahead allows: the step after the next
/// one, with the acceleration kept, differs from it by the change of the manifold's curvature
/// over a sample (large near a passive joint's representation singularity). Above the
/// controller's `limit_margin` (0.98 by default), which its planned accelerations stay within.
pub(crate) const LOOKAHEAD_STEP_MARGIN: f64 = 0.99;
/// Fraction of the q̈ limits a safe command may use: the next sample's velocity step is q̈·dt
/// plus O(dt²) manifold curvature, which must stay within q̈_max·dt.
pub(crate) const ACCEL_MARGIN: f64 = 0.99;
/// A safe command's continuation does not move a passive joint's middle angle (universal q2;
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
    /// Admissible and its look-ahead inside the limits: publish.
    Pass,
    /// Admissible, but its one-sample look-ahead leaves a limit.
    Lookahead,
    /// Not admissible: never published.
    Fail,
}

impl<K: PointingModel<N>, const N: usize> PointingMotion<K, N> {
    pub(crate) fn q_inside(&self, q: &SVector<f64, N>) -> bool {
        let l = &self.limits;
        (0..N).all(|i| q[i] >= l.q_min[i] && q[i] <= l.q_max[i])
    }

    /// (max |q̇ᵢ|/q̇_max,ᵢ, max |q̈ᵢ|/q̈_max,ᵢ) of a command, a ball joint by |ω| and |α|.
    pub(crate) fn rate_fractions(&self, c: &CtrlCommand<N>) -> (f64, f64) {
        let l = &self.limits;
        let (mut v, mut a) = (0.0f64, 0.0f64);
        for i in 0..N {
            if !self.model.in_ball_joint(i) {
                v = v.max(c.qd[i].abs() / l.qd_max[i]);
                a = a.max(c.qdd[i].abs() / l.qdd_max[i]);
            }
        }
        let (wl, al) = self.model.ball_limits();
        for &b in self.model.ball_joints() {
            let m = ball::motion(triple(&c.q, b), triple(&c.qd, b), triple(&c.qdd, b));
            v = v.max(m.omega.norm() / wl);
            a = a.max(m.alpha.norm() / al);
        }
        (v, a)
    }

    /// The gate (see the module docs).
    pub(crate) fn verdict(&self, c: &CtrlCommand<N>) -> Verdict {
        let l = &self.limits;
        let dt = self.p.controller.dt_s;
        let prev = self.have_out.then_some(&self.out);
        let mut lookahead_ok = true;
        let s = 1.0 + LIMIT_SLACK;
        for i in 0..N {
            let (q, qd, qdd) = (c.q[i], c.qd[i], c.qdd[i]);
            if !(q.is_finite() && qd.is_finite() && qdd.is_finite())
                || q < l.q_min[i]
                || q > l.q_max[i]
            {
                return Verdict::Fail;
            }
            if self.model.in_ball_joint(i) {
                // Checked on the joint's rotation below.
                continue;
            }
            if qd.abs() > l.qd_max[i] * s || qdd.abs() > l.qdd_max[i] * s {
                return Verdict::Fail;
            }
            if let Some(p) = prev {
                let d = if K::is_prismatic(i) {
                    q - p.q[i]
                } else {
                    wrap_pi(q - p.q[i])
                };
                if (d - p.qd[i] * dt).abs() > 0.5 * l.qdd_max[i] * dt * dt
                    || (qd - p.qd[i]).abs() > l.qdd_max[i] * dt
                {
                    return Verdict::Fail;
                }
            }
            lookahead_ok &= qdd.abs() <= l.qdd_max[i] * ACCEL_MARGIN;
        }
        let (wl, al) = self.model.ball_limits();
        let balls = self.model.ball_joints();
        if balls.len() > MAX_BALL_JOINTS {
            // Not a model this gate was built for (`PointingModel::ball_joints`): publish nothing.
            return Verdict::Fail;
        }
        let mut cand = [BallPose::ZERO; MAX_BALL_JOINTS];
        {
            let mut memo = self.ball_memo.borrow_mut();
            for (j, &b) in balls.iter().enumerate() {
                let m = ball::motion(triple(&c.q, b), triple(&c.qd, b), triple(&c.qdd, b));
                let (r, w) = (m.rotation, m.omega);
                let (wn, an) = (w.norm(), m.alpha.norm());
                if wn > wl * s || an > al * s {
                    return Verdict::Fail;
                }
                if let Some(p) = prev {
                    let bp = memo.pose_of(j, p, b);
                    if (ball::turn(&bp.rotation, &r) - bp.omega * dt).norm() > 0.5 * al * dt * dt
                        || (w - bp.omega).norm() > al * dt
                    {
                        return Verdict::Fail;
                    }
                }
                lookahead_ok &= an <= al * ACCEL_MARGIN;
                cand[j] = BallPose {
                    rotation: r,
                    omega: w,
                };
                // Entry j was read above (for the previous command); now it is this one's.
                memo.key[j] = Some(ball_key(c, b));
                memo.pose[j] = cand[j];
            }
        }
        if !(c.x.iter().chain(c.xd.iter()).chain(c.xdd.iter())).all(|v| v.is_finite()) {
            return Verdict::Fail;
        }
        if self.model.residual_amax(&c.q, &c.x) > MANIFOLD_TOL {
            return Verdict::Fail;
        }
        if lookahead_ok && self.continuation_admissible(c, &cand) {
            let forced = self.forced_lookahead.get();
            if forced > 0 {
                // The benchmark hook (`InjectedFault::ForceGateLookahead`).
                self.forced_lookahead.set(forced - 1);
                return Verdict::Lookahead;
            }
            Verdict::Pass
        } else {
            Verdict::Lookahead
        }
    }

    /// The exact look-ahead: the state this command leads to one sample later — the platform
    /// pose x + ẋ·dt + ½ẍ·dt² and rate ẋ + ẍ·dt (constant acceleration, as the controller
    /// integrates), its joints by IK, q̇ and q̈ (ẍ kept) by the step's rate function — is inside
    /// the position limits, within [`NEXT_VELOCITY_MARGIN`] of the velocity limits and
    /// [`LOOKAHEAD_STEP_MARGIN`] of the acceleration limits, consistent with this command (the
    /// rule of the module docs) and, near a ball joint's singularity, on the manifold. That
    /// state is what the next cycle's continuation publishes, whatever it then chooses for the
    /// acceleration.
    fn continuation_admissible(
        &self,
        c: &CtrlCommand<N>,
        balls: &[BallPose; MAX_BALL_JOINTS],
    ) -> bool {
        let l = &self.limits;
        let dt = self.p.controller.dt_s;
        let x = c.x + c.xd * dt + c.xdd * (0.5 * dt * dt);
        let xd = c.xd + c.xdd * dt;
        let Ok(pose) = self.model.ik_near(&x, &c.q) else {
            return false;
        };
        let Ok((qd_next, qdd_next)) = self.model.velocity_and_acceleration(&pose, &xd, &c.xdd)
        else {
            return false;
        };
        let q_next = K::pose_q(&pose);
        // Not deeper into a passive joint's representation singularity (see
        // [`PASSIVE_GUARD_SIN`]); moving out of the band is always allowed.
        let toward_singular = (0..N).any(|i| {
            if !K::is_euler_middle(i) || self.model.in_ball_joint(i) {
                return false;
            }
            let s_next = q_next[i].sin().abs();
            s_next < PASSIVE_GUARD_SIN && s_next < c.q[i].sin().abs()
        });
        if toward_singular {
            return false;
        }
        // Near a ball joint's representation singularity the IK's outer angles carry rounding
        // of about ε/|sin q5| (their sum is what the rotation fixes there): its joints miss the
        // manifold by that much (1.3e-9 at |sin q5| ≈ 1e-7, the fuzz's block 2 of session 17).
        // There the continuation's own Φ is checked; elsewhere that error is below 1e-12.
        let near_ball_singular = self
            .model
            .ball_joints()
            .iter()
            .any(|&b| q_next[b + 1].sin().abs() < BALL_IK_CHECK_SIN);
        // (`residual_amax` is +∞ for a NaN residual, never NaN.)
        if near_ball_singular
            && self.model.residual_amax(q_next, &x) > LOOKAHEAD_MANIFOLD_SHARE * MANIFOLD_TOL
        {
            return false;
        }
        let (wl, al) = self.model.ball_limits();
        let balls_ok = self.model.ball_joints().iter().zip(balls).all(|(&b, bc)| {
            let n = ball::motion(triple(q_next, b), triple(&qd_next, b), triple(&qdd_next, b));
            let wn = n.omega;
            wn.norm() <= wl * NEXT_VELOCITY_MARGIN
                && n.alpha.norm() <= LOOKAHEAD_STEP_MARGIN * al
                && (ball::turn(&bc.rotation, &n.rotation) - bc.omega * dt).norm()
                    <= LOOKAHEAD_STEP_MARGIN * 0.5 * al * dt * dt
                && (wn - bc.omega).norm() <= LOOKAHEAD_STEP_MARGIN * al * dt
        });
        balls_ok
            && (0..N).all(|i| {
                let q = q_next[i];
                if self.model.in_ball_joint(i) {
                    return q >= l.q_min[i] && q <= l.q_max[i];
                }
                let d = if K::is_prismatic(i) {
                    q - c.q[i]
                } else {
                    wrap_pi(q - c.q[i])
                };
                q >= l.q_min[i]
                    && q <= l.q_max[i]
                    && qd_next[i].abs() <= l.qd_max[i] * NEXT_VELOCITY_MARGIN
                    && qdd_next[i].abs() <= l.qdd_max[i] * LOOKAHEAD_STEP_MARGIN
                    && (d - c.qd[i] * dt).abs()
                        <= LOOKAHEAD_STEP_MARGIN * 0.5 * l.qdd_max[i] * dt * dt
                    && (qd_next[i] - c.qd[i]).abs() <= LOOKAHEAD_STEP_MARGIN * l.qdd_max[i] * dt
            })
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
