//! A Liberty emulator on a pseudo-terminal: the same bytes as the device, driven by
//! the synthetic [`crate::motion`] model.
//!
//! [`LibertyEmulator::spawn`] opens a pty pair, keeps both ends open for its lifetime
//! (closing the slave would make reads on the master fail with EIO) and runs a thread
//! named `liberty-emu` that answers host commands and, in continuous mode, emits one
//! frame per station every `1/rate_hz` seconds of *device* time. The device clock runs
//! `clock_drift_ppm` fast (or slow) against the host clock, both in the timestamps and
//! in the sampling rate, so a host-side clock fit has something to find.
//!
//! Like the real device it powers up in ASCII (`F0`) with inches (`U0`) and the
//! output list `2,4,1`. Station map and who-am-I replies are binary frames in either
//! format (see [`super::codec`]).
//!
//! Output goes through a bounded queue and is written only as far as the slave's
//! input buffer has room, so a host that stops reading never blocks the thread: the
//! queue absorbs a few seconds, then whole samples are dropped (counted in
//! [`EmulatorStats::ticks_dropped`]).

use super::codec::{
    encode_ascii_into, encode_binary_into, encode_station_map_tagged, encode_who_am_i, CommandParser,
    HostCommand, Item, OutputFormat, StationMap, StationRecord, Tag, Units, CMD_CONTINUOUS, CMD_SINGLE,
    DEFAULT_ITEMS,
};
use crate::motion::geom::{quat_to_dcm, quat_to_euler_deg};
use crate::motion::{MotionConfig, MotionModel, StationPose};
use serialport::{ClearBuffer, SerialPort, TTYPort};
use std::collections::VecDeque;
use std::io::{self, Read, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Bytes of the slave's input buffer the emulator leaves free (n_tty holds 4095).
const PTY_CAPACITY: usize = 4095;
const PTY_MARGIN: usize = 512;
/// Output queued beyond what the pty holds before samples are dropped.
const MAX_QUEUE: usize = 256 * 1024;
/// Longest idle wait between checks of the stop flag and the command input.
const IDLE_WAIT: Duration = Duration::from_millis(20);
/// Samples more than this far behind schedule are dropped instead of sent in a burst.
const MAX_LAG: Duration = Duration::from_millis(250);

/// One emulated sensor.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct StationSpec {
    /// Station number, 1..=16.
    pub number: u8,
    /// Motion-model role whose pose the sensor reports (see [`crate::motion::ROLES`]).
    pub role: String,
}

/// Emulator settings.
#[derive(Clone, Debug, PartialEq)]
pub struct EmulatorConfig {
    /// Sensors; numbers outside 1..=16 are ignored.
    pub stations: Vec<StationSpec>,
    /// Samples per second of device time (clamped to 1..=2000).
    pub rate_hz: f64,
    /// Serial number reported by who-am-I.
    pub serial: String,
    /// How fast the device clock runs relative to the host, parts per million.
    pub clock_drift_ppm: f64,
    /// Frame tag to emit (`LY`, `PA` or `LU`).
    pub tag: Tag,
    /// Motion model driving the poses.
    pub motion: MotionConfig,
}

impl Default for EmulatorConfig {
    fn default() -> Self {
        let roles = ["thumb", "index", "middle", "ring", "little", "object"];
        EmulatorConfig {
            stations: roles
                .iter()
                .zip(1u8..)
                .map(|(role, number)| StationSpec { number, role: role.to_string() })
                .collect(),
            rate_hz: 240.0,
            serial: "EMU-0001".to_string(),
            clock_drift_ppm: 25.0,
            tag: Tag::Liberty,
            motion: MotionConfig::default(),
        }
    }
}

impl EmulatorConfig {
    /// The who-am-I reply text.
    pub fn who_am_i_text(&self) -> String {
        format!("Polhemus Liberty 240/8 emulator, serial {}, firmware 1.0\r\n", self.serial)
    }

    /// Station map of the configured stations (all detected and active).
    pub fn station_map(&self) -> StationMap {
        let numbers: Vec<u8> = self.stations.iter().map(|s| s.number).collect();
        let bits = StationMap::bits_for(&numbers);
        StationMap { detected: bits, active: bits }
    }
}

/// Counters of an emulator, readable while it runs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct EmulatorStats {
    /// Station records queued for output.
    pub records: u64,
    /// Samples (one per period, all stations) queued.
    pub ticks: u64,
    /// Samples dropped because the host was not reading or the thread fell behind.
    pub ticks_dropped: u64,
    /// Host commands received.
    pub commands: u64,
    /// Bytes written to the pty.
    pub bytes_written: u64,
}

#[derive(Debug, Default)]
struct SharedStats {
    records: AtomicU64,
    ticks: AtomicU64,
    ticks_dropped: AtomicU64,
    commands: AtomicU64,
    bytes_written: AtomicU64,
}

impl SharedStats {
    fn snapshot(&self) -> EmulatorStats {
        EmulatorStats {
            records: self.records.load(Ordering::Relaxed),
            ticks: self.ticks.load(Ordering::Relaxed),
            ticks_dropped: self.ticks_dropped.load(Ordering::Relaxed),
            commands: self.commands.load(Ordering::Relaxed),
            bytes_written: self.bytes_written.load(Ordering::Relaxed),
        }
    }
}

fn bump(counter: &AtomicU64, n: u64) {
    counter.fetch_add(n, Ordering::Relaxed);
}

/// A running emulator; stops its thread on [`LibertyEmulator::stop`] or drop.
#[derive(Debug)]
pub struct LibertyEmulator {
    path: PathBuf,
    slave: TTYPort,
    stop: Arc<AtomicBool>,
    stats: Arc<SharedStats>,
    thread: Option<JoinHandle<()>>,
}

impl LibertyEmulator {
    /// Opens a pty pair and starts the emulator thread.
    pub fn spawn(config: EmulatorConfig) -> io::Result<LibertyEmulator> {
        let (master, slave) = TTYPort::pair().map_err(io::Error::from)?;
        let path =
            slave.name().map(PathBuf::from).ok_or_else(|| io::Error::other("pty slave has no path"))?;
        let probe = slave.try_clone_native().map_err(io::Error::from)?;
        let stop = Arc::new(AtomicBool::new(false));
        let stats = Arc::new(SharedStats::default());
        let device = Device::new(config, master, probe, stop.clone(), stats.clone());
        let thread =
            std::thread::Builder::new().name("liberty-emu".to_string()).spawn(move || device.run())?;
        Ok(LibertyEmulator { path, slave, stop, stats, thread: Some(thread) })
    }

    /// Path of the slave tty for the host to open, e.g. `/dev/pts/7`.
    pub fn port_path(&self) -> &Path {
        &self.path
    }

    /// Counters so far.
    pub fn stats(&self) -> EmulatorStats {
        self.stats.snapshot()
    }

    /// Stops the thread and closes the pty.
    pub fn stop(mut self) {
        self.shutdown();
    }

    /// Sets the stop flag and joins; flushes the slave input if a write is stuck, and
    /// gives up (detaching the thread) after two seconds rather than deadlock.
    fn shutdown(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        let Some(thread) = self.thread.take() else {
            return;
        };
        let started = Instant::now();
        while !thread.is_finished() && started.elapsed() < Duration::from_secs(2) {
            std::thread::sleep(Duration::from_millis(5));
            if started.elapsed() > Duration::from_millis(100) {
                let _ = self.slave.clear(ClearBuffer::Input);
            }
        }
        if thread.is_finished() {
            let _ = thread.join();
        }
    }
}

impl Drop for LibertyEmulator {
    fn drop(&mut self) {
        self.shutdown();
    }
}

/// Streaming schedule: sample `n` is due at `start + n * period`.
#[derive(Clone, Copy, Debug)]
struct Schedule {
    start: Instant,
    next: u64,
}

/// The emulated device state, owned by the emulator thread.
struct Device {
    cfg: EmulatorConfig,
    master: TTYPort,
    probe: TTYPort,
    stop: Arc<AtomicBool>,
    stats: Arc<SharedStats>,
    parser: CommandParser,
    motion: MotionModel,
    format: OutputFormat,
    units: Units,
    items: Vec<Vec<Item>>,
    stream: Option<Schedule>,
    frame_count: u32,
    power_on: Instant,
    period: Duration,
    queue: VecDeque<u8>,
}

impl Device {
    fn new(
        mut cfg: EmulatorConfig,
        master: TTYPort,
        probe: TTYPort,
        stop: Arc<AtomicBool>,
        stats: Arc<SharedStats>,
    ) -> Self {
        cfg.stations.retain(|s| (1..=16).contains(&s.number));
        let rate = if cfg.rate_hz.is_finite() { cfg.rate_hz.clamp(1.0, 2000.0) } else { 240.0 };
        let speed = (1.0 + cfg.clock_drift_ppm * 1e-6).max(0.5);
        let items = vec![DEFAULT_ITEMS.to_vec(); cfg.stations.len()];
        Device {
            motion: MotionModel::new(cfg.motion.clone()),
            period: Duration::from_secs_f64(1.0 / (rate * speed)),
            cfg,
            master,
            probe,
            stop,
            stats,
            parser: CommandParser::new(),
            format: OutputFormat::Ascii,
            units: Units::Inches,
            items,
            stream: None,
            frame_count: 0,
            power_on: Instant::now(),
            queue: VecDeque::new(),
        }
    }

    fn run(mut self) {
        let mut buf = [0u8; 512];
        while !self.stop.load(Ordering::SeqCst) {
            let wait = self.wait_time();
            let _ = self.master.set_timeout(wait.max(Duration::from_micros(200)));
            match self.master.read(&mut buf) {
                Ok(n) if n > 0 => self.on_input(&buf[..n]),
                Ok(_) => {}
                Err(e) if is_transient(&e) => {}
                Err(_) => std::thread::sleep(Duration::from_millis(5)),
            }
            self.emit_due();
            self.flush_queue();
        }
    }

    /// Time until the next sample is due (or the idle wait), shortened while output is queued.
    fn wait_time(&self) -> Duration {
        let mut wait = IDLE_WAIT;
        if let Some(s) = self.stream {
            let due = self.due_at(&s, s.next);
            wait = wait.min(due.saturating_duration_since(Instant::now()));
        }
        if !self.queue.is_empty() {
            wait = wait.min(Duration::from_millis(2));
        }
        wait
    }

    fn due_at(&self, s: &Schedule, n: u64) -> Instant {
        let n32 = u32::try_from(n).unwrap_or(u32::MAX);
        s.start + self.period * n32
    }

    fn on_input(&mut self, bytes: &[u8]) {
        self.parser.push(bytes);
        while let Some(cmd) = self.parser.next_command() {
            bump(&self.stats.commands, 1);
            self.handle(cmd);
        }
    }

    fn handle(&mut self, cmd: HostCommand) {
        match cmd {
            HostCommand::Format(f) => self.format = f,
            HostCommand::Units(u) => self.units = u,
            HostCommand::OutputList { station, items } => self.set_items(station, items),
            HostCommand::Continuous => {
                if self.stream.is_none() {
                    let start = Instant::now();
                    self.stream = Some(Schedule { start, next: 0 });
                }
            }
            HostCommand::Single => {
                self.stream = None;
                self.emit_sample(Instant::now(), CMD_SINGLE);
            }
            HostCommand::StationMap => {
                let map = self.cfg.station_map();
                let bytes = encode_station_map_tagged(self.cfg.tag, map.detected, map.active);
                self.enqueue(&bytes);
            }
            HostCommand::WhoAmI => {
                let bytes = encode_who_am_i(&self.cfg.who_am_i_text());
                self.enqueue(&bytes);
            }
            HostCommand::Unknown(_) => {}
        }
    }

    fn set_items(&mut self, station: Option<u8>, items: Vec<Item>) {
        for (spec, list) in self.cfg.stations.iter().zip(self.items.iter_mut()) {
            if station.is_none_or(|n| n == spec.number) {
                *list = items.clone();
            }
        }
    }

    /// Emits every sample whose deadline has passed; drops samples that are far behind.
    fn emit_due(&mut self) {
        let Some(mut s) = self.stream else {
            return;
        };
        let now = Instant::now();
        while self.due_at(&s, s.next) <= now {
            let due = self.due_at(&s, s.next);
            if now.duration_since(due) > MAX_LAG {
                bump(&self.stats.ticks_dropped, 1);
                self.frame_count = self.frame_count.wrapping_add(1);
            } else {
                self.emit_sample(due, CMD_CONTINUOUS);
            }
            s.next += 1;
        }
        self.stream = Some(s);
    }

    /// Device clock in milliseconds at a host instant.
    fn device_ms(&self, at: Instant) -> u32 {
        let host = at.saturating_duration_since(self.power_on).as_secs_f64();
        let ms = host * (1.0 + self.cfg.clock_drift_ppm * 1e-6) * 1000.0;
        (ms.max(0.0) as u64 % (1u64 << 32)) as u32
    }

    /// Queues one record per station for the sample taken at `at`.
    fn emit_sample(&mut self, at: Instant, command: u8) {
        if self.queue.len() > MAX_QUEUE {
            bump(&self.stats.ticks_dropped, 1);
            self.frame_count = self.frame_count.wrapping_add(1);
            return;
        }
        let t = at.saturating_duration_since(self.power_on).as_secs_f64();
        let poses = self.motion.sample(t);
        let timestamp = self.device_ms(at);
        let mut out = Vec::with_capacity(64 * self.cfg.stations.len());
        for (spec, items) in self.cfg.stations.iter().zip(&self.items) {
            let pose = poses.iter().find(|p| p.role == spec.role);
            let mut rec = record_for(spec.number, pose, self.units);
            rec.tag = self.cfg.tag;
            rec.command = command;
            rec.timestamp_ms = Some(timestamp);
            rec.frame_count = Some(self.frame_count);
            match self.format {
                OutputFormat::Binary => encode_binary_into(&mut out, &rec, items),
                OutputFormat::Ascii => encode_ascii_into(&mut out, &rec, items),
            }
        }
        self.frame_count = self.frame_count.wrapping_add(1);
        bump(&self.stats.ticks, 1);
        bump(&self.stats.records, self.cfg.stations.len() as u64);
        self.enqueue(&out);
    }

    fn enqueue(&mut self, bytes: &[u8]) {
        self.queue.extend(bytes);
    }

    /// Writes queued output as far as the slave's input buffer has room.
    fn flush_queue(&mut self) {
        while !self.queue.is_empty() {
            let pending = self.probe.bytes_to_read().map_or(PTY_CAPACITY, |n| n as usize);
            let room = PTY_CAPACITY.saturating_sub(pending + PTY_MARGIN);
            if room == 0 {
                return;
            }
            let (front, _) = self.queue.as_slices();
            let n = front.len().min(room).min(1024);
            let _ = self.master.set_timeout(Duration::from_millis(5));
            match self.master.write(&front[..n]) {
                Ok(0) => return,
                Ok(written) => {
                    self.queue.drain(..written);
                    bump(&self.stats.bytes_written, written as u64);
                }
                Err(_) => return,
            }
        }
    }
}

fn is_transient(e: &io::Error) -> bool {
    matches!(e.kind(), io::ErrorKind::TimedOut | io::ErrorKind::WouldBlock | io::ErrorKind::Interrupted)
}

/// A record with pose values for one station in device units.
fn record_for(station: u8, pose: Option<&StationPose>, units: Units) -> StationRecord {
    let (p, q) = pose.map_or(([0.0; 3], [1.0, 0.0, 0.0, 0.0]), |p| (p.position_m, p.quaternion_wxyz));
    let k = 1.0 / units.metres_per_unit();
    let e = quat_to_euler_deg(q);
    let d = quat_to_dcm(q);
    let mut rec = StationRecord::new(station);
    rec.position = Some([(p[0] * k) as f32, (p[1] * k) as f32, (p[2] * k) as f32]);
    rec.quaternion = Some([q[0] as f32, q[1] as f32, q[2] as f32, q[3] as f32]);
    rec.euler_deg = Some([e[0] as f32, e[1] as f32, e[2] as f32]);
    rec.dcm = Some(d.map(|v| v as f32));
    rec
}
