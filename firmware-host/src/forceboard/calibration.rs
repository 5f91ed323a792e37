//! Per-channel linear calibration of the force board (pure functions).
//!
//! A channel turns counts into newtons as `F = (counts − offset_counts) · newtons_per_count`.
//! The offset is the reading with no load (see [`tare`]); the gain comes from a known
//! load ([`ChannelCalibration::from_points`]).

use serde::Serialize;

/// Calibration errors.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum CalibrationError {
    /// A reading has a different number of channels than the calibration.
    #[error("reading has {readings} channels but {calibrations} calibrations are given")]
    ChannelMismatch {
        /// Channels in the reading.
        readings: usize,
        /// Calibrations given.
        calibrations: usize,
    },
    /// Two calibration points with the same count.
    #[error("calibration points both at {counts} counts: the gain is undefined")]
    DegeneratePoints {
        /// The shared count.
        counts: f64,
    },
    /// No readings to tare from.
    #[error("tare needs at least one reading")]
    NoReadings,
}

/// One channel's linear calibration.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ChannelCalibration {
    /// Reading at zero force, counts.
    pub offset_counts: f64,
    /// Force per count above the offset, newtons.
    pub newtons_per_count: f64,
}

impl Default for ChannelCalibration {
    /// No offset, one newton per count.
    fn default() -> Self {
        ChannelCalibration { offset_counts: 0.0, newtons_per_count: 1.0 }
    }
}

impl ChannelCalibration {
    /// Force for a reading, newtons.
    pub fn newtons(&self, counts: u16) -> f64 {
        (f64::from(counts) - self.offset_counts) * self.newtons_per_count
    }

    /// The line through two `(counts, newtons)` points.
    pub fn from_points(a: (f64, f64), b: (f64, f64)) -> Result<ChannelCalibration, CalibrationError> {
        let dc = b.0 - a.0;
        if dc == 0.0 || !dc.is_finite() {
            return Err(CalibrationError::DegeneratePoints { counts: a.0 });
        }
        let newtons_per_count = (b.1 - a.1) / dc;
        let offset_counts = if newtons_per_count == 0.0 { a.0 } else { a.0 - a.1 / newtons_per_count };
        Ok(ChannelCalibration { offset_counts, newtons_per_count })
    }
}

/// Forces for one reading, channel by channel.
pub fn to_newtons(counts: &[u16], calibration: &[ChannelCalibration]) -> Result<Vec<f64>, CalibrationError> {
    if counts.len() != calibration.len() {
        return Err(CalibrationError::ChannelMismatch {
            readings: counts.len(),
            calibrations: calibration.len(),
        });
    }
    Ok(counts.iter().zip(calibration).map(|(c, cal)| cal.newtons(*c)).collect())
}

/// Mean reading per channel over an unloaded capture: the offsets for [`ChannelCalibration`].
///
/// All readings must have as many channels as the first.
pub fn tare<'a, I: IntoIterator<Item = &'a [u16]>>(readings: I) -> Result<Vec<f64>, CalibrationError> {
    let mut sums: Vec<f64> = Vec::new();
    let mut n = 0usize;
    for r in readings {
        if n == 0 {
            sums = vec![0.0; r.len()];
        } else if r.len() != sums.len() {
            return Err(CalibrationError::ChannelMismatch { readings: r.len(), calibrations: sums.len() });
        }
        for (s, c) in sums.iter_mut().zip(r) {
            *s += f64::from(*c);
        }
        n += 1;
    }
    if n == 0 {
        return Err(CalibrationError::NoReadings);
    }
    Ok(sums.into_iter().map(|s| s / n as f64).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_calibration() {
        let cal = ChannelCalibration { offset_counts: 40.0, newtons_per_count: 0.02 };
        assert_eq!(cal.newtons(40), 0.0);
        assert!((cal.newtons(540) - 10.0).abs() < 1e-12);
        let fit = ChannelCalibration::from_points((40.0, 0.0), (540.0, 10.0)).expect("fit");
        assert!((fit.offset_counts - 40.0).abs() < 1e-9 && (fit.newtons_per_count - 0.02).abs() < 1e-12);
        assert!(ChannelCalibration::from_points((5.0, 0.0), (5.0, 1.0)).is_err());
        let f = to_newtons(&[40, 540], &[cal, cal]).expect("forces");
        assert!((f[1] - 10.0).abs() < 1e-12);
        assert_eq!(
            to_newtons(&[1], &[cal, cal]),
            Err(CalibrationError::ChannelMismatch { readings: 1, calibrations: 2 })
        );
        let t = tare([&[10u16, 20][..], &[12, 22][..]]).expect("tare");
        assert_eq!(t, vec![11.0, 21.0]);
        assert_eq!(tare(std::iter::empty::<&[u16]>()), Err(CalibrationError::NoReadings));
    }
}
