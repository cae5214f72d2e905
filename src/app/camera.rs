//! Camera interaction and picking in the 3D viewport: orbit, pan and zoom of
//! the [`OrbitCamera`], rays through pixels, guider picking and the
//! camera-facing drag plane. Plain math on glam types, no UI.

use glam::{Vec2, Vec3, Vec4Swizzles};

use crate::render::OrbitCamera;

/// A ray `origin + s * direction`, s ≥ 0, in world coordinates (m).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    pub origin: Vec3,
    /// Unit direction.
    pub direction: Vec3,
}

/// Orbit: `delta` in pixels of mouse motion; 0.01 rad per pixel.
pub fn orbit(cam: &mut OrbitCamera, delta: Vec2) {
    cam.yaw -= delta.x * 0.01;
    cam.pitch = (cam.pitch + delta.y * 0.01).clamp(-1.5, 1.5);
}

/// Pan: moves the target in the view plane so the point under the cursor
/// follows it; `delta` in pixels, `viewport_height` in pixels.
pub fn pan(cam: &mut OrbitCamera, delta: Vec2, viewport_height: f32) {
    let (right, up) = view_axes(cam);
    // World metres per pixel at the target's depth.
    let m_per_px = 2.0 * cam.distance * (cam.fov_y * 0.5).tan() / viewport_height.max(1.0);
    cam.target += (-right * delta.x + up * delta.y) * m_per_px;
}

/// Zoom: `steps` > 0 moves closer (10 % per step), kept within 5 cm .. 5 m.
pub fn zoom(cam: &mut OrbitCamera, steps: f32) {
    cam.distance = (cam.distance * 0.9f32.powf(steps)).clamp(0.05, 5.0);
}

/// The camera's right and up unit vectors in world coordinates.
pub fn view_axes(cam: &OrbitCamera) -> (Vec3, Vec3) {
    let forward = (cam.target - cam.eye()).normalize_or(Vec3::X);
    let right = forward.cross(Vec3::Z).normalize_or(Vec3::Y);
    let up = right.cross(forward);
    (right, up)
}

/// The ray through pixel `px` (origin top-left, y down) of a `size` viewport.
pub fn ray_through(cam: &OrbitCamera, px: Vec2, size: Vec2) -> Ray {
    let aspect = size.x / size.y.max(1.0);
    let inv = cam.view_projection(aspect).inverse();
    let ndc = Vec2::new(
        2.0 * px.x / size.x.max(1.0) - 1.0,
        1.0 - 2.0 * px.y / size.y.max(1.0),
    );
    let near = inv * ndc.extend(0.0).extend(1.0);
    let far = inv * ndc.extend(1.0).extend(1.0);
    let near = near.xyz() / near.w;
    let far = far.xyz() / far.w;
    Ray {
        origin: near,
        direction: (far - near).normalize_or(Vec3::NEG_Z),
    }
}

/// Projects a world point to pixels (origin top-left); None behind the eye.
pub fn project(cam: &OrbitCamera, p: Vec3, size: Vec2) -> Option<Vec2> {
    let aspect = size.x / size.y.max(1.0);
    let clip = cam.view_projection(aspect) * p.extend(1.0);
    if clip.w <= 1e-6 {
        return None;
    }
    let ndc = clip.xyz() / clip.w;
    Some(Vec2::new(
        (ndc.x + 1.0) * 0.5 * size.x,
        (1.0 - ndc.y) * 0.5 * size.y,
    ))
}

/// Distance along `ray` to the sphere (centre, radius), if it hits.
pub fn hit_sphere(ray: &Ray, centre: Vec3, radius: f32) -> Option<f32> {
    let oc = ray.origin - centre;
    let b = oc.dot(ray.direction);
    let c = oc.length_squared() - radius * radius;
    let disc = b * b - c;
    if disc < 0.0 {
        return None;
    }
    let s = -b - disc.sqrt();
    let s = if s >= 0.0 { s } else { -b + disc.sqrt() };
    (s >= 0.0).then_some(s)
}

/// The guider (index into `centres`) whose pick sphere of `radius` the ray
/// hits first.
pub fn pick(ray: &Ray, centres: &[Vec3], radius: f32) -> Option<usize> {
    centres
        .iter()
        .enumerate()
        .filter_map(|(i, c)| hit_sphere(ray, *c, radius).map(|s| (i, s)))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(i, _)| i)
}

/// Where the ray meets the camera-facing plane through `point` (the drag
/// plane of a picked guider).
pub fn on_drag_plane(cam: &OrbitCamera, ray: &Ray, point: Vec3) -> Option<Vec3> {
    let normal = (cam.eye() - cam.target).normalize_or(Vec3::X);
    let denom = ray.direction.dot(normal);
    if denom.abs() < 1e-6 {
        return None;
    }
    let s = (point - ray.origin).dot(normal) / denom;
    (s >= 0.0).then(|| ray.origin + ray.direction * s)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cam() -> OrbitCamera {
        OrbitCamera::default()
    }

    #[test]
    fn ray_through_the_projection_of_a_point_passes_through_it() {
        // Reference: project() and ray_through() are inverse maps; the
        // distance of the point from the ray is 0 up to f32 rounding of a
        // 0.5 m scene (1e-5 m).
        let c = cam();
        let size = Vec2::new(800.0, 600.0);
        for p in [
            Vec3::new(0.0, 0.0, 0.28),
            Vec3::new(0.05, -0.03, 0.1),
            Vec3::ZERO,
        ] {
            let px = project(&c, p, size).unwrap();
            let r = ray_through(&c, px, size);
            let d = (p - r.origin).cross(r.direction).length();
            assert!(d < 1e-5, "point {p} is {d} m off its ray");
        }
    }

    #[test]
    fn centre_pixel_ray_points_at_the_target() {
        let c = cam();
        let r = ray_through(&c, Vec2::new(400.0, 300.0), Vec2::new(800.0, 600.0));
        let expected = (c.target - c.eye()).normalize();
        assert!(r.direction.dot(expected) > 1.0 - 1e-6);
    }

    #[test]
    fn pick_returns_the_nearest_hit_guider() {
        let c = cam();
        let size = Vec2::new(640.0, 480.0);
        let centres: Vec<Vec3> = (1..=5)
            .map(|i| Vec3::new(0.0, 0.0, 0.057 * i as f32))
            .collect();
        for (i, p) in centres.iter().enumerate() {
            let px = project(&c, *p, size).unwrap();
            let r = ray_through(&c, px, size);
            assert_eq!(pick(&r, &centres, 0.02), Some(i));
        }
        // A pixel in the corner hits nothing.
        let r = ray_through(&c, Vec2::new(2.0, 2.0), size);
        assert_eq!(pick(&r, &centres, 0.02), None);
    }

    #[test]
    fn drag_plane_faces_the_camera_and_contains_the_point() {
        let c = cam();
        let size = Vec2::new(640.0, 480.0);
        let g = Vec3::new(0.0, 0.0, 0.285);
        let px = project(&c, g, size).unwrap() + Vec2::new(50.0, 0.0);
        let r = ray_through(&c, px, size);
        let p = on_drag_plane(&c, &r, g).unwrap();
        let normal = (c.eye() - c.target).normalize();
        assert!((p - g).dot(normal).abs() < 1e-5, "on the plane");
        // 50 px to the right moves the point along the camera's right axis.
        let (right, _) = view_axes(&c);
        assert!((p - g).dot(right) > 0.0);
    }

    #[test]
    fn orbit_pan_zoom_behave() {
        let mut c = cam();
        let d0 = c.distance;
        zoom(&mut c, 1.0);
        assert!((c.distance - 0.9 * d0).abs() < 1e-6);
        zoom(&mut c, -1000.0);
        assert_eq!(c.distance, 5.0, "zoom is clamped");
        let mut c = cam();
        let y0 = c.yaw;
        orbit(&mut c, Vec2::new(10.0, 1000.0));
        assert!((c.yaw - (y0 - 0.1)).abs() < 1e-6);
        assert_eq!(c.pitch, 1.5, "pitch is clamped");
        // Panning by one viewport height moves the target by the view height
        // at the target's depth: 2 d tan(fov/2).
        let mut c = cam();
        let t0 = c.target;
        pan(&mut c, Vec2::new(0.0, 600.0), 600.0);
        let moved = (c.target - t0).length();
        let expected = 2.0 * c.distance * (c.fov_y * 0.5).tan();
        assert!((moved - expected).abs() < 1e-5, "{moved} vs {expected}");
    }
}
