//! 6-UPS hexapod kinematics: closed-form inverse kinematics (actuated θ and all 36 joints), the
//! manipulator Jacobian inverse J_x⁻¹ in Cardan rates, the full-joint Jacobian J̃x⁻¹ and its
//! time derivative, the reduced (Ψ ∈ R³⁵) and full (Φ ∈ R³⁶) constraint models with their
//! derivatives, forward kinematics θ → x by bounded Newton, and the criterion h = cond(J_x⁻¹).
//!
//! Joint order: leg-major, q = (q_11 … q_16, q_21 …, q_66); per leg: universal (q_1, q_2),
//! prismatic (q_3 = leg length, actuated), spherical (q_4, q_5, q_6). Leg chain in modified DH
//! with α = (0, π/2, π/2, 0, π/2, π/2), all a and d zero except d_3 = q_3 (DESIGN.md §3).
//!
//! Conventions (DESIGN.md §2): x = (r, φ) with R = Rx(φx)·Ry(φy)·Rz(φz); ẋ uses Cardan-angle
//! rates. Two equivalent constraint formulations are provided:
//! - [`HexapodModel::psi`] / [`HexapodModel::phi`]: the paper's, legs 2..6 rotation relative to
//!   leg 1, so that Ψ does not depend on φz;
//! - per-leg twists (each leg against the platform pose x): block-diagonal Φ_q, used for
//!   J̃x⁻¹ = −Φ_q⁻¹Φ_x (one 6 × 6 solve per leg). On the manifold both give the same J̃x⁻¹ (tested).
//!
//! No I/O, no allocation, no panics: failures are [`KinError`] values.

use crate::rotation::{
    cardan_rate_matrix, cardan_rate_matrix_dot, cardan_xyz_to_matrix, matrix_to_cardan_xyz,
    matrix_to_zyx, rot_x, rot_z, rot_z_sc, skew, zyx_rate_matrix, zyx_rate_matrix_dot,
};
use crate::KinError;
use nalgebra::{Matrix3, Matrix6, SMatrix, SVector, Vector3, Vector5, Vector6};

/// Number of legs.
pub const N_LEGS: usize = 6;
/// Number of joints (6 per leg).
pub const NQ: usize = 36;
/// Index of the actuated (prismatic) joint within a leg.
pub const ACTUATED_IN_LEG: usize = 2;

/// All 36 joint coordinates (rad for revolute, m for the prismatic joints).
pub type Vector36 = SVector<f64, NQ>;
/// The reduced constraint vector Ψ.
pub type Vector35 = SVector<f64, 35>;
/// J̃x⁻¹: all joint velocities from the platform velocity ẋ (Cardan rates).
pub type Matrix36x6 = SMatrix<f64, NQ, 6>;
/// Ψ_q.
pub type Matrix35x36 = SMatrix<f64, 35, NQ>;
/// Ψ_y.
pub type Matrix35x5 = SMatrix<f64, 35, 5>;
/// Φ_q.
pub type Matrix36 = SMatrix<f64, NQ, NQ>;

/// Joint limits of the hexapod (Table 1 of the paper). Passive joints have no position limits
/// unless given.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HexapodLimits {
    /// Minimum leg length (prismatic joint), m.
    pub stroke_min_m: f64,
    /// Maximum leg length, m.
    pub stroke_max_m: f64,
    /// Maximum |q̇| of the prismatic joints, m/s.
    pub stroke_qd_max_m_s: f64,
    /// Maximum |q̈| of the prismatic joints, m/s².
    pub stroke_qdd_max_m_s2: f64,
    /// Maximum |q̇| of the passive (universal and spherical) joints, rad/s.
    pub passive_qd_max_rad_s: f64,
    /// Maximum |q̈| of the passive joints, rad/s².
    pub passive_qdd_max_rad_s2: f64,
    /// Optional symmetric position limit of the universal joints' deflection, rad
    /// (infinite = not set).
    pub universal_q_max_rad: f64,
    /// Optional symmetric position limit of the spherical joints, rad (infinite = not set).
    pub spherical_q_max_rad: f64,
    /// Optional deflection limit of the universal joints, rad (infinite = not set): the middle
    /// angle q2 stays in [90° − d, 90° + d]. The two-axis model is singular at q2 = 0 and π
    /// (the leg along the first, base-fixed axis: q1 undefined, its rate unbounded); a real
    /// joint's yoke stops it well before (the manufacturer's maximum tilt from its centre).
    pub universal_deflection_max_rad: f64,
    /// Optional deflection limit of the spherical joints, rad (infinite = not set): the middle
    /// angle q5 stays in [90° − d, 90° + d]. The three-axis model is singular at q5 = 0 and π
    /// (the leg along the platform normal: q4 and q6 defined only up to their sum or difference,
    /// their Euler rates unbounded); a real joint's housing cone stops it before that.
    pub spherical_deflection_max_rad: f64,
    /// What the spherical joints are, which decides what their q̇ and q̈ limits bound.
    pub spherical_joint: SphericalJoint,
}

/// How a spherical joint is built, and so what `passive_qd_max` / `passive_qdd_max` bound at it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SphericalJoint {
    /// A ball joint (no pins): the three chain angles q4..q6 are coordinates of one relative
    /// rotation. The limits bound the norm of its angular velocity |ω| and acceleration |α|
    /// relative to the leg ([`crate::ball`]), and continuity is of the rotation; the three
    /// angles' own rates are unbounded near q5 = 0/π (their representation singularity), which
    /// is no physical motion. The safety layer (gate, invariant) reads the limits so; the paper's
    /// analyses count per angle (Table 1 as the authors apply it).
    Ball,
    /// Three pins in series (a gimbal): each angle's rate and acceleration is limited — the
    /// reading of Table 1 for a serial chain, singular at q5 = 0/π.
    Gimbal,
}

impl HexapodLimits {
    /// Table 1 of the paper.
    pub const ICINCO2021: Self = Self {
        stroke_min_m: 0.6,
        stroke_max_m: 1.2,
        stroke_qd_max_m_s: 2.0,
        stroke_qdd_max_m_s2: 20.0,
        passive_qd_max_rad_s: 45.0 * std::f64::consts::PI / 180.0,
        passive_qdd_max_rad_s2: 20.0,
        universal_q_max_rad: f64::INFINITY,
        spherical_q_max_rad: f64::INFINITY,
        universal_deflection_max_rad: f64::INFINITY,
        spherical_deflection_max_rad: f64::INFINITY,
        spherical_joint: SphericalJoint::Ball,
    };
}

/// Per-joint limit arrays for all 36 joints (leg-major order).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointLimitArrays<const N: usize> {
    /// Lower position limit (−∞ where none).
    pub q_min: [f64; N],
    /// Upper position limit (+∞ where none).
    pub q_max: [f64; N],
    /// Maximum |q̇|.
    pub qd_max: [f64; N],
    /// Maximum |q̈|.
    pub qdd_max: [f64; N],
}

/// Geometry of a 6-UPS hexapod: joint points and leg frames. Base, platform and end-effector
/// frames carry no further offsets (the end effector is the platform frame).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HexapodModel {
    /// Base joint centres A_i in the base frame, m.
    pub base_points_m: [Vector3<f64>; N_LEGS],
    /// Orientation of each leg's base frame (its z axis is the first universal-joint axis).
    pub base_frames: [Matrix3<f64>; N_LEGS],
    /// Platform coupling points B_i in the platform frame, m.
    pub platform_points_m: [Vector3<f64>; N_LEGS],
    /// Orientation of each coupling frame in the platform frame.
    pub platform_frames: [Matrix3<f64>; N_LEGS],
    /// Joint limits.
    pub limits: HexapodLimits,
}

/// Everything the closed-form IK computes for one pose x; the input to the Jacobians.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HexapodPose {
    /// Platform pose x = (r_m, φ_rad).
    pub x: Vector6<f64>,
    /// Platform rotation R(φ).
    pub r_platform: Matrix3<f64>,
    /// Cardan-rate matrix T(φ).
    pub t_rate: Matrix3<f64>,
    /// All 36 joint coordinates.
    pub q: Vector36,
    /// Leg unit vectors u_i (base frame), from A_i to B_i.
    pub u: [Vector3<f64>; N_LEGS],
    /// R·b_i: platform coupling points relative to the platform origin, base frame, m.
    pub rb_m: [Vector3<f64>; N_LEGS],
    /// Each leg's vector from its base joint to its coupling point as its chain gives it
    /// (z₃·θ), base frame, m: with the axes, what [`Self::leg_jacobian`] is formed from.
    leg_l: [Vector3<f64>; N_LEGS],
    /// Joint axes z_1..z_6 of every leg (base frame), for the time derivatives.
    leg_axes: [[Vector3<f64>; 6]; N_LEGS],
}

/// Everything the controller needs from the velocity level at one state, computed with one
/// factorisation per leg ([`HexapodModel::rates`]).
pub type HexapodRates = crate::pointing::JointRates<NQ>;

impl HexapodPose {
    /// Leg `leg`'s geometric Jacobian at the coupling point (rows: v_B, ω), base frame — formed
    /// on demand (the factorising rate functions and the planner need it; the step's closed-form
    /// leg rates do not, so the IK does not form it).
    #[inline]
    pub fn leg_jacobian(&self, leg: usize) -> Matrix6<f64> {
        HexapodModel::leg_jacobian(&LegFrames {
            z: self.leg_axes[leg],
            l: self.leg_l[leg],
            r_end: Matrix3::identity(),
        })
    }

    /// Actuated joint positions θ (leg lengths), m.
    #[inline]
    pub fn theta_m(&self) -> Vector6<f64> {
        Vector6::from_fn(|i, _| self.q[6 * i + ACTUATED_IN_LEG])
    }
}

/// Frames of one leg chain (base frame coordinates).
#[derive(Clone, Copy, Debug)]
struct LegFrames {
    /// Joint axes z_1..z_6.
    z: [Vector3<f64>; 6],
    /// Leg vector L = B − A, m.
    l: Vector3<f64>,
    /// Rotation of the last leg frame (= platform coupling frame when closed).
    r_end: Matrix3<f64>,
}

#[inline]
fn rot_x_half_pi() -> Matrix3<f64> {
    Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0)
}

/// Closed-form solve of one UPS leg's J_leg·q̇_leg = (v, ω) (the twist of its coupling point),
/// without a 6 × 6 factorisation. With the leg's structure — J_leg = [z₁×l z₂×l z₃ 0 0 0;
/// z₁ z₂ 0 z₄ z₅ z₆], z₃ = z₄ = l/|l| —: q̇₃ = z₃·v (z₁×l and z₂×l are ⟂ l); the universal
/// joint's two rates by Cramer's rule in the plane ⟂ l, q̇₁ = ((v×a₂)·n)/|n|²,
/// q̇₂ = ((a₁×v)·n)/|n|² with aᵢ = zᵢ×l, n = a₁×a₂ (∥ l, so v's z₃ part drops out); the
/// spherical joint's three by Cramer's rule on ω − z₁q̇₁ − z₂q̇₂ = [z₄ z₅ z₆]·(q̇₄, q̇₅, q̇₆).
/// Equal to the LU solve of the leg Jacobian up to rounding (tested against
/// [`HexapodModel::rates`], which factorises it).
#[derive(Clone, Copy, Debug)]
struct LegSolver {
    z1: Vector3<f64>,
    z2: Vector3<f64>,
    z3: Vector3<f64>,
    a1: Vector3<f64>,
    a2: Vector3<f64>,
    n_over_nn: Vector3<f64>,
    /// (z₅×z₆, z₆×z₄, z₄×z₅)/(z₄·(z₅×z₆)).
    c: [Vector3<f64>; 3],
}

impl LegSolver {
    #[inline]
    fn new(fr: &LegFrames) -> Result<Self, KinError> {
        let z = &fr.z;
        let a1 = z[0].cross(&fr.l);
        let a2 = z[1].cross(&fr.l);
        let n = a1.cross(&a2);
        let nn = n.norm_squared();
        let c56 = z[4].cross(&z[5]);
        let det = z[3].dot(&c56);
        if !(nn > 0.0 && det != 0.0 && nn.is_finite() && det.is_finite()) {
            return Err(KinError::LegSingular);
        }
        let inv = 1.0 / det;
        Ok(Self {
            z1: z[0],
            z2: z[1],
            z3: z[2],
            a1,
            a2,
            n_over_nn: n / nn,
            c: [c56 * inv, z[5].cross(&z[3]) * inv, z[3].cross(&z[4]) * inv],
        })
    }

    /// q̇_leg for the coupling-point twist (v, ω) = (rhs[0..3], rhs[3..6]).
    #[inline]
    fn solve(&self, rhs: &Vector6<f64>) -> [f64; 6] {
        let v = Vector3::new(rhs[0], rhs[1], rhs[2]);
        let w = Vector3::new(rhs[3], rhs[4], rhs[5]);
        let q1 = v.cross(&self.a2).dot(&self.n_over_nn);
        let q2 = self.a1.cross(&v).dot(&self.n_over_nn);
        let q3 = self.z3.dot(&v);
        let ws = w - self.z1 * q1 - self.z2 * q2;
        [
            q1,
            q2,
            q3,
            self.c[0].dot(&ws),
            self.c[1].dot(&ws),
            self.c[2].dot(&ws),
        ]
    }
}

impl HexapodModel {
    /// Parametric model: base joints on a circle of `base_radius_m` (single joints, leg i at
    /// (i−1)·60°), platform joints in pairs k = 0..2 at Rz(k·120°)·(r_p, ∓d/2, 0), leg base frames
    /// Rz(90° + (i−1)·60°), coupling frames Rz(90° + k·120°) (DESIGN.md §3).
    pub fn parametric(
        base_radius_m: f64,
        platform_radius_m: f64,
        platform_pair_distance_m: f64,
        limits: HexapodLimits,
    ) -> Self {
        let deg = std::f64::consts::PI / 180.0;
        let mut base_points_m = [Vector3::zeros(); N_LEGS];
        let mut base_frames = [Matrix3::identity(); N_LEGS];
        let mut platform_points_m = [Vector3::zeros(); N_LEGS];
        let mut platform_frames = [Matrix3::identity(); N_LEGS];
        for i in 0..N_LEGS {
            let ai = (i as f64) * 60.0 * deg;
            base_points_m[i] = rot_z(ai) * Vector3::new(base_radius_m, 0.0, 0.0);
            base_frames[i] = rot_z(90.0 * deg + ai);
            let k = i / 2;
            let ak = (k as f64) * 120.0 * deg;
            let sign = if i % 2 == 0 { -1.0 } else { 1.0 };
            platform_points_m[i] = rot_z(ak)
                * Vector3::new(
                    platform_radius_m,
                    sign * 0.5 * platform_pair_distance_m,
                    0.0,
                );
            platform_frames[i] = rot_z(90.0 * deg + ak);
        }
        Self {
            base_points_m,
            base_frames,
            platform_points_m,
            platform_frames,
            limits,
        }
    }

    /// The hexapod of the paper's Sec. 6.1 (d_B = 1.2 m, d_P = 0.4 m, d_j = 0.1 m, Table 1).
    pub fn icinco2021() -> Self {
        Self::parametric(0.6, 0.2, 0.1, HexapodLimits::ICINCO2021)
    }

    /// Per-joint limit arrays (leg-major order).
    pub fn joint_limits(&self) -> JointLimitArrays<NQ> {
        let l = &self.limits;
        let mut out = JointLimitArrays {
            q_min: [f64::NEG_INFINITY; NQ],
            q_max: [f64::INFINITY; NQ],
            qd_max: [l.passive_qd_max_rad_s; NQ],
            qdd_max: [l.passive_qdd_max_rad_s2; NQ],
        };
        for leg in 0..N_LEGS {
            for j in 0..6 {
                let k = 6 * leg + j;
                match j {
                    ACTUATED_IN_LEG => {
                        out.q_min[k] = l.stroke_min_m;
                        out.q_max[k] = l.stroke_max_m;
                        out.qd_max[k] = l.stroke_qd_max_m_s;
                        out.qdd_max[k] = l.stroke_qdd_max_m_s2;
                    }
                    0 | 1 if l.universal_q_max_rad.is_finite() => {
                        // Symmetric limits around 0 (the joint coordinate itself).
                        out.q_min[k] = -l.universal_q_max_rad;
                        out.q_max[k] = l.universal_q_max_rad;
                    }
                    3..=5 if l.spherical_q_max_rad.is_finite() => {
                        out.q_min[k] = -l.spherical_q_max_rad;
                        out.q_max[k] = l.spherical_q_max_rad;
                    }
                    _ => {}
                }
                let half_pi = core::f64::consts::FRAC_PI_2;
                let deflection = match j {
                    1 => l.universal_deflection_max_rad,
                    4 => l.spherical_deflection_max_rad,
                    _ => f64::INFINITY,
                };
                if deflection.is_finite() {
                    out.q_min[k] = out.q_min[k].max(half_pi - deflection);
                    out.q_max[k] = out.q_max[k].min(half_pi + deflection);
                }
            }
        }
        out
    }

    /// The rotations of a leg's chain frames 1..6 for the leg joint coordinates `ql`.
    #[inline]
    fn leg_chain(&self, leg: usize, ql: &[f64; 6]) -> [Matrix3<f64>; 6] {
        let rx = rot_x_half_pi();
        let r1 = self.base_frames[leg] * rot_z(ql[0]);
        let r2 = r1 * rx * rot_z(ql[1]);
        let r3 = r2 * rx;
        let r4 = r3 * rot_z(ql[3]);
        let r5 = r4 * rx * rot_z(ql[4]);
        let r6 = r5 * rx * rot_z(ql[5]);
        [r1, r2, r3, r4, r5, r6]
    }

    /// Leg chain frames for the leg joint coordinates `ql` (6 values).
    fn leg_frames(&self, leg: usize, ql: &[f64; 6]) -> LegFrames {
        let [r1, r2, r3, r4, r5, r6] = self.leg_chain(leg, ql);
        let ez = Vector3::z();
        let z3 = r3 * ez;
        LegFrames {
            z: [r1 * ez, r2 * ez, z3, r4 * ez, r5 * ez, r6 * ez],
            l: z3 * ql[2],
            r_end: r6,
        }
    }

    /// Geometric Jacobian of the leg end point (rows v_B, ω; base frame) from its frames.
    fn leg_jacobian(fr: &LegFrames) -> Matrix6<f64> {
        let z = &fr.z;
        let mut j = Matrix6::zeros();
        let c0 = z[0].cross(&fr.l);
        let c1 = z[1].cross(&fr.l);
        for r in 0..3 {
            j[(r, 0)] = c0[r];
            j[(r, 1)] = c1[r];
            j[(r, 2)] = z[2][r];
            j[(r + 3, 0)] = z[0][r];
            j[(r + 3, 1)] = z[1][r];
            j[(r + 3, 3)] = z[3][r];
            j[(r + 3, 4)] = z[4][r];
            j[(r + 3, 5)] = z[5][r];
        }
        j
    }

    /// J̇_leg·q̇_leg (rows: v̇_B, ω̇ at q̈ = 0), closed form.
    fn leg_jdot_qdot(fr: &LegFrames, qd: &[f64; 6]) -> Vector6<f64> {
        let z = &fr.z;
        let w1 = z[0] * qd[0];
        let w2 = w1 + z[1] * qd[1];
        // Prismatic joint adds no rotation; z_4 = z_3 (α_4 = 0).
        let w4 = w2 + z[3] * qd[3];
        let w5 = w4 + z[4] * qd[4];
        let zd1 = w1.cross(&z[1]);
        let zd2 = w2.cross(&z[2]);
        let zd3 = w2.cross(&z[3]);
        let zd4 = w4.cross(&z[4]);
        let zd5 = w5.cross(&z[5]);
        let ldot = z[0].cross(&fr.l) * qd[0] + z[1].cross(&fr.l) * qd[1] + z[2] * qd[2];
        let v = z[0].cross(&ldot) * qd[0]
            + (zd1.cross(&fr.l) + z[1].cross(&ldot)) * qd[1]
            + zd2 * qd[2];
        let w = zd1 * qd[1] + zd3 * qd[3] + zd4 * qd[4] + zd5 * qd[5];
        Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z)
    }

    #[inline]
    fn leg_q(q: &Vector36, leg: usize) -> [f64; 6] {
        let mut out = [0.0; 6];
        for (j, o) in out.iter_mut().enumerate() {
            *o = q[6 * leg + j];
        }
        out
    }

    /// Closed-form inverse kinematics for the platform pose x: all 36 joints, leg unit vectors,
    /// leg Jacobians. Universal joint branch q_2 ∈ (0, π), spherical branch q_5 ∈ (0, π).
    pub fn ik(&self, x: &Vector6<f64>) -> Result<HexapodPose, KinError> {
        self.ik_inner::<false>(x)
    }

    /// [`Self::ik`] with the joint axes in closed form from the atan2 arguments (cos q1 =
    /// l_x/ρ, sin q1 = l_y/ρ, …; z2 and z5 as columns of the chain's rotations): no sin/cos and
    /// no second pass over the leg chain per leg. Equal to `ik` to rounding (tested), about a
    /// tenth of a controller step cheaper. The controllers' and the motion layer's IK
    /// (`PointingModel::ik_near`) and the planner's sample check use it. (Session 11 kept `ik`
    /// in the daemon because a replayed former breach block braked with velocity steps again with
    /// this one; on the ball-joint brake of session 14 the 10⁷ fuzz is clean with it,
    /// docs/faults.md.)
    pub fn ik_closed_axes(&self, x: &Vector6<f64>) -> Result<HexapodPose, KinError> {
        self.ik_inner::<true>(x)
    }

    fn ik_inner<const CLOSED_AXES: bool>(&self, x: &Vector6<f64>) -> Result<HexapodPose, KinError> {
        let (r, phi, rp) = Self::ik_platform(x)?;
        let mut q = Vector36::zeros();
        let mut u = [Vector3::zeros(); N_LEGS];
        let mut rb_m = [Vector3::zeros(); N_LEGS];
        let mut leg_l = [Vector3::zeros(); N_LEGS];
        let mut leg_axes = [[Vector3::zeros(); 6]; N_LEGS];
        for leg in 0..N_LEGS {
            let LegIk {
                rbi,
                l,
                len,
                r1,
                r3,
                m,
                s5,
                q: ql,
            } = self.leg_ik::<CLOSED_AXES>(leg, &r, &rp)?;
            for (j, v) in ql.iter().enumerate() {
                q[6 * leg + j] = *v;
            }
            let bf = &self.base_frames[leg];
            let fr = if CLOSED_AXES {
                // The joint axes of `leg_frames` in closed form: z1 = B·e_z,
                // z2 = r1·(0, −1, 0) (α2 = π/2), z3 = z4 = the leg's direction (r3's z axis),
                // z5 = r3·Rz(q4)·(0, −1, 0), z6 = the coupling frame's z axis (closed chain).
                let (c4, s4) = (m[(0, 2)] / s5, m[(1, 2)] / s5);
                let z3 = r3.column(2).into_owned();
                let rc = rp * self.platform_frames[leg];
                LegFrames {
                    z: [
                        bf.column(2).into_owned(),
                        -r1.column(1).into_owned(),
                        z3,
                        z3,
                        r3 * Vector3::new(s4, -c4, 0.0),
                        rc.column(2).into_owned(),
                    ],
                    l: z3 * len,
                    r_end: rc,
                }
            } else {
                self.leg_frames(leg, &ql)
            };
            u[leg] = l / len;
            rb_m[leg] = rbi;
            leg_l[leg] = fr.l;
            leg_axes[leg] = fr.z;
        }
        Ok(HexapodPose {
            x: *x,
            r_platform: rp,
            t_rate: cardan_rate_matrix(&phi),
            q,
            u,
            rb_m,
            leg_l,
            leg_axes,
        })
    }

    /// The platform position, Cardan angles and rotation of a pose x, checked (the IK's
    /// preamble).
    #[inline]
    fn ik_platform(x: &Vector6<f64>) -> Result<PlatformPose, KinError> {
        if !x.iter().all(|v| v.is_finite()) {
            return Err(KinError::NonFinite);
        }
        let phi = Vector3::new(x[3], x[4], x[5]);
        if phi.y.cos().abs() < 1e-6 {
            return Err(KinError::GimbalLock);
        }
        Ok((
            Vector3::new(x[0], x[1], x[2]),
            phi,
            cardan_xyz_to_matrix(&phi),
        ))
    }

    /// One leg's joint angles by the closed-form IK, with the intermediate frames the full IK
    /// goes on from.
    #[inline]
    fn leg_ik<const CLOSED_AXES: bool>(
        &self,
        leg: usize,
        r: &Vector3<f64>,
        rp: &Matrix3<f64>,
    ) -> Result<LegIk, KinError> {
        let rbi = rp * self.platform_points_m[leg];
        let l = r + rbi - self.base_points_m[leg];
        let len = l.norm();
        if len < 1e-9 {
            return Err(KinError::DegenerateLeg);
        }
        let bf = &self.base_frames[leg];
        let lb = bf.transpose() * l;
        let rho = (lb.x * lb.x + lb.y * lb.y).sqrt();
        if rho < 1e-12 {
            // Joint axes aligned: the leg chain itself is singular (type I).
            return Err(KinError::LegSingular);
        }
        let q1 = lb.y.atan2(lb.x);
        let q2 = rho.atan2(-lb.z);
        let (rz1, rz2) = if CLOSED_AXES {
            // From the atan2 arguments (no sin/cos of the angles): cos q1 = l_x/ρ,
            // sin q1 = l_y/ρ, cos q2 = −l_z/|l|, sin q2 = ρ/|l|.
            (
                rot_z_sc(lb.y / rho, lb.x / rho),
                rot_z_sc(rho / len, -lb.z / len),
            )
        } else {
            (rot_z(q1), rot_z(q2))
        };
        let rx = rot_x_half_pi();
        let r1 = bf * rz1;
        let r3 = r1 * rx * rz2 * rx;
        let m = r3.transpose() * rp * self.platform_frames[leg];
        let s5 = (m[(0, 2)] * m[(0, 2)] + m[(1, 2)] * m[(1, 2)]).sqrt();
        if s5 < 1e-9 {
            return Err(KinError::LegSingular);
        }
        let q4 = m[(1, 2)].atan2(m[(0, 2)]);
        let q5 = s5.atan2(-m[(2, 2)]);
        let q6 = (-m[(2, 1)]).atan2(m[(2, 0)]);
        Ok(LegIk {
            rbi,
            l,
            len,
            r1,
            r3,
            m,
            s5,
            q: [q1, q2, len, q4, q5, q6],
        })
    }

    /// The joints of [`Self::ik_closed_axes`] alone (the same values, bit for bit), without the
    /// leg frames and Jacobians: for checks that need only where the joints are (the output
    /// gate's stopping point).
    pub fn ik_joints(&self, x: &Vector6<f64>) -> Result<Vector36, KinError> {
        let (r, _, rp) = Self::ik_platform(x)?;
        let mut q = Vector36::zeros();
        for leg in 0..N_LEGS {
            let ql = self.leg_ik::<true>(leg, &r, &rp)?.q;
            for (j, v) in ql.iter().enumerate() {
                q[6 * leg + j] = *v;
            }
        }
        Ok(q)
    }

    /// Leg lengths θ only (cheaper than the full IK), m.
    pub fn leg_lengths_m(&self, x: &Vector6<f64>) -> Vector6<f64> {
        let r = Vector3::new(x[0], x[1], x[2]);
        let rp = cardan_xyz_to_matrix(&Vector3::new(x[3], x[4], x[5]));
        Vector6::from_fn(|i, _| (r + rp * self.platform_points_m[i] - self.base_points_m[i]).norm())
    }

    /// Manipulator Jacobian inverse J_x⁻¹ (θ̇ = J_x⁻¹·ẋ, Cardan rates): row i is
    /// (u_iᵀ, ((R·b_i) × u_i)ᵀ·T(φ)).
    pub fn jx_inv(&self, pose: &HexapodPose) -> Matrix6<f64> {
        let mut j = Matrix6::zeros();
        for i in 0..N_LEGS {
            let u = pose.u[i];
            let m = pose.rb_m[i].cross(&u);
            let rot = pose.t_rate.transpose() * m;
            for c in 0..3 {
                j[(i, c)] = u[c];
                j[(i, 3 + c)] = rot[c];
            }
        }
        j
    }

    /// ∂J_x⁻¹/∂φz at `pose` with y = (r, φx, φy) held, closed form (for the analytic gradient
    /// of h = cond(J_x⁻¹)). With R = Rx(φx)·Ry(φy)·Rz(φz), ∂R/∂φz = [ω_z]×·R with ω_z = R·e_z
    /// (the platform's z axis, = T(φ)·e6), so for leg i with p = R·b_i, l = r + p − a_i, u = l/|l|:
    /// ṗ = ω_z × p, u̇ = (I − u·uᵀ)·ṗ/|l|, and row i of ∂J_x⁻¹/∂φz is
    /// (u̇ᵀ, (ṗ × u + p × u̇)ᵀ·T(φ)). T(φ) depends on φx and φy only, so it has no φz derivative:
    /// the Cardan-rate convention of h enters only through the factor T(φ).
    pub fn jx_inv_dphiz(&self, pose: &HexapodPose) -> Matrix6<f64> {
        let wz = pose.r_platform.column(2).into_owned();
        let mut j = Matrix6::zeros();
        for i in 0..N_LEGS {
            let (u, p) = (pose.u[i], pose.rb_m[i]);
            let len = pose.q[6 * i + ACTUATED_IN_LEG];
            let pd = wz.cross(&p);
            let ud = (pd - u * u.dot(&pd)) / len;
            let md = pd.cross(&u) + p.cross(&ud);
            let rot = pose.t_rate.transpose() * md;
            for c in 0..3 {
                j[(i, c)] = ud[c];
                j[(i, 3 + c)] = rot[c];
            }
        }
        j
    }

    /// The map from ẋ (Cardan rates) to the coupling-point twist (v_B, ω) of leg i:
    /// [[I, −[R·b_i]×·T], [0, T]].
    fn twist_map(pose: &HexapodPose, leg: usize) -> Matrix6<f64> {
        let mut m = Matrix6::identity();
        let top = -skew(&pose.rb_m[leg]) * pose.t_rate;
        m.fixed_view_mut::<3, 3>(0, 3).copy_from(&top);
        m.fixed_view_mut::<3, 3>(3, 3).copy_from(&pose.t_rate);
        m
    }

    /// Full-joint Jacobian J̃x⁻¹ = −Φ_q⁻¹Φ_x (36 × 6), one 6 × 6 solve per leg.
    pub fn jtilde_inv(&self, pose: &HexapodPose) -> Result<Matrix36x6, KinError> {
        let mut out = Matrix36x6::zeros();
        for leg in 0..N_LEGS {
            let lu = pose.leg_jacobian(leg).lu();
            let rhs = Self::twist_map(pose, leg);
            let sol = lu.solve(&rhs).ok_or(KinError::LegSingular)?;
            out.fixed_view_mut::<6, 6>(6 * leg, 0).copy_from(&sol);
        }
        Ok(out)
    }

    /// q̇ = J̃x⁻¹·ẋ alone: per leg the closed-form solve (`LegSolver`) of one right-hand side,
    /// the coupling-point twist (ṙ + ω × R·b, ω = T·φ̇), without forming J̃x⁻¹ (the gate's
    /// look-ahead). Equal to
    /// `jtilde_inv(pose) * xd` up to rounding (tested).
    pub fn joint_velocity(
        &self,
        pose: &HexapodPose,
        xd: &Vector6<f64>,
    ) -> Result<Vector36, KinError> {
        let omega = pose.t_rate * Vector3::new(xd[3], xd[4], xd[5]);
        let rd = Vector3::new(xd[0], xd[1], xd[2]);
        let mut out = Vector36::zeros();
        for leg in 0..N_LEGS {
            let fr = Self::pose_leg_frames(pose, leg);
            let v = rd + omega.cross(&pose.rb_m[leg]);
            let rhs = Vector6::new(v.x, v.y, v.z, omega.x, omega.y, omega.z);
            let sol = LegSolver::new(&fr)?.solve(&rhs);
            for (j, x) in sol.iter().enumerate() {
                out[6 * leg + j] = *x;
            }
        }
        Ok(out)
    }

    /// Only the 6th column of J̃x⁻¹ (∂q/∂φz): the direction of the task nullspace in joint space.
    pub fn jtilde_inv_phiz(&self, pose: &HexapodPose) -> Result<Vector36, KinError> {
        let mut out = Vector36::zeros();
        let tz = pose.t_rate.column(2).into_owned();
        for leg in 0..N_LEGS {
            let v = -skew(&pose.rb_m[leg]) * tz;
            let rhs = Vector6::new(v.x, v.y, v.z, tz.x, tz.y, tz.z);
            let sol = pose
                .leg_jacobian(leg)
                .lu()
                .solve(&rhs)
                .ok_or(KinError::LegSingular)?;
            out.fixed_rows_mut::<6>(6 * leg).copy_from(&sol);
        }
        Ok(out)
    }

    /// Joint velocities and the velocity-product term of the joint accelerations for a platform
    /// motion: returns (q̇ = J̃x⁻¹ẋ, J̃̇x⁻¹·ẋ) so that q̈ = J̃x⁻¹ẍ + J̃̇x⁻¹ẋ.
    pub fn joint_rates(
        &self,
        pose: &HexapodPose,
        xd: &Vector6<f64>,
    ) -> Result<(Vector36, Vector36), KinError> {
        let (rd, omega, tdot_phid) = Self::platform_rates(pose, xd);
        let mut qd = Vector36::zeros();
        let mut qdd0 = Vector36::zeros();
        for leg in 0..N_LEGS {
            let rb = pose.rb_m[leg];
            let v = rd + omega.cross(&rb);
            let lu = pose.leg_jacobian(leg).lu();
            let qdl = lu
                .solve(&Vector6::new(v.x, v.y, v.z, omega.x, omega.y, omega.z))
                .ok_or(KinError::LegSingular)?;
            let ql = Self::leg_q(&pose.q, leg);
            let fr = self.leg_frames(leg, &ql);
            let qdl_arr = [qdl[0], qdl[1], qdl[2], qdl[3], qdl[4], qdl[5]];
            let jdqd = Self::leg_jdot_qdot(&fr, &qdl_arr);
            // Twist acceleration at ẍ = 0: a_B = ω̇×Rb + ω×(ω×Rb), ω̇ = Ṫφ̇.
            let a = tdot_phid.cross(&rb) + omega.cross(&omega.cross(&rb));
            let rhs = Vector6::new(a.x, a.y, a.z, tdot_phid.x, tdot_phid.y, tdot_phid.z) - jdqd;
            let qddl = lu.solve(&rhs).ok_or(KinError::LegSingular)?;
            qd.fixed_rows_mut::<6>(6 * leg).copy_from(&qdl);
            qdd0.fixed_rows_mut::<6>(6 * leg).copy_from(&qddl);
        }
        Ok((qd, qdd0))
    }

    /// J̃x⁻¹, q̇ = J̃x⁻¹ẋ and J̃̇x⁻¹ẋ in one pass: one LU factorisation per leg, the leg frames
    /// taken from the IK. Equal to [`Self::jtilde_inv`] and [`Self::joint_rates`] (tested);
    /// this is the controller's hot path.
    pub fn rates(&self, pose: &HexapodPose, xd: &Vector6<f64>) -> Result<HexapodRates, KinError> {
        let (rd, omega, tdot_phid) = Self::platform_rates(pose, xd);
        let mut out = HexapodRates {
            jtilde_inv: Matrix36x6::zeros(),
            qd: Vector36::zeros(),
            qdd_vp: Vector36::zeros(),
        };
        for leg in 0..N_LEGS {
            let rb = pose.rb_m[leg];
            let lu = pose.leg_jacobian(leg).lu();
            // Right-hand sides: the twist map (6 columns), the twist, the twist acceleration.
            let mut rhs = SMatrix::<f64, 6, 8>::zeros();
            rhs.fixed_view_mut::<6, 6>(0, 0)
                .copy_from(&Self::twist_map(pose, leg));
            let v = rd + omega.cross(&rb);
            rhs.fixed_view_mut::<3, 1>(0, 6).copy_from(&v);
            rhs.fixed_view_mut::<3, 1>(3, 6).copy_from(&omega);
            if !lu.solve_mut(&mut rhs) {
                return Err(KinError::LegSingular);
            }
            let qdl = [
                rhs[(0, 6)],
                rhs[(1, 6)],
                rhs[(2, 6)],
                rhs[(3, 6)],
                rhs[(4, 6)],
                rhs[(5, 6)],
            ];
            let fr = Self::pose_leg_frames(pose, leg);
            let jdqd = Self::leg_jdot_qdot(&fr, &qdl);
            let a = tdot_phid.cross(&rb) + omega.cross(&omega.cross(&rb));
            let mut acc = Vector6::new(a.x, a.y, a.z, tdot_phid.x, tdot_phid.y, tdot_phid.z) - jdqd;
            if !lu.solve_mut(&mut acc) {
                return Err(KinError::LegSingular);
            }
            out.jtilde_inv
                .fixed_view_mut::<6, 6>(6 * leg, 0)
                .copy_from(&rhs.fixed_view::<6, 6>(0, 0));
            out.qd
                .fixed_rows_mut::<6>(6 * leg)
                .copy_from(&rhs.fixed_view::<6, 1>(0, 6));
            out.qdd_vp.fixed_rows_mut::<6>(6 * leg).copy_from(&acc);
        }
        Ok(out)
    }

    /// Leg `leg`'s joint axes and leg vector as the IK left them in `pose` (what the leg's
    /// Jacobian and its time derivative are built from; the end frame is not needed there).
    #[inline]
    fn pose_leg_frames(pose: &HexapodPose, leg: usize) -> LegFrames {
        LegFrames {
            z: pose.leg_axes[leg],
            l: pose.u[leg] * pose.q[6 * leg + ACTUATED_IN_LEG],
            r_end: Matrix3::identity(),
        }
    }

    /// The platform's ṙ, ω = T·φ̇ and Ṫ·φ̇ for ẋ = (ṙ, φ̇).
    #[inline]
    fn platform_rates(
        pose: &HexapodPose,
        xd: &Vector6<f64>,
    ) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
        let phi = Vector3::new(pose.x[3], pose.x[4], pose.x[5]);
        let phid = Vector3::new(xd[3], xd[4], xd[5]);
        let rd = Vector3::new(xd[0], xd[1], xd[2]);
        (
            rd,
            pose.t_rate * phid,
            cardan_rate_matrix_dot(&phi, &phid) * phid,
        )
    }

    /// Joint motion of a platform motion (ẋ, ẍ) without J̃x⁻¹: returns (q̇, q̈, J̃̇x⁻¹ẋ) with
    /// q̈ = J̃x⁻¹ẍ + J̃̇x⁻¹ẋ. One LU factorisation per leg and three right-hand sides (the
    /// twist, then the twist acceleration at ẍ = 0 minus J̇_leg·q̇_leg, and the ẍ part) instead
    /// of [`Self::rates`]' eight: for checks that need the joints' motion only (the planner's
    /// sample check). Equal to `rates` (tested).
    pub fn joint_motion(
        &self,
        pose: &HexapodPose,
        xd: &Vector6<f64>,
        xdd: &Vector6<f64>,
    ) -> Result<(Vector36, Vector36, Vector36), KinError> {
        let (rd, omega, tdot_phid) = Self::platform_rates(pose, xd);
        // The ẍ part of the twist acceleration: (r̈ + (T·φ̈)×Rb, T·φ̈).
        let rdd = Vector3::new(xdd[0], xdd[1], xdd[2]);
        let w_dd = pose.t_rate * Vector3::new(xdd[3], xdd[4], xdd[5]);
        let mut qd = Vector36::zeros();
        let mut qdd = Vector36::zeros();
        let mut qdd_vp = Vector36::zeros();
        for leg in 0..N_LEGS {
            let rb = pose.rb_m[leg];
            let lu = pose.leg_jacobian(leg).lu();
            let v = rd + omega.cross(&rb);
            let mut tw = Vector6::new(v.x, v.y, v.z, omega.x, omega.y, omega.z);
            if !lu.solve_mut(&mut tw) {
                return Err(KinError::LegSingular);
            }
            let qdl = [tw[0], tw[1], tw[2], tw[3], tw[4], tw[5]];
            let fr = Self::pose_leg_frames(pose, leg);
            let jdqd = Self::leg_jdot_qdot(&fr, &qdl);
            let a = tdot_phid.cross(&rb) + omega.cross(&omega.cross(&rb));
            let ax = rdd + w_dd.cross(&rb);
            let mut rhs = SMatrix::<f64, 6, 2>::zeros();
            let vp = Vector6::new(a.x, a.y, a.z, tdot_phid.x, tdot_phid.y, tdot_phid.z) - jdqd;
            rhs.set_column(0, &vp);
            rhs.set_column(1, &Vector6::new(ax.x, ax.y, ax.z, w_dd.x, w_dd.y, w_dd.z));
            if !lu.solve_mut(&mut rhs) {
                return Err(KinError::LegSingular);
            }
            for j in 0..6 {
                qd[6 * leg + j] = tw[j];
                qdd_vp[6 * leg + j] = rhs[(j, 0)];
                qdd[6 * leg + j] = rhs[(j, 0)] + rhs[(j, 1)];
            }
        }
        Ok((qd, qdd, qdd_vp))
    }

    /// What the full-joint-space controller step needs of J̃x⁻¹ without forming it: returns
    /// (q̇ = J̃x⁻¹ẋ, q̈ = J̃x⁻¹ẍ + J̃̇x⁻¹ẋ, ∂q/∂φz = the 6th column of J̃x⁻¹). Per leg the
    /// closed-form solve (`LegSolver`) of three right-hand sides (the twist; the twist
    /// acceleration minus J̇_leg·q̇_leg; the φz column) instead of the LU and eight solves of [`Self::rates`].
    /// Equal to `rates` (q̈ = J̃x⁻¹·ẍ + J̃̇x⁻¹·ẋ) up to rounding (tested).
    pub fn task_motion(
        &self,
        pose: &HexapodPose,
        xd: &Vector6<f64>,
        xdd: &Vector6<f64>,
    ) -> Result<(Vector36, Vector36, Vector36), KinError> {
        self.task_motion_inner::<true>(pose, xd, xdd)
    }

    /// q̇ and q̈ of [`Self::task_motion`] alone (the same values, bit for bit; two right-hand
    /// sides per leg, not three): the output gate's look-ahead of a candidate's continuation.
    pub fn velocity_and_acceleration(
        &self,
        pose: &HexapodPose,
        xd: &Vector6<f64>,
        xdd: &Vector6<f64>,
    ) -> Result<(Vector36, Vector36), KinError> {
        self.task_motion_inner::<false>(pose, xd, xdd)
            .map(|(qd, qdd, _)| (qd, qdd))
    }

    #[inline]
    fn task_motion_inner<const J6: bool>(
        &self,
        pose: &HexapodPose,
        xd: &Vector6<f64>,
        xdd: &Vector6<f64>,
    ) -> Result<(Vector36, Vector36, Vector36), KinError> {
        let (rd, omega, tdot_phid) = Self::platform_rates(pose, xd);
        let rdd = Vector3::new(xdd[0], xdd[1], xdd[2]);
        // Angular acceleration of the platform: T·φ̈ + Ṫ·φ̇.
        let w_dd = pose.t_rate * Vector3::new(xdd[3], xdd[4], xdd[5]) + tdot_phid;
        let tz = pose.t_rate.column(2).into_owned();
        let mut qd = Vector36::zeros();
        let mut qdd = Vector36::zeros();
        let mut j6 = Vector36::zeros();
        for leg in 0..N_LEGS {
            let rb = pose.rb_m[leg];
            let fr = Self::pose_leg_frames(pose, leg);
            let ls = LegSolver::new(&fr)?;
            let v = rd + omega.cross(&rb);
            let qdl = ls.solve(&Vector6::new(v.x, v.y, v.z, omega.x, omega.y, omega.z));
            let jdqd = Self::leg_jdot_qdot(&fr, &qdl);
            // Coupling-point acceleration: r̈ + ω̇×Rb + ω×(ω×Rb).
            let a = rdd + w_dd.cross(&rb) + omega.cross(&omega.cross(&rb));
            let qddl = ls.solve(&(Vector6::new(a.x, a.y, a.z, w_dd.x, w_dd.y, w_dd.z) - jdqd));
            for j in 0..6 {
                qd[6 * leg + j] = qdl[j];
                qdd[6 * leg + j] = qddl[j];
            }
            if J6 {
                let vz = tz.cross(&rb);
                let j6l = ls.solve(&Vector6::new(vz.x, vz.y, vz.z, tz.x, tz.y, tz.z));
                for j in 0..6 {
                    j6[6 * leg + j] = j6l[j];
                }
            }
        }
        Ok((qd, qdd, j6))
    }

    /// Criterion h = cond(J_x⁻¹) (2-norm, Cardan rates). Infinite where J_x⁻¹ is singular.
    pub fn cond(&self, pose: &HexapodPose) -> f64 {
        crate::criteria::cond6(&self.jx_inv(pose))
    }

    /// h at pose x via the closed-form IK (leg unit vectors only): the fast path for sweeps,
    /// gradients and maps. Returns (h, leg lengths within stroke limits).
    pub fn cond_at(&self, x: &Vector6<f64>) -> Result<(f64, bool), KinError> {
        if !x.iter().all(|v| v.is_finite()) {
            return Err(KinError::NonFinite);
        }
        let phi = Vector3::new(x[3], x[4], x[5]);
        let r = Vector3::new(x[0], x[1], x[2]);
        let rp = cardan_xyz_to_matrix(&phi);
        let t = cardan_rate_matrix(&phi);
        let mut j = Matrix6::zeros();
        let mut ok = true;
        for i in 0..N_LEGS {
            let rb = rp * self.platform_points_m[i];
            let l = r + rb - self.base_points_m[i];
            let len = l.norm();
            if len < 1e-9 {
                return Err(KinError::DegenerateLeg);
            }
            ok &= len >= self.limits.stroke_min_m && len <= self.limits.stroke_max_m;
            let u = l / len;
            let m = t.transpose() * rb.cross(&u);
            for c in 0..3 {
                j[(i, c)] = u[c];
                j[(i, 3 + c)] = m[c];
            }
        }
        Ok((crate::criteria::cond6(&j), ok))
    }

    /// det J_x⁻¹ at pose x (sign changes mark type-II singularities).
    pub fn det_jx_inv_at(&self, x: &Vector6<f64>) -> Result<f64, KinError> {
        let pose = self.ik(x)?;
        Ok(self.jx_inv(&pose).determinant())
    }

    /// Platform pose implied by leg `leg`'s joints: (position of the platform origin, rotation).
    fn platform_from_leg(&self, leg: usize, fr: &LegFrames) -> (Vector3<f64>, Matrix3<f64>) {
        self.platform_from_leg_end(leg, &fr.l, &fr.r_end)
    }

    /// [`Self::platform_from_leg`] from the leg's chain vector and end frame alone.
    #[inline]
    fn platform_from_leg_end(
        &self,
        leg: usize,
        l: &Vector3<f64>,
        r_end: &Matrix3<f64>,
    ) -> (Vector3<f64>, Matrix3<f64>) {
        let r_pl = r_end * self.platform_frames[leg].transpose();
        let p_b = self.base_points_m[leg] + l;
        (p_b - r_pl * self.platform_points_m[leg], r_pl)
    }

    /// Reduced constraints Ψ(q, y) ∈ R³⁵ (DESIGN.md §2): rows 0..18 translation of every leg's
    /// platform point back to the platform origin minus r; rows 18..20 the (θy, θx) reciprocal
    /// residual of leg 1 against R(φx, φy, 0); rows 20..35 the ZYX angles of leg i's platform
    /// rotation relative to leg 1's (legs 2..6). Independent of φz by construction.
    pub fn psi(&self, q: &Vector36, y: &Vector5<f64>) -> Vector35 {
        let mut out = Vector35::zeros();
        let x = Vector6::new(y[0], y[1], y[2], y[3], y[4], 0.0);
        self.phi_rows(q, &x, false, |i, v| out[i] = v);
        out
    }

    /// Φ(q, x)'s rows in order, each handed to `row` (index, value): Ψ(q, y)'s 35 ([`Self::psi`];
    /// y = x without φz), then, with `phi_z_row`, row 35 — leg 1's Z residual against R(x). One
    /// pass along each leg's chain ([`Self::leg_end`]: no joint axes).
    fn phi_rows(
        &self,
        q: &Vector36,
        x: &Vector6<f64>,
        phi_z_row: bool,
        mut row: impl FnMut(usize, f64),
    ) {
        let r = Vector3::new(x[0], x[1], x[2]);
        let ry = cardan_xyz_to_matrix(&Vector3::new(x[3], x[4], 0.0));
        let mut r1 = Matrix3::identity();
        for leg in 0..N_LEGS {
            let (l, r_end) = self.leg_end(leg, &Self::leg_q(q, leg));
            let (p, rpl) = self.platform_from_leg_end(leg, &l, &r_end);
            for (k, v) in (p - r).iter().enumerate() {
                row(3 * leg + k, *v);
            }
            if leg == 0 {
                r1 = rpl;
                let th = matrix_to_zyx(&(ry.transpose() * rpl));
                row(18, th.y);
                row(19, th.z);
                if phi_z_row {
                    let rx = cardan_xyz_to_matrix(&Vector3::new(x[3], x[4], x[5]));
                    row(35, matrix_to_zyx(&(rx.transpose() * rpl)).x);
                }
            } else {
                let th = matrix_to_zyx(&(r1.transpose() * rpl));
                for (k, v) in th.iter().enumerate() {
                    row(20 + 3 * (leg - 1) + k, *v);
                }
            }
        }
    }

    /// |Φ(q, x)|∞ ([`Self::phi`]'s entries, the same values; +∞ if any is NaN) without forming
    /// Φ: the output gate's manifold check of every candidate.
    pub fn phi_amax(&self, q: &Vector36, x: &Vector6<f64>) -> f64 {
        let (mut amax, mut nan) = (0.0f64, false);
        self.phi_rows(q, x, true, |_, v| {
            nan |= v.is_nan();
            amax = amax.max(v.abs());
        });
        if nan {
            f64::INFINITY
        } else {
            amax
        }
    }

    /// A leg's chain vector z₃·θ and end frame, as [`Self::leg_frames`] computes them (the same
    /// chain, [`Self::leg_chain`]) without the joint axes.
    #[inline]
    fn leg_end(&self, leg: usize, ql: &[f64; 6]) -> (Vector3<f64>, Matrix3<f64>) {
        let r = self.leg_chain(leg, ql);
        ((r[2] * Vector3::z()) * ql[2], r[5])
    }

    /// Full constraints Φ(q, x) ∈ R³⁶: Ψ with leg 1's Z residual (φz,actual − φz) appended as row 35.
    pub fn phi(&self, q: &Vector36, x: &Vector6<f64>) -> SVector<f64, NQ> {
        let mut out = SVector::<f64, NQ>::zeros();
        self.phi_rows(q, x, true, |i, v| out[i] = v);
        out
    }

    /// Per-leg quantities for the Ψ derivatives.
    fn legs_for_derivatives(&self, q: &Vector36) -> [(LegFrames, Matrix6<f64>, Matrix3<f64>); 6] {
        let mut out = [(
            LegFrames {
                z: [Vector3::zeros(); 6],
                l: Vector3::zeros(),
                r_end: Matrix3::identity(),
            },
            Matrix6::zeros(),
            Matrix3::identity(),
        ); 6];
        for (leg, o) in out.iter_mut().enumerate() {
            let fr = self.leg_frames(leg, &Self::leg_q(q, leg));
            let j = Self::leg_jacobian(&fr);
            let (_, rpl) = self.platform_from_leg(leg, &fr);
            *o = (fr, j, rpl);
        }
        out
    }

    /// Ψ_q = ∂Ψ/∂q (35 × 36) and Ψ_y = ∂Ψ/∂y (35 × 5), closed form.
    pub fn psi_derivatives(&self, q: &Vector36, y: &Vector5<f64>) -> (Matrix35x36, Matrix35x5) {
        let legs = self.legs_for_derivatives(q);
        let mut pq = Matrix35x36::zeros();
        let mut py = Matrix35x5::zeros();
        let phi_y = Vector3::new(y[3], y[4], 0.0);
        let ry = cardan_xyz_to_matrix(&phi_y);
        let ty = cardan_rate_matrix(&phi_y);
        let r1 = legs[0].2;
        for (leg, (_, j, rpl)) in legs.iter().enumerate() {
            // Translation: d/dt(p_B − R_pl·b) = (J_v + [R_pl·b]×·J_ω)·q̇_leg.
            let rb = rpl * self.platform_points_m[leg];
            let jt = j.fixed_view::<3, 6>(0, 0) + skew(&rb) * j.fixed_view::<3, 6>(3, 0);
            pq.fixed_view_mut::<3, 6>(3 * leg, 6 * leg).copy_from(&jt);
            for c in 0..3 {
                py[(3 * leg + c, c)] = -1.0;
            }
            let jw = j.fixed_view::<3, 6>(3, 0);
            if leg == 0 {
                // θ̇ = T_zyx(θ)⁻¹·R_yᵀ·(ω_1 − T(φ)·φ̇).
                let th = matrix_to_zyx(&(ry.transpose() * rpl));
                let tinv = zyx_rate_matrix(&th)
                    .try_inverse()
                    .unwrap_or_else(Matrix3::zeros);
                let a = tinv * ry.transpose();
                let dq = a * jw;
                let dy = -(a * ty);
                for c in 0..6 {
                    pq[(18, c)] = dq[(1, c)];
                    pq[(19, c)] = dq[(2, c)];
                }
                for c in 0..2 {
                    py[(18, 3 + c)] = dy[(1, c)];
                    py[(19, 3 + c)] = dy[(2, c)];
                }
            } else {
                let th = matrix_to_zyx(&(r1.transpose() * rpl));
                let tinv = zyx_rate_matrix(&th)
                    .try_inverse()
                    .unwrap_or_else(Matrix3::zeros);
                let a = tinv * r1.transpose();
                let row = 20 + 3 * (leg - 1);
                pq.fixed_view_mut::<3, 6>(row, 6 * leg).copy_from(&(a * jw));
                let j1w = legs[0].1.fixed_view::<3, 6>(3, 0);
                pq.fixed_view_mut::<3, 6>(row, 0).copy_from(&(-(a * j1w)));
            }
        }
        (pq, py)
    }

    /// The velocity-product term of Ψ̈: Ψ̇_q·q̇ + Ψ̇_y·ẏ (what eq. 20 needs), closed form.
    pub fn psi_dot_terms(
        &self,
        q: &Vector36,
        qd: &Vector36,
        y: &Vector5<f64>,
        yd: &Vector5<f64>,
    ) -> Vector35 {
        let legs = self.legs_for_derivatives(q);
        let mut out = Vector35::zeros();
        let phi_y = Vector3::new(y[3], y[4], 0.0);
        let phid_y = Vector3::new(yd[3], yd[4], 0.0);
        let ry = cardan_xyz_to_matrix(&phi_y);
        let w_y = cardan_rate_matrix(&phi_y) * phid_y;
        let wd_y = cardan_rate_matrix_dot(&phi_y, &phid_y) * phid_y;
        let mut w = [Vector3::zeros(); 6];
        let mut wd = [Vector3::zeros(); 6];
        for (leg, (fr, j, rpl)) in legs.iter().enumerate() {
            let qdl = Self::leg_q(qd, leg);
            let qdv = Vector6::from_column_slice(&qdl);
            let tw = j * qdv;
            let jdqd = Self::leg_jdot_qdot(fr, &qdl);
            let om = Vector3::new(tw[3], tw[4], tw[5]);
            let omd = Vector3::new(jdqd[3], jdqd[4], jdqd[5]);
            let rb = rpl * self.platform_points_m[leg];
            let vd = Vector3::new(jdqd[0], jdqd[1], jdqd[2]);
            let t = vd - omd.cross(&rb) - om.cross(&om.cross(&rb));
            out.fixed_rows_mut::<3>(3 * leg).copy_from(&t);
            w[leg] = om;
            wd[leg] = omd;
        }
        let rot_dd = |ra: &Matrix3<f64>,
                      rb_: &Matrix3<f64>,
                      wa: &Vector3<f64>,
                      wb: &Vector3<f64>,
                      wda: &Vector3<f64>,
                      wdb: &Vector3<f64>| {
            let th = matrix_to_zyx(&(ra.transpose() * rb_));
            let tz = zyx_rate_matrix(&th);
            let tinv = tz.try_inverse().unwrap_or_else(Matrix3::zeros);
            let rel = wb - wa;
            let wv = ra.transpose() * rel;
            let thd = tinv * wv;
            let wvd = ra.transpose() * (wdb - wda - wa.cross(&rel));
            tinv * (wvd - zyx_rate_matrix_dot(&th, &thd) * thd)
        };
        let r1 = legs[0].2;
        let a = rot_dd(&ry, &r1, &w_y, &w[0], &wd_y, &wd[0]);
        out[18] = a.y;
        out[19] = a.z;
        for leg in 1..N_LEGS {
            let a = rot_dd(&r1, &legs[leg].2, &w[0], &w[leg], &wd[0], &wd[leg]);
            out.fixed_rows_mut::<3>(20 + 3 * (leg - 1)).copy_from(&a);
        }
        out
    }

    /// Time derivative J̇ of a leg's geometric Jacobian along q̇_leg, closed form
    /// (ż_j = ω_{j−1} × z_j, L̇ = v_B).
    fn leg_jacobian_dot(fr: &LegFrames, qd: &[f64; 6]) -> Matrix6<f64> {
        let z = &fr.z;
        let w1 = z[0] * qd[0];
        let w2 = w1 + z[1] * qd[1];
        let w4 = w2 + z[3] * qd[3];
        let w5 = w4 + z[4] * qd[4];
        // ż_1 = 0 (fixed in the base); z_4 = z_3 rotates with ω_2 (prismatic adds no rotation).
        let zd = [
            Vector3::zeros(),
            w1.cross(&z[1]),
            w2.cross(&z[2]),
            w2.cross(&z[3]),
            w4.cross(&z[4]),
            w5.cross(&z[5]),
        ];
        let ldot = z[0].cross(&fr.l) * qd[0] + z[1].cross(&fr.l) * qd[1] + z[2] * qd[2];
        let mut j = Matrix6::zeros();
        let c0 = zd[0].cross(&fr.l) + z[0].cross(&ldot);
        let c1 = zd[1].cross(&fr.l) + z[1].cross(&ldot);
        for r in 0..3 {
            j[(r, 0)] = c0[r];
            j[(r, 1)] = c1[r];
            j[(r, 2)] = zd[2][r];
            j[(r + 3, 0)] = zd[0][r];
            j[(r + 3, 1)] = zd[1][r];
            j[(r + 3, 3)] = zd[3][r];
            j[(r + 3, 4)] = zd[4][r];
            j[(r + 3, 5)] = zd[5][r];
        }
        j
    }

    /// Time derivatives Ψ̇_q (35 × 36) and Ψ̇_y (35 × 5) along (q̇, ẏ), closed form.
    /// `Ψ̇_q·q̇ + Ψ̇_y·ẏ` equals [`Self::psi_dot_terms`] (tested).
    pub fn psi_derivatives_dot(
        &self,
        q: &Vector36,
        qd: &Vector36,
        y: &Vector5<f64>,
        yd: &Vector5<f64>,
    ) -> (Matrix35x36, Matrix35x5) {
        let legs = self.legs_for_derivatives(q);
        let mut pq = Matrix35x36::zeros();
        let mut py = Matrix35x5::zeros();
        let phi_y = Vector3::new(y[3], y[4], 0.0);
        let phid_y = Vector3::new(yd[3], yd[4], 0.0);
        let ry = cardan_xyz_to_matrix(&phi_y);
        let ty = cardan_rate_matrix(&phi_y);
        let tyd = cardan_rate_matrix_dot(&phi_y, &phid_y);
        let w_y = ty * phid_y;
        let mut w = [Vector3::zeros(); 6];
        let mut jd = [Matrix6::zeros(); 6];
        for (leg, (fr, j, _)) in legs.iter().enumerate() {
            let qdl = Self::leg_q(qd, leg);
            let tw = j * Vector6::from_column_slice(&qdl);
            w[leg] = Vector3::new(tw[3], tw[4], tw[5]);
            jd[leg] = Self::leg_jacobian_dot(fr, &qdl);
        }
        // (A, Ȧ) for a rotation residual θ = zyx(R_aᵀR_b): A = T_zyx(θ)⁻¹R_aᵀ.
        let a_and_dot =
            |ra: &Matrix3<f64>, rb: &Matrix3<f64>, wa: &Vector3<f64>, wb: &Vector3<f64>| {
                let th = matrix_to_zyx(&(ra.transpose() * rb));
                let tinv = zyx_rate_matrix(&th)
                    .try_inverse()
                    .unwrap_or_else(Matrix3::zeros);
                let a = tinv * ra.transpose();
                let thd = a * (wb - wa);
                let ad = -(tinv * zyx_rate_matrix_dot(&th, &thd) * a) - a * skew(wa);
                (a, ad)
            };
        let r1 = legs[0].2;
        for (leg, (_, j, rpl)) in legs.iter().enumerate() {
            let rb = rpl * self.platform_points_m[leg];
            let rbd = w[leg].cross(&rb);
            let jw = j.fixed_view::<3, 6>(3, 0);
            let jdv = jd[leg].fixed_view::<3, 6>(0, 0);
            let jdw = jd[leg].fixed_view::<3, 6>(3, 0);
            let t = jdv + skew(&rbd) * jw + skew(&rb) * jdw;
            pq.fixed_view_mut::<3, 6>(3 * leg, 6 * leg).copy_from(&t);
            if leg == 0 {
                let (a, ad) = a_and_dot(&ry, rpl, &w_y, &w[0]);
                let dq = ad * jw + a * jdw;
                let dy = -(ad * ty + a * tyd);
                for c in 0..6 {
                    pq[(18, c)] = dq[(1, c)];
                    pq[(19, c)] = dq[(2, c)];
                }
                for c in 0..2 {
                    py[(18, 3 + c)] = dy[(1, c)];
                    py[(19, 3 + c)] = dy[(2, c)];
                }
            } else {
                let (a, ad) = a_and_dot(&r1, rpl, &w[0], &w[leg]);
                let row = 20 + 3 * (leg - 1);
                pq.fixed_view_mut::<3, 6>(row, 6 * leg)
                    .copy_from(&(ad * jw + a * jdw));
                let j1w = legs[0].1.fixed_view::<3, 6>(3, 0);
                let jd1w = jd[0].fixed_view::<3, 6>(3, 0);
                pq.fixed_view_mut::<3, 6>(row, 0)
                    .copy_from(&(-(ad * j1w + a * jd1w)));
            }
        }
        (pq, py)
    }

    /// Time derivatives Φ̇_q (36 × 36) and Φ̇_x (36 × 6) of [`Self::phi_derivatives`] along
    /// (q̇, ẋ), closed form: rows 0..35 are Ψ̇_q, Ψ̇_y; row 35 the derivative of leg 1's Z row.
    pub fn phi_derivatives_dot(
        &self,
        q: &Vector36,
        qd: &Vector36,
        x: &Vector6<f64>,
        xd: &Vector6<f64>,
    ) -> (Matrix36, SMatrix<f64, NQ, 6>) {
        let y = Vector5::new(x[0], x[1], x[2], x[3], x[4]);
        let yd = Vector5::new(xd[0], xd[1], xd[2], xd[3], xd[4]);
        let (pq, py) = self.psi_derivatives_dot(q, qd, &y, &yd);
        let mut fq = Matrix36::zeros();
        let mut fx = SMatrix::<f64, NQ, 6>::zeros();
        fq.fixed_view_mut::<35, 36>(0, 0).copy_from(&pq);
        fx.fixed_view_mut::<35, 5>(0, 0).copy_from(&py);
        let ql = Self::leg_q(q, 0);
        let qdl = Self::leg_q(qd, 0);
        let fr = self.leg_frames(0, &ql);
        let j = Self::leg_jacobian(&fr);
        let jd = Self::leg_jacobian_dot(&fr, &qdl);
        let (_, rpl) = self.platform_from_leg(0, &fr);
        let phi = Vector3::new(x[3], x[4], x[5]);
        let phid = Vector3::new(xd[3], xd[4], xd[5]);
        let rx = cardan_xyz_to_matrix(&phi);
        let t = cardan_rate_matrix(&phi);
        let td = cardan_rate_matrix_dot(&phi, &phid);
        let w_x = t * phid;
        let tw = j * Vector6::from_column_slice(&qdl);
        let w1 = Vector3::new(tw[3], tw[4], tw[5]);
        let th = matrix_to_zyx(&(rx.transpose() * rpl));
        let tinv = zyx_rate_matrix(&th)
            .try_inverse()
            .unwrap_or_else(Matrix3::zeros);
        let a = tinv * rx.transpose();
        let thd = a * (w1 - w_x);
        let ad = -(tinv * zyx_rate_matrix_dot(&th, &thd) * a) - a * skew(&w_x);
        let dq = ad * j.fixed_view::<3, 6>(3, 0) + a * jd.fixed_view::<3, 6>(3, 0);
        let dx = -(ad * t + a * td);
        for c in 0..6 {
            fq[(35, c)] = dq[(0, c)];
        }
        for c in 0..3 {
            fx[(35, 3 + c)] = dx[(0, c)];
        }
        (fq, fx)
    }

    /// Φ_q (36 × 36) and Φ_x (36 × 6) of the full constraints [`Self::phi`].
    pub fn phi_derivatives(
        &self,
        q: &Vector36,
        x: &Vector6<f64>,
    ) -> (Matrix36, SMatrix<f64, NQ, 6>) {
        let y = Vector5::new(x[0], x[1], x[2], x[3], x[4]);
        let (pq, py) = self.psi_derivatives(q, &y);
        let mut fq = Matrix36::zeros();
        let mut fx = SMatrix::<f64, NQ, 6>::zeros();
        fq.fixed_view_mut::<35, 36>(0, 0).copy_from(&pq);
        fx.fixed_view_mut::<35, 5>(0, 0).copy_from(&py);
        // Row 35: θz of R(x)ᵀ·R_pl,1; θ̇ = T_zyx⁻¹·R(x)ᵀ·(ω_1 − T(φ)·φ̇).
        let fr = self.leg_frames(0, &Self::leg_q(q, 0));
        let j = Self::leg_jacobian(&fr);
        let (_, rpl) = self.platform_from_leg(0, &fr);
        let phi = Vector3::new(x[3], x[4], x[5]);
        let rx = cardan_xyz_to_matrix(&phi);
        let th = matrix_to_zyx(&(rx.transpose() * rpl));
        let a = zyx_rate_matrix(&th)
            .try_inverse()
            .unwrap_or_else(Matrix3::zeros)
            * rx.transpose();
        let dq = a * j.fixed_view::<3, 6>(3, 0);
        let dx = -(a * cardan_rate_matrix(&phi));
        for c in 0..6 {
            fq[(35, c)] = dq[(0, c)];
        }
        for c in 0..3 {
            fx[(35, 3 + c)] = dx[(0, c)];
        }
        (fq, fx)
    }

    /// Forward kinematics θ → x by a bounded Newton iteration from `x_guess`
    /// (x ← x − J_x·(θ(x) − θ_meas)). Returns (x, iterations).
    pub fn forward(
        &self,
        theta_m: &Vector6<f64>,
        x_guess: &Vector6<f64>,
        max_iter: usize,
        tol_m: f64,
    ) -> Result<(Vector6<f64>, usize), KinError> {
        let mut x = *x_guess;
        for it in 0..max_iter {
            let pose = self.ik(&x)?;
            let err = pose.theta_m() - theta_m;
            if err.amax() < tol_m {
                return Ok((x, it));
            }
            let jinv = self.jx_inv(&pose);
            let dx = jinv.lu().solve(&err).ok_or(KinError::Singular)?;
            // Damp very large steps (far from the solution or close to a singularity).
            let scale = (0.2 / dx.amax()).min(1.0);
            x -= dx * scale;
        }
        Err(KinError::NoConvergence)
    }

    /// The platform Cardan angles implied by a joint vector (via leg 1): for tests and FK of q.
    pub fn pose_from_q(&self, q: &Vector36) -> Vector6<f64> {
        let fr = self.leg_frames(0, &Self::leg_q(q, 0));
        let (p, rpl) = self.platform_from_leg(0, &fr);
        let phi = matrix_to_cardan_xyz(&rpl);
        Vector6::new(p.x, p.y, p.z, phi.x, phi.y, phi.z)
    }

    /// h(q) with the platform pose taken from leg 1's chain: the criterion as a function of the
    /// joints alone (for the per-joint difference quotient, eq. 27).
    pub fn cond_of_q(&self, q: &Vector36) -> f64 {
        let x = self.pose_from_q(q);
        let phi = Vector3::new(x[3], x[4], x[5]);
        let rp = cardan_xyz_to_matrix(&phi);
        let t = cardan_rate_matrix(&phi);
        let mut j = Matrix6::zeros();
        for leg in 0..N_LEGS {
            let fr = self.leg_frames(leg, &Self::leg_q(q, leg));
            // Leg direction and coupling point from the leg's own chain.
            let u = fr.z[2];
            let rb = rp * self.platform_points_m[leg];
            let m = t.transpose() * rb.cross(&u);
            for c in 0..3 {
                j[(leg, c)] = u[c];
                j[(leg, 3 + c)] = m[c];
            }
        }
        crate::criteria::cond6(&j)
    }

    /// Sanity check of a model: distinct, non-degenerate joint points. Returns a static reason.
    pub fn validate(&self) -> Result<(), &'static str> {
        for i in 0..N_LEGS {
            if !self.base_points_m[i].iter().all(|v| v.is_finite())
                || !self.platform_points_m[i].iter().all(|v| v.is_finite())
            {
                return Err("joint point not finite");
            }
            for k in (i + 1)..N_LEGS {
                if (self.base_points_m[i] - self.base_points_m[k]).norm() < 1e-6 {
                    return Err("coincident base joint points");
                }
                if (self.platform_points_m[i] - self.platform_points_m[k]).norm() < 1e-6 {
                    return Err("coincident platform joint points");
                }
            }
        }
        let l = &self.limits;
        if !(l.stroke_min_m > 0.0 && l.stroke_max_m > l.stroke_min_m && l.stroke_max_m.is_finite())
        {
            return Err("stroke limits must satisfy 0 < min < max < inf");
        }
        for v in [
            l.stroke_qd_max_m_s,
            l.stroke_qdd_max_m_s2,
            l.passive_qd_max_rad_s,
            l.passive_qdd_max_rad_s2,
        ] {
            if !(v > 0.0 && v.is_finite()) {
                return Err("velocity and acceleration limits must be positive and finite");
            }
        }
        Ok(())
    }
}

/// The rotation used by a leg frame: exposed for tests of the leg chain convention.
pub fn mdh_rotation(alpha_rad: f64, theta_rad: f64) -> Matrix3<f64> {
    rot_x(alpha_rad) * rot_z(theta_rad)
}
/// A pose's platform position (m), Cardan angles (rad) and rotation (the IK's preamble).
type PlatformPose = (Vector3<f64>, Vector3<f64>, Matrix3<f64>);

/// One leg's closed-form IK ([`HexapodModel::leg_ik`]): its joint angles and the frames on the
/// way.
struct LegIk {
    rbi: Vector3<f64>,
    l: Vector3<f64>,
    len: f64,
    r1: Matrix3<f64>,
    r3: Matrix3<f64>,
    m: Matrix3<f64>,
    s5: f64,
    q: [f64; 6],
}
