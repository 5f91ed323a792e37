//! Segmentation of real photos against a skin-tinted wall: a few sign-digit test photos with
//! the wall repainted beige (shading kept). The adaptive method keeps the hand region it finds
//! on the original photo; the baseline's largest region swallows the wall. Skipped with a
//! message where the digit photos or the UCI skin pixels are absent.

use graspdb::public_data::{images, skin_uci, SIGN_DIGITS, SKIN_UCI};
use graspdb::recognition::posture::segment::{
    iou, region_in_frame, repaint_wall, segment_frame, Segmentation,
};
use graspdb::recognition::posture::skin::{GaussianSkinModel, SegmentParams};

#[test]
fn adaptive_keeps_the_hand_on_a_repainted_beige_wall() {
    let (Some(digits), Some(uci)) = (SIGN_DIGITS.or_skip(), SKIN_UCI.or_skip()) else { return };
    let px = skin_uci::load(&uci.join(SKIN_UCI.marker)).unwrap();
    let skin = GaussianSkinModel::train(&px, 0.5).unwrap();
    let p = SegmentParams::default();
    let set = images::image_folder(&digits.join("Dataset")).unwrap();
    let mut photos = Vec::new();
    for digit in ["0", "2", "5", "9"] {
        let Some(l) = set.classes.iter().position(|c| c == digit) else { panic!("no digit {digit}") };
        // two test people's photos of each digit (IMG numbers from 5350 on)
        let mut files: Vec<_> = set
            .files
            .iter()
            .zip(&set.labels)
            .filter(|(f, &lab)| {
                lab == l
                    && f.file_stem()
                        .and_then(|s| s.to_str())
                        .and_then(|s| s.strip_prefix("IMG_"))
                        .and_then(|n| n.parse::<u64>().ok())
                        .is_some_and(|n| n >= 5350)
            })
            .map(|(f, _)| f.clone())
            .collect();
        files.truncate(2);
        photos.extend(files);
    }
    assert_eq!(photos.len(), 8);
    let (mut adaptive, mut baseline) = (Vec::new(), Vec::new());
    for f in &photos {
        let rgb = images::load_rgb(f).unwrap();
        let reference = region_in_frame(&segment_frame(&rgb, &skin, Segmentation::Adaptive, &p).unwrap());
        let painted = repaint_wall(&rgb, &reference, [226, 192, 160]).unwrap();
        let score = |m: Segmentation| {
            segment_frame(&painted, &skin, m, &p).map_or(0.0, |r| iou(&region_in_frame(&r), &reference))
        };
        adaptive.push(score(Segmentation::Adaptive));
        baseline.push(score(Segmentation::Baseline));
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    assert!(mean(&adaptive) > 0.85, "adaptive IoU per photo {adaptive:?}");
    assert!(adaptive.iter().all(|&a| a > 0.6), "adaptive IoU per photo {adaptive:?}");
    assert!(mean(&baseline) < 0.5, "baseline IoU per photo {baseline:?}");
}
