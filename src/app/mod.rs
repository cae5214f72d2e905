//! The desktop app: a winit + egui window on top of a sim thread.
//!
//! - [`driver`]: the deterministic core (model, state, commands, sessions).
//! - [`sim_thread`]: paces a driver to the wall clock in its own thread.
//! - [`ui`]: the plain UI state struct drawn each frame with egui.
//! - [`camera`]: orbit / pan / zoom, picking rays, the drag plane.
//! - [`teleop`]: inverse statics for task-space teleop.
//! - [`hw_panel`]: the hardware panel over [`crate::hw`].
//! - [`script`]: scripted UI actions for unattended runs.
//! - [`window`]: winit, wgpu surface, scene texture, screenshots.

pub mod camera;
pub mod driver;
pub mod hw_panel;
pub mod script;
pub mod sim_thread;
pub mod teleop;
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

/// Everything `srcbot app` takes.
#[derive(Clone, Debug, Default)]
pub struct AppOptions {
    /// Built-in scenario name or file; its schedules play as a preset.
    pub scenario: String,
    /// No window: the UI runs on an offscreen egui context.
    pub headless: bool,
    /// Scripted actions.
    pub script: Option<PathBuf>,
    /// Quit at this sim time, s.
    pub exit_after: Option<f64>,
    /// Write the plotted samples (t, tip xyz, tensions, energy) as CSV on exit.
    pub trajectory_out: Option<PathBuf>,
    /// Save the recorded session on exit.
    pub session_out: Option<PathBuf>,
    /// Replay this session file.
    pub replay: Option<PathBuf>,
    /// Start paused.
    pub paused: bool,
    /// Speed factor (None: real time); 0 = as fast as possible.
    pub speed: Option<f64>,
    /// Window size, physical pixels.
    pub size: [u32; 2],
    /// Upper end of the force sliders, N.
    pub max_force: f64,
    /// Hardware config for the hardware panel.
    pub hardware_config: Option<PathBuf>,
    /// Rerun logging from the start (`--rrd`, `--rerun`, `--rerun-url`, `--log-every`).
    pub record: crate::rr::cli::RecordArgs,
}

/// Runs the app until its window closes or its script ends.
pub fn run(opts: &AppOptions) -> Result<(), AppError> {
    let scenario = Scenario::resolve(&opts.scenario).map_err(|e| AppError::Input(e.to_string()))?;
    let script = match &opts.script {
        Some(p) => script::Script::load(p).map_err(AppError::Input)?,
        None => script::Script::default(),
    };
    script
        .check_cables(scenario.robot.cable_count())
        .map_err(AppError::Input)?;
    script
        .check_guiders(scenario.robot.guiders)
        .map_err(AppError::Input)?;
    // A broken hardware config is found now, not at the first Connect.
    if let Some(p) = &opts.hardware_config {
        crate::hw::config::HardwareConfig::load(p).map_err(|e| AppError::Input(e.to_string()))?;
    }
    if let Some(f) = opts.speed
        && !(f.is_finite() && f >= 0.0)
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
    let speed = match opts.speed {
        None => Speed::default(),
        Some(f) if f <= 0.0 => Speed::AsFastAsPossible,
        Some(f) => Speed::Factor(f.clamp(0.1, 10.0)),
    };
    let sim = SimHandle::spawn(
        &scenario,
        SimOptions {
            paused: opts.paused,
            speed,
            hold: match (script.next_time(), opts.exit_after) {
                (Some(a), Some(e)) => Some(a.min(e)),
                (a, e) => a.or(e),
            },
            ..SimOptions::default()
        },
    )
    .map_err(|e| AppError::Input(format!("{}: {e}", opts.scenario)))?;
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
        sim.send(sim_thread::SimMessage::Record(Some(Box::new(logger))));
    }
    if let Some(p) = &opts.replay {
        let s = driver::Session::load(p).map_err(|e| AppError::Input(e.to_string()))?;
        script
            .check_guiders(s.scenario.robot.guiders)
            .map_err(AppError::Input)?;
        script
            .check_cables(s.scenario.robot.cable_count())
            .map_err(AppError::Input)?;
        sim.send(sim_thread::SimMessage::Replay {
            session: Box::new(s),
            step: 0,
            params: None,
        });
    }
    let mut ui = AppUi::new(
        sim,
        UiOptions {
            max_force: if opts.max_force > 0.0 {
                opts.max_force
            } else {
                30.0
            },
            hardware_config: opts.hardware_config.clone(),
        },
        &scenario.name,
    );
    ui.speed = speed;
    if let Some(p) = &opts.record.rrd {
        ui.rrd_path = p.display().to_string();
    }
    if let Some(e) = opts.record.log_every {
        ui.log_every = e;
    }
    ui.paused = opts.paused;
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
        std::fs::write(p, s.to_toml())
            .map_err(|e| AppError::Input(format!("{}: {e}", p.display())))?;
    }
    ui.hardware.disconnect();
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
        let tick = script.tick(t, &mut ui);
        if tick.quit || finish.due(t) {
            break;
        }
        script.sync_hold(&ui, finish.exit_after);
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
        let el = frame_start.elapsed();
        if el < Duration::from_millis(16) {
            std::thread::sleep(Duration::from_millis(16) - el);
        }
    }
    Ok(ui)
}

fn write_trajectory(ui: &AppUi, path: &std::path::Path) -> std::io::Result<()> {
    use std::io::Write;
    let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(
        w,
        "t,tip_x,tip_y,tip_z,cable1_tension,cable2_tension,cable3_tension,energy"
    )?;
    for s in &ui.history {
        writeln!(
            w,
            "{},{},{},{},{},{},{},{}",
            s.t,
            s.tip_in_world[0],
            s.tip_in_world[1],
            s.tip_in_world[2],
            s.tension[0],
            s.tension[1],
            s.tension[2],
            s.energy
        )?;
    }
    w.flush()
}
