//! `verify`: re-reads a session's MCAP file and checks it against the catalog — the
//! file's SHA-256, and the message count of every stream (`session_streams`).

use std::collections::BTreeMap;

use serde_json::{json, Value};

use super::{JobContext, JobKind};
use crate::archive;
use crate::catalog::Session;

/// The `verify` job kind.
pub struct Verify;

impl JobKind for Verify {
    fn name(&self) -> &'static str {
        "verify"
    }

    fn description(&self) -> &'static str {
        "re-read each session's MCAP; check its SHA-256 and per-stream message counts against the catalog"
    }

    fn run(&self, ctx: &JobContext<'_>, session: &Session) -> Result<Value, String> {
        super::require_finished(session)?;
        let path = ctx.data.resolve(&session.mcap_path);
        let file_sha =
            archive::sha256_file(&path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
        let summary = archive::scan(&path).map_err(|e| e.to_string())?;
        let streams = ctx.catalog.session_streams(&session.id).map_err(|e| e.to_string())?;
        let mut mismatches = Vec::new();
        let sha_ok = session.sha256.as_deref() == Some(file_sha.as_str());
        if !sha_ok {
            mismatches.push(format!(
                "sha256: catalog {}, file {file_sha}",
                session.sha256.as_deref().unwrap_or("(none)")
            ));
        }
        let in_file: BTreeMap<&str, u64> =
            summary.channels.iter().map(|c| (c.topic.as_str(), c.messages)).collect();
        let mut checked = Vec::new();
        for s in &streams {
            let found = in_file.get(s.topic.as_str()).copied().unwrap_or(0);
            if found != s.messages {
                mismatches.push(format!("{}: catalog {} messages, file {found}", s.topic, s.messages));
            }
            checked.push(
                json!({ "topic": s.topic, "catalog": s.messages, "file": found, "ok": found == s.messages }),
            );
        }
        for c in &summary.channels {
            if !streams.iter().any(|s| s.topic == c.topic) {
                mismatches
                    .push(format!("{}: {} messages in the file, none in the catalog", c.topic, c.messages));
                checked.push(json!({ "topic": c.topic, "catalog": 0, "file": c.messages, "ok": false }));
            }
        }
        if let Some(d) = &summary.damage {
            mismatches.push(format!("file damage: {d}"));
        }
        Ok(json!({
            "session": session.id,
            "ok": mismatches.is_empty(),
            "sha256": { "catalog": session.sha256, "file": file_sha, "ok": sha_ok },
            "streams": checked,
            "mismatches": mismatches,
        }))
    }
}
