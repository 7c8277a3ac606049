//! End-to-end through real iceoryx2 shared memory, in one process with separate nodes: a
//! client streams setpoints, the daemon's loop answers with commands; sequence numbers,
//! setpoint semantics (rejections, stale stream, new stream), controlled stop on shutdown and
//! the counter identities are checked.

mod common;

use common::*;
use motiongen_client::{Client, ConnectError};
use motiongen_daemon::Daemon;
use motiongen_ipc::{DaemonState, JointCommand, ServiceKind, ABI_VERSION};
use std::time::Duration;

fn state(c: &JointCommand) -> DaemonState {
    DaemonState::from_u32(c.daemon_state).expect("known state")
}

#[test]
fn roundtrip_stream_stale_resume_and_shutdown() {
    let cfg = test_config("roundtrip");
    let daemon = Daemon::start(&cfg, EchoController::new(no_hook)).expect("daemon starts");
    let mut client = connect(&cfg.service_prefix);
    assert!(client.daemon_present());

    let mut cmds = Vec::new();
    collect_for(&client, Duration::from_millis(30), &mut cmds);
    // Stream 1: 500 valid setpoints, then one of each invalid kind, then 100 more.
    stream(&client, 1, 500, &mut cmds);
    let mut bad = setpoint(501);
    bad.abi_version = ABI_VERSION + 1;
    client.send_setpoint(&bad).unwrap();
    client.send_setpoint(&setpoint(500)).unwrap(); // repeated
    client.send_setpoint(&setpoint(250)).unwrap(); // backwards
    let mut bad = setpoint(502);
    bad.mode = 9;
    client.send_setpoint(&bad).unwrap();
    let mut bad = setpoint(503);
    bad.yd[2] = f64::NAN;
    client.send_setpoint(&bad).unwrap();
    stream(&client, 504, 100, &mut cmds);
    // Silence: the stream goes stale (timeout 50 ms).
    collect_for(&client, Duration::from_millis(200), &mut cmds);
    // Stream 2 from a "new client" restarting its sequence at 1.
    stream(&client, 1, 200, &mut cmds);
    let (final_status, ctl) = daemon.shutdown();
    collect_for(&client, Duration::from_millis(50), &mut cmds);
    let ctl = ctl.expect("loop thread returned the controller");
    assert!(ctl.warmed);

    // Commands: strictly increasing sequence, cycles increasing, ABI stamped.
    assert!(cmds.len() > 800, "{} commands", cmds.len());
    for w in cmds.windows(2) {
        assert!(
            w[1].sequence > w[0].sequence,
            "{} then {}",
            w[0].sequence,
            w[1].sequence
        );
        assert!(w[1].cycle > w[0].cycle);
    }
    assert!(cmds.iter().all(|c| c.abi_version == ABI_VERSION));
    // Idle before the first setpoint, answering nothing.
    assert_eq!(state(&cmds[0]), DaemonState::Idle);
    assert_eq!(cmds[0].setpoint_sequence, 0);
    // Tracking commands echo exactly the setpoint they answer; answered sequence is monotone
    // within each stream (stream 2 restarts after the stale phase).
    let stale_at = cmds
        .iter()
        .position(|c| state(c) == DaemonState::Stale)
        .expect("stream went stale");
    let resumed_at = stale_at
        + cmds[stale_at..]
            .iter()
            .position(|c| state(c) == DaemonState::Tracking)
            .expect("stream 2 tracked");
    for seg in [&cmds[..stale_at], &cmds[resumed_at..]] {
        for w in seg.windows(2) {
            assert!(w[1].setpoint_sequence >= w[0].setpoint_sequence);
        }
    }
    for c in cmds.iter().filter(|c| state(c) == DaemonState::Tracking) {
        assert_eq!(
            c.x[..5],
            setpoint(c.setpoint_sequence).y,
            "cmd {}",
            c.sequence
        );
        assert_eq!(c.n_joints, 36);
    }
    assert!(
        cmds[resumed_at].setpoint_sequence < 100,
        "new stream accepted from its start"
    );
    assert!(cmds[stale_at..resumed_at]
        .iter()
        .all(|c| c.setpoint_sequence == 603));
    // Shutdown: controlled stop to rest, the last command at rest.
    let last = cmds.last().unwrap();
    assert_eq!(state(last), DaemonState::ShuttingDown);
    assert!(last.qd.iter().all(|&v| v == 0.0));

    // Counters.
    let s = final_status;
    assert_eq!(s.state, DaemonState::Stopped as u32);
    assert_eq!(s.rejected_abi, 1);
    assert_eq!(s.rejected_sequence, 2);
    assert_eq!(s.rejected_mode, 1);
    assert_eq!(s.rejected_non_finite, 1);
    assert_eq!(s.stale_events, 1);
    assert_eq!(s.receive_errors, 0);
    let sent_valid = 500 + 100 + 200;
    let valid_seen = s.setpoints_accepted + s.setpoints_superseded;
    assert!(
        valid_seen <= sent_valid && valid_seen > sent_valid / 2,
        "{s:?}"
    );
    assert_eq!(
        s.steps,
        s.commands_published + s.command_drops + s.publish_errors
    );
    assert_eq!(
        s.cycles,
        s.commands_published + s.skipped_periods + s.command_drops + s.publish_errors
    );
    assert_eq!(s.last_command_sequence, s.steps);
    // The client connected after the first commands; from then on it saw every one.
    let first = cmds[0].sequence;
    assert_eq!(
        last.sequence, s.commands_published,
        "last command published"
    );
    assert_eq!((last.sequence - first + 1) as usize, cmds.len(), "no gaps");
    assert_eq!(ctl.steps + ctl.stop_calls, s.steps);
    assert!(s.compute_max_ns > 0 && s.compute_p50_ns <= s.compute_p99_ns);
    assert!(s.wakeup_p50_ns <= s.wakeup_p99_ns && s.wakeup_p99_ns <= s.wakeup_max_ns);
    assert!(s.handoff_max_ns > 0);

    // The final status also reached the subscriber.
    let seen = client.latest_status().expect("status received");
    assert_eq!(seen.state, DaemonState::Stopped as u32);
    assert_eq!(seen.cycles, s.cycles);
}

#[test]
fn connect_refuses_missing_daemon_other_abi_and_other_type() {
    use iceoryx2::prelude::*;
    use iceoryx2::service::attribute::{AttributeKey, AttributeValue};

    let prefix = format!("motiongen-test/nodaemon-{}", std::process::id());
    match Client::connect(&prefix) {
        Err(ConnectError::NotRunning(ServiceKind::Command)) => {}
        other => panic!("expected NotRunning, got {:?}", other.err()),
    }

    let node = NodeBuilder::new().create::<ipc::Service>().unwrap();
    let key = AttributeKey::try_from(motiongen_ipc::ABI_ATTRIBUTE_KEY).unwrap();
    // A "daemon" of ABI 99 with the right type.
    let prefix = format!("motiongen-test/abi99-{}", std::process::id());
    let name = ServiceName::new(&format!("{prefix}/command")).unwrap();
    let _svc = node
        .service_builder(&name)
        .publish_subscribe::<JointCommand>()
        .create_with_attributes(
            &AttributeSpecifier::new()
                .define(&key, &AttributeValue::try_from("99").unwrap())
                .unwrap(),
        )
        .unwrap();
    let err = Client::connect(&prefix).err().expect("refused");
    assert_eq!(
        err,
        ConnectError::AbiMismatch {
            kind: ServiceKind::Command,
            daemon: Some(99)
        }
    );
    assert!(err.to_string().contains("ABI version 99"), "{err}");

    // The right ABI attribute but another payload type.
    let prefix = format!("motiongen-test/othertype-{}", std::process::id());
    let name = ServiceName::new(&format!("{prefix}/command")).unwrap();
    let _svc2 = node
        .service_builder(&name)
        .publish_subscribe::<u64>()
        .create_with_attributes(
            &AttributeSpecifier::new()
                .define(
                    &key,
                    &AttributeValue::try_from(ABI_VERSION.to_string().as_str()).unwrap(),
                )
                .unwrap(),
        )
        .unwrap();
    let err = Client::connect(&prefix).err().expect("refused");
    assert_eq!(
        err,
        ConnectError::TypeMismatch {
            kind: ServiceKind::Command,
            found_size: 8
        }
    );
}

#[test]
fn a_second_daemon_on_the_same_prefix_is_refused() {
    let cfg = test_config("twice");
    let first = Daemon::start(&cfg, EchoController::new(no_hook)).expect("first starts");
    let second = Daemon::start(&cfg, EchoController::new(no_hook));
    assert_eq!(
        second.err().map(|e| e.to_string()),
        Some(motiongen_daemon::StartError::AnotherDaemon.to_string())
    );
    let (s, _) = first.shutdown();
    assert_eq!(s.state, DaemonState::Stopped as u32);
}
