//! The daemon's start-up error: one small `Copy` enum, one variant per way start-up can fail.

use crate::supervise::ThreadKind;
use core::fmt;
use iceoryx2::port::publisher::PublisherCreateError;
use iceoryx2::port::subscriber::SubscriberCreateError;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenOrCreateError;
use motiongen_ipc::{NameError, ServiceKind};

/// Why the daemon could not start.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StartError {
    /// The configured service prefix is not a valid name.
    Prefix(NameError),
    /// An iceoryx2 node could not be created.
    Node,
    /// A service could not be created or opened (e.g. it exists with another ABI or QoS).
    Service {
        /// Which service.
        kind: ServiceKind,
        /// iceoryx2's reason.
        error: PublishSubscribeOpenOrCreateError,
    },
    /// The setpoint subscriber could not be created.
    Subscriber(SubscriberCreateError),
    /// A publisher could not be created.
    Publisher {
        /// Which service.
        kind: ServiceKind,
        /// iceoryx2's reason.
        error: PublisherCreateError,
    },
    /// Another live daemon already publishes commands under this prefix.
    AnotherDaemon,
    /// A thread could not be spawned or died during its set-up.
    Thread,
    /// The loop did not execute its first period within the start-up timeout.
    LoopNotRunning,
    /// The loop thread ended on its own while running (not by a stop request).
    LoopEnded,
    /// Another thread the daemon needs ended on its own while running.
    ThreadEnded(ThreadKind),
}

impl fmt::Display for StartError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Prefix(e) => write!(f, "invalid service prefix: {e}"),
            Self::Node => write!(f, "cannot create an iceoryx2 node"),
            Self::Service { kind, error } => {
                write!(
                    f,
                    "cannot create or open the {} service: {error:?}",
                    kind.suffix()
                )
            }
            Self::Subscriber(e) => write!(f, "cannot create the setpoint subscriber: {e:?}"),
            Self::Publisher { kind, error } => {
                write!(
                    f,
                    "cannot create the {} publisher: {error:?}",
                    kind.suffix()
                )
            }
            Self::AnotherDaemon => write!(
                f,
                "another daemon already publishes commands under this service prefix"
            ),
            Self::Thread => write!(f, "a daemon thread could not be started"),
            Self::LoopNotRunning => write!(f, "the loop did not start within the timeout"),
            Self::LoopEnded => write!(f, "the loop thread ended on its own"),
            Self::ThreadEnded(k) => write!(f, "the {} thread ended on its own", k.name()),
        }
    }
}

impl std::error::Error for StartError {}
