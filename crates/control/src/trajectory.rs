//! Task-trajectory generation: jerk-limited rest-to-rest S-curves for N synchronised axes.
//!
//! What it is for: producing the task setpoints (pose and its first two time derivatives) that
//! the controllers track. For the pointing task N = 6 (r_x, r_y, r_z in m, φx, φy, φz in rad);
//! each axis has its own unit and every value here is in that axis' SI unit (m or rad, per s,
//! per s², per s³).
//!
//! * [`MultipointSCurve`] is the offline generator of the paper's Sec. 6.2 (the authors'
//!   `traj_trapez2_multipoint`): straight-line rest-to-rest segments between waypoints, all axes
//!   synchronised to the slowest one. Construction allocates (one entry per segment);
//!   [`MultipointSCurve::sample`] does not.
//! * [`OnlineSCurve`] is the same segment generator driven by a stream of sparse targets, for
//!   the real-time loop. Nothing in it allocates; every call does bounded work.
//!
//! What it may not do: allocate after construction, panic, block, or do I/O. Non-finite inputs
//! are rejected with a [`TrajectoryError`] at the call that receives them.
//!
//! # The profile (one segment)
//!
//! The limits follow the authors' parametrisation by times: per axis k,
//! a_max,k = v_max,k / T_a and j_max,k = a_max,k / T_j (their `traj_trapez2` hands exactly
//! `vmax`, `vmax./T2`, `vmax./(T2.*T3)` to a third-order Lambrechts profile). A segment moves
//! every axis along the straight line q(t) = q_start + Δq·s(t) with one shared normalised
//! profile s: [0, T] → [0, 1]. Its jerk is piecewise constant in seven phases
//! (+J, 0, −J, 0, −J, 0, +J) of durations (t_j, t_ca, t_j, t_cv, t_j, t_ca, t_j): a trapezoidal
//! acceleration profile, so the position is C², acceleration is continuous and piecewise linear,
//! and the jerk is bounded. The unit limits of s are the tightest over the moving axes,
//! V = min_k v_max,k/|Δq_k| (likewise A, J), which is what "synchronised to the slowest axis"
//! means; then no axis exceeds its own limits. The phase durations are the time-optimal ones
//! for these unit limits (Lambrechts 2003):
//!
//! * t_j = min(A/J, √(V/J), ∛(1/(2J))),
//! * t_ca = max(0, min(V/(J t_j) − t_j, (√(t_j² + 4/(J t_j)) − 3 t_j)/2)),
//! * t_cv = max(0, 1/(J t_j (t_j + t_ca)) − 2 t_j − t_ca),
//!
//! each rounded up to a whole number of sample times dt (as the authors' generator does, so
//! that all corners fall on samples), after which V, A, J are recomputed from the rounded
//! times; rounding only lengthens phases, so the limits keep holding.
//!
//! With the cruise velocity reached (long moves, T_a ≥ T_j): t_j = T_j, t_ca = T_a − T_j, and
//! the segment takes **T = D_max/v_max + T_a + T_j**, where D_max/v_max is the largest
//! per-axis ratio: each of the two velocity ramps lasts T_a + T_j and covers half the distance
//! the cruise would cover in that time. The profile with ramp time T_a alone (T = D/v + T_a)
//! would need a peak acceleration above v_max/T_a and is not what the authors run.
//!
//! # The paper's Sec. 6.2 path (DESIGN.md §3)
//!
//! The leading ratios of the 7 segments are 250 mm, 90° of φz (with 45° of φx and φy), 200 mm,
//! 270° of φz (−90° → 180°, interpolated without wrapping), 250 mm, 90° of φz, 200 mm at
//! 50 mm/s and 10 °/s: 5 + 9 + 4 + 27 + 5 + 9 + 4 = 63 s. With T_a = T_j = 10 ms each segment
//! adds 20 ms (140 ms in total), and the authors append each segment one sample after the
//! previous one ends (`t + max(T_pause, T_Abt)` with T_pause = 0), a 1 ms rest at each of the
//! 6 intermediate waypoints ([`SCurveParams::with_dwell_s`]): 63.146 s, the paper's 63.1 s.
//!
//! # Online use
//!
//! [`OnlineSCurve`] plans the same segment from rest to a new target. A target that arrives
//! while the generator moves is not blended in: every axis first brakes to rest, independently
//! and time-optimally within its own acceleration and jerk limits, then the new rest-to-rest
//! segment starts from wherever the brake ended. This is simple and provably inside the limits
//! (the argument is at [`OnlineSCurve::set_target`]); it costs at most T_a + 2·T_j of braking
//! (from full acceleration; T_a + T_j from cruise) and a small deviation from the straight line
//! during the brake (Sec. 6.2 values: at most 30 ms and 1.5 mm; 20 ms and 0.5 mm from cruise).
//!
//! The Rust port of Ruckig (rsruckig 3.0.1) was checked as the online part: with a fixed DoF
//! count its update loop allocated nothing in 20000 cycles with 207 mid-motion recalculations,
//! but its error paths build `String` messages with `format!` even with `IgnoreErrorHandler`
//! (131 allocations for one rejected input), which the real-time rules forbid, and its
//! time-optimal profiles are not the authors' synchronised straight-line segments. It is not
//! used.

use nalgebra::SVector;

/// Position, velocity and acceleration of all axes, in that order (axis units, per s, per s²).
pub type PosVelAcc<const N: usize> = (SVector<f64, N>, SVector<f64, N>, SVector<f64, N>);

/// Relative tolerance when rounding a phase duration up to the sample grid: a duration within
/// this fraction of a sample above a grid point is taken as that grid point (so that 10 ms
/// stays 10 samples of 1 ms despite 0.01/0.001 = 10.000000000000002).
const GRID_TOLERANCE: f64 = 1e-9;

/// Error of a trajectory-generator call. Each variant has a stable numeric code
/// ([`TrajectoryError::code`]) that can travel in a status message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum TrajectoryError {
    /// Fewer than two waypoints were given to the multipoint generator.
    #[error("a multipoint trajectory needs at least two waypoints")]
    TooFewWaypoints,
    /// A waypoint or target contains NaN or an infinity.
    #[error("a waypoint or target is not finite")]
    NonFiniteWaypoint,
    /// A velocity, acceleration or jerk limit is not finite and positive.
    #[error("velocity, acceleration and jerk limits must be finite and positive")]
    InvalidLimit,
    /// A time parameter is not finite and positive (the dwell time: not finite and non-negative).
    #[error("t_acc_s, t_jerk_s and dt_s must be finite and positive, dwell_s finite and >= 0")]
    InvalidTime,
}

impl TrajectoryError {
    /// Stable numeric code of the variant.
    pub fn code(self) -> u16 {
        match self {
            Self::TooFewWaypoints => 1,
            Self::NonFiniteWaypoint => 2,
            Self::InvalidLimit => 3,
            Self::InvalidTime => 4,
        }
    }
}

/// Validated per-axis kinematic limits (axis unit per s, per s², per s³), all finite and > 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisLimits<const N: usize> {
    v_max: SVector<f64, N>,
    a_max: SVector<f64, N>,
    j_max: SVector<f64, N>,
}

impl<const N: usize> AxisLimits<N> {
    /// Limits given directly.
    pub fn new(
        v_max: SVector<f64, N>,
        a_max: SVector<f64, N>,
        j_max: SVector<f64, N>,
    ) -> Result<Self, TrajectoryError> {
        let ok = |x: &SVector<f64, N>| x.iter().all(|&v| v.is_finite() && v > 0.0);
        if ok(&v_max) && ok(&a_max) && ok(&j_max) {
            Ok(Self {
                v_max,
                a_max,
                j_max,
            })
        } else {
            Err(TrajectoryError::InvalidLimit)
        }
    }

    /// The authors' parametrisation: a_max = v_max / t_acc_s, j_max = a_max / t_jerk_s.
    pub fn from_times(
        v_max: SVector<f64, N>,
        t_acc_s: f64,
        t_jerk_s: f64,
    ) -> Result<Self, TrajectoryError> {
        if !(t_acc_s.is_finite() && t_acc_s > 0.0 && t_jerk_s.is_finite() && t_jerk_s > 0.0) {
            return Err(TrajectoryError::InvalidTime);
        }
        let a_max = v_max / t_acc_s;
        let j_max = a_max / t_jerk_s;
        Self::new(v_max, a_max, j_max)
    }

    /// Velocity limit per axis (axis unit per s).
    pub fn v_max(&self) -> &SVector<f64, N> {
        &self.v_max
    }

    /// Acceleration limit per axis (axis unit per s²).
    pub fn a_max(&self) -> &SVector<f64, N> {
        &self.a_max
    }

    /// Jerk limit per axis (axis unit per s³).
    pub fn j_max(&self) -> &SVector<f64, N> {
        &self.j_max
    }
}

/// Validated generator parameters: limits, the sample grid the phase durations are rounded to,
/// and the rest at each intermediate waypoint of a multipoint trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SCurveParams<const N: usize> {
    limits: AxisLimits<N>,
    dt_s: f64,
    dwell_s: f64,
}

impl<const N: usize> SCurveParams<N> {
    /// Per-axis `v_max` (axis unit per s), acceleration time `t_acc_s`, jerk time `t_jerk_s`
    /// (see [`AxisLimits::from_times`]) and sample time `dt_s`; no dwell.
    pub fn new(
        v_max: SVector<f64, N>,
        t_acc_s: f64,
        t_jerk_s: f64,
        dt_s: f64,
    ) -> Result<Self, TrajectoryError> {
        Self::from_limits(AxisLimits::from_times(v_max, t_acc_s, t_jerk_s)?, dt_s)
    }

    /// Explicit limits and sample time `dt_s`; no dwell.
    pub fn from_limits(limits: AxisLimits<N>, dt_s: f64) -> Result<Self, TrajectoryError> {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return Err(TrajectoryError::InvalidTime);
        }
        Ok(Self {
            limits,
            dt_s,
            dwell_s: 0.0,
        })
    }

    /// Rest of `dwell_s` at every intermediate waypoint. The authors' generator appends each
    /// segment one sample after the previous one ends: `dwell_s = dt_s` reproduces it.
    pub fn with_dwell_s(mut self, dwell_s: f64) -> Result<Self, TrajectoryError> {
        if !(dwell_s.is_finite() && dwell_s >= 0.0) {
            return Err(TrajectoryError::InvalidTime);
        }
        self.dwell_s = dwell_s;
        Ok(self)
    }

    /// The per-axis limits.
    pub fn limits(&self) -> &AxisLimits<N> {
        &self.limits
    }

    /// Sample time the phase durations are rounded up to (s).
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }

    /// Rest at each intermediate waypoint (s).
    pub fn dwell_s(&self) -> f64 {
        self.dwell_s
    }
}

/// Kinematic state of the normalised path: (s, ṡ, s̈).
type UnitState = [f64; 3];

/// Rest-to-rest normalised profile s: [0, T] → [0, 1], symmetric: s(t) = 1 − s(T − t).
#[derive(Debug, Clone, Copy, PartialEq)]
struct UnitSCurve {
    t_j_s: f64,
    t_ca_s: f64,
    duration_s: f64,
    /// Jerk of the first phase (1/s³).
    jerk: f64,
    /// State at the end of phases 1, 2 and 3 (start of the cruise).
    corners: [UnitState; 3],
}

impl UnitSCurve {
    const ZERO: Self = Self {
        t_j_s: 0.0,
        t_ca_s: 0.0,
        duration_s: 0.0,
        jerk: 0.0,
        corners: [[0.0; 3]; 3],
    };

    /// Time-optimal profile for the inverse unit limits `inv_v` = max_k |Δq_k|/v_max,k (s),
    /// `inv_a` (s²), `inv_j` (s³), with phase durations rounded up to multiples of `dt_s`.
    fn plan(inv_v: f64, inv_a: f64, inv_j: f64, dt_s: f64) -> Self {
        if !(inv_v > 0.0 && inv_a > 0.0 && inv_j > 0.0) {
            return Self::ZERO;
        }
        // Unit limits are V = 1/inv_v, A = 1/inv_a, J = 1/inv_j; written with the inverses so
        // that tiny moves do not overflow.
        let t_j = (inv_j / inv_a)
            .min((inv_j / inv_v).sqrt())
            .min((0.5 * inv_j).cbrt());
        // A_eff = J·t_j = t_j / inv_j.
        let t_ca_vel = inv_j / (inv_v * t_j) - t_j;
        let t_ca_dist = 0.5 * ((t_j * t_j + 4.0 * inv_j / t_j).sqrt() - 3.0 * t_j);
        let t_ca = t_ca_vel.min(t_ca_dist).max(0.0);
        let v_eff = t_j / inv_j * (t_j + t_ca);
        let t_cv = (1.0 / v_eff - 2.0 * t_j - t_ca).max(0.0);

        let t_j = round_up_to_grid(t_j, dt_s).max(dt_s);
        let t_ca = round_up_to_grid(t_ca, dt_s);
        let t_cv = round_up_to_grid(t_cv, dt_s);
        let v = 1.0 / (2.0 * t_j + t_ca + t_cv);
        let a = v / (t_j + t_ca);
        let j = a / t_j;

        let c1 = [j * t_j.powi(3) / 6.0, 0.5 * j * t_j * t_j, a];
        let c2 = [
            c1[0] + c1[1] * t_ca + 0.5 * a * t_ca * t_ca,
            c1[1] + a * t_ca,
            a,
        ];
        let c3 = [
            c2[0] + c2[1] * t_j + 0.5 * a * t_j * t_j - j * t_j.powi(3) / 6.0,
            c2[1] + a * t_j - 0.5 * j * t_j * t_j,
            0.0,
        ];
        Self {
            t_j_s: t_j,
            t_ca_s: t_ca,
            duration_s: 4.0 * t_j + 2.0 * t_ca + t_cv,
            jerk: j,
            corners: [c1, c2, c3],
        }
    }

    /// State at `tau` ∈ [0, T/2] (the first half).
    fn eval_first_half(&self, tau: f64) -> UnitState {
        let (tj, tca, j) = (self.t_j_s, self.t_ca_s, self.jerk);
        let [c1, c2, c3] = self.corners;
        if tau < tj {
            [j * tau.powi(3) / 6.0, 0.5 * j * tau * tau, j * tau]
        } else if tau < tj + tca {
            let x = tau - tj;
            [
                c1[0] + c1[1] * x + 0.5 * c1[2] * x * x,
                c1[1] + c1[2] * x,
                c1[2],
            ]
        } else if tau < 2.0 * tj + tca {
            let x = tau - tj - tca;
            [
                c2[0] + c2[1] * x + 0.5 * c2[2] * x * x - j * x.powi(3) / 6.0,
                c2[1] + c2[2] * x - 0.5 * j * x * x,
                c2[2] - j * x,
            ]
        } else {
            let x = tau - 2.0 * tj - tca;
            [c3[0] + c3[1] * x, c3[1], 0.0]
        }
    }

    /// (from_end, s or 1 − s, ṡ, s̈) at local time `t` (clamped to [0, T]). The second half is
    /// evaluated backwards from the end so that the end point is hit exactly.
    fn eval(&self, t: f64) -> (bool, UnitState) {
        let t = t.clamp(0.0, self.duration_s);
        if t <= 0.5 * self.duration_s {
            (false, self.eval_first_half(t))
        } else {
            let [rem, v, a] = self.eval_first_half(self.duration_s - t);
            (true, [rem, v, -a])
        }
    }

    /// Normalised progress s ∈ [0, 1] at local time `t`.
    fn progress(&self, t: f64) -> f64 {
        if self.duration_s <= 0.0 {
            return 1.0;
        }
        match self.eval(t) {
            (false, [s, _, _]) => s,
            (true, [rem, _, _]) => 1.0 - rem,
        }
    }
}

/// Rounds `x` ≥ 0 up to a multiple of `dt_s`, treating values within [`GRID_TOLERANCE`] of a
/// sample above a grid point as on it.
fn round_up_to_grid(x: f64, dt_s: f64) -> f64 {
    ((x / dt_s - GRID_TOLERANCE).ceil()).max(0.0) * dt_s
}

/// One straight-line rest-to-rest segment.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Segment<const N: usize> {
    start: SVector<f64, N>,
    end: SVector<f64, N>,
    delta: SVector<f64, N>,
    profile: UnitSCurve,
}

impl<const N: usize> Segment<N> {
    /// Plans the synchronised segment; `start` and `end` must be finite.
    fn plan(start: SVector<f64, N>, end: SVector<f64, N>, params: &SCurveParams<N>) -> Self {
        Self::plan_stretched(start, end, params, 1.0)
    }

    /// Plans with the acceleration limits divided by `f` and the jerk limits by `f²`.
    fn plan_stretched(
        start: SVector<f64, N>,
        end: SVector<f64, N>,
        params: &SCurveParams<N>,
        f: f64,
    ) -> Self {
        let delta = end - start;
        let lim = &params.limits;
        let (mut inv_v, mut inv_a, mut inv_j) = (0.0_f64, 0.0_f64, 0.0_f64);
        for k in 0..N {
            let d = delta[k].abs();
            inv_v = inv_v.max(d / lim.v_max[k]);
            inv_a = inv_a.max(d * f / lim.a_max[k]);
            inv_j = inv_j.max(d * f * f / lim.j_max[k]);
        }
        Self {
            start,
            end,
            delta,
            profile: UnitSCurve::plan(inv_v, inv_a, inv_j, params.dt_s),
        }
    }

    fn duration_s(&self) -> f64 {
        self.profile.duration_s
    }

    /// State at local time `t` (clamped to the segment; exact `start`/`end` at its ends).
    fn eval(&self, t: f64) -> PosVelAcc<N> {
        if self.profile.duration_s <= 0.0 {
            return (self.end, SVector::zeros(), SVector::zeros());
        }
        let (from_end, [s, v, a]) = self.profile.eval(t);
        let pos = if from_end {
            self.end - self.delta * s
        } else {
            self.start + self.delta * s
        };
        (pos, self.delta * v, self.delta * a)
    }
}

/// Offline multipoint generator: rest-to-rest segments through all waypoints (see the module
/// docs for the profile). Allocates at construction only.
#[derive(Debug, Clone, PartialEq)]
pub struct MultipointSCurve<const N: usize> {
    segments: Vec<Segment<N>>,
    /// Start time of each segment (s).
    start_s: Vec<f64>,
    duration_s: f64,
    waypoints: Vec<SVector<f64, N>>,
    params: SCurveParams<N>,
    /// Time stretch of each segment's acceleration and jerk phases (1 = as planned).
    stretch: Vec<f64>,
}

impl<const N: usize> MultipointSCurve<N> {
    /// Plans the trajectory through `waypoints` (at least two, all finite).
    pub fn new(
        waypoints: &[SVector<f64, N>],
        params: &SCurveParams<N>,
    ) -> Result<Self, TrajectoryError> {
        let ones = vec![1.0; waypoints.len().saturating_sub(1)];
        Self::with_stretch(waypoints, params, &ones)
    }

    /// As [`new`](Self::new), with the acceleration and jerk phases of segment `i` stretched by
    /// `stretch[i]` ≥ 1 (its acceleration limits divided by `stretch[i]`, its jerk limits by
    /// `stretch[i]²`: the authors' t_acc and t_jerk times `stretch[i]`; the velocity limits
    /// stay). This is the time scaling of a segment the joints cannot follow
    /// (`scenario::simulate_time_scaled`). `stretch` has one entry per segment.
    pub fn with_stretch(
        waypoints: &[SVector<f64, N>],
        params: &SCurveParams<N>,
        stretch: &[f64],
    ) -> Result<Self, TrajectoryError> {
        if waypoints.len() < 2 {
            return Err(TrajectoryError::TooFewWaypoints);
        }
        if !waypoints.iter().all(|w| w.iter().all(|x| x.is_finite())) {
            return Err(TrajectoryError::NonFiniteWaypoint);
        }
        let n = waypoints.len() - 1;
        if stretch.len() != n || !stretch.iter().all(|f| f.is_finite() && *f >= 1.0) {
            return Err(TrajectoryError::InvalidTime);
        }
        let mut segments = Vec::with_capacity(n);
        let mut start_s = Vec::with_capacity(n);
        let mut t = 0.0;
        for (i, pair) in waypoints.windows(2).enumerate() {
            if i > 0 {
                t += params.dwell_s;
            }
            let seg = Segment::plan_stretched(pair[0], pair[1], params, stretch[i]);
            start_s.push(t);
            t += seg.duration_s();
            segments.push(seg);
        }
        Ok(Self {
            segments,
            start_s,
            duration_s: t,
            waypoints: waypoints.to_vec(),
            params: *params,
            stretch: stretch.to_vec(),
        })
    }

    /// The same waypoints and parameters with other per-segment stretch factors
    /// (see [`with_stretch`](Self::with_stretch)).
    pub fn restretched(&self, stretch: &[f64]) -> Result<Self, TrajectoryError> {
        Self::with_stretch(&self.waypoints, &self.params, stretch)
    }

    /// Stretch factor of each segment (1 = as planned).
    pub fn stretch(&self) -> &[f64] {
        &self.stretch
    }

    /// Total duration (s), from rest at the first waypoint to rest at the last.
    pub fn duration_s(&self) -> f64 {
        self.duration_s
    }

    /// Number of segments (waypoints − 1).
    pub fn num_segments(&self) -> usize {
        self.segments.len()
    }

    /// Duration of segment `i` without the dwell after it (s).
    pub fn segment_duration_s(&self, i: usize) -> Option<f64> {
        self.segments.get(i).map(Segment::duration_s)
    }

    /// Time at which the trajectory arrives (at rest) at waypoint `i` (s).
    pub fn waypoint_arrival_s(&self, i: usize) -> Option<f64> {
        match i {
            0 => Some(0.0),
            _ => Some(self.start_s.get(i - 1)? + self.segments.get(i - 1)?.duration_s()),
        }
    }

    /// Index of the segment active at `t_s` (a dwell belongs to the segment before it).
    fn index_at(&self, t_s: f64) -> usize {
        self.start_s
            .partition_point(|&s| s <= t_s)
            .saturating_sub(1)
    }

    /// Position, velocity and acceleration at `t_s` (clamped to [0, duration]; NaN reads as 0).
    /// Does not allocate.
    pub fn sample(&self, t_s: f64) -> PosVelAcc<N> {
        let t = if t_s > 0.0 { t_s } else { 0.0 };
        let i = self.index_at(t);
        match (self.segments.get(i), self.start_s.get(i)) {
            // Compared in absolute time, as in `waypoint_arrival_s`, so that the arrival sample
            // is the exact waypoint at rest (t − t0 may differ from the duration by rounding).
            (Some(seg), Some(&t0)) if t >= t0 + seg.duration_s() => {
                (seg.end, SVector::zeros(), SVector::zeros())
            }
            (Some(seg), Some(&t0)) => seg.eval(t - t0),
            _ => (SVector::zeros(), SVector::zeros(), SVector::zeros()),
        }
    }

    /// Active segment index and normalised path progress s at `t_s`: segment i spans
    /// s ∈ [i, i + 1]; during a dwell s = i + 1; after the end s = number of segments.
    pub fn segment_at(&self, t_s: f64) -> (usize, f64) {
        let t = if t_s > 0.0 { t_s } else { 0.0 };
        let i = self.index_at(t);
        match (self.segments.get(i), self.start_s.get(i)) {
            (Some(seg), Some(&t0)) => (i, i as f64 + seg.profile.progress(t - t0)),
            _ => (0, 0.0),
        }
    }
}

/// Time-optimal jerk-limited brake of one axis from (p0, v0, a0) to rest, computed in the frame
/// where the braking acceleration is positive (σ = ±1 maps it back).
#[derive(Debug, Clone, Copy, PartialEq)]
struct AxisBrake {
    p0: f64,
    sigma: f64,
    jerk: f64,
    /// Initial velocity and acceleration in the σ frame.
    u0: f64,
    b0: f64,
    /// Peak acceleration in the σ frame (≥ 0).
    b_peak: f64,
    t1_s: f64,
    t2_s: f64,
    t3_s: f64,
    /// (y, u) at the end of phases 1 and 2 and at the end, in the σ frame.
    corners: [[f64; 2]; 3],
}

impl AxisBrake {
    const REST: Self = Self {
        p0: 0.0,
        sigma: 1.0,
        jerk: 0.0,
        u0: 0.0,
        b0: 0.0,
        b_peak: 0.0,
        t1_s: 0.0,
        t2_s: 0.0,
        t3_s: 0.0,
        corners: [[0.0; 2]; 3],
    };

    /// Brake from (p0, v0, a0) with limits a_max, j_max (> 0). Phases: jerk +j to the peak,
    /// hold the peak, jerk −j to zero acceleration at zero velocity (σ frame).
    fn plan(p0: f64, v0: f64, a0: f64, a_max: f64, j_max: f64) -> Self {
        if v0 == 0.0 && a0 == 0.0 {
            return Self { p0, ..Self::REST };
        }
        // Velocity reached if the acceleration were ramped to zero right away.
        let v_stop = v0 + a0 * a0.abs() / (2.0 * j_max);
        // Direction of the braking acceleration; with v_stop = 0 only a0 is ramped to zero.
        let sigma = if v_stop > 0.0 || (v_stop == 0.0 && a0 < 0.0) {
            -1.0
        } else {
            1.0
        };
        let (u0, b0) = (sigma * v0, sigma * a0);
        let need = -u0; // velocity change to realise, ≥ b0|b0|/(2j)
        let (b_peak, t2) = if (2.0 * a_max * a_max - b0 * b0) / (2.0 * j_max) <= need {
            let t2 = (need - (2.0 * a_max * a_max - b0 * b0) / (2.0 * j_max)) / a_max;
            (a_max, t2.max(0.0))
        } else {
            ((j_max * need + 0.5 * b0 * b0).max(0.0).sqrt(), 0.0)
        };
        let t1 = ((b_peak - b0) / j_max).max(0.0);
        let t3 = b_peak / j_max;
        let j = j_max;
        let y1 = u0 * t1 + 0.5 * b0 * t1 * t1 + j * t1.powi(3) / 6.0;
        let u1 = u0 + b0 * t1 + 0.5 * j * t1 * t1;
        let y2 = y1 + u1 * t2 + 0.5 * b_peak * t2 * t2;
        let u2 = u1 + b_peak * t2;
        let y3 = y2 + u2 * t3 + 0.5 * b_peak * t3 * t3 - j * t3.powi(3) / 6.0;
        Self {
            p0,
            sigma,
            jerk: j,
            u0,
            b0,
            b_peak,
            t1_s: t1,
            t2_s: t2,
            t3_s: t3,
            corners: [[y1, u1], [y2, u2], [y3, 0.0]],
        }
    }

    fn duration_s(&self) -> f64 {
        self.t1_s + self.t2_s + self.t3_s
    }

    /// (p, v, a) at time `t` after the brake started (at rest after its end).
    fn eval(&self, t: f64) -> [f64; 3] {
        let j = self.jerk;
        let [c1, c2, c3] = self.corners;
        let [y, u, b] = if t <= 0.0 {
            [0.0, self.u0, self.b0]
        } else if t < self.t1_s {
            [
                self.u0 * t + 0.5 * self.b0 * t * t + j * t.powi(3) / 6.0,
                self.u0 + self.b0 * t + 0.5 * j * t * t,
                self.b0 + j * t,
            ]
        } else if t < self.t1_s + self.t2_s {
            let x = t - self.t1_s;
            [
                c1[0] + c1[1] * x + 0.5 * self.b_peak * x * x,
                c1[1] + self.b_peak * x,
                self.b_peak,
            ]
        } else if t < self.duration_s() {
            let x = t - self.t1_s - self.t2_s;
            [
                c2[0] + c2[1] * x + 0.5 * self.b_peak * x * x - j * x.powi(3) / 6.0,
                c2[1] + self.b_peak * x - 0.5 * j * x * x,
                self.b_peak - j * x,
            ]
        } else {
            [c3[0], 0.0, 0.0]
        };
        [self.p0 + self.sigma * y, self.sigma * u, self.sigma * b]
    }
}

/// What the online generator is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OnlinePhase {
    /// At rest (velocity and acceleration zero).
    Rest,
    /// Following a rest-to-rest segment to the target.
    Moving,
    /// Braking to rest (after [`OnlineSCurve::stop`] or before a new segment).
    Braking,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Mode<const N: usize> {
    Rest,
    Moving {
        segment: Segment<N>,
        t_s: f64,
    },
    Braking {
        axes: [AxisBrake; N],
        duration_s: f64,
        t_s: f64,
    },
}

/// Online S-curve generator for a stream of sparse targets. Holds the current (pos, vel, acc);
/// [`set_target`](Self::set_target) plans a move, [`step`](Self::step) advances it,
/// [`stop`](Self::stop) brakes to rest. Nothing allocates; every call does bounded work.
#[derive(Debug, Clone, PartialEq)]
pub struct OnlineSCurve<const N: usize> {
    params: SCurveParams<N>,
    pos: SVector<f64, N>,
    vel: SVector<f64, N>,
    acc: SVector<f64, N>,
    mode: Mode<N>,
    /// Target to move to once the current brake has ended.
    pending: Option<SVector<f64, N>>,
}

impl<const N: usize> OnlineSCurve<N> {
    /// A generator at rest at `initial_pos` (finite).
    pub fn new(
        initial_pos: SVector<f64, N>,
        params: &SCurveParams<N>,
    ) -> Result<Self, TrajectoryError> {
        if !initial_pos.iter().all(|x| x.is_finite()) {
            return Err(TrajectoryError::NonFiniteWaypoint);
        }
        Ok(Self {
            params: *params,
            pos: initial_pos,
            vel: SVector::zeros(),
            acc: SVector::zeros(),
            mode: Mode::Rest,
            pending: None,
        })
    }

    /// New target. At rest, the rest-to-rest segment to it starts at the next step. While
    /// moving to a different target, every axis first brakes to rest and the segment to the
    /// newest target starts from there; while braking, the target just replaces the pending one.
    ///
    /// Why this stays inside the limits: a segment scales one profile whose velocity, when its
    /// acceleration a is ramped to zero with the segment's jerk J_k ≤ j_max,k, never exceeds the
    /// planned cruise velocity; ramping it with j_max,k instead reaches even less, so the brake's
    /// peak speed |v + a|a|/(2 j_max,k)| stays ≤ v_max,k, and its acceleration peak is capped at
    /// a_max,k by construction.
    pub fn set_target(&mut self, target: SVector<f64, N>) -> Result<(), TrajectoryError> {
        if !target.iter().all(|x| x.is_finite()) {
            return Err(TrajectoryError::NonFiniteWaypoint);
        }
        match self.mode {
            Mode::Rest => self.start_segment(target),
            Mode::Moving { segment, .. } => {
                if segment.end != target {
                    self.pending = Some(target);
                    self.start_brake();
                }
            }
            Mode::Braking { .. } => self.pending = Some(target),
        }
        Ok(())
    }

    /// Controlled stop: every axis brakes to rest within its acceleration and jerk limits; any
    /// target is dropped. At rest this does nothing.
    pub fn stop(&mut self) {
        self.pending = None;
        if let Mode::Moving { .. } = self.mode {
            self.start_brake();
        }
    }

    /// Advances by `dt_s` (a non-finite or non-positive step does not advance) and returns the
    /// new (pos, vel, acc).
    pub fn step(&mut self, dt_s: f64) -> PosVelAcc<N> {
        let mut remaining = if dt_s.is_finite() && dt_s > 0.0 {
            dt_s
        } else {
            0.0
        };
        // At most: end a brake, start the pending segment, end that segment.
        for _ in 0..3 {
            if remaining <= 0.0 {
                break;
            }
            match self.mode {
                Mode::Rest => break,
                Mode::Moving { segment, t_s } => {
                    let t = t_s + remaining;
                    if t < segment.duration_s() {
                        (self.pos, self.vel, self.acc) = segment.eval(t);
                        self.mode = Mode::Moving { segment, t_s: t };
                        remaining = 0.0;
                    } else {
                        remaining = t - segment.duration_s();
                        self.set_rest(segment.end);
                    }
                }
                Mode::Braking {
                    axes,
                    duration_s,
                    t_s,
                } => {
                    let t = (t_s + remaining).min(duration_s);
                    remaining -= t - t_s;
                    for (k, brake) in axes.iter().enumerate() {
                        let [p, v, a] = brake.eval(t);
                        self.pos[k] = p;
                        self.vel[k] = v;
                        self.acc[k] = a;
                    }
                    if t < duration_s {
                        self.mode = Mode::Braking {
                            axes,
                            duration_s,
                            t_s: t,
                        };
                        remaining = 0.0;
                    } else {
                        let pos = self.pos;
                        self.set_rest(pos);
                        if let Some(target) = self.pending.take() {
                            self.start_segment(target);
                        }
                    }
                }
            }
        }
        self.state()
    }

    /// Current (pos, vel, acc).
    pub fn state(&self) -> PosVelAcc<N> {
        (self.pos, self.vel, self.acc)
    }

    /// What the generator is doing.
    pub fn phase(&self) -> OnlinePhase {
        match self.mode {
            Mode::Rest => OnlinePhase::Rest,
            Mode::Moving { .. } => OnlinePhase::Moving,
            Mode::Braking { .. } => OnlinePhase::Braking,
        }
    }

    /// The target being moved to or waiting for the brake to end; `None` when idle or stopping.
    pub fn target(&self) -> Option<SVector<f64, N>> {
        match self.mode {
            Mode::Moving { segment, .. } => Some(segment.end),
            _ => self.pending,
        }
    }

    /// The parameters the generator was built with.
    pub fn params(&self) -> &SCurveParams<N> {
        &self.params
    }

    fn set_rest(&mut self, pos: SVector<f64, N>) {
        self.pos = pos;
        self.vel = SVector::zeros();
        self.acc = SVector::zeros();
        self.mode = Mode::Rest;
    }

    fn start_segment(&mut self, target: SVector<f64, N>) {
        let segment = Segment::plan(self.pos, target, &self.params);
        if segment.duration_s() > 0.0 {
            self.mode = Mode::Moving { segment, t_s: 0.0 };
        } else {
            self.set_rest(target);
        }
    }

    fn start_brake(&mut self) {
        let lim = &self.params.limits;
        let mut axes = [AxisBrake::REST; N];
        let mut duration_s = 0.0_f64;
        for (k, brake) in axes.iter_mut().enumerate() {
            *brake = AxisBrake::plan(
                self.pos[k],
                self.vel[k],
                self.acc[k],
                lim.a_max[k],
                lim.j_max[k],
            );
            duration_s = duration_s.max(brake.duration_s());
        }
        self.mode = Mode::Braking {
            axes,
            duration_s,
            t_s: 0.0,
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector6;

    const DT_S: f64 = 1e-3;
    const REL_TOL: f64 = 1e-9;

    /// Table 2 of the paper (mm, deg) with the authors' φz (deg), in SI.
    fn table2_waypoints() -> Vec<Vector6<f64>> {
        let raw: [[f64; 6]; 8] = [
            [-50.0, 40.0, 700.0, 45.0, 0.0, 0.0],
            [200.0, 40.0, 700.0, 45.0, 0.0, 0.0],
            [200.0, 40.0, 700.0, 0.0, -45.0, -90.0],
            [200.0, -160.0, 700.0, 0.0, -45.0, -90.0],
            [200.0, -160.0, 700.0, -45.0, 0.0, 180.0],
            [-50.0, -160.0, 700.0, -45.0, 0.0, 180.0],
            [-50.0, -160.0, 700.0, 0.0, 45.0, 90.0],
            [-50.0, 40.0, 700.0, 0.0, 45.0, 90.0],
        ];
        raw.iter()
            .map(|r| {
                Vector6::new(
                    r[0] * 1e-3,
                    r[1] * 1e-3,
                    r[2] * 1e-3,
                    r[3].to_radians(),
                    r[4].to_radians(),
                    r[5].to_radians(),
                )
            })
            .collect()
    }

    /// Sec. 6.2 parameters: 50 mm/s, 10 °/s, T_a = T_j = 10 ms, 1 ms samples.
    fn sec62_params() -> SCurveParams<6> {
        let v = 10f64.to_radians();
        SCurveParams::new(Vector6::new(0.05, 0.05, 0.05, v, v, v), 10e-3, 10e-3, DT_S)
            .expect("valid parameters")
    }

    /// Asserts |vel| ≤ v_max, |acc| ≤ a_max and |Δacc/dt| ≤ j_max (relative tolerance).
    fn assert_within_limits(
        lim: &AxisLimits<6>,
        vel: &Vector6<f64>,
        acc: &Vector6<f64>,
        acc_prev: &Vector6<f64>,
        dt_s: f64,
        t_s: f64,
    ) {
        for k in 0..6 {
            assert!(
                vel[k].abs() <= lim.v_max[k] * (1.0 + REL_TOL),
                "axis {k} velocity {} > {} at t = {t_s}",
                vel[k],
                lim.v_max[k]
            );
            assert!(
                acc[k].abs() <= lim.a_max[k] * (1.0 + REL_TOL),
                "axis {k} acceleration {} > {} at t = {t_s}",
                acc[k],
                lim.a_max[k]
            );
            let jerk = (acc[k] - acc_prev[k]) / dt_s;
            assert!(
                jerk.abs() <= lim.j_max[k] * (1.0 + 1e-6),
                "axis {k} jerk {jerk} > {} at t = {t_s}",
                lim.j_max[k]
            );
        }
    }

    #[test]
    fn table2_duration_is_the_papers_63_1_s() {
        let params = sec62_params().with_dwell_s(DT_S).expect("valid dwell");
        let traj = MultipointSCurve::new(&table2_waypoints(), &params).expect("plans");
        assert_eq!(traj.num_segments(), 7);
        let expected_segments_s = [5.02, 9.02, 4.02, 27.02, 5.02, 9.02, 4.02];
        for (i, &e) in expected_segments_s.iter().enumerate() {
            let d = traj.segment_duration_s(i).expect("segment exists");
            assert!((d - e).abs() < 1e-9, "segment {i}: {d} s, expected {e} s");
        }
        let total = traj.duration_s();
        println!("Table 2 path: duration {total:.6} s");
        assert!((total - 63.146).abs() < 1e-9, "{total}");
        assert!((total - 63.1).abs() <= 0.05, "{total}");
    }

    #[test]
    fn table2_limits_hold_on_every_sample() {
        let params = sec62_params().with_dwell_s(DT_S).expect("valid dwell");
        let lim = *params.limits();
        let traj = MultipointSCurve::new(&table2_waypoints(), &params).expect("plans");
        let n = (traj.duration_s() / DT_S).ceil() as usize + 1;
        let mut acc_prev = Vector6::zeros();
        let (mut v_ratio, mut a_ratio, mut j_ratio) = (0.0_f64, 0.0_f64, 0.0_f64);
        for i in 0..=n {
            let t = i as f64 * DT_S;
            let (_, vel, acc) = traj.sample(t);
            assert_within_limits(&lim, &vel, &acc, &acc_prev, DT_S, t);
            for k in 0..6 {
                v_ratio = v_ratio.max(vel[k].abs() / lim.v_max[k]);
                a_ratio = a_ratio.max(acc[k].abs() / lim.a_max[k]);
                j_ratio = j_ratio.max((acc[k] - acc_prev[k]).abs() / DT_S / lim.j_max[k]);
            }
            acc_prev = acc;
        }
        // The limits are used, not just respected: the leading axis reaches all three.
        assert!(v_ratio > 1.0 - 1e-9 && a_ratio > 1.0 - 1e-9 && j_ratio > 1.0 - 1e-6);
    }

    #[test]
    fn table2_is_continuous_by_finite_differences() {
        let params = sec62_params().with_dwell_s(DT_S).expect("valid dwell");
        let lim = *params.limits();
        let traj = MultipointSCurve::new(&table2_waypoints(), &params).expect("plans");
        // Offset from the sample grid so that the stencils also straddle phase corners.
        let h = 0.25e-3;
        let n = (traj.duration_s() / DT_S) as usize;
        for i in 0..n {
            let t = i as f64 * DT_S + 0.37e-3;
            let (p_m, v_m, a_m) = traj.sample(t - h);
            let (_, v, a) = traj.sample(t);
            let (p_p, v_p, a_p) = traj.sample(t + h);
            for k in 0..6 {
                let fd_v = (p_p[k] - p_m[k]) / (2.0 * h);
                let fd_a = (v_p[k] - v_m[k]) / (2.0 * h);
                // Central differences are exact up to h²·jerk/6 on a cubic, and up to h·jerk
                // where a jerk step lies inside the stencil.
                assert!(
                    (fd_v - v[k]).abs() <= lim.j_max[k] * h * h + 1e-12,
                    "axis {k} at t = {t}: dp/dt {fd_v} vs v {}",
                    v[k]
                );
                assert!(
                    (fd_a - a[k]).abs() <= lim.j_max[k] * h + 1e-9,
                    "axis {k} at t = {t}: dv/dt {fd_a} vs a {}",
                    a[k]
                );
                assert!((a_p[k] - a_m[k]).abs() <= 2.0 * h * lim.j_max[k] * (1.0 + 1e-6));
            }
        }
    }

    #[test]
    fn table2_rests_exactly_at_every_waypoint() {
        let params = sec62_params().with_dwell_s(DT_S).expect("valid dwell");
        let wps = table2_waypoints();
        let traj = MultipointSCurve::new(&wps, &params).expect("plans");
        for (i, w) in wps.iter().enumerate() {
            let t = traj.waypoint_arrival_s(i).expect("waypoint exists");
            // At rest from arrival to the end of the dwell (none before the first segment).
            let times = if i == 0 {
                [0.0, -1.0, 0.0]
            } else if i + 1 < wps.len() {
                [t, t + 0.5 * DT_S, t + DT_S]
            } else {
                [t, t + 1.0, t]
            };
            for ts in times {
                let (p, v, a) = traj.sample(ts);
                assert_eq!(p, *w, "waypoint {i} at t = {ts}");
                assert_eq!(v, Vector6::zeros());
                assert_eq!(a, Vector6::zeros());
            }
            let (seg, s) = traj.segment_at(t);
            assert_eq!(s, i as f64, "progress at waypoint {i} (segment {seg})");
        }
        assert_eq!(traj.sample(-1.0).0, wps[0]);
        assert_eq!(traj.sample(f64::NAN).0, wps[0]);
        assert_eq!(traj.segment_at(1e9), (6, 7.0));
    }

    #[test]
    fn segment_progress_is_monotonic_and_on_the_straight_line() {
        let params = sec62_params();
        let wps = table2_waypoints();
        let traj = MultipointSCurve::new(&wps, &params).expect("plans");
        let mut s_prev = 0.0;
        let n = (traj.duration_s() / DT_S) as usize;
        for i in 0..=n {
            let t = i as f64 * DT_S;
            let (seg, s) = traj.segment_at(t);
            assert!(s >= s_prev && s <= (seg + 1) as f64 && s >= seg as f64);
            s_prev = s;
            let (p, _, _) = traj.sample(t);
            let u = s - seg as f64;
            let expected = wps[seg] + (wps[seg + 1] - wps[seg]) * u;
            assert!((p - expected).norm() < 1e-12, "off the line at t = {t}");
        }
    }

    #[test]
    fn short_moves_and_bad_inputs() {
        let params = sec62_params();
        let lim = *params.limits();
        let a = Vector6::zeros();
        // Too short to reach the cruise velocity or even the acceleration limit.
        for d in [1e-7, 1e-5, 1e-4, 1e-3] {
            let b = Vector6::new(d, -0.5 * d, 0.0, 0.0, 0.0, 0.0);
            let traj = MultipointSCurve::new(&[a, b], &params).expect("plans");
            let mut acc_prev = Vector6::zeros();
            let n = (traj.duration_s() / DT_S).round() as usize;
            for i in 0..=n {
                let (_, v, acc) = traj.sample(i as f64 * DT_S);
                assert_within_limits(&lim, &v, &acc, &acc_prev, DT_S, i as f64 * DT_S);
                acc_prev = acc;
            }
            assert_eq!(traj.sample(traj.duration_s()).0, b);
        }
        // Repeated waypoint: zero-length segment.
        let traj = MultipointSCurve::new(&[a, a], &params).expect("plans");
        assert_eq!(traj.duration_s(), 0.0);
        assert_eq!(traj.sample(0.0).0, a);
        assert_eq!(
            MultipointSCurve::new(&[a], &params),
            Err(TrajectoryError::TooFewWaypoints)
        );
        let mut bad = a;
        bad[3] = f64::NAN;
        assert_eq!(
            MultipointSCurve::new(&[a, bad], &params).map(|t| t.duration_s()),
            Err(TrajectoryError::NonFiniteWaypoint)
        );
        assert_eq!(
            SCurveParams::new(Vector6::repeat(1.0), 0.0, 0.01, DT_S),
            Err(TrajectoryError::InvalidTime)
        );
        assert_eq!(
            SCurveParams::new(Vector6::repeat(-1.0), 0.01, 0.01, DT_S),
            Err(TrajectoryError::InvalidLimit)
        );
        assert_eq!(TrajectoryError::InvalidLimit.code(), 3);
    }

    /// Runs the online generator for `n` steps and checks limits and consistency of every step.
    fn run_checked(otg: &mut OnlineSCurve<6>, n: usize, dt_s: f64) {
        let lim = *otg.params().limits();
        let (mut p0, mut v0, mut a0) = otg.state();
        for _ in 0..n {
            let (p1, v1, a1) = otg.step(dt_s);
            assert_within_limits(&lim, &v1, &a1, &a0, dt_s, f64::NAN);
            for k in 0..6 {
                // Exact for a cubic piece; a corner inside the step costs O(jerk·dt³).
                let hermite = p1[k] - p0[k] - 0.5 * dt_s * (v0[k] + v1[k])
                    + dt_s * dt_s * (a1[k] - a0[k]) / 12.0;
                assert!(
                    hermite.abs() <= lim.j_max[k] * dt_s.powi(3) + 1e-13,
                    "{hermite}"
                );
                let trap = v1[k] - v0[k] - 0.5 * dt_s * (a0[k] + a1[k]);
                assert!(trap.abs() <= lim.j_max[k] * dt_s * dt_s + 1e-12, "{trap}");
            }
            (p0, v0, a0) = (p1, v1, a1);
        }
    }

    #[test]
    fn online_from_rest_reproduces_the_offline_segment() {
        let params = sec62_params();
        let wps = table2_waypoints();
        let offline = MultipointSCurve::new(&wps[1..3], &params).expect("plans");
        let mut online = OnlineSCurve::new(wps[1], &params).expect("valid start");
        online.set_target(wps[2]).expect("finite target");
        assert_eq!(online.phase(), OnlinePhase::Moving);
        let n = (offline.duration_s() / DT_S).round() as usize;
        for i in 1..=n + 5 {
            let (p, v, a) = online.step(DT_S);
            let (po, vo, ao) = offline.sample(i as f64 * DT_S);
            assert!((p - po).norm() < 1e-9 && (v - vo).norm() < 1e-9 && (a - ao).norm() < 1e-6);
        }
        assert_eq!(online.phase(), OnlinePhase::Rest);
        assert_eq!(online.state(), (wps[2], Vector6::zeros(), Vector6::zeros()));
    }

    #[test]
    fn online_retargeted_mid_motion_stays_within_limits_and_arrives() {
        let params = sec62_params();
        let wps = table2_waypoints();
        let mut otg = OnlineSCurve::new(wps[0], &params).expect("valid start");
        // Deterministic pseudo-random targets and retarget intervals (LCG).
        let mut seed: u64 = 0x2545_f491_4f6c_dd1d;
        let mut next = || {
            seed = seed
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut saw_braking = false;
        for _ in 0..60 {
            let w = &wps[(next() * 8.0) as usize % 8];
            let jitter = Vector6::from_fn(|k, _| (next() - 0.5) * if k < 3 { 0.02 } else { 0.2 });
            otg.set_target(w + jitter).expect("finite target");
            // 1 ms to 2.5 s: hits the jerk, acceleration, cruise and braking phases.
            let steps = 1 + (next() * next() * 2500.0) as usize;
            run_checked(&mut otg, steps, DT_S);
            saw_braking |= otg.phase() == OnlinePhase::Braking;
        }
        assert!(saw_braking, "the test never retargeted during a brake");
        let last = wps[3];
        otg.set_target(last).expect("finite target");
        run_checked(&mut otg, 40_000, DT_S);
        assert_eq!(otg.phase(), OnlinePhase::Rest);
        assert_eq!(otg.state(), (last, Vector6::zeros(), Vector6::zeros()));
        // Irregular step sizes are handled the same way.
        otg.set_target(wps[4]).expect("finite target");
        for i in 0..30_000 {
            run_checked(&mut otg, 1, if i % 3 == 0 { 0.3e-3 } else { 1.7e-3 });
        }
        assert_eq!(otg.state().0, wps[4]);
    }

    #[test]
    fn online_stop_comes_to_rest_within_limits() {
        let params = sec62_params();
        let lim = *params.limits();
        let wps = table2_waypoints();
        // Stop during the jerk phase, the acceleration ramp, the cruise and the deceleration.
        for stop_after in [3, 10, 15, 2000, 5005, 5015] {
            let mut otg = OnlineSCurve::new(wps[0], &params).expect("valid start");
            otg.set_target(wps[1]).expect("finite target");
            run_checked(&mut otg, stop_after, DT_S);
            let (p_stop, v_stop, _) = otg.state();
            otg.stop();
            assert_eq!(otg.target(), None);
            let mut steps = 0;
            while otg.phase() != OnlinePhase::Rest {
                run_checked(&mut otg, 1, DT_S);
                steps += 1;
                assert!(
                    steps <= 31,
                    "brake longer than T_a + 2 T_j after {stop_after} steps"
                );
            }
            let (p, v, a) = otg.state();
            assert_eq!((v, a), (Vector6::zeros(), Vector6::zeros()));
            for k in 0..6 {
                // Braking distance ≤ v_max·(T_a + 2 T_j): the speed never exceeds v_max.
                assert!((p[k] - p_stop[k]).abs() <= lim.v_max[k] * 30e-3 + 1e-12);
                assert!((p[k] - p_stop[k]) * v_stop[k] >= 0.0, "moved backwards");
            }
            run_checked(&mut otg, 100, DT_S);
            assert_eq!(otg.state().0, p, "moved after the stop");
        }
        let mut otg = OnlineSCurve::new(wps[0], &params).expect("valid start");
        otg.stop();
        assert_eq!(otg.step(DT_S).0, wps[0]);
        let mut bad = wps[1];
        bad[0] = f64::INFINITY;
        assert_eq!(otg.set_target(bad), Err(TrajectoryError::NonFiniteWaypoint));
        assert_eq!(otg.phase(), OnlinePhase::Rest);
    }
}
