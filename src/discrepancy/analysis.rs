//! Comparing a prediction with a measurement: gaps, the noise level, whitened
//! residuals, and where the disagreement lives (guiders, axes, phases of the
//! run, whiteness, lagged correlations).

// Samples are indexed in step across measurement, prediction and times.
#![allow(clippy::needless_range_loop)]

use super::measured::{Measured, Quantity};
use super::predict::{Keep, Prediction};
use crate::sim::Scenario;
use serde::Serialize;

/// Which samples a statistic uses.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Window<'a> {
    /// The samples the fits use (`holdout[k]` false).
    Train(&'a [bool]),
    /// The samples that judge the fits (`holdout[k]` true).
    Holdout(&'a [bool]),
    All,
}

impl Window<'_> {
    /// Whether sample `k` is in the window.
    pub fn contains(self, k: usize) -> bool {
        match self {
            Window::Train(h) => !h.get(k).copied().unwrap_or(false),
            Window::Holdout(h) => h.get(k).copied().unwrap_or(false),
            Window::All => true,
        }
    }
}

/// Measurement noise, estimated from the data alone.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Noise {
    /// Position noise per axis (median over the position channels), m; 0
    /// when no position was measured.
    pub pos: f64,
    /// Bending-angle noise (median over the θ channels), rad; 0 when none.
    pub theta: f64,
    /// Per measured channel (in the order of [`Measured::channels`]), in the
    /// channel's unit: what its residuals are whitened by.
    pub channels: Vec<f64>,
    /// Per measured channel, the step its values are quantised to (its
    /// unit): the file's declared resolution, or else the lattice the values
    /// lie on (an encoder's count, a current sensor's least significant bit;
    /// see [`quantum`]). None for a channel of continuous values.
    pub quanta: Vec<Option<f64>>,
    /// Per measured channel, the jitter before the counting σ (its unit)
    /// where a quantised channel's counts dither between neighbouring
    /// levels at rest ([`super::quantised::dither_noise`]); None elsewhere.
    pub jitter: Vec<Option<f64>>,
    /// Per measured channel, the relative standard error of its noise
    /// estimate where it is known (the dither estimate's), else 0.
    pub rel_se: Vec<f64>,
}

impl Noise {
    /// The noise of channel `i`.
    pub fn of(&self, i: usize) -> f64 {
        self.channels[i]
    }

    /// The factor on the whitened-RMS limits of the verdicts that allows
    /// for the uncertainty of the noise estimates: a whitened RMS scales as
    /// 1/noise, so an estimate e (1 ± ε) moves it by about ε; the factor is
    /// 1 + 2 ε with ε the largest relative standard error of any channel's
    /// estimate (two standard errors, conservative across channels).
    pub fn rms_allowance(&self) -> f64 {
        1.0 + 2.0 * self.rel_se.iter().copied().fold(0.0, f64::max)
    }

    /// Whether channel `i`'s error is mostly its quantisation: a quantiser's
    /// error is a function of the true value, so it stays put while the
    /// value holds still and is not white, whatever the model.
    pub fn quantisation_dominated(&self, i: usize) -> bool {
        self.quanta
            .get(i)
            .copied()
            .flatten()
            .is_some_and(|q| q / 12f64.sqrt() >= 0.5 * self.channels[i])
    }
}

/// Least number of value changes from which a channel's lattice is judged.
const QUANTUM_MIN_CHANGES: usize = 20;

/// The step `q` that a channel's samples are quantised to, when every change
/// between consecutive samples is a whole multiple of one step (to 1e-6 of
/// it, for the rounding of values printed in decimal) and at least
/// [`QUANTUM_MIN_CHANGES`] changes show it. The step is the smallest change.
/// A continuous signal with noise has changes of every size, and none is
/// found.
pub fn quantum(values: &[f64]) -> Option<f64> {
    let changes: Vec<f64> = values
        .windows(2)
        .map(|w| (w[1] - w[0]).abs())
        .filter(|d| *d > 0.0)
        .collect();
    if changes.len() < QUANTUM_MIN_CHANGES {
        return None;
    }
    let scale = values.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    let q = changes.iter().copied().fold(f64::INFINITY, f64::min);
    // Below the values' own rounding a "step" is noise in the last digits.
    if q <= scale * 1e-12 {
        return None;
    }
    let on_lattice = changes.iter().all(|d| {
        let n = (d / q).round();
        (d - n * q).abs() <= 1e-6 * q * n.max(1.0) + scale * 1e-12
    });
    on_lattice.then_some(q)
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let m = v.len() / 2;
    if v.len() % 2 == 1 {
        v[m]
    } else {
        0.5 * (v[m - 1] + v[m])
    }
}

/// Floor of a channel's noise estimate (its unit): 10 µm, 0.1 mrad, 10 µm of
/// cable, 1 mN.
fn noise_floor(q: Quantity) -> f64 {
    match q {
        Quantity::Theta => 1e-4,
        Quantity::CableTension => 1e-3,
        _ => 1e-5,
    }
}

/// Noise from the data, channel by channel: each sample's deviation from the
/// straight line through its two neighbours in that channel (white noise of σ gives
/// σ √(1 + a² + b²) for the interpolation weights a, b; the signal's curvature
/// adds little at camera rates), normalised and summarised by the median
/// absolute deviation, which ignores the few samples at steps. A channel
/// quantised to a step `q` (its declared resolution, or else the lattice
/// its values lie on: see [`quantum`]) whose deviation stays within
/// one step has the quantiser's error, `q / √12` (uniform over one step):
/// there the deviation is zero on the staircase's flats and half a step
/// where it climbs, which says nothing of the noise. Where such a channel
/// is at rest for long enough its counts show the jitter before the
/// counting, σ, in how they dither between neighbouring levels, and its
/// noise is √(σ² + q²/12) ([`super::quantised::dither_noise`]). Over
/// several steps the two add in quadrature. Floors: see [`noise_floor`].
pub fn estimate_noise(m: &Measured) -> Noise {
    let mut per = Vec::with_capacity(m.channels.len());
    let mut quanta = Vec::with_capacity(m.channels.len());
    let mut jitter = Vec::with_capacity(m.channels.len());
    let mut rel_se = Vec::with_capacity(m.channels.len());
    for c in &m.channels {
        // The channel's own samples: a channel sampled apart from the others
        // (a camera beside the encoders) has empty cells between its samples.
        let own: Vec<(f64, f64)> = m
            .times
            .iter()
            .zip(&c.values)
            .filter_map(|(t, v)| v.map(|v| (*t, v)))
            .collect();
        let mut d = Vec::new();
        for w in own.windows(3) {
            let [(t0, a), (t1, b), (t2, cn)] = [w[0], w[1], w[2]];
            let wa = (t2 - t1) / (t2 - t0);
            let wb = (t1 - t0) / (t2 - t0);
            d.push(((b - (wa * a + wb * cn)) / (1.0 + wa * wa + wb * wb).sqrt()).abs());
        }
        let med = median(&mut d);
        let sigma = if med.is_finite() { 1.4826 * med } else { 0.0 };
        let vals: Vec<f64> = own.iter().map(|(_, v)| *v).collect();
        let q = c.resolution.or_else(|| quantum(&vals));
        let mut dither = None;
        if let Some(q) = q {
            dither = super::quantised::dither_noise(&vals, q);
        }
        let est = match (q, dither) {
            // A quantised channel with holds: the counts' dither at rest
            // gives the jitter before the counting, whatever the motion in
            // between (which, sampled fast, inflates the deviation).
            (Some(_), Some(d)) => d.noise,
            // Noise within one step and no holds to judge it from: the
            // deviation measures the staircase (half a step wherever the
            // value moves), not the noise; the quantiser's error is what is
            // left.
            (Some(q), None) if sigma <= q => q / 12f64.sqrt(),
            // Noise over several steps: the quantiser's error adds to it.
            (Some(q), None) => (sigma * sigma + q * q / 12.0).sqrt(),
            (None, _) => sigma,
        };
        per.push(est.max(noise_floor(c.quantity)));
        quanta.push(q);
        jitter.push(dither.filter(|d| d.sigma > 0.0).map(|d| d.sigma));
        rel_se.push(dither.map_or(0.0, |d| d.rel_se));
    }
    let pooled = |pick: fn(Quantity) -> bool| {
        let mut v: Vec<f64> = m
            .channels
            .iter()
            .zip(&per)
            .filter(|(c, _)| pick(c.quantity))
            .map(|(_, s)| *s)
            .collect();
        let md = median(&mut v);
        if md.is_finite() { md } else { 0.0 }
    };
    Noise {
        pos: pooled(Quantity::is_position),
        theta: pooled(|q| q == Quantity::Theta),
        channels: per,
        quanta,
        jitter,
        rel_se,
    }
}

/// The constant by which a cable-length channel's residual is offset (m): an
/// encoder counts from wherever it started, so lengths are compared up to a
/// constant, the mean residual over the channel's samples. 0 for every other
/// channel.
pub fn channel_offset(m: &Measured, p: &Prediction, ci: usize) -> f64 {
    let c = &m.channels[ci];
    if c.quantity != Quantity::CableLen {
        return 0.0;
    }
    let (mut s, mut n) = (0.0, 0usize);
    for (k, v) in c.values.iter().enumerate() {
        if let Some(v) = v {
            s += v - p.value(k, c);
            n += 1;
        }
    }
    if n == 0 { 0.0 } else { s / n as f64 }
}

/// Residuals measured - predicted of channel `ci` at every sample (None where
/// not measured), in the channel's unit, cable lengths offset (see
/// [`channel_offset`]).
pub fn channel_residuals(m: &Measured, p: &Prediction, ci: usize) -> Vec<Option<f64>> {
    let c = &m.channels[ci];
    let off = channel_offset(m, p, ci);
    c.values
        .iter()
        .enumerate()
        .map(|(k, v)| v.map(|v| v - p.value(k, c) - off))
        .collect()
}

/// Residuals measured - predicted, whitened by each channel's noise, of the
/// samples in `w`, channel by channel (the order is fixed for a given
/// measurement).
pub fn whitened(m: &Measured, p: &Prediction, noise: &Noise, w: Window) -> Vec<f64> {
    let mut r = Vec::new();
    for ci in 0..m.channels.len() {
        let s = noise.of(ci);
        for (k, e) in channel_residuals(m, p, ci).into_iter().enumerate() {
            if let Some(e) = e
                && w.contains(k)
            {
                r.push(e / s);
            }
        }
    }
    r
}

/// RMS of the whitened residual in `w` (1 for a model that is right up to the
/// noise); 0 when the window holds no sample.
pub fn whitened_rms(m: &Measured, p: &Prediction, noise: &Noise, w: Window) -> f64 {
    let r = whitened(m, p, noise, w);
    if r.is_empty() {
        return 0.0;
    }
    (r.iter().map(|v| v * v).sum::<f64>() / r.len() as f64).sqrt()
}

/// The gap of one observed guider.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GuiderGap {
    pub guider: usize,
    /// RMS of the position error (the root of the summed per-axis mean squares
    /// of the observed axes), mm.
    pub rmse_mm: f64,
    /// Largest position error over the samples, mm.
    pub max_mm: f64,
    /// Per axis x, y, z: RMS error, mm (`None` where not observed).
    pub axis_rmse_mm: [Option<f64>; 3],
    /// Bending-angle RMS and largest error, degrees (when θ is observed).
    pub theta_rmse_deg: Option<f64>,
    pub theta_max_deg: Option<f64>,
}

/// The gap of one measured cable.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CableGap {
    pub cable: usize,
    /// RMS error of the length (up to a constant), mm, when measured.
    pub len_rmse_mm: Option<f64>,
    /// RMS error of the tension, N, when measured.
    pub tension_rmse_n: Option<f64>,
}

/// The gaps of a window: per observed guider, per measured cable, overall.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Gaps {
    pub guiders: Vec<GuiderGap>,
    pub cables: Vec<CableGap>,
    /// RMS over the observed guiders of their position RMS errors, mm; when
    /// no position was measured, the RMS over the cables of their length
    /// errors (mm), else of the guiders' θ errors (degrees), else of the
    /// cable tensions (N): see `overall_unit`.
    pub overall_mm: f64,
    /// The unit of `overall_mm`: "mm", "°" or "N".
    pub overall_unit: &'static str,
    /// RMS of the whitened residual of every channel (1 = at the noise).
    pub whitened_rms: f64,
    /// Samples (cells) in the window.
    pub cells: usize,
}

/// Gaps of prediction `p` in window `w`.
pub fn gaps(m: &Measured, p: &Prediction, noise: &Noise, w: Window) -> Gaps {
    let mut out = Vec::new();
    for g in m.guiders() {
        let mut axis = [None; 3];
        let mut theta = (None, None);
        let mut err3 = vec![0.0f64; m.times.len()];
        for (ci, c) in m.channels.iter().enumerate() {
            if c.guider != g || c.quantity.is_cable() {
                continue;
            }
            let (mut ss, mut cnt, mut mx) = (0.0, 0usize, 0.0f64);
            for (k, e) in channel_residuals(m, p, ci).into_iter().enumerate() {
                if let Some(e) = e
                    && w.contains(k)
                {
                    ss += e * e;
                    cnt += 1;
                    mx = mx.max(e.abs());
                    if c.quantity.is_position() {
                        err3[k] += e * e;
                    }
                }
            }
            if cnt == 0 {
                continue;
            }
            let rms = (ss / cnt as f64).sqrt();
            match c.quantity {
                Quantity::Theta => theta = (Some(rms.to_degrees()), Some(mx.to_degrees())),
                q => axis[q.index()] = Some(rms * 1e3),
            }
        }
        if axis.iter().all(Option::is_none) && theta.0.is_none() {
            continue;
        }
        let rmse = axis.iter().flatten().map(|a| a * a).sum::<f64>().sqrt();
        let max = err3.iter().map(|e| e.sqrt()).fold(0.0, f64::max) * 1e3;
        out.push(GuiderGap {
            guider: g,
            rmse_mm: rmse,
            max_mm: max,
            axis_rmse_mm: axis,
            theta_rmse_deg: theta.0,
            theta_max_deg: theta.1,
        });
    }
    let mut cables: Vec<CableGap> = Vec::new();
    for (ci, c) in m.channels.iter().enumerate() {
        if !c.quantity.is_cable() {
            continue;
        }
        let (mut ss, mut cnt) = (0.0, 0usize);
        for (k, e) in channel_residuals(m, p, ci).into_iter().enumerate() {
            if let Some(e) = e
                && w.contains(k)
            {
                ss += e * e;
                cnt += 1;
            }
        }
        if cnt == 0 {
            continue;
        }
        let rms = (ss / cnt as f64).sqrt();
        let entry = match cables.iter_mut().position(|g| g.cable == c.guider) {
            Some(i) => &mut cables[i],
            None => {
                cables.push(CableGap {
                    cable: c.guider,
                    len_rmse_mm: None,
                    tension_rmse_n: None,
                });
                cables.last_mut().expect("just pushed")
            }
        };
        if c.quantity == Quantity::CableLen {
            entry.len_rmse_mm = Some(rms * 1e3);
        } else {
            entry.tension_rmse_n = Some(rms);
        }
    }
    let pos: Vec<f64> = out
        .iter()
        .filter(|g| g.axis_rmse_mm.iter().any(Option::is_some))
        .map(|g| g.rmse_mm)
        .collect();
    let lens: Vec<f64> = cables.iter().filter_map(|c| c.len_rmse_mm).collect();
    let thetas: Vec<f64> = out.iter().filter_map(|g| g.theta_rmse_deg).collect();
    let tensions: Vec<f64> = cables.iter().filter_map(|c| c.tension_rmse_n).collect();
    let rms_of = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
    let (overall, overall_unit) = if !pos.is_empty() {
        (rms_of(&pos), "mm")
    } else if !lens.is_empty() {
        (rms_of(&lens), "mm")
    } else if !thetas.is_empty() {
        (rms_of(&thetas), "°")
    } else if !tensions.is_empty() {
        (rms_of(&tensions), "N")
    } else {
        (0.0, "mm")
    };
    let wr = whitened(m, p, noise, w);
    let whitened_rms = if wr.is_empty() {
        0.0
    } else {
        (wr.iter().map(|v| v * v).sum::<f64>() / wr.len() as f64).sqrt()
    };
    Gaps {
        guiders: out,
        cables,
        overall_mm: overall,
        overall_unit,
        whitened_rms,
        cells: wr.len(),
    }
}

/// Pooled lag-1 autocorrelation of the residual over consecutive samples of
/// each channel in `w`, and the number of pairs. Consecutive means the
/// channel's own consecutive samples: a camera's rows between the encoders'
/// pair with each other, not with the empty cells between them; a sample
/// outside `w` breaks the chain. Channels whose error is mostly quantisation
/// ([`Noise::quantisation_dominated`]) are left out: their error is
/// correlated by construction. White noise gives about N(0, 1/pairs); a
/// model error gives a large positive value.
pub fn lag1_autocorrelation(
    m: &Measured,
    p: &Prediction,
    noise: &Noise,
    w: Window,
) -> (f64, usize) {
    let (mut num, mut den, mut pairs) = (0.0, 0.0, 0usize);
    for ci in 0..m.channels.len() {
        if noise.quantisation_dominated(ci) {
            continue;
        }
        // The channel's own samples, in order; None for one outside `w`.
        let e: Vec<Option<f64>> = channel_residuals(m, p, ci)
            .into_iter()
            .enumerate()
            .filter_map(|(k, v)| v.map(|v| Some(v).filter(|_| w.contains(k))))
            .collect();
        let vals: Vec<f64> = e.iter().flatten().copied().collect();
        if vals.len() < 3 {
            continue;
        }
        let mean = vals.iter().sum::<f64>() / vals.len() as f64;
        let var = vals.iter().map(|v| (v - mean).powi(2)).sum::<f64>();
        if var <= 0.0 {
            continue;
        }
        let mut cn = 0.0;
        for k in 1..e.len() {
            if let (Some(a), Some(b)) = (e[k - 1], e[k]) {
                cn += (a - mean) * (b - mean);
                pairs += 1;
            }
        }
        num += cn / var * vals.len() as f64;
        den += vals.len() as f64;
    }
    if den == 0.0 {
        (0.0, 0)
    } else {
        (num / den, pairs)
    }
}

/// Whether the residual in `w` is structured rather than white: its pooled
/// lag-1 autocorrelation exceeds 5 standard errors of white noise.
pub fn is_structured(m: &Measured, p: &Prediction, noise: &Noise, w: Window) -> (bool, f64, f64) {
    let (r1, pairs) = lag1_autocorrelation(m, p, noise, w);
    let limit = 5.0 / (pairs.max(1) as f64).sqrt();
    (r1 > limit, r1, limit)
}

/// RMS position error of one class of samples.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ClassGap {
    /// The class, in words.
    pub class: String,
    /// Samples (of the observed guiders) in it.
    pub samples: usize,
    /// RMS position error, mm (3-D, as in [`GuiderGap::rmse_mm`]).
    pub rmse_mm: f64,
}

/// Where the nominal model disagrees: per phase of the run.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Localisation {
    /// Static vs transient (within `settle_s` of an input change).
    pub phase: Vec<ClassGap>,
    /// After a load increase vs after a decrease.
    pub loading: Vec<ClassGap>,
    /// Direction of the nominal motion of the top observed guider.
    pub motion: Vec<ClassGap>,
    /// Level of the total commanded cable force.
    pub load_level: Vec<ClassGap>,
    /// Pooled lag-1 autocorrelation of the residual, its white-noise limit,
    /// and the number of sample pairs behind it (0 when every channel's
    /// error is mostly quantisation, which no whiteness test can judge).
    pub lag1: f64,
    pub lag1_limit: f64,
    pub lag1_pairs: usize,
    /// Lag (s) that best aligns the nominal prediction with the measurement
    /// (measured(t) ≈ nominal(t - lag)), and the RMS error there, mm.
    pub best_shift_s: f64,
    pub best_shift_rmse_mm: f64,
    /// Correlation of the top observed guider's residual with its nominal
    /// velocity and with its nominal displacement (along each axis, pooled).
    pub corr_velocity: f64,
    pub corr_displacement: f64,
    pub corr_force: f64,
    /// Seconds after an input change counted as transient.
    pub settle_s: f64,
}

fn total_load(sc: &Scenario, t: f64) -> f64 {
    let i = sc.inputs_at(t);
    i.motor_forces.iter().sum::<f64>()
        + i.external
            .iter()
            .map(|e| (e.force[0].powi(2) + e.force[1].powi(2) + e.force[2].powi(2)).sqrt())
            .sum::<f64>()
}

/// Squared position error (m²) of guider `g` at sample `k` over the measured
/// axes; None when no axis was measured there.
pub fn position_error_sq(m: &Measured, p: &Prediction, g: usize, k: usize) -> Option<f64> {
    let mut e2 = 0.0;
    let mut any = false;
    for c in m
        .channels
        .iter()
        .filter(|c| c.guider == g && c.quantity.is_position())
    {
        if let Some(v) = c.values[k] {
            e2 += (v - p.guider(k, g - 1)[c.quantity.index()]).powi(2);
            any = true;
        }
    }
    any.then_some(e2)
}

fn class_gaps(
    m: &Measured,
    p: &Prediction,
    w: Window,
    label: impl Fn(usize) -> Option<String>,
) -> Vec<ClassGap> {
    let mut acc: Vec<(String, usize, f64)> = Vec::new();
    for g in m.guiders() {
        for k in 0..m.times.len() {
            if !w.contains(k) {
                continue;
            }
            let Some(l) = label(k) else { continue };
            let Some(e2) = position_error_sq(m, p, g, k) else {
                continue;
            };
            match acc.iter_mut().find(|a| a.0 == l) {
                Some(a) => {
                    a.1 += 1;
                    a.2 += e2;
                }
                None => acc.push((l, 1, e2)),
            }
        }
    }
    acc.sort_by(|a, b| a.0.cmp(&b.0));
    acc.into_iter()
        .map(|(class, samples, ss)| ClassGap {
            class,
            samples,
            rmse_mm: (ss / samples as f64).sqrt() * 1e3,
        })
        .collect()
}

fn corr(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    if n < 3 {
        return 0.0;
    }
    let ma = a.iter().sum::<f64>() / n as f64;
    let mb = b.iter().sum::<f64>() / n as f64;
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for k in 0..n {
        sab += (a[k] - ma) * (b[k] - mb);
        saa += (a[k] - ma).powi(2);
        sbb += (b[k] - mb).powi(2);
    }
    if saa <= 0.0 || sbb <= 0.0 {
        0.0
    } else {
        sab / (saa * sbb).sqrt()
    }
}

/// Nominal velocity of guider `g` along axis `a` at sample k (central
/// differences over the samples), m/s.
pub fn velocity(m: &Measured, p: &Prediction, g: usize, a: usize, k: usize) -> f64 {
    let n = m.times.len();
    let (k0, k1) = (k.saturating_sub(1), (k + 1).min(n - 1));
    if k1 == k0 {
        return 0.0;
    }
    (p.guider(k1, g - 1)[a] - p.guider(k0, g - 1)[a]) / (m.times[k1] - m.times[k0])
}

/// RMS over the observed guiders of their 3-D position errors in `w`, mm.
fn position_rmse(m: &Measured, p: &Prediction, w: Window) -> f64 {
    let (mut ss, mut n) = (0.0, 0usize);
    for g in m.guiders() {
        for k in 0..m.times.len() {
            if w.contains(k)
                && let Some(e2) = position_error_sq(m, p, g, k)
            {
                ss += e2;
                n += 1;
            }
        }
    }
    if n == 0 {
        0.0
    } else {
        (ss / n as f64).sqrt() * 1e3
    }
}

/// The time shifts (ms) the localisation tries on the nominal run.
pub const SHIFTS_MS: [i32; 5] = [-40, -20, 20, 40, 80];

/// One run sampled at the measured times shifted by each of a few lags,
/// for [`localise`]'s best time shift, holding only what that reads: the
/// positions of the measured guiders.
pub struct ShiftedRuns {
    /// The lags, s (a sample at measured time t is the run at t - lag).
    lags: Vec<f64>,
    /// The measured guiders (1-based), in the order of `values`.
    observed: Vec<usize>,
    guiders: usize,
    cables: usize,
    samples: usize,
    /// Per lag, per sample, per observed guider: [x, y, z (m), θ (rad)].
    values: Vec<[f64; 4]>,
}

impl ShiftedRuns {
    /// Simulates `model` under `sc` once, sampled at every time of `m`
    /// shifted by every lag (s) at once, in time order.
    pub fn simulate(
        model: &crate::sim::Model,
        sc: &Scenario,
        m: &Measured,
        lags: &[f64],
    ) -> Result<Self, crate::sim::SimError> {
        let n = m.times.len();
        let observed = m.guiders();
        // (time, slot): slot = lag index × samples + sample index. A stable
        // sort keeps equal times in the order they were listed.
        let mut order: Vec<(f64, usize)> = Vec::with_capacity(lags.len() * n);
        for (l, lag) in lags.iter().enumerate() {
            order.extend(
                m.times
                    .iter()
                    .enumerate()
                    .map(|(k, t)| (t - lag, l * n + k)),
            );
        }
        order.sort_by(|a, b| a.0.total_cmp(&b.0));
        let ts: Vec<f64> = order.iter().map(|a| a.0).collect();
        let slots: Vec<usize> = order.into_iter().map(|a| a.1).collect();
        let no = observed.len();
        let mut values = vec![[0.0; 4]; lags.len() * n * no];
        super::predict::predict_each(model, sc, &ts, None, |j, g, _| {
            let slot = slots[j];
            for (i, &gi) in observed.iter().enumerate() {
                values[slot * no + i] = g[gi - 1];
            }
        })?;
        Ok(Self {
            lags: lags.to_vec(),
            observed,
            guiders: model.guiders(),
            cables: model.cable_count(),
            samples: n,
            values,
        })
    }

    /// The run at lag `lag` (one of the lags simulated) as a prediction:
    /// the measured guiders as simulated, every other value NaN (not
    /// sampled).
    pub fn at(&self, lag: f64) -> Option<Prediction> {
        let l = self.lags.iter().position(|&s| s == lag)?;
        let no = self.observed.len();
        let mut keep = Keep::all(self.guiders, self.cables);
        keep.cables.fill(false);
        for (g, k) in keep.guiders.iter_mut().enumerate() {
            *k = self.observed.contains(&(g + 1));
        }
        let mut p = Prediction::new(&keep, self.samples);
        let none = vec![[f64::NAN; 2]; self.cables];
        let mut g = vec![[f64::NAN; 4]; self.guiders];
        for k in 0..self.samples {
            let at = (l * self.samples + k) * no;
            for (i, &gi) in self.observed.iter().enumerate() {
                g[gi - 1] = self.values[at + i];
            }
            p.push(&g, &none);
        }
        Some(p)
    }
}

/// Localise the disagreement of prediction `p` (the nominal model).
pub fn localise(
    m: &Measured,
    p: &Prediction,
    sc: &Scenario,
    noise: &Noise,
    w: Window,
    shifted: impl Fn(f64) -> Option<Prediction>,
) -> Localisation {
    let settle = 0.3;
    let events = sc.event_times();
    let last_event = |t: f64| events.iter().rev().find(|&&e| e <= t + 1e-9).copied();
    let phase = class_gaps(m, p, w, |k| {
        let t = m.times[k];
        Some(match last_event(t) {
            Some(e) if t - e < settle => "transient (< 0.3 s after an input change)".into(),
            _ => "static".into(),
        })
    });
    let loading = class_gaps(m, p, w, |k| {
        let t = m.times[k];
        let e = last_event(t)?;
        let before = total_load(sc, e - 1e-6);
        let after = total_load(sc, e);
        Some(if after > before + 1e-9 {
            "after loading".into()
        } else if after < before - 1e-9 {
            "after unloading".into()
        } else {
            "load unchanged".into()
        })
    });
    let top = *m.guiders().last().unwrap_or(&1);
    let motion = class_gaps(m, p, w, |k| {
        let vx = velocity(m, p, top, 0, k);
        let vy = velocity(m, p, top, 1, k);
        let vz = velocity(m, p, top, 2, k);
        let s = (vx * vx + vy * vy + vz * vz).sqrt();
        Some(if s < 0.005 {
            "still (< 5 mm/s)".into()
        } else if vx.abs() >= vy.abs() && vx.abs() >= vz.abs() {
            if vx > 0.0 {
                "moving +x".into()
            } else {
                "moving -x".into()
            }
        } else if vy.abs() >= vz.abs() {
            if vy > 0.0 {
                "moving +y".into()
            } else {
                "moving -y".into()
            }
        } else if vz > 0.0 {
            "moving +z".into()
        } else {
            "moving -z".into()
        })
    });
    let load_level = class_gaps(m, p, w, |k| {
        let f: f64 = sc.inputs_at(m.times[k]).motor_forces.iter().sum();
        Some(if f < 5.0 {
            "cable forces 0-5 N".into()
        } else if f < 10.0 {
            "cable forces 5-10 N".into()
        } else if f < 20.0 {
            "cable forces 10-20 N".into()
        } else {
            "cable forces ≥ 20 N".into()
        })
    });
    let (lag1, pairs) = lag1_autocorrelation(m, p, noise, w);
    // Correlations on the top observed guider, pooled over its observed axes.
    let (mut rv, mut vv, mut rd, mut dd, mut rf, mut ff) =
        (vec![], vec![], vec![], vec![], vec![], vec![]);
    for c in m
        .channels
        .iter()
        .filter(|c| c.guider == top && c.quantity.is_position())
    {
        let a = c.quantity.index();
        let base = p.guider(0, top - 1)[a];
        for (k, v) in c.values.iter().enumerate() {
            if let Some(v) = v
                && w.contains(k)
            {
                let r = v - p.guider(k, top - 1)[a];
                let d = p.guider(k, top - 1)[a] - base;
                rv.push(r * d.signum());
                vv.push(velocity(m, p, top, a, k) * d.signum());
                rd.push(r);
                dd.push(d);
                rf.push(r * d.signum());
                ff.push(sc.inputs_at(m.times[k]).motor_forces.iter().sum::<f64>());
            }
        }
    }
    let (mut best_shift, mut best_rmse) = (0.0, position_rmse(m, p, w));
    for lag_ms in SHIFTS_MS {
        let lag = lag_ms as f64 * 1e-3;
        if let Some(ps) = shifted(lag) {
            let g = position_rmse(m, &ps, w);
            if g < best_rmse {
                best_rmse = g;
                best_shift = lag;
            }
        }
    }
    Localisation {
        phase,
        loading,
        motion,
        load_level,
        lag1,
        lag1_limit: 5.0 / (pairs.max(1) as f64).sqrt(),
        lag1_pairs: pairs,
        best_shift_s: best_shift,
        best_shift_rmse_mm: best_rmse,
        corr_velocity: corr(&rv, &vv),
        corr_displacement: corr(&rd, &dd),
        corr_force: corr(&rf, &ff),
        settle_s: settle,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use rand_distr::StandardNormal;

    /// A cable-length channel sampled every 2 ms: a slow swing of 20 mm
    /// amplitude plus Gaussian noise of `sigma` (m), quantised to `q` (m)
    /// when given, as an encoder counting whole steps would report it.
    fn cable_run(sigma: f64, q: Option<f64>, seed: u64) -> Measured {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut csv = String::from("t,cable1_len\n");
        for k in 0..3000 {
            let t = k as f64 * 0.002;
            let n: f64 = rng.sample(StandardNormal);
            let v = 0.28 + 0.02 * (t * 1.3).sin() + sigma * n;
            let v = q.map_or(v, |q| (v / q).round() * q);
            csv.push_str(&format!("{t},{v}\n"));
        }
        Measured::from_csv(&csv, "test.csv").unwrap()
    }

    /// One encoder count on a 20 mm spool that reports whole degrees, m.
    const Q: f64 = 0.02 * std::f64::consts::PI / 180.0;

    #[test]
    fn the_step_of_a_quantised_channel_is_found() {
        let m = cable_run(5e-5, Some(Q), 1);
        let vals: Vec<f64> = m.channels[0].values.iter().flatten().copied().collect();
        let q = quantum(&vals).expect("a lattice");
        // Reference: the step the values were rounded to; tolerance: the
        // rounding of the printed decimals, far below a step.
        assert!((q - Q).abs() <= 1e-9 * Q, "{q} vs {Q}");
        // A continuous signal with noise has changes of every size.
        let m = cable_run(5e-5, None, 2);
        let vals: Vec<f64> = m.channels[0].values.iter().flatten().copied().collect();
        assert_eq!(quantum(&vals), None);
        // Too few changes to judge a lattice.
        assert_eq!(quantum(&[0.0, 0.0, 1.0, 1.0, 3.0]), None);
    }

    #[test]
    fn a_quantised_channel_has_the_quantisers_noise() {
        // Noise well within one step (σ = 0.14 q): the counts dither near
        // the swing's turning points, where it is slow enough to count as at
        // rest, and the jitter adds to the quantiser's error. Reference:
        // √(σ² + q²/12); tolerance 10% (the few slow stretches of a swing).
        let n = estimate_noise(&cable_run(5e-5, Some(Q), 3));
        assert!(n.quanta[0].is_some(), "{:?}", n);
        let want = (5e-5f64.powi(2) + Q * Q / 12.0).sqrt();
        assert!((n.channels[0] / want - 1.0).abs() < 0.10, "{:?}", n);
        assert!(n.jitter[0].is_some(), "{:?}", n);
        assert!(n.quantisation_dominated(0));
        // Counts without any jitter: the quantiser's error alone, q/√12
        // (exact: no count ever flips at rest).
        let mut csv = format!("# resolution: cable1_len={Q}\nt,cable1_len\n");
        for k in 0..3000 {
            let t = k as f64 * 0.002;
            let v = 0.28 + 0.02 * ((t / 0.1).floor() * 0.7).sin();
            csv.push_str(&format!("{t},{}\n", (v / Q).round() * Q));
        }
        let n = estimate_noise(&Measured::from_csv(&csv, "steps.csv").unwrap());
        assert_eq!(n.quanta[0], Some(Q));
        assert!(
            (n.channels[0] - Q / 12f64.sqrt()).abs() <= 1e-9 * Q,
            "{:?}",
            n
        );
        assert_eq!(n.jitter[0], None);
        // Noise over several steps: the two in quadrature. Reference:
        // √(σ² + q²/12); tolerance 10%, the spread of a median absolute
        // deviation over 3000 samples (about 2.5%) and the swing's curvature.
        let sigma = 5.0 * Q;
        let n = estimate_noise(&cable_run(sigma, Some(Q), 4));
        let want = (sigma * sigma + Q * Q / 12.0).sqrt();
        assert!(n.quanta[0].is_some(), "{:?}", n);
        assert!(
            (n.channels[0] / want - 1.0).abs() < 0.10,
            "{} vs {want}",
            n.channels[0]
        );
        assert!(!n.quantisation_dominated(0));
        // Without quantisation the estimate is the noise itself (same
        // tolerance).
        let n = estimate_noise(&cable_run(5e-5, None, 5));
        assert_eq!(n.quanta[0], None);
        assert!((n.channels[0] / 5e-5 - 1.0).abs() < 0.10, "{:?}", n);
    }

    /// A camera channel on every other row (the encoders' rows between),
    /// against a prediction of 0: its residual is what the rows hold.
    fn interleaved(residual: impl Fn(usize) -> f64) -> (Measured, Prediction) {
        let mut csv = String::from("t,g5_x,cable1_len\n");
        for k in 0..2000 {
            let t = k as f64 * 0.002;
            if k % 2 == 0 {
                csv.push_str(&format!("{t},{},\n", residual(k / 2)));
            } else {
                csv.push_str(&format!("{t},,0.28\n"));
            }
        }
        let m = Measured::from_csv(&csv, "test.csv").unwrap();
        let p = Prediction::constant(m.times.len(), &[[0.0; 4]; 5], &[[0.28, 0.0]; 3]);
        (m, p)
    }

    #[test]
    fn the_whiteness_test_pairs_a_channels_own_samples() {
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        let white: Vec<f64> = (0..1000)
            .map(|_| 3e-4 * rng.sample::<f64, _>(StandardNormal))
            .collect();
        let (m, p) = interleaved(|j| white[j]);
        let noise = estimate_noise(&m);
        let (r1, pairs) = lag1_autocorrelation(&m, &p, &noise, Window::All);
        // Every one of the camera's 1000 samples pairs with the next.
        // (The constant cable channel has no variance and adds nothing.)
        assert_eq!(pairs, 999);
        // Reference: white noise gives r1 ~ N(0, 1/999); tolerance 5 of its
        // standard errors, the limit `is_structured` uses.
        assert!(r1.abs() < 5.0 / 999f64.sqrt(), "{r1}");
        assert!(!is_structured(&m, &p, &noise, Window::All).0);
        // A slow drift on the same rows is structured.
        let (m, p) = interleaved(|j| 1e-3 * (j as f64 * 0.01).sin() + white[j]);
        let noise = estimate_noise(&m);
        let (structured, r1, _) = is_structured(&m, &p, &noise, Window::All);
        assert!(structured && r1 > 0.5, "{r1}");
    }
}
