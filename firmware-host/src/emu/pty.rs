//! The pty run loop shared by the serial emulators.
//!
//! A device implements [`SerialDevice`] (pure state: bytes in, packets out, a
//! schedule); [`SerialEmulator::spawn`] runs it on a thread against a pty pair and
//! takes care of the bounded output queue, the stable link and the faults.
//!
//! Output goes through a bounded queue and is written only as far as the slave's
//! input buffer has room, so a host that stops reading never blocks the thread.
//!
//! # Line timing
//!
//! A pty has no baud rate: without [`LineTiming`] bytes reach the host as soon as they are
//! written. With it, the loop plays the serial line: a data packet is released
//! `processing` (+ a seeded uniform jitter of at most `jitter`, + `extra_delay`) after
//! the acquisition of its sample, starts when the line is free, and byte `i` of it comes
//! off the wire at `start + (i + 1) · 10 / baud` (8N1). The thread wakes at the end of
//! each packet and at most [`WIRE_STEP`] apart meanwhile, writing exactly the bytes that
//! are off the wire, so the host never sees a byte earlier than a real line would deliver
//! it. Replies and injected garbage are paced too (released at once). A stall holds the
//! line: what was on it continues at the baud rate afterwards.

use super::fault::{FaultHandle, FaultShared, PlugOp, StoppedOnDrop};
use super::stable_link::StableLink;
use super::{Endpoint, Worker};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serialport::{ClearBuffer, SerialPort, TTYPort};
use std::collections::VecDeque;
use std::io::{self, Read, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Bytes of the slave's input buffer the emulator leaves free (n_tty holds 4095).
const PTY_CAPACITY: usize = 4095;
const PTY_MARGIN: usize = 512;
/// Longest idle wait between checks of the stop flag, the faults and the input.
pub(crate) const IDLE_WAIT: Duration = Duration::from_millis(20);

/// Longest time between two writes while bytes are coming off the paced line.
pub const WIRE_STEP: Duration = Duration::from_micros(500);

/// How an emulated serial line delivers its bytes (see the module doc).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LineTiming {
    /// The line's baud rate, 8N1 (10 bits per byte): the one the host opens the port at.
    pub baud: u32,
    /// From a sample's acquisition to the start of its sending (the device's computation).
    pub processing: Duration,
    /// At most this much more per sample (uniform, seeded by `seed`).
    pub jitter: Duration,
    /// A further fixed delay per sample, one the host's latency model does not know.
    pub extra_delay: Duration,
    /// Seed of the jitter.
    pub seed: u64,
}

impl LineTiming {
    /// A line at `baud` for a device taking `processing` per sample, without jitter.
    pub fn new(baud: u32, processing: Duration) -> LineTiming {
        LineTiming { baud, processing, jitter: Duration::ZERO, extra_delay: Duration::ZERO, seed: 0 }
    }

    /// One byte's time on the wire (start bit, 8 data bits, stop bit), nanoseconds.
    pub fn byte_ns(&self) -> f64 {
        10e9 / f64::from(self.baud.max(1))
    }
}

/// A packet the device wants to send.
#[derive(Debug)]
struct Packet {
    bytes: Vec<u8>,
    data: bool,
    /// The acquisition instant of the sample a data packet carries.
    acquired: Option<Instant>,
}

/// What a device produced during one step of the loop.
#[derive(Debug, Default)]
pub(crate) struct Outbox {
    packets: Vec<Packet>,
    queued: usize,
    pending: usize,
}

impl Outbox {
    /// A data packet of the sample acquired at `acquired`: subject to
    /// [`crate::emu::FaultHandle::corrupt_next`] and, on a paced line, released after the
    /// device's processing time.
    pub(crate) fn data(&mut self, bytes: Vec<u8>, acquired: Instant) {
        self.pending += bytes.len();
        self.packets.push(Packet { bytes, data: true, acquired: Some(acquired) });
    }

    /// A reply to a command.
    pub(crate) fn reply(&mut self, bytes: Vec<u8>) {
        self.pending += bytes.len();
        self.packets.push(Packet { bytes, data: false, acquired: None });
    }

    /// Bytes waiting for the pty: the queue plus what was put in this outbox.
    pub(crate) fn backlog(&self) -> usize {
        self.queued + self.pending
    }
}

/// A device behind a pty: its protocol state, no I/O.
pub(crate) trait SerialDevice: Send + 'static {
    /// Bytes received from the host.
    fn on_input(&mut self, bytes: &[u8], now: Instant, out: &mut Outbox);
    /// Emits whatever is due at `now`.
    fn poll(&mut self, now: Instant, out: &mut Outbox);
    /// When [`SerialDevice::poll`] next has something to do.
    fn next_due(&self) -> Option<Instant>;
    /// Back to the power-on state (after a replug).
    fn power_cycle(&mut self, now: Instant);
    /// Damages one data packet so that the host's decoder can tell.
    fn corrupt(&mut self, packet: &mut Vec<u8>);
}

/// The pty pair while plugged in.
struct Port {
    master: TTYPort,
    /// A slave fd of our own, to see how full the slave's input buffer is.
    probe: TTYPort,
}

fn open_pair() -> io::Result<(Port, TTYPort, PathBuf)> {
    let (master, slave) = TTYPort::pair().map_err(io::Error::from)?;
    let path = slave.name().map(PathBuf::from).ok_or_else(|| io::Error::other("pty slave has no path"))?;
    let probe = slave.try_clone_native().map_err(io::Error::from)?;
    Ok((Port { master, probe }, slave, path))
}

/// A running serial emulator (its pty, stable link and thread); stops the thread when dropped.
#[derive(Debug)]
pub struct SerialEmulator {
    path: PathBuf,
    link: Arc<StableLink>,
    /// The slave opened with the pair, kept open (closing every slave fd would make reads
    /// on the master fail with EIO) and used to flush a stuck write on shutdown.
    slave: Arc<Mutex<Option<TTYPort>>>,
    faults: Arc<FaultShared>,
    written: Arc<AtomicU64>,
    worker: Worker,
}

impl SerialEmulator {
    /// Opens a pty pair, creates the stable link `link_name` and starts the thread.
    /// `line`: the line's timing, or `None` for bytes at once.
    pub(crate) fn spawn<D: SerialDevice>(
        device: D,
        thread_name: &str,
        link_name: &str,
        line: Option<LineTiming>,
    ) -> io::Result<SerialEmulator> {
        let (port, slave, path) = open_pair()?;
        let link = Arc::new(StableLink::create(link_name, &path)?);
        let slave = Arc::new(Mutex::new(Some(slave)));
        let faults = FaultShared::new(Endpoint::Pty(path.clone()));
        let stop = Arc::new(AtomicBool::new(false));
        let written = Arc::new(AtomicU64::new(0));
        let runner = Runner {
            device,
            port: Some(port),
            queue: VecDeque::new(),
            wire: line.map(Wire::new),
            link: link.clone(),
            slave: slave.clone(),
            faults: faults.clone(),
            stop: stop.clone(),
            written: written.clone(),
            outbox: Outbox::default(),
        };
        let worker = Worker::spawn(thread_name.to_string(), stop, move || runner.run())?;
        Ok(SerialEmulator { path, link, slave, faults, written, worker })
    }

    /// Path of the slave tty for the host to open, e.g. `/dev/pts/7`: the pty the
    /// emulator started on; after a [`replug`](FaultHandle::replug) see
    /// [`SerialEmulator::current_port_path`] or open [`SerialEmulator::link_path`].
    pub fn port_path(&self) -> &Path {
        &self.path
    }

    /// The current slave path (changes on replug).
    pub fn current_port_path(&self) -> PathBuf {
        match FaultHandle::new(self.faults.clone()).endpoint() {
            Endpoint::Pty(p) => p,
            Endpoint::Udp(_) => self.path.clone(),
        }
    }

    /// The stable symlink.
    pub fn link_path(&self) -> &Path {
        self.link.path()
    }

    /// A fault-control handle.
    pub fn faults(&self) -> FaultHandle {
        FaultHandle::new(self.faults.clone())
    }

    /// Bytes written to the pty so far.
    pub fn bytes_written(&self) -> u64 {
        self.written.load(Ordering::Relaxed)
    }

    /// Stops the thread ([`Worker::shutdown`]), flushing the slave's input once it has
    /// waited 100 ms, in case a write of the thread is stuck on a full pty.
    pub(crate) fn shutdown(&mut self) {
        let slave = &self.slave;
        self.worker.shutdown_nudging(|waited| {
            if waited > Duration::from_millis(100) {
                if let Some(slave) = slave.lock().unwrap_or_else(|e| e.into_inner()).as_mut() {
                    let _ = slave.clear(ClearBuffer::Input);
                }
            }
        });
    }
}

/// Lets a serial emulator struct with an `inner: SerialEmulator` field be used as its
/// [`SerialEmulator`] (paths, faults, bytes written) and stopped.
#[macro_export]
macro_rules! serial_emulator {
    ($emulator:ident) => {
        impl std::ops::Deref for $emulator {
            type Target = $crate::emu::SerialEmulator;
            fn deref(&self) -> &Self::Target {
                &self.inner
            }
        }

        impl $emulator {
            /// Stops the thread and closes the pty.
            pub fn stop(mut self) {
                self.inner.shutdown();
            }
        }
    };
}

impl Drop for SerialEmulator {
    fn drop(&mut self) {
        self.shutdown();
    }
}

/// The thread's state.
struct Runner<D: SerialDevice> {
    device: D,
    port: Option<Port>,
    queue: VecDeque<u8>,
    /// The paced line, when the device has [`LineTiming`].
    wire: Option<Wire>,
    link: Arc<StableLink>,
    slave: Arc<Mutex<Option<TTYPort>>>,
    faults: Arc<FaultShared>,
    stop: Arc<AtomicBool>,
    written: Arc<AtomicU64>,
    outbox: Outbox,
}

/// A packet on the paced line, or waiting for it.
#[derive(Debug)]
struct OnWire {
    len: usize,
    /// Earliest start (acquisition + processing + jitter + extra delay, or when queued).
    release: Instant,
    /// When its first bit went out, once the line was free for it.
    start: Option<Instant>,
    /// Bytes of it already off the wire.
    done: usize,
}

/// The serial line's schedule: which queued bytes have come off the wire by now.
#[derive(Debug)]
struct Wire {
    timing: LineTiming,
    byte_ns: f64,
    rng: ChaCha8Rng,
    packets: VecDeque<OnWire>,
    /// When the last finished packet's last byte came off (the next starts no earlier).
    free_at: Option<Instant>,
    /// Bytes off the wire not yet written to the pty.
    ready: usize,
    /// The sample whose jitter was drawn last (its other packets get the same).
    last_sample: Option<(Instant, Duration)>,
}

impl Wire {
    fn new(timing: LineTiming) -> Wire {
        Wire {
            byte_ns: timing.byte_ns(),
            rng: ChaCha8Rng::seed_from_u64(timing.seed),
            timing,
            packets: VecDeque::new(),
            free_at: None,
            ready: 0,
            last_sample: None,
        }
    }

    fn after(&self, start: Instant, bytes: usize) -> Instant {
        start + Duration::from_nanos((bytes as f64 * self.byte_ns).ceil() as u64)
    }

    /// Queues a packet of `len` bytes (of the sample acquired at `acquired`) at `now`.
    fn push(&mut self, len: usize, acquired: Option<Instant>, now: Instant) {
        let release = match acquired {
            Some(at) => {
                let jitter = match self.last_sample {
                    Some((sample, jitter)) if sample == at => jitter,
                    _ => {
                        let max = self.timing.jitter.as_nanos() as u64;
                        let jitter =
                            Duration::from_nanos(if max == 0 { 0 } else { self.rng.gen_range(0..=max) });
                        self.last_sample = Some((at, jitter));
                        jitter
                    }
                };
                // A device that computed late sends late, never in a burst.
                (at + self.timing.processing + jitter + self.timing.extra_delay).max(now)
            }
            None => now,
        };
        self.packets.push_back(OnWire { len, release, start: None, done: 0 });
    }

    /// When the front packet starts (or started).
    fn front_start(&self) -> Option<Instant> {
        let p = self.packets.front()?;
        Some(p.start.unwrap_or_else(|| self.free_at.map_or(p.release, |free| p.release.max(free))))
    }

    /// Moves the bytes that are off the wire at `now` to `ready`.
    fn advance(&mut self, now: Instant) {
        while let Some(start) = self.front_start() {
            let Some(p) = self.packets.front_mut() else { break };
            p.start = Some(start);
            let elapsed = now.saturating_duration_since(start).as_nanos() as f64;
            let off = ((elapsed / self.byte_ns).floor() as usize).min(p.len);
            self.ready += off.saturating_sub(p.done);
            p.done = p.done.max(off);
            if p.done < p.len {
                break;
            }
            let (start, len) = (start, p.len);
            self.packets.pop_front();
            self.free_at = Some(self.after(start, len));
        }
    }

    /// The line is held (a stall): nothing comes off it until `now`.
    fn hold(&mut self, now: Instant) {
        let byte_ns = self.byte_ns;
        if let Some(p) = self.packets.front_mut() {
            if let Some(start) = p.start {
                let sent = Duration::from_nanos((p.done as f64 * byte_ns).ceil() as u64);
                p.start = Some(start.max(now.checked_sub(sent).unwrap_or(now)));
            }
        }
        self.free_at = Some(self.free_at.map_or(now, |free| free.max(now)));
    }

    /// When bytes next come off: the front packet's first byte, its end, or a step.
    fn next_wake(&self, now: Instant) -> Option<Instant> {
        let start = self.front_start()?;
        let p = self.packets.front()?;
        if start > now {
            return Some(self.after(start, 1));
        }
        Some(self.after(start, p.len).min(now + WIRE_STEP))
    }

    fn clear(&mut self) {
        self.packets.clear();
        self.free_at = None;
        self.ready = 0;
        self.last_sample = None;
    }
}

impl<D: SerialDevice> Runner<D> {
    fn run(mut self) {
        let _stopped = StoppedOnDrop(self.faults.clone());
        let mut buf = [0u8; 512];
        while !self.stop.load(Ordering::SeqCst) {
            if let Some((seq, op)) = self.faults.take_request() {
                let result = self.plug(op);
                self.faults.complete(seq, result);
            }
            if self.port.is_none() {
                std::thread::sleep(IDLE_WAIT);
                continue;
            }
            let now = Instant::now();
            let stalled = self.faults.stalled_until(now);
            let wait = self.wait_time(now);
            match (stalled, self.port.as_mut()) {
                (Some(until), _) => {
                    std::thread::sleep(wait.min(until.saturating_duration_since(now)));
                    if let Some(wire) = self.wire.as_mut() {
                        wire.hold(Instant::now());
                    }
                }
                (None, Some(port)) => {
                    let _ = port.master.set_timeout(wait.max(Duration::from_micros(50)));
                    match port.master.read(&mut buf) {
                        Ok(n) if n > 0 => {
                            self.outbox.queued = self.queue.len();
                            self.device.on_input(&buf[..n], Instant::now(), &mut self.outbox);
                        }
                        Ok(_) => {}
                        Err(e) if is_transient(&e) => {}
                        Err(_) => std::thread::sleep(Duration::from_millis(5)),
                    }
                }
                (None, None) => {}
            }
            self.outbox.queued = self.queue.len();
            self.device.poll(Instant::now(), &mut self.outbox);
            self.route(stalled.is_some());
            if stalled.is_none() {
                self.flush_queue();
            }
        }
    }

    /// Carries out a plug request; `Ok(Some)` = plugged in at that endpoint.
    fn plug(&mut self, op: PlugOp) -> Result<Option<Endpoint>, String> {
        self.port = None;
        *self.slave.lock().unwrap_or_else(|e| e.into_inner()) = None;
        self.queue.clear();
        if let Some(wire) = self.wire.as_mut() {
            wire.clear();
        }
        self.outbox = Outbox::default();
        let _ = self.faults.take_garbage();
        let _ = self.link.remove();
        if op == PlugOp::Unplug {
            return Ok(None);
        }
        let (port, slave, path) = open_pair().map_err(|e| format!("opening a pty pair: {e}"))?;
        self.link.point_to(&path).map_err(|e| format!("pointing {:?} at {path:?}: {e}", self.link.path()))?;
        self.port = Some(port);
        *self.slave.lock().unwrap_or_else(|e| e.into_inner()) = Some(slave);
        self.device.power_cycle(Instant::now());
        Ok(Some(Endpoint::Pty(path)))
    }

    /// Time until the next sample is due (or the idle wait), shortened while output is queued.
    fn wait_time(&self, now: Instant) -> Duration {
        let mut wait = IDLE_WAIT;
        if let Some(due) = self.device.next_due() {
            wait = wait.min(due.saturating_duration_since(now));
        }
        let paced = self.wire.as_ref().map(|w| (w.ready, w.next_wake(now)));
        match paced {
            // Bytes the pty had no room for wait like an unpaced queue.
            Some((ready, _)) if ready > 0 => wait = wait.min(Duration::from_millis(2)),
            Some((_, Some(wake))) => wait = wait.min(wake.saturating_duration_since(now)),
            Some((_, None)) => {}
            None if !self.queue.is_empty() => wait = wait.min(Duration::from_millis(2)),
            None => {}
        }
        wait
    }

    /// Moves the outbox into the queue, applying garbage, corruption and stalls.
    fn route(&mut self, stalled: bool) {
        let packets = std::mem::take(&mut self.outbox.packets);
        self.outbox.pending = 0;
        if stalled {
            self.faults.count_discarded(packets.len());
            return;
        }
        let now = Instant::now();
        for garbage in self.faults.take_garbage() {
            self.faults.count_garbage(garbage.len());
            if let Some(wire) = self.wire.as_mut() {
                wire.push(garbage.len(), None, now);
            }
            self.queue.extend(garbage);
        }
        for mut p in packets {
            if p.data && self.faults.take_corrupt() {
                self.device.corrupt(&mut p.bytes);
                self.faults.count_corrupted();
            }
            if let Some(wire) = self.wire.as_mut() {
                wire.push(p.bytes.len(), p.acquired, now);
            }
            self.queue.extend(p.bytes);
        }
    }

    /// Writes queued output (on a paced line: what is off the wire) as far as the slave's
    /// input buffer has room.
    fn flush_queue(&mut self) {
        let Some(port) = self.port.as_mut() else {
            return;
        };
        if let Some(wire) = self.wire.as_mut() {
            wire.advance(Instant::now());
        }
        loop {
            let due = self.wire.as_ref().map_or(self.queue.len(), |w| w.ready.min(self.queue.len()));
            if due == 0 {
                return;
            }
            let pending = port.probe.bytes_to_read().map_or(PTY_CAPACITY, |n| n as usize);
            let room = PTY_CAPACITY.saturating_sub(pending + PTY_MARGIN);
            if room == 0 {
                return;
            }
            // Contiguous, so that a packet is not split across two writes by the ring buffer.
            let front = self.queue.make_contiguous();
            let n = due.min(room);
            let _ = port.master.set_timeout(Duration::from_millis(5));
            match port.master.write(&front[..n]) {
                Ok(0) => return,
                Ok(written) => {
                    self.queue.drain(..written);
                    if let Some(wire) = self.wire.as_mut() {
                        wire.ready = wire.ready.saturating_sub(written);
                    }
                    self.written.fetch_add(written as u64, Ordering::Relaxed);
                }
                Err(_) => return,
            }
        }
    }
}

pub(crate) fn is_transient(e: &io::Error) -> bool {
    matches!(e.kind(), io::ErrorKind::TimedOut | io::ErrorKind::WouldBlock | io::ErrorKind::Interrupted)
}

/// Samples more than this far behind schedule are dropped instead of sent in a burst.
pub(crate) const MAX_LAG: Duration = Duration::from_millis(250);

/// A fixed-rate schedule: tick `n` is due at `start + n * period`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Ticker {
    start: Instant,
    next: u64,
    period: Duration,
}

impl Ticker {
    /// A schedule at `rate_hz` whose first tick is due at `start`.
    pub(crate) fn new(start: Instant, rate_hz: f64) -> Ticker {
        Ticker { start, next: 0, period: Duration::from_secs_f64(1.0 / rate_hz.max(1e-3)) }
    }

    /// When the next tick is due.
    pub(crate) fn due(&self) -> Instant {
        self.start + self.period.mul_f64(self.next as f64)
    }

    /// Calls `f(due, late)` for every tick due by `now`; `late` ticks are over [`MAX_LAG`] behind.
    pub(crate) fn run_due(&mut self, now: Instant, mut f: impl FnMut(Instant, bool)) {
        loop {
            let due = self.due();
            if due > now {
                return;
            }
            f(due, now.duration_since(due) > MAX_LAG);
            self.next += 1;
        }
    }
}
