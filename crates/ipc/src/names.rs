//! Service names of one daemon instance, derived from a per-robot prefix.
//!
//! One daemon serves one robot under a prefix such as `motiongen/hexapod`; its services are
//! `{prefix}/setpoint`, `{prefix}/command` and `{prefix}/status`. The robot side's joint-state
//! service (start-up input, [`crate::ActuatorState`]) is named in the daemon config; its
//! conventional name is `{prefix}/`[`ACTUATOR_STATE_SUFFIX`]. This module only builds and
//! validates the strings; creating or opening the services is the daemon's and the client's job.

use core::fmt;
use iceoryx2::prelude::AttributeVerifier;
use iceoryx2::service::attribute::{AttributeKey, AttributeValue};

/// Key of the iceoryx2 service attribute that carries [`crate::ABI_VERSION`] (value: decimal).
pub const ABI_ATTRIBUTE_KEY: &str = "motiongen.abi_version";

/// The attribute every motiongen service carries, as an iceoryx2 verifier:
/// [`ABI_ATTRIBUTE_KEY`] = [`crate::ABI_VERSION`] in decimal. Creating a service with it defines
/// the attribute; opening with it requires it.
pub fn abi_attribute() -> AttributeVerifier {
    let key = AttributeKey::try_from(ABI_ATTRIBUTE_KEY).expect("constant key fits");
    let value = AttributeValue::try_from(crate::ABI_VERSION.to_string().as_str())
        .expect("a decimal u32 fits");
    AttributeVerifier::new()
        .require(&key, &value)
        .expect("one attribute fits")
}

/// Suffix of the robot-info service `{prefix}/robot_info` (also [`ServiceKind::RobotInfo`]).
pub const ROBOT_INFO_SUFFIX: &str = "robot_info";

/// Suffix of the conventional joint-state service name `{prefix}/actuator_state`.
pub const ACTUATOR_STATE_SUFFIX: &str = "actuator_state";

/// Longest prefix accepted: iceoryx2 allows 255 bytes per service name, minus "/setpoint".
pub const MAX_PREFIX_LEN: usize = 255 - "/setpoint".len();

/// The services of a daemon.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ServiceKind {
    /// Client → daemon task setpoints.
    Setpoint,
    /// Daemon → clients joint commands.
    Command,
    /// Daemon → clients status record.
    Status,
    /// Daemon → clients robot description (ABI 4).
    RobotInfo,
    /// Client → daemon path-job requests (ABI 5).
    Job,
    /// Daemon → clients answers to path-job requests (ABI 5).
    JobReply,
}

impl ServiceKind {
    /// The suffix after the prefix.
    pub const fn suffix(self) -> &'static str {
        match self {
            Self::Setpoint => "setpoint",
            Self::Command => "command",
            Self::Status => "status",
            Self::RobotInfo => ROBOT_INFO_SUFFIX,
            Self::Job => "job",
            Self::JobReply => "job_reply",
        }
    }
}

/// Why a prefix was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NameError {
    /// The prefix is empty.
    Empty,
    /// The prefix is longer than [`MAX_PREFIX_LEN`] bytes.
    TooLong,
    /// The prefix contains a character outside `[A-Za-z0-9_.-/]`, or starts or ends with `/`,
    /// or contains `//`.
    InvalidCharacter,
}

impl fmt::Display for NameError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Empty => write!(f, "the service prefix is empty"),
            Self::TooLong => write!(
                f,
                "the service prefix is longer than {MAX_PREFIX_LEN} bytes"
            ),
            Self::InvalidCharacter => write!(
                f,
                "the service prefix may only contain A-Z a-z 0-9 _ . - and single inner '/'"
            ),
        }
    }
}

impl std::error::Error for NameError {}

/// The validated names of one daemon's services.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ServiceNames {
    prefix: String,
    setpoint: String,
    command: String,
    status: String,
    robot_info: String,
    job: String,
    job_reply: String,
}

impl ServiceNames {
    /// Validate `prefix` and derive the three names.
    pub fn new(prefix: &str) -> Result<Self, NameError> {
        if prefix.is_empty() {
            return Err(NameError::Empty);
        }
        if prefix.len() > MAX_PREFIX_LEN {
            return Err(NameError::TooLong);
        }
        let chars_ok = prefix
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'_' | b'.' | b'-' | b'/'));
        if !chars_ok || prefix.starts_with('/') || prefix.ends_with('/') || prefix.contains("//") {
            return Err(NameError::InvalidCharacter);
        }
        let name = |kind: ServiceKind| format!("{prefix}/{}", kind.suffix());
        Ok(Self {
            prefix: prefix.to_owned(),
            setpoint: name(ServiceKind::Setpoint),
            command: name(ServiceKind::Command),
            status: name(ServiceKind::Status),
            robot_info: name(ServiceKind::RobotInfo),
            job: name(ServiceKind::Job),
            job_reply: name(ServiceKind::JobReply),
        })
    }

    /// The prefix as given.
    pub fn prefix(&self) -> &str {
        &self.prefix
    }

    /// The conventional joint-state service name `{prefix}/actuator_state` (the daemon uses
    /// whatever name its config gives; this is the suggested one). May exceed iceoryx2's
    /// 255-byte limit for prefixes longer than 239 bytes; the daemon's config check refuses that.
    pub fn actuator_state(&self) -> String {
        format!("{}/{ACTUATOR_STATE_SUFFIX}", self.prefix)
    }

    /// The full service name of `kind`.
    pub fn get(&self, kind: ServiceKind) -> &str {
        match kind {
            ServiceKind::Setpoint => &self.setpoint,
            ServiceKind::Command => &self.command,
            ServiceKind::Status => &self.status,
            ServiceKind::RobotInfo => &self.robot_info,
            ServiceKind::Job => &self.job,
            ServiceKind::JobReply => &self.job_reply,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_follow_the_prefix() {
        let n = ServiceNames::new("motiongen/hexapod-1").unwrap();
        assert_eq!(n.get(ServiceKind::Setpoint), "motiongen/hexapod-1/setpoint");
        assert_eq!(n.get(ServiceKind::Command), "motiongen/hexapod-1/command");
        assert_eq!(n.get(ServiceKind::Status), "motiongen/hexapod-1/status");
        assert_eq!(
            n.get(ServiceKind::RobotInfo),
            "motiongen/hexapod-1/robot_info"
        );
        assert_eq!(n.actuator_state(), "motiongen/hexapod-1/actuator_state");
    }

    #[test]
    fn bad_prefixes_are_refused() {
        assert_eq!(ServiceNames::new(""), Err(NameError::Empty));
        assert_eq!(ServiceNames::new("/a"), Err(NameError::InvalidCharacter));
        assert_eq!(ServiceNames::new("a/"), Err(NameError::InvalidCharacter));
        assert_eq!(ServiceNames::new("a//b"), Err(NameError::InvalidCharacter));
        assert_eq!(ServiceNames::new("a b"), Err(NameError::InvalidCharacter));
        assert_eq!(ServiceNames::new(&"a".repeat(300)), Err(NameError::TooLong));
    }
}
