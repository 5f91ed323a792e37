//! The paced pty: with [`LineTiming`] an emulator's bytes reach the host no faster than
//! the baud rate allows (8N1: 10 bits per byte), and a sample's last byte no sooner than
//! its processing time plus its bytes on the wire after acquisition; faults still work.

use firmware_host::emu::{LineTiming, SerialSetup, TruthLog};
use firmware_host::forceboard::emulator::{ForceEmulator, ForceEmulatorConfig};
use firmware_host::forceboard::BAUD;
use firmware_host::glove5dt::emulator::{GloveEmulator, GloveEmulatorConfig};
use std::io::{Read, Write};
use std::time::{Duration, Instant};

fn open(path: &std::path::Path) -> serialport::TTYPort {
    serialport::new(path.to_string_lossy(), BAUD)
        .timeout(Duration::from_millis(20))
        .open_native()
        .expect("open the emulator's pty")
}

/// Reads for `secs`, returning (instant, bytes) of every read that returned data.
fn reads_for(port: &mut serialport::TTYPort, secs: f64) -> Vec<(Instant, usize)> {
    let mut buf = [0u8; 4096];
    let mut out = Vec::new();
    let end = Instant::now() + Duration::from_secs_f64(secs);
    while Instant::now() < end {
        match port.read(&mut buf) {
            Ok(n) if n > 0 => out.push((Instant::now(), n)),
            _ => {}
        }
    }
    out
}

/// A force board asked for more than the line carries (8 channels at 1000 lines/s, up to
/// 40 000 B/s, on a 9600-baud line of 960 B/s) sends at the line's rate: N bytes after
/// the first read took at least N × 10 / 9600 s, and not much more.
#[test]
fn a_saturated_line_delivers_bytes_at_the_baud_rate() {
    let baud = 9600;
    let line = LineTiming::new(baud, Duration::from_micros(500));
    let config = ForceEmulatorConfig {
        rate_hz: 1000.0,
        setup: SerialSetup { line: Some(line), ..SerialSetup::default() },
        ..ForceEmulatorConfig::default()
    };
    let emu = ForceEmulator::spawn(config).expect("spawn");
    let mut port = open(emu.link_path());
    // Timed from the start command: no byte can be on the line before it. (Timing from the
    // first read's return would let a late wake-up of that read shorten the interval.)
    let started = Instant::now();
    port.write_all(b"8\n").expect("start 8 channels");
    let reads = reads_for(&mut port, 1.0);
    let (t1, _) = *reads.last().expect("reads");
    let bytes: usize = reads.iter().map(|(_, n)| n).sum();
    let elapsed = t1.duration_since(started).as_secs_f64();
    let wire = bytes as f64 * 10.0 / f64::from(baud);
    println!("{bytes} bytes in {elapsed:.3} s after the start command; at {baud} baud they take {wire:.3} s");
    // Never faster than the line (one byte of rounding), nor much slower (a busy machine).
    assert!(
        elapsed + 10.0 / f64::from(baud) >= wire,
        "{bytes} bytes in {elapsed:.4} s beat the line's {wire:.4} s"
    );
    assert!(
        elapsed <= wire * 1.25 + 0.05,
        "{bytes} bytes in {elapsed:.4} s: far slower than the line's {wire:.4} s"
    );
    let _ = port.write_all(b"0\n");
}

/// Every glove sample (9 bytes at 19200 baud, 1 ms processing) is complete at the host no
/// sooner than 1 ms + 4.69 ms after its true acquisition, and the fastest within 2 ms more
/// (jitter 0.5 ms, the write step 0.5 ms); the truth log's
/// keys are the sample index since streaming started, from 0 again after a replug.
#[test]
fn glove_samples_arrive_after_processing_and_their_bytes_on_the_wire() {
    let baud = 19_200;
    let line = LineTiming {
        jitter: Duration::from_micros(500),
        seed: 1,
        ..LineTiming::new(baud, Duration::from_millis(1))
    };
    let truth = TruthLog::new();
    let config = GloveEmulatorConfig {
        setup: SerialSetup { line: Some(line), truth: Some(truth.clone()), ..SerialSetup::default() },
        ..GloveEmulatorConfig::default()
    };
    let emu = GloveEmulator::spawn(config).expect("spawn");
    let min = Duration::from_millis(1) + Duration::from_nanos(9 * 10 * 1_000_000_000 / baud as u64);
    let mut lags = Vec::new();
    for round in 0..2 {
        let mut port = open(emu.link_path());
        port.write_all(b"D").expect("stream");
        let mut pending = Vec::new();
        let mut index = 0u64;
        let end = Instant::now() + Duration::from_millis(800);
        let mut buf = [0u8; 512];
        while Instant::now() < end {
            if let Ok(n) = port.read(&mut buf) {
                let now = Instant::now();
                pending.extend_from_slice(&buf[..n]);
                while pending.len() >= 9 {
                    pending.drain(..9);
                    let acquired = truth
                        .take(index)
                        .unwrap_or_else(|| panic!("round {round}: no truth for sample {index}"));
                    let lag = now.duration_since(acquired);
                    assert!(
                        lag >= min,
                        "round {round}: sample {index} complete {lag:?} after acquisition, before {min:?}"
                    );
                    lags.push(lag);
                    index += 1;
                }
            }
        }
        assert!(index > 40, "round {round}: {index} samples");
        let _ = port.write_all(b"A");
        if round == 0 {
            emu.faults().unplug().expect("unplug");
            emu.faults().replug().expect("replug");
        }
    }
    lags.sort();
    let median = lags[lags.len() / 2];
    println!("glove lag: min {:?} median {median:?} max {:?} (model {min:?})", lags[0], lags[lags.len() - 1]);
    // Every sample respects the lower bound (asserted above). The median says how busy the
    // machine is, not how the emulator paces (under CI's load it rose to 8.8 ms), so only the
    // fastest sample is held to the model: on any machine some sample is delivered promptly.
    assert!(
        lags[0] < min + Duration::from_millis(2),
        "fastest sample {:?} against the model's {min:?}",
        lags[0]
    );
}
