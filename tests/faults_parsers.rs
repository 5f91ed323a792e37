//! Fault suite: alias bombs, size bombs, depth bombs and huge fields fired into every parser of
//! outside text (camera YAML, correspondence CSV, trajectory CSV, JSON job parameters, config
//! TOML), over the API and the command line. Each is refused with a clear 4xx or error exit,
//! without echoing the input back whole, and without the memory an expansion would take.
#![allow(clippy::unwrap_used)]

mod api_common;
mod common;

use api_common::{expect_error, scenario_and_subject, Server};
use graspdb::calibration::{generate_scenario, ScenarioParams};
use serde_json::json;

const IDEAL_STEREO: &str = include_str!("fixtures/calibration/ideal_stereo.yaml");

/// "Billion laughs": `levels` levels of nine aliases each on top of a valid stereo file; with
/// 9 levels ~400 bytes would expand to 9^9 strings.
fn alias_bomb(levels: usize) -> String {
    let mut s = format!("{IDEAL_STEREO}\nlol0: &lol0 [\"lol\"]\n");
    for i in 1..=levels {
        let refs = vec![format!("*lol{}", i - 1); 9].join(",");
        s.push_str(&format!("lol{i}: &lol{i} [{refs}]\n"));
    }
    s
}

/// The first 80 characters of a (possibly huge) text, for assertion messages.
fn short(s: &str) -> String {
    s.chars().take(80).collect()
}

/// Peak resident memory of this process, KiB (Linux `VmHWM`).
fn peak_rss_kib() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap();
    let line = status.lines().find(|l| l.starts_with("VmHWM:")).unwrap();
    line.split_whitespace().nth(1).unwrap().parse().unwrap()
}

fn points_csv() -> String {
    let scenario = generate_scenario(11, 15, &ScenarioParams::default()).unwrap();
    let mut csv = String::from("tracker_x,tracker_y,tracker_z,left_u,left_v,right_u,right_v\n");
    for i in 0..scenario.tracker.len() {
        let (p, l, r) = (scenario.tracker[i], scenario.left[i], scenario.right[i]);
        csv.push_str(&format!("{},{},{},{},{},{},{}\n", p.x, p.y, p.z, l.x, l.y, r.x, r.y));
    }
    csv
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn calibration_runs_refuse_yaml_and_csv_bombs_with_422() {
    let server = Server::start().await;
    let csv = points_csv();
    // The valid pair is accepted (so the refusals below are about the bombs).
    let r = server
        .post(
            "/api/v1/calibrations",
            json!({"points_csv": csv, "stereo_yaml": IDEAL_STEREO, "dry_run": true}),
        )
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);

    let before_kib = peak_rss_kib();
    let long_field = format!("{}x", "9".repeat(50_000));
    let cases = [
        // A mild bomb (9^3 strings) first: before the fix this one parsed and failed later.
        (json!({"points_csv": csv, "stereo_yaml": alias_bomb(3)}), "aliases are not accepted"),
        (json!({"points_csv": csv, "stereo_yaml": alias_bomb(9)}), "aliases are not accepted"),
        (json!({"points_csv": csv, "stereo_yaml": alias_bomb(12)}), "aliases are not accepted"),
        (
            json!({"points_csv": csv, "stereo_yaml": (0..200).map(|i| format!("{}k{i}:\n", " ".repeat(i))).collect::<String>()}),
            "nests deeper than 16",
        ),
        (
            json!({"points_csv": csv, "stereo_yaml": format!("a: {}{}", "[".repeat(30_000), "]".repeat(30_000))}),
            "recursion limit exceeded",
        ),
        (
            json!({"points_csv": csv, "stereo_yaml": format!("a: [{}]", vec!["1"; 20_000].join(","))}),
            "more than 10000 values",
        ),
        (
            json!({"points_csv": format!("{}{long_field},1,1,1,1,1,1\n", csv.lines().next().unwrap_or_default().to_string() + "\n"), "stereo_yaml": IDEAL_STEREO}),
            "9999…",
        ),
        (
            json!({"points_csv": format!("{}\n", vec!["c"; 100].join(",")), "stereo_yaml": IDEAL_STEREO}),
            "more than 64 columns",
        ),
    ];
    for (body, needle) in cases {
        let r = server.post("/api/v1/calibrations", body.clone()).send().await.unwrap();
        let message = expect_error(r, 422, "unprocessable").await;
        assert!(message.contains(needle), "{}: {message}", short(&body.to_string()));
        assert!(message.len() < 400, "the message echoes the input: {} bytes", message.len());
    }
    // 9^12 strings would be terabytes; allow generous slack for the server's own buffers.
    let grown_kib = peak_rss_kib().saturating_sub(before_kib);
    assert!(grown_kib < 256 * 1024, "peak memory grew by {grown_kib} KiB");
    assert!(server.json("/api/v1/calibrations").await.as_array().unwrap().is_empty(), "nothing stored");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn job_params_and_bodies_refuse_bombs_without_echoing_them() {
    let server = Server::start().await;
    scenario_and_subject(&server, "demo", "s01").await;
    let id = "0190f5c2-0000-7000-8000-000000000000";
    let long = "A".repeat(60_000);
    let cases = [
        json!({"kind": "trajectory", "session_ids": [id], "params": {"model": long}}),
        json!({"kind": "posture", "session_ids": [id], "params": {"model": 1, "topics": [long]}}),
        json!({"kind": "posture", "session_ids": [id], "params": {"model": 1, "topics": vec!["/cam"; 5000]}}),
        json!({"kind": "verify", "query": {"state": long}}),
        json!({"kind": long, "session_ids": [id]}),
        json!({"kind": "verify", "session_ids": [long]}),
    ];
    for body in cases {
        let r = server.post("/api/v1/jobs", body.clone()).send().await.unwrap();
        let status = r.status().as_u16();
        let answer: serde_json::Value = r.json().await.unwrap();
        let message = answer["error"]["message"].as_str().unwrap_or_default();
        assert!(status == 400 || status == 422, "{status}: {answer}");
        assert!(!message.is_empty() && message.len() < 400, "{} bytes: {}", message.len(), short(message));
    }
    // Deep nesting stops at serde's recursion limit with a 400, not a stack overflow.
    let deep = format!(
        "{{\"kind\": \"verify\", \"session_ids\": [\"{id}\"], \"params\": {}1{}}}",
        "[".repeat(20_000),
        "]".repeat(20_000)
    );
    let r = server
        .client
        .post(server.url("/api/v1/jobs"))
        .bearer_auth(api_common::TOKEN)
        .header("content-type", "application/json")
        .body(deep)
        .send()
        .await
        .unwrap();
    let message = expect_error(r, 400, "bad_request").await;
    assert!(message.contains("recursion limit"), "{message}");
    let r = server.post("/api/v1/scenarios", json!({"name": long})).send().await.unwrap();
    let message = expect_error(r, 422, "unprocessable").await;
    assert!(message.len() < 400 && message.contains("AAA…"), "{} bytes", message.len());
    assert!(server.json("/api/v1/jobs").await["items"].as_array().unwrap().is_empty(), "nothing queued");
    server.stop().await;
}

#[test]
fn calibrate_cli_refuses_yaml_bombs_and_oversized_files() {
    let dir = tempfile::tempdir().unwrap();
    let points = dir.path().join("points.csv");
    std::fs::write(&points, points_csv()).unwrap();
    let run = |stereo: &std::path::Path| {
        common::graspdb(
            dir.path(),
            &[
                "calibrate",
                "tracker-camera",
                "--points",
                points.to_str().unwrap(),
                "--stereo",
                stereo.to_str().unwrap(),
                "--dry-run",
            ],
        )
    };
    let good = dir.path().join("good.yaml");
    std::fs::write(&good, IDEAL_STEREO).unwrap();
    assert!(run(&good).status.success(), "{}", String::from_utf8_lossy(&run(&good).stderr));
    let cases = [
        ("mild.yaml", alias_bomb(3), "aliases are not accepted"),
        ("bomb.yaml", alias_bomb(9), "aliases are not accepted"),
        ("big.yaml", format!("{IDEAL_STEREO}\n# {}\n", "x".repeat(300_000)), "larger than 262144 bytes"),
    ];
    for (name, text, needle) in cases {
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        let out = run(&p);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{name}: {stderr}");
        assert!(stderr.contains(needle) && stderr.contains(name), "{name}: {stderr}");
    }
    let big_points = dir.path().join("big.csv");
    std::fs::write(&big_points, "1,2,3,4,5,6,7\n".repeat(100_000)).unwrap();
    let out = common::graspdb(
        dir.path(),
        &[
            "calibrate",
            "tracker-camera",
            "--points",
            big_points.to_str().unwrap(),
            "--stereo",
            good.to_str().unwrap(),
        ],
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("larger than 1048576 bytes"), "{stderr}");
}

#[test]
fn import_trajectory_bounds_times_strips_a_bom_and_echoes_little() {
    let dir = tempfile::tempdir().unwrap();
    let import = |name: &str, text: &str| {
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        common::graspdb(
            dir.path(),
            &[
                "--json",
                "import",
                "trajectory",
                p.to_str().unwrap(),
                "--scenario",
                "csv",
                "--subject",
                "c01",
                "--object",
                "0.3,0,0",
            ],
        )
    };
    const H: &str = "t_s,index_x,index_y,index_z\n";
    let cases = [
        ("huge.csv", format!("{H}0,0,0,0\n1e300,0,0,0\n"), "line 3", "beyond"),
        ("negative.csv", format!("{H}-1e18,0,0,0\n0,0,0,0\n"), "line 2", "beyond"),
        ("tiny.csv", format!("{H}0,0,0,0\n1e-15,0,0,0\n"), "line 3", "steps must be at least 1e-6 s"),
        ("long.csv", format!("{H}0,0,0,0\n100000,0,0,0\n"), "line 3", "at most 86400 s"),
        ("field.csv", format!("{H}0,0,0,0\n0.1,{}x,0,0\n", "7".repeat(10 << 20)), "line 3", "777…"),
    ];
    for (name, text, line, needle) in cases {
        let out = import(name, &text);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{name}: {}", short(&stderr));
        assert!(stderr.contains(line) && stderr.contains(needle), "{name}: {}", short(&stderr));
        assert!(stderr.len() < 500, "{name}: the error echoes the input: {} bytes", stderr.len());
    }
    let sessions = common::json_of(&common::graspdb(dir.path(), &["--json", "sessions", "list"]));
    assert!(sessions.as_array().unwrap().is_empty(), "no session from a refused file");
    let ok = common::json_of(&import("bom.csv", &format!("\u{feff}{H}0,0,0,0\n0.004,1,1,1\n0.008,2,2,2\n")));
    assert_eq!(ok["samples"], 3);
}

#[test]
fn config_size_bomb_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("big.toml");
    std::fs::write(&config, format!("[recorder]\nflush_interval_ms = 500\n# {}\n", "x".repeat(2 << 20)))
        .unwrap();
    let out = std::process::Command::new(common::bin())
        .args(["--config", config.to_str().unwrap(), "devices", "probe"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("larger than 1048576 bytes") && stderr.len() < 500, "{stderr}");
}
