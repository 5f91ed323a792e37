//! Request bodies are read whole before routing, and one over the limit is answered only
//! after it has been read.
//!
//! If the server answers a body that is too large while the client is still sending it and
//! then closes the connection, the unread bytes make the kernel reset the connection. The
//! client then sees "broken pipe" or "connection closed" instead of the 413 and its message.
//! Reading, and dropping, what the client sends avoids this. The reading has a cap and a time
//! limit: a body declared larger than the cap is answered at once, and the connection closes.

use std::time::Duration;

use axum::body::{Body, Bytes};
use axum::extract::{Request, State};
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use futures_util::StreamExt;

use super::{ApiError, BODY_LIMIT_BYTES};

/// How request bodies are read: what is kept, what is read and dropped, and for how long.
#[derive(Debug, Clone, Copy)]
pub struct BodyPolicy {
    /// The largest body handed on (bigger ones get 413).
    pub limit: u64,
    /// The most that is read, and dropped, of a body over the limit before its 413 is sent.
    pub drain_cap: u64,
    /// How long reading one request body may take.
    pub timeout: Duration,
}

impl BodyPolicy {
    /// The server's: 64 KiB kept, up to 16 MiB read before a 413, 30 s per body.
    pub const SERVER: Self =
        Self { limit: BODY_LIMIT_BYTES, drain_cap: 16 * 1024 * 1024, timeout: Duration::from_secs(30) };
}

/// Middleware: buffers the body (at most `policy.limit`) and hands it on, or answers 413 (too
/// large), 408 (not sent within `policy.timeout`) or 400 (the connection broke).
pub async fn read_whole_body(State(policy): State<BodyPolicy>, req: Request, next: Next) -> Response {
    let (parts, body) = req.into_parts();
    let declared = declared_length(&parts.headers);
    if declared.is_some_and(|n| n > policy.drain_cap) {
        return closing(too_large(&policy, declared));
    }
    let mut kept = Vec::new();
    let mut total: u64 = 0;
    let mut frames = body.into_data_stream();
    let read = tokio::time::timeout(policy.timeout, async {
        while let Some(chunk) = frames.next().await {
            let chunk = chunk?;
            total = total.saturating_add(chunk.len() as u64);
            if total <= policy.limit {
                kept.extend_from_slice(&chunk);
            } else {
                kept = Vec::new();
                if total > policy.drain_cap {
                    return Ok(false);
                }
            }
        }
        Ok::<bool, axum::Error>(true)
    })
    .await;
    match read {
        Ok(Ok(true)) if total <= policy.limit => {
            next.run(Request::from_parts(parts, Body::from(Bytes::from(kept)))).await
        }
        // All of it was read, so the connection can stay open.
        Ok(Ok(true)) => too_large(&policy, declared.or(Some(total))).into_response(),
        Ok(Ok(false)) => closing(too_large(&policy, declared)),
        Ok(Err(e)) => closing(ApiError::bad_request(format!("could not read the request body: {e}"))),
        Err(_) if total > policy.limit => closing(too_large(&policy, declared)),
        Err(_) => closing(ApiError::new(
            StatusCode::REQUEST_TIMEOUT,
            "request_timeout",
            format!(
                "the request body did not arrive within {} ms ({total} bytes came)",
                policy.timeout.as_millis()
            ),
        )),
    }
}

fn declared_length(headers: &HeaderMap) -> Option<u64> {
    headers.get(header::CONTENT_LENGTH)?.to_str().ok()?.trim().parse().ok()
}

fn too_large(policy: &BodyPolicy, size: Option<u64>) -> ApiError {
    let size = size.map_or_else(|| "more than that".to_string(), |n| format!("{n} bytes"));
    ApiError::new(
        StatusCode::PAYLOAD_TOO_LARGE,
        "payload_too_large",
        format!("a request body may hold at most {} bytes; this one has {size}", policy.limit),
    )
}

/// The answer, with the connection closed after it (the rest of the body stays unread).
fn closing(e: ApiError) -> Response {
    let mut r = e.into_response();
    r.headers_mut().insert(header::CONNECTION, HeaderValue::from_static("close"));
    r
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use axum::routing::post;
    use tokio::io::{AsyncReadExt, AsyncWriteExt};

    /// A server with `policy` whose one route answers the length of the body it got.
    async fn serve(policy: BodyPolicy) -> std::net::SocketAddr {
        let app = axum::Router::new()
            .route("/", post(|body: Bytes| async move { body.len().to_string() }))
            .layer(axum::middleware::from_fn_with_state(policy, read_whole_body));
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        tokio::spawn(async move { axum::serve(listener, app).await });
        addr
    }

    /// Sends `raw`, then reads the answer until the server closes or 5 s pass.
    async fn exchange(addr: std::net::SocketAddr, raw: &[u8]) -> String {
        let mut tcp = tokio::net::TcpStream::connect(addr).await.unwrap();
        tcp.write_all(raw).await.unwrap();
        let mut answer = Vec::new();
        let _ = tokio::time::timeout(Duration::from_secs(5), tcp.read_to_end(&mut answer)).await;
        String::from_utf8_lossy(&answer).into_owned()
    }

    const POLICY: BodyPolicy = BodyPolicy { limit: 10, drain_cap: 100, timeout: Duration::from_millis(300) };

    #[tokio::test]
    async fn a_body_that_stops_coming_gets_408_and_the_connection_closes() {
        let addr = serve(POLICY).await;
        let answer = exchange(addr, b"POST / HTTP/1.1\r\nHost: x\r\nContent-Length: 8\r\n\r\nabc").await;
        assert!(answer.starts_with("HTTP/1.1 408"), "{answer}");
        assert!(answer.contains("request_timeout") && answer.contains("3 bytes came"), "{answer}");
        assert!(answer.to_ascii_lowercase().contains("connection: close"), "{answer}");
    }

    #[tokio::test]
    async fn bodies_within_over_and_far_over_the_limit() {
        let addr = serve(POLICY).await;
        let answer = exchange(
            addr,
            b"POST / HTTP/1.1\r\nHost: x\r\nContent-Length: 4\r\nConnection: close\r\n\r\nabcd",
        )
        .await;
        assert!(answer.starts_with("HTTP/1.1 200") && answer.ends_with("\r\n\r\n4"), "{answer}");
        // Over the limit but under the cap: read whole, answered, the connection stays usable.
        let raw = format!(
            "POST / HTTP/1.1\r\nHost: x\r\nContent-Length: 50\r\n\r\n{}\
             POST / HTTP/1.1\r\nHost: x\r\nContent-Length: 2\r\nConnection: close\r\n\r\nab",
            "x".repeat(50)
        );
        let answer = exchange(addr, raw.as_bytes()).await;
        assert!(answer.starts_with("HTTP/1.1 413"), "{answer}");
        assert!(answer.contains("at most 10 bytes; this one has 50 bytes"), "{answer}");
        assert!(answer.ends_with("\r\n\r\n2"), "the next request on the connection was served: {answer}");
        // Chunked, over the cap: answered as soon as the cap is passed.
        let chunk = format!("40\r\n{}\r\n", "y".repeat(64));
        let raw = format!("POST / HTTP/1.1\r\nHost: x\r\nTransfer-Encoding: chunked\r\n\r\n{chunk}{chunk}");
        let answer = exchange(addr, raw.as_bytes()).await;
        assert!(answer.starts_with("HTTP/1.1 413") && answer.contains("more than that"), "{answer}");
        assert!(answer.to_ascii_lowercase().contains("connection: close"), "{answer}");
        // Declared over the cap: answered before any of the body.
        let answer = exchange(addr, b"POST / HTTP/1.1\r\nHost: x\r\nContent-Length: 1000\r\n\r\n").await;
        assert!(answer.starts_with("HTTP/1.1 413") && answer.contains("1000 bytes"), "{answer}");
    }
}
