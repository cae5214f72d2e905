//! The workflow: nominal gap, localisation, a screening of every library
//! effect and of every pair and triple of them, joint fits of the most
//! promising sets, a choice with safeguards against false discoveries, an
//! identifiability check of every fitted parameter, a discovery among
//! generated generalised-force terms when no library set explains the run,
//! and one of four verdicts (`docs/discrepancy.md` says it in words).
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
//! 6. **Discovery** (`discover`): when no valid library single explains the
//!    run and the nominal model does not agree, the library's larger sets
//!    are fitted first only while their linearised fit nears the noise; then
//!    the dictionary's terms ([`crate::discrepancy::dictionary`]) are
//!    screened and searched with the library's effects by stages 2 to 5,
//!    size by size (the library's sets of a size before the sets with
//!    terms), at the extended BIC's price (`joint_search`).
//! 7. **Verdict**: "agrees" (no valid set, the residual at the noise level and
//!    white), "explained" (a valid set of library effects, and after it the
//!    residual at the noise level), "discovered" (likewise, with a term), or
//!    "unexplained" (the gap stays above the noise or structured).
//!
//! The stages live in their own files: [`options`] and [`outcome`] (the
//! types the workflow takes and returns), [`validation`] (1), `screen` (2),
//! `joint_fit` (3), `choice` (4, and when a set explains the run) and
//! `search` (what they share: the search space, the simulated model, the
//! parallel map). [`run_workflow`] runs them in order.

mod choice;
mod discover;
mod joint_fit;
pub mod options;
pub mod outcome;
mod partial;
mod screen;
mod search;
pub mod validation;

pub use choice::AGREE_RMS;
pub use options::{Options, ValidationScheme};
pub use outcome::{
    Candidate, DiscoveryStats, Equivalent, FittedParam, FoundTerm, NotTestable, Outcome,
    PartialWindow, Progress, VerdictKind, WorkflowError, fmt_num,
};
pub use screen::{SCREEN_STEP, TESTABLE_CHI2};
pub use search::{COARSE_DT, DICTIONARY_SCREEN_DT};
pub use validation::Validation;

use super::analysis::{
    self, Localisation, Noise, Window, estimate_noise, gaps, is_structured, whitened,
};
use super::blocks;

use super::measured::Measured;
use super::predict::{Prediction, predict_measured};
use crate::sim::{Effects, Model, Scenario};
use choice::{idle_members, judge, white_enough};
use joint_fit::{Refit, fit_set};
use screen::{Screen, combinations, linear_fit, screen_params, testability};
use search::{Base, Ctx, coarse_model, par_map, search_space, sse};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

/// A library set whose whitened RMS on the coarse stand-in is above this
/// many times the agreement limit is not refitted on the scenario's own
/// model before the discovery (it is after it, if it is still the choice).
/// The refit starts from the stand-in's fit, and in the cases measured it
/// ends no better than that fit: the stand-in's correction lets a set of
/// many parameters fit part of the stand-in's own discretisation error
/// (on Fig 6(b) with a chamber 6 mm short, `rest_bend` + `clock_offset`:
/// 3.8 on the stand-in, 7.1 refitted). A set that far from explaining the
/// run is not made to explain it by the refit.
const REFIT_RMS_FACTOR: f64 = 3.0;

/// Iterations of the probe refit of a library set near the noise before the
/// discovery (see `run_at`): two steps from the stand-in's optimum show
/// whether the scenario's own model brings the set to the noise, where the
/// stand-in's correction was off (a delay that shifts the transients).
const PROBE_ITERATIONS: usize = 2;

/// Fewest measured samples the workflow takes.
pub const MIN_SAMPLES: usize = 10;

/// A set to fit: its effects, the linear screening's step, its screening ΔBIC.
type Todo = (Vec<usize>, Option<Vec<f64>>, f64);

/// The screening columns a run of the workflow on `scenario` with `opts`
/// may hold at once: one per library parameter searched, and with the
/// discovery one per parameter of the dictionary (guider forces switched
/// on at the most onsets it takes) and the library's again (the joint
/// screen holds its own copy).
pub fn screening_columns(scenario: &Scenario, opts: &Options) -> usize {
    let (_, params, _, _) = search_space(scenario, opts);
    let terms = match (opts.discover, scenario.model()) {
        (true, Ok(model)) => {
            let most: Vec<f64> = (1..=2 * discover::SWITCH_LEADS.len())
                .map(|i| i as f64)
                .collect();
            super::dictionary::dictionary(&model, &most)
                .iter()
                .map(|e| e.params.len())
                .sum()
        }
        _ => 0,
    };
    params.len() * if terms > 0 { 2 } else { 1 } + terms
}

/// Run the workflow on `scenario`'s inputs (its `[effects]`, if any, are the
/// nominal model's) against measurement `m`.
pub fn run_workflow(
    scenario: &Scenario,
    m: &Measured,
    opts: &Options,
    progress: Progress,
) -> Result<Outcome, WorkflowError> {
    search::on_pool(opts.threads, || run_at(scenario, m, opts, progress, true))
}

/// [`run_workflow`]; with `windows`, a run that no set explains is tried
/// again on the samples before the model stops holding (`partial.rs`).
fn run_at(
    scenario: &Scenario,
    m: &Measured,
    opts: &Options,
    progress: Progress,
    windows: bool,
) -> Result<Outcome, WorkflowError> {
    let start = Instant::now();
    let (model, val) = check_inputs(scenario, m, opts)?;
    let noise = estimate_noise(m);
    let (effects, params, frame, frame_effect) = search_space(scenario, opts);
    let sims = AtomicUsize::new(1);
    let nominal = predict_measured(&model, scenario, m, None)?;
    // The search runs on a coarse stand-in (ROS23 at 2 ms) when the
    // scenario's own step is finer, corrected by the fine nominal run; the
    // chosen set is refitted on the scenario's own model at the end.
    let coarse = coarse_model(&model);
    let correction = match &coarse {
        Some(c) => {
            sims.fetch_add(1, Ordering::Relaxed);
            Some(nominal.minus(&predict_measured(c, scenario, m, None)?))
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
        cancel: &opts.cancel,
    };
    let localisation = localise_nominal(&model, scenario, m, &nominal, &ctx.noise, &sims);
    let x_nom: Vec<f64> = ctx.params.iter().map(|p| p.spec.off).collect();

    let (base_fx, base_pred, frame_params, x_base, base) =
        register_base(&ctx, m, &nominal, &x_nom, opts);
    let ctx = Ctx {
        base: base_fx.clone(),
        ..ctx
    };

    let (screen, cand_params) = screen_params(&ctx, m, &base_pred, &x_base, progress);
    let (testable, not_testable) = testability(&ctx, &screen, &cand_params, frame_effect);
    // Discovery: when no library set explains a run the nominal model does
    // not already fit, the dictionary's terms join the search.
    let nominal_agrees = {
        let (st, _, _) = is_structured(m, &base_pred, &ctx.noise, Window::All);
        !st && analysis::whitened_rms(m, &base_pred, &ctx.noise, Window::All)
            <= AGREE_RMS * ctx.noise.rms_allowance()
    };
    let may_discover =
        opts.discover && windows && !nominal_agrees && model.multibody_consts().is_some();
    // Without the dictionary the library is searched size by size to the
    // end. With it, the library's pairs and triples are fitted before the
    // dictionary is screened only while their linearised fit comes within
    // REFIT_RMS_FACTOR of explaining the run; the rest of the library's
    // sizes are searched with the terms (`joint_search`).
    let far_rms = REFIT_RMS_FACTOR * AGREE_RMS * ctx.noise.rms_allowance();
    let library_sizes = |prior: Vec<Candidate>, sizes: std::ops::RangeInclusive<usize>| {
        search_sets(
            &ctx,
            m,
            &screen,
            &testable,
            &x_base,
            &base_pred,
            &base,
            opts,
            progress,
            SetRules {
                prior,
                sizes,
                ..SetRules::library()
            },
        )
    };
    let mut cands = library_sizes(Vec::new(), 1..=if may_discover { 1 } else { usize::MAX });
    let mut library_next = if may_discover { 2 } else { usize::MAX };
    while may_discover
        && library_next <= opts.max_effects.min(testable.len())
        && !best_explains(&cands)
        && best_linear_library(&ctx, &screen, &testable, &x_base, library_next)
            .is_some_and(|(_, rms)| rms <= far_rms)
    {
        cands = library_sizes(cands, library_next..=library_next);
        library_next += 1;
    }
    if opts.cancel.is_cancelled() {
        return Err(WorkflowError::Cancelled);
    }
    cands.sort_by(|a, b| {
        a.delta_bic
            .total_cmp(&b.delta_bic)
            .then_with(|| a.effects.cmp(&b.effects))
    });
    let mut chosen_set = cands.iter().position(|c| c.significant);
    let discovery_runs = |cands: &[Candidate], chosen: Option<usize>| {
        may_discover && !chosen.is_some_and(|ci| cands[ci].explains)
    };
    // Discovery follows a run the library cannot explain; a chosen set far
    // from explaining it on the stand-in is refitted after the discovery,
    // if it is still the choice then.
    let far = chosen_set.is_none_or(|ci| cands[ci].whitened_rms > far_rms);
    let mut defer = far && discovery_runs(&cands, chosen_set);
    // A set nearer the noise is probed first, by a refit of
    // PROBE_ITERATIONS on the scenario's own model: when the probe does not
    // bring it to the noise, the discovery runs before its full refit (which
    // costs a fine simulation per trial, as many as a set of many
    // parameters' stand-in fit took).
    if !defer && coarse.is_some() && discovery_runs(&cands, chosen_set) {
        let mut probe = cands.clone();
        let mut probe_chosen = chosen_set;
        refit_on_own_model(
            &ctx,
            &model,
            true,
            &mut probe,
            &mut probe_chosen,
            &x_base,
            &base,
            frame_effect,
            &Options {
                max_iter: PROBE_ITERATIONS,
                ..opts.clone()
            },
            progress,
            &|_| 0.0,
        );
        defer = discovery_runs(&probe, probe_chosen);
    }
    refit_on_own_model(
        &ctx,
        &model,
        coarse.is_some() && !defer,
        &mut cands,
        &mut chosen_set,
        &x_base,
        &base,
        frame_effect,
        opts,
        progress,
        &|_| 0.0,
    );
    let mut discovery = None;
    // The reruns on a run's start (`partial.rs`) search the library alone.
    let ctx = if discovery_runs(&cands, chosen_set) {
        // Guider forces switch on at the start, where the nominal model
        // leaves the noise, and where the best library set does.
        let onset_nominal = blocks::onset(scenario, m, &nominal, &ctx.noise).map(|o| o.t);
        let best = cands
            .iter()
            .filter(|c| c.error.is_none() && c.holdout_ratio < 1.0)
            .min_by(|a, b| a.delta_bic.total_cmp(&b.delta_bic));
        let onset_best = best.and_then(|c| {
            let p = ctx.predict(&c.fitted)?;
            blocks::onset(scenario, m, &p, &ctx.noise).map(|o| o.t)
        });
        let switch_on = discover::switch_times(&[onset_nominal, onset_best]);
        let ext = discover::extend(
            &ctx, &model, m, &screen, &testable, &x_base, &base_pred, &switch_on, progress,
        );
        let ctx2 = ctx.with_space(ext.effects.clone(), ext.params.clone());
        let base2 = discover::extended_base(&base, &ext.x_base);
        let t = ext.terms_testable;
        let mut all = joint_search(
            &ctx2,
            m,
            &ext,
            &testable,
            library_next,
            &base_pred,
            &base2,
            opts,
            progress,
            cands,
        );
        all.sort_by(|a, b| {
            a.delta_bic
                .total_cmp(&b.delta_bic)
                .then_with(|| a.effects.cmp(&b.effects))
        });
        let mut chosen2 = all.iter().position(|c| c.significant);
        refit_on_own_model(
            &ctx2,
            &model,
            coarse.is_some(),
            &mut all,
            &mut chosen2,
            &ext.x_base,
            &base2,
            frame_effect,
            opts,
            progress,
            &|names: &[String]| {
                let k = names
                    .iter()
                    .filter(|n| {
                        ctx2.effects
                            .iter()
                            .any(|e| e.name == **n && e.term.is_some())
                    })
                    .count();
                discover::ebic_price(t, k)
            },
        );
        cands = all;
        chosen_set = chosen2;
        discovery = Some(DiscoveryStats {
            screened: ext.terms_screened,
            testable: t,
            switch_on,
        });
        ctx2
    } else {
        ctx
    };
    let is_term = |name: &str| {
        ctx.effects
            .iter()
            .any(|e| e.name == name && e.term.is_some())
    };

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
                            let by = ctx
                                .effects
                                .iter()
                                .position(|e| e.name == *n)
                                .and_then(|e| ctx.params.iter().find(|p| p.effect == e))
                                .map_or("", |p| p.spec.identified_by.as_str());
                            format!("{n}: {by}")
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
            .and_then(|mm| predict_measured(&mm, scenario, m, None).ok())
            .unwrap_or_else(|| base_pred.clone())
    };
    let (_, r_b, lim_b) = is_structured(m, &base_pred, &ctx.noise, Window::All);
    let (_, r_a, lim_a) = is_structured(m, &augmented, &ctx.noise, Window::All);
    let rms_before = analysis::whitened_rms(m, &base_pred, &ctx.noise, Window::All);
    let rms_after = analysis::whitened_rms(m, &augmented, &ctx.noise, Window::All);
    let kind = if !chosen.is_empty() {
        if rms_after <= AGREE_RMS * ctx.noise.rms_allowance() && white_enough(r_a, lim_a) {
            if chosen.iter().any(|n| is_term(n)) {
                VerdictKind::Discovered
            } else {
                VerdictKind::Explained
            }
        } else {
            VerdictKind::Unexplained
        }
    } else if rms_before <= AGREE_RMS * ctx.noise.rms_allowance() && r_b <= lim_b {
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
    // Where and when: the nominal model's onset, and the blocks before and
    // after the chosen set, or the set that explains the run's start, or
    // the best partial candidate.
    let onset = blocks::onset(scenario, m, &nominal, &ctx.noise);
    let partial_pred = match partial {
        Some(i) if kind == VerdictKind::Unexplained => {
            sims.fetch_add(1, Ordering::Relaxed);
            model
                .with_effects(cands[i].fitted.clone())
                .ok()
                .and_then(|mm| predict_measured(&mm, scenario, m, None).ok())
        }
        _ => None,
    };
    let mut explains_until = None;
    let mut after = partial_pred.as_ref().unwrap_or(&augmented).clone();
    if windows && kind == VerdictKind::Unexplained {
        let rerun = |mm: &Measured| run_at(scenario, mm, opts, progress, false).ok();
        let base_partial = partial_pred.as_ref().unwrap_or(&base_pred);
        if let Some((w, full)) = partial::partial_window(
            scenario,
            m,
            &model,
            &ctx.noise,
            &base_pred,
            base_partial,
            rerun,
        ) {
            after = full;
            explains_until = Some(w);
        }
    }
    let cut = match &explains_until {
        Some(w) => Some(w.t1),
        None => blocks::onset(scenario, m, &after, &ctx.noise).map(|o| o.t),
    };
    let blocks = blocks::blocks(
        scenario,
        m,
        &ctx.noise,
        &nominal,
        &after,
        cut,
        AGREE_RMS * ctx.noise.rms_allowance(),
    );
    // The chosen terms, as fitted, with their physical readings.
    let terms: Vec<FoundTerm> = final_fx
        .terms
        .iter()
        .filter(|t| chosen.contains(&t.name()))
        .map(|t| {
            let name = t.name();
            let own: Vec<&FittedParam> = final_params
                .iter()
                .filter(|p| p.name == name || p.name.starts_with(&format!("{name}[")))
                .collect();
            FoundTerm {
                location: t.place(),
                kind: t.kind.as_str().into(),
                dof: t.dof.map(|d| d.as_str().into()),
                chambers: t.range().map(|(a, b)| [a, b]),
                cable: t.cable,
                guider: t.guider,
                from: (t.kind == crate::sim::terms::TermKind::Force).then_some(t.from),
                value: own.iter().map(|p| p.value).collect(),
                ci95: own.iter().map(|p| p.ci95).collect(),
                unit: t.unit().into(),
                reading: with_place_caveat(super::dictionary::reading(t, &model), t, m),
                name,
            }
        })
        .collect();
    if opts.cancel.is_cancelled() {
        return Err(WorkflowError::Cancelled);
    }
    Ok(Outcome {
        terms,
        discovery,
        onset,
        blocks,
        explains_until,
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

/// A force term's reading, with a caveat when its guider is not measured:
/// a force on a neighbouring guider moves the measured ones much alike
/// (from the top guider alone, a push on guider 3 is fitted as one about
/// twice as large on guider 2), so the place is the best guess of the
/// guiders, not pinned down by the data.
fn with_place_caveat(reading: String, t: &crate::sim::terms::Term, m: &Measured) -> String {
    let Some(g) = t.guider else {
        return reading;
    };
    let measured = m
        .channels
        .iter()
        .any(|c| c.guider == g && !c.quantity.is_cable());
    if measured {
        return reading;
    }
    let caveat = format!(
        "guider {g} is not measured: a force on a neighbouring guider moves the measured ones much alike, so the run does not pin the place down (measure guider {g} to tell)"
    );
    if reading.is_empty() {
        caveat
    } else {
        format!("{reading}; {caveat}")
    }
}

/// Stage 0, the request: the options and the measured run checked against
/// the scenario (sample count, robot, time span), the model compiled, and
/// the run cut into fitting and judging samples.
fn check_inputs(
    scenario: &Scenario,
    m: &Measured,
    opts: &Options,
) -> Result<(Model, Validation), WorkflowError> {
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
    Ok((model, val))
}

/// Where and when the nominal model fails (guiders, axes, phases, the best
/// time shift), from the nominal run and one run sampled at every shifted
/// time at once.
fn localise_nominal(
    model: &Model,
    scenario: &Scenario,
    m: &Measured,
    nominal: &Prediction,
    noise: &Noise,
    sims: &AtomicUsize,
) -> Localisation {
    // The nominal run at shifted times, for the localisation's best time
    // shift: one simulation sampled at every shifted time at once.
    let shifts = analysis::SHIFTS_MS.map(|ms| ms as f64 * 1e-3);
    sims.fetch_add(1, Ordering::Relaxed);
    let runs = analysis::ShiftedRuns::simulate(model, scenario, m, &shifts).ok();
    let shifted = |lag: f64| runs.as_ref()?.at(lag);
    analysis::localise(m, nominal, scenario, noise, Window::All, shifted)
}

/// The base of the search: the nominal model, with the camera frame
/// registered first when the options ask for it. Returns the base effects,
/// its prediction, the frame's fitted parameters, every parameter's base
/// value and the base's statistics.
fn register_base(
    ctx: &Ctx,
    m: &Measured,
    nominal: &Prediction,
    x_nom: &[f64],
    opts: &Options,
) -> (Effects, Prediction, Vec<FittedParam>, Vec<f64>, Base) {
    // The base: the nominal model, with the camera frame registered.
    let mut base_fx = ctx.base.clone();
    let mut base_pred = nominal.clone();
    let mut frame_params = Vec::new();
    let mut x_base = x_nom.to_vec();
    if !ctx.frame.is_empty() {
        let b = Base {
            x: x_nom.to_vec(),
            k: 0,
            n: whitened(m, nominal, &ctx.noise, ctx.val.train()).len(),
            sse: sse(&ctx.train_residual(nominal, &[], &[])),
            holdout_mse: ctx.holdout_mse(nominal),
            holdout_gap: gaps(m, nominal, &ctx.noise, ctx.val.judge()).overall_mm,
        };
        let c = fit_set(ctx, &[], None, 0.0, opts, &b, None);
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
    (base_fx, base_pred, frame_params, x_base, base)
}

/// Stages 2 to 4 size by size: the linear screening ranks every set of one,
/// two or three testable effects, the best of each size (and their subsets)
/// are fitted jointly and judged; larger sets are tried only while no valid
/// set explains the run (or the nominal model is not already white).
#[allow(clippy::too_many_arguments)]
fn search_sets(
    ctx: &Ctx,
    m: &Measured,
    screen: &Screen,
    testable: &[usize],
    x_base: &[f64],
    base_pred: &Prediction,
    base: &Base,
    opts: &Options,
    progress: Progress,
    rules: SetRules,
) -> Vec<Candidate> {
    // Linear screening of every set of up to max_effects testable effects,
    // then joint fits size by size: singles, then pairs only when no single
    // explains the data down to the noise, then triples likewise.
    let linear = |set: &[usize]| -> (f64, Option<Vec<f64>>) {
        let (dbic, _, d) = linear_dbic(ctx, screen, set, x_base);
        (dbic + (rules.penalty)(set), d)
    };
    let nominal_white = {
        let (st, _, _) = is_structured(m, base_pred, &ctx.noise, Window::All);
        !st && analysis::whitened_rms(m, base_pred, &ctx.noise, Window::All)
            <= AGREE_RMS * ctx.noise.rms_allowance()
    };
    let mut cands: Vec<Candidate> = rules.prior;
    let mut fitted_sets: Vec<Vec<usize>> = cands
        .iter()
        .map(|c| {
            c.effects
                .iter()
                .filter_map(|n| ctx.effects.iter().position(|e| e.name == *n))
                .collect()
        })
        .collect();
    // With a pool, sets of two or three draw on the best singles only.
    let mut pool: Vec<usize> = testable.to_vec();
    let mut pooled = false;
    let last = (*rules.sizes.end()).min(opts.max_effects.min(testable.len()));
    for size in *rules.sizes.start()..=last {
        if size >= 2
            && !pooled
            && let Some(limit) = rules.pool
        {
            pooled = true;
            let mut singles: Vec<(f64, usize)> =
                testable.iter().map(|&e| (linear(&[e]).0, e)).collect();
            singles.sort_by(|a, b| a.0.total_cmp(&b.0).then_with(|| a.1.cmp(&b.1)));
            pool = singles.into_iter().take(limit).map(|x| x.1).collect();
            pool.sort_unstable();
        }
        if size > pool.len() {
            break;
        }
        let mut ranked: Vec<(f64, Vec<usize>, Option<Vec<f64>>)> = combinations(pool.len(), size)
            .into_iter()
            .map(|comb| comb.iter().map(|&c| pool[c]).collect::<Vec<usize>>())
            .filter(|set| (rules.eligible)(set))
            .map(|set| {
                let (dbic, d) = linear(&set);
                (dbic, set, d)
            })
            .collect();
        ranked.sort_by(|a, b| a.0.total_cmp(&b.0).then_with(|| a.1.cmp(&b.1)));
        // The shortlist and every subset of it not fitted yet.
        let mut todo: Vec<Todo> = Vec::new();
        let add = |set: Vec<usize>, d: Option<Vec<f64>>, dbic: f64, todo: &mut Vec<Todo>| {
            if (rules.eligible)(&set)
                && !fitted_sets.contains(&set)
                && !todo.iter().any(|t| t.0 == set)
            {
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
        // The sets with the most parameters start first (their fits take
        // the most simulations), so that the last fits to end are short
        // ones; the candidates keep `todo`'s order.
        let mut order: Vec<usize> = (0..todo.len()).collect();
        order.sort_by_key(|&j| std::cmp::Reverse(ctx.param_indices(&todo[j].0).len()));
        let started: Vec<&Todo> = order.iter().map(|&j| &todo[j]).collect();
        let fitted: Vec<Candidate> = par_map(
            &started,
            |&(set, d, dbic)| {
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
                let mut c = fit_set(ctx, set, lin.as_deref(), *dbic, opts, base, None);
                c.delta_bic += (rules.penalty)(set);
                c
            },
            |d| progress(d, todo.len(), size + 1),
        );
        let mut new: Vec<Option<Candidate>> = (0..todo.len()).map(|_| None).collect();
        for (&j, c) in order.iter().zip(fitted) {
            new[j] = Some(c);
        }
        let new: Vec<Candidate> = new.into_iter().flatten().collect();
        fitted_sets.extend(todo.into_iter().map(|t| t.0));
        cands.extend(new);
        let snapshot = cands.clone();
        for c in cands.iter_mut() {
            judge(c, &snapshot, opts, ctx);
        }
        let done = match best_significant(&cands) {
            Some(c) => c.explains,
            None => nominal_white,
        };
        if done {
            break;
        }
    }
    cands
}

/// The search with the dictionary's terms (`ext`, on the extended `ctx`),
/// size by size from one. At each size the library's sets are fitted first
/// (from `library_next` on: the sizes not searched before the dictionary
/// was screened), then the sets with terms; the search stops at the first
/// size whose best set explains the run. Once a set with terms explains
/// it, the library's sets of the next size are still fitted when their best
/// linearised ΔBIC is as good as that set's (with its price): two named
/// effects can look like one term, and a library set that explains the run
/// as well is the better answer.
#[allow(clippy::too_many_arguments)]
fn joint_search(
    ctx: &Ctx,
    m: &Measured,
    ext: &discover::Extended,
    library_testable: &[usize],
    library_next: usize,
    base_pred: &Prediction,
    base: &Base,
    opts: &Options,
    progress: Progress,
    prior: Vec<Candidate>,
) -> Vec<Candidate> {
    let first_term = ext.first_term;
    let t = ext.terms_testable;
    let has_term = |set: &[usize]| set.iter().any(|&e| e >= first_term);
    let penalty =
        |set: &[usize]| discover::ebic_price(t, set.iter().filter(|&&e| e >= first_term).count());
    let search = |testable: &[usize], rules: SetRules| {
        search_sets(
            ctx,
            m,
            &ext.screen,
            testable,
            &ext.x_base,
            base_pred,
            base,
            opts,
            progress,
            rules,
        )
    };
    let mut all = prior;
    // The screening ΔBIC of the best set once one with terms explains.
    let mut term_explains: Option<f64> = None;
    for size in 1..=opts.max_effects {
        if size >= library_next && size <= library_testable.len() {
            let fit = term_explains.is_none_or(|lin| {
                best_linear_library(ctx, &ext.screen, library_testable, &ext.x_base, size)
                    .is_some_and(|(d, _)| d <= lin)
            });
            if fit {
                all = search(
                    library_testable,
                    SetRules {
                        prior: all,
                        sizes: size..=size,
                        ..SetRules::library()
                    },
                );
            }
        }
        if term_explains.is_some() || best_explains(&all) || opts.cancel.is_cancelled() {
            break;
        }
        all = search(
            &ext.testable,
            SetRules {
                prior: all,
                eligible: &has_term,
                penalty: &penalty,
                pool: Some(discover::POOL),
                sizes: size..=size,
            },
        );
        if best_explains(&all) {
            term_explains = best_significant(&all).map(|c| c.screening_delta_bic);
        }
    }
    all
}

/// Which sets a search fits, and what they pay beyond the BIC.
struct SetRules<'a> {
    /// Candidates fitted before (the library's, when the dictionary joins):
    /// not fitted again, and judged with the new ones.
    prior: Vec<Candidate>,
    /// Whether a set is searched (every set, or those with a term).
    eligible: &'a (dyn Fn(&[usize]) -> bool + Sync),
    /// Added to a set's ΔBIC: the extended BIC's price of choosing from
    /// many terms (0 for library sets).
    penalty: &'a (dyn Fn(&[usize]) -> f64 + Sync),
    /// Pairs and triples drawn from this many best singles only (`None`:
    /// from every testable effect).
    pool: Option<usize>,
    /// The set sizes searched, in increasing order (up to the options'
    /// `max_effects`); the search stops at the first size whose best set
    /// explains the run.
    sizes: std::ops::RangeInclusive<usize>,
}

impl SetRules<'_> {
    /// Every set, nothing fitted before, no extra price.
    fn library() -> SetRules<'static> {
        SetRules {
            prior: Vec::new(),
            eligible: &|_| true,
            penalty: &|_| 0.0,
            pool: None,
            sizes: 1..=usize::MAX,
        }
    }
}

/// A set's linearised fit on the screening columns: its ΔBIC against the
/// base (without any price for terms), its SSE (whitened, training samples)
/// and the linear step. The camera frame's parameters are not part of it.
fn linear_dbic(
    ctx: &Ctx,
    screen: &Screen,
    set: &[usize],
    x_base: &[f64],
) -> (f64, f64, Option<Vec<f64>>) {
    let n = screen.r_train.len() as f64;
    let idx: Vec<usize> = ctx
        .param_indices(set)
        .into_iter()
        .filter(|i| !ctx.frame.contains(i))
        .collect();
    match linear_fit(screen, ctx, &idx, x_base) {
        Some((s, d)) => (
            n * (s.max(1e-300) / sse(&screen.r_train)).ln() + idx.len() as f64 * n.ln(),
            s,
            Some(d),
        ),
        None => (f64::INFINITY, f64::INFINITY, None),
    }
}

/// The best linearised fit among the library's sets of `size` effects drawn
/// from `testable`: its ΔBIC and its whitened RMS (training samples).
fn best_linear_library(
    ctx: &Ctx,
    screen: &Screen,
    testable: &[usize],
    x_base: &[f64],
    size: usize,
) -> Option<(f64, f64)> {
    let n = screen.r_train.len().max(1) as f64;
    combinations(testable.len(), size)
        .into_iter()
        .map(|comb| {
            let set: Vec<usize> = comb.iter().map(|&c| testable[c]).collect();
            let (dbic, s, _) = linear_dbic(ctx, screen, &set, x_base);
            (dbic, (s / n).sqrt())
        })
        .filter(|(d, _)| d.is_finite())
        .min_by(|a, b| a.0.total_cmp(&b.0))
}

/// The significant candidate of lowest ΔBIC (ties broken by the names).
fn best_significant(cands: &[Candidate]) -> Option<&Candidate> {
    cands.iter().filter(|c| c.significant).min_by(|a, b| {
        a.delta_bic
            .total_cmp(&b.delta_bic)
            .then_with(|| a.effects.cmp(&b.effects))
    })
}

/// Whether the best significant candidate explains the run.
fn best_explains(cands: &[Candidate]) -> bool {
    best_significant(cands).is_some_and(|c| c.explains)
}

/// The chosen set refitted on the scenario's own model, when the search ran
/// on a coarse stand-in (`coarse`).
#[allow(clippy::too_many_arguments)]
fn refit_on_own_model(
    ctx: &Ctx,
    model: &Model,
    coarse: bool,
    cands: &mut [Candidate],
    chosen_set: &mut Option<usize>,
    x_base: &[f64],
    base: &Base,
    frame_effect: Option<usize>,
    opts: &Options,
    progress: Progress,
    penalty: &dyn Fn(&[String]) -> f64,
) {
    // Refit the chosen set on the scenario's own model. The coarse search
    // corrects its stand-in by the nominal run's discretisation error, which
    // is off where a candidate moves the transients (a delay shifts them);
    // another member can soak up that error there. A member the refit
    // no longer needs (its interval includes "off") is dropped, and the set
    // without it, when it was a significant candidate, is refitted and
    // chosen instead.
    if let (Some(_), true) = (*chosen_set, coarse) {
        let fine = Ctx {
            model,
            correction: None,
            ..ctx.with_space(ctx.effects.clone(), ctx.params.clone())
        };
        while let Some(ci) = *chosen_set {
            let c = &cands[ci];
            let set: Vec<usize> = c
                .effects
                .iter()
                .filter_map(|n| ctx.effects.iter().position(|e| e.name == *n))
                .collect();
            let idx = ctx.param_indices(&set);
            let d: Vec<f64> = idx
                .iter()
                .zip(&c.params)
                .map(|(&i, p)| p.value - x_base[i])
                .collect();
            progress(0, 1, opts.max_effects + 2);
            // From the stand-in's fit: the parameters it left uninformed
            // stay at their nominal values, and one parameter's search walks
            // in steps of its interval (the two models' optima differ by
            // their discretisation errors' dependence on it, small beside
            // the parameter's scale).
            let notes: Vec<Option<String>> = c.params.iter().map(|p| p.note.clone()).collect();
            let refit = Refit {
                step: match c.params.as_slice() {
                    [p] if p.ci95.is_finite() && p.ci95 > 0.0 => Some(p.ci95),
                    _ => None,
                },
                notes: &notes,
            };
            let mut f = fit_set(
                &fine,
                &set,
                Some(&d),
                c.screening_delta_bic,
                opts,
                base,
                Some(&refit),
            );
            f.delta_bic += penalty(&f.effects);
            progress(1, 1, opts.max_effects + 2);
            if f.error.is_some() {
                break;
            }
            f.significant = c.significant;
            f.rejected_because = c.rejected_because.clone();
            let frame_name = frame_effect.map(|e| ctx.effects[e].name.as_str());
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
                *chosen_set = Some(j);
                continue;
            }
            cands[ci] = f;
            break;
        }
    }
}
