//! What a state looks like from outside: poses, segment shapes, cable
//! tensions and lengths, and the energies ([`Observation`]).

use super::error::SimError;
use super::kinematics;
use super::model::{Dynamics, Model, Workspace};
use super::multibody::arc_and_gradient;
use super::state::{Energy, Inputs, Observation, Pose, SegmentObs, State};

impl Model {
    /// Everything worth reporting about a state.
    pub fn observe(
        &self,
        state: &State,
        inputs: &Inputs,
        ws: &mut Workspace,
    ) -> Result<Observation, SimError> {
        let mut loads = ws.loads.clone();
        self.resolve(state, inputs, &mut loads)?;
        let n = self.guiders();
        let mut o = Observation {
            t: state.t,
            world_from_guider: Vec::with_capacity(n),
            segments: Vec::with_capacity(n),
            cable_tension_top: vec![0.0; self.cable_count()],
            cable_length: vec![0.0; self.cable_count()],
            energy: Energy::default(),
            locked: state.locks.iter().map(|l| l.is_some()).collect(),
        };
        match &self.dynamics {
            Dynamics::Multibody(c) => {
                // Poses, velocities, tensions and span lengths; the generalised
                // force itself is not needed (no articulated-body pass).
                let mb = &mut ws.dynamics.multibody(n).bodies;
                let mut force = vec![0.0; self.nq()];
                let mut tau = vec![0.0; self.nq()];
                mb.generalised_force(c, &state.q, &state.v, &loads, &mut tau, &mut force);
                let mut grav = 0.0;
                let nc = self.cable_count();
                let mut cl = vec![0.0; nc];
                for i in 0..n {
                    let (r, p) = mb.pose(i);
                    grav -= c.mass_of(i) * c.gravity.dot(&p);
                    o.world_from_guider.push(Pose {
                        rotation: r,
                        translation: p,
                    });
                    let q = &state.q[4 * i..4 * i + 4];
                    let (th, ph) = kinematics::bend_angle_plane(q[0], q[1]);
                    o.segments.push(SegmentObs {
                        theta: th,
                        phi: ph,
                        psi: q[2],
                        length: kinematics::arc_length(q[3], th),
                        chord: q[3],
                        bend: [q[0], q[1]],
                    });
                    let (t, l) = mb.spans(i);
                    for j in 0..nc {
                        cl[j] += l[j];
                        if i + 1 == c.cables.ends[j] {
                            o.cable_tension_top[j] = t[j];
                        }
                    }
                }
                o.cable_length = cl;
                o.energy = Energy {
                    kinetic: mb.kinetic_energy(c),
                    elastic: self.elastic_energy(state),
                    gravity: grav,
                };
            }
            Dynamics::Paper { consts, .. } => {
                ws.dynamics.paper(n).observe(consts, state, &loads, &mut o);
                o.energy.elastic = self.elastic_energy(state);
            }
        }
        Ok(o)
    }

    /// Elastic energy of the chambers (and engaged locks), J.
    pub fn elastic_energy(&self, state: &State) -> f64 {
        let dof = self.dof_per_segment();
        let mut e = 0.0;
        match &self.dynamics {
            Dynamics::Multibody(c) => {
                for i in 0..self.guiders() {
                    let q = &state.q[dof * i..dof * i + dof];
                    let rest = c.rest_of(i);
                    let jk = c.joint_k(i);
                    let on_arc = c.segments.get(i).is_some_and(|s| s.axial_on_arc);
                    for k in 0..4 {
                        let (x, x0) = if on_arc && k == 3 {
                            (arc_and_gradient(q[0], q[1], q[3]).0, rest[3])
                        } else {
                            (q[k], rest[k])
                        };
                        e += 0.5 * jk[k] * (x - x0).powi(2);
                        // Viscoelastic: the relaxed spring r k and the
                        // Maxwell arm's spring (1 - r) k stretched by x - z
                        // hold ½ k x² - (1 - r) k x z + ½ (1 - r) k z².
                        if let (Some(ve), Some(z)) = (c.creep, state.creep.get(dof * i + k)) {
                            let xd = q[k] - rest[k];
                            e += ve.arm() * jk[k] * (0.5 * z * z - xd * z);
                        }
                        if let Some(l) = &state.locks[i] {
                            let xl = if on_arc && k == 3 {
                                arc_and_gradient(l[0], l[1], l[3]).0
                            } else {
                                l[k]
                            };
                            e += 0.5 * c.lock_factor * jk[k] * (x - xl).powi(2);
                        }
                    }
                }
            }
            Dynamics::Paper { consts, .. } => {
                for i in 0..self.guiders() {
                    let q = &state.q[dof * i..dof * i + dof];
                    e += consts.elastic_energy_segment(q, state.locks[i].as_deref());
                }
            }
        }
        e
    }
}
