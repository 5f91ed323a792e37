//! The class-over-time plot (SVG) of scored frames.

use std::fmt::Write as _;
use std::path::Path;

use super::scoring::FramePoint;
use super::{HandStateError, Result};

/// Class over time (first camera): truth, predicted, skin-only baseline and glove as lanes.
pub(super) fn timeline_svg(points: &[FramePoint]) -> String {
    let first = points.first().map(|p| p.camera.clone()).unwrap_or_default();
    let mine: Vec<&FramePoint> = points.iter().filter(|p| p.camera == first).collect();
    let (w, lane, top) = (1200.0, 60.0, 40.0);
    let t0 = mine.first().map_or(0, |p| p.stamp_ns);
    let t1 = mine.last().map_or(1, |p| p.stamp_ns).max(t0 + 1);
    let x = |t: u64| 120.0 + (w - 140.0) * (t - t0) as f64 / (t1 - t0) as f64;
    type Pick = fn(&FramePoint) -> Option<&str>;
    let all: [(&str, &str, Pick); 4] = [
        ("truth", "black", |p| Some(p.truth.as_str())),
        ("predicted", "#1a7f37", |p| p.predicted.as_deref()),
        ("skin only", "#b26b00", |p| p.baseline.as_deref()),
        ("glove", "#0550ae", |p| p.glove.as_deref()),
    ];
    // a lane no frame has (no baseline in a recognition's plot) is left out
    let lanes: Vec<(&str, &str, Pick)> =
        all.into_iter().filter(|(_, _, pick)| mine.iter().any(|p| pick(p).is_some())).collect();
    let mut svg = String::new();
    let height = top + lanes.len() as f64 * lane + 40.0;
    let _ = writeln!(
        svg,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{height}" font-family="sans-serif" font-size="13">"#
    );
    let _ = writeln!(svg, r#"<rect width="100%" height="100%" fill="white"/>"#);
    let _ = writeln!(
        svg,
        r#"<text x="10" y="22">{first}: open (up) / closed (down) over {:.1} s</text>"#,
        (t1 - t0) as f64 * 1e-9
    );
    for (k, (name, colour, pick)) in lanes.iter().enumerate() {
        let y0 = top + k as f64 * lane;
        let _ = writeln!(svg, r#"<text x="10" y="{}">{name}</text>"#, y0 + lane / 2.0);
        let mut d = String::new();
        for p in &mine {
            let Some(c) = pick(p) else { continue };
            let y = if c == "open" { y0 + 12.0 } else { y0 + lane - 16.0 };
            let _ = write!(d, "{}{:.1},{:.1} ", if d.is_empty() { "M" } else { "L" }, x(p.stamp_ns), y);
        }
        let _ = writeln!(svg, r#"<path d="{d}" fill="none" stroke="{colour}" stroke-width="1.5"/>"#);
        for p in &mine {
            if pick(p).is_none() {
                let _ = writeln!(
                    svg,
                    r#"<circle cx="{:.1}" cy="{:.1}" r="2" fill="red"/>"#,
                    x(p.stamp_ns),
                    y0 + lane / 2.0
                );
            }
        }
    }
    svg.push_str("</svg>\n");
    svg
}

/// Writes the class-over-time plot of `timeline` (first camera) as SVG.
pub fn write_timeline(path: &Path, timeline: &[FramePoint]) -> Result<()> {
    std::fs::write(path, timeline_svg(timeline))
        .map_err(|source| HandStateError::Write { source, path: path.to_path_buf() })
}
