//! Live taps (what the Foxglove server and the LSL outlets are built on): a tap opened for
//! a session sees every message the writer writes, in the order written, with the bytes
//! written, and its end; a tap that does nothing useful costs the file nothing.
#![allow(clippy::unwrap_used)]

use std::sync::{Arc, Mutex};
use std::time::Duration;

use graspdb::archive;
use graspdb::capture::streams::StreamSpec;
use graspdb::capture::streams::{Payload, WriterGone};
use graspdb::capture::tap::{Tap, TapMessage, TapOutput, TapPlan, TapSession, TapSource};
use graspdb::capture::{self, SessionRequest};
use graspdb::catalog::SessionState;
use graspdb::config::Config;
use graspdb::encoding::{Event, Header, MessageType};
use graspdb::live::stage::{self, Decisions, Stage, StageSpec};
use graspdb::paths::DataDir;

#[derive(Default)]
struct Seen {
    session: Option<(String, Vec<String>)>,
    messages: Vec<(String, u32, u64, u64, Vec<u8>)>,
    ended: bool,
}

struct Recorder(Arc<Mutex<Seen>>);

impl Tap for Recorder {
    fn message(&mut self, m: &TapMessage<'_>) {
        let topic = m.spec.topic.clone();
        self.0.lock().unwrap().messages.push((
            topic,
            m.sequence,
            m.log_time_ns,
            m.publish_time_ns,
            m.cdr.to_vec(),
        ));
    }
    fn end(&mut self) {
        self.0.lock().unwrap().ended = true;
    }
}

struct Source(Arc<Mutex<Seen>>);

impl TapSource for Source {
    fn open(&self, session: &TapSession<'_>, _: TapOutput) -> Option<Box<dyn Tap>> {
        let topics = session.streams.iter().map(|s: &StreamSpec| s.topic.clone()).collect();
        self.0.lock().unwrap().session = Some((session.id.to_string(), topics));
        Some(Box::new(Recorder(self.0.clone())))
    }
}

/// A source that declines every session: nothing changes.
struct Declines;

impl TapSource for Declines {
    fn open(&self, _: &TapSession<'_>, _: TapOutput) -> Option<Box<dyn Tap>> {
        None
    }
}

#[test]
fn a_tap_sees_every_written_message_with_its_bytes_and_the_end() {
    let dir = tempfile::tempdir().unwrap();
    let data = DataDir::create(dir.path()).unwrap();
    let config = Config::embedded().unwrap();
    let seen = Arc::new(Mutex::new(Seen::default()));
    let request = SessionRequest {
        scenario: "tap".into(),
        subject: "s1".into(),
        taps: vec![Arc::new(Declines), Arc::new(Source(seen.clone()))],
        ..Default::default()
    };
    let session = capture::start(&data, &config, &request).unwrap();
    let id = session.id.clone();
    std::thread::sleep(Duration::from_millis(1500));
    let report = session.stop().unwrap();
    assert_eq!(report.state, SessionState::Complete, "{:?}", report.error);

    let seen = seen.lock().unwrap();
    assert!(seen.ended, "the tap was told the session ended");
    let (sid, topics) = seen.session.clone().unwrap();
    assert_eq!(sid, id);
    let (messages, damage) = archive::read_messages(&report.file, None).unwrap();
    assert!(damage.is_none());
    assert!(messages.len() > 300, "{} messages", messages.len());
    assert_eq!(seen.messages.len(), messages.len(), "one tap call per written message");
    for (m, (topic, seq, log, publish, cdr)) in messages.iter().zip(&seen.messages) {
        assert_eq!((&m.topic, m.sequence, m.log_time_ns, m.publish_time_ns), (topic, *seq, *log, *publish));
        assert_eq!(&m.data, cdr, "{topic}: the tap's bytes are the file's");
    }
    for m in &messages {
        assert!(topics.contains(&m.topic), "{} was in the tap's stream table", m.topic);
    }
}

/// A stage that counts the tracker frames it is given, `delay` each, and writes the count
/// every 100 frames and once more when its input ends.
struct Counter {
    frames: u64,
    last_stamp: u64,
    delay: Duration,
}

impl Counter {
    fn event(&self, kind: &str) -> Payload {
        Payload::Event(Event {
            header: Header::new(self.last_stamp, ""),
            kind: kind.into(),
            device: "tracker".into(),
            start_ns: 0,
            end_ns: 0,
            detail: self.frames.to_string(),
        })
    }
}

impl Stage for Counter {
    type Input = u64;

    fn decide(&mut self, stamp: u64, out: &mut Decisions) -> Result<(), WriterGone> {
        std::thread::sleep(self.delay);
        self.frames += 1;
        self.last_stamp = stamp;
        if self.frames.is_multiple_of(100) {
            out.send(0, stamp, self.event("so_far"))?;
        }
        Ok(())
    }

    fn finish(&mut self, out: &mut Decisions) -> Result<(), WriterGone> {
        out.send(0, self.last_stamp, self.event("total"))
    }
}

/// Declares `/counter/frames` and counts the session's `/tf` frames on a stage.
struct CounterSource {
    delay: Duration,
    queue: usize,
}

impl TapSource for CounterSource {
    fn outputs(&self, plan: &TapPlan<'_>) -> Vec<StreamSpec> {
        assert!(plan.devices.iter().any(|d| d.kind == "liberty"), "the plan names the devices");
        assert!(plan.streams.iter().any(|s| s.topic == "/tf"), "the plan has the device streams");
        vec![StreamSpec {
            topic: "/counter/frames".into(),
            device: String::new(),
            message_type: MessageType::Event,
        }]
    }

    fn open(&self, session: &TapSession<'_>, output: TapOutput) -> Option<Box<dyn Tap>> {
        let tf = session.streams.iter().position(|s| s.topic == "/tf")?;
        assert_eq!(session.streams[output.streams()[0]].topic, "/counter/frames");
        let select: stage::Select<u64> =
            Box::new(move |m: &TapMessage<'_>| (m.stream == tf).then_some(m.publish_time_ns));
        let counter = Counter { frames: 0, last_stamp: 0, delay: self.delay };
        stage::spawn(
            StageSpec { name: "counter".into(), queue: self.queue },
            select,
            counter,
            output,
            session.clock,
        )
    }
}

/// A stage's event: kind, count, log time, publish time.
type StageEvent = (String, u64, u64, u64);

/// Records 1.5 s with a counting stage; returns the stage's events (kind, count, log time,
/// publish time), the file's `/tf` frames and the drops counted on the stage's stream.
fn record_with_counter(delay: Duration, queue: usize) -> (Vec<StageEvent>, u64, u64) {
    let dir = tempfile::tempdir().unwrap();
    let data = DataDir::create(dir.path()).unwrap();
    let config = Config::embedded().unwrap();
    let request = SessionRequest {
        scenario: "tap".into(),
        subject: "s1".into(),
        taps: vec![Arc::new(CounterSource { delay, queue })],
        ..Default::default()
    };
    let session = capture::start(&data, &config, &request).unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    let report = session.stop().unwrap();
    assert_eq!(report.state, SessionState::Complete, "{:?}", report.error);
    let (messages, damage) = archive::read_messages(&report.file, None).unwrap();
    assert!(damage.is_none());
    let frames = messages.iter().filter(|m| m.topic == "/tf").count() as u64;
    let events = messages
        .iter()
        .filter(|m| m.topic == "/counter/frames")
        .map(|m| {
            let e = Event::decode(&m.data).unwrap();
            (e.kind, e.detail.parse().unwrap(), m.log_time_ns, m.publish_time_ns)
        })
        .collect();
    let drops = report.streams.iter().find(|s| s.topic == "/counter/frames").unwrap().drops;
    (events, frames, drops)
}

#[test]
fn a_stage_writes_its_decisions_into_the_session_and_sees_every_frame_to_the_end() {
    let (events, frames, drops) = record_with_counter(Duration::from_micros(200), 4096);
    assert!(frames > 300, "{frames} /tf frames");
    assert_eq!(drops, 0, "a stage that keeps up skips nothing");
    let (kind, total, _, _) = events.last().unwrap().clone();
    assert_eq!((kind.as_str(), total), ("total", frames), "the stage saw every frame the file holds");
    assert_eq!(events.len() as u64, frames / 100 + 1);
    for (_, _, log, publish) in &events {
        assert!(log >= publish, "a decision is logged when made ({log}), after its frame ({publish})");
    }
}

#[test]
fn a_stage_that_falls_behind_skips_counts_and_never_holds_up_the_recorder() {
    // 10 ms a frame against 240 frames a second, with 8 frames of queue.
    let (events, frames, drops) = record_with_counter(Duration::from_millis(10), 8);
    let (kind, seen, _, _) = events.last().unwrap().clone();
    assert_eq!(kind, "total");
    assert!(drops > frames / 3, "{drops} of {frames} frames skipped");
    assert_eq!(seen + drops, frames, "every frame is either decided on or counted as skipped");
}
