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

/// Path parameters are the ones in the path template (the calibration list's `kind` is a
/// query parameter), and file downloads are binary strings, not arrays of numbers.
#[test]
fn parameters_sit_where_they_are_sent_and_files_are_binary() {
    let doc: serde_json::Value = serde_json::from_str(&graspdb::api::openapi::to_json()).unwrap();
    let paths = doc["paths"].as_object().unwrap();
    for (path, item) in paths {
        for (method, op) in item.as_object().unwrap() {
            for p in op["parameters"].as_array().into_iter().flatten() {
                let name = p["name"].as_str().unwrap();
                let in_template = path.contains(&format!("{{{name}}}"));
                assert_eq!(p["in"] == "path", in_template, "{method} {path}: parameter {p}");
            }
        }
    }
    let list = &paths["/api/v1/calibrations"]["get"]["parameters"];
    let kind = list.as_array().unwrap().iter().find(|p| p["name"] == "kind").unwrap();
    assert_eq!(kind["in"], "query", "{kind}");
    assert_ne!(kind["required"], true, "{kind}");

    let binary = serde_json::json!({"type": "string", "format": "binary"});
    let files = [
        ("/api/v1/sessions/{id}/mcap", "200", "application/octet-stream"),
        ("/api/v1/sessions/{id}/mcap", "206", "application/octet-stream"),
        ("/api/v1/sessions/{id}/derived/{file_id}", "200", "application/octet-stream"),
        ("/api/v1/sessions/{id}/derived/{file_id}", "206", "application/octet-stream"),
        ("/api/v1/datasets", "200", "application/x-tar"),
    ];
    for (path, status, content_type) in files {
        let schema = &paths[path]["get"]["responses"][status]["content"][content_type]["schema"];
        assert_eq!(schema, &binary, "{path} {status}");
    }
    // No body anywhere is declared as an array of integers (how a byte vector comes out).
    for (path, item) in paths {
        for (method, op) in item.as_object().unwrap() {
            for (status, r) in op["responses"].as_object().unwrap() {
                for (ct, c) in r["content"].as_object().into_iter().flatten() {
                    let s = &c["schema"];
                    let bytes = s["type"] == "array" && s["items"]["type"] == "integer";
                    assert!(!bytes, "{method} {path} {status} {ct}: {s}");
                }
            }
        }
    }
}
