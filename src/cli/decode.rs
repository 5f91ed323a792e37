//! `graspdb decode`: a raw device byte dump to JSON lines.

use std::io::{Read, Write};
use std::path::PathBuf;

use anyhow::Context;
use clap::{Args, ValueEnum};
use firmware_host::codec::Codec;
use firmware_host::forceboard::codec::{Decoder as ForceDecoder, Event as ForceEvent};
use firmware_host::glove5dt::codec::{Decoder as GloveDecoder, Event as GloveEvent};
use firmware_host::liberty::codec::{parse_item_list, Decoder as LibertyDecoder, Event, DRIVER_ITEMS};

use super::Output;

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum Protocol {
    /// Polhemus Liberty / Patriot / Latus, binary or ASCII (detected).
    Liberty,
    /// 5DT Data Glove 5 sample packets (and info blocks).
    Glove5dt,
    /// Force board `a0,...,aN-1` lines.
    Forceboard,
}

#[derive(Debug, Args)]
pub struct DecodeArgs {
    #[arg(long, value_enum)]
    pub protocol: Protocol,
    /// Liberty: the tracker's output list (a binary frame does not describe its items),
    /// e.g. 2,4,1. Default: the list the driver configures (2,7,8,9,1).
    #[arg(long)]
    pub items: Option<String>,
    /// Force board: the channel count the host requested (default: taken from each line).
    #[arg(long)]
    pub channels: Option<u8>,
    /// The dump to decode; stdin when absent or `-`.
    pub file: Option<PathBuf>,
}

/// Bytes read from the input and pushed into the codec at a time: well below every codec's
/// input bound (64 KiB), so nothing is dropped however large the dump is.
const READ_CHUNK: usize = 4096;

pub fn run(args: &DecodeArgs, _out: &Output) -> anyhow::Result<()> {
    let (input, name): (Box<dyn Read>, String) = match args.file.as_ref() {
        Some(p) if p.as_os_str() != "-" => (
            Box::new(std::fs::File::open(p).with_context(|| format!("cannot read {}", p.display()))?),
            p.display().to_string(),
        ),
        _ => (Box::new(std::io::stdin().lock()), "stdin".into()),
    };
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    let decoded = match args.protocol {
        Protocol::Liberty => {
            let items = match args.items.as_deref() {
                Some(text) => parse_item_list(text).map_err(|e| anyhow::anyhow!("--items {text:?}: {e}"))?,
                None => DRIVER_ITEMS.to_vec(),
            };
            decode_stream(input, &name, LibertyDecoder::new(items), &mut out)
        }
        Protocol::Glove5dt => decode_stream(input, &name, GloveDecoder::new(), &mut out),
        Protocol::Forceboard => {
            let mut d = ForceDecoder::new();
            d.set_channels(args.channels);
            decode_stream(input, &name, d, &mut out)
        }
    };
    match decoded {
        // The reader went away (`decode … | head`): that is how such a pipe ends, not an error.
        Err(e) if stdout_closed(&e) => Ok(()),
        other => other,
    }
}

fn stdout_closed(e: &anyhow::Error) -> bool {
    e.downcast_ref::<std::io::Error>().is_some_and(|e| e.kind() == std::io::ErrorKind::BrokenPipe)
}

/// A device codec's events as JSON lines.
trait JsonLines: Codec {
    /// Whether the event is a frame, and its JSON line (an "error" key counts as an error).
    fn line(event: Self::Event) -> serde_json::Result<(bool, serde_json::Value)>;
}

impl JsonLines for LibertyDecoder {
    fn line(event: Event) -> serde_json::Result<(bool, serde_json::Value)> {
        Ok(match event {
            Event::Record(r) => (true, serde_json::to_value(&r)?),
            Event::StationMap { detected, active } => {
                (false, serde_json::json!({"station_map": {"detected": detected, "active": active}}))
            }
            Event::WhoAmI(text) => (false, serde_json::json!({"who_am_i": text})),
            Event::Error(e) => (false, serde_json::json!({"error": e.to_string()})),
        })
    }
}

impl JsonLines for GloveDecoder {
    fn line(event: GloveEvent) -> serde_json::Result<(bool, serde_json::Value)> {
        Ok(match event {
            GloveEvent::Sample(s) => (true, serde_json::json!({"sample": s})),
            GloveEvent::Info(i) => (false, serde_json::json!({"info": i})),
            GloveEvent::Ack => (false, serde_json::json!({"ack": true})),
            GloveEvent::Error(e) => (false, serde_json::json!({"error": e.to_string()})),
        })
    }
}

impl JsonLines for ForceDecoder {
    fn line(event: ForceEvent) -> serde_json::Result<(bool, serde_json::Value)> {
        Ok(match event {
            ForceEvent::Reading(r) => (true, serde_json::json!({"counts": r.counts})),
            ForceEvent::Error(e) => (false, serde_json::json!({"error": e.to_string()})),
        })
    }
}

/// Reads `input` in [`READ_CHUNK`] pieces through `codec`, printing one JSON line per event
/// as it comes, then the summary line. Memory stays bounded whatever the input's size.
fn decode_stream<C: JsonLines>(
    mut input: impl Read,
    name: &str,
    mut codec: C,
    out: &mut impl Write,
) -> anyhow::Result<()> {
    let mut buf = vec![0u8; READ_CHUNK];
    let (mut frames, mut errors, mut bytes) = (0u64, 0u64, 0u64);
    let mut drain = |codec: &mut C, out: &mut dyn Write| -> anyhow::Result<()> {
        while let Some(event) = codec.next_event() {
            let (frame, value) = C::line(event)?;
            frames += u64::from(frame);
            errors += u64::from(value.get("error").is_some());
            writeln!(out, "{value}")?;
        }
        Ok(())
    };
    loop {
        let n = match input.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(anyhow::Error::new(e).context(format!("cannot read {name}"))),
        };
        bytes += n as u64;
        codec.push(&buf[..n]);
        drain(&mut codec, out)?;
    }
    codec.finish();
    drain(&mut codec, out)?;
    writeln!(
        out,
        "{}",
        serde_json::json!({"summary": {"frames": frames, "errors": errors, "bytes": bytes}})
    )?;
    out.flush()?;
    Ok(())
}
