//! `graspdb train|eval posture|skin|idsc|keypoints`: the figures through the library
//! (`workflows::posture::training`) on drawn inputs (no data set needed) and on small slices
//! of the public data sets, skipped with a message where a set is absent (debug builds: kept
//! small); through the binary only what crosses the process boundary: exit codes, messages on
//! stderr, the `--json` documents on stdout.
#![allow(clippy::unwrap_used)]

mod common;

use std::io::Write;
use std::path::{Path, PathBuf};

use common::{graspdb, json_of};
use graspdb::catalog::Catalog;
use graspdb::paths::DataDir;
use graspdb::public_data::images::Foreground;
use graspdb::public_data::{images, silhouettes, skin_uci, HAND_SILHOUETTES, KIMIA99, SKIN_UCI};
use graspdb::recognition::posture::eval::{evaluate_skin, BinaryMetrics};
use graspdb::recognition::posture::segment::Segmentation;
use graspdb::recognition::posture::skin::{GaussianSkinModel, SkinClassifier};
use graspdb::recognition::posture::{Mask, PostureParams, RgbPixels};
use graspdb::workflows::posture::training::{
    evaluate_posture, skin_pixels_from_masks, train_posture, ImageSource, SourceKind, Split,
};
use graspdb::workflows::posture::{load_posture, save_posture};

/// A catalog in a fresh data directory, as the binary would open it.
fn catalog_in(dir: &Path) -> (DataDir, Catalog) {
    let data = DataDir::create(dir).unwrap();
    let catalog = Catalog::open(&data.catalog()).unwrap();
    (data, catalog)
}

/// `train posture` / `eval posture` defaults: masks, threshold 127, bright hand.
fn masks_in(kind: SourceKind, per_class: Option<usize>) -> ImageSource {
    ImageSource { kind, per_class, silhouette: true, threshold: 127, foreground: Foreground::Light }
}

/// What `train posture` stores and `eval posture` reads back: the model through the catalog.
fn train_store_reload(
    dir: &Path,
    src: &ImageSource,
) -> (i64, [graspdb::workflows::posture::StoredPostureModel; 2], usize) {
    let (_, catalog) = catalog_in(dir);
    let params = PostureParams { seed: 1, ..PostureParams::default() };
    let trained = train_posture(src, None, Segmentation::Baseline, &params).unwrap();
    let id =
        save_posture(&catalog, "posture", &params, &trained.stored, &trained.training_json(src)).unwrap();
    let loaded = load_posture(&catalog, id).unwrap();
    assert_eq!(loaded.input, trained.stored.input);
    // a model stored before the segmentation field existed loads as the baseline
    let mut old = trained.stored.save().unwrap();
    assert!(old["input"].as_object_mut().unwrap().remove("segmentation").is_some());
    let old = graspdb::workflows::posture::StoredPostureModel::load(old).unwrap();
    assert_eq!(old.input.segmentation, Segmentation::Baseline);
    assert_eq!(loaded.model.class_names, trained.stored.model.class_names);
    assert_eq!(
        serde_json::to_value(&loaded.model.params).unwrap(),
        serde_json::to_value(&trained.stored.model.params).unwrap()
    );
    (id, [loaded, trained.stored], trained.images)
}

fn fails_with(out: &std::process::Output, code: i32, needle: &str) {
    assert_eq!(out.status.code(), Some(code), "stderr: {}", String::from_utf8_lossy(&out.stderr));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains(needle), "stderr {err:?} lacks {needle:?}");
}

fn uci_slice(uci: &Path, dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(uci.join("Skin_NonSkin.txt")).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    // every 40th row: ~6 100 pixels of both labels
    let p = dir.join("pixels.txt");
    let mut f = std::fs::File::create(&p).unwrap();
    for l in lines.iter().step_by(40) {
        writeln!(f, "{l}").unwrap();
    }
    p
}

#[test]
fn skin_train_and_eval_on_uci() {
    let Some(uci) = SKIN_UCI.or_skip() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let px = uci_slice(&uci, tmp.path());
    // as `train skin --pixels` (prior 0.5) and `eval skin --seed 3` (defaults: 0.7, 0.5, 32 bins)
    let pixels = skin_uci::load(&px).unwrap();
    let model = GaussianSkinModel::train(&pixels, 0.5).unwrap();
    let fit = BinaryMetrics::from_pairs(pixels.iter().map(|p| (p.skin, model.is_skin(p.rgb))));
    assert!(fit.accuracy > 0.95, "training accuracy {}", fit.accuracy);
    let r = evaluate_skin(&pixels, 0.7, 3, 0.5, 32).unwrap();
    for (m, f) in [("gaussian", &r.gaussian), ("histogram", &r.histogram)] {
        assert!(f.accuracy > 0.95, "{m} accuracy {}", f.accuracy);
        assert!(f.tpr > 0.9 && f.fpr < 0.05, "{m}: {f:?}");
    }
}

#[test]
fn skin_from_drawn_pixels_masks_and_bad_input() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let px = tmp.path().join("drawn.txt");
    let skin_rows = common::write_drawn_pixels(&px);
    let v = json_of(&graspdb(&data, &["--json", "train", "skin", "--pixels", px.to_str().unwrap()]));
    assert!(v["model"].as_i64().unwrap() > 0);
    assert_eq!(v["skin_pixels"].as_u64(), Some(skin_rows as u64), "{v}");
    // image + mask pairs
    let pairs = tmp.path().join("pairs");
    std::fs::create_dir_all(&pairs).unwrap();
    let mut img = RgbPixels::filled(40, 30, [40, 90, 140]);
    let mut mask = Mask::new(40, 30);
    for y in 5..25 {
        for x in 10..30 {
            img.put(x, y, [205 + (x % 7) as u8, 150 + (y % 5) as u8, 125]);
            mask.set(x, y, true);
        }
    }
    images::save_png(&img, &pairs.join("a.png")).unwrap();
    common::save_mask_png(&mask, &pairs.join("a_mask.png"));
    let pixels = skin_pixels_from_masks(&pairs).unwrap();
    assert_eq!(pixels.len(), 1200);
    assert_eq!(pixels.iter().filter(|p| p.skin).count(), 400);
    let e = skin_pixels_from_masks(tmp.path()).unwrap_err().to_string();
    assert!(e.contains("no <name>.<ext> + <name>_mask.<ext> pairs"), "{e}");
    // bad input
    std::fs::write(tmp.path().join("bad.txt"), "1 2 3 7\n").unwrap();
    let out = graspdb(&data, &["train", "skin", "--pixels", tmp.path().join("bad.txt").to_str().unwrap()]);
    fails_with(&out, 1, "label");
}

#[test]
fn posture_on_hand_silhouettes() {
    let Some(sil) = HAND_SILHOUETTES.or_skip() else { return };
    let tmp = tempfile::tempdir().unwrap();
    // test split exported as a folder per class (12 per class)
    let d = sil.join("derived");
    let test =
        silhouettes::load_split(&d.join("test_667_images_64x64.pbm"), &d.join("test_labels.txt")).unwrap();
    let folder = tmp.path().join("test");
    let mut count = [0usize; 7];
    for (m, &l) in test.masks.iter().zip(&test.labels) {
        if count[l] < 12 {
            let dir = folder.join(silhouettes::CLASS_NAMES[l]);
            std::fs::create_dir_all(&dir).unwrap();
            common::save_mask_png(m, &dir.join(format!("{:03}.png", count[l])));
            count[l] += 1;
        }
    }
    // train from the PBM records directly, 30 per class
    let pbm = masks_in(SourceKind::SilhouettesPbm { dir: sil.clone(), split: Split::Train }, Some(30));
    let (id, [stored, trained], images) = train_store_reload(&tmp.path().join("data"), &pbm);
    assert_eq!(images, 210);
    let test = masks_in(SourceKind::Folder(folder), None);
    let r = evaluate_posture(&stored, id, &test, None).unwrap();
    assert_eq!(
        r,
        evaluate_posture(&trained, id, &test, None).unwrap(),
        "the reloaded model classifies alike"
    );
    assert_eq!(r.class_names, silhouettes::CLASS_NAMES);
    assert_eq!(r.confusion.len(), 7);
    for row in &r.confusion {
        assert_eq!(row.len(), 7);
        assert_eq!(row.iter().sum::<usize>(), 12);
    }
    assert!(r.accuracy > 0.5, "accuracy {} (chance 0.14)", r.accuracy);
    assert_eq!(r.recall.len(), 7);
}

/// Training from a class-per-folder set and evaluating on another, on drawn hands.
#[test]
fn posture_from_drawn_hands() {
    let tmp = tempfile::tempdir().unwrap();
    let (train, test) = (tmp.path().join("train"), tmp.path().join("test"));
    common::write_drawn_hands(&train, 12, 0);
    common::write_drawn_hands(&test, 6, 100);
    let (id, [stored, trained], images) =
        train_store_reload(&tmp.path().join("data"), &masks_in(SourceKind::Folder(train), None));
    assert_eq!(images, 24);
    assert!(stored.input.silhouette && stored.input.skin_model.is_none(), "{:?}", stored.input);
    let held_out = masks_in(SourceKind::Folder(test.clone()), None);
    let r = evaluate_posture(&stored, id, &held_out, None).unwrap();
    assert_eq!(
        r,
        evaluate_posture(&trained, id, &held_out, None).unwrap(),
        "the reloaded model classifies alike"
    );
    assert_eq!(r.class_names.len(), 2, "{:?}", r.class_names);
    assert!(r.class_names.iter().any(|c| c == "open") && r.class_names.iter().any(|c| c == "fist"));
    assert!(r.accuracy >= 0.9, "open vs fist on drawn hands: accuracy {}", r.accuracy);
    // a class the model does not know is named
    let other = tmp.path().join("other");
    common::write_drawn_hands(&other, 1, 0);
    std::fs::rename(other.join("fist"), other.join("claw")).unwrap();
    let e = evaluate_posture(&stored, id, &masks_in(SourceKind::Folder(other), None), None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("\"claw\"") && e.contains(&format!("model {id}")), "{e}");
}

/// The binary: the `--json` documents of `train posture` / `eval posture` on stdout, and the
/// exit codes and messages of its errors.
#[test]
fn posture_from_drawn_hands_and_errors() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let (train, test) = (tmp.path().join("train"), tmp.path().join("test"));
    common::write_drawn_hands(&train, 12, 0);
    common::write_drawn_hands(&test, 6, 100);
    let v = json_of(&graspdb(
        &data,
        &["--json", "train", "posture", "--images", train.to_str().unwrap(), "--silhouette", "--name", "f"],
    ));
    let id = v["model"].as_i64().unwrap();
    assert_eq!(v["images"].as_u64(), Some(24));
    assert_eq!(v["name"], "f");
    for key in ["classes", "no_hand", "summary", "seconds"] {
        assert!(!v[key].is_null(), "train posture --json lacks {key}: {v}");
    }
    let ids = id.to_string();
    let folder = test;
    let v = json_of(&graspdb(
        &data,
        &["--json", "eval", "posture", "--model", &ids, "--images", folder.to_str().unwrap(), "--silhouette"],
    ));
    let classes: Vec<&str> = v["classes"].as_array().unwrap().iter().map(|c| c.as_str().unwrap()).collect();
    assert_eq!(classes.len(), 2, "{classes:?}");
    assert!(classes.contains(&"open") && classes.contains(&"fist"), "{classes:?}");
    let acc = v["accuracy"].as_f64().unwrap();
    assert!(acc >= 0.9, "open vs fist on drawn hands: accuracy {acc}");
    for key in ["model", "n", "failed", "recall", "confusion"] {
        assert!(!v[key].is_null(), "eval posture --json lacks {key}: {v}");
    }
    assert_eq!(v["model"].as_i64(), Some(id));

    // a skin model is refused as posture model
    let px = tmp.path().join("drawn.txt");
    common::write_drawn_pixels(&px);
    let skin = json_of(&graspdb(&data, &["--json", "train", "skin", "--pixels", px.to_str().unwrap()]))
        ["model"]
        .as_i64()
        .unwrap()
        .to_string();
    let f = folder.to_str().unwrap();
    fails_with(
        &graspdb(&data, &["eval", "posture", "--model", &skin, "--images", f, "--silhouette"]),
        3,
        "skin",
    );
    fails_with(
        &graspdb(&data, &["eval", "posture", "--model", "999", "--images", f, "--silhouette"]),
        3,
        "999",
    );
    let empty = tmp.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let e = empty.to_str().unwrap();
    fails_with(&graspdb(&data, &["train", "posture", "--images", e, "--silhouette"]), 1, "no images");
    fails_with(&graspdb(&data, &["eval", "idsc", "--retrieval", e]), 1, "no shapes");
}

#[test]
fn colour_training_needs_a_skin_model() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let dir = tmp.path().join("imgs/a");
    std::fs::create_dir_all(&dir).unwrap();
    images::save_png(&RgbPixels::filled(8, 8, [200, 150, 120]), &dir.join("x.png")).unwrap();
    let out = graspdb(&data, &["train", "posture", "--images", tmp.path().join("imgs").to_str().unwrap()]);
    fails_with(&out, 1, "no skin model");
}

#[test]
fn idsc_retrieval_on_kimia_subset() {
    // 2 classes × 4 shapes in both layouts (debug builds make the full 99 × 98 matches slow: see
    // `kimia99_full` for the whole set)
    let Some(src) = KIMIA99.or_skip() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let flat = tmp.path().join("flat");
    let nested = tmp.path().join("nested");
    for c in [1, 7] {
        std::fs::create_dir_all(nested.join(format!("c{c}"))).unwrap();
        std::fs::create_dir_all(&flat).unwrap();
        for i in 1..=4 {
            let name = format!("trainimage{c}_{i}.png");
            std::fs::copy(src.join(&name), flat.join(&name)).unwrap();
            std::fs::copy(src.join(&name), nested.join(format!("c{c}/{i}.png"))).unwrap();
        }
    }
    let a = json_of(&graspdb(&data, &["--json", "eval", "idsc", "--retrieval", flat.to_str().unwrap()]));
    let b = json_of(&graspdb(&data, &["--json", "eval", "idsc", "--retrieval", nested.to_str().unwrap()]));
    assert_eq!(a["top_k"], b["top_k"]);
    assert_eq!(a["shapes"].as_u64(), Some(8));
    let top: Vec<u64> = a["top_k"].as_array().unwrap().iter().map(|x| x.as_u64().unwrap()).collect();
    assert_eq!(top.len(), 7);
    assert!(top[0] >= 7, "{top:?}");
    let bull = a["bullseye"].as_f64().unwrap();
    assert!(bull > 80.0 && bull <= 100.0);
}

#[test]
fn keypoints_eval_small() {
    let tmp = tempfile::tempdir().unwrap();
    let v = json_of(&graspdb(
        &tmp.path().join("data"),
        &["--json", "eval", "keypoints", "--train", "20", "--test", "8"],
    ));
    for fam in ["train_family", "held_out_family"] {
        assert_eq!(v[fam]["per_keypoint"].as_array().unwrap().len(), 7);
        assert_eq!(v[fam]["n_test"].as_u64(), Some(8));
    }
}
