//! `graspdb train|eval|recognize|import trajectory`: the reach-to-grasp recogniser on archived
//! sessions (the algorithms live in `recognition::trajectory`, the reading in `archive`).

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::{bail, Context};
use clap::Args;
use serde_json::json;

use super::errors::workflow_error;
use super::Output;
use crate::archive::import::{import_trajectory_csv, ImportRequest};
use crate::catalog::{Catalog, Session};
use crate::paths::DataDir;
use crate::recognition::trajectory::features::{CurvatureFeature, HandOrientation};
use crate::recognition::trajectory::svg::colour;
use crate::recognition::trajectory::{ClassifyParams, LosoReport, Model};
use crate::workflows::trajectory::cohort::CohortParams;

use crate::workflows::trajectory::training;
use crate::workflows::trajectory::{load_model, recognize_session};

#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Scenario whose sessions are used (and to which `--attach` attaches the model).
    #[arg(long)]
    pub scenario: Option<String>,
    /// Session label holding the class (e.g. `grasp` for grasp=top / grasp=side).
    #[arg(long, default_value = "grasp")]
    pub label_key: String,
    /// Train on these sessions only (repeatable); default: the scenario's complete or
    /// interrupted sessions that carry the label.
    #[arg(long = "session")]
    pub sessions: Vec<String>,
    /// Attach the model to the scenario: its recordings then publish the live posterior.
    #[arg(long)]
    pub attach: bool,
    /// Where the SVG heatmaps go (default `<data>/models/<id>/`).
    #[arg(long)]
    pub svg_dir: Option<PathBuf>,
    /// Model name (default `trajectory-<scenario>`).
    #[arg(long)]
    pub name: Option<String>,
}

#[derive(Debug, Args)]
pub struct EvalArgs {
    /// Cohort: subjects.
    #[arg(long, default_value_t = 10)]
    pub subjects: usize,
    /// Cohort: trials per subject and class.
    #[arg(long, default_value_t = 20)]
    pub trials: usize,
    /// Cohort: between-subject spread (1 = the motion model's own variability).
    #[arg(long, default_value_t = 2.0)]
    pub spread: f64,
    /// Cohort seed.
    #[arg(long, default_value_t = 2024)]
    pub seed: u64,
    /// Evaluate on this scenario's archived sessions instead of a generated cohort.
    #[arg(long)]
    pub scenario: Option<String>,
    /// Session label holding the class (with `--scenario`).
    #[arg(long, default_value = "grasp")]
    pub label_key: String,
    /// Decision threshold.
    #[arg(long, default_value_t = 0.7)]
    pub threshold: f64,
    /// Write the posterior table trial and the tables of a model trained on everything as SVG.
    #[arg(long)]
    pub svg_dir: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct RecognizeArgs {
    /// Sessions to recognise.
    #[arg(required = true)]
    pub sessions: Vec<String>,
    /// Trajectory model id.
    #[arg(long)]
    pub model: i64,
    /// Posterior needed for a decision.
    #[arg(long, default_value_t = 0.7)]
    pub threshold: f64,
}

#[derive(Debug, Args)]
pub struct ImportArgs {
    /// The CSV: header `t_s,<role>_x,<role>_y,<role>_z,...` (metres, seconds).
    pub file: PathBuf,
    #[arg(long)]
    pub scenario: String,
    #[arg(long)]
    pub subject: String,
    /// A session label, KEY=VALUE; repeatable (e.g. grasp=top), as for `record --label`.
    #[arg(long = "label", value_parser = parse_label)]
    pub labels: Vec<(String, String)>,
    /// Fixed object position x,y,z (metres) when the CSV has no object columns.
    #[arg(long, value_parser = parse_point)]
    pub object: Option<[f64; 3]>,
}

fn parse_label(s: &str) -> Result<(String, String), String> {
    crate::labels::parse_pair(s).map_err(|e| e.to_string())
}

fn parse_point(s: &str) -> Result<[f64; 3], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>().map_err(|_| format!("{x:?} is not a number")))
        .collect::<Result<_, _>>()?;
    match v.as_slice() {
        [x, y, z] if v.iter().all(|c| c.is_finite()) => Ok([*x, *y, *z]),
        _ => Err(format!("{s:?}: expected three finite numbers x,y,z (metres)")),
    }
}

fn training_sessions(catalog: &Catalog, args: &TrainArgs) -> anyhow::Result<Vec<Session>> {
    if !args.sessions.is_empty() {
        return args.sessions.iter().map(|id| Ok(catalog.session(id)?)).collect();
    }
    let Some(scenario) = &args.scenario else {
        bail!("give --scenario S (its labelled sessions are used) or --session ID...");
    };
    training::labelled_sessions(catalog, scenario, &args.label_key).map_err(workflow_error)
}

pub fn train(args: &TrainArgs, data: &DataDir, out: &Output) -> anyhow::Result<()> {
    let catalog = Catalog::open(&data.catalog())?;
    if args.attach && args.scenario.is_none() {
        bail!("--attach needs --scenario");
    }
    let sessions = training_sessions(&catalog, args)?;
    if sessions.is_empty() {
        bail!(
            "no session to train on: scenario {:?} has no complete or interrupted session labelled {}=...",
            args.scenario.as_deref().unwrap_or(""),
            args.label_key
        );
    }
    let trained = training::train_on_sessions(data, &sessions, &args.label_key, args.scenario.as_deref())
        .map_err(workflow_error)?;
    let name = args
        .name
        .clone()
        .unwrap_or_else(|| format!("trajectory-{}", args.scenario.as_deref().unwrap_or("sessions")));
    let attach_to = if args.attach { args.scenario.as_deref() } else { None };
    let id = training::save_trajectory_model(&catalog, &name, &trained, attach_to).map_err(workflow_error)?;
    let (model, per_class, skipped) = (&trained.model, &trained.reaches_per_class, &trained.skipped);
    let dir = args.svg_dir.clone().unwrap_or_else(|| data.root().join("models").join(id.to_string()));
    let files = write_model_svgs(model, &dir)?;
    out.emit(&json!({"model": id, "name": name, "reaches_per_class": per_class, "attached": args.attach, "svg": files}), || {
        let mut t = format!("model {id} ({name}): {} sessions, reaches per class:", trained.sessions_used);
        for (c, n) in per_class {
            let _ = write!(t, " {c}={n}");
        }
        t.push('\n');
        if args.attach {
            let _ = writeln!(t, "attached to scenario {}", args.scenario.as_deref().unwrap_or(""));
        }
        let _ = writeln!(t, "heatmaps in {}", dir.display());
        for s in skipped {
            let _ = writeln!(t, "skipped: {s}");
        }
        t
    })
}

/// One heatmap (rows: feature values, columns: parts).
fn heatmap_svg(title: &str, rows: &[&str], values: &[Vec<f64>]) -> String {
    let parts = values.len();
    let vmax = values.iter().flatten().copied().fold(1e-12, f64::max);
    let (left, top, cw, ch) = (80.0, 40.0, 36.0, 22.0);
    let width = left + parts as f64 * cw + 20.0;
    let height = top + rows.len() as f64 * ch + 40.0;
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{width:.0}\" height=\"{height:.0}\" font-family=\"sans-serif\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n<text x=\"10\" y=\"22\" font-size=\"14\" font-weight=\"bold\">{}</text>\n",
        title.replace('&', "&amp;").replace('<', "&lt;")
    );
    for (r, label) in rows.iter().enumerate() {
        let y = top + r as f64 * ch;
        let _ = writeln!(
            s,
            "<text x=\"{:.0}\" y=\"{:.1}\" font-size=\"11\" text-anchor=\"end\">{label}</text>",
            left - 6.0,
            y + 15.0
        );
        for (k, col) in values.iter().enumerate() {
            let v = col.get(r).copied().unwrap_or(0.0);
            let x = left + k as f64 * cw;
            let _ = writeln!(
                s,
                "<rect x=\"{x:.1}\" y=\"{y:.1}\" width=\"{cw}\" height=\"{ch}\" fill=\"{}\"><title>{v:.3}</title></rect>",
                colour(v / vmax)
            );
        }
    }
    for k in 0..parts {
        let _ = writeln!(
            s,
            "<text x=\"{:.1}\" y=\"{:.1}\" font-size=\"11\" text-anchor=\"middle\">{}</text>",
            left + (k as f64 + 0.5) * cw,
            top + rows.len() as f64 * ch + 16.0,
            k + 1
        );
    }
    let _ = writeln!(
        s,
        "<text x=\"{left}\" y=\"{:.1}\" font-size=\"11\">part (max {vmax:.3})</text>\n</svg>",
        height - 6.0
    );
    s
}

/// Writes `<class>_curvature.svg`, `<class>_orientation.svg` per class and `tables.svg` (all).
fn write_model_svgs(model: &Model, dir: &std::path::Path) -> anyhow::Result<Vec<String>> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let curv: Vec<&str> = CurvatureFeature::ALL.iter().map(|c| c.label()).collect();
    let orient: Vec<&str> = HandOrientation::ALL.iter().map(|c| c.label()).collect();
    let mut files = Vec::new();
    let safe = |c: &str| {
        c.chars().map(|ch| if ch.is_ascii_alphanumeric() || ch == '-' { ch } else { '_' }).collect::<String>()
    };
    for (g, class) in model.classes.iter().enumerate() {
        let (Some(ct), Some(ot)) = (model.curvature.get(g), model.orientation.get(g)) else { continue };
        let c: Vec<Vec<f64>> = ct.iter().map(|t| t.to_vec()).collect();
        let o: Vec<Vec<f64>> = ot.iter().map(|t| t.to_vec()).collect();
        for (feature, rows, vals) in [("curvature", &curv, &c), ("orientation", &orient, &o)] {
            let path = dir.join(format!("{}_{feature}.svg", safe(class)));
            let title =
                format!("{class}: P({} | {class}, part)", if feature == "curvature" { "C" } else { "O" });
            std::fs::write(&path, heatmap_svg(&title, rows, vals))
                .with_context(|| format!("writing {}", path.display()))?;
            files.push(path.display().to_string());
        }
    }
    let path = dir.join("tables.svg");
    std::fs::write(&path, crate::recognition::trajectory::svg::model_heatmaps_svg(model))
        .with_context(|| format!("writing {}", path.display()))?;
    files.push(path.display().to_string());
    Ok(files)
}

pub fn recognize(args: &RecognizeArgs, data: &DataDir, out: &Output) -> anyhow::Result<()> {
    if !(args.threshold.is_finite() && args.threshold > 0.0 && args.threshold <= 1.0) {
        bail!("--threshold must be in (0, 1]");
    }
    let catalog = Catalog::open(&data.catalog())?;
    let model = load_model(&catalog, args.model).map_err(workflow_error)?;
    let params = ClassifyParams { decision_threshold: args.threshold, ..ClassifyParams::default() };
    let mut all = Vec::new();
    for id in &args.sessions {
        all.extend(recognize_session(data, &catalog, id, &model, &params).map_err(workflow_error)?);
    }
    out.emit(&all, || {
        let mut t = String::new();
        for r in &all {
            let _ = writeln!(
                t,
                "session {} trial {} ({:.2}-{:.2} s)",
                r.session, r.trial, r.t_start_s, r.t_end_s
            );
            let _ = write!(t, "  part");
            for c in &model.classes {
                let _ = write!(t, " {c:>8}");
            }
            t.push('\n');
            for p in &r.parts {
                let _ = write!(t, "  {:>4}", p.part);
                for c in &model.classes {
                    let _ = write!(t, " {:>7.1}%", 100.0 * p.posterior.get(c).copied().unwrap_or(0.0));
                }
                t.push('\n');
            }
            match (&r.decision, r.decision_part) {
                (Some(d), Some(k)) => {
                    let _ = writeln!(t, "  decision: {d} after part {k} (final {})", r.final_class);
                }
                _ => {
                    let _ = writeln!(
                        t,
                        "  decision: none at {:.2} (final argmax {})",
                        args.threshold, r.final_class
                    );
                }
            }
        }
        if all.is_empty() {
            t.push_str("no reach detected\n");
        }
        t
    })
}

pub fn import(args: &ImportArgs, data: &DataDir, out: &Output) -> anyhow::Result<()> {
    let labels = crate::labels::collect(&args.labels)?;
    let report = import_trajectory_csv(
        data,
        &ImportRequest {
            file: &args.file,
            scenario: &args.scenario,
            subject: &args.subject,
            labels,
            object: args.object,
        },
    )?;
    out.emit(&json!({"session": report.session, "file": report.file, "samples": report.samples, "roles": report.roles, "sha256": report.sha256}), || {
        format!(
            "session {}\nfile    {}\nsamples {} ({})\nsha256  {}\n",
            report.session,
            report.file.display(),
            report.samples,
            report.roles.join(", "),
            report.sha256
        )
    })
}

fn report_summary(r: &LosoReport) -> serde_json::Value {
    let mut v = serde_json::to_value(r).unwrap_or_default();
    if let Some(o) = v.as_object_mut() {
        o.remove("outcomes");
    }
    v
}

pub fn eval(args: &EvalArgs, data: &DataDir, out: &Output) -> anyhow::Result<()> {
    let command: String = std::env::args().collect::<Vec<_>>().join(" ");
    let inputs = match &args.scenario {
        None => training::cohort_trials(&CohortParams {
            subjects: args.subjects,
            trials_per_class: args.trials,
            spread: args.spread,
            seed: args.seed,
            ..CohortParams::default()
        })
        .map_err(workflow_error)?,
        Some(sc) => {
            let catalog = Catalog::open(&data.catalog())?;
            training::scenario_trials(data, &catalog, sc, &args.label_key).map_err(workflow_error)?
        }
    };
    let training::EvalTrials { trials, source, detection } = inputs;
    let e = training::evaluate(&trials, args.threshold).map_err(workflow_error)?;
    let (bayes, dtw, table) = (&e.bayes, &e.dtw, &e.posterior_table);
    let classes = bayes.confusion.classes.clone();
    if let Some(dir) = &args.svg_dir {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        write_model_svgs(&training::train_on_trials(&trials).map_err(workflow_error)?, dir)?;
    }
    let value = json!({
        "command": command,
        "source": source,
        "detection": detection,
        "bayes": report_summary(bayes),
        "dtw": report_summary(dtw),
        "posterior_table": table,
    });
    out.emit(&value, || {
        let mut t = format!("$ {command}\n");
        let _ =
            writeln!(t, "trials {} from {} subjects; detection: {detection}", bayes.trials, bayes.subjects);
        for r in [bayes, dtw] {
            let _ = writeln!(t, "{:<18} LOSO accuracy {:.1} %", r.method, 100.0 * r.accuracy);
        }
        let _ = writeln!(t, "confusion (rows true, columns predicted; {}):", classes.join(", "));
        for (c, row) in classes.iter().zip(&bayes.confusion.counts) {
            let _ = writeln!(t, "  {c:>6} {row:?}");
        }
        if let (Some(f), Some(a)) = (bayes.decided_fraction, bayes.decision_accuracy) {
            let _ = writeln!(
                t,
                "decided at {:.2}: {:.1} % of trials, {:.1} % correct, mean part {:.2}",
                args.threshold,
                100.0 * f,
                100.0 * a,
                bayes.mean_decision_part.unwrap_or(f64::NAN)
            );
        }
        let _ = writeln!(t, "early decision: part  argmax-acc  decided  decided-acc");
        for e in &bayes.early {
            let _ = writeln!(
                t,
                "  {:>4}  {:>8.1} %  {:>5.1} %  {}",
                e.part,
                100.0 * e.accuracy_argmax,
                100.0 * e.fraction_decided,
                e.accuracy_decided.map_or("-".to_string(), |a| format!("{:.1} %", 100.0 * a))
            );
        }
        if let Some(tb) = table {
            let _ = writeln!(t, "posterior table of trial {} (label {}):", tb["trial"], tb["label"]);
            let _ = writeln!(t, "  part {}", classes.iter().map(|c| format!("{c:>8}")).collect::<String>());
            if let Some(rows) = tb["rows"].as_array() {
                for r in rows {
                    let _ = write!(t, "  {:>4}", r["part"]);
                    for c in &classes {
                        let _ = write!(t, " {:>7.1}%", r[c].as_f64().unwrap_or(f64::NAN));
                    }
                    t.push('\n');
                }
            }
        }
        t
    })
}
