//! Fits of a few model parameters with box bounds: Levenberg-Marquardt (the
//! crate's solver, [`crate::sim::solve`], with this module's settings), a
//! one-parameter bracketing search, and confidence intervals from the
//! Gauss-Newton covariance s² (JᵀJ)⁻¹, s² = SSE/(N - k).

use crate::sim::solve::{self, Damping, LmOptions, LmStop};
use nalgebra::DMatrix;

/// A finished fit.
#[derive(Clone, Debug, PartialEq)]
pub struct FitResult {
    /// Fitted parameters.
    pub x: Vec<f64>,
    /// Sum of squared residuals at `x`.
    pub sse: f64,
    /// Number of residuals.
    pub n: usize,
    /// Half-widths of the 95% confidence intervals (1.96 standard errors);
    /// infinite where the data do not determine a parameter.
    pub ci95: Vec<f64>,
    /// Residual evaluations spent.
    pub evals: usize,
}

/// The settings of [`fit_bounded`]: forward differences of 1% of
/// each parameter's scale, λ from 1e-3 (divided by 3 after an accepted
/// step, down to 1e-9; times 4 after a rejected one; a fit gives up at
/// 1e8), and it stops at a step that moves no parameter by more than 1e-6
/// of its scale, or after an accepted step that gains less than 1e-4 of the
/// SSE (far inside the confidence interval, which is ΔSSE ≈ 4 s²) or moves
/// no parameter by more than 1e-3 of its scale.
///
/// From [`SECANT_FROM`] parameters on, the Jacobian between difference
/// Jacobians is updated by secants ([`solve::Secant`], a difference
/// Jacobian at least every `k` iterations): each simulation the fit saves
/// is one of the k + 1 a difference Jacobian costs. The solve still ends
/// only on a rule met with a difference Jacobian, and the interval comes
/// from one.
pub fn fit_options(max_iter: usize, k: usize) -> LmOptions {
    LmOptions {
        max_iterations: max_iter,
        difference_step: 0.01,
        exact_difference_step: false,
        final_jacobian: true,
        damping: Damping {
            initial: 1e-3,
            accept: (1.0, 3.0),
            floor: 1e-9,
            reject: 4.0,
            singular: 10.0,
            max: 1e8,
            max_trials: usize::MAX,
            min_diagonal: 1e-12,
        },
        prior: None,
        secant: (k >= SECANT_FROM).then_some(solve::Secant { refresh: k }),
        stop: LmStop {
            residual: 0.0,
            trial_step: 1e-6,
            accepted_step: 1e-3,
            relative_gain: 1e-4,
            absolute_gain: 0.0,
        },
    }
}

/// Fits of at least this many parameters update their Jacobian by secants
/// ([`fit_options`]). Below it a difference Jacobian costs at most four
/// simulations, and a fit of one to three parameters (every single
/// library effect but the per-chamber and per-cable ones, and most
/// pairs) takes the plain difference solve.
pub const SECANT_FROM: usize = 4;

/// A residual whose evaluations are independent of each other (a
/// simulation each): a difference Jacobian's k points are evaluated at once
/// on the current rayon pool, each as it would be alone.
struct Independent<F>(F);

impl<F: Fn(&[f64]) -> Option<Vec<f64>> + Sync> solve::LeastSquares for Independent<F> {
    fn outputs(&mut self, x: &[f64]) -> Option<Vec<f64>> {
        (self.0)(x)
    }

    fn outputs_many(&mut self, xs: &[Vec<f64>]) -> Vec<Option<Vec<f64>>> {
        use rayon::prelude::*;
        let f = &self.0;
        xs.par_iter().map(|x| f(x)).collect()
    }
}

/// Minimise |r(x)|² from `x0` inside `bounds`, with `scale` the typical size
/// of each parameter, by the crate's bounded Levenberg-Marquardt
/// ([`crate::sim::solve::levenberg_marquardt`] with [`fit_options`]).
/// `residual` returns `None` where the model cannot be evaluated (e.g. the
/// simulation diverged), which the search treats as a worse point; `None`
/// when it cannot be evaluated at the start or at a Jacobian's difference
/// step. The evaluations of a difference Jacobian run at once on the
/// current rayon pool (the global one outside any): the result is the same
/// bit for bit on any number of threads.
pub fn fit_bounded(
    residual: impl Fn(&[f64]) -> Option<Vec<f64>> + Sync,
    x0: &[f64],
    bounds: &[(f64, f64)],
    scale: &[f64],
    max_iter: usize,
) -> Option<FitResult> {
    let out = solve::levenberg_marquardt(
        &mut Independent(residual),
        x0,
        bounds,
        scale,
        &fit_options(max_iter, x0.len()),
    )
    .ok()?;
    let n = out.residual.len();
    let ci95 = confidence(&out.jacobian, out.sse, n);
    Some(FitResult {
        x: out.x,
        sse: out.sse,
        n,
        ci95,
        evals: out.evaluations,
    })
}

/// 95% half-widths from J at the optimum. A parameter the residual does not
/// depend on (a column of zeros, e.g. a cable never pulled) gets an infinite
/// interval, and the others are computed without it, so that one such
/// parameter does not leave every other one undetermined too.
pub fn confidence(jac: &DMatrix<f64>, sse: f64, n: usize) -> Vec<f64> {
    let k = jac.ncols();
    let dof = n.saturating_sub(k).max(1) as f64;
    let s2 = sse / dof;
    let a = jac.transpose() * jac;
    let max_diag = (0..k).map(|i| a[(i, i)]).fold(0.0, f64::max);
    let live: Vec<usize> = (0..k)
        .filter(|&i| a[(i, i)] > 1e-14 * max_diag && a[(i, i)] > 0.0)
        .collect();
    let mut out = vec![f64::INFINITY; k];
    if live.is_empty() {
        return out;
    }
    let sub = DMatrix::from_fn(live.len(), live.len(), |r, c| a[(live[r], live[c])]);
    if let Some(inv) = sub.try_inverse() {
        for (r, &i) in live.iter().enumerate() {
            let v = inv[(r, r)] * s2;
            if v.is_finite() && v >= 0.0 {
                out[i] = 1.96 * v.sqrt();
            }
        }
    }
    out
}

/// Minimise |r(x)|² over one parameter from `x0` inside `bounds`: a
/// bracketing walk (steps of a quarter of `scale`, doubling) then Brent's
/// search (parabolic steps, golden-section ones where a parabola does not
/// serve) to `tol` (same unit). Robust where the residual is not smooth in
/// the parameter (friction's stick/slip, a dead zone's kink), which can
/// stall a Gauss-Newton step. The interval is from the forward-difference
/// slope at the optimum, as in [`fit_bounded`]. The independent pairs of
/// evaluations (the first two steps, the interval's two points) run at once
/// on the current rayon pool.
pub fn minimize_1d(
    residual: impl Fn(&[f64]) -> Option<Vec<f64>> + Sync,
    x0: f64,
    bounds: (f64, f64),
    scale: f64,
    tol: f64,
) -> Option<FitResult> {
    minimize_1d_from(residual, x0, bounds, scale, tol, 0.25 * scale)
}

/// [`minimize_1d`] with the bracketing walk's first step `step` (positive,
/// same unit) instead of a quarter of `scale`: for a start known to be near the
/// minimum (a fit refitted on a finer model, whose interval sets the step),
/// the bracket is then a few intervals wide and Brent's search needs fewer
/// evaluations to reach `tol`. `scale` still sets the interval's
/// difference step.
pub fn minimize_1d_from(
    residual: impl Fn(&[f64]) -> Option<Vec<f64>> + Sync,
    x0: f64,
    bounds: (f64, f64),
    scale: f64,
    tol: f64,
    step: f64,
) -> Option<FitResult> {
    let (lo, hi) = bounds;
    let mut evals = 0;
    let sse_at = |x: f64| -> (f64, Option<Vec<f64>>) {
        let r = residual(&[x]);
        let f = r
            .as_ref()
            .map(|r| r.iter().map(|v| v * v).sum::<f64>())
            .filter(|s| s.is_finite())
            .unwrap_or(f64::INFINITY);
        (f, r)
    };
    // The residual at the best point evaluated so far (x, SSE, residual),
    // which the interval at the end reuses.
    let kept: std::cell::RefCell<Option<(f64, f64, Vec<f64>)>> = std::cell::RefCell::new(None);
    let keep = |x: f64, (f, r): (f64, Option<Vec<f64>>)| -> f64 {
        let mut k = kept.borrow_mut();
        if let Some(r) = r
            && f.is_finite()
            && k.as_ref().is_none_or(|b| f < b.1)
        {
            *k = Some((x, f, r));
        }
        f
    };
    let eval = |x: f64, evals: &mut usize| -> f64 {
        *evals += 1;
        keep(x, sse_at(x))
    };
    // Two points at once (on the current rayon pool): each as alone.
    let both = |a: f64, b: f64, evals: &mut usize| -> (f64, f64) {
        *evals += 2;
        let (ra, rb) = rayon::join(|| sse_at(a), || sse_at(b));
        (keep(a, ra), keep(b, rb))
    };
    let x0 = x0.clamp(lo, hi);
    let f0 = eval(x0, &mut evals);
    if !f0.is_finite() {
        return None;
    }
    // Bracket: walk downhill from x0 in the better direction.
    let h0 = step;
    let (xp, xm) = ((x0 + h0).min(hi), (x0 - h0).max(lo));
    let (fp, fm) = both(xp, xm, &mut evals);
    let (mut a, mut b);
    if fp >= f0 && fm >= f0 {
        a = xm;
        b = xp;
    } else {
        let dir = if fp < fm { 1.0 } else { -1.0 };
        let (mut x_prev, mut x_cur, mut f_cur) = (x0, if dir > 0.0 { xp } else { xm }, fp.min(fm));
        let mut h = h0;
        loop {
            h *= 2.0;
            let x_next = (x_cur + dir * h).clamp(lo, hi);
            if x_next == x_cur {
                // On a bound: the bracket ends there.
                break;
            }
            let f_next = eval(x_next, &mut evals);
            if f_next >= f_cur || evals > 40 {
                x_prev = x_cur;
                x_cur = x_next;
                break;
            }
            x_prev = x_cur;
            x_cur = x_next;
            f_cur = f_next;
        }
        a = x_prev.min(x_cur);
        b = x_prev.max(x_cur);
        // The best point so far may sit at the bracket's edge (a bound).
        a = a.min(x_cur - 2.0 * h).max(lo);
        b = b.max(x_cur + 2.0 * h).min(hi);
        if dir > 0.0 {
            a = a.max(x0);
        } else {
            b = b.min(x0);
        }
    }
    // Brent's minimisation on [a, b] (Brent, "Algorithms for Minimization
    // without Derivatives", 1973, ch. 5): parabolic steps through the three
    // best points where they fall well inside the bracket and shrink the
    // step, golden-section steps otherwise, so a kink costs no more than
    // the golden section would; it stops when the bracket around the best
    // point is within `tol`.
    let golden = 0.5 * (3.0 - 5f64.sqrt());
    let tol1 = 0.25 * tol;
    let mut x = a + golden * (b - a);
    let mut fx = eval(x, &mut evals);
    let (mut w, mut fw, mut v, mut fv) = (x, fx, x, fx);
    let (mut d, mut e) = (0.0f64, 0.0f64);
    while evals < 80 {
        let mid = 0.5 * (a + b);
        if (x - mid).abs() <= 2.0 * tol1 - 0.5 * (b - a) {
            break;
        }
        let mut parabolic = false;
        if e.abs() > tol1 {
            let r = (x - w) * (fx - fv);
            let q = (x - v) * (fx - fw);
            let mut p = (x - v) * q - (x - w) * r;
            let mut q = 2.0 * (q - r);
            if q > 0.0 {
                p = -p;
            }
            q = q.abs();
            let e_before = e;
            if p.abs() < (0.5 * q * e_before).abs() && p > q * (a - x) && p < q * (b - x) {
                e = d;
                d = p / q;
                let u = x + d;
                if u - a < 2.0 * tol1 || b - u < 2.0 * tol1 {
                    d = if mid >= x { tol1 } else { -tol1 };
                }
                parabolic = true;
            }
        }
        if !parabolic {
            e = if x >= mid { a - x } else { b - x };
            d = golden * e;
        }
        let u = if d.abs() >= tol1 {
            x + d
        } else if d >= 0.0 {
            x + tol1
        } else {
            x - tol1
        };
        let fu = eval(u, &mut evals);
        if fu <= fx {
            if u >= x {
                a = x;
            } else {
                b = x;
            }
            (v, fv, w, fw, x, fx) = (w, fw, x, fx, u, fu);
        } else {
            if u < x {
                a = u;
            } else {
                b = u;
            }
            if fu <= fw || w == x {
                (v, fv, w, fw) = (w, fw, u, fu);
            } else if fu <= fv || v == x || v == w {
                (v, fv) = (u, fu);
            }
        }
    }
    // The best of the search, the start and the first two steps.
    let mut best = (fx, x);
    for (f, x) in [(f0, x0), (fp, xp), (fm, xm)] {
        if f < best.0 {
            best = (f, x);
        }
    }
    let x = best.1;
    let mut h = 0.01 * scale;
    if x + h > hi {
        h = -h;
    }
    let at_x = kept.into_inner().filter(|k| k.0 == x).map(|k| k.2);
    let (r, rp) = match at_x {
        Some(r) => {
            evals += 1;
            (Some(r), residual(&[x + h]))
        }
        None => {
            evals += 2;
            rayon::join(|| residual(&[x]), || residual(&[x + h]))
        }
    };
    let (r, rp) = (r?, rp?);
    let n = r.len();
    let sse = r.iter().map(|v| v * v).sum::<f64>();
    let mut jac = DMatrix::zeros(n, 1);
    for i in 0..n {
        jac[(i, 0)] = (rp[i] - r[i]) / h;
    }
    Some(FitResult {
        x: vec![x],
        sse,
        n,
        ci95: confidence(&jac, sse, n),
        evals,
    })
}

#[cfg(test)]
mod tests {
    use super::minimize_1d;

    /// A smooth minimum, r(x) = (x − 0.3, 2 (x − 0.3)²): found to within
    /// the tolerance (reference: the minimiser 0.3 by construction), with
    /// fewer evaluations than the golden section alone needs to shrink the
    /// bracket to it (ln(1 / 1e-4) / ln 1.618 ≈ 19 after bracketing).
    #[test]
    fn a_smooth_minimum_takes_parabolic_steps() {
        let r = |x: &[f64]| Some(vec![x[0] - 0.3, 2.0 * (x[0] - 0.3).powi(2)]);
        let f = minimize_1d(r, 0.0, (-1.0, 1.0), 0.4, 1e-4).unwrap();
        assert!((f.x[0] - 0.3).abs() < 1e-4, "{:?}", f.x);
        assert!(f.evals < 19, "{} evaluations", f.evals);
        assert!(f.ci95[0].is_finite());
    }

    /// A start near the minimum with a first step of its expected distance
    /// (reference: the minimiser 0.3 by construction; the same tolerance).
    /// SSE = |x − 0.3|^1.5 is no parabola at any scale, so the search's
    /// steps are golden sections and their number grows with the bracket's
    /// width over the tolerance: at most ln(0.2 / 1e-4) / ln 1.618 ≈ 16 for
    /// the walk of a quarter of the scale, ln(0.008 / 1e-4) / ln 1.618 ≈ 9
    /// for the near one (the parabolic steps that still succeed cut both),
    /// so the near search must take fewer.
    #[test]
    fn a_near_start_with_a_small_first_step_takes_fewer_evaluations() {
        let r = |x: &[f64]| {
            let d = x[0] - 0.3;
            Some(vec![d.signum() * d.abs().powf(0.75)])
        };
        let wide = minimize_1d(r, 0.302, (-1.0, 1.0), 0.4, 1e-4).unwrap();
        let near = super::minimize_1d_from(r, 0.302, (-1.0, 1.0), 0.4, 1e-4, 0.004).unwrap();
        assert!((near.x[0] - 0.3).abs() < 1e-4, "{:?}", near.x);
        assert!((wide.x[0] - 0.3).abs() < 1e-4, "{:?}", wide.x);
        assert!(near.evals < wide.evals, "{} vs {}", near.evals, wide.evals);
    }

    /// The interval's residual at the minimiser is the one the search
    /// evaluated there (reference: the SSE of a fresh evaluation at the
    /// result, exactly), and every simulation is counted.
    #[test]
    fn the_result_carries_the_residual_at_the_minimiser() {
        let seen = std::sync::Mutex::new(Vec::<f64>::new());
        let r = |x: &[f64]| {
            seen.lock().unwrap().push(x[0]);
            Some(vec![x[0] - 0.3, 2.0 * (x[0] - 0.3).powi(2)])
        };
        let f = minimize_1d(r, 0.0, (-1.0, 1.0), 0.4, 1e-4).unwrap();
        let seen = seen.into_inner().unwrap();
        assert_eq!(f.evals, seen.len());
        let x = f.x[0];
        let fresh = (x - 0.3).powi(2) + (2.0 * (x - 0.3).powi(2)).powi(2);
        assert_eq!(f.sse, fresh);
    }

    /// A kink, r(x) = |x − 0.3| + 0.1, where parabolas fit badly: the
    /// golden-section steps still bring it to the minimiser 0.3 within the
    /// tolerance (reference: by construction).
    #[test]
    fn a_kink_is_found_by_golden_steps() {
        let r = |x: &[f64]| Some(vec![(x[0] - 0.3).abs() + 0.1]);
        let f = minimize_1d(r, -0.8, (-1.0, 1.0), 0.4, 1e-4).unwrap();
        assert!((f.x[0] - 0.3).abs() < 1e-4, "{:?}", f.x);
    }

    /// A minimum beyond the range ends at its bound, within the tolerance
    /// (reference: the bound; every trial lies inside the range).
    #[test]
    fn a_minimum_outside_the_range_ends_on_the_bound() {
        let r = |x: &[f64]| Some(vec![x[0] - 2.0]);
        let f = minimize_1d(r, 0.0, (-1.0, 1.0), 0.4, 1e-4).unwrap();
        assert!((f.x[0] - 1.0).abs() < 1e-4, "{:?}", f.x);
    }
}
