//! Rotations and orientation coordinates: elementary rotations, Cardan (intrinsic X-Y-Z) angles
//! of the pose coordinates x, their rate matrix T(φ) and its time derivative, and the reciprocal
//! (intrinsic Z-Y-X) residual angles used in the reduced constraints Ψ (paper eq. 3–4).
//!
//! Pure functions on fixed-size nalgebra types: no allocation, no I/O, no panics. Angles in rad.

use nalgebra::{Matrix3, Vector3};

/// Elementary rotation about x by `a_rad`.
#[inline]
pub fn rot_x(a_rad: f64) -> Matrix3<f64> {
    let (s, c) = a_rad.sin_cos();
    Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
}

/// Elementary rotation about y by `a_rad`.
#[inline]
pub fn rot_y(a_rad: f64) -> Matrix3<f64> {
    let (s, c) = a_rad.sin_cos();
    Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
}

/// Elementary rotation about z by `a_rad`.
#[inline]
pub fn rot_z(a_rad: f64) -> Matrix3<f64> {
    let (s, c) = a_rad.sin_cos();
    rot_z_sc(s, c)
}

/// Elementary rotation about z by the angle whose sine and cosine are `s` and `c`.
#[inline]
pub fn rot_z_sc(s: f64, c: f64) -> Matrix3<f64> {
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

/// An angle difference wrapped to [−π, π] (rad): `a − 2π·round(a/2π)`, with the arithmetic
/// skipped where |a| < π already (then it would return `a` itself; a −0.0 stays −0.0).
#[inline]
pub fn wrap_pi(a_rad: f64) -> f64 {
    if a_rad.abs() < core::f64::consts::PI {
        return a_rad;
    }
    let t = core::f64::consts::TAU;
    a_rad - t * (a_rad / t).round()
}

/// Rotation about the unit axis `u` by `a_rad` (Rodrigues: `c·I + s·[u]× + (1 − c)·u·uᵀ`). `u`
/// must have unit length; the result is not re-orthonormalised.
#[inline]
pub fn rot_axis(u: &Vector3<f64>, a_rad: f64) -> Matrix3<f64> {
    let (s, c) = a_rad.sin_cos();
    let v = 1.0 - c;
    let (x, y, z) = (u.x, u.y, u.z);
    Matrix3::new(
        c + v * x * x,
        v * x * y - s * z,
        v * x * z + s * y,
        v * x * y + s * z,
        c + v * y * y,
        v * y * z - s * x,
        v * x * z - s * y,
        v * y * z + s * x,
        c + v * z * z,
    )
}

/// Skew-symmetric cross-product matrix: `skew(a) * b == a × b`.
#[inline]
pub fn skew(a: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
}

/// R = Rx(φx)·Ry(φy)·Rz(φz) (paper Sec. 2), angles in rad.
#[inline]
pub fn cardan_xyz_to_matrix(phi_rad: &Vector3<f64>) -> Matrix3<f64> {
    let (sa, ca) = phi_rad.x.sin_cos();
    let (sb, cb) = phi_rad.y.sin_cos();
    let (sc, cc) = phi_rad.z.sin_cos();
    Matrix3::new(
        cb * cc,
        -cb * sc,
        sb,
        ca * sc + sa * sb * cc,
        ca * cc - sa * sb * sc,
        -sa * cb,
        sa * sc - ca * sb * cc,
        sa * cc + ca * sb * sc,
        ca * cb,
    )
}

/// Cardan X-Y-Z angles of a rotation matrix, φy in [−π/2, π/2]. At gimbal lock (φy = ±π/2) the
/// split between φx and φz is arbitrary; callers reject such poses before they get here.
#[inline]
pub fn matrix_to_cardan_xyz(r: &Matrix3<f64>) -> Vector3<f64> {
    let a = (-r[(1, 2)]).atan2(r[(2, 2)]);
    let b = r[(0, 2)].atan2((r[(0, 0)] * r[(0, 0)] + r[(0, 1)] * r[(0, 1)]).sqrt());
    let c = (-r[(0, 1)]).atan2(r[(0, 0)]);
    Vector3::new(a, b, c)
}

/// Cardan-rate matrix T(φ): the base-frame angular velocity ω = T(φ)·φ̇ for R = Rx·Ry·Rz.
/// Columns are e_x, Rx·e_y, Rx·Ry·e_z; det T = cos φy (singular at gimbal lock).
#[inline]
pub fn cardan_rate_matrix(phi_rad: &Vector3<f64>) -> Matrix3<f64> {
    let (sa, ca) = phi_rad.x.sin_cos();
    let (sb, cb) = phi_rad.y.sin_cos();
    Matrix3::new(1.0, 0.0, sb, 0.0, ca, -sa * cb, 0.0, sa, ca * cb)
}

/// Time derivative Ṫ(φ, φ̇) of [`cardan_rate_matrix`].
#[inline]
pub fn cardan_rate_matrix_dot(phi_rad: &Vector3<f64>, phid_rad_s: &Vector3<f64>) -> Matrix3<f64> {
    let (sa, ca) = phi_rad.x.sin_cos();
    let (sb, cb) = phi_rad.y.sin_cos();
    let (ad, bd) = (phid_rad_s.x, phid_rad_s.y);
    Matrix3::new(
        0.0,
        0.0,
        cb * bd,
        0.0,
        -sa * ad,
        -ca * cb * ad + sa * sb * bd,
        0.0,
        ca * ad,
        -sa * cb * ad - ca * sb * bd,
    )
}

/// Intrinsic Z-Y-X angles θ = (θz, θy, θx) with R = Rz(θz)·Ry(θy)·Rx(θx): the convention
/// reciprocal to the Cardan pose angles, used for the rotational residual (paper eq. 4).
#[inline]
pub fn matrix_to_zyx(r: &Matrix3<f64>) -> Vector3<f64> {
    let z = r[(1, 0)].atan2(r[(0, 0)]);
    let y = (-r[(2, 0)]).atan2((r[(2, 1)] * r[(2, 1)] + r[(2, 2)] * r[(2, 2)]).sqrt());
    let x = r[(2, 1)].atan2(r[(2, 2)]);
    Vector3::new(z, y, x)
}

/// Rate matrix of the Z-Y-X angles: ω = T_zyx(θ)·θ̇ with ω expressed in the frame the rotation
/// R = Rz·Ry·Rx is taken in. Columns e_z, Rz·e_y, Rz·Ry·e_x.
#[inline]
pub fn zyx_rate_matrix(theta_rad: &Vector3<f64>) -> Matrix3<f64> {
    let (sz, cz) = theta_rad.x.sin_cos();
    let (sy, cy) = theta_rad.y.sin_cos();
    Matrix3::new(0.0, -sz, cz * cy, 0.0, cz, sz * cy, 1.0, 0.0, -sy)
}

/// Time derivative of [`zyx_rate_matrix`].
#[inline]
pub fn zyx_rate_matrix_dot(theta_rad: &Vector3<f64>, thetad_rad_s: &Vector3<f64>) -> Matrix3<f64> {
    let (sz, cz) = theta_rad.x.sin_cos();
    let (sy, cy) = theta_rad.y.sin_cos();
    let (zd, yd) = (thetad_rad_s.x, thetad_rad_s.y);
    Matrix3::new(
        0.0,
        -cz * zd,
        -sz * cy * zd - cz * sy * yd,
        0.0,
        -sz * zd,
        cz * cy * zd - sz * sy * yd,
        0.0,
        0.0,
        -cy * yd,
    )
}

/// Wrap an angle to (−π, π].
#[inline]
pub fn wrap_angle(a_rad: f64) -> f64 {
    let two_pi = 2.0 * std::f64::consts::PI;
    let mut w = a_rad % two_pi;
    if w > std::f64::consts::PI {
        w -= two_pi;
    } else if w <= -std::f64::consts::PI {
        w += two_pi;
    }
    w
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_pi_is_the_rounding_formula_with_a_shortcut() {
        let t = core::f64::consts::TAU;
        let pi = core::f64::consts::PI;
        let mut a = -20.0;
        while a < 20.0 {
            for v in [
                a,
                pi,
                -pi,
                pi.next_down(),
                (-pi).next_up(),
                3.0 * pi,
                0.0,
                -0.0,
            ] {
                let full = v - t * (v / t).round();
                assert_eq!(wrap_pi(v), full, "{v}");
                assert!(wrap_pi(v) >= -pi && wrap_pi(v) < pi + 1e-15, "{v}");
            }
            a += 0.001_234_567;
        }
        assert!(wrap_pi(f64::NAN).is_nan());
    }

    fn fd_omega(r: impl Fn(f64) -> Matrix3<f64>, t: f64) -> Vector3<f64> {
        // ω from Ṙ·Rᵀ (base frame), central difference.
        let h = 1e-6;
        let rd = (r(t + h) - r(t - h)) / (2.0 * h);
        let w = rd * r(t).transpose();
        Vector3::new(w[(2, 1)], w[(0, 2)], w[(1, 0)])
    }

    #[test]
    fn cardan_matches_elementary_product_and_roundtrips() {
        let phi = Vector3::new(0.3, -0.7, 2.1);
        let r = rot_x(phi.x) * rot_y(phi.y) * rot_z(phi.z);
        assert!((cardan_xyz_to_matrix(&phi) - r).norm() < 1e-15);
        assert!((matrix_to_cardan_xyz(&r) - phi).norm() < 1e-14);
    }

    #[test]
    fn rot_axis_is_the_elementary_rotation_and_nalgebras_axis_angle() {
        for a in [-2.9, -0.3, 0.0, 1.1, 3.0] {
            assert!((rot_axis(&Vector3::x(), a) - rot_x(a)).amax() < 1e-15);
            assert!((rot_axis(&Vector3::y(), a) - rot_y(a)).amax() < 1e-15);
            assert!((rot_axis(&Vector3::z(), a) - rot_z(a)).amax() < 1e-15);
            let u = Vector3::new(0.3, -0.5, 0.8).normalize();
            let na = nalgebra::Rotation3::from_axis_angle(&nalgebra::Unit::new_unchecked(u), a);
            assert!((rot_axis(&u, a) - na.matrix()).amax() < 1e-15);
        }
    }

    #[test]
    fn zyx_roundtrips() {
        let th = Vector3::new(-2.5, 0.4, 1.2);
        let r = rot_z(th.x) * rot_y(th.y) * rot_x(th.z);
        assert!((matrix_to_zyx(&r) - th).norm() < 1e-14);
    }

    #[test]
    fn cardan_rate_matrix_agrees_with_finite_differences() {
        let p0 = Vector3::new(0.5, -0.4, 1.0);
        let pd = Vector3::new(0.3, -1.1, 0.7);
        let w = fd_omega(|t| cardan_xyz_to_matrix(&(p0 + pd * t)), 0.0);
        assert!((cardan_rate_matrix(&p0) * pd - w).norm() < 1e-8);
        let h = 1e-6;
        let tdot_fd =
            (cardan_rate_matrix(&(p0 + pd * h)) - cardan_rate_matrix(&(p0 - pd * h))) / (2.0 * h);
        assert!((cardan_rate_matrix_dot(&p0, &pd) - tdot_fd).norm() < 1e-8);
    }

    #[test]
    fn zyx_rate_matrix_agrees_with_finite_differences() {
        let t0 = Vector3::new(0.5, -0.4, 1.0);
        let td = Vector3::new(0.3, -1.1, 0.7);
        let rot = |t: f64| {
            let th = t0 + td * t;
            rot_z(th.x) * rot_y(th.y) * rot_x(th.z)
        };
        let w = fd_omega(rot, 0.0);
        assert!((zyx_rate_matrix(&t0) * td - w).norm() < 1e-8);
        let h = 1e-6;
        let fd = (zyx_rate_matrix(&(t0 + td * h)) - zyx_rate_matrix(&(t0 - td * h))) / (2.0 * h);
        assert!((zyx_rate_matrix_dot(&t0, &td) - fd).norm() < 1e-8);
    }

    #[test]
    fn wrap() {
        assert!((wrap_angle(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
        assert!((wrap_angle(-0.5) + 0.5).abs() < 1e-15);
    }
}
