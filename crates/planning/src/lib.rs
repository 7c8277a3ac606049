//! motiongen-planning: the global plan of a path job (DESIGN.md §8, issue 10 item 1) — for a
//! pointing-task path in the scenario's `multipoint` form, one time-parametrised plan: the task
//! trajectory y(t) (the scenario's jerk-limited S-curve timing, segments stretched where the
//! joints cannot follow) and a C² reference φz*(t) found by a global search over the
//! performance map, checked sample by sample against every joint's q, q̇ and q̈ limit.
//!
//! **Cold code.** It allocates (the map, the DP tables, every sample of the plan), starts
//! scoped threads and reads the clock to report its planning time. It never runs on the
//! real-time loop thread: a daemon calls it from a non-real-time thread and hands the finished
//! [`Plan`] to the loop. No I/O.
//!
//! # Pipeline ([`plan`])
//! 1. **Columns.** `columns` path samples, equally spaced in time on the unstretched timing
//!    (the map of Fig. 5 / `motiongen map`: 1062), plus every waypoint s = k; kept fixed in s
//!    (the map depends on the geometry only, y(s) is the straight line of segment ⌊s⌋). On a
//!    short path fewer: the time between columns is at least [`MIN_REACH_ROWS`] φz steps at
//!    ω_max, so that the DP's rate bound ⌊ω_max·Δt/step⌋ allows a move of a row or two per
//!    column (with 1062 columns on the 14 s of segments 0–1 it was 0 rows: φz could never
//!    leave a fixed start's row, max h 2.5·10⁶ from 45°). If the plan on fewer columns leaves a
//!    limit, the dense grid is planned too and the better plan returned ([`plan`]).
//! 2. **Map** ([`grid`]): h = cond(J_x⁻¹) at every column × φz row (`phi_step_deg`, a full
//!    turn centred on the fixed start φz, or [−180°, 180°] for a free start); cells with a joint
//!    (passive joints included, where they have limits) outside its position limit, or with a
//!    universal/spherical joint within `passive_margin_deg` of its singular configuration,
//!    excluded. Then per cell the φ̇z interval that keeps every |q̇| within `rate_margin` of its
//!    limit at the column's task velocity ([`grid::rate_bounds`]).
//! 3. **DP** ([`dp`]): minimax-then-integral over the cells, suffix-wise, with the φz rate
//!    bound |Δφz| ≤ ω_max·Δt between columns under the current timing and the cells' rate
//!    intervals.
//! 4. **Smoothing** ([`smooth`]): binomial smoothing inside a tube of cells no worse than the
//!    DP path nearby, then a C² quintic Hermite φz*(t) through the column times, at rest at
//!    both ends. From the second round on, columns whose DP path and tube did not change
//!    nearby keep the last round's values ([`smooth::keep_unchanged`]).
//! 5. **Check** ([`verify`]): every 1 ms sample, q, q̇, q̈ of all 36 joints against their limits;
//!    a sample whose inputs (timing and φz*) did not change since the last round is taken
//!    over from it ([`verify::check_all_reusing`]). A round first checks sparsely — every
//!    sample of the segments' ramp windows, every `sparse_stride`-th elsewhere
//!    ([`verify::Sparse`]); if that finds violations that change the plan (step 6), the next
//!    round starts from it; otherwise, and in the last round, the round is checked in full
//!    (taking over what the sparse check evaluated). A returned plan always had a full check.
//! 6. **Joint decision.** Every sample above `limit_margin` of a q̇ or q̈ limit is classified:
//!    inside an acceleration phase of its segment and not velocity-bound → the segment's
//!    acceleration and jerk phases are stretched (`MultipointSCurve::with_stretch`, the scaling
//!    `simulate_time_scaled` uses) by the worst ratio / margin; otherwise (cruise, or q̇ / the
//!    velocity-product term too large, which no stretching of the ramps changes) → the cells
//!    around (s, φz*) there are excluded. The column times change with the stretch, so steps
//!    3–5 are redone for the new timing (the map and the rate intervals are reused; so are the
//!    samples before the first newly stretched segment where φz* did not change there). At
//!    most `max_rounds` rounds; the
//!    best round (fewest violations, then lowest max h) is returned with its honest counts.
//!
//! # Bounds (DESIGN.md §9 "Bounded requests")
//! Two options bound every call: [`PlanOptions::max_samples`] (the plan's samples, and so its
//! memory: 184 bytes each, up to four copies while planning) is checked on the unstretched
//! timing before anything is computed and on every round's timing before its check allocates
//! the samples ([`PlanError::TooManySamples`]); [`PlanOptions::max_planning_time_s`] is a
//! [`Deadline`] that the map, the rate intervals and the sample checks look at before each
//! block they take, and every round at its start ([`PlanError::TimeLimit`]). The defaults
//! bound neither; the daemon's job planner sets both.
//!
//! # Measured on the Sec. 6.2 milling path (10 ms acceleration/jerk times)
//! 0 samples outside a limit; max h 344 (free start and every Table 3 start), s ∈ [1, 2] 312,
//! s ∈ [5, 6] 344 (the local settings: 315 and 546); 63.24 s instead of 63.146 s. The map's
//! corridors below 150 (and ≤ 225 on s ∈ [2, 7] from the Table 3 starts) exist, but following
//! them needs passive-joint rates above 45 °/s in the cruise phases (test
//! `the_map_corridor_below_150_breaks_the_passive_velocity_limits`).

pub mod dp;
pub mod grid;
pub mod model;
pub mod smooth;
pub mod turn;
pub mod verify;

pub use model::{continue_joints, PlanModel, SeedMap};
use motiongen_control::scenario::{ScenarioFile, TaskSpec};
use motiongen_control::trajectory::{MultipointSCurve, SCurveParams};
use motiongen_kinematics::hexapod::HexapodModel;
use nalgebra::{SVector, Vector5, Vector6};
use std::f64::consts::PI;

const DEG: f64 = PI / 180.0;

/// Rows the DP's rate bound must allow per column step on the unstretched timing
/// (ω_max·Δt ≥ `MIN_REACH_ROWS`·step): the column count is reduced on short paths to keep it.
/// With ⌊ω_max·Δt/step⌋ = 0 no transition changes the row and the plan keeps φz constant
/// (from a fixed start: into whatever singularity lies on that row); with 1 the grid path can
/// only stand still or move at the full ω_max, which the per-cell rate intervals often refuse.
/// 2 is what the 1062 columns give on the whole Sec. 6.2 milling path (2.02).
pub const MIN_REACH_ROWS: f64 = 2.0;

/// Columns beyond the binomial smoothing's reach (its passes) within which a change of the DP
/// path or the tube makes a round re-smooth a column (`smooth::keep_unchanged`). On the
/// milling path a column kept this way differs from the full re-smoothing by ≤ 5·10⁻¹² rad
/// (measured per round; 2·10⁻¹⁵ with 100 columns, 2·10⁻⁹ with 20).
pub const SMOOTH_REUSE_COLS: usize = 40;

/// Why a plan could not be made. Small, `Copy`, with a stable numeric code.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u16)]
pub enum PlanError {
    /// The path has no waypoints.
    EmptyPath = 1,
    /// The path has one waypoint only (at least two are needed).
    TooFewWaypoints = 2,
    /// A waypoint (or φz hint) is NaN or infinite.
    NonFiniteWaypoint = 3,
    /// The φz hints (segment timing) are not one per waypoint.
    HintsMismatch = 4,
    /// A velocity limit, acceleration/jerk time or sample time is not finite and positive.
    InvalidLimits = 5,
    /// The fixed start φz is NaN or infinite.
    NonFiniteStart = 6,
    /// At some waypoint no φz puts every joint inside its position limits (or the pose is in
    /// the Cardan gimbal lock).
    UnreachableWaypoint = 7,
    /// The fixed start φz puts a joint outside its position limits at the first waypoint.
    StartInfeasible = 8,
    /// No φz path through the map avoids every excluded cell under the rate bound.
    NoFeasiblePath = 9,
    /// A planner option is out of range.
    InvalidOptions = 10,
    /// The scenario's task is not a multipoint path.
    NotMultipoint = 11,
    /// A robot whose IK needs a seed (an arm) was planned without the joints at the path's
    /// first pose, or those joints are not finite or do not solve that pose.
    NoStartJoints = 12,
    /// The plan would hold more samples than `PlanOptions::max_samples` (its duration at the
    /// sample time): refused before they are allocated.
    TooManySamples = 13,
    /// Planning took longer than `PlanOptions::max_planning_time_s` (checked inside the map,
    /// the rate intervals, every round and the sample checks): no plan.
    TimeLimit = 14,
}

impl PlanError {
    /// Stable numeric code.
    pub const fn code(self) -> u16 {
        self as u16
    }
    /// One-line description.
    pub const fn describe(self) -> &'static str {
        match self {
            Self::EmptyPath => "the path has no waypoints",
            Self::TooFewWaypoints => "the path needs at least two waypoints",
            Self::NonFiniteWaypoint => "a waypoint or phi_z hint is not finite",
            Self::HintsMismatch => "phi_z hints must be one per waypoint",
            Self::InvalidLimits => "velocity limits, t_acc, t_jerk and dt must be finite and > 0",
            Self::NonFiniteStart => "the start phi_z is not finite",
            Self::UnreachableWaypoint => "a waypoint is unreachable at every phi_z",
            Self::StartInfeasible => {
                "the start phi_z is outside the joint limits at the first waypoint"
            }
            Self::NoFeasiblePath => "no phi_z path avoids the joint limits under the rate bound",
            Self::InvalidOptions => "a planner option is out of range",
            Self::NotMultipoint => "the scenario task is not a multipoint path",
            Self::NoStartJoints => "the robot's joints at the path's first pose are not known",
            Self::TooManySamples => "the plan would exceed the largest number of samples",
            Self::TimeLimit => "planning took longer than its time limit",
        }
    }
}

impl core::fmt::Display for PlanError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.describe())
    }
}

impl std::error::Error for PlanError {}

/// When planning must give up ([`PlanOptions::max_planning_time_s`] after its start), or
/// never. `Copy`, shared by the planner's worker threads: each checks it before it takes the
/// next block of map columns, rate-interval columns or check samples, so an exceeded limit
/// ends planning within one block's time (a few ms).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Deadline(Option<std::time::Instant>);

impl Deadline {
    /// No deadline.
    pub const NONE: Self = Self(None);

    /// `limit_s` from now (+∞, or a limit beyond what `Instant` holds: none).
    pub fn after_s(limit_s: f64) -> Self {
        let now = std::time::Instant::now();
        Self(
            std::time::Duration::try_from_secs_f64(limit_s)
                .ok()
                .and_then(|d| now.checked_add(d)),
        )
    }

    /// Whether it has passed.
    #[inline]
    pub fn passed(&self) -> bool {
        self.0.is_some_and(|t| std::time::Instant::now() >= t)
    }

    /// `Err(TimeLimit)` once it has passed.
    #[inline]
    pub fn check(&self) -> Result<(), PlanError> {
        if self.passed() {
            Err(PlanError::TimeLimit)
        } else {
            Ok(())
        }
    }
}

/// A pointing-task path in the scenario's `multipoint` form, SI units.
#[derive(Clone, Debug, PartialEq)]
pub struct PathSpec {
    /// Waypoints y = (r_m, φx_rad, φy_rad).
    pub waypoints: Vec<Vector5<f64>>,
    /// φz per waypoint, rad: only the segment durations (the authors' generator synchronises
    /// all six axes, φz included); the planner's φz is its own.
    pub phi_z_hints_rad: Vec<f64>,
    /// Translational velocity limit, m/s.
    pub v_max_m_s: f64,
    /// Rotational velocity limit, rad/s.
    pub v_max_rad_s: f64,
    /// Acceleration time, s.
    pub t_acc_s: f64,
    /// Jerk time, s.
    pub t_jerk_s: f64,
    /// Sample time, s (also the rest at every intermediate waypoint).
    pub dt_s: f64,
}

impl PathSpec {
    /// The path of a scenario with a `multipoint` task.
    pub fn from_scenario(s: &ScenarioFile) -> Result<Self, PlanError> {
        match &s.task {
            TaskSpec::Multipoint {
                waypoints_mm_deg,
                phi_z_waypoints_deg,
                v_max_mm_s,
                v_max_deg_s,
                t_acc_s,
                t_jerk_s,
                ..
            } => Ok(Self {
                waypoints: waypoints_mm_deg
                    .iter()
                    .map(motiongen_control::scenario::y_from_mm_deg)
                    .collect(),
                phi_z_hints_rad: phi_z_waypoints_deg.iter().map(|d| d * DEG).collect(),
                v_max_m_s: v_max_mm_s * 1e-3,
                v_max_rad_s: v_max_deg_s * DEG,
                t_acc_s: *t_acc_s,
                t_jerk_s: *t_jerk_s,
                dt_s: s.dt_s,
            }),
            TaskSpec::Static { .. } => Err(PlanError::NotMultipoint),
        }
    }

    /// Validate the path's numbers (not its reachability).
    pub fn validate(&self) -> Result<(), PlanError> {
        match self.waypoints.len() {
            0 => return Err(PlanError::EmptyPath),
            1 => return Err(PlanError::TooFewWaypoints),
            _ => {}
        }
        if self.phi_z_hints_rad.len() != self.waypoints.len() {
            return Err(PlanError::HintsMismatch);
        }
        let finite = self
            .waypoints
            .iter()
            .all(|w| w.iter().all(|v| v.is_finite()))
            && self.phi_z_hints_rad.iter().all(|v| v.is_finite());
        if !finite {
            return Err(PlanError::NonFiniteWaypoint);
        }
        let pos = |v: f64| v.is_finite() && v > 0.0;
        if !(pos(self.v_max_m_s)
            && pos(self.v_max_rad_s)
            && pos(self.t_acc_s)
            && pos(self.t_jerk_s)
            && pos(self.dt_s)
            && self.dt_s < 1.0)
        {
            return Err(PlanError::InvalidLimits);
        }
        Ok(())
    }

    /// The S-curve timing with per-segment stretch factors (≥ 1).
    pub fn timing(&self, stretch: &[f64]) -> Result<MultipointSCurve<6>, PlanError> {
        let pts: Vec<SVector<f64, 6>> = self
            .waypoints
            .iter()
            .zip(&self.phi_z_hints_rad)
            .map(|(y, pz)| SVector::<f64, 6>::new(y[0], y[1], y[2], y[3], y[4], *pz))
            .collect();
        let (v, w) = (self.v_max_m_s, self.v_max_rad_s);
        let vmax = SVector::<f64, 6>::new(v, v, v, w, w, w);
        let params = SCurveParams::new(vmax, self.t_acc_s, self.t_jerk_s, self.dt_s)
            .and_then(|p| p.with_dwell_s(self.dt_s))
            .map_err(|_| PlanError::InvalidLimits)?;
        MultipointSCurve::with_stretch(&pts, &params, stretch).map_err(|_| PlanError::InvalidLimits)
    }
}

/// Planner settings (defaults: [`PlanOptions::default`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlanOptions {
    /// Path columns of the map (plus one per waypoint), equally spaced in time: at most this
    /// many; fewer where the path is so short that the time between columns would be less
    /// than [`MIN_REACH_ROWS`] φz steps at `max_phi_rate_deg_s`.
    pub columns: usize,
    /// φz grid step, deg.
    pub phi_step_deg: f64,
    /// φz rate bound of the DP transitions ω_max, deg/s (|Δφz| ≤ ω_max·Δt per column step).
    pub max_phi_rate_deg_s: f64,
    /// Standard deviation of the smoothing (time), s.
    pub smoothing_sigma_s: f64,
    /// Margin of the passive joints to their singular configurations, deg: cells where a
    /// universal joint's q2 or a spherical joint's q5 is within it of 0° or 180° are excluded
    /// (their rates grow as 1/sin; see `grid::CellEvaluator::with_passive_margin`).
    pub passive_margin_deg: f64,
    /// Relative slack of the smoothing tube's h cap (0.02: cells up to 2 % above the DP path's
    /// local values may be used).
    pub tube_slack: f64,
    /// Half-width of an acceleration phase window, in units of (t_acc + t_jerk)·stretch from
    /// each end of a segment: a violation inside it is cured by stretching.
    pub ramp_window: f64,
    /// Rows excluded on each side of φz* around a violation the stretch cannot cure.
    pub exclusion_rows: usize,
    /// Stride (columns and rows) of the per-cell φz-rate intervals from the joint velocity
    /// limits (0 = not used: only the constant rate bound).
    pub rate_stride: usize,
    /// Fraction of the q̇ limits the rate intervals allow (below `limit_margin`: the smoothed
    /// φz* and the grid's rate resolution deviate from the DP's rates).
    pub rate_margin: f64,
    /// Iterations of the curvature fairing inside the tube (0 = none).
    pub fairing_iterations: usize,
    /// Largest distance of the smoothed φz from the DP path, deg.
    pub max_deviation_deg: f64,
    /// Fraction of the q̇ and q̈ limits a segment may use before it is stretched.
    pub limit_margin: f64,
    /// Most planning rounds (DP, smoothing, check, stretch).
    pub max_rounds: usize,
    /// Stride of the sparse check of a round outside the segments' ramp windows
    /// ([`verify::Sparse`]; 1: every round checks every sample). A round is returned only
    /// after a full check.
    pub sparse_stride: usize,
    /// Largest stretch factor of a segment.
    pub max_stretch: f64,
    /// Threads for the map and the check.
    pub threads: usize,
    /// Most samples a plan may hold (its duration / dt + 2): a path whose timing needs more
    /// — unstretched before anything is planned, or stretched in a later round — is refused
    /// ([`PlanError::TooManySamples`]) before its samples are allocated. Each sample is
    /// `size_of::<PlanSample>()` = 184 bytes; planning holds up to four copies of them.
    pub max_samples: usize,
    /// Longest planning time, s (+∞: no limit): checked inside the planner's loops
    /// ([`Deadline`]); beyond it planning ends with [`PlanError::TimeLimit`].
    pub max_planning_time_s: f64,
}

impl Default for PlanOptions {
    /// 1062 columns × 1° (the map of Fig. 5), ω_max = 34 °/s (2 rows per column on the Sec. 6.2
    /// path), per-cell rate intervals at 90 % of the q̇ limits on every 3rd row, passive-joint
    /// margin 5°, σ = 0.3 s, 2000 fairing iterations, ≤ 5° from the DP path, tube slack 2 %,
    /// 98 % of the joint limits, ramp window 2·(t_acc + t_jerk), ±2 rows excluded around an
    /// incurable violation, ≤ 12 rounds, sparse checks at every 16th sample outside the ramps,
    /// stretch ≤ 8, all available cores, no limit on samples or planning time. (Measured on the
    /// Sec. 6.2 path: see the crate README figures in the integration test output.)
    fn default() -> Self {
        Self {
            columns: 1062,
            phi_step_deg: 1.0,
            max_phi_rate_deg_s: 34.0,
            smoothing_sigma_s: 0.3,
            passive_margin_deg: 5.0,
            tube_slack: 0.02,
            fairing_iterations: 2000,
            ramp_window: 2.0,
            rate_stride: 3,
            rate_margin: 0.9,
            exclusion_rows: 2,
            max_deviation_deg: 5.0,
            limit_margin: 0.98,
            max_rounds: 12,
            sparse_stride: 16,
            max_stretch: motiongen_control::scenario::TIME_SCALING_MAX_STRETCH,
            threads: std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(2),
            max_samples: usize::MAX,
            max_planning_time_s: f64::INFINITY,
        }
    }
}

impl PlanOptions {
    /// Check every option's range.
    pub fn validate(&self) -> Result<(), PlanError> {
        let ok = self.columns >= 2
            && self.columns <= 100_000
            && self.phi_step_deg.is_finite()
            && self.phi_step_deg >= 0.01
            && self.phi_step_deg <= 90.0
            && self.max_phi_rate_deg_s.is_finite()
            && self.max_phi_rate_deg_s > 0.0
            && self.smoothing_sigma_s.is_finite()
            && self.smoothing_sigma_s >= 0.0
            && self.max_deviation_deg.is_finite()
            && self.max_deviation_deg >= 0.0
            && self.passive_margin_deg.is_finite()
            && (0.0..90.0).contains(&self.passive_margin_deg)
            && self.tube_slack.is_finite()
            && self.tube_slack >= 0.0
            && self.rate_margin > 0.0
            && self.rate_margin <= 1.0
            && self.ramp_window.is_finite()
            && self.ramp_window >= 0.0
            && self.limit_margin > 0.0
            && self.limit_margin <= 1.0
            && self.max_rounds >= 1
            && self.sparse_stride >= 1
            && self.max_stretch.is_finite()
            && self.max_stretch >= 1.0
            && self.threads >= 1
            && self.max_samples >= 2
            && self.max_planning_time_s > 0.0;
        if ok {
            Ok(())
        } else {
            Err(PlanError::InvalidOptions)
        }
    }
}

/// One 1 ms sample of a plan (SI units).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlanSample {
    /// Time, s.
    pub t_s: f64,
    /// Path coordinate: waypoint index + fraction of the segment (as `motiongen simulate`).
    pub s: f64,
    /// Task coordinates y (m, rad).
    pub y: [f64; 5],
    /// ẏ.
    pub yd: [f64; 5],
    /// ÿ.
    pub ydd: [f64; 5],
    /// φz*, rad.
    pub phi_z: f64,
    /// φ̇z*, rad/s.
    pub phi_z_d: f64,
    /// φ̈z*, rad/s².
    pub phi_z_dd: f64,
    /// h = cond(J_x⁻¹) at (y, φz*) (+∞ without an IK solution).
    pub cond: f64,
    /// Max over all joints of |q̇|/q̇_max and |q̈|/q̈_max (+∞: a position limit or no IK).
    pub limit_ratio: f64,
    /// Its velocity part: max of |q̇|/q̇_max and |J̃̇x⁻¹ẋ|/q̈_max (unchanged by stretching the
    /// acceleration phases).
    pub vel_ratio: f64,
}

impl PlanSample {
    /// The task part as the controller's setpoint.
    pub fn task_setpoint(&self) -> motiongen_control::nullspace::TaskSetpoint {
        motiongen_control::nullspace::TaskSetpoint {
            y: Vector5::from(self.y),
            yd: Vector5::from(self.yd),
            ydd: Vector5::from(self.ydd),
        }
    }

    /// φz*, its rates and h* as the controller's reference
    /// (`NullspaceController::set_reference`).
    pub fn phi_z_reference(&self) -> motiongen_control::nullspace::PhiZReference {
        motiongen_control::nullspace::PhiZReference {
            phi_z_rad: self.phi_z,
            rate_rad_s: self.phi_z_d,
            acc_rad_s2: self.phi_z_dd,
            cond: self.cond,
        }
    }
}

/// The plan.
#[derive(Clone, Debug)]
pub struct Plan {
    /// Every 1 ms sample, t = 0 … duration.
    pub samples: Vec<PlanSample>,
    /// Duration, s.
    pub duration_s: f64,
    /// Duration of the path as given (no stretch), s.
    pub unscaled_duration_s: f64,
    /// Max of h over all samples.
    pub max_cond: f64,
    /// Max of h over the samples of each waypoint segment s ∈ [k, k + 1].
    pub max_cond_per_segment: Vec<f64>,
    /// Max of h of the DP path on the grid (the map's estimate).
    pub grid_max_cond: f64,
    /// Wall time of the whole planning call, s.
    pub planning_time_s: f64,
    /// Wall time of the map alone, s.
    pub map_time_s: f64,
    /// Samples outside some q, q̇ or q̈ limit (0 = feasible).
    pub limit_violations: usize,
    /// Largest limit ratio over all samples (≤ 1 = feasible).
    pub max_limit_ratio: f64,
    /// Stretch factor of each segment (1 = as given).
    pub stretch: Vec<f64>,
    /// Planning rounds run.
    pub rounds: usize,
    /// φz* at t = 0, rad.
    pub start_phi_z_rad: f64,
    /// Grid size (columns, φz rows).
    pub grid_size: (usize, usize),
    /// The turn of φz at rest at the first waypoint before the path, where the plan starts at
    /// the robot's pose with φz free ([`turn`]; set by the caller that knows the robot's φz —
    /// the daemon's job planner; None from [`plan`]): the motion layer turns that way round.
    pub start_turn: Option<turn::StartTurn>,
}

impl Plan {
    /// Max of h over the samples with s ∈ [lo, hi].
    pub fn max_cond_on(&self, lo: f64, hi: f64) -> f64 {
        self.samples
            .iter()
            .filter(|x| x.s >= lo && x.s <= hi)
            .fold(0.0, |m, x| m.max(x.cond))
    }
}

/// Times of the path coordinates `s` (non-decreasing) on `timing`: the first time each s is
/// reached (bisection on the monotone progress of its segment).
fn column_times(timing: &MultipointSCurve<6>, s: &[f64]) -> Vec<f64> {
    let n_seg = timing.num_segments();
    s.iter()
        .map(|&si| {
            let k = (si.floor().max(0.0) as usize).min(n_seg - 1);
            let mut lo = timing.waypoint_arrival_s(k).unwrap_or(0.0);
            let mut hi = timing
                .waypoint_arrival_s(k + 1)
                .unwrap_or(timing.duration_s());
            if si <= k as f64 {
                return lo;
            }
            for _ in 0..64 {
                let mid = 0.5 * (lo + hi);
                if timing.segment_at(mid).1 >= si {
                    hi = mid;
                } else {
                    lo = mid;
                }
            }
            hi
        })
        .collect()
}

/// The planner's φz rows: a full turn centred on `centre`, `step` apart.
fn phi_rows(centre: f64, step: f64) -> Vec<f64> {
    let half = (PI / step + 1e-9).floor() as usize;
    (0..=2 * half)
        .map(|j| centre + (j as f64 - half as f64) * step)
        .collect()
}

/// Plan `path` on `model`: see the crate docs. `start_phi_z_rad` fixes φz at t = 0 (None: the
/// planner chooses it).
///
/// On a path so short that `opts.columns` would leave the DP less than [`MIN_REACH_ROWS`] rows
/// per column, the plan is made on fewer columns; if that plan has samples outside a limit
/// (or none is found), the path is also planned on `opts.columns` (where φz hardly moves:
/// ⌊ω_max·Δt/step⌋ may be 0) and the better plan is returned (fewer samples outside a limit,
/// then lower max h). Seen on milling segment 0 alone from −30° and 90° with `limit_margin`
/// 0.9: the fewer columns let the DP turn φz at full rate from the fixed start (47 and 53
/// samples outside a limit), the constant φz of the dense grid is inside every limit.
pub fn plan<M: PlanModel<N>, const N: usize>(
    model: &M,
    path: &PathSpec,
    start_phi_z_rad: Option<f64>,
    opts: &PlanOptions,
) -> Result<Plan, PlanError> {
    plan_from(model, path, start_phi_z_rad, None, opts)
}

/// The robot's joints at the path's first pose: `q` solves (waypoint 0, `phi_z_rad`). What a
/// seeded model (an arm, [`model`] module docs) is planned from: the branch it is on.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StartJoints<const N: usize> {
    /// Joint coordinates, rad (m for prismatic joints).
    pub q: SVector<f64, N>,
    /// The φz they are at, rad.
    pub phi_z_rad: f64,
}

/// [`plan`] from the robot's joints at the path's first pose (required by a seeded model, an
/// arm: [`PlanError::NoStartJoints`] without them; ignored by an unseeded one). With a fixed
/// start φz the joints are continued there from theirs along φz first.
pub fn plan_from<M: PlanModel<N>, const N: usize>(
    model: &M,
    path: &PathSpec,
    start_phi_z_rad: Option<f64>,
    joints: Option<&StartJoints<N>>,
    opts: &PlanOptions,
) -> Result<Plan, PlanError> {
    let t_start = std::time::Instant::now();
    opts.validate()?;
    let deadline = Deadline::after_s(opts.max_planning_time_s);
    path.validate()?;
    if start_phi_z_rad.is_some_and(|p| !p.is_finite()) {
        return Err(PlanError::NonFiniteStart);
    }
    let joints = if M::SEEDED {
        let j = joints.ok_or(PlanError::NoStartJoints)?;
        let w = &path.waypoints[0];
        let x = Vector6::new(w[0], w[1], w[2], w[3], w[4], j.phi_z_rad);
        let solved = j.phi_z_rad.is_finite()
            && model
                .plan_ik(&x, &j.q)
                .is_ok_and(|p| M::same_branch(M::pose_q(&p), &j.q));
        if !solved {
            return Err(PlanError::NoStartJoints);
        }
        Some(j)
    } else {
        None
    };
    let unscaled = path
        .timing(&vec![1.0; path.waypoints.len() - 1])?
        .duration_s();
    // The bound on samples (and memory) before anything is allocated for them.
    if verify::sample_count_of(unscaled, path.dt_s) > opts.max_samples {
        return Err(PlanError::TooManySamples);
    }
    let step = opts.phi_step_deg * DEG;
    let omega = opts.max_phi_rate_deg_s * DEG;
    let columns = opts
        .columns
        .min(1 + (unscaled * omega / (MIN_REACH_ROWS * step) + 1e-9).floor() as usize)
        .max(2);
    let first = plan_on(
        model,
        path,
        start_phi_z_rad,
        joints,
        opts,
        columns,
        deadline,
    );
    // A bound exceeded is the answer: no second attempt on the dense grid.
    if columns == opts.columns
        || first.as_ref().is_ok_and(|p| p.limit_violations == 0)
        || matches!(first, Err(PlanError::TimeLimit | PlanError::TooManySamples))
    {
        return first.map(|mut p| {
            p.planning_time_s = t_start.elapsed().as_secs_f64();
            p
        });
    }
    let dense = plan_on(
        model,
        path,
        start_phi_z_rad,
        joints,
        opts,
        opts.columns,
        deadline,
    );
    let best = match (first, dense) {
        (_, Err(e @ (PlanError::TimeLimit | PlanError::TooManySamples))) => Err(e),
        (Ok(a), Ok(b)) => Ok(
            if (b.limit_violations, b.max_cond) < (a.limit_violations, a.max_cond) {
                b
            } else {
                a
            },
        ),
        (Ok(a), Err(_)) => Ok(a),
        (Err(_), b) => b,
    };
    best.map(|mut p| {
        p.planning_time_s = t_start.elapsed().as_secs_f64();
        p
    })
}

/// [`plan`] on `columns` path columns.
/// A round decided on its sparse check alone: timing, φz*, the DP's max h, stretch factors.
type PendingRound = (MultipointSCurve<6>, smooth::QuinticHermite, f64, Vec<f64>);

fn plan_on<M: PlanModel<N>, const N: usize>(
    model: &M,
    path: &PathSpec,
    start_phi_z_rad: Option<f64>,
    joints: Option<&StartJoints<N>>,
    opts: &PlanOptions,
    columns: usize,
    deadline: Deadline,
) -> Result<Plan, PlanError> {
    let t_start = std::time::Instant::now();
    if start_phi_z_rad.is_some_and(|p| !p.is_finite()) {
        return Err(PlanError::NonFiniteStart);
    }
    let n_seg = path.waypoints.len() - 1;
    let mut stretch = vec![1.0; n_seg];
    let timing0 = path.timing(&stretch)?;
    let unscaled = timing0.duration_s();

    // 1. Columns: equal time on the unstretched timing; the column nearest each waypoint is
    //    moved onto it (s = k exactly), so that the knots stay about equally spaced.
    let step = opts.phi_step_deg * DEG;
    let omega = opts.max_phi_rate_deg_s * DEG;
    let mut s_cols: Vec<f64> = (0..columns)
        .map(|i| {
            timing0
                .segment_at(unscaled * i as f64 / (columns - 1) as f64)
                .1
        })
        .collect();
    for k in 0..=n_seg {
        let kf = k as f64;
        let i = s_cols.partition_point(|&s| s < kf);
        let near = match (i.checked_sub(1), s_cols.get(i)) {
            (Some(a), Some(&sb)) if kf - s_cols[a] < sb - kf => a,
            (Some(a), None) => a,
            _ => i,
        };
        s_cols[near] = kf;
    }
    s_cols.sort_by(f64::total_cmp);
    s_cols.dedup_by(|a, b| (*a - *b).abs() < 1e-12);

    // 2. The map.
    // A full turn centred on the fixed start; for a free start on a seeded model's start φz
    // (every row is then reached from the start joints by the shorter way round, as the
    // motion layer turns φz at the first pose), else on 0.
    let centre = start_phi_z_rad
        .or(joints.map(|j| j.phi_z_rad))
        .unwrap_or(0.0);
    let rows = phi_rows(centre, step);
    let start_row = start_phi_z_rad.map(|_| rows.len() / 2);
    let t_map = std::time::Instant::now();
    let (grid, seeds) = grid::compute_grid(
        model,
        &path.waypoints,
        &s_cols,
        &rows,
        opts.passive_margin_deg * DEG,
        joints.map(|j| (&j.q, j.phi_z_rad)),
        opts.threads,
        deadline,
    );
    // A map cut short by the deadline has unevaluated cells: never used.
    deadline.check()?;
    let map_time_s = t_map.elapsed().as_secs_f64();
    let n_phi = rows.len();
    for (i, &si) in s_cols.iter().enumerate() {
        if si.fract() == 0.0 && (0..n_phi).all(|j| !grid.at(i, j).is_finite()) {
            return Err(PlanError::UnreachableWaypoint);
        }
    }
    if let Some(j) = start_row {
        if !grid.at(0, j).is_finite() {
            return Err(PlanError::StartInfeasible);
        }
    }
    let n_s = s_cols.len();
    let weights: Vec<f64> = (0..n_s)
        .map(|i| {
            let a = s_cols[i.saturating_sub(1)];
            let b = s_cols[(i + 1).min(n_s - 1)];
            0.5 * (b - a)
        })
        .collect();

    // Per-cell φz-rate intervals from the joint velocity limits at the task velocity of each
    // column (unstretched timing: the stretch changes only the acceleration phases).
    let t_cols0 = column_times(&timing0, &s_cols);
    let yd_cols: Vec<Vector5<f64>> = t_cols0
        .iter()
        .map(|&t| {
            let v = timing0.sample(t).1;
            Vector5::new(v[0], v[1], v[2], v[3], v[4])
        })
        .collect();
    let rate_bounds = if opts.rate_stride > 0 {
        grid::rate_bounds(
            model,
            &grid,
            &seeds,
            &path.waypoints,
            &yd_cols,
            opts.rate_margin,
            opts.rate_stride,
            opts.threads,
            deadline,
        )
    } else {
        Vec::new()
    };
    deadline.check()?;
    let mut h_work = grid.h.clone();
    let mut prev_samples: Vec<PlanSample> = Vec::new();
    let mut prev_smooth: Option<smooth::Smoothed> = None;
    let mut rounds = 0;
    let mut last: Option<Plan> = None;
    // The last round decided on a sparse check alone: timing, φz*, grid max h, stretch.
    let mut pending: Option<PendingRound> = None;
    // The round's sample check (module docs, step 5), taking over from `prev` what it can.
    // Refused before the samples are allocated if the timing needs more than the options
    // allow; a check cut short by the deadline is never used.
    let check = |timing: &MultipointSCurve<6>,
                 phi: &smooth::QuinticHermite,
                 prev: &[PlanSample],
                 sparse: Option<&verify::Sparse>|
     -> Result<verify::Check, PlanError> {
        if verify::sample_count(timing, path.dt_s) > opts.max_samples {
            return Err(PlanError::TooManySamples);
        }
        let chk = verify::check_seeded(
            model,
            &seeds,
            timing,
            phi,
            path.dt_s,
            opts.threads,
            prev,
            sparse,
            deadline,
        );
        deadline.check()?;
        Ok(chk)
    };
    // The plan of a fully checked round.
    let assemble = |chk: verify::Check,
                    timing: &MultipointSCurve<6>,
                    grid_max_cond: f64,
                    stretch: &[f64],
                    rounds: usize|
     -> Plan {
        let samples = chk.samples;
        let mut per_seg = vec![0.0f64; n_seg];
        for smp in &samples {
            let k = (smp.s.floor().max(0.0) as usize).min(n_seg - 1);
            per_seg[k] = per_seg[k].max(smp.cond);
            if smp.s.fract() == 0.0 && k > 0 && smp.s as usize == k {
                per_seg[k - 1] = per_seg[k - 1].max(smp.cond);
            }
        }
        Plan {
            duration_s: timing.duration_s(),
            unscaled_duration_s: unscaled,
            max_cond: samples.iter().fold(0.0, |m, x| m.max(x.cond)),
            max_cond_per_segment: per_seg,
            grid_max_cond,
            planning_time_s: 0.0,
            map_time_s,
            limit_violations: chk.violations,
            max_limit_ratio: samples.iter().fold(0.0, |m, x| m.max(x.limit_ratio)),
            stretch: stretch.to_vec(),
            rounds,
            start_phi_z_rad: samples.first().map_or(0.0, |x| x.phi_z),
            grid_size: (n_s, n_phi),
            start_turn: None,
            samples,
        }
    };
    // 6. Joint decision per sample above the margin: inside an acceleration phase of its
    //    segment and not velocity-bound → stretch that segment; otherwise (a cruise, or q̇ /
    //    the velocity-product term too large: no stretch of the ramps helps) → exclude the grid
    //    cells around (s, φz*) there, so that the next DP routes around them. Returns the next
    //    stretch factors and whether anything changed. Samples a sparse check skipped are
    //    ignored.
    let ramp = opts.ramp_window * (path.t_acc_s + path.t_jerk_s);
    let decide = |samples: &[PlanSample],
                  timing: &MultipointSCurve<6>,
                  stretch: &[f64],
                  h_work: &mut [f64],
                  start_row: Option<usize>|
     -> (Vec<f64>, bool) {
        let mut worst = vec![0.0f64; n_seg];
        let mut excluded = 0usize;
        for smp in samples {
            let vel = smp.vel_ratio;
            if !verify::evaluated(smp) || smp.limit_ratio <= opts.limit_margin {
                continue;
            }
            let (k, _) = timing.segment_at(smp.t_s);
            let t0 = timing.waypoint_arrival_s(k).unwrap_or(0.0);
            let t1 = timing.waypoint_arrival_s(k + 1).unwrap_or(t0);
            let w = ramp * stretch[k];
            let in_ramp = smp.t_s - t0 <= w || t1 - smp.t_s <= w;
            if in_ramp && vel <= opts.limit_margin && smp.limit_ratio.is_finite() {
                worst[k] = worst[k].max(smp.limit_ratio);
            } else {
                let i = s_cols.partition_point(|&s| s < smp.s).min(n_s - 1);
                let j = ((smp.phi_z - rows[0]) / step).round();
                if !(j.is_finite() && j >= 0.0) {
                    continue;
                }
                let j = (j as usize).min(n_phi - 1);
                let r = opts.exclusion_rows;
                for ii in i.saturating_sub(1)..=(i + 1).min(n_s - 1) {
                    for jj in j.saturating_sub(r)..=(j + r).min(n_phi - 1) {
                        let c = &mut h_work[ii * n_phi + jj];
                        if c.is_finite() && !(ii == 0 && Some(jj) == start_row) {
                            *c = f64::INFINITY;
                            excluded += 1;
                        }
                    }
                }
            }
        }
        let mut next = stretch.to_vec();
        let mut changed = excluded > 0;
        for (f, &w) in next.iter_mut().zip(&worst) {
            if w > opts.limit_margin {
                let g = (w / opts.limit_margin * 1.005).clamp(1.01, 2.0);
                let nf = (*f * g).min(opts.max_stretch);
                changed |= nf > *f;
                *f = nf;
            }
        }
        (next, changed)
    };
    loop {
        deadline.check()?;
        rounds += 1;
        let timing = path.timing(&stretch)?;
        let t_cols = column_times(&timing, &s_cols);
        // 3. DP with the rate bound under this timing.
        let dts: Vec<f64> = t_cols.windows(2).map(|w| w[1] - w[0]).collect();
        let reach: Vec<usize> = t_cols
            .windows(2)
            .map(|w| ((omega * (w[1] - w[0])) / step + 1e-9).floor() as usize)
            .collect();
        let Some(sol) = dp::solve(&dp::DpProblem {
            h: &h_work,
            n_phi,
            weights: &weights,
            reach: &reach,
            start: start_row,
            rates: (!rate_bounds.is_empty()).then_some(dp::RateModel {
                bounds: &rate_bounds,
                step_rad: step,
                dt_s: &dts,
            }),
        }) else {
            // The exclusions of a previous round closed every path: that round's plan stands
            // (checked in full if its check was sparse and no round was returned yet).
            if last.is_none() {
                if let Some((timing, phi, max_h, st)) = pending.take() {
                    let chk = check(&timing, &phi, &prev_samples, None)?;
                    last = Some(assemble(chk, &timing, max_h, &st, rounds - 1));
                }
            }
            let mut p = last.ok_or(PlanError::NoFeasiblePath)?;
            p.rounds = rounds;
            p.planning_time_s = t_start.elapsed().as_secs_f64();
            return Ok(p);
        };
        // 4. Smoothing and the C² reference.
        let work = grid::CondGrid {
            s: Vec::new(),
            phi_rad: rows.clone(),
            h: std::mem::take(&mut h_work),
        };
        let mean_dt = timing.duration_s() / (n_s - 1) as f64;
        let sigma_cols = opts.smoothing_sigma_s / mean_dt;
        let passes = (2.0 * sigma_cols * sigma_cols).ceil() as usize;
        let max_dev = (opts.max_deviation_deg / opts.phi_step_deg + 1e-9).floor() as usize;
        let bounds = smooth::tube(
            &work,
            &sol,
            (2.0 * sigma_cols).ceil() as usize,
            max_dev,
            opts.tube_slack,
        );
        h_work = work.h;
        let x0: Vec<f64> = sol.rows.iter().map(|&j| rows[j]).collect();
        let x = smooth::smooth_in_tube(&x0, &bounds, passes, start_row.is_some());
        let mut x = smooth::fair_in_tube(&x, &bounds, opts.fairing_iterations, start_row.is_some());
        //    Where neither the DP path nor the tube changed within `reuse_cols` columns, keep
        //    the last round's values (the smoothing is local: what a change farther away moves
        //    there is ≤ 5e-12 rad on the milling path), so that the check can take over those
        //    samples.
        let reuse_cols = passes + SMOOTH_REUSE_COLS;
        if let Some(prev) = prev_smooth.as_ref().filter(|p| p.passes == passes) {
            smooth::keep_unchanged(&mut x, &x0, &bounds, prev, reuse_cols);
        }
        prev_smooth = Some(smooth::Smoothed {
            x0: x0.clone(),
            bounds: bounds.clone(),
            x: x.clone(),
            passes,
        });
        let phi = smooth::QuinticHermite::through(&t_cols, &x);
        // 5. Sample-by-sample check.
        //    Samples whose inputs this round did not change are taken from the last check.
        //    First sparsely (the ramp windows densely, every `sparse_stride`-th sample
        //    elsewhere): a round with violations that change the plan is decided on that alone;
        //    a round that may be returned is checked in full.
        if opts.sparse_stride > 1 && rounds < opts.max_rounds {
            let windows = (0..n_seg)
                .flat_map(|k| {
                    let t0 = timing.waypoint_arrival_s(k).unwrap_or(0.0);
                    let t1 = timing.waypoint_arrival_s(k + 1).unwrap_or(t0);
                    let w = ramp * stretch[k] + path.dt_s;
                    [(t0, t0 + w), (t1 - w, t1)]
                })
                .collect();
            let sparse = verify::Sparse {
                stride: opts.sparse_stride,
                windows,
                refine_above: opts.limit_margin,
            };
            let chk = check(&timing, &phi, &prev_samples, Some(&sparse))?;
            if chk.violations > 0 {
                let (next, changed) =
                    decide(&chk.samples, &timing, &stretch, &mut h_work, start_row);
                if changed {
                    prev_samples = chk.samples;
                    pending = Some((timing, phi, sol.max_h, stretch));
                    stretch = next;
                    continue;
                }
            }
            prev_samples = chk.samples;
        }
        let chk = check(&timing, &phi, &prev_samples, None)?;
        prev_samples.clone_from(&chk.samples);
        let (next, changed) = decide(&chk.samples, &timing, &stretch, &mut h_work, start_row);

        let this = assemble(chk, &timing, sol.max_h, &stretch, rounds);
        // Keep the better of this round and the last (fewer violations, then lower max h).
        let better = match &last {
            None => true,
            Some(l) => (this.limit_violations, this.max_cond) < (l.limit_violations, l.max_cond),
        };
        if better || this.limit_violations == 0 {
            last = Some(this);
        }
        if !changed
            || rounds >= opts.max_rounds
            || last.as_ref().is_some_and(|l| l.limit_violations == 0)
        {
            let mut p = last.ok_or(PlanError::NoFeasiblePath)?;
            p.rounds = rounds;
            p.planning_time_s = t_start.elapsed().as_secs_f64();
            return Ok(p);
        }
        stretch = next;
    }
}

/// The local layer on the plan (issue 10 item 2): `params`' nullspace controller runs the plan's
/// task samples y, ẏ, ÿ with φz*(t) as its reference (`NullspaceController::set_reference`,
/// the law in `motiongen_control::nullspace`), starting at the plan's φz*(0) at rest. Cold
/// code (records every sample). `params.dt_s` must be the plan's sample time.
pub fn simulate_plan(
    model: &HexapodModel,
    plan: &Plan,
    params: &motiongen_control::nullspace::ControllerParams,
    gains: motiongen_control::nullspace::ReferenceGains,
) -> Result<motiongen_control::scenario::SimResult, motiongen_control::scenario::ScenarioError> {
    use motiongen_control::scenario::ScenarioError;
    if let [a, b, ..] = plan.samples.as_slice() {
        if ((b.t_s - a.t_s) - params.dt_s).abs() > 1e-9 {
            return Err(ScenarioError(format!(
                "the plan's sample time {} s is not the controller's dt {} s",
                b.t_s - a.t_s,
                params.dt_s
            )));
        }
    }
    motiongen_control::scenario::simulate_with(
        model,
        plan.samples.len(),
        params,
        plan.start_phi_z_rad,
        gains,
        |k| {
            let p = &plan.samples[k];
            (p.task_setpoint(), p.s, Some(p.phi_z_reference()))
        },
    )
}
