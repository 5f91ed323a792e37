//! The segmentation methods of colour frames, measured in one run: the posture recogniser on
//! the sign-language digit photos (person-disjoint split at IMG number 5350: 10 digits, and a
//! 0-vs-5 model trained on 0 and 5 only), on the same test photos with the wall repainted beige
//! (226, 192, 160) or grey (170, 170, 170) keeping the photo's shading (a stand-in for
//! skin-tinted walls), and the time to segment a 640×480 frame and to run the whole per-frame
//! pipeline. The skin model comes from the UCI skin pixels only.
//!
//! Run: `cargo run --release --example posture_segmentation` (a few minutes: one training per
//! method and task). Needs `sign-digits-ardamavi` and `skin-uci` (README, "Data sets"); says
//! "skipped: ... not found" and exits 0 without them.
#![allow(clippy::unwrap_used)]

use std::path::PathBuf;
use std::time::Instant;

use graspdb::public_data::{images, skin_uci, DataSet, SIGN_DIGITS, SKIN_UCI};
use graspdb::recognition::posture::segment::{region_in_frame, repaint_wall, segment_frame, Segmentation};
use graspdb::recognition::posture::skin::{GaussianSkinModel, SegmentParams};
use graspdb::recognition::posture::{Mask, PostureModel, PostureParams, RgbPixels};

/// The split's boundary: IMG numbers below it are training people.
const SPLIT: u64 = 5350;
const BEIGE: [u8; 3] = [226, 192, 160];
const GREY: [u8; 3] = [170, 170, 170];

struct Photo {
    file: PathBuf,
    digit: usize,
    train: bool,
    rgb: RgbPixels,
}

fn img_number(p: &std::path::Path) -> Option<u64> {
    p.file_stem()?.to_str()?.strip_prefix("IMG_")?.parse().ok()
}

fn found(set: DataSet) -> Option<PathBuf> {
    let dir = set.find();
    if dir.is_none() {
        println!("skipped: {}", set.how_to_get());
    }
    dir
}

/// Trains on the training photos of `classes` (by method) and returns the accuracy on the test
/// photos of those classes, counting a photo without a hand as an error.
fn accuracy(
    masks: &[Option<Mask>],
    photos: &[Photo],
    test_masks: &[Option<Mask>],
    classes: &[usize],
    params: &PostureParams,
) -> (f64, usize, usize) {
    let (mut xs, mut ys) = (Vec::new(), Vec::new());
    for (m, p) in masks.iter().zip(photos) {
        if let (Some(m), true, Some(k)) = (m, p.train, classes.iter().position(|&c| c == p.digit)) {
            xs.push(m.clone());
            ys.push(k);
        }
    }
    let names: Vec<String> = classes.iter().map(|c| c.to_string()).collect();
    let (model, _) = PostureModel::train(&xs, &ys, names, params.clone()).unwrap();
    let (mut n, mut right, mut failed) = (0, 0, 0);
    for (m, p) in test_masks.iter().zip(photos) {
        let Some(k) = classes.iter().position(|&c| c == p.digit) else { continue };
        if p.train {
            continue;
        }
        n += 1;
        match m.as_ref().and_then(|m| model.predict_mask(m).ok()) {
            Some(pr) => right += usize::from(pr.class == k),
            None => failed += 1,
        }
    }
    (right as f64 / n.max(1) as f64, n, failed)
}

/// Nearest-neighbour resize (a stand-in camera frame from a photo).
fn resize(img: &RgbPixels, w: usize, h: usize) -> RgbPixels {
    let mut out = RgbPixels::filled(w, h, [0, 0, 0]);
    for y in 0..h {
        for x in 0..w {
            out.put(x, y, img.get(x * img.width / w, y * img.height / h));
        }
    }
    out
}

fn main() {
    let (Some(digits), Some(uci)) = (found(SIGN_DIGITS), found(SKIN_UCI)) else { return };
    let px = skin_uci::load(&uci.join(SKIN_UCI.marker)).unwrap();
    let skin = GaussianSkinModel::train(&px, 0.5).unwrap();
    let set = images::image_folder(&digits.join("Dataset")).unwrap();
    let mut photos = Vec::new();
    for (f, &l) in set.files.iter().zip(&set.labels) {
        let Some(n) = img_number(f) else { continue };
        let Ok(digit) = set.classes[l].parse::<usize>() else { continue };
        photos.push(Photo { file: f.clone(), digit, train: n < SPLIT, rgb: images::load_rgb(f).unwrap() });
    }
    let n_train = photos.iter().filter(|p| p.train).count();
    println!(
        "sign digits: {} photos ({} training people's, {} test people's; split at IMG {SPLIT}); skin model: {} UCI pixels",
        photos.len(),
        n_train,
        photos.len() - n_train,
        px.len()
    );
    let params = PostureParams::default();
    let seg = SegmentParams::default();

    // the repainted stand-in: the wall (wall-coloured pixels outside the adaptive hand region of
    // the original photo) repainted, shading kept
    let t = Instant::now();
    let mut beige = Vec::new();
    let mut grey = Vec::new();
    for p in &photos {
        if p.train {
            beige.push(None);
            grey.push(None);
            continue;
        }
        let keep = segment_frame(&p.rgb, &skin, Segmentation::Adaptive, &seg)
            .map(|r| region_in_frame(&r))
            .unwrap_or_else(|_| Mask::new(p.rgb.width, p.rgb.height));
        beige.push(Some(repaint_wall(&p.rgb, &keep, BEIGE).unwrap()));
        grey.push(Some(repaint_wall(&p.rgb, &keep, GREY).unwrap()));
    }
    println!(
        "repainted {} test photos beige and grey ({:.1} s)",
        photos.len() - n_train,
        t.elapsed().as_secs_f64()
    );
    if let Some(dir) = std::env::var_os("POSTURE_SEGMENTATION_SAMPLES") {
        // a few repainted photos to look at
        let dir = PathBuf::from(dir);
        std::fs::create_dir_all(&dir).unwrap();
        for (k, p) in photos.iter().enumerate().filter(|(_, p)| !p.train).step_by(60) {
            let name = p.file.file_stem().unwrap().to_string_lossy().to_string();
            images::save_png(beige[k].as_ref().unwrap(), &dir.join(format!("{name}_beige.png"))).unwrap();
            images::save_png(grey[k].as_ref().unwrap(), &dir.join(format!("{name}_grey.png"))).unwrap();
        }
    }

    println!(
        "\n{:<15} {:>16} {:>16} {:>16} {:>16} {:>11} {:>11}",
        "method", "10 digits", "0 vs 5", "beige wall", "grey wall", "segment ms", "train s"
    );
    let all: Vec<usize> = (0..10).collect();
    for method in Segmentation::ALL {
        let t = Instant::now();
        let masks: Vec<Option<Mask>> =
            photos.iter().map(|p| segment_frame(&p.rgb, &skin, method, &seg).ok().map(|r| r.mask)).collect();
        let seg_ms = 1e3 * t.elapsed().as_secs_f64() / photos.len() as f64;
        let on = |frames: &[Option<RgbPixels>]| -> Vec<Option<Mask>> {
            frames
                .iter()
                .map(|f| f.as_ref().and_then(|f| segment_frame(f, &skin, method, &seg).ok()).map(|r| r.mask))
                .collect()
        };
        let (beige_masks, grey_masks) = (on(&beige), on(&grey));
        let t = Instant::now();
        let ten = accuracy(&masks, &photos, &masks, &all, &params);
        let train_s = t.elapsed().as_secs_f64();
        let five = accuracy(&masks, &photos, &masks, &[0, 5], &params);
        let b = accuracy(&masks, &photos, &beige_masks, &all, &params);
        let g = accuracy(&masks, &photos, &grey_masks, &all, &params);
        let cell = |(a, n, f): (f64, usize, usize)| format!("{:.1} % ({f}/{n})", 100.0 * a);
        println!(
            "{:<15} {:>16} {:>16} {:>16} {:>16} {:>11.2} {:>11.1}",
            method.name(),
            cell(ten),
            cell(five),
            cell(b),
            cell(g),
            seg_ms,
            train_s
        );
    }
    println!("(accuracy (photos without a hand / test photos); segment ms: per 100x100 photo)");

    // speed on 640x480 frames made from test photos
    let frames: Vec<RgbPixels> =
        photos.iter().filter(|p| !p.train).step_by(40).map(|p| resize(&p.rgb, 640, 480)).collect();
    let train_masks: Vec<Mask> = photos
        .iter()
        .filter(|p| p.train)
        .filter_map(|p| segment_frame(&p.rgb, &skin, Segmentation::Baseline, &seg).ok().map(|r| r.mask))
        .take(300)
        .collect();
    let labels: Vec<usize> = (0..train_masks.len()).map(|i| i % 2).collect();
    let (model, _) =
        PostureModel::train(&train_masks, &labels, vec!["a".into(), "b".into()], params.clone()).unwrap();
    println!("\nper 640x480 frame ({} frames, {} rounds, one thread):", frames.len(), 5);
    for method in Segmentation::ALL {
        let t = Instant::now();
        for _ in 0..5 {
            for f in &frames {
                std::hint::black_box(segment_frame(f, &skin, method, &seg).ok());
            }
        }
        let seg_ms = 1e3 * t.elapsed().as_secs_f64() / (5 * frames.len()) as f64;
        let t = Instant::now();
        for _ in 0..5 {
            for f in &frames {
                std::hint::black_box(model.predict_frame(f, &skin, method).ok());
            }
        }
        let all_ms = 1e3 * t.elapsed().as_secs_f64() / (5 * frames.len()) as f64;
        println!("  {:<15} segmentation {seg_ms:>6.2} ms, whole pipeline {all_ms:>6.2} ms", method.name());
    }
}
