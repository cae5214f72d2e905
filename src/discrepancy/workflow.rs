//! The workflow: nominal gap, localisation, a fit of every candidate effect,
//! a choice with safeguards against false discoveries, and a second round
//! when the remaining residual is still structured.
//!
//! Safeguards (all three must hold for an effect to count as found):
//! 1. information criterion: ΔBIC = N ln(SSE₁/SSE₀) + Δk ln N < -`bic_threshold`
//!    (default 10, "very strong" on Kass & Raftery's scale), with SSE the
//!    noise-whitened training residual;
//! 2. held-out data: the held-out mean square error falls by at least
//!    `holdout_gain` (default 5%);
//! 3. the 95% confidence interval of at least one of its parameters excludes
//!    the value that switches it off.
//!
//! Among the effects that pass, the lowest ΔBIC is chosen; any other within
//! `ambiguity` (default 10) of it is reported as explaining the data equally.

use super::analysis::{
    self, GuiderGap, Localisation, Noise, Window, estimate_noise, gaps, is_structured, whitened,
};
use super::fit::levenberg_marquardt;
use super::library::{self, EffectSpec, LIBRARY};
use super::measured::Measured;
use super::predict::{Prediction, predict};
use crate::sim::{Effects, Model, Scenario};
use serde::Serialize;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

/// Settings of the workflow.
#[derive(Clone, Debug, PartialEq)]
pub struct Options {
    /// Fraction of the run, at its end, held out from fitting (default 1/3).
    pub holdout: f64,
    /// Effects to try (default: the whole library).
    pub candidates: Vec<&'static str>,
    /// Effects added at most (default 2).
    pub max_effects: usize,
    /// Worker threads for the candidate fits (default 2).
    pub threads: usize,
    /// Required ΔBIC (default 10).
    pub bic_threshold: f64,
    /// Required relative fall of the held-out mean square error (default 0.05).
    pub holdout_gain: f64,
    /// ΔBIC within which two effects explain the data equally (default 10).
    pub ambiguity: f64,
    /// Levenberg-Marquardt iterations per fit (default 8).
    pub max_iter: usize,
}

impl Default for Options {
    fn default() -> Self {
        Self {
            holdout: 1.0 / 3.0,
            candidates: library::names(),
            max_effects: 2,
            threads: 2,
            bic_threshold: 10.0,
            holdout_gain: 0.05,
            ambiguity: 10.0,
            max_iter: 8,
        }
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
}

/// One candidate effect of a round, fitted.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Candidate {
    pub effect: String,
    /// This effect's parameters (a second round also refits the first effect's
    /// parameters; those are in `refit`).
    pub params: Vec<FittedParam>,
    pub refit: Vec<FittedParam>,
    /// ΔBIC against the round's base model (negative = better).
    pub delta_bic: f64,
    /// Whitened training SSE.
    pub sse: f64,
    /// Training and held-out gaps, mm (RMS over the observed guiders).
    pub train_gap_mm: f64,
    pub holdout_before_mm: f64,
    pub holdout_after_mm: f64,
    /// Passes all safeguards.
    pub significant: bool,
    /// Why not, when it does not.
    pub rejected_because: Vec<String>,
    /// Simulations spent on it.
    pub evals: usize,
    /// A failure of the fit, if any.
    pub error: Option<String>,
    #[serde(skip)]
    pub effects: Effects,
}

/// One round: the base model, its candidates ranked, and the verdict.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Round {
    /// Effects already in the model at the start of the round.
    pub base: Vec<String>,
    pub base_sse: f64,
    /// Candidates, best ΔBIC first.
    pub candidates: Vec<Candidate>,
    /// Index into `candidates` of the chosen effect.
    pub chosen: Option<usize>,
    /// Other effects that explain the data about as well as the chosen one.
    pub ambiguous_with: Vec<String>,
}

/// The result of the whole workflow.
#[derive(Clone, Debug)]
pub struct Outcome {
    pub noise: Noise,
    /// Start of the held-out window, s.
    pub split: f64,
    pub nominal: Prediction,
    pub augmented: Prediction,
    pub nominal_train: (Vec<GuiderGap>, f64),
    pub nominal_holdout: (Vec<GuiderGap>, f64),
    pub augmented_train: (Vec<GuiderGap>, f64),
    pub augmented_holdout: (Vec<GuiderGap>, f64),
    pub localisation: Localisation,
    pub rounds: Vec<Round>,
    /// Names of the effects added, in order.
    pub chosen: Vec<String>,
    /// The augmented model's effects.
    pub effects: Effects,
    /// Residual structure after each round: (lag-1 autocorrelation, limit).
    pub structure: Vec<(f64, f64)>,
    /// Simulations run and wall time, s.
    pub simulations: usize,
    pub wall_s: f64,
}

impl Outcome {
    /// The verdict in words.
    pub fn verdict(&self) -> String {
        if self.chosen.is_empty() {
            return "no missing effect found".into();
        }
        let mut s = format!("missing effect: {}", self.chosen.join(" + "));
        for r in &self.rounds {
            if let Some(c) = r.chosen
                && !r.ambiguous_with.is_empty()
            {
                s.push_str(&format!(
                    " ({} and {} explain the data about equally)",
                    r.candidates[c].effect,
                    r.ambiguous_with.join(", ")
                ));
            }
        }
        s
    }
}

/// Progress: (fits done, fits in the round, round number from 1).
pub type Progress<'a> = &'a (dyn Fn(usize, usize, usize) + Sync);

/// Errors of the workflow.
#[derive(Debug, thiserror::Error)]
pub enum WorkflowError {
    #[error("invalid model: {0}")]
    Param(#[from] crate::sim::ParamError),
    #[error("the nominal model cannot be simulated on this run: {0}")]
    Sim(#[from] crate::sim::SimError),
    #[error("{0}")]
    Data(String),
}

struct Ctx<'a> {
    model: &'a Model,
    sc: &'a Scenario,
    m: &'a Measured,
    noise: Noise,
    split: f64,
    sims: AtomicUsize,
}

impl Ctx<'_> {
    fn predict(&self, fx: &Effects) -> Option<Prediction> {
        self.sims.fetch_add(1, Ordering::Relaxed);
        let model = self.model.with_effects(fx.clone()).ok()?;
        predict(&model, self.sc, &self.m.times).ok()
    }
    fn train(&self, p: &Prediction) -> Vec<f64> {
        whitened(self.m, p, &self.noise, Window::Train(self.split))
    }
    fn holdout_mse(&self, p: &Prediction) -> f64 {
        let r = whitened(self.m, p, &self.noise, Window::Holdout(self.split));
        r.iter().map(|v| v * v).sum::<f64>() / r.len().max(1) as f64
    }
}

fn sse(r: &[f64]) -> f64 {
    r.iter().map(|v| v * v).sum()
}

/// All start combinations of a spec's parameters.
fn starts(e: &EffectSpec) -> Vec<Vec<f64>> {
    let mut out = vec![Vec::new()];
    for p in e.params {
        let mut next = Vec::new();
        for s in &out {
            for v in p.starts {
                let mut s = s.clone();
                s.push(*v);
                next.push(s);
            }
        }
        out = next;
    }
    out
}

struct Base<'a> {
    effects: Effects,
    names: Vec<&'static EffectSpec>,
    sse: f64,
    holdout_mse: f64,
    holdout_gap: f64,
    opts: &'a Options,
}

fn fit_candidate(ctx: &Ctx, base: &Base, e: &'static EffectSpec) -> Candidate {
    let robot = &ctx.sc.robot;
    let mut specs: Vec<&EffectSpec> = base.names.clone();
    specs.push(e);
    let mut bounds = Vec::new();
    let mut scale = Vec::new();
    for s in &specs {
        bounds.extend(library::bounds(s, robot));
        scale.extend(s.params.iter().map(|p| p.scale));
    }
    let k_new = e.params.len();
    let build = |x: &[f64]| {
        let mut fx = base.effects.clone();
        let mut o = 0;
        for s in &specs {
            let n = s.params.len();
            library::set(&mut fx, s.name, &x[o..o + n]);
            o += n;
        }
        fx
    };
    let evals = AtomicUsize::new(0);
    let residual = |x: &[f64]| {
        evals.fetch_add(1, Ordering::Relaxed);
        ctx.predict(&build(x)).map(|p| ctx.train(&p))
    };
    let mut prior: Vec<f64> = Vec::new();
    for s in &base.names {
        prior.extend(library::get(&base.effects, s.name));
    }
    // Best start.
    let mut x0 = None;
    let mut best = f64::INFINITY;
    for st in starts(e) {
        let mut x = prior.clone();
        x.extend(st);
        for (i, v) in x.iter_mut().enumerate() {
            *v = v.clamp(bounds[i].0, bounds[i].1);
        }
        if let Some(r) = residual(&x) {
            let s = sse(&r);
            if s < best {
                best = s;
                x0 = Some(x);
            }
        }
    }
    let mut cand = Candidate {
        effect: e.name.into(),
        params: Vec::new(),
        refit: Vec::new(),
        delta_bic: f64::INFINITY,
        sse: f64::INFINITY,
        train_gap_mm: f64::NAN,
        holdout_before_mm: base.holdout_gap,
        holdout_after_mm: f64::NAN,
        significant: false,
        rejected_because: Vec::new(),
        evals: 0,
        error: None,
        effects: base.effects.clone(),
    };
    let Some(x0) = x0 else {
        cand.error = Some("the model could not be simulated at any start value".into());
        cand.evals = evals.load(Ordering::Relaxed);
        return cand;
    };
    let fit = levenberg_marquardt(residual, &x0, &bounds, &scale, base.opts.max_iter);
    let Some(fit) = fit else {
        cand.error = Some("the model could not be simulated during the fit".into());
        cand.evals = evals.load(Ordering::Relaxed);
        return cand;
    };
    let fx = build(&fit.x);
    let pred = ctx.predict(&fx);
    cand.evals = evals.load(Ordering::Relaxed) + 1;
    let Some(pred) = pred else {
        cand.error = Some("the fitted model could not be simulated".into());
        return cand;
    };
    let n = fit.n as f64;
    cand.sse = fit.sse;
    cand.delta_bic = n * (fit.sse / base.sse).ln() + k_new as f64 * n.ln();
    cand.train_gap_mm = gaps(ctx.m, &pred, Window::Train(ctx.split)).1;
    cand.holdout_after_mm = gaps(ctx.m, &pred, Window::Holdout(ctx.split)).1;
    let mut o = 0;
    for s in &specs {
        for p in s.params {
            let fp = FittedParam {
                name: p.name.into(),
                value: fit.x[o],
                ci95: fit.ci95[o],
                unit: p.unit.into(),
            };
            if std::ptr::eq(*s, e) {
                cand.params.push(fp);
            } else {
                cand.refit.push(fp);
            }
            o += 1;
        }
    }
    let hold_mse = ctx.holdout_mse(&pred);
    let opts = base.opts;
    // Written so that NaN fails the test.
    let bic_ok = cand.delta_bic < -opts.bic_threshold;
    if !bic_ok {
        cand.rejected_because.push(format!(
            "ΔBIC = {:.1} is not below -{}",
            cand.delta_bic, opts.bic_threshold
        ));
    }
    let holdout_ok = hold_mse < (1.0 - opts.holdout_gain) * base.holdout_mse;
    if !holdout_ok {
        cand.rejected_because.push(format!(
            "held-out mean square error falls by {:.1}%, less than {:.0}%",
            100.0 * (1.0 - hold_mse / base.holdout_mse),
            100.0 * opts.holdout_gain
        ));
    }
    let excludes_off = e
        .params
        .iter()
        .zip(&cand.params)
        .any(|(s, f)| (f.value - s.off).abs() > f.ci95);
    if !excludes_off {
        cand.rejected_because
            .push("the 95% confidence interval includes the value that switches it off".into());
    }
    cand.significant = cand.rejected_because.is_empty() && cand.error.is_none();
    cand.effects = fx;
    cand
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
    if !(opts.holdout > 0.0 && opts.holdout < 1.0) {
        return Err(WorkflowError::Data(format!(
            "holdout = {}: expected a fraction in (0, 1)",
            opts.holdout
        )));
    }
    let model = scenario.model()?;
    m.check_guiders(model.guiders(), "measured data")
        .map_err(|e| WorkflowError::Data(e.to_string()))?;
    let t0 = m.times[0];
    let t1 = *m.times.last().unwrap_or(&t0);
    let split = t1 - opts.holdout * (t1 - t0);
    if !m.times.iter().any(|&t| t < split) || !m.times.iter().any(|&t| t >= split) {
        return Err(WorkflowError::Data(
            "the measured run is too short to split into training and held-out windows".into(),
        ));
    }
    let noise = estimate_noise(m);
    let ctx = Ctx {
        model: &model,
        sc: scenario,
        m,
        noise,
        split,
        sims: AtomicUsize::new(0),
    };
    ctx.sims.fetch_add(1, Ordering::Relaxed);
    let nominal = predict(&model, scenario, &m.times)?;
    let shifted = |lag: f64| {
        ctx.sims.fetch_add(1, Ordering::Relaxed);
        let ts: Vec<f64> = m.times.iter().map(|t| t - lag).collect();
        predict(&model, scenario, &ts).ok()
    };
    let localisation = analysis::localise(m, &nominal, scenario, Window::All, shifted);
    let mut base_effects = scenario.effects.clone();
    let mut base_specs: Vec<&'static EffectSpec> = Vec::new();
    let mut current = nominal.clone();
    let mut rounds = Vec::new();
    let mut chosen = Vec::new();
    let mut structure = vec![{
        let (_, r1, lim) = is_structured(m, &nominal, Window::Train(split));
        (r1, lim)
    }];
    for round in 0..opts.max_effects {
        let (structured, _, _) = is_structured(m, &current, Window::Train(split));
        if round > 0 && !structured {
            break;
        }
        let base = Base {
            effects: base_effects.clone(),
            names: base_specs.clone(),
            sse: sse(&ctx.train(&current)),
            holdout_mse: ctx.holdout_mse(&current),
            holdout_gap: gaps(m, &current, Window::Holdout(split)).1,
            opts,
        };
        let todo: Vec<&'static EffectSpec> = LIBRARY
            .iter()
            .filter(|e| opts.candidates.contains(&e.name))
            .filter(|e| !base_specs.iter().any(|b| b.name == e.name))
            .collect();
        if todo.is_empty() {
            break;
        }
        let next = AtomicUsize::new(0);
        let done = AtomicUsize::new(0);
        let results: Mutex<Vec<(usize, Candidate)>> = Mutex::new(Vec::new());
        progress(0, todo.len(), round + 1);
        std::thread::scope(|s| {
            for _ in 0..opts.threads.clamp(1, 16) {
                s.spawn(|| {
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        if i >= todo.len() {
                            break;
                        }
                        let c = fit_candidate(&ctx, &base, todo[i]);
                        if let Ok(mut r) = results.lock() {
                            r.push((i, c));
                        }
                        let d = done.fetch_add(1, Ordering::Relaxed) + 1;
                        progress(d, todo.len(), round + 1);
                    }
                });
            }
        });
        let mut cands: Vec<Candidate> = results
            .into_inner()
            .unwrap_or_default()
            .into_iter()
            .map(|(_, c)| c)
            .collect();
        cands.sort_by(|a, b| a.delta_bic.total_cmp(&b.delta_bic));
        let pick = cands.iter().position(|c| c.significant);
        let mut ambiguous = Vec::new();
        if let Some(i) = pick {
            let best = cands[i].delta_bic;
            for (j, c) in cands.iter().enumerate() {
                if j != i && c.significant && c.delta_bic - best <= opts.ambiguity {
                    ambiguous.push(c.effect.clone());
                }
            }
        }
        rounds.push(Round {
            base: base_specs.iter().map(|s| s.name.to_string()).collect(),
            base_sse: base.sse,
            candidates: cands.clone(),
            chosen: pick,
            ambiguous_with: ambiguous,
        });
        let Some(i) = pick else { break };
        let c = &cands[i];
        base_effects = c.effects.clone();
        if let Some(spec) = library::spec(&c.effect) {
            base_specs.push(spec);
        }
        chosen.push(c.effect.clone());
        ctx.sims.fetch_add(1, Ordering::Relaxed);
        let aug_model = model.with_effects(base_effects.clone())?;
        current = predict(&aug_model, scenario, &m.times)?;
        let (_, r1, lim) = is_structured(m, &current, Window::Train(split));
        structure.push((r1, lim));
    }
    Ok(Outcome {
        noise,
        split,
        nominal_train: gaps(m, &nominal, Window::Train(split)),
        nominal_holdout: gaps(m, &nominal, Window::Holdout(split)),
        augmented_train: gaps(m, &current, Window::Train(split)),
        augmented_holdout: gaps(m, &current, Window::Holdout(split)),
        nominal,
        augmented: current,
        localisation,
        rounds,
        chosen,
        effects: base_effects,
        structure,
        simulations: ctx.sims.load(Ordering::Relaxed),
        wall_s: start.elapsed().as_secs_f64(),
    })
}
