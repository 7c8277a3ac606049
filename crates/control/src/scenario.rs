//! Offline scenarios of the paper's case study (Sec. 6.1 static cases, Sec. 6.2 milling path):
//! the scenario file format, the task trajectory it defines, and `simulate`, which drives the
//! same [`NullspaceController`] the daemon runs, sample by sample, and records every sample.
//!
//! This is an offline tool: it may allocate (records) and reads the clock only to measure the
//! per-step compute time. It does no file I/O: callers pass the text in and write results out.

use crate::nullspace::{
    ControllerParams, DTermStart, GradientMethod, GradientScale, JointCommand, NullspaceController,
    NullspaceSpace, PhiZReference, ReferenceGains, StepError, TaskSetpoint,
};
use crate::trajectory::{MultipointSCurve, SCurveParams};
use motiongen_kinematics::hexapod::HexapodModel;
use nalgebra::{SVector, Vector5, Vector6};
use serde::Deserialize;

const DEG: f64 = std::f64::consts::PI / 180.0;

/// A scenario file (TOML). Angles in degrees and lengths in millimetres where the field says so.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFile {
    /// Short name.
    pub name: String,
    /// What the scenario reproduces.
    #[serde(default)]
    pub description: String,
    /// Robot model file, relative to the scenario file.
    pub robot: String,
    /// Simulated duration, s (static tasks; trajectories run to their end).
    #[serde(default)]
    pub duration_s: Option<f64>,
    /// Sample time, s.
    pub dt_s: f64,
    /// The task.
    pub task: TaskSpec,
    /// Controller settings (at least one).
    pub settings: Vec<SettingSpec>,
}

/// The task of a scenario.
#[derive(Clone, Debug, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum TaskSpec {
    /// A fixed pointing pose.
    Static {
        /// (x_mm, y_mm, z_mm, φx_deg, φy_deg).
        pose_mm_deg: [f64; 5],
    },
    /// Rest-to-rest jerk-limited segments through waypoints (Sec. 6.2).
    Multipoint {
        /// Waypoints (x_mm, y_mm, z_mm, φx_deg, φy_deg).
        waypoints_mm_deg: Vec<[f64; 5]>,
        /// φz at each waypoint, deg: sets the segment durations (the authors' generator).
        phi_z_waypoints_deg: Vec<f64>,
        /// Translational velocity limit, mm/s.
        v_max_mm_s: f64,
        /// Rotational velocity limit, deg/s.
        v_max_deg_s: f64,
        /// Acceleration time, s.
        t_acc_s: f64,
        /// Jerk time, s.
        t_jerk_s: f64,
        /// "none": the segments as planned; "joint_limits": segments whose samples the joints
        /// cannot follow get their acceleration and jerk phases stretched until every sample
        /// is inside the q, q̇, q̈ limits ([`simulate_time_scaled`]).
        #[serde(default = "default_time_scaling")]
        time_scaling: String,
    },
}

fn default_time_scaling() -> String {
    "none".into()
}

/// One controller setting of a scenario.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SettingSpec {
    /// Name (e.g. "set1", "ref").
    pub name: String,
    /// Initial φz, deg.
    pub phi_z0_deg: f64,
    /// K_P.
    #[serde(default)]
    pub k_p: f64,
    /// K_D.
    #[serde(default)]
    pub k_d: f64,
    /// K_v.
    #[serde(default)]
    pub k_v: f64,
    /// K_P of the joint-limit potential.
    #[serde(default)]
    pub k_p_lim: f64,
    /// K_D of the joint-limit potential.
    #[serde(default)]
    pub k_d_lim: f64,
    /// "full", "actuator" or "auto".
    #[serde(default = "default_space")]
    pub space: String,
    /// Threshold on cond for "auto".
    #[serde(default = "default_threshold")]
    pub cond_threshold: f64,
    /// "zero" (authors) or "current".
    #[serde(default = "default_dstart")]
    pub d_term_start: String,
    /// "authors" (n_q) or "minimum_norm".
    #[serde(default = "default_gscale")]
    pub gradient_scale: String,
    /// "quotient" (eq. 28, the authors') or "analytic" (from the one SVD); default: the
    /// controller's default ([`ControllerParams::default`]).
    #[serde(default = "default_gradient")]
    pub gradient: String,
    /// false: the non-redundant reference (φz held).
    #[serde(default = "default_true")]
    pub redundancy: bool,
}

fn default_space() -> String {
    "full".into()
}
fn default_threshold() -> f64 {
    1e3
}
fn default_dstart() -> String {
    "zero".into()
}
fn default_gscale() -> String {
    "authors".into()
}
fn default_gradient() -> String {
    ControllerParams::default().gradient.name().into()
}
fn default_true() -> bool {
    true
}

/// A parsed scenario error: message with line information where TOML knows it.
#[derive(Clone, Debug, PartialEq)]
pub struct ScenarioError(pub String);

impl core::fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(&self.0)
    }
}
impl std::error::Error for ScenarioError {}

/// Parse a scenario text; `file` names it in errors.
pub fn parse_scenario(text: &str, file: &str) -> Result<ScenarioFile, ScenarioError> {
    let s: ScenarioFile = toml::from_str(text).map_err(|e| {
        let line = e
            .span()
            .map(|sp| text[..sp.start.min(text.len())].lines().count().max(1))
            .unwrap_or(0);
        match e
            .span()
            .and_then(|sp| motiongen_kinematics::config::toml_field_at(text, sp.start))
        {
            Some(f) => ScenarioError(format!("{file}:{line}: field '{f}': {}", e.message())),
            None => ScenarioError(format!("{file}:{line}: {}", e.message())),
        }
    })?;
    if !(s.dt_s > 0.0 && s.dt_s < 1.0) {
        return Err(ScenarioError(format!(
            "{file}: field 'dt_s' must be in (0, 1) s"
        )));
    }
    if s.settings.is_empty() {
        return Err(ScenarioError(format!(
            "{file}: at least one [[settings]] is needed"
        )));
    }
    for st in &s.settings {
        st.params(s.dt_s)
            .map_err(|m| ScenarioError(format!("{file}: setting '{}': {m}", st.name)))?;
    }
    if let TaskSpec::Multipoint {
        waypoints_mm_deg,
        phi_z_waypoints_deg,
        ..
    } = &s.task
    {
        if waypoints_mm_deg.len() < 2 || phi_z_waypoints_deg.len() != waypoints_mm_deg.len() {
            return Err(ScenarioError(format!(
                "{file}: field 'task.phi_z_waypoints_deg' needs one value per waypoint (>= 2)"
            )));
        }
    }
    if let TaskSpec::Multipoint { time_scaling, .. } = &s.task {
        if !matches!(time_scaling.as_str(), "none" | "joint_limits") {
            return Err(ScenarioError(format!(
                "{file}: field 'task.time_scaling' must be none|joint_limits, got '{time_scaling}'"
            )));
        }
    }
    Ok(s)
}

impl SettingSpec {
    /// Controller parameters of this setting.
    pub fn params(&self, dt_s: f64) -> Result<ControllerParams, String> {
        let space = match self.space.as_str() {
            "full" => NullspaceSpace::FullJoint,
            "actuator" => NullspaceSpace::Actuator,
            "auto" => NullspaceSpace::Auto {
                cond_threshold: self.cond_threshold,
            },
            other => return Err(format!("space must be full|actuator|auto, got '{other}'")),
        };
        let d_term_start = match self.d_term_start.as_str() {
            "zero" => DTermStart::Zero,
            "current" => DTermStart::Current,
            other => return Err(format!("d_term_start must be zero|current, got '{other}'")),
        };
        let gradient_scale = match self.gradient_scale.as_str() {
            "authors" => GradientScale::Authors,
            "minimum_norm" => GradientScale::MinimumNorm,
            other => {
                return Err(format!(
                    "gradient_scale must be authors|minimum_norm, got '{other}'"
                ))
            }
        };
        let gradient = GradientMethod::from_name(&self.gradient).ok_or_else(|| {
            format!(
                "gradient must be quotient|analytic, got '{}'",
                self.gradient
            )
        })?;
        let p = ControllerParams {
            dt_s,
            k_p: self.k_p,
            k_d: self.k_d,
            k_v: self.k_v,
            k_p_lim: self.k_p_lim,
            k_d_lim: self.k_d_lim,
            space,
            d_term_start,
            gradient_scale,
            gradient,
            redundancy_enabled: self.redundancy,
            ..Default::default()
        };
        p.validate().map_err(|e| e.describe().to_string())?;
        Ok(p)
    }
}

/// The task trajectory of a scenario, sampled at dt.
pub enum TaskTrajectory {
    /// Constant pose for `duration_s`.
    Static {
        /// y.
        y: Vector5<f64>,
        /// Duration, s.
        duration_s: f64,
    },
    /// The multipoint S-curve over (y, φz); only y is the task.
    Multipoint(Box<MultipointSCurve<6>>),
}

impl TaskTrajectory {
    /// Build from a scenario.
    pub fn from_scenario(s: &ScenarioFile) -> Result<Self, ScenarioError> {
        match &s.task {
            TaskSpec::Static { pose_mm_deg } => Ok(Self::Static {
                y: y_from_mm_deg(pose_mm_deg),
                duration_s: s.duration_s.unwrap_or(10.0),
            }),
            TaskSpec::Multipoint {
                waypoints_mm_deg,
                phi_z_waypoints_deg,
                v_max_mm_s,
                v_max_deg_s,
                t_acc_s,
                t_jerk_s,
                ..
            } => {
                let pts: Vec<SVector<f64, 6>> = waypoints_mm_deg
                    .iter()
                    .zip(phi_z_waypoints_deg)
                    .map(|(w, pz)| {
                        let y = y_from_mm_deg(w);
                        SVector::<f64, 6>::new(y[0], y[1], y[2], y[3], y[4], pz * DEG)
                    })
                    .collect();
                let v = v_max_mm_s * 1e-3;
                let w = v_max_deg_s * DEG;
                let vmax = SVector::<f64, 6>::new(v, v, v, w, w, w);
                let params = SCurveParams::new(vmax, *t_acc_s, *t_jerk_s, s.dt_s)
                    .and_then(|p| p.with_dwell_s(s.dt_s))
                    .map_err(|e| ScenarioError(format!("trajectory parameters: {e:?}")))?;
                let c = MultipointSCurve::new(&pts, &params)
                    .map_err(|e| ScenarioError(format!("trajectory: {e:?}")))?;
                Ok(Self::Multipoint(Box::new(c)))
            }
        }
    }

    /// The same trajectory with per-segment stretch factors (multipoint only; see
    /// [`MultipointSCurve::with_stretch`]). A static task is returned unchanged.
    pub fn restretched(&self, stretch: &[f64]) -> Result<Self, ScenarioError> {
        match self {
            Self::Static { y, duration_s } => Ok(Self::Static {
                y: *y,
                duration_s: *duration_s,
            }),
            Self::Multipoint(c) => c
                .restretched(stretch)
                .map(|c| Self::Multipoint(Box::new(c)))
                .map_err(|e| ScenarioError(format!("trajectory: {e:?}"))),
        }
    }

    /// Duration, s.
    pub fn duration_s(&self) -> f64 {
        match self {
            Self::Static { duration_s, .. } => *duration_s,
            Self::Multipoint(c) => c.duration_s(),
        }
    }

    /// Setpoint and path progress s at time t.
    pub fn sample(&self, t_s: f64) -> (TaskSetpoint, f64) {
        match self {
            Self::Static { y, duration_s } => (TaskSetpoint::at_rest(*y), t_s / duration_s),
            Self::Multipoint(c) => {
                let (p, v, a) = c.sample(t_s);
                let (i, s) = c.segment_at(t_s);
                let f = |x: &SVector<f64, 6>| Vector5::new(x[0], x[1], x[2], x[3], x[4]);
                let _ = i;
                (
                    TaskSetpoint {
                        y: f(&p),
                        yd: f(&v),
                        ydd: f(&a),
                    },
                    s,
                )
            }
        }
    }
}

/// (x_mm, y_mm, z_mm, φx_deg, φy_deg) → y in SI.
pub fn y_from_mm_deg(p: &[f64; 5]) -> Vector5<f64> {
    Vector5::new(
        p[0] * 1e-3,
        p[1] * 1e-3,
        p[2] * 1e-3,
        p[3] * DEG,
        p[4] * DEG,
    )
}

/// One recorded sample.
#[derive(Clone, Copy, Debug)]
pub struct Sample {
    /// Time, s.
    pub t_s: f64,
    /// Path progress.
    pub s: f64,
    /// φz, rad.
    pub phi_z_rad: f64,
    /// h = cond(J_x⁻¹).
    pub cond: f64,
    /// Joint command.
    pub cmd: JointCommand,
    /// ‖Ψ(q, y)‖∞.
    pub residual: f64,
    /// Task error of the commanded pose against y, m / rad (max norm).
    pub task_error: f64,
    /// Active-limit flags.
    pub flags: u32,
    /// Compute time of the step, ns.
    pub compute_ns: u64,
    /// Some |q|, |q̇| or |q̈| exceeded its limit in this sample.
    pub violation: bool,
}

/// Result of a simulation.
pub struct SimResult {
    /// Every sample.
    pub samples: Vec<Sample>,
    /// Number of samples where any |q|, |q̇|, |q̈| exceeded its limit.
    pub limit_violations: usize,
    /// Of those, the samples where the controller had flagged the task alone as infeasible
    /// (no φz acceleration could meet every limit).
    pub task_infeasible_violations: usize,
    /// The first step error, if any (the run stops there).
    pub error: Option<(f64, StepError)>,
    /// Set by [`simulate_time_scaled`]: the per-segment stretch that was applied.
    pub time_scaling: Option<TimeScaling>,
}

/// Run `setting` of a scenario on `model`, sample by sample, with the real controller.
pub fn simulate(
    model: &HexapodModel,
    traj: &TaskTrajectory,
    params: &ControllerParams,
    phi_z0_rad: f64,
) -> Result<SimResult, ScenarioError> {
    let n = (traj.duration_s() / params.dt_s).round() as usize + 1;
    simulate_with(model, n, params, phi_z0_rad, ReferenceGains::DEFAULT, |k| {
        let (sp, s) = traj.sample(k as f64 * params.dt_s);
        (sp, s, None)
    })
}

/// [`simulate`] over `n` samples given by `sample(k)` = (task setpoint, path progress s, the
/// φz reference to follow from this sample on, if any — a global plan; see
/// [`NullspaceController::set_reference`]).
pub fn simulate_with(
    model: &HexapodModel,
    n: usize,
    params: &ControllerParams,
    phi_z0_rad: f64,
    gains: ReferenceGains,
    mut sample: impl FnMut(usize) -> (TaskSetpoint, f64, Option<PhiZReference>),
) -> Result<SimResult, ScenarioError> {
    let mut c = NullspaceController::new(model, params, phi_z0_rad)
        .map_err(|e| ScenarioError(e.describe().into()))?;
    let lim = model.joint_limits();
    let mut samples = Vec::with_capacity(n);
    let mut out = JointCommand::default();
    let mut violations = 0;
    let mut infeasible_violations = 0;
    let mut error = None;
    for k in 0..n {
        let t = k as f64 * params.dt_s;
        let (sp, s, reference) = sample(k);
        c.set_reference(reference, gains);
        let t0 = std::time::Instant::now();
        let r = c.step(&sp, &mut out);
        let compute_ns = t0.elapsed().as_nanos() as u64;
        let st = match r {
            Ok(st) => st,
            Err(e) => {
                error = Some((t, e));
                break;
            }
        };
        let mut bad = false;
        for i in 0..out.q.len() {
            bad |= !(out.q[i] >= lim.q_min[i] && out.q[i] <= lim.q_max[i]);
            bad |= out.qd[i].abs() > lim.qd_max[i] * (1.0 + 1e-9);
            bad |= out.qdd[i].abs() > lim.qdd_max[i] * (1.0 + 1e-9);
        }
        violations += bad as usize;
        infeasible_violations +=
            (bad && st.active_limits & crate::nullspace::flags::TASK_INFEASIBLE != 0) as usize;
        let residual = model.psi(&out.q, &sp.y).amax();
        let xq = model.pose_from_q(&out.q);
        let task_error = Vector5::new(
            xq[0] - sp.y[0],
            xq[1] - sp.y[1],
            xq[2] - sp.y[2],
            xq[3] - sp.y[3],
            xq[4] - sp.y[4],
        )
        .amax();
        samples.push(Sample {
            t_s: t,
            s,
            phi_z_rad: st.phi_z_rad,
            cond: st.h,
            cmd: out,
            residual,
            task_error,
            flags: st.active_limits,
            compute_ns,
            violation: bad,
        });
    }
    Ok(SimResult {
        samples,
        limit_violations: violations,
        task_infeasible_violations: infeasible_violations,
        error,
        time_scaling: None,
    })
}

/// The outcome of [`simulate_time_scaled`].
#[derive(Clone, Debug, PartialEq)]
pub struct TimeScaling {
    /// Final stretch factor of every segment (1 = as planned).
    pub stretch: Vec<f64>,
    /// Simulations run (1 = the plan was feasible).
    pub iterations: usize,
    /// Duration of the plan as given, s.
    pub planned_duration_s: f64,
    /// Samples outside a limit in the run of the plan as given (the first iteration).
    pub planned_violations: usize,
    /// Of those, the samples flagged "task alone infeasible".
    pub planned_infeasible_violations: usize,
}

/// Most simulations [`simulate_time_scaled`] runs.
pub const TIME_SCALING_MAX_ITERATIONS: usize = 20;
/// Largest stretch factor of a segment.
pub const TIME_SCALING_MAX_STRETCH: f64 = 8.0;

/// `simulate`, with the task slowed where the joints cannot follow it: a feed override per
/// segment, decided offline. After each run, every segment with a sample outside a q̇ or q̈
/// limit gets its acceleration and jerk phases stretched by the worst ratio |q̈|/q̈_max
/// (or |q̇|/q̇_max) seen in it (× 1.02, at least 1.05, at most 2 per iteration) — the demanded
/// accelerations of a rest-to-rest segment scale with 1/stretch — and the run is repeated
/// from the start (the nullspace motion depends on the whole history). Stops when a run has no
/// violation, after [`TIME_SCALING_MAX_ITERATIONS`] runs, or when a segment would exceed
/// [`TIME_SCALING_MAX_STRETCH`]; the last run is returned (its `limit_violations` say whether
/// it succeeded). Samples are attributed to segments by `segment_at` (a dwell belongs to the
/// segment before it). The velocity limits of the task are not changed.
pub fn simulate_time_scaled(
    model: &HexapodModel,
    traj: &TaskTrajectory,
    params: &ControllerParams,
    phi_z0_rad: f64,
) -> Result<(SimResult, TaskTrajectory), ScenarioError> {
    let n_seg = match traj {
        TaskTrajectory::Multipoint(c) => c.num_segments(),
        TaskTrajectory::Static { .. } => 0,
    };
    let mut stretch = vec![1.0; n_seg];
    let mut cur = traj.restretched(&stretch)?;
    let lim = model.joint_limits();
    let mut iterations = 0;
    let mut planned = (0, 0);
    loop {
        let mut r = simulate(model, &cur, params, phi_z0_rad)?;
        iterations += 1;
        if iterations == 1 {
            planned = (r.limit_violations, r.task_infeasible_violations);
        }
        let seg_of = |t: f64| match &cur {
            TaskTrajectory::Multipoint(c) => Some(c.segment_at(t).0),
            TaskTrajectory::Static { .. } => None,
        };
        // Per segment: None without a violation, else the worst limit ratio (≥ 1) seen in it.
        let mut worst: Vec<Option<f64>> = vec![None; n_seg];
        for smp in r.samples.iter().filter(|s| s.violation) {
            let Some(k) = seg_of(smp.t_s) else { continue };
            let mut ratio = 1.0_f64;
            for i in 0..smp.cmd.q.len() {
                ratio = ratio
                    .max(smp.cmd.qd[i].abs() / lim.qd_max[i])
                    .max(smp.cmd.qdd[i].abs() / lim.qdd_max[i]);
            }
            worst[k] = Some(worst[k].map_or(ratio, |w| w.max(ratio)));
        }
        let done = r.limit_violations == 0
            || n_seg == 0
            || r.error.is_some()
            || iterations >= TIME_SCALING_MAX_ITERATIONS;
        let mut next = stretch.clone();
        let mut changed = false;
        for (f, w) in next.iter_mut().zip(&worst) {
            if let Some(w) = w {
                *f *= (1.0 + 0.6 * (w - 1.0)).clamp(1.02, 1.5);
                changed = true;
            }
        }
        let too_far = next.iter().any(|&f| f > TIME_SCALING_MAX_STRETCH);
        if done || !changed || too_far {
            r.time_scaling = Some(TimeScaling {
                stretch,
                iterations,
                planned_duration_s: traj.duration_s(),
                planned_violations: planned.0,
                planned_infeasible_violations: planned.1,
            });
            return Ok((r, cur));
        }
        stretch = next;
        cur = traj.restretched(&stretch)?;
    }
}

impl ScenarioFile {
    /// `task.time_scaling = "joint_limits"`.
    pub fn time_scaled(&self) -> bool {
        matches!(&self.task, TaskSpec::Multipoint { time_scaling, .. } if time_scaling == "joint_limits")
    }
}

/// Run one setting as its scenario says: [`simulate_time_scaled`] when the task asks for time
/// scaling, [`simulate`] otherwise.
pub fn simulate_setting(
    scenario: &ScenarioFile,
    model: &HexapodModel,
    traj: &TaskTrajectory,
    setting: &SettingSpec,
) -> Result<SimResult, ScenarioError> {
    let p = setting
        .params(scenario.dt_s)
        .map_err(|m| ScenarioError(format!("setting '{}': {m}", setting.name)))?;
    let phi = setting.phi_z0_deg * DEG;
    if scenario.time_scaled() {
        simulate_time_scaled(model, traj, &p, phi).map(|(r, _)| r)
    } else {
        simulate(model, traj, &p, phi)
    }
}

/// Full pose from a setpoint and φz.
pub fn pose_of(sp: &TaskSetpoint, phi_z_rad: f64) -> Vector6<f64> {
    Vector6::new(sp.y[0], sp.y[1], sp.y[2], sp.y[3], sp.y[4], phi_z_rad)
}

#[cfg(test)]
mod tests {
    use super::*;

    const MILLING: &str = include_str!("../../../config/scenarios/milling_bezel.toml");

    fn with_set1_line(line: &str) -> String {
        MILLING.replacen(
            "name = \"set1\"\n",
            &format!("name = \"set1\"\n{line}\n"),
            1,
        )
    }

    #[test]
    fn gradient_is_parsed_and_defaults_to_the_controllers() {
        let set1 = |s: &ScenarioFile| {
            let st = s.settings.iter().find(|x| x.name == "set1").unwrap();
            st.params(s.dt_s).unwrap().gradient
        };
        let s = parse_scenario(MILLING, "m.toml").unwrap();
        assert_eq!(set1(&s), ControllerParams::default().gradient);
        let s = parse_scenario(&with_set1_line("gradient = \"analytic\""), "m.toml").unwrap();
        assert_eq!(set1(&s), GradientMethod::Analytic);
        let s = parse_scenario(&with_set1_line("gradient = \"quotient\""), "m.toml").unwrap();
        assert_eq!(set1(&s), GradientMethod::Quotient);
        let e = parse_scenario(&with_set1_line("gradient = \"central\""), "m.toml").unwrap_err();
        assert!(
            e.0.contains("gradient must be quotient|analytic, got 'central'"),
            "{e}"
        );
    }
}
