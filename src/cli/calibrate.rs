//! `graspdb calibrate tracker-camera` and `graspdb calibrations list | show | invalidate`.

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::{Args, Subcommand};
use serde::Serialize;

use super::Output;
use crate::calibrate::Outcome;
use crate::catalog::{Catalog, NewCalibration};
use crate::paths::{format_utc, DataDir};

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
    use crate::capture::glove::{emulator_and_port, FINGERS, GLOVE_RANGE};
    use crate::config::{Config, DeviceKind};
    use firmware_host::glove5dt::calibration::GloveRange;
    use firmware_host::glove5dt::codec::Event;
    use firmware_host::glove5dt::driver::GloveDriver;

    let config = Config::load(config)?;
    let (name, cfg) = config
        .devices
        .iter()
        .find_map(|d| match &d.kind {
            DeviceKind::Glove5dt(g) if args.device.as_deref().is_none_or(|n| n == d.name) => {
                Some((d.name.clone(), g))
            }
            _ => None,
        })
        .ok_or_else(|| {
            anyhow::anyhow!("no glove5dt device {} in the config", args.device.as_deref().unwrap_or(""))
        })?;
    let motion = firmware_host::motion::MotionConfig::default();
    let (_emulator, port) = emulator_and_port(&name, cfg, &motion)?;
    let mut driver = GloveDriver::open(&port, cfg.baud).with_context(|| port.clone())?;
    driver.configure().with_context(|| format!("{port}: info block"))?;
    driver.start().with_context(|| format!("{port}: start streaming"))?;
    if !out.json {
        eprintln!(
            "calibrating {name} for {}: open the hand fully, then make a fist; repeat for {} s",
            args.subject,
            args.duration.as_secs()
        );
    }
    let deadline = std::time::Instant::now() + args.duration;
    let mut samples = Vec::new();
    let mut events = Vec::new();
    while std::time::Instant::now() < deadline {
        events.clear();
        driver.read_events(&mut events).with_context(|| format!("{port}: read"))?;
        samples.extend(events.iter().filter_map(|e| match e {
            Event::Sample(s) => Some(s.fingers),
            _ => None,
        }));
    }
    if let Err(e) = driver.stop() {
        tracing::warn!("stopping the glove stream: {e}");
    }
    let n = samples.len();
    let range = GloveRange::learn(samples).context("glove calibration failed, nothing stored")?;
    let mut catalog = Catalog::open(&data.catalog())?;
    let subject = catalog.ensure_subject(&args.subject)?;
    let params = serde_json::json!({ "min": range.min, "max": range.max, "fingers": FINGERS });
    let inputs =
        serde_json::json!({ "samples": n, "duration_secs": args.duration.as_secs_f64(), "port": port });
    let quality = serde_json::json!({ "span": range.max.iter().zip(range.min).map(|(a, b)| a.saturating_sub(b)).collect::<Vec<_>>() });
    let stored = catalog.add_calibration(&NewCalibration {
        kind: GLOVE_RANGE,
        device: &name,
        subject_id: Some(subject.id),
        params: &params,
        inputs: &inputs,
        quality: &quality,
    })?;
    out.emit(&stored, || {
        let mut s = format!("{name} for {}: {n} samples\n  finger  min  max\n", args.subject);
        for (i, f) in FINGERS.iter().enumerate() {
            s.push_str(&format!("  {f:<6} {:>4} {:>4}\n", range.min[i], range.max[i]));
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
    use crate::calibrate::{Input, Request};
    use crate::calibration::session::SessionCalibrationParams;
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
    let outcome = crate::calibrate::tracker_camera(data, &mut catalog, &request)?;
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

/// One station drawn.
#[derive(Debug, Serialize)]
struct ProjectedStation {
    role: String,
    tracker_m: [f64; 3],
    /// None when it falls behind the camera.
    pixel: Option<[f64; 2]>,
}

#[derive(Debug, Serialize)]
struct Projection {
    session: String,
    calibration: i64,
    camera: String,
    frame_time_s: f64,
    /// Time from the frame to the tracker sample drawn, ms.
    tracker_offset_ms: f64,
    png: String,
    stations: Vec<ProjectedStation>,
    /// The bright marker found in the frame, if any, and its distance from the marker
    /// station's projection: a direct check of the calibration.
    marker_detected_px: Option<[f64; 2]>,
    marker_error_px: Option<f64>,
}

/// Distinct colours per station, in `ROLES` order (thumb … object).
const STATION_COLOURS: [[u8; 3]; 7] = [
    [255, 80, 80],
    [255, 170, 0],
    [240, 240, 0],
    [80, 220, 80],
    [0, 200, 255],
    [255, 0, 255],
    [255, 255, 255],
];

fn project(args: &ProjectArgs, data: &DataDir, out: &Output) -> anyhow::Result<()> {
    use crate::archive::calibration::{camera_by_name, load_frames, read_cameras, stereo_pair};
    use crate::archive::trajectory::read_trajectory;
    use crate::calibration::serde_mat::mat3_from_rows;
    use crate::calibration::session::nearest_sample;
    use crate::calibration::{detect_marker, GrayImage, MarkerParams, RigidTransform, StereoRig};
    use crate::capture::TRACKER_CAMERA;
    use crate::recognition::posture::draw::{draw_polygon, draw_text};
    use crate::recognition::posture::RgbImage;
    use nalgebra::Vector3;

    let catalog = Catalog::open(&data.catalog())?;
    let session = catalog.session(&args.session)?;
    let calibration = match args.calibration {
        Some(id) => catalog.calibration(id)?,
        None => catalog
            .session_calibrations(&session.id)?
            .into_iter()
            .filter(|c| c.kind == TRACKER_CAMERA)
            .max_by_key(|c| c.id)
            .ok_or_else(|| {
                anyhow::anyhow!(
                    "session {} was recorded with no tracker_camera calibration in force; pass --calibration ID",
                    session.id
                )
            })?,
    };
    anyhow::ensure!(
        calibration.kind == TRACKER_CAMERA,
        "calibration {} is a {}, not a {TRACKER_CAMERA}",
        calibration.id,
        calibration.kind
    );
    let bad = |what: &str| anyhow::anyhow!("calibration {}: {what} missing or malformed", calibration.id);
    let x = calibration.params.get("camera_from_tracker").ok_or_else(|| bad("camera_from_tracker"))?;
    let rows: [[f64; 3]; 3] = serde_json::from_value(x.get("rotation").cloned().unwrap_or_default())
        .map_err(|_| bad("rotation"))?;
    let t: [f64; 3] = serde_json::from_value(x.get("translation").cloned().unwrap_or_default())
        .map_err(|_| bad("translation"))?;
    let rig: StereoRig =
        serde_json::from_value(calibration.params.get("stereo").cloned().unwrap_or_default())
            .map_err(|_| bad("stereo"))?;
    let left_from_tracker = RigidTransform::new(mat3_from_rows(&rows), Vector3::from(t));

    let path = data.resolve(&session.mcap_path);
    let (cams, _) = read_cameras(&path)?;
    let cam = match &args.camera {
        Some(name) => camera_by_name(&cams, name).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?,
        None => match stereo_pair(&cams, None, None) {
            Ok((l, _)) => l,
            Err(e) => {
                cams.first().ok_or_else(|| anyhow::anyhow!("{}: no camera frames ({e})", path.display()))?
            }
        },
    };
    let (pinhole, cam_from_tracker) = if cam.is_right_of_pair() {
        (rig.right.clone(), rig.right_from_left.compose(&left_from_tracker))
    } else {
        (rig.left.clone(), left_from_tracker)
    };
    let t0 = cam.frames.first().map(|f| f.stamp_ns).unwrap_or(0);
    let stamps: Vec<u64> = cam.frames.iter().map(|f| f.stamp_ns).collect();
    let k = match args.time {
        Some(s) if s.is_finite() && s >= 0.0 => nearest_sample(&stamps, t0 + (s * 1e9) as u64).unwrap_or(0),
        Some(s) => anyhow::bail!("--time {s}: expected seconds ≥ 0"),
        None => stamps.len() / 2,
    };
    let at = *cam.frames.get(k).ok_or_else(|| anyhow::anyhow!("{}: no frame {k}", cam.image_topic))?;
    let stamp = &at.stamp_ns;
    let frame = load_frames(&path, &[(cam.image_topic.as_str(), at.index)])?
        .remove(&(cam.image_topic.clone(), at.index))
        .ok_or_else(|| anyhow::anyhow!("{} frame {k} is not in the file", cam.image_topic))?;
    let decoded = image::load_from_memory(&frame.data)
        .with_context(|| format!("{} frame {k} does not decode", cam.image_topic))?
        .to_rgb8();
    let mut img = RgbImage {
        width: decoded.width() as usize,
        height: decoded.height() as usize,
        data: decoded.into_raw(),
    };

    let traj = read_trajectory(&path, None)?;
    let ts: Vec<u64> = traj.trajectory.t_s.iter().map(|s| traj.t0_ns + (s * 1e9).round() as u64).collect();
    let i = nearest_sample(&ts, *stamp)
        .ok_or_else(|| anyhow::anyhow!("{}: no tracker samples", path.display()))?;
    let mut stations = Vec::new();
    for (role, positions) in &traj.trajectory.roles {
        let p = positions[i];
        let in_cam = cam_from_tracker.apply(&Vector3::from(p));
        let pixel = pinhole.project(&in_cam).ok().map(|uv| [uv.x, uv.y]);
        stations.push(ProjectedStation { role: role.clone(), tracker_m: p, pixel });
    }
    // The detected marker first (white cross), then each station as a coloured ring + label.
    let grey: Vec<u8> = img
        .data
        .chunks_exact(3)
        .map(|c| ((u16::from(c[0]) * 77 + u16::from(c[1]) * 150 + u16::from(c[2]) * 29) >> 8) as u8)
        .collect();
    let detected = GrayImage::new(img.width, img.height, &grey)
        .ok()
        .and_then(|g| detect_marker(&g, &MarkerParams::default()).ok())
        .map(|d| [d.u, d.v]);
    if let Some([u, v]) = detected {
        draw_polygon(&mut img, &[[u - 12.0, v], [u + 12.0, v]], [0, 0, 0]);
        draw_polygon(&mut img, &[[u, v - 12.0], [u, v + 12.0]], [0, 0, 0]);
    }
    let roles = firmware_host::motion::ROLES;
    for s in &stations {
        let Some([u, v]) = s.pixel else { continue };
        let colour =
            roles.iter().position(|r| *r == s.role).map_or(STATION_COLOURS[6], |k| STATION_COLOURS[k]);
        for radius in [7.0, 8.0] {
            let ring: Vec<[f64; 2]> = (0..32)
                .map(|k| {
                    let a = k as f64 * std::f64::consts::TAU / 32.0;
                    [u + radius * a.cos(), v + radius * a.sin()]
                })
                .collect();
            draw_polygon(&mut img, &ring, colour);
        }
        if u >= 0.0 && v >= 0.0 {
            draw_text(
                &mut img,
                u as usize + 10,
                (v as usize).saturating_sub(3),
                &s.role.to_uppercase(),
                colour,
                1,
            );
        }
    }
    let legend = format!(
        "CALIBRATION {}  {}  T {:.2} S",
        calibration.id,
        cam.device.trim_start_matches('/').to_uppercase(),
        (*stamp - t0) as f64 * 1e-9
    );
    draw_text(&mut img, 6, 6, &legend, [255, 255, 255], 2);
    let marker_error_px =
        match (detected, stations.iter().find(|s| s.role == args.station).and_then(|s| s.pixel)) {
            (Some(d), Some(p)) => Some(((d[0] - p[0]).powi(2) + (d[1] - p[1]).powi(2)).sqrt()),
            _ => None,
        };
    let png = args.out.clone().unwrap_or_else(|| PathBuf::from(format!("{}-projection.png", session.id)));
    crate::datasets::images::save_png(&img, &png)?;
    let doc = Projection {
        session: session.id.clone(),
        calibration: calibration.id,
        camera: cam.device.clone(),
        frame_time_s: (*stamp - t0) as f64 * 1e-9,
        tracker_offset_ms: (ts[i] as f64 - *stamp as f64) * 1e-6,
        png: png.display().to_string(),
        stations,
        marker_detected_px: detected,
        marker_error_px,
    };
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
