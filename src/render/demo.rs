//! Hand-built scenes for tests, benchmarks and the app before a sim state
//! exists: pure geometry (constant-curvature arcs), no physics.

use glam::{Quat, Vec3};

use super::scene::{
    CableVis, ChamberVis, Color, ForceArrow, Ghost, GuiderVis, Scene, Transform,
    default_hole_angles,
};

/// Geometry of a hand-built robot posture.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArcRobot {
    /// Number of guiders.
    pub guiders: usize,
    /// Arc length between consecutive guiders (m).
    pub segment_length: f32,
    /// Backbone curvature (1/m); 0 = straight.
    pub curvature: f32,
    /// Direction of the bend in the x-y plane (rad from +x).
    pub bend_plane: f32,
    /// Tensions of the three cables (N).
    pub tensions: [f32; 3],
}

impl Default for ArcRobot {
    fn default() -> Self {
        Self {
            guiders: 5,
            segment_length: 0.057,
            curvature: 0.0,
            bend_plane: 0.0,
            tensions: [0.5, 0.5, 0.5],
        }
    }
}

impl ArcRobot {
    /// `world_from_section` at arc length `s` (m) along the backbone.
    pub fn frame_at(&self, s: f32) -> Transform {
        let (sp, cp) = self.bend_plane.sin_cos();
        let k = self.curvature;
        let (x, z) = if k.abs() < 1e-9 {
            (0.0, s)
        } else {
            ((1.0 - (k * s).cos()) / k, (k * s).sin() / k)
        };
        let position = Vec3::new(x * cp, x * sp, z);
        // Bend about the axis perpendicular to the bend plane.
        let axis = Vec3::new(-sp, cp, 0.0);
        Transform::new(position, Quat::from_axis_angle(axis, k * s))
    }

    /// The guider poses, base to tip.
    pub fn guider_poses(&self) -> Vec<Transform> {
        (1..=self.guiders)
            .map(|i| self.frame_at(i as f32 * self.segment_length))
            .collect()
    }

    /// The full scene: base, guiders, chambers, cables.
    pub fn scene(&self) -> Scene {
        let mut scene = Scene::default();
        let guiders: Vec<GuiderVis> = self
            .guider_poses()
            .into_iter()
            .enumerate()
            .map(|(i, p)| GuiderVis::new(i, p))
            .collect();
        let half_t = guiders.first().map_or(0.0, |g| g.thickness * 0.5);
        for i in 0..self.guiders {
            let s0 = i as f32 * self.segment_length + if i == 0 { 0.0 } else { half_t };
            let s1 = (i + 1) as f32 * self.segment_length - half_t;
            let n = 12;
            let frames = (0..=n)
                .map(|j| self.frame_at(s0 + (s1 - s0) * j as f32 / n as f32))
                .collect();
            scene.chambers.push(ChamberVis::new(frames));
        }
        let angles = default_hole_angles();
        for (c, &a) in angles.iter().enumerate() {
            let hole = Vec3::new(0.020 * a.cos(), 0.020 * a.sin(), 0.0);
            let mut pts = vec![hole - Vec3::Z * 0.03, hole];
            pts.extend(
                guiders
                    .iter()
                    .map(|g| g.world_from_guider.transform_point(hole)),
            );
            scene.cables.push(CableVis {
                points_in_world: pts,
                tension: self.tensions[c],
                index: c,
            });
        }
        scene.guiders = guiders;
        scene
    }

    /// A translucent ghost of this posture.
    pub fn ghost(&self, color: Color) -> Ghost {
        let guiders = self
            .guider_poses()
            .into_iter()
            .enumerate()
            .map(|(i, p)| GuiderVis::new(i, p))
            .collect();
        let total = self.guiders as f32 * self.segment_length;
        let n = 8 * self.guiders;
        let backbone_in_world = (0..=n)
            .map(|j| self.frame_at(total * j as f32 / n as f32).position)
            .collect();
        Ghost {
            guiders,
            backbone_in_world,
            color,
        }
    }
}

/// The straight robot at rest: 5 guiders every 57 mm.
pub fn straight_robot() -> Scene {
    ArcRobot::default().scene()
}

/// A constant-curvature bend of `bend_angle` (rad, total at the tip) towards `bend_plane`.
pub fn bent_robot(bend_angle: f32, bend_plane: f32) -> Scene {
    let mut r = ArcRobot::default();
    r.curvature = bend_angle / (r.guiders as f32 * r.segment_length);
    r.bend_plane = bend_plane;
    // The cable on the inside of the bend pulls.
    r.tensions = [4.0, 0.3, 0.3];
    r.scene()
}

/// The 30° bend with a 2 N force on the top guider, pushing it back (-x).
pub fn bent_robot_with_force() -> Scene {
    let mut scene = bent_robot(30f32.to_radians(), 0.0);
    if let Some(top) = scene.guiders.last_mut() {
        top.highlighted = true;
        scene.arrows.push(ForceArrow {
            origin: top.world_from_guider.position,
            force: Vec3::new(-2.0, 0.0, 0.0),
            scale: 0.04,
            color: [0.95, 0.55, 0.05, 1.0],
        });
    }
    scene
}

/// The bent robot, locked (rigid).
pub fn locked_robot() -> Scene {
    let mut scene = bent_robot(30f32.to_radians(), 0.0);
    scene.locked = true;
    scene
}

/// The bent robot with a translucent ghost of the straight posture.
pub fn ghost_overlay() -> Scene {
    let mut scene = bent_robot(40f32.to_radians(), 0.0);
    scene
        .ghosts
        .push(ArcRobot::default().ghost([0.3, 0.5, 0.9, 0.3]));
    scene
}
