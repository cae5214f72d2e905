//! The workflow: nominal gap, localisation, a screening of every library
//! effect and of every pair and triple of them, joint fits of the most
//! promising sets, a choice with safeguards against false discoveries, an
//! identifiability check of every fitted parameter, and one of three verdicts
//! (`docs/discrepancy.md` says it in words).
//!
//! 1. **Validation windows** ([`Validation`]): the run is cut at its input
//!    events (cable-force changes, pushes, locks) into blocks; each block into
//!    its transient (the first `settle` seconds, at most half the block) and
//!    its static rest; each part in two halves. Alternate blocks hold out the
//!    first half of their transient and the second half of their static part,
//!    or the other way round. Every kind of event thus judges the fits with
//!    transients and static poses that the fits did not see. `--validation
//!    tail` holds out the end of the run instead.
//! 2. **Screening**: one simulation per library parameter, at the nominal
//!    value moved by a quarter of the parameter's typical size, gives the
//!    sensitivity of
//!    every residual to it. An effect whose typical-size sensitivity on the
//!    training or on the held-out samples is below [`TESTABLE_CHI2`] cannot be
//!    judged on this run ("not testable", with the reason). The linearised
//!    least-squares problem is then solved for every single effect, pair and
//!    triple of the testable ones, and ranked by its ΔBIC.
//! 3. **Fits**: the best singles, pairs and triples of the screening (and the
//!    subsets of each, so that every member can be tested) are fitted by
//!    Levenberg-Marquardt from the linear solution and the library's start
//!    values, jointly.
//! 4. **Choice**: a set counts only if (a) ΔBIC < -`bic_threshold` against the
//!    nominal model, (b) the held-out mean square error falls by at least
//!    `holdout_gain`, (c) each member earns its place: removing it raises the
//!    BIC by more than `bic_threshold` and the held-out error, and (d) each
//!    member has a parameter whose 95% interval excludes "off". The valid set
//!    with the lowest ΔBIC wins; ties break by the names, never by timing.
//! 5. **Identifiability**: a fitted parameter whose 95% interval is wider than
//!    its typical size (or than its distance from the nominal value, when
//!    larger), or that ends on a bound of its range, is not informed by the
//!    data: it stays at its nominal value, the set is refitted without it, and
//!    the report says what excitation would identify it.
//! 6. **Verdict**: "agrees" (no valid set, the residual at the noise level and
//!    white), "explained" (a valid set, and after it the residual at the noise
//!    level), or "unexplained" (the gap stays above the noise or structured).

use super::analysis::{
    self, Gaps, Localisation, Noise, Window, estimate_noise, gaps, is_structured, whitened,
};
use super::fit::{levenberg_marquardt, minimize_1d};
use super::library::{self, EffectSpec, LIBRARY, ParamSpec};
use super::measured::Measured;
use super::predict::{Prediction, predict};
use crate::sim::{Effects, Model, Scenario};
use serde::Serialize;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

/// An effect at its typical size must move the judged samples by at least
/// this much (sum of squared whitened changes, i.e. 3 noise standard
/// deviations in all) for the run to be able to test it.
pub const TESTABLE_CHI2: f64 = 9.0;

/// Fewest measured samples the workflow takes.
pub const MIN_SAMPLES: usize = 10;

/// The screening step of each parameter, a fraction of its typical size.
pub const SCREEN_STEP: f64 = 0.25;

/// Whitened residual RMS up to which a model "agrees with the data": the
/// residual is at most 25% above the estimated noise.
pub const AGREE_RMS: f64 = 1.25;

/// How the judging (held-out) samples are chosen.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ValidationScheme {
    /// Windows around every input event (the default; see the module docs).
    Events,
    /// The last `fraction` of the run.
    Tail(f64),
}

/// Settings of the workflow.
#[derive(Clone, Debug, PartialEq)]
pub struct Options {
    /// Which samples judge the fits (default [`ValidationScheme::Events`]).
    pub validation: ValidationScheme,
    /// Effects to try (default: the whole library but the nuisances).
    pub candidates: Vec<&'static str>,
    /// Effects named at most, 1 to 3 (default 3).
    pub max_effects: usize,
    /// Fit the camera frame (`measurement_frame`) alongside every model
    /// (default false).
    pub register: bool,
    /// Worker threads (default 2). The result does not depend on it.
    pub threads: usize,
    /// Required ΔBIC (default 10).
    pub bic_threshold: f64,
    /// Required relative fall of the held-out mean square error (default 0.05).
    pub holdout_gain: f64,
    /// Difference of N ln(SSE/SSE₀) within which two sets of the same size
    /// explain the data equally (default 10).
    pub ambiguity: f64,
    /// Levenberg-Marquardt iterations per fit (default 8).
    pub max_iter: usize,
    /// Seconds after an input event counted as its transient (default 0.5).
    pub settle: f64,
    /// Sets fitted after the screening, per size: singles, pairs, triples
    /// (default [5, 4, 3]).
    pub shortlist: [usize; 3],
}

impl Default for Options {
    fn default() -> Self {
        Self {
            validation: ValidationScheme::Events,
            candidates: library::candidate_names(),
            max_effects: 3,
            register: false,
            threads: 2,
            bic_threshold: 10.0,
            holdout_gain: 0.05,
            ambiguity: 10.0,
            max_iter: 8,
            settle: 0.5,
            shortlist: [5, 4, 3],
        }
    }
}

/// The held-out (judging) samples.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Validation {
    /// Per measured sample: held out.
    pub holdout: Vec<bool>,
    /// The held-out windows, s, in time order.
    pub windows: Vec<(f64, f64)>,
    /// The scheme, in words.
    pub scheme: String,
}

impl Validation {
    /// Windows around the input events of `sc` for the sample times `times`.
    pub fn events(sc: &Scenario, times: &[f64], settle: f64) -> Self {
        let (t0, t1) = (times[0], *times.last().unwrap_or(&times[0]));
        let mut cuts: Vec<f64> = sc
            .event_times()
            .into_iter()
            .filter(|&e| e > t0 && e < t1)
            .collect();
        cuts.insert(0, t0);
        cuts.push(t1 + 1e-9);
        let mut windows = Vec::new();
        for (j, w) in cuts.windows(2).enumerate() {
            let (a, b) = (w[0], w[1]);
            let tr = settle.min(0.5 * (b - a));
            let (mid_t, mid_s) = (a + 0.5 * tr, a + tr + 0.5 * (b - a - tr));
            if j % 2 == 0 {
                windows.push((a, mid_t));
                windows.push((mid_s, b));
            } else {
                windows.push((mid_t, a + tr));
                windows.push((a + tr, mid_s));
            }
        }
        // Merge touching windows.
        let mut merged: Vec<(f64, f64)> = Vec::new();
        for w in windows {
            match merged.last_mut() {
                Some(l) if (w.0 - l.1).abs() < 1e-12 => l.1 = w.1,
                _ => merged.push(w),
            }
        }
        let holdout = times
            .iter()
            .map(|&t| merged.iter().any(|w| t >= w.0 && t < w.1))
            .collect();
        Self {
            holdout,
            windows: merged,
            scheme: format!(
                "windows around the input events: each block between events is cut into its transient (the first {settle} s, at most half the block) and its static rest, each in halves, and alternate blocks hold out the first half of the transient and the second of the static part, or the other way round"
            ),
        }
    }

    /// The last `fraction` of the run.
    pub fn tail(times: &[f64], fraction: f64) -> Self {
        let (t0, t1) = (times[0], *times.last().unwrap_or(&times[0]));
        let split = t1 - fraction * (t1 - t0);
        Self {
            holdout: times.iter().map(|&t| t >= split).collect(),
            windows: vec![(split, t1 + 1e-9)],
            scheme: format!(
                "the last {:.0}% of the run (t ≥ {split:.3} s)",
                fraction * 100.0
            ),
        }
    }

    pub fn train(&self) -> Window<'_> {
        Window::Train(&self.holdout)
    }
    pub fn judge(&self) -> Window<'_> {
        Window::Holdout(&self.holdout)
    }
}

/// One fitted parameter.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FittedParam {
    pub name: String,
    pub value: f64,
    /// Half-width of the 95% confidence interval.
    pub ci95: f64,
    pub unit: String,
    /// Whether the data inform it (see the module docs); an uninformed
    /// parameter is reported at its nominal value.
    pub informed: bool,
    /// Why not, and what would identify it, when not informed.
    pub note: Option<String>,
}

/// One fitted set of effects.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Candidate {
    /// The effects of the set, in library order.
    pub effects: Vec<String>,
    /// Their parameters (and the camera frame's, with `register`).
    pub params: Vec<FittedParam>,
    /// ΔBIC against the nominal model (negative = better).
    pub delta_bic: f64,
    /// ΔBIC of the linearised screening.
    pub screening_delta_bic: f64,
    /// The fit part of ΔBIC, N ln(SSE/SSE₀), without the parameter count:
    /// two sets within `ambiguity` of each other in it fit the data equally.
    pub fit_term: f64,
    /// Whitened training SSE (priors included).
    pub sse: f64,
    /// Training and held-out gaps, mm.
    pub train_gap_mm: f64,
    pub holdout_before_mm: f64,
    pub holdout_after_mm: f64,
    /// Held-out mean square error (whitened) relative to the nominal model's.
    pub holdout_ratio: f64,
    /// Passes every safeguard.
    pub significant: bool,
    /// Why not, when it does not.
    pub rejected_because: Vec<String>,
    /// Whitened residual RMS over the whole run with the set (1 = noise).
    pub whitened_rms: f64,
    /// The set brings the residual to the noise level: whitened RMS at most
    /// [`AGREE_RMS`] and no strong structure.
    pub explains: bool,
    /// Simulations spent on it.
    pub evals: usize,
    /// A failure of the fit, if any.
    pub error: Option<String>,
    #[serde(skip)]
    pub fitted: Effects,
    #[serde(skip)]
    holdout_mse: f64,
}

impl Candidate {
    /// The set's name: its effects joined by " + ".
    pub fn label(&self) -> String {
        self.effects.join(" + ")
    }
}

/// An effect the run cannot judge.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct NotTestable {
    pub effect: String,
    pub reason: String,
}

/// Another set that explains the data as well as the chosen one.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Equivalent {
    pub effects: Vec<String>,
    pub delta_bic: f64,
    /// What experiment would tell the two apart.
    pub separated_by: String,
}

/// The three verdicts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum VerdictKind {
    /// The model agrees with the data: residual at the noise level and white.
    Agrees,
    /// A missing effect (or several) explains the gap.
    Explained,
    /// The gap stays above the noise or structured, and no library effect
    /// explains it.
    Unexplained,
}

impl VerdictKind {
    pub fn as_str(self) -> &'static str {
        match self {
            VerdictKind::Agrees => "agrees",
            VerdictKind::Explained => "explained",
            VerdictKind::Unexplained => "unexplained",
        }
    }
}

/// The result of the whole workflow.
#[derive(Clone, Debug)]
pub struct Outcome {
    pub noise: Noise,
    pub validation: Validation,
    pub nominal: Prediction,
    pub augmented: Prediction,
    pub nominal_train: Gaps,
    pub nominal_holdout: Gaps,
    pub augmented_train: Gaps,
    pub augmented_holdout: Gaps,
    pub localisation: Localisation,
    /// Every fitted set, best ΔBIC first.
    pub candidates: Vec<Candidate>,
    /// Index into `candidates` of the chosen set (before the identifiability
    /// refit), when one is valid.
    pub chosen_set: Option<usize>,
    /// The effects named, in order of discovery (the strongest first).
    pub chosen: Vec<String>,
    /// The final parameters of the named effects (after the identifiability
    /// refit), uninformed ones at their nominal values.
    pub params: Vec<FittedParam>,
    /// The camera frame fitted with `register`.
    pub frame: Vec<FittedParam>,
    /// Other sets that explain the data as well.
    pub equivalent: Vec<Equivalent>,
    /// Effects this run cannot judge.
    pub not_testable: Vec<NotTestable>,
    /// The augmented model's effects (as written to `augmented.toml`).
    pub effects: Effects,
    pub kind: VerdictKind,
    /// The best partial candidate when the gap is unexplained.
    pub partial: Option<usize>,
    /// Residual structure (lag-1 autocorrelation, white-noise limit), nominal
    /// and augmented, whole run.
    pub structure_before: (f64, f64),
    pub structure_after: (f64, f64),
    /// Simulations run and wall time, s.
    pub simulations: usize,
    pub wall_s: f64,
}

impl Outcome {
    /// The verdict in words.
    pub fn verdict(&self) -> String {
        match self.kind {
            VerdictKind::Agrees => "the model agrees with the data".into(),
            VerdictKind::Explained => {
                let mut s = format!("missing effect: {}", self.chosen.join(" + "));
                if !self.equivalent.is_empty() {
                    s.push_str(&format!(
                        " (equivalent on this run: {})",
                        self.equivalent
                            .iter()
                            .map(|e| e.effects.join(" + "))
                            .collect::<Vec<_>>()
                            .join(", ")
                    ));
                }
                s
            }
            VerdictKind::Unexplained => {
                let mut s =
                    "unexplained discrepancy: no library effect explains the gap".to_string();
                if let Some(i) = self.partial {
                    let c = &self.candidates[i];
                    s.push_str(&format!(
                        " (best partial candidate: {}, held-out gap {:.2} → {:.2} mm)",
                        c.label(),
                        c.holdout_before_mm,
                        c.holdout_after_mm
                    ));
                }
                s
            }
        }
    }
}

/// Progress: (steps done, steps in the stage, stage number from 1).
pub type Progress<'a> = &'a (dyn Fn(usize, usize, usize) + Sync);

/// Errors of the workflow.
#[derive(Debug, thiserror::Error)]
pub enum WorkflowError {
    #[error("invalid model: {0}")]
    Param(crate::sim::ParamError),
    #[error("the nominal model cannot be simulated on this run: {0}")]
    Sim(crate::sim::SimError),
    #[error("{0}")]
    Data(String),
}

// The messages embed their cause, so it is not also a `source` (an error
// chain would print it twice).
impl From<crate::sim::ParamError> for WorkflowError {
    fn from(e: crate::sim::ParamError) -> Self {
        Self::Param(e)
    }
}

impl From<crate::sim::SimError> for WorkflowError {
    fn from(e: crate::sim::SimError) -> Self {
        Self::Sim(e)
    }
}

/// Map `f` over `items` on `threads` workers; the results come back in the
/// order of `items`, whatever the timing. Each worker keeps its own results
/// (no shared lock); a worker's panic is raised again here.
fn par_map<T: Sync, R: Send>(
    items: &[T],
    threads: usize,
    f: impl Fn(&T) -> R + Sync,
    progress: impl Fn(usize) + Sync,
) -> Vec<R> {
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let workers = threads.clamp(1, 16).min(items.len().max(1));
    let parts: Vec<Vec<(usize, R)>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..workers)
            .map(|_| {
                s.spawn(|| {
                    let mut mine = Vec::new();
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        if i >= items.len() {
                            break;
                        }
                        mine.push((i, f(&items[i])));
                        progress(done.fetch_add(1, Ordering::Relaxed) + 1);
                    }
                    mine
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().unwrap_or_else(|p| std::panic::resume_unwind(p)))
            .collect()
    });
    let mut slots: Vec<Option<R>> = (0..items.len()).map(|_| None).collect();
    for (i, r) in parts.into_iter().flatten() {
        slots[i] = Some(r);
    }
    slots
        .into_iter()
        .map(|r| r.expect("every index below items.len() is taken by exactly one worker"))
        .collect()
}

/// A parameter of the search: its effect and spec.
#[derive(Clone, Debug)]
struct Param {
    effect: usize,
    spec: ParamSpec,
}

struct Ctx<'a> {
    /// The model the fits simulate: the scenario's, or its coarse stand-in.
    model: &'a Model,
    /// With a coarse model: the fine nominal run minus the coarse one, added
    /// to every coarse prediction (the integration error barely depends on
    /// small parameter changes, so the sum tracks the fine run).
    correction: Option<&'a Prediction>,
    sc: &'a Scenario,
    m: &'a Measured,
    noise: Noise,
    val: Validation,
    sims: &'a AtomicUsize,
    /// The effects of the nominal model (the scenario's own `[effects]`).
    base: Effects,
    /// Candidate effects (indices into LIBRARY) and every parameter.
    effects: Vec<&'static EffectSpec>,
    params: Vec<Param>,
    /// Parameter indices of the camera frame (fitted with every set).
    frame: Vec<usize>,
}

impl Ctx<'_> {
    fn predict(&self, fx: &Effects) -> Option<Prediction> {
        self.sims.fetch_add(1, Ordering::Relaxed);
        let model = self.model.with_effects(fx.clone()).ok()?;
        let mut p = predict(&model, self.sc, &self.m.times).ok()?;
        if let Some(c) = self.correction {
            p.add(c);
        }
        Some(p)
    }

    /// The effects with parameters `idx` set to `x`; the others at the base.
    fn build(&self, idx: &[usize], x: &[f64]) -> Effects {
        let mut fx = self.base.clone();
        let n = self.sc.robot.guiders;
        // Group by effect, in parameter order.
        let mut i = 0;
        while i < idx.len() {
            let e = self.params[idx[i]].effect;
            let name = self.effects[e].name;
            let mut vals = library::get_n(&fx, name, n);
            let first = self.first_param(e);
            while i < idx.len() && self.params[idx[i]].effect == e {
                vals[idx[i] - first] = x[i];
                i += 1;
            }
            library::set(&mut fx, name, &vals);
        }
        fx
    }

    fn first_param(&self, e: usize) -> usize {
        self.params.iter().position(|p| p.effect == e).unwrap_or(0)
    }

    fn param_indices(&self, effects: &[usize]) -> Vec<usize> {
        let mut v: Vec<usize> = (0..self.params.len())
            .filter(|&i| effects.contains(&self.params[i].effect))
            .collect();
        v.extend(self.frame.iter().copied());
        v.sort_unstable();
        v.dedup();
        v
    }

    /// Training residual with the priors of `idx` at `x` appended.
    fn train_residual(&self, p: &Prediction, idx: &[usize], x: &[f64]) -> Vec<f64> {
        let mut r = whitened(self.m, p, &self.noise, self.val.train());
        for (j, &i) in idx.iter().enumerate() {
            if let Some(sd) = self.params[i].spec.prior_sd {
                r.push((x[j] - self.params[i].spec.off) / sd);
            }
        }
        r
    }

    fn holdout_mse(&self, p: &Prediction) -> f64 {
        let r = whitened(self.m, p, &self.noise, self.val.judge());
        r.iter().map(|v| v * v).sum::<f64>() / r.len().max(1) as f64
    }
}

fn sse(r: &[f64]) -> f64 {
    r.iter().map(|v| v * v).sum()
}

/// The screening: sensitivities of the whitened residual (train and held-out
/// samples separately) to each parameter, per unit of the parameter.
struct Screen {
    /// Nominal residuals.
    r_train: Vec<f64>,
    /// Columns: per parameter, d(residual)/d(parameter) on train and judge.
    j_train: Vec<Option<Vec<f64>>>,
    j_judge: Vec<Option<Vec<f64>>>,
}

/// The linearised fit of a set of parameters from the base values `x_base`:
/// SSE and the step, inside the parameters' bounds (a parameter whose free
/// optimum lies outside is held on the bound and the others re-solved, one at
/// a time: the data may want a negative payload, which no robot has).
fn linear_fit(sc: &Screen, ctx: &Ctx, idx: &[usize], x_base: &[f64]) -> Option<(f64, Vec<f64>)> {
    let k = idx.len();
    let n = sc.r_train.len();
    let mut a = nalgebra::DMatrix::<f64>::zeros(k, k);
    let mut g = nalgebra::DVector::<f64>::zeros(k);
    for (p, &i) in idx.iter().enumerate() {
        let ci = sc.j_train[i].as_ref()?;
        for (q, &j) in idx.iter().enumerate().skip(p) {
            let cj = sc.j_train[j].as_ref()?;
            let v: f64 = (0..n).map(|s| ci[s] * cj[s]).sum();
            a[(p, q)] = v;
            a[(q, p)] = v;
        }
        g[p] = (0..n).map(|s| ci[s] * sc.r_train[s]).sum();
        if let Some(sd) = ctx.params[i].spec.prior_sd {
            a[(p, p)] += 1.0 / (sd * sd);
        }
    }
    // A little ridge keeps collinear sets, and parameters the run does not
    // move at all (a cable never pulled), solvable: 1e-9 of the largest
    // diagonal entry on every one.
    let ridge = 1e-9 * (0..k).map(|p| a[(p, p)]).fold(0.0, f64::max) + 1e-300;
    for p in 0..k {
        a[(p, p)] += ridge;
    }
    // The residual is measured - predicted and the columns are
    // d(residual)/dθ, so residual(δ) = r + J δ and
    // SSE(δ) = |r|² + 2 gᵀδ + δᵀ A δ (+ the priors, inside A).
    let lim: Vec<(f64, f64)> = idx
        .iter()
        .map(|&i| {
            let b = ctx.params[i].spec.bounds;
            (b.0 - x_base[i], b.1 - x_base[i])
        })
        .collect();
    let mut fixed: Vec<Option<f64>> = vec![None; k];
    let mut d = nalgebra::DVector::<f64>::zeros(k);
    for _ in 0..=k {
        let free: Vec<usize> = (0..k).filter(|&p| fixed[p].is_none()).collect();
        for p in 0..k {
            d[p] = fixed[p].unwrap_or(0.0);
        }
        if !free.is_empty() {
            let mut af = nalgebra::DMatrix::<f64>::zeros(free.len(), free.len());
            let mut rhs = nalgebra::DVector::<f64>::zeros(free.len());
            for (u, &p) in free.iter().enumerate() {
                let mut v = -g[p];
                for q in 0..k {
                    if let Some(c) = fixed[q] {
                        v -= a[(p, q)] * c;
                    }
                }
                rhs[u] = v;
                for (w, &q) in free.iter().enumerate() {
                    af[(u, w)] = a[(p, q)];
                }
            }
            let sol = af.cholesky()?.solve(&rhs);
            for (u, &p) in free.iter().enumerate() {
                d[p] = sol[u];
            }
        }
        // The worst violation, in units of the parameter's typical size.
        let worst = free
            .iter()
            .map(|&p| {
                let s = ctx.params[idx[p]].spec.scale;
                let over = (d[p] - lim[p].1).max(lim[p].0 - d[p]) / s;
                (over, p)
            })
            .filter(|(o, _)| *o > 0.0)
            .max_by(|x, y| x.0.total_cmp(&y.0));
        match worst {
            Some((_, p)) => fixed[p] = Some(d[p].clamp(lim[p].0, lim[p].1)),
            None => break,
        }
    }
    let s = sse(&sc.r_train) + 2.0 * g.dot(&d) + (d.transpose() * &a * &d)[(0, 0)];
    Some((s.max(0.0), d.iter().copied().collect()))
}

fn combinations(n: usize, k: usize) -> Vec<Vec<usize>> {
    let mut out = Vec::new();
    let mut c: Vec<usize> = (0..k).collect();
    if k == 0 || k > n {
        return out;
    }
    loop {
        out.push(c.clone());
        let mut i = k;
        loop {
            if i == 0 {
                return out;
            }
            i -= 1;
            if c[i] != i + n - k {
                break;
            }
            if i == 0 && c[0] == n - k {
                return out;
            }
        }
        c[i] += 1;
        for j in i + 1..k {
            c[j] = c[j - 1] + 1;
        }
    }
}

/// Fit the parameters `idx` (joint), from the linear step `lin` and the
/// library starts.
fn fit_set(
    ctx: &Ctx,
    set: &[usize],
    lin: Option<&[f64]>,
    screening: f64,
    opts: &Options,
    nominal: &Base,
) -> Candidate {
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
    // Starts: the linear solution, the nominal values, and for singles the
    // library's start values.
    let mut starts: Vec<Vec<f64>> = Vec::new();
    let base_x: Vec<f64> = idx.iter().map(|&i| nominal.x[i]).collect();
    if let Some(l) = lin {
        let mut x: Vec<f64> = base_x.iter().zip(l).map(|(b, d)| b + d).collect();
        clamp(&mut x);
        starts.push(x);
    }
    if set.len() == 1 {
        let e = ctx.effects[set[0]];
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
        let _ = e;
    }
    starts.push(base_x.clone());
    let mut best: Option<(f64, Vec<f64>)> = None;
    for x in starts {
        if let Some(r) = residual(&x) {
            let s = sse(&r);
            if best.as_ref().is_none_or(|b| s < b.0) {
                best = Some((s, x));
            }
        }
    }
    let names: Vec<String> = set
        .iter()
        .map(|&e| ctx.effects[e].name.to_string())
        .collect();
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
    let Some((_, x0)) = best else {
        cand.error = Some("the model could not be simulated at any start value".into());
        cand.evals = evals.load(Ordering::Relaxed);
        return cand;
    };
    // One parameter: a bracketing line search, robust to kinks; several:
    // Levenberg-Marquardt.
    let fit = if idx.len() == 1 {
        minimize_1d(&residual, x0[0], bounds[0], scale[0], 1e-3 * scale[0])
    } else {
        levenberg_marquardt(&residual, &x0, &bounds, &scale, opts.max_iter)
    };
    let Some(fit) = fit else {
        cand.error = Some("the model could not be simulated during the fit".into());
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
    let mut notes = informed_of(&fit.x, &fit.ci95);
    let mut x = fit.x.clone();
    let mut ci95 = fit.ci95.clone();
    let mut sse_fit = fit.sse;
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
        let Some(f2) = levenberg_marquardt(r2, &x0f, &bf, &sf, opts.max_iter) else {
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
    cand.explains = cand.whitened_rms <= AGREE_RMS && white_enough(r1, lim);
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

/// No strong structure: the residual's lag-1 autocorrelation is below its
/// white-noise limit or below 0.25 (a small share of the residual correlated
/// from sample to sample, as a parameter error inside its interval leaves).
fn white_enough(r1: f64, lim: f64) -> bool {
    r1 <= lim.max(0.25)
}

/// Short number for messages (4 significant digits).
pub fn fmt_num(v: f64) -> String {
    if !v.is_finite() {
        return format!("{v}");
    }
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    if (1e-3..1e5).contains(&a) {
        let d = (3 - a.log10().floor() as i32).max(0) as usize;
        format!("{v:.d$}")
    } else {
        format!("{v:.3e}")
    }
}

/// The nominal (base) model of the search.
struct Base {
    /// Every parameter's value in the base model.
    x: Vec<f64>,
    /// Number of parameters fitted in the base (the camera frame).
    k: usize,
    /// Number of training residuals (data only).
    n: usize,
    sse: f64,
    holdout_mse: f64,
    holdout_gap: f64,
}

/// `a < b`, false when either is NaN (a NaN statistic fails its safeguard).
fn below(a: f64, b: f64) -> bool {
    a < b
}

/// A set to fit: its effects, the linear screening's step, its screening ΔBIC.
type Todo = (Vec<usize>, Option<Vec<f64>>, f64);

/// The members of `c` none of whose parameters' 95% intervals exclude the
/// value that switches the effect off: the fit does not need them.
fn idle_members(c: &Candidate, ctx: &Ctx) -> Vec<String> {
    c.effects
        .iter()
        .filter(|name| {
            let excludes = c
                .params
                .iter()
                .filter(|p| p.name == **name || p.name.starts_with(&format!("{name}[")))
                .any(|p| {
                    let off = ctx
                        .params
                        .iter()
                        .find(|q| q.spec.name == p.name)
                        .map(|q| q.spec.off)
                        .unwrap_or(0.0);
                    (p.value - off).abs() > p.ci95
                });
            !excludes
        })
        .cloned()
        .collect()
}

/// Check the safeguards of `c` against the nominal model and its subsets.
fn judge(c: &mut Candidate, all: &[Candidate], opts: &Options, ctx: &Ctx) {
    let mut why = Vec::new();
    if let Some(e) = &c.error {
        why.push(e.clone());
    }
    if !below(c.delta_bic, -opts.bic_threshold) {
        why.push(format!(
            "ΔBIC = {:.1} is not below -{}",
            c.delta_bic, opts.bic_threshold
        ));
    }
    if !below(c.holdout_ratio, 1.0 - opts.holdout_gain) {
        why.push(format!(
            "held-out mean square error falls by {:.1}%, less than {:.0}%",
            100.0 * (1.0 - c.holdout_ratio),
            100.0 * opts.holdout_gain
        ));
    }
    // Each member's parameters exclude "off".
    for name in idle_members(c, ctx) {
        why.push(format!(
            "the 95% interval of {name} includes the value that switches it off"
        ));
    }
    // Each member earns its place.
    if c.effects.len() > 1 {
        for drop in &c.effects {
            let sub: Vec<&String> = c.effects.iter().filter(|e| *e != drop).collect();
            let found = all.iter().find(|o| {
                o.effects.len() == sub.len() && o.effects.iter().zip(&sub).all(|(a, b)| a == *b)
            });
            match found {
                Some(o) if o.error.is_none() => {
                    if !below(c.delta_bic - o.delta_bic, -opts.bic_threshold) {
                        why.push(format!(
                            "{drop} adds too little to {} (ΔBIC {:.1} vs {:.1})",
                            o.label(),
                            c.delta_bic,
                            o.delta_bic
                        ));
                    } else if !below(c.holdout_mse, o.holdout_mse) {
                        why.push(format!(
                            "{drop} does not improve the held-out error of {}",
                            o.label()
                        ));
                    }
                }
                _ => why.push(format!("the set without {drop} could not be fitted")),
            }
        }
    }
    c.significant = why.is_empty();
    c.rejected_because = why;
}

/// Step of the coarse stand-in model of the search, s.
pub const COARSE_DT: f64 = 2e-3;

/// The coarse stand-in for `model` (ROS23 at [`COARSE_DT`]), when the
/// model's own step is finer.
fn coarse_model(model: &Model) -> Option<Model> {
    if model.integration().dt >= COARSE_DT {
        return None;
    }
    model
        .with_integration(COARSE_DT, crate::sim::IntegratorKind::Ros23)
        .ok()
}

/// Run the workflow on `scenario`'s inputs (its `[effects]`, if any, are the
/// nominal model's) against measurement `m`.
pub fn run_workflow(
    scenario: &Scenario,
    m: &Measured,
    opts: &Options,
    progress: Progress,
) -> Result<Outcome, WorkflowError> {
    let start = Instant::now();
    if let ValidationScheme::Tail(f) = opts.validation
        && !(f > 0.0 && f < 1.0)
    {
        return Err(WorkflowError::Data(format!(
            "holdout = {f}: expected a fraction in (0, 1)"
        )));
    }
    if !(1..=3).contains(&opts.max_effects) {
        return Err(WorkflowError::Data(format!(
            "max_effects = {}: expected 1, 2 or 3",
            opts.max_effects
        )));
    }
    if m.times.len() < MIN_SAMPLES {
        return Err(WorkflowError::Data(format!(
            "{} samples: expected at least {MIN_SAMPLES} to fit on some and judge on others",
            m.times.len()
        )));
    }
    let model = scenario.model()?;
    m.check_guiders(model.guiders(), "measured data")
        .and_then(|()| m.check_cables(model.cable_count(), "measured data"))
        .map_err(|e| WorkflowError::Data(e.to_string()))?;
    let (t0, t1) = (m.times[0], *m.times.last().unwrap_or(&m.times[0]));
    let dur = scenario.sim.duration;
    let slack = 0.05 * dur + 0.1;
    if t0 < -slack || t1 > dur + slack || t1 <= 0.0 {
        return Err(WorkflowError::Data(format!(
            "the measured times span {} s to {} s, but the scenario runs from 0 to {} s: expected samples inside the scenario's run (times in s, on the commands' clock)",
            crate::text::num(t0),
            crate::text::num(t1),
            crate::text::num(dur)
        )));
    }
    let val = match opts.validation {
        ValidationScheme::Events => Validation::events(scenario, &m.times, opts.settle),
        ValidationScheme::Tail(f) => Validation::tail(&m.times, f),
    };
    let n_hold = val.holdout.iter().filter(|h| **h).count();
    if n_hold < 2 || m.times.len() - n_hold < 2 {
        return Err(WorkflowError::Data(format!(
            "{} samples: too few to split into fitting and judging samples (expected at least 4)",
            m.times.len()
        )));
    }
    let noise = estimate_noise(m);
    // The search space.
    let mut effects: Vec<&'static EffectSpec> = LIBRARY
        .iter()
        .filter(|e| !e.nuisance && opts.candidates.contains(&e.name))
        // Its three factors are those of a three-cable robot's cables.
        .filter(|e| e.name != "cable_moment_arm" || scenario.robot.cable_count() <= 3)
        .collect();
    let frame_effect = opts.register.then(|| {
        effects.push(library::spec("measurement_frame").expect("in the library"));
        effects.len() - 1
    });
    let mut params = Vec::new();
    for (i, e) in effects.iter().enumerate() {
        let nominal = library::get_n(&scenario.effects, e.name, scenario.robot.guiders);
        for (j, mut s) in library::params(e, &scenario.robot).into_iter().enumerate() {
            // The scenario's own value is the nominal one.
            s.off = nominal.get(j).copied().unwrap_or(s.off);
            params.push(Param { effect: i, spec: s });
        }
    }
    let frame: Vec<usize> = match frame_effect {
        Some(f) => (0..params.len())
            .filter(|&i| params[i].effect == f)
            .collect(),
        None => Vec::new(),
    };
    let sims = AtomicUsize::new(1);
    let nominal = predict(&model, scenario, &m.times)?;
    // The search runs on a coarse stand-in (ROS23 at 2 ms) when the
    // scenario's own step is finer, corrected by the fine nominal run; the
    // chosen set is refitted on the scenario's own model at the end.
    let coarse = coarse_model(&model);
    let correction = match &coarse {
        Some(c) => {
            sims.fetch_add(1, Ordering::Relaxed);
            Some(nominal.minus(&predict(c, scenario, &m.times)?))
        }
        None => None,
    };
    let ctx = Ctx {
        model: coarse.as_ref().unwrap_or(&model),
        correction: correction.as_ref(),
        sc: scenario,
        m,
        noise,
        val,
        sims: &sims,
        base: scenario.effects.clone(),
        effects,
        params,
        frame,
    };
    // The nominal run at shifted times, for the localisation's best time
    // shift: one simulation sampled at every shifted time at once.
    let shifts = analysis::SHIFTS_MS.map(|ms| ms as f64 * 1e-3);
    let mut all: Vec<(f64, usize, usize)> = Vec::new();
    for (l, lag) in shifts.iter().enumerate() {
        all.extend(m.times.iter().enumerate().map(|(k, t)| (t - lag, l, k)));
    }
    all.sort_by(|a, b| a.0.total_cmp(&b.0));
    let ts: Vec<f64> = all.iter().map(|a| a.0).collect();
    sims.fetch_add(1, Ordering::Relaxed);
    let merged = predict(&model, scenario, &ts).ok();
    let shifted = |lag: f64| {
        let p = merged.as_ref()?;
        let l = shifts.iter().position(|&s| s == lag)?;
        let mut out = Prediction {
            guiders: vec![Vec::new(); m.times.len()],
            cables: vec![Vec::new(); m.times.len()],
        };
        for (j, a) in all.iter().enumerate() {
            if a.1 == l {
                out.guiders[a.2] = p.guiders[j].clone();
                out.cables[a.2] = p.cables[j].clone();
            }
        }
        Some(out)
    };
    let localisation = analysis::localise(m, &nominal, scenario, &ctx.noise, Window::All, shifted);
    let x_nom: Vec<f64> = ctx.params.iter().map(|p| p.spec.off).collect();

    // The base: the nominal model, with the camera frame registered.
    let mut base_fx = ctx.base.clone();
    let mut base_pred = nominal.clone();
    let mut frame_params = Vec::new();
    let mut x_base = x_nom.clone();
    if !ctx.frame.is_empty() {
        let b = Base {
            x: x_nom.clone(),
            k: 0,
            n: whitened(m, &nominal, &ctx.noise, ctx.val.train()).len(),
            sse: sse(&ctx.train_residual(&nominal, &[], &[])),
            holdout_mse: ctx.holdout_mse(&nominal),
            holdout_gap: gaps(m, &nominal, &ctx.noise, ctx.val.judge()).overall_mm,
        };
        let c = fit_set(&ctx, &[], None, 0.0, opts, &b);
        if c.error.is_none() {
            base_fx = c.fitted.clone();
            for (j, &i) in ctx.frame.iter().enumerate() {
                x_base[i] = c.params[j].value;
            }
            frame_params = c.params.clone();
            if let Some(p) = ctx.predict(&base_fx) {
                base_pred = p;
            }
        }
    }
    let base = Base {
        x: x_base.clone(),
        k: ctx.frame.len(),
        n: whitened(m, &base_pred, &ctx.noise, ctx.val.train()).len(),
        sse: sse(&whitened(m, &base_pred, &ctx.noise, ctx.val.train())),
        holdout_mse: ctx.holdout_mse(&base_pred),
        holdout_gap: gaps(m, &base_pred, &ctx.noise, ctx.val.judge()).overall_mm,
    };
    let ctx = Ctx {
        base: base_fx.clone(),
        ..ctx
    };

    // Screening: one simulation per candidate parameter.
    let cand_params: Vec<usize> = (0..ctx.params.len())
        .filter(|i| !ctx.frame.contains(i))
        .collect();
    progress(0, cand_params.len(), 1);
    let cols = par_map(
        &cand_params,
        opts.threads,
        |&i| {
            // A quarter of the typical size: small enough that effects
            // whose response saturates (hardening, friction) are screened by
            // their slope near the nominal model, large enough to stay clear
            // of the integrator's round-off.
            let s = &ctx.params[i].spec;
            let mut h = SCREEN_STEP * s.scale;
            if x_base[i] + h > s.bounds.1 {
                h = -h;
            }
            let mut x = x_base.clone();
            x[i] += h;
            let fx = ctx.build(&[i], &[x[i]]);
            let p = ctx.predict(&fx)?;
            let col = |w: Window| {
                let a = whitened(m, &p, &ctx.noise, w);
                let b = whitened(m, &base_pred, &ctx.noise, w);
                a.iter()
                    .zip(&b)
                    .map(|(a, b)| (a - b) / h)
                    .collect::<Vec<f64>>()
            };
            Some((col(ctx.val.train()), col(ctx.val.judge())))
        },
        |d| progress(d, cand_params.len(), 1),
    );
    let mut screen = Screen {
        r_train: whitened(m, &base_pred, &ctx.noise, ctx.val.train()),
        j_train: vec![None; ctx.params.len()],
        j_judge: vec![None; ctx.params.len()],
    };
    for (&i, c) in cand_params.iter().zip(cols) {
        if let Some((a, b)) = c {
            screen.j_train[i] = Some(a);
            screen.j_judge[i] = Some(b);
        }
    }
    // Testability of each effect.
    let mut not_testable = Vec::new();
    let mut testable = Vec::new();
    for (e, spec) in ctx.effects.iter().enumerate() {
        if Some(e) == frame_effect {
            continue;
        }
        let own: Vec<usize> = cand_params
            .iter()
            .copied()
            .filter(|&i| ctx.params[i].effect == e)
            .collect();
        let chi = |cols: &Vec<Option<Vec<f64>>>| {
            own.iter()
                .map(|&i| {
                    let s = ctx.params[i].spec.scale;
                    cols[i]
                        .as_ref()
                        .map(|c| c.iter().map(|v| (v * s).powi(2)).sum::<f64>())
                        .unwrap_or(0.0)
                })
                .fold(0.0, f64::max)
        };
        let (ct, cj) = (chi(&screen.j_train), chi(&screen.j_judge));
        let failed = own.iter().any(|&i| screen.j_train[i].is_none());
        if failed {
            not_testable.push(NotTestable {
                effect: spec.name.into(),
                reason: "the model could not be simulated with it at its typical size".into(),
            });
        } else if ct < TESTABLE_CHI2 || cj < TESTABLE_CHI2 {
            let which = if ct < TESTABLE_CHI2 && cj < TESTABLE_CHI2 {
                "the measured data"
            } else if ct < TESTABLE_CHI2 {
                "the fitting samples"
            } else {
                "the judging samples"
            };
            let p0 = &ctx.params[own[0]].spec;
            not_testable.push(NotTestable {
                effect: spec.name.into(),
                reason: format!(
                    "at a typical size ({} {}) it changes {which} by only {:.1} noise standard deviations in all (needs 3); identified by: {}",
                    fmt_num(p0.scale),
                    if p0.unit.is_empty() { "factor" } else { p0.unit },
                    ct.min(cj).sqrt(),
                    p0.identified_by
                ),
            });
        } else {
            testable.push(e);
        }
    }
    // Linear screening of every set of up to max_effects testable effects,
    // then joint fits size by size: singles, then pairs only when no single
    // explains the data down to the noise, then triples likewise.
    let ln_n = (screen.r_train.len() as f64).ln();
    let sse0 = sse(&screen.r_train);
    let linear = |set: &[usize]| -> (f64, Option<Vec<f64>>) {
        let idx: Vec<usize> = ctx
            .param_indices(set)
            .into_iter()
            .filter(|i| !ctx.frame.contains(i))
            .collect();
        match linear_fit(&screen, &ctx, &idx, &x_base) {
            Some((s, d)) => (
                screen.r_train.len() as f64 * (s.max(1e-300) / sse0).ln() + idx.len() as f64 * ln_n,
                Some(d),
            ),
            None => (f64::INFINITY, None),
        }
    };
    let nominal_white = {
        let (st, _, _) = is_structured(m, &base_pred, &ctx.noise, Window::All);
        !st && analysis::whitened_rms(m, &base_pred, &ctx.noise, Window::All) <= AGREE_RMS
    };
    let mut cands: Vec<Candidate> = Vec::new();
    let mut fitted_sets: Vec<Vec<usize>> = Vec::new();
    for size in 1..=opts.max_effects.min(testable.len()) {
        let mut ranked: Vec<(f64, Vec<usize>, Option<Vec<f64>>)> =
            combinations(testable.len(), size)
                .into_iter()
                .map(|comb| {
                    let set: Vec<usize> = comb.iter().map(|&c| testable[c]).collect();
                    let (dbic, d) = linear(&set);
                    (dbic, set, d)
                })
                .collect();
        ranked.sort_by(|a, b| a.0.total_cmp(&b.0).then_with(|| a.1.cmp(&b.1)));
        // The shortlist and every subset of it not fitted yet.
        let mut todo: Vec<Todo> = Vec::new();
        let add = |set: Vec<usize>, d: Option<Vec<f64>>, dbic: f64, todo: &mut Vec<Todo>| {
            if !fitted_sets.contains(&set) && !todo.iter().any(|t| t.0 == set) {
                todo.push((set, d, dbic));
            }
        };
        for (dbic, set, d) in ranked.into_iter().take(opts.shortlist[size - 1]) {
            add(set, d, dbic, &mut todo);
        }
        let mut k = 0;
        while k < todo.len() {
            let set = todo[k].0.clone();
            if set.len() > 1 {
                for drop in 0..set.len() {
                    let sub: Vec<usize> = set
                        .iter()
                        .enumerate()
                        .filter(|(j, _)| *j != drop)
                        .map(|(_, e)| *e)
                        .collect();
                    let (dbic, d) = linear(&sub);
                    add(sub, d, dbic, &mut todo);
                }
            }
            k += 1;
        }
        todo.sort_by(|a, b| a.0.len().cmp(&b.0.len()).then_with(|| a.0.cmp(&b.0)));
        progress(0, todo.len(), size + 1);
        let new: Vec<Candidate> = par_map(
            &todo,
            opts.threads,
            |(set, d, dbic)| {
                // The linear step covers the set's own parameters; the frame
                // starts at its registered value.
                let idx = ctx.param_indices(set);
                let lin: Option<Vec<f64>> = d.as_ref().map(|d| {
                    let mut it = d.iter();
                    idx.iter()
                        .map(|i| {
                            if ctx.frame.contains(i) {
                                0.0
                            } else {
                                *it.next().unwrap_or(&0.0)
                            }
                        })
                        .collect()
                });
                fit_set(&ctx, set, lin.as_deref(), *dbic, opts, &base)
            },
            |d| progress(d, todo.len(), size + 1),
        );
        fitted_sets.extend(todo.into_iter().map(|t| t.0));
        cands.extend(new);
        let snapshot = cands.clone();
        for c in cands.iter_mut() {
            judge(c, &snapshot, opts, &ctx);
        }
        let best = cands.iter().filter(|c| c.significant).min_by(|a, b| {
            a.delta_bic
                .total_cmp(&b.delta_bic)
                .then_with(|| a.effects.cmp(&b.effects))
        });
        let done = match best {
            Some(c) => c.explains,
            None => nominal_white,
        };
        if done {
            break;
        }
    }
    cands.sort_by(|a, b| {
        a.delta_bic
            .total_cmp(&b.delta_bic)
            .then_with(|| a.effects.cmp(&b.effects))
    });
    let mut chosen_set = cands.iter().position(|c| c.significant);
    // Refit the chosen set on the scenario's own model. The coarse search
    // corrects its stand-in by the nominal run's discretisation error, which
    // is off where a candidate moves the transients (a delay shifts them);
    // another member can soak up that error there. A member the refit
    // no longer needs (its interval includes "off") is dropped, and the set
    // without it, when it was a significant candidate, is refitted and
    // chosen instead.
    if let (Some(_), Some(_)) = (chosen_set, &coarse) {
        let fine = Ctx {
            model: &model,
            correction: None,
            sc: scenario,
            m,
            noise: ctx.noise.clone(),
            val: ctx.val.clone(),
            sims: &sims,
            base: ctx.base.clone(),
            effects: ctx.effects.clone(),
            params: ctx.params.clone(),
            frame: ctx.frame.clone(),
        };
        while let Some(ci) = chosen_set {
            let c = &cands[ci];
            let set: Vec<usize> = c
                .effects
                .iter()
                .filter_map(|n| ctx.effects.iter().position(|e| e.name == n))
                .collect();
            let idx = ctx.param_indices(&set);
            let d: Vec<f64> = idx
                .iter()
                .zip(&c.params)
                .map(|(&i, p)| p.value - x_base[i])
                .collect();
            progress(0, 1, opts.max_effects + 2);
            let mut f = fit_set(&fine, &set, Some(&d), c.screening_delta_bic, opts, &base);
            progress(1, 1, opts.max_effects + 2);
            if f.error.is_some() {
                break;
            }
            f.significant = c.significant;
            f.rejected_because = c.rejected_because.clone();
            let frame_name = frame_effect.map(|e| ctx.effects[e].name);
            let idle: Vec<String> = idle_members(&f, &fine)
                .into_iter()
                .filter(|n| Some(n.as_str()) != frame_name)
                .collect();
            let keep: Vec<String> = f
                .effects
                .iter()
                .filter(|n| !idle.contains(n))
                .cloned()
                .collect();
            let smaller = (!idle.is_empty() && !keep.is_empty())
                .then(|| {
                    cands
                        .iter()
                        .position(|o| o.error.is_none() && o.significant && o.effects == keep)
                })
                .flatten();
            if let Some(j) = smaller {
                f.significant = false;
                for name in &idle {
                    f.rejected_because.push(format!(
                        "refitted on the scenario's own model, the 95% interval of {name} includes the value that switches it off"
                    ));
                }
                cands[ci] = f;
                chosen_set = Some(j);
                continue;
            }
            cands[ci] = f;
            break;
        }
    }

    // The chosen set, as fitted: its uninformed parameters already at their
    // nominal values (see `fit_set`).
    let mut chosen: Vec<String> = Vec::new();
    let mut final_params: Vec<FittedParam> = Vec::new();
    let mut final_fx = base_fx.clone();
    let mut equivalent = Vec::new();
    if let Some(ci) = chosen_set {
        let c = &cands[ci];
        final_params = c.params.clone();
        final_fx = c.fitted.clone();
        // Effects with no informed parameter are not named.
        for name in &c.effects {
            let any = final_params.iter().any(|p| {
                p.informed && (p.name == *name || p.name.starts_with(&format!("{name}[")))
            });
            if any {
                chosen.push(name.clone());
            }
        }
        // Order of discovery: by the strength of each member alone.
        chosen.sort_by(|a, b| {
            let single = |n: &String| {
                cands
                    .iter()
                    .find(|o| o.effects.len() == 1 && o.effects[0] == *n)
                    .map_or(f64::INFINITY, |o| o.delta_bic)
            };
            single(a).total_cmp(&single(b)).then_with(|| a.cmp(b))
        });
        // Sets as good as the chosen one.
        for (j, o) in cands.iter().enumerate() {
            if j != ci
                && o.significant
                && o.effects.len() == c.effects.len()
                && (o.fit_term - c.fit_term).abs() <= opts.ambiguity
            {
                let hint = |names: &[String]| {
                    names
                        .iter()
                        .map(|n| {
                            let e = library::spec(n).expect("in the library");
                            let p = library::params(e, &scenario.robot);
                            format!(
                                "{n}: {}",
                                p.first().map_or("", |p| p.identified_by.as_str())
                            )
                        })
                        .collect::<Vec<_>>()
                        .join("; ")
                };
                equivalent.push(Equivalent {
                    effects: o.effects.clone(),
                    delta_bic: o.delta_bic,
                    separated_by: format!("{} / {}", hint(&chosen), hint(&o.effects)),
                });
            }
        }
    }
    let augmented = if final_fx == base_fx {
        base_pred.clone()
    } else {
        sims.fetch_add(1, Ordering::Relaxed);
        model
            .with_effects(final_fx.clone())
            .ok()
            .and_then(|mm| predict(&mm, scenario, &m.times).ok())
            .unwrap_or_else(|| base_pred.clone())
    };
    let (_, r_b, lim_b) = is_structured(m, &base_pred, &ctx.noise, Window::All);
    let (_, r_a, lim_a) = is_structured(m, &augmented, &ctx.noise, Window::All);
    let rms_before = analysis::whitened_rms(m, &base_pred, &ctx.noise, Window::All);
    let rms_after = analysis::whitened_rms(m, &augmented, &ctx.noise, Window::All);
    let kind = if !chosen.is_empty() {
        if rms_after <= AGREE_RMS && white_enough(r_a, lim_a) {
            VerdictKind::Explained
        } else {
            VerdictKind::Unexplained
        }
    } else if rms_before <= AGREE_RMS && r_b <= lim_b {
        VerdictKind::Agrees
    } else {
        VerdictKind::Unexplained
    };
    let partial = if kind == VerdictKind::Unexplained {
        cands
            .iter()
            .position(|c| c.error.is_none() && c.holdout_ratio < 1.0)
    } else {
        None
    };
    if kind == VerdictKind::Unexplained {
        // Nothing is written as found.
        chosen.clear();
        final_params.clear();
        final_fx = base_fx.clone();
        equivalent.clear();
    }
    let augmented = if kind == VerdictKind::Unexplained {
        base_pred.clone()
    } else {
        augmented
    };
    let (_, r_a, lim_a) = is_structured(m, &augmented, &ctx.noise, Window::All);
    Ok(Outcome {
        nominal_train: gaps(m, &nominal, &ctx.noise, ctx.val.train()),
        nominal_holdout: gaps(m, &nominal, &ctx.noise, ctx.val.judge()),
        augmented_train: gaps(m, &augmented, &ctx.noise, ctx.val.train()),
        augmented_holdout: gaps(m, &augmented, &ctx.noise, ctx.val.judge()),
        noise: ctx.noise.clone(),
        validation: ctx.val.clone(),
        nominal,
        augmented,
        localisation,
        candidates: cands,
        chosen_set,
        chosen,
        params: final_params,
        frame: frame_params,
        equivalent,
        not_testable,
        effects: final_fx,
        kind,
        partial,
        structure_before: (r_b, lim_b),
        structure_after: (r_a, lim_a),
        simulations: sims.load(Ordering::Relaxed),
        wall_s: start.elapsed().as_secs_f64(),
    })
}
