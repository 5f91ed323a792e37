//! Sans-IO codec for the Polhemus Liberty (and Patriot / Latus) serial protocol.
//!
//! No I/O, threads or clocks: bytes go in, [`Event`]s come out, and encoders turn
//! records and replies back into bytes (used by the emulator and the tests).
//!
//! # Wire formats
//!
//! * Binary (`F1`): per station per sample, `tag(2) station command error reserved
//!   len(u16 LE)` followed by the items of the output list (see [`Item`]). Tags are
//!   `LY` (Liberty), `PA` (Patriot) and `LU` (Latus). Error bytes 0 and 0x20 mean OK.
//! * ASCII (`F0`): `SS` (two-digit station), an error character (space = OK), a
//!   space, then every value of every item as `%8.3f` plus a space, then CR LF.
//!   Integer items (timestamp, frame count) are printed the same way and decoded by
//!   rounding; the space and CR LF items print nothing of their own.
//! * Replies: the station map (`^U0`) and who-am-I (`^V`) replies are **always binary
//!   frames**, even in ASCII mode (command byte 0x15 with `detected, active` u16 LE
//!   bitmaps; command byte 0x16 with ASCII text). This keeps replies unambiguous;
//!   the decoder accepts them in every [`DecodeMode`].
//!
//! # Resynchronisation rule
//!
//! Binary frames carry no checksum, so a candidate frame at the front of the buffer
//! must pass every check available:
//!
//! 1. a known tag; a known command byte; station 1..=16 for records (0..=16 for
//!    replies); a payload length equal to the sum of the item sizes for `C`/`P`
//!    records, 4 for the station map, 1..=[`MAX_TEXT_LEN`] for who-am-I;
//! 2. the whole frame is present;
//! 3. payload content: space items are 0x20, CR LF items are CR LF, float values are
//!    finite, who-am-I text is printable ASCII.
//!
//! A candidate that passes is still compared with every *inner* candidate, i.e. a
//! fully valid frame or line starting inside its region (the signature of a
//! truncated frame that swallowed the start of the next one). The inner one is
//! preferred unless the outer frame ends on a boundary (a plausible header, an
//! ASCII line start, or the end of data) while the inner one does not. A valid frame
//! followed by garbage therefore survives, and a truncated header followed by a
//! valid frame loses only its own bytes.
//!
//! When the front fails, the decoder skips to the next position where a header or
//! an ASCII line prefix is plausible and reports one [`DecodeError`] for the skipped
//! bytes; a valid frame is always such a position, so it is never skipped. Frames
//! whose error byte is not OK are structurally validated the same way, reported as
//! [`DecodeError::Device`] and skipped whole.
//!
//! Decisions are only taken once the bytes they depend on are present (or
//! [`Codec::finish`](crate::codec::Codec::finish) was called), so the event sequence does not depend on how the
//! input was split into [`Codec::push`](crate::codec::Codec::push) calls, except when a garbage run longer
//! than [`MAX_SKIP`] is reported in pieces.
//!
//! ASCII lines are accepted only if every token looks like `%8.3f` output (digits,
//! a point, exactly three decimals) and their count matches the output list; a
//! truncated line merged with the next one always fails that test.

mod command;
mod decoder;
mod encode;
mod types;

pub use command::{CommandParser, HostCommand, CTRL_U, CTRL_V, MAX_COMMAND_LEN};
pub use decoder::{decode_all, DecodeError, DecodeMode, Decoder, Event};
pub use encode::{
    ascii_error_char, encode_ascii, encode_ascii_into, encode_binary, encode_binary_into, encode_station_map,
    encode_station_map_tagged, encode_who_am_i, HEADER_LEN,
};
pub use types::{
    error_code_ok, format_item_list, parse_item_list, payload_len, Item, ItemListError, OutputFormat,
    StationMap, StationRecord, Tag, Units, CMD_CONTINUOUS, CMD_SINGLE, CMD_STATION_MAP, CMD_WHO_AM_I,
    DEFAULT_ITEMS, DRIVER_ITEMS,
};

/// Longest who-am-I text accepted.
pub const MAX_TEXT_LEN: usize = 512;
/// Longest ASCII line accepted, CR LF included.
pub const MAX_LINE_LEN: usize = 1024;
/// Longest garbage run reported as one error.
pub const MAX_SKIP: usize = 4096;
/// Bound on unconsumed buffered bytes.
pub const MAX_BUFFER: usize = 64 * 1024;
