//! The session clock and the per-stream device-clock models.
//!
//! The session clock is `CLOCK_MONOTONIC` (Rust's `Instant` on Linux) anchored to UTC once
//! at session start, so an NTP step during a session cannot make time jump. Device counters
//! (Liberty frame count, glove sample index, camera buffer time) are mapped onto it by an
//! online linear fit, [`ClockFit`], which gives each sample its estimated acquisition time.

use std::collections::VecDeque;
use std::time::{Instant, SystemTime, UNIX_EPOCH};

/// Nanoseconds since the Unix epoch on a monotonic clock anchored once.
#[derive(Debug, Clone, Copy)]
pub struct SessionClock {
    anchor_utc_ns: u64,
    anchor: Instant,
}

impl SessionClock {
    /// Anchors the monotonic clock to the current UTC time.
    pub fn start() -> Self {
        let anchor = Instant::now();
        let anchor_utc_ns = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map(|d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
            .unwrap_or(0);
        Self { anchor_utc_ns, anchor }
    }

    pub fn now_ns(&self) -> u64 {
        self.at(Instant::now())
    }

    /// The session time of an `Instant` taken on this machine.
    pub fn at(&self, instant: Instant) -> u64 {
        let since = instant.saturating_duration_since(self.anchor);
        self.anchor_utc_ns + u64::try_from(since.as_nanos()).unwrap_or(u64::MAX / 2)
    }

    pub fn anchor_utc_ns(&self) -> u64 {
        self.anchor_utc_ns
    }
}

/// Every choice of the fit, explicit.
#[derive(Debug, Clone, Copy)]
pub struct ClockFitParams {
    /// Points kept for the fit (the window); at 240 Hz, 4096 points is about 17 s.
    pub window: usize,
    /// Refit after this many new points.
    pub refit_every: usize,
    /// Residuals above `reject_sigmas` robust standard deviations are outliers.
    pub reject_sigmas: f64,
    /// ...but never reject within this many nanoseconds (scheduler jitter is normal).
    pub reject_floor_ns: f64,
    /// The latency floor is this quantile of the inlier residuals (the lower envelope).
    pub floor_quantile: f64,
    /// Most the stamps may be moved per added point when the map changes: a new fit is
    /// slewed in, not stepped, so consecutive stamps stay spaced by the device period.
    pub max_slew_ns: f64,
    /// Device crystals are within ~100 ppm; a fitted drift beyond this bound (a short
    /// window under changing load) is clamped rather than believed.
    pub max_drift_ppm: f64,
}

impl Default for ClockFitParams {
    fn default() -> Self {
        Self {
            window: 4096,
            refit_every: 240,
            reject_sigmas: 4.0,
            reject_floor_ns: 200_000.0,
            floor_quantile: 0.02,
            max_slew_ns: 20_000.0,
            max_drift_ppm: 500.0,
        }
    }
}

/// The current linear map `host = host_ref + rate * (device - device_ref) + floor`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClockMap {
    pub device_ref_ns: i64,
    pub host_ref_ns: i64,
    pub rate: f64,
    pub residual_rms_ns: f64,
    /// Already folded into `host_ref_ns`; reported for the clock channel.
    pub latency_floor_ns: f64,
    pub samples: u64,
    pub outliers: u64,
}

impl ClockMap {
    pub fn host_ns(&self, device_ns: i64) -> u64 {
        host_from_parts(self.host_ref_ns, self.delta_ns(device_ns))
    }

    /// `host - host_ref_ns` at a device time; kept apart from the 1e18-sized reference
    /// so no precision is lost in f64 (which resolves only 256 ns at that size).
    fn delta_ns(&self, device_ns: i64) -> f64 {
        self.rate * (device_ns - self.device_ref_ns) as f64
    }
}

/// Online offset + drift fit of a device counter against host receive time.
///
/// Receive time = acquisition + latency, latency ≥ 0 and jittery. A least-squares line
/// through the window gives the drift; outliers (a stalled read delivering a burst late)
/// are rejected by a robust residual bound and the fit repeated; the line is then moved
/// down to a low quantile of the residuals, the latency floor, so stamps estimate the
/// acquisition time rather than the mean arrival. Until the first fit, the map is the
/// running lower envelope of `host - device` with rate 1. Whenever the map changes, the
/// difference at the current point is kept as a correction that decays by at most
/// `max_slew_ns` per point, so stamps never step.
#[derive(Debug, Clone)]
pub struct ClockFit {
    params: ClockFitParams,
    points: VecDeque<(i64, i64)>,
    since_fit: usize,
    map: Option<ClockMap>,
    /// Applied minus fitted host time, slewed towards zero.
    correction_ns: f64,
    last_device_ns: Option<i64>,
    resets: u64,
}

impl ClockFit {
    pub fn new(params: ClockFitParams) -> Self {
        Self {
            params,
            points: VecDeque::with_capacity(params.window),
            since_fit: 0,
            map: None,
            correction_ns: 0.0,
            last_device_ns: None,
            resets: 0,
        }
    }

    /// Times the device counter went backwards (device restart) and the fit started over.
    pub fn resets(&self) -> u64 {
        self.resets
    }

    /// Adds a sample; returns true when the map was refitted (time to log it).
    pub fn add(&mut self, device_ns: i64, host_ns: u64) -> bool {
        let host_ns = i64::try_from(host_ns).unwrap_or(i64::MAX);
        if self.last_device_ns.is_some_and(|last| device_ns < last) {
            self.points.clear();
            self.map = None;
            self.correction_ns = 0.0;
            self.since_fit = 0;
            self.resets += 1;
        }
        let before = self.map.map(|m| (m.host_ref_ns, m.delta_ns(device_ns) + self.correction_ns));
        self.last_device_ns = Some(device_ns);
        if self.points.len() == self.params.window {
            self.points.pop_front();
        }
        self.points.push_back((device_ns, host_ns));
        self.since_fit += 1;
        let fitted = self.map.is_some_and(|m| m.samples > 1);
        if !fitted {
            self.update_envelope(device_ns, host_ns);
        }
        let due = self.since_fit >= self.params.refit_every && self.points.len() >= 16;
        if due {
            self.refit();
        }
        if let (Some((old_ref, old_delta)), Some(map)) = (before, self.map) {
            self.correction_ns = (old_ref - map.host_ref_ns) as f64 + old_delta - map.delta_ns(device_ns);
        }
        let slew = self.params.max_slew_ns;
        self.correction_ns -= self.correction_ns.clamp(-slew, slew);
        due
    }

    fn update_envelope(&mut self, device_ns: i64, host_ns: i64) {
        let offset = host_ns - device_ns;
        let better = self.map.is_none_or(|m| offset < m.host_ref_ns - m.device_ref_ns);
        if better {
            self.map = Some(ClockMap {
                device_ref_ns: device_ns,
                host_ref_ns: host_ns,
                rate: 1.0,
                residual_rms_ns: 0.0,
                latency_floor_ns: 0.0,
                samples: 1,
                outliers: 0,
            });
        }
    }

    /// The map stamps are made with now: the fit, shifted by the correction still slewing.
    pub fn map(&self) -> Option<ClockMap> {
        self.map.map(|m| ClockMap { host_ref_ns: m.host_ref_ns + self.correction_ns.round() as i64, ..m })
    }

    /// The estimated acquisition time of a device counter value.
    pub fn stamp(&self, device_ns: i64) -> Option<u64> {
        self.map.map(|m| host_from_parts(m.host_ref_ns, m.delta_ns(device_ns) + self.correction_ns))
    }

    fn refit(&mut self) {
        self.since_fit = 0;
        let Some(&(x0, y0)) = self.points.back() else { return };
        let pts: Vec<(f64, f64)> =
            self.points.iter().map(|&(x, y)| ((x - x0) as f64, (y - y0) as f64)).collect();
        let all: Vec<bool> = vec![true; pts.len()];
        let Some((a, b)) = least_squares(&pts, &all) else { return };
        let residuals: Vec<f64> = pts.iter().map(|&(x, y)| y - (a + b * x)).collect();
        let sigma = 1.4826 * median_abs_deviation(&residuals);
        let bound = (self.params.reject_sigmas * sigma).max(self.params.reject_floor_ns);
        let inlier: Vec<bool> = residuals.iter().map(|r| r.abs() <= bound).collect();
        let Some((a, b)) = least_squares(&pts, &inlier) else { return };
        let bound = self.params.max_drift_ppm * 1e-6;
        let clamped = b.clamp(1.0 - bound, 1.0 + bound);
        let a = if clamped == b { a } else { mean_intercept(&pts, &inlier, clamped) };
        let b = clamped;
        let mut kept: Vec<f64> =
            pts.iter().zip(&inlier).filter(|(_, &ok)| ok).map(|(&(x, y), _)| y - (a + b * x)).collect();
        let n = kept.len();
        let rms = (kept.iter().map(|r| r * r).sum::<f64>() / n as f64).sqrt();
        kept.sort_by(f64::total_cmp);
        let idx = ((n as f64 - 1.0) * self.params.floor_quantile).round() as usize;
        let floor = kept.get(idx).copied().unwrap_or(0.0);
        self.map = Some(ClockMap {
            device_ref_ns: x0,
            host_ref_ns: y0 + (a + floor).round() as i64,
            rate: b,
            residual_rms_ns: rms,
            latency_floor_ns: -floor,
            samples: n as u64,
            outliers: (pts.len() - n) as u64,
        });
    }
}

fn host_from_parts(host_ref_ns: i64, delta_ns: f64) -> u64 {
    let host = i128::from(host_ref_ns) + delta_ns.round() as i128;
    u64::try_from(host.max(0)).unwrap_or(u64::MAX)
}

/// Line `y = a + b x` through the selected points; None when degenerate.
fn least_squares(pts: &[(f64, f64)], use_point: &[bool]) -> Option<(f64, f64)> {
    let sel = || pts.iter().zip(use_point).filter(|(_, &u)| u).map(|(p, _)| *p);
    let n = sel().count() as f64;
    if n < 2.0 {
        return None;
    }
    let mx = sel().map(|p| p.0).sum::<f64>() / n;
    let my = sel().map(|p| p.1).sum::<f64>() / n;
    let sxx: f64 = sel().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = sel().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    if sxx <= 0.0 {
        return None;
    }
    let b = sxy / sxx;
    Some((my - b * mx, b))
}

/// The intercept of the best line of slope `b` through the selected points.
fn mean_intercept(pts: &[(f64, f64)], use_point: &[bool], b: f64) -> f64 {
    let sel: Vec<f64> = pts.iter().zip(use_point).filter(|(_, &u)| u).map(|(p, _)| p.1 - b * p.0).collect();
    sel.iter().sum::<f64>() / sel.len().max(1) as f64
}

fn median_abs_deviation(values: &[f64]) -> f64 {
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(0.0)
    };
    let mut v = values.to_vec();
    let m = median(&mut v);
    let mut dev: Vec<f64> = values.iter().map(|x| (x - m).abs()).collect();
    median(&mut dev)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn recovers_offset_and_drift_under_jitter_and_outliers() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut fit = ClockFit::new(ClockFitParams::default());
        let period = 1e9 / 240.0;
        let drift = 1.0 + 30e-6;
        let offset = 1_700_000_000_000_000_000i64;
        for k in 0..(240 * 20) {
            let device = (k as f64 * period) as i64;
            let acquired = offset as f64 + device as f64 * drift;
            let mut latency = 300_000.0 + rng.gen::<f64>() * 400_000.0;
            if k % 97 == 0 {
                latency += 30_000_000.0; // a late burst
            }
            fit.add(device, (acquired + latency) as u64);
        }
        let map = fit.map().unwrap();
        assert!((map.rate - drift).abs() < 2e-6, "rate {}", map.rate);
        let device = (240 * 19) as f64 * period;
        let truth = offset as f64 + device * drift + 300_000.0;
        let est = map.host_ns(device as i64) as f64;
        assert!((est - truth).abs() < 50_000.0, "error {} ns", est - truth);
        assert!(map.outliers > 0);
    }

    #[test]
    fn stamps_never_step_while_the_map_settles() {
        // Early samples arrive late (a loaded machine), later ones promptly: the envelope
        // and the first fits move by milliseconds, the stamps only by the slew.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let params = ClockFitParams::default();
        let mut fit = ClockFit::new(params);
        let period = 1e9 / 240.0;
        let mut last: Option<u64> = None;
        for k in 0..(240 * 6) {
            let device = (k as f64 * period) as i64;
            let early = if k < 300 { 3_000_000.0 * (1.0 - k as f64 / 300.0) } else { 0.0 };
            let latency = 200_000.0 + early + rng.gen::<f64>() * 1_500_000.0;
            fit.add(device, 1_800_000_000_000_000_000 + (device as f64 + latency) as u64);
            let stamp = fit.stamp(device).unwrap();
            if let Some(prev) = last {
                let step = (stamp - prev) as f64; // in integers: f64 resolves 256 ns at 1.8e18
                let bound = params.max_slew_ns + period * params.max_drift_ppm * 1e-6 + 2.0;
                assert!((step - period).abs() <= bound, "step {step} at {k}");
            }
            last = Some(stamp);
        }
    }

    #[test]
    fn counter_going_backwards_restarts_the_fit() {
        let mut fit = ClockFit::new(ClockFitParams::default());
        for k in 0..500 {
            fit.add(k * 1000, 10_000_000 + k as u64 * 1000);
        }
        fit.add(0, 20_000_000);
        assert_eq!(fit.resets(), 1);
        assert_eq!(fit.stamp(0), Some(20_000_000));
    }
}
