//! Reach-to-grasp recognition throughput from archived sessions: MCAP read + reach
//! segmentation + feature extraction + classification, per session (one reach each).
//!
//! Setup: a cohort trial per session (motion model, 240 Hz, six roles) imported as an MCAP
//! session in a temp data dir; a model trained on the same cohort.

use std::collections::BTreeMap;
use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use graspdb::archive::import::{import_trajectory_csv, ImportRequest};
use graspdb::archive::trajectory::read_trajectory;
use graspdb::paths::DataDir;
use graspdb::recognition::trajectory::{
    classify, extract_features, segment_reaches, train_trajectories, ClassifyParams, FeatureParams,
    SegmentParams, TrainParams,
};
use graspdb::workflows::trajectory::cohort::{cut_reaches, generate_cohort, CohortParams};

fn bench(c: &mut Criterion) {
    let dir = tempfile::tempdir().expect("temp dir");
    let data = DataDir::create(dir.path()).expect("data dir");
    let cohort =
        generate_cohort(&CohortParams { subjects: 2, trials_per_class: 4, ..CohortParams::default() });
    let mut files = Vec::new();
    for (i, tr) in cohort.iter().enumerate() {
        let csv = dir.path().join(format!("t{i}.csv"));
        let t = &tr.recording;
        let roles: Vec<&String> = t.roles.keys().collect();
        let mut s = String::from("t_s");
        for r in &roles {
            s.push_str(&format!(",{r}_x,{r}_y,{r}_z"));
        }
        s.push('\n');
        for (k, ts) in t.t_s.iter().enumerate() {
            s.push_str(&format!("{ts:.6}"));
            for r in &roles {
                let p = t.roles[*r][k];
                s.push_str(&format!(",{:.6},{:.6},{:.6}", p[0], p[1], p[2]));
            }
            s.push('\n');
        }
        std::fs::write(&csv, s).expect("write csv");
        let rep = import_trajectory_csv(
            &data,
            &ImportRequest {
                file: &csv,
                scenario: "bench",
                subject: "s",
                labels: BTreeMap::from([("grasp".to_string(), tr.label.clone())]),
                object: None,
            },
        )
        .expect("import");
        files.push(rep.file);
    }
    let segment = SegmentParams::default();
    let (trials, _) = cut_reaches(&cohort, &segment).expect("cut");
    let examples: Vec<(&str, &_)> = trials.iter().map(|t| (t.label.as_str(), &t.trajectory)).collect();
    let model =
        train_trajectories(&examples, &FeatureParams::default(), &TrainParams::default()).expect("train");
    let params = ClassifyParams::default();
    let mut g = c.benchmark_group("trajectory");
    g.throughput(Throughput::Elements(files.len() as u64));
    g.sample_size(20);
    g.bench_function("read_segment_classify", |b| {
        b.iter(|| {
            let mut n = 0;
            for f in &files {
                let st = read_trajectory(f, None).expect("read");
                for m in
                    segment_reaches(&st.trajectory, &segment).expect("segment").iter().filter(|m| m.is_reach)
                {
                    let feats = extract_features(&st.trajectory.slice(m.start, m.end), &model.features)
                        .expect("features");
                    black_box(classify(&model, &feats, &params).expect("classify"));
                    n += 1;
                }
            }
            black_box(n)
        })
    });
    g.bench_function("segment_classify_in_memory", |b| {
        let loaded: Vec<_> =
            files.iter().map(|f| read_trajectory(f, None).expect("read").trajectory).collect();
        b.iter(|| {
            for t in &loaded {
                for m in segment_reaches(t, &segment).expect("segment").iter().filter(|m| m.is_reach) {
                    let feats =
                        extract_features(&t.slice(m.start, m.end), &model.features).expect("features");
                    black_box(classify(&model, &feats, &params).expect("classify"));
                }
            }
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
