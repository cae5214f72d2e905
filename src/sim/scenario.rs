//! Robot + scenario files (TOML) and the built-in scenarios.
//!
//! A scenario is a robot, a formulation, integration settings, and three
//! schedules: motor forces (held until the next entry), external forces on
//! guiders over time windows, and lock commands. See the README for the keys.

use super::effects::Effects;
use super::integration_params::SimSettings;
use super::model::{
    ExternalForce, ExternalMoment, Inputs, Model, ParamError, validate_robot, validate_settings,
};
use super::params::{Formulation, InitialCondition, RobotParams};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// One entry of the motor-force schedule.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Actuation {
    /// Time from which these forces act, s.
    pub t: f64,
    /// Motor forces, N, each ≥ 0 (cables only pull), one per cable in the
    /// robot's cable order (F1..F3 for the SRC-Bot).
    pub forces: Vec<f64>,
}

/// An external force on one guider over a time window.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct External {
    /// Start of the window, s (inclusive).
    pub t_start: f64,
    /// End of the window, s (exclusive).
    pub t_end: f64,
    /// Guider, 1 = bottom .. n = top.
    pub guider: usize,
    /// Force at the guider's centre, N, world frame.
    #[serde(default)]
    pub force: [f64; 3],
    /// Moment on the guider, N·m, world frame (default 0).
    #[serde(default, skip_serializing_if = "is_zero3")]
    pub moment: [f64; 3],
}

fn is_zero3(v: &[f64; 3]) -> bool {
    *v == [0.0; 3]
}

/// A lock command.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Lock {
    /// Time of the command, s.
    pub t: f64,
    /// true: lock (rigid); false: unlock (continuum).
    pub locked: bool,
}

/// The `[model]` table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct ModelSection {
    /// `multibody` (default) or `paper`.
    pub formulation: Formulation,
}

/// A complete scenario, as in a file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Short name.
    #[serde(default)]
    pub name: String,
    /// One line on what it shows.
    #[serde(default)]
    pub description: String,
    #[serde(default)]
    pub robot: RobotParams,
    #[serde(default)]
    pub model: ModelSection,
    #[serde(default)]
    pub sim: SimSettings,
    /// Model extensions (`[effects]`, all off by default; not written when off).
    #[serde(default, skip_serializing_if = "Effects::is_off")]
    pub effects: Effects,
    #[serde(default)]
    pub actuation: Vec<Actuation>,
    #[serde(default)]
    pub external: Vec<External>,
    #[serde(default)]
    pub lock: Vec<Lock>,
}

/// A scenario file that cannot be used: where and why (the crate's one
/// file error, [`crate::files::FileError`]).
pub type ScenarioError = crate::files::FileError;

/// What [`Scenario::validate`] found wrong, before it is placed in the file:
/// the table (`section`, e.g. `actuation`, `robot.section`), which entry of
/// an array of tables (`index`, 0 for a plain table), the key, and the
/// message.
#[derive(Debug, Clone, PartialEq)]
struct Invalid {
    section: String,
    index: usize,
    key: String,
    message: String,
}

/// Relative slack of the "at least one step apart" checks of schedules:
/// times written in decimal (0.3, then 0.301 with dt = 0.001) differ by dt
/// only up to rounding.
const DT_SLACK: f64 = 1e-9;

/// Whether a scenario's schedules are checked against its run's span:
/// entries within `sim.duration`, at least `sim.dt` apart.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Span {
    Checked,
    Unchecked,
}

/// [`crate::text::check_shape`] of a typed value read from `src`, as a
/// [`ScenarioError`] at the line and column of the value at fault.
pub fn shape_error<T: Serialize>(
    src: &str,
    file: &str,
    typed: &T,
    unknown_under: &[&str],
) -> Result<(), ScenarioError> {
    crate::text::check_shape(src, typed, unknown_under)
        .map_err(|e| ScenarioError::at(file, src, Some(e.offset), e.message))
}

/// The guider count of a robot read from `src` under table `table`: with
/// `[[robot.section]]` tables and no `guiders` key, the sum of the
/// sections' counts; otherwise the value read (validation then checks that
/// it matches the sections).
pub fn section_guiders(src: &str, robot: &RobotParams, table: &str) -> usize {
    if robot.sections.is_empty() {
        return robot.guiders;
    }
    let given = toml::from_str::<toml::Table>(src).ok().is_some_and(|t| {
        table
            .split('.')
            .try_fold(&t, |t, k| t.get(k).and_then(|v| v.as_table()))
            .is_some_and(|r| r.contains_key("guiders"))
    });
    if given {
        robot.guiders
    } else {
        robot.sections.iter().map(|s| s.guiders).sum()
    }
}

/// A parameter key as (table, index, key): `robot.segment_length` is
/// ("robot", 0, "segment_length"), `robot.cable[2].end` is ("robot.cable",
/// 2, "end"), `robot.section[0].backbone.radius` is ("robot.section", 0,
/// "backbone") (the line of the inline table).
fn split_key(full: &str) -> (String, usize, String) {
    if let Some((head, rest)) = full.split_once('[')
        && let Some((idx, tail)) = rest.split_once(']')
        && let Ok(index) = idx.parse::<usize>()
    {
        let key = tail.trim_start_matches('.');
        let key = key.split('.').next().unwrap_or(key);
        return (head.to_string(), index, key.to_string());
    }
    let (sec, key) = full.split_once('.').unwrap_or(("", full));
    // A sub-key (`effects.viscoelastic.ratio`) sits on its table key's line.
    let key = key.split('.').next().unwrap_or(key);
    (sec.to_string(), 0, key.to_string())
}

impl Scenario {
    /// An empty scenario: default robot, nothing commanded.
    pub fn empty(name: &str) -> Self {
        Self {
            name: name.into(),
            description: String::new(),
            robot: RobotParams::default(),
            model: ModelSection::default(),
            sim: SimSettings::default(),
            effects: Effects::default(),
            actuation: Vec::new(),
            external: Vec::new(),
            lock: Vec::new(),
        }
    }

    /// Parse and validate a scenario from TOML text; `file` names it in errors.
    pub fn from_toml(src: &str, file: &str) -> Result<Self, ScenarioError> {
        Self::parse(src, file, Span::Checked)
    }

    /// [`Scenario::from_toml`] for a scenario whose `sim.duration` or
    /// `sim.dt` an override set on purpose (Python's `Scenario.duration`, as
    /// the CLI's `--duration`): its schedule may run past the end, which the
    /// shorter run cuts, or hold entries closer than the coarser step.
    /// Every other check is the same.
    pub fn from_toml_overridden(src: &str, file: &str) -> Result<Self, ScenarioError> {
        Self::parse(src, file, Span::Unchecked)
    }

    fn parse(src: &str, file: &str, span: Span) -> Result<Self, ScenarioError> {
        let src = &*crate::text::source_text(src);
        let sc: Scenario = toml::from_str(src).map_err(|e| {
            let message = crate::text::plain_words(e.message().trim());
            ScenarioError::at(file, src, e.span().map(|s| s.start), message)
        })?;
        shape_error(src, file, &sc, &[])?;
        let mut sc = sc;
        sc.robot.guiders = section_guiders(src, &sc.robot, "robot");
        // One force per cable: point at the array, as a fixed-size array's
        // shape error would.
        let nc = sc.robot.cable_count();
        for (i, act) in sc.actuation.iter().enumerate() {
            if act.forces.len() != nc {
                let message = format!(
                    "`forces` has {} elements: expected {nc} (one per cable, in the robot's cable order)",
                    act.forces.len()
                );
                let at = crate::files::key_span(src, "actuation", i, "forces");
                return Err(ScenarioError::at(
                    file,
                    src,
                    at.map(|a| a.value.start),
                    message,
                ));
            }
        }
        sc.check_span_in(src, file, "", span)?;
        Ok(sc)
    }

    /// Validates a scenario read from `src` (the whole file's text) as a
    /// scenario file is validated, where its tables sit under `prefix` in
    /// that file (`""` for a scenario file, `"scenario"` inside a session):
    /// the error names the file and the line of the key at fault.
    pub fn check_in(&self, src: &str, file: &str, prefix: &str) -> Result<(), ScenarioError> {
        self.check_span_in(src, file, prefix, Span::Checked)
    }

    fn check_span_in(
        &self,
        src: &str,
        file: &str,
        prefix: &str,
        span: Span,
    ) -> Result<(), ScenarioError> {
        self.validate(span).map_err(
            |Invalid {
                 section,
                 index,
                 key,
                 message,
             }| {
                let section = match (prefix.is_empty(), section.is_empty()) {
                    (true, _) => section,
                    (false, true) => prefix.to_owned(),
                    (false, false) => format!("{prefix}.{section}"),
                };
                ScenarioError {
                    file: file.into(),
                    line: crate::files::key_line(src, &section, index, &key),
                    column: None,
                    message,
                }
            },
        )
    }

    /// Read a scenario file.
    pub fn load(path: &Path) -> Result<Self, ScenarioError> {
        let (src, file) = read_source(path)?;
        Self::from_toml(&src, &file)
    }

    /// [`Scenario::load`] through [`Scenario::from_toml_overridden`]: for a
    /// scenario a program wrote (a report folder's `scenario.toml`), which
    /// carries the duration its run was given, its schedule perhaps cut.
    pub fn load_overridden(path: &Path) -> Result<Self, ScenarioError> {
        let (src, file) = read_source(path)?;
        Self::from_toml_overridden(&src, &file)
    }

    /// A built-in scenario by name, or a file path.
    pub fn resolve(name_or_path: &str) -> Result<Self, ScenarioError> {
        if let Some(s) = builtin(name_or_path) {
            return Ok(s);
        }
        let p = Path::new(name_or_path);
        if p.exists() {
            return Self::load(p);
        }
        Err(ScenarioError {
            file: name_or_path.into(),
            line: None,
            column: None,
            message: format!(
                "no such file, and not a built-in scenario (built-ins: {})",
                builtin_names().join(", ")
            ),
        })
    }

    /// Serialise to TOML (every key written; floats round-trip exactly).
    /// An error here means a value TOML cannot hold; it is returned rather
    /// than written as an empty file.
    pub fn to_toml(&self) -> Result<String, toml::ser::Error> {
        toml::to_string(self)
    }

    /// Check the values; on error (section, index, key, message).
    fn validate(&self, span: Span) -> Result<(), Invalid> {
        let span = span == Span::Checked;
        let param = |e: ParamError| {
            let (section, index, key) = split_key(&e.key);
            Invalid {
                section,
                index,
                key,
                message: format!("`{}` = {}: expected {}", e.key, e.value, e.expected),
            }
        };
        validate_robot(&self.robot).map_err(param)?;
        validate_settings(&self.sim).map_err(param)?;
        self.effects.validate(&self.robot).map_err(param)?;
        if self.model.formulation == Formulation::Paper {
            super::model::paper_takes_no_terms(&self.effects).map_err(param)?;
        }
        if self.model.formulation == Formulation::Paper && self.effects.changes_dynamics() {
            return Err(Invalid {
                section: "effects".into(),
                index: 0,
                key: String::new(),
                message: "[effects]: with model.formulation = \"paper\" only actuation_delay, actuator_lag, cable_slack and hysteresis are supported: expected model.formulation = \"multibody\"".into(),
            });
        }
        let n = self.robot.guiders;
        let err = |sec: &str, i: usize, key: &str, msg: String| {
            Err(Invalid {
                section: sec.to_string(),
                index: i,
                key: key.to_string(),
                message: msg,
            })
        };
        let mut last = f64::NEG_INFINITY;
        for (i, a) in self.actuation.iter().enumerate() {
            if !(a.t.is_finite() && a.t >= 0.0) {
                return err(
                    "actuation",
                    i,
                    "t",
                    format!(
                        "actuation entry {}: t = {}: expected a time ≥ 0 in s",
                        i + 1,
                        crate::text::num(a.t)
                    ),
                );
            }
            if a.t < last {
                return err(
                    "actuation",
                    i,
                    "t",
                    format!(
                        "actuation entry {}: t = {} is before the previous entry's {}: expected times in increasing order",
                        i + 1,
                        crate::text::num(a.t),
                        crate::text::num(last)
                    ),
                );
            }
            if a.t == last {
                return err(
                    "actuation",
                    i,
                    "t",
                    format!(
                        "actuation entry {}: t = {} is the previous entry's time too: expected one entry per time (the later one would hide the earlier)",
                        i + 1,
                        crate::text::num(a.t)
                    ),
                );
            }
            if span && let Some(msg) = self.schedule_time("actuation entry", i + 1, "t", a.t, last)
            {
                return err("actuation", i, "t", msg);
            }
            last = a.t;
            let nc = self.robot.cable_count();
            if a.forces.len() != nc {
                return err(
                    "actuation",
                    i,
                    "forces",
                    format!(
                        "actuation entry {}: {} forces: expected one per cable ({nc}, in the order of the robot's cables)",
                        i + 1,
                        a.forces.len()
                    ),
                );
            }
            if let Some(f) = a.forces.iter().find(|f| !(f.is_finite() && **f >= 0.0)) {
                return err(
                    "actuation",
                    i,
                    "forces",
                    format!(
                        "actuation entry {}: force {}: expected forces ≥ 0 N (cables only pull)",
                        i + 1,
                        crate::text::num(*f)
                    ),
                );
            }
        }
        for (i, e) in self.external.iter().enumerate() {
            if !(e.t_start.is_finite() && e.t_start >= 0.0) {
                return err(
                    "external",
                    i,
                    "t_start",
                    format!(
                        "external entry {}: t_start = {}: expected a time ≥ 0 in s",
                        i + 1,
                        crate::text::num(e.t_start)
                    ),
                );
            }
            if !(e.t_end.is_finite() && e.t_end > e.t_start) {
                return err(
                    "external",
                    i,
                    "t_end",
                    format!(
                        "external entry {}: t_end = {}: expected a time after t_start = {}",
                        i + 1,
                        crate::text::num(e.t_end),
                        crate::text::num(e.t_start)
                    ),
                );
            }
            if span && e.t_start > self.sim.duration {
                return err(
                    "external",
                    i,
                    "t_start",
                    format!(
                        "external entry {}: t_start = {} s is after the run's end (sim.duration = {} s): expected a window that starts within the run",
                        i + 1,
                        crate::text::num(e.t_start),
                        crate::text::num(self.sim.duration)
                    ),
                );
            }
            if span && e.t_end - e.t_start < self.sim.integration.dt * (1.0 - DT_SLACK) {
                return err(
                    "external",
                    i,
                    "t_end",
                    format!(
                        "external entry {}: the window {} s to {} s is shorter than one step (sim.dt = {} s), so the force could act on no step: expected a window of at least sim.dt",
                        i + 1,
                        crate::text::num(e.t_start),
                        crate::text::num(e.t_end),
                        crate::text::num(self.sim.integration.dt)
                    ),
                );
            }
            if e.guider < 1 || e.guider > n {
                return err(
                    "external",
                    i,
                    "guider",
                    format!(
                        "external entry {}: guider = {}: expected a guider from 1 (bottom) to {n} (top)",
                        i + 1,
                        e.guider
                    ),
                );
            }
            if e.force.iter().any(|f| !f.is_finite()) {
                return err(
                    "external",
                    i,
                    "force",
                    format!("external entry {}: expected a finite force in N", i + 1),
                );
            }
            if e.moment.iter().any(|f| !f.is_finite()) {
                return err(
                    "external",
                    i,
                    "moment",
                    format!("external entry {}: expected a finite moment in N·m", i + 1),
                );
            }
        }
        let mut last = f64::NEG_INFINITY;
        for (i, l) in self.lock.iter().enumerate() {
            if !(l.t.is_finite() && l.t >= 0.0 && l.t > last) {
                return err(
                    "lock",
                    i,
                    "t",
                    format!(
                        "lock entry {}: t = {}: expected a time ≥ 0 s, in increasing order (one entry per time)",
                        i + 1,
                        crate::text::num(l.t)
                    ),
                );
            }
            if span && let Some(msg) = self.schedule_time("lock entry", i + 1, "t", l.t, last) {
                return err("lock", i, "t", msg);
            }
            last = l.t;
        }
        Ok(())
    }

    /// What is wrong with the time `t` (s) of entry `entry` (1-based) of a
    /// schedule, whose previous entry is at `last` (−∞ for the first), if
    /// anything: a time after the run's end (`sim.duration`) would act on
    /// no step, and two entries less than a step (`sim.dt`) apart would be
    /// seen as one, the earlier hidden. An entry at the end itself is
    /// accepted: it is where a recorded run's last command sits (an
    /// exported hardware session ends on its stop) and changes no step.
    fn schedule_time(
        &self,
        what: &str,
        entry: usize,
        key: &str,
        t: f64,
        last: f64,
    ) -> Option<String> {
        let (dt, end) = (self.sim.integration.dt, self.sim.duration);
        if t > end {
            return Some(format!(
                "{what} {entry}: {key} = {} s is after the run's end (sim.duration = {} s), so it would act on no step: expected a time from 0 to {} s",
                crate::text::num(t),
                crate::text::num(end),
                crate::text::num(end)
            ));
        }
        if t - last < dt * (1.0 - DT_SLACK) {
            return Some(format!(
                "{what} {entry}: {key} = {} s is {} s after the previous entry's {} s, less than one step (sim.dt = {} s), so the two would act as one: expected entries at least sim.dt apart",
                crate::text::num(t),
                crate::text::num(t - last),
                crate::text::num(last),
                crate::text::num(dt)
            ));
        }
        None
    }

    /// The compiled model of this scenario.
    pub fn model(&self) -> Result<Model, ParamError> {
        Model::with_effects_and_settings(
            self.robot.clone(),
            self.model.formulation,
            &self.sim,
            self.effects.clone(),
        )
    }

    /// The inputs in force at time t (s): the last actuation and lock entries
    /// at or before t, and every external window containing t.
    pub fn inputs_at(&self, t: f64) -> Inputs {
        // Entries apply from their time on; the tolerance absorbs the rounding
        // of t accumulated over many steps.
        let eps = 1e-9;
        let motor_forces = self
            .actuation
            .iter()
            .rev()
            .find(|a| a.t <= t + eps)
            .map(|a| a.forces.clone())
            .unwrap_or_else(|| vec![0.0; self.robot.cable_count()]);
        let lock = self
            .lock
            .iter()
            .rev()
            .find(|l| l.t <= t + eps)
            .map(|l| l.locked)
            .unwrap_or(false);
        let external = self
            .external
            .iter()
            .filter(|e| e.t_start <= t + eps && t + eps < e.t_end)
            .map(|e| ExternalForce {
                guider: e.guider,
                force: e.force,
            })
            .collect();
        let moments = self
            .external
            .iter()
            .filter(|e| e.moment != [0.0; 3] && e.t_start <= t + eps && t + eps < e.t_end)
            .map(|e| ExternalMoment {
                guider: e.guider,
                moment: e.moment,
            })
            .collect();
        Inputs {
            motor_forces,
            external,
            moments,
            lock,
        }
    }

    /// Times at which the inputs change, s, sorted.
    pub fn event_times(&self) -> Vec<f64> {
        let mut t: Vec<f64> = self.actuation.iter().map(|a| a.t).collect();
        t.extend(self.lock.iter().map(|l| l.t));
        for e in &self.external {
            t.push(e.t_start);
            t.push(e.t_end);
        }
        t.sort_by(f64::total_cmp);
        t.dedup();
        t
    }
}

/// Names of the built-in scenarios, in the order `srcbot scenarios` lists them.
pub fn builtin_names() -> Vec<&'static str> {
    BUILTINS.iter().map(|b| b.0).collect()
}

type Builder = fn() -> Scenario;

const BUILTINS: &[(&str, Builder)] = &[
    ("default", default_scenario),
    ("fig6b", fig6b),
    ("inplane_a", || {
        inplane(
            "inplane_a",
            "§6.3 Fig 9(a): in-plane, vertical to a large negative bend, back to a small one",
            &[(1.0, [0.0, 10.0, 10.0]), (6.0, [0.0, 4.0, 4.0])],
        )
    }),
    ("inplane_b", || {
        inplane(
            "inplane_b",
            "§6.3 Fig 9(b): in-plane, bent negative, then positive",
            &[(1.0, [0.0, 8.0, 8.0]), (5.0, [8.0, 0.0, 0.0])],
        )
    }),
    ("spatial_a", || {
        inplane(
            "spatial_a",
            "§6.3 Fig 9(c): spatial, cables 1, 2, 3 act in turn from cable 1",
            &[
                (1.0, [8.0, 0.0, 0.0]),
                (4.0, [12.0, 6.0, 0.0]),
                (7.0, [14.0, 6.0, 3.0]),
            ],
        )
    }),
    ("spatial_b", || {
        inplane(
            "spatial_b",
            "§6.3 Fig 9(d): spatial, cables act in turn from cable 2",
            &[
                (1.0, [0.0, 8.0, 0.0]),
                (4.0, [0.0, 12.0, 6.0]),
                (7.0, [3.0, 14.0, 6.0]),
            ],
        )
    }),
    ("load_0deg_top", || {
        load("load_0deg_top", 0.0, true, [-1.0, 0.0, 0.0])
    }),
    ("load_30deg_top", || {
        load("load_30deg_top", 30.0, true, [-2.0, 0.0, 0.0])
    }),
    ("load_60deg_top", || {
        load("load_60deg_top", 60.0, true, [-2.0, 0.0, 0.0])
    }),
    ("load_0deg_mid", || {
        load("load_0deg_mid", 0.0, false, [1.0, 0.0, 0.0])
    }),
    ("load_30deg_mid", || {
        load("load_30deg_mid", 30.0, false, [1.0, 0.0, 0.0])
    }),
    ("load_60deg_mid", || {
        load("load_60deg_mid", 60.0, false, [1.0, 0.0, 0.0])
    }),
    ("load_30deg_top_y", || {
        load("load_30deg_top_y", 30.0, true, [0.0, 1.0, 0.0])
    }),
    ("load_60deg_top_y", || {
        load("load_60deg_top_y", 60.0, true, [0.0, 1.0, 0.0])
    }),
    ("lock_demo", lock_demo),
    ("excite", excite),
];

/// A built-in scenario by name.
pub fn builtin(name: &str) -> Option<Scenario> {
    BUILTINS.iter().find(|b| b.0 == name).map(|b| (b.1)())
}

/// The app's default: the robot standing under gravity, nothing commanded.
fn default_scenario() -> Scenario {
    let mut s = Scenario::empty("default");
    s.description = "The robot standing under gravity, nothing commanded (5 s)".into();
    s.sim.duration = 5.0;
    s
}

/// The paper's Fig 6(b): 7 N on cable 1 from 0 s, 15 N on cables 2 and 3 from
/// 5 s, 5 N along +x on the top guider from 8 s; 15 s.
pub fn fig6b() -> Scenario {
    let mut s = Scenario::empty("fig6b");
    s.description = "Paper Fig 6(b): cable 1 at 7 N from 0 s, cables 2 and 3 at 15 N from 5 s, 5 N along +x on the top guider from 8 s".into();
    s.actuation = vec![
        Actuation {
            t: 0.0,
            forces: vec![7.0, 0.0, 0.0],
        },
        Actuation {
            t: 5.0,
            forces: vec![7.0, 15.0, 15.0],
        },
    ];
    s.external = vec![External {
        t_start: 8.0,
        t_end: 15.0,
        guider: 5,
        force: [5.0, 0.0, 0.0],
        moment: [0.0; 3],
    }];
    s
}

fn inplane(name: &str, desc: &str, steps: &[(f64, [f64; 3])]) -> Scenario {
    let mut s = Scenario::empty(name);
    s.description = desc.into();
    s.sim.duration = 10.0;
    s.actuation = steps
        .iter()
        .map(|&(t, forces)| Actuation {
            t,
            forces: forces.to_vec(),
        })
        .collect();
    s
}

/// Cable-1 force (N) that bends the default robot by about `deg` degrees in
/// all: θ_total ≈ n r F L0 / EI.
fn force_for_bend(deg: f64) -> f64 {
    let p = RobotParams::default();
    let per = deg.to_radians() / p.guiders as f64;
    per * p.bending_stiffness / (p.segment_length * p.cable_circle_diameter / 2.0)
}

/// §6.4: the robot bent by `deg` with cable 1, starting in that equilibrium,
/// then `force` on the top or middle guider from 1 s to 6 s; 8 s.
fn load(name: &str, deg: f64, top: bool, force: [f64; 3]) -> Scenario {
    let mut s = Scenario::empty(name);
    let p = s.robot.guiders;
    let guider = if top { p } else { p.div_ceil(2) };
    s.description = format!(
        "§6.4: {deg}° initial bend (cable 1), {} N on the {} guider from 1 s to 6 s",
        (force[0].powi(2) + force[1].powi(2) + force[2].powi(2)).sqrt(),
        if top { "top" } else { "middle" }
    );
    s.sim.duration = 8.0;
    s.sim.initial = InitialCondition::FirstInputs;
    if deg > 0.0 {
        s.actuation = vec![Actuation {
            t: 0.0,
            forces: vec![force_for_bend(deg), 0.0, 0.0],
        }];
    }
    s.external = vec![External {
        t_start: 1.0,
        t_end: 6.0,
        guider,
        force,
        moment: [0.0; 3],
    }];
    s
}

/// Lock and unlock: the three cables compress the chambers past the lock gap,
/// the lock engages, the cables release (the robot stays rigid), a 1 N tip
/// load barely moves it; after unlocking the same load bends it.
fn lock_demo() -> Scenario {
    let mut s = Scenario::empty("lock_demo");
    s.description = "Compress with all cables, lock at 1 s, release cables at 2 s, 1 N tip load 3-5 s, unlock at 6 s, 1 N tip load 7-9 s".into();
    s.sim.duration = 10.0;
    s.actuation = vec![
        Actuation {
            t: 0.0,
            forces: vec![10.0, 10.0, 10.0],
        },
        Actuation {
            t: 2.0,
            forces: vec![0.0, 0.0, 0.0],
        },
    ];
    s.lock = vec![
        Lock {
            t: 1.0,
            locked: true,
        },
        Lock {
            t: 6.0,
            locked: false,
        },
    ];
    s.external = vec![
        External {
            t_start: 3.0,
            t_end: 5.0,
            guider: 5,
            force: [1.0, 0.0, 0.0],
            moment: [0.0; 3],
        },
        External {
            t_start: 7.0,
            t_end: 9.0,
            guider: 5,
            force: [1.0, 0.0, 0.0],
            moment: [0.0; 3],
        },
    ];
    s
}

/// An excitation run for the discrepancy workflow (9 s): cable forces stepped
/// up and down at several levels and in several directions (loading and
/// unloading), and tip loads along x and y on a bent and on a straight robot,
/// in two parts with the same mix (0-6 s to fit on, 6-9 s to hold out), so
/// that stiffness, friction, damping, delays, slack, hysteresis, a payload and
/// a tilt each leave their own trace.
pub fn excite() -> Scenario {
    let mut s = Scenario::empty("excite");
    s.description = "Discrepancy excitation: cable steps up and down in three directions, tip loads along x and y, 9 s".into();
    s.sim.duration = 9.0;
    let steps: &[(f64, [f64; 3])] = &[
        (0.3, [3.0, 0.0, 0.0]),
        (0.8, [6.0, 0.0, 0.0]),
        (1.3, [2.0, 0.0, 0.0]),
        (1.8, [0.0, 4.0, 0.0]),
        (2.3, [0.0, 6.0, 3.0]),
        (2.8, [0.0, 1.0, 0.0]),
        (3.3, [0.0, 0.0, 5.0]),
        (3.8, [3.0, 0.0, 5.0]),
        (4.3, [5.0, 0.0, 0.0]),
        (5.6, [0.0, 0.0, 0.0]),
        // Held-out part.
        (6.0, [0.0, 5.0, 0.0]),
        (6.5, [6.0, 0.0, 3.0]),
        (7.0, [2.0, 0.0, 1.0]),
        (7.5, [0.0, 0.0, 6.0]),
        (8.0, [4.0, 0.0, 0.0]),
        (8.5, [0.0, 0.0, 0.0]),
    ];
    s.actuation = steps
        .iter()
        .map(|&(t, forces)| Actuation {
            t,
            forces: forces.to_vec(),
        })
        .collect();
    let n = s.robot.guiders;
    let ext = |t_start: f64, t_end: f64, force: [f64; 3]| External {
        t_start,
        t_end,
        guider: n,
        force,
        moment: [0.0; 3],
    };
    s.external = vec![
        ext(4.6, 5.0, [-0.3, 0.0, 0.0]),
        ext(5.0, 5.4, [0.0, 0.3, 0.0]),
        ext(5.7, 6.0, [0.2, 0.0, 0.0]),
        ext(8.15, 8.45, [-0.3, 0.0, 0.0]),
        ext(8.6, 8.9, [0.0, -0.3, 0.0]),
    ];
    s
}

/// A scenario file's text and its name for messages.
fn read_source(path: &Path) -> Result<(String, String), ScenarioError> {
    let file = path.display().to_string();
    let src =
        crate::files::read_input(path).map_err(|e| ScenarioError::whole(&file, e.to_string()))?;
    Ok((src, file))
}
