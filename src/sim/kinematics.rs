//! Kinematics of the SRC-Bot (paper eqs 1-8, in the multibody reading of
//! `docs/model.md`).
//!
//! A segment's coordinates are `[u_x, u_y, ψ, C]`: the bending vector (rad),
//! the twist ψ (rad) and the chord length C (m). The segment bends by
//! θ = |u| in the plane at angle φ = atan2(u_y, u_x): its transform is a
//! rotation by θ about the in-plane axis (-sin φ, cos φ, 0), then a twist by ψ
//! about the new z; its end point in its base frame is
//! C · (sin(θ/2) cos φ, sin(θ/2) sin φ, cos(θ/2)), the chord form of eq 4.
//! Every function here is exact and smooth at θ = 0.

use super::math::{AngleFns, M3, Real, V3, angle_fns, mat_mul, mat_t_vec, mat_vec};
use nalgebra::{Matrix3, Vector3};

/// Number of generalised coordinates per segment in the multibody formulation.
pub const DOF_PER_SEGMENT: usize = 4;

/// Angles of the three cable holes in every guider's frame, rad: 0°, 120°, 240°.
pub const CABLE_ANGLES: [f64; 3] = [
    0.0,
    2.0 * std::f64::consts::PI / 3.0,
    4.0 * std::f64::consts::PI / 3.0,
];

/// Position of cable j's hole in a guider's frame, m, for hole-circle radius r.
pub fn hole(r: f64, j: usize) -> Vector3<f64> {
    let b = CABLE_ANGLES[j];
    Vector3::new(r * b.cos(), r * b.sin(), 0.0)
}

/// One segment's transform and motion subspace, in any scalar.
#[derive(Clone, Copy, Debug)]
pub struct JointKin<T> {
    /// Rotation of the child guider's frame in the parent's: columns are the
    /// child's axes in parent coordinates.
    pub rot: M3<T>,
    /// Child origin in parent coordinates, m.
    pub pos: V3<T>,
    /// Motion subspace: column k is the child's relative spatial velocity
    /// (angular rad/s, then linear m/s, in child coordinates) per unit rate of
    /// coordinate k.
    pub s: [[T; 6]; DOF_PER_SEGMENT],
}

/// Rz(ψ) for any [`Real`]: [`joint`] runs with dual numbers, which
/// nalgebra's `Rotation3::from_axis_angle` cannot take.
fn rot_z<T: Real>(psi: T) -> M3<T> {
    let (s, c) = psi.sin_cos();
    let z = T::c(0.0);
    [[c, -s, z], [s, c, z], [z, z, T::c(1.0)]]
}

/// Rotation by the vector w = (-u_y, u_x, 0) (Rodrigues, with the smooth
/// functions `a` = sin θ/θ and `b` = (1 - cos θ)/θ²).
fn bend_rot<T: Real>(ux: T, uy: T, f: &AngleFns<T>) -> M3<T> {
    let one = T::c(1.0);
    // I + a W + b (w wᵀ - s I), W = [[0,0,ux],[0,0,uy],[-ux,-uy,0]].
    let s = ux * ux + uy * uy;
    [
        [one + f.b * (uy * uy - s), -f.b * ux * uy, f.a * ux],
        [-f.b * ux * uy, one + f.b * (ux * ux - s), f.a * uy],
        [-f.a * ux, -f.a * uy, one - f.b * s],
    ]
}

/// Transform and motion subspace of one segment at coordinates q: the
/// columns of [`joint_parent`] rotated into the child's axes.
pub fn joint<T: Real>(q: [T; 4]) -> JointKin<T> {
    let [ux, uy, psi, chord] = q;
    let p = joint_parent(ux, uy, chord);
    let rot = mat_mul(&p.bend, &rot_z(psi));
    let s = std::array::from_fn(|k| {
        let w = mat_t_vec(&rot, p.ang[k]);
        let v = mat_t_vec(&rot, p.lin[k]);
        [w[0], w[1], w[2], v[0], v[1], v[2]]
    });
    JointKin { rot, pos: p.pos, s }
}

/// A segment's bending rotation and motion subspace in its parent's axes.
/// In those axes nothing depends on the twist ψ: the rotation is
/// `bend · Rz(ψ)` and ψ only turns the child about its own z, which the
/// bend maps to `bend e_z`.
#[derive(Clone, Copy, Debug)]
pub struct JointParent<T> {
    /// Rotation by the bending vector alone (the rotation is this times Rz(ψ)).
    pub bend: M3<T>,
    /// Child origin in parent coordinates, m.
    pub pos: V3<T>,
    /// Column k of the motion subspace in parent axes: the child's angular
    /// velocity (rad/s) per unit rate of coordinate k of `[u_x, u_y, ψ, C]`.
    pub ang: [V3<T>; DOF_PER_SEGMENT],
    /// Column k: the velocity of the child's origin (m/s) per unit rate.
    pub lin: [V3<T>; DOF_PER_SEGMENT],
}

/// [`JointParent`] at bending (u_x, u_y) and chord C (the twist does not
/// enter). The same quantities as [`joint`], rotated into the parent's axes:
/// `ang_k = R S_ω,k`, `lin_k = R S_v,k` with R the joint rotation.
#[inline]
pub fn joint_parent<T: Real>(ux: T, uy: T, chord: T) -> JointParent<T> {
    let z = T::c(0.0);
    let one = T::c(1.0);
    let two = T::c(2.0);
    let s2 = ux * ux + uy * uy;
    let f = angle_fns(s2);
    let bend = bend_rot(ux, uy, &f);
    let pos = [chord * ux * f.k, chord * uy * f.k, chord * f.h];
    // The bend's angular velocity in parent axes is bend · Jr(w) ẇ.
    let jr_ex = [one - f.c * ux * ux, -f.c * ux * uy, f.b * ux];
    let jr_ey = [-f.c * ux * uy, one - f.c * uy * uy, f.b * uy];
    let a_ux = mat_vec(&bend, jr_ey);
    let a_uy = mat_vec(&bend, [-jr_ex[0], -jr_ex[1], -jr_ex[2]]);
    let a_psi = [bend[0][2], bend[1][2], bend[2][2]];
    let dh = -f.k * T::c(0.25);
    let dp_ux = [
        chord * (f.k + two * ux * ux * f.dk),
        chord * two * ux * uy * f.dk,
        chord * two * ux * dh,
    ];
    let dp_uy = [
        chord * two * ux * uy * f.dk,
        chord * (f.k + two * uy * uy * f.dk),
        chord * two * uy * dh,
    ];
    let dp_c = [ux * f.k, uy * f.k, f.h];
    JointParent {
        bend,
        pos,
        ang: [a_ux, a_uy, a_psi, [z, z, z]],
        lin: [dp_ux, dp_uy, [z, z, z], dp_c],
    }
}

/// Bending angle θ = |u| (rad) and bending-plane direction φ = atan2(u_y, u_x)
/// (rad, 0 at θ = 0) of a segment.
pub fn bend_angle_plane(ux: f64, uy: f64) -> (f64, f64) {
    let th = (ux * ux + uy * uy).sqrt();
    let phi = if th > 0.0 { uy.atan2(ux) } else { 0.0 };
    (th, phi)
}

/// Arc length L = C · (θ/2) / sin(θ/2), m, of a segment of chord C bent by θ.
pub fn arc_length(chord: f64, theta: f64) -> f64 {
    chord * super::math::arc_over_chord(theta)
}

/// Pose of a point along segment i's centreline at fraction σ ∈ [0, 1] of its
/// arc, in the segment's base frame: a constant-curvature sub-arc with bending
/// σu and twist σψ.
pub fn segment_point(q: [f64; 4], sigma: f64) -> (Matrix3<f64>, Vector3<f64>) {
    let [ux, uy, psi, chord] = q;
    let th = (ux * ux + uy * uy).sqrt();
    let arc = arc_length(chord, th);
    let sub = [sigma * ux, sigma * uy, sigma * psi, 0.0];
    let f = angle_fns(sub[0] * sub[0] + sub[1] * sub[1]);
    // Chord of the sub-arc: σ L · sinc(σθ/2) = σ L · 2 k(σ²θ²).
    let c = sigma * arc * 2.0 * f.k;
    let jk = joint([sub[0], sub[1], sub[2], c]);
    (m3_to_na(&jk.rot), v3_to_na(jk.pos))
}

/// Convert a row-major 3x3 to nalgebra.
pub fn m3_to_na(m: &M3<f64>) -> Matrix3<f64> {
    Matrix3::new(
        m[0][0], m[0][1], m[0][2], m[1][0], m[1][1], m[1][2], m[2][0], m[2][1], m[2][2],
    )
}

/// Convert a 3-array to nalgebra.
pub fn v3_to_na(v: V3<f64>) -> Vector3<f64> {
    Vector3::new(v[0], v[1], v[2])
}

/// Constant-curvature shape (eq 1): tip position of an arc of length L, bent
/// by θ in the plane at angle φ, m. Exact at θ = 0.
pub fn constant_curvature_tip(length: f64, theta: f64, phi: f64) -> Vector3<f64> {
    let f = angle_fns(theta * theta);
    // L/θ (1 - cos θ) = L θ b,  L/θ sin θ = L a.
    let r = length * theta * f.b;
    Vector3::new(r * phi.cos(), r * phi.sin(), length * f.a)
}

/// Driven kinematics of eq 8 with the sign of `docs/model.md` (a pulled cable
/// shortens) and cable k at angle β_k = 0°, 120°, 240°:
/// L_dk = L_v - (D_c/2) θ_v cos(φ_v - β_k), m.
pub fn cable_lengths_eq8(theta_v: f64, phi_v: f64, length_v: f64, dc: f64) -> [f64; 3] {
    let r = dc / 2.0;
    let mut out = [0.0; 3];
    for (k, o) in out.iter_mut().enumerate() {
        *o = length_v - r * theta_v * (phi_v - CABLE_ANGLES[k]).cos();
    }
    out
}

/// Jacobian J_d of eq 34: rows (θ_v, φ_v, L_v), column k = ∂L_dk/∂(θ_v, φ_v, L_v).
/// `generalised = -J_d · F` gives (τ_θ, τ_φ, f_L) for cable forces F (N).
pub fn jacobian_eq34(theta_v: f64, phi_v: f64, dc: f64) -> Matrix3<f64> {
    let r = dc / 2.0;
    let mut j = Matrix3::zeros();
    for k in 0..3 {
        let a = phi_v - CABLE_ANGLES[k];
        j[(0, k)] = -r * a.cos();
        j[(1, k)] = r * theta_v * a.sin();
        j[(2, k)] = 1.0;
    }
    j
}

/// Errors of the inverse driven statics.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum Eq35Error {
    /// J_d is singular (θ_v = 0: the straight pose): eq 35 has no inverse.
    #[error("J_d is singular at θ_v = {theta_v} rad (|det| = {det:e}): eq 35 has no inverse here")]
    Singular { theta_v: f64, det: f64 },
}

/// Eq 35 where it exists: the cable forces F (N) that produce the generalised
/// forces (τ_θ N·m, τ_φ N·m, f_L N) with `generalised = -J_d F`. The result may
/// contain negative (impossible) tensions; see [`cable_forces_nonnegative`].
pub fn inverse_eq35(
    theta_v: f64,
    phi_v: f64,
    dc: f64,
    generalised: [f64; 3],
) -> Result<[f64; 3], Eq35Error> {
    let j = jacobian_eq34(theta_v, phi_v, dc);
    let det = j.determinant();
    let scale = (dc / 2.0).powi(2) * theta_v.abs().max(1e-300);
    if det.abs() <= 1e-12 * scale.max(1e-300) || theta_v.abs() < 1e-9 {
        return Err(Eq35Error::Singular { theta_v, det });
    }
    let inv = j
        .try_inverse()
        .ok_or(Eq35Error::Singular { theta_v, det })?;
    let f = -(inv * Vector3::from(generalised));
    Ok([f.x, f.y, f.z])
}

/// The cable forces F ≥ `pretension` (N) whose generalised forces `-J_d F` are
/// closest (least squares) to the requested ones: the feasible form of eq 35,
/// defined at every pose including θ_v = 0. Solved exactly over the 8 active
/// sets of the three bounds.
pub fn cable_forces_nonnegative(
    theta_v: f64,
    phi_v: f64,
    dc: f64,
    generalised: [f64; 3],
    pretension: f64,
) -> [f64; 3] {
    let a = -jacobian_eq34(theta_v, phi_v, dc);
    let b = Vector3::from(generalised);
    let mut best = [pretension; 3];
    let mut best_cost = f64::INFINITY;
    for mask in 0u8..8 {
        // Variables in `mask` are free, the others sit at the pretension.
        let free: Vec<usize> = (0..3).filter(|k| mask & (1 << k) != 0).collect();
        let mut f = Vector3::repeat(pretension);
        if !free.is_empty() {
            let rhs = b - a * f;
            let af = nalgebra::DMatrix::from_fn(3, free.len(), |r, c| a[(r, free[c])]);
            let ata = af.transpose() * &af;
            let atb = af.transpose() * nalgebra::DVector::from_column_slice(rhs.as_slice());
            let Some(chol) = ata.clone().cholesky() else {
                continue;
            };
            let x = chol.solve(&atb);
            for (c, &k) in free.iter().enumerate() {
                f[k] += x[c];
            }
        }
        if f.iter().any(|&v| v < pretension - 1e-12) {
            continue;
        }
        let cost = (a * f - b).norm_squared();
        if cost < best_cost - 1e-15 {
            best_cost = cost;
            best = [f.x, f.y, f.z];
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::math::Dual;

    /// S's columns are the derivatives of the pose: compare the linear part
    /// with a central difference of the position (step 1e-6, error ~1e-11),
    /// including at the straight pose.
    #[test]
    fn motion_subspace_matches_finite_differences() {
        for q in [
            [0.0, 0.0, 0.0, 0.057],
            [0.3, -0.2, 0.1, 0.055],
            [1e-4, 2e-4, -0.3, 0.06],
        ] {
            let jk = joint(q);
            let e = m3_to_na(&jk.rot);
            for k in 0..4 {
                let h = 1e-6;
                let mut qp = q;
                let mut qm = q;
                qp[k] += h;
                qm[k] -= h;
                let dp = (v3_to_na(joint(qp).pos) - v3_to_na(joint(qm).pos)) / (2.0 * h);
                let v = e.transpose() * dp;
                for r in 0..3 {
                    assert!((v[r] - jk.s[k][3 + r]).abs() < 1e-8, "q={q:?} k={k}");
                }
                // Angular: Eᵀ dE/dq = [ω]×.
                let de = (m3_to_na(&joint(qp).rot) - m3_to_na(&joint(qm).rot)) / (2.0 * h);
                let w = e.transpose() * de;
                let omega = [w[(2, 1)], w[(0, 2)], w[(1, 0)]];
                for r in 0..3 {
                    assert!((omega[r] - jk.s[k][r]).abs() < 1e-8, "q={q:?} k={k}");
                }
            }
        }
    }

    /// The dual evaluation gives the same value as the f64 one.
    #[test]
    fn dual_and_real_agree() {
        let q = [0.2, 0.1, 0.05, 0.056];
        let d = joint(q.map(|x| Dual::new(x, 1.0)));
        let r = joint(q);
        for i in 0..3 {
            assert_eq!(d.pos[i].a, r.pos[i]);
        }
    }

    /// Eq 1 at small angle tends to the straight line; at θ = π/2 the tip of a
    /// quarter circle of length L is at (2L/π, 0, 2L/π).
    #[test]
    fn constant_curvature_closed_form() {
        let l = 0.285;
        let p = constant_curvature_tip(l, std::f64::consts::FRAC_PI_2, 0.0);
        let r = 2.0 * l / std::f64::consts::PI;
        assert!((p.x - r).abs() < 1e-15 && (p.z - r).abs() < 1e-15);
        let p0 = constant_curvature_tip(l, 0.0, 1.0);
        assert_eq!(p0, Vector3::new(0.0, 0.0, l));
    }

    /// The feasible inverse reproduces a feasible request exactly, and never
    /// returns a tension below the pretension.
    #[test]
    fn nonnegative_inverse() {
        let (th, ph, dc) = (0.4, 0.3, 0.04);
        let f = [3.0, 7.0, 1.5];
        let g = -(jacobian_eq34(th, ph, dc) * Vector3::from(f));
        let back = cable_forces_nonnegative(th, ph, dc, [g.x, g.y, g.z], 0.5);
        for k in 0..3 {
            assert!((back[k] - f[k]).abs() < 1e-9);
        }
        let exact = inverse_eq35(th, ph, dc, [g.x, g.y, g.z]).unwrap();
        for k in 0..3 {
            assert!((exact[k] - f[k]).abs() < 1e-9);
        }
        // An impossible request (pushing): clamped at the pretension.
        let back = cable_forces_nonnegative(th, ph, dc, [-g.x, -g.y, -g.z], 0.5);
        assert!(back.iter().all(|&v| v >= 0.5 - 1e-12));
        assert!(matches!(
            inverse_eq35(0.0, 0.0, dc, [0.1, 0.0, -1.0]),
            Err(Eq35Error::Singular { .. })
        ));
    }
}
