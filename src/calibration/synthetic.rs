//! Seeded synthetic ground truth and the evaluation of the pipeline variants on it.
//!
//! Default scenario: a rectified stereo pair (f = 700 px, 640×480, principal point at the centre,
//! 9 cm baseline along +x), marker points uniform in a box 0.5 m × 0.4 m (centred between the
//! cameras) and 0.55–1.05 m deep, kept only when they project inside both images; a uniformly random
//! tracker rotation and a translation uniform in a 0.5 m ball; Gaussian noise σ = 0.5 px on every pixel
//! coordinate.

use std::fmt;

use nalgebra::{Quaternion, UnitQuaternion, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::camera::{Distortion, StereoRig, TriangulationMethod};
use crate::procedure::{
    calibrate, fit_subset, mean_sd, prepare, reprojection, CalibrationError, CalibrationOptions,
    Correspondences, ErrorVsN, ErrorVsNParams, StereoCorrespondence,
};
use crate::rigid::RigidTransform;
use crate::serde_mat::vec3_to_array;

/// Scenario settings; `Default` is the reference scenario described in the module docs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ScenarioParams {
    pub focal_px: f64,
    pub width: u32,
    pub height: u32,
    pub baseline_m: f64,
    pub box_width_m: f64,
    pub box_height_m: f64,
    pub min_depth_m: f64,
    pub max_depth_m: f64,
    pub max_translation_m: f64,
    /// σ of the Gaussian noise on each pixel coordinate, both images.
    pub pixel_noise_px: f64,
    /// σ of the Gaussian noise on each tracker coordinate, metres (0 in the reference scenario).
    pub tracker_noise_m: f64,
    /// Lens distortion applied to both cameras (none in the reference scenario).
    pub distortion: Distortion,
}

impl Default for ScenarioParams {
    fn default() -> Self {
        ScenarioParams {
            focal_px: 700.0,
            width: 640,
            height: 480,
            baseline_m: 0.09,
            box_width_m: 0.5,
            box_height_m: 0.4,
            min_depth_m: 0.55,
            max_depth_m: 1.05,
            max_translation_m: 0.5,
            pixel_noise_px: 0.5,
            tracker_noise_m: 0.0,
            distortion: Distortion::none(),
        }
    }
}

/// A generated data set with its ground truth.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scenario {
    pub rig: StereoRig,
    /// `camera = truth.apply(tracker)`.
    pub truth: RigidTransform,
    /// Tracker points as reported (with tracker noise, if any).
    pub tracker: Vec<Vector3<f64>>,
    /// Exact marker points in {C}.
    pub camera_true: Vec<Vector3<f64>>,
    /// Noisy observed pixels.
    pub left: Vec<Vector2<f64>>,
    pub right: Vec<Vector2<f64>>,
}

impl Scenario {
    /// The observations as a stereo correspondence set.
    pub fn correspondences(&self) -> Correspondences {
        Correspondences::Stereo(
            (0..self.tracker.len())
                .map(|i| StereoCorrespondence {
                    tracker: vec3_to_array(&self.tracker[i]),
                    left: [self.left[i].x, self.left[i].y],
                    right: [self.right[i].x, self.right[i].y],
                })
                .collect(),
        )
    }
}

fn random_rotation(rng: &mut ChaCha8Rng) -> nalgebra::Matrix3<f64> {
    // A normalised 4D Gaussian is uniform on S³, hence a uniform rotation.
    loop {
        let q: [f64; 4] = [
            rng.sample(StandardNormal),
            rng.sample(StandardNormal),
            rng.sample(StandardNormal),
            rng.sample(StandardNormal),
        ];
        let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        if n > 1e-6 {
            let uq = UnitQuaternion::from_quaternion(Quaternion::new(q[0], q[1], q[2], q[3]));
            return uq.to_rotation_matrix().into_inner();
        }
    }
}

fn random_in_ball(rng: &mut ChaCha8Rng, radius: f64) -> Vector3<f64> {
    loop {
        let v = Vector3::new(rng.gen_range(-1.0..=1.0), rng.gen_range(-1.0..=1.0), rng.gen_range(-1.0..=1.0));
        if v.norm_squared() <= 1.0 {
            return v * radius;
        }
    }
}

fn normal(sigma: f64) -> Result<Normal<f64>, CalibrationError> {
    Normal::new(0.0, sigma.max(0.0))
        .map_err(|e| CalibrationError::InvalidOptions(format!("noise σ = {sigma}: {e}")))
}

/// Generates `n` correspondences from `seed`.
pub fn generate_scenario(seed: u64, n: usize, params: &ScenarioParams) -> Result<Scenario, CalibrationError> {
    let p = params;
    let mut rig = StereoRig::ideal_rectified(p.width, p.height, p.focal_px, p.baseline_m);
    rig.left.distortion = p.distortion;
    rig.right.distortion = p.distortion;
    rig.validate().map_err(CalibrationError::Model)?;
    if !(p.min_depth_m > 0.0 && p.max_depth_m > p.min_depth_m) {
        return Err(CalibrationError::InvalidOptions(format!(
            "depth range {}..{} m is invalid",
            p.min_depth_m, p.max_depth_m
        )));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let truth = RigidTransform::new(random_rotation(&mut rng), random_in_ball(&mut rng, p.max_translation_m));
    let pix = normal(p.pixel_noise_px)?;
    let trk = normal(p.tracker_noise_m)?;
    let inverse = truth.inverse();
    let x0 = p.baseline_m / 2.0;
    let mut sc = Scenario {
        rig,
        truth,
        tracker: Vec::with_capacity(n),
        camera_true: Vec::with_capacity(n),
        left: Vec::with_capacity(n),
        right: Vec::with_capacity(n),
    };
    let mut attempts = 0usize;
    while sc.tracker.len() < n {
        attempts += 1;
        if attempts > 1000 * (n + 1) {
            return Err(CalibrationError::InvalidOptions(format!(
                "could not place {n} points visible in both images (box too large for the field of view?)"
            )));
        }
        let c = Vector3::new(
            x0 + rng.gen_range(-0.5..=0.5) * p.box_width_m,
            rng.gen_range(-0.5..=0.5) * p.box_height_m,
            rng.gen_range(p.min_depth_m..=p.max_depth_m),
        );
        let (Ok(l), Ok(r)) = (sc.rig.project_left(&c), sc.rig.project_right(&c)) else { continue };
        if !sc.rig.left.contains(&l) || !sc.rig.right.contains(&r) {
            continue;
        }
        let mut noise2 = || Vector2::new(pix.sample(&mut rng), pix.sample(&mut rng));
        let l = l + noise2();
        let r = r + noise2();
        let t = inverse.apply(&c)
            + Vector3::new(trk.sample(&mut rng), trk.sample(&mut rng), trk.sample(&mut rng));
        sc.tracker.push(t);
        sc.camera_true.push(c);
        sc.left.push(l);
        sc.right.push(r);
    }
    Ok(sc)
}

/// Error statistics of one pipeline variant over the draws.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MethodStats {
    pub name: String,
    pub median_rotation_deg: f64,
    pub mean_rotation_deg: f64,
    pub p90_rotation_deg: f64,
    pub median_translation_mm: f64,
    pub mean_translation_mm: f64,
    pub p90_translation_mm: f64,
    /// Mean over draws of the left-image AE (pixels) against the noisy observations.
    pub mean_reprojection_px: f64,
}

/// Result of [`evaluate_synthetic`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Report {
    pub seed: u64,
    pub draws: usize,
    pub n: usize,
    pub scenario: ScenarioParams,
    pub methods: Vec<MethodStats>,
    /// Draws where some variant failed (excluded from all statistics).
    pub failed_draws: usize,
    /// AE-vs-N (refined triangulation + Arun), pooled over all draws.
    pub error_vs_n: Vec<ErrorVsN>,
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let pos = q * (sorted.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = pos.ceil() as usize;
    sorted[lo] + (sorted[hi] - sorted[lo]) * (pos - lo as f64)
}

fn stats(name: &str, rot: &mut [f64], trans: &mut [f64], reproj: &[f64]) -> MethodStats {
    rot.sort_by(f64::total_cmp);
    trans.sort_by(f64::total_cmp);
    MethodStats {
        name: name.to_string(),
        median_rotation_deg: percentile(rot, 0.5),
        mean_rotation_deg: mean_sd(rot).0,
        p90_rotation_deg: percentile(rot, 0.9),
        median_translation_mm: percentile(trans, 0.5),
        mean_translation_mm: mean_sd(trans).0,
        p90_translation_mm: percentile(trans, 0.9),
        mean_reprojection_px: mean_sd(reproj).0,
    }
}

/// Seed of draw `d` (SplitMix64 step, so neighbouring draws are unrelated).
fn draw_seed(seed: u64, d: usize) -> u64 {
    let mut z = seed.wrapping_add((d as u64 + 1).wrapping_mul(0x9e37_79b9_7f4a_7c15));
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Runs `draws` reference scenarios of `n` points from `seed` through three variants — plain DLT
/// triangulation + Arun; refined triangulation + Arun; refined + Arun + pose refinement on the
/// reprojection error — and reports rotation/translation errors against the truth, plus an AE-vs-N
/// table (n ∈ {4, 7, 10, 13, 15} up to `n`, 20 subsets per draw).
pub fn evaluate_synthetic(seed: u64, draws: usize, n: usize) -> Result<Report, CalibrationError> {
    let params = ScenarioParams::default();
    let names = ["dlt + arun", "refined + arun", "refined + arun + pose LM"];
    let mut rot = vec![Vec::new(); 3];
    let mut trans = vec![Vec::new(); 3];
    let mut reproj = vec![Vec::new(); 3];
    let mut failed = 0;
    let ns: Vec<usize> = [4, 7, 10, 13, 15].into_iter().filter(|k| *k <= n).collect();
    // Per n: [Σ left, Σ left², Σ right, Σ right²] and the sample count.
    let mut pooled: Vec<([f64; 4], usize)> = vec![([0.0; 4], 0); ns.len()];
    for d in 0..draws {
        let sc = generate_scenario(draw_seed(seed, d), n, &params)?;
        let all: Vec<usize> = (0..n).collect();
        let mut results = Vec::with_capacity(3);
        let run = |method, refine| -> Result<(RigidTransform, f64), CalibrationError> {
            let prep = prepare(&sc.correspondences(), &sc.rig, method)?;
            let t = fit_subset(&prep, &sc.rig, &all, refine)?;
            let ae =
                mean_sd(&all.iter().map(|&i| reprojection(&prep, &sc.rig, &t, i).0).collect::<Vec<_>>()).0;
            Ok((t, ae))
        };
        for (method, refine) in [
            (TriangulationMethod::Dlt, false),
            (TriangulationMethod::Refined, false),
            (TriangulationMethod::Refined, true),
        ] {
            match run(method, refine) {
                Ok(r) => results.push(r),
                Err(_) => break,
            }
        }
        if results.len() < 3 {
            failed += 1;
            continue;
        }
        for (k, (t, ae)) in results.iter().enumerate() {
            rot[k].push(t.rotation_angle_to(&sc.truth).to_degrees());
            trans[k].push((t.translation - sc.truth.translation).norm() * 1000.0);
            reproj[k].push(*ae);
        }
        if !ns.is_empty() {
            let opts = CalibrationOptions {
                error_vs_n: Some(ErrorVsNParams {
                    ns: ns.clone(),
                    draws: 20,
                    seed: draw_seed(seed ^ 0x5eed, d),
                }),
                ..Default::default()
            };
            let r = calibrate(&sc.correspondences(), &sc.rig, &opts)?;
            for (row, acc) in r.error_vs_n.iter().zip(pooled.iter_mut()) {
                // Recover sums from each row's mean and sample SD, to pool over draws.
                let m = ((row.draws - row.failed_draws) * n) as f64;
                acc.0[0] += row.mean_px * m;
                acc.0[1] += row.sd_px.powi(2) * (m - 1.0) + row.mean_px.powi(2) * m;
                acc.0[2] += row.mean_right_px * m;
                acc.0[3] += row.sd_right_px.powi(2) * (m - 1.0) + row.mean_right_px.powi(2) * m;
                acc.1 += m as usize;
            }
        }
    }
    let methods = (0..3).map(|k| stats(names[k], &mut rot[k], &mut trans[k], &reproj[k])).collect();
    let error_vs_n = ns
        .iter()
        .zip(pooled)
        .map(|(&k, (sums, m))| {
            let m = m as f64;
            let ml = sums[0] / m;
            let mr = sums[2] / m;
            let sd = |sq: f64, mean: f64| ((sq - m * mean * mean) / (m - 1.0)).max(0.0).sqrt();
            ErrorVsN {
                n: k,
                draws: draws * 20,
                mean_px: ml,
                sd_px: sd(sums[1], ml),
                mean_right_px: mr,
                sd_right_px: sd(sums[3], mr),
                failed_draws: 0,
            }
        })
        .collect();
    Ok(Report { seed, draws, n, scenario: params, methods, failed_draws: failed, error_vs_n })
}

impl fmt::Display for Report {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = &self.scenario;
        writeln!(
            f,
            "synthetic evaluation: seed {}, {} draws, N = {} points, f = {} px, {}x{}, baseline {} m, pixel σ = {} px",
            self.seed, self.draws, self.n, s.focal_px, s.width, s.height, s.baseline_m, s.pixel_noise_px
        )?;
        writeln!(
            f,
            "{:<26} {:>10} {:>10} {:>10} {:>10} {:>10} {:>10} {:>9}",
            "method", "med rot°", "mean rot°", "p90 rot°", "med t mm", "mean t mm", "p90 t mm", "AE px"
        )?;
        for m in &self.methods {
            writeln!(
                f,
                "{:<26} {:>10.4} {:>10.4} {:>10.4} {:>10.3} {:>10.3} {:>10.3} {:>9.4}",
                m.name,
                m.median_rotation_deg,
                m.mean_rotation_deg,
                m.p90_rotation_deg,
                m.median_translation_mm,
                m.mean_translation_mm,
                m.p90_translation_mm,
                m.mean_reprojection_px
            )?;
        }
        writeln!(f, "failed draws: {}", self.failed_draws)?;
        writeln!(f, "AE vs N (refined + arun; fit on n random points, error over all {} points):", self.n)?;
        writeln!(f, "{:>4} {:>10} {:>10} {:>8}", "n", "AE px", "SD px", "fits")?;
        for e in &self.error_vs_n {
            writeln!(f, "{:>4} {:>10.4} {:>10.4} {:>8}", e.n, e.mean_px, e.sd_px, e.draws)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scenario_is_deterministic_and_visible() {
        let p = ScenarioParams::default();
        let a = generate_scenario(11, 30, &p).unwrap();
        let b = generate_scenario(11, 30, &p).unwrap();
        assert_eq!(a, b);
        assert!(a.truth.translation.norm() <= 0.5);
        assert!((a.truth.rotation.determinant() - 1.0).abs() < 1e-12);
        for (i, c) in a.camera_true.iter().enumerate() {
            assert!(c.z >= 0.55 && c.z <= 1.05);
            assert!(a.rig.left.contains(&a.rig.project_left(c).unwrap()));
            assert!(a.rig.right.contains(&a.rig.project_right(c).unwrap()));
            assert!((a.truth.apply(&a.tracker[i]) - c).norm() < 1e-12);
            assert!((a.rig.project_left(c).unwrap() - a.left[i]).norm() < 5.0);
        }
        assert_ne!(generate_scenario(12, 30, &p).unwrap().truth, a.truth);
    }

    #[test]
    fn small_evaluation_runs() {
        let r = evaluate_synthetic(3, 4, 15).unwrap();
        assert_eq!(r.methods.len(), 3);
        assert_eq!(r.failed_draws, 0);
        assert!(r.methods.iter().all(|m| m.median_rotation_deg < 2.0 && m.median_translation_mm < 30.0));
        let text = r.to_string();
        assert!(text.contains("AE vs N") && text.contains("refined + arun"));
        let means: Vec<f64> = r.error_vs_n.iter().map(|e| e.mean_px).collect();
        assert_eq!(r.error_vs_n.len(), 5);
        for w in means.windows(2) {
            assert!(w[1] < w[0], "{means:?}");
        }
    }

    #[test]
    fn reference_targets_over_100_draws() {
        // Done-criterion of the brief: N = 15, 100 draws, σ = 0.5 px.
        let r = evaluate_synthetic(2024, 100, 15).unwrap();
        assert_eq!(r.failed_draws, 0);
        for m in &r.methods {
            assert!(m.median_rotation_deg <= 0.6, "{}: {} deg", m.name, m.median_rotation_deg);
            assert!(m.median_translation_mm <= 10.0, "{}: {} mm", m.name, m.median_translation_mm);
        }
        let (dlt, refined, pose) = (&r.methods[0], &r.methods[1], &r.methods[2]);
        assert!(refined.median_rotation_deg <= dlt.median_rotation_deg * 1.001);
        assert!(pose.median_rotation_deg < 0.5 * refined.median_rotation_deg);
        assert!(pose.median_translation_mm < 0.5 * refined.median_translation_mm);
        assert!(pose.mean_reprojection_px < refined.mean_reprojection_px);
    }

    #[test]
    fn distorted_scenario_noise_free_is_exact() {
        let params = ScenarioParams {
            pixel_noise_px: 0.0,
            distortion: Distortion { k1: -0.17, k2: 0.027, p1: 0.0004, p2: -0.0007, k3: 0.005 },
            ..Default::default()
        };
        let sc = generate_scenario(8, 12, &params).unwrap();
        let opts = CalibrationOptions { error_vs_n: None, ..Default::default() };
        let r = calibrate(&sc.correspondences(), &sc.rig, &opts).unwrap();
        assert!((r.transform().rotation - sc.truth.rotation).amax() < 1e-6);
        assert!((r.transform().translation - sc.truth.translation).amax() < 1e-6);
    }
}
