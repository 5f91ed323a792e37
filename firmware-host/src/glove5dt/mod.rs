//! 5DT Data Glove 5 (serial, 19200 8N1): codec, dynamic-range calibration, serial
//! driver and pty emulator.
//!
//! # Protocol
//!
//! The host sends single command bytes ([`codec::HostCommand`]):
//!
//! | byte | meaning | reply |
//! | --- | --- | --- |
//! | `A` | are you there? | `U` (0x55) |
//! | `G` | glove information | 32-byte info block ([`codec::GloveInfo`]) |
//! | `C` | one sample | one sample packet |
//! | `D` | stream samples | sample packets until stopped |
//!
//! A sample packet is 9 bytes: `0x80`, thumb, index, middle, ring, little (raw flexure,
//! 0–255 each), pitch, roll, and a checksum, the low byte of the sum of bytes 1–7.
//!
//! The info block is `B`, `R`, version major, version minor, a hand byte (bit 0 set =
//! right hand), a sensor byte (bit 4 set = pitch/roll sensor fitted), then 26
//! reserved bytes. The codec requires the undefined bits and the reserved bytes to be
//! zero, which makes a stray info block hard to fake.
//!
//! **Stopping a stream**: every byte the glove receives while streaming stops the
//! stream first and is then executed as a command (an unknown byte only stops). So
//! `A` stops and answers `U`, `C` stops and sends one sample, and `D` restarts the
//! stream. The driver stops with `A`, drains until the line is quiet, and confirms
//! with a second `A`/`U` round trip on the quiet line.
//!
//! **Rate**: a real glove streams as fast as the line allows (a 9-byte packet takes
//! 4.7 ms at 19200 baud, about 213 packets/s). The emulator streams at a fixed,
//! configurable rate (default [`emulator::DEFAULT_RATE_HZ`] = 75 Hz, at most 213 Hz).

pub mod calibration;
pub mod codec;
pub mod driver;
pub mod emulator;

/// Line speed of the glove.
pub const BAUD: u32 = 19_200;

/// Time from a sample's acquisition to the start of its sending: an assumption (the 5DT
/// manual states the sampling rate, not a latency), 1 ms for the microcontroller's
/// conversion of five sensors and two tilt axes. The emulator waits this long; the host's
/// latency model adds the 9-byte sample's time on the wire.
pub const PROCESSING: std::time::Duration = std::time::Duration::from_millis(1);
