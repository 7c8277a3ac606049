//! The kinematics functions allocate nothing: a counting global allocator (counting only on
//! this test's thread) around every public evaluation of both robot kinds, and of the serial
//! arm both as a DH model and as a URDF-imported general joint chain (the import itself
//! allocates and runs before counting starts).

use motiongen_kinematics::criteria::{cond6, limit_potential};
use motiongen_kinematics::hexapod::{HexapodModel, Vector36};
use motiongen_kinematics::serial::SerialModel;
use motiongen_kinematics::urdf::UrdfChain;
use nalgebra::{Vector5, Vector6};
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
}

#[global_allocator]
static A: Counting = Counting;

#[test]
fn kinematics_do_not_allocate() {
    let h = HexapodModel::icinco2021();
    let dh = SerialModel::ur5();
    let chain = UrdfChain {
        base_link: "base_link".into(),
        tip_link: "tool0".into(),
        tool: None,
        qdd_max_rad_s2: [15.0; 6],
    };
    let urdf = include_str!("../../../config/robots/ur5.urdf");
    let from_urdf = SerialModel::from_urdf_str(urdf, "ur5.urdf", &chain).unwrap();
    assert!(from_urdf.chain.is_some());
    let deg = std::f64::consts::PI / 180.0;
    let x = Vector6::new(0.05, 0.03, 0.6, 30.0 * deg, -30.0 * deg, 10.0 * deg);
    let xd = Vector6::new(0.01, -0.02, 0.01, 0.1, -0.2, 0.3);
    let y = Vector5::new(x[0], x[1], x[2], x[3], x[4]);
    let yd = Vector5::new(xd[0], xd[1], xd[2], xd[3], xd[4]);
    let q6 = Vector6::new(0.1, -1.2, 1.4, -0.3, 0.8, 0.2);
    let qd6 = Vector6::new(0.3, -0.1, 0.2, 0.5, -0.4, 0.1);
    let mut sink = 0.0;
    ALLOCS.store(0, Ordering::Relaxed);
    ON.with(|c| c.set(true));
    for _ in 0..100 {
        let p = h.ik(&x).unwrap();
        let jt = h.jtilde_inv(&p).unwrap();
        let r = h.rates(&p, &xd).unwrap();
        let (qd, qdd) = h.joint_rates(&p, &xd).unwrap();
        let q: Vector36 = p.q;
        let (pq, py) = h.psi_derivatives(&q, &y);
        let (pqd, pyd) = h.psi_derivatives_dot(&q, &qd, &y, &yd);
        let (fq, fx) = h.phi_derivatives(&q, &x);
        let (fqd, fxd) = h.phi_derivatives_dot(&q, &qd, &x, &xd);
        let t = h.psi_dot_terms(&q, &qd, &y, &yd);
        let (c, _) = h.cond_at(&x).unwrap();
        let (xf, _) = h.forward(&p.theta_m(), &x, 20, 1e-12).unwrap();
        sink += jt[(0, 0)] + r.qd[0] + qdd[1] + pq[(0, 0)] + py[(0, 0)] + pqd[(1, 1)] + pyd[(0, 0)];
        sink += fq[(0, 0)] + fx[(0, 0)] + fqd[(0, 0)] + fxd[(0, 0)] + t[0] + c + xf[0];
        sink += h.cond(&p) + h.cond_of_q(&q) + h.psi(&q, &y)[0] + h.phi(&q, &x)[0];
        sink += h.jtilde_inv_phiz(&p).unwrap()[0] + h.det_jx_inv_at(&x).unwrap();
        sink += limit_potential(0.9, 0.6, 1.2).0 + limit_potential(1.19, 0.6, 1.2).1;
        // Serial arm: DH table and URDF joint chain.
        for s in [&dh, &from_urdf] {
            let jx = s.jacobian_x(&q6).unwrap();
            sink += s.fk_x(&q6)[0] + s.jacobian_geo(&q6)[(0, 0)] + cond6(&jx);
            sink += s.jdot_x_qdot(&q6, &qd6).unwrap()[0] + s.jdot_geo_qdot(&q6, &qd6)[0];
            sink += s.psi(&q6, &y)[0]
                + s.psi_q(&q6, &y).unwrap()[(0, 0)]
                + s.psi_y(&q6, &y).unwrap()[(0, 0)];
            sink += s.psi_q_dot(&q6, &qd6, &y, &yd).unwrap()[(0, 0)];
            sink += s.fk(&q6).translation.vector[0];
            sink += s.phi_q(&q6, &x).unwrap()[(0, 0)] + s.jacobian_geo_dot(&q6, &qd6)[(0, 0)];
        }
    }
    ON.with(|c| c.set(false));
    assert!(sink.is_finite());
    let n = ALLOCS.load(Ordering::Relaxed);
    assert_eq!(n, 0, "{n} allocations in the kinematics");
}
