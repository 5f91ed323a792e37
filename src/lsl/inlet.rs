//! The inlet side: finding streams, reading a stream's feed, measuring its clock offset.

use std::collections::BTreeMap;
use std::io::{Read, Write};
use std::net::{IpAddr, Ipv4Addr, SocketAddr, TcpStream, UdpSocket};
use std::time::{Duration, Instant};

use super::protocol::{self, ProtocolError, Sample, StreamInfo};
use super::{local_clock, BASE_PORT, MULTICAST_GROUPS, MULTICAST_PORT, PORT_RANGE};

#[derive(Debug, thiserror::Error)]
pub enum InletError {
    #[error("LSL {what}: {source}")]
    Io { what: &'static str, source: std::io::Error },
    #[error("LSL feed of {stream:?}: {source}")]
    Protocol { stream: String, source: ProtocolError },
    #[error("LSL feed of {stream:?}: {message}")]
    Feed { stream: String, message: String },
}

/// Where discovery queries go: the multicast groups and broadcast on port 16571, and each
/// known peer on 16571 and every port of the range (liblsl's unicast wave).
pub fn query_targets(known_peers: &[IpAddr]) -> Vec<SocketAddr> {
    let mut v: Vec<SocketAddr> =
        MULTICAST_GROUPS.iter().map(|g| SocketAddr::new(IpAddr::V4(*g), MULTICAST_PORT)).collect();
    v.push(SocketAddr::new(IpAddr::V4(Ipv4Addr::BROADCAST), MULTICAST_PORT));
    for peer in known_peers {
        v.push(SocketAddr::new(*peer, MULTICAST_PORT));
        for p in BASE_PORT..BASE_PORT + PORT_RANGE {
            v.push(SocketAddr::new(*peer, p));
        }
    }
    v
}

/// A stream found by discovery, and the address its answer came from.
#[derive(Debug, Clone)]
pub struct Found {
    pub info: StreamInfo,
    pub address: IpAddr,
}

impl Found {
    pub fn data_addr(&self) -> SocketAddr {
        SocketAddr::new(self.host(), self.info.v4data_port)
    }

    pub fn service_addr(&self) -> SocketAddr {
        SocketAddr::new(self.host(), self.info.v4service_port)
    }

    fn host(&self) -> IpAddr {
        self.info.v4address.parse().unwrap_or(self.address)
    }
}

/// Streams answering `query` within `wait` (returns early once `enough` distinct streams
/// answered and at least 100 ms passed). Waves are resent every 250 ms.
pub fn resolve(
    query: &str,
    wait: Duration,
    enough: usize,
    known_peers: &[IpAddr],
) -> Result<Vec<Found>, InletError> {
    let io = |source| InletError::Io { what: "resolve socket", source };
    let socket = UdpSocket::bind((Ipv4Addr::UNSPECIFIED, 0)).map_err(io)?;
    socket.set_broadcast(true).map_err(io)?;
    socket.set_read_timeout(Some(Duration::from_millis(20))).map_err(io)?;
    let port = socket.local_addr().map_err(io)?.port();
    let query_id = format!("{}", uuid::Uuid::now_v7().as_u128() & 0xFFFF_FFFF_FFFF);
    let packet = protocol::shortinfo_query(query, port, &query_id);
    let targets = query_targets(known_peers);
    let start = Instant::now();
    let mut last_wave: Option<Instant> = None;
    let mut found: BTreeMap<String, Found> = BTreeMap::new();
    let mut buf = vec![0u8; protocol::MAX_INFO_BYTES];
    loop {
        let elapsed = start.elapsed();
        if elapsed >= wait || (found.len() >= enough && enough > 0 && elapsed >= Duration::from_millis(100)) {
            break;
        }
        if last_wave.is_none_or(|t| t.elapsed() >= Duration::from_millis(250)) {
            for t in &targets {
                // Unreachable groups (no multicast route in a sandbox) are expected.
                let _ = socket.send_to(packet.as_bytes(), t);
            }
            last_wave = Some(Instant::now());
        }
        match socket.recv_from(&mut buf) {
            Ok((n, from)) => {
                if let Some((id, info)) = protocol::parse_shortinfo_reply(buf.get(..n).unwrap_or(&[])) {
                    if id == query_id && info.matches(query) {
                        found.entry(info.uid.clone()).or_insert(Found { info, address: from.ip() });
                    }
                }
            }
            Err(e) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) => {}
            Err(e) => tracing::debug!("LSL resolve: {e}"),
        }
    }
    Ok(found.into_values().collect())
}

/// The full info of a stream (with `<desc>`), asked for on its data port.
pub fn full_info(found: &Found, timeout: Duration) -> Result<StreamInfo, InletError> {
    let io = |source| InletError::Io { what: "fullinfo", source };
    let mut conn = TcpStream::connect_timeout(&found.data_addr(), timeout).map_err(io)?;
    conn.set_read_timeout(Some(timeout)).map_err(io)?;
    conn.write_all(b"LSL:fullinfo\r\n").map_err(io)?;
    let mut text = Vec::new();
    conn.take(protocol::MAX_INFO_BYTES as u64 + 1).read_to_end(&mut text).map_err(io)?;
    StreamInfo::from_xml(&String::from_utf8_lossy(&text))
        .map_err(|source| InletError::Protocol { stream: found.info.name.clone(), source })
}

/// One time-correction round: the offset (seconds to add to the stream's timestamps to
/// get this machine's LSL time), the round-trip time of the probe it came from, and the
/// local LSL time of that probe's midpoint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimeCorrection {
    pub offset: f64,
    pub rtt: f64,
    pub local_time: f64,
    pub probes: usize,
}

/// Probes the stream's service port as liblsl's `time_receiver` does (8 probes 64 ms
/// apart by default, answers within `max_rtt`) and keeps the probe with the least
/// round-trip time, as NTP does; `None` when nothing answered.
pub fn time_correction(
    service: SocketAddr,
    probes: usize,
    interval: Duration,
    max_rtt: Duration,
) -> Option<TimeCorrection> {
    let socket = UdpSocket::bind((Ipv4Addr::UNSPECIFIED, 0)).ok()?;
    socket.set_read_timeout(Some(Duration::from_millis(5))).ok()?;
    // liblsl parses the wave id as a C `int`.
    let base_wave = (uuid::Uuid::now_v7().as_u128() & 0x3FFF_FFFF) as i64;
    let mut best: Option<TimeCorrection> = None;
    let mut answered = 0usize;
    let mut buf = [0u8; 512];
    for k in 0..probes {
        let wave = base_wave + k as i64;
        let t0 = local_clock();
        if socket.send_to(protocol::timedata_request(wave, t0).as_bytes(), service).is_err() {
            continue;
        }
        let deadline = Instant::now() + max_rtt.max(interval);
        while Instant::now() < deadline {
            let Ok((n, _)) = socket.recv_from(&mut buf) else { continue };
            let t3 = local_clock();
            let Some((w, r0, t1, t2)) = protocol::parse_timedata_reply(buf.get(..n).unwrap_or(&[])) else {
                continue;
            };
            if w < base_wave || w > wave {
                continue;
            }
            let (rtt, remote_minus_local) = protocol::probe_estimate(r0, t1, t2, t3);
            if !(rtt.is_finite() && remote_minus_local.is_finite()) || rtt > max_rtt.as_secs_f64() {
                continue;
            }
            answered += 1;
            if best.is_none_or(|b| rtt < b.rtt) {
                best = Some(TimeCorrection {
                    offset: -remote_minus_local,
                    rtt,
                    local_time: (t3 + r0) / 2.0,
                    probes: 0,
                });
            }
            if w == wave {
                break;
            }
        }
        let spent = Instant::now();
        let next = deadline.min(spent + interval);
        if next > spent {
            std::thread::sleep(next - spent);
        }
    }
    best.map(|b| TimeCorrection { probes: answered, ..b })
}

/// A connected feed: the handshake done, the test patterns checked.
pub struct Feed {
    conn: TcpStream,
    info: StreamInfo,
    buf: Vec<u8>,
    start: usize,
}

const READ_CHUNK: usize = 64 * 1024;
/// Bytes buffered for one sample at most.
const MAX_PENDING: usize = 16 * 1024 * 1024;

impl Feed {
    pub fn connect(found: &Found, timeout: Duration) -> Result<Self, InletError> {
        let io = |what| move |source| InletError::Io { what, source };
        let info = found.info.clone();
        let mut conn = TcpStream::connect_timeout(&found.data_addr(), timeout).map_err(io("connect"))?;
        conn.set_read_timeout(Some(timeout)).map_err(io("connect"))?;
        conn.set_nodelay(true).map_err(io("connect"))?;
        conn.write_all(protocol::feed_request(&info.uid, &info).as_bytes()).map_err(io("feed request"))?;
        let mut feed = Feed { conn, info, buf: Vec::new(), start: 0 };
        let head = feed.read_head()?;
        protocol::check_feed_response(&head, &feed.info.uid)
            .map_err(|source| InletError::Protocol { stream: feed.info.name.clone(), source })?;
        for offset in [4, 2] {
            let s = feed.next_sample_blocking(timeout)?;
            let want = protocol::test_pattern(feed.info.channel_format, feed.info.channel_count, offset);
            if s.values != want || s.timestamp != Some(protocol::TEST_PATTERN_TIMESTAMP) {
                return Err(InletError::Feed {
                    stream: feed.info.name.clone(),
                    message: "the test-pattern samples differ (an incompatible protocol)".into(),
                });
            }
        }
        Ok(feed)
    }

    pub fn info(&self) -> &StreamInfo {
        &self.info
    }

    fn read_head(&mut self) -> Result<String, InletError> {
        loop {
            let pending = self.buf.get(self.start..).unwrap_or(&[]);
            if let Some(end) = pending.windows(4).position(|w| w == b"\r\n\r\n") {
                let head = String::from_utf8_lossy(&pending[..end]).into_owned();
                self.start += end + 4;
                return Ok(head);
            }
            if pending.len() > 16 * 1024 {
                return Err(InletError::Feed {
                    stream: self.info.name.clone(),
                    message: "response head over 16 KiB".into(),
                });
            }
            self.fill()?;
        }
    }

    /// Reads what the socket has (waiting at most its read timeout); `Ok(false)`: nothing came.
    fn fill(&mut self) -> Result<bool, InletError> {
        if self.buf.len() - self.start > MAX_PENDING {
            return Err(InletError::Feed {
                stream: self.info.name.clone(),
                message: format!("over {MAX_PENDING} bytes without a whole sample"),
            });
        }
        if self.start > 0 && self.start == self.buf.len() {
            self.buf.clear();
            self.start = 0;
        } else if self.start > READ_CHUNK {
            self.buf.drain(..self.start);
            self.start = 0;
        }
        let old = self.buf.len();
        self.buf.resize(old + READ_CHUNK, 0);
        let r = self.conn.read(&mut self.buf[old..]);
        match r {
            Ok(0) => {
                self.buf.truncate(old);
                Err(InletError::Io { what: "feed", source: std::io::ErrorKind::UnexpectedEof.into() })
            }
            Ok(n) => {
                self.buf.truncate(old + n);
                Ok(true)
            }
            Err(e) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) => {
                self.buf.truncate(old);
                Ok(false)
            }
            Err(source) => {
                self.buf.truncate(old);
                Err(InletError::Io { what: "feed", source })
            }
        }
    }

    fn decode_one(&mut self) -> Result<Option<Sample>, InletError> {
        let pending = self.buf.get(self.start..).unwrap_or(&[]);
        match protocol::decode_sample(pending, self.info.channel_format, self.info.channel_count) {
            Ok(Some((s, n))) => {
                self.start += n;
                Ok(Some(s))
            }
            Ok(None) => Ok(None),
            Err(source) => Err(InletError::Protocol { stream: self.info.name.clone(), source }),
        }
    }

    fn next_sample_blocking(&mut self, timeout: Duration) -> Result<Sample, InletError> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(s) = self.decode_one()? {
                return Ok(s);
            }
            if Instant::now() > deadline {
                return Err(InletError::Feed {
                    stream: self.info.name.clone(),
                    message: "no test pattern".into(),
                });
            }
            self.fill()?;
        }
    }

    /// The samples that arrive within `wait` (read timeout of the socket), with the
    /// instant their bytes were read.
    pub fn read(&mut self, wait: Duration) -> Result<(Vec<Sample>, Instant), InletError> {
        let mut out = Vec::new();
        while let Some(s) = self.decode_one()? {
            out.push(s);
        }
        if out.is_empty() {
            let io = |source| InletError::Io { what: "feed", source };
            self.conn.set_read_timeout(Some(wait.max(Duration::from_millis(1)))).map_err(io)?;
            if self.fill()? {
                while let Some(s) = self.decode_one()? {
                    out.push(s);
                }
            }
        }
        Ok((out, Instant::now()))
    }
}
