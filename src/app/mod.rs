//! The desktop app: a winit + egui window on top of a sim thread.
//!
//! - [`driver`]: the deterministic core (model, state, commands, sessions).
//! - [`sim_thread`]: paces a driver to the wall clock in its own thread.
//! - [`ui`]: the controller: lays out the panels, carries out their intents.
//! - [`panels`]: one struct per panel, each returning what the user asked for.
//! - [`camera`]: orbit / pan / zoom, picking rays, the drag plane.
//! - [`teleop`]: the worker thread of task-space teleop (the inverse statics
//!   is [`crate::sim::inverse`]).
//! - [`hw_panel`]: the hardware panel over [`crate::hw`].
//! - [`measured`]: a measured run played with the sim, its ghost, the
//!   comparator (sim thread, `comparator.rs`) and panel.
//! - [`report_view`]: a discrepancy report opened in the app (nominal ↔
//!   augmented model).
//! - [`plots`]: the bottom panel's plots, legends outside the curves.
//! - [`timeline`]: cached states that make a jump in time cheap.
//! - [`script`]: scripted UI actions for unattended runs.
//! - [`window`]: winit, wgpu surface, scene texture, screenshots.

pub mod camera;
pub mod colors;
pub mod comparator;
pub mod driver;
pub mod hw_panel;
pub mod measured;
pub mod outputs;
pub mod panels;
pub mod plots;
pub mod report_view;
pub mod script;
pub mod sim_thread;
pub mod teleop;
pub mod timeline;
pub mod ui;
pub mod window;

use std::path::PathBuf;
use std::time::{Duration, Instant};

use sim_thread::{SimHandle, SimOptions, Speed};
use ui::{AppUi, UiOptions};

use crate::sim::Scenario;

/// Errors that end the app, each with what to do about it.
#[derive(Debug, thiserror::Error)]
pub enum AppError {
    #[error(
        "cannot open a window: {0}\n  (no display? set DISPLAY or WAYLAND_DISPLAY, run under `xvfb-run -a`, or use `srcbot app --headless`)"
    )]
    Display(String),
    #[error(
        "cannot draw: {0}\n  (no GPU driver? on Debian install the software Vulkan driver: apt-get install mesa-vulkan-drivers libvulkan1)"
    )]
    Gpu(String),
    #[error("{0}")]
    Input(String),
}

/// How an unattended run ends.
#[derive(Clone, Copy, Debug, Default)]
pub struct Finish {
    /// Quit once sim time reaches this, s.
    pub exit_after: Option<f64>,
}

impl Finish {
    pub fn due(&self, t: f64) -> bool {
        self.exit_after.is_some_and(|e| t >= e)
    }
}

/// Everything `srcbot app` takes: the subcommand's flags, parsed by clap.
///
/// The doc comment of each field is its `--help` text. The defaults are
/// clap's alone: [`AppOptions::default`] is what `srcbot app` with no
/// arguments parses to.
#[derive(clap::Args, Clone, Debug, PartialEq)]
pub struct AppOptions {
    /// Built-in scenario name or a TOML file; its schedules play as a preset.
    #[arg(default_value = "default")]
    pub scenario: String,
    /// Run without a window (the UI runs on an offscreen context; for scripts and tests).
    #[arg(long)]
    pub headless: bool,
    /// Scripted actions (TOML: drags, forces, locks, screenshots, quit at sim times).
    #[arg(long)]
    pub script: Option<PathBuf>,
    /// Quit when sim time reaches this, s.
    #[arg(long)]
    pub exit_after: Option<f64>,
    /// On exit, write the plotted samples (t, tip xyz, tensions, energy) as CSV.
    #[arg(long)]
    pub trajectory_out: Option<PathBuf>,
    /// On exit, save the recorded session (every input, by step) as TOML.
    #[arg(long)]
    pub session_out: Option<PathBuf>,
    /// Replay a recorded session file.
    #[arg(long)]
    pub replay: Option<PathBuf>,
    /// Start paused.
    #[arg(long)]
    pub paused: bool,
    /// Speed, sim s per wall s (0.1 .. 10; 0 = as fast as possible).
    // None: real time.
    #[arg(long)]
    pub speed: Option<f64>,
    /// Window size WIDTHxHEIGHT in pixels.
    // Physical pixels, [width, height].
    #[arg(long, value_parser = parse_window_size, default_value = "1400x900")]
    pub size: [u32; 2],
    /// Upper end of the force sliders, N.
    #[arg(long, default_value_t = 30.0)]
    pub max_force: f64,
    /// Hardware config file for the hardware panel (default: built-in values).
    #[arg(long)]
    pub hardware_config: Option<PathBuf>,
    /// Rerun logging from the start (the app's Rerun panel starts and stops it too).
    #[command(flatten)]
    pub record: crate::rr::cli::RecordArgs,
    /// A measured run (the CSV `srcbot discrepancy` reads) to play with the
    /// sim: a ghost of the measured guiders and the residual plot.
    #[arg(long)]
    pub measured: Option<PathBuf>,
    /// A report folder of `srcbot discrepancy --out`: its scenario and
    /// measured run, with a switch between the nominal and augmented model.
    // Its scenario replaces `scenario`.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Connect the hardware panel at start: can0 | emulator | emulator:v3_5 |
    /// emulator:plant=FILE. With --headless: connect, arm, mirror the sliders.
    #[arg(long)]
    pub hardware: Option<String>,
    /// A robot file (scenario TOML, may carry hidden [effects]) behind the
    /// emulated motors; needs --hardware emulator.
    #[arg(long)]
    pub plant: Option<PathBuf>,
    /// A position stream to attach: a CSV file that grows, or udp://HOST:PORT.
    #[arg(long)]
    pub tracker: Option<String>,
    /// With --plant: the emulated robot's camera writes its top guider's
    /// position (0.3 mm noise, every 10 ms) to this file; read it with --tracker.
    #[arg(long, requires = "plant")]
    pub plant_tracker: Option<PathBuf>,
    /// At exit, write the hardware session's measured run (scenario.toml,
    /// measured.csv, telemetry.csv) to this folder.
    #[arg(long)]
    pub export_measured: Option<PathBuf>,
}

impl Default for AppOptions {
    /// `srcbot app` with no arguments: clap's defaults, the only ones
    /// written down.
    fn default() -> Self {
        use clap::{Args, FromArgMatches};
        let matches = Self::augment_args(clap::Command::new("app"))
            .try_get_matches_from(["app"])
            .expect("`srcbot app` parses with no arguments");
        Self::from_arg_matches(&matches).expect("`srcbot app`'s defaults fill its options")
    }
}

/// `--size WIDTHxHEIGHT` as `[width, height]` ([`crate::viz::parse_size`]'s
/// rules and messages).
fn parse_window_size(s: &str) -> Result<[u32; 2], crate::viz::ViewArgError> {
    crate::viz::parse_size(s).map(|(w, h)| [w, h])
}

/// How long a scripted hardware session waits for the motors to answer and arm.
pub const HARDWARE_CONNECT_LIMIT: Duration = Duration::from_secs(5);

/// The interface spec of `--hardware` with `--plant` folded in.
pub fn hardware_spec(
    hardware: &str,
    plant: Option<&std::path::Path>,
) -> Result<String, HardwareSpecError> {
    let Some(p) = plant else {
        return Ok(hardware.to_owned());
    };
    let spec = crate::hw::cli::parse_spec(hardware).map_err(HardwareSpecError::Spec)?;
    match spec {
        crate::hw::cli::InterfaceSpec::Emulator { plant: Some(_), .. } => {
            Err(HardwareSpecError::TwoPlants {
                plant: p.to_path_buf(),
                hardware: hardware.to_owned(),
            })
        }
        crate::hw::cli::InterfaceSpec::Emulator { .. } => {
            Ok(format!("{}:plant={}", hardware.trim(), p.display()))
        }
        crate::hw::cli::InterfaceSpec::Can(_) => Err(HardwareSpecError::PlantOnCan {
            plant: p.to_path_buf(),
        }),
    }
}

/// Why `--hardware` and `--plant` do not make an interface spec
/// ([`hardware_spec`]).
#[derive(Debug, thiserror::Error)]
pub enum HardwareSpecError {
    /// `--hardware` is no interface spec.
    #[error("{0}")]
    Spec(crate::hw::transport::TransportError),
    /// `--plant` is given and `--hardware` names a plant too.
    #[error("--plant {} and a plant in --hardware {hardware}: give one", plant.display())]
    TwoPlants {
        /// The file of `--plant`.
        plant: std::path::PathBuf,
        /// `--hardware` as given.
        hardware: String,
    },
    /// `--plant` is given with a CAN interface.
    #[error(
        "--plant {}: a plant stands behind emulated motors only (use --hardware emulator)",
        plant.display()
    )]
    PlantOnCan {
        /// The file of `--plant`.
        plant: std::path::PathBuf,
    },
}

/// Sim time a headless hardware session on the sim's clock may run past the
/// UI's last tick, s: well inside the bridge's watchdog period, so its
/// setpoints never go stale in bridge time.
pub const SIM_CLOCK_FRAME_S: f64 = 0.01;

/// Connects the panel, waits for every motor, arms and mirrors the sliders.
fn start_hardware_session(ui: &mut AppUi, arm: bool) -> Result<(), AppError> {
    ui.hardware.connect();
    if let Some(e) = &ui.hardware.error {
        return Err(AppError::Input(e.clone()));
    }
    if !arm {
        return Ok(());
    }
    let sim_clock = ui.hardware.running_clock() == Some(hw_panel::HwClock::Sim);
    let start = Instant::now();
    let mut armed_asked = false;
    loop {
        if sim_clock {
            // The bridge's own cycles: connecting and arming take bridge
            // time, not wall time.
            ui.hardware.run_cycles(1);
        }
        ui.hardware.update(&ui.motors.forces);
        let s = ui.hardware.snapshot.clone();
        match s.as_ref().map(|s| s.state) {
            Some(crate::hw::BridgeState::Armed) => {
                ui.hardware.mirror = true;
                return Ok(());
            }
            Some(crate::hw::BridgeState::Connected)
                if !armed_asked
                    && s.as_ref()
                        .is_some_and(|s| s.motors.iter().all(|m| m.status.is_some())) =>
            {
                ui.hardware.arm();
                armed_asked = true;
            }
            _ => {}
        }
        if (if sim_clock {
            ui.hardware.bridge_time().unwrap_or_default()
        } else {
            start.elapsed()
        }) > HARDWARE_CONNECT_LIMIT
        {
            let why = s
                .and_then(|s| s.disarm_reason.or(s.fatal_error))
                .unwrap_or_else(|| "the motors did not answer".into());
            return Err(AppError::Input(format!(
                "hardware {}: not armed within {} s: {why}",
                ui.hardware.spec,
                HARDWARE_CONNECT_LIMIT.as_secs()
            )));
        }
        if !sim_clock {
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}

/// Runs the app until its window closes or its script ends.
pub fn run(opts: &AppOptions) -> Result<(), AppError> {
    let report = match &opts.report {
        Some(dir) => {
            Some(report_view::ReportView::load(dir).map_err(|e| AppError::Input(e.to_string()))?)
        }
        None => None,
    };
    let scenario = match &report {
        Some(r) => r.nominal.clone(),
        None => Scenario::resolve(&opts.scenario).map_err(|e| AppError::Input(e.to_string()))?,
    };
    // A robot the 3D view cannot draw is refused now, not at the first frame.
    crate::render::renderer::check_drawable(scenario.robot.guiders)
        .map_err(|e| AppError::Input(format!("{}: {e}", opts.scenario)))?;
    // A broken measured file is found now, with its line, not in the window.
    let measured = match &opts.measured {
        Some(p) => Some(std::sync::Arc::new(
            comparator::MeasuredRun::load(p, scenario.robot.guiders)
                .map_err(|e| AppError::Input(e.to_string()))?,
        )),
        None => None,
    };
    let script = match &opts.script {
        Some(p) => script::Script::load(p).map_err(|e| AppError::Input(e.to_string()))?,
        None => script::Script::default(),
    };
    script
        .check_cables(scenario.robot.cable_count())
        .map_err(|e| AppError::Input(e.to_string()))?;
    script
        .check_guiders(scenario.robot.guiders)
        .map_err(|e| AppError::Input(e.to_string()))?;
    // A broken hardware config is found now, not at the first Connect.
    if let Some(p) = &opts.hardware_config {
        crate::hw::config::HardwareConfig::load(p).map_err(|e| AppError::Input(e.to_string()))?;
    }
    let hardware = match (&opts.hardware, &opts.plant) {
        (Some(h), p) => {
            Some(hardware_spec(h, p.as_deref()).map_err(|e| AppError::Input(e.to_string()))?)
        }
        (None, Some(p)) => {
            return Err(AppError::Input(format!(
                "--plant {}: needs --hardware emulator",
                p.display()
            )));
        }
        (None, None) => None,
    };
    // Outputs that would replace an input (or each other) are refused
    // before anything runs.
    let plant = match hardware.as_deref().map(crate::hw::cli::parse_spec) {
        Some(Ok(crate::hw::cli::InterfaceSpec::Emulator { plant, .. })) => plant,
        _ => None,
    };
    outputs::check(opts, &script.screenshots(), plant.as_deref())
        .map_err(|e| AppError::Input(e.to_string()))?;
    if let (Some(t), None) = (&opts.tracker, &hardware) {
        return Err(AppError::Input(format!(
            "--tracker {t}: needs --hardware (the tracker's positions belong to a hardware session)"
        )));
    }
    if opts.export_measured.is_some() && hardware.is_none() {
        return Err(AppError::Input(
            "--export-measured: needs --hardware (a hardware session to export)".into(),
        ));
    }
    // A broken plant file is found now too.
    if let Some(h) = &hardware
        && let Ok(crate::hw::cli::InterfaceSpec::Emulator { plant: Some(p), .. }) =
            crate::hw::cli::parse_spec(h)
    {
        crate::loopback::SimPlant::load(&p).map_err(|e| AppError::Input(e.to_string()))?;
    }
    if let Some(f) = opts.speed
        && !(f == 0.0 || (f.is_finite() && (0.1..=10.0).contains(&f)))
    {
        return Err(AppError::Input(format!(
            "--speed {}: expected sim s per wall s, 0.1 to 10 (0 = as fast as possible)",
            crate::text::num(f)
        )));
    }
    if let Some(e) = opts.exit_after
        && !(e.is_finite() && e >= 0.0)
    {
        return Err(AppError::Input(format!(
            "--exit-after {}: expected a sim time ≥ 0 in s",
            crate::text::num(e)
        )));
    }
    if !(opts.max_force.is_finite() && opts.max_force > 0.0) {
        return Err(AppError::Input(format!(
            "--max-force {}: expected the sliders' upper end, a force > 0 in N",
            crate::text::num(opts.max_force)
        )));
    }
    let speed = match opts.speed {
        None => Speed::default(),
        Some(0.0) => Speed::AsFastAsPossible,
        Some(f) => Speed::Factor(f),
    };
    // A headless session against the emulator runs on the sim's clock: the
    // sim waits at t = 0 until the bridge is armed and the first tick has
    // tied the bridge's clock to it, then runs one frame at a time.
    let sim_clock_session = opts.headless
        && hardware
            .as_deref()
            .map(crate::hw::cli::parse_spec)
            .is_some_and(|s| matches!(s, Ok(crate::hw::cli::InterfaceSpec::Emulator { .. })));
    let sim = SimHandle::spawn(
        &scenario,
        SimOptions {
            paused: opts.paused,
            speed,
            hold: [
                script.next_time(),
                opts.exit_after,
                sim_clock_session.then_some(0.0),
            ]
            .into_iter()
            .flatten()
            .reduce(f64::min),
            ..SimOptions::default()
        },
    )
    .map_err(|e| AppError::Input(format!("{}: {e}", opts.scenario)))?;
    let mut hw_tap = None;
    if let Some(rec) = opts
        .record
        .recorder()
        .map_err(|e| AppError::Input(e.to_string()))?
    {
        let model = scenario
            .model()
            .map_err(|e| AppError::Input(e.to_string()))?;
        let logger = crate::rr::LoggerThread::spawn(rec, model)
            .map_err(|e| AppError::Input(e.to_string()))?;
        hw_tap = Some(logger.hardware_tap());
        sim.send(sim_thread::SimMessage::Record(Some(Box::new(logger))));
    }
    if let Some(p) = &opts.replay {
        let s = driver::Session::load(p).map_err(|e| AppError::Input(e.to_string()))?;
        script
            .check_guiders(s.scenario.robot.guiders)
            .map_err(|e| AppError::Input(e.to_string()))?;
        script
            .check_cables(s.scenario.robot.cable_count())
            .map_err(|e| AppError::Input(e.to_string()))?;
        sim.send(sim_thread::SimMessage::Replay {
            session: Box::new(s),
            step: 0,
            params: None,
        });
    }
    let mut ui = AppUi::new(
        sim,
        UiOptions {
            max_force: opts.max_force,
            hardware_config: opts.hardware_config.clone(),
        },
        &scenario.name,
    );
    ui.top_bar.speed = speed;
    if let Some(p) = &opts.record.rrd {
        ui.rerun.rrd_path = p.display().to_string();
    }
    if let Some(e) = opts.record.log_every {
        ui.rerun.log_every = e;
    }
    ui.paused = opts.paused;
    if let Some(r) = report {
        ui.open_report(r);
    }
    if let Some(run) = measured {
        // Playing from t = 0: the sim has just started (or restarted on the
        // report's scenario), so the comparator sees every step.
        let comparator = ui.measured.attach(run);
        ui.sim
            .send(sim_thread::SimMessage::Measured(Some(Box::new(comparator))));
        ui.sim.send(sim_thread::SimMessage::Seek(0.0));
    }
    ui.hardware.nominal = Some(scenario.clone());
    ui.hardware.rerun_tap = hw_tap;
    ui.hardware.plant_tracker = opts.plant_tracker.clone();
    if let Some(h) = hardware {
        // A headless session against the emulator runs on the sim's clock:
        // the same session, cycle for cycle, on every run.
        if opts.headless
            && matches!(
                crate::hw::cli::parse_spec(&h),
                Ok(crate::hw::cli::InterfaceSpec::Emulator { .. })
            )
        {
            ui.hardware.clock = hw_panel::HwClock::Sim;
        }
        ui.hardware.spec = h;
        start_hardware_session(&mut ui, opts.headless)?;
    }
    // After the connect, which (re)creates a plant's tracker file.
    if let Some(t) = &opts.tracker {
        ui.hardware
            .start_tracker(t)
            .map_err(|e| AppError::Input(e.to_string()))?;
    }
    let finish = Finish {
        exit_after: opts.exit_after,
    };
    let mut ui = if opts.headless {
        run_headless(ui, script, finish)?
    } else {
        window::run_window(ui, script, finish, opts.size)?
    };
    ui.poll();
    if let Some(p) = &opts.trajectory_out {
        write_trajectory(&ui, p).map_err(|e| AppError::Input(format!("{}: {e}", p.display())))?;
    }
    if let Some(p) = &opts.session_out {
        let s = ui
            .sim
            .take_session(Duration::from_secs(5))
            .ok_or_else(|| AppError::Input("the sim thread did not return its session".into()))?;
        let text = s.to_toml().map_err(|e| {
            AppError::Input(format!(
                "{}: cannot serialise the session: {e}",
                p.display()
            ))
        })?;
        crate::files::write_atomic(p, &[], |w| w.write_all(text.as_bytes()))
            .map_err(|e| AppError::Input(format!("--session-out: {e}")))?;
    }
    ui.hardware.update(&ui.motors.forces);
    ui.hardware.disconnect();
    if let Some(dir) = &opts.export_measured {
        let msg = ui
            .hardware
            .export_measured(dir)
            .map_err(|e| AppError::Input(format!("--export-measured {}: {e}", dir.display())))?;
        eprintln!("srcbot: {msg}");
    }
    ui.sim.shutdown();
    Ok(())
}

/// The UI without a window: egui runs on a plain context at ~60 Hz with no
/// input but the script's; the viewport is a placeholder.
fn run_headless(
    mut ui: AppUi,
    mut script: script::Script,
    finish: Finish,
) -> Result<AppUi, AppError> {
    let ctx = egui::Context::default();
    let start = Instant::now();
    loop {
        let frame_start = Instant::now();
        ui.poll();
        let t = ui.latest.as_ref().map_or(0.0, |p| p.observation.t);
        // The bridge's cycles up to now run under the sliders before this
        // tick's actions.
        ui.hardware.advance_to_sim_time(t);
        let tick = script.tick(t, &mut ui);
        if tick.quit || finish.due(t) {
            break;
        }
        // On the sim's clock the sim may not run more than one UI frame
        // (`SIM_CLOCK_FRAME_S` of sim time) past this tick: each tick
        // mirrors the sliders to the bridge, whose watchdog would otherwise
        // see setpoints go stale in bridge time however fast the sim runs.
        let frame_end = (ui.hardware.running_clock() == Some(hw_panel::HwClock::Sim))
            .then_some(t + SIM_CLOCK_FRAME_S);
        script.sync_hold(&ui, finish.exit_after, frame_end);
        if let Some(p) = ui.screenshot_request.take() {
            eprintln!(
                "srcbot: screenshot {} skipped: --headless has no window to capture (run under xvfb-run instead)",
                p.display()
            );
        }
        let raw = egui::RawInput {
            screen_rect: Some(egui::Rect::from_min_size(
                egui::Pos2::ZERO,
                egui::vec2(1280.0, 800.0),
            )),
            time: Some(start.elapsed().as_secs_f64()),
            ..Default::default()
        };
        // A whole UI frame on every tick: on the sim's clock a tick is also
        // the hardware panel's frame (the sliders mirrored to the bridge,
        // which feeds its watchdog), and a session replays bit for bit only
        // if each tick does the same work.
        let _ = ctx.run_ui(raw, |eui| ui.show(eui, None));
        if !ui.sim.is_running() {
            return Err(AppError::Input("the sim thread stopped".into()));
        }
        if let Some(e) = ui.latest.as_ref().and_then(|p| p.error.clone())
            && e.starts_with("the simulation stopped")
        {
            return Err(AppError::Input(e));
        }
        if ui.paused && ui.latest.as_ref().is_some_and(|p| p.paused) {
            // Without a window nothing can resume the sim: sim time, the
            // script's later actions and --exit-after would never come.
            eprintln!(
                "srcbot: paused without a window (--paused --headless): nothing can resume the sim, so the run ends at t = {} s",
                crate::text::num(t)
            );
            break;
        }
        // At ~60 Hz, as a window would; as fast as possible, only a short
        // pause for the sim thread's next state, so that scripted actions
        // cost no wall time beyond the sim's own work.
        let frame = if matches!(ui.top_bar.speed, Speed::AsFastAsPossible) {
            Duration::from_micros(200)
        } else {
            Duration::from_millis(16)
        };
        let el = frame_start.elapsed();
        if el < frame {
            std::thread::sleep(frame - el);
        }
    }
    Ok(ui)
}

/// Writes the plotted samples through a temporary file renamed into place,
/// so a failed write leaves no half-written CSV.
fn write_trajectory(ui: &AppUi, path: &std::path::Path) -> std::io::Result<()> {
    let file = crate::files::AtomicFile::create(path, &[]).map_err(std::io::Error::other)?;
    let mut w = crate::csvio::Writer::new(file);
    w.names(&[
        "t",
        "tip_x",
        "tip_y",
        "tip_z",
        "cable1_tension",
        "cable2_tension",
        "cable3_tension",
        "energy",
    ])?;
    for s in &ui.history {
        let row = [s.t]
            .into_iter()
            .chain(s.tip_in_world)
            .chain(s.tension)
            .chain([s.energy]);
        w.values(row.map(Some))?;
    }
    let file = w.into_inner()?;
    file.commit().map_err(std::io::Error::other)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The defaults as `srcbot app --help` states them.
    #[test]
    fn the_defaults_are_the_documented_ones() {
        let o = AppOptions::default();
        assert_eq!(o.scenario, "default");
        assert_eq!(o.size, [1400, 900]);
        assert_eq!(o.max_force, 30.0);
        assert!(!o.headless && !o.paused);
        assert_eq!(o.speed, None);
        assert_eq!(o.record, crate::rr::cli::RecordArgs::default());
        assert_eq!(o.hardware, None);
    }

    /// A bad `--size` is refused with clap's error naming the flag and the
    /// expected form.
    #[test]
    fn a_bad_size_names_the_flag() {
        use clap::Args;
        let e = AppOptions::augment_args(clap::Command::new("app"))
            .try_get_matches_from(["app", "--size", "14x"])
            .expect_err("14x is no size");
        let msg = e.to_string();
        assert!(msg.contains("--size <SIZE>"), "{msg}");
        assert!(msg.contains("height"), "{msg}");
    }

    /// `--plant` with a CAN interface, or beside a plant in `--hardware`,
    /// is refused naming both flags.
    #[test]
    fn a_plant_needs_an_emulator_without_one() {
        let p = std::path::Path::new("p.toml");
        assert_eq!(
            hardware_spec("emulator", Some(p)).unwrap(),
            "emulator:plant=p.toml"
        );
        let e = hardware_spec("can0", Some(p)).unwrap_err();
        assert!(
            matches!(&e, HardwareSpecError::PlantOnCan { plant } if plant == p),
            "{e:?}"
        );
        assert_eq!(
            e.to_string(),
            "--plant p.toml: a plant stands behind emulated motors only (use --hardware emulator)"
        );
        let e = hardware_spec("emulator:plant=q.toml", Some(p)).unwrap_err();
        assert!(matches!(e, HardwareSpecError::TwoPlants { .. }), "{e:?}");
        assert_eq!(
            e.to_string(),
            "--plant p.toml and a plant in --hardware emulator:plant=q.toml: give one"
        );
    }
}
