//! Host-side glove driver over any `Read + Write` byte stream (serial port, pty, test double).
//!
//! Replies are awaited with a timeout; samples and decode errors that arrive while
//! waiting are discarded (a glove left streaming keeps sending). After every read
//! that times out, the driver calls [`Decoder::finish`], so that a lone packet (the
//! reply to `C`) whose data bytes include `0x80` is decided without waiting for
//! bytes that will not come (see [`super::codec`]).

use super::codec::{Decoder, Event, GloveInfo, GloveSample, HostCommand};
use std::io::{self, Read, Write};
use std::time::{Duration, Instant};

/// Default time to wait for a reply.
pub const DEFAULT_REPLY_TIMEOUT: Duration = Duration::from_secs(2);
/// Read timeout the driver sets on serial ports it opens (also the idle time after
/// which the decoder is told the line is quiet: four packet times at 19200 baud).
pub const PORT_READ_TIMEOUT: Duration = Duration::from_millis(20);
/// Input silence after which [`GloveDriver::stop`] considers the stream drained.
pub const DRAIN_QUIET: Duration = Duration::from_millis(100);
/// Stop attempts before [`GloveDriver::stop`] gives up.
pub const STOP_ATTEMPTS: usize = 3;

/// Errors from the driver.
#[derive(Debug, thiserror::Error)]
pub enum DriverError {
    /// Opening or configuring the serial port failed.
    #[error("serial port: {0}")]
    Serial(#[from] serialport::Error),
    /// Reading or writing failed (an unplugged pty reads as `BrokenPipe`).
    #[error("i/o error: {0}")]
    Io(#[from] io::Error),
    /// No reply arrived in time.
    #[error("timed out after {timeout:?} waiting for {waiting_for}")]
    Timeout {
        /// What was awaited.
        waiting_for: &'static str,
        /// How long the driver waited.
        timeout: Duration,
    },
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
pub type Result<T, E = DriverError> = std::result::Result<T, E>;

/// Glove driver over a byte stream.
#[derive(Debug)]
pub struct GloveDriver<P: Read + Write> {
    port: P,
    decoder: Decoder,
    reply_timeout: Duration,
    info: Option<GloveInfo>,
    streaming: bool,
}

impl GloveDriver<serialport::TTYPort> {
    /// Opens a serial device, pty slave or a symlink to one (normally at [`super::BAUD`]).
    pub fn open(path: &str, baud: u32) -> Result<GloveDriver<serialport::TTYPort>> {
        let port = serialport::new(path, baud).timeout(PORT_READ_TIMEOUT).open_native()?;
        Ok(GloveDriver::new(port))
    }
}

impl<P: Read + Write> GloveDriver<P> {
    /// Wraps a byte stream.
    ///
    /// Reads on `port` should time out (returning `TimedOut`/`WouldBlock`, or `Ok(0)`)
    /// rather than block forever, or reply timeouts cannot fire.
    pub fn new(port: P) -> Self {
        GloveDriver {
            port,
            decoder: Decoder::new(),
            reply_timeout: DEFAULT_REPLY_TIMEOUT,
            info: None,
            streaming: false,
        }
    }

    /// Changes how long replies are awaited.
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

    /// Info block from the last [`GloveDriver::info`] / [`GloveDriver::configure`].
    pub fn last_info(&self) -> Option<GloveInfo> {
        self.info
    }

    /// Whether [`GloveDriver::start`] was called without a later stop.
    pub fn is_streaming(&self) -> bool {
        self.streaming
    }

    /// Sends one command byte (for `A`, the decoder is told to expect the `U`).
    pub fn send(&mut self, cmd: HostCommand) -> Result<()> {
        if cmd == HostCommand::Ping {
            self.decoder.expect_ack();
        }
        self.port.write_all(&[cmd.to_byte()])?;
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

    /// Reads once into the decoder (telling it when the line was idle) and appends the
    /// decoded events to `out`; returns the byte count.
    pub fn read_events(&mut self, out: &mut Vec<Event>) -> Result<usize> {
        let n = self.pump()?;
        out.extend(std::iter::from_fn(|| self.decoder.next_event()));
        Ok(n)
    }

    fn pump(&mut self) -> Result<usize> {
        let mut buf = [0u8; 1024];
        let n = self.read_available(&mut buf)?;
        if n == 0 {
            self.decoder.finish();
            // Ports that report "no data" as Ok(0) would otherwise spin.
            std::thread::sleep(Duration::from_millis(1));
        } else {
            self.decoder.push(&buf[..n]);
        }
        Ok(n)
    }

    /// Feeds input to the decoder until `pick` accepts an event or the reply timeout passes.
    fn await_event<T>(
        &mut self,
        waiting_for: &'static str,
        mut pick: impl FnMut(Event) -> Option<T>,
    ) -> Result<T> {
        let deadline = Instant::now() + self.reply_timeout;
        loop {
            while let Some(ev) = self.decoder.next_event() {
                if let Some(found) = pick(ev) {
                    return Ok(found);
                }
            }
            if Instant::now() >= deadline {
                return Err(DriverError::Timeout { waiting_for, timeout: self.reply_timeout });
            }
            self.pump()?;
        }
    }

    /// `A` → `U`: checks the glove is there.
    pub fn ping(&mut self) -> Result<()> {
        self.send(HostCommand::Ping)?;
        let got = self.await_event("U reply to A", |ev| (ev == Event::Ack).then_some(()));
        if got.is_err() {
            // Forget the expected U so that a late one is not mistaken later.
            self.decoder.clear();
        }
        got
    }

    /// `G` → the info block (stops a running stream, as every command does).
    pub fn info(&mut self) -> Result<GloveInfo> {
        self.streaming = false;
        self.send(HostCommand::GetInfo)?;
        let info = self.await_event("info block", |ev| match ev {
            Event::Info(info) => Some(info),
            _ => None,
        })?;
        self.info = Some(info);
        Ok(info)
    }

    /// Brings the glove to a known state: stops any stream, checks it answers, reads
    /// the info block and resets the decoder counters.
    pub fn configure(&mut self) -> Result<GloveInfo> {
        self.stop()?;
        let info = self.info()?;
        self.decoder.reset_counters();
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
            self.decoder.clear();
            match self.ping() {
                Ok(()) => {}
                Err(e @ DriverError::Timeout { .. }) => {
                    last = Some(e);
                    continue;
                }
                Err(e) => return Err(e),
            }
            let samples = self.drain()?;
            self.decoder.clear();
            if samples == 0 {
                self.streaming = false;
                return Ok(());
            }
            last = Some(DriverError::StillStreaming { attempts: STOP_ATTEMPTS, samples });
        }
        Err(last.unwrap_or(DriverError::StillStreaming { attempts: STOP_ATTEMPTS, samples: 0 }))
    }

    /// Reads until the input has been quiet for [`DRAIN_QUIET`] (at most the reply
    /// timeout); returns the samples seen.
    fn drain(&mut self) -> Result<usize> {
        let deadline = Instant::now() + self.reply_timeout;
        let mut last_data = Instant::now();
        let mut samples = 0;
        while Instant::now() < deadline && last_data.elapsed() < DRAIN_QUIET {
            if self.pump()? > 0 {
                last_data = Instant::now();
            }
            while let Some(ev) = self.decoder.next_event() {
                samples += usize::from(matches!(ev, Event::Sample(_)));
            }
        }
        Ok(samples)
    }

    /// `C`: one sample (stops a running stream first).
    pub fn single_sample(&mut self) -> Result<GloveSample> {
        if self.streaming {
            self.stop()?;
        }
        self.send(HostCommand::Single)?;
        self.await_event("sample", |ev| match ev {
            Event::Sample(s) => Some(s),
            _ => None,
        })
    }
}

fn is_timeout(e: &io::Error) -> bool {
    matches!(e.kind(), io::ErrorKind::TimedOut | io::ErrorKind::WouldBlock | io::ErrorKind::Interrupted)
}
