//! A subject's glove range calibration, shared by `graspdb calibrate glove` and
//! `POST /api/v1/calibrations` (`kind: glove_range`): stream a 5DT glove of the config (its
//! emulator when emulated) for a while as the hand opens fully and makes a fist, learn each
//! finger's raw range, and store it as a versioned `glove_range` calibration of the subject,
//! applied to the subject's next sessions.

use std::time::{Duration, Instant};

use firmware_host::glove5dt::calibration::GloveRange;
use firmware_host::glove5dt::codec::Event;
use firmware_host::glove5dt::driver::GloveDriver;
use serde::Serialize;

use crate::capture::glove::{emulator_and_port, FINGERS};
use crate::catalog::kinds::GLOVE_RANGE;
use crate::catalog::{Calibration, Catalog, CatalogError, NewCalibration};
use crate::config::{Config, DeviceKind, GloveConfig};

/// The most samples one calibration keeps (over 20 minutes at the glove's 75 Hz); a longer or
/// faster stream is refused rather than grown without bound.
pub const MAX_SAMPLES: usize = 100_000;

/// One glove calibration.
#[derive(Debug, Clone)]
pub struct GloveRequest {
    /// Subject code (registered if new); the range is stored for this subject.
    pub subject: String,
    /// The glove device of the config (default: the first `glove5dt`).
    pub device: Option<String>,
    /// How long to stream.
    pub duration: Duration,
}

/// Errors of a glove calibration.
#[derive(Debug, thiserror::Error)]
pub enum GloveError {
    #[error("no glove5dt device {0} in the config")]
    NotConfigured(String),
    #[error("{port}: {message}")]
    Device { port: String, message: String },
    #[error("glove calibration failed, nothing stored: {0}")]
    NoRange(String),
    #[error(transparent)]
    Catalog(#[from] CatalogError),
}

/// The ranges learned from one stream, before they are stored.
#[derive(Debug, Clone, Serialize)]
pub struct GloveRecording {
    pub device: String,
    pub port: String,
    pub samples: usize,
    pub duration_secs: f64,
    pub min: [u8; 5],
    pub max: [u8; 5],
}

/// A stored glove calibration.
#[derive(Debug, Clone, Serialize)]
pub struct GloveCalibration {
    pub recording: GloveRecording,
    pub stored: Calibration,
}

/// The glove device `name` of the config (default: the first `glove5dt`).
pub fn glove_device<'a>(
    config: &'a Config,
    name: Option<&str>,
) -> Result<(&'a str, &'a GloveConfig), GloveError> {
    config
        .devices
        .iter()
        .find_map(|d| match &d.kind {
            DeviceKind::Glove5dt(g) if name.is_none_or(|n| n == d.name) => Some((d.name.as_str(), g)),
            _ => None,
        })
        .ok_or_else(|| GloveError::NotConfigured(name.unwrap_or("").to_string()))
}

/// Streams the glove `device` for `duration` and learns its range; `on_streaming` is called
/// once the glove streams (the moment to ask for the hand movements).
pub fn record_glove_range(
    config: &Config,
    device: Option<&str>,
    duration: Duration,
    on_streaming: impl FnOnce(&str),
) -> Result<GloveRecording, GloveError> {
    let (name, cfg) = glove_device(config, device)?;
    let motion = firmware_host::motion::MotionConfig::default();
    let (_emulator, port) = emulator_and_port(name, cfg, &motion, None, None)
        .map_err(|e| GloveError::Device { port: name.to_string(), message: e.to_string() })?;
    let fingers = stream_fingers(&port, cfg.baud, duration, || on_streaming(name))?;
    let samples = fingers.len();
    let range = GloveRange::learn(fingers).map_err(|e| GloveError::NoRange(e.to_string()))?;
    Ok(GloveRecording {
        device: name.to_string(),
        port,
        samples,
        duration_secs: duration.as_secs_f64(),
        min: range.min,
        max: range.max,
    })
}

/// The one place the glove driver is used: open, configure, stream for `duration`, stop.
fn stream_fingers(
    port: &str,
    baud: u32,
    duration: Duration,
    on_streaming: impl FnOnce(),
) -> Result<Vec<[u8; 5]>, GloveError> {
    let device = |what: &str| {
        let what = what.to_string();
        move |e: firmware_host::glove5dt::driver::GloveDriverError| GloveError::Device {
            port: port.to_string(),
            message: if what.is_empty() { e.to_string() } else { format!("{what}: {e}") },
        }
    };
    let mut driver = GloveDriver::open(port, baud).map_err(device(""))?;
    driver.configure().map_err(device("info block"))?;
    driver.start().map_err(device("start streaming"))?;
    on_streaming();
    let deadline = Instant::now() + duration;
    let mut fingers = Vec::new();
    let mut events = Vec::new();
    while Instant::now() < deadline {
        events.clear();
        driver.read_events(&mut events).map_err(|e| device("read")(e.into()))?;
        fingers.extend(events.iter().filter_map(|e| match e {
            Event::Sample(s) => Some(s.fingers),
            _ => None,
        }));
        if fingers.len() > MAX_SAMPLES {
            return Err(GloveError::Device {
                port: port.to_string(),
                message: format!("more than {MAX_SAMPLES} samples; record a shorter range"),
            });
        }
    }
    if let Err(e) = driver.stop() {
        tracing::warn!("stopping the glove stream: {e}");
    }
    Ok(fingers)
}

/// Stores a learned range as the subject's `glove_range` calibration of the device (the
/// subject is registered if new).
pub fn store_glove_range(
    catalog: &mut Catalog,
    subject: &str,
    r: &GloveRecording,
) -> Result<Calibration, CatalogError> {
    let subject = catalog.ensure_subject(subject)?;
    let params = serde_json::json!({ "min": r.min, "max": r.max, "fingers": FINGERS });
    let inputs =
        serde_json::json!({ "samples": r.samples, "duration_secs": r.duration_secs, "port": r.port });
    let span: Vec<u8> = r.max.iter().zip(r.min).map(|(a, b)| a.saturating_sub(b)).collect();
    let quality = serde_json::json!({ "span": span });
    catalog.add_calibration(&NewCalibration {
        kind: GLOVE_RANGE,
        device: &r.device,
        subject_id: Some(subject.id),
        params: &params,
        inputs: &inputs,
        quality: &quality,
    })
}

/// Records and stores: the whole calibration as `graspdb calibrate glove` runs it.
pub fn calibrate_glove(
    config: &Config,
    catalog: &mut Catalog,
    req: &GloveRequest,
    on_streaming: impl FnOnce(&str),
) -> Result<GloveCalibration, GloveError> {
    let recording = record_glove_range(config, req.device.as_deref(), req.duration, on_streaming)?;
    let stored = store_glove_range(catalog, &req.subject, &recording)?;
    Ok(GloveCalibration { recording, stored })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_emulated_glove_gives_a_stored_range() {
        let dir = tempfile::tempdir().unwrap();
        let config = Config::embedded().unwrap();
        assert!(matches!(glove_device(&config, Some("liberty")), Err(GloveError::NotConfigured(_))));
        let mut catalog = Catalog::open(&dir.path().join("graspdb.sqlite")).unwrap();
        let req = GloveRequest { subject: "s07".into(), device: None, duration: Duration::from_secs(5) };
        let mut told = None;
        let c = calibrate_glove(&config, &mut catalog, &req, |d| told = Some(d.to_string())).unwrap();
        assert_eq!(told.as_deref(), Some("glove"));
        assert_eq!((c.stored.kind.as_str(), c.stored.device.as_str()), (GLOVE_RANGE, "glove"));
        assert_eq!(c.stored.subject.as_deref(), Some("s07"));
        assert!(c.recording.samples > 100, "{} samples", c.recording.samples);
        for f in 0..5 {
            assert!(c.recording.max[f] > c.recording.min[f], "{:?}", c.recording);
        }
        assert_eq!(c.stored.params["min"], serde_json::json!(c.recording.min));
        assert_eq!(c.stored.params["max"], serde_json::json!(c.recording.max));
    }
}
