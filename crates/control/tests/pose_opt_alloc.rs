//! The pose optimiser does not allocate: a counting global allocator around full optimisations
//! (all methods, both robots) after construction. The count is per thread: the test harness's
//! own threads may allocate meanwhile.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use motiongen_control::pose_opt::*;
use motiongen_kinematics::hexapod::HexapodModel;
use motiongen_kinematics::serial::SerialModel;
use nalgebra::{Isometry3, Vector3, Vector5, Vector6};

struct Counting;

thread_local! {
    static ALLOCS: Cell<usize> = const { Cell::new(0) };
}

fn count() {
    // try_with: the slot may be gone while a thread is torn down.
    let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
}

fn allocations() -> usize {
    ALLOCS.with(|c| c.get())
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

const DEG: f64 = std::f64::consts::PI / 180.0;

#[test]
fn optimisations_do_not_allocate() {
    let m = HexapodModel::icinco2021();
    let y = Vector5::new(0.05, 0.03, 0.6, 30.0 * DEG, -30.0 * DEG);
    let mut hex = Box::new(HexapodPoseOptimizer::new(&m, &PoseOptParams::default()).unwrap());
    let q_a = m
        .ik(&Vector6::new(y[0], y[1], y[2], y[3], y[4], 0.0))
        .unwrap()
        .q;
    let q_b = m
        .ik(&Vector6::new(y[0], y[1], y[2], y[3], y[4], 33.8 * DEG))
        .unwrap()
        .q;
    let mut s = SerialModel::ur5();
    s.tool = Isometry3::new(
        Vector3::new(0.0, 0.05, 0.15),
        Vector3::new(30.0 * DEG, 0.0, 0.0),
    );
    let mut ser = SerialPoseOptimizer::new(&s, &PoseOptParams::default()).unwrap();
    let qs = Vector6::new(1.0, -2.0, 2.0, -1.5, -1.0, 2.0);
    let xs = s.fk_x(&qs);
    let ys = Vector5::new(xs[0], xs[1], xs[2], xs[3], xs[4]);

    let before = allocations();
    let mut hsum = 0.0;
    let mut steps = 0u32;
    for q0 in [&q_a, &q_b] {
        for k in [Method::Newton, Method::NewtonGeneral, Method::Search] {
            let r = hex
                .optimize_observed(&y, q0, k, &mut |it: &PoseIterate<36>| steps += it.step)
                .unwrap();
            hsum += r.h;
        }
    }
    for k in [Method::Newton, Method::NewtonGeneral] {
        hsum += ser.optimize(&ys, &qs, k).unwrap().h;
    }
    for sch in [GradientScheme::PerJoint, GradientScheme::PhiZQuotient] {
        hsum += hex.projected_gradient(&y, &q_a, sch).unwrap().dh_dphi_z;
    }
    let after = allocations();
    assert!(hsum.is_finite() && steps > 0);
    assert_eq!(after - before, 0, "allocations during optimisation");
    // The counter itself works.
    let v: Vec<u8> = Vec::with_capacity(16);
    assert!(allocations() > after && v.capacity() >= 16);
}
