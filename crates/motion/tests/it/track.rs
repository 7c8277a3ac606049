//! `track` mode: a stream that starts where the task is, at rest, is tracked sample by sample.

use crate::common::*;
use motiongen_control::scenario::{parse_scenario, TaskTrajectory};
use motiongen_ipc::messages::{SetpointMode, TaskSetpoint};
use motiongen_motion::codes;

#[test]
fn a_stream_from_rest_at_the_task_pose_is_tracked_exactly() {
    let mut rig = Rig::new();
    let y0 = y_mm_deg([-50.0, 40.0, 700.0, 45.0, 0.0]);
    // 0.2 s at rest, then accelerate in x at 0.5 m/s² for 0.1 s, cruise.
    let (mut y, mut yd, mut ydd) = (y0, [0.0; 5], [0.0; 5]);
    for k in 0..600u64 {
        ydd[0] = if (200..300).contains(&k) { 0.5 } else { 0.0 };
        let sp = TaskSetpoint::new(k + 1, 0, SetpointMode::Track, y, yd, ydd);
        let code = rig.step(Some(&sp));
        assert!(
            code == codes::OK || code == codes::DEGRADED_SINGULAR,
            "cycle {k}: status {code}"
        );
        let ty = rig.ctl.task_y();
        assert!(
            (0..5).all(|i| (ty[i] - y[i]).abs() < 1e-12),
            "cycle {k}: {ty:?} vs {y:?}"
        );
        for i in 0..5 {
            y[i] += yd[i] * DT + 0.5 * ydd[i] * DT * DT;
            yd[i] += ydd[i] * DT;
        }
    }
    assert_eq!(rig.check.violations, 0, "{:?}", rig.check.first);
}

/// The 30 ms milling path of the demo (`config/scenarios/milling_bezel_30ms.toml`).
fn milling_30ms() -> TaskTrajectory {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config/scenarios/milling_bezel_30ms.toml"
    );
    let sc = parse_scenario(&std::fs::read_to_string(path).unwrap(), path).unwrap();
    TaskTrajectory::from_scenario(&sc).unwrap()
}

/// The `track` setpoint `seq` carrying the path's sample at t.
fn track_sample(traj: &TaskTrajectory, seq: u64, t_s: f64) -> TaskSetpoint {
    let (sp, _) = traj.sample(t_s);
    TaskSetpoint::new(
        seq,
        0,
        SetpointMode::Track,
        sp.y.into(),
        sp.yd.into(),
        sp.ydd.into(),
    )
}

/// One period of the loop that took the path's samples `from..to` (0-based; sample k has
/// sequence k + 1): every one but the newest handed over as superseded, then the step with the
/// newest. Returns the status.
fn deliver(rig: &mut Rig, traj: &TaskTrajectory, from: u64, to: u64) -> u32 {
    for k in from..to - 1 {
        rig.superseded(&track_sample(traj, k + 1, k as f64 * DT));
    }
    let k = to - 1;
    rig.step(Some(&track_sample(traj, k + 1, k as f64 * DT)))
}

/// The commanded task is the path's last pose.
fn assert_at_path_end(rig: &Rig, traj: &TaskTrajectory) {
    let (end, _) = traj.sample(traj.duration_s());
    let ty = rig.ctl.task_y();
    assert!(
        (0..5).all(|i| (ty[i] - end.y[i]).abs() < 1e-9),
        "end of the path: {ty:?} vs {:?}",
        end.y
    );
}

/// The 30 ms milling path streamed at 1 kHz after a target approach to its start from a controlled stop, as `motiongen stream` does.
#[test]
fn the_milling_path_streamed_after_a_target_approach_is_tracked() {
    let traj = milling_30ms();
    let mut rig = Rig::new();
    for _ in 0..100 {
        rig.stop();
    }
    let (start, _) = traj.sample(0.0);
    let goal: [f64; 5] = start.y.into();
    let mut seq = 0;
    let mut arrived = 0;
    while arrived < 5 {
        seq += 1;
        rig.step(Some(&setpoint(seq, SetpointMode::Target, goal)));
        let d = (0..5)
            .map(|i| (rig.cmd.x[i] - goal[i]).abs())
            .fold(0.0, f64::max);
        arrived = if d < 1e-9 { arrived + 1 } else { 0 };
        assert!(seq < 60_000);
    }
    let n = (traj.duration_s() / DT).round() as u64 + 1;
    let mut bad = 0;
    for k in 0..n {
        seq += 1;
        let code = rig.step(Some(&track_sample(&traj, seq, k as f64 * DT)));
        if !(code == codes::OK || code == codes::DEGRADED_SINGULAR) {
            if bad < 5 {
                eprintln!("sample {k}: status {code}");
            }
            bad += 1;
        }
    }
    assert_eq!(rig.check.violations, 0, "{:?}", rig.check.first);
    assert_eq!(bad, 0, "{bad} samples not tracked");
    // Every command's brake was verified within the budget, and none was long enough to engage
    // the φz stop bound: the paper's local law runs the path unchanged.
    let st = rig.ctl.brake_stats();
    assert!(st.verified > n && st.budget_exhausted == 0, "{st:?}");
    assert!(
        st.longest <= motiongen_motion::BRAKE_SAMPLES_PER_CYCLE,
        "{st:?}"
    );
    assert_eq!(st.phi_z_bound_engaged, 0, "{st:?}");
}

/// The same path delivered with jitter — late, early, two or three setpoints in one period, none
/// in others; the loop hands over the newest of a period and, before it, every one it
/// superseded — is tracked sample for sample: the ring plays what arrived early, the late
/// ones are extrapolated, and the command runs through the path's end exactly.
#[test]
fn the_milling_path_with_jittered_delivery_is_tracked() {
    let traj = milling_30ms();
    let mut rig = Rig::new();
    let n = (traj.duration_s() / DT).round() as u64 + 1;
    let pattern: [usize; 13] = [1, 1, 1, 1, 1, 0, 2, 2, 0, 1, 3, 0, 0];
    let (mut next, mut p, mut bad) = (0u64, 0usize, 0u64);
    while next < n {
        let take = (pattern[p % pattern.len()] as u64).min(n - next);
        p += 1;
        let code = if take == 0 {
            rig.step(None)
        } else {
            next += take;
            deliver(&mut rig, &traj, next - take, next)
        };
        if !(code == codes::OK || code == codes::DEGRADED_SINGULAR) {
            if bad < 5 {
                eprintln!("delivery {p} (sample {next}): status {code}");
            }
            bad += 1;
        }
    }
    for _ in 0..10 {
        rig.step(None);
    }
    assert_at_path_end(&rig, &traj);
    assert_eq!(rig.check.violations, 0, "{:?}", rig.check.first);
    assert_eq!(bad, 0, "{bad} cycles not tracking");
}

/// Skipped periods: the loop wakes up `skip` periods late, the client went on, and the period's
/// drain holds all the samples it sent meanwhile. The command does not jump ahead (it would
/// break the sample-to-sample bound); the time warp works the lag off while moving: measured
/// here in stream samples, right after each skip and 2.5 s later (skips in the first segment,
/// x from −50 to 200 mm at 50 mm/s, and in a rotation), and the path still ends exactly where it
/// ends.
#[test]
fn the_lag_after_skipped_periods_is_worked_off_while_moving() {
    let traj = milling_30ms();
    let mut rig = Rig::new();
    let n = (traj.duration_s() / DT).round() as u64 + 1;
    let skips: [(u64, u64); 4] = [(300, 25), (2200, 40), (4000, 5), (20_000, 60)];
    // Lag of the command behind the stream's newest sample, in samples, on the axis that moves
    // fastest relative to its velocity limit.
    let v_max = params().task_v_max;
    let lag = |rig: &Rig, newest: u64| {
        let (s, _) = traj.sample((newest - 1) as f64 * DT);
        let i = (0..5)
            .max_by(|&a, &b| (s.yd[a].abs() / v_max[a]).total_cmp(&(s.yd[b].abs() / v_max[b])))
            .unwrap();
        (s.y[i] - rig.ctl.task_y()[i]) / s.yd[i].abs().max(1e-12) * s.yd[i].signum() / DT
    };
    let (mut next, mut bad) = (0u64, 0u64);
    let mut report = Vec::new();
    let mut after_skip: Option<(u64, u64)> = None;
    while next < n {
        let take = skips
            .iter()
            .find(|(at, _)| *at == next)
            .map_or(1, |(_, k)| k + 1)
            .min(n - next);
        next += take;
        let code = deliver(&mut rig, &traj, next - take, next);
        if !(code == codes::OK || code == codes::DEGRADED_SINGULAR) {
            if bad < 5 {
                eprintln!("sample {next}: status {code}");
            }
            bad += 1;
        }
        if take > 1 {
            after_skip = Some((next, take - 1));
            report.push(format!(
                "skip {} at sample {}: lag {:.1}",
                take - 1,
                next,
                lag(&rig, next)
            ));
        }
        if let Some((at, k)) = after_skip {
            if next == at + 2500 {
                let l = lag(&rig, next);
                report.push(format!("  2.5 s later: lag {l:.2}"));
                assert!(
                    l.abs() <= 0.5,
                    "{k} skipped periods: lag {l:.2} samples 2.5 s later ({report:?})"
                );
                after_skip = None;
            }
        }
    }
    eprintln!("{report:?}");
    for _ in 0..100 {
        rig.step(None);
    }
    assert_at_path_end(&rig, &traj);
    assert_eq!(rig.check.violations, 0, "{:?}", rig.check.first);
    assert_eq!(bad, 0, "{bad} cycles not tracking");
}

/// A daemon that keeps skipping — one period in every 30 (33 per second, more than the loaded
/// CI VMs showed: 25) over the whole 63 s milling path: every sample is tracked, the lag stays
/// bounded (the warp works it off in the cruising stretches) and the path ends where it ends.
#[test]
fn a_daemon_that_keeps_skipping_periods_still_runs_the_whole_path() {
    let traj = milling_30ms();
    let mut rig = Rig::new();
    let n = (traj.duration_s() / DT).round() as u64 + 1;
    let (mut next, mut cycle, mut bad, mut max_lag) = (0u64, 0u64, 0u64, 0u64);
    let mut by_status = std::collections::BTreeMap::new();
    while next < n {
        let take = if cycle % 30 == 29 { 2 } else { 1 }.min(n - next);
        cycle += 1;
        next += take;
        let code = deliver(&mut rig, &traj, next - take, next);
        *by_status.entry(code).or_insert(0u64) += 1;
        // Partial tracking (33) is allowed here: the path's corners use the passive joints'
        // acceleration limits to 98 %, and a lag of a fraction of a sample may tip one over.
        if !(code == codes::OK || code == codes::DEGRADED_SINGULAR || code == codes::TRACK_PARTIAL)
        {
            if bad < 5 {
                eprintln!("sample {next}: status {code}");
            }
            bad += 1;
        }
        // The lag in whole samples: the newest sample minus the last one the command passed.
        let ty = rig.ctl.task_y();
        let behind = (0..200u64.min(next))
            .find(|j| {
                let (s, _) = traj.sample((next - 1 - j) as f64 * DT);
                (0..5).all(|i| (s.y[i] - ty[i]).abs() < 1e-9)
            })
            .unwrap_or(0);
        max_lag = max_lag.max(behind);
    }
    for _ in 0..200 {
        rig.step(None);
    }
    eprintln!("skipping every 30th period: max lag {max_lag} samples (where a whole sample), status {by_status:?}");
    assert_at_path_end(&rig, &traj);
    assert_eq!(rig.check.violations, 0, "{:?}", rig.check.first);
    assert_eq!(bad, 0, "{bad} cycles not tracking");
}

/// A client that stalls for `stall` periods (sends nothing), then sends what it owes in one
/// burst, every 997 ms (so the stalls fall on every phase of the path, corners included): the daemon extrapolates the stream meanwhile and
/// re-joins it from the ring. Returns the statuses that are not ok / partial.
fn stalls_of(stall: u64) -> (std::collections::BTreeMap<u32, u64>, Vec<u64>) {
    let traj = milling_30ms();
    let mut rig = Rig::new();
    let n = (traj.duration_s() / DT).round() as u64 + 1;
    let (mut sent, mut cycle) = (0u64, 0u64);
    let mut by_status = std::collections::BTreeMap::new();
    let mut first_bad = Vec::new();
    while sent < n {
        cycle += 1;
        let stalled = cycle % 997 >= 997 - stall;
        let due = cycle.min(n);
        let code = if stalled || due <= sent {
            rig.step(None)
        } else {
            let from = std::mem::replace(&mut sent, due);
            deliver(&mut rig, &traj, from, due)
        };
        if !(code == codes::OK || code == codes::DEGRADED_SINGULAR || code == codes::TRACK_PARTIAL)
            && first_bad.len() < 3
        {
            first_bad.push(sent);
        }
        *by_status.entry(code).or_insert(0u64) += 1;
    }
    assert_eq!(rig.check.violations, 0, "{:?}", rig.check.first);
    (by_status, first_bad)
}

#[test]
fn client_stalls_are_extrapolated_and_rejoined() {
    for stall in [5, 10, 20, 30, 45] {
        let (st, bad) = stalls_of(stall);
        eprintln!("client stalls of {stall} ms every 997 ms: status {st:?}, first bad at {bad:?}");
        assert!(
            bad.is_empty(),
            "stalls of {stall} ms: refused at samples {bad:?}"
        );
    }
}

/// Setpoints lost on the way (a full subscriber buffer drops the oldest: a loop that woke up
/// very late): every 997 ms (every phase of the path, corners included) the loop wakes 60
/// periods late and the buffer kept only the newest 5 of the setpoints sent meanwhile. The
/// command, now lagging 60 samples, has to cross the gap of 55: the ring interpolates across it
/// from the samples on both sides (extrapolating the newest sample back over 60 samples would
/// miss a corner by millimetres); no sample is refused and the path ends where it ends.
#[test]
fn lost_setpoints_are_interpolated_across_the_gap() {
    let traj = milling_30ms();
    let mut rig = Rig::new();
    let n = (traj.duration_s() / DT).round() as u64 + 1;
    let (mut bad, mut partial) = (0u64, 0u64);
    let mut k = 0u64;
    while k < n {
        if k % 997 == 700 && k + 60 < n {
            for j in k + 55..k + 60 {
                rig.superseded(&track_sample(&traj, j + 1, j as f64 * DT));
            }
            k += 60;
        }
        let code = rig.step(Some(&track_sample(&traj, k + 1, k as f64 * DT)));
        partial += u64::from(code == codes::TRACK_PARTIAL);
        if !(code == codes::OK || code == codes::DEGRADED_SINGULAR || code == codes::TRACK_PARTIAL)
        {
            if bad < 5 {
                eprintln!("sample {k}: status {code}");
            }
            bad += 1;
        }
        k += 1;
    }
    // The command lags (60 samples per event, worked off where the path cruises): play the rest.
    for _ in 0..3000 {
        rig.step(None);
    }
    assert_at_path_end(&rig, &traj);
    assert_eq!(rig.check.violations, 0, "{:?}", rig.check.first);
    eprintln!("lost setpoints: {partial} cycles partially tracked");
    assert_eq!(bad, 0, "{bad} cycles not tracking");
}

/// A client slower than real time (a loaded machine: its k-th sample goes out at cycle
/// k / `speed`, rounded, so some periods bring none) over the whole milling path: the stream
/// clock slows down to the client's pace instead of extrapolating further and further
/// (`clock.rs`, "A late client costs latency, not the job"): every cycle tracks, the command
/// stays within a few samples of the client's newest one, and the command ends exactly on the
/// path's end (a path cut at sample `n_end` is not compared). Returns (max lead past the newest sample
/// in samples, cycles, statuses).
fn slow_client(speed: f64, n_end: Option<u64>) -> (f64, u64, std::collections::BTreeMap<u32, u64>) {
    let traj = milling_30ms();
    let mut rig = Rig::new();
    let n = n_end.unwrap_or((traj.duration_s() / DT).round() as u64 + 1);
    let (mut sent, mut cycle, mut bad, mut max_lead) = (0u64, 0u64, 0u64, 0.0f64);
    let mut by_status = std::collections::BTreeMap::new();
    while sent < n {
        cycle += 1;
        let due = ((cycle as f64 * speed).floor() as u64).min(n);
        let code = if due <= sent {
            rig.step(None)
        } else {
            let from = std::mem::replace(&mut sent, due);
            deliver(&mut rig, &traj, from, due)
        };
        if sent == 0 {
            continue; // holding before the first sample
        }
        *by_status.entry(code).or_insert(0u64) += 1;
        if !(code == codes::OK || code == codes::DEGRADED_SINGULAR || code == codes::TRACK_PARTIAL)
        {
            if bad < 5 {
                eprintln!("{speed}x client, sample {sent}: status {code}");
            }
            bad += 1;
        }
        max_lead = max_lead.max(rig.ctl.stream_tau() - sent as f64);
    }
    for _ in 0..200 {
        rig.step(None);
    }
    let (end, _) = traj.sample((n - 1) as f64 * DT);
    let ty = rig.ctl.task_y();
    // (A path cut mid-motion ends in an extrapolation brought to rest: not compared.)
    assert!(
        n_end.is_some() || (0..5).all(|i| (ty[i] - end.y[i]).abs() < 1e-9),
        "{speed}x client: the command ended at {ty:?}, the client's last sample is {:?}",
        end.y
    );
    assert_eq!(rig.check.violations, 0, "{:?}", rig.check.first);
    assert_eq!(
        bad, 0,
        "{speed}x client: {bad} cycles not tracking ({by_status:?})"
    );
    (max_lead, cycle, by_status)
}

/// A client at 90 % and 75 % of real time over the whole path, and at 50 % over its first 50 s.
/// (Below about 0.65 of the paper's timing the local controller itself fails at s ≈ 5.53 —
/// the whole path streamed at 1 kHz but timed 0.64× slower, no stream clock involved: φz runs at
/// 0.55 rad/s there and two joints' velocity limits leave no φ̈z, status 11 and a controlled
/// stop; docs/faults.md. The stream clock is not what is tested there.)
#[test]
fn a_client_slower_than_real_time_is_played_at_its_pace_to_the_end() {
    for (speed, n_end) in [(0.9, None), (0.75, None), (0.5, Some(50_000))] {
        let (lead, cycles, st) = slow_client(speed, n_end);
        eprintln!("{speed}x client: max lead {lead:.1} samples, {cycles} cycles, status {st:?}");
        let partial = st.get(&codes::TRACK_PARTIAL).copied().unwrap_or(0);
        assert!(
            partial * 1000 <= cycles,
            "{speed}x client: {partial} partial"
        );
        assert!(
            lead <= 25.0,
            "{speed}x client: the command ran {lead:.1} samples past the client"
        );
    }
}

/// Distance (max over the five task coordinates) of `y` from the path near stream sample
/// `tau` (sequence units: sample k has sequence k + 1): the best point on the path within
/// ±2 samples of it (ternary search between whole samples).
fn off_path(traj: &TaskTrajectory, y: &[f64; 5], tau: f64) -> f64 {
    let err = |s: f64| {
        let (p, _) = traj.sample(((s - 1.0) * DT).max(0.0));
        (0..5).map(|i| (p.y[i] - y[i]).abs()).fold(0.0, f64::max)
    };
    let k0 = tau.floor() as i64;
    (k0 - 2..=k0 + 2)
        .filter(|k| *k >= 1)
        .map(|k| {
            let (mut lo, mut hi) = (k as f64, k as f64 + 1.0);
            for _ in 0..60 {
                let (a, b) = (lo + (hi - lo) / 3.0, hi - (hi - lo) / 3.0);
                if err(a) <= err(b) {
                    hi = b;
                } else {
                    lo = a;
                }
            }
            err(k as f64).min(err(0.5 * (lo + hi)))
        })
        .fold(f64::INFINITY, f64::min)
}

/// What [`stalls_on_both_sides`] saw.
#[derive(Debug)]
struct StallRun {
    cycles: u64,
    /// Largest distance of a command played from the ring (τ ≤ the newest sample) from the
    /// client's path, and where.
    max_on_path: f64,
    worst: String,
    /// Largest distance of a command past the newest sample from that sample's extrapolation.
    max_extrapolated: f64,
    /// Commands past the newest sample (extrapolated).
    extrapolated: u64,
    by_status: std::collections::BTreeMap<u32, u64>,
    violations: u64,
}

/// A loaded VM, both sides at once (as CI's: the client sent 7 066 of 63 427 samples more than a
/// period late, the loop woke late 6 694 times and skipped 44 periods, wake-ups up to 17.7 ms)
/// over the 30 ms milling path: in each cycle the client starts a stall of 1–20 ms (then the
/// burst of what it owes) with probability `client_per_mille`/1000, the loop one of 1–18
/// periods (the drain then holds everything sent meanwhile) with `loop_per_mille`/1000; the
/// daemon plays the stream `delay` samples late.
fn stalls_on_both_sides(
    delay: u32,
    client_per_mille: u64,
    loop_per_mille: u64,
    seed: u64,
) -> StallRun {
    let traj = milling_30ms();
    let mut p = params();
    p.stream_delay_samples = delay;
    let mut rig = Rig::with_params(p);
    let n = (traj.duration_s() / DT).round() as u64 + 1;
    let mut rng = seed | 1;
    let mut rand = move |m: u64| {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        rng % m
    };
    let (mut sent, mut taken, mut cycle) = (0u64, 0u64, 0u64);
    let (mut client_stall, mut loop_stall) = (0u64, 0u64);
    let mut r = StallRun {
        cycles: 0,
        max_on_path: 0.0,
        worst: String::new(),
        max_extrapolated: 0.0,
        extrapolated: 0,
        by_status: Default::default(),
        violations: 0,
    };
    // Until the path's end is played (the delay and a lag included) or the stream has ended.
    while cycle < n + 20_000 {
        cycle += 1;
        // The client: sends what is due unless it stalls.
        if client_stall > 0 {
            client_stall -= 1;
        } else {
            sent = cycle.min(n);
            if rand(1000) < client_per_mille {
                client_stall = 1 + rand(20);
            }
        }
        // The loop: skipped periods are lost cycles (the drain afterwards holds all of it).
        if loop_stall > 0 {
            loop_stall -= 1;
            continue;
        }
        if rand(1000) < loop_per_mille {
            loop_stall = 1 + rand(18);
        }
        let code = if sent > taken {
            let from = std::mem::replace(&mut taken, sent);
            deliver(&mut rig, &traj, from, sent)
        } else {
            rig.step(None)
        };
        *r.by_status.entry(code).or_insert(0u64) += 1;
        let tau = rig.ctl.stream_tau();
        if taken == n && tau >= n as f64 {
            break;
        }
        if code != codes::OK || taken == 0 {
            if code != codes::TRACK_PARTIAL && code != codes::DEGRADED_SINGULAR {
                break; // the stream ended (a refusal): the statuses tell
            }
            continue;
        }
        let y: [f64; 5] = rig.ctl.task_y().into();
        if tau <= taken as f64 {
            let e = off_path(&traj, &y, tau);
            if e > r.max_on_path {
                r.max_on_path = e;
                r.worst = format!("cycle {cycle}: tau {tau:.3}, newest {taken}, status {code}");
            }
        } else {
            r.extrapolated += 1;
            let (p, _) = traj.sample((taken - 1) as f64 * DT);
            let t = (tau - taken as f64) * DT;
            let e = (0..5)
                .map(|i| (y[i] - (p.y[i] + p.yd[i] * t + 0.5 * p.ydd[i] * t * t)).abs())
                .fold(0.0, f64::max);
            r.max_extrapolated = r.max_extrapolated.max(e);
        }
    }
    r.cycles = cycle;
    r.violations = rig.check.violations;
    r
}

/// Without a delay: every tracked command is on the client's path, or — past the newest sample
/// the loop had — on that sample's extrapolation (what `docs/ABI.md` promises a late client).
#[test]
fn stalls_on_both_sides_keep_every_command_on_the_path_or_its_extrapolation() {
    let r = stalls_on_both_sides(0, 8, 3, 0x2545_f491_4f6c_dd1d);
    eprintln!("stalls on both sides, no delay: {r:?}");
    assert_eq!(r.violations, 0);
    assert!(r.max_on_path < 1e-7, "{r:?}");
    assert!(r.max_extrapolated < 1e-7, "{r:?}");
}

/// With a 20 ms delay the same kind of load, but client stalls four times as often (3 % of the
/// periods start one), is played from real samples only: no command is extrapolated, every
/// one is on the client's path, each cycle tracks (no partial sample, no refusal) and the path
/// ends where it ends. (Without the delay these seeds end the stream: a stall on the path's
/// first samples is extrapolated, the real samples read as a jump — status 10.)
#[test]
fn with_a_stream_delay_stalls_shorter_than_it_cost_only_latency() {
    for seed in [1u64, 7, 99] {
        let seed = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15);
        let r = stalls_on_both_sides(20, 30, 3, seed);
        eprintln!("stalls, 20 ms delay, seed {seed:#x}: {r:?}");
        assert_eq!(r.violations, 0, "{r:?}");
        assert_eq!(r.extrapolated, 0, "{r:?}");
        assert!(r.max_on_path < 1e-7, "{r:?}");
        assert!(
            r.by_status.keys().all(|k| *k == codes::OK),
            "{:?}",
            r.by_status
        );
        assert!(r.cycles < 64_000, "the path's end not played: {r:?}");
        let r0 = stalls_on_both_sides(0, 30, 3, seed);
        eprintln!("  the same without a delay: {:?}", r0.by_status);
    }
}

/// A stream from rest with a delay of D samples: the command holds at the first sample (at
/// rest) for D cycles, then plays sample k at cycle k + D exactly.
#[test]
fn a_delayed_stream_plays_each_sample_the_delay_later_exactly() {
    let traj = milling_30ms();
    const D: u64 = 25;
    let mut p = params();
    p.stream_delay_samples = D as u32;
    let mut rig = Rig::with_params(p);
    let n = 3000u64; // the first segment: from rest through its acceleration into the cruise
    let start = traj.sample(0.0).0.y;
    for k in 0..n {
        let code = rig.step(Some(&track_sample(&traj, k + 1, k as f64 * DT)));
        assert_eq!(code, codes::OK, "cycle {k}");
        let y = rig.ctl.task_y();
        let want = traj.sample(k.saturating_sub(D) as f64 * DT).0.y;
        let e = (0..5).map(|i| (y[i] - want[i]).abs()).fold(0.0, f64::max);
        assert!(
            e < 1e-12,
            "cycle {k}: {e:.2e} off sample {}",
            k.saturating_sub(D)
        );
        if k <= D {
            assert!(
                (0..5).all(|i| y[i] == start[i]),
                "cycle {k}: left the start"
            );
        }
    }
    assert_eq!(rig.check.violations, 0, "{:?}", rig.check.first);
}

/// Exploration (ignored): stall frequency × delay.
#[test]
#[ignore]
fn explore_stalls_and_delay() {
    for (cpm, lpm) in [(8, 3), (30, 3), (30, 10)] {
        for delay in [0, 10, 20, 30] {
            for seed in [1u64, 7, 99] {
                let r = stalls_on_both_sides(delay, cpm, lpm, seed * 0x9e37_79b9_7f4a_7c15);
                eprintln!(
                    "client {cpm}/1000 loop {lpm}/1000 delay {delay} seed {seed}: cycles {} on-path {:.1e} ({}) extrapolated {} ({:.1e}) status {:?} violations {}",
                    r.cycles, r.max_on_path, r.worst, r.extrapolated, r.max_extrapolated, r.by_status, r.violations
                );
            }
        }
    }
}
