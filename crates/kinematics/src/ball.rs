//! A spherical joint read as a **ball joint**: the three chain angles (q4, q5, q6) of a 6-UPS
//! leg's spherical joint are coordinates of one relative rotation, not three pins. This module
//! turns them (and their rates) into the physical quantities the safety layer limits and
//! compares: the joint's relative rotation B, its angular velocity ω and its angular
//! acceleration α, all in the leg frame before the joint (frame 3 of the leg chain, which moves
//! with the leg): B = Rz(q4)·Rx(90°)·Rz(q5)·Rx(90°)·Rz(q6) (the chain's modified-DH
//! α = (0, 90°, 90°)), [ω]× = Ḃ·Bᵀ, α = dω/dt.
//!
//! Why: the three angles are singular at q5 = 0 and π (q4 and q6 defined only up to their sum
//! or difference, their rates growing as 1/|sin q5|, the closed-form IK re-labelling them by π
//! as the joint passes through). ω and α are smooth there and do not depend on the labelling,
//! so a limit on |ω| and |α| and a continuity check on B hold through the singularity where the
//! per-angle ones cannot (issue 13, item 3; docs/faults.md).
//!
//! Pure functions on fixed-size types; may not allocate or panic.

use nalgebra::{Matrix3, Vector3};

use crate::rotation::rot_z_sc;

/// The ball joint's limits implied by per-angle limits: (|ω| max, |α| max) for chain angles
/// whose rates are within `qd_max` and accelerations within `qdd_max` (the robot file's passive
/// limits, Table 1 as the authors apply them to the leg's serial chain). Since z5 ⊥ z4 and
/// z5 ⊥ z6 at every q, |ω|² = |z4·q̇4 + z6·q̇6|² + q̇5² ≤ 5·q̇_max², and α (see [`alpha`]) is at
/// most √5·q̈_max plus the three cross terms, each ≤ q̇_max²: the smallest bounds of this form
/// that every motion inside the per-angle limits satisfies, at any q. So the physical check
/// passes everything the per-angle one passed, and also the motions near q5 = 0/π that the
/// per-angle one refused only because the angles' rates grow there.
pub fn limits_from_angles(qd_max: f64, qdd_max: f64) -> (f64, f64) {
    let r5 = 5f64.sqrt();
    (r5 * qd_max, r5 * qdd_max + 3.0 * qd_max * qd_max)
}

/// The joint axes in the leg frame before the joint: z4 = e_z, z5 = Rz(q4)·Rx(90°)·e_z,
/// z6 = Rz(q4)·Rx(90°)·Rz(q5)·Rx(90°)·e_z (unit vectors; z4 ∥ z6 at sin q5 = 0).
pub fn axes(q4_rad: f64, q5_rad: f64) -> [Vector3<f64>; 3] {
    let (s4, c4) = q4_rad.sin_cos();
    let (s5, c5) = q5_rad.sin_cos();
    axes_sc(s4, c4, s5, c5)
}

/// [`axes`] from the sines and cosines of q4 and q5.
#[inline]
fn axes_sc(s4: f64, c4: f64, s5: f64, c5: f64) -> [Vector3<f64>; 3] {
    [
        Vector3::z(),
        Vector3::new(s4, -c4, 0.0),
        Vector3::new(c4 * s5, s4 * s5, -c5),
    ]
}

/// The relative rotation B(q4, q5, q6) of the joint (leg frame before it → frame after it).
pub fn rotation(q: [f64; 3]) -> Matrix3<f64> {
    rotation_and_axes(q).0
}

/// cos(π/2) as `f64::cos` gives it (not 0: π/2 is not exact in binary); sin(π/2) is exactly 1.
const COS_FRAC_PI_2: f64 = 6.123_233_995_736_766e-17;

/// Rx(90°) with the entries `rot_x(FRAC_PI_2)` computes (bit for bit: a unit test checks), without
/// the sin/cos.
#[inline]
fn rx_90() -> Matrix3<f64> {
    Matrix3::new(
        1.0,
        0.0,
        0.0,
        0.0,
        COS_FRAC_PI_2,
        -1.0,
        0.0,
        1.0,
        COS_FRAC_PI_2,
    )
}

/// A ball joint's rotation B, angular velocity ω and angular acceleration α in one.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Motion {
    /// B, the relative rotation ([`rotation`]).
    pub rotation: Matrix3<f64>,
    /// ω, rad/s ([`omega`]).
    pub omega: Vector3<f64>,
    /// α, rad/s² ([`alpha`]).
    pub alpha: Vector3<f64>,
}

/// [`rotation`], [`omega`] and [`alpha`] of one joint state from one sin/cos per angle (the
/// three functions each take their own): the same values, bit for bit (a unit test checks). The
/// output gate's form, which evaluates them for every ball joint of every candidate.
#[inline]
pub fn motion(q: [f64; 3], qd: [f64; 3], qdd: [f64; 3]) -> Motion {
    let (rotation, z) = rotation_and_axes(q);
    motion_of(&rotation, &z, qd, qdd)
}

/// ([`rotation`], [`omega`]) from one sin/cos per angle, bit for bit.
#[inline]
pub fn rotation_and_omega(q: [f64; 3], qd: [f64; 3]) -> (Matrix3<f64>, Vector3<f64>) {
    let (rotation, z) = rotation_and_axes(q);
    (rotation, omega_of(&z, qd))
}

/// The angular acceleration α of the joint, affine in a parameter t along which the angles'
/// second derivatives are `qdd0 + dqdd·t`: α(t) = p + r·t, returned as (p, r) (one evaluation
/// of the axes; the motion layer's brake chooses t = φ̈z with it).
pub fn alpha_affine(
    q: [f64; 3],
    qd: [f64; 3],
    qdd0: [f64; 3],
    dqdd: [f64; 3],
) -> (Vector3<f64>, Vector3<f64>) {
    alpha_affine_of(&axes(q[0], q[1]), qd, qdd0, dqdd)
}

/// [`alpha_affine`] from the joint's axes ([`rotation_and_axes`]): the same values, bit for bit.
#[inline]
pub fn alpha_affine_of(
    z: &[Vector3<f64>; 3],
    qd: [f64; 3],
    qdd0: [f64; 3],
    dqdd: [f64; 3],
) -> (Vector3<f64>, Vector3<f64>) {
    let p = alpha_of(z, qd, qdd0);
    let r = z[0] * dqdd[0] + z[1] * dqdd[1] + z[2] * dqdd[2];
    (p, r)
}

/// [`motion`] from the joint's rotation and axes ([`rotation_and_axes`] of its angles): the
/// same values, bit for bit — for a caller that needs the axes before the rates are known.
#[inline]
pub fn motion_of(
    rotation: &Matrix3<f64>,
    z: &[Vector3<f64>; 3],
    qd: [f64; 3],
    qdd: [f64; 3],
) -> Motion {
    Motion {
        rotation: *rotation,
        omega: omega_of(z, qd),
        alpha: alpha_of(z, qd, qdd),
    }
}

/// B ([`rotation`]) and the joint's axes ([`axes`]) from one sin/cos per angle, bit for bit.
#[inline]
pub fn rotation_and_axes(q: [f64; 3]) -> (Matrix3<f64>, [Vector3<f64>; 3]) {
    let (s4, c4) = q[0].sin_cos();
    let (s5, c5) = q[1].sin_cos();
    let (s6, c6) = q[2].sin_cos();
    let x = rx_90();
    (
        rot_z_sc(s4, c4) * x * rot_z_sc(s5, c5) * x * rot_z_sc(s6, c6),
        axes_sc(s4, c4, s5, c5),
    )
}

/// Angular velocity ω = z4·q̇4 + z5·q̇5 + z6·q̇6 of the joint (rad/s, leg frame).
pub fn omega(q: [f64; 3], qd: [f64; 3]) -> Vector3<f64> {
    omega_of(&axes(q[0], q[1]), qd)
}

/// ω from the joint's axes ([`axes`]).
#[inline]
fn omega_of(z: &[Vector3<f64>; 3], qd: [f64; 3]) -> Vector3<f64> {
    z[0] * qd[0] + z[1] * qd[1] + z[2] * qd[2]
}

/// Angular acceleration α = dω/dt = Σ zₖ·q̈ₖ + ż5·q̇5 + ż6·q̇6 with ż5 = (z4·q̇4) × z5 and
/// ż6 = (z4·q̇4 + z5·q̇5) × z6 (rad/s², leg frame).
pub fn alpha(q: [f64; 3], qd: [f64; 3], qdd: [f64; 3]) -> Vector3<f64> {
    alpha_of(&axes(q[0], q[1]), qd, qdd)
}

/// α from the joint's axes ([`axes`]).
#[inline]
fn alpha_of(z: &[Vector3<f64>; 3], qd: [f64; 3], qdd: [f64; 3]) -> Vector3<f64> {
    let w4 = z[0] * qd[0];
    let w5 = w4 + z[1] * qd[1];
    z[0] * qdd[0]
        + z[1] * qdd[1]
        + z[2] * qdd[2]
        + w4.cross(&z[1]) * qd[1]
        + w5.cross(&z[2]) * qd[2]
}

/// The rotation vector r of B_to·B_fromᵀ (|r| ≤ π, rad, leg frame): the turn from `from` to
/// `to`, which for consecutive samples is ω·dt + ½α·dt² + O(dt³).
pub fn turn(from: &Matrix3<f64>, to: &Matrix3<f64>) -> Vector3<f64> {
    log_so3(&(to * from.transpose()))
}

/// Two consecutive commands of one ball joint, `dt_s` apart, against the consistency rule of
/// docs/ABI.md "Ball joints": the turn r = [`turn`] between their rotations and the ratios
/// |r − ω_prev·dt| / (½·α_max·dt²) (position) and |ω − ω_prev| / (α_max·dt) (velocity), each
/// ≤ 1 where the rule holds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepRatios {
    /// r, rad (leg frame).
    pub turn: Vector3<f64>,
    /// |r − ω_prev·dt| / (½·α_max·dt²).
    pub position: f64,
    /// |ω − ω_prev| / (α_max·dt).
    pub velocity: f64,
}

/// [`StepRatios`] from `prev` = (q, q̇) to `cur` = (q, q̇) of the joint's three angles.
pub fn step_ratios(
    prev: ([f64; 3], [f64; 3]),
    cur: ([f64; 3], [f64; 3]),
    dt_s: f64,
    alpha_max: f64,
) -> StepRatios {
    let wp = omega(prev.0, prev.1);
    let r = turn(&rotation(prev.0), &rotation(cur.0));
    StepRatios {
        turn: r,
        position: (r - wp * dt_s).norm() / (0.5 * alpha_max * dt_s * dt_s),
        velocity: (omega(cur.0, cur.1) - wp).norm() / (alpha_max * dt_s),
    }
}

/// tan of the largest turn [`log_so3`] evaluates by its series instead of atan2.
const SMALL_TURN_TAN: f64 = 0.01;

/// The rotation vector of a rotation matrix (axis × angle, angle in [0, π]).
pub fn log_so3(r: &Matrix3<f64>) -> Vector3<f64> {
    let v = Vector3::new(
        r[(2, 1)] - r[(1, 2)],
        r[(0, 2)] - r[(2, 0)],
        r[(1, 0)] - r[(0, 1)],
    ) * 0.5;
    let s = v.norm();
    let c = 0.5 * (r.trace() - 1.0);
    if s < 1e-300 {
        // Identity (or a half turn, never seen between consecutive samples).
        return Vector3::zeros();
    }
    if c > 0.0 && s < SMALL_TURN_TAN * c {
        // A small turn (consecutive samples: |r| ≈ |ω|·dt): angle/s = atan(t)/(t·c) with
        // t = s/c ≤ 0.01 by its series to t⁸ (truncation below t¹⁰/11 ≈ 1e-21 relative) —
        // no atan2 (the output gate runs this for every ball joint of every brake sample).
        let t2 = (s / c) * (s / c);
        let series = 1.0 - t2 * (1.0 / 3.0 - t2 * (1.0 / 5.0 - t2 * (1.0 / 7.0 - t2 / 9.0)));
        return v * (series / c);
    }
    v * (s.atan2(c) / s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rotation::{rot_x, rot_z};

    #[test]
    fn rx_90_is_rot_x_of_a_right_angle_bit_for_bit() {
        let (a, b) = (rx_90(), rot_x(core::f64::consts::FRAC_PI_2));
        for i in 0..9 {
            assert_eq!(a[i].to_bits(), b[i].to_bits(), "entry {i}");
        }
    }

    #[test]
    fn motion_equals_rotation_omega_alpha_bit_for_bit() {
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let mut seed = 0x2545_f491_4f6c_dd1du64;
        let mut r = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 8.0 - 4.0
        };
        for _ in 0..2000 {
            let (q, qd, qdd) = ([r(), r(), r()], [r(), r(), r()], [r(), r(), r()]);
            let m = motion(q, qd, qdd);
            assert_eq!(bits(m.rotation.as_slice()), bits(rotation(q).as_slice()));
            // The chain of elementary rotations B is defined as, bit for bit.
            let x = rot_x(core::f64::consts::FRAC_PI_2);
            let chain = rot_z(q[0]) * x * rot_z(q[1]) * x * rot_z(q[2]);
            assert_eq!(bits(rotation(q).as_slice()), bits(chain.as_slice()));
            assert_eq!(bits(m.omega.as_slice()), bits(omega(q, qd).as_slice()));
            assert_eq!(bits(m.alpha.as_slice()), bits(alpha(q, qd, qdd).as_slice()));
            let (r2, w2) = rotation_and_omega(q, qd);
            assert_eq!(bits(r2.as_slice()), bits(rotation(q).as_slice()));
            assert_eq!(bits(w2.as_slice()), bits(omega(q, qd).as_slice()));
        }
        // And the singular middle angles themselves.
        for q5 in [0.0, core::f64::consts::PI, -core::f64::consts::PI] {
            let q = [0.3, q5, -1.2];
            let m = motion(q, [0.1, 0.2, 0.3], [1.0, -2.0, 0.5]);
            assert_eq!(bits(m.rotation.as_slice()), bits(rotation(q).as_slice()));
        }
    }

    fn traj(t: f64) -> [f64; 3] {
        [
            0.3 + 0.7 * t - 0.4 * t * t,
            0.02 + 0.1 * t * t,
            -1.1 + 0.5 * t + 0.9 * t * t,
        ]
    }

    #[test]
    fn omega_and_alpha_are_the_derivatives_of_the_rotation() {
        // A trajectory of the angles that passes close to the singularity (q5 small).
        for &t in &[0.0, 0.3, 0.8] {
            let h = 1e-5;
            let (q, qp, qm) = (traj(t), traj(t + h), traj(t - h));
            let qd = [
                (qp[0] - qm[0]) / (2.0 * h),
                (qp[1] - qm[1]) / (2.0 * h),
                (qp[2] - qm[2]) / (2.0 * h),
            ];
            let qdd = [
                (qp[0] - 2.0 * q[0] + qm[0]) / (h * h),
                (qp[1] - 2.0 * q[1] + qm[1]) / (h * h),
                (qp[2] - 2.0 * q[2] + qm[2]) / (h * h),
            ];
            let (b, bp, bm) = (rotation(q), rotation(qp), rotation(qm));
            // [ω]× = Ḃ·Bᵀ by a central difference of B.
            let bd = (bp - bm) / (2.0 * h);
            let w = bd * b.transpose();
            let w_fd = Vector3::new(w[(2, 1)], w[(0, 2)], w[(1, 0)]);
            let w_an = omega(q, qd);
            assert!((w_an - w_fd).norm() < 1e-7, "{w_an} vs {w_fd}");
            // The turn over ±h is ±ω·h to first order.
            assert!((turn(&bm, &bp) / (2.0 * h) - w_an).norm() < 1e-5);
            // α by a central difference of ω along the trajectory.
            let qd_at = |s: f64| {
                let (a, c) = (traj(s + h), traj(s - h));
                [
                    (a[0] - c[0]) / (2.0 * h),
                    (a[1] - c[1]) / (2.0 * h),
                    (a[2] - c[2]) / (2.0 * h),
                ]
            };
            let a_fd =
                (omega(traj(t + h), qd_at(t + h)) - omega(traj(t - h), qd_at(t - h))) / (2.0 * h);
            let a_an = alpha(q, qd, qdd);
            assert!(
                (a_an - a_fd).norm() < 1e-4 * (1.0 + a_an.norm()),
                "{a_an} vs {a_fd}"
            );
        }
    }

    #[test]
    fn step_ratios_of_a_smooth_motion_are_its_acceleration_over_the_limit() {
        // Consecutive 1 ms samples of the angle trajectory above: r − ω_prev·dt = ½α·dt² + O(dt³)
        // and ω − ω_prev = α·dt + O(dt²), so with α_max = |α| both ratios are 1 to O(dt).
        let (t, dt) = (0.3, 1e-3);
        let qd = |s: f64| [0.7 - 0.8 * s, 0.2 * s, 0.5 + 1.8 * s];
        let qdd = [-0.8, 0.2, 1.8];
        let a = alpha(traj(t), qd(t), qdd).norm();
        let r = step_ratios((traj(t), qd(t)), (traj(t + dt), qd(t + dt)), dt, a);
        assert!((r.position - 1.0).abs() < 1e-2, "{r:?}");
        assert!((r.velocity - 1.0).abs() < 1e-2, "{r:?}");
        assert_eq!(r.turn, turn(&rotation(traj(t)), &rotation(traj(t + dt))));
        // A jump in the angles' rates alone is a velocity step of the rotation.
        let jump = step_ratios((traj(t), qd(t)), (traj(t + dt), [0.0; 3]), dt, a);
        assert!(jump.velocity > 100.0, "{jump:?}");
    }

    #[test]
    fn the_relabelled_angles_are_the_same_rotation_and_no_turn() {
        // (q4, q5, q6) and (q4 + π, −q5, q6 + π) are the same joint rotation: the closed-form
        // IK's re-labelling as the joint passes through q5 = 0 is no motion at all.
        let q = [0.4, 0.01, -2.0];
        let r = [
            q[0] + core::f64::consts::PI,
            -q[1],
            q[2] + core::f64::consts::PI,
        ];
        let (a, b) = (rotation(q), rotation(r));
        assert!((a - b).abs().max() < 1e-15);
        assert!(turn(&a, &b).norm() < 1e-15);
        // The per-angle view sees a step of π in q4 and q6.
        // The axes match the chain of `HexapodModel` (MDH α = 0, 90°, 90°): B·e_z = z6.
        let z = axes(q[0], q[1]);
        assert!((rotation(q) * Vector3::z() - z[2]).norm() < 1e-15);
    }

    #[test]
    fn the_implied_limits_bound_every_motion_inside_the_per_angle_limits() {
        // Random angles (near the singularity too) and rates/accelerations on the corners and
        // inside of the per-angle box: |ω| and |α| never exceed the implied limits, and the
        // velocity bound is reached (axes z4 ∥ z6 near q5 = 0, all rates at the limit).
        let (vm, am) = (0.785, 20.0);
        let (wl, al) = limits_from_angles(vm, am);
        let mut seed = 7u64;
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        };
        let (mut wmax, mut amax) = (0.0f64, 0.0f64);
        for k in 0..20000 {
            let q5 = if k % 2 == 0 {
                1e-4 * rnd()
            } else {
                3.0 * rnd()
            };
            let q = [3.0 * rnd(), q5, 3.0 * rnd()];
            let pick = |r: f64, m: f64| if k % 3 == 0 { m * r.signum() } else { m * r };
            let qd = [pick(rnd(), vm), pick(rnd(), vm), pick(rnd(), vm)];
            let qdd = [pick(rnd(), am), pick(rnd(), am), pick(rnd(), am)];
            wmax = wmax.max(omega(q, qd).norm());
            amax = amax.max(alpha(q, qd, qdd).norm());
        }
        assert!(
            wmax <= wl * (1.0 + 1e-12) && wmax > 0.999 * wl,
            "{wmax} vs {wl}"
        );
        assert!(
            amax <= al * (1.0 + 1e-12) && amax > 0.95 * 5f64.sqrt() * am,
            "{amax} vs {al}"
        );
    }

    #[test]
    fn log_so3_inverts_the_exponential() {
        let axis = Vector3::new(0.2, -0.5, 0.84).normalize();
        for &angle in &[1e-9, 1e-3, 0.5, 2.0, 3.1] {
            let r =
                nalgebra::Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(axis), angle);
            let v = log_so3(r.matrix());
            assert!(
                (v - axis * angle).norm() < 1e-12 * (1.0 + angle),
                "{angle}: {v}"
            );
        }
    }

    #[test]
    fn log_so3_small_turn_series_agrees_with_atan2() {
        // Either side of the series' threshold and down to rounding: the series equals the
        // atan2 form to a few ulp of the angle.
        let axis = Vector3::new(-0.3, 0.7, 0.2).normalize();
        let unit = nalgebra::Unit::new_normalize(axis);
        for &angle in &[1e-12, 1e-6, 1e-4, 3e-3, 9.9e-3, 1.0001e-2, 0.02] {
            let r = nalgebra::Rotation3::from_axis_angle(&unit, angle);
            let m = r.matrix();
            let v = log_so3(m);
            let w = Vector3::new(
                m[(2, 1)] - m[(1, 2)],
                m[(0, 2)] - m[(2, 0)],
                m[(1, 0)] - m[(0, 1)],
            ) * 0.5;
            let (sn, c) = (w.norm(), 0.5 * (m.trace() - 1.0));
            let exact = w * (sn.atan2(c) / sn);
            assert!(
                (v - exact).norm() <= 8.0 * f64::EPSILON * angle,
                "{angle}: {v} vs {exact}"
            );
        }
    }
}
