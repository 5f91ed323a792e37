//! Output items, tags, units and the decoded record types.

use serde::Serialize;
use std::fmt;

/// One entry of the Liberty output list (`O` command), identified by its numeric code.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
pub enum Item {
    /// Code 0: a single ASCII space.
    Space,
    /// Code 1: carriage return + line feed.
    CrLf,
    /// Code 2: position x, y, z.
    Position,
    /// Code 4: azimuth, elevation, roll in degrees.
    EulerDeg,
    /// Code 6: direction-cosine matrix, row-major.
    Dcm,
    /// Code 7: quaternion w, x, y, z.
    Quaternion,
    /// Code 8: device timestamp in milliseconds.
    Timestamp,
    /// Code 9: frame count.
    FrameCount,
}

/// The output list the driver configures: `O*,2,7,8,9,1`.
pub const DRIVER_ITEMS: [Item; 5] =
    [Item::Position, Item::Quaternion, Item::Timestamp, Item::FrameCount, Item::CrLf];

/// The power-on output list of a real Liberty: `2,4,1`.
pub const DEFAULT_ITEMS: [Item; 3] = [Item::Position, Item::EulerDeg, Item::CrLf];

impl Item {
    /// Every supported item, in code order.
    pub const ALL: [Item; 8] = [
        Item::Space,
        Item::CrLf,
        Item::Position,
        Item::EulerDeg,
        Item::Dcm,
        Item::Quaternion,
        Item::Timestamp,
        Item::FrameCount,
    ];

    /// Numeric code used in the `O` command.
    pub fn code(self) -> u8 {
        match self {
            Item::Space => 0,
            Item::CrLf => 1,
            Item::Position => 2,
            Item::EulerDeg => 4,
            Item::Dcm => 6,
            Item::Quaternion => 7,
            Item::Timestamp => 8,
            Item::FrameCount => 9,
        }
    }

    /// Item for a numeric code, if supported.
    pub fn from_code(code: u8) -> Option<Item> {
        Item::ALL.into_iter().find(|i| i.code() == code)
    }

    /// Bytes the item occupies in a binary (F1) payload.
    pub fn binary_size(self) -> usize {
        match self {
            Item::Space => 1,
            Item::CrLf => 2,
            Item::Position | Item::EulerDeg => 12,
            Item::Dcm => 36,
            Item::Quaternion => 16,
            Item::Timestamp | Item::FrameCount => 4,
        }
    }

    /// Number of numeric values the item contributes to an ASCII (F0) line.
    pub fn ascii_values(self) -> usize {
        match self {
            Item::Space | Item::CrLf => 0,
            Item::Position | Item::EulerDeg => 3,
            Item::Dcm => 9,
            Item::Quaternion => 4,
            Item::Timestamp | Item::FrameCount => 1,
        }
    }

    /// Short human-readable name.
    pub fn name(self) -> &'static str {
        match self {
            Item::Space => "space",
            Item::CrLf => "crlf",
            Item::Position => "position",
            Item::EulerDeg => "euler_deg",
            Item::Dcm => "dcm",
            Item::Quaternion => "quaternion",
            Item::Timestamp => "timestamp_ms",
            Item::FrameCount => "frame_count",
        }
    }
}

impl fmt::Display for Item {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.code())
    }
}

/// Error from [`parse_item_list`].
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum ItemListError {
    /// The list had no items.
    #[error("empty output item list")]
    Empty,
    /// A field was not a supported item code.
    #[error("unsupported output item {0:?} (supported: 0,1,2,4,6,7,8,9)")]
    Unsupported(String),
}

/// Parses a comma-separated item list such as `"2,4,1"`.
pub fn parse_item_list(text: &str) -> Result<Vec<Item>, ItemListError> {
    let text = text.trim();
    if text.is_empty() {
        return Err(ItemListError::Empty);
    }
    text.split(',')
        .map(|field| {
            let field = field.trim();
            field
                .parse::<u8>()
                .ok()
                .and_then(Item::from_code)
                .ok_or_else(|| ItemListError::Unsupported(field.to_string()))
        })
        .collect()
}

/// Formats an item list the way the `O` command expects it (`2,7,8,9,1`).
pub fn format_item_list(items: &[Item]) -> String {
    let codes: Vec<String> = items.iter().map(|i| i.code().to_string()).collect();
    codes.join(",")
}

/// Payload length of a binary record frame for `items`.
pub fn payload_len(items: &[Item]) -> usize {
    items.iter().map(|i| i.binary_size()).sum()
}

/// Two-byte frame tag, which tells the tracker family.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
pub enum Tag {
    /// `LY`: Polhemus Liberty.
    Liberty,
    /// `PA`: Polhemus Patriot.
    Patriot,
    /// `LU`: Polhemus Latus.
    Latus,
}

impl Tag {
    /// The two tag bytes.
    pub fn bytes(self) -> [u8; 2] {
        match self {
            Tag::Liberty => *b"LY",
            Tag::Patriot => *b"PA",
            Tag::Latus => *b"LU",
        }
    }

    /// Tag for two bytes, if known.
    pub fn from_bytes(a: u8, b: u8) -> Option<Tag> {
        match [a, b] {
            [b'L', b'Y'] => Some(Tag::Liberty),
            [b'P', b'A'] => Some(Tag::Patriot),
            [b'L', b'U'] => Some(Tag::Latus),
            _ => None,
        }
    }
}

/// Output format selected with `F0` / `F1`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
pub enum OutputFormat {
    /// `F0`: text lines.
    Ascii,
    /// `F1`: binary frames.
    Binary,
}

/// Position units selected with `U0` / `U1`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
pub enum Units {
    /// `U0`: inches (power-on default).
    Inches,
    /// `U1`: centimetres.
    Centimetres,
}

impl Units {
    /// Metres in one unit.
    pub fn metres_per_unit(self) -> f64 {
        match self {
            Units::Inches => 0.0254,
            Units::Centimetres => 0.01,
        }
    }
}

/// Device command byte of a continuous-mode record.
pub const CMD_CONTINUOUS: u8 = b'C';
/// Device command byte of a single-record reply.
pub const CMD_SINGLE: u8 = b'P';
/// Device command byte of a station map reply (^U).
pub const CMD_STATION_MAP: u8 = 0x15;
/// Device command byte of a who-am-I reply (^V).
pub const CMD_WHO_AM_I: u8 = 0x16;

/// Whether a device error byte means "no error".
pub fn error_code_ok(code: u8) -> bool {
    code == 0 || code == 0x20
}

/// One station's sample as decoded from a binary frame or an ASCII line.
///
/// Values are in device units (inches or centimetres, degrees); fields for
/// items not in the output list are `None`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StationRecord {
    /// Frame tag (ASCII lines carry none and report `Liberty`).
    pub tag: Tag,
    /// Whether the record came from a binary frame or an ASCII line.
    pub format: OutputFormat,
    /// Station number, 1-based.
    pub station: u8,
    /// Command byte (`b'C'` or `b'P'`; 0 for ASCII lines, which do not carry it).
    pub command: u8,
    /// Device error byte (binary) or error character (ASCII); see [`error_code_ok`].
    pub error_code: u8,
    /// Position x, y, z.
    pub position: Option<[f32; 3]>,
    /// Azimuth, elevation, roll in degrees.
    pub euler_deg: Option<[f32; 3]>,
    /// Direction-cosine matrix, row-major.
    pub dcm: Option<[f32; 9]>,
    /// Quaternion w, x, y, z.
    pub quaternion: Option<[f32; 4]>,
    /// Device timestamp in milliseconds.
    pub timestamp_ms: Option<u32>,
    /// Frame count.
    pub frame_count: Option<u32>,
}

impl StationRecord {
    /// An empty binary continuous-mode record for `station`.
    pub fn new(station: u8) -> Self {
        StationRecord {
            tag: Tag::Liberty,
            format: OutputFormat::Binary,
            station,
            command: CMD_CONTINUOUS,
            error_code: 0,
            position: None,
            euler_deg: None,
            dcm: None,
            quaternion: None,
            timestamp_ms: None,
            frame_count: None,
        }
    }
}

/// Which stations the device sees (`detected`) and reports (`active`); bit 0 = station 1.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Default)]
pub struct StationMap {
    /// Sensors physically detected.
    pub detected: u16,
    /// Sensors that output records.
    pub active: u16,
}

impl StationMap {
    /// Active station numbers, ascending.
    pub fn active_stations(&self) -> Vec<u8> {
        bits_to_stations(self.active)
    }

    /// Detected station numbers, ascending.
    pub fn detected_stations(&self) -> Vec<u8> {
        bits_to_stations(self.detected)
    }

    /// Bitmap for a list of station numbers (numbers outside 1..=16 are ignored).
    pub fn bits_for(stations: &[u8]) -> u16 {
        stations.iter().filter(|s| (1..=16).contains(*s)).fold(0u16, |acc, s| acc | 1 << (s - 1))
    }
}

fn bits_to_stations(bits: u16) -> Vec<u8> {
    (1..=16u8).filter(|s| bits & (1 << (s - 1)) != 0).collect()
}
