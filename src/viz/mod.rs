//! Glue between the sim and the renderer: building a [`render::Scene`] from a
//! sim observation, and the `srcbot snapshot` command.
//!
//! The sim never draws and the renderer never imports the sim; this module is
//! the only place that knows both. Conversion is f64 (sim) to f32 (GPU).

use std::path::{Path, PathBuf};

use glam::{Mat3, Quat, Vec3};

use crate::render::{
    self, CableVis, ChamberVis, Color, ForceArrow, Ghost, GuiderVis, OrbitCamera, Polyline, Scene,
    Transform,
};
use crate::sim::kinematics::{CABLE_ANGLES, segment_point};
use crate::sim::{Inputs, Model, Observation, Scenario, SimError};

/// Guider disc radius as drawn (m): the paper gives none; Jφ = m R²/2 with
/// Table I's values gives about 25 mm.
pub const GUIDER_RADIUS: f32 = 0.025;
/// Guider thickness as drawn (m).
pub const GUIDER_THICKNESS: f32 = 0.004;

/// What to add to a scene besides the robot itself.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneOptions {
    /// Drawing scale of external-force arrows (m per N).
    pub force_scale: f32,
    /// Colour of external-force arrows.
    pub force_color: Color,
    /// Highlight this guider (1-based, as in scenario files); guiders carrying
    /// an external force are highlighted anyway.
    pub highlighted_guider: Option<usize>,
    /// Centreline samples per chamber.
    pub chamber_samples: usize,
    /// How far below the base the cables are drawn from (m).
    pub cable_tail: f32,
}

impl Default for SceneOptions {
    fn default() -> Self {
        Self {
            force_scale: 0.03,
            force_color: [0.95, 0.55, 0.05, 1.0],
            highlighted_guider: None,
            chamber_samples: 16,
            cable_tail: 0.03,
        }
    }
}

fn vec3(v: &nalgebra::Vector3<f64>) -> Vec3 {
    Vec3::new(v.x as f32, v.y as f32, v.z as f32)
}

fn pose(p: &crate::sim::Pose) -> Transform {
    let r = &p.rotation;
    // nalgebra is column-major like glam: build from columns.
    let m = Mat3::from_cols(
        Vec3::new(r[(0, 0)] as f32, r[(1, 0)] as f32, r[(2, 0)] as f32),
        Vec3::new(r[(0, 1)] as f32, r[(1, 1)] as f32, r[(2, 1)] as f32),
        Vec3::new(r[(0, 2)] as f32, r[(1, 2)] as f32, r[(2, 2)] as f32),
    );
    Transform::from_rotation_matrix(vec3(&p.translation), m)
}

/// `world_from_guider` of guider `i` (0 = the base, 1..=n the guiders).
fn guider_pose(obs: &Observation, i: usize) -> Transform {
    if i == 0 {
        Transform::IDENTITY
    } else {
        pose(&obs.world_from_guider[i - 1])
    }
}

/// Centreline frames of segment `i` (0-based: between guider i and i+1,
/// guider 0 = base) in world coordinates, trimmed by `trim_start`/`trim_end`
/// metres of arc at the ends (the guider half-thickness).
///
/// The segment's constant-curvature sub-arcs are placed from its lower guider;
/// any mismatch with the observed upper guider (formulations other than
/// multibody) is spread linearly along the arc so the tube always ends on
/// the guider.
pub fn segment_frames(
    obs: &Observation,
    i: usize,
    samples: usize,
    trim_start: f32,
    trim_end: f32,
) -> Vec<Transform> {
    let seg = &obs.segments[i];
    let q = [seg.bend[0], seg.bend[1], seg.psi, seg.chord];
    let lower = guider_pose(obs, i);
    let upper = guider_pose(obs, i + 1);
    let (r1, p1) = segment_point(q, 1.0);
    let end = lower.to_mat4() * Transform::from_rotation_matrix(vec3(&p1), mat3(&r1)).to_mat4();
    let (_, end_rot, end_pos) = end.to_scale_rotation_translation();
    let pos_err = upper.position - end_pos;
    let rot_err = (upper.rotation * end_rot.inverse()).normalize();
    let length = (seg.length as f32).max(1e-6);
    let s0 = (trim_start / length).clamp(0.0, 0.45);
    let s1 = 1.0 - (trim_end / length).clamp(0.0, 0.45);
    let n = samples.max(2);
    (0..=n)
        .map(|k| {
            let sigma = s0 + (s1 - s0) * k as f32 / n as f32;
            let (r, p) = segment_point(q, sigma as f64);
            let local = Transform::from_rotation_matrix(vec3(&p), mat3(&r));
            let world_pos = lower.transform_point(local.position) + pos_err * sigma;
            let world_rot = Quat::IDENTITY.slerp(rot_err, sigma) * lower.rotation * local.rotation;
            Transform::new(world_pos, world_rot.normalize())
        })
        .collect()
}

fn mat3(r: &nalgebra::Matrix3<f64>) -> Mat3 {
    Mat3::from_cols(
        Vec3::new(r[(0, 0)] as f32, r[(1, 0)] as f32, r[(2, 0)] as f32),
        Vec3::new(r[(0, 1)] as f32, r[(1, 1)] as f32, r[(2, 1)] as f32),
        Vec3::new(r[(0, 2)] as f32, r[(1, 2)] as f32, r[(2, 2)] as f32),
    )
}

/// Builds the scene of one observation of `model` under `inputs` (the
/// inputs give the external-force arrows and the lock command).
pub fn build_scene(
    model: &Model,
    obs: &Observation,
    inputs: &Inputs,
    options: &SceneOptions,
) -> Scene {
    let params = model.params();
    let hole_r = params.cable_circle_diameter / 2.0;
    let n = obs.world_from_guider.len();
    let table = model.cables();
    let layout = model.layout();
    let multi = layout.sections() > 1;
    let mut scene = Scene::default();
    scene.base.hole_circle_radius = hole_r as f32;
    scene.base.hole_angles = CABLE_ANGLES.iter().map(|&a| a as f32).collect();
    // The holes of guider g (0 = base) of a robot with its own routing: one
    // per cable that reaches it (cables sharing a hole draw it twice).
    let holes_of = |g: usize| -> (Vec<f32>, Vec<f32>) {
        (0..table.count)
            .filter(|&j| table.ends[j] >= g)
            .map(|j| {
                let h = table.hole(g, j);
                (h.y.atan2(h.x) as f32, h.x.hypot(h.y) as f32)
            })
            .unzip()
    };
    if !params.cables.is_empty() {
        (scene.base.hole_angles, _) = holes_of(0);
    }

    let loaded: Vec<usize> = inputs.external.iter().map(|e| e.guider).collect();
    for i in 1..=n {
        let mut g = GuiderVis::new(i - 1, guider_pose(obs, i));
        g.radius = GUIDER_RADIUS;
        g.thickness = GUIDER_THICKNESS;
        g.hole_circle_radius = hole_r as f32;
        if params.cables.is_empty() {
            g.hole_angles = scene.base.hole_angles.clone();
        } else {
            (g.hole_angles, g.hole_radii) = holes_of(i);
        }
        if let Some(&s) = layout.section.get(i - 1) {
            if multi {
                g.color = Some(section_color(s));
            }
            if let Some(r) = params.sections.get(s).and_then(|x| x.guider_radius) {
                g.radius = r as f32;
            }
        }
        g.highlighted = loaded.contains(&i) || options.highlighted_guider == Some(i);
        scene.guiders.push(g);
    }

    let half = GUIDER_THICKNESS * 0.5;
    for i in 0..obs.segments.len().min(n) {
        let trim_start = if i == 0 { 0.0 } else { half };
        let frames = segment_frames(obs, i, options.chamber_samples, trim_start, half);
        let mut c = ChamberVis::new(frames);
        c.locked = obs.locked.get(i).copied().unwrap_or(false);
        if let Some(&s) = layout.section.get(i) {
            if multi {
                let [r, g, b] = section_color(s).map(|c| 0.55 + 0.45 * c as f32 / 255.0);
                c.color = Some([r, g, b, 1.0]);
            }
            // A rod backbone: a thin smooth tube of the rod's diameter (at
            // least 3 mm, to stay visible).
            if let Some(rod) = params.sections.get(s).and_then(|x| x.backbone) {
                c.outer_radius = (rod.radius as f32).max(0.0015);
                c.ripple_depth = 0.0;
            }
        }
        scene.chambers.push(c);
    }
    scene.locked = !obs.locked.is_empty() && obs.locked.iter().all(|&l| l);

    // Each cable from below the base through its own holes up to the
    // guider it ends at.
    for j in 0..table.count {
        let h = vec3(&table.hole(0, j));
        let mut pts = vec![h - Vec3::Z * options.cable_tail, h];
        let end = table.ends[j].min(n);
        pts.extend((1..=end).map(|i| guider_pose(obs, i).transform_point(vec3(&table.hole(i, j)))));
        scene.cables.push(CableVis {
            points_in_world: pts,
            tension: obs.cable_tension_top.get(j).copied().unwrap_or(0.0) as f32,
            index: j,
        });
    }

    for e in &inputs.external {
        if e.guider >= 1 && e.guider <= n {
            scene.arrows.push(ForceArrow {
                origin: guider_pose(obs, e.guider).position,
                force: Vec3::new(e.force[0] as f32, e.force[1] as f32, e.force[2] as f32),
                scale: options.force_scale,
                color: options.force_color,
            });
        }
    }
    scene
}

/// Colour of section `s` (0-based) of a multi-section robot (sRGB).
pub fn section_color(s: usize) -> [u8; 3] {
    const PALETTE: [[u8; 3]; 4] = [
        [70, 130, 200],
        [230, 150, 40],
        [80, 170, 90],
        [180, 80, 160],
    ];
    PALETTE[s % PALETTE.len()]
}

/// A translucent ghost of an observation (guider discs and backbone).
pub fn ghost(obs: &Observation, color: Color) -> Ghost {
    let n = obs.world_from_guider.len();
    let guiders = (1..=n)
        .map(|i| {
            let mut g = GuiderVis::new(i - 1, guider_pose(obs, i));
            g.radius = GUIDER_RADIUS;
            g.thickness = GUIDER_THICKNESS;
            g
        })
        .collect();
    let mut backbone_in_world = vec![Vec3::ZERO];
    for i in 0..obs.segments.len().min(n) {
        backbone_in_world.extend(
            segment_frames(obs, i, 6, 0.0, 0.0)
                .into_iter()
                .skip(1)
                .map(|f| f.position),
        );
    }
    Ghost {
        guiders,
        backbone_in_world,
        color,
    }
}

/// A ghost of measured guider positions `points` ((guider 1-based, centre
/// in m, world)): a disc per measured guider in the orientation of its
/// simulated counterpart in `obs` (a camera gives centres, not
/// orientations), and a line from each to that counterpart's centre. The
/// backbone runs through the measured centres when every guider was measured
/// and is left out otherwise (a partial set would draw a false shape).
pub fn measured_ghost(
    points: &[(usize, [f64; 3])],
    obs: &Observation,
    color: Color,
    line_color: Color,
) -> (Ghost, Vec<Polyline>) {
    let n = obs.world_from_guider.len();
    let mut guiders = Vec::new();
    let mut lines = Vec::new();
    for &(i, p) in points {
        if i == 0 || i > n {
            continue;
        }
        let sim = guider_pose(obs, i);
        let at = Vec3::new(p[0] as f32, p[1] as f32, p[2] as f32);
        let mut g = GuiderVis::new(i - 1, Transform::new(at, sim.rotation));
        g.radius = GUIDER_RADIUS;
        g.thickness = GUIDER_THICKNESS;
        guiders.push(g);
        lines.push(Polyline {
            points_in_world: vec![at, sim.position],
            radius: 0.0008,
            color: line_color,
        });
    }
    let complete = n > 0 && guiders.len() == n;
    let backbone_in_world = if complete {
        std::iter::once(Vec3::ZERO)
            .chain(guiders.iter().map(|g| g.world_from_guider.position))
            .collect()
    } else {
        Vec::new()
    };
    (
        Ghost {
            guiders,
            backbone_in_world,
            color,
        },
        lines,
    )
}

/// The tip (top guider centre) path through a sequence of observations.
pub fn tip_trajectory(observations: &[Observation], color: Color) -> Polyline {
    Polyline {
        points_in_world: observations
            .iter()
            .map(|o| vec3(&o.tip_in_world()))
            .collect(),
        radius: 0.0012,
        color,
    }
}

/// A camera given on the command line: `yaw,pitch,distance` in degrees,
/// degrees and metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraArg {
    /// Azimuth (degrees, from +x towards +y).
    pub yaw_deg: f32,
    /// Elevation (degrees).
    pub pitch_deg: f32,
    /// Distance to the target (m).
    pub distance: f32,
}

/// Parses `WxH`, e.g. `640x480` (usable as a clap `value_parser`).
pub fn parse_size(s: &str) -> Result<(u32, u32), ViewArgError> {
    let arg = || s.to_owned();
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| ViewArgError::SizeShape { arg: arg() })?;
    let side = |which: &'static str, v: &str| {
        v.trim()
            .parse::<u32>()
            .map_err(|error| ViewArgError::SizeSide {
                arg: arg(),
                which,
                error,
            })
    };
    let (w, h) = (side("width", w)?, side("height", h)?);
    if w == 0 || h == 0 || w > 8192 || h > 8192 {
        return Err(ViewArgError::SizeRange { arg: arg() });
    }
    Ok((w, h))
}

/// Parses `yaw,pitch,distance` (degrees, degrees, metres), e.g. `-120,20,0.5`
/// (usable as a clap `value_parser`).
pub fn parse_camera(s: &str) -> Result<CameraArg, ViewArgError> {
    let arg = || s.to_owned();
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    let [yaw, pitch, distance] = parts.as_slice() else {
        return Err(ViewArgError::CameraShape { arg: arg() });
    };
    let num = |what: &'static str, v: &str| {
        v.parse::<f32>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| ViewArgError::CameraNumber {
                arg: arg(),
                what,
                value: v.to_owned(),
            })
    };
    let cam = CameraArg {
        yaw_deg: num("yaw", yaw)?,
        pitch_deg: num("pitch", pitch)?,
        distance: num("distance", distance)?,
    };
    if cam.distance <= 0.0 {
        return Err(ViewArgError::CameraDistance { arg: arg() });
    }
    if cam.pitch_deg.abs() >= 89.0 {
        return Err(ViewArgError::CameraPitch { arg: arg() });
    }
    Ok(cam)
}

/// A `--size` or `--camera` argument that [`parse_size`] or
/// [`parse_camera`] refuses; each message quotes the argument.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ViewArgError {
    /// No `x` between the two sides.
    #[error("size {arg:?}: expected WIDTHxHEIGHT, e.g. 640x480")]
    SizeShape { arg: String },
    /// A side (`which`: "width" or "height") is not a whole number of pixels.
    #[error("size {arg:?}: {which}: {error}")]
    SizeSide {
        arg: String,
        which: &'static str,
        error: std::num::ParseIntError,
    },
    /// A side is 0 or over 8192 px.
    #[error("size {arg:?}: each side must be 1..=8192")]
    SizeRange { arg: String },
    /// Not three comma-separated values.
    #[error("camera {arg:?}: expected yaw,pitch,distance (degrees, degrees, metres)")]
    CameraShape { arg: String },
    /// `value`, the camera's `what` ("yaw", "pitch" or "distance"), is not a
    /// finite number.
    #[error("camera {arg:?}: {what} {value:?} is not a number")]
    CameraNumber {
        arg: String,
        what: &'static str,
        value: String,
    },
    /// The distance is not positive.
    #[error("camera {arg:?}: distance must be > 0 m")]
    CameraDistance { arg: String },
    /// The pitch is ±89° or steeper.
    #[error("camera {arg:?}: pitch must be within ±89°")]
    CameraPitch { arg: String },
}

/// Refuses a camera that cannot show the robot: nearer than
/// [`MIN_CAMERA_DISTANCE`] to its centre (inside it), or so far that the
/// robot is under [`MIN_ROBOT_PIXELS`] high in an image `height` px high.
pub fn check_camera_shows_robot(
    scene: &Scene,
    cam: &OrbitCamera,
    height: u32,
) -> Result<(), SnapshotError> {
    let (lo, hi) = scene.robot_bounds();
    let size = (hi - lo).length().max(1e-3);
    let d = cam.distance;
    if d < MIN_CAMERA_DISTANCE {
        return Err(SnapshotError::Argument(format!(
            "camera distance {} m: the camera would be inside the robot; expected at least {MIN_CAMERA_DISTANCE} m",
            crate::text::num32(d)
        )));
    }
    let half = (cam.fov_y * 0.5).tan();
    let pixels = size / (2.0 * d * half) * height as f32;
    if pixels < MIN_ROBOT_PIXELS {
        let max = size * height as f32 / (2.0 * half * MIN_ROBOT_PIXELS);
        return Err(SnapshotError::Argument(format!(
            "camera distance {} m: the robot ({:.2} m across) would be under {MIN_ROBOT_PIXELS} px in a {height} px high image; expected at most {:.0} m",
            crate::text::num32(d),
            size,
            max
        )));
    }
    Ok(())
}

/// The camera for a scene: the default three-quarter view aimed at the
/// robot's bounding box, or the given yaw/pitch/distance aimed at it.
pub fn camera_for(scene: &Scene, arg: Option<CameraArg>) -> OrbitCamera {
    let (lo, hi) = scene.robot_bounds();
    let centre = (lo + hi) * 0.5;
    let default = OrbitCamera::default();
    match arg {
        Some(a) => OrbitCamera {
            yaw: a.yaw_deg.to_radians(),
            pitch: a.pitch_deg.to_radians(),
            distance: a.distance,
            target: centre,
            fov_y: default.fov_y,
        },
        None => {
            let framed = OrbitCamera::framing(lo, hi, default.yaw, default.pitch);
            OrbitCamera {
                distance: framed.distance.max(default.distance),
                ..framed
            }
        }
    }
}

/// Errors of `srcbot snapshot`.
#[derive(Debug, thiserror::Error)]
pub enum SnapshotError {
    /// The scenario name/file cannot be used.
    #[error(transparent)]
    Scenario(#[from] crate::sim::ScenarioError),
    /// The scenario's robot parameters are invalid.
    #[error(transparent)]
    Params(#[from] crate::sim::ParamError),
    /// The simulation failed.
    #[error("simulation failed: {0}")]
    Sim(SimError),
    /// Rendering failed.
    #[error(transparent)]
    Render(#[from] render::RenderError),
    /// Writing the PNG failed, or it would replace the input.
    #[error(transparent)]
    Write(#[from] crate::files::OutputError),
    /// An argument is out of range.
    #[error("{0}")]
    Argument(String),
}

// By hand rather than `#[from]`, which would also make the SimError the
// source and print its text twice in an error chain.
impl From<SimError> for SnapshotError {
    fn from(e: SimError) -> Self {
        SnapshotError::Sim(e)
    }
}

/// What [`snapshot`] did.
#[derive(Clone, Debug, PartialEq)]
pub struct SnapshotReport {
    /// The scenario's name.
    pub scenario: String,
    /// Simulated time of the image (s).
    pub time: f64,
    /// The scenario's duration (s) when the image is later than it: the
    /// schedules' last inputs then hold past their planned end.
    pub past_end: Option<f64>,
    /// Where the PNG went.
    pub out: PathBuf,
    /// Image size (px).
    pub size: (u32, u32),
    /// The adapter that rendered.
    pub adapter: String,
}

/// Most points of the tip path [`simulate_to`] keeps (memory stays bounded
/// for any end time).
pub const MAX_PATH_POINTS: u64 = 20_000;

/// Closest camera distance `snapshot` accepts, m: nearer, the camera sits
/// inside the robot (its guiders are 25 mm in radius) and sees nothing.
pub const MIN_CAMERA_DISTANCE: f32 = 0.05;
/// Smallest height of the robot in a snapshot, px: farther cameras are
/// refused rather than writing an image with nothing to see.
pub const MIN_ROBOT_PIXELS: f32 = 4.0;

/// Simulates `scenario` (a built-in name or a TOML file) to time `time` (s)
/// and returns the observation there with the inputs in force, plus the tip
/// path sampled every 10 ms.
pub fn simulate_to(
    scenario: &Scenario,
    time: f64,
) -> Result<(Model, Observation, Inputs, Vec<Observation>), SnapshotError> {
    if !(time.is_finite() && time >= 0.0) {
        return Err(SnapshotError::Argument(format!(
            "time {} s: must be ≥ 0",
            crate::text::num(time)
        )));
    }
    let model = scenario.model()?;
    let mut s = scenario.clone();
    s.sim.duration = time;
    let dt = model.integration().dt;
    let steps = crate::sim::run::checked_step_count(time, dt, "time")
        .map_err(|e| SnapshotError::Argument(e.to_string()))?;
    // The tip path every 10 ms, thinned to at most MAX_PATH_POINTS points.
    let every = ((0.01 / dt).round() as u64)
        .max(steps / MAX_PATH_POINTS)
        .max(1);
    let result = crate::sim::run::run(&model, &s, every)?;
    let mut observations = result.observations;
    let last = observations
        .last()
        .cloned()
        .ok_or_else(|| SnapshotError::Argument("the run produced no observation".into()))?;
    let inputs = scenario.inputs_at(last.t);
    // The run observes with the inputs that follow; re-observe with these.
    let mut ws = model.workspace();
    let obs = model.observe(&result.final_state, &inputs, &mut ws)?;
    if let Some(l) = observations.last_mut() {
        *l = obs.clone();
    }
    Ok((model, obs, inputs, observations))
}

/// The scene `srcbot snapshot` draws: the robot at the end of `observations`
/// plus the tip trajectory.
pub fn snapshot_scene(
    model: &Model,
    obs: &Observation,
    inputs: &Inputs,
    observations: &[Observation],
) -> Scene {
    let mut scene = build_scene(model, obs, inputs, &SceneOptions::default());
    if observations.len() > 1 {
        scene
            .trajectories
            .push(tip_trajectory(observations, [0.55, 0.1, 0.6, 1.0]));
    }
    scene
}

/// `srcbot snapshot <scenario|file> --time T --out frame.png [--size WxH]
/// [--camera yaw,pitch,distance]`: simulates to `time` seconds, renders
/// headless and writes a PNG. `size` defaults to 800x600 (see
/// [`parse_size`]), `camera` to the default view framing the robot (see
/// [`parse_camera`]).
pub fn snapshot(
    scenario: &str,
    time: f64,
    out: &Path,
    size: Option<(u32, u32)>,
    camera: Option<CameraArg>,
) -> Result<SnapshotReport, SnapshotError> {
    let png = out
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("png"));
    if !png {
        return Err(SnapshotError::Argument(format!(
            "--out {}: expected a file name ending in .png (snapshot writes PNG only)",
            out.display()
        )));
    }
    let sc = Scenario::resolve(scenario)?;
    let input = Path::new(scenario);
    if crate::sim::scenario::builtin(scenario).is_none() {
        crate::files::check_not_input(out, &[input])?;
    }
    // Before the simulation: a robot the renderer cannot draw is refused
    // at once, not after minutes of simulating.
    render::renderer::check_drawable(sc.robot.guiders)?;
    let (model, obs, inputs, observations) = simulate_to(&sc, time)?;
    let scene = snapshot_scene(&model, &obs, &inputs, &observations);
    let cam = camera_for(&scene, camera);
    let (w, h) = size.unwrap_or((800, 600));
    if camera.is_some() {
        check_camera_shows_robot(&scene, &cam, h)?;
    }
    let mut off = render::Offscreen::new()?;
    let img = off.render(&scene, &cam, w, h)?;
    if let Some(dir) = out.parent()
        && !dir.as_os_str().is_empty()
    {
        let _ = std::fs::create_dir_all(dir);
    }
    let mut bytes = std::io::Cursor::new(Vec::new());
    img.write_to(&mut bytes, image::ImageFormat::Png)
        .map_err(|e| SnapshotError::Argument(format!("cannot encode the PNG: {e}")))?;
    crate::files::write_atomic(out, &[input], |w| w.write_all(bytes.get_ref()))?;
    Ok(SnapshotReport {
        scenario: if sc.name.is_empty() {
            scenario.to_string()
        } else {
            sc.name.clone()
        },
        time: obs.t,
        past_end: (time > sc.sim.duration + 1e-9).then_some(sc.sim.duration),
        out: out.to_path_buf(),
        size: (w, h),
        adapter: off.adapter_description().to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The largest robot the renderer promises to draw, with the most
    /// cables a robot may have, tessellates into buffers that fit the
    /// renderer's buffer limit; the count is from building the scene, not
    /// from a formula.
    #[test]
    fn the_largest_drawable_robot_fits_the_renderer() {
        let n = render::renderer::MAX_DRAWN_GUIDERS;
        let cables: String = (0..crate::sim::params::MAX_CABLES)
            .map(|k| format!("[[robot.cable]]\nradius = 0.01\nangle_deg = {}\n", 30 * k))
            .collect();
        let text = format!("[robot]\nguiders = {n}\n{cables}");
        let sc = Scenario::from_toml(&text, "big.toml").unwrap();
        let model = sc.model().unwrap();
        assert_eq!(model.cable_count(), crate::sim::params::MAX_CABLES);
        let inputs = Inputs::default();
        let obs = model
            .observe(&model.straight_state(), &inputs, &mut model.workspace())
            .unwrap();
        let scene = snapshot_scene(&model, &obs, &inputs, &[obs.clone(), obs.clone()]);
        assert_eq!(scene.guiders.len(), n);
        let bytes = render::renderer::largest_buffer_bytes(&scene);
        assert!(
            bytes <= render::renderer::MAX_BUFFER_BYTES,
            "{n} guiders, {} cables: {} MiB",
            model.cable_count(),
            bytes >> 20
        );
        assert!(render::renderer::check_drawable(n).is_ok());
        let e = render::renderer::check_drawable(4000)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("a robot of 4000 guiders: the renderer draws at most 1000 guiders"),
            "{e}"
        );
    }
}
