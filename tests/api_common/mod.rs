//! An in-process server on 127.0.0.1 (port 0) with a temporary data directory, and a
//! client that sends the token. Shared by the `api_*` tests.
#![allow(dead_code, clippy::unwrap_used)]

use std::sync::Arc;
use std::time::Duration;

use graspdb::api::{self, AppState};
use graspdb::capture::supervisor::Supervisor;
use graspdb::catalog::Catalog;
use graspdb::config::Config;
use graspdb::jobs::{Registry, Runner};
use graspdb::paths::DataDir;

pub const TOKEN: &str = "test-token-0123456789abcdef";

pub struct Server {
    pub base: String,
    pub client: reqwest::Client,
    pub data: DataDir,
    pub state: AppState,
    shutdown: Option<tokio::sync::oneshot::Sender<()>>,
    handle: Option<tokio::task::JoinHandle<std::io::Result<()>>>,
    runner: Option<Runner>,
    _dir: Option<tempfile::TempDir>,
}

impl Server {
    pub async fn start() -> Self {
        let dir = tempfile::tempdir().unwrap();
        let data = DataDir::create(dir.path()).unwrap();
        let mut s = Self::start_in(data).await;
        s._dir = Some(dir);
        s
    }

    /// A server with other connection limits (short timeouts for the tests of them).
    pub async fn start_with_limits(limits: api::ConnectionLimits) -> Self {
        let dir = tempfile::tempdir().unwrap();
        let data = DataDir::create(dir.path()).unwrap();
        let mut s = Self::start_in_with_limits(data, limits).await;
        s._dir = Some(dir);
        s
    }

    /// A server over an existing data directory (kept by the caller).
    pub async fn start_in(data: DataDir) -> Self {
        Self::start_in_with_limits(data, api::ConnectionLimits::SERVER).await
    }

    async fn start_in_with_limits(data: DataDir, limits: api::ConnectionLimits) -> Self {
        let config = Config::embedded().unwrap();
        let supervisor = Supervisor::new(data.clone(), config).unwrap();
        let registry = Arc::new(Registry::builtin());
        let runner = Runner::start(data.clone(), registry.clone()).unwrap();
        let state = AppState::new(data.clone(), supervisor, registry, runner.waker(), &[TOKEN.to_string()]);
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let base = format!("http://{}", listener.local_addr().unwrap());
        let (tx, rx) = tokio::sync::oneshot::channel::<()>();
        let shutdown = async move {
            let _ = rx.await;
        };
        let handle = tokio::spawn(api::launch_with_limits(listener, state.clone(), shutdown, limits));
        let client = reqwest::Client::builder().timeout(Duration::from_secs(60)).build().unwrap();
        Self {
            base,
            client,
            data,
            state,
            shutdown: Some(tx),
            handle: Some(handle),
            runner: Some(runner),
            _dir: None,
        }
    }

    pub fn url(&self, path: &str) -> String {
        format!("{}{path}", self.base)
    }

    pub fn get(&self, path: &str) -> reqwest::RequestBuilder {
        self.client.get(self.url(path)).bearer_auth(TOKEN)
    }

    pub fn post(&self, path: &str, body: serde_json::Value) -> reqwest::RequestBuilder {
        self.client.post(self.url(path)).bearer_auth(TOKEN).json(&body)
    }

    pub fn delete(&self, path: &str) -> reqwest::RequestBuilder {
        self.client.delete(self.url(path)).bearer_auth(TOKEN)
    }

    pub async fn json(&self, path: &str) -> serde_json::Value {
        let r = self.get(path).send().await.unwrap();
        assert!(r.status().is_success(), "GET {path}: {}", r.status());
        r.json().await.unwrap()
    }

    pub fn catalog(&self) -> Catalog {
        Catalog::open(&self.data.catalog()).unwrap()
    }

    /// Graceful shutdown, as on SIGTERM: recording sessions are finished.
    pub async fn stop(mut self) {
        if let Some(tx) = self.shutdown.take() {
            let _ = tx.send(());
        }
        if let Some(h) = self.handle.take() {
            h.await.unwrap().unwrap();
        }
        if let Some(r) = self.runner.take() {
            tokio::task::spawn_blocking(move || r.stop()).await.unwrap();
        }
    }
}

/// Asserts an error answer: the status and the JSON error code.
pub async fn expect_error(r: reqwest::Response, status: u16, code: &str) -> String {
    let got = r.status().as_u16();
    let body: serde_json::Value = r.json().await.unwrap_or(serde_json::Value::Null);
    assert_eq!(got, status, "{body}");
    assert_eq!(body["error"]["code"], code, "{body}");
    let message = body["error"]["message"].as_str().unwrap_or_default().to_string();
    assert!(!message.is_empty(), "{body}");
    message
}

/// Creates a scenario and a subject over the API.
pub async fn scenario_and_subject(s: &Server, scenario: &str, subject: &str) {
    let r = s
        .post(
            "/api/v1/scenarios",
            serde_json::json!({"name": scenario, "task": "take the mug", "object": "mug"}),
        )
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    let r = s.post("/api/v1/subjects", serde_json::json!({"code": subject})).send().await.unwrap();
    assert_eq!(r.status(), 201);
}

pub fn sha256_hex(data: &[u8]) -> String {
    use sha2::Digest;
    hex::encode(sha2::Sha256::digest(data))
}
