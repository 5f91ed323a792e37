//! Cameras: JPEG frames -> `CompressedImage` + `CameraInfo` per frame.
//!
//! A real camera is a V4L2 device (the `v4l` cargo feature; MJPEG stored as-is, YUYV
//! encoded to JPEG) stamped by the driver's buffer timestamps; without the feature, or
//! with `emulated = true`, the emulated camera renders the emulated scene (the tracker's
//! object station as a bright marker, the hand as a skin-coloured blob). A stereo camera
//! is two devices with the same `rig`; the left one is the rig's frame {C}.

use std::time::Duration;

use firmware_host::camera::emulator::{EmulatedCamera, EmulatedCameraConfig};
use firmware_host::camera::model::default_camera_from_tracker;
use firmware_host::camera::{stereo_camera_info, CameraInfo as CamInfo, Frame, PixelFormat, StereoRig};

use super::device::{Device, DeviceContext, DeviceReport, OpenDevice, StreamDecl};
use super::gaps::GapTracker;
use super::streams::{Payload, WriterGone};
use super::{CaptureError, SessionSetup, TRACKER_CAMERA};
use crate::catalog::Calibration;
use crate::clock::{ClockFit, ClockFitParams};
use crate::config::{CameraConfig, CameraSide};
use crate::encoding::{CameraInfo, CompressedImage, Header, MessageType};

const IMAGE: usize = 0;
const INFO: usize = 1;
const CLOCK: usize = 2;

/// Where frames come from.
enum Source {
    Emulated(EmulatedCamera),
    #[cfg(feature = "v4l")]
    V4l(firmware_host::camera::v4l::V4lCamera),
}

impl Source {
    /// Drops frames rendered or captured before the session started.
    fn drain(&self) {
        while self.recv(Duration::ZERO).is_some() {}
    }

    fn recv(&self, timeout: Duration) -> Option<Frame> {
        match self {
            Source::Emulated(c) => c.recv_timeout(timeout),
            #[cfg(feature = "v4l")]
            Source::V4l(c) => c.recv_timeout(timeout),
        }
    }
}

pub fn open(name: &str, cfg: &CameraConfig, setup: &SessionSetup) -> Result<OpenDevice, CaptureError> {
    let device_err = |message: String| CaptureError::Device { device: name.to_string(), message };
    let rig = StereoRig::default();
    let pinhole = match cfg.side {
        CameraSide::Left => rig.left.clone(),
        CameraSide::Right => rig.right.clone(),
    };
    let (info_model, info_source) = match calibrated_camera_info(cfg, &setup.calibrations) {
        Some((info, id)) => (info, serde_json::json!({ "calibration": id })),
        None => {
            let (left_info, right_info) = stereo_camera_info(&rig);
            let info = match cfg.side {
                CameraSide::Left => left_info,
                CameraSide::Right => right_info,
            };
            (
                info,
                serde_json::json!(if cfg.emulated {
                    "emulator model"
                } else {
                    "nominal 640x480 f=700 px model (no calibration in force)"
                }),
            )
        }
    };
    let source = if cfg.emulated {
        let left_from_tracker = default_camera_from_tracker();
        let camera_from_tracker = match cfg.side {
            CameraSide::Left => left_from_tracker,
            CameraSide::Right => rig.right_from_left.compose(&left_from_tracker),
        };
        let config = EmulatedCameraConfig {
            name: name.to_string(),
            pinhole: pinhole.clone(),
            fps: cfg.fps,
            jpeg_quality: cfg.jpeg_quality,
            camera_from_tracker,
            motion: setup.motion.clone(),
            start: Some(setup.scene_start),
            ..EmulatedCameraConfig::default()
        };
        Source::Emulated(EmulatedCamera::spawn(config).map_err(|e| device_err(format!("emulator: {e}")))?)
    } else {
        open_v4l(name, cfg)?
    };
    let info = serde_json::json!({
        "path": cfg.path,
        "emulated": cfg.emulated,
        "rig": cfg.rig,
        "side": cfg.side,
        "width": pinhole.width,
        "height": pinhole.height,
        "fps": cfg.fps,
        "camera_info": { "k": info_model.k, "d": info_model.d, "p": info_model.p, "source": info_source },
    });
    Ok(OpenDevice {
        name: name.to_string(),
        kind: "camera",
        model: if cfg.emulated { "emulated camera".into() } else { "V4L2 camera".into() },
        serial: String::new(),
        info,
        streams: vec![
            StreamDecl { suffix: "image", message_type: MessageType::CompressedImage },
            StreamDecl { suffix: "camera_info", message_type: MessageType::CameraInfo },
            StreamDecl { suffix: "clock", message_type: MessageType::ClockModel },
        ],
        emulator: None,
        faults: None,
        body: Box::new(CameraDevice {
            source,
            info: info_model,
            period_ns: 1e9 / cfg.fps,
            jpeg_quality: cfg.jpeg_quality,
        }),
    })
}

#[cfg(feature = "v4l")]
fn open_v4l(name: &str, cfg: &CameraConfig) -> Result<Source, CaptureError> {
    use firmware_host::camera::v4l::{V4lCamera, V4lConfig};
    let device_err = |message: String| CaptureError::Device { device: name.to_string(), message };
    let path = cfg.path.as_deref().ok_or_else(|| device_err("no path configured".into()))?;
    let config = V4lConfig {
        width: cfg.width,
        height: cfg.height,
        fps: cfg.fps.round() as u32,
        jpeg_quality: cfg.jpeg_quality,
        ..V4lConfig::default()
    };
    V4lCamera::spawn(path, config).map(Source::V4l).map_err(|e| device_err(format!("{path}: {e}")))
}

#[cfg(not(feature = "v4l"))]
fn open_v4l(name: &str, cfg: &CameraConfig) -> Result<Source, CaptureError> {
    Err(CaptureError::Device {
        device: name.to_string(),
        message: format!(
            "{}: this build has no V4L2 support; rebuild with `--features v4l` (needs libclang-dev) or set emulated = true",
            cfg.path.as_deref().unwrap_or("?")
        ),
    })
}

struct CameraDevice {
    source: Source,
    info: CamInfo,
    period_ns: f64,
    jpeg_quality: u8,
}

impl Device for CameraDevice {
    fn run(self: Box<Self>, mut ctx: DeviceContext) -> DeviceReport {
        let mut report = DeviceReport::default();
        let mut fit = ClockFit::new(ClockFitParams::default());
        let mut gaps = GapTracker::new(self.period_ns, 5.0);
        let (image, info, clock) = (ctx.stream(IMAGE), ctx.stream(INFO), ctx.stream(CLOCK));
        self.source.drain();
        let result: Result<(), WriterGone> = (|| {
            while !ctx.stopped() {
                let Some(frame) = self.source.recv(Duration::from_millis(100)) else {
                    gaps.on_idle(ctx.clock.now_ns());
                    continue;
                };
                let host_ns = ctx.clock.now_ns();
                let device_ns = i64::try_from(frame.device_time_ns).unwrap_or(i64::MAX);
                if fit.add(device_ns, host_ns) {
                    if let Some(map) = fit.map() {
                        ctx.send_clock(clock, "buffer_timestamp", &map, host_ns)?;
                    }
                }
                let stamp = fit.stamp(device_ns).unwrap_or(host_ns);
                let jpeg = match frame.format {
                    PixelFormat::Mjpeg => frame.data,
                    _ => match frame.to_jpeg(self.jpeg_quality) {
                        Ok(f) => f.data,
                        Err(e) => {
                            report.decode_errors += 1;
                            ctx.count_decode_errors(image, 1);
                            tracing::warn!(device = %ctx.name, "frame {} not encodable: {e}", frame.sequence);
                            continue;
                        }
                    },
                };
                let header = Header::new(stamp, ctx.name.clone());
                ctx.send(
                    image,
                    host_ns,
                    stamp,
                    Payload::Image(CompressedImage {
                        header: header.clone(),
                        format: "jpeg".into(),
                        data: jpeg,
                    }),
                )?;
                ctx.send(info, host_ns, stamp, Payload::CameraInfo(camera_info(&self.info, header)))?;
                report.samples += 1;
                if let Some(gap) = gaps.on_data(host_ns) {
                    ctx.send_gap(image, &gap)?;
                    report.gaps.push(gap);
                }
            }
            Ok(())
        })();
        if result.is_err() {
            tracing::debug!(device = %ctx.name, "writer gone");
        }
        if let Some(gap) = gaps.finish(ctx.clock.now_ns()) {
            let _ = ctx.send_gap(image, &gap);
            report.gaps.push(gap);
        }
        report.final_clock = fit.map().map(|m| ("buffer_timestamp".to_string(), m));
        report
    }
}

/// The `CameraInfo` of this camera from the tracker->camera calibration in force for its rig
/// (its stereo model), with that calibration's id; None when there is none or it has no
/// usable stereo model. The emulated camera keeps rendering through the emulator's true
/// model either way: the calibration describes the camera, it does not change the scene.
fn calibrated_camera_info(cfg: &CameraConfig, calibrations: &[Calibration]) -> Option<(CamInfo, i64)> {
    let rig_name = cfg.rig.as_deref()?;
    let c = calibrations
        .iter()
        .filter(|c| c.kind == TRACKER_CAMERA && c.device == rig_name)
        .max_by_key(|c| c.id)?;
    let rig: crate::calibration::StereoRig = serde_json::from_value(c.params.get("stereo")?.clone()).ok()?;
    let (left, right) = match rig.camera_infos() {
        Ok(v) => v,
        Err(e) => {
            tracing::warn!(calibration = c.id, "stereo model of the calibration in force is unusable: {e}");
            return None;
        }
    };
    let m = match cfg.side {
        CameraSide::Left => left,
        CameraSide::Right => right,
    };
    Some((m, c.id))
}

fn camera_info(m: &CamInfo, header: Header) -> CameraInfo {
    CameraInfo { header, calibration: m.clone() }
}
