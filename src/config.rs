//! TOML configuration, and the embedded default that runs with emulated devices.

use std::collections::BTreeMap;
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
    #[serde(default)]
    pub dataset: DatasetConfig,
    #[serde(default)]
    pub foxglove: FoxgloveConfig,
    #[serde(default)]
    pub lsl: LslSettings,
}

/// What a dataset export says about itself (BIDS `dataset_description.json` and `README`).
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DatasetConfig {
    /// The dataset's name; default "graspdb export".
    pub name: Option<String>,
    /// Who made the data, in citation order.
    pub authors: Vec<String>,
    /// The licence the data are shared under, as an SPDX identifier (e.g. "CC-BY-4.0").
    pub license: Option<String>,
    /// How users should acknowledge the data (e.g. a paper to cite).
    pub how_to_acknowledge: Option<String>,
    /// A paragraph on the study, put at the top of the export's README.
    pub description: Option<String>,
    /// Where the data were recorded (BIDS `InstitutionName`, `InstitutionAddress`,
    /// `InstitutionalDepartmentName` of every motion sidecar).
    pub institution_name: Option<String>,
    pub institution_address: Option<String>,
    pub institution_department: Option<String>,
}

/// The Lab Streaming Layer on this box (`[lsl]`): the outlets and where inlets look.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LslSettings {
    /// While recording, offer the tracker stations, glove, force, gaze and `/events` as LSL
    /// outlets on the box's clock. Off by default: it opens ports on the lab network.
    pub outlets: bool,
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

/// The Foxglove WebSocket server of `graspdb serve`: the current session's channels live.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FoxgloveConfig {
    /// Whether `serve` runs it. Without clients it costs a check per message.
    pub enabled: bool,
    /// Address and port; loopback by default (no authentication: reach it through an SSH
    /// tunnel from elsewhere).
    pub listen: std::net::SocketAddr,
    /// Messages queued for each client before its oldest are dropped (a slow viewer).
    pub client_backlog: usize,
    /// Messages queued from the writer to the server's forwarding thread; beyond it the
    /// live view drops (counted and logged), never the recording.
    pub queue_capacity: usize,
}

impl Default for FoxgloveConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            listen: std::net::SocketAddr::from(([127, 0, 0, 1], 8765)),
            client_backlog: 1024,
            queue_capacity: 4096,
        }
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
    /// Unique name, used in topics (`/<name>/raw`, `/<name>/clock`, ...) and the catalog.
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
    /// A stream from the lab network (Lab Streaming Layer inlet).
    Lsl(LslConfig),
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
            Self::Lsl(_) => "lsl",
        }
    }

    pub fn emulated(&self) -> bool {
        match self {
            Self::Liberty(c) => c.emulated,
            Self::Glove5dt(c) => c.emulated,
            Self::Forceboard(c) => c.emulated,
            Self::Tobii(c) => c.emulated,
            Self::Camera(c) => c.emulated,
            Self::Lsl(_) => false,
        }
    }

    /// The emulator's settings (used only when `emulated = true`).
    pub fn emulator(&self) -> &EmulatorSettings {
        match self {
            Self::Liberty(c) => &c.emulator,
            Self::Glove5dt(c) => &c.emulator,
            Self::Forceboard(c) => &c.emulator,
            Self::Tobii(c) => &c.emulator,
            Self::Camera(c) => &c.emulator,
            Self::Lsl(c) => &c.emulator,
        }
    }

    /// The kind's own section checked by its config type; the message leaves out which
    /// device it is (the caller says).
    fn validate(&self) -> Result<(), String> {
        match self {
            Self::Liberty(c) => c.validate(),
            Self::Glove5dt(c) => c.validate(),
            Self::Forceboard(c) => c.validate(),
            Self::Tobii(c) => c.validate(),
            Self::Camera(c) => c.validate(),
            Self::Lsl(c) => c.validate(),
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
            Self::Lsl(c) => c.stream_name.as_deref().or(c.source_id.as_deref()).or(c.stream_type.as_deref()),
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
    #[serde(default)]
    pub emulator: EmulatorSettings,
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
    #[serde(default)]
    pub emulator: EmulatorSettings,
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
    #[serde(default)]
    pub emulator: EmulatorSettings,
}

/// An LSL stream recorded with the session, found by name, type and/or source id (all
/// that are given must match).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LslConfig {
    #[serde(default)]
    pub stream_name: Option<String>,
    #[serde(default)]
    pub stream_type: Option<String>,
    #[serde(default)]
    pub source_id: Option<String>,
    /// Refuse the stream unless it has this many channels.
    #[serde(default)]
    pub channel_count: Option<usize>,
    /// Refuse the stream unless its values are of this format (`float32`, `double64`,
    /// `string`, `int32`, `int16`, `int8`, `int64`).
    #[serde(default)]
    pub channel_format: Option<String>,
    /// How long the start waits for the stream to be found.
    #[serde(default = "lsl_resolve_ms")]
    pub resolve_timeout_ms: u64,
    /// How often the stream's clock offset is measured (LabRecorder: every 5 s).
    #[serde(default = "lsl_time_correction_ms")]
    pub time_correction_interval_ms: u64,
    /// No data for this long opens a gap (a stream with a nominal rate; default 5 sample
    /// periods, at least 200 ms). Irregular streams (markers) open gaps only when the
    /// connection is lost.
    #[serde(default)]
    pub stall_ms: Option<u64>,
    /// Hosts asked by unicast (liblsl's `KnownPeers`), besides this machine and the
    /// multicast groups: for networks that drop multicast.
    #[serde(default)]
    pub known_peers: Vec<std::net::IpAddr>,
    #[serde(skip)]
    pub emulator: EmulatorSettings,
}

fn lsl_resolve_ms() -> u64 {
    5000
}

fn lsl_time_correction_ms() -> u64 {
    5000
}

/// Which camera of a stereo rig.
#[derive(Debug, Clone, Copy, Deserialize, serde::Serialize, PartialEq, Eq, Default)]
#[serde(rename_all = "lowercase")]
pub enum CameraSide {
    #[default]
    Left,
    Right,
}

/// How the two cameras of a rig are synchronised.
#[derive(Debug, Clone, Copy, Deserialize, serde::Serialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum CameraSync {
    /// Each camera exposes on its own clock; a pair is matched by nearest stamps.
    #[default]
    FreeRunning,
    /// Both cameras are exposed by one trigger: one exposure, one stamp, one sequence.
    SharedTrigger,
    /// One device delivering both views in one double-width frame (left half = left);
    /// the left camera's `path` is that device, the right one has none.
    SideBySide,
}

impl CameraSync {
    /// Whether the left and right images of one exposure share a stamp and a sequence.
    pub fn synchronised(self) -> bool {
        self != CameraSync::FreeRunning
    }

    pub fn as_str(self) -> &'static str {
        match self {
            CameraSync::FreeRunning => "free_running",
            CameraSync::SharedTrigger => "shared_trigger",
            CameraSync::SideBySide => "side_by_side",
        }
    }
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
    /// Exposure time, milliseconds (at most the frame period); the frame's instant is the
    /// middle of it.
    #[serde(default = "cam_exposure_ms")]
    pub exposure_ms: f64,
    /// Sensor read-out after the exposure, milliseconds.
    #[serde(default = "cam_readout_ms")]
    pub readout_ms: f64,
    /// How this camera and the other one of its rig are synchronised (both say the same).
    #[serde(default)]
    pub sync: CameraSync,
    #[serde(default)]
    pub emulator: EmulatorSettings,
}

impl CameraConfig {
    /// Exposure and read-out in nanoseconds.
    pub fn exposure_ns(&self) -> u64 {
        (self.exposure_ms * 1e6).round() as u64
    }

    pub fn readout_ns(&self) -> u64 {
        (self.readout_ms * 1e6).round() as u64
    }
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
/// An assumption (see `firmware_host::camera::emulator::DEFAULT_EXPOSURE`): a fixed 10 ms
/// exposure, short enough for a reaching hand.
fn cam_exposure_ms() -> f64 {
    10.0
}
/// An assumption (see `firmware_host::camera::emulator::DEFAULT_READOUT`): a rolling-shutter
/// VGA sensor at 30 fps reads its lines in about 30 ms.
fn cam_readout_ms() -> f64 {
    30.0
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

/// Settings of an emulated device (`[devices.emulator]`, any kind; ignored for a real one).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EmulatorSettings {
    /// How fast the emulated device clock runs against the host, in parts per million.
    pub clock_drift_ppm: f64,
    /// Deliver data as late as the real link would: serial bytes paced at the configured
    /// baud, camera frames after their exposure and read-out, datagrams with network jitter.
    pub latency: bool,
    /// Bounded random delay added to each delivery on top of the modelled latency,
    /// microseconds (at most this much; uniform).
    pub jitter_us: f64,
    /// A further delay the host's latency model does not know, milliseconds: its stamps
    /// come out this much late (to test that `sync check` finds it).
    pub extra_delay_ms: f64,
    /// Record the emulator's true acquisition time of every sample on `/<name>/truth`
    /// (`graspdb_msgs/AcquisitionTruth`), for tests and evaluations.
    pub truth: bool,
}

impl Default for EmulatorSettings {
    fn default() -> Self {
        Self { clock_drift_ppm: 25.0, latency: true, jitter_us: 500.0, extra_delay_ms: 0.0, truth: false }
    }
}

impl EmulatorSettings {
    /// Checks the ranges (`what` names the device in the message).
    pub fn validate(&self, what: &str) -> Result<(), String> {
        if !self.clock_drift_ppm.is_finite() || self.clock_drift_ppm.abs() > 10_000.0 {
            return Err(format!("{what}: emulator.clock_drift_ppm {} outside ±10000", self.clock_drift_ppm));
        }
        if !self.jitter_us.is_finite() || !(0.0..=100_000.0).contains(&self.jitter_us) {
            return Err(format!("{what}: emulator.jitter_us {} outside 0..=100000", self.jitter_us));
        }
        if !self.extra_delay_ms.is_finite() || !(0.0..=1_000.0).contains(&self.extra_delay_ms) {
            return Err(format!("{what}: emulator.extra_delay_ms {} outside 0..=1000", self.extra_delay_ms));
        }
        Ok(())
    }
}

/// A device section names exactly one source: its `key` (a port, path or address) or the emulator.
fn one_source(emulated: bool, has: bool, key: &str) -> Result<(), String> {
    if emulated == has {
        Err(format!("set exactly one of `{key}` and `emulated = true`"))
    } else {
        Ok(())
    }
}

/// A sample or frame rate in (0, max].
fn rate(hz: f64, max: f64) -> Result<(), String> {
    if hz > 0.0 && hz <= max {
        Ok(())
    } else {
        Err(format!("rate {hz} out of (0, {max}]"))
    }
}

impl GloveConfig {
    fn validate(&self) -> Result<(), String> {
        one_source(self.emulated, self.port.is_some(), "port")?;
        rate(self.rate_hz, 213.0)
    }
}

impl ForceConfig {
    fn validate(&self) -> Result<(), String> {
        one_source(self.emulated, self.port.is_some(), "port")?;
        rate(self.rate_hz, 1000.0)?;
        if !(1..=8).contains(&self.channels.len()) {
            return Err(format!("1 to 8 force channels, got {}", self.channels.len()));
        }
        if let Some(c) =
            self.channels.iter().find(|c| c.offset_counts.is_some() != c.newtons_per_count.is_some())
        {
            return Err(format!("channel {:?}: give both offset_counts and newtons_per_count", c.name));
        }
        Ok(())
    }
}

impl LslConfig {
    fn validate(&self) -> Result<(), String> {
        if self.stream_name.is_none() && self.stream_type.is_none() && self.source_id.is_none() {
            return Err("give at least one of stream_name, stream_type, source_id".into());
        }
        if let Some(f) = &self.channel_format {
            if crate::lsl::protocol::ChannelFormat::parse(f).is_none() {
                return Err(format!("channel_format {f:?}"));
            }
        }
        if self.channel_count.is_some_and(|n| n == 0 || n > crate::lsl::protocol::MAX_CHANNELS) {
            return Err("channel_count out of 1..=4096".into());
        }
        if self.time_correction_interval_ms < 100 {
            return Err("time_correction_interval_ms below 100".into());
        }
        Ok(())
    }
}

impl TobiiConfig {
    fn validate(&self) -> Result<(), String> {
        one_source(self.emulated, self.address.is_some(), "address")?;
        rate(self.rate_hz, 200.0)
    }
}

impl CameraConfig {
    fn validate(&self) -> Result<(), String> {
        if self.sync == CameraSync::SideBySide && self.side == CameraSide::Right {
            if self.path.is_some() {
                return Err(
                    "the right view of a side-by-side camera has no `path` (the left one's device delivers both)"
                        .into(),
                );
            }
        } else {
            one_source(self.emulated, self.path.is_some(), "path")?;
        }
        rate(self.fps, 120.0)?;
        let period_ms = 1e3 / self.fps;
        if !(self.exposure_ms > 0.0
            && self.exposure_ms <= period_ms
            && (0.0..=1000.0).contains(&self.readout_ms))
        {
            return Err(format!(
                "exposure_ms {} must be in (0, {period_ms:.3}] (the frame period), readout_ms {} in 0..=1000",
                self.exposure_ms, self.readout_ms
            ));
        }
        if self.width == 0 || self.height == 0 || self.jpeg_quality == 0 || self.jpeg_quality > 100 {
            return Err("width/height must be > 0, jpeg_quality 1..=100".into());
        }
        Ok(())
    }
}

impl LibertyConfig {
    fn validate(&self) -> Result<(), String> {
        one_source(self.emulated, self.port.is_some(), "port")?;
        if !(self.rate_hz > 0.0 && self.rate_hz <= 1000.0) {
            return Err(format!("rate_hz {} out of (0, 1000]", self.rate_hz));
        }
        if let Some(s) = self.stations.iter().find(|s| !(1..=16).contains(&s.number)) {
            return Err(format!("station {} out of 1..=16", s.number));
        }
        // A role is a tf2 frame name on /tf: no slash (frames are not paths here), no space,
        // and one per station.
        let valid_role =
            |r: &str| !r.is_empty() && r.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
        if let Some(s) = self.stations.iter().find(|s| !valid_role(&s.role)) {
            return Err(format!(
                "station {} role {:?}: use letters, digits, _ and - (it is a tf2 frame name)",
                s.number, s.role
            ));
        }
        let mut roles = std::collections::BTreeSet::new();
        if let Some(s) = self.stations.iter().find(|s| !roles.insert(s.role.as_str())) {
            return Err(format!("role {:?} is used twice", s.role));
        }
        Ok(())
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
            let valid_name = !d.name.is_empty()
                && d.name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
            if !valid_name {
                return Err(invalid(format!("device name {:?}: use letters, digits, _ and -", d.name)));
            }
            if !names.insert(d.name.as_str()) {
                return Err(invalid(format!("device name {:?} is used twice", d.name)));
            }
            d.kind.emulator().validate(&format!("device {:?}", d.name)).map_err(invalid)?;
            d.kind.validate().map_err(|m| invalid(format!("device {:?}: {m}", d.name)))?;
        }
        self.validate_rigs().map_err(invalid)?;
        if let Some(t) =
            self.api.tokens.iter().find(|t| t.len() < 16 || !t.chars().all(|c| c.is_ascii_graphic()))
        {
            let shown: String = t.chars().take(4).collect();
            return Err(invalid(format!(
                "api.tokens: token starting {shown:?} must be at least 16 printable ASCII characters without spaces"
            )));
        }
        if self.foxglove.client_backlog == 0 || self.foxglove.queue_capacity == 0 {
            return Err(invalid(
                "foxglove.client_backlog and foxglove.queue_capacity must be at least 1".into(),
            ));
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

impl Config {
    /// The cameras of each rig, left and right.
    pub fn rig_cameras(&self) -> BTreeMap<&str, Vec<(&str, &CameraConfig)>> {
        let mut rigs: BTreeMap<&str, Vec<(&str, &CameraConfig)>> = BTreeMap::new();
        for d in &self.devices {
            if let DeviceKind::Camera(c) = &d.kind {
                if let Some(rig) = c.rig.as_deref() {
                    rigs.entry(rig).or_default().push((d.name.as_str(), c));
                }
            }
        }
        rigs
    }

    /// A synchronised rig is one left and one right camera that agree on how they are
    /// synchronised, their rate, timing and source.
    fn validate_rigs(&self) -> Result<(), String> {
        for d in &self.devices {
            if let DeviceKind::Camera(c) = &d.kind {
                if c.sync.synchronised() && c.rig.is_none() {
                    return Err(format!("device {:?}: sync = {:?} needs a `rig`", d.name, c.sync.as_str()));
                }
            }
        }
        for (rig, cams) in self.rig_cameras() {
            if !cams.iter().any(|(_, c)| c.sync.synchronised()) {
                continue;
            }
            let sides: Vec<CameraSide> = cams.iter().map(|(_, c)| c.side).collect();
            let (l, r) = (
                cams.iter().find(|(_, c)| c.side == CameraSide::Left),
                cams.iter().find(|(_, c)| c.side == CameraSide::Right),
            );
            let (Some((_, l)), Some((_, r)), 2) = (l, r, sides.len()) else {
                return Err(format!("rig {rig:?}: a synchronised rig is one left and one right camera"));
            };
            let same = l.sync == r.sync
                && l.fps == r.fps
                && l.emulated == r.emulated
                && l.exposure_ms == r.exposure_ms
                && l.readout_ms == r.readout_ms
                && (l.width, l.height) == (r.width, r.height);
            if !same {
                return Err(format!(
                    "rig {rig:?}: its two cameras must have the same sync, fps, emulated, exposure_ms, readout_ms, width and height"
                ));
            }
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
        assert!(c.foxglove.enabled);
        assert_eq!(c.foxglove.listen.to_string(), "127.0.0.1:8765");
        let off = Config::parse("[foxglove]\nenabled = false\n", "x").unwrap();
        assert!(!off.foxglove.enabled);
        let zero = Config::parse("[foxglove]\nqueue_capacity = 0\n", "x").unwrap_err();
        assert!(zero.to_string().contains("foxglove.queue_capacity"), "{zero}");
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
    fn a_synchronised_rig_is_one_left_and_one_right_camera_that_agree() {
        let cam = |name: &str, side: &str, extra: &str| {
            format!("[[devices]]\nname='{name}'\nkind='camera'\nrig='r'\nside='{side}'\n{extra}\n")
        };
        let pair = |left: &str, right: &str| cam("l", "left", left) + &cam("r", "right", right);
        let ok = pair("emulated=true\nsync='shared_trigger'", "emulated=true\nsync='shared_trigger'");
        let c = Config::parse(&ok, "x").unwrap();
        let DeviceKind::Camera(l) = &c.devices[0].kind else { panic!("a camera") };
        assert_eq!((l.exposure_ns(), l.readout_ns()), (10_000_000, 30_000_000));
        let alone = cam("l", "left", "emulated=true\nsync='shared_trigger'");
        assert!(Config::parse(&alone, "x").unwrap_err().to_string().contains("one left and one right"));
        let rates =
            pair("emulated=true\nsync='shared_trigger'", "emulated=true\nsync='shared_trigger'\nfps=15.0");
        assert!(Config::parse(&rates, "x").unwrap_err().to_string().contains("same sync, fps"));
        let sbs = pair("path='/dev/video0'\nsync='side_by_side'", "sync='side_by_side'");
        Config::parse(&sbs, "x").unwrap();
        let sbs_path =
            pair("path='/dev/video0'\nsync='side_by_side'", "path='/dev/video1'\nsync='side_by_side'");
        assert!(Config::parse(&sbs_path, "x").unwrap_err().to_string().contains("has no `path`"));
        let long = cam("l", "left", "emulated=true\nexposure_ms=40.0");
        assert!(Config::parse(&long, "x").unwrap_err().to_string().contains("exposure_ms 40"));
        let no_rig = "[[devices]]\nname='c'\nkind='camera'\nemulated=true\nsync='shared_trigger'\n";
        assert!(Config::parse(no_rig, "x").unwrap_err().to_string().contains("needs a `rig`"));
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
