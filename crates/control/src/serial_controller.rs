//! The acceleration-level nullspace controller for a 6R serial arm in a pointing task (paper
//! eq. 8 and 20/21 with the Fig. 1 PD + damping nullspace term, DESIGN.md §4): one `step` per
//! sample turns a task setpoint (y, ẏ, ÿ) into joint commands (q, q̇, q̈) that track the 5-DoF
//! task exactly and use the one redundant coordinate (rotation φz about the tool axis) to lower
//! h = cond(J_x) and a hyperbolic joint-limit potential, inside the q, q̇ and q̈ limits.
//!
//! Built once ([`SerialNullspaceController::new`]); all state is fixed-size values owned by the
//! controller, so [`SerialNullspaceController::step`] never allocates, never does I/O and never
//! panics. Every iteration has a cap; failures are [`StepError`] values, and on an error neither
//! the output nor the controller state is touched.
//!
//! # Formulation (full joint space, n_q = 6)
//! Unlike the hexapod (closed-form IK in (y, φz)), the serial arm's state is the joint vector
//! itself: (q, q̇) predicted by the previous sample's integration. Per sample:
//! 1. **Correct** q onto Ψ(q, y) = 0 by Newton, q ← q − Ψ_q^#Ψ with Ψ_q^# = Ψ_qᵀ(Ψ_qΨ_qᵀ)⁻¹
//!    (5 × 5 Cholesky), at most [`NEWTON_MAX_ITER`] iterations per sample
//!    ([`NEWTON_MAX_ITER_FIRST`] on the first sample, where q0 may be off the task), each step
//!    bounded to [`NEWTON_MAX_STEP_RAD`]; then **project** q̇ ← q̇ − Ψ_q^#(Ψ_q q̇ + Ψ_y ẏ), the
//!    minimum-norm change that makes q̇ task-consistent and keeps its nullspace component.
//! 2. **Task acceleration** (eq. 20) q̈_T = −Ψ_q^#(Ψ̇_q q̇ + Ψ̇_y ẏ + Ψ_y ÿ), orthogonal to the
//!    nullspace.
//! 3. **Nullspace direction** n = J_x⁻¹e6/‖J_x⁻¹e6‖ (one 6 × 6 LU solve); if cond(J_x) >
//!    [`COND_FALLBACK`] or the solve fails, n is the right singular vector of Ψ_q (padded to
//!    6 × 6, bounded SVD) for the zero singular value. N = I − Ψ_q^#Ψ_q = n·nᵀ, so every
//!    projection is a dot product and the nullspace acceleration is q̈_N = n·α with one scalar α.
//! 4. **Gradient** of h = cond(J_x) ([`cond6`]), as [`ControllerParams::gradient`] says
//!    ([`GradientMethod`], the same two as the hexapod's, see [`crate::nullspace`]): by the
//!    two-evaluation quotient (eq. 16/28) ∂h/∂φz ≈ (h(q + J_x⁻¹Δx) − h(q))/Δφz with
//!    Δx = Δφz·e6; or analytically from the one SVD of J_x (a one-sided Jacobi warm-started
//!    from the previous step's V, [`WarmCond`]), ∂σᵢ = uᵢᵀ(∂J_x/∂φz)vᵢ with
//!    ∂J_x/∂φz = J̇_x(q, J₆) ([`SerialModel::jacobian_x_and_dot`]: along the self-motion φ̇ = e6,
//!    so the Cardan-rate matrix has no derivative there), falling back to the quotient where
//!    the derivative is not defined (repeated σ₁ or σ₆, h = ∞ or ≥
//!    [`ANALYTIC_COND_MAX`](crate::nullspace::ANALYTIC_COND_MAX), no J₆: the SVD fallback of
//!    step 3). Tested against a central difference and the quotient
//!    (`analytic_gradient_matches_quotient_and_central_difference`). With J₆ = J_x⁻¹e6 the joint-space
//!    gradient is `gradient_scale`·(∂h/∂φz)·J₆/‖J₆‖², exactly as the hexapod controller:
//!    [`GradientScale::Authors`] = n_q = 6 (what the authors' element-wise Δh/Δq_i amounts to
//!    after projection, so the paper's gains keep their meaning), [`GradientScale::MinimumNorm`]
//!    = 1. Its component along n is scale·(∂h/∂φz)/‖J₆‖. In the SVD fallback J₆ does not exist:
//!    the quotient is taken along Δq = Δφz·n and `dh_dphiz` then reports ∂h/∂s, the derivative
//!    along the unit joint-space vector n (flag [`flags::NEAR_SINGULAR`]). The joint-limit
//!    potential ([`limit_potential`], zero in the central 90 % of each range) enters with its
//!    exact gradient ∇h_lim.
//! 5. **PD with damping** (Fig. 1, signs as in [`crate::nullspace`]): N v_D with
//!    v_D = −K_D∇h − K_D,lim∇h_lim, v_P = −K_P∇h − K_P,lim∇h_lim − K_v q̇, and
//!    q̈_N = N v_P + (N v_D|k − N v_D|k−1)/dt. The stored N v_D starts at 0
//!    ([`DTermStart::Zero`], the authors' kick on the first sample) or at the first sample's
//!    value ([`DTermStart::Current`], no kick). **Anti-windup** differs from
//!    [`crate::nullspace`] (which carries the part of the D increment the limits cut into later
//!    samples): here the stored N v_D always takes the current value, so a cut increment is
//!    dropped. Reason, measured on the UR5 near its wrist singularity: there the gradient is
//!    10³–10⁶, P saturates the acceleration for hundreds of samples, and the carried-over D
//!    backlog (a velocity demand of thousands of rad/s, also changed by the rotation of n)
//!    grew until it reversed the motion — a limit cycle at cond ≈ 250–450 that never left the
//!    singularity; with the increment dropped it leaves it in < 1 s with all three paper gain
//!    sets. Without active limits both are the same.
//! 6. **Limits** as intervals for α (q̈ = q̈_T + n·α), in lexicographic priority: acceleration;
//!    velocity of the predicted q̇ + q̈dt (this is q̇_N,max = q̇_max − q̇_T); position of the
//!    predicted q (planned [`POSITION_PLAN_MARGIN_RAD`] inside the limits, for the next
//!    correction) with a braking bound — the nullspace share n_i·s of each joint velocity
//!    (s = nᵀq̇) must allow a stop before the limit with half the deceleration the nullspace can
//!    give that joint, ½·|n_i|·min_j(q̈_max,j/|n_j|) (a joint that hardly takes part in the
//!    self-motion cannot be braked by it); last, a curvature bound on s: moving along the
//!    self-motion at rate s costs the task acceleration s²·c, c = −Ψ_q^#Ψ̇_q(n)n, which grows
//!    fast near singularities; with κ = max_i |c_i|/q̈_max,i, extrapolated linearly over the
//!    braking time of s, s²·(κ + κ̇⁺T_b) ≤ [`CURVATURE_ACC_SHARE`]. The desired α is clamped into
//!    the intersection (the binding joint reaches its limit exactly); where a set does not meet
//!    the ones before it, α is the point of those nearest to it, and for the hard limits
//!    [`flags::TASK_INFEASIBLE`] is set (then q̈_T alone may exceed the limits: the task keeps
//!    priority). `limit_margin` < 1 leaves room for the O(dt²) change of q̇ by the next sample's
//!    projection.
//! 7. **Integrate** with constant acceleration: q += q̇dt + ½q̈dt², q̇ += q̈dt (the prediction the
//!    next sample corrects).
//!
//! The serial arm's joints are all actuated, so actuator space and full joint space coincide:
//! [`ControllerParams::space`](crate::nullspace::ControllerParams) is ignored here.
//!
//! Known limit: from a start very close to a singularity (UR5 wrist, cond(J_x) ≳ 10⁵) the
//! self-motion bends within a fraction of a sample's travel; the curvature bound reacts too late
//! there and a few samples of the first 0.2 s need task accelerations above the limits
//! (flagged [`flags::TASK_INFEASIBLE`]). Up to cond ≈ 10⁴ the limits hold on every sample.
//!
//! Note for the UR5 with an identity tool: the tool axis is joint 6's axis, so the self-motion is
//! joint 6 alone, and neither J_geo (independent of q6) nor T(φ) (independent of φz) changes
//! along it — cond(J_x) is constant in φz. Use a tool whose axis is not joint 6's to have
//! something to optimise.

use crate::interval::Interval;
use motiongen_kinematics::criteria::{cond6, limit_potential, WarmCond};
use motiongen_kinematics::serial::{JointFrames, SerialError, SerialModel, N_JOINTS};
use nalgebra::{Cholesky, Matrix5, Matrix5x6, Matrix6, Vector5, Vector6, U5};

use crate::nullspace::{
    flags, ControllerParams, DTermStart, GradientMethod, GradientScale, ParamError, StepError,
    StepStatus, TaskSetpoint, ANALYTIC_COND_MAX,
};

/// Newton iterations per sample (the prediction is O(dt³) off the manifold: 1–2 suffice).
pub const NEWTON_MAX_ITER: usize = 8;
/// Newton iterations on the first sample after construction or [`reset`], where q0 may be far
/// from the task.
///
/// [`reset`]: SerialNullspaceController::reset
pub const NEWTON_MAX_ITER_FIRST: usize = 60;
/// The Newton iteration stops once ‖Ψ‖∞ is below this (m, rad).
pub const NEWTON_TOL: f64 = 1e-13;
/// A correction that ends above this ‖Ψ‖∞ fails the step ([`StepError::Kinematics`]).
pub const NEWTON_ACCEPT: f64 = 1e-11;
/// Largest joint change of one Newton step (max norm), rad: keeps the first, possibly large,
/// correction on one IK branch.
pub const NEWTON_MAX_STEP_RAD: f64 = 0.2;
/// Above this cond(J_x) the nullspace direction comes from the SVD of Ψ_q, not from J_x⁻¹e6.
pub const COND_FALLBACK: f64 = 1e6;
/// Above this cond(J_x) the step reports [`flags::NEAR_SINGULAR`].
pub const COND_NEAR_SINGULAR: f64 = 1e4;
/// Share of each acceleration limit the curvature term s²·c of the self-motion may take (it
/// bounds the nullspace velocity s near singularities).
pub const CURVATURE_ACC_SHARE: f64 = 0.25;
/// Inner margin of the position limits the controller plans with, rad.
pub const POSITION_PLAN_MARGIN_RAD: f64 = 1e-6;
/// |cos φy| of the setpoint below which it is rejected as Cardan gimbal lock.
pub const GIMBAL_COS_MIN: f64 = 1e-6;

/// The joint command of one sample of a 6R arm.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SerialCommand {
    /// Joint positions, rad.
    pub q: Vector6<f64>,
    /// Joint velocities, rad/s.
    pub qd: Vector6<f64>,
    /// Joint accelerations, rad/s².
    pub qdd: Vector6<f64>,
    /// Tool pose x = (y, φz) with the φz the controller chose (m, rad).
    pub x: Vector6<f64>,
    /// ẋ = (ẏ, φ̇z) (Cardan rates).
    pub xd: Vector6<f64>,
    /// ẍ = (ÿ, φ̈z).
    pub xdd: Vector6<f64>,
}

fn kin(e: SerialError) -> StepError {
    match e {
        SerialError::CardanGimbalLock => StepError::GimbalLock,
        SerialError::ResidualGimbalLock => StepError::Kinematics,
    }
}

/// Ψ_q at the corrected q with the Cholesky factor of Ψ_qΨ_qᵀ: applies Ψ_q^#.
struct TaskJacobian {
    psi_q: Matrix5x6<f64>,
    chol: Cholesky<f64, U5>,
}

impl TaskJacobian {
    fn new(psi_q: Matrix5x6<f64>) -> Result<Self, StepError> {
        let gram: Matrix5<f64> = psi_q * psi_q.transpose();
        let chol = Cholesky::new(gram).ok_or(StepError::Kinematics)?;
        Ok(Self { psi_q, chol })
    }
    /// Ψ_q^#·b = Ψ_qᵀ(Ψ_qΨ_qᵀ)⁻¹b.
    fn pinv_mul(&self, b: &Vector5<f64>) -> Vector6<f64> {
        self.psi_q.transpose() * self.chol.solve(b)
    }
}

/// The nullspace controller for a 6R serial arm. Owns every buffer; `step` does not allocate.
#[derive(Clone, Debug)]
pub struct SerialNullspaceController {
    model: SerialModel,
    params: ControllerParams,
    /// Predicted joint state for the next sample.
    q: Vector6<f64>,
    qd: Vector6<f64>,
    /// Stored N·v_D of the previous sample.
    nvd_prev: Vector6<f64>,
    nvd_valid: bool,
    /// Nullspace direction of the previous sample (sign continuity of the SVD fallback).
    n_prev: Vector6<f64>,
    /// Normalised self-motion curvature κ of the previous sample (see `step`).
    kappa_c_prev: f64,
    kappa_c_valid: bool,
    /// Right singular vectors of the last step's J_x: the warm start of the analytic
    /// gradient's Jacobi SVD ([`WarmCond`]).
    warm_svd: WarmCond,
    /// false until the first successful step after construction or reset.
    settled: bool,
    last: SerialCommand,
    has_last: bool,
    steps: u64,
}

fn check_model(model: &SerialModel) -> Result<(), ParamError> {
    let l = &model.limits;
    for i in 0..N_JOINTS {
        let ok = !(l.q_min_rad[i].is_nan() || l.q_max_rad[i].is_nan())
            && l.q_min_rad[i] < l.q_max_rad[i]
            && l.qd_max_rad_s[i] > 0.0
            && l.qd_max_rad_s[i].is_finite()
            && l.qdd_max_rad_s2[i] > 0.0
            && l.qdd_max_rad_s2[i].is_finite();
        if !ok {
            return Err(ParamError::Model);
        }
    }
    Ok(())
}

impl SerialNullspaceController {
    /// Build the controller for `model` with `params`, starting at rest at joint configuration
    /// `q0_rad`. q0 should satisfy the first setpoint's task; if it does not, the first step
    /// corrects it onto the task (Newton, up to [`NEWTON_MAX_ITER_FIRST`] iterations).
    /// Errors: invalid parameters, invalid limits, or q0 not finite or outside the position
    /// limits ([`ParamError::Model`]).
    pub fn new(
        model: &SerialModel,
        params: &ControllerParams,
        q0_rad: &Vector6<f64>,
    ) -> Result<Self, ParamError> {
        params.validate()?;
        check_model(model)?;
        let l = &model.limits;
        if !(0..N_JOINTS).all(|i| q0_rad[i] >= l.q_min_rad[i] && q0_rad[i] <= l.q_max_rad[i]) {
            return Err(ParamError::Model);
        }
        Ok(Self {
            model: *model,
            params: *params,
            q: *q0_rad,
            qd: Vector6::zeros(),
            nvd_prev: Vector6::zeros(),
            nvd_valid: params.d_term_start == DTermStart::Zero,
            n_prev: Vector6::zeros(),
            kappa_c_prev: 0.0,
            kappa_c_valid: false,
            warm_svd: WarmCond::new(),
            settled: false,
            last: SerialCommand::default(),
            has_last: false,
            steps: 0,
        })
    }

    /// The model.
    pub fn model(&self) -> &SerialModel {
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
    /// Joint positions the next step starts from (predicted), rad.
    pub fn q(&self) -> &Vector6<f64> {
        &self.q
    }
    /// Joint velocities the next step starts from (predicted), rad/s.
    pub fn qd(&self) -> &Vector6<f64> {
        &self.qd
    }
    /// The last command produced (valid once a step succeeded).
    pub fn last_command(&self) -> Option<&SerialCommand> {
        self.has_last.then_some(&self.last)
    }
    /// Number of successful steps.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Restart from (q, q̇) and forget the D-term memory; the next step may correct q with up to
    /// [`NEWTON_MAX_ITER_FIRST`] iterations. Non-finite input is refused.
    pub fn reset(
        &mut self,
        q_rad: &Vector6<f64>,
        qd_rad_s: &Vector6<f64>,
    ) -> Result<(), ParamError> {
        if !q_rad.iter().chain(qd_rad_s.iter()).all(|v| v.is_finite()) {
            return Err(ParamError::Model);
        }
        self.q = *q_rad;
        self.qd = *qd_rad_s;
        self.nvd_prev = Vector6::zeros();
        self.nvd_valid = self.params.d_term_start == DTermStart::Zero;
        self.n_prev = Vector6::zeros();
        self.kappa_c_valid = false;
        self.warm_svd = WarmCond::new();
        self.settled = false;
        self.has_last = false;
        Ok(())
    }

    /// Newton correction of `q` onto Ψ(q, y) = 0; returns Ψ_q (with Ψ_q^#) and the chain's
    /// frames at the result (everything else of the step is computed from them).
    fn correct(
        &self,
        q: &mut Vector6<f64>,
        y: &Vector5<f64>,
        max_iter: usize,
    ) -> Result<(TaskJacobian, JointFrames), StepError> {
        let mut res = f64::INFINITY;
        // One pass along the chain per iterate: Ψ and Ψ_q from the same frames.
        let mut f = self.model.joint_frames(q);
        for it in 0..=max_iter {
            let psi = SerialModel::psi_of(&f, y);
            res = psi.amax();
            if !res.is_finite() {
                return Err(StepError::Kinematics);
            }
            if res <= NEWTON_TOL || it == max_iter {
                break;
            }
            let tj = TaskJacobian::new(SerialModel::psi_q_of(&f, y).map_err(kin)?)?;
            let mut dq = tj.pinv_mul(&psi);
            let big = dq.amax();
            if big > NEWTON_MAX_STEP_RAD {
                dq *= NEWTON_MAX_STEP_RAD / big;
            }
            *q -= dq;
            f = self.model.joint_frames(q);
        }
        if res > NEWTON_ACCEPT {
            return Err(StepError::Kinematics);
        }
        Ok((
            TaskJacobian::new(SerialModel::psi_q_of(&f, y).map_err(kin)?)?,
            f,
        ))
    }

    /// Unit nullspace vector n and ‖J₆‖ (None in the SVD fallback), from J₆ = J_x⁻¹e6 (`j6`; None
    /// where that solve failed).
    fn nullspace_direction(
        &self,
        j6: Option<&Vector6<f64>>,
        psi_q: &Matrix5x6<f64>,
        h: f64,
    ) -> Result<(Vector6<f64>, Option<f64>), StepError> {
        if h < COND_FALLBACK {
            if let Some(j6) = j6 {
                let nrm = j6.norm();
                if nrm > 0.0 && nrm.is_finite() {
                    return Ok((j6 / nrm, Some(nrm)));
                }
            }
        }
        let mut a = Matrix6::zeros();
        a.fixed_view_mut::<5, 6>(0, 0).copy_from(psi_q);
        let svd = a
            .try_svd(false, true, f64::EPSILON, 200)
            .ok_or(StepError::Kinematics)?;
        let v_t = svd.v_t.ok_or(StepError::Kinematics)?;
        let imin = svd.singular_values.imin();
        let mut n: Vector6<f64> = v_t.row(imin).transpose();
        let nrm = n.norm();
        if !(nrm > 0.0 && nrm.is_finite()) {
            return Err(StepError::Kinematics);
        }
        n /= nrm;
        if n.dot(&self.n_prev) < 0.0 {
            n = -n;
        }
        Ok((n, None))
    }

    /// Joint-limit potential and its gradient.
    fn limit_potential(&self, q: &Vector6<f64>) -> (f64, Vector6<f64>) {
        let l = &self.model.limits;
        let mut h = 0.0;
        let mut g = Vector6::zeros();
        for i in 0..N_JOINTS {
            let (hi, gi) = limit_potential(q[i], l.q_min_rad[i], l.q_max_rad[i]);
            h += hi;
            g[i] = gi;
        }
        (h, g)
    }

    /// h = cond(J_x) and, with [`GradientMethod::Analytic`], ∂h/∂φz from the same SVD along
    /// J₆ = J_x⁻¹e6 ([`WarmCond::cond_with_derivative`], a one-sided Jacobi warm-started from
    /// `wc`, with ∂J_x/∂φz = J̇_x(q, J₆) from the step's frames); None (and h from [`cond6`])
    /// where that is not defined (see [`crate::nullspace`]), J₆ does not exist or
    /// h ≥ [`ANALYTIC_COND_MAX`].
    fn criterion(
        &self,
        f: &JointFrames,
        jx: &Matrix6<f64>,
        j6: Option<&Vector6<f64>>,
        wc: &mut WarmCond,
    ) -> (f64, Option<f64>) {
        if self.params.gradient == GradientMethod::Analytic {
            if let Some(Ok(djx)) = j6.map(|j6| SerialModel::jacobian_x_dot_of(f, j6)) {
                if let (h, Some(d)) = wc.cond_with_derivative(jx, &djx) {
                    if h < ANALYTIC_COND_MAX {
                        return (h, Some(d));
                    }
                }
                // Not defined here: the quotient's h, exactly as the authors' setting.
            }
        }
        (cond6(jx), None)
    }

    /// ∂h/∂φz by the two-evaluation quotient (eq. 16/28) along Δq = J₆Δφz (= n·‖J₆‖Δφz); in the
    /// SVD fallback (no J₆) along Δq = n·Δφz. 0 where h is not finite.
    fn quotient_gradient(
        &self,
        q: &Vector6<f64>,
        n: &Vector6<f64>,
        j6_norm: Option<f64>,
        h0: f64,
    ) -> f64 {
        let step = self.params.gradient_step_rad;
        let dq = n * (step * j6_norm.unwrap_or(1.0));
        let h1 = self
            .model
            .jacobian_x(&(q + dq))
            .map(|j| cond6(&j))
            .unwrap_or(f64::INFINITY);
        let dh = (h1 - h0) / step;
        if dh.is_finite() {
            dh
        } else {
            0.0
        }
    }

    /// h and ∂h/∂φz at joint configuration `q` (on the task manifold of `y`) exactly as
    /// [`Self::step`] computes them with the configured gradient (cold path: for tests).
    pub fn criterion_gradient_at(
        &self,
        q: &Vector6<f64>,
        y: &Vector5<f64>,
    ) -> Result<(f64, f64), StepError> {
        let f = self.model.joint_frames(q);
        let jx = SerialModel::jacobian_x_of(&f).map_err(kin)?;
        let tj = TaskJacobian::new(SerialModel::psi_q_of(&f, y).map_err(kin)?)?;
        let j6 = jx.lu().solve(&Vector6::ith(5, 1.0));
        let (h0, dh_analytic) = self.criterion(&f, &jx, j6.as_ref(), &mut WarmCond::new());
        let (n, j6_norm) = self.nullspace_direction(j6.as_ref(), &tj.psi_q, h0)?;
        Ok(match (dh_analytic, j6_norm) {
            (Some(d), Some(_)) => (h0, d),
            _ => (h0, self.quotient_gradient(q, &n, j6_norm, h0)),
        })
    }

    /// One sample: setpoint in, command out. On error nothing is written and the state is kept.
    pub fn step(
        &mut self,
        sp: &TaskSetpoint,
        out: &mut SerialCommand,
    ) -> Result<StepStatus, StepError> {
        if !(sp.y.iter().chain(sp.yd.iter()).chain(sp.ydd.iter())).all(|v| v.is_finite()) {
            return Err(StepError::NonFinite);
        }
        if sp.y[4].cos().abs() < GIMBAL_COS_MIN {
            return Err(StepError::GimbalLock);
        }
        let p = self.params;
        let dt = p.dt_s;
        let lim = &self.model.limits;
        let (y, yd, ydd) = (&sp.y, &sp.yd, &sp.ydd);

        // 1. Correct q onto the manifold, project q̇.
        let mut q = self.q;
        let max_iter = if self.settled {
            NEWTON_MAX_ITER
        } else {
            NEWTON_MAX_ITER_FIRST
        };
        let (tj, f) = self.correct(&mut q, y, max_iter)?;
        for i in 0..N_JOINTS {
            if q[i] < lim.q_min_rad[i] || q[i] > lim.q_max_rad[i] {
                return Err(StepError::OutsideWorkspace);
            }
        }
        let psi_y = SerialModel::psi_y_of(&f, y).map_err(kin)?;
        let mut qd = self.qd;
        qd -= tj.pinv_mul(&(tj.psi_q * qd + psi_y * yd));

        // 2. Task acceleration (eq. 20).
        let (psi_q_dot, psi_y_dot) = SerialModel::psi_dots_of(&f, &qd, y, yd).map_err(kin)?;
        let qdd_t = -tj.pinv_mul(&(psi_q_dot * qd + psi_y_dot * yd + psi_y * ydd));

        // 3. Criterion, nullspace direction, gradient (eq. 16/28).
        let jx = SerialModel::jacobian_x_of(&f).map_err(kin)?;
        let jdx_qd = SerialModel::jdot_x_qdot_of(&f, &qd).map_err(kin)?;
        let mut warm_svd = self.warm_svd;
        // J₆ = J_x⁻¹e6, once for the gradient and the nullspace direction.
        let j6 = jx.lu().solve(&Vector6::ith(5, 1.0));
        let (h0, dh_analytic) = self.criterion(&f, &jx, j6.as_ref(), &mut warm_svd);
        let (n, j6_norm) = self.nullspace_direction(j6.as_ref(), &tj.psi_q, h0)?;
        let psi_q_dot_n = SerialModel::psi_dots_of(&f, &n, y, &Vector5::zeros())
            .map_err(kin)?
            .0;
        let mut flags_out = 0u32;
        if h0 >= COND_NEAR_SINGULAR || j6_norm.is_none() {
            flags_out |= flags::NEAR_SINGULAR;
        }
        let dh = match (dh_analytic, j6_norm) {
            (Some(d), Some(_)) => d,
            _ => self.quotient_gradient(&q, &n, j6_norm, h0),
        };
        // ∂h/∂s along the unit n.
        let g_n = dh / j6_norm.unwrap_or(1.0);
        let (h_lim, g_lim) = self.limit_potential(&q);

        // 4. PD with damping, in the coordinate α along n (N·w = n·(nᵀw)).
        let scale = match p.gradient_scale {
            GradientScale::Authors => N_JOINTS as f64,
            GradientScale::MinimumNorm => 1.0,
        };
        let s_h = scale * g_n;
        let s_lim = n.dot(&g_lim);
        let s_qd = n.dot(&qd);
        let (alpha_p, nvd) = if p.redundancy_enabled {
            let alpha_p = -p.k_p * s_h - p.k_p_lim * s_lim - p.k_v * s_qd;
            (alpha_p, n * (-p.k_d * s_h - p.k_d_lim * s_lim))
        } else {
            (0.0, Vector6::zeros())
        };
        let nvd_prev = if self.nvd_valid { self.nvd_prev } else { nvd };
        let alpha_n = if p.redundancy_enabled {
            alpha_p + n.dot(&(nvd - nvd_prev)) / dt
        } else {
            // Reference: no nullspace motion; the nullspace velocity is brought to zero.
            -s_qd / dt
        };
        let alpha_n = if alpha_n.is_finite() { alpha_n } else { 0.0 };

        // 5. Limits as intervals for α (q̈ = q̈_T + n·α).
        let m = p.limit_margin;
        // What the nullspace alone can accelerate along n: α_cap = min_j q̈_max,j/|n_j|.
        let alpha_cap = (0..N_JOINTS)
            .map(|j| m * lim.qdd_max_rad_s2[j] / n[j].abs().max(1e-300))
            .fold(f64::INFINITY, f64::min);
        let (mut acc, mut vel, mut pos) = (Interval::ALL, Interval::ALL, Interval::ALL);
        let mut task_ok = true;
        // Nullspace velocity coordinate of the next sample at α = 0.
        let s_next = n.dot(&(qd + qdd_t * dt));
        // Curvature of the self-motion: moving along n at rate s needs the task acceleration
        // s²·c (c = −Ψ_q^#Ψ̇_q(n)n), which grows quickly near a singularity. With
        // κ = max_i |c_i|/q̈_max,i (limit share per (rad/s)²), extrapolated linearly over the time
        // T_b = |s|/(½α_cap) it takes to brake the nullspace motion, keep
        // s²·(κ + κ̇⁺T_b) ≤ CURVATURE_ACC_SHARE.
        let curv = -tj.pinv_mul(&(psi_q_dot_n * n));
        let kappa_c = (0..N_JOINTS)
            .map(|i| curv[i].abs() / (m * lim.qdd_max_rad_s2[i]))
            .fold(0.0, f64::max);
        let kappa_rate = if self.kappa_c_valid {
            ((kappa_c - self.kappa_c_prev) / dt).max(0.0)
        } else {
            0.0
        };
        let t_brake = s_qd.abs() / (0.5 * alpha_cap);
        let s_curv = (CURVATURE_ACC_SHARE / (kappa_c + kappa_rate * t_brake).max(1e-300)).sqrt();
        let mut curv_iv = Interval::ALL;
        curv_iv.constrain(s_next, dt, -s_curv, s_curv);

        for i in 0..N_JOINTS {
            let d = n[i];
            let amax = m * lim.qdd_max_rad_s2[i];
            task_ok &= acc.constrain(qdd_t[i], d, -amax, amax);
            let vmax = m * lim.qd_max_rad_s[i];
            let v_next = qd[i] + qdd_t[i] * dt;
            task_ok &= vel.constrain(v_next, d * dt, -vmax, vmax);
            // Planned with a small inner margin: the next sample's Newton correction may move q
            // by O(jerk·dt³), and q must stay inside the true limits after it.
            let (lo, hi) = (
                lim.q_min_rad[i] + POSITION_PLAN_MARGIN_RAD,
                lim.q_max_rad[i] - POSITION_PLAN_MARGIN_RAD,
            );
            if lo.is_finite() || hi.is_finite() {
                let qn = q[i] + qd[i] * dt + 0.5 * qdd_t[i] * dt * dt;
                task_ok &= pos.constrain(qn, 0.5 * d * dt * dt, lo, hi);
                // Braking distance: the nullspace share n_i·s of the joint velocity must allow
                // a stop before the limit with half the deceleration the nullspace can give
                // this joint (the rest is left for the task and for the change of n on the
                // way). The task's own share is the task's: the hard bound above covers it.
                let a_brake = 0.5 * (d.abs() * alpha_cap).min(amax);
                let v_hi = (2.0 * a_brake * (hi - qn).max(0.0)).sqrt();
                let v_lo = -(2.0 * a_brake * (qn - lo).max(0.0)).sqrt();
                pos.constrain(d * s_next, d * dt, v_lo, v_hi);
            }
        }
        // Lexicographic priority acc > vel > pos > curvature: intersect in that order; where a
        // set does not meet the ones before it, take the point of those nearest to it and stop.
        // Only the hard limits (acc, vel, pos) make the step TASK_INFEASIBLE; the curvature
        // bound is a planning margin.
        let alpha = if acc.is_empty() {
            task_ok = false;
            // The acceleration limits cannot all be met: the least-violating value.
            0.5 * (acc.lo + acc.hi)
        } else {
            let mut set = acc;
            let mut point = None;
            for (iv, hard) in [(&vel, true), (&pos, true), (&curv_iv, false)] {
                let cut = set.intersect(iv);
                if cut.is_empty() {
                    point = Some(set.clamp(iv.clamp(alpha_n)));
                    task_ok &= !hard;
                    break;
                }
                set = cut;
            }
            point.unwrap_or_else(|| set.clamp(alpha_n))
        };
        if !task_ok {
            flags_out |= flags::TASK_INFEASIBLE;
        }
        if alpha != alpha_n {
            if alpha <= acc.lo + 1e-12 || alpha >= acc.hi - 1e-12 {
                flags_out |= flags::ACC_LIMIT;
            }
            let near = |iv: &Interval| alpha <= iv.lo + 1e-12 || alpha >= iv.hi - 1e-12;
            if near(&vel) || near(&curv_iv) {
                flags_out |= flags::VEL_LIMIT;
            }
            if alpha <= pos.lo + 1e-12 || alpha >= pos.hi - 1e-12 {
                flags_out |= flags::POS_LIMIT;
            }
        }
        let qdd = qdd_t + n * alpha;

        // Output (all values finite by construction; checked once more to keep the promise).
        let phi_z = SerialModel::phi_of(&f, &Vector6::new(y[0], y[1], y[2], y[3], y[4], 0.0))[3];
        let phi_zd = jx.row(5).transpose().dot(&qd);
        let phi_zdd = jx.row(5).transpose().dot(&qdd) + jdx_qd[5];
        let phi_zdd_demand = jx.row(5).transpose().dot(&(qdd_t + n * alpha_n)) + jdx_qd[5];
        let cmd = SerialCommand {
            q,
            qd,
            qdd,
            x: Vector6::new(y[0], y[1], y[2], y[3], y[4], phi_z),
            xd: Vector6::new(yd[0], yd[1], yd[2], yd[3], yd[4], phi_zd),
            xdd: Vector6::new(ydd[0], ydd[1], ydd[2], ydd[3], ydd[4], phi_zdd),
        };
        let finite = [&cmd.q, &cmd.qd, &cmd.qdd, &cmd.x, &cmd.xd, &cmd.xdd]
            .iter()
            .all(|v| v.iter().all(|e| e.is_finite()));
        if !finite {
            return Err(StepError::Kinematics);
        }

        // Commit: D-term memory, 6. integration, bookkeeping.
        // Anti-windup: the stored D term always takes the current value, so what the limits
        // cut from its increment is dropped, not carried into later samples.
        self.nvd_prev = nvd;
        self.nvd_valid = true;
        self.n_prev = n;
        self.kappa_c_prev = kappa_c;
        self.kappa_c_valid = true;
        self.warm_svd = warm_svd;
        self.q = q + qd * dt + qdd * (0.5 * dt * dt);
        self.qd = qd + qdd * dt;
        self.settled = true;
        *out = cmd;
        self.last = cmd;
        self.has_last = true;
        self.steps += 1;
        Ok(StepStatus {
            h: h0,
            h_lim,
            dh_dphiz: dh,
            phi_z_rad: phi_z,
            phi_z_rate_rad_s: phi_zd,
            phi_z_acc_rad_s2: phi_zdd,
            phi_z_acc_demand_rad_s2: phi_zdd_demand,
            active_limits: flags_out,
        })
    }

    /// A step without nullspace motion: the task is tracked and the nullspace velocity is
    /// brought to rest within the limits (holds and controlled stops of the redundancy).
    pub fn hold_step(
        &mut self,
        sp: &TaskSetpoint,
        out: &mut SerialCommand,
    ) -> Result<StepStatus, StepError> {
        let saved = self.params.redundancy_enabled;
        self.params.redundancy_enabled = false;
        let r = self.step(sp, out);
        self.params.redundancy_enabled = saved;
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Isometry3, Vector3};

    /// The SVD fallback finds the same nullspace line as J_x⁻¹e6 (up to sign), and it is the
    /// nullspace of Ψ_q.
    #[test]
    fn svd_fallback_direction_matches_jx_inverse_e6() -> Result<(), StepError> {
        let mut m = SerialModel::ur5();
        m.tool = Isometry3::new(Vector3::new(0.0, 0.0, 0.1), Vector3::new(0.0, 0.5, 0.0));
        let c = SerialNullspaceController::new(
            &m,
            &ControllerParams::default(),
            &Vector6::new(0.05, -1.3, 1.9, -2.0, -0.4, 1.35),
        )
        .map_err(|_| StepError::Kinematics)?;
        for q in [
            Vector6::new(0.05, -1.3, 1.9, -2.0, -0.4, 1.35),
            Vector6::new(-0.7, -1.1, 1.2, -1.4, -1.4, -1.0),
            Vector6::new(0.9, -2.0, 0.7, -2.0, -2.2, 0.5),
        ] {
            let x = m.fk_x(&q);
            let y = Vector5::new(x[0], x[1], x[2], x[3], x[4]);
            let jx = m.jacobian_x(&q).map_err(kin)?;
            let psi_q = m.psi_q(&q, &y).map_err(kin)?;
            let h = cond6(&jx);
            let j6 = jx.lu().solve(&Vector6::ith(5, 1.0));
            let (n_lu, nrm) = c.nullspace_direction(j6.as_ref(), &psi_q, h)?;
            assert!(nrm.is_some());
            let (n_svd, none) = c.nullspace_direction(j6.as_ref(), &psi_q, f64::INFINITY)?;
            assert!(none.is_none());
            assert!((n_lu.dot(&n_svd).abs() - 1.0).abs() < 1e-10);
            assert!((psi_q * n_svd).amax() < 1e-12);
            assert!((psi_q * n_lu).amax() < 1e-12);
        }
        Ok(())
    }
}
