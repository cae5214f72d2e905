//! `srcbot hw`: the motors on the CAN bus (or the emulator), probed or
//! stopped from the command line.

use anyhow::{Context, Result, bail};
use clap::Subcommand;
use std::io::Write;
use std::path::PathBuf;

#[derive(Subcommand)]
pub enum HwCommand {
    /// List the motors that answer and their protocol (reads only; nothing moves).
    Probe {
        /// SocketCAN interface, e.g. can0.
        #[arg(long, conflicts_with = "emulator")]
        can: Option<String>,
        /// Probe the in-process motor emulator instead of a bus.
        #[arg(long)]
        emulator: bool,
        /// A robot file behind the emulated motors (with --emulator).
        #[arg(long, requires = "emulator")]
        plant: Option<PathBuf>,
    },
    /// Send motor off (0x80) to every ID 1..=32 at once: the command-line
    /// emergency stop. Without --can or --emulator it uses can0.
    Stop {
        /// SocketCAN interface (default can0).
        #[arg(long, conflicts_with = "emulator")]
        can: Option<String>,
        /// Stop the in-process emulator's motors instead.
        #[arg(long)]
        emulator: bool,
        /// Hardware config file whose motors to name in the report. Read only
        /// after the stop was sent, which always goes to IDs 1..=32.
        #[arg(long)]
        config: Option<PathBuf>,
    },
}

fn transport_spec(can: Option<String>, emulator: bool) -> Result<String> {
    match (can, emulator) {
        (Some(c), false) => Ok(c),
        (None, true) => Ok("emulator".into()),
        _ => bail!("name a bus with --can <interface> (e.g. can0) or use --emulator"),
    }
}

/// Runs an `hw` subcommand.
pub fn hw(command: HwCommand) -> Result<()> {
    match command {
        HwCommand::Probe {
            can,
            emulator,
            plant,
        } => probe(can, emulator, plant),
        HwCommand::Stop {
            can,
            emulator,
            config,
        } => stop(can, emulator, config),
    }
}

/// Lists the motors that answer on the interface.
fn probe(can: Option<String>, emulator: bool, plant: Option<PathBuf>) -> Result<()> {
    let spec = transport_spec(can, emulator)?;
    let spec = srcbot::app::hardware_spec(&spec, plant.as_deref())?;
    let mut t = srcbot::hw::cli::open_transport_with(
        &spec,
        &srcbot::hw::cli::EMULATOR_DEFAULT_IDS,
        &srcbot::loopback::load_plant,
    )
    .with_context(|| format!("opening {spec}"))?;
    let motors =
        srcbot::hw::cli::probe(t.as_mut(), None).with_context(|| format!("probing {spec}"))?;
    if motors.is_empty() {
        srcbot::outln!("{spec}: no motor answered")?;
    }
    for m in motors {
        let temp = m
            .feedback
            .as_ref()
            .map(|f| format!(", {} °C", f.temperature_c))
            .unwrap_or_default();
        srcbot::outln!(
            "motor {:>2}: protocol {}, reply ID 0x{:03X}{temp}",
            m.id,
            m.protocol,
            m.reply_id
        )?;
    }
    Ok(())
}

/// Sends motor off to every ID, then reports what was stopped.
fn stop(can: Option<String>, emulator: bool, config: Option<PathBuf>) -> Result<()> {
    let default_iface = can.is_none() && !emulator;
    let spec = if default_iface {
        srcbot::hw::cli::DEFAULT_STOP_INTERFACE.to_owned()
    } else {
        transport_spec(can, emulator)?
    };
    let mut t = srcbot::hw::cli::open_transport(&spec).with_context(|| {
        if default_iface {
            format!("opening {spec} (the default; name another with --can, or use --emulator)")
        } else {
            format!("opening {spec}")
        }
    })?;
    // The frames go out before anything is read or printed: a
    // config that blocks or a closed stdout cannot delay them,
    // and once they are sent only a failed send changes the
    // exit status.
    let done = srcbot::hw::cli::emergency_stop(t.as_mut(), config.as_deref());
    let plan = &done.plan;
    done.sent
        .with_context(|| format!("stopping motors on {spec}"))?;
    let mut err = std::io::stderr().lock();
    if let Some(e) = &plan.config_error {
        let _ = writeln!(
            err,
            "warning: {e}\nwarning: the hardware config cannot be used, which changes nothing: motor off went to {}",
            plan.describe()
        );
    }
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "{spec}: sent motor off (0x80) to {}", plan.describe());
    if let (Some(ids), Some(c)) = (&plan.config_ids, &config) {
        let _ = writeln!(out, "{}: its motors {ids:?} are among them", c.display());
    }
    let _ = out.flush();
    Ok(())
}
