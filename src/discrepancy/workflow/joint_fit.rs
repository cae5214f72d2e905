//! Stage 3, the joint fits: a set of effects fitted by Levenberg-Marquardt
//! (a bracketing line search for one parameter) from the screening's linear
//! step and the library's starts, its identifiability checked, and every
//! uninformed parameter held at its nominal value.

use super::super::analysis::{self, Window, gaps, is_structured};
use super::super::fit::{fit_bounded, minimize_1d, minimize_1d_from};
use super::super::library::ParamSpec;
use super::choice::{AGREE_RMS, white_enough};
use super::options::Options;
use super::outcome::{Candidate, FittedParam, fmt_num};
use super::search::{Base, Ctx, sse};
use std::sync::atomic::{AtomicUsize, Ordering};

/// A refit of a set fitted on another model (the search's coarse
/// stand-in), whose result is the refit's `lin`.
pub(super) struct Refit<'a> {
    /// The one-parameter search's first step (the parameter's unit): the
    /// other fit's 95% interval.
    pub(super) step: Option<f64>,
    /// The other fit's identifiability notes, one per parameter of the set
    /// (`None`: informed). The parameters it left at their nominal values
    /// stay there, and the refit fits the others from their values: the
    /// two models' optima differ by their discretisation errors only.
    pub(super) notes: &'a [Option<String>],
}

/// Fit the parameters of `set` (joint), from the linear step `lin`, the
/// library starts and the nominal values: the fit goes on from the best
/// of them. A [`Refit`] starts from `lin` alone.
pub(super) fn fit_set(
    ctx: &Ctx,
    set: &[usize],
    lin: Option<&[f64]>,
    screening: f64,
    opts: &Options,
    nominal: &Base,
    refit: Option<&Refit>,
) -> Candidate {
    let near = refit.and_then(|r| r.step);
    let idx = ctx.param_indices(set);
    let specs: Vec<&ParamSpec> = idx.iter().map(|&i| &ctx.params[i].spec).collect();
    let bounds: Vec<(f64, f64)> = specs.iter().map(|s| s.bounds).collect();
    let scale: Vec<f64> = specs.iter().map(|s| s.scale).collect();
    let evals = AtomicUsize::new(0);
    let residual = |x: &[f64]| {
        evals.fetch_add(1, Ordering::Relaxed);
        ctx.predict(&ctx.build(&idx, x))
            .map(|p| ctx.train_residual(&p, &idx, x))
    };
    let clamp = |x: &mut Vec<f64>| {
        for (v, b) in x.iter_mut().zip(&bounds) {
            *v = v.clamp(b.0, b.1);
        }
    };
    // Starts: the linear solution, for singles the library's start
    // values, and the nominal values.
    let mut starts: Vec<Vec<f64>> = Vec::new();
    let base_x: Vec<f64> = idx.iter().map(|&i| nominal.x[i]).collect();
    if let Some(l) = lin {
        let mut x: Vec<f64> = base_x.iter().zip(l).map(|(b, d)| b + d).collect();
        clamp(&mut x);
        starts.push(x);
    }
    // A refit near a known optimum starts from it alone.
    if set.len() == 1 && refit.is_none() {
        let own: Vec<usize> = (0..idx.len())
            .filter(|&j| ctx.params[idx[j]].effect == set[0])
            .collect();
        if own.len() == 1 {
            for &v in &specs[own[0]].starts {
                let mut x = base_x.clone();
                x[own[0]] = v;
                clamp(&mut x);
                starts.push(x);
            }
        }
    }
    if refit.is_none() || starts.is_empty() {
        starts.push(base_x.clone());
    }
    // The starts are simulated at once; the best is taken in their order.
    let at_starts: Vec<Option<Vec<f64>>> = {
        use rayon::prelude::*;
        starts.par_iter().map(|x| residual(x)).collect()
    };
    let mut best: Option<(f64, Vec<f64>)> = None;
    for (x, r) in starts.into_iter().zip(at_starts) {
        if let Some(r) = r {
            let s = sse(&r);
            if best.as_ref().is_none_or(|b| s < b.0) {
                best = Some((s, x));
            }
        }
    }
    let names: Vec<String> = set.iter().map(|&e| ctx.effects[e].name.clone()).collect();
    let mut cand = Candidate {
        effects: names,
        params: Vec::new(),
        delta_bic: f64::INFINITY,
        screening_delta_bic: screening,
        fit_term: f64::INFINITY,
        sse: f64::INFINITY,
        train_gap_mm: f64::NAN,
        holdout_before_mm: nominal.holdout_gap,
        holdout_after_mm: f64::NAN,
        holdout_ratio: f64::INFINITY,
        significant: false,
        rejected_because: Vec::new(),
        whitened_rms: f64::INFINITY,
        explains: false,
        evals: 0,
        error: None,
        fitted: ctx.base.clone(),
        holdout_mse: f64::INFINITY,
    };
    let Some((sse0, x0)) = best else {
        cand.error = Some("the model could not be simulated at any start value".into());
        cand.evals = evals.load(Ordering::Relaxed);
        return cand;
    };
    // Which parameters the data inform.
    let informed_of = |x: &[f64], ci: &[f64]| -> Vec<Option<String>> {
        specs
            .iter()
            .enumerate()
            .map(|(j, s)| {
                let (value, ci) = (x[j], ci[j]);
                let (lo, hi) = s.bounds;
                let at = |b: f64| (value - b).abs() <= 1e-6 * (hi - lo) && (b - s.off).abs() > 1e-12;
                let on_bound = at(lo) || at(hi);
                let yard = s.scale.max((value - s.off).abs());
                if ci.is_finite() && ci <= yard && !on_bound {
                    return None;
                }
                let why = if on_bound {
                    format!("it ends on a bound of its range [{lo}, {hi}]")
                } else {
                    format!(
                        "its 95% interval (±{}) is wider than {}",
                        fmt_num(ci),
                        fmt_num(yard)
                    )
                };
                Some(format!(
                    "not informed by this run ({why}); kept at its nominal value {}. Identified by: {}",
                    fmt_num(base_x[j]),
                    s.identified_by
                ))
            })
            .collect()
    };
    // A refit keeps the other fit's uninformed parameters at their nominal
    // values and goes straight to fitting the others (the loop below).
    let known = refit
        .map(|r| r.notes)
        .filter(|n| n.len() == idx.len() && n.iter().any(Option::is_some));
    let (mut notes, mut x, mut ci95, mut sse_fit) = if let Some(k) = known {
        (k.to_vec(), x0.clone(), vec![f64::INFINITY; idx.len()], sse0)
    } else {
        // One parameter: a bracketing line search, robust to kinks; several:
        // Levenberg-Marquardt.
        let fit = if idx.len() == 1 {
            let tol = 1e-3 * scale[0];
            match near {
                Some(step) => {
                    minimize_1d_from(residual, x0[0], bounds[0], scale[0], tol, step.max(tol))
                }
                None => minimize_1d(residual, x0[0], bounds[0], scale[0], tol),
            }
        } else {
            fit_bounded(residual, &x0, &bounds, &scale, opts.max_iter)
        };
        let Some(fit) = fit else {
            cand.error = Some("the model could not be simulated during the fit".into());
            cand.evals = evals.load(Ordering::Relaxed);
            return cand;
        };
        (informed_of(&fit.x, &fit.ci95), fit.x, fit.ci95, fit.sse)
    };
    // Refit with the uninformed parameters at their nominal values, until
    // every free parameter is informed (a parameter freed of a confounded
    // partner may turn out uninformed in its turn).
    for _ in 0..idx.len() {
        if notes.iter().all(Option::is_none) {
            break;
        }
        let free: Vec<usize> = (0..idx.len()).filter(|&j| notes[j].is_none()).collect();
        let full = |xf: &[f64]| {
            let mut v = base_x.clone();
            for (a, &j) in free.iter().enumerate() {
                v[j] = xf[a];
            }
            v
        };
        ci95 = vec![f64::INFINITY; idx.len()];
        if free.is_empty() {
            x = base_x.clone();
            sse_fit = nominal.sse;
            break;
        }
        let r2 = |xf: &[f64]| residual(&full(xf));
        let x0f: Vec<f64> = free.iter().map(|&j| x[j]).collect();
        let bf: Vec<(f64, f64)> = free.iter().map(|&j| bounds[j]).collect();
        let sf: Vec<f64> = free.iter().map(|&j| scale[j]).collect();
        let Some(f2) = fit_bounded(r2, &x0f, &bf, &sf, opts.max_iter) else {
            x = full(&x0f);
            break;
        };
        x = full(&f2.x);
        for (a, &j) in free.iter().enumerate() {
            ci95[j] = f2.ci95[a];
        }
        sse_fit = f2.sse;
        let again = informed_of(&x, &ci95);
        let mut changed = false;
        for &j in &free {
            if again[j].is_some() {
                notes[j] = again[j].clone();
                changed = true;
            }
        }
        if !changed {
            break;
        }
    }
    for (j, v) in x.iter_mut().enumerate() {
        if notes[j].is_some() {
            *v = base_x[j];
        }
    }
    let fx = ctx.build(&idx, &x);
    let pred = ctx.predict(&fx);
    cand.evals = evals.load(Ordering::Relaxed) + 1;
    let Some(pred) = pred else {
        cand.error = Some("the fitted model could not be simulated".into());
        return cand;
    };
    // N counts the data residuals only (the same for every set; prior terms
    // are part of the SSE, not of N).

    let n = nominal.n as f64;
    let k_free = notes.iter().filter(|n| n.is_none()).count();
    let k_new = k_free.saturating_sub(nominal.k);
    cand.sse = sse_fit;
    cand.fit_term = n * (sse_fit / nominal.sse).ln();
    cand.delta_bic = cand.fit_term + k_new as f64 * n.ln();
    cand.train_gap_mm = gaps(ctx.m, &pred, &ctx.noise, ctx.val.train()).overall_mm;
    cand.holdout_after_mm = gaps(ctx.m, &pred, &ctx.noise, ctx.val.judge()).overall_mm;
    cand.holdout_mse = ctx.holdout_mse(&pred);
    cand.whitened_rms = analysis::whitened_rms(ctx.m, &pred, &ctx.noise, Window::All);
    let (_, r1, lim) = is_structured(ctx.m, &pred, &ctx.noise, Window::All);
    cand.explains =
        cand.whitened_rms <= AGREE_RMS * ctx.noise.rms_allowance() && white_enough(r1, lim);
    cand.holdout_ratio = cand.holdout_mse / nominal.holdout_mse.max(1e-300);
    if k_free == 0 {
        cand.error = Some("the run informs none of its parameters".into());
    }
    for (j, s) in specs.iter().enumerate() {
        cand.params.push(FittedParam {
            name: s.name.clone(),
            value: x[j],
            ci95: ci95[j],
            unit: s.unit.into(),
            informed: notes[j].is_none(),
            note: notes[j].clone(),
        });
    }
    cand.fitted = fx;
    cand
}
