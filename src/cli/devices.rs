//! `graspdb devices list | probe`.

use clap::Subcommand;
use serde::Serialize;

use super::Output;
use crate::capture;
use crate::config::Config;

#[derive(Debug, Subcommand)]
pub enum DevicesCommand {
    /// Serial ports and V4L2 video devices present on this machine.
    List,
    /// Talk to each configured device (station map and who-am-I, glove info block, ...)
    /// and print what it said; nothing is recorded.
    Probe,
}

#[derive(Serialize)]
struct Listing {
    serial_ports: Vec<serde_json::Value>,
    video_devices: Vec<serde_json::Value>,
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
            let listing = Listing { serial_ports, video_devices, errors };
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
