//! Polhemus Liberty electromagnetic tracker: codec, serial driver and pty emulator.

pub mod codec;
pub mod driver;
pub mod emulator;

/// The Liberty's stated latency, 3.5 ms: Polhemus defines it from the centre of the
/// measurement period to the start of the output on the port (Liberty user manual,
/// specifications). The emulator waits this long before sending a sample; the host's
/// latency model adds the frame's time on the wire to it.
pub const PROCESSING: std::time::Duration = std::time::Duration::from_micros(3500);

/// Bytes of one station's binary record with the driver's output list (`2,7,8,9,1`): the
/// 8-byte header, position and quaternion (7 × f32), timestamp and frame count (2 × u32)
/// and CR LF. A frame of `n` active stations is `n` of these.
pub const DRIVER_RECORD_LEN: usize = codec::HEADER_LEN + 12 + 16 + 4 + 4 + 2;
