//! `target` mode: goal checks (workspace over φz) and the jerk-limited rest-to-rest approach
//! generated on the loop thread, run at a feed (generator time per real time) that drops where
//! the joints near their velocity limits and recovers where they are free again; a gate refusal
//! stops the approach and restarts it at a lower feed.

use super::*;

/// The feed of an approach is lowered where the joints exceed this fraction of a velocity limit.
const FEED_VELOCITY_FRACTION: f64 = 0.7;
/// ... and returns to 1 where they are below this fraction.
const FEED_RECOVER_FRACTION: f64 = 0.6;
/// Share of `task_a_max` the feed's rate of change may add to the task acceleration.
const FEED_ACCEL_SHARE: f64 = 0.5;
/// Fastest change of the feed, 1/s.
const FEED_RATE_MAX: f64 = 20.0;

impl<K: PointingModel<N>, const N: usize> PointingMotion<K, N> {
    /// Whether some φz puts every joint inside its position limits at task pose `y`
    /// (`PointingModel::reachable_any_phi_z`: the current φz first, bounded work).
    pub(crate) fn reachable_any_phi_z(&self, y: &Vector5<f64>) -> bool {
        self.model
            .reachable_any_phi_z(y, self.ctrl.phi_z_rad(), &self.out.q)
    }

    pub(crate) fn start_target(&mut self, goal: Vector5<f64>) {
        if let Ok(g) = OnlineSCurve::new(self.y, &self.gen_params) {
            self.gen = g;
            if self.gen.set_target(goal).is_ok() {
                self.mode = TaskMode::Target;
                self.target_goal = Some(goal);
                self.feed = self.target_scale;
            }
        }
    }

    /// A new goal, or a goal reached: the next approach starts at the configured feed with the
    /// nullspace motion on.
    pub(crate) fn reset_approach_retries(&mut self) {
        self.target_scale = 1.0;
        self.target_ns_paused = false;
        self.target_gentlest = false;
    }

    /// The feed of this cycle (`vf`: the last command's largest |q̇|/q̇_max): lowered in
    /// proportion where the joints come within
    /// [`FEED_VELOCITY_FRACTION`] of a velocity limit, back towards 1 where they are below
    /// [`FEED_RECOVER_FRACTION`]; its change per second is bounded so that the extra task
    /// acceleration ẏ_gen·ḟ stays within [`FEED_ACCEL_SHARE`] of `task_a_max` on every axis.
    fn next_feed(&self, vf: f64) -> f64 {
        let goal = if vf > FEED_VELOCITY_FRACTION {
            self.feed * FEED_VELOCITY_FRACTION / vf
        } else if vf < FEED_RECOVER_FRACTION {
            1.0
        } else {
            self.feed
        }
        .clamp(MIN_TARGET_SCALE, 1.0);
        let v = self.gen.state().1;
        let mut rate_max = FEED_RATE_MAX;
        for i in 0..5 {
            if v[i] != 0.0 {
                rate_max = rate_max.min(FEED_ACCEL_SHARE * self.p.task_a_max[i] / v[i].abs());
            }
        }
        let step = rate_max * self.p.controller.dt_s;
        self.feed + (goal - self.feed).clamp(-step, step)
    }

    /// One cycle of a running approach: the generator advances by feed·dt; the task is
    /// y = g(τ), ẏ = g'(τ)·f, ÿ = g''(τ)·f² + g'(τ)·ḟ.
    pub(crate) fn target_cycle(&mut self) -> u32 {
        let dt = self.p.controller.dt_s;
        let saved = self.gen.clone();
        let vf = self.velocity_fraction();
        let feed = self.next_feed(vf);
        let g = self.gen.step(feed * dt);
        let feed_dot = (feed - self.feed) / dt;
        let task = (g.0, g.1 * feed, g.2 * (feed * feed) + g.1 * feed_dot);
        if feed <= 2.0 * MIN_TARGET_SCALE && vf > FEED_VELOCITY_FRACTION {
            // The approach crawls although the feed is down: the nullspace motion takes the
            // joints' velocity budget (e.g. a passive joint near its representation
            // singularity). The approach has priority: φz is braked until it arrives.
            self.target_ns_paused = true;
        }
        match self.attempt(task, !self.target_ns_paused, true) {
            Ok(()) => {
                self.feed = feed;
                if self.gen.target().is_none() && self.at_rest_task() {
                    // Arrived: hold there.
                    self.mode = TaskMode::Holding;
                    self.reset_approach_retries();
                } else if feed <= MIN_TARGET_SCALE
                    && self.target_scale > MIN_TARGET_SCALE
                    && self.velocity_fraction() > TARGET_VELOCITY_FRACTION
                {
                    // The joints at their velocity limits even at the slowest feed: stop while
                    // there is room and retry slower, before the gate has to refuse.
                    self.target_scale = MIN_TARGET_SCALE;
                    self.events.slowed_retries += 1;
                    self.pending_target = self.target_goal;
                    self.mode = TaskMode::Stopping {
                        then_stop_nullspace: false,
                    };
                    return codes::SLOWED;
                }
                if feed < 1.0 - 1e-9 {
                    codes::SLOWED
                } else {
                    codes::OK
                }
            }
            Err(code) => {
                self.gen = saved;
                let goal = self.target_goal.unwrap_or(self.y);
                // The goal passed the any-φz check: a limit hit on the way is one at the
                // current φz.
                let code = match code {
                    codes::REJECT_WORKSPACE => codes::REJECT_WORKSPACE_PHI_Z,
                    stop::NOT_SAFE => codes::REJECT_UNSAFE,
                    c => c,
                };
                if code == codes::REJECT_UNSAFE && !self.target_gentlest {
                    // The joints cannot follow: stop, restart slower (the feed recovers from
                    // there); from the slowest feed, restart with the nullspace motion braked
                    // too — the gentlest approach there is. Only its refusal refuses the goal.
                    if self.target_scale <= MIN_TARGET_SCALE {
                        self.target_ns_paused = true;
                        self.target_gentlest = true;
                    }
                    self.target_scale = (0.5 * self.feed).max(MIN_TARGET_SCALE);
                    self.events.slowed_retries += 1;
                    self.pending_target = Some(goal);
                } else {
                    self.refused_goal = Some((goal, code));
                    self.pending_target = None;
                }
                self.refuse_and_stop(code)
            }
        }
    }

    /// Goal checks of a target (cold: at most once per new goal).
    pub(crate) fn check_goal(&self, goal: &Vector5<f64>) -> Result<(), u32> {
        if !goal.iter().all(|v| v.is_finite()) {
            return Err(codes::REJECT_NON_FINITE);
        }
        if goal[4].abs() > core::f64::consts::FRAC_PI_2 - self.p.gimbal_margin_rad {
            return Err(codes::REJECT_GIMBAL_LOCK);
        }
        if !self.reachable_any_phi_z(goal) {
            return Err(codes::REJECT_WORKSPACE);
        }
        Ok(())
    }

    pub(crate) fn on_target(&mut self, goal: Vector5<f64>) -> u32 {
        if let Some((g, code)) = self.refused_goal {
            if g == goal {
                // Still refused: keep doing what we do, report why.
                let c = self.run_mode();
                return if c == codes::BRAKE_BEYOND_LIMITS {
                    c
                } else {
                    code
                };
            }
        }
        if self.checked_goal != Some(goal) {
            if let Err(code) = self.check_goal(&goal) {
                self.reject(code);
                if goal.iter().all(|v| !v.is_nan()) {
                    self.refused_goal = Some((goal, code));
                }
                let c = self.run_mode();
                return if c == codes::BRAKE_BEYOND_LIMITS {
                    c
                } else {
                    code
                };
            }
            self.checked_goal = Some(goal);
            self.reset_approach_retries();
        }
        match self.mode {
            TaskMode::Target if self.target_goal == Some(goal) => {}
            TaskMode::Target => {
                // Retarget while moving: the generator brakes, then goes.
                if self.gen.set_target(goal).is_ok() {
                    self.target_goal = Some(goal);
                }
            }
            // Arrived (the approach ended there): the goal is reached, hold it.
            TaskMode::Holding if self.y == goal && self.at_rest_task() => {
                self.reset_approach_retries();
            }
            _ if self.at_rest_task() => self.start_target(goal),
            TaskMode::Stopping { .. } => self.pending_target = Some(goal),
            _ => {
                self.pending_target = Some(goal);
                self.mode = TaskMode::Stopping {
                    then_stop_nullspace: false,
                };
            }
        }
        self.run_mode()
    }
}
