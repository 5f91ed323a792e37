//! What the API returns for the rows of the catalog and the figures of the recorder: one
//! response type each, with its OpenAPI schema, built from the row it shows
//! (`From<&Row>`). The catalog and the capture supervisor know nothing of OpenAPI; a
//! field renamed there changes no JSON here until this file says so.
//!
//! Every type is declared once with [`response!`]: the struct with its schema, and the
//! conversion that reads each field from the row field of the same name, or from the
//! expression given after `=` (figures the row does not store). The states are mirrored
//! with [`state!`] (both ways: the list filters take them). Answers of one endpoint that
//! combine these (pages, a session with everything about it) sit with their handlers.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use crate::capture::supervisor::{LiveStatus, LiveStream};
use crate::catalog::{
    AnnotationRow, Calibration, DerivedFile, Job, JobResult, JobState, Scenario, SessionEvent, SessionState,
    SessionSummary, StreamStats, Subject, SyncCheckRow,
};

/// Declares a response type and its conversion `From<&Row>`: `from |r: &Row| src` names the
/// row as `r`, and `src` where the fields are read from (`r`, or a part of it such as
/// `(r.session)`); a field with `= expression` is computed from `r` instead.
macro_rules! response {
    (
        $(#[$attr:meta])*
        pub struct $name:ident from |$r:ident: &$row:ty| $src:tt {
            $( $(#[$fattr:meta])* pub $field:ident: $ty:ty $(= $value:expr)? ),* $(,)?
        }
    ) => {
        $(#[$attr])*
        #[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
        pub struct $name {
            $( $(#[$fattr])* pub $field: $ty, )*
        }

        // Fields of the same type are cloned and "converted" to themselves.
        #[allow(clippy::clone_on_copy, clippy::useless_conversion)]
        impl From<&$row> for $name {
            fn from($r: &$row) -> Self {
                Self { $( $field: response!(@field $src, $field $(, $value)?), )* }
            }
        }
    };
    (@field $src:tt, $field:ident) => { $src.$field.clone().into() };
    (@field $src:tt, $field:ident, $value:expr) => { $value };
}

/// Declares the API's copy of a state enum (lower-case names), converted both ways.
macro_rules! state {
    ($(#[$attr:meta])* pub enum $name:ident for $state:ident { $($variant:ident),* $(,)? }) => {
        $(#[$attr])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
        #[serde(rename_all = "lowercase")]
        pub enum $name { $($variant),* }

        impl From<$state> for $name {
            fn from(s: $state) -> Self {
                match s { $($state::$variant => Self::$variant),* }
            }
        }

        impl From<$name> for $state {
            fn from(s: $name) -> Self {
                match s { $($name::$variant => Self::$variant),* }
            }
        }
    };
}

/// Rows as the API returns them.
pub fn out<'a, R, T: From<&'a R>>(rows: &'a [R]) -> Vec<T> {
    rows.iter().map(Into::into).collect()
}

state! {
    /// Where a session is in its life.
    pub enum SessionStateOut for SessionState { Recording, Complete, Interrupted, Failed }
}

state! {
    /// Where a job is in its life.
    pub enum JobStateOut for JobState { Queued, Running, Succeeded, Failed, Cancelled }
}

response! {
    /// A scenario.
    pub struct ScenarioOut from |s: &Scenario| s {
        pub id: i64,
        pub name: String,
        pub task: String,
        pub object: String,
        /// Devices its sessions record; empty: every configured device.
        pub device_set: Vec<String>,
        #[schema(value_type = i64)]
        pub created_ns: u64,
    }
}

response! {
    /// A subject.
    pub struct SubjectOut from |s: &Subject| s {
        pub id: i64,
        pub code: String,
        pub notes: String,
        #[schema(value_type = i64)]
        pub created_ns: u64,
    }
}

response! {
    /// A session as listed.
    pub struct SessionOut from |s: &SessionSummary| (s.session) {
        pub id: String,
        pub scenario: String,
        pub subject: String,
        pub state: SessionStateOut,
        pub labels: BTreeMap<String, String>,
        #[schema(value_type = i64)]
        pub started_ns: u64,
        #[schema(value_type = Option<i64>)]
        pub stopped_ns: Option<u64>,
        pub duration_secs: Option<f64> = s.session.stopped_ns.map(|t| (t - s.session.started_ns) as f64 / 1e9),
        /// File size (the last checkpoint while recording).
        #[schema(value_type = i64)]
        pub bytes: u64,
        /// SHA-256 of the finished file (the download's ETag).
        pub sha256: Option<String>,
        /// Messages over all streams.
        pub messages: u64 = s.messages,
        /// Relative to the data directory.
        pub mcap_path: String,
        pub error: Option<String>,
    }
}

response! {
    /// Per-stream counters.
    pub struct StreamOut from |s: &StreamStats| s {
        pub topic: String,
        pub device: String,
        pub message_type: String,
        pub messages: u64,
        pub bytes: u64,
        pub drops: u64,
        pub decode_errors: u64,
        pub gaps: u64,
        pub first_log_ns: Option<u64>,
        pub last_log_ns: Option<u64>,
        /// Mean rate between the first and last message.
        pub rate_hz: f64 = s.rate_hz(),
        /// The stream's final clock model (device clock streams).
        #[schema(value_type = Option<Object>)]
        pub clock: Option<serde_json::Value>,
    }
}

response! {
    /// A calibration in force for a session.
    pub struct CalibrationOut from |c: &Calibration| c {
        pub id: i64,
        pub kind: String,
        pub device: String,
        pub subject: Option<String>,
        pub version: i64,
        pub valid: bool,
        #[schema(value_type = Object)]
        pub params: serde_json::Value,
        #[schema(value_type = Object)]
        pub quality: serde_json::Value,
        #[schema(value_type = i64)]
        pub created_ns: u64,
    }
}

response! {
    /// A gap or fault during a session.
    pub struct EventOut from |e: &SessionEvent| e {
        pub kind: String,
        pub device: String,
        #[schema(value_type = i64)]
        pub start_ns: u64,
        #[schema(value_type = i64)]
        pub end_ns: u64,
        #[schema(value_type = Object)]
        pub detail: serde_json::Value,
    }
}

response! {
    /// A label at a time in a session.
    pub struct AnnotationOut from |a: &AnnotationRow| a {
        pub id: i64,
        #[schema(value_type = i64)]
        pub time_ns: u64,
        pub label: String,
        pub source: String,
        #[schema(value_type = i64)]
        pub created_ns: u64,
    }
}

response! {
    /// A file derived from the session (e.g. per-frame hand postures as an MCAP channel).
    pub struct DerivedFileOut from |f: &DerivedFile| f {
        pub id: i64,
        /// What produced it: `posture`, …
        pub kind: String,
        /// The job that wrote it; null when written by the CLI.
        pub job_id: Option<i64>,
        pub model_id: Option<i64>,
        /// Relative to the data directory.
        pub path: String,
        /// Its MCAP channels.
        pub topics: Vec<String>,
        pub messages: u64,
        pub bytes: u64,
        pub sha256: String,
        pub created_ns: u64,
    }
}

response! {
    /// The last sync check of one stream of a session: how late its stamps are against the tracker.
    pub struct SyncCheckOut from |c: &SyncCheckRow| c {
        pub session_id: String,
        /// The topic checked, e.g. `/camera_left/image`.
        pub stream: String,
        /// `camera` or `glove`.
        pub kind: String,
        /// What it was checked against, e.g. `/tf:object`.
        pub reference: String,
        /// `ok`, `too_little_motion`, `no_calibration`, `no_reference`, `no_data`.
        pub status: String,
        /// How late the stream's stamps are, ns (subtract to align); null unless `ok`.
        pub lag_ns: Option<i64>,
        /// Standard error of the lag, ns.
        #[schema(value_type = Option<i64>)]
        pub uncertainty_ns: Option<u64>,
        /// Samples the reference covers.
        #[schema(value_type = i64)]
        pub samples: u64,
        /// Samples in the final fit.
        #[schema(value_type = i64)]
        pub used: u64,
        /// The whole estimate, the calibration and the parameters used.
        #[schema(value_type = Object)]
        pub detail: serde_json::Value,
        #[schema(value_type = i64)]
        pub checked_ns: u64,
        /// The job that ran it; null when run by the CLI.
        pub job_id: Option<i64>,
    }
}

response! {
    /// A job.
    pub struct JobOut from |j: &Job| j {
        pub id: i64,
        pub kind: String,
        pub state: JobStateOut,
        /// What was submitted: `session_ids` (resolved), `query`, `params`.
        #[schema(value_type = Object)]
        pub params: serde_json::Value,
        /// 0 to 1.
        pub progress: f64,
        pub items_done: i64,
        pub items_total: i64,
        pub error: Option<String>,
        #[schema(value_type = i64)]
        pub created_ns: u64,
        #[schema(value_type = Option<i64>)]
        pub started_ns: Option<u64>,
        #[schema(value_type = Option<i64>)]
        pub finished_ns: Option<u64>,
    }
}

response! {
    /// One outcome of a job (per session).
    pub struct JobResultOut from |r: &JobResult| r {
        pub session_id: Option<String>,
        #[schema(value_type = Object)]
        pub result: serde_json::Value,
        #[schema(value_type = i64)]
        pub created_ns: u64,
    }
}

response! {
    /// Live figures of one stream of a recording session.
    pub struct StreamLiveOut from |s: &LiveStream| (s.counters) {
        pub topic: String,
        pub device: String,
        pub message_type: String,
        pub messages: u64,
        pub bytes: u64,
        pub drops: u64,
        pub decode_errors: u64,
        pub gaps: u64,
        /// Over the last seconds (up to 5 s).
        pub rate_hz: f64 = s.rate_hz,
    }
}

response! {
    /// Live figures of a recording session (also each `counters` event of `/live`).
    pub struct LiveOut from |l: &LiveStatus| l {
        pub session: String,
        pub devices: Vec<String>,
        pub started_ns: u64,
        pub elapsed_secs: f64,
        pub remaining_secs: Option<f64>,
        pub streams: Vec<StreamLiveOut> = l.streams.iter().map(Into::into).collect(),
        /// The writer's error (a full disk, a file-size limit): the session is being stopped,
        /// and the `end` event that follows gives its final state.
        pub error: Option<String>,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn responses_read_the_rows_and_compute_the_rest() {
        let stats = StreamStats {
            topic: "/tracker/tf".into(),
            messages: 11,
            first_log_ns: Some(1_000_000_000),
            last_log_ns: Some(2_000_000_000),
            ..StreamStats::default()
        };
        let out = StreamOut::from(&stats);
        assert_eq!((out.topic.as_str(), out.messages, out.rate_hz), ("/tracker/tf", 11, 10.0));
        let live = StreamLiveOut::from(&LiveStream { counters: stats, rate_hz: 3.5 });
        assert_eq!((live.messages, live.rate_hz), (11, 3.5));
        for s in
            [SessionState::Recording, SessionState::Complete, SessionState::Interrupted, SessionState::Failed]
        {
            assert_eq!(SessionState::from(SessionStateOut::from(s)), s);
            let json = serde_json::to_value(SessionStateOut::from(s)).unwrap();
            assert_eq!(json, s.as_str());
        }
        for s in JobState::ALL {
            assert_eq!(serde_json::to_value(JobStateOut::from(s)).unwrap(), s.as_str());
        }
    }
}
