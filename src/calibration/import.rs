//! Readers for camera calibration files: OpenCV `FileStorage` YAML (mono and stereo) and ROS
//! `camera_info` YAML (as written by `camera_calibration`). All take the file's text; reading the
//! file is the caller's business.

use nalgebra::{Matrix3, Vector3};
use thiserror::Error;
use yaml_rust2::parser::{Event, Parser};
use yaml_rust2::{Yaml, YamlLoader};

use crate::camera::{CameraError, Distortion, PinholeCamera, StereoRig};
use crate::rigid::exp_so3;
use crate::serde_mat::mat3_from_rows;

/// Errors while importing a calibration file.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum CameraFileError {
    #[error("YAML syntax error: {0}")]
    Yaml(String),
    #[error("the YAML document is {bytes} bytes; camera files are at most {max} bytes")]
    TooLarge { bytes: usize, max: usize },
    #[error("the YAML nests deeper than {max} levels (line {line}); camera files need far less")]
    TooDeep { max: usize, line: usize },
    #[error("the YAML has more than {max} values (line {line}); camera files need far less")]
    TooManyNodes { max: usize, line: usize },
    #[error(
        "YAML alias `*` at line {line}: aliases are not accepted in camera files (OpenCV and ROS write none)"
    )]
    Alias { line: usize },
    #[error("the YAML holds more than one document (line {line})")]
    SeveralDocuments { line: usize },
    #[error("the document is empty or not a YAML mapping")]
    NotAMapping,
    #[error("missing key `{0}`")]
    MissingKey(String),
    #[error("key `{key}`: {reason}")]
    BadValue { key: String, reason: String },
    #[error("unsupported distortion model `{0}` (only plumb_bob is supported)")]
    UnsupportedModel(String),
    #[error(transparent)]
    Camera(#[from] CameraError),
}

/// A ROS rectification (3×3) and projection (3×4) matrix pair.
type RectProj = ([[f64; 3]; 3], [[f64; 4]; 3]);

struct Matrix {
    rows: usize,
    cols: usize,
    data: Vec<f64>,
}

impl Matrix {
    fn at(&self, r: usize, c: usize) -> f64 {
        self.data[r * self.cols + c]
    }
}

/// Largest camera file accepted, bytes (an OpenCV stereo file with R1 R2 P1 P2 Q is ~4 KiB).
pub const MAX_YAML_BYTES: usize = 256 * 1024;
/// Deepest nesting of mappings and sequences accepted (OpenCV files nest 2 levels).
pub const MAX_YAML_DEPTH: usize = 16;
/// Most scalars, mappings and sequences accepted in one file (a stereo file has ~250).
pub const MAX_YAML_NODES: usize = 10_000;

/// Checks the event stream of `body` against the bounds above before anything is built:
/// the scan holds one event at a time, so neither aliases ("billion laughs") nor deep
/// nesting nor a flood of values can make the loader allocate more than the text's size.
/// `first_line` is the file's line number of the body's first line (errors name file lines).
fn check_bounds(body: &str, first_line: usize) -> Result<(), CameraFileError> {
    if body.len() > MAX_YAML_BYTES {
        return Err(CameraFileError::TooLarge { bytes: body.len(), max: MAX_YAML_BYTES });
    }
    let mut parser = Parser::new_from_str(body);
    let (mut depth, mut nodes, mut documents) = (0usize, 0usize, 0usize);
    loop {
        let (event, mark) = parser.next_token().map_err(|e| CameraFileError::Yaml(e.to_string()))?;
        let line = mark.line() + first_line - 1;
        match event {
            Event::StreamEnd => return Ok(()),
            Event::Alias(_) => return Err(CameraFileError::Alias { line }),
            Event::DocumentStart => {
                documents += 1;
                if documents > 1 {
                    return Err(CameraFileError::SeveralDocuments { line });
                }
            }
            Event::SequenceStart(..) | Event::MappingStart(..) => {
                depth += 1;
                if depth > MAX_YAML_DEPTH {
                    return Err(CameraFileError::TooDeep { max: MAX_YAML_DEPTH, line });
                }
                nodes += 1;
            }
            Event::SequenceEnd | Event::MappingEnd => depth = depth.saturating_sub(1),
            Event::Scalar(..) => nodes += 1,
            Event::Nothing | Event::StreamStart | Event::DocumentEnd => {}
        }
        if nodes > MAX_YAML_NODES {
            return Err(CameraFileError::TooManyNodes { max: MAX_YAML_NODES, line });
        }
    }
}

fn load(text: &str) -> Result<Yaml, CameraFileError> {
    let text = crate::text::strip_bom(text);
    // OpenCV writes a non-standard `%YAML:1.0` directive that YAML parsers reject.
    let (body, first_line) = match text.trim_start().strip_prefix("%YAML") {
        Some(rest) => {
            let skipped = text.len() - rest.len();
            let first = 2 + text[..skipped].matches('\n').count();
            (rest.split_once('\n').map(|(_, b)| b).unwrap_or(""), first)
        }
        None => (text, 1),
    };
    check_bounds(body, first_line)?;
    let docs = YamlLoader::load_from_str(body).map_err(|e| CameraFileError::Yaml(e.to_string()))?;
    match docs.into_iter().next() {
        Some(doc @ Yaml::Hash(_)) => Ok(doc),
        _ => Err(CameraFileError::NotAMapping),
    }
}

/// A YAML value for an error message, cut to a short excerpt.
fn shown(y: &Yaml) -> String {
    crate::text::excerpt(&format!("{y:?}"))
}

/// The first of `keys` present in the mapping, with the name that matched.
fn lookup<'a>(doc: &'a Yaml, keys: &[&'static str]) -> Option<(&'static str, &'a Yaml)> {
    keys.iter().find_map(|k| match &doc[*k] {
        Yaml::BadValue | Yaml::Null => None,
        y => Some((*k, y)),
    })
}

fn require<'a>(doc: &'a Yaml, keys: &[&'static str]) -> Result<(&'static str, &'a Yaml), CameraFileError> {
    lookup(doc, keys).ok_or_else(|| CameraFileError::MissingKey(keys.join("` or `")))
}

fn number(y: &Yaml, key: &str) -> Result<f64, CameraFileError> {
    let v = match y {
        Yaml::Integer(i) => Some(*i as f64),
        Yaml::Real(s) | Yaml::String(s) => match s.trim() {
            ".nan" | ".NaN" | ".NAN" => Some(f64::NAN),
            ".inf" | ".Inf" | "+.inf" => Some(f64::INFINITY),
            "-.inf" | "-.Inf" => Some(f64::NEG_INFINITY),
            t => t.parse::<f64>().ok(),
        },
        _ => None,
    };
    v.ok_or_else(|| CameraFileError::BadValue {
        key: key.to_string(),
        reason: format!("expected a number, got {}", shown(y)),
    })
}

fn finite_number(y: &Yaml, key: &str) -> Result<f64, CameraFileError> {
    let v = number(y, key)?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(CameraFileError::BadValue { key: key.to_string(), reason: format!("non-finite value {v}") })
    }
}

fn size(doc: &Yaml, keys: &[&'static str]) -> Result<u32, CameraFileError> {
    let (key, y) = require(doc, keys)?;
    let v = number(y, key)?;
    if v.fract() != 0.0 || !(1.0..=1e6).contains(&v) {
        return Err(CameraFileError::BadValue {
            key: key.into(),
            reason: format!("image size {v} is not a positive integer"),
        });
    }
    Ok(v as u32)
}

/// A matrix given as an OpenCV/ROS mapping `{rows, cols, data}` or as a plain sequence (1×N).
fn matrix(y: &Yaml, key: &str) -> Result<Matrix, CameraFileError> {
    let bad = |reason: String| CameraFileError::BadValue { key: key.to_string(), reason };
    let (rows, cols, data) = match y {
        Yaml::Array(items) => (1, items.len(), items.as_slice()),
        Yaml::Hash(_) => {
            let data = match &y["data"] {
                Yaml::Array(items) => items.as_slice(),
                Yaml::BadValue => return Err(bad("matrix has no `data`".into())),
                other => return Err(bad(format!("`data` must be a sequence, got {}", shown(other)))),
            };
            let dim = |name: &str| -> Result<usize, CameraFileError> {
                match &y[name] {
                    Yaml::Integer(i) if *i >= 0 => Ok(*i as usize),
                    Yaml::BadValue => Err(bad(format!("matrix has no `{name}`"))),
                    other => {
                        Err(bad(format!("`{name}` must be a non-negative integer, got {}", shown(other))))
                    }
                }
            };
            (dim("rows")?, dim("cols")?, data)
        }
        other => return Err(bad(format!("expected a matrix, got {}", shown(other)))),
    };
    if rows * cols != data.len() {
        return Err(bad(format!("rows × cols = {rows} × {cols} but data has {} values", data.len())));
    }
    let data = data.iter().map(|v| finite_number(v, key)).collect::<Result<Vec<_>, _>>()?;
    Ok(Matrix { rows, cols, data })
}

fn shaped(
    doc: &Yaml,
    keys: &[&'static str],
    rows: usize,
    cols: usize,
) -> Result<Option<Matrix>, CameraFileError> {
    let Some((key, y)) = lookup(doc, keys) else { return Ok(None) };
    let m = matrix(y, key)?;
    if m.rows != rows || m.cols != cols {
        return Err(CameraFileError::BadValue {
            key: key.into(),
            reason: format!("expected a {rows}×{cols} matrix, got {}×{}", m.rows, m.cols),
        });
    }
    Ok(Some(m))
}

fn required_shaped(
    doc: &Yaml,
    keys: &[&'static str],
    rows: usize,
    cols: usize,
) -> Result<Matrix, CameraFileError> {
    shaped(doc, keys, rows, cols)?.ok_or_else(|| CameraFileError::MissingKey(keys.join("` or `")))
}

fn rows3(m: &Matrix) -> [[f64; 3]; 3] {
    let mut out = [[0.0; 3]; 3];
    for (r, row) in out.iter_mut().enumerate() {
        for (c, v) in row.iter_mut().enumerate() {
            *v = m.at(r, c);
        }
    }
    out
}

fn rows34(m: &Matrix) -> [[f64; 4]; 3] {
    let mut out = [[0.0; 4]; 3];
    for (r, row) in out.iter_mut().enumerate() {
        for (c, v) in row.iter_mut().enumerate() {
            *v = m.at(r, c);
        }
    }
    out
}

fn camera_from(
    width: u32,
    height: u32,
    k: &Matrix,
    k_key: &str,
    d: Option<&Matrix>,
    d_key: &str,
) -> Result<PinholeCamera, CameraFileError> {
    let lower = [k.at(1, 0), k.at(2, 0), k.at(2, 1)];
    if lower.iter().any(|v| *v != 0.0) || (k.at(2, 2) - 1.0).abs() > 1e-9 {
        return Err(CameraFileError::BadValue {
            key: k_key.into(),
            reason: format!("not a camera matrix (expected [fx s cx; 0 fy cy; 0 0 1]), got {:?}", k.data),
        });
    }
    let distortion = match d {
        Some(d) if d.rows != 1 && d.cols != 1 => {
            return Err(CameraFileError::BadValue {
                key: d_key.into(),
                reason: format!("distortion must be a vector, got {}×{}", d.rows, d.cols),
            })
        }
        Some(d) => Distortion::from_slice(&d.data)
            .map_err(|e| CameraFileError::BadValue { key: d_key.into(), reason: e.to_string() })?,
        None => Distortion::none(),
    };
    let mut cam = PinholeCamera::new(width, height, k.at(0, 0), k.at(1, 1), k.at(0, 2), k.at(1, 2));
    cam.skew = k.at(0, 1);
    cam.distortion = distortion;
    cam.validate()?;
    Ok(cam)
}

fn opencv_camera(
    doc: &Yaml,
    kkeys: &[&'static str],
    dkeys: &[&'static str],
) -> Result<PinholeCamera, CameraFileError> {
    let width = size(doc, &["image_width", "imageWidth"])?;
    let height = size(doc, &["image_height", "imageHeight"])?;
    let k = required_shaped(doc, kkeys, 3, 3)?;
    let d = match lookup(doc, dkeys) {
        Some((key, y)) => Some((key, matrix(y, key)?)),
        None => None,
    };
    let (dkey, dm) = match &d {
        Some((key, m)) => (*key, Some(m)),
        None => ("", None),
    };
    camera_from(width, height, &k, kkeys[0], dm, dkey)
}

/// One camera from an OpenCV `FileStorage` YAML: `image_width`, `image_height`,
/// `camera_matrix` (or `K`), `distortion_coefficients` (or `D`, optional).
pub fn parse_opencv_camera(text: &str) -> Result<PinholeCamera, CameraFileError> {
    let doc = load(text)?;
    opencv_camera(&doc, &["camera_matrix", "K"], &["distortion_coefficients", "D"])
}

/// A stereo pair from an OpenCV `FileStorage` YAML as written after `stereoCalibrate`: `K1 D1 K2 D2
/// R T` (also `M1`/`M2` for K), `image_width`, `image_height`; optional `R1 R2 P1 P2` are kept as
/// the cameras' rectification/projection. `R` may be a 3×3 matrix or a 3-vector (Rodrigues).
/// `T` is taken as metres; use [`StereoRig::with_translation_scale`] for files in millimetres.
pub fn parse_opencv_stereo(text: &str) -> Result<StereoRig, CameraFileError> {
    let doc = load(text)?;
    let mut left = opencv_camera(&doc, &["K1", "M1"], &["D1"])?;
    let mut right = opencv_camera(&doc, &["K2", "M2"], &["D2"])?;
    let (rkey, ry) = require(&doc, &["R"])?;
    let rm = matrix(ry, rkey)?;
    let rotation = match (rm.rows, rm.cols) {
        (3, 3) => mat3_from_rows(&rows3(&rm)),
        (3, 1) | (1, 3) => exp_so3(&Vector3::new(rm.data[0], rm.data[1], rm.data[2])),
        (r, c) => {
            return Err(CameraFileError::BadValue {
                key: "R".into(),
                reason: format!("expected 3×3 (or a 3-vector), got {r}×{c}"),
            })
        }
    };
    let (tkey, ty) = require(&doc, &["T"])?;
    let tm = matrix(ty, tkey)?;
    if tm.data.len() != 3 || (tm.rows != 1 && tm.cols != 1) {
        return Err(CameraFileError::BadValue {
            key: "T".into(),
            reason: format!("expected a 3-vector, got {}×{}", tm.rows, tm.cols),
        });
    }
    let translation = Vector3::new(tm.data[0], tm.data[1], tm.data[2]);
    if let (Some(r1), Some(r2), Some(p1), Some(p2)) = (
        shaped(&doc, &["R1"], 3, 3)?,
        shaped(&doc, &["R2"], 3, 3)?,
        shaped(&doc, &["P1"], 3, 4)?,
        shaped(&doc, &["P2"], 3, 4)?,
    ) {
        left.rectification = Some(rows3(&r1));
        left.projection = Some(rows34(&p1));
        right.rectification = Some(rows3(&r2));
        right.projection = Some(rows34(&p2));
    }
    let rig = StereoRig::new(left, right, rotation, translation);
    rig.validate()?;
    Ok(rig)
}

/// One camera from a ROS `camera_info` YAML (`image_width`, `image_height`, `camera_matrix`,
/// `distortion_model`, `distortion_coefficients`, optional `rectification_matrix`,
/// `projection_matrix`).
pub fn parse_ros_camera_info(text: &str) -> Result<PinholeCamera, CameraFileError> {
    let doc = load(text)?;
    let width = size(&doc, &["image_width"])?;
    let height = size(&doc, &["image_height"])?;
    let k = required_shaped(&doc, &["camera_matrix"], 3, 3)?;
    let model = match &doc["distortion_model"] {
        Yaml::String(s) => s.clone(),
        Yaml::BadValue | Yaml::Null => String::new(),
        other => {
            return Err(CameraFileError::BadValue {
                key: "distortion_model".into(),
                reason: format!("expected a string, got {}", shown(other)),
            })
        }
    };
    let d = match lookup(&doc, &["distortion_coefficients"]) {
        Some((key, y)) => Some(matrix(y, key)?),
        None => None,
    };
    let d_all_zero = d.as_ref().is_none_or(|m| m.data.iter().all(|v| *v == 0.0));
    match model.as_str() {
        "plumb_bob" | "rational_polynomial" => {}
        "" if d_all_zero => {}
        _ => return Err(CameraFileError::UnsupportedModel(crate::text::excerpt(&model))),
    }
    let mut cam = camera_from(width, height, &k, "camera_matrix", d.as_ref(), "distortion_coefficients")?;
    cam.rectification = shaped(&doc, &["rectification_matrix"], 3, 3)?.map(|m| rows3(&m));
    cam.projection = shaped(&doc, &["projection_matrix"], 3, 4)?.map(|m| rows34(&m));
    Ok(cam)
}

/// A stereo pair from the two ROS `camera_info` YAMLs of a calibrated stereo camera. The extrinsics
/// are recovered from the rectification matrices and the projection matrices' last column
/// (`P = K'[I | b]`, so `R = R2ᵀ R1`, `T = R2ᵀ (b2 − b1)`).
pub fn parse_ros_stereo(left_text: &str, right_text: &str) -> Result<StereoRig, CameraFileError> {
    stereo_from_rectified(parse_ros_camera_info(left_text)?, parse_ros_camera_info(right_text)?)
}

/// A stereo pair from two cameras that carry their rectification `R` and projection `P`
/// (as ROS `CameraInfo` does, e.g. the ones recorded in a session): `R = R2ᵀ R1`,
/// `T = R2ᵀ (b2 − b1)` with `P = K'[I | b]`.
pub fn stereo_from_rectified(
    left: PinholeCamera,
    right: PinholeCamera,
) -> Result<StereoRig, CameraFileError> {
    let need = |c: &PinholeCamera, which: &str| -> Result<RectProj, CameraFileError> {
        match (c.rectification, c.projection) {
            (Some(r), Some(p)) => Ok((r, p)),
            _ => Err(CameraFileError::MissingKey(format!(
                "rectification_matrix and projection_matrix ({which} camera)"
            ))),
        }
    };
    let (r1, p1) = need(&left, "left")?;
    let (r2, p2) = need(&right, "right")?;
    let offset = |p: &[[f64; 4]; 3], which: &str| -> Result<Vector3<f64>, CameraFileError> {
        if p[0][0] <= 0.0 || p[1][1] <= 0.0 {
            return Err(CameraFileError::BadValue {
                key: format!("projection_matrix ({which})"),
                reason: "focal lengths must be positive".into(),
            });
        }
        Ok(Vector3::new(p[0][3] / p[0][0], p[1][3] / p[1][1], p[2][3]))
    };
    let r1m = mat3_from_rows(&r1);
    let r2m = mat3_from_rows(&r2);
    let b = offset(&p2, "right")? - offset(&p1, "left")?;
    let rotation: Matrix3<f64> = r2m.transpose() * r1m;
    let translation = r2m.transpose() * b;
    let rig = StereoRig::new(left, right, rotation, translation);
    rig.validate()?;
    Ok(rig)
}

#[cfg(test)]
mod tests {
    use super::*;

    const OPENCV_MONO: &str = include_str!("../../tests/fixtures/calibration/opencv_mono.yaml");
    const OPENCV_STEREO: &str = include_str!("../../tests/fixtures/calibration/opencv_stereo.yaml");
    const ROS_LEFT: &str = include_str!("../../tests/fixtures/calibration/ros_left.yaml");
    const ROS_RIGHT: &str = include_str!("../../tests/fixtures/calibration/ros_right.yaml");

    #[test]
    fn opencv_mono() {
        let c = parse_opencv_camera(OPENCV_MONO).unwrap();
        assert_eq!((c.width, c.height), (640, 480));
        assert!((c.fx - 702.31).abs() < 1e-9 && (c.fy - 701.87).abs() < 1e-9);
        assert!((c.cx - 319.62).abs() < 1e-9 && (c.cy - 241.08).abs() < 1e-9);
        assert!((c.distortion.k1 + 0.1723).abs() < 1e-12 && (c.distortion.k3 - 0.0051).abs() < 1e-12);
        assert!(c.rectification.is_none());
        let info = c.camera_info();
        assert_eq!(info.k[0], 702.31);
        assert_eq!(info.p[3], 0.0);
    }

    #[test]
    fn opencv_short_keys_and_four_coefficients() {
        let text = "%YAML:1.0\nimage_width: 320\nimage_height: 240\nK: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 350., 0., 160., 0., 351., 120., 0., 0., 1. ]\nD: !!opencv-matrix\n   rows: 4\n   cols: 1\n   dt: d\n   data: [ -0.2, 0.05, 0., 0. ]\n";
        let c = parse_opencv_camera(text).unwrap();
        assert_eq!(c.width, 320);
        assert_eq!(c.distortion.k1, -0.2);
        assert_eq!(c.distortion.k3, 0.0);
    }

    #[test]
    fn opencv_stereo() {
        let rig = parse_opencv_stereo(OPENCV_STEREO).unwrap();
        assert!((rig.left.fx - 702.31).abs() < 1e-9);
        assert!((rig.right.fx - 699.85).abs() < 1e-9);
        assert!((rig.baseline() - 0.0900).abs() < 5e-4, "{}", rig.baseline());
        assert!(rig.right_from_left.translation.x < 0.0);
        assert!(rig.left.rectification.is_none());
        let (l, r) = rig.camera_infos().unwrap();
        assert!(r.p[3] < 0.0 && l.p[3] == 0.0);
    }

    #[test]
    fn ros_single_and_stereo_roundtrip() {
        let left = parse_ros_camera_info(ROS_LEFT).unwrap();
        assert_eq!((left.width, left.height), (640, 480));
        assert!(left.rectification.is_some() && left.projection.is_some());
        // The ROS files were written from the OpenCV stereo fixture's rectification, so the
        // recovered extrinsics must match the OpenCV file's R and T.
        let ros = parse_ros_stereo(ROS_LEFT, ROS_RIGHT).unwrap();
        let cv = parse_opencv_stereo(OPENCV_STEREO).unwrap();
        let dr = (ros.right_from_left.rotation - cv.right_from_left.rotation).amax();
        let dt = (ros.right_from_left.translation - cv.right_from_left.translation).amax();
        assert!(dr < 1e-6 && dt < 1e-6, "dr {dr:e} dt {dt:e}");
        // CameraInfo export uses the stored R/P unchanged.
        let (l, _) = ros.camera_infos().unwrap();
        assert_eq!(l.r[1], left.rectification.unwrap()[0][1]);
    }

    /// The "billion laughs": nine levels of nine aliases each, <512 bytes that a loader
    /// expanding aliases turns into 9^9 strings.
    pub(crate) fn alias_bomb() -> String {
        let mut s = String::from("%YAML:1.0\nimage_width: 640\nimage_height: 480\na0: &a0 [\"lol\"]\n");
        for i in 1..=9 {
            let refs = vec![format!("*a{}", i - 1); 9].join(",");
            s.push_str(&format!("a{i}: &a{i} [{refs}]\n"));
        }
        s
    }

    #[test]
    fn aliases_are_refused_before_anything_is_built() {
        // A single harmless alias is refused too: camera files never use them.
        let one = OPENCV_MONO.replace("image_height: 480", "h: &h 480\nimage_height: *h");
        assert_eq!(parse_opencv_camera(&one), Err(CameraFileError::Alias { line: 7 }));
        let bomb = alias_bomb();
        assert!(bomb.len() < 512, "{}", bomb.len());
        for e in [parse_opencv_stereo(&bomb).unwrap_err(), parse_opencv_camera(&bomb).unwrap_err()] {
            assert_eq!(e, CameraFileError::Alias { line: 5 }, "{e}");
            assert!(e.to_string().contains("aliases are not accepted"), "{e}");
        }
        assert!(matches!(parse_ros_camera_info(&alias_bomb()), Err(CameraFileError::Alias { .. })));
    }

    #[test]
    fn size_depth_and_node_bombs_are_refused() {
        let big = format!("{OPENCV_MONO}\n# {}\n", "x".repeat(MAX_YAML_BYTES));
        assert!(matches!(parse_opencv_camera(&big), Err(CameraFileError::TooLarge { .. })));
        // Block nesting is counted on the event stream; flow nesting (`[[[…`) also meets the
        // scanner's own limit of 255 levels, whichever comes first.
        let deep: String = (0..100).map(|i| format!("{}k{i}:\n", " ".repeat(i))).collect();
        let e = parse_opencv_camera(&deep).unwrap_err();
        assert_eq!(e, CameraFileError::TooDeep { max: MAX_YAML_DEPTH, line: MAX_YAML_DEPTH + 1 }, "{e}");
        let flow = format!("a: {}{}\n", "[".repeat(100_000), "]".repeat(100_000));
        let e = parse_opencv_camera(&flow).unwrap_err();
        assert!(
            matches!(&e, CameraFileError::TooDeep { .. })
                || matches!(&e, CameraFileError::Yaml(m) if m.contains("recursion limit")),
            "{e}"
        );
        let flat = format!("a: [{}]\n", vec!["1"; MAX_YAML_NODES + 1].join(","));
        assert!(flat.len() < MAX_YAML_BYTES);
        assert!(matches!(parse_opencv_camera(&flat), Err(CameraFileError::TooManyNodes { .. })));
        let two = format!("{OPENCV_MONO}\n---\na: 1\n");
        assert!(matches!(parse_opencv_camera(&two), Err(CameraFileError::SeveralDocuments { .. })));
        // The real files are well inside the bounds.
        for f in [OPENCV_MONO, OPENCV_STEREO, ROS_LEFT, ROS_RIGHT] {
            assert!(f.len() < MAX_YAML_BYTES / 16);
        }
    }

    #[test]
    fn bad_values_are_echoed_short() {
        let long = "z".repeat(100_000);
        let text = OPENCV_MONO.replace("image_width: 640", &format!("image_width: {long}"));
        let e = parse_opencv_camera(&text).unwrap_err().to_string();
        assert!(e.len() < 300 && e.contains("zzz…"), "{} bytes: {}", e.len(), crate::text::excerpt(&e));
    }

    #[test]
    fn import_errors_name_the_problem() {
        let e = parse_opencv_camera("%YAML:1.0\nimage_width: 640\nimage_height: 480\n").unwrap_err();
        assert_eq!(e.to_string(), "missing key `camera_matrix` or `K`");
        let e = parse_opencv_camera("%YAML:1.0\nimage_width: 640\nimage_height: 480\nK: !!opencv-matrix\n  rows: 3\n  cols: 3\n  dt: d\n  data: [1, 2, 3]\n").unwrap_err();
        assert!(e.to_string().contains("3 × 3 but data has 3 values"), "{e}");
        let e = parse_opencv_camera("a: [1, 2").unwrap_err();
        assert!(matches!(e, CameraFileError::Yaml(_)), "{e}");
        let e = parse_opencv_camera("- 1\n- 2\n").unwrap_err();
        assert_eq!(e, CameraFileError::NotAMapping);
        let fisheye = ROS_LEFT.replace("plumb_bob", "equidistant");
        assert_eq!(
            parse_ros_camera_info(&fisheye).unwrap_err(),
            CameraFileError::UnsupportedModel("equidistant".into())
        );
        let neg = OPENCV_MONO.replace("7.0231000000000000e+02", "-7.0231000000000000e+02");
        assert!(matches!(parse_opencv_camera(&neg), Err(CameraFileError::Camera(_))));
        let no_rect = ROS_RIGHT.replace("rectification_matrix", "rectification_matrix_x");
        let e = parse_ros_stereo(ROS_LEFT, &no_rect).unwrap_err();
        assert!(e.to_string().contains("right camera"), "{e}");
        let nan = OPENCV_MONO.replace("3.1962000000000000e+02", ".nan");
        assert!(parse_opencv_camera(&nan).unwrap_err().to_string().contains("non-finite"));
    }
}
