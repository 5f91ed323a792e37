//! Correspondences from a recorded calibration session (pure; the file reading is in
//! `archive::calibration`).
//!
//! A white-taped tracker sensor (the marker station) is held still at one position after
//! another while the stereo pair films it. For each still position this module gives one
//! correspondence:
//!
//! 1. **Still intervals** of the marker station: its speed, measured over
//!    [`SessionCalibrationParams::speed_window_s`] (a finite difference across the window, so
//!    the tracker's ~0.1 mm noise does not count as motion), stays below
//!    [`SessionCalibrationParams::still_speed_m_s`]. Runs split by a blip shorter than
//!    [`SessionCalibrationParams::max_blip_s`] whose ends lie within
//!    [`SessionCalibrationParams::blip_distance_m`] of each other (noise crossing the
//!    threshold, not motion) are joined. Both ends are trimmed by
//!    [`SessionCalibrationParams::edge_trim_s`], where the hand starts or stops moving, and
//!    what is left must last [`SessionCalibrationParams::min_still_s`].
//! 2. **Frames**: left/right frame pairs whose stamps differ by at most
//!    [`SessionCalibrationParams::max_stereo_offset_s`], both inside the trimmed interval;
//!    up to [`SessionCalibrationParams::frames_per_still`] of them, evenly spread. The
//!    cameras need not be triggered together: the marker is still, so the default accepts
//!    the nearest frame of an unsynchronised 30 fps pair (at most half a period away).
//! 3. **Detection** of the marker in both images of each pair (see `calibration::marker`);
//!    a pair where either image has no clear marker is skipped and counted.
//! 4. **Pairing**: each detected pair with the tracker sample nearest in time to the left
//!    frame. The correspondence of the position is the mean of its pairs (tracker point and
//!    both pixels): the sensor did not move, so this only averages noise. Positions where the
//!    pixels of the pairs scatter by more than [`SessionCalibrationParams::max_scatter_px`]
//!    (the marker was not really still, or something else was detected) are rejected.

use serde::{Deserialize, Serialize};

use crate::marker::MarkerDetection;
use crate::procedure::StereoCorrespondence;

/// Settings of the session procedure.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SessionCalibrationParams {
    /// Speed below which the marker counts as still, m/s.
    pub still_speed_m_s: f64,
    /// Window of the speed estimate, seconds.
    pub speed_window_s: f64,
    /// Shortest still interval used, seconds (after trimming).
    pub min_still_s: f64,
    /// A non-still blip at most this long between two still runs is joined over, seconds…
    pub max_blip_s: f64,
    /// …when the marker positions on both sides are this close, metres.
    pub blip_distance_m: f64,
    /// Trimmed off both ends of a still interval, seconds.
    pub edge_trim_s: f64,
    /// Frame pairs examined per still position.
    pub frames_per_still: usize,
    /// Largest difference between the stamps of a left and a right frame, seconds.
    pub max_stereo_offset_s: f64,
    /// Largest distance of a pair's pixels from the position's mean, pixels.
    pub max_scatter_px: f64,
}

impl Default for SessionCalibrationParams {
    fn default() -> Self {
        SessionCalibrationParams {
            still_speed_m_s: 0.01,
            speed_window_s: 0.1,
            min_still_s: 0.3,
            max_blip_s: 0.06,
            blip_distance_m: 0.001,
            edge_trim_s: 0.1,
            frames_per_still: 5,
            max_stereo_offset_s: 0.02,
            max_scatter_px: 3.0,
        }
    }
}

/// Samples of the marker station: stamps (ns) and positions (metres, tracker frame).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MarkerTrack {
    pub t_ns: Vec<u64>,
    pub position_m: Vec<[f64; 3]>,
}

/// A still interval (after trimming), stamps in ns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct StillInterval {
    pub start_ns: u64,
    pub end_ns: u64,
}

/// What happened at one still position.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StillReport {
    pub start_ns: u64,
    pub end_ns: u64,
    /// Frame pairs examined.
    pub pairs_tried: usize,
    /// Pairs with the marker found in both images.
    pub pairs_found: usize,
    /// Largest distance of a pair's pixels from the mean, pixels (left and right together).
    pub scatter_px: Option<f64>,
    /// The correspondence, when the position was usable.
    pub correspondence: Option<StereoCorrespondence>,
    /// Why not, otherwise (the last detection failure, or the scatter).
    pub rejected: Option<String>,
}

fn distance(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Index of the sample nearest in time to `t_ns` (None for an empty track).
pub fn nearest_sample(t_ns: &[u64], t: u64) -> Option<usize> {
    if t_ns.is_empty() {
        return None;
    }
    let i = t_ns.partition_point(|&s| s < t);
    if i == 0 {
        return Some(0);
    }
    if i == t_ns.len() {
        return Some(i - 1);
    }
    Some(if t_ns[i] - t < t - t_ns[i - 1] { i } else { i - 1 })
}

/// The still intervals of a marker track (trimmed; shorter ones dropped). The track must
/// have increasing stamps; samples with non-finite positions break a still interval.
pub fn still_intervals(track: &MarkerTrack, p: &SessionCalibrationParams) -> Vec<StillInterval> {
    let mut detector = StillDetector::new(p);
    for (&t, pos) in track.t_ns.iter().zip(&track.position_m) {
        detector.push(t, *pos);
    }
    detector.finish()
}

/// A sample of the marker: stamp (ns) and position (m).
type Sample = (u64, [f64; 3]);

/// [`still_intervals`] online: samples go in one at a time, in increasing stamp order, and
/// memory holds only the speed window (a track of any length, as it streams by).
///
/// A sample is still when the marker moved slower than the limit between the samples nearest
/// to half a window before and after it; consecutive still samples form runs, runs split by a
/// short blip over a small distance are joined, and the joined intervals are trimmed.
#[derive(Debug, Clone)]
pub struct StillDetector {
    speed_m_s: f64,
    half_ns: u64,
    blip_ns: u64,
    blip_m: f64,
    trim_ns: u64,
    min_ns: u64,
    /// Samples from the one before the current speed window onward.
    window: std::collections::VecDeque<Sample>,
    /// Position in `window` of the next sample to classify.
    next: usize,
    /// The still run being extended: its first and last sample.
    run: Option<(Sample, Sample)>,
    /// The joined interval that the next run may still extend.
    joined: Option<(Sample, Sample)>,
    out: Vec<StillInterval>,
}

impl StillDetector {
    pub fn new(p: &SessionCalibrationParams) -> Self {
        let ns = |s: f64| (s.max(0.0) * 1e9) as u64;
        StillDetector {
            speed_m_s: p.still_speed_m_s,
            half_ns: (p.speed_window_s.max(0.0) * 0.5 * 1e9) as u64,
            blip_ns: ns(p.max_blip_s),
            blip_m: p.blip_distance_m,
            trim_ns: ns(p.edge_trim_s),
            min_ns: ns(p.min_still_s),
            window: std::collections::VecDeque::new(),
            next: 0,
            run: None,
            joined: None,
            out: Vec::new(),
        }
    }

    /// The next sample; stamps must increase (a sample that does not is ignored).
    pub fn push(&mut self, t_ns: u64, position_m: [f64; 3]) {
        if self.window.back().is_some_and(|&(last, _)| t_ns <= last) {
            return;
        }
        self.window.push_back((t_ns, position_m));
        // classify every sample whose window now lies inside what has been seen
        while let Some(&(t, _)) = self.window.get(self.next) {
            if t_ns < t.saturating_add(self.half_ns) {
                break;
            }
            self.classify_next();
        }
    }

    /// The still intervals, after the last sample.
    pub fn finish(mut self) -> Vec<StillInterval> {
        while self.next < self.window.len() {
            self.classify_next();
        }
        self.end_run();
        if let Some(j) = self.joined.take() {
            self.emit(j);
        }
        self.out
    }

    /// Index in `window` of the sample nearest to `t` (earlier on a tie), as
    /// [`nearest_sample`] over the whole track.
    fn nearest(&self, t: u64) -> usize {
        let i = self.window.partition_point(|&(s, _)| s < t);
        if i == 0 {
            return 0;
        }
        if i == self.window.len() {
            return i - 1;
        }
        if self.window[i].0 - t < t - self.window[i - 1].0 {
            i
        } else {
            i - 1
        }
    }

    fn classify_next(&mut self) {
        let sample = self.window[self.next];
        let (t, _) = sample;
        let a = self.nearest(t.saturating_sub(self.half_ns));
        let b = self.nearest(t.saturating_add(self.half_ns));
        let still = b > a && {
            let ((ta, pa), (tb, pb)) = (self.window[a], self.window[b]);
            let dt = (tb - ta) as f64 * 1e-9;
            let d = distance(&pa, &pb);
            dt > 0.0 && d.is_finite() && d / dt < self.speed_m_s
        };
        if still {
            match &mut self.run {
                Some((_, end)) => *end = sample,
                None => self.run = Some((sample, sample)),
            }
        } else {
            self.end_run();
        }
        self.next += 1;
        // drop what no later sample's window reaches back to: later windows start later, and
        // the nearest sample to a start is at most one before the first at or after it
        let start = t.saturating_sub(self.half_ns);
        while self.window.len() > 1 && self.next > 1 && self.window[1].0 < start {
            self.window.pop_front();
            self.next -= 1;
        }
    }

    fn end_run(&mut self) {
        let Some(run) = self.run.take() else { return };
        if let Some(last) = &mut self.joined {
            let gap = run.0 .0 - last.1 .0;
            if gap <= self.blip_ns && distance(&last.1 .1, &run.0 .1) <= self.blip_m {
                last.1 = run.1;
                return;
            }
        }
        if let Some(done) = self.joined.replace(run) {
            self.emit(done);
        }
    }

    fn emit(&mut self, (first, last): (Sample, Sample)) {
        let (s, e) = (first.0 + self.trim_ns, last.0.saturating_sub(self.trim_ns));
        if e > s && e - s >= self.min_ns {
            self.out.push(StillInterval { start_ns: s, end_ns: e });
        }
    }
}

/// [`nearest_sample`] for many stamps over a track that streams by: the marker positions
/// nearest in time to each of `stamps`, holding only the previous sample.
#[derive(Debug, Clone)]
pub struct NearestPositions {
    /// The stamps asked for, increasing, and where each one's answer goes.
    queries: Vec<(u64, usize)>,
    done: usize,
    previous: Option<Sample>,
    found: Vec<Option<[f64; 3]>>,
}

impl NearestPositions {
    pub fn new(stamps: &[u64]) -> Self {
        let mut queries: Vec<(u64, usize)> = stamps.iter().copied().zip(0..).collect();
        queries.sort_unstable();
        NearestPositions { queries, done: 0, previous: None, found: vec![None; stamps.len()] }
    }

    /// The next sample of the track; stamps must increase (a sample that does not is ignored).
    pub fn push(&mut self, t_ns: u64, position_m: [f64; 3]) {
        if self.previous.is_some_and(|(last, _)| t_ns <= last) {
            return;
        }
        while let Some(&(q, slot)) = self.queries.get(self.done) {
            if q > t_ns {
                break;
            }
            self.found[slot] = Some(match self.previous {
                Some((tp, pp)) if t_ns - q >= q - tp => pp,
                _ => position_m,
            });
            self.done += 1;
        }
        self.previous = Some((t_ns, position_m));
    }

    /// Positions in the order of the stamps given; `None` only for an empty track.
    pub fn finish(mut self) -> Vec<Option<[f64; 3]>> {
        if let Some((_, last)) = self.previous {
            for &(_, slot) in &self.queries[self.done..] {
                self.found[slot] = Some(last);
            }
        }
        self.found
    }
}

/// Left/right frame pairs (indices) whose stamps differ by at most `max_offset_ns`, each
/// frame used once, in time order. Both stamp lists must be increasing.
pub fn pair_frames(left: &[u64], right: &[u64], max_offset_ns: u64) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut last_right: Option<usize> = None;
    for (i, &t) in left.iter().enumerate() {
        let Some(j) = nearest_sample(right, t) else { break };
        if last_right.is_some_and(|k| j <= k) || right[j].abs_diff(t) > max_offset_ns {
            continue;
        }
        last_right = Some(j);
        out.push((i, j));
    }
    out
}

/// Up to `k` items of `0..n`, evenly spread (first and last included when k ≥ 2).
pub fn spread(n: usize, k: usize) -> Vec<usize> {
    if n == 0 || k == 0 {
        return Vec::new();
    }
    if k >= n {
        return (0..n).collect();
    }
    if k == 1 {
        return vec![n / 2];
    }
    let mut v: Vec<usize> = (0..k).map(|i| (i * (n - 1) + (k - 1) / 2) / (k - 1)).collect();
    v.dedup();
    v
}

/// One detected pair: tracker point, left and right marker.
pub type Detection = ([f64; 3], MarkerDetection, MarkerDetection);

/// Turns the detections of one still position into its report.
pub fn position_report(
    interval: StillInterval,
    pairs_tried: usize,
    detections: &[Detection],
    last_failure: Option<String>,
    p: &SessionCalibrationParams,
) -> StillReport {
    let mut report = StillReport {
        start_ns: interval.start_ns,
        end_ns: interval.end_ns,
        pairs_tried,
        pairs_found: detections.len(),
        scatter_px: None,
        correspondence: None,
        rejected: None,
    };
    if detections.is_empty() {
        report.rejected =
            Some(last_failure.unwrap_or_else(|| "no stereo frame pair inside the still interval".into()));
        return report;
    }
    let k = detections.len() as f64;
    let mut c = StereoCorrespondence { tracker: [0.0; 3], left: [0.0; 2], right: [0.0; 2] };
    for (t, l, r) in detections {
        for (sum, v) in c.tracker.iter_mut().zip(t) {
            *sum += v / k;
        }
        c.left[0] += l.u / k;
        c.left[1] += l.v / k;
        c.right[0] += r.u / k;
        c.right[1] += r.v / k;
    }
    let scatter = detections
        .iter()
        .map(|(_, l, r)| {
            let dl = ((l.u - c.left[0]).powi(2) + (l.v - c.left[1]).powi(2)).sqrt();
            let dr = ((r.u - c.right[0]).powi(2) + (r.v - c.right[1]).powi(2)).sqrt();
            dl.max(dr)
        })
        .fold(0.0, f64::max);
    report.scatter_px = Some(scatter);
    if scatter > p.max_scatter_px {
        report.rejected = Some(format!(
            "the marker moved by {scatter:.1} px within the still interval (limit {} px)",
            p.max_scatter_px
        ));
    } else {
        report.correspondence = Some(c);
    }
    report
}

#[cfg(test)]
mod tests {
    use super::*;

    fn det(u: f64, v: f64) -> MarkerDetection {
        MarkerDetection { u, v, area: 100, roundness: 1.0, peak: 255, background: 20, threshold: 130.0 }
    }

    /// Still at A for 1 s, moving for 0.5 s, still at B for 1 s, at 240 Hz.
    fn track() -> MarkerTrack {
        let mut t = MarkerTrack::default();
        let (a, b) = ([0.1, 0.0, 0.1], [0.3, 0.1, 0.2]);
        for k in 0..600u64 {
            let s = k as f64 / 240.0;
            let p = if s < 1.0 {
                a
            } else if s < 1.5 {
                let tau = (s - 1.0) / 0.5;
                let m = 10.0 * tau.powi(3) - 15.0 * tau.powi(4) + 6.0 * tau.powi(5);
                [a[0] + (b[0] - a[0]) * m, a[1] + (b[1] - a[1]) * m, a[2] + (b[2] - a[2]) * m]
            } else {
                b
            };
            t.t_ns.push(1_000_000_000 + (s * 1e9) as u64);
            t.position_m.push(p);
        }
        t
    }

    /// The still intervals as first written, over the whole track at once: the definition
    /// [`StillDetector`] must reproduce.
    fn still_intervals_by_definition(
        track: &MarkerTrack,
        p: &SessionCalibrationParams,
    ) -> Vec<StillInterval> {
        let n = track.t_ns.len().min(track.position_m.len());
        let half = (p.speed_window_s.max(0.0) * 0.5 * 1e9) as u64;
        let mut still = vec![false; n];
        for (i, flag) in still.iter_mut().enumerate() {
            let t = track.t_ns[i];
            let a = nearest_sample(&track.t_ns[..n], t.saturating_sub(half)).unwrap_or(i);
            let b = nearest_sample(&track.t_ns[..n], t.saturating_add(half)).unwrap_or(i);
            if b <= a {
                continue;
            }
            let dt = (track.t_ns[b] - track.t_ns[a]) as f64 * 1e-9;
            let d = distance(&track.position_m[a], &track.position_m[b]);
            *flag = dt > 0.0 && d.is_finite() && d / dt < p.still_speed_m_s;
        }
        // Still runs as index ranges [start, end], then joined over short blips.
        let mut runs: Vec<(usize, usize)> = Vec::new();
        let mut i = 0;
        while i < n {
            if !still[i] {
                i += 1;
                continue;
            }
            let start = i;
            while i < n && still[i] {
                i += 1;
            }
            runs.push((start, i - 1));
        }
        let blip = (p.max_blip_s.max(0.0) * 1e9) as u64;
        let mut joined: Vec<(usize, usize)> = Vec::with_capacity(runs.len());
        for run in runs {
            if let Some(last) = joined.last_mut() {
                let gap = track.t_ns[run.0] - track.t_ns[last.1];
                if gap <= blip
                    && distance(&track.position_m[last.1], &track.position_m[run.0]) <= p.blip_distance_m
                {
                    last.1 = run.1;
                    continue;
                }
            }
            joined.push(run);
        }
        let trim = (p.edge_trim_s.max(0.0) * 1e9) as u64;
        let min = (p.min_still_s.max(0.0) * 1e9) as u64;
        let mut out = Vec::new();
        for (a, b) in joined {
            let (s, e) = (track.t_ns[a] + trim, track.t_ns[b].saturating_sub(trim));
            if e > s && e - s >= min {
                out.push(StillInterval { start_ns: s, end_ns: e });
            }
        }
        out
    }

    /// Random walks with still stretches, noise and blips, at irregular rates.
    fn random_track(seed: u64) -> MarkerTrack {
        let mut rng = graspdb_recognition::posture::rng::SplitMix64::new(seed);
        let mut t = MarkerTrack::default();
        let (mut now, mut pos) = (1_000_000_000u64, [0.1, 0.2, 0.3]);
        let mut moving = false;
        for _ in 0..4000 {
            if rng.next_f64() < 0.01 {
                moving = !moving;
            }
            if moving {
                for v in &mut pos {
                    *v += rng.range(-0.002, 0.002);
                }
            } else if rng.next_f64() < 0.005 {
                pos[0] += 0.0004; // a blip below the join distance
            }
            let noise = rng.range(-5e-5, 5e-5);
            t.t_ns.push(now);
            t.position_m.push([pos[0] + noise, pos[1], pos[2]]);
            now += 2_000_000 + rng.below(6_000_000) as u64;
        }
        t
    }

    #[test]
    fn the_online_detector_gives_the_definitions_intervals() {
        for seed in 0..40 {
            let track = random_track(seed);
            let mut p = SessionCalibrationParams::default();
            if seed % 2 == 1 {
                p.speed_window_s = 0.25;
                p.max_blip_s = 0.2;
            }
            let by_definition = still_intervals_by_definition(&track, &p);
            assert!(by_definition.len() >= 2, "seed {seed}: {} intervals", by_definition.len());
            assert_eq!(still_intervals(&track, &p), by_definition, "seed {seed}");
        }
    }

    #[test]
    fn nearest_positions_agree_with_nearest_sample() {
        let track = random_track(7);
        let mut rng = graspdb_recognition::posture::rng::SplitMix64::new(9);
        let (first, last) = (track.t_ns[0], track.t_ns[track.t_ns.len() - 1]);
        let mut stamps: Vec<u64> =
            (0..500).map(|_| first - 1_000 + rng.below((last - first + 2_000) as usize) as u64).collect();
        // exact sample stamps and midpoints (the tie rule) too
        stamps.extend(track.t_ns.iter().step_by(97).copied());
        stamps.extend(track.t_ns.windows(2).step_by(89).map(|w| (w[0] + w[1]) / 2));
        let mut nearest = NearestPositions::new(&stamps);
        for (&t, p) in track.t_ns.iter().zip(&track.position_m) {
            nearest.push(t, *p);
        }
        for (q, got) in stamps.iter().zip(nearest.finish()) {
            let i = nearest_sample(&track.t_ns, *q).unwrap();
            assert_eq!(got, Some(track.position_m[i]), "stamp {q}");
        }
        assert_eq!(NearestPositions::new(&[5]).finish(), vec![None]);
    }

    #[test]
    fn finds_the_two_still_positions_and_trims_them() {
        let p = SessionCalibrationParams::default();
        let stills = still_intervals(&track(), &p);
        assert_eq!(stills.len(), 2, "{stills:?}");
        let secs = |ns: u64| (ns - 1_000_000_000) as f64 * 1e-9;
        assert!(secs(stills[0].start_ns).abs() < 0.11 && secs(stills[0].start_ns) >= 0.099);
        // The move starts at 1.0 s; min-jerk is slow at first, so the still part ends a
        // little after, and the trim takes it back before 1.0 s.
        assert!(secs(stills[0].end_ns) < 1.0 && secs(stills[0].end_ns) > 0.8, "{}", secs(stills[0].end_ns));
        assert!(secs(stills[1].start_ns) > 1.5 && secs(stills[1].start_ns) < 1.7);
        assert!((secs(stills[1].end_ns) - (599.0 / 240.0 - 0.1)).abs() < 0.01);
    }

    #[test]
    fn noise_below_the_threshold_is_still_and_a_short_pause_is_not_a_position() {
        let mut t = track();
        let mut s: u64 = 7;
        for p in &mut t.position_m {
            for c in p.iter_mut() {
                s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                *c += ((s >> 33) as f64 / (1u64 << 31) as f64 - 0.5) * 2e-4;
            }
        }
        assert_eq!(still_intervals(&t, &SessionCalibrationParams::default()).len(), 2);
        let strict = SessionCalibrationParams { min_still_s: 0.9, ..Default::default() };
        assert!(still_intervals(&t, &strict).is_empty());
    }

    /// A single glitched sample (2 mm off, at 0.5 s) makes the two windows that end on it
    /// look fast: two one-sample blips. The blip rule joins over them; without it the first
    /// position falls apart into pieces too short to use.
    #[test]
    fn blips_are_joined_over() {
        let mut t = track();
        t.position_m[120][0] += 0.002;
        let p = SessionCalibrationParams::default();
        assert_eq!(still_intervals(&t, &p).len(), 2);
        let no_join = SessionCalibrationParams { max_blip_s: 0.0, ..p };
        assert_eq!(still_intervals(&t, &no_join).len(), 1);
        // A real move between two positions is never joined over.
        let far = SessionCalibrationParams { max_blip_s: 10.0, ..p };
        assert_eq!(still_intervals(&track(), &far).len(), 2);
    }

    #[test]
    fn nearest_and_pairs() {
        let t = [10, 20, 30];
        assert_eq!(nearest_sample(&t, 0), Some(0));
        assert_eq!(nearest_sample(&t, 24), Some(1));
        assert_eq!(nearest_sample(&t, 26), Some(2));
        assert_eq!(nearest_sample(&t, 99), Some(2));
        assert_eq!(nearest_sample(&[], 5), None);
        // The right camera drops its second frame; pairs keep time order, each frame once.
        let left = [0, 33, 66, 100];
        let right = [1, 67, 99];
        assert_eq!(pair_frames(&left, &right, 5), vec![(0, 0), (2, 1), (3, 2)]);
        assert_eq!(spread(10, 5), vec![0, 2, 5, 7, 9]);
        assert_eq!(spread(3, 5), vec![0, 1, 2]);
        assert_eq!(spread(0, 5), Vec::<usize>::new());
    }

    #[test]
    fn a_position_is_the_mean_of_its_pairs_and_scatter_rejects_it() {
        let p = SessionCalibrationParams::default();
        let iv = StillInterval { start_ns: 0, end_ns: 1 };
        let d = [
            ([0.1, 0.2, 0.3], det(100.0, 200.0), det(90.0, 200.0)),
            ([0.1, 0.2, 0.5], det(102.0, 200.0), det(92.0, 202.0)),
        ];
        let r = position_report(iv, 3, &d, None, &p);
        let c = r.correspondence.expect("usable");
        assert_eq!(c.left, [101.0, 200.0]);
        assert_eq!(c.right, [91.0, 201.0]);
        assert!((c.tracker[2] - 0.4).abs() < 1e-12);
        assert_eq!((r.pairs_tried, r.pairs_found), (3, 2));
        let far = [d[0], ([0.1, 0.2, 0.3], det(120.0, 200.0), det(110.0, 200.0))];
        let r = position_report(iv, 2, &far, None, &p);
        assert!(r.correspondence.is_none() && r.rejected.unwrap().contains("moved"));
        let r = position_report(iv, 4, &[], Some("left: nothing above threshold".into()), &p);
        assert_eq!(r.rejected.as_deref(), Some("left: nothing above threshold"));
    }
}
