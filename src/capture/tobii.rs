//! The Tobii Pro Glasses 2 live API over UDP: keep-alives out, gaze packets in -> `Gaze`.
//!
//! The glasses' own timestamp `ts` (µs) is the device clock of the fit. Packets other
//! than gaze (pupil, direction) are decoded by the codec and skipped here. A device that
//! stops answering (no keep-alive reply, ICMP unreachable) opens a gap; the driver keeps
//! sending keep-alives, so data resumes by itself when the glasses are back.

use std::net::SocketAddr;
use std::time::Duration;

use firmware_host::emu::TruthLog;
use firmware_host::tobii::codec::Packet;
use firmware_host::tobii::driver::TobiiDriver;
use firmware_host::tobii::emulator::{NetworkTiming, TobiiEmulator, TobiiEmulatorConfig};
use firmware_host::tobii::TRANSPORT_MIN;

use super::device::{
    Device, DeviceContext, DeviceReport, OpenDevice, StreamDecl, TruthChannel, TRUTH_STREAM,
};
use super::gaps::GapTracker;
use super::streams::Payload;
use super::{CaptureError, SessionSetup};
use crate::clock::{ClockFit, LatencyModel};
use crate::config::TobiiConfig;
use crate::encoding::{Gaze, Header, MessageType};

const GAZE: usize = 0;
const CLOCK: usize = 1;
const TRUTH: usize = 2;

/// The glasses' latency as the host models it: `ts` is their own acquisition time, so only
/// the network's least transfer time remains ([`TRANSPORT_MIN`], 50 µs).
pub fn latency_model() -> LatencyModel {
    LatencyModel { transport_ns: TRANSPORT_MIN.as_nanos() as u64, ..LatencyModel::default() }
}

pub fn open(name: &str, cfg: &TobiiConfig, setup: &SessionSetup) -> Result<OpenDevice, CaptureError> {
    let device_err = |message: String| CaptureError::Device { device: name.to_string(), message };
    let truth = (cfg.emulated && cfg.emulator.truth).then(TruthLog::new);
    let settings = &cfg.emulator;
    let network = settings.latency.then(|| NetworkTiming {
        transport: TRANSPORT_MIN,
        jitter: Duration::from_secs_f64(settings.jitter_us.max(0.0) / 1e6),
        extra_delay: Duration::from_secs_f64(settings.extra_delay_ms.max(0.0) / 1e3),
        seed: 0x70B1,
    });
    let (emulator, address) = if cfg.emulated {
        let emu = TobiiEmulator::spawn(TobiiEmulatorConfig {
            gaze_rate_hz: cfg.rate_hz,
            motion: setup.motion.clone(),
            clock_drift_ppm: settings.clock_drift_ppm,
            network,
            truth: truth.clone(),
            start: Some(setup.scene_start),
            ..TobiiEmulatorConfig::default()
        })
        .map_err(|e| device_err(format!("emulator: {e}")))?;
        let addr = emu.local_addr();
        (Some(emu), addr)
    } else {
        let text = cfg.address.as_deref().ok_or_else(|| device_err("no address configured".into()))?;
        let addr: SocketAddr = text.parse().map_err(|e| device_err(format!("address {text:?}: {e}")))?;
        (None, addr)
    };
    let mut driver = TobiiDriver::open(address).map_err(|e| device_err(format!("{address}: {e}")))?;
    driver.start().map_err(|e| device_err(format!("{address}: keep-alive: {e}")))?;
    // The first gaze packet proves the glasses answer (a real device needs a moment).
    let mut answered = false;
    for _ in 0..40 {
        match driver.recv(Duration::from_millis(50)) {
            Ok(Some(d)) if d.packets.iter().any(|p| matches!(p, Ok(Packet::Gaze(_)))) => {
                answered = true;
                break;
            }
            Ok(_) => {}
            Err(e) => return Err(device_err(format!("{address}: {e}"))),
        }
    }
    if !answered {
        return Err(device_err(format!("{address}: no gaze data within 2 s of the keep-alive")));
    }
    // Pause until the device thread runs, so no backlog piles up in the socket buffer.
    driver.stop().map_err(|e| device_err(format!("{address}: {e}")))?;
    let info = serde_json::json!({
        "address": address.to_string(),
        "emulated": cfg.emulated,
        "rate_hz": cfg.rate_hz,
        "latency": latency_model().describe(),
    });
    let mut streams = vec![
        StreamDecl { suffix: "gaze", message_type: MessageType::Gaze },
        StreamDecl { suffix: "clock", message_type: MessageType::ClockModel },
    ];
    if truth.is_some() {
        streams.push(TRUTH_STREAM);
    }
    let faults = emulator.as_ref().map(|e| e.faults());
    Ok(OpenDevice {
        name: name.to_string(),
        kind: "tobii",
        model: "Tobii Pro Glasses 2".into(),
        serial: String::new(),
        info,
        streams,
        emulator: emulator.map(|e| Box::new(e) as Box<dyn Send>),
        faults,
        body: Box::new(TobiiDevice { driver, period_ns: 1e9 / cfg.rate_hz, truth }),
    })
}

struct TobiiDevice {
    driver: TobiiDriver,
    period_ns: f64,
    /// The emulator's truth log (`/<name>/truth` is then stream [`TRUTH`]).
    truth: Option<TruthLog>,
}

impl Device for TobiiDevice {
    fn run(mut self: Box<Self>, mut ctx: DeviceContext) -> DeviceReport {
        let mut report = DeviceReport::default();
        let mut fit = ClockFit::with_latency(latency_model());
        let mut gaps = GapTracker::new(self.period_ns, 5.0);
        let (gaze, clock) = (ctx.stream(GAZE), ctx.stream(CLOCK));
        let truth = self.truth.take().map(|log| TruthChannel { log, stream: ctx.stream(TRUTH) });
        // Whatever arrived while paused is older than the session: drop it.
        while let Ok(Some(_)) = self.driver.recv(Duration::ZERO) {}
        if let Err(e) = self.driver.start() {
            gaps.on_disconnect(ctx.clock.now_ns(), format!("keep-alive: {e}"));
        }
        let result: Result<(), super::streams::WriterGone> = (|| {
            while !ctx.stopped() {
                let datagram = match self.driver.recv(Duration::from_millis(50)) {
                    Ok(d) => d,
                    Err(e) => {
                        gaps.on_disconnect(ctx.clock.now_ns(), e.to_string());
                        std::thread::sleep(Duration::from_millis(100));
                        continue;
                    }
                };
                let Some(d) = datagram else {
                    gaps.on_idle(ctx.clock.now_ns());
                    continue;
                };
                let host_ns = ctx.clock.at(d.received);
                for p in d.packets {
                    match p {
                        Ok(Packet::Gaze(g)) => {
                            let device_ns = g.ts_us.saturating_mul(1000);
                            if fit.add(device_ns, host_ns) {
                                if let Some(map) = fit.map() {
                                    ctx.send_clock(clock, "ts_us", &map, host_ns)?;
                                }
                            }
                            let stamp = fit.stamp_bounded(device_ns, host_ns);
                            let point = g.valid_gp();
                            let msg = Gaze {
                                header: Header::new(stamp, ctx.name.clone()),
                                device_time_us: u64::try_from(g.ts_us).unwrap_or(0),
                                gaze_index: g.gidx.unwrap_or(0),
                                x: point.map_or(f64::NAN, |p| p[0]),
                                y: point.map_or(f64::NAN, |p| p[1]),
                                valid: point.is_some(),
                                status: i32::try_from(g.status).unwrap_or(i32::MAX),
                            };
                            report.samples += 1;
                            ctx.send(gaze, host_ns, stamp, Payload::Gaze(msg))?;
                            if let Some(truth) = &truth {
                                truth.send(&mut ctx, u64::try_from(g.ts_us).unwrap_or(0), stamp, host_ns)?;
                            }
                            if let Some(gap) = gaps.on_data(host_ns) {
                                ctx.send_gap(gaze, &gap)?;
                                report.gaps.push(gap);
                            }
                        }
                        Ok(_) => {}
                        Err(e) => {
                            report.decode_errors += 1;
                            ctx.count_decode_errors(gaze, 1);
                            tracing::debug!(device = %ctx.name, "bad packet: {e}");
                        }
                    }
                }
            }
            Ok(())
        })();
        if result.is_err() {
            tracing::debug!(device = %ctx.name, "writer gone");
        }
        if let Err(e) = self.driver.stop() {
            tracing::warn!(device = %ctx.name, "stopping the glasses' stream: {e}");
        }
        if let Some(gap) = gaps.finish(ctx.clock.now_ns()) {
            let _ = ctx.send_gap(gaze, &gap);
            report.gaps.push(gap);
        }
        report.final_clock = fit.map().map(|m| ("ts_us".to_string(), m));
        report
    }
}
