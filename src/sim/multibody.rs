//! The multibody formulation (`notes/model.md`): a Lagrangian chain of n
//! guiders, each joined to the one below by a four-coordinate joint
//! `[u_x, u_y, ψ, C]`, solved in O(n) with Featherstone's articulated-body
//! algorithm (ABA).
//!
//! Spatial vectors are `[angular; linear]` in the body's own frame, whose origin
//! is the guider's centre (= its centre of mass). Body 0 is the fixed base.

use super::kinematics::{self, DOF_PER_SEGMENT as D, JointKin};
use super::math::Dual;
use nalgebra::{Matrix3, Matrix4, Matrix6, Matrix6x4, Vector3, Vector4, Vector6};

/// Per-segment constants of the joint springs and dampers.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointConsts {
    /// Spring rates of (u_x, u_y, ψ, C): EI/L0, EI/L0, GA/L0 (N·m/rad), K (N/m).
    pub k: [f64; 4],
    /// Damping of (u_x, u_y, ψ, C): dθ, dθ, dφ (N·m·s/rad), dL (N·s/m).
    pub d: [f64; 4],
    /// Rest coordinates: straight, natural length: (0, 0, 0, L0).
    pub q0: [f64; 4],
}

/// Constants the ABA needs, derived once from the parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct MbConsts {
    pub n: usize,
    pub mass: f64,
    /// Rotational inertia about the centre in the guider frame, kg·m².
    pub inertia: Matrix3<f64>,
    pub joint: JointConsts,
    pub hole_radius: f64,
    pub friction: f64,
    pub gravity: Vector3<f64>,
    pub lock_factor: f64,
    /// Extra point mass at each guider's centre, kg (index 0 = guider 1);
    /// empty when there is none (`effects.payload_mass`).
    pub extra_mass: Vec<f64>,
    /// Bending hardening k3, N·m/rad³ (`effects.cubic_stiffness`; 0 = off).
    pub cubic: f64,
    /// Direction-dependent capstan coefficient μ (`effects.coulomb_friction`;
    /// 0 = off).
    pub coulomb: f64,
}

/// Forces acting during one step, resolved from the inputs.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Loads {
    /// Motor forces F1..F3 pulling the cables, N (≥ 0).
    pub motor: [f64; 3],
    /// External force on each guider's centre, world frame, N (index 0 = guider 1).
    pub external: Vec<Vector3<f64>>,
    /// For each segment, the pose it is locked to, if locked.
    pub locks: Vec<Option<[f64; 4]>>,
}

/// Scratch space of one body (not part of the state).
#[derive(Clone, Debug)]
struct Body {
    jk: JointKin<f64>,
    /// Motion transform parent → this body.
    x: Matrix6<f64>,
    s: Matrix6x4<f64>,
    /// Velocity-product acceleration c = Ṡq̇ + V × v_J.
    c: Vector6<f64>,
    vel: Vector6<f64>,
    rot_world: Matrix3<f64>,
    pos_world: Vector3<f64>,
    ia: Matrix6<f64>,
    pa: Vector6<f64>,
    u: Matrix6x4<f64>,
    dinv: Matrix4<f64>,
    uu: Vector4<f64>,
    acc: Vector6<f64>,
    /// Tension of the three cables in the span below this guider, N.
    tension: [f64; 3],
    /// Lengths of the three spans below this guider, m.
    span_len: [f64; 3],
    /// Gradients of those lengths in this joint's coordinates.
    span_grad: [[f64; 4]; 3],
}

impl Default for Body {
    fn default() -> Self {
        Self {
            jk: kinematics::joint([0.0, 0.0, 0.0, 1.0]),
            x: Matrix6::identity(),
            s: Matrix6x4::zeros(),
            c: Vector6::zeros(),
            vel: Vector6::zeros(),
            rot_world: Matrix3::identity(),
            pos_world: Vector3::zeros(),
            ia: Matrix6::zeros(),
            pa: Vector6::zeros(),
            u: Matrix6x4::zeros(),
            dinv: Matrix4::identity(),
            uu: Vector4::zeros(),
            acc: Vector6::zeros(),
            tension: [0.0; 3],
            span_len: [0.0; 3],
            span_grad: [[0.0; 4]; 3],
        }
    }
}

/// Factors of the Rosenbrock-W matrix of one body, kept apart from the
/// kinematics scratch so that evaluations between factor and solve do not
/// overwrite them.
#[derive(Clone, Debug)]
struct WFactor {
    x: Matrix6<f64>,
    s: Matrix6x4<f64>,
    u: Matrix6x4<f64>,
    dinv: Matrix4<f64>,
}

/// Scratch space of the multibody formulation, reused across steps.
#[derive(Clone, Debug)]
pub struct MbWorkspace {
    bodies: Vec<Body>,
    wf: Vec<WFactor>,
}

#[inline]
fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

#[inline]
fn ang(v: &Vector6<f64>) -> Vector3<f64> {
    Vector3::new(v[0], v[1], v[2])
}

#[inline]
fn lin(v: &Vector6<f64>) -> Vector3<f64> {
    Vector3::new(v[3], v[4], v[5])
}

#[inline]
fn join(a: Vector3<f64>, l: Vector3<f64>) -> Vector6<f64> {
    Vector6::new(a.x, a.y, a.z, l.x, l.y, l.z)
}

/// Motion-vector cross product v ×m m.
#[inline]
fn cross_m(v: &Vector6<f64>, m: &Vector6<f64>) -> Vector6<f64> {
    let (w, u) = (ang(v), lin(v));
    join(w.cross(&ang(m)), w.cross(&lin(m)) + u.cross(&ang(m)))
}

/// Force-vector cross product v ×f f.
#[inline]
fn cross_f(v: &Vector6<f64>, f: &Vector6<f64>) -> Vector6<f64> {
    let (w, u) = (ang(v), lin(v));
    join(w.cross(&ang(f)) + u.cross(&lin(f)), w.cross(&lin(f)))
}

/// The articulated inertia a body passes to its parent, Iᴬ − U D⁻¹ Uᵀ
/// (U = Iᴬ S, D = Sᵀ U), made exactly symmetric.
///
/// The formula is a projection only for a symmetric Iᴬ: for a non-symmetric
/// one the correct form is Iᴬ − (Iᴬ S) D⁻¹ (Sᵀ Iᴬ), and with U Uᵀ the
/// antisymmetric part of the rounding errors is not projected out but grows
/// from body to body (about 3 to 6 times per body for these joints). From
/// about 20 guiders on it reached the size of the articulated inertia itself,
/// and the accelerations were wrong by orders of magnitude (and not
/// energy-conserving): long chains diverged however small the step.
/// Symmetrising each body's contribution removes that error before it is
/// passed on.
#[inline]
fn projected_inertia(ia: &Matrix6<f64>, u: &Matrix6x4<f64>, dinv: &Matrix4<f64>) -> Matrix6<f64> {
    let m = ia - u * dinv * u.transpose();
    (m + m.transpose()) * 0.5
}

impl MbConsts {
    /// Spatial inertia (about the centre of mass, which is the body origin)
    /// times a motion vector.
    #[inline]
    fn inertia_mul(&self, v: &Vector6<f64>) -> Vector6<f64> {
        join(self.inertia * ang(v), lin(v) * self.mass)
    }

    fn inertia6(&self) -> Matrix6<f64> {
        let mut m = Matrix6::zeros();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.inertia);
        for i in 3..6 {
            m[(i, i)] = self.mass;
        }
        m
    }

    /// Mass of guider i (0-based body index) with its payload, kg.
    #[inline]
    pub fn mass_of(&self, i: usize) -> f64 {
        match self.extra_mass.get(i) {
            Some(m) => self.mass + m,
            None => self.mass,
        }
    }

    /// [`Self::inertia_mul`] for body i, payload included.
    #[inline]
    fn inertia_mul_of(&self, i: usize, v: &Vector6<f64>) -> Vector6<f64> {
        if self.extra_mass.is_empty() {
            return self.inertia_mul(v);
        }
        join(self.inertia * ang(v), lin(v) * self.mass_of(i))
    }

    /// [`Self::inertia6`] for body i, payload included.
    fn inertia6_of(&self, i: usize, base: &Matrix6<f64>) -> Matrix6<f64> {
        if self.extra_mass.is_empty() {
            return *base;
        }
        let mut m = *base;
        for k in 3..6 {
            m[(k, k)] = self.mass_of(i);
        }
        m
    }

    /// Spring and damper rates of segment i (locks add theirs).
    #[inline]
    pub fn rates(&self, lock: &Option<[f64; 4]>) -> ([f64; 4], [f64; 4]) {
        let j = &self.joint;
        match lock {
            None => (j.k, j.d),
            Some(_) => {
                let f = 1.0 + self.lock_factor;
                (j.k.map(|k| k * f), j.d.map(|d| d * f))
            }
        }
    }
}

impl MbWorkspace {
    pub fn new(n: usize) -> Self {
        Self {
            bodies: vec![Body::default(); n],
            wf: vec![
                WFactor {
                    x: Matrix6::identity(),
                    s: Matrix6x4::zeros(),
                    u: Matrix6x4::zeros(),
                    dinv: Matrix4::zeros(),
                };
                n
            ],
        }
    }

    /// Forward kinematics and velocities at (q, v): joint transforms, motion
    /// subspaces, velocity-product terms, world poses.
    pub fn kinematics(&mut self, q: &[f64], v: &[f64]) {
        let mut parent_vel = Vector6::zeros();
        let mut parent_rot = Matrix3::identity();
        let mut parent_pos = Vector3::zeros();
        for (i, b) in self.bodies.iter_mut().enumerate() {
            let qi = &q[D * i..D * i + D];
            let vi = &v[D * i..D * i + D];
            // One dual evaluation at q + ε q̇ gives S and its derivative along q̇.
            let qd = [0, 1, 2, 3].map(|k| Dual::new(qi[k], vi[k]));
            let jd = kinematics::joint(qd);
            let jk = JointKin {
                rot: jd.rot.map(|r| r.map(|x| x.a)),
                pos: jd.pos.map(|x| x.a),
                s: jd.s.map(|c| c.map(|x| x.a)),
            };
            let e = kinematics::m3_to_na(&jk.rot);
            let p = kinematics::v3_to_na(jk.pos);
            let et = e.transpose();
            let mut x = Matrix6::zeros();
            x.fixed_view_mut::<3, 3>(0, 0).copy_from(&et);
            x.fixed_view_mut::<3, 3>(3, 3).copy_from(&et);
            x.fixed_view_mut::<3, 3>(3, 0).copy_from(&(-et * skew(&p)));
            let mut s = Matrix6x4::zeros();
            let mut sdot_qd = Vector6::zeros();
            for k in 0..D {
                for r in 0..6 {
                    s[(r, k)] = jd.s[k][r].a;
                    sdot_qd[r] += jd.s[k][r].b * vi[k];
                }
            }
            let vj = s * Vector4::new(vi[0], vi[1], vi[2], vi[3]);
            let vel = x * parent_vel + vj;
            b.c = sdot_qd + cross_m(&vel, &vj);
            b.vel = vel;
            b.x = x;
            b.s = s;
            b.rot_world = parent_rot * e;
            b.pos_world = parent_pos + parent_rot * p;
            b.jk = jk;
            parent_vel = vel;
            parent_rot = b.rot_world;
            parent_pos = b.pos_world;
        }
    }

    /// Cable tensions span by span (eq 36-37 applied span by span, see
    /// `notes/model.md`) and the generalised cable forces added into `tau`.
    fn cable_forces(
        &mut self,
        c: &MbConsts,
        q: &[f64],
        v: &[f64],
        motor: &[f64; 3],
        tau: &mut [f64],
    ) {
        if c.coulomb > 0.0 {
            self.cable_forces_capstan(c, q, v, motor, tau);
            return;
        }
        let n = self.bodies.len();
        let eta = c.friction;
        let theta_of = |i: usize| (q[D * i] * q[D * i] + q[D * i + 1] * q[D * i + 1]).sqrt();
        let mut t = [0.0; 3];
        for j in 0..3 {
            // Edge at the base exit, segment 1's angle (eq 37's first factor).
            t[j] = motor[j].max(0.0) * (1.0 - eta * (theta_of(0) / 2.0).sin());
        }
        for i in 0..n {
            if i > 0 {
                // Two edges at guider i (between spans i and i+1, 1-based):
                // entry with segment i's angle, exit with segment i+1's.
                let f = (1.0 - eta * (theta_of(i - 1) / 2.0).sin())
                    * (1.0 - eta * (theta_of(i) / 2.0).sin());
                for tj in t.iter_mut() {
                    *tj *= f;
                }
            }
            let b = &mut self.bodies[i];
            b.tension = t;
            for j in 0..3 {
                let (len, g) = kinematics::span_length_and_gradient(&b.jk, c.hole_radius, j);
                b.span_len[j] = len;
                for k in 0..D {
                    tau[D * i + k] -= t[j] * g[k];
                }
            }
        }
    }

    /// [`Self::cable_forces`] with the direction-dependent capstan friction of
    /// `effects.coulomb_friction` (see [`crate::sim::effects::Effects`]) on top
    /// of eq 37: at the hole below span i the cable wraps by
    /// α = θ_{i-1}/2 + θ_i/2 (θ_0/2 at the base) and slides toward the motor
    /// at w = -d/dt (length of the cable above that hole).
    fn cable_forces_capstan(
        &mut self,
        c: &MbConsts,
        q: &[f64],
        v: &[f64],
        motor: &[f64; 3],
        tau: &mut [f64],
    ) {
        let n = self.bodies.len();
        let eta = c.friction;
        let theta_of = |i: usize| (q[D * i] * q[D * i] + q[D * i + 1] * q[D * i + 1]).sqrt();
        // Span lengths, gradients and rates.
        let mut rate = vec![[0.0; 3]; n];
        for i in 0..n {
            let b = &mut self.bodies[i];
            for j in 0..3 {
                let (len, g) = kinematics::span_length_and_gradient(&b.jk, c.hole_radius, j);
                b.span_len[j] = len;
                b.span_grad[j] = g;
                rate[i][j] = (0..D)
                    .map(|k| g[k] * v.get(D * i + k).copied().unwrap_or(0.0))
                    .sum();
            }
        }
        // Rate of the cable length above each hole (hole i is below span i).
        let mut above = vec![[0.0; 3]; n];
        let mut acc = [0.0; 3];
        for i in (0..n).rev() {
            for j in 0..3 {
                acc[j] += rate[i][j];
            }
            above[i] = acc;
        }
        let mut t = motor.map(|f| f.max(0.0));
        for i in 0..n {
            let (alpha, eta_f) = if i == 0 {
                let a = theta_of(0) / 2.0;
                (a, 1.0 - eta * a.sin())
            } else {
                let (a0, a1) = (theta_of(i - 1) / 2.0, theta_of(i) / 2.0);
                (a0 + a1, (1.0 - eta * a0.sin()) * (1.0 - eta * a1.sin()))
            };
            for j in 0..3 {
                let w = -above[i][j];
                t[j] *= eta_f
                    * (-c.coulomb * alpha * (w / super::effects::COULOMB_SLIP_SPEED).tanh()).exp();
            }
            let b = &mut self.bodies[i];
            b.tension = t;
            for j in 0..3 {
                let g = b.span_grad[j];
                for k in 0..D {
                    tau[D * i + k] -= t[j] * g[k];
                }
            }
        }
    }

    /// Joint torques of springs, dampers and locks, added into `tau`.
    fn joint_forces(
        c: &MbConsts,
        q: &[f64],
        v: &[f64],
        locks: &[Option<[f64; 4]>],
        tau: &mut [f64],
    ) {
        let j = &c.joint;
        for i in 0..q.len() / D {
            let lock = locks.get(i).copied().flatten();
            for k in 0..D {
                let idx = D * i + k;
                tau[idx] -= j.k[k] * (q[idx] - j.q0[k]) + j.d[k] * v[idx];
                if let Some(l) = lock {
                    tau[idx] -= c.lock_factor * (j.k[k] * (q[idx] - l[k]) + j.d[k] * v[idx]);
                }
            }
            if c.cubic != 0.0 {
                let (ux, uy) = (q[D * i], q[D * i + 1]);
                let s = ux * ux + uy * uy;
                tau[D * i] -= c.cubic * s * ux;
                tau[D * i + 1] -= c.cubic * s * uy;
            }
        }
    }

    /// Forward dynamics: q̈ at (q, v) under the loads. Calls `kinematics`.
    pub fn accel(
        &mut self,
        c: &MbConsts,
        q: &[f64],
        v: &[f64],
        loads: &Loads,
        tau: &mut [f64],
        qdd: &mut [f64],
    ) {
        self.kinematics(q, v);
        tau.iter_mut().for_each(|x| *x = 0.0);
        Self::joint_forces(c, q, v, &loads.locks, tau);
        self.cable_forces(c, q, v, &loads.motor, tau);
        let i6 = c.inertia6();
        // Bias forces: V ×f I V minus gravity and external forces (body frame).
        for (i, b) in self.bodies.iter_mut().enumerate() {
            let rt = b.rot_world.transpose();
            let mut fext = rt * (c.gravity * c.mass_of(i));
            if let Some(f) = loads.external.get(i) {
                fext += rt * f;
            }
            b.pa = cross_f(&b.vel, &c.inertia_mul_of(i, &b.vel)) - join(Vector3::zeros(), fext);
            b.ia = c.inertia6_of(i, &i6);
        }
        self.backward(tau);
        self.forward(qdd);
    }

    /// ABA backward pass: articulated inertias and bias forces, with the
    /// velocity-product terms.
    fn backward(&mut self, tau: &[f64]) {
        let n = self.bodies.len();
        for i in (0..n).rev() {
            let (lower, upper) = self.bodies.split_at_mut(i);
            let b = &mut upper[0];
            let ti = Vector4::new(tau[D * i], tau[D * i + 1], tau[D * i + 2], tau[D * i + 3]);
            let u = b.ia * b.s;
            let d = b.s.transpose() * u;
            let dinv = d.try_inverse().unwrap_or_else(Matrix4::zeros);
            let uu = ti - b.s.transpose() * b.pa;
            b.u = u;
            b.dinv = dinv;
            b.uu = uu;
            if i > 0 {
                let ia = projected_inertia(&b.ia, &u, &dinv);
                let pa = b.pa + u * (dinv * uu) + ia * b.c;
                let xt = b.x.transpose();
                let parent = &mut lower[i - 1];
                parent.ia += xt * ia * b.x;
                parent.pa += xt * pa;
            }
        }
    }

    /// ABA forward pass: joint accelerations into `qdd`.
    fn forward(&mut self, qdd: &mut [f64]) {
        let mut parent_acc = Vector6::zeros();
        for (i, b) in self.bodies.iter_mut().enumerate() {
            let a = b.x * parent_acc + b.c;
            let x = b.dinv * (b.uu - b.u.transpose() * a);
            for k in 0..D {
                qdd[D * i + k] = x[k];
            }
            b.acc = a + b.s * x;
            parent_acc = b.acc;
        }
    }

    /// Factor W = M(q) + diag(arm) at the q of the last `kinematics` call:
    /// articulated inertias with armature (the `M + γhD + γ²h²K` of the
    /// Rosenbrock-W step).
    pub fn factor_w(&mut self, c: &MbConsts, arm: &[Matrix4<f64>]) {
        let i6 = c.inertia6();
        let n = self.bodies.len();
        let mut child: Option<Matrix6<f64>> = None;
        for i in (0..n).rev() {
            let b = &self.bodies[i];
            let mut ia = c.inertia6_of(i, &i6);
            if let Some(ch) = child {
                ia += ch;
            }
            let u = ia * b.s;
            let d = b.s.transpose() * u + arm[i];
            let dinv = d.try_inverse().unwrap_or_else(Matrix4::zeros);
            let ia_a = projected_inertia(&ia, &u, &dinv);
            child = Some(b.x.transpose() * ia_a * b.x);
            self.wf[i] = WFactor {
                x: b.x,
                s: b.s,
                u,
                dinv,
            };
        }
    }

    /// Solve W x = rhs in place with the factors of the last `factor_w`.
    pub fn solve_w(&self, rhs: &mut [f64]) {
        let n = self.wf.len();
        let mut child_pa = Vector6::zeros();
        // Backward: u_i = rhs_i - S_iᵀ p_i, p_parent = Xᵀ (p_i + U D⁻¹ u_i).
        for i in (0..n).rev() {
            let w = &self.wf[i];
            let ti = Vector4::new(rhs[D * i], rhs[D * i + 1], rhs[D * i + 2], rhs[D * i + 3]);
            let ui = ti - w.s.transpose() * child_pa;
            for k in 0..D {
                rhs[D * i + k] = ui[k];
            }
            child_pa = w.x.transpose() * (child_pa + w.u * (w.dinv * ui));
        }
        // Forward: x_i = D⁻¹ (u_i - Uᵀ X a_parent), a_i = X a_parent + S x_i.
        let mut parent_acc = Vector6::zeros();
        for i in 0..n {
            let w = &self.wf[i];
            let a = w.x * parent_acc;
            let ui = Vector4::new(rhs[D * i], rhs[D * i + 1], rhs[D * i + 2], rhs[D * i + 3]);
            let x = w.dinv * (ui - w.u.transpose() * a);
            for k in 0..D {
                rhs[D * i + k] = x[k];
            }
            parent_acc = a + w.s * x;
        }
    }

    /// World pose of guider i (0-based body index): rotation, position (m).
    pub fn pose(&self, i: usize) -> (Matrix3<f64>, Vector3<f64>) {
        (self.bodies[i].rot_world, self.bodies[i].pos_world)
    }

    /// Spatial velocity of guider i in its own frame (rad/s, m/s).
    pub fn velocity(&self, i: usize) -> Vector6<f64> {
        self.bodies[i].vel
    }

    /// Span tensions (N) and lengths (m) below guider i, after `accel`.
    pub fn spans(&self, i: usize) -> ([f64; 3], [f64; 3]) {
        (self.bodies[i].tension, self.bodies[i].span_len)
    }

    /// Kinetic energy, J, at the velocities of the last `kinematics` call.
    pub fn kinetic_energy(&self, c: &MbConsts) -> f64 {
        self.bodies
            .iter()
            .enumerate()
            .map(|(i, b)| 0.5 * b.vel.dot(&c.inertia_mul_of(i, &b.vel)))
            .sum()
    }

    /// Generalised gravity and external forces Σ J_vᵀ F at the q of the last
    /// `kinematics` call (velocities ignored), added into `tau`: the recursive
    /// Newton-Euler pass with zero velocity and acceleration.
    pub fn static_loads(&self, c: &MbConsts, external: &[Vector3<f64>], tau: &mut [f64]) {
        let mut f_child = Vector6::zeros();
        for i in (0..self.bodies.len()).rev() {
            let b = &self.bodies[i];
            let rt = b.rot_world.transpose();
            let mut fext = rt * (c.gravity * c.mass_of(i));
            if let Some(f) = external.get(i) {
                fext += rt * f;
            }
            let f = join(Vector3::zeros(), fext) + f_child;
            let g = b.s.transpose() * f;
            for k in 0..D {
                tau[D * i + k] += g[k];
            }
            f_child = b.x.transpose() * f;
        }
    }

    /// Joint, cable and lock forces (no inertia) at (q, v=0), added into `tau`.
    pub fn internal_static(&mut self, c: &MbConsts, q: &[f64], loads: &Loads, tau: &mut [f64]) {
        let zero = vec![0.0; q.len()];
        Self::joint_forces(c, q, &zero, &loads.locks, tau);
        self.cable_forces(c, q, &zero, &loads.motor, tau);
    }
}
