//! `track` mode: checks a streamed setpoint against the commanded task (jump, velocity,
//! acceleration, stopping point) and tracks it; `on_jump = "blend"` turns a jump into a generated
//! approach.

use super::*;

/// Fractions of the way from the commanded task's continuation to a tracked setpoint tried when
/// the setpoint itself is not admissible (0 = the continuation with the setpoint's ÿ).
const TRACK_APPROACH: [f64; 2] = [0.5, 0.0];

impl<K: PointingModel<N>, const N: usize> PointingMotion<K, N> {
    /// A setpoint's task state as sent.
    pub(crate) fn task_of(sp: &TaskSetpoint) -> TaskState {
        (
            Vector5::from_column_slice(&sp.y),
            Vector5::from_column_slice(&sp.yd),
            Vector5::from_column_slice(&sp.ydd),
        )
    }

    /// Checks a tracked sample (as played by the stream clock) against the commanded task.
    pub(crate) fn check_track(&self, task: &TaskState) -> Result<TaskState, u32> {
        let (y, yd, ydd) = *task;
        if !(y.iter().chain(yd.iter()).chain(ydd.iter())).all(|v| v.is_finite()) {
            return Err(codes::REJECT_NON_FINITE);
        }
        if y[4].abs() > core::f64::consts::FRAC_PI_2 - self.p.gimbal_margin_rad {
            return Err(codes::REJECT_GIMBAL_LOCK);
        }
        let dt = self.p.controller.dt_s;
        let (y_pred, yd_pred) = self.predicted();
        let s = 1.0 + 1e-9;
        for i in 0..5 {
            let (v, a) = (self.p.task_v_max[i], self.p.task_a_max[i]);
            // After a blended jump the stream is tracked again only where it continues the
            // generated approach exactly (at rest there, in practice).
            let tol = if self.blending {
                BLEND_RESUME_TOL
            } else {
                self.p.jump_tolerance[i]
            };
            if !((y[i] - y_pred[i]).abs() <= tol
                && (yd[i] - yd_pred[i]).abs() <= 2.0 * a * dt * s
                && yd[i].abs() <= v * s
                && ydd[i].abs() <= a * s)
            {
                return Err(codes::REJECT_JUMP);
            }
        }
        Ok((y, yd, ydd))
    }

    /// Whether a sample's ẏ and ÿ are inside the task limits (what remains of a jump is then a
    /// discontinuity with the commanded task).
    fn within_task_limits(&self, task: &TaskState) -> bool {
        let s = 1.0 + 1e-9;
        (0..5).all(|i| {
            task.1[i].abs() <= self.p.task_v_max[i] * s
                && task.2[i].abs() <= self.p.task_a_max[i] * s
        })
    }

    /// A malformed setpoint (not finite, within the gimbal margin) while it is not tracked.
    fn malformed(&self, sp: &TaskSetpoint) -> Option<u32> {
        match self.check_track(&Self::task_of(sp)) {
            Err(code @ (codes::REJECT_NON_FINITE | codes::REJECT_GIMBAL_LOCK)) => Some(code),
            _ => None,
        }
    }

    pub(crate) fn on_track(&mut self, sp: &TaskSetpoint) -> u32 {
        if matches!(self.mode, TaskMode::Stopping { .. }) && !self.at_rest_task() {
            // A stop in progress finishes before the stream may take over again; malformed
            // setpoints are still counted.
            let c = self.run_mode();
            return match self.malformed(sp) {
                Some(code) if c != codes::BRAKE_BEYOND_LIMITS => {
                    self.reject(code);
                    code
                }
                _ => c,
            };
        }
        if self.p.on_jump == JumpPolicy::Blend
            && self.blending
            && matches!(self.mode, TaskMode::Target)
        {
            // An approach to a jumped setpoint runs: finish it first (a retarget would brake).
            if let Some(code) = self.malformed(sp) {
                self.reject(code);
            }
            let c = self.run_mode();
            return if c == codes::OK || c == codes::SLOWED {
                codes::BLENDING
            } else {
                c
            };
        }
        if !matches!(self.mode, TaskMode::Tracking) {
            // A stream (re)starts here: the clock re-synchronises to this setpoint.
            self.ring.clear();
        }
        self.ring.push(sp);
        // The newest sample decides: an end flag ends the stream once played; a later sample
        // of the same stream cancels it.
        self.end_seq = if sp.is_end_of_stream() {
            sp.sequence
        } else {
            0
        };
        self.track_cycle()
    }

    /// One tracking cycle: the stream at this cycle's sample (`clock.rs`), checked and tracked,
    /// approached partially, or refused.
    pub(crate) fn track_cycle(&mut self) -> u32 {
        let Some((task, clock)) = self.aligned() else {
            // No sample at all (cannot happen while tracking): the commanded task continued.
            let (y, yd) = self.predicted();
            return match self.attempt((y, yd, self.ydd), true, true) {
                Ok(()) => codes::OK,
                Err(code) => self.refuse_and_stop(code),
            };
        };
        let start = !matches!(self.mode, TaskMode::Tracking);
        match self.check_track(&task) {
            Err(codes::REJECT_JUMP) if self.p.on_jump == JumpPolicy::Blend => self.blend(task.0),
            // A stream that does not start where the task is (an old client's stream after a
            // daemon restart, a client that skipped the approach): refused by name. A sample
            // beyond the task's velocity or acceleration limits stays a jump (10).
            Err(codes::REJECT_JUMP) if start && self.within_task_limits(&task) => {
                self.refuse_and_stop(codes::REJECT_STREAM_START)
            }
            Err(code) => self.refuse_and_stop(code),
            Ok(task) => {
                let mut r = self.attempt(task, true, true);
                let mut code = codes::OK;
                if matches!(r, Err(codes::REJECT_UNSAFE | stop::NOT_SAFE)) {
                    // The sample is not consistent with the last command within the joint
                    // limits (stream jitter, a step inside the jump tolerance, a corner the
                    // joints cannot take): approach it partially this sample.
                    let (y_pred, yd_pred) = self.predicted();
                    for alpha in TRACK_APPROACH {
                        let t = (
                            y_pred + (task.0 - y_pred) * alpha,
                            yd_pred + (task.1 - yd_pred) * alpha,
                            task.2,
                        );
                        r = self.attempt(t, true, true);
                        if r.is_ok() {
                            self.events.track_partial += 1;
                            code = codes::TRACK_PARTIAL;
                            break;
                        }
                    }
                }
                match r {
                    Ok(()) => {
                        self.mode = TaskMode::Tracking;
                        self.blending = false;
                        self.clock = clock;
                        self.pending_target = None;
                        self.played = clock.tau.floor().max(0.0) as u64;
                        if self.end_seq != 0 && clock.tau >= self.end_seq as f64 {
                            // The client's last sample is played: hold there (at rest) or
                            // brake along the motion (still moving). Never extrapolated.
                            self.end_seq = 0;
                            self.mode = if self.at_rest_task() {
                                TaskMode::Holding
                            } else {
                                TaskMode::Stopping {
                                    then_stop_nullspace: false,
                                }
                            };
                        }
                        code
                    }
                    Err(codes::REJECT_WORKSPACE) => {
                        let c = if self.reachable_any_phi_z(&task.0) {
                            codes::REJECT_WORKSPACE_PHI_Z
                        } else {
                            codes::REJECT_WORKSPACE
                        };
                        self.refuse_and_stop(c)
                    }
                    Err(stop::NOT_SAFE) => self.refuse_and_stop(codes::REJECT_UNSAFE),
                    Err(code) => self.refuse_and_stop(code),
                }
            }
        }
    }

    /// `on_jump = "blend"`: approach the jumped setpoint's pose as a target (see
    /// [`JumpPolicy::Blend`]).
    pub(crate) fn blend(&mut self, goal: Vector5<f64>) -> u32 {
        if self.checked_goal != Some(goal) {
            if let Err(code) = self.check_goal(&goal) {
                return self.refuse_and_stop(code);
            }
            self.checked_goal = Some(goal);
            self.reset_approach_retries();
        }
        self.events.jumps_blended += 1;
        self.blending = true;
        let c = self.on_target(goal);
        if c == codes::OK || c == codes::SLOWED || c == codes::STOPPING {
            codes::BLENDING
        } else {
            c
        }
    }
}
