//! The 5DT Data Glove 5: samples -> `JointState` (normalised flexure) + `GloveSample`
//! (raw values, the range applied, tilt) + raw bytes.
//!
//! The glove has no sample counter: the sample index since streaming started, divided by
//! the configured rate, is the device clock for the fit (a lost packet shows as a skip in
//! the fit's residuals, not as a gap). The subject's range calibration in force
//! (`glove_range`) is applied; without one the flexure is raw / 255 and `calibrated` is false.

use firmware_host::emu::SerialSetup;
use firmware_host::emu::TruthLog;
use firmware_host::glove5dt::calibration::GloveRange;
use firmware_host::glove5dt::codec::{Decoder, Event, GloveSample as Raw, SAMPLE_LEN};
use firmware_host::glove5dt::driver::GloveDriver;
use firmware_host::glove5dt::emulator::{GloveEmulator, GloveEmulatorConfig};
use firmware_host::glove5dt::PROCESSING;
use firmware_host::motion::MotionConfig;
use serialport::TTYPort;

use super::device::{Device, DeviceContext, DeviceReport, OpenDevice, StreamDecl, TruthChannel};
use super::serial::{self, Arrival, CounterClock, Gaps, Handler, IndexClock, Outcome, Protocol, SerialPort};
use super::streams::{Payload, StreamId, WriterGone};
use super::{CaptureError, SessionSetup};
use crate::catalog::kinds::GLOVE_RANGE;
use crate::clock::LatencyModel;
use crate::config::GloveConfig;
use crate::encoding::{GloveSample, Header, JointState, MessageType};

/// Joint names of `/<glove>/joints`, in packet order.
pub const FINGERS: [&str; 5] = ["thumb", "index", "middle", "ring", "little"];

const JOINTS: usize = 0;
const SAMPLE: usize = 1;
const CLOCK: usize = 2;
const RAW: usize = 3;

/// The glove's latency: its processing time plus one 9-byte sample on the wire.
pub fn latency_model(baud: u32) -> LatencyModel {
    LatencyModel::serial(SAMPLE_LEN, baud, PROCESSING.as_nanos() as u64)
}

/// The range in force for this glove, from the calibrations of the session.
pub fn range_in_force(setup: &SessionSetup, device: &str) -> Option<GloveRange> {
    let c = setup.calibration(GLOVE_RANGE, device)?;
    let min: [u8; 5] = serde_json::from_value(c.params.get("min")?.clone()).ok()?;
    let max: [u8; 5] = serde_json::from_value(c.params.get("max")?.clone()).ok()?;
    GloveRange::new(min, max).ok()
}

/// Starts the emulator when configured (its scene starting at `scene_start`, recording
/// its truth in `truth`) and returns the port path to open.
pub fn emulator_and_port(
    name: &str,
    cfg: &GloveConfig,
    motion: &MotionConfig,
    scene_start: Option<std::time::Instant>,
    truth: Option<TruthLog>,
) -> Result<(Option<GloveEmulator>, String), CaptureError> {
    let emulator = if cfg.emulated {
        let config = GloveEmulatorConfig {
            rate_hz: cfg.rate_hz,
            setup: SerialSetup {
                motion: motion.clone(),
                line: serial::line_timing(&cfg.emulator, cfg.baud, PROCESSING, 0x5D7_6107E),
                truth,
                start: scene_start,
            },
            ..GloveEmulatorConfig::default()
        };
        let emu = GloveEmulator::spawn(config).map_err(|e| CaptureError::Device {
            device: name.to_string(),
            message: format!("emulator: {e}"),
        })?;
        Some(emu)
    } else {
        None
    };
    let port = serial::port_path(name, emulator.as_ref().map(|e| e.link_path()), cfg.port.as_ref())?;
    Ok((emulator, port))
}

pub fn open(name: &str, cfg: &GloveConfig, setup: &SessionSetup) -> Result<OpenDevice, CaptureError> {
    let device_err = |message: String| CaptureError::Device { device: name.to_string(), message };
    serial::check_line_rate(name, "samples", SAMPLE_LEN, cfg.rate_hz, cfg.baud)?;
    let truth = serial::truth_log(cfg.emulated, &cfg.emulator);
    let (emulator, port) =
        emulator_and_port(name, cfg, &setup.motion, Some(setup.scene_start), truth.clone())?;
    let port = SerialPort::open(port, cfg.baud, GloveProtocol { info: None }).map_err(device_err)?;
    let info = port.protocol.info.clone().unwrap_or_default();
    let range = range_in_force(setup, name);
    let mut streams = serial::streams(
        vec![
            StreamDecl { suffix: "joints", message_type: MessageType::JointState },
            StreamDecl { suffix: "sample", message_type: MessageType::GloveSample },
            StreamDecl { suffix: "clock", message_type: MessageType::ClockModel },
        ],
        cfg.raw,
    );
    let truth = serial::declare_truth(&mut streams, truth.as_ref()).zip(truth).map(|(i, log)| (log, i));
    let latency = latency_model(cfg.baud);
    let spec = serde_json::json!({
        "port": port.path,
        "emulated": cfg.emulated,
        "baud": cfg.baud,
        "rate_hz": cfg.rate_hz,
        "latency": latency.describe(),
        "info": info,
        "range": range.map(|r| serde_json::json!({"min": r.min, "max": r.max})),
    });
    let has_tilt = info.get("pitch_roll").and_then(|v| v.as_bool()).unwrap_or(false);
    Ok(OpenDevice {
        name: name.to_string(),
        kind: "glove5dt",
        model: "5DT Data Glove 5".into(),
        serial: String::new(),
        info: spec,
        streams,
        faults: emulator.as_ref().map(|e| e.faults()),
        emulator: emulator.map(|e| Box::new(e) as Box<dyn Send>),
        body: Box::new(GloveDevice {
            port,
            range,
            has_tilt,
            period_ns: 1e9 / cfg.rate_hz,
            raw: cfg.raw,
            latency,
            truth,
        }),
    })
}

/// The glove on its port: configured by `G` (the info block, kept), streamed by `D`.
struct GloveProtocol {
    info: Option<serde_json::Value>,
}

impl Protocol for GloveProtocol {
    type Codec = Decoder;
    type Driver = GloveDriver<TTYPort>;

    fn connect(&mut self, port: &str, baud: u32) -> Result<GloveDriver<TTYPort>, String> {
        let mut d = GloveDriver::open(port, baud).map_err(|e| format!("{port}: {e}"))?;
        let info = d.configure().map_err(|e| format!("{port}: info block: {e}"))?;
        self.info = Some(serde_json::json!({
            "version": format!("{}.{}", info.version_major, info.version_minor),
            "right_hand": info.right_hand,
            "pitch_roll": info.pitch_roll,
        }));
        Ok(d)
    }

    fn start(&mut self, port: &str, d: &mut GloveDriver<TTYPort>) -> Result<(), String> {
        d.start().map_err(|e| format!("{port}: start streaming: {e}"))
    }

    fn stop(&mut self, d: &mut GloveDriver<TTYPort>) -> Result<(), String> {
        d.stop().map_err(|e| e.to_string())
    }
}

struct GloveDevice {
    port: SerialPort<GloveProtocol>,
    range: Option<GloveRange>,
    has_tilt: bool,
    period_ns: f64,
    raw: bool,
    latency: LatencyModel,
    /// The emulator's truth log and the index of `/<name>/truth`.
    truth: Option<(TruthLog, usize)>,
}

/// Tilt byte to degrees: 128 is level, ±127 counts span ±90°.
fn tilt_deg(b: u8) -> f64 {
    (f64::from(b) - 128.0) * 90.0 / 127.0
}

impl Device for GloveDevice {
    fn run(mut self: Box<Self>, mut ctx: DeviceContext) -> DeviceReport {
        let joints = ctx.stream(JOINTS);
        let mut glove = GloveStream {
            joints,
            sample: ctx.stream(SAMPLE),
            clock: IndexClock::new(
                CounterClock::new(ctx.stream(CLOCK), "sample_index", self.latency),
                self.period_ns,
            ),
            range: self.range,
            has_tilt: self.has_tilt,
            truth: serial::truth_channel(&ctx, self.truth.take()),
        };
        let (raw, gaps) = (self.raw.then(|| ctx.stream(RAW)), Gaps::new(self.period_ns, joints));
        let done = serial::run(&mut self.port, &mut ctx, raw, gaps, &mut glove);
        glove.clock.report(done)
    }
}

/// Samples to messages: the sample index since streaming started is the device clock.
struct GloveStream {
    joints: StreamId,
    sample: StreamId,
    clock: IndexClock,
    range: Option<GloveRange>,
    has_tilt: bool,
    truth: Option<TruthChannel>,
}

impl Handler<Event> for GloveStream {
    fn handle(&mut self, at: &mut Arrival<'_>, ev: Event) -> Result<Outcome, WriterGone> {
        let s = match ev {
            Event::Sample(s) => s,
            Event::Error(e) => return Ok(Outcome::DecodeError(e.to_string())),
            _ => return Ok(Outcome::Done),
        };
        let host_ns = at.host_ns;
        let (index, stamp) = self.clock.next(at.ctx, host_ns)?;
        let (msg_j, msg_s) = messages(&at.ctx.name, &s, self.range, self.has_tilt, index, stamp);
        at.ctx.send(self.joints, host_ns, stamp, Payload::Joints(msg_j))?;
        at.ctx.send(self.sample, host_ns, stamp, Payload::Glove(msg_s))?;
        if let Some(truth) = &self.truth {
            truth.send(at.ctx, index, stamp, host_ns)?;
        }
        at.data_flows()?;
        Ok(Outcome::Done)
    }

    /// The glove streams anew from its first sample: the index (its clock) restarts.
    fn reconnected(&mut self) {
        self.clock.restart(0);
    }
}

fn messages(
    device: &str,
    s: &Raw,
    range: Option<GloveRange>,
    has_tilt: bool,
    index: u64,
    stamp: u64,
) -> (JointState, GloveSample) {
    let flexure: [f64; 5] = match range {
        Some(r) => r.fraction(s.fingers),
        None => s.fingers.map(|v| f64::from(v) / 255.0),
    };
    let header = Header::new(stamp, device);
    let joints = JointState {
        header: header.clone(),
        name: FINGERS.iter().map(|f| f.to_string()).collect(),
        position: flexure.to_vec(),
        velocity: Vec::new(),
        effort: Vec::new(),
    };
    let (min, max) = range.map_or(([0; 5], [255; 5]), |r| (r.min, r.max));
    let sample = GloveSample {
        header,
        sample_index: index,
        raw: s.fingers,
        flexure,
        calibrated: range.is_some(),
        range_min: min,
        range_max: max,
        pitch_deg: if has_tilt { tilt_deg(s.pitch) } else { 0.0 },
        roll_deg: if has_tilt { tilt_deg(s.roll) } else { 0.0 },
        has_tilt,
    };
    (joints, sample)
}
