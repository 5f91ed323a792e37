//! The appliance end to end over real HTTP on 127.0.0.1: scenario and subject, start, live
//! counters (SSE), annotate, stop, download (SHA-256 = catalog), datasets in both formats,
//! a `verify` job, and a graceful shutdown that finishes a recording session.
#![allow(clippy::unwrap_used)]

mod api_common;

use std::collections::BTreeMap;
use std::io::Read;
use std::time::{Duration, Instant};

use api_common::{expect_error, scenario_and_subject, sha256_hex, Server};
use futures_util::StreamExt;
use serde_json::{json, Value};

/// Every entry of a tar archive: name -> bytes.
fn untar(bytes: &[u8]) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut archive = tar::Archive::new(bytes);
    for entry in archive.entries().unwrap() {
        let mut e = entry.unwrap();
        let name = e.path().unwrap().to_string_lossy().to_string();
        let mut data = Vec::new();
        e.read_to_end(&mut data).unwrap();
        out.insert(name, data);
    }
    out
}

/// The manifest's checksums match the files, and name every file but itself.
fn check_manifest(files: &BTreeMap<String, Vec<u8>>) -> Value {
    let manifest: Value = serde_json::from_slice(&files["manifest.json"]).unwrap();
    for f in manifest["files"].as_array().unwrap() {
        let path = f["path"].as_str().unwrap();
        let data = files.get(path).unwrap_or_else(|| panic!("{path} listed but missing"));
        assert_eq!(f["bytes"].as_u64().unwrap(), data.len() as u64, "{path}");
        assert_eq!(f["sha256"].as_str().unwrap(), sha256_hex(data), "{path}");
    }
    assert!(files.contains_key("sessions.csv"));
    manifest
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn record_annotate_download_export_verify() {
    let s = Server::start().await;
    let health = s.client.get(s.url("/healthz")).send().await.unwrap();
    assert_eq!(health.status(), 200);
    scenario_and_subject(&s, "mug-top", "s01").await;
    let subject_id = s.json("/api/v1/subjects").await[0]["id"].as_i64().unwrap();

    // Start (the subject by id, the scenario by name).
    let t0 = Instant::now();
    let r = s
        .post(
            "/api/v1/sessions",
            json!({"scenario": "mug-top", "subject": subject_id, "labels": {"grasp": "side", "trial": "1"}}),
        )
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    let started: Value = r.json().await.unwrap();
    let id = started["id"].as_str().unwrap().to_string();
    assert_eq!(started["state"], "recording");
    eprintln!("start answered in {:?}", t0.elapsed());

    // A second start on the same devices is refused.
    let r =
        s.post("/api/v1/sessions", json!({"scenario": "mug-top", "subject": "s01"})).send().await.unwrap();
    expect_error(r, 409, "device_busy").await;

    // Live counters over SSE: two `counters` events, the second with tracker messages.
    let r = s.get(&format!("/api/v1/sessions/{id}/live")).send().await.unwrap();
    assert_eq!(r.status(), 200);
    assert!(r.headers()["content-type"].to_str().unwrap().starts_with("text/event-stream"));
    let mut stream = r.bytes_stream();
    let mut text = String::new();
    let deadline = Instant::now() + Duration::from_secs(15);
    while text.matches("event: counters").count() < 3 && Instant::now() < deadline {
        let chunk =
            tokio::time::timeout(Duration::from_secs(5), stream.next()).await.unwrap().unwrap().unwrap();
        text.push_str(&String::from_utf8_lossy(&chunk));
    }
    drop(stream);
    let last = text.split("event: counters").last().unwrap();
    let data_line = last.lines().find(|l| l.starts_with("data: ")).unwrap();
    let live: Value = serde_json::from_str(&data_line["data: ".len()..]).unwrap();
    let tf = live["streams"].as_array().unwrap().iter().find(|x| x["topic"] == "/tf").unwrap();
    assert!(tf["messages"].as_u64().unwrap() > 0, "{live}");
    assert!(tf["rate_hz"].as_f64().unwrap() > 100.0, "rate over the last seconds: {live}");

    // Devices show it recording.
    let devices = s.json("/api/v1/devices").await;
    let tracker = devices.as_array().unwrap().iter().find(|d| d["name"] == "tracker").unwrap();
    assert_eq!(tracker["activity"], "recording");
    assert_eq!(tracker["session"], id.as_str());
    assert!(tracker["connected"].as_bool().unwrap());
    assert!(tracker["rate_hz"].as_f64().unwrap() > 100.0, "{tracker}");

    // Annotate, then stop.
    let r = s
        .post(&format!("/api/v1/sessions/{id}/annotations"), json!({"label": "grasp onset"}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    let r = s.post(&format!("/api/v1/sessions/{id}/stop"), json!({})).send().await.unwrap();
    assert_eq!(r.status(), 200);
    let stopped: Value = r.json().await.unwrap();
    assert_eq!(stopped["state"], "complete");
    assert_eq!(stopped["annotations"][0]["label"], "grasp onset");
    assert!(stopped["streams"]
        .as_array()
        .unwrap()
        .iter()
        .any(|x| x["topic"] == "/tf" && x["messages"].as_u64().unwrap() > 240));
    assert!(stopped["live"].is_null());
    let sha = stopped["sha256"].as_str().unwrap().to_string();

    // The SSE stream of a finished session says so and ends.
    let body = s.get(&format!("/api/v1/sessions/{id}/live")).send().await.unwrap().text().await.unwrap();
    assert!(body.contains("event: end") && body.contains("complete"), "{body}");

    // Download: whole, a range, and a conditional request.
    let r = s.get(&format!("/api/v1/sessions/{id}/mcap")).send().await.unwrap();
    assert_eq!(r.status(), 200);
    let etag = r.headers()["etag"].to_str().unwrap().to_string();
    assert_eq!(etag, format!("\"{sha}\""));
    let len: usize = r.headers()["content-length"].to_str().unwrap().parse().unwrap();
    let file = r.bytes().await.unwrap();
    assert_eq!(file.len(), len);
    assert_eq!(sha256_hex(&file), sha, "downloaded bytes hash to the catalog's SHA-256");
    let r =
        s.get(&format!("/api/v1/sessions/{id}/mcap")).header("Range", "bytes=100-199").send().await.unwrap();
    assert_eq!(r.status(), 206);
    assert_eq!(r.headers()["content-range"], format!("bytes 100-199/{len}").as_str());
    assert_eq!(&r.bytes().await.unwrap()[..], &file[100..200]);
    let r = s
        .get(&format!("/api/v1/sessions/{id}/mcap"))
        .header("Range", format!("bytes={}-", len + 10))
        .send()
        .await
        .unwrap();
    expect_error(r, 416, "range_not_satisfiable").await;
    let r =
        s.get(&format!("/api/v1/sessions/{id}/mcap")).header("If-None-Match", &etag).send().await.unwrap();
    assert_eq!(r.status(), 304);

    // Show: streams, calibrations, events, annotations.
    let detail = s.json(&format!("/api/v1/sessions/{id}")).await;
    assert_eq!(detail["labels"]["grasp"], "side");
    assert!(detail["calibrations"].is_array() && detail["events"].is_array());

    // Listing with filters.
    let page = s.json("/api/v1/sessions?label=grasp%3Dside&scenario=mug-top").await;
    assert_eq!(page["items"].as_array().unwrap().len(), 1);
    let page = s.json("/api/v1/sessions?label=grasp%3Dtop").await;
    assert!(page["items"].as_array().unwrap().is_empty());

    // Dataset of MCAP files.
    let r = s.get("/api/v1/datasets?scenario=mug-top&format=mcap").send().await.unwrap();
    assert_eq!(r.status(), 200);
    assert_eq!(r.headers()["content-type"], "application/x-tar");
    let files = untar(&r.bytes().await.unwrap());
    let manifest = check_manifest(&files);
    assert_eq!(manifest["format"], "mcap");
    assert_eq!(manifest["sessions"][0]["id"], id.as_str());
    assert_eq!(manifest["sessions"][0]["labels"]["trial"], "1");
    assert_eq!(manifest["subjects"][0]["code"], "s01");
    let names: Vec<&str> =
        manifest["devices"].as_array().unwrap().iter().map(|d| d["name"].as_str().unwrap()).collect();
    assert!(names.contains(&"tracker"), "{names:?}");
    assert_eq!(sha256_hex(&files[&format!("mcap/{id}.mcap")]), sha);
    let csv = String::from_utf8(files["sessions.csv"].clone()).unwrap();
    assert!(csv.lines().nth(1).unwrap().starts_with(&id));

    // Dataset as BIDS-Motion.
    let r = s.get("/api/v1/datasets?subject=s01&format=bids-motion").send().await.unwrap();
    assert_eq!(r.status(), 200);
    let files = untar(&r.bytes().await.unwrap());
    let manifest = check_manifest(&files);
    assert_eq!(manifest["format"], "bids-motion");
    let description: Value = serde_json::from_slice(&files["dataset_description.json"]).unwrap();
    assert!(description["BIDSVersion"].is_string());
    assert!(String::from_utf8_lossy(&files["participants.tsv"]).contains("sub-s01"));
    // The BIDS session is the UTC day of the recording (the session has no `bids_session`
    // label); the graspdb session is its run-1, named in the session's scans.tsv.
    let ses: String = files
        .keys()
        .find_map(|k| k.strip_prefix("sub-s01/ses-").and_then(|r| r.split('/').next()))
        .unwrap()
        .to_string();
    assert!(ses.len() == 8 && ses.chars().all(|c| c.is_ascii_digit()), "ses-{ses}");
    let readme = String::from_utf8(files["README.md"].clone()).unwrap();
    assert!(readme.contains(&format!("| `{id}` | sub-s01 ses-{ses} run-1 |")), "{readme}");
    let scans =
        String::from_utf8(files[&format!("sub-s01/ses-{ses}/sub-s01_ses-{ses}_scans.tsv")].clone()).unwrap();
    assert!(scans.starts_with("filename\tacq_time\tgraspdb_session\n"), "{scans}");
    let tracker_row = format!("motion/sub-s01_ses-{ses}_task-mugtop_tracksys-tracker_run-1_motion.tsv\t");
    assert!(scans.lines().any(|l| l.starts_with(&tracker_row) && l.ends_with(&id)), "{scans}");
    let stem = format!("sub-s01/ses-{ses}/motion/sub-s01_ses-{ses}_task-mugtop_tracksys-tracker_run-1");
    let sidecar: Value = serde_json::from_slice(&files[&format!("{stem}_motion.json")]).unwrap();
    assert_eq!(sidecar["SamplingFrequency"], 240.0);
    assert_eq!(sidecar["TaskName"], "mug-top");
    assert_eq!(sidecar["TrackedPointsCount"], 6);
    let channels = String::from_utf8(files[&format!("{stem}_channels.tsv")].clone()).unwrap();
    assert!(
        channels.starts_with("name\tcomponent\ttype\ttracked_point\tunits\treference_frame\tdescription\n")
    );
    assert!(channels.contains("thumb_x\tx\tPOS\tthumb\tm\ttracker\t"));
    let frames: Value = serde_json::from_slice(&files[&format!("{stem}_channels.json")]).unwrap();
    assert_eq!(frames["reference_frame"]["Levels"]["tracker"]["RotationRule"], "right-hand");
    assert!(sidecar.get("RotationOrder").is_none() && sidecar.get("RotationRule").is_none());
    let motion = String::from_utf8(files[&format!("{stem}_motion.tsv")].clone()).unwrap();
    let columns = channels.lines().count() - 1;
    let rows: Vec<&str> = motion.lines().collect();
    assert!(rows.len() > 240, "{} rows", rows.len());
    assert!(rows.iter().all(|r| r.split('\t').count() == columns), "every row has one value per channel");
    // The glove (when the config has one) becomes its own tracking system of normalised
    // flexures (MISC, no unit: they are not joint angles).
    let glove = format!("sub-s01/ses-{ses}/motion/sub-s01_ses-{ses}_task-mugtop_tracksys-glove_run-1");
    if stopped["streams"]
        .as_array()
        .unwrap()
        .iter()
        .any(|x| x["topic"] == "/glove/joints" && x["messages"].as_u64().unwrap() > 0)
    {
        let channels = String::from_utf8(files[&format!("{glove}_channels.tsv")].clone()).unwrap();
        assert!(channels.contains("\tMISC\t") && !channels.contains("JNTANG"), "{channels}");
        let motion = String::from_utf8(files[&format!("{glove}_motion.tsv")].clone()).unwrap();
        let columns = channels.lines().count() - 1;
        assert!(motion.lines().all(|r| r.split('\t').count() == columns));
    }
    let events = String::from_utf8(
        files[&format!("sub-s01/ses-{ses}/motion/sub-s01_ses-{ses}_task-mugtop_run-1_events.tsv")].clone(),
    )
    .unwrap();
    assert!(events.contains("grasp onset"));

    // The trajectory plot.
    let svg =
        s.get(&format!("/api/v1/sessions/{id}/trajectory.svg")).send().await.unwrap().text().await.unwrap();
    assert!(svg.starts_with("<svg") && svg.matches("<polyline").count() == 12, "two panels x six frames");

    // A verify job, to completion.
    let r = s.post("/api/v1/jobs", json!({"kind": "verify", "session_ids": [id]})).send().await.unwrap();
    assert_eq!(r.status(), 202);
    let job: Value = r.json().await.unwrap();
    let job_id = job["id"].as_i64().unwrap();
    let deadline = Instant::now() + Duration::from_secs(30);
    let done = loop {
        let j = s.json(&format!("/api/v1/jobs/{job_id}")).await;
        if j["state"] == "succeeded" || j["state"] == "failed" || Instant::now() > deadline {
            break j;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    };
    assert_eq!(done["state"], "succeeded", "{done}");
    assert_eq!(done["progress"], 1.0);
    assert_eq!(done["results"][0]["result"]["ok"], true, "{done}");
    let detail = s.json(&format!("/api/v1/sessions/{id}")).await;
    assert_eq!(detail["jobs"][0]["id"], job_id);
    // A job by query too.
    let r = s
        .post("/api/v1/jobs", json!({"kind": "verify", "query": {"scenario": "mug-top"}}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202);
    let queued: Value = r.json().await.unwrap();
    assert_eq!(queued["params"]["session_ids"][0], id.as_str());

    // Metrics.
    let metrics = s.get("/metrics").send().await.unwrap().text().await.unwrap();
    assert!(metrics.contains("graspdb_sessions{state=\"complete\"} 1"), "{metrics}");
    assert!(metrics.contains("graspdb_messages_total{device=\"tracker\"}"));

    // A derived file (as a posture job writes one): listed, downloadable with its ETag.
    let rel = graspdb::archive::derived::derived_rel_path(&id, "posture-test").unwrap();
    let written = graspdb::archive::derived::write_derived(&s.data, &rel, &[], &[], &[]).unwrap();
    let derived_id = s
        .catalog()
        .add_derived_file(&graspdb::catalog::NewDerivedFile {
            session_id: &id,
            kind: "posture",
            job_id: None,
            model_id: None,
            path: &written.path,
            topics: &[],
            messages: 0,
            bytes: written.bytes,
            sha256: &written.sha256,
        })
        .unwrap();
    let detail = s.json(&format!("/api/v1/sessions/{id}")).await;
    assert_eq!(detail["derived"][0]["id"], derived_id);
    assert_eq!(detail["derived"][0]["path"], rel.as_str());
    let r = s.get(&format!("/api/v1/sessions/{id}/derived/{derived_id}")).send().await.unwrap();
    assert_eq!(r.status(), 200);
    assert_eq!(r.headers()["etag"], format!("\"{}\"", written.sha256).as_str());
    assert_eq!(sha256_hex(&r.bytes().await.unwrap()), written.sha256);
    let r = s.get(&format!("/api/v1/sessions/{id}/derived/{}", derived_id + 1)).send().await.unwrap();
    expect_error(r, 404, "not_found").await;

    // Delete: the file, its derived files and the rows go.
    let path = s.data.resolve(detail["mcap_path"].as_str().unwrap());
    assert!(path.exists());
    let derived_path = s.data.resolve(&rel);
    assert!(derived_path.exists());
    let r = s.delete(&format!("/api/v1/sessions/{id}")).send().await.unwrap();
    assert_eq!(r.status(), 204);
    assert!(!path.exists());
    assert!(!derived_path.exists());
    let r = s.get(&format!("/api/v1/sessions/{id}")).send().await.unwrap();
    expect_error(r, 404, "not_found").await;

    // Shutdown while recording (SIGTERM in the binary): the session ends complete.
    let r = s
        .post("/api/v1/sessions", json!({"scenario": "mug-top", "subject": "s01", "duration_secs": 600}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    let running: Value = r.json().await.unwrap();
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let catalog = s.catalog();
    s.stop().await;
    let row = catalog.session(running["id"].as_str().unwrap()).unwrap();
    assert_eq!(row.state.as_str(), "complete");
    assert!(row.sha256.is_some());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_duration_stops_the_session_by_itself() {
    let s = Server::start().await;
    scenario_and_subject(&s, "timed", "s02").await;
    let r = s
        .post("/api/v1/sessions", json!({"scenario": "timed", "subject": "s02", "duration_secs": 1.5}))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    let id = r.json::<Value>().await.unwrap()["id"].as_str().unwrap().to_string();
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let d = s.json(&format!("/api/v1/sessions/{id}")).await;
        if d["state"] == "complete" {
            let secs = d["duration_secs"].as_f64().unwrap();
            assert!((1.4..5.0).contains(&secs), "{secs}");
            break;
        }
        assert!(Instant::now() < deadline, "still {}", d["state"]);
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    s.stop().await;
}
