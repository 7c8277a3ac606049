//! Controlled stops: the brake along the current motion, and the refusal that starts one. May
//! not publish anything the gate has not passed, except rung 5 (the verified brake's next
//! sample, `brake.rs`), and may not brake above the task limits.
//!
//! # The brake
//! A stop cycle never chooses where the joints are in this sample: the task state is the last
//! command's continuation (y + ẏ·dt + ½ÿ·dt², ẏ + ÿ·dt) and φz is the controller's own
//! integration — the one state the previous command already promised, so its position and
//! velocity are consistent with it by construction. What a stop cycle chooses is the
//! acceleration of the coming sample, on the **tangent** of the current motion: ÿ = −f·λ·ẏ
//! with λ = min(1/dt, min_i a_max,i/|ẏ_i|) — every task axis decelerates together, the pose
//! stays on the line it was moving along (a paused path stays on the path), never above the
//! task limits `task_a_max`. Rungs, in order, each a controller step through the gate
//! ([`super::gate`]: admissible, and its own brake verified to rest):
//! 1. f = 1 with the nullspace optimisation on (holds only);
//! 2. f = 1 with φz braked;
//! 3. f = 1/4;
//! 4. f = 0 (coast), φz braked on rungs 2-4;
//! 5. the next sample of the last command's verified brake (`brake.rs`): no controller, no
//!    check that can fail — it was verified before that command went out.
//!
//! The first rung whose output is safe is published. Rung 5 always exists, so there is no
//! relaxed pass, no rung above the task limits and no velocity step; at rest the command has
//! exactly q̇ = q̈ = 0. ([`MotionEvents::brake_rungs`] counts the rungs published.)
//!
//! Bound: at most 4 controller steps per stop cycle (3 when φz is braked), each with its gate
//! verdict, and one brake sample.

use super::*;

/// Fraction of the joint acceleration limits within which a step with φz braked plans its φ̈z
/// ([`NullspaceController::brake_step`]; the controller's own `limit_margin`, 0.98 by default,
/// still holds for the velocity and position limits): headroom for the change of the manifold's
/// curvature over the next samples near a passive joint.
pub(crate) const BRAKE_LIMIT_MARGIN: f64 = 0.9;

/// Brake rungs that are controller steps (see the module docs).
const RUNGS: usize = 4;
/// Entries of [`MotionEvents::brake_rungs`]: one per rung, the last the verified brake's sample.
pub const RUNG_SLOTS: usize = RUNGS + 1;

/// Internal: the attempt's output was admissible but not safe (its brake not verified).
pub(crate) const NOT_SAFE: u32 = u32::MAX - 1;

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
    /// λ of the tangent brake at task velocity `v` (its five axes): min(1/dt, minᵢ a_max,ᵢ/|vᵢ|)
    /// over the axes that move — every axis decelerated together within `task_a_max` (the stop
    /// rungs' law and the verified brake's, `brake.rs`).
    pub(crate) fn tangent_lambda(&self, v: &[f64]) -> f64 {
        let mut lambda = 1.0 / self.p.controller.dt_s;
        for (vi, ai) in v.iter().zip(self.p.task_a_max.iter()) {
            if *vi != 0.0 {
                lambda = lambda.min(ai / vi.abs());
            }
        }
        lambda
    }

    /// The task acceleration of brake rung `rung` from task velocity `v0` (see the module docs).
    fn brake_accel(&self, rung: usize, v0: &Vector5<f64>) -> Vector5<f64> {
        let lambda = self.tangent_lambda(v0.as_slice());
        let f = match rung {
            0 | 1 => 1.0,
            2 => 1.0 / 4.0,
            _ => 0.0,
        };
        -v0 * (f * lambda)
    }

    /// One cycle of a controlled stop (see the module docs). Returns the cycle's code.
    pub(crate) fn stop_cycle(&mut self, stop_nullspace: bool) -> u32 {
        let (y0, v0) = continuation_task(self.predicted());
        let mut done = None;
        for rung in 0..RUNGS {
            let nullspace = rung == 0;
            if nullspace && stop_nullspace {
                continue;
            }
            let ydd = self.brake_accel(rung, &v0);
            if self.attempt((y0, v0, ydd), nullspace, false).is_ok() {
                done = Some(rung);
                break;
            }
        }
        let code = match done {
            Some(_) => codes::STOPPING,
            // No controller rung was safe: the verified brake's next sample.
            None => self.publish_brake_sample(),
        };
        let rung = done.unwrap_or(RUNGS);
        self.events.brake_rungs[rung] += 1;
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
        code
    }

    /// Begin a stop after a refusal in this cycle and run its first cycle now. Near a position
    /// limit (the refusal is about one) the nullspace motion is braked too: it could otherwise
    /// carry a joint into the limit while the task stops. A stop of the nullspace motion already
    /// under way (or done) stays one: a later refusal — a client streaming on into the limit,
    /// each sample a jump from the stopped pose — does not restart the nullspace motion there.
    pub(crate) fn refuse_and_stop(&mut self, code: u32) -> u32 {
        let code = if code == NOT_SAFE {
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
