//! Hand-posture speed: IDSC descriptors per second (n = 100), DP matches per second (χ² cost
//! matrix + DP over all 100 start points) and frames per second of the whole colour pipeline on
//! 640×480 frames, and per segmentation method the segmentation alone and the whole pipeline
//! through it; and, in the same run, the independent NumPy/SciPy implementation
//! (`tests/python/idsc_reference.py`) on the same masks, when `python3` with NumPy/SciPy is there.
//!
//! Run: `cargo bench --bench posture` (figures: BENCHMARKS.md). Authors' figures: 0.1 s per
//! descriptor, 4 ms per match.
#![allow(clippy::unwrap_used)]

use std::hint::black_box;
use std::path::Path;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use graspdb::public_data::{images, silhouettes, skin_uci, HAND_SILHOUETTES, KIMIA99, SKIN_UCI};
use graspdb::recognition::posture::rng::SplitMix64;
use graspdb::recognition::posture::scene::{
    guided_region, hand_mask, BackgroundBuilder, BackgroundParams, HandSegmentParams,
};
use graspdb::recognition::posture::segment::{segment_frame, Segmentation};
use graspdb::recognition::posture::skin::{GaussianSkinModel, SegmentParams};
use graspdb::recognition::posture::{idsc, matching, IdscParams, Mask, MatchParams};
use graspdb::recognition::posture::{PostureModel, PostureParams, RgbPixels};

/// A skin-coloured hand (palm + fingers, rotated) on a textured background, 640×480.
fn synthetic_frame(fingers: usize, angle: f64, rng: &mut SplitMix64) -> RgbPixels {
    synthetic_scene(Some((fingers, angle)), rng)
}

/// The textured background with (`Some((fingers, angle))`) or without a hand, 640×480.
fn synthetic_scene(hand_pose: Option<(usize, f64)>, rng: &mut SplitMix64) -> RgbPixels {
    let (fingers, angle) = hand_pose.unwrap_or((0, 0.0));
    let (w, h) = (640usize, 480usize);
    let mut img = RgbPixels::filled(w, h, [0, 0, 0]);
    let (c, s) = (angle.cos(), angle.sin());
    for y in 0..h {
        for x in 0..w {
            let n = (rng.next_f64() * 20.0) as u8;
            let bg = [40 + n, 70 + ((x / 40 + y / 40) % 2) as u8 * 30 + n, 120 + n];
            let (dx, dy) = (x as f64 - 320.0, y as f64 - 260.0);
            let (u, v) = (c * dx + s * dy, -s * dx + c * dy);
            let mut hand = hand_pose.is_some() && u * u + v * v <= 55.0f64.powi(2);
            for f in 0..fingers {
                let fu = -45.0 + 90.0 * f as f64 / (fingers.max(2) - 1) as f64;
                if hand_pose.is_some() && (u - fu).abs() <= 10.0 && v < 0.0 && v > -130.0 {
                    hand = true;
                }
            }
            img.put(x, y, if hand { [205 + n / 2, 150 + n / 2, 125 + n / 2] } else { bg });
        }
    }
    img
}

fn write_pbm(m: &Mask, path: &Path) {
    let mut bytes = format!("P4\n{} {}\n", m.width, m.height).into_bytes();
    let rb = m.width.div_ceil(8);
    for y in 0..m.height {
        let mut row = vec![0u8; rb];
        for x in 0..m.width {
            if m.get(x, y) {
                row[x / 8] |= 0x80 >> (x % 8);
            }
        }
        bytes.extend(row);
    }
    std::fs::write(path, bytes).unwrap();
}

/// Runs the Python implementation on the same 10 Kimia masks and prints its timings.
fn python_reference(masks: &[Mask]) {
    let dir = std::env::temp_dir().join(format!("graspdb-posture-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut files = Vec::new();
    for (k, m) in masks.iter().enumerate() {
        let p = dir.join(format!("kimia-{k}.pbm"));
        write_pbm(m, &p);
        files.push(p);
    }
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/idsc_reference.py");
    let out = std::process::Command::new("python3").arg(&script).arg("--masks").args(&files).output();
    match out {
        Ok(o) if o.status.success() => {
            for line in String::from_utf8_lossy(&o.stdout).lines().filter(|l| l.starts_with("python")) {
                println!("independent implementation (NumPy/SciPy, same {} masks): {line}", masks.len());
            }
        }
        Ok(o) => println!("python reference failed: {}", String::from_utf8_lossy(&o.stderr)),
        Err(e) => println!("python reference not run: {e}"),
    }
    let _ = std::fs::remove_dir_all(&dir);
}

fn bench(c: &mut Criterion) {
    // the figures are on the public sets (comparable with the authors' and the references')
    let (Some(kimia), Some(uci), Some(sil)) =
        (KIMIA99.or_skip(), SKIN_UCI.or_skip(), HAND_SILHOUETTES.or_skip())
    else {
        return;
    };
    let (_, masks) = images::kimia99(&kimia).unwrap();
    let p = IdscParams::default();
    let descs: Vec<_> = masks.iter().map(|m| idsc::describe(m, &p).unwrap()).collect();
    let sample: Vec<Mask> = masks.iter().step_by(10).cloned().collect();
    python_reference(&sample);

    let mut g = c.benchmark_group("posture");
    g.sample_size(20);
    g.throughput(Throughput::Elements(sample.len() as u64));
    g.bench_function("idsc_descriptor_n100_kimia", |b| {
        b.iter(|| {
            for m in &sample {
                black_box(idsc::describe(m, &p).unwrap());
            }
        })
    });
    let mp = MatchParams::default();
    let pairs: Vec<(usize, usize)> = (0..20).map(|k| (k * 5 % 99, (k * 7 + 3) % 99)).collect();
    g.throughput(Throughput::Elements(pairs.len() as u64));
    g.bench_function("dp_match_all_shifts_n100", |b| {
        b.iter(|| {
            for &(i, j) in &pairs {
                black_box(matching::shape_distance(&descs[i], &descs[j], &mp).unwrap());
            }
        })
    });
    // the two halves of a match: the χ² cost matrix, and the DP over all 100 start points on it
    g.bench_function("chi2_cost_matrix_n100", |b| {
        b.iter(|| {
            for &(i, j) in &pairs {
                black_box(matching::cost_matrix(&descs[i], &descs[j]).unwrap());
            }
        })
    });
    let mats: Vec<Vec<f32>> =
        pairs.iter().map(|&(i, j)| matching::cost_matrix(&descs[i], &descs[j]).unwrap()).collect();
    g.bench_function("dp_only_all_shifts_n100", |b| {
        b.iter(|| {
            for c in &mats {
                black_box(matching::best_shift(c, 100, 100, mp.occlusion_penalty));
            }
        })
    });

    let px = skin_uci::load(&uci.join("Skin_NonSkin.txt")).unwrap();
    let skin = GaussianSkinModel::train(&px, 0.5).unwrap();
    let (train, _) = silhouettes::load(&sil).unwrap();
    let names: Vec<String> = silhouettes::CLASS_NAMES.iter().map(|s| s.to_string()).collect();
    let (model, _) =
        PostureModel::train(&train.masks[..1500], &train.labels[..1500], names, PostureParams::default())
            .unwrap();
    let mut rng = SplitMix64::new(7);
    let frames: Vec<RgbPixels> =
        (0..6).map(|i| synthetic_frame(5 - (i % 3) * 2, -0.4 + 0.1 * i as f64, &mut rng)).collect();
    g.throughput(Throughput::Elements(frames.len() as u64));
    g.bench_function("frame_pipeline_640x480", |b| {
        b.iter(|| {
            for f in &frames {
                black_box(model.predict_frame(f, &skin, Segmentation::Baseline).unwrap());
            }
        })
    });
    // each segmentation method alone, and the whole pipeline through it
    let seg = SegmentParams::default();
    for method in Segmentation::ALL {
        g.bench_function(format!("segment_640x480_{method}"), |b| {
            b.iter(|| {
                for f in &frames {
                    black_box(segment_frame(f, &skin, method, &seg).unwrap());
                }
            })
        });
        g.bench_function(format!("frame_pipeline_640x480_{method}"), |b| {
            b.iter(|| {
                for f in &frames {
                    black_box(model.predict_frame(f, &skin, method).unwrap());
                }
            })
        });
    }
    // `scene` (models of `train hand-state`): per frame, the hand mask against the session's
    // background, the region in the guide box, and the model; per session and camera, the
    // background's median of 96 frames (each with a hand box left out), done once
    let empty: Vec<RgbPixels> = (0..BackgroundParams::default().max_frames)
        .map(|k| {
            let mut rng = SplitMix64::new(100 + k as u64);
            synthetic_scene(None, &mut rng)
        })
        .collect();
    let build = || {
        let mut b = BackgroundBuilder::new(640, 480, BackgroundParams::default());
        for (k, f) in empty.iter().enumerate() {
            let x = 40 + (k * 37) % 400;
            b.add(f, Some([x, 100, x + 180, 380])).unwrap();
        }
        b.build().unwrap()
    };
    let background = build();
    let hp = HandSegmentParams::default();
    let guide = Some([180, 80, 460, 440]);
    g.bench_function("frame_pipeline_640x480_scene", |b| {
        b.iter(|| {
            for f in &frames {
                let mask = hand_mask(f, &background, &hp).unwrap();
                black_box(model.predict_region(guided_region(&mask, guide, &hp).unwrap()).unwrap());
            }
        })
    });
    g.finish();
    let mut once = c.benchmark_group("posture_session");
    once.sample_size(10);
    once.bench_function("scene_background_640x480_of_96_frames", |b| b.iter(|| black_box(build())));
    once.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
