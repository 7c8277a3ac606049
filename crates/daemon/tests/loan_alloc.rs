//! Measures what iceoryx2 0.10 allocates on the publish and receive paths, with a counting
//! global allocator and real shared memory. This is the fact behind the daemon's publishing
//! design (crates/daemon/README.md): `loan_uninit()` heap-allocates one 48-byte block per call,
//! so the loop thread hands commands to a publisher thread instead of publishing itself,
//! while `receive()` + dropping the sample allocates nothing and stays on the loop thread.

#[path = "common/counting.rs"]
mod counting;

use iceoryx2::prelude::*;
use motiongen_ipc::{JointCommand, TaskSetpoint};

#[global_allocator]
static ALLOC: counting::Counting = counting::Counting;

const N: usize = 1000;

fn measure(f: impl FnOnce()) -> (usize, Vec<usize>) {
    counting::reset();
    counting::set_counting(true);
    f();
    counting::set_counting(false);
    (counting::count(), counting::sizes())
}

#[test]
fn loan_uninit_allocates_48_bytes_and_receive_nothing() {
    let node = NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .unwrap();
    let name = ServiceName::new(&format!("motiongen-test/loan-{}", std::process::id())).unwrap();
    let service = node
        .service_builder(&name)
        .publish_subscribe::<JointCommand>()
        .subscriber_max_buffer_size(16)
        .open_or_create()
        .unwrap();
    let publisher = service.publisher_builder().create().unwrap();
    let subscriber = service
        .subscriber_builder()
        .buffer_size(16)
        .create()
        .unwrap();
    for _ in 0..20 {
        publisher.send_copy(JointCommand::EMPTY).unwrap();
        while subscriber.receive().unwrap().is_some() {}
    }

    let mut loan = (0, Vec::new());
    let mut send = (0, Vec::new());
    let mut recv = (0, Vec::new());
    let mut received = 0;
    for i in 0..N {
        let mut sample = None;
        let l = measure(|| sample = Some(publisher.loan_uninit().unwrap()));
        let mut cmd = JointCommand::EMPTY;
        cmd.sequence = i as u64;
        let s = measure(|| {
            sample.take().unwrap().write_payload(cmd).send().unwrap();
        });
        let r = measure(|| {
            while let Some(sample) = subscriber.receive().unwrap() {
                received += usize::from(sample.payload().sequence == i as u64);
            }
        });
        loan.0 += l.0;
        send.0 += s.0;
        recv.0 += r.0;
        if i == 0 {
            (loan.1, send.1, recv.1) = (l.1, s.1, r.1);
        }
    }
    println!(
        "per {N} calls: loan_uninit {} allocations (first call's sizes {:?}), \
         write_payload+send {} ({:?}), receive+drop {} ({:?})",
        loan.0, loan.1, send.0, send.1, recv.0, recv.1
    );
    assert_eq!(received, N);
    assert_eq!(loan.0, N, "one allocation per loan_uninit");
    assert_eq!(loan.1, vec![48], "of 48 bytes");
    assert_eq!(send.0, 0, "send allocates nothing");
    assert_eq!(recv.0, 0, "receive and sample drop allocate nothing");

    // The same holds for the setpoint type on the subscriber side the loop uses.
    let name = ServiceName::new(&format!("motiongen-test/loan-sp-{}", std::process::id())).unwrap();
    let service = node
        .service_builder(&name)
        .publish_subscribe::<TaskSetpoint>()
        .open_or_create()
        .unwrap();
    let publisher = service.publisher_builder().create().unwrap();
    let subscriber = service.subscriber_builder().create().unwrap();
    let sp = TaskSetpoint::new(
        1,
        0,
        motiongen_ipc::SetpointMode::Track,
        [0.0; 5],
        [0.0; 5],
        [0.0; 5],
    );
    publisher.send_copy(sp).unwrap();
    while subscriber.receive().unwrap().is_some() {}
    publisher.send_copy(sp).unwrap();
    let r = measure(|| while subscriber.receive().unwrap().is_some() {});
    assert_eq!(r.0, 0, "{}", counting::report());
}
