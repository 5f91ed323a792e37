//! The 5DT Data Glove 5: samples -> `JointState` (normalised flexure) + `GloveSample`
//! (raw values, the range applied, tilt) + raw bytes.
//!
//! The glove has no sample counter: the sample index since streaming started, divided by
//! the configured rate, is the device clock for the fit (a lost packet shows as a skip in
//! the fit's residuals, not as a gap). The subject's range calibration in force
//! (`glove_range`) is applied; without one the flexure is raw / 255 and `calibrated` is false.

use firmware_host::glove5dt::calibration::GloveRange;
use firmware_host::glove5dt::codec::{Event, GloveSample as Raw};
use firmware_host::glove5dt::driver::GloveDriver;
use firmware_host::glove5dt::emulator::{GloveEmulator, GloveEmulatorConfig};
use firmware_host::motion::MotionConfig;
use serialport::TTYPort;

use super::device::{Device, DeviceContext, DeviceReport, OpenDevice, StreamDecl};
use super::gaps::GapTracker;
use super::serial::{self, Handled, SerialLink};
use super::streams::Payload;
use super::{CaptureError, SessionSetup};
use crate::clock::{ClockFit, ClockFitParams};
use crate::config::GloveConfig;
use crate::encoding::{GloveSample, Header, JointState, MessageType};

/// The catalog kind of a per-subject glove range calibration.
pub const GLOVE_RANGE: &str = "glove_range";

/// Joint names of `/<glove>/joints`, in packet order.
pub const FINGERS: [&str; 5] = ["thumb", "index", "middle", "ring", "little"];

const JOINTS: usize = 0;
const SAMPLE: usize = 1;
const CLOCK: usize = 2;
const RAW: usize = 3;

/// The range in force for this glove, from the calibrations of the session.
pub fn range_in_force(setup: &SessionSetup, device: &str) -> Option<GloveRange> {
    let c = setup.calibration(GLOVE_RANGE, device)?;
    let min: [u8; 5] = serde_json::from_value(c.params.get("min")?.clone()).ok()?;
    let max: [u8; 5] = serde_json::from_value(c.params.get("max")?.clone()).ok()?;
    GloveRange::new(min, max).ok()
}

/// Starts the emulator when configured and returns the port path to open.
pub fn emulator_and_port(
    name: &str,
    cfg: &GloveConfig,
    motion: &MotionConfig,
) -> Result<(Option<GloveEmulator>, String), CaptureError> {
    let device_err = |message: String| CaptureError::Device { device: name.to_string(), message };
    if cfg.emulated {
        let emu = GloveEmulator::spawn(GloveEmulatorConfig {
            rate_hz: cfg.rate_hz,
            motion: motion.clone(),
            ..GloveEmulatorConfig::default()
        })
        .map_err(|e| device_err(format!("emulator: {e}")))?;
        let port = emu.link_path().display().to_string();
        Ok((Some(emu), port))
    } else {
        let port = cfg.port.clone().ok_or_else(|| device_err("no port configured".into()))?;
        Ok((None, port))
    }
}

pub fn open(name: &str, cfg: &GloveConfig, setup: &SessionSetup) -> Result<OpenDevice, CaptureError> {
    let device_err = |message: String| CaptureError::Device { device: name.to_string(), message };
    let (emulator, port) = emulator_and_port(name, cfg, &setup.motion)?;
    let mut link = GloveLink { port: port.clone(), baud: cfg.baud, driver: None, info: None };
    link.connect().map_err(device_err)?;
    let info = link.info.clone().unwrap_or_default();
    let range = range_in_force(setup, name);
    let mut streams = vec![
        StreamDecl { suffix: "joints", message_type: MessageType::JointState },
        StreamDecl { suffix: "sample", message_type: MessageType::GloveSample },
        StreamDecl { suffix: "clock", message_type: MessageType::ClockModel },
    ];
    if cfg.raw {
        streams.push(StreamDecl { suffix: "raw", message_type: MessageType::RawBytes });
    }
    let spec = serde_json::json!({
        "port": port,
        "emulated": cfg.emulated,
        "baud": cfg.baud,
        "rate_hz": cfg.rate_hz,
        "info": info,
        "range": range.map(|r| serde_json::json!({"min": r.min, "max": r.max})),
    });
    let faults = emulator.as_ref().map(|e| e.faults());
    Ok(OpenDevice {
        name: name.to_string(),
        kind: "glove5dt",
        model: "5DT Data Glove 5".into(),
        serial: String::new(),
        info: spec,
        streams,
        emulator: emulator.map(|e| Box::new(e) as Box<dyn Send>),
        faults,
        body: Box::new(GloveDevice { link, range, period_ns: 1e9 / cfg.rate_hz }),
    })
}

struct GloveLink {
    port: String,
    baud: u32,
    driver: Option<GloveDriver<TTYPort>>,
    info: Option<serde_json::Value>,
}

impl SerialLink for GloveLink {
    type Event = Event;

    fn connect(&mut self) -> Result<(), String> {
        let port = &self.port;
        let mut d = GloveDriver::open(port, self.baud).map_err(|e| format!("{port}: {e}"))?;
        let info = d.configure().map_err(|e| format!("{port}: info block: {e}"))?;
        self.info = Some(serde_json::json!({
            "version": format!("{}.{}", info.version_major, info.version_minor),
            "right_hand": info.right_hand,
            "pitch_roll": info.pitch_roll,
        }));
        self.driver = Some(d);
        Ok(())
    }

    fn start(&mut self) -> Result<(), String> {
        match self.driver.as_mut() {
            Some(d) => d.start().map_err(|e| format!("{}: start streaming: {e}", self.port)),
            None => Err("not connected".into()),
        }
    }

    fn connected(&self) -> bool {
        self.driver.is_some()
    }

    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        match self.driver.as_mut() {
            Some(d) => d.read_available(buf),
            None => Ok(0),
        }
    }

    fn decode(&mut self, data: &[u8], events: &mut Vec<Event>) {
        if let Some(d) = self.driver.as_mut() {
            let dec = d.decoder_mut();
            dec.push(data);
            events.extend(std::iter::from_fn(|| dec.next_event()));
        }
    }

    fn idle(&mut self, events: &mut Vec<Event>) {
        if let Some(d) = self.driver.as_mut() {
            let dec = d.decoder_mut();
            dec.finish();
            events.extend(std::iter::from_fn(|| dec.next_event()));
        }
    }

    fn disconnect(&mut self) {
        self.driver = None;
    }

    fn stop(&mut self) {
        if let Some(d) = self.driver.as_mut() {
            if let Err(e) = d.stop() {
                tracing::warn!(port = %self.port, "stopping the glove stream: {e}");
            }
        }
    }
}

struct GloveDevice {
    link: GloveLink,
    range: Option<GloveRange>,
    period_ns: f64,
}

/// Tilt byte to degrees: 128 is level, ±127 counts span ±90°.
fn tilt_deg(b: u8) -> f64 {
    (f64::from(b) - 128.0) * 90.0 / 127.0
}

impl Device for GloveDevice {
    fn run(mut self: Box<Self>, mut ctx: DeviceContext) -> DeviceReport {
        let mut report = DeviceReport::default();
        let mut fit = ClockFit::new(ClockFitParams::default());
        let mut gaps = GapTracker::new(self.period_ns, 5.0);
        let (joints, sample, clock) = (ctx.stream(JOINTS), ctx.stream(SAMPLE), ctx.stream(CLOCK));
        let raw = ctx.streams.get(RAW).copied();
        let has_tilt = self
            .link
            .info
            .as_ref()
            .and_then(|i| i.get("pitch_roll"))
            .and_then(|v| v.as_bool())
            .unwrap_or(false);
        let range = self.range;
        let period_ns = self.period_ns;
        let mut index = 0u64;
        let mut decode_errors = 0u64;
        let closed =
            serial::run(&mut self.link, &mut ctx, raw, &mut gaps, joints, |ctx, ev, host_ns| match ev {
                Event::Sample(s) => {
                    let device_ns = (index as f64 * period_ns).round() as i64;
                    if fit.add(device_ns, host_ns) {
                        if let Some(map) = fit.map() {
                            ctx.send_clock(clock, "sample_index", &map, host_ns)?;
                        }
                    }
                    let stamp = fit.stamp(device_ns).unwrap_or(host_ns);
                    let (msg_j, msg_s) = messages(&ctx.name, &s, range, has_tilt, index, stamp);
                    index += 1;
                    ctx.send(joints, host_ns, stamp, Payload::Joints(msg_j))?;
                    ctx.send(sample, host_ns, stamp, Payload::Glove(msg_s))?;
                    Ok(Handled::Sample)
                }
                Event::Error(e) => {
                    decode_errors += 1;
                    ctx.count_decode_errors(joints, 1);
                    tracing::debug!(device = %ctx.name, "decode error: {e}");
                    Ok(Handled::Other)
                }
                _ => Ok(Handled::Other),
            });
        report.samples = index;
        report.decode_errors = decode_errors;
        report.gaps = closed;
        report.final_clock = fit.map().map(|m| ("sample_index".to_string(), m));
        report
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
