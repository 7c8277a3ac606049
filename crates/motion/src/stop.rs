//! Controlled stops: the brake along the current motion, and the refusal that starts one.
//!
//! # The brake
//! A stop cycle never chooses where the joints are in this sample: the task state is the last
//! command's continuation (y + ẏ·dt + ½ÿ·dt², ẏ + ÿ·dt) and φz is the controller's own
//! integration — the one state the previous command already promised, so its position and
//! velocity are consistent with it by construction. What a stop cycle chooses is the
//! acceleration of the coming sample, on the **tangent** of the current motion: ÿ = −f·λ·ẏ
//! with λ = min(1/dt, min_i a_max,i/|ẏ_i|) — every task axis decelerates together, the pose
//! stays on the line it was moving along (a paused path stays on the path), never above the
//! task limits `task_a_max`. Rungs, in order, each through the gate ([`super::gate`]):
//! 1. f = 1 with the nullspace optimisation on (holds only);
//! 2. f = 1 with φz braked;
//! 3. f = 1/4;
//! 4. f = 0 (coast);
//! 5. the previous task and φz accelerations kept (ÿ and φ̈z unchanged: the exact
//!    constant-acceleration continuation of the last command, the state its look-ahead
//!    checked — q, q̇ and q̈ — so after a safe command this rung is admissible by construction,
//!    `gate.rs` "Why a safe command has an admissible successor") — φz braked on rungs 2-4.
//!
//! (The fuzz publishes rungs 1-3 only: 240 000 cycles before this ladder was cut from seven
//! rungs — f = 1/16 and 1/64 between 1/4 and the coast — published rungs 1-3 and, 43 times,
//! the re-run of an admissible one; [`MotionEvents::brake_rungs`] counts them.)
//!
//! The first rung whose output is safe is published; if none is safe, the first admissible
//! one is published (its look-ahead leaves a limit: counted in
//! [`MotionEvents::lookahead_fallbacks`]) as its attempt left it (kept in the spare slot, not
//! re-run); if none is even admissible the coast is published anyway and counted as an
//! invariant breach ([`codes::BRAKE_BEYOND_LIMITS`], [`MotionEvents::invariant_breaches`]) —
//! the fuzz asserts that this never happens. There is no relaxed pass and no rung above the
//! task limits; at rest the command has exactly q̇ = q̈ = 0.
//!
//! Bound: at most 5 controller steps per stop cycle (one per rung; 4 when φz is braked).

use super::*;

/// Fraction of the joint acceleration limits within which a step with φz braked plans its φ̈z
/// ([`NullspaceController::brake_step`]; the controller's own `limit_margin`, 0.98 by default,
/// still holds for the velocity and position limits).
/// Braking φz "as hard as the joints allow" put the most-limited joint at 98 % of its q̈ limit;
/// near a passive joint with high curvature the next sample's velocity step then exceeds
/// q̈_max·dt whatever the next rung does (the look-ahead refuses every rung, and one cycle later
/// no rung is admissible). Replaying the fuzz blocks of the 10⁷ run that had invariant breaches
/// (seed 1: blocks 12 and 146, milling worlds) with 0.9: 0 breaches, 0 violations (were 8 and
/// 27 breaches).
pub(crate) const BRAKE_LIMIT_MARGIN: f64 = 0.9;

/// Brake rungs (see the module docs).
const RUNGS: usize = 5;
/// Entries of [`MotionEvents::brake_rungs`]: one per rung, and the admissible-only fallback.
pub const RUNG_SLOTS: usize = RUNGS + 1;

/// Internal: the attempt's output was admissible but not safe (look-ahead).
pub(crate) const LOOKAHEAD_ONLY: u32 = u32::MAX - 1;

/// The task state a stop cycle starts from: the last command's continuation
/// ([`PointingMotion::predicted`]) with velocities below 1e-12 set to 0.
pub(crate) fn continuation_task(
    (y0, mut v0): (Vector5<f64>, Vector5<f64>),
) -> (Vector5<f64>, Vector5<f64>) {
    for v in v0.iter_mut() {
        if v.abs() < 1e-12 {
            *v = 0.0;
        }
    }
    (y0, v0)
}

impl<K: PointingModel<N>, const N: usize> PointingMotion<K, N> {
    /// The task acceleration of brake rung `rung` from task velocity `v0` (see the module docs).
    fn brake_accel(&self, rung: usize, v0: &Vector5<f64>) -> Vector5<f64> {
        let dt = self.p.controller.dt_s;
        let mut lambda = 1.0 / dt;
        for i in 0..5 {
            if v0[i] != 0.0 {
                lambda = lambda.min(self.p.task_a_max[i] / v0[i].abs());
            }
        }
        let f = match rung {
            0 | 1 => 1.0,
            2 => 1.0 / 4.0,
            3 => 0.0,
            _ => return self.ydd,
        };
        -v0 * (f * lambda)
    }

    /// One cycle of a controlled stop (see the module docs). Returns the cycle's code.
    pub(crate) fn stop_cycle(&mut self, stop_nullspace: bool) -> u32 {
        let (y0, v0) = continuation_task(self.predicted());
        let mut done = None;
        let mut spare_rung = 0;
        self.spare.valid = false;
        self.spare.collect = true;
        for rung in 0..RUNGS {
            let nullspace = rung == 0;
            if nullspace && stop_nullspace {
                continue;
            }
            let ydd = self.brake_accel(rung, &v0);
            if rung == RUNGS - 1 {
                // The last rung keeps φ̈z too: the exact continuation of the last command.
                self.continue_phi_acc = Some(self.out.xdd[5]);
            }
            let had_spare = self.spare.valid;
            match self.attempt((y0, v0, ydd), nullspace, false) {
                Ok(()) => {
                    done = Some(rung);
                    break;
                }
                Err(LOOKAHEAD_ONLY) if !had_spare && self.spare.valid => spare_rung = rung,
                Err(_) => {}
            }
        }
        self.spare.collect = false;
        let fallback = done.is_none() && self.spare.valid;
        if fallback {
            // No rung was safe: the first admissible one, as its attempt left it.
            self.ctrl.set_step_state(&self.spare.state);
            self.out = self.spare.out;
            self.have_out = true;
            self.out_safe = false;
            self.status = self.spare.status;
            (self.y, self.yd, self.ydd) = self.spare.task;
            self.events.lookahead_fallbacks += 1;
            done = Some(spare_rung);
        }
        self.spare.valid = false;
        let Some(rung) = done else {
            return self.brake_beyond_limits(y0, v0);
        };
        self.events.brake_rungs[if fallback { RUNG_SLOTS - 1 } else { rung }] += 1;
        if rung > usize::from(!stop_nullspace) {
            self.events.stop_fallbacks += 1;
        }
        if self.at_rest_task() && (!stop_nullspace || self.joints_at_rest()) {
            self.mode = if stop_nullspace {
                TaskMode::Stopped
            } else {
                TaskMode::Holding
            };
            if let Some(goal) = self.pending_target.take() {
                self.start_target(goal);
            }
        }
        codes::STOPPING
    }

    /// No rung was admissible: publish the coast (the previous command's continuation with
    /// ÿ = 0, φz braked) without the gate — finite and on the manifold if the controller
    /// produced it, else the previous command's pose again — and count the breach.
    fn brake_beyond_limits(&mut self, y0: Vector5<f64>, v0: Vector5<f64>) -> u32 {
        self.events.invariant_breaches += 1;
        self.out_safe = false;
        self.steps_run += 1;
        let sp = CtrlSetpoint {
            y: y0,
            yd: v0,
            ydd: Vector5::zeros(),
        };
        self.backup = self.ctrl.step_state();
        let mut out = CtrlCommand::<N>::default();
        // Published only if finite everywhere, inside every limit and on the manifold (the
        // continuity bounds are what could not be met); otherwise the previous pose at rest: a
        // velocity step, but finite, inside the limits and on the manifold.
        match self.ctrl.hold_step(&sp, &mut out) {
            Ok(st)
                if out
                    .q
                    .iter()
                    .chain(out.qd.iter())
                    .chain(out.qdd.iter())
                    .chain(out.x.iter())
                    .chain(out.xd.iter())
                    .chain(out.xdd.iter())
                    .all(|v| v.is_finite())
                    && self.q_inside(&out.q)
                    && self.model.residual_amax(&out.q, &out.x) <= gate::MANIFOLD_TOL
                    && {
                        let (v, a) = self.rate_fractions(&out);
                        v <= 1.0 && a <= 1.0
                    } =>
            {
                self.out = out;
                self.have_out = true;
                self.status = Some(st);
                (self.y, self.yd, self.ydd) = (y0, v0, Vector5::zeros());
            }
            _ => {
                self.ctrl.set_step_state(&self.backup);
                let x = self.out.x;
                self.out.qd = SVector::zeros();
                self.out.qdd = SVector::zeros();
                self.out.xd = Vector6::zeros();
                self.out.xdd = Vector6::zeros();
                (self.y, self.yd, self.ydd) = (y_of(&x), Vector5::zeros(), Vector5::zeros());
                self.ctrl.reset(x[5], 0.0);
            }
        }
        codes::BRAKE_BEYOND_LIMITS
    }

    /// Begin a stop after a refusal in this cycle and run its first cycle now. Near a position
    /// limit (the refusal is about one) the nullspace motion is braked too: it could otherwise
    /// carry a joint into the limit while the task stops. A stop of the nullspace motion already
    /// under way (or done) stays one: a later refusal — a client streaming on into the limit,
    /// each sample a jump from the stopped pose — does not restart the nullspace motion there.
    pub(crate) fn refuse_and_stop(&mut self, code: u32) -> u32 {
        let code = if code == LOOKAHEAD_ONLY {
            codes::REJECT_UNSAFE
        } else {
            code
        };
        self.reject(code);
        let ns = matches!(
            code,
            codes::REJECT_WORKSPACE | codes::REJECT_WORKSPACE_PHI_Z | codes::REJECT_STOPPING_POINT
        ) || matches!(
            self.mode,
            TaskMode::Stopped
                | TaskMode::Stopping {
                    then_stop_nullspace: true
                }
        );
        self.mode = TaskMode::Stopping {
            then_stop_nullspace: ns,
        };
        let c = self.stop_cycle(ns);
        if c == codes::BRAKE_BEYOND_LIMITS {
            c
        } else {
            code
        }
    }
}
