//! Hand-posture recognition: pure, deterministic algorithms (no I/O).
//!
//! * [`skin`] — skin segmentation (chromaticity Gaussians with MAP decision, 2-D histogram model
//!   for comparison), dilation, largest region, crop;
//! * [`segment`] — colour frame → hand region by the stored [`segment::Segmentation`] method
//!   (baseline, or per-frame wall and skin models, optionally with the forearm cut);
//! * [`orientation`] — PCA orientation of a region and its 18° bin;
//! * [`contour`], [`idsc`] — contour sampling and the inner-distance shape context, matching the
//!   authors' released code number by number;
//! * [`matching`] — χ² + DP matching over start points (and mirror), retrieval scores;
//! * [`svm`] — RBF C-SVC trained by SMO, one-against-all, softmax probabilities;
//! * [`features`] — fixed-length, start-point-invariant vectors from IDSC (bag of codewords,
//!   canonical-start arcs);
//! * [`classify`] — one SVM per orientation bin and the frame / silhouette pipelines;
//! * [`eval`] — evaluation functions returning serialisable reports;
//! * [`draw`] — an RGB overlay showing why a frame was classified as it was;
//! * [`shapes`] — drawn silhouettes (polar shapes, schematic hands) as test inputs.
//! * [`scene`] — a recorded session's background with the hand left out, and the hand region
//!   it gives (the emulated sessions' open/closed evaluation);
//! * [`packed`] — the model's large number arrays as little-endian bytes in binary formats.
//!
//! Images are plain data ([`image::RgbPixels`], [`image::Mask`]); models are serde-serialisable.

pub mod classify;
pub mod contour;
pub mod draw;
pub mod eval;
pub mod features;
pub mod idsc;
pub mod image;
pub mod matching;
pub mod orientation;
pub mod packed;
pub mod rng;
pub mod scene;
pub mod segment;
pub mod shapes;
pub mod skin;
pub mod svm;

pub use classify::{PostureModel, PostureParams, Prediction};
pub use idsc::{IdscDescriptor, IdscParams};
pub use image::{Mask, RgbPixels};
pub use matching::{MatchParams, MatchResult};

/// Errors of the posture algorithms.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PostureError {
    #[error("image {width}x{height} with {channels} channel(s) has {len} values")]
    BadDimensions { width: usize, height: usize, len: usize, channels: usize },
    #[error("the mask has no foreground")]
    EmptyMask,
    #[error("the region has {pixels} pixel(s), fewer than the {min} needed")]
    TooSmall { pixels: usize, min: usize },
    #[error("no skin pixel found")]
    NoSkin,
    /// What locates the hand (the tracker through a calibration) puts it out of the frame.
    #[error("no hand in view: {0}")]
    NotInView(String),
    #[error("every pixel is skin: no hand region can be separated")]
    AllSkin,
    #[error("invalid parameter: {0}")]
    InvalidParam(String),
    #[error("training failed: {0}")]
    Training(String),
    #[error("feature length {got} does not match the model's {expected}")]
    FeatureLength { expected: usize, got: usize },
}
