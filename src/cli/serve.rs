//! `graspdb serve`: the appliance — HTTP API, dashboard, job worker, capture supervisor.

use std::net::SocketAddr;
use std::path::Path;
use std::sync::Arc;

use anyhow::{bail, Context};
use clap::Args;
use rand::RngCore;

use super::{Cli, Output};
use crate::api;
use crate::capture::supervisor::Supervisor;
use crate::config::Config;
use crate::jobs::{Registry, Runner};
use crate::live::foxglove::FoxgloveServer;
use crate::paths::DataDir;

/// The generated token's file in the data directory.
pub const TOKEN_FILE: &str = "api-token";

#[derive(Debug, Args)]
pub struct ServeArgs {
    /// Address and port to listen on [default: the config's api.listen, 127.0.0.1:8080].
    #[arg(long)]
    pub listen: Option<SocketAddr>,
    /// An access token (at least 16 characters), accepted besides the config's api.tokens.
    #[arg(long, env = "GRASPDB_TOKEN", hide_env_values = true)]
    pub token: Option<String>,
    /// Address and port of the Foxglove WebSocket server [default: the config's
    /// foxglove.listen, 127.0.0.1:8765]; turns it on even when the config has it off.
    #[arg(long, value_name = "ADDR")]
    pub foxglove_listen: Option<SocketAddr>,
    /// Runs no Foxglove WebSocket server, whatever the config says.
    #[arg(long, conflicts_with = "foxglove_listen")]
    pub no_foxglove: bool,
}

pub fn run(args: &ServeArgs, cli: &Cli, data: &DataDir, out: &Output) -> anyhow::Result<()> {
    let config = Config::load(cli.config.as_deref())?;
    let listen = args.listen.unwrap_or(config.api.listen);
    let mut foxglove_config = config.foxglove.clone();
    if let Some(addr) = args.foxglove_listen {
        foxglove_config.enabled = true;
        foxglove_config.listen = addr;
    }
    if args.no_foxglove {
        foxglove_config.enabled = false;
    }
    let mut tokens = config.api.tokens.clone();
    if let Some(t) = &args.token {
        if t.len() < 16 || !t.chars().all(|c| c.is_ascii_graphic()) {
            bail!("--token / GRASPDB_TOKEN: at least 16 printable characters without spaces");
        }
        tokens.push(t.clone());
    }
    // Only a token made by this start is shown: a later start (whose output lands in the
    // journal) names the file instead.
    let token_file = data.root().join(TOKEN_FILE);
    let from_file = if tokens.is_empty() {
        let (t, origin) = token_file_token(&token_file).context("access token")?;
        tokens.push(t.clone());
        Some((t, origin))
    } else {
        None
    };
    let runtime =
        tokio::runtime::Builder::new_multi_thread().enable_all().build().context("tokio runtime")?;
    runtime.block_on(async move {
        let listener = tokio::net::TcpListener::bind(listen)
            .await
            .with_context(|| format!("cannot listen on {listen}"))?;
        let addr = listener.local_addr()?;
        let lsl_outlets =
            config.lsl.outlets.then(|| Arc::new(crate::live::lsl_outlets::LslOutletSource::new(&config)));
        let supervisor = Supervisor::new(data.clone(), config)?;
        if let Some(source) = lsl_outlets {
            supervisor.add_tap_source(source);
        }
        // A live view that cannot listen (the port taken) is logged, and the box records
        // without it: the files are the record.
        let foxglove = if foxglove_config.enabled {
            match FoxgloveServer::start(&foxglove_config).await {
                Ok(server) => {
                    supervisor.add_tap_source(server.tap_source());
                    Some(server)
                }
                Err(e) => {
                    tracing::error!("{e}; serving without the live view");
                    None
                }
            }
        } else {
            None
        };
        let foxglove_url =
            foxglove.as_ref().map(|f| format!("ws://{}:{}", foxglove_config.listen.ip(), f.port()));
        let registry = Arc::new(Registry::builtin());
        let runner = Runner::start(data.clone(), registry.clone())?;
        let state = api::AppState::new(data.clone(), supervisor, registry, runner.waker(), &tokens);
        let new_token = match &from_file {
            Some((t, TokenOrigin::Created)) => Some(t.as_str()),
            _ => None,
        };
        let token_file_shown = from_file.as_ref().map(|_| token_file.display().to_string());
        let info = serde_json::json!({
            "address": format!("http://{addr}/"),
            "token": new_token,
            "token_file": token_file_shown,
            "foxglove": foxglove_url,
        });
        out.emit(&info, || {
            let mut s = format!("graspdb serving on http://{addr}/  (dashboard at /, API at /api/v1)\n");
            match &foxglove_url {
                Some(url) => s.push_str(&format!(
                    "Foxglove live view on {url}  (Open connection > Foxglove WebSocket)\n"
                )),
                None => s.push_str("Foxglove live view: off\n"),
            }
            match (&from_file, new_token) {
                (Some(_), Some(t)) => s.push_str(&format!(
                    "access token (new): {t}\n  (kept in {}; shown only this once)\n",
                    token_file.display()
                )),
                (Some(_), None) => s.push_str(&format!("access token: in {}\n", token_file.display())),
                (None, _) => {
                    s.push_str("access token: as configured (api.tokens / --token / GRASPDB_TOKEN)\n")
                }
            }
            s
        })?;
        api::launch(listener, state, shutdown_signal()).await.context("HTTP server")?;
        if let Some(f) = foxglove {
            f.stop().await;
        }
        runner.stop();
        tracing::info!("stopped");
        anyhow::Ok(())
    })
}

/// Whether the token file was there or made now.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum TokenOrigin {
    Existing,
    Created,
}

/// The token in `path` (`<data>/api-token`), created (random, 0600) on first start.
fn token_file_token(path: &Path) -> anyhow::Result<(String, TokenOrigin)> {
    match std::fs::read_to_string(path) {
        Ok(t) if t.trim().len() >= 16 => return Ok((t.trim().to_string(), TokenOrigin::Existing)),
        Ok(_) => bail!("{} holds no usable token (delete it to make a new one)", path.display()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(e).with_context(|| path.display().to_string()),
    }
    let mut bytes = [0u8; 24];
    rand::rngs::OsRng.fill_bytes(&mut bytes);
    let token = hex::encode(bytes);
    let mut options = std::fs::OpenOptions::new();
    options.write(true).create_new(true);
    #[cfg(unix)]
    std::os::unix::fs::OpenOptionsExt::mode(&mut options, 0o600);
    let mut f = options.open(path).with_context(|| path.display().to_string())?;
    std::io::Write::write_all(&mut f, format!("{token}\n").as_bytes())?;
    f.sync_all()?;
    Ok((token, TokenOrigin::Created))
}

/// SIGINT or SIGTERM.
async fn shutdown_signal() {
    let ctrl_c = async {
        if let Err(e) = tokio::signal::ctrl_c().await {
            tracing::error!("cannot listen for Ctrl-C: {e}");
            std::future::pending::<()>().await;
        }
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(e) => {
                tracing::error!("cannot listen for SIGTERM: {e}");
                std::future::pending::<()>().await;
            }
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        () = ctrl_c => {}
        () = term => {}
    }
    eprintln!("graspdb: stopping (recording sessions are finished first)");
}
