//! Live taps (what the Foxglove server and the LSL outlets are built on): a tap opened for
//! a session sees every message the writer writes, in the order written, with the bytes
//! written, and its end; a tap that does nothing useful costs the file nothing.
#![allow(clippy::unwrap_used)]

use std::sync::{Arc, Mutex};
use std::time::Duration;

use graspdb::archive;
use graspdb::capture::streams::StreamSpec;
use graspdb::capture::tap::{Tap, TapMessage, TapSession, TapSource};
use graspdb::capture::{self, SessionRequest};
use graspdb::catalog::SessionState;
use graspdb::config::Config;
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
    fn open(&self, session: &TapSession<'_>) -> Option<Box<dyn Tap>> {
        let topics = session.streams.iter().map(|s: &StreamSpec| s.topic.clone()).collect();
        self.0.lock().unwrap().session = Some((session.id.to_string(), topics));
        Some(Box::new(Recorder(self.0.clone())))
    }
}

/// A source that declines every session: nothing changes.
struct Declines;

impl TapSource for Declines {
    fn open(&self, _: &TapSession<'_>) -> Option<Box<dyn Tap>> {
        None
    }
}

#[test]
fn a_tap_sees_every_written_message_with_its_bytes_and_the_end() {
    let dir = tempfile::tempdir().unwrap();
    let data = DataDir::create(dir.path()).unwrap();
    let config = Config::embedded().unwrap();
    let seen = Arc::new(Mutex::new(Seen::default()));
    let sources: Vec<Arc<dyn TapSource>> = vec![Arc::new(Declines), Arc::new(Source(seen.clone()))];
    let request = SessionRequest { scenario: "tap".into(), subject: "s1".into(), ..Default::default() };
    let session = capture::start_with_taps(&data, &config, &request, &sources).unwrap();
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
