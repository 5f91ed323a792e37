//! The measurements behind the posture recogniser's defaults: 7-class test accuracy on the hand
//! silhouettes (train split 9 724 images, test split 667) for the default parameters and one
//! change at a time — the feature (canonical arcs vs a 64-word bag of IDSC codewords), the SVM's
//! box constraint C, the samples a narrow orientation bin borrows (`min_per_bin`), and a single
//! orientation bin.
//!
//! Run: `cargo run --release --example posture_variants` (several minutes: one training per
//! variant). Needs the hand-silhouette set (README, "Data sets"); says so and exits without it.
//! The doc comments of `FeatureKind`, `SvmParams::c` and `PostureParams::min_per_bin` quote its
//! figures.
#![allow(clippy::unwrap_used)]

use std::time::Instant;

use graspdb::public_data::{silhouettes, HAND_SILHOUETTES};
use graspdb::recognition::posture::eval::evaluate_silhouettes;
use graspdb::recognition::posture::features::FeatureKind;
use graspdb::recognition::posture::PostureParams;

fn main() {
    let Some(dir) = HAND_SILHOUETTES.or_skip() else { return };
    let (train, test) = silhouettes::load(&dir).unwrap();
    let names: Vec<String> = silhouettes::CLASS_NAMES.iter().map(|s| s.to_string()).collect();
    let open = names.iter().position(|n| n == "five").unwrap();
    let closed = names.iter().position(|n| n == "fist").unwrap();
    let base = PostureParams::default();
    let mut variants: Vec<(String, PostureParams)> = vec![("defaults".into(), base.clone())];
    variants.push((
        "feature: bag of 64 IDSC codewords".into(),
        PostureParams { feature: FeatureKind::BagOfWords { k: 64 }, ..base.clone() },
    ));
    for c in [30.0, 100.0] {
        let mut p = base.clone();
        p.svm.c = c;
        variants.push((format!("SVM C = {c}"), p));
    }
    for min in [150, 1500] {
        variants.push((format!("min_per_bin = {min}"), PostureParams { min_per_bin: min, ..base.clone() }));
    }
    variants.push(("one orientation bin".into(), PostureParams { n_orientation_bins: 1, ..base.clone() }));
    println!(
        "hand silhouettes: {} training images, {} test images; defaults: {:?}, C = {}, min_per_bin = {}",
        train.masks.len(),
        test.masks.len(),
        base.feature,
        base.svm.c,
        base.min_per_bin
    );
    for (name, params) in &variants {
        let t = Instant::now();
        let reports = evaluate_silhouettes(
            &train.masks,
            &train.labels,
            &test.masks,
            &test.labels,
            &names,
            std::slice::from_ref(params),
            open,
            closed,
        )
        .unwrap();
        let r = &reports[0];
        let correct = (r.seven_class.accuracy * r.seven_class.n as f64).round();
        println!(
            "  {name:<36} 7-class {:.1} % ({correct} of {}), open/closed model {:.1} %  ({:.0} s)",
            100.0 * r.seven_class.accuracy,
            r.seven_class.n,
            100.0 * r.open_closed_binary_model.accuracy,
            t.elapsed().as_secs_f64()
        );
    }
}
