//! Load benchmark of the HTTP API (a `--release` bench command, not criterion):
//!
//!     cargo bench --bench api_load [-- CONNECTIONS SECONDS FILE_MIB]
//!
//! Sets up a data directory with 10,000 sessions inserted straight into the catalog (three
//! streams each) and one large session file, starts the real `graspdb serve` binary on a
//! free loopback port, then measures in one run:
//! - latency (p50/p90/p99) and throughput of `GET /api/v1/sessions` (first page of 50,
//!   newest first) from CONNECTIONS concurrent connections (default 100) for SECONDS (10);
//! - the same for a filtered, deep page (`?subject=…&cursor=…`);
//! - download throughput of `GET /api/v1/sessions/{id}/mcap` for a FILE_MIB (256) file,
//!   against `cat FILE > /dev/null` of the same file (page cache warm for both).
#![allow(clippy::unwrap_used)]

use std::collections::BTreeMap;
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

use graspdb::catalog::{Catalog, NewSession, SessionState, StreamStats};
use graspdb::paths::DataDir;

const TOKEN: &str = "bench-token-0123456789abcdef";
const SESSIONS: usize = 10_000;

fn arg(i: usize, default: u64) -> u64 {
    std::env::args().filter(|a| !a.starts_with('-')).nth(i).and_then(|a| a.parse().ok()).unwrap_or(default)
}

fn setup(data: &DataDir, file_mib: u64) -> (String, std::path::PathBuf, String) {
    let mut cat = Catalog::open(&data.catalog()).unwrap();
    let scenarios: Vec<_> = (0..5).map(|i| cat.ensure_scenario(&format!("scenario{i}")).unwrap()).collect();
    let subjects: Vec<_> = (0..20).map(|i| cat.ensure_subject(&format!("s{i:02}")).unwrap()).collect();
    let t = Instant::now();
    let base_ns: u64 = 1_797_120_000_000_000_000;
    let mut ids = Vec::with_capacity(SESSIONS);
    for i in 0..SESSIONS {
        let id = uuid::Uuid::now_v7().to_string();
        let labels =
            BTreeMap::from([("grasp".to_string(), if i % 2 == 0 { "top" } else { "side" }.to_string())]);
        let started = base_ns + i as u64 * 60_000_000_000;
        cat.create_session(&NewSession {
            id: &id,
            scenario_id: scenarios[i % 5].id,
            subject_id: subjects[i % 20].id,
            labels: &labels,
            started_ns: started,
            mcap_path: &format!("sessions/2026/12/{id}.mcap"),
        })
        .unwrap();
        let streams: Vec<StreamStats> = ["tf", "raw", "clock"]
            .iter()
            .map(|t| StreamStats {
                topic: format!("/tracker/{t}"),
                device: "tracker".into(),
                message_type: "x".into(),
                messages: 2400,
                bytes: 1_000_000,
                first_log_ns: Some(started),
                last_log_ns: Some(started + 10_000_000_000),
                ..Default::default()
            })
            .collect();
        cat.finish_session(
            &id,
            SessionState::Complete,
            started + 10_000_000_000,
            3_000_000,
            "00",
            &streams,
            None,
        )
        .unwrap();
        ids.push(id);
    }
    eprintln!("inserted {SESSIONS} sessions in {:.1} s", t.elapsed().as_secs_f64());
    // One big session file (pseudo-random bytes; the server only streams it).
    let big = uuid::Uuid::now_v7().to_string();
    let rel = format!("sessions/2026/12/{big}.mcap");
    let path = data.resolve(&rel);
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    {
        use std::io::Write;
        let mut f = std::io::BufWriter::new(std::fs::File::create(&path).unwrap());
        let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
        let mut block = vec![0u8; 1 << 20];
        for _ in 0..file_mib {
            for b in block.chunks_mut(8) {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                b.copy_from_slice(&x.to_le_bytes()[..b.len()]);
            }
            f.write_all(&block).unwrap();
        }
    }
    let sha = graspdb::archive::sha256_file(&path).unwrap();
    cat.create_session(&NewSession {
        id: &big,
        scenario_id: scenarios[0].id,
        subject_id: subjects[0].id,
        labels: &BTreeMap::new(),
        started_ns: base_ns - 1,
        mcap_path: &rel,
    })
    .unwrap();
    cat.finish_session(&big, SessionState::Complete, base_ns, file_mib << 20, &sha, &[], None).unwrap();
    let cursor = ids[SESSIONS / 2].clone();
    (big, path, cursor)
}

struct Stats {
    requests: usize,
    errors: usize,
    secs: f64,
    p50: f64,
    p90: f64,
    p99: f64,
    max: f64,
}

async fn load(client: &reqwest::Client, url: &str, connections: usize, seconds: u64) -> Stats {
    let deadline = Instant::now() + Duration::from_secs(seconds);
    let started = Instant::now();
    let url = Arc::new(url.to_string());
    let mut tasks = Vec::new();
    for _ in 0..connections {
        let c = client.clone();
        let url = url.clone();
        tasks.push(tokio::spawn(async move {
            let mut lat = Vec::new();
            let mut errors = 0;
            while Instant::now() < deadline {
                let t = Instant::now();
                match c.get(url.as_str()).bearer_auth(TOKEN).send().await {
                    Ok(r) if r.status().is_success() => {
                        let _ = r.bytes().await;
                        lat.push(t.elapsed().as_secs_f64() * 1e3);
                    }
                    _ => errors += 1,
                }
            }
            (lat, errors)
        }));
    }
    let mut all = Vec::new();
    let mut errors = 0;
    for t in tasks {
        let (l, e) = t.await.unwrap();
        all.extend(l);
        errors += e;
    }
    let secs = started.elapsed().as_secs_f64();
    all.sort_by(f64::total_cmp);
    let q = |p: f64| all.get(((all.len() as f64 - 1.0) * p).round() as usize).copied().unwrap_or(f64::NAN);
    Stats { requests: all.len(), errors, secs, p50: q(0.5), p90: q(0.9), p99: q(0.99), max: q(1.0) }
}

fn main() {
    let connections = arg(1, 100) as usize;
    let seconds = arg(2, 10);
    let file_mib = arg(3, 256);
    let dir = tempfile::tempdir().unwrap();
    let data = DataDir::create(dir.path()).unwrap();
    let (big, big_path, cursor) = setup(&data, file_mib);

    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let mut server = Command::new(env!("CARGO_BIN_EXE_graspdb"))
        .arg("--data-dir")
        .arg(dir.path())
        .args(["serve", "--listen", &format!("127.0.0.1:{port}"), "--token", TOKEN])
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    let base = format!("http://127.0.0.1:{port}");
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build().unwrap();
    rt.block_on(async {
        let client = reqwest::Client::builder().pool_max_idle_per_host(connections).build().unwrap();
        for _ in 0..100 {
            if client.get(format!("{base}/healthz")).send().await.is_ok() {
                break;
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        let first = format!("{base}/api/v1/sessions");
        let page = client.get(&first).bearer_auth(TOKEN).send().await.unwrap().bytes().await.unwrap();
        eprintln!("first page: {} bytes", page.len());
        // Warm up the connections and the server's catalog pool.
        let _ = load(&client, &first, connections, 2).await;
        println!("\n## GET /api/v1/sessions ({} sessions in the catalog, {connections} connections, {seconds} s)\n", SESSIONS + 1);
        println!("| request | requests | errors | req/s | p50 ms | p90 ms | p99 ms | max ms |");
        println!("|---|---|---|---|---|---|---|---|");
        for (name, url) in [
            ("first page (50, newest first)", first.clone()),
            ("subject=s07, page after the middle (cursor)", format!("{base}/api/v1/sessions?subject=s07&cursor={cursor}")),
            ("label=grasp=side, limit=500", format!("{base}/api/v1/sessions?label=grasp%3Dside&limit=500")),
        ] {
            let s = load(&client, &url, connections, seconds).await;
            println!(
                "| {name} | {} | {} | {:.0} | {:.1} | {:.1} | {:.1} | {:.1} |",
                s.requests,
                s.errors,
                s.requests as f64 / s.secs,
                s.p50,
                s.p90,
                s.p99,
                s.max
            );
        }

        println!("\n## GET /api/v1/sessions/{{id}}/mcap vs cat ({file_mib} MiB file, page cache warm)\n");
        let mib = file_mib as f64;
        let _ = Command::new("cat").arg(&big_path).stdout(Stdio::null()).status();
        let mut cat_rates = Vec::new();
        let mut http_rates = Vec::new();
        for _ in 0..3 {
            let t = Instant::now();
            let ok = Command::new("cat").arg(&big_path).stdout(Stdio::null()).status().unwrap().success();
            assert!(ok);
            cat_rates.push(mib / t.elapsed().as_secs_f64());
            let t = Instant::now();
            let mut r = client.get(format!("{base}/api/v1/sessions/{big}/mcap")).bearer_auth(TOKEN).send().await.unwrap();
            assert_eq!(r.status(), 200);
            let mut n = 0u64;
            while let Some(chunk) = r.chunk().await.unwrap() {
                n += chunk.len() as u64;
            }
            assert_eq!(n, file_mib << 20);
            http_rates.push(mib / t.elapsed().as_secs_f64());
        }
        let best = |v: &[f64]| v.iter().copied().fold(0.0, f64::max);
        let median = |v: &mut Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        let (cb, hb) = (best(&cat_rates), best(&http_rates));
        let (cm, hm) = (median(&mut cat_rates), median(&mut http_rates));
        let mut curl_rates = Vec::new();
        for _ in 0..3 {
            let t = Instant::now();
            let ok = Command::new("curl")
                .args(["-fs", "-o", "/dev/null", "-H", &format!("Authorization: Bearer {TOKEN}")])
                .arg(format!("{base}/api/v1/sessions/{big}/mcap"))
                .status()
                .is_ok_and(|s| s.success());
            if ok {
                curl_rates.push(mib / t.elapsed().as_secs_f64());
            }
        }
        println!("| reader | median MiB/s | best MiB/s |");
        println!("|---|---|---|");
        println!("| `cat FILE > /dev/null` | {cm:.0} | {cb:.0} |");
        println!("| HTTP download, reqwest client in the bench process | {hm:.0} | {hb:.0} |");
        if !curl_rates.is_empty() {
            let b = best(&curl_rates);
            let m = median(&mut curl_rates);
            println!("| HTTP download, `curl -o /dev/null` | {m:.0} | {b:.0} |");
        }
        println!("\nratio HTTP / cat (median): {:.2}", hm / cm);
    });
    let _ = Command::new("kill").args(["-TERM", &server.id().to_string()]).status();
    let _ = server.wait();
}
