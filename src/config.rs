//! TOML configuration, and the embedded default that runs with emulated devices.

use std::path::{Path, PathBuf};

use serde::Deserialize;

/// The embedded default configuration (emulated devices only).
pub const DEFAULT_CONFIG: &str = include_str!("default_config.toml");

/// Errors loading a configuration.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read config {path}: {source}")]
    Read { path: PathBuf, source: std::io::Error },
    #[error("invalid config {origin}: {message}")]
    Parse { origin: String, message: String },
    #[error("invalid config {origin}: {message}")]
    Invalid { origin: String, message: String },
}

/// The whole configuration.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    #[serde(default)]
    pub recorder: RecorderConfig,
    #[serde(default)]
    pub scene: SceneConfig,
    #[serde(default)]
    pub devices: Vec<DeviceConfig>,
}

/// The emulated scene every emulated device observes: one seeded reach-to-grasp motion,
/// so the tracker, glove, force board, eye tracker and cameras agree with each other.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SceneConfig {
    /// Seed of the motion model; the session's subject code is mixed in, so subjects differ.
    pub seed: u64,
}

impl Default for SceneConfig {
    fn default() -> Self {
        Self { seed: 1 }
    }
}

/// Session writer settings.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecorderConfig {
    /// Capacity of the bounded channel between device threads and the writer, in samples.
    pub queue_capacity: usize,
    /// MCAP flush + fsync interval; at most this much data is lost on a crash.
    pub flush_interval_ms: u64,
    /// Interval of counter checkpoints to the catalog.
    pub checkpoint_interval_ms: u64,
}

impl Default for RecorderConfig {
    fn default() -> Self {
        Self { queue_capacity: 8192, flush_interval_ms: 1000, checkpoint_interval_ms: 1000 }
    }
}

/// One device. (Unknown keys are refused by the kind's own struct: serde's
/// `deny_unknown_fields` does not combine with `flatten` here.)
#[derive(Debug, Clone, Deserialize)]
pub struct DeviceConfig {
    /// Unique name, used in topics (`/<name>/tf`) and the catalog.
    pub name: String,
    #[serde(flatten)]
    pub kind: DeviceKind,
}

/// The device kinds graspdb knows.
#[derive(Debug, Clone, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum DeviceKind {
    Liberty(LibertyConfig),
}

/// A Polhemus Liberty (or Patriot/Latus, same protocol).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LibertyConfig {
    /// Serial device path, e.g. `/dev/ttyUSB0` or a udev name `/dev/graspdb-liberty`.
    #[serde(default)]
    pub port: Option<String>,
    /// Serve this device from the built-in emulator on a pseudo-terminal.
    #[serde(default)]
    pub emulated: bool,
    #[serde(default = "default_baud")]
    pub baud: u32,
    /// The tracker's update rate per station; the frame counter advances once per period.
    #[serde(default = "default_liberty_rate")]
    pub rate_hz: f64,
    /// Station numbers and their roles (frame names in `/tf`); unlisted active stations
    /// are recorded as `station<N>`.
    #[serde(default)]
    pub stations: Vec<StationRole>,
    /// Keep the raw bytes on `/<name>/raw` (re-decodable later).
    #[serde(default = "yes")]
    pub raw: bool,
    #[serde(default)]
    pub emulator: EmulatorSettings,
}

/// A tracker station and what it is attached to.
#[derive(Debug, Clone, Deserialize, serde::Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct StationRole {
    pub number: u8,
    pub role: String,
}

/// Settings of an emulated device.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EmulatorSettings {
    /// How fast the emulated device clock runs against the host, in parts per million.
    pub clock_drift_ppm: f64,
}

impl Default for EmulatorSettings {
    fn default() -> Self {
        Self { clock_drift_ppm: 25.0 }
    }
}

fn default_baud() -> u32 {
    115_200
}

fn default_liberty_rate() -> f64 {
    240.0
}

fn yes() -> bool {
    true
}

impl Config {
    /// The embedded default.
    pub fn embedded() -> Result<Self, ConfigError> {
        Self::parse(DEFAULT_CONFIG, "embedded default")
    }

    /// The file at `path`, or the embedded default when `path` is None.
    pub fn load(path: Option<&Path>) -> Result<Self, ConfigError> {
        match path {
            None => Self::embedded(),
            Some(p) => {
                let text = std::fs::read_to_string(p)
                    .map_err(|source| ConfigError::Read { path: p.to_path_buf(), source })?;
                Self::parse(&text, &p.display().to_string())
            }
        }
    }

    pub fn parse(text: &str, origin: &str) -> Result<Self, ConfigError> {
        let config: Config = toml::from_str(text)
            .map_err(|e| ConfigError::Parse { origin: origin.into(), message: e.to_string() })?;
        config.validate(origin)?;
        Ok(config)
    }

    fn validate(&self, origin: &str) -> Result<(), ConfigError> {
        let invalid = |message: String| ConfigError::Invalid { origin: origin.into(), message };
        let mut names = std::collections::BTreeSet::new();
        for d in &self.devices {
            let valid_name = !d.name.is_empty()
                && d.name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
            if !valid_name {
                return Err(invalid(format!("device name {:?}: use letters, digits, _ and -", d.name)));
            }
            if !names.insert(d.name.as_str()) {
                return Err(invalid(format!("device name {:?} is used twice", d.name)));
            }
            match &d.kind {
                DeviceKind::Liberty(l) => {
                    if l.emulated == l.port.is_some() {
                        return Err(invalid(format!(
                            "device {:?}: set exactly one of `port` and `emulated = true`",
                            d.name
                        )));
                    }
                    if !(l.rate_hz > 0.0 && l.rate_hz <= 1000.0) {
                        return Err(invalid(format!(
                            "device {:?}: rate_hz {} out of (0, 1000]",
                            d.name, l.rate_hz
                        )));
                    }
                    if let Some(s) = l.stations.iter().find(|s| !(1..=16).contains(&s.number)) {
                        return Err(invalid(format!(
                            "device {:?}: station {} out of 1..=16",
                            d.name, s.number
                        )));
                    }
                }
            }
        }
        if self.recorder.queue_capacity == 0 {
            return Err(invalid("recorder.queue_capacity must be at least 1".into()));
        }
        if self.recorder.flush_interval_ms == 0 || self.recorder.flush_interval_ms > 1000 {
            return Err(invalid("recorder.flush_interval_ms must be in 1..=1000".into()));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_default_is_valid_and_emulated() {
        let c = Config::embedded().unwrap();
        assert_eq!(c.devices.len(), 1);
        let DeviceKind::Liberty(l) = &c.devices[0].kind;
        assert!(l.emulated);
        assert_eq!(l.stations.len(), 6);
        assert_eq!(l.stations[5].role, "object");
    }

    #[test]
    fn the_documented_example_parses() {
        let c = Config::parse(include_str!("../deploy/graspdb.example.toml"), "example").unwrap();
        let DeviceKind::Liberty(l) = &c.devices[0].kind;
        assert_eq!(l.port.as_deref(), Some("/dev/graspdb-liberty"));
        assert_eq!(c.recorder.flush_interval_ms, 500);
    }

    #[test]
    fn bad_configs_say_what_is_wrong() {
        let err = Config::parse("[[devices]]\nname='t'\nkind='liberty'\n", "x").unwrap_err();
        assert!(err.to_string().contains("exactly one of `port`"), "{err}");
        let typo = "[[devices]]\nname='t'\nkind='liberty'\nemulated=true\nrate=240\n";
        assert!(Config::parse(typo, "x").unwrap_err().to_string().contains("rate"));
        let err = Config::parse("bogus = 1", "x").unwrap_err();
        assert!(err.to_string().contains("bogus"), "{err}");
        let two = "[[devices]]\nname='t'\nkind='liberty'\nemulated=true\n[[devices]]\nname='t'\nkind='liberty'\nemulated=true\n";
        assert!(Config::parse(two, "x").unwrap_err().to_string().contains("twice"));
    }
}
