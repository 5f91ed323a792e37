//! Host-side Liberty driver over a [`Link`]: the Liberty's commands and replies.
//!
//! Command replies are awaited with the link's timeout; records and decode errors that
//! arrive meanwhile are discarded.

pub use super::codec::StationMap;
use super::codec::{
    DecodeMode, Decoder, Event, HostCommand, Item, OutputFormat, StationRecord, Units, DRIVER_ITEMS,
};
use crate::codec::Codec;
use crate::link::Link;
pub use crate::link::{LinkError, DEFAULT_REPLY_TIMEOUT, DRAIN_QUIET, PORT_READ_TIMEOUT};
use std::io::{Read, Write};

/// Errors from the driver.
#[derive(Debug, thiserror::Error)]
pub enum LibertyDriverError {
    /// The port failed or a reply did not come.
    #[error(transparent)]
    Link(#[from] LinkError),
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
pub type Result<T, E = LibertyDriverError> = std::result::Result<T, E>;

/// Liberty driver over a byte stream; dereferences to its [`Link`].
#[derive(Debug)]
pub struct LibertyDriver<P> {
    link: Link<P, Decoder>,
    station_map: Option<StationMap>,
}

crate::link_driver!(LibertyDriver, Decoder);

impl LibertyDriver<serialport::TTYPort> {
    /// Opens a serial device (or pty slave) with the driver's default output list.
    pub fn open(path: &str, baud: u32) -> Result<LibertyDriver<serialport::TTYPort>> {
        let link = Link::open(path, baud, Decoder::with_mode(DRIVER_ITEMS.to_vec(), DecodeMode::Auto))?;
        Ok(LibertyDriver { link, station_map: None })
    }
}

impl<P: Read + Write> LibertyDriver<P> {
    /// Wraps a byte stream; `items` is the output list the decoder expects.
    pub fn new(port: P, items: Vec<Item>) -> Self {
        LibertyDriver {
            link: Link::new(port, Decoder::with_mode(items, DecodeMode::Auto)),
            station_map: None,
        }
    }

    /// Sends one command.
    pub fn send(&mut self, cmd: &HostCommand) -> Result<()> {
        Ok(self.link.send_bytes(&cmd.to_bytes())?)
    }

    /// Asks the device to identify itself (`^V`).
    pub fn who_am_i(&mut self) -> Result<String> {
        self.send(&HostCommand::WhoAmI)?;
        let text = self.link.await_event("who-am-I reply", |ev| match ev {
            Event::WhoAmI(text) => Some(text),
            _ => None,
        })?;
        if text.trim().is_empty() {
            return Err(LibertyDriverError::UnexpectedReply {
                waiting_for: "who-am-I reply",
                detail: "empty text".to_string(),
            });
        }
        Ok(text)
    }

    /// Asks for the detected / active sensors (`^U0`).
    pub fn station_map(&mut self) -> Result<StationMap> {
        self.send(&HostCommand::StationMap)?;
        let map = self.link.await_event("station map reply", |ev| match ev {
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
        self.link.decoder_mut().set_items(items.to_vec());
        self.station_map()?;
        self.link.decoder_mut().reset_counters();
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
        self.link.drain(DRAIN_QUIET, |_| {})?;
        self.link.decoder_mut().clear();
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
            let rec = self.link.await_event("single record", |ev| match ev {
                Event::Record(r) if active.contains(&r.station) => Some(r),
                _ => None,
            })?;
            if got.iter().any(|r| r.station == rec.station) {
                return Err(LibertyDriverError::UnexpectedReply {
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
