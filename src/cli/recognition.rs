//! The recognition commands: `train`, `eval`, `recognize`, `import`, `models`.
//! Each domain (trajectory, posture) lives in its own module; this file only routes.

use clap::Subcommand;

use super::{hand_state, posture, trajectory, Output};
use crate::catalog::Catalog;
use crate::paths::{format_utc, DataDir};

#[derive(Debug, Subcommand)]
pub enum TrainCommand {
    /// Reach-to-grasp tables from labelled tracker sessions.
    Trajectory(trajectory::TrainArgs),
    /// Hand-posture SVMs from an image folder (one sub-folder per class).
    Posture(posture::TrainArgs),
    /// The Gaussian skin-colour model from labelled pixels or masks.
    Skin(posture::SkinTrainArgs),
    /// An open/closed hand model from emulated sessions, labelled by their hand truth.
    HandState(hand_state::TrainArgs),
}

#[derive(Debug, Subcommand)]
pub enum EvalCommand {
    /// Leave-one-subject-out evaluation of the trajectory recogniser (and a DTW baseline).
    Trajectory(trajectory::EvalArgs),
    /// Accuracy and confusion of a posture model on an image folder.
    Posture(posture::EvalArgs),
    /// Accuracy, TPR and FPR of the skin model on labelled pixels.
    Skin(posture::SkinEvalArgs),
    /// IDSC shape retrieval: bullseye and the top-1..10 row.
    Idsc(posture::IdscEvalArgs),
    /// IDSC keypoint detection on rendered body silhouettes.
    Keypoints(posture::KeypointsEvalArgs),
    /// Open/closed hand on an emulated session against its truth, the baseline and the glove.
    HandState(hand_state::EvalArgs),
}

#[derive(Debug, Subcommand)]
pub enum RecognizeCommand {
    /// Reach-to-grasp class per reach of archived sessions.
    Trajectory(trajectory::RecognizeArgs),
    /// Hand posture per camera frame of an archived session.
    Posture(posture::RecognizeArgs),
}

#[derive(Debug, Subcommand)]
pub enum ImportCommand {
    /// A trajectory CSV (t_s, <role>_x/_y/_z ...) as an archived session.
    Trajectory(trajectory::ImportArgs),
}

#[derive(Debug, Subcommand)]
pub enum ModelsCommand {
    /// Stored models, newest first.
    List {
        #[arg(long)]
        kind: Option<String>,
    },
    /// One model as JSON (export).
    Show { id: i64 },
}

pub fn train(cmd: &TrainCommand, data: &DataDir, out: &Output) -> anyhow::Result<()> {
    match cmd {
        TrainCommand::Trajectory(a) => trajectory::train(a, data, out),
        TrainCommand::Posture(a) => posture::train(a, data, out),
        TrainCommand::Skin(a) => posture::train_skin(a, data, out),
        TrainCommand::HandState(a) => hand_state::train(a, data, out),
    }
}

pub fn eval(cmd: &EvalCommand, data: &DataDir, out: &Output) -> anyhow::Result<()> {
    match cmd {
        EvalCommand::Trajectory(a) => trajectory::eval(a, data, out),
        EvalCommand::Posture(a) => posture::eval(a, data, out),
        EvalCommand::Skin(a) => posture::eval_skin(a, data, out),
        EvalCommand::Idsc(a) => posture::eval_idsc(a, data, out),
        EvalCommand::Keypoints(a) => posture::eval_keypoints(a, data, out),
        EvalCommand::HandState(a) => hand_state::eval(a, data, out),
    }
}

pub fn recognize(cmd: &RecognizeCommand, data: &DataDir, out: &Output) -> anyhow::Result<()> {
    match cmd {
        RecognizeCommand::Trajectory(a) => trajectory::recognize(a, data, out),
        RecognizeCommand::Posture(a) => posture::recognize(a, data, out),
    }
}

pub fn import(cmd: &ImportCommand, data: &DataDir, out: &Output) -> anyhow::Result<()> {
    match cmd {
        ImportCommand::Trajectory(a) => trajectory::import(a, data, out),
    }
}

pub fn models(cmd: &ModelsCommand, data: &DataDir, out: &Output) -> anyhow::Result<()> {
    let catalog = Catalog::open(&data.catalog())?;
    match cmd {
        ModelsCommand::List { kind } => {
            let list = catalog.list_models(kind.as_deref())?;
            out.emit(&list, || {
                if list.is_empty() {
                    return "no models\n".into();
                }
                let mut s = format!(
                    "{:>5}  {:<11} {:<24} {:<24} {:>10}  {}\n",
                    "id", "kind", "name", "created (UTC)", "size", "stored"
                );
                for m in &list {
                    s.push_str(&format!(
                        "{:>5}  {:<11} {:<24} {:<24} {:>10}  {}\n",
                        m.id,
                        m.kind,
                        m.name,
                        format_utc(m.created_ns),
                        super::format_bytes(m.bytes),
                        m.file.as_deref().unwrap_or("catalog row")
                    ));
                }
                s
            })
        }
        ModelsCommand::Show { id } => {
            let m = catalog.model(*id)?;
            out.emit(&m, || serde_json::to_string_pretty(&m).map(|t| t + "\n").unwrap_or_default())
        }
    }
}
