//! CPU-side tessellation of a [`Scene`] into triangle and line meshes.
//!
//! The whole scene is re-tessellated every frame: the robot is a few thousand
//! triangles, far cheaper than rasterising them, and it keeps the renderer
//! free of per-object GPU state.

use std::f32::consts::TAU;

use bytemuck::{Pod, Zeroable};
use glam::{Quat, Vec3};

use super::scene::{
    CableVis, ChamberVis, Color, ForceArrow, GuiderVis, Scene, Transform, cable_color,
    guider_color, rgb8,
};

/// One vertex as the shader sees it.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub(crate) struct Vertex {
    /// World position (m).
    pub position: [f32; 3],
    /// World normal (unit, or zero for lines).
    pub normal: [f32; 3],
    /// Linear-light colour and alpha.
    pub color: [f32; 4],
    /// `[lit, specular]`: `lit` 0 = unlit (flat colour), 1 = shaded; `specular` strength.
    pub params: [f32; 2],
}

/// Surface material of the vertices being emitted.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Material {
    /// Linear-light colour and alpha.
    pub color: [f32; 4],
    /// Shaded (true) or flat (false).
    pub lit: bool,
    /// Specular strength, 0..1.
    pub specular: f32,
}

impl Material {
    pub fn lit(color: Color, specular: f32) -> Self {
        Self {
            color: to_linear(color),
            lit: true,
            specular,
        }
    }
    pub fn flat(color: Color) -> Self {
        Self {
            color: to_linear(color),
            lit: false,
            specular: 0.0,
        }
    }
}

/// sRGB-encoded colour to linear light (alpha untouched).
pub(crate) fn to_linear(c: Color) -> [f32; 4] {
    fn ch(u: f32) -> f32 {
        let u = u.clamp(0.0, 1.0);
        if u <= 0.04045 {
            u / 12.92
        } else {
            ((u + 0.055) / 1.055).powf(2.4)
        }
    }
    [ch(c[0]), ch(c[1]), ch(c[2]), c[3].clamp(0.0, 1.0)]
}

/// A growable indexed mesh.
#[derive(Clone, Debug, Default)]
pub(crate) struct Mesh {
    pub vertices: Vec<Vertex>,
    pub indices: Vec<u32>,
}

impl Mesh {
    pub fn clear(&mut self) {
        self.vertices.clear();
        self.indices.clear();
    }

    fn base(&self) -> u32 {
        self.vertices.len() as u32
    }

    fn push(&mut self, p: Vec3, n: Vec3, m: &Material) {
        self.vertices.push(Vertex {
            position: p.to_array(),
            normal: n.to_array(),
            color: m.color,
            params: [if m.lit { 1.0 } else { 0.0 }, m.specular],
        });
    }

    /// A grid of `rings x (sides + 1)` vertices already pushed from `base`,
    /// stitched into quads (ring-major order).
    fn stitch_rings(&mut self, base: u32, rings: u32, sides: u32) {
        let stride = sides + 1;
        for r in 0..rings.saturating_sub(1) {
            for s in 0..sides {
                let a = base + r * stride + s;
                let b = a + 1;
                let c = a + stride;
                let d = c + 1;
                self.indices.extend_from_slice(&[a, c, b, b, c, d]);
            }
        }
    }

    /// A line segment (for line-list meshes).
    pub fn line(&mut self, a: Vec3, b: Vec3, m: &Material) {
        let i = self.base();
        self.push(a, Vec3::ZERO, m);
        self.push(b, Vec3::ZERO, m);
        self.indices.extend_from_slice(&[i, i + 1]);
    }

    /// A flat disc of radius `r` at `centre` facing `normal`.
    pub fn disc(&mut self, centre: Vec3, normal: Vec3, r: f32, sides: u32, m: &Material) {
        let (u, v) = orthonormal_basis(normal);
        let i0 = self.base();
        self.push(centre, normal, m);
        for k in 0..=sides {
            let a = k as f32 / sides as f32 * TAU;
            self.push(centre + (u * a.cos() + v * a.sin()) * r, normal, m);
        }
        for k in 0..sides {
            self.indices
                .extend_from_slice(&[i0, i0 + 1 + k, i0 + 2 + k]);
        }
    }

    /// A cylinder in a local frame: axis local z, from `z0` to `z1`, radius `r`, with caps.
    pub fn cylinder_in_frame(
        &mut self,
        frame: &Transform,
        r: f32,
        z0: f32,
        z1: f32,
        sides: u32,
        m: &Material,
    ) {
        let base = self.base();
        for z in [z0, z1] {
            for k in 0..=sides {
                let a = k as f32 / sides as f32 * TAU;
                let radial = Vec3::new(a.cos(), a.sin(), 0.0);
                self.push(
                    frame.transform_point(radial * r + Vec3::Z * z),
                    frame.transform_vector(radial),
                    m,
                );
            }
        }
        self.stitch_rings(base, 2, sides);
        let axis = frame.transform_vector(Vec3::Z);
        self.disc(frame.transform_point(Vec3::Z * z1), axis, r, sides, m);
        self.disc(frame.transform_point(Vec3::Z * z0), -axis, r, sides, m);
    }

    /// A capped cylinder from `a` to `b`.
    pub fn cylinder(&mut self, a: Vec3, b: Vec3, r: f32, sides: u32, m: &Material) {
        let d = b - a;
        let len = d.length();
        if len < 1e-9 {
            return;
        }
        let frame = Transform::new(a, Quat::from_rotation_arc(Vec3::Z, d / len));
        self.cylinder_in_frame(&frame, r, 0.0, len, sides, m);
    }

    /// A cone with base centre `a` (radius `r`) and apex `b`, with a base cap.
    pub fn cone(&mut self, a: Vec3, b: Vec3, r: f32, sides: u32, m: &Material) {
        let d = b - a;
        let len = d.length();
        if len < 1e-9 {
            return;
        }
        let axis = d / len;
        let (u, v) = orthonormal_basis(axis);
        let slope = r / len;
        let base = self.base();
        for k in 0..=sides {
            let ang = k as f32 / sides as f32 * TAU;
            let radial = u * ang.cos() + v * ang.sin();
            let n = (radial + axis * slope).normalize();
            self.push(a + radial * r, n, m);
            self.push(b, n, m);
        }
        for k in 0..sides {
            let i = base + 2 * k;
            self.indices.extend_from_slice(&[i, i + 2, i + 1]);
        }
        self.disc(a, -axis, r, sides, m);
    }

    /// A UV sphere.
    pub fn sphere(&mut self, c: Vec3, r: f32, segments: u32, m: &Material) {
        let rings = segments / 2 + 1;
        let base = self.base();
        for i in 0..rings {
            let theta = i as f32 / (rings - 1) as f32 * std::f32::consts::PI;
            for k in 0..=segments {
                let phi = k as f32 / segments as f32 * TAU;
                let n = Vec3::new(
                    theta.sin() * phi.cos(),
                    theta.sin() * phi.sin(),
                    theta.cos(),
                );
                self.push(c + n * r, n, m);
            }
        }
        self.stitch_rings(base, rings, segments);
    }

    /// A tube through a polyline: one cylinder per segment and a sphere per joint.
    pub fn polyline_tube(&mut self, pts: &[Vec3], r: f32, sides: u32, m: &Material) {
        for w in pts.windows(2) {
            self.cylinder(w[0], w[1], r, sides, m);
        }
        for &p in pts.iter().skip(1).take(pts.len().saturating_sub(2)) {
            self.sphere(p, r, sides.max(6), m);
        }
    }
}

/// Two unit vectors perpendicular to `n` and to each other.
fn orthonormal_basis(n: Vec3) -> (Vec3, Vec3) {
    let n = n.normalize_or(Vec3::Z);
    let u = n.any_orthonormal_vector();
    (u, n.cross(u))
}

/// The three meshes a scene becomes.
#[derive(Clone, Debug, Default)]
pub(crate) struct SceneMeshes {
    /// Opaque lit and flat triangles.
    pub opaque: Mesh,
    /// Translucent triangles (ghosts), drawn after the opaque ones without depth writes.
    pub translucent: Mesh,
    /// Lines (grid, outlines).
    pub lines: Mesh,
}

impl SceneMeshes {
    /// Re-tessellates `scene` into `self`, reusing allocations.
    pub fn build(&mut self, scene: &Scene) {
        self.opaque.clear();
        self.translucent.clear();
        self.lines.clear();
        self.floor(scene);
        self.base(scene);
        for g in &scene.guiders {
            self.guider(g);
        }
        for c in &scene.chambers {
            self.chamber(c, scene);
        }
        for c in &scene.cables {
            self.cable(c, scene);
        }
        for a in &scene.arrows {
            self.arrow(a);
        }
        for t in &scene.targets {
            self.opaque
                .sphere(t.position, t.radius, 16, &Material::lit(t.color, 0.6));
        }
        for t in &scene.trajectories {
            let m = Material::lit(t.color, 0.2);
            let mesh = if t.color[3] < 1.0 {
                &mut self.translucent
            } else {
                &mut self.opaque
            };
            // Trajectories have many short segments: plain cylinders, no joints.
            for w in t.points_in_world.windows(2) {
                mesh.cylinder(w[0], w[1], t.radius, 6, &m);
            }
        }
        for ghost in &scene.ghosts {
            let m = Material::lit(ghost.color, 0.1);
            let outline = Material::flat([ghost.color[0], ghost.color[1], ghost.color[2], 1.0]);
            let mesh = if ghost.color[3] < 1.0 {
                &mut self.translucent
            } else {
                &mut self.opaque
            };
            for g in &ghost.guiders {
                let h = g.thickness * 0.5;
                mesh.cylinder_in_frame(&g.world_from_guider, g.radius, -h, h, 32, &m);
                // Rim outlines so the ghost reads even where it is faint.
                for z in [-h, h] {
                    let n = 48;
                    for k in 0..n {
                        let a0 = k as f32 / n as f32 * TAU;
                        let a1 = (k + 1) as f32 / n as f32 * TAU;
                        let p = |a: f32| {
                            g.world_from_guider.transform_point(Vec3::new(
                                g.radius * a.cos(),
                                g.radius * a.sin(),
                                z,
                            ))
                        };
                        self.lines.line(p(a0), p(a1), &outline);
                    }
                }
            }
            mesh.polyline_tube(&ghost.backbone_in_world, 0.002, 8, &m);
            for w in ghost.backbone_in_world.windows(2) {
                self.lines.line(w[0], w[1], &outline);
            }
        }
    }

    fn floor(&mut self, scene: &Scene) {
        let f = &scene.floor;
        if f.show_grid && f.spacing > 0.0 && f.half_extent > 0.0 {
            // Light lines: a half-covered line pixel differs from the background by
            // less than the snapshot threshold, so line rasterisation differences
            // between drivers do not count (see `compare`).
            let m = Material::flat([0.78, 0.79, 0.82, 1.0]);
            let n = (f.half_extent / f.spacing).round() as i32;
            let e = n as f32 * f.spacing;
            for i in -n..=n {
                let t = i as f32 * f.spacing;
                self.lines
                    .line(Vec3::new(t, -e, f.z), Vec3::new(t, e, f.z), &m);
                self.lines
                    .line(Vec3::new(-e, t, f.z), Vec3::new(e, t, f.z), &m);
            }
        }
        if f.show_axes && f.axis_length > 0.0 {
            let o = Vec3::new(0.0, 0.0, f.z);
            let r = f.axis_length * 0.02;
            for (dir, col) in [
                (Vec3::X, [0.85, 0.1, 0.1, 1.0]),
                (Vec3::Y, [0.1, 0.7, 0.1, 1.0]),
                (Vec3::Z, [0.1, 0.2, 0.9, 1.0]),
            ] {
                let m = Material::flat(col);
                let tip = o + dir * f.axis_length;
                self.opaque.cylinder(o, tip - dir * r * 4.0, r, 8, &m);
                self.opaque.cone(tip - dir * r * 4.0, tip, r * 2.2, 8, &m);
            }
        }
    }

    fn base(&mut self, scene: &Scene) {
        let b = &scene.base;
        if b.radius <= 0.0 {
            return;
        }
        let m = Material::lit([0.55, 0.57, 0.60, 1.0], 0.3);
        self.opaque
            .cylinder_in_frame(&b.world_from_base, b.radius, -b.thickness, 0.0, 48, &m);
        let hole = Material::lit([0.08, 0.08, 0.09, 1.0], 0.0);
        let up = b.world_from_base.transform_vector(Vec3::Z);
        for &a in &b.hole_angles {
            let c = b.world_from_base.transform_point(Vec3::new(
                b.hole_circle_radius * a.cos(),
                b.hole_circle_radius * a.sin(),
                0.0002,
            ));
            self.opaque.disc(c, up, 0.0018, 12, &hole);
        }
    }

    fn guider(&mut self, g: &GuiderVis) {
        let mut col = rgb8(g.color.unwrap_or_else(|| guider_color(g.index)));
        if g.highlighted {
            for c in col.iter_mut().take(3) {
                *c = (*c * 0.6 + 0.4).min(1.0);
            }
        }
        let m = Material::lit(col, 0.35);
        let h = g.thickness * 0.5;
        self.opaque
            .cylinder_in_frame(&g.world_from_guider, g.radius, -h, h, 48, &m);
        // Holes: dark rings on both faces, slightly proud of the surface.
        let hole = Material::lit([0.06, 0.06, 0.07, 1.0], 0.0);
        let axis = g.world_from_guider.transform_vector(Vec3::Z);
        let eps = 0.0002;
        for (k, &a) in g.hole_angles.iter().enumerate() {
            let r = g.hole_radius_of(k);
            let p = Vec3::new(r * a.cos(), r * a.sin(), 0.0);
            for (z, n) in [(h + eps, axis), (-h - eps, -axis)] {
                let c = g.world_from_guider.transform_point(p + Vec3::Z * z);
                self.opaque.disc(c, n, g.hole_radius * 1.6, 12, &hole);
            }
        }
        if g.highlighted {
            let ring = Material::lit([1.0, 0.85, 0.1, 1.0], 0.5);
            self.opaque.cylinder_in_frame(
                &g.world_from_guider,
                g.radius * 1.12,
                -h * 0.6,
                h * 0.6,
                48,
                &ring,
            );
        }
    }

    fn chamber(&mut self, c: &ChamberVis, scene: &Scene) {
        if c.frames.len() < 2 {
            return;
        }
        // Cumulative arc length of the sample frames.
        let mut cum = Vec::with_capacity(c.frames.len());
        let mut total = 0.0f32;
        cum.push(0.0);
        for w in c.frames.windows(2) {
            total += (w[1].position - w[0].position).length();
            cum.push(total);
        }
        if total <= 1e-9 {
            return;
        }
        let (color, spec) = if scene.locked || c.locked {
            (scene.style.chamber_color_locked, 0.8)
        } else {
            (c.color.unwrap_or(scene.style.chamber_color), 0.25)
        };
        let m = Material::lit(color, spec);
        let seam_col = [color[0] * 0.45, color[1] * 0.45, color[2] * 0.5, color[3]];
        let seam = Material::lit(seam_col, spec);
        let sides = 28u32;
        let corr = c.corrugations.max(1);
        let rings = corr * 8 + 1;
        let half_depth = c.ripple_depth * 0.5;
        let r_mid = c.outer_radius - half_depth;
        let k_wave = TAU * corr as f32 / total;
        let base = self.opaque.base();
        let mut seg = 0usize;
        for j in 0..rings {
            let s = j as f32 / (rings - 1) as f32 * total;
            while seg + 2 < cum.len() && cum[seg + 1] < s {
                seg += 1;
            }
            let len = (cum[seg + 1] - cum[seg]).max(1e-9);
            let t = ((s - cum[seg]) / len).clamp(0.0, 1.0);
            let frame = c.frames[seg].lerp(&c.frames[seg + 1], t);
            let phase = k_wave * s;
            let r = r_mid + half_depth * phase.cos();
            let dr_ds = -half_depth * k_wave * phase.sin();
            let tangent = frame.transform_vector(Vec3::Z);
            for k in 0..=sides {
                let a = k as f32 / sides as f32 * TAU;
                let radial = frame.transform_vector(Vec3::new(a.cos(), a.sin(), 0.0));
                let n = (radial - tangent * dr_ds).normalize();
                let mat = if k == 0 || k == sides { &seam } else { &m };
                self.opaque.push(frame.position + radial * r, n, mat);
            }
        }
        self.opaque.stitch_rings(base, rings, sides);
    }

    fn cable(&mut self, c: &CableVis, scene: &Scene) {
        let st = &scene.style;
        let t = c.tension.max(0.0);
        let r = (st.cable_radius + st.cable_radius_per_newton * t).min(st.cable_radius_max);
        // Saturation from tension: slack cables fade towards grey.
        let full = rgb8(cable_color(c.index));
        let s = if st.cable_tension_full > 0.0 {
            (0.55 + 0.45 * t / st.cable_tension_full).min(1.0)
        } else {
            1.0
        };
        let grey = 0.55;
        let col = [
            grey + (full[0] - grey) * s,
            grey + (full[1] - grey) * s,
            grey + (full[2] - grey) * s,
            1.0,
        ];
        self.opaque
            .polyline_tube(&c.points_in_world, r, 10, &Material::lit(col, 0.4));
    }

    fn arrow(&mut self, a: &ForceArrow) {
        let v = a.force * a.scale;
        let len = v.length();
        if len < 1e-6 {
            return;
        }
        let dir = v / len;
        let cone_len = (len * 0.35).min(0.02);
        let m = Material::lit(a.color, 0.5);
        let neck = a.origin + dir * (len - cone_len);
        self.opaque.cylinder(a.origin, neck, 0.0018, 12, &m);
        self.opaque.cone(neck, a.origin + v, 0.005, 16, &m);
    }
}
