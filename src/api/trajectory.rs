//! `GET /api/v1/sessions/{id}/trajectory.svg`: the x-y and x-z paths of every `/tf` child
//! frame (tracker stations), drawn on the server so the dashboard needs no plotting code.

use std::collections::BTreeMap;
use std::fmt::Write;

use axum::extract::State;
use axum::http::header;
use axum::response::IntoResponse;

use super::common::{session_file, SessionPath};
use super::{validate, ApiError, ApiPath, AppState};
use crate::archive::read::{for_each_message, is_device_tf, station_role};
use crate::encoding::TfMessage;

/// Points kept per frame; beyond it every other point is dropped (the stride doubles).
const MAX_POINTS: usize = 4000;
const PANEL: f64 = 400.0;
const MARGIN: f64 = 40.0;
const COLOURS: [&str; 8] =
    ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#17becf"];

/// A decimated path.
#[derive(Default)]
struct Path3 {
    points: Vec<[f64; 3]>,
    stride: usize,
    seen: usize,
}

impl Path3 {
    fn push(&mut self, p: [f64; 3]) {
        if self.stride == 0 {
            self.stride = 1;
        }
        if self.seen.is_multiple_of(self.stride) {
            self.points.push(p);
            if self.points.len() >= MAX_POINTS {
                let mut keep = false;
                self.points.retain(|_| {
                    keep = !keep;
                    keep
                });
                self.stride *= 2;
            }
        }
        self.seen += 1;
    }
}

/// Session trajectory plot (SVG).
#[utoipa::path(get, path = "/api/v1/sessions/{id}/trajectory.svg", tag = "sessions",
    params(SessionPath),
    responses((status = 200, description = "x-y and x-z paths of each /tf child frame", content_type = "image/svg+xml", body = String)))]
pub async fn svg(
    State(state): State<AppState>,
    ApiPath(SessionPath { id }): ApiPath<SessionPath>,
) -> Result<impl IntoResponse, ApiError> {
    let id = validate::session_id(&id)?;
    let data = state.data().clone();
    let lookup = id.clone();
    let session = state.db(move |c| Ok(c.session(&lookup)?)).await?;
    let path = session_file(&data, &session.mcap_path)?;
    let svg = state
        .blocking(move || {
            let mut frames: BTreeMap<String, Path3> = BTreeMap::new();
            let mut bad = 0u64;
            for_each_message(&path, is_device_tf, |m| match TfMessage::decode(m.data) {
                Ok(tf) => {
                    for t in tf.transforms {
                        let parent = &t.header.frame_id;
                        let name = format!("{parent}/{}", station_role(parent, &t.child_frame_id));
                        frames.entry(name).or_default().push(t.translation_m);
                    }
                }
                Err(_) => bad += 1,
            })
            .map_err(|e| ApiError::not_found(format!("cannot read the session file: {e}")))?;
            if bad > 0 {
                tracing::warn!(session = %id, bad, "undecodable /tf messages skipped in the plot");
            }
            Ok(render(&id, &frames))
        })
        .await?;
    Ok(([(header::CONTENT_TYPE, "image/svg+xml"), (header::CACHE_CONTROL, "no-cache")], svg))
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

fn render(id: &str, frames: &BTreeMap<String, Path3>) -> String {
    let width = 2.0 * PANEL + 3.0 * MARGIN;
    let legend_rows = frames.len().div_ceil(4).max(1) as f64;
    let height = PANEL + 2.0 * MARGIN + 20.0 * legend_rows;
    let mut s = String::new();
    let _ = write!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" viewBox="0 0 {width} {height}" font-family="sans-serif" font-size="12" data-session="{}">"#,
        escape(id)
    );
    if frames.is_empty() {
        let _ = write!(s, r#"<text x="{MARGIN}" y="{MARGIN}">no tracker data in this session</text></svg>"#);
        return s;
    }
    for (panel, (axis, title)) in
        [(1usize, "top view: x-y (m)"), (2, "side view: x-z (m)")].into_iter().enumerate()
    {
        let left = MARGIN + panel as f64 * (PANEL + MARGIN);
        let top = MARGIN;
        let (mut min, mut max) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for p in frames.values().flat_map(|f| &f.points) {
            for (k, v) in [p[0], p[axis]].into_iter().enumerate() {
                if v.is_finite() {
                    min[k] = min[k].min(v);
                    max[k] = max[k].max(v);
                }
            }
        }
        let span = (max[0] - min[0]).max(max[1] - min[1]).max(1e-3) * 1.1;
        let centre = [(min[0] + max[0]) / 2.0, (min[1] + max[1]) / 2.0];
        let to_px = |u: f64, v: f64| {
            (
                left + PANEL / 2.0 + (u - centre[0]) / span * PANEL,
                top + PANEL / 2.0 - (v - centre[1]) / span * PANEL,
            )
        };
        let _ = write!(
            s,
            r##"<g class="panel"><rect x="{left}" y="{top}" width="{PANEL}" height="{PANEL}" fill="#fafafa" stroke="#999"/><text x="{left}" y="{}">{title}</text><text x="{left}" y="{}" fill="#666">x {:.3} .. {:.3}, {} {:.3} .. {:.3}</text>"##,
            top - 8.0,
            top + PANEL + 14.0,
            centre[0] - span / 2.0,
            centre[0] + span / 2.0,
            if axis == 1 { "y" } else { "z" },
            centre[1] - span / 2.0,
            centre[1] + span / 2.0
        );
        for (i, (name, f)) in frames.iter().enumerate() {
            let mut pts = String::new();
            for p in f.points.iter().filter(|p| p[0].is_finite() && p[axis].is_finite()) {
                let (x, y) = to_px(p[0], p[axis]);
                let _ = write!(pts, "{x:.1},{y:.1} ");
            }
            let _ = write!(
                s,
                r#"<polyline class="path" data-frame="{}" fill="none" stroke="{}" stroke-width="1.2" points="{}"/>"#,
                escape(name),
                COLOURS[i % COLOURS.len()],
                pts.trim_end()
            );
        }
        s.push_str("</g>");
    }
    for (i, name) in frames.keys().enumerate() {
        let x = MARGIN + (i % 4) as f64 * 200.0;
        let y = PANEL + 2.0 * MARGIN + 20.0 * (i / 4) as f64;
        let _ = write!(
            s,
            r#"<rect x="{x}" y="{}" width="12" height="12" fill="{}"/><text x="{}" y="{y}">{}</text>"#,
            y - 10.0,
            COLOURS[i % COLOURS.len()],
            x + 16.0,
            escape(name)
        );
    }
    s.push_str("</svg>");
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decimation_bounds_memory_and_render_escapes() {
        let mut p = Path3::default();
        for i in 0..100_000 {
            p.push([f64::from(i), 0.0, 0.0]);
        }
        assert!(p.points.len() < MAX_POINTS);
        let frames = BTreeMap::from([("/t/<x>".to_string(), p)]);
        let svg = render("id", &frames);
        assert!(svg.contains("&lt;x&gt;") && svg.matches("<polyline").count() == 2);
        assert!(render("id", &BTreeMap::new()).contains("no tracker data"));
    }
}
