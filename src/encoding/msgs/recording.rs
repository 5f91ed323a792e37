//! The recorder's own messages: raw device bytes, clock models, acquisition truth, events and
//! their `/rosout` log lines.

use super::{Header, Message, Time};
use crate::encoding::cdr::{CdrError, CdrReader, CdrWriter};
use crate::encoding::definitions::{Dependencies, HEADER_DEPENDENCIES, LOG, TIME_DEPENDENCIES};

/// `graspdb_msgs/msg/RawBytes`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RawBytes {
    pub header: Header,
    pub offset: u64,
    pub data: Vec<u8>,
}

impl Message for RawBytes {
    const NAME: &'static str = "graspdb_msgs/msg/RawBytes";
    const DEFINITION: &'static str = include_str!("../../../schema/graspdb_msgs/msg/RawBytes.msg");
    const DEPENDENCIES: Dependencies = HEADER_DEPENDENCIES;

    fn encode(&self, w: &mut CdrWriter) {
        self.header.encode(w);
        w.u64(self.offset);
        w.bytes(&self.data);
    }
}

impl RawBytes {
    pub fn decode(bytes: &[u8]) -> Result<Self, CdrError> {
        let mut r = CdrReader::new(bytes)?;
        let header = Header::decode(&mut r)?;
        let offset = r.u64()?;
        let data = r.bytes()?.to_vec();
        Ok(Self { header, offset, data })
    }
}

/// `graspdb_msgs/msg/ClockModel`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ClockModel {
    pub header: Header,
    pub device: String,
    pub source: String,
    pub device_ref_ns: i64,
    pub host_ref_ns: i64,
    pub rate: f64,
    pub residual_rms_ns: f64,
    pub latency_floor_ns: f64,
    pub samples: u64,
    pub outliers: u64,
    pub uncertainty_ns: f64,
    pub min_latency_ns: f64,
    pub latency_model: String,
    pub stamps: u64,
    pub bounded: u64,
}

impl Message for ClockModel {
    const NAME: &'static str = "graspdb_msgs/msg/ClockModel";
    const DEFINITION: &'static str = include_str!("../../../schema/graspdb_msgs/msg/ClockModel.msg");
    const DEPENDENCIES: Dependencies = HEADER_DEPENDENCIES;

    fn encode(&self, w: &mut CdrWriter) {
        self.header.encode(w);
        w.string(&self.device);
        w.string(&self.source);
        w.i64(self.device_ref_ns);
        w.i64(self.host_ref_ns);
        w.f64(self.rate);
        w.f64(self.residual_rms_ns);
        w.f64(self.latency_floor_ns);
        w.u64(self.samples);
        w.u64(self.outliers);
        w.f64(self.uncertainty_ns);
        w.f64(self.min_latency_ns);
        w.string(&self.latency_model);
        w.u64(self.stamps);
        w.u64(self.bounded);
    }
}

impl ClockModel {
    pub fn decode(bytes: &[u8]) -> Result<Self, CdrError> {
        let mut r = CdrReader::new(bytes)?;
        Ok(Self {
            header: Header::decode(&mut r)?,
            device: r.string()?,
            source: r.string()?,
            device_ref_ns: r.i64()?,
            host_ref_ns: r.i64()?,
            rate: r.f64()?,
            residual_rms_ns: r.f64()?,
            latency_floor_ns: r.f64()?,
            samples: r.u64()?,
            outliers: r.u64()?,
            uncertainty_ns: r.f64()?,
            min_latency_ns: r.f64()?,
            latency_model: r.string()?,
            stamps: r.u64()?,
            bounded: r.u64()?,
        })
    }
}

/// `graspdb_msgs/msg/AcquisitionTruth`: an emulator's true acquisition time of a sample.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct AcquisitionTruth {
    pub header: Header,
    pub key: u64,
    pub acquired_ns: i64,
    pub received_ns: i64,
}

impl Message for AcquisitionTruth {
    const NAME: &'static str = "graspdb_msgs/msg/AcquisitionTruth";
    const DEFINITION: &'static str = include_str!("../../../schema/graspdb_msgs/msg/AcquisitionTruth.msg");
    const DEPENDENCIES: Dependencies = HEADER_DEPENDENCIES;

    fn encode(&self, w: &mut CdrWriter) {
        self.header.encode(w);
        w.u64(self.key);
        w.i64(self.acquired_ns);
        w.i64(self.received_ns);
    }
}

impl AcquisitionTruth {
    pub fn decode(bytes: &[u8]) -> Result<Self, CdrError> {
        let mut r = CdrReader::new(bytes)?;
        Ok(Self {
            header: Header::decode(&mut r)?,
            key: r.u64()?,
            acquired_ns: r.i64()?,
            received_ns: r.i64()?,
        })
    }
}

/// `graspdb_msgs/msg/Event`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Event {
    pub header: Header,
    pub kind: String,
    pub device: String,
    pub start_ns: i64,
    pub end_ns: i64,
    pub detail: String,
}

impl Message for Event {
    const NAME: &'static str = "graspdb_msgs/msg/Event";
    const DEFINITION: &'static str = include_str!("../../../schema/graspdb_msgs/msg/Event.msg");
    const DEPENDENCIES: Dependencies = HEADER_DEPENDENCIES;

    fn encode(&self, w: &mut CdrWriter) {
        self.header.encode(w);
        w.string(&self.kind);
        w.string(&self.device);
        w.i64(self.start_ns);
        w.i64(self.end_ns);
        w.string(&self.detail);
    }
}

impl Event {
    pub fn decode(bytes: &[u8]) -> Result<Self, CdrError> {
        let mut r = CdrReader::new(bytes)?;
        Ok(Self {
            header: Header::decode(&mut r)?,
            kind: r.string()?,
            device: r.string()?,
            start_ns: r.i64()?,
            end_ns: r.i64()?,
            detail: r.string()?,
        })
    }
}

/// `rcl_interfaces/msg/Log`: one line of a node's log, as ROS 2 writes it on `/rosout`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Log {
    pub stamp: Time,
    /// One of the `LOG_*` levels.
    pub level: u8,
    /// The logger's name.
    pub name: String,
    pub msg: String,
    pub file: String,
    pub function: String,
    pub line: u32,
}

pub const LOG_INFO: u8 = 20;
pub const LOG_WARN: u8 = 30;
pub const LOG_ERROR: u8 = 40;

impl Message for Log {
    const NAME: &'static str = "rcl_interfaces/msg/Log";
    const DEFINITION: &'static str = LOG;
    const DEPENDENCIES: Dependencies = TIME_DEPENDENCIES;

    fn encode(&self, w: &mut CdrWriter) {
        self.stamp.encode(w);
        w.u8(self.level);
        w.string(&self.name);
        w.string(&self.msg);
        w.string(&self.file);
        w.string(&self.function);
        w.u32(self.line);
    }
}

impl Log {
    /// An `/events` event as a log line: annotations at info, gaps (lost data) at error, the
    /// rest at warn.
    /// The message reads `annotation: <label> [<source>]` or `gap: <cause>, <ms> ms <detail>`.
    pub fn from_event(event: &Event) -> Self {
        let level = match event.kind.as_str() {
            "annotation" => LOG_INFO,
            "gap" => LOG_ERROR,
            _ => LOG_WARN,
        };
        let name =
            if event.device.is_empty() { "graspdb".to_string() } else { format!("graspdb.{}", event.device) };
        let detail: serde_json::Value =
            serde_json::from_str(&event.detail).unwrap_or(serde_json::Value::Null);
        let text = |key: &str| detail.get(key).and_then(|v| v.as_str()).unwrap_or("");
        let msg = if event.kind == "annotation" && !text("label").is_empty() {
            format!("annotation: {} [{}]", text("label"), text("source"))
        } else if event.kind == "gap" {
            let ms = event.end_ns.saturating_sub(event.start_ns) as f64 / 1e6;
            format!("gap: {}, {ms:.1} ms {}", text("cause"), text("detail")).trim_end().to_string()
        } else if event.detail.is_empty() {
            event.kind.clone()
        } else {
            format!("{}: {}", event.kind, event.detail)
        };
        Self {
            stamp: event.header.stamp,
            level,
            name,
            msg,
            function: event.kind.clone(),
            ..Default::default()
        }
    }

    pub fn decode(bytes: &[u8]) -> Result<Self, CdrError> {
        let mut r = CdrReader::new(bytes)?;
        Ok(Self {
            stamp: Time::decode(&mut r)?,
            level: r.u8()?,
            name: r.string()?,
            msg: r.string()?,
            file: r.string()?,
            function: r.string()?,
            line: r.u32()?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn own_messages_round_trip() {
        let raw = RawBytes { header: Header::new(5, "tracker"), offset: 42, data: vec![1, 2, 3] };
        let mut w = CdrWriter::new();
        raw.encode(&mut w);
        assert_eq!(RawBytes::decode(w.as_bytes()).unwrap(), raw);

        let clock = ClockModel { device: "t".into(), rate: 1.000025, samples: 9, ..Default::default() };
        let mut w = CdrWriter::new();
        clock.encode(&mut w);
        assert_eq!(ClockModel::decode(w.as_bytes()).unwrap(), clock);

        let truth =
            AcquisitionTruth { header: Header::new(9, "glove"), key: 3, acquired_ns: 7, received_ns: 8 };
        let mut w = CdrWriter::new();
        truth.encode(&mut w);
        assert_eq!(AcquisitionTruth::decode(w.as_bytes()).unwrap(), truth);

        let ev = Event { kind: "gap".into(), start_ns: 1, end_ns: 2, ..Default::default() };
        let mut w = CdrWriter::new();
        ev.encode(&mut w);
        assert_eq!(Event::decode(w.as_bytes()).unwrap(), ev);

        let detail = r#"{"label": "grasp onset", "source": "api"}"#.to_string();
        let log = Log::from_event(&Event { kind: "annotation".into(), detail, ..ev.clone() });
        assert_eq!((log.level, log.msg.as_str()), (LOG_INFO, "annotation: grasp onset [api]"));
        let detail = r#"{"cause": "unplug", "detail": "read error"}"#.to_string();
        let gap =
            Log::from_event(&Event { detail, start_ns: 0, end_ns: 1_500_000, device: "glove".into(), ..ev });
        assert_eq!((gap.level, gap.name.as_str()), (LOG_ERROR, "graspdb.glove"));
        assert_eq!(gap.msg, "gap: unplug, 1.5 ms read error");
        let mut w = CdrWriter::new();
        log.encode(&mut w);
        assert_eq!(Log::decode(w.as_bytes()).unwrap(), log);
    }
}
