//! The noise of a quantised channel whose counts jitter: an encoder whose
//! true value jitters by σ before it is counted in steps of q.
//!
//! A channel that only rounds carries the quantiser's error, uniform over one
//! step (q/√12). Jitter before the counting adds to it: for a true value x
//! whose position within a step is uniformly spread (over the holds of a
//! run), the error Q(x + n) − x of a count is the jitter n plus a rounding
//! error uniform over a step and independent of n, so its variance is
//! exactly σ² + q²/12. Where σ is below a step the counts dither between
//! neighbouring levels, and the three-point deviation of
//! [`super::analysis::estimate_noise`] (zero on the staircase's flats) sees
//! none of it. Here σ is found from the counts at rest: over a short block
//! of samples at rest the count varies only by the jitter, with the variance
//! V(u; σ/q) of `round(u + n/q)` at the hold's position u within a step;
//! consecutive counts differ by d with E[d²] = 2 V. The mean of V over the
//! holds, against its mean over a uniform u, g(s) = E_u V(u; s), gives
//! s = σ/q.

use serde::Serialize;

/// Samples per block of the at-rest statistic.
pub const BLOCK: usize = 16;

/// Least number of at-rest blocks from which the jitter is estimated.
pub const MIN_REST_BLOCKS: usize = 8;

/// Largest ratio of a block's scatter about its line to half its mean
/// squared consecutive difference for the block to count as at rest: about
/// 1 for independent scatter (with a spread of about 25% over 16 samples),
/// far above for a smooth swing (1/(1 − cos ω dt) for a mode of ω).
pub const RINGING_RATIO: f64 = 2.5;

/// The jitter of a quantised channel, estimated from its counts at rest.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Dither {
    /// Jitter before the counting, σ, in the channel's unit.
    pub sigma: f64,
    /// The channel's noise √(σ² + q²/12), in its unit.
    pub noise: f64,
    /// Relative standard error of `noise` (from the scatter of the at-rest
    /// blocks' statistic between holds).
    pub rel_se: f64,
    /// At-rest blocks used.
    pub blocks: usize,
}

/// Complementary error function, fractional error below 1.2e-7
/// (Numerical Recipes' Chebyshev fit, `erfcc`).
fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let r = t
        * (-z * z - 1.265_512_23
            + t * (1.000_023_68
                + t * (0.374_091_96
                    + t * (0.096_784_18
                        + t * (-0.186_288_06
                            + t * (0.278_868_07
                                + t * (-1.135_203_98
                                    + t * (1.488_515_87
                                        + t * (-0.822_152_23 + t * 0.170_872_77)))))))))
            .exp();
    if x >= 0.0 { r } else { 2.0 - r }
}

/// Standard normal distribution function Φ(x).
fn phi(x: f64) -> f64 {
    0.5 * erfc(-x / std::f64::consts::SQRT_2)
}

/// Variance, in steps², of `round(u + s n)` for n standard normal: the
/// count's scatter at a fixed position u (in steps, within ±1/2) and
/// jitter s (steps).
pub fn count_variance(u: f64, s: f64) -> f64 {
    if s <= 0.0 {
        return 0.0;
    }
    let k = (6.0 * s).ceil() as i64 + 2;
    let (mut m1, mut m2) = (0.0, 0.0);
    for m in -k..=k {
        let mf = m as f64;
        let p = phi((mf + 0.5 - u) / s) - phi((mf - 0.5 - u) / s);
        m1 += p * mf;
        m2 += p * mf * mf;
    }
    (m2 - m1 * m1).max(0.0)
}

/// g(s) = E_u V(u; s) over u uniform in one step (midpoint rule on 200
/// points), steps².
pub fn mean_count_variance(s: f64) -> f64 {
    const U: usize = 200;
    (0..U)
        .map(|j| count_variance((j as f64 + 0.5) / U as f64 - 0.5, s))
        .sum::<f64>()
        / U as f64
}

/// The s ≥ 0 with g(s) = v (bisection; g rises from 0 at s = 0 toward
/// s² + 1/12), capped at 20 steps.
pub fn invert_mean_variance(v: f64) -> f64 {
    if v <= 0.0 {
        return 0.0;
    }
    let (mut lo, mut hi) = (0.0, 20.0);
    if mean_count_variance(hi) <= v {
        return hi;
    }
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if mean_count_variance(mid) < v {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// The jitter of a channel of `values` counted in steps of `q` (its unit),
/// from its blocks of [`BLOCK`] consecutive samples at rest: a block is at
/// rest when the least-squares line through its counts travels by at most
/// three of its own standard errors (which, for counts that never change,
/// is no travel at all) and its scatter about that line is no more than its
/// consecutive differences show ([`RINGING_RATIO`]: a swing within the
/// block is motion), and no change between consecutive counts exceeds
/// 1.5 steps plus five standard deviations of the others (a jump at an
/// input step, which the two tests above miss at a block's edge). `None`
/// with fewer than [`MIN_REST_BLOCKS`] such
/// blocks (a channel always in motion: its counts then sweep every
/// position within a step and the three-point deviation sees the noise).
pub fn dither_noise(values: &[f64], q: f64) -> Option<Dither> {
    if !(q > 0.0 && q.is_finite()) {
        return None;
    }
    let b = BLOCK;
    let kbar = (b as f64 - 1.0) / 2.0;
    let sxx: f64 = (0..b).map(|k| (k as f64 - kbar).powi(2)).sum();
    // Per at-rest block: its V estimate and whether it follows the previous
    // block (the same hold).
    let mut rest: Vec<(f64, bool)> = Vec::new();
    let mut prev_rest_block = None;
    for (bi, blk) in values.chunks_exact(b).enumerate() {
        let c: Vec<f64> = blk.iter().map(|v| ((v - blk[0]) / q).round()).collect();
        let d2: f64 = c.windows(2).map(|w| (w[1] - w[0]).powi(2)).sum();
        let v_hat = d2 / (2.0 * (b as f64 - 1.0));
        let cbar = c.iter().sum::<f64>() / b as f64;
        let slope = (0..b)
            .map(|k| (k as f64 - kbar) * (c[k] - cbar))
            .sum::<f64>()
            / sxx;
        let travel = (slope * (b as f64 - 1.0)).abs();
        let sd_travel = (v_hat / sxx).sqrt() * (b as f64 - 1.0);
        // Scatter about the line: for counts that scatter independently it
        // is about v_hat (von Neumann: consecutive differences carry twice
        // the variance); a smooth swing (a mode ringing within the block)
        // has far more scatter than its consecutive differences show.
        let resid = (0..b)
            .map(|k| (c[k] - cbar - slope * (k as f64 - kbar)).powi(2))
            .sum::<f64>()
            / (b as f64 - 2.0);
        // A jump (a step of the input) is no jitter: the largest change must
        // be within reach of the others' scatter.
        let dmax = c
            .windows(2)
            .map(|w| (w[1] - w[0]).abs())
            .fold(0.0, f64::max);
        let v_others = (d2 - dmax * dmax) / (2.0 * (b as f64 - 2.0));
        let no_jump = dmax <= 1.5 + 5.0 * (2.0 * v_others).sqrt();
        if no_jump && travel <= 3.0 * sd_travel && resid <= RINGING_RATIO * v_hat {
            rest.push((v_hat, prev_rest_block == Some(bi.wrapping_sub(1))));
            prev_rest_block = Some(bi);
        }
    }
    if rest.len() < MIN_REST_BLOCKS {
        return None;
    }
    let v_mean = rest.iter().map(|r| r.0).sum::<f64>() / rest.len() as f64;
    let s = invert_mean_variance(v_mean);
    let noise = q * (s * s + 1.0 / 12.0).sqrt();
    // Uncertainty: the blocks of one hold share its position u, so the
    // scatter is taken between holds (runs of consecutive at-rest blocks).
    let mut holds: Vec<(f64, usize)> = Vec::new();
    for &(v, follows) in &rest {
        match holds.last_mut() {
            Some(h) if follows => {
                h.0 += v;
                h.1 += 1;
            }
            _ => holds.push((v, 1)),
        }
    }
    let means: Vec<f64> = holds.iter().map(|h| h.0 / h.1 as f64).collect();
    let se_v = if means.len() >= 2 {
        let mu = means.iter().sum::<f64>() / means.len() as f64;
        let var = means.iter().map(|m| (m - mu).powi(2)).sum::<f64>() / (means.len() - 1) as f64;
        (var / means.len() as f64).sqrt()
    } else {
        // One hold: its u is unknown, the mean of V over u is not known
        // better than V itself.
        v_mean
    };
    // noise² = q² (s² + 1/12) and dv = g'(s) ds.
    let ds = 1e-4_f64.max(1e-3 * s);
    let slope = (mean_count_variance(s + ds) - mean_count_variance((s - ds).max(0.0)))
        / (s + ds - (s - ds).max(0.0));
    let rel_se = if slope > 0.0 && s > 0.0 {
        s * (se_v / slope) / (s * s + 1.0 / 12.0)
    } else {
        // No flips at all: V = 0 is exact on every hold, and the quantiser
        // alone is left.
        0.0
    };
    Some(Dither {
        sigma: s * q,
        noise,
        rel_se,
        blocks: rest.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use rand_distr::StandardNormal;

    /// Φ against known values (tolerance 1e-7, the fit's accuracy).
    #[test]
    fn normal_distribution_function() {
        for (x, want) in [
            (0.0, 0.5),
            (1.0, 0.841_344_746),
            (-1.96, 0.024_997_895),
            (3.0, 0.998_650_102),
        ] {
            assert!((phi(x) - want).abs() < 1e-7, "Φ({x}) = {}", phi(x));
        }
    }

    /// g(s) → s² + 1/12 for jitter over several steps (Sheppard: the
    /// rounding's bias vanishes; tolerance 1e-6), g(0) = 0, and g rises.
    #[test]
    fn mean_count_variance_limits() {
        assert_eq!(mean_count_variance(0.0), 0.0);
        for s in [1.0, 2.0, 3.0] {
            let g = mean_count_variance(s);
            assert!((g - (s * s + 1.0 / 12.0)).abs() < 1e-6, "{s}: {g}");
        }
        let mut last = 0.0;
        for k in 1..40 {
            let g = mean_count_variance(k as f64 * 0.05);
            assert!(g > last, "{k}");
            last = g;
        }
        // Inversion: round trip to 1e-9.
        for s in [0.05, 0.3, 0.7, 1.5] {
            assert!((invert_mean_variance(mean_count_variance(s)) - s).abs() < 1e-9);
        }
    }

    /// Counts of holds at random positions (uniform within a step), 0.5 s
    /// each at 200 Hz, with short ramps between them, jittered by σ before
    /// the counting: the estimate of √(σ² + q²/12) for σ from 0 to 2 steps.
    /// Reference: that formula at the true σ; tolerance 10% (40 holds give
    /// the mean of V over u to about 5-8% at s = 0.3, where V varies most
    /// with u, and 1-3% from one step up). The estimate's own standard
    /// error must cover its error (within 3 of them, or 2%).
    #[test]
    fn jitter_from_zero_to_two_steps() {
        let q = 1e-4;
        for (i, s) in [0.0, 0.1, 0.3, 0.5, 1.0, 2.0].into_iter().enumerate() {
            let mut rng = ChaCha8Rng::seed_from_u64(20 + i as u64);
            let mut vals = Vec::new();
            let mut x = 0.0;
            for _ in 0..40 {
                let target = x + (rng.random::<f64>() - 0.5) * 40.0 * q;
                for k in 0..20 {
                    let y = x + (target - x) * k as f64 / 20.0;
                    let n: f64 = rng.sample(StandardNormal);
                    vals.push(((y + s * q * n) / q).round() * q);
                }
                x = target;
                for _ in 0..100 {
                    let n: f64 = rng.sample(StandardNormal);
                    vals.push(((x + s * q * n) / q).round() * q);
                }
            }
            let d = dither_noise(&vals, q).expect("holds to judge from");
            let want = q * (s * s + 1.0 / 12.0_f64).sqrt();
            let err = d.noise / want - 1.0;
            assert!(err.abs() < 0.10, "s = {s}: {} vs {want} ({d:?})", d.noise);
            assert!(
                err.abs() <= (3.0 * d.rel_se).max(0.02),
                "s = {s}: error {err:.3} vs its standard error {:.3}",
                d.rel_se
            );
        }
    }

    /// Always in motion, a steady ramp of a quarter step per sample or a
    /// mode ringing at 14 Hz with 5 steps of amplitude (200 Hz, 0.3 steps of
    /// jitter): no block is at rest, and no estimate is made.
    #[test]
    fn a_moving_channel_has_no_rest_blocks() {
        let q = 1e-4;
        let vals: Vec<f64> = (0..2000)
            .map(|k| ((k as f64 * 0.25 * q) / q).round() * q)
            .collect();
        assert_eq!(dither_noise(&vals, q), None);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let vals: Vec<f64> = (0..2000)
            .map(|k| {
                let t = k as f64 / 200.0;
                let x = 5.0 * q * (2.0 * std::f64::consts::PI * 14.0 * t).sin();
                let n: f64 = rng.sample(StandardNormal);
                ((x + 0.3 * q * n) / q).round() * q
            })
            .collect();
        assert_eq!(dither_noise(&vals, q), None);
    }
}
