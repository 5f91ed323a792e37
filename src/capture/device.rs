//! What every device kind provides to the recorder: its streams, its info, and a body
//! that runs on the device's own thread.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use super::gaps::Gap;
use super::streams::{Payload, Sample, SampleSender, StreamId, WriterGone};
use crate::clock::{ClockMap, SessionClock};
use crate::encoding::{AcquisitionTruth, ClockModel, Event, Header, MessageType, RawBytes};
use firmware_host::emu::TruthLog;

/// One channel a device writes, as `/<device>/<suffix>`, or as `suffix` itself when that
/// starts with `/` (a topic of tf2's that every device of a kind shares: the trackers' `/tf`).
#[derive(Debug, Clone, Copy)]
pub struct StreamDecl {
    pub suffix: &'static str,
    pub message_type: MessageType,
}

/// Everything a device thread needs.
pub struct DeviceContext {
    pub name: String,
    /// Stream ids in the order of [`OpenDevice::streams`].
    pub streams: Vec<StreamId>,
    /// The session-wide `/events` stream.
    pub events: StreamId,
    pub clock: SessionClock,
    pub tx: SampleSender,
    pub stop: Arc<AtomicBool>,
}

impl DeviceContext {
    pub fn stopped(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }

    /// The id of the stream declared at `index`; declared streams always exist.
    pub fn stream(&self, index: usize) -> StreamId {
        self.streams.get(index).copied().unwrap_or(self.events)
    }

    pub fn send(
        &mut self,
        stream: StreamId,
        log_ns: u64,
        publish_ns: u64,
        payload: Payload,
    ) -> Result<(), WriterGone> {
        self.tx.send(Sample {
            stream,
            log_time_ns: log_ns,
            publish_time_ns: publish_ns,
            sequence: None,
            payload,
        })
    }

    /// Like [`DeviceContext::send`], with the device's own sequence number of the message
    /// (MCAP `sequence`).
    pub fn send_sequenced(
        &mut self,
        stream: StreamId,
        log_ns: u64,
        publish_ns: u64,
        sequence: u32,
        payload: Payload,
    ) -> Result<(), WriterGone> {
        self.tx.send(Sample {
            stream,
            log_time_ns: log_ns,
            publish_time_ns: publish_ns,
            sequence: Some(sequence),
            payload,
        })
    }

    /// Raw bytes as read, on the device's raw stream.
    pub fn send_raw(
        &mut self,
        stream: StreamId,
        host_ns: u64,
        offset: u64,
        data: &[u8],
    ) -> Result<(), WriterGone> {
        let raw = RawBytes { header: Header::new(host_ns, self.name.clone()), offset, data: data.to_vec() };
        self.send(stream, host_ns, host_ns, Payload::Raw(raw))
    }

    /// A refit clock model on the device's clock stream.
    pub fn send_clock(
        &mut self,
        stream: StreamId,
        source: &str,
        map: &ClockMap,
        now_ns: u64,
    ) -> Result<(), WriterGone> {
        let model = clock_model(&self.name, source, map, now_ns);
        self.send(stream, now_ns, now_ns, Payload::Clock(model))
    }

    /// A closed gap on `/events`, counted on `counted_stream`.
    pub fn send_gap(&mut self, counted_stream: StreamId, gap: &Gap) -> Result<(), WriterGone> {
        if let Some(c) = self.tx.counters(counted_stream) {
            c.add_gap();
        }
        tracing::error!(
            device = %self.name,
            cause = gap.cause.as_str(),
            duration_ms = (gap.end_ns.saturating_sub(gap.start_ns)) as f64 / 1e6,
            "gap in the data: {}",
            gap.detail
        );
        let now = self.clock.now_ns();
        let event = Event {
            header: Header::new(now, self.name.clone()),
            kind: "gap".into(),
            device: self.name.clone(),
            start_ns: i64::try_from(gap.start_ns).unwrap_or(i64::MAX),
            end_ns: i64::try_from(gap.end_ns).unwrap_or(i64::MAX),
            detail: serde_json::json!({"cause": gap.cause.as_str(), "detail": gap.detail}).to_string(),
        };
        let events = self.events;
        self.send(events, now, gap.start_ns, Payload::Event(event))
    }

    pub fn count_decode_errors(&self, stream: StreamId, n: u64) {
        if let Some(c) = self.tx.counters(stream) {
            c.add_decode_errors(n);
        }
    }
}

/// The emulator's true acquisition times and the `/<name>/truth` stream they go to (only
/// when the device's emulator has `truth = true`).
pub struct TruthChannel {
    pub log: TruthLog,
    pub stream: StreamId,
}

impl TruthChannel {
    /// Writes the truth of sample `key`, which the host stamped `stamp_ns` and received at
    /// `received_ns`; nothing when the emulator has no entry for it.
    pub fn send(
        &self,
        ctx: &mut DeviceContext,
        key: u64,
        stamp_ns: u64,
        received_ns: u64,
    ) -> Result<(), WriterGone> {
        let Some(acquired) = self.log.take(key) else { return Ok(()) };
        let as_i64 = |ns: u64| i64::try_from(ns).unwrap_or(i64::MAX);
        let truth = AcquisitionTruth {
            header: Header::new(stamp_ns, ctx.name.clone()),
            key,
            acquired_ns: as_i64(ctx.clock.at(acquired)),
            received_ns: as_i64(received_ns),
        };
        ctx.send(self.stream, received_ns, stamp_ns, Payload::Truth(truth))
    }
}

/// The truth stream's declaration.
impl StreamDecl {
    /// The channel's topic for `device`.
    pub fn topic(&self, device: &str) -> String {
        if self.suffix.starts_with('/') {
            self.suffix.to_string()
        } else {
            format!("/{device}/{}", self.suffix)
        }
    }
}

pub const TRUTH_STREAM: StreamDecl =
    StreamDecl { suffix: "truth", message_type: MessageType::AcquisitionTruth };

/// A device thread's body.
pub trait Device: Send {
    fn run(self: Box<Self>, ctx: DeviceContext) -> DeviceReport;
}

/// An opened, configured device, ready to run.
pub struct OpenDevice {
    pub name: String,
    pub kind: &'static str,
    pub model: String,
    pub serial: String,
    /// What the device reported and how it was configured (catalog `devices.spec`).
    pub info: serde_json::Value,
    pub streams: Vec<StreamDecl>,
    /// An emulator to keep alive while the device runs (dropped after the thread ends).
    pub emulator: Option<Box<dyn Send>>,
    /// Fault injection into the emulator (tests, demos).
    pub faults: Option<firmware_host::emu::FaultHandle>,
    pub body: Box<dyn Device>,
}

/// What a device thread reports when it ends.
#[derive(Debug, Default)]
pub struct DeviceReport {
    pub samples: u64,
    pub decode_errors: u64,
    /// The device counter behind the clock fit, and the last fit.
    pub final_clock: Option<(String, ClockMap)>,
    pub gaps: Vec<Gap>,
    pub error: Option<String>,
}

pub fn clock_model(device: &str, source: &str, map: &ClockMap, now_ns: u64) -> ClockModel {
    ClockModel {
        header: Header::new(now_ns, device),
        device: device.to_string(),
        source: source.to_string(),
        device_ref_ns: map.device_ref_ns,
        host_ref_ns: map.host_ref_ns,
        rate: map.rate,
        residual_rms_ns: map.residual_rms_ns,
        latency_floor_ns: map.latency_floor_ns,
        samples: map.samples,
        outliers: map.outliers,
        uncertainty_ns: map.uncertainty_ns,
        min_latency_ns: map.latency.min_ns() as f64,
        latency_model: map.latency.describe(),
        stamps: map.stamps,
        bounded: map.bounded,
    }
}

/// The metadata record of a device (`device.<name>`).
pub fn device_metadata(d: &OpenDevice) -> BTreeMap<String, String> {
    BTreeMap::from([
        ("name".to_string(), d.name.clone()),
        ("kind".to_string(), d.kind.to_string()),
        ("model".to_string(), d.model.clone()),
        ("serial".to_string(), d.serial.clone()),
        ("spec".to_string(), d.info.to_string()),
    ])
}

/// The final clock model as a metadata record (`clock.<name>`).
pub fn clock_metadata(device: &str, source: &str, map: &ClockMap) -> BTreeMap<String, String> {
    BTreeMap::from([
        ("device".to_string(), device.to_string()),
        ("source".to_string(), source.to_string()),
        ("device_ref_ns".to_string(), map.device_ref_ns.to_string()),
        ("host_ref_ns".to_string(), map.host_ref_ns.to_string()),
        ("rate".to_string(), format!("{:.12}", map.rate)),
        ("drift_ppm".to_string(), format!("{:.3}", (map.rate - 1.0) * 1e6)),
        ("residual_rms_ns".to_string(), format!("{:.0}", map.residual_rms_ns)),
        ("latency_floor_ns".to_string(), format!("{:.0}", map.latency_floor_ns)),
        ("uncertainty_ns".to_string(), format!("{:.0}", map.uncertainty_ns)),
        ("min_latency_ns".to_string(), map.latency.min_ns().to_string()),
        ("latency_model".to_string(), map.latency.describe()),
        ("stamps".to_string(), map.stamps.to_string()),
        ("bounded".to_string(), map.bounded.to_string()),
        ("bounded_share".to_string(), format!("{:.4}", map.bounded_share())),
    ])
}
