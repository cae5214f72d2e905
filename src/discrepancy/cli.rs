//! The `discrepancy`, `synth` and `identify-stiffness` subcommands: argument
//! structs (clap) and their entry points. This is the binary's edge: errors
//! become `anyhow` messages, progress goes to stderr.

use super::library;
use super::measured::Measured;
use super::synth::{Observe, SynthOptions, synth};
use super::workflow::{Options, run_workflow};
use crate::sim::{Effects, Scenario};
use anyhow::{Context, Result, bail};
use std::io::Write;
use std::path::PathBuf;

/// `srcbot discrepancy`.
#[derive(clap::Args, Debug)]
pub struct DiscrepancyArgs {
    /// The run's inputs: a built-in scenario name or a scenario file (its
    /// robot and `[effects]` are the nominal model).
    pub scenario: String,
    /// Measured CSV (`t`, `g<i>_x|y|z|theta`; see docs/discrepancy.md).
    pub measured: PathBuf,
    /// Output folder for report.md, summary.json, plots and augmented.toml.
    #[arg(long)]
    pub out: PathBuf,
    /// Fraction of the run, at its end, held out from fitting.
    #[arg(long, default_value_t = 1.0 / 3.0)]
    pub holdout: f64,
    /// Effects added at most.
    #[arg(long, default_value_t = 2)]
    pub max_effects: usize,
    /// Only these candidate effects (comma-separated names; default all).
    #[arg(long, value_delimiter = ',')]
    pub only: Vec<String>,
    /// Worker threads.
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// `srcbot synth`.
#[derive(clap::Args, Debug)]
pub struct SynthArgs {
    /// Built-in scenario name or scenario file.
    pub scenario: String,
    /// Hidden effect NAME=VALUE[,VALUE] (repeatable), e.g. actuation_delay=0.03.
    #[arg(long = "effect")]
    pub effects: Vec<String>,
    /// Position noise per axis, m.
    #[arg(long, default_value_t = 3e-4)]
    pub noise: f64,
    /// Bending-angle noise, rad.
    #[arg(long, default_value_t = 3e-3)]
    pub noise_theta: f64,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// top (the top guider's x, y, z) or all (every guider's x, y, z, theta).
    #[arg(long, default_value = "top")]
    pub observe: String,
    /// Sample rate, Hz.
    #[arg(long, default_value_t = 100.0)]
    pub rate: f64,
    /// Probability that a guider is missing from a sample.
    #[arg(long, default_value_t = 0.02)]
    pub dropout: f64,
    /// Output CSV.
    #[arg(long)]
    pub out: PathBuf,
}

/// `srcbot identify-stiffness`.
#[derive(clap::Args, Debug)]
pub struct StiffnessArgs {
    /// CSV of one unit: `kind,load,displacement` (see docs/discrepancy.md).
    pub data: PathBuf,
    /// Natural length L0 of the unit, m.
    #[arg(long, default_value_t = 0.057)]
    pub segment_length: f64,
}

fn progress_bar(done: usize, total: usize, round: usize) {
    let width = 30;
    let filled = (done * width).checked_div(total).unwrap_or(width);
    let mut err = std::io::stderr();
    let _ = write!(
        err,
        "\rround {round}: fitting candidates [{}{}] {done}/{total}",
        "#".repeat(filled),
        "-".repeat(width - filled)
    );
    if done == total {
        let _ = writeln!(err);
    }
    let _ = err.flush();
}

/// Run `srcbot discrepancy`.
pub fn discrepancy(a: DiscrepancyArgs) -> Result<()> {
    let sc = Scenario::resolve(&a.scenario)?;
    let m = Measured::load(&a.measured)?;
    m.check_guiders(sc.robot.guiders, &a.measured.display().to_string())?;
    let mut opts = Options {
        holdout: a.holdout,
        max_effects: a.max_effects,
        threads: a.threads,
        ..Options::default()
    };
    if !a.only.is_empty() {
        opts.candidates = Vec::new();
        for name in &a.only {
            let Some(s) = library::spec(name.trim()) else {
                bail!(
                    "--only {name}: unknown effect: expected one of {}",
                    library::names().join(", ")
                );
            };
            opts.candidates.push(s.name);
        }
    }
    let quiet = a.quiet;
    let progress = move |d: usize, t: usize, r: usize| {
        if !quiet {
            progress_bar(d, t, r)
        }
    };
    let out = run_workflow(&sc, &m, &opts, &progress)
        .with_context(|| format!("discrepancy workflow on {}", a.scenario))?;
    let files = super::report::write_report(&a.out, &sc, &m, &out)
        .with_context(|| format!("writing the report to {}", a.out.display()))?;
    println!(
        "{}: held-out gap {:.2} mm -> {:.2} mm ({} simulations, {:.1} s); wrote {}",
        out.verdict(),
        out.nominal_holdout.1,
        out.augmented_holdout.1,
        out.simulations,
        out.wall_s,
        files.join(", ")
    );
    Ok(())
}

/// Run `srcbot synth`.
pub fn synth_cmd(a: SynthArgs) -> Result<()> {
    let sc = Scenario::resolve(&a.scenario)?;
    let mut effects = Effects::default();
    for e in &a.effects {
        library::parse_assignment(&mut effects, e).map_err(|m| anyhow::anyhow!("--effect {m}"))?;
    }
    effects
        .validate(sc.robot.guiders, sc.robot.damping_bending)
        .map_err(|e| anyhow::anyhow!("--effect: {e}"))?;
    let observe = match a.observe.as_str() {
        "top" => Observe::Top,
        "all" => Observe::All,
        o => bail!("--observe {o}: expected `top` or `all`"),
    };
    let opts = SynthOptions {
        effects,
        noise: a.noise,
        noise_theta: a.noise_theta,
        seed: a.seed,
        observe,
        rate: a.rate,
        dropout: a.dropout,
        ..SynthOptions::default()
    };
    let m = synth(&sc, &opts).with_context(|| format!("synthesising {}", a.scenario))?;
    std::fs::write(&a.out, m.to_csv()).with_context(|| format!("writing {}", a.out.display()))?;
    println!(
        "{}: {} samples of {} columns, wrote {}",
        a.scenario,
        m.times.len(),
        m.channels.len(),
        a.out.display()
    );
    Ok(())
}

/// Run `srcbot identify-stiffness`.
pub fn identify_stiffness(a: StiffnessArgs) -> Result<()> {
    let text = super::stiffness::identify_file(&a.data, a.segment_length)?;
    print!("{text}");
    Ok(())
}
