//! The `srcbot` command line: the binary's edge, where errors become messages.

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand, ValueEnum};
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
    /// The desktop app (the default with no subcommand): drive the robot with
    /// force sliders and mouse drags, plot its state, record and replay.
    App(Box<AppArgs>),
    /// Simulate a built-in scenario or a scenario file and write a trajectory CSV.
    Simulate {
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
    },
    /// Read rerun recordings (.rrd).
    Rrd {
        #[command(subcommand)]
        command: srcbot::rr::cli::RrdCommand,
    },
    /// List the built-in scenarios.
    Scenarios,
    /// Simulate to a time and render the robot offscreen to a PNG.
    Snapshot {
        /// Built-in scenario name or a TOML file.
        scenario: String,
        /// Simulated time of the image, s.
        #[arg(long, default_value_t = 0.0)]
        time: f64,
        /// Output PNG.
        #[arg(long)]
        out: PathBuf,
        /// Image size WIDTHxHEIGHT in pixels (default 800x600).
        #[arg(long, value_parser = srcbot::viz::parse_size)]
        size: Option<(u32, u32)>,
        /// Camera yaw,pitch,distance (degrees, degrees, metres).
        #[arg(long, value_parser = srcbot::viz::parse_camera, allow_hyphen_values = true)]
        camera: Option<srcbot::viz::CameraArg>,
    },
    /// Hardware mode: the RMD-X8 motors on the CAN bus.
    Hw {
        #[command(subcommand)]
        command: HwCommand,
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
    Statics {
        /// Robot or scenario file (TOML), or a built-in scenario name.
        file: String,
        /// Cable tensions T1,T2,.. in N, in the file's cable order (default:
        /// the file's inputs at t = 0).
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        tensions: Option<Vec<f64>>,
        /// Force on the top guider FX,FY,FZ, N, world frame (replaces the
        /// file's external loads when given with --tensions or alone).
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        tip_force: Option<Vec<f64>>,
        /// Moment on the top guider MX,MY,MZ, N·m, world frame.
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        tip_moment: Option<Vec<f64>>,
        /// Write every guider's pose (CSV: guider, x, y, z in m, then the
        /// rotation matrix row by row).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Validate a scenario file (or built-in) and print what it would run.
    Check {
        /// Scenario file or built-in name.
        file: String,
        /// Print the whole scenario as TOML.
        #[arg(long)]
        print: bool,
    },
}

#[derive(clap::Args, Default)]
struct AppArgs {
    /// Built-in scenario name or a TOML file; its schedules play as a preset.
    #[arg(default_value = "default")]
    scenario: String,
    /// Run without a window (the UI runs on an offscreen context; for scripts and tests).
    #[arg(long)]
    headless: bool,
    /// Scripted actions (TOML: drags, forces, locks, screenshots, quit at sim times).
    #[arg(long)]
    script: Option<PathBuf>,
    /// Quit when sim time reaches this, s.
    #[arg(long)]
    exit_after: Option<f64>,
    /// On exit, write the plotted samples (t, tip xyz, tensions, energy) as CSV.
    #[arg(long)]
    trajectory_out: Option<PathBuf>,
    /// On exit, save the recorded session (every input, by step) as TOML.
    #[arg(long)]
    session_out: Option<PathBuf>,
    /// Replay a recorded session file.
    #[arg(long)]
    replay: Option<PathBuf>,
    /// Start paused.
    #[arg(long)]
    paused: bool,
    /// Speed, sim s per wall s (0.1 .. 10; 0 = as fast as possible).
    #[arg(long)]
    speed: Option<f64>,
    /// Window size WIDTHxHEIGHT in pixels.
    #[arg(long, value_parser = srcbot::viz::parse_size, default_value = "1400x900")]
    size: (u32, u32),
    /// Upper end of the force sliders, N.
    #[arg(long, default_value_t = 30.0)]
    max_force: f64,
    /// Hardware config file for the hardware panel (default: built-in values).
    #[arg(long)]
    hardware_config: Option<PathBuf>,
    /// Rerun logging from the start (the app's Rerun panel starts and stops it too).
    #[command(flatten)]
    record: srcbot::rr::cli::RecordArgs,
    /// A measured run (the CSV `srcbot discrepancy` reads) to play with the
    /// sim: a ghost of the measured guiders and the residual plot.
    #[arg(long)]
    measured: Option<PathBuf>,
    /// A report folder of `srcbot discrepancy --out`: its scenario and
    /// measured run, with a switch between the nominal and augmented model.
    #[arg(long)]
    report: Option<PathBuf>,
    /// Connect the hardware panel at start: can0 | emulator | emulator:v3_5 |
    /// emulator:plant=FILE. With --headless: connect, arm, mirror the sliders.
    #[arg(long)]
    hardware: Option<String>,
    /// A robot file (scenario TOML, may carry hidden [effects]) behind the
    /// emulated motors; needs --hardware emulator.
    #[arg(long)]
    plant: Option<PathBuf>,
    /// A position stream to attach: a CSV file that grows, or udp://HOST:PORT.
    #[arg(long)]
    tracker: Option<String>,
    /// With --plant: the emulated robot's camera writes its top guider's
    /// position (0.3 mm noise, every 10 ms) to this file; read it with --tracker.
    #[arg(long, requires = "plant")]
    plant_tracker: Option<PathBuf>,
    /// At exit, write the hardware session's measured run (scenario.toml,
    /// measured.csv, telemetry.csv) to this folder.
    #[arg(long)]
    export_measured: Option<PathBuf>,
}

#[derive(Subcommand)]
enum HwCommand {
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

fn run_app(a: AppArgs) -> Result<()> {
    let opts = srcbot::app::AppOptions {
        scenario: a.scenario,
        headless: a.headless,
        script: a.script,
        exit_after: a.exit_after,
        trajectory_out: a.trajectory_out,
        session_out: a.session_out,
        replay: a.replay,
        paused: a.paused,
        speed: a.speed,
        size: [a.size.0, a.size.1],
        max_force: a.max_force,
        hardware_config: a.hardware_config,
        record: a.record,
        measured: a.measured,
        report: a.report,
        hardware: a.hardware,
        plant: a.plant,
        tracker: a.tracker,
        plant_tracker: a.plant_tracker,
        export_measured: a.export_measured,
    };
    srcbot::app::run(&opts)?;
    Ok(())
}

/// A 3-vector option, or an error naming the flag.
fn vec3_arg(name: &str, v: Option<Vec<f64>>) -> Result<Option<[f64; 3]>> {
    match v {
        None => Ok(None),
        Some(v) => {
            let a: [f64; 3] = v.as_slice().try_into().map_err(|_| {
                anyhow::anyhow!("--{name}: {} values: expected three, X,Y,Z", v.len())
            })?;
            if a.iter().any(|x| !x.is_finite()) {
                bail!("--{name}: expected finite numbers");
            }
            Ok(Some(a))
        }
    }
}

fn statics(
    file: String,
    tensions: Option<Vec<f64>>,
    tip_force: Option<Vec<f64>>,
    tip_moment: Option<Vec<f64>>,
    out: Option<PathBuf>,
) -> Result<()> {
    let sc = sim::Scenario::resolve(&file)?;
    let model = sc.model().with_context(|| file.clone())?;
    let force = vec3_arg("tip-force", tip_force)?;
    let moment = vec3_arg("tip-moment", tip_moment)?;
    let mut inputs = sc.inputs_at(0.0);
    let nc = model.cable_count();
    if let Some(t) = tensions {
        if t.len() > nc {
            bail!(
                "--tensions: {} values but {file} has {nc} cables: expected at most {nc}, in the file's cable order",
                t.len()
            );
        }
        if let Some(x) = t.iter().find(|x| !(x.is_finite() && **x >= 0.0)) {
            bail!(
                "--tensions: {}: expected tensions ≥ 0 N (cables only pull)",
                srcbot::text::num(*x)
            );
        }
        inputs.motor_forces = t;
    }
    let n = model.guiders();
    if force.is_some() || moment.is_some() {
        inputs.external.clear();
        inputs.moments.clear();
    }
    if let Some(f) = force {
        inputs.external.push(sim::ExternalForce {
            guider: n,
            force: f,
        });
    }
    if let Some(m) = moment {
        inputs.moments.push(sim::ExternalMoment {
            guider: n,
            moment: m,
        });
    }
    let state = model.equilibrium(&inputs).with_context(|| file.clone())?;
    let mut ws = model.workspace();
    let obs = model.observe(&state, &inputs, &mut ws)?;
    let tip = obs.tip_in_world() * 1e3;
    srcbot::outln!("tip: {:.3} {:.3} {:.3} mm", tip.x, tip.y, tip.z)?;
    if let Some(top) = obs.world_from_guider.last() {
        let r = top.rotation;
        let z = r.column(2);
        srcbot::outln!("tip axis: {:.6} {:.6} {:.6}", z.x, z.y, z.z)?;
        let rv = nalgebra::Rotation3::from_matrix_unchecked(r).scaled_axis();
        srcbot::outln!(
            "tip rotation vector: {:.6} {:.6} {:.6} rad ({:.3}°)",
            rv.x,
            rv.y,
            rv.z,
            rv.norm().to_degrees()
        )?;
    }
    if let Some(p) = out {
        let inputs_paths: Vec<&std::path::Path> = if sim::scenario::builtin(&file).is_none() {
            vec![std::path::Path::new(&file)]
        } else {
            Vec::new()
        };
        let mut f = srcbot::files::AtomicFile::create(&p, &inputs_paths)?;
        sim::run::write_pose_csv(&mut f, &obs)
            .with_context(|| format!("writing {}", p.display()))?;
        f.commit()
            .with_context(|| format!("writing {}", p.display()))?;
        srcbot::outln!("wrote {}", p.display())?;
    }
    Ok(())
}

fn main() {
    let cli = Cli::parse();
    if let Err(e) = run(cli) {
        // A closed stderr must not turn the error into a panic either.
        let _ = writeln!(std::io::stderr(), "error: {e:#}");
        std::process::exit(1);
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        None => run_app(AppArgs {
            scenario: "default".into(),
            size: (1400, 900),
            max_force: 30.0,
            ..AppArgs::default()
        }),
        Some(Command::App(args)) => run_app(*args),
        Some(Command::Simulate {
            scenario,
            out,
            formulation,
            dt,
            integrator,
            duration,
            every,
            record,
        }) => simulate(
            scenario,
            out,
            formulation.map(Formulation::from),
            dt,
            integrator.map(IntegratorKind::from),
            duration,
            every,
            record,
        ),
        Some(Command::Statics {
            file,
            tensions,
            tip_force,
            tip_moment,
            out,
        }) => statics(file, tensions, tip_force, tip_moment, out),
        Some(Command::Rrd { command }) => Ok(command.run(&mut std::io::stdout().lock())?),
        Some(Command::Scenarios) => {
            for name in sim::scenario::builtin_names() {
                let s = sim::scenario::builtin(name).context("built-in scenario")?;
                srcbot::outln!("{name:<18} {:>5.1} s  {}", s.sim.duration, s.description)?;
            }
            Ok(())
        }
        Some(Command::Snapshot {
            scenario,
            time,
            out,
            size,
            camera,
        }) => {
            let r = srcbot::viz::snapshot(&scenario, time, &out, size, camera)?;
            if let Some(end) = r.past_end {
                eprintln!(
                    "note: t = {} s is after the scenario's end ({} s): its last inputs were held from there",
                    srcbot::text::num(time),
                    srcbot::text::num(end)
                );
            }
            srcbot::outln!(
                "{}: t = {} s, {}x{} px, wrote {} (adapter: {})",
                r.scenario,
                r.time,
                r.size.0,
                r.size.1,
                r.out.display(),
                r.adapter
            )?;
            Ok(())
        }
        Some(Command::Hw { command }) => match command {
            HwCommand::Probe {
                can,
                emulator,
                plant,
            } => {
                let spec = transport_spec(can, emulator)?;
                let spec = srcbot::app::hardware_spec(&spec, plant.as_deref())
                    .map_err(anyhow::Error::msg)?;
                let mut t = srcbot::hw::cli::open_transport_with(
                    &spec,
                    &srcbot::hw::cli::EMULATOR_DEFAULT_IDS,
                    &srcbot::loopback::load_plant,
                )
                .with_context(|| format!("opening {spec}"))?;
                let motors = srcbot::hw::cli::probe(t.as_mut(), None)
                    .with_context(|| format!("probing {spec}"))?;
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
            HwCommand::Stop {
                can,
                emulator,
                config,
            } => {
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
        },
        Some(Command::Discrepancy(a)) => srcbot::discrepancy::cli::discrepancy(a),
        Some(Command::Synth(a)) => srcbot::discrepancy::cli::synth_cmd(a),
        Some(Command::IdentifyStiffness(a)) => srcbot::discrepancy::cli::identify_stiffness(a),
        Some(Command::Check { file, print }) => {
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
    }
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

#[allow(clippy::too_many_arguments)]
fn simulate(
    name: String,
    out: Option<PathBuf>,
    formulation: Option<Formulation>,
    dt: Option<f64>,
    integrator: Option<IntegratorKind>,
    duration: Option<f64>,
    every: u64,
    record: srcbot::rr::cli::RecordArgs,
) -> Result<()> {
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
