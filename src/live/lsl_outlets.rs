//! The box's streams as LSL outlets while it records: a [`TapSource`] whose tap hands each
//! tracker, glove, force, gaze and event message to an outlet thread (bounded `try_send`,
//! drops counted), which offers one outlet per stream, created on its first message.
//!
//! Timestamps are the messages' estimated acquisition times (`publish_time`) moved from the
//! session clock (UTC-anchored `CLOCK_MONOTONIC`) to LSL's `local_clock` (the same monotonic
//! clock in seconds), so LabRecorder's time correction against this box is exact.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use crossbeam_channel::{Sender, TrySendError};

use crate::capture::streams::{Payload, StreamId};
use crate::capture::tap::{Tap, TapMessage, TapOutput, TapSession, TapSource};
use crate::capture::EVENTS_TOPIC;
use crate::encoding::MessageType;
use crate::lsl::outlet::{OutletSpec, Outlets};
use crate::lsl::protocol::{xml_escape, ChannelFormat, Values};
use crate::lsl::LslTimeMap;

/// Messages queued for the outlet thread before the tap drops them.
const QUEUE: usize = 8192;

/// Offers every session's streams as LSL outlets.
pub struct LslOutletSource {
    /// Nominal rate per device name (`nominal_srate`; 0 = irregular).
    rates: BTreeMap<String, f64>,
}

impl LslOutletSource {
    pub fn new(config: &crate::config::Config) -> Self {
        use crate::config::DeviceKind;
        let rates = config
            .devices
            .iter()
            .filter_map(|d| {
                let hz = match &d.kind {
                    DeviceKind::Liberty(c) => c.rate_hz,
                    DeviceKind::Glove5dt(c) => c.rate_hz,
                    DeviceKind::Forceboard(c) => c.rate_hz,
                    DeviceKind::Tobii(c) => c.rate_hz,
                    _ => return None,
                };
                Some((d.name.clone(), hz))
            })
            .collect();
        Self { rates }
    }
}

/// What the outlet thread gets of one message.
struct OutSample {
    stream: StreamId,
    lsl_time: f64,
    /// `None`: only announce the outlet.
    values: Option<Values>,
    /// The outlet's description, with the stream's first message only.
    first: Option<OutletSpec>,
}

struct LslTap {
    tx: Sender<OutSample>,
    map: LslTimeMap,
    seen: Vec<bool>,
    hostname: String,
    rates: BTreeMap<String, f64>,
    dropped: Arc<AtomicU64>,
    gone: bool,
}

impl TapSource for LslOutletSource {
    fn open(&self, session: &TapSession<'_>, _output: TapOutput) -> Option<Box<dyn Tap>> {
        let (tx, rx) = crossbeam_channel::bounded::<OutSample>(QUEUE);
        let spawned = std::thread::Builder::new().name("lsl-outlets".into()).spawn(move || {
            let mut outlets = match Outlets::start() {
                Ok(o) => o,
                Err(e) => {
                    tracing::error!("LSL outlets not offered: {e}");
                    return;
                }
            };
            let mut index: BTreeMap<StreamId, usize> = BTreeMap::new();
            while let Ok(s) = rx.recv() {
                if let Some(spec) = s.first {
                    let name = spec.name.clone();
                    match outlets.add(spec) {
                        Ok(i) => {
                            tracing::info!("LSL outlet {name:?} offered");
                            index.insert(s.stream, i);
                        }
                        Err(e) => tracing::error!("LSL outlet {name:?}: {e}"),
                    }
                }
                if let (Some(&i), Some(values)) = (index.get(&s.stream), &s.values) {
                    outlets.push(i, s.lsl_time, values);
                }
            }
            for st in outlets.stats() {
                if st.dropped > 0 {
                    tracing::error!(outlet = %st.name, "LSL: {} samples dropped for slow inlets ({} sent)", st.dropped, st.sent);
                } else {
                    tracing::info!(outlet = %st.name, "LSL: {} samples sent", st.sent);
                }
            }
        });
        if let Err(e) = spawned {
            tracing::error!("LSL outlets not offered: no thread: {e}");
            return None;
        }
        let hostname = crate::lsl::hostname();
        let mut seen = vec![false; session.streams.len()];
        // Markers come at any time, maybe never: the events outlet is there from the start.
        if let Some(events) = session.streams.iter().position(|s| s.topic == EVENTS_TOPIC) {
            let spec = OutletSpec {
                name: "graspdb_events".into(),
                stream_type: "Markers".into(),
                channel_count: 1,
                channel_format: ChannelFormat::String,
                source_id: format!("graspdb:{hostname}:{EVENTS_TOPIC}"),
                nominal_srate: 0.0,
                desc_xml: channels_xml(&[("event".into(), "", "Marker")]),
            };
            if tx
                .try_send(OutSample { stream: events, lsl_time: 0.0, values: None, first: Some(spec) })
                .is_ok()
            {
                seen[events] = true;
            }
        }
        Some(Box::new(LslTap {
            tx,
            map: LslTimeMap::new(&session.clock),
            seen,
            hostname,
            rates: self.rates.clone(),
            dropped: Arc::new(AtomicU64::new(0)),
            gone: false,
        }))
    }
}

fn channels_xml(labels: &[Label]) -> String {
    let mut s = String::from("<channels>");
    for (label, unit, kind) in labels {
        s.push_str(&format!(
            "<channel><label>{}</label><unit>{unit}</unit><type>{kind}</type></channel>",
            xml_escape(label)
        ));
    }
    s.push_str("</channels><acquisition><manufacturer>graspdb</manufacturer></acquisition>");
    s
}

/// The values of a message the outlets publish, its stream type and (on demand) the
/// channel labels; `None` for messages that are not published.
/// A channel's label, unit and type (XDF's `desc/channels` conventions).
type Label = (String, &'static str, &'static str);

fn values_of(message: &TapMessage<'_>, want_labels: bool) -> Option<(Values, &'static str, Vec<Label>)> {
    let mut labels = Vec::new();
    let values = match message.payload {
        Payload::Tf(tf) if message.spec.topic.ends_with("/tf") => {
            let mut v = Vec::with_capacity(tf.transforms.len() * 7);
            for t in &tf.transforms {
                v.extend_from_slice(&t.translation_m);
                v.extend_from_slice(&t.rotation_xyzw);
                if want_labels {
                    for (axis, unit, kind) in [
                        ("x", "meters", "PositionX"),
                        ("y", "meters", "PositionY"),
                        ("z", "meters", "PositionZ"),
                        ("qx", "normalized", "OrientationX"),
                        ("qy", "normalized", "OrientationY"),
                        ("qz", "normalized", "OrientationZ"),
                        ("qw", "normalized", "OrientationW"),
                    ] {
                        labels.push((format!("{}_{axis}", t.child_frame_id), unit, kind));
                    }
                }
            }
            return Some((Values::Numbers(v), "MoCap", labels));
        }
        Payload::Glove(g) => {
            if want_labels {
                for finger in ["thumb", "index", "middle", "ring", "little"] {
                    labels.push((format!("{finger}_flexure"), "normalized", "Flexure"));
                }
            }
            return Some((Values::Numbers(g.flexure.to_vec()), "Glove", labels));
        }
        Payload::Force(f) => {
            let calibrated = f.force_n.len() == f.channels.len() && !f.force_n.is_empty();
            if want_labels {
                for c in &f.channels {
                    labels.push((c.clone(), if calibrated { "newtons" } else { "counts" }, "Force"));
                }
            }
            let v =
                if calibrated { f.force_n.clone() } else { f.counts.iter().map(|&c| f64::from(c)).collect() };
            return Some((Values::Numbers(v), "Force", labels));
        }
        Payload::Gaze(g) => {
            if want_labels {
                labels = vec![
                    ("gaze_x".into(), "normalized", "ScreenX"),
                    ("gaze_y".into(), "normalized", "ScreenY"),
                    ("valid".into(), "boolean", "Validity"),
                ];
            }
            Values::Numbers(vec![g.x, g.y, if g.valid { 1.0 } else { 0.0 }])
        }
        Payload::Event(e) if message.spec.topic == EVENTS_TOPIC => {
            if want_labels {
                labels.push(("event".into(), "", "Marker"));
            }
            let text = serde_json::json!({
                "kind": e.kind, "device": e.device, "start_ns": e.start_ns, "end_ns": e.end_ns, "detail": e.detail,
            })
            .to_string();
            return Some((Values::Strings(vec![text]), "Markers", labels));
        }
        _ => return None,
    };
    Some((values, "Gaze", labels))
}

impl Tap for LslTap {
    fn message(&mut self, message: &TapMessage<'_>) {
        if self.gone || message.spec.message_type == MessageType::LslSample {
            return;
        }
        let first = !self.seen.get(message.stream).copied().unwrap_or(true);
        let Some((values, stream_type, labels)) = values_of(message, first) else { return };
        let spec = first.then(|| {
            let (count, format) = match &values {
                Values::Numbers(v) => (v.len(), ChannelFormat::Double64),
                Values::Strings(v) => (v.len(), ChannelFormat::String),
            };
            let is_events = message.spec.topic == EVENTS_TOPIC;
            OutletSpec {
                name: if is_events { "graspdb_events".into() } else { message.spec.device.clone() },
                stream_type: stream_type.into(),
                channel_count: count,
                channel_format: format,
                source_id: format!("graspdb:{}:{}", self.hostname, message.spec.topic),
                nominal_srate: if is_events {
                    0.0
                } else {
                    self.rates.get(&message.spec.device).copied().unwrap_or(0.0)
                },
                desc_xml: channels_xml(&labels),
            }
        });
        let sample = OutSample {
            stream: message.stream,
            lsl_time: self.map.to_lsl(message.publish_time_ns),
            values: Some(values),
            first: spec,
        };
        match self.tx.try_send(sample) {
            Ok(()) => {
                if let Some(s) = self.seen.get_mut(message.stream) {
                    *s = true;
                }
            }
            Err(TrySendError::Full(_)) => {
                self.dropped.fetch_add(1, Ordering::Relaxed);
            }
            Err(TrySendError::Disconnected(_)) => self.gone = true,
        }
    }

    fn end(&mut self) {
        let dropped = self.dropped.load(Ordering::Relaxed);
        if dropped > 0 {
            tracing::error!("LSL outlets: {dropped} messages dropped (the outlet thread fell behind)");
        }
        // Dropping the sender ends the outlet thread, which closes the outlets.
        let (tx, _) = crossbeam_channel::bounded(1);
        self.tx = tx;
        self.gone = true;
    }
}
