//! Orientation of a region by PCA of its pixel coordinates.
//!
//! The angle is that of the eigenvector of the largest eigenvalue of the coordinate covariance,
//! measured counter-clockwise from the +x axis *as seen on screen* (y axis pointing up, i.e. the
//! image row axis negated), folded into `[0°, 180°)`; bin `k` covers `[k·w, (k+1)·w)` with
//! `w = 180° / n_bins` (10 bins of 18° by default).

use serde::{Deserialize, Serialize};

use super::image::Mask;
use super::PostureError;

/// PCA orientation of a region.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Orientation {
    /// Degrees in `[0, 180)`.
    pub angle_deg: f64,
    /// Centroid `[x, y]` (image coordinates).
    pub centroid: [f64; 2],
    /// Eigenvalues (major, minor) of the coordinate covariance.
    pub eigenvalues: [f64; 2],
    /// Unit major axis `[dx, dy]` in image coordinates.
    pub axis: [f64; 2],
}

impl Orientation {
    /// Bin index in `0..n_bins`.
    pub fn bin(&self, n_bins: usize) -> usize {
        orientation_bin(self.angle_deg, n_bins)
    }
}

/// Bin of an angle in degrees (folded into `[0, 180)`).
pub fn orientation_bin(angle_deg: f64, n_bins: usize) -> usize {
    let n = n_bins.max(1);
    let a = angle_deg.rem_euclid(180.0);
    ((a / (180.0 / n as f64)) as usize).min(n - 1)
}

/// PCA orientation of the foreground pixels.
pub fn orientation(mask: &Mask) -> Result<Orientation, PostureError> {
    mask.validate()?;
    let (mut n, mut sx, mut sy) = (0f64, 0f64, 0f64);
    for y in 0..mask.height {
        for x in 0..mask.width {
            if mask.data[y * mask.width + x] {
                n += 1.0;
                sx += x as f64;
                sy += y as f64;
            }
        }
    }
    if n == 0.0 {
        return Err(PostureError::EmptyMask);
    }
    let (cx, cy) = (sx / n, sy / n);
    let (mut sxx, mut sxy, mut syy) = (0f64, 0f64, 0f64);
    for y in 0..mask.height {
        for x in 0..mask.width {
            if mask.data[y * mask.width + x] {
                let (dx, dy) = (x as f64 - cx, y as f64 - cy);
                sxx += dx * dx;
                sxy += dx * dy;
                syy += dy * dy;
            }
        }
    }
    let (sxx, sxy, syy) = (sxx / n, sxy / n, syy / n);
    let tr = sxx + syy;
    let disc = ((sxx - syy).powi(2) / 4.0 + sxy * sxy).sqrt();
    let (l1, l2) = (tr / 2.0 + disc, tr / 2.0 - disc);
    // major-axis direction in image coordinates
    let theta = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    let axis = [theta.cos(), theta.sin()];
    // on screen (y up) the angle is -theta
    let angle_deg = (-theta).to_degrees().rem_euclid(180.0);
    let angle_deg = if angle_deg >= 180.0 { 0.0 } else { angle_deg };
    Ok(Orientation { angle_deg, centroid: [cx, cy], eigenvalues: [l1, l2], axis })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bars_have_expected_angles() {
        let mut h = Mask::new(30, 30);
        for x in 2..28 {
            for y in 14..17 {
                h.set(x, y, true);
            }
        }
        let o = orientation(&h).unwrap();
        assert!(o.angle_deg < 1e-9 || o.angle_deg > 179.999, "{}", o.angle_deg);
        assert_eq!(o.bin(10), if o.angle_deg > 90.0 { 9 } else { 0 });
        // diagonal rising to the right on screen: from bottom-left to top-right
        let mut d = Mask::new(30, 30);
        for k in 2..28 {
            d.set(k, 29 - k, true);
            d.set(k, 28 - k, true);
        }
        let o = orientation(&d).unwrap();
        assert!((o.angle_deg - 45.0).abs() < 1.0, "{}", o.angle_deg);
        assert_eq!(o.bin(10), 2);
        assert_eq!(orientation(&Mask::new(3, 3)), Err(PostureError::EmptyMask));
        assert_eq!(orientation_bin(179.9, 10), 9);
        assert_eq!(orientation_bin(-1.0, 10), 9);
    }
}
