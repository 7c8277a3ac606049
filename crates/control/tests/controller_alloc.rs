//! `NullspaceController::step` allocates nothing after construction: a counting global
//! allocator (counting only on this test's thread) around many steps, both nullspace spaces,
//! both gradients, static and moving tasks, including limit-active and rejected (NaN) steps.

use motiongen_control::nullspace::*;
use motiongen_control::scenario::{parse_scenario, TaskTrajectory};
use motiongen_kinematics::hexapod::{HexapodLimits, HexapodModel};
use nalgebra::Vector5;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);
thread_local! { static ON: Cell<bool> = const { Cell::new(false) }; }

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        if ON.with(|c| c.get()) {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        if ON.with(|c| c.get()) {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.realloc(p, l, n) }
    }
}

#[global_allocator]
static A: Counting = Counting;

const DEG: f64 = std::f64::consts::PI / 180.0;

#[test]
fn step_does_not_allocate() {
    let p = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config/scenarios/milling_bezel.toml"
    );
    let s = parse_scenario(&std::fs::read_to_string(p).unwrap(), p).unwrap();
    let traj = TaskTrajectory::from_scenario(&s).unwrap();
    let m2 = HexapodModel::parametric(0.6, 0.15, 0.1, HexapodLimits::ICINCO2021);
    let m1 = HexapodModel::icinco2021();
    let y61 = Vector5::new(0.05, 0.03, 0.6, 30.0 * DEG, -30.0 * DEG);
    for (space, gradient) in [
        NullspaceSpace::FullJoint,
        NullspaceSpace::Actuator,
        NullspaceSpace::Auto {
            cond_threshold: 1e3,
        },
    ]
    .into_iter()
    .flat_map(|s| [(s, GradientMethod::Quotient), (s, GradientMethod::Analytic)])
    {
        let params = ControllerParams {
            gradient,
            k_p: 0.5,
            k_d: 0.03,
            k_v: 0.2,
            space,
            d_term_start: DTermStart::Zero,
            ..Default::default()
        };
        let mut c1 = NullspaceController::new(&m1, &params, 33.8 * DEG).unwrap();
        let mut c2 = NullspaceController::new(&m2, &params, -30.0 * DEG).unwrap();
        let mut out = JointCommand::default();
        let samples: Vec<TaskSetpoint> =
            (0..20000).map(|k| traj.sample(k as f64 * 1e-3).0).collect();
        let bad = TaskSetpoint {
            y: Vector5::new(f64::NAN, 0.0, 0.7, 0.0, 0.0),
            ..TaskSetpoint::at_rest(y61)
        };
        ALLOCS.store(0, Ordering::Relaxed);
        ON.with(|c| c.set(true));
        for sp in &samples {
            let _ = c2.step(sp, &mut out);
        }
        for _ in 0..3000 {
            let _ = c1.step(&TaskSetpoint::at_rest(y61), &mut out);
        }
        let _ = c1.step(&bad, &mut out);
        let _ = c1.hold_step(&TaskSetpoint::at_rest(y61), &mut out);
        ON.with(|c| c.set(false));
        let n = ALLOCS.load(Ordering::Relaxed);
        assert_eq!(
            n, 0,
            "{space:?} {gradient:?}: {n} allocations in steady state"
        );
    }
}
