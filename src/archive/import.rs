//! Writing an external trajectory (CSV) as an archived session: the same MCAP layout as a
//! recording (`/<device>/tf` TFMessage in the `tracker` frame, `session` and `device.<name>`
//! metadata, ros2 profile, zstd chunks) plus the catalog rows of a complete session.
//!
//! CSV: a header line `t_s,<role>_x,<role>_y,<role>_z[,<role>_qw,<role>_qx,<role>_qy,<role>_qz]...`
//! for any of the roles thumb, index, middle, ring, little, wrist, object; metres and seconds;
//! empty lines and lines starting with `#` are ignored; a leading UTF-8 byte-order mark is
//! skipped. Times are seconds (relative, or Unix time): finite, at most [`MAX_ABS_TIME_SECS`]
//! in magnitude, increasing by at least [`MIN_STEP_SECS`] per row, spanning at most
//! [`MAX_SPAN_SECS`]. The file, its lines and its rows are bounded too ([`MAX_CSV_BYTES`],
//! [`MAX_LINE_BYTES`], [`MAX_ROWS`]).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use crate::catalog::{Catalog, CatalogError, NewSession, SessionState, StreamStats};
use crate::encoding::{
    CdrWriter, Header, Message, MessageType, TfMessage, TransformStamped, MESSAGE_ENCODING, SCHEMA_ENCODING,
};
use crate::paths::DataDir;
use crate::recognition::trajectory::{FINGERTIP_ROLES, OBJECT_ROLE, WRIST_ROLE};

/// The device name of imported tracker data.
pub const IMPORT_DEVICE: &str = "tracker";
/// Parent frame of the transforms (as the Liberty writes them).
pub const TRACKER_FRAME: &str = "tracker";

/// Errors of an import.
#[derive(Debug, thiserror::Error)]
pub enum TrajectoryImportError {
    #[error("{path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("{path} line {line}: {message}")]
    Csv { path: String, line: usize, message: String },
    #[error("{0}")]
    Invalid(String),
    #[error("MCAP write to {path} failed: {source}")]
    Mcap { path: String, source: mcap::McapError },
    #[error(transparent)]
    Catalog(#[from] CatalogError),
}

/// A parsed trajectory CSV.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TrajectoryCsv {
    pub t_s: Vec<f64>,
    pub positions: BTreeMap<String, Vec<[f64; 3]>>,
    /// Orientation w, x, y, z per role (only the roles with `_qw.._qz` columns).
    pub quaternions: BTreeMap<String, Vec<[f64; 4]>>,
}

/// Largest trajectory CSV read, bytes.
pub const MAX_CSV_BYTES: u64 = 256 << 20;
/// Longest line, bytes (a row of all 7 roles with quaternions is ~700 bytes).
pub const MAX_LINE_BYTES: usize = 4096;
/// Most samples (rows) in one file.
pub const MAX_ROWS: usize = 5_000_000;
/// Longest session an import may span, seconds (24 h).
pub const MAX_SPAN_SECS: f64 = 86_400.0;
/// Smallest step between rows, seconds: timestamps are integer nanoseconds and rates derived
/// from them (BIDS `SamplingFrequency`) must stay meaningful, so 1 µs (1 MHz) at most.
pub const MIN_STEP_SECS: f64 = 1e-6;
/// Largest |t_s|, seconds: relative times or Unix time (1e10 s is the year 2286); beyond this
/// an f64 no longer resolves microsecond steps.
pub const MAX_ABS_TIME_SECS: f64 = 1e10;

fn known_role(r: &str) -> bool {
    FINGERTIP_ROLES.contains(&r) || r == WRIST_ROLE || r == OBJECT_ROLE
}

/// Parses trajectory CSV text (see the module docs); `path` only names the file in errors.
pub fn parse_csv(text: &str, path: &str) -> Result<TrajectoryCsv, TrajectoryImportError> {
    use crate::input::excerpt;
    let err =
        |line: usize, message: String| TrajectoryImportError::Csv { path: path.to_string(), line, message };
    let mut lines = crate::input::strip_bom(text)
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'))
        .map(|(i, l)| {
            if l.len() > MAX_LINE_BYTES {
                Err(err(i, format!("line of {} bytes (at most {MAX_LINE_BYTES}): {:?}", l.len(), excerpt(l))))
            } else {
                Ok((i, l))
            }
        });
    let Some(first) = lines.next() else {
        return Err(err(1, "empty file: expected a header line starting with t_s".into()));
    };
    let (hline, header) = first?;
    let cols: Vec<&str> = header.split(',').map(str::trim).collect();
    if cols.first() != Some(&"t_s") {
        return Err(err(
            hline,
            format!("the first column must be t_s, found {:?}", excerpt(cols.first().unwrap_or(&""))),
        ));
    }
    let (map, mut out) = parse_header(&cols).map_err(|m| err(hline, m))?;
    for row in lines {
        let (line, l) = row?;
        if out.t_s.len() >= MAX_ROWS {
            return Err(err(line, format!("more than {MAX_ROWS} samples")));
        }
        let fields: Vec<&str> = l.split(',').map(str::trim).collect();
        if fields.len() != cols.len() {
            return Err(err(line, format!("{} fields, the header has {}", fields.len(), cols.len())));
        }
        let mut vals = Vec::with_capacity(fields.len());
        for (i, f) in fields.iter().enumerate() {
            let v: f64 = f
                .parse()
                .map_err(|_| err(line, format!("column {}: {:?} is not a number", cols[i], excerpt(f))))?;
            if !v.is_finite() {
                return Err(err(line, format!("column {}: {:?} is not finite", cols[i], excerpt(f))));
            }
            vals.push(v);
        }
        let t = vals[0];
        check_time(t, out.t_s.first().copied(), out.t_s.last().copied()).map_err(|m| err(line, m))?;
        out.t_s.push(t);
        let mut pos: BTreeMap<&str, [f64; 3]> = BTreeMap::new();
        let mut quat: BTreeMap<&str, [f64; 4]> = BTreeMap::new();
        for ((role, slot), v) in map.iter().zip(&vals[1..]) {
            if *slot < 3 {
                pos.entry(role).or_insert([0.0; 3])[*slot] = *v;
            } else {
                quat.entry(role).or_insert([0.0; 4])[*slot - 3] = *v;
            }
        }
        for (role, p) in pos {
            if let Some(v) = out.positions.get_mut(role) {
                v.push(p);
            }
        }
        for (role, q) in quat {
            let n = (q.iter().map(|c| c * c).sum::<f64>()).sqrt();
            if n < 1e-9 {
                return Err(err(line, format!("role {role:?}: zero quaternion")));
            }
            if let Some(v) = out.quaternions.get_mut(role) {
                v.push([q[0] / n, q[1] / n, q[2] / n, q[3] / n]);
            }
        }
    }
    if out.t_s.len() < 2 {
        return Err(err(hline, "fewer than two samples".into()));
    }
    Ok(out)
}

/// The header's columns after `t_s`: each as (role, slot), slot 0..3 the position x, y, z and
/// 3..7 the quaternion w, x, y, z; and the output with a series for every role it gives.
fn parse_header(cols: &[&str]) -> Result<(Vec<(String, usize)>, TrajectoryCsv), String> {
    use crate::input::excerpt;
    let mut map: Vec<(String, usize)> = Vec::with_capacity(cols.len());
    let mut seen: BTreeMap<String, [bool; 7]> = BTreeMap::new();
    for c in cols.iter().skip(1) {
        let Some((role, axis)) = c.rsplit_once('_') else {
            return Err(format!("column {:?} is not <role>_<x|y|z|qw|qx|qy|qz>", excerpt(c)));
        };
        if !known_role(role) {
            return Err(format!(
                "column {:?}: unknown role {:?} (thumb, index, middle, ring, little, wrist, object)",
                excerpt(c),
                excerpt(role)
            ));
        }
        let Some(slot) = ["x", "y", "z", "qw", "qx", "qy", "qz"].iter().position(|a| *a == axis) else {
            return Err(format!(
                "column {:?}: unknown axis {:?} (x, y, z, qw, qx, qy, qz)",
                excerpt(c),
                excerpt(axis)
            ));
        };
        let s = seen.entry(role.to_string()).or_default();
        if s[slot] {
            return Err(format!("column {c:?} appears twice"));
        }
        s[slot] = true;
        map.push((role.to_string(), slot));
    }
    let mut out = TrajectoryCsv::default();
    for (role, s) in &seen {
        if !(s[0] && s[1] && s[2]) {
            return Err(format!("role {role:?} needs all of {role}_x, {role}_y, {role}_z"));
        }
        let q = s[3..].iter().filter(|b| **b).count();
        if q != 0 && q != 4 {
            return Err(format!("role {role:?} needs all four of _qw, _qx, _qy, _qz or none"));
        }
        out.positions.insert(role.clone(), Vec::new());
        if q == 4 {
            out.quaternions.insert(role.clone(), Vec::new());
        }
    }
    if out.positions.is_empty() {
        return Err("no position column (<role>_x, _y, _z)".into());
    }
    Ok((map, out))
}

/// Seconds for a message: plain for everyday values, scientific for huge or tiny ones (the
/// plain form of 1e300 has 301 digits).
fn secs(t: f64) -> String {
    if t != 0.0 && !(1e-3..1e7).contains(&t.abs()) {
        format!("{t:e}")
    } else {
        format!("{t}")
    }
}

/// Checks one row's `t_s` against the first and the previous row's.
fn check_time(t: f64, first: Option<f64>, previous: Option<f64>) -> Result<(), String> {
    if t.abs() > MAX_ABS_TIME_SECS {
        return Err(format!(
            "t_s {} is beyond ±{MAX_ABS_TIME_SECS:e} s (seconds, relative or Unix time)",
            secs(t)
        ));
    }
    if let Some(p) = previous {
        if t <= p {
            return Err(format!("t_s {} does not increase (previous {})", secs(t), secs(p)));
        }
        if t - p < MIN_STEP_SECS {
            return Err(format!(
                "t_s {} is {:e} s after the previous row; steps must be at least {MIN_STEP_SECS:e} s",
                secs(t),
                t - p
            ));
        }
    }
    if let Some(f) = first {
        if t - f > MAX_SPAN_SECS {
            return Err(format!(
                "t_s {} is {:.0} s after the first row ({}); an import spans at most {MAX_SPAN_SECS} s (24 h)",
                secs(t),
                t - f,
                secs(f)
            ));
        }
    }
    Ok(())
}

/// What to import.
#[derive(Debug, Clone)]
pub struct ImportRequest<'a> {
    pub file: &'a Path,
    pub scenario: &'a str,
    pub subject: &'a str,
    pub labels: BTreeMap<String, String>,
    /// Fixed object position (metres) when the CSV has no object columns.
    pub object: Option<[f64; 3]>,
}

/// An imported session.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ImportReport {
    pub session: String,
    pub file: PathBuf,
    pub samples: usize,
    pub roles: Vec<String>,
    pub sha256: String,
    pub source_sha256: String,
}

/// Reads the CSV and writes the session (MCAP + catalog rows, state complete).
pub fn import_trajectory_csv(
    data: &DataDir,
    req: &ImportRequest<'_>,
) -> Result<ImportReport, TrajectoryImportError> {
    crate::labels::check(&req.labels).map_err(|e| TrajectoryImportError::Invalid(e.to_string()))?;
    let src = req.file.display().to_string();
    let io = |path: &Path| {
        let p = path.display().to_string();
        move |source| TrajectoryImportError::Io { path: p, source }
    };
    let text = crate::input::read_text_file(req.file, MAX_CSV_BYTES)
        .map_err(|e| TrajectoryImportError::Invalid(e.to_string()))?;
    let source_sha256 = super::sha256_file(req.file).map_err(io(req.file))?;
    let csv = parse_csv(&text, &src)?;
    if !csv.positions.contains_key(OBJECT_ROLE) && req.object.is_none() {
        return Err(TrajectoryImportError::Invalid(format!(
            "{src}: no object position: add object_x/_y/_z columns or give --object x,y,z"
        )));
    }
    if !csv.positions.keys().any(|r| r != OBJECT_ROLE) {
        return Err(TrajectoryImportError::Invalid(format!(
            "{src}: no hand role (thumb, index, middle, ring, little, wrist)"
        )));
    }
    if let Some(o) = req.object {
        if !o.iter().all(|v| v.is_finite()) {
            return Err(TrajectoryImportError::Invalid("--object must be finite".into()));
        }
    }
    let catalog = Catalog::open(&data.catalog())?;
    let scenario = catalog.ensure_scenario(req.scenario)?;
    let subject = catalog.ensure_subject(req.subject)?;
    let started_ns = crate::catalog::now_ns();
    let id = uuid::Uuid::now_v7().to_string();
    let rel = DataDir::session_rel_path(&id, started_ns);
    let path = data.root().join(&rel);
    if let Some(parent) = path.parent() {
        std::fs::create_dir_all(parent).map_err(io(parent))?;
    }
    let mut session_meta = BTreeMap::from([
        ("session_id".to_string(), id.clone()),
        ("scenario".to_string(), req.scenario.to_string()),
        ("subject".to_string(), req.subject.to_string()),
        ("started_ns".to_string(), started_ns.to_string()),
        ("graspdb_version".to_string(), env!("CARGO_PKG_VERSION").to_string()),
        ("labels".to_string(), serde_json::to_string(&req.labels).unwrap_or_default()),
        ("source".to_string(), "import".to_string()),
    ]);
    for (k, v) in &req.labels {
        session_meta.insert(format!("label.{k}"), v.clone());
    }
    if let Some(o) = req.object {
        session_meta.insert("object".to_string(), serde_json::json!(o).to_string());
    }
    let roles: Vec<String> = csv.positions.keys().cloned().collect();
    let spec = serde_json::json!({
        "imported_from": src,
        "source_sha256": source_sha256,
        "roles": roles,
        "units": "m",
        "samples": csv.t_s.len(),
        "object": req.object,
    });
    let device_meta = BTreeMap::from([
        ("name".to_string(), IMPORT_DEVICE.to_string()),
        ("kind".to_string(), "import".to_string()),
        ("model".to_string(), "imported trajectory".to_string()),
        ("serial".to_string(), String::new()),
        ("imported_from".to_string(), src.clone()),
        ("sha256".to_string(), source_sha256.clone()),
        ("spec".to_string(), spec.to_string()),
    ]);
    catalog.create_session(&NewSession {
        id: &id,
        scenario_id: scenario.id,
        subject_id: subject.id,
        labels: &req.labels,
        started_ns,
        mcap_path: &rel.to_string_lossy(),
    })?;
    let stats = match write_mcap(&path, &csv, started_ns, &session_meta, &device_meta) {
        Ok(s) => s,
        Err(e) => {
            let _ = catalog.fail_session(&id, crate::catalog::now_ns(), &e.to_string());
            return Err(e);
        }
    };
    let bytes = std::fs::metadata(&path).map(|m| m.len()).map_err(io(&path))?;
    let sha256 = super::sha256_file(&path).map_err(io(&path))?;
    let stopped_ns = stats.last_log_ns.unwrap_or(started_ns);
    let mut catalog = catalog;
    catalog.finish_session(&id, SessionState::Complete, stopped_ns, bytes, &sha256, &[stats], None)?;
    Ok(ImportReport { session: id, file: path, samples: csv.t_s.len(), roles, sha256, source_sha256 })
}

fn write_mcap(
    path: &Path,
    csv: &TrajectoryCsv,
    started_ns: u64,
    session_meta: &BTreeMap<String, String>,
    device_meta: &BTreeMap<String, String>,
) -> Result<StreamStats, TrajectoryImportError> {
    let shown = path.display().to_string();
    let mcap_err = |source| TrajectoryImportError::Mcap { path: shown.clone(), source };
    let file =
        File::create_new(path).map_err(|source| TrajectoryImportError::Io { path: shown.clone(), source })?;
    let mut writer = crate::encoding::mcap_write_options()
        .create(BufWriter::with_capacity(1 << 16, file))
        .map_err(mcap_err)?;
    let ty = MessageType::TfMessage;
    let schema =
        writer.add_schema(ty.name(), SCHEMA_ENCODING, ty.schema_text().as_bytes()).map_err(mcap_err)?;
    let topic = format!("/{IMPORT_DEVICE}/tf");
    let meta = BTreeMap::from([("device".to_string(), IMPORT_DEVICE.to_string())]);
    let channel = writer.add_channel(schema, &topic, MESSAGE_ENCODING, &meta).map_err(mcap_err)?;
    for (name, m) in [("session", session_meta), (format!("device.{IMPORT_DEVICE}").as_str(), device_meta)] {
        writer
            .write_metadata(&mcap::records::Metadata { name: name.to_string(), metadata: m.clone() })
            .map_err(mcap_err)?;
    }
    let t0 = csv.t_s.first().copied().unwrap_or(0.0);
    let mut stats = StreamStats {
        topic: topic.clone(),
        device: IMPORT_DEVICE.to_string(),
        message_type: ty.name().to_string(),
        ..StreamStats::default()
    };
    let mut cdr = CdrWriter::with_capacity(1024);
    for (i, t) in csv.t_s.iter().enumerate() {
        let stamp = started_ns.saturating_add(((t - t0) * 1e9).round().max(0.0) as u64);
        let transforms = csv
            .positions
            .iter()
            .filter_map(|(role, v)| {
                let p = v.get(i)?;
                let q =
                    csv.quaternions.get(role).and_then(|q| q.get(i)).copied().unwrap_or([1.0, 0.0, 0.0, 0.0]);
                Some(TransformStamped {
                    header: Header::new(stamp, TRACKER_FRAME),
                    child_frame_id: role.clone(),
                    translation_m: *p,
                    rotation_xyzw: [q[1], q[2], q[3], q[0]],
                })
            })
            .collect();
        cdr.reset();
        TfMessage { transforms }.encode(&mut cdr);
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: u32::try_from(i + 1).unwrap_or(u32::MAX),
            log_time: stamp,
            publish_time: stamp,
        };
        writer.write_to_known_channel(&header, cdr.as_bytes()).map_err(mcap_err)?;
        stats.messages += 1;
        stats.bytes += cdr.as_bytes().len() as u64;
        stats.first_log_ns.get_or_insert(stamp);
        stats.last_log_ns = Some(stamp);
    }
    writer.finish().map_err(mcap_err)?;
    let mut inner = writer.into_inner();
    use std::io::Write;
    inner.flush().map_err(|source| TrajectoryImportError::Io { path: shown.clone(), source })?;
    inner.get_ref().sync_all().map_err(|source| TrajectoryImportError::Io { path: shown.clone(), source })?;
    Ok(stats)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_errors_name_the_line() {
        let e = parse_csv("t_s,index_x,index_y,index_z\n0,0,0,0\n0.1,1,x,0\n", "f.csv").err();
        assert!(matches!(e, Some(TrajectoryImportError::Csv { line: 3, .. })), "{e:?}");
        let e = parse_csv("t_s,index_x,index_y\n0,0,0\n", "f.csv").err();
        assert!(matches!(e, Some(TrajectoryImportError::Csv { line: 1, .. })), "{e:?}");
        let e = parse_csv("t_s,foot_x,foot_y,foot_z\n", "f.csv").err();
        assert!(matches!(e, Some(TrajectoryImportError::Csv { line: 1, .. })), "{e:?}");
        let e = parse_csv("t_s,index_x,index_y,index_z\n0,0,0,0\n0,1,1,1\n", "f.csv").err();
        assert!(matches!(e, Some(TrajectoryImportError::Csv { line: 3, .. })), "{e:?}");
        let e = parse_csv("t_s,index_x,index_y,index_z\n0,0,0,0\n0.1,1,1\n", "f.csv").err();
        assert!(matches!(e, Some(TrajectoryImportError::Csv { line: 3, .. })), "{e:?}");
    }

    fn csv_message(text: &str) -> (usize, String) {
        match parse_csv(text, "f.csv") {
            Err(TrajectoryImportError::Csv { line, message, .. }) => (line, message),
            other => panic!("expected a CSV error, got {other:?}"),
        }
    }

    #[test]
    fn time_range_and_steps_are_bounded() {
        const H: &str = "t_s,index_x,index_y,index_z\n";
        let (line, m) = csv_message(&format!("{H}0,0,0,0\n1e300,0,0,0\n"));
        assert_eq!(line, 3);
        assert!(m.contains("beyond"), "{m}");
        let (line, m) = csv_message(&format!("{H}-1e18,0,0,0\n0,0,0,0\n"));
        assert_eq!(line, 2);
        assert!(m.contains("beyond"), "{m}");
        let (line, m) = csv_message(&format!("{H}0,0,0,0\n1e-15,0,0,0\n"));
        assert_eq!(line, 3);
        assert!(m.contains("steps must be at least 1e-6 s"), "{m}");
        let (line, m) = csv_message(&format!("{H}# c\n0,0,0,0\n1,0,0,0\n90000,0,0,0\n"));
        assert_eq!(line, 5);
        assert!(m.contains("at most 86400 s"), "{m}");
        // Unix time and a negative start are fine when the steps and the span are.
        let c = parse_csv(&format!("{H}1766257200.0,0,0,0\n1766257200.004,0,0,0\n"), "f.csv").unwrap();
        assert_eq!(c.t_s.len(), 2);
        let c = parse_csv(&format!("{H}-0.5,0,0,0\n-0.49999,0,0,0\n86399.5,0,0,0\n"), "f.csv").unwrap();
        assert_eq!(c.t_s.len(), 3);
    }

    #[test]
    fn a_byte_order_mark_is_skipped() {
        let c = parse_csv("\u{feff}t_s,index_x,index_y,index_z\n0,1,2,3\n0.5,4,5,6\n", "f.csv").unwrap();
        assert_eq!(c.t_s, vec![0.0, 0.5]);
        assert_eq!(c.positions["index"][1], [4.0, 5.0, 6.0]);
    }

    #[test]
    fn huge_fields_are_refused_with_a_short_excerpt() {
        let field = "9".repeat(10 << 20) + "x";
        let (line, m) = csv_message(&format!("t_s,index_x,index_y,index_z\n0,0,0,0\n0.1,{field},0,0\n"));
        assert_eq!(line, 3);
        assert!(m.len() < 200 && m.contains("999…"), "{} bytes", m.len());
        let (line, m) = csv_message("t_s,index_x,index_y,index_z\n0,0,0,0\n0.1,1e,0,0\n");
        assert_eq!((line, m.as_str()), (3, "column index_x: \"1e\" is not a number"));
        let wide = format!("t_s,{}\n", "z".repeat(10_000));
        let (line, m) = csv_message(&wide);
        assert_eq!(line, 1);
        assert!(m.len() < 200, "{m}");
    }

    #[test]
    fn csv_parses_positions_and_quaternions() {
        let text = "# comment\nt_s,index_x,index_y,index_z,index_qw,index_qx,index_qy,index_qz\n0,1,2,3,2,0,0,0\n0.5,4,5,6,1,0,0,0\n";
        let c = parse_csv(text, "f.csv").ok();
        let c = c.as_ref();
        assert_eq!(c.map(|c| c.t_s.clone()), Some(vec![0.0, 0.5]));
        assert_eq!(c.map(|c| c.positions["index"][1]), Some([4.0, 5.0, 6.0]));
        assert_eq!(c.map(|c| c.quaternions["index"][0]), Some([1.0, 0.0, 0.0, 0.0]));
    }
}
