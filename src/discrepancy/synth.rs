//! Measured-like data from a truth model with hidden effects: camera-like
//! sampling (a nominal rate with timing jitter), Gaussian noise and dropouts.
//! Nothing in the output says which effect was on.

use super::measured::{Channel, Measured, Quantity};
use super::predict::predict;
use super::rng::Rng;
use crate::sim::{Effects, Scenario};

/// Which guiders the "camera" sees.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Observe {
    /// The top guider's x, y, z (the paper's stereo camera).
    Top,
    /// Every guider's x, y, z and bending angle θ.
    All,
}

/// Settings of the synthetic measurement.
#[derive(Clone, Debug, PartialEq)]
pub struct SynthOptions {
    /// The hidden effects of the truth model.
    pub effects: Effects,
    /// Standard deviation of the position noise per axis, m (default 0.0003).
    pub noise: f64,
    /// Standard deviation of the bending-angle noise, rad (default 0.003).
    pub noise_theta: f64,
    pub seed: u64,
    pub observe: Observe,
    /// Nominal sample rate, Hz (default 100).
    pub rate: f64,
    /// Timing jitter, a fraction of the sample period, in [0, 0.9] (default 0.3):
    /// each sample time moves by up to ± jitter/2 periods.
    pub jitter: f64,
    /// Probability that a guider is missing from a sample, in [0, 0.9]
    /// (default 0.02).
    pub dropout: f64,
}

impl Default for SynthOptions {
    fn default() -> Self {
        Self {
            effects: Effects::default(),
            noise: 3e-4,
            noise_theta: 3e-3,
            seed: 1,
            observe: Observe::Top,
            rate: 100.0,
            jitter: 0.3,
            dropout: 0.02,
        }
    }
}

/// Errors of [`synth`].
#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    #[error("invalid option {0}")]
    Option(String),
    #[error(transparent)]
    Param(#[from] crate::sim::ParamError),
    #[error("simulating the truth model: {0}")]
    Sim(#[from] crate::sim::SimError),
}

/// Simulate `scenario` with `opts.effects` switched on and measure it.
pub fn synth(scenario: &Scenario, opts: &SynthOptions) -> Result<Measured, SynthError> {
    let bad = |s: &str| Err(SynthError::Option(s.into()));
    if !(opts.noise.is_finite() && opts.noise >= 0.0) {
        return bad("noise: expected a standard deviation in m, ≥ 0");
    }
    if !(opts.noise_theta.is_finite() && opts.noise_theta >= 0.0) {
        return bad("noise_theta: expected a standard deviation in rad, ≥ 0");
    }
    if !(opts.rate.is_finite() && opts.rate > 0.0 && opts.rate <= 10_000.0) {
        return bad("rate: expected a sample rate in Hz, in (0, 10000]");
    }
    if !(0.0..=0.9).contains(&opts.jitter) {
        return bad("jitter: expected a fraction of the period in [0, 0.9]");
    }
    if !(0.0..=0.9).contains(&opts.dropout) {
        return bad("dropout: expected a probability in [0, 0.9]");
    }
    let mut sc = scenario.clone();
    sc.effects = opts.effects.clone();
    let model = sc.model()?;
    let mut rng = Rng::new(opts.seed);
    let period = 1.0 / opts.rate;
    let count = (sc.sim.duration / period).floor() as usize;
    let mut times = Vec::with_capacity(count + 1);
    for k in 0..=count {
        let j = if k == 0 {
            0.0
        } else {
            opts.jitter * (rng.uniform() - 0.5)
        };
        let t = ((k as f64 + j) * period).min(sc.sim.duration);
        if times.last().is_none_or(|&p| t > p) {
            times.push(t);
        }
    }
    let pred = predict(&model, &sc, &times)?;
    let n = model.guiders();
    let (guiders, quantities): (Vec<usize>, &[Quantity]) = match opts.observe {
        Observe::Top => (vec![n], &[Quantity::X, Quantity::Y, Quantity::Z]),
        Observe::All => (
            (1..=n).collect(),
            &[Quantity::X, Quantity::Y, Quantity::Z, Quantity::Theta],
        ),
    };
    let mut channels: Vec<Channel> = Vec::new();
    for &g in &guiders {
        for &q in quantities {
            channels.push(Channel {
                guider: g,
                quantity: q,
                values: Vec::with_capacity(times.len()),
            });
        }
    }
    for p in &pred {
        for &g in &guiders {
            let lost = rng.uniform() < opts.dropout;
            for ch in channels.iter_mut().filter(|c| c.guider == g) {
                let sigma = if ch.quantity.is_position() {
                    opts.noise
                } else {
                    opts.noise_theta
                };
                let v = p[g - 1][ch.quantity.index()] + sigma * rng.normal();
                ch.values.push(if lost { None } else { Some(v) });
            }
        }
    }
    Ok(Measured { times, channels })
}
