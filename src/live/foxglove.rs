//! Live view in Foxglove: `graspdb serve` speaks the Foxglove WebSocket protocol
//! (`foxglove.websocket.v1`, the `foxglove` crate's server) and shows the recording
//! session's channels as the writer writes them.
//!
//! Each session that starts is advertised channel by channel with the file's own schema
//! (`ros2msg` text) and encoding (`cdr`), and unadvertised when it ends. A message reaches
//! the server only when some client subscribed to its channel: the tap on the writer
//! thread checks that (an atomic load), copies the CDR bytes and hands them to the
//! session's `foxglove` thread with a bounded `try_send`; a full queue drops the live copy
//! (counted, logged), never the recorded one. The latched kinds (`/tf_static`, camera
//! info) are always handed over, and the last of each is sent to a client when it
//! subscribes, as a transient-local ROS 2 publisher would.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use ::foxglove::websocket::{ChannelView, Client, ServerListener};
use ::foxglove::{
    ChannelId, Context, PartialMetadata, RawChannel, Schema, WebSocketServer, WebSocketServerHandle,
};
use crossbeam_channel::{Receiver, Sender, TrySendError};

use crate::capture::streams::StreamId;
use crate::capture::tap::{Tap, TapMessage, TapOutput, TapSession, TapSource};
use crate::config::FoxgloveConfig;
use crate::encoding::{MessageType, MESSAGE_ENCODING, SCHEMA_ENCODING};

/// Errors starting the server.
#[derive(Debug, thiserror::Error)]
#[error("Foxglove WebSocket server on {listen}: {message}")]
pub struct FoxgloveError {
    pub listen: std::net::SocketAddr,
    pub message: String,
}

/// The running server: its address and the tap source sessions are tapped by.
pub struct FoxgloveServer {
    handle: WebSocketServerHandle,
    source: Arc<FoxgloveSource>,
    port: u16,
}

impl FoxgloveServer {
    /// Starts the server on the current tokio runtime.
    pub async fn start(config: &FoxgloveConfig) -> Result<Self, FoxgloveError> {
        let context = Context::new();
        let latched = Arc::new(Latched::default());
        let handle = WebSocketServer::new()
            .name(concat!("graspdb ", env!("CARGO_PKG_VERSION")))
            .bind(config.listen.ip().to_string(), config.listen.port())
            .message_backlog_size(config.client_backlog)
            .listener(latched.clone())
            .context(&context)
            .start()
            .await
            .map_err(|e| FoxgloveError { listen: config.listen, message: e.to_string() })?;
        let port = handle.port();
        let source = Arc::new(FoxgloveSource { context, latched, queue_capacity: config.queue_capacity });
        Ok(Self { handle, source, port })
    }

    /// The port it listens on (the configured one, or the one chosen for port 0).
    pub fn port(&self) -> u16 {
        self.port
    }

    /// What `Supervisor::add_tap_source` takes.
    pub fn tap_source(&self) -> Arc<dyn TapSource> {
        self.source.clone()
    }

    /// Closes every connection and waits for the server's tasks.
    pub async fn stop(self) {
        self.handle.stop().wait().await;
    }
}

/// Whether the last message of a channel is kept for clients that subscribe later.
fn latched(topic: &str, message_type: MessageType) -> bool {
    topic == "/tf_static" || message_type == MessageType::CameraInfo
}

/// The last message of each latched channel, by channel; sent to each new subscriber.
#[derive(Default)]
struct Latched {
    last: Mutex<HashMap<ChannelId, LatchedMessage>>,
}

struct LatchedMessage {
    channel: Arc<RawChannel>,
    log_time_ns: u64,
    cdr: Arc<[u8]>,
}

impl Latched {
    fn lock(&self) -> std::sync::MutexGuard<'_, HashMap<ChannelId, LatchedMessage>> {
        self.last.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
    }
}

impl ServerListener for Latched {
    fn on_subscribe(&self, client: Client, channel: ChannelView) {
        let found = self.lock().get(&channel.id()).map(|m| (m.channel.clone(), m.log_time_ns, m.cdr.clone()));
        if let Some((channel, log_time_ns, cdr)) = found {
            channel.log_with_meta_to_sink(
                &cdr,
                PartialMetadata { log_time: Some(log_time_ns) },
                client.sink_id(),
            );
        }
    }
}

/// Opens a tap (channels plus a forwarding thread) for each session.
struct FoxgloveSource {
    context: Arc<Context>,
    latched: Arc<Latched>,
    queue_capacity: usize,
}

impl TapSource for FoxgloveSource {
    fn open(&self, session: &TapSession<'_>, _output: TapOutput) -> Option<Box<dyn Tap>> {
        let mut channels = Vec::with_capacity(session.streams.len());
        for spec in session.streams {
            let schema = Schema::new(
                spec.message_type.name(),
                SCHEMA_ENCODING,
                spec.message_type.schema_text().into_bytes(),
            );
            let built = self
                .context
                .channel_builder(spec.topic.as_str())
                .message_encoding(MESSAGE_ENCODING)
                .schema(schema)
                .add_metadata("session", session.id)
                .build_raw();
            match built {
                Ok(c) => channels.push(Some(c)),
                Err(e) => {
                    tracing::error!(session = session.id, topic = %spec.topic, "Foxglove: channel not advertised: {e}");
                    channels.push(None);
                }
            }
        }
        let keep: Vec<bool> = session.streams.iter().map(|s| latched(&s.topic, s.message_type)).collect();
        let (tx, rx) = crossbeam_channel::bounded(self.queue_capacity);
        let forwarder = Forwarder {
            channels: channels.clone(),
            latched: self.latched.clone(),
            session: session.id.to_string(),
        };
        let spawned = std::thread::Builder::new().name("foxglove".into()).spawn(move || forwarder.run(rx));
        if let Err(e) = spawned {
            tracing::error!(session = session.id, "Foxglove: cannot start the forwarding thread: {e}");
            for c in channels.iter().flatten() {
                c.close();
            }
            return None;
        }
        Some(Box::new(FoxgloveTap {
            channels,
            latched: keep,
            tx: Some(tx),
            session: session.id.to_string(),
            dropped: 0,
            dropped_since_log: 0,
            last_drop_log: None,
        }))
    }
}

/// One message on its way from the writer thread to the server.
struct Forward {
    stream: StreamId,
    log_time_ns: u64,
    cdr: Vec<u8>,
    /// Kept for later subscribers.
    latched: bool,
}

/// The writer thread's side: decides, copies when needed, hands over, never waits.
struct FoxgloveTap {
    channels: Vec<Option<Arc<RawChannel>>>,
    latched: Vec<bool>,
    /// `None` once the session ended.
    tx: Option<Sender<Forward>>,
    session: String,
    dropped: u64,
    dropped_since_log: u64,
    last_drop_log: Option<Instant>,
}

impl Tap for FoxgloveTap {
    fn message(&mut self, message: &TapMessage<'_>) {
        let Some(tx) = &self.tx else { return };
        let Some(Some(channel)) = self.channels.get(message.stream) else { return };
        let keep = self.latched.get(message.stream).copied().unwrap_or(false);
        if !keep && !channel.has_sinks() {
            return;
        }
        let forward = Forward {
            stream: message.stream,
            log_time_ns: message.log_time_ns,
            cdr: message.cdr.to_vec(),
            latched: keep,
        };
        match tx.try_send(forward) {
            Ok(()) => {}
            Err(TrySendError::Full(_)) => {
                self.dropped += 1;
                self.dropped_since_log += 1;
                if self.last_drop_log.is_none_or(|t| t.elapsed() >= Duration::from_secs(1)) {
                    // The live view loses them; the file has them.
                    tracing::warn!(
                        session = %self.session,
                        dropped = self.dropped_since_log,
                        "Foxglove: live messages dropped (the server is behind); the recording is complete"
                    );
                    self.dropped_since_log = 0;
                    self.last_drop_log = Some(Instant::now());
                }
            }
            Err(TrySendError::Disconnected(_)) => self.tx = None,
        }
    }

    fn end(&mut self) {
        // The forwarding thread drains what is queued, then unadvertises.
        self.tx = None;
        if self.dropped > 0 {
            tracing::warn!(session = %self.session, dropped = self.dropped, "Foxglove: live messages dropped in this session");
        }
    }
}

/// The session's `foxglove` thread: logs to the server, keeps the latched messages,
/// closes the channels when the session ends.
struct Forwarder {
    channels: Vec<Option<Arc<RawChannel>>>,
    latched: Arc<Latched>,
    session: String,
}

impl Forwarder {
    fn run(self, rx: Receiver<Forward>) {
        let mut forwarded = 0u64;
        for m in rx {
            let Some(Some(channel)) = self.channels.get(m.stream) else { continue };
            let meta = PartialMetadata { log_time: Some(m.log_time_ns) };
            if channel.has_sinks() {
                channel.log_with_meta(&m.cdr, meta);
                forwarded += 1;
            }
            if m.latched {
                let entry = LatchedMessage {
                    channel: channel.clone(),
                    log_time_ns: m.log_time_ns,
                    cdr: m.cdr.into(),
                };
                self.latched.lock().insert(channel.id(), entry);
            }
        }
        {
            let mut last = self.latched.lock();
            for c in self.channels.iter().flatten() {
                last.remove(&c.id());
            }
        }
        for c in self.channels.iter().flatten() {
            c.close();
        }
        tracing::debug!(session = %self.session, forwarded, "Foxglove: session unadvertised");
    }
}
