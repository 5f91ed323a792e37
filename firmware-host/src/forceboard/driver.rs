//! Host-side force-board driver over a [`Link`]: the `N\n` channel command.
//!
//! The board has no replies besides its data lines, so [`ForceDriver::start`]
//! confirms a channel count by waiting for the first line with that many values
//! (lines with another count, still in flight from before, are dropped silently).
//! [`ForceDriver::stop`] sends `0\n` and drains until the line is quiet.

use super::codec::{Decoder, Event, HostCommand, Reading};
use super::MAX_CHANNELS;
use crate::codec::Codec;
use crate::link::Link;
pub use crate::link::{LinkError, DEFAULT_REPLY_TIMEOUT, DRAIN_QUIET, PORT_READ_TIMEOUT};
use std::io::{Read, Write};
use std::time::{Duration, Instant};

/// Errors from the driver.
#[derive(Debug, thiserror::Error)]
pub enum ForceDriverError {
    /// The port failed or no line with the requested count arrived in time.
    #[error(transparent)]
    Link(#[from] LinkError),
    /// A channel count outside 1..=8.
    #[error("channel count {0} is outside 1..=8")]
    BadChannelCount(u8),
    /// The board did not go quiet after `0\n`.
    #[error("board still streaming {waited:?} after the stop command")]
    StillStreaming {
        /// How long the driver drained.
        waited: Duration,
    },
}

/// Result alias for driver calls.
pub type Result<T, E = ForceDriverError> = std::result::Result<T, E>;

/// Force-board driver over a byte stream; dereferences to its [`Link`].
#[derive(Debug)]
pub struct ForceDriver<P> {
    link: Link<P, Decoder>,
    streaming: bool,
}

crate::link_driver!(ForceDriver, Decoder);

impl ForceDriver<serialport::TTYPort> {
    /// Opens a serial device, pty slave or a symlink to one (normally at [`super::BAUD`]).
    pub fn open(path: &str, baud: u32) -> Result<ForceDriver<serialport::TTYPort>> {
        Ok(ForceDriver { link: Link::open(path, baud, Decoder::new())?, streaming: false })
    }
}

impl<P: Read + Write> ForceDriver<P> {
    /// Wraps a byte stream (whose reads should time out rather than block forever).
    pub fn new(port: P) -> Self {
        ForceDriver { link: Link::new(port, Decoder::new()), streaming: false }
    }

    /// The channel count of the running stream.
    pub fn channels(&self) -> Option<u8> {
        self.link.decoder().channels().filter(|_| self.streaming)
    }

    /// Sends one command line.
    pub fn send(&mut self, cmd: HostCommand) -> Result<()> {
        Ok(self.link.send_bytes(&cmd.to_bytes())?)
    }

    /// Stops the board, drains the line, then starts `channels` channels (see [`ForceDriver::start`]).
    pub fn configure(&mut self, channels: u8) -> Result<Reading> {
        self.stop()?;
        let first = self.start(channels)?;
        self.link.decoder_mut().reset_counters();
        Ok(first)
    }

    /// Sends `N\n` and waits for the first line with `N` values, which it returns.
    ///
    /// Works while streaming too (changing the count). From then on the decoder
    /// requires `N` values per line.
    pub fn start(&mut self, channels: u8) -> Result<Reading> {
        if !(1..=MAX_CHANNELS).contains(&channels) {
            return Err(ForceDriverError::BadChannelCount(channels));
        }
        self.link.decoder_mut().set_channels(None);
        self.send(HostCommand::Channels(channels))?;
        let want = usize::from(channels);
        let first = self.link.await_event("first line", |ev| match ev {
            Event::Reading(r) if r.counts.len() == want => Some(r),
            _ => None,
        });
        self.link.decoder_mut().set_channels(Some(channels));
        let first = first?;
        self.streaming = true;
        Ok(first)
    }

    /// Sends `0\n` and discards input until the line has been quiet for [`DRAIN_QUIET`].
    pub fn stop(&mut self) -> Result<()> {
        self.send(HostCommand::Stop)?;
        let started = Instant::now();
        if !self.link.drain(DRAIN_QUIET, Decoder::clear)? {
            return Err(ForceDriverError::StillStreaming { waited: started.elapsed() });
        }
        self.link.decoder_mut().clear();
        self.streaming = false;
        Ok(())
    }

    /// One reading: starts `channels` channels, takes the first line and stops again.
    pub fn single_reading(&mut self, channels: u8) -> Result<Reading> {
        let r = self.start(channels)?;
        self.stop()?;
        Ok(r)
    }
}
