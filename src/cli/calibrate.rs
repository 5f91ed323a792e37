//! `graspdb calibrate tracker-camera` and `graspdb calibrations list | show | invalidate`.

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::{Args, Subcommand};
use serde::Serialize;

use super::Output;
use crate::calibration::{
    calibrate, parse_correspondences_csv, parse_opencv_stereo, CalibrationOptions, CalibrationResult,
    ErrorVsNParams, RansacParams, StereoRig,
};
use crate::catalog::{Calibration, Catalog, NewCalibration};
use crate::paths::{format_utc, DataDir};

use crate::capture::TRACKER_CAMERA;

#[derive(Debug, Subcommand)]
pub enum CalibrateCommand {
    /// Tracker -> stereo camera extrinsics by Arun's method, from point correspondences.
    TrackerCamera(TrackerCameraArgs),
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
pub struct TrackerCameraArgs {
    /// Correspondences CSV: `tracker_x,tracker_y,tracker_z,left_u,left_v,right_u,right_v`
    /// (metres, pixels) or `tracker_x,tracker_y,tracker_z,camera_x,camera_y,camera_z`.
    #[arg(long)]
    pub points: PathBuf,
    /// Stereo model: OpenCV FileStorage YAML with K1 D1 K2 D2 R T image_width image_height
    /// (T metres, right camera from left); {C} is the left camera.
    #[arg(long)]
    pub stereo: PathBuf,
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

#[derive(Serialize)]
struct Stored<'a> {
    calibration: Option<CalibrationRef>,
    #[serde(flatten)]
    result: &'a CalibrationResult,
}

#[derive(Serialize)]
struct CalibrationRef {
    id: i64,
    version: i64,
    device: String,
}

fn read(path: &Path) -> anyhow::Result<String> {
    std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))
}

pub fn run(
    cmd: &CalibrateCommand,
    data: &DataDir,
    config: Option<&Path>,
    out: &Output,
) -> anyhow::Result<()> {
    match cmd {
        CalibrateCommand::TrackerCamera(args) => tracker_camera(args, data, out),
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
    let csv = read(&args.points)?;
    let correspondences =
        parse_correspondences_csv(&csv).with_context(|| format!("{}", args.points.display()))?;
    let stereo_text = read(&args.stereo)?;
    let rig = parse_opencv_stereo(&stereo_text).with_context(|| format!("{}", args.stereo.display()))?;
    let options = CalibrationOptions {
        ransac: args.ransac_threshold_m.map(|t| RansacParams {
            threshold_m: t,
            seed: args.seed,
            ..Default::default()
        }),
        refine_pose: !args.no_refine_pose,
        error_vs_n: Some(ErrorVsNParams { ns: args.error_vs_n.clone(), draws: args.draws, seed: args.seed }),
        ..Default::default()
    };
    let result = calibrate(&correspondences, &rig, &options).context("calibration failed, nothing stored")?;
    let stored = if args.dry_run {
        None
    } else {
        let mut catalog = Catalog::open(&data.catalog())?;
        let c = store(&mut catalog, args, &rig, &result, &csv, &stereo_text)?;
        Some(CalibrationRef { id: c.id, version: c.version, device: c.device })
    };
    let doc = Stored { calibration: stored, result: &result };
    out.emit(&doc, || text(&doc, args))
}

fn store(
    catalog: &mut Catalog,
    args: &TrackerCameraArgs,
    rig: &StereoRig,
    r: &CalibrationResult,
    csv: &str,
    stereo_text: &str,
) -> anyhow::Result<Calibration> {
    let params = serde_json::json!({
        "camera_from_tracker": {
            "rotation": r.rotation,
            "translation": r.translation,
            "quaternion_wxyz": r.quaternion,
        },
        "stereo": rig,
        "method": if args.no_refine_pose { "arun" } else { "arun+pose_refinement" },
    });
    let inputs = serde_json::json!({
        "points_file": args.points.display().to_string(),
        "points_sha256": sha256_text(csv),
        "points_csv": csv,
        "stereo_file": args.stereo.display().to_string(),
        "stereo_yaml": stereo_text,
        "ransac_threshold_m": args.ransac_threshold_m,
    });
    let quality = serde_json::json!({
        "mean_error_px": r.mean_error_px,
        "sd_error_px": r.sd_error_px,
        "mean_error_right_px": r.mean_error_right_px,
        "sd_error_right_px": r.sd_error_right_px,
        "rms_residual_m": r.rms_residual_m,
        "n_points": r.n_points,
        "rejected": r.rejected,
        "error_vs_n": r.error_vs_n,
    });
    Ok(catalog.add_calibration(&NewCalibration {
        kind: TRACKER_CAMERA,
        device: &args.device,
        subject_id: None,
        params: &params,
        inputs: &inputs,
        quality: &quality,
    })?)
}

fn sha256_text(text: &str) -> String {
    use sha2::Digest;
    hex::encode(sha2::Sha256::digest(text.as_bytes()))
}

fn text(doc: &Stored<'_>, args: &TrackerCameraArgs) -> String {
    let r = doc.result;
    let mut s = String::from("camera_from_tracker (p_camera = R p_tracker + t)\nR =\n");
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
                        format_utc(u64::try_from(c.created_ns).unwrap_or(0)),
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
