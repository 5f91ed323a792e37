//! The emulated cameras' hand truth (`/<camera>/hand_truth`): one per image with the image's
//! stamp, both approaches and both hand states over a session without a `grasp` label (the
//! reaches alternate), `flexed` and `open` consistent with the flexions, the box inside the
//! image; and the scene segmentation of `eval hand-state` finding the hand where the truth
//! says it is.

// The helpers below run inside the tests and may panic like them.
#![allow(clippy::unwrap_used)]

mod common;

use std::collections::BTreeMap;
use std::time::Duration;

use graspdb::archive;
use graspdb::capture::{self, SessionRequest};
use graspdb::catalog::SessionState;
use graspdb::config::Config;
use graspdb::encoding::{CompressedImage, HandTruth};
use graspdb::paths::DataDir;
use graspdb::recognition::posture::scene::{
    guided_region, hand_mask, BackgroundBuilder, BackgroundParams, HandSegmentParams,
};
use graspdb::recognition::posture::RgbPixels;

/// Long enough for the first (top) reach and the second (side) one to close on the object:
/// a trial of the emulated subject lasts 3.5–5.5 s.
const SECONDS: f64 = 10.0;

fn rig_config() -> Config {
    let rig = common::emulated::emulated_stereo_rig("shared_trigger", "");
    Config::parse(&format!("[scene]\nseed = 1\n{rig}"), "test").unwrap()
}

fn decode(jpeg: &[u8]) -> RgbPixels {
    let im = image::load_from_memory(jpeg).unwrap().to_rgb8();
    RgbPixels { width: im.width() as usize, height: im.height() as usize, data: im.into_raw() }
}

#[test]
fn every_emulated_image_has_its_hand_truth() {
    let dir = tempfile::tempdir().unwrap();
    let data = DataDir::create(dir.path()).unwrap();
    let request = SessionRequest { scenario: "hand".into(), subject: "s01".into(), ..Default::default() };
    let session = capture::start(&data, &rig_config(), &request).unwrap();
    std::thread::sleep(Duration::from_secs_f64(SECONDS));
    let report = session.stop().unwrap();
    assert_eq!(report.state, SessionState::Complete);

    let (messages, damage) = archive::read_messages(&report.file, None).unwrap();
    assert!(damage.is_none());
    // Per camera: image stamps (with the JPEG) and truths by stamp.
    let mut images: BTreeMap<String, BTreeMap<u64, Vec<u8>>> = BTreeMap::new();
    let mut truths: BTreeMap<String, BTreeMap<u64, HandTruth>> = BTreeMap::new();
    for m in &messages {
        let Some((device, suffix)) = m.topic.trim_start_matches('/').split_once('/') else { continue };
        match suffix {
            "image" => {
                let img = CompressedImage::decode(&m.data).unwrap();
                images.entry(device.into()).or_default().insert(img.header.stamp.as_nanos(), img.data);
            }
            "hand_truth" => {
                let t = HandTruth::decode(&m.data).unwrap();
                assert_eq!(t.header.stamp.as_nanos(), m.publish_time_ns);
                assert_eq!(t.header.frame_id, device);
                truths.entry(device.into()).or_default().insert(t.header.stamp.as_nanos(), t);
            }
            _ => {}
        }
    }
    assert_eq!(images.keys().collect::<Vec<_>>(), ["camera_left", "camera_right"]);
    for (device, imgs) in &images {
        let mine = &truths[device];
        assert!(imgs.len() as f64 > 0.5 * 30.0 * SECONDS, "{device}: {} images", imgs.len());
        assert_eq!(
            imgs.keys().collect::<Vec<_>>(),
            mine.keys().collect::<Vec<_>>(),
            "{device}: one truth per image"
        );
        let mut states = BTreeMap::new();
        for t in mine.values() {
            for (f, flexed) in t.flexion.iter().zip(t.flexed) {
                assert!((0.0..=1.0).contains(f), "{device}: flexion {f}");
                assert_eq!(flexed, *f > 0.5, "{device}: {t:?}");
            }
            let mean = t.flexion.iter().map(|f| f64::from(*f)).sum::<f64>() / 5.0;
            // float32 on the wire: the mean may sit within rounding of the threshold.
            if (mean - 0.5).abs() > 1e-5 {
                assert_eq!(t.open, mean <= 0.5, "{device}: {t:?}");
            }
            assert!(t.approach == "top" || t.approach == "side", "{device}: {t:?}");
            assert_eq!(t.in_view, t.bbox_width > 0 && t.bbox_height > 0, "{device}: {t:?}");
            if t.in_view {
                assert!(t.bbox_x + t.bbox_width <= 640 && t.bbox_y + t.bbox_height <= 480, "{device}: {t:?}");
                *states.entry((t.approach.clone(), t.open)).or_insert(0) += 1;
            }
        }
        for key in [("top", true), ("top", false), ("side", true), ("side", false)] {
            let n = states.get(&(key.0.to_string(), key.1)).copied().unwrap_or(0);
            assert!(
                n >= 3,
                "{device}: {n} frames in view with approach {} and open {}: {states:?}",
                key.0,
                key.1
            );
        }
    }

    // The scene segmentation finds the hand inside the truth's box: a background of the
    // session's own frames with the hand boxes left out, then hand = differs and skin-like.
    let (imgs, mine) = (&images["camera_left"], &truths["camera_left"]);
    let mut bg = BackgroundBuilder::new(640, 480, BackgroundParams::default());
    let stride = (imgs.len() / 40).max(1);
    for (stamp, jpeg) in imgs.iter().step_by(stride) {
        let b = mine[stamp].bbox().map(|[x0, y0, x1, y1]| {
            [
                (x0 as usize).saturating_sub(12),
                (y0 as usize).saturating_sub(12),
                (x1 as usize + 12).min(639),
                (y1 as usize + 12).min(479),
            ]
        });
        bg.add(&decode(jpeg), b).unwrap();
    }
    let background = bg.build().unwrap();
    let params = HandSegmentParams::default();
    let (mut checked, mut inside) = (0, 0);
    for (stamp, jpeg) in imgs.iter().step_by(7) {
        let Some([x0, y0, x1, y1]) = mine[stamp].bbox() else { continue };
        let (w, h) = (x1 - x0 + 1, y1 - y0 + 1);
        if w < 30 || h < 30 || x0 == 0 || y0 == 0 || x1 == 639 || y1 == 479 {
            continue; // a hand cut by the image border
        }
        let mask = hand_mask(&decode(jpeg), &background, &params).unwrap();
        let guide = [x0 as usize, y0 as usize, x1 as usize, y1 as usize];
        checked += 1;
        let Ok(r) = guided_region(&mask, Some(guide), &params) else { continue };
        // The region lies within the truth box (give or take the dilation) and fills a fair part of it.
        let fits = r.bbox.0 + 3 >= guide[0]
            && r.bbox.1 + 3 >= guide[1]
            && r.bbox.2 <= guide[2] + 3
            && r.bbox.3 <= guide[3] + 3;
        if fits && r.pixels as f64 > 0.2 * (w * h) as f64 {
            inside += 1;
        }
    }
    assert!(checked >= 10, "{checked} frames checked");
    // A floor, not the figure: ten seconds give a background of two reaches only (20 of 26
    // when this was written); `eval hand-state` on a 60 s session measures the real thing.
    assert!(inside as f64 >= 0.5 * checked as f64, "{inside} of {checked} regions within their truth box");
}
