//! Host-side live-data client: a UDP socket connected to the glasses, keep-alives
//! when due, and datagram reception with a timeout.
//!
//! The socket is `connect`ed to the glasses' address, so datagrams from anyone else
//! are dropped by the kernel, and an ICMP port-unreachable (nothing listening: the
//! glasses' service is down, or the emulator is unplugged) surfaces as
//! [`TobiiDriverError::Unreachable`] from a later [`TobiiDriver::recv`]. The socket stays
//! usable: keep calling `recv` and data resumes once the device is back (the driver
//! keeps sending keep-alives).

use super::codec::{
    keep_alive, keep_alive_stop, parse_datagram, session_key, Packet, ParseError, KEEP_ALIVE_INTERVAL,
};
use std::io;
use std::net::{IpAddr, Ipv4Addr, Ipv6Addr, SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

/// Errors from the driver.
#[derive(Debug, thiserror::Error)]
pub enum TobiiDriverError {
    /// A socket call failed.
    #[error("udp socket: {0}")]
    Io(#[from] io::Error),
    /// The glasses' port is closed (ICMP port unreachable).
    #[error("nothing listening at {device}")]
    Unreachable {
        /// The glasses' address.
        device: SocketAddr,
    },
}

/// Result alias for driver calls.
pub type Result<T, E = TobiiDriverError> = std::result::Result<T, E>;

/// One received datagram.
#[derive(Clone, Debug, PartialEq)]
pub struct Datagram {
    /// When it was received (host clock).
    pub received: Instant,
    /// Its packets, or why they could not be decoded.
    pub packets: Vec<Result<Packet, ParseError>>,
}

/// Counters of a driver.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DriverStats {
    /// Keep-alives sent.
    pub keep_alives: u64,
    /// Datagrams received.
    pub datagrams: u64,
    /// Packets decoded.
    pub packets: u64,
    /// Lines that failed to decode.
    pub errors: u64,
}

/// Live-data client for one pair of glasses.
#[derive(Debug)]
pub struct TobiiDriver {
    socket: UdpSocket,
    device: SocketAddr,
    key: String,
    interval: Duration,
    last_keep_alive: Option<Instant>,
    paused: bool,
    stats: DriverStats,
    buf: Vec<u8>,
}

impl TobiiDriver {
    /// Binds an ephemeral port (on loopback if `device` is loopback, else on all
    /// interfaces) and connects it to `device`, with a fresh session key.
    pub fn open(device: SocketAddr) -> Result<TobiiDriver> {
        let ip = match (device.ip().is_loopback(), device.ip()) {
            (true, IpAddr::V4(_)) => IpAddr::V4(Ipv4Addr::LOCALHOST),
            (true, IpAddr::V6(_)) => IpAddr::V6(Ipv6Addr::LOCALHOST),
            (false, IpAddr::V4(_)) => IpAddr::V4(Ipv4Addr::UNSPECIFIED),
            (false, IpAddr::V6(_)) => IpAddr::V6(Ipv6Addr::UNSPECIFIED),
        };
        TobiiDriver::open_with(device, SocketAddr::new(ip, 0), session_key(&mut rand::thread_rng()))
    }

    /// Binds `bind`, connects to `device` and uses `key` as the session key.
    pub fn open_with(device: SocketAddr, bind: SocketAddr, key: String) -> Result<TobiiDriver> {
        let socket = UdpSocket::bind(bind)?;
        socket.connect(device)?;
        Ok(TobiiDriver {
            socket,
            device,
            key,
            interval: KEEP_ALIVE_INTERVAL,
            last_keep_alive: None,
            paused: false,
            stats: DriverStats::default(),
            buf: vec![0u8; 65_536],
        })
    }

    /// The glasses' address.
    pub fn device(&self) -> SocketAddr {
        self.device
    }

    /// Points the socket at another address (e.g. after a replug on a new port) and
    /// makes the next keep-alive due at once.
    pub fn reconnect(&mut self, device: SocketAddr) -> Result<()> {
        self.socket.connect(device)?;
        self.device = device;
        self.last_keep_alive = None;
        Ok(())
    }

    /// The local address of the socket.
    pub fn local_addr(&self) -> Result<SocketAddr> {
        Ok(self.socket.local_addr()?)
    }

    /// The session key.
    pub fn key(&self) -> &str {
        &self.key
    }

    /// Changes the keep-alive interval (default [`KEEP_ALIVE_INTERVAL`]).
    pub fn set_keep_alive_interval(&mut self, interval: Duration) {
        self.interval = interval;
    }

    /// Counters so far.
    pub fn stats(&self) -> DriverStats {
        self.stats
    }

    /// Sends a keep-alive now.
    pub fn send_keep_alive(&mut self) -> Result<()> {
        self.last_keep_alive = Some(Instant::now());
        match self.socket.send(&keep_alive(&self.key)) {
            Ok(_) => {
                self.stats.keep_alives += 1;
                Ok(())
            }
            Err(e) => Err(self.map_err(e)),
        }
    }

    /// Sends a keep-alive if one is due (and the driver is not stopped); returns whether it did.
    pub fn tick(&mut self) -> Result<bool> {
        let due = !self.paused && self.last_keep_alive.is_none_or(|t| t.elapsed() >= self.interval);
        if due {
            self.send_keep_alive()?;
        }
        Ok(due)
    }

    /// Time until the next keep-alive is due.
    fn until_keep_alive(&self) -> Duration {
        if self.paused {
            return Duration::MAX;
        }
        self.last_keep_alive.map_or(Duration::ZERO, |t| self.interval.saturating_sub(t.elapsed()))
    }

    fn map_err(&self, e: io::Error) -> TobiiDriverError {
        if e.kind() == io::ErrorKind::ConnectionRefused {
            TobiiDriverError::Unreachable { device: self.device }
        } else {
            TobiiDriverError::Io(e)
        }
    }

    /// Waits up to `timeout` for a datagram, sending keep-alives as they fall due.
    ///
    /// `Ok(None)` on timeout.
    pub fn recv(&mut self, timeout: Duration) -> Result<Option<Datagram>> {
        let deadline = Instant::now() + timeout;
        loop {
            self.tick()?;
            let now = Instant::now();
            if now >= deadline && timeout > Duration::ZERO {
                return Ok(None);
            }
            let wait = deadline.saturating_duration_since(now).min(self.until_keep_alive());
            self.socket.set_read_timeout(Some(wait.max(Duration::from_millis(1))))?;
            match self.socket.recv(&mut self.buf) {
                Ok(n) => {
                    let packets = parse_datagram(&self.buf[..n]);
                    self.stats.datagrams += 1;
                    for p in &packets {
                        match p {
                            Ok(_) => self.stats.packets += 1,
                            Err(_) => self.stats.errors += 1,
                        }
                    }
                    return Ok(Some(Datagram { received: Instant::now(), packets }));
                }
                Err(e)
                    if matches!(
                        e.kind(),
                        io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut | io::ErrorKind::Interrupted
                    ) =>
                {
                    if timeout == Duration::ZERO {
                        return Ok(None);
                    }
                }
                Err(e) => return Err(self.map_err(e)),
            }
        }
    }

    /// Starts (or resumes) the stream: sends a keep-alive now and from then on when due.
    ///
    /// A new driver is started: its first [`TobiiDriver::tick`] or
    /// [`TobiiDriver::recv`] sends the first keep-alive.
    pub fn start(&mut self) -> Result<()> {
        self.paused = false;
        self.send_keep_alive()
    }

    /// Tells the glasses to stop sending (`"op":"stop"`) and stops the keep-alives
    /// until [`TobiiDriver::start`].
    pub fn stop(&mut self) -> Result<()> {
        self.paused = true;
        match self.socket.send(&keep_alive_stop(&self.key)) {
            Ok(_) => Ok(()),
            Err(e) => Err(self.map_err(e)),
        }
    }
}
