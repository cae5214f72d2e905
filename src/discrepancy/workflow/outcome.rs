//! What the workflow returns: fitted parameters, candidate sets, the
//! verdict, and its errors.

use super::super::analysis::{Gaps, Localisation, Noise};
use super::super::blocks::{Block, Onset};
use super::super::predict::Prediction;
use super::validation::Validation;
use crate::sim::Effects;
use serde::Serialize;

/// One fitted parameter.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FittedParam {
    pub name: String,
    pub value: f64,
    /// Half-width of the 95% confidence interval.
    pub ci95: f64,
    pub unit: String,
    /// Whether the data inform it (see the module docs); an uninformed
    /// parameter is reported at its nominal value.
    pub informed: bool,
    /// Why not, and what would identify it, when not informed.
    pub note: Option<String>,
}

/// One fitted set of effects.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Candidate {
    /// The effects of the set, in library order.
    pub effects: Vec<String>,
    /// Their parameters (and the camera frame's, with `register`).
    pub params: Vec<FittedParam>,
    /// ΔBIC against the nominal model (negative = better).
    pub delta_bic: f64,
    /// ΔBIC of the linearised screening.
    pub screening_delta_bic: f64,
    /// The fit part of ΔBIC, N ln(SSE/SSE₀), without the parameter count:
    /// two sets within `ambiguity` of each other in it fit the data equally.
    pub fit_term: f64,
    /// Whitened training SSE (priors included).
    pub sse: f64,
    /// Training and held-out gaps, mm.
    pub train_gap_mm: f64,
    pub holdout_before_mm: f64,
    pub holdout_after_mm: f64,
    /// Held-out mean square error (whitened) relative to the nominal model's.
    pub holdout_ratio: f64,
    /// Passes every safeguard.
    pub significant: bool,
    /// Why not, when it does not.
    pub rejected_because: Vec<String>,
    /// Whitened residual RMS over the whole run with the set (1 = noise).
    pub whitened_rms: f64,
    /// The set brings the residual to the noise level: whitened RMS at most
    /// [`AGREE_RMS`] and no strong structure.
    pub explains: bool,
    /// Simulations spent on it.
    pub evals: usize,
    /// A failure of the fit, if any.
    pub error: Option<String>,
    #[serde(skip)]
    pub fitted: Effects,
    #[serde(skip)]
    pub(crate) holdout_mse: f64,
}

impl Candidate {
    /// The set's name: its effects joined by " + ".
    pub fn label(&self) -> String {
        self.effects.join(" + ")
    }
}

/// An effect the run cannot judge.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct NotTestable {
    pub effect: String,
    pub reason: String,
}

/// Another set that explains the data as well as the chosen one.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Equivalent {
    pub effects: Vec<String>,
    pub delta_bic: f64,
    /// What experiment would tell the two apart.
    pub separated_by: String,
}

/// The verdicts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum VerdictKind {
    /// The model agrees with the data: residual at the noise level and white.
    Agrees,
    /// A missing effect (or several) explains the gap.
    Explained,
    /// Terms of the discovery dictionary (places and forms no library effect
    /// names), alone or with library effects, explain the gap.
    Discovered,
    /// The gap stays above the noise or structured, and neither the library
    /// nor the dictionary explains it.
    Unexplained,
}

impl VerdictKind {
    pub fn as_str(self) -> &'static str {
        match self {
            VerdictKind::Agrees => "agrees",
            VerdictKind::Explained => "explained",
            VerdictKind::Discovered => "discovered",
            VerdictKind::Unexplained => "unexplained",
        }
    }
}

/// A term of the discovery dictionary in the chosen set, as fitted.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FoundTerm {
    /// Its name in the search (`axial.constant@chamber 1`).
    pub name: String,
    /// Where it acts: "chamber 1", "cable 3 into chambers 1-5", "guider 5".
    pub location: String,
    /// Its form (`constant`, `linear`, `cubic`, `velocity`,
    /// `sign_velocity`, `tension`, `force`).
    pub kind: String,
    /// The chamber coordinate (`bend_x`, `bend_y`, `twist`, `axial`), when
    /// it acts on one.
    pub dof: Option<String>,
    pub chambers: Option<[usize; 2]>,
    pub cable: Option<usize>,
    pub guider: Option<usize>,
    /// When a force switches on, s.
    pub from: Option<f64>,
    /// The gain, or a force's three components (N).
    pub value: Vec<f64>,
    /// Half-widths of their 95% intervals.
    pub ci95: Vec<f64>,
    pub unit: String,
    /// What it means physically, with the library effect that says the same
    /// where there is one.
    pub reading: String,
}

impl FoundTerm {
    /// The term in words: "chamber 1, axial: a constant -31.0 N ± 0.4, which
    /// is …".
    pub fn words(&self) -> String {
        let vals: Vec<String> = self
            .value
            .iter()
            .zip(&self.ci95)
            .map(|(v, c)| format!("{} ± {}", fmt_num(*v), fmt_num(*c)))
            .collect();
        let what = match &self.dof {
            Some(d) => format!(
                "{}, {}: {} {}",
                self.location,
                d.replace('_', " "),
                self.kind.replace('_', " "),
                vals.join(", ")
            ),
            None => format!(
                "{}: a {} of [{}]",
                self.location,
                self.kind,
                vals.join(", ")
            ),
        };
        let unit = if self.unit.is_empty() {
            String::new()
        } else {
            format!(" {}", self.unit)
        };
        format!("{what}{unit}, which is {}", self.reading)
    }
}

/// What the discovery searched.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct DiscoveryStats {
    /// Dictionary entries screened, and how many this run can test.
    pub screened: usize,
    pub testable: usize,
    /// Switch-on times of guider forces, s (beside t = 0).
    pub switch_on: Vec<f64>,
}

/// The result of the whole workflow.
#[derive(Clone, Debug)]
pub struct Outcome {
    pub noise: Noise,
    pub validation: Validation,
    pub nominal: Prediction,
    pub augmented: Prediction,
    pub nominal_train: Gaps,
    pub nominal_holdout: Gaps,
    pub augmented_train: Gaps,
    pub augmented_holdout: Gaps,
    pub localisation: Localisation,
    /// Every fitted set, best ΔBIC first.
    pub candidates: Vec<Candidate>,
    /// Index into `candidates` of the chosen set (before the identifiability
    /// refit), when one is valid.
    pub chosen_set: Option<usize>,
    /// The effects named, in order of discovery (the strongest first).
    pub chosen: Vec<String>,
    /// The final parameters of the named effects (after the identifiability
    /// refit), uninformed ones at their nominal values.
    pub params: Vec<FittedParam>,
    /// The camera frame fitted with `register`.
    pub frame: Vec<FittedParam>,
    /// Other sets that explain the data as well.
    pub equivalent: Vec<Equivalent>,
    /// Effects this run cannot judge.
    pub not_testable: Vec<NotTestable>,
    /// The augmented model's effects (as written to `augmented.toml`).
    pub effects: Effects,
    pub kind: VerdictKind,
    /// The best partial candidate when the gap is unexplained.
    pub partial: Option<usize>,
    /// Residual structure (lag-1 autocorrelation, white-noise limit), nominal
    /// and augmented, whole run.
    pub structure_before: (f64, f64),
    pub structure_after: (f64, f64),
    /// Where the nominal model first leaves the noise, and on which
    /// channel (None: it stays at the noise throughout).
    pub onset: Option<Onset>,
    /// The run cut at its input events (and at the onset of what stays
    /// unexplained): each block's whitened RMS per channel kind, nominal and
    /// after the chosen set (or, when none explains the run, the set that
    /// explains its start, else the best partial candidate).
    pub blocks: Vec<Block>,
    /// When no set explains the whole run: the set that explains its start,
    /// fitted on the samples before the onset of what it cannot explain.
    pub explains_until: Option<PartialWindow>,
    /// The dictionary terms of the chosen set (verdict "discovered").
    pub terms: Vec<FoundTerm>,
    /// What the discovery searched, when it ran.
    pub discovery: Option<DiscoveryStats>,
    /// Simulations run and wall time, s.
    pub simulations: usize,
    pub wall_s: f64,
}

/// A set of effects that explains the run up to a time and not after.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PartialWindow {
    /// The effects, in order of discovery.
    pub effects: Vec<String>,
    /// Their parameters, fitted on the samples from `t0` to `t1` only.
    pub params: Vec<FittedParam>,
    /// The window the set explains, s (measurement clock).
    pub t0: f64,
    pub t1: f64,
    /// Where the model with the set leaves the noise after `t1`, and on
    /// which channel (None: the set's residual reaches the end at the noise
    /// level but for the judging windows).
    pub unexplained_from: Option<Onset>,
}

impl PartialWindow {
    /// The window in words: "mass_scale 1.300 explains 0.000–8.000 s; from
    /// 8.000 s unexplained (an input the scenario does not know?)".
    pub fn words(&self) -> String {
        let set = self
            .effects
            .iter()
            .map(|e| {
                let vals: Vec<String> = self
                    .params
                    .iter()
                    .filter(|p| {
                        p.informed && (p.name == *e || p.name.starts_with(&format!("{e}[")))
                    })
                    .map(|p| fmt_num(p.value))
                    .collect();
                if vals.is_empty() {
                    e.clone()
                } else {
                    format!("{e} {}", vals.join(", "))
                }
            })
            .collect::<Vec<_>>()
            .join(" + ");
        let from = self.unexplained_from.as_ref().map_or(self.t1, |o| o.t);
        format!(
            "{set} explains {:.3}–{:.3} s; from {:.3} s unexplained (an input the scenario does not know, or an effect outside the library?)",
            self.t0, self.t1, from
        )
    }
}

impl Outcome {
    /// " (equivalent on this run: a + b, c)", or nothing without equivalent
    /// sets.
    fn equivalent_words(&self) -> String {
        if self.equivalent.is_empty() {
            return String::new();
        }
        format!(
            " (equivalent on this run: {})",
            self.equivalent
                .iter()
                .map(|e| e.effects.join(" + "))
                .collect::<Vec<_>>()
                .join(", ")
        )
    }

    /// The verdict in words.
    pub fn verdict(&self) -> String {
        match self.kind {
            VerdictKind::Agrees => "the model agrees with the data".into(),
            VerdictKind::Explained => {
                let mut s = format!("missing effect: {}", self.chosen.join(" + "));
                s.push_str(&self.equivalent_words());
                s
            }
            VerdictKind::Discovered => {
                let mut s = format!(
                    "discovered: {}",
                    self.terms
                        .iter()
                        .map(|t| t.words())
                        .chain(
                            self.chosen
                                .iter()
                                .filter(|c| !self.terms.iter().any(|t| t.name == **c))
                                .map(|c| format!("with the library's {c}"))
                        )
                        .collect::<Vec<_>>()
                        .join("; ")
                );
                s.push_str(&self.equivalent_words());
                s
            }
            VerdictKind::Unexplained => {
                let mut s = if self.discovery.is_some() {
                    "unexplained discrepancy: neither the library nor the discovery dictionary explains the gap"
                } else {
                    "unexplained discrepancy: no library effect explains the gap"
                }
                .to_string();
                if let Some(i) = self.partial {
                    let c = &self.candidates[i];
                    s.push_str(&format!(
                        " (best partial candidate: {}, held-out gap {:.2} → {:.2} mm)",
                        c.label(),
                        c.holdout_before_mm,
                        c.holdout_after_mm
                    ));
                }
                s
            }
        }
    }
}

/// Progress: (steps done, steps in the stage, stage number from 1).
pub type Progress<'a> = &'a (dyn Fn(usize, usize, usize) + Sync);

/// Errors of the workflow.
#[derive(Debug, thiserror::Error)]
pub enum WorkflowError {
    #[error("invalid model: {0}")]
    Param(crate::sim::ParamError),
    #[error("the nominal model cannot be simulated on this run: {0}")]
    Sim(crate::sim::SimError),
    #[error("{0}")]
    Data(String),
    /// The caller set [`super::Options::cancel`].
    #[error("cancelled")]
    Cancelled,
}

// The messages embed their cause, so it is not also a `source` (an error
// chain would print it twice).
impl From<crate::sim::ParamError> for WorkflowError {
    fn from(e: crate::sim::ParamError) -> Self {
        Self::Param(e)
    }
}

impl From<crate::sim::SimError> for WorkflowError {
    fn from(e: crate::sim::SimError) -> Self {
        Self::Sim(e)
    }
}

/// Short number for messages (4 significant digits): [`crate::text::Num::Sig4`].
pub fn fmt_num(v: f64) -> String {
    crate::text::fmt(v, crate::text::Num::Sig4)
}
