//! The Lab Streaming Layer (LSL), spoken natively so liblsl peers (pylsl, LabRecorder,
//! an EEG amplifier's app) interoperate with the box: discovery over UDP, the TCP data
//! feed (protocol 1.10) and the time-correction service.
//!
//! - [`protocol`]: the wire formats, no I/O;
//! - [`outlet`]: streams the box offers (discovery responder, service port, feeds);
//! - [`inlet`]: finding a stream on the network, reading its feed, measuring its clock offset.
//!
//! LSL's clock (`local_clock`) is `CLOCK_MONOTONIC` in seconds on Linux (liblsl uses
//! `std::chrono::steady_clock`), so outlets and inlets on one machine share it.

pub mod inlet;
pub mod outlet;
pub mod protocol;

use std::net::{IpAddr, Ipv4Addr};
use std::time::Instant;

/// The port every LSL stream's discovery responder listens on (`[ports] MulticastPort`).
pub const MULTICAST_PORT: u16 = 16571;
/// The first port of the range streams bind their service and data ports in (`BasePort`).
pub const BASE_PORT: u16 = 16572;
/// How many ports the range has (`PortRange`); unicast resolvers query all of them.
pub const PORT_RANGE: u16 = 32;
/// liblsl's default discovery groups: site scope, link scope (`api_config.cpp`).
pub const MULTICAST_GROUPS: [Ipv4Addr; 3] =
    [Ipv4Addr::new(239, 255, 172, 215), Ipv4Addr::new(224, 0, 0, 183), Ipv4Addr::new(224, 0, 0, 1)];

/// liblsl's `local_clock()`: `CLOCK_MONOTONIC` in seconds.
pub fn local_clock() -> f64 {
    match nix::time::clock_gettime(nix::time::ClockId::CLOCK_MONOTONIC) {
        Ok(t) => t.tv_sec() as f64 + t.tv_nsec() as f64 * 1e-9,
        Err(_) => 0.0,
    }
}

/// The LSL time of an `Instant` taken on this machine.
pub fn lsl_time_of(instant: Instant) -> f64 {
    let now = Instant::now();
    let lsl_now = local_clock();
    if instant <= now {
        lsl_now - now.duration_since(instant).as_secs_f64()
    } else {
        lsl_now + instant.duration_since(now).as_secs_f64()
    }
}

/// Maps a session's clock (UTC-anchored monotonic ns) to LSL time and back.
#[derive(Debug, Clone, Copy)]
pub struct LslTimeMap {
    /// Session nanoseconds at LSL time 0.
    base_ns: f64,
}

impl LslTimeMap {
    pub fn new(clock: &crate::clock::SessionClock) -> Self {
        let now = Instant::now();
        let session_ns = clock.at(now) as f64;
        Self { base_ns: session_ns - lsl_time_of(now) * 1e9 }
    }

    pub fn to_lsl(&self, session_ns: u64) -> f64 {
        (session_ns as f64 - self.base_ns) / 1e9
    }

    /// Session nanoseconds of an LSL time of this machine (0 before the epoch).
    pub fn to_session_ns(&self, lsl_seconds: f64) -> u64 {
        let ns = self.base_ns + lsl_seconds * 1e9;
        if ns.is_finite() && ns > 0.0 {
            ns.round() as u64
        } else {
            0
        }
    }
}

/// This machine's name, as streams report it (`hostname`).
pub fn hostname() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "graspdb".to_string())
}

/// Where unicast discovery goes besides the multicast groups (`[lab] KnownPeers`).
pub fn loopback() -> IpAddr {
    IpAddr::V4(Ipv4Addr::LOCALHOST)
}
