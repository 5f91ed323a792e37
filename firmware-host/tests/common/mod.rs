//! Helpers the serial device tests share: reading a link for a while, streaming bytes
//! through a pty pair into a decoder, the golden conformance files (`conformance/<device>/`)
//! and what the fault tests look for in a stream ([`DeviceEvent`]).
#![allow(dead_code)] // each test file uses some of them

use firmware_host::codec::Codec;
use firmware_host::link::Link;
use serde_json::Value;
use std::io::{ErrorKind, Read, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Reads for `secs`; returns (arrival time, event) pairs.
pub fn collect<P: Read + Write, C: Codec>(link: &mut Link<P, C>, secs: f64) -> Vec<(Instant, C::Event)> {
    let mut out = Vec::new();
    let mut events = Vec::new();
    let until = Instant::now() + Duration::from_secs_f64(secs);
    while Instant::now() < until {
        link.read_events(&mut events).expect("read");
        let now = Instant::now();
        out.extend(events.drain(..).map(|e| (now, e)));
    }
    out
}

/// Reads for `secs`; returns the events `keep` takes (as it maps them) and all the others.
pub fn stream_for<P: Read + Write, C: Codec, T>(
    link: &mut Link<P, C>,
    secs: f64,
    mut keep: impl FnMut(C::Event) -> Result<T, C::Event>,
) -> (Vec<T>, Vec<C::Event>) {
    let (mut kept, mut other) = (Vec::new(), Vec::new());
    for (_, ev) in collect(link, secs) {
        match keep(ev) {
            Ok(t) => kept.push(t),
            Err(ev) => other.push(ev),
        }
    }
    (kept, other)
}

/// Writes `bytes` into a pty pair in pieces of `chunk` and decodes what the slave reads
/// with `decoder`, finishing at the end.
pub fn over_pty<C: Codec>(decoder: C, bytes: &[u8], chunk: usize) -> Vec<C::Event> {
    let (mut master, slave) = serialport::TTYPort::pair().expect("pty pair");
    let mut link = Link::new(slave, decoder);
    let data = bytes.to_vec();
    let writer = std::thread::spawn(move || {
        for piece in data.chunks(chunk) {
            master.write_all(piece).expect("write");
            std::thread::sleep(Duration::from_millis(1));
        }
        master
    });
    let (mut got, mut received) = (Vec::new(), 0);
    let mut buf = [0u8; 256];
    let deadline = Instant::now() + Duration::from_secs(10);
    while received < bytes.len() && Instant::now() < deadline {
        let n = link.read_available(&mut buf).expect("read");
        received += n;
        link.decoder_mut().push(&buf[..n]);
        link.decoder_mut().drain_events(&mut got);
    }
    let _master = writer.join().expect("writer");
    assert_eq!(received, bytes.len(), "all bytes arrive");
    link.decoder_mut().finish();
    link.decoder_mut().drain_events(&mut got);
    got
}

/// A JSON value through text, so that f32 values compare by their shortest decimal form.
pub fn to_value<T: serde::Serialize>(v: &T) -> Value {
    serde_json::from_str(&serde_json::to_string(v).expect("serialise")).expect("reparse")
}

/// The golden files of one device: `tests/conformance/<device>/`.
pub fn golden_dir(device: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/conformance").join(device)
}

/// One golden file: the bytes of `<name>.bin` and the document of `<name>.json` (the
/// decoder's settings and the `events` it must produce).
pub struct Golden {
    pub name: String,
    pub bytes: Vec<u8>,
    pub doc: Value,
}

impl Golden {
    /// The events the bytes decode to.
    pub fn events(&self) -> &Value {
        &self.doc["events"]
    }
}

/// Every `.bin` of `device` with its paired `.json`, by name; at least `min` of them.
pub fn golden_files(device: &str, min: usize) -> Vec<Golden> {
    let mut paths: Vec<PathBuf> = std::fs::read_dir(golden_dir(device))
        .expect("conformance dir")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == "bin"))
        .collect();
    paths.sort();
    let out: Vec<Golden> = paths
        .into_iter()
        .map(|bin| {
            let text = std::fs::read_to_string(bin.with_extension("json")).expect("paired json");
            Golden {
                name: bin.file_stem().expect("stem").to_string_lossy().to_string(),
                bytes: std::fs::read(&bin).expect("bin"),
                doc: serde_json::from_str(&text).expect("parse json"),
            }
        })
        .collect();
    assert!(out.len() >= min, "golden files missing: run regenerate_conformance");
    out
}

/// Writes `<name>.bin` and `<name>.json` of `device` (the regenerate tests).
pub fn write_golden(device: &str, name: &str, bytes: &[u8], doc: &Value) {
    let dir = golden_dir(device);
    std::fs::create_dir_all(&dir).expect("mkdir");
    let text = serde_json::to_string_pretty(doc).expect("json") + "\n";
    std::fs::write(dir.join(format!("{name}.bin")), bytes).expect("write bin");
    std::fs::write(dir.join(format!("{name}.json")), text).expect("write json");
}

/// The golden file `name` of `files`, checked against its recipe's bytes and events.
pub fn check_recipe<'a>(files: &'a [Golden], name: &str, bytes: &[u8], events: &Value) -> &'a Golden {
    let file = files.iter().find(|f| f.name == name).unwrap_or_else(|| panic!("{name} missing"));
    assert_eq!(file.bytes, bytes, "{name}: bytes differ from recipe");
    assert_eq!(file.events(), events, "{name}: json differs from recipe");
    file
}

/// What the fault tests tell apart in a device's event stream.
pub trait DeviceEvent {
    /// The decoder's error type.
    type DecodeError: std::fmt::Debug;
    /// A sample (reading, record) of the device.
    fn is_data(&self) -> bool;
    /// The decode error this event reports, if it is one.
    fn error(&self) -> Option<&Self::DecodeError>;
}

impl DeviceEvent for firmware_host::forceboard::codec::Event {
    type DecodeError = firmware_host::forceboard::codec::DecodeError;
    fn is_data(&self) -> bool {
        matches!(self, Self::Reading(_))
    }
    fn error(&self) -> Option<&Self::DecodeError> {
        match self {
            Self::Error(e) => Some(e),
            _ => None,
        }
    }
}

impl DeviceEvent for firmware_host::glove5dt::codec::Event {
    type DecodeError = firmware_host::glove5dt::codec::DecodeError;
    fn is_data(&self) -> bool {
        matches!(self, Self::Sample(_))
    }
    fn error(&self) -> Option<&Self::DecodeError> {
        match self {
            Self::Error(e) => Some(e),
            _ => None,
        }
    }
}

impl DeviceEvent for firmware_host::liberty::codec::Event {
    type DecodeError = firmware_host::liberty::codec::DecodeError;
    fn is_data(&self) -> bool {
        matches!(self, Self::Record(_))
    }
    fn error(&self) -> Option<&Self::DecodeError> {
        match self {
            Self::Error(e) => Some(e),
            _ => None,
        }
    }
}

/// How many of `evs` are samples.
pub fn data_count<E: DeviceEvent>(evs: &[(Instant, E)]) -> usize {
    evs.iter().filter(|(_, e)| e.is_data()).count()
}

/// The decode errors among `evs`.
pub fn decode_errors<E: DeviceEvent>(evs: &[(Instant, E)]) -> Vec<&E::DecodeError> {
    evs.iter().filter_map(|(_, e)| e.error()).collect()
}

/// After a stall: the longest gap between two samples, and how long ago the last arrived.
/// Asserts that the stall lost whole packets only (no decode error).
pub fn stall_gap<E: DeviceEvent>(evs: &[(Instant, E)]) -> (Duration, Duration) {
    let times: Vec<Instant> = evs.iter().filter(|(_, e)| e.is_data()).map(|(t, _)| *t).collect();
    let longest = times.windows(2).map(|w| w[1] - w[0]).max().unwrap_or_default();
    let since_last = times.last().expect("samples").elapsed();
    assert!(decode_errors(evs).is_empty(), "a stall loses whole packets only: {:?}", decode_errors(evs));
    (longest, since_last)
}

/// Right after an unplug: the next read on `link` fails at once, with `BrokenPipe` (how
/// serialport reports the hang-up).
pub fn assert_hung_up<P: Read + Write, C: Codec>(link: &mut Link<P, C>) {
    let t = Instant::now();
    let mut buf = [0u8; 64];
    let err = loop {
        match link.read_available(&mut buf) {
            Err(e) => break e,
            Ok(_) => assert!(t.elapsed() < Duration::from_secs(1), "no error within 1 s"),
        }
    };
    assert_eq!(err.kind(), ErrorKind::BrokenPipe, "{err}");
}

/// Feeds `bytes` to `dec` in pieces of `chunk` (calling `after_piece` after each), then
/// finishes it; returns every event and checks that nothing stays buffered.
pub fn decode_chunked<C: Codec>(
    mut dec: C,
    bytes: &[u8],
    chunk: usize,
    mut after_piece: impl FnMut(&C),
) -> Vec<C::Event> {
    let mut out = Vec::new();
    for piece in bytes.chunks(chunk.max(1)) {
        dec.push(piece);
        out.extend(std::iter::from_fn(|| dec.next_event()));
        after_piece(&dec);
    }
    dec.finish();
    out.extend(std::iter::from_fn(|| dec.next_event()));
    assert_eq!(dec.buffered(), 0, "finish leaves nothing behind");
    out
}

/// Config for the threaded (real-time) camera tests. An unoptimised build needs ~200 ms to
/// JPEG-encode a 640×480 frame (`jpeg-encoder` at opt-level 0) and ~40 ms to add the
/// noise, so debug builds stream raw noise-free RGB (~9 ms a frame); release builds
/// stream the default JPEG.
pub fn live_camera_config() -> firmware_host::camera::emulator::EmulatedCameraConfig {
    use firmware_host::camera::emulator::EmulatedCameraConfig;
    if cfg!(debug_assertions) {
        EmulatedCameraConfig {
            format: firmware_host::camera::PixelFormat::Rgb8,
            noise_amplitude: 0,
            ..EmulatedCameraConfig::default()
        }
    } else {
        EmulatedCameraConfig::default()
    }
}

/// Every golden file of `device` (at least `min` of them) decodes, by `decode`, to its
/// events; `how` names the way in a failure (`directly`, `over pty`).
pub fn assert_golden_decodes(device: &str, min: usize, how: &str, mut decode: impl FnMut(&Golden) -> Value) {
    for g in golden_files(device, min) {
        assert_eq!(&decode(&g), g.events(), "{} {how}", g.name);
    }
}
