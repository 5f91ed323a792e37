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
    pub uncertainty_ns: f64,
    pub min_latency_ns: f64,
    pub latency_model: String,
    pub stamps: u64,
    pub bounded: u64,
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
        w.f64(self.uncertainty_ns);
        w.f64(self.min_latency_ns);
        w.string(&self.latency_model);
        w.u64(self.stamps);
        w.u64(self.bounded);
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

impl AcquisitionTruth {
    pub fn encode(&self, w: &mut CdrWriter) {
        self.header.encode(w);
        w.u64(self.key);
        w.i64(self.acquired_ns);
        w.i64(self.received_ns);
    }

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

/// `graspdb_msgs/msg/HandTruth`: what an emulated camera drew of the hand in one image.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct HandTruth {
    pub header: Header,
    pub in_view: bool,
    pub open: bool,
    pub flexion: [f32; 5],
    pub flexed: [bool; 5],
    pub approach: String,
    pub bbox_x: u32,
    pub bbox_y: u32,
    pub bbox_width: u32,
    pub bbox_height: u32,
}

impl HandTruth {
    pub fn encode(&self, w: &mut CdrWriter) {
        self.header.encode(w);
        w.u8(u8::from(self.in_view));
        w.u8(u8::from(self.open));
        for &f in &self.flexion {
            w.f32(f);
        }
        for &f in &self.flexed {
            w.u8(u8::from(f));
        }
        w.string(&self.approach);
        w.u32(self.bbox_x);
        w.u32(self.bbox_y);
        w.u32(self.bbox_width);
        w.u32(self.bbox_height);
    }

    pub fn decode(bytes: &[u8]) -> Result<Self, CdrError> {
        let mut r = CdrReader::new(bytes)?;
        let header = Header::decode(&mut r)?;
        let in_view = r.u8()? != 0;
        let open = r.u8()? != 0;
        let mut flexion = [0f32; 5];
        for f in &mut flexion {
            *f = r.f32()?;
        }
        let mut flexed = [false; 5];
        for f in &mut flexed {
            *f = r.u8()? != 0;
        }
        Ok(Self {
            header,
            in_view,
            open,
            flexion,
            flexed,
            approach: r.string()?,
            bbox_x: r.u32()?,
            bbox_y: r.u32()?,
            bbox_width: r.u32()?,
            bbox_height: r.u32()?,
        })
    }

    /// The bounds `[x0, y0, x1, y1]` (inclusive) when the hand is in view.
    pub fn bbox(&self) -> Option<[u32; 4]> {
        (self.in_view && self.bbox_width > 0 && self.bbox_height > 0).then(|| {
            [self.bbox_x, self.bbox_y, self.bbox_x + self.bbox_width - 1, self.bbox_y + self.bbox_height - 1]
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

    pub fn encode(&self, w: &mut CdrWriter) {
        self.stamp.encode(w);
        w.u8(self.level);
        w.string(&self.name);
        w.string(&self.msg);
        w.string(&self.file);
        w.string(&self.function);
        w.u32(self.line);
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

fn f64_seq(w: &mut CdrWriter, v: &[f64]) {
    w.sequence_len(v.len());
    for x in v {
        w.f64(*x);
    }
}

fn read_f64_seq(r: &mut CdrReader<'_>) -> Result<Vec<f64>, CdrError> {
    let n = r.sequence_len()?;
    (0..n).map(|_| r.f64()).collect()
}

fn read_f64_array<const N: usize>(r: &mut CdrReader<'_>) -> Result<[f64; N], CdrError> {
    let mut out = [0.0; N];
    for v in &mut out {
        *v = r.f64()?;
    }
    Ok(out)
}

fn read_u8_array<const N: usize>(r: &mut CdrReader<'_>) -> Result<[u8; N], CdrError> {
    let mut out = [0u8; N];
    for v in &mut out {
        *v = r.u8()?;
    }
    Ok(out)
}

fn string_seq(w: &mut CdrWriter, v: &[String]) {
    w.sequence_len(v.len());
    for s in v {
        w.string(s);
    }
}

fn read_string_seq(r: &mut CdrReader<'_>) -> Result<Vec<String>, CdrError> {
    let n = r.sequence_len()?;
    (0..n).map(|_| r.string()).collect()
}

/// `sensor_msgs/msg/JointState`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct JointState {
    pub header: Header,
    pub name: Vec<String>,
    pub position: Vec<f64>,
    pub velocity: Vec<f64>,
    pub effort: Vec<f64>,
}

impl JointState {
    pub fn encode(&self, w: &mut CdrWriter) {
        self.header.encode(w);
        string_seq(w, &self.name);
        f64_seq(w, &self.position);
        f64_seq(w, &self.velocity);
        f64_seq(w, &self.effort);
    }

    pub fn decode(bytes: &[u8]) -> Result<Self, CdrError> {
        let mut r = CdrReader::new(bytes)?;
        Ok(Self {
            header: Header::decode(&mut r)?,
            name: read_string_seq(&mut r)?,
            position: read_f64_seq(&mut r)?,
            velocity: read_f64_seq(&mut r)?,
            effort: read_f64_seq(&mut r)?,
        })
    }
}

/// `sensor_msgs/msg/CompressedImage`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CompressedImage {
    pub header: Header,
    /// "jpeg".
    pub format: String,
    pub data: Vec<u8>,
}

impl CompressedImage {
    pub fn encode(&self, w: &mut CdrWriter) {
        self.header.encode(w);
        w.string(&self.format);
        w.bytes(&self.data);
    }

    pub fn decode(bytes: &[u8]) -> Result<Self, CdrError> {
        let mut r = CdrReader::new(bytes)?;
        Ok(Self { header: Header::decode(&mut r)?, format: r.string()?, data: r.bytes()?.to_vec() })
    }
}

/// `sensor_msgs/msg/CameraInfo` (plumb-bob model; ROI unused): a header and the calibration
/// fields.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CameraInfo {
    pub header: Header,
    pub calibration: firmware_host::camera::CameraInfo,
}

impl CameraInfo {
    pub fn encode(&self, w: &mut CdrWriter) {
        self.header.encode(w);
        let c = &self.calibration;
        w.u32(c.height);
        w.u32(c.width);
        w.string(&c.distortion_model);
        f64_seq(w, &c.d);
        for v in c.k.iter().chain(&c.r).chain(&c.p) {
            w.f64(*v);
        }
        w.u32(0); // binning_x
        w.u32(0); // binning_y
        for _ in 0..4 {
            w.u32(0); // roi x_offset, y_offset, height, width
        }
        w.u8(0); // roi do_rectify
    }

    pub fn decode(bytes: &[u8]) -> Result<Self, CdrError> {
        let mut r = CdrReader::new(bytes)?;
        let header = Header::decode(&mut r)?;
        let (height, width) = (r.u32()?, r.u32()?);
        let calibration = firmware_host::camera::CameraInfo {
            width,
            height,
            distortion_model: r.string()?,
            d: read_f64_seq(&mut r)?,
            k: read_f64_array(&mut r)?,
            r: read_f64_array(&mut r)?,
            p: read_f64_array(&mut r)?,
        };
        let info = Self { header, calibration };
        // binning x/y and the ROI are written as zeros and not kept, but must be present.
        for _ in 0..6 {
            r.u32()?;
        }
        r.u8()?;
        Ok(info)
    }
}

/// `graspdb_msgs/msg/GloveSample`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct GloveSample {
    pub header: Header,
    pub sample_index: u64,
    pub raw: [u8; 5],
    pub flexure: [f64; 5],
    pub calibrated: bool,
    pub range_min: [u8; 5],
    pub range_max: [u8; 5],
    pub pitch_deg: f64,
    pub roll_deg: f64,
    pub has_tilt: bool,
}

impl GloveSample {
    pub fn encode(&self, w: &mut CdrWriter) {
        self.header.encode(w);
        w.u64(self.sample_index);
        self.raw.iter().for_each(|v| w.u8(*v));
        self.flexure.iter().for_each(|v| w.f64(*v));
        w.u8(u8::from(self.calibrated));
        self.range_min.iter().for_each(|v| w.u8(*v));
        self.range_max.iter().for_each(|v| w.u8(*v));
        w.f64(self.pitch_deg);
        w.f64(self.roll_deg);
        w.u8(u8::from(self.has_tilt));
    }

    pub fn decode(bytes: &[u8]) -> Result<Self, CdrError> {
        let mut r = CdrReader::new(bytes)?;
        Ok(Self {
            header: Header::decode(&mut r)?,
            sample_index: r.u64()?,
            raw: read_u8_array(&mut r)?,
            flexure: read_f64_array(&mut r)?,
            calibrated: r.u8()? != 0,
            range_min: read_u8_array(&mut r)?,
            range_max: read_u8_array(&mut r)?,
            pitch_deg: r.f64()?,
            roll_deg: r.f64()?,
            has_tilt: r.u8()? != 0,
        })
    }
}

/// `graspdb_msgs/msg/ForceSample`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ForceSample {
    pub header: Header,
    pub sample_index: u64,
    pub channels: Vec<String>,
    pub counts: Vec<u16>,
    pub force_n: Vec<f64>,
}

impl ForceSample {
    pub fn encode(&self, w: &mut CdrWriter) {
        self.header.encode(w);
        w.u64(self.sample_index);
        string_seq(w, &self.channels);
        w.sequence_len(self.counts.len());
        for c in &self.counts {
            w.u16(*c);
        }
        f64_seq(w, &self.force_n);
    }

    pub fn decode(bytes: &[u8]) -> Result<Self, CdrError> {
        let mut r = CdrReader::new(bytes)?;
        let header = Header::decode(&mut r)?;
        let sample_index = r.u64()?;
        let channels = read_string_seq(&mut r)?;
        let n = r.sequence_len()?;
        let counts = (0..n).map(|_| r.u16()).collect::<Result<Vec<_>, _>>()?;
        Ok(Self { header, sample_index, channels, counts, force_n: read_f64_seq(&mut r)? })
    }
}

/// `graspdb_msgs/msg/Gaze`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Gaze {
    pub header: Header,
    pub device_time_us: u64,
    pub gaze_index: u64,
    pub x: f64,
    pub y: f64,
    pub valid: bool,
    pub status: i32,
}

impl Gaze {
    pub fn encode(&self, w: &mut CdrWriter) {
        self.header.encode(w);
        w.u64(self.device_time_us);
        w.u64(self.gaze_index);
        w.f64(self.x);
        w.f64(self.y);
        w.u8(u8::from(self.valid));
        w.i32(self.status);
    }

    pub fn decode(bytes: &[u8]) -> Result<Self, CdrError> {
        let mut r = CdrReader::new(bytes)?;
        Ok(Self {
            header: Header::decode(&mut r)?,
            device_time_us: r.u64()?,
            gaze_index: r.u64()?,
            x: r.f64()?,
            y: r.f64()?,
            valid: r.u8()? != 0,
            status: r.i32()?,
        })
    }
}

/// `graspdb_msgs/msg/LslSample`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LslSample {
    pub header: Header,
    pub lsl_timestamp: f64,
    pub time_correction: f64,
    pub sample_index: u64,
    pub values: Vec<f64>,
}

impl LslSample {
    pub fn encode(&self, w: &mut CdrWriter) {
        self.header.encode(w);
        w.f64(self.lsl_timestamp);
        w.f64(self.time_correction);
        w.u64(self.sample_index);
        w.sequence_len(self.values.len());
        for &v in &self.values {
            w.f64(v);
        }
    }

    pub fn decode(bytes: &[u8]) -> Result<Self, CdrError> {
        let mut r = CdrReader::new(bytes)?;
        let header = Header::decode(&mut r)?;
        let lsl_timestamp = r.f64()?;
        let time_correction = r.f64()?;
        let sample_index = r.u64()?;
        let n = r.sequence_len()?;
        let mut values = Vec::with_capacity(n.min(4096));
        for _ in 0..n {
            values.push(r.f64()?);
        }
        Ok(Self { header, lsl_timestamp, time_correction, sample_index, values })
    }
}

#[cfg(test)]
mod sensor_tests {
    use super::*;

    fn round_trip<T: PartialEq + std::fmt::Debug>(
        msg: &T,
        enc: impl Fn(&T, &mut CdrWriter),
        dec: impl Fn(&[u8]) -> Result<T, CdrError>,
    ) {
        let mut w = CdrWriter::new();
        enc(msg, &mut w);
        let bytes = w.into_bytes();
        assert_eq!(&dec(&bytes).unwrap(), msg);
        for cut in 0..bytes.len() {
            assert!(dec(&bytes[..cut]).is_err(), "cut at {cut}");
        }
    }

    #[test]
    fn sensor_messages_round_trip_and_reject_truncation() {
        let h = Header::new(1_797_120_000_000_000_001, "dev");
        round_trip(
            &HandTruth {
                header: h.clone(),
                in_view: true,
                open: false,
                flexion: [0.8, 1.0, 0.9, 0.95, 0.7],
                flexed: [true, true, true, true, true],
                approach: "side".into(),
                bbox_x: 100,
                bbox_y: 120,
                bbox_width: 90,
                bbox_height: 60,
            },
            HandTruth::encode,
            HandTruth::decode,
        );
        round_trip(
            &JointState {
                header: h.clone(),
                name: vec!["thumb".into()],
                position: vec![0.5],
                ..Default::default()
            },
            JointState::encode,
            JointState::decode,
        );
        round_trip(
            &CompressedImage { header: h.clone(), format: "jpeg".into(), data: vec![0xff, 0xd8, 1] },
            CompressedImage::encode,
            CompressedImage::decode,
        );
        round_trip(
            &CameraInfo {
                header: h.clone(),
                calibration: firmware_host::camera::CameraInfo {
                    height: 480,
                    width: 640,
                    distortion_model: "plumb_bob".into(),
                    d: vec![0.0; 5],
                    k: [700.0, 0.0, 320.0, 0.0, 700.0, 240.0, 0.0, 0.0, 1.0],
                    r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
                    p: [700.0, 0.0, 320.0, -63.0, 0.0, 700.0, 240.0, 0.0, 0.0, 0.0, 1.0, 0.0],
                },
            },
            CameraInfo::encode,
            CameraInfo::decode,
        );
        round_trip(
            &GloveSample {
                header: h.clone(),
                raw: [1, 2, 3, 4, 255],
                calibrated: true,
                ..Default::default()
            },
            GloveSample::encode,
            GloveSample::decode,
        );
        round_trip(
            &ForceSample {
                header: h.clone(),
                channels: vec!["a".into()],
                counts: vec![1023],
                force_n: vec![1.5],
                ..Default::default()
            },
            ForceSample::encode,
            ForceSample::decode,
        );
        round_trip(
            &LslSample {
                header: h.clone(),
                lsl_timestamp: 12.5,
                time_correction: -0.25,
                sample_index: 3,
                values: vec![1.0, -2.5],
            },
            LslSample::encode,
            LslSample::decode,
        );
        round_trip(
            &Gaze { header: h, x: 0.25, valid: true, status: 0, ..Default::default() },
            Gaze::encode,
            Gaze::decode,
        );
    }
}

/// `graspdb_msgs/msg/GraspPosterior`: the live grasp posterior after one part of a reach.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct GraspPosterior {
    pub header: Header,
    pub trial: u32,
    pub part: u32,
    pub classes: Vec<String>,
    pub posterior: Vec<f64>,
    /// Empty while undecided.
    pub decision: String,
    /// -1 while undecided.
    pub decision_part: i32,
}

impl GraspPosterior {
    pub fn encode(&self, w: &mut CdrWriter) {
        self.header.encode(w);
        w.u32(self.trial);
        w.u32(self.part);
        string_seq(w, &self.classes);
        f64_seq(w, &self.posterior);
        w.string(&self.decision);
        w.i32(self.decision_part);
    }

    pub fn decode(bytes: &[u8]) -> Result<Self, CdrError> {
        let mut r = CdrReader::new(bytes)?;
        Ok(Self {
            header: Header::decode(&mut r)?,
            trial: r.u32()?,
            part: r.u32()?,
            classes: read_string_seq(&mut r)?,
            posterior: read_f64_seq(&mut r)?,
            decision: r.string()?,
            decision_part: r.i32()?,
        })
    }
}

#[cfg(test)]
mod grasp_posterior_tests {
    use super::*;

    #[test]
    fn grasp_posterior_round_trips_and_rejects_truncation() {
        let m = GraspPosterior {
            header: Header::new(1_797_120_000_000_000_001, "tracker"),
            trial: 2,
            part: 3,
            classes: vec!["side".into(), "top".into()],
            posterior: vec![0.25, 0.75],
            decision: "top".into(),
            decision_part: 3,
        };
        let mut w = CdrWriter::new();
        m.encode(&mut w);
        let bytes = w.into_bytes();
        assert_eq!(GraspPosterior::decode(&bytes).ok(), Some(m));
        for cut in 0..bytes.len() {
            assert!(GraspPosterior::decode(&bytes[..cut]).is_err(), "cut at {cut}");
        }
    }
}

/// `graspdb_msgs/msg/PostureResult`: the hand posture of one camera frame (derived channel).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PostureResult {
    /// Stamp and frame id of the classified frame.
    pub header: Header,
    pub source_topic: String,
    pub source_sequence: u32,
    pub ok: bool,
    /// Empty when not ok.
    pub class_name: String,
    pub probability: f64,
    /// NaN when not ok.
    pub orientation_deg: f64,
    pub classes: Vec<String>,
    /// Empty when not ok.
    pub probabilities: Vec<f64>,
    /// Empty when ok.
    pub error: String,
}

impl PostureResult {
    pub fn encode(&self, w: &mut CdrWriter) {
        self.header.encode(w);
        w.string(&self.source_topic);
        w.u32(self.source_sequence);
        w.u8(u8::from(self.ok));
        w.string(&self.class_name);
        w.f64(self.probability);
        w.f64(self.orientation_deg);
        string_seq(w, &self.classes);
        f64_seq(w, &self.probabilities);
        w.string(&self.error);
    }

    pub fn decode(bytes: &[u8]) -> Result<Self, CdrError> {
        let mut r = CdrReader::new(bytes)?;
        Ok(Self {
            header: Header::decode(&mut r)?,
            source_topic: r.string()?,
            source_sequence: r.u32()?,
            ok: r.u8()? != 0,
            class_name: r.string()?,
            probability: r.f64()?,
            orientation_deg: r.f64()?,
            classes: read_string_seq(&mut r)?,
            probabilities: read_f64_seq(&mut r)?,
            error: r.string()?,
        })
    }
}

#[cfg(test)]
mod posture_result_tests {
    use super::*;

    #[test]
    fn posture_result_round_trips_and_rejects_truncation() {
        let m = PostureResult {
            header: Header::new(1_797_120_000_000_000_123, "camera_left"),
            source_topic: "/camera_left/image".into(),
            source_sequence: 42,
            ok: true,
            class_name: "fist".into(),
            probability: 0.8,
            orientation_deg: 93.5,
            classes: vec!["fist".into(), "five".into()],
            probabilities: vec![0.8, 0.2],
            error: String::new(),
        };
        let mut w = CdrWriter::new();
        m.encode(&mut w);
        let bytes = w.into_bytes();
        assert_eq!(PostureResult::decode(&bytes).ok(), Some(m));
        for cut in 0..bytes.len() {
            assert!(PostureResult::decode(&bytes[..cut]).is_err(), "cut at {cut}");
        }
    }
}
