//! Host-to-device commands: encoding and a sans-IO parser for the emulator.

use super::types::{format_item_list, parse_item_list, Item, OutputFormat, Units};
use std::collections::VecDeque;

/// Ctrl-U, which starts the station map request `^U0`.
pub const CTRL_U: u8 = 0x15;
/// Ctrl-V, the who-am-I request.
pub const CTRL_V: u8 = 0x16;
/// Longest command line the parser buffers; longer lines are reported as `Unknown`.
pub const MAX_COMMAND_LEN: usize = 256;

/// A command the host sends; every command ends with CR.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum HostCommand {
    /// `F0` / `F1`.
    Format(OutputFormat),
    /// `U0` / `U1`.
    Units(Units),
    /// `O<station|*>,<items>`; `station: None` means all stations.
    OutputList {
        /// Station number, or `None` for `*`.
        station: Option<u8>,
        /// Items in output order.
        items: Vec<Item>,
    },
    /// `C`: continuous output.
    Continuous,
    /// `P`: one record per active station; also stops continuous output.
    Single,
    /// `^U0`: station map request.
    StationMap,
    /// `^V`: who-am-I request.
    WhoAmI,
    /// Anything else (the line without its CR).
    Unknown(Vec<u8>),
}

impl HostCommand {
    /// Wire bytes including the terminating CR.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut out = match self {
            HostCommand::Format(OutputFormat::Ascii) => b"F0".to_vec(),
            HostCommand::Format(OutputFormat::Binary) => b"F1".to_vec(),
            HostCommand::Units(Units::Inches) => b"U0".to_vec(),
            HostCommand::Units(Units::Centimetres) => b"U1".to_vec(),
            HostCommand::OutputList { station, items } => {
                let st = station.map_or_else(|| "*".to_string(), |s| s.to_string());
                format!("O{st},{}", format_item_list(items)).into_bytes()
            }
            HostCommand::Continuous => b"C".to_vec(),
            HostCommand::Single => b"P".to_vec(),
            HostCommand::StationMap => vec![CTRL_U, b'0'],
            HostCommand::WhoAmI => vec![CTRL_V],
            HostCommand::Unknown(bytes) => bytes.clone(),
        };
        out.push(b'\r');
        out
    }

    /// Parses one command line (without its CR).
    pub fn parse_line(line: &[u8]) -> HostCommand {
        let unknown = || HostCommand::Unknown(line.to_vec());
        let trimmed = trim_ascii(line);
        let Some((&first, rest)) = trimmed.split_first() else {
            return unknown();
        };
        let rest_upper = rest.to_ascii_uppercase();
        match (first.to_ascii_uppercase(), rest_upper.as_slice()) {
            (CTRL_U, b"0" | b"") => HostCommand::StationMap,
            (CTRL_V, b"") => HostCommand::WhoAmI,
            (b'F', b"0") => HostCommand::Format(OutputFormat::Ascii),
            (b'F', b"1") => HostCommand::Format(OutputFormat::Binary),
            (b'U', b"0") => HostCommand::Units(Units::Inches),
            (b'U', b"1") => HostCommand::Units(Units::Centimetres),
            (b'C', b"") => HostCommand::Continuous,
            (b'P', b"") => HostCommand::Single,
            (b'O', args) => parse_output_list(args).unwrap_or_else(unknown),
            _ => unknown(),
        }
    }
}

fn trim_ascii(bytes: &[u8]) -> &[u8] {
    let start = bytes.iter().position(|b| !b.is_ascii_whitespace());
    let end = bytes.iter().rposition(|b| !b.is_ascii_whitespace());
    match (start, end) {
        (Some(s), Some(e)) => &bytes[s..=e],
        _ => &[],
    }
}

/// Parses the arguments of `O`: `*,2,7` or `3,2,7`.
fn parse_output_list(args: &[u8]) -> Option<HostCommand> {
    let text = std::str::from_utf8(args).ok()?;
    let (station, items) = text.split_once(',')?;
    let station = match station.trim() {
        "*" => None,
        s => Some(s.parse::<u8>().ok().filter(|n| (1..=16).contains(n))?),
    };
    let items = parse_item_list(items).ok()?;
    Some(HostCommand::OutputList { station, items })
}

/// Sans-IO command parser: push received bytes, take commands completed by CR.
///
/// LF is ignored so `CR LF` terminated input works too.
#[derive(Debug, Default)]
pub struct CommandParser {
    line: Vec<u8>,
    overflow: bool,
    ready: VecDeque<HostCommand>,
}

impl CommandParser {
    /// A parser with an empty line buffer.
    pub fn new() -> Self {
        Self::default()
    }

    /// Feeds received bytes.
    pub fn push(&mut self, bytes: &[u8]) {
        for &b in bytes {
            match b {
                b'\r' => self.end_line(),
                b'\n' => {}
                _ if self.line.len() < MAX_COMMAND_LEN => self.line.push(b),
                _ => self.overflow = true,
            }
        }
    }

    fn end_line(&mut self) {
        let line = std::mem::take(&mut self.line);
        if std::mem::take(&mut self.overflow) {
            self.ready.push_back(HostCommand::Unknown(line));
        } else if !trim_ascii(&line).is_empty() {
            self.ready.push_back(HostCommand::parse_line(&line));
        }
    }

    /// Next complete command, if any.
    pub fn next_command(&mut self) -> Option<HostCommand> {
        self.ready.pop_front()
    }
}
