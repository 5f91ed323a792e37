//! `sync_check`: the sync check of each session (`workflows::sync`, the same as `graspdb sync
//! check`): every camera's and glove's lag against the tracker, stored with the session
//! (`sync_checks`, marked with the job) and returned per stream.
//!
//! Parameters: `{"station": ROLE (default "object"), "calibration": ID (default: the one in
//! force for each session)}`.

use serde::Deserialize;
use serde_json::Value;

use super::{JobContext, ParamsKind};
use crate::catalog::Session;
use crate::error_chain;
use crate::workflows::sync::{sync_check, SyncRequest};

/// The `sync_check` job kind.
pub struct SyncCheck;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Params {
    #[serde(default)]
    station: Option<String>,
    #[serde(default)]
    calibration: Option<i64>,
}

impl ParamsKind for SyncCheck {
    type Params = Params;
    const NAME: &'static str = "sync_check";
    const DESCRIPTION: &'static str = "measure each camera's and glove's lag against the tracker on each session and store it with the session (params: station?, calibration?)";
    const EXPECTED: &'static str = "{\"station\"?: ROLE, \"calibration\"?: ID}";

    fn check(p: &Params) -> Result<(), String> {
        match &p.station {
            Some(s) if s.is_empty() || s.len() > 64 => {
                Err("sync_check parameters: station must be 1 to 64 bytes".into())
            }
            _ => Ok(()),
        }
    }

    fn run_finished(&self, ctx: &JobContext<'_>, session: &Session, p: Params) -> Result<Value, String> {
        let mut req = SyncRequest::new(session.id.clone());
        req.station = p.station.unwrap_or(req.station);
        req.calibration = p.calibration;
        req.job_id = Some(ctx.job.id);
        let report = sync_check(ctx.data, ctx.catalog, &req).map_err(|e| error_chain(&e))?;
        serde_json::to_value(&report).map_err(|e| e.to_string())
    }
}
