//! The Polhemus Liberty device thread: serial bytes -> raw channel + `/tf` samples.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use firmware_host::liberty::codec::{Event as CodecEvent, StationRecord, Units, DRIVER_ITEMS};
use firmware_host::liberty::driver::LibertyDriver;
use firmware_host::liberty::emulator::{EmulatorConfig, LibertyEmulator, StationSpec as EmuStation};
use firmware_host::motion::{Approach, MotionConfig, SubjectParams};
use serialport::TTYPort;

use super::streams::{Payload, Sample, SampleSender, StreamId, WriterGone};
use super::CaptureError;
use crate::clock::{ClockFit, ClockFitParams, ClockMap, SessionClock};
use crate::config::LibertyConfig;
use crate::encoding::{ClockModel, Header, RawBytes, TfMessage, TransformStamped};

/// The parent frame of every station transform.
pub const TRACKER_FRAME: &str = "tracker";

/// An opened, configured Liberty, ready to stream.
pub struct OpenLiberty {
    pub driver: LibertyDriver<TTYPort>,
    pub emulator: Option<LibertyEmulator>,
    pub meta: LibertyMeta,
}

/// What was learned about the device when it was opened.
#[derive(Debug, Clone)]
pub struct LibertyMeta {
    pub name: String,
    pub who_am_i: String,
    pub active: Vec<u8>,
    pub roles: BTreeMap<u8, String>,
    pub period_ns: f64,
    pub info: serde_json::Value,
}

/// Stable per-session seed for the emulator's motion: config seed mixed with the subject.
fn motion_seed(base: u64, subject: &str) -> u64 {
    subject
        .bytes()
        .fold(base ^ 0x9e37_79b9_7f4a_7c15, |h, b| (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3))
}

/// Opens the port (starting the emulator first when configured), detects and configures.
pub fn open(
    name: &str,
    cfg: &LibertyConfig,
    subject: &str,
    labels: &BTreeMap<String, String>,
) -> Result<OpenLiberty, CaptureError> {
    let device_err = |message: String| CaptureError::Device { device: name.to_string(), message };
    let emulator = if cfg.emulated {
        let approach = match labels.get("grasp").map(String::as_str) {
            None => Approach::Top,
            Some(text) => {
                text.parse::<Approach>().map_err(|e| device_err(format!("label grasp={text}: {e}")))?
            }
        };
        let seed = motion_seed(cfg.emulator.seed, subject);
        let stations = if cfg.stations.is_empty() {
            EmulatorConfig::default().stations
        } else {
            cfg.stations.iter().map(|s| EmuStation { number: s.number, role: s.role.clone() }).collect()
        };
        let config = EmulatorConfig {
            stations,
            rate_hz: cfg.rate_hz,
            clock_drift_ppm: cfg.emulator.clock_drift_ppm,
            motion: MotionConfig {
                seed,
                approach,
                subject: SubjectParams::sample(seed),
                ..MotionConfig::default()
            },
            ..EmulatorConfig::default()
        };
        Some(LibertyEmulator::spawn(config).map_err(|e| device_err(format!("emulator: {e}")))?)
    } else {
        None
    };
    let port = match (&emulator, &cfg.port) {
        (Some(emu), _) => emu.port_path().display().to_string(),
        (None, Some(p)) => p.clone(),
        (None, None) => return Err(device_err("no port configured".into())),
    };
    let mut driver = LibertyDriver::open(&port, cfg.baud).map_err(|e| device_err(format!("{port}: {e}")))?;
    driver.stop().map_err(|e| device_err(format!("{port}: stopping a previous stream: {e}")))?;
    let who_am_i = driver.who_am_i().map_err(|e| device_err(format!("{port}: who-am-I: {e}")))?;
    let map = driver.station_map().map_err(|e| device_err(format!("{port}: station map: {e}")))?;
    let active = map.active_stations();
    if active.is_empty() {
        return Err(device_err(format!(
            "{port}: no active stations (detected bitmap {:#06x})",
            map.detected
        )));
    }
    driver
        .configure(Units::Centimetres, &DRIVER_ITEMS)
        .map_err(|e| device_err(format!("{port}: configure: {e}")))?;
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
    let meta =
        LibertyMeta { name: name.to_string(), who_am_i, active, roles, period_ns: 1e9 / cfg.rate_hz, info };
    Ok(OpenLiberty { driver, emulator, meta })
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

/// Stream ids of one Liberty.
#[derive(Debug, Clone, Copy)]
pub struct LibertyStreams {
    pub tf: StreamId,
    pub raw: Option<StreamId>,
    pub clock: StreamId,
}

/// What the device thread reports when it ends.
#[derive(Debug, Default)]
pub struct DeviceReport {
    pub frames: u64,
    pub decode_errors: u64,
    pub final_clock: Option<ClockMap>,
    pub error: Option<String>,
}

/// Frames of one sample (same frame count) gathered across stations.
struct Group {
    frame_count: u32,
    host_ns: u64,
    records: Vec<StationRecord>,
}

struct Streamer {
    meta: LibertyMeta,
    group: Option<Group>,
    streams: LibertyStreams,
    clock: SessionClock,
    fit: ClockFit,
    tx: SampleSender,
    last_frame: Option<u32>,
    report: DeviceReport,
}

/// The device thread's body: reads until `stop` is set or the writer is gone.
///
/// Stops the device's stream before it returns.
pub fn run(
    mut driver: LibertyDriver<TTYPort>,
    meta: LibertyMeta,
    streams: LibertyStreams,
    clock: SessionClock,
    tx: SampleSender,
    stop: Arc<AtomicBool>,
) -> DeviceReport {
    let mut s = Streamer {
        meta,
        streams,
        clock,
        fit: ClockFit::new(ClockFitParams::default()),
        tx,
        last_frame: None,
        group: None,
        report: DeviceReport::default(),
    };
    if let Err(e) = driver.start_continuous() {
        s.report.error = Some(format!("start continuous output: {e}"));
        tracing::error!(device = %s.meta.name, "cannot start streaming: {e}");
        return s.report;
    }
    let mut buf = vec![0u8; 8192];
    let mut offset = 0u64;
    while !stop.load(Ordering::Relaxed) {
        let n = match driver.read_available(&mut buf) {
            Ok(n) => n,
            Err(e) => {
                tracing::error!(device = %s.meta.name, "serial read failed: {e}");
                s.report.error = Some(format!("serial read: {e}"));
                break;
            }
        };
        if n == 0 {
            continue;
        }
        let host_ns = s.clock.now_ns();
        let data = &buf[..n];
        if let Some(raw) = s.streams.raw {
            let sample = raw_sample(raw, &s.meta.name, host_ns, offset, data);
            if s.tx.send(sample).is_err() {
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
    if let Err(e) = driver.stop() {
        tracing::warn!(device = %s.meta.name, "stopping the stream: {e}");
    }
    s.report.final_clock = s.fit.map();
    s.report
}

impl Streamer {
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
                    if let Some(g) = self.group.as_mut() {
                        g.records.push(r);
                        if g.records.len() >= self.meta.active.len() {
                            if let Some(g) = self.group.take() {
                                self.emit(g)?;
                            }
                        }
                    }
                }
                CodecEvent::Error(e) => self.count_decode_error(&e.to_string()),
                other => tracing::debug!(device = %self.meta.name, "ignored while streaming: {other:?}"),
            }
        }
        Ok(())
    }

    fn count_decode_error(&mut self, what: &str) {
        self.report.decode_errors += 1;
        if let Some(c) = self.tx.counters(self.streams.tf) {
            c.add_decode_errors(1);
        }
        tracing::debug!(device = %self.meta.name, "decode error: {what}");
    }

    fn emit(&mut self, g: Group) -> Result<(), WriterGone> {
        let device_ns = (f64::from(g.frame_count) * self.meta.period_ns).round() as i64;
        if self.fit.add(device_ns, g.host_ns) {
            if let Some(map) = self.fit.map() {
                let model = clock_model(&self.meta.name, &map, g.host_ns);
                self.tx.send(Sample {
                    stream: self.streams.clock,
                    log_time_ns: g.host_ns,
                    publish_time_ns: g.host_ns,
                    payload: Payload::Clock(model),
                })?;
            }
        }
        let stamp = self.fit.stamp(device_ns).unwrap_or(g.host_ns);
        if let Some(last) = self.last_frame {
            if g.frame_count != last.wrapping_add(1) {
                if let Some(c) = self.tx.counters(self.streams.tf) {
                    c.add_gap();
                }
            }
        }
        self.last_frame = Some(g.frame_count);
        let transforms = g.records.iter().map(|r| station_transform(r, &self.meta.roles, stamp)).collect();
        self.report.frames += g.records.len() as u64;
        self.tx.send(Sample {
            stream: self.streams.tf,
            log_time_ns: g.host_ns,
            publish_time_ns: stamp,
            payload: Payload::Tf(TfMessage { transforms }),
        })
    }
}

fn clock_model(device: &str, map: &ClockMap, now_ns: u64) -> ClockModel {
    ClockModel {
        header: Header::new(now_ns, device),
        device: device.to_string(),
        source: "frame_count".into(),
        device_ref_ns: map.device_ref_ns,
        host_ref_ns: map.host_ref_ns,
        rate: map.rate,
        residual_rms_ns: map.residual_rms_ns,
        latency_floor_ns: map.latency_floor_ns,
        samples: map.samples,
        outliers: map.outliers,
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

fn raw_sample(stream: StreamId, device: &str, host_ns: u64, offset: u64, data: &[u8]) -> Sample {
    Sample {
        stream,
        log_time_ns: host_ns,
        publish_time_ns: host_ns,
        payload: Payload::Raw(RawBytes { header: Header::new(host_ns, device), offset, data: data.to_vec() }),
    }
}
