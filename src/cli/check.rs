//! `srcbot check` and `srcbot scenarios`: what a scenario would run, and
//! the built-ins.

use anyhow::{Context, Result};
use srcbot::sim::{self, Scenario};

#[derive(clap::Args)]
pub struct CheckArgs {
    /// Scenario file or built-in name.
    file: String,
    /// Print the whole scenario as TOML.
    #[arg(long)]
    print: bool,
}

/// Lists the built-in scenarios: name, duration, description.
pub fn scenarios() -> Result<()> {
    for name in sim::scenario::builtin_names() {
        let s = sim::scenario::builtin(name).context("built-in scenario")?;
        srcbot::outln!("{name:<18} {:>5.1} s  {}", s.sim.duration, s.description)?;
    }
    Ok(())
}

/// Validates the scenario and prints its robot, model, effects and
/// schedule; with `--print`, the scenario as TOML after them.
pub fn check(a: CheckArgs) -> Result<()> {
    let CheckArgs { file, print } = a;
    let s = Scenario::resolve(&file)?;
    let model = s.model().with_context(|| file.clone())?;
    // With --print the summary lines are TOML comments, so that
    // `check --print > f.toml` writes a loadable scenario.
    let c = if print { "# " } else { "" };
    srcbot::outln!("{c}{file}: ok")?;
    srcbot::outln!(
        "{c}  robot: {} guiders, {}, D_c = {} m, m = {} kg, friction η = {}",
        s.robot.guiders,
        segment_lengths(&model),
        srcbot::text::num(s.robot.cable_circle_diameter),
        srcbot::text::num(s.robot.guider_mass),
        srcbot::text::num(s.robot.friction)
    )?;
    srcbot::outln!(
        "{c}  model: {}, integrator {} at dt = {} s, {} s, start: {}",
        model.formulation().name(),
        s.sim.integration.integrator.name(),
        srcbot::text::num(s.sim.integration.dt),
        srcbot::text::num(s.sim.duration),
        initial_name(s.sim.initial)
    )?;
    if s.effects.is_off() {
        srcbot::outln!("{c}  effects: none")?;
    } else {
        let t = toml::to_string(&s.effects).unwrap_or_default();
        let list: Vec<&str> = t.lines().map(str::trim).filter(|l| !l.is_empty()).collect();
        srcbot::outln!("{c}  effects: {}", list.join(", "))?;
    }
    for a in &s.actuation {
        srcbot::outln!("{c}  t = {:>7.3} s  motor forces {:?} N", a.t, a.forces)?;
    }
    for e in &s.external {
        srcbot::outln!(
            "{c}  t = {:>7.3} .. {:.3} s  force {:?} N on guider {}",
            e.t_start,
            e.t_end,
            e.force,
            e.guider
        )?;
    }
    for l in &s.lock {
        srcbot::outln!(
            "{c}  t = {:>7.3} s  {}",
            l.t,
            if l.locked { "lock" } else { "unlock" }
        )?;
    }
    if print {
        srcbot::outln!("{}", s.to_toml()?)?;
    }
    Ok(())
}

/// The segment lengths in words: `L0 = 0.057 m` when every segment has one
/// length, else per section, e.g. `sections: 10 × L0 = 0.02 m, 10 × L0 =
/// 0.02 m` (a section whose segments differ gives their range).
fn segment_lengths(model: &sim::Model) -> String {
    let layout = model.layout();
    let l0: Vec<f64> = (0..model.guiders()).map(|i| model.l0(i)).collect();
    if layout.sections() <= 1 {
        let (lo, hi) = l0
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(a, b), &x| (a.min(x), b.max(x)));
        return if lo == hi {
            format!("L0 = {} m", srcbot::text::num(lo))
        } else {
            format!(
                "L0 = {} to {} m",
                srcbot::text::num(lo),
                srcbot::text::num(hi)
            )
        };
    }
    let mut parts = Vec::new();
    for k in 0..layout.sections() {
        let seg: Vec<f64> = l0
            .iter()
            .zip(&layout.section)
            .filter(|(_, s)| **s == k)
            .map(|(l, _)| *l)
            .collect();
        let (lo, hi) = seg
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(a, b), &x| (a.min(x), b.max(x)));
        let len = if lo == hi {
            srcbot::text::num(lo)
        } else {
            format!("{} to {}", srcbot::text::num(lo), srcbot::text::num(hi))
        };
        parts.push(format!("{} × L0 = {len} m", seg.len()));
    }
    format!("{} sections: {}", layout.sections(), parts.join(", "))
}

/// The `sim.initial` value as a scenario file spells it.
fn initial_name(i: sim::params::InitialCondition) -> &'static str {
    match i {
        sim::params::InitialCondition::Gravity => "gravity",
        sim::params::InitialCondition::FirstInputs => "first_inputs",
        sim::params::InitialCondition::Straight => "straight",
    }
}
