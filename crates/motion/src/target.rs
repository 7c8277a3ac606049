//! `target` mode: goal checks (workspace over φz) and the jerk-limited rest-to-rest approach
//! generated on the loop thread, with slowed retries.

use super::*;

impl MotionController {
    /// Whether some φz puts every joint inside its position limits at task pose `y`.
    pub(crate) fn reachable_any_phi_z(&self, y: &Vector5<f64>) -> bool {
        let lim = &self.model.limits;
        let passive_free =
            lim.universal_q_max_rad.is_infinite() && lim.spherical_q_max_rad.is_infinite();
        let ok = |phi_z: f64| {
            let x = Vector6::new(y[0], y[1], y[2], y[3], y[4], phi_z);
            let l = self.model.leg_lengths_m(&x);
            if !l
                .iter()
                .all(|v| *v >= lim.stroke_min_m && *v <= lim.stroke_max_m)
            {
                return false;
            }
            passive_free
                || self
                    .model
                    .ik(&x)
                    .map(|pose| self.q_inside(&pose.q))
                    .unwrap_or(false)
        };
        if ok(self.ctrl.phi_z_rad()) {
            return true;
        }
        let step = std::f64::consts::TAU / PHI_Z_SAMPLES as f64;
        (0..PHI_Z_SAMPLES).any(|k| ok(-std::f64::consts::PI + k as f64 * step))
    }

    pub(crate) fn start_target(&mut self, goal: Vector5<f64>) {
        let v = *self.gen_params.limits().v_max() * self.target_scale;
        let params = SCurveParams::new(
            v,
            (self.p.task_v_max.component_div(&self.p.task_a_max)).max(),
            self.p.task_t_jerk_s,
            self.p.controller.dt_s,
        )
        .unwrap_or(self.gen_params);
        if let Ok(g) = OnlineSCurve::new(self.y, &params) {
            self.gen = g;
            if self.gen.set_target(goal).is_ok() {
                self.mode = TaskMode::Target;
                self.target_goal = Some(goal);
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

    pub(crate) fn on_target(&mut self, sp: &TaskSetpoint) -> u32 {
        let goal = Vector5::from_column_slice(&sp.y);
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
            self.target_scale = 1.0;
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
                self.target_scale = 1.0;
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
