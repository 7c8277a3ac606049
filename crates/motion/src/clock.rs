//! The stream clock: a tracked stream is sampled on the daemon's own sample clock; setpoints
//! that arrive early, late or two in one period are re-timed to the cycle's sample. May not
//! run the controller.

use super::*;

impl MotionController {
    /// The task of the last command advanced by one sample with constant acceleration.
    pub(crate) fn predicted(&self) -> (Vector5<f64>, Vector5<f64>) {
        let dt = self.p.controller.dt_s;
        (
            self.y + self.yd * dt + self.ydd * (0.5 * dt * dt),
            self.yd + self.ydd * dt,
        )
    }

    /// The setpoint re-timed to this cycle's stream sample, and that sample's sequence (see
    /// "Stream clock" in the module docs). Outside tracking, or beyond [`MAX_ALIGN_SAMPLES`],
    /// the setpoint itself (the clock starts or re-synchronises there).
    pub(crate) fn aligned(&self, sp: &TaskSetpoint) -> (TaskSetpoint, u64) {
        if !matches!(self.mode, TaskMode::Tracking) {
            return (*sp, sp.sequence);
        }
        let tau = self.track_seq.wrapping_add(1);
        let d = (tau as i64).wrapping_sub(sp.sequence as i64);
        if d == 0 || !(-MAX_ALIGN_SAMPLES..=MAX_ALIGN_SAMPLES).contains(&d) {
            return (*sp, sp.sequence);
        }
        // Where the setpoint as sent continues the commanded task anyway (in practice: the
        // stream at rest), the offset costs nothing to drop: re-synchronise there.
        let (y_pred, yd_pred) = self.predicted();
        let continues = (0..5).all(|i| {
            (sp.y[i] - y_pred[i]).abs() <= RESYNC_TOL
                && (sp.yd[i] - yd_pred[i]).abs() <= RESYNC_TOL
                && (sp.ydd[i] - self.ydd[i]).abs() <= RESYNC_TOL
        });
        if continues {
            return (*sp, sp.sequence);
        }
        let t = d as f64 * self.p.controller.dt_s;
        let mut a = *sp;
        for i in 0..5 {
            a.y[i] = sp.y[i] + sp.yd[i] * t + 0.5 * sp.ydd[i] * t * t;
            a.yd[i] = sp.yd[i] + sp.ydd[i] * t;
        }
        (a, tau)
    }
}
