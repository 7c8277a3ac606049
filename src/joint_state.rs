//! The robot's measured state at start-up: the joint-state service (`motiongen.ActuatorState`)
//! read continuously until a valid sample at rest arrives (docs/ABI.md, "Joint-state
//! service"; the numbers are `motiongen_ipc::drive`'s).
//!
//! [`RestDetector`] is the at-rest rule on its own (no I/O, testable); [`read_at_rest`] runs it
//! on the service with its own short-lived iceoryx2 node, says why it waits through the
//! daemon's [`StartupWait`] (state `waiting-for-robot`, reason `codes::WAITING_*`) and refuses by
//! name after the timeout. [`open_service`] is the one place the service's QoS and ABI attribute
//! are applied, for the reader and for writers (`motiongen sim-drive`, tests).
//!
//! Cold path only: it allocates, sleeps and does I/O; never call it from the loop thread.

use crate::app_config::JointStateSource;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory;
use iceoryx2::service::port_factory::PortFactory as _;
use motiongen_daemon::StartupWait;
use motiongen_ipc::codes::{
    WAITING_INVALID_JOINT_STATE, WAITING_NO_JOINT_STATE, WAITING_ROBOT_MOVING,
};
use motiongen_ipc::drive::{
    REST_MIN_SAMPLES, REST_TOLERANCE_M, REST_TOLERANCE_RAD, REST_WINDOW_NS,
};
use motiongen_ipc::{qos, ActuatorState, ABI_VERSION, N_ACTUATED_MAX};
use nalgebra::Vector6;
use std::collections::VecDeque;
use std::time::{Duration, Instant};

/// The joint-state service handle.
pub type JointStateService = PortFactory<ipc::Service, ActuatorState, ()>;

/// Open or create the joint-state service `name` with the ABI's QoS and ABI attribute. The
/// error names what is wrong with an existing service (payload type, attribute).
pub fn open_service(node: &Node<ipc::Service>, name: &str) -> Result<JointStateService, String> {
    use iceoryx2::service::builder::publish_subscribe::{
        PublishSubscribeOpenError as O, PublishSubscribeOpenOrCreateError as E,
    };
    let sn = ServiceName::new(name).map_err(|e| format!("invalid name: {e:?}"))?;
    let q = qos::ACTUATOR_STATE;
    node.service_builder(&sn)
        .publish_subscribe::<ActuatorState>()
        .history_size(q.history_size)
        .subscriber_max_buffer_size(q.subscriber_max_buffer_size)
        .subscriber_max_borrowed_samples(q.subscriber_max_borrowed_samples)
        .max_publishers(q.max_publishers)
        .max_subscribers(q.max_subscribers)
        .max_nodes(q.max_nodes)
        .enable_safe_overflow(q.safe_overflow)
        .open_or_create_with_attributes(&motiongen_ipc::abi_attribute())
        .map_err(|e| match e {
            E::PublishSubscribeOpenError(O::IncompatibleTypes) => format!(
                "the service exists with another payload type than 'motiongen.ActuatorState' ({} bytes)",
                core::mem::size_of::<ActuatorState>()
            ),
            E::PublishSubscribeOpenError(O::IncompatibleAttributes) => {
                format!("the service lacks the attribute motiongen.abi_version = {ABI_VERSION}")
            }
            e => format!("cannot open or create the service: {e:?}"),
        })
}

/// A node that installs no signal handlers (the daemon and the drive handle signals).
pub fn node(name: &str) -> Result<Node<ipc::Service>, String> {
    NodeName::new(name)
        .ok()
        .and_then(|n| {
            NodeBuilder::new()
                .name(&n)
                .signal_handling_mode(SignalHandlingMode::Disabled)
                .create::<ipc::Service>()
                .ok()
        })
        .ok_or_else(|| "cannot create an iceoryx2 node".to_string())
}

/// What a joint-state sample's six values may be (the actuators' position limits) and how the
/// at-rest band applies to them.
#[derive(Clone, Copy, Debug)]
pub struct ActuatorRange {
    /// Lower position limit per actuator.
    pub min: [f64; 6],
    /// Upper position limit per actuator.
    pub max: [f64; 6],
    /// "m" (prismatic, the hexapod's legs) or "rad" (revolute, an arm's joints).
    pub unit: &'static str,
    /// "stroke" or "joint", for messages.
    pub what: &'static str,
}

impl ActuatorRange {
    /// The at-rest band of these actuators (`drive::REST_TOLERANCE_M` or `_RAD`).
    pub fn rest_tolerance(&self) -> f64 {
        if self.unit == "m" {
            REST_TOLERANCE_M
        } else {
            REST_TOLERANCE_RAD
        }
    }

    /// `Ok(θ)` for a valid sample, else the reason.
    pub fn check(&self, s: &ActuatorState) -> Result<Vector6<f64>, String> {
        if s.abi_version != ABI_VERSION {
            return Err(format!(
                "abi_version {} (expected {ABI_VERSION})",
                s.abi_version
            ));
        }
        if s.n_actuated as usize != N_ACTUATED_MAX {
            return Err(format!(
                "n_actuated {} (the robot has {N_ACTUATED_MAX})",
                s.n_actuated
            ));
        }
        for (i, &t) in s.theta.iter().enumerate() {
            if !t.is_finite() {
                return Err(format!("theta[{i}] = {t} is not finite"));
            }
            if t < self.min[i] || t > self.max[i] {
                return Err(format!(
                    "theta[{i}] = {t} {} is outside the {} limits [{}, {}] {}",
                    self.unit, self.what, self.min[i], self.max[i], self.unit
                ));
            }
        }
        Ok(Vector6::from_column_slice(&s.theta))
    }
}

/// The verdict of the at-rest rule.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Rest {
    /// At rest; the newest sample (θ and its `sequence`).
    AtRest(Vector6<f64>, u64),
    /// Not yet a full window of valid samples (`n` inside it).
    TooFew(usize),
    /// Actuator `actuator` spans `spread` (m or rad) inside the window.
    Moving {
        /// Index of the actuator that moved most.
        actuator: usize,
        /// Its max − min over the window.
        spread: f64,
    },
}

/// The at-rest rule of `motiongen_ipc::drive`: the valid samples received in the last
/// [`REST_WINDOW_NS`] number at least [`REST_MIN_SAMPLES`], the first valid sample is at least
/// one window old, and every actuator's max − min over them is within the tolerance.
pub struct RestDetector {
    tolerance: f64,
    first_ns: Option<u64>,
    samples: VecDeque<(u64, Vector6<f64>, u64)>,
}

impl RestDetector {
    /// A detector with the band `tolerance` (m or rad, see [`ActuatorRange::rest_tolerance`]).
    pub fn new(tolerance: f64) -> Self {
        Self {
            tolerance,
            first_ns: None,
            samples: VecDeque::new(),
        }
    }

    /// A valid sample `theta` (with its `sequence`) received at `t_ns`.
    pub fn push(&mut self, t_ns: u64, theta: Vector6<f64>, sequence: u64) {
        self.first_ns.get_or_insert(t_ns);
        self.samples.push_back((t_ns, theta, sequence));
    }

    /// The verdict at `now_ns` (samples older than the window are dropped).
    pub fn verdict(&mut self, now_ns: u64) -> Rest {
        let from = now_ns.saturating_sub(REST_WINDOW_NS);
        while self.samples.front().is_some_and(|s| s.0 < from) {
            self.samples.pop_front();
        }
        let n = self.samples.len();
        let full = self
            .first_ns
            .is_some_and(|t| now_ns >= t.saturating_add(REST_WINDOW_NS));
        if n < REST_MIN_SAMPLES || !full {
            return Rest::TooFew(n);
        }
        let (mut worst, mut spread) = (0, 0.0f64);
        for i in 0..6 {
            let (lo, hi) = self
                .samples
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), s| {
                    (lo.min(s.1[i]), hi.max(s.1[i]))
                });
            if hi - lo > spread {
                (worst, spread) = (i, hi - lo);
            }
        }
        if spread > self.tolerance {
            return Rest::Moving {
                actuator: worst,
                spread,
            };
        }
        let (_, theta, seq) = self.samples[n - 1];
        Rest::AtRest(theta, seq)
    }
}

/// Read the joint-state service `src` until a valid sample at rest arrives (the newest one is
/// returned with its `sequence`), telling `wait` why it waits meanwhile. `Err` names the reason
/// (none received, with the number of connected publishers; the last rejected sample; the
/// actuator still moving) after `src.timeout_ms`, or the signal that ended the wait; the caller
/// adds the service.
pub fn read_at_rest(
    src: &JointStateSource,
    range: &ActuatorRange,
    wait: &StartupWait<'_>,
) -> Result<(Vector6<f64>, u64), String> {
    let t0 = Instant::now();
    let deadline = t0 + Duration::from_millis(src.timeout_ms);
    wait.waiting(WAITING_NO_JOINT_STATE);
    let pause = |wait: &StartupWait<'_>| {
        wait.sleep(Duration::from_millis(1))
            .map_err(|sig| format!("signal {sig} while waiting for the robot"))
    };
    let node = node("motiongen-joint-state")?;
    // The robot's publisher may be creating the service right now: retry until the deadline
    // (a wrong payload type or a missing attribute is final).
    let service = loop {
        match open_service(&node, &src.service) {
            Ok(s) => break s,
            Err(e) if e.starts_with("the service") || Instant::now() >= deadline => return Err(e),
            Err(_) => pause(wait)?,
        }
    };
    let sub = service
        .subscriber_builder()
        .buffer_size(qos::ACTUATOR_STATE.subscriber_buffer_size)
        .create()
        .map_err(|e| format!("cannot create a subscriber: {e:?}"))?;
    let mut rest = RestDetector::new(range.rest_tolerance());
    let (mut received, mut last_reject) = (0u64, None::<String>);
    loop {
        loop {
            match sub.receive() {
                Ok(Some(sample)) => {
                    received += 1;
                    let s = sample.payload();
                    match range.check(s) {
                        Ok(theta) => {
                            rest.push(motiongen_daemon::clock::monotonic_ns(), theta, s.sequence)
                        }
                        Err(e) => last_reject = Some(format!("sample {}: {e}", s.sequence)),
                    }
                }
                Ok(None) => break,
                Err(e) => {
                    last_reject = Some(format!("receive error {e:?}"));
                    break;
                }
            }
        }
        let verdict = rest.verdict(motiongen_daemon::clock::monotonic_ns());
        match verdict {
            Rest::AtRest(theta, seq) => {
                tracing::info!(
                    service = %src.service,
                    waited_ms = t0.elapsed().as_millis() as u64,
                    "the robot is at rest"
                );
                return Ok((theta, seq));
            }
            Rest::Moving { .. } => wait.waiting(WAITING_ROBOT_MOVING),
            Rest::TooFew(0) if last_reject.is_some() => wait.waiting(WAITING_INVALID_JOINT_STATE),
            Rest::TooFew(_) => {}
        }
        if Instant::now() >= deadline {
            let publishers = service.dynamic_config().number_of_publishers();
            return Err(match (verdict, last_reject) {
                (Rest::Moving { actuator, spread }, _) => format!(
                    "the robot did not come to rest within {} ms: actuator {actuator} moved {spread:.3e} {} in the last {} ms (at rest: at most {:e} {})",
                    src.timeout_ms,
                    range.unit,
                    REST_WINDOW_NS / 1_000_000,
                    range.rest_tolerance(),
                    range.unit
                ),
                (_, None) if received == 0 => format!(
                    "no sample received within {} ms ({publishers} publisher(s) connected; the \
                     robot side must publish motiongen.ActuatorState periodically)",
                    src.timeout_ms
                ),
                (Rest::TooFew(n), Some(r)) if n < REST_MIN_SAMPLES => format!(
                    "no valid sample at rest within {} ms ({received} received, {n} valid in the last {} ms; last rejected: {r})",
                    src.timeout_ms,
                    REST_WINDOW_NS / 1_000_000
                ),
                (Rest::TooFew(n), _) => format!(
                    "too few samples to tell rest within {} ms ({received} received, {n} valid in the last {} ms; at least {REST_MIN_SAMPLES} needed: publish every period)",
                    src.timeout_ms,
                    REST_WINDOW_NS / 1_000_000
                ),
                (Rest::AtRest(..), _) => unreachable!("returned above"),
            });
        }
        pause(wait)?;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn rest_needs_a_full_quiet_window() {
        let mut d = RestDetector::new(1e-6);
        let th = Vector6::repeat(0.8);
        for k in 0..60u64 {
            d.push(k * MS, th, k);
        }
        // 60 samples over 59 ms: the first is older than the window by 9 ms.
        assert_eq!(d.verdict(59 * MS), Rest::AtRest(th, 59));
        // Not yet: the first sample is younger than one window.
        let mut d = RestDetector::new(1e-6);
        for k in 0..40u64 {
            d.push(k * MS, th, k);
        }
        assert!(matches!(d.verdict(39 * MS), Rest::TooFew(_)));
    }

    #[test]
    fn a_decelerating_actuator_is_moving_until_it_stops() {
        let mut d = RestDetector::new(1e-6);
        // Leg 2 brakes from 0.1 m/s at 1 m/s² (100 ms), then holds.
        let (mut p, mut v) = (0.8f64, 0.1f64);
        let mut at_rest_at = None;
        for k in 0..300u64 {
            if v > 0.0 {
                let a = (v / 1e-3).min(1.0);
                p += v * 1e-3 - 0.5 * a * 1e-6;
                v -= a * 1e-3;
            }
            let mut th = Vector6::repeat(0.8);
            th[2] = p;
            d.push(k * MS, th, k);
            match d.verdict(k * MS) {
                Rest::AtRest(..) if at_rest_at.is_none() => at_rest_at = Some(k),
                Rest::Moving { actuator, .. } => assert_eq!(actuator, 2),
                _ => {}
            }
        }
        // At rest from 100 ms on; the window has to pass the last motion first.
        let k = at_rest_at.expect("at rest in the end");
        assert!((145..=152).contains(&k), "at rest at {k} ms");
    }
}
