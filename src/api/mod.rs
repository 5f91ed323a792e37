//! The HTTP API of the appliance (axum): `fn app(state) -> Router` and [`launch`].
//!
//! Resources live under `/api/v1`, one module each; every handler returns
//! `Result<_, ApiError>`; every route but `GET /healthz` and the dashboard's static shell
//! (`/`, `/assets/*`, which hold no data) requires `Authorization: Bearer <token>`
//! ([`auth::Authorized`]). Catalog work runs on the blocking pool through [`Db`]; capture
//! goes through the [`Supervisor`].
//!
//! ```no_run
//! use std::sync::Arc;
//! use graspdb::{api, capture::supervisor::Supervisor, config::Config, jobs, paths::DataDir};
//! # async fn run() -> anyhow::Result<()> {
//! let data = DataDir::create("./graspdb-data")?;
//! let supervisor = Supervisor::new(data.clone(), Config::embedded()?)?;
//! let registry = Arc::new(jobs::Registry::builtin());
//! let runner = jobs::Runner::start(data.clone(), registry.clone())?;
//! let state = api::AppState::new(data, supervisor, registry, runner.waker(), &["a-token-of-16-chars+".into()]);
//! let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
//! api::launch(listener, state, async { let _ = tokio::signal::ctrl_c().await; }).await?;
//! runner.stop();
//! # Ok(()) }
//! ```

pub mod auth;
mod body;
mod calibrations;
mod common;
mod contract;
mod dashboard;
mod devices;
pub mod error;
mod exports;
pub(crate) mod jobs;
mod metrics;
pub mod openapi;
mod scenarios;
mod schemas;
mod sessions;
mod subjects;
mod trajectory;
mod validate;

use std::future::Future;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use axum::extract::{FromRequest, FromRequestParts, Request};
use axum::http::request::Parts;
use axum::http::StatusCode;
use axum::routing::get;
use axum::Router;
use serde::de::DeserializeOwned;
use tokio::sync::watch;

pub use error::ApiError;
pub use exports::spool::clean_stale as clean_stale_spools;

use crate::capture::supervisor::Supervisor;
use crate::catalog::Catalog;
use crate::jobs::{JobWaker, Registry};
use crate::paths::DataDir;

/// Largest request body accepted; bigger ones get 413 from `body::read_whole_body`, the one
/// place that reads bodies off the connection.
pub const BODY_LIMIT_BYTES: u64 = 64 * 1024;
/// How long a graceful shutdown waits for open connections after sessions are stopped.
const DRAIN_TIMEOUT: Duration = Duration::from_secs(10);

/// What every handler shares.
#[derive(Clone)]
pub struct AppState {
    inner: Arc<Shared>,
}

struct Shared {
    data: DataDir,
    db: Arc<Db>,
    supervisor: Arc<Supervisor>,
    registry: Arc<Registry>,
    jobs: JobWaker,
    tokens: auth::Tokens,
    /// Becomes true when the server shuts down (ends live streams).
    closing: watch::Sender<bool>,
}

impl AppState {
    pub fn new(
        data: DataDir,
        supervisor: Arc<Supervisor>,
        registry: Arc<Registry>,
        jobs: JobWaker,
        tokens: &[String],
    ) -> Self {
        let db = Arc::new(Db::new(data.catalog()));
        let (closing, _) = watch::channel(false);
        Self {
            inner: Arc::new(Shared {
                data,
                db,
                supervisor,
                registry,
                jobs,
                tokens: auth::Tokens::new(tokens),
                closing,
            }),
        }
    }

    pub fn data(&self) -> &DataDir {
        &self.inner.data
    }

    pub fn supervisor(&self) -> &Arc<Supervisor> {
        &self.inner.supervisor
    }

    fn token_valid(&self, token: &str) -> bool {
        !self.inner.tokens.is_empty() && self.inner.tokens.valid(token)
    }

    /// Runs `f` with a catalog connection on the blocking pool.
    pub async fn db<T, F>(&self, f: F) -> Result<T, ApiError>
    where
        T: Send + 'static,
        F: FnOnce(&mut Catalog) -> Result<T, ApiError> + Send + 'static,
    {
        let db = self.inner.db.clone();
        // Wait (async) for one of the pool's connections before taking a blocking thread,
        // so a burst of requests neither opens connections nor piles up threads.
        let permit = db
            .permits
            .clone()
            .acquire_owned()
            .await
            .map_err(|_| ApiError::internal("catalog pool closed"))?;
        tokio::task::spawn_blocking(move || {
            let out = db.with(f);
            drop(permit);
            out
        })
        .await?
    }

    /// Runs blocking work (device I/O, file reads) on the blocking pool.
    pub async fn blocking<T, F>(&self, f: F) -> Result<T, ApiError>
    where
        T: Send + 'static,
        F: FnOnce() -> Result<T, ApiError> + Send + 'static,
    {
        tokio::task::spawn_blocking(f).await?
    }

    fn closing(&self) -> watch::Receiver<bool> {
        self.inner.closing.subscribe()
    }
}

/// A pool of catalog connections (SQLite in WAL mode: readers run in parallel). At most
/// `SIZE` are in use at once; the others wait for a permit.
pub struct Db {
    path: PathBuf,
    idle: Mutex<Vec<Catalog>>,
    permits: Arc<tokio::sync::Semaphore>,
}

impl Db {
    const SIZE: usize = 8;
    const KEEP_IDLE: usize = Self::SIZE;

    pub fn new(path: PathBuf) -> Self {
        Self {
            path,
            idle: Mutex::new(Vec::new()),
            permits: Arc::new(tokio::sync::Semaphore::new(Self::SIZE)),
        }
    }

    fn with<T>(&self, f: impl FnOnce(&mut Catalog) -> Result<T, ApiError>) -> Result<T, ApiError> {
        let pooled = self.idle.lock().ok().and_then(|mut v| v.pop());
        let mut catalog = match pooled {
            Some(c) => c,
            None => Catalog::open(&self.path)?,
        };
        let out = f(&mut catalog);
        if let Ok(mut idle) = self.idle.lock() {
            if idle.len() < Self::KEEP_IDLE {
                idle.push(catalog);
            }
        }
        out
    }
}

/// The whole router: `/healthz`, the dashboard, `/metrics` and `/api/v1/*`.
pub fn app(state: AppState) -> Router {
    let api = Router::new()
        .merge(scenarios::routes())
        .merge(calibrations::routes())
        .merge(subjects::routes())
        .merge(devices::routes())
        .merge(sessions::routes())
        .merge(exports::routes())
        .merge(jobs::routes())
        .route("/openapi.json", get(openapi::openapi_json));
    let protected = Router::new()
        .nest("/api/v1", api)
        .route("/metrics", get(metrics::metrics))
        .route_layer(axum::middleware::from_extractor_with_state::<auth::Authorized, _>(state.clone()));
    Router::new()
        .route("/healthz", get(healthz))
        .merge(dashboard::routes())
        .merge(protected)
        .fallback(not_found)
        .method_not_allowed_fallback(method_not_allowed)
        .layer(axum::middleware::from_fn_with_state(body::BodyPolicy::SERVER, body::read_whole_body))
        .with_state(state)
}

/// Limits on client connections, so that clients which never finish a request cannot
/// hold connections (and their memory and file descriptors) forever.
#[derive(Debug, Clone, Copy)]
pub struct ConnectionLimits {
    /// How long a client may take to send a request's line and headers, counted from the
    /// moment the server waits for them: on a new connection and again after each answer on
    /// a kept-alive one. So this also closes idle keep-alive connections, and a client that
    /// trickles its headers byte by byte. (The body has its own limit, [`body::BodyPolicy`].)
    pub header_read_timeout: Duration,
}

impl ConnectionLimits {
    /// The server's: 30 s for the head of a request, and of idle keep-alive.
    pub const SERVER: Self = Self { header_read_timeout: Duration::from_secs(30) };
}

/// Serves `app(state)` on `listener` until `shutdown` resolves; then stops every recording
/// session (each ends `complete`), ends live streams and waits (at most 10 s) for open
/// requests to finish.
pub async fn launch(
    listener: tokio::net::TcpListener,
    state: AppState,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    launch_with_limits(listener, state, shutdown, ConnectionLimits::SERVER).await
}

/// [`launch`] with other connection limits (tests use short ones).
///
/// Connections are served by hyper's HTTP/1 server directly rather than `axum::serve`,
/// which sets no timer and so no header read timeout.
pub async fn launch_with_limits(
    listener: tokio::net::TcpListener,
    state: AppState,
    shutdown: impl Future<Output = ()> + Send + 'static,
    limits: ConnectionLimits,
) -> std::io::Result<()> {
    let router = app(state.clone());
    let stopping = state.clone();
    let graceful = async move {
        shutdown.await;
        tracing::info!("shutting down: stopping recording sessions");
        let sup = stopping.supervisor().clone();
        match tokio::task::spawn_blocking(move || sup.shutdown()).await {
            Ok(reports) => {
                for (id, r) in reports {
                    match r {
                        Ok(report) => tracing::info!(session = %id, state = report.state.as_str(), "stopped"),
                        Err(e) => tracing::error!(session = %id, "could not stop cleanly: {e}"),
                    }
                }
            }
            Err(e) => tracing::error!("stopping sessions failed: {e}"),
        }
        stopping.inner.closing.send_replace(true);
    };
    let mut http = hyper::server::conn::http1::Builder::new();
    http.timer(hyper_util::rt::TokioTimer::new()).header_read_timeout(limits.header_read_timeout);
    let connections = hyper_util::server::graceful::GracefulShutdown::new();
    let mut listener = listener;
    tokio::pin!(graceful);
    loop {
        tokio::select! {
            // `accept` of axum's `Listener` logs and retries failed accepts (EMFILE, ...).
            (stream, peer) = axum::serve::Listener::accept(&mut listener) => {
                let service = hyper_util::service::TowerToHyperService::new(router.clone());
                let conn = http.serve_connection(hyper_util::rt::TokioIo::new(stream), service);
                let conn = connections.watch(conn);
                tokio::spawn(async move {
                    if let Err(e) = conn.await {
                        tracing::debug!(%peer, "connection ended: {e}");
                    }
                });
            }
            () = &mut graceful => break,
        }
    }
    // No new connections; idle ones close now, the others after their current answer.
    drop(listener);
    tokio::select! {
        () = connections.shutdown() => {}
        () = tokio::time::sleep(DRAIN_TIMEOUT) => {
            tracing::warn!("open connections did not finish within {DRAIN_TIMEOUT:?}; closing them");
        }
    }
    Ok(())
}

/// Liveness: `ok` while the server runs. No token needed.
#[utoipa::path(get, path = "/healthz", tag = "health", security(()),
    responses((status = 200, description = "Alive", content_type = "text/plain", body = String)))]
pub(crate) async fn healthz() -> &'static str {
    "ok\n"
}

async fn not_found(uri: axum::http::Uri) -> ApiError {
    ApiError::not_found(format!("no route {}", uri.path()))
}

async fn method_not_allowed() -> ApiError {
    ApiError::new(StatusCode::METHOD_NOT_ALLOWED, "method_not_allowed", "method not allowed on this route")
}

/// `axum::Json` with errors in the API's format.
pub struct ApiJson<T>(pub T);

impl<S: Send + Sync, T: DeserializeOwned> FromRequest<S> for ApiJson<T> {
    type Rejection = ApiError;

    /// Only a JSON object is a body (serde would also read a struct from an array).
    async fn from_request(req: Request, state: &S) -> Result<Self, Self::Rejection> {
        let axum::Json(v) = axum::Json::<serde_json::Value>::from_request(req, state).await?;
        if !v.is_object() {
            return Err(ApiError::unprocessable("the body must be a JSON object"));
        }
        serde_json::from_value(v).map(Self).map_err(|e| {
            ApiError::unprocessable(format!("invalid body: {}", crate::input::short_message(&e.to_string())))
        })
    }
}

/// `axum::extract::Query` with errors in the API's format.
pub struct ApiQuery<T>(pub T);

impl<S: Send + Sync, T: DeserializeOwned> FromRequestParts<S> for ApiQuery<T> {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, Self::Rejection> {
        let axum::extract::Query(v) = axum::extract::Query::<T>::from_request_parts(parts, state).await?;
        Ok(Self(v))
    }
}

/// `axum::extract::Path` with errors in the API's format.
pub struct ApiPath<T>(pub T);

impl<S: Send + Sync, T: DeserializeOwned + Send> FromRequestParts<S> for ApiPath<T> {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, Self::Rejection> {
        let axum::extract::Path(v) = axum::extract::Path::<T>::from_request_parts(parts, state).await?;
        Ok(Self(v))
    }
}
