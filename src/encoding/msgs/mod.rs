//! The messages graspdb writes, as plain structs with CDR encode and decode, one room per
//! family: `header` (time and header), `tf`, `recording` (raw bytes, clocks, truth, events,
//! log), `camera` (images, calibration, hand truth), `sensors` (the other devices' messages) and
//! `results` (recognition output).
//!
//! Each type implements [`Message`]: its ROS name, its `ros2msg` definition and dependencies,
//! and its CDR body. A new type is its `.msg` (for the project's own), its struct and
//! `Message` impl here, and one line in `encoding::schema`'s list, which makes its
//! [`MessageType`](super::MessageType) and its [`Payload`](super::Payload) variant.

mod camera;
mod header;
mod recording;
mod results;
mod sensors;
mod tf;

pub use camera::{CameraInfo, CompressedImage, HandTruth};
pub use header::{Header, Time};
pub use recording::{AcquisitionTruth, ClockModel, Event, Log, RawBytes, LOG_ERROR, LOG_INFO, LOG_WARN};
pub use results::{GraspPosterior, PostureResult};
pub use sensors::{ForceSample, Gaze, GloveSample, JointState, LslSample};
pub use tf::{TfMessage, TransformStamped};

use super::cdr::{CdrError, CdrReader, CdrWriter};
use super::definitions::Dependencies;

/// One message type graspdb writes: its ROS name, its `ros2msg` schema and its CDR body.
pub trait Message {
    /// The ROS type name, e.g. `graspdb_msgs/msg/HandTruth`.
    const NAME: &'static str;
    /// The root definition (a `.msg` file's text for the project's own types).
    const DEFINITION: &'static str;
    /// Each type the definition uses, as (name, definition), each once.
    const DEPENDENCIES: Dependencies;

    /// Appends the message's CDR body to `w`.
    fn encode(&self, w: &mut CdrWriter);
}

pub(super) fn f64_seq(w: &mut CdrWriter, v: &[f64]) {
    w.sequence_len(v.len());
    for x in v {
        w.f64(*x);
    }
}

pub(super) fn read_f64_seq(r: &mut CdrReader<'_>) -> Result<Vec<f64>, CdrError> {
    let n = r.sequence_len()?;
    (0..n).map(|_| r.f64()).collect()
}

pub(super) fn read_f64_array<const N: usize>(r: &mut CdrReader<'_>) -> Result<[f64; N], CdrError> {
    let mut out = [0.0; N];
    for v in &mut out {
        *v = r.f64()?;
    }
    Ok(out)
}

pub(super) fn read_u8_array<const N: usize>(r: &mut CdrReader<'_>) -> Result<[u8; N], CdrError> {
    let mut out = [0u8; N];
    for v in &mut out {
        *v = r.u8()?;
    }
    Ok(out)
}

pub(super) fn string_seq(w: &mut CdrWriter, v: &[String]) {
    w.sequence_len(v.len());
    for s in v {
        w.string(s);
    }
}

pub(super) fn read_string_seq(r: &mut CdrReader<'_>) -> Result<Vec<String>, CdrError> {
    let n = r.sequence_len()?;
    (0..n).map(|_| r.string()).collect()
}

/// Encodes `msg`, decodes it back equal, and refuses every truncation of its bytes.
#[cfg(test)]
fn assert_round_trip<T: PartialEq + std::fmt::Debug>(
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
