//! Plain scene description: what to draw, in world space.
//!
//! Everything here is plain data that knows nothing of the simulator: SI units
//! (metres, newtons, radians), right-handed world frame with **z up**, the base
//! plate at the origin. A [`Scene`] is built from a sim state by `crate::viz`
//! (or by hand, see [`crate::render::demo`]) and drawn by
//! [`crate::render::Renderer`].
//!
//! Poses are named for the spaces they map, e.g. `world_from_guider` maps a
//! point given in the guider's frame into the world frame.
//!
//! Colours are sRGB-encoded `[r, g, b, a]` in `0..=1` (the same numbers an
//! image editor or a plot library shows); alpha is linear coverage. The
//! renderer converts them to linear light before shading.

use glam::{Mat3, Mat4, Quat, Vec3};

/// An sRGB-encoded colour with linear alpha, each channel in `0..=1`.
pub type Color = [f32; 4];

/// A rigid transform `world_from_local`: `p_world = rotation * p_local + position`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transform {
    /// Origin of the local frame, in world coordinates (m).
    pub position: Vec3,
    /// Rotation of the local frame relative to the world (unit quaternion).
    pub rotation: Quat,
}

impl Transform {
    /// The identity pose (local frame = world frame).
    pub const IDENTITY: Transform = Transform {
        position: Vec3::ZERO,
        rotation: Quat::IDENTITY,
    };

    /// A pose from a position (m) and a rotation.
    pub fn new(position: Vec3, rotation: Quat) -> Self {
        Self { position, rotation }
    }

    /// A pose from a position (m) and a 3x3 rotation matrix `world_from_local`.
    pub fn from_rotation_matrix(position: Vec3, world_from_local: Mat3) -> Self {
        Self {
            position,
            rotation: Quat::from_mat3(&world_from_local).normalize(),
        }
    }

    /// Maps a point given in the local frame into the world frame.
    pub fn transform_point(&self, p_local: Vec3) -> Vec3 {
        self.rotation * p_local + self.position
    }

    /// Maps a direction given in the local frame into the world frame.
    pub fn transform_vector(&self, v_local: Vec3) -> Vec3 {
        self.rotation * v_local
    }

    /// The 4x4 homogeneous matrix of this pose.
    pub fn to_mat4(&self) -> Mat4 {
        Mat4::from_rotation_translation(self.rotation, self.position)
    }

    /// Linear interpolation of the position and spherical interpolation of the
    /// rotation; `t` in `0..=1`.
    pub fn lerp(&self, other: &Transform, t: f32) -> Transform {
        Transform {
            position: self.position.lerp(other.position, t),
            rotation: self.rotation.slerp(other.rotation, t).normalize(),
        }
    }
}

impl Default for Transform {
    fn default() -> Self {
        Self::IDENTITY
    }
}

/// The fixed base plate. Its local z axis is the robot's axis at rest; the
/// pose's origin is the centre of the plate's **top** face (the plate extends
/// towards local -z by `thickness`).
#[derive(Clone, Debug, PartialEq)]
pub struct BasePlate {
    /// `world_from_base`, normally the identity.
    pub world_from_base: Transform,
    /// Plate radius (m).
    pub radius: f32,
    /// Plate thickness (m).
    pub thickness: f32,
    /// Radius of the circle carrying the cable holes (m); `0` draws no holes.
    pub hole_circle_radius: f32,
    /// Angles of the cable holes in the base frame (rad, from local +x towards +y).
    pub hole_angles: Vec<f32>,
}

impl Default for BasePlate {
    fn default() -> Self {
        Self {
            world_from_base: Transform::IDENTITY,
            radius: 0.040,
            thickness: 0.006,
            hole_circle_radius: 0.020,
            hole_angles: default_hole_angles().to_vec(),
        }
    }
}

/// The three cable-hole angles of the SRC-Bot, 0°, 120°, 240° (rad).
pub fn default_hole_angles() -> [f32; 3] {
    [0.0, 120f32.to_radians(), 240f32.to_radians()]
}

/// One guider disc. The pose's origin is the disc's centre (mid-plane), its
/// local z axis the disc normal pointing towards the tip.
#[derive(Clone, Debug, PartialEq)]
pub struct GuiderVis {
    /// `world_from_guider`.
    pub world_from_guider: Transform,
    /// Disc radius (m).
    pub radius: f32,
    /// Disc thickness (m).
    pub thickness: f32,
    /// Radius of the circle on which the cable holes lie (m).
    pub hole_circle_radius: f32,
    /// Radius of one hole as drawn (m).
    pub hole_radius: f32,
    /// Hole angles in the guider frame (rad, from local +x towards +y).
    pub hole_angles: Vec<f32>,
    /// Radius of each hole's centre (m), per hole; empty: every hole at
    /// `hole_circle_radius`.
    pub hole_radii: Vec<f32>,
    /// Guider index, 0 = the one nearest the base; selects the colour via
    /// [`guider_color`] unless `color` is set.
    pub index: usize,
    /// Colour of the disc (sRGB), instead of the palette's (e.g. one
    /// colour per section of a multi-section robot).
    pub color: Option<[u8; 3]>,
    /// Draw the guider highlighted (selected / under load).
    pub highlighted: bool,
}

impl GuiderVis {
    /// A guider with the SRC-Bot's default dimensions at the given pose.
    pub fn new(index: usize, world_from_guider: Transform) -> Self {
        Self {
            world_from_guider,
            radius: 0.025,
            thickness: 0.004,
            hole_circle_radius: 0.020,
            hole_radius: 0.0015,
            hole_angles: default_hole_angles().to_vec(),
            hole_radii: Vec::new(),
            index,
            color: None,
            highlighted: false,
        }
    }

    /// Radius of hole `k`'s centre, m.
    pub fn hole_radius_of(&self, k: usize) -> f32 {
        self.hole_radii
            .get(k)
            .copied()
            .unwrap_or(self.hole_circle_radius)
    }

    /// World position of hole `k` in the guider's mid-plane.
    pub fn hole_in_world(&self, k: usize) -> Vec3 {
        let a = self.hole_angles[k];
        let r = self.hole_radius_of(k);
        self.world_from_guider
            .transform_point(Vec3::new(r * a.cos(), r * a.sin(), 0.0))
    }
}

/// One elastic chamber (corrugated TPU tube) between two guiders.
///
/// The centreline is given as frames sampled along the arc: each frame's
/// origin is on the centreline and its local z axis is the tangent; its local
/// x axis gives the twist (the renderer draws a seam stripe along local +x so
/// twist is visible). Stretching shows as wider-spaced corrugations because
/// their count per chamber is fixed.
#[derive(Clone, Debug, PartialEq)]
pub struct ChamberVis {
    /// `world_from_section` samples from the lower guider to the upper one (at least 2).
    pub frames: Vec<Transform>,
    /// Outer (crest) radius of the corrugation (m).
    pub outer_radius: f32,
    /// Depth of the corrugation, crest to trough (m).
    pub ripple_depth: f32,
    /// Number of corrugations along this chamber.
    pub corrugations: u32,
    /// This chamber is locked (drawn in the locked colour even when
    /// [`Scene::locked`] is false, e.g. while the locks engage one by one).
    pub locked: bool,
    /// Colour of the unlocked tube, instead of the style's `chamber_color`
    /// (e.g. one colour per section).
    pub color: Option<Color>,
}

impl ChamberVis {
    /// A chamber with the SRC-Bot's default tube dimensions along `frames`.
    pub fn new(frames: Vec<Transform>) -> Self {
        Self {
            frames,
            outer_radius: 0.014,
            ripple_depth: 0.003,
            corrugations: 8,
            locked: false,
            color: None,
        }
    }
}

/// One cable, as a world-space polyline from its anchor below the base
/// through the holes of every guider up to the top guider.
#[derive(Clone, Debug, PartialEq)]
pub struct CableVis {
    /// Polyline points in world coordinates (m).
    pub points_in_world: Vec<Vec3>,
    /// Cable tension (N); drawn as width and saturation.
    pub tension: f32,
    /// Cable index (0 = the first cable); selects the colour via [`cable_color`].
    pub index: usize,
}

/// A force arrow: shaft and cone from `origin` along `force * scale`.
#[derive(Clone, Debug, PartialEq)]
pub struct ForceArrow {
    /// Point of application in world coordinates (m).
    pub origin: Vec3,
    /// Force vector (N).
    pub force: Vec3,
    /// Drawing scale (m per N).
    pub scale: f32,
    /// Arrow colour.
    pub color: Color,
}

/// A target point marker (drawn as a small sphere).
#[derive(Clone, Debug, PartialEq)]
pub struct TargetMarker {
    /// Position in world coordinates (m).
    pub position: Vec3,
    /// Sphere radius (m).
    pub radius: f32,
    /// Marker colour.
    pub color: Color,
}

/// A ghost robot: a second, translucent set of guiders and a backbone, e.g.
/// a reference posture, a measured posture or a planned goal.
#[derive(Clone, Debug, PartialEq)]
pub struct Ghost {
    /// Guider discs (their `index`/`highlighted` are ignored; `color` is used).
    pub guiders: Vec<GuiderVis>,
    /// Backbone polyline in world coordinates (m).
    pub backbone_in_world: Vec<Vec3>,
    /// Colour; alpha below 1 draws it translucent.
    pub color: Color,
}

/// A polyline such as a measured or planned tip trajectory.
#[derive(Clone, Debug, PartialEq)]
pub struct Polyline {
    /// Points in world coordinates (m).
    pub points_in_world: Vec<Vec3>,
    /// Tube radius as drawn (m).
    pub radius: f32,
    /// Colour.
    pub color: Color,
}

/// Floor grid and world axes.
#[derive(Clone, Debug, PartialEq)]
pub struct Floor {
    /// Grid square size (m); 0.1 = 10 cm squares.
    pub spacing: f32,
    /// The grid covers `-half_extent..=half_extent` in x and y (m).
    pub half_extent: f32,
    /// Height of the grid plane (m); by default the underside of the base plate.
    pub z: f32,
    /// Draw the grid.
    pub show_grid: bool,
    /// Draw the world axes (x red, y green, z blue) at the origin.
    pub show_axes: bool,
    /// Length of the drawn axes (m).
    pub axis_length: f32,
}

impl Default for Floor {
    fn default() -> Self {
        Self {
            spacing: 0.1,
            half_extent: 0.5,
            z: -0.006,
            show_grid: true,
            show_axes: true,
            axis_length: 0.1,
        }
    }
}

/// Drawing parameters that are not part of the robot.
#[derive(Clone, Debug, PartialEq)]
pub struct Style {
    /// Background (clear) colour.
    pub background: Color,
    /// Cable radius as drawn at zero tension (m). Deliberately thicker than
    /// the real cable so it reads at low resolution.
    pub cable_radius: f32,
    /// Extra drawn cable radius per newton of tension (m/N).
    pub cable_radius_per_newton: f32,
    /// Upper bound for the drawn cable radius (m).
    pub cable_radius_max: f32,
    /// Tension at which the cable colour is fully saturated (N).
    pub cable_tension_full: f32,
    /// Chamber colour when the robot is compliant.
    pub chamber_color: Color,
    /// Chamber colour when the robot is locked (rigid).
    pub chamber_color_locked: Color,
}

impl Default for Style {
    fn default() -> Self {
        Self {
            background: [0.93, 0.94, 0.96, 1.0],
            cable_radius: 0.0014,
            cable_radius_per_newton: 0.0003,
            cable_radius_max: 0.003,
            cable_tension_full: 5.0,
            chamber_color: [0.80, 0.86, 0.90, 1.0],
            chamber_color_locked: [0.42, 0.45, 0.52, 1.0],
        }
    }
}

/// Everything the renderer draws, in world space.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Scene {
    /// The base plate.
    pub base: BasePlate,
    /// Guiders, base to tip.
    pub guiders: Vec<GuiderVis>,
    /// Chambers, base to tip.
    pub chambers: Vec<ChamberVis>,
    /// Cables.
    pub cables: Vec<CableVis>,
    /// Force arrows (external loads, cable pulls, ...).
    pub arrows: Vec<ForceArrow>,
    /// Target point markers.
    pub targets: Vec<TargetMarker>,
    /// Translucent ghost robots.
    pub ghosts: Vec<Ghost>,
    /// Trajectory polylines.
    pub trajectories: Vec<Polyline>,
    /// The robot is locked (rigid): chambers drawn in the locked colour and
    /// with a harder highlight.
    pub locked: bool,
    /// Floor grid and axes.
    pub floor: Floor,
    /// Drawing parameters.
    pub style: Style,
}

impl Scene {
    /// Axis-aligned bounds of the robot (base, guiders, chambers, cables), in world coordinates.
    pub fn robot_bounds(&self) -> (Vec3, Vec3) {
        let mut lo = Vec3::splat(f32::INFINITY);
        let mut hi = Vec3::splat(f32::NEG_INFINITY);
        let mut add = |p: Vec3, r: f32| {
            lo = lo.min(p - Vec3::splat(r));
            hi = hi.max(p + Vec3::splat(r));
        };
        add(self.base.world_from_base.position, self.base.radius);
        for g in &self.guiders {
            add(g.world_from_guider.position, g.radius);
        }
        for c in &self.chambers {
            for f in &c.frames {
                add(f.position, c.outer_radius);
            }
        }
        for c in &self.cables {
            for &p in &c.points_in_world {
                add(p, 0.0);
            }
        }
        (lo, hi)
    }
}

/// Colour of guider `index` (sRGB, `0..=255`), a palette shared with the
/// app's plots so a guider's curve and its disc have the same colour.
pub fn guider_color(index: usize) -> [u8; 3] {
    // Tableau-like qualitative palette, readable on light and dark backgrounds.
    const PALETTE: [[u8; 3]; 10] = [
        [31, 119, 180],
        [255, 127, 14],
        [44, 160, 44],
        [214, 39, 40],
        [148, 103, 189],
        [140, 86, 75],
        [227, 119, 194],
        [127, 127, 127],
        [188, 189, 34],
        [23, 190, 207],
    ];
    PALETTE[index % PALETTE.len()]
}

/// Colour of cable `index` (sRGB, `0..=255`): cable 0 red, 1 green, 2 blue,
/// then nine more (dark, saturated tones distinct from the guider palette),
/// repeating after twelve.
pub fn cable_color(index: usize) -> [u8; 3] {
    const PALETTE: [[u8; 3]; 12] = [
        [200, 30, 30],
        [20, 150, 40],
        [30, 60, 210],
        [220, 140, 0],
        [150, 30, 170],
        [0, 150, 160],
        [120, 70, 20],
        [230, 60, 150],
        [90, 110, 20],
        [60, 60, 60],
        [0, 90, 120],
        [170, 100, 100],
    ];
    PALETTE[index % PALETTE.len()]
}

/// An `[u8; 3]` sRGB colour as an opaque [`Color`].
pub fn rgb8(c: [u8; 3]) -> Color {
    [
        c[0] as f32 / 255.0,
        c[1] as f32 / 255.0,
        c[2] as f32 / 255.0,
        1.0,
    ]
}

/// An orbit camera looking at `target`, as plain data.
///
/// The eye sits at `target + distance * (cos(pitch) cos(yaw), cos(pitch) sin(yaw), sin(pitch))`,
/// i.e. `yaw` is measured in the x-y plane from +x towards +y and `pitch`
/// upwards from the x-y plane; z is up.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OrbitCamera {
    /// Azimuth (rad).
    pub yaw: f32,
    /// Elevation (rad), kept inside `(-pi/2, pi/2)`.
    pub pitch: f32,
    /// Distance from eye to target (m).
    pub distance: f32,
    /// The point looked at (m).
    pub target: Vec3,
    /// Vertical field of view (rad).
    pub fov_y: f32,
}

impl Default for OrbitCamera {
    /// A three-quarter view of a 5-guider robot standing at the origin, from
    /// the side where all three cables are visible (the side of the chamber
    /// facing away from the camera, at 60°, lies midway between the holes at
    /// 0° and 120°) and a bend towards +x shows to the right.
    fn default() -> Self {
        Self {
            yaw: -120f32.to_radians(),
            pitch: 20f32.to_radians(),
            distance: 0.52,
            target: Vec3::new(0.02, 0.0, 0.14),
            fov_y: 40f32.to_radians(),
        }
    }
}

impl OrbitCamera {
    /// Eye position in world coordinates (m).
    pub fn eye(&self) -> Vec3 {
        let pitch = self.pitch.clamp(-1.55, 1.55);
        let dir = Vec3::new(
            pitch.cos() * self.yaw.cos(),
            pitch.cos() * self.yaw.sin(),
            pitch.sin(),
        );
        self.target + dir * self.distance
    }

    /// `view_from_world`, right-handed, z up.
    pub fn view_matrix(&self) -> Mat4 {
        Mat4::look_at_rh(self.eye(), self.target, Vec3::Z)
    }

    /// `clip_from_view` for the given width/height ratio (depth range 0..1, as wgpu expects).
    pub fn projection_matrix(&self, aspect: f32) -> Mat4 {
        let d = self.distance.max(1e-3);
        Mat4::perspective_rh(self.fov_y, aspect.max(1e-6), d * 0.02, d * 50.0)
    }

    /// `clip_from_world`.
    pub fn view_projection(&self, aspect: f32) -> Mat4 {
        self.projection_matrix(aspect) * self.view_matrix()
    }

    /// A camera that frames the axis-aligned box `lo..hi` from the given yaw and pitch.
    pub fn framing(lo: Vec3, hi: Vec3, yaw: f32, pitch: f32) -> Self {
        let fov_y = 40f32.to_radians();
        let centre = (lo + hi) * 0.5;
        let radius = ((hi - lo).length() * 0.5).max(0.05);
        Self {
            yaw,
            pitch,
            distance: radius / (fov_y * 0.5).sin() * 1.05,
            target: centre,
            fov_y,
        }
    }
}
