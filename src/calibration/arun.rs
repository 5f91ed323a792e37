//! Least-squares rigid fit between two 3D point sets (Arun, Huang & Blostein 1987, with Umeyama's
//! reflection correction), and a seeded RANSAC wrapper.
//!
//! Model: `camera_i ≈ R · tracker_i + t`. Both sets are centred, `H = Σ (p_i − p̄)(c_i − c̄)ᵀ`,
//! `H = U S Vᵀ`, `R = V · diag(1, 1, det(V Uᵀ)) · Uᵀ`, `t = c̄ − R p̄`.

use nalgebra::{Matrix3, SymmetricEigen, Vector3};
use rand::seq::index::sample;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::rigid::RigidTransform;

/// Smallest accepted ratio of the second to the first principal spread of a point cloud; below it
/// the cloud counts as collinear (rotation about the line is undetermined).
pub const MIN_RELATIVE_SPREAD: f64 = 1e-4;
/// Smallest accepted principal spread (RMS distance from the centroid along the main axis), metres.
pub const MIN_ABSOLUTE_SPREAD_M: f64 = 1e-9;

/// Errors of the rigid fit.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ArunError {
    #[error("need at least 3 point pairs, got {0}")]
    TooFewPoints(usize),
    #[error("tracker and camera point lists differ in length ({tracker} vs {camera})")]
    LengthMismatch { tracker: usize, camera: usize },
    #[error("non-finite coordinate in {set} point #{index}: {value:?}")]
    NonFinite { set: &'static str, index: usize, value: [f64; 3] },
    #[error(
        "{set} points are {kind}: principal spreads {spread_m:?} m (need the second ≥ {min_ratio} × the first)"
    )]
    Degenerate { set: &'static str, kind: &'static str, spread_m: [f64; 3], min_ratio: f64 },
    #[error("invalid RANSAC parameters: {0}")]
    InvalidParams(String),
    #[error("RANSAC found {found} inliers of {total} within {threshold_m} m, need at least {required}")]
    TooFewInliers { found: usize, total: usize, required: usize, threshold_m: f64 },
}

/// Result of [`solve_arun`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ArunSolution {
    /// `camera ≈ transform.apply(tracker)`.
    pub transform: RigidTransform,
    /// `‖R p_i + t − c_i‖` for each input pair, metres.
    pub residuals_m: Vec<f64>,
    /// Root mean square of `residuals_m`.
    pub rms_m: f64,
    /// Singular values of the cross-covariance H, descending.
    pub singular_values: [f64; 3],
    /// Whether the reflection case (det(V Uᵀ) < 0) was corrected.
    pub reflection_corrected: bool,
}

/// Principal spreads (RMS distance from the centroid along each principal axis, descending) of a
/// point cloud: the singular values of the centred N×3 matrix divided by √N.
pub fn principal_spreads(points: &[Vector3<f64>]) -> [f64; 3] {
    if points.is_empty() {
        return [0.0; 3];
    }
    let n = points.len() as f64;
    let mean = points.iter().fold(Vector3::zeros(), |a, p| a + p) / n;
    let cov = points.iter().fold(Matrix3::zeros(), |a, p| {
        let d = p - mean;
        a + d * d.transpose()
    }) / n;
    let mut ev: Vec<f64> = SymmetricEigen::new(cov).eigenvalues.iter().map(|v| v.max(0.0).sqrt()).collect();
    ev.sort_by(|a, b| b.total_cmp(a));
    [ev[0], ev[1], ev[2]]
}

fn check_set(set: &'static str, points: &[Vector3<f64>]) -> Result<(), ArunError> {
    if let Some((index, p)) = points.iter().enumerate().find(|(_, p)| !p.iter().all(|v| v.is_finite())) {
        return Err(ArunError::NonFinite { set, index, value: [p.x, p.y, p.z] });
    }
    let s = principal_spreads(points);
    if s[0] < MIN_ABSOLUTE_SPREAD_M {
        return Err(ArunError::Degenerate {
            set,
            kind: "coincident",
            spread_m: s,
            min_ratio: MIN_RELATIVE_SPREAD,
        });
    }
    if s[1] < MIN_RELATIVE_SPREAD * s[0] {
        return Err(ArunError::Degenerate {
            set,
            kind: "collinear",
            spread_m: s,
            min_ratio: MIN_RELATIVE_SPREAD,
        });
    }
    Ok(())
}

fn check_inputs(tracker: &[Vector3<f64>], camera: &[Vector3<f64>]) -> Result<(), ArunError> {
    if tracker.len() != camera.len() {
        return Err(ArunError::LengthMismatch { tracker: tracker.len(), camera: camera.len() });
    }
    if tracker.len() < 3 {
        return Err(ArunError::TooFewPoints(tracker.len()));
    }
    check_set("tracker", tracker)?;
    check_set("camera", camera)
}

/// Least-squares `R`, `t` with `camera_i ≈ R · tracker_i + t` (N ≥ 3 non-collinear pairs).
pub fn solve_arun(tracker: &[Vector3<f64>], camera: &[Vector3<f64>]) -> Result<ArunSolution, ArunError> {
    check_inputs(tracker, camera)?;
    Ok(fit_unchecked(tracker, camera))
}

fn fit_unchecked(tracker: &[Vector3<f64>], camera: &[Vector3<f64>]) -> ArunSolution {
    let n = tracker.len() as f64;
    let pm = tracker.iter().fold(Vector3::zeros(), |a, p| a + p) / n;
    let cm = camera.iter().fold(Vector3::zeros(), |a, p| a + p) / n;
    let h =
        tracker.iter().zip(camera).fold(Matrix3::zeros(), |a, (p, c)| a + (p - pm) * (c - cm).transpose());
    let svd = h.svd(true, true);
    let (u, v_t) = match (svd.u, svd.v_t) {
        (Some(u), Some(v_t)) => (u, v_t),
        // nalgebra always returns U and Vᵀ when asked; identity is an unreachable fallback.
        _ => (Matrix3::identity(), Matrix3::identity()),
    };
    let mut v = v_t.transpose();
    let mut rotation = v * u.transpose();
    let mut reflection_corrected = false;
    if rotation.determinant() < 0.0 {
        let (imin, _) = svd.singular_values.argmin();
        let col = -v.column(imin);
        v.set_column(imin, &col);
        rotation = v * u.transpose();
        reflection_corrected = true;
    }
    let translation = cm - rotation * pm;
    let transform = RigidTransform::new(rotation, translation);
    let residuals_m: Vec<f64> =
        tracker.iter().zip(camera).map(|(p, c)| (transform.apply(p) - c).norm()).collect();
    let rms_m = (residuals_m.iter().map(|r| r * r).sum::<f64>() / n).sqrt();
    let mut sv = [svd.singular_values[0], svd.singular_values[1], svd.singular_values[2]];
    sv.sort_by(|a, b| b.total_cmp(a));
    ArunSolution { transform, residuals_m, rms_m, singular_values: sv, reflection_corrected }
}

/// RANSAC settings. Deterministic for a given seed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RansacParams {
    /// Maximum number of 3-point hypotheses.
    pub max_iterations: usize,
    /// A pair is an inlier when `‖R p + t − c‖ ≤ threshold_m`. Triangulated depth is the noisy
    /// direction (σ_z ≈ z²·σ_disparity/(f·b), about 1 cm at 1 m for f = 700 px, b = 9 cm, 0.5 px
    /// noise), so the default is 3 cm.
    pub threshold_m: f64,
    /// Fewer inliers than this is an error.
    pub min_inliers: usize,
    pub seed: u64,
    /// Early stop once this probability of having drawn an all-inlier sample is reached.
    pub confidence: f64,
}

impl Default for RansacParams {
    fn default() -> Self {
        RansacParams { max_iterations: 1000, threshold_m: 0.03, min_inliers: 6, seed: 0, confidence: 0.999 }
    }
}

/// Result of [`solve_ransac`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RansacSolution {
    /// Least-squares fit on the inliers (its `residuals_m` are those of the inliers, in order).
    pub solution: ArunSolution,
    /// Residual of every input pair under the final fit, metres.
    pub residuals_m: Vec<f64>,
    /// Indices kept, ascending.
    pub inliers: Vec<usize>,
    /// Indices rejected as outliers, ascending.
    pub rejected: Vec<usize>,
    /// Hypotheses drawn.
    pub iterations: usize,
}

/// RANSAC over 3-point samples, scored by inlier count (ties: lower truncated squared error), then
/// least-squares refits on the inlier set until it stops changing.
pub fn solve_ransac(
    tracker: &[Vector3<f64>],
    camera: &[Vector3<f64>],
    params: &RansacParams,
) -> Result<RansacSolution, ArunError> {
    check_inputs(tracker, camera)?;
    let n = tracker.len();
    if !(params.threshold_m.is_finite() && params.threshold_m > 0.0) {
        return Err(ArunError::InvalidParams(format!("threshold_m = {} must be > 0", params.threshold_m)));
    }
    if params.min_inliers < 3 || params.min_inliers > n {
        return Err(ArunError::InvalidParams(format!(
            "min_inliers = {} must be in 3..={n}",
            params.min_inliers
        )));
    }
    if !(params.confidence > 0.0 && params.confidence < 1.0) {
        return Err(ArunError::InvalidParams(format!(
            "confidence = {} must be in (0, 1)",
            params.confidence
        )));
    }
    let thr2 = params.threshold_m * params.threshold_m;
    let score = |t: &RigidTransform| -> (usize, f64) {
        let mut count = 0;
        let mut cost = 0.0;
        for (p, c) in tracker.iter().zip(camera) {
            let e2 = (t.apply(p) - c).norm_squared();
            if e2 <= thr2 {
                count += 1;
            }
            cost += e2.min(thr2);
        }
        (count, cost)
    };
    let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
    let mut best: Option<(usize, f64, RigidTransform)> = None;
    let mut iterations = 0;
    let mut needed = params.max_iterations;
    while iterations < params.max_iterations.min(needed) {
        iterations += 1;
        let idx = sample(&mut rng, n, 3);
        let ts: Vec<Vector3<f64>> = idx.iter().map(|i| tracker[i]).collect();
        let cs: Vec<Vector3<f64>> = idx.iter().map(|i| camera[i]).collect();
        let Ok(fit) = solve_arun(&ts, &cs) else { continue };
        let (count, cost) = score(&fit.transform);
        let better = match &best {
            None => true,
            Some((bc, bcost, _)) => count > *bc || (count == *bc && cost < *bcost),
        };
        if better {
            best = Some((count, cost, fit.transform));
            let w = count as f64 / n as f64;
            let p_good = w.powi(3);
            needed = if p_good >= 1.0 - 1e-12 {
                iterations
            } else {
                let k = (1.0 - params.confidence).ln() / (1.0 - p_good).ln();
                if k.is_finite() {
                    (k.ceil() as usize).max(iterations)
                } else {
                    params.max_iterations
                }
            };
        }
    }
    let Some((_, _, mut transform)) = best else {
        return Err(ArunError::TooFewInliers {
            found: 0,
            total: n,
            required: params.min_inliers,
            threshold_m: params.threshold_m,
        });
    };
    let inliers_of = |t: &RigidTransform| -> Vec<usize> {
        (0..n).filter(|&i| (t.apply(&tracker[i]) - camera[i]).norm_squared() <= thr2).collect()
    };
    let mut inliers = inliers_of(&transform);
    let mut solution = None;
    for _ in 0..20 {
        if inliers.len() < 3 {
            break;
        }
        let ts: Vec<Vector3<f64>> = inliers.iter().map(|&i| tracker[i]).collect();
        let cs: Vec<Vector3<f64>> = inliers.iter().map(|&i| camera[i]).collect();
        let Ok(fit) = solve_arun(&ts, &cs) else { break };
        transform = fit.transform;
        solution = Some(fit);
        let next = inliers_of(&transform);
        if next == inliers {
            break;
        }
        inliers = next;
    }
    let found = inliers.len();
    let solution = match solution {
        Some(s) if found >= params.min_inliers => s,
        _ => {
            return Err(ArunError::TooFewInliers {
                found,
                total: n,
                required: params.min_inliers,
                threshold_m: params.threshold_m,
            })
        }
    };
    // The last refit may have been computed on the previous inlier set; refit on the final one.
    let ts: Vec<Vector3<f64>> = inliers.iter().map(|&i| tracker[i]).collect();
    let cs: Vec<Vector3<f64>> = inliers.iter().map(|&i| camera[i]).collect();
    let solution = solve_arun(&ts, &cs).unwrap_or(solution);
    let residuals_m = (0..n).map(|i| (solution.transform.apply(&tracker[i]) - camera[i]).norm()).collect();
    let rejected = (0..n).filter(|i| !inliers.contains(i)).collect();
    Ok(RansacSolution { solution, residuals_m, inliers, rejected, iterations })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rigid::exp_so3;

    fn cloud() -> Vec<Vector3<f64>> {
        (0..12)
            .map(|i| {
                let f = i as f64;
                Vector3::new((f * 0.37).sin() * 0.3, (f * 0.91).cos() * 0.2, 0.1 * (f * 1.7).sin())
            })
            .collect()
    }

    fn truth() -> RigidTransform {
        RigidTransform::new(exp_so3(&Vector3::new(0.4, -1.2, 2.1)), Vector3::new(0.2, -0.3, 0.9))
    }

    #[test]
    fn exact_recovery() {
        let p = cloud();
        let c: Vec<_> = p.iter().map(|x| truth().apply(x)).collect();
        let s = solve_arun(&p, &c).unwrap();
        assert!((s.transform.rotation - truth().rotation).amax() < 1e-12);
        assert!((s.transform.translation - truth().translation).amax() < 1e-12);
        assert!(s.rms_m < 1e-12);
        assert!((s.transform.rotation.determinant() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn coplanar_points_need_reflection_fix() {
        // Planar cloud (z = 0): H has a zero singular value and V Uᵀ may be a reflection.
        let p: Vec<_> = cloud().iter().map(|x| Vector3::new(x.x, x.y, 0.0)).collect();
        let c: Vec<_> = p.iter().map(|x| truth().apply(x)).collect();
        let s = solve_arun(&p, &c).unwrap();
        assert!((s.transform.rotation - truth().rotation).amax() < 1e-10);
        assert!((s.transform.rotation.determinant() - 1.0).abs() < 1e-12);
        // Three points are the minimum.
        let s3 = solve_arun(&p[..3], &c[..3]).unwrap();
        assert!((s3.transform.rotation - truth().rotation).amax() < 1e-9);
    }

    #[test]
    fn degenerate_inputs_are_errors() {
        let p = cloud();
        let c: Vec<_> = p.iter().map(|x| truth().apply(x)).collect();
        assert_eq!(solve_arun(&p[..2], &c[..2]).unwrap_err(), ArunError::TooFewPoints(2));
        assert!(matches!(solve_arun(&p, &c[..5]), Err(ArunError::LengthMismatch { tracker: 12, camera: 5 })));
        let line: Vec<_> = (0..6).map(|i| Vector3::new(0.1 * i as f64, 0.05 * i as f64, 0.3)).collect();
        let lc: Vec<_> = line.iter().map(|x| truth().apply(x)).collect();
        let e = solve_arun(&line, &lc).unwrap_err();
        assert!(matches!(e, ArunError::Degenerate { set: "tracker", kind: "collinear", .. }), "{e}");
        assert!(e.to_string().contains("collinear"));
        let same = vec![Vector3::new(0.1, 0.2, 0.3); 4];
        let e = solve_arun(&same, &lc[..4]).unwrap_err();
        assert!(matches!(e, ArunError::Degenerate { kind: "coincident", .. }), "{e}");
        let mut bad = c.clone();
        bad[7].y = f64::NAN;
        let e = solve_arun(&p, &bad).unwrap_err();
        assert!(matches!(e, ArunError::NonFinite { set: "camera", index: 7, .. }), "{e}");
        let mut bad = p.clone();
        bad[2].x = f64::INFINITY;
        assert!(matches!(solve_arun(&bad, &c), Err(ArunError::NonFinite { set: "tracker", index: 2, .. })));
    }

    #[test]
    fn ransac_rejects_outliers_deterministically() {
        let p = cloud();
        let mut c: Vec<_> = p.iter().map(|x| truth().apply(x)).collect();
        c[3] += Vector3::new(0.1, 0.0, 0.0);
        c[9] += Vector3::new(0.0, -0.2, 0.05);
        let params = RansacParams { threshold_m: 0.005, min_inliers: 6, seed: 7, ..Default::default() };
        let r = solve_ransac(&p, &c, &params).unwrap();
        assert_eq!(r.rejected, vec![3, 9]);
        assert_eq!(r.inliers.len(), 10);
        assert!((r.solution.transform.rotation - truth().rotation).amax() < 1e-10);
        assert!(r.residuals_m[3] > 0.09);
        let again = solve_ransac(&p, &c, &params).unwrap();
        assert_eq!(again, r);
        // Plain Arun is pulled off by the outliers.
        let plain = solve_arun(&p, &c).unwrap();
        assert!((plain.transform.translation - truth().translation).norm() > 1e-3);
    }

    #[test]
    fn ransac_errors() {
        let p = cloud();
        let c: Vec<_> = p.iter().map(|x| truth().apply(x) + Vector3::new(0.0, 0.0, x.x * 0.5)).collect();
        let params = RansacParams { threshold_m: 1e-6, min_inliers: 10, seed: 1, ..Default::default() };
        let e = solve_ransac(&p, &c, &params).unwrap_err();
        assert!(matches!(e, ArunError::TooFewInliers { required: 10, total: 12, .. }), "{e}");
        let bad = RansacParams { min_inliers: 2, ..params };
        assert!(matches!(solve_ransac(&p, &c, &bad), Err(ArunError::InvalidParams(_))));
        let bad = RansacParams { threshold_m: -1.0, ..params };
        assert!(matches!(solve_ransac(&p, &c, &bad), Err(ArunError::InvalidParams(_))));
    }
}
