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

use graspdb::public_data::images::Foreground;
use graspdb::public_data::HAND_SILHOUETTES;
use graspdb::recognition::posture::segment::Segmentation;
use graspdb::recognition::posture::shapes::open_or_fist;
use graspdb::recognition::posture::{PostureModel, PostureParams};
use graspdb::workflows::posture::model::{InputMode, StoredPostureModel};
use graspdb::workflows::posture::training::{train_posture, ImageSource, SourceKind, Split};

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
    };
    ("open/fist of 200 drawn shapes".into(), StoredPostureModel::new(input, m))
}

fn main() {
    let (what, stored) = model();
    let dir = tempfile::tempdir().unwrap();

    let json = stored.save().unwrap().to_string();
    let (json_load, from_json) =
        best_of(|| StoredPostureModel::load(serde_json::from_str(&json).unwrap()).unwrap());
    let (save_time, file) = best_of(|| stored.save_file(dir.path()).unwrap());
    let (file_load, from_file) = best_of(|| StoredPostureModel::load_file(dir.path(), &file).unwrap());

    // The same weights, bit for bit, both ways.
    let reference = serde_json::to_value(&stored.model).unwrap();
    assert_eq!(serde_json::to_value(&from_json.model).unwrap(), reference);
    assert_eq!(serde_json::to_value(&from_file.model).unwrap(), reference);

    let mib = |b: usize| b as f64 / (1024.0 * 1024.0);
    println!("model: {what}");
    println!("| stored as | size | load (fastest of {ROUNDS}) |");
    println!("|---|---|---|");
    println!("| JSON in the catalog row (format 1) | {:.1} MiB | {:.3} s |", mib(json.len()), json_load);
    println!(
        "| model file (format 2, zstd CBOR, SHA-256 checked) | {:.1} MiB | {:.3} s |",
        mib(file.bytes as usize),
        file_load
    );
    println!(
        "file {:.1}x smaller, loads {:.1}x faster; writing the file (encode, fsync, rename) {:.3} s; weights equal bit for bit",
        json.len() as f64 / file.bytes as f64,
        json_load / file_load,
        save_time
    );
}
