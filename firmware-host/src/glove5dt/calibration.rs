//! Dynamic-range calibration of the glove's flexure sensors (pure functions).
//!
//! Each finger's raw reading `M` is mapped onto the full byte range with its own
//! range `[Vmin, Vmax]`: `R = Vmax − Vmin`, `N = (M − Vmin) · 255 / R`, clamped to
//! 0..=255 (integer arithmetic, truncating).
//!
//! A range is learnt from a capture in which the subject opens the hand flat and makes
//! a fist a few times ([`GloveRange::learn`]). To be robust to a single spike (a bad
//! sample, a knock on the sensor), the learnt `Vmin` / `Vmax` are not the extremes but
//! order statistics `k` places in from either end of the sorted readings, with
//! `k = max(1, n / 50)`: at least one outlier per end, 2 % of the samples for longer
//! captures, is ignored. A finger whose learnt range is below [`MIN_RANGE`] counts is
//! an error (the finger did not move, or its sensor is broken).

use serde::Serialize;

/// Fewest samples [`GloveRange::learn`] accepts.
pub const MIN_SAMPLES: usize = 10;
/// Smallest usable range `Vmax − Vmin`, in raw counts.
pub const MIN_RANGE: u8 = 16;
/// Finger names in sample order.
pub const FINGERS: [&str; 5] = ["thumb", "index", "middle", "ring", "little"];

/// Why a range cannot be learnt or used.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum CalibrationError {
    /// The capture is too short.
    #[error("calibration needs at least {need} samples, got {got}")]
    TooFewSamples {
        /// Samples given.
        got: usize,
        /// Samples required.
        need: usize,
    },
    /// A finger's range is below [`MIN_RANGE`] (or inverted).
    #[error("{name} finger range {min}..{max} spans {span} counts, need at least {need}")]
    RangeTooSmall {
        /// Finger index, 0 = thumb.
        finger: usize,
        /// Finger name.
        name: &'static str,
        /// Learnt or given minimum.
        min: u8,
        /// Learnt or given maximum.
        max: u8,
        /// `max − min` (0 if inverted).
        span: u8,
        /// Minimum span.
        need: u8,
    },
}

/// Per-finger raw range.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
pub struct GloveRange {
    /// Raw reading of each finger fully open (`Vmin`).
    pub min: [u8; 5],
    /// Raw reading of each finger fully flexed (`Vmax`).
    pub max: [u8; 5],
}

impl Default for GloveRange {
    /// The identity range 0..=255.
    fn default() -> Self {
        GloveRange { min: [0; 5], max: [255; 5] }
    }
}

impl GloveRange {
    /// A range, checked: every finger must span at least [`MIN_RANGE`].
    pub fn new(min: [u8; 5], max: [u8; 5]) -> Result<GloveRange, CalibrationError> {
        let range = GloveRange { min, max };
        range.validate()?;
        Ok(range)
    }

    /// Checks every finger spans at least [`MIN_RANGE`].
    pub fn validate(&self) -> Result<(), CalibrationError> {
        for (finger, name) in FINGERS.into_iter().enumerate() {
            let (min, max) = (self.min[finger], self.max[finger]);
            let span = max.saturating_sub(min);
            if span < MIN_RANGE {
                return Err(CalibrationError::RangeTooSmall {
                    finger,
                    name,
                    min,
                    max,
                    span,
                    need: MIN_RANGE,
                });
            }
        }
        Ok(())
    }

    /// Learns a range from an open-hand / fist capture of raw finger readings (see the module doc).
    pub fn learn<I: IntoIterator<Item = [u8; 5]>>(samples: I) -> Result<GloveRange, CalibrationError> {
        let mut columns: [Vec<u8>; 5] = Default::default();
        for s in samples {
            for (col, v) in columns.iter_mut().zip(s) {
                col.push(v);
            }
        }
        let n = columns[0].len();
        if n < MIN_SAMPLES {
            return Err(CalibrationError::TooFewSamples { got: n, need: MIN_SAMPLES });
        }
        let k = (n / 50).max(1);
        let mut range = GloveRange::default();
        for (finger, col) in columns.iter_mut().enumerate() {
            col.sort_unstable();
            range.min[finger] = col[k];
            range.max[finger] = col[n - 1 - k];
        }
        range.validate()?;
        Ok(range)
    }

    /// Scales all five fingers.
    pub fn scale(&self, raw: [u8; 5]) -> [u8; 5] {
        std::array::from_fn(|f| scale(raw[f], self.min[f], self.max[f]))
    }

    /// Flexion of each finger as a fraction, 0.0 (open) ..= 1.0 (flexed).
    pub fn fraction(&self, raw: [u8; 5]) -> [f64; 5] {
        self.scale(raw).map(|v| f64::from(v) / 255.0)
    }
}

/// `(raw − min) · 255 / (max − min)` clamped to 0..=255; 0 if `max <= min`.
pub fn scale(raw: u8, min: u8, max: u8) -> u8 {
    if max <= min {
        return 0;
    }
    let r = i32::from(max) - i32::from(min);
    let n = (i32::from(raw) - i32::from(min)) * 255 / r;
    n.clamp(0, 255) as u8
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scaling_formula() {
        assert_eq!(scale(50, 50, 200), 0);
        assert_eq!(scale(200, 50, 200), 255);
        assert_eq!(scale(125, 50, 200), 127);
        assert_eq!(scale(10, 50, 200), 0);
        assert_eq!(scale(250, 50, 200), 255);
        assert_eq!(scale(7, 9, 9), 0);
    }

    #[test]
    fn learn_ignores_a_single_spike() {
        let mut samples: Vec<[u8; 5]> =
            (0..40).map(|k| if k % 2 == 0 { [40; 5] } else { [200; 5] }).collect();
        samples[3] = [255, 0, 255, 0, 255];
        let r = GloveRange::learn(samples).expect("range");
        assert_eq!(r.min, [40; 5]);
        assert_eq!(r.max, [200; 5]);
    }

    #[test]
    fn learn_errors() {
        assert_eq!(
            GloveRange::learn(vec![[0u8; 5]; 3]),
            Err(CalibrationError::TooFewSamples { got: 3, need: MIN_SAMPLES })
        );
        let mut samples: Vec<[u8; 5]> =
            (0..20).map(|k| if k % 2 == 0 { [40; 5] } else { [200; 5] }).collect();
        for s in &mut samples {
            s[2] = 100 + (s[2] % 7);
        }
        let err = GloveRange::learn(samples).expect_err("middle does not move");
        assert!(matches!(err, CalibrationError::RangeTooSmall { finger: 2, name: "middle", .. }), "{err}");
        assert!(GloveRange::new([10; 5], [20; 5]).is_err());
        assert!(GloveRange::new([10; 5], [30; 5]).is_ok());
    }
}
