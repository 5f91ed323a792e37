//! The fault-control handle and the state it shares with an emulator thread.

use std::collections::VecDeque;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

/// How long [`FaultHandle::unplug`] and [`FaultHandle::replug`] wait for the emulator thread.
pub const PLUG_TIMEOUT: Duration = Duration::from_secs(3);
/// Garbage waiting to be sent beyond this many bytes is dropped (and not counted as sent).
const MAX_PENDING_GARBAGE: usize = 1 << 20;

/// Where the host reaches an emulated device.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub enum Endpoint {
    /// A pty slave, e.g. `/dev/pts/7`.
    Pty(PathBuf),
    /// A UDP socket address.
    Udp(SocketAddr),
}

impl Endpoint {
    /// The pty path, if this is a pty.
    pub fn as_path(&self) -> Option<&Path> {
        match self {
            Endpoint::Pty(p) => Some(p),
            Endpoint::Udp(_) => None,
        }
    }

    /// The socket address, if this is UDP.
    pub fn as_socket_addr(&self) -> Option<SocketAddr> {
        match self {
            Endpoint::Pty(_) => None,
            Endpoint::Udp(a) => Some(*a),
        }
    }
}

/// Faults carried out so far.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FaultStats {
    /// Completed unplugs (unplugging an unplugged device does not count).
    pub unplugs: u64,
    /// Completed replugs.
    pub replugs: u64,
    /// Calls to [`FaultHandle::stall`].
    pub stalls: u64,
    /// Garbage bytes actually sent.
    pub garbage_bytes: u64,
    /// Data packets sent damaged.
    pub packets_corrupted: u64,
    /// Packets (samples and replies) thrown away because the device was stalled.
    pub packets_discarded: u64,
}

/// Why a fault could not be carried out.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum FaultError {
    /// The emulator thread has ended.
    #[error("the emulator has stopped")]
    Stopped,
    /// The emulator thread did not carry the request out in time.
    #[error("the emulator did not {op} within {waited:?}")]
    Timeout {
        /// `"unplug"` or `"replug"`.
        op: &'static str,
        /// How long the handle waited.
        waited: Duration,
    },
    /// Opening a new pty pair or socket failed.
    #[error("replug failed: {reason}")]
    Replug {
        /// The underlying error, as text.
        reason: String,
    },
}

/// A plug request for the emulator thread.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum PlugOp {
    Unplug,
    Replug,
}

impl PlugOp {
    fn name(self) -> &'static str {
        match self {
            PlugOp::Unplug => "unplug",
            PlugOp::Replug => "replug",
        }
    }
}

#[derive(Debug)]
struct FaultState {
    endpoint: Endpoint,
    plugged: bool,
    stopped: bool,
    next_seq: u64,
    request: Option<(u64, PlugOp)>,
    done_seq: u64,
    last_error: Option<(u64, String)>,
    stall_until: Option<Instant>,
    garbage: VecDeque<Vec<u8>>,
    garbage_pending: usize,
    corrupt: u64,
}

#[derive(Debug, Default)]
struct Counters {
    unplugs: AtomicU64,
    replugs: AtomicU64,
    stalls: AtomicU64,
    garbage_bytes: AtomicU64,
    corrupted: AtomicU64,
    discarded: AtomicU64,
}

/// State shared between a [`FaultHandle`] and the emulator thread.
#[derive(Debug)]
pub(crate) struct FaultShared {
    state: Mutex<FaultState>,
    changed: Condvar,
    counters: Counters,
}

impl FaultShared {
    /// Shared state for a plugged-in device reachable at `endpoint`.
    pub(crate) fn new(endpoint: Endpoint) -> Arc<FaultShared> {
        Arc::new(FaultShared {
            state: Mutex::new(FaultState {
                endpoint,
                plugged: true,
                stopped: false,
                next_seq: 0,
                request: None,
                done_seq: 0,
                last_error: None,
                stall_until: None,
                garbage: VecDeque::new(),
                garbage_pending: 0,
                corrupt: 0,
            }),
            changed: Condvar::new(),
            counters: Counters::default(),
        })
    }

    fn lock(&self) -> MutexGuard<'_, FaultState> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The pending plug request, if any (thread side).
    pub(crate) fn take_request(&self) -> Option<(u64, PlugOp)> {
        self.lock().request.take()
    }

    /// Reports a request as carried out: `Ok(Some(endpoint))` plugged in there,
    /// `Ok(None)` unplugged, `Err` failed (the device stays unplugged).
    pub(crate) fn complete(&self, seq: u64, result: Result<Option<Endpoint>, String>) {
        let mut st = self.lock();
        match result {
            Ok(Some(endpoint)) => {
                st.endpoint = endpoint;
                st.plugged = true;
                st.stall_until = None;
                bump(&self.counters.replugs);
            }
            Ok(None) => {
                if st.plugged {
                    bump(&self.counters.unplugs);
                }
                st.plugged = false;
            }
            Err(reason) => {
                st.plugged = false;
                st.last_error = Some((seq, reason));
            }
        }
        st.done_seq = st.done_seq.max(seq);
        drop(st);
        self.changed.notify_all();
    }

    /// Whether the device is plugged in (thread side view of the last completed request).
    pub(crate) fn plugged(&self) -> bool {
        self.lock().plugged
    }

    /// The end of the current stall, if the device is stalled at `now`.
    pub(crate) fn stalled_until(&self, now: Instant) -> Option<Instant> {
        let mut st = self.lock();
        match st.stall_until {
            Some(until) if until > now => Some(until),
            Some(_) => {
                st.stall_until = None;
                None
            }
            None => None,
        }
    }

    /// Garbage waiting to be sent, oldest first.
    pub(crate) fn take_garbage(&self) -> Vec<Vec<u8>> {
        let mut st = self.lock();
        st.garbage_pending = 0;
        st.garbage.drain(..).collect()
    }

    /// Whether the next data packet is to be damaged (consumes one request).
    pub(crate) fn take_corrupt(&self) -> bool {
        let mut st = self.lock();
        if st.corrupt > 0 {
            st.corrupt -= 1;
            true
        } else {
            false
        }
    }

    pub(crate) fn count_garbage(&self, bytes: usize) {
        self.counters.garbage_bytes.fetch_add(bytes as u64, Ordering::Relaxed);
    }

    pub(crate) fn count_corrupted(&self) {
        bump(&self.counters.corrupted);
    }

    pub(crate) fn count_discarded(&self, packets: usize) {
        self.counters.discarded.fetch_add(packets as u64, Ordering::Relaxed);
    }

    /// Marks the emulator thread as ended and wakes waiting handles.
    pub(crate) fn mark_stopped(&self) {
        self.lock().stopped = true;
        self.changed.notify_all();
    }
}

fn bump(c: &AtomicU64) {
    c.fetch_add(1, Ordering::Relaxed);
}

/// Marks the shared state stopped when the emulator thread ends, even by a panic.
pub(crate) struct StoppedOnDrop(pub(crate) Arc<FaultShared>);

impl Drop for StoppedOnDrop {
    fn drop(&mut self) {
        self.0.mark_stopped();
    }
}

/// Clonable, `Send + Sync` control over a running emulator (see the [module doc](super)).
#[derive(Clone, Debug)]
pub struct FaultHandle {
    shared: Arc<FaultShared>,
}

impl FaultHandle {
    pub(crate) fn new(shared: Arc<FaultShared>) -> FaultHandle {
        FaultHandle { shared }
    }

    fn request(&self, op: PlugOp) -> Result<(), FaultError> {
        let mut st = self.shared.lock();
        if st.stopped {
            return Err(FaultError::Stopped);
        }
        st.next_seq += 1;
        let seq = st.next_seq;
        st.request = Some((seq, op));
        let started = Instant::now();
        loop {
            if st.done_seq >= seq {
                return match &st.last_error {
                    Some((s, reason)) if *s == seq => Err(FaultError::Replug { reason: reason.clone() }),
                    _ => Ok(()),
                };
            }
            if st.stopped {
                return Err(FaultError::Stopped);
            }
            let waited = started.elapsed();
            if waited >= PLUG_TIMEOUT {
                if st.request.is_some_and(|(s, _)| s == seq) {
                    st.request = None;
                }
                return Err(FaultError::Timeout { op: op.name(), waited });
            }
            let (guard, _) = self
                .shared
                .changed
                .wait_timeout(st, PLUG_TIMEOUT - waited)
                .unwrap_or_else(|e| e.into_inner());
            st = guard;
        }
    }

    /// Closes the device's connection (pty pair / socket) and removes the stable link.
    ///
    /// Returns once the emulator thread has done it. Unplugging an unplugged device is a no-op.
    pub fn unplug(&self) -> Result<(), FaultError> {
        self.request(PlugOp::Unplug)
    }

    /// Connects the device again (new pty pair / rebound socket) with freshly
    /// powered-up state; returns where the host now reaches it. On a plugged-in
    /// device this is a power cycle.
    pub fn replug(&self) -> Result<Endpoint, FaultError> {
        self.request(PlugOp::Replug)?;
        Ok(self.endpoint())
    }

    /// Freezes the device for `duration` from now (extends a running stall).
    pub fn stall(&self, duration: Duration) {
        let until = Instant::now() + duration;
        let mut st = self.shared.lock();
        st.stall_until = Some(st.stall_until.map_or(until, |u| u.max(until)));
        bump(&self.shared.counters.stalls);
    }

    /// Sends `bytes` between two packets (UDP: as one datagram to each listening host).
    ///
    /// At most about 1 MiB waits at a time; beyond that, injections are dropped.
    pub fn inject_garbage(&self, bytes: Vec<u8>) {
        if bytes.is_empty() {
            return;
        }
        let mut st = self.shared.lock();
        if st.garbage_pending + bytes.len() > MAX_PENDING_GARBAGE {
            return;
        }
        st.garbage_pending += bytes.len();
        st.garbage.push_back(bytes);
    }

    /// Damages the next `n` data packets (adds to requests not yet used up).
    pub fn corrupt_next(&self, n: u32) {
        let mut st = self.shared.lock();
        st.corrupt = st.corrupt.saturating_add(u64::from(n));
    }

    /// Whether the device is plugged in.
    pub fn is_plugged(&self) -> bool {
        self.shared.plugged()
    }

    /// Whether a stall is in progress.
    pub fn is_stalled(&self) -> bool {
        self.shared.lock().stall_until.is_some_and(|u| u > Instant::now())
    }

    /// Where the device is (or was last) reachable.
    pub fn endpoint(&self) -> Endpoint {
        self.shared.lock().endpoint.clone()
    }

    /// Counters so far.
    pub fn stats(&self) -> FaultStats {
        let c = &self.shared.counters;
        let load = |a: &AtomicU64| a.load(Ordering::Relaxed);
        FaultStats {
            unplugs: load(&c.unplugs),
            replugs: load(&c.replugs),
            stalls: load(&c.stalls),
            garbage_bytes: load(&c.garbage_bytes),
            packets_corrupted: load(&c.corrupted),
            packets_discarded: load(&c.discarded),
        }
    }
}
