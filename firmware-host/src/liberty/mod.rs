//! Polhemus Liberty electromagnetic tracker: codec, serial driver and pty emulator.

pub mod codec;
pub mod driver;
pub mod emulator;
