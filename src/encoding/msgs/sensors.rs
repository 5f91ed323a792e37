//! The devices' messages: joint states, camera images and their calibration, the glove, the
//! force board, gaze, LSL samples, and the emulated cameras' hand truth.

use super::{
    f64_seq, read_f64_array, read_f64_seq, read_string_seq, read_u8_array, string_seq, Header, Message,
};
use crate::encoding::cdr::{CdrError, CdrReader, CdrWriter};
use crate::encoding::schema::{
    Dependencies, CAMERA_INFO, CAMERA_INFO_DEPENDENCIES, COMPRESSED_IMAGE, HEADER_DEPENDENCIES, JOINT_STATE,
};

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

impl Message for HandTruth {
    const NAME: &'static str = "graspdb_msgs/msg/HandTruth";
    const DEFINITION: &'static str = include_str!("../../../schema/graspdb_msgs/msg/HandTruth.msg");
    const DEPENDENCIES: Dependencies = HEADER_DEPENDENCIES;

    fn encode(&self, w: &mut CdrWriter) {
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
}

impl HandTruth {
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

/// `sensor_msgs/msg/JointState`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct JointState {
    pub header: Header,
    pub name: Vec<String>,
    pub position: Vec<f64>,
    pub velocity: Vec<f64>,
    pub effort: Vec<f64>,
}

impl Message for JointState {
    const NAME: &'static str = "sensor_msgs/msg/JointState";
    const DEFINITION: &'static str = JOINT_STATE;
    const DEPENDENCIES: Dependencies = HEADER_DEPENDENCIES;

    fn encode(&self, w: &mut CdrWriter) {
        self.header.encode(w);
        string_seq(w, &self.name);
        f64_seq(w, &self.position);
        f64_seq(w, &self.velocity);
        f64_seq(w, &self.effort);
    }
}

impl JointState {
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

impl Message for CompressedImage {
    const NAME: &'static str = "sensor_msgs/msg/CompressedImage";
    const DEFINITION: &'static str = COMPRESSED_IMAGE;
    const DEPENDENCIES: Dependencies = HEADER_DEPENDENCIES;

    fn encode(&self, w: &mut CdrWriter) {
        self.header.encode(w);
        w.string(&self.format);
        w.bytes(&self.data);
    }
}

impl CompressedImage {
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

impl Message for CameraInfo {
    const NAME: &'static str = "sensor_msgs/msg/CameraInfo";
    const DEFINITION: &'static str = CAMERA_INFO;
    const DEPENDENCIES: Dependencies = CAMERA_INFO_DEPENDENCIES;

    fn encode(&self, w: &mut CdrWriter) {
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
}

impl CameraInfo {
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

impl Message for GloveSample {
    const NAME: &'static str = "graspdb_msgs/msg/GloveSample";
    const DEFINITION: &'static str = include_str!("../../../schema/graspdb_msgs/msg/GloveSample.msg");
    const DEPENDENCIES: Dependencies = HEADER_DEPENDENCIES;

    fn encode(&self, w: &mut CdrWriter) {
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
}

impl GloveSample {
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

impl Message for ForceSample {
    const NAME: &'static str = "graspdb_msgs/msg/ForceSample";
    const DEFINITION: &'static str = include_str!("../../../schema/graspdb_msgs/msg/ForceSample.msg");
    const DEPENDENCIES: Dependencies = HEADER_DEPENDENCIES;

    fn encode(&self, w: &mut CdrWriter) {
        self.header.encode(w);
        w.u64(self.sample_index);
        string_seq(w, &self.channels);
        w.sequence_len(self.counts.len());
        for c in &self.counts {
            w.u16(*c);
        }
        f64_seq(w, &self.force_n);
    }
}

impl ForceSample {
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

impl Message for Gaze {
    const NAME: &'static str = "graspdb_msgs/msg/Gaze";
    const DEFINITION: &'static str = include_str!("../../../schema/graspdb_msgs/msg/Gaze.msg");
    const DEPENDENCIES: Dependencies = HEADER_DEPENDENCIES;

    fn encode(&self, w: &mut CdrWriter) {
        self.header.encode(w);
        w.u64(self.device_time_us);
        w.u64(self.gaze_index);
        w.f64(self.x);
        w.f64(self.y);
        w.u8(u8::from(self.valid));
        w.i32(self.status);
    }
}

impl Gaze {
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

impl Message for LslSample {
    const NAME: &'static str = "graspdb_msgs/msg/LslSample";
    const DEFINITION: &'static str = include_str!("../../../schema/graspdb_msgs/msg/LslSample.msg");
    const DEPENDENCIES: Dependencies = HEADER_DEPENDENCIES;

    fn encode(&self, w: &mut CdrWriter) {
        self.header.encode(w);
        w.f64(self.lsl_timestamp);
        w.f64(self.time_correction);
        w.u64(self.sample_index);
        w.sequence_len(self.values.len());
        for &v in &self.values {
            w.f64(v);
        }
    }
}

impl LslSample {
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
