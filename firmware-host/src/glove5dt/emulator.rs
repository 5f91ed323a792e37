//! A 5DT Data Glove 5 emulator on a pseudo-terminal, driven by the synthetic
//! [`crate::motion`] model.
//!
//! Finger flexion follows the grasp phase read off the model's poses (see
//! `crate::emu::grip`): relaxed at rest, opening during the reach, closing as the
//! hand arrives at the object, closed while holding, opening again on the return. Each
//! emulated glove has its own raw range per finger (drawn from
//! [`GloveEmulatorConfig::sensor_seed`], see [`GloveEmulatorConfig::raw_range`]), the
//! way real flexure sensors differ, plus Gaussian noise. Pitch and roll come from the
//! hand's orientation: `128 + angle · 127 / 90°`, clamped, for the elevation and roll
//! angles of the hand frame (0 when no tilt sensor is configured).
//!
//! Streaming runs at a fixed rate ([`GloveEmulatorConfig::rate_hz`], default
//! [`DEFAULT_RATE_HZ`]); every received byte first stops a stream and is then executed
//! (see [`super`]). [`crate::emu::FaultHandle::corrupt_next`] adds one to the checksum
//! byte of the next samples; a replug is a power cycle (not streaming).
//!
//! The thread is named `glove5dt-emu`; the stable link is
//! `<tmp>/graspdb-emu-<pid>-<n>/glove5dt`.

use super::calibration::GloveRange;
use super::codec::{encode_info, encode_sample, GloveInfo, GloveSample, HostCommand, ACK};
use crate::emu::grip::GripTracker;
use crate::emu::pty::{Outbox, SerialDevice, SerialEmulator, Ticker};
use crate::emu::{Scene, SerialSetup};
use crate::motion::geom::quat_to_euler_deg;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use std::io;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// Default streaming rate.
pub const DEFAULT_RATE_HZ: f64 = 75.0;
/// Highest rate a 9-byte packet allows at 19200 baud (8N1: 1920 bytes/s).
pub const MAX_RATE_HZ: f64 = 213.0;
/// Output queued beyond what the pty holds before samples are dropped.
const MAX_QUEUE: usize = 16 * 1024;

/// Emulator settings.
#[derive(Clone, Debug, PartialEq)]
pub struct GloveEmulatorConfig {
    /// Samples per second while streaming (clamped to 1..=[`MAX_RATE_HZ`]).
    pub rate_hz: f64,
    /// Reported in the info block.
    pub right_hand: bool,
    /// Tilt sensor fitted (pitch/roll bytes are 0 otherwise).
    pub pitch_roll: bool,
    /// Firmware version (major, minor) in the info block.
    pub version: (u8, u8),
    /// Seed for this glove's raw sensor ranges and its noise.
    pub sensor_seed: u64,
    /// Standard deviation of the raw reading noise, counts.
    pub noise_counts: f64,
    /// Motion, line timing ([`super::PROCESSING`]), truth log (by sample index since
    /// streaming started) and scene start.
    pub setup: SerialSetup,
}

impl Default for GloveEmulatorConfig {
    fn default() -> Self {
        GloveEmulatorConfig {
            rate_hz: DEFAULT_RATE_HZ,
            right_hand: true,
            pitch_roll: true,
            version: (1, 2),
            sensor_seed: 5,
            noise_counts: 1.0,
            setup: SerialSetup::default(),
        }
    }
}

impl GloveEmulatorConfig {
    /// The info block the glove reports.
    pub fn info(&self) -> GloveInfo {
        GloveInfo {
            version_major: self.version.0,
            version_minor: self.version.1,
            right_hand: self.right_hand,
            pitch_roll: self.pitch_roll,
        }
    }

    /// The raw reading of each finger fully open (`min`) and fully flexed (`max`),
    /// before noise: open in 15..70, flexed in 160..245, drawn from `sensor_seed`.
    pub fn raw_range(&self) -> GloveRange {
        let mut rng = ChaCha8Rng::seed_from_u64(self.sensor_seed ^ 0x05D7_610E);
        let mut range = GloveRange::default();
        for f in 0..5 {
            range.min[f] = rng.gen_range(15..70);
            range.max[f] = rng.gen_range(160..245);
        }
        range
    }
}

/// Counters of an emulator, readable while it runs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct GloveEmulatorStats {
    /// Sample packets queued (streamed or single).
    pub samples: u64,
    /// Samples dropped because the host was not reading or the thread fell behind.
    pub samples_dropped: u64,
    /// Command bytes received.
    pub commands: u64,
    /// Bytes written to the pty.
    pub bytes_written: u64,
}

#[derive(Debug, Default)]
struct SharedStats {
    samples: AtomicU64,
    dropped: AtomicU64,
    commands: AtomicU64,
}

crate::serial_emulator!(GloveEmulator);

/// A running glove emulator; stops its thread on [`GloveEmulator::stop`] or drop.
#[derive(Debug)]
pub struct GloveEmulator {
    inner: SerialEmulator,
    stats: Arc<SharedStats>,
    range: GloveRange,
}

impl GloveEmulator {
    /// Opens a pty pair, creates the stable link and starts the emulator thread.
    pub fn spawn(config: GloveEmulatorConfig) -> io::Result<GloveEmulator> {
        let stats = Arc::new(SharedStats::default());
        let range = config.raw_range();
        let line = config.setup.line.clone();
        let device = Device::new(config, stats.clone());
        let inner = SerialEmulator::spawn(device, "glove5dt-emu", "glove5dt", line)?;
        Ok(GloveEmulator { inner, stats, range })
    }

    /// The glove's true raw ranges (what a calibration should find, up to noise).
    pub fn raw_range(&self) -> GloveRange {
        self.range
    }

    /// Counters so far.
    pub fn stats(&self) -> GloveEmulatorStats {
        let load = |a: &AtomicU64| a.load(Ordering::Relaxed);
        GloveEmulatorStats {
            samples: load(&self.stats.samples),
            samples_dropped: load(&self.stats.dropped),
            commands: load(&self.stats.commands),
            bytes_written: self.inner.bytes_written(),
        }
    }
}

/// The emulated glove, owned by the emulator thread.
struct Device {
    cfg: GloveEmulatorConfig,
    range: GloveRange,
    stats: Arc<SharedStats>,
    scene: Scene,
    grip: GripTracker,
    noise: ChaCha8Rng,
    stream: Option<Ticker>,
    rate: f64,
}

impl Device {
    fn new(cfg: GloveEmulatorConfig, stats: Arc<SharedStats>) -> Device {
        let rate =
            if cfg.rate_hz.is_finite() { cfg.rate_hz.clamp(1.0, MAX_RATE_HZ) } else { DEFAULT_RATE_HZ };
        Device {
            range: cfg.raw_range(),
            scene: Scene::new(&cfg.setup, Instant::now()),
            noise: ChaCha8Rng::seed_from_u64(cfg.sensor_seed.wrapping_add(1)),
            grip: GripTracker::default(),
            cfg,
            stats,
            stream: None,
            rate,
        }
    }

    /// The sample the glove measures at `at`.
    fn measure(&mut self, at: Instant) -> GloveSample {
        let (t, poses) = self.scene.sample(at);
        let grip = self.grip.update(t, &poses, &self.scene.motion().subject);
        let noise = Normal::new(0.0, self.cfg.noise_counts.max(0.0)).ok();
        let flexion = grip.finger_flexion();
        let mut fingers = [0u8; 5];
        for (f, v) in fingers.iter_mut().enumerate() {
            let flex = flexion[f];
            let (lo, hi) = (f64::from(self.range.min[f]), f64::from(self.range.max[f]));
            let n = noise.map_or(0.0, |d| d.sample(&mut self.noise));
            *v = (lo + flex * (hi - lo) + n).round().clamp(0.0, 255.0) as u8;
        }
        let (pitch, roll) = if self.cfg.pitch_roll {
            let q =
                poses.iter().find(|p| p.role == "index").map_or([1.0, 0.0, 0.0, 0.0], |p| p.quaternion_wxyz);
            let e = quat_to_euler_deg(q);
            (tilt_byte(e[1]), tilt_byte(e[2]))
        } else {
            (0, 0)
        };
        GloveSample { fingers, pitch, roll }
    }

    /// Queues the sample measured at `at`; returns whether it was sent.
    fn emit(&mut self, at: Instant, out: &mut Outbox) -> bool {
        if out.backlog() > MAX_QUEUE {
            self.stats.dropped.fetch_add(1, Ordering::Relaxed);
            return false;
        }
        let s = self.measure(at);
        out.data(encode_sample(&s).to_vec(), at);
        self.stats.samples.fetch_add(1, Ordering::Relaxed);
        true
    }

    /// Streaming (re)starts: sample indices count from 0 again.
    fn start_stream(&mut self, now: Instant) {
        self.stream = Some(Ticker::new(now, self.rate));
        self.scene.restart_count();
    }
}

/// `128 + angle · 127 / 90°`, clamped to 0..=255.
fn tilt_byte(angle_deg: f64) -> u8 {
    (128.0 + angle_deg * 127.0 / 90.0).round().clamp(0.0, 255.0) as u8
}

impl SerialDevice for Device {
    fn on_input(&mut self, bytes: &[u8], now: Instant, out: &mut Outbox) {
        for &b in bytes {
            self.stats.commands.fetch_add(1, Ordering::Relaxed);
            self.stream = None;
            match HostCommand::from_byte(b) {
                HostCommand::Ping => out.reply(vec![ACK]),
                HostCommand::GetInfo => out.reply(encode_info(&self.cfg.info()).to_vec()),
                HostCommand::Single => {
                    self.emit(now, out);
                }
                HostCommand::Stream => self.start_stream(now),
                HostCommand::Other(_) => {}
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
            } else if self.emit(due, out) {
                self.scene.log_next(due);
            }
        });
        self.stream = Some(ticker);
    }

    fn next_due(&self) -> Option<Instant> {
        self.stream.map(|t| t.due())
    }

    fn power_cycle(&mut self, _now: Instant) {
        self.scene.power_cycle();
        self.grip.reset();
        self.stream = None;
    }

    fn corrupt(&mut self, packet: &mut Vec<u8>) {
        if let Some(last) = packet.last_mut() {
            *last = last.wrapping_add(1);
        }
    }
}
