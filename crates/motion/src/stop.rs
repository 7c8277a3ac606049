//! Controlled stops: the stop cycle and the refusal that starts one.

use super::*;

impl MotionController {
    /// Last fallback: repeat the last pose at rest.
    pub(crate) fn freeze(&mut self) -> u32 {
        self.out.qd = Vector36::zeros();
        self.out.qdd = Vector36::zeros();
        self.out.xd = Vector6::zeros();
        self.out.xdd = Vector6::zeros();
        let x = self.out.x;
        (self.y, self.yd, self.ydd) = (y_of(&x), Vector5::zeros(), Vector5::zeros());
        self.ctrl.reset(x[5], 0.0);
        self.mode = TaskMode::Stopped;
        self.events.frozen += 1;
        codes::FROZEN
    }

    /// One cycle of a controlled stop (see the module docs). Returns the cycle's code.
    pub(crate) fn stop_cycle(&mut self, stop_nullspace: bool) -> u32 {
        let dt = self.p.controller.dt_s;
        let (y0, mut v0) = self.predicted();
        for v in v0.iter_mut() {
            if v.abs() < 1e-12 {
                *v = 0.0;
            }
        }
        // Pass 1: strict gate, every factor, nullspace motion as the mode wants, then braked.
        // Pass 2: continuity relaxed to the gross-jump bound (a velocity step beats freezing).
        let mut done = None;
        'search: for strict in [true, false] {
            for (k, s) in STOP_FACTORS.iter().enumerate() {
                let ydd = Vector5::from_fn(|i, _| {
                    let a = s * self.p.task_a_max[i];
                    (-v0[i] / dt).clamp(-a, a)
                });
                for ns in [!stop_nullspace, false] {
                    if self.attempt((y0, v0, ydd), ns, false, strict).is_ok() {
                        done = Some(k + if strict { 0 } else { STOP_FACTORS.len() });
                        break 'search;
                    }
                    if stop_nullspace || !strict {
                        break;
                    }
                }
            }
        }
        match done {
            None => self.freeze(),
            Some(k) => {
                if k > 0 {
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
        }
    }

    /// Begin a stop after a refusal in this cycle and run its first cycle now. Near a position
    /// limit (the refusal is about one) the nullspace motion is braked too: it could otherwise
    /// carry a joint into the limit while the task stops.
    pub(crate) fn refuse_and_stop(&mut self, code: u32) -> u32 {
        self.reject(code);
        let ns = matches!(
            code,
            codes::REJECT_WORKSPACE | codes::REJECT_WORKSPACE_PHI_Z | codes::REJECT_STOPPING_POINT
        );
        self.mode = TaskMode::Stopping {
            then_stop_nullspace: ns,
        };
        let c = self.stop_cycle(ns);
        if c == codes::FROZEN {
            c
        } else {
            code
        }
    }
}
