//! systemd readiness and watchdog notifications (`sd_notify` protocol), without libsystemd.
//!
//! A datagram with `READY=1`, `WATCHDOG=1`, `STOPPING=1` or `STATUS=...` to the unix socket in
//! `$NOTIFY_SOCKET` (a path, or an abstract name starting with `@`). Without that variable all
//! calls are no-ops. The daemon's supervisor thread uses this; the loop thread never does.

use std::os::unix::net::{SocketAddr, UnixDatagram};
use std::time::Duration;

/// A connection to systemd's notification socket, or nothing.
pub struct Notifier {
    target: Option<(UnixDatagram, SocketAddr)>,
}

impl Notifier {
    /// From `$NOTIFY_SOCKET`; a no-op notifier if it is unset or unusable.
    pub fn from_env() -> Self {
        match std::env::var("NOTIFY_SOCKET") {
            Ok(p) if !p.is_empty() => Self::new(&p),
            _ => Self { target: None },
        }
    }

    /// For an explicit socket address (`@name` = abstract).
    pub fn new(socket: &str) -> Self {
        let addr = if let Some(abstract_name) = socket.strip_prefix('@') {
            use std::os::linux::net::SocketAddrExt;
            SocketAddr::from_abstract_name(abstract_name.as_bytes())
        } else {
            SocketAddr::from_pathname(socket)
        };
        let target = match (UnixDatagram::unbound(), addr) {
            (Ok(sock), Ok(addr)) => Some((sock, addr)),
            _ => None,
        };
        Self { target }
    }

    /// Whether a socket is configured.
    pub fn is_active(&self) -> bool {
        self.target.is_some()
    }

    /// Send one notification, e.g. `"READY=1"`. Returns whether it was sent.
    pub fn notify(&self, msg: &str) -> bool {
        match &self.target {
            Some((sock, addr)) => sock.send_to_addr(msg.as_bytes(), addr).is_ok(),
            None => false,
        }
    }
}

/// The watchdog interval systemd expects for this process (`$WATCHDOG_USEC`, honouring
/// `$WATCHDOG_PID`), or `None` if the watchdog is off.
pub fn watchdog_interval() -> Option<Duration> {
    if let Ok(pid) = std::env::var("WATCHDOG_PID") {
        if pid.trim().parse::<u32>().ok() != Some(std::process::id()) {
            return None;
        }
    }
    let usec: u64 = std::env::var("WATCHDOG_USEC").ok()?.trim().parse().ok()?;
    (usec > 0).then(|| Duration::from_micros(usec))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn notifications_reach_a_path_socket() {
        let dir = std::env::temp_dir().join(format!("mg-notify-{}", std::process::id()));
        let _ = std::fs::remove_file(&dir);
        let server = UnixDatagram::bind(&dir).unwrap();
        let n = Notifier::new(dir.to_str().unwrap());
        assert!(n.notify("READY=1"));
        let mut buf = [0u8; 64];
        let len = server.recv(&mut buf).unwrap();
        assert_eq!(&buf[..len], b"READY=1");
        let _ = std::fs::remove_file(&dir);
    }

    #[test]
    fn notifications_reach_an_abstract_socket() {
        use std::os::linux::net::SocketAddrExt;
        let name = format!("mg-notify-abstract-{}", std::process::id());
        let addr = SocketAddr::from_abstract_name(name.as_bytes()).unwrap();
        let server = UnixDatagram::bind_addr(&addr).unwrap();
        let n = Notifier::new(&format!("@{name}"));
        assert!(n.notify("WATCHDOG=1"));
        let mut buf = [0u8; 64];
        let len = server.recv(&mut buf).unwrap();
        assert_eq!(&buf[..len], b"WATCHDOG=1");
    }
}
