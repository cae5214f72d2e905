//! `srcbot simulate`: a scenario run to a trajectory CSV, a rerun
//! recording, or a summary line.

use anyhow::{Context, Result, bail};
use clap::ValueEnum;
use srcbot::sim::{self, Formulation, IntegratorKind, Scenario};
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct SimulateArgs {
    /// Built-in scenario name (see `srcbot scenarios`) or a TOML file.
    #[arg(default_value = "default")]
    scenario: String,
    /// Output CSV (default: no file, summary only).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Override the formulation.
    #[arg(long, value_enum)]
    formulation: Option<FormulationArg>,
    /// Override the step, s.
    #[arg(long)]
    dt: Option<f64>,
    /// Override the integrator.
    #[arg(long, value_enum)]
    integrator: Option<IntegratorArg>,
    /// Override the duration, s.
    #[arg(long)]
    duration: Option<f64>,
    /// Write every k-th step to the CSV (default 1: every step).
    #[arg(long, default_value_t = 1)]
    every: u64,
    #[command(flatten)]
    record: srcbot::rr::cli::RecordArgs,
}

/// `--formulation` values (clap's view of [`Formulation`]).
#[derive(Clone, Copy, Debug, ValueEnum)]
enum FormulationArg {
    /// The energy-consistent multibody chain (default).
    Multibody,
    /// The paper's equations, for comparison with its SIMULINK model.
    Paper,
}

impl From<FormulationArg> for Formulation {
    fn from(f: FormulationArg) -> Self {
        match f {
            FormulationArg::Multibody => Formulation::Multibody,
            FormulationArg::Paper => Formulation::Paper,
        }
    }
}

/// `--integrator` values (clap's view of [`IntegratorKind`]).
#[derive(Clone, Copy, Debug, ValueEnum)]
enum IntegratorArg {
    /// The formulation's default.
    Auto,
    /// Four-stage Rosenbrock-W, third order.
    Ros34pw2,
    /// Two-stage Rosenbrock-W, second order (third with the exact Jacobian).
    Ros23,
    /// Two-stage Rosenbrock-W ROS2, second order.
    Ros2,
    /// ROS2 with Richardson extrapolation.
    Ros2x,
    /// Classical explicit RK4.
    Rk4,
    /// Adaptive Dormand-Prince 5(4).
    Dopri5,
}

impl From<IntegratorArg> for IntegratorKind {
    fn from(i: IntegratorArg) -> Self {
        match i {
            IntegratorArg::Auto => IntegratorKind::Auto,
            IntegratorArg::Ros34pw2 => IntegratorKind::Ros34pw2,
            IntegratorArg::Ros23 => IntegratorKind::Ros23,
            IntegratorArg::Ros2 => IntegratorKind::Ros2,
            IntegratorArg::Ros2x => IntegratorKind::Ros2x,
            IntegratorArg::Rk4 => IntegratorKind::Rk4,
            IntegratorArg::Dopri5 => IntegratorKind::Dopri5,
        }
    }
}

/// Runs the scenario with the overrides, writes the CSV and the recording
/// when asked, and prints the summary line.
pub fn simulate(a: SimulateArgs) -> Result<()> {
    let SimulateArgs {
        scenario: name,
        out,
        formulation,
        dt,
        integrator,
        duration,
        every,
        record,
    } = a;
    let formulation = formulation.map(Formulation::from);
    let integrator = integrator.map(IntegratorKind::from);
    let mut sc = Scenario::resolve(&name)?;
    if let Some(f) = formulation {
        sc.model.formulation = f;
    }
    if let Some(dt) = dt {
        sc.sim.integration.dt = dt;
    }
    if let Some(i) = integrator {
        sc.sim.integration.integrator = i;
    }
    if let Some(d) = duration {
        if !(d.is_finite() && d >= 0.0) {
            bail!(
                "--duration {}: expected a duration ≥ 0 in s",
                srcbot::text::num(d)
            );
        }
        sc.sim.duration = d;
    }
    if every == 0 {
        bail!("--every 0: expected a whole number ≥ 1");
    }
    // A step count too large for the options is the options' fault: name
    // them, not the file's keys.
    if (duration.is_some() || dt.is_some())
        && sc.sim.integration.dt > 0.0
        && sc.sim.duration / sc.sim.integration.dt > sim::run::MAX_STEPS as f64
    {
        let flag = match (duration, dt) {
            (Some(d), None) => format!("--duration {}", srcbot::text::num(d)),
            (None, Some(s)) => format!("--dt {}", srcbot::text::num(s)),
            (d, s) => format!(
                "--duration {} with --dt {}",
                srcbot::text::num(d.unwrap_or(sc.sim.duration)),
                srcbot::text::num(s.unwrap_or(sc.sim.integration.dt))
            ),
        };
        bail!(
            "{flag}: at dt = {} s for {} s, dt and duration give {} steps: expected at most {} (a larger --dt or a shorter --duration)",
            srcbot::text::num(sc.sim.integration.dt),
            srcbot::text::num(sc.sim.duration),
            srcbot::text::num(sc.sim.duration / sc.sim.integration.dt),
            srcbot::text::num(sim::run::MAX_STEPS as f64)
        );
    }
    let model = sc.model().with_context(|| name.clone())?;
    // The input file (when the scenario is one) is never an output.
    let input = std::path::Path::new(&name);
    let inputs: Vec<&std::path::Path> = if sim::scenario::builtin(&name).is_none() {
        vec![input]
    } else {
        Vec::new()
    };
    if let Some(rrd) = &record.rrd {
        srcbot::files::check_not_input(rrd, &inputs)?;
        if let Some(o) = &out {
            srcbot::files::check_not_input(rrd, &[o.as_path()])?;
        }
    }
    let mut csv = match &out {
        Some(p) => {
            let f = srcbot::files::AtomicFile::create(p, &inputs)?;
            let sink = sim::run::CsvSink::new(f, model.guiders(), model.cable_count())
                .with_context(|| format!("writing {}", p.display()))?;
            Some(sink)
        }
        None => None,
    };
    let rec = record.recorder()?;
    let mut logger = rec
        .map(|r| srcbot::rr::LoggerThread::spawn(r, model.clone()))
        .transpose()?;
    let dt = model.integration().dt;
    let steps = sim::run::checked_step_count(sc.sim.duration, dt, "duration")
        .with_context(|| name.clone())?;
    // Observe often enough for both outputs; the CSV keeps every `every`-th step.
    let sample = match &logger {
        Some(_) => record.sample_every(out.as_ref().map(|_| every), dt),
        None => every,
    };
    let start = std::time::Instant::now();
    let (mut log_failed, mut write_err) = (false, None);
    let res = sim::run::run_streaming(&model, &sc, sample, |state, obs| {
        if let Some(lg) = logger.as_mut()
            && !log_failed
            && lg.is_due(obs.t)
        {
            let rtf = (state.step > 0).then(|| state.t / start.elapsed().as_secs_f64());
            let inputs = sc.inputs_at(state.t);
            log_failed = lg.offer(obs, &inputs, state.step, rtf).is_err();
        }
        if let Some(f) = csv.as_mut()
            && write_err.is_none()
            && (state.step % every == 0 || state.step == steps)
            && let Err(e) = f.row(obs)
        {
            write_err = Some(e);
        }
    })
    .with_context(|| format!("simulating {name}"))?;
    // A failed CSV fails the run before the recording is finished: the
    // unfinished recording is removed and an older file of its name kept.
    if let (Some(e), Some(p)) = (write_err, &out) {
        drop(logger);
        return Err(anyhow::anyhow!("cannot write {}: {e}", p.display()));
    }
    if let Some(lg) = logger {
        lg.finish().context("logging to rerun")?;
    }
    if let (Some(f), Some(p)) = (csv, &out) {
        f.into_inner()
            .with_context(|| format!("writing {}", p.display()))?
            .commit()?;
    }
    let tip = res.last.tip_in_world();
    let wall = res.wall.as_secs_f64();
    srcbot::outln!(
        "{name}: {} formulation, {} at dt = {} s, {:.3} s simulated in {} steps; tip at ({:.2}, {:.2}, {:.2}) mm; {}wall time {:.3} s, real-time factor {:.1}",
        model.formulation().name(),
        model.integration().integrator.name(),
        model.integration().dt,
        res.final_state.t,
        res.steps,
        tip.x * 1e3,
        tip.y * 1e3,
        tip.z * 1e3,
        out.as_ref()
            .map(|p| format!("wrote {}; ", p.display()))
            .unwrap_or_default(),
        wall,
        res.final_state.t / wall.max(1e-12),
    )?;
    Ok(())
}
