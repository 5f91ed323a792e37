//! Where the time of one IDSC match goes, on 200 fixed Kimia-99 pairs (n = 100): the χ² cost
//! matrix against the dense direct formula, the divide-and-conquer search over all shifts
//! (`all_shift_costs`), the full `best_shift` (search plus the exact recheck), the plain
//! reference search (`best_shift_plain`), one exact DP for a single shift, and how flat the cost
//! over shifts is (why bounds per interval of shifts cannot prune).
//!
//! Run: `cargo bench --bench matching_split` (release; figures: BENCHMARKS.md, "Hand-posture
//! recognition"). Each figure is the fastest of 7 rounds: the machine is shared, and load only
//! ever adds time. Needs the Kimia-99 set (README, "Data sets"); says so and exits without it.
#![allow(clippy::unwrap_used)]

use std::hint::black_box;
use std::time::Instant;

use graspdb::public_data::{images, KIMIA99};
use graspdb::recognition::posture::idsc::IdscDescriptor;
use graspdb::recognition::posture::{idsc, matching, IdscParams};

const TAU: f64 = 0.6;
const ROUNDS: usize = 7;

/// The cost matrix as first written (χ² over all bins in `[f32; 8]` chunks, no shared-bin
/// form): the comparison for `matching::cost_matrix`.
fn cost_matrix_dense(a: &IdscDescriptor, b: &IdscDescriptor) -> Vec<f32> {
    let (n1, n2, nb) = (a.n_points(), b.n_points(), a.n_bins());
    let mut c = vec![0f32; n1 * n2];
    for i in 0..n1 {
        let hi = &a.hist[i * nb..(i + 1) * nb];
        for j in 0..n2 {
            let hj = &b.hist[j * nb..(j + 1) * nb];
            let mut acc = [0f32; 8];
            for (x8, y8) in hi.chunks_exact(8).zip(hj.chunks_exact(8)) {
                for l in 0..8 {
                    let s = x8[l] + y8[l];
                    let d = x8[l] - y8[l];
                    acc[l] += d * d / s.max(1e-30);
                }
            }
            c[i * n2 + j] = acc.iter().sum();
        }
    }
    c
}

/// Seconds per item of the fastest of [`ROUNDS`] rounds over `items`.
fn fastest<T>(items: &[T], f: impl Fn(&T)) -> f64 {
    (0..ROUNDS)
        .map(|_| {
            let t = Instant::now();
            for x in items {
                f(x);
            }
            t.elapsed().as_secs_f64() / items.len() as f64
        })
        .fold(f64::INFINITY, f64::min)
}

fn main() {
    let Some(dir) = KIMIA99.or_skip() else { return };
    let (_, masks) = images::kimia99(&dir).unwrap();
    let p = IdscParams::default();
    let descs: Vec<_> = masks.iter().map(|m| idsc::describe(m, &p).unwrap()).collect();
    let pairs: Vec<(usize, usize)> = (0..200).map(|k| (k * 5 % 99, (k * 7 + 3) % 99)).collect();
    let n = descs[0].n_points();
    let mats: Vec<Vec<f32>> =
        pairs.iter().map(|&(a, b)| matching::cost_matrix(&descs[a], &descs[b]).unwrap()).collect();

    let t_dense = fastest(&pairs, |&(a, b)| {
        black_box(cost_matrix_dense(&descs[a], &descs[b]));
    });
    let t_cost = fastest(&pairs, |&(a, b)| {
        black_box(matching::cost_matrix(&descs[a], &descs[b]).unwrap());
    });
    let t_all = fastest(&mats, |c| {
        black_box(matching::all_shift_costs(c, n, n, TAU));
    });
    let t_best = fastest(&mats, |c| {
        black_box(matching::best_shift(c, n, n, TAU));
    });
    let t_plain = fastest(&mats, |c| {
        black_box(matching::best_shift_plain(c, n, n, TAU));
    });
    let t_exact = fastest(&mats, |c| {
        let shift = c.as_ptr() as usize / 4 % n;
        black_box(matching::dp_fixed_start(c, n, n, shift, TAU));
    });
    println!("{} pairs of Kimia-99 shapes, n = {n}, fastest of {ROUNDS} rounds, one thread:", pairs.len());
    println!(
        "  cost matrix: shared-bin form {:.1} us, dense direct formula {:.1} us",
        t_cost * 1e6,
        t_dense * 1e6
    );
    println!(
        "  shift search: divide and conquer {:.1} us, best_shift (with the exact recheck) {:.1} us, plain reference {:.1} us",
        t_all * 1e6,
        t_best * 1e6,
        t_plain * 1e6
    );
    println!("  one exact DP for a single shift: {:.1} us", t_exact * 1e6);

    // how often the exact recheck runs, and how flat the cost over shifts is
    let (mut ties, mut flat) = (0usize, 0usize);
    for c in &mats {
        let costs = matching::all_shift_costs(c, n, n, TAU);
        let min = costs.iter().fold(f64::INFINITY, |m, &v| m.min(v));
        flat += costs.iter().filter(|&&v| v <= 1.05 * min).count();
        ties += costs.iter().filter(|&&v| v <= min + 1e-9 * (1.0 + min.abs())).count();
    }
    println!(
        "  {:.2} shifts per match tie the lowest cost within 1e-9 (the exact recheck's candidates); {:.1} of {n} lie within 5 % of it",
        ties as f64 / mats.len() as f64,
        flat as f64 / mats.len() as f64
    );
    let (mut union, mut both) = (0u64, 0u64);
    for &(a, b) in &pairs {
        for i in 0..n {
            for j in 0..n {
                for (x, y) in descs[a].point_hist(i).iter().zip(descs[b].point_hist(j)) {
                    union += u64::from(*x > 0.0 || *y > 0.0);
                    both += u64::from(*x > 0.0 && *y > 0.0);
                }
            }
        }
    }
    let cells = (pairs.len() * n * n) as f64;
    println!(
        "  per pair of points: {:.1} of {} bins non-zero in either histogram, {:.1} in both",
        union as f64 / cells,
        descs[0].n_bins(),
        both as f64 / cells
    );
}
