//! Bad input gets a 4xx with a clear JSON message, never a 5xx, and changes nothing.
#![allow(clippy::unwrap_used)]

mod api_common;

use api_common::{expect_error, scenario_and_subject, Server, TOKEN};
use serde_json::{json, Value};

async fn counts(s: &Server) -> (usize, usize, usize, usize) {
    let c = |v: Value| v.as_array().map_or(0, Vec::len);
    (
        c(s.json("/api/v1/scenarios").await),
        c(s.json("/api/v1/subjects").await),
        c(s.json("/api/v1/sessions").await["items"].clone()),
        c(s.json("/api/v1/jobs").await["items"].clone()),
    )
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tokens_are_required_and_checked() {
    let s = Server::start().await;
    for path in
        ["/api/v1/sessions", "/api/v1/devices", "/metrics", "/api/v1/openapi.json", "/api/v1/datasets"]
    {
        let r = s.client.get(s.url(path)).send().await.unwrap();
        assert_eq!(r.headers()["www-authenticate"], "Bearer");
        expect_error(r, 401, "unauthorized").await;
        let r = s.client.get(s.url(path)).bearer_auth("wrong-token-wrong-token").send().await.unwrap();
        expect_error(r, 401, "unauthorized").await;
        let r =
            s.client.get(s.url(path)).header("Authorization", format!("Basic {TOKEN}")).send().await.unwrap();
        expect_error(r, 401, "unauthorized").await;
    }
    let r = s.client.post(s.url("/api/v1/scenarios")).json(&json!({"name": "x"})).send().await.unwrap();
    expect_error(r, 401, "unauthorized").await;
    assert_eq!(counts(&s).await, (0, 0, 0, 0), "an unauthorised POST changed nothing");
    // Health and the dashboard shell need no token.
    assert_eq!(s.client.get(s.url("/healthz")).send().await.unwrap().status(), 200);
    assert_eq!(s.client.get(s.url("/")).send().await.unwrap().status(), 200);
    s.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn malformed_bodies_and_parameters() {
    let s = Server::start().await;
    scenario_and_subject(&s, "demo", "s01").await;
    let before = counts(&s).await;
    let raw = |path: &str, body: &str| {
        s.client
            .post(s.url(path))
            .bearer_auth(TOKEN)
            .header("content-type", "application/json")
            .body(body.to_string())
    };
    // Malformed JSON, wrong types, unknown or missing fields.
    expect_error(raw("/api/v1/scenarios", "{\"name\": ").send().await.unwrap(), 400, "bad_request").await;
    expect_error(raw("/api/v1/scenarios", "{\"name\": 5}").send().await.unwrap(), 422, "unprocessable").await;
    expect_error(
        raw("/api/v1/scenarios", "{\"name\": \"a\", \"colour\": 1}").send().await.unwrap(),
        422,
        "unprocessable",
    )
    .await;
    expect_error(raw("/api/v1/subjects", "{}").send().await.unwrap(), 422, "unprocessable").await;
    expect_error(raw("/api/v1/sessions", "[1,2]").send().await.unwrap(), 422, "unprocessable").await;
    let r = s
        .client
        .post(s.url("/api/v1/subjects"))
        .bearer_auth(TOKEN)
        .body("{\"code\":\"s9\"}")
        .send()
        .await
        .unwrap();
    expect_error(r, 415, "unsupported_media_type").await;
    // A huge body.
    let huge = format!("{{\"code\": \"s9\", \"notes\": \"{}\"}}", "x".repeat(200_000));
    expect_error(raw("/api/v1/subjects", &huge).send().await.unwrap(), 413, "payload_too_large").await;
    // Names that are paths.
    for bad in ["..", "../etc", "/etc/passwd", "a/b", "C:\\x", "", " s01"] {
        let r = s.post("/api/v1/subjects", json!({"code": bad})).send().await.unwrap();
        expect_error(r, 422, "unprocessable").await;
        let r = s.post("/api/v1/scenarios", json!({"name": bad})).send().await.unwrap();
        expect_error(r, 422, "unprocessable").await;
    }
    let r = s
        .post("/api/v1/scenarios", json!({"name": "ok", "device_set": ["../tracker"]}))
        .send()
        .await
        .unwrap();
    expect_error(r, 422, "unprocessable").await;
    // Session ids that are paths, query parameters that are paths or of the wrong type.
    for path in [
        "/api/v1/sessions/..%2F..%2Fetc%2Fpasswd",
        "/api/v1/sessions/%2Fetc%2Fpasswd/mcap",
        "/api/v1/sessions/not-a-uuid/trajectory.svg",
        "/api/v1/sessions?scenario=..%2Fx",
        "/api/v1/sessions?subject=%2Fetc",
        "/api/v1/sessions?cursor=..",
        "/api/v1/sessions?limit=0",
        "/api/v1/sessions?limit=abc",
        "/api/v1/sessions?state=bogus",
        "/api/v1/sessions?label=nokey",
        "/api/v1/sessions?started_after_ns=yesterday",
        "/api/v1/datasets?subject=..%2F..",
        "/api/v1/datasets?format=zip",
        "/api/v1/jobs?limit=100000",
        "/api/v1/scenarios/abc",
        "/api/v1/jobs/1.5",
    ] {
        let r = s.get(path).send().await.unwrap();
        assert_eq!(r.status(), 400, "{path}");
        expect_error(r, 400, "bad_request").await;
    }
    // Unknown ids.
    let unknown = "01890a5d-ac96-774b-bcce-b302099a8057";
    for path in [
        format!("/api/v1/sessions/{unknown}"),
        format!("/api/v1/sessions/{unknown}/mcap"),
        format!("/api/v1/sessions/{unknown}/live"),
        format!("/api/v1/sessions/{unknown}/trajectory.svg"),
        "/api/v1/scenarios/999".into(),
        "/api/v1/subjects/999".into(),
        "/api/v1/jobs/999".into(),
        "/api/v1/nothing-here".into(),
        "/api/v1/datasets?scenario=nobody-recorded-this".into(),
    ] {
        expect_error(s.get(&path).send().await.unwrap(), 404, "not_found").await;
    }
    expect_error(s.delete(&format!("/api/v1/sessions/{unknown}")).send().await.unwrap(), 404, "not_found")
        .await;
    expect_error(s.delete("/api/v1/jobs/999").send().await.unwrap(), 404, "not_found").await;
    let r = s.post(&format!("/api/v1/sessions/{unknown}/stop"), json!({})).send().await.unwrap();
    expect_error(r, 404, "not_found").await;
    let r = s.client.put(s.url("/api/v1/sessions")).bearer_auth(TOKEN).send().await.unwrap();
    expect_error(r, 405, "method_not_allowed").await;
    // Starts that cannot be: unknown scenario / subject (404), bad labels and durations (422).
    let r = s.post("/api/v1/sessions", json!({"scenario": "nope", "subject": "s01"})).send().await.unwrap();
    expect_error(r, 404, "not_found").await;
    let r = s.post("/api/v1/sessions", json!({"scenario": "demo", "subject": 12345})).send().await.unwrap();
    expect_error(r, 404, "not_found").await;
    let r =
        s.post("/api/v1/sessions", json!({"scenario": "../demo", "subject": "s01"})).send().await.unwrap();
    expect_error(r, 422, "unprocessable").await;
    for body in [
        json!({"scenario": "demo", "subject": "s01", "labels": {"grasp": "diagonal"}}),
        json!({"scenario": "demo", "subject": "s01", "labels": {"../k": "v"}}),
        json!({"scenario": "demo", "subject": "s01", "duration_secs": -1}),
        json!({"scenario": "demo", "subject": "s01", "duration_secs": 1e9}),
        json!({"scenario": "demo", "subject": "s01", "labels": {"k": 1}}),
        json!({"scenario": "demo"}),
    ] {
        let r = s.post("/api/v1/sessions", body.clone()).send().await.unwrap();
        expect_error(r, 422, "unprocessable").await;
    }
    // Jobs.
    let r = s.post("/api/v1/jobs", json!({"kind": "nope", "session_ids": [unknown]})).send().await.unwrap();
    expect_error(r, 422, "unprocessable").await;
    let r = s.post("/api/v1/jobs", json!({"kind": "verify"})).send().await.unwrap();
    expect_error(r, 422, "unprocessable").await;
    let r = s
        .post("/api/v1/jobs", json!({"kind": "verify", "session_ids": [unknown], "query": {}}))
        .send()
        .await
        .unwrap();
    expect_error(r, 422, "unprocessable").await;
    let r =
        s.post("/api/v1/jobs", json!({"kind": "verify", "session_ids": ["../../x"]})).send().await.unwrap();
    expect_error(r, 400, "bad_request").await;
    let r = s.post("/api/v1/jobs", json!({"kind": "verify", "session_ids": [unknown]})).send().await.unwrap();
    expect_error(r, 404, "not_found").await;
    let r = s
        .post("/api/v1/jobs", json!({"kind": "verify", "query": {"scenario": "demo"}, "params": {"x": 1}}))
        .send()
        .await
        .unwrap();
    expect_error(r, 422, "unprocessable").await;
    // Conflicts.
    let r = s.post("/api/v1/subjects", json!({"code": "s01"})).send().await.unwrap();
    expect_error(r, 409, "conflict").await;
    assert_eq!(counts(&s).await, before, "no bad request changed anything");
    s.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_concurrent_starts_one_wins() {
    let s = Server::start().await;
    scenario_and_subject(&s, "demo", "s01").await;
    let body = json!({"scenario": "demo", "subject": "s01"});
    let (a, b) = tokio::join!(
        s.post("/api/v1/sessions", body.clone()).send(),
        s.post("/api/v1/sessions", body.clone()).send()
    );
    let mut statuses = [a.unwrap().status().as_u16(), b.unwrap().status().as_u16()];
    statuses.sort_unstable();
    assert_eq!(statuses, [201, 409]);
    let page = s.json("/api/v1/sessions").await;
    let items = page["items"].as_array().unwrap();
    assert_eq!(items.len(), 1, "only the winner made a session");
    let id = items[0]["id"].as_str().unwrap().to_string();
    // While recording: no delete, no download; annotations with a time outside the session are refused.
    expect_error(s.delete(&format!("/api/v1/sessions/{id}")).send().await.unwrap(), 409, "conflict").await;
    expect_error(s.get(&format!("/api/v1/sessions/{id}/mcap")).send().await.unwrap(), 409, "conflict").await;
    let r = s
        .post(&format!("/api/v1/sessions/{id}/annotations"), json!({"label": "x", "time_ns": 5}))
        .send()
        .await
        .unwrap();
    expect_error(r, 422, "unprocessable").await;
    let r = s.post(&format!("/api/v1/sessions/{id}/annotations"), json!({"label": ""})).send().await.unwrap();
    expect_error(r, 422, "unprocessable").await;
    assert_eq!(s.post(&format!("/api/v1/sessions/{id}/stop"), json!({})).send().await.unwrap().status(), 200);
    // After stop: stop and annotate say it is not recording.
    let r = s.post(&format!("/api/v1/sessions/{id}/stop"), json!({})).send().await.unwrap();
    expect_error(r, 409, "conflict").await;
    let r =
        s.post(&format!("/api/v1/sessions/{id}/annotations"), json!({"label": "late"})).send().await.unwrap();
    expect_error(r, 409, "conflict").await;
    // A scenario may name a device this box lacks; recording it is refused.
    let r =
        s.post("/api/v1/scenarios", json!({"name": "cam", "device_set": ["camera9"]})).send().await.unwrap();
    assert_eq!(r.status(), 201);
    let r = s.post("/api/v1/sessions", json!({"scenario": "cam", "subject": "s01"})).send().await.unwrap();
    let msg = expect_error(r, 422, "unprocessable").await;
    assert!(msg.contains("camera9"), "{msg}");
    // Integral floats are integers (as in JSON Schema); fractional ones are not.
    let r = s.post("/api/v1/sessions", json!({"scenario": "demo", "subject": 1.5})).send().await.unwrap();
    expect_error(r, 422, "unprocessable").await;
    // The devices are free again.
    let r = s
        .post("/api/v1/sessions", json!({"scenario": "demo", "subject": "s01", "duration_secs": 0.5}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    s.stop().await;
}

/// A body over the limit is answered with 413 and its JSON message, not with a reset
/// connection: the server reads what the client sends (up to a cap) before it answers, so a
/// client still writing its body gets the answer. Sizes from just over the limit to 4 MiB,
/// with and without a Content-Length, each several times on one keep-alive client.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn oversized_bodies_get_their_answer() {
    let s = Server::start().await;
    let before = counts(&s).await;
    let send = |body: reqwest::Body| {
        s.client
            .post(s.url("/api/v1/subjects"))
            .bearer_auth(TOKEN)
            .header("content-type", "application/json")
            .body(body)
            .send()
    };
    for size in [70_000, 200_000, 1 << 20, 4 << 20] {
        for round in 0..4 {
            let huge = format!("{{\"code\": \"s9\", \"notes\": \"{}\"}}", "x".repeat(size));
            let r = send(huge.into())
                .await
                .unwrap_or_else(|e| panic!("{size} bytes, round {round}: no answer: {e:?}"));
            let message = expect_error(r, 413, "payload_too_large").await;
            assert!(message.contains("65536"), "the message names the limit: {message}");
        }
    }
    // Chunked: no Content-Length, the limit is found while reading.
    for round in 0..4 {
        let chunks = (0..64).map(|_| Ok::<_, std::io::Error>(vec![b' '; 16 * 1024]));
        let body = reqwest::Body::wrap_stream(futures_util::stream::iter(chunks));
        let r = send(body).await.unwrap_or_else(|e| panic!("chunked, round {round}: no answer: {e:?}"));
        expect_error(r, 413, "payload_too_large").await;
    }
    // A declared size far over what is worth reading is answered at once, before the body.
    let mut tcp = tokio::net::TcpStream::connect(s.base.trim_start_matches("http://")).await.unwrap();
    let head = format!(
        "POST /api/v1/subjects HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer {TOKEN}\r\n\
         Content-Type: application/json\r\nContent-Length: 1000000000\r\n\r\n{{\"code\""
    );
    tokio::io::AsyncWriteExt::write_all(&mut tcp, head.as_bytes()).await.unwrap();
    let mut answer = Vec::new();
    let read = tokio::time::timeout(
        std::time::Duration::from_secs(10),
        tokio::io::AsyncReadExt::read_to_end(&mut tcp, &mut answer),
    )
    .await;
    let answer = String::from_utf8_lossy(&answer);
    assert!(read.is_ok(), "the server waited for a body of 1 GB: {answer}");
    assert!(answer.starts_with("HTTP/1.1 413"), "{answer}");
    assert!(answer.contains("payload_too_large"), "{answer}");
    assert_eq!(counts(&s).await, before, "no oversized body changed anything");
    s.stop().await;
}
