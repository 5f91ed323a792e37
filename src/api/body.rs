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
use axum::extract::Request;
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use futures_util::StreamExt;

use super::{ApiError, BODY_LIMIT_BYTES};

/// The most that is read, and dropped, of a body over the limit before its 413 is sent.
pub const DRAIN_CAP_BYTES: u64 = 16 * 1024 * 1024;
/// How long reading one request body may take.
pub const BODY_READ_TIMEOUT: Duration = Duration::from_secs(30);

/// Middleware: buffers the body (at most `BODY_LIMIT_BYTES`) and hands it on, or answers
/// 413 (too large), 408 (not sent within `BODY_READ_TIMEOUT`) or 400 (the connection broke).
pub async fn read_whole_body(req: Request, next: Next) -> Response {
    let (parts, body) = req.into_parts();
    let declared = declared_length(&parts.headers);
    if declared.is_some_and(|n| n > DRAIN_CAP_BYTES) {
        return closing(too_large(declared));
    }
    let mut kept = Vec::new();
    let mut total: u64 = 0;
    let mut frames = body.into_data_stream();
    let read = tokio::time::timeout(BODY_READ_TIMEOUT, async {
        while let Some(chunk) = frames.next().await {
            let chunk = chunk?;
            total = total.saturating_add(chunk.len() as u64);
            if total <= BODY_LIMIT_BYTES as u64 {
                kept.extend_from_slice(&chunk);
            } else {
                kept = Vec::new();
                if total > DRAIN_CAP_BYTES {
                    return Ok(false);
                }
            }
        }
        Ok::<bool, axum::Error>(true)
    })
    .await;
    match read {
        Ok(Ok(true)) if total <= BODY_LIMIT_BYTES as u64 => {
            next.run(Request::from_parts(parts, Body::from(Bytes::from(kept)))).await
        }
        // All of it was read, so the connection can stay open.
        Ok(Ok(true)) => too_large(declared.or(Some(total))).into_response(),
        Ok(Ok(false)) => closing(too_large(declared)),
        Ok(Err(e)) => closing(ApiError::bad_request(format!("could not read the request body: {e}"))),
        Err(_) if total > BODY_LIMIT_BYTES as u64 => closing(too_large(declared)),
        Err(_) => closing(ApiError::new(
            StatusCode::REQUEST_TIMEOUT,
            "request_timeout",
            format!(
                "the request body did not arrive within {} s ({total} bytes came)",
                BODY_READ_TIMEOUT.as_secs()
            ),
        )),
    }
}

fn declared_length(headers: &HeaderMap) -> Option<u64> {
    headers.get(header::CONTENT_LENGTH)?.to_str().ok()?.trim().parse().ok()
}

fn too_large(size: Option<u64>) -> ApiError {
    let size = size.map_or_else(|| "more than that".to_string(), |n| format!("{n} bytes"));
    ApiError::new(
        StatusCode::PAYLOAD_TOO_LARGE,
        "payload_too_large",
        format!("a request body may hold at most {BODY_LIMIT_BYTES} bytes; this one has {size}"),
    )
}

/// The answer, with the connection closed after it (the rest of the body stays unread).
fn closing(e: ApiError) -> Response {
    let mut r = e.into_response();
    r.headers_mut().insert(header::CONNECTION, HeaderValue::from_static("close"));
    r
}
