//! A small Levenberg–Marquardt loop shared by the point and pose refinements.

use nalgebra::{DMatrix, DVector};

/// Outcome of [`minimise`].
pub(crate) struct LmOutcome<S> {
    pub state: S,
    pub iterations: usize,
}

/// Minimise `½‖r(x)‖²`. `eval` returns the residual vector and its Jacobian with respect to a local
/// increment (or `None` when the state is invalid, e.g. a point behind a camera); `retract` applies an
/// increment to a state. Marquardt's diagonal scaling; stops on a tiny step or tiny relative decrease.
pub(crate) fn minimise<S, E, R>(start: S, max_iterations: usize, eval: E, retract: R) -> Option<LmOutcome<S>>
where
    S: Clone,
    E: Fn(&S) -> Option<(DVector<f64>, DMatrix<f64>)>,
    R: Fn(&S, &DVector<f64>) -> S,
{
    let (mut r, mut j) = eval(&start)?;
    let mut state = start;
    let mut cost = r.norm_squared();
    let mut lambda = 1e-3;
    let mut iterations = 0;
    while iterations < max_iterations {
        iterations += 1;
        let jt = j.transpose();
        let h = &jt * &j;
        let g = &jt * &r;
        if g.amax() < 1e-15 {
            break;
        }
        let mut improved = false;
        while lambda < 1e12 {
            let mut a = h.clone();
            for k in 0..a.nrows() {
                a[(k, k)] += lambda * h[(k, k)].max(1e-12);
            }
            let Some(step) = a.cholesky().map(|c| c.solve(&(-&g))) else {
                lambda *= 10.0;
                continue;
            };
            let candidate = retract(&state, &step);
            match eval(&candidate) {
                Some((r2, j2)) if r2.norm_squared() <= cost => {
                    let new_cost = r2.norm_squared();
                    let relative = (cost - new_cost) / cost.max(1e-300);
                    state = candidate;
                    r = r2;
                    j = j2;
                    cost = new_cost;
                    lambda = (lambda / 10.0).max(1e-12);
                    improved = true;
                    if step.amax() < 1e-14 || relative < 1e-15 {
                        return Some(LmOutcome { state, iterations });
                    }
                    break;
                }
                _ => lambda *= 10.0,
            }
        }
        if !improved {
            break;
        }
    }
    Some(LmOutcome { state, iterations })
}
