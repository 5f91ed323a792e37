//! Host-side glove driver over a [`Link`]: the glove's command bytes and replies.
//!
//! Replies are awaited with the link's timeout; samples and decode errors that arrive
//! meanwhile are discarded (a glove left streaming keeps sending). After every read that
//! times out, the link calls `finish` on the decoder, so that a lone packet (the reply to
//! `C`) whose data bytes include `0x80` is decided without waiting for bytes that will not
//! come (see [`super::codec`]).

use super::codec::{Decoder, Event, GloveInfo, GloveSample, HostCommand};
use crate::codec::Codec;
use crate::link::Link;
pub use crate::link::{LinkError, DEFAULT_REPLY_TIMEOUT, DRAIN_QUIET, PORT_READ_TIMEOUT};
use std::io::{Read, Write};

/// Stop attempts before [`GloveDriver::stop`] gives up.
pub const STOP_ATTEMPTS: usize = 3;

/// Errors from the driver.
#[derive(Debug, thiserror::Error)]
pub enum GloveDriverError {
    /// The port failed or a reply did not come.
    #[error(transparent)]
    Link(#[from] LinkError),
    /// The glove kept sending samples after being told to stop.
    #[error(
        "glove still streaming after {attempts} stop attempts ({samples} samples in the last quiet check)"
    )]
    StillStreaming {
        /// Stop attempts made.
        attempts: usize,
        /// Samples seen when the line should have been quiet.
        samples: usize,
    },
}

/// Result alias for driver calls.
pub type Result<T, E = GloveDriverError> = std::result::Result<T, E>;

/// Glove driver over a byte stream; dereferences to its [`Link`].
#[derive(Debug)]
pub struct GloveDriver<P> {
    link: Link<P, Decoder>,
    streaming: bool,
}

crate::link_driver!(GloveDriver, Decoder);

impl GloveDriver<serialport::TTYPort> {
    /// Opens a serial device, pty slave or a symlink to one (normally at [`super::BAUD`]).
    pub fn open(path: &str, baud: u32) -> Result<GloveDriver<serialport::TTYPort>> {
        Ok(GloveDriver::with_link(Link::open(path, baud, Decoder::new())?))
    }
}

impl<P: Read + Write> GloveDriver<P> {
    /// Wraps a byte stream.
    pub fn new(port: P) -> Self {
        GloveDriver::with_link(Link::new(port, Decoder::new()))
    }

    fn with_link(link: Link<P, Decoder>) -> Self {
        GloveDriver { link, streaming: false }
    }

    /// Whether [`GloveDriver::start`] was called without a later stop.
    pub fn is_streaming(&self) -> bool {
        self.streaming
    }

    /// Sends one command byte (for `A`, the decoder is told to expect the `U`).
    pub fn send(&mut self, cmd: HostCommand) -> Result<()> {
        if cmd == HostCommand::Ping {
            self.link.decoder_mut().expect_ack();
        }
        Ok(self.link.send_bytes(&[cmd.to_byte()])?)
    }

    /// `A` → `U`: checks the glove is there.
    pub fn ping(&mut self) -> Result<()> {
        self.send(HostCommand::Ping)?;
        let got = self.link.await_event("U reply to A", |ev| (ev == Event::Ack).then_some(()));
        if got.is_err() {
            // Forget the expected U so that a late one is not mistaken later.
            self.link.decoder_mut().clear();
        }
        Ok(got?)
    }

    /// `G` → the info block (stops a running stream, as every command does).
    pub fn info(&mut self) -> Result<GloveInfo> {
        self.streaming = false;
        self.send(HostCommand::GetInfo)?;
        Ok(self.link.await_event("info block", |ev| match ev {
            Event::Info(info) => Some(info),
            _ => None,
        })?)
    }

    /// Brings the glove to a known state: stops any stream, checks it answers, reads
    /// the info block and resets the decoder counters.
    pub fn configure(&mut self) -> Result<GloveInfo> {
        self.stop()?;
        let info = self.info()?;
        self.link.decoder_mut().reset_counters();
        Ok(info)
    }

    /// `D`: starts streaming.
    pub fn start(&mut self) -> Result<()> {
        self.send(HostCommand::Stream)?;
        self.streaming = true;
        Ok(())
    }

    /// Stops streaming robustly: sends `A` (which stops the stream), drains until the
    /// line is quiet, then confirms with an `A`/`U` round trip on the quiet line and a
    /// further quiet period without samples. Retries up to [`STOP_ATTEMPTS`] times.
    pub fn stop(&mut self) -> Result<()> {
        let mut last = None;
        for _ in 0..STOP_ATTEMPTS {
            self.send(HostCommand::Ping)?;
            self.drain()?;
            self.link.decoder_mut().clear();
            match self.ping() {
                Ok(()) => {}
                Err(e @ GloveDriverError::Link(LinkError::Timeout { .. })) => {
                    last = Some(e);
                    continue;
                }
                Err(e) => return Err(e),
            }
            let samples = self.drain()?;
            self.link.decoder_mut().clear();
            if samples == 0 {
                self.streaming = false;
                return Ok(());
            }
            last = Some(GloveDriverError::StillStreaming { attempts: STOP_ATTEMPTS, samples });
        }
        Err(last.unwrap_or(GloveDriverError::StillStreaming { attempts: STOP_ATTEMPTS, samples: 0 }))
    }

    /// Reads until the input has been quiet for [`DRAIN_QUIET`] (at most the reply
    /// timeout); returns the samples seen.
    fn drain(&mut self) -> Result<usize> {
        let mut samples = 0;
        self.link.drain(DRAIN_QUIET, |decoder| {
            while let Some(ev) = decoder.next_event() {
                samples += usize::from(matches!(ev, Event::Sample(_)));
            }
        })?;
        Ok(samples)
    }

    /// `C`: one sample (stops a running stream first).
    pub fn single_sample(&mut self) -> Result<GloveSample> {
        if self.streaming {
            self.stop()?;
        }
        self.send(HostCommand::Single)?;
        let sample = self.link.await_event("sample", |ev| match ev {
            Event::Sample(s) => Some(s),
            _ => None,
        })?;
        Ok(sample)
    }
}
