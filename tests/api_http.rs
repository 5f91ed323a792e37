//! HTTP details the server must get right: connections that never finish their request are
//! closed, the `Bearer` scheme is case-insensitive, `If-None-Match` uses weak comparison.
#![allow(clippy::unwrap_used)]

mod api_common;

use std::collections::BTreeMap;
use std::time::Duration;

use api_common::{expect_error, Server, TOKEN};
use graspdb::api::ConnectionLimits;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

/// Far more than the test servers' header timeout, so a slow machine cannot fail the test.
const CLOSED_WITHIN: Duration = Duration::from_secs(20);

/// Reads until the server closes the connection; `None` if it is still open after
/// [`CLOSED_WITHIN`]. A reset counts as closed.
async fn read_until_closed(tcp: &mut TcpStream) -> Option<Vec<u8>> {
    let mut got = Vec::new();
    let read = tokio::time::timeout(CLOSED_WITHIN, async {
        let mut buf = [0u8; 4096];
        loop {
            match tcp.read(&mut buf).await {
                Ok(0) | Err(_) => return,
                Ok(n) => got.extend_from_slice(&buf[..n]),
            }
        }
    })
    .await;
    read.ok().map(|()| got)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn unfinished_requests_and_idle_connections_are_closed() {
    let limits = ConnectionLimits { header_read_timeout: Duration::from_secs(1) };
    let s = Server::start_with_limits(limits).await;
    let addr = s.base.trim_start_matches("http://").to_string();
    let partial: [&'static [u8]; 4] = [
        b"",
        b"GET /healthz HT",
        b"GET /healthz HTTP/1.1\r\nHost: x\r\n",
        b"GET /api/v1/sessions HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer ",
    ];
    let mut tasks = Vec::new();
    for (i, head) in partial.into_iter().cycle().take(40).enumerate() {
        let addr = addr.clone();
        tasks.push(tokio::spawn(async move {
            let mut tcp = TcpStream::connect(&addr).await.unwrap();
            tcp.write_all(head).await.unwrap();
            let closed = read_until_closed(&mut tcp).await;
            assert!(closed.is_some(), "connection {i} ({:?}) still open", String::from_utf8_lossy(head));
            // Nothing of a request was handled: at most an error status.
            let answer = String::from_utf8_lossy(closed.as_deref().unwrap_or_default()).into_owned();
            assert!(answer.is_empty() || answer.starts_with("HTTP/1.1 4"), "{answer}");
        }));
    }
    // A client trickling its headers one byte at a time is closed too: the limit is on the
    // whole head, not on each read.
    let trickle = {
        let addr = addr.clone();
        tokio::spawn(async move {
            let mut tcp = TcpStream::connect(&addr).await.unwrap();
            let head = b"GET /healthz HTTP/1.1\r\nHost: x\r\nX-Slow: aaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaa\r\n\r\n";
            for b in head {
                if tcp.write_all(&[*b]).await.is_err() {
                    break;
                }
                tokio::time::sleep(Duration::from_millis(200)).await;
            }
            let closed = read_until_closed(&mut tcp).await;
            let answer = String::from_utf8_lossy(closed.as_deref().unwrap_or_default()).into_owned();
            assert!(!answer.contains("ok\n"), "the trickled request was served: {answer}");
        })
    };
    // A kept-alive connection that was served, then stays idle, is closed as well.
    let idle = {
        let addr = addr.clone();
        tokio::spawn(async move {
            let mut tcp = TcpStream::connect(&addr).await.unwrap();
            tcp.write_all(b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n").await.unwrap();
            let answer = read_until_closed(&mut tcp).await;
            let answer =
                String::from_utf8_lossy(answer.as_deref().expect("idle connection closed")).into_owned();
            assert!(answer.starts_with("HTTP/1.1 200") && answer.ends_with("ok\n"), "{answer}");
        })
    };
    for t in tasks {
        t.await.unwrap();
    }
    trickle.await.unwrap();
    idle.await.unwrap();

    // Requests that send their head in time are served as before, also several on one
    // kept-alive connection.
    let mut tcp = TcpStream::connect(&addr).await.unwrap();
    for _ in 0..3 {
        tcp.write_all(b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n").await.unwrap();
        let mut buf = vec![0u8; 4096];
        let mut got = Vec::new();
        while !got.ends_with(b"ok\n") {
            let n = tokio::time::timeout(CLOSED_WITHIN, tcp.read(&mut buf)).await.unwrap().unwrap();
            assert!(n > 0, "closed before the answer: {}", String::from_utf8_lossy(&got));
            got.extend_from_slice(&buf[..n]);
        }
        assert!(got.starts_with(b"HTTP/1.1 200"), "{}", String::from_utf8_lossy(&got));
    }
    let r = s.get("/api/v1/sessions").send().await.unwrap();
    assert_eq!(r.status(), 200);
    s.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_bearer_scheme_is_case_insensitive() {
    let s = Server::start().await;
    for scheme in ["Bearer", "bearer", "BEARER", "bEaReR"] {
        for gap in [" ", "   "] {
            let r = s
                .client
                .get(s.url("/api/v1/sessions"))
                .header("Authorization", format!("{scheme}{gap}{TOKEN}"))
                .send()
                .await
                .unwrap();
            assert_eq!(r.status(), 200, "{scheme:?} with {} spaces", gap.len());
        }
    }
    for bad in [
        format!("Bearer{TOKEN}"),
        format!("Basic {TOKEN}"),
        format!("Bearers {TOKEN}"),
        format!("BEARER {TOKEN}x"),
        "BEARER".to_string(),
    ] {
        let r = s.client.get(s.url("/api/v1/sessions")).header("Authorization", &bad).send().await.unwrap();
        expect_error(r, 401, "unauthorized").await;
    }
    s.stop().await;
}

/// A complete session with a file, imported from a short trajectory CSV (no devices).
fn imported_session(s: &Server) -> (String, String) {
    let csv = s.data.root().join("reach.csv");
    let mut text = String::from("t_s,thumb_x,thumb_y,thumb_z,object_x,object_y,object_z\n");
    for i in 0..50 {
        let t = f64::from(i) * 0.01;
        text.push_str(&format!("{t:.2},{:.3},0.1,0.2,0.5,0.0,0.0\n", 0.01 * f64::from(i)));
    }
    std::fs::write(&csv, text).unwrap();
    let report = graspdb::archive::import::import_trajectory_csv(
        &s.data,
        &graspdb::archive::import::ImportRequest {
            file: &csv,
            scenario: "reach",
            subject: "s01",
            labels: BTreeMap::new(),
            object: None,
        },
    )
    .unwrap();
    (report.session, report.sha256)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn if_none_match_uses_weak_comparison() {
    let s = Server::start().await;
    let (id, sha) = imported_session(&s);
    let path = format!("/api/v1/sessions/{id}/mcap");
    let r = s.get(&path).send().await.unwrap();
    assert_eq!(r.status(), 200);
    let etag = r.headers()["etag"].to_str().unwrap().to_string();
    assert_eq!(etag, format!("\"{sha}\""));
    let other = format!("\"{}\"", "0".repeat(64));
    let not_modified = [
        etag.clone(),
        format!("W/{etag}"),
        format!("  W/{etag}  "),
        format!("{other}, W/{etag}"),
        format!("W/{other},{etag}"),
        format!("\"a,b\", {etag}"),
        "*".to_string(),
    ];
    for inm in &not_modified {
        let r = s.get(&path).header("If-None-Match", inm).send().await.unwrap();
        assert_eq!(r.status(), 304, "If-None-Match: {inm}");
        assert_eq!(r.headers()["etag"].to_str().unwrap(), etag, "If-None-Match: {inm}");
        assert!(r.bytes().await.unwrap().is_empty());
    }
    let modified = [
        other.clone(),
        format!("W/{other}"),
        sha.clone(),
        format!("w/{etag}"),
        format!("\"{sha}"),
        format!("W/ {etag}"),
        String::new(),
    ];
    for inm in &modified {
        let r = s.get(&path).header("If-None-Match", inm).send().await.unwrap();
        assert_eq!(r.status(), 200, "If-None-Match: {inm}");
        assert_eq!(sha256_of(&r.bytes().await.unwrap()), sha, "If-None-Match: {inm}");
    }
    // If-Range needs a strong match: a weak tag gets the whole file, the tag itself the range.
    let r = s.get(&path).header("Range", "bytes=0-9").header("If-Range", format!("W/{etag}")).send().await;
    assert_eq!(r.unwrap().status(), 200);
    let r = s.get(&path).header("Range", "bytes=0-9").header("If-Range", &etag).send().await.unwrap();
    assert_eq!(r.status(), 206);
    assert_eq!(r.bytes().await.unwrap().len(), 10);
    s.stop().await;
}

fn sha256_of(data: &[u8]) -> String {
    api_common::sha256_hex(data)
}
