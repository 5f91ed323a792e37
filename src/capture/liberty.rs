//! The Polhemus Liberty device: serial bytes -> raw channel + `/tf` samples.
//!
//! The device thread reads the port, keeps every byte on `/<name>/raw`, groups the
//! decoded station records of one frame count into one `TFMessage` on tf2's `/tf`, and
//! stamps it with the clock fit of the frame counter (older files
//! have it on `/<name>/tf`; the readers take both). Reading, gaps and reconnecting are the shared loop of
//! `capture::serial` (the tracker is configured again after a reconnection).

use std::collections::BTreeMap;

use firmware_host::emu::SerialSetup;
use firmware_host::emu::TruthLog;
use firmware_host::liberty::codec::{Decoder, Event as CodecEvent, StationRecord, Units, DRIVER_ITEMS};
use firmware_host::liberty::driver::{LibertyDriver, StationMap};
use firmware_host::liberty::emulator::{EmulatorConfig, LibertyEmulator, StationSpec as EmuStation};
use firmware_host::liberty::{DRIVER_RECORD_LEN, PROCESSING};
use serialport::TTYPort;

use super::device::{Device, DeviceContext, DeviceReport, OpenDevice, StreamDecl, TruthChannel};
use super::serial::{self, Arrival, CounterClock, Gaps, Handler, Outcome, Protocol, SerialPort};
use super::streams::{Payload, StreamId, WriterGone};
use super::{CaptureError, SessionSetup};
use crate::clock::LatencyModel;
use crate::config::LibertyConfig;
use crate::encoding::rosbag2::TF_TOPIC;
use crate::encoding::{Header, MessageType, TfMessage, TransformStamped};

/// The parent frame of the stations of a session's only tracker.
pub const TRACKER_FRAME: &str = "tracker";

/// The tf2 frames of one tracker's transforms on `/tf`. One tracker: parent `tracker`,
/// each station's frame its role (`thumb`, `object`). Several: parent the device's name,
/// stations `<device>/<role>` (`tracker2/object`), so every child frame on the shared
/// `/tf` is unique and each has one parent, as tf2 requires. Readers strip the
/// `<parent>/` prefix to get the role back.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TrackerFrames {
    pub parent: String,
    /// Put before each role: empty, or `<device>/`.
    pub station_prefix: String,
}

impl TrackerFrames {
    /// The frames of tracker `device` among the session's `trackers`.
    pub fn of(device: &str, trackers: &[String]) -> Self {
        if trackers.len() > 1 {
            Self { parent: device.to_string(), station_prefix: format!("{device}/") }
        } else {
            Self { parent: TRACKER_FRAME.to_string(), station_prefix: String::new() }
        }
    }

    /// A station's frame.
    pub fn station(&self, role: &str) -> String {
        format!("{}{role}", self.station_prefix)
    }
}

/// The names of the configured Liberty devices, in config order.
pub fn tracker_names(config: &crate::config::Config) -> Vec<String> {
    config
        .devices
        .iter()
        .filter(|d| matches!(d.kind, crate::config::DeviceKind::Liberty(_)))
        .map(|d| d.name.clone())
        .collect()
}

const TF: usize = 0;
const CLOCK: usize = 1;
const RAW: usize = 2;

/// What was learned about the device when it was opened.
#[derive(Debug, Clone)]
struct LibertyMeta {
    active: Vec<u8>,
    roles: BTreeMap<u8, String>,
    frames: TrackerFrames,
}

/// The tracker's latency: its stated 3.5 ms plus a whole frame (every active station's
/// binary record) on the wire, since a frame is stamped when its last record is decoded.
pub fn latency_model(active_stations: usize, baud: u32) -> LatencyModel {
    LatencyModel::serial(active_stations * DRIVER_RECORD_LEN, baud, PROCESSING.as_nanos() as u64)
}

/// Opens the port (starting the emulator first when configured), detects and configures;
/// refuses a rate whose frames do not fit the baud.
pub fn open(name: &str, cfg: &LibertyConfig, setup: &SessionSetup) -> Result<OpenDevice, CaptureError> {
    let motion = &setup.motion;
    let device_err = |message: String| CaptureError::Device { device: name.to_string(), message };
    let truth = serial::truth_log(cfg.emulated, &cfg.emulator);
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
            setup: SerialSetup {
                motion: motion.clone(),
                line: serial::line_timing(&cfg.emulator, cfg.baud, PROCESSING, 0x11BE_7770),
                truth: truth.clone(),
                start: Some(setup.scene_start),
            },
            ..EmulatorConfig::default()
        };
        Some(LibertyEmulator::spawn(config).map_err(|e| device_err(format!("emulator: {e}")))?)
    } else {
        None
    };
    let port = serial::port_path(name, emulator.as_ref().map(|e| e.link_path()), cfg.port.as_ref())?;
    let port = SerialPort::open(port, cfg.baud, LibertyProtocol::default()).map_err(device_err)?;
    let (who_am_i, map) = (port.protocol.who_am_i.clone(), port.protocol.map);
    let active = map.active_stations();
    serial::check_line_rate(name, "frames", active.len() * DRIVER_RECORD_LEN, cfg.rate_hz, cfg.baud)?;
    let latency = latency_model(active.len(), cfg.baud);
    let roles: BTreeMap<u8, String> = active
        .iter()
        .map(|&n| {
            let role = cfg.stations.iter().find(|s| s.number == n).map(|s| s.role.clone());
            (n, role.unwrap_or_else(|| format!("station{n}")))
        })
        .collect();
    let info = serde_json::json!({
        "port": port.path,
        "emulated": cfg.emulated,
        "who_am_i": who_am_i.trim(),
        "detected_bitmap": map.detected,
        "active_bitmap": map.active,
        "stations": roles,
        "units": "cm",
        "items": DRIVER_ITEMS.iter().map(|i| i.code()).collect::<Vec<_>>(),
        "rate_hz": cfg.rate_hz,
        "baud": cfg.baud,
        "latency": latency.describe(),
    });
    let (model, serial) = model_and_serial(&who_am_i);
    let mut streams = serial::streams(
        vec![
            StreamDecl { suffix: TF_TOPIC, message_type: MessageType::TfMessage },
            StreamDecl { suffix: "clock", message_type: MessageType::ClockModel },
        ],
        cfg.raw,
    );
    let truth = serial::declare_truth(&mut streams, truth.as_ref()).zip(truth).map(|(i, log)| (log, i));
    let body = LibertyDevice {
        port,
        period_ns: 1e9 / cfg.rate_hz,
        meta: LibertyMeta { active, roles, frames: TrackerFrames::of(name, &setup.trackers) },
        raw: cfg.raw,
        latency,
        truth,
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

/// The tracker on its port: configured by stopping any stream, who-am-I, the station map
/// and binary cm output (what it answered is kept), streamed by `C`.
#[derive(Default)]
struct LibertyProtocol {
    who_am_i: String,
    map: StationMap,
}

impl Protocol for LibertyProtocol {
    type Codec = Decoder;
    type Driver = LibertyDriver<TTYPort>;

    fn connect(&mut self, port: &str, baud: u32) -> Result<LibertyDriver<TTYPort>, String> {
        let mut driver = LibertyDriver::open(port, baud).map_err(|e| format!("{port}: {e}"))?;
        driver.stop().map_err(|e| format!("{port}: stopping a previous stream: {e}"))?;
        let who_am_i = driver.who_am_i().map_err(|e| format!("{port}: who-am-I: {e}"))?;
        let map = driver.station_map().map_err(|e| format!("{port}: station map: {e}"))?;
        if map.active_stations().is_empty() {
            return Err(format!("{port}: no active stations (detected bitmap {:#06x})", map.detected));
        }
        driver.configure(Units::Centimetres, &DRIVER_ITEMS).map_err(|e| format!("{port}: configure: {e}"))?;
        (self.who_am_i, self.map) = (who_am_i, map);
        Ok(driver)
    }

    fn start(&mut self, port: &str, driver: &mut LibertyDriver<TTYPort>) -> Result<(), String> {
        driver.start_continuous().map_err(|e| format!("{port}: start continuous output: {e}"))
    }

    fn stop(&mut self, driver: &mut LibertyDriver<TTYPort>) -> Result<(), String> {
        driver.stop().map_err(|e| e.to_string())
    }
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
    port: SerialPort<LibertyProtocol>,
    period_ns: f64,
    meta: LibertyMeta,
    raw: bool,
    latency: LatencyModel,
    /// The emulator's truth log and the index of `/<name>/truth`.
    truth: Option<(TruthLog, usize)>,
}

/// Frames of one sample (same frame count) gathered across stations.
struct Group {
    frame_count: u32,
    /// When its last record arrived so far (the frame's receipt once complete).
    host_ns: u64,
    records: Vec<StationRecord>,
}

/// Station records to `/tf` samples, one per frame count, stamped by the frame counter's fit.
struct Streamer {
    tf: StreamId,
    meta: LibertyMeta,
    period_ns: f64,
    clock: CounterClock,
    last: Option<(u32, u64)>,
    group: Option<Group>,
    samples: u64,
    truth: Option<TruthChannel>,
    /// One station record's time on the wire.
    record_ns: f64,
}

impl Device for LibertyDevice {
    fn run(mut self: Box<Self>, mut ctx: DeviceContext) -> DeviceReport {
        let tf = ctx.stream(TF);
        let mut s = Streamer {
            tf,
            meta: self.meta.clone(),
            period_ns: self.period_ns,
            clock: CounterClock::new(ctx.stream(CLOCK), "frame_count", self.latency),
            last: None,
            group: None,
            samples: 0,
            truth: serial::truth_channel(&ctx, self.truth.take()),
            record_ns: self.latency.transmission_ns as f64 / self.meta.active.len().max(1) as f64,
        };
        let raw = self.raw.then(|| ctx.stream(RAW));
        let gaps = Gaps::new(self.period_ns, tf);
        let done = serial::run(&mut self.port, &mut ctx, raw, gaps, &mut s);
        done.device_report(s.samples, &s.clock)
    }
}

impl Handler<CodecEvent> for Streamer {
    fn handle(&mut self, at: &mut Arrival<'_>, ev: CodecEvent) -> Result<Outcome, WriterGone> {
        let r = match ev {
            CodecEvent::Record(r) => r,
            CodecEvent::Error(e) => return Ok(Outcome::DecodeError(e.to_string())),
            other => {
                tracing::debug!(device = %at.ctx.name, "ignored while streaming: {other:?}");
                return Ok(Outcome::Done);
            }
        };
        let Some(frame_count) = r.frame_count else {
            return Ok(Outcome::DecodeError("record without a frame count".into()));
        };
        let same = self.group.as_ref().is_some_and(|g| g.frame_count == frame_count);
        if !same {
            if let Some(g) = self.group.take() {
                self.emit(at.ctx, at.gaps, g)?;
            }
            self.group = Some(Group { frame_count, host_ns: at.host_ns, records: Vec::new() });
        }
        let complete = self.group.as_mut().is_some_and(|g| {
            g.host_ns = at.host_ns;
            g.records.push(r);
            g.records.len() >= self.meta.active.len()
        });
        if complete {
            if let Some(g) = self.group.take() {
                self.emit(at.ctx, at.gaps, g)?;
            }
        }
        Ok(Outcome::Done)
    }

    /// A group cut by the failure is dropped.
    fn disconnected(&mut self) {
        self.group = None;
    }

    /// The reopened tracker counts frames anew: no skip across the reconnection.
    fn reconnected(&mut self) {
        self.last = None;
    }

    fn end(&mut self, ctx: &mut DeviceContext, gaps: &mut Gaps) -> Result<(), WriterGone> {
        match self.group.take() {
            Some(g) => self.emit(ctx, gaps, g),
            None => Ok(()),
        }
    }
}

impl Streamer {
    fn emit(&mut self, ctx: &mut DeviceContext, gaps: &mut Gaps, g: Group) -> Result<(), WriterGone> {
        let device_ns = (f64::from(g.frame_count) * self.period_ns).round() as i64;
        // A frame cut short (a lost record, the end of the session) ended that many
        // records sooner than a whole one: its receipt as a whole frame's, for the fit and
        // the bound (which are about whole frames).
        let missing = self.meta.active.len().saturating_sub(g.records.len());
        let whole_ns = g.host_ns + (missing as f64 * self.record_ns).round() as u64;
        let stamp = self.clock.stamp(ctx, device_ns, whole_ns)?.min(g.host_ns);
        if !gaps.on_data(ctx, g.host_ns)? {
            if let Some((last_count, last_stamp)) = self.last {
                let missing = u64::from(g.frame_count.wrapping_sub(last_count)).saturating_sub(1);
                if missing > 0 && g.frame_count > last_count {
                    gaps.skipped(ctx, last_stamp, stamp, missing)?;
                }
            }
        }
        self.last = Some((g.frame_count, stamp));
        if let Some(truth) = &self.truth {
            truth.send(ctx, u64::from(g.frame_count), stamp, g.host_ns)?;
        }
        let transforms: Vec<TransformStamped> = g
            .records
            .iter()
            .map(|r| station_transform(r, &self.meta.roles, &self.meta.frames, stamp))
            .collect();
        self.samples += 1;
        ctx.send(self.tf, g.host_ns, stamp, Payload::Tf(TfMessage { transforms }))
    }
}

/// One station as a transform of its role frame in the tracker frame, metres, ROS order.
fn station_transform(
    r: &StationRecord,
    roles: &BTreeMap<u8, String>,
    frames: &TrackerFrames,
    stamp_ns: u64,
) -> TransformStamped {
    let metres = Units::Centimetres.metres_per_unit();
    let p = r.position.unwrap_or([0.0; 3]);
    let q = r.quaternion.unwrap_or([1.0, 0.0, 0.0, 0.0]);
    let child = match roles.get(&r.station) {
        Some(role) => frames.station(role),
        None => frames.station(&format!("station{}", r.station)),
    };
    TransformStamped {
        header: Header::new(stamp_ns, frames.parent.as_str()),
        child_frame_id: child,
        translation_m: [f64::from(p[0]) * metres, f64::from(p[1]) * metres, f64::from(p[2]) * metres],
        rotation_xyzw: [f64::from(q[1]), f64::from(q[2]), f64::from(q[3]), f64::from(q[0])],
    }
}
