//! Target approaches: from the default initial pose, at the configured task speed where no
//! limit binds, ending in the reached state (TARGET_REACHED, 24, at the goal); every command checked.

use crate::common::*;
use motiongen_ipc::messages::SetpointMode;
use motiongen_motion::codes;

struct Outcome {
    /// Cycles until the goal was held.
    reached: Option<u64>,
    slowed: u64,
    /// SLOWED commands while no joint was above 60 % of its velocity limit (per angle, as the
    /// feed counts) in the last 150 cycles (the feed's recovery time): slowing without a reason.
    slowed_unexplained: u64,
    last_code: u32,
}

fn approach(rig: &mut Rig, goal: [f64; 5], max_cycles: u64) -> Outcome {
    let y = y_mm_deg(goal);
    let start = rig.cycle;
    let mut out = Outcome {
        reached: None,
        slowed: 0,
        slowed_unexplained: 0,
        last_code: 0,
    };
    let lim = model().joint_limits();
    let mut last_busy = 0u64;
    for k in 0..max_cycles {
        let sp = setpoint(rig.cycle + 1, SetpointMode::Target, y);
        let code = rig.step(Some(&sp));
        // The largest velocity fraction as the feed counts it (per angle).
        let vf = (0..36)
            .map(|i| rig.cmd.qd[i].abs() / lim.qd_max[i])
            .fold(0.0, f64::max);
        if vf > 0.6 {
            last_busy = k;
        }
        out.slowed += (code == codes::SLOWED) as u64;
        out.slowed_unexplained += (code == codes::SLOWED && k > last_busy + 150) as u64;
        out.last_code = code;
        let ty = rig.ctl.task_y();
        if code == codes::TARGET_REACHED && (0..5).all(|i| ty[i] == y[i]) {
            out.reached = Some(rig.cycle - start);
            return out;
        }
    }
    out
}

#[test]
fn a_free_target_is_reached_at_the_configured_speed_and_then_holds() {
    let mut rig = Rig::new();
    // 60 mm in x and 10° in φx from the default pose: the slowest axis is x at 100 mm/s.
    let o = approach(&mut rig, [10.0, 40.0, 700.0, 35.0, 0.0], 10_000);
    assert_eq!(rig.check.violations, 0, "{:?}", rig.check.first);
    let cycles = o.reached.unwrap_or_else(|| {
        panic!(
            "not reached: last {} slowed {} y {:?}",
            o.last_code,
            o.slowed,
            rig.ctl.task_y().as_slice()
        )
    });
    // S-curve duration at the configured limits: D/v + T_a + T_j = 0.6 s + 0.05 s + 0.03 s.
    // The passive joints near this pose reach their velocity limits at 100 mm/s, so the feed
    // slows the approach there — and only there (1422 cycles).
    let expected = 680.0;
    eprintln!(
        "{cycles} cycles (unlimited: {expected}), {} slowed",
        o.slowed
    );
    assert_eq!(
        o.slowed_unexplained, 0,
        "slowed with every joint below 60 % of its limit"
    );
    assert!((cycles as f64) < 2.5 * expected, "{cycles} cycles");
    // Re-sending the reached goal keeps holding it (no new approach, status TARGET_REACHED).
    let y = y_mm_deg([10.0, 40.0, 700.0, 35.0, 0.0]);
    for _ in 0..500 {
        let sp = setpoint(rig.cycle + 1, SetpointMode::Target, y);
        assert_eq!(rig.step(Some(&sp)), codes::TARGET_REACHED);
    }
    // A hold request there: the same pose, but no longer a reached target (21).
    let sp = setpoint(rig.cycle + 1, SetpointMode::Hold, y);
    assert_eq!(rig.step(Some(&sp)), codes::HOLDING);
    assert_eq!(rig.check.violations, 0, "{:?}", rig.check.first);
}

#[test]
fn a_target_past_a_passive_singularity_never_crawls_forever() {
    // Issue 13's case: the way to (20, 0, 700 mm, 0°, 20°) takes leg 3's spherical joint to
    // q5 ≈ 177° (its angles' representation singularity is at 180°). The approach arrives
    // (session 16: 7.7 s, reached 24 at the goal) and every command stays inside the output
    // invariant. It is slowed while a joint's rate is above 60 % of its limit — here the
    // spherical joint's Euler-angle rates, which the controller plans within (the feed counts
    // per angle; on the ball joint's |ω| the fuzz breached, see `velocity_fraction`) — never
    // with every joint below that (the feed's recovery time allowed).
    let mut rig = Rig::new();
    let o = approach(&mut rig, [20.0, 0.0, 700.0, 0.0, 20.0], 30_000);
    eprintln!(
        "reached {:?} cycles, last status {}, {} slowed ({} unexplained)",
        o.reached, o.last_code, o.slowed, o.slowed_unexplained
    );
    assert_eq!(rig.check.violations, 0, "{:?}", rig.check.first);
    assert!(
        o.reached.is_some(),
        "not reached: last status {}, {} slowed",
        o.last_code,
        o.slowed
    );
    assert_eq!(
        o.slowed_unexplained, 0,
        "slowed with every joint below 60 % of its limit"
    );
}
