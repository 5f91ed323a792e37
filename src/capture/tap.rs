//! Live readers of what a session writes: the Foxglove WebSocket server and the LSL outlets
//! see each message right after the writer has written it.
//!
//! A tap runs on the writer thread, so it must never block or do real work there: it hands
//! what it needs to its own thread with a bounded `try_send` and counts what it drops itself.
//! A tap that is slow or gone costs the recording nothing; the file is the record, a tap is
//! a view.

use std::sync::Arc;

use super::streams::{Payload, StreamId, StreamSpec};

/// The session a tap is opened for.
pub struct TapSession<'a> {
    pub id: &'a str,
    /// The session clock's anchor (UTC ns), the time of its first messages.
    pub started_ns: u64,
    /// The session clock (to move its stamps to another clock, e.g. LSL's).
    pub clock: crate::clock::SessionClock,
    /// Every stream of the session, indexed by [`StreamId`].
    pub streams: &'a [StreamSpec],
}

/// One message as the writer wrote it.
pub struct TapMessage<'a> {
    pub stream: StreamId,
    pub spec: &'a StreamSpec,
    /// Host receive time (MCAP `log_time`).
    pub log_time_ns: u64,
    /// Estimated acquisition time (MCAP `publish_time`, `header.stamp`).
    pub publish_time_ns: u64,
    /// The MCAP sequence the message was written with.
    pub sequence: u32,
    /// The message itself.
    pub payload: &'a Payload,
    /// Its CDR encoding as written to the file (with the encapsulation header).
    pub cdr: &'a [u8],
}

/// A live reader of one session's messages.
pub trait Tap: Send {
    /// A message was written. Must return at once (see the module's documentation).
    fn message(&mut self, message: &TapMessage<'_>);
    /// The session ended: no more messages follow.
    fn end(&mut self) {}
}

/// Opens a tap for each session that starts (held by the supervisor or the `record` command).
pub trait TapSource: Send + Sync {
    /// The tap for this session, or none when it has nothing to show of it.
    fn open(&self, session: &TapSession<'_>) -> Option<Box<dyn Tap>>;
}

/// The tap sources a session is started with.
pub type TapSources = Vec<Arc<dyn TapSource>>;
