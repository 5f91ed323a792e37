//! Size and load time of a posture model stored the two ways, measured in one run: the whole
//! model as JSON in the catalog row (format 1, older builds) and the model file under
//! `models/` (format 2: zstd CBOR, checked against the row's size and SHA-256).
//!
//! Run: `cargo bench --bench model_file` (release; figures: BENCHMARKS.md, "Model files").
//! The model is the 7-class hand-silhouette model `train posture --silhouettes-pbm` makes
//! (all 9,724 training images, about a minute to train); without that data set (README,
//! "Data sets") it says so and measures a model trained on drawn shapes instead. Each time is
//! the fastest of 3 rounds: the machine is shared, and load only ever adds time.
#![allow(clippy::unwrap_used)]

use std::time::Instant;

use graspdb::catalog::Catalog;
use graspdb::public_data::images::Foreground;
use graspdb::public_data::HAND_SILHOUETTES;
use graspdb::recognition::posture::segment::Segmentation;
use graspdb::recognition::posture::shapes::open_or_fist;
use graspdb::recognition::posture::{PostureModel, PostureParams};
use graspdb::workflows::posture::model::{InputMode, StoredPostureModel};
use graspdb::workflows::posture::training::{train_posture, ImageSource, SourceKind, Split};
use graspdb::workflows::posture::{load_posture, save_posture, POSTURE_KIND};

const ROUNDS: usize = 3;

fn best_of<T>(mut f: impl FnMut() -> T) -> (f64, T) {
    let mut best = f64::INFINITY;
    let mut out = None;
    for _ in 0..ROUNDS {
        let t = Instant::now();
        let v = f();
        best = best.min(t.elapsed().as_secs_f64());
        out = Some(v);
    }
    (best, out.unwrap())
}

fn model() -> (String, StoredPostureModel) {
    if let Some(dir) = HAND_SILHOUETTES.find() {
        let src = ImageSource {
            kind: SourceKind::SilhouettesPbm { dir, split: Split::Train },
            per_class: None,
            silhouette: true,
            threshold: 127,
            foreground: Foreground::Dark,
        };
        let t = Instant::now();
        let trained = train_posture(&src, None, Segmentation::Baseline, &PostureParams::default()).unwrap();
        eprintln!("trained the 7-class silhouette model in {:.1} s", t.elapsed().as_secs_f64());
        return ("7-class hand silhouettes (9,724 training images)".into(), trained.stored);
    }
    eprintln!("{}: measuring a model of drawn shapes instead", HAND_SILHOUETTES.how_to_get());
    let mut masks = Vec::new();
    let mut labels = Vec::new();
    for k in 0..200 {
        let v = k as f64;
        masks.push(open_or_fist(64, k % 2 == 0, 90.0 + 40.0 * (v * 0.77).sin(), 80.0));
        labels.push(k % 2);
    }
    let (m, _) =
        PostureModel::train(&masks, &labels, vec!["open".into(), "fist".into()], PostureParams::default())
            .unwrap();
    let input = InputMode {
        silhouette: true,
        threshold: 127,
        foreground: Foreground::Dark,
        skin_model: None,
        segmentation: Segmentation::Baseline,
        scene: None,
    };
    ("open/fist of 200 drawn shapes".into(), StoredPostureModel::new(input, m))
}

fn main() {
    let (what, stored) = model();
    let dir = tempfile::tempdir().unwrap();

    // Both through a real catalog, as `eval posture` and the posture job load a model: the
    // JSON row as older builds stored it, and the row + file this build stores.
    let catalog = Catalog::open(&dir.path().join("graspdb.sqlite")).unwrap();
    let json = stored.save().unwrap();
    let json_bytes = json.to_string().len();
    let row = catalog
        .add_model(POSTURE_KIND, "json", &serde_json::json!({}), &json, &serde_json::json!({}))
        .unwrap();
    let (json_load, from_json) = best_of(|| load_posture(&catalog, row).unwrap());
    let (save_time, id) = best_of(|| {
        save_posture(&catalog, "file", &stored.model.params, &stored, &serde_json::json!({})).unwrap()
    });
    let file = catalog.model(id).unwrap().file.unwrap();
    let (file_load, from_file) = best_of(|| load_posture(&catalog, id).unwrap());
    let (decode_only, _) = best_of(|| StoredPostureModel::load_file(dir.path(), &file).unwrap());

    // The file gives the same weights bit for bit; the JSON row need not (serde_json's
    // default float parsing is not correctly rounded in every case): count what it changed.
    let reference = serde_json::to_value(&stored.model).unwrap();
    assert_eq!(serde_json::to_value(&from_file.model).unwrap(), reference);
    let (numbers, changed) = differing_numbers(&serde_json::to_value(&from_json.model).unwrap(), &reference);

    let mib = |b: usize| b as f64 / (1024.0 * 1024.0);
    println!("model: {what}");
    println!("| stored as | size | load (fastest of {ROUNDS}) |");
    println!("|---|---|---|");
    println!("| JSON in the catalog row (format 1) | {:.1} MiB | {:.3} s |", mib(json_bytes), json_load);
    println!(
        "| model file (format 2, zstd CBOR, SHA-256 checked), row + file | {:.1} MiB | {:.3} s |",
        mib(file.bytes as usize),
        file_load
    );
    println!(
        "file {:.1}x smaller, loads {:.1}x faster; writing the file (encode, fsync, rename) {:.3} s; \
         the file's {numbers} numbers equal bit for bit, the JSON row changed {changed} of them",
        json_bytes as f64 / file.bytes as f64,
        json_load / file_load,
        save_time
    );
    println!("of the file's load, reading, checking and decoding the file itself: {decode_only:.3} s");
}

/// How many numbers two JSON documents of the same shape hold, and in how many they differ.
fn differing_numbers(a: &serde_json::Value, b: &serde_json::Value) -> (usize, usize) {
    use serde_json::Value;
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => (1, usize::from(x != y)),
        (Value::Array(x), Value::Array(y)) => {
            assert_eq!(x.len(), y.len(), "arrays of another length");
            x.iter().zip(y).map(|(p, q)| differing_numbers(p, q)).fold((0, 0), |s, d| (s.0 + d.0, s.1 + d.1))
        }
        (Value::Object(x), Value::Object(y)) => {
            assert_eq!(x.len(), y.len(), "objects of another shape");
            x.iter().map(|(k, p)| differing_numbers(p, &y[k])).fold((0, 0), |s, d| (s.0 + d.0, s.1 + d.1))
        }
        (x, y) => {
            assert_eq!(x, y);
            (0, 0)
        }
    }
}
