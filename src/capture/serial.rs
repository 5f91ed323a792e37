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
use firmware_host::emu::{LineTiming, TruthLog};
use firmware_host::link::Link;
use serialport::TTYPort;

use super::device::{DeviceContext, DeviceReport, StreamDecl, TruthChannel, TRUTH_STREAM};
use super::gaps::{Gap, GapTracker};
use super::streams::{StreamId, WriterGone};
use super::CaptureError;
use crate::clock::{ClockFit, ClockMap, LatencyModel};
use crate::config::EmulatorSettings;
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

    /// Feeds bytes to the codec (`None`: the line was idle) and appends what it decoded,
    /// each event with the bytes still buffered after it (where in the stream it ended).
    fn decode(&mut self, data: Option<&[u8]>, events: &mut Vec<(<P::Codec as Codec>::Event, usize)>) {
        let Some(d) = self.driver.as_mut() else { return };
        let decoder = d.decoder_mut();
        match data {
            Some(bytes) => decoder.push(bytes),
            None if P::Codec::FINISH_WHEN_IDLE => decoder.finish(),
            None => return,
        }
        while let Some(ev) = decoder.next_event() {
            events.push((ev, decoder.buffered()));
        }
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

/// Where an event arrived: the device's context and gaps, and the host receive time of its
/// last byte.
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

/// When the recent reads arrived, by where they ended in the byte stream: an event's
/// receipt is the arrival of its last byte, which may be a read or two before the codec
/// could decide on it (the glove's codec waits for the next packet's first byte when a
/// sample holds a header-like `0x80`). Bytes that came after an event's last byte in
/// the same read were on the wire after it, one byte time each, so the event's receipt
/// is the read's minus their transmission: two frames delivered by one late read are then
/// not given one receipt (and, bounded by it, one stamp).
struct Receipts {
    /// (stream offset after the read, host receive time), oldest first.
    reads: std::collections::VecDeque<(u64, u64)>,
    /// Transmission time of one byte on the line (8N1 at the configured baud).
    byte_ns: u64,
    /// The last receipt given: receipts never go back (see [`Receipts::of`]).
    last_ns: u64,
}

impl Receipts {
    const KEPT: usize = 64;

    fn new(baud: u32) -> Self {
        let byte_ns = u64::from(LatencyModel::BITS_8N1) * 1_000_000_000 / u64::from(baud.max(1));
        Receipts { reads: std::collections::VecDeque::with_capacity(Self::KEPT), byte_ns, last_ns: 0 }
    }

    fn read(&mut self, end_offset: u64, host_ns: u64) {
        if self.reads.len() == Self::KEPT {
            self.reads.pop_front();
        }
        self.reads.push_back((end_offset, host_ns));
    }

    /// The receive time of the byte before `end_offset`: the first read that reached it
    /// (the oldest kept when it came before them, e.g. read by the driver while starting),
    /// less the transmission of the bytes that read brought after it; never before the last
    /// receipt given. Each is an upper bound of its byte's arrival, and a later byte arrived
    /// later: a receipt computed from a later read can come out earlier than one already
    /// given (that read's bytes came faster than the line rate, from a buffer), and is then
    /// raised to it, which keeps it an upper bound and keeps `log_time` in order.
    fn of(&mut self, end_offset: u64) -> Option<u64> {
        let read = self.reads.iter().find(|(end, _)| *end >= end_offset).or(self.reads.front());
        let receipt = read.map(|&(end, host_ns)| {
            let after = end.saturating_sub(end_offset);
            host_ns.saturating_sub(after.saturating_mul(self.byte_ns)).max(self.last_ns)
        })?;
        self.last_ns = receipt;
        Some(receipt)
    }
}

/// Raw bytes waiting to be written as one `RawBytes` message: a serial line paced at its
/// baud (and a USB adapter's 1 ms frames) delivers a read every millisecond or so, and one
/// message per read would multiply the raw channel's messages, the writer's work and the
/// file's overhead by the read rate. A chunk is written once it holds [`RAW_CHUNK_BYTES`] or
/// its first byte is [`RAW_CHUNK_AGE`] old, stamped with the receipt of its last read;
/// offsets keep the stream contiguous.
struct RawChunk {
    offset: u64,
    data: Vec<u8>,
    since: Option<Instant>,
    last_ns: u64,
}

/// Most bytes kept before a raw chunk is written.
pub const RAW_CHUNK_BYTES: usize = 4096;
/// Longest a raw byte waits before its chunk is written.
pub const RAW_CHUNK_AGE: Duration = Duration::from_millis(10);

impl RawChunk {
    fn new() -> Self {
        RawChunk { offset: 0, data: Vec::with_capacity(RAW_CHUNK_BYTES), since: None, last_ns: 0 }
    }

    /// Bytes read at `host_ns`, starting at stream offset `offset`.
    fn push(&mut self, offset: u64, bytes: &[u8], host_ns: u64) {
        if self.since.is_none() {
            self.offset = offset;
            self.since = Some(Instant::now());
        }
        self.data.extend_from_slice(bytes);
        self.last_ns = host_ns;
    }

    /// Writes the chunk when it is full or old enough (`force`: whatever it holds).
    fn flush(&mut self, ctx: &mut DeviceContext, stream: StreamId, force: bool) -> Result<(), WriterGone> {
        let Some(since) = self.since else { return Ok(()) };
        if !force && self.data.len() < RAW_CHUNK_BYTES && since.elapsed() < RAW_CHUNK_AGE {
            return Ok(());
        }
        self.since = None;
        let sent = ctx.send_raw(stream, self.last_ns, self.offset, &self.data);
        self.data.clear();
        sent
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
    let mut receipts = Receipts::new(port.baud);
    let mut chunk = RawChunk::new();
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
            if let Some(raw) = raw {
                chunk.flush(ctx, raw, false)?;
            }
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
                if raw.is_some() {
                    chunk.push(offset, &buf[..n], host_ns);
                }
                offset += n as u64;
                receipts.read(offset, host_ns);
                port.decode(Some(&buf[..n]), &mut events);
            }
            for (ev, buffered) in events.drain(..) {
                let end = offset.saturating_sub(buffered as u64);
                let host_ns = receipts.of(end).unwrap_or(host_ns).min(host_ns);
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
    if let Some(raw) = raw {
        let _ = chunk.flush(ctx, raw, true);
    }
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
    /// A fit of the counter named `counter` (in the clock messages) for a device of this
    /// latency, refits sent on `stream`.
    pub fn new(stream: StreamId, counter: &'static str, latency: LatencyModel) -> Self {
        CounterClock { fit: ClockFit::with_latency(latency), stream, counter }
    }

    /// Adds a point; returns the estimated acquisition time of `device_ns`, never later
    /// than `host_ns` minus the modelled minimum latency.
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
        Ok(self.fit.stamp_bounded(device_ns, host_ns))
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

    /// Streaming started again (after a reconnection): the index counts from `first`
    /// (the samples the driver took while starting), and the fit starts over.
    pub fn restart(&mut self, first: u64) {
        self.index = first;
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

/// The emulated line `[devices.emulator]` describes for a device at `baud` that takes
/// `processing` per sample: paced, with its jitter and extra delay; `None` with
/// `latency = false` (bytes at once, as before).
pub fn line_timing(
    settings: &EmulatorSettings,
    baud: u32,
    processing: Duration,
    seed: u64,
) -> Option<LineTiming> {
    settings.latency.then(|| LineTiming {
        baud,
        processing,
        jitter: Duration::from_secs_f64(settings.jitter_us.max(0.0) / 1e6),
        extra_delay: Duration::from_secs_f64(settings.extra_delay_ms.max(0.0) / 1e3),
        seed,
    })
}

/// Refuses a rate the line cannot carry: `frame_bytes` per sample at `rate_hz` is
/// `frame_bytes × 10 × rate_hz` bit/s on an 8N1 line, which must fit `baud` (the real
/// device could not send more; samples would be lost). Warns above 90 % of the line.
pub fn check_line_rate(
    name: &str,
    what: &str,
    frame_bytes: usize,
    rate_hz: f64,
    baud: u32,
) -> Result<(), CaptureError> {
    let needed = frame_bytes as f64 * f64::from(LatencyModel::BITS_8N1) * rate_hz;
    let share = needed / f64::from(baud.max(1));
    if share > 1.0 {
        let most = f64::from(baud) / (frame_bytes as f64 * f64::from(LatencyModel::BITS_8N1));
        return Err(CaptureError::Device {
            device: name.to_string(),
            message: format!(
                "{what} of {frame_bytes} bytes at {rate_hz} Hz need {needed:.0} bit/s (8N1), more than \
                 the {baud} baud configured: the device cannot send that (at most {most:.0} Hz); \
                 configure a higher `baud` on the device and here, or a lower `rate_hz`"
            ),
        });
    }
    if share > 0.9 {
        tracing::warn!(
            device = name,
            "{what} of {frame_bytes} bytes at {rate_hz} Hz use {:.0} % of {baud} baud",
            share * 100.0
        );
    }
    Ok(())
}

/// The truth log to hand the emulator, when `[devices.emulator] truth = true`.
pub fn truth_log(emulated: bool, settings: &EmulatorSettings) -> Option<TruthLog> {
    (emulated && settings.truth).then(TruthLog::new)
}

/// Declares `/<name>/truth` when there is a truth log; returns the stream's index.
pub fn declare_truth(streams: &mut Vec<StreamDecl>, truth: Option<&TruthLog>) -> Option<usize> {
    truth.map(|_| {
        streams.push(TRUTH_STREAM);
        streams.len() - 1
    })
}

/// The truth channel of a running device (its log and declared stream).
pub fn truth_channel(ctx: &DeviceContext, truth: Option<(TruthLog, usize)>) -> Option<TruthChannel> {
    truth.map(|(log, index)| TruthChannel { log, stream: ctx.stream(index) })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{Config, DeviceKind};

    #[test]
    fn a_rate_the_line_cannot_carry_is_refused_with_the_numbers() {
        // Six Liberty stations at 240 Hz need 662400 bit/s: 921600 carries them, 115200 not.
        let frame = 6 * firmware_host::liberty::DRIVER_RECORD_LEN;
        assert_eq!(frame, 276);
        assert!(check_line_rate("tracker", "frames", frame, 240.0, 921_600).is_ok());
        let err = check_line_rate("tracker", "frames", frame, 240.0, 115_200).unwrap_err().to_string();
        assert!(
            err.contains("662400 bit/s") && err.contains("115200 baud") && err.contains("at most 42 Hz"),
            "{err}"
        );
    }

    #[test]
    fn the_default_devices_fit_their_lines_and_have_their_latency() {
        let config = Config::embedded().unwrap();
        for d in &config.devices {
            match &d.kind {
                DeviceKind::Liberty(c) => {
                    let frame = c.stations.len() * firmware_host::liberty::DRIVER_RECORD_LEN;
                    check_line_rate(&d.name, "frames", frame, c.rate_hz, c.baud).unwrap();
                    let m = super::super::liberty::latency_model(c.stations.len(), c.baud);
                    assert_eq!(m.describe(), "processing 3.500 ms + transmission 2.995 ms = 6.495 ms");
                }
                DeviceKind::Glove5dt(c) => {
                    check_line_rate(&d.name, "samples", 9, c.rate_hz, c.baud).unwrap();
                    let m = super::super::glove::latency_model(c.baud);
                    assert_eq!(m.describe(), "processing 1.000 ms + transmission 4.688 ms = 5.688 ms");
                }
                DeviceKind::Forceboard(c) => {
                    let n = c.channels.len();
                    check_line_rate(
                        &d.name,
                        "lines",
                        firmware_host::forceboard::longest_line_len(n),
                        c.rate_hz,
                        c.baud,
                    )
                    .unwrap();
                    let m = super::super::force::latency_model(n, c.baud);
                    assert_eq!(m.describe(), "processing 0.500 ms + transmission 0.694 ms = 1.194 ms");
                }
                _ => {}
            }
        }
    }

    #[test]
    fn receipts_give_an_event_the_read_its_last_byte_came_in() {
        // 1 000 000 baud: 10 µs a byte.
        let mut r = Receipts::new(1_000_000);
        r.read(9, 100_000);
        r.read(10, 200_000);
        r.read(18, 300_000);
        assert_eq!(r.of(9), Some(100_000), "a sample decided only when the next byte came");
        assert_eq!(r.of(18), Some(300_000));
        assert_eq!(r.of(0), Some(300_000), "never before the last receipt given");
        let mut r = Receipts::new(1_000_000);
        r.read(9, 100_000);
        assert_eq!(r.of(0), Some(10_000), "nine bytes came after it in the read");
    }

    #[test]
    fn receipts_never_go_back_when_a_later_read_brings_bytes_faster_than_the_line() {
        // 10 µs a byte; the second read came 5 µs after the first with 10 more bytes.
        let mut r = Receipts::new(1_000_000);
        r.read(1000, 1_000_000);
        r.read(1010, 1_005_000);
        let first = r.of(1000).unwrap();
        let second = r.of(1005).unwrap();
        assert_eq!(first, 1_000_000);
        assert!(second >= first, "{second} < {first}");
    }

    #[test]
    fn frames_delivered_by_one_read_get_receipts_a_frame_time_apart() {
        // A late read brings three 276-byte Liberty frames at 921600 baud at once.
        let mut r = Receipts::new(921_600);
        r.read(3 * 276, 50_000_000);
        let byte_ns = 10 * 1_000_000_000 / 921_600;
        let got: Vec<u64> = (1..=3).map(|k| r.of(k * 276).unwrap()).collect();
        assert_eq!(got, vec![50_000_000 - 2 * 276 * byte_ns, 50_000_000 - 276 * byte_ns, 50_000_000]);
        let mut fit = ClockFit::with_latency(LatencyModel::serial(276, 921_600, 3_500_000));
        let stamps: Vec<u64> = (0..3)
            .map(|k| {
                let device = k as i64 * 4_166_667;
                fit.add(device, got[k]);
                fit.stamp_bounded(device, got[k])
            })
            .collect();
        assert!(stamps.windows(2).all(|w| w[1] >= w[0] + 276 * byte_ns), "stamps {stamps:?}");
    }
}
