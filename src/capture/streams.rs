//! What flows from device threads to the writer: samples, stream specs, counters.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use crossbeam_channel::{Sender, TrySendError};

use crate::encoding::MessageType;

/// Index of a stream in the session's stream table.
pub type StreamId = usize;

/// One channel of a session.
#[derive(Debug, Clone)]
pub struct StreamSpec {
    pub topic: String,
    pub device: String,
    pub message_type: MessageType,
}

/// A decoded message on its way to the writer.
#[derive(Debug)]
pub struct Sample {
    pub stream: StreamId,
    /// Host receive time on the session clock (MCAP `log_time`).
    pub log_time_ns: u64,
    /// Estimated acquisition time (MCAP `publish_time`, `header.stamp`).
    pub publish_time_ns: u64,
    /// The device's own sequence number of the message (a camera frame's, shared by the two
    /// views of one exposure in a synchronised rig), written as MCAP `sequence`; `None`: the
    /// writer counts the channel's messages instead.
    pub sequence: Option<u32>,
    pub payload: Payload,
}

/// The messages a sample carries: one variant per message type, made in `encoding::schema`.
pub use crate::encoding::Payload;

/// Counters a device thread owns; the writer owns messages and bytes.
#[derive(Debug, Default)]
pub struct StreamCounters {
    pub drops: AtomicU64,
    pub decode_errors: AtomicU64,
    pub gaps: AtomicU64,
}

impl StreamCounters {
    pub fn add_decode_errors(&self, n: u64) {
        self.decode_errors.fetch_add(n, Ordering::Relaxed);
    }

    pub fn add_gap(&self) {
        self.gaps.fetch_add(1, Ordering::Relaxed);
    }
}

/// The writer has gone away (it failed or the session is over).
#[derive(Debug, thiserror::Error)]
#[error("the session writer is gone")]
pub struct WriterGone;

/// A device thread's handle on the writer queue: never blocks, counts every drop.
pub struct SampleSender {
    tx: Sender<Sample>,
    counters: Arc<Vec<StreamCounters>>,
    topics: Arc<Vec<StreamSpec>>,
    last_drop_log: Option<Instant>,
    drops_since_log: u64,
}

impl SampleSender {
    pub fn new(tx: Sender<Sample>, counters: Arc<Vec<StreamCounters>>, topics: Arc<Vec<StreamSpec>>) -> Self {
        Self { tx, counters, topics, last_drop_log: None, drops_since_log: 0 }
    }

    pub fn counters(&self, stream: StreamId) -> Option<&StreamCounters> {
        self.counters.get(stream)
    }

    /// Queues a sample; a full queue drops it (counted, logged as lost data).
    pub fn send(&mut self, sample: Sample) -> Result<(), WriterGone> {
        let stream = sample.stream;
        match self.tx.try_send(sample) {
            Ok(()) => Ok(()),
            Err(TrySendError::Full(_)) => {
                if let Some(c) = self.counters.get(stream) {
                    c.drops.fetch_add(1, Ordering::Relaxed);
                }
                self.log_drop(stream);
                Ok(())
            }
            Err(TrySendError::Disconnected(_)) => Err(WriterGone),
        }
    }

    /// Lost data is an error; rate-limited to one line a second per device thread.
    fn log_drop(&mut self, stream: StreamId) {
        self.drops_since_log += 1;
        let due = self.last_drop_log.is_none_or(|t| t.elapsed() >= Duration::from_secs(1));
        if due {
            let topic = self.topics.get(stream).map_or("?", |s| s.topic.as_str());
            tracing::error!(
                topic,
                dropped = self.drops_since_log,
                "writer queue full: samples dropped (the disk or the writer is too slow)"
            );
            self.last_drop_log = Some(Instant::now());
            self.drops_since_log = 0;
        }
    }
}
