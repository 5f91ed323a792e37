//! What watches a session while it records, fed from the writer's taps (`capture::tap`):
//! the Foxglove live view, the LSL outlets, and the live recognition stages that decide while
//! the session records and write their decisions back into it.
//!
//! - [`foxglove`]: `serve`'s Foxglove WebSocket server;
//! - [`lsl_outlets`]: the box's streams as LSL outlets;
//! - [`stage`]: running a decision on a thread of its own (never holding the recorder up);
//! - [`trajectory`]: the reach-to-grasp posterior, live, with the scenario's attached model.
//!
//! `live` uses `capture`, never the other way: the recorder knows only the tap traits.

pub mod foxglove;
pub mod lsl_outlets;
pub mod stage;
pub mod trajectory;

use std::sync::Arc;

use crate::capture::tap::TapSources;
use crate::catalog::kinds::TRAJECTORY_MODEL;
use crate::catalog::Catalog;
use crate::paths::DataDir;
use crate::recognition::trajectory::Model;

/// The live stages of the models attached to `scenario` (none when it has none). A model
/// that cannot be read is logged and left out, so that recording still works.
pub fn scenario_stages(data: &DataDir, scenario: &str) -> TapSources {
    let catalog = match Catalog::open(&data.catalog()) {
        Ok(c) => c,
        Err(e) => {
            tracing::error!(scenario, "no live recognition: {e}");
            return Vec::new();
        }
    };
    let mut stages: TapSources = Vec::new();
    match catalog.scenario_model(scenario, TRAJECTORY_MODEL) {
        Ok(None) => {}
        Ok(Some(row)) => match serde_json::from_value::<Model>(row.data) {
            Ok(m) => stages.push(Arc::new(trajectory::TrajectoryStageSource::new(m, row.id))),
            Err(e) => tracing::error!(
                scenario,
                model = row.id,
                "attached trajectory model unreadable: {e}; no live recognition"
            ),
        },
        Err(e) => tracing::error!(scenario, "attached trajectory model: {e}; no live recognition"),
    }
    stages
}
