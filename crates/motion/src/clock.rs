//! The stream clock: a tracked stream is sampled on the daemon's own sample clock from a ring of
//! the stream's samples; setpoints that arrive early, late or several in one period are played
//! at the cycle's sample, and a lag (after skipped periods) is worked off by a bounded time warp.
//! May not run the controller.
//!
//! # Ring
//! Every valid `track` setpoint of the live stream — the one the loop hands to `step` and every
//! one it superseded in the same period ([`motiongen_daemon::CycleController::superseded`]) — is
//! kept in a ring of [`RING_SAMPLES`] entries indexed by `sequence` (preallocated; a lower
//! sequence than the newest starts it afresh). So nothing a client sent is lost when several
//! setpoints arrive in one period, and samples that arrived ahead of the command are played as
//! sent, not extrapolated: a lagging command reaches the end of a path exactly, and keeps
//! playing the ring after the client fell silent until the ring is played out (or the stale
//! timeout ends the stream).
//!
//! # Clock and warp
//! While tracking, the clock holds τ, the stream sample (fractional) the last command played,
//! and ρ, stream samples per cycle. Each cycle τ advances by ρ and the stream is read at τ:
//! between two ring samples by quintic Hermite interpolation on their (y, ẏ, ÿ) (exact for the
//! piecewise-cubic jerk-limited paths a client streams), past the newest sample by
//! constant-acceleration extrapolation from it (a client that is late). The commanded rates are
//! those of the warped time: ẏ = ρ·ẏ_s, ÿ = ρ²·ÿ_s + ρ̇·ẏ_s.
//!
//! ρ is 1 unless the command lags the newest sample by more than [`WARP_DEADBAND_SAMPLES`]
//! (skipped periods: the client went on, the daemon did not): then ρ rises by at most
//! [`RATE_STEP`] per cycle towards 1 + min([`RATE_MAX`] − 1, [`RATE_STEP`]·lag), so the excess
//! can always be ramped down again within the samples already in the ring. A speed-up is taken
//! only if, along that ramp-down over the ring's samples ahead, the warped task stays within
//! [`WARP_LIMIT_SHARE`] of `task_v_max` / `task_a_max` (the ramp's ρ̇·ẏ_s included) and the last
//! command's joints are below [`WARP_JOINT_VELOCITY_FRACTION`] of their velocity limits;
//! otherwise ρ holds, or ramps down. The gate judges the warped command like any other. The lag
//! decays with time constant 1/[`RATE_STEP`] cycles (0.5 s at 1 kHz) at up to 5 % extra speed. ρ
//! never drops below 1: a client that is late is extrapolated, not waited for (slowing down and
//! ramping back up would add ρ̇·ẏ_s on top of a stream that may already use `task_a_max`).
//!
//! Where the newest setpoint as sent continues the commanded task (in practice: the stream at
//! rest, reached), the offset is dropped at once (τ = n, ρ = 1). Beyond [`MAX_ALIGN_SAMPLES`] the
//! clock re-synchronises to the newest setpoint and the jump checks decide.

use super::*;

/// Stream samples kept (the ring; a power of two).
pub const RING_SAMPLES: usize = 256;
/// Largest |stream sample − newest setpoint| (samples) the clock plays through; beyond it the
/// clock re-synchronises to the newest setpoint.
pub const MAX_ALIGN_SAMPLES: f64 = 200.0;
/// A stream offset is dropped where the setpoint as sent continues the commanded task within
/// this (m, rad; per s, per s² for the rates): at rest, for example.
const RESYNC_TOL: f64 = 1e-12;
/// Lag (samples behind the newest setpoint) the clock accepts without warping: client jitter of
/// a sample or two.
pub const WARP_DEADBAND_SAMPLES: f64 = 3.0;
/// Fastest stream clock rate (stream samples per cycle) while catching up.
pub const RATE_MAX: f64 = 1.05;
/// Largest change of the rate per cycle.
pub const RATE_STEP: f64 = 0.002;
/// Share of the task velocity / acceleration limits a warped command may use.
pub const WARP_LIMIT_SHARE: f64 = 0.98;
/// The warp does not speed up while a joint is above this fraction of its velocity limit.
pub const WARP_JOINT_VELOCITY_FRACTION: f64 = 0.85;
/// ... or above this fraction of its acceleration limit.
pub const WARP_JOINT_ACCEL_FRACTION: f64 = 0.8;

/// The stream clock's state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct StreamClock {
    /// Stream sample of the last tracked command, samples.
    pub tau: f64,
    /// Stream samples per cycle.
    pub rate: f64,
    /// The warp under way, if any.
    pub plan: Option<WarpPlan>,
}

impl StreamClock {
    pub(crate) const START: Self = Self {
        tau: 0.0,
        rate: 1.0,
        plan: None,
    };
}

/// A planned warp: the rate excess ρ − 1 rises by δ per cycle for m cycles, holds m·δ for p
/// cycles and falls by δ per cycle to 0, adding exactly δ·m·(m + p) samples to τ — the lag it
/// was planned for, so the clock lands on a whole sample of the stream again.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct WarpPlan {
    /// Cycles of the plan done.
    k: u32,
    m: u32,
    p: u32,
    delta: f64,
}

impl WarpPlan {
    /// The plan that absorbs `extra` samples (> 0) with an excess ≤ [`RATE_MAX`] − 1 that
    /// changes by ≤ [`RATE_STEP`] per cycle.
    fn new(extra: f64) -> Self {
        let peak = (RATE_MAX - 1.0).min((extra * RATE_STEP).sqrt());
        let m = (peak / RATE_STEP).ceil().max(1.0);
        let p = (extra / peak - m).ceil().max(0.0);
        Self {
            k: 0,
            m: m as u32,
            p: p as u32,
            delta: extra / (m * (m + p)),
        }
    }

    /// The excess of cycle `k` (1-based; 0 after the plan).
    fn excess(&self, k: u32) -> f64 {
        let (m, p) = (self.m, self.p);
        let j = if k <= m {
            k
        } else if k <= m + p {
            m
        } else {
            (2 * m + p).saturating_sub(k)
        };
        j as f64 * self.delta
    }

    fn cycles(&self) -> u32 {
        2 * self.m + self.p - 1
    }
}

/// One stream sample (sequence 0 = empty slot).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Entry {
    seq: u64,
    y: [f64; 5],
    yd: [f64; 5],
    ydd: [f64; 5],
}

/// The ring of the live stream's samples (see the module docs). Preallocated; `push` and the
/// reads never allocate.
pub(crate) struct StreamRing {
    e: Vec<Entry>,
    /// Sequence of the newest sample (0: empty).
    newest: u64,
}

fn state_of(e: &Entry) -> TaskState {
    (
        Vector5::from(e.y),
        Vector5::from(e.yd),
        Vector5::from(e.ydd),
    )
}

/// `s` extrapolated with constant acceleration over `t` seconds.
fn extrapolate(s: &TaskState, t: f64) -> TaskState {
    (s.0 + s.1 * t + s.2 * (0.5 * t * t), s.1 + s.2 * t, s.2)
}

/// Quintic Hermite interpolation between two samples `h` seconds apart, at fraction `f`.
fn hermite(a: &TaskState, b: &TaskState, h: f64, f: f64) -> TaskState {
    let mut out = (Vector5::zeros(), Vector5::zeros(), Vector5::zeros());
    for i in 0..5 {
        let c0 = a.0[i];
        let c1 = h * a.1[i];
        let c2 = 0.5 * h * h * a.2[i];
        let ea = b.0[i] - (c0 + c1 + c2);
        let eb = h * b.1[i] - (c1 + 2.0 * c2);
        let ec = h * h * b.2[i] - 2.0 * c2;
        let c3 = 10.0 * ea - 4.0 * eb + 0.5 * ec;
        let c4 = -15.0 * ea + 7.0 * eb - ec;
        let c5 = 6.0 * ea - 3.0 * eb + 0.5 * ec;
        out.0[i] = c0 + f * (c1 + f * (c2 + f * (c3 + f * (c4 + f * c5))));
        out.1[i] = (c1 + f * (2.0 * c2 + f * (3.0 * c3 + f * (4.0 * c4 + f * 5.0 * c5)))) / h;
        out.2[i] = (2.0 * c2 + f * (6.0 * c3 + f * (12.0 * c4 + f * 20.0 * c5))) / (h * h);
    }
    out
}

impl StreamRing {
    pub(crate) fn new() -> Self {
        Self {
            e: vec![Entry::default(); RING_SAMPLES],
            newest: 0,
        }
    }

    pub(crate) fn clear(&mut self) {
        for e in self.e.iter_mut() {
            e.seq = 0;
        }
        self.newest = 0;
    }

    /// Keep a track setpoint (a sequence not above the newest starts the ring afresh).
    pub(crate) fn push(&mut self, sp: &TaskSetpoint) {
        if sp.sequence == 0 {
            return;
        }
        if sp.sequence <= self.newest {
            self.clear();
        }
        let slot = &mut self.e[(sp.sequence as usize) & (RING_SAMPLES - 1)];
        *slot = Entry {
            seq: sp.sequence,
            y: sp.y,
            yd: sp.yd,
            ydd: sp.ydd,
        };
        self.newest = sp.sequence;
    }

    fn get(&self, seq: u64) -> Option<&Entry> {
        let e = &self.e[(seq as usize) & (RING_SAMPLES - 1)];
        (seq != 0 && e.seq == seq).then_some(e)
    }

    /// The newest sample: its sequence and state.
    pub(crate) fn newest(&self) -> Option<(u64, TaskState)> {
        self.get(self.newest).map(|e| (e.seq, state_of(e)))
    }

    /// The stream at sample `tau` (rates per stream second; see the module docs).
    fn at(&self, tau: f64, dt: f64) -> Option<TaskState> {
        let (n, newest) = self.newest()?;
        if tau >= n as f64 {
            return Some(extrapolate(&newest, (tau - n as f64) * dt));
        }
        let n0 = tau.floor().max(0.0) as u64;
        let f = tau - n0 as f64;
        Some(match (self.get(n0), self.get(n0 + 1)) {
            (Some(a), _) if f == 0.0 => state_of(a),
            (Some(a), Some(b)) => hermite(&state_of(a), &state_of(b), dt, f),
            (Some(a), None) => extrapolate(&state_of(a), f * dt),
            (None, Some(b)) => extrapolate(&state_of(b), (f - 1.0) * dt),
            (None, None) => extrapolate(&newest, (tau - n as f64) * dt),
        })
    }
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

    /// Whether the warped stream stays within [`WARP_LIMIT_SHARE`] of the task limits at this
    /// sample (rate `rate` after `prev`) and along the ramp-down from `rate` to 1 over the
    /// ring's samples ahead of `tau`.
    fn warp_admissible(&self, tau: f64, rate: f64, prev: f64, s: &TaskState) -> bool {
        let dt = self.p.controller.dt_s;
        let (v, a) = (self.p.task_v_max, self.p.task_a_max);
        let ok = |s: &TaskState, r: f64, rd_abs: f64| {
            (0..5).all(|i| {
                r * s.1[i].abs() <= WARP_LIMIT_SHARE * v[i]
                    && (r * r * s.2[i]).abs() + rd_abs * s.1[i].abs() <= WARP_LIMIT_SHARE * a[i]
            })
        };
        if !ok(s, rate, ((rate - prev) / dt).abs()) {
            return false;
        }
        // The ramp-down, sample by sample (at most (RATE_MAX − 1)/RATE_STEP of them).
        let (n, _) = match self.ring.newest() {
            Some(x) => x,
            None => return false,
        };
        let (mut t, mut r) = (tau, rate);
        while r > 1.0 {
            r = (r - RATE_STEP).max(1.0);
            t += r;
            if t > n as f64 {
                break;
            }
            if let Some(e) = self.ring.get(t.floor() as u64) {
                if !ok(&state_of(e), r, RATE_STEP / dt) {
                    return false;
                }
            }
        }
        true
    }

    /// The stream at this cycle's sample (after `self.ring` got this period's setpoints), and
    /// the clock after this cycle (see the module docs). Outside tracking, or beyond
    /// [`MAX_ALIGN_SAMPLES`], the newest setpoint itself (the clock starts or re-synchronises
    /// there). `None` if the ring is empty.
    pub(crate) fn aligned(&self) -> Option<(TaskState, StreamClock)> {
        let (n, newest) = self.ring.newest()?;
        let resync = StreamClock {
            tau: n as f64,
            rate: 1.0,
            plan: None,
        };
        if !matches!(self.mode, TaskMode::Tracking) {
            return Some((newest, resync));
        }
        let c = self.clock;
        let d_now = c.tau + c.rate - n as f64;
        if !(-MAX_ALIGN_SAMPLES..=MAX_ALIGN_SAMPLES).contains(&d_now) {
            return Some((newest, resync));
        }
        // Where the setpoint as sent continues the commanded task anyway (in practice: the
        // stream at rest), the offset costs nothing to drop: re-synchronise there.
        let (y_pred, yd_pred) = self.predicted();
        let continues = (0..5).all(|i| {
            (newest.0[i] - y_pred[i]).abs() <= RESYNC_TOL
                && (newest.1[i] - yd_pred[i]).abs() <= RESYNC_TOL
                && (newest.2[i] - self.ydd[i]).abs() <= RESYNC_TOL
        });
        if continues {
            return Some((newest, resync));
        }
        let dt = self.p.controller.dt_s;
        // Samples the command lags the newest one after a normal advance.
        let lag = n as f64 - (c.tau + 1.0);
        let mut plan = c.plan;
        if plan.is_none() && c.rate == 1.0 {
            let fractional = c.tau != c.tau.round();
            if lag > WARP_DEADBAND_SAMPLES || (fractional && lag > 0.0) {
                plan = Some(WarpPlan::new(lag));
            }
        }
        let down = (c.rate - RATE_STEP).max(1.0);
        let (rate, plan) = match plan {
            Some(pl) => {
                let rate = 1.0 + pl.excess(pl.k + 1);
                let s = self.ring.at(c.tau + rate, dt)?;
                let joints_free = self.velocity_fraction() <= WARP_JOINT_VELOCITY_FRACTION
                    && self.accel_fraction() <= WARP_JOINT_ACCEL_FRACTION;
                let speeds_up = rate > c.rate;
                if (!speeds_up || joints_free)
                    && self.warp_admissible(c.tau + rate, rate, c.rate, &s)
                {
                    let next = WarpPlan { k: pl.k + 1, ..pl };
                    (rate, (next.k < next.cycles()).then_some(next))
                } else {
                    // Abandoned: ramp down; the rest of the lag is planned afresh at ρ = 1.
                    (down, None)
                }
            }
            None => (down, None),
        };
        let s = self.ring.at(c.tau + rate, dt)?;
        let chosen = Some((rate, s));
        let (rate, s) = chosen?;
        let rate_dot = (rate - c.rate) / dt;
        let task = (s.0, s.1 * rate, s.2 * (rate * rate) + s.1 * rate_dot);
        Some((
            task,
            StreamClock {
                tau: c.tau + rate,
                rate,
                plan,
            },
        ))
    }
}
