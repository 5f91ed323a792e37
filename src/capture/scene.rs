//! The emulated scene of a session: the motion every emulated device observes, chosen by the
//! session's labels (`grasp`, `scene=wand`, `wand_positions`) and seeded per subject.

use firmware_host::motion::{Approach, MotionConfig, SubjectParams, WandConfig};

use super::{CaptureError, SessionRequest};
use crate::config::Config;

/// The motion every emulated device of this session observes.
pub fn scene_motion(config: &Config, request: &SessionRequest) -> Result<MotionConfig, CaptureError> {
    // Without a `grasp` label the reaches alternate, top first: one session shows both.
    let chosen = crate::labels::grasp(&request.labels)
        .map_err(|e| CaptureError::Device { device: "scene".into(), message: e.to_string() })?;
    let alternate_approach = chosen.is_none();
    let approach = chosen.unwrap_or(Approach::Top);
    let scene_err = |message: String| CaptureError::Device { device: "scene".into(), message };
    let wand = match request.labels.get(SCENE_LABEL).map(String::as_str) {
        None | Some("reach") => None,
        Some(WAND_SCENE) => {
            let mut wand = WandConfig::default();
            if let Some(text) = request.labels.get(WAND_POSITIONS_LABEL) {
                wand.positions =
                    text.parse::<usize>().ok().filter(|n| (3..=200).contains(n)).ok_or_else(|| {
                        scene_err(format!("label {WAND_POSITIONS_LABEL}={text}: expected 3 to 200"))
                    })?;
            }
            Some(wand)
        }
        // Labels are the lab's own data too: another `scene` value is theirs, not an error.
        Some(other) => {
            tracing::info!(
                "label {SCENE_LABEL}={other}: the emulated scene is a reach (only `{WAND_SCENE}` changes it)"
            );
            None
        }
    };
    let seed = motion_seed(config.scene.seed, &request.subject);
    Ok(MotionConfig {
        seed,
        approach,
        alternate_approach,
        subject: SubjectParams::sample(seed),
        wand,
        ..MotionConfig::default()
    })
}

/// Session label that picks what the emulated scene does: [`WAND_SCENE`], or a reach for
/// any other value or none.
pub const SCENE_LABEL: &str = "scene";
/// `scene=wand`: a tracker-to-camera calibration session — the object station, wrapped in
/// white tape, is held still at one position after another (see
/// [`firmware_host::motion::WandConfig`]).
pub const WAND_SCENE: &str = "wand";
/// `wand_positions=N`: how many still positions the emulated wand visits (default 15).
pub const WAND_POSITIONS_LABEL: &str = "wand_positions";

/// Stable per-session seed: the scene seed mixed with the subject code (FNV-1a style).
fn motion_seed(base: u64, subject: &str) -> u64 {
    subject
        .bytes()
        .fold(base ^ 0x9e37_79b9_7f4a_7c15, |h, b| (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3))
}
#[cfg(test)]
mod tests {
    use super::*;

    fn request(labels: &[(&str, &str)]) -> SessionRequest {
        SessionRequest {
            scenario: "s".into(),
            subject: "p01".into(),
            labels: labels.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect(),
            ..Default::default()
        }
    }

    #[test]
    fn the_scene_label_picks_the_emulated_motion() {
        let config = Config::embedded().unwrap();
        let plain = scene_motion(&config, &request(&[])).unwrap();
        assert!(plain.wand.is_none());
        let wand = scene_motion(&config, &request(&[("scene", "wand"), ("wand_positions", "7")])).unwrap();
        assert_eq!(wand.wand.map(|w| w.positions), Some(7));
        // A lab's own `scene` value is data, not an error: the emulated scene stays a reach.
        assert!(scene_motion(&config, &request(&[("scene", "kitchen")])).unwrap().wand.is_none());
        let err = scene_motion(&config, &request(&[("scene", "wand"), ("wand_positions", "2")])).unwrap_err();
        assert!(err.to_string().contains("wand_positions=2"), "{err}");
        assert!(scene_motion(&config, &request(&[("grasp", "sideways")])).is_err());
        // No `grasp` label: the reaches alternate; a label fixes the approach.
        assert!(plain.alternate_approach && plain.approach == Approach::Top);
        let side = scene_motion(&config, &request(&[("grasp", "side")])).unwrap();
        assert!(!side.alternate_approach && side.approach == Approach::Side);
    }
}
