//! Machinery shared by the device emulators: stable device paths, fault injection, the
//! pseudo-terminal run loop and the log of true acquisition times ([`TruthLog`]).
//!
//! # Stable paths
//!
//! Every serial emulator creates a private directory `<tmp>/graspdb-emu-<pid>-<n>/`
//! holding one symlink named after the device (`liberty`, `glove5dt`, `forceboard`)
//! that points at the current pty slave (`/dev/pts/N`). The symlink survives
//! [`FaultHandle::unplug`] / [`FaultHandle::replug`] cycles by name: unplug removes it,
//! replug creates it again pointing at the new slave (atomically, via rename). A host
//! that opens the link path therefore finds the device again after a replug, the way a
//! udev rule gives real hardware a stable `/dev/serial/by-id/...` name. The directory
//! is removed when the emulator is dropped.
//!
//! # Faults
//!
//! [`FaultHandle`] is a cheap clonable, `Send + Sync` handle onto a running emulator:
//!
//! * [`FaultHandle::unplug`] closes the pty pair (both ends, everything the emulator
//!   holds) and removes the symlink. The `/dev/pts/N` node disappears at once. What the
//!   host sees with `serialport` 4.10 on Linux: every later `read` and `write` on its
//!   open slave fails immediately with [`std::io::ErrorKind::BrokenPipe`] (the poll
//!   reports `POLLHUP`; bytes still buffered in the slave are lost), `bytes_to_read`
//!   fails with an I/O error, and opening the old path or the link fails with
//!   `NotFound`. It never hangs. For the UDP eye tracker, unplug closes the socket:
//!   the host's keep-alives then draw ICMP port-unreachable, which a connected socket
//!   reports as `ConnectionRefused` on a later `recv`, otherwise it sees silence.
//! * [`FaultHandle::replug`] opens a new pty pair (or rebinds the UDP port, the same
//!   one when possible), re-points the symlink and power-cycles the device state: the
//!   host has to open the port again and re-configure the device.
//! * [`FaultHandle::stall`] freezes the device for a while: it reads no input (host
//!   bytes wait in the pty buffer and are handled afterwards) and writes nothing;
//!   samples that fall due meanwhile are discarded, as a device that hangs would lose
//!   them, and counted in [`FaultStats::packets_discarded`]. Output queued before the
//!   stall is sent after it.
//! * [`FaultHandle::inject_garbage`] sends bytes between two packets (for UDP: one
//!   datagram to every listening host).
//! * [`FaultHandle::corrupt_next`] damages the next `n` data packets in a way the
//!   protocol can detect (bad checksum, bad length, bad number, broken JSON; see each
//!   emulator).
//!
//! Unplug and replug wait for the emulator thread to carry them out (bounded by
//! [`PLUG_TIMEOUT`]); the other faults take effect from the thread's next iteration
//! (within about 20 ms).

mod fault;
pub(crate) mod grip;
pub(crate) mod pty;
mod scene;
mod stable_link;
mod truth;
mod worker;

pub use fault::{Endpoint, FaultError, FaultHandle, FaultStats, PLUG_TIMEOUT};
pub(crate) use fault::{FaultShared, PlugOp, StoppedOnDrop};
pub use pty::{LineTiming, SerialEmulator, WIRE_STEP};
pub(crate) use scene::Scene;
pub use scene::SerialSetup;
pub use stable_link::StableLink;
pub use truth::TruthLog;
pub(crate) use worker::Worker;
