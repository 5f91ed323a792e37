//! The force board: `a0,…,aN-1` lines -> `ForceSample` (counts and newtons) + raw bytes.
//!
//! Like the glove, the board has no counter: the line index over the configured rate is
//! the device clock. Each channel's linear calibration comes from the config; an emulated
//! board without one uses the emulator's true calibration (its "factory sheet").

use firmware_host::emu::SerialSetup;
use firmware_host::emu::TruthLog;
use firmware_host::forceboard::calibration::ChannelCalibration;
use firmware_host::forceboard::codec::{Decoder, Event};
use firmware_host::forceboard::driver::ForceDriver;
use firmware_host::forceboard::emulator::{ForceEmulator, ForceEmulatorConfig};
use firmware_host::forceboard::{longest_line_len, shortest_line_len, PROCESSING};
use serialport::TTYPort;

use super::device::{Device, DeviceContext, DeviceReport, OpenDevice, StreamDecl, TruthChannel};
use super::serial::{self, Arrival, CounterClock, Gaps, Handler, IndexClock, Outcome, Protocol, SerialPort};
use super::streams::{Payload, StreamId, WriterGone};
use super::{CaptureError, SessionSetup};
use crate::clock::LatencyModel;
use crate::config::ForceConfig;
use crate::encoding::{ForceSample, Header, MessageType};

const FORCES: usize = 0;
const CLOCK: usize = 1;
const RAW: usize = 2;

/// Lines the driver takes while starting a stream (it waits for the first): the first
/// line the device thread sees is line 1 since streaming started.
const TAKEN_AT_START: u64 = 1;

/// The board's latency: its processing time plus the shortest line of `channels`
/// readings on the wire (a line's length varies with its digits; the minimum bounds all).
pub fn latency_model(channels: usize, baud: u32) -> LatencyModel {
    LatencyModel::serial(shortest_line_len(channels), baud, PROCESSING.as_nanos() as u64)
}

pub fn open(name: &str, cfg: &ForceConfig, setup: &SessionSetup) -> Result<OpenDevice, CaptureError> {
    let device_err = |message: String| CaptureError::Device { device: name.to_string(), message };
    let n = cfg.channels.len();
    // A line is as long as its digits: the longest must fit the line at the rate.
    serial::check_line_rate(name, "lines", longest_line_len(n), cfg.rate_hz, cfg.baud)?;
    let truth = serial::truth_log(cfg.emulated, &cfg.emulator);
    let emulator = if cfg.emulated {
        let config = ForceEmulatorConfig {
            rate_hz: cfg.rate_hz,
            setup: SerialSetup {
                motion: setup.motion.clone(),
                line: serial::line_timing(&cfg.emulator, cfg.baud, PROCESSING, 0xF0_4CEB),
                truth: truth.clone(),
                start: Some(setup.scene_start),
            },
            ..ForceEmulatorConfig::default()
        };
        Some(ForceEmulator::spawn(config).map_err(|e| device_err(format!("emulator: {e}")))?)
    } else {
        None
    };
    let port = serial::port_path(name, emulator.as_ref().map(|e| e.link_path()), cfg.port.as_ref())?;
    let calibration: Vec<ChannelCalibration> = cfg
        .channels
        .iter()
        .enumerate()
        .map(|(i, c)| match (c.offset_counts, c.newtons_per_count, &emulator) {
            (Some(offset_counts), Some(newtons_per_count), _) => {
                ChannelCalibration { offset_counts, newtons_per_count }
            }
            (_, _, Some(emu)) => emu.calibration()[i],
            _ => ChannelCalibration { offset_counts: 0.0, newtons_per_count: 1.0 },
        })
        .collect();
    let uncalibrated: Vec<&str> = cfg
        .channels
        .iter()
        .filter(|c| (c.offset_counts.is_none() || c.newtons_per_count.is_none()) && emulator.is_none())
        .map(|c| c.name.as_str())
        .collect();
    if !uncalibrated.is_empty() {
        tracing::warn!(
            device = name,
            "channels without calibration record counts as newtons: {uncalibrated:?}"
        );
    }
    let port = SerialPort::open(port, cfg.baud, ForceProtocol { channels: n as u8 }).map_err(device_err)?;
    let mut streams = serial::streams(
        vec![
            StreamDecl { suffix: "forces", message_type: MessageType::ForceSample },
            StreamDecl { suffix: "clock", message_type: MessageType::ClockModel },
        ],
        cfg.raw,
    );
    let truth = serial::declare_truth(&mut streams, truth.as_ref()).zip(truth).map(|(i, log)| (log, i));
    let latency = latency_model(n, cfg.baud);
    let info = serde_json::json!({
        "port": port.path,
        "emulated": cfg.emulated,
        "baud": cfg.baud,
        "rate_hz": cfg.rate_hz,
        "latency": latency.describe(),
        "channels": cfg.channels.iter().zip(&calibration).map(|(c, k)| serde_json::json!({
            "name": c.name, "offset_counts": k.offset_counts, "newtons_per_count": k.newtons_per_count,
        })).collect::<Vec<_>>(),
    });
    let faults = emulator.as_ref().map(|e| e.faults());
    Ok(OpenDevice {
        name: name.to_string(),
        kind: "forceboard",
        model: "force board".into(),
        serial: String::new(),
        info,
        streams,
        emulator: emulator.map(|e| Box::new(e) as Box<dyn Send>),
        faults,
        body: Box::new(ForceDevice {
            port,
            names: cfg.channels.iter().map(|c| c.name.clone()).collect(),
            calibration,
            period_ns: 1e9 / cfg.rate_hz,
            raw: cfg.raw,
            baud: cfg.baud,
            latency,
            truth,
        }),
    })
}

/// The board on its port: configured by starting and stopping its channels once.
struct ForceProtocol {
    channels: u8,
}

impl Protocol for ForceProtocol {
    type Codec = Decoder;
    type Driver = ForceDriver<TTYPort>;

    fn connect(&mut self, port: &str, baud: u32) -> Result<ForceDriver<TTYPort>, String> {
        let mut d = ForceDriver::open(port, baud).map_err(|e| format!("{port}: {e}"))?;
        // Configuring proves the board answers with the right channel count; streaming
        // then waits for the device thread.
        d.configure(self.channels).map_err(|e| format!("{port}: start {} channels: {e}", self.channels))?;
        d.stop().map_err(|e| format!("{port}: stop after configure: {e}"))?;
        Ok(d)
    }

    fn start(&mut self, port: &str, d: &mut ForceDriver<TTYPort>) -> Result<(), String> {
        let n = self.channels;
        d.start(n).map(|_| ()).map_err(|e| format!("{port}: start {n} channels: {e}"))
    }

    fn stop(&mut self, d: &mut ForceDriver<TTYPort>) -> Result<(), String> {
        d.stop().map_err(|e| e.to_string())
    }
}

struct ForceDevice {
    port: SerialPort<ForceProtocol>,
    names: Vec<String>,
    calibration: Vec<ChannelCalibration>,
    period_ns: f64,
    raw: bool,
    baud: u32,
    latency: LatencyModel,
    /// The emulator's truth log and the index of `/<name>/truth`.
    truth: Option<(TruthLog, usize)>,
}

impl Device for ForceDevice {
    fn run(mut self: Box<Self>, mut ctx: DeviceContext) -> DeviceReport {
        let forces = ctx.stream(FORCES);
        let mut clock =
            IndexClock::new(CounterClock::new(ctx.stream(CLOCK), "line_index", self.latency), self.period_ns);
        clock.restart(TAKEN_AT_START);
        let mut board = ForceStream {
            forces,
            clock,
            names: std::mem::take(&mut self.names),
            calibration: std::mem::take(&mut self.calibration),
            truth: serial::truth_channel(&ctx, self.truth.take()),
            byte_ns: f64::from(LatencyModel::BITS_8N1) * 1e9 / f64::from(self.baud.max(1)),
        };
        let (raw, gaps) = (self.raw.then(|| ctx.stream(RAW)), Gaps::new(self.period_ns, forces));
        let done = serial::run(&mut self.port, &mut ctx, raw, gaps, &mut board);
        board.clock.report(done)
    }
}

/// Lines to `ForceSample`s: the line index over the configured rate is the device clock.
struct ForceStream {
    forces: StreamId,
    clock: IndexClock,
    names: Vec<String>,
    calibration: Vec<ChannelCalibration>,
    truth: Option<TruthChannel>,
    /// One byte's time on the wire at the configured baud.
    byte_ns: f64,
}

impl Handler<Event> for ForceStream {
    fn handle(&mut self, at: &mut Arrival<'_>, ev: Event) -> Result<Outcome, WriterGone> {
        let r = match ev {
            Event::Reading(r) => r,
            Event::Error(e) => return Ok(Outcome::DecodeError(e.to_string())),
        };
        let host_ns = at.host_ns;
        // A longer line ended later than the shortest would have: its start is what the
        // fit and the bound (the shortest line's time) are about.
        let digits: usize = r.counts.iter().map(|c| c.to_string().len()).sum();
        let longer = (digits + r.counts.len()).saturating_sub(shortest_line_len(r.counts.len()));
        let lead_ns = (longer as f64 * self.byte_ns).round() as u64;
        let (index, stamp) = self.clock.next(at.ctx, host_ns.saturating_sub(lead_ns))?;
        let force_n = r.counts.iter().zip(&self.calibration).map(|(&c, k)| k.newtons(c)).collect();
        let msg = ForceSample {
            header: Header::new(stamp, at.ctx.name.clone()),
            sample_index: index,
            channels: self.names.clone(),
            counts: r.counts,
            force_n,
        };
        at.ctx.send(self.forces, host_ns, stamp, Payload::Force(msg))?;
        if let Some(truth) = &self.truth {
            truth.send(at.ctx, index, stamp, host_ns)?;
        }
        at.data_flows()?;
        Ok(Outcome::Done)
    }

    /// The board streams anew: the index (its clock) restarts after the driver's line.
    fn reconnected(&mut self) {
        self.clock.restart(TAKEN_AT_START);
    }
}
