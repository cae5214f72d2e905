//! What the screening and the fits share: the search space (every candidate
//! parameter), the model they simulate (the scenario's own, or a coarse
//! stand-in corrected by the nominal run), the residuals, the nominal base,
//! and the parallel map they run on.

use super::super::analysis::{Noise, whitened};
use super::super::dictionary;
use super::super::library::{self, EffectSpec, LIBRARY, ParamSpec};
use super::super::measured::Measured;
use super::super::predict::{Cancel, Prediction, predict_measured};
use super::options::Options;
use super::validation::Validation;
use crate::sim::{Effects, Model, Scenario};
use std::sync::atomic::{AtomicUsize, Ordering};

/// Most worker threads of the parallel map.
pub(super) const MAX_THREADS: usize = 16;

/// Run `f` on a rayon pool of `threads` workers (at most [`MAX_THREADS`]),
/// on which every parallel part of the workflow inside it runs: the
/// [`par_map`]s and the fits' difference Jacobians
/// ([`crate::discrepancy::fit::fit_bounded`]). Where no threads can be
/// had, a pool of the calling thread alone. A worker's panic is raised
/// again here.
pub(super) fn on_pool<R: Send>(threads: usize, f: impl FnOnce() -> R + Send) -> R {
    let workers = threads.clamp(1, MAX_THREADS);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(workers)
        .build()
        .or_else(|_| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(1)
                .use_current_thread()
                .build()
        });
    match pool {
        Ok(pool) => pool.install(f),
        Err(_) => f(),
    }
}

/// Map `f` over `items` on the current rayon pool ([`on_pool`]); the
/// results come back in the order of `items`, whatever the timing, and each
/// depends only on its item, so the output is the same bit for bit on any
/// number of threads. `progress(done)` is called after each item. A
/// worker's panic is raised again here.
pub(super) fn par_map<T: Sync, R: Send>(
    items: &[T],
    f: impl Fn(&T) -> R + Sync,
    progress: impl Fn(usize) + Sync,
) -> Vec<R> {
    use rayon::prelude::*;
    let done = AtomicUsize::new(0);
    items
        .par_iter()
        .map(|x| {
            let r = f(x);
            progress(done.fetch_add(1, Ordering::Relaxed) + 1);
            r
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::{on_pool, par_map};

    #[test]
    fn par_map_keeps_the_order_on_any_number_of_threads() {
        // Reference: the sequential map. Uneven work per item makes the
        // workers finish out of order.
        let items: Vec<u64> = (0..200).collect();
        let f = |&i: &u64| {
            let mut x = i as f64 + 0.5;
            for _ in 0..(i % 7) * 1000 {
                x = (x * 1.000_001).sin() + i as f64;
            }
            x
        };
        let seq: Vec<f64> = items.iter().map(f).collect();
        for threads in [1, 2, 3, 8] {
            let count = std::sync::atomic::AtomicUsize::new(0);
            let par = on_pool(threads, || {
                par_map(&items, f, |_| {
                    count.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                })
            });
            let same = par
                .iter()
                .zip(&seq)
                .all(|(a, b)| a.to_bits() == b.to_bits());
            assert!(same && par.len() == seq.len(), "{threads} threads");
            assert_eq!(count.into_inner(), items.len());
        }
    }

    #[test]
    fn a_workers_panic_reaches_the_caller() {
        let r = std::panic::catch_unwind(|| {
            on_pool(2, || {
                par_map(
                    &[1, 2, 3],
                    |&i: &i32| if i == 2 { panic!("two") } else { i },
                    |_| {},
                )
            })
        });
        assert!(r.is_err());
    }
}

/// An effect of the search: a library effect (by its name), or a term of
/// the discovery dictionary (its values zero until fitted).
#[derive(Clone, Debug)]
pub(super) struct SearchEffect {
    pub(super) name: String,
    pub(super) term: Option<crate::sim::terms::Term>,
}

impl SearchEffect {
    pub(super) fn library(e: &EffectSpec) -> Self {
        Self {
            name: e.name.to_string(),
            term: None,
        }
    }
}

/// A parameter of the search: its effect and spec.
#[derive(Clone, Debug)]
pub(super) struct Param {
    pub(super) effect: usize,
    pub(super) spec: ParamSpec,
}

pub(super) struct Ctx<'a> {
    /// The model the fits simulate: the scenario's, or its coarse stand-in.
    pub(super) model: &'a Model,
    /// With a coarse model: the fine nominal run minus the coarse one, added
    /// to every coarse prediction (the integration error barely depends on
    /// small parameter changes, so the sum tracks the fine run).
    pub(super) correction: Option<&'a Prediction>,
    pub(super) sc: &'a Scenario,
    pub(super) m: &'a Measured,
    pub(super) noise: Noise,
    pub(super) val: Validation,
    pub(super) sims: &'a AtomicUsize,
    /// The effects of the nominal model (the scenario's own `[effects]`).
    pub(super) base: Effects,
    /// Candidate effects (library effects, then dictionary terms) and every
    /// parameter.
    pub(super) effects: Vec<SearchEffect>,
    pub(super) params: Vec<Param>,
    /// Parameter indices of the camera frame (fitted with every set).
    pub(super) frame: Vec<usize>,
    /// Once set, every prediction fails at once (the run is cancelled).
    pub(super) cancel: &'a Cancel,
}

impl<'a> Ctx<'a> {
    /// The same model and data with another search space.
    pub(super) fn with_space(&self, effects: Vec<SearchEffect>, params: Vec<Param>) -> Ctx<'a> {
        Ctx {
            model: self.model,
            correction: self.correction,
            sc: self.sc,
            m: self.m,
            noise: self.noise.clone(),
            val: self.val.clone(),
            sims: self.sims,
            base: self.base.clone(),
            effects,
            params,
            frame: self.frame.clone(),
            cancel: self.cancel,
        }
    }

    pub(super) fn predict(&self, fx: &Effects) -> Option<Prediction> {
        self.sims.fetch_add(1, Ordering::Relaxed);
        let model = self.model.with_effects(fx.clone()).ok()?;
        let mut p = predict_measured(&model, self.sc, self.m, Some(self.cancel)).ok()?;
        if let Some(c) = self.correction {
            p.add(c);
        }
        Some(p)
    }

    /// The effects with parameters `idx` set to `x`; the others at the base.
    pub(super) fn build(&self, idx: &[usize], x: &[f64]) -> Effects {
        let mut fx = self.base.clone();
        // Group by effect, in parameter order.
        let mut i = 0;
        while i < idx.len() {
            let e = self.params[idx[i]].effect;
            let first = self.first_param(e);
            let effect = &self.effects[e];
            let name = effect.name.as_str();
            match &effect.term {
                None => {
                    let mut vals = library::get_for(&fx, name, &self.sc.robot);
                    while i < idx.len() && self.params[idx[i]].effect == e {
                        vals[idx[i] - first] = x[i];
                        i += 1;
                    }
                    library::set(&mut fx, name, &vals);
                }
                Some(term) => {
                    let at = fx.terms.iter().position(|t| t.name() == name);
                    let mut vals = at.map_or_else(
                        || dictionary::values(term),
                        |j| dictionary::values(&fx.terms[j]),
                    );
                    while i < idx.len() && self.params[idx[i]].effect == e {
                        vals[idx[i] - first] = x[i];
                        i += 1;
                    }
                    let t = dictionary::with_values(term, &vals);
                    match at {
                        Some(j) => fx.terms[j] = t,
                        None => fx.terms.push(t),
                    }
                }
            }
        }
        fx
    }

    pub(super) fn first_param(&self, e: usize) -> usize {
        self.params.iter().position(|p| p.effect == e).unwrap_or(0)
    }

    pub(super) fn param_indices(&self, effects: &[usize]) -> Vec<usize> {
        let mut v: Vec<usize> = (0..self.params.len())
            .filter(|&i| effects.contains(&self.params[i].effect))
            .collect();
        v.extend(self.frame.iter().copied());
        v.sort_unstable();
        v.dedup();
        v
    }

    /// Training residual with the priors of `idx` at `x` appended.
    pub(super) fn train_residual(&self, p: &Prediction, idx: &[usize], x: &[f64]) -> Vec<f64> {
        let mut r = whitened(self.m, p, &self.noise, self.val.train());
        for (j, &i) in idx.iter().enumerate() {
            if let Some(sd) = self.params[i].spec.prior_sd {
                r.push((x[j] - self.params[i].spec.off) / sd);
            }
        }
        r
    }

    pub(super) fn holdout_mse(&self, p: &Prediction) -> f64 {
        let r = whitened(self.m, p, &self.noise, self.val.judge());
        r.iter().map(|v| v * v).sum::<f64>() / r.len().max(1) as f64
    }
}

pub(super) fn sse(r: &[f64]) -> f64 {
    r.iter().map(|v| v * v).sum()
}

/// The nominal (base) model of the search.
pub(super) struct Base {
    /// Every parameter's value in the base model.
    pub(super) x: Vec<f64>,
    /// Number of parameters fitted in the base (the camera frame).
    pub(super) k: usize,
    /// Number of training residuals (data only).
    pub(super) n: usize,
    pub(super) sse: f64,
    pub(super) holdout_mse: f64,
    pub(super) holdout_gap: f64,
}

/// Step of the coarse stand-in model of the search, s.
pub const COARSE_DT: f64 = 2e-3;

/// Step of the model that screens the discovery's dictionary, s. The
/// dictionary's columns only rank its terms and start their fits, which run
/// on the stand-in of [`COARSE_DT`]; its terms are forces and changes of
/// the chambers' springs and dampers, whose responses a step of 5 ms still
/// resolves at the 10 ms of a 100 Hz measurement (a delay, which needs the
/// finer step, is a library effect and not in the dictionary). Each column
/// then costs 40% of the stand-in's simulation.
pub const DICTIONARY_SCREEN_DT: f64 = 5e-3;

/// The model that screens the dictionary (ROS23 at
/// [`DICTIONARY_SCREEN_DT`]), when `model`'s own step is finer.
pub(super) fn dictionary_screen_model(model: &Model) -> Option<Model> {
    if model.integration().dt >= DICTIONARY_SCREEN_DT {
        return None;
    }
    model
        .with_integration(DICTIONARY_SCREEN_DT, crate::sim::IntegratorKind::Ros23)
        .ok()
}

/// The coarse stand-in for `model` (ROS23 at [`COARSE_DT`]), when the
/// model's own step is finer.
pub(super) fn coarse_model(model: &Model) -> Option<Model> {
    if model.integration().dt >= COARSE_DT {
        return None;
    }
    model
        .with_integration(COARSE_DT, crate::sim::IntegratorKind::Ros23)
        .ok()
}

/// The search space: the candidate effects of the options (and the camera
/// frame, with `register`), every parameter of each with the scenario's own
/// value as its nominal one, the frame's parameter indices and the frame's
/// effect index.
pub(super) fn search_space(
    scenario: &Scenario,
    opts: &Options,
) -> (Vec<SearchEffect>, Vec<Param>, Vec<usize>, Option<usize>) {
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
        let nominal = library::get_for(&scenario.effects, e.name, &scenario.robot);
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
    let effects = effects.into_iter().map(SearchEffect::library).collect();
    (effects, params, frame, frame_effect)
}
