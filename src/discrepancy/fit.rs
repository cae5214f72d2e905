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

/// Minimise |r(x)|² from `x0` inside `bounds`, with `scale` the typical size
/// of each parameter, by the crate's bounded Levenberg-Marquardt
/// ([`crate::sim::solve::levenberg_marquardt`] with [`fit_options`]).
/// `residual` returns `None` where the model cannot be evaluated (e.g. the
/// simulation diverged), which the search treats as a worse point; `None`
/// when it cannot be evaluated at the start or at a Jacobian's difference
/// step.
pub fn fit_bounded(
    mut residual: impl FnMut(&[f64]) -> Option<Vec<f64>>,
    x0: &[f64],
    bounds: &[(f64, f64)],
    scale: &[f64],
    max_iter: usize,
) -> Option<FitResult> {
    let out = solve::levenberg_marquardt(
        &mut residual,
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
/// bracketing walk (steps of a quarter of `scale`, doubling) then a
/// golden-section search to `tol` (same unit). Robust where the residual is
/// not smooth in the parameter (friction's stick/slip, a dead zone's kink),
/// which can stall a Gauss-Newton step. The interval is from the
/// forward-difference slope at the optimum, as in [`fit_bounded`].
pub fn minimize_1d(
    mut residual: impl FnMut(&[f64]) -> Option<Vec<f64>>,
    x0: f64,
    bounds: (f64, f64),
    scale: f64,
    tol: f64,
) -> Option<FitResult> {
    let (lo, hi) = bounds;
    let mut evals = 0;
    let mut eval = |x: f64, evals: &mut usize| -> f64 {
        *evals += 1;
        residual(&[x])
            .map(|r| r.iter().map(|v| v * v).sum::<f64>())
            .filter(|s| s.is_finite())
            .unwrap_or(f64::INFINITY)
    };
    let x0 = x0.clamp(lo, hi);
    let f0 = eval(x0, &mut evals);
    if !f0.is_finite() {
        return None;
    }
    // Bracket: walk downhill from x0 in the better direction.
    let h0 = 0.25 * scale;
    let (xp, xm) = ((x0 + h0).min(hi), (x0 - h0).max(lo));
    let (fp, fm) = (eval(xp, &mut evals), eval(xm, &mut evals));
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
    // Golden section on [a, b].
    let g = 0.5 * (5f64.sqrt() - 1.0);
    let (mut c, mut d) = (b - g * (b - a), a + g * (b - a));
    let (mut fc, mut fd) = (eval(c, &mut evals), eval(d, &mut evals));
    while (b - a) > tol && evals < 80 {
        if fc < fd {
            b = d;
            d = c;
            fd = fc;
            c = b - g * (b - a);
            fc = eval(c, &mut evals);
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + g * (b - a);
            fd = eval(d, &mut evals);
        }
    }
    // The best of everything evaluated at the ends, the start and the
    // two inner points.
    let mut best = (f0, x0);
    for (f, x) in [(fc, c), (fd, d), (fp, xp), (fm, xm)] {
        if f < best.0 {
            best = (f, x);
        }
    }
    let x = best.1;
    evals += 1;
    let r = residual(&[x])?;
    let n = r.len();
    let sse = r.iter().map(|v| v * v).sum::<f64>();
    let mut h = 0.01 * scale;
    if x + h > hi {
        h = -h;
    }
    evals += 1;
    let rp = residual(&[x + h])?;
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
