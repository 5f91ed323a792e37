//! Emulated camera: JPEG output, marker geometry (mono and stereo), backgrounds, output
//! formats, config errors and the per-frame cost (timing tests are in `camera_timing`).
//!
//! Set `GRASPDB_CAMERA_DUMP=/some/dir` to also write a few rendered JPEGs there.

mod common;

use firmware_host::camera::emulator::{
    EmulatedCamera, EmulatedCameraConfig, EmulatedStereo, FrameTruth, SceneRenderer,
};
use firmware_host::camera::frame::load_image_folder;
use firmware_host::camera::pinhole::{default_camera_from_tracker, Isometry, Pinhole, StereoRig};
use firmware_host::camera::{Frame, PixelFormat};
use firmware_host::motion::{MotionConfig, MotionModel};
use std::time::{Duration, Instant};

fn decode(frame: &Frame) -> image::RgbImage {
    assert_eq!(frame.format, PixelFormat::Mjpeg);
    image::load_from_memory_with_format(&frame.data, image::ImageFormat::Jpeg)
        .expect("JPEG decodes")
        .to_rgb8()
}

/// A decoded view of a JPEG or RGB frame.
fn to_image(frame: &Frame) -> image::RgbImage {
    match frame.format {
        PixelFormat::Rgb8 => {
            image::RgbImage::from_raw(frame.width, frame.height, frame.data.clone()).expect("rgb size")
        }
        _ => decode(&frame.to_jpeg(85).expect("encodes")),
    }
}

/// Config for the threaded (real-time) tests.
fn live_config() -> EmulatedCameraConfig {
    common::live_camera_config()
}

/// Intensity-weighted centroid of all pixels brighter than `threshold` (mean of RGB).
fn bright_centroid(img: &image::RgbImage, threshold: f64) -> Option<[f64; 2]> {
    let (mut sx, mut sy, mut sw) = (0.0, 0.0, 0.0);
    for (x, y, p) in img.enumerate_pixels() {
        let v = (f64::from(p[0]) + f64::from(p[1]) + f64::from(p[2])) / 3.0;
        if v > threshold {
            let w = v - threshold;
            sx += w * f64::from(x);
            sy += w * f64::from(y);
            sw += w;
        }
    }
    (sw > 0.0).then(|| [sx / sw, sy / sw])
}

/// Where the object station projects, computed here from the motion model alone.
fn expected_object_pixel(
    motion: &MotionConfig,
    cam: &Isometry,
    pinhole: &Pinhole,
    t: f64,
) -> ([f64; 2], f64) {
    let quiet = MotionConfig { noise_m: 0.0, orientation_noise_rad: 0.0, ..motion.clone() };
    let poses = MotionModel::new(quiet).sample(t);
    let object = poses.iter().find(|p| p.role == "object").expect("object role").position_m;
    let c = cam.transform_point(object);
    (pinhole.project(c).expect("object in front of the camera"), c[2])
}

fn dump(name: &str, frame: &Frame) {
    if let Some(dir) = std::env::var_os("GRASPDB_CAMERA_DUMP") {
        let dir = std::path::PathBuf::from(dir);
        std::fs::create_dir_all(&dir).expect("dump dir");
        std::fs::write(dir.join(format!("{name}.jpg")), &frame.data).expect("dump frame");
    }
}

#[test]
fn rendered_jpeg_decodes_at_the_right_size() {
    let cfg = EmulatedCameraConfig::default();
    let mut r = SceneRenderer::new(&cfg).unwrap();
    let (frame, truth) = r.render(7, 123, 2.0).unwrap();
    assert_eq!((frame.width, frame.height, frame.sequence, frame.device_time_ns), (640, 480, 7, 123));
    assert_eq!(truth.sequence, 7);
    let img = decode(&frame);
    assert_eq!(img.dimensions(), (640, 480));
    // A realistic size: noise and vignetting, not a flat image.
    assert!((15_000..150_000).contains(&frame.data.len()), "{} bytes", frame.data.len());
    dump("rendered", &frame);

    // YUYV and RGB frames convert to JPEG that decodes to the same colours.
    let colour = [200u8, 40, 90];
    let rgb = Frame {
        width: 64,
        height: 32,
        format: PixelFormat::Rgb8,
        data: colour.repeat(64 * 32),
        sequence: 1,
        device_time_ns: 2,
    };
    let yuyv = Frame {
        format: PixelFormat::Yuyv,
        data: firmware_host::camera::rgb_to_yuyv(&rgb.data, 64, 32).unwrap(),
        ..rgb.clone()
    };
    for f in [&rgb, &yuyv] {
        let j = f.to_jpeg(90).unwrap();
        assert_eq!((j.format, j.sequence, j.device_time_ns), (PixelFormat::Mjpeg, 1, 2));
        let img = decode(&j);
        assert_eq!(img.dimensions(), (64, 32));
        let p = img.get_pixel(32, 16);
        for c in 0..3 {
            assert!((i32::from(p[c]) - i32::from(colour[c])).abs() <= 6, "{:?} from {}", p, f.format);
        }
        assert_eq!(j.to_jpeg(50).unwrap(), j, "MJPEG passes through untouched");
    }
}

#[test]
fn marker_is_drawn_where_the_object_projects() {
    let cfg = EmulatedCameraConfig::default();
    let mut r = SceneRenderer::new(&cfg).unwrap();
    // Rest, mid-reach, grasp, hold and return of trial 0, and a later trial.
    for (k, t) in [0.3, 1.6, 2.3, 2.7, 3.6, 7.9].into_iter().enumerate() {
        let (frame, truth) = r.render(k as u32, 0, t).unwrap();
        let (want, _) = expected_object_pixel(&cfg.motion, &cfg.camera_from_tracker, &cfg.pinhole, t);
        let drawn = truth.pixel_of("object").unwrap();
        assert!((drawn[0] - want[0]).abs() < 1e-9 && (drawn[1] - want[1]).abs() < 1e-9);
        let found = bright_centroid(&decode(&frame), 200.0).expect("a bright marker");
        let err = ((found[0] - want[0]).powi(2) + (found[1] - want[1]).powi(2)).sqrt();
        assert!(err < 1.0, "t={t}: marker at {found:?}, projection {want:?} ({err:.2} px)");
        dump(&format!("t{t}"), &frame);
    }
}

#[test]
fn stereo_markers_have_the_expected_disparity() {
    let rig = StereoRig::default();
    let cfg = EmulatedCameraConfig { start: Some(Instant::now()), ..live_config() };
    let cam = cfg.camera_from_tracker;
    let motion = cfg.motion.clone();
    let stereo = EmulatedStereo::spawn(cfg, rig.clone()).unwrap();
    let right_from_tracker = rig.right_from_left.compose(&cam);
    assert_eq!(stereo.right.camera_from_tracker(), &right_from_tracker);
    assert_eq!(stereo.left.start(), stereo.right.start());

    let mut lefts: Vec<(Frame, FrameTruth)> = Vec::new();
    let mut rights: Vec<(Frame, FrameTruth)> = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(20);
    let mut pairs = 0;
    while pairs < 6 && Instant::now() < deadline {
        if let Some(l) = stereo.left.recv_timeout_with_truth(Duration::from_millis(200)) {
            lefts.push(l);
        }
        if let Some(r) = stereo.right.recv_timeout_with_truth(Duration::from_millis(200)) {
            rights.push(r);
        }
        for (lf, lt) in &lefts {
            let Some((rf, rt)) = rights.iter().find(|(rf, _)| rf.sequence == lf.sequence) else { continue };
            assert_eq!(lf.device_time_ns, rf.device_time_ns, "synced pair");
            assert_eq!(lt.motion_time_s, rt.motion_time_s);
            let t = lt.motion_time_s;
            let (want_l, z) = expected_object_pixel(&motion, &cam, &rig.left, t);
            let (want_r, _) = expected_object_pixel(&motion, &right_from_tracker, &rig.right, t);
            let expected_disparity = rig.left.fx * rig.baseline_m() / z;
            assert!((want_l[0] - want_r[0] - expected_disparity).abs() < 1e-6);
            assert!((want_l[1] - want_r[1]).abs() < 1e-9, "rectified: same row");
            let found_l = bright_centroid(&to_image(lf), 200.0).expect("left marker");
            let found_r = bright_centroid(&to_image(rf), 200.0).expect("right marker");
            for (found, want) in [(found_l, want_l), (found_r, want_r)] {
                let err = ((found[0] - want[0]).powi(2) + (found[1] - want[1]).powi(2)).sqrt();
                assert!(err < 1.0, "seq {}: marker at {found:?}, projection {want:?}", lf.sequence);
            }
            let disparity = found_l[0] - found_r[0];
            assert!(
                (disparity - expected_disparity).abs() < 1.0,
                "disparity {disparity:.2} px, expected fx·B/Z = {expected_disparity:.2} px (Z = {z:.3} m)"
            );
            pairs += 1;
        }
        let done: Vec<u32> = lefts
            .iter()
            .filter(|(l, _)| rights.iter().any(|(r, _)| r.sequence == l.sequence))
            .map(|(l, _)| l.sequence)
            .collect();
        lefts.retain(|(l, _)| !done.contains(&l.sequence));
        rights.retain(|(r, _)| !done.contains(&r.sequence));
        // Keep only recent unmatched frames (the other camera may have dropped its twin).
        lefts.truncate(8);
        rights.truncate(8);
    }
    assert!(pairs >= 6, "only {pairs} stereo pairs matched");
    stereo.stop();
}

#[test]
fn bad_config_is_rejected_with_its_values() {
    let err = EmulatedCamera::spawn(EmulatedCameraConfig { fps: 1000.0, ..Default::default() }).unwrap_err();
    assert_eq!(err.kind(), std::io::ErrorKind::InvalidInput);
    assert!(err.to_string().contains("fps 1000"), "{err}");
    let odd = EmulatedCameraConfig {
        pinhole: Pinhole::ideal(641, 480, 700.0),
        format: PixelFormat::Yuyv,
        ..Default::default()
    };
    assert!(EmulatedCamera::spawn(odd).unwrap_err().to_string().contains("641"));
}

#[test]
fn image_backgrounds_play_in_a_loop() {
    let dir = std::env::temp_dir().join(format!("graspdb-cam-bg-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    image::RgbImage::from_pixel(640, 480, image::Rgb([10, 60, 20])).save(dir.join("b.png")).unwrap();
    image::RgbImage::from_pixel(320, 240, image::Rgb([90, 20, 20])).save(dir.join("a.jpg")).unwrap();
    std::fs::write(dir.join("notes.txt"), "not an image").unwrap();
    let bgs = load_image_folder(&dir, 640, 480, 10).unwrap();
    assert_eq!(load_image_folder(&dir, 640, 480, 1).unwrap().len(), 1);
    std::fs::write(dir.join("c.png"), "broken").unwrap();
    let err = load_image_folder(&dir, 640, 480, 10).unwrap_err().to_string();
    let _ = std::fs::remove_dir_all(&dir);
    assert!(err.contains("c.png"), "{err}");
    assert_eq!(bgs.len(), 2);
    assert!(bgs.iter().all(|f| (f.width, f.height, f.data.len()) == (640, 480, 640 * 480 * 3)));

    let cfg = EmulatedCameraConfig {
        backgrounds: bgs,
        format: PixelFormat::Rgb8,
        noise_amplitude: 0,
        marker_roles: Vec::new(),
        draw_hand: false,
        ..Default::default()
    };
    let mut r = SceneRenderer::new(&cfg).unwrap();
    let corner = |seq: u32, r: &mut SceneRenderer| r.render(seq, 0, 0.0).unwrap().0.data[..3].to_vec();
    let (a, b) = (corner(0, &mut r), corner(1, &mut r));
    assert!(i32::from(a[0]) - 90 < 8 && a[1] < 30, "a.jpg first (sorted): {a:?}");
    assert_eq!(b, vec![10, 60, 20]);
    assert_eq!(corner(2, &mut r), a, "loops");
}

#[test]
fn yuyv_and_rgb_output_formats() {
    for format in [PixelFormat::Yuyv, PixelFormat::Rgb8] {
        let cfg = EmulatedCameraConfig { format, ..Default::default() };
        let (frame, truth) = SceneRenderer::new(&cfg).unwrap().render(0, 0, 2.5).unwrap();
        frame.validate().unwrap();
        let jpeg = frame.to_jpeg(85).unwrap();
        let found = bright_centroid(&decode(&jpeg), 200.0).unwrap();
        let want = truth.pixel_of("object").unwrap();
        assert!((found[0] - want[0]).abs() < 1.0 && (found[1] - want[1]).abs() < 1.0, "{format}");
    }
}

#[test]
fn configurable_marker_roles_and_pose() {
    // Markers on the thumb and index tips, seen by a camera straight above the object.
    let cam = Isometry::look_at([0.3, 0.0, 0.9], [0.3, 0.0, 0.0], [1.0, 0.0, 0.0]).unwrap();
    let cfg = EmulatedCameraConfig {
        camera_from_tracker: cam,
        marker_roles: vec!["thumb".into(), "index".into()],
        draw_hand: false,
        ..Default::default()
    };
    let (frame, truth) = SceneRenderer::new(&cfg).unwrap().render(0, 0, 0.5).unwrap();
    let img = decode(&frame);
    for role in ["thumb", "index"] {
        let px = truth.pixel_of(role).unwrap();
        let p = img.get_pixel(px[0].round() as u32, px[1].round() as u32);
        assert!(p.0.iter().all(|&c| c > 220), "{role} marker at {px:?}: {p:?}");
    }
    let obj = truth.pixel_of("object").unwrap();
    let p = img.get_pixel(obj[0].round() as u32, obj[1].round() as u32);
    assert!(p.0.iter().all(|&c| c < 200), "no marker on the object: {p:?}");
    assert_ne!(cam, default_camera_from_tracker());
}

/// Per-frame cost of rendering and JPEG encoding at 640×480; run in release for the
/// real figure: `cargo test --release -p firmware-host --test camera_emulator -- --nocapture cost`.
#[test]
fn render_and_encode_cost() {
    // Debug builds only smoke-test this (an unoptimised JPEG encode takes ~200 ms).
    let n = if cfg!(debug_assertions) { 2u32 } else { 30 };
    let time = |cfg: EmulatedCameraConfig| {
        let mut r = SceneRenderer::new(&cfg).unwrap();
        let t0 = Instant::now();
        let mut bytes = 0;
        for k in 0..n {
            bytes += r.render(k, 0, f64::from(k) / 30.0 + 1.0).unwrap().0.data.len();
        }
        (t0.elapsed() / n, bytes / n as usize)
    };
    let (bare, _) =
        time(EmulatedCameraConfig { format: PixelFormat::Rgb8, noise_amplitude: 0, ..Default::default() });
    let (render, _) = time(EmulatedCameraConfig { format: PixelFormat::Rgb8, ..Default::default() });
    let (total, bytes) = time(EmulatedCameraConfig::default());
    let build = if cfg!(debug_assertions) { "debug" } else { "release" };
    eprintln!(
        "[{build}] 640x480 per frame: render without noise {bare:?}, render {render:?}, render+JPEG(q85) {total:?}, \
         {bytes} JPEG bytes; two cameras at 30 fps ≈ {:.0} % of one core",
        total.as_secs_f64() * 60.0 * 100.0
    );
    assert!(total < Duration::from_secs(2));
}
