//! The force board: `a0,…,aN-1` lines -> `ForceSample` (counts and newtons) + raw bytes.
//!
//! Like the glove, the board has no counter: the line index over the configured rate is
//! the device clock. Each channel's linear calibration comes from the config; an emulated
//! board without one uses the emulator's true calibration (its "factory sheet").

use firmware_host::forceboard::calibration::ChannelCalibration;
use firmware_host::forceboard::codec::Event;
use firmware_host::forceboard::driver::ForceDriver;
use firmware_host::forceboard::emulator::{ForceEmulator, ForceEmulatorConfig};
use serialport::TTYPort;

use super::device::{Device, DeviceContext, DeviceReport, OpenDevice, StreamDecl};
use super::gaps::GapTracker;
use super::serial::{self, Handled, SerialLink};
use super::streams::Payload;
use super::{CaptureError, SessionSetup};
use crate::clock::{ClockFit, ClockFitParams};
use crate::config::ForceConfig;
use crate::encoding::{ForceSample, Header, MessageType};

const FORCES: usize = 0;
const CLOCK: usize = 1;
const RAW: usize = 2;

pub fn open(name: &str, cfg: &ForceConfig, setup: &SessionSetup) -> Result<OpenDevice, CaptureError> {
    let device_err = |message: String| CaptureError::Device { device: name.to_string(), message };
    let n = cfg.channels.len();
    let (emulator, port) = if cfg.emulated {
        let emu = ForceEmulator::spawn(ForceEmulatorConfig {
            rate_hz: cfg.rate_hz,
            motion: setup.motion.clone(),
            ..ForceEmulatorConfig::default()
        })
        .map_err(|e| device_err(format!("emulator: {e}")))?;
        let port = emu.link_path().display().to_string();
        (Some(emu), port)
    } else {
        (None, cfg.port.clone().ok_or_else(|| device_err("no port configured".into()))?)
    };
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
    let mut link = ForceLink { port: port.clone(), baud: cfg.baud, channels: n as u8, driver: None };
    link.connect().map_err(device_err)?;
    let mut streams = vec![
        StreamDecl { suffix: "forces", message_type: MessageType::ForceSample },
        StreamDecl { suffix: "clock", message_type: MessageType::ClockModel },
    ];
    if cfg.raw {
        streams.push(StreamDecl { suffix: "raw", message_type: MessageType::RawBytes });
    }
    let info = serde_json::json!({
        "port": port,
        "emulated": cfg.emulated,
        "baud": cfg.baud,
        "rate_hz": cfg.rate_hz,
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
            link,
            names: cfg.channels.iter().map(|c| c.name.clone()).collect(),
            calibration,
            period_ns: 1e9 / cfg.rate_hz,
        }),
    })
}

struct ForceLink {
    port: String,
    baud: u32,
    channels: u8,
    driver: Option<ForceDriver<TTYPort>>,
}

impl SerialLink for ForceLink {
    type Event = Event;

    fn connect(&mut self) -> Result<(), String> {
        let port = &self.port;
        let mut d = ForceDriver::open(port, self.baud).map_err(|e| format!("{port}: {e}"))?;
        // Configuring proves the board answers with the right channel count; streaming
        // then waits for the device thread.
        d.configure(self.channels).map_err(|e| format!("{port}: start {} channels: {e}", self.channels))?;
        d.stop().map_err(|e| format!("{port}: stop after configure: {e}"))?;
        self.driver = Some(d);
        Ok(())
    }

    fn start(&mut self) -> Result<(), String> {
        let n = self.channels;
        match self.driver.as_mut() {
            Some(d) => d.start(n).map(|_| ()).map_err(|e| format!("{}: start {n} channels: {e}", self.port)),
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

    fn idle(&mut self, _events: &mut Vec<Event>) {}

    fn disconnect(&mut self) {
        self.driver = None;
    }

    fn stop(&mut self) {
        if let Some(d) = self.driver.as_mut() {
            if let Err(e) = d.stop() {
                tracing::warn!(port = %self.port, "stopping the force board: {e}");
            }
        }
    }
}

struct ForceDevice {
    link: ForceLink,
    names: Vec<String>,
    calibration: Vec<ChannelCalibration>,
    period_ns: f64,
}

impl Device for ForceDevice {
    fn run(mut self: Box<Self>, mut ctx: DeviceContext) -> DeviceReport {
        let mut report = DeviceReport::default();
        let mut fit = ClockFit::new(ClockFitParams::default());
        let mut gaps = GapTracker::new(self.period_ns, 5.0);
        let (forces, clock) = (ctx.stream(FORCES), ctx.stream(CLOCK));
        let raw = ctx.streams.get(RAW).copied();
        let (names, calibration, period_ns) = (self.names.clone(), self.calibration.clone(), self.period_ns);
        let mut index = 0u64;
        let mut decode_errors = 0u64;
        let closed =
            serial::run(&mut self.link, &mut ctx, raw, &mut gaps, forces, |ctx, ev, host_ns| match ev {
                Event::Reading(r) => {
                    let device_ns = (index as f64 * period_ns).round() as i64;
                    if fit.add(device_ns, host_ns) {
                        if let Some(map) = fit.map() {
                            ctx.send_clock(clock, "line_index", &map, host_ns)?;
                        }
                    }
                    let stamp = fit.stamp(device_ns).unwrap_or(host_ns);
                    let force_n = r.counts.iter().zip(&calibration).map(|(&c, k)| k.newtons(c)).collect();
                    let msg = ForceSample {
                        header: Header::new(stamp, ctx.name.clone()),
                        sample_index: index,
                        channels: names.clone(),
                        counts: r.counts,
                        force_n,
                    };
                    index += 1;
                    ctx.send(forces, host_ns, stamp, Payload::Force(msg))?;
                    Ok(Handled::Sample)
                }
                Event::Error(e) => {
                    decode_errors += 1;
                    ctx.count_decode_errors(forces, 1);
                    tracing::debug!(device = %ctx.name, "decode error: {e}");
                    Ok(Handled::Other)
                }
            });
        report.samples = index;
        report.decode_errors = decode_errors;
        report.gaps = closed;
        report.final_clock = fit.map().map(|m| ("line_index".to_string(), m));
        report
    }
}
