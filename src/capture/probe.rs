//! `devices probe`: every configured device opened as a session would open it, asked who it
//! is, and closed again.

use serde::Serialize;

use super::scene::scene_motion;
use super::{liberty, start::open_device, SessionRequest, SessionSetup};
use crate::config::Config;

/// What `devices probe` found for one configured device.
#[derive(Debug, Clone, Serialize)]
pub struct ProbeResult {
    pub device: String,
    pub kind: String,
    pub ok: bool,
    pub model: String,
    pub serial: String,
    pub info: serde_json::Value,
    pub error: Option<String>,
}

/// Opens every configured device as a session would (emulators included), reports what
/// each said about itself, and closes them again. Nothing is recorded.
pub fn probe(config: &Config) -> Vec<ProbeResult> {
    let request = SessionRequest { scenario: "probe".into(), subject: "probe".into(), ..Default::default() };
    let setup = match scene_motion(config, &request) {
        Ok(motion) => SessionSetup {
            motion,
            scene_start: std::time::Instant::now(),
            calibrations: Vec::new(),
            trackers: liberty::tracker_names(config),
            ..SessionSetup::empty()
        },
        Err(_) => SessionSetup::empty(),
    };
    config
        .devices
        .iter()
        .map(|d| match open_device(d, &setup) {
            Ok(dev) => ProbeResult {
                device: d.name.clone(),
                kind: dev.kind.to_string(),
                ok: true,
                model: dev.model.clone(),
                serial: dev.serial.clone(),
                info: dev.info.clone(),
                error: None,
            },
            Err(e) => ProbeResult {
                device: d.name.clone(),
                kind: d.kind.name().to_string(),
                ok: false,
                model: String::new(),
                serial: String::new(),
                info: serde_json::Value::Null,
                error: Some(e.to_string()),
            },
        })
        .collect()
}
