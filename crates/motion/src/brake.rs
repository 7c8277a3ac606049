//! The verified brake: the stop that always exists. Every published command carries one — its
//! samples to rest were checked by the gate before the command went out — and the last resort
//! of a stop cycle publishes that brake's next sample. May not change any state except where it
//! publishes ([`PointingMotion::publish_brake_sample`]).
//!
//! # The brake of a command
//! A fixed law of the state, applied sample by sample from the command c₀ (no controller, no
//! optimisation, no choice): sample k+1 of the brake is
//! - the task and φz continued over one sample with c_k's accelerations (the state c_k already
//!   promised): x_{k+1} = x_k + ẋ_k·dt + ½ẍ_k·dt², ẋ_{k+1} = ẋ_k + ẍ_k·dt (components below
//!   1e-12 set to 0);
//! - its acceleration the brake law of ẋ_{k+1}: the task on its tangent,
//!   ÿ = −ẏ·min(1/dt, minᵢ a_max,ᵢ/|ẏᵢ|) (every axis decelerates together, within
//!   `task_a_max`, the pose stays on the line it was moving along), and φz toward rest as hard
//!   as the joints take it at this sample: φ̈z = −φ̇z/dt (at most [`PHI_BRAKE_MAX_FACTOR`] times
//!   the task's angular a_max) clamped to the interval in which every joint's q̈ — affine in
//!   φ̈z, q̈ = q̈₀ + J̃₆·φ̈z — stays inside [`PHI_BRAKE_ACCEL_SHARE`] of its limit (a ball joint:
//!   its |α|, `motiongen_kinematics::ball::alpha_affine`); 0 where that interval is empty;
//! - its joints by the IK of x_{k+1} seeded with c_k's (the branch kept; unlimited revolute
//!   joints continued by whole turns as the controller does) and q̇, q̈ by the model's rate
//!   function of (ẋ_{k+1}, ẍ_{k+1}) — the functions the controller's step uses.
//!
//! The law depends on the state only, so the brake of c₁ is the brake of c₀ without its first
//! sample. The task part ends exactly at rest after |ẏᵢ|/a_max,ᵢ/dt + 2 samples at most; φz's
//! depends on what the joints leave along the way — a brake that does not reach rest within
//! the budget is simply not verified (below). A rest command's brake is itself.
//!
//! # Why a stop always exists (DESIGN.md §6)
//! A candidate is **safe** ([`super::gate`]) when it is admissible and every sample of its
//! brake is admissible after the one before it (the gate's rule, checked here sample by sample
//! with the same code), up to rest. Only safe commands are published, and a brake sample is
//! one: its own brake is the rest of the brake that was verified. So after any published
//! command its brake's next sample exists and is admissible — the same function on the same
//! bits gives the same sample — and a stop cycle in which no controller candidate is safe
//! publishes it ([`PointingMotion::publish_brake_sample`]; counted in the last slot of
//! [`MotionEvents::brake_rungs`]). By induction every published sequence stays admissible,
//! whatever arrives; there is no relaxed pass and no velocity step. (The fuzz re-checks the
//! next sample's admissibility on every cycle: [`MotionEvents::continuation_refused`].)
//!
//! On the manifold: the brake's joints are the IK's, on the manifold to rounding (the arm's
//! Newton IK accepts |Φ|∞ ≤ 1e-11); near a passive joint's representation singularity
//! (a middle Euler angle within [`super::gate::IK_CHECK_RAD`] of 0 or ±π) the IK's outer angles
//! carry ε/|sin q|, and there each sample's Φ is evaluated too.
//!
//! # Bound
//! The gate verifies at most [`BRAKE_SAMPLES_PER_CYCLE`] brake samples per cycle in all (each an
//! IK, the rate function and the admissibility rule); a candidate whose brake is not verified
//! within what is left is not safe. So a brake longer than that budget is never published, and
//! the cycle's work stays bounded whatever its candidates do. Publishing a brake sample costs one
//! more sample (no verification: it was verified).

use super::*;
use gate::{triple, BallFrames, BallPose, NO_BALL_FRAMES};
use motiongen_kinematics::ball;
use motiongen_kinematics::pointing::MAX_BALL_JOINTS;

/// Brake samples the gate verifies per cycle, over all its candidates (see the module docs):
/// also the longest brake a safe command may have. At the default limits the task's brake from
/// v_max takes 51 samples (100 mm/s at 2 m/s², 20°/s at 400°/s²; the UR5 file 72); the longest
/// verified in the fuzz was 52 on the hexapod. The config check keeps a stop from v_max within
/// it, 4 samples to spare (`v_max / a_max ≤ 76 ms`). 80 rather than 96: the worst cycle's time
/// (`motiongen bench worst`, BENCHMARKS.md), at one IK, the rates and the rule per sample
/// (≈ 1.5–2 µs).
pub const BRAKE_SAMPLES_PER_CYCLE: u32 = 80;

/// Share of the brake budget's time within which the controller keeps φz able to stop while
/// its bound is engaged ([`PointingController::set_phi_z_stop_time`]: |φ̇z| at most what
/// `PHI_Z_STOP_SHARE` (½) of the braking φ̈z the joints leave at the current pose stops in
/// that time, 40 ms).
///
/// Why a bound, and why engaged by the brake's length: the UR5's nullspace motion runs φz up
/// to 1.3 rad/s where its wrist brakes φz at ≈ 10 rad/s² along the brake — 130 samples,
/// beyond the budget, so its tracking was refused as unsafe — while the hexapod's milling path
/// needs no bound (its brakes stay short) and any bound that binds there changes the paper's φz
/// (a fixed 19°/s, or this one always on: φz 6.2° at the path's end instead of 11.0°). The
/// length of the brake just published measures the braking ability along the brake, which the
/// pose's own φ̈z overstates (34 rad/s² at the UR5's pose above): the bound engages once a
/// published brake reaches [`PHI_Z_BOUND_ENGAGE`] of the budget (40 samples left in reserve
/// while it takes hold) and is released below [`PHI_Z_BOUND_RELEASE`].
pub const PHI_Z_STOP_BUDGET_SHARE: f64 = 0.5;
/// The φz bound engages once a published brake is this share of the budget long.
pub const PHI_Z_BOUND_ENGAGE: f64 = 0.5;
/// The φz bound is released once a published brake is shorter than this share of the budget.
pub const PHI_Z_BOUND_RELEASE: f64 = 0.25;

/// What the brake verification did (cumulative; [`PointingMotion::brake_stats`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct BrakeStats {
    /// Brakes verified to rest (the gate's safe candidates).
    pub verified: u64,
    /// The most samples a verified brake had.
    pub longest: u32,
    /// Brake samples evaluated, verified or not (each an IK, the rates and the rule).
    pub samples: u64,
    /// Times the controller's φz stop bound was engaged by a long brake
    /// ([`PHI_Z_BOUND_ENGAGE`]; the hexapod's milling path never engages it).
    pub phi_z_bound_engaged: u64,
    /// Verifications cut short by the cycle's budget ([`BRAKE_SAMPLES_PER_CYCLE`]): the
    /// candidate was taken as not safe.
    pub budget_exhausted: u64,
}

/// Fraction of the joints' acceleration limits within which each brake sample's φz
/// deceleration is chosen (see the module docs): the rest covers the change of the manifold's
/// curvature over one sample and the rounding (the UR5 world's wrist, braked at a fixed
/// deceleration that took it to 99.8 % of its limit at the first sample, passed 100 % twenty
/// samples later).
pub const PHI_BRAKE_ACCEL_SHARE: f64 = 0.8;
/// Largest φz deceleration of the brake, as a multiple of the task's angular a_max (what
/// [`PointingMotion::brake_samples_lower_bound`] counts on).
const PHI_BRAKE_MAX_FACTOR: f64 = 16.0;

/// Velocities (m/s, rad/s) below which the brake sets a component to 0.
const REST_SNAP: f64 = 1e-12;

/// A command at rest: every rate exactly zero (its brake is itself).
pub(crate) fn at_rest<const N: usize>(c: &CtrlCommand<N>) -> bool {
    c.xd.iter()
        .chain(c.xdd.iter())
        .chain(c.qd.iter())
        .chain(c.qdd.iter())
        .all(|v| *v == 0.0)
}

impl<K: PointingModel<N>, const N: usize> PointingMotion<K, N> {
    /// The brake law's task acceleration at velocity `xd` (see the module docs): every task axis
    /// decelerated together on its tangent within `task_a_max`; φ̈z 0 (chosen per sample from
    /// the joints, [`Self::brake_next_into`]).
    fn brake_law(&self, xd: &Vector6<f64>) -> Vector6<f64> {
        let lambda = self.tangent_lambda(&xd.as_slice()[..5]);
        Vector6::new(
            -xd[0] * lambda,
            -xd[1] * lambda,
            -xd[2] * lambda,
            -xd[3] * lambda,
            -xd[4] * lambda,
            0.0,
        )
    }

    /// The sample after `c` on `c`'s brake (see the module docs), `c` itself if it is at rest,
    /// and its ball joints' [`BallFrames`] in `frames`. `Err` where the IK or the rates fail
    /// there (no such brake).
    pub(crate) fn brake_next(
        &self,
        c: &CtrlCommand<N>,
        frames: &mut BallFrames,
    ) -> Result<CtrlCommand<N>, ()> {
        let mut next = CtrlCommand::<N>::default();
        self.brake_next_into(c, &mut next, frames).map(|()| next)
    }

    /// [`Self::brake_next`] written into `next` (no copy of the command; the verification's
    /// loop).
    fn brake_next_into(
        &self,
        c: &CtrlCommand<N>,
        next: &mut CtrlCommand<N>,
        frames: &mut BallFrames,
    ) -> Result<(), ()> {
        if at_rest(c) {
            *next = *c;
            self.ball_frames(&next.q, frames);
            return Ok(());
        }
        let dt = self.p.controller.dt_s;
        let x = c.x + c.xd * dt + c.xdd * (0.5 * dt * dt);
        let mut xd = c.xd + c.xdd * dt;
        for v in xd.iter_mut() {
            if v.abs() < REST_SNAP {
                *v = 0.0;
            }
        }
        let mut xdd = self.brake_law(&xd);
        let pose = self.model.ik_near(&x, &c.q).map_err(|_| ())?;
        next.q = *K::pose_q(&pose);
        let l = &self.limits;
        for i in 0..N {
            if !K::is_prismatic(i) && !l.q_min[i].is_finite() && !l.q_max[i].is_finite() {
                // As the controller's step: the multiple of 2π nearest to the last command.
                // (Within half a turn the multiple is 0: no rounding.)
                let (d, tau) = (c.q[i] - next.q[i], core::f64::consts::TAU);
                if d.abs() > core::f64::consts::PI {
                    next.q[i] += (d / tau).round() * tau;
                }
            }
        }
        // The ball joints' rotations and axes of this sample, once: for φ̈z's interval here and
        // for the rule after (the gate's `admissible`).
        self.ball_frames(&next.q, frames);
        if xd[5] == 0.0 {
            (next.qd, next.qdd) = self
                .model
                .velocity_and_acceleration(&pose, &xd, &xdd)
                .map_err(|_| ())?;
        } else {
            // φ̈z of this sample: toward rest (at most −φ̇z/dt) as hard as the joints take it
            // here, inside PHI_BRAKE_ACCEL_SHARE of their limits (q̈ is affine in φ̈z).
            let m = self.model.task_motion(&pose, &xd, &xdd).map_err(|_| ())?;
            let (lo, hi) = self.phi_acc_interval(frames, &m);
            let cap = PHI_BRAKE_MAX_FACTOR * self.p.task_a_max[3];
            let want = (-xd[5] / dt).clamp(-cap, cap);
            let a = if lo <= hi { want.clamp(lo, hi) } else { 0.0 };
            xdd[5] = a;
            next.qd = m.qd;
            next.qdd = m.qdd + m.j6 * a;
        }
        next.x = *K::pose_x(&pose);
        next.xd = xd;
        next.xdd = xdd;
        Ok(())
    }

    /// The ball joints' [`BallFrames`] of joints `q`.
    fn ball_frames(&self, q: &SVector<f64, N>, frames: &mut BallFrames) {
        for (f, &b) in frames.iter_mut().zip(self.model.ball_joints()) {
            *f = ball::rotation_and_axes(triple(q, b));
        }
    }

    /// Whether every sample of `c`'s brake is admissible after the one before it, up to rest,
    /// within what is left of this cycle's budget ([`BRAKE_SAMPLES_PER_CYCLE`]); `Some` of the
    /// brake's length in samples if so (0: `c` is at rest). `balls`: `c`'s ball joints
    /// ([`BallPose`]s), as the gate computed them.
    pub(crate) fn brake_verified(
        &self,
        c: &CtrlCommand<N>,
        balls: &[BallPose; MAX_BALL_JOINTS],
    ) -> Option<u32> {
        if at_rest(c) {
            return Some(0);
        }
        if self.brake_samples_lower_bound(c) > self.brake_budget.get() {
            // Cannot end within the budget: not tried.
            self.count_budget_exhausted();
            return None;
        }
        // Two buffers used in turn (sample k in one, k+1 written into the other): no copy of
        // the command or its ball joints per sample. The first sample's predecessor is `c`.
        let mut cmds = [CtrlCommand::<N>::default(), CtrlCommand::<N>::default()];
        let mut bps = [[BallPose::ZERO; MAX_BALL_JOINTS]; 2];
        let mut frames = NO_BALL_FRAMES;
        let mut samples = 0u32;
        let ok = loop {
            let cur = samples % 2;
            let [b0, b1] = &mut cmds;
            let (prev, next) = if cur == 0 { (&*b0, b1) } else { (&*b1, b0) };
            let prev = if samples == 0 { c } else { prev };
            if at_rest(prev) {
                break true;
            }
            let left = self.brake_budget.get();
            if left == 0 {
                self.count_budget_exhausted();
                break false;
            }
            self.brake_budget.set(left - 1);
            let [p0, p1] = &mut bps;
            let (prev_balls, next_balls) = if cur == 0 { (&*p0, p1) } else { (&*p1, p0) };
            let prev_balls = if samples == 0 { balls } else { prev_balls };
            samples += 1;
            if self.brake_next_into(prev, next, &mut frames).is_err()
                || (samples == 1 && self.toward_singular(c, next))
                || !self.admissible(next, Some((prev, prev_balls)), next_balls, Some(&frames))
            {
                break false;
            }
        };
        let mut st = self.brake_stats.get();
        st.samples += u64::from(samples);
        if ok {
            st.verified += 1;
            st.longest = st.longest.max(samples);
        }
        self.brake_stats.set(st);
        ok.then_some(samples)
    }

    fn count_budget_exhausted(&self) {
        let mut st = self.brake_stats.get();
        st.budget_exhausted += 1;
        self.brake_stats.set(st);
    }

    /// Engage or release the controller's φz stop bound
    /// ([`PointingController::set_phi_z_stop_time`]) from the length of the brake just
    /// published (`samples`): engaged once a brake reaches [`PHI_Z_BOUND_ENGAGE`] of the budget,
    /// released when one is back below [`PHI_Z_BOUND_RELEASE`] (see [`PHI_Z_STOP_BUDGET_SHARE`]).
    pub(crate) fn follow_brake_length(&mut self, samples: u32) {
        self.out_brake_samples = samples;
        let budget = f64::from(BRAKE_SAMPLES_PER_CYCLE);
        let len = f64::from(samples);
        if !self.phi_z_bound_on && len >= PHI_Z_BOUND_ENGAGE * budget {
            self.phi_z_bound_on = true;
            let mut st = self.brake_stats.get();
            st.phi_z_bound_engaged += 1;
            self.brake_stats.set(st);
            self.ctrl
                .set_phi_z_stop_time(PHI_Z_STOP_BUDGET_SHARE * budget * self.p.controller.dt_s);
        } else if self.phi_z_bound_on && len < PHI_Z_BOUND_RELEASE * budget {
            self.phi_z_bound_on = false;
            self.ctrl.set_phi_z_stop_time(f64::INFINITY);
        }
    }

    /// The interval (lo, hi) of φ̈z at a brake sample (its ball joints' `frames`, task motion `m`
    /// with φ̈z = 0)
    /// inside which every joint stays within [`PHI_BRAKE_ACCEL_SHARE`] of its acceleration
    /// limit (a ball joint: |α|): q̈ = a₀ + J̃₆·φ̈z is affine in φ̈z. Empty (lo > hi) where the
    /// task's brake alone leaves a limit.
    fn phi_acc_interval(
        &self,
        frames: &BallFrames,
        m: &motiongen_kinematics::pointing::TaskMotion<N>,
    ) -> (f64, f64) {
        let l = &self.limits;
        let share = PHI_BRAKE_ACCEL_SHARE;
        let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
        for i in 0..N {
            if self.model.in_ball_joint(i) {
                continue;
            }
            let (a0, d, amax) = (m.qdd[i], m.j6[i], share * l.qdd_max[i]);
            if d.abs() < 1e-12 {
                if a0.abs() > amax {
                    return (1.0, -1.0);
                }
                continue;
            }
            let (u, v) = ((-amax - a0) / d, (amax - a0) / d);
            let (u, v) = if d > 0.0 { (u, v) } else { (v, u) };
            lo = lo.max(u);
            hi = hi.min(v);
        }
        let (_, al) = self.model.ball_limits();
        for (f, &b) in frames.iter().zip(self.model.ball_joints()) {
            let (p, r) =
                ball::alpha_affine_of(&f.1, triple(&m.qd, b), triple(&m.qdd, b), triple(&m.j6, b));
            // |p + r·t| ≤ R ⇔ rr·t² + 2·pr·t + pp − R² ≤ 0.
            let (rr, pr, pp, big_r) = (r.norm_squared(), p.dot(&r), p.norm_squared(), share * al);
            if rr < 1e-24 {
                if pp > big_r * big_r {
                    return (1.0, -1.0);
                }
                continue;
            }
            let disc = pr * pr - rr * (pp - big_r * big_r);
            if disc < 0.0 {
                return (1.0, -1.0);
            }
            let sq = disc.sqrt();
            lo = lo.max((-pr - sq) / rr);
            hi = hi.min((-pr + sq) / rr);
        }
        (lo, hi)
    }

    /// A lower bound on the samples `c`'s brake takes to rest: its first sample's velocity over
    /// the law's largest decelerations.
    fn brake_samples_lower_bound(&self, c: &CtrlCommand<N>) -> u32 {
        let dt = self.p.controller.dt_s;
        let a = &self.p.task_a_max;
        let v = c.xd + c.xdd * dt;
        let mut t = v[5].abs() / (PHI_BRAKE_MAX_FACTOR * a[3]);
        for i in 0..5 {
            t = t.max(v[i].abs() / a[i]);
        }
        let n = (t / dt).floor();
        if n.is_finite() && n < u32::MAX as f64 {
            n as u32
        } else {
            u32::MAX
        }
    }

    /// Whether the brake's first sample `next` moves a passive joint's middle angle (not a
    /// ball joint's) deeper into the band of its representation singularity than `c`
    /// ([`gate::PASSIVE_GUARD_SIN`]); moving out of the band is always allowed. A condition on
    /// candidates, not on brake samples: a brake, once verified, may pass through.
    fn toward_singular(&self, c: &CtrlCommand<N>, next: &CtrlCommand<N>) -> bool {
        (0..N).any(|i| {
            if !K::is_euler_middle(i) || self.model.in_ball_joint(i) {
                return false;
            }
            let s_next = next.q[i].sin().abs();
            s_next < gate::PASSIVE_GUARD_SIN && s_next < c.q[i].sin().abs()
        })
    }

    /// The last resort of a stop cycle: publish the next sample of the last command's verified
    /// brake (admissible by construction; see the module docs). Its admissibility is checked
    /// once more; should it fail — it cannot while every published command is safe — the
    /// command is published anyway and counted as a breach ([`codes::BRAKE_BEYOND_LIMITS`]).
    pub(crate) fn publish_brake_sample(&mut self) -> u32 {
        let Ok((next, ok)) = self.checked_brake_sample() else {
            return self.breach_hold();
        };
        self.out = next;
        self.have_out = true;
        self.out_safe = ok;
        self.follow_brake_length(self.out_brake_samples.saturating_sub(1));
        (self.y, self.yd, self.ydd) = (y_of(&next.x), head5(&next.xd), head5(&next.xdd));
        self.ctrl.adopt(&next);
        if ok {
            codes::STOPPING
        } else {
            self.events.invariant_breaches += 1;
            codes::BRAKE_BEYOND_LIMITS
        }
    }

    /// The next sample of the last command's brake and whether the rule admits it after that
    /// command (the last rung's re-check and the fuzz's probe); `Err` where the IK or the rates
    /// fail there.
    pub(crate) fn checked_brake_sample(&self) -> Result<(CtrlCommand<N>, bool), ()> {
        let mut frames = NO_BALL_FRAMES;
        let next = self.brake_next(&self.out, &mut frames)?;
        let prev_balls = self.out_ball_poses();
        let mut next_balls = [BallPose::ZERO; MAX_BALL_JOINTS];
        let ok = self.admissible(
            &next,
            Some((&self.out, &prev_balls)),
            &mut next_balls,
            Some(&frames),
        );
        Ok((next, ok))
    }

    /// No brake sample exists (the IK or the rates failed on the last command's brake: not
    /// possible after a safe command): the last command's pose at rest — a velocity step, but
    /// finite, inside the position limits and on the manifold — counted as a breach.
    fn breach_hold(&mut self) -> u32 {
        self.events.invariant_breaches += 1;
        self.out.qd = SVector::zeros();
        self.out.qdd = SVector::zeros();
        self.out.xd = Vector6::zeros();
        self.out.xdd = Vector6::zeros();
        self.out_safe = true;
        (self.y, self.yd, self.ydd) = (y_of(&self.out.x), Vector5::zeros(), Vector5::zeros());
        self.ctrl.reset(self.out.x[5], 0.0);
        codes::BRAKE_BEYOND_LIMITS
    }
}
