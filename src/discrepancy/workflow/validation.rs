//! Stage 1, the validation windows: which samples the fits see and which
//! judge them.

use super::super::analysis::Window;
use crate::sim::Scenario;
use serde::Serialize;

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
