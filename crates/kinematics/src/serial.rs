//! Kinematics of a 6R serial arm described by (standard or modified) Denavit–Hartenberg
//! parameters or by a general joint chain (a fixed origin and a unit axis per joint, as a URDF
//! gives it; see [`JointChain`] and `crate::urdf`): forward kinematics, the geometric and the
//! analytic (Cardan-rate) Jacobian and their time derivatives, and the full and reduced
//! residuals Φ(q, x) and Ψ(q, y) of a pointing task (paper eq. 2–4) with their partial
//! derivatives and the time derivatives of those.
//!
//! Pure functions on fixed-size nalgebra types. This module may not do I/O, may not allocate and
//! may not panic: where a result would be singular (gimbal lock of the Cardan pose angles, or of
//! the reciprocal Z-Y-X residual angles) it returns a [`SerialError`] instead of an inf/NaN.
//! Models are data: [`SerialModel::ur5`] is a fixture for tests and benchmarks, the daemon reads
//! its robots from the config files.
//!
//! Conventions (DESIGN.md §2): x = (r, φx, φy, φz) with R = Rx(φx)·Ry(φy)·Rz(φz); y = the first
//! five components of x. Velocities, Jacobians and their reference point are those of the tool
//! frame (flange · tool), expressed in the robot base frame (the frame `base` is given in).

use core::fmt;

use nalgebra::{
    Isometry3, Matrix3, Matrix3x6, Matrix5, Matrix5x6, Matrix6, Rotation3, Translation3,
    UnitQuaternion, Vector3, Vector5, Vector6,
};

use crate::rotation::{
    cardan_rate_matrix, cardan_rate_matrix_dot, cardan_xyz_to_matrix, matrix_to_cardan_xyz,
    matrix_to_zyx, rot_axis, skew, zyx_rate_matrix_dot,
};

/// Number of joints of the serial arm (all revolute).
pub const N_JOINTS: usize = 6;

/// Threshold on |cos| of the middle angle below which an angle-rate matrix counts as singular.
pub const GIMBAL_LOCK_COS_MIN: f64 = 1e-9;

/// Which Denavit–Hartenberg convention the parameter arrays follow.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DhConvention {
    /// Standard DH: link i is Rz(θi)·Tz(di)·Tx(ai)·Rx(αi); joint i turns about z_{i−1}.
    Standard,
    /// Modified DH (Craig): link i is Rx(αi)·Tx(ai)·Rz(θi)·Tz(di) (parameter index i holds what
    /// Craig calls α_{i−1}, a_{i−1}); joint i turns about z_i.
    Modified,
}

/// Joint limits of the arm, per joint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SerialLimits {
    /// Lower position limit (rad).
    pub q_min_rad: [f64; N_JOINTS],
    /// Upper position limit (rad).
    pub q_max_rad: [f64; N_JOINTS],
    /// Velocity limit |q̇| (rad/s).
    pub qd_max_rad_s: [f64; N_JOINTS],
    /// Acceleration limit |q̈| (rad/s²).
    pub qdd_max_rad_s2: [f64; N_JOINTS],
}

/// A general description of a 6R chain, as a URDF gives it: per joint a fixed origin and a unit
/// axis ("URDF style"; equivalent to a product of exponentials with the twists in the local
/// frames).
///
/// Joint i's frame J_i sits at (`origin_rot[i]`, `origin_pos_m[i]`) in the frame of the link
/// before it (the model's first chain frame, i.e. `base`, for i = 0); the joint turns J_i about
/// `axis[i]` (unit length, in J_i) by θi; the flange sits at (`tip_rot`, `tip_pos_m`) in the
/// last joint's turned frame. The chain is
/// `base · Π_i [Trans(origin_pos_m[i])·origin_rot[i]·Rot(axis[i], θi)] · tip · tool`.
/// Rotation matrices, not quaternions, so that FK does no conversion per joint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointChain {
    /// Rotation of joint i's frame in the frame before it, at θi = 0.
    pub origin_rot: [Matrix3<f64>; N_JOINTS],
    /// Position of joint i's frame in the frame before it (m).
    pub origin_pos_m: [Vector3<f64>; N_JOINTS],
    /// Unit axis of joint i, in joint i's frame.
    pub axis: [Vector3<f64>; N_JOINTS],
    /// Rotation of the flange frame in the last joint's turned frame.
    pub tip_rot: Matrix3<f64>,
    /// Position of the flange frame in the last joint's turned frame (m).
    pub tip_pos_m: Vector3<f64>,
}

/// A 6R serial arm: DH parameters (or a general [`JointChain`]), base placement, tool and joint
/// limits.
///
/// Joint angle θi = q_i + `theta_offset_rad[i]`. The chain is base · A1 · … · A6 · tool with the
/// DH link transforms A_i, or, when [`chain`](Self::chain) is set, base · (that chain) · tool.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SerialModel {
    /// DH convention of the parameter arrays (unused when `chain` is set).
    pub convention: DhConvention,
    /// Link lengths a (m).
    pub a_m: [f64; N_JOINTS],
    /// Link twists α (rad).
    pub alpha_rad: [f64; N_JOINTS],
    /// Link offsets d (m).
    pub d_m: [f64; N_JOINTS],
    /// Joint angle offsets (rad), added to q.
    pub theta_offset_rad: [f64; N_JOINTS],
    /// Pose of the first DH frame in the robot base frame.
    pub base: Isometry3<f64>,
    /// Pose of the tool frame in the flange (last DH) frame.
    pub tool: Isometry3<f64>,
    /// Joint limits.
    pub limits: SerialLimits,
    /// A general joint chain (URDF import). `None`: the DH arrays describe the chain. `Some`:
    /// this chain does, and `convention`, `a_m`, `alpha_rad` and `d_m` are not used (the URDF
    /// loader sets them to zero); `theta_offset_rad`, `base` and `tool` still apply.
    pub chain: Option<JointChain>,
}

/// Failures of the serial-arm derivatives. Each variant has a stable numeric [`code`](Self::code).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SerialError {
    /// The Cardan pose angles are at gimbal lock, |cos φy| < 1e-9: T(φ) is not invertible.
    CardanGimbalLock,
    /// The reciprocal Z-Y-X residual angles are at gimbal lock, |cos θy| < 1e-9 (actual and
    /// desired tool axes are 90° apart): the residual's rate matrix is not invertible.
    ResidualGimbalLock,
}

impl SerialError {
    /// Stable numeric code for status messages.
    pub const fn code(self) -> u16 {
        match self {
            SerialError::CardanGimbalLock => 1,
            SerialError::ResidualGimbalLock => 2,
        }
    }
}

impl fmt::Display for SerialError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SerialError::CardanGimbalLock => {
                f.write_str("Cardan pose angles at gimbal lock (|cos phi_y| < 1e-9)")
            }
            SerialError::ResidualGimbalLock => {
                f.write_str("reciprocal residual angles at gimbal lock (|cos theta_y| < 1e-9)")
            }
        }
    }
}

impl std::error::Error for SerialError {}

/// Joint axes and tool frame of one configuration, all in the base frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointFrames {
    /// Unit axis of each joint.
    pub axis: [Vector3<f64>; N_JOINTS],
    /// A point on each joint axis (the origin of the DH frame the joint turns about) (m).
    pub point_m: [Vector3<f64>; N_JOINTS],
    /// Rotation of the tool frame.
    pub rot_tool: Matrix3<f64>,
    /// Position of the tool point (m).
    pub pos_tool_m: Vector3<f64>,
}

/// Rotation matrix and translation of an isometry.
#[inline]
fn iso_parts(iso: &Isometry3<f64>) -> (Matrix3<f64>, Vector3<f64>) {
    (
        iso.rotation.to_rotation_matrix().into_inner(),
        iso.translation.vector,
    )
}

/// Inverse of the Cardan-rate matrix T(φ) in closed form: φ̇ = T⁻¹·ω.
#[inline]
fn cardan_rate_matrix_inv(phi_rad: &Vector3<f64>) -> Result<Matrix3<f64>, SerialError> {
    let (sa, ca) = phi_rad.x.sin_cos();
    let (sb, cb) = phi_rad.y.sin_cos();
    if cb.abs() < GIMBAL_LOCK_COS_MIN {
        return Err(SerialError::CardanGimbalLock);
    }
    let tb = sb / cb;
    Ok(Matrix3::new(
        1.0,
        sa * tb,
        -ca * tb,
        0.0,
        ca,
        sa,
        0.0,
        -sa / cb,
        ca / cb,
    ))
}

/// Inverse of the Z-Y-X rate matrix (θ = (θz, θy, θx)) in closed form: θ̇ = T_zyx⁻¹·ω.
#[inline]
fn zyx_rate_matrix_inv(theta_rad: &Vector3<f64>) -> Result<Matrix3<f64>, SerialError> {
    let (sz, cz) = theta_rad.x.sin_cos();
    let (sy, cy) = theta_rad.y.sin_cos();
    if cy.abs() < GIMBAL_LOCK_COS_MIN {
        return Err(SerialError::ResidualGimbalLock);
    }
    Ok(Matrix3::new(
        sy * cz / cy,
        sy * sz / cy,
        1.0,
        -sz,
        cz,
        0.0,
        cz / cy,
        sz / cy,
        0.0,
    ))
}

/// Rotational part of the residual, R_dᵀ·R_E, and what its derivatives need.
struct RotResidual {
    /// Desired rotation R(x).
    r_d: Matrix3<f64>,
    /// Reciprocal angles (θz, θy, θx) of R_dᵀ·R_E.
    theta: Vector3<f64>,
    /// Inverse Z-Y-X rate matrix at θ.
    t_zyx_inv: Matrix3<f64>,
    /// T_zyx⁻¹·R_dᵀ: maps a base-frame angular velocity difference to θ̇.
    a: Matrix3<f64>,
    /// Cardan-rate matrix at the desired angles.
    t_xyz: Matrix3<f64>,
}

impl RotResidual {
    fn new(rot_tool: &Matrix3<f64>, phi_d_rad: &Vector3<f64>) -> Result<Self, SerialError> {
        let r_d = cardan_xyz_to_matrix(phi_d_rad);
        let theta = matrix_to_zyx(&(r_d.transpose() * rot_tool));
        let t_zyx_inv = zyx_rate_matrix_inv(&theta)?;
        Ok(Self {
            r_d,
            theta,
            t_zyx_inv,
            a: t_zyx_inv * r_d.transpose(),
            t_xyz: cardan_rate_matrix(phi_d_rad),
        })
    }

    /// ∂θ/∂φ_d (3 × 3, columns φx, φy, φz).
    fn d_phi(&self) -> Matrix3<f64> {
        -self.a * self.t_xyz
    }

    /// Time derivatives (d/dt ∂θ/∂q, d/dt ∂θ/∂φ_d) along (q̇, φ̇_d).
    fn d_dot(
        &self,
        j_w: &Matrix3x6<f64>,
        jd_w: &Matrix3x6<f64>,
        qd: &Vector6<f64>,
        phi_d_rad: &Vector3<f64>,
        phid_d_rad_s: &Vector3<f64>,
    ) -> (Matrix3x6<f64>, Matrix3<f64>) {
        let w_e = j_w * qd;
        let w_d = self.t_xyz * phid_d_rad_s;
        let thetad = self.a * (w_e - w_d);
        // d/dt T⁻¹ = −T⁻¹·Ṫ·T⁻¹;  d/dt R_dᵀ = −R_dᵀ·[ω_d]×.
        let t_inv_dot =
            -self.t_zyx_inv * zyx_rate_matrix_dot(&self.theta, &thetad) * self.t_zyx_inv;
        let a_dot = t_inv_dot * self.r_d.transpose() - self.a * skew(&w_d);
        let dq_dot = a_dot * j_w + self.a * jd_w;
        let t_xyz_dot = cardan_rate_matrix_dot(phi_d_rad, phid_d_rad_s);
        let dphi_dot = -(a_dot * self.t_xyz + self.a * t_xyz_dot);
        (dq_dot, dphi_dot)
    }
}

impl SerialModel {
    /// UR5 with the manufacturer's standard DH parameters (DESIGN.md §3), identity base and
    /// tool, limits ±2π rad, 3.14 rad/s, 15 rad/s². A fixture for tests and benchmarks.
    // 3.14 rad/s is the limit as specified for the fixture (and in the robot file), not π.
    #[allow(clippy::approx_constant)]
    pub fn ur5() -> Self {
        use core::f64::consts::{FRAC_PI_2, TAU};
        Self {
            convention: DhConvention::Standard,
            a_m: [0.0, -0.425, -0.39225, 0.0, 0.0, 0.0],
            alpha_rad: [FRAC_PI_2, 0.0, 0.0, FRAC_PI_2, -FRAC_PI_2, 0.0],
            d_m: [0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823],
            theta_offset_rad: [0.0; N_JOINTS],
            base: Isometry3::identity(),
            tool: Isometry3::identity(),
            limits: SerialLimits {
                q_min_rad: [-TAU; N_JOINTS],
                q_max_rad: [TAU; N_JOINTS],
                qd_max_rad_s: [3.14; N_JOINTS],
                qdd_max_rad_s2: [15.0; N_JOINTS],
            },
            chain: None,
        }
    }

    /// Joint axes, points on them and the tool frame at q, in the base frame.
    pub fn joint_frames(&self, q: &Vector6<f64>) -> JointFrames {
        if let Some(chain) = &self.chain {
            return self.joint_frames_of_chain(chain, q);
        }
        let (mut rot, mut pos) = iso_parts(&self.base);
        let mut axis = [Vector3::zeros(); N_JOINTS];
        let mut point_m = [Vector3::zeros(); N_JOINTS];
        for i in 0..N_JOINTS {
            let (st, ct) = (q[i] + self.theta_offset_rad[i]).sin_cos();
            let (sa, ca) = self.alpha_rad[i].sin_cos();
            let (a, d) = (self.a_m[i], self.d_m[i]);
            match self.convention {
                DhConvention::Standard => {
                    axis[i] = rot.column(2).into_owned();
                    point_m[i] = pos;
                    // Rz(θ)·Rx(α) and Rz(θ)·(a, 0, d).
                    let r_link =
                        Matrix3::new(ct, -st * ca, st * sa, st, ct * ca, -ct * sa, 0.0, sa, ca);
                    pos += rot * Vector3::new(a * ct, a * st, d);
                    rot *= r_link;
                }
                DhConvention::Modified => {
                    // Rx(α)·Rz(θ) and (a, 0, 0) + Rx(α)·(0, 0, d).
                    let r_link =
                        Matrix3::new(ct, -st, 0.0, ca * st, ca * ct, -sa, sa * st, sa * ct, ca);
                    pos += rot * Vector3::new(a, -sa * d, ca * d);
                    rot *= r_link;
                    axis[i] = rot.column(2).into_owned();
                    point_m[i] = pos;
                }
            }
        }
        self.frames_with_tool(axis, point_m, &rot, &pos)
    }

    /// The frames with the tool appended to the flange (rot, pos).
    #[inline]
    fn frames_with_tool(
        &self,
        axis: [Vector3<f64>; N_JOINTS],
        point_m: [Vector3<f64>; N_JOINTS],
        rot: &Matrix3<f64>,
        pos: &Vector3<f64>,
    ) -> JointFrames {
        let (rot_t, pos_t) = iso_parts(&self.tool);
        JointFrames {
            axis,
            point_m,
            rot_tool: rot * rot_t,
            pos_tool_m: pos + rot * pos_t,
        }
    }

    /// [`joint_frames`](Self::joint_frames) of a general joint chain. The point on axis i is
    /// the origin of joint i's frame, which moves with the links before joint i only (what the
    /// Jacobian time derivative assumes of it).
    fn joint_frames_of_chain(&self, chain: &JointChain, q: &Vector6<f64>) -> JointFrames {
        let (mut rot, mut pos) = iso_parts(&self.base);
        let mut axis = [Vector3::zeros(); N_JOINTS];
        let mut point_m = [Vector3::zeros(); N_JOINTS];
        for i in 0..N_JOINTS {
            pos += rot * chain.origin_pos_m[i];
            rot *= chain.origin_rot[i];
            axis[i] = rot * chain.axis[i];
            point_m[i] = pos;
            rot *= rot_axis(&chain.axis[i], q[i] + self.theta_offset_rad[i]);
        }
        pos += rot * chain.tip_pos_m;
        rot *= chain.tip_rot;
        self.frames_with_tool(axis, point_m, &rot, &pos)
    }

    /// Rotation and position (m) of the tool frame at q, in the base frame.
    pub fn fk_rot_pos(&self, q: &Vector6<f64>) -> (Matrix3<f64>, Vector3<f64>) {
        let f = self.joint_frames(q);
        (f.rot_tool, f.pos_tool_m)
    }

    /// Pose of the tool frame (flange · tool) at q, in the base frame.
    pub fn fk(&self, q: &Vector6<f64>) -> Isometry3<f64> {
        let (r, p) = self.fk_rot_pos(q);
        Isometry3::from_parts(
            Translation3::from(p),
            UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r)),
        )
    }

    /// Operational coordinates x(q) = (r, φx, φy, φz) of the tool frame, Cardan X-Y-Z angles
    /// with φy ∈ [−π/2, π/2].
    pub fn fk_x(&self, q: &Vector6<f64>) -> Vector6<f64> {
        let (r, p) = self.fk_rot_pos(q);
        let phi = matrix_to_cardan_xyz(&r);
        Vector6::new(p.x, p.y, p.z, phi.x, phi.y, phi.z)
    }

    /// Geometric Jacobian from precomputed frames.
    fn jacobian_geo_of(f: &JointFrames) -> Matrix6<f64> {
        let mut j = Matrix6::zeros();
        for i in 0..N_JOINTS {
            let jv = f.axis[i].cross(&(f.pos_tool_m - f.point_m[i]));
            j.fixed_view_mut::<3, 1>(0, i).copy_from(&jv);
            j.fixed_view_mut::<3, 1>(3, i).copy_from(&f.axis[i]);
        }
        j
    }

    /// Time derivative of the geometric Jacobian from precomputed frames.
    fn jacobian_geo_dot_of(f: &JointFrames, qd: &Vector6<f64>) -> Matrix6<f64> {
        // Tool-point velocity v_E = Σ z_k × (p_E − p_k)·q̇_k.
        let mut v_e = Vector3::zeros();
        for k in 0..N_JOINTS {
            v_e += f.axis[k].cross(&(f.pos_tool_m - f.point_m[k])) * qd[k];
        }
        // Axis i moves with the joints before it: ω_<i = Σ_{k<i} z_k q̇_k, and the velocity of
        // p_i is ω_<i × p_i − Σ_{k<i} q̇_k z_k × p_k (its own joint does not move it).
        let mut w = Vector3::zeros();
        let mut s = Vector3::zeros();
        let mut jd = Matrix6::zeros();
        for i in 0..N_JOINTS {
            let z = &f.axis[i];
            let p = &f.point_m[i];
            let zd = w.cross(z);
            let pd = w.cross(p) - s;
            let jv_dot = zd.cross(&(f.pos_tool_m - p)) + z.cross(&(v_e - pd));
            jd.fixed_view_mut::<3, 1>(0, i).copy_from(&jv_dot);
            jd.fixed_view_mut::<3, 1>(3, i).copy_from(&zd);
            w += z * qd[i];
            s += z.cross(p) * qd[i];
        }
        jd
    }

    /// Geometric Jacobian: rows 0..3 the linear velocity of the tool point, rows 3..6 the
    /// angular velocity of the tool frame, both in the base frame.
    pub fn jacobian_geo(&self, q: &Vector6<f64>) -> Matrix6<f64> {
        Self::jacobian_geo_of(&self.joint_frames(q))
    }

    /// Time derivative J̇_geo(q, q̇) of [`jacobian_geo`](Self::jacobian_geo).
    pub fn jacobian_geo_dot(&self, q: &Vector6<f64>, qd: &Vector6<f64>) -> Matrix6<f64> {
        Self::jacobian_geo_dot_of(&self.joint_frames(q), qd)
    }

    /// J̇_geo·q̇: the tool's (linear, angular) acceleration at q̈ = 0.
    pub fn jdot_geo_qdot(&self, q: &Vector6<f64>, qd: &Vector6<f64>) -> Vector6<f64> {
        self.jacobian_geo_dot(q, qd) * qd
    }

    /// Analytic Jacobian for x = (r, Cardan X-Y-Z angles): J_x = blockdiag(I, T(φ)⁻¹)·J_geo.
    pub fn jacobian_x(&self, q: &Vector6<f64>) -> Result<Matrix6<f64>, SerialError> {
        Self::jacobian_x_of(&self.joint_frames(q))
    }

    /// [`jacobian_x`](Self::jacobian_x) from precomputed frames.
    pub fn jacobian_x_of(f: &JointFrames) -> Result<Matrix6<f64>, SerialError> {
        let t_inv = cardan_rate_matrix_inv(&matrix_to_cardan_xyz(&f.rot_tool))?;
        let mut j = Self::jacobian_geo_of(f);
        let jw = t_inv * j.fixed_view::<3, 6>(3, 0);
        j.fixed_view_mut::<3, 6>(3, 0).copy_from(&jw);
        Ok(j)
    }

    /// J_x and its derivative J̇_x = dJ_x/dt along `qd`, closed form: the linear rows are
    /// J̇_v; with J_x,ω = T⁻¹J_ω and d(T⁻¹)/dt = −T⁻¹ṪT⁻¹ the angular rows are
    /// T⁻¹·(J̇_ω − Ṫ(φ, φ̇)·J_x,ω), φ̇ = J_x,ω·q̇. Along the self-motion q̇ = J_x⁻¹e6 (φ̇ = e6, and
    /// Ṫ depends on φ̇x, φ̇y only) this is ∂J_x/∂φz with Ṫ = 0: the analytic gradient of
    /// cond(J_x) along the redundancy.
    pub fn jacobian_x_and_dot(
        &self,
        q: &Vector6<f64>,
        qd: &Vector6<f64>,
    ) -> Result<(Matrix6<f64>, Matrix6<f64>), SerialError> {
        let f = self.joint_frames(q);
        Ok((Self::jacobian_x_of(&f)?, Self::jacobian_x_dot_of(&f, qd)?))
    }

    /// J̇_x alone along `qd` from precomputed frames (the second matrix of
    /// [`jacobian_x_and_dot`](Self::jacobian_x_and_dot)).
    pub fn jacobian_x_dot_of(
        f: &JointFrames,
        qd: &Vector6<f64>,
    ) -> Result<Matrix6<f64>, SerialError> {
        let phi = matrix_to_cardan_xyz(&f.rot_tool);
        let t_inv = cardan_rate_matrix_inv(&phi)?;
        let j_w = Matrix3x6::from_columns(&f.axis);
        let jw = t_inv * j_w;
        let mut jd = Self::jacobian_geo_dot_of(f, qd);
        let phid = jw * qd;
        let td = cardan_rate_matrix_dot(&phi, &phid);
        let jwd = t_inv * (jd.fixed_view::<3, 6>(3, 0) - td * jw);
        jd.fixed_view_mut::<3, 6>(3, 0).copy_from(&jwd);
        Ok(jd)
    }

    /// J̇_x·q̇ in closed form: the linear part of J̇_geo·q̇, and for the angles
    /// d/dt(T⁻¹ω) = T⁻¹·(ω̇ − Ṫ(φ, φ̇)·φ̇) with φ̇ = T⁻¹ω and ω̇ = J̇_ω·q̇ (at q̈ = 0).
    pub fn jdot_x_qdot(
        &self,
        q: &Vector6<f64>,
        qd: &Vector6<f64>,
    ) -> Result<Vector6<f64>, SerialError> {
        Self::jdot_x_qdot_of(&self.joint_frames(q), qd)
    }

    /// [`jdot_x_qdot`](Self::jdot_x_qdot) from precomputed frames.
    pub fn jdot_x_qdot_of(f: &JointFrames, qd: &Vector6<f64>) -> Result<Vector6<f64>, SerialError> {
        let phi = matrix_to_cardan_xyz(&f.rot_tool);
        let t_inv = cardan_rate_matrix_inv(&phi)?;
        let j = Self::jacobian_geo_of(f);
        let a = Self::jacobian_geo_dot_of(f, qd) * qd;
        let w = j.fixed_view::<3, 6>(3, 0) * qd;
        let phid = t_inv * w;
        let wd = a.fixed_rows::<3>(3).into_owned();
        let phidd = t_inv * (wd - cardan_rate_matrix_dot(&phi, &phid) * phid);
        Ok(Vector6::new(a.x, a.y, a.z, phidd.x, phidd.y, phidd.z))
    }

    /// Full residual Φ(q, x) (paper eq. 2): (r_E(q) − r_x, θz, θy, θx) with θ the Z-Y-X angles
    /// of R(x)ᵀ·R_E(q), R(x) = Rx(φx)·Ry(φy)·Rz(φz).
    pub fn phi(&self, q: &Vector6<f64>, x: &Vector6<f64>) -> Vector6<f64> {
        Self::phi_of(&self.joint_frames(q), x)
    }

    /// [`phi`](Self::phi) from precomputed frames.
    pub fn phi_of(f: &JointFrames, x: &Vector6<f64>) -> Vector6<f64> {
        Self::phi_at(f, x, &cardan_xyz_to_matrix(&Vector3::new(x[3], x[4], x[5]))).0
    }

    /// Reduced residual Ψ(q, y) (paper eq. 3–4): (r_E(q) − r_y, θy, θx) with θ the Z-Y-X angles
    /// of R(y)ᵀ·R_E(q), R(y) = Rx(φx)·Ry(φy). It does not depend on φz.
    pub fn psi(&self, q: &Vector6<f64>, y: &Vector5<f64>) -> Vector5<f64> {
        Self::psi_of(&self.joint_frames(q), y)
    }

    /// [`psi`](Self::psi) from precomputed frames.
    pub fn psi_of(f: &JointFrames, y: &Vector5<f64>) -> Vector5<f64> {
        let x = Vector6::new(y[0], y[1], y[2], y[3], y[4], 0.0);
        let f = Self::phi_of(f, &x);
        Vector5::new(f[0], f[1], f[2], f[4], f[5])
    }

    /// [`psi_q`](Self::psi_q) from precomputed frames.
    pub fn psi_q_of(f: &JointFrames, y: &Vector5<f64>) -> Result<Matrix5x6<f64>, SerialError> {
        let x = Vector6::new(y[0], y[1], y[2], y[3], y[4], 0.0);
        Ok(drop_row_3(&Self::phi_q_of(f, &x)?))
    }

    /// [`psi_y`](Self::psi_y) from precomputed frames.
    pub fn psi_y_of(f: &JointFrames, y: &Vector5<f64>) -> Result<Matrix5<f64>, SerialError> {
        let x = Vector6::new(y[0], y[1], y[2], y[3], y[4], 0.0);
        Ok(drop_row_3(&Self::phi_x_of(f, &x)?)
            .fixed_view::<5, 5>(0, 0)
            .into_owned())
    }

    /// ([`psi_q_dot`](Self::psi_q_dot), [`psi_y_dot`](Self::psi_y_dot)) from precomputed frames,
    /// in one pass.
    pub fn psi_dots_of(
        f: &JointFrames,
        qd: &Vector6<f64>,
        y: &Vector5<f64>,
        yd: &Vector5<f64>,
    ) -> Result<(Matrix5x6<f64>, Matrix5<f64>), SerialError> {
        let (x, xd) = y_to_x(y, yd);
        let (dq, dx) = Self::phi_dots_of(f, qd, &x, &xd)?;
        Ok((
            drop_row_3(&dq),
            drop_row_3(&dx).fixed_view::<5, 5>(0, 0).into_owned(),
        ))
    }

    /// ∂Φ/∂q (6 × 6).
    pub fn phi_q(&self, q: &Vector6<f64>, x: &Vector6<f64>) -> Result<Matrix6<f64>, SerialError> {
        Self::phi_q_of(&self.joint_frames(q), x)
    }

    /// [`phi_q`](Self::phi_q) from precomputed frames.
    pub fn phi_q_of(f: &JointFrames, x: &Vector6<f64>) -> Result<Matrix6<f64>, SerialError> {
        let r_d = cardan_xyz_to_matrix(&Vector3::new(x[3], x[4], x[5]));
        let (_, theta) = Self::phi_at(f, x, &r_d);
        Self::phi_q_at(f, &r_d, &theta)
    }

    /// [`phi_of`](Self::phi_of) with the desired rotation R(x) = `r_d` already formed (the IK's
    /// iterates share one), and the residual's angles θ ([`phi_q_at`](Self::phi_q_at) goes on
    /// from them): the same values, bit for bit.
    pub(crate) fn phi_at(
        f: &JointFrames,
        x: &Vector6<f64>,
        r_d: &Matrix3<f64>,
    ) -> (Vector6<f64>, Vector3<f64>) {
        let (r_e, p_e) = (f.rot_tool, f.pos_tool_m);
        let th = matrix_to_zyx(&(r_d.transpose() * r_e));
        (
            Vector6::new(p_e.x - x[0], p_e.y - x[1], p_e.z - x[2], th.x, th.y, th.z),
            th,
        )
    }

    /// [`phi_q_of`](Self::phi_q_of) from `r_d` and the residual's angles θ of
    /// [`phi_at`](Self::phi_at) at the same frames: the same values, bit for bit.
    pub(crate) fn phi_q_at(
        f: &JointFrames,
        r_d: &Matrix3<f64>,
        theta: &Vector3<f64>,
    ) -> Result<Matrix6<f64>, SerialError> {
        let a = zyx_rate_matrix_inv(theta)? * r_d.transpose();
        let mut out = Self::jacobian_geo_of(f);
        // ∂θ/∂q = T_zyx⁻¹·R_dᵀ·J_ω.
        let rot = a * out.fixed_view::<3, 6>(3, 0).into_owned();
        out.fixed_view_mut::<3, 6>(3, 0).copy_from(&rot);
        Ok(out)
    }

    /// ∂Φ/∂x (6 × 6): −I for the translation, −T_zyx(θ)⁻¹·R(x)ᵀ·T(φ) for the angles.
    pub fn phi_x(&self, q: &Vector6<f64>, x: &Vector6<f64>) -> Result<Matrix6<f64>, SerialError> {
        Self::phi_x_of(&self.joint_frames(q), x)
    }

    /// [`phi_x`](Self::phi_x) from precomputed frames.
    pub fn phi_x_of(f: &JointFrames, x: &Vector6<f64>) -> Result<Matrix6<f64>, SerialError> {
        let rr = RotResidual::new(&f.rot_tool, &Vector3::new(x[3], x[4], x[5]))?;
        let mut out = Matrix6::zeros();
        out.fixed_view_mut::<3, 3>(0, 0).fill_diagonal(-1.0);
        out.fixed_view_mut::<3, 3>(3, 3).copy_from(&rr.d_phi());
        Ok(out)
    }

    /// ∂Ψ/∂q (5 × 6).
    pub fn psi_q(&self, q: &Vector6<f64>, y: &Vector5<f64>) -> Result<Matrix5x6<f64>, SerialError> {
        Self::psi_q_of(&self.joint_frames(q), y)
    }

    /// ∂Ψ/∂y (5 × 5): −I for the translation, the (θy, θx) rows of −T_zyx⁻¹·R(y)ᵀ·T(φ)'s φx, φy
    /// columns for the angles.
    pub fn psi_y(&self, q: &Vector6<f64>, y: &Vector5<f64>) -> Result<Matrix5<f64>, SerialError> {
        Self::psi_y_of(&self.joint_frames(q), y)
    }

    /// d/dt ∂Φ/∂q along (q̇, ẋ).
    pub fn phi_q_dot(
        &self,
        q: &Vector6<f64>,
        qd: &Vector6<f64>,
        x: &Vector6<f64>,
        xd: &Vector6<f64>,
    ) -> Result<Matrix6<f64>, SerialError> {
        Ok(self.phi_dots(q, qd, x, xd)?.0)
    }

    /// d/dt ∂Φ/∂x along (q̇, ẋ).
    pub fn phi_x_dot(
        &self,
        q: &Vector6<f64>,
        qd: &Vector6<f64>,
        x: &Vector6<f64>,
        xd: &Vector6<f64>,
    ) -> Result<Matrix6<f64>, SerialError> {
        Ok(self.phi_dots(q, qd, x, xd)?.1)
    }

    /// d/dt ∂Ψ/∂q along (q̇, ẏ) (5 × 6).
    pub fn psi_q_dot(
        &self,
        q: &Vector6<f64>,
        qd: &Vector6<f64>,
        y: &Vector5<f64>,
        yd: &Vector5<f64>,
    ) -> Result<Matrix5x6<f64>, SerialError> {
        Ok(Self::psi_dots_of(&self.joint_frames(q), qd, y, yd)?.0)
    }

    /// d/dt ∂Ψ/∂y along (q̇, ẏ) (5 × 5).
    pub fn psi_y_dot(
        &self,
        q: &Vector6<f64>,
        qd: &Vector6<f64>,
        y: &Vector5<f64>,
        yd: &Vector5<f64>,
    ) -> Result<Matrix5<f64>, SerialError> {
        Ok(Self::psi_dots_of(&self.joint_frames(q), qd, y, yd)?.1)
    }

    /// (d/dt Φ_q, d/dt Φ_x).
    fn phi_dots(
        &self,
        q: &Vector6<f64>,
        qd: &Vector6<f64>,
        x: &Vector6<f64>,
        xd: &Vector6<f64>,
    ) -> Result<(Matrix6<f64>, Matrix6<f64>), SerialError> {
        Self::phi_dots_of(&self.joint_frames(q), qd, x, xd)
    }

    /// `phi_dots` from precomputed frames.
    fn phi_dots_of(
        f: &JointFrames,
        qd: &Vector6<f64>,
        x: &Vector6<f64>,
        xd: &Vector6<f64>,
    ) -> Result<(Matrix6<f64>, Matrix6<f64>), SerialError> {
        let phi_d = Vector3::new(x[3], x[4], x[5]);
        let phid_d = Vector3::new(xd[3], xd[4], xd[5]);
        let rr = RotResidual::new(&f.rot_tool, &phi_d)?;
        let j = Self::jacobian_geo_of(f);
        let mut jd = Self::jacobian_geo_dot_of(f, qd);
        let j_w = j.fixed_view::<3, 6>(3, 0).into_owned();
        let jd_w = jd.fixed_view::<3, 6>(3, 0).into_owned();
        let (dq_dot, dphi_dot) = rr.d_dot(&j_w, &jd_w, qd, &phi_d, &phid_d);
        jd.fixed_view_mut::<3, 6>(3, 0).copy_from(&dq_dot);
        let mut dx = Matrix6::zeros();
        dx.fixed_view_mut::<3, 3>(3, 3).copy_from(&dphi_dot);
        Ok((jd, dx))
    }
}

/// Task coordinates (and rates) as operational coordinates with φz = 0 (and φ̇z = 0).
#[inline]
fn y_to_x(y: &Vector5<f64>, yd: &Vector5<f64>) -> (Vector6<f64>, Vector6<f64>) {
    (
        Vector6::new(y[0], y[1], y[2], y[3], y[4], 0.0),
        Vector6::new(yd[0], yd[1], yd[2], yd[3], yd[4], 0.0),
    )
}

/// Drop row 3 (the θz row) of a 6 × 6 matrix: Φ-derivative → Ψ-derivative.
#[inline]
fn drop_row_3(m: &Matrix6<f64>) -> Matrix5x6<f64> {
    let mut out = Matrix5x6::zeros();
    out.fixed_view_mut::<3, 6>(0, 0)
        .copy_from(&m.fixed_view::<3, 6>(0, 0));
    out.fixed_view_mut::<2, 6>(3, 0)
        .copy_from(&m.fixed_view::<2, 6>(4, 0));
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rotation::{rot_x, rot_y, rot_z, wrap_angle};
    use core::f64::consts::{FRAC_PI_2, PI};
    use nalgebra::{SMatrix, SVector};

    type Res = Result<(), SerialError>;

    /// SplitMix64: a deterministic generator, so every failure is reproducible.
    struct Rng(u64);

    impl Rng {
        fn next_u64(&mut self) -> u64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        }
        /// Uniform in [lo, hi).
        fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
            lo + (hi - lo) * ((self.next_u64() >> 11) as f64 / (1u64 << 53) as f64)
        }
        fn vec<const N: usize>(&mut self, lo: f64, hi: f64) -> SVector<f64, N> {
            SVector::<f64, N>::from_fn(|_, _| self.uniform(lo, hi))
        }
        fn iso(&mut self) -> Isometry3<f64> {
            let t = self.vec::<3>(-0.5, 0.5);
            let r = self.vec::<3>(-PI, PI);
            Isometry3::new(t, r)
        }
    }

    const N_SAMPLES: usize = 150;

    /// An arbitrary general joint chain: random origins, unit axes, flange, base, tool, offsets.
    fn random_chain_model(rng: &mut Rng) -> SerialModel {
        let mut m = SerialModel::ur5();
        let mut c = JointChain {
            origin_rot: [Matrix3::identity(); N_JOINTS],
            origin_pos_m: [Vector3::zeros(); N_JOINTS],
            axis: [Vector3::z(); N_JOINTS],
            tip_rot: Matrix3::identity(),
            tip_pos_m: Vector3::zeros(),
        };
        for i in 0..N_JOINTS {
            let (r, p) = iso_parts(&rng.iso());
            c.origin_rot[i] = r;
            c.origin_pos_m[i] = p;
            c.axis[i] = rng.vec::<3>(-1.0, 1.0).normalize();
        }
        (c.tip_rot, c.tip_pos_m) = iso_parts(&rng.iso());
        m.a_m = [0.0; N_JOINTS];
        m.alpha_rad = [0.0; N_JOINTS];
        m.d_m = [0.0; N_JOINTS];
        m.theta_offset_rad = [0.3, 0.0, -0.2, 0.1, 0.0, 0.5];
        m.base = rng.iso();
        m.tool = rng.iso();
        m.chain = Some(c);
        m
    }

    /// The same arm as a DH model, written as a general joint chain (DH arrays zeroed).
    fn chain_of_dh(m: &SerialModel) -> SerialModel {
        let (a, al, d) = (m.a_m, m.alpha_rad, m.d_m);
        let mut c = JointChain {
            origin_rot: [Matrix3::identity(); N_JOINTS],
            origin_pos_m: [Vector3::zeros(); N_JOINTS],
            axis: [Vector3::z(); N_JOINTS],
            tip_rot: Matrix3::identity(),
            tip_pos_m: Vector3::zeros(),
        };
        match m.convention {
            // Π Rz(θi)·[Tz(di)·Tx(ai)·Rx(αi)]: joint i's origin is link i−1's bracket.
            DhConvention::Standard => {
                for i in 1..N_JOINTS {
                    c.origin_pos_m[i] = Vector3::new(a[i - 1], 0.0, d[i - 1]);
                    c.origin_rot[i] = rot_x(al[i - 1]);
                }
                c.tip_pos_m = Vector3::new(a[5], 0.0, d[5]);
                c.tip_rot = rot_x(al[5]);
            }
            // Π [Rx(αi)·Tx(ai)]·Rz(θi)·Tz(di): origin i = Tz(d_{i−1})·Rx(αi)·Tx(ai).
            DhConvention::Modified => {
                for i in 0..N_JOINTS {
                    let d_prev = if i == 0 { 0.0 } else { d[i - 1] };
                    c.origin_pos_m[i] = Vector3::new(a[i], 0.0, d_prev);
                    c.origin_rot[i] = rot_x(al[i]);
                }
                c.tip_pos_m = Vector3::new(0.0, 0.0, d[5]);
            }
        }
        let mut out = *m;
        out.a_m = [0.0; N_JOINTS];
        out.alpha_rad = [0.0; N_JOINTS];
        out.d_m = [0.0; N_JOINTS];
        out.chain = Some(c);
        out
    }

    #[test]
    fn joint_chain_of_a_dh_table_is_the_same_arm() {
        let mut rng = Rng(13);
        let models = test_models();
        let mut n_dh = 0;
        for dh in models.iter().filter(|m| m.chain.is_none()) {
            let gen = chain_of_dh(dh);
            for _ in 0..N_SAMPLES {
                let q = rng.vec::<6>(-PI, PI);
                let (ra, pa) = dh.fk_rot_pos(&q);
                let (rb, pb) = gen.fk_rot_pos(&q);
                assert_close(&rb, &ra, 1e-13, "rotation");
                assert_close(&pb, &pa, 1e-13, "position");
                assert_close(&gen.jacobian_geo(&q), &dh.jacobian_geo(&q), 1e-13, "J_geo");
                let qd = rng.vec::<6>(-3.0, 3.0);
                assert_close(
                    &gen.jacobian_geo_dot(&q, &qd),
                    &dh.jacobian_geo_dot(&q, &qd),
                    1e-12,
                    "J_geo dot",
                );
            }
            n_dh += 1;
        }
        assert_eq!(n_dh, 3, "both DH conventions are covered");
    }

    /// UR5, UR5 with base, tool and joint offsets, an arbitrary modified-DH arm, and an
    /// arbitrary general joint chain.
    fn test_models() -> [SerialModel; 4] {
        let mut rng = Rng(7);
        let ur5 = SerialModel::ur5();
        let mut ur5_bt = ur5;
        ur5_bt.base = rng.iso();
        ur5_bt.tool = rng.iso();
        ur5_bt.theta_offset_rad = [0.1, -0.2, 0.3, -0.4, 0.5, -0.6];
        let mdh = SerialModel {
            convention: DhConvention::Modified,
            a_m: [0.0, 0.15, 0.6, 0.12, -0.05, 0.03],
            alpha_rad: [0.0, -FRAC_PI_2, 0.2, -FRAC_PI_2, FRAC_PI_2, -1.1],
            d_m: [0.4, 0.05, -0.02, 0.55, 0.0, 0.1],
            theta_offset_rad: [0.0, -FRAC_PI_2, 0.3, 0.0, 0.2, 0.0],
            base: rng.iso(),
            tool: rng.iso(),
            limits: ur5.limits,
            chain: None,
        };
        let general = random_chain_model(&mut rng);
        [ur5, ur5_bt, mdh, general]
    }

    /// Central difference of a matrix-valued function of one scalar at 0.
    fn fd<const R: usize, const C: usize>(
        f: impl Fn(f64) -> SMatrix<f64, R, C>,
    ) -> SMatrix<f64, R, C> {
        let h = 1e-6;
        (f(h) - f(-h)) / (2.0 * h)
    }

    /// Central difference of a vector function whose rows in `angle_rows` are angles that may wrap.
    fn fd_wrapped<const R: usize>(
        f: impl Fn(f64) -> SVector<f64, R>,
        angle_rows: core::ops::Range<usize>,
    ) -> SVector<f64, R> {
        let h = 1e-6;
        let mut d = f(h) - f(-h);
        for i in angle_rows {
            d[i] = wrap_angle(d[i]);
        }
        d / (2.0 * h)
    }

    /// Base-frame angular velocity from Ṙ·Rᵀ.
    fn vee(rd: &Matrix3<f64>, r: &Matrix3<f64>) -> Vector3<f64> {
        let w = rd * r.transpose();
        Vector3::new(w[(2, 1)], w[(0, 2)], w[(1, 0)])
    }

    fn assert_close<const R: usize, const C: usize>(
        a: &SMatrix<f64, R, C>,
        b: &SMatrix<f64, R, C>,
        tol: f64,
        what: &str,
    ) {
        let err = (a - b).abs().max();
        let scale = 1.0 + b.abs().max();
        assert!(
            err <= tol * scale,
            "{what}: max error {err:e} (scale {scale:e})\n got {a}\n want {b}"
        );
    }

    const TOL_FD: f64 = 1e-7;

    fn task_of(x: &Vector6<f64>) -> Vector5<f64> {
        Vector5::new(x[0], x[1], x[2], x[3], x[4])
    }

    #[test]
    fn ur5_zero_pose_matches_closed_form() {
        let m = SerialModel::ur5();
        let (r, p) = m.fk_rot_pos(&Vector6::zeros());
        // At q = 0: r = (a2 + a3, −(d4 + d6), d1 − d5) and R = Rx(α1)·Rx(α4)·Rx(α5) = Rx(π/2),
        // i.e. the flange z axis points along −y of the base.
        let p_want = Vector3::new(-0.81725, -0.19145, 0.089159 - 0.09465);
        assert_close(&p, &p_want, 1e-15, "position");
        let r_want = Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0);
        assert_close(&r, &r_want, 1e-15, "rotation");
        let iso = m.fk(&Vector6::zeros());
        assert_close(&iso.translation.vector, &p_want, 1e-15, "fk translation");
        assert_close(
            &iso.rotation.to_rotation_matrix().into_inner(),
            &r_want,
            1e-15,
            "fk rotation",
        );
    }

    #[test]
    fn modified_dh_form_of_ur5_is_the_same_arm() {
        // Π Rz Tz Tx Rx regroups into Rz Tz · Π (Tx Rx Rz Tz) · Tx Rx: shift a, α by one joint
        // and move the last Tx(a6)·Rx(α6) into the tool.
        let mut rng = Rng(11);
        for sd in test_models()
            .iter()
            .filter(|m| m.chain.is_none() && m.convention == DhConvention::Standard)
        {
            let mut md = *sd;
            md.convention = DhConvention::Modified;
            md.a_m = [0.0, sd.a_m[0], sd.a_m[1], sd.a_m[2], sd.a_m[3], sd.a_m[4]];
            md.alpha_rad = [
                0.0,
                sd.alpha_rad[0],
                sd.alpha_rad[1],
                sd.alpha_rad[2],
                sd.alpha_rad[3],
                sd.alpha_rad[4],
            ];
            let last = Isometry3::new(Vector3::new(sd.a_m[5], 0.0, 0.0), Vector3::zeros())
                * Isometry3::new(Vector3::zeros(), Vector3::new(sd.alpha_rad[5], 0.0, 0.0));
            md.tool = last * sd.tool;
            for _ in 0..N_SAMPLES {
                let q = rng.vec::<6>(-PI, PI);
                let (ra, pa) = sd.fk_rot_pos(&q);
                let (rb, pb) = md.fk_rot_pos(&q);
                assert_close(&ra, &rb, 1e-13, "rotation");
                assert_close(&pa, &pb, 1e-13, "position");
                assert_close(&sd.jacobian_geo(&q), &md.jacobian_geo(&q), 1e-13, "J_geo");
            }
        }
    }

    #[test]
    fn base_and_tool_compose_around_the_chain() {
        let mut rng = Rng(12);
        let bare = SerialModel::ur5();
        let mut placed = bare;
        placed.base = rng.iso();
        placed.tool = rng.iso();
        for _ in 0..N_SAMPLES {
            let q = rng.vec::<6>(-PI, PI);
            let want = placed.base * bare.fk(&q) * placed.tool;
            let got = placed.fk(&q);
            assert_close(&got.to_homogeneous(), &want.to_homogeneous(), 1e-13, "pose");
        }
    }

    #[test]
    fn jacobian_geo_matches_finite_differences() {
        let mut rng = Rng(1);
        for m in test_models() {
            for _ in 0..N_SAMPLES {
                let q = rng.vec::<6>(-PI, PI);
                let j = m.jacobian_geo(&q);
                let (r0, _) = m.fk_rot_pos(&q);
                let mut j_fd = Matrix6::zeros();
                for i in 0..N_JOINTS {
                    let e = Vector6::ith(i, 1.0);
                    let v = fd(|t| m.fk_rot_pos(&(q + e * t)).1);
                    let w = vee(&fd(|t| m.fk_rot_pos(&(q + e * t)).0), &r0);
                    j_fd.fixed_view_mut::<3, 1>(0, i).copy_from(&v);
                    j_fd.fixed_view_mut::<3, 1>(3, i).copy_from(&w);
                }
                assert_close(&j, &j_fd, TOL_FD, "J_geo");
            }
        }
    }

    #[test]
    fn jacobian_geo_dot_matches_finite_differences() {
        let mut rng = Rng(2);
        for m in test_models() {
            for _ in 0..N_SAMPLES {
                let q = rng.vec::<6>(-PI, PI);
                let qd = rng.vec::<6>(-3.0, 3.0);
                let jd_fd = fd(|t| m.jacobian_geo(&(q + qd * t)));
                assert_close(&m.jacobian_geo_dot(&q, &qd), &jd_fd, TOL_FD, "J_geo dot");
                assert_close(
                    &m.jdot_geo_qdot(&q, &qd),
                    &(jd_fd * qd),
                    TOL_FD,
                    "J_geo dot qd",
                );
            }
        }
    }

    #[test]
    fn jacobian_x_matches_finite_differences_of_cardan_pose() -> Res {
        let mut rng = Rng(3);
        let mut checked = 0;
        for m in test_models() {
            for _ in 0..N_SAMPLES {
                let q = rng.vec::<6>(-PI, PI);
                if m.fk_x(&q)[4].cos() < 0.05 {
                    continue; // near gimbal lock the FD itself is meaningless
                }
                let mut j_fd = Matrix6::zeros();
                for i in 0..N_JOINTS {
                    let e = Vector6::ith(i, 1.0);
                    let col = fd_wrapped(|t| m.fk_x(&(q + e * t)), 3..6);
                    j_fd.set_column(i, &col);
                }
                assert_close(&m.jacobian_x(&q)?, &j_fd, TOL_FD, "J_x");
                checked += 1;
            }
        }
        assert!(
            checked > 2 * N_SAMPLES,
            "too few samples checked: {checked}"
        );
        Ok(())
    }

    #[test]
    fn jdot_x_qdot_matches_finite_differences() -> Res {
        let mut rng = Rng(4);
        for m in test_models() {
            for _ in 0..N_SAMPLES {
                let q = rng.vec::<6>(-PI, PI);
                if m.fk_x(&q)[4].cos() < 0.05 {
                    continue;
                }
                let qd = rng.vec::<6>(-3.0, 3.0);
                let jxd_fd = fd(|t| {
                    m.jacobian_x(&(q + qd * t))
                        .unwrap_or_else(|_| Matrix6::zeros())
                });
                assert_close(
                    &m.jdot_x_qdot(&q, &qd)?,
                    &(jxd_fd * qd),
                    TOL_FD,
                    "J_x dot qd",
                );
            }
        }
        Ok(())
    }

    #[test]
    fn jacobian_x_dot_matches_finite_differences() -> Res {
        let mut rng = Rng(44);
        for m in test_models() {
            for _ in 0..N_SAMPLES {
                let q = rng.vec::<6>(-PI, PI);
                if m.fk_x(&q)[4].cos() < 0.05 {
                    continue;
                }
                let qd = rng.vec::<6>(-3.0, 3.0);
                let jxd_fd = fd(|t| {
                    m.jacobian_x(&(q + qd * t))
                        .unwrap_or_else(|_| Matrix6::zeros())
                });
                let (j, jd) = m.jacobian_x_and_dot(&q, &qd)?;
                assert_close(&j, &m.jacobian_x(&q)?, 0.0, "J_x");
                assert_close(&jd, &jxd_fd, TOL_FD, "J_x dot");
            }
        }
        Ok(())
    }

    /// A desired pose near the actual one (so the residual is far from its own gimbal lock).
    fn x_near(m: &SerialModel, q: &Vector6<f64>, rng: &mut Rng) -> Vector6<f64> {
        let mut x = m.fk_x(q) + rng.vec::<6>(-0.4, 0.4);
        x[5] = rng.uniform(-PI, PI);
        x
    }

    #[test]
    fn phi_and_psi_jacobians_match_finite_differences() -> Res {
        let mut rng = Rng(5);
        for m in test_models() {
            for _ in 0..N_SAMPLES {
                let q = rng.vec::<6>(-PI, PI);
                let x = x_near(&m, &q, &mut rng);
                let y = task_of(&x);
                let mut phi_q_fd = Matrix6::zeros();
                let mut psi_q_fd = Matrix5x6::zeros();
                for i in 0..N_JOINTS {
                    let e = Vector6::ith(i, 1.0);
                    phi_q_fd.set_column(i, &fd_wrapped(|t| m.phi(&(q + e * t), &x), 3..6));
                    psi_q_fd.set_column(i, &fd_wrapped(|t| m.psi(&(q + e * t), &y), 3..5));
                }
                let mut phi_x_fd = Matrix6::zeros();
                for i in 0..6 {
                    let e = Vector6::ith(i, 1.0);
                    phi_x_fd.set_column(i, &fd_wrapped(|t| m.phi(&q, &(x + e * t)), 3..6));
                }
                let mut psi_y_fd = Matrix5::zeros();
                for i in 0..5 {
                    let e = Vector5::ith(i, 1.0);
                    psi_y_fd.set_column(i, &fd_wrapped(|t| m.psi(&q, &(y + e * t)), 3..5));
                }
                assert_close(&m.phi_q(&q, &x)?, &phi_q_fd, TOL_FD, "Phi_q");
                assert_close(&m.phi_x(&q, &x)?, &phi_x_fd, TOL_FD, "Phi_x");
                assert_close(&m.psi_q(&q, &y)?, &psi_q_fd, TOL_FD, "Psi_q");
                assert_close(&m.psi_y(&q, &y)?, &psi_y_fd, TOL_FD, "Psi_y");
            }
        }
        Ok(())
    }

    #[test]
    fn residual_time_derivatives_match_finite_differences() -> Res {
        let mut rng = Rng(6);
        let zero6 = |_| Matrix6::zeros();
        let zero5x6 = |_| Matrix5x6::zeros();
        let zero5 = |_| Matrix5::zeros();
        for m in test_models() {
            for _ in 0..N_SAMPLES {
                let q = rng.vec::<6>(-PI, PI);
                let qd = rng.vec::<6>(-3.0, 3.0);
                let x = x_near(&m, &q, &mut rng);
                let xd = rng.vec::<6>(-2.0, 2.0);
                let (y, yd) = (task_of(&x), task_of(&xd));
                let f_phi_q = fd(|t| m.phi_q(&(q + qd * t), &(x + xd * t)).unwrap_or_else(zero6));
                let f_phi_x = fd(|t| m.phi_x(&(q + qd * t), &(x + xd * t)).unwrap_or_else(zero6));
                let f_psi_q = fd(|t| {
                    m.psi_q(&(q + qd * t), &(y + yd * t))
                        .unwrap_or_else(zero5x6)
                });
                let f_psi_y = fd(|t| m.psi_y(&(q + qd * t), &(y + yd * t)).unwrap_or_else(zero5));
                assert_close(
                    &m.phi_q_dot(&q, &qd, &x, &xd)?,
                    &f_phi_q,
                    TOL_FD,
                    "Phi_q dot",
                );
                assert_close(
                    &m.phi_x_dot(&q, &qd, &x, &xd)?,
                    &f_phi_x,
                    TOL_FD,
                    "Phi_x dot",
                );
                assert_close(
                    &m.psi_q_dot(&q, &qd, &y, &yd)?,
                    &f_psi_q,
                    TOL_FD,
                    "Psi_q dot",
                );
                assert_close(
                    &m.psi_y_dot(&q, &qd, &y, &yd)?,
                    &f_psi_y,
                    TOL_FD,
                    "Psi_y dot",
                );
            }
        }
        Ok(())
    }

    #[test]
    fn psi_does_not_depend_on_desired_phi_z() {
        let mut rng = Rng(8);
        for m in test_models() {
            for _ in 0..N_SAMPLES {
                let q = rng.vec::<6>(-PI, PI);
                let mut x = x_near(&m, &q, &mut rng);
                let psi = m.psi(&q, &task_of(&x));
                x[5] = 0.0;
                let theta_z0 = m.phi(&q, &x)[3];
                for _ in 0..4 {
                    x[5] = rng.uniform(-PI, PI);
                    let phi = m.phi(&q, &x);
                    let as_psi = Vector5::new(phi[0], phi[1], phi[2], phi[4], phi[5]);
                    assert_close(&as_psi, &psi, 1e-12, "Psi vs Phi rows");
                    // The dropped row is φz,actual − φz,desired: it shifts with −φz,desired.
                    assert!(wrap_angle(phi[3] - (theta_z0 - x[5])).abs() < 1e-12);
                }
            }
        }
    }

    #[test]
    fn psi_vanishes_on_the_manifold_and_its_nullspace_is_jx_inverse_e6() -> Res {
        let mut rng = Rng(9);
        let mut checked = 0;
        for m in test_models() {
            for _ in 0..N_SAMPLES {
                let q = rng.vec::<6>(-PI, PI);
                let x = m.fk_x(&q);
                if x[4].cos() < 0.05 {
                    continue;
                }
                let y = task_of(&x);
                assert!(m.psi(&q, &y).norm() < 1e-13, "Psi at its own pose");
                let jx = m.jacobian_x(&q)?;
                let svd = jx.svd(false, false);
                if svd.singular_values.min() < 1e-4 * svd.singular_values.max() {
                    continue; // kinematic singularity: J_x⁻¹ does not exist
                }
                let Some(n) = jx.lu().solve(&Vector6::ith(5, 1.0)) else {
                    continue;
                };
                let psi_q = m.psi_q(&q, &y)?;
                let res = psi_q * n;
                assert!(res.norm() < 1e-10 * n.norm(), "Psi_q·J_x⁻¹e6 = {res}");
                // And the nullspace is exactly one-dimensional: Ψ_q has full row rank 5.
                let sv = psi_q.svd(false, false).singular_values;
                assert!(sv.min() > 1e-6 * sv.max(), "Psi_q rank < 5: {sv}");
                // Any task-consistent motion q̇ = J_x⁻¹(ẏ, φ̇z) keeps Ψ_q q̇ + Ψ_y ẏ = 0.
                let xd = rng.vec::<6>(-1.0, 1.0);
                if let Some(qd) = jx.lu().solve(&xd) {
                    let r = psi_q * qd + m.psi_y(&q, &y)? * task_of(&xd);
                    assert!(
                        r.norm() < 1e-10 * (1.0 + qd.norm()),
                        "Psi_q qd + Psi_y yd = {r}"
                    );
                }
                checked += 1;
            }
        }
        assert!(
            checked > 2 * N_SAMPLES,
            "too few samples checked: {checked}"
        );
        Ok(())
    }

    #[test]
    fn singular_angle_rates_give_errors_not_nan() {
        // Tool chosen so that the UR5 at q = 0 has R_E = Ry(π/2): φy = 90° (Cardan gimbal
        // lock), and with desired angles 0 the residual R_dᵀR_E = Ry(π/2) (θy = 90°).
        let mut m = SerialModel::ur5();
        let q = Vector6::zeros();
        let (r0, _) = m.fk_rot_pos(&q);
        let r_tool = r0.transpose() * rot_y(FRAC_PI_2);
        m.tool = Isometry3::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r_tool)),
        );
        assert_eq!(m.jacobian_x(&q), Err(SerialError::CardanGimbalLock));
        assert_eq!(
            m.jdot_x_qdot(&q, &Vector6::repeat(1.0)),
            Err(SerialError::CardanGimbalLock)
        );
        let y = Vector5::zeros();
        let x = Vector6::zeros();
        assert_eq!(m.psi_q(&q, &y), Err(SerialError::ResidualGimbalLock));
        assert_eq!(m.psi_y(&q, &y), Err(SerialError::ResidualGimbalLock));
        assert_eq!(m.phi_q(&q, &x), Err(SerialError::ResidualGimbalLock));
        let v5 = Vector5::repeat(1.0);
        let v6 = Vector6::repeat(1.0);
        assert_eq!(
            m.psi_q_dot(&q, &v6, &y, &v5),
            Err(SerialError::ResidualGimbalLock)
        );
        assert_eq!(
            m.psi_y_dot(&q, &v6, &y, &v5),
            Err(SerialError::ResidualGimbalLock)
        );
        assert!(m.psi(&q, &y).iter().all(|v| v.is_finite()));
        assert_ne!(
            SerialError::CardanGimbalLock.code(),
            SerialError::ResidualGimbalLock.code()
        );
        // Sanity of the closed-form inverses away from the singularity.
        let phi = Vector3::new(0.4, -1.2, 2.0);
        if let Ok(ti) = cardan_rate_matrix_inv(&phi) {
            assert_close(
                &(cardan_rate_matrix(&phi) * ti),
                &Matrix3::identity(),
                1e-14,
                "T T⁻¹",
            );
        } else {
            panic!("T(φ) regular here");
        }
        let th = Vector3::new(-2.0, 0.7, 1.0);
        let r = rot_z(th.x) * rot_y(th.y) * rot_x(th.z);
        assert_close(&matrix_to_zyx(&r), &th, 1e-14, "zyx");
        if let Ok(ti) = zyx_rate_matrix_inv(&th) {
            let t = crate::rotation::zyx_rate_matrix(&th);
            assert_close(&(t * ti), &Matrix3::identity(), 1e-14, "T_zyx T_zyx⁻¹");
        } else {
            panic!("T_zyx(θ) regular here");
        }
    }
}
