//! One step of a model in time: [`step`], and the multibody system as the
//! integrators of [`super::integrate`] see it.

use super::error::SimError;
use super::integrate::{self, Buffers, Dopri5, System};
use super::model::{Dynamics, Model, Workspace};
use super::multibody::{Loads, MbConsts, MbWorkspace};
use super::params::{Formulation, IntegratorKind};
use super::state::{Inputs, State};

/// The multibody system as the integrators see it.
struct MbSystem<'a> {
    c: &'a MbConsts,
    loads: &'a Loads,
    ws: &'a mut MbWorkspace,
    joint_forces: &'a mut Vec<f64>,
    /// Per-segment stiffness in the W matrix: springs and locks.
    joint_stiffness: &'a mut Vec<nalgebra::Matrix4<f64>>,
    /// Per-segment stiffness-damping shift γhD + (γh)²K of the W matrix.
    stiffness_damping_shift: &'a mut Vec<nalgebra::Matrix4<f64>>,
}

impl System for MbSystem<'_> {
    fn dim(&self) -> usize {
        self.joint_forces.len()
    }
    fn accel(&mut self, q: &[f64], v: &[f64], a: &mut [f64]) {
        self.ws
            .accel(self.c, q, v, self.loads, self.joint_forces, a);
    }
    fn factor_w(&mut self, gh: f64) {
        for (i, a) in self.stiffness_damping_shift.iter_mut().enumerate() {
            let (k, d) = self.c.rates(i, &self.loads.locks[i]);
            // Springs and locks only: the cable's geometric stiffness was tried
            // here and left out (no accuracy gain on Fig 6(b), 60% more cost).
            let mut kb = nalgebra::Matrix4::zeros();
            for j in 0..4 {
                kb[(j, j)] += k[j];
            }
            self.joint_stiffness[i] = kb;
            *a = kb * (gh * gh);
            for j in 0..4 {
                a[(j, j)] += gh * d[j];
            }
        }
        self.ws.factor_w(self.c, self.stiffness_damping_shift);
    }
    fn solve_w(&mut self, rhs: &mut [f64]) {
        self.ws.solve_w(rhs);
    }
    /// The generalised force by inverse dynamics (no articulated-body pass),
    /// then one solve with the factored W.
    fn stage0(
        &mut self,
        q: &[f64],
        v: &[f64],
        gh: f64,
        s: f64,
        ux: &mut [f64],
        uv: &mut [f64],
        _tmp: &mut [f64],
    ) {
        self.ws
            .generalised_force(self.c, q, v, self.loads, self.joint_forces, uv);
        self.factor_w(gh);
        for i in 0..self.c.n {
            let kb = &self.joint_stiffness[i];
            for j in 0..4 {
                let idx = 4 * i + j;
                let mut kv = 0.0;
                for l in 0..4 {
                    kv += kb[(j, l)] * v[4 * i + l];
                }
                uv[idx] = s * (uv[idx] - gh * kv);
            }
        }
        self.ws.solve_w(uv);
        for k in 0..q.len() {
            ux[k] = s * v[k] + gh * uv[k];
        }
    }
    fn apply_kd(&self, gh: f64, rx: &[f64], rv: &[f64], out: &mut [f64]) {
        for i in 0..self.c.n {
            let (_, d) = self.c.rates(i, &self.loads.locks[i]);
            let kb = &self.joint_stiffness[i];
            for j in 0..4 {
                let idx = 4 * i + j;
                let mut acc = d[j] * rv[idx];
                for l in 0..4 {
                    acc += kb[(j, l)] * (rx[4 * i + l] + gh * rv[4 * i + l]);
                }
                out[idx] = acc;
            }
        }
    }
}

/// Advance the state by one step of the model's dt under `inputs` (held over
/// the step). Locks engage or release at the step's start. Errors when the
/// inputs do not fit or the state becomes non-finite or explodes.
pub fn step(
    model: &Model,
    state: &mut State,
    inputs: &Inputs,
    ws: &mut Workspace,
) -> Result<(), SimError> {
    model.update_locks(state, inputs.lock);
    let mut loads = std::mem::take(&mut ws.loads);
    let res = model.resolve(state, inputs, &mut loads);
    if let Err(e) = res {
        ws.loads = loads;
        return Err(e);
    }
    let h = model.integration.dt;
    // Viscoelastic chambers: the pose before the step, for the Maxwell arms.
    let creeping = !state.creep.is_empty();
    if creeping {
        ws.prev_q.clear();
        ws.prev_q.extend_from_slice(&state.q);
    }
    let (q, v) = (&mut state.q, &mut state.v);
    let n = model.guiders();
    let result = match &model.dynamics {
        Dynamics::Multibody(c) => {
            let scratch = ws.dynamics.multibody(n);
            let mut sys = MbSystem {
                c,
                loads: &loads,
                ws: &mut scratch.bodies,
                joint_forces: &mut scratch.joint_forces,
                joint_stiffness: &mut scratch.joint_stiffness,
                stiffness_damping_shift: &mut scratch.stiffness_damping_shift,
            };
            advance(
                model,
                &mut sys,
                q,
                v,
                state.t,
                h,
                &mut ws.integrator_buffers,
                &mut ws.dopri,
            )
        }
        Dynamics::Paper { consts, .. } => {
            let mut sys = ws.dynamics.paper(n).system(consts, &loads);
            advance(
                model,
                &mut sys,
                q,
                v,
                state.t,
                h,
                &mut ws.integrator_buffers,
                &mut ws.dopri,
            )
        }
    };
    ws.loads = loads;
    result?;
    if creeping && let Dynamics::Multibody(c) = &model.dynamics {
        c.advance_creep(&ws.prev_q, &state.q, h, &mut state.creep);
    }
    state.step += 1;
    state.t += h;
    check_state(model, state)
}

fn gamma(model: &Model) -> f64 {
    match model.formulation() {
        Formulation::Multibody => integrate::ROS2_GAMMA,
        Formulation::Paper => integrate::ROS2_GAMMA_ROBUST,
    }
}

#[allow(clippy::too_many_arguments)]
fn advance<S: System>(
    model: &Model,
    sys: &mut S,
    q: &mut [f64],
    v: &mut [f64],
    t: f64,
    h: f64,
    buf: &mut Buffers,
    dopri: &mut Option<Dopri5>,
) -> Result<(), SimError> {
    match model.integration.integrator.resolve(model.formulation()) {
        IntegratorKind::Ros2 => integrate::ros2_step(sys, q, v, h, gamma(model), buf),
        IntegratorKind::Ros2x => integrate::ros2x_step(sys, q, v, h, gamma(model), buf),
        IntegratorKind::Ros34pw2 | IntegratorKind::Auto => {
            static TABLEAU: std::sync::OnceLock<integrate::RosTableau> = std::sync::OnceLock::new();
            let tab = TABLEAU.get_or_init(integrate::ros34pw2_tableau);
            integrate::ros34pw2_step(sys, q, v, h, tab, buf)
        }
        IntegratorKind::Ros23 => {
            static TABLEAU: std::sync::OnceLock<integrate::RosTableau> = std::sync::OnceLock::new();
            let tab = TABLEAU.get_or_init(integrate::ros23_tableau);
            integrate::rosw_step(sys, q, v, h, tab, buf)
        }
        IntegratorKind::Rk4 => integrate::rk4_step(sys, q, v, h, buf),
        IntegratorKind::Dopri5 => {
            let d = dopri.get_or_insert_with(|| {
                Dopri5::new(model.integration.rtol, model.integration.atol, 1e-5)
            });
            d.advance(sys, q, v, t, h, buf)?;
        }
    }
    Ok(())
}

const Q_NAMES_MB: [&str; 4] = ["bending u_x", "bending u_y", "twist ψ", "chord C"];
const Q_NAMES_PAPER: [&str; 3] = ["bending θ", "rotation φ", "length L"];

pub(super) fn check_state(model: &Model, state: &State) -> Result<(), SimError> {
    let dof = model.dof_per_segment();
    let names: &[&'static str] = match model.formulation() {
        Formulation::Multibody => &Q_NAMES_MB,
        Formulation::Paper => &Q_NAMES_PAPER,
    };
    for i in 0..model.guiders() {
        for k in 0..dof {
            let idx = dof * i + k;
            if !state.q[idx].is_finite() {
                return Err(SimError::NonFinite {
                    t: state.t,
                    guider: i + 1,
                    quantity: names[k],
                });
            }
            if !state.v[idx].is_finite() {
                return Err(SimError::NonFinite {
                    t: state.t,
                    guider: i + 1,
                    quantity: "rate",
                });
            }
            if state.v[idx].abs() > 1e4 {
                return Err(SimError::Diverged {
                    t: state.t,
                    guider: i + 1,
                    quantity: names[k],
                    value: state.v[idx],
                    limit: "rate above 1e4 per second",
                });
            }
        }
        let l0 = model.l0(i);
        let len = state.q[dof * i + dof - 1];
        if len < 0.05 * l0 || len > 5.0 * l0 {
            return Err(SimError::Diverged {
                t: state.t,
                guider: i + 1,
                quantity: names[dof - 1],
                value: len,
                limit: "length outside 0.05-5 times segment_length",
            });
        }
        let bend = match model.formulation() {
            Formulation::Multibody => {
                (state.q[dof * i].powi(2) + state.q[dof * i + 1].powi(2)).sqrt()
            }
            Formulation::Paper => state.q[dof * i].abs(),
        };
        if bend > std::f64::consts::PI {
            return Err(SimError::Diverged {
                t: state.t,
                guider: i + 1,
                quantity: names[0],
                value: bend,
                limit: "segment bent beyond 180°",
            });
        }
    }
    Ok(())
}
