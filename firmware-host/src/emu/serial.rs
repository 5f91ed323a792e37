//! The pty run loop shared by the serial emulators.
//!
//! A device implements [`SerialDevice`] (pure state: bytes in, packets out, a
//! schedule); [`SerialEmulator::spawn`] runs it on a thread against a pty pair and
//! takes care of the bounded output queue, the stable link and the faults.
//!
//! Output goes through a bounded queue and is written only as far as the slave's
//! input buffer has room, so a host that stops reading never blocks the thread.

use super::fault::{FaultHandle, FaultShared, PlugOp, StoppedOnDrop};
use super::link::StableLink;
use super::Endpoint;
use serialport::{ClearBuffer, SerialPort, TTYPort};
use std::collections::VecDeque;
use std::io::{self, Read, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Bytes of the slave's input buffer the emulator leaves free (n_tty holds 4095).
const PTY_CAPACITY: usize = 4095;
const PTY_MARGIN: usize = 512;
/// Longest idle wait between checks of the stop flag, the faults and the input.
pub(crate) const IDLE_WAIT: Duration = Duration::from_millis(20);

/// A packet the device wants to send.
#[derive(Debug)]
struct Packet {
    bytes: Vec<u8>,
    data: bool,
}

/// What a device produced during one step of the loop.
#[derive(Debug, Default)]
pub(crate) struct Outbox {
    packets: Vec<Packet>,
    queued: usize,
    pending: usize,
}

impl Outbox {
    /// A data packet (a sample): subject to [`crate::emu::FaultHandle::corrupt_next`].
    pub(crate) fn data(&mut self, bytes: Vec<u8>) {
        self.pending += bytes.len();
        self.packets.push(Packet { bytes, data: true });
    }

    /// A reply to a command.
    pub(crate) fn reply(&mut self, bytes: Vec<u8>) {
        self.pending += bytes.len();
        self.packets.push(Packet { bytes, data: false });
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
    stop: Arc<AtomicBool>,
    written: Arc<AtomicU64>,
    thread: Option<JoinHandle<()>>,
}

impl SerialEmulator {
    /// Opens a pty pair, creates the stable link `link_name` and starts the thread.
    pub(crate) fn spawn<D: SerialDevice>(
        device: D,
        thread_name: &str,
        link_name: &str,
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
            link: link.clone(),
            slave: slave.clone(),
            faults: faults.clone(),
            stop: stop.clone(),
            written: written.clone(),
            outbox: Outbox::default(),
        };
        let thread = std::thread::Builder::new().name(thread_name.to_string()).spawn(move || runner.run())?;
        Ok(SerialEmulator { path, link, slave, faults, stop, written, thread: Some(thread) })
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

    /// Sets the stop flag and joins; flushes the slave input if a write is stuck, and
    /// gives up (detaching the thread) after two seconds rather than deadlock.
    pub(crate) fn shutdown(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        let Some(thread) = self.thread.take() else {
            return;
        };
        let started = Instant::now();
        while !thread.is_finished() && started.elapsed() < Duration::from_secs(2) {
            std::thread::sleep(Duration::from_millis(5));
            if started.elapsed() > Duration::from_millis(100) {
                if let Some(slave) = self.slave.lock().unwrap_or_else(|e| e.into_inner()).as_mut() {
                    let _ = slave.clear(ClearBuffer::Input);
                }
            }
        }
        if thread.is_finished() {
            let _ = thread.join();
        }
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
    link: Arc<StableLink>,
    slave: Arc<Mutex<Option<TTYPort>>>,
    faults: Arc<FaultShared>,
    stop: Arc<AtomicBool>,
    written: Arc<AtomicU64>,
    outbox: Outbox,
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
                (Some(until), _) => std::thread::sleep(wait.min(until.saturating_duration_since(now))),
                (None, Some(port)) => {
                    let _ = port.master.set_timeout(wait.max(Duration::from_micros(200)));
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
        if !self.queue.is_empty() {
            wait = wait.min(Duration::from_millis(2));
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
        for garbage in self.faults.take_garbage() {
            self.faults.count_garbage(garbage.len());
            self.queue.extend(garbage);
        }
        for mut p in packets {
            if p.data && self.faults.take_corrupt() {
                self.device.corrupt(&mut p.bytes);
                self.faults.count_corrupted();
            }
            self.queue.extend(p.bytes);
        }
    }

    /// Writes queued output as far as the slave's input buffer has room.
    fn flush_queue(&mut self) {
        let Some(port) = self.port.as_mut() else {
            return;
        };
        while !self.queue.is_empty() {
            let pending = port.probe.bytes_to_read().map_or(PTY_CAPACITY, |n| n as usize);
            let room = PTY_CAPACITY.saturating_sub(pending + PTY_MARGIN);
            if room == 0 {
                return;
            }
            // Contiguous, so that a packet is not split across two writes by the ring buffer.
            let front = self.queue.make_contiguous();
            let n = front.len().min(room);
            let _ = port.master.set_timeout(Duration::from_millis(5));
            match port.master.write(&front[..n]) {
                Ok(0) => return,
                Ok(written) => {
                    self.queue.drain(..written);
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
