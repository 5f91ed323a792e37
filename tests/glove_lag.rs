//! The relation `workflows::sync` relies on between the emulated glove and the tracker,
//! checked with the calibration crate's lag estimator on the emulator's motion model.
//! (Moved here from `calibration::lag`: the pure crate does not depend on the device crate.)

use firmware_host::motion::{MotionConfig, MotionModel, SubjectParams};
use graspdb::calibration::lag::{signal_lag, LagParams, LagStatus, Track};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// The relation `workflows::sync` relies on, checked against the emulated glove: its
/// flexure rule (`firmware_host::emu::grip`: closure from the thumb–index gap, the
/// fingertips' low-passed speed and their distance to the object; not public, so restated
/// here) on the motion model's poses. Away from the object (> 12 cm) the flexure follows
/// the aperture with no lag, so with the two emulators on one epoch the glove's lag is 0.
#[test]
fn the_emulated_gloves_flexure_follows_the_aperture_away_from_the_object() {
    let subject = SubjectParams::sample(3);
    let mut model =
        MotionModel::new(MotionConfig { seed: 3, subject: subject.clone(), ..MotionConfig::default() });
    let dist = |a: [f64; 3], b: [f64; 3]| (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt();
    let smooth = |e0: f64, e1: f64, x: f64| {
        let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
        t * t * (3.0 - 2.0 * t)
    };
    let (mut aperture, mut away) = (Track::new(0.05), Track::new(0.05));
    let mut glove = Vec::new();
    let mut last: Option<(f64, [f64; 3])> = None;
    let mut speed = 0.0;
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let noise = Normal::new(0.0, 0.004).unwrap();
    for k in 0..(20.0 * 240.0) as usize {
        let t = k as f64 / 240.0;
        let poses = model.sample(t);
        let at = |r: &str| poses.iter().find(|p| p.role == r).map(|p| p.position_m).unwrap();
        let tips: Vec<[f64; 3]> =
            ["thumb", "index", "middle", "ring", "little"].iter().map(|r| at(r)).collect();
        let c: [f64; 3] = std::array::from_fn(|i| tips.iter().map(|p| p[i]).sum::<f64>() / 5.0);
        let gap = dist(at("index"), at("thumb"));
        aperture.push(t, [gap]);
        let d = dist(c, at("object"));
        away.push(t, [d]);
        // the emulator's rule, sampled at the glove's 75 Hz (every 3.2 tracker samples)
        if let Some((t0, c0)) = last {
            let kf = 1.0 - (-(t - t0) / 0.08_f64).exp();
            let c1: [f64; 3] = std::array::from_fn(|i| c0[i] + kf * (c[i] - c0[i]));
            speed = dist(c1, c0) / (t - t0);
            last = Some((t, c1));
        } else {
            last = Some((t, c));
        }
        if k % 16 == 0 || k % 16 == 3 || k % 16 == 6 || k % 16 == 10 || k % 16 == 13 {
            let open = (gap - 0.050_54 * subject.hand_scale) / (0.9 * 0.045 * subject.aperture_scale);
            let grasp = (1.0 - smooth(0.07, 0.12, d)) * (1.0 - smooth(0.04, 0.15, speed));
            let closure = (grasp + (1.0 - grasp) * 0.35 * (1.0 - open.clamp(0.0, 1.0))).clamp(0.0, 1.0);
            glove.push((t, closure + noise.sample(&mut rng)));
        }
    }
    let usable = |t: f64| away.at(t).is_some_and(|[d]| d > 0.12);
    let est = signal_lag(&aperture, &glove, usable, &LagParams::glove());
    assert_eq!(est.status, LagStatus::Ok, "{est:?}");
    let lag = est.lag_ms.unwrap();
    eprintln!("emulated glove rule, same epoch: {lag:.3} ± {:.3} ms", est.uncertainty_ms.unwrap());
    assert!(lag.abs() < 2.0, "{est:?}");
    // and 40 ms late stamps are found as such
    let late: Vec<(f64, f64)> = glove.iter().map(|&(t, y)| (t + 0.04, y)).collect();
    let est = signal_lag(&aperture, &late, |t| usable(t - 0.04), &LagParams::glove());
    assert!((est.lag_ms.unwrap() - 40.0).abs() < 2.0, "{est:?}");
}
