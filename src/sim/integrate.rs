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
//! - [`rk4_step`]: classical RK4 (explicit).
//! - [`Dopri5`]: adaptive Dormand-Prince 5(4) with a PI step controller.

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
}

/// γ of ROS2 for the multibody formulation: the root 1 − 1/√2, which damps
/// oscillations little.
pub const ROS2_GAMMA: f64 = 1.0 - std::f64::consts::FRAC_1_SQRT_2;
/// Verwer's γ = 1 + 1/√2: heavily damping, more robust when the matrix is a
/// poor approximation of the Jacobian (the paper formulation).
pub const ROS2_GAMMA_ROBUST: f64 = 1.0 + std::f64::consts::FRAC_1_SQRT_2;

/// Scratch buffers of the integrators.
#[derive(Clone, Debug, Default)]
pub struct Buffers {
    a: Vec<f64>,
    k1x: Vec<f64>,
    k1v: Vec<f64>,
    k2x: Vec<f64>,
    k2v: Vec<f64>,
    q2: Vec<f64>,
    v2: Vec<f64>,
    tmp: Vec<f64>,
    stages: Vec<Vec<f64>>,
}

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
            stages: vec![vec![0.0; 2 * n]; 9],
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
    sys.accel(q, v, &mut b.a);
    sys.factor_w(gh);
    b.k1x.copy_from_slice(v);
    b.k1v.copy_from_slice(&b.a);
    w_solve(sys, gh, &mut b.k1x, &mut b.k1v, &mut b.tmp);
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
    let [y, k1, k2, k3, k4, yt, ..] = &mut b.stages[..] else {
        unreachable!("9 stage buffers")
    };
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
