//! Tobii Pro Glasses 2 live data over UDP: codec, driver and emulator.
//!
//! # Protocol (the subset used here)
//!
//! The host sends a keep-alive datagram
//! `{"type":"live.data.unicast","key":"<session key>","op":"start"}` to the glasses'
//! live port ([`codec::DEFAULT_PORT`], 49152) about once a second
//! ([`codec::KEEP_ALIVE_INTERVAL`]). The glasses answer to the sender's address with one
//! JSON object per datagram, each with a device timestamp `ts` (µs) and a status `s`
//! (0 = valid), among them:
//!
//! * gaze position `{"ts":…,"s":0,"gidx":…,"l":…,"gp":[x,y]}`, normalised scene-camera
//!   image coordinates (0..1, origin top left), at 50 Hz;
//! * pupil diameter `{"ts":…,"s":0,"gidx":…,"eye":"left","pd":3.9}` (mm);
//! * gaze direction `{"ts":…,"s":0,"gidx":…,"eye":"right","gd":[x,y,z]}` (unit vector).
//!
//! Invalid samples have `s ≠ 0` and may lack their value (absent or `null`). Data stops when no
//! keep-alive has arrived for about 3 s ([`codec::KEEP_ALIVE_TIMEOUT`]); `"op":"stop"`
//! ends it at once (the emulator honours both). Packets of other kinds are decoded as
//! [`codec::Packet::Other`] so a reader can skip them.

pub mod codec;
pub mod driver;
pub mod emulator;

/// The least time a gaze datagram takes from the glasses to the host: an assumption, 50 µs
/// (a few hundred bytes over 100 Mbit/s Ethernet through one switch: about 25 µs on each
/// of two links, plus the switch). `ts` is the glasses' own acquisition time, so the
/// host's latency model is this alone; the emulator never delivers sooner.
pub const TRANSPORT_MIN: std::time::Duration = std::time::Duration::from_micros(50);
