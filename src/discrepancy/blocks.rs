//! Where and when a model fails, on every measured channel: the run cut into
//! blocks between its input events with each block's whitened RMS per
//! channel kind, and the onset, the first time the residual leaves the
//! noise, with the channel it leaves on.
//!
//! The onset is found by a one-sided CUSUM on each channel's squared
//! whitened residual (Page's test): S_k = max(0, S_{k−1} + z_k² − (1 +
//! [`CUSUM_DRIFT`])), an alarm when S_k exceeds [`CUSUM_ALARM`], and the
//! change placed between the last reset (S = 0) and the alarm where it best
//! splits the white level from the level after the alarm (see
//! `change_point`). A white residual (z ~ N(0, 1)) drifts
//! down by 1 per sample and reaches the alarm level with a probability below
//! 1e-6 per sample; a residual of 40 noise σ alarms on its first sample. The
//! earliest change over every channel is the onset.
//!
//! A cable length is compared up to a constant (its encoder counts from
//! wherever it started, [`super::analysis::channel_offset`]); here that
//! constant is the mean residual over the run's start (the first block
//! between input events, at most its first tenth) and, once an onset is
//! found, over the samples before it, so that a failure late in the run does
//! not shift the early residuals off the noise. The onset and the offset are
//! found in turn, three times at most.

use super::analysis::Noise;
use super::measured::{Measured, Quantity};
use super::predict::Prediction;
use crate::sim::Scenario;
use serde::Serialize;

/// Drift of the CUSUM above the white residual's mean square of 1: a
/// residual whose mean square stays below 1 + this is not a change.
pub const CUSUM_DRIFT: f64 = 1.0;

/// Alarm level of the CUSUM, in squared noise units: 25 (a single sample
/// 5 σ off alarms at once; under white noise the sum of excursions above
/// z² = 2 reaches 25 with a probability below 1e-6 per sample).
pub const CUSUM_ALARM: f64 = 25.0;

/// Shortest block of the table, s: input events closer than this to the
/// previous cut (a hardware export's ramps change the force every cycle)
/// join the block before them.
pub const MIN_BLOCK_S: f64 = 0.2;

/// The kinds of measured channel.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ChannelKind {
    /// Guider positions (x, y, z).
    Position,
    /// Guider bending angles θ.
    Angle,
    /// Cable lengths.
    CableLength,
    /// Cable tensions.
    CableTension,
}

impl ChannelKind {
    /// The kind of a measured quantity.
    pub fn of(q: Quantity) -> ChannelKind {
        match q {
            Quantity::CableLen => ChannelKind::CableLength,
            Quantity::CableTension => ChannelKind::CableTension,
            Quantity::Theta => ChannelKind::Angle,
            _ => ChannelKind::Position,
        }
    }

    /// Every kind, in table order.
    pub const ALL: [ChannelKind; 4] = [
        ChannelKind::Position,
        ChannelKind::Angle,
        ChannelKind::CableLength,
        ChannelKind::CableTension,
    ];

    /// The kind in words (table headings).
    pub fn words(self) -> &'static str {
        match self {
            ChannelKind::Position => "guider positions",
            ChannelKind::Angle => "guider angles",
            ChannelKind::CableLength => "cable lengths",
            ChannelKind::CableTension => "cable tensions",
        }
    }
}

/// Where the residual first leaves the noise.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Onset {
    /// The time of the change, s (measurement clock).
    pub t: f64,
    /// The channel it shows on first (its CSV column name).
    pub channel: String,
    /// How far off that channel is after the change: the largest |residual|
    /// within [`MIN_BLOCK_S`] of the alarm, in noise σ.
    pub sigma: f64,
    /// The change lies on the run's first sample: the model is off from the
    /// start.
    pub from_start: bool,
}

/// One block of the run between input events.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Block {
    /// Start and end, s (measurement clock; the last block ends at the last
    /// sample).
    pub t0: f64,
    pub t1: f64,
    /// Samples (cells) in the block.
    pub cells: usize,
    /// Per channel kind measured: whitened RMS of the nominal model and of
    /// the model after the chosen (or best partial) effects.
    pub kinds: Vec<KindRms>,
    /// Whitened RMS over every channel, before and after.
    pub before: f64,
    pub after: f64,
    /// The model after the effects holds here: `after` within the agreement
    /// level.
    pub explained: bool,
}

/// A block's whitened RMS of one channel kind.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct KindRms {
    pub kind: ChannelKind,
    pub before: f64,
    pub after: f64,
}

/// Whitened residuals of every channel at every sample (None where not
/// measured), each cable length offset by its mean over the samples before
/// `until` (all samples when None).
fn residuals(
    m: &Measured,
    p: &Prediction,
    noise: &Noise,
    until: Option<f64>,
) -> Vec<Vec<Option<f64>>> {
    m.channels
        .iter()
        .enumerate()
        .map(|(ci, c)| {
            let raw: Vec<Option<f64>> = c
                .values
                .iter()
                .enumerate()
                .map(|(k, v)| v.map(|v| v - p.value(k, c)))
                .collect();
            let off = if c.quantity == Quantity::CableLen {
                let early: Vec<f64> = raw
                    .iter()
                    .zip(&m.times)
                    .filter(|(_, t)| until.is_none_or(|u| **t < u))
                    .filter_map(|(e, _)| *e)
                    .collect();
                let all: Vec<f64> = raw.iter().filter_map(|e| *e).collect();
                let v = if early.len() >= 3 { early } else { all };
                if v.is_empty() {
                    0.0
                } else {
                    v.iter().sum::<f64>() / v.len() as f64
                }
            } else {
                0.0
            };
            let s = noise.of(ci);
            raw.into_iter().map(|e| e.map(|e| (e - off) / s)).collect()
        })
        .collect()
}

/// The CUSUM of one channel's whitened residual `z` over the samples:
/// the index of the change (the last reset before the first alarm) and of
/// the alarm, or None when it never alarms.
fn cusum(z: &[Option<f64>]) -> Option<(usize, usize)> {
    let mut s = 0.0;
    let mut last_zero = None;
    for (k, v) in z.iter().enumerate() {
        let Some(v) = v else { continue };
        if last_zero.is_none() {
            last_zero = Some(k);
        }
        s = (s + v * v - (1.0 + CUSUM_DRIFT)).max(0.0);
        if s == 0.0 {
            last_zero = Some(k);
        } else if s > CUSUM_ALARM {
            return Some((change_point(z, last_zero.unwrap_or(k), k), k));
        }
    }
    None
}

/// The end of the run's start, where a cable length's constant is taken
/// before any onset is known: the first input event of `sc` at least
/// [`MIN_BLOCK_S`] in, at most a tenth of the run in.
fn start_window(sc: &Scenario, m: &Measured) -> f64 {
    let c = cuts(sc, m, None);
    let (t0, t1) = (c[0], c[c.len() - 1]);
    c.get(1).copied().unwrap_or(t1).min(t0 + 0.1 * (t1 - t0))
}

/// Where between the CUSUM's last reset `from` and its alarm `alarm` the
/// change lies: the split that best separates a level before it from the
/// level after it. The level after is the mean z² over the ten samples from
/// the alarm on; the split maximises Σ (z² − d) over the samples after it,
/// d halfway (at least 1 + [`CUSUM_DRIFT`]) between the white level 1 and
/// that level. The reset itself would place a large change early whenever
/// a random excursion came just before it.
fn change_point(z: &[Option<f64>], from: usize, alarm: usize) -> usize {
    let after: Vec<f64> = z[alarm..]
        .iter()
        .flatten()
        .take(10)
        .map(|v| v * v)
        .collect();
    let level = after.iter().sum::<f64>() / after.len().max(1) as f64;
    let d = (0.5 * (1.0 + level)).max(1.0 + CUSUM_DRIFT);
    // Σ over j..=alarm of (z² − d), for each own sample j, from the alarm back.
    let mut best = (f64::NEG_INFINITY, alarm);
    let mut sum = 0.0;
    for j in (from..=alarm).rev() {
        if let Some(v) = z[j] {
            sum += v * v - d;
            if sum > best.0 {
                best = (sum, j);
            }
        }
    }
    best.1
}

/// The onset of the disagreement of prediction `p` of `sc`'s run (see the
/// module docs), or None when every channel stays at the noise.
pub fn onset(sc: &Scenario, m: &Measured, p: &Prediction, noise: &Noise) -> Option<Onset> {
    if m.times.is_empty() {
        return None;
    }
    let start = start_window(sc, m);
    let mut until = Some(start);
    let mut found: Option<Onset> = None;
    for _ in 0..3 {
        let z = residuals(m, p, noise, until);
        let mut best: Option<(usize, usize, usize)> = None; // (start, alarm, channel)
        for (ci, zc) in z.iter().enumerate() {
            if let Some((start, alarm)) = cusum(zc) {
                let better = best.is_none_or(|(s, a, _)| (start, alarm) < (s, a));
                if better {
                    best = Some((start, alarm, ci));
                }
            }
        }
        let next = best.map(|(start, alarm, ci)| {
            let t_alarm = m.times[alarm];
            let sigma = z[ci]
                .iter()
                .zip(&m.times)
                .filter(|(_, t)| **t >= m.times[start] && **t <= t_alarm + MIN_BLOCK_S)
                .filter_map(|(v, _)| v.map(f64::abs))
                .fold(0.0, f64::max);
            let first_sample = m.channels[ci].values.iter().position(Option::is_some);
            Onset {
                t: m.times[start],
                channel: m.channels[ci].name(),
                sigma,
                from_start: Some(start) == first_sample || start == 0,
            }
        });
        let same = match (&next, &found) {
            (Some(a), Some(b)) => a.t == b.t && a.channel == b.channel,
            (None, None) => true,
            _ => false,
        };
        found = next;
        if same {
            break;
        }
        // The constant from the samples before the onset (or the start's,
        // when the onset lies inside it).
        match found.as_ref() {
            Some(o) if o.t > start => until = Some(o.t),
            _ => break,
        }
    }
    found
}

/// [`onset`] relative to the residual's own level at the run's start: each
/// channel's noise scaled up by its whitened RMS over the start (when that
/// is above 1), so a model that is off from the start by a steady amount is
/// judged by where its residual leaves that level (a push late in a run
/// whose robot is also heavier than the model).
pub fn onset_relative(sc: &Scenario, m: &Measured, p: &Prediction, noise: &Noise) -> Option<Onset> {
    if m.times.is_empty() {
        return None;
    }
    let start = start_window(sc, m);
    let z = residuals(m, p, noise, Some(start));
    let mut scaled = noise.clone();
    for (ci, zc) in z.iter().enumerate() {
        let early: Vec<f64> = zc
            .iter()
            .zip(&m.times)
            .filter(|(_, t)| **t < start)
            .filter_map(|(v, _)| *v)
            .collect();
        if early.len() >= 3 {
            let rms = (early.iter().map(|v| v * v).sum::<f64>() / early.len() as f64).sqrt();
            // A margin of 1.5 over the start's level: the start's own
            // transients must not read as the change.
            scaled.channels[ci] *= (1.5 * rms).max(1.0);
        }
    }
    onset(sc, m, p, &scaled)
}

/// The cuts of the block table: the run's first sample, each input event of
/// `sc` inside the run at least [`MIN_BLOCK_S`] after the previous cut, and
/// the onset when one is given (an input the scenario may not know), then
/// the end.
pub fn cuts(sc: &Scenario, m: &Measured, onset: Option<f64>) -> Vec<f64> {
    let (t0, t1) = (m.times[0], *m.times.last().unwrap_or(&m.times[0]));
    let mut events: Vec<f64> = sc
        .event_times()
        .into_iter()
        .filter(|&e| e > t0 && e < t1)
        .collect();
    if let Some(o) = onset.filter(|&o| o > t0 && o < t1) {
        events.push(o);
        events.sort_by(f64::total_cmp);
    }
    let mut out = vec![t0];
    for e in events {
        if e - out.last().copied().unwrap_or(t0) >= MIN_BLOCK_S {
            out.push(e);
        }
    }
    out.push(t1);
    out
}

/// The block table of a run: each block between input events (and the
/// onset of `before`'s disagreement, when `onset` is given), with the
/// whitened RMS per channel kind of the nominal prediction `before` and of
/// `after`; a block is explained when `after`'s RMS there is at most
/// `agree_rms`.
pub fn blocks(
    sc: &Scenario,
    m: &Measured,
    noise: &Noise,
    before: &Prediction,
    after: &Prediction,
    onset: Option<f64>,
    agree_rms: f64,
) -> Vec<Block> {
    if m.times.is_empty() {
        return Vec::new();
    }
    let start = start_window(sc, m);
    let until = Some(onset.filter(|&o| o > start).unwrap_or(start));
    let zb = residuals(m, before, noise, until);
    let za = residuals(m, after, noise, until);
    let c = cuts(sc, m, onset);
    let last = c.len() - 2;
    let kinds: Vec<ChannelKind> = m
        .channels
        .iter()
        .map(|c| ChannelKind::of(c.quantity))
        .collect();
    let mut out = Vec::new();
    for (j, w) in c.windows(2).enumerate() {
        let (t0, t1) = (w[0], w[1]);
        let inside = |t: f64| t >= t0 && (t < t1 || (j == last && t <= t1));
        // Per kind: (sum of squares before, after, count).
        let mut acc: Vec<(ChannelKind, f64, f64, usize)> = Vec::new();
        for (ci, kind) in kinds.iter().enumerate() {
            for (k, t) in m.times.iter().enumerate() {
                if !inside(*t) {
                    continue;
                }
                let (Some(b), Some(a)) = (zb[ci][k], za[ci][k]) else {
                    continue;
                };
                match acc.iter_mut().find(|x| x.0 == *kind) {
                    Some(x) => {
                        x.1 += b * b;
                        x.2 += a * a;
                        x.3 += 1;
                    }
                    None => acc.push((*kind, b * b, a * a, 1)),
                }
            }
        }
        acc.sort_by_key(|x| x.0);
        let cells: usize = acc.iter().map(|x| x.3).sum();
        if cells == 0 {
            continue;
        }
        let rms = |s: f64, n: usize| (s / n.max(1) as f64).sqrt();
        let before = rms(acc.iter().map(|x| x.1).sum(), cells);
        let after = rms(acc.iter().map(|x| x.2).sum(), cells);
        out.push(Block {
            t0,
            t1,
            cells,
            kinds: acc
                .iter()
                .map(|x| KindRms {
                    kind: x.0,
                    before: rms(x.1, x.3),
                    after: rms(x.2, x.3),
                })
                .collect(),
            before,
            after,
            explained: after <= agree_rms,
        })
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::discrepancy::measured::Channel;
    use crate::sim::Scenario;
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};

    /// A cable-length channel whose residual is white noise of σ = 1e-4 m
    /// until `t_on` and `jump` m off after it, at 100 Hz over 10 s; the
    /// prediction is 0.
    fn case(t_on: f64, jump: f64, seed: u64) -> (Measured, Prediction, Noise) {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let times: Vec<f64> = (0..1000).map(|k| k as f64 * 0.01).collect();
        let sigma = 1e-4;
        let values = times
            .iter()
            .map(|&t| {
                let n: f64 = StandardNormal.sample(&mut rng);
                Some(sigma * n + if t >= t_on { jump } else { 0.0 })
            })
            .collect();
        let c = Channel {
            guider: 1,
            quantity: Quantity::CableLen,
            values,
            resolution: None,
        };
        let m = Measured {
            times: times.clone(),
            channels: vec![c],
        };
        let p = Prediction::constant(times.len(), &[], &[[0.0, 0.0]]);
        let noise = Noise {
            pos: 0.0,
            theta: 0.0,
            channels: vec![sigma],
            quanta: vec![None],
            jitter: vec![None],
            rel_se: vec![0.0],
        };
        (m, p, noise)
    }

    fn empty() -> Scenario {
        Scenario::empty("blocks")
    }

    #[test]
    fn a_step_of_forty_sigma_is_found_at_its_sample() {
        // Reference: the truth of the synthetic case, a step at 8 s; a step
        // of 40 σ alarms on its first sample, so the change is placed there
        // exactly (tolerance: one sample, 10 ms).
        let (m, p, noise) = case(8.0, 4e-3, 1);
        let o = onset(&empty(), &m, &p, &noise).expect("an onset");
        assert!((o.t - 8.0).abs() <= 0.01 + 1e-9, "{o:?}");
        assert_eq!(o.channel, "cable1_len");
        assert!(o.sigma > 30.0 && !o.from_start, "{o:?}");
    }

    #[test]
    fn white_noise_has_no_onset_and_a_run_off_from_the_start_says_so() {
        // Reference: under white noise the CUSUM's false-alarm rate is below
        // 1e-6 per sample (module docs): 20 seeds of 1000 samples see none.
        for seed in 0..20 {
            let (m, p, noise) = case(1e9, 0.0, seed);
            assert_eq!(onset(&empty(), &m, &p, &noise), None, "seed {seed}");
        }
        // A tension channel off by 10 σ from its first sample.
        let (mut m, p, mut noise) = case(1e9, 0.0, 3);
        m.channels[0].quantity = Quantity::CableTension;
        for v in m.channels[0].values.iter_mut().flatten() {
            *v = *v * 500.0 + 0.5;
        }
        noise.channels[0] = 0.05;
        let o = onset(&empty(), &m, &p, &noise).expect("an onset");
        assert!(o.from_start && o.t == 0.0, "{o:?}");
    }

    #[test]
    fn a_smaller_step_is_placed_within_a_tenth_of_a_second() {
        // Reference: the truth, a 3 σ step at 5 s; the CUSUM's change-point
        // estimate lies within 0.1 s of it (the accuracy the workflow
        // promises for an onset).
        for seed in 0..10 {
            let (m, p, noise) = case(5.0, 3e-4, seed);
            let o = onset(&empty(), &m, &p, &noise).expect("an onset");
            assert!((o.t - 5.0).abs() <= 0.1, "seed {seed}: {o:?}");
        }
    }

    #[test]
    fn blocks_split_at_the_onset_and_judge_each_part() {
        // Reference: the case's residual is white before 8 s (whitened RMS
        // near 1) and 40 σ after; the "after" model is the same, so only
        // the blocks before the onset are explained.
        let (m, p, noise) = case(8.0, 4e-3, 2);
        let sc = empty();
        let o = onset(&sc, &m, &p, &noise).map(|o| o.t);
        let b = blocks(&sc, &m, &noise, &p, &p, o, 1.25);
        assert_eq!(b.len(), 2, "{b:?}");
        assert!(b[0].explained && b[0].before < 1.25, "{:?}", b[0]);
        assert!(!b[1].explained && b[1].before > 30.0, "{:?}", b[1]);
        assert_eq!(b[0].kinds[0].kind, ChannelKind::CableLength);
        assert!((b[1].t0 - 8.0).abs() < 0.011);
    }
}
