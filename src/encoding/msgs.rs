//! The messages graspdb writes, as plain structs with CDR encode and decode.

use super::cdr::{CdrError, CdrReader, CdrWriter};

/// `builtin_interfaces/Time` from integer nanoseconds since the Unix epoch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}

impl Time {
    pub fn from_nanos(ns: u64) -> Self {
        let sec = i32::try_from(ns / 1_000_000_000).unwrap_or(i32::MAX);
        Self { sec, nanosec: (ns % 1_000_000_000) as u32 }
    }

    pub fn as_nanos(self) -> u64 {
        u64::try_from(self.sec).unwrap_or(0) * 1_000_000_000 + u64::from(self.nanosec)
    }

    fn encode(self, w: &mut CdrWriter) {
        w.i32(self.sec);
        w.u32(self.nanosec);
    }

    fn decode(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self { sec: r.i32()?, nanosec: r.u32()? })
    }
}

/// `std_msgs/Header`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Header {
    pub stamp: Time,
    pub frame_id: String,
}

impl Header {
    pub fn new(stamp_ns: u64, frame_id: impl Into<String>) -> Self {
        Self { stamp: Time::from_nanos(stamp_ns), frame_id: frame_id.into() }
    }

    fn encode(&self, w: &mut CdrWriter) {
        self.stamp.encode(w);
        w.string(&self.frame_id);
    }

    fn decode(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self { stamp: Time::decode(r)?, frame_id: r.string()? })
    }
}

/// One `geometry_msgs/TransformStamped`: the pose of `child_frame_id` in `header.frame_id`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TransformStamped {
    pub header: Header,
    pub child_frame_id: String,
    pub translation_m: [f64; 3],
    /// x, y, z, w (ROS order).
    pub rotation_xyzw: [f64; 4],
}

/// `tf2_msgs/msg/TFMessage`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TfMessage {
    pub transforms: Vec<TransformStamped>,
}

impl TfMessage {
    pub fn encode(&self, w: &mut CdrWriter) {
        w.sequence_len(self.transforms.len());
        for t in &self.transforms {
            t.header.encode(w);
            w.string(&t.child_frame_id);
            for v in t.translation_m {
                w.f64(v);
            }
            for v in t.rotation_xyzw {
                w.f64(v);
            }
        }
    }

    pub fn decode(bytes: &[u8]) -> Result<Self, CdrError> {
        let mut r = CdrReader::new(bytes)?;
        let n = r.sequence_len()?;
        let mut transforms = Vec::with_capacity(n.min(64));
        for _ in 0..n {
            let header = Header::decode(&mut r)?;
            let child_frame_id = r.string()?;
            let translation_m = [r.f64()?, r.f64()?, r.f64()?];
            let rotation_xyzw = [r.f64()?, r.f64()?, r.f64()?, r.f64()?];
            transforms.push(TransformStamped { header, child_frame_id, translation_m, rotation_xyzw });
        }
        Ok(Self { transforms })
    }
}

/// `graspdb_msgs/msg/RawBytes`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RawBytes {
    pub header: Header,
    pub offset: u64,
    pub data: Vec<u8>,
}

impl RawBytes {
    /// Encodes without owning the data, so the capture path copies the read buffer once.
    pub fn encode_parts(header: &Header, offset: u64, data: &[u8], w: &mut CdrWriter) {
        header.encode(w);
        w.u64(offset);
        w.bytes(data);
    }

    pub fn encode(&self, w: &mut CdrWriter) {
        Self::encode_parts(&self.header, self.offset, &self.data, w);
    }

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
}

impl ClockModel {
    pub fn encode(&self, w: &mut CdrWriter) {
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
    }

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

impl Event {
    pub fn encode(&self, w: &mut CdrWriter) {
        self.header.encode(w);
        w.string(&self.kind);
        w.string(&self.device);
        w.i64(self.start_ns);
        w.i64(self.end_ns);
        w.string(&self.detail);
    }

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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tf_message_round_trips() {
        let msg = TfMessage {
            transforms: vec![TransformStamped {
                header: Header::new(1_700_000_000_123_456_789, "tracker"),
                child_frame_id: "index".into(),
                translation_m: [0.1, -0.2, 0.3],
                rotation_xyzw: [0.0, 0.0, 0.0, 1.0],
            }],
        };
        let mut w = CdrWriter::new();
        msg.encode(&mut w);
        assert_eq!(TfMessage::decode(w.as_bytes()).unwrap(), msg);
        assert_eq!(msg.transforms[0].header.stamp.as_nanos(), 1_700_000_000_123_456_789);
    }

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

        let ev = Event { kind: "gap".into(), start_ns: 1, end_ns: 2, ..Default::default() };
        let mut w = CdrWriter::new();
        ev.encode(&mut w);
        assert_eq!(Event::decode(w.as_bytes()).unwrap(), ev);
    }

    #[test]
    fn truncated_messages_are_errors() {
        let mut w = CdrWriter::new();
        TfMessage { transforms: vec![TransformStamped::default()] }.encode(&mut w);
        let bytes = w.into_bytes();
        for cut in 0..bytes.len() {
            assert!(TfMessage::decode(&bytes[..cut]).is_err(), "cut at {cut}");
        }
    }
}
