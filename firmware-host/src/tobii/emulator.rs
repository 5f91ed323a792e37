//! A Glasses 2 live-data emulator on a UDP socket, driven by the synthetic
//! [`crate::motion`] model.
//!
//! The emulator binds [`TobiiEmulatorConfig::bind`] (default `127.0.0.1:0`, an
//! ephemeral port; see [`TobiiEmulator::local_addr`]) and runs a thread named
//! `tobii-emu`. Every host that sent a `live.data.unicast` keep-alive with `op`
//! `start` within [`TobiiEmulatorConfig::keep_alive_timeout`] gets, per gaze tick
//! ([`TobiiEmulatorConfig::gaze_rate_hz`], default 50 Hz), one datagram each of pupil
//! diameter and gaze direction per eye (if [`TobiiEmulatorConfig::extra_packets`]),
//! then the gaze position, all with the same `gidx` and `ts` (µs since power-on). An
//! `op` `stop` ends a host's stream at once. At most [`MAX_PEERS`] hosts are served.
//!
//! # Gaze model
//!
//! The scene camera sits at [`HEAD_M`] looking at [`LOOK_AT_M`] (82° × 52° field of
//! view). The eyes fixate the object while the hand rests, reaches and holds, and
//! follow the hand once it moves away from the object on the return; every
//! fixation lasts 200–400 ms and lands within about 1° of its target (saccade-like
//! jumps), with a little fixational jitter per sample. Blinks (about one every
//! 3 s, 150 ms long) give samples with `s = 1` and no value.
//!
//! # Faults
//!
//! Unplug closes the socket; replug binds the same address again (or, if that fails,
//! the same IP on a new port: see [`crate::emu::FaultHandle::replug`]'s result), with
//! no hosts registered (they must send a keep-alive again) and the clock restarted. A
//! stall neither reads keep-alives nor sends (datagrams due are discarded). Garbage is
//! sent as one datagram to every active host; a corrupted packet is the gaze datagram
//! cut in half (broken JSON).

use super::codec::{
    encode_direction, encode_gaze, encode_pupil, parse_keep_alive, Eye, GazeDirection, GazeSample,
    PupilSample, KEEP_ALIVE_TIMEOUT, LIVE_DATA,
};
use crate::emu::grip::GripTracker;
use crate::emu::pty::Ticker;
use crate::emu::{Endpoint, FaultHandle, FaultShared, PlugOp, StoppedOnDrop, TruthLog, Worker};
use crate::motion::geom::{cross, dot, norm, normalize, sub, Vec3};
use crate::motion::{MotionConfig, MotionModel};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use std::collections::VecDeque;
use std::io;
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Default gaze rate.
pub const DEFAULT_GAZE_RATE_HZ: f64 = 50.0;
/// Most hosts served at a time.
pub const MAX_PEERS: usize = 8;
/// Scene camera position, metres (world frame of [`crate::motion`]).
pub const HEAD_M: Vec3 = [-0.15, 0.0, 0.45];
/// Point the scene camera looks at, metres.
pub const LOOK_AT_M: Vec3 = [0.15, 0.0, 0.0];
/// Scene camera field of view, degrees (horizontal, vertical).
pub const FOV_DEG: [f64; 2] = [82.0, 52.0];
/// Longest wait between checks of the stop flag and the faults.
const IDLE_WAIT: Duration = Duration::from_millis(20);
const BLINK_S: f64 = 0.15;
/// Waits shorter than this sleep rather than block in the socket (see [`Device::run`]).
const COARSE_WAIT: Duration = Duration::from_millis(5);

/// Emulator settings.
#[derive(Clone, Debug, PartialEq)]
pub struct TobiiEmulatorConfig {
    /// Address to bind (port 0: ephemeral).
    pub bind: SocketAddr,
    /// Gaze ticks per second (clamped to 1..=200).
    pub gaze_rate_hz: f64,
    /// Send pupil diameter and gaze direction packets too.
    pub extra_packets: bool,
    /// A host is served this long after its last keep-alive.
    pub keep_alive_timeout: Duration,
    /// Mean blinks per second.
    pub blink_rate_hz: f64,
    /// Seed for saccades, blinks and noise.
    pub seed: u64,
    /// Motion model driving hand and object.
    pub motion: MotionConfig,
    /// How fast the glasses' clock (`ts`) runs against the host, parts per million (the
    /// gaze rate follows it).
    pub clock_drift_ppm: f64,
    /// The network's timing; `None`: each datagram is sent at its sample's instant.
    pub network: Option<NetworkTiming>,
    /// Where to record each sent gaze sample's acquisition instant, by `ts` (µs).
    pub truth: Option<TruthLog>,
    /// When the scene's motion starts (shared with the other emulators of a session);
    /// `None`: at spawn. A replug restarts the glasses' clock, not the scene.
    pub start: Option<Instant>,
}

/// When the datagrams of a sample reach the network: `transport` (typically
/// [`super::TRANSPORT_MIN`]) plus a seeded uniform jitter of at most `jitter` plus
/// `extra_delay` (one the host's model does not know) after its acquisition; in order.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct NetworkTiming {
    pub transport: Duration,
    pub jitter: Duration,
    pub extra_delay: Duration,
    pub seed: u64,
}

impl Default for TobiiEmulatorConfig {
    fn default() -> Self {
        TobiiEmulatorConfig {
            bind: SocketAddr::from(([127, 0, 0, 1], 0)),
            gaze_rate_hz: DEFAULT_GAZE_RATE_HZ,
            extra_packets: true,
            keep_alive_timeout: KEEP_ALIVE_TIMEOUT,
            blink_rate_hz: 0.3,
            seed: 3,
            motion: MotionConfig::default(),
            clock_drift_ppm: 0.0,
            network: None,
            truth: None,
            start: None,
        }
    }
}

/// Counters of an emulator, readable while it runs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TobiiEmulatorStats {
    /// Valid keep-alive messages received (start or stop).
    pub keep_alives: u64,
    /// Datagrams that failed to parse as keep-alives.
    pub bad_keep_alives: u64,
    /// Gaze ticks with at least one host listening.
    pub ticks: u64,
    /// Gaze position packets sent (one per host per tick).
    pub gaze_sent: u64,
    /// Of those, invalid (blink) samples.
    pub invalid_sent: u64,
    /// Datagrams sent in total.
    pub datagrams_sent: u64,
}

#[derive(Debug, Default)]
struct SharedStats {
    keep_alives: AtomicU64,
    bad_keep_alives: AtomicU64,
    ticks: AtomicU64,
    gaze_sent: AtomicU64,
    invalid_sent: AtomicU64,
    datagrams_sent: AtomicU64,
}

fn bump(c: &AtomicU64, n: u64) {
    c.fetch_add(n, Ordering::Relaxed);
}

/// A running eye-tracker emulator; stops its thread on [`TobiiEmulator::stop`] or drop.
#[derive(Debug)]
pub struct TobiiEmulator {
    addr: SocketAddr,
    faults: Arc<FaultShared>,
    stats: Arc<SharedStats>,
    worker: Worker,
}

impl TobiiEmulator {
    /// Binds the socket and starts the emulator thread.
    pub fn spawn(config: TobiiEmulatorConfig) -> io::Result<TobiiEmulator> {
        let socket = UdpSocket::bind(config.bind)?;
        let addr = socket.local_addr()?;
        let faults = FaultShared::new(Endpoint::Udp(addr));
        let stats = Arc::new(SharedStats::default());
        let stop = Arc::new(AtomicBool::new(false));
        let device = Device::new(config, addr, socket, faults.clone(), stats.clone(), stop.clone());
        let worker = Worker::spawn("tobii-emu".to_string(), stop, move || device.run())?;
        Ok(TobiiEmulator { addr, faults, stats, worker })
    }

    /// The address the emulator was first bound to (the "glasses' port").
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// The current address (differs from [`TobiiEmulator::local_addr`] only if a
    /// replug could not rebind the same port).
    pub fn current_addr(&self) -> SocketAddr {
        FaultHandle::new(self.faults.clone()).endpoint().as_socket_addr().unwrap_or(self.addr)
    }

    /// Fault-injection handle.
    pub fn faults(&self) -> FaultHandle {
        FaultHandle::new(self.faults.clone())
    }

    /// Counters so far.
    pub fn stats(&self) -> TobiiEmulatorStats {
        let s = &self.stats;
        let load = |a: &AtomicU64| a.load(Ordering::Relaxed);
        TobiiEmulatorStats {
            keep_alives: load(&s.keep_alives),
            bad_keep_alives: load(&s.bad_keep_alives),
            ticks: load(&s.ticks),
            gaze_sent: load(&s.gaze_sent),
            invalid_sent: load(&s.invalid_sent),
            datagrams_sent: load(&s.datagrams_sent),
        }
    }

    /// Stops the thread and closes the socket.
    pub fn stop(mut self) {
        self.worker.shutdown();
    }
}

/// A host being served.
#[derive(Clone, Copy, Debug)]
struct Peer {
    addr: SocketAddr,
    last_keep_alive: Instant,
}

/// Where the eyes are looking and for how long.
#[derive(Clone, Copy, Debug)]
struct Fixation {
    point: [f64; 2],
    until_s: f64,
    on_hand: bool,
}

/// The emulated glasses, owned by the emulator thread.
struct Device {
    cfg: TobiiEmulatorConfig,
    addr: SocketAddr,
    socket: Option<UdpSocket>,
    faults: Arc<FaultShared>,
    stats: Arc<SharedStats>,
    stop: Arc<AtomicBool>,
    peers: Vec<Peer>,
    motion: MotionModel,
    grip: GripTracker,
    rng: ChaCha8Rng,
    ticker: Ticker,
    power_on: Instant,
    scene_start: Instant,
    /// Datagrams waiting for their release (in order), and the jitter's generator.
    outgoing: VecDeque<(Instant, Vec<u8>)>,
    network_rng: ChaCha8Rng,
    gidx: u64,
    fixation: Option<Fixation>,
    blink_until_s: f64,
    last_distance: Option<f64>,
    rate: f64,
}

impl Device {
    fn new(
        cfg: TobiiEmulatorConfig,
        addr: SocketAddr,
        socket: UdpSocket,
        faults: Arc<FaultShared>,
        stats: Arc<SharedStats>,
        stop: Arc<AtomicBool>,
    ) -> Device {
        let rate = if cfg.gaze_rate_hz.is_finite() { cfg.gaze_rate_hz.clamp(1.0, 200.0) } else { 50.0 };
        let now = Instant::now();
        let seed = cfg.network.as_ref().map_or(0, |n| n.seed);
        let cfg_drift = cfg.clock_drift_ppm;
        Device {
            scene_start: cfg.start.unwrap_or(now),
            outgoing: VecDeque::new(),
            network_rng: ChaCha8Rng::seed_from_u64(seed),
            motion: MotionModel::new(cfg.motion.clone()),
            rng: ChaCha8Rng::seed_from_u64(cfg.seed),
            cfg,
            addr,
            socket: Some(socket),
            faults,
            stats,
            stop,
            peers: Vec::new(),
            grip: GripTracker::default(),
            ticker: Ticker::new(now, rate * speed(&cfg_drift)),
            power_on: now,
            gidx: 0,
            fixation: None,
            blink_until_s: 0.0,
            last_distance: None,
            rate,
        }
    }

    fn run(mut self) {
        let _stopped = StoppedOnDrop(self.faults.clone());
        let mut buf = [0u8; 2048];
        while !self.stop.load(Ordering::SeqCst) {
            if let Some((seq, op)) = self.faults.take_request() {
                let result = self.plug(op);
                self.faults.complete(seq, result);
            }
            let Some(socket) = self.socket.as_ref() else {
                std::thread::sleep(IDLE_WAIT);
                continue;
            };
            let now = Instant::now();
            let stalled = self.faults.stalled_until(now);
            let mut wait = IDLE_WAIT.min(self.ticker.due().saturating_duration_since(now));
            if let Some((release, _)) = self.outgoing.front() {
                wait = wait.min(release.saturating_duration_since(now));
            }
            if let Some(until) = stalled {
                std::thread::sleep(wait.min(until.saturating_duration_since(now)));
            } else {
                // A socket timeout is counted in kernel ticks (4 ms at 250 Hz) and can
                // overshoot by one: it ends a coarse step early, and the last few
                // milliseconds before a tick or a release are slept, then the socket looked at.
                let received = if wait >= 2 * COARSE_WAIT {
                    let _ = socket.set_read_timeout(Some(wait - COARSE_WAIT));
                    socket.recv_from(&mut buf)
                } else {
                    std::thread::sleep(wait);
                    let _ = socket.set_nonblocking(true);
                    let received = socket.recv_from(&mut buf);
                    let _ = socket.set_nonblocking(false);
                    received
                };
                if let Ok((n, from)) = received {
                    self.on_datagram(&buf[..n], from);
                }
            }
            self.tick(stalled.is_some());
            if stalled.is_none() {
                self.send_released(Instant::now());
            }
        }
    }

    fn plug(&mut self, op: PlugOp) -> Result<Option<Endpoint>, String> {
        self.socket = None;
        self.peers.clear();
        self.outgoing.clear();
        let _ = self.faults.take_garbage();
        if op == PlugOp::Unplug {
            return Ok(None);
        }
        let socket = UdpSocket::bind(self.addr)
            .or_else(|_| UdpSocket::bind(SocketAddr::new(self.addr.ip(), 0)))
            .map_err(|e| format!("binding {}: {e}", self.addr.ip()))?;
        let addr = socket.local_addr().map_err(|e| e.to_string())?;
        self.socket = Some(socket);
        self.addr = addr;
        self.power_cycle();
        Ok(Some(Endpoint::Udp(addr)))
    }

    fn power_cycle(&mut self) {
        let now = Instant::now();
        self.motion = MotionModel::new(self.cfg.motion.clone());
        self.grip.reset();
        self.ticker = Ticker::new(now, self.rate * speed(&self.cfg.clock_drift_ppm));
        self.power_on = now;
        self.gidx = 0;
        self.fixation = None;
        self.blink_until_s = 0.0;
        self.last_distance = None;
    }

    fn on_datagram(&mut self, bytes: &[u8], from: SocketAddr) {
        let Ok(ka) = parse_keep_alive(bytes) else {
            bump(&self.stats.bad_keep_alives, 1);
            return;
        };
        if ka.kind != LIVE_DATA {
            return;
        }
        bump(&self.stats.keep_alives, 1);
        let now = Instant::now();
        match ka.op.as_str() {
            "start" => {
                if let Some(p) = self.peers.iter_mut().find(|p| p.addr == from) {
                    p.last_keep_alive = now;
                } else if self.peers.len() < MAX_PEERS {
                    self.peers.push(Peer { addr: from, last_keep_alive: now });
                }
            }
            "stop" => self.peers.retain(|p| p.addr != from),
            _ => {}
        }
    }

    /// Runs the due gaze ticks; sends to active hosts unless stalled.
    fn tick(&mut self, stalled: bool) {
        let now = Instant::now();
        let timeout = self.cfg.keep_alive_timeout;
        self.peers.retain(|p| now.duration_since(p.last_keep_alive) <= timeout);
        let mut due = Vec::new();
        let mut ticker = self.ticker;
        ticker.run_due(now, |at, late| {
            if !late {
                due.push(at);
            }
        });
        self.ticker = ticker;
        for at in due {
            let (datagrams, invalid, ts_us) = self.sample(at);
            if self.peers.is_empty() {
                continue;
            }
            if stalled {
                self.faults.count_discarded(datagrams.len() * self.peers.len());
                continue;
            }
            bump(&self.stats.ticks, 1);
            if let Some(truth) = &self.cfg.truth {
                truth.record(u64::try_from(ts_us).unwrap_or(0), at);
            }
            let release = self.release(at, now);
            for garbage in self.faults.take_garbage() {
                self.faults.count_garbage(garbage.len());
                self.send_all(&garbage);
            }
            let n = datagrams.len();
            for (k, mut d) in datagrams.into_iter().enumerate() {
                let gaze = k + 1 == n;
                if gaze {
                    bump(&self.stats.gaze_sent, self.peers.len() as u64);
                    if invalid {
                        bump(&self.stats.invalid_sent, self.peers.len() as u64);
                    }
                    if self.faults.take_corrupt() {
                        d.truncate(d.len() / 2);
                        self.faults.count_corrupted();
                    }
                }
                self.outgoing.push_back((release, d));
            }
        }
    }

    /// When the datagrams of the sample acquired at `at` go out (never before `now`, nor
    /// before those of an earlier sample).
    fn release(&mut self, at: Instant, now: Instant) -> Instant {
        let Some(n) = &self.cfg.network else { return now };
        let max = n.jitter.as_nanos() as u64;
        let jitter = Duration::from_nanos(if max == 0 { 0 } else { self.network_rng.gen_range(0..=max) });
        let release = (at + n.transport + jitter + n.extra_delay).max(now);
        self.outgoing.back().map_or(release, |(last, _)| release.max(*last))
    }

    /// Sends every datagram whose release has come.
    fn send_released(&mut self, now: Instant) {
        while self.outgoing.front().is_some_and(|(release, _)| *release <= now) {
            if let Some((_, d)) = self.outgoing.pop_front() {
                self.send_all(&d);
            }
        }
    }

    fn send_all(&self, datagram: &[u8]) {
        let Some(socket) = self.socket.as_ref() else {
            return;
        };
        for p in &self.peers {
            if socket.send_to(datagram, p.addr).is_ok() {
                bump(&self.stats.datagrams_sent, 1);
            }
        }
    }

    /// The datagrams of one gaze tick (the gaze position last), whether it is invalid,
    /// and its `ts`.
    fn sample(&mut self, at: Instant) -> (Vec<Vec<u8>>, bool, i64) {
        let device_s = at.saturating_duration_since(self.power_on).as_secs_f64();
        let ts_us = (device_s * speed(&self.cfg.clock_drift_ppm) * 1e6).round() as i64;
        let t = at.saturating_duration_since(self.scene_start).as_secs_f64();
        self.gidx += 1;
        let gidx = Some(self.gidx);
        let poses = self.motion.sample(t);
        let grip = self.grip.update(t, &poses, &self.cfg.motion.subject);
        // Blinks: a Poisson process.
        let p_blink = self.cfg.blink_rate_hz.max(0.0) / self.rate;
        if t >= self.blink_until_s && self.rng.gen::<f64>() < p_blink {
            self.blink_until_s = t + BLINK_S;
        }
        let blinking = t < self.blink_until_s;
        let status = i64::from(blinking);
        // Follow the hand once it moves away from the object, else look at the object.
        let d = norm(sub(grip.hand_m, grip.object_m));
        let receding = self.last_distance.is_some_and(|d0| d > d0 + 1e-4) && d > 0.08;
        self.last_distance = Some(d);
        let target = project(if receding { grip.hand_m } else { grip.object_m });
        let needs_saccade = match self.fixation {
            None => true,
            Some(f) => t >= f.until_s || f.on_hand != receding,
        };
        if needs_saccade {
            let n = Normal::new(0.0, 0.012).ok();
            let mut jump = || n.map_or(0.0, |d| d.sample(&mut self.rng));
            let point = [target[0] + jump(), target[1] + jump()];
            let until_s = t + self.rng.gen_range(0.2..0.4);
            self.fixation = Some(Fixation { point, until_s, on_hand: receding });
        }
        let fix = self.fixation.map_or(target, |f| f.point);
        let jitter = Normal::new(0.0, 0.0015).ok();
        let mut j = || jitter.map_or(0.0, |d| d.sample(&mut self.rng));
        let gp = [(fix[0] + j()).clamp(0.0, 1.0), (fix[1] + j()).clamp(0.0, 1.0)];
        let mut out = Vec::with_capacity(5);
        if self.cfg.extra_packets {
            let pd = 3.6 + 0.3 * (0.4 * t).sin();
            let dir = gaze_direction(gp);
            for eye in [Eye::Left, Eye::Right] {
                let value = (!blinking).then_some(pd + if eye == Eye::Left { 0.05 } else { -0.05 });
                out.push(encode_pupil(&PupilSample { ts_us, status, gidx, eye, pd: value }));
                let gd = (!blinking).then_some(dir);
                out.push(encode_direction(&GazeDirection { ts_us, status, gidx, eye, gd }));
            }
        }
        let gp = (!blinking).then_some(gp);
        out.push(encode_gaze(&GazeSample { ts_us, status, gidx, latency: Some(2.0), gp }));
        (out, blinking, ts_us)
    }
}

/// How fast a clock `drift_ppm` off runs against the host's.
fn speed(drift_ppm: &f64) -> f64 {
    (1.0 + drift_ppm * 1e-6).max(0.5)
}

/// The scene camera's axes: (forward, right, down).
fn camera_axes() -> (Vec3, Vec3, Vec3) {
    let f = normalize(sub(LOOK_AT_M, HEAD_M));
    let right = normalize(cross(f, [0.0, 0.0, 1.0]));
    let down = cross(f, right);
    (f, right, down)
}

/// Normalised image coordinates of a world point (not clamped).
pub fn project(point: Vec3) -> [f64; 2] {
    let (f, right, down) = camera_axes();
    let v = sub(point, HEAD_M);
    let z = dot(v, f).max(1e-6);
    let tx = (FOV_DEG[0].to_radians() / 2.0).tan();
    let ty = (FOV_DEG[1].to_radians() / 2.0).tan();
    [0.5 + dot(v, right) / z / (2.0 * tx), 0.5 + dot(v, down) / z / (2.0 * ty)]
}

/// Unit gaze direction in camera coordinates (x right, y down, z forward) for an image point.
fn gaze_direction(gp: [f64; 2]) -> [f64; 3] {
    let tx = (FOV_DEG[0].to_radians() / 2.0).tan();
    let ty = (FOV_DEG[1].to_radians() / 2.0).tan();
    normalize([(gp[0] - 0.5) * 2.0 * tx, (gp[1] - 0.5) * 2.0 * ty, 1.0])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn object_and_rest_are_in_view() {
        let object = project(MotionConfig::default().object_m);
        let rest = project(MotionConfig::default().rest_m);
        for p in [object, rest] {
            assert!(p.iter().all(|v| (0.05..0.95).contains(v)), "{p:?}");
        }
        // The object is further away (higher in the image) than the hand at rest.
        assert!(object[1] < rest[1], "{object:?} {rest:?}");
        assert!((object[0] - 0.5).abs() < 0.05);
        let d = gaze_direction([0.5, 0.5]);
        assert!((d[2] - 1.0).abs() < 1e-12);
    }
}
