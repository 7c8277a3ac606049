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
//! playing the ring after the client fell silent until the ring is played out (the loop's stale
//! timeout starts after the samples still to play: `CycleController::pending_samples`). Samples
//! lost on the way (a full subscriber buffer drops the oldest) leave a gap that is interpolated
//! from the samples on both sides (up to [`GAP_SCAN`] samples).
//!
//! # Clock and warp
//! While tracking, the clock holds τ, the stream sample (fractional) the last command played,
//! and ρ, stream samples per cycle. Each cycle τ advances by ρ and the stream is read at τ:
//! between two ring samples by quintic Hermite interpolation on their (y, ẏ, ÿ) (exact for the
//! piecewise-cubic jerk-limited paths a client streams; it is only used while τ is fractional), past the newest sample by
//! constant-acceleration extrapolation from it (a client that is late). The commanded rates are
//! those of the warped time: ẏ = ρ·ẏ_s, ÿ = ρ²·ÿ_s + ρ̇·ẏ_s.
//!
//! ρ is 1 unless the command lags the newest sample by more than [`WARP_DEADBAND_SAMPLES`]
//! after a normal advance (skipped periods: the client went on, the daemon did not), or sits
//! between two samples. Then the excess ρ − 1 goes (by at most [`RATE_STEP`] per cycle) to
//! max([`RATE_STEP`]·L, [`WARP_MIN_EXCESS`]) ≤ [`RATE_MAX`] − 1 for a lag of L samples: the lag
//! decays with a time constant of 1/[`RATE_STEP`] cycles, then linearly, and the last cycle
//! absorbs exactly the rest, so the clock lands on a whole sample and the command plays the
//! samples as sent again. Because the excess never exceeds [`RATE_STEP`]·L, ramping it down at
//! [`RATE_STEP`] per cycle ends within the L samples already in the ring — so the warp can
//! check all of the ramp-down it may need: a speed-up (or holding the excess) is taken only if,
//! at this sample and along that ramp-down, the stream **cruises** — |ρ²·ÿ_s| + |ρ̇·ẏ_s| within
//! [`WARP_CRUISE_ACCEL_SHARE`] of `task_a_max` and ρ·|ẏ_s| within [`WARP_LIMIT_SHARE`] of
//! `task_v_max` on every axis — and the last command's joint velocities, scaled to the new rate,
//! stay below [`WARP_JOINT_VELOCITY_FRACTION`] of their limits (while it speeds up, its joint
//! accelerations below [`WARP_JOINT_ACCEL_FRACTION`] too). Otherwise ρ ramps down. So corners, accelerations and rests are played
//! at ρ = 1; the warp only stretches cruising stretches, where the joints' accelerations are
//! small. The gate judges the warped command like any other. A lag of 25 samples is gone in
//! about 1.3 s, one of 60 in about 2 s; a daemon that keeps skipping r periods per second runs a
//! steady lag of about r/([`RATE_STEP`]·1000) samples (`tests/it/track.rs`).
//!
//! # A late client costs latency, not the job
//! A client that falls behind (a loaded machine: it sends fewer samples than the daemon plays)
//! is extrapolated from its newest sample for up to [`SLOW_DEADBAND_SAMPLES`]; beyond that the
//! clock **slows down**: ρ goes towards the client's measured pace (new samples per cycle,
//! averaged over 1/[`ARRIVAL_ALPHA`] cycles) − [`SLOW_GAIN`]·(lead − [`SLOW_DEADBAND_SAMPLES`]),
//! within [0, 1] (0: the command pauses on the path at rest), and back to 1 once samples are
//! ahead of it again, as a second-order motion of ρ (its change per cycle at most
//! [`SLOW_RATE_STEP`], that change ramping in over [`SLOW_RAMP_CYCLES`] and by at most
//! [`SLOW_RATE_JERK`] per cycle) and only as far as the added tangential
//! acceleration |ρ̇·ẏ_s| stays within [`SLOW_ACCEL_SHARE`] of `task_a_max` and, with
//! the stream's own |ÿ_s|, within [`WARP_LIMIT_SHARE`] of it on every axis; while a joint's
//! acceleration is above [`WARP_JOINT_ACCEL_FRACTION`] of its limit ρ is held. (A budget on the
//! joint accelerations the change adds, ≈ (ρ̇/ρ)·q̇_i, was tried: it holds ρ so often near the
//! passive joints' limits that the lead grows into jumps — the 0.75× client of
//! `tests/it/track.rs` ended with status 10 — and the fuzz was no better.) So a client
//! running at 64 % of real time is played at ρ ≈ 0.64, about [`SLOW_DEADBAND_SAMPLES`] past its
//! newest one, instead of being extrapolated further and further (which ended the job once the offset passed
//! [`MAX_ALIGN_SAMPLES`]); a stalled client's command comes to rest on the path within the
//! stale timeout. The loop's stale timeout counts the samples still to play at the current rate
//! (`pending_samples`).
//!
//! Where the stream's sample at the clock's goal (below) continues the commanded task (in
//! practice: the stream at rest, reached), the offset is dropped at once (τ = goal, ρ = 1).
//! Beyond [`MAX_ALIGN_SAMPLES`] the clock re-synchronises to the newest setpoint and the jump
//! checks decide.
//!
//! # Delay (jitter buffer)
//! With `MotionParams::stream_delay_samples` = D > 0 the clock's goal is the newest sample
//! less D (not before the stream's first sample): the warp above measures its lag to n − D, the
//! slow-down for a late client its lead past n − D/2 (so a client at 64 % of real time is
//! played from real samples about D/2 − 3 behind its newest), and a stream starts by holding at
//! its first sample (at rest, as every stream starts) until D samples are buffered. A client
//! that stalls for less than about D periods then costs nothing but the latency: the command
//! plays real samples through the stall, never extrapolated, and the burst afterwards refills
//! the buffer (`tests/it/track.rs`: client stalls of 1–20 ms in 3 % of the periods beside loop
//! stalls, with D = 20: 0 samples extrapolated, every command on the client's path to 1e-15,
//! every cycle ok — the same load without a delay ends the stream at its first stall on the
//! path's first samples, status 10). D = 0 is the behaviour above exactly.
//!
//! An end-of-stream sample as the newest ends the delay's job: nothing follows it, so the clock
//! neither holds on the delayed goal (at rest that kept it D samples short of the end for ever,
//! the stream never ended — issue 25) nor slows down for a late client; the buffered samples are
//! played at ρ = 1 to the end sample. And the loop's stale timeout counts from the last cycle
//! that still played buffered samples (`pending_cycles` > 0), so a silent
//! client's buffer is played first and then it is extrapolated for the timeout as with D = 0.

use super::*;

/// Stream samples kept (the ring; a power of two).
pub const RING_SAMPLES: usize = 1024;
/// Largest gap (samples the subscriber lost) interpolated across; beyond it the stream is
/// extrapolated from the nearer side.
pub const GAP_SCAN: u64 = 256;
/// Largest |stream sample − newest setpoint| (samples) the clock plays through; beyond it the
/// clock re-synchronises to the newest setpoint.
pub const MAX_ALIGN_SAMPLES: f64 = 1000.0;
/// A stream offset is dropped where the setpoint as sent continues the commanded task within
/// this (m, rad; per s, per s² for the rates): at rest, for example.
const RESYNC_TOL: f64 = 1e-12;
/// Lag (samples behind the newest setpoint) the clock accepts without warping: client jitter of
/// a sample or two.
pub const WARP_DEADBAND_SAMPLES: f64 = 3.0;
/// Fastest stream clock rate (stream samples per cycle) while catching up.
pub const RATE_MAX: f64 = 1.1;
/// Smallest excess ρ − 1 while a lag is worked off (the linear end of the decay).
pub const WARP_MIN_EXCESS: f64 = 0.01;
/// Share of `task_a_max` the stream's (warped) acceleration may use where the warp runs: it
/// runs where the stream cruises.
pub const WARP_CRUISE_ACCEL_SHARE: f64 = 0.1;
/// Largest change of the rate per cycle.
pub const RATE_STEP: f64 = 0.002;
/// Share of the task velocity limits a warped command may use.
pub const WARP_LIMIT_SHARE: f64 = 0.98;
/// The warp does not speed up while a joint is above this fraction of its velocity limit.
pub const WARP_JOINT_VELOCITY_FRACTION: f64 = 0.85;
/// ... or above this fraction of its acceleration limit.
pub const WARP_JOINT_ACCEL_FRACTION: f64 = 0.8;
/// Samples the command may run past the newest setpoint (extrapolated) before the clock slows
/// down (a late client).
pub const SLOW_DEADBAND_SAMPLES: f64 = 3.0;
/// Correction of the slowed rate per sample of lead off [`SLOW_DEADBAND_SAMPLES`] (on top of the
/// client's measured pace).
pub const SLOW_GAIN: f64 = 0.02;
/// Weight of a cycle's new samples in the client's measured pace (`StreamClock::arrival_rate`).
pub const ARRIVAL_ALPHA: f64 = 0.01;
/// New samples per cycle counted at the most into the pace (a burst after a stall).
const ARRIVAL_MAX: f64 = 4.0;
/// Largest change of ρ per cycle below 1 (slowing down for a late client, ramping back).
pub const SLOW_RATE_STEP: f64 = 0.05;
/// Largest change of that change per cycle (ρ's own jerk limit: the tangential acceleration
/// ρ̇·ẏ_s of a slow-down ramps in and out instead of stepping).
pub const SLOW_RATE_JERK: f64 = 0.005;
/// Cycles in which the tangential acceleration of a slow-down may ramp to its budget (the
/// jerk limit in task terms).
pub const SLOW_RAMP_CYCLES: f64 = 10.0;
/// Share of `task_a_max` the tangential acceleration ρ̇·ẏ_s of a slow-down may use.
pub const SLOW_ACCEL_SHARE: f64 = 0.1;

/// The stream clock's state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct StreamClock {
    /// Stream sample of the last tracked command, samples.
    pub tau: f64,
    /// Stream samples per cycle.
    pub rate: f64,
    /// The rate's change in the last cycle (ρ_k − ρ_(k−1)).
    pub rate_step: f64,
    /// The newest sequence the clock saw last cycle.
    pub newest_seen: u64,
    /// The client's pace: new samples per cycle, averaged (an exponential mean over
    /// 1/[`ARRIVAL_ALPHA`] cycles).
    pub arrival_rate: f64,
    /// Cycles the pace has been measured over (saturating; the mean is a plain running mean
    /// until 1/[`ARRIVAL_ALPHA`] of them).
    pub arrival_cycles: u32,
    /// Stream samples τ advanced by in the last cycle (0: held — at rest on the delayed goal,
    /// or paused): whether the command is still playing the ring (`pending_cycles`).
    pub advance: f64,
}

impl StreamClock {
    pub(crate) const START: Self = Self {
        tau: 0.0,
        rate: 1.0,
        rate_step: 0.0,
        newest_seen: 0,
        arrival_rate: 1.0,
        arrival_cycles: 0,
        advance: 0.0,
    };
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
#[derive(Clone)]
pub(crate) struct StreamRing {
    e: Vec<Entry>,
    /// Sequence of the newest sample (0: empty).
    newest: u64,
    /// Sequence of the first sample since the ring started afresh (0: empty).
    first: u64,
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

/// Quintic Hermite interpolation of one coordinate (value, rate, acceleration) between two
/// samples `h` seconds apart, at fraction `f`.
pub(crate) fn hermite1(a: (f64, f64, f64), b: (f64, f64, f64), h: f64, f: f64) -> (f64, f64, f64) {
    let c0 = a.0;
    let c1 = h * a.1;
    let c2 = 0.5 * h * h * a.2;
    let ea = b.0 - (c0 + c1 + c2);
    let eb = h * b.1 - (c1 + 2.0 * c2);
    let ec = h * h * b.2 - 2.0 * c2;
    let c3 = 10.0 * ea - 4.0 * eb + 0.5 * ec;
    let c4 = -15.0 * ea + 7.0 * eb - ec;
    let c5 = 6.0 * ea - 3.0 * eb + 0.5 * ec;
    (
        c0 + f * (c1 + f * (c2 + f * (c3 + f * (c4 + f * c5)))),
        (c1 + f * (2.0 * c2 + f * (3.0 * c3 + f * (4.0 * c4 + f * 5.0 * c5)))) / h,
        (2.0 * c2 + f * (6.0 * c3 + f * (12.0 * c4 + f * 20.0 * c5))) / (h * h),
    )
}

/// Quintic Hermite interpolation between two samples `h` seconds apart, at fraction `f`.
pub(crate) fn hermite(a: &TaskState, b: &TaskState, h: f64, f: f64) -> TaskState {
    let mut out = (Vector5::zeros(), Vector5::zeros(), Vector5::zeros());
    for i in 0..5 {
        let v = hermite1((a.0[i], a.1[i], a.2[i]), (b.0[i], b.1[i], b.2[i]), h, f);
        out.0[i] = v.0;
        out.1[i] = v.1;
        out.2[i] = v.2;
    }
    out
}

impl StreamRing {
    pub(crate) fn new() -> Self {
        Self {
            e: vec![Entry::default(); RING_SAMPLES],
            newest: 0,
            first: 0,
        }
    }

    pub(crate) fn clear(&mut self) {
        for e in self.e.iter_mut() {
            e.seq = 0;
        }
        self.newest = 0;
        self.first = 0;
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
        if self.newest == 0 {
            self.first = sp.sequence;
        }
        self.newest = sp.sequence;
    }

    fn get(&self, seq: u64) -> Option<&Entry> {
        let e = &self.e[(seq as usize) & (RING_SAMPLES - 1)];
        (seq != 0 && e.seq == seq).then_some(e)
    }

    /// Samples in the ring ahead of stream sample `tau` (0 if none).
    pub(crate) fn ahead_of(&self, tau: f64) -> u64 {
        (self.newest as f64 - tau).max(0.0).ceil() as u64
    }

    /// The newest sample: its sequence and state.
    pub(crate) fn newest(&self) -> Option<(u64, TaskState)> {
        self.get(self.newest).map(|e| (e.seq, state_of(e)))
    }

    /// The nearest sample at or below `seq` (at or above with `up`), within [`GAP_SCAN`] samples
    /// and not beyond the newest.
    fn nearest(&self, seq: u64, up: bool) -> Option<(u64, &Entry)> {
        (0..GAP_SCAN).find_map(|k| {
            let s = if up {
                seq.checked_add(k)?
            } else {
                seq.checked_sub(k)?
            };
            if s > self.newest {
                return None;
            }
            self.get(s).map(|e| (s, e))
        })
    }

    /// The stream at sample `tau` (rates per stream second; see the module docs). Between two
    /// samples — neighbours, or the two around a gap (setpoints the subscriber lost) — by
    /// quintic Hermite interpolation; past the newest by extrapolation from it.
    fn at(&self, tau: f64, dt: f64) -> Option<TaskState> {
        let (n, newest) = self.newest()?;
        if tau >= n as f64 {
            return Some(extrapolate(&newest, (tau - n as f64) * dt));
        }
        let n0 = tau.floor().max(0.0) as u64;
        let f = tau - n0 as f64;
        if let Some(a) = self.get(n0) {
            if f == 0.0 {
                return Some(state_of(a));
            }
        }
        Some(
            match (self.nearest(n0, false), self.nearest(n0 + 1, true)) {
                (Some((sa, a)), Some((sb, b))) => {
                    let h = (sb - sa) as f64;
                    hermite(&state_of(a), &state_of(b), h * dt, (tau - sa as f64) / h)
                }
                (Some((sa, a)), None) => extrapolate(&state_of(a), (tau - sa as f64) * dt),
                (None, Some((sb, b))) => extrapolate(&state_of(b), (tau - sb as f64) * dt),
                (None, None) => extrapolate(&newest, (tau - n as f64) * dt),
            },
        )
    }
}

impl<K: PointingModel<N>, const N: usize> PointingMotion<K, N> {
    /// The task of the last command advanced by one sample with constant acceleration.
    pub(crate) fn predicted(&self) -> (Vector5<f64>, Vector5<f64>) {
        let dt = self.p.controller.dt_s;
        (
            self.y + self.yd * dt + self.ydd * (0.5 * dt * dt),
            self.yd + self.ydd * dt,
        )
    }

    /// Whether the stream cruises (see the module docs) at `s`, the sample at `tau` played at
    /// `rate` after `prev`, and along the ramp-down from `rate` to 1 at [`RATE_STEP`] per cycle
    /// over the ring's samples ahead of `tau`.
    fn warp_admissible(&self, tau: f64, rate: f64, prev: f64, s: &TaskState) -> bool {
        let dt = self.p.controller.dt_s;
        let (v, a) = (self.p.task_v_max, self.p.task_a_max);
        let ok = |s: &TaskState, r: f64, rd_abs: f64| {
            (0..5).all(|i| {
                r * s.1[i].abs() <= WARP_LIMIT_SHARE * v[i]
                    && (r * r * s.2[i]).abs() + rd_abs * s.1[i].abs()
                        <= WARP_CRUISE_ACCEL_SHARE * a[i]
            })
        };
        if !ok(s, rate, ((rate - prev) / dt).abs()) {
            return false;
        }
        let Some((n, _)) = self.ring.newest() else {
            return false;
        };
        // The ramp-down, sample by sample (at most (RATE_MAX − 1)/RATE_STEP of them); both ring
        // samples around each fractional position.
        let (mut t, mut r) = (tau, rate);
        while r > 1.0 {
            r = (r - RATE_STEP).max(1.0);
            t += r;
            if t > n as f64 {
                break;
            }
            for k in [t.floor() as u64, t.ceil() as u64] {
                if let Some(e) = self.ring.get(k) {
                    if !ok(&state_of(e), r, RATE_STEP / dt) {
                        return false;
                    }
                }
            }
        }
        true
    }

    /// The rate of this cycle (see the module docs): `lag` samples behind the clock's goal
    /// (the newest sample less the delay) after a normal advance, `slow_lag` behind the
    /// newest less half the delay (where the slow-down for a late client measures its lead).
    fn warp_rate(&self, lag: f64, slow_lag: f64, arrival_rate: f64) -> f64 {
        let c = self.clock;
        let dt = self.p.controller.dt_s;
        let e_prev = c.rate - 1.0;
        if e_prev < 0.0 || slow_lag < -SLOW_DEADBAND_SAMPLES {
            return self.slow_rate(slow_lag, arrival_rate);
        }
        let fractional = c.tau != c.tau.round();
        let down = (e_prev - RATE_STEP).max(0.0);
        if lag <= 0.0 || (e_prev == 0.0 && lag <= WARP_DEADBAND_SAMPLES && !fractional) {
            return 1.0 + down;
        }
        let want = if lag <= e_prev + RATE_STEP {
            // The last cycle of the warp: absorb exactly the rest, land on a whole sample.
            lag
        } else {
            (RATE_STEP * lag)
                .clamp(WARP_MIN_EXCESS, RATE_MAX - 1.0)
                .min(lag)
        };
        let e = if want == lag && lag <= e_prev + RATE_STEP {
            want
        } else {
            e_prev + (want - e_prev).clamp(-RATE_STEP, RATE_STEP)
        };
        if e <= down {
            return 1.0 + e;
        }
        // The joints' velocities scale with ρ: the last command's, scaled to this rate, stay
        // below the fraction (holding the excess included); a speed-up also needs free
        // accelerations.
        let rate = 1.0 + e;
        let vf = self.velocity_fraction() * rate / c.rate;
        let joints_free = vf <= WARP_JOINT_VELOCITY_FRACTION
            && (e <= e_prev || self.accel_fraction() <= WARP_JOINT_ACCEL_FRACTION);
        let admissible = joints_free
            && self
                .ring
                .at(c.tau + rate, dt)
                .is_some_and(|s| self.warp_admissible(c.tau + rate, rate, c.rate, &s));
        if admissible {
            rate
        } else {
            1.0 + down
        }
    }

    /// The rate of this cycle below 1 (see "A late client" in the module docs): `lag` samples
    /// behind the newest after a normal advance (negative: past it).
    fn slow_rate(&self, lag: f64, arrival_rate: f64) -> f64 {
        let c = self.clock;
        // The client's pace, corrected towards a lead of SLOW_DEADBAND_SAMPLES.
        let target = (arrival_rate + SLOW_GAIN * (lag + SLOW_DEADBAND_SAMPLES)).clamp(0.0, 1.0);
        // Second order: the change per cycle goes towards what still stops at the target (by
        // `jerk` per cycle), within the budget.
        let (step, jerk) = self.slow_step(c.tau + c.rate);
        let err = target - c.rate;
        let want = err.signum() * step.min((2.0 * jerk * err.abs()).sqrt());
        let d = (c.rate_step + (want - c.rate_step).clamp(-jerk, jerk)).clamp(-step, step);
        // Landing on 1 exactly hands the clock back to the normal regime.
        (c.rate + d).clamp(0.0, c.rate.max(1.0))
    }

    /// The client's pace after this cycle, the ring's newest sample being `n`.
    fn arrival_rate(&self, n: u64) -> f64 {
        let c = self.clock;
        let new = if n >= c.newest_seen {
            ((n - c.newest_seen) as f64).min(ARRIVAL_MAX)
        } else {
            1.0
        };
        let w = (1.0 / f64::from(c.arrival_cycles.saturating_add(1))).max(ARRIVAL_ALPHA);
        c.arrival_rate + (new - c.arrival_rate) * w
    }

    /// Largest |Δρ| this cycle below 1 and largest change of Δρ: [`SLOW_RATE_STEP`] within the
    /// tangential acceleration budget at the stream sample `tau`, reached in
    /// [`SLOW_RAMP_CYCLES`] (both 0 while a joint's acceleration is high).
    fn slow_step(&self, tau: f64) -> (f64, f64) {
        let dt = self.p.controller.dt_s;
        if self.accel_fraction() > WARP_JOINT_ACCEL_FRACTION {
            return (0.0, 0.0);
        }
        let Some(s) = self.ring.at(tau, dt) else {
            return (0.0, 0.0);
        };
        let a = self.p.task_a_max;
        let budget = (0..5).fold(f64::INFINITY, |step: f64, i| {
            let v = s.1[i].abs();
            let room = (SLOW_ACCEL_SHARE * a[i]).min(WARP_LIMIT_SHARE * a[i] - s.2[i].abs());
            if v > 0.0 {
                step.min((room.max(0.0) / v) * dt)
            } else {
                step
            }
        });
        let step = budget.min(SLOW_RATE_STEP);
        (step, (budget / SLOW_RAMP_CYCLES).min(SLOW_RATE_JERK))
    }

    /// Cycles the command needs to play the ring's samples ahead of it at the current rate (the
    /// loop's stale timeout starts after them, `CycleController::pending_samples`). 0 while the
    /// clock holds (it did not advance in the last cycle: at rest on the delayed goal, whose
    /// samples ahead are that rest again) or is paused on the path (ρ below [`SLOW_GAIN`]: a
    /// silent client's command brought to rest): nothing is being played, so the timeout runs
    /// ("A client that falls silent is paused on its path at rest, then the stale timeout
    /// applies"). An end of stream received is always played out (the clock neither holds nor
    /// slows for it: [`Self::aligned`]), so its samples count until it is played.
    pub(crate) fn pending_cycles(&self) -> u64 {
        let ahead = self.ring.ahead_of(self.clock.tau);
        if ahead == 0 {
            return 0;
        }
        let ending = self.end_seq != 0;
        if !ending && (self.clock.advance <= 0.0 || self.clock.rate < SLOW_GAIN) {
            return 0;
        }
        let r = self.clock.rate.max(SLOW_GAIN);
        ((ahead as f64) / r).ceil().min(10.0 * RING_SAMPLES as f64) as u64
    }

    /// The stream at this cycle's sample (after `self.ring` got this period's setpoints), and
    /// the clock after this cycle (see the module docs). Outside tracking, or beyond
    /// [`MAX_ALIGN_SAMPLES`], the newest setpoint itself (the clock starts or re-synchronises
    /// there). `None` if the ring is empty.
    pub(crate) fn aligned(&self) -> Option<(TaskState, StreamClock)> {
        let (n, newest) = self.ring.newest()?;
        let resync = StreamClock {
            tau: n as f64,
            newest_seen: n,
            ..StreamClock::START
        };
        if !matches!(self.mode, TaskMode::Tracking) {
            return Some((newest, resync));
        }
        let c = self.clock;
        let d_now = c.tau + c.rate - n as f64;
        if !(-MAX_ALIGN_SAMPLES..=MAX_ALIGN_SAMPLES).contains(&d_now) {
            return Some((newest, resync));
        }
        let dt = self.p.controller.dt_s;
        // The clock's goal: the newest sample less the delay, not before the stream's first
        // (the start holds there, at rest, until the delay is buffered).
        let delay = f64::from(self.p.stream_delay_samples);
        let first = self.ring.first as f64;
        let goal = (n as f64 - delay).max(first);
        // The newest sample ends the stream: nothing will follow it, so there is no stall left
        // for the delay to cover and the client is not late. The buffered samples are played
        // out as sent, at ρ = 1 to the end sample: no hold on the delayed goal (at rest it
        // would keep the clock D samples short of the end for ever — issue 25), no slow-down.
        let ending = self.end_seq == n && n != 0;
        let slow_goal = if ending {
            n as f64
        } else {
            (n as f64 - 0.5 * delay).max(first)
        };
        // Where the stream's sample at the goal continues the commanded task anyway (in
        // practice: the stream at rest), the offset costs nothing to drop: re-synchronise there
        // (at an end only onto the end sample itself).
        let at_goal = if goal == n as f64 {
            Some(newest)
        } else if ending {
            None
        } else {
            Some(self.ring.at(goal, dt)?)
        };
        let (y_pred, yd_pred) = self.predicted();
        let continues = at_goal.is_some_and(|g| {
            (0..5).all(|i| {
                (g.0[i] - y_pred[i]).abs() <= RESYNC_TOL
                    && (g.1[i] - yd_pred[i]).abs() <= RESYNC_TOL
                    && (g.2[i] - self.ydd[i]).abs() <= RESYNC_TOL
            })
        });
        if let (true, Some(at_goal)) = (continues, at_goal) {
            return Some((
                at_goal,
                StreamClock {
                    tau: goal,
                    advance: goal - c.tau,
                    ..resync
                },
            ));
        }
        let arrival_rate = self.arrival_rate(n);
        let rate = self.warp_rate(
            goal - (c.tau + 1.0),
            slow_goal - (c.tau + 1.0),
            if ending { 1.0 } else { arrival_rate },
        );
        // Below 1 (a late client) the stream time advances by the mean of the two rates, so
        // the position step is what the last command's velocity and this one's tangential
        // acceleration ρ̇·ẏ_s give (the consistency the gate checks). A warp that landed is on a
        // whole sample (not a rounding error away from it).
        let advance = if rate < 1.0 || c.rate < 1.0 {
            0.5 * (c.rate + rate)
        } else {
            rate
        };
        let mut tau = c.tau + advance;
        if (tau - tau.round()).abs() < 1e-9 {
            tau = tau.round();
        }
        let s = self.ring.at(tau, dt)?;
        let rate_dot = (rate - c.rate) / dt;
        let task = (s.0, s.1 * rate, s.2 * (rate * rate) + s.1 * rate_dot);
        Some((
            task,
            StreamClock {
                tau,
                rate,
                rate_step: rate - c.rate,
                newest_seen: n,
                arrival_rate,
                arrival_cycles: c.arrival_cycles.saturating_add(1),
                advance: tau - c.tau,
            },
        ))
    }
}
