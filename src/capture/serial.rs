//! The read loop every serial device (Liberty, glove, force board) shares: raw bytes kept,
//! decoded events handed to the device's [`Handler`], stalls and failures turned into gaps,
//! decode errors counted, and the port reopened with backoff.
//!
//! Reconnect policy: a read error, or a port silent for [`RECONNECT_AFTER`], closes the
//! port and records a gap; the port is then reopened and the device configured and started
//! again, [`BACKOFF_MIN`] after the failure and doubling up to [`BACKOFF_MAX`] between
//! attempts (an unplugged USB adapter comes back under the same path, by udev name or by
//! the emulator's symlink).

use std::ops::DerefMut;
use std::time::{Duration, Instant};

use firmware_host::codec::Codec;
use firmware_host::link::Link;
use serialport::TTYPort;

use super::device::{DeviceContext, DeviceReport, StreamDecl};
use super::gaps::{Gap, GapTracker};
use super::streams::{StreamId, WriterGone};
use super::CaptureError;
use crate::clock::{ClockFit, ClockFitParams, ClockMap};
use crate::encoding::MessageType;

/// How long a silent port is tolerated before it is reopened.
pub const RECONNECT_AFTER: Duration = Duration::from_secs(1);
/// Wait before the first reopening attempt.
pub const BACKOFF_MIN: Duration = Duration::from_millis(100);
/// Longest wait between reopening attempts.
pub const BACKOFF_MAX: Duration = Duration::from_secs(2);

/// A serial device's protocol, as the loop needs it: how to bring the device up on a port.
pub trait Protocol: Send {
    type Codec: Codec + Send;
    type Driver: DerefMut<Target = Link<TTYPort, Self::Codec>> + Send;
    /// Opens the port and configures the device (not streaming yet).
    fn connect(&mut self, port: &str, baud: u32) -> Result<Self::Driver, String>;
    /// Starts streaming (`port` is the path, for messages).
    fn start(&mut self, port: &str, driver: &mut Self::Driver) -> Result<(), String>;
    /// Stops streaming.
    fn stop(&mut self, driver: &mut Self::Driver) -> Result<(), String>;
}

/// A device's port: its path, the protocol, and the driver while connected.
pub struct SerialPort<P: Protocol> {
    pub path: String,
    baud: u32,
    pub protocol: P,
    driver: Option<P::Driver>,
}

impl<P: Protocol> SerialPort<P> {
    /// Opens and configures the device now (so that `open` fails when it does not answer).
    pub fn open(path: String, baud: u32, mut protocol: P) -> Result<Self, String> {
        let driver = protocol.connect(&path, baud)?;
        Ok(SerialPort { path, baud, protocol, driver: Some(driver) })
    }

    fn connected(&self) -> bool {
        self.driver.is_some()
    }

    /// Starts streaming; a failure closes the port.
    fn start(&mut self) -> Result<(), String> {
        let Some(d) = self.driver.as_mut() else { return Err("not connected".into()) };
        let started = self.protocol.start(&self.path, d);
        if started.is_err() {
            self.driver = None;
        }
        started
    }

    /// Reopens, configures and starts.
    fn reconnect(&mut self) -> Result<(), String> {
        self.driver = Some(self.protocol.connect(&self.path, self.baud)?);
        self.start()
    }

    /// Raw bytes; 0 on a read timeout.
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        match self.driver.as_mut() {
            Some(d) => d.read_available(buf),
            None => Ok(0),
        }
    }

    /// Feeds bytes to the codec (`None`: the line was idle) and appends what it decoded.
    fn decode(&mut self, data: Option<&[u8]>, events: &mut Vec<<P::Codec as Codec>::Event>) {
        let Some(d) = self.driver.as_mut() else { return };
        let decoder = d.decoder_mut();
        match data {
            Some(bytes) => decoder.push(bytes),
            None if P::Codec::FINISH_WHEN_IDLE => decoder.finish(),
            None => return,
        }
        decoder.drain_events(events);
    }

    /// Stops streaming at the end of the session (best effort).
    fn stop(&mut self) {
        if let Some(d) = self.driver.as_mut() {
            if let Err(e) = self.protocol.stop(d) {
                tracing::warn!(port = %self.path, "stopping the stream: {e}");
            }
        }
    }
}

/// The gaps of one device: the tracker, the stream they are counted on, the closed ones.
pub struct Gaps {
    tracker: GapTracker,
    stream: StreamId,
    closed: Vec<Gap>,
}

impl Gaps {
    /// Gaps of a device sampling every `period_ns`, logged against `stream`.
    pub fn new(period_ns: f64, stream: StreamId) -> Self {
        Gaps { tracker: GapTracker::new(period_ns, 5.0), stream, closed: Vec::new() }
    }

    /// Data arrived at `host_ns`: closes an open gap; returns whether one was closed.
    pub fn on_data(&mut self, ctx: &mut DeviceContext, host_ns: u64) -> Result<bool, WriterGone> {
        match self.tracker.on_data(host_ns) {
            Some(gap) => self.close(ctx, gap).map(|()| true),
            None => Ok(false),
        }
    }

    /// `missing` samples were skipped between two stamps.
    pub fn skipped(
        &mut self,
        ctx: &mut DeviceContext,
        start_ns: u64,
        end_ns: u64,
        missing: u64,
    ) -> Result<(), WriterGone> {
        let gap = self.tracker.skipped(start_ns, end_ns, missing);
        self.close(ctx, gap)
    }

    fn close(&mut self, ctx: &mut DeviceContext, gap: Gap) -> Result<(), WriterGone> {
        ctx.send_gap(self.stream, &gap)?;
        self.closed.push(gap);
        Ok(())
    }
}

/// What a handled event was.
pub enum Outcome {
    /// Handled (a sample sent, or nothing to do).
    Done,
    /// Data that could not be used: counted as a decode error on the gap stream.
    DecodeError(String),
}

/// Where an event arrived: the device's context and gaps, and the host receive time of the
/// read that produced it.
pub struct Arrival<'a> {
    pub ctx: &'a mut DeviceContext,
    pub gaps: &'a mut Gaps,
    pub host_ns: u64,
}

impl Arrival<'_> {
    /// Data flowed: closes an open gap; returns whether one was closed.
    pub fn data_flows(&mut self) -> Result<bool, WriterGone> {
        self.gaps.on_data(self.ctx, self.host_ns)
    }
}

/// A serial device's use of its events.
pub trait Handler<E> {
    /// Turns one event into samples.
    fn handle(&mut self, at: &mut Arrival<'_>, ev: E) -> Result<Outcome, WriterGone>;
    /// The port was closed after a failure.
    fn disconnected(&mut self) {}
    /// The port was reopened.
    fn reconnected(&mut self) {}
    /// The session ends (before streaming is stopped).
    fn end(&mut self, _ctx: &mut DeviceContext, _gaps: &mut Gaps) -> Result<(), WriterGone> {
        Ok(())
    }
}

/// What the loop counted.
pub struct LoopReport {
    pub decode_errors: u64,
    pub gaps: Vec<Gap>,
}

impl LoopReport {
    /// The device's report, with the samples it sent and its clock.
    pub fn device_report(self, samples: u64, clock: &CounterClock) -> DeviceReport {
        DeviceReport {
            samples,
            decode_errors: self.decode_errors,
            gaps: self.gaps,
            final_clock: clock.final_clock(),
            ..DeviceReport::default()
        }
    }
}

/// Runs until the session stops or the writer is gone.
pub fn run<P: Protocol, H: Handler<<P::Codec as Codec>::Event>>(
    port: &mut SerialPort<P>,
    ctx: &mut DeviceContext,
    raw: Option<StreamId>,
    mut gaps: Gaps,
    handler: &mut H,
) -> LoopReport {
    let mut decode_errors = 0u64;
    let mut buf = vec![0u8; 8192];
    let mut events = Vec::new();
    let mut offset = 0u64;
    let mut backoff = BACKOFF_MIN;
    let mut last_bytes = Instant::now();
    if let Err(e) = port.start() {
        let why = format!("start streaming: {e}");
        tracing::error!(device = %ctx.name, "{why}; reconnecting");
        close(port, &mut gaps, handler, ctx.clock.now_ns(), why);
    }
    let result: Result<(), WriterGone> = (|| {
        while !ctx.stopped() {
            if !port.connected() {
                std::thread::sleep(backoff);
                backoff = (backoff * 2).min(BACKOFF_MAX);
                match port.reconnect() {
                    Ok(()) => {
                        tracing::warn!(device = %ctx.name, "reconnected");
                        handler.reconnected();
                        backoff = BACKOFF_MIN;
                        last_bytes = Instant::now();
                    }
                    Err(e) => tracing::debug!(device = %ctx.name, "reconnect failed: {e}"),
                }
                continue;
            }
            let n = match port.read(&mut buf) {
                Ok(n) => n,
                Err(e) => {
                    let why = format!("serial read: {e}");
                    tracing::error!(device = %ctx.name, "{why}; reconnecting");
                    close(port, &mut gaps, handler, ctx.clock.now_ns(), why);
                    continue;
                }
            };
            let host_ns = ctx.clock.now_ns();
            events.clear();
            if n == 0 {
                port.decode(None, &mut events);
                if gaps.tracker.on_idle(host_ns) {
                    tracing::warn!(device = %ctx.name, "no data: stalled");
                }
                if last_bytes.elapsed() > RECONNECT_AFTER {
                    tracing::error!(device = %ctx.name, "silent for {} ms; reconnecting", RECONNECT_AFTER.as_millis());
                    close(port, &mut gaps, handler, host_ns, "port silent".into());
                }
            } else {
                last_bytes = Instant::now();
                if let Some(raw) = raw {
                    ctx.send_raw(raw, host_ns, offset, &buf[..n])?;
                }
                offset += n as u64;
                port.decode(Some(&buf[..n]), &mut events);
            }
            for ev in events.drain(..) {
                let mut at = Arrival { ctx, gaps: &mut gaps, host_ns };
                if let Outcome::DecodeError(what) = handler.handle(&mut at, ev)? {
                    decode_errors += 1;
                    ctx.count_decode_errors(gaps.stream, 1);
                    tracing::debug!(device = %ctx.name, "decode error: {what}");
                }
            }
        }
        Ok(())
    })();
    if result.is_err() {
        tracing::debug!(device = %ctx.name, "writer gone; device thread ends");
    }
    // The writer may already be gone; what the handler still holds is then lost with it.
    let _ = handler.end(ctx, &mut gaps);
    port.stop();
    if let Some(gap) = gaps.tracker.finish(ctx.clock.now_ns()) {
        let _ = ctx.send_gap(gaps.stream, &gap);
        gaps.closed.push(gap);
    }
    LoopReport { decode_errors, gaps: gaps.closed }
}

/// Drops the port after a failure, opening a gap.
fn close<P: Protocol, E>(
    port: &mut SerialPort<P>,
    gaps: &mut Gaps,
    handler: &mut impl Handler<E>,
    now_ns: u64,
    why: String,
) {
    port.driver = None;
    gaps.tracker.on_disconnect(now_ns, why);
    handler.disconnected();
}

/// The clock fit of a device counter, each refit logged on the device's clock stream.
pub struct CounterClock {
    fit: ClockFit,
    stream: StreamId,
    counter: &'static str,
}

impl CounterClock {
    /// A fit of the counter named `counter` (in the clock messages), refits sent on `stream`.
    pub fn new(stream: StreamId, counter: &'static str) -> Self {
        CounterClock { fit: ClockFit::new(ClockFitParams::default()), stream, counter }
    }

    /// Adds a point; returns the estimated acquisition time of `device_ns` (or `host_ns`
    /// while the fit has too few points).
    pub fn stamp(
        &mut self,
        ctx: &mut DeviceContext,
        device_ns: i64,
        host_ns: u64,
    ) -> Result<u64, WriterGone> {
        if self.fit.add(device_ns, host_ns) {
            if let Some(map) = self.fit.map() {
                ctx.send_clock(self.stream, self.counter, &map, host_ns)?;
            }
        }
        Ok(self.fit.stamp(device_ns).unwrap_or(host_ns))
    }

    /// The final model, for the catalog.
    pub fn final_clock(&self) -> Option<(String, ClockMap)> {
        self.fit.map().map(|m| (self.counter.to_string(), m))
    }
}

/// The clock of a device without a counter: the sample index since streaming started over
/// the configured rate (a lost packet shows as a skip in the fit's residuals, not as a gap).
pub struct IndexClock {
    pub clock: CounterClock,
    period_ns: f64,
    /// Samples so far.
    pub index: u64,
}

impl IndexClock {
    pub fn new(clock: CounterClock, period_ns: f64) -> Self {
        IndexClock { clock, period_ns, index: 0 }
    }

    /// The next sample's index and stamp.
    pub fn next(&mut self, ctx: &mut DeviceContext, host_ns: u64) -> Result<(u64, u64), WriterGone> {
        let (index, period_ns) = (self.index, self.period_ns);
        let device_ns = (index as f64 * period_ns).round() as i64;
        let stamp = self.clock.stamp(ctx, device_ns, host_ns)?;
        self.index += 1;
        Ok((index, stamp))
    }

    /// The device's report: the loop's counts, the samples and the final clock.
    pub fn report(&self, done: LoopReport) -> DeviceReport {
        done.device_report(self.index, &self.clock)
    }
}

/// The port to open: the emulator's link when one runs, else the configured port.
pub fn port_path(
    name: &str,
    emulator_link: Option<&std::path::Path>,
    configured: Option<&String>,
) -> Result<String, CaptureError> {
    match (emulator_link, configured) {
        (Some(link), _) => Ok(link.display().to_string()),
        (None, Some(p)) => Ok(p.clone()),
        (None, None) => {
            Err(CaptureError::Device { device: name.to_string(), message: "no port configured".into() })
        }
    }
}

/// The device's streams, with `/<name>/raw` last when raw bytes are kept.
pub fn streams(mut streams: Vec<StreamDecl>, raw: bool) -> Vec<StreamDecl> {
    if raw {
        streams.push(StreamDecl { suffix: "raw", message_type: MessageType::RawBytes });
    }
    streams
}
