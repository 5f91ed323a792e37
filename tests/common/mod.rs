//! Helpers shared by the integration tests.
#![allow(dead_code, clippy::unwrap_used)]

pub mod emulated;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use graspdb::archive::RawMessage;
use graspdb::encoding::TfMessage;

/// The built `graspdb` binary.
pub fn bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_graspdb"))
}

/// Runs the binary with `--data-dir dir` and the arguments.
pub fn graspdb(dir: &Path, args: &[&str]) -> Output {
    Command::new(bin()).arg("--data-dir").arg(dir).args(args).output().expect("run graspdb")
}

/// Records an emulated wand session (the taped `object` station moving between still
/// positions: `record --scenario calibration --subject rig --label scene=wand`); its JSON.
pub fn record_wand(dir: &Path, config: Option<&Path>, positions: usize, secs: u32) -> serde_json::Value {
    let positions = format!("wand_positions={positions}");
    let duration = format!("{secs}s");
    let mut args: Vec<&str> = Vec::new();
    if let Some(c) = config {
        args.extend(["--config", c.to_str().unwrap()]);
    }
    args.extend([
        "--json",
        "record",
        "--scenario",
        "calibration",
        "--subject",
        "rig",
        "--label",
        "scene=wand",
        "--label",
        &positions,
        "--duration",
        &duration,
    ]);
    json_of(&graspdb(dir, &args))
}

/// Parses stdout of a successful `--json` run.
pub fn json_of(out: &Output) -> serde_json::Value {
    assert!(
        out.status.success(),
        "graspdb failed ({}): {}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("stdout is one JSON document")
}

/// Decoded `/tf` messages of a file: (log_time, TFMessage).
pub fn tf_messages(messages: &[RawMessage]) -> Vec<(u64, TfMessage)> {
    messages
        .iter()
        .filter(|m| m.schema_name == "tf2_msgs/msg/TFMessage")
        .map(|m| (m.log_time_ns, TfMessage::decode(&m.data).expect("TFMessage decodes")))
        .collect()
}

/// Nanoseconds since the Unix epoch, wall clock.
pub fn now_ns() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_nanos() as u64
}

/// A test whose peer (pylsl, a tmpfs mount) this machine lacks: with `require_env` set to
/// anything but `0` that is a failure (CI sets it, having installed the peer); otherwise the
/// test says it skipped and passes.
pub fn skip_without_peer(require_env: &str, what: &str) {
    if std::env::var(require_env).is_ok_and(|v| v != "0") {
        panic!("{what}, and {require_env} is set: this run must have it");
    }
    eprintln!("skipped: {what} (set {require_env}=1 to make that a failure)");
}

/// A UCI-format pixel file (`B G R label`, 1 skin, 2 non-skin) of drawn colours: skin tones
/// (R > G > B, as the emulated cameras and real skin show) and everything else on a coarse grid,
/// for tests of the skin plumbing that need no data set. Returns the number of skin rows.
pub fn write_drawn_pixels(path: &Path) -> usize {
    use std::fmt::Write as _;
    let mut s = String::new();
    let mut skin = 0;
    for r in (0..=255u32).step_by(15) {
        for g in (0..=255u32).step_by(15) {
            for b in (0..=255u32).step_by(15) {
                let is_skin = r > 95 && g > 40 && b > 20 && r > g + 15 && g > b && r - b > 40;
                skin += usize::from(is_skin);
                let _ = writeln!(s, "{b}\t{g}\t{r}\t{}", if is_skin { 1 } else { 2 });
            }
        }
    }
    std::fs::write(path, s).unwrap();
    skin
}

/// A class-per-folder set of drawn hand silhouettes (white on black PNG): `open/` (five fingers
/// spread, pointing up to 50° either side) and `fist/`, `per_class` each, varied in direction
/// and spread. `offset` shifts the variations, so two calls give disjoint sets.
pub fn write_drawn_hands(dir: &Path, per_class: usize, offset: usize) {
    use graspdb::recognition::posture::shapes::open_or_fist;
    for (class, open) in [("open", true), ("fist", false)] {
        let d = dir.join(class);
        std::fs::create_dir_all(&d).unwrap();
        for k in 0..per_class {
            let v = (k + offset) as f64;
            let up = 90.0 + 50.0 * (v * 0.77).sin();
            let spread = 70.0 + 40.0 * (v * 1.31).cos().abs();
            save_mask_png(&open_or_fist(80, open, up, spread), &d.join(format!("{k:03}.png")));
        }
    }
}

/// A mask as a white-on-black PNG.
pub fn save_mask_png(m: &graspdb::recognition::posture::Mask, path: &Path) {
    let mut img = graspdb::recognition::posture::RgbPixels::filled(m.width, m.height, [0, 0, 0]);
    for y in 0..m.height {
        for x in 0..m.width {
            if m.get(x, y) {
                img.put(x, y, [255, 255, 255]);
            }
        }
    }
    graspdb::public_data::images::save_png(&img, path).unwrap();
}
