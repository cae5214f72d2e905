//! The `srcbot` subcommands: their clap definitions and their handlers, one
//! file per command group. `main.rs` parses [`Cli`] and hands it to [`run`];
//! everything here returns `anyhow` errors, which `main.rs` prints.
//!
//! - `simulate.rs`: `simulate` (and the `--formulation` / `--integrator` values).
//! - `statics.rs`: `statics`.
//! - `check.rs`: `check` and `scenarios`.
//! - `snapshot.rs`: `snapshot`.
//! - `hw.rs`: `hw probe`, `hw stop`.
//!
//! `app` takes [`srcbot::app::AppOptions`], `rrd` the library's
//! [`srcbot::rr::cli::RrdCommand`], and `discrepancy`, `synth` and
//! `identify-stiffness` the argument structs and handlers of
//! [`srcbot::discrepancy::cli`].

mod check;
mod hw;
mod simulate;
mod snapshot;
mod statics;

use anyhow::Result;
use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "srcbot",
    version,
    about = "Simulator for the switchable rigid-continuum robot (SRC-Bot)"
)]
pub struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// The desktop app (the default with no subcommand): drive the robot with
    /// force sliders and mouse drags, plot its state, record and replay.
    App(Box<srcbot::app::AppOptions>),
    /// Simulate a built-in scenario or a scenario file and write a trajectory CSV.
    Simulate(simulate::SimulateArgs),
    /// Read rerun recordings (.rrd).
    Rrd {
        #[command(subcommand)]
        command: srcbot::rr::cli::RrdCommand,
    },
    /// List the built-in scenarios.
    Scenarios,
    /// Simulate to a time and render the robot offscreen to a PNG.
    Snapshot(snapshot::SnapshotArgs),
    /// Hardware mode: the RMD-X8 motors on the CAN bus.
    Hw {
        #[command(subcommand)]
        command: hw::HwCommand,
    },
    /// Find where a measured run and the simulation disagree, name the missing
    /// effect, add it to the model, and report (docs/discrepancy.md).
    Discrepancy(srcbot::discrepancy::cli::DiscrepancyArgs),
    /// Measured-like data from a truth model with hidden effects.
    Synth(srcbot::discrepancy::cli::SynthArgs),
    /// The paper's §6.2 stiffness identification (eq 38) from one unit's data.
    IdentifyStiffness(srcbot::discrepancy::cli::StiffnessArgs),
    /// Static equilibrium of a robot or scenario file: the tip position and
    /// orientation under the file's first inputs, or under the given cable
    /// tensions and tip loads (docs/robots.md).
    Statics(statics::StaticsArgs),
    /// Validate a scenario file (or built-in) and print what it would run.
    Check(check::CheckArgs),
}

/// Runs the parsed command line; with no subcommand, the app with its defaults.
pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        None => app(&srcbot::app::AppOptions::default()),
        Some(Command::App(opts)) => app(&opts),
        Some(Command::Simulate(a)) => simulate::simulate(a),
        Some(Command::Statics(a)) => statics::statics(a),
        Some(Command::Rrd { command }) => Ok(command.run(&mut std::io::stdout().lock())?),
        Some(Command::Scenarios) => check::scenarios(),
        Some(Command::Snapshot(a)) => snapshot::snapshot(a),
        Some(Command::Hw { command }) => hw::hw(command),
        Some(Command::Discrepancy(a)) => srcbot::discrepancy::cli::discrepancy(a),
        Some(Command::Synth(a)) => srcbot::discrepancy::cli::synth_cmd(a),
        Some(Command::IdentifyStiffness(a)) => srcbot::discrepancy::cli::identify_stiffness(a),
        Some(Command::Check(a)) => check::check(a),
    }
}

fn app(opts: &srcbot::app::AppOptions) -> Result<()> {
    srcbot::app::run(opts)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn the_command_line_definition_is_consistent() {
        Cli::command().debug_assert();
    }

    /// `srcbot` alone runs the app with `AppOptions::default()`; it must be
    /// what `srcbot app` parses to, flag for flag.
    #[test]
    fn the_app_defaults_are_what_clap_parses_from_no_arguments() {
        let cli = Cli::try_parse_from(["srcbot", "app"]).expect("`srcbot app` parses");
        let Some(Command::App(parsed)) = cli.command else {
            panic!("`srcbot app` is not the app command");
        };
        assert_eq!(*parsed, srcbot::app::AppOptions::default());
        assert!(
            Cli::try_parse_from(["srcbot"])
                .expect("`srcbot` parses")
                .command
                .is_none()
        );
    }

    /// A flag of the app is parsed into its field (not lost in a copy).
    #[test]
    fn app_flags_reach_the_options() {
        let cli = Cli::try_parse_from([
            "srcbot",
            "app",
            "fig6b",
            "--size",
            "640x480",
            "--max-force",
            "12.5",
            "--plant",
            "p.toml",
            "--plant-tracker",
            "t.csv",
            "--rrd",
            "r.rrd",
        ])
        .expect("parses");
        let Some(Command::App(o)) = cli.command else {
            panic!("not the app command");
        };
        assert_eq!(o.scenario, "fig6b");
        assert_eq!(o.size, [640, 480]);
        assert_eq!(o.max_force, 12.5);
        assert_eq!(
            o.plant_tracker.as_deref(),
            Some(std::path::Path::new("t.csv"))
        );
        assert_eq!(o.record.rrd.as_deref(), Some(std::path::Path::new("r.rrd")));
    }
}
