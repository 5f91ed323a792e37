//! Time lag of one stream against a reference (the tracker), from a recording where something
//! both see moves: pure math, no files (`workflows::sync` reads the session).
//!
//! Sign: the lag is how late a stream's stamps are. A stream with lag `L` shows at stamp `s`
//! what the reference shows at `s − L`; subtract `L` from its stamps to align it.
//!
//! * [`camera_lag`]: a camera's marker detections against the projection of the tracked
//!   marker, Gauss–Newton on the pixel residuals with the image velocity as the derivative and
//!   a constant pixel offset as nuisance parameters (a small calibration bias shifts the
//!   offset, not the lag).
//! * [`signal_lag`]: a scalar stream (the glove's mean flexure) against a scalar of the tracker
//!   (the grip aperture), `y ≈ a + b · x(t − L)`, searched on a grid, refined by Gauss–Newton
//!   with `a`, `b` as nuisance parameters.
//!
//! Both drop residuals beyond a few robust sigmas (a failed detection, a clamped sensor) and
//! give a standard error from the residual spread and the information the motion carries; when
//! it is above [`LagParams::max_uncertainty_ms`], or too few samples move, the status is
//! [`LagStatus::TooLittleMotion`] and no lag is given.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// Rates of the reference are central differences over ± this, seconds: wide enough that the
/// tracker's noise (0.1 mm at 240 Hz) does not pass for motion, narrow against a reach.
const RATE_HALF_WINDOW_S: f64 = 0.01;

/// A reference track sampled at increasing times (seconds on any common origin).
#[derive(Debug, Clone, Default)]
pub struct Track<const N: usize> {
    t_s: Vec<f64>,
    values: Vec<[f64; N]>,
    /// Interpolation does not bridge gaps longer than this, seconds.
    max_gap_s: f64,
}

impl<const N: usize> Track<N> {
    /// An empty track that interpolates across gaps up to `max_gap_s`.
    pub fn new(max_gap_s: f64) -> Self {
        Track { t_s: Vec::new(), values: Vec::new(), max_gap_s }
    }

    /// Appends a sample; one not after the last is ignored.
    pub fn push(&mut self, t_s: f64, value: [f64; N]) {
        if self.t_s.last().is_none_or(|&l| t_s > l) && t_s.is_finite() && value.iter().all(|v| v.is_finite())
        {
            self.t_s.push(t_s);
            self.values.push(value);
        }
    }

    pub fn len(&self) -> usize {
        self.t_s.len()
    }

    pub fn is_empty(&self) -> bool {
        self.t_s.is_empty()
    }

    /// The value at `t_s`, linear between the two samples around it; None outside the track
    /// or inside a gap.
    pub fn at(&self, t_s: f64) -> Option<[f64; N]> {
        let k = self.t_s.partition_point(|&s| s <= t_s);
        if k == 0 {
            return None;
        }
        if self.t_s[k - 1] == t_s {
            return Some(self.values[k - 1]);
        }
        if k == self.t_s.len() {
            return None;
        }
        let (t0, t1) = (self.t_s[k - 1], self.t_s[k]);
        if t1 - t0 > self.max_gap_s {
            return None;
        }
        let w = (t_s - t0) / (t1 - t0);
        let (a, b) = (&self.values[k - 1], &self.values[k]);
        Some(std::array::from_fn(|i| a[i] + w * (b[i] - a[i])))
    }
}

/// What a lag estimate came to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LagStatus {
    /// The lag is known to within `max_uncertainty_ms`.
    Ok,
    /// Too few samples move, or the motion there is leaves the lag uncertain: no lag is given.
    TooLittleMotion,
}

impl LagStatus {
    pub fn as_str(self) -> &'static str {
        match self {
            LagStatus::Ok => "ok",
            LagStatus::TooLittleMotion => "too_little_motion",
        }
    }
}

/// Settings of both estimators.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LagParams {
    /// Lags searched: ± this, ms.
    pub search_ms: f64,
    /// Grid step of the search, ms (refined afterwards).
    pub step_ms: f64,
    /// A sample moves when the reference's rate there is above this (px/s for a camera, units
    /// of the reference per second for a signal).
    pub min_rate: f64,
    /// Fewer moving samples than this: too little motion.
    pub min_moving: usize,
    /// A standard error above this, ms: too little motion.
    pub max_uncertainty_ms: f64,
    /// Residuals beyond this many robust sigmas are dropped.
    pub reject_sigmas: f64,
}

impl LagParams {
    /// For a camera against the tracked marker: ±200 ms, moving above 30 px/s, 0.5 ms at most.
    pub fn camera() -> Self {
        LagParams {
            search_ms: 200.0,
            step_ms: 1.0,
            min_rate: 30.0,
            min_moving: 20,
            max_uncertainty_ms: 0.5,
            reject_sigmas: 4.0,
        }
    }

    /// For the glove against the grip aperture (metres): ±250 ms by 0.5 ms, moving above
    /// 2 cm/s, 1 ms at most.
    pub fn glove() -> Self {
        LagParams {
            search_ms: 250.0,
            step_ms: 0.5,
            min_rate: 0.02,
            min_moving: 30,
            max_uncertainty_ms: 1.0,
            reject_sigmas: 4.0,
        }
    }
}

/// A lag estimate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LagEstimate {
    pub status: LagStatus,
    /// How late the stream's stamps are, ms (None unless `status` is `ok`).
    pub lag_ms: Option<f64>,
    /// Its standard error, ms (None when there was nothing to fit).
    pub uncertainty_ms: Option<f64>,
    /// The lag the fit came to, whatever the status (for a person looking into a failure).
    pub fitted_lag_ms: Option<f64>,
    /// Samples the reference covers.
    pub samples: usize,
    /// Of those, moving ones.
    pub moving: usize,
    /// Samples in the final fit (after the robust step).
    pub used: usize,
    /// RMS residual of the final fit (pixels, or units of the stream).
    pub residual_rms: Option<f64>,
    /// The nuisance parameters: pixel offset `[du, dv]` for a camera, `[a, b]` for a signal.
    pub nuisance: Option<[f64; 2]>,
    /// The misfit around the fitted lag, `[lag_ms, misfit]` every 1 ms over ±[`PROFILE_MS`]: the
    /// RMS pixel error of the moving frames kept (fitted offset removed) for a camera, the RMS
    /// residual for a signal. A sharp
    /// dip is a well-told lag; a flat one is too little motion.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub profile: Vec<[f64; 2]>,
}

/// Half width of [`LagEstimate::profile`], ms.
pub const PROFILE_MS: f64 = 25.0;

/// The lags of a profile around `centre_s`, seconds.
fn profile_lags(centre_s: f64) -> impl Iterator<Item = f64> {
    let n = PROFILE_MS as i64;
    (-n..=n).map(move |k| (centre_s * 1e3).round() * 1e-3 + k as f64 * 1e-3)
}

impl LagEstimate {
    fn empty(samples: usize, moving: usize) -> Self {
        LagEstimate {
            status: LagStatus::TooLittleMotion,
            lag_ms: None,
            uncertainty_ms: None,
            fitted_lag_ms: None,
            samples,
            moving,
            used: 0,
            residual_rms: None,
            nuisance: None,
            profile: Vec::new(),
        }
    }
}

/// Median of `v` (reorders it); 0 when empty.
fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// 1.4826 · median |r|: the sigma of Gaussian residuals, unmoved by a few wild ones.
fn robust_sigma(residual_norms: &[f64]) -> f64 {
    let mut v = residual_norms.to_vec();
    1.4826 * median(&mut v)
}

/// Grid values `-search..=search` by `step`, in seconds.
fn grid_s(p: &LagParams) -> Vec<f64> {
    let step = p.step_ms.max(1e-3);
    let n = (p.search_ms / step).floor() as i64;
    (-n..=n).map(|k| k as f64 * step * 1e-3).collect()
}

/// Minimum of a parabola through three equally spaced points around the grid minimum.
fn parabola_min(x: f64, step: f64, e_minus: f64, e0: f64, e_plus: f64) -> f64 {
    let den = e_minus - 2.0 * e0 + e_plus;
    if den > 0.0 {
        x + 0.5 * step * (e_minus - e_plus) / den
    } else {
        x
    }
}

/// The outcome of the final Gauss–Newton fit, common to both estimators.
struct Fit {
    lag_s: f64,
    se_s: f64,
    used: usize,
    rms: f64,
    nuisance: [f64; 2],
}

fn finish(fit: Option<Fit>, samples: usize, moving: usize, p: &LagParams) -> LagEstimate {
    let mut out = LagEstimate::empty(samples, moving);
    let Some(fit) = fit else { return out };
    let (lag_ms, se_ms) = (fit.lag_s * 1e3, fit.se_s * 1e3);
    out.fitted_lag_ms = Some(lag_ms);
    out.uncertainty_ms = se_ms.is_finite().then_some(se_ms);
    out.used = fit.used;
    out.residual_rms = Some(fit.rms);
    out.nuisance = Some(fit.nuisance);
    if moving >= p.min_moving && se_ms.is_finite() && se_ms <= p.max_uncertainty_ms {
        out.status = LagStatus::Ok;
        out.lag_ms = Some(lag_ms);
    }
    out
}

/// A camera's lag against the tracked marker it sees. `frames` are `(stamp_s, detected pixel)`
/// (None when the marker was not found); `project` maps a tracker position to a pixel of this
/// camera (None behind it).
pub fn camera_lag(
    track: &Track<3>,
    frames: &[(f64, Option<[f64; 2]>)],
    project: impl Fn(&[f64; 3]) -> Option<[f64; 2]>,
    p: &LagParams,
) -> LagEstimate {
    // predicted pixel and image velocity of the marker at stamp − lag
    let predict = |t: f64| -> Option<([f64; 2], [f64; 2])> {
        const H: f64 = RATE_HALF_WINDOW_S;
        let at = project(&track.at(t)?)?;
        let (a, b) = (project(&track.at(t - H)?)?, project(&track.at(t + H)?)?);
        Some((at, [(b[0] - a[0]) / (2.0 * H), (b[1] - a[1]) / (2.0 * H)]))
    };
    let obs: Vec<(f64, [f64; 2])> = frames.iter().filter_map(|&(t, d)| Some((t, d?))).collect();
    let covered: Vec<(f64, [f64; 2], [f64; 2])> =
        obs.iter().filter_map(|&(t, d)| predict(t).map(|(_, v)| (t, d, v))).collect();
    let moving = covered.iter().filter(|(_, _, v)| v[0].hypot(v[1]) > p.min_rate).count();
    if covered.len() < 4 {
        return LagEstimate::empty(covered.len(), moving);
    }
    // Coarse search: the lag whose residuals, offset removed (median), have the least median norm.
    let score = |lag: f64| -> Option<f64> {
        let r: Vec<[f64; 2]> = obs
            .iter()
            .filter_map(|&(t, d)| predict(t - lag).map(|(q, _)| [d[0] - q[0], d[1] - q[1]]))
            .collect();
        if r.len() * 2 < covered.len() {
            return None;
        }
        let mut u: Vec<f64> = r.iter().map(|x| x[0]).collect();
        let mut v: Vec<f64> = r.iter().map(|x| x[1]).collect();
        let (mu, mv) = (median(&mut u), median(&mut v));
        let mut norms: Vec<f64> = r.iter().map(|x| (x[0] - mu).hypot(x[1] - mv)).collect();
        Some(median(&mut norms))
    };
    let start = grid_s(p)
        .into_iter()
        .filter_map(|lag| score(lag).map(|s| (lag, s)))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map_or(0.0, |(lag, _)| lag);

    // Gauss–Newton on (lag, du, dv) with a robust step: r = d − q(t − lag) − o.
    let (mut lag, mut offset) = (start, [0.0, 0.0]);
    let mut keep_within = f64::INFINITY;
    let mut fit = None;
    for _ in 0..12 {
        let rows: Vec<([f64; 2], [f64; 2])> = obs
            .iter()
            .filter_map(|&(t, d)| {
                let (q, v) = predict(t - lag)?;
                Some(([d[0] - q[0] - offset[0], d[1] - q[1] - offset[1]], v))
            })
            .collect();
        let norms: Vec<f64> = rows.iter().map(|(r, _)| r[0].hypot(r[1])).collect();
        let kept: Vec<&([f64; 2], [f64; 2])> =
            rows.iter().zip(&norms).filter(|(_, &n)| n <= keep_within).map(|(r, _)| r).collect();
        if kept.len() < 4 {
            break;
        }
        // d r / d lag = +v, d r / d o = −I
        let (mut jtj, mut jtr) = (Matrix3::<f64>::zeros(), Vector3::<f64>::zeros());
        let mut sse = 0.0;
        for (r, v) in &kept {
            for k in 0..2 {
                let mut j = Vector3::zeros();
                j[0] = v[k];
                j[1 + k] = -1.0;
                jtj += j * j.transpose();
                jtr += j * r[k];
                sse += r[k] * r[k];
            }
        }
        let Some(inv) = jtj.try_inverse() else { break };
        let step = -(inv * jtr);
        lag += step[0];
        offset[0] += step[1];
        offset[1] += step[2];
        let dof = (2 * kept.len()).saturating_sub(3).max(1) as f64;
        let sigma2 = sse / dof;
        fit = Some(Fit {
            lag_s: lag,
            se_s: (sigma2 * inv[(0, 0)]).sqrt(),
            used: kept.len(),
            rms: (sse / kept.len() as f64).sqrt(),
            nuisance: offset,
        });
        // per-axis robust sigma from the residual norms (norm of a 2-D Gaussian: median ≈ 1.18 σ)
        let sigma = robust_sigma(&norms) / 1.4826 / 1.1774;
        let within = (p.reject_sigmas * sigma * std::f64::consts::SQRT_2).max(0.05);
        let converged = step[0].abs() < 1e-7 && within >= keep_within * 0.999;
        keep_within = within;
        if converged {
            break;
        }
    }
    let mut out = finish(fit, covered.len(), moving, p);
    // the profile: RMS pixel error of the moving frames the fit kept, at the fitted offset
    let kept: Vec<(f64, [f64; 2])> = obs
        .iter()
        .copied()
        .filter(|&(t, d)| {
            predict(t - lag).is_some_and(|(q, v)| {
                let r = [d[0] - q[0] - offset[0], d[1] - q[1] - offset[1]];
                r[0].hypot(r[1]) <= keep_within && v[0].hypot(v[1]) > p.min_rate
            })
        })
        .collect();
    let rms = |lag: f64| -> Option<f64> {
        let sq: Vec<f64> = kept
            .iter()
            .filter_map(|&(t, d)| {
                let (q, _) = predict(t - lag)?;
                Some((d[0] - q[0] - offset[0]).powi(2) + (d[1] - q[1] - offset[1]).powi(2))
            })
            .collect();
        (!sq.is_empty()).then(|| (sq.iter().sum::<f64>() / sq.len() as f64).sqrt())
    };
    if let Some(centre) = out.fitted_lag_ms {
        out.profile = profile_lags(centre * 1e-3).filter_map(|lag| Some([lag * 1e3, rms(lag)?])).collect();
    }
    out
}

/// A scalar stream's lag against a scalar reference: `samples` are `(stamp_s, value)`, fitted
/// as `value ≈ a + b · reference(stamp − lag)`. Only samples for which `usable(stamp)` holds
/// take part (e.g. the hand away from the object, where flexure follows the aperture).
pub fn signal_lag(
    reference: &Track<1>,
    samples: &[(f64, f64)],
    usable: impl Fn(f64) -> bool,
    p: &LagParams,
) -> LagEstimate {
    const H: f64 = RATE_HALF_WINDOW_S;
    let rate = |t: f64| Some((reference.at(t + H)?[0] - reference.at(t - H)?[0]) / (2.0 * H));
    let obs: Vec<(f64, f64)> = samples.iter().copied().filter(|&(t, y)| y.is_finite() && usable(t)).collect();
    let covered = obs.iter().filter(|&&(t, _)| reference.at(t).is_some()).count();
    let moving = obs.iter().filter(|&&(t, _)| rate(t).is_some_and(|r| r.abs() > p.min_rate)).count();
    if covered < 8 {
        return LagEstimate::empty(covered, moving);
    }
    // Least squares of value on reference(t − lag) among `keep`ers: (a, b, sse, n).
    let line = |lag: f64, keep: &dyn Fn(f64, f64) -> bool| -> Option<(f64, f64, f64, usize)> {
        let (mut n, mut sx, mut sy, mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        for &(t, y) in &obs {
            let Some([x]) = reference.at(t - lag) else { continue };
            if !keep(x, y) {
                continue;
            }
            n += 1.0;
            sx += x;
            sy += y;
            sxx += x * x;
            sxy += x * y;
            syy += y * y;
        }
        let vxx = sxx - sx * sx / n;
        if n < 8.0 || vxx <= 0.0 {
            return None;
        }
        let b = (sxy - sx * sy / n) / vxx;
        let a = (sy - b * sx) / n;
        let sse = (syy - sy * sy / n) - b * (sxy - sx * sy / n);
        Some((a, b, sse.max(0.0), n as usize))
    };
    let grid = grid_s(p);
    let all = |_: f64, _: f64| true;
    // Demand most of the covered samples at every lag, so the search compares like with like.
    let errs: Vec<Option<f64>> = grid
        .iter()
        .map(|&lag| line(lag, &all).filter(|f| f.3 * 10 >= covered * 9).map(|f| f.2 / f.3 as f64))
        .collect();
    let Some((k, _)) =
        errs.iter().enumerate().filter_map(|(k, e)| e.map(|e| (k, e))).min_by(|a, b| a.1.total_cmp(&b.1))
    else {
        return LagEstimate::empty(covered, moving);
    };
    let step = p.step_ms * 1e-3;
    let mut lag = match (k.checked_sub(1).and_then(|j| errs[j]), errs.get(k + 1).copied().flatten()) {
        (Some(em), Some(ep)) => parabola_min(grid[k], step, em, errs[k].unwrap_or(0.0), ep),
        _ => grid[k],
    };

    // Gauss–Newton on (lag, a, b), residuals beyond a few robust sigmas dropped.
    let Some((mut a, mut b, _, _)) = line(lag, &all) else {
        return LagEstimate::empty(covered, moving);
    };
    let mut keep_within = f64::INFINITY;
    let mut fit = None;
    for _ in 0..12 {
        let rows: Vec<(f64, f64, f64)> = obs
            .iter()
            .filter_map(|&(t, y)| {
                let [x] = reference.at(t - lag)?;
                Some((y - a - b * x, x, rate(t - lag)?))
            })
            // only where the reference moves: the lag is told there, and a sensor's clamped
            // ends (a hand at rest, fully open) stay out of the fit
            .filter(|r| r.2.abs() > p.min_rate)
            .collect();
        let norms: Vec<f64> = rows.iter().map(|r| r.0.abs()).collect();
        let (mut jtj, mut jtr) = (Matrix3::<f64>::zeros(), Vector3::<f64>::zeros());
        let (mut sse, mut used) = (0.0, 0usize);
        for &(r, x, xdot) in rows.iter().filter(|r| r.0.abs() <= keep_within) {
            // r = y − a − b·x(t − lag): dr/dlag = b·ẋ, dr/da = −1, dr/db = −x
            let j = Vector3::new(b * xdot, -1.0, -x);
            jtj += j * j.transpose();
            jtr += j * r;
            sse += r * r;
            used += 1;
        }
        if used < 8 {
            break;
        }
        let Some(inv) = jtj.try_inverse() else { break };
        let d = -(inv * jtr);
        lag += d[0];
        a += d[1];
        b += d[2];
        let sigma2 = sse / (used.saturating_sub(3).max(1)) as f64;
        fit = Some(Fit {
            lag_s: lag,
            se_s: (sigma2 * inv[(0, 0)]).sqrt(),
            used,
            rms: (sse / used as f64).sqrt(),
            nuisance: [a, b],
        });
        let within = (p.reject_sigmas * robust_sigma(&norms)).max(1e-9);
        let converged = d[0].abs() < 1e-7 && within >= keep_within * 0.999;
        keep_within = within;
        if converged {
            break;
        }
    }
    let mut out = finish(fit, covered, moving, p);
    if let Some(centre) = out.fitted_lag_ms {
        out.profile = profile_lags(centre * 1e-3)
            .filter_map(|lag| {
                let f = line(lag, &all)?;
                Some([lag * 1e3, (f.2 / f.3 as f64).sqrt()])
            })
            .collect();
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    /// A wand that holds still for 0.8 s and moves 0.5 s (minimum jerk) between positions.
    fn wand(t: f64) -> [f64; 3] {
        let period = 1.3;
        let k = (t / period).floor();
        let into = t - k * period;
        let pos =
            |k: f64| [0.2 + 0.12 * (1.7 * k).sin(), 0.1 * (2.3 * k).cos(), 0.15 + 0.08 * (0.7 * k).sin()];
        let (a, b) = (pos(k), pos(k + 1.0));
        let tau = ((into - 0.8) / 0.5).clamp(0.0, 1.0);
        let s = tau * tau * tau * (10.0 - 15.0 * tau + 6.0 * tau * tau);
        std::array::from_fn(|i| a[i] + s * (b[i] - a[i]))
    }

    /// Camera 0.6 m in front of the tracker origin, f = 700 px.
    fn project(p: &[f64; 3]) -> Option<[f64; 2]> {
        let z = p[2] + 0.6;
        (z > 0.05).then(|| [320.0 + 700.0 * (p[0] - 0.2) / z, 240.0 + 700.0 * p[1] / z])
    }

    fn tracker(duration_s: f64, still: bool) -> Track<3> {
        let mut track = Track::new(0.05);
        let mut t = 0.0;
        while t < duration_s {
            track.push(t, if still { wand(0.1) } else { wand(t) });
            t += 1.0 / 240.0;
        }
        track
    }

    /// 30 fps frames whose stamps are `lag_s` late, detected with noise and a pixel bias;
    /// every 25th detection is a wild one (a wrong blob).
    fn frames(duration_s: f64, lag_s: f64, still: bool, seed: u64) -> Vec<(f64, Option<[f64; 2]>)> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let noise = Normal::new(0.0, 0.2).unwrap();
        (1..(duration_s * 30.0) as usize - 1)
            .map(|k| {
                let shown = k as f64 / 30.0;
                let stamp = shown + lag_s;
                let q = project(&if still { wand(0.1) } else { wand(shown) }).unwrap();
                let d = if k % 25 == 0 {
                    Some([rng.gen_range(0.0..640.0), rng.gen_range(0.0..480.0)])
                } else if k % 31 == 0 {
                    None
                } else {
                    Some([q[0] + 1.5 + noise.sample(&mut rng), q[1] - 0.8 + noise.sample(&mut rng)])
                };
                (stamp, d)
            })
            .collect()
    }

    #[test]
    fn the_track_interpolates_and_refuses_gaps() {
        let mut t = Track::<1>::new(1.5);
        t.push(0.0, [0.0]);
        t.push(1.0, [2.0]);
        t.push(0.5, [9.0]); // not after the last: ignored
        t.push(3.0, [5.0]);
        assert_eq!(t.len(), 3);
        assert_eq!(t.at(0.25), Some([0.5]));
        assert_eq!(t.at(1.0), Some([2.0]));
        assert_eq!(t.at(2.0), None, "a gap of 2 s");
        assert_eq!(t.at(-0.1), None);
        assert_eq!(t.at(3.0), Some([5.0]));
        assert_eq!(t.at(3.1), None);
    }

    #[test]
    fn a_camera_delay_is_recovered_despite_bias_and_wild_detections() {
        for (lag_ms, seed) in [(12.0, 1), (0.0, 2), (-7.3, 3), (85.0, 4)] {
            let est = camera_lag(
                &tracker(15.0, false),
                &frames(15.0, lag_ms * 1e-3, false, seed),
                project,
                &LagParams::camera(),
            );
            assert_eq!(est.status, LagStatus::Ok, "{est:?}");
            let got = est.lag_ms.unwrap();
            let se = est.uncertainty_ms.unwrap();
            assert!((got - lag_ms).abs() < 0.2, "{lag_ms} ms: found {got} ± {se}");
            assert!((got - lag_ms).abs() < 4.0 * se + 0.02, "{lag_ms} ms: {got} ± {se} is not honest");
            assert!(se < 0.1, "{se}");
            let [du, dv] = est.nuisance.unwrap();
            assert!((du - 1.5).abs() < 0.1 && (dv + 0.8).abs() < 0.1, "offset {du} {dv}");
            assert!(est.used < est.samples, "the wild detections are dropped");
            let best = est.profile.iter().min_by(|a, b| a[1].total_cmp(&b[1])).unwrap();
            assert_eq!(est.profile.len(), 51);
            assert!((best[0] - lag_ms).abs() <= 1.0, "profile minimum at {best:?}, lag {lag_ms}");
        }
    }

    #[test]
    fn a_still_marker_is_too_little_motion() {
        let est =
            camera_lag(&tracker(10.0, true), &frames(10.0, 0.012, true, 5), project, &LagParams::camera());
        assert_eq!(est.status, LagStatus::TooLittleMotion, "{est:?}");
        assert_eq!(est.lag_ms, None);
        assert_eq!(est.moving, 0);
        // one move in ten seconds: a few moving frames, still not enough to say
        let est =
            camera_lag(&tracker(1.5, false), &frames(1.5, 0.012, false, 6), project, &LagParams::camera());
        assert_eq!(est.status, LagStatus::TooLittleMotion, "{est:?}");
    }

    /// Aperture opening and closing in reaches; the "glove" reads a clamped linear function of
    /// it, late by `lag_s`, quantised and noisy.
    #[test]
    fn a_signal_lag_is_recovered() {
        let aperture = |t: f64| {
            let phase = (t % 2.5) / 2.5;
            if phase < 0.4 {
                0.05 * (std::f64::consts::PI * phase / 0.4).sin().powi(2)
            } else {
                0.0
            }
        };
        let mut reference = Track::new(0.05);
        let mut t = 0.0;
        while t < 20.0 {
            reference.push(t, [aperture(t)]);
            t += 1.0 / 240.0;
        }
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let noise = Normal::new(0.0, 0.004).unwrap();
        for lag_ms in [0.0, 12.0, -30.0] {
            let samples: Vec<(f64, f64)> = (10..20 * 75 - 10)
                .map(|k| {
                    let shown = k as f64 / 75.0;
                    let y = (0.35 * (1.0 - aperture(shown) / 0.045)).clamp(0.0, 1.0);
                    (shown + lag_ms * 1e-3, (y + noise.sample(&mut rng)) * 200.0 / 200.0)
                })
                .collect();
            let est = signal_lag(&reference, &samples, |_| true, &LagParams::glove());
            assert_eq!(est.status, LagStatus::Ok, "{est:?}");
            let got = est.lag_ms.unwrap();
            assert!((got - lag_ms).abs() < 1.0, "{lag_ms}: {est:?}");
            // nothing moving: too little motion
            let flat = Track::<1>::new(0.05);
            let est = signal_lag(&flat, &samples, |_| true, &LagParams::glove());
            assert_eq!(est.status, LagStatus::TooLittleMotion);
        }
    }
}
