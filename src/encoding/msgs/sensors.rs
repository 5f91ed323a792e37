//! The devices' messages beside the cameras': joint states, the glove, the force board, gaze
//! and LSL samples.

use super::{
    f64_seq, read_f64_array, read_f64_seq, read_string_seq, read_u8_array, string_seq, Header, Message,
};
use crate::encoding::cdr::{CdrError, CdrReader, CdrWriter};
use crate::encoding::definitions::{Dependencies, HEADER_DEPENDENCIES, JOINT_STATE};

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
mod tests {
    use super::super::assert_round_trip as round_trip;
    use super::*;

    #[test]
    fn sensor_messages_round_trip_and_reject_truncation() {
        let h = Header::new(1_797_120_000_000_000_001, "dev");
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
