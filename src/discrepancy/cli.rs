//! The `discrepancy`, `synth` and `identify-stiffness` subcommands: argument
//! structs (clap) and their entry points. This is the binary's edge: errors
//! become `anyhow` messages, progress goes to stderr.

use super::library;
use super::measured::Measured;
use super::synth::{Observe, SynthOptions, synth};
use super::workflow::{Options, ValidationScheme, run_workflow};
use crate::sim::{Effects, Scenario};
use anyhow::{Context, Result, bail};
use indicatif::{ProgressBar, ProgressStyle};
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
    /// Which samples judge the fits: `events` (windows around every input
    /// event, transients and static poses) or `tail` (the end of the run,
    /// `--holdout` of it).
    #[arg(long, default_value = "events")]
    pub validation: String,
    /// With `--validation tail`: the fraction of the run, at its end, held out.
    #[arg(long, default_value_t = 1.0 / 3.0)]
    pub holdout: f64,
    /// Effects named at most (1 to 3).
    #[arg(long, default_value_t = 3)]
    pub max_effects: usize,
    /// Fit the camera frame (`measurement_frame`: 3 translations, 3
    /// rotations) alongside every model.
    #[arg(long)]
    pub register: bool,
    /// Only these candidate effects (comma-separated names; default all).
    #[arg(long, value_delimiter = ',')]
    pub only: Vec<String>,
    /// Do not search the discovery dictionary (generated generalised-force
    /// terms) when no library set explains the run.
    #[arg(long)]
    pub no_discover: bool,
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
    /// top (the top guider's x, y, z), all (every guider's x, y, z, theta),
    /// cables (every cable's length and tension), or a combination such as
    /// top+cables.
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

/// The workflow's progress on stderr: one bar per stage (screening, fits of
/// each set size, the final refit), each left on its own line when done.
/// Nothing is drawn when stderr is not a terminal.
struct StageBars {
    max_effects: usize,
    current: std::sync::Mutex<Option<(usize, ProgressBar)>>,
}

impl StageBars {
    fn new(max_effects: usize) -> Self {
        Self {
            max_effects,
            current: std::sync::Mutex::new(None),
        }
    }

    fn stage_name(&self, stage: usize) -> String {
        match stage {
            1 => "screening the library".to_string(),
            s if s <= self.max_effects + 1 => format!("fitting sets of {}", s - 1),
            _ => "refitting the chosen set".to_string(),
        }
    }

    fn update(&self, done: usize, total: usize, stage: usize) {
        // A poisoned lock only means another progress call panicked: the bar
        // is still usable.
        let mut cur = self
            .current
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        if cur.as_ref().is_none_or(|(s, _)| *s != stage) {
            if let Some((_, old)) = cur.take() {
                old.finish();
            }
            let bar = ProgressBar::new(total as u64).with_style(
                ProgressStyle::with_template("{msg:<26} [{bar:30}] {pos}/{len}")
                    .expect("a valid template")
                    .progress_chars("#-"),
            );
            bar.set_message(self.stage_name(stage));
            *cur = Some((stage, bar));
        }
        if let Some((_, bar)) = cur.as_ref() {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
            if done >= total {
                bar.finish();
            }
        }
    }
}

/// Most worker threads `--threads` takes (more than any machine's cores is
/// a typo).
pub const MAX_THREADS: usize = 1024;

/// Run `srcbot discrepancy`.
pub fn discrepancy(a: DiscrepancyArgs) -> Result<()> {
    if a.out.exists() && !a.out.is_dir() {
        bail!(
            "--out {}: a file of that name exists; expected a folder for the report (it is created if missing)",
            a.out.display()
        );
    }
    if !(1..=MAX_THREADS).contains(&a.threads) {
        bail!(
            "--threads {}: expected 1 to {MAX_THREADS} worker threads",
            a.threads
        );
    }
    // A report that would replace an input is refused before the work.
    super::report::check_report_dir(
        &a.out,
        &[std::path::Path::new(&a.scenario), a.measured.as_path()],
    )?;
    let sc = Scenario::resolve(&a.scenario)?;
    let m = Measured::load(&a.measured)?;
    m.check_guiders(sc.robot.guiders, &a.measured.display().to_string())?;
    m.check_cables(sc.robot.cable_count(), &a.measured.display().to_string())?;
    let validation = match a.validation.as_str() {
        "events" => ValidationScheme::Events,
        "tail" => ValidationScheme::Tail(a.holdout),
        v => bail!("--validation {v}: expected `events` or `tail`"),
    };
    let mut opts = Options {
        validation,
        max_effects: a.max_effects,
        threads: a.threads,
        register: a.register,
        discover: !a.no_discover,
        ..Options::default()
    };
    if !a.only.is_empty() {
        opts.candidates = Vec::new();
        for name in &a.only {
            let Some(s) = library::spec(name.trim()).filter(|s| !s.nuisance) else {
                bail!(
                    "--only {name}: unknown effect: expected one of {} (measurement_frame is fitted with --register)",
                    library::searchable_names().join(", ")
                );
            };
            opts.candidates.push(s.name);
        }
    }
    // A run this machine cannot hold is refused before any simulation.
    super::memory::check_fits(
        &super::memory::Size::of(&m, super::workflow::screening_columns(&sc, &opts)),
        super::memory::available_bytes(),
    )
    .with_context(|| a.measured.display().to_string())?;
    let quiet = a.quiet;
    let bars = StageBars::new(opts.max_effects);
    let progress = |d: usize, t: usize, r: usize| {
        if !quiet {
            bars.update(d, t, r)
        }
    };
    let out = run_workflow(&sc, &m, &opts, &progress)
        .with_context(|| format!("discrepancy workflow on {}", a.scenario))?;
    let inputs = [std::path::Path::new(&a.scenario), a.measured.as_path()];
    let files = super::report::write_report(&a.out, &sc, &m, &out, &inputs)
        .with_context(|| format!("writing the report to {}", a.out.display()))?;
    crate::outln!(
        "{}: judging-window gap {:.2} {u} -> {:.2} {u} ({} simulations, {:.1} s); wrote {}",
        out.verdict(),
        out.nominal_holdout.overall_mm,
        out.augmented_holdout.overall_mm,
        out.simulations,
        out.wall_s,
        files.join(", "),
        u = out.nominal_holdout.overall_unit
    )?;
    Ok(())
}

/// Run `srcbot synth`.
pub fn synth_cmd(a: SynthArgs) -> Result<()> {
    let sc = Scenario::resolve(&a.scenario)?;
    let mut effects = Effects::default();
    let mut seen: Vec<&str> = Vec::new();
    for e in &a.effects {
        let name = e.split_once('=').map_or(e.as_str(), |(n, _)| n).trim();
        if seen.contains(&name) {
            bail!("--effect {name} is given twice: expected each effect at most once");
        }
        seen.push(name);
        library::parse_assignment(&mut effects, e, &sc.robot)
            .map_err(|m| anyhow::anyhow!("--effect {m}"))?;
    }
    effects
        .validate(&sc.robot)
        .map_err(|e| anyhow::anyhow!("--effect: {e}"))?;
    let observe = Observe::parse(&a.observe).map_err(|m| anyhow::anyhow!("--observe {m}"))?;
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
    let input = std::path::Path::new(&a.scenario);
    crate::files::check_not_input(&a.out, &[input])?;
    let m = synth(&sc, &opts).with_context(|| format!("synthesising {}", a.scenario))?;
    crate::files::write_atomic(&a.out, &[input], |w| w.write_all(m.to_csv().as_bytes()))?;
    crate::outln!(
        "{}: {} samples of {} columns, wrote {}",
        a.scenario,
        m.times.len(),
        m.channels.len(),
        a.out.display()
    )?;
    Ok(())
}

/// Run `srcbot identify-stiffness`.
pub fn identify_stiffness(a: StiffnessArgs) -> Result<()> {
    let text = super::stiffness::identify_file(&a.data, a.segment_length)?;
    use std::io::Write as _;
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes())
        .and_then(|()| out.flush())
        .map_err(crate::text::StdoutError)?;
    Ok(())
}
