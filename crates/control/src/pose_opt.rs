//! Position-level inverse kinematics with nullspace optimisation (paper eq. 6, Sec. 3.1–3.2 and
//! 4.1–4.2): for a fixed pointing task y, find the joint configuration q on the constraint
//! manifold Ψ(q, y) = 0 that is a local minimum of the criterion h along the one redundant
//! coordinate φz — h = cond(J_x⁻¹) for the hexapod (Cardan rates, DESIGN.md §2), h = cond(J_x)
//! (analytic Jacobian, Cardan rates) for the serial arm. This is the offline reference of
//! Sec. 6.1 ("an optimal pose for drilling"); the trajectory-level scheme is `nullspace`.
//!
//! # Methods ([`Method`])
//! - [`Method::Newton`]: eq. 6, q ← q − Ψ_q^#Ψ + N·(−K·h*_qᵀ), with the two-evaluation φz
//!   quotient (eq. 16 serial, eq. 28 hexapod): Δx = (0, …, 0, Δφz), Δq = J̃x⁻¹Δx,
//!   ∂h/∂φz ≈ (h(q + Δq, x + Δx) − h(q, x))/Δφz, and h*_q = (∂h/∂φz)·∂φz/∂q (eq. 14/29).
//!   For the serial arm ∂φz/∂q is the last row of J_x (eq. 14). For the hexapod there is no
//!   J_x in full joint space; we use the minimum-norm left inverse of J̃₆ = J̃x⁻¹·e6, i.e.
//!   **h*_q = (∂h/∂φz)·J̃₆ᵀ/‖J̃₆‖²**. Both give N·h*_qᵀ = (∂h/∂φz)·J̃₆/‖J̃₆‖², which equals
//!   N·h_qᵀ of the true gradient (eq. 15). The authors' element-wise division Δh/Δq_i is
//!   n_q times this after projection (DESIGN.md §4): to reuse one of their gains here, multiply
//!   it by n_q (36 hexapod, 6 serial). The hexapod criterion depends on x alone (J_x⁻¹ is built
//!   from the leg directions of the closed-form IK), so h(q + Δq, x + Δx) = cond_at(x + Δx).
//! - [`Method::NewtonGeneral`]: eq. 6 with the per-joint difference quotient (eq. 9/27,
//!   n_q + 1 evaluations of h as a function of q alone: `cond_of_q` for the hexapod) and the
//!   dense projector N = I − Ψ_q^#Ψ_q.
//! - [`Method::Search`] (hexapod only): a bounded 1-D search over φz on the closed-form IK
//!   (`cond_at`): march downhill from the start φz with growing, capped steps until h rises
//!   (this brackets the nearest local minimum downhill), then Brent's method to tolerance.
//!
//! In all Newton variants Ψ_q^# = Ψ_qᵀ(Ψ_qΨ_qᵀ)⁻¹ comes from a fixed-size Cholesky
//! factorisation and N = I − Ψ_q^#Ψ_q is formed densely (n_q × n_q).
//!
//! # Step-size control
//! Every accepted iterate lies on the manifold: the start is first corrected (q ← q − Ψ_q^#Ψ,
//! eq. 6 without the nullspace term) until ‖Ψ‖∞ ≤ `task_tol`; each nullspace step
//! −K·N·h_qᵀ is followed by the same correction, and only then is h compared. The step's φz
//! change (∂φz/∂q·Δq) is clamped to `max_step_rad`; a step that does not lower h is rejected
//! and the effective gain halved; an accepted one grows the gain by `gain_growth`. The iterate
//! stops as converged when |∂h/∂φz| ≤ `grad_tol`·max(h, 1) (per rad) and the last accepted
//! change of h (or, at a start that is already stationary, the first-order change the next
//! step would make) is ≤ `h_tol`·max(h, 1). If `max_rejections` halvings in a row find no
//! decrease, it stops, converged if the gradient test holds. Every loop has a cap
//! (`max_iterations` nullspace steps, `max_task_iterations` corrections per step,
//! `max_rejections` consecutive halvings); hitting a cap returns the best iterate with
//! `converged = false`, not an error.
//!
//! # What it may not do
//! No heap allocation (all buffers are fixed-size values owned by [`PoseOptimizer`], built once),
//! no I/O, no panics: failures are [`PoseOptError`] values. It does not handle joint limits
//! (the criterion is the condition number only), and it only finds the *local* minimum the
//! start leads to; a global search over φz is the sweep's job.

use motiongen_kinematics::criteria::cond6;
use motiongen_kinematics::hexapod::HexapodModel;
use motiongen_kinematics::serial::SerialModel;
use motiongen_kinematics::KinError;
use nalgebra::{Cholesky, SMatrix, SVector, Vector5, Vector6};

/// The hexapod's joint count and reduced-constraint count.
const HEX_NQ: usize = motiongen_kinematics::hexapod::NQ;
const HEX_NPSI: usize = HEX_NQ - 1;
/// The serial arm's joint count and reduced-constraint count.
const SER_NQ: usize = motiongen_kinematics::serial::N_JOINTS;
const SER_NPSI: usize = SER_NQ - 1;

/// Which scheme [`PoseOptimizer::optimize`] runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Method {
    /// Eq. 6 with the two-evaluation φz quotient (eq. 16 / 28).
    Newton,
    /// Eq. 6 with the per-joint quotient (eq. 9 / 27, n_q + 1 evaluations).
    NewtonGeneral,
    /// Bounded bracket + Brent search over φz on the closed-form IK (hexapod only).
    Search,
}

/// Which difference quotient [`PoseOptimizer::projected_gradient`] uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GradientScheme {
    /// h*_q = (∂h/∂φz)·∂φz/∂q from the φz quotient (2 evaluations).
    PhiZQuotient,
    /// h_q from the per-joint quotient (n_q + 1 evaluations).
    PerJoint,
}

/// Parameters of the pose optimisation (checked by [`PoseOptParams::validate`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseOptParams {
    /// Cap on the nullspace steps (accepted and rejected) of the Newton schemes, and on the
    /// bracket and Brent iterations (each) of the search.
    pub max_iterations: u32,
    /// Cap on the task-correction iterations q ← q − Ψ_q^#Ψ per step.
    pub max_task_iterations: u32,
    /// Cap on consecutive rejected (halved) steps.
    pub max_rejections: u32,
    /// The manifold tolerance ‖Ψ‖∞ every accepted iterate meets (m and rad).
    pub task_tol: f64,
    /// Initial nullspace gain K (minimum-norm gradient scaling, see the module docs).
    pub gain: f64,
    /// Upper bound of the adaptive gain.
    pub gain_max: f64,
    /// Factor (≥ 1) applied to the gain after an accepted step.
    pub gain_growth: f64,
    /// Largest |Δφz| of one nullspace step, rad.
    pub max_step_rad: f64,
    /// Δφz of the φz quotient, rad.
    pub fd_step_phi_z_rad: f64,
    /// Δq_i of the per-joint quotient (rad for revolute, m for prismatic joints).
    pub fd_step_q: f64,
    /// Relative criterion change below which (together with `grad_tol`) the iterate converged.
    pub h_tol: f64,
    /// Relative gradient bound: converged needs |∂h/∂φz| ≤ grad_tol·max(h, 1) (per rad).
    pub grad_tol: f64,
    /// First step of the search's downhill march, rad (also the probe for the direction).
    pub search_initial_step_rad: f64,
    /// Largest step of the search's downhill march, rad (keeps it from jumping a minimum).
    pub search_max_step_rad: f64,
    /// Absolute φz tolerance of the Brent stage, rad.
    pub search_tol_rad: f64,
}

const DEG: f64 = core::f64::consts::PI / 180.0;

impl Default for PoseOptParams {
    fn default() -> Self {
        Self {
            max_iterations: 500,
            max_task_iterations: 20,
            max_rejections: 40,
            task_tol: 1e-13,
            gain: 1.0,
            gain_max: 1e6,
            gain_growth: 1.5,
            max_step_rad: 2.0 * DEG,
            fd_step_phi_z_rad: 1e-6,
            fd_step_q: 1e-6,
            h_tol: 1e-9,
            grad_tol: 1e-4,
            search_initial_step_rad: 0.5 * DEG,
            search_max_step_rad: 5.0 * DEG,
            search_tol_rad: 1e-7,
        }
    }
}

impl PoseOptParams {
    /// Check ranges: caps ≥ 1, tolerances, steps and gains positive and finite, growth ≥ 1.
    pub fn validate(&self) -> Result<(), PoseOptError> {
        let pos = |v: f64| v > 0.0 && v.is_finite();
        let ok = self.max_iterations >= 1
            && self.max_task_iterations >= 1
            && self.max_rejections >= 1
            && pos(self.task_tol)
            && pos(self.gain)
            && pos(self.gain_max)
            && self.gain_max >= self.gain
            && self.gain_growth >= 1.0
            && self.gain_growth.is_finite()
            && pos(self.max_step_rad)
            && pos(self.fd_step_phi_z_rad)
            && self.fd_step_phi_z_rad < 0.1
            && pos(self.fd_step_q)
            && self.fd_step_q < 0.1
            && pos(self.h_tol)
            && pos(self.grad_tol)
            && pos(self.search_initial_step_rad)
            && pos(self.search_max_step_rad)
            && self.search_max_step_rad >= self.search_initial_step_rad
            && pos(self.search_tol_rad);
        if ok {
            Ok(())
        } else {
            Err(PoseOptError::InvalidParams)
        }
    }
}

/// Why a pose optimisation failed. Small, `Copy`, with a stable numeric code.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u16)]
pub enum PoseOptError {
    /// A parameter is out of range ([`PoseOptParams::validate`]).
    InvalidParams = 1,
    /// The task or the start configuration contains NaN or ±∞.
    NonFinite = 2,
    /// A kinematic evaluation failed at the start (gimbal lock, degenerate or type-I pose).
    Kinematics = 3,
    /// Ψ_qΨ_qᵀ is not positive definite at the start (Ψ_q rank deficient).
    SingularConstraints = 4,
    /// The start could not be brought onto the manifold within `max_task_iterations`.
    TaskNotConverged = 5,
    /// The criterion is not finite at the (corrected) start.
    CriterionUndefined = 6,
    /// The method is not available for this robot ([`Method::Search`] needs a closed-form IK).
    MethodUnsupported = 7,
    /// The task's φy is within the gimbal-lock margin of ±90° (|cos φy| < 1e-6).
    GimbalLock = 8,
}

impl PoseOptError {
    /// Stable numeric code.
    pub const fn code(self) -> u16 {
        self as u16
    }
    /// One-line description.
    pub const fn describe(self) -> &'static str {
        match self {
            Self::InvalidParams => "pose optimisation parameters out of range",
            Self::NonFinite => "task or start configuration not finite",
            Self::Kinematics => "kinematics failed at the start configuration",
            Self::SingularConstraints => "constraint Jacobian Psi_q rank deficient",
            Self::TaskNotConverged => "start could not be brought onto the task manifold",
            Self::CriterionUndefined => "criterion not finite at the start",
            Self::MethodUnsupported => "method not available for this robot",
            Self::GimbalLock => "task at Cardan gimbal lock (phi_y near +-90 deg)",
        }
    }
}

impl core::fmt::Display for PoseOptError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.describe())
    }
}

impl std::error::Error for PoseOptError {}

impl From<KinError> for PoseOptError {
    fn from(e: KinError) -> Self {
        match e {
            KinError::NonFinite => Self::NonFinite,
            KinError::GimbalLock => Self::GimbalLock,
            _ => Self::Kinematics,
        }
    }
}

/// The outcome of one optimisation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseResult<const N: usize> {
    /// Final joint configuration (rad, m).
    pub q: SVector<f64, N>,
    /// Final operational coordinates x = (y, φz), with the optimised φz (m, rad).
    pub x: Vector6<f64>,
    /// Criterion at the final configuration.
    pub h: f64,
    /// ∂h/∂φz at the final configuration, 1/rad (0 where the method does not compute it).
    pub dh_dphi_z: f64,
    /// Iterations: every eq.-6 update of q (nullspace steps and task corrections) for the
    /// Newton schemes; bracket steps plus Brent iterations for the search.
    pub iterations: u32,
    /// Nullspace steps accepted (Newton schemes) or 0.
    pub accepted_steps: u32,
    /// Nullspace steps rejected because h did not decrease (Newton schemes) or 0.
    pub rejected_steps: u32,
    /// Number of evaluations of h.
    pub evaluations: u32,
    /// ‖Ψ(q, y)‖∞ at the final configuration.
    pub residual: f64,
    /// Largest ‖Ψ‖∞ over all accepted iterates (the corrected start included).
    pub max_residual: f64,
    /// Whether the convergence test was met (false: a cap stopped the loop).
    pub converged: bool,
}

/// One accepted iterate, handed to the observer of [`PoseOptimizer::optimize_observed`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseIterate<const N: usize> {
    /// Accepted-step index (0 = the corrected start).
    pub step: u32,
    /// Joint configuration.
    pub q: SVector<f64, N>,
    /// Redundant coordinate φz, rad.
    pub phi_z_rad: f64,
    /// Criterion.
    pub h: f64,
    /// ‖Ψ‖∞.
    pub residual: f64,
}

/// Criterion gradient at a manifold configuration (see [`PoseOptimizer::projected_gradient`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProjectedGradient<const N: usize> {
    /// Criterion at q.
    pub h: f64,
    /// The unprojected joint-space gradient (h_q or h*_q, as a column).
    pub g: SVector<f64, N>,
    /// N·g.
    pub n_g: SVector<f64, N>,
    /// ∂h/∂φz = g·J̃₆, 1/rad.
    pub dh_dphi_z: f64,
    /// Evaluations of h used.
    pub evaluations: u32,
}

/// What the optimiser needs from a robot model with one degree of task redundancy: the reduced
/// constraints, the redundancy direction, and the criterion. Implemented for [`HexapodModel`]
/// (N = 36, M = 35) and [`SerialModel`] (N = 6, M = 5).
pub trait PoseProblem<const N: usize, const M: usize> {
    /// Ψ(q, y).
    fn psi(&self, q: &SVector<f64, N>, y: &Vector5<f64>) -> SVector<f64, M>;
    /// Ψ_q(q, y).
    fn psi_q(&self, q: &SVector<f64, N>, y: &Vector5<f64>) -> Option<SMatrix<f64, M, N>>;
    /// The redundant coordinate φz implied by q (rad).
    fn phi_z(&self, q: &SVector<f64, N>) -> f64;
    /// (∂q/∂φz = J̃x⁻¹·e6, ∂φz/∂q as a column) at a manifold configuration q.
    fn redundancy(
        &self,
        q: &SVector<f64, N>,
        y: &Vector5<f64>,
    ) -> Option<(SVector<f64, N>, SVector<f64, N>)>;
    /// h(q, x) of the φz quotient, with x = (y, φz): +∞ where undefined.
    fn h_qx(&self, q: &SVector<f64, N>, y: &Vector5<f64>, phi_z: f64) -> f64;
    /// h(q) as a function of the joints alone (per-joint quotient): +∞ where undefined.
    fn h_q(&self, q: &SVector<f64, N>) -> f64;
    /// The closed-form IK for x, if the robot has one (for [`Method::Search`]).
    fn ik_q(&self, _x: &Vector6<f64>) -> Option<SVector<f64, N>> {
        None
    }
    /// Whether [`Method::Search`] is available.
    fn has_closed_form_ik(&self) -> bool {
        false
    }
}

#[inline]
fn task_x(y: &Vector5<f64>, phi_z: f64) -> Vector6<f64> {
    Vector6::new(y[0], y[1], y[2], y[3], y[4], phi_z)
}

/// Finite inputs, task away from the Cardan gimbal lock.
fn check_inputs<const N: usize>(y: &Vector5<f64>, q: &SVector<f64, N>) -> Result<(), PoseOptError> {
    if !(y.iter().all(|v| v.is_finite()) && q.iter().all(|v| v.is_finite())) {
        return Err(PoseOptError::NonFinite);
    }
    if y[4].cos().abs() < 1e-6 {
        return Err(PoseOptError::GimbalLock);
    }
    Ok(())
}

#[inline]
fn finite_or_inf(h: f64) -> f64 {
    if h.is_finite() {
        h
    } else {
        f64::INFINITY
    }
}

impl PoseProblem<HEX_NQ, HEX_NPSI> for HexapodModel {
    fn psi(&self, q: &SVector<f64, HEX_NQ>, y: &Vector5<f64>) -> SVector<f64, HEX_NPSI> {
        HexapodModel::psi(self, q, y)
    }
    fn psi_q(
        &self,
        q: &SVector<f64, HEX_NQ>,
        y: &Vector5<f64>,
    ) -> Option<SMatrix<f64, HEX_NPSI, HEX_NQ>> {
        Some(self.psi_derivatives(q, y).0)
    }
    fn phi_z(&self, q: &SVector<f64, HEX_NQ>) -> f64 {
        self.pose_from_q(q)[5]
    }
    fn redundancy(
        &self,
        q: &SVector<f64, HEX_NQ>,
        y: &Vector5<f64>,
    ) -> Option<(SVector<f64, HEX_NQ>, SVector<f64, HEX_NQ>)> {
        let pose = self.ik(&task_x(y, self.phi_z(q))).ok()?;
        let j6 = self.jtilde_inv_phiz(&pose).ok()?;
        let nn = j6.norm_squared();
        if !(nn > 0.0 && nn.is_finite()) {
            return None;
        }
        Some((j6, j6 / nn))
    }
    fn h_qx(&self, _q: &SVector<f64, HEX_NQ>, y: &Vector5<f64>, phi_z: f64) -> f64 {
        match self.cond_at(&task_x(y, phi_z)) {
            Ok((h, _)) => finite_or_inf(h),
            Err(_) => f64::INFINITY,
        }
    }
    fn h_q(&self, q: &SVector<f64, HEX_NQ>) -> f64 {
        finite_or_inf(self.cond_of_q(q))
    }
    fn ik_q(&self, x: &Vector6<f64>) -> Option<SVector<f64, HEX_NQ>> {
        self.ik(x).ok().map(|p| p.q)
    }
    fn has_closed_form_ik(&self) -> bool {
        true
    }
}

impl PoseProblem<SER_NQ, SER_NPSI> for SerialModel {
    fn psi(&self, q: &Vector6<f64>, y: &Vector5<f64>) -> Vector5<f64> {
        SerialModel::psi(self, q, y)
    }
    fn psi_q(&self, q: &Vector6<f64>, y: &Vector5<f64>) -> Option<SMatrix<f64, 5, 6>> {
        SerialModel::psi_q(self, q, y).ok()
    }
    fn phi_z(&self, q: &Vector6<f64>) -> f64 {
        self.fk_x(q)[5]
    }
    fn redundancy(
        &self,
        q: &Vector6<f64>,
        _y: &Vector5<f64>,
    ) -> Option<(Vector6<f64>, Vector6<f64>)> {
        let jx = self.jacobian_x(q).ok()?;
        let j6 = jx.lu().solve(&Vector6::ith(5, 1.0))?;
        if !j6.iter().all(|v| v.is_finite()) {
            return None;
        }
        Some((j6, jx.row(5).transpose()))
    }
    fn h_qx(&self, q: &Vector6<f64>, _y: &Vector5<f64>, _phi_z: f64) -> f64 {
        self.h_q(q)
    }
    fn h_q(&self, q: &Vector6<f64>) -> f64 {
        match self.jacobian_x(q) {
            Ok(j) => finite_or_inf(cond6(&j)),
            Err(_) => f64::INFINITY,
        }
    }
}

/// Fixed-size buffers of the Newton schemes.
#[derive(Clone, Copy, Debug)]
struct Workspace<const N: usize, const M: usize> {
    /// Ψ_q at the last corrected q.
    psi_q: SMatrix<f64, M, N>,
    /// Ψ_q^# at the same q.
    pinv: SMatrix<f64, N, M>,
    /// N = I − Ψ_q^#Ψ_q (formed by [`PoseOptimizer::form_projector`]).
    proj: SMatrix<f64, N, N>,
}

/// Why an internal correction failed (mapped to [`PoseOptError`] at the start, to a rejection
/// for a trial step).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum CorrectError {
    Derivative,
    Singular,
    NotConverged,
    NonFinite,
}

impl From<CorrectError> for PoseOptError {
    fn from(e: CorrectError) -> Self {
        match e {
            CorrectError::Derivative => Self::Kinematics,
            CorrectError::Singular => Self::SingularConstraints,
            CorrectError::NotConverged => Self::TaskNotConverged,
            CorrectError::NonFinite => Self::NonFinite,
        }
    }
}

/// Position-level IK with nullspace optimisation for one robot. Built once ([`Self::new`]);
/// owns its model copy, parameters and every matrix buffer (for the hexapod Ψ_q is 35 × 36,
/// Ψ_q^# 36 × 35 and N 36 × 36 — about 30 kB: keep the optimiser in a struct or a `Box` the
/// caller owns rather than on a small thread stack). No call allocates.
#[derive(Clone, Debug)]
pub struct PoseOptimizer<R, const N: usize, const M: usize> {
    model: R,
    params: PoseOptParams,
    ws: Workspace<N, M>,
}

/// The optimiser for the 6-UPS hexapod (q ∈ R³⁶, Ψ ∈ R³⁵).
pub type HexapodPoseOptimizer = PoseOptimizer<HexapodModel, HEX_NQ, HEX_NPSI>;
/// The optimiser for a 6R serial arm (q ∈ R⁶, Ψ ∈ R⁵).
pub type SerialPoseOptimizer = PoseOptimizer<SerialModel, SER_NQ, SER_NPSI>;

/// The state of the Newton iteration at an accepted iterate.
#[derive(Clone, Copy, Debug)]
struct Accepted<const N: usize> {
    q: SVector<f64, N>,
    h: f64,
    residual: f64,
}

/// A gradient at an iterate.
#[derive(Clone, Copy, Debug)]
struct Gradient<const N: usize> {
    g: SVector<f64, N>,
    n_g: SVector<f64, N>,
    dh_dphi_z: f64,
    dphi_dq: SVector<f64, N>,
}

/// Counters of one run.
#[derive(Clone, Copy, Debug, Default)]
struct Counters {
    iterations: u32,
    evaluations: u32,
}

impl<R, const N: usize, const M: usize> PoseOptimizer<R, N, M>
where
    R: PoseProblem<N, M> + Copy,
{
    /// Build the optimiser (validates the parameters).
    pub fn new(model: &R, params: &PoseOptParams) -> Result<Self, PoseOptError> {
        params.validate()?;
        Ok(Self {
            model: *model,
            params: *params,
            ws: Workspace {
                psi_q: SMatrix::zeros(),
                pinv: SMatrix::zeros(),
                proj: SMatrix::identity(),
            },
        })
    }

    /// The model.
    pub fn model(&self) -> &R {
        &self.model
    }

    /// The parameters.
    pub fn params(&self) -> &PoseOptParams {
        &self.params
    }

    /// Replace the parameters (validated; the workspace is kept).
    pub fn set_params(&mut self, params: &PoseOptParams) -> Result<(), PoseOptError> {
        params.validate()?;
        self.params = *params;
        Ok(())
    }

    /// Optimise the configuration for task `y` from the start configuration `q0` (which need not
    /// lie on the manifold for the Newton schemes; the search only uses its φz).
    pub fn optimize(
        &mut self,
        y: &Vector5<f64>,
        q0: &SVector<f64, N>,
        method: Method,
    ) -> Result<PoseResult<N>, PoseOptError> {
        self.optimize_observed(y, q0, method, &mut |_| {})
    }

    /// [`Self::optimize`], calling `observer` with every accepted iterate of the Newton schemes
    /// (the corrected start first). The search does not call it.
    pub fn optimize_observed<F>(
        &mut self,
        y: &Vector5<f64>,
        q0: &SVector<f64, N>,
        method: Method,
        observer: &mut F,
    ) -> Result<PoseResult<N>, PoseOptError>
    where
        F: FnMut(&PoseIterate<N>),
    {
        check_inputs(y, q0)?;
        match method {
            Method::Newton | Method::NewtonGeneral => self.newton(y, q0, method, observer),
            Method::Search => {
                if !self.model.has_closed_form_ik() {
                    return Err(PoseOptError::MethodUnsupported);
                }
                let phi0 = self.model.phi_z(q0);
                self.search(y, phi0)
            }
        }
    }

    /// The criterion gradient at a configuration `q` on (or near) the manifold: corrects q onto
    /// the manifold first (that q is used), then returns g (h_q or h*_q) and N·g. Eq. 15 says
    /// the two schemes' N·g agree.
    pub fn projected_gradient(
        &mut self,
        y: &Vector5<f64>,
        q: &SVector<f64, N>,
        scheme: GradientScheme,
    ) -> Result<ProjectedGradient<N>, PoseOptError> {
        check_inputs(y, q)?;
        let mut qc = *q;
        let mut cnt = Counters::default();
        self.correct(&mut qc, y, &mut cnt)?;
        let method = match scheme {
            GradientScheme::PhiZQuotient => Method::Newton,
            GradientScheme::PerJoint => Method::NewtonGeneral,
        };
        let h = self.h_base(&qc, y, method);
        cnt.evaluations += 1;
        if !h.is_finite() {
            return Err(PoseOptError::CriterionUndefined);
        }
        let gr = self
            .gradient(&qc, y, h, method, &mut cnt)
            .ok_or(PoseOptError::Kinematics)?;
        Ok(ProjectedGradient {
            h,
            g: gr.g,
            n_g: gr.n_g,
            dh_dphi_z: gr.dh_dphi_z,
            evaluations: cnt.evaluations,
        })
    }

    /// Newton correction q ← q − Ψ_q^#Ψ until ‖Ψ‖∞ ≤ task_tol. On success the workspace holds
    /// Ψ_q and Ψ_q^# at the returned q. Returns ‖Ψ‖∞.
    fn correct(
        &mut self,
        q: &mut SVector<f64, N>,
        y: &Vector5<f64>,
        cnt: &mut Counters,
    ) -> Result<f64, CorrectError> {
        for _ in 0..=self.params.max_task_iterations {
            let psi = self.model.psi(q, y);
            let r = psi.amax();
            if !r.is_finite() {
                return Err(CorrectError::NonFinite);
            }
            self.ws.psi_q = self.model.psi_q(q, y).ok_or(CorrectError::Derivative)?;
            let a = self.ws.psi_q * self.ws.psi_q.transpose();
            let chol = Cholesky::new(a).ok_or(CorrectError::Singular)?;
            // (Ψ_qΨ_qᵀ)⁻¹Ψ_q, transposed: Ψ_q^# = Ψ_qᵀ(Ψ_qΨ_qᵀ)⁻¹.
            self.ws.pinv = chol.solve(&self.ws.psi_q).transpose();
            if r <= self.params.task_tol {
                return Ok(r);
            }
            *q -= self.ws.pinv * psi;
            cnt.iterations += 1;
        }
        Err(CorrectError::NotConverged)
    }

    /// N = I − Ψ_q^#Ψ_q from the workspace.
    fn form_projector(&mut self) {
        self.ws.proj = SMatrix::<f64, N, N>::identity() - self.ws.pinv * self.ws.psi_q;
    }

    /// The criterion the method compares iterates with.
    fn h_base(&self, q: &SVector<f64, N>, y: &Vector5<f64>, method: Method) -> f64 {
        match method {
            Method::NewtonGeneral => self.model.h_q(q),
            _ => self.model.h_qx(q, y, self.model.phi_z(q)),
        }
    }

    /// Gradient at the corrected q (the workspace holds Ψ_q^# there). Forms N.
    fn gradient(
        &mut self,
        q: &SVector<f64, N>,
        y: &Vector5<f64>,
        h: f64,
        method: Method,
        cnt: &mut Counters,
    ) -> Option<Gradient<N>> {
        let (dq_dphi, dphi_dq) = self.model.redundancy(q, y)?;
        let g = match method {
            Method::NewtonGeneral => {
                let d = self.params.fd_step_q;
                let mut g = SVector::<f64, N>::zeros();
                for i in 0..N {
                    let mut qi = *q;
                    qi[i] += d;
                    g[i] = (self.model.h_q(&qi) - h) / d;
                }
                cnt.evaluations += N as u32;
                g
            }
            _ => {
                let d = self.params.fd_step_phi_z_rad;
                let phi = self.model.phi_z(q);
                let h1 = self.model.h_qx(&(q + dq_dphi * d), y, phi + d);
                cnt.evaluations += 1;
                dphi_dq * ((h1 - h) / d)
            }
        };
        if !g.iter().all(|v| v.is_finite()) {
            return None;
        }
        self.form_projector();
        let n_g = self.ws.proj * g;
        Some(Gradient {
            g,
            n_g,
            dh_dphi_z: g.dot(&dq_dphi),
            dphi_dq,
        })
    }

    fn newton<F>(
        &mut self,
        y: &Vector5<f64>,
        q0: &SVector<f64, N>,
        method: Method,
        observer: &mut F,
    ) -> Result<PoseResult<N>, PoseOptError>
    where
        F: FnMut(&PoseIterate<N>),
    {
        let p = self.params;
        let mut cnt = Counters::default();
        let mut q = *q0;
        let residual = self.correct(&mut q, y, &mut cnt)?;
        let h = self.h_base(&q, y, method);
        cnt.evaluations += 1;
        if !h.is_finite() {
            return Err(PoseOptError::CriterionUndefined);
        }
        let mut cur = Accepted { q, h, residual };
        let mut max_residual = residual;
        let mut accepted = 0u32;
        let mut rejected = 0u32;
        let mut steps = 0u32;
        let mut gain = p.gain;
        let mut last_dh = f64::INFINITY;
        let mut dh_dphi = 0.0;
        let mut converged = false;
        observer(&PoseIterate {
            step: 0,
            q: cur.q,
            phi_z_rad: self.model.phi_z(&cur.q),
            h: cur.h,
            residual: cur.residual,
        });
        'outer: while steps < p.max_iterations {
            // The workspace holds Ψ_q^# at cur.q (set by the last successful correction).
            let Some(gr) = self.gradient(&cur.q, y, cur.h, method, &mut cnt) else {
                break;
            };
            let n_g = gr.n_g;
            dh_dphi = gr.dh_dphi_z;
            let scale = cur.h.max(1.0);
            // φz change per unit gain of the step −N·g.
            let rate = -gr.dphi_dq.dot(&n_g);
            if !rate.is_finite() {
                break;
            }
            // The change the next step would make (first order): lets a start that already is
            // stationary stop without a round of rejected steps.
            let predicted = dh_dphi.abs() * (gain * rate.abs()).min(p.max_step_rad);
            if dh_dphi.abs() <= p.grad_tol * scale
                && (last_dh <= p.h_tol * scale || predicted <= p.h_tol * scale)
            {
                converged = true;
                break;
            }
            if rate == 0.0 {
                break;
            }
            let mut consecutive = 0u32;
            loop {
                let k = gain.min(p.max_step_rad / rate.abs());
                let mut qt = cur.q - n_g * k;
                steps += 1;
                cnt.iterations += 1;
                let trial = match self.correct(&mut qt, y, &mut cnt) {
                    Ok(r) => {
                        let ht = self.h_base(&qt, y, method);
                        cnt.evaluations += 1;
                        Some((r, ht))
                    }
                    Err(_) => None,
                };
                if let Some((r, ht)) = trial {
                    if ht < cur.h {
                        last_dh = cur.h - ht;
                        cur = Accepted {
                            q: qt,
                            h: ht,
                            residual: r,
                        };
                        max_residual = max_residual.max(r);
                        accepted += 1;
                        gain = (k * p.gain_growth).min(p.gain_max);
                        observer(&PoseIterate {
                            step: accepted,
                            q: cur.q,
                            phi_z_rad: self.model.phi_z(&cur.q),
                            h: cur.h,
                            residual: r,
                        });
                        continue 'outer;
                    }
                }
                rejected += 1;
                consecutive += 1;
                gain = 0.5 * k;
                if consecutive >= p.max_rejections || steps >= p.max_iterations {
                    // No decrease found: a stationary point up to the FD accuracy, or stuck.
                    converged = dh_dphi.abs() <= p.grad_tol * scale;
                    // Restore the workspace at cur.q for consistency of later calls.
                    let mut qc = cur.q;
                    let _ = self.correct(&mut qc, y, &mut cnt);
                    break 'outer;
                }
            }
        }
        let residual_final = self.model.psi(&cur.q, y).amax();
        Ok(PoseResult {
            q: cur.q,
            x: task_x(y, self.model.phi_z(&cur.q)),
            h: cur.h,
            dh_dphi_z: dh_dphi,
            iterations: cnt.iterations,
            accepted_steps: accepted,
            rejected_steps: rejected,
            evaluations: cnt.evaluations,
            residual: residual_final,
            max_residual: max_residual.max(residual_final),
            converged,
        })
    }

    /// Bracket the nearest local minimum of h(φz) = cond_at(y, φz) downhill from `phi0`, then
    /// Brent's method.
    fn search(&mut self, y: &Vector5<f64>, phi0: f64) -> Result<PoseResult<N>, PoseOptError> {
        let p = self.params;
        let model = self.model;
        let q_dummy = SVector::<f64, N>::zeros();
        let mut evals = 0u32;
        let mut f = |phi: f64| {
            evals += 1;
            model.h_qx(&q_dummy, y, phi)
        };
        let f0 = f(phi0);
        if !f0.is_finite() {
            return Err(PoseOptError::CriterionUndefined);
        }
        let s = p.search_initial_step_rad;
        let (fp, fm) = (f(phi0 + s), f(phi0 - s));
        let mut iterations = 0u32;
        // Bracket (a, b, c) with b between a and c, f(b) < f(a), f(b) ≤ f(c).
        let (a, b, c, fb) = if fp >= f0 && fm >= f0 {
            (phi0 - s, phi0, phi0 + s, f0)
        } else {
            let dir = if fp < fm { 1.0 } else { -1.0 };
            let (mut a, mut b) = (phi0, phi0 + dir * s);
            let mut fb = fp.min(fm);
            let mut step = s;
            let mut found = None;
            while iterations < p.max_iterations {
                iterations += 1;
                step = (step * GOLDEN).min(p.search_max_step_rad);
                let c = b + dir * step;
                let fc = f(c);
                if fc >= fb {
                    found = Some((a, b, c, fb));
                    break;
                }
                a = b;
                b = c;
                fb = fc;
            }
            match found {
                Some(v) => v,
                // Cap reached while still going downhill: report the best point so far.
                None => {
                    return self.search_result(y, b, fb, iterations, evals, false);
                }
            }
        };
        let (lo, hi) = if a < c { (a, c) } else { (c, a) };
        let br = brent(&mut f, lo, hi, b, fb, p.search_tol_rad, p.max_iterations);
        iterations += br.iterations;
        self.search_result(y, br.x, br.fx, iterations, evals, br.converged)
    }

    fn search_result(
        &self,
        y: &Vector5<f64>,
        phi: f64,
        h: f64,
        iterations: u32,
        evaluations: u32,
        converged: bool,
    ) -> Result<PoseResult<N>, PoseOptError> {
        let x = task_x(y, phi);
        let q = self.model.ik_q(&x).ok_or(PoseOptError::Kinematics)?;
        let residual = self.model.psi(&q, y).amax();
        Ok(PoseResult {
            q,
            x,
            h,
            dh_dphi_z: 0.0,
            iterations,
            accepted_steps: 0,
            rejected_steps: 0,
            evaluations,
            residual,
            max_residual: residual,
            converged,
        })
    }
}

/// Growth factor of the bracket march.
const GOLDEN: f64 = 1.618_033_988_749_895;
/// 1 − 1/golden ratio: Brent's golden-section fraction.
const CGOLD: f64 = 0.381_966_011_250_105;

struct BrentOut {
    x: f64,
    fx: f64,
    iterations: u32,
    converged: bool,
}

/// Brent's minimisation on [a, b] from the interior point `x` (f(x) = `fx` below both ends),
/// absolute tolerance `tol`, at most `max_iter` evaluations of f.
fn brent<F: FnMut(f64) -> f64>(
    f: &mut F,
    mut a: f64,
    mut b: f64,
    x0: f64,
    fx0: f64,
    tol: f64,
    max_iter: u32,
) -> BrentOut {
    let (mut x, mut w, mut v) = (x0, x0, x0);
    let (mut fx, mut fw, mut fv) = (fx0, fx0, fx0);
    let (mut d, mut e) = (0.0f64, 0.0f64);
    for it in 0..max_iter {
        let xm = 0.5 * (a + b);
        let tol1 = tol + 1e-12 * x.abs();
        let tol2 = 2.0 * tol1;
        if (x - xm).abs() <= tol2 - 0.5 * (b - a) {
            return BrentOut {
                x,
                fx,
                iterations: it,
                converged: true,
            };
        }
        let mut golden = true;
        if e.abs() > tol1 {
            // Parabola through (x, fx), (w, fw), (v, fv).
            let r = (x - w) * (fx - fv);
            let mut qq = (x - v) * (fx - fw);
            let mut pp = (x - v) * qq - (x - w) * r;
            qq = 2.0 * (qq - r);
            if qq > 0.0 {
                pp = -pp;
            }
            qq = qq.abs();
            let etemp = e;
            if pp.abs() < (0.5 * qq * etemp).abs() && pp > qq * (a - x) && pp < qq * (b - x) {
                e = d;
                d = pp / qq;
                let u = x + d;
                if u - a < tol2 || b - u < tol2 {
                    d = tol1.copysign(xm - x);
                }
                golden = false;
            }
        }
        if golden {
            e = if x >= xm { a - x } else { b - x };
            d = CGOLD * e;
        }
        let u = if d.abs() >= tol1 {
            x + d
        } else {
            x + tol1.copysign(d)
        };
        let fu = f(u);
        if fu <= fx {
            if u >= x {
                a = x;
            } else {
                b = x;
            }
            v = w;
            fv = fw;
            w = x;
            fw = fx;
            x = u;
            fx = fu;
        } else {
            if u < x {
                a = u;
            } else {
                b = u;
            }
            if fu <= fw || w == x {
                v = w;
                fv = fw;
                w = u;
                fw = fu;
            } else if fu <= fv || v == x || v == w {
                v = u;
                fv = fu;
            }
        }
    }
    BrentOut {
        x,
        fx,
        iterations: max_iter,
        converged: false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn brent_finds_minima_to_tolerance() {
        // Near a minimum f is flat to second order: x is resolvable to about sqrt(eps)·|x|,
        // so the tolerance is 1e-7, not 1e-9.
        let mut n = 0;
        let mut f = |x: f64| {
            n += 1;
            (x - 0.3) * (x - 0.3) + 2.0
        };
        let f0 = f(0.0);
        let out = brent(&mut f, -1.0, 1.0, 0.0, f0, 1e-7, 100);
        assert!(out.converged);
        assert!((out.x - 0.3).abs() < 3e-7, "x = {}", out.x);
        assert!(n < 20, "evaluations {n}");
        let mut g = |x: f64| x.cos();
        let out = brent(&mut g, 2.0, 4.0, 2.5, 2.5f64.cos(), 1e-7, 100);
        assert!(out.converged && (out.x - core::f64::consts::PI).abs() < 3e-7);
        let capped = brent(&mut g, 2.0, 4.0, 2.5, 2.5f64.cos(), 1e-7, 2);
        assert!(!capped.converged && capped.iterations == 2);
    }

    #[test]
    fn params_are_validated() {
        assert!(PoseOptParams::default().validate().is_ok());
        let bad = PoseOptParams {
            gain_growth: 0.5,
            ..Default::default()
        };
        assert_eq!(bad.validate(), Err(PoseOptError::InvalidParams));
        let bad = PoseOptParams {
            task_tol: f64::NAN,
            ..Default::default()
        };
        assert_eq!(bad.validate(), Err(PoseOptError::InvalidParams));
    }
}
