//! Integrators over a second-order system q̈ = a(q, q̇), inputs held over a step.
//!
//! - [`ros2_step`]: the two-stage Rosenbrock-W method ROS2 of Verwer, Spee,
//!   Blom & Hundsdorfer (SIAM J. Sci. Comput. 20, 1999): second order for any
//!   approximation of the Jacobian, L-stable. We take the root
//!   γ = 1 − 1/√2 (not Verwer's 1 + 1/√2): both are L-stable, but the larger
//!   one damps an oscillation at ωh = 0.7 (the 107 Hz axial mode at 1 ms) by
//!   19% per step, the smaller one by 0.1%. Its matrix uses
//!   J ≈ [[0, I], [-M⁻¹K, -M⁻¹D]] with K, D the springs and dampers (and
//!   engaged locks), so the stiff damping of the light guiders and the axial
//!   springs are implicit and dt = 1-5 ms is stable.
//! - [`ros2x_step`]: ROS2 with Richardson extrapolation, third order.
//! - [`ros34pw2_step`]: the four-stage Rosenbrock-W method ROS34PW2 of Rang &
//!   Angermann (2005): third order for any approximate Jacobian, L-stable.
//! - [`ros23_tableau`] with [`rosw_step`]: a two-stage Rosenbrock-W method,
//!   second order for any matrix and third order with the exact Jacobian,
//!   A-stable; the cost of ROS2 with about half its error on the robot.
//! - [`rk4_step`]: classical RK4 (explicit).
//! - [`Dopri5`]: adaptive Dormand-Prince 5(4) with a PI step controller.
//!
//! Each Rosenbrock-W step starts with [`System::stage0`], which a system may
//! answer by inverse dynamics (the generalised force M a needs no solve).

/// What an integrator needs of a mechanical system.
pub trait System {
    /// Number of generalised coordinates.
    fn dim(&self) -> usize;
    /// Accelerations at (q, v) into `a`.
    fn accel(&mut self, q: &[f64], v: &[f64], a: &mut [f64]);
    /// Factor W = M(q) + γh D + (γh)² K at the q of the last `accel` call.
    fn factor_w(&mut self, gh: f64);
    /// Solve W x = rhs in place.
    fn solve_w(&mut self, rhs: &mut [f64]);
    /// out = D r_v + K (r_x + gh r_v).
    fn apply_kd(&self, gh: f64, rx: &[f64], rv: &[f64], out: &mut [f64]);
    /// The first stage of a Rosenbrock-W step at (q, v): factor W at q, then
    /// solve (I − γhJ) u = s (v, a(q, v)) for u = (u_x, u_v). This default
    /// evaluates a and solves. A system that gets the generalised force
    /// F = M a by inverse dynamics (no solve) can override it with
    /// u_v = W⁻¹ s (F − γh K v), u_x = s v + γh u_v (the velocity rows of the
    /// stage equations times M).
    #[allow(clippy::too_many_arguments)]
    fn stage0(
        &mut self,
        q: &[f64],
        v: &[f64],
        gh: f64,
        s: f64,
        ux: &mut [f64],
        uv: &mut [f64],
        tmp: &mut [f64],
    ) where
        Self: Sized,
    {
        self.accel(q, v, uv);
        self.factor_w(gh);
        for k in 0..q.len() {
            ux[k] = s * v[k];
            uv[k] *= s;
        }
        w_solve(self, gh, ux, uv, tmp);
    }
}

/// γ of ROS2 for the multibody formulation: the root 1 − 1/√2, which damps
/// oscillations little.
pub const ROS2_GAMMA: f64 = 1.0 - std::f64::consts::FRAC_1_SQRT_2;
/// Verwer's γ = 1 + 1/√2: heavily damping, more robust when the matrix is a
/// poor approximation of the Jacobian (the paper formulation).
pub const ROS2_GAMMA_ROBUST: f64 = 1.0 + std::f64::consts::FRAC_1_SQRT_2;

/// Scratch buffers of the integrators, sized for one system by
/// [`Buffers::new`] (there is no empty default: every buffer has the
/// system's length).
#[derive(Clone, Debug)]
pub struct Buffers {
    a: Vec<f64>,
    k1x: Vec<f64>,
    k1v: Vec<f64>,
    k2x: Vec<f64>,
    k2v: Vec<f64>,
    q2: Vec<f64>,
    v2: Vec<f64>,
    tmp: Vec<f64>,
    /// Stage vectors of length 2n (positions and velocities).
    stages: [Vec<f64>; STAGE_BUFFERS],
}

/// How many stage vectors [`Buffers`] holds (the Rosenbrock-W steps use up
/// to nine).
const STAGE_BUFFERS: usize = 9;

impl Buffers {
    pub fn new(n: usize) -> Self {
        let z = vec![0.0; n];
        Self {
            a: z.clone(),
            k1x: z.clone(),
            k1v: z.clone(),
            k2x: z.clone(),
            k2v: z.clone(),
            q2: z.clone(),
            v2: z.clone(),
            tmp: z.clone(),
            stages: std::array::from_fn(|_| vec![0.0; 2 * n]),
        }
    }
}

/// Solve (I - γhJ) k = r for the approximate J: with W = M + γhD + (γh)²K,
/// k_v = r_v - W⁻¹ γh (D r_v + K (r_x + γh r_v)), k_x = r_x + γh k_v.
/// (Uses W⁻¹M = I - W⁻¹(γhD + (γh)²K), so M itself is never formed.)
fn w_solve<S: System>(sys: &mut S, gh: f64, kx: &mut [f64], kv: &mut [f64], tmp: &mut [f64]) {
    sys.apply_kd(gh, kx, kv, tmp);
    tmp.iter_mut().for_each(|x| *x *= gh);
    sys.solve_w(tmp);
    for i in 0..kv.len() {
        kv[i] -= tmp[i];
        kx[i] += gh * kv[i];
    }
}

/// One ROS2 step of size h.
pub fn ros2_step<S: System>(
    sys: &mut S,
    q: &mut [f64],
    v: &mut [f64],
    h: f64,
    gamma: f64,
    b: &mut Buffers,
) {
    let n = q.len();
    let gh = gamma * h;
    sys.stage0(q, v, gh, 1.0, &mut b.k1x, &mut b.k1v, &mut b.tmp);
    for i in 0..n {
        b.q2[i] = q[i] + h * b.k1x[i];
        b.v2[i] = v[i] + h * b.k1v[i];
    }
    sys.accel(&b.q2, &b.v2, &mut b.a);
    for i in 0..n {
        b.k2x[i] = b.v2[i] - 2.0 * b.k1x[i];
        b.k2v[i] = b.a[i] - 2.0 * b.k1v[i];
    }
    w_solve(sys, gh, &mut b.k2x, &mut b.k2v, &mut b.tmp);
    for i in 0..n {
        q[i] += h * (1.5 * b.k1x[i] + 0.5 * b.k2x[i]);
        v[i] += h * (1.5 * b.k1v[i] + 0.5 * b.k2v[i]);
    }
}

/// ROS2 with one Richardson extrapolation: two half steps and one full step,
/// combined as (4 y_{h/2,h/2} − y_h)/3, which cancels the leading h³ local
/// error term and makes the method third order (for any approximate
/// Jacobian). Its stability function (4R(z/2)² − R(z))/3 still vanishes at
/// infinity, so the stiff damping stays damped. Costs three ROS2 steps.
pub fn ros2x_step<S: System>(
    sys: &mut S,
    q: &mut [f64],
    v: &mut [f64],
    h: f64,
    gamma: f64,
    b: &mut Buffers,
) {
    let n = q.len();
    let mut qf = std::mem::take(&mut b.stages[0]);
    let mut vf = std::mem::take(&mut b.stages[1]);
    qf.truncate(n);
    vf.truncate(n);
    qf.copy_from_slice(q);
    vf.copy_from_slice(v);
    ros2_step(sys, &mut qf, &mut vf, h, gamma, b);
    ros2_step(sys, q, v, 0.5 * h, gamma, b);
    ros2_step(sys, q, v, 0.5 * h, gamma, b);
    for i in 0..n {
        q[i] += (q[i] - qf[i]) / 3.0;
        v[i] += (v[i] - vf[i]) / 3.0;
    }
    qf.resize(2 * n, 0.0);
    vf.resize(2 * n, 0.0);
    b.stages[0] = qf;
    b.stages[1] = vf;
}

/// γ of ROS34PW2 (digits as published).
#[allow(clippy::excessive_precision)]
pub const ROS34PW2_GAMMA: f64 = 4.358_665_215_084_590_0e-1;

/// ROS34PW2 (Rang & Angermann, BIT 45, 2005) in its published form:
/// `(I − γhJ) k_i = h f(y0 + Σ α_ij k_j) + hJ Σ γ_ij k_j`, `y1 = y0 + Σ b_i k_i`.
/// Returns (α, Γ with γ on its diagonal, b).
#[allow(clippy::type_complexity, clippy::excessive_precision)]
fn ros34pw2_published() -> ([[f64; 4]; 4], [[f64; 4]; 4], [f64; 4]) {
    let g = ROS34PW2_GAMMA;
    let alpha = [
        [0.0; 4],
        [8.717_330_430_169_180_1e-1, 0.0, 0.0, 0.0],
        [
            8.445_706_001_536_942_3e-1,
            -1.129_906_423_648_418_5e-1,
            0.0,
            0.0,
        ],
        [0.0, 0.0, 1.0, 0.0],
    ];
    let gam = [
        [g, 0.0, 0.0, 0.0],
        [-8.717_330_430_169_180_1e-1, g, 0.0, 0.0],
        [
            -9.033_805_701_304_408_2e-1,
            5.418_067_238_809_532_6e-2,
            g,
            0.0,
        ],
        [
            2.421_238_070_609_534_6e-1,
            -1.223_250_583_904_514_7,
            5.452_602_553_351_021_4e-1,
            g,
        ],
    ];
    let b = [
        2.421_238_070_609_534_6e-1,
        -1.223_250_583_904_514_7,
        1.545_260_255_335_102_0,
        4.358_665_215_084_590_0e-1,
    ];
    (alpha, gam, b)
}

/// The transformed coefficients (Hairer & Wanner, Solving ODEs II, IV.7)
/// that need no Jacobian-vector products: with `u_i = Σ_j Γ_ij k_j`,
/// `(I − γhJ) u_i = γh f(y0 + Σ a_ij u_j) + γ Σ c_ij u_j`, `y1 = y0 + Σ m_j u_j`,
/// where `a = αΓ⁻¹`, `c = diag(1/γ) − Γ⁻¹`, `m = bΓ⁻¹`. Up to four stages.
#[derive(Clone, Copy, Debug)]
pub struct RosTableau {
    /// Number of stages (1..=4).
    pub stages: usize,
    /// The diagonal γ of Γ.
    pub gamma: f64,
    pub a: [[f64; 4]; 4],
    pub c: [[f64; 4]; 4],
    pub m: [f64; 4],
}

impl RosTableau {
    /// Transform a method given as published: `(I − γhJ) k_i = h f(y0 + Σ
    /// α_ij k_j) + hJ Σ γ_ij k_j`, `y1 = y0 + Σ b_i k_i` (Γ lower triangular
    /// with γ on its diagonal; only the first `stages` rows are read).
    pub fn from_published(
        stages: usize,
        alpha: [[f64; 4]; 4],
        gam: [[f64; 4]; 4],
        b: [f64; 4],
    ) -> Self {
        let s = stages;
        // Γ⁻¹ of the lower-triangular Γ by forward substitution.
        let mut inv = [[0.0; 4]; 4];
        for col in 0..s {
            for i in col..s {
                let mut acc = if i == col { 1.0 } else { 0.0 };
                for k in col..i {
                    acc -= gam[i][k] * inv[k][col];
                }
                inv[i][col] = acc / gam[i][i];
            }
        }
        let mut t = RosTableau {
            stages: s,
            gamma: gam[0][0],
            a: [[0.0; 4]; 4],
            c: [[0.0; 4]; 4],
            m: [0.0; 4],
        };
        for i in 0..s {
            for j in 0..s {
                t.a[i][j] = (0..s).map(|k| alpha[i][k] * inv[k][j]).sum();
                t.c[i][j] = if i == j { 1.0 / gam[i][i] } else { 0.0 } - inv[i][j];
            }
            t.m[i] = (0..s).map(|k| b[k] * inv[k][i]).sum();
        }
        t
    }
}

/// [`RosTableau`] of ROS34PW2.
pub fn ros34pw2_tableau() -> RosTableau {
    let (alpha, gam, b) = ros34pw2_published();
    RosTableau::from_published(4, alpha, gam, b)
}

/// γ of [`ros23_tableau`]: (3 + √3)/6, the root that makes a two-stage
/// Rosenbrock method third order with the exact Jacobian (and A-stable).
pub const ROS23_GAMMA: f64 = 0.788_675_134_594_812_9;

/// A two-stage Rosenbrock-W method: α21 = 2/3, b = (1/4, 3/4),
/// γ = (3 + √3)/6, γ21 = (1/2 − γ)/b2 − α21. Its W-method conditions of
/// order 2 hold for any matrix (b2 α21 = 1/2, b2 γ21 = −γ), and with the
/// exact Jacobian it is of order 3 (b2 α21² = 1/3, γ² − γ + 1/6 = 0). The
/// springs and dampers of the chain's matrix are exact for the linear
/// axial and bending oscillations, so those keep third-order phase at two
/// evaluations per step. A-stable, with R(∞) = (γ² − 2γ + 1/2)/γ² = −0.732:
/// not L-stable, a very stiff component is damped by 0.73 per step.
pub fn ros23_tableau() -> RosTableau {
    let g = ROS23_GAMMA;
    let a21 = 2.0 / 3.0;
    let b2 = 0.75;
    let g21 = (0.5 - g) / b2 - a21;
    let mut alpha = [[0.0; 4]; 4];
    alpha[1][0] = a21;
    let mut gam = [[0.0; 4]; 4];
    gam[0][0] = g;
    gam[1][1] = g;
    gam[1][0] = g21;
    RosTableau::from_published(2, alpha, gam, [1.0 - b2, b2, 0.0, 0.0])
}

/// One step of size h of the Rosenbrock-W method `tab` (here the same
/// springs-and-dampers matrix as ROS2): `tab.stages` `accel` calls and as
/// many solves with one factorisation.
pub fn rosw_step<S: System>(
    sys: &mut S,
    q: &mut [f64],
    v: &mut [f64],
    h: f64,
    tab: &RosTableau,
    b: &mut Buffers,
) {
    let n = q.len();
    let g = tab.gamma;
    let gh = g * h;
    let ns = tab.stages;
    let [_, _, s2, s3, s4, s5, _, _, _] = &mut b.stages;
    let mut u: [&mut Vec<f64>; 4] = [s2, s3, s4, s5];
    // Stage 0 at y0 (it also factors W).
    {
        let (ux, uv) = u[0].split_at_mut(n);
        sys.stage0(q, v, gh, gh, ux, uv, &mut b.tmp);
    }
    for i in 1..ns {
        // Stage point Y_i = y0 + Σ_{j<i} a_ij u_j, and f(Y_i) = (v, a).
        for k in 0..n {
            let (mut dq, mut dv) = (0.0, 0.0);
            for (j, uj) in u.iter().enumerate().take(i) {
                dq += tab.a[i][j] * uj[k];
                dv += tab.a[i][j] * uj[n + k];
            }
            b.q2[k] = q[k] + dq;
            b.v2[k] = v[k] + dv;
        }
        sys.accel(&b.q2, &b.v2, &mut b.a);
        let (done, rest) = u.split_at_mut(i);
        let ui = &mut *rest[0];
        for k in 0..n {
            let (mut cx, mut cv) = (0.0, 0.0);
            for (j, uj) in done.iter().enumerate() {
                cx += tab.c[i][j] * uj[k];
                cv += tab.c[i][j] * uj[n + k];
            }
            ui[k] = gh * b.v2[k] + g * cx;
            ui[n + k] = gh * b.a[k] + g * cv;
        }
        let (ux, uv) = ui.split_at_mut(n);
        w_solve(sys, gh, ux, uv, &mut b.tmp);
    }
    for k in 0..n {
        let (mut dq, mut dv) = (0.0, 0.0);
        for (j, uj) in u.iter().enumerate().take(ns) {
            dq += tab.m[j] * uj[k];
            dv += tab.m[j] * uj[n + k];
        }
        q[k] += dq;
        v[k] += dv;
    }
}

/// One ROS34PW2 step of size h: a four-stage Rosenbrock-W method of order 3
/// for any approximation of the Jacobian (here the same springs-and-dampers
/// matrix as ROS2), L-stable and stiffly accurate. Four `accel` calls and four
/// solves with one factorisation: about twice the cost of ROS2.
pub fn ros34pw2_step<S: System>(
    sys: &mut S,
    q: &mut [f64],
    v: &mut [f64],
    h: f64,
    tab: &RosTableau,
    b: &mut Buffers,
) {
    debug_assert_eq!(tab.stages, 4);
    rosw_step(sys, q, v, h, tab, b);
}

/// Derivative of the first-order state y = (q, v) into `dy`.
fn deriv<S: System>(sys: &mut S, y: &[f64], dy: &mut [f64]) {
    let n = y.len() / 2;
    let (q, v) = y.split_at(n);
    let (dq, dv) = dy.split_at_mut(n);
    dq.copy_from_slice(v);
    sys.accel(q, v, dv);
}

/// One classical RK4 step of size h.
pub fn rk4_step<S: System>(sys: &mut S, q: &mut [f64], v: &mut [f64], h: f64, b: &mut Buffers) {
    let n = q.len();
    let [y, k1, k2, k3, k4, yt, ..] = &mut b.stages;
    y[..n].copy_from_slice(q);
    y[n..].copy_from_slice(v);
    deriv(sys, y, k1);
    for i in 0..2 * n {
        yt[i] = y[i] + 0.5 * h * k1[i];
    }
    deriv(sys, yt, k2);
    for i in 0..2 * n {
        yt[i] = y[i] + 0.5 * h * k2[i];
    }
    deriv(sys, yt, k3);
    for i in 0..2 * n {
        yt[i] = y[i] + h * k3[i];
    }
    deriv(sys, yt, k4);
    for i in 0..2 * n {
        y[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
    q.copy_from_slice(&y[..n]);
    v.copy_from_slice(&y[n..]);
}

/// Adaptive Dormand-Prince 5(4) state: the step size carried between calls.
#[derive(Clone, Debug, PartialEq)]
pub struct Dopri5 {
    /// Next trial step, s.
    pub h: f64,
    /// Relative and absolute tolerances.
    pub rtol: f64,
    pub atol: f64,
    /// Accepted and rejected steps so far.
    pub accepted: u64,
    pub rejected: u64,
    err_prev: f64,
}

/// Errors of the adaptive solver.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AdaptiveError {
    /// The step size fell below the floor: the problem is too stiff or singular.
    #[error("adaptive step fell to {h:e} s at t = {t} s")]
    StepTooSmall { t: f64, h: f64 },
}

const A: [[f64; 6]; 6] = [
    [1.0 / 5.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0, 0.0],
    [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0, 0.0],
    [
        19372.0 / 6561.0,
        -25360.0 / 2187.0,
        64448.0 / 6561.0,
        -212.0 / 729.0,
        0.0,
        0.0,
    ],
    [
        9017.0 / 3168.0,
        -355.0 / 33.0,
        46732.0 / 5247.0,
        49.0 / 176.0,
        -5103.0 / 18656.0,
        0.0,
    ],
    [
        35.0 / 384.0,
        0.0,
        500.0 / 1113.0,
        125.0 / 192.0,
        -2187.0 / 6784.0,
        11.0 / 84.0,
    ],
];
/// 5th-order weights minus 4th-order weights (error estimate), stages 1..7.
const E: [f64; 7] = [
    71.0 / 57600.0,
    0.0,
    -71.0 / 16695.0,
    71.0 / 1920.0,
    -17253.0 / 339200.0,
    22.0 / 525.0,
    -1.0 / 40.0,
];

impl Dopri5 {
    pub fn new(rtol: f64, atol: f64, h0: f64) -> Self {
        Self {
            h: h0,
            rtol,
            atol,
            accepted: 0,
            rejected: 0,
            err_prev: 1e-4,
        }
    }

    /// Advance (q, v) from t by exactly `span` seconds with adaptive substeps.
    pub fn advance<S: System>(
        &mut self,
        sys: &mut S,
        q: &mut [f64],
        v: &mut [f64],
        t: f64,
        span: f64,
        b: &mut Buffers,
    ) -> Result<(), AdaptiveError> {
        let n = q.len();
        let m = 2 * n;
        let (ybuf, k) = b.stages.split_at_mut(2);
        let (y, yt) = ybuf.split_at_mut(1);
        let (y, yt) = (&mut y[0], &mut yt[0]);
        y[..n].copy_from_slice(q);
        y[n..].copy_from_slice(v);
        deriv(sys, y, &mut k[0]);
        let mut done = 0.0;
        while done < span {
            let last = self.h >= span - done;
            let h = if last { span - done } else { self.h };
            if h < 1e-14 * span.max(1e-3) && !last {
                return Err(AdaptiveError::StepTooSmall { t: t + done, h });
            }
            // Stages 2..7; stage 7 is evaluated at the 5th-order solution (FSAL).
            for s in 0..6 {
                let (prev, rest) = k.split_at_mut(s + 1);
                for i in 0..m {
                    let mut acc = 0.0;
                    for (j, kj) in prev.iter().enumerate() {
                        acc += A[s][j] * kj[i];
                    }
                    yt[i] = y[i] + h * acc;
                }
                deriv(sys, yt, &mut rest[0]);
            }
            let mut err = 0.0;
            for i in 0..m {
                let mut e = 0.0;
                for (j, kj) in k.iter().enumerate().take(7) {
                    e += E[j] * kj[i];
                }
                let sc = self.atol + self.rtol * y[i].abs().max(yt[i].abs());
                let r = h * e / sc;
                err += r * r;
            }
            let err = (err / m as f64).sqrt();
            if !err.is_finite() {
                self.h = h * 0.1;
                self.rejected += 1;
                continue;
            }
            if err <= 1.0 {
                // PI step control (Hairer, Nørsett & Wanner, II.4), α = 0.7/5, β = 0.4/5.
                let fac = (0.9 * err.max(1e-10).powf(-0.7 / 5.0) * self.err_prev.powf(0.4 / 5.0))
                    .clamp(0.2, 5.0);
                self.err_prev = err.max(1e-4);
                y.copy_from_slice(yt);
                let (first, rest) = k.split_at_mut(1);
                first[0].copy_from_slice(&rest[5]);
                done += h;
                self.accepted += 1;
                if last {
                    // Keep the controller's step for the next call unless this
                    // one was cut short by the end of the span.
                    if h * fac < self.h {
                        self.h = h * fac;
                    }
                    break;
                }
                self.h = h * fac;
            } else {
                self.h = h * (0.9 * err.powf(-0.2)).clamp(0.1, 0.9);
                self.rejected += 1;
            }
        }
        q.copy_from_slice(&y[..n]);
        v.copy_from_slice(&y[n..]);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A Duffing oscillator q̈ = −k q − d q̇ − ε q³ (unit mass) whose W-matrix
    /// uses only k and d: the cubic term is left out of the Jacobian, as the
    /// cable and gravity terms are in the robot, so this checks the W-method
    /// property (order for an approximate Jacobian).
    struct Duffing {
        k: f64,
        d: f64,
        eps: f64,
        w: f64,
    }

    impl System for Duffing {
        fn dim(&self) -> usize {
            1
        }
        fn accel(&mut self, q: &[f64], v: &[f64], a: &mut [f64]) {
            a[0] = -self.k * q[0] - self.d * v[0] - self.eps * q[0].powi(3);
        }
        fn factor_w(&mut self, gh: f64) {
            self.w = 1.0 + gh * self.d + gh * gh * self.k;
        }
        fn solve_w(&mut self, rhs: &mut [f64]) {
            rhs[0] /= self.w;
        }
        fn apply_kd(&self, gh: f64, rx: &[f64], rv: &[f64], out: &mut [f64]) {
            out[0] = self.d * rv[0] + self.k * (rx[0] + gh * rv[0]);
        }
    }

    /// Final (q, v/√k) after 2 s: the energy-norm error of it does not pass
    /// through zero as the phase error grows (a single coordinate would).
    type StepFn<'a> = &'a dyn Fn(&mut Duffing, &mut [f64], &mut [f64], f64, &mut Buffers);

    fn run(step: StepFn<'_>, h: f64, eps: f64) -> [f64; 2] {
        let mut sys = Duffing {
            k: 40.0,
            d: 0.3,
            eps,
            w: 1.0,
        };
        let mut b = Buffers::new(1);
        let (mut q, mut v) = ([0.8], [0.0]);
        let steps = (2.0 / h).round() as usize;
        for _ in 0..steps {
            step(&mut sys, &mut q, &mut v, h, &mut b);
        }
        [q[0], v[0] / sys.k.sqrt()]
    }

    fn gap(a: [f64; 2], b: [f64; 2]) -> f64 {
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
    }

    /// Errors against an RK4 reference at h = 1e-5 s (its error ~ h^4 ~ 1e-20,
    /// far below the differences measured) for each step in `hs`; each
    /// halving must show an observed order within `range`. `eps` is the
    /// cubic coefficient the W-matrix leaves out (0: the matrix is exact).
    fn assert_order_eps(step: StepFn<'_>, hs: [f64; 3], range: std::ops::Range<f64>, eps: f64) {
        let reference = run(&|s, q, v, h, b| rk4_step(s, q, v, h, b), 1e-5, eps);
        let errs: Vec<f64> = hs
            .iter()
            .map(|&h| gap(run(step, h, eps), reference))
            .collect();
        for w in errs.windows(2) {
            let order = (w[0] / w[1]).log2();
            assert!(
                range.contains(&order),
                "observed order {order}, errors {errs:?}"
            );
        }
    }

    fn assert_order(step: StepFn<'_>, hs: [f64; 3], range: std::ops::Range<f64>) {
        assert_order_eps(step, hs, range, 30.0);
    }

    #[test]
    fn ros23_is_second_order_with_an_approximate_jacobian_and_third_with_the_exact_one() {
        // Same reference. With the cubic term outside the matrix: observed
        // order in 1.8..2.3 (the W-method conditions of order 2). On the
        // linear oscillator the matrix is the exact Jacobian, and the method
        // is of order 3 there: observed order in 2.7..3.3.
        let tab = ros23_tableau();
        let step = |s: &mut Duffing, q: &mut [f64], v: &mut [f64], h, b: &mut Buffers| {
            rosw_step(s, q, v, h, &tab, b)
        };
        assert_order(&step, [0.01, 0.005, 0.0025], 1.8..2.3);
        assert_order_eps(&step, [0.02, 0.01, 0.005], 2.7..3.3, 0.0);
    }

    #[test]
    fn ros34pw2_is_third_order_with_an_approximate_jacobian() {
        // Reference: RK4 at h = 1e-5 s (error ~ h^4 ~ 1e-20, far below the
        // differences measured). Halving h must divide the error by 2^3 = 8;
        // we accept an observed order in 2.7..3.3 (asymptotic-range slack).
        let tab = ros34pw2_tableau();
        assert_order(
            &|s, q, v, h, b| ros34pw2_step(s, q, v, h, &tab, b),
            [0.02, 0.01, 0.005],
            2.7..3.3,
        );
    }

    #[test]
    fn ros2_is_second_order_with_an_approximate_jacobian() {
        // Same reference; observed order in 1.8..2.2.
        assert_order(
            &|s, q, v, h, b| ros2_step(s, q, v, h, ROS2_GAMMA, b),
            [0.01, 0.005, 0.0025],
            1.8..2.2,
        );
    }

    #[test]
    fn ros34pw2_tableau_reproduces_the_published_method() {
        // The transformed coefficients satisfy the order-1 condition
        // Σ b_i = 1 of the published form: Σ_j m_j Γ_j· = b, so Σ_i (mΓ)_i = 1.
        let t = ros34pw2_tableau();
        let (_, gam, b) = ros34pw2_published();
        for i in 0..4 {
            let bi: f64 = (0..4).map(|j| t.m[j] * gam[j][i]).sum();
            assert!((bi - b[i]).abs() < 1e-14);
        }
        assert!((b.iter().sum::<f64>() - 1.0).abs() < 1e-14);
    }
}
