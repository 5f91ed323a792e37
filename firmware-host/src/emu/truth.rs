//! What an emulator knows and the host cannot: the true acquisition instant of each sample.
//!
//! An emulator given a [`TruthLog`] records `(key, acquired)` for every sample it sends,
//! keyed by what the host can see of the sample (the Liberty's frame count, a camera
//! frame's sequence, the glove's sample index since streaming started, the glasses' `ts`).
//! The host side takes the entry of each sample it stamps and writes both, so a test
//! compares recorded stamps with the truth instead of with the host's own guesses.
//!
//! The log is bounded ([`TruthLog::CAPACITY`] entries): a host that stops taking does not
//! grow it, the oldest entries go first.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex};
use std::time::Instant;

/// A shared, bounded log of true acquisition instants by sample key.
#[derive(Debug, Clone, Default)]
pub struct TruthLog {
    entries: Arc<Mutex<VecDeque<(u64, Instant)>>>,
}

/// Two handles are equal when they share one log.
impl PartialEq for TruthLog {
    fn eq(&self, other: &TruthLog) -> bool {
        Arc::ptr_eq(&self.entries, &other.entries)
    }
}

impl TruthLog {
    /// Entries kept at most (a few seconds of the fastest device).
    pub const CAPACITY: usize = 8192;

    /// A new, empty log.
    pub fn new() -> TruthLog {
        TruthLog::default()
    }

    /// The emulator acquired sample `key` at `acquired`.
    pub fn record(&self, key: u64, acquired: Instant) {
        let mut e = self.entries.lock().unwrap_or_else(|e| e.into_inner());
        if e.len() == Self::CAPACITY {
            e.pop_front();
        }
        e.push_back((key, acquired));
    }

    /// The acquisition instant of sample `key`, removing it and every older entry (keys
    /// are taken in the order they were recorded; a sample the host never saw is
    /// skipped). `None` when the log has no such key.
    pub fn take(&self, key: u64) -> Option<Instant> {
        let mut e = self.entries.lock().unwrap_or_else(|e| e.into_inner());
        let at = e.iter().position(|&(k, _)| k == key)?;
        let found = e.get(at).map(|&(_, t)| t);
        e.drain(..=at);
        found
    }

    /// Forgets everything (a power cycle restarts the keys).
    pub fn clear(&self) {
        self.entries.lock().unwrap_or_else(|e| e.into_inner()).clear();
    }

    /// Entries waiting.
    pub fn len(&self) -> usize {
        self.entries.lock().unwrap_or_else(|e| e.into_inner()).len()
    }

    /// True when no entry waits.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn take_skips_what_the_host_never_saw_and_stays_bounded() {
        let log = TruthLog::new();
        let t0 = Instant::now();
        for k in 0..5 {
            log.record(k, t0 + Duration::from_millis(k));
        }
        assert_eq!(log.take(2), Some(t0 + Duration::from_millis(2)));
        assert_eq!(log.len(), 2, "0..=2 are gone");
        assert_eq!(log.take(1), None);
        for k in 0..(TruthLog::CAPACITY as u64 + 10) {
            log.record(100 + k, t0);
        }
        assert_eq!(log.len(), TruthLog::CAPACITY);
    }
}
