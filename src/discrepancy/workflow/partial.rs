//! When no set explains the whole run: find where the model stops holding,
//! and whether a library set explains the run up to there. The workflow is
//! run again on the samples before a cut only (nothing after it enters the
//! fit): first at the times where the best partial model or the nominal one
//! leaves the noise (or its own level at the start), then, when none of
//! those gives an explained start, at the block boundaries between input
//! events by bisection, for the longest start a library set explains. A set
//! it names is reported with the window it holds for (up to where the model
//! with that set leaves the noise on the whole run), never as found for the
//! whole run.

use super::super::analysis::Noise;
use super::super::blocks::{Onset, cuts, onset, onset_relative};
use super::super::measured::{Channel, Measured};
use super::super::predict::{Prediction, predict_measured};
use super::outcome::{Outcome, PartialWindow, VerdictKind};
use crate::sim::{Model, Scenario};

/// Fewest samples before a cut that a run on them alone is tried with.
pub(super) const MIN_PARTIAL_SAMPLES: usize = 40;

/// The first `k` samples of `m`.
pub(super) fn truncated(m: &Measured, k: usize) -> Measured {
    Measured {
        times: m.times[..k].to_vec(),
        channels: m
            .channels
            .iter()
            .map(|c| Channel {
                values: c.values[..k].to_vec(),
                ..c.clone()
            })
            .collect(),
    }
}

/// The times to try cutting the run at, earliest-known first: where the
/// best partial model leaves the noise, where it leaves its own early
/// level, where the nominal model leaves its own early level. Cuts on the
/// run's start are left out; at most two distinct cuts.
fn cut_times(
    sc: &Scenario,
    m: &Measured,
    noise: &Noise,
    nominal: &Prediction,
    partial: &Prediction,
) -> Vec<f64> {
    let mut out: Vec<f64> = Vec::new();
    let candidates = [
        onset(sc, m, partial, noise),
        onset_relative(sc, m, partial, noise),
        onset_relative(sc, m, nominal, noise),
    ];
    for o in candidates.into_iter().flatten() {
        if !o.from_start && !out.iter().any(|t| (t - o.t).abs() < 0.05) {
            out.push(o.t);
        }
        if out.len() == 2 {
            break;
        }
    }
    out
}

/// The set that explains `m` up to a time, when there is one (see the
/// module docs). `rerun` runs the workflow on a shorter measurement.
pub(super) fn partial_window(
    sc: &Scenario,
    m: &Measured,
    model: &Model,
    noise: &Noise,
    nominal: &Prediction,
    partial: &Prediction,
    rerun: impl Fn(&Measured) -> Option<Outcome>,
) -> Option<(PartialWindow, Prediction)> {
    // One try: the start before `cut`, explained or not.
    let attempt = |cut: f64| -> Option<(PartialWindow, Prediction)> {
        let k = m
            .times
            .iter()
            .position(|&t| t >= cut)
            .unwrap_or(m.times.len());
        if k < MIN_PARTIAL_SAMPLES || k >= m.times.len() {
            return None;
        }
        let out = rerun(&truncated(m, k))?;
        if out.kind != VerdictKind::Explained {
            return None;
        }
        // The set over the whole run: where it leaves the noise.
        let with = model.with_effects(out.effects.clone()).ok()?;
        let full = predict_measured(&with, sc, m, None).ok()?;
        let from: Option<Onset> = onset(sc, m, &full, noise);
        if from.as_ref().is_some_and(|o| {
            o.from_start || o.t <= m.times[MIN_PARTIAL_SAMPLES.min(m.times.len() - 1)]
        }) {
            return None;
        }
        let t1 = from.as_ref().map_or(cut, |o| o.t);
        Some((
            PartialWindow {
                effects: out.chosen,
                params: out.params,
                t0: m.times[0],
                t1,
                unexplained_from: from,
            },
            full,
        ))
    };
    for cut in cut_times(sc, m, noise, nominal, partial) {
        if let Some(found) = attempt(cut) {
            return Some(found);
        }
    }
    // Bisection over the block boundaries: the longest explained start.
    let bounds: Vec<f64> = {
        let c = cuts(sc, m, None);
        c[1..c.len() - 1].to_vec()
    };
    let (mut lo, mut hi) = (0usize, bounds.len());
    let mut best = None;
    while lo < hi {
        let mid = (lo + hi) / 2;
        match attempt(bounds[mid]) {
            Some(found) => {
                best = Some(found);
                lo = mid + 1;
            }
            None => hi = mid,
        }
    }
    best
}
