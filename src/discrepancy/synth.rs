//! Measured-like data from a truth model with hidden effects: camera-like
//! sampling (a nominal rate with timing jitter), Gaussian noise and dropouts.
//! Nothing in the output says which effect was on.

use super::measured::{Channel, Measured, Quantity};
use super::predict::predict_cancellable;
use crate::sim::{Effects, Scenario};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// Which guiders the "camera" sees, and whether the motors report.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Observe {
    /// Guider positions: none, the top guider's x, y, z (the paper's stereo
    /// camera), or every guider's x, y, z and bending angle θ.
    pub guiders: Guiders,
    /// The motors' encoders and currents: `cable<k>_len` and
    /// `cable<k>_tension` for every cable.
    pub cables: bool,
}

/// Which guiders the camera sees.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Guiders {
    None,
    Top,
    All,
}

impl Observe {
    /// The top guider's x, y, z.
    #[allow(non_upper_case_globals)]
    pub const Top: Observe = Observe {
        guiders: Guiders::Top,
        cables: false,
    };
    /// Every guider's x, y, z and θ.
    #[allow(non_upper_case_globals)]
    pub const All: Observe = Observe {
        guiders: Guiders::All,
        cables: false,
    };

    /// Parse `top`, `all`, `cables`, or a `+`/`,`-joined list of them
    /// (`top+cables`).
    pub fn parse(text: &str) -> Result<Self, ObserveError> {
        let mut o = Observe {
            guiders: Guiders::None,
            cables: false,
        };
        for part in text.split(['+', ',']).map(str::trim) {
            let repeated = || ObserveError::Repeated {
                text: text.to_owned(),
                part: part.to_owned(),
            };
            match part {
                "top" | "all" if o.guiders != Guiders::None => return Err(repeated()),
                "cables" if o.cables => return Err(repeated()),
                "top" => o.guiders = Guiders::Top,
                "all" => o.guiders = Guiders::All,
                "cables" => o.cables = true,
                _ => {
                    return Err(ObserveError::Unknown {
                        text: text.to_owned(),
                        part: part.to_owned(),
                    });
                }
            }
        }
        Ok(o)
    }
}

/// Why an `--observe` value was refused ([`Observe::parse`]). The message
/// starts with the value as written; the caller puts the option's name
/// before it.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum ObserveError {
    /// A part is none of `top`, `all` and `cables` (an empty part included).
    #[error("`{text}`: expected `top`, `all`, `cables` or a combination such as `top+cables`")]
    Unknown {
        /// The whole value as written.
        text: String,
        /// The part that is no name, trimmed.
        part: String,
    },
    /// A part names what an earlier part already chose: guiders twice
    /// (`top+all`) or `cables` twice.
    #[error("`{text}`: expected `top`, `all`, `cables` or a combination such as `top+cables`")]
    Repeated {
        /// The whole value as written.
        text: String,
        /// The part that repeats, trimmed.
        part: String,
    },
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
    /// Standard deviation of the cable-length noise, m (default 5e-5: an
    /// encoder's resolution on the spool).
    pub noise_cable_len: f64,
    /// Standard deviation of the cable-tension noise, N (default 0.05: the
    /// motor current's ripple).
    pub noise_tension: f64,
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
    /// Set by the caller to stop the truth run: synth then fails with
    /// [`crate::sim::SimError::Cancelled`] (default: never set).
    pub cancel: super::predict::Cancel,
}

impl Default for SynthOptions {
    fn default() -> Self {
        Self {
            effects: Effects::default(),
            noise: 3e-4,
            noise_theta: 3e-3,
            noise_cable_len: 5e-5,
            noise_tension: 0.05,
            seed: 1,
            observe: Observe::Top,
            rate: 100.0,
            jitter: 0.3,
            dropout: 0.02,
            cancel: Default::default(),
        }
    }
}

/// Errors of [`synth`].
#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    #[error("invalid option {0}")]
    Option(String),
    #[error(transparent)]
    Param(crate::sim::ParamError),
    #[error("simulating the truth model: {0}")]
    Sim(crate::sim::SimError),
}

// The messages embed their cause, so it is not also a `source` (an error
// chain would print it twice).
impl From<crate::sim::ParamError> for SynthError {
    fn from(e: crate::sim::ParamError) -> Self {
        Self::Param(e)
    }
}

impl From<crate::sim::SimError> for SynthError {
    fn from(e: crate::sim::SimError) -> Self {
        Self::Sim(e)
    }
}

/// Simulate `scenario` with `opts.effects` switched on and measure it.
pub fn synth(scenario: &Scenario, opts: &SynthOptions) -> Result<Measured, SynthError> {
    let bad = |s: &str| Err(SynthError::Option(s.into()));
    if !(opts.noise.is_finite() && (0.0..=1.0).contains(&opts.noise)) {
        return bad("noise: expected a standard deviation in m, in [0, 1]");
    }
    if !(opts.noise_theta.is_finite() && (0.0..=1.0).contains(&opts.noise_theta)) {
        return bad("noise_theta: expected a standard deviation in rad, in [0, 1]");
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
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
    let period = 1.0 / opts.rate;
    let samples = (sc.sim.duration / period).floor();
    if samples + 1.0 < crate::discrepancy::workflow::MIN_SAMPLES as f64 {
        return Err(SynthError::Option(format!(
            "rate: {} Hz over the run's {} s gives {} sample(s); expected at least {} (a higher rate)",
            crate::text::num(opts.rate),
            crate::text::num(sc.sim.duration),
            samples as u64 + 1,
            crate::discrepancy::workflow::MIN_SAMPLES
        )));
    }
    if samples > 1e8 {
        return Err(SynthError::Option(format!(
            "rate: {} Hz over {} s gives {} samples; expected at most 1e8",
            crate::text::num(opts.rate),
            crate::text::num(sc.sim.duration),
            crate::text::num(samples)
        )));
    }
    let count = samples as usize;
    let mut times = Vec::with_capacity(count + 1);
    for k in 0..=count {
        let j = if k == 0 {
            0.0
        } else {
            opts.jitter * (rng.random::<f64>() - 0.5)
        };
        let t = ((k as f64 + j) * period).min(sc.sim.duration);
        if times.last().is_none_or(|&p| t > p) {
            times.push(t);
        }
    }
    let pred = predict_cancellable(&model, &sc, &times, Some(&opts.cancel))?;
    for (v, max, what) in [
        (
            opts.noise_cable_len,
            1.0,
            "noise_cable_len: expected a standard deviation in m, in [0, 1]",
        ),
        (
            opts.noise_tension,
            100.0,
            "noise_tension: expected a standard deviation in N, in [0, 100]",
        ),
    ] {
        if !(v.is_finite() && (0.0..=max).contains(&v)) {
            return bad(what);
        }
    }
    let n = model.guiders();
    let (guiders, quantities): (Vec<usize>, &[Quantity]) = match opts.observe.guiders {
        Guiders::None => (Vec::new(), &[]),
        Guiders::Top => (vec![n], &[Quantity::X, Quantity::Y, Quantity::Z]),
        Guiders::All => (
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
                resolution: None,
            });
        }
    }
    let first_cable = channels.len();
    if opts.observe.cables {
        for k in 1..=model.cable_count() {
            for q in [Quantity::CableLen, Quantity::CableTension] {
                channels.push(Channel {
                    guider: k,
                    quantity: q,
                    values: Vec::with_capacity(times.len()),
                    resolution: None,
                });
            }
        }
    }
    for k in 0..pred.len() {
        for &g in &guiders {
            let lost = rng.random::<f64>() < opts.dropout;
            for ch in channels[..first_cable].iter_mut().filter(|c| c.guider == g) {
                let sigma = if ch.quantity.is_position() {
                    opts.noise
                } else {
                    opts.noise_theta
                };
                let v = pred.guider(k, g - 1)[ch.quantity.index()]
                    + sigma * rng.sample::<f64, _>(StandardNormal);
                ch.values.push(if lost { None } else { Some(v) });
            }
        }
        // The motors report every cycle: no dropouts.
        for ch in channels[first_cable..].iter_mut() {
            let sigma = if ch.quantity == Quantity::CableLen {
                opts.noise_cable_len
            } else {
                opts.noise_tension
            };
            let v = pred.cable(k, ch.guider - 1)[ch.quantity.index()]
                + sigma * rng.sample::<f64, _>(StandardNormal);
            ch.values.push(Some(v));
        }
    }
    if channels.is_empty() {
        return bad("observe: expected guiders, cables or both to be observed");
    }
    Ok(Measured { times, channels })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn observe_names_its_parts() {
        assert_eq!(
            Observe::parse("top + cables"),
            Ok(Observe {
                guiders: Guiders::Top,
                cables: true,
            })
        );
        let e = Observe::parse("tpo").unwrap_err();
        assert_eq!(
            e,
            ObserveError::Unknown {
                text: "tpo".into(),
                part: "tpo".into(),
            }
        );
        assert_eq!(
            e.to_string(),
            "`tpo`: expected `top`, `all`, `cables` or a combination such as `top+cables`"
        );
        let e = Observe::parse("top,all").unwrap_err();
        assert_eq!(
            e,
            ObserveError::Repeated {
                text: "top,all".into(),
                part: "all".into(),
            }
        );
        assert_eq!(
            e.to_string(),
            "`top,all`: expected `top`, `all`, `cables` or a combination such as `top+cables`"
        );
        assert!(matches!(
            Observe::parse("cables+cables"),
            Err(ObserveError::Repeated { .. })
        ));
    }
}
