//! The authors' IDSC outputs for three MPEG-7 shapes (`shared/data/idsc-reference`) and a
//! number-by-number comparison with [`crate::recognition::posture::idsc`].
//!
//! File conventions (observed): contours are 1-based `(column, row)`; `<shape>_innerangle_raw.csv`
//! row `r`, column `c` holds the angle at point `c` towards point `r` (transposed with respect to
//! the distance matrix, which is symmetric); its diagonal is an artefact and not used; `_sc.csv`
//! has one histogram per column, row = `d + (θ − 1)·n_d` (1-based).

use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::recognition::posture::idsc::{histograms, inner_geometry};
use crate::recognition::posture::matching::{best_shift, cost_matrix};
use crate::recognition::posture::{contour, IdscDescriptor, IdscParams};

use super::images::{load_mask, Foreground};
use super::{io_err, DatasetError};

/// The shapes of the reference set.
pub const SHAPES: [&str; 3] = ["apple-1", "bat-1", "bat-2"];

/// One shape's reference outputs (0-based coordinates, `angle[i * n + j]` = at `i` towards `j`).
#[derive(Debug, Clone)]
pub struct ReferenceShape {
    pub name: String,
    pub gif: PathBuf,
    pub contour: Vec<[f64; 2]>,
    pub dist: Vec<f64>,
    pub angle: Vec<f64>,
    /// `n × 96` row-major (row = point), like [`IdscDescriptor::hist`].
    pub hist: Vec<f64>,
}

/// One line of `pair_costs.tsv`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReferencePair {
    pub a: String,
    pub b: String,
    pub cost: f64,
    pub matched: usize,
}

fn read_csv(path: &Path) -> Result<Vec<Vec<f64>>, DatasetError> {
    let text = std::fs::read_to_string(path).map_err(io_err(path))?;
    crate::input::strip_bom(&text)
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            l.split(',')
                .map(|v| {
                    v.trim().parse::<f64>().map_err(|_| DatasetError::Parse {
                        path: path.to_path_buf(),
                        line: i + 1,
                        message: format!("bad number {:?}", crate::input::excerpt(v)),
                    })
                })
                .collect()
        })
        .collect()
}

fn square(rows: Vec<Vec<f64>>, n: usize, path: &Path) -> Result<Vec<f64>, DatasetError> {
    if rows.len() != n || rows.iter().any(|r| r.len() != n) {
        return Err(DatasetError::Format { path: path.to_path_buf(), message: format!("expected {n}x{n}") });
    }
    Ok(rows.into_iter().flatten().collect())
}

/// Loads one shape of the reference folder.
pub fn load_shape(dir: &Path, name: &str) -> Result<ReferenceShape, DatasetError> {
    let p = |s: &str| dir.join(format!("{name}{s}"));
    let cpath = p("_contour.csv");
    let contour: Vec<[f64; 2]> = read_csv(&cpath)?
        .into_iter()
        .map(|r| {
            if r.len() == 2 {
                Ok([r[0] - 1.0, r[1] - 1.0])
            } else {
                Err(DatasetError::Format {
                    path: cpath.clone(),
                    message: "contour row needs 2 values".into(),
                })
            }
        })
        .collect::<Result<_, _>>()?;
    let n = contour.len();
    let dpath = p("_innerdist.csv");
    let dist = square(read_csv(&dpath)?, n, &dpath)?;
    let apath = p("_innerangle_raw.csv");
    let at = square(read_csv(&apath)?, n, &apath)?;
    let mut angle = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            angle[i * n + j] = at[j * n + i];
        }
    }
    let spath = p("_sc.csv");
    let sc = read_csv(&spath)?;
    if sc.iter().any(|r| r.len() != n) || sc.is_empty() {
        return Err(DatasetError::Format {
            path: spath,
            message: format!("histogram rows need {n} columns"),
        });
    }
    let nb = sc.len();
    let mut hist = vec![0.0; n * nb];
    for (b, row) in sc.iter().enumerate() {
        for (i, &v) in row.iter().enumerate() {
            hist[i * nb + b] = v;
        }
    }
    Ok(ReferenceShape { name: name.to_string(), gif: p(".gif"), contour, dist, angle, hist })
}

/// Loads `pair_costs.tsv` (`a<TAB>b<TAB>dp_cost=…<TAB>matched=…<TAB>…`).
pub fn load_pairs(path: &Path) -> Result<Vec<ReferencePair>, DatasetError> {
    let text = std::fs::read_to_string(path).map_err(io_err(path))?;
    let mut out = Vec::new();
    for (i, line) in crate::input::strip_bom(&text).lines().enumerate() {
        let f: Vec<&str> = line.split('\t').collect();
        let bad =
            || DatasetError::Parse { path: path.to_path_buf(), line: i + 1, message: "bad pair line".into() };
        if f.len() < 4 {
            if line.trim().is_empty() {
                continue;
            }
            return Err(bad());
        }
        let cost = f[2].strip_prefix("dp_cost=").and_then(|v| v.parse().ok()).ok_or_else(bad)?;
        let matched = f[3].strip_prefix("matched=").and_then(|v| v.parse().ok()).ok_or_else(bad)?;
        out.push(ReferencePair { a: f[0].to_string(), b: f[1].to_string(), cost, matched });
    }
    Ok(out)
}

/// Agreement of one shape.
#[derive(Debug, Clone, Serialize)]
pub struct ShapeAgreement {
    pub name: String,
    pub contour_max_abs: f64,
    pub dist_max_abs: f64,
    /// Share of the n(n−1) inner distances within 1e-5 px (the CSV's 6 decimals).
    pub dist_frac_equal: f64,
    /// Wrapped difference of off-diagonal inner angles.
    pub angle_max_abs: f64,
    pub angle_frac_equal: f64,
    /// Share of the n × 96 histogram entries equal (|Δ| < 1e-6).
    pub hist_frac_equal: f64,
    pub hist_max_abs: f64,
    /// Same as `hist_frac_equal` but binning the reference's own distances and angles with our
    /// binning code (isolates the binning step).
    pub hist_from_ref_geometry_frac_equal: f64,
}

/// Agreement of one ordered pair's DP cost.
#[derive(Debug, Clone, Serialize)]
pub struct PairAgreement {
    pub a: String,
    pub b: String,
    pub reference_cost: f64,
    pub our_cost: f64,
    pub rel_error: f64,
    pub reference_matched: usize,
    pub our_matched: usize,
    /// DP on the reference's own histograms (isolates the matching step).
    pub cost_from_ref_hist: f64,
    pub rel_error_from_ref_hist: f64,
    pub matched_from_ref_hist: usize,
}

/// Full comparison report.
#[derive(Debug, Clone, Serialize)]
pub struct GoldenReport {
    pub shapes: Vec<ShapeAgreement>,
    pub pairs: Vec<PairAgreement>,
}

fn wrap(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    (a + std::f64::consts::PI).rem_euclid(t) - std::f64::consts::PI
}

fn to_desc(points: Vec<[f64; 2]>, hist: &[f64], nd: usize, nt: usize) -> IdscDescriptor {
    IdscDescriptor { points, n_dist: nd, n_theta: nt, hist: hist.iter().map(|&v| v as f32).collect() }
}

/// Recomputes everything from the GIFs with default [`IdscParams`] and compares.
pub fn compare(dir: &Path) -> Result<GoldenReport, DatasetError> {
    let p = IdscParams::default();
    let (nd, nt) = (p.n_dist, p.n_theta);
    let mut shapes = Vec::new();
    let mut ours = Vec::new();
    let mut refs = Vec::new();
    for name in SHAPES {
        let r = load_shape(dir, name)?;
        let mask = load_mask(&r.gif, 127, Foreground::Light)?;
        let s = contour::sample_shape(&mask, &p.contour)?;
        let n = s.points.len();
        if n != r.contour.len() {
            return Err(DatasetError::Format { path: r.gif.clone(), message: "point count differs".into() });
        }
        let contour_max_abs = s
            .points
            .iter()
            .zip(&r.contour)
            .map(|(a, b)| (a[0] - b[0]).abs().max((a[1] - b[1]).abs()))
            .fold(0.0, f64::max);
        let geo = inner_geometry(&s.mask, &s.points);
        let (mut dmax, mut deq, mut amax, mut aeq, mut cnt) = (0.0f64, 0usize, 0.0f64, 0usize, 0usize);
        for i in 0..n {
            for j in 0..n {
                if i == j {
                    continue;
                }
                cnt += 1;
                let dd = (geo.dist[i * n + j] - r.dist[i * n + j]).abs();
                dmax = dmax.max(dd);
                deq += usize::from(dd < 1e-5);
                let da = wrap(geo.angle[i * n + j] - r.angle[i * n + j]).abs();
                amax = amax.max(da);
                aeq += usize::from(da < 1e-5);
            }
        }
        let hist = histograms(&geo, nd, nt, p.log_base);
        let (mut heq, mut hmax) = (0usize, 0.0f64);
        for (a, b) in hist.iter().zip(&r.hist) {
            let d = (*a as f64 - b).abs();
            hmax = hmax.max(d);
            heq += usize::from(d < 1e-6);
        }
        let rgeo = crate::recognition::posture::idsc::InnerGeometry {
            n,
            dist: r.dist.clone(),
            angle: r.angle.clone(),
        };
        let rh = histograms(&rgeo, nd, nt, p.log_base);
        let rheq = rh.iter().zip(&r.hist).filter(|(a, b)| (**a as f64 - **b).abs() < 1e-6).count();
        shapes.push(ShapeAgreement {
            name: name.to_string(),
            contour_max_abs,
            dist_max_abs: dmax,
            dist_frac_equal: deq as f64 / cnt as f64,
            angle_max_abs: amax,
            angle_frac_equal: aeq as f64 / cnt as f64,
            hist_frac_equal: heq as f64 / hist.len() as f64,
            hist_max_abs: hmax,
            hist_from_ref_geometry_frac_equal: rheq as f64 / rh.len() as f64,
        });
        ours.push(to_desc(s.points.clone(), &hist.iter().map(|&v| v as f64).collect::<Vec<_>>(), nd, nt));
        refs.push(to_desc(r.contour.clone(), &r.hist, nd, nt));
    }
    let mut pairs = Vec::new();
    for rp in load_pairs(&dir.join("pair_costs.tsv"))? {
        let (Some(ia), Some(ib)) =
            (SHAPES.iter().position(|s| *s == rp.a), SHAPES.iter().position(|s| *s == rp.b))
        else {
            continue;
        };
        let run = |a: &IdscDescriptor, b: &IdscDescriptor| -> Result<(f64, usize), DatasetError> {
            let c = cost_matrix(a, b)?;
            let (cost, _, m) = best_shift(&c, a.n_points(), b.n_points(), 0.6);
            Ok((cost, m))
        };
        let (oc, om) = run(&ours[ia], &ours[ib])?;
        let (rc, rm) = run(&refs[ia], &refs[ib])?;
        let rel = |x: f64| if rp.cost == 0.0 { x.abs() } else { (x - rp.cost).abs() / rp.cost };
        pairs.push(PairAgreement {
            a: rp.a.clone(),
            b: rp.b.clone(),
            reference_cost: rp.cost,
            our_cost: oc,
            rel_error: rel(oc),
            reference_matched: rp.matched,
            our_matched: om,
            cost_from_ref_hist: rc,
            rel_error_from_ref_hist: rel(rc),
            matched_from_ref_hist: rm,
        });
    }
    Ok(GoldenReport { shapes, pairs })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Tolerances (justified by measurement: the per-shape and per-pair figures of [`compare`],
    /// which this test checks):
    /// * contour: same marching-squares geometry and resampling, so agreement to the CSV's
    ///   6 decimals (≤ 2e-6 px);
    /// * inner distances: the visibility rule reproduces the reference's graph except for one
    ///   segment of bat-1 passing exactly through a pixel corner (sample at x.5), where the
    ///   reference rounds the other way: ≥ 99.9 % of entries equal, max |Δ| < 0.1 px;
    /// * inner angles and histograms: ≥ 99.5 % equal (the rest follow from the bat-1 segment);
    /// * binning the reference's own geometry with our binning code: ≥ 99.9 % equal (angles on a
    ///   bin edge are printed with 6 decimals only);
    /// * DP costs: on the reference's histograms relative error < 1e-6 and the same matched counts
    ///   (same recurrence, f32 cost matrix). On our own descriptors: histogram entries differ only
    ///   where an inner angle lies on a bin edge to within rounding (0.06 % of apple-1's, 0.15 % of
    ///   bat-2's entries, the same ones where binning the reference's printed angles disagrees), which
    ///   moves pair costs by up to 0.6 %: relative error < 1e-2 and identical matched counts.
    #[test]
    fn matches_reference_outputs() {
        let Some(dir) = super::super::IDSC_REFERENCE.or_skip() else { return };
        let r = compare(&dir).unwrap();
        for s in &r.shapes {
            assert!(s.contour_max_abs < 2e-6, "{s:?}");
            assert!(s.dist_frac_equal > 0.999 && s.dist_max_abs < 0.1, "{s:?}");
            assert!(s.angle_frac_equal > 0.995, "{s:?}");
            assert!(s.hist_frac_equal > 0.995, "{s:?}");
            assert!(s.hist_from_ref_geometry_frac_equal > 0.999, "{s:?}");
        }
        for p in &r.pairs {
            assert!(p.rel_error_from_ref_hist < 1e-6, "{p:?}");
            assert_eq!(p.matched_from_ref_hist, p.reference_matched, "{p:?}");
            assert!(p.rel_error < 1e-2, "{p:?}");
            assert_eq!(p.our_matched, p.reference_matched, "{p:?}");
        }
    }
}
