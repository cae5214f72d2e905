//! The hidden-effect matrix of the discrepancy workflow: its cases, how each
//! is run and scored, and the tallies. `cargo bench --bench discrepancy` runs
//! it in one process; the Python package (`python -m srcbot.matrix`) fans the
//! same cases out over processes or a Ray cluster, one case per task.
//!
//! Three steps, each a pure function of its inputs so that they can run on
//! different machines:
//! 1. [`calibrate`] (per scenario): each library effect's value that moves
//!    the top guider by about 3 mm and 1 mm RMS over the run (a secant on one
//!    simulation at the effect's typical size), or none when that needs a
//!    value outside the parameter's range;
//! 2. [`cases`] (from every calibration, in scenario order): for each noise
//!    level and seed, the single effects at both magnitudes, pairs and
//!    triples drawn at random (ChaCha8, seed 42, in this order) from the
//!    effects that leave a trace, a null run and the out-of-library robots
//!    of [`OUT_OF_LIBRARY`];
//! 3. [`run_case`]: one synthetic measurement (top guider, 100 Hz, jitter,
//!    2% dropouts) of the truth, the workflow on it, and the score.
//!
//! Scoring: a single or combined case is right when the named set is the
//! hidden one and each hidden parameter is within 10% of its deviation from
//! nominal (or 10% of its typical size, when larger). An effect too weak to
//! leave a trace is right when the verdict is "agrees" or the effect is
//! reported not testable. A null run is right when it "agrees"; an
//! out-of-library run when it is "unexplained" (or, when the robot change is
//! invisible in the run, when it is not "explained", counted apart).

use super::library::{self, LIBRARY};
use super::measured::Measured;
use super::predict::{Prediction, predict};
use super::synth::{SynthOptions, synth};
use super::workflow::{Options, Outcome, VerdictKind, run_workflow};
use crate::sim::scenario::builtin;
use crate::sim::terms::{Dof, Term, TermKind};
use crate::sim::{Effects, ExternalForce, IntegratorKind, Scenario};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The scenarios of the matrix by default: every built-in paper scenario and
/// `excite`.
pub const SCENARIOS: &[&str] = &[
    "fig6b",
    "inplane_a",
    "inplane_b",
    "spatial_a",
    "spatial_b",
    "load_0deg_top",
    "load_30deg_top",
    "load_60deg_top",
    "load_0deg_mid",
    "load_30deg_mid",
    "load_60deg_mid",
    "load_30deg_top_y",
    "load_60deg_top_y",
    "excite",
];

/// Robots that differ from the nominal one in ways no library effect models.
pub const OUT_OF_LIBRARY: &[&str] = &[
    "segment_length=0.054",
    "segment_length=0.060",
    "length_dependent_stiffness",
    "torsional_stiffness=0.05",
];

/// The kinds of case `--only` may name.
pub const KINDS: &[&str] = &[
    "single", "pair", "triple", "null", "out", "term", "wall", "speed",
];

/// The matrix's settings: the flags of `cargo bench --bench discrepancy`
/// (clap) and the JSON the Python package passes (serde; a missing key
/// takes its default).
///
/// The doc comment of each field is its `--help` text. The defaults are
/// clap's alone: [`MatrixOptions::default`] is what no arguments parse to.
#[derive(clap::Args, Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct MatrixOptions {
    /// Built-in scenario names, comma-separated (default: every built-in
    /// paper scenario and excite).
    // The default is SCENARIOS.
    #[arg(long, value_name = "NAMES", value_delimiter = ',', default_values = SCENARIOS, hide_default_value = true)]
    pub scenarios: Vec<String>,
    /// Seeds 1..=N per noise level.
    #[arg(long, value_name = "N", default_value_t = 5)]
    pub seeds: u64,
    /// Position noise levels, m, comma-separated.
    #[arg(long, value_name = "M", value_delimiter = ',', default_values_t = [3e-4, 1e-3])]
    pub noise: Vec<f64>,
    /// Random pairs per scenario, noise level and seed.
    #[arg(long, value_name = "N", default_value_t = 6)]
    pub pairs: usize,
    /// Random triples per scenario, noise level and seed.
    #[arg(long, value_name = "N", default_value_t = 3)]
    pub triples: usize,
    /// Only these kinds of case, comma-separated (`speed` the bench alone
    /// runs; default: all).
    #[arg(long, value_name = "KINDS", value_delimiter = ',', value_parser = clap::builder::PossibleValuesParser::new(KINDS))]
    pub only: Vec<String>,
    /// A step for truth and fits alike, s (with ROS2; default: the
    /// scenario's own step and integrator).
    #[arg(long, value_name = "S")]
    pub dt: Option<f64>,
    /// Worker threads of each workflow run (the result does not depend on it).
    #[arg(long, value_name = "N", default_value_t = 2)]
    pub threads: usize,
}

impl Default for MatrixOptions {
    /// No arguments: clap's defaults, the only ones written down.
    fn default() -> Self {
        use clap::{Args, FromArgMatches};
        let matches = Self::augment_args(clap::Command::new("matrix"))
            .try_get_matches_from(["matrix"])
            .expect("the matrix options parse from no arguments");
        Self::from_arg_matches(&matches).expect("the matrix's defaults fill its options")
    }
}

/// The command line of `cargo bench --bench discrepancy`: the matrix's
/// options and the `--bench` that cargo passes to a `harness = false`
/// bench, accepted and ignored.
#[derive(clap::Parser, Debug)]
#[command(
    name = "discrepancy",
    about = "The hidden-effect matrix of the discrepancy workflow, and its speed"
)]
struct BenchArgs {
    #[command(flatten)]
    options: MatrixOptions,
    /// Passed by `cargo bench`; ignored.
    #[arg(long, hide = true)]
    bench: bool,
}

impl MatrixOptions {
    /// The options of a bench's command line (`args` begins with the
    /// program's name). A value that does not parse, an unknown flag or an
    /// unknown kind of case is an error that names the flag and what it
    /// expects (`clap::Error::exit` prints it).
    pub fn from_bench_args<I, T>(args: I) -> Result<Self, clap::Error>
    where
        I: IntoIterator<Item = T>,
        T: Into<std::ffi::OsString> + Clone,
    {
        use clap::Parser;
        BenchArgs::try_parse_from(args).map(|a| a.options)
    }

    /// Whether cases of kind `k` are run.
    pub fn wants(&self, k: &str) -> bool {
        self.only.is_empty() || self.only.iter().any(|o| o == k)
    }

    /// The built-in scenario `name` as the matrix runs it (with the `dt`
    /// override), or None when there is no such built-in.
    pub fn scenario(&self, name: &str) -> Option<Scenario> {
        let mut sc = builtin(name)?;
        if let Some(dt) = self.dt {
            // Identification, not integrator accuracy, is under test: truth
            // and fits share the coarser step and ROS2.
            sc.sim.integration.dt = dt;
            sc.sim.integration.integrator = IntegratorKind::Ros2;
        }
        Some(sc)
    }

    fn workflow(&self) -> Options {
        Options {
            threads: self.threads,
            ..Options::default()
        }
    }
}

/// The deviation pattern of an effect at magnitude `a` (a multiple of its
/// typical size): which parameters move, and how.
fn pattern(name: &str, n: usize, a: f64, sc: &Scenario) -> Vec<f64> {
    let Some(spec) = library::spec(name) else {
        return Vec::new();
    };
    let ps = library::params(spec, &sc.robot);
    let s = |i: usize| ps[i].scale * a;
    match name {
        "stiffness_scale" => vec![1.0 + s(0), 1.0],
        "base_tilt" => vec![s(0), -0.5 * s(1)],
        "cable_moment_arm" => vec![1.0 - s(0), 1.0 - s(1), 1.0 - s(2)],
        "segment_stiffness" => (0..n)
            .map(|i| if i == 1 { 1.0 - s(i) } else { 1.0 })
            .collect(),
        _ => ps.iter().map(|p| p.off + p.scale * a).collect(),
    }
}

/// RMS distance of the top guider between two predictions, m.
fn tip_rms(a: &Prediction, b: &Prediction) -> f64 {
    let n = a.len();
    let g = a.guider_count();
    let mut ss = 0.0;
    for k in 0..n {
        for q in 0..3 {
            ss += (a.guider(k, g - 1)[q] - b.guider(k, g - 1)[q]).powi(2);
        }
    }
    (ss / n as f64).sqrt()
}

/// The effect's value that moves the tip by about `target` m RMS, or None
/// when it would need a value outside the parameter's range.
fn calibrate_effect(sc: &Scenario, name: &str, target: f64) -> Option<Vec<f64>> {
    let times: Vec<f64> = (0..=(sc.sim.duration * 100.0) as usize)
        .map(|k| k as f64 * 0.01)
        .collect();
    let model = sc.model().ok()?;
    let nominal = predict(&model, sc, &times).ok()?;
    let n = sc.robot.guiders;
    let mut a = 1.0;
    let ps = library::params(library::spec(name)?, &sc.robot);
    let in_range = |v: &[f64]| {
        !v.iter()
            .zip(&ps)
            .any(|(x, p)| *x < p.bounds.0 || *x > p.bounds.1)
    };
    for _ in 0..3 {
        let v = pattern(name, n, a, sc);
        if !in_range(&v) {
            return None;
        }
        let mut fx = Effects::default();
        library::set(&mut fx, name, &v);
        let m = model.with_effects(fx).ok()?;
        let p = predict(&m, sc, &times).ok()?;
        let d = tip_rms(&p, &nominal);
        if d < 1e-7 {
            return None;
        }
        let next = a * target / d;
        if (next / a - 1.0).abs() < 0.1 {
            a = next;
            break;
        }
        a = next;
    }
    let v = pattern(name, n, a, sc);
    in_range(&v).then_some(v)
}

/// One effect's calibrated value at one target.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Calibrated {
    /// The library effect.
    pub effect: String,
    /// RMS tip displacement aimed at, m.
    pub target: f64,
    /// The effect's parameters, or None when it leaves no trace within range.
    pub value: Option<Vec<f64>>,
}

/// A scenario's calibrated effects, in library order, 3 mm then 1 mm each.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Calibration {
    /// The built-in scenario.
    pub scenario: String,
    /// Every non-nuisance library effect at both targets.
    pub effects: Vec<Calibrated>,
}

/// Calibrate every non-nuisance library effect on the built-in `name`
/// (simulations only, no workflow; none when `opts` wants no single, pair or
/// triple case); None when there is no such built-in.
pub fn calibrate(name: &str, opts: &MatrixOptions) -> Option<Calibration> {
    let sc = opts.scenario(name)?;
    let mut effects = Vec::new();
    // Only the single, pair and triple cases hide calibrated effects.
    let needed = ["single", "pair", "triple"].iter().any(|k| opts.wants(k));
    for e in LIBRARY.iter().filter(|e| !e.nuisance && needed) {
        for target in [3e-3, 1e-3] {
            effects.push(Calibrated {
                effect: e.name.to_string(),
                target,
                value: calibrate_effect(&sc, e.name, target),
            });
        }
    }
    Some(Calibration {
        scenario: name.to_string(),
        effects,
    })
}

/// What a case hides in the truth model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Hidden {
    /// One library effect at a calibrated value (None: it leaves no trace
    /// within range, and is hidden at its typical size).
    Single {
        effect: String,
        target: f64,
        value: Option<Vec<f64>>,
    },
    /// Two or three library effects at their 3 mm values.
    Combined(Vec<(String, Vec<f64>)>),
    /// Nothing.
    Null,
    /// A robot change no effect models (one of [`OUT_OF_LIBRARY`]).
    OutOfLibrary(String),
    /// Terms of the discovery dictionary, hidden directly.
    Terms(Vec<Term>),
    /// A wall the top guider hits ([`wall_measurement`]): in neither the
    /// library nor the dictionary.
    Wall,
}

/// One run of the matrix.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Case {
    /// The built-in scenario (nominal model and inputs).
    pub scenario: String,
    /// Position noise of the measurement, m.
    pub noise: f64,
    /// Seed of the measurement's draws.
    pub seed: u64,
    /// What the truth hides.
    pub hidden: Hidden,
}

/// Every case of the matrix from the scenarios' calibrations, in the order
/// the bench runs them (the pair and triple draws depend on that order).
pub fn cases(calibrations: &[Calibration], opts: &MatrixOptions) -> Vec<Case> {
    let mut draw = ChaCha8Rng::seed_from_u64(42);
    let mut out = Vec::new();
    for cal in calibrations {
        let case = |noise: f64, seed: u64, hidden: Hidden| Case {
            scenario: cal.scenario.clone(),
            noise,
            seed,
            hidden,
        };
        for &noise in &opts.noise {
            for seed in 1..=opts.seeds {
                if opts.wants("single") {
                    for c in &cal.effects {
                        out.push(case(
                            noise,
                            seed,
                            Hidden::Single {
                                effect: c.effect.clone(),
                                target: c.target,
                                value: c.value.clone(),
                            },
                        ));
                    }
                }
                let traced: Vec<(&str, &Vec<f64>)> = cal
                    .effects
                    .iter()
                    .filter(|c| c.target == 3e-3)
                    .filter_map(|c| Some((c.effect.as_str(), c.value.as_ref()?)))
                    .collect();
                for (size, count) in [(2, opts.pairs), (3, opts.triples)] {
                    if !opts.wants(if size == 2 { "pair" } else { "triple" }) || traced.len() < size
                    {
                        continue;
                    }
                    for _ in 0..count {
                        let mut pick: Vec<usize> = Vec::new();
                        while pick.len() < size {
                            let i = draw.random_range(0..traced.len());
                            if !pick.contains(&i) {
                                pick.push(i);
                            }
                        }
                        let hidden = pick
                            .iter()
                            .map(|&i| (traced[i].0.to_string(), traced[i].1.clone()))
                            .collect();
                        out.push(case(noise, seed, Hidden::Combined(hidden)));
                    }
                }
                if opts.wants("null") {
                    out.push(case(noise, seed, Hidden::Null));
                }
                if opts.wants("out") {
                    for c in OUT_OF_LIBRARY {
                        out.push(case(noise, seed, Hidden::OutOfLibrary(c.to_string())));
                    }
                }
                if opts.wants("term")
                    && let Some(sc) = opts.scenario(&cal.scenario)
                {
                    for t in dictionary_cases(&sc) {
                        out.push(case(noise, seed, Hidden::Terms(vec![t])));
                    }
                }
                if opts.wants("wall") {
                    out.push(case(noise, seed, Hidden::Wall));
                }
            }
        }
    }
    out
}

/// The tally a case counts in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Category {
    Single,
    Pair,
    Triple,
    Null,
    OutOfLibrary,
    /// An effect or robot change that leaves no trace in the run.
    NoTrace,
    /// Dictionary terms hidden directly.
    Discovered,
    /// Outside the library and the dictionary.
    OutOfDictionary,
}

/// A scored case.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CaseResult {
    /// The case's scenario.
    pub scenario: String,
    /// Where it counts.
    pub category: Category,
    /// Whether the workflow got it right.
    pub ok: bool,
    /// The single effect hidden and what the workflow named, for the
    /// confusion table (single effects only).
    pub confusion: Option<(String, String)>,
    /// The bench's `CASE ...` line.
    pub line: String,
}

/// Each hidden parameter within 10% of its deviation from nominal (or of its
/// typical size); a parameter the report calls not informed by the run (a
/// cable the run never pulls) is right to stay at its nominal value.
fn params_ok(sc: &Scenario, out: &Outcome, hidden: &[(String, Vec<f64>)]) -> bool {
    hidden.iter().all(|(name, truth)| {
        let Some(spec) = library::spec(name) else {
            return false;
        };
        let ps = library::params(spec, &sc.robot);
        let got = library::get_n(&out.effects, name, sc.robot.guiders);
        truth.iter().zip(&got).zip(&ps).all(|((t, g), p)| {
            let uninformed = out.params.iter().any(|f| f.name == p.name && !f.informed);
            let tol = (0.1 * (t - p.off).abs()).max(0.1 * p.scale);
            uninformed || (t - g).abs() <= tol
        })
    })
}

/// The robot of an out-of-library case.
fn out_of_library(sc: &Scenario, case: &str) -> Scenario {
    let mut t = sc.clone();
    match case {
        "segment_length=0.054" => t.robot.segment_length = 0.054,
        "segment_length=0.060" => t.robot.segment_length = 0.060,
        "torsional_stiffness=0.05" => t.robot.torsional_stiffness = 0.05,
        // Chambers that stiffen as they shorten: EI grows with the axial
        // preload, approximated by a stiffer bending and a softer axial spring
        // at once is in the library, so instead the bending damping and the
        // inertias change together with a shorter chamber.
        _ => {
            t.robot.segment_length = 0.0555;
            t.robot.bending_stiffness *= 1.04;
            t.robot.inertia_bending *= 2.0;
        }
    }
    t
}

/// Run and score one case: a synthetic measurement of the truth, the
/// workflow on the nominal scenario. None when the case's scenario is not a
/// built-in or the synthesis or the workflow fails (the bench skips it).
pub fn run_case(case: &Case, opts: &MatrixOptions) -> Option<CaseResult> {
    let sc = opts.scenario(&case.scenario)?;
    let wopts = opts.workflow();
    let (name, noise, seed) = (&case.scenario, case.noise, case.seed);
    let run = |truth: &Scenario, fx: Effects| {
        let m = synth(
            truth,
            &SynthOptions {
                effects: fx,
                noise,
                seed,
                ..SynthOptions::default()
            },
        )
        .ok()?;
        run_workflow(&sc, &m, &wopts, &|_, _, _| {}).ok()
    };
    let result = |category, ok, confusion, line| CaseResult {
        scenario: name.clone(),
        category,
        ok,
        confusion,
        line,
    };
    match &case.hidden {
        Hidden::Single {
            effect: e,
            target,
            value,
        } => {
            let mut fx = Effects::default();
            let (category, ok, named);
            match value {
                Some(v) => {
                    library::set(&mut fx, e, v);
                    let out = run(&sc, fx)?;
                    named = if out.chosen.is_empty() {
                        out.kind.as_str().to_string()
                    } else if out.equivalent.is_empty() {
                        out.chosen.join("+")
                    } else {
                        format!(
                            "{} (equivalent: {})",
                            out.chosen.join("+"),
                            out.equivalent
                                .iter()
                                .map(|q| q.effects.join("+"))
                                .collect::<Vec<_>>()
                                .join(", ")
                        )
                    };
                    // Named, or named as equivalent to the chosen one on
                    // this run (which the data cannot tell apart).
                    let equivalent = out.equivalent.iter().any(|q| q.effects == vec![e.clone()]);
                    ok = out.kind == VerdictKind::Explained
                        && (out.chosen == vec![e.clone()]
                            && params_ok(&sc, &out, &[(e.clone(), v.clone())])
                            || equivalent);
                    category = Category::Single;
                }
                None => {
                    // No trace at this magnitude within range: hide the
                    // effect at its typical size.
                    let v = pattern(e, sc.robot.guiders, 1.0, &sc);
                    library::set(&mut fx, e, &v);
                    let out = run(&sc, fx)?;
                    named = format!("{} (no trace)", out.kind.as_str());
                    ok = out.kind == VerdictKind::Agrees
                        || out.not_testable.iter().any(|t| t.effect == *e)
                        || out.chosen == vec![e.clone()];
                    category = Category::NoTrace;
                }
            }
            let line = format!(
                "CASE {name} noise={noise} seed={seed} truth={e}@{:.0}mm value={:?} named={named} ok={ok}",
                target * 1e3,
                value.as_ref().map(|v| v
                    .iter()
                    .map(|x| (x * 1e5).round() / 1e5)
                    .collect::<Vec<_>>())
            );
            Some(result(category, ok, Some((e.clone(), named)), line))
        }
        Hidden::Combined(hidden) => {
            let mut fx = Effects::default();
            for (e, v) in hidden {
                library::set(&mut fx, e, v);
            }
            let out = run(&sc, fx)?;
            let mut want_names: Vec<String> = hidden.iter().map(|h| h.0.clone()).collect();
            want_names.sort();
            let mut got = out.chosen.clone();
            got.sort();
            let ok = out.kind == VerdictKind::Explained
                && got == want_names
                && params_ok(&sc, &out, hidden);
            let line = format!(
                "CASE {name} noise={noise} seed={seed} truth={} named={} ok={ok}",
                want_names.join("+"),
                if got.is_empty() {
                    out.kind.as_str().to_string()
                } else {
                    got.join("+")
                }
            );
            let category = if hidden.len() == 2 {
                Category::Pair
            } else {
                Category::Triple
            };
            Some(result(category, ok, None, line))
        }
        Hidden::Null => {
            let out = run(&sc, Effects::default())?;
            let ok = out.kind == VerdictKind::Agrees;
            let line = format!(
                "CASE {name} noise={noise} seed={seed} truth=none named={} ok={ok}",
                out.verdict()
            );
            Some(result(Category::Null, ok, None, line))
        }
        Hidden::OutOfLibrary(c) => {
            let truth = out_of_library(&sc, c);
            let out = run(&truth, Effects::default())?;
            // A robot change the run cannot see (a torsional stiffness on a
            // run that never twists) is right to "agree": counted apart.
            let visible = out.nominal_holdout.whitened_rms > 1.5;
            // The library must not claim it; the dictionary may find it.
            let ok = if visible {
                matches!(out.kind, VerdictKind::Unexplained | VerdictKind::Discovered)
            } else {
                out.kind != VerdictKind::Explained
            };
            let category = if visible {
                Category::OutOfLibrary
            } else {
                Category::NoTrace
            };
            let line = format!(
                "CASE {name} noise={noise} seed={seed} truth=out:{c} named={} ok={ok}",
                out.verdict()
            );
            Some(result(category, ok, None, line))
        }
        Hidden::Terms(terms) => {
            let out = run(
                &sc,
                Effects {
                    terms: terms.clone(),
                    ..Effects::default()
                },
            )?;
            let ok = out.kind == VerdictKind::Discovered
                && terms
                    .iter()
                    .all(|t| out.effects.terms.iter().any(|f| same_place_and_form(t, f)));
            let line = format!(
                "CASE {name} noise={noise} seed={seed} truth=term:{} named={} ok={ok}",
                terms.iter().map(Term::name).collect::<Vec<_>>().join("+"),
                out.verdict()
            );
            Some(result(Category::Discovered, ok, None, line))
        }
        Hidden::Wall => {
            let (m, contact) = wall_measurement(&sc, noise, seed)?;
            let out = run_workflow(&sc, &m, &wopts, &|_, _, _| {}).ok()?;
            let onset = out.onset.as_ref().map(|o| o.t);
            let ok = out.kind == VerdictKind::Unexplained
                && onset.is_some_and(|t| (t - contact).abs() <= 0.1);
            let line = format!(
                "CASE {name} noise={noise} seed={seed} truth=wall@{contact:.3}s onset={} named={} ok={ok}",
                onset.map_or("none".into(), |t| format!("{t:.3}s")),
                out.verdict()
            );
            Some(result(Category::OutOfDictionary, ok, None, line))
        }
    }
}

/// The dictionary terms the matrix hides on `sc`'s robot, one per case: a
/// chamber 4 mm short (a constant on chamber 2's chord), dry friction on
/// every chamber's bend toward x, cable 2's tension turned into every
/// chamber's bend toward y (holes about 9° off), and a 0.3 N push along x on
/// guider 3 from the middle of the run.
pub fn dictionary_cases(sc: &Scenario) -> Vec<Term> {
    let n = sc.robot.guiders;
    let k = sc.robot.linear_stiffness;
    let mid = (0.5 * sc.sim.duration * 100.0).round() / 100.0;
    vec![
        Term::chamber(
            TermKind::Constant,
            2.min(n),
            2.min(n),
            Dof::Axial,
            -0.004 * k,
        ),
        Term::chamber(TermKind::SignVelocity, 1, n, Dof::BendX, -0.002),
        Term::tension(2.min(sc.robot.cable_count()), 1, n, Dof::BendY, 0.15),
        Term::force(3.min(n), [0.3, 0.0, 0.0], mid),
    ]
}

/// Whether the found term `f` has the hidden term `t`'s form (kind and
/// coordinate) and place (its cable or guider, and chambers that overlap).
fn same_place_and_form(t: &Term, f: &Term) -> bool {
    let overlap = match (t.range(), f.range()) {
        (Some((a, b)), Some((c, d))) => a <= d && c <= b,
        (None, None) => true,
        _ => false,
    };
    t.kind == f.kind
        && t.dof == f.dof
        && t.cable == f.cable
        && t.guider == f.guider
        && overlap
        && (t.kind != TermKind::Force || (t.from - f.from).abs() <= 0.1)
}

/// Stiffness of the wall of [`wall_measurement`], N/m.
pub const WALL_STIFFNESS: f64 = 300.0;

/// A run of `sc` whose top guider hits a wall: a one-sided spring of
/// [`WALL_STIFFNESS`] on its x beyond 60% of the largest x of the nominal
/// run, stepped by hand around the simulator (nothing in the library or the
/// dictionary is state-dependent this way). Returns the top guider's
/// position every 10 ms with Gaussian noise of `noise` m per axis (seeded
/// ChaCha8) and the time of the first step in contact, s; None when the tip
/// never reaches the wall or the run fails.
pub fn wall_measurement(sc: &Scenario, noise: f64, seed: u64) -> Option<(Measured, f64)> {
    use rand_distr::{Distribution, Normal};
    let model = sc.model().ok()?;
    let dt = sc.sim.integration.dt;
    let steps = (sc.sim.duration / dt).round() as usize;
    let every = ((0.01 / dt).round() as usize).max(1);
    // The top guider's (t, position) samples and the first contact time.
    type Track = (Vec<(f64, [f64; 3])>, Option<f64>);
    let run = |wall: Option<f64>| -> Option<Track> {
        let first = sc.inputs_at(0.0);
        let mut st = model.initial_state(sc.sim.initial, &first).ok()?;
        let mut ws = model.workspace();
        let mut out = Vec::new();
        let mut contact = None;
        for k in 0..steps {
            let t = k as f64 * dt;
            let mut inputs = sc.inputs_at(t);
            let p = model.observe(&st, &inputs, &mut ws).ok()?.tip_in_world();
            if k % every == 0 {
                out.push((t, [p.x, p.y, p.z]));
            }
            if let Some(xw) = wall
                && p.x > xw
            {
                contact.get_or_insert(t);
                inputs.external.push(ExternalForce {
                    guider: model.guiders(),
                    force: [-WALL_STIFFNESS * (p.x - xw), 0.0, 0.0],
                });
            }
            crate::sim::step(&model, &mut st, &inputs, &mut ws).ok()?;
        }
        Some((out, contact))
    };
    let (free, _) = run(None)?;
    let xmax = free.iter().map(|s| s.1[0]).fold(f64::MIN, f64::max);
    let (hit, contact) = run(Some(0.6 * xmax))?;
    let contact = contact?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let normal = Normal::new(0.0, noise.max(0.0)).ok()?;
    let g = model.guiders();
    let mut w = crate::csvio::Text::new("");
    w.names(&crate::csvio::position_header(&[g]));
    for (t, p) in &hit {
        let noisy = [
            p[0] + normal.sample(&mut rng),
            p[1] + normal.sample(&mut rng),
            p[2] + normal.sample(&mut rng),
        ];
        w.values([*t].into_iter().chain(noisy).map(Some));
    }
    let csv = w.finish();
    Some((Measured::from_csv(&csv, "wall").ok()?, contact))
}

/// Right out of total.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Tally {
    pub right: usize,
    pub total: usize,
}

impl Tally {
    fn add(&mut self, ok: bool) {
        self.total += 1;
        self.right += ok as usize;
    }

    /// `right/total = P%`, or `–` when empty.
    pub fn rate(&self) -> String {
        if self.total == 0 {
            "–".into()
        } else {
            format!(
                "{}/{} = {:.0}%",
                self.right,
                self.total,
                100.0 * self.right as f64 / self.total as f64
            )
        }
    }
}

/// The matrix's scores: one tally per category, single effects per scenario,
/// and the confusion counts (hidden single effect -> what was named).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Scores {
    pub single: Tally,
    pub pairs: Tally,
    pub triples: Tally,
    pub nulls: Tally,
    pub out_of_library: Tally,
    pub no_trace: Tally,
    pub discovered: Tally,
    pub out_of_dictionary: Tally,
    pub per_scenario: BTreeMap<String, Tally>,
    pub confusion: BTreeMap<String, BTreeMap<String, usize>>,
}

/// Tally scored cases (in any order: the scores do not depend on it).
pub fn score(results: &[CaseResult]) -> Scores {
    let mut s = Scores::default();
    for r in results {
        match r.category {
            Category::Single => {
                s.single.add(r.ok);
                s.per_scenario
                    .entry(r.scenario.clone())
                    .or_default()
                    .add(r.ok);
            }
            Category::Pair => s.pairs.add(r.ok),
            Category::Triple => s.triples.add(r.ok),
            Category::Null => s.nulls.add(r.ok),
            Category::OutOfLibrary => s.out_of_library.add(r.ok),
            Category::NoTrace => s.no_trace.add(r.ok),
            Category::Discovered => s.discovered.add(r.ok),
            Category::OutOfDictionary => s.out_of_dictionary.add(r.ok),
        }
        if let Some((truth, named)) = &r.confusion {
            *s.confusion
                .entry(truth.clone())
                .or_default()
                .entry(named.clone())
                .or_default() += 1;
        }
    }
    s
}

/// The closing block of the matrix's output (rates against their targets,
/// per scenario, the confusion lines), after `elapsed_s` s of wall time.
pub fn summary_text(scores: &Scores, elapsed_s: f64) -> String {
    let mut t = String::new();
    let mut line = |s: String| {
        t.push_str(&s);
        t.push('\n');
    };
    line(format!("\n== hidden-effect matrix ({elapsed_s:.0} s) =="));
    line(format!(
        "single effects right: {} (target ≥ 90%)",
        scores.single.rate()
    ));
    line(format!(
        "pairs right: {} (target ≥ 75%)",
        scores.pairs.rate()
    ));
    line(format!("triples right: {}", scores.triples.rate()));
    line(format!(
        "nulls \"agrees\": {} (target ≥ 95%)",
        scores.nulls.rate()
    ));
    line(format!(
        "out of library, \"unexplained\" or \"discovered\": {} (target ≥ 90%)",
        scores.out_of_library.rate()
    ));
    line(format!(
        "dictionary terms discovered at their place with their form: {}",
        scores.discovered.rate()
    ));
    line(format!(
        "out of the dictionary, \"unexplained\" with the onset within 0.1 s: {}",
        scores.out_of_dictionary.rate()
    ));
    line(format!(
        "effects that leave no trace, \"agrees\" or \"not testable\": {}",
        scores.no_trace.rate()
    ));
    line("\nper scenario (single effects):".to_string());
    for (s, tally) in &scores.per_scenario {
        line(format!("  {s}: {}", tally.rate()));
    }
    line("\nconfusion (truth -> named: count):".to_string());
    for (truth, named) in &scores.confusion {
        for (n, c) in named {
            line(format!("  {truth} -> {n}: {c}"));
        }
    }
    t
}

#[cfg(test)]
mod tests {
    // The options' parsing.

    fn bench(args: &[&str]) -> Result<MatrixOptions, clap::Error> {
        MatrixOptions::from_bench_args(std::iter::once("discrepancy").chain(args.iter().copied()))
    }

    #[test]
    fn the_defaults_are_the_documented_ones() {
        let d = MatrixOptions::default();
        assert_eq!(d.scenarios, SCENARIOS);
        assert_eq!(d.seeds, 5);
        assert_eq!(d.noise, [3e-4, 1e-3]);
        assert_eq!((d.pairs, d.triples, d.threads), (6, 3, 2));
        assert!(d.only.is_empty());
        assert_eq!(d.dt, None);
        // No flags, and cargo's `--bench` alone, are the defaults.
        assert_eq!(bench(&[]).expect("no flags"), d);
        assert_eq!(bench(&["--bench"]).expect("--bench"), d);
    }

    #[test]
    fn every_flag_reaches_its_field() {
        let o = bench(&[
            "--scenarios",
            "fig6b,excite",
            "--seeds",
            "2",
            "--noise",
            "0.001",
            "--pairs",
            "1",
            "--triples",
            "0",
            "--only",
            "single,null",
            "--dt",
            "0.005",
            "--threads",
            "4",
            "--bench",
        ])
        .expect("parses");
        assert_eq!(
            o,
            MatrixOptions {
                scenarios: vec!["fig6b".into(), "excite".into()],
                seeds: 2,
                noise: vec![1e-3],
                pairs: 1,
                triples: 0,
                only: vec!["single".into(), "null".into()],
                dt: Some(0.005),
                threads: 4,
            }
        );
    }

    /// A bad value is an error naming the flag and the value, not the
    /// default kept.
    #[test]
    fn a_bad_value_is_refused_with_the_flag_named() {
        for (args, flag, value) in [
            (&["--seeds", "five"][..], "--seeds <N>", "five"),
            (&["--noise", "0.001,1mm"], "--noise <M>", "1mm"),
            (&["--dt", "fast"], "--dt <S>", "fast"),
            (&["--threads", "1.5"], "--threads <N>", "1.5"),
            (&["--only", "singles"], "--only <KINDS>", "singles"),
        ] {
            let e = bench(args).expect_err("a bad value");
            let msg = e.to_string();
            assert!(msg.contains(flag) && msg.contains(value), "{args:?}: {msg}");
        }
        let msg = bench(&["--only", "singles"])
            .expect_err("bad kind")
            .to_string();
        assert!(msg.contains("single, pair"), "the kinds are listed: {msg}");
        let e = bench(&["--seed", "3"]).expect_err("an unknown flag");
        assert_eq!(e.kind(), clap::error::ErrorKind::UnknownArgument);
    }

    /// The Python package's JSON: a missing key takes its default, and the
    /// defaults round-trip.
    #[test]
    fn the_json_form_keeps_its_defaults() {
        let d = MatrixOptions::default();
        let back: MatrixOptions =
            serde_json::from_str(&serde_json::to_string(&d).expect("to JSON")).expect("from JSON");
        assert_eq!(back, d);
        let o: MatrixOptions = serde_json::from_str(r#"{"seeds": 2}"#).expect("from JSON");
        assert_eq!(o, MatrixOptions { seeds: 2, ..d });
    }

    use super::*;

    fn cal(scenario: &str, traced: usize) -> Calibration {
        let effects = LIBRARY
            .iter()
            .filter(|e| !e.nuisance)
            .enumerate()
            .flat_map(|(i, e)| {
                [3e-3, 1e-3].map(|target| Calibrated {
                    effect: e.name.to_string(),
                    target,
                    value: (i < traced).then(|| vec![i as f64]),
                })
            })
            .collect();
        Calibration {
            scenario: scenario.into(),
            effects,
        }
    }

    #[test]
    fn cases_count_and_draw_distinct_traced_effects() {
        let opts = MatrixOptions {
            seeds: 2,
            noise: vec![1e-3],
            ..MatrixOptions::default()
        };
        let effects = LIBRARY.iter().filter(|e| !e.nuisance).count();
        let cs = cases(&[cal("fig6b", 4), cal("excite", 1)], &opts);
        // Per seed: 2 singles per effect, 6 pairs and 3 triples (only where
        // at least 2 and 3 effects leave a trace), a null, 4 out of library,
        // 4 dictionary terms and a wall.
        let per_seed = |pairs: bool| 2 * effects + if pairs { 9 } else { 0 } + 1 + 4 + 4 + 1;
        assert_eq!(cs.len(), 2 * per_seed(true) + 2 * per_seed(false));
        for c in &cs {
            if let Hidden::Combined(h) = &c.hidden {
                let mut names: Vec<&str> = h.iter().map(|x| x.0.as_str()).collect();
                names.sort();
                names.dedup();
                assert_eq!(names.len(), h.len(), "distinct effects in {c:?}");
                assert!(h.iter().all(|(_, v)| v[0] < 4.0), "only traced ones");
                assert_eq!(c.scenario, "fig6b");
            }
        }
        // The draws are a function of the order alone.
        assert_eq!(cs, cases(&[cal("fig6b", 4), cal("excite", 1)], &opts));
    }

    #[test]
    fn scores_are_independent_of_order() {
        let r = |cat, ok, conf: Option<(&str, &str)>| CaseResult {
            scenario: "fig6b".into(),
            category: cat,
            ok,
            confusion: conf.map(|(a, b)| (a.into(), b.into())),
            line: String::new(),
        };
        let mut rs = vec![
            r(Category::Single, true, Some(("a", "a"))),
            r(Category::Single, false, Some(("a", "b"))),
            r(Category::Null, true, None),
            r(Category::NoTrace, true, Some(("c", "agrees (no trace)"))),
        ];
        let s = score(&rs);
        assert_eq!(s.single, Tally { right: 1, total: 2 });
        assert_eq!(s.nulls.rate(), "1/1 = 100%");
        assert_eq!(s.pairs.rate(), "–");
        assert_eq!(s.confusion["a"]["b"], 1);
        rs.reverse();
        assert_eq!(score(&rs), s);
        let text = summary_text(&s, 3.0);
        assert!(text.contains("single effects right: 1/2 = 50% (target ≥ 90%)"));
        assert!(text.contains("  a -> b: 1\n"));
    }
}
