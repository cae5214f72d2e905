//! The paper-literal formulation: eqs 21/22 (bending), 28 (linear) and 33
//! (rotation) with three coordinates per segment `[θ, φ, L]`, read as
//! `docs/model.md` says:
//!
//! - eq 5 per segment: M_i = Rz(φ_i) Ry(θ_i); eqs 7 and 14 chain the segments
//!   below; eq 16: gravity is the model's gravity vector (−m g e_z by default).
//! - eq 8 with cable k at β_k = 0°, 120°, 240° and the sign that makes a pulled
//!   cable shorten: L_dk = L_v − (D_c/2) θ_v cos(φ_v − β_k), (θ_v, φ_v, L_v) the
//!   sums over the segments; the generalised forces (τ_θ, τ_φ, f_L) = −J_d F
//!   act on the top segment (f_L compressive). (The printed eq 8 has cable 3 at
//!   cos(φ_v − π/3), which would point cables 2 and 3 in opposite directions.)
//! - eqs 10/21: the spring term is EI θ_i/L_i − EI θ_{i+1}/L_{i+1}; the
//!   "absolute values" of τ_θegvi, f_Legvi, τ_φegvi are signed projections;
//!   eq 23's b_L is d_L; eq 25's chord for i = n is that of segment n.
//! - eqs 11, 15, 20: the moments of all loads above guider i about guider i,
//!   projected on its axes y_i (bending) and z_i (rotation). This counts loads
//!   twice (springs and moments): the paper's own model, kept as it is; the
//!   multibody formulation does not have it.
//! - eq 19: the inertia includes the translational inertia of the guiders above
//!   (d'Alembert, with their exact accelerations), which makes the matrix of
//!   the equations non-symmetric.
//! - The angular accelerations ω̇_θvi, ω̇_φvi "relative to the base" are the sums
//!   of the relative ones below: Σ_{k≤i} θ̈_k and Σ_{k≤i} φ̈_k.
//!
//! Dense: its workspace holds 3n × 3n matrices (the system, K, D, the
//! Jacobian of the guider positions and an LU factor: O(n²) memory, about
//! 0.4 GB at 1000 guiders) and each step factors the system (O(n³) time), and its static equilibrium forms the dense Jacobian too. This
//! formulation is for comparisons on short chains; the multibody one is O(n)
//! in time and memory.

use super::integrate::System;
use super::math::{Dual, HyperDual, M3, Real, V3, angle_fns, mat_mul, mat_vec};
use super::multibody::Loads;
use super::params::RobotParams;
use super::state::{Observation, Pose, SegmentObs};
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

/// Constants of the paper formulation.
#[derive(Clone, Debug, PartialEq)]
pub struct PaperConsts {
    pub n: usize,
    pub mass: f64,
    pub j_theta: f64,
    pub j_phi: f64,
    pub ei: f64,
    pub ga: f64,
    pub k: f64,
    pub d_theta: f64,
    pub d_phi: f64,
    pub d_l: f64,
    pub l0: f64,
    pub radius: f64,
    pub eta: f64,
    pub gravity: [f64; 3],
    pub lock_factor: f64,
}

impl PaperConsts {
    pub fn new(p: &RobotParams) -> Self {
        Self {
            n: p.guiders,
            mass: p.guider_mass,
            j_theta: p.inertia_bending,
            j_phi: p.inertia_rotation,
            ei: p.bending_stiffness,
            ga: p.torsional_stiffness,
            k: p.linear_stiffness,
            d_theta: p.damping_bending,
            d_phi: p.damping_rotation,
            d_l: p.damping_linear,
            l0: p.segment_length,
            radius: p.cable_circle_diameter / 2.0,
            eta: p.friction,
            gravity: p.gravity,
            lock_factor: p.lock_stiffness_factor,
        }
    }

    /// Elastic energy of one segment (and its lock), J, using the springs of
    /// the model's (linearised) stiffness matrix.
    pub fn elastic_energy_segment(&self, q: &[f64], lock: Option<&[f64]>) -> f64 {
        let kk = [self.ei / self.l0, self.ga / self.l0, self.k];
        let c = chord(q[0], q[2]);
        let mut e = 0.5 * kk[0] * q[0] * q[0]
            + 0.5 * kk[1] * q[1] * q[1]
            + 0.5 * kk[2] * (c - self.l0).powi(2);
        if let Some(l) = lock {
            for k in 0..3 {
                e += 0.5 * self.lock_factor * kk[k] * (q[k] - l[k]).powi(2);
            }
        }
        e
    }

    /// Tension that reaches the top guider per unit motor force (eq 37).
    fn friction_factor(&self, q: &[f64]) -> f64 {
        let n = self.n;
        let mut f = 1.0;
        for j in 0..n {
            let s = 1.0 - self.eta * (q[3 * j].abs() / 2.0).sin();
            f *= s * s;
        }
        f / (1.0 - self.eta * (q[3 * (n - 1)].abs() / 2.0).sin())
    }
}

/// Chord C = 2 L sin(θ/2) / θ, m.
fn chord(theta: f64, len: f64) -> f64 {
    2.0 * len * angle_fns(theta * theta).k
}

fn chord_t<T: Real>(theta: T, len: T) -> T {
    T::c(2.0) * len * angle_fns(theta * theta).k
}

/// Rz(φ) Ry(θ) and the arc end point of eq 4, in any scalar (the chain runs
/// with dual and hyper-dual numbers for its Jacobians, which nalgebra's
/// rotations cannot take).
fn segment<T: Real>(th: T, ph: T, len: T) -> (M3<T>, V3<T>) {
    let (st, ct) = (th.sin(), th.cos());
    let (sp, cp) = (ph.sin(), ph.cos());
    let z = T::c(0.0);
    let rz = [[cp, -sp, z], [sp, cp, z], [z, z, T::c(1.0)]];
    let ry = [[ct, z, st], [z, T::c(1.0), z], [-st, z, ct]];
    let f = angle_fns(th * th);
    // L/θ (1 - cos θ) = L θ b, L/θ sin θ = L a: smooth at θ = 0, odd in θ.
    let r = len * th * f.b;
    (mat_mul(&rz, &ry), [r * cp, r * sp, len * f.a])
}

/// World rotations and positions of guiders 1..n.
fn chain<T: Real>(q: &[T], n: usize) -> (Vec<M3<T>>, Vec<V3<T>>) {
    let z = T::c(0.0);
    let o = T::c(1.0);
    let mut r: M3<T> = [[o, z, z], [z, o, z], [z, z, o]];
    let mut p: V3<T> = [z, z, z];
    let mut rs = Vec::with_capacity(n);
    let mut ps = Vec::with_capacity(n);
    for i in 0..n {
        let (m, pv) = segment(q[3 * i], q[3 * i + 1], q[3 * i + 2]);
        let d = mat_vec(&r, pv);
        p = [p[0] + d[0], p[1] + d[1], p[2] + d[2]];
        r = mat_mul(&r, &m);
        rs.push(r);
        ps.push(p);
    }
    (rs, ps)
}

/// Scratch space of the paper formulation: dense 3n × 3n matrices, O(n²)
/// memory (made only for a model of this formulation).
#[derive(Clone, Debug)]
pub struct PaperWorkspace {
    n: usize,
    a: DMatrix<f64>,
    b: DVector<f64>,
    kmat: DMatrix<f64>,
    dmat: DMatrix<f64>,
    lu: Option<nalgebra::LU<f64, nalgebra::Dyn, nalgebra::Dyn>>,
    /// ∂P_j/∂q_k: row block j (3 rows), column k.
    jv: DMatrix<f64>,
    jdot_qd: Vec<[f64; 3]>,
    rot: Vec<M3<f64>>,
    pos: Vec<V3<f64>>,
}

impl PaperWorkspace {
    pub fn new(n: usize) -> Self {
        let m = 3 * n;
        Self {
            n,
            a: DMatrix::zeros(m, m),
            b: DVector::zeros(m),
            kmat: DMatrix::zeros(m, m),
            dmat: DMatrix::zeros(m, m),
            lu: None,
            jv: DMatrix::zeros(3 * n, m),
            jdot_qd: vec![[0.0; 3]; n],
            rot: Vec::new(),
            pos: Vec::new(),
        }
    }

    /// The system the integrators see, for these loads.
    pub fn system<'a>(&'a mut self, c: &'a PaperConsts, loads: &'a Loads) -> PaperSystem<'a> {
        self.build_kd(c, loads);
        PaperSystem { ws: self, c, loads }
    }

    /// Linearised spring and damper matrices K, D (locks on the diagonal).
    fn build_kd(&mut self, c: &PaperConsts, loads: &Loads) {
        let n = self.n;
        self.kmat.fill(0.0);
        self.dmat.fill(0.0);
        let kk = [c.ei / c.l0, c.ga / c.l0, c.k];
        let dd = [c.d_theta, c.d_phi, c.d_l];
        for i in 0..n {
            for t in 0..3 {
                let r = 3 * i + t;
                self.kmat[(r, r)] += kk[t];
                self.dmat[(r, r)] += dd[t];
                if i + 1 < n {
                    self.kmat[(r, r + 3)] -= kk[t];
                    self.dmat[(r, r + 3)] -= dd[t];
                }
                if loads.locks[i].is_some() {
                    self.kmat[(r, r)] += c.lock_factor * kk[t];
                    self.dmat[(r, r)] += c.lock_factor * dd[t];
                }
            }
        }
    }

    fn kinematics(&mut self, q: &[f64], v: &[f64]) {
        let n = self.n;
        let m = 3 * n;
        let (rot, pos) = chain(q, n);
        self.rot = rot;
        self.pos = pos;
        // Jacobian columns by forward-mode duals, one coordinate at a time.
        let mut qd: Vec<Dual> = q.iter().map(|&x| Dual::new(x, 0.0)).collect();
        for k in 0..m {
            qd[k].b = 1.0;
            let (_, p) = chain(&qd, n);
            for j in 0..n {
                for r in 0..3 {
                    self.jv[(3 * j + r, k)] = p[j][r].b;
                }
            }
            qd[k].b = 0.0;
        }
        // J̇ q̇ = q̇ᵀ (∂²P/∂q²) q̇ by one hyper-dual pass.
        let qh: Vec<HyperDual> = q
            .iter()
            .zip(v)
            .map(|(&x, &y)| HyperDual::new(x, y, y, 0.0))
            .collect();
        let (_, ph) = chain(&qh, n);
        for j in 0..n {
            self.jdot_qd[j] = [ph[j][0].c, ph[j][1].c, ph[j][2].c];
        }
    }

    /// Unit direction of eq 25 for guider i: the chord above it, or segment n's
    /// chord for the top guider.
    fn chord_dir(&self, i: usize) -> Vector3<f64> {
        let n = self.n;
        let p = |j: isize| {
            if j < 0 {
                Vector3::zeros()
            } else {
                Vector3::from(self.pos[j as usize])
            }
        };
        let (a, b) = if i + 1 < n {
            (p(i as isize), p(i as isize + 1))
        } else {
            (p(n as isize - 2), p(n as isize - 1))
        };
        let d = b - a;
        let l = d.dot(&d).sqrt().max(1e-12);
        d / l
    }

    /// Build A q̈ = b at (q, v). With `inertia = false` only b at rest (statics).
    fn build(&mut self, c: &PaperConsts, q: &[f64], v: &[f64], loads: &Loads, inertia: bool) {
        let n = self.n;
        self.kinematics(q, v);
        self.a.fill(0.0);
        self.b.fill(0.0);
        let g = c.gravity;
        let m = c.mass;
        // Applied force on each guider: external + gravity.
        let f_app: Vec<Vector3<f64>> = (0..n)
            .map(|j| {
                let e = loads.external[j];
                Vector3::new(e.x + m * g[0], e.y + m * g[1], e.z + m * g[2])
            })
            .collect();
        let ch: Vec<f64> = (0..n).map(|i| chord(q[3 * i], q[3 * i + 2])).collect();
        // dC/dt by duals.
        let chd: Vec<f64> = (0..n)
            .map(|i| {
                chord_t(
                    Dual::new(q[3 * i], v[3 * i]),
                    Dual::new(q[3 * i + 2], v[3 * i + 2]),
                )
                .b
            })
            .collect();
        for i in 0..n {
            let (rb, rp, rl) = (3 * i, 3 * i + 1, 3 * i + 2);
            let top = i + 1 == n;
            let yi = Vector3::new(self.rot[i][0][1], self.rot[i][1][1], self.rot[i][2][1]);
            let zi = Vector3::new(self.rot[i][0][2], self.rot[i][1][2], self.rot[i][2][2]);
            // Springs and dampers (eqs 10, 23, 30 with the model.md readings).
            let th = |k: usize| q[3 * k];
            let ph = |k: usize| q[3 * k + 1];
            let ll = |k: usize| q[3 * k + 2];
            self.b[rb] -= c.ei * th(i) / ll(i) + c.d_theta * v[rb];
            self.b[rp] -= c.ga * ph(i) / ll(i) + c.d_phi * v[rp];
            self.b[rl] -= c.k * (ch[i] - c.l0) + c.d_l * chd[i];
            if !top {
                self.b[rb] += c.ei * th(i + 1) / ll(i + 1) + c.d_theta * v[rb + 3];
                self.b[rp] += c.ga * ph(i + 1) / ll(i + 1) + c.d_phi * v[rp + 3];
                self.b[rl] += c.k * (ch[i + 1] - c.l0) + c.d_l * chd[i + 1];
            }
            // Locks: stiff springs to the captured pose, on each coordinate.
            if let Some(l) = &loads.locks[i] {
                let kk = [c.ei / c.l0, c.ga / c.l0, c.k];
                let dd = [c.d_theta, c.d_phi, c.d_l];
                for t in 0..3 {
                    self.b[3 * i + t] -=
                        c.lock_factor * (kk[t] * (q[3 * i + t] - l[t]) + dd[t] * v[3 * i + t]);
                }
            }
            // Moments of the loads above guider i (eqs 11-18, 31), projected.
            let cd = self.chord_dir(i);
            for j in i + 1..n {
                let r = Vector3::from(self.pos[j]) - Vector3::from(self.pos[i]);
                let yr = yi.cross(&r);
                let zr = zi.cross(&r);
                self.b[rb] += yr.dot(&f_app[j]);
                self.b[rp] += zr.dot(&f_app[j]);
                if inertia {
                    // d'Alembert inertia of guider j: −m a_j, a_j = J_vj q̈ + J̇_vj q̇.
                    let jd = Vector3::from(self.jdot_qd[j]);
                    self.b[rb] -= m * yr.dot(&jd);
                    self.b[rp] -= m * zr.dot(&jd);
                    for k in 0..3 * n {
                        let col = Vector3::new(
                            self.jv[(3 * j, k)],
                            self.jv[(3 * j + 1, k)],
                            self.jv[(3 * j + 2, k)],
                        );
                        self.a[(rb, k)] += m * yr.dot(&col);
                        self.a[(rp, k)] += m * zr.dot(&col);
                    }
                }
            }
            // Linear: applied force along the chord (eqs 25-26).
            self.b[rl] += cd.dot(&f_app[i]);
            if inertia {
                let jd = Vector3::from(self.jdot_qd[i]);
                self.b[rl] -= m * cd.dot(&jd);
                for k in 0..3 * n {
                    let col = Vector3::new(
                        self.jv[(3 * i, k)],
                        self.jv[(3 * i + 1, k)],
                        self.jv[(3 * i + 2, k)],
                    );
                    self.a[(rl, k)] += m * cd.dot(&col);
                }
                // Rotational inertia of the guider: Σ_{k≤i} θ̈_k, Σ_{k≤i} φ̈_k.
                for k in 0..=i {
                    self.a[(rb, 3 * k)] += c.j_theta;
                    self.a[(rp, 3 * k + 1)] += c.j_phi;
                }
            }
        }
        // Cable generalised forces on the top segment (eqs 34, 37).
        let (generalised, _) = self.cable_generalised(c, q, loads);
        let t = 3 * (n - 1);
        for k in 0..3 {
            self.b[t + k] += generalised[k];
        }
    }

    /// (τ_θ, τ_φ, f_L) and the tension reaching the top (N) per cable.
    fn cable_generalised(&self, c: &PaperConsts, q: &[f64], loads: &Loads) -> ([f64; 3], [f64; 3]) {
        let n = self.n;
        let (mut tv, mut pv) = (0.0, 0.0);
        for i in 0..n {
            tv += q[3 * i];
            pv += q[3 * i + 1];
        }
        let fac = c.friction_factor(q);
        let ft: [f64; 3] =
            std::array::from_fn(|k| loads.motor.get(k).copied().unwrap_or(0.0) * fac);
        let j = super::kinematics::jacobian_eq34(tv, pv, 2.0 * c.radius);
        let g = -(j * Vector3::from(ft));
        ([g.x, g.y, g.z], ft)
    }

    pub fn static_residual(&mut self, c: &PaperConsts, q: &[f64], loads: &Loads, r: &mut [f64]) {
        let zero = vec![0.0; q.len()];
        self.build(c, q, &zero, loads, false);
        r.copy_from_slice(self.b.as_slice());
    }

    pub fn observe(
        &mut self,
        c: &PaperConsts,
        state: &super::state::State,
        loads: &Loads,
        o: &mut Observation,
    ) {
        let n = self.n;
        let (q, v) = (&state.q, &state.v);
        self.kinematics(q, v);
        let mut ke = 0.0;
        let mut grav = 0.0;
        let (mut wt, mut wp) = (0.0, 0.0);
        for j in 0..n {
            let mut vel = Vector3::<f64>::zeros();
            for k in 0..3 * n {
                for r in 0..3 {
                    vel[r] += self.jv[(3 * j + r, k)] * v[k];
                }
            }
            wt += v[3 * j];
            wp += v[3 * j + 1];
            ke +=
                0.5 * c.mass * vel.dot(&vel) + 0.5 * c.j_theta * wt * wt + 0.5 * c.j_phi * wp * wp;
            let p = Vector3::from(self.pos[j]);
            grav -= c.mass * Vector3::from(c.gravity).dot(&p);
            let r = self.rot[j];
            o.world_from_guider.push(Pose {
                rotation: Matrix3::new(
                    r[0][0], r[0][1], r[0][2], r[1][0], r[1][1], r[1][2], r[2][0], r[2][1], r[2][2],
                ),
                translation: p,
            });
            let (th, ph, l) = (q[3 * j], q[3 * j + 1], q[3 * j + 2]);
            o.segments.push(SegmentObs {
                theta: th,
                phi: ph,
                psi: ph,
                length: l,
                chord: chord(th, l),
                bend: [th * ph.cos(), th * ph.sin()],
            });
        }
        let (mut tv, mut pv, mut lv) = (0.0, 0.0, 0.0);
        for i in 0..n {
            tv += q[3 * i];
            pv += q[3 * i + 1];
            lv += q[3 * i + 2];
        }
        o.cable_length = super::kinematics::cable_lengths_eq8(tv, pv, lv, 2.0 * c.radius).to_vec();
        o.cable_tension_top = self.cable_generalised(c, q, loads).1.to_vec();
        o.energy.kinetic = ke;
        o.energy.gravity = grav;
    }
}

/// The paper formulation as the integrators see it.
pub struct PaperSystem<'a> {
    ws: &'a mut PaperWorkspace,
    c: &'a PaperConsts,
    loads: &'a Loads,
}

impl System for PaperSystem<'_> {
    fn dim(&self) -> usize {
        3 * self.ws.n
    }
    fn accel(&mut self, q: &[f64], v: &[f64], a: &mut [f64]) {
        self.ws.build(self.c, q, v, self.loads, true);
        let lu = self.ws.a.clone().lu();
        match lu.solve(&self.ws.b) {
            Some(x) => a.copy_from_slice(x.as_slice()),
            None => a.iter_mut().for_each(|x| *x = f64::NAN),
        }
    }
    fn factor_w(&mut self, gh: f64) {
        let w = &self.ws.a + &self.ws.dmat * gh + &self.ws.kmat * (gh * gh);
        self.ws.lu = Some(w.lu());
    }
    fn solve_w(&mut self, rhs: &mut [f64]) {
        let b = DVector::from_column_slice(rhs);
        match self.ws.lu.as_ref().and_then(|lu| lu.solve(&b)) {
            Some(x) => rhs.copy_from_slice(x.as_slice()),
            None => rhs.iter_mut().for_each(|x| *x = f64::NAN),
        }
    }
    fn apply_kd(&self, gh: f64, rx: &[f64], rv: &[f64], out: &mut [f64]) {
        let m = rx.len();
        for i in 0..m {
            let mut acc = 0.0;
            for k in 0..m {
                acc += self.ws.dmat[(i, k)] * rv[k] + self.ws.kmat[(i, k)] * (rx[k] + gh * rv[k]);
            }
            out[i] = acc;
        }
    }
}
