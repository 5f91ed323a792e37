//! `/api/v1/devices`: the configured devices with live status.

use axum::extract::State;
use axum::routing::get;
use axum::{Json, Router};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::contract::{self, SessionStateOut, StreamLiveOut};
use super::{ApiError, AppState};

/// Recording, or idle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum DeviceActivity {
    Recording,
    Idle,
}

/// A configured device and how it is doing.
#[derive(Debug, Serialize, Deserialize, ToSchema)]
pub struct DeviceStatus {
    pub name: String,
    pub kind: String,
    /// Serial port, V4L path or network address; `emulated` for an emulated device.
    pub port: String,
    pub activity: DeviceActivity,
    /// Recording: data arrived in the last seconds. Idle: its device file exists (emulated:
    /// always; network devices: null, not probed).
    pub connected: Option<bool>,
    /// The session it records now.
    pub session: Option<String>,
    /// Data messages per second over the last seconds (0 when idle).
    pub rate_hz: f64,
    pub messages: u64,
    pub drops: u64,
    pub decode_errors: u64,
    pub gaps: u64,
    /// The live streams (recording only).
    pub streams: Vec<StreamLiveOut>,
    /// As the catalog last saw it.
    pub model: Option<String>,
    pub serial: Option<String>,
    #[schema(value_type = Option<i64>)]
    pub last_seen_ns: Option<u64>,
    pub last_session: Option<String>,
    pub last_session_state: Option<SessionStateOut>,
}

pub fn routes() -> Router<AppState> {
    Router::new().route("/devices", get(list))
}

/// Whether a topic carries device data (not raw bytes or clock fits).
fn is_data_stream(topic: &str) -> bool {
    !(topic.ends_with("/raw") || topic.ends_with("/clock"))
}

/// Configured devices: live counters from the recording session, or idle with what the
/// catalog last saw.
#[utoipa::path(get, path = "/api/v1/devices", tag = "devices",
    responses((status = 200, description = "Devices", body = Vec<DeviceStatus>)))]
pub async fn list(State(state): State<AppState>) -> Result<Json<Vec<DeviceStatus>>, ApiError> {
    let sup = state.supervisor().clone();
    let names: Vec<String> = sup.config().devices.iter().map(|d| d.name.clone()).collect();
    let lookup = names.clone();
    let history = state
        .db(move |c| lookup.iter().map(|n| Ok(c.device_history(n)?)).collect::<Result<Vec<_>, ApiError>>())
        .await?;
    let mut out = Vec::new();
    for (d, hist) in sup.config().devices.iter().zip(history) {
        let (kind, port) = (d.kind.name(), d.kind.address().unwrap_or("emulated").to_string());
        let live = sup.device_live(&d.name);
        let data: Vec<StreamLiveOut> = live.as_ref().map(|l| contract::out(&l.streams)).unwrap_or_default();
        let data_streams = || data.iter().filter(|s| is_data_stream(&s.topic));
        let rate_hz = data_streams().map(|s| s.rate_hz).fold(0.0, f64::max);
        let status = DeviceStatus {
            name: d.name.clone(),
            kind: kind.into(),
            port,
            activity: if live.is_some() { DeviceActivity::Recording } else { DeviceActivity::Idle },
            connected: match &live {
                Some(l) => Some(rate_hz > 0.0 || l.elapsed_secs < 3.0),
                None => sup.device_present(&d.name),
            },
            session: live.as_ref().map(|l| l.session.clone()),
            rate_hz,
            messages: data_streams().map(|s| s.messages).sum(),
            drops: data.iter().map(|s| s.drops).sum(),
            decode_errors: data.iter().map(|s| s.decode_errors).sum(),
            gaps: data.iter().map(|s| s.gaps).sum(),
            model: hist.as_ref().map(|h| h.model.clone()),
            serial: hist.as_ref().map(|h| h.serial.clone()),
            last_seen_ns: hist.as_ref().and_then(|h| h.last_seen_ns),
            last_session: hist.as_ref().and_then(|h| h.last_session.clone()),
            last_session_state: hist.as_ref().and_then(|h| h.last_session_state).map(Into::into),
            streams: data,
        };
        out.push(status);
    }
    Ok(Json(out))
}
