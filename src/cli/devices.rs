//! `graspdb devices list | probe`.

use clap::Subcommand;
use serde::Serialize;

use super::Output;
use crate::capture;
use crate::config::Config;

#[derive(Debug, Subcommand)]
pub enum DevicesCommand {
    /// Serial ports and V4L2 video devices present on this machine, the LSL streams on the
    /// lab network, and the configured `lsl` devices with the stream each would record.
    List,
    /// Talk to each configured device (station map and who-am-I, glove info block, ...)
    /// and print what it said; nothing is recorded.
    Probe,
}

#[derive(Serialize)]
struct Listing {
    serial_ports: Vec<serde_json::Value>,
    video_devices: Vec<serde_json::Value>,
    lsl_streams: Vec<serde_json::Value>,
    lsl_devices: Vec<serde_json::Value>,
    errors: Vec<String>,
}

pub fn run(cmd: &DevicesCommand, config: Option<&std::path::Path>, out: &Output) -> anyhow::Result<()> {
    match cmd {
        DevicesCommand::List => {
            let mut errors = Vec::new();
            let serial_ports = match serialport::available_ports() {
                Ok(ports) => ports
                    .into_iter()
                    .map(|p| serde_json::json!({"path": p.port_name, "type": format!("{:?}", p.port_type)}))
                    .collect(),
                Err(e) => {
                    errors.push(format!("serial ports: {e}"));
                    Vec::new()
                }
            };
            let video_devices = match firmware_host::camera::list_devices() {
                Ok(devs) => devs
                    .into_iter()
                    .map(|d| serde_json::json!({"path": d.path.display().to_string(), "name": d.name}))
                    .collect(),
                Err(e) => {
                    errors.push(format!("video devices: {e}"));
                    Vec::new()
                }
            };
            let (lsl_streams, lsl_devices) = lsl_listing(config, &mut errors);
            let listing = Listing { serial_ports, video_devices, lsl_streams, lsl_devices, errors };
            out.emit(&listing, || {
                let mut s = String::from("serial ports:\n");
                for p in &listing.serial_ports {
                    s.push_str(&format!(
                        "  {}  {}\n",
                        p["path"].as_str().unwrap_or("?"),
                        p["type"].as_str().unwrap_or("")
                    ));
                }
                s.push_str("video devices:\n");
                for v in &listing.video_devices {
                    s.push_str(&format!(
                        "  {}  {}\n",
                        v["path"].as_str().unwrap_or("?"),
                        v["name"].as_str().unwrap_or("")
                    ));
                }
                s.push_str("LSL streams:\n");
                for l in &listing.lsl_streams {
                    s.push_str(&format!(
                        "  {}  type={} source_id={} {}x{} @ {} Hz  {}\n",
                        l["name"].as_str().unwrap_or("?"),
                        l["type"].as_str().unwrap_or(""),
                        l["source_id"].as_str().unwrap_or(""),
                        l["channel_count"],
                        l["channel_format"].as_str().unwrap_or(""),
                        l["nominal_srate"],
                        l["address"].as_str().unwrap_or("")
                    ));
                }
                s.push_str("lsl devices:\n");
                for d in &listing.lsl_devices {
                    s.push_str(&format!(
                        "  {}  query {}  -> {}\n",
                        d["name"].as_str().unwrap_or("?"),
                        d["query"].as_str().unwrap_or(""),
                        d["stream"]["name"].as_str().unwrap_or("(not found)")
                    ));
                }
                for e in &listing.errors {
                    s.push_str(&format!("error: {e}\n"));
                }
                s
            })
        }
        DevicesCommand::Probe => {
            let config = Config::load(config)?;
            let results = capture::probe(&config);
            let failed = results.iter().filter(|r| !r.ok).count();
            out.emit(&results, || {
                let mut s = String::new();
                for r in &results {
                    match &r.error {
                        None => s.push_str(&format!(
                            "{:<14} {:<11} ok    {} {}\n               {}\n",
                            r.device, r.kind, r.model, r.serial, r.info
                        )),
                        Some(e) => s.push_str(&format!("{:<14} {:<11} FAIL  {e}\n", r.device, r.kind)),
                    }
                }
                s
            })?;
            if failed > 0 {
                anyhow::bail!("{failed} of {} devices did not answer", results.len());
            }
            Ok(())
        }
    }
}

fn stream_json(f: &crate::lsl::inlet::Found) -> serde_json::Value {
    let i = &f.info;
    serde_json::json!({
        "name": i.name, "type": i.stream_type, "source_id": i.source_id,
        "channel_count": i.channel_count, "channel_format": i.channel_format.name(),
        "nominal_srate": i.nominal_srate, "hostname": i.hostname, "uid": i.uid,
        "address": f.data_addr().to_string(),
    })
}

/// The LSL streams answering within a second, and each configured `lsl` device with the
/// stream it would record.
fn lsl_listing(
    config: Option<&std::path::Path>,
    errors: &mut Vec<String>,
) -> (Vec<serde_json::Value>, Vec<serde_json::Value>) {
    let config = match Config::load(config) {
        Ok(c) => c,
        Err(e) => {
            errors.push(format!("config: {e}"));
            return (Vec::new(), Vec::new());
        }
    };
    let mut peers = vec![crate::lsl::loopback()];
    for d in &config.devices {
        if let crate::config::DeviceKind::Lsl(l) = &d.kind {
            peers.extend(l.known_peers.iter().copied());
        }
    }
    let found = match crate::lsl::inlet::resolve("", std::time::Duration::from_secs(1), 0, &peers) {
        Ok(f) => f,
        Err(e) => {
            errors.push(format!("LSL streams: {e}"));
            Vec::new()
        }
    };
    let devices = config
        .devices
        .iter()
        .filter_map(|d| match &d.kind {
            crate::config::DeviceKind::Lsl(l) => {
                let query = capture::lsl_inlet::query(l);
                let stream = found.iter().find(|f| f.info.matches(&query)).map(stream_json);
                Some(serde_json::json!({"name": d.name, "query": query, "stream": stream}))
            }
            _ => None,
        })
        .collect();
    (found.iter().map(stream_json).collect(), devices)
}
