//! An LSL stream from the lab network recorded with the session (`kind = "lsl"`).
//!
//! Numeric samples go to `/<name>/samples` (`LslSample`), strings (markers) to
//! `/<name>/markers` (`Event`). The stream's clock offset is measured like LabRecorder
//! does (liblsl's time correction every few seconds) and each round is written to
//! `/<name>/clock`; a sample's stamp is its own LSL timestamp plus the latest offset, on
//! the session clock (liblsl's clock is `CLOCK_MONOTONIC`, which the session clock is
//! anchored on). A feed that closes or goes quiet is a gap; the device looks the stream up
//! again by its query (an outlet that restarted has a new uid) and reconnects.

use std::net::{IpAddr, SocketAddr};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Duration;

use super::device::{Device, DeviceContext, DeviceReport, OpenDevice, StreamDecl};
use super::gaps::GapTracker;
use super::streams::{Payload, WriterGone};
use super::{CaptureError, SessionSetup};
use crate::clock::{ClockMap, LatencyModel};
use crate::config::LslConfig;
use crate::encoding::{ClockModel, Event, Header, LslSample, MessageType};
use crate::lsl::inlet::{self, Feed, Found, TimeCorrection};
use crate::lsl::protocol::{ChannelFormat, Values};
use crate::lsl::LslTimeMap;

const DATA: usize = 0;
const CLOCK: usize = 1;
const PROBES: usize = 8;
const PROBE_INTERVAL: Duration = Duration::from_millis(64);
const PROBE_MAX_RTT: Duration = Duration::from_millis(128);
const CONNECT_TIMEOUT: Duration = Duration::from_secs(2);
const CLOCK_SOURCE: &str = "lsl_time_correction";

/// The discovery query of a configured stream.
pub fn query(cfg: &LslConfig) -> String {
    let mut terms = Vec::new();
    for (prop, value) in
        [("name", &cfg.stream_name), ("type", &cfg.stream_type), ("source_id", &cfg.source_id)]
    {
        if let Some(v) = value {
            terms.push(format!("{prop}='{v}'"));
        }
    }
    terms.join(" and ")
}

fn peers(cfg: &LslConfig) -> Vec<IpAddr> {
    let mut v = vec![crate::lsl::loopback()];
    v.extend(cfg.known_peers.iter().copied().filter(|p| !p.is_loopback()));
    v
}

/// The newest stream answering the query.
fn find(cfg: &LslConfig, wait: Duration) -> Result<Option<Found>, inlet::InletError> {
    let mut found = inlet::resolve(&query(cfg), wait, 1, &peers(cfg))?;
    found.sort_by(|a, b| a.info.created_at.total_cmp(&b.info.created_at));
    Ok(found.pop())
}

pub fn open(name: &str, cfg: &LslConfig, _setup: &SessionSetup) -> Result<OpenDevice, CaptureError> {
    let device_err = |message: String| CaptureError::Device { device: name.to_string(), message };
    let q = query(cfg);
    let found = find(cfg, Duration::from_millis(cfg.resolve_timeout_ms))
        .map_err(|e| device_err(e.to_string()))?
        .ok_or_else(|| {
            device_err(format!("no LSL stream answers {q:?} within {} ms", cfg.resolve_timeout_ms))
        })?;
    let info = &found.info;
    if let Some(n) = cfg.channel_count {
        if n != info.channel_count {
            return Err(device_err(format!(
                "stream {:?} has {} channels, {n} configured",
                info.name, info.channel_count
            )));
        }
    }
    if let Some(f) = &cfg.channel_format {
        if ChannelFormat::parse(f) != Some(info.channel_format) {
            return Err(device_err(format!(
                "stream {:?} is {}, {f} configured",
                info.name,
                info.channel_format.name()
            )));
        }
    }
    let desc = match inlet::full_info(&found, CONNECT_TIMEOUT) {
        Ok(full) => full.desc_xml,
        Err(e) => {
            tracing::warn!(device = name, "LSL full info of {:?}: {e}", info.name);
            String::new()
        }
    };
    let correction = inlet::time_correction(found.service_addr(), PROBES, PROBE_INTERVAL, PROBE_MAX_RTT);
    if correction.is_none() {
        tracing::warn!(device = name, "LSL stream {:?}: no time-correction answer yet", info.name);
    }
    let markers = info.channel_format == ChannelFormat::String;
    let spec = serde_json::json!({
        "query": q,
        "name": info.name,
        "type": info.stream_type,
        "source_id": info.source_id,
        "channel_count": info.channel_count,
        "channel_format": info.channel_format.name(),
        "nominal_srate": info.nominal_srate,
        "uid": info.uid,
        "hostname": info.hostname,
        "session_id": info.session_id,
        "created_at": info.created_at,
        "address": found.data_addr().to_string(),
        "version": info.version,
        "desc": desc,
        "time_correction_interval_ms": cfg.time_correction_interval_ms,
        "first_time_correction": correction.map(|c| serde_json::json!({"offset_s": c.offset, "rtt_s": c.rtt})),
    });
    let streams = vec![
        if markers {
            StreamDecl { suffix: "markers", message_type: MessageType::Event }
        } else {
            StreamDecl { suffix: "samples", message_type: MessageType::LslSample }
        },
        StreamDecl { suffix: "clock", message_type: MessageType::ClockModel },
    ];
    Ok(OpenDevice {
        name: name.to_string(),
        kind: "lsl",
        model: format!("LSL {} stream {:?}", info.stream_type, info.name),
        serial: info.source_id.clone(),
        info: spec,
        streams,
        emulator: None,
        faults: None,
        body: Box::new(LslDevice { cfg: cfg.clone(), found, correction }),
    })
}

struct LslDevice {
    cfg: LslConfig,
    found: Found,
    correction: Option<TimeCorrection>,
}

/// What the time-correction thread shares with the device thread.
struct Corrections {
    service: SocketAddr,
    latest: Option<TimeCorrection>,
    rounds: u64,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

fn spawn_corrections(
    name: &str,
    shared: Arc<Mutex<Corrections>>,
    stop: Arc<AtomicBool>,
    interval: Duration,
) -> Option<std::thread::JoinHandle<()>> {
    std::thread::Builder::new()
        .name(format!("lsl-tc-{name}"))
        .spawn(move || {
            let mut waited = Duration::ZERO;
            while !stop.load(Ordering::Relaxed) {
                std::thread::sleep(Duration::from_millis(50));
                waited += Duration::from_millis(50);
                if waited < interval {
                    continue;
                }
                waited = Duration::ZERO;
                let service = lock(&shared).service;
                if let Some(c) = inlet::time_correction(service, PROBES, PROBE_INTERVAL, PROBE_MAX_RTT) {
                    let mut s = lock(&shared);
                    s.latest = Some(c);
                    s.rounds += 1;
                }
            }
        })
        .map_err(|e| tracing::error!(device = name, "LSL time correction: no thread: {e}"))
        .ok()
}

fn clock_map(c: &TimeCorrection, map: &LslTimeMap, stamps: u64) -> ClockMap {
    let host_ns = map.to_session_ns(c.local_time);
    let remote_ns = (c.local_time - c.offset) * 1e9;
    ClockMap {
        device_ref_ns: if remote_ns.is_finite() { remote_ns.round() as i64 } else { 0 },
        host_ref_ns: i64::try_from(host_ns).unwrap_or(i64::MAX),
        rate: 1.0,
        residual_rms_ns: 0.0,
        latency_floor_ns: 0.0,
        samples: c.probes as u64,
        outliers: 0,
        uncertainty_ns: c.rtt * 1e9 / 2.0,
        latency: LatencyModel::default(),
        stamps,
        bounded: 0,
    }
}

fn clock_message(name: &str, c: &TimeCorrection, map: &LslTimeMap, stamps: u64, now_ns: u64) -> ClockModel {
    let mut m = super::device::clock_model(name, CLOCK_SOURCE, &clock_map(c, map, stamps), now_ns);
    m.latency_model = format!(
        "LSL time correction: offset {:.6} ms, least round trip of {} probes {:.3} ms",
        c.offset * 1e3,
        c.probes,
        c.rtt * 1e3
    );
    m
}

/// Connects the stream's feed; on failure a gap, and the stream looked up again (an outlet
/// that restarted has a new uid and new ports).
fn connect(
    ctx: &DeviceContext,
    cfg: &LslConfig,
    found: &mut Found,
    shared: &Mutex<Corrections>,
    gaps: &mut GapTracker,
) -> Option<Feed> {
    match Feed::connect(found, CONNECT_TIMEOUT) {
        Ok(f) => {
            tracing::info!(device = %ctx.name, "LSL feed of {:?} connected", found.info.name);
            return Some(f);
        }
        Err(e) => gaps.on_disconnect(ctx.clock.now_ns(), e.to_string()),
    }
    std::thread::sleep(Duration::from_millis(200));
    match find(cfg, Duration::from_millis(500)) {
        Ok(Some(f)) => {
            lock(shared).service = f.service_addr();
            *found = f;
        }
        Ok(None) => {}
        Err(e) => tracing::debug!(device = %ctx.name, "LSL resolve: {e}"),
    }
    None
}

/// One sample as recorded: numbers as an `LslSample`, strings (markers) as an `Event`.
fn sample_payload(device: &str, values: Values, stamp: u64, ts: f64, offset: f64, index: u64) -> Payload {
    match values {
        Values::Numbers(values) => Payload::Lsl(LslSample {
            header: Header::new(stamp, device),
            lsl_timestamp: ts,
            time_correction: offset,
            sample_index: index,
            values,
        }),
        Values::Strings(values) => {
            let stamp_i = i64::try_from(stamp).unwrap_or(i64::MAX);
            let detail = match values.as_slice() {
                [one] => one.clone(),
                many => serde_json::to_string(many).unwrap_or_default(),
            };
            Payload::Event(Event {
                header: Header::new(stamp, device),
                kind: "lsl_marker".into(),
                device: device.to_string(),
                start_ns: stamp_i,
                end_ns: stamp_i,
                detail,
            })
        }
    }
}

impl Device for LslDevice {
    fn run(self: Box<Self>, mut ctx: DeviceContext) -> DeviceReport {
        let LslDevice { cfg, mut found, correction } = *self;
        let mut report = DeviceReport::default();
        let map = LslTimeMap::new(&ctx.clock);
        let (data, clock) = (ctx.stream(DATA), ctx.stream(CLOCK));
        let srate = found.info.nominal_srate;
        let mut gaps = match cfg.stall_ms {
            Some(ms) => GapTracker::new(ms as f64 * 1e6, 1.0),
            None if srate > 0.0 => GapTracker::new(1e9 / srate, 5.0),
            None => GapTracker::new(f64::MAX / 4.0, 1.0),
        };
        let watch_stalls = cfg.stall_ms.is_some() || srate > 0.0;
        let shared = Arc::new(Mutex::new(Corrections {
            service: found.service_addr(),
            latest: correction,
            rounds: 0,
        }));
        let tc_stop = Arc::new(AtomicBool::new(false));
        let tc_thread = spawn_corrections(
            &ctx.name,
            shared.clone(),
            tc_stop.clone(),
            Duration::from_millis(cfg.time_correction_interval_ms),
        );
        let mut rounds_seen = 0u64;
        let mut last_correction = correction;
        let mut feed: Option<Feed> = None;
        let mut last_ts: Option<f64> = None;
        let result: Result<(), WriterGone> = (|| {
            if let Some(c) = &correction {
                let now = ctx.clock.now_ns();
                let name = ctx.name.clone();
                ctx.send(clock, now, now, Payload::Clock(clock_message(&name, c, &map, 0, now)))?;
            }
            while !ctx.stopped() {
                {
                    let s = lock(&shared);
                    if s.rounds != rounds_seen {
                        rounds_seen = s.rounds;
                        last_correction = s.latest;
                        if let Some(c) = s.latest {
                            drop(s);
                            let now = ctx.clock.now_ns();
                            let name = ctx.name.clone();
                            ctx.send(
                                clock,
                                now,
                                now,
                                Payload::Clock(clock_message(&name, &c, &map, report.samples, now)),
                            )?;
                        }
                    }
                }
                let Some(f) = feed.as_mut() else {
                    feed = connect(&ctx, &cfg, &mut found, &shared, &mut gaps);
                    continue;
                };
                let (samples, read_at) = match f.read(Duration::from_millis(50)) {
                    Ok(r) => r,
                    Err(e) => {
                        tracing::warn!(device = %ctx.name, "LSL feed lost: {e}");
                        gaps.on_disconnect(ctx.clock.now_ns(), e.to_string());
                        feed = None;
                        continue;
                    }
                };
                if samples.is_empty() {
                    if watch_stalls {
                        gaps.on_idle(ctx.clock.now_ns());
                    }
                    continue;
                }
                let host_ns = ctx.clock.at(read_at);
                let offset = last_correction.map_or(0.0, |c| c.offset);
                for s in samples {
                    let ts = match (s.timestamp, last_ts) {
                        (Some(t), _) => t,
                        (None, Some(prev)) if srate > 0.0 => prev + 1.0 / srate,
                        (None, Some(prev)) => prev,
                        (None, None) => crate::lsl::lsl_time_of(read_at) - offset,
                    };
                    last_ts = Some(ts);
                    // A stamp is never later than the receipt.
                    let stamp = map.to_session_ns(ts + offset).min(host_ns);
                    let payload = sample_payload(&ctx.name, s.values, stamp, ts, offset, report.samples);
                    report.samples += 1;
                    ctx.send(data, host_ns, stamp, payload)?;
                }
                if let Some(gap) = gaps.on_data(host_ns) {
                    ctx.send_gap(data, &gap)?;
                    report.gaps.push(gap);
                }
            }
            Ok(())
        })();
        if result.is_err() {
            tracing::debug!(device = %ctx.name, "writer gone");
        }
        if let Some(gap) = gaps.finish(ctx.clock.now_ns()) {
            let _ = ctx.send_gap(data, &gap);
            report.gaps.push(gap);
        }
        tc_stop.store(true, Ordering::Relaxed);
        if let Some(t) = tc_thread {
            let _ = t.join();
        }
        report.final_clock =
            last_correction.map(|c| (CLOCK_SOURCE.to_string(), clock_map(&c, &map, report.samples)));
        report
    }
}
