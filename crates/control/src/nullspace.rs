//! The acceleration-level nullspace controller (paper eq. 20/21/25, Fig. 1, DESIGN.md §4): one
//! `step` per sample turns a task setpoint (y, ẏ, ÿ) into joint commands (q, q̇, q̈) that track
//! the task exactly and use the one degree of task redundancy (φz) to lower the criterion
//! h = cond(J_x⁻¹) and a joint-limit potential, inside the q, q̇ and q̈ limits.
//!
//! Built once ([`NullspaceController::new`]); every buffer is a fixed-size value owned by the
//! controller, so [`NullspaceController::step`] never allocates, never does I/O, and never
//! panics: failures are [`StepError`] values, and the output is only written when it is valid.
//!
//! # Formulation (hexapod)
//! The constraint manifold of a hexapod is parametrised exactly by (y, φz): q = IK(y, φz) in
//! closed form and q̇ = J̃x⁻¹·(ẏ, φ̇z). So step 1 of DESIGN.md §4 (correct q onto the manifold,
//! project q̇) is exact: the state is (φz, φ̇z), and every joint-space quantity is evaluated on
//! the manifold. At Ψ = 0 the nullspace of Ψ_q is span(n), n = J̃₆/‖J̃₆‖ with J̃₆ = J̃x⁻¹·e6,
//! and N_q = n·nᵀ (an O(n_q) projector, no SVD). With that:
//! - task acceleration (eq. 20): q̈_T = −Ψ_q^#(Ψ̇_q q̇ + Ψ̇_y ẏ + Ψ_y ÿ) is the minimum-norm joint
//!   acceleration consistent with the task, = (I − n nᵀ)·a₀ with a₀ = J̃x⁻¹(ÿ, 0) + J̃̇x⁻¹ẋ
//!   (tested against the dense eq. 20);
//! - nullspace acceleration q̈_N = N·v (eq. 21) is J̃₆·α_N with α_N = J̃₆ᵀv/‖J̃₆‖²: a φz
//!   acceleration. Total q̈ = a₀ + J̃₆·φ̈z, and φz integrates with constant acceleration.
//!
//! # Gradient and gains (eq. 28, Fig. 1)
//! ∂h/∂φz (y held) is computed one of two ways, [`ControllerParams::gradient`]
//! (the step's phase `criterion_and_gradient`, exposed as
//! [`NullspaceController::criterion_gradient_at`]):
//! - [`GradientMethod::Quotient`] (the authors'): the two-evaluation forward
//!   quotient (h(x + Δx) − h(x))/Δφz with Δx = Δφz·e6, Δφz = `gradient_step_rad`: a second
//!   IK-light evaluation and SVD per step. Its truncation error is ½h''Δφz — up to 2.5·10⁻⁴ of
//!   max(|h'|, h) on the milling path at cond < 10⁴ (near optima, where h' → 0, that is most of
//!   h'), growing like Δφz/distance towards a singularity. Where h(x) or h(x + Δx) is infinite
//!   (numerically exactly singular) it takes a central difference over ±10³Δφz, or ∓10⁶/w
//!   (w = 10³Δφz) from the one finite side, or 0 if both are infinite.
//! - [`GradientMethod::Analytic`] (the default): from the one SVD of M = J_x⁻¹ (U and V: a one-sided
//!   Jacobi warm-started from the previous step's V, [`WarmCond::cond_with_derivative`]; the
//!   same rules as [`motiongen_kinematics::criteria::cond6_with_derivative`]):
//!   ∂h/∂φz = (∂σ₁·σ₆ − σ₁·∂σ₆)/σ₆² with ∂σᵢ = uᵢᵀ(∂M/∂φz)vᵢ, and ∂M/∂φz in closed form from
//!   the leg geometry
//!   ([`HexapodModel::jx_inv_dphiz`]: ∂R/∂φz = [R e_z]×R, so ṗᵢ = R e_z × R bᵢ,
//!   u̇ᵢ = (I − uᵢuᵢᵀ)ṗᵢ/|lᵢ|, row i = (u̇ᵢᵀ, (ṗᵢ × uᵢ + R bᵢ × u̇ᵢ)ᵀT(φ)); T(φ) of the Cardan
//!   rates does not depend on φz). It agrees with a central difference of h to ≤ 10⁻⁶ (relative
//!   to max(|h'|, h·rad⁻¹)) and with the quotient once the latter's ½h''Δφz bias is removed
//!   (tests `analytic_gradient_matches_quotient_and_central_difference_on_the_milling_path`,
//!   `analytic_gradient_falls_back_to_the_quotient_at_the_singularity`).
//!   **Singular points**: where the derivative is not defined — σ₁ or σ₆ repeated (relative gap
//!   below
//!   [`SINGULAR_GAP_MIN`](motiongen_kinematics::criteria::SINGULAR_GAP_MIN): σ_max and σ_min are only Lipschitz where two singular values
//!   cross), σ₆ = 0 or an SVD that did not converge (h = ∞) — and where h ≥
//!   [`ANALYTIC_COND_MAX`] (σ₆ is then rounding noise), the step takes the quotient above with
//!   its fallbacks, so at a type-II singularity both settings give the same step. h itself is
//!   the same σ₁/σ₆ in both to rounding (the SVD that also accumulates U and V rounds
//!   differently in the last bits).
//!
//! The two trajectories agree to the printed figures of the paper tests (sweeps, Sec. 6.1
//! cases, the Table 3 milling runs: same max cond per window, durations and final φz), and the
//! analytic setting is the default. (On the un-scaled milling path with set3 it ends one
//! velocity-limit recovery one sample later than the quotient; that sample's q̇ is 0.38 % over a
//! passive joint's limit, inherited from the infeasible samples before it, and is flagged
//! [`flags::TASK_INFEASIBLE`] like them: a q̇ already beyond its limit makes a sample infeasible
//! whatever its φ̈z.)
//!
//! The joint-space gradient is
//! `gradient_scale`·(∂h/∂φz)·J̃₆/‖J̃₆‖²: with [`GradientScale::Authors`] the factor is n_q (36),
//! which is what the authors' element-wise division Δh/Δq_i amounts to after projection, so the
//! paper's gains keep their meaning; [`GradientScale::MinimumNorm`] uses 1.
//! v_D = −K_D∇h − K_D,lim∇h_lim (velocity level), v_P = −K_P∇h − K_P,lim∇h_lim − K_v·q̇ (the
//! K_v branch is negative: erratum to the printed figure), q̈_N = N v_P + (N v_D|k − N v_D|k−1)/dt.
//! The stored N v_D starts at 0 (the authors' choice: a kick of −K_D·N∇h/dt on the first sample,
//! cut by the acceleration limits) or at the current value ([`DTermStart::Current`], no kick).
//!
//! # Limits (DESIGN.md §4 step 5)
//! With one redundant coordinate every limit is an interval for φ̈z: acceleration limits on
//! q̈ = a₀ + J̃₆φ̈z, velocity limits on the predicted q̇ + q̈·dt (this is q̇_N,max = q̇_max − q̇_T),
//! and position limits on the predicted q together with a braking-distance bound on the
//! velocity. The desired nullspace acceleration is scaled into the intersection (the joint that
//! binds is brought exactly to its limit); the stored D term is wound back by the same factor
//! (anti-windup). An `limit_margin` < 1 keeps the O(dt²) difference between predicted and
//! re-evaluated manifold velocities inside the true limits.
//!
//! # Tracking a planned φz*(t) (DESIGN.md §8, the "global + local" layer)
//! With a reference set ([`NullspaceController::set_reference`], once per sample: φz*, φ̇z*,
//! φ̈z* of a global plan and the plan's own h* there) the demanded φ̈z is a blend of the plan's
//! tracking law and the paper's local law:
//! α_ref = φ̈z* + 2ω·(φ̇z* − φ̇z) + ω²·(φz* − φz) (critically damped, ω = `omega_rad_s`),
//! α = (1 − w)·α_ref + w·α_local with w = clamp((h/h* − 1)/`avoid_band`, 0, 1):
//! on the plan (h ≤ h*) the plan alone decides; where the robot is worse off than planned — a
//! deviation after a feed override, a pause, a disturbance or a re-plan — the paper's gradient
//! law takes over as avoidance, fully once h exceeds h* by `avoid_band`. The limit intervals
//! below apply to α as to the local law. Without a reference the controller is exactly the
//! paper's (the reference is cleared by [`NullspaceController::reset`] and ignored by
//! [`NullspaceController::hold_step`] / [`NullspaceController::brake_step`]).
//!
//! # Actuator space (eq. 25)
//! J_x = (J_x⁻¹)⁻¹, J_y its first five rows, N_θ = I − J_y^#J_y, v_θ from the gradient
//! (∂h/∂φz)·(row 6 of J_x) (eq. 29/30), mapped to all joints as J̃x⁻¹J_x·θ̈_N/‖J̃x⁻¹J_x‖₂
//! (the k′ compensation of Sec. 6.1.2). It needs J_x and so fails near type-II singularities;
//! [`NullspaceSpace::Auto`] uses it only while cond < threshold (the authors' `thresh_ns_qa`).
//!
//! # Robots
//! The controller is generic over the robot ([`PointingController`]`<K, N>`, `K:`
//! [`PointingModel`]): everything above is written in x-space with q = IK(y, φz), J̃x⁻¹ and
//! its velocity product, so the same law runs the hexapod ([`NullspaceController`], closed-form
//! IK, N = 36) and a 6R arm ([`ArmController`], N = 6: the IK is a Newton iteration seeded with
//! the previous command's joints — [`PointingController::set_seed`] gives the start — so it
//! stays on one branch; h = cond(J_x), ∂J_x/∂φz from J̇_x along the self-motion). The
//! joint-space arm controller of `serial_controller` (Newton correction of integrated joints)
//! stays the offline reference for arms.

use crate::interval::Interval;
use motiongen_kinematics::ball;
use motiongen_kinematics::criteria::{cond6, limit_potential, WarmCond};
use motiongen_kinematics::hexapod::{HexapodModel, NQ as HEX_NQ};
use motiongen_kinematics::pointing::{JointLimitArrays, PointingModel};
use motiongen_kinematics::KinError;
use nalgebra::{Matrix5, Matrix5x6, Matrix6, SMatrix, SVector, Vector5, Vector6};

/// One sample of a planned φz*(t) for [`NullspaceController::set_reference`] (SI units).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PhiZReference {
    /// φz*, rad.
    pub phi_z_rad: f64,
    /// φ̇z*, rad/s.
    pub rate_rad_s: f64,
    /// φ̈z*, rad/s².
    pub acc_rad_s2: f64,
    /// h* = cond(J_x⁻¹) of the plan at this sample (the local law blends in above it).
    pub cond: f64,
}

/// How the controller follows a [`PhiZReference`] (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReferenceGains {
    /// Natural frequency ω of the critically damped tracking error, rad/s.
    pub omega_rad_s: f64,
    /// Relative excess of h over the plan's h* at which the paper's local law has fully taken
    /// over (0.25: at h = 1.25·h*).
    pub avoid_band: f64,
}

impl ReferenceGains {
    /// ω = 20 rad/s (a 50 ms time constant, ~ the paper's jerk phases), band 0.25.
    pub const DEFAULT: Self = Self {
        omega_rad_s: 20.0,
        avoid_band: 0.25,
    };

    /// Finite, ω > 0, band > 0.
    pub fn is_valid(&self) -> bool {
        self.omega_rad_s.is_finite()
            && self.omega_rad_s > 0.0
            && self.avoid_band.is_finite()
            && self.avoid_band > 0.0
    }
}

/// A task setpoint in SI units: y = (r_m, φx_rad, φy_rad) and its first two time derivatives.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TaskSetpoint {
    /// Task coordinates y (m, rad).
    pub y: Vector5<f64>,
    /// ẏ (m/s, rad/s).
    pub yd: Vector5<f64>,
    /// ÿ (m/s², rad/s²).
    pub ydd: Vector5<f64>,
}

impl TaskSetpoint {
    /// A setpoint at rest at `y`.
    pub fn at_rest(y: Vector5<f64>) -> Self {
        Self {
            y,
            yd: Vector5::zeros(),
            ydd: Vector5::zeros(),
        }
    }
}

/// Which joint space the nullspace motion is computed in.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum NullspaceSpace {
    /// Full joint space (eq. 21): works through type-II singularities.
    FullJoint,
    /// Actuator space (eq. 25): needs J_x.
    Actuator,
    /// Actuator space while cond(J_x⁻¹) < `cond_threshold`, else full joint space.
    Auto {
        /// The switching threshold (the authors' `thresh_ns_qa`).
        cond_threshold: f64,
    },
}

/// Scaling of the φz-quotient gradient in joint space (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GradientScale {
    /// n_q·(∂h/∂φz)·J̃₆/‖J̃₆‖²: equals the authors' element-wise Δh/Δq_i after projection.
    Authors,
    /// (∂h/∂φz)·J̃₆/‖J̃₆‖²: the minimum-norm gradient.
    MinimumNorm,
}

/// How ∂h/∂φz is computed (see the module docs, "Gradient and gains").
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GradientMethod {
    /// The authors' two-evaluation forward quotient (h(x + Δx) − h(x))/Δφz (eq. 28): a second
    /// IK-light evaluation and SVD per step; O(Δφz) bias.
    Quotient,
    /// (∂σ₁σ₆ − σ₁∂σ₆)/σ₆² with ∂σᵢ = uᵢᵀ(∂J_x⁻¹/∂φz)vᵢ from the one SVD of J_x⁻¹ and the
    /// closed-form ∂J_x⁻¹/∂φz; the quotient where the derivative is not defined. The default.
    Analytic,
}

impl GradientMethod {
    /// The config name ("quotient" | "analytic").
    pub const fn name(self) -> &'static str {
        match self {
            Self::Quotient => "quotient",
            Self::Analytic => "analytic",
        }
    }
    /// Parse a config name.
    pub fn from_name(s: &str) -> Option<Self> {
        match s {
            "quotient" => Some(Self::Quotient),
            "analytic" => Some(Self::Analytic),
            _ => None,
        }
    }
}

/// Initial value of the stored velocity-level D term.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DTermStart {
    /// 0, as the authors' code: first sample gets −K_D·N∇h/dt (cut by the limits).
    Zero,
    /// The value of the first sample: no kick.
    Current,
}

/// Controller parameters (validated by [`ControllerParams::validate`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ControllerParams {
    /// Sample time, s.
    pub dt_s: f64,
    /// Proportional gain on ∇h.
    pub k_p: f64,
    /// Derivative (velocity-level) gain on ∇h.
    pub k_d: f64,
    /// Damping gain on q̇.
    pub k_v: f64,
    /// Proportional gain on the joint-limit potential gradient.
    pub k_p_lim: f64,
    /// Derivative gain on the joint-limit potential gradient.
    pub k_d_lim: f64,
    /// Δφz of the gradient quotient, rad.
    pub gradient_step_rad: f64,
    /// How ∂h/∂φz is computed.
    pub gradient: GradientMethod,
    /// Gradient scaling convention.
    pub gradient_scale: GradientScale,
    /// Nullspace joint space.
    pub space: NullspaceSpace,
    /// Initial D-term memory.
    pub d_term_start: DTermStart,
    /// Fraction (0, 1] of the q̇ and q̈ limits the controller plans with.
    pub limit_margin: f64,
    /// false: no nullspace motion at all (φz held: the non-redundant reference).
    pub redundancy_enabled: bool,
}

impl Default for ControllerParams {
    fn default() -> Self {
        Self {
            dt_s: 1e-3,
            k_p: 0.05,
            k_d: 0.01,
            k_v: 0.03,
            k_p_lim: 0.0,
            k_d_lim: 0.0,
            gradient_step_rad: 1e-6,
            gradient: GradientMethod::Analytic,
            gradient_scale: GradientScale::Authors,
            space: NullspaceSpace::FullJoint,
            d_term_start: DTermStart::Current,
            limit_margin: 0.98,
            redundancy_enabled: true,
        }
    }
}

/// Why parameters are invalid.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ParamError {
    /// dt must be positive and finite.
    SampleTime,
    /// Gains must be finite and ≥ 0.
    NegativeGain,
    /// The gradient step must be positive and small (< 0.1 rad).
    GradientStep,
    /// limit_margin must be in (0, 1].
    LimitMargin,
    /// The model failed its own validation.
    Model,
}

impl ParamError {
    /// One-line description.
    pub const fn describe(self) -> &'static str {
        match self {
            Self::SampleTime => "sample time must be positive and finite",
            Self::NegativeGain => "gains must be finite and >= 0",
            Self::GradientStep => "gradient step must be in (0, 0.1) rad",
            Self::LimitMargin => "limit margin must be in (0, 1]",
            Self::Model => "robot model invalid",
        }
    }
}

impl ControllerParams {
    /// Check ranges.
    pub fn validate(&self) -> Result<(), ParamError> {
        if !(self.dt_s > 0.0 && self.dt_s.is_finite()) {
            return Err(ParamError::SampleTime);
        }
        for g in [self.k_p, self.k_d, self.k_v, self.k_p_lim, self.k_d_lim] {
            if !(g >= 0.0 && g.is_finite()) {
                return Err(ParamError::NegativeGain);
            }
        }
        if !(self.gradient_step_rad > 0.0 && self.gradient_step_rad < 0.1) {
            return Err(ParamError::GradientStep);
        }
        if !(self.limit_margin > 0.0 && self.limit_margin <= 1.0) {
            return Err(ParamError::LimitMargin);
        }
        Ok(())
    }
}

/// Why a step failed. The controller state is unchanged when a step fails.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u16)]
pub enum StepError {
    /// The setpoint contains NaN or ±∞.
    NonFinite = 1,
    /// φy within the gimbal-lock margin.
    GimbalLock = 2,
    /// The kinematics failed (degenerate or type-I singular pose).
    Kinematics = 3,
    /// A leg stroke is outside its limits at this pose for the current φz.
    OutsideWorkspace = 4,
}

impl StepError {
    /// Stable numeric code.
    pub const fn code(self) -> u16 {
        self as u16
    }
    /// One-line description.
    pub const fn describe(self) -> &'static str {
        match self {
            Self::NonFinite => "setpoint not finite",
            Self::GimbalLock => "setpoint at Cardan gimbal lock",
            Self::Kinematics => "kinematics failed at setpoint",
            Self::OutsideWorkspace => "setpoint outside the joint position limits",
        }
    }
}

impl From<KinError> for StepError {
    fn from(e: KinError) -> Self {
        match e {
            KinError::NonFinite => Self::NonFinite,
            KinError::GimbalLock => Self::GimbalLock,
            _ => Self::Kinematics,
        }
    }
}

/// Active-limit flags of a step (bit field, travels in the command message).
pub mod flags {
    /// The acceleration limits cut the nullspace acceleration.
    pub const ACC_LIMIT: u32 = 1;
    /// The velocity limits cut the nullspace acceleration.
    pub const VEL_LIMIT: u32 = 2;
    /// The position limits (with braking distance) cut the nullspace acceleration.
    pub const POS_LIMIT: u32 = 4;
    /// The task alone needs more than the limits allow (best effort applied), or the sample's
    /// q̇ is already beyond a velocity limit (what an earlier infeasible sample left).
    pub const TASK_INFEASIBLE: u32 = 8;
    /// The nullspace motion was computed in actuator space this step.
    pub const ACTUATOR_SPACE: u32 = 16;
    /// cond(J_x⁻¹) above 1e4: near a type-II singularity (degraded, still finite and limited).
    pub const NEAR_SINGULAR: u32 = 32;
}

/// What a step reports besides the command.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepStatus {
    /// Criterion h = cond(J_x⁻¹) at the commanded pose.
    pub h: f64,
    /// Joint-limit potential at the commanded pose.
    pub h_lim: f64,
    /// ∂h/∂φz, 1/rad.
    pub dh_dphiz: f64,
    /// Commanded φz, rad.
    pub phi_z_rad: f64,
    /// φ̇z, rad/s.
    pub phi_z_rate_rad_s: f64,
    /// φ̈z commanded (after the limits), rad/s².
    pub phi_z_acc_rad_s2: f64,
    /// φ̈z the controller asked for before the limits (task + nullspace), rad/s².
    pub phi_z_acc_demand_rad_s2: f64,
    /// [`flags`] bits.
    pub active_limits: u32,
}

/// The joint command of one sample: all `N` joints (hexapod: 36, the 6 actuated ones among
/// them; 6R arm: 6).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointCommandOf<const N: usize> {
    /// All joint positions (rad, m).
    pub q: SVector<f64, N>,
    /// All joint velocities.
    pub qd: SVector<f64, N>,
    /// All joint accelerations.
    pub qdd: SVector<f64, N>,
    /// Full platform pose x including the chosen φz (m, rad).
    pub x: Vector6<f64>,
    /// ẋ (Cardan rates).
    pub xd: Vector6<f64>,
    /// ẍ.
    pub xdd: Vector6<f64>,
}

/// The hexapod's joint command (36 joints).
pub type JointCommand = JointCommandOf<HEX_NQ>;

impl<const N: usize> Default for JointCommandOf<N> {
    fn default() -> Self {
        Self {
            q: SVector::zeros(),
            qd: SVector::zeros(),
            qdd: SVector::zeros(),
            x: Vector6::zeros(),
            xd: Vector6::zeros(),
            xdd: Vector6::zeros(),
        }
    }
}

impl JointCommand {
    /// Actuated positions θ (leg lengths), m.
    pub fn theta(&self) -> Vector6<f64> {
        Vector6::from_fn(|i, _| self.q[6 * i + 2])
    }
    /// θ̇, m/s.
    pub fn thetad(&self) -> Vector6<f64> {
        Vector6::from_fn(|i, _| self.qd[6 * i + 2])
    }
    /// θ̈, m/s².
    pub fn thetadd(&self) -> Vector6<f64> {
        Vector6::from_fn(|i, _| self.qdd[6 * i + 2])
    }
}

/// Distance kept from position limits when planning, m or rad.
pub const POSITION_MARGIN: f64 = 1e-6;

/// Share of the braking φ̈z the joints leave that [`PointingController::set_phi_z_stop_time`]
/// counts on.
pub const PHI_Z_STOP_SHARE: f64 = 0.5;

/// Above this cond(J_x⁻¹) the actuator-space scheme has no J_x to work with.
pub const ACTUATOR_COND_MAX: f64 = 1e12;

/// At and above this cond(J_x⁻¹) [`GradientMethod::Analytic`] uses the quotient: σ₆ carries a
/// relative error of about ε·h (≈ 2·10⁻⁴ here), and at the singularity itself σ₆ is rounding
/// noise; the quotient's fallbacks keep the authors' behaviour there.
pub const ANALYTIC_COND_MAX: f64 = 1e12;

/// The x-space nullspace controller of a pointing robot `K` with `N` joint coordinates (the
/// hexapod, [`NullspaceController`]; a 6R arm, [`ArmController`]). Owns every buffer; `step`
/// does not allocate.
#[derive(Clone, Debug)]
pub struct PointingController<K: PointingModel<N>, const N: usize> {
    model: K,
    limits: JointLimitArrays<N>,
    params: ControllerParams,
    /// Time within which φz must be able to stop, s ([`Self::set_phi_z_stop_time`]; ∞ unless
    /// set).
    phi_z_stop_time_s: f64,
    /// Everything a step changes (see [`StepState`]).
    s: StepState<N>,
}

/// What a step may change in a [`PointingController`]: everything but its model, limits and
/// parameters (about a third of the controller's bytes for the hexapod). A caller that undoes
/// a refused step keeps this instead of a clone of the controller
/// ([`PointingController::step_state`], [`PointingController::set_step_state`]).
#[derive(Clone, Copy, Debug)]
pub struct StepState<const N: usize> {
    phi_z_rad: f64,
    phi_z_rate_rad_s: f64,
    /// Stored N·v_D of the previous sample (joint space).
    nvd_prev: SVector<f64, N>,
    nvd_valid: bool,
    /// The last command (what the robot was told), for stops and holds.
    last: JointCommandOf<N>,
    /// The joints the IK starts from (an iterative IK stays on their branch): the last
    /// command's continued over one sample, or the configured start. Not changed by
    /// [`PointingController::reset`].
    seed_q: SVector<f64, N>,
    /// Right singular vectors of the last step's J_x⁻¹: the warm start of the analytic
    /// gradient's Jacobi SVD (changes its cost, not its result beyond rounding).
    warm_svd: WarmCond,
    has_last: bool,
    steps: u64,
    /// Fraction of the q̈ limits φ̈z is planned within when below `params.limit_margin`
    /// (1 outside [`PointingController::brake_step`]).
    acc_margin: f64,
    /// This step limits a ball joint ([`PointingModel::ball_joints`]) by |ω| and |α| of its
    /// rotation instead of by its three angles' rates (the brake and hold steps of the motion
    /// layer, whose gate checks ball joints so; the paper's `step` plans per angle).
    ball_rows: bool,
    /// φ̈z prescribed for this step ([`PointingController::continue_step`]; None outside it).
    phi_acc_override: Option<f64>,
    /// The plan's φz* at the coming sample and how to follow it (None: the paper's law).
    reference: Option<(PhiZReference, ReferenceGains)>,
}

/// The nullspace controller of the 6-UPS hexapod (the paper's robot).
pub type NullspaceController = PointingController<HexapodModel, HEX_NQ>;

/// The nullspace controller of a 6R arm in x-space (seeded Newton IK).
pub type ArmController = PointingController<
    motiongen_kinematics::serial::SerialModel,
    { motiongen_kinematics::serial::N_JOINTS },
>;

/// Result of evaluating the task part at a pose.
struct TaskEval<P, const N: usize> {
    pose: P,
    j6: SVector<f64, N>,
    nn: f64,
    xd: Vector6<f64>,
    qd: SVector<f64, N>,
    /// q̈ with φ̈z = 0.
    a0: SVector<f64, N>,
}

impl<K: PointingModel<N>, const N: usize> PointingController<K, N> {
    /// Build the controller for `model` with `params`, starting at φz = `phi_z0_rad` at rest.
    /// An iterative IK (arm) starts from zero joints until [`Self::set_seed`].
    pub fn new(model: &K, params: &ControllerParams, phi_z0_rad: f64) -> Result<Self, ParamError> {
        params.validate()?;
        model.check().map_err(|_| ParamError::Model)?;
        if !phi_z0_rad.is_finite() {
            return Err(ParamError::Model);
        }
        Ok(Self {
            model: *model,
            limits: model.limits_of(),
            params: *params,
            phi_z_stop_time_s: f64::INFINITY,
            s: StepState {
                phi_z_rad: phi_z0_rad,
                phi_z_rate_rad_s: 0.0,
                nvd_prev: SVector::zeros(),
                nvd_valid: params.d_term_start == DTermStart::Zero,
                last: JointCommandOf::default(),
                seed_q: SVector::zeros(),
                warm_svd: WarmCond::new(),
                has_last: false,
                steps: 0,
                acc_margin: 1.0,
                ball_rows: false,
                phi_acc_override: None,
                reference: None,
            },
        })
    }

    /// The state a step changes (see [`StepState`]).
    pub fn step_state(&self) -> StepState<N> {
        self.s
    }

    /// Put back a state taken by [`Self::step_state`] (of this controller, with the same model,
    /// limits and parameters): the controller is then as it was when the state was taken.
    pub fn set_step_state(&mut self, s: &StepState<N>) {
        self.s = *s;
    }

    /// The joints the IK starts from (see [`Self::set_seed`]).
    pub fn seed(&self) -> &SVector<f64, N> {
        &self.s.seed_q
    }

    /// Set the joints the IK starts from (an arm's start configuration: its IK stays on this
    /// branch). Every step sets it to its command's joints continued over one sample
    /// (q + q̇·dt + ½q̈·dt²).
    pub fn set_seed(&mut self, q: &SVector<f64, N>) {
        self.s.seed_q = *q;
    }

    /// The model.
    pub fn model(&self) -> &K {
        &self.model
    }
    /// The parameters.
    pub fn params(&self) -> &ControllerParams {
        &self.params
    }
    /// Replace the gains (cold path; state kept).
    pub fn set_params(&mut self, params: &ControllerParams) -> Result<(), ParamError> {
        params.validate()?;
        self.params = *params;
        Ok(())
    }
    /// Current φz, rad.
    pub fn phi_z_rad(&self) -> f64 {
        self.s.phi_z_rad
    }
    /// Current φ̇z, rad/s.
    pub fn phi_z_rate_rad_s(&self) -> f64 {
        self.s.phi_z_rate_rad_s
    }
    /// The last command produced (valid once a step succeeded).
    pub fn last_command(&self) -> Option<&JointCommandOf<N>> {
        self.s.has_last.then_some(&self.s.last)
    }
    /// Number of successful steps.
    pub fn steps(&self) -> u64 {
        self.s.steps
    }

    /// Follow a planned φz* from the next [`Self::step`] on (see the module docs); set it before
    /// every sample (a stale reference is followed as it is), `None` for the paper's law.
    /// A reference that is not finite, or gains that are not valid, clear it.
    pub fn set_reference(&mut self, reference: Option<PhiZReference>, gains: ReferenceGains) {
        self.s.reference = reference
            .filter(|r| {
                r.phi_z_rad.is_finite()
                    && r.rate_rad_s.is_finite()
                    && r.acc_rad_s2.is_finite()
                    && r.cond.is_finite()
                    && r.cond > 0.0
                    && gains.is_valid()
            })
            .map(|r| (r, gains));
    }

    /// The reference in use, if any.
    pub fn reference(&self) -> Option<PhiZReference> {
        self.s.reference.map(|r| r.0)
    }

    /// Keep the redundant coordinate stoppable: each step plans φ̈z so that |φ̇z| of the next
    /// sample is at most what [`PHI_Z_STOP_SHARE`] of the φ̈z the joints' acceleration limits
    /// leave here in the braking direction stops within `seconds` (positive; ∞ — the default —
    /// for no bound): a velocity limit below the joints' acceleration and velocity limits
    /// (where those leave no φ̈z inside it, it is not applied). Not a parameter of the paper's
    /// method: the motion layer sets it so that its brake can stop the nullspace motion within
    /// its budget (`motiongen_motion`).
    pub fn set_phi_z_stop_time(&mut self, seconds: f64) {
        if seconds > 0.0 {
            self.phi_z_stop_time_s = seconds;
        }
    }

    /// Take `cmd` — a command on this controller's manifold that some other code computed (the
    /// motion layer's verified brake) — as if a step had produced it: (φz, φ̇z) become its φz
    /// and φ̇z integrated over one sample with its φ̈z (what a step leaves), it becomes the last
    /// command and the IK's seed its joints continued over one sample. The D-term memory, the
    /// reference and the SVD's warm start are kept (the next step continues from them).
    pub fn adopt(&mut self, cmd: &JointCommandOf<N>) {
        let dt = self.params.dt_s;
        self.s.phi_z_rad = cmd.x[5] + cmd.xd[5] * dt + 0.5 * cmd.xdd[5] * dt * dt;
        self.s.phi_z_rate_rad_s = cmd.xd[5] + cmd.xdd[5] * dt;
        self.s.last = *cmd;
        self.s.seed_q = cmd.q + cmd.qd * dt + cmd.qdd * (0.5 * dt * dt);
        self.s.has_last = true;
    }

    /// Reset the redundant coordinate to (φz, φ̇z) and forget the D-term memory and the
    /// reference.
    pub fn reset(&mut self, phi_z_rad: f64, phi_z_rate_rad_s: f64) {
        self.s.reference = None;
        self.s.phi_z_rad = phi_z_rad;
        self.s.phi_z_rate_rad_s = phi_z_rate_rad_s;
        self.s.nvd_prev = SVector::zeros();
        self.s.nvd_valid = self.params.d_term_start == DTermStart::Zero;
        self.s.has_last = false;
        self.s.warm_svd = WarmCond::new();
    }

    fn eval_task(
        &self,
        sp: &TaskSetpoint,
        phi_z: f64,
        phi_zd: f64,
    ) -> Result<TaskEval<K::Pose, N>, StepError> {
        let x = Vector6::new(sp.y[0], sp.y[1], sp.y[2], sp.y[3], sp.y[4], phi_z);
        let pose = self.model.ik_near(&x, &self.s.seed_q)?;
        let xd = Vector6::new(sp.yd[0], sp.yd[1], sp.yd[2], sp.yd[3], sp.yd[4], phi_zd);
        let xdd_task = Vector6::new(sp.ydd[0], sp.ydd[1], sp.ydd[2], sp.ydd[3], sp.ydd[4], 0.0);
        let m = self.model.task_motion(&pose, &xd, &xdd_task)?;
        let nn = m.j6.norm_squared();
        Ok(TaskEval {
            pose,
            j6: m.j6,
            nn,
            xd,
            qd: m.qd,
            a0: m.qdd,
        })
    }

    /// Joint-limit potential and its gradient over all joints.
    fn limit_potential(&self, q: &SVector<f64, N>) -> (f64, SVector<f64, N>) {
        let mut h = 0.0;
        let mut g = SVector::<f64, N>::zeros();
        for i in 0..N {
            let (hi, gi) = limit_potential(q[i], self.limits.q_min[i], self.limits.q_max[i]);
            h += hi;
            g[i] = gi;
        }
        (h, g)
    }

    /// Phase "gradient": h = cond(J_x⁻¹) at `pose` and ∂h/∂φz by `params.gradient` (see the
    /// module docs): analytic from the one SVD where the derivative is defined and
    /// h < [`ANALYTIC_COND_MAX`], else the quotient with its fallbacks.
    ///
    /// The analytic SVD is a one-sided Jacobi warm-started from the previous step's right
    /// singular vectors (`wc`, [`WarmCond`]): consecutive samples' J_x⁻¹ are close, so one or
    /// two sweeps give U, Σ and V.
    fn criterion_and_gradient(
        &self,
        pose: &K::Pose,
        j6: Option<&SVector<f64, N>>,
        wc: &mut WarmCond,
    ) -> (f64, f64) {
        let jinv = self.model.criterion_matrix(pose);
        let h0 = match self.params.gradient {
            GradientMethod::Analytic => {
                let djinv = match j6 {
                    Some(j6) => self.model.criterion_matrix_dphiz_given(pose, j6),
                    None => self.model.criterion_matrix_dphiz(pose),
                };
                match wc.cond_with_derivative(&jinv, &djinv) {
                    (h0, Some(dh)) if h0 < ANALYTIC_COND_MAX => return (h0, dh),
                    // Where the derivative is not defined: the quotient exactly as the
                    // authors' setting takes it, from the same h (near σ₆ = 0 the Jacobi and
                    // the bidiagonal SVD differ in what they call singular: 1.8e18 vs ∞).
                    _ => cond6(&jinv),
                }
            }
            GradientMethod::Quotient => cond6(&jinv),
        };
        (h0, self.quotient_gradient(K::pose_x(pose), h0))
    }

    /// ∂h/∂φz by the two-evaluation quotient (eq. 28) on the closed-form IK, h0 = h(x).
    fn quotient_gradient(&self, x: &Vector6<f64>, h0: f64) -> f64 {
        let step = self.params.gradient_step_rad;
        let h_at = |phi_z: f64| {
            let mut xx = *x;
            xx[5] = phi_z;
            self.model
                .criterion_near(&xx, &self.s.seed_q)
                .unwrap_or(f64::INFINITY)
        };
        let dh = (h_at(x[5] + step) - h0) / step;
        if dh.is_finite() {
            return dh;
        }
        // Numerically exactly singular here (h = ∞): the slope still points away from the
        // singularity; take it from a wider central difference, or from the finite side.
        let w = 1e3 * step;
        let (hp, hm) = (h_at(x[5] + w), h_at(x[5] - w));
        match (hp.is_finite(), hm.is_finite()) {
            (true, true) => (hp - hm) / (2.0 * w),
            (true, false) => -1e6 / w,
            (false, true) => 1e6 / w,
            (false, false) => 0.0,
        }
    }

    /// h and ∂h/∂φz at the platform pose `x` exactly as [`Self::step`] computes them with the
    /// configured [`GradientMethod`] (cold path: for tests, sweeps and diagnostics; the
    /// analytic SVD cold-started, as the first step after [`Self::reset`] takes it, so the two
    /// agree to the bit).
    pub fn criterion_gradient_at(&self, x: &Vector6<f64>) -> Result<(f64, f64), StepError> {
        let pose = self.model.ik_near(x, &self.s.seed_q)?;
        let mut wc = WarmCond::new();
        Ok(self.criterion_and_gradient(&pose, None, &mut wc))
    }

    /// One sample: setpoint in, command out. On error nothing is written and the state is kept.
    pub fn step(
        &mut self,
        sp: &TaskSetpoint,
        out: &mut JointCommandOf<N>,
    ) -> Result<StepStatus, StepError> {
        if !(sp.y.iter().chain(sp.yd.iter()).chain(sp.ydd.iter())).all(|v| v.is_finite()) {
            return Err(StepError::NonFinite);
        }
        let p = self.params;
        let dt = p.dt_s;
        let te = self.eval_task(sp, self.s.phi_z_rad, self.s.phi_z_rate_rad_s)?;
        let mut q = *K::pose_q(&te.pose);
        if self.s.has_last {
            // Keep unlimited revolute joints continuous: the closed-form IK returns atan2
            // angles in (−π, π]; add the multiple of 2π nearest to the last command.
            for i in 0..N {
                if !K::is_prismatic(i)
                    && !self.limits.q_min[i].is_finite()
                    && !self.limits.q_max[i].is_finite()
                {
                    let tau = core::f64::consts::TAU;
                    q[i] += ((self.s.last.q[i] - q[i]) / tau).round() * tau;
                }
            }
        }
        for i in 0..N {
            if q[i] < self.limits.q_min[i] || q[i] > self.limits.q_max[i] {
                return Err(StepError::OutsideWorkspace);
            }
        }
        let mut warm_svd = self.s.warm_svd;
        let (h0, dh) = self.criterion_and_gradient(&te.pose, Some(&te.j6), &mut warm_svd);
        let (h_lim, g_lim) = self.limit_potential(&q);
        let mut flags_out = 0u32;
        if h0 > 1e4 {
            flags_out |= flags::NEAR_SINGULAR;
        }

        let nn = te.nn.max(1e-300);
        // φz-coordinates of the projected vectors: N·w = J̃₆·(J̃₆ᵀw/‖J̃₆‖²).
        let coord = |w: &SVector<f64, N>| te.j6.dot(w) / nn;
        let mut alpha_task = -coord(&te.a0);

        let use_actuator = match p.space {
            NullspaceSpace::FullJoint => false,
            NullspaceSpace::Actuator => true,
            NullspaceSpace::Auto { cond_threshold } => h0 < cond_threshold,
        };

        let (alpha_p, nvd) = if !p.redundancy_enabled {
            (0.0, SVector::<f64, N>::zeros())
        } else if use_actuator {
            flags_out |= flags::ACTUATOR_SPACE;
            let (a_task, a_p, nvd) = self.actuator_terms(&te, h0, dh, &g_lim, &sp.ydd);
            alpha_task = a_task;
            (a_p, nvd)
        } else {
            let scale = match p.gradient_scale {
                GradientScale::Authors => N as f64,
                GradientScale::MinimumNorm => 1.0,
            };
            let s_h = scale * dh / nn;
            let s_lim = coord(&g_lim);
            let s_qd = coord(&te.qd);
            let alpha_p = -p.k_p * s_h - p.k_p_lim * s_lim - p.k_v * s_qd;
            let d = -p.k_d * s_h - p.k_d_lim * s_lim;
            (alpha_p, te.j6 * d)
        };
        if !self.s.nvd_valid {
            self.s.nvd_prev = nvd;
            self.s.nvd_valid = true;
        }
        let alpha_d = coord(&(nvd - self.s.nvd_prev)) / dt;
        let alpha_n = if p.redundancy_enabled {
            alpha_p + alpha_d
        } else {
            // Reference: φz held, φ̇z brought to (and kept at) zero.
            -self.s.phi_z_rate_rad_s / dt
        };
        let alpha_n = if alpha_n.is_finite() { alpha_n } else { 0.0 };

        // Limits as intervals for the total φ̈z = α (q̈ = a₀ + J̃₆·α).
        let m = p.limit_margin;
        let mut acc = Interval::ALL;
        let mut vel = Interval::ALL;
        let mut pos = Interval::ALL;
        let mut task_ok = true;
        let m_acc = m.min(self.s.acc_margin);
        let ball_rows = self.s.ball_rows;
        for i in 0..N {
            if ball_rows && self.model.in_ball_joint(i) {
                continue;
            }
            let d = te.j6[i];
            let amax = m_acc * self.limits.qdd_max[i];
            task_ok &= acc.constrain(te.a0[i], d, -amax, amax);
            // A q̇ already beyond its limit (the previous sample's φ̈z could not keep it) is
            // beyond it whatever this sample's φ̈z: this sample is infeasible too.
            task_ok &= te.qd[i].abs() <= self.limits.qd_max[i];
            let vmax = m * self.limits.qd_max[i];
            task_ok &= vel.constrain(te.qd[i] + te.a0[i] * dt, d * dt, -vmax, vmax);
        }
        if ball_rows {
            // A ball joint's |α| and next |ω| (= |ω + α·dt|) within its limits: α and ω are
            // affine in φ̈z through the three angles' q̈ = a₀ + J̃₆·φ̈z (`motiongen_kinematics::ball`).
            let (wl, al) = self.model.ball_limits();
            for &b in self.model.ball_joints() {
                let z = ball::axes(q[b], q[b + 1]);
                let (qd, a0, j6) = (&te.qd, &te.a0, &te.j6);
                let w4 = z[0] * qd[b];
                let w5 = w4 + z[1] * qd[b + 1];
                let w = w5 + z[2] * qd[b + 2];
                let a_off = z[0] * a0[b]
                    + z[1] * a0[b + 1]
                    + z[2] * a0[b + 2]
                    + w4.cross(&z[1]) * qd[b + 1]
                    + w5.cross(&z[2]) * qd[b + 2];
                let a_dir = z[0] * j6[b] + z[1] * j6[b + 1] + z[2] * j6[b + 2];
                task_ok &= w.norm() <= wl;
                task_ok &= acc.constrain_norm(&a_off, &a_dir, m_acc * al);
                task_ok &= vel.constrain_norm(&(w + a_off * dt), &(a_dir * dt), m * wl);
            }
        }
        if self.phi_z_stop_time_s.is_finite() {
            // A positive φ̇z is braked by a negative φ̈z (acc.lo), a negative one by acc.hi.
            let k = PHI_Z_STOP_SHARE * self.phi_z_stop_time_s;
            let (w_pos, w_neg) = (k * (-acc.lo).max(0.0), k * acc.hi.max(0.0));
            let mut vz = vel;
            vz.constrain(self.s.phi_z_rate_rad_s, dt, -w_neg, w_pos);
            // Where |φ̇z| is further beyond the bound than one sample at the acceleration
            // limits undoes (the bound just set), brake toward it as hard as they allow —
            // never outside the other velocity limits.
            vz.hi = vz.hi.max(acc.lo.min(vel.hi));
            vz.lo = vz.lo.min(acc.hi.max(vel.lo));
            if vz.lo.max(acc.lo) <= vz.hi.min(acc.hi) {
                vel = vz;
            }
        }
        // φ̈z the acceleration limits of all joints leave in each direction here (at least 0).
        let (phi_acc_down, phi_acc_up) = ((-acc.lo).max(0.0), acc.hi.max(0.0));
        for i in 0..N {
            // Plan a hair inside the position limits: the re-evaluated manifold position of the
            // next sample differs from this second-order prediction by O(dt³).
            let (lo, hi) = (
                self.limits.q_min[i] + POSITION_MARGIN,
                self.limits.q_max[i] - POSITION_MARGIN,
            );
            if lo.is_finite() || hi.is_finite() {
                let d = te.j6[i];
                let amax = m_acc * self.limits.qdd_max[i];
                let qn = q[i] + te.qd[i] * dt + 0.5 * te.a0[i] * dt * dt;
                task_ok &= pos.constrain(qn, 0.5 * d * dt * dt, lo, hi);
                // Braking distance: |q̇| must allow a stop before the limit, at half the
                // deceleration the joint has — its own limit, or, where the nullspace motion
                // drives it (|J̃₆,ᵢ| large: near a type-II singularity), what the φ̈z that the
                // other joints' acceleration limits leave gives it (|J̃₆,ᵢ|·φ̈z).
                let (to_hi, to_lo) = if d >= 0.0 {
                    (phi_acc_down, phi_acc_up)
                } else {
                    (phi_acc_up, phi_acc_down)
                };
                let brake_hi = 0.5 * amax.min(d.abs() * to_hi).max(0.5 * amax * 1e-3);
                let brake_lo = 0.5 * amax.min(d.abs() * to_lo).max(0.5 * amax * 1e-3);
                let v_hi = (2.0 * brake_hi * (hi - qn).max(0.0)).sqrt();
                let v_lo = -(2.0 * brake_lo * (qn - lo).max(0.0)).sqrt();
                task_ok &= pos.constrain(te.qd[i] + te.a0[i] * dt, d * dt, v_lo, v_hi);
            }
        }
        let desired = match (p.redundancy_enabled, self.s.reference) {
            (true, Some((r, g))) => {
                let w = g.omega_rad_s;
                let e = wrap_angle(r.phi_z_rad - self.s.phi_z_rad);
                let a_ref =
                    r.acc_rad_s2 + 2.0 * w * (r.rate_rad_s - self.s.phi_z_rate_rad_s) + w * w * e;
                let blend = ((h0 / r.cond - 1.0) / g.avoid_band).clamp(0.0, 1.0);
                let blend = if blend.is_finite() { blend } else { 1.0 };
                (1.0 - blend) * a_ref + blend * (alpha_task + alpha_n)
            }
            (true, None) => alpha_task + alpha_n,
            (false, _) => alpha_n,
        };
        // Priorities: acceleration limits (hard), then velocity, then position. Where a lower
        // priority cannot be met inside the higher ones, take the value nearest to it (the
        // least violation): with one redundant coordinate this is exact.
        let nearest = |iv: &Interval, v: f64| {
            if iv.is_empty() {
                0.5 * (iv.lo + iv.hi)
            } else {
                iv.clamp(v)
            }
        };
        let mut av = acc;
        av.lo = av.lo.max(vel.lo);
        av.hi = av.hi.min(vel.hi);
        let mut avp = av;
        avp.lo = avp.lo.max(pos.lo);
        avp.hi = avp.hi.min(pos.hi);
        let alpha = if !avp.is_empty() {
            avp.clamp(desired)
        } else if !av.is_empty() {
            task_ok = false;
            av.clamp(nearest(&pos, desired))
        } else {
            task_ok = false;
            let v = nearest(&vel, desired);
            nearest(&acc, v)
        };
        // A prescribed φ̈z (`continue_step`): the constant-acceleration continuation.
        let alpha = self.s.phi_acc_override.unwrap_or(alpha);
        if !task_ok {
            flags_out |= flags::TASK_INFEASIBLE;
        }
        if alpha != desired {
            if alpha < acc.lo + 1e-12 || alpha > acc.hi - 1e-12 {
                flags_out |= flags::ACC_LIMIT;
            }
            if alpha <= vel.lo + 1e-12 || alpha >= vel.hi - 1e-12 {
                flags_out |= flags::VEL_LIMIT;
            }
            if alpha <= pos.lo + 1e-12 || alpha >= pos.hi - 1e-12 {
                flags_out |= flags::POS_LIMIT;
            }
        }
        // Anti-windup: wind the stored D term forward only by the applied fraction.
        let applied_n = if p.redundancy_enabled {
            alpha - alpha_task
        } else {
            alpha
        };
        // (While a plan is followed the memory just follows: the local law blends in without a
        // D kick.)
        let kappa = if p.redundancy_enabled && self.s.reference.is_some() {
            1.0
        } else if alpha_n.abs() > 1e-300 {
            (applied_n / alpha_n).clamp(0.0, 1.0)
        } else {
            1.0
        };
        self.s.nvd_prev += (nvd - self.s.nvd_prev) * kappa;

        // Command of this sample (on the manifold at (y_k, φz_k)).
        out.q = q;
        out.qd = te.qd;
        out.qdd = te.a0 + te.j6 * alpha;
        out.x = *K::pose_x(&te.pose);
        out.xd = te.xd;
        out.xdd = Vector6::new(sp.ydd[0], sp.ydd[1], sp.ydd[2], sp.ydd[3], sp.ydd[4], alpha);
        let status = StepStatus {
            h: h0,
            h_lim,
            dh_dphiz: dh,
            phi_z_rad: self.s.phi_z_rad,
            phi_z_rate_rad_s: self.s.phi_z_rate_rad_s,
            phi_z_acc_rad_s2: alpha,
            phi_z_acc_demand_rad_s2: desired,
            active_limits: flags_out,
        };
        // Integrate with constant acceleration over the sample.
        self.s.phi_z_rad += self.s.phi_z_rate_rad_s * dt + 0.5 * alpha * dt * dt;
        self.s.phi_z_rate_rad_s += alpha * dt;
        self.s.last = *out;
        // The next sample's joints to O(dt³): an iterative IK (the arm's Newton) converges from
        // there in one iteration; the hexapod's closed form does not use a seed.
        self.s.seed_q = out.q + out.qd * dt + out.qdd * (0.5 * dt * dt);
        self.s.warm_svd = warm_svd;
        self.s.has_last = true;
        self.s.steps += 1;
        Ok(status)
    }

    /// Task and nullspace terms in actuator space (eq. 25, 29, 30), the nullspace part mapped to
    /// all joints with the k′ compensation. Returns (φ̈z of the task part θ̈_T, α_P, N·v_D in
    /// joint space). Everything here goes through J_x = (J_x⁻¹)⁻¹, so it degrades with
    /// cond(J_x⁻¹); without J_x (singular) it returns no motion.
    fn actuator_terms(
        &self,
        te: &TaskEval<K::Pose, N>,
        h0: f64,
        dh: f64,
        g_lim: &SVector<f64, N>,
        ydd: &Vector5<f64>,
    ) -> (f64, f64, SVector<f64, N>) {
        let p = &self.params;
        let jinv = self.model.actuated_jx_inv(&te.pose);
        // J_x = (J_x⁻¹)⁻¹ carries a relative error of about cond·ε: beyond cond = 1e12 it is
        // numerically undefined (at the singularity it does not exist), so there is no
        // actuator-space motion to compute.
        if h0.is_nan() || h0 >= ACTUATOR_COND_MAX {
            return (0.0, 0.0, SVector::zeros());
        }
        let Some(jx) = jinv.try_inverse() else {
            return (0.0, 0.0, SVector::zeros());
        };
        let jy: Matrix5x6<f64> = jx.fixed_rows::<5>(0).into_owned();
        let gram: Matrix5<f64> = jy * jy.transpose();
        let Some(gi) = gram.try_inverse() else {
            return (0.0, 0.0, SVector::zeros());
        };
        let jy_pinv = jy.transpose() * gi;
        let n_theta: Matrix6<f64> = Matrix6::identity() - jy_pinv * jy;
        // θ̈_T = J_y^#(ÿ − J̇_y θ̇) with J̇_x θ̇ = −J_x·(J̇_x⁻¹ẋ) (the actuated rows of J̃̇x⁻¹ẋ).
        // a₀ = J̃x⁻¹(ÿ, 0) + J̃̇x⁻¹ẋ: its actuated rows minus J_x⁻¹(ÿ, 0) are J̇_x⁻¹ẋ.
        let xdd = Vector6::new(ydd[0], ydd[1], ydd[2], ydd[3], ydd[4], 0.0);
        let qdd0_theta = Vector6::from_fn(|i, _| te.a0[K::ACTUATED[i]]) - jinv * xdd;
        let jdot_theta_d: Vector6<f64> = -(jx * qdd0_theta);
        let jy_dot_theta_d = Vector5::new(
            jdot_theta_d[0],
            jdot_theta_d[1],
            jdot_theta_d[2],
            jdot_theta_d[3],
            jdot_theta_d[4],
        );
        let theta_dd_t = jy_pinv * (ydd - jy_dot_theta_d);
        // The platform acceleration this implies: ẍ = J_x·(θ̈ − J̇_x⁻¹ẋ); its φz component.
        let alpha_task = (jx * (theta_dd_t - qdd0_theta))[5];
        // q̇ = J̃x⁻¹·J_x·θ̇ (eq. 24).
        // J̃x⁻¹ (the full-joint-space step does not form it).
        let Ok(jt) = self.model.jtilde_inv_of(&te.pose) else {
            return (0.0, 0.0, SVector::zeros());
        };
        let map: SMatrix<f64, N, 6> = jt * jx;
        let kprime = two_norm_nx6(&map).unwrap_or_else(|| map.norm()).max(1e-300);
        let grad_theta: Vector6<f64> = jx.row(5).transpose() * dh;
        let thetad = Vector6::from_fn(|i, _| te.qd[K::ACTUATED[i]]);
        let g_lim_theta = Vector6::from_fn(|i, _| g_lim[K::ACTUATED[i]]);
        let v_p = -grad_theta * p.k_p - g_lim_theta * p.k_p_lim - thetad * p.k_v;
        let v_d = -grad_theta * p.k_d - g_lim_theta * p.k_d_lim;
        let qdd_p = map * (n_theta * v_p) / kprime;
        let nvd = map * (n_theta * v_d) / kprime;
        let nn = te.nn.max(1e-300);
        let a = (alpha_task, te.j6.dot(&qdd_p) / nn, nvd);
        if a.0.is_finite() && a.1.is_finite() && nvd.iter().all(|v| v.is_finite()) {
            a
        } else {
            (0.0, 0.0, SVector::zeros())
        }
    }

    /// A command that decelerates the redundant coordinate to rest within the limits and holds
    /// the task at `sp` (used for holds and controlled stops of the nullspace motion).
    pub fn hold_step(
        &mut self,
        sp: &TaskSetpoint,
        out: &mut JointCommandOf<N>,
    ) -> Result<StepStatus, StepError> {
        let saved = self.params.redundancy_enabled;
        self.params.redundancy_enabled = false;
        self.s.ball_rows = true;
        let r = self.step(sp, out);
        self.s.ball_rows = false;
        self.params.redundancy_enabled = saved;
        r
    }

    /// [`Self::hold_step`] with φ̈z planned inside `acc_margin` (if below the configured
    /// `limit_margin`) of the joint acceleration limits (velocity and position limits keep the
    /// configured margin): a brake of φz that leaves the joints headroom for the change of the
    /// manifold's curvature over the next samples (the motion layer's controlled stops).
    pub fn brake_step(
        &mut self,
        sp: &TaskSetpoint,
        out: &mut JointCommandOf<N>,
        acc_margin: f64,
    ) -> Result<StepStatus, StepError> {
        let saved = self.params.redundancy_enabled;
        self.params.redundancy_enabled = false;
        self.s.acc_margin = acc_margin;
        self.s.ball_rows = true;
        let r = self.step(sp, out);
        self.s.ball_rows = false;
        self.s.acc_margin = 1.0;
        self.params.redundancy_enabled = saved;
        r
    }

    /// A step with φ̈z prescribed (`phi_acc_rad_s2`, finite) instead of chosen by the law and the
    /// limits: with the previous command's task and φz accelerations this is its exact
    /// constant-acceleration continuation — the state the motion layer's look-ahead checked
    /// (its brake's last rung).
    pub fn continue_step(
        &mut self,
        sp: &TaskSetpoint,
        out: &mut JointCommandOf<N>,
        phi_acc_rad_s2: f64,
    ) -> Result<StepStatus, StepError> {
        if !phi_acc_rad_s2.is_finite() {
            return Err(StepError::NonFinite);
        }
        let saved = self.params.redundancy_enabled;
        self.params.redundancy_enabled = false;
        self.s.phi_acc_override = Some(phi_acc_rad_s2);
        self.s.ball_rows = true;
        let r = self.step(sp, out);
        self.s.ball_rows = false;
        self.s.phi_acc_override = None;
        self.params.redundancy_enabled = saved;
        r
    }
}

/// `a` wrapped to (−π, π].
fn wrap_angle(a: f64) -> f64 {
    let tau = core::f64::consts::TAU;
    let w = a - tau * (a / tau).round();
    if w <= -core::f64::consts::PI {
        w + tau
    } else {
        w
    }
}

/// Spectral norm of an N × 6 matrix via the 6 × 6 Gram matrix (bounded, allocation-free).
fn two_norm_nx6<const N: usize>(m: &SMatrix<f64, N, 6>) -> Option<f64> {
    let g: Matrix6<f64> = m.transpose() * m;
    let ev = g.try_symmetric_eigen(1e-14, 200)?.eigenvalues;
    Some(ev.max().max(0.0).sqrt())
}
