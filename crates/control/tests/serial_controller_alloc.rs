//! The serial nullspace controller's `step` does not allocate (DESIGN.md §6): a counting global
//! allocator around a steady-state loop of a moving task. Only allocations of the test's own
//! thread are counted (the test harness's threads allocate on their own schedule).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

use motiongen_control::nullspace::{ControllerParams, GradientMethod, TaskSetpoint};
use motiongen_control::serial_controller::{SerialCommand, SerialNullspaceController};
use motiongen_kinematics::serial::SerialModel;
use nalgebra::{Isometry3, Vector3, Vector5, Vector6};

struct Counting;

static ALLOCS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}

fn count() {
    if COUNTING.try_with(Cell::get).unwrap_or(false) {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
    }
}

// SAFETY: forwards to the system allocator unchanged; only counts calls.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn step_does_not_allocate() {
    for gradient in [GradientMethod::Quotient, GradientMethod::Analytic] {
        step_does_not_allocate_with(gradient);
    }
}

fn step_does_not_allocate_with(gradient: GradientMethod) {
    let mut m = SerialModel::ur5();
    m.tool = Isometry3::new(Vector3::new(0.0, 0.0, 0.1), Vector3::new(0.0, 0.5, 0.0));
    let q0 = Vector6::new(0.05, -1.3, 1.9, -2.0, -0.4, 1.35);
    let x0 = m.fk_x(&q0);
    let y0 = Vector5::new(x0[0], x0[1], x0[2], x0[3], x0[4]);
    let a = Vector5::new(0.03, 0.02, -0.02, 0.1, 0.08);
    let w = std::f64::consts::PI;
    let p = ControllerParams {
        k_p: 1.0,
        k_d: 0.5,
        k_v: 0.8,
        gradient,
        ..Default::default()
    };
    let Ok(mut c) = SerialNullspaceController::new(&m, &p, &q0) else {
        panic!("controller")
    };
    let mut out = SerialCommand::default();
    let mut failures = 0usize;
    COUNTING.with(|c| c.set(true));
    let before = ALLOCS.load(Ordering::Relaxed);
    for k in 0..2000 {
        let t = k as f64 * 1e-3;
        let sp = TaskSetpoint {
            y: y0 + a * (1.0 - (w * t).cos()),
            yd: a * (w * (w * t).sin()),
            ydd: a * (w * w * (w * t).cos()),
        };
        failures += usize::from(c.step(&sp, &mut out).is_err());
        // Error paths too.
        let bad = TaskSetpoint {
            y: Vector5::repeat(f64::NAN),
            ..sp
        };
        failures += usize::from(c.step(&bad, &mut out).is_ok());
    }
    let after = ALLOCS.load(Ordering::Relaxed);
    // The counter works.
    let b = std::hint::black_box(Box::new(after));
    let with_box = ALLOCS.load(Ordering::Relaxed);
    COUNTING.with(|c| c.set(false));
    assert!(with_box > after && *b == after);
    assert_eq!(failures, 0);
    assert_eq!(after - before, 0, "step allocated ({gradient:?})");
}
