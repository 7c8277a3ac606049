//! Kinematics per call, over seeded random inputs: hexapod (Sec. 6.1 robot) closed-form IK,
//! J̃x⁻¹ (36 × 6, one 6 × 6 solve per leg), the joint rates (q̇, J̃̇x⁻¹ẋ) at a platform velocity
//! (≤ 50 mm/s, 0.2 rad/s), J_x⁻¹, cond(J_x⁻¹) from a pose and `cond_at` (the
//! IK-light path of sweeps and gradients); UR5 forward kinematics, geometric Jacobian and the
//! Cardan-rate Jacobian J_x.
//!
//! `cargo bench --bench kinematics`

mod common;

use common::{pose, y_sec61, Rng, DEG};
use criterion::{criterion_group, criterion_main, Criterion};
use motiongen_kinematics::criteria::{cond6, cond6_with_derivative};
use motiongen_kinematics::hexapod::{HexapodModel, HexapodPose};
use motiongen_kinematics::serial::SerialModel;
use nalgebra::{Matrix6, Vector6};
use std::hint::black_box;
use std::time::Duration;

const N_INPUTS: usize = 1024;

/// Seeded platform poses around the Sec. 6.1 pose (±50 mm, ±15° tilt, φz ∈ [−60°, 30°]) where
/// the IK exists and J_x⁻¹ is regular.
fn hexapod_inputs(m: &HexapodModel) -> (Vec<Vector6<f64>>, Vec<HexapodPose>) {
    let mut rng = Rng(0x5eed_0001);
    let y0 = y_sec61();
    let mut xs = Vec::with_capacity(N_INPUTS);
    let mut poses = Vec::with_capacity(N_INPUTS);
    while xs.len() < N_INPUTS {
        let mut y = y0;
        for i in 0..3 {
            y[i] += rng.uniform(-0.05, 0.05);
        }
        for i in 3..5 {
            y[i] += rng.uniform(-15.0, 15.0) * DEG;
        }
        let x = pose(&y, rng.uniform(-60.0, 30.0) * DEG);
        if let Ok(p) = m.ik(&x) {
            if m.cond(&p).is_finite() && m.jtilde_inv(&p).is_ok() {
                xs.push(x);
                poses.push(p);
            }
        }
    }
    (xs, poses)
}

/// Seeded UR5 configurations, uniform in [−π, π]⁶.
fn ur5_inputs() -> Vec<Vector6<f64>> {
    let mut rng = Rng(0x5eed_0002);
    let pi = std::f64::consts::PI;
    (0..N_INPUTS)
        .map(|_| Vector6::from_fn(|_, _| rng.uniform(-pi, pi)))
        .collect()
}

fn hexapod(c: &mut Criterion) {
    let m = HexapodModel::icinco2021();
    let (xs, poses) = hexapod_inputs(&m);
    let mut g = c.benchmark_group("hexapod");
    let mut i = 0usize;
    let mut next = move || {
        i = (i + 1) % N_INPUTS;
        i
    };
    g.bench_function("ik", |b| b.iter(|| black_box(m.ik(black_box(&xs[next()])))));
    g.bench_function("jtilde_inv", |b| {
        b.iter(|| black_box(m.jtilde_inv(black_box(&poses[next()]))))
    });
    let mut rng = Rng(0x5eed_0003);
    let xds: Vec<Vector6<f64>> = (0..N_INPUTS)
        .map(|_| Vector6::from_fn(|i, _| rng.uniform(-1.0, 1.0) * if i < 3 { 0.05 } else { 0.2 }))
        .collect();
    g.bench_function("joint_rates", |b| {
        b.iter(|| {
            let i = next();
            black_box(m.joint_rates(black_box(&poses[i]), black_box(&xds[i])))
        })
    });
    g.bench_function("jx_inv", |b| {
        b.iter(|| black_box(m.jx_inv(black_box(&poses[next()]))))
    });
    g.bench_function("cond", |b| {
        b.iter(|| black_box(m.cond(black_box(&poses[next()]))))
    });
    g.bench_function("cond_at", |b| {
        b.iter(|| black_box(m.cond_at(black_box(&xs[next()]))))
    });
    g.bench_function("ik+jtilde_inv+cond", |b| {
        b.iter(|| {
            let p = m.ik(black_box(&xs[next()])).ok()?;
            let jt = m.jtilde_inv(&p).ok()?;
            Some(black_box((jt, m.cond(&p))))
        })
    });
    g.finish();
}

fn ur5(c: &mut Criterion) {
    let m = SerialModel::ur5();
    let qs = ur5_inputs();
    let mut g = c.benchmark_group("ur5");
    let mut i = 0usize;
    let mut next = move || {
        i = (i + 1) % N_INPUTS;
        i
    };
    g.bench_function("fk", |b| b.iter(|| black_box(m.fk(black_box(&qs[next()])))));
    g.bench_function("jacobian_geo", |b| {
        b.iter(|| black_box(m.jacobian_geo(black_box(&qs[next()]))))
    });
    g.bench_function("jacobian_x", |b| {
        b.iter(|| black_box(m.jacobian_x(black_box(&qs[next()]))))
    });
    g.bench_function("fk+jacobian_geo", |b| {
        b.iter(|| {
            let q = black_box(&qs[next()]);
            black_box((m.fk(q), m.jacobian_geo(q)))
        })
    });
    g.finish();
}

/// Where the controller steps spend their time: cond6 (a 6 × 6 SVD, singular values only) is
/// called twice per step by both controllers. For comparison (not used by the code): the same
/// number from the symmetric eigenvalues of the Gram matrix MᵀM (which squares the condition
/// number, so it loses digits near singularities).
fn criteria(c: &mut Criterion) {
    let m = HexapodModel::icinco2021();
    let (_, poses) = hexapod_inputs(&m);
    let js: Vec<Matrix6<f64>> = poses.iter().map(|p| m.jx_inv(p)).collect();
    let mut g = c.benchmark_group("criteria");
    let mut i = 0usize;
    let mut next = move || {
        i = (i + 1) % N_INPUTS;
        i
    };
    g.bench_function("cond6_svd", |b| {
        b.iter(|| black_box(cond6(black_box(&js[next()]))))
    });
    // The analytic gradient's SVD (U and V accumulated) and its two directional derivatives,
    // beside the pieces it replaces in the quotient (cond6 above, and `cond_at` of a pose).
    let djs: Vec<Matrix6<f64>> = poses.iter().map(|p| m.jx_inv_dphiz(p)).collect();
    g.bench_function("cond6_with_derivative", |b| {
        b.iter(|| {
            let k = next();
            black_box(cond6_with_derivative(black_box(&js[k]), black_box(&djs[k])))
        })
    });
    g.bench_function("svd_u_v", |b| {
        b.iter(|| black_box(black_box(&js[next()]).try_svd(true, true, f64::EPSILON, 200)))
    });
    g.bench_function("svd_v_only", |b| {
        b.iter(|| black_box(black_box(&js[next()]).try_svd(false, true, f64::EPSILON, 200)))
    });
    g.bench_function("jx_inv_dphiz", |b| {
        b.iter(|| black_box(m.jx_inv_dphiz(black_box(&poses[next()]))))
    });
    g.bench_function("cond_gram_symmetric_eigen", |b| {
        b.iter(|| {
            let j = black_box(&js[next()]);
            let ev = (j.transpose() * j).symmetric_eigenvalues();
            black_box((ev.max() / ev.min()).sqrt())
        })
    });
    g.finish();
}

fn config() -> Criterion {
    Criterion::default()
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3))
}

criterion_group! {
    name = benches;
    config = config();
    targets = hexapod, ur5, criteria
}
criterion_main!(benches);
