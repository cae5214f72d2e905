//! Logging runs to [rerun](https://rerun.io) (SDK only, never the viewer):
//! `.rrd` recordings and live streams to a running viewer, and reading
//! recordings back ([`read`]).
//!
//! A [`Recorder`] logs *published* state — an [`Observation`] with the
//! [`Inputs`] that produced it — from whichever thread holds it (the CLI's
//! loop between steps, the app's UI thread). It never runs inside the
//! integrator, and the sim module knows nothing of it. Frames are
//! rate-limited in simulated time ([`RecorderOptions::log_every`], default
//! 10 ms). [`LoggerThread`] runs a recorder on its own thread, so that the
//! sim's thread only checks the rate and copies the observation.
//!
//! Timelines: [`paths::SIM_TIME`] (duration, s; rerun stores whole ns) and
//! [`paths::STEP`] (sequence). Entities: see [`paths::RobotPaths`] and the
//! README section "Rerun recordings". Scalars are logged as f64 exactly as
//! the sim computed them; 3D geometry (transforms, strips, meshes, arrows) is
//! f32, as rerun stores it. Units: m, rad, N, J, s.

pub mod cli;
pub mod hardware;
pub mod paths;
pub mod read;
pub mod thread;
pub mod viewer;

use std::path::{Path, PathBuf};

use re_sdk::{RecordingStream, RecordingStreamBuilder};
use re_sdk_types::archetypes::{
    Arrows3D, Cylinders3D, LineStrips3D, Mesh3D, Points3D, Scalars, SeriesLines, Transform3D,
    ViewCoordinates,
};
use re_sdk_types::components::Color;

use crate::render::{cable_color, guider_color};
use crate::sim::{ExternalForce, Inputs, Model, Observation};
use crate::viz::{self, GUIDER_RADIUS, GUIDER_THICKNESS, SceneOptions};

pub use paths::{MeasuredPaths, RobotPaths};
pub use thread::LoggerThread;

/// Default viewer URL (the SDK's default, `rerun+http://127.0.0.1:9876/proxy`).
pub const DEFAULT_URL: &str = re_sdk::DEFAULT_CONNECT_URL;
/// Default logging period, s of simulated time.
pub const DEFAULT_LOG_EVERY: f64 = 0.01;

/// Errors of recording and reading recordings.
#[derive(Debug, thiserror::Error)]
pub enum RrError {
    /// The entity root is not a valid path.
    #[error(
        "entity root {0:?}: expected parts of ASCII letters, digits, `_`, `-`, `.` separated by `/`"
    )]
    BadRoot(String),
    /// The application id is refused by rerun.
    #[error("application id: {0}")]
    BadAppId(String),
    /// The logging period is not a finite number ≥ 0.
    #[error("logging period {0} s: expected a finite number ≥ 0")]
    BadPeriod(f64),
    /// The viewer URL does not parse.
    #[error("viewer URL {url:?}: {reason} (expected e.g. {DEFAULT_URL})")]
    BadUrl { url: String, reason: String },
    /// The `.rrd` file cannot be created.
    #[error("cannot create recording {path}: {reason}")]
    Create { path: PathBuf, reason: String },
    /// An output (CSV, stdout) cannot be written.
    #[error("cannot write {path}: {reason}")]
    Write { path: PathBuf, reason: String },
    /// The SDK refused a log call.
    #[error("logging to rerun: {0}")]
    Log(re_sdk::RecordingStreamError),
    /// Flushing did not complete.
    #[error("flushing the recording: {0}")]
    Flush(re_sdk::sink::SinkFlushError),
    /// The logger thread could not start or stopped.
    #[error("rerun logger thread: {0}")]
    Thread(String),
    /// A recording could not be read (missing, truncated, corrupt).
    #[error("{path}: {reason}")]
    Read { path: PathBuf, reason: String },
}

// By hand rather than `#[from]`: the SDK's error is in the message, and as a
// source too it would print twice in an error chain.
impl From<re_sdk::RecordingStreamError> for RrError {
    fn from(e: re_sdk::RecordingStreamError) -> Self {
        RrError::Log(e)
    }
}

impl From<re_sdk::sink::SinkFlushError> for RrError {
    fn from(e: re_sdk::sink::SinkFlushError) -> Self {
        RrError::Flush(e)
    }
}

/// Where a [`Recorder`] sends its data.
#[derive(Clone, Debug, PartialEq)]
pub enum Target {
    /// An `.rrd` file (created or truncated).
    File(PathBuf),
    /// A running viewer at a gRPC URL (`None`: [`DEFAULT_URL`]).
    Viewer(Option<String>),
}

/// How a [`Recorder`] logs.
#[derive(Clone, Debug, PartialEq)]
pub struct RecorderOptions {
    /// Root of the simulated robot's entities (default `world/robot`); give
    /// each run its own (e.g. `world/nominal`, `world/augmented`) to show
    /// several side by side.
    pub root: String,
    /// Root of measured data (default `world/measured`).
    pub measured_root: String,
    /// Log an observation at most once per this much simulated time, s
    /// (default 0.01; 0 logs every observation offered).
    pub log_every: f64,
    /// Drawing scale of external-force arrows, m per N (default 0.03).
    pub force_scale: f32,
    /// Centreline samples per chamber mesh (default 4: five rings).
    pub chamber_samples: usize,
    /// Sides of each chamber tube (default 10).
    pub chamber_sides: usize,
    /// Application id shown by the viewer (default `srcbot`).
    pub application_id: String,
    /// Recording id (default: random). Streams with the same id merge in the
    /// viewer.
    pub recording_id: Option<String>,
}

impl Default for RecorderOptions {
    fn default() -> Self {
        Self {
            root: paths::DEFAULT_ROOT.into(),
            measured_root: paths::DEFAULT_MEASURED_ROOT.into(),
            log_every: DEFAULT_LOG_EVERY,
            force_scale: 0.03,
            chamber_samples: 4,
            chamber_sides: 10,
            application_id: "srcbot".into(),
            recording_id: None,
        }
    }
}

/// Decides which observations to log: at most one per period of simulated
/// time, the first one always.
#[derive(Clone, Debug, PartialEq)]
pub struct RateLimiter {
    every: f64,
    last: Option<i64>,
}

impl RateLimiter {
    /// One observation per `every` s of simulated time (0: all of them).
    pub fn new(every: f64) -> Result<Self, RrError> {
        if !(every.is_finite() && every >= 0.0) {
            return Err(RrError::BadPeriod(every));
        }
        Ok(Self { every, last: None })
    }

    /// The period, s.
    pub fn every(&self) -> f64 {
        self.every
    }

    fn bucket(&self, t: f64) -> Option<i64> {
        // The small offset keeps t = k·every computed as k·dt sums (slightly
        // below k·every) in bucket k.
        (self.every > 0.0).then(|| (t / self.every + 1e-6).floor() as i64)
    }

    /// Whether an observation at `t` (s) would be logged. Time going back
    /// (a restarted run) counts as due.
    pub fn is_due(&self, t: f64) -> bool {
        match (self.bucket(t), self.last) {
            (None, _) | (_, None) => true,
            (Some(b), Some(last)) => b != last,
        }
    }

    /// Records that an observation at `t` was logged.
    pub fn mark(&mut self, t: f64) {
        self.last = self.bucket(t).or(Some(0));
    }

    /// Forgets the last logged time (the next observation is due).
    pub fn reset(&mut self) {
        self.last = None;
    }
}

/// Logs observations and measured data to `.rrd` files and/or a viewer.
///
/// `Recorder` is `Send`: the app may move it to whichever thread reads the
/// sim's published state.
pub struct Recorder {
    streams: Vec<RecordingStream>,
    robot: RobotPaths,
    measured: MeasuredPaths,
    options: RecorderOptions,
    limiter: RateLimiter,
    /// Guider count whose static geometry has been logged.
    setup_for: Option<usize>,
    last_forces: Option<Vec<ExternalForce>>,
    frames: u64,
    /// Chamber tube topology (shared by every chamber).
    tube_indices: Vec<[u32; 3]>,
    /// `.rrd` files being written, as (temporary file, final path): each is
    /// renamed into place when the recorder closes cleanly and removed
    /// otherwise, so a failed run never leaves a truncated recording.
    pending: Vec<(PathBuf, PathBuf)>,
}

/// The temporary file beside `path` that a recording is written to.
fn partial_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "recording.rrd".into());
    let tmp = format!(".{name}.{}.partial", std::process::id());
    match path.parent().filter(|d| !d.as_os_str().is_empty()) {
        Some(d) => d.join(tmp),
        None => PathBuf::from(tmp),
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        // Not closed (an error or a panic on the way): the streams go
        // first, then the incomplete files.
        for rec in &self.streams {
            rec.disconnect();
        }
        self.streams.clear();
        for (tmp, _) in self.pending.drain(..) {
            let _ = std::fs::remove_file(tmp);
        }
    }
}

impl std::fmt::Debug for Recorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recorder")
            .field("streams", &self.streams.len())
            .field("root", &self.robot.root())
            .field("frames", &self.frames)
            .finish_non_exhaustive()
    }
}

fn _assert_send<T: Send>() {}
fn _recorder_is_send() {
    _assert_send::<Recorder>();
}

impl Recorder {
    /// A recorder writing to an `.rrd` file.
    pub fn save(path: impl AsRef<Path>, options: RecorderOptions) -> Result<Self, RrError> {
        Self::new(&[Target::File(path.as_ref().to_path_buf())], options)
    }

    /// A recorder streaming to a viewer at `url` (`None`: [`DEFAULT_URL`]).
    /// If nothing listens there, says so once on stderr and returns a
    /// recorder that logs nothing ([`Recorder::is_active`] is false).
    pub fn connect(url: Option<&str>, options: RecorderOptions) -> Result<Self, RrError> {
        Self::new(&[Target::Viewer(url.map(str::to_string))], options)
    }

    /// A recorder sending to every target (e.g. a file and a viewer).
    pub fn new(targets: &[Target], options: RecorderOptions) -> Result<Self, RrError> {
        let robot = RobotPaths::new(&options.root)?;
        let measured = MeasuredPaths::new(&options.measured_root)?;
        let limiter = RateLimiter::new(options.log_every)?;
        let app_id = re_sdk::ApplicationId::try_new(options.application_id.clone())
            .map_err(|e| RrError::BadAppId(e.to_string()))?;
        let mut streams = Vec::new();
        let mut pending = Vec::new();
        for target in targets {
            let mut builder = RecordingStreamBuilder::new(app_id.clone()).enabled(true);
            if let Some(id) = &options.recording_id {
                builder = builder.recording_id(id.as_str());
            }
            match target {
                Target::File(path) => {
                    // A device or FIFO is written directly; a file through
                    // a temporary file renamed at close.
                    let special =
                        std::fs::metadata(path).is_ok_and(|m| !m.is_file() && !m.is_dir());
                    let write_to = if special {
                        path.clone()
                    } else {
                        partial_path(path)
                    };
                    let rec = builder.save(&write_to).map_err(|e| RrError::Create {
                        path: path.clone(),
                        reason: e.to_string(),
                    })?;
                    if !special {
                        pending.push((write_to, path.clone()));
                    }
                    streams.push(rec);
                }
                Target::Viewer(url) => {
                    let url = url.as_deref().unwrap_or(DEFAULT_URL);
                    let uri = viewer::parse_url(url)?;
                    match viewer::probe(&uri) {
                        Ok(()) => {
                            let rec = builder
                                .batcher_config(re_sdk::log::ChunkBatcherConfig::LOW_LATENCY)
                                .buffered()?;
                            rec.set_sink(Box::new(viewer::ViewerSink::new(uri)));
                            streams.push(rec);
                        }
                        Err(why) => eprintln!(
                            "srcbot: no rerun viewer is listening at {url} ({why}); the run goes on without streaming (start `rerun`, or save with --rrd)"
                        ),
                    }
                }
            }
        }
        let tube_indices = tube_indices(options.chamber_samples.max(2), options.chamber_sides);
        Ok(Self {
            streams,
            robot,
            measured,
            options,
            limiter,
            setup_for: None,
            last_forces: None,
            frames: 0,
            tube_indices,
            pending,
        })
    }

    /// Logs the following observations under another robot root (e.g.
    /// `world/nominal`, then `world/augmented`), so that several runs share
    /// one recording side by side; the rate limiter and static geometry
    /// start afresh for the new root.
    pub fn set_root(&mut self, root: &str) -> Result<(), RrError> {
        self.robot = RobotPaths::new(root)?;
        self.options.root = root.to_string();
        self.setup_for = None;
        self.last_forces = None;
        self.limiter.reset();
        Ok(())
    }

    /// Whether anything receives the data (false after a failed connect).
    pub fn is_active(&self) -> bool {
        !self.streams.is_empty()
    }

    /// The robot's entity paths.
    pub fn robot_paths(&self) -> &RobotPaths {
        &self.robot
    }

    /// The measured data's entity paths.
    pub fn measured_paths(&self) -> &MeasuredPaths {
        &self.measured
    }

    /// The options in use.
    pub fn options(&self) -> &RecorderOptions {
        &self.options
    }

    /// Observations logged so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// Whether an observation at `t` (s) would be logged now: callers can
    /// skip building one when it is not.
    pub fn is_due(&self, t: f64) -> bool {
        self.is_active() && self.limiter.is_due(t)
    }

    /// Forgets the rate limiter's last time (e.g. after the app resets its
    /// sim to t = 0 and time restarts).
    pub fn reset_rate(&mut self) {
        self.limiter.reset();
    }

    fn log<AS: ?Sized + re_sdk::AsComponents>(&self, path: &str, what: &AS) -> Result<(), RrError> {
        for rec in &self.streams {
            rec.log(path, what)?;
        }
        Ok(())
    }

    fn log_static<AS: ?Sized + re_sdk::AsComponents>(
        &self,
        path: &str,
        what: &AS,
    ) -> Result<(), RrError> {
        for rec in &self.streams {
            rec.log_static(path, what)?;
        }
        Ok(())
    }

    fn set_time(&self, t: f64, step: Option<u64>) {
        for rec in &self.streams {
            rec.reset_time();
            rec.set_duration_secs(paths::SIM_TIME, t);
            if let Some(s) = step {
                rec.set_time_sequence(paths::STEP, s as i64);
            }
        }
    }

    /// Static entities: axes, base plate, guider discs, series names.
    fn setup(&mut self, model: &Model, n: usize) -> Result<(), RrError> {
        if self.setup_for == Some(n) {
            return Ok(());
        }
        let r = &self.robot;
        self.log_static(paths::WORLD, &ViewCoordinates::RIGHT_HAND_Z_UP())?;
        let hole_r = (model.params().cable_circle_diameter / 2.0) as f32;
        self.log_static(
            &r.base(),
            &Cylinders3D::from_lengths_and_radii([GUIDER_THICKNESS], [hole_r + 0.012])
                .with_centers([[0.0, 0.0, -GUIDER_THICKNESS / 2.0]])
                .with_colors([Color::from_rgb(90, 90, 90)]),
        )?;
        for i in 1..=n {
            let [cr, cg, cb] = guider_color(i - 1);
            self.log_static(
                &r.guider_disc(i),
                &Cylinders3D::from_lengths_and_radii([GUIDER_THICKNESS], [GUIDER_RADIUS])
                    .with_colors([Color::from_rgb(cr, cg, cb)]),
            )?;
            self.log_static(
                &r.chamber(i),
                &Mesh3D::update_fields()
                    .with_triangle_indices(self.tube_indices.iter().copied())
                    .with_albedo_factor(Color::from_unmultiplied_rgba(200, 200, 210, 160).0),
            )?;
        }
        let seg_names: Vec<String> = (1..=n).map(|i| format!("segment_{i}")).collect();
        for q in RobotPaths::SEGMENT_QUANTITIES {
            self.log_static(
                &r.segments(q),
                &SeriesLines::new().with_names(seg_names.iter().map(String::as_str)),
            )?;
        }
        let names3 = |a: &'static str, b, c| SeriesLines::new().with_names([a, b, c]);
        self.log_static(&r.tip(), &names3("x", "y", "z"))?;
        let nc = model.cable_count();
        let cable_names: Vec<String> = (1..=nc).map(|k| format!("cable_{k}")).collect();
        let force_names: Vec<String> = (1..=nc).map(|k| format!("F{k}")).collect();
        let named = |v: &[String]| SeriesLines::new().with_names(v.iter().map(String::as_str));
        self.log_static(&r.cable_tension(), &named(&cable_names))?;
        self.log_static(&r.cable_length(), &named(&cable_names))?;
        self.log_static(&r.motor_forces(), &named(&force_names))?;
        self.log_static(
            &r.energy(),
            &SeriesLines::new().with_names(["kinetic", "elastic", "gravity", "total"]),
        )?;
        self.setup_for = Some(n);
        self.last_forces = None;
        Ok(())
    }

    /// Logs `obs` (the state after step `step`, with the `inputs` that act
    /// from then on) if the rate limiter lets it through; returns whether it
    /// did. `rtf` is the real-time factor to log, if known (it depends on the
    /// wall clock, so recordings that must be reproducible pass `None`).
    pub fn log_observation(
        &mut self,
        model: &Model,
        obs: &Observation,
        inputs: &Inputs,
        step: u64,
        rtf: Option<f64>,
    ) -> Result<bool, RrError> {
        if !self.is_due(obs.t) {
            return Ok(false);
        }
        self.log_frame(model, obs, inputs, step, rtf)?;
        Ok(true)
    }

    /// Logs `obs` whatever the rate limiter says.
    pub fn log_frame(
        &mut self,
        model: &Model,
        obs: &Observation,
        inputs: &Inputs,
        step: u64,
        rtf: Option<f64>,
    ) -> Result<(), RrError> {
        if !self.is_active() {
            return Ok(());
        }
        let n = obs.world_from_guider.len().min(obs.segments.len());
        self.setup(model, n)?;
        self.set_time(obs.t, Some(step));
        self.limiter.mark(obs.t);
        self.frames += 1;
        let r = self.robot.clone();

        for (i, p) in obs.world_from_guider.iter().take(n).enumerate() {
            let m = &p.rotation;
            let col = |c: usize| {
                re_sdk_types::datatypes::Vec3D::new(
                    m[(0, c)] as f32,
                    m[(1, c)] as f32,
                    m[(2, c)] as f32,
                )
            };
            let mat = re_sdk_types::datatypes::Mat3x3::from([col(0), col(1), col(2)]);
            self.log(
                &r.guider(i + 1),
                &Transform3D::from_translation_mat3x3(f32x3(&p.translation), mat),
            )?;
        }

        let scene = viz::build_scene(
            model,
            obs,
            inputs,
            &SceneOptions {
                force_scale: self.options.force_scale,
                chamber_samples: self.options.chamber_samples.max(2),
                ..SceneOptions::default()
            },
        );
        // Backbone: base centre, each chamber's centreline, each guider's centre.
        let mut backbone: Vec<[f32; 3]> = vec![[0.0; 3]];
        for (c, g) in scene.chambers.iter().zip(&obs.world_from_guider) {
            backbone.extend(c.frames.iter().map(|f| f.position.to_array()));
            backbone.push(f32x3(&g.translation));
        }
        self.log(
            &r.backbone(),
            &LineStrips3D::new([backbone])
                .with_radii([0.0015])
                .with_colors([Color::from_rgb(40, 40, 40)]),
        )?;
        let cables: Vec<Vec<[f32; 3]>> = scene
            .cables
            .iter()
            .map(|c| c.points_in_world.iter().map(|p| p.to_array()).collect())
            .collect();
        let colors: Vec<Color> = (0..cables.len())
            .map(|j| {
                let [cr, cg, cb] = cable_color(j);
                Color::from_rgb(cr, cg, cb)
            })
            .collect();
        self.log(
            &r.cables(),
            &LineStrips3D::new(cables)
                .with_radii([0.0008])
                .with_colors(colors),
        )?;
        let sides = self.options.chamber_sides.max(3);
        let radius = crate::render::ChamberVis::new(Vec::new()).outer_radius;
        for (i, c) in scene.chambers.iter().enumerate() {
            let mut verts = Vec::with_capacity(c.frames.len() * sides);
            for f in &c.frames {
                for k in 0..sides {
                    let a = std::f32::consts::TAU * k as f32 / sides as f32;
                    let local = glam::Vec3::new(radius * a.cos(), radius * a.sin(), 0.0);
                    verts.push(f.transform_point(local).to_array());
                }
            }
            self.log(
                &r.chamber(i + 1),
                &Mesh3D::update_fields().with_vertex_positions(verts),
            )?;
        }
        // Arrows follow their guiders while forces act; an empty batch clears
        // them once when the forces stop.
        let had_forces = self.last_forces.as_ref().is_none_or(|f| !f.is_empty());
        if !inputs.external.is_empty() || had_forces {
            let arrows = &scene.arrows;
            self.log(
                &r.forces(),
                &Arrows3D::from_vectors(arrows.iter().map(|a| (a.force * a.scale).to_array()))
                    .with_origins(arrows.iter().map(|a| a.origin.to_array()))
                    .with_labels(arrows.iter().map(|a| format!("{:.2} N", a.force.length())))
                    .with_colors([Color::from_rgb(242, 140, 13)]),
            )?;
            self.last_forces = Some(inputs.external.clone());
        }

        let tip = obs.tip_in_world();
        self.log(&r.tip(), &Scalars::new([tip.x, tip.y, tip.z]))?;
        let segs = &obs.segments[..n];
        self.log(
            &r.segments("bending"),
            &Scalars::new(segs.iter().map(|s| s.theta)),
        )?;
        self.log(
            &r.segments("rotation"),
            &Scalars::new(segs.iter().map(|s| s.phi)),
        )?;
        self.log(
            &r.segments("twist"),
            &Scalars::new(segs.iter().map(|s| s.psi)),
        )?;
        self.log(
            &r.segments("length"),
            &Scalars::new(segs.iter().map(|s| s.length)),
        )?;
        self.log(
            &r.cable_tension(),
            &Scalars::new(obs.cable_tension_top.iter().copied()),
        )?;
        self.log(
            &r.cable_length(),
            &Scalars::new(obs.cable_length.iter().copied()),
        )?;
        let nc = obs.cable_length.len();
        self.log(
            &r.motor_forces(),
            &Scalars::new((0..nc).map(|k| inputs.motor_forces.get(k).copied().unwrap_or(0.0))),
        )?;
        let e = obs.energy;
        self.log(
            &r.energy(),
            &Scalars::new([e.kinetic, e.elastic, e.gravity, e.total()]),
        )?;
        if let Some(rtf) = rtf.filter(|x| x.is_finite()) {
            self.log(&r.real_time_factor(), &Scalars::new([rtf]))?;
        }
        Ok(())
    }

    /// Logs a measured position of guider `guider` (1-based) at time `t`
    /// (s, on the `sim_time` timeline only), m, world frame: a 3D point
    /// beside the simulated robot and `[x, y, z]` scalars.
    pub fn log_measured(
        &mut self,
        t: f64,
        guider: usize,
        position_in_world: nalgebra::Vector3<f64>,
    ) -> Result<(), RrError> {
        if !self.is_active() {
            return Ok(());
        }
        self.set_time(t, None);
        let m = self.measured.clone();
        self.log(
            &m.guider(guider),
            &Points3D::new([f32x3(&position_in_world)])
                .with_radii([0.003])
                .with_colors([Color::from_rgb(230, 30, 160)]),
        )?;
        let p = position_in_world;
        self.log(&m.guider_position(guider), &Scalars::new([p.x, p.y, p.z]))?;
        Ok(())
    }

    /// Logs any other measured channel (e.g. `motor_forces`, N) as scalars
    /// under the measured root at time `t` (s).
    pub fn log_measured_scalars(
        &mut self,
        t: f64,
        name: &str,
        values: &[f64],
    ) -> Result<(), RrError> {
        if !self.is_active() {
            return Ok(());
        }
        let path = self.measured.channel(name)?;
        self.set_time(t, None);
        self.log(&path, &Scalars::new(values.iter().copied()))
    }

    /// A tap that logs hardware telemetry into this recording from another
    /// thread (see [`hardware`]).
    pub fn hardware_tap(&self) -> hardware::HardwareTap {
        hardware::HardwareTap::new(&self.streams)
    }

    /// Blocks until everything logged so far has reached the file or viewer.
    pub fn flush(&self) -> Result<(), RrError> {
        for rec in &self.streams {
            rec.flush_blocking()?;
        }
        Ok(())
    }

    /// Flushes and closes every stream (an `.rrd` file is complete when this
    /// returns).
    pub fn close(mut self) -> Result<(), RrError> {
        let res = self.flush();
        // Disconnecting drops each stream's sink now: a file gets its
        // footer, a viewer connection is flushed and closed (the sink waits
        // for it), before the process may exit.
        for rec in &self.streams {
            rec.disconnect();
        }
        self.streams.clear();
        res?;
        // Complete: each file into place (dropping `self` removes any left).
        while let Some((tmp, path)) = self.pending.pop() {
            if let Err(e) = std::fs::rename(&tmp, &path) {
                let _ = std::fs::remove_file(&tmp);
                return Err(RrError::Create {
                    path,
                    reason: e.to_string(),
                });
            }
        }
        Ok(())
    }
}

fn f32x3(v: &nalgebra::Vector3<f64>) -> [f32; 3] {
    [v.x as f32, v.y as f32, v.z as f32]
}

/// Triangles of a tube of `rings` rings of `sides` vertices (ring-major).
fn tube_indices(samples: usize, sides: usize) -> Vec<[u32; 3]> {
    let rings = samples + 1;
    let sides = sides.max(3);
    let mut tris = Vec::with_capacity(2 * samples * sides);
    for r in 0..rings - 1 {
        for k in 0..sides {
            let a = (r * sides + k) as u32;
            let b = (r * sides + (k + 1) % sides) as u32;
            let c = a + sides as u32;
            let d = b + sides as u32;
            tris.push([a, b, d]);
            tris.push([a, d, c]);
        }
    }
    tris
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rate_limiter_logs_once_per_period_of_sim_time() {
        let mut l = RateLimiter::new(0.01).unwrap();
        // Steps of 1 ms summed as floats, as the sim does.
        let mut t = 0.0f64;
        let mut logged = Vec::new();
        for _ in 0..=100 {
            if l.is_due(t) {
                l.mark(t);
                logged.push(t);
            }
            t += 1e-3;
        }
        // 0, 0.01, .., 0.10: 11 frames, each within half a step of k·10 ms.
        assert_eq!(logged.len(), 11, "{logged:?}");
        for (k, t) in logged.iter().enumerate() {
            assert!((t - 0.01 * k as f64).abs() < 5e-4, "frame {k} at {t}");
        }
        // Time going back (a restart) is due again.
        assert!(l.is_due(0.0));
        assert!(RateLimiter::new(-1.0).is_err());
        assert!(RateLimiter::new(f64::NAN).is_err());
        let z = RateLimiter::new(0.0).unwrap();
        assert!(z.is_due(0.0));
    }

    #[test]
    fn tube_has_two_triangles_per_quad_with_valid_indices() {
        let t = tube_indices(8, 12);
        assert_eq!(t.len(), 2 * 8 * 12);
        assert!(t.iter().flatten().all(|&i| i < 9 * 12));
    }

    #[test]
    fn roots_are_checked() {
        assert_eq!(
            paths::normalise_root("/world/run_1/").unwrap(),
            "world/run_1"
        );
        assert!(paths::normalise_root("").is_err());
        assert!(paths::normalise_root("a//b").is_err());
        assert!(paths::normalise_root("a b").is_err());
    }
}
