//! `tf2_msgs/msg/TFMessage`: the tracker's poses on `/tf`.

use super::{Header, Message};
use crate::encoding::cdr::{CdrError, CdrReader, CdrWriter};
use crate::encoding::definitions::{Dependencies, TF_DEPENDENCIES, TF_MESSAGE};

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

impl Message for TfMessage {
    const NAME: &'static str = "tf2_msgs/msg/TFMessage";
    const DEFINITION: &'static str = TF_MESSAGE;
    const DEPENDENCIES: Dependencies = TF_DEPENDENCIES;

    fn encode(&self, w: &mut CdrWriter) {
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
}

impl TfMessage {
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
    fn truncated_messages_are_errors() {
        let mut w = CdrWriter::new();
        TfMessage { transforms: vec![TransformStamped::default()] }.encode(&mut w);
        let bytes = w.into_bytes();
        for cut in 0..bytes.len() {
            assert!(TfMessage::decode(&bytes[..cut]).is_err(), "cut at {cut}");
        }
    }
}
