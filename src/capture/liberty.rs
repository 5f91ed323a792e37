//! The Polhemus Liberty device: serial bytes -> raw channel + `/tf` samples.
//!
//! The device thread reads the port, keeps every byte on `/<name>/raw`, groups the
//! decoded station records of one frame count into one `TFMessage`, and stamps it with the
//! clock fit of the frame counter. A port that fails or falls silent for longer than
//! `reconnect_after` is closed and reopened with backoff (an unplugged USB adapter comes
//! back under the same path, by udev name or by the emulator's symlink) and the tracker
//! is configured again; the interruption is recorded as a gap.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use firmware_host::liberty::codec::{Event as CodecEvent, StationRecord, Units, DRIVER_ITEMS};
use firmware_host::liberty::driver::{LibertyDriver, StationMap};
use firmware_host::liberty::emulator::{EmulatorConfig, LibertyEmulator, StationSpec as EmuStation};
use firmware_host::motion::MotionConfig;
use serialport::TTYPort;

use super::device::{Device, DeviceContext, DeviceReport, OpenDevice, StreamDecl};
use super::gaps::GapTracker;
use super::streams::{Payload, WriterGone};
use super::CaptureError;
use crate::catalog::Catalog;
use crate::clock::{ClockFit, ClockFitParams};
use crate::config::LibertyConfig;
use crate::encoding::{GraspPosterior, Header, MessageType, TfMessage, TransformStamped};
use crate::recognition::trajectory::{ClassifyParams, Model, OnlineEvent, OnlineRecogniser, SegmentParams};

/// The parent frame of every station transform.
pub const TRACKER_FRAME: &str = "tracker";

const TF: usize = 0;
const CLOCK: usize = 1;
const RAW: usize = 2;

/// How long a silent port is tolerated before it is reopened.
const RECONNECT_AFTER: Duration = Duration::from_secs(1);
const BACKOFF_MIN: Duration = Duration::from_millis(100);
const BACKOFF_MAX: Duration = Duration::from_secs(2);

/// What was learned about the device when it was opened.
#[derive(Debug, Clone)]
struct LibertyMeta {
    active: Vec<u8>,
    roles: BTreeMap<u8, String>,
}

/// Opens the port (starting the emulator first when configured), detects and configures.
pub fn open(
    name: &str,
    cfg: &LibertyConfig,
    motion: &MotionConfig,
    trajectory_model: Option<&Model>,
) -> Result<OpenDevice, CaptureError> {
    let device_err = |message: String| CaptureError::Device { device: name.to_string(), message };
    let emulator = if cfg.emulated {
        let stations = if cfg.stations.is_empty() {
            EmulatorConfig::default().stations
        } else {
            cfg.stations.iter().map(|s| EmuStation { number: s.number, role: s.role.clone() }).collect()
        };
        let config = EmulatorConfig {
            stations,
            rate_hz: cfg.rate_hz,
            clock_drift_ppm: cfg.emulator.clock_drift_ppm,
            motion: motion.clone(),
            ..EmulatorConfig::default()
        };
        Some(LibertyEmulator::spawn(config).map_err(|e| device_err(format!("emulator: {e}")))?)
    } else {
        None
    };
    let port = match (&emulator, &cfg.port) {
        (Some(emu), _) => emu.link_path().display().to_string(),
        (None, Some(p)) => p.clone(),
        (None, None) => return Err(device_err("no port configured".into())),
    };
    let (driver, who_am_i, map) = connect(&port, cfg.baud).map_err(device_err)?;
    let active = map.active_stations();
    let roles: BTreeMap<u8, String> = active
        .iter()
        .map(|&n| {
            let role = cfg.stations.iter().find(|s| s.number == n).map(|s| s.role.clone());
            (n, role.unwrap_or_else(|| format!("station{n}")))
        })
        .collect();
    let info = serde_json::json!({
        "port": port,
        "emulated": cfg.emulated,
        "who_am_i": who_am_i.trim(),
        "detected_bitmap": map.detected,
        "active_bitmap": map.active,
        "stations": roles,
        "units": "cm",
        "items": DRIVER_ITEMS.iter().map(|i| i.code()).collect::<Vec<_>>(),
        "rate_hz": cfg.rate_hz,
        "baud": cfg.baud,
    });
    let (model, serial) = model_and_serial(&who_am_i);
    let mut streams = vec![
        StreamDecl { suffix: "tf", message_type: MessageType::TfMessage },
        StreamDecl { suffix: "clock", message_type: MessageType::ClockModel },
    ];
    if cfg.raw {
        streams.push(StreamDecl { suffix: "raw", message_type: MessageType::RawBytes });
    }
    let live = trajectory_model.and_then(|m| LiveRecognition::new(name, m, streams.len()));
    if live.is_some() {
        streams.push(StreamDecl { suffix: "grasp_posterior", message_type: MessageType::GraspPosterior });
    }
    let body = LibertyDevice {
        driver: Some(driver),
        port,
        baud: cfg.baud,
        period_ns: 1e9 / cfg.rate_hz,
        meta: LibertyMeta { active, roles },
        raw: cfg.raw,
        live,
    };
    Ok(OpenDevice {
        name: name.to_string(),
        kind: "liberty",
        model,
        serial,
        info,
        streams,
        faults: emulator.as_ref().map(|e| e.faults()),
        emulator: emulator.map(|e| Box::new(e) as Box<dyn Send>),
        body: Box::new(body),
    })
}

/// Opens and configures: stop any stream, who-am-I, station map, binary cm output.
fn connect(port: &str, baud: u32) -> Result<(LibertyDriver<TTYPort>, String, StationMap), String> {
    let mut driver = LibertyDriver::open(port, baud).map_err(|e| format!("{port}: {e}"))?;
    driver.stop().map_err(|e| format!("{port}: stopping a previous stream: {e}"))?;
    let who_am_i = driver.who_am_i().map_err(|e| format!("{port}: who-am-I: {e}"))?;
    let map = driver.station_map().map_err(|e| format!("{port}: station map: {e}"))?;
    if map.active_stations().is_empty() {
        return Err(format!("{port}: no active stations (detected bitmap {:#06x})", map.detected));
    }
    driver.configure(Units::Centimetres, &DRIVER_ITEMS).map_err(|e| format!("{port}: configure: {e}"))?;
    Ok((driver, who_am_i, map))
}

/// Model and serial as the who-am-I text gives them (best effort, for the catalog).
pub fn model_and_serial(who_am_i: &str) -> (String, String) {
    let text = who_am_i.trim();
    let serial = text
        .split(|c: char| c == ',' || c.is_whitespace())
        .skip_while(|w| !w.eq_ignore_ascii_case("serial"))
        .nth(1)
        .unwrap_or("")
        .to_string();
    let model = text.split(',').next().unwrap_or("Polhemus Liberty").trim().to_string();
    (model, serial)
}

struct LibertyDevice {
    driver: Option<LibertyDriver<TTYPort>>,
    port: String,
    baud: u32,
    period_ns: f64,
    meta: LibertyMeta,
    raw: bool,
    live: Option<LiveRecognition>,
}

/// Frames of one sample (same frame count) gathered across stations.
struct Group {
    frame_count: u32,
    host_ns: u64,
    records: Vec<StationRecord>,
}

struct Streamer {
    ctx: DeviceContext,
    meta: LibertyMeta,
    period_ns: f64,
    fit: ClockFit,
    gaps: GapTracker,
    last: Option<(u32, u64)>,
    group: Option<Group>,
    report: DeviceReport,
    live: Option<LiveRecognition>,
}

impl Device for LibertyDevice {
    fn run(mut self: Box<Self>, ctx: DeviceContext) -> DeviceReport {
        let mut s = Streamer {
            ctx,
            meta: self.meta.clone(),
            period_ns: self.period_ns,
            fit: ClockFit::new(ClockFitParams::default()),
            gaps: GapTracker::new(self.period_ns, 5.0),
            last: None,
            group: None,
            report: DeviceReport::default(),
            live: self.live.take(),
        };
        let raw = self.raw.then(|| s.ctx.stream(RAW));
        let mut buf = vec![0u8; 8192];
        let mut offset = 0u64;
        let mut backoff = BACKOFF_MIN;
        let mut last_bytes = Instant::now();
        let mut streaming = false;
        while !s.ctx.stopped() {
            let Some(driver) = self.driver.as_mut() else {
                std::thread::sleep(backoff);
                backoff = (backoff * 2).min(BACKOFF_MAX);
                match connect(&self.port, self.baud) {
                    Ok((driver, _, map)) => {
                        tracing::warn!(device = %s.ctx.name, "reconnected ({} active stations)", map.active_stations().len());
                        self.driver = Some(driver);
                        streaming = false;
                        s.last = None;
                        backoff = BACKOFF_MIN;
                        last_bytes = Instant::now();
                    }
                    Err(e) => tracing::debug!(device = %s.ctx.name, "reconnect failed: {e}"),
                }
                continue;
            };
            if !streaming {
                if let Err(e) = driver.start_continuous() {
                    s.disconnected(&mut self.driver, format!("start continuous output: {e}"));
                    continue;
                }
                streaming = true;
            }
            let n = match driver.read_available(&mut buf) {
                Ok(n) => n,
                Err(e) => {
                    s.disconnected(&mut self.driver, format!("serial read: {e}"));
                    continue;
                }
            };
            let host_ns = s.ctx.clock.now_ns();
            if n == 0 {
                if s.gaps.on_idle(host_ns) {
                    tracing::warn!(device = %s.ctx.name, "no data: stalled");
                }
                if last_bytes.elapsed() > RECONNECT_AFTER {
                    s.disconnected(
                        &mut self.driver,
                        format!("silent for {} ms", RECONNECT_AFTER.as_millis()),
                    );
                }
                continue;
            }
            last_bytes = Instant::now();
            let data = &buf[..n];
            if let Some(raw) = raw {
                if s.ctx.send_raw(raw, host_ns, offset, data).is_err() {
                    break;
                }
            }
            offset += n as u64;
            let decoder = driver.decoder_mut();
            decoder.push(data);
            let mut events = Vec::new();
            while let Some(ev) = decoder.next_event() {
                events.push(ev);
            }
            if s.handle(events, host_ns).is_err() {
                break;
            }
        }
        if let Some(g) = s.group.take() {
            // The writer may already be gone; the last sample is then lost with it.
            let _ = s.emit(g);
        }
        if let Some(driver) = self.driver.as_mut() {
            if let Err(e) = driver.stop() {
                tracing::warn!(device = %s.ctx.name, "stopping the stream: {e}");
            }
        }
        let now = s.ctx.clock.now_ns();
        if let Some(gap) = s.gaps.finish(now) {
            let _ = s.ctx.send_gap(s.ctx.stream(TF), &gap);
            s.report.gaps.push(gap);
        }
        s.report.final_clock = s.fit.map().map(|m| ("frame_count".to_string(), m));
        s.report
    }
}

impl Streamer {
    fn disconnected(&mut self, driver: &mut Option<LibertyDriver<TTYPort>>, why: String) {
        tracing::error!(device = %self.ctx.name, "{why}; reconnecting");
        let now = self.ctx.clock.now_ns();
        self.gaps.on_disconnect(now, why);
        *driver = None;
        self.group = None;
    }

    fn handle(&mut self, events: Vec<CodecEvent>, host_ns: u64) -> Result<(), WriterGone> {
        for ev in events {
            match ev {
                CodecEvent::Record(r) => {
                    let Some(frame_count) = r.frame_count else {
                        self.count_decode_error("record without a frame count");
                        continue;
                    };
                    let same = self.group.as_ref().is_some_and(|g| g.frame_count == frame_count);
                    if !same {
                        if let Some(g) = self.group.take() {
                            self.emit(g)?;
                        }
                        self.group = Some(Group { frame_count, host_ns, records: Vec::new() });
                    }
                    let complete = self.group.as_mut().is_some_and(|g| {
                        g.records.push(r);
                        g.records.len() >= self.meta.active.len()
                    });
                    if complete {
                        if let Some(g) = self.group.take() {
                            self.emit(g)?;
                        }
                    }
                }
                CodecEvent::Error(e) => self.count_decode_error(&e.to_string()),
                other => tracing::debug!(device = %self.ctx.name, "ignored while streaming: {other:?}"),
            }
        }
        Ok(())
    }

    fn count_decode_error(&mut self, what: &str) {
        self.report.decode_errors += 1;
        self.ctx.count_decode_errors(self.ctx.stream(TF), 1);
        tracing::debug!(device = %self.ctx.name, "decode error: {what}");
    }

    fn emit(&mut self, g: Group) -> Result<(), WriterGone> {
        let device_ns = (f64::from(g.frame_count) * self.period_ns).round() as i64;
        if self.fit.add(device_ns, g.host_ns) {
            if let Some(map) = self.fit.map() {
                let clock = self.ctx.stream(CLOCK);
                self.ctx.send_clock(clock, "frame_count", &map, g.host_ns)?;
            }
        }
        let stamp = self.fit.stamp(device_ns).unwrap_or(g.host_ns);
        let tf = self.ctx.stream(TF);
        if let Some(gap) = self.gaps.on_data(g.host_ns) {
            self.ctx.send_gap(tf, &gap)?;
            self.report.gaps.push(gap);
        } else if let Some((last_count, last_stamp)) = self.last {
            let missing = u64::from(g.frame_count.wrapping_sub(last_count)).saturating_sub(1);
            if missing > 0 && g.frame_count > last_count {
                let gap = self.gaps.skipped(last_stamp, stamp, missing);
                self.ctx.send_gap(tf, &gap)?;
                self.report.gaps.push(gap);
            }
        }
        self.last = Some((g.frame_count, stamp));
        let transforms: Vec<TransformStamped> =
            g.records.iter().map(|r| station_transform(r, &self.meta.roles, stamp)).collect();
        self.report.samples += 1;
        if let Some(live) = self.live.as_mut() {
            for m in live.push(&transforms, stamp) {
                let stream = self.ctx.stream(live.stream);
                self.ctx.send(stream, g.host_ns, stamp, Payload::GraspPosterior(m))?;
            }
        }
        self.ctx.send(tf, g.host_ns, stamp, Payload::Tf(TfMessage { transforms }))
    }
}

/// One station as a transform of its role frame in the tracker frame, metres, ROS order.
fn station_transform(r: &StationRecord, roles: &BTreeMap<u8, String>, stamp_ns: u64) -> TransformStamped {
    let metres = Units::Centimetres.metres_per_unit();
    let p = r.position.unwrap_or([0.0; 3]);
    let q = r.quaternion.unwrap_or([1.0, 0.0, 0.0, 0.0]);
    let child = roles.get(&r.station).cloned().unwrap_or_else(|| format!("station{}", r.station));
    TransformStamped {
        header: Header::new(stamp_ns, TRACKER_FRAME),
        child_frame_id: child,
        translation_m: [f64::from(p[0]) * metres, f64::from(p[1]) * metres, f64::from(p[2]) * metres],
        rotation_xyzw: [f64::from(q[1]), f64::from(q[2]), f64::from(q[3]), f64::from(q[0])],
    }
}

/// The scenario's attached trajectory model, if any (a broken one is logged and left out, so
/// that recording still works).
pub fn attached_trajectory_model(catalog: &Catalog, scenario: &str) -> Option<Model> {
    match catalog.scenario_model(scenario, "trajectory") {
        Ok(None) => None,
        Ok(Some(row)) => match serde_json::from_value::<Model>(row.data) {
            Ok(m) => Some(m),
            Err(e) => {
                tracing::error!(
                    scenario,
                    model = row.id,
                    "attached trajectory model unreadable: {e}; no live recognition"
                );
                None
            }
        },
        Err(e) => {
            tracing::error!(scenario, "attached trajectory model: {e}; no live recognition");
            None
        }
    }
}

/// Live reach-to-grasp recognition on the tracker samples: the posterior after each part.
struct LiveRecognition {
    device: String,
    recogniser: OnlineRecogniser,
    /// Index of the `grasp_posterior` stream among the device's streams.
    stream: usize,
    t0_ns: Option<u64>,
    /// Reaches started so far (the current reach is `reaches - 1`).
    reaches: u32,
}

impl LiveRecognition {
    fn new(device: &str, model: &Model, stream: usize) -> Option<Self> {
        match OnlineRecogniser::new(model.clone(), SegmentParams::default(), ClassifyParams::default()) {
            Ok(recogniser) => {
                Some(Self { device: device.to_string(), recogniser, stream, t0_ns: None, reaches: 0 })
            }
            Err(e) => {
                tracing::error!(device, "trajectory model unusable for live recognition: {e}");
                None
            }
        }
    }

    /// Feeds one sample; returns the posterior messages of the parts it completed.
    fn push(&mut self, transforms: &[TransformStamped], stamp_ns: u64) -> Vec<GraspPosterior> {
        let t0 = *self.t0_ns.get_or_insert(stamp_ns);
        let t_s = stamp_ns.saturating_sub(t0) as f64 / 1e9;
        let positions: BTreeMap<String, [f64; 3]> =
            transforms.iter().map(|t| (t.child_frame_id.clone(), t.translation_m)).collect();
        let events = match self.recogniser.push(t_s, &positions) {
            Ok(ev) => ev,
            Err(e) => {
                tracing::debug!(device = %self.device, "live recognition skipped a sample: {e}");
                return Vec::new();
            }
        };
        let mut out = Vec::new();
        for ev in events {
            match ev {
                OnlineEvent::ReachStarted { .. } => self.reaches += 1,
                OnlineEvent::PartCompleted { part, posterior, decision, .. } => out.push(GraspPosterior {
                    header: Header::new(stamp_ns, self.device.clone()),
                    trial: self.reaches.saturating_sub(1),
                    part: u32::try_from(part).unwrap_or(u32::MAX),
                    classes: self.recogniser.classes().to_vec(),
                    posterior,
                    decision: decision.as_ref().map(|d| d.label.clone()).unwrap_or_default(),
                    decision_part: decision
                        .as_ref()
                        .map_or(-1, |d| i32::try_from(d.part).unwrap_or(i32::MAX)),
                }),
                OnlineEvent::ReachEnded { accepted, classification, .. } => tracing::info!(
                    device = %self.device,
                    trial = self.reaches.saturating_sub(1),
                    accepted,
                    class = %classification.final_label,
                    "reach recognised"
                ),
                OnlineEvent::MovementIgnored { .. } => {}
            }
        }
        out
    }
}
