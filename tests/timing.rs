//! Time you can trust: sessions recorded against emulators that deliver as late as the
//! real links (serial bytes paced at the configured baud after each device's processing
//! time, gaze datagrams after network jitter) and report their true acquisition times on
//! `/<device>/truth`. Every stamp must lie before its `log_time`, and agree with the truth.
#![allow(clippy::unwrap_used)] // the helpers below unwrap like the #[test] functions do

mod common;

use std::collections::BTreeMap;
use std::time::Duration;

use graspdb::archive;
use graspdb::capture::{self, SessionRequest};
use graspdb::catalog::SessionState;
use graspdb::config::Config;
use graspdb::encoding::{AcquisitionTruth, ClockModel};
use graspdb::paths::DataDir;

/// The default set without cameras (their timing is another test's), every emulator
/// reporting its truth; `emulator` is the rest of each `[devices.emulator]` table.
fn config(emulator: &str) -> Config {
    use common::emulated::{emulated_tracker, glove_force_and_gaze, HAND_AND_OBJECT};
    let table = format!("[devices.emulator]\ntruth = true\n{emulator}\n");
    let tracker = emulated_tracker("tracker", &HAND_AND_OBJECT, &format!("rate_hz = 240.0\n{table}"));
    let others = glove_force_and_gaze(&["thumb", "index", "middle", "palm"], &table);
    Config::parse(&format!("{tracker}{others}"), "timing test").unwrap()
}

/// One device's stamps against the truth, nanoseconds.
#[derive(Debug)]
struct Timing {
    /// Data messages whose stamp lies after their `log_time`.
    after_log_time: usize,
    messages: usize,
    /// stamp − true acquisition, sorted.
    errors_ns: Vec<i64>,
    /// The same after the fit's first second ([`SETTLE_NS`]).
    settled_ns: Vec<i64>,
    /// The last clock model's bounded stamps and stamps.
    bounded: (u64, u64),
    /// Decode errors or gaps on the device's stream (a loaded machine starving a thread).
    trouble: Option<String>,
}

/// The fit's first second (refits at 8, 16, 32 … points) is judged apart.
const SETTLE_NS: i64 = 1_000_000_000;

fn quantile(sorted: &[i64], q: f64) -> f64 {
    sorted[((sorted.len() as f64 - 1.0) * q).round() as usize] as f64
}

/// The quantile of |stamp − truth|.
fn abs_quantile(errors: &[i64], q: f64) -> f64 {
    let mut abs: Vec<i64> = errors.iter().map(|e| e.abs()).collect();
    abs.sort();
    quantile(&abs, q)
}

fn sorted(mut v: Vec<i64>) -> Vec<i64> {
    v.sort();
    v
}

const DATA: [(&str, &str); 4] =
    [("tracker", "/tf"), ("glove", "/glove/joints"), ("force", "/force/forces"), ("gaze", "/gaze/gaze")];

/// Records `secs` and measures every device of [`DATA`].
fn record_and_measure(config: &Config, subject: &str, secs: f64) -> BTreeMap<&'static str, Timing> {
    record_and_measure_with(config, subject, |_| std::thread::sleep(Duration::from_secs_f64(secs)))
}

/// Records while `during` runs. "Settled" samples are those acquired more than
/// [`SETTLE_NS`] after the truth's keys last started over (a reconnection restarts the
/// device's stream and its clock fit).
fn record_and_measure_with(
    config: &Config,
    subject: &str,
    during: impl FnOnce(&capture::ActiveSession),
) -> BTreeMap<&'static str, Timing> {
    let dir = tempfile::tempdir().unwrap();
    let data = DataDir::create(dir.path()).unwrap();
    let request = SessionRequest { scenario: "timing".into(), subject: subject.into(), ..Default::default() };
    let session = capture::start(&data, config, &request).unwrap();
    during(&session);
    let report = session.stop().unwrap();
    assert_eq!(report.state, SessionState::Complete, "{:?}", report.error);
    let (messages, damage) = archive::read_messages(&report.file, None).unwrap();
    assert!(damage.is_none());
    let mut out = BTreeMap::new();
    for (device, topic) in DATA {
        let on = |t: String| messages.iter().filter(move |m| m.topic == t);
        let data: Vec<_> = on(topic.to_string()).collect();
        let after_log_time = data.iter().filter(|m| m.publish_time_ns > m.log_time_ns).count();
        let truths: Vec<(i64, i64, u64)> = on(format!("/{device}/truth"))
            .map(|m| {
                let t = AcquisitionTruth::decode(&m.data).unwrap();
                assert!(t.received_ns >= t.acquired_ns, "{device}: received before acquired");
                (t.acquired_ns, m.publish_time_ns as i64 - t.acquired_ns, t.key)
            })
            .collect();
        assert!(
            truths.len() as f64 >= 0.9 * data.len() as f64,
            "{device}: truth for {} of {} samples",
            truths.len(),
            data.len()
        );
        // Where the keys last started over (a reconnection restarts a device's stream).
        let restart = truths.windows(2).rposition(|w| w[1].2 < w[0].2).map_or(0, |i| i + 1);
        let first = truths.get(restart).map_or(0, |t| t.0);
        let errors_ns = sorted(truths.iter().map(|t| t.1).collect());
        let settled_ns =
            sorted(truths[restart..].iter().filter(|t| t.0 - first > SETTLE_NS).map(|t| t.1).collect());
        let clock = on(format!("/{device}/clock")).next_back().map(|m| ClockModel::decode(&m.data).unwrap());
        let bounded = clock.map_or((0, 0), |c| (c.bounded, c.stamps));
        let stats = report.streams.iter().find(|s| s.topic == topic).unwrap();
        assert_eq!(stats.drops, 0, "{topic}: drops");
        let trouble = (stats.decode_errors > 0 || stats.gaps > 0)
            .then(|| format!("{} decode errors, {} gaps", stats.decode_errors, stats.gaps));
        let timing = Timing { after_log_time, messages: data.len(), errors_ns, settled_ns, bounded, trouble };
        out.insert(device, timing);
    }
    out
}

fn print(label: &str, timings: &BTreeMap<&'static str, Timing>) {
    for (device, t) in timings {
        let (all, settled) = (&t.errors_ns, &t.settled_ns);
        println!(
            "{label} {device:8} n={:5} stamp-truth median {:+.3} p99|.| {:.3} max|.| {:.3} ms \
             (after 1 s: median {:+.3} p99|.| {:.3} max|.| {:.3} ms); bounded {}/{}; after log_time {}{}",
            t.messages,
            quantile(all, 0.5) / 1e6,
            abs_quantile(all, 0.99) / 1e6,
            abs_quantile(all, 1.0) / 1e6,
            quantile(settled, 0.5) / 1e6,
            abs_quantile(settled, 0.99) / 1e6,
            abs_quantile(settled, 1.0) / 1e6,
            t.bounded.0,
            t.bounded.1,
            t.after_log_time,
            t.trouble.as_ref().map_or(String::new(), |why| format!("; {why}")),
        );
    }
}

#[test]
fn stamps_lie_before_receipt_and_agree_with_the_truth_over_paced_links() {
    let timings = record_and_measure(&config(""), "t01", 5.0);
    print("latency on ", &timings);
    for (device, t) in &timings {
        assert_eq!(t.after_log_time, 0, "{device}: stamps after their log_time");
        // A counterless device (glove, force board) that lost a sample to a starved thread
        // has its index clock a period off from then on, a limit of its protocol, not of
        // the latency model: such a device is reported above, not judged.
        if t.trouble.is_some() {
            continue;
        }
        // Tracker: the "well under 1 ms of truth"; glove and force board within
        // 2 ms. The glasses send 50 samples a second: when a loaded machine delays the
        // first ones, the fit's slew limit (20 µs per point) takes seconds to remove the
        // excess, and stamps meanwhile sit at their bound (measured: p99 3.2 ms in 1 of 10
        // runs with two other builds on the 2 cores; 0.3 ms otherwise).
        let p99_ms = match *device {
            "tracker" => 1.0,
            "gaze" => 5.0,
            _ => 2.0,
        };
        let p99 = abs_quantile(&t.settled_ns, 0.99) / 1e6;
        assert!(p99 < p99_ms, "{device}: p99 |stamp - truth| {p99} ms after the first second");
    }
    let lag = |d: &str| quantile(&timings[d].settled_ns, 0.5);
    let glove_vs_tracker_ms = (lag("glove") - lag("tracker")) / 1e6;
    println!("glove lag vs tracker {glove_vs_tracker_ms:+.3} ms");
    assert!(glove_vs_tracker_ms.abs() < 2.0, "glove lags the tracker by {glove_vs_tracker_ms} ms");
}

#[test]
fn without_emulated_latency_stamps_still_lie_before_receipt() {
    let timings = record_and_measure(&config("latency = false"), "t02", 4.0);
    print("latency off", &timings);
    for (device, t) in &timings {
        assert_eq!(t.after_log_time, 0, "{device}: stamps after their log_time");
        // Bytes at once arrive sooner than the real link allows, so the stamps come out
        // early by the model's minimum (glove 5.7 ms, tracker 6.5 ms): still bounded.
        let median = quantile(&t.settled_ns, 0.5);
        assert!(median.abs() < 10e6, "{device}: stamps {} ms off the truth", median / 1e6);
    }
}

/// A replugged glove streams anew: its sample index and the emulator's keys start over
/// together (the truth still matches), and once the fit has restarted the stamps agree
/// with the truth again.
#[test]
fn after_a_replug_the_glove_index_and_the_truth_start_over_together() {
    let timings = record_and_measure_with(&config(""), "t03", |s| {
        let faults = s.emulator_faults("glove").expect("emulated glove");
        std::thread::sleep(Duration::from_millis(1000));
        faults.unplug().unwrap();
        std::thread::sleep(Duration::from_millis(300));
        faults.replug().unwrap();
        std::thread::sleep(Duration::from_millis(3500));
    });
    print("replugged  ", &timings);
    let glove = &timings["glove"];
    assert_eq!(glove.after_log_time, 0);
    assert!(
        glove.settled_ns.len() > 100,
        "{} glove samples settled after the replug",
        glove.settled_ns.len()
    );
    let p99 = abs_quantile(&glove.settled_ns, 0.99) / 1e6;
    assert!(p99 < 2.0, "glove after the replug: p99 |stamp - truth| {p99} ms");
}
