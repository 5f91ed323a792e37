//! The calibration procedure: correspondences in, `R`, `t` and the quality figures out.
//!
//! 1. Camera-frame points: triangulated from the left/right marker pixels (DLT, optionally refined),
//!    or given directly.
//! 2. Rigid fit by Arun's method on all points, or on the RANSAC inliers.
//! 3. Optionally ([`CalibrationOptions::refine_pose`]) Levenberg–Marquardt on `R`, `t` minimising the
//!    pixel reprojection error of the mapped tracker points in both images.
//! 4. Reprojection error: each tracker point mapped into {C} and projected, against the observed
//!    marker pixel; mean (AE) and sample standard deviation (SD) over the points used.
//! 5. AE-vs-N table: fits on random subsets of n points, errors over all the used points.

use nalgebra::{DMatrix, DVector, Matrix3, Vector2, Vector3};
use rand::seq::index::sample;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::arun::{solve_arun, solve_ransac, ArunError, RansacParams};
use crate::camera::{CameraError, StereoRig, TriangulationMethod};
use crate::lm;
use crate::rigid::{exp_so3, quaternion_wxyz, skew, RigidTransform};
use crate::serde_mat::{mat3_to_rows, vec3_to_array};

/// One tracker position seen by the stereo pair (metres, raw pixels).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StereoCorrespondence {
    pub tracker: [f64; 3],
    pub left: [f64; 2],
    pub right: [f64; 2],
}

/// One tracker position with its point already in the camera frame {C} (metres).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CameraCorrespondence {
    pub tracker: [f64; 3],
    pub camera: [f64; 3],
}

/// The correspondence set of one calibration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Correspondences {
    Stereo(Vec<StereoCorrespondence>),
    Camera(Vec<CameraCorrespondence>),
}

impl Correspondences {
    pub fn len(&self) -> usize {
        match self {
            Correspondences::Stereo(v) => v.len(),
            Correspondences::Camera(v) => v.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn tracker_points(&self) -> Vec<Vector3<f64>> {
        let arr = |a: &[f64; 3]| Vector3::new(a[0], a[1], a[2]);
        match self {
            Correspondences::Stereo(v) => v.iter().map(|c| arr(&c.tracker)).collect(),
            Correspondences::Camera(v) => v.iter().map(|c| arr(&c.tracker)).collect(),
        }
    }
}

/// Errors of the correspondence CSV parser. Line numbers are 1-based lines of the text.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum CsvError {
    #[error("the CSV has no header line")]
    Empty,
    #[error("line {line}: column `{name}` appears twice in the header")]
    DuplicateColumn { line: usize, name: String },
    #[error("line {line}: header lacks column(s) {missing:?} (need tracker_x,tracker_y,tracker_z and either left_u,left_v,right_u,right_v or camera_x,camera_y,camera_z)")]
    MissingColumns { line: usize, missing: Vec<String> },
    #[error("line {line}: header has both pixel and camera_xyz columns; keep one kind")]
    AmbiguousColumns { line: usize },
    #[error("line {line}: expected {expected} fields, found {found}")]
    WrongFieldCount { line: usize, expected: usize, found: usize },
    #[error("line {line}, column `{column}`: `{value}` is not a number")]
    BadNumber { line: usize, column: String, value: String },
    #[error("line {line}, column `{column}`: non-finite value `{value}`")]
    NonFinite { line: usize, column: String, value: String },
    #[error("the CSV has a header but no data rows")]
    NoRows,
    #[error("the CSV is {bytes} bytes; at most {max} are accepted")]
    TooLarge { bytes: usize, max: usize },
    #[error("line {line}: more than {max} columns")]
    TooManyColumns { line: usize, max: usize },
    #[error("line {line}: more than {max} points; a calibration needs far fewer")]
    TooManyRows { line: usize, max: usize },
}

/// Largest correspondence CSV accepted, bytes.
pub const MAX_CSV_BYTES: usize = 1 << 20;
/// Most correspondences accepted (a calibration uses tens).
pub const MAX_CSV_POINTS: usize = 10_000;
/// Most columns a header may have.
pub const MAX_CSV_COLUMNS: usize = 64;

const TRACKER: [&str; 3] = ["tracker_x", "tracker_y", "tracker_z"];
const PIXELS: [&str; 4] = ["left_u", "left_v", "right_u", "right_v"];
const CAMERA: [&str; 3] = ["camera_x", "camera_y", "camera_z"];

/// Parses a correspondence CSV: header `tracker_x,tracker_y,tracker_z,left_u,left_v,right_u,right_v`
/// (metres, pixels) or `tracker_x,tracker_y,tracker_z,camera_x,camera_y,camera_z` (metres). Columns
/// may come in any order and extra columns are ignored; blank lines and lines starting with `#` are
/// skipped.
pub fn parse_correspondences_csv(text: &str) -> Result<Correspondences, CsvError> {
    if text.len() > MAX_CSV_BYTES {
        return Err(CsvError::TooLarge { bytes: text.len(), max: MAX_CSV_BYTES });
    }
    let text = crate::text::strip_bom(text);
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
    let (hline, header) = lines.next().ok_or(CsvError::Empty)?;
    if header.split(',').count() > MAX_CSV_COLUMNS {
        return Err(CsvError::TooManyColumns { line: hline, max: MAX_CSV_COLUMNS });
    }
    let names: Vec<String> =
        header.split(',').map(|s| s.trim().trim_matches('"').to_ascii_lowercase()).collect();
    for (i, n) in names.iter().enumerate() {
        if names[..i].contains(n) {
            return Err(CsvError::DuplicateColumn { line: hline, name: crate::text::excerpt(n) });
        }
    }
    let find = |want: &[&str]| -> (Vec<usize>, Vec<String>) {
        let mut idx = Vec::new();
        let mut missing = Vec::new();
        for w in want {
            match names.iter().position(|n| n == w) {
                Some(i) => idx.push(i),
                None => missing.push(w.to_string()),
            }
        }
        (idx, missing)
    };
    let (t_idx, t_missing) = find(&TRACKER);
    let (p_idx, p_missing) = find(&PIXELS);
    let (c_idx, c_missing) = find(&CAMERA);
    let stereo = match (p_missing.is_empty(), c_missing.is_empty()) {
        (true, true) => return Err(CsvError::AmbiguousColumns { line: hline }),
        (true, false) => true,
        (false, true) => false,
        (false, false) => {
            let mut missing = t_missing;
            missing.extend(if p_missing.len() <= c_missing.len() + 1 { p_missing } else { c_missing });
            return Err(CsvError::MissingColumns { line: hline, missing });
        }
    };
    if !t_missing.is_empty() {
        return Err(CsvError::MissingColumns { line: hline, missing: t_missing });
    }
    let mut stereo_rows = Vec::new();
    let mut camera_rows = Vec::new();
    for (line, row) in lines {
        if stereo_rows.len() + camera_rows.len() >= MAX_CSV_POINTS {
            return Err(CsvError::TooManyRows { line, max: MAX_CSV_POINTS });
        }
        let fields: Vec<&str> =
            row.split(',').take(names.len() + 1).map(|s| s.trim().trim_matches('"')).collect();
        if fields.len() != names.len() {
            let found = row.split(',').count();
            return Err(CsvError::WrongFieldCount { line, expected: names.len(), found });
        }
        let num = |i: usize| -> Result<f64, CsvError> {
            let v: f64 = fields[i].parse().map_err(|_| CsvError::BadNumber {
                line,
                column: names[i].clone(),
                value: crate::text::excerpt(fields[i]),
            })?;
            if !v.is_finite() {
                return Err(CsvError::NonFinite {
                    line,
                    column: names[i].clone(),
                    value: crate::text::excerpt(fields[i]),
                });
            }
            Ok(v)
        };
        let tracker = [num(t_idx[0])?, num(t_idx[1])?, num(t_idx[2])?];
        if stereo {
            stereo_rows.push(StereoCorrespondence {
                tracker,
                left: [num(p_idx[0])?, num(p_idx[1])?],
                right: [num(p_idx[2])?, num(p_idx[3])?],
            });
        } else {
            camera_rows.push(CameraCorrespondence {
                tracker,
                camera: [num(c_idx[0])?, num(c_idx[1])?, num(c_idx[2])?],
            });
        }
    }
    let out =
        if stereo { Correspondences::Stereo(stereo_rows) } else { Correspondences::Camera(camera_rows) };
    if out.is_empty() {
        return Err(CsvError::NoRows);
    }
    Ok(out)
}

/// Settings of the AE-vs-N table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ErrorVsNParams {
    /// Subset sizes; values above the number of usable points are skipped (listed in
    /// [`CalibrationResult::error_vs_n_skipped`]), values below 3 are an error.
    pub ns: Vec<usize>,
    /// Random subsets per n.
    pub draws: usize,
    pub seed: u64,
}

impl Default for ErrorVsNParams {
    fn default() -> Self {
        ErrorVsNParams { ns: vec![7, 10, 13, 15], draws: 50, seed: 1 }
    }
}

/// Options of [`calibrate`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibrationOptions {
    pub triangulation: TriangulationMethod,
    /// Reject outlier correspondences first (threshold on the 3D residual, metres).
    pub ransac: Option<RansacParams>,
    /// After Arun, refine R, t on the pixel reprojection error in both images.
    pub refine_pose: bool,
    pub error_vs_n: Option<ErrorVsNParams>,
}

impl Default for CalibrationOptions {
    fn default() -> Self {
        CalibrationOptions {
            triangulation: TriangulationMethod::Refined,
            ransac: None,
            refine_pose: false,
            error_vs_n: Some(ErrorVsNParams::default()),
        }
    }
}

/// One row of the AE-vs-N table. Errors are pooled over all draws and all used points.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ErrorVsN {
    pub n: usize,
    pub draws: usize,
    pub mean_px: f64,
    pub sd_px: f64,
    pub mean_right_px: f64,
    pub sd_right_px: f64,
    /// Draws whose subset could not be fitted (degenerate) even after re-drawing.
    pub failed_draws: usize,
}

/// Per-correspondence figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PointReport {
    pub index: usize,
    /// Camera-frame point used by the fit (triangulated or given), metres.
    pub camera: [f64; 3],
    pub left_error_px: f64,
    pub right_error_px: f64,
    /// `‖R p + t − c‖`, metres.
    pub residual_m: f64,
    pub inlier: bool,
}

/// Everything a calibration produces; serialises to the stored JSON.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibrationResult {
    /// `p_camera = rotation · p_tracker + translation`; rotation row-major.
    pub rotation: [[f64; 3]; 3],
    /// Metres.
    pub translation: [f64; 3],
    /// `[w, x, y, z]`, `w ≥ 0`.
    pub quaternion: [f64; 4],
    /// AE / SD of the left-image reprojection error over the points used, pixels.
    pub mean_error_px: f64,
    pub sd_error_px: f64,
    pub mean_error_right_px: f64,
    pub sd_error_right_px: f64,
    /// RMS of the 3D residuals over the points used, metres.
    pub rms_residual_m: f64,
    /// Points used by the fit (after RANSAC rejection).
    pub n_points: usize,
    pub n_input: usize,
    /// Indices rejected by RANSAC (empty without RANSAC).
    pub rejected: Vec<usize>,
    pub error_vs_n: Vec<ErrorVsN>,
    pub error_vs_n_skipped: Vec<usize>,
    pub triangulation: TriangulationMethod,
    pub pose_refined: bool,
    pub points: Vec<PointReport>,
}

impl CalibrationResult {
    pub fn transform(&self) -> RigidTransform {
        RigidTransform::new(
            Matrix3::from_fn(|r, c| self.rotation[r][c]),
            Vector3::new(self.translation[0], self.translation[1], self.translation[2]),
        )
    }
}

/// Errors of the calibration procedure.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum CalibrationError {
    #[error(transparent)]
    Csv(#[from] CsvError),
    #[error("stereo model: {0}")]
    Model(CameraError),
    #[error("correspondence #{index}: {source}")]
    Point { index: usize, source: CameraError },
    #[error(transparent)]
    Solve(#[from] ArunError),
    #[error("invalid options: {0}")]
    InvalidOptions(String),
    #[error("pose refinement: {0}")]
    PoseRefinement(String),
}

/// Mean and sample standard deviation (n − 1; 0 for a single value).
pub fn mean_sd(values: &[f64]) -> (f64, f64) {
    if values.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    if values.len() == 1 {
        return (mean, 0.0);
    }
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, var.sqrt())
}

/// Camera-frame points and observed pixels of the correspondences.
pub(crate) struct Prepared {
    pub tracker: Vec<Vector3<f64>>,
    pub camera: Vec<Vector3<f64>>,
    pub left: Vec<Vector2<f64>>,
    pub right: Vec<Vector2<f64>>,
}

pub(crate) fn prepare(
    input: &Correspondences,
    rig: &StereoRig,
    method: TriangulationMethod,
) -> Result<Prepared, CalibrationError> {
    let tracker = input.tracker_points();
    if let Some((index, p)) = tracker.iter().enumerate().find(|(_, p)| !p.iter().all(|v| v.is_finite())) {
        return Err(ArunError::NonFinite { set: "tracker", index, value: [p.x, p.y, p.z] }.into());
    }
    let n = input.len();
    let mut camera = Vec::with_capacity(n);
    let mut left = Vec::with_capacity(n);
    let mut right = Vec::with_capacity(n);
    match input {
        Correspondences::Stereo(v) => {
            for (index, c) in v.iter().enumerate() {
                let l = Vector2::new(c.left[0], c.left[1]);
                let r = Vector2::new(c.right[0], c.right[1]);
                let t = rig
                    .triangulate(&l, &r, method)
                    .map_err(|source| CalibrationError::Point { index, source })?;
                camera.push(t.point);
                left.push(l);
                right.push(r);
            }
        }
        Correspondences::Camera(v) => {
            for (index, c) in v.iter().enumerate() {
                let p = Vector3::new(c.camera[0], c.camera[1], c.camera[2]);
                if !p.iter().all(|x| x.is_finite()) {
                    return Err(ArunError::NonFinite { set: "camera", index, value: c.camera }.into());
                }
                let point = |e| CalibrationError::Point { index, source: e };
                left.push(rig.project_left(&p).map_err(point)?);
                right.push(rig.project_right(&p).map_err(point)?);
                camera.push(p);
            }
        }
    }
    Ok(Prepared { tracker, camera, left, right })
}

/// Levenberg–Marquardt on `R`, `t` (left-multiplied axis-angle increment) minimising the squared
/// pixel reprojection error of `R·p_i + t` in both images.
pub fn refine_pose(
    rig: &StereoRig,
    tracker: &[Vector3<f64>],
    left: &[Vector2<f64>],
    right: &[Vector2<f64>],
    start: &RigidTransform,
) -> Result<RigidTransform, CalibrationError> {
    if tracker.len() != left.len() || tracker.len() != right.len() {
        return Err(CalibrationError::InvalidOptions("refine_pose: input lengths differ".into()));
    }
    let rs = rig.right_from_left.rotation;
    let eval = |t: &RigidTransform| -> Option<(DVector<f64>, DMatrix<f64>)> {
        let m = tracker.len();
        let mut res = DVector::zeros(4 * m);
        let mut jac = DMatrix::zeros(4 * m, 6);
        for i in 0..m {
            let x = t.apply(&tracker[i]);
            let mut dx = DMatrix::zeros(3, 6);
            dx.view_mut((0, 0), (3, 3)).copy_from(&(-skew(&x)));
            dx.view_mut((0, 3), (3, 3)).copy_from(&Matrix3::identity());
            let (ul, jl) = rig.left.project_with_jacobian(&x).ok()?;
            let (ur, jr) = rig.right.project_with_jacobian(&rig.right_from_left.apply(&x)).ok()?;
            let jl = DMatrix::from_column_slice(2, 3, jl.as_slice()) * &dx;
            let jr = DMatrix::from_column_slice(2, 3, (jr * rs).as_slice()) * &dx;
            res[4 * i] = ul.x - left[i].x;
            res[4 * i + 1] = ul.y - left[i].y;
            res[4 * i + 2] = ur.x - right[i].x;
            res[4 * i + 3] = ur.y - right[i].y;
            jac.view_mut((4 * i, 0), (2, 6)).copy_from(&jl);
            jac.view_mut((4 * i + 2, 0), (2, 6)).copy_from(&jr);
        }
        Some((res, jac))
    };
    let retract = |t: &RigidTransform, d: &DVector<f64>| {
        let inc =
            RigidTransform::new(exp_so3(&Vector3::new(d[0], d[1], d[2])), Vector3::new(d[3], d[4], d[5]));
        inc.compose(t)
    };
    let out = lm::minimise(*start, 100, eval, retract).ok_or(CalibrationError::PoseRefinement(
        "the starting pose maps a tracker point behind a camera".into(),
    ))?;
    Ok(out.state)
}

/// Fits R, t on the given subset of prepared points.
pub(crate) fn fit_subset(
    prep: &Prepared,
    rig: &StereoRig,
    idx: &[usize],
    refine: bool,
) -> Result<RigidTransform, CalibrationError> {
    let t: Vec<_> = idx.iter().map(|&i| prep.tracker[i]).collect();
    let c: Vec<_> = idx.iter().map(|&i| prep.camera[i]).collect();
    let fit = solve_arun(&t, &c)?.transform;
    if !refine {
        return Ok(fit);
    }
    let l: Vec<_> = idx.iter().map(|&i| prep.left[i]).collect();
    let r: Vec<_> = idx.iter().map(|&i| prep.right[i]).collect();
    refine_pose(rig, &t, &l, &r, &fit)
}

/// Left and right reprojection errors (pixels) of point `i` under `t`. A point that maps behind a
/// camera gets an infinite error.
pub(crate) fn reprojection(prep: &Prepared, rig: &StereoRig, t: &RigidTransform, i: usize) -> (f64, f64) {
    let x = t.apply(&prep.tracker[i]);
    let l = rig.project_left(&x).map(|p| (p - prep.left[i]).norm()).unwrap_or(f64::INFINITY);
    let r = rig.project_right(&x).map(|p| (p - prep.right[i]).norm()).unwrap_or(f64::INFINITY);
    (l, r)
}

fn error_vs_n(
    prep: &Prepared,
    rig: &StereoRig,
    used: &[usize],
    params: &ErrorVsNParams,
    refine: bool,
) -> Result<(Vec<ErrorVsN>, Vec<usize>), CalibrationError> {
    if params.draws == 0 {
        return Err(CalibrationError::InvalidOptions("error_vs_n.draws must be ≥ 1".into()));
    }
    if let Some(n) = params.ns.iter().find(|n| **n < 3) {
        return Err(CalibrationError::InvalidOptions(format!("error_vs_n: n = {n} < 3")));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
    let mut rows = Vec::new();
    let mut skipped = Vec::new();
    for &n in &params.ns {
        if n > used.len() {
            skipped.push(n);
            continue;
        }
        let mut el = Vec::new();
        let mut er = Vec::new();
        let mut failed = 0;
        for _ in 0..params.draws {
            let mut fitted = None;
            for _attempt in 0..10 {
                let subset: Vec<usize> = sample(&mut rng, used.len(), n).iter().map(|k| used[k]).collect();
                if let Ok(t) = fit_subset(prep, rig, &subset, refine) {
                    fitted = Some(t);
                    break;
                }
            }
            let Some(t) = fitted else {
                failed += 1;
                continue;
            };
            for &i in used {
                let (l, r) = reprojection(prep, rig, &t, i);
                el.push(l);
                er.push(r);
            }
        }
        let (mean_px, sd_px) = mean_sd(&el);
        let (mean_right_px, sd_right_px) = mean_sd(&er);
        rows.push(ErrorVsN {
            n,
            draws: params.draws,
            mean_px,
            sd_px,
            mean_right_px,
            sd_right_px,
            failed_draws: failed,
        });
    }
    Ok((rows, skipped))
}

/// Runs the whole calibration on a correspondence set with a stereo model.
pub fn calibrate(
    input: &Correspondences,
    rig: &StereoRig,
    options: &CalibrationOptions,
) -> Result<CalibrationResult, CalibrationError> {
    rig.validate().map_err(CalibrationError::Model)?;
    let n_input = input.len();
    if n_input < 3 {
        return Err(ArunError::TooFewPoints(n_input).into());
    }
    let prep = prepare(input, rig, options.triangulation)?;
    let (used, rejected) = match &options.ransac {
        Some(params) => {
            let r = solve_ransac(&prep.tracker, &prep.camera, params)?;
            (r.inliers, r.rejected)
        }
        None => ((0..n_input).collect::<Vec<_>>(), Vec::new()),
    };
    let transform = fit_subset(&prep, rig, &used, options.refine_pose)?;
    let mut points = Vec::with_capacity(n_input);
    let mut el = Vec::new();
    let mut er = Vec::new();
    let mut sq = 0.0;
    for i in 0..n_input {
        let (l, r) = reprojection(&prep, rig, &transform, i);
        let residual_m = (transform.apply(&prep.tracker[i]) - prep.camera[i]).norm();
        let inlier = !rejected.contains(&i);
        if inlier {
            el.push(l);
            er.push(r);
            sq += residual_m * residual_m;
        }
        points.push(PointReport {
            index: i,
            camera: vec3_to_array(&prep.camera[i]),
            left_error_px: l,
            right_error_px: r,
            residual_m,
            inlier,
        });
    }
    let (mean_error_px, sd_error_px) = mean_sd(&el);
    let (mean_error_right_px, sd_error_right_px) = mean_sd(&er);
    let (table, skipped) = match &options.error_vs_n {
        Some(p) => error_vs_n(&prep, rig, &used, p, options.refine_pose)?,
        None => (Vec::new(), Vec::new()),
    };
    Ok(CalibrationResult {
        rotation: mat3_to_rows(&transform.rotation),
        translation: vec3_to_array(&transform.translation),
        quaternion: quaternion_wxyz(&transform.rotation),
        mean_error_px,
        sd_error_px,
        mean_error_right_px,
        sd_error_right_px,
        rms_residual_m: (sq / used.len() as f64).sqrt(),
        n_points: used.len(),
        n_input,
        rejected,
        error_vs_n: table,
        error_vs_n_skipped: skipped,
        triangulation: options.triangulation,
        pose_refined: options.refine_pose,
        points,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::{generate_scenario, ScenarioParams};

    const STEREO_CSV: &str = "tracker_x,tracker_y,tracker_z,left_u,left_v,right_u,right_v\n\
        # a comment\n\
        0.1, 0.2, 0.3, 320.5, 240.25, 300.0, 240.0\r\n\
        \n\
        -0.1,0.0,0.5,100,200,90,200\n";

    #[test]
    fn csv_stereo_and_camera() {
        let c = parse_correspondences_csv(STEREO_CSV).unwrap();
        match &c {
            Correspondences::Stereo(v) => {
                assert_eq!(v.len(), 2);
                assert_eq!(v[0].left, [320.5, 240.25]);
                assert_eq!(v[1].tracker, [-0.1, 0.0, 0.5]);
            }
            other => panic!("{other:?}"),
        }
        let c = parse_correspondences_csv(
            "\u{feff}camera_z,tracker_x,tracker_y,tracker_z,camera_x,camera_y,note\n1,2,3,4,5,6,x\n",
        )
        .unwrap();
        assert_eq!(
            c,
            Correspondences::Camera(vec![CameraCorrespondence {
                tracker: [2.0, 3.0, 4.0],
                camera: [5.0, 6.0, 1.0]
            }])
        );
    }

    #[test]
    fn csv_errors_have_line_numbers() {
        let e = parse_correspondences_csv("").unwrap_err();
        assert_eq!(e, CsvError::Empty);
        let e =
            parse_correspondences_csv("tracker_x,tracker_y,tracker_z,left_u,left_v,right_u\n").unwrap_err();
        assert_eq!(e.to_string().split(':').next(), Some("line 1"));
        assert!(
            matches!(&e, CsvError::MissingColumns { missing, .. } if missing == &vec!["right_v".to_string()]),
            "{e}"
        );
        let bad = STEREO_CSV.replace("100,200", "100,abc");
        let e = parse_correspondences_csv(&bad).unwrap_err();
        assert_eq!(e, CsvError::BadNumber { line: 5, column: "left_v".into(), value: "abc".into() });
        assert_eq!(e.to_string(), "line 5, column `left_v`: `abc` is not a number");
        let e = parse_correspondences_csv(&STEREO_CSV.replace("0.1, 0.2, 0.3,", "0.1, 0.2,")).unwrap_err();
        assert_eq!(e, CsvError::WrongFieldCount { line: 3, expected: 7, found: 6 });
        let e = parse_correspondences_csv(&STEREO_CSV.replace("-0.1", "NaN")).unwrap_err();
        assert!(matches!(e, CsvError::NonFinite { line: 5, .. }), "{e}");
        let e = parse_correspondences_csv("tracker_x,tracker_y,tracker_z,camera_x,camera_y,camera_z\n")
            .unwrap_err();
        assert_eq!(e, CsvError::NoRows);
        let both = "tracker_x,tracker_y,tracker_z,camera_x,camera_y,camera_z,left_u,left_v,right_u,right_v\n";
        assert!(matches!(parse_correspondences_csv(both), Err(CsvError::AmbiguousColumns { line: 1 })));
        assert!(matches!(
            parse_correspondences_csv("tracker_x,tracker_x\n"),
            Err(CsvError::DuplicateColumn { .. })
        ));
    }

    #[test]
    fn csv_bombs_are_refused_and_echo_little() {
        let header = "tracker_x,tracker_y,tracker_z,left_u,left_v,right_u,right_v\n";
        let big = format!("{header}{}", "1,2,3,4,5,6,7\n".repeat(MAX_CSV_BYTES / 14 + 1));
        assert!(matches!(parse_correspondences_csv(&big), Err(CsvError::TooLarge { .. })));
        let many = format!("{header}{}", "1,2,3,4,5,6,7\n".repeat(MAX_CSV_POINTS + 1));
        assert!(many.len() <= MAX_CSV_BYTES);
        let e = parse_correspondences_csv(&many).unwrap_err();
        assert_eq!(e, CsvError::TooManyRows { line: MAX_CSV_POINTS + 2, max: MAX_CSV_POINTS });
        let wide = format!("{}\n", vec!["c"; MAX_CSV_COLUMNS + 1].join(","));
        assert!(matches!(parse_correspondences_csv(&wide), Err(CsvError::TooManyColumns { line: 1, .. })));
        let commas = format!("{header}{}\n", ",".repeat(500_000));
        let e = parse_correspondences_csv(&commas).unwrap_err();
        assert_eq!(e, CsvError::WrongFieldCount { line: 2, expected: 7, found: 500_001 });
        let field = "9".repeat(500_000) + "x";
        let e = parse_correspondences_csv(&format!("{header}{field},2,3,4,5,6,7\n")).unwrap_err();
        let msg = e.to_string();
        assert!(msg.len() < 200 && msg.contains("999…"), "{msg}");
    }

    fn stereo_input(s: &crate::synthetic::Scenario) -> Correspondences {
        s.correspondences()
    }

    #[test]
    fn noise_free_recovers_truth_to_1e6() {
        let params = ScenarioParams { pixel_noise_px: 0.0, ..Default::default() };
        for seed in 0..5 {
            let s = generate_scenario(seed, 15, &params).unwrap();
            for method in [TriangulationMethod::Dlt, TriangulationMethod::Refined] {
                for refine_pose in [false, true] {
                    let opts = CalibrationOptions {
                        triangulation: method,
                        refine_pose,
                        error_vs_n: None,
                        ransac: None,
                    };
                    let r = calibrate(&stereo_input(&s), &s.rig, &opts).unwrap();
                    let t = r.transform();
                    assert!((t.rotation - s.truth.rotation).amax() < 1e-6, "seed {seed}");
                    assert!((t.translation - s.truth.translation).amax() < 1e-6, "seed {seed}");
                    assert!(r.mean_error_px < 1e-6);
                }
            }
            // Camera-xyz input gives the same.
            let cam = Correspondences::Camera(
                s.tracker
                    .iter()
                    .zip(&s.camera_true)
                    .map(|(p, c)| CameraCorrespondence {
                        tracker: vec3_to_array(p),
                        camera: vec3_to_array(c),
                    })
                    .collect(),
            );
            let r = calibrate(&cam, &s.rig, &CalibrationOptions { error_vs_n: None, ..Default::default() })
                .unwrap();
            assert!((r.transform().rotation - s.truth.rotation).amax() < 1e-9);
            assert!(r.mean_error_px < 1e-6);
        }
    }

    #[test]
    fn error_vs_n_falls_with_n() {
        let s = generate_scenario(42, 25, &ScenarioParams::default()).unwrap();
        let opts = CalibrationOptions {
            error_vs_n: Some(ErrorVsNParams { ns: vec![4, 7, 10, 15, 25, 40], draws: 60, seed: 3 }),
            ..Default::default()
        };
        let r = calibrate(&stereo_input(&s), &s.rig, &opts).unwrap();
        let means: Vec<f64> = r.error_vs_n.iter().map(|e| e.mean_px).collect();
        assert_eq!(r.error_vs_n.iter().map(|e| e.n).collect::<Vec<_>>(), vec![4, 7, 10, 15, 25]);
        assert_eq!(r.error_vs_n_skipped, vec![40]);
        for w in means.windows(2) {
            assert!(w[1] < w[0], "AE must fall with N: {means:?}");
        }
        assert!((r.error_vs_n[4].mean_px - r.mean_error_px).abs() < 1e-9);
        let json = serde_json::to_value(&r).unwrap();
        for key in [
            "rotation",
            "translation",
            "quaternion",
            "mean_error_px",
            "sd_error_px",
            "n_points",
            "error_vs_n",
            "rejected",
        ] {
            assert!(json.get(key).is_some(), "{key}");
        }
        assert!(
            json["error_vs_n"][0].get("mean_px").is_some() && json["error_vs_n"][0].get("sd_px").is_some()
        );
        assert_eq!(json["rotation"].as_array().map(|a| a.len()), Some(3));
    }

    #[test]
    fn ransac_reports_rejected_correspondences() {
        let s = generate_scenario(5, 20, &ScenarioParams::default()).unwrap();
        let mut input = stereo_input(&s);
        if let Correspondences::Stereo(v) = &mut input {
            v[4].tracker[0] += 0.15; // tracker glitch
            v[11].left[0] += 25.0; // marker mis-detection in the left image
        }
        let plain = calibrate(&input, &s.rig, &CalibrationOptions { error_vs_n: None, ..Default::default() })
            .unwrap();
        assert!(plain.rejected.is_empty());
        let opts = CalibrationOptions {
            ransac: Some(RansacParams { threshold_m: 0.03, min_inliers: 10, seed: 9, ..Default::default() }),
            error_vs_n: None,
            ..Default::default()
        };
        let r = calibrate(&input, &s.rig, &opts).unwrap();
        assert_eq!(r.rejected, vec![4, 11]);
        assert_eq!(r.n_points, 18);
        assert!(!r.points[4].inlier && r.points[5].inlier);
        assert!(r.mean_error_px < plain.mean_error_px);
    }

    #[test]
    fn degenerate_inputs() {
        let s = generate_scenario(1, 10, &ScenarioParams::default()).unwrap();
        let Correspondences::Stereo(v) = stereo_input(&s) else { panic!() };
        let opts = CalibrationOptions { error_vs_n: None, ..Default::default() };
        let e = calibrate(&Correspondences::Stereo(v[..2].to_vec()), &s.rig, &opts).unwrap_err();
        assert_eq!(e.to_string(), "need at least 3 point pairs, got 2");
        let mut nan = v.clone();
        nan[3].tracker[1] = f64::NAN;
        let e = calibrate(&Correspondences::Stereo(nan), &s.rig, &opts).unwrap_err();
        assert!(e.to_string().contains("tracker point #3"), "{e}");
        let mut nanpx = v.clone();
        nanpx[6].right[0] = f64::NAN;
        let e = calibrate(&Correspondences::Stereo(nanpx), &s.rig, &opts).unwrap_err();
        assert!(e.to_string().starts_with("correspondence #6: non-finite"), "{e}");
        // Collinear tracker points.
        let mut line = v.clone();
        for (k, c) in line.iter_mut().enumerate() {
            c.tracker = [0.05 * k as f64, 0.02 * k as f64, -0.01 * k as f64];
        }
        let e = calibrate(&Correspondences::Stereo(line), &s.rig, &opts).unwrap_err();
        assert!(e.to_string().contains("tracker points are collinear"), "{e}");
        let mut rig = s.rig.clone();
        rig.right_from_left.translation = Vector3::zeros();
        let e = calibrate(&Correspondences::Stereo(v), &rig, &opts).unwrap_err();
        assert!(matches!(e, CalibrationError::Model(_)), "{e}");
    }
}
