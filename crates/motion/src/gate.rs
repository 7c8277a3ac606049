//! The output gate: the one place that decides whether a controller output may be published
//! (finite, inside the q, q̇, q̈ limits, on the constraint manifold, consistent with the previous
//! command), and the stopping-point check of a moving task. May not change any state.

use super::*;

impl MotionController {
    pub(crate) fn q_inside(&self, q: &Vector36) -> bool {
        let l = &self.limits;
        (0..NQ).all(|i| q[i] >= l.q_min[i] && q[i] <= l.q_max[i])
    }

    /// Safety gate: finite, inside every limit (with [`LIMIT_SLACK`]), on the manifold; the
    /// state it leads to one sample later (q + q̇dt + ½q̈dt², q̇ + q̈dt) inside the position
    /// limits and [`NEXT_VELOCITY_MARGIN`] of the velocity limits (so that the next cycle can
    /// still produce a command inside them); and, after the first command, continuous with the
    /// previous command: no joint more than [`STEP_TOL_REVOLUTE`] / [`STEP_TOL_PRISMATIC`]
    /// away from where the previous command's motion (trapezoidal in q̇) puts it — an IK branch
    /// flip of a passive joint, a gross jump. `strict` (every attempt except the second pass of
    /// a stop) also requires that no joint moves more than q̇_max·dt + ½q̈_max·dt² in the sample
    /// (`STEP_SLACK`; session 1 allowed 2× here for a late stream sample's step back, which the
    /// stream clock removed) and the velocity step ≤
    /// [`VELOCITY_STEP_FACTOR`]·q̈_max·dt (e.g. the Euler rates of a spherical joint flipping
    /// sign near its own singularity), and uses [`NEXT_VELOCITY_MARGIN`] for q̇ + q̈·dt (the
    /// relaxed pass: the limit itself).
    pub(crate) fn safe(&self, c: &CtrlCommand, strict: bool) -> bool {
        let l = &self.limits;
        let dt = self.p.controller.dt_s;
        let prev = self.have_out.then_some(&self.out);
        let next_margin = if strict {
            NEXT_VELOCITY_MARGIN
        } else {
            1.0 + LIMIT_SLACK
        };
        for i in 0..NQ {
            let q_next = c.q[i] + c.qd[i] * dt + 0.5 * c.qdd[i] * dt * dt;
            let qd_next = c.qd[i] + c.qdd[i] * dt;
            let ok = c.q[i].is_finite()
                && c.qd[i].is_finite()
                && c.qdd[i].is_finite()
                && c.q[i] >= l.q_min[i]
                && c.q[i] <= l.q_max[i]
                && c.qd[i].abs() <= l.qd_max[i] * (1.0 + LIMIT_SLACK)
                && c.qdd[i].abs() <= l.qdd_max[i] * (1.0 + LIMIT_SLACK)
                && q_next >= l.q_min[i]
                && q_next <= l.q_max[i]
                && qd_next.abs() <= l.qd_max[i] * next_margin;
            if !ok {
                return false;
            }
            if let Some(p) = prev {
                // At a passive joint's own representation singularity (the universal joint's
                // q2, the spherical joint's q5 at 0 or π) the outer angles (q1; q4 and q6) are
                // defined only up to π and their rates are ill-conditioned: the IK's branch
                // (q2, q5 ∈ (0, π)) can flip them by π with the same physical joint rotation.
                // There they are compared modulo π and without the velocity-step bound.
                let leg = 6 * (i / 6);
                let middle = match i % 6 {
                    0 => Some(leg + 1),
                    3 | 5 => Some(leg + 4),
                    _ => None,
                };
                let degenerate = middle.is_some_and(|m| {
                    c.q[m].sin().abs() < PASSIVE_SINGULAR_SIN
                        && p.q[m].sin().abs() < PASSIVE_SINGULAR_SIN
                });
                let (tol, d) = if i % 6 == 2 {
                    (STEP_TOL_PRISMATIC, c.q[i] - p.q[i])
                } else if degenerate {
                    let a = c.q[i] - p.q[i];
                    let pi = std::f64::consts::PI;
                    (STEP_TOL_REVOLUTE, a - pi * (a / pi).round())
                } else {
                    (STEP_TOL_REVOLUTE, wrap_pi(c.q[i] - p.q[i]))
                };
                let off = (d - 0.5 * (c.qd[i] + p.qd[i]) * dt).abs();
                // Strict: no joint moves farther in one sample than its velocity limit allows
                // (the stream clock removed the step back of a late sample that once needed 2×).
                let step_max = (l.qd_max[i] * dt + 0.5 * l.qdd_max[i] * dt * dt) * STEP_SLACK;
                if !degenerate
                    && (off > tol
                        || strict
                            && (d.abs() > step_max
                                || (c.qd[i] - p.qd[i]).abs()
                                    > VELOCITY_STEP_FACTOR * l.qdd_max[i] * dt))
                {
                    return false;
                }
            }
        }
        if !(c.x.iter().chain(c.xd.iter()).chain(c.xdd.iter())).all(|v| v.is_finite()) {
            return false;
        }
        let res = self.model.phi(&c.q, &c.x).amax();
        res <= MANIFOLD_TOL
    }

    /// Whether the stopping point of a task moving at ẏ from y (each axis braking at
    /// [`STOPPING_POINT_DECEL`]·`task_a_max`) is inside the joint position limits, on the same IK
    /// branch, at the current φz.
    pub(crate) fn stopping_point_inside(&self, y: &Vector5<f64>, yd: &Vector5<f64>) -> bool {
        if yd.iter().all(|v| *v == 0.0) {
            return true;
        }
        let a = &self.p.task_a_max;
        let yb = Vector5::from_fn(|i, _| {
            y[i] + yd[i] * yd[i].abs() / (2.0 * STOPPING_POINT_DECEL * a[i])
        });
        let x = Vector6::new(yb[0], yb[1], yb[2], yb[3], yb[4], self.ctrl.phi_z_rad());
        match self.model.ik(&x) {
            // Inside the limits, and on the same IK branch (no passive joint flips by ~π on
            // the way: the spherical joints' own singularity).
            Ok(pose) => {
                let deg = |m: usize| {
                    pose.q[m].sin().abs() < PASSIVE_SINGULAR_SIN
                        || self.out.q[m].sin().abs() < PASSIVE_SINGULAR_SIN
                };
                self.q_inside(&pose.q)
                    && (0..NQ).all(|i| {
                        let leg = 6 * (i / 6);
                        match i % 6 {
                            2 => true,
                            0 if deg(leg + 1) => true,
                            3 | 5 if deg(leg + 4) => true,
                            _ => wrap_pi(pose.q[i] - self.out.q[i]).abs() < 1.0,
                        }
                    })
            }
            Err(_) => false,
        }
    }
}
