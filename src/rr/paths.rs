//! The entity paths srcbot logs to: one place, so the logger, the reader,
//! the README and the tests agree.

use super::RrError;

/// Default root of a simulated robot's entities.
pub const DEFAULT_ROOT: &str = "world/robot";
/// Default root of measured data.
pub const DEFAULT_MEASURED_ROOT: &str = "world/measured";
/// The world entity (z up, metres); parent of the default roots.
pub const WORLD: &str = "world";

/// Timeline of simulated time (a duration; stored by rerun in whole
/// nanoseconds).
pub const SIM_TIME: &str = "sim_time";
/// Timeline of the step index (a sequence).
pub const STEP: &str = "step";

/// Checks and normalises an entity root: parts separated by `/`, each made of
/// ASCII letters, digits, `_`, `-` or `.`; leading/trailing `/` are dropped.
pub fn normalise_root(root: &str) -> Result<String, RrError> {
    let trimmed = root.trim().trim_matches('/');
    let ok = !trimmed.is_empty()
        && trimmed.split('/').all(|part| {
            !part.is_empty()
                && part
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.'))
        });
    if ok {
        Ok(trimmed.to_string())
    } else {
        Err(RrError::BadRoot(root.to_string()))
    }
}

/// Entity paths of one simulated robot under `root` (without leading `/`).
///
/// Units: positions in m (world frame), angles in rad, forces in N, energy
/// in J. See the README section "Rerun recordings" for the full table.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RobotPaths {
    root: String,
}

impl RobotPaths {
    /// Paths under `root` (checked with [`normalise_root`]).
    pub fn new(root: &str) -> Result<Self, RrError> {
        Ok(Self {
            root: normalise_root(root)?,
        })
    }

    /// The root, e.g. `world/robot`.
    pub fn root(&self) -> &str {
        &self.root
    }

    fn join(&self, rest: &str) -> String {
        format!("{}/{rest}", self.root)
    }

    /// Transform `world_from_guider` of guider `i` (1-based).
    pub fn guider(&self, i: usize) -> String {
        self.join(&format!("guider_{i}"))
    }
    /// The guider's disc (a cylinder in the guider's frame), static.
    pub fn guider_disc(&self, i: usize) -> String {
        self.join(&format!("guider_{i}/disc"))
    }
    /// The base plate (static cylinder at the origin).
    pub fn base(&self) -> String {
        self.join("base")
    }
    /// Backbone line strip, world frame.
    pub fn backbone(&self) -> String {
        self.join("backbone")
    }
    /// The three cables' line strips, world frame.
    pub fn cables(&self) -> String {
        self.join("cables")
    }
    /// Chamber (segment) `i` (1-based) as a tube mesh, world frame.
    pub fn chamber(&self, i: usize) -> String {
        self.join(&format!("chamber_{i}"))
    }
    /// External forces as arrows.
    pub fn forces(&self) -> String {
        self.join("forces")
    }
    /// Tip position scalars `[x, y, z]`, m, world.
    pub fn tip(&self) -> String {
        self.join("tip")
    }
    /// Per-segment scalars: `bending` (θ, rad), `rotation` (φ, rad),
    /// `twist` (ψ, rad), `length` (arc length L, m); one series per segment.
    pub fn segments(&self, quantity: &str) -> String {
        self.join(&format!("segments/{quantity}"))
    }
    /// Top-span cable tensions `[T1, T2, T3]`, N.
    pub fn cable_tension(&self) -> String {
        self.join("cable_tension")
    }
    /// Cable lengths base to top `[l1, l2, l3]`, m.
    pub fn cable_length(&self) -> String {
        self.join("cable_length")
    }
    /// Motor forces commanded `[F1, F2, F3]`, N.
    pub fn motor_forces(&self) -> String {
        self.join("motor_forces")
    }
    /// Energy `[kinetic, elastic, gravity, total]`, J.
    pub fn energy(&self) -> String {
        self.join("energy")
    }
    /// Real-time factor (simulated s per wall-clock s), dimensionless.
    pub fn real_time_factor(&self) -> String {
        self.join("real_time_factor")
    }

    /// The per-segment scalar quantities, in logging order.
    pub const SEGMENT_QUANTITIES: [&'static str; 4] = ["bending", "rotation", "twist", "length"];

    /// Every entity a run of `n` guiders logs (static and temporal), sorted,
    /// without the optional `forces` and `real_time_factor`.
    pub fn expected(&self, n: usize) -> Vec<String> {
        let mut v = vec![
            self.base(),
            self.backbone(),
            self.cables(),
            self.tip(),
            self.cable_tension(),
            self.cable_length(),
            self.motor_forces(),
            self.energy(),
        ];
        for i in 1..=n {
            v.push(self.guider(i));
            v.push(self.guider_disc(i));
            v.push(self.chamber(i));
        }
        for q in Self::SEGMENT_QUANTITIES {
            v.push(self.segments(q));
        }
        v.sort();
        v
    }
}

/// Entity paths of measured data under `root`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct MeasuredPaths {
    root: String,
}

impl MeasuredPaths {
    /// Paths under `root` (checked with [`normalise_root`]).
    pub fn new(root: &str) -> Result<Self, RrError> {
        Ok(Self {
            root: normalise_root(root)?,
        })
    }
    /// The root, e.g. `world/measured`.
    pub fn root(&self) -> &str {
        &self.root
    }
    /// Measured position of guider `i` (1-based) as a 3D point, m, world.
    pub fn guider(&self, i: usize) -> String {
        format!("{}/guider_{i}", self.root)
    }
    /// Measured position of guider `i` as scalars `[x, y, z]`, m, world.
    pub fn guider_position(&self, i: usize) -> String {
        format!("{}/guider_{i}/position", self.root)
    }
    /// Any other measured channel, e.g. `motor_forces`.
    pub fn channel(&self, name: &str) -> Result<String, RrError> {
        let name = normalise_root(name)?;
        Ok(format!("{}/{name}", self.root))
    }
}
