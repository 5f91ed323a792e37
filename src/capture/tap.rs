//! The recorder's one opening to the outside while a session records: every message is handed
//! to the session's taps right after the writer has written it. What watches a session (the
//! Foxglove server, the LSL outlets, the live recognition stages) lives above, in `live/`.
//!
//! A tap runs on the writer thread, so it must never block or do real work there: it hands
//! what it needs to its own thread with a bounded `try_send` and counts what it drops itself.
//! A tap that is slow or gone costs the recording nothing; the file is the record, a tap is
//! a view.
//!
//! A tap may also write into the session (a live decision): its source declares those streams
//! before the file is opened ([`TapSource::outputs`]), and its thread sends them through the
//! [`TapOutput`] it is opened with. They reach the writer on a queue of their own, so a
//! stage that writes can never hold up the devices' queue. At the end of a session the writer
//! first tells every tap that no more input follows ([`Tap::input_done`]), then writes what the
//! stages still send until their outputs close (at most [`TapOutput::END_WAIT`]), and only
//! then ends the taps and finishes the file.

use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::Duration;

use super::streams::{Payload, Sample, SampleSender, StreamCounters, StreamId, StreamSpec, WriterGone};

/// One device of the session being started, as a tap source sees it before the file opens.
#[derive(Debug, Clone)]
pub struct PlannedDevice {
    pub name: String,
    /// The device kind (`liberty`, `camera`, ...).
    pub kind: &'static str,
}

/// What a session will record, before its file is opened.
pub struct TapPlan<'a> {
    /// The session's devices in config order.
    pub devices: &'a [PlannedDevice],
    /// The device streams (a topic devices share, like `/tf`, appears once).
    pub streams: &'a [StreamSpec],
}

/// The session a tap is opened for.
pub struct TapSession<'a> {
    pub id: &'a str,
    /// The session clock's anchor (UTC ns), the time of its first messages.
    pub started_ns: u64,
    /// The session clock (to move its stamps to another clock, e.g. LSL's).
    pub clock: crate::clock::SessionClock,
    /// Every stream of the session, indexed by [`StreamId`].
    pub streams: &'a [StreamSpec],
    /// The session's devices in config order.
    pub devices: &'a [PlannedDevice],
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
    /// No more messages follow; what the tap still writes ([`TapOutput`]) is written.
    fn input_done(&mut self) {}
    /// The session ended: nothing more is read or written.
    fn end(&mut self) {}
}

/// Opens a tap for each session that starts (held by the supervisor or the `record` command,
/// or handed in by the session request).
pub trait TapSource: Send + Sync {
    /// Streams this source's tap writes into the session, declared before the file opens.
    fn outputs(&self, _plan: &TapPlan<'_>) -> Vec<StreamSpec> {
        Vec::new()
    }
    /// The tap for this session, or none when it has nothing to show of it. `output` writes
    /// the streams [`outputs`](Self::outputs) declared, in the order declared.
    fn open(&self, session: &TapSession<'_>, output: TapOutput) -> Option<Box<dyn Tap>>;
}

/// The tap sources a session is started with.
pub type TapSources = Vec<Arc<dyn TapSource>>;

/// A tap's way into the session file: the streams its source declared, written through the
/// writer's queue for taps (full: the message is dropped and counted on its stream).
pub struct TapOutput {
    streams: Vec<StreamId>,
    /// None: a tap opened outside a session (a test) writes nothing.
    sender: Option<SampleSender>,
    counters: Arc<Vec<StreamCounters>>,
}

impl TapOutput {
    /// How long the writer waits at the end of a session for the taps' last outputs.
    pub const END_WAIT: Duration = Duration::from_secs(10);

    pub(crate) fn new(
        streams: Vec<StreamId>,
        sender: SampleSender,
        counters: Arc<Vec<StreamCounters>>,
    ) -> Self {
        Self { streams, sender: Some(sender), counters }
    }

    /// An output that writes nothing (every send finds the writer gone): for a tap opened
    /// outside a recording.
    pub fn none() -> Self {
        Self { streams: Vec::new(), sender: None, counters: Arc::new(Vec::new()) }
    }

    /// The session's ids of the declared streams, in the order declared.
    pub fn streams(&self) -> &[StreamId] {
        &self.streams
    }

    /// Writes a message on the `k`-th declared stream: `log_time_ns` when it was decided,
    /// `publish_time_ns` the stamp of what it is about. A full queue drops it (counted).
    pub fn send(
        &mut self,
        k: usize,
        log_time_ns: u64,
        publish_time_ns: u64,
        payload: Payload,
    ) -> Result<(), WriterGone> {
        let (Some(&stream), Some(sender)) = (self.streams.get(k), self.sender.as_mut()) else {
            return Err(WriterGone);
        };
        sender.send(Sample { stream, log_time_ns, publish_time_ns, sequence: None, payload })
    }

    /// A handle that counts, from any thread, inputs a stage had no time for: as drops of
    /// its `k`-th stream (the session's report shows them).
    pub fn skip_counter(&self, k: usize) -> SkipCounter {
        SkipCounter { counters: self.counters.clone(), stream: self.streams.get(k).copied() }
    }
}

/// Counts skipped inputs on a tap's stream (see [`TapOutput::skip_counter`]).
#[derive(Clone)]
pub struct SkipCounter {
    counters: Arc<Vec<StreamCounters>>,
    stream: Option<StreamId>,
}

impl SkipCounter {
    pub fn add(&self, n: u64) {
        if let Some(c) = self.stream.and_then(|s| self.counters.get(s)) {
            c.drops.fetch_add(n, Ordering::Relaxed);
        }
    }

    /// Drops counted so far on the stream: skipped inputs and decisions a full queue refused.
    pub fn total(&self) -> u64 {
        self.stream.and_then(|s| self.counters.get(s)).map_or(0, |c| c.drops.load(Ordering::Relaxed))
    }
}
