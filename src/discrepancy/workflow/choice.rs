//! Stage 4, the choice: the safeguards a set must pass to count (ΔBIC,
//! held-out gain, each member earning its place and excluding "off"), and
//! when a set brings the residual to the noise.

use super::options::Options;
use super::outcome::Candidate;
use super::search::Ctx;

/// Whitened residual RMS up to which a model "agrees with the data": the
/// residual is at most 25% above the estimated noise.
pub const AGREE_RMS: f64 = 1.25;

/// No strong structure: the residual's lag-1 autocorrelation is below its
/// white-noise limit or below 0.25 (a small share of the residual correlated
/// from sample to sample, as a parameter error inside its interval leaves).
pub(super) fn white_enough(r1: f64, lim: f64) -> bool {
    r1 <= lim.max(0.25)
}

/// `a < b`, false when either is NaN (a NaN statistic fails its safeguard).
pub(super) fn below(a: f64, b: f64) -> bool {
    a < b
}

/// The members of `c` none of whose parameters' 95% intervals exclude the
/// value that switches the effect off: the fit does not need them.
pub(super) fn idle_members(c: &Candidate, ctx: &Ctx) -> Vec<String> {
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
pub(super) fn judge(c: &mut Candidate, all: &[Candidate], opts: &Options, ctx: &Ctx) {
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
