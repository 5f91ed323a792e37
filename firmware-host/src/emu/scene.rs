//! What every serial emulator is given besides its own device settings ([`SerialSetup`]:
//! the motion it plays, when that motion starts, how its line delivers bytes, where the
//! true acquisition instants go), and the thread-side state that follows from it
//! ([`Scene`]: the motion model, the scene clock and the truth bookkeeping).

use super::{LineTiming, TruthLog};
use crate::motion::{MotionConfig, MotionModel, StationPose};
use std::time::Instant;

/// The settings the Liberty, glove and force-board emulators share.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SerialSetup {
    /// Motion model driving the hand.
    pub motion: MotionConfig,
    /// The serial line's timing ([`crate::emu::LineTiming`]; `processing` is typically the
    /// device's `PROCESSING`); `None`: bytes at once.
    pub line: Option<LineTiming>,
    /// Where to record each sample's acquisition instant, keyed by what the host counts
    /// (the Liberty's frame count; the glove's and the board's index since streaming
    /// started).
    pub truth: Option<TruthLog>,
    /// When the scene's motion starts (shared with the other emulators of a session);
    /// `None`: at spawn. A power cycle restarts the device, not the scene.
    pub start: Option<Instant>,
}

/// The motion a device thread samples, on the scene's clock, and the log of what it sent.
#[derive(Debug)]
pub(crate) struct Scene {
    motion: MotionModel,
    start: Instant,
    truth: Option<TruthLog>,
    /// Samples logged since the count last restarted (the host's index of the next one).
    index: u64,
}

impl Scene {
    /// The scene of `setup`, starting at `setup.start` or else at `now`.
    pub(crate) fn new(setup: &SerialSetup, now: Instant) -> Scene {
        Scene {
            motion: MotionModel::new(setup.motion.clone()),
            start: setup.start.unwrap_or(now),
            truth: setup.truth.clone(),
            index: 0,
        }
    }

    /// The motion's configuration.
    pub(crate) fn motion(&self) -> &MotionConfig {
        self.motion.config()
    }

    /// Seconds since the scene started, at `at`, and the poses of that instant.
    pub(crate) fn sample(&mut self, at: Instant) -> (f64, Vec<StationPose>) {
        let t = at.saturating_duration_since(self.start).as_secs_f64();
        (t, self.motion.sample(t))
    }

    /// A power cycle: the motion model starts afresh (the scene's clock runs on).
    pub(crate) fn power_cycle(&mut self) {
        self.motion = MotionModel::new(self.motion.config().clone());
    }

    /// The host's count restarts (a new stream, a power cycle): index 0, an empty log.
    pub(crate) fn restart_count(&mut self) {
        self.index = 0;
        if let Some(truth) = &self.truth {
            truth.clear();
        }
    }

    /// Logs the next sample of the count as acquired at `at`.
    pub(crate) fn log_next(&mut self, at: Instant) {
        self.log(self.index, at);
        self.index += 1;
    }

    /// Logs sample `key` as acquired at `at`.
    pub(crate) fn log(&self, key: u64, at: Instant) {
        if let Some(truth) = &self.truth {
            truth.record(key, at);
        }
    }
}
