//! `graspdb decode`: a raw device byte dump to JSON lines.

use std::io::{Read, Write};
use std::path::PathBuf;

use anyhow::Context;
use clap::{Args, ValueEnum};
use firmware_host::liberty::codec::{parse_item_list, Decoder, Event, DRIVER_ITEMS};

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

pub fn run(args: &DecodeArgs, _out: &Output) -> anyhow::Result<()> {
    let bytes = read_input(args.file.as_ref())?;
    match args.protocol {
        Protocol::Liberty => decode_liberty(&bytes, args.items.as_deref()),
        Protocol::Glove5dt => {
            use firmware_host::glove5dt::codec::{decode_all, Event as G};
            emit_lines(&bytes, decode_all(&bytes, 0), |ev| match ev {
                G::Sample(s) => (true, serde_json::json!({"sample": s})),
                G::Info(i) => (false, serde_json::json!({"info": i})),
                G::Ack => (false, serde_json::json!({"ack": true})),
                G::Error(e) => (false, serde_json::json!({"error": e.to_string()})),
            })
        }
        Protocol::Forceboard => {
            use firmware_host::forceboard::codec::{decode_all, Event as F};
            emit_lines(&bytes, decode_all(&bytes, args.channels), |ev| match ev {
                F::Reading(r) => (true, serde_json::json!({"counts": r.counts})),
                F::Error(e) => (false, serde_json::json!({"error": e.to_string()})),
            })
        }
    }
}

fn read_input(file: Option<&PathBuf>) -> anyhow::Result<Vec<u8>> {
    let mut bytes = Vec::new();
    match file {
        Some(p) if p.as_os_str() != "-" => {
            bytes = std::fs::read(p).with_context(|| format!("cannot read {}", p.display()))?;
        }
        _ => {
            std::io::stdin().read_to_end(&mut bytes).context("cannot read stdin")?;
        }
    }
    Ok(bytes)
}

/// JSON lines of decoded events, then the summary line. `line` says whether an event is
/// a frame and gives its JSON; anything with an "error" key counts as an error.
fn emit_lines<E>(
    bytes: &[u8],
    events: Vec<E>,
    line: impl Fn(E) -> (bool, serde_json::Value),
) -> anyhow::Result<()> {
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    let (mut frames, mut errors) = (0u64, 0u64);
    for ev in events {
        let (frame, value) = line(ev);
        frames += u64::from(frame);
        errors += u64::from(value.get("error").is_some());
        writeln!(out, "{value}")?;
    }
    writeln!(
        out,
        "{}",
        serde_json::json!({"summary": {"frames": frames, "errors": errors, "bytes": bytes.len()}})
    )?;
    out.flush()?;
    Ok(())
}

fn decode_liberty(bytes: &[u8], items: Option<&str>) -> anyhow::Result<()> {
    let items = match items {
        Some(text) => parse_item_list(text).map_err(|e| anyhow::anyhow!("--items {text:?}: {e}"))?,
        None => DRIVER_ITEMS.to_vec(),
    };
    let mut decoder = Decoder::new(items);
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    let (mut frames, mut errors) = (0u64, 0u64);
    let mut emit = |ev: Event, out: &mut dyn Write| -> anyhow::Result<()> {
        let line = match ev {
            Event::Record(r) => {
                frames += 1;
                serde_json::to_value(&r)?
            }
            Event::StationMap { detected, active } => {
                serde_json::json!({"station_map": {"detected": detected, "active": active}})
            }
            Event::WhoAmI(text) => serde_json::json!({"who_am_i": text}),
            Event::Error(e) => {
                errors += 1;
                serde_json::json!({"error": e.to_string()})
            }
        };
        writeln!(out, "{line}")?;
        Ok(())
    };
    for chunk in bytes.chunks(4096) {
        decoder.push(chunk);
        while let Some(ev) = decoder.next_event() {
            emit(ev, &mut out)?;
        }
    }
    decoder.finish();
    while let Some(ev) = decoder.next_event() {
        emit(ev, &mut out)?;
    }
    writeln!(
        out,
        "{}",
        serde_json::json!({"summary": {"frames": frames, "errors": errors, "bytes": bytes.len()}})
    )?;
    out.flush()?;
    Ok(())
}
