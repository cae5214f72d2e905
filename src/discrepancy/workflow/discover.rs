//! Discovery: when no library set explains the run, the terms of the
//! dictionary ([`crate::discrepancy::dictionary`]) join the library's
//! effects in the search, under the same rules (screening, testability,
//! linearised ranking, joint fits, the choice's safeguards) and one more:
//! a set with terms pays the extended BIC's price 2 ln C(T, k) for choosing
//! its k terms among the T testable ones (Chen & Chen, Biometrika 95, 2008),
//! so that a large dictionary does not turn noise into discoveries.
//!
//! The terms are fitted through the simulator (output error): the run's
//! measured channels are compared with simulated ones, never differentiated.

use super::super::dictionary::{self, Entry};
use super::super::measured::Measured;
use super::super::predict::Prediction;
use super::outcome::Progress;
use super::screen::{Column, Screen, screen_columns, testability};
use super::search::{Base, Ctx, Param, SearchEffect, dictionary_screen_model};
use crate::sim::Model;

/// Pairs and triples of the discovery are drawn from this many best singles
/// (by their linearised ΔBIC): the dictionary has hundreds of entries, and
/// a term that does nothing alone rarely completes a set.
pub(super) const POOL: usize = 24;

/// The search space with the dictionary's terms after the library's
/// effects.
pub(super) struct Extended {
    pub(super) effects: Vec<SearchEffect>,
    pub(super) params: Vec<Param>,
    /// Index of the first term in `effects`.
    pub(super) first_term: usize,
    pub(super) screen: Screen,
    /// Testable effects: the library's, then the terms'.
    pub(super) testable: Vec<usize>,
    /// Testable terms.
    pub(super) terms_testable: usize,
    /// Dictionary entries screened.
    pub(super) terms_screened: usize,
    pub(super) x_base: Vec<f64>,
}

/// Screen the dictionary of `model` (the scenario's own model: the
/// dictionary's sizes come from its springs) on the search's `ctx`, with
/// guider forces switched on at t = 0 and at `switch_on`, and join it to
/// the library's screening.
#[allow(clippy::too_many_arguments)]
pub(super) fn extend(
    ctx: &Ctx,
    model: &Model,
    m: &Measured,
    screen: &Screen,
    testable: &[usize],
    x_base: &[f64],
    base_pred: &Prediction,
    switch_on: &[f64],
    progress: Progress,
) -> Extended {
    let entries: Vec<Entry> = dictionary::dictionary(model, switch_on);
    // A term the scenario already has is part of the nominal model, not a
    // candidate (fitting it from zero would change the base): it is not
    // screened, so it is never testable.
    let in_base: Vec<bool> = entries
        .iter()
        .map(|e| ctx.base.terms.iter().any(|t| t.name() == e.term.name()))
        .collect();
    let first_term = ctx.effects.len();
    let first_param = ctx.params.len();
    let mut effects = ctx.effects.clone();
    let mut params = ctx.params.clone();
    // Index of each entry's first parameter.
    let mut at = Vec::with_capacity(entries.len());
    for (k, e) in entries.iter().enumerate() {
        at.push(params.len());
        for p in &e.params {
            params.push(Param {
                effect: first_term + k,
                spec: p.clone(),
            });
        }
        effects.push(SearchEffect {
            name: e.term.name(),
            term: Some(e.term.clone()),
        });
    }
    let mut x_ext = x_base.to_vec();
    x_ext.extend(params[first_param..].iter().map(|p| p.spec.off));
    let ext = ctx.with_space(effects.clone(), params.clone());
    // Simulated columns: every entry that is not a sum of others.
    let simulated: Vec<usize> = entries
        .iter()
        .enumerate()
        .filter(|(k, e)| e.parts.is_empty() && !in_base[*k])
        .flat_map(|(k, e)| at[k]..at[k] + e.params.len())
        .collect();
    // The columns from the screening model, against its own nominal run
    // (the stand-in's where there is none, or where that run fails).
    let screening = dictionary_screen_model(model);
    let coarse = screening.as_ref().and_then(|sm| {
        let c = Ctx {
            model: sm,
            correction: None,
            ..ext.with_space(effects.clone(), params.clone())
        };
        let base = c.predict(&c.base)?;
        Some((c, base))
    });
    let cols = match &coarse {
        Some((c, base)) => screen_columns(c, m, base, &x_ext, &simulated, progress, 1),
        None => screen_columns(&ext, m, base_pred, &x_ext, &simulated, progress, 1),
    };
    let mut j_train = screen.j_train.clone();
    let mut j_judge = screen.j_judge.clone();
    j_train.resize(params.len(), None);
    j_judge.resize(params.len(), None);
    for (&i, c) in simulated.iter().zip(cols) {
        if let Some((a, b)) = c {
            j_train[i] = Some(a);
            j_judge[i] = Some(b);
        }
    }
    // A term on every chamber at once is, to first order, the sum of the
    // same term on each chamber.
    for (k, e) in entries.iter().enumerate() {
        if e.parts.is_empty() || in_base[k] {
            continue;
        }
        let sum = |cols: &Vec<Option<Column>>| -> Option<Column> {
            let mut out: Option<Vec<f64>> = None;
            for &part in &e.parts {
                let c = cols[at[part]].as_ref()?;
                match &mut out {
                    None => out = Some(c.iter().map(|&v| f64::from(v)).collect()),
                    Some(o) => o.iter_mut().zip(c).for_each(|(a, &b)| *a += f64::from(b)),
                }
            }
            out.map(|o| o.into_iter().map(|v| v as f32).collect())
        };
        j_train[at[k]] = sum(&j_train);
        j_judge[at[k]] = sum(&j_judge);
    }
    let screen = Screen {
        r_train: screen.r_train.clone(),
        j_train,
        j_judge,
        gram: None,
    }
    .with_gram();
    let term_params: Vec<usize> = (first_param..params.len()).collect();
    let (term_testable, _) = testability(&ext, &screen, &term_params, None);
    let term_testable: Vec<usize> = term_testable
        .into_iter()
        .filter(|&e| e >= first_term)
        .collect();
    let mut all = testable.to_vec();
    all.extend(&term_testable);
    Extended {
        effects,
        params,
        first_term,
        terms_testable: term_testable.len(),
        terms_screened: entries.len(),
        screen,
        testable: all,
        x_base: x_ext,
    }
}

/// The extended BIC's price of a set with `k` terms chosen among `t`
/// testable ones: 2 ln C(t, k).
pub(super) fn ebic_price(t: usize, k: usize) -> f64 {
    if k == 0 || k > t {
        return 0.0;
    }
    let ln_choose: f64 = (0..k)
        .map(|j| ((t - j) as f64).ln() - ((j + 1) as f64).ln())
        .sum();
    2.0 * ln_choose
}

/// The base of the search with the terms' parameters at zero.
pub(super) fn extended_base(base: &Base, x: &[f64]) -> Base {
    Base {
        x: x.to_vec(),
        k: base.k,
        n: base.n,
        sse: base.sse,
        holdout_mse: base.holdout_mse,
        holdout_gap: base.holdout_gap,
    }
}

/// How far before an onset guider forces also switch on, s: the CUSUM places
/// a change a few samples late when the change is small against the noise
/// (40 ms at 100 Hz for a 1 N push on a 5-guider robot), and a force that
/// starts late leaves a transient that a second term would soak up.
pub(super) const SWITCH_LEADS: [f64; 3] = [0.0, 0.025, 0.05];

/// The switch-on times of guider forces: each onset (s) of the nominal
/// residual and of the best partial candidate's, and [`SWITCH_LEADS`]
/// before it, when after the start; in increasing order, each once.
pub(super) fn switch_times(onsets: &[Option<f64>]) -> Vec<f64> {
    let mut out: Vec<f64> = Vec::new();
    for t in onsets.iter().flatten() {
        for lead in SWITCH_LEADS {
            let s = ((t - lead) * 1e6).round() / 1e6;
            if s > 0.0 && !out.iter().any(|u| (u - s).abs() < 1e-9) {
                out.push(s);
            }
        }
    }
    out.sort_by(f64::total_cmp);
    out
}

#[cfg(test)]
mod tests {
    use super::ebic_price;

    #[test]
    fn switch_times_lead_each_onset() {
        let t = super::switch_times(&[Some(10.04), None, Some(0.01)]);
        assert_eq!(t, vec![0.01, 9.99, 10.015, 10.04]);
    }

    #[test]
    fn the_ebic_price_is_twice_the_log_of_the_binomial() {
        // Reference: C(200, 1) = 200, C(200, 2) = 19900, C(5, 5) = 1.
        assert!((ebic_price(200, 1) - 2.0 * 200f64.ln()).abs() < 1e-12);
        assert!((ebic_price(200, 2) - 2.0 * 19900f64.ln()).abs() < 1e-9);
        assert!(ebic_price(5, 5).abs() < 1e-12);
        assert_eq!(ebic_price(3, 0), 0.0);
    }
}
