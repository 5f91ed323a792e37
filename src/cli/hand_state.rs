//! `graspdb train hand-state` and `graspdb eval hand-state`: open or closed hand on the box's
//! own sessions, against the emulated cameras' hand truth (see
//! [`crate::workflows::posture::hand_state`]).

use std::path::PathBuf;

use clap::Args;

use super::errors::workflow_error;
use super::Output;
use crate::catalog::Catalog;
use crate::paths::DataDir;
use crate::workflows::posture::hand_state::{
    self, EvalOptions, HandStateOptions, Score, Scores, GLOVE_THRESHOLD,
};

#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Sessions to learn from (emulated cameras: their hand truth labels the frames); repeatable.
    #[arg(long = "session", required = true)]
    pub sessions: Vec<String>,
    /// Model name in the catalog.
    #[arg(long, default_value = "hand-state")]
    pub name: String,
    /// Every N-th frame of each camera.
    #[arg(long, default_value_t = 3)]
    pub every: usize,
    /// Camera devices or image topics (e.g. /camera_left); default: every camera with truth.
    #[arg(long = "camera")]
    pub cameras: Vec<String>,
    /// The background leaves out each sampled frame's hand box grown by this share of its
    /// side (default: 0.25 around the truth's box, 0 around the tracker's padded one).
    #[arg(long)]
    pub keep_out_margin: Option<f64>,
}

#[derive(Debug, Args)]
pub struct EvalArgs {
    /// The session to score (a different one from the training sessions).
    #[arg(long)]
    pub session: String,
    /// A model from `train hand-state`.
    #[arg(long)]
    pub model: i64,
    /// Every N-th frame of each camera.
    #[arg(long, default_value_t = 1)]
    pub every: usize,
    /// Camera devices or image topics; default: every camera with truth.
    #[arg(long = "camera")]
    pub cameras: Vec<String>,
    /// The background leaves out each sampled frame's hand box grown by this share of its
    /// side (default: 0.25 around the truth's box, 0 around the tracker's padded one).
    #[arg(long)]
    pub keep_out_margin: Option<f64>,
    /// The glove says closed when its mean flexure is above this.
    #[arg(long, default_value_t = GLOVE_THRESHOLD)]
    pub glove_threshold: f64,
    /// SVG of the class over time (first camera) against the truth, the baseline and the glove.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// One PNG per scored frame: hand region, guide box, truth and prediction.
    #[arg(long)]
    pub overlay_dir: Option<PathBuf>,
}

fn options(every: usize, cameras: &[String], keep_out_margin: Option<f64>) -> HandStateOptions {
    HandStateOptions { every, cameras: cameras.to_vec(), keep_out_margin, ..HandStateOptions::default() }
}

pub fn train(a: &TrainArgs, data: &DataDir, out: &Output) -> anyhow::Result<()> {
    let catalog = Catalog::open(&data.catalog())?;
    let opts = options(a.every, &a.cameras, a.keep_out_margin);
    let t = hand_state::train(data, &catalog, &a.sessions, &a.name, hand_state::default_params(), &opts)
        .map_err(workflow_error)?;
    out.emit(&t, || {
        let mut s = format!("model {} ({}, kind posture, classes open/closed)\n", t.model_id, t.name);
        for x in &t.sessions {
            s.push_str(&format!(
                "  session {}: {} samples of {} frames in view; hand located by {}\n",
                x.session, x.samples, x.frames_in_view, x.guide
            ));
        }
        let counts: Vec<String> = t.samples.iter().map(|(c, n)| format!("{c} {n}")).collect();
        s.push_str(&format!(
            "  samples: {}; segmentation failed on {} frames; {} samples used after de-duplication\n",
            counts.join(", "),
            t.failed_segmentations,
            t.summary.used_samples
        ));
        s
    })
}

fn score_line(name: &str, s: &Score) -> String {
    format!(
        "  {name:<12} {:6.2} %  ({} of {}, {} without a class)\n",
        100.0 * s.accuracy,
        s.correct,
        s.frames,
        s.failed
    )
}

fn scores_text(title: &str, s: &Scores) -> String {
    let mut t = format!("{title}\n");
    t.push_str(&score_line("all", &s.all));
    t.push_str(&score_line("top", &s.top));
    t.push_str(&score_line("side", &s.side));
    for (camera, c) in &s.per_camera {
        t.push_str(&score_line(camera, c));
    }
    let c = s.confusion;
    t.push_str(&format!(
        "  confusion (truth x predicted): open {} / {}, closed {} / {}\n",
        c[0][0], c[0][1], c[1][0], c[1][1]
    ));
    t
}

pub fn eval(a: &EvalArgs, data: &DataDir, out: &Output) -> anyhow::Result<()> {
    let catalog = Catalog::open(&data.catalog())?;
    let opts = options(a.every, &a.cameras, a.keep_out_margin);
    let eval = EvalOptions {
        glove_threshold: a.glove_threshold,
        plot: a.plot.clone(),
        overlay_dir: a.overlay_dir.clone(),
    };
    let r =
        hand_state::evaluate(data, &catalog, &a.session, a.model, &opts, &eval).map_err(workflow_error)?;
    out.emit(&r, || {
        let mut s = format!(
            "session {}, model {}: {} frames with the hand in view (every {}), {} without; hand located by {}\n",
            r.session, r.model, r.frames_in_view, r.every, r.frames_out_of_view, r.guide
        );
        s.push_str(&scores_text("open/closed vs truth, session background + guided region:", &r.scene));
        s.push_str(&scores_text("baseline, skin only (largest region of the frame), same model:", &r.baseline));
        s.push_str(&format!(
            "glove (closed above mean flexure {}): predicted class agrees on {:.2} %, the truth on {:.2} % of {} frames\n",
            r.glove.threshold,
            100.0 * r.glove.predicted,
            100.0 * r.glove.truth,
            r.glove.frames
        ));
        if let Some(p) = &r.plot {
            s.push_str(&format!("plot: {p}\n"));
        }
        if r.overlays > 0 {
            s.push_str(&format!("{} overlays written\n", r.overlays));
        }
        s
    })
}
