//! Shape matching with IDSC: χ² point costs and dynamic-programming alignment along the contour,
//! minimised over all start points (circular shifts of the second shape), optionally also against
//! the mirrored second shape; and the retrieval scores (bullseye, Kimia top-1…10).
//!
//! The DP is the reference's (`shared/data/idsc-reference`), including its boundary: with cost
//! `A(i, j)` (χ², no ½ factor) and occlusion penalty `τ`,
//! * `D(0,0) = min(A(0,0), τ)` (note: a single τ, not 2τ, when the first points are skipped),
//! * `D(0,j) = min(A(0,j) + j·τ, D(0,j−1) + τ)`, `D(i,0) = min(A(i,0) + i·τ, D(i−1,0) + τ)`,
//! * `D(i,j) = min(D(i−1,j−1) + A(i,j), D(i−1,j) + τ, D(i,j−1) + τ)` (ties: diagonal, then vertical),
//! * cost `D(n₁−1, n₂−1)`; the number of matched points is the number of diagonal steps on the
//!   traced-back path.
//!
//! Speed: [`best_shift`] gets the cost of every shift from [`all_shift_costs`], a divide and
//! conquer over shifts on the doubled cost matrix (optimal paths of different shifts need not
//! cross, so each shift's DP is confined between the paths of its neighbours: `O(n₁ n₂ log n₂)`);
//! once a bisection interval holds at most 16 shifts they run side by side, one `f64` lane each,
//! over the interval's window. The best shift (and any within 1e-9 of it) is then recomputed
//! exactly with the reference DP (same operations in the same order, reused buffers; several
//! candidates side by side in lanes). Buffers are per thread and reused between calls. Results
//! equal the plain search (tests; all 9 801 Kimia-99 pairs: cost difference 0).
//!
//! On x86-64 CPUs with AVX2 (checked at run time) the cost matrix and the search run in copies
//! compiled for AVX2: 8 `f32` / 4 `f64` lanes instead of 4 / 2. The copies do the same
//! operations in the same order (Rust never fuses `x * y + z` into an FMA), so the results are
//! the same bits on every machine (test `avx2_paths_give_the_same_bits`). Calling them is the
//! crate's only `unsafe`: three calls, each right after its feature check (and the tests that
//! compare the copies).

#![allow(clippy::needless_range_loop)] // index loops mirror the formulas

use serde::{Deserialize, Serialize};

use super::idsc::IdscDescriptor;
use super::PostureError;

/// Matching parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MatchParams {
    /// Occlusion (skip) penalty τ. Default 0.6 (reference).
    pub occlusion_penalty: f64,
    /// Also match the mirrored second shape and keep the lower cost. Default `false`: measured on
    /// Kimia-99 (`graspdb eval idsc --retrieval <kimia-99> [--mirror]`) the top-1…10 sum is 954 without and 951 with mirror
    /// handling (bullseye 99.36 % vs 99.08 %), and mirroring doubles the matching time.
    pub mirror: bool,
}

impl Default for MatchParams {
    fn default() -> Self {
        Self { occlusion_penalty: 0.6, mirror: false }
    }
}

/// Result of matching shape 1 against shape 2.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MatchResult {
    pub cost: f64,
    /// Start point of shape 2 (index into its contour) aligned with point 0 of shape 1.
    pub shift: usize,
    /// Number of matched (not occluded) point pairs.
    pub matched: usize,
    /// Whether the mirrored shape 2 gave the lower cost.
    pub mirrored: bool,
}

/// χ² cost matrix (row-major `n₁ × n₂`, no ½ factor).
///
/// With non-negative histograms `x`, `y`, every bin where one of them is zero contributes the
/// other's value, so `χ²(x, y) = Σx + Σy − 4·Σ xᵢyᵢ/(xᵢ + yᵢ)`, the last sum over the bins where
/// both are non-zero. For each point `i` of shape 1 the sum runs over its own non-zero bins only
/// (about 18 of 96 on Kimia-99), against that bin of every point of shape 2 at once (shape 2 is
/// stored transposed, bin-major, so the inner loop is contiguous and vectorises); a zero `yⱼ`
/// adds `x·0/x = 0`, no test needed. About a third of the divisions of the direct formula.
/// (A sparse shape 2, only its non-zero values per bin with their points, does a fifth of these
/// divisions but measured slower: the scattered sums cost more than the divisions saved; and
/// two bins per division, `(x₁y₁s₂ + x₂y₂s₁)/(s₁s₂)`, was no faster.)
/// Rounding differs from the direct `Σ (x − y)²/(x + y)` by ~1e-7 per entry (f32; results
/// clamped at 0), see the golden test's tolerances.
pub fn cost_matrix(a: &IdscDescriptor, b: &IdscDescriptor) -> Result<Vec<f32>, PostureError> {
    if a.n_bins() != b.n_bins() {
        return Err(PostureError::InvalidParam(format!(
            "descriptors with {} and {} bins cannot be matched",
            a.n_bins(),
            b.n_bins()
        )));
    }
    let (n1, n2, nb) = (a.n_points(), b.n_points(), a.n_bins());
    let mut c = vec![0f32; n1 * n2];
    if n1 == 0 || n2 == 0 || nb == 0 {
        return Ok(c);
    }
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: `cost_matrix_avx2` only needs AVX2, which this CPU has (checked just above).
        #[allow(unsafe_code)]
        unsafe {
            cost_matrix_avx2(a, b, &mut c)
        };
        return Ok(c);
    }
    cost_matrix_body(a, b, &mut c);
    Ok(c)
}

/// [`cost_matrix_body`] compiled for AVX2 (8 `f32` lanes instead of 4): the same operations in
/// the same order, so the same bits (no fused multiply-add: Rust never contracts `x * y + z`).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn cost_matrix_avx2(a: &IdscDescriptor, b: &IdscDescriptor, c: &mut [f32]) {
    cost_matrix_body(a, b, c);
}

/// The body of [`cost_matrix`] (`c` zeroed, `n₁ × n₂`, both shapes non-empty).
#[inline(always)]
fn cost_matrix_body(a: &IdscDescriptor, b: &IdscDescriptor, c: &mut [f32]) {
    let (n1, n2, nb) = (a.n_points(), b.n_points(), a.n_bins());
    // shape 2 bin-major, rows padded to a multiple of 8 points (zeros add nothing)
    let w = n2.next_multiple_of(8);
    let mut bt = vec![0f32; nb * w];
    let mut sum_b = vec![0f32; n2];
    for (j, h) in b.hist.chunks_exact(nb).enumerate().take(n2) {
        for (k, &v) in h.iter().enumerate() {
            bt[k * w + j] = v;
        }
        sum_b[j] = h.iter().sum();
    }
    let mut acc = vec![0f32; w];
    for (i, h) in a.hist.chunks_exact(nb).enumerate().take(n1) {
        acc.fill(0.0);
        let mut sum_a = 0f32;
        for (k, &x) in h.iter().enumerate() {
            if x > 0.0 {
                sum_a += x;
                for (s, &y) in acc.iter_mut().zip(&bt[k * w..(k + 1) * w]) {
                    *s += x * y / (x + y);
                }
            }
        }
        for ((cv, &sb), &sh) in c[i * n2..(i + 1) * n2].iter_mut().zip(&sum_b).zip(&acc) {
            *cv = (sum_a + sb - 4.0 * sh).max(0.0);
        }
    }
}

/// The direct χ² cost matrix, `Σ (x − y)²/(x + y)` over the bins where `x + y > 0`: the
/// definition, kept to check [`cost_matrix`] against.
pub fn cost_matrix_direct(a: &IdscDescriptor, b: &IdscDescriptor) -> Vec<f32> {
    let (n1, n2, nb) = (a.n_points(), b.n_points(), a.n_bins().min(b.n_bins()));
    let mut c = vec![0f32; n1 * n2];
    for i in 0..n1 {
        for j in 0..n2 {
            let (hi, hj) = (&a.hist[i * nb..(i + 1) * nb], &b.hist[j * nb..(j + 1) * nb]);
            c[i * n2 + j] = hi
                .iter()
                .zip(hj)
                .filter(|(x, y)| *x + *y > 0.0)
                .map(|(x, y)| (x - y) * (x - y) / (x + y))
                .sum();
        }
    }
    c
}

/// Exact DP (f64) for one shift with trace-back: `(cost, matched)`.
/// `c` is `n1 × n2` row-major; column `j` of the aligned problem is column `(j + shift) % n2` of `c`.
pub fn dp_fixed_start(c: &[f32], n1: usize, n2: usize, shift: usize, tau: f64) -> (f64, usize) {
    if n1 == 0 || n2 == 0 {
        return (tau * (n1 + n2) as f64, 0);
    }
    let cols: Vec<usize> = (0..n2).map(|j| (j + shift) % n2).collect();
    let a = |i: usize, j: usize| c[i * n2 + cols[j]] as f64;
    let mut d = vec![0f64; n1 * n2];
    // link: 1 diagonal (match), 2 vertical (skip shape-1 point), 3 horizontal (skip shape-2 point)
    let mut link = vec![0u8; n1 * n2];
    let a00 = a(0, 0);
    if a00 < tau {
        d[0] = a00;
        link[0] = 1;
    } else {
        d[0] = tau;
        link[0] = 2;
    }
    for j in 1..n2 {
        let t1 = a(0, j) + j as f64 * tau;
        let t3 = d[j - 1] + tau;
        (d[j], link[j]) = if t1 < t3 { (t1, 1) } else { (t3, 3) };
    }
    for i in 1..n1 {
        let t1 = a(i, 0) + i as f64 * tau;
        let t2 = d[(i - 1) * n2] + tau;
        (d[i * n2], link[i * n2]) = if t1 < t2 { (t1, 1) } else { (t2, 2) };
        for j in 1..n2 {
            let t1 = d[(i - 1) * n2 + j - 1] + a(i, j);
            let t2 = d[(i - 1) * n2 + j] + tau;
            let t3 = d[i * n2 + j - 1] + tau;
            (d[i * n2 + j], link[i * n2 + j]) = if t1 <= t2 && t1 <= t3 {
                (t1, 1)
            } else if t2 <= t3 {
                (t2, 2)
            } else {
                (t3, 3)
            };
        }
    }
    let cost = d[n1 * n2 - 1];
    (cost, matched_pairs(&link, n1, n2))
}

/// Trace-back of a DP link table (1 = matched pair, 2 = skip a row, 3 = skip a column) from
/// the last cell: the number of matched pairs on the optimal path.
fn matched_pairs(link: &[u8], n1: usize, n2: usize) -> usize {
    traced_matches(n1, n2, |cell| link[cell])
}

/// [`matched_pairs`] with the link of row-major cell `i·n₂ + j` given by `link`.
#[inline(always)]
fn traced_matches(n1: usize, n2: usize, link: impl Fn(usize) -> u8) -> usize {
    let (mut i, mut j) = (n1 as i64 - 1, n2 as i64 - 1);
    let mut matched = 0;
    while i >= 0 && j >= 0 {
        match link(i as usize * n2 + j as usize) {
            1 => {
                matched += 1;
                i -= 1;
                j -= 1;
            }
            2 => i -= 1,
            _ => j -= 1,
        }
    }
    matched
}

/// Costs of every shift by divide and conquer over shifts (Maes 1990), exact up to rounding.
///
/// All shifts are shortest paths in one grid of corners `(i, k)`, `0 ≤ i ≤ n₁`, `0 ≤ k ≤ 2n₂`
/// (the cost matrix repeated twice side by side): shift `s` runs from corner `(0, s)` to
/// `(n₁, s + n₂)` with diagonal edges `(i, k) → (i+1, k+1)` of weight `A(i, k mod n₂)` and
/// horizontal / vertical edges of weight τ. The reference's boundary (`D(0,0) = min(A(0,0), τ)`)
/// becomes the row-0 weight `min(A(0, k), τ)` for every `k`: for the shift that starts at `k` it
/// is the boundary rule, and for any other shift the cheaper edge never helps (entering row 0 at
/// aligned column `j` through it costs `(j+1)·τ`, which the own start reaches anyway). The weights
/// are then shared by all shifts, so optimal paths of shifts `l < s < r` can be chosen not to
/// cross: the path of `s` lies between those of `l` and `r`, and each level of the bisection
/// over shifts visits about `n₁·n₂` corners, `O(n₁ n₂ log n₂)` in all instead of `O(n₁ n₂²)`.
///
/// Each row is computed in two passes: `g(k) = min(diagonal, vertical) − k·τ` (no dependency
/// between columns, vectorised), then the horizontal moves as a running minimum of `g`, plus
/// `k·τ`. This rounds differently from the direct recurrence (by ~1e-13 here), which is why
/// [`best_shift`] recomputes its candidates with the reference DP.
pub fn all_shift_costs(c: &[f32], n1: usize, n2: usize, tau: f64) -> Vec<f64> {
    if n1 == 0 || n2 == 0 {
        return vec![tau * (n1 + n2) as f64; n2];
    }
    with_workspace(|ws| {
        ws.shift_costs(c, n1, n2, tau);
        ws.costs.clone()
    })
}

thread_local! {
    static WORKSPACE: std::cell::RefCell<Workspace> = std::cell::RefCell::new(Workspace::default());
}

/// Runs `f` with this thread's reused buffers (a fresh set if they are in use).
fn with_workspace<T>(f: impl FnOnce(&mut Workspace) -> T) -> T {
    WORKSPACE.with(|cell| match cell.try_borrow_mut() {
        Ok(mut ws) => f(&mut ws),
        Err(_) => f(&mut Workspace::default()),
    })
}

/// Buffers of the search, reused between calls. The corner grid has `w = 2n₂ + 2` columns:
/// storage column `k + 1` holds corner column `k`, and storage column 0 reads as unreachable.
#[derive(Default)]
struct Workspace {
    /// Diagonal weight into storage column `x` of corner row `i + 1`, row-major `n₁ × w`
    /// (row 0 clipped to τ).
    a2: Vec<f64>,
    d: Vec<f64>,
    /// 1 diagonal, 2 vertical, 3 horizontal, 0 start.
    link: Vec<u8>,
    g: Vec<f64>,
    kt: Vec<f64>,
    /// Column span per corner row of the path of each shift `0..=n₂`, `(n₂ + 1) × (n₁ + 1)`.
    paths: Vec<(u32, u32)>,
    costs: Vec<f64>,
    stack: Vec<(usize, usize)>,
    /// Exact DP: two rows and the links.
    e_prev: Vec<f64>,
    e_cur: Vec<f64>,
    /// The aligned cost row of the exact DP.
    e_row: Vec<f64>,
    e_link: Vec<u8>,
    /// Exact DP in lanes: two rows, the doubled cost row, the links; the candidate shifts.
    l_prev: Vec<[f64; EXACT_LANES]>,
    l_cur: Vec<[f64; EXACT_LANES]>,
    l_row: Vec<f64>,
    l_link: Vec<[u8; EXACT_LANES]>,
    cand: Vec<usize>,
    /// Lane blocks: two rows of `[f64; B]` cells (`B` lanes), flat.
    b_prev: Vec<f64>,
    b_cur: Vec<f64>,
}

/// Candidate shifts of the exact recheck run side by side, this many at a time.
const EXACT_LANES: usize = 4;

/// Shifts computed side by side (one lane each) once the bisection is that narrow.
const MAX_BLOCK: usize = 16;

/// [`Workspace::shift_costs_body`] compiled for AVX2 (4 `f64` lanes instead of 2): the same
/// operations in the same order, so the same bits.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn shift_costs_avx2(ws: &mut Workspace, c: &[f32], n1: usize, n2: usize, tau: f64) {
    ws.shift_costs_body(c, n1, n2, tau);
}

impl Workspace {
    /// The cost of every shift into `self.costs`, with AVX2 where the CPU has it.
    fn shift_costs(&mut self, c: &[f32], n1: usize, n2: usize, tau: f64) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: `shift_costs_avx2` only needs AVX2, which this CPU has (checked just above).
            #[allow(unsafe_code)]
            unsafe {
                shift_costs_avx2(self, c, n1, n2, tau)
            };
            return;
        }
        self.shift_costs_body(c, n1, n2, tau);
    }

    #[inline(always)]
    fn shift_costs_body(&mut self, c: &[f32], n1: usize, n2: usize, tau: f64) {
        let w = 2 * n2 + 2;
        // every entry is written below, so no fill is needed beyond growing the buffer
        self.a2.resize(n1 * w, 0.0);
        for (i, (row, crow)) in self.a2.chunks_exact_mut(w).zip(c.chunks_exact(n2)).enumerate() {
            row[..2].fill(f64::INFINITY);
            let (first, second) = row[2..].split_at_mut(n2);
            for (v, &x) in first.iter_mut().zip(crow) {
                *v = x as f64;
            }
            if i == 0 {
                for v in first.iter_mut() {
                    *v = if *v > tau { tau } else { *v };
                }
            }
            second.copy_from_slice(first);
        }
        self.d.resize((n1 + 1) * w, f64::INFINITY);
        self.link.resize((n1 + 1) * w, 0);
        self.g.resize(w, 0.0);
        self.kt.clear();
        self.kt.extend((0..w).map(|x| x as f64 * tau));
        let np = n1 + 1;
        self.paths.clear();
        self.paths.resize((n2 + 1) * np, (0, 0));
        self.costs.clear();
        self.costs.resize(n2, 0.0);
        // shift 0 over its whole window; shift n₂ is the same path moved by n₂ columns
        self.costs[0] = self.run(n1, n2, tau, 0, None, 0);
        for i in 0..np {
            let (a, b) = self.paths[i];
            self.paths[n2 * np + i] = (a + n2 as u32, b + n2 as u32);
        }
        self.stack.clear();
        self.stack.push((0, n2));
        while let Some((l, r)) = self.stack.pop() {
            if r - l < 2 {
                continue;
            }
            if r - l <= MAX_BLOCK + 1 {
                self.block(n1, n2, tau, l, r);
                continue;
            }
            let m = (l + r) / 2;
            self.costs[m] = self.run(n1, n2, tau, m, Some((l, r)), m);
            self.stack.push((m, r));
            self.stack.push((l, m));
        }
    }

    /// The costs of shifts `l+1..r` in one pass, one lane per shift (8, 12, 16 or 32 lanes,
    /// the fewest that hold them), over the columns between the paths of shifts `l` and `r` (each
    /// lane's optimal path lies there too). No paths: these shifts are not bisected further.
    #[inline(always)]
    fn block(&mut self, n1: usize, n2: usize, tau: f64, l: usize, r: usize) {
        match r - l - 1 {
            0..=8 => self.block_lanes::<8>(n1, n2, tau, l, r),
            9..=12 => self.block_lanes::<12>(n1, n2, tau, l, r),
            13..=16 => self.block_lanes::<16>(n1, n2, tau, l, r),
            _ => self.block_lanes::<32>(n1, n2, tau, l, r),
        }
    }

    #[inline(always)]
    fn block_lanes<const B: usize>(&mut self, n1: usize, n2: usize, tau: f64, l: usize, r: usize) {
        let np = n1 + 1;
        let w = 2 * n2 + 2;
        let inf = f64::INFINITY;
        let lanes = r - l - 1;
        let mut start = [usize::MAX; B];
        for (k, st) in start.iter_mut().enumerate().take(lanes) {
            *st = l + 1 + k;
        }
        // widest row of the window, plus a leading and trailing unreachable cell
        // (row i is read against row i - 1, whose first column may lie further left)
        let mut width = 0;
        let mut prev_lo = self.paths[l * np].0 as usize;
        for i in 0..np {
            let (lo, hi) = (self.paths[l * np + i].0 as usize, self.paths[r * np + i].1 as usize);
            width = width.max(hi + 1 - lo.min(prev_lo));
            prev_lo = lo;
        }
        self.b_prev.clear();
        self.b_prev.resize((width + 2) * B, inf);
        self.b_cur.clear();
        self.b_cur.resize((width + 2) * B, inf);
        let (mut b_prev, _) = self.b_prev.as_chunks_mut::<B>();
        let (mut b_cur, _) = self.b_cur.as_chunks_mut::<B>();
        // row 0: lane k starts at its shift
        let (mut p_lo, mut p_hi) = (self.paths[l * np].0 as usize, self.paths[r * np].1 as usize);
        for k in p_lo..=p_hi {
            let cell = &mut b_prev[k - p_lo + 1];
            for (v, &st) in cell.iter_mut().zip(&start) {
                *v = if k >= st { (k - st) as f64 * tau } else { inf };
            }
        }
        for i in 1..np {
            let (lo, hi) = (self.paths[l * np + i].0 as usize, self.paths[r * np + i].1 as usize);
            // previous row at column k is b_prev[k - p_lo + 1]; beyond p_hi it is unreachable
            // only the cells this row reads beyond the previous row's range
            let end = (hi + 2 - p_lo).min(b_prev.len());
            for cell in b_prev.get_mut(p_hi - p_lo + 2..end).unwrap_or_default() {
                *cell = [inf; B];
            }
            let arow = &self.a2[(i - 1) * w..i * w];
            let mut left = [inf; B];
            for k in lo..=hi {
                let a = arow[k + 1];
                let pd = b_prev[k - p_lo];
                let pu = b_prev[k + 1 - p_lo];
                let cell = &mut b_cur[k - lo + 1];
                for q in 0..B {
                    let t1 = pd[q] + a;
                    let t2 = pu[q] + tau;
                    let g = if t2 < t1 { t2 } else { t1 };
                    let t3 = left[q] + tau;
                    let v = if t3 < g { t3 } else { g };
                    cell[q] = v;
                    left[q] = v;
                }
            }
            b_cur[0] = [inf; B];
            std::mem::swap(&mut b_prev, &mut b_cur);
            p_lo = lo;
            p_hi = hi;
        }
        for (k, &st) in start.iter().enumerate().take(lanes) {
            self.costs[st] = b_prev[st + n2 - p_lo + 1][k];
        }
    }

    /// Shortest path of shift `s` inside the columns between the paths of shifts `between`
    /// (the whole window when `None`); writes its column span per row into path slot `out`.
    #[inline(always)]
    fn run(
        &mut self,
        n1: usize,
        n2: usize,
        tau: f64,
        s: usize,
        between: Option<(usize, usize)>,
        out: usize,
    ) -> f64 {
        let w = 2 * n2 + 2;
        let np = n1 + 1;
        let inf = f64::INFINITY;
        let (mut p_lo, mut p_hi) = (0usize, 0usize);
        for i in 0..=n1 {
            let (lo, hi) = match between {
                Some((l, r)) => (self.paths[l * np + i].0 as usize, self.paths[r * np + i].1 as usize),
                None => (0, n2),
            };
            // storage columns
            let lo = lo.max(s) + 1;
            let hi = hi.min(s + n2) + 1;
            let row = i * w;
            if i == 0 {
                self.d[row + lo] = 0.0;
                self.link[row + lo] = 0;
                let mut v = 0.0;
                for x in lo + 1..=hi {
                    v += tau;
                    self.d[row + x] = v;
                    self.link[row + x] = 3;
                }
            } else {
                let prow = row - w;
                // the previous row outside its range reads as unreachable
                for x in p_hi + 1..=hi {
                    self.d[prow + x] = inf;
                }
                if lo - 1 < p_lo {
                    self.d[prow + lo - 1] = inf;
                }
                let (dp, dc) = self.d.split_at_mut(row);
                let diag = &dp[prow + lo - 1..prow + hi];
                let up = &dp[prow + lo..=prow + hi];
                let a = &self.a2[(i - 1) * w + lo..=(i - 1) * w + hi];
                let kt = &self.kt[lo..=hi];
                let g = &mut self.g[lo..=hi];
                let link = &mut self.link[row + lo..=row + hi];
                for (((((gv, lk), &dg), &u), &av), &t) in
                    g.iter_mut().zip(link.iter_mut()).zip(diag).zip(up).zip(a).zip(kt)
                {
                    let t1 = dg + av;
                    let t2 = u + tau;
                    let diag_wins = t1 <= t2;
                    *gv = (if diag_wins { t1 } else { t2 }) - t;
                    *lk = if diag_wins { 1 } else { 2 };
                }
                // running minimum (the only dependency between columns) and back to costs; a
                // cell whose minimum came from its left is a horizontal move
                let cur = &mut dc[lo..=hi];
                let mut h = inf;
                for (((dv, lk), &gv), &t) in cur.iter_mut().zip(link.iter_mut()).zip(g.iter()).zip(kt) {
                    // branch-free: `from_left` is data-dependent and unpredictable
                    let from_left = u8::from(h < gv);
                    h = if gv < h { gv } else { h }; // a plain `minsd` (no NaN here)
                    *lk |= 3 * from_left; // 1 or 2 from the first pass, 3 = horizontal
                    *dv = h + t;
                }
            }
            p_lo = lo;
            p_hi = hi;
        }
        let end = s + n2 + 1;
        let cost = self.d[n1 * w + end];
        // trace back, recording the corner-column span per row
        let path = &mut self.paths[out * np..(out + 1) * np];
        for p in path.iter_mut() {
            *p = (u32::MAX, 0);
        }
        // branch-free steps: the link sequence is data-dependent, a `match` mispredicts
        let (mut i, mut x) = (n1, end);
        loop {
            let k = (x - 1) as u32;
            let e = &mut path[i];
            e.0 = e.0.min(k);
            e.1 = e.1.max(k);
            let l = self.link[i * w + x];
            if l == 0 {
                break;
            }
            i -= usize::from(l != 3); // 1 diagonal, 2 vertical
            x -= usize::from(l & 1 == 1); // 1 diagonal, 3 horizontal
        }
        cost
    }

    /// [`dp_fixed_start`] with reused buffers: the same operations in the same order, so the
    /// same `(cost, matched)` to the bit. (By anti-diagonals, which would run several cells at
    /// once, it measured 36 µs against 21 µs this way: the gather of the skewed costs and the
    /// short diagonals cost more than the chain of horizontal moves saves.)
    #[inline(always)]
    fn exact(&mut self, c: &[f32], n1: usize, n2: usize, shift: usize, tau: f64) -> (f64, usize) {
        self.e_prev.resize(n2, 0.0);
        self.e_cur.resize(n2, 0.0);
        self.e_row.resize(n2, 0.0);
        self.e_link.resize(n1 * n2, 0);
        // row i of the aligned problem: columns shift.., then ..shift, as f64
        let fill = |row: &mut [f64], i: usize| {
            let (tail, head) = c[i * n2..(i + 1) * n2].split_at(shift);
            let (r_head, r_tail) = row.split_at_mut(head.len());
            for (v, &x) in r_head.iter_mut().zip(head) {
                *v = x as f64;
            }
            for (v, &x) in r_tail.iter_mut().zip(tail) {
                *v = x as f64;
            }
        };
        fill(&mut self.e_row, 0);
        {
            let (prev, a) = (&mut self.e_prev, &self.e_row);
            let link = &mut self.e_link[..n2];
            (prev[0], link[0]) = if a[0] < tau { (a[0], 1) } else { (tau, 2) };
            for j in 1..n2 {
                let t1 = a[j] + j as f64 * tau;
                let t3 = prev[j - 1] + tau;
                (prev[j], link[j]) = if t1 < t3 { (t1, 1) } else { (t3, 3) };
            }
        }
        for i in 1..n1 {
            fill(&mut self.e_row, i);
            let (prev, cur, a) = (&self.e_prev[..n2], &mut self.e_cur[..n2], &self.e_row[..n2]);
            let link = &mut self.e_link[i * n2..(i + 1) * n2];
            let t1 = a[0] + i as f64 * tau;
            let t2 = prev[0] + tau;
            (cur[0], link[0]) = if t1 < t2 { (t1, 1) } else { (t2, 2) };
            let mut left = cur[0];
            for j in 1..n2 {
                // the reference's choice (ties: diagonal, then vertical), without branches
                let t1 = prev[j - 1] + a[j];
                let t2 = prev[j] + tau;
                let t3 = left + tau;
                let vertical = t2 < t1;
                let m12 = if vertical { t2 } else { t1 };
                let horizontal = t3 < m12;
                let v = if horizontal { t3 } else { m12 };
                link[j] = if horizontal { 3 } else { 1 + u8::from(vertical) };
                cur[j] = v;
                left = v;
            }
            std::mem::swap(&mut self.e_prev, &mut self.e_cur);
        }
        let cost = self.e_prev[n2 - 1];
        (cost, matched_pairs(&self.e_link, n1, n2))
    }

    /// [`Workspace::exact`] for up to [`EXACT_LANES`] shifts at once, one lane each (a lane per
    /// shift runs exactly the operations of `exact`, so the same bits): the chain of horizontal
    /// moves along a row bounds the speed of one shift, and independent lanes share it.
    /// Unused lanes repeat the first shift. `(cost, matched)` per lane.
    #[inline(always)]
    fn exact_lanes(
        &mut self,
        c: &[f32],
        n1: usize,
        n2: usize,
        shifts: &[usize],
        tau: f64,
    ) -> [(f64, usize); EXACT_LANES] {
        const L: usize = EXACT_LANES;
        let mut sh = [shifts[0]; L];
        for (d, &s) in sh.iter_mut().zip(shifts) {
            *d = s;
        }
        self.l_prev.resize(n2, [0.0; L]);
        self.l_cur.resize(n2, [0.0; L]);
        self.l_link.resize(n1 * n2, [0; L]);
        self.l_row.resize(2 * n2, 0.0);
        // row i of the cost matrix twice, as f64: lane q reads its aligned row at offset sh[q]
        let fill = |d2: &mut [f64], i: usize| {
            let row = &c[i * n2..(i + 1) * n2];
            let (first, second) = d2.split_at_mut(n2);
            for (v, &x) in first.iter_mut().zip(row) {
                *v = x as f64;
            }
            second.copy_from_slice(first);
        };
        fill(&mut self.l_row, 0);
        {
            let a: [&[f64]; L] = std::array::from_fn(|q| &self.l_row[sh[q]..sh[q] + n2]);
            let (prev, link) = (&mut self.l_prev, &mut self.l_link[..n2]);
            for q in 0..L {
                (prev[0][q], link[0][q]) = if a[q][0] < tau { (a[q][0], 1) } else { (tau, 2) };
            }
            for j in 1..n2 {
                for q in 0..L {
                    let t1 = a[q][j] + j as f64 * tau;
                    let t3 = prev[j - 1][q] + tau;
                    (prev[j][q], link[j][q]) = if t1 < t3 { (t1, 1) } else { (t3, 3) };
                }
            }
        }
        for i in 1..n1 {
            fill(&mut self.l_row, i);
            let a: [&[f64]; L] = std::array::from_fn(|q| &self.l_row[sh[q]..sh[q] + n2]);
            let (prev, cur) = (&self.l_prev[..n2], &mut self.l_cur[..n2]);
            let link = &mut self.l_link[i * n2..(i + 1) * n2];
            let mut left = [0f64; L];
            for q in 0..L {
                let t1 = a[q][0] + i as f64 * tau;
                let t2 = prev[0][q] + tau;
                (cur[0][q], link[0][q]) = if t1 < t2 { (t1, 1) } else { (t2, 2) };
                left[q] = cur[0][q];
            }
            for j in 1..n2 {
                let (pd, pu) = (prev[j - 1], prev[j]);
                let av: [f64; L] = std::array::from_fn(|q| a[q][j]);
                let mut v = [0f64; L];
                let mut lk = [0u8; L];
                for q in 0..L {
                    // as in `exact`
                    let t1 = pd[q] + av[q];
                    let t2 = pu[q] + tau;
                    let t3 = left[q] + tau;
                    let vertical = t2 < t1;
                    let m12 = if vertical { t2 } else { t1 };
                    let horizontal = t3 < m12;
                    v[q] = if horizontal { t3 } else { m12 };
                    lk[q] = if horizontal { 3 } else { 1 + u8::from(vertical) };
                }
                cur[j] = v;
                link[j] = lk;
                left = v;
            }
            std::mem::swap(&mut self.l_prev, &mut self.l_cur);
        }
        std::array::from_fn(|q| (self.l_prev[n2 - 1][q], traced_matches(n1, n2, |cell| self.l_link[cell][q])))
    }

    /// [`best_shift`]'s search: `(cost, shift, matched)`.
    #[inline(always)]
    fn best_body(&mut self, c: &[f32], n1: usize, n2: usize, tau: f64) -> (f64, usize, usize) {
        self.shift_costs_body(c, n1, n2, tau);
        let min = self.costs.iter().fold(f64::INFINITY, |m, &v| m.min(v));
        let slack = 1e-9 * (1.0 + min.abs());
        let mut best = (f64::INFINITY, 0, 0);
        let mut cand = std::mem::take(&mut self.cand);
        cand.clear();
        cand.extend((0..n2).filter(|&s| self.costs[s] <= min + slack));
        if let [s] = cand[..] {
            // the usual case; one shift alone measured 19 µs against 31 µs for a lane group
            let (cost, m) = self.exact(c, n1, n2, s, tau);
            best = (cost, s, m);
        } else {
            // shifts in ascending order, so a tie keeps the lowest
            for group in cand.chunks(EXACT_LANES) {
                let res = self.exact_lanes(c, n1, n2, group, tau);
                for (&s, &(cost, m)) in group.iter().zip(&res) {
                    if cost < best.0 {
                        best = (cost, s, m);
                    }
                }
            }
        }
        self.cand = cand;
        best
    }

    /// [`Workspace::best_body`], with AVX2 where the CPU has it.
    fn best(&mut self, c: &[f32], n1: usize, n2: usize, tau: f64) -> (f64, usize, usize) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: `best_avx2` only needs AVX2, which this CPU has (checked just above).
            #[allow(unsafe_code)]
            return unsafe { best_avx2(self, c, n1, n2, tau) };
        }
        self.best_body(c, n1, n2, tau)
    }
}

/// The best shift for the cost matrix `c` (`n1 × n2`): `(cost, shift, matched)`, exact (f64):
/// the shifts within 1e-9 (relative) of the smallest [`all_shift_costs`] value are recomputed
/// with the reference DP, and the lowest cost wins (ties: the lowest shift).
pub fn best_shift(c: &[f32], n1: usize, n2: usize, tau: f64) -> (f64, usize, usize) {
    if n1 == 0 || n2 == 0 {
        return (tau * (n1 + n2) as f64, 0, 0);
    }
    with_workspace(|ws| ws.best(c, n1, n2, tau))
}

/// [`Workspace::best_body`] compiled for AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn best_avx2(ws: &mut Workspace, c: &[f32], n1: usize, n2: usize, tau: f64) -> (f64, usize, usize) {
    ws.best_body(c, n1, n2, tau)
}

/// Reference search: every shift with the exact DP (slow; used to check the fast path).
pub fn best_shift_plain(c: &[f32], n1: usize, n2: usize, tau: f64) -> (f64, usize, usize) {
    let mut best = (f64::INFINITY, 0, 0);
    for s in 0..n2 {
        let (cost, m) = dp_fixed_start(c, n1, n2, s, tau);
        if cost < best.0 {
            best = (cost, s, m);
        }
    }
    best
}

/// Matching cost of shape `a` against shape `b` (minimised over start points, and over mirroring
/// when `p.mirror`).
pub fn shape_distance(
    a: &IdscDescriptor,
    b: &IdscDescriptor,
    p: &MatchParams,
) -> Result<MatchResult, PostureError> {
    let c = cost_matrix(a, b)?;
    let (cost, shift, matched) = best_shift(&c, a.n_points(), b.n_points(), p.occlusion_penalty);
    let mut res = MatchResult { cost, shift, matched, mirrored: false };
    if p.mirror {
        let bm = b.mirrored();
        let c = cost_matrix(a, &bm)?;
        let (cost, shift, matched) = best_shift(&c, a.n_points(), bm.n_points(), p.occlusion_penalty);
        if cost < res.cost {
            res = MatchResult { cost, shift, matched, mirrored: true };
        }
    }
    Ok(res)
}

/// All-pairs matching costs `d[q * n + x]` = cost of query `q` against `x` (diagonal 0), computed
/// on `threads` threads (1 = the calling thread only).
pub fn distance_matrix(
    descs: &[IdscDescriptor],
    p: &MatchParams,
    threads: usize,
) -> Result<Vec<f64>, PostureError> {
    let n = descs.len();
    let mirrors: Vec<IdscDescriptor> =
        if p.mirror { descs.iter().map(|d| d.mirrored()).collect() } else { Vec::new() };
    let row = |q: usize| -> Result<Vec<f64>, PostureError> {
        let mut out = vec![0.0; n];
        for x in 0..n {
            if x == q {
                continue;
            }
            let c = cost_matrix(&descs[q], &descs[x])?;
            let mut best = best_shift(&c, descs[q].n_points(), descs[x].n_points(), p.occlusion_penalty).0;
            if p.mirror {
                let c = cost_matrix(&descs[q], &mirrors[x])?;
                best = best
                    .min(best_shift(&c, descs[q].n_points(), mirrors[x].n_points(), p.occlusion_penalty).0);
            }
            out[x] = best;
        }
        Ok(out)
    };
    let threads = threads.clamp(1, n.max(1));
    let mut rows: Vec<Option<Result<Vec<f64>, PostureError>>> = (0..n).map(|_| None).collect();
    if threads == 1 {
        for (q, r) in rows.iter_mut().enumerate() {
            *r = Some(row(q));
        }
    } else {
        std::thread::scope(|s| {
            let row = &row;
            let chunks: Vec<_> = rows.chunks_mut(n.div_ceil(threads)).enumerate().collect();
            let size = n.div_ceil(threads);
            for (ci, chunk) in chunks {
                s.spawn(move || {
                    for (k, r) in chunk.iter_mut().enumerate() {
                        *r = Some(row(ci * size + k));
                    }
                });
            }
        });
    }
    let mut d = Vec::with_capacity(n * n);
    for r in rows {
        match r {
            Some(Ok(v)) => d.extend(v),
            Some(Err(e)) => return Err(e),
            None => return Err(PostureError::InvalidParam("distance row not computed".into())),
        }
    }
    Ok(d)
}

/// Retrieval scores of a distance matrix.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RetrievalReport {
    pub n_shapes: usize,
    /// Kimia row: for rank k = 1…10, the number of queries whose k-th nearest other shape is of the
    /// query's class.
    pub top_k: Vec<usize>,
    pub top_k_sum: usize,
    /// Mean over queries of (same-class shapes among the 2×class-size nearest, query included) /
    /// class size, in percent.
    pub bullseye_percent: f64,
    /// Leave-one-out nearest-neighbour accuracy, percent.
    pub nn1_percent: f64,
}

/// Computes [`RetrievalReport`] from `d[q * n + x]` and class labels (ties in distance broken by index).
pub fn retrieval_report(d: &[f64], labels: &[usize], k_max: usize) -> Result<RetrievalReport, PostureError> {
    let n = labels.len();
    if d.len() != n * n || n < 2 {
        return Err(PostureError::InvalidParam(format!("distance matrix {} for {} labels", d.len(), n)));
    }
    let mut top_k = vec![0usize; k_max];
    let mut bull = 0.0;
    let mut nn1 = 0usize;
    for q in 0..n {
        let class_size = labels.iter().filter(|&&l| l == labels[q]).count();
        let mut others: Vec<usize> = (0..n).filter(|&x| x != q).collect();
        others.sort_by(|&x, &y| d[q * n + x].total_cmp(&d[q * n + y]).then(x.cmp(&y)));
        for (k, &x) in others.iter().take(k_max).enumerate() {
            if labels[x] == labels[q] {
                top_k[k] += 1;
            }
        }
        if labels[others[0]] == labels[q] {
            nn1 += 1;
        }
        // bullseye: query itself counts as its own first neighbour
        let hits = 1 + others.iter().take(2 * class_size - 1).filter(|&&x| labels[x] == labels[q]).count();
        bull += hits as f64 / class_size as f64;
    }
    let top_k_sum = top_k.iter().sum();
    Ok(RetrievalReport {
        n_shapes: n,
        top_k,
        top_k_sum,
        bullseye_percent: 100.0 * bull / n as f64,
        nn1_percent: 100.0 * nn1 as f64 / n as f64,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lcg_matrix(n1: usize, n2: usize, seed: u64) -> Vec<f32> {
        let mut s = seed;
        (0..n1 * n2)
            .map(|_| {
                s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                ((s >> 40) as f32 / (1u64 << 24) as f32) * 1.5
            })
            .collect()
    }

    #[test]
    fn fast_search_equals_plain_search() {
        for (seed, n1, n2) in [(1u64, 30, 30), (2, 40, 37), (3, 13, 20), (4, 100, 100)] {
            let c = lcg_matrix(n1, n2, seed);
            let a = best_shift(&c, n1, n2, 0.6);
            let b = best_shift_plain(&c, n1, n2, 0.6);
            assert!((a.0 - b.0).abs() < 1e-9, "{a:?} vs {b:?}");
        }
    }

    #[test]
    fn divide_and_conquer_equals_every_fixed_start() {
        let mut cases: Vec<(Vec<f32>, usize, usize)> = Vec::new();
        for (seed, n1, n2) in
            [(5u64, 30, 30), (6, 41, 37), (7, 13, 20), (8, 20, 13), (9, 100, 100), (10, 1, 5)]
        {
            cases.push((lcg_matrix(n1, n2, seed), n1, n2));
        }
        // ties everywhere: constant and 0/1 matrices, and cheap rows (most moves are skips)
        cases.push((vec![0.3; 24 * 24], 24, 24));
        cases.push(((0..25 * 25).map(|k| ((k * 7) % 3) as f32 * 0.5).collect(), 25, 25));
        cases.push((lcg_matrix(30, 30, 11).iter().map(|v| v * 4.0).collect(), 30, 30));
        for (c, n1, n2) in &cases {
            let costs = all_shift_costs(c, *n1, *n2, 0.6);
            for (s, &v) in costs.iter().enumerate() {
                let exact = dp_fixed_start(c, *n1, *n2, s, 0.6).0;
                assert!((v - exact).abs() < 1e-9, "{n1}x{n2} shift {s}: {v} vs {exact}");
            }
            let a = best_shift(c, *n1, *n2, 0.6);
            assert_eq!(a, best_shift_plain(c, *n1, *n2, 0.6));
        }
    }

    #[test]
    fn cost_matrix_equals_the_direct_formula() {
        let p = super::super::IdscParams::default();
        let descs: Vec<_> = super::super::shapes::assorted(96)
            .iter()
            .map(|m| super::super::idsc::describe(m, &p).unwrap())
            .collect();
        let mut worst = 0f32;
        for a in &descs {
            for b in &descs {
                let fast = cost_matrix(a, b).unwrap();
                let direct = cost_matrix_direct(a, b);
                for (x, y) in fast.iter().zip(&direct) {
                    worst = worst.max((x - y).abs());
                }
            }
        }
        // f32 sums of ~30 terms of size ≤ 1 (each rounded to 6e-8 relative)
        assert!(worst < 2e-6, "largest difference {worst:e}");
    }

    /// The AVX2 builds give the same bits as the portable ones (skipped on CPUs without AVX2).
    #[cfg(target_arch = "x86_64")]
    #[test]
    #[allow(unsafe_code)]
    fn avx2_paths_give_the_same_bits() {
        if !std::arch::is_x86_feature_detected!("avx2") {
            eprintln!("no AVX2 on this CPU: nothing to compare");
            return;
        }
        let p = super::super::IdscParams::default();
        let descs: Vec<_> = super::super::shapes::assorted(96)
            .iter()
            .map(|m| super::super::idsc::describe(m, &p).unwrap())
            .collect();
        for a in &descs {
            for b in &descs {
                let (n1, n2) = (a.n_points(), b.n_points());
                let (mut c1, mut c2) = (vec![0f32; n1 * n2], vec![0f32; n1 * n2]);
                cost_matrix_body(a, b, &mut c1);
                // SAFETY: AVX2 is present (checked above).
                unsafe { cost_matrix_avx2(a, b, &mut c2) };
                assert!(c1.iter().zip(&c2).all(|(x, y)| x.to_bits() == y.to_bits()));
                let mut w1 = Workspace::default();
                let mut w2 = Workspace::default();
                w1.shift_costs_body(&c1, n1, n2, 0.6);
                // SAFETY: as above.
                unsafe { shift_costs_avx2(&mut w2, &c1, n1, n2, 0.6) };
                assert!(w1.costs.iter().zip(&w2.costs).all(|(x, y)| x.to_bits() == y.to_bits()));
                // the whole search, with the exact recheck (one shift or lanes)
                let r1 = w1.best_body(&c1, n1, n2, 0.6);
                // SAFETY: as above.
                let r2 = unsafe { best_avx2(&mut w2, &c1, n1, n2, 0.6) };
                assert_eq!((r1.0.to_bits(), r1.1, r1.2), (r2.0.to_bits(), r2.1, r2.2));
            }
        }
    }

    #[test]
    fn exact_lanes_equal_the_reference_dp() {
        for (seed, n1, n2, shifts) in [
            (31u64, 30, 30, vec![0usize, 1, 29]),
            (32, 41, 37, vec![5, 6, 7, 36]),
            (33, 1, 5, vec![4]),
            (34, 7, 1, vec![0, 0]),
            (35, 100, 100, vec![3, 50, 51, 99]),
        ] {
            let c = lcg_matrix(n1, n2, seed);
            let got = with_workspace(|ws| ws.exact_lanes(&c, n1, n2, &shifts, 0.6));
            for (q, &s) in shifts.iter().enumerate() {
                assert_eq!(got[q], dp_fixed_start(&c, n1, n2, s, 0.6), "lane {q}, shift {s}");
            }
        }
    }

    #[test]
    fn reused_exact_dp_equals_reference_dp() {
        for (seed, n1, n2) in [(21u64, 30, 30), (22, 41, 37), (23, 1, 5), (24, 7, 1), (25, 100, 100)] {
            let c = lcg_matrix(n1, n2, seed);
            with_workspace(|ws| {
                for s in 0..n2 {
                    let (a, m) = ws.exact(&c, n1, n2, s, 0.6);
                    let (b, mb) = dp_fixed_start(&c, n1, n2, s, 0.6);
                    assert_eq!((a.to_bits(), m), (b.to_bits(), mb), "{n1}x{n2} shift {s}");
                }
            });
        }
    }

    #[test]
    fn identical_shapes_cost_zero() {
        let c = vec![0.0f32, 1.0, 1.0, 1.0, 0.0, 1.0, 1.0, 1.0, 0.0];
        assert_eq!(best_shift(&c, 3, 3, 0.6), (0.0, 0, 3));
    }

    #[test]
    fn retrieval_report_perfect() {
        let labels = [0, 0, 1, 1];
        let mut d = vec![0.0; 16];
        for q in 0..4 {
            for x in 0..4 {
                d[q * 4 + x] = if labels[q] == labels[x] { 1.0 } else { 5.0 };
            }
        }
        let r = retrieval_report(&d, &labels, 2).unwrap();
        assert_eq!(r.top_k, vec![4, 0]);
        assert!((r.bullseye_percent - 100.0).abs() < 1e-12);
    }
}
