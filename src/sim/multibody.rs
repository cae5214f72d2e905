//! The multibody formulation (`docs/model.md`): a Lagrangian chain of n
//! guiders, each joined to the one below by a four-coordinate joint
//! `[u_x, u_y, ψ, C]`, solved in O(n) with Featherstone's articulated-body
//! algorithm (ABA).
//!
//! Spatial vectors are `[angular; linear]` Plücker vectors in world
//! coordinates about the world origin (the base centre), as in MuJoCo and
//! Featherstone's "ABA in absolute coordinates": a chain needs no
//! body-to-body transforms, inertias and forces just add up the chain. Each
//! guider's frame has its origin at the guider's centre (= its centre of
//! mass). Body 0 is the fixed base.
//!
//! The joint-space inertia of each body, D = Sᵀ Iᴬ S (4x4, symmetric
//! positive definite), is factored by Cholesky, D = L Lᵀ, and only L⁻¹ and
//! W = Iᴬ S L⁻ᵀ are kept: Iᴬ − W Wᵀ (what a body passes to its parent) is
//! then symmetric to the last bit by construction, so long chains build up
//! no antisymmetric rounding.

use super::kinematics::{self, DOF_PER_SEGMENT as D};
use super::math::Dual;
use super::params::MAX_CABLES;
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
    /// Radius of the cable-hole circle, m.
    pub hole_radius: f64,
    /// Factor on the hole radius of each cable (`effects.cable_moment_arm`;
    /// [1, 1, 1] = nominal).
    pub hole_scale: [f64; 3],
    /// Factor on the bending rates of each segment (index 0 = segment 1);
    /// empty when every factor is 1 (`effects.segment_stiffness`).
    pub segment_bend: Vec<f64>,
    /// Eq 37's η, dimensionless.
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
    /// Rest coordinates [u_x, u_y, ψ, C] of each segment (index 0 = segment
    /// 1; `effects.natural_length` and `effects.rest_bend`); empty when
    /// every segment rests at its joint's `q0`.
    pub rest: Vec<[f64; 4]>,
    /// The chambers' standard linear solid (`effects.viscoelastic`), `None`
    /// when they are purely elastic. Its Maxwell arms' pull is a load of the
    /// step ([`Loads::creep`]); the static equilibrium has them relaxed.
    pub creep: Option<crate::sim::effects::Viscoelastic>,
    /// Per-segment springs, dampers, masses and inertias (index 0 = segment
    /// 1); empty when every segment has the values above (one section).
    pub segments: Vec<SegmentConsts>,
    /// Where every cable runs and ends. [`CableTable::srcbot`] builds the
    /// SRC-Bot's three cables from `hole_radius` and `hole_scale`.
    pub cables: CableTable,
    /// Generalised-force terms on chamber coordinates (`[[effects.term]]`
    /// other than forces on guiders); empty without them.
    pub terms: Vec<crate::sim::terms::ChamberTerm>,
}

/// One segment's own constants (multi-section robots).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SegmentConsts {
    /// Springs, dampers and rest coordinates of the segment below the guider.
    pub joint: JointConsts,
    /// Mass of the guider at its top, kg (payload excluded).
    pub mass: f64,
    /// Rotational inertia of that guider about its centre, guider frame, kg·m².
    pub inertia: Matrix3<f64>,
    /// The axial spring acts on the arc length L = C / sinc(θ/2) instead of
    /// the chord C (a rod backbone, whose centreline keeps its length when
    /// it bends; the SRC-Bot's chamber spring acts on the chord).
    pub axial_on_arc: bool,
}

/// Arc length L = C / (2 k(θ²)) of a segment and its derivatives in u_x,
/// u_y and C (k = sin(θ/2)/θ, smooth through θ = 0).
#[inline]
pub fn arc_and_gradient(ux: f64, uy: f64, chord: f64) -> (f64, [f64; 3]) {
    let f = super::math::angle_fns(ux * ux + uy * uy);
    let l = chord / (2.0 * f.k);
    let d = -chord * f.dk / (f.k * f.k);
    (l, [d * ux, d * uy, 1.0 / (2.0 * f.k)])
}

/// The cable routing: each cable's hole in every guider it passes, and the
/// guider it is fixed to. Span i of cable j (below guider i + 1, 0-based i)
/// runs straight from its hole in guider i to its hole in guider i + 1
/// (guider 0 = the base plate); the cable has spans 0..end_j.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CableTable {
    /// Number of cables.
    pub count: usize,
    /// Hole of cable j in guider g, in the guider's frame, m, at index
    /// `g * count + j`, for guiders 0..=n (entries above a cable's end are
    /// unused).
    pub holes: Vec<Vector3<f64>>,
    /// The guider each cable is fixed to, 1..=n.
    pub ends: Vec<usize>,
}

impl CableTable {
    /// The SRC-Bot's three cables at 0°, 120°, 240° on the circle of radius
    /// `r` (m), cable j's radius scaled by `scale[j]`, all fixed to guider n.
    pub fn srcbot(n: usize, r: f64, scale: &[f64; 3]) -> Self {
        let h = holes(r, scale);
        let mut holes = Vec::with_capacity(3 * (n + 1));
        for _ in 0..=n {
            holes.extend_from_slice(&h);
        }
        Self {
            count: 3,
            holes,
            ends: vec![n; 3],
        }
    }

    /// Hole of cable j in guider g (0 = base plate), m.
    #[inline]
    pub fn hole(&self, g: usize, j: usize) -> Vector3<f64> {
        self.holes[g * self.count + j]
    }
}

/// Forces acting during one step, resolved from the inputs.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Loads {
    /// Motor force pulling each cable, N (≥ 0), in cable order; a cable
    /// without an entry is slack.
    pub motor: Vec<f64>,
    /// External force on each guider's centre, world frame, N (index 0 = guider 1).
    pub external: Vec<Vector3<f64>>,
    /// External moment on each guider, world frame, N·m (index 0 = guider
    /// 1); empty when no moment acts.
    pub moments: Vec<Vector3<f64>>,
    /// For each segment, the pose it is locked to, if locked.
    pub locks: Vec<Option<[f64; 4]>>,
    /// Viscoelastic chambers: the Maxwell arms' generalised force
    /// (1 - r) k z per coordinate (N·m or N), held over the step; empty
    /// without `effects.viscoelastic`.
    pub creep: Vec<f64>,
}

/// Scratch space of one body (not part of the state). Spatial quantities are
/// in world coordinates about the world origin.
/// The joint below a body in its parent's axes (f64 part of
/// [`kinematics::JointParent`] and the joint rotation).
#[derive(Clone, Copy, Debug)]
struct JointFrame {
    /// Joint rotation E (child axes in parent coordinates) and child origin, m.
    rot: Matrix3<f64>,
    pos: Vector3<f64>,
    /// Motion-subspace columns in parent axes: angular (rad/s) and
    /// child-origin velocity (m/s) per unit coordinate rate.
    ang: [Vector3<f64>; D],
    lin: [Vector3<f64>; D],
}

impl Default for JointFrame {
    fn default() -> Self {
        Self {
            rot: Matrix3::identity(),
            pos: Vector3::zeros(),
            ang: [Vector3::zeros(); D],
            lin: [Vector3::zeros(); D],
        }
    }
}

/// The three cable holes of a guider at hole-circle radius r (m), from unit
/// directions computed once.
#[inline]
fn holes(r: f64, scale: &[f64; 3]) -> [Vector3<f64>; 3] {
    static UNIT: std::sync::OnceLock<[Vector3<f64>; 3]> = std::sync::OnceLock::new();
    let u = UNIT.get_or_init(|| [0, 1, 2].map(|j| kinematics::hole(1.0, j)));
    [0, 1, 2].map(|j| u[j] * (r * scale[j]))
}

/// Length of the cable span from hole `lo` of the lower guider (its frame)
/// to hole `up` of the upper one (its frame), m, and its gradient in the
/// joint's coordinates: the upper hole moves by `ang_k × (E up) + lin_k`
/// per unit rate of coordinate k.
#[inline]
fn span(jf: &JointFrame, lo: &Vector3<f64>, up: &Vector3<f64>) -> (f64, [f64; 4]) {
    let eh = jf.rot * up;
    let d = eh + jf.pos - lo;
    let len = d.norm();
    let dn = d / len;
    let mut g = [0.0; 4];
    for (k, gk) in g.iter_mut().enumerate() {
        *gk = dn.dot(&(jf.ang[k].cross(&eh) + jf.lin[k]));
    }
    (len, g)
}

#[derive(Clone, Debug)]
struct Body {
    /// The joint below this body, in its parent's axes.
    jf: JointFrame,
    /// Motion subspace (world).
    s: Matrix6x4<f64>,
    /// Velocity-product acceleration c = Ṡq̇ (world; includes V × v_J).
    bias_accel: Vector6<f64>,
    /// Spatial velocity (world).
    vel: Vector6<f64>,
    rot_world: Matrix3<f64>,
    pos_world: Vector3<f64>,
    /// Articulated inertia Iᴬ and bias force pᴬ.
    art_inertia: Matrix6<f64>,
    art_bias: Vector6<f64>,
    /// W = Iᴬ S L⁻ᵀ and L⁻¹, with L the Cholesky factor of Sᵀ Iᴬ S.
    w: Matrix6x4<f64>,
    linv: Matrix4<f64>,
    /// L⁻¹ (τ − Sᵀ pᴬ).
    scaled_force: Vector4<f64>,
}

impl Default for Body {
    fn default() -> Self {
        Self {
            jf: JointFrame::default(),
            s: Matrix6x4::zeros(),
            bias_accel: Vector6::zeros(),
            vel: Vector6::zeros(),
            rot_world: Matrix3::identity(),
            pos_world: Vector3::zeros(),
            art_inertia: Matrix6::zeros(),
            art_bias: Vector6::zeros(),
            w: Matrix6x4::zeros(),
            linv: Matrix4::identity(),
            scaled_force: Vector4::zeros(),
        }
    }
}

/// Factors of the Rosenbrock-W matrix of one body, kept apart from the
/// kinematics scratch so that evaluations between factor and solve do not
/// overwrite them.
#[derive(Clone, Debug)]
struct WFactor {
    s: Matrix6x4<f64>,
    w: Matrix6x4<f64>,
    linv: Matrix4<f64>,
}

/// Scratch space of the multibody formulation, reused across steps.
#[derive(Clone, Debug)]
pub struct MbWorkspace {
    bodies: Vec<Body>,
    wf: Vec<WFactor>,
    /// Tension of cable j in span i (below guider i + 1), N, at `i * count + j`
    /// (0 above the cable's end); sized on first use.
    tension: Vec<f64>,
    /// Length of that span, m.
    span_len: Vec<f64>,
    /// Its gradient in the joint's coordinates.
    span_grad: Vec<[f64; 4]>,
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

/// Force-vector cross product v ×f f.
#[inline]
fn cross_f(v: &Vector6<f64>, f: &Vector6<f64>) -> Vector6<f64> {
    let (w, u) = (ang(v), lin(v));
    join(w.cross(&ang(f)) + u.cross(&lin(f)), w.cross(&lin(f)))
}

/// L⁻¹ of the Cholesky factor L of a symmetric positive-definite 4x4
/// (d = L Lᵀ, `d[col][row]`, only its lower triangle row ≥ col is read),
/// lower triangular in the same column-major layout; `None` when d is not
/// positive definite (a non-finite state).
///
/// Not nalgebra's `Cholesky`: `Cholesky::new` (nalgebra 0.35,
/// `linalg/cholesky.rs`, `new_unchecked`) divides the column below each
/// pivot by the pivot (`col /= denom`), where this multiplies by the
/// pivot's reciprocal, computed once per column. The two round differently
/// in the last bit: over 10⁵ random symmetric positive-definite 4x4
/// matrices, nalgebra's L differs from this one in some entry for 80% of
/// them, and its L⁻¹ (`l().solve_lower_triangular(&identity)`) for 74%,
/// and the step's results must not change.
#[inline]
fn cholesky_inverse4(d: &[[f64; 4]; 4]) -> Option<[[f64; 4]; 4]> {
    // l[col][row], lower triangular.
    let mut l = [[0.0f64; 4]; 4];
    for j in 0..4 {
        let mut s = d[j][j];
        for k in 0..j {
            s -= l[k][j] * l[k][j];
        }
        if s.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
            return None;
        }
        let ljj = s.sqrt();
        l[j][j] = ljj;
        let inv_ljj = 1.0 / ljj;
        for i in j + 1..4 {
            let mut s = d[j][i];
            for k in 0..j {
                s -= l[k][i] * l[k][j];
            }
            l[j][i] = s * inv_ljj;
        }
    }
    let mut inv = [[0.0f64; 4]; 4];
    for j in 0..4 {
        inv[j][j] = 1.0 / l[j][j];
        for i in j + 1..4 {
            let mut s = 0.0;
            for k in j..i {
                s -= l[k][i] * inv[j][k];
            }
            inv[j][i] = s / l[i][i];
        }
    }
    Some(inv)
}

/// One body's step of the articulated-body recursion: from its articulated
/// inertia `ia` and motion subspace `s` (plus a joint-space shift `shift`,
/// the Rosenbrock-W matrix's γhD + (γh)²K), W = Iᴬ S L⁻ᵀ and L⁻¹ with
/// L Lᵀ = Sᵀ Iᴬ S + shift, and the inertia it
/// passes to its parent, Iᴬ − W Wᵀ: entry (a, b) and (b, a) of W Wᵀ are the
/// same products in the same order, so it is exactly symmetric (an
/// antisymmetric rounding part would otherwise grow from body to body,
/// about 3-6 times per body for these joints, and long chains diverge).
#[inline]
fn articulate(
    ia: &Matrix6<f64>,
    s: &Matrix6x4<f64>,
    shift: Option<&Matrix4<f64>>,
) -> (Matrix6x4<f64>, Matrix4<f64>, Matrix6<f64>) {
    // Fixed-size column-major arrays (nalgebra's storage order), so that the
    // loops below unroll without bounds checks.
    let a: &[f64; 36] = ia.as_slice().try_into().expect("6x6");
    let sv: &[f64; 24] = s.as_slice().try_into().expect("6x4");
    // U = Iᴬ S.
    let mut u = [0.0f64; 24];
    for k in 0..4 {
        for c in 0..6 {
            let skc = sv[6 * k + c];
            for r in 0..6 {
                u[6 * k + r] += a[6 * c + r] * skc;
            }
        }
    }
    // D = Sᵀ U (+ shift), lower triangle, d[col][row].
    let mut d = [[0.0f64; 4]; 4];
    for j in 0..4 {
        for i in j..4 {
            let mut acc = 0.0;
            for r in 0..6 {
                acc += sv[6 * i + r] * u[6 * j + r];
            }
            d[j][i] = acc;
        }
    }
    if let Some(shift) = shift {
        for j in 0..4 {
            for i in j..4 {
                d[j][i] += shift[(i, j)];
            }
        }
    }
    // A joint inertia that is not positive definite (a degenerate pose or
    // non-physical inertias) has no factor. NaN, not zero, then flows into
    // every acceleration, so `step` reports a non-finite state for this
    // guider instead of integrating a silent q̈ = 0.
    let l = cholesky_inverse4(&d).unwrap_or([[f64::NAN; 4]; 4]);
    // W = U L⁻ᵀ: column j of W is Σ_{k ≤ j} L⁻¹_jk U_k.
    let mut w = [0.0f64; 24];
    for j in 0..4 {
        for k in 0..=j {
            let ljk = l[k][j];
            for r in 0..6 {
                w[6 * j + r] += ljk * u[6 * k + r];
            }
        }
    }
    // Iᴬ − W Wᵀ, each entry (a, b) = (b, a) from the same products.
    let mut p = [0.0f64; 36];
    for col in 0..6 {
        for row in col..6 {
            let mut acc = 0.0;
            for j in 0..4 {
                acc += w[6 * j + row] * w[6 * j + col];
            }
            let v = a[6 * col + row] - acc;
            p[6 * col + row] = v;
            p[6 * row + col] = v;
        }
    }
    (
        Matrix6x4::from_column_slice(&w),
        Matrix4::from_fn(|r, c| l[c][r]),
        Matrix6::from_column_slice(&p),
    )
}

/// Spatial inertia about the world origin, in world axes, of a body with
/// mass m and rotational inertia `j` about its centre (body axes) placed at
/// (R, o): [R J Rᵀ − m õõ, m õ; −m õ, m 1] (õ the cross-product matrix of
/// o), filled from one triangle so that it is exactly symmetric.
#[inline]
fn inertia_world(j: &Matrix3<f64>, m: f64, r: &Matrix3<f64>, o: &Vector3<f64>) -> Matrix6<f64> {
    let ic = r * j * r.transpose();
    let ox = o.cross_matrix();
    let oo = ox * ox;
    let mut out = Matrix6::zeros();
    for a in 0..3 {
        for b in 0..=a {
            let v = ic[(a, b)] - m * oo[(a, b)];
            out[(a, b)] = v;
            out[(b, a)] = v;
        }
        for b in 0..3 {
            // Upper right m õ, lower left its transpose −m õ.
            out[(a, 3 + b)] = m * ox[(a, b)];
            out[(3 + b, a)] = m * ox[(a, b)];
        }
        out[(3 + a, 3 + a)] = m;
    }
    out
}

impl MbConsts {
    /// Mass of guider i (0-based body index) with its payload, kg.
    #[inline]
    pub fn mass_of(&self, i: usize) -> f64 {
        let mass = match self.segments.get(i) {
            Some(s) => s.mass,
            None => self.mass,
        };
        match self.extra_mass.get(i) {
            Some(m) => mass + m,
            None => mass,
        }
    }

    /// Springs, dampers and rest coordinates of segment i (0-based).
    #[inline]
    pub fn joint_of(&self, i: usize) -> &JointConsts {
        match self.segments.get(i) {
            Some(s) => &s.joint,
            None => &self.joint,
        }
    }

    /// Spatial inertia of body i (payload included) at world pose (R, o),
    /// about the world origin in world axes.
    #[inline]
    fn inertia_world_of(&self, i: usize, r: &Matrix3<f64>, o: &Vector3<f64>) -> Matrix6<f64> {
        let j = match self.segments.get(i) {
            Some(s) => &s.inertia,
            None => &self.inertia,
        };
        inertia_world(j, self.mass_of(i), r, o)
    }

    /// Rest coordinates of segment i (0-based): the effects' rest pose, or
    /// the joint's `q0`.
    #[inline]
    pub fn rest_of(&self, i: usize) -> [f64; 4] {
        match self.rest.get(i) {
            Some(r) => *r,
            None => self.joint_of(i).q0,
        }
    }

    /// Every coordinate's displacement from its segment's rest pose
    /// (rad, rad, rad, m).
    pub fn displacement<'a>(&'a self, q: &'a [f64]) -> impl Iterator<Item = f64> + 'a {
        q.iter()
            .enumerate()
            .map(|(idx, x)| x - self.rest_of(idx / D)[idx % D])
    }

    /// The Maxwell arms after a step from `q0` to `q1` of `h` seconds: each
    /// dashpot obeys τ ż = x − z (x the displacement from rest), solved
    /// exactly for x linear in time over the step:
    /// z1 = x1 − sτ + (z0 − x0 + sτ) e^(−h/τ), s = (x1 − x0)/h.
    pub fn advance_creep(&self, q0: &[f64], q1: &[f64], h: f64, z: &mut [f64]) {
        let Some(ve) = self.creep else {
            return;
        };
        let tau = ve.time_constant;
        let a = (-h / tau).exp();
        for (idx, zi) in z.iter_mut().enumerate() {
            let r = self.rest_of(idx / D)[idx % D];
            let (x0, x1) = (q0[idx] - r, q1[idx] - r);
            let st = (x1 - x0) / h * tau;
            *zi = x1 - st + (*zi - x0 + st) * a;
        }
    }

    /// Spring rates of segment i (0-based): the joint's, with its
    /// `segment_bend` factor on the two bending rates.
    #[inline]
    pub fn joint_k(&self, i: usize) -> [f64; 4] {
        let k = self.joint_of(i).k;
        match self.segment_bend.get(i) {
            None => k,
            Some(f) => [k[0] * f, k[1] * f, k[2], k[3]],
        }
    }

    /// Spring and damper rates of segment i (0-based; locks add theirs).
    #[inline]
    pub fn rates(&self, i: usize, lock: &Option<[f64; 4]>) -> ([f64; 4], [f64; 4]) {
        let j = self.joint_of(i);
        let k = self.joint_k(i);
        match lock {
            None => (k, j.d),
            Some(_) => {
                let f = 1.0 + self.lock_factor;
                (k.map(|k| k * f), j.d.map(|d| d * f))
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
                    s: Matrix6x4::zeros(),
                    w: Matrix6x4::zeros(),
                    linv: Matrix4::zeros(),
                };
                n
            ],
            tension: Vec::new(),
            span_len: Vec::new(),
            span_grad: Vec::new(),
        }
    }

    /// Size the per-span cable buffers for `count` cables (allocates only
    /// when the count changes).
    #[inline]
    fn size_cables(&mut self, count: usize) {
        let len = self.bodies.len() * count;
        if self.tension.len() != len {
            self.tension = vec![0.0; len];
            self.span_len = vec![0.0; len];
            self.span_grad = vec![[0.0; 4]; len];
        }
    }

    /// Forward kinematics and velocities at (q, v): joint transforms, world
    /// poses, motion subspaces, velocities and velocity-product terms.
    ///
    /// Each joint's subspace is evaluated in its parent's axes, where it does
    /// not depend on the twist, with duals at q + ε q̇ for its rate of change
    /// (`kinematics::joint_parent`). For S_w = [R a; R l + o × R a] (R, ω, v
    /// the parent's rotation and velocity, o the child origin), the
    /// velocity-product term c = Ṡ_w q̇ is
    /// `c_ω = ω × R A + R Ȧ`, `c_v = ω × R L + R L̇ + ȯ × R A + o × c_ω`,
    /// with A = Σ a_k q̇_k, L = Σ l_k q̇_k, their rates Ȧ, L̇ from the duals and
    /// ȯ = v + ω × o + R L the child origin's velocity.
    pub fn kinematics(&mut self, q: &[f64], v: &[f64]) {
        let mut parent_vel = Vector6::zeros();
        let mut parent_rot = Matrix3::identity();
        let mut parent_pos = Vector3::zeros();
        for (i, b) in self.bodies.iter_mut().enumerate() {
            let qi = &q[D * i..D * i + D];
            let vi = &v[D * i..D * i + D];
            let jd = kinematics::joint_parent(
                Dual::new(qi[0], vi[0]),
                Dual::new(qi[1], vi[1]),
                Dual::new(qi[3], vi[3]),
            );
            let re = |x: &[Dual; 3]| Vector3::new(x[0].a, x[1].a, x[2].a);
            let du = |x: &[Dual; 3]| Vector3::new(x[0].b, x[1].b, x[2].b);
            let bend = Matrix3::new(
                jd.bend[0][0].a,
                jd.bend[0][1].a,
                jd.bend[0][2].a,
                jd.bend[1][0].a,
                jd.bend[1][1].a,
                jd.bend[1][2].a,
                jd.bend[2][0].a,
                jd.bend[2][1].a,
                jd.bend[2][2].a,
            );
            // E = bend · Rz(ψ), from bend's columns: nalgebra's
            // `bend * Rotation3::from_axis_angle(&Vector3::z_axis(), ψ)`
            // gives the same values but adds the products with Rz's zero
            // entries (b2 · 0), which turns an entry of −0 into +0 (the
            // bits of E differ for 22% of 10⁵ random poses, its values for
            // none), and costs nine more products per body and evaluation.
            let (sp, cp) = qi[2].sin_cos();
            let (b0, b1) = (bend.column(0), bend.column(1));
            let e = Matrix3::from_columns(&[
                b0 * cp + b1 * sp,
                b1 * cp - b0 * sp,
                bend.column(2).into(),
            ]);
            let p = re(&jd.pos);
            let rot = parent_rot * e;
            let pos = parent_pos + parent_rot * p;
            let mut jf = JointFrame {
                rot: e,
                pos: p,
                ..JointFrame::default()
            };
            let (mut aa, mut ll, mut ad, mut ld) = (
                Vector3::zeros(),
                Vector3::zeros(),
                Vector3::zeros(),
                Vector3::zeros(),
            );
            for k in 0..D {
                let (a, l) = (re(&jd.ang[k]), re(&jd.lin[k]));
                let vk = vi[k];
                aa += a * vk;
                ll += l * vk;
                ad += du(&jd.ang[k]) * vk;
                ld += du(&jd.lin[k]) * vk;
                let wa = parent_rot * a;
                let wl = parent_rot * l + pos.cross(&wa);
                b.s.set_column(k, &join(wa, wl));
                jf.ang[k] = a;
                jf.lin[k] = l;
            }
            let (wp, vp) = (ang(&parent_vel), lin(&parent_vel));
            let ra = parent_rot * aa;
            let rl = parent_rot * ll;
            let odot = vp + wp.cross(&pos) + rl;
            let c_ang = wp.cross(&ra) + parent_rot * ad;
            let c_lin = wp.cross(&rl) + parent_rot * ld + odot.cross(&ra) + pos.cross(&c_ang);
            b.bias_accel = join(c_ang, c_lin);
            let vel = parent_vel + join(ra, rl + pos.cross(&ra));
            b.vel = vel;
            b.rot_world = rot;
            b.pos_world = pos;
            b.jf = jf;
            parent_vel = vel;
            parent_rot = rot;
            parent_pos = pos;
        }
    }

    /// Cable tensions span by span (eq 36-37 applied span by span, see
    /// `docs/model.md`) and the generalised cable forces added into `tau`.
    /// A cable acts on the spans below its end guider only: its pull on the
    /// guider it ends at (along its top span) and on each guider it passes
    /// (the sum of the two span directions) both come out of the virtual
    /// work of its tension on its span lengths.
    fn cable_forces(&mut self, c: &MbConsts, q: &[f64], v: &[f64], motor: &[f64], tau: &mut [f64]) {
        if c.coulomb > 0.0 {
            self.cable_forces_capstan(c, q, v, motor, tau);
            return;
        }
        let n = self.bodies.len();
        let nc = c.cables.count;
        self.size_cables(nc);
        let eta = c.friction;
        // Eq 37's factor of one edge bent by half of segment i's angle (1
        // without friction, and then no sine is taken).
        let edge = |i: usize| {
            if eta == 0.0 {
                1.0
            } else {
                let th = (q[D * i] * q[D * i] + q[D * i + 1] * q[D * i + 1]).sqrt();
                1.0 - eta * (th / 2.0).sin()
            }
        };
        // Edge at the base exit, segment 1's angle (eq 37's first factor).
        let mut e_prev = edge(0);
        let mut t = [0.0f64; MAX_CABLES];
        for j in 0..nc {
            t[j] = motor.get(j).copied().unwrap_or(0.0).max(0.0) * e_prev;
        }
        for i in 0..n {
            if i > 0 {
                // Two edges at guider i (between spans i and i+1, 1-based):
                // entry with segment i's angle, exit with segment i+1's.
                let e_i = edge(i);
                let f = e_prev * e_i;
                e_prev = e_i;
                for tj in t[..nc].iter_mut() {
                    *tj *= f;
                }
            }
            let jf = &self.bodies[i].jf;
            for j in 0..nc {
                let idx = i * nc + j;
                if i >= c.cables.ends[j] {
                    self.tension[idx] = 0.0;
                    self.span_len[idx] = 0.0;
                    continue;
                }
                let (len, g) = span(jf, &c.cables.hole(i, j), &c.cables.hole(i + 1, j));
                self.tension[idx] = t[j];
                self.span_len[idx] = len;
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
        motor: &[f64],
        tau: &mut [f64],
    ) {
        let n = self.bodies.len();
        let nc = c.cables.count;
        self.size_cables(nc);
        let eta = c.friction;
        let theta_of = |i: usize| (q[D * i] * q[D * i] + q[D * i + 1] * q[D * i + 1]).sqrt();
        // Span lengths, gradients and rates.
        let mut rate = vec![0.0; n * nc];
        for i in 0..n {
            let jf = &self.bodies[i].jf;
            for j in 0..nc {
                let idx = i * nc + j;
                if i >= c.cables.ends[j] {
                    self.span_len[idx] = 0.0;
                    self.span_grad[idx] = [0.0; 4];
                    continue;
                }
                let (len, g) = span(jf, &c.cables.hole(i, j), &c.cables.hole(i + 1, j));
                self.span_len[idx] = len;
                self.span_grad[idx] = g;
                rate[idx] = (0..D)
                    .map(|k| g[k] * v.get(D * i + k).copied().unwrap_or(0.0))
                    .sum();
            }
        }
        // Rate of the cable length above each hole (hole i is below span i).
        let mut above = vec![0.0; n * nc];
        let mut acc = [0.0; MAX_CABLES];
        for i in (0..n).rev() {
            for j in 0..nc {
                acc[j] += rate[i * nc + j];
                above[i * nc + j] = acc[j];
            }
        }
        let mut t = [0.0f64; MAX_CABLES];
        for j in 0..nc {
            t[j] = motor.get(j).copied().unwrap_or(0.0).max(0.0);
        }
        for i in 0..n {
            let (alpha, eta_f) = if i == 0 {
                let a = theta_of(0) / 2.0;
                (a, 1.0 - eta * a.sin())
            } else {
                let (a0, a1) = (theta_of(i - 1) / 2.0, theta_of(i) / 2.0);
                (a0 + a1, (1.0 - eta * a0.sin()) * (1.0 - eta * a1.sin()))
            };
            for j in 0..nc {
                let w = -above[i * nc + j];
                t[j] *= eta_f
                    * (-c.coulomb * alpha * (w / super::effects::COULOMB_SLIP_SPEED).tanh()).exp();
            }
            for j in 0..nc {
                let idx = i * nc + j;
                if i >= c.cables.ends[j] {
                    self.tension[idx] = 0.0;
                    continue;
                }
                self.tension[idx] = t[j];
                let g = self.span_grad[idx];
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
        for i in 0..q.len() / D {
            let j = c.joint_of(i);
            let rest = c.rest_of(i);
            let lock = locks.get(i).copied().flatten();
            let jk = c.joint_k(i);
            for k in 0..D {
                let idx = D * i + k;
                tau[idx] -= jk[k] * (q[idx] - rest[k]) + j.d[k] * v[idx];
                if let Some(l) = lock {
                    tau[idx] -= c.lock_factor * (jk[k] * (q[idx] - l[k]) + j.d[k] * v[idx]);
                }
            }
            if c.segments.get(i).is_some_and(|s| s.axial_on_arc) {
                // Replace the chord spring by one on the arc length.
                let (ux, uy, ch) = (q[D * i], q[D * i + 1], q[D * i + 3]);
                tau[D * i + 3] += jk[3] * (ch - rest[3]);
                if let Some(l) = lock {
                    tau[D * i + 3] += c.lock_factor * jk[3] * (ch - l[3]);
                }
                let (arc, g) = arc_and_gradient(ux, uy, ch);
                let f = jk[3] * (arc - rest[3]);
                tau[D * i] -= f * g[0];
                tau[D * i + 1] -= f * g[1];
                tau[D * i + 3] -= f * g[2];
                if let Some(l) = lock {
                    let (arc_l, _) = arc_and_gradient(l[0], l[1], l[3]);
                    let fl = c.lock_factor * jk[3] * (arc - arc_l);
                    tau[D * i] -= fl * g[0];
                    tau[D * i + 1] -= fl * g[1];
                    tau[D * i + 3] -= fl * g[2];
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

    /// Kinematics at (q, v), the joint-space forces τ (joint springs, dampers,
    /// locks and cables) into `tau`, and for every body its spatial inertia
    /// (into `art_inertia`) and bias force V ×f I V − f_ext (into `art_bias`), f_ext being
    /// gravity and the external force.
    fn prepare(&mut self, c: &MbConsts, q: &[f64], v: &[f64], loads: &Loads, tau: &mut [f64]) {
        self.kinematics(q, v);
        tau.iter_mut().for_each(|x| *x = 0.0);
        Self::joint_forces(c, q, v, &loads.locks, tau);
        for (t, f) in tau.iter_mut().zip(&loads.creep) {
            *t += f;
        }
        self.cable_forces(c, q, v, &loads.motor, tau);
        self.term_forces(c, q, v, tau);
        for (i, b) in self.bodies.iter_mut().enumerate() {
            let mut f = c.gravity * c.mass_of(i);
            if let Some(fe) = loads.external.get(i) {
                f += fe;
            }
            b.art_inertia = c.inertia_world_of(i, &b.rot_world, &b.pos_world);
            b.art_bias = cross_f(&b.vel, &(b.art_inertia * b.vel)) - join(b.pos_world.cross(&f), f);
            if let Some(m) = loads.moments.get(i) {
                b.art_bias -= join(*m, Vector3::zeros());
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
        self.prepare(c, q, v, loads, tau);
        self.backward(tau);
        self.forward(qdd);
    }

    /// The generalised force F = M(q) q̈ = τ − (C q̇ + bias) at (q, v) under
    /// the loads, into `out`: joint, cable and lock forces τ minus the
    /// recursive Newton-Euler bias (velocity products, gravity, external
    /// forces) at q̈ = 0. No articulated-body pass. Calls `kinematics`.
    pub fn generalised_force(
        &mut self,
        c: &MbConsts,
        q: &[f64],
        v: &[f64],
        loads: &Loads,
        tau: &mut [f64],
        out: &mut [f64],
    ) {
        self.prepare(c, q, v, loads, tau);
        // Body accelerations at q̈ = 0 are the sums of the c terms below;
        // each body's force is I a plus its bias force.
        let mut acc = Vector6::zeros();
        for b in self.bodies.iter_mut() {
            acc += b.bias_accel;
            b.art_bias += b.art_inertia * acc;
        }
        let mut f_above = Vector6::zeros();
        for i in (0..self.bodies.len()).rev() {
            let b = &self.bodies[i];
            f_above += b.art_bias;
            let g = b.s.transpose() * f_above;
            for k in 0..D {
                out[D * i + k] = tau[D * i + k] - g[k];
            }
        }
    }

    /// ABA backward pass: articulated inertias and bias forces, with the
    /// velocity-product terms.
    fn backward(&mut self, tau: &[f64]) {
        let n = self.bodies.len();
        for i in (0..n).rev() {
            let (lower, upper) = self.bodies.split_at_mut(i);
            let b = &mut upper[0];
            let ti = Vector4::new(tau[D * i], tau[D * i + 1], tau[D * i + 2], tau[D * i + 3]);
            let (w, linv, proj) = articulate(&b.art_inertia, &b.s, None);
            let scaled = linv * (ti - b.s.transpose() * b.art_bias);
            b.w = w;
            b.linv = linv;
            b.scaled_force = scaled;
            if i > 0 {
                let parent = &mut lower[i - 1];
                parent.art_bias += b.art_bias + w * scaled + proj * b.bias_accel;
                parent.art_inertia += proj;
            }
        }
    }

    /// ABA forward pass: joint accelerations into `qdd`.
    fn forward(&mut self, qdd: &mut [f64]) {
        let mut parent_acc = Vector6::zeros();
        for (i, b) in self.bodies.iter_mut().enumerate() {
            let a = parent_acc + b.bias_accel;
            // x = L⁻ᵀ (L⁻¹ u − Wᵀ a) = D⁻¹ (u − Uᵀ a).
            let x = b.linv.transpose() * (b.scaled_force - b.w.transpose() * a);
            for k in 0..D {
                qdd[D * i + k] = x[k];
            }
            parent_acc = a + b.s * x;
        }
    }

    /// Factor W = M(q) + shift at the q of the last `kinematics` call, with
    /// `shift` the per-segment stiffness-damping shift γhD + γ²h²K:
    /// articulated inertias with each joint's shift added (the
    /// `M + γhD + γ²h²K` of the Rosenbrock-W step).
    pub fn factor_w(&mut self, c: &MbConsts, shift: &[Matrix4<f64>]) {
        let n = self.bodies.len();
        let mut child: Option<Matrix6<f64>> = None;
        for i in (0..n).rev() {
            let b = &self.bodies[i];
            let mut ia = c.inertia_world_of(i, &b.rot_world, &b.pos_world);
            if let Some(ch) = child {
                ia += ch;
            }
            let (w, linv, proj) = articulate(&ia, &b.s, Some(&shift[i]));
            child = Some(proj);
            self.wf[i] = WFactor { s: b.s, w, linv };
        }
    }

    /// Solve W x = rhs in place with the factors of the last `factor_w`.
    pub fn solve_w(&self, rhs: &mut [f64]) {
        let n = self.wf.len();
        let mut child_pa = Vector6::zeros();
        // Backward: y_i = L⁻¹ (rhs_i − Sᵀ p), p ← p + W y_i (p: the force the
        // bodies above pass down, world coordinates).
        for i in (0..n).rev() {
            let f = &self.wf[i];
            let ti = Vector4::new(rhs[D * i], rhs[D * i + 1], rhs[D * i + 2], rhs[D * i + 3]);
            let y = f.linv * (ti - f.s.transpose() * child_pa);
            for k in 0..D {
                rhs[D * i + k] = y[k];
            }
            child_pa += f.w * y;
        }
        // Forward: x_i = L⁻ᵀ (y_i − Wᵀ a_parent), a_i = a_parent + S x_i.
        let mut parent_acc = Vector6::zeros();
        for i in 0..n {
            let f = &self.wf[i];
            let y = Vector4::new(rhs[D * i], rhs[D * i + 1], rhs[D * i + 2], rhs[D * i + 3]);
            let x = f.linv.transpose() * (y - f.w.transpose() * parent_acc);
            for k in 0..D {
                rhs[D * i + k] = x[k];
            }
            parent_acc += f.s * x;
        }
    }

    /// World pose of guider i (0-based body index): rotation, position (m).
    pub fn pose(&self, i: usize) -> (Matrix3<f64>, Vector3<f64>) {
        (self.bodies[i].rot_world, self.bodies[i].pos_world)
    }

    /// Spatial velocity of guider i in its own frame (rad/s, m/s of its
    /// centre).
    pub fn velocity(&self, i: usize) -> Vector6<f64> {
        let b = &self.bodies[i];
        let (w, v0) = (ang(&b.vel), lin(&b.vel));
        let rt = b.rot_world.transpose();
        join(rt * w, rt * (v0 + w.cross(&b.pos_world)))
    }

    /// Span tensions (N) and lengths (m) of every cable below guider i
    /// (0-based body index; 0 for cables that end lower), after `accel` or
    /// `generalised_force`.
    pub fn spans(&self, i: usize) -> (&[f64], &[f64]) {
        let nc = self.tension.len() / self.bodies.len().max(1);
        let r = i * nc..(i + 1) * nc;
        (&self.tension[r.clone()], &self.span_len[r])
    }

    /// Kinetic energy, J, at the velocities of the last `kinematics` call.
    pub fn kinetic_energy(&self, c: &MbConsts) -> f64 {
        self.bodies
            .iter()
            .enumerate()
            .map(|(i, b)| {
                let iw = c.inertia_world_of(i, &b.rot_world, &b.pos_world);
                0.5 * b.vel.dot(&(iw * b.vel))
            })
            .sum()
    }

    /// Generalised gravity and external forces Σ J_vᵀ F at the q of the last
    /// `kinematics` call (velocities ignored), added into `tau`: the recursive
    /// Newton-Euler pass with zero velocity and acceleration.
    /// `moments` (world, N·m, per guider) may be empty.
    pub fn static_loads(
        &self,
        c: &MbConsts,
        external: &[Vector3<f64>],
        moments: &[Vector3<f64>],
        tau: &mut [f64],
    ) {
        let mut f_above = Vector6::zeros();
        for i in (0..self.bodies.len()).rev() {
            let b = &self.bodies[i];
            let mut fw = c.gravity * c.mass_of(i);
            if let Some(f) = external.get(i) {
                fw += f;
            }
            f_above += join(b.pos_world.cross(&fw), fw);
            if let Some(m) = moments.get(i) {
                f_above += join(*m, Vector3::zeros());
            }
            let g = b.s.transpose() * f_above;
            for k in 0..D {
                tau[D * i + k] += g[k];
            }
        }
    }

    /// Joint, cable and lock forces (no inertia) at (q, v=0), added into
    /// `tau`. Viscoelastic chambers are relaxed (a pose held for long): their
    /// Maxwell arms carry no force, so each spring acts at its relaxed rate
    /// r k.
    pub fn internal_static(&mut self, c: &MbConsts, q: &[f64], loads: &Loads, tau: &mut [f64]) {
        let zero = vec![0.0; q.len()];
        Self::joint_forces(c, q, &zero, &loads.locks, tau);
        if let Some(ve) = c.creep {
            let arm = ve.arm();
            for (idx, x) in c.displacement(q).enumerate() {
                tau[idx] += arm * c.joint_k(idx / D)[idx % D] * x;
            }
        }
        self.cable_forces(c, q, &zero, &loads.motor, tau);
        self.term_forces(c, q, &zero, tau);
    }

    /// The chamber terms' generalised forces at (q, v), added into `tau`;
    /// a `tension` term reads the tensions of the last `cable_forces` call.
    fn term_forces(&self, c: &MbConsts, q: &[f64], v: &[f64], tau: &mut [f64]) {
        let nc = c.cables.count;
        for t in &c.terms {
            for i in t.first..=t.last.min(q.len() / D - 1) {
                let idx = D * i + t.dof;
                let x = q[idx] - c.rest_of(i)[t.dof];
                let tension = self.tension.get(i * nc + t.cable).copied().unwrap_or(0.0);
                tau[idx] += t.force(i, x, v[idx], tension);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn consts(n: usize) -> MbConsts {
        MbConsts {
            n,
            mass: 0.042,
            inertia: Matrix3::from_diagonal(&Vector3::new(7.4e-6, 7.4e-6, 13.1e-6)),
            joint: JointConsts {
                k: [1.76, 1.76, 3.7, 5136.0],
                d: [0.03; 4],
                q0: [0.0, 0.0, 0.0, 0.057],
            },
            hole_radius: 0.02,
            hole_scale: [1.0; 3],
            segment_bend: vec![],
            friction: 0.1,
            gravity: Vector3::new(0.0, 0.0, -9.81),
            lock_factor: 0.0,
            extra_mass: vec![],
            cubic: 0.0,
            coulomb: 0.0,
            rest: vec![],
            creep: None,
            segments: vec![],
            cables: CableTable::srcbot(n, 0.02, &[1.0; 3]),
            terms: Vec::new(),
        }
    }

    /// A joint inertia with no Cholesky factor (here a body without mass or
    /// inertia) gives NaN, never zero, so the step's finiteness check
    /// reports it instead of integrating q̈ = 0.
    #[test]
    fn singular_joint_inertia_is_not_silent() {
        let mut s = Matrix6x4::zeros();
        for k in 0..4 {
            s[(k, k)] = 1.0;
        }
        let (w, linv, proj) = articulate(&Matrix6::zeros(), &s, None);
        assert!(linv.iter().all(|x| x.is_nan()), "{linv}");
        assert!(w.iter().any(|x| x.is_nan()) && proj.iter().any(|x| x.is_nan()));
        // A positive definite one factors to finite numbers.
        let (_, linv, _) = articulate(&Matrix6::identity(), &s, None);
        assert!(linv.iter().all(|x| x.is_finite()));
    }

    /// Inverse dynamics and the ABA agree: the generalised force F of
    /// `generalised_force` solved with the mass matrix (the W factorisation
    /// with zero stiffness-damping shift) is the ABA's q̈. Both are exact O(n) forms of the
    /// same equations, so the tolerance is rounding: 1e-9 of the largest q̈.
    #[test]
    fn inverse_dynamics_matches_the_aba() {
        let n = 6;
        let c = consts(n);
        let mut q = vec![0.0; 4 * n];
        let mut v = vec![0.0; 4 * n];
        for i in 0..n {
            let x = i as f64;
            q[4 * i..4 * i + 4].copy_from_slice(&[
                0.1 * x.sin(),
                0.2 - 0.05 * x,
                0.3 * x.cos(),
                0.055,
            ]);
            v[4 * i..4 * i + 4].copy_from_slice(&[1.0 - 0.3 * x, 0.5 * x.cos(), -0.7, 0.01 * x]);
        }
        let loads = Loads {
            motor: vec![3.0, 7.0, 1.0],
            moments: vec![],
            external: (0..n)
                .map(|i| Vector3::new(0.1 * i as f64, -0.2, 0.05))
                .collect(),
            locks: vec![None; n],
            creep: vec![],
        };
        let mut ws = MbWorkspace::new(n);
        let (mut tau, mut a, mut f) = (vec![0.0; 4 * n], vec![0.0; 4 * n], vec![0.0; 4 * n]);
        ws.accel(&c, &q, &v, &loads, &mut tau, &mut a);
        ws.generalised_force(&c, &q, &v, &loads, &mut tau, &mut f);
        ws.factor_w(&c, &vec![Matrix4::zeros(); n]);
        ws.solve_w(&mut f);
        let scale = a.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        for k in 0..4 * n {
            assert!(
                (f[k] - a[k]).abs() < 1e-9 * scale,
                "coordinate {k}: {} vs {}",
                f[k],
                a[k]
            );
        }
    }

    /// The span gradient against central differences of the span length
    /// through the full kinematics (step 1e-6: truncation ~1e-12, rounding
    /// ~1e-10 of the length scale, so tolerance 1e-8 m per unit coordinate).
    #[test]
    fn span_gradient_matches_finite_differences() {
        let r = 0.02;
        let mut ws = MbWorkspace::new(1);
        let len_at = |ws: &mut MbWorkspace, q: &[f64], j: usize| {
            ws.kinematics(q, &[0.0; 4]);
            let h = kinematics::hole(r, j);
            span(&ws.bodies[0].jf, &h, &h)
        };
        for q in [
            [0.3, -0.2, 0.4, 0.05],
            [1e-4, -2e-4, 0.1, 0.057],
            [-0.9, 0.6, -1.2, 0.045],
        ] {
            for j in 0..3 {
                let (_, g) = len_at(&mut ws, &q, j);
                for k in 0..4 {
                    let (mut qp, mut qm) = (q, q);
                    qp[k] += 1e-6;
                    qm[k] -= 1e-6;
                    let fd = (len_at(&mut ws, &qp, j).0 - len_at(&mut ws, &qm, j).0) / 2e-6;
                    assert!(
                        (fd - g[k]).abs() < 1e-8,
                        "q {q:?} cable {j} coordinate {k}: {} vs {fd}",
                        g[k]
                    );
                }
            }
        }
    }
}
