//! What every serial codec shares: the bounded byte queue with its scan position and
//! statistics, the [`Codec`] trait drivers and readers use, and the resynchronising step
//! of the framed protocols (Liberty, glove).
//!
//! A codec is sans-IO: bytes go in with [`Codec::push`], events come out of
//! [`Codec::next_event`]. Bytes the caller pushes without taking events are bounded by the
//! queue's limit; the oldest are dropped and reported once as an overflow error.

/// Compaction threshold: consumed bytes are removed once this many have piled up.
const COMPACT_AFTER: usize = 4096;

/// Counters every codec keeps.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Stats {
    /// Frames (or lines) decoded successfully.
    pub frames: u64,
    /// Error events produced.
    pub errors: u64,
    /// Bytes not part of any accepted frame.
    pub skipped: u64,
}

/// The unconsumed input of a codec, bounded, with a scan position and the statistics.
#[derive(Clone, Debug)]
pub struct ByteQueue {
    buf: Vec<u8>,
    pos: usize,
    scan_hint: usize,
    fin: bool,
    max: usize,
    overflow: usize,
    stats: Stats,
}

impl ByteQueue {
    /// An empty queue keeping at most `max` unconsumed bytes.
    pub fn new(max: usize) -> Self {
        ByteQueue {
            buf: Vec::new(),
            pos: 0,
            scan_hint: 0,
            fin: false,
            max,
            overflow: 0,
            stats: Stats::default(),
        }
    }

    /// Appends bytes (a push of nothing changes nothing); returns how many of the oldest
    /// bytes were dropped to stay within the bound (reported by [`ByteQueue::take_overflow`]).
    pub fn push(&mut self, bytes: &[u8]) -> usize {
        if bytes.is_empty() {
            return 0;
        }
        self.fin = false;
        if self.pos > 0 && (self.pos == self.buf.len() || self.pos >= COMPACT_AFTER) {
            self.buf.drain(..self.pos);
            self.pos = 0;
        }
        self.buf.extend_from_slice(bytes);
        let excess = (self.buf.len() - self.pos).saturating_sub(self.max);
        if excess > 0 {
            self.pos += excess;
            self.scan_hint = 0;
            self.stats.skipped += excess as u64;
            if self.overflow == 0 {
                self.stats.errors += 1;
            }
            self.overflow += excess;
        }
        excess
    }

    /// Bytes dropped by overflow since the last call (0: none), to be reported as one error.
    pub fn take_overflow(&mut self) -> Option<usize> {
        (self.overflow > 0).then(|| std::mem::take(&mut self.overflow))
    }

    /// The unconsumed bytes.
    pub fn data(&self) -> &[u8] {
        &self.buf[self.pos..]
    }

    /// Whether the end of the stream (or an idle line) was marked.
    pub fn fin(&self) -> bool {
        self.fin
    }

    /// Marks the end of the stream; the next push continues it.
    pub fn finish(&mut self) {
        self.fin = true;
        self.scan_hint = 0;
    }

    /// Where, relative to the unconsumed bytes, a scan may resume.
    pub fn scan_hint(&self) -> usize {
        self.scan_hint
    }

    /// Records where a scan stopped.
    pub fn set_scan_hint(&mut self, hint: usize) {
        self.scan_hint = hint;
    }

    /// Bytes buffered and not yet decoded.
    pub fn buffered(&self) -> usize {
        self.buf.len() - self.pos
    }

    /// Drops `n` bytes from the front (restarting the scan).
    pub fn consume(&mut self, n: usize) {
        self.pos = (self.pos + n).min(self.buf.len());
        self.scan_hint = 0;
    }

    /// Consumes an accepted frame of `len` bytes and counts it.
    pub fn accept(&mut self, len: usize) {
        self.consume(len);
        self.stats.frames += 1;
    }

    /// Consumes `skipped` rejected bytes and counts one error.
    pub fn reject(&mut self, skipped: usize) {
        self.consume(skipped);
        self.count_error(skipped);
    }

    /// Counts one error of `skipped` bytes already consumed.
    pub fn count_error(&mut self, skipped: usize) {
        self.stats.errors += 1;
        self.stats.skipped += skipped as u64;
    }

    /// Drops buffered bytes and an unreported overflow (the counters stay).
    pub fn clear(&mut self) {
        self.buf.clear();
        self.pos = 0;
        self.scan_hint = 0;
        self.overflow = 0;
    }

    /// The counters.
    pub fn stats(&self) -> Stats {
        self.stats
    }

    /// Resets the counters to zero.
    pub fn reset_counters(&mut self) {
        self.stats = Stats::default();
    }
}

/// A sans-IO stream decoder: push bytes as they arrive, take events until `None`, call
/// [`Codec::finish`] at the end of the stream.
pub trait Codec {
    /// What the codec yields.
    type Event;

    /// Whether the reader should call [`Codec::finish`] whenever the line is idle (a
    /// codec that must see what follows a packet before it can decide on it).
    const FINISH_WHEN_IDLE: bool = false;

    /// The input queue.
    fn queue(&self) -> &ByteQueue;

    /// The input queue, mutable.
    fn queue_mut(&mut self) -> &mut ByteQueue;

    /// Next decoded event, or `None` when more bytes are needed.
    fn next_event(&mut self) -> Option<Self::Event>;

    /// Called after a push dropped the oldest bytes.
    fn on_overflow(&mut self) {}

    /// Called by [`Codec::clear`] to forget protocol state.
    fn on_clear(&mut self) {}

    /// Feeds received bytes; after [`Codec::finish`], pushing continues the stream.
    fn push(&mut self, bytes: &[u8]) {
        if self.queue_mut().push(bytes) > 0 {
            self.on_overflow();
        }
    }

    /// Marks the end of the stream (or an idle line): remaining bytes are decoded or reported.
    fn finish(&mut self) {
        self.queue_mut().finish();
    }

    /// Drops buffered bytes and pending events without reporting them.
    fn clear(&mut self) {
        self.queue_mut().clear();
        self.on_clear();
    }

    /// Bytes buffered and not yet decoded.
    fn buffered(&self) -> usize {
        self.queue().buffered()
    }

    /// Frames decoded successfully.
    fn frames(&self) -> u64 {
        self.queue().stats().frames
    }

    /// Error events produced.
    fn errors(&self) -> u64 {
        self.queue().stats().errors
    }

    /// Bytes not part of any accepted frame.
    fn bytes_skipped(&self) -> u64 {
        self.queue().stats().skipped
    }

    /// Resets `frames`, `errors` and `bytes_skipped` to zero.
    fn reset_counters(&mut self) {
        self.queue_mut().reset_counters();
    }

    /// Takes every event decodable now.
    fn drain_events(&mut self, out: &mut Vec<Self::Event>) {
        out.extend(std::iter::from_fn(|| self.next_event()));
    }
}

/// Decodes a complete byte string of any length with `codec`: pushed in pieces well below
/// `max_buffer` with the events drained after each, then finished.
pub fn decode_all<C: Codec>(mut codec: C, max_buffer: usize, bytes: &[u8]) -> Vec<C::Event> {
    let mut out = Vec::new();
    for piece in bytes.chunks((max_buffer / 16).max(1)) {
        codec.push(piece);
        codec.drain_events(&mut out);
    }
    codec.finish();
    codec.drain_events(&mut out);
    out
}

/// Three-valued answer: yes, no (with why), or "cannot tell until more bytes arrive".
pub(crate) enum Check<T, R> {
    Yes(T),
    No(R),
    More,
}

/// What to do at the front of the buffer.
pub(crate) enum Decision<E, R> {
    Accept(usize, E),
    /// Reject with the number of bytes to skip, or `None` to scan for the next start.
    Reject(R, Option<usize>),
    More,
}

/// The outcome of one resynchronising step.
pub(crate) enum Step<E, R> {
    /// A frame of this length.
    Accept(usize, E),
    /// Bytes to skip, and why.
    Reject(R, usize),
    /// Wait for bytes; the scan may resume at the hint.
    More { scan_hint: usize },
}

/// One step of a framed decoder over `len` unconsumed bytes: the front's decision, and when
/// it is rejected without a length, a scan (from `scan_hint`, at most `max_skip` bytes) for
/// the next position where a frame could start.
pub(crate) fn resync_step<E, R>(
    (len, fin): (usize, bool),
    scan_hint: usize,
    max_skip: usize,
    decide: impl FnOnce() -> Decision<E, R>,
    mut start_at: impl FnMut(usize) -> Check<(), R>,
) -> Step<E, R> {
    if len == 0 {
        return Step::More { scan_hint };
    }
    match decide() {
        Decision::More => Step::More { scan_hint },
        Decision::Accept(len, event) => Step::Accept(len, event),
        Decision::Reject(reason, Some(skip)) => Step::Reject(reason, skip),
        Decision::Reject(reason, None) => {
            let limit = len.min(max_skip);
            let mut r = scan_hint.max(1);
            while r < limit {
                match start_at(r) {
                    Check::Yes(()) => return Step::Reject(reason, r),
                    Check::More => return Step::More { scan_hint: r },
                    Check::No(_) => r += 1,
                }
            }
            if limit == max_skip || fin {
                Step::Reject(reason, limit)
            } else {
                Step::More { scan_hint: r }
            }
        }
    }
}

/// The two [`Codec`] accessors of a decoder that keeps its [`ByteQueue`] in a field.
macro_rules! queue_in_field {
    ($field:ident) => {
        fn queue(&self) -> &$crate::codec::ByteQueue {
            &self.$field
        }

        fn queue_mut(&mut self) -> &mut $crate::codec::ByteQueue {
            &mut self.$field
        }
    };
}
pub(crate) use queue_in_field;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overflow_drops_the_oldest_bytes_and_counts_one_error() {
        let mut q = ByteQueue::new(8);
        assert_eq!(q.push(b"0123456789"), 2);
        assert_eq!(q.push(b"ab"), 2);
        assert_eq!(q.data(), b"456789ab");
        assert_eq!(q.take_overflow(), Some(4));
        assert_eq!(q.take_overflow(), None);
        assert_eq!(q.stats(), Stats { frames: 0, errors: 1, skipped: 4 });
        q.accept(3);
        q.reject(2);
        assert_eq!(q.data(), b"9ab");
        assert_eq!(q.stats(), Stats { frames: 1, errors: 2, skipped: 6 });
        q.reset_counters();
        assert_eq!(q.stats(), Stats::default());
    }

    #[test]
    fn empty_push_keeps_the_end_mark_and_compaction_keeps_the_data() {
        let mut q = ByteQueue::new(1 << 16);
        q.push(&[7; 5000]);
        q.consume(4999);
        q.finish();
        q.push(&[]);
        assert!(q.fin());
        q.push(&[8]);
        assert!(!q.fin());
        assert_eq!(q.data(), &[7, 8]);
        q.clear();
        assert_eq!(q.buffered(), 0);
    }
}
