//! A force-board emulator on a pseudo-terminal, driven by the synthetic
//! [`crate::motion`] model.
//!
//! Channel `k` carries the force of one contact: forces rise as the hand settles on
//! the object and stay up while it is held (the grasp state read off the model's
//! poses, see `crate::emu::grip`), with a slow ripple; otherwise they are zero. Each
//! channel has its own offset and gain ([`ForceEmulatorConfig::calibration`], drawn
//! from [`ForceEmulatorConfig::sensor_seed`]); readings are
//! `offset + F / newtons_per_count + noise`, rounded and clamped to 0..=1023.
//!
//! Lines are written whole (or, with [`crate::emu::SerialSetup::line`], byte by byte at the
//! line's baud after [`super::PROCESSING`]), at a fixed rate ([`ForceEmulatorConfig::rate_hz`], default
//! [`DEFAULT_RATE_HZ`]). A new `N` takes effect from the next line.
//! [`crate::emu::FaultHandle::corrupt_next`] replaces the first digit of the next
//! lines with `x`; injected garbage that does not end in `\n` merges with the next
//! line, which is then lost (the protocol has no other framing). A replug is a power
//! cycle (not streaming).
//!
//! The thread is named `forceboard-emu`; the stable link is
//! `<tmp>/graspdb-emu-<pid>-<n>/forceboard`.

use super::calibration::ChannelCalibration;
use super::codec::{encode_reading, CommandParser, HostCommand};
use super::{MAX_CHANNELS, MAX_COUNT};
use crate::emu::grip::GripTracker;
use crate::emu::pty::{Outbox, SerialDevice, SerialEmulator, Ticker};
use crate::emu::{Scene, SerialSetup};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use std::io;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// Default line rate.
pub const DEFAULT_RATE_HZ: f64 = 100.0;
/// Highest line rate accepted (8 channels of `1023,` take 40 bytes: ~2900 lines/s at 115200 baud).
pub const MAX_RATE_HZ: f64 = 1000.0;
/// Output queued beyond what the pty holds before lines are dropped.
const MAX_QUEUE: usize = 64 * 1024;

/// Emulator settings.
#[derive(Clone, Debug, PartialEq)]
pub struct ForceEmulatorConfig {
    /// Lines per second while streaming (clamped to 1..=[`MAX_RATE_HZ`]).
    pub rate_hz: f64,
    /// Force on each channel while the object is firmly held, newtons.
    pub peak_force_n: [f64; 8],
    /// Seed for the channels' offsets, gains and noise.
    pub sensor_seed: u64,
    /// Standard deviation of the reading noise, counts.
    pub noise_counts: f64,
    /// Motion, line timing ([`super::PROCESSING`]), truth log (by line index since
    /// streaming started) and scene start.
    pub setup: SerialSetup,
}

impl Default for ForceEmulatorConfig {
    fn default() -> Self {
        ForceEmulatorConfig {
            rate_hz: DEFAULT_RATE_HZ,
            peak_force_n: [6.0, 4.5, 3.5, 2.5, 1.5, 0.0, 0.0, 0.0],
            sensor_seed: 11,
            noise_counts: 1.5,
            setup: SerialSetup::default(),
        }
    }
}

impl ForceEmulatorConfig {
    /// The true calibration of each of the 8 channels: offsets in 20..60 counts,
    /// 0.01..0.03 N per count.
    pub fn calibration(&self) -> [ChannelCalibration; 8] {
        let mut rng = ChaCha8Rng::seed_from_u64(self.sensor_seed ^ 0xF0_4CE);
        std::array::from_fn(|_| ChannelCalibration {
            offset_counts: rng.gen_range(20.0..60.0f64).round(),
            newtons_per_count: rng.gen_range(0.01..0.03),
        })
    }
}

/// Counters of an emulator, readable while it runs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ForceEmulatorStats {
    /// Data lines queued.
    pub lines: u64,
    /// Lines dropped because the host was not reading or the thread fell behind.
    pub lines_dropped: u64,
    /// Command lines received (valid or not).
    pub commands: u64,
    /// Command lines that were not `0`..`8`.
    pub bad_commands: u64,
    /// Bytes written to the pty.
    pub bytes_written: u64,
}

#[derive(Debug, Default)]
struct SharedStats {
    lines: AtomicU64,
    dropped: AtomicU64,
    commands: AtomicU64,
    bad_commands: AtomicU64,
}

crate::serial_emulator!(ForceEmulator);

/// A running force-board emulator; stops its thread on [`ForceEmulator::stop`] or drop.
#[derive(Debug)]
pub struct ForceEmulator {
    inner: SerialEmulator,
    stats: Arc<SharedStats>,
    calibration: [ChannelCalibration; 8],
}

impl ForceEmulator {
    /// Opens a pty pair, creates the stable link and starts the emulator thread.
    pub fn spawn(config: ForceEmulatorConfig) -> io::Result<ForceEmulator> {
        let stats = Arc::new(SharedStats::default());
        let calibration = config.calibration();
        let line = config.setup.line.clone();
        let device = Device::new(config, stats.clone());
        let inner = SerialEmulator::spawn(device, "forceboard-emu", "forceboard", line)?;
        Ok(ForceEmulator { inner, stats, calibration })
    }

    /// The channels' true calibration.
    pub fn calibration(&self) -> [ChannelCalibration; 8] {
        self.calibration
    }

    /// Counters so far.
    pub fn stats(&self) -> ForceEmulatorStats {
        let load = |a: &AtomicU64| a.load(Ordering::Relaxed);
        ForceEmulatorStats {
            lines: load(&self.stats.lines),
            lines_dropped: load(&self.stats.dropped),
            commands: load(&self.stats.commands),
            bad_commands: load(&self.stats.bad_commands),
            bytes_written: self.inner.bytes_written(),
        }
    }
}

/// The emulated board, owned by the emulator thread.
struct Device {
    cfg: ForceEmulatorConfig,
    calibration: [ChannelCalibration; 8],
    stats: Arc<SharedStats>,
    parser: CommandParser,
    scene: Scene,
    grip: GripTracker,
    noise: ChaCha8Rng,
    channels: u8,
    stream: Option<Ticker>,
    rate: f64,
}

impl Device {
    fn new(cfg: ForceEmulatorConfig, stats: Arc<SharedStats>) -> Device {
        let rate =
            if cfg.rate_hz.is_finite() { cfg.rate_hz.clamp(1.0, MAX_RATE_HZ) } else { DEFAULT_RATE_HZ };
        Device {
            calibration: cfg.calibration(),
            scene: Scene::new(&cfg.setup, Instant::now()),
            noise: ChaCha8Rng::seed_from_u64(cfg.sensor_seed.wrapping_add(1)),
            grip: GripTracker::default(),
            parser: CommandParser::new(),
            cfg,
            stats,
            channels: 0,
            stream: None,
            rate,
        }
    }

    /// The counts the board reads at `at`.
    fn measure(&mut self, at: Instant) -> Vec<u16> {
        let (t, poses) = self.scene.sample(at);
        let grip = self.grip.update(t, &poses, &self.scene.motion().subject);
        let noise = Normal::new(0.0, self.cfg.noise_counts.max(0.0)).ok();
        (0..usize::from(self.channels))
            .map(|k| {
                let ripple = 1.0 + 0.04 * (2.0 * std::f64::consts::PI * 1.3 * t + k as f64).sin();
                let force = grip.load * self.cfg.peak_force_n[k].max(0.0) * ripple;
                let cal = self.calibration[k];
                let n = noise.map_or(0.0, |d| d.sample(&mut self.noise));
                let counts = cal.offset_counts + force / cal.newtons_per_count.max(1e-6) + n;
                counts.round().clamp(0.0, f64::from(MAX_COUNT)) as u16
            })
            .collect()
    }

    fn emit(&mut self, at: Instant, out: &mut Outbox) {
        if out.backlog() > MAX_QUEUE {
            self.stats.dropped.fetch_add(1, Ordering::Relaxed);
            return;
        }
        let counts = self.measure(at);
        out.data(encode_reading(&counts), at);
        self.stats.lines.fetch_add(1, Ordering::Relaxed);
        self.scene.log_next(at);
    }
}

impl SerialDevice for Device {
    fn on_input(&mut self, bytes: &[u8], now: Instant, _out: &mut Outbox) {
        self.parser.push(bytes);
        while let Some(line) = self.parser.next_line() {
            self.stats.commands.fetch_add(1, Ordering::Relaxed);
            match line {
                Some(HostCommand::Channels(n)) if (1..=MAX_CHANNELS).contains(&n) => {
                    self.channels = n;
                    if self.stream.is_none() {
                        self.stream = Some(Ticker::new(now, self.rate));
                        self.scene.restart_count();
                    }
                }
                Some(HostCommand::Stop) => self.stream = None,
                Some(HostCommand::Channels(_)) | None => {
                    self.stats.bad_commands.fetch_add(1, Ordering::Relaxed);
                }
            }
        }
    }

    fn poll(&mut self, now: Instant, out: &mut Outbox) {
        let Some(mut ticker) = self.stream else {
            return;
        };
        ticker.run_due(now, |due, late| {
            if late {
                self.stats.dropped.fetch_add(1, Ordering::Relaxed);
            } else {
                self.emit(due, out);
            }
        });
        self.stream = Some(ticker);
    }

    fn next_due(&self) -> Option<Instant> {
        self.stream.map(|t| t.due())
    }

    fn power_cycle(&mut self, _now: Instant) {
        self.parser = CommandParser::new();
        self.scene.power_cycle();
        self.grip.reset();
        self.channels = 0;
        self.stream = None;
    }

    fn corrupt(&mut self, packet: &mut Vec<u8>) {
        if let Some(first) = packet.first_mut() {
            *first = b'x';
        }
    }
}
