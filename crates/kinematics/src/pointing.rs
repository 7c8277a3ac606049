//! The seam between a robot model and the pointing-task controller and motion layer: what the
//! x-space nullspace controller (`motiongen_control::nullspace`) and the daemon's setpoint path
//! (`motiongen_motion`) need from a robot whose 6-DoF pose x = (r, φx, φy, φz) (Cardan X-Y-Z,
//! DESIGN.md §1) fixes its `N` joint coordinates: the IK of x, J̃x⁻¹ = ∂q/∂x and its velocity
//! product, the criterion matrix (whose condition number is h), the constraint residual and the
//! joint layout. Implemented by the 6-UPS hexapod (closed-form IK, N = 36) and by 6R arms
//! ([`SerialModel`], N = 6, IK by a bounded Newton iteration seeded with a nearby joint vector:
//! the previous command, which keeps the IK on its branch).
//!
//! Rules: every method is a pure function on fixed-size values — no allocation, no I/O, no
//! panics; every iteration has a cap. May not hold state (the seed is the caller's).

use crate::criteria::cond6;
use crate::hexapod::{HexapodModel, HexapodPose, SphericalJoint, ACTUATED_IN_LEG, NQ as HEX_NQ};
use crate::rotation::{cardan_xyz_to_matrix, wrap_pi};
use crate::serial::{SerialModel, N_JOINTS};
use crate::KinError;
use nalgebra::{Matrix6, SMatrix, SVector, Vector5, Vector6};

pub use crate::hexapod::JointLimitArrays;

/// J̃x⁻¹, q̇ = J̃x⁻¹·ẋ and the velocity-product term J̃̇x⁻¹·ẋ of q̈ = J̃x⁻¹ẍ + J̃̇x⁻¹ẋ at one state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointRates<const N: usize> {
    /// J̃x⁻¹ (N × 6).
    pub jtilde_inv: SMatrix<f64, N, 6>,
    /// q̇ = J̃x⁻¹·ẋ.
    pub qd: SVector<f64, N>,
    /// J̃̇x⁻¹·ẋ (the velocity-product part of q̈).
    pub qdd_vp: SVector<f64, N>,
}

/// q̇ = J̃x⁻¹·ẋ, q̈ = J̃x⁻¹·ẍ + J̃̇x⁻¹·ẋ and ∂q/∂φz (the 6th column of J̃x⁻¹, the task nullspace's
/// direction in joint space) at one state: what the controller's step needs of J̃x⁻¹.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TaskMotion<const N: usize> {
    /// q̇ = J̃x⁻¹·ẋ.
    pub qd: SVector<f64, N>,
    /// q̈ = J̃x⁻¹·ẍ + J̃̇x⁻¹·ẋ.
    pub qdd: SVector<f64, N>,
    /// ∂q/∂φz.
    pub j6: SVector<f64, N>,
}

/// A robot in a pointing task as the x-space controller and the motion layer see it (see the
/// module docs). `N`: joint coordinates (all joints, passive ones included).
pub trait PointingModel<const N: usize>: Copy + core::fmt::Debug + Send + Sync + 'static {
    /// Everything the IK computes for one pose (the input of the other methods).
    type Pose: Copy + core::fmt::Debug;
    /// Indices of the six actuated joints in q (the command's θ).
    const ACTUATED: [usize; 6];
    /// Short name for messages ("6-UPS hexapod", "6R arm").
    const KIND: &'static str;

    /// IK of x. `seed`: the joints of a nearby pose (the previous command); a closed-form model
    /// ignores it, an iterative one starts there and stays on its branch.
    fn ik_near(&self, x: &Vector6<f64>, seed: &SVector<f64, N>) -> Result<Self::Pose, KinError>;
    /// The joints of [`Self::ik_near`] alone (the same values; a model may skip what only the
    /// rates need: the hexapod's leg frames and Jacobians).
    fn ik_joints_near(
        &self,
        x: &Vector6<f64>,
        seed: &SVector<f64, N>,
    ) -> Result<SVector<f64, N>, KinError> {
        self.ik_near(x, seed).map(|p| *Self::pose_q(&p))
    }
    /// The joints of a pose.
    fn pose_q(pose: &Self::Pose) -> &SVector<f64, N>;
    /// The pose x of a pose.
    fn pose_x(pose: &Self::Pose) -> &Vector6<f64>;
    /// J̃x⁻¹, q̇ and the velocity-product term for the platform/tool rate `xd`.
    fn joint_rates(&self, pose: &Self::Pose, xd: &Vector6<f64>) -> Result<JointRates<N>, KinError>;
    /// [`TaskMotion`] for (ẋ, ẍ) (equal to [`Self::joint_rates`]' q̇, J̃x⁻¹ẍ + J̃̇x⁻¹ẋ and column 6
    /// of J̃x⁻¹ up to rounding; a model may compute it without forming J̃x⁻¹).
    fn task_motion(
        &self,
        pose: &Self::Pose,
        xd: &Vector6<f64>,
        xdd: &Vector6<f64>,
    ) -> Result<TaskMotion<N>, KinError> {
        let r = self.joint_rates(pose, xd)?;
        Ok(TaskMotion {
            qd: r.qd,
            qdd: r.jtilde_inv * xdd + r.qdd_vp,
            j6: r.jtilde_inv.column(5).into_owned(),
        })
    }
    /// J̃x⁻¹ alone.
    fn jtilde_inv_of(&self, pose: &Self::Pose) -> Result<SMatrix<f64, N, 6>, KinError>;
    /// q̇ = J̃x⁻¹·ẋ alone (equal to `jtilde_inv_of(pose)? * xd` up to rounding; a model may
    /// compute it without forming J̃x⁻¹).
    fn joint_velocity_of(
        &self,
        pose: &Self::Pose,
        xd: &Vector6<f64>,
    ) -> Result<SVector<f64, N>, KinError> {
        self.jtilde_inv_of(pose).map(|j| j * xd)
    }
    /// q̇ and q̈ of [`Self::task_motion`] alone (the same values; a model may skip the φz
    /// column).
    fn velocity_and_acceleration(
        &self,
        pose: &Self::Pose,
        xd: &Vector6<f64>,
        xdd: &Vector6<f64>,
    ) -> Result<(SVector<f64, N>, SVector<f64, N>), KinError> {
        self.task_motion(pose, xd, xdd).map(|m| (m.qd, m.qdd))
    }
    /// The 6 × 6 matrix whose 2-norm condition number is the criterion h (hexapod: J_x⁻¹; arm:
    /// J_x — the same number).
    fn criterion_matrix(&self, pose: &Self::Pose) -> Matrix6<f64>;
    /// The actuators' inverse Jacobian J_x⁻¹ (θ̇ = J_x⁻¹·ẋ; the actuator-space scheme).
    fn actuated_jx_inv(&self, pose: &Self::Pose) -> Matrix6<f64>;
    /// ∂(criterion matrix)/∂φz with y held (the analytic gradient of h).
    fn criterion_matrix_dphiz(&self, pose: &Self::Pose) -> Matrix6<f64>;
    /// [`Self::criterion_matrix_dphiz`] given ∂q/∂φz (`j6`, the column of J̃x⁻¹ the step has
    /// already): a model whose derivative needs it does not solve for it again.
    fn criterion_matrix_dphiz_given(
        &self,
        pose: &Self::Pose,
        j6: &SVector<f64, N>,
    ) -> Matrix6<f64> {
        let _ = j6;
        self.criterion_matrix_dphiz(pose)
    }
    /// h at x (IK seeded with `seed`): the second evaluation of the gradient quotient.
    fn criterion_near(&self, x: &Vector6<f64>, seed: &SVector<f64, N>) -> Result<f64, KinError>;
    /// Per-joint limits.
    fn limits_of(&self) -> JointLimitArrays<N>;
    /// |Φ(q, x)|∞: how far q is off the constraint manifold at x.
    fn residual_amax(&self, q: &SVector<f64, N>, x: &Vector6<f64>) -> f64;
    /// Sanity check of the model (static reason).
    fn check(&self) -> Result<(), &'static str>;
    /// Joint `i` is prismatic (no angle wrapping).
    fn is_prismatic(i: usize) -> bool;
    /// Joint `i` is the middle angle of a passive joint's Euler representation (universal q2,
    /// spherical q5 of the hexapod): its outer angles are undefined where sin q_i = 0.
    fn is_euler_middle(i: usize) -> bool;
    /// The spherical joints read as ball joints ([`crate::ball`]): the index of each one's first
    /// chain angle (its angles are i, i + 1, i + 2). At a ball joint the q̇ and q̈ limits of
    /// index i bound |ω| and |α| of its rotation, and continuity is of the rotation, not of the
    /// three angles (the gate, the invariant). Empty for a serial arm and for a hexapod whose
    /// spherical joints are gimbals. At most [`MAX_BALL_JOINTS`].
    fn ball_joints(&self) -> &'static [usize] {
        &[]
    }
    /// Joint `i` is one of a ball joint's three angles (see [`Self::ball_joints`]).
    fn in_ball_joint(&self, _i: usize) -> bool {
        false
    }
    /// (|ω| max, |α| max) of the ball joints, rad/s and rad/s² ([`crate::ball::limits_from_angles`]
    /// of the passive limits); unused where there are none.
    fn ball_limits(&self) -> (f64, f64) {
        (f64::INFINITY, f64::INFINITY)
    }
    /// `q` is on the same IK branch as `q_ref` (no joint re-labelled on the way).
    fn same_branch(q: &SVector<f64, N>, q_ref: &SVector<f64, N>) -> bool;
    /// Whether every joint is inside its position limits at x (the workspace check of goals),
    /// the IK seeded with `seed`.
    fn inside_at(&self, x: &Vector6<f64>, seed: &SVector<f64, N>) -> bool;
    /// [`Self::inside_at`] along a chain of nearby poses: the IK seeded with `seed`, which
    /// becomes the joints found (an iterative model then stays on the seed's branch, with the
    /// bounded iterations of a 1 ms step: ≤ [`ARM_IK_MAX_ITER`]); a closed-form model as
    /// `inside_at`.
    fn inside_along(&self, x: &Vector6<f64>, seed: &mut SVector<f64, N>) -> bool {
        self.inside_at(x, seed)
    }
    /// Whether some φz puts every joint inside its position limits at task pose `y` (the goal
    /// check of `target`), trying `phi_z_now` first; bounded work (see the implementations).
    fn reachable_any_phi_z(&self, y: &Vector5<f64>, phi_z_now: f64, seed: &SVector<f64, N>)
        -> bool;
}

fn x_of(y: &Vector5<f64>, phi_z: f64) -> Vector6<f64> {
    Vector6::new(y[0], y[1], y[2], y[3], y[4], phi_z)
}

/// The first chain angle (q4) of each leg's spherical joint.
const HEX_BALL_JOINTS: [usize; MAX_BALL_JOINTS] = [3, 9, 15, 21, 27, 33];

/// The most ball joints a model has ([`PointingModel::ball_joints`]): the hexapod's six (the
/// output gate keeps per-joint scratch of this size).
pub const MAX_BALL_JOINTS: usize = 6;

/// φz samples of the hexapod's goal check (over the full turn, besides the current φz).
pub const HEXAPOD_GOAL_PHI_SAMPLES: usize = 72;

/// max |vᵢ|, +∞ if any entry is NaN (nalgebra's `amax` skips a NaN unless it is the last
/// component, so a NaN residual would read as small).
fn amax_nan_inf<const R: usize>(v: &SVector<f64, R>) -> f64 {
    if v.iter().any(|e| e.is_nan()) {
        f64::INFINITY
    } else {
        v.amax()
    }
}

/// |sin| of a passive middle angle below which [`PointingModel::same_branch`] does not compare
/// that joint's outer angles (their branch is ill-defined there).
pub const PASSIVE_SINGULAR_SIN: f64 = 0.1;

impl PointingModel<HEX_NQ> for HexapodModel {
    type Pose = HexapodPose;
    const ACTUATED: [usize; 6] = [
        ACTUATED_IN_LEG,
        6 + ACTUATED_IN_LEG,
        12 + ACTUATED_IN_LEG,
        18 + ACTUATED_IN_LEG,
        24 + ACTUATED_IN_LEG,
        30 + ACTUATED_IN_LEG,
    ];
    const KIND: &'static str = "6-UPS hexapod";

    fn ik_near(
        &self,
        x: &Vector6<f64>,
        _seed: &SVector<f64, HEX_NQ>,
    ) -> Result<HexapodPose, KinError> {
        self.ik_closed_axes(x)
    }
    fn ik_joints_near(
        &self,
        x: &Vector6<f64>,
        _seed: &SVector<f64, HEX_NQ>,
    ) -> Result<SVector<f64, HEX_NQ>, KinError> {
        self.ik_joints(x)
    }
    fn pose_q(pose: &HexapodPose) -> &SVector<f64, HEX_NQ> {
        &pose.q
    }
    fn pose_x(pose: &HexapodPose) -> &Vector6<f64> {
        &pose.x
    }
    fn joint_rates(
        &self,
        pose: &HexapodPose,
        xd: &Vector6<f64>,
    ) -> Result<JointRates<HEX_NQ>, KinError> {
        self.rates(pose, xd)
    }
    fn task_motion(
        &self,
        pose: &HexapodPose,
        xd: &Vector6<f64>,
        xdd: &Vector6<f64>,
    ) -> Result<TaskMotion<HEX_NQ>, KinError> {
        let (qd, qdd, j6) = HexapodModel::task_motion(self, pose, xd, xdd)?;
        Ok(TaskMotion { qd, qdd, j6 })
    }
    fn jtilde_inv_of(&self, pose: &HexapodPose) -> Result<SMatrix<f64, HEX_NQ, 6>, KinError> {
        self.jtilde_inv(pose)
    }
    fn joint_velocity_of(
        &self,
        pose: &HexapodPose,
        xd: &Vector6<f64>,
    ) -> Result<SVector<f64, HEX_NQ>, KinError> {
        self.joint_velocity(pose, xd)
    }
    fn velocity_and_acceleration(
        &self,
        pose: &HexapodPose,
        xd: &Vector6<f64>,
        xdd: &Vector6<f64>,
    ) -> Result<(SVector<f64, HEX_NQ>, SVector<f64, HEX_NQ>), KinError> {
        HexapodModel::velocity_and_acceleration(self, pose, xd, xdd)
    }
    fn criterion_matrix(&self, pose: &HexapodPose) -> Matrix6<f64> {
        self.jx_inv(pose)
    }
    fn actuated_jx_inv(&self, pose: &HexapodPose) -> Matrix6<f64> {
        self.jx_inv(pose)
    }
    fn criterion_matrix_dphiz(&self, pose: &HexapodPose) -> Matrix6<f64> {
        self.jx_inv_dphiz(pose)
    }
    fn criterion_near(
        &self,
        x: &Vector6<f64>,
        _seed: &SVector<f64, HEX_NQ>,
    ) -> Result<f64, KinError> {
        self.cond_at(x).map(|v| v.0)
    }
    fn limits_of(&self) -> JointLimitArrays<HEX_NQ> {
        self.joint_limits()
    }
    fn residual_amax(&self, q: &SVector<f64, HEX_NQ>, x: &Vector6<f64>) -> f64 {
        self.phi_amax(q, x)
    }
    fn check(&self) -> Result<(), &'static str> {
        self.validate()
    }
    fn is_prismatic(i: usize) -> bool {
        i % 6 == ACTUATED_IN_LEG
    }
    fn is_euler_middle(i: usize) -> bool {
        i % 6 == 1 || i % 6 == 4
    }
    fn ball_joints(&self) -> &'static [usize] {
        match self.limits.spherical_joint {
            SphericalJoint::Ball => &HEX_BALL_JOINTS,
            SphericalJoint::Gimbal => &[],
        }
    }
    fn in_ball_joint(&self, i: usize) -> bool {
        self.limits.spherical_joint == SphericalJoint::Ball && (3..=5).contains(&(i % 6))
    }
    fn ball_limits(&self) -> (f64, f64) {
        crate::ball::limits_from_angles(
            self.limits.passive_qd_max_rad_s,
            self.limits.passive_qdd_max_rad_s2,
        )
    }
    fn same_branch(q: &SVector<f64, HEX_NQ>, q_ref: &SVector<f64, HEX_NQ>) -> bool {
        // No passive joint flips by ~π (the universal and spherical joints' own singularity);
        // where a middle angle is near it, its outer angles are not compared.
        let deg = |m: usize| {
            q[m].sin().abs() < PASSIVE_SINGULAR_SIN || q_ref[m].sin().abs() < PASSIVE_SINGULAR_SIN
        };
        // The angle's own comparison first: the sines only where it fails (the same verdict).
        (0..HEX_NQ).all(|i| {
            let leg = 6 * (i / 6);
            i % 6 == 2
                || wrap_pi(q[i] - q_ref[i]).abs() < 1.0
                || match i % 6 {
                    0 => deg(leg + 1),
                    3 | 5 => deg(leg + 4),
                    _ => false,
                }
        })
    }
    fn inside_at(&self, x: &Vector6<f64>, _seed: &SVector<f64, HEX_NQ>) -> bool {
        let lim = &self.limits;
        let passive_free = lim.universal_q_max_rad.is_infinite()
            && lim.spherical_q_max_rad.is_infinite()
            && lim.universal_deflection_max_rad.is_infinite()
            && lim.spherical_deflection_max_rad.is_infinite();
        let l = self.leg_lengths_m(x);
        if !l
            .iter()
            .all(|v| *v >= lim.stroke_min_m && *v <= lim.stroke_max_m)
        {
            return false;
        }
        if passive_free {
            return true;
        }
        let jl = self.joint_limits();
        self.ik(x)
            .map(|pose| (0..HEX_NQ).all(|i| pose.q[i] >= jl.q_min[i] && pose.q[i] <= jl.q_max[i]))
            .unwrap_or(false)
    }
    /// The current φz, then [`HEXAPOD_GOAL_PHI_SAMPLES`] samples over the full turn (closed-form
    /// IK: at most 73 evaluations).
    fn reachable_any_phi_z(
        &self,
        y: &Vector5<f64>,
        phi_z_now: f64,
        seed: &SVector<f64, HEX_NQ>,
    ) -> bool {
        if self.inside_at(&x_of(y, phi_z_now), seed) {
            return true;
        }
        let step = core::f64::consts::TAU / HEXAPOD_GOAL_PHI_SAMPLES as f64;
        (0..HEXAPOD_GOAL_PHI_SAMPLES)
            .any(|k| self.inside_at(&x_of(y, -core::f64::consts::PI + k as f64 * step), seed))
    }
}

/// Newton iterations of the arm's seeded IK (the seed of a 1 ms step is O(v·dt) away: 2–3 are
/// used; a goal check's chain of φz samples uses a few more).
pub const ARM_IK_MAX_ITER: usize = 12;
/// The arm's IK stops once |Φ|∞ is below this (m, rad).
pub const ARM_IK_TOL: f64 = 1e-14;
/// An arm IK that ends above this |Φ|∞ fails ([`KinError::NoConvergence`]).
pub const ARM_IK_ACCEPT: f64 = 1e-11;
/// Largest joint change of one Newton step (max norm), rad: keeps the iteration on the seed's
/// branch.
pub const ARM_IK_MAX_STEP_RAD: f64 = 0.2;
/// φz samples each way from the current φz of the arm's goal check, continued from one to the
/// next ([`ARM_GOAL_PHI_STEP_RAD`] apart: ±90°).
pub const ARM_GOAL_PHI_STEPS: usize = 6;
/// Spacing of the arm's goal-check φz samples, rad (15°).
pub const ARM_GOAL_PHI_STEP_RAD: f64 = core::f64::consts::PI / 12.0;
/// Newton iterations of the arm's IK at the goal from the current joints (a goal may be far).
pub const ARM_GOAL_IK_MAX_ITER: usize = 36;

/// What the arm's IK computes for one pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmPose {
    /// Tool pose x = (r_m, φ_rad).
    pub x: Vector6<f64>,
    /// Joint angles, rad.
    pub q: Vector6<f64>,
    /// Analytic Jacobian J_x(q) (Cardan rates).
    pub jx: Matrix6<f64>,
    /// Joint axes and tool frame at q (what J_x and its derivatives are computed from: the
    /// rates and the criterion derivative reuse them instead of running the chain again).
    pub frames: crate::serial::JointFrames,
}

impl SerialModel {
    /// Seeded IK of the tool pose x: Newton on Φ(q, x) = 0 from `seed`,
    /// q ← q − Φ_q⁻¹Φ (each step bounded to [`ARM_IK_MAX_STEP_RAD`]), at most `max_iter`
    /// iterations. Stays on the seed's branch for a nearby x.
    pub fn ik_seeded(
        &self,
        x: &Vector6<f64>,
        seed: &Vector6<f64>,
        max_iter: usize,
    ) -> Result<ArmPose, KinError> {
        if !x.iter().chain(seed.iter()).all(|v| v.is_finite()) {
            return Err(KinError::NonFinite);
        }
        if x[4].cos().abs() < crate::serial::GIMBAL_LOCK_COS_MIN {
            return Err(KinError::GimbalLock);
        }
        let mut q = *seed;
        // At most `max_iter` Newton steps; the residual after the last one is checked below.
        // One pass along the chain per iterate: Φ, Φ_q and, at the last, J_x from its frames;
        // R(x) formed once, Φ_q from Φ's residual angles (the values of `phi_of`/`phi_q_of`).
        let r_d = cardan_xyz_to_matrix(&nalgebra::Vector3::new(x[3], x[4], x[5]));
        let mut f = self.joint_frames(&q);
        let (mut r, mut theta) = SerialModel::phi_at(&f, x, &r_d);
        for _ in 0..max_iter {
            if !r.iter().all(|v| v.is_finite()) {
                return Err(KinError::NonFinite);
            }
            if r.amax() <= ARM_IK_TOL {
                break;
            }
            let jq = SerialModel::phi_q_at(&f, &r_d, &theta).map_err(|_| KinError::GimbalLock)?;
            let dq = jq.lu().solve(&r).ok_or(KinError::Singular)?;
            let scale = (ARM_IK_MAX_STEP_RAD / dq.amax()).min(1.0);
            q -= dq * scale;
            f = self.joint_frames(&q);
            (r, theta) = SerialModel::phi_at(&f, x, &r_d);
        }
        if !r.iter().all(|v| v.is_finite()) {
            return Err(KinError::NonFinite);
        }
        if r.amax() > ARM_IK_ACCEPT {
            return Err(KinError::NoConvergence);
        }
        let jx = SerialModel::jacobian_x_of(&f).map_err(|_| KinError::GimbalLock)?;
        Ok(ArmPose {
            x: *x,
            q,
            jx,
            frames: f,
        })
    }
}

impl PointingModel<N_JOINTS> for SerialModel {
    type Pose = ArmPose;
    const ACTUATED: [usize; 6] = [0, 1, 2, 3, 4, 5];
    const KIND: &'static str = "6R arm";

    fn ik_near(&self, x: &Vector6<f64>, seed: &Vector6<f64>) -> Result<ArmPose, KinError> {
        self.ik_seeded(x, seed, ARM_IK_MAX_ITER)
    }
    fn pose_q(pose: &ArmPose) -> &Vector6<f64> {
        &pose.q
    }
    fn pose_x(pose: &ArmPose) -> &Vector6<f64> {
        &pose.x
    }
    fn joint_rates(&self, pose: &ArmPose, xd: &Vector6<f64>) -> Result<JointRates<6>, KinError> {
        // q̇ = J_x⁻¹ẋ; q̈ = J_x⁻¹(ẍ − J̇_x q̇): the velocity product is −J_x⁻¹·J̇_x q̇.
        let lu = pose.jx.lu();
        let jtilde_inv = lu.try_inverse().ok_or(KinError::Singular)?;
        let qd = jtilde_inv * xd;
        let jdqd =
            SerialModel::jdot_x_qdot_of(&pose.frames, &qd).map_err(|_| KinError::GimbalLock)?;
        let qdd_vp = -(jtilde_inv * jdqd);
        Ok(JointRates {
            jtilde_inv,
            qd,
            qdd_vp,
        })
    }
    fn task_motion(
        &self,
        pose: &ArmPose,
        xd: &Vector6<f64>,
        xdd: &Vector6<f64>,
    ) -> Result<TaskMotion<6>, KinError> {
        // One LU of J_x: q̇ = J_x⁻¹ẋ, then [q̈ ∂q/∂φz] = J_x⁻¹[ẍ − J̇_x q̇, e6].
        let lu = pose.jx.lu();
        let qd = lu.solve(xd).ok_or(KinError::Singular)?;
        let jdqd =
            SerialModel::jdot_x_qdot_of(&pose.frames, &qd).map_err(|_| KinError::GimbalLock)?;
        let mut rhs = nalgebra::Matrix6x2::zeros();
        rhs.set_column(0, &(xdd - jdqd));
        rhs[(5, 1)] = 1.0;
        if !lu.solve_mut(&mut rhs) {
            return Err(KinError::Singular);
        }
        Ok(TaskMotion {
            qd,
            qdd: rhs.column(0).into_owned(),
            j6: rhs.column(1).into_owned(),
        })
    }
    fn jtilde_inv_of(&self, pose: &ArmPose) -> Result<Matrix6<f64>, KinError> {
        pose.jx.try_inverse().ok_or(KinError::Singular)
    }
    fn criterion_matrix(&self, pose: &ArmPose) -> Matrix6<f64> {
        pose.jx
    }
    fn actuated_jx_inv(&self, pose: &ArmPose) -> Matrix6<f64> {
        pose.jx
            .try_inverse()
            .unwrap_or_else(|| Matrix6::from_element(f64::NAN))
    }
    fn criterion_matrix_dphiz(&self, pose: &ArmPose) -> Matrix6<f64> {
        // ∂J_x/∂φz = J̇_x along the self-motion q̇ = J_x⁻¹e6 (φ̇ = e6; T(φ) has no φz
        // derivative), see [`SerialModel::jacobian_x_and_dot`].
        let Some(j6) = pose
            .jx
            .lu()
            .solve(&Vector6::new(0.0, 0.0, 0.0, 0.0, 0.0, 1.0))
        else {
            return Matrix6::from_element(f64::NAN);
        };
        self.criterion_matrix_dphiz_given(pose, &j6)
    }
    fn criterion_matrix_dphiz_given(&self, pose: &ArmPose, j6: &Vector6<f64>) -> Matrix6<f64> {
        SerialModel::jacobian_x_dot_of(&pose.frames, j6)
            .unwrap_or_else(|_| Matrix6::from_element(f64::NAN))
    }
    fn criterion_near(&self, x: &Vector6<f64>, seed: &Vector6<f64>) -> Result<f64, KinError> {
        self.ik_seeded(x, seed, ARM_IK_MAX_ITER)
            .map(|p| cond6(&p.jx))
    }
    fn limits_of(&self) -> JointLimitArrays<6> {
        let l = &self.limits;
        JointLimitArrays {
            q_min: l.q_min_rad,
            q_max: l.q_max_rad,
            qd_max: l.qd_max_rad_s,
            qdd_max: l.qdd_max_rad_s2,
        }
    }
    fn residual_amax(&self, q: &Vector6<f64>, x: &Vector6<f64>) -> f64 {
        amax_nan_inf(&self.phi(q, x))
    }
    fn check(&self) -> Result<(), &'static str> {
        let l = &self.limits;
        for i in 0..N_JOINTS {
            if l.q_min_rad[i].is_nan()
                || l.q_max_rad[i].is_nan()
                || l.q_min_rad[i] >= l.q_max_rad[i]
            {
                return Err("joint position limits must satisfy min < max");
            }
            for v in [l.qd_max_rad_s[i], l.qdd_max_rad_s2[i]] {
                if !(v > 0.0 && v.is_finite()) {
                    return Err("velocity and acceleration limits must be positive and finite");
                }
            }
        }
        let q0 = Vector6::zeros();
        if !self.fk_x(&q0).iter().all(|v| v.is_finite()) {
            return Err("forward kinematics not finite");
        }
        Ok(())
    }
    fn is_prismatic(_i: usize) -> bool {
        false
    }
    fn is_euler_middle(_i: usize) -> bool {
        false
    }
    fn same_branch(q: &Vector6<f64>, q_ref: &Vector6<f64>) -> bool {
        (0..N_JOINTS).all(|i| (q[i] - q_ref[i]).abs() < 1.0)
    }
    fn inside_at(&self, x: &Vector6<f64>, seed: &Vector6<f64>) -> bool {
        self.ik_seeded(x, seed, ARM_GOAL_IK_MAX_ITER)
            .map(|p| self.q_inside_limits(&p.q))
            .unwrap_or(false)
    }
    fn inside_along(&self, x: &Vector6<f64>, seed: &mut Vector6<f64>) -> bool {
        match self.ik_seeded(x, seed, ARM_IK_MAX_ITER) {
            Ok(p) if Self::same_branch(&p.q, seed) => {
                *seed = p.q;
                self.q_inside_limits(&p.q)
            }
            _ => false,
        }
    }
    /// The IK at (y, φz_now) from the current joints (≤ [`ARM_GOAL_IK_MAX_ITER`] iterations),
    /// then continued over φz in [`ARM_GOAL_PHI_STEPS`] steps of [`ARM_GOAL_PHI_STEP_RAD`]
    /// each way, each seeded with its neighbour's solution (≤ [`ARM_IK_MAX_ITER`] each): at most
    /// 36 + 12·12 Newton iterations. A goal whose IK from the current joints fails is refused.
    fn reachable_any_phi_z(&self, y: &Vector5<f64>, phi_z_now: f64, seed: &Vector6<f64>) -> bool {
        let Ok(p0) = self.ik_seeded(&x_of(y, phi_z_now), seed, ARM_GOAL_IK_MAX_ITER) else {
            return false;
        };
        if self.q_inside_limits(&p0.q) {
            return true;
        }
        for dir in [1.0, -1.0] {
            let mut q = p0.q;
            for k in 1..=ARM_GOAL_PHI_STEPS {
                let phi = phi_z_now + dir * k as f64 * ARM_GOAL_PHI_STEP_RAD;
                match self.ik_seeded(&x_of(y, phi), &q, ARM_IK_MAX_ITER) {
                    Ok(p) if self.q_inside_limits(&p.q) => return true,
                    Ok(p) => q = p.q,
                    Err(_) => break,
                }
            }
        }
        false
    }
}

impl SerialModel {
    /// Every joint inside its position limits.
    pub fn q_inside_limits(&self, q: &Vector6<f64>) -> bool {
        let l = &self.limits;
        (0..N_JOINTS).all(|i| q[i] >= l.q_min_rad[i] && q[i] <= l.q_max_rad[i])
    }
}
