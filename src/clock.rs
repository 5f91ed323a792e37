//! The session clock and the per-stream device-clock models.
//!
//! The session clock is `CLOCK_MONOTONIC` (Rust's `Instant` on Linux) anchored to UTC once
//! at session start, so an NTP step during a session cannot make time jump. Device counters
//! (Liberty frame count, glove sample index, camera buffer time) are mapped onto it by an
//! online linear fit, [`ClockFit`], which gives each sample its estimated acquisition time.
//! Each device kind also states its [`LatencyModel`], the shortest delay physics allows
//! between acquiring a sample and the host receiving it (a serial frame's time on the wire,
//! a camera's exposure and read-out): the fit removes it, and no stamp is ever later than
//! its own receipt minus it.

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

/// The modelled delay from a sample's acquisition to the host receiving its last byte, by
/// part; every part is a minimum (what the physics of the link allows), so their sum
/// bounds every stamp: `stamp <= receipt - min_ns()`. Jitter above it is measured by the
/// fit, not modelled here.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct LatencyModel {
    /// Inside the device, from acquisition to the start of sending (a tracker's
    /// computation, a board's conversion).
    pub processing_ns: u64,
    /// One sample's bytes on the wire: bytes × bits per character / baud.
    pub transmission_ns: u64,
    /// Cameras: from the frame's reference instant, the middle of the exposure, to the end
    /// of the exposure (half the exposure time).
    pub exposure_ns: u64,
    /// Cameras: the sensor's read-out after the exposure.
    pub readout_ns: u64,
    /// The shortest transfer to the host after the device sent it (USB, a network).
    pub transport_ns: u64,
}

impl LatencyModel {
    /// Bits per character of 8N1 framing: start bit, 8 data bits, stop bit.
    pub const BITS_8N1: u32 = 10;

    /// A serial device: `frame_bytes` per sample at `baud` (8N1), plus its processing time.
    pub fn serial(frame_bytes: usize, baud: u32, processing_ns: u64) -> Self {
        let bits = frame_bytes as f64 * f64::from(Self::BITS_8N1);
        let transmission_ns = (bits * 1e9 / f64::from(baud.max(1))).round() as u64;
        LatencyModel { processing_ns, transmission_ns, ..LatencyModel::default() }
    }

    /// The sum of the parts: the least delay any sample can have.
    pub fn min_ns(&self) -> u64 {
        self.processing_ns
            .saturating_add(self.transmission_ns)
            .saturating_add(self.exposure_ns)
            .saturating_add(self.readout_ns)
            .saturating_add(self.transport_ns)
    }

    /// `processing 1.000 ms + transmission 2.344 ms = 3.344 ms` (or `none`).
    pub fn describe(&self) -> String {
        let parts: Vec<String> = [
            ("processing", self.processing_ns),
            ("transmission", self.transmission_ns),
            ("half exposure", self.exposure_ns),
            ("read-out", self.readout_ns),
            ("transport", self.transport_ns),
        ]
        .iter()
        .filter(|(_, ns)| *ns > 0)
        .map(|(what, ns)| format!("{what} {:.3} ms", *ns as f64 / 1e6))
        .collect();
        match parts.len() {
            0 => "none".to_string(),
            1 => parts.concat(),
            _ => format!("{} = {:.3} ms", parts.join(" + "), self.min_ns() as f64 / 1e6),
        }
    }
}

/// Every choice of the fit, explicit.
#[derive(Debug, Clone, Copy)]
pub struct ClockFitParams {
    /// Points kept for the fit (the window); at 240 Hz, 4096 points is about 17 s.
    pub window: usize,
    /// Refit after this many new points (and, before that, after 8, 16, 32, … points, so
    /// a 30 fps camera has a fitted map within its first second).
    pub refit_every: usize,
    /// Residuals above `reject_sigmas` robust standard deviations are outliers.
    pub reject_sigmas: f64,
    /// ...but never reject within this many nanoseconds (scheduler jitter is normal).
    pub reject_floor_ns: f64,
    /// The latency floor is this quantile of the inlier residuals (the lower envelope).
    /// Receipts below the line are stamped at their bound, so this is about the share of
    /// stamps that need bounding.
    pub floor_quantile: f64,
    /// How fast the stamps may be moved when the map changes, as a fraction of the device
    /// time that passes (ppm): a new fit is slewed in, not stepped, so consecutive stamps
    /// stay spaced by the device period within this fraction (5000 ppm: 21 µs per point
    /// at 240 Hz, 167 µs at 30 fps; a 3 ms correction is in within 0.6 s at any rate).
    pub max_slew_ppm: f64,
    /// Device crystals are within ~100 ppm; a fitted drift beyond this bound (a short
    /// window under changing load) is clamped rather than believed.
    pub max_drift_ppm: f64,
    /// A fitted rate whose standard error exceeds this (a window too short to tell drift
    /// from jitter) is not used: the last well-determined rate, or 1, is kept instead.
    pub min_rate_precision_ppm: f64,
}

impl Default for ClockFitParams {
    fn default() -> Self {
        Self {
            window: 4096,
            refit_every: 240,
            reject_sigmas: 4.0,
            reject_floor_ns: 200_000.0,
            floor_quantile: 0.005,
            max_slew_ppm: 5_000.0,
            max_drift_ppm: 500.0,
            min_rate_precision_ppm: 20.0,
        }
    }
}

/// The current linear map `acquired = host_ref + rate * (device - device_ref)`: the lower
/// envelope of the receipts (`latency_floor_ns` below their fitted line) moved down by the
/// modelled minimum latency, both folded into `host_ref_ns`.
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
    /// One standard error of a stamp at the newest point: the fitted line's standard
    /// error there, combined with the resolution of the floor (the spacing of the lowest
    /// inlier residuals).
    pub uncertainty_ns: f64,
    /// The modelled minimum latency (already folded into `host_ref_ns`).
    pub latency: LatencyModel,
    /// Stamps made so far, and how many of them were bounded by their receipt.
    pub stamps: u64,
    pub bounded: u64,
}

impl ClockMap {
    /// The share of stamps that needed bounding by receipt minus the minimum latency.
    pub fn bounded_share(&self) -> f64 {
        if self.stamps == 0 {
            0.0
        } else {
            self.bounded as f64 / self.stamps as f64
        }
    }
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
/// `max_slew_ppm` of the device time between points, so stamps never step. The device's [`LatencyModel`] is removed
/// from the map, and [`ClockFit::stamp_bounded`] caps each stamp at its receipt minus it.
#[derive(Debug, Clone)]
pub struct ClockFit {
    params: ClockFitParams,
    latency: LatencyModel,
    points: VecDeque<(i64, i64)>,
    since_fit: usize,
    /// Points added since the last reset (drives the early refits).
    added: u64,
    map: Option<ClockMap>,
    /// The last rate whose standard error was within `min_rate_precision_ppm`.
    known_rate: Option<f64>,
    /// Applied minus fitted host time, slewed towards zero.
    correction_ns: f64,
    last_device_ns: Option<i64>,
    resets: u64,
    stamps: u64,
    bounded: u64,
    /// Stamps bounded since the last refit: receipts below the line say it is too high.
    bounded_since_fit: u64,
}

impl ClockFit {
    pub fn new(params: ClockFitParams) -> Self {
        Self {
            params,
            latency: LatencyModel::default(),
            points: VecDeque::with_capacity(params.window),
            since_fit: 0,
            added: 0,
            map: None,
            known_rate: None,
            correction_ns: 0.0,
            last_device_ns: None,
            resets: 0,
            stamps: 0,
            bounded: 0,
            bounded_since_fit: 0,
        }
    }

    /// The fit with the default parameters for a device of this latency.
    pub fn with_latency(latency: LatencyModel) -> Self {
        Self::with_params_and_latency(ClockFitParams::default(), latency)
    }

    /// The fit with these parameters for a device of this latency.
    pub fn with_params_and_latency(params: ClockFitParams, latency: LatencyModel) -> Self {
        let mut fit = Self::new(params);
        fit.latency = latency;
        fit
    }

    /// The device's latency model.
    pub fn latency(&self) -> LatencyModel {
        self.latency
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
            self.added = 0;
            self.resets += 1;
        }
        let before = self.map.map(|m| (m.host_ref_ns, m.delta_ns(device_ns) + self.correction_ns));
        let step_ns = self.last_device_ns.map_or(0.0, |last| (device_ns - last).max(0) as f64);
        self.last_device_ns = Some(device_ns);
        if self.points.len() == self.params.window {
            self.points.pop_front();
        }
        self.points.push_back((device_ns, host_ns));
        self.since_fit += 1;
        self.added += 1;
        let fitted = self.map.is_some_and(|m| m.samples > 1);
        if !fitted {
            self.update_envelope(device_ns, host_ns);
        }
        // Early on, refit at 8, 16, 32, … points; then every `refit_every`; and at once when
        // receipts keep arriving earlier than the line allows (the latency fell: a machine
        // whose load eased, a device that started late).
        let early = self.added >= 8
            && self.added.is_power_of_two()
            && (self.added as usize) < self.params.refit_every;
        let contradicted = self.bounded_since_fit >= 4;
        let scheduled = self.since_fit >= self.params.refit_every;
        let due = (early || contradicted || scheduled) && self.points.len() >= 8;
        if due {
            self.refit();
        }
        if let (Some((old_ref, old_delta)), Some(map)) = (before, self.map) {
            self.correction_ns = (old_ref - map.host_ref_ns) as f64 + old_delta - map.delta_ns(device_ns);
        }
        let slew = self.params.max_slew_ppm * 1e-6 * step_ns;
        self.correction_ns -= self.correction_ns.clamp(-slew, slew);
        due
    }

    fn update_envelope(&mut self, device_ns: i64, host_ns: i64) {
        let min_latency = i64::try_from(self.latency.min_ns()).unwrap_or(i64::MAX);
        let offset = host_ns - device_ns;
        let better = self.map.is_none_or(|m| offset - min_latency < m.host_ref_ns - m.device_ref_ns);
        if better {
            self.map = Some(ClockMap {
                device_ref_ns: device_ns,
                host_ref_ns: host_ns.saturating_sub(min_latency),
                rate: 1.0,
                residual_rms_ns: 0.0,
                latency_floor_ns: 0.0,
                samples: 1,
                outliers: 0,
                uncertainty_ns: 0.0,
                latency: self.latency,
                stamps: 0,
                bounded: 0,
            });
        }
    }

    /// The map stamps are made with now: the fit, shifted by the correction still slewing,
    /// with the stamp counts so far.
    pub fn map(&self) -> Option<ClockMap> {
        self.map.map(|m| ClockMap {
            host_ref_ns: m.host_ref_ns + self.correction_ns.round() as i64,
            stamps: self.stamps,
            bounded: self.bounded,
            ..m
        })
    }

    /// The estimated acquisition time of a device counter value (not bounded; see
    /// [`ClockFit::stamp_bounded`]).
    pub fn stamp(&self, device_ns: i64) -> Option<u64> {
        self.map.map(|m| host_from_parts(m.host_ref_ns, m.delta_ns(device_ns) + self.correction_ns))
    }

    /// The stamp of a sample received at `host_ns`: the map's estimate, but never later
    /// than the receipt minus the modelled minimum latency (a sample cannot have been
    /// acquired after that); counted when the bound applies, and the line is then moved
    /// down to the bound at once. That is the one case where stamps may step (even back,
    /// when earlier stamps were made from a line the receipts have since proved too
    /// late): a physical bound is worth more than even spacing. Before any point was
    /// added, the bound itself.
    pub fn stamp_bounded(&mut self, device_ns: i64, host_ns: u64) -> u64 {
        let bound = host_ns.saturating_sub(self.latency.min_ns());
        let stamp = self.stamp(device_ns).unwrap_or(bound);
        self.stamps += 1;
        if stamp > bound {
            self.bounded += 1;
            self.bounded_since_fit += 1;
            // The line is above a receipt: move it down to pass through the bound, so the
            // next stamps continue from here rather than from a line known to be too late
            // (the slew then carries it to the fit, which the contradiction refits soon).
            if self.map.is_some() {
                self.correction_ns -= (stamp - bound) as f64;
            }
            bound
        } else {
            stamp
        }
    }

    fn refit(&mut self) {
        self.since_fit = 0;
        self.bounded_since_fit = 0;
        let Some(&(x0, y0)) = self.points.back() else { return };
        let pts: Vec<(f64, f64)> =
            self.points.iter().map(|&(x, y)| ((x - x0) as f64, (y - y0) as f64)).collect();
        let all: Vec<bool> = vec![true; pts.len()];
        let Some(first) = least_squares(&pts, &all) else { return };
        let residuals: Vec<f64> = pts.iter().map(|&(x, y)| y - (first.a + first.b * x)).collect();
        let sigma = 1.4826 * median_abs_deviation(&residuals);
        let bound = (self.params.reject_sigmas * sigma).max(self.params.reject_floor_ns);
        let inlier: Vec<bool> = residuals.iter().map(|r| r.abs() <= bound).collect();
        let Some(line) = least_squares(&pts, &inlier) else { return };
        // A rate the window cannot tell from jitter is not believed: keep the last good one.
        let precise = line.se_b <= self.params.min_rate_precision_ppm * 1e-6;
        let drift_bound = self.params.max_drift_ppm * 1e-6;
        let rate = if precise { line.b } else { self.known_rate.unwrap_or(1.0) };
        let b = rate.clamp(1.0 - drift_bound, 1.0 + drift_bound);
        if precise && b == line.b {
            self.known_rate = Some(b);
        }
        let a = if b == line.b { line.a } else { mean_intercept(&pts, &inlier, b) };
        let mut kept: Vec<f64> =
            pts.iter().zip(&inlier).filter(|(_, &ok)| ok).map(|(&(x, y), _)| y - (a + b * x)).collect();
        let n = kept.len();
        let rms = (kept.iter().map(|r| r * r).sum::<f64>() / n as f64).sqrt();
        kept.sort_by(f64::total_cmp);
        let idx = ((n as f64 - 1.0) * self.params.floor_quantile).round() as usize;
        let floor = kept.get(idx).copied().unwrap_or(0.0);
        // How far the floor could move by one order statistic, and the line's error at x = 0.
        let floor_step = kept.get(idx + 1).map_or(0.0, |next| next - floor);
        let se_line = if b == line.b { line.se_at(0.0) } else { rms / (n as f64).sqrt() };
        let uncertainty = (se_line * se_line + floor_step * floor_step).sqrt();
        let min_latency = self.latency.min_ns() as f64;
        self.map = Some(ClockMap {
            device_ref_ns: x0,
            host_ref_ns: y0 + (a + floor - min_latency).round() as i64,
            rate: b,
            residual_rms_ns: rms,
            latency_floor_ns: -floor,
            samples: n as u64,
            outliers: (pts.len() - n) as u64,
            uncertainty_ns: uncertainty,
            latency: self.latency,
            stamps: self.stamps,
            bounded: self.bounded,
        });
        tracing::trace!(
            points = n,
            drift_ppm = (b - 1.0) * 1e6,
            rate_fitted = precise,
            residual_rms_us = rms / 1e3,
            uncertainty_us = uncertainty / 1e3,
            "clock refit"
        );
    }
}

fn host_from_parts(host_ref_ns: i64, delta_ns: f64) -> u64 {
    let host = i128::from(host_ref_ns) + delta_ns.round() as i128;
    u64::try_from(host.max(0)).unwrap_or(u64::MAX)
}

/// A least-squares line `y = a + b x` with its standard errors.
#[derive(Debug, Clone, Copy)]
struct Line {
    a: f64,
    b: f64,
    /// Standard error of the slope.
    se_b: f64,
    /// Residual variance, mean of x and the sum of squares of x, for the error at any x.
    s2: f64,
    n: f64,
    mx: f64,
    sxx: f64,
}

impl Line {
    /// Standard error of the line's value at `x`.
    fn se_at(&self, x: f64) -> f64 {
        (self.s2 * (1.0 / self.n + (x - self.mx).powi(2) / self.sxx)).sqrt()
    }
}

/// Line `y = a + b x` through the selected points; None when degenerate.
fn least_squares(pts: &[(f64, f64)], use_point: &[bool]) -> Option<Line> {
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
    let a = my - b * mx;
    let sse: f64 = sel().map(|p| (p.1 - a - b * p.0).powi(2)).sum();
    let s2 = if n > 2.0 { sse / (n - 2.0) } else { f64::INFINITY };
    Some(Line { a, b, se_b: (s2 / sxx).sqrt(), s2, n, mx, sxx })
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
                let bound = period * (params.max_slew_ppm + params.max_drift_ppm) * 1e-6 + 2.0;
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

    #[test]
    fn serial_latency_model_is_the_frames_time_on_the_wire() {
        let m = LatencyModel::serial(216, 921_600, 1_000_000);
        assert_eq!(m.transmission_ns, 2_343_750);
        assert_eq!(m.min_ns(), 3_343_750);
        assert_eq!(m.describe(), "processing 1.000 ms + transmission 2.344 ms = 3.344 ms");
        assert_eq!(LatencyModel::default().describe(), "none");
    }

    /// A 30 fps camera whose frames arrive 8 ms (exposure and read-out) plus 0–3 ms of
    /// jitter after their mid-exposure: stamped within a millisecond from the first
    /// second, never after receipt minus the model, with the model removed.
    #[test]
    fn a_camera_is_stamped_right_in_its_first_second_and_bounded_by_its_receipt() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let latency =
            LatencyModel { exposure_ns: 5_000_000, readout_ns: 3_000_000, ..LatencyModel::default() };
        let mut fit = ClockFit::with_latency(latency);
        let period = 1e9 / 30.0;
        let drift = 1.0 + 40e-6;
        let origin = 1_750_000_000_000_000_000u64;
        let mut worst_first_second = 0.0f64;
        let mut worst = 0.0f64;
        for k in 0..(30 * 20) {
            let device = (k as f64 * period) as i64;
            let acquired = origin + (device as f64 * drift) as u64;
            let received = acquired + latency.min_ns() + (rng.gen::<f64>() * 3e6) as u64;
            fit.add(device, received);
            let stamp = fit.stamp_bounded(device, received);
            assert!(stamp <= received - latency.min_ns(), "stamp after receipt minus latency at {k}");
            let err = (stamp as f64 - acquired as f64).abs();
            if k < 30 {
                worst_first_second = worst_first_second.max(err);
            } else {
                worst = worst.max(err);
            }
        }
        assert!(worst_first_second < 1.5e6, "first second: {} ms off", worst_first_second / 1e6);
        assert!(worst < 0.5e6, "later: {} ms off", worst / 1e6);
        let map = fit.map().unwrap();
        assert_eq!(map.stamps, 600);
        assert!(map.bounded_share() < 0.05, "bounded {}", map.bounded_share());
        assert!(map.uncertainty_ns > 0.0 && map.uncertainty_ns < 1e6, "uncertainty {}", map.uncertainty_ns);
        assert_eq!(map.latency, latency);
    }

    /// A short noisy window does not make up a drift: the rate stays at 1 (clamped fits
    /// of a few points would tilt the line by hundreds of ppm).
    #[test]
    fn an_undetermined_rate_is_not_believed() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mut fit = ClockFit::new(ClockFitParams::default());
        for k in 0..16 {
            let device = k * 33_333_333;
            fit.add(device, 1_000_000_000 + device as u64 + (rng.gen::<f64>() * 4e6) as u64);
        }
        assert_eq!(fit.map().unwrap().rate, 1.0);
    }

    /// The machine was loaded while the session started (receipts 10 ms late), then the
    /// load eased: the line follows the receipts down within a few samples instead of
    /// bounding every stamp until the next scheduled refit.
    #[test]
    fn the_line_follows_a_latency_that_falls() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let mut fit = ClockFit::new(ClockFitParams::default());
        let period = 1e9 / 240.0;
        let origin = 1_760_000_000_000_000_000u64;
        let mut bounded_after = 0;
        let mut worst_after = 0.0f64;
        for k in 0..(240 * 6) {
            let device = (k as f64 * period) as i64;
            let acquired = origin + device as u64;
            let slow = if k < 480 { 10e6 } else { 0.0 };
            let received = acquired + (300e3 + slow + rng.gen::<f64>() * 700e3) as u64;
            fit.add(device, received);
            let before = fit.map().map_or(0, |m| m.bounded);
            let stamp = fit.stamp_bounded(device, received);
            if k >= 480 + 24 {
                bounded_after += fit.map().map_or(0, |m| m.bounded) - before;
                worst_after = worst_after.max((stamp as f64 - acquired as f64).abs());
            }
        }
        let n = 240 * 6 - 480 - 24;
        assert!(bounded_after * 20 < n, "{bounded_after} of {n} stamps bounded after the load eased");
        assert!(worst_after < 1e6, "{} ms off after the load eased", worst_after / 1e6);
    }
}
