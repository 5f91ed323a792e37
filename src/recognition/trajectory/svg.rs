//! Drawings as standalone SVG text (pure; the caller decides where to write them).
//!
//! * [`model_heatmaps_svg`] — the learned tables, one heatmap per class and feature
//!   (parts × 9 curvature features, parts × 2 orientations) with a colour scale;
//! * [`trajectory_svg`] — top and side views of a normalised path with part boundaries;
//! * [`posterior_svg`] — the posterior over parts as a line chart with the decision threshold.

use crate::trajectory::features::{CurvatureFeature, HandOrientation, TrajectoryFeatures};
use crate::trajectory::model::{Classification, Model};
use std::fmt::Write;

/// Escapes text for XML.
/// The opening `<svg>` element of a `width`×`height` drawing and its white background.
fn svg_start(width: f64, height: f64) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{width:.0}" height="{height:.0}" font-family="sans-serif">"#
    );
    let _ = writeln!(out, r#"<rect width="100%" height="100%" fill="white"/>"#);
    out
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// Viridis-like colour for `v` in `[0, 1]` (piecewise linear through five stops).
pub fn colour(v: f64) -> String {
    const STOPS: [[f64; 3]; 5] = [
        [68.0, 1.0, 84.0],
        [59.0, 82.0, 139.0],
        [33.0, 145.0, 140.0],
        [94.0, 201.0, 98.0],
        [253.0, 231.0, 37.0],
    ];
    let v = if v.is_finite() { v.clamp(0.0, 1.0) } else { 0.0 };
    let x = v * 4.0;
    let i = (x.floor() as usize).min(3);
    let u = x - i as f64;
    let c: Vec<u8> =
        (0..3).map(|k| (STOPS[i][k] + u * (STOPS[i + 1][k] - STOPS[i][k])).round() as u8).collect();
    format!("#{:02x}{:02x}{:02x}", c[0], c[1], c[2])
}

const PALETTE: [&str; 8] =
    ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#17becf"];

/// Draws one heatmap panel at `(x0, y0)`: columns = parts, rows = `row_labels`; `values[part][row]`.
fn heatmap_panel(
    out: &mut String,
    (x0, y0): (f64, f64),
    title: &str,
    row_labels: &[&str],
    values: &[Vec<f64>],
    vmax: f64,
) -> (f64, f64) {
    let (cw, ch, left, top) = (34.0, 22.0, 78.0, 28.0);
    let cols = values.len();
    let _ = writeln!(
        out,
        r#"<text x="{:.1}" y="{:.1}" font-size="13" font-weight="bold">{}</text>"#,
        x0,
        y0 + 16.0,
        esc(title)
    );
    for (r, label) in row_labels.iter().enumerate() {
        let y = y0 + top + r as f64 * ch;
        let _ = writeln!(
            out,
            r#"<text x="{:.1}" y="{:.1}" font-size="11" text-anchor="end">{}</text>"#,
            x0 + left - 6.0,
            y + ch * 0.68,
            esc(label)
        );
        for (c, col) in values.iter().enumerate() {
            let v = col.get(r).copied().unwrap_or(0.0);
            let x = x0 + left + c as f64 * cw;
            let _ = writeln!(
                out,
                r#"<rect x="{x:.1}" y="{y:.1}" width="{cw}" height="{ch}" fill="{}"><title>part {} {}: {:.3}</title></rect>"#,
                colour(if vmax > 0.0 { v / vmax } else { 0.0 }),
                c + 1,
                esc(label),
                v
            );
            let fg = if vmax > 0.0 && v / vmax > 0.6 { "#000" } else { "#fff" };
            let _ = writeln!(
                out,
                r#"<text x="{:.1}" y="{:.1}" font-size="9" text-anchor="middle" fill="{fg}">{:.2}</text>"#,
                x + cw / 2.0,
                y + ch * 0.65,
                v
            );
        }
    }
    let yb = y0 + top + row_labels.len() as f64 * ch;
    for c in 0..cols {
        let _ = writeln!(
            out,
            r#"<text x="{:.1}" y="{:.1}" font-size="11" text-anchor="middle">{}</text>"#,
            x0 + left + (c as f64 + 0.5) * cw,
            yb + 14.0,
            c + 1
        );
    }
    let _ = writeln!(
        out,
        r#"<text x="{:.1}" y="{:.1}" font-size="11" text-anchor="middle">part of the movement</text>"#,
        x0 + left + cols as f64 * cw / 2.0,
        yb + 30.0
    );
    (left + cols as f64 * cw, yb + 36.0 - y0)
}

fn colour_bar(out: &mut String, (x0, y0): (f64, f64), height: f64, vmax: f64, label: &str) {
    let n = 40;
    for i in 0..n {
        let v = 1.0 - i as f64 / n as f64;
        let _ = writeln!(
            out,
            r#"<rect x="{x0:.1}" y="{:.1}" width="14" height="{:.2}" fill="{}"/>"#,
            y0 + i as f64 * height / n as f64,
            height / n as f64 + 0.3,
            colour(v)
        );
    }
    for (frac, v) in [(0.0, vmax), (0.5, vmax / 2.0), (1.0, 0.0)] {
        let _ = writeln!(
            out,
            r#"<text x="{:.1}" y="{:.1}" font-size="10">{v:.2}</text>"#,
            x0 + 18.0,
            y0 + frac * height + 4.0
        );
    }
    let _ = writeln!(
        out,
        r#"<text x="{:.1}" y="{:.1}" font-size="10" transform="rotate(90 {:.1} {:.1})">{}</text>"#,
        x0 + 46.0,
        y0,
        x0 + 46.0,
        y0,
        esc(label)
    );
}

/// All learned tables of `model`: one row of panels per class (curvature, orientation), each
/// feature type with its own colour scale from 0 to its largest probability.
pub fn model_heatmaps_svg(model: &Model) -> String {
    let curv_labels: Vec<&str> = CurvatureFeature::ALL.iter().map(|c| c.label()).collect();
    let orient_labels: Vec<&str> = HandOrientation::ALL.iter().map(|c| c.label()).collect();
    let cmax = model.curvature.iter().flatten().flatten().copied().fold(0.0, f64::max);
    let omax = model.orientation.iter().flatten().flatten().copied().fold(0.0, f64::max);
    let parts = model.parts() as f64;
    let row_h = 28.0 + 9.0 * 22.0 + 50.0;
    let curv_w = 78.0 + parts * 34.0;
    let width = curv_w + 70.0 + 78.0 + parts * 34.0 + 80.0;
    let height = 40.0 + row_h * model.classes.len() as f64 + 10.0;
    let mut out = svg_start(width, height);
    let _ = writeln!(
        out,
        r#"<text x="10" y="22" font-size="15" font-weight="bold">Learned tables P(C | G, part) and P(O | G, part), alpha = {}</text>"#,
        model.train.alpha
    );
    for (g, class) in model.classes.iter().enumerate() {
        let y0 = 34.0 + g as f64 * row_h;
        let cvals: Vec<Vec<f64>> = model.curvature[g].iter().map(|t| t.to_vec()).collect();
        let ovals: Vec<Vec<f64>> = model.orientation[g].iter().map(|t| t.to_vec()).collect();
        let title = format!("{class}: curvature");
        let (w, _) = heatmap_panel(&mut out, (10.0, y0), &title, &curv_labels, &cvals, cmax);
        colour_bar(&mut out, (10.0 + w + 8.0, y0 + 28.0), 9.0 * 22.0, cmax, "P(C | G, part)");
        let title = format!("{class}: orientation");
        let ox = 10.0 + w + 70.0;
        let (w2, _) = heatmap_panel(&mut out, (ox, y0), &title, &orient_labels, &ovals, omax);
        colour_bar(&mut out, (ox + w2 + 8.0, y0 + 28.0), 2.0 * 22.0, omax, "P(O | G, part)");
    }
    out.push_str("</svg>\n");
    out
}

/// Top view (forward vs left) and side view (forward vs up) of a reach's normalised path; points
/// coloured by part, the first point of each part circled and numbered, start and object marked.
pub fn trajectory_svg(f: &TrajectoryFeatures, title: &str) -> String {
    let (pw, ph, margin) = (420.0, 260.0, 45.0);
    let width = 2.0 * (pw + margin) + margin;
    let height = ph + 2.0 * margin + 40.0;
    let mut out = svg_start(width, height);
    let _ = writeln!(
        out,
        r#"<text x="10" y="20" font-size="14" font-weight="bold">{} (d0 = {:.3} m, normalised units)</text>"#,
        esc(title),
        f.frame.d0_m
    );
    let lateral: Vec<f64> = f.path.iter().map(|p| p.q[1]).collect();
    let vertical: Vec<f64> = f.path.iter().map(|p| p.q[2]).collect();
    for (panel, (name, ys, ylabel)) in
        [("top view", &lateral, "left →"), ("side view", &vertical, "up →")].into_iter().enumerate()
    {
        let origin = (margin + panel as f64 * (pw + margin), margin);
        view_panel(&mut out, f, ys, (name, ylabel), origin, (pw, ph));
    }
    let _ = writeln!(
        out,
        r#"<text x="{margin}" y="{:.1}" font-size="11">colours and numbers: parts of the movement by progress 1 - d/d0; final progress {:.2}</text>"#,
        height - 8.0,
        f.final_progress
    );
    out.push_str("</svg>\n");
    out
}

/// One view of [`trajectory_svg`]: the path forward against `ys`, at `origin`, `size` wide and high.
fn view_panel(
    out: &mut String,
    f: &TrajectoryFeatures,
    ys: &[f64],
    (name, ylabel): (&str, &str),
    (x0, y0): (f64, f64),
    (pw, ph): (f64, f64),
) {
    let ymin = ys.iter().copied().fold(-0.1, f64::min) - 0.05;
    let ymax = ys.iter().copied().fold(0.1, f64::max) + 0.05;
    let xmin = f.path.iter().map(|p| p.q[0]).fold(-0.05, f64::min) - 0.02;
    let xmax = f.path.iter().map(|p| p.q[0]).fold(1.05, f64::max) + 0.02;
    let sx = |x: f64| x0 + (x - xmin) / (xmax - xmin) * pw;
    let sy = |y: f64| y0 + ph - (y - ymin) / (ymax - ymin) * ph;
    let _ = writeln!(
        out,
        r##"<rect x="{x0:.1}" y="{y0:.1}" width="{pw}" height="{ph}" fill="none" stroke="#888"/>"##
    );
    let _ = writeln!(out, r#"<text x="{:.1}" y="{:.1}" font-size="12">{name}</text>"#, x0 + 4.0, y0 - 6.0);
    let _ = writeln!(
        out,
        r##"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="#bbb" stroke-dasharray="4 3"/>"##,
        sx(0.0),
        sy(0.0),
        sx(1.0),
        sy(0.0)
    );
    for w in 0..f.path.len().saturating_sub(1) {
        let (a, b) = (&f.path[w], &f.path[w + 1]);
        let _ = writeln!(
            out,
            r#"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="{}" stroke-width="2.2"/>"#,
            sx(a.q[0]),
            sy(ys[w]),
            sx(b.q[0]),
            sy(ys[w + 1]),
            PALETTE[b.part % PALETTE.len()]
        );
    }
    let mut last_part = usize::MAX;
    for (i, p) in f.path.iter().enumerate().skip(1) {
        if p.part != last_part {
            last_part = p.part;
            let (cx, cy) = (sx(f.path[i - 1].q[0]), sy(ys[i - 1]));
            let _ = writeln!(
                out,
                r#"<circle cx="{cx:.1}" cy="{cy:.1}" r="4" fill="white" stroke="{}" stroke-width="1.5"/>"#,
                PALETTE[p.part % PALETTE.len()]
            );
            let _ = writeln!(
                out,
                r#"<text x="{:.1}" y="{:.1}" font-size="10" fill="{}">{}</text>"#,
                cx + 4.0,
                cy - 6.0,
                PALETTE[p.part % PALETTE.len()],
                p.part + 1
            );
        }
    }
    let _ = writeln!(
        out,
        r#"<circle cx="{:.1}" cy="{:.1}" r="5" fill="black"/><text x="{:.1}" y="{:.1}" font-size="10">start</text>"#,
        sx(0.0),
        sy(0.0),
        sx(0.0) + 6.0,
        sy(0.0) + 14.0
    );
    let _ = writeln!(
        out,
        r##"<rect x="{:.1}" y="{:.1}" width="10" height="10" fill="#c00"/><text x="{:.1}" y="{:.1}" font-size="10">object</text>"##,
        sx(1.0) - 5.0,
        sy(0.0) - 5.0,
        sx(1.0) - 20.0,
        sy(0.0) + 18.0
    );
    for (v, anchor) in [(xmin, "start"), (xmax, "end")] {
        let _ = writeln!(
            out,
            r#"<text x="{:.1}" y="{:.1}" font-size="10" text-anchor="{anchor}">{v:.2}</text>"#,
            sx(v),
            y0 + ph + 14.0
        );
    }
    for v in [ymin, ymax] {
        let _ = writeln!(
            out,
            r#"<text x="{:.1}" y="{:.1}" font-size="10" text-anchor="end">{v:.2}</text>"#,
            x0 - 3.0,
            sy(v) + 4.0
        );
    }
    let _ = writeln!(
        out,
        r#"<text x="{:.1}" y="{:.1}" font-size="11" text-anchor="middle">forward (towards the object) →</text>"#,
        x0 + pw / 2.0,
        y0 + ph + 28.0
    );
    let _ = writeln!(
        out,
        r#"<text x="{:.1}" y="{:.1}" font-size="11" text-anchor="middle" transform="rotate(-90 {:.1} {:.1})">{ylabel}</text>"#,
        x0 - 30.0,
        y0 + ph / 2.0,
        x0 - 30.0,
        y0 + ph / 2.0
    );
}

/// Posterior of each class after each part (part 0 = prior) with the decision threshold.
pub fn posterior_svg(c: &Classification, threshold: f64, title: &str) -> String {
    let (w, h, l, t) = (480.0, 240.0, 55.0, 40.0);
    let n = c.posteriors.len();
    let sx = |k: usize| l + k as f64 / n.max(1) as f64 * w;
    let sy = |p: f64| t + h - p.clamp(0.0, 1.0) * h;
    let mut out = svg_start(l + w + 130.0, t + h + 55.0);
    let _ = writeln!(out, r#"<text x="10" y="22" font-size="14" font-weight="bold">{}</text>"#, esc(title));
    let _ = writeln!(out, r##"<rect x="{l}" y="{t}" width="{w}" height="{h}" fill="none" stroke="#888"/>"##);
    for p in [0.0, 0.25, 0.5, 0.75, 1.0] {
        let _ = writeln!(
            out,
            r##"<line x1="{l}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="#eee"/><text x="{:.1}" y="{:.1}" font-size="10" text-anchor="end">{:.0}%</text>"##,
            sy(p),
            l + w,
            sy(p),
            l - 4.0,
            sy(p) + 4.0,
            p * 100.0
        );
    }
    let _ = writeln!(
        out,
        r##"<line x1="{l}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="#c00" stroke-dasharray="5 3"/><text x="{:.1}" y="{:.1}" font-size="10" fill="#c00">threshold {:.0}%</text>"##,
        sy(threshold),
        l + w,
        sy(threshold),
        l + w + 6.0,
        sy(threshold) + 4.0,
        threshold * 100.0
    );
    for k in 0..=n {
        let label = if k == 0 { "prior".to_string() } else { k.to_string() };
        let _ = writeln!(
            out,
            r#"<text x="{:.1}" y="{:.1}" font-size="10" text-anchor="middle">{label}</text>"#,
            sx(k),
            t + h + 14.0
        );
    }
    let _ = writeln!(
        out,
        r#"<text x="{:.1}" y="{:.1}" font-size="11" text-anchor="middle">after part</text>"#,
        l + w / 2.0,
        t + h + 30.0
    );
    for (g, class) in c.classes.iter().enumerate() {
        let colour = PALETTE[g % PALETTE.len()];
        let mut pts = format!("{:.1},{:.1}", sx(0), sy(c.prior.get(g).copied().unwrap_or(0.0)));
        for (k, p) in c.posteriors.iter().enumerate() {
            let _ = write!(pts, " {:.1},{:.1}", sx(k + 1), sy(p.get(g).copied().unwrap_or(0.0)));
        }
        let _ = writeln!(out, r#"<polyline points="{pts}" fill="none" stroke="{colour}" stroke-width="2"/>"#);
        for (k, p) in c.posteriors.iter().enumerate() {
            let _ = writeln!(
                out,
                r#"<circle cx="{:.1}" cy="{:.1}" r="3" fill="{colour}"/>"#,
                sx(k + 1),
                sy(p.get(g).copied().unwrap_or(0.0))
            );
        }
        let _ = writeln!(
            out,
            r#"<text x="{:.1}" y="{:.1}" font-size="11" fill="{colour}">{}</text>"#,
            l + w + 6.0,
            t + 14.0 + 16.0 * g as f64,
            esc(class)
        );
    }
    let verdict = match &c.decision {
        Some(d) => format!("decision: {} after part {} ({:.0}%)", d.label, d.part, 100.0 * d.probability),
        None => format!("no decision; final argmax {}", c.final_label),
    };
    let flag = if c.orientation_used { "" } else { " — curvature only" };
    let _ = writeln!(
        out,
        r#"<text x="{l}" y="{:.1}" font-size="11">{}{}</text>"#,
        t + h + 48.0,
        esc(&verdict),
        flag
    );
    if let Some(d) = &c.decision {
        let _ = writeln!(
            out,
            r#"<circle cx="{:.1}" cy="{:.1}" r="7" fill="none" stroke="black" stroke-width="1.5"/>"#,
            sx(d.part),
            sy(d.probability)
        );
    }
    out.push_str("</svg>\n");
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trajectory::features::PartCounts;
    use crate::trajectory::model::{classify, train, ClassifyParams, TrainParams};
    use crate::trajectory::normalize::Frame;
    use crate::trajectory::FeatureParams;

    #[test]
    fn svgs_are_well_formed_enough() {
        let mut parts = vec![PartCounts::default(); 8];
        parts[0].curvature[0] = 3;
        parts[0].orientation[0] = 3;
        let f = TrajectoryFeatures {
            parts,
            orientation_available: true,
            frame: Frame::new([0.0; 3], [0.3, 0.0, 0.0], 0.01).expect("frame"),
            path: Vec::new(),
            final_progress: 0.2,
            samples: 3,
            outliers: 0,
        };
        let m =
            train(&[("a<b", &f), ("c", &f)], &FeatureParams::default(), &TrainParams::default()).expect("m");
        let svg = model_heatmaps_svg(&m);
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
        assert!(svg.contains("a&lt;b") && svg.contains("part of the movement") && svg.contains("up-left"));
        let c = classify(&m, &f, &ClassifyParams::default()).expect("c");
        let p = posterior_svg(&c, 0.7, "t");
        assert!(p.contains("polyline") && p.contains("threshold 70%"));
        let t = trajectory_svg(&f, "empty path");
        assert!(t.contains("top view") && t.contains("side view"));
        assert_eq!(colour(0.0), "#440154");
        assert_eq!(colour(1.0), "#fde725");
    }
}
