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
//! With [`crate::emu::SerialSetup::line`] the pty is paced like the RS-232 line (see
//! [`crate::emu::LineTiming`]): each record leaves [`super::PROCESSING`] (3.5 ms) after its
//! sample, at the configured baud. The motion is sampled at seconds since
//! [`crate::emu::SerialSetup::start`] (the session's scene start), the device clock at seconds
//! since power-on; with [`crate::emu::SerialSetup::truth`] each sample's instant is logged by
//! frame count.
//!
//! Output goes through a bounded queue and is written only as far as the slave's
//! input buffer has room, so a host that stops reading never blocks the thread: the
//! queue absorbs a few seconds, then whole samples are dropped (counted in
//! [`EmulatorStats::ticks_dropped`]).
//!
//! # Stable path and faults
//!
//! Besides the pty path ([`LibertyEmulator::port_path`]) the emulator offers a symlink
//! `<tmp>/graspdb-emu-<pid>-<n>/liberty` ([`LibertyEmulator::link_path`]) that follows
//! the device across [`crate::emu::FaultHandle::replug`]s, and a fault handle
//! ([`LibertyEmulator::faults`]); see [`crate::emu`] for what each fault does. A replug
//! is a power cycle: ASCII, inches, output list `2,4,1`, not streaming, frame count 0.
//! [`crate::emu::FaultHandle::corrupt_next`] damages one station record per count:
//! binary frames get a payload length one too large (the decoder reports a bad
//! length), ASCII lines get station digits `99` (reported as a bad line or garbage).

use super::codec::{
    encode_ascii_into, encode_binary_into, encode_station_map_tagged, encode_who_am_i, CommandParser,
    HostCommand, Item, OutputFormat, StationMap, StationRecord, Tag, Units, CMD_CONTINUOUS, CMD_SINGLE,
    DEFAULT_ITEMS, HEADER_LEN,
};
use crate::emu::pty::{Outbox, SerialDevice, SerialEmulator};
use crate::emu::{Scene, SerialSetup};
use crate::motion::geom::{quat_to_dcm, quat_to_euler_deg};
use crate::motion::StationPose;
use std::io;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Output queued beyond what the pty holds before samples are dropped.
const MAX_QUEUE: usize = 256 * 1024;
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
    /// Motion driving the poses, line timing ([`super::PROCESSING`]), truth log (by frame
    /// count) and scene start.
    pub setup: SerialSetup,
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
            setup: SerialSetup::default(),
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
}

impl SharedStats {
    fn snapshot(&self) -> EmulatorStats {
        EmulatorStats {
            records: self.records.load(Ordering::Relaxed),
            ticks: self.ticks.load(Ordering::Relaxed),
            ticks_dropped: self.ticks_dropped.load(Ordering::Relaxed),
            commands: self.commands.load(Ordering::Relaxed),
            bytes_written: 0,
        }
    }
}

fn bump(counter: &AtomicU64, n: u64) {
    counter.fetch_add(n, Ordering::Relaxed);
}

crate::serial_emulator!(LibertyEmulator);

/// A running emulator; stops its thread on [`LibertyEmulator::stop`] or drop.
#[derive(Debug)]
pub struct LibertyEmulator {
    inner: SerialEmulator,
    stats: Arc<SharedStats>,
}

impl LibertyEmulator {
    /// Opens a pty pair, creates the stable link and starts the emulator thread.
    pub fn spawn(config: EmulatorConfig) -> io::Result<LibertyEmulator> {
        let stats = Arc::new(SharedStats::default());
        let line = config.setup.line.clone();
        let device = Device::new(config, stats.clone());
        let inner = SerialEmulator::spawn(device, "liberty-emu", "liberty", line)?;
        Ok(LibertyEmulator { inner, stats })
    }

    /// Counters so far.
    pub fn stats(&self) -> EmulatorStats {
        let mut s = self.stats.snapshot();
        s.bytes_written = self.inner.bytes_written();
        s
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
    stats: Arc<SharedStats>,
    parser: CommandParser,
    /// The motion, sampled at seconds since the scene's start, and the truth log.
    scene: Scene,
    format: OutputFormat,
    units: Units,
    items: Vec<Vec<Item>>,
    stream: Option<Schedule>,
    frame_count: u32,
    power_on: Instant,
    period: Duration,
}

impl Device {
    fn new(mut cfg: EmulatorConfig, stats: Arc<SharedStats>) -> Self {
        cfg.stations.retain(|s| (1..=16).contains(&s.number));
        let rate = if cfg.rate_hz.is_finite() { cfg.rate_hz.clamp(1.0, 2000.0) } else { 240.0 };
        let speed = (1.0 + cfg.clock_drift_ppm * 1e-6).max(0.5);
        let items = vec![DEFAULT_ITEMS.to_vec(); cfg.stations.len()];
        let now = Instant::now();
        Device {
            scene: Scene::new(&cfg.setup, now),
            period: Duration::from_secs_f64(1.0 / (rate * speed)),
            cfg,
            stats,
            parser: CommandParser::new(),
            format: OutputFormat::Ascii,
            units: Units::Inches,
            items,
            stream: None,
            frame_count: 0,
            power_on: now,
        }
    }

    fn due_at(&self, s: &Schedule, n: u64) -> Instant {
        let n32 = u32::try_from(n).unwrap_or(u32::MAX);
        s.start + self.period * n32
    }

    fn handle(&mut self, cmd: HostCommand, out: &mut Outbox) {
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
                self.emit_sample(Instant::now(), CMD_SINGLE, out);
            }
            HostCommand::StationMap => {
                let map = self.cfg.station_map();
                out.reply(encode_station_map_tagged(self.cfg.tag, map.detected, map.active));
            }
            HostCommand::WhoAmI => out.reply(encode_who_am_i(&self.cfg.who_am_i_text())),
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

    /// Device clock in milliseconds at a host instant.
    fn device_ms(&self, at: Instant) -> u32 {
        let host = at.saturating_duration_since(self.power_on).as_secs_f64();
        let ms = host * (1.0 + self.cfg.clock_drift_ppm * 1e-6) * 1000.0;
        (ms.max(0.0) as u64 % (1u64 << 32)) as u32
    }

    /// Queues one record per station (one packet each) for the sample taken at `at`.
    fn emit_sample(&mut self, at: Instant, command: u8, out: &mut Outbox) {
        if out.backlog() > MAX_QUEUE {
            bump(&self.stats.ticks_dropped, 1);
            self.frame_count = self.frame_count.wrapping_add(1);
            return;
        }
        let (_, poses) = self.scene.sample(at);
        let timestamp = self.device_ms(at);
        self.scene.log(u64::from(self.frame_count), at);
        for (spec, items) in self.cfg.stations.iter().zip(&self.items) {
            let pose = poses.iter().find(|p| p.role == spec.role);
            let mut rec = record_for(spec.number, pose, self.units);
            rec.tag = self.cfg.tag;
            rec.command = command;
            rec.timestamp_ms = Some(timestamp);
            rec.frame_count = Some(self.frame_count);
            let mut frame = Vec::with_capacity(64);
            match self.format {
                OutputFormat::Binary => encode_binary_into(&mut frame, &rec, items),
                OutputFormat::Ascii => encode_ascii_into(&mut frame, &rec, items),
            }
            out.data(frame, at);
        }
        self.frame_count = self.frame_count.wrapping_add(1);
        bump(&self.stats.ticks, 1);
        bump(&self.stats.records, self.cfg.stations.len() as u64);
    }
}

impl SerialDevice for Device {
    fn on_input(&mut self, bytes: &[u8], _now: Instant, out: &mut Outbox) {
        self.parser.push(bytes);
        while let Some(cmd) = self.parser.next_command() {
            bump(&self.stats.commands, 1);
            self.handle(cmd, out);
        }
    }

    /// Emits every sample whose deadline has passed; drops samples that are far behind.
    fn poll(&mut self, now: Instant, out: &mut Outbox) {
        let Some(mut s) = self.stream else {
            return;
        };
        while self.due_at(&s, s.next) <= now {
            let due = self.due_at(&s, s.next);
            if now.duration_since(due) > MAX_LAG {
                bump(&self.stats.ticks_dropped, 1);
                self.frame_count = self.frame_count.wrapping_add(1);
            } else {
                self.emit_sample(due, CMD_CONTINUOUS, out);
            }
            s.next += 1;
        }
        self.stream = Some(s);
    }

    fn next_due(&self) -> Option<Instant> {
        self.stream.map(|s| self.due_at(&s, s.next))
    }

    fn power_cycle(&mut self, now: Instant) {
        self.parser = CommandParser::new();
        self.scene.power_cycle();
        self.format = OutputFormat::Ascii;
        self.units = Units::Inches;
        self.items = vec![DEFAULT_ITEMS.to_vec(); self.cfg.stations.len()];
        self.stream = None;
        self.frame_count = 0;
        self.power_on = now;
        self.scene.restart_count();
    }

    /// Binary frames: payload length + 1; ASCII lines: station `99`.
    fn corrupt(&mut self, packet: &mut Vec<u8>) {
        if packet.len() >= HEADER_LEN && Tag::from_bytes(packet[0], packet[1]).is_some() {
            let len = u16::from_le_bytes([packet[6], packet[7]]).wrapping_add(1);
            packet[6..8].copy_from_slice(&len.to_le_bytes());
        } else if packet.len() >= 2 {
            packet[0] = b'9';
            packet[1] = b'9';
        }
    }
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
