//! Recognition results written beside the sensors: the live grasp posterior and the posture of
//! a camera frame.

use super::{f64_seq, read_f64_seq, read_string_seq, string_seq, Header, Message};
use crate::encoding::cdr::{CdrError, CdrReader, CdrWriter};
use crate::encoding::definitions::{Dependencies, HEADER_DEPENDENCIES};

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

impl Message for GraspPosterior {
    const NAME: &'static str = "graspdb_msgs/msg/GraspPosterior";
    const DEFINITION: &'static str = include_str!("../../../schema/graspdb_msgs/msg/GraspPosterior.msg");
    const DEPENDENCIES: Dependencies = HEADER_DEPENDENCIES;

    fn encode(&self, w: &mut CdrWriter) {
        self.header.encode(w);
        w.u32(self.trial);
        w.u32(self.part);
        string_seq(w, &self.classes);
        f64_seq(w, &self.posterior);
        w.string(&self.decision);
        w.i32(self.decision_part);
    }
}

impl GraspPosterior {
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

impl Message for PostureResult {
    const NAME: &'static str = "graspdb_msgs/msg/PostureResult";
    const DEFINITION: &'static str = include_str!("../../../schema/graspdb_msgs/msg/PostureResult.msg");
    const DEPENDENCIES: Dependencies = HEADER_DEPENDENCIES;

    fn encode(&self, w: &mut CdrWriter) {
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
}

impl PostureResult {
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
mod tests {
    use super::super::assert_round_trip as round_trip;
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
        round_trip(&m, GraspPosterior::encode, GraspPosterior::decode);
    }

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
        round_trip(&m, PostureResult::encode, PostureResult::decode);
    }
}
