//! Shape benchmarks: IDSC retrieval on a shape folder (`graspdb eval idsc`) and IDSC keypoint
//! detection on rendered body silhouettes (`graspdb eval keypoints`).

use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::public_data::images::{self, Foreground};
use crate::public_data::DatasetError;
use crate::recognition::keypoints::{self, body, Gallery, KeypointError, KeypointParams, KeypointReport};
use crate::recognition::posture::matching::{self, RetrievalReport};
use crate::recognition::posture::{idsc, IdscParams, Mask, MatchParams, PostureError};

/// Errors of the shape benchmarks.
#[derive(Debug, thiserror::Error)]
pub enum ShapeEvalError {
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    #[error("{}: need at least 2 classes, found {found}", folder.display())]
    TooFewClasses { folder: PathBuf, found: usize },
    #[error("{}: no shape", path.display())]
    NoShape {
        path: PathBuf,
        #[source]
        source: PostureError,
    },
    #[error(transparent)]
    Posture(#[from] PostureError),
    #[error(transparent)]
    Keypoints(#[from] KeypointError),
}

/// What [`idsc_retrieval`] reads and how it matches.
#[derive(Debug, Clone)]
pub struct IdscRetrievalRequest<'a> {
    /// One sub-folder per class, or flat `<class>-<n>.<ext>` / `<class>_<n>.<ext>` files.
    pub folder: &'a Path,
    /// Also match mirrored shapes.
    pub mirror: bool,
    pub threshold: u8,
    pub foreground: Foreground,
    /// Worker threads of the distance matrix (`None`: available cores).
    pub threads: Option<usize>,
}

/// Result of [`idsc_retrieval`].
#[derive(Debug, Clone)]
pub struct IdscRetrieval {
    pub classes: usize,
    /// The last rank of the top-k row (10, or fewer shapes less one).
    pub k_max: usize,
    pub threads: usize,
    pub report: RetrievalReport,
    pub descriptor_seconds: f64,
    pub matching_seconds: f64,
}

/// IDSC shape retrieval: every shape's descriptor, the distance matrix, bullseye and the
/// top-1..10 row.
pub fn idsc_retrieval(req: &IdscRetrievalRequest<'_>) -> Result<IdscRetrieval, ShapeEvalError> {
    let set = images::shape_folder(req.folder)?;
    if set.classes.len() < 2 {
        return Err(ShapeEvalError::TooFewClasses {
            folder: req.folder.to_path_buf(),
            found: set.classes.len(),
        });
    }
    let p = IdscParams::default();
    let t = Instant::now();
    let mut descs = Vec::with_capacity(set.files.len());
    for f in &set.files {
        let m = images::load_mask(f, req.threshold, req.foreground)?;
        descs.push(
            idsc::describe(&m, &p).map_err(|source| ShapeEvalError::NoShape { path: f.clone(), source })?,
        );
    }
    let descriptor_seconds = t.elapsed().as_secs_f64();
    let threads =
        req.threads.unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1));
    let mp = MatchParams { mirror: req.mirror, ..MatchParams::default() };
    let t = Instant::now();
    let d = matching::distance_matrix(&descs, &mp, threads)?;
    let matching_seconds = t.elapsed().as_secs_f64();
    let k_max = 10.min(set.files.len() - 1);
    let report = matching::retrieval_report(&d, &set.labels, k_max)?;
    Ok(IdscRetrieval {
        classes: set.classes.len(),
        k_max,
        threads,
        report,
        descriptor_seconds,
        matching_seconds,
    })
}

/// What [`keypoint_eval`] renders and how it detects.
#[derive(Debug, Clone)]
pub struct KeypointEvalRequest {
    /// Detection radius, pixels.
    pub radius: f64,
    pub seed: u64,
    /// Training (gallery) bodies, arms-down family (≥ 1).
    pub train: usize,
    /// Test bodies per family (≥ 1).
    pub test: usize,
    pub params: KeypointParams,
}

/// Result of [`keypoint_eval`]: the family the gallery was built from and one it never saw.
#[derive(Debug, Clone)]
pub struct KeypointEval {
    pub train_family: KeypointReport,
    pub held_out_family: KeypointReport,
}

/// IDSC keypoint detection: a gallery of rendered arms-down bodies, tested on new bodies of
/// the same family and of the arms-raised one.
pub fn keypoint_eval(req: &KeypointEvalRequest) -> Result<KeypointEval, ShapeEvalError> {
    let rp = body::RenderParams::default();
    let split = |v: &[body::BodySample]| -> (Vec<Mask>, Vec<_>) {
        (v.iter().map(|s| s.mask.clone()).collect(), v.iter().map(|s| s.keypoints).collect())
    };
    let train = body::generate(body::PoseFamily::ArmsDown, req.train, req.seed, &rp);
    let (tm, tt) = split(&train);
    let g = Gallery::build(&tm, &tt, req.params.clone())?;
    let family = |fam, seed| -> Result<KeypointReport, ShapeEvalError> {
        let test = body::generate(fam, req.test, seed, &rp);
        let (em, et) = split(&test);
        Ok(keypoints::evaluate(&g, &em, &et, req.radius)?)
    };
    Ok(KeypointEval {
        train_family: family(body::PoseFamily::ArmsDown, req.seed.wrapping_add(1))?,
        held_out_family: family(body::PoseFamily::ArmsRaised, req.seed.wrapping_add(2))?,
    })
}
