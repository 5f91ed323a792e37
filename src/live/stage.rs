//! A live stage: a decision made while the session records, on a thread of its own, fed from
//! the writer's tap and writing its decisions back into the session.
//!
//! On the writer thread a stage's tap only picks what it needs of a message (a cheap copy)
//! and offers it to the stage's bounded queue with `try_send`: the recorder never waits for a
//! stage. A stage that falls behind skips inputs; each skip is counted as a drop of the
//! stage's first stream (so the session's report says so) and logged once a second. Each
//! decision is written with the moment it was made as its `log_time` and the stamp of what
//! it decided on as its `publish_time`.

use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crossbeam_channel::{Sender, TrySendError};

use crate::capture::streams::{Payload, WriterGone};
use crate::capture::tap::{SkipCounter, Tap, TapMessage, TapOutput};
use crate::clock::SessionClock;

/// What a stage decides on, on its own thread.
pub trait Stage: Send + 'static {
    /// What the stage takes of one message.
    type Input: Send + 'static;
    /// Decides on one input; writes what it decided through `out`.
    fn decide(&mut self, input: Self::Input, out: &mut Decisions) -> Result<(), WriterGone>;
    /// The input has ended: what is still pending is decided.
    fn finish(&mut self, _out: &mut Decisions) -> Result<(), WriterGone> {
        Ok(())
    }
}

/// A stage's way to write its decisions into the session.
pub struct Decisions {
    output: TapOutput,
    clock: SessionClock,
}

impl Decisions {
    /// Writes a decision about what was stamped `stamp_ns` on the `k`-th declared stream, now.
    pub fn send(&mut self, k: usize, stamp_ns: u64, payload: Payload) -> Result<(), WriterGone> {
        let now = self.clock.now_ns();
        self.output.send(k, now, stamp_ns, payload)
    }
}

/// Picks a stage's input out of a message on the writer thread (must be cheap).
pub type Select<I> = Box<dyn FnMut(&TapMessage<'_>) -> Option<I> + Send>;

/// How a stage is run: its name (the thread is `live-<name>`) and its queue.
pub struct StageSpec {
    pub name: String,
    /// Inputs queued for the stage before it skips.
    pub queue: usize,
}

/// Starts `stage` on its own thread and returns the tap that feeds it.
pub fn spawn<S: Stage>(
    spec: StageSpec,
    select: Select<S::Input>,
    mut stage: S,
    output: TapOutput,
    clock: SessionClock,
) -> Option<Box<dyn Tap>> {
    let (tx, rx) = crossbeam_channel::bounded::<S::Input>(spec.queue.max(1));
    let skips = output.skip_counter(0);
    let name = spec.name.clone();
    let thread = std::thread::Builder::new().name(format!("live-{}", spec.name)).spawn(move || {
        let mut out = Decisions { output, clock };
        for input in rx {
            if stage.decide(input, &mut out).is_err() {
                return;
            }
        }
        let _ = stage.finish(&mut out);
    });
    match thread {
        Ok(thread) => Some(Box::new(StageTap {
            name,
            select,
            tx: Some(tx),
            skips,
            skipped_since_log: 0,
            last_log: None,
            thread: Some(thread),
        })),
        Err(e) => {
            tracing::error!(stage = %spec.name, "live stage not started: {e}");
            None
        }
    }
}

/// The writer-thread side of a stage.
struct StageTap<I: Send> {
    name: String,
    select: Select<I>,
    /// None once the input has ended.
    tx: Option<Sender<I>>,
    skips: SkipCounter,
    skipped_since_log: u64,
    last_log: Option<Instant>,
    thread: Option<JoinHandle<()>>,
}

impl<I: Send> StageTap<I> {
    fn skipped(&mut self) {
        self.skips.add(1);
        self.skipped_since_log += 1;
        if self.last_log.is_none_or(|t| t.elapsed() >= Duration::from_secs(1)) {
            tracing::warn!(stage = %self.name, skipped = self.skipped_since_log, "live stage behind: inputs skipped");
            self.skipped_since_log = 0;
            self.last_log = Some(Instant::now());
        }
    }
}

impl<I: Send> Tap for StageTap<I> {
    fn message(&mut self, message: &TapMessage<'_>) {
        let Some(tx) = &self.tx else { return };
        let Some(input) = (self.select)(message) else { return };
        match tx.try_send(input) {
            Ok(()) => {}
            Err(TrySendError::Full(_)) => self.skipped(),
            // The stage has ended (its writer is gone): nothing more to feed.
            Err(TrySendError::Disconnected(_)) => self.tx = None,
        }
    }

    fn input_done(&mut self) {
        self.tx = None;
    }

    fn end(&mut self) {
        self.tx = None;
        // A stage still deciding after the writer's wait is left to end by itself: it
        // finds the writer gone at its next decision.
        if let Some(thread) = self.thread.take().filter(|t| t.is_finished()) {
            if thread.join().is_err() {
                tracing::error!(stage = %self.name, "the live stage panicked");
            }
        }
        let total = self.skips.total();
        if total > 0 {
            tracing::warn!(stage = %self.name, drops = total, "live stage: inputs skipped or decisions dropped in this session");
        }
    }
}
