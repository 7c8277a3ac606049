//! iceoryx2 wiring: nodes, the three services with their QoS and ABI attribute, stale-node
//! cleanup.
//!
//! Every port is created by the thread that uses it (the `ipc::Service` ports are
//! single-threaded); this module only builds them. Cold path only: creating nodes, services and
//! ports allocates and does I/O.

use crate::error::StartError;
use core::fmt::Debug;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory;
use motiongen_ipc::{abi_attribute, qos, ServiceKind, ServiceNames};

/// A publish-subscribe service handle of payload `T` (no user header).
pub type Factory<T> = PortFactory<ipc::Service, T, ()>;

/// A node that installs no signal handlers (the daemon handles SIGTERM/SIGINT itself).
/// Names longer than iceoryx2's 128-byte limit are cut (names are informational only).
pub fn create_node(name: &str) -> Result<Node<ipc::Service>, StartError> {
    let mut end = name.len().min(iceoryx2::constants::MAX_NODE_NAME_LENGTH);
    while !name.is_char_boundary(end) {
        end -= 1;
    }
    let name = NodeName::new(&name[..end]).map_err(|_| StartError::Node)?;
    NodeBuilder::new()
        .name(&name)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|_| StartError::Node)
}

/// Open the service of `kind`, or create it with the QoS of [`motiongen_ipc::qos`] and the
/// ABI attribute. Opening verifies the ABI attribute and the payload type.
pub fn open_or_create<T: Debug + ZeroCopySend>(
    node: &Node<ipc::Service>,
    names: &ServiceNames,
    kind: ServiceKind,
) -> Result<Factory<T>, StartError> {
    let q = qos::of(kind);
    let name = ServiceName::new(names.get(kind))
        .map_err(|_| StartError::Prefix(motiongen_ipc::NameError::TooLong))?;
    node.service_builder(&name)
        .publish_subscribe::<T>()
        .history_size(q.history_size)
        .subscriber_max_buffer_size(q.subscriber_max_buffer_size)
        .subscriber_max_borrowed_samples(q.subscriber_max_borrowed_samples)
        .max_publishers(q.max_publishers)
        .max_subscribers(q.max_subscribers)
        .max_nodes(q.max_nodes)
        .enable_safe_overflow(q.safe_overflow)
        .open_or_create_with_attributes(&abi_attribute())
        .map_err(|error| StartError::Service { kind, error })
}
