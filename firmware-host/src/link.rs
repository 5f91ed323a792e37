//! A serial link: any `Read + Write` byte stream (serial port, pty, test double) and the
//! [`Codec`] of the device on it. Drivers wrap a [`Link`] and add only their protocol's
//! commands; reading, awaiting a reply with a timeout and draining a stream live here.
//!
//! Reads on the port should time out (returning `TimedOut`/`WouldBlock`, or `Ok(0)`)
//! rather than block forever, or reply timeouts cannot fire. While a reply is awaited,
//! other events are discarded: a device left streaming keeps sending, and the first bytes
//! read after opening are usually a partial frame.

use crate::codec::Codec;
use std::io::{self, Read, Write};
use std::time::{Duration, Instant};

/// Default time to wait for a reply.
pub const DEFAULT_REPLY_TIMEOUT: Duration = Duration::from_secs(2);
/// Read timeout set on serial ports the link opens (for an idle-finishing codec, also the
/// idle time after which it is told the line is quiet: four glove packets at 19200 baud).
pub const PORT_READ_TIMEOUT: Duration = Duration::from_millis(20);
/// Input silence after which a drained stream counts as stopped.
pub const DRAIN_QUIET: Duration = Duration::from_millis(100);

/// Errors of the link, which every serial driver's error carries.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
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
        /// How long the link waited.
        timeout: Duration,
    },
}

/// A byte stream and the codec decoding it.
#[derive(Debug)]
pub struct Link<P, C> {
    port: P,
    decoder: C,
    reply_timeout: Duration,
}

impl<C: Codec> Link<serialport::TTYPort, C> {
    /// Opens a serial device, pty slave or a symlink to one, with [`PORT_READ_TIMEOUT`].
    pub fn open(path: &str, baud: u32, decoder: C) -> Result<Self, LinkError> {
        let port = serialport::new(path, baud).timeout(PORT_READ_TIMEOUT).open_native()?;
        Ok(Link::new(port, decoder))
    }
}

impl<P: Read + Write, C: Codec> Link<P, C> {
    /// Wraps a byte stream (whose reads should time out rather than block forever).
    pub fn new(port: P, decoder: C) -> Self {
        Link { port, decoder, reply_timeout: DEFAULT_REPLY_TIMEOUT }
    }

    /// Changes how long replies are awaited (and how long a drain lasts at most).
    pub fn set_reply_timeout(&mut self, timeout: Duration) {
        self.reply_timeout = timeout;
    }

    /// How long replies are awaited.
    pub fn reply_timeout(&self) -> Duration {
        self.reply_timeout
    }

    /// The decoder used for the stream.
    pub fn decoder(&self) -> &C {
        &self.decoder
    }

    /// Mutable decoder, for the caller's streaming loop.
    pub fn decoder_mut(&mut self) -> &mut C {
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

    /// Writes one command's bytes and flushes.
    pub fn send_bytes(&mut self, bytes: &[u8]) -> Result<(), LinkError> {
        self.port.write_all(bytes)?;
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
    pub fn read_events(&mut self, out: &mut Vec<C::Event>) -> Result<usize, LinkError> {
        let n = self.pump()?;
        self.decoder.drain_events(out);
        Ok(n)
    }

    /// Reads once into the decoder (telling an idle-finishing codec when the line was
    /// idle); returns the byte count.
    pub fn pump(&mut self) -> Result<usize, LinkError> {
        let mut buf = [0u8; 4096];
        let n = self.read_available(&mut buf)?;
        if n == 0 {
            if C::FINISH_WHEN_IDLE {
                self.decoder.finish();
            }
            // Ports that report "no data" as Ok(0) would otherwise spin.
            std::thread::sleep(Duration::from_millis(1));
        } else {
            self.decoder.push(&buf[..n]);
        }
        Ok(n)
    }

    /// Feeds input to the decoder until `pick` accepts an event or the reply timeout passes.
    pub fn await_event<T>(
        &mut self,
        waiting_for: &'static str,
        mut pick: impl FnMut(C::Event) -> Option<T>,
    ) -> Result<T, LinkError> {
        let deadline = Instant::now() + self.reply_timeout;
        loop {
            while let Some(ev) = self.decoder.next_event() {
                if let Some(found) = pick(ev) {
                    return Ok(found);
                }
            }
            if Instant::now() >= deadline {
                return Err(LinkError::Timeout { waiting_for, timeout: self.reply_timeout });
            }
            self.pump()?;
        }
    }

    /// Reads until the input has been quiet for `quiet`, calling `each` with the decoder
    /// after every read; `Ok(false)` if the reply timeout passed first.
    pub fn drain(&mut self, quiet: Duration, mut each: impl FnMut(&mut C)) -> Result<bool, LinkError> {
        let deadline = Instant::now() + self.reply_timeout;
        let mut last_data = Instant::now();
        while last_data.elapsed() < quiet {
            if Instant::now() >= deadline {
                return Ok(false);
            }
            if self.pump()? > 0 {
                last_data = Instant::now();
            }
            each(&mut self.decoder);
        }
        Ok(true)
    }
}

/// Lets a driver struct with a `link` field be used as its [`Link`] (reads, the decoder,
/// the port), so that it adds only its protocol's commands.
#[macro_export]
macro_rules! link_driver {
    ($driver:ident, $codec:ty) => {
        impl<P> std::ops::Deref for $driver<P> {
            type Target = $crate::link::Link<P, $codec>;
            fn deref(&self) -> &Self::Target {
                &self.link
            }
        }

        impl<P> std::ops::DerefMut for $driver<P> {
            fn deref_mut(&mut self) -> &mut Self::Target {
                &mut self.link
            }
        }
    };
}

fn is_timeout(e: &io::Error) -> bool {
    matches!(e.kind(), io::ErrorKind::TimedOut | io::ErrorKind::WouldBlock | io::ErrorKind::Interrupted)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::forceboard::codec::{encode_reading, Decoder, Event};
    use std::io::Cursor;

    /// A port whose reads come from a fixed input and whose writes are kept.
    struct Script {
        input: Cursor<Vec<u8>>,
        written: Vec<u8>,
    }

    impl Read for Script {
        fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
            match self.input.read(buf)? {
                0 => Err(io::ErrorKind::TimedOut.into()),
                n => Ok(n),
            }
        }
    }

    impl Write for Script {
        fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
            self.written.extend_from_slice(buf);
            Ok(buf.len())
        }
        fn flush(&mut self) -> io::Result<()> {
            Ok(())
        }
    }

    fn link(input: &[u8]) -> Link<Script, Decoder> {
        let mut link =
            Link::new(Script { input: Cursor::new(input.to_vec()), written: Vec::new() }, Decoder::new());
        link.set_reply_timeout(Duration::from_millis(200));
        link
    }

    #[test]
    fn await_event_skips_other_events_and_times_out() {
        let mut bytes = b"junk\n".to_vec();
        bytes.extend(encode_reading(&[1, 2]));
        let mut l = link(&bytes);
        l.send_bytes(b"2\n").expect("send");
        let got = l.await_event("reading", |ev| match ev {
            Event::Reading(r) => Some(r.counts),
            Event::Error(_) => None,
        });
        assert_eq!(got.expect("reading"), vec![1, 2]);
        assert_eq!(l.port_mut().written, b"2\n");
        let late = l.await_event("another", |_| Some(()));
        assert!(matches!(late, Err(LinkError::Timeout { waiting_for: "another", .. })));
    }

    #[test]
    fn drain_reports_quiet_and_a_read_timeout_is_no_error() {
        let mut l = link(&encode_reading(&[5]));
        let mut seen = Vec::new();
        assert!(l.drain(Duration::from_millis(20), |d| d.drain_events(&mut seen)).expect("drain"));
        assert_eq!(seen.len(), 1);
        let mut buf = [0u8; 8];
        assert_eq!(l.read_available(&mut buf).expect("timeout is 0"), 0);
    }
}
