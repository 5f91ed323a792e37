//! Helpers the serial device tests share: reading a link for a while, and streaming bytes
//! through a pty pair into a decoder.
#![allow(dead_code)] // each test file uses some of them

use firmware_host::codec::Codec;
use firmware_host::link::Link;
use std::io::{Read, Write};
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
