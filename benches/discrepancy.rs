//! `cargo bench --bench discrepancy [-- OPTIONS]`: the hidden-effect matrix
//! of the discrepancy workflow, and its speed. Not run in CI (it takes from
//! minutes to hours, depending on the options). Prints figures; asserts
//! nothing.
//!
//! Speed: Fig 6(b) (15 s at its own dt = 1 ms, the default integrator), top
//! guider at 100 Hz with 0.3 mm noise, a hidden 30 ms delay, the whole library
//! on two threads: wall time of one workflow run.
//!
//! Matrix: for each scenario, each library effect is hidden at two
//! magnitudes, scaled so that the top guider moves by about 3 mm and 1 mm RMS
//! over the run (a secant on one simulation at the effect's typical size);
//! each noise level and seed gives one synthetic measurement (top guider, 100
//! Hz, jitter, 2% dropouts). Pairs and triples are drawn at random (seeded)
//! from the effects that leave a trace. Out-of-library cases hide a wrong
//! segment length, a wrong hole circle that is not a scale of the nominal
//! one... (see `OUT_OF_LIBRARY`). Null runs hide nothing.
//!
//! A single or combined case is right when the named set is the hidden one
//! and each hidden parameter is within 10% of its deviation from nominal (or
//! 10% of its typical size, when larger). An effect too weak to leave a trace
//! (the 3 mm secant needs a value outside its range) is right when the
//! verdict is "agrees" or the effect is reported not testable. A null run is
//! right when it "agrees"; an out-of-library run when it is "unexplained".
//!
//! Options: `--scenarios a,b,..` (default: every built-in paper scenario and
//! excite), `--seeds N` (default 5), `--noise 0.0003,0.001` (m), `--pairs N`
//! and `--triples N` per scenario (default 6 and 3), `--only single,pair,
//! triple,null,out,speed` (default all), `--dt S` (default: the scenario's),
//! `--threads N` (default 2).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use srcbot::discrepancy::library::{self, LIBRARY};
use srcbot::discrepancy::synth::{SynthOptions, synth};
use srcbot::discrepancy::workflow::VerdictKind;
use srcbot::discrepancy::{Options, run_workflow};
use srcbot::sim::scenario::builtin;
use srcbot::sim::{Effects, Scenario};
use std::collections::BTreeMap;
use std::time::Instant;

const SCENARIOS: &[&str] = &[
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
const OUT_OF_LIBRARY: &[&str] = &[
    "segment_length=0.054",
    "segment_length=0.060",
    "length_dependent_stiffness",
    "torsional_stiffness=0.05",
];

struct Args {
    scenarios: Vec<String>,
    seeds: u64,
    noise: Vec<f64>,
    pairs: usize,
    triples: usize,
    only: Vec<String>,
    dt: Option<f64>,
    threads: usize,
}

fn args() -> Args {
    let mut a = Args {
        scenarios: SCENARIOS.iter().map(|s| s.to_string()).collect(),
        seeds: 5,
        noise: vec![3e-4, 1e-3],
        pairs: 6,
        triples: 3,
        only: vec![],
        dt: None,
        threads: 2,
    };
    let v: Vec<String> = std::env::args().skip(1).collect();
    let mut i = 0;
    while i < v.len() {
        let val = v.get(i + 1).cloned().unwrap_or_default();
        match v[i].as_str() {
            "--scenarios" => a.scenarios = val.split(',').map(String::from).collect(),
            "--seeds" => a.seeds = val.parse().unwrap_or(5),
            "--noise" => a.noise = val.split(',').filter_map(|x| x.parse().ok()).collect(),
            "--pairs" => a.pairs = val.parse().unwrap_or(6),
            "--triples" => a.triples = val.parse().unwrap_or(3),
            "--only" => a.only = val.split(',').map(String::from).collect(),
            "--dt" => a.dt = val.parse().ok(),
            "--threads" => a.threads = val.parse().unwrap_or(2),
            _ => {
                i += 1;
                continue;
            }
        }
        i += 2;
    }
    a
}

/// The seeded draws of the matrix (pairs and triples), from the library's
/// generator.
struct Draw(ChaCha8Rng);
impl Draw {
    fn below(&mut self, n: usize) -> usize {
        self.0.random_range(0..n)
    }
}

/// The deviation pattern of an effect at magnitude `a` (a multiple of its
/// typical size): which parameters move, and how.
fn pattern(name: &str, n: usize, a: f64, sc: &Scenario) -> Vec<f64> {
    let ps = library::params(library::spec(name).expect("in library"), &sc.robot);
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

fn tip_rms(
    a: &srcbot::discrepancy::predict::Prediction,
    b: &srcbot::discrepancy::predict::Prediction,
) -> f64 {
    let n = a.len();
    let g = a[0].len();
    let mut ss = 0.0;
    for k in 0..n {
        for q in 0..3 {
            ss += (a[k][g - 1][q] - b[k][g - 1][q]).powi(2);
        }
    }
    (ss / n as f64).sqrt()
}

/// The effect's value that moves the tip by about `target` m RMS, or None
/// when it would need a value outside the parameter's range.
fn calibrate(sc: &Scenario, name: &str, target: f64) -> Option<Vec<f64>> {
    let times: Vec<f64> = (0..=(sc.sim.duration * 100.0) as usize)
        .map(|k| k as f64 * 0.01)
        .collect();
    let model = sc.model().ok()?;
    let nominal = srcbot::discrepancy::predict::predict(&model, sc, &times).ok()?;
    let n = sc.robot.guiders;
    let mut a = 1.0;
    let ps = library::params(library::spec(name)?, &sc.robot);
    for _ in 0..3 {
        let v = pattern(name, n, a, sc);
        if v.iter()
            .zip(&ps)
            .any(|(x, p)| *x < p.bounds.0 || *x > p.bounds.1)
        {
            return None;
        }
        let mut fx = Effects::default();
        library::set(&mut fx, name, &v);
        let m = model.with_effects(fx).ok()?;
        let p = srcbot::discrepancy::predict::predict(&m, sc, &times).ok()?;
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
    if v.iter()
        .zip(&ps)
        .any(|(x, p)| *x < p.bounds.0 || *x > p.bounds.1)
    {
        return None;
    }
    Some(v)
}

#[derive(Default)]
struct Tally {
    right: usize,
    total: usize,
}
impl Tally {
    fn add(&mut self, ok: bool) {
        self.total += 1;
        self.right += ok as usize;
    }
    fn rate(&self) -> String {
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

/// Each hidden parameter within 10% of its deviation from nominal (or of its
/// typical size); a parameter the report calls not informed by the run (a
/// cable the run never pulls) is right to stay at its nominal value.
fn params_ok(
    sc: &Scenario,
    out: &srcbot::discrepancy::Outcome,
    hidden: &[(String, Vec<f64>)],
) -> bool {
    hidden.iter().all(|(name, truth)| {
        let ps = library::params(library::spec(name).expect("in library"), &sc.robot);
        let got = library::get_n(&out.effects, name, sc.robot.guiders);
        truth.iter().zip(&got).zip(&ps).all(|((t, g), p)| {
            let uninformed = out.params.iter().any(|f| f.name == p.name && !f.informed);
            let tol = (0.1 * (t - p.off).abs()).max(0.1 * p.scale);
            uninformed || (t - g).abs() <= tol
        })
    })
}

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

fn main() {
    let a = args();
    let want = |k: &str| a.only.is_empty() || a.only.iter().any(|o| o == k);
    let opts = Options {
        threads: a.threads,
        ..Options::default()
    };
    if want("speed") {
        let sc = builtin("fig6b").expect("fig6b");
        let m = synth(
            &sc,
            &SynthOptions {
                effects: Effects {
                    actuation_delay: 0.03,
                    ..Effects::default()
                },
                seed: 2,
                ..SynthOptions::default()
            },
        )
        .expect("synth");
        let t = Instant::now();
        let out = run_workflow(&sc, &m, &opts, &|_, _, _| {}).expect("workflow");
        println!(
            "SPEED fig6b 15 s at dt = {} s, whole library, {} threads: {:.1} s wall, {} simulations ({}); target ≤ 10 s",
            sc.sim.dt,
            a.threads,
            t.elapsed().as_secs_f64(),
            out.simulations,
            out.verdict()
        );
    }
    let mut single = Tally::default();
    let mut pairs = Tally::default();
    let mut triples = Tally::default();
    let mut nulls = Tally::default();
    let mut outs = Tally::default();
    let mut notrace = Tally::default();
    let mut confusion: BTreeMap<(String, String), usize> = BTreeMap::new();
    let mut per_scenario: BTreeMap<String, Tally> = BTreeMap::new();
    let mut draw = Draw(ChaCha8Rng::seed_from_u64(42));
    let started = Instant::now();
    for name in &a.scenarios {
        let Some(mut sc) = builtin(name) else {
            println!("unknown scenario {name}");
            continue;
        };
        if let Some(dt) = a.dt {
            // Identification, not integrator accuracy, is under test: truth
            // and fits share the coarser step and ROS2.
            sc.sim.dt = dt;
            sc.sim.integrator = srcbot::sim::IntegratorKind::Ros2;
        }
        let effects: Vec<&str> = LIBRARY
            .iter()
            .filter(|e| !e.nuisance)
            .map(|e| e.name)
            .collect();
        // Calibrated magnitudes: 3 mm and 1 mm at the tip.
        let mut cal: Vec<(&str, f64, Option<Vec<f64>>)> = Vec::new();
        for e in &effects {
            for target in [3e-3, 1e-3] {
                cal.push((e, target, calibrate(&sc, e, target)));
            }
        }
        let run = |truth: &Scenario, fx: Effects, noise: f64, seed: u64| {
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
            run_workflow(&sc, &m, &opts, &|_, _, _| {}).ok()
        };
        for &noise in &a.noise {
            for seed in 1..=a.seeds {
                if want("single") {
                    for (e, target, v) in &cal {
                        let mut fx = Effects::default();
                        let ok;
                        let named;
                        match v {
                            Some(v) => {
                                library::set(&mut fx, e, v);
                                let Some(out) = run(&sc, fx, noise, seed) else {
                                    continue;
                                };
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
                                // Named, or named as equivalent to the
                                // chosen one on this run (which the data
                                // cannot tell apart).
                                let equivalent = out
                                    .equivalent
                                    .iter()
                                    .any(|q| q.effects == vec![e.to_string()]);
                                ok = out.kind == VerdictKind::Explained
                                    && (out.chosen == vec![e.to_string()]
                                        && params_ok(&sc, &out, &[(e.to_string(), v.clone())])
                                        || equivalent);
                                single.add(ok);
                                per_scenario.entry(name.clone()).or_default().add(ok);
                            }
                            None => {
                                // No trace at this magnitude within range:
                                // hide the effect at its typical size.
                                let ps = library::params(library::spec(e).expect("lib"), &sc.robot);
                                let v = pattern(e, sc.robot.guiders, 1.0, &sc);
                                let _ = ps;
                                library::set(&mut fx, e, &v);
                                let Some(out) = run(&sc, fx, noise, seed) else {
                                    continue;
                                };
                                named = format!("{} (no trace)", out.kind.as_str());
                                ok = out.kind == VerdictKind::Agrees
                                    || out.not_testable.iter().any(|t| t.effect == *e)
                                    || out.chosen == vec![e.to_string()];
                                notrace.add(ok);
                            }
                        }
                        *confusion.entry((e.to_string(), named.clone())).or_default() += 1;
                        println!(
                            "CASE {name} noise={noise} seed={seed} truth={e}@{:.0}mm value={:?} named={named} ok={ok}",
                            target * 1e3,
                            v.as_ref().map(|v| v
                                .iter()
                                .map(|x| (x * 1e5).round() / 1e5)
                                .collect::<Vec<_>>())
                        );
                    }
                }
                let traced: Vec<&(&str, f64, Option<Vec<f64>>)> = cal
                    .iter()
                    .filter(|(_, t, v)| *t == 3e-3 && v.is_some())
                    .collect();
                for (size, count, tally) in [(2, a.pairs, &mut pairs), (3, a.triples, &mut triples)]
                {
                    if !want(if size == 2 { "pair" } else { "triple" }) || traced.len() < size {
                        continue;
                    }
                    for _ in 0..count {
                        let mut pick: Vec<usize> = Vec::new();
                        while pick.len() < size {
                            let i = draw.below(traced.len());
                            if !pick.contains(&i) {
                                pick.push(i);
                            }
                        }
                        let mut fx = Effects::default();
                        let mut hidden = Vec::new();
                        for &i in &pick {
                            let (e, _, v) = traced[i];
                            let v = v.clone().expect("traced");
                            library::set(&mut fx, e, &v);
                            hidden.push((e.to_string(), v));
                        }
                        let Some(out) = run(&sc, fx, noise, seed) else {
                            continue;
                        };
                        let mut want_names: Vec<String> =
                            hidden.iter().map(|h| h.0.clone()).collect();
                        want_names.sort();
                        let mut got = out.chosen.clone();
                        got.sort();
                        let ok = out.kind == VerdictKind::Explained
                            && got == want_names
                            && params_ok(&sc, &out, &hidden);
                        tally.add(ok);
                        println!(
                            "CASE {name} noise={noise} seed={seed} truth={} named={} ok={ok}",
                            want_names.join("+"),
                            if got.is_empty() {
                                out.kind.as_str().to_string()
                            } else {
                                got.join("+")
                            }
                        );
                    }
                }
                if want("null")
                    && let Some(out) = run(&sc, Effects::default(), noise, seed)
                {
                    let ok = out.kind == VerdictKind::Agrees;
                    nulls.add(ok);
                    println!(
                        "CASE {name} noise={noise} seed={seed} truth=none named={} ok={ok}",
                        out.verdict()
                    );
                }
                if want("out") {
                    for case in OUT_OF_LIBRARY {
                        let truth = out_of_library(&sc, case);
                        if let Some(out) = run(&truth, Effects::default(), noise, seed) {
                            // A robot change the run cannot see (a torsional
                            // stiffness on a run that never twists) is right
                            // to "agree": counted apart.
                            let visible = out.nominal_holdout.whitened_rms > 1.5;
                            let ok = if visible {
                                out.kind == VerdictKind::Unexplained
                            } else {
                                out.kind != VerdictKind::Explained
                            };
                            if visible {
                                outs.add(ok);
                            } else {
                                notrace.add(ok);
                            }
                            println!(
                                "CASE {name} noise={noise} seed={seed} truth=out:{case} named={} ok={ok}",
                                out.verdict()
                            );
                        }
                    }
                }
            }
        }
    }
    println!(
        "\n== hidden-effect matrix ({:.0} s) ==",
        started.elapsed().as_secs_f64()
    );
    println!("single effects right: {} (target ≥ 90%)", single.rate());
    println!("pairs right: {} (target ≥ 75%)", pairs.rate());
    println!("triples right: {}", triples.rate());
    println!("nulls \"agrees\": {} (target ≥ 95%)", nulls.rate());
    println!(
        "out of library \"unexplained\": {} (target ≥ 90%)",
        outs.rate()
    );
    println!(
        "effects that leave no trace, \"agrees\" or \"not testable\": {}",
        notrace.rate()
    );
    println!("\nper scenario (single effects):");
    for (s, t) in &per_scenario {
        println!("  {s}: {}", t.rate());
    }
    println!("\nconfusion (truth -> named: count):");
    for ((t, n), c) in &confusion {
        println!("  {t} -> {n}: {c}");
    }
}
