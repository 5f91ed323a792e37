//! The checked-in OpenAPI document is the one the code generates, and the server serves it.
//! Regenerate with `cargo run -- openapi > schema/openapi.json`.
#![allow(clippy::unwrap_used)]

mod api_common;

#[test]
fn checked_in_document_matches_the_code() {
    let generated = graspdb::api::openapi::to_json();
    let checked_in = include_str!("../schema/openapi.json");
    assert!(
        generated == checked_in,
        "schema/openapi.json is stale: run `cargo run -- openapi > schema/openapi.json`"
    );
    let doc: serde_json::Value = serde_json::from_str(&generated).unwrap();
    let paths = doc["paths"].as_object().unwrap();
    for p in [
        "/api/v1/sessions",
        "/api/v1/sessions/{id}/mcap",
        "/api/v1/datasets",
        "/api/v1/jobs/{id}",
        "/metrics",
    ] {
        assert!(paths.contains_key(p), "{p} documented");
    }
    // Every operation but /healthz documents the 401 it can give.
    for (path, item) in paths {
        for (method, op) in item.as_object().unwrap() {
            if path != "/healthz" {
                assert!(op["responses"].get("401").is_some(), "{method} {path}");
            }
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn served_document_is_the_same() {
    let s = api_common::Server::start().await;
    let served = s.get("/api/v1/openapi.json").send().await.unwrap().text().await.unwrap();
    assert_eq!(served, graspdb::api::openapi::to_json());
    s.stop().await;
}
