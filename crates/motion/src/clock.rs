//! The stream clock: a tracked stream is sampled on the daemon's own sample clock; setpoints
//! that arrive early, late or several in one period are re-timed to the cycle's sample, and a
//! lag (after skipped periods, or a client that fell behind) is worked off by a bounded time
//! warp. May not run the controller.
//!
//! # Clock and warp
//! While tracking, the clock holds τ, the stream sample (in samples, fractional) this cycle
//! commands, and ρ, the stream samples per cycle. Each cycle τ advances by ρ. A setpoint with
//! sequence n is re-timed to τ by constant-acceleration extrapolation over d = τ − n samples:
//! y = y_n + ẏ_n·t + ½ÿ_n·t², ẏ_s = ẏ_n + ÿ_n·t (t = d·dt), and the commanded rates are those
//! of the warped time: ẏ = ρ·ẏ_s, ÿ = ρ²·ÿ_n + ẏ_s·ρ̇. ρ steers the offset d to zero: its target
//! is 1 − [`WARP_GAIN`]·d within [[`RATE_MIN`], [`RATE_MAX`]], it changes by at most
//! [`RATE_STEP`] per cycle (so ρ̇ adds at most |ẏ_s|·RATE_STEP/dt to the task acceleration) and
//! never makes |ẏ| exceed v_max. So after skipped periods (d < 0) the commands catch up at up
//! to 25 % above the stream's speed, a client that fell behind (d > 0) is waited for at down to
//! half its speed, and jitter of a sample or two is absorbed without the task stepping by two
//! samples or back. Where the setpoint as sent continues the commanded task (the stream at
//! rest), the offset is dropped at once (τ = n, ρ = 1). Beyond [`MAX_ALIGN_SAMPLES`] the clock
//! re-synchronises to the setpoint and the jump checks decide.

use super::*;

/// Largest |stream sample − cycle sample| (samples) absorbed by re-timing a tracked setpoint.
/// (The stale timeout, 50 ms by default, ends a stream that is silent longer than that; a
/// client that keeps sending but falls behind is waited for by the warp.)
pub const MAX_ALIGN_SAMPLES: f64 = 100.0;
/// A stream offset is dropped where the setpoint as sent continues the commanded task within
/// this (m, rad; per s, per s² for the rates): at rest, for example.
const RESYNC_TOL: f64 = 1e-12;
/// Slowest stream clock rate (stream samples per cycle) while waiting for a late client.
///
/// The warp is built but **off** (both bounds 1): with a fractional offset every sample is
/// extrapolated, and a rest sample extrapolated back over a fraction of a sample to a command
/// still decelerating leaves the command off the stream at each segment end (status 33, then
/// 10) — `tests/it/track.rs::the_milling_path_with_jittered_delivery_is_tracked` fails with
/// bounds 0.5 / 1.25. Until the clock re-times from the stream's last two samples (not one),
/// an offset persists until the stream's next rest, as before.
pub const RATE_MIN: f64 = 1.0;
/// Fastest stream clock rate while catching up after skipped periods (see [`RATE_MIN`]).
pub const RATE_MAX: f64 = 1.0;
/// Largest change of the rate per cycle.
pub const RATE_STEP: f64 = 0.005;
/// Rate target per sample of offset: ρ* = 1 − WARP_GAIN·d.
pub const WARP_GAIN: f64 = 0.05;

/// The stream clock's state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct StreamClock {
    /// Stream sample of the last tracked command, samples.
    pub tau: f64,
    /// Stream samples per cycle.
    pub rate: f64,
}

impl StreamClock {
    pub(crate) const START: Self = Self {
        tau: 0.0,
        rate: 1.0,
    };
}

impl MotionController {
    /// The task of the last command advanced by one sample with constant acceleration.
    pub(crate) fn predicted(&self) -> (Vector5<f64>, Vector5<f64>) {
        let dt = self.p.controller.dt_s;
        (
            self.y + self.yd * dt + self.ydd * (0.5 * dt * dt),
            self.yd + self.ydd * dt,
        )
    }

    /// The setpoint re-timed to this cycle's stream sample, and the clock after this cycle (see
    /// the module docs). Outside tracking, or beyond [`MAX_ALIGN_SAMPLES`], the setpoint itself
    /// (the clock starts or re-synchronises there).
    pub(crate) fn aligned(&self, sp: &TaskSetpoint) -> (TaskSetpoint, StreamClock) {
        let seq = sp.sequence as f64;
        let resync = StreamClock {
            tau: seq,
            rate: 1.0,
        };
        if !matches!(self.mode, TaskMode::Tracking) {
            return (*sp, resync);
        }
        let c = self.clock;
        let d_now = c.tau + c.rate - seq;
        if !(-MAX_ALIGN_SAMPLES..=MAX_ALIGN_SAMPLES).contains(&d_now) {
            return (*sp, resync);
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
            return (*sp, resync);
        }
        let dt = self.p.controller.dt_s;
        let target = (1.0 - WARP_GAIN * d_now).clamp(RATE_MIN, RATE_MAX);
        let mut rate = c.rate + (target - c.rate).clamp(-RATE_STEP, RATE_STEP);
        if rate > 1.0 {
            // Catching up never exceeds the task velocity limits.
            let t = (c.tau + rate - seq) * dt;
            for i in 0..5 {
                let v = (sp.yd[i] + sp.ydd[i] * t).abs();
                if v != 0.0 {
                    rate = rate.min((self.p.task_v_max[i] / v).max(1.0));
                }
            }
        }
        let d = c.tau + rate - seq;
        if d == 0.0 && rate == 1.0 && c.rate == 1.0 {
            return (*sp, resync);
        }
        let t = d * dt;
        let rate_dot = (rate - c.rate) / dt;
        let mut a = *sp;
        for i in 0..5 {
            let yd_s = sp.yd[i] + sp.ydd[i] * t;
            a.y[i] = sp.y[i] + sp.yd[i] * t + 0.5 * sp.ydd[i] * t * t;
            a.yd[i] = rate * yd_s;
            a.ydd[i] = rate * rate * sp.ydd[i] + yd_s * rate_dot;
        }
        (
            a,
            StreamClock {
                tau: c.tau + rate,
                rate,
            },
        )
    }
}
