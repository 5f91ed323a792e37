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
    #[error("config {path} is larger than {max} bytes; refusing to read it")]
    TooLarge { path: PathBuf, max: u64 },
    #[error("invalid config {origin}: {message}")]
    Parse { origin: String, message: String },
    #[error("invalid config {origin}: {message}")]
    Invalid { origin: String, message: String },
}

/// Largest config file read, bytes (the documented example is ~6 KiB).
pub const MAX_CONFIG_BYTES: u64 = 1 << 20;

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
    #[serde(default)]
    pub api: ApiConfig,
}

/// The HTTP API of `graspdb serve`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ApiConfig {
    /// Address and port to listen on; loopback by default (put a reverse proxy in front
    /// to reach it from elsewhere).
    pub listen: std::net::SocketAddr,
    /// Bearer tokens accepted by the API. Empty: `serve` generates one into the data
    /// directory (`api-token`) on first start and uses it from then on.
    pub tokens: Vec<String>,
}

impl Default for ApiConfig {
    fn default() -> Self {
        Self { listen: std::net::SocketAddr::from(([127, 0, 0, 1], 8080)), tokens: Vec::new() }
    }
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
    Glove5dt(GloveConfig),
    Forceboard(ForceConfig),
    Tobii(TobiiConfig),
    Camera(CameraConfig),
}

impl DeviceKind {
    /// The kind as written in the config (`kind = "..."`).
    pub fn name(&self) -> &'static str {
        match self {
            Self::Liberty(_) => "liberty",
            Self::Glove5dt(_) => "glove5dt",
            Self::Forceboard(_) => "forceboard",
            Self::Tobii(_) => "tobii",
            Self::Camera(_) => "camera",
        }
    }

    pub fn emulated(&self) -> bool {
        match self {
            Self::Liberty(c) => c.emulated,
            Self::Glove5dt(c) => c.emulated,
            Self::Forceboard(c) => c.emulated,
            Self::Tobii(c) => c.emulated,
            Self::Camera(c) => c.emulated,
        }
    }

    /// Where the real device is: a serial port, a V4L path or a network address.
    pub fn address(&self) -> Option<&str> {
        match self {
            Self::Liberty(c) => c.port.as_deref(),
            Self::Glove5dt(c) => c.port.as_deref(),
            Self::Forceboard(c) => c.port.as_deref(),
            Self::Tobii(c) => c.address.as_deref(),
            Self::Camera(c) => c.path.as_deref(),
        }
    }
}

/// A 5DT Data Glove 5 (serial, 19200 8N1).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GloveConfig {
    #[serde(default)]
    pub port: Option<String>,
    #[serde(default)]
    pub emulated: bool,
    #[serde(default = "glove_baud")]
    pub baud: u32,
    /// Streaming rate: the glove has no counter, so the sample index over this rate is
    /// its clock (the emulator streams at exactly this rate).
    #[serde(default = "glove_rate")]
    pub rate_hz: f64,
    #[serde(default = "yes")]
    pub raw: bool,
}

/// A force board (serial, 115200): `N\n` starts N channels of `a0,…\n` lines.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ForceConfig {
    #[serde(default)]
    pub port: Option<String>,
    #[serde(default)]
    pub emulated: bool,
    #[serde(default = "force_baud")]
    pub baud: u32,
    #[serde(default = "force_rate")]
    pub rate_hz: f64,
    /// 1–8 channels in board order, each with its linear calibration.
    pub channels: Vec<ForceChannel>,
    #[serde(default = "yes")]
    pub raw: bool,
}

/// One force channel: `force_n = (counts - offset_counts) * newtons_per_count`.
#[derive(Debug, Clone, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct ForceChannel {
    pub name: String,
    /// Both or neither; an emulated board without them uses its own true calibration.
    #[serde(default)]
    pub offset_counts: Option<f64>,
    #[serde(default)]
    pub newtons_per_count: Option<f64>,
}

/// Tobii Pro Glasses 2, live data API over UDP.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TobiiConfig {
    /// The glasses' address, e.g. `192.168.71.50:49152`.
    #[serde(default)]
    pub address: Option<String>,
    #[serde(default)]
    pub emulated: bool,
    /// Nominal gaze rate (50 Hz on the Glasses 2), for stall detection.
    #[serde(default = "gaze_rate")]
    pub rate_hz: f64,
}

/// Which camera of a stereo rig.
#[derive(Debug, Clone, Copy, Deserialize, serde::Serialize, PartialEq, Eq, Default)]
#[serde(rename_all = "lowercase")]
pub enum CameraSide {
    #[default]
    Left,
    Right,
}

/// A camera: V4L2 (`path`, needs the `v4l` feature) or emulated.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraConfig {
    /// `/dev/videoN` or a udev name.
    #[serde(default)]
    pub path: Option<String>,
    #[serde(default)]
    pub emulated: bool,
    /// Cameras with the same rig name form a stereo pair sharing one calibration.
    #[serde(default)]
    pub rig: Option<String>,
    #[serde(default)]
    pub side: CameraSide,
    #[serde(default = "cam_width")]
    pub width: u32,
    #[serde(default = "cam_height")]
    pub height: u32,
    #[serde(default = "cam_fps")]
    pub fps: f64,
    #[serde(default = "cam_quality")]
    pub jpeg_quality: u8,
}

fn glove_baud() -> u32 {
    19_200
}
fn glove_rate() -> f64 {
    75.0
}
fn force_baud() -> u32 {
    115_200
}
fn force_rate() -> f64 {
    100.0
}
fn gaze_rate() -> f64 {
    50.0
}
fn cam_width() -> u32 {
    640
}
fn cam_height() -> u32 {
    480
}
fn cam_fps() -> f64 {
    30.0
}
fn cam_quality() -> u8 {
    85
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
                use crate::input::{read_text_file, ReadTextError};
                let text = read_text_file(p, MAX_CONFIG_BYTES).map_err(|e| match e {
                    ReadTextError::Io { source, .. } => ConfigError::Read { path: p.to_path_buf(), source },
                    ReadTextError::TooLarge { max_bytes, .. } => {
                        ConfigError::TooLarge { path: p.to_path_buf(), max: max_bytes }
                    }
                    ReadTextError::NotUtf8 { offset, .. } => ConfigError::Parse {
                        origin: p.display().to_string(),
                        message: format!("not UTF-8 text (invalid byte at offset {offset})"),
                    },
                })?;
                Self::parse(&text, &p.display().to_string())
            }
        }
    }

    pub fn parse(text: &str, origin: &str) -> Result<Self, ConfigError> {
        if text.len() as u64 > MAX_CONFIG_BYTES {
            return Err(ConfigError::TooLarge { path: origin.into(), max: MAX_CONFIG_BYTES });
        }
        // TOML errors quote the offending line: each line of the message is cut to an excerpt.
        let config: Config =
            toml::from_str(crate::input::strip_bom(text)).map_err(|e| ConfigError::Parse {
                origin: origin.into(),
                message: e.to_string().lines().map(crate::input::excerpt).collect::<Vec<_>>().join("\n"),
            })?;
        config.validate(origin)?;
        Ok(config)
    }

    fn validate(&self, origin: &str) -> Result<(), ConfigError> {
        let invalid = |message: String| ConfigError::Invalid { origin: origin.into(), message };
        let mut names = std::collections::BTreeSet::new();
        for d in &self.devices {
            let one_source = |emulated: bool, has: bool, key: &str| {
                if emulated == has {
                    Err(invalid(format!(
                        "device {:?}: set exactly one of `{key}` and `emulated = true`",
                        d.name
                    )))
                } else {
                    Ok(())
                }
            };
            let rate = |hz: f64, max: f64| {
                if hz > 0.0 && hz <= max {
                    Ok(())
                } else {
                    Err(invalid(format!("device {:?}: rate {hz} out of (0, {max}]", d.name)))
                }
            };
            let valid_name = !d.name.is_empty()
                && d.name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
            if !valid_name {
                return Err(invalid(format!("device name {:?}: use letters, digits, _ and -", d.name)));
            }
            if !names.insert(d.name.as_str()) {
                return Err(invalid(format!("device name {:?} is used twice", d.name)));
            }
            match &d.kind {
                DeviceKind::Glove5dt(g) => {
                    one_source(g.emulated, g.port.is_some(), "port")?;
                    rate(g.rate_hz, 213.0)?;
                }
                DeviceKind::Forceboard(f) => {
                    one_source(f.emulated, f.port.is_some(), "port")?;
                    rate(f.rate_hz, 1000.0)?;
                    if !(1..=8).contains(&f.channels.len()) {
                        return Err(invalid(format!(
                            "device {:?}: 1 to 8 force channels, got {}",
                            d.name,
                            f.channels.len()
                        )));
                    }
                    if let Some(c) =
                        f.channels.iter().find(|c| c.offset_counts.is_some() != c.newtons_per_count.is_some())
                    {
                        return Err(invalid(format!(
                            "device {:?}: channel {:?}: give both offset_counts and newtons_per_count",
                            d.name, c.name
                        )));
                    }
                }
                DeviceKind::Tobii(t) => {
                    one_source(t.emulated, t.address.is_some(), "address")?;
                    rate(t.rate_hz, 200.0)?;
                }
                DeviceKind::Camera(c) => {
                    one_source(c.emulated, c.path.is_some(), "path")?;
                    rate(c.fps, 120.0)?;
                    if c.width == 0 || c.height == 0 || c.jpeg_quality == 0 || c.jpeg_quality > 100 {
                        return Err(invalid(format!(
                            "device {:?}: width/height must be > 0, jpeg_quality 1..=100",
                            d.name
                        )));
                    }
                }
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
        if let Some(t) =
            self.api.tokens.iter().find(|t| t.len() < 16 || !t.chars().all(|c| c.is_ascii_graphic()))
        {
            let shown: String = t.chars().take(4).collect();
            return Err(invalid(format!(
                "api.tokens: token starting {shown:?} must be at least 16 printable ASCII characters without spaces"
            )));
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
        assert_eq!(c.devices.len(), 6);
        assert!(c.devices.iter().all(|d| d.kind.emulated()));
        let DeviceKind::Liberty(l) = &c.devices[0].kind else { panic!("tracker first") };
        assert_eq!(l.stations.len(), 6);
        assert_eq!(l.stations[5].role, "object");
    }

    #[test]
    fn the_documented_example_parses() {
        let c = Config::parse(include_str!("../deploy/graspdb.example.toml"), "example").unwrap();
        let DeviceKind::Liberty(l) = &c.devices[0].kind else { panic!("tracker first") };
        assert_eq!(l.port.as_deref(), Some("/dev/graspdb-liberty"));
        assert_eq!(c.recorder.flush_interval_ms, 500);
        assert_eq!(c.api.listen.to_string(), "127.0.0.1:8080");
        assert!(c.api.tokens.is_empty());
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
        let short = "[api]\ntokens = ['abc']\n";
        assert!(Config::parse(short, "x").unwrap_err().to_string().contains("api.tokens"));
        let typo = "[api]\nlisten = '127.0.0.1:9000'\ntoken = 'x'\n";
        assert!(Config::parse(typo, "x").unwrap_err().to_string().contains("token"));
    }

    #[test]
    fn config_bombs_are_refused_with_short_messages() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("big.toml");
        std::fs::write(&p, "# x\n".repeat(MAX_CONFIG_BYTES as usize)).unwrap();
        let err = Config::load(Some(&p)).unwrap_err();
        assert!(matches!(err, ConfigError::TooLarge { .. }), "{err}");
        // Deep nesting: the TOML parser's own recursion limit answers, not the stack.
        let deep = format!("x = {}{}\n", "[".repeat(100_000), "]".repeat(100_000));
        let err = Config::parse(&deep, "x").unwrap_err();
        assert!(matches!(err, ConfigError::Parse { .. }), "{err}");
        assert!(err.to_string().len() < 2000, "{} bytes", err.to_string().len());
        // A bad 900 KB value is not echoed whole.
        let long = format!("[recorder]\nflush_interval_ms = {}x\n", "9".repeat(900_000));
        let err = Config::parse(&long, "x").unwrap_err().to_string();
        assert!(err.len() < 2000 && err.contains("…"), "{} bytes", err.len());
        // A byte-order mark is skipped.
        let bom = format!("\u{feff}{}", include_str!("../deploy/graspdb.example.toml"));
        assert_eq!(Config::parse(&bom, "bom").unwrap().recorder.flush_interval_ms, 500);
    }
}
