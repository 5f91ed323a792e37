//! Host-side force-board driver over any `Read + Write` byte stream.
//!
//! The board has no replies besides its data lines, so [`ForceDriver::start`]
//! confirms a channel count by waiting for the first line with that many values
//! (lines with another count, still in flight from before, are dropped silently).
//! [`ForceDriver::stop`] sends `0\n` and drains until the line is quiet.

use super::codec::{Decoder, Event, HostCommand, Reading};
use super::MAX_CHANNELS;
use std::io::{self, Read, Write};
use std::time::{Duration, Instant};

/// Default time to wait for the first line of a stream.
pub const DEFAULT_REPLY_TIMEOUT: Duration = Duration::from_secs(2);
/// Read timeout the driver sets on serial ports it opens.
pub const PORT_READ_TIMEOUT: Duration = Duration::from_millis(20);
/// Input silence after which [`ForceDriver::stop`] considers the stream drained.
pub const DRAIN_QUIET: Duration = Duration::from_millis(100);

/// Errors from the driver.
#[derive(Debug, thiserror::Error)]
pub enum DriverError {
    /// Opening or configuring the serial port failed.
    #[error("serial port: {0}")]
    Serial(#[from] serialport::Error),
    /// Reading or writing failed (an unplugged pty reads as `BrokenPipe`).
    #[error("i/o error: {0}")]
    Io(#[from] io::Error),
    /// No line with the requested count arrived in time.
    #[error("timed out after {timeout:?} waiting for {waiting_for}")]
    Timeout {
        /// What was awaited.
        waiting_for: &'static str,
        /// How long the driver waited.
        timeout: Duration,
    },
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
pub type Result<T, E = DriverError> = std::result::Result<T, E>;

/// Force-board driver over a byte stream.
#[derive(Debug)]
pub struct ForceDriver<P: Read + Write> {
    port: P,
    decoder: Decoder,
    reply_timeout: Duration,
    streaming: bool,
}

impl ForceDriver<serialport::TTYPort> {
    /// Opens a serial device, pty slave or a symlink to one (normally at [`super::BAUD`]).
    pub fn open(path: &str, baud: u32) -> Result<ForceDriver<serialport::TTYPort>> {
        let port = serialport::new(path, baud).timeout(PORT_READ_TIMEOUT).open_native()?;
        Ok(ForceDriver::new(port))
    }
}

impl<P: Read + Write> ForceDriver<P> {
    /// Wraps a byte stream (whose reads should time out rather than block forever).
    pub fn new(port: P) -> Self {
        ForceDriver { port, decoder: Decoder::new(), reply_timeout: DEFAULT_REPLY_TIMEOUT, streaming: false }
    }

    /// Changes how long the first line is awaited and how long stop drains at most.
    pub fn set_reply_timeout(&mut self, timeout: Duration) {
        self.reply_timeout = timeout;
    }

    /// The decoder used for the stream.
    pub fn decoder(&self) -> &Decoder {
        &self.decoder
    }

    /// Mutable decoder, for the caller's streaming loop.
    pub fn decoder_mut(&mut self) -> &mut Decoder {
        &mut self.decoder
    }

    /// The underlying port.
    pub fn port_mut(&mut self) -> &mut P {
        &mut self.port
    }

    /// Gives back the port.
    pub fn into_inner(self) -> P {
        self.port
    }

    /// The channel count of the running stream.
    pub fn channels(&self) -> Option<u8> {
        self.decoder.channels().filter(|_| self.streaming)
    }

    /// Sends one command line.
    pub fn send(&mut self, cmd: HostCommand) -> Result<()> {
        self.port.write_all(&cmd.to_bytes())?;
        self.port.flush()?;
        Ok(())
    }

    /// Reads whatever bytes are available; 0 on a read timeout.
    pub fn read_available(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        match self.port.read(buf) {
            Ok(n) => Ok(n),
            Err(e) if is_timeout(&e) => Ok(0),
            Err(e) => Err(e),
        }
    }

    /// Reads once into the decoder and appends the decoded events to `out`; returns the byte count.
    pub fn read_events(&mut self, out: &mut Vec<Event>) -> Result<usize> {
        let n = self.pump()?;
        out.extend(std::iter::from_fn(|| self.decoder.next_event()));
        Ok(n)
    }

    fn pump(&mut self) -> Result<usize> {
        let mut buf = [0u8; 4096];
        let n = self.read_available(&mut buf)?;
        if n == 0 {
            std::thread::sleep(Duration::from_millis(1));
        }
        self.decoder.push(&buf[..n]);
        Ok(n)
    }

    /// Stops the board, drains the line, then starts `channels` channels (see [`ForceDriver::start`]).
    pub fn configure(&mut self, channels: u8) -> Result<Reading> {
        self.stop()?;
        let first = self.start(channels)?;
        self.decoder.reset_counters();
        Ok(first)
    }

    /// Sends `N\n` and waits for the first line with `N` values, which it returns.
    ///
    /// Works while streaming too (changing the count). From then on the decoder
    /// requires `N` values per line.
    pub fn start(&mut self, channels: u8) -> Result<Reading> {
        if !(1..=MAX_CHANNELS).contains(&channels) {
            return Err(DriverError::BadChannelCount(channels));
        }
        self.decoder.set_channels(None);
        self.send(HostCommand::Channels(channels))?;
        let want = usize::from(channels);
        let deadline = Instant::now() + self.reply_timeout;
        loop {
            while let Some(ev) = self.decoder.next_event() {
                if let Event::Reading(r) = ev {
                    if r.counts.len() == want {
                        self.decoder.set_channels(Some(channels));
                        self.streaming = true;
                        return Ok(r);
                    }
                }
            }
            if Instant::now() >= deadline {
                self.decoder.set_channels(Some(channels));
                return Err(DriverError::Timeout { waiting_for: "first line", timeout: self.reply_timeout });
            }
            self.pump()?;
        }
    }

    /// Sends `0\n` and discards input until the line has been quiet for [`DRAIN_QUIET`].
    pub fn stop(&mut self) -> Result<()> {
        self.send(HostCommand::Stop)?;
        let started = Instant::now();
        let deadline = started + self.reply_timeout;
        let mut last_data = Instant::now();
        while last_data.elapsed() < DRAIN_QUIET {
            if Instant::now() >= deadline {
                return Err(DriverError::StillStreaming { waited: started.elapsed() });
            }
            if self.pump()? > 0 {
                last_data = Instant::now();
            }
            self.decoder.clear();
        }
        self.decoder.clear();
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

fn is_timeout(e: &io::Error) -> bool {
    matches!(e.kind(), io::ErrorKind::TimedOut | io::ErrorKind::WouldBlock | io::ErrorKind::Interrupted)
}
