//! `graspdb train|eval posture|skin|idsc|keypoints` through the binary: the plumbing and the
//! errors on drawn inputs (no data set needed), the figures on small slices of the public data
//! sets, skipped with a message where a set is absent (debug builds: kept small).
#![allow(clippy::unwrap_used)]

mod common;

use std::io::Write;
use std::path::{Path, PathBuf};

use common::{graspdb, json_of};
use graspdb::public_data::{images, silhouettes, HAND_SILHOUETTES, KIMIA99, SKIN_UCI};
use graspdb::recognition::posture::{Mask, RgbImage};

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
    let data = tmp.path().join("data");
    let px = uci_slice(&uci, tmp.path());
    let v = json_of(&graspdb(&data, &["--json", "train", "skin", "--pixels", px.to_str().unwrap()]));
    assert!(v["model"].as_i64().unwrap() > 0);
    assert!(v["training_fit"]["accuracy"].as_f64().unwrap() > 0.95);
    let v = json_of(&graspdb(
        &data,
        &["--json", "eval", "skin", "--pixels", px.to_str().unwrap(), "--seed", "3"],
    ));
    for m in ["gaussian", "histogram"] {
        let acc = v[m]["accuracy"].as_f64().unwrap();
        assert!(acc > 0.95, "{m} accuracy {acc}");
        assert!(v[m]["tpr"].as_f64().unwrap() > 0.9 && v[m]["fpr"].as_f64().unwrap() < 0.05);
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
    let mut img = RgbImage::filled(40, 30, [40, 90, 140]);
    let mut mask = Mask::new(40, 30);
    for y in 5..25 {
        for x in 10..30 {
            img.put(x, y, [205 + (x % 7) as u8, 150 + (y % 5) as u8, 125]);
            mask.set(x, y, true);
        }
    }
    images::save_png(&img, &pairs.join("a.png")).unwrap();
    common::save_mask_png(&mask, &pairs.join("a_mask.png"));
    let v = json_of(&graspdb(&data, &["--json", "train", "skin", "--masks", pairs.to_str().unwrap()]));
    assert_eq!(v["pixels"].as_u64(), Some(1200));
    assert_eq!(v["skin_pixels"].as_u64(), Some(400));
    // bad input
    std::fs::write(tmp.path().join("bad.txt"), "1 2 3 7\n").unwrap();
    let out = graspdb(&data, &["train", "skin", "--pixels", tmp.path().join("bad.txt").to_str().unwrap()]);
    fails_with(&out, 1, "label");
}

#[test]
fn posture_on_hand_silhouettes() {
    let Some(sil) = HAND_SILHOUETTES.or_skip() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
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
    // train from the PBM records directly
    let v = json_of(&graspdb(
        &data,
        &["--json", "train", "posture", "--silhouettes-pbm", sil.to_str().unwrap(), "--per-class", "30"],
    ));
    let id = v["model"].as_i64().unwrap();
    assert_eq!(v["images"].as_u64(), Some(210));
    let ids = id.to_string();
    let v = json_of(&graspdb(
        &data,
        &["--json", "eval", "posture", "--model", &ids, "--images", folder.to_str().unwrap(), "--silhouette"],
    ));
    let classes: Vec<&str> = v["classes"].as_array().unwrap().iter().map(|c| c.as_str().unwrap()).collect();
    assert_eq!(classes, silhouettes::CLASS_NAMES);
    let conf = v["confusion"].as_array().unwrap();
    assert_eq!(conf.len(), 7);
    for row in conf {
        let row = row.as_array().unwrap();
        assert_eq!(row.len(), 7);
        assert_eq!(row.iter().map(|x| x.as_u64().unwrap()).sum::<u64>(), 12);
    }
    let acc = v["accuracy"].as_f64().unwrap();
    assert!(acc > 0.5, "accuracy {acc} (chance 0.14)");
    assert_eq!(v["recall"].as_array().unwrap().len(), 7);
}

/// Training from a class-per-folder set and evaluating on another, and the errors, on drawn hands.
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
    images::save_png(&RgbImage::filled(8, 8, [200, 150, 120]), &dir.join("x.png")).unwrap();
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

/// The whole Kimia-99 set (slow in debug builds): `cargo test --release --test posture_cli -- --ignored`.
#[test]
#[ignore]
fn kimia99_full() {
    let Some(src) = KIMIA99.or_skip() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let v = json_of(&graspdb(
        &tmp.path().join("data"),
        &["--json", "eval", "idsc", "--retrieval", src.to_str().unwrap()],
    ));
    assert_eq!(v["shapes"].as_u64(), Some(99));
    assert!(v["top_k_sum"].as_u64().unwrap() >= 951, "{v}");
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
