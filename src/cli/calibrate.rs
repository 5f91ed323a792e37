//! `graspdb calibrate tracker-camera` and `graspdb calibrations list | show | invalidate`.

use std::path::{Path, PathBuf};

use clap::{Args, Subcommand};

use super::Output;
use crate::catalog::Catalog;
use crate::paths::{format_utc, DataDir};
use crate::workflows::tracker_camera::Outcome;

#[derive(Debug, Subcommand)]
pub enum CalibrateCommand {
    /// Tracker -> stereo camera extrinsics by Arun's method, from point correspondences
    /// (`--points`) or a recorded calibration session (`--session`).
    TrackerCamera(TrackerCameraArgs),
    /// Draw the tracker stations of a session into one of its camera frames (PNG), through
    /// the calibration in force for it, to see that the calibration is right.
    Project(ProjectArgs),
    /// A subject's glove ranges: stream while the hand opens fully and makes a fist.
    Glove(GloveArgs),
}

#[derive(Debug, Args)]
pub struct GloveArgs {
    /// Subject code (registered if new); the range is stored for this subject.
    #[arg(long)]
    pub subject: String,
    /// The glove device of the config (default: the first `glove5dt`).
    #[arg(long)]
    pub device: Option<String>,
    /// How long to capture; open the hand fully and make a fist, several times.
    #[arg(long, default_value = "6s", value_parser = humantime::parse_duration)]
    pub duration: std::time::Duration,
}

#[derive(Debug, Args)]
#[command(group(clap::ArgGroup::new("input").required(true).args(["points", "session"])))]
pub struct TrackerCameraArgs {
    /// Correspondences CSV: `tracker_x,tracker_y,tracker_z,left_u,left_v,right_u,right_v`
    /// (metres, pixels) or `tracker_x,tracker_y,tracker_z,camera_x,camera_y,camera_z`.
    #[arg(long)]
    pub points: Option<PathBuf>,
    /// A recorded calibration session (id or unique prefix): the taped marker station held
    /// still at several positions in view of both cameras (`record --label scene=wand` on
    /// the emulated devices).
    #[arg(long)]
    pub session: Option<String>,
    /// Tracker station (role) of the taped marker, with `--session`.
    #[arg(long, default_value = "object")]
    pub station: String,
    /// Left and right camera devices of the session (default: told apart by their CameraInfo).
    #[arg(long, requires = "right")]
    pub left: Option<String>,
    #[arg(long, requires = "left")]
    pub right: Option<String>,
    /// Stereo model: OpenCV FileStorage YAML with K1 D1 K2 D2 R T image_width image_height
    /// (T metres, right camera from left); {C} is the left camera. Required with `--points`;
    /// with `--session` the session's recorded CameraInfo is used when absent.
    #[arg(long)]
    pub stereo: Option<PathBuf>,
    /// Marker speed below which it counts as still, m/s (with `--session`).
    #[arg(long, default_value_t = 0.01)]
    pub still_speed: f64,
    /// Shortest still interval used, seconds (with `--session`).
    #[arg(long, default_value_t = 0.3)]
    pub min_still: f64,
    /// Name of the camera rig the calibration belongs to.
    #[arg(long, default_value = "stereo")]
    pub device: String,
    /// Reject outlier correspondences by RANSAC with this 3D residual threshold (metres).
    #[arg(long)]
    pub ransac_threshold_m: Option<f64>,
    /// Plain Arun (SVD) only: skip the pose refinement on the pixel reprojection error.
    #[arg(long)]
    pub no_refine_pose: bool,
    /// Subset sizes of the AE-vs-N table.
    #[arg(long, value_delimiter = ',', default_values_t = [7usize, 10, 13, 15])]
    pub error_vs_n: Vec<usize>,
    /// Random subsets per N in the AE-vs-N table.
    #[arg(long, default_value_t = 50)]
    pub draws: usize,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Compute and print, but store nothing.
    #[arg(long)]
    pub dry_run: bool,
}

#[derive(Debug, Subcommand)]
pub enum CalibrationsCommand {
    /// Stored calibrations, newest first.
    List {
        #[arg(long)]
        kind: Option<String>,
    },
    /// One calibration with its full parameters, inputs and figures.
    Show { id: i64 },
    /// Take a calibration out of force (it stays stored).
    Invalidate { id: i64 },
}

/// A text input file of at most `max_bytes` (the parser's own bound: larger is refused unread).
fn read(path: &Path, max_bytes: usize) -> anyhow::Result<String> {
    Ok(crate::input::read_text_file(path, max_bytes as u64)?)
}

pub fn run(
    cmd: &CalibrateCommand,
    data: &DataDir,
    config: Option<&Path>,
    out: &Output,
) -> anyhow::Result<()> {
    match cmd {
        CalibrateCommand::TrackerCamera(args) => tracker_camera(args, data, out),
        CalibrateCommand::Project(args) => project(args, data, out),
        CalibrateCommand::Glove(args) => glove(args, data, config, out),
    }
}

fn glove(args: &GloveArgs, data: &DataDir, config: Option<&Path>, out: &Output) -> anyhow::Result<()> {
    use crate::capture::glove::FINGERS;
    use crate::workflows::glove::{calibrate_glove, GloveError, GloveRequest};

    let config = crate::config::Config::load(config)?;
    let mut catalog = Catalog::open(&data.catalog())?;
    let req =
        GloveRequest { subject: args.subject.clone(), device: args.device.clone(), duration: args.duration };
    let c = calibrate_glove(&config, &mut catalog, &req, |name| {
        if !out.json {
            eprintln!(
                "calibrating {name} for {}: open the hand fully, then make a fist; repeat for {} s",
                args.subject,
                args.duration.as_secs()
            );
        }
    })
    .map_err(|e| match e {
        // the catalog's own error, so the exit code tells what it was
        GloveError::Catalog(e) => anyhow::Error::from(e),
        e => e.into(),
    })?;
    let (r, stored) = (&c.recording, &c.stored);
    out.emit(stored, || {
        let mut s = format!("{} for {}: {} samples\n  finger  min  max\n", r.device, args.subject, r.samples);
        for (i, f) in FINGERS.iter().enumerate() {
            s.push_str(&format!("  {f:<6} {:>4} {:>4}\n", r.min[i], r.max[i]));
        }
        s.push_str(&format!(
            "stored as calibration {} (v{}), applied to this subject's next sessions\n",
            stored.id, stored.version
        ));
        s
    })
}

fn tracker_camera(args: &TrackerCameraArgs, data: &DataDir, out: &Output) -> anyhow::Result<()> {
    use crate::archive::calibration::SessionCalibrationOptions;
    use crate::calibration::session::SessionCalibrationParams;
    use crate::workflows::tracker_camera::{Input, Request};
    let input = match (&args.points, &args.session) {
        (Some(p), _) => Input::Csv {
            text: read(p, crate::calibration::procedure::MAX_CSV_BYTES)?,
            source: p.display().to_string(),
        },
        (None, Some(id)) => Input::Session {
            id: id.clone(),
            options: SessionCalibrationOptions {
                station: args.station.clone(),
                left: args.left.clone(),
                right: args.right.clone(),
                params: SessionCalibrationParams {
                    still_speed_m_s: args.still_speed,
                    min_still_s: args.min_still,
                    ..Default::default()
                },
                ..Default::default()
            },
        },
        (None, None) => anyhow::bail!("give --points FILE or --session ID"),
    };
    let stereo = match &args.stereo {
        Some(p) => Some((read(p, crate::calibration::import::MAX_YAML_BYTES)?, p.display().to_string())),
        None => None,
    };
    let request = Request {
        input,
        stereo,
        device: args.device.clone(),
        ransac_threshold_m: args.ransac_threshold_m,
        refine_pose: !args.no_refine_pose,
        error_vs_n: args.error_vs_n.clone(),
        draws: args.draws,
        seed: args.seed,
        dry_run: args.dry_run,
    };
    let mut catalog = Catalog::open(&data.catalog())?;
    let outcome = crate::workflows::tracker_camera::tracker_camera(data, &mut catalog, &request)?;
    out.emit(&outcome, || text(&outcome, args))
}

fn text(doc: &Outcome, args: &TrackerCameraArgs) -> String {
    let r = &doc.result;
    let mut s = String::new();
    if let Some(sc) = &doc.session {
        s.push_str(&format!(
            "session file {}: station `{}` on {}, cameras {} / {} ({} / {} frames)\n",
            sc.file, sc.station, sc.tracker_topic, sc.left_topic, sc.right_topic, sc.frames[0], sc.frames[1]
        ));
        s.push_str(&format!("{} still positions, {} used:\n", sc.stills.len(), sc.correspondences.len()));
        for (k, st) in sc.stills.iter().enumerate() {
            let span = (st.end_ns.saturating_sub(st.start_ns)) as f64 * 1e-9;
            match (&st.correspondence, &st.rejected) {
                (Some(c), _) => s.push_str(&format!(
                    "  {:>3}  {:.2} s still, {}/{} pairs, tracker ({:.4}, {:.4}, {:.4}) m, left ({:.1}, {:.1}) px\n",
                    k + 1, span, st.pairs_found, st.pairs_tried, c.tracker[0], c.tracker[1], c.tracker[2], c.left[0], c.left[1]
                )),
                (None, reason) => s.push_str(&format!(
                    "  {:>3}  {:.2} s still, rejected: {}\n",
                    k + 1, span, reason.as_deref().unwrap_or("?")
                )),
            }
        }
        s.push('\n');
    }
    s.push_str(&format!("stereo model: {}\n", doc.stereo_source));
    s.push_str("camera_from_tracker (p_camera = R p_tracker + t)\nR =\n");
    for row in r.rotation {
        s.push_str(&format!("  [{:>10.6} {:>10.6} {:>10.6}]\n", row[0], row[1], row[2]));
    }
    let q = r.quaternion;
    s.push_str(&format!("q (w x y z) = {:.6} {:.6} {:.6} {:.6}\n", q[0], q[1], q[2], q[3]));
    let t = r.translation;
    s.push_str(&format!("t = {:.4} {:.4} {:.4} m\n", t[0], t[1], t[2]));
    s.push_str(&format!(
        "reprojection error: AE {:.3} px, SD {:.3} px (left); {:.3} / {:.3} px (right); {} points",
        r.mean_error_px, r.sd_error_px, r.mean_error_right_px, r.sd_error_right_px, r.n_points
    ));
    if !r.rejected.is_empty() {
        s.push_str(&format!(", rejected by RANSAC: {:?}", r.rejected));
    }
    s.push_str(&format!(
        "\nmethod: {}\n\n   N   AE px   SD px\n",
        if args.no_refine_pose { "Arun (SVD)" } else { "Arun (SVD) + pose refinement" }
    ));
    for row in &r.error_vs_n {
        s.push_str(&format!("{:>4} {:>7.3} {:>7.3}\n", row.n, row.mean_px, row.sd_px));
    }
    match &doc.calibration {
        Some(c) => s.push_str(&format!(
            "\nstored as calibration {} ({} v{}), in force for new sessions\n",
            c.id, c.device, c.version
        )),
        None => s.push_str("\n(dry run: nothing stored)\n"),
    }
    s
}

pub fn run_calibrations(cmd: &CalibrationsCommand, data: &DataDir, out: &Output) -> anyhow::Result<()> {
    let catalog = Catalog::open(&data.catalog())?;
    match cmd {
        CalibrationsCommand::List { kind } => {
            let list = catalog.list_calibrations(kind.as_deref())?;
            out.emit(&list, || {
                if list.is_empty() {
                    return "no calibrations\n".into();
                }
                let mut s = format!(
                    "{:>5}  {:<16} {:<10} {:<8} {:>4}  {:<6} {:<24}  {}\n",
                    "id", "kind", "device", "subject", "ver", "valid", "created (UTC)", "quality"
                );
                for c in &list {
                    let quality = c
                        .quality
                        .get("mean_error_px")
                        .and_then(|v| v.as_f64())
                        .map_or(String::new(), |ae| format!("AE {ae:.2} px"));
                    s.push_str(&format!(
                        "{:>5}  {:<16} {:<10} {:<8} {:>4}  {:<6} {:<24}  {}\n",
                        c.id,
                        c.kind,
                        c.device,
                        c.subject.as_deref().unwrap_or("-"),
                        c.version,
                        c.valid,
                        format_utc(c.created_ns),
                        quality
                    ));
                }
                s
            })
        }
        CalibrationsCommand::Show { id } => {
            let c = catalog.calibration(*id)?;
            out.emit(&c, || serde_json::to_string_pretty(&c).map(|t| t + "\n").unwrap_or_default())
        }
        CalibrationsCommand::Invalidate { id } => {
            catalog.invalidate_calibration(*id)?;
            let c = catalog.calibration(*id)?;
            out.emit(&c, || format!("calibration {id} is no longer in force\n"))
        }
    }
}

#[derive(Debug, Args)]
pub struct ProjectArgs {
    /// Session id (or unique prefix).
    pub session: String,
    /// The tracker_camera calibration to draw through (default: the one in force for the session).
    #[arg(long)]
    pub calibration: Option<i64>,
    /// Camera device of the session (default: the left camera of the stereo pair).
    #[arg(long)]
    pub camera: Option<String>,
    /// Frame time, seconds from the camera's first frame (default: the middle frame).
    #[arg(long)]
    pub time: Option<f64>,
    /// Marker station (role) whose projection is compared with the detected marker.
    #[arg(long, default_value = "object")]
    pub station: String,
    /// Output PNG (default: `<session>-projection.png` in the current directory).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

fn project(args: &ProjectArgs, data: &DataDir, out: &Output) -> anyhow::Result<()> {
    use crate::workflows::projection::{project, ProjectionError, ProjectionRequest};
    if let Some(s) = args.time.filter(|s| !(s.is_finite() && *s >= 0.0)) {
        anyhow::bail!("--time {s}: expected seconds ≥ 0");
    }
    let catalog = Catalog::open(&data.catalog())?;
    let req = ProjectionRequest {
        session: args.session.clone(),
        calibration: args.calibration,
        camera: args.camera.clone(),
        time_s: args.time,
        station: args.station.clone(),
        out: args.out.clone(),
    };
    let doc = project(data, &catalog, &req).map_err(|e| match e {
        // the catalog's own error, so the exit code tells what it was
        ProjectionError::Catalog(e) => anyhow::Error::from(e),
        e @ ProjectionError::NoCalibration { .. } => anyhow::anyhow!("{e}; pass --calibration ID"),
        e => e.into(),
    })?;
    out.emit(&doc, || {
        let mut s = format!(
            "{}: {} at {:.2} s through calibration {} (tracker sample {:+.1} ms away)\n",
            doc.png, doc.camera, doc.frame_time_s, doc.calibration, doc.tracker_offset_ms
        );
        for st in &doc.stations {
            match st.pixel {
                Some(p) => s.push_str(&format!("  {:<8} ({:7.1}, {:7.1}) px\n", st.role, p[0], p[1])),
                None => s.push_str(&format!("  {:<8} behind the camera\n", st.role)),
            }
        }
        match (doc.marker_detected_px, doc.marker_error_px) {
            (Some(d), Some(e)) => s.push_str(&format!(
                "marker detected at ({:.1}, {:.1}) px, {e:.2} px from the `{}` station's projection\n",
                d[0], d[1], args.station
            )),
            _ => s.push_str("no marker detected in this frame\n"),
        }
        s
    })
}
