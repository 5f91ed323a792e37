//! Force-sensor board (serial, 115200 8N1): line codec, linear calibration, serial
//! driver and pty emulator.
//!
//! # Protocol
//!
//! The host sends `N\n` with `N` = 1..=8: the board streams lines
//! `a0,a1,…,aN-1\n` of 10-bit ADC readings (0–1023, decimal, no padding) at a fixed
//! rate (the emulator's default is [`emulator::DEFAULT_RATE_HZ`] = 100 Hz). Sending
//! another `N` changes the channel count from the next line on. `0\n` stops the stream
//! (this board's firmware convention; there is no other stop command). Anything else
//! is ignored. The board never answers a command other than by its data lines, so the
//! driver confirms a channel count by waiting for the first line with that many values.
//! A `\r` before the `\n` is accepted.
//!
//! Lines carry no checksum: the codec checks the syntax (digits and commas only, at
//! most 4 digits per value), the range (≤ 1023), the count (when known) and a line
//! length bound ([`codec::MAX_LINE_LEN`]) and resynchronises at the next `\n`. A
//! line's tail that arrives without its start (e.g. right after opening the port) can
//! parse as a valid shorter reading; the driver therefore stops the board and drains
//! the line before it starts a stream, so every line it decodes starts on a boundary.

pub mod calibration;
pub mod codec;
pub mod driver;
pub mod emulator;

/// Line speed of the board.
pub const BAUD: u32 = 115_200;
/// Input channels of the board.
pub const MAX_CHANNELS: u8 = 8;
/// Largest reading (10-bit ADC).
pub const MAX_COUNT: u16 = 1023;

/// Time from a line's acquisition to the start of its sending: an assumption (a
/// microcontroller converting up to 8 ADC channels and formatting the line), 0.5 ms. The
/// emulator waits this long; the host's latency model adds the shortest line's time on
/// the wire.
pub const PROCESSING: std::time::Duration = std::time::Duration::from_micros(500);

/// The shortest line of `channels` readings: one digit each, the commas and `\n`.
pub fn shortest_line_len(channels: usize) -> usize {
    2 * channels.max(1)
}

/// The longest line of `channels` readings: four digits each (up to [`MAX_COUNT`]), the
/// commas and `\n`.
pub fn longest_line_len(channels: usize) -> usize {
    5 * channels.max(1)
}
