//! The `srcbot` command line: the binary's edge, where errors become messages.

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use srcbot::sim::{self, Formulation, IntegratorKind, Scenario};
use std::io::Write;
use std::path::PathBuf;

#[derive(Parser)]
#[command(
    name = "srcbot",
    version,
    about = "Simulator for the switchable rigid-continuum robot (SRC-Bot)"
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Simulate a built-in scenario or a scenario file and write a trajectory CSV.
    Simulate {
        /// Built-in scenario name (see `srcbot scenarios`) or a TOML file.
        #[arg(default_value = "default")]
        scenario: String,
        /// Output CSV (default: no file, summary only).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Override the formulation: multibody | paper.
        #[arg(long, value_parser = parse_formulation)]
        formulation: Option<Formulation>,
        /// Override the step, s.
        #[arg(long)]
        dt: Option<f64>,
        /// Override the integrator: ros2 | ros2x | rk4 | dopri5.
        #[arg(long, value_parser = parse_integrator)]
        integrator: Option<IntegratorKind>,
        /// Override the duration, s.
        #[arg(long)]
        duration: Option<f64>,
        /// Write every k-th step to the CSV (default 1: every step).
        #[arg(long, default_value_t = 1)]
        every: u64,
    },
    /// List the built-in scenarios.
    Scenarios,
    /// Validate a scenario file (or built-in) and print what it would run.
    Check {
        /// Scenario file or built-in name.
        file: String,
        /// Print the whole scenario as TOML.
        #[arg(long)]
        print: bool,
    },
}

fn parse_formulation(s: &str) -> Result<Formulation, String> {
    match s {
        "multibody" => Ok(Formulation::Multibody),
        "paper" => Ok(Formulation::Paper),
        _ => Err(format!("`{s}`: expected `multibody` or `paper`")),
    }
}

fn parse_integrator(s: &str) -> Result<IntegratorKind, String> {
    match s {
        "ros2" => Ok(IntegratorKind::Ros2),
        "ros2x" => Ok(IntegratorKind::Ros2x),
        "rk4" => Ok(IntegratorKind::Rk4),
        "dopri5" => Ok(IntegratorKind::Dopri5),
        _ => Err(format!(
            "`{s}`: expected `ros2`, `ros2x`, `rk4` or `dopri5`"
        )),
    }
}

fn main() {
    let cli = Cli::parse();
    if let Err(e) = run(cli) {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        None => simulate("default".into(), None, None, None, None, None, 1),
        Some(Command::Simulate {
            scenario,
            out,
            formulation,
            dt,
            integrator,
            duration,
            every,
        }) => simulate(scenario, out, formulation, dt, integrator, duration, every),
        Some(Command::Scenarios) => {
            for name in sim::scenario::builtin_names() {
                let s = sim::scenario::builtin(name).context("built-in scenario")?;
                println!("{name:<18} {:>5.1} s  {}", s.sim.duration, s.description);
            }
            Ok(())
        }
        Some(Command::Check { file, print }) => {
            let s = Scenario::resolve(&file)?;
            let model = s
                .model()
                .with_context(|| format!("{file}: invalid parameters"))?;
            println!("{file}: ok");
            println!(
                "  robot: {} guiders, L0 = {} m, D_c = {} m, m = {} kg, friction η = {}",
                s.robot.guiders,
                s.robot.segment_length,
                s.robot.cable_circle_diameter,
                s.robot.guider_mass,
                s.robot.friction
            );
            println!(
                "  model: {}, integrator {} at dt = {} s, {} s, start: {:?}",
                model.formulation().name(),
                s.sim.integrator.name(),
                s.sim.dt,
                s.sim.duration,
                s.sim.initial
            );
            for a in &s.actuation {
                println!("  t = {:>7.3} s  motor forces {:?} N", a.t, a.forces);
            }
            for e in &s.external {
                println!(
                    "  t = {:>7.3} .. {:.3} s  force {:?} N on guider {}",
                    e.t_start, e.t_end, e.force, e.guider
                );
            }
            for l in &s.lock {
                println!(
                    "  t = {:>7.3} s  {}",
                    l.t,
                    if l.locked { "lock" } else { "unlock" }
                );
            }
            if print {
                println!("{}", s.to_toml());
            }
            Ok(())
        }
    }
}

fn simulate(
    name: String,
    out: Option<PathBuf>,
    formulation: Option<Formulation>,
    dt: Option<f64>,
    integrator: Option<IntegratorKind>,
    duration: Option<f64>,
    every: u64,
) -> Result<()> {
    let mut sc = Scenario::resolve(&name)?;
    if let Some(f) = formulation {
        sc.model.formulation = f;
    }
    if let Some(dt) = dt {
        sc.sim.dt = dt;
    }
    if let Some(i) = integrator {
        sc.sim.integrator = i;
    }
    if let Some(d) = duration {
        if !(d.is_finite() && d >= 0.0) {
            bail!("--duration {d}: expected a duration ≥ 0 in s");
        }
        sc.sim.duration = d;
    }
    if every == 0 {
        bail!("--every 0: expected a whole number ≥ 1");
    }
    let model = sc
        .model()
        .with_context(|| format!("{name}: invalid parameters"))?;
    let res = sim::run::run(&model, &sc, every).with_context(|| format!("simulating {name}"))?;
    if let Some(path) = &out {
        let f = std::fs::File::create(path)
            .with_context(|| format!("cannot create {}", path.display()))?;
        let mut w = std::io::BufWriter::new(f);
        sim::run::write_csv(&mut w, model.guiders(), &res.observations)
            .and_then(|_| w.flush())
            .with_context(|| format!("writing {}", path.display()))?;
    }
    let last = res.observations.last().context("no observation")?;
    let tip = last.tip_in_world();
    let wall = res.wall.as_secs_f64();
    println!(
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
    );
    Ok(())
}
