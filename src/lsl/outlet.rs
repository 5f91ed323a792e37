//! LSL outlets: streams this process offers to liblsl inlets.
//!
//! An [`Outlets`] set owns the network side of all its streams: one UDP service socket
//! (in the port range, shared by the set: it answers unicast discovery for each stream and
//! the time-correction probes, which are the same for every stream of one clock), one
//! discovery responder on port 16571 (multicast groups joined where the network allows),
//! one TCP listener per stream (a feed request names its stream by uid, a fullinfo request
//! does not, so each stream has its own data port), and one thread per connected inlet
//! with a bounded queue: a slow inlet loses samples (counted), it never slows [`Outlets::push`].

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{Ipv4Addr, SocketAddr, SocketAddrV4, TcpListener, TcpStream, UdpSocket};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::Duration;

use crossbeam_channel::{Receiver, Sender, TrySendError};

use super::protocol::{self, ChannelFormat, StreamInfo, UdpRequest, Values};
use super::{local_clock, BASE_PORT, MULTICAST_GROUPS, MULTICAST_PORT, PORT_RANGE};

/// Samples queued per connected inlet before they are dropped.
const CLIENT_QUEUE: usize = 4096;
/// Largest request head (request line and headers) read from an inlet.
const MAX_REQUEST_BYTES: u64 = 16 * 1024;
const POLL: Duration = Duration::from_millis(100);

#[derive(Debug, thiserror::Error)]
pub enum OutletError {
    #[error("LSL outlet {what}: {source}")]
    Io { what: String, source: std::io::Error },
}

/// What a stream is, before it has ports.
#[derive(Debug, Clone)]
pub struct OutletSpec {
    pub name: String,
    pub stream_type: String,
    pub channel_count: usize,
    pub channel_format: ChannelFormat,
    pub source_id: String,
    pub nominal_srate: f64,
    /// Inner XML of `<desc>` (channel labels, units), already escaped.
    pub desc_xml: String,
}

struct Stream {
    info: StreamInfo,
    shortinfo: String,
    fullinfo: String,
    clients: Mutex<Vec<Sender<Arc<Vec<u8>>>>>,
    dropped: AtomicU64,
    sent: AtomicU64,
}

struct Shared {
    streams: Mutex<Vec<Arc<Stream>>>,
    stop: AtomicBool,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

/// A set of outlets on this machine's LSL clock.
pub struct Outlets {
    shared: Arc<Shared>,
    service_port: u16,
    threads: Vec<JoinHandle<()>>,
    hostname: String,
    session_id: String,
}

/// Counters of one outlet.
#[derive(Debug, Clone, PartialEq)]
pub struct OutletStats {
    pub name: String,
    pub sent: u64,
    pub dropped: u64,
    pub inlets: usize,
}

fn bind_udp_in_range() -> std::io::Result<UdpSocket> {
    for port in BASE_PORT..BASE_PORT + PORT_RANGE {
        if let Ok(s) = UdpSocket::bind(SocketAddrV4::new(Ipv4Addr::UNSPECIFIED, port)) {
            return Ok(s);
        }
    }
    UdpSocket::bind(SocketAddrV4::new(Ipv4Addr::UNSPECIFIED, 0))
}

fn bind_tcp_in_range() -> std::io::Result<TcpListener> {
    for port in BASE_PORT..BASE_PORT + PORT_RANGE {
        if let Ok(s) = TcpListener::bind(SocketAddrV4::new(Ipv4Addr::UNSPECIFIED, port)) {
            return Ok(s);
        }
    }
    TcpListener::bind(SocketAddrV4::new(Ipv4Addr::UNSPECIFIED, 0))
}

/// The shared discovery port, as liblsl opens it: address reuse, so every outlet of the
/// machine can listen on it, and the multicast groups joined where the network allows.
fn bind_responder() -> std::io::Result<UdpSocket> {
    use socket2::{Domain, Protocol, Socket, Type};
    let s = Socket::new(Domain::IPV4, Type::DGRAM, Some(Protocol::UDP))?;
    s.set_reuse_address(true)?;
    s.bind(&SocketAddr::from((Ipv4Addr::UNSPECIFIED, MULTICAST_PORT)).into())?;
    for group in MULTICAST_GROUPS {
        if let Err(e) = s.join_multicast_v4(&group, &Ipv4Addr::UNSPECIFIED) {
            tracing::debug!("LSL: cannot join {group}: {e}");
        }
    }
    Ok(s.into())
}

fn spawn(name: &str, f: impl FnOnce() + Send + 'static) -> Result<JoinHandle<()>, OutletError> {
    std::thread::Builder::new()
        .name(name.to_string())
        .spawn(f)
        .map_err(|source| OutletError::Io { what: format!("thread {name}"), source })
}

impl Outlets {
    /// Opens the service socket and the discovery responder (a responder that cannot bind
    /// port 16571 is logged; unicast discovery on the service port still finds the streams).
    pub fn start() -> Result<Self, OutletError> {
        let shared = Arc::new(Shared { streams: Mutex::new(Vec::new()), stop: AtomicBool::new(false) });
        let io = |what: &str| {
            let what = what.to_string();
            move |source| OutletError::Io { what, source }
        };
        let service = bind_udp_in_range().map_err(io("service socket"))?;
        service.set_read_timeout(Some(POLL)).map_err(io("service socket"))?;
        let service_port = service.local_addr().map_err(io("service socket"))?.port();
        let mut threads = Vec::new();
        let s = shared.clone();
        threads.push(spawn("lsl-service", move || serve_udp(&service, &s, true))?);
        match bind_responder() {
            Ok(responder) => {
                responder.set_read_timeout(Some(POLL)).map_err(io("responder"))?;
                let s = shared.clone();
                threads.push(spawn("lsl-discovery", move || serve_udp(&responder, &s, false))?);
            }
            Err(e) => tracing::warn!(
                "LSL: cannot listen on the discovery port {MULTICAST_PORT} ({e}); streams are found by unicast on port {service_port}"
            ),
        }
        Ok(Self { shared, service_port, threads, hostname: super::hostname(), session_id: "default".into() })
    }

    /// Offers a stream; returns its index for [`Outlets::push`].
    pub fn add(&mut self, spec: OutletSpec) -> Result<usize, OutletError> {
        let listener = bind_tcp_in_range()
            .map_err(|source| OutletError::Io { what: format!("{}: data port", spec.name), source })?;
        let data_port = listener
            .local_addr()
            .map_err(|source| OutletError::Io { what: format!("{}: data port", spec.name), source })?
            .port();
        let info = StreamInfo {
            name: spec.name,
            stream_type: spec.stream_type,
            channel_count: spec.channel_count,
            channel_format: spec.channel_format,
            source_id: spec.source_id,
            nominal_srate: spec.nominal_srate,
            version: f64::from(protocol::PROTOCOL_VERSION) / 100.0,
            created_at: local_clock(),
            uid: uuid::Uuid::now_v7().to_string(),
            session_id: self.session_id.clone(),
            hostname: self.hostname.clone(),
            v4address: String::new(),
            v4data_port: data_port,
            v4service_port: self.service_port,
            desc_xml: spec.desc_xml,
        };
        let stream = Arc::new(Stream {
            shortinfo: info.to_xml(false),
            fullinfo: info.to_xml(true),
            info,
            clients: Mutex::new(Vec::new()),
            dropped: AtomicU64::new(0),
            sent: AtomicU64::new(0),
        });
        let index = {
            let mut streams = lock(&self.shared.streams);
            streams.push(stream.clone());
            streams.len() - 1
        };
        listener
            .set_nonblocking(true)
            .map_err(|source| OutletError::Io { what: format!("{}: data port", stream.info.name), source })?;
        let shared = self.shared.clone();
        let name = format!("lsl-tcp-{index}");
        self.threads.push(spawn(&name, move || accept_loop(&listener, &stream, &shared))?);
        Ok(index)
    }

    /// The info of stream `index` as discovery announces it.
    pub fn info(&self, index: usize) -> Option<StreamInfo> {
        lock(&self.shared.streams).get(index).map(|s| s.info.clone())
    }

    /// Sends one sample to every connected inlet of stream `index`; never blocks.
    pub fn push(&self, index: usize, timestamp: f64, values: &Values) {
        let Some(stream) = lock(&self.shared.streams).get(index).cloned() else { return };
        let mut clients = lock(&stream.clients);
        if clients.is_empty() {
            return;
        }
        let mut bytes = Vec::with_capacity(16 + 8 * stream.info.channel_count);
        protocol::encode_sample(&mut bytes, stream.info.channel_format, Some(timestamp), values);
        let bytes = Arc::new(bytes);
        clients.retain(|c| match c.try_send(bytes.clone()) {
            Ok(()) => {
                stream.sent.fetch_add(1, Ordering::Relaxed);
                true
            }
            Err(TrySendError::Full(_)) => {
                stream.dropped.fetch_add(1, Ordering::Relaxed);
                true
            }
            Err(TrySendError::Disconnected(_)) => false,
        });
    }

    pub fn stats(&self) -> Vec<OutletStats> {
        lock(&self.shared.streams)
            .iter()
            .map(|s| OutletStats {
                name: s.info.name.clone(),
                sent: s.sent.load(Ordering::Relaxed),
                dropped: s.dropped.load(Ordering::Relaxed),
                inlets: lock(&s.clients).len(),
            })
            .collect()
    }

    pub fn service_port(&self) -> u16 {
        self.service_port
    }
}

impl Drop for Outlets {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        for s in lock(&self.shared.streams).iter() {
            lock(&s.clients).clear();
        }
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

/// Answers discovery queries (and, on the service socket, time-correction probes).
fn serve_udp(socket: &UdpSocket, shared: &Shared, time_service: bool) {
    let mut buf = [0u8; 4096];
    while !shared.stop.load(Ordering::Relaxed) {
        let (n, from) = match socket.recv_from(&mut buf) {
            Ok(r) => r,
            Err(e) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) => {
                continue
            }
            Err(e) => {
                tracing::debug!("LSL udp: {e}");
                std::thread::sleep(POLL);
                continue;
            }
        };
        let t1 = local_clock();
        match protocol::parse_udp_request(buf.get(..n).unwrap_or(&[])) {
            Some(UdpRequest::Shortinfo { query, return_port, query_id }) => {
                let streams = lock(&shared.streams).clone();
                for s in streams.iter().filter(|s| s.info.matches(&query)) {
                    let reply = protocol::shortinfo_reply(&query_id, &s.shortinfo);
                    let to = SocketAddr::new(from.ip(), return_port);
                    if let Err(e) = socket.send_to(reply.as_bytes(), to) {
                        tracing::debug!("LSL: discovery reply to {to}: {e}");
                    }
                }
            }
            Some(UdpRequest::Timedata { wave_id, t0 }) if time_service => {
                let reply = protocol::timedata_reply(wave_id, t0, t1, local_clock());
                if let Err(e) = socket.send_to(reply.as_bytes(), from) {
                    tracing::debug!("LSL: time reply to {from}: {e}");
                }
            }
            _ => {}
        }
    }
}

fn accept_loop(listener: &TcpListener, stream: &Arc<Stream>, shared: &Arc<Shared>) {
    let mut sessions: Vec<JoinHandle<()>> = Vec::new();
    while !shared.stop.load(Ordering::Relaxed) {
        match listener.accept() {
            Ok((conn, peer)) => {
                let (stream, shared) = (stream.clone(), shared.clone());
                match std::thread::Builder::new()
                    .name("lsl-feed".into())
                    .spawn(move || serve_client(conn, peer, &stream, &shared))
                {
                    Ok(h) => sessions.push(h),
                    Err(e) => tracing::error!("LSL: no thread for inlet {peer}: {e}"),
                }
                sessions.retain(|h| !h.is_finished());
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(20))
            }
            Err(e) => {
                tracing::debug!("LSL accept: {e}");
                std::thread::sleep(POLL);
            }
        }
    }
    for h in sessions {
        let _ = h.join();
    }
}

fn read_line(reader: &mut impl BufRead) -> Option<String> {
    let mut line = String::new();
    match reader.read_line(&mut line) {
        Ok(0) | Err(_) => None,
        Ok(_) => Some(line),
    }
}

fn serve_client(conn: TcpStream, peer: SocketAddr, stream: &Stream, shared: &Shared) {
    let _ = conn.set_nonblocking(false);
    let _ = conn.set_read_timeout(Some(Duration::from_secs(5)));
    let _ = conn.set_write_timeout(Some(Duration::from_secs(2)));
    let _ = conn.set_nodelay(true);
    let Ok(write_half) = conn.try_clone() else { return };
    let mut reader = BufReader::new(conn.take(MAX_REQUEST_BYTES));
    let mut out = write_half;
    let Some(method) = read_line(&mut reader) else { return };
    let method = method.trim().to_string();
    match method.as_str() {
        "LSL:shortinfo" => {
            let query = read_line(&mut reader).unwrap_or_default();
            if stream.info.matches(query.trim()) {
                let _ = out.write_all(stream.shortinfo.as_bytes());
            }
        }
        "LSL:fullinfo" => {
            let _ = out.write_all(stream.fullinfo.as_bytes());
        }
        m if m.starts_with("LSL:streamfeed/") => {
            let mut head = format!("{m}\r\n");
            loop {
                match read_line(&mut reader) {
                    Some(l) if l.trim().is_empty() => break,
                    Some(l) => head.push_str(&l),
                    None => return,
                }
            }
            let Some(req) = protocol::parse_feed_request(&head) else { return };
            let refuse = |out: &mut TcpStream, status: &str| {
                let _ =
                    out.write_all(format!("LSL/{} {status}\r\n\r\n", protocol::PROTOCOL_VERSION).as_bytes());
            };
            if req.protocol < protocol::PROTOCOL_VERSION || req.client_protocol.is_some_and(|p| p < 110) {
                refuse(&mut out, "505 Version not supported");
                return;
            }
            if !req.uid.is_empty() && req.uid != stream.info.uid {
                refuse(&mut out, "404 Not found");
                return;
            }
            let size = stream.info.channel_format.value_size();
            if (req.byte_order != 1234 && size > 1) || (size > 0 && req.value_size.is_some_and(|v| v != size))
            {
                refuse(&mut out, "505 Version not supported");
                return;
            }
            let mut bytes = protocol::feed_response(&stream.info.uid).into_bytes();
            protocol::encode_test_patterns(&mut bytes, stream.info.channel_format, stream.info.channel_count);
            if out.write_all(&bytes).is_err() {
                return;
            }
            let (tx, rx) = crossbeam_channel::bounded(CLIENT_QUEUE);
            lock(&stream.clients).push(tx);
            tracing::info!(stream = %stream.info.name, "LSL: inlet {peer} connected");
            feed(&mut out, &rx, shared);
            tracing::info!(stream = %stream.info.name, "LSL: inlet {peer} gone");
        }
        _ => {}
    }
}

fn feed(out: &mut TcpStream, rx: &Receiver<Arc<Vec<u8>>>, shared: &Shared) {
    let mut batch = Vec::new();
    while !shared.stop.load(Ordering::Relaxed) {
        match rx.recv_timeout(POLL) {
            Ok(first) => {
                batch.clear();
                batch.extend_from_slice(&first);
                while batch.len() < 64 * 1024 {
                    match rx.try_recv() {
                        Ok(more) => batch.extend_from_slice(&more),
                        Err(_) => break,
                    }
                }
                if out.write_all(&batch).is_err() {
                    return;
                }
            }
            Err(crossbeam_channel::RecvTimeoutError::Timeout) => {}
            Err(crossbeam_channel::RecvTimeoutError::Disconnected) => return,
        }
    }
}
