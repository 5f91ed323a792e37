//! The read loop every serial device shares: raw bytes kept, decoded events handed to the
//! device, stalls and failures turned into gaps, and the port reopened with backoff.

use std::time::{Duration, Instant};

use super::device::DeviceContext;
use super::gaps::GapTracker;
use super::streams::{StreamId, WriterGone};

/// How long a silent port is tolerated before it is reopened.
pub const RECONNECT_AFTER: Duration = Duration::from_secs(1);
const BACKOFF_MIN: Duration = Duration::from_millis(100);
const BACKOFF_MAX: Duration = Duration::from_secs(2);

/// A device's port and codec, as the loop needs them.
pub trait SerialLink: Send {
    type Event;
    /// Opens (or reopens) the port and configures the device (not streaming yet).
    fn connect(&mut self) -> Result<(), String>;
    /// Starts streaming (when the device thread is ready to read, so nothing piles up).
    fn start(&mut self) -> Result<(), String>;
    fn connected(&self) -> bool;
    /// Raw bytes; 0 on a read timeout.
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize>;
    /// Feeds bytes to the codec and appends what it decoded.
    fn decode(&mut self, data: &[u8], events: &mut Vec<Self::Event>);
    /// The line was idle: lets the codec give up on a partial packet.
    fn idle(&mut self, events: &mut Vec<Self::Event>);
    /// Drops the port after a failure.
    fn disconnect(&mut self);
    /// Stops streaming at the end of the session (best effort).
    fn stop(&mut self);
}

/// What a handled event was.
pub enum Handled {
    /// A sample reached the writer (data flows: closes a gap).
    Sample,
    Other,
}

/// Runs until the session stops or the writer is gone. `handle` turns one event into
/// samples; it is called with the host receive time of the read that produced it.
pub fn run<L: SerialLink>(
    link: &mut L,
    ctx: &mut DeviceContext,
    raw: Option<StreamId>,
    gaps: &mut GapTracker,
    gap_stream: StreamId,
    mut handle: impl FnMut(&mut DeviceContext, L::Event, u64) -> Result<Handled, WriterGone>,
) -> Vec<super::gaps::Gap> {
    let mut closed = Vec::new();
    let mut buf = vec![0u8; 8192];
    let mut events = Vec::new();
    let mut offset = 0u64;
    let mut backoff = BACKOFF_MIN;
    let mut last_bytes = Instant::now();
    if let Err(e) = link.start() {
        tracing::error!(device = %ctx.name, "start streaming: {e}; reconnecting");
        gaps.on_disconnect(ctx.clock.now_ns(), format!("start streaming: {e}"));
        link.disconnect();
    }
    let result: Result<(), WriterGone> = (|| {
        while !ctx.stopped() {
            if !link.connected() {
                std::thread::sleep(backoff);
                backoff = (backoff * 2).min(BACKOFF_MAX);
                match link.connect().and_then(|()| link.start()) {
                    Ok(()) => {
                        tracing::warn!(device = %ctx.name, "reconnected");
                        backoff = BACKOFF_MIN;
                        last_bytes = Instant::now();
                    }
                    Err(e) => tracing::debug!(device = %ctx.name, "reconnect failed: {e}"),
                }
                continue;
            }
            let n = match link.read(&mut buf) {
                Ok(n) => n,
                Err(e) => {
                    tracing::error!(device = %ctx.name, "serial read: {e}; reconnecting");
                    gaps.on_disconnect(ctx.clock.now_ns(), format!("serial read: {e}"));
                    link.disconnect();
                    continue;
                }
            };
            let host_ns = ctx.clock.now_ns();
            events.clear();
            if n == 0 {
                link.idle(&mut events);
                if gaps.on_idle(host_ns) {
                    tracing::warn!(device = %ctx.name, "no data: stalled");
                }
                if last_bytes.elapsed() > RECONNECT_AFTER {
                    tracing::error!(device = %ctx.name, "silent for {} ms; reconnecting", RECONNECT_AFTER.as_millis());
                    gaps.on_disconnect(host_ns, "port silent".into());
                    link.disconnect();
                }
            } else {
                last_bytes = Instant::now();
                if let Some(raw) = raw {
                    ctx.send_raw(raw, host_ns, offset, &buf[..n])?;
                }
                offset += n as u64;
                link.decode(&buf[..n], &mut events);
            }
            for ev in events.drain(..) {
                if let Handled::Sample = handle(ctx, ev, host_ns)? {
                    if let Some(gap) = gaps.on_data(host_ns) {
                        ctx.send_gap(gap_stream, &gap)?;
                        closed.push(gap);
                    }
                }
            }
        }
        Ok(())
    })();
    if result.is_err() {
        tracing::debug!(device = %ctx.name, "writer gone; device thread ends");
    }
    link.stop();
    if let Some(gap) = gaps.finish(ctx.clock.now_ns()) {
        let _ = ctx.send_gap(gap_stream, &gap);
        closed.push(gap);
    }
    closed
}
