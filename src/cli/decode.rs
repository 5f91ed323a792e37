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
}

#[derive(Debug, Args)]
pub struct DecodeArgs {
    #[arg(long, value_enum)]
    pub protocol: Protocol,
    /// The tracker's output list (a binary frame does not describe its items), e.g. 2,4,1.
    /// Default: the list the driver configures (2,7,8,9,1).
    #[arg(long)]
    pub items: Option<String>,
    /// The dump to decode; stdin when absent or `-`.
    pub file: Option<PathBuf>,
}

pub fn run(args: &DecodeArgs, _out: &Output) -> anyhow::Result<()> {
    let bytes = read_input(args.file.as_ref())?;
    match args.protocol {
        Protocol::Liberty => decode_liberty(&bytes, args.items.as_deref()),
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
