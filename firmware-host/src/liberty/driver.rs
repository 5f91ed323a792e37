//! Host-side Liberty driver over any `Read + Write` byte stream (serial port, pty, test double).
//!
//! Command replies are awaited with a timeout. While waiting, records and decode
//! errors are discarded: a device that was left streaming keeps sending frames,
//! and the first bytes read after opening are usually a partial frame.

pub use super::codec::StationMap;
use super::codec::{
    DecodeMode, Decoder, Event, HostCommand, Item, OutputFormat, StationRecord, Units, DRIVER_ITEMS,
};
use std::io::{self, Read, Write};
use std::time::{Duration, Instant};

/// Default time to wait for a reply.
pub const DEFAULT_REPLY_TIMEOUT: Duration = Duration::from_secs(2);
/// Read timeout the driver sets on serial ports it opens.
pub const PORT_READ_TIMEOUT: Duration = Duration::from_millis(20);
/// Input silence after which [`LibertyDriver::stop`] considers the stream drained.
pub const DRAIN_QUIET: Duration = Duration::from_millis(100);

/// Errors from the driver.
#[derive(Debug, thiserror::Error)]
pub enum DriverError {
    /// Opening or configuring the serial port failed.
    #[error("serial port: {0}")]
    Serial(#[from] serialport::Error),
    /// Reading or writing failed.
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
    /// A reply arrived but does not make sense.
    #[error("unexpected reply while waiting for {waiting_for}: {detail}")]
    UnexpectedReply {
        /// What was awaited.
        waiting_for: &'static str,
        /// What was wrong with it.
        detail: String,
    },
}

/// Result alias for driver calls.
pub type Result<T, E = DriverError> = std::result::Result<T, E>;

/// Liberty driver over a byte stream.
#[derive(Debug)]
pub struct LibertyDriver<P: Read + Write> {
    port: P,
    decoder: Decoder,
    reply_timeout: Duration,
    station_map: Option<StationMap>,
}

impl LibertyDriver<serialport::TTYPort> {
    /// Opens a serial device (or pty slave) with the driver's default output list.
    pub fn open(path: &str, baud: u32) -> Result<LibertyDriver<serialport::TTYPort>> {
        let port = serialport::new(path, baud).timeout(PORT_READ_TIMEOUT).open_native()?;
        Ok(LibertyDriver::new(port, DRIVER_ITEMS.to_vec()))
    }
}

impl<P: Read + Write> LibertyDriver<P> {
    /// Wraps a byte stream; `items` is the output list the decoder expects.
    ///
    /// Reads on `port` should time out (returning `TimedOut`/`WouldBlock`, or `Ok(0)`)
    /// rather than block forever, or reply timeouts cannot fire.
    pub fn new(port: P, items: Vec<Item>) -> Self {
        LibertyDriver {
            port,
            decoder: Decoder::with_mode(items, DecodeMode::Auto),
            reply_timeout: DEFAULT_REPLY_TIMEOUT,
            station_map: None,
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

    /// Station map from the last [`LibertyDriver::station_map`] call.
    pub fn last_station_map(&self) -> Option<StationMap> {
        self.station_map
    }

    /// Sends one command.
    pub fn send(&mut self, cmd: &HostCommand) -> Result<()> {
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

    /// Reads once into the decoder; returns the byte count.
    fn pump(&mut self) -> Result<usize> {
        let mut buf = [0u8; 4096];
        let n = self.read_available(&mut buf)?;
        if n == 0 {
            // Ports that report "no data" as Ok(0) would otherwise spin.
            std::thread::sleep(Duration::from_millis(1));
        }
        self.decoder.push(&buf[..n]);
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

    /// Asks the device to identify itself (`^V`).
    pub fn who_am_i(&mut self) -> Result<String> {
        self.send(&HostCommand::WhoAmI)?;
        let text = self.await_event("who-am-I reply", |ev| match ev {
            Event::WhoAmI(text) => Some(text),
            _ => None,
        })?;
        if text.trim().is_empty() {
            return Err(DriverError::UnexpectedReply {
                waiting_for: "who-am-I reply",
                detail: "empty text".to_string(),
            });
        }
        Ok(text)
    }

    /// Asks for the detected / active sensors (`^U0`).
    pub fn station_map(&mut self) -> Result<StationMap> {
        self.send(&HostCommand::StationMap)?;
        let map = self.await_event("station map reply", |ev| match ev {
            Event::StationMap { detected, active } => Some(StationMap { detected, active }),
            _ => None,
        })?;
        self.station_map = Some(map);
        Ok(map)
    }

    /// Active station numbers from a fresh station map.
    pub fn active_stations(&mut self) -> Result<Vec<u8>> {
        Ok(self.station_map()?.active_stations())
    }

    /// Sends `F1`, the units and `O*,<items>`, then syncs with a station map round trip.
    ///
    /// The decoder switches to `items`; its counters are reset so the caller's
    /// streaming statistics start clean.
    pub fn configure(&mut self, units: Units, items: &[Item]) -> Result<()> {
        self.send(&HostCommand::Format(OutputFormat::Binary))?;
        self.send(&HostCommand::Units(units))?;
        self.send(&HostCommand::OutputList { station: None, items: items.to_vec() })?;
        self.decoder.set_items(items.to_vec());
        self.station_map()?;
        self.decoder.reset_counters();
        Ok(())
    }

    /// Starts continuous output (`C`).
    pub fn start_continuous(&mut self) -> Result<()> {
        self.send(&HostCommand::Continuous)
    }

    /// Stops continuous output (`P`) and discards everything until the input is quiet.
    ///
    /// Gives up draining after the reply timeout (a device that keeps talking).
    pub fn stop(&mut self) -> Result<()> {
        self.send(&HostCommand::Single)?;
        let deadline = Instant::now() + self.reply_timeout;
        let mut last_data = Instant::now();
        while Instant::now() < deadline && last_data.elapsed() < DRAIN_QUIET {
            if self.pump()? > 0 {
                last_data = Instant::now();
            }
        }
        self.decoder.clear();
        Ok(())
    }

    /// Requests one record per active station (`P`) and returns them by station.
    pub fn single_record(&mut self) -> Result<Vec<StationRecord>> {
        let active = match self.station_map {
            Some(map) => map.active_stations(),
            None => self.active_stations()?,
        };
        self.send(&HostCommand::Single)?;
        let mut got: Vec<StationRecord> = Vec::new();
        while got.len() < active.len() {
            let rec = self.await_event("single record", |ev| match ev {
                Event::Record(r) if active.contains(&r.station) => Some(r),
                _ => None,
            })?;
            if got.iter().any(|r| r.station == rec.station) {
                return Err(DriverError::UnexpectedReply {
                    waiting_for: "single record",
                    detail: format!("station {} reported twice", rec.station),
                });
            }
            got.push(rec);
        }
        got.sort_by_key(|r| r.station);
        Ok(got)
    }
}

fn is_timeout(e: &io::Error) -> bool {
    matches!(e.kind(), io::ErrorKind::TimedOut | io::ErrorKind::WouldBlock | io::ErrorKind::Interrupted)
}
