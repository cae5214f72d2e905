//! `srcbot._srcbot`: the Python extension. The pure-Python package
//! `srcbot` (`python/srcbot/`) wraps these functions in the public API
//! (result classes, pandas helpers, the matrix runner).
//!
//! Every quantity is SI (m, s, N, N·m, rad, J), as in the CLI. Long runs
//! release the GIL and check for Ctrl-C every [`SIGNAL_EVERY`] steps.
//! Library errors become Python exceptions carrying the CLI's file:line
//! messages; a panic becomes pyo3's `PanicException`.

use numpy::ndarray::{Array, IxDyn};
use numpy::{IntoPyArray, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::create_exception;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use srcbot::discrepancy::measured::Measured;
use srcbot::discrepancy::predict::Cancel;
use srcbot::discrepancy::synth::{Observe, SynthOptions};
use srcbot::discrepancy::workflow::{Options, ValidationScheme, run_workflow};
use srcbot::discrepancy::{library, matrix, report};
use srcbot::sim::Runner;
use srcbot::sim::run::checked_step_count;
use srcbot::sim::state::{ExternalForce, ExternalMoment};
use srcbot::sim::{self, Inputs, Model, Observation, Scenario as RsScenario, State};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

create_exception!(
    srcbot,
    SrcbotError,
    PyValueError,
    "Base of srcbot's errors (a ValueError)."
);
create_exception!(
    srcbot,
    ScenarioError,
    SrcbotError,
    "A scenario (TOML text, file or parameter) that is not valid; the message names the file and line."
);
create_exception!(
    srcbot,
    MeasuredError,
    SrcbotError,
    "A measured run (CSV, dict or DataFrame) that is not valid; the message names the file, line and column."
);
create_exception!(
    srcbot,
    SimulationError,
    SrcbotError,
    "A simulation that failed: a non-finite or diverging state, or inputs the model rejects."
);
create_exception!(
    srcbot,
    InputError,
    SrcbotError,
    "An argument of the wrong shape, type or value (forces, tensions, options)."
);

/// Steps between two checks for Ctrl-C (and for a sibling's failure in
/// `simulate_many`).
const SIGNAL_EVERY: u64 = 2048;

fn input_err(msg: impl Into<String>) -> PyErr {
    InputError::new_err(msg.into())
}

fn scenario_err(e: impl std::fmt::Display) -> PyErr {
    ScenarioError::new_err(e.to_string())
}

fn sim_err(e: impl std::fmt::Display) -> PyErr {
    SimulationError::new_err(e.to_string())
}

// ---------------------------------------------------------------- arrays

/// `obj` as float64 values with their shape (numpy's conversion rules:
/// ints and bools are cast; strings or ragged lists are an error naming
/// `what`).
fn floats(py: Python<'_>, obj: &Bound<'_, PyAny>, what: &str) -> PyResult<(Vec<usize>, Vec<f64>)> {
    let read = |a: PyReadonlyArrayDyn<'_, f64>| {
        let shape = a.shape().to_vec();
        let v: Vec<f64> = a.as_array().iter().copied().collect();
        (shape, v)
    };
    if let Ok(a) = obj.extract::<PyReadonlyArrayDyn<'_, f64>>() {
        return Ok(read(a));
    }
    let np = py.import("numpy")?;
    let arr = np
        .call_method1("asarray", (obj, "float64"))
        .map_err(|e| input_err(format!("{what}: expected numbers, got {e}")))?;
    let a = arr
        .extract::<PyReadonlyArrayDyn<'_, f64>>()
        .map_err(|e| input_err(format!("{what}: expected a float64 array: {e}")))?;
    Ok(read(a))
}

fn shape_text(shape: &[usize]) -> String {
    let parts: Vec<String> = shape.iter().map(|s| s.to_string()).collect();
    if parts.len() == 1 {
        format!("({},)", parts[0])
    } else {
        format!("({})", parts.join(", "))
    }
}

fn check_finite(v: &[f64], what: &str) -> PyResult<()> {
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(input_err(format!(
            "{what}: element {i} is {}: expected finite numbers",
            v[i]
        )));
    }
    Ok(())
}

/// One tension per cable, N, each finite and ≥ 0 (a cable cannot push).
fn tensions(
    py: Python<'_>,
    obj: &Bound<'_, PyAny>,
    cables: usize,
    what: &str,
) -> PyResult<Vec<f64>> {
    let (shape, v) = floats(py, obj, what)?;
    if shape.len() != 1 || shape[0] != cables {
        return Err(input_err(format!(
            "{what}: shape {}: expected ({cables},), one force in N per cable in the robot's cable order",
            shape_text(&shape)
        )));
    }
    check_finite(&v, what)?;
    if let Some(i) = v.iter().position(|x| *x < 0.0) {
        return Err(input_err(format!(
            "{what}: element {i} is {}: expected a tension ≥ 0 N (a cable cannot push)",
            v[i]
        )));
    }
    Ok(v)
}

/// Per-guider loads: an (n, 3) array of forces (N) or an (n, 6) array of
/// forces and moments (N, N·m), world frame, guider 1 first. Rows of zeros
/// add nothing.
fn loads(
    py: Python<'_>,
    obj: &Bound<'_, PyAny>,
    n: usize,
    what: &str,
) -> PyResult<(Vec<ExternalForce>, Vec<ExternalMoment>)> {
    let (shape, v) = floats(py, obj, what)?;
    if shape.len() != 2 || shape[0] != n || !(shape[1] == 3 || shape[1] == 6) {
        return Err(input_err(format!(
            "{what}: shape {}: expected ({n}, 3) forces in N or ({n}, 6) forces and moments in N, N·m (world frame, one row per guider)",
            shape_text(&shape)
        )));
    }
    check_finite(&v, what)?;
    let w = shape[1];
    let mut forces = Vec::new();
    let mut moments = Vec::new();
    for g in 0..n {
        let row = &v[g * w..(g + 1) * w];
        let f = [row[0], row[1], row[2]];
        if f != [0.0; 3] {
            forces.push(ExternalForce {
                guider: g + 1,
                force: f,
            });
        }
        if w == 6 {
            let m = [row[3], row[4], row[5]];
            if m != [0.0; 3] {
                moments.push(ExternalMoment {
                    guider: g + 1,
                    moment: m,
                });
            }
        }
    }
    Ok((forces, moments))
}

fn vector3(py: Python<'_>, obj: &Bound<'_, PyAny>, what: &str) -> PyResult<[f64; 3]> {
    let (shape, v) = floats(py, obj, what)?;
    if shape != [3] {
        return Err(input_err(format!(
            "{what}: shape {}: expected (3,) (x, y, z in the world frame)",
            shape_text(&shape)
        )));
    }
    check_finite(&v, what)?;
    Ok([v[0], v[1], v[2]])
}

fn array<'py>(py: Python<'py>, shape: &[usize], v: Vec<f64>) -> PyResult<Bound<'py, PyAny>> {
    let a = Array::from_shape_vec(IxDyn(shape), v)
        .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?;
    Ok(a.into_pyarray(py).into_any())
}

// ---------------------------------------------------------------- scenario

/// A scenario: robot, model, `[sim]` settings, `[effects]`, and the input
/// schedule. Picklable (as TOML).
#[pyclass(module = "srcbot._srcbot", name = "Scenario")]
#[derive(Clone)]
struct Scenario {
    inner: RsScenario,
}

/// The sections of a scenario that attribute access reads and writes.
const SECTIONS: &[&str] = &["robot", "model", "sim", "effects"];

/// Every key of the `[effects]` table with its value, defaults included
/// (the TOML leaves out effects that are off). Destructured without `..`, so
/// a new effect does not compile until it is listed here.
fn effects_full(fx: &sim::Effects) -> serde_json::Value {
    let sim::Effects {
        coulomb_friction,
        viscous_damping,
        stiffness_scale,
        cubic_stiffness,
        actuation_delay,
        actuator_lag,
        cable_slack,
        hysteresis,
        payload_mass,
        payload_guider,
        base_tilt,
        cable_moment_arm,
        segment_stiffness,
        axial_stiffness_scale,
        mass_scale,
        eq37_friction,
        clock_offset,
        measurement_frame,
        viscoelastic,
        natural_length,
        rest_bend,
        hole_angle,
        terms,
    } = fx;
    serde_json::json!({
        "coulomb_friction": coulomb_friction,
        "viscous_damping": viscous_damping,
        "stiffness_scale": stiffness_scale,
        "cubic_stiffness": cubic_stiffness,
        "actuation_delay": actuation_delay,
        "actuator_lag": actuator_lag,
        "cable_slack": cable_slack,
        "hysteresis": hysteresis,
        "payload_mass": payload_mass,
        "payload_guider": payload_guider,
        "base_tilt": base_tilt,
        "cable_moment_arm": cable_moment_arm,
        "segment_stiffness": segment_stiffness,
        "axial_stiffness_scale": axial_stiffness_scale,
        "mass_scale": mass_scale,
        "eq37_friction": eq37_friction,
        "clock_offset": clock_offset,
        "measurement_frame": measurement_frame,
        "viscoelastic": viscoelastic,
        "natural_length": natural_length,
        "rest_bend": rest_bend,
        "hole_angle": hole_angle,
        "term": terms,
    })
}

/// The keys a section's table accepts, read from serde's refusal of an
/// unknown one ("unknown field `x`, expected one of `a`, `b`").
fn section_keys(section: &str) -> Vec<String> {
    let probe = serde_json::json!({ "\u{0}probe": 0 });
    let err = match section {
        "robot" => serde_json::from_value::<sim::RobotParams>(probe).err(),
        "model" => serde_json::from_value::<sim::scenario::ModelSection>(probe).err(),
        "sim" => serde_json::from_value::<sim::SimSettings>(probe).err(),
        _ => serde_json::from_value::<sim::Effects>(probe).err(),
    };
    let text = err.map(|e| e.to_string()).unwrap_or_default();
    let list = text.split_once("expected one of").map_or("", |(_, l)| l);
    list.split('`')
        .skip(1)
        .step_by(2)
        .map(String::from)
        .collect()
}

/// A section as a JSON table with every key: the serialised values, and
/// None for an optional key the TOML leaves out (an empty list for the
/// robot's `section` and `cable` tables).
fn section_value(sc: &RsScenario, section: &str) -> PyResult<serde_json::Value> {
    let v = match section {
        "robot" => serde_json::to_value(&sc.robot),
        "model" => serde_json::to_value(&sc.model),
        "sim" => serde_json::to_value(sc.sim),
        _ => return Ok(effects_full(&sc.effects)),
    };
    let mut v = v.map_err(scenario_err)?;
    if let Some(map) = v.as_object_mut() {
        for k in section_keys(section) {
            if !map.contains_key(&k) {
                let empty = section == "robot" && (k == "section" || k == "cable");
                let fill = if empty {
                    serde_json::Value::Array(Vec::new())
                } else {
                    serde_json::Value::Null
                };
                map.insert(k, fill);
            }
        }
    }
    Ok(v)
}

fn json_to_py<'py>(py: Python<'py>, v: &serde_json::Value) -> PyResult<Bound<'py, PyAny>> {
    py.import("json")?.call_method1("loads", (v.to_string(),))
}

fn py_to_json(py: Python<'_>, obj: &Bound<'_, PyAny>, what: &str) -> PyResult<serde_json::Value> {
    let text: String = py
        .import("json")?
        .call_method1("dumps", (obj,))
        .map_err(|e| input_err(format!("{what}: {e}")))?
        .extract()?;
    serde_json::from_str(&text).map_err(|e| input_err(format!("{what}: {e}")))
}

/// Re-validate a scenario as if read from its own TOML (so a value set from
/// Python meets the same checks as one in a file), except that its schedule
/// may run past a `duration` set from Python, as past the CLI's
/// `--duration` (the shorter run cuts it). The message names the scenario
/// and the key, not a line of that generated text.
fn revalidate(sc: &RsScenario, what: &str) -> PyResult<RsScenario> {
    let text = sc.to_toml().map_err(scenario_err)?;
    RsScenario::from_toml_overridden(&text, what)
        .map_err(|e| ScenarioError::new_err(format!("{what}: {}", e.message)))
}

#[pymethods]
impl Scenario {
    /// A built-in scenario by name, or a scenario file (`srcbot scenarios`
    /// lists the built-ins).
    #[staticmethod]
    fn load(path_or_builtin: &Bound<'_, PyAny>) -> PyResult<Self> {
        let name: String = match path_or_builtin.extract::<String>() {
            Ok(s) => s,
            Err(_) => path_or_builtin.str()?.extract()?,
        };
        let inner = RsScenario::resolve(&name).map_err(scenario_err)?;
        Ok(Self { inner })
    }

    /// Parse and validate TOML text; `file` names it in error messages.
    #[staticmethod]
    #[pyo3(signature = (text, file = "<string>".to_string()))]
    fn from_toml(text: String, file: String) -> PyResult<Self> {
        let inner = RsScenario::from_toml(&text, &file).map_err(scenario_err)?;
        Ok(Self { inner })
    }

    /// The names of the built-in scenarios.
    #[staticmethod]
    fn builtins() -> Vec<&'static str> {
        sim::scenario::builtin_names()
    }

    /// The scenario as TOML (every key; floats round-trip exactly).
    fn to_toml(&self) -> PyResult<String> {
        self.inner.to_toml().map_err(scenario_err)
    }

    /// A pickled scenario back from its TOML: checked as a scenario set from
    /// Python is (its schedule may run past a shortened `duration`).
    #[staticmethod]
    fn _unpickle(text: String, file: String) -> PyResult<Self> {
        let inner = RsScenario::from_toml_overridden(&text, &file).map_err(scenario_err)?;
        Ok(Self { inner })
    }

    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<(Bound<'py, PyAny>, (String, String))> {
        let f = py.get_type::<Scenario>().getattr("_unpickle")?;
        Ok((f, (self.to_toml()?, "<pickled scenario>".to_string())))
    }

    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        other
            .extract::<PyRef<'_, Scenario>>()
            .is_ok_and(|o| o.inner == self.inner)
    }

    fn __repr__(&self) -> String {
        format!(
            "Scenario({:?}: {} guiders, {} cables, {} s at dt = {} s)",
            self.inner.name,
            self.inner.robot.guiders,
            self.inner.robot.cable_count(),
            self.inner.sim.duration,
            self.inner.sim.integration.dt
        )
    }

    /// A copy (changing it leaves this one as it is).
    fn copy(&self) -> Self {
        self.clone()
    }

    #[getter]
    fn name(&self) -> String {
        self.inner.name.clone()
    }

    #[getter]
    fn description(&self) -> String {
        self.inner.description.clone()
    }

    /// Number of guiders n.
    #[getter]
    fn guiders(&self) -> usize {
        self.inner.robot.guiders
    }

    /// Number of cables.
    #[getter]
    fn cables(&self) -> usize {
        self.inner.robot.cable_count()
    }

    /// The `[sim]` step, s.
    #[getter]
    fn dt(&self) -> f64 {
        self.inner.sim.integration.dt
    }

    #[setter]
    fn set_dt(&mut self, dt: f64) -> PyResult<()> {
        self.set("sim", "dt", serde_json::json!(dt))
    }

    /// The `[sim]` duration, s.
    #[getter]
    fn duration(&self) -> f64 {
        self.inner.sim.duration
    }

    #[setter]
    fn set_duration(&mut self, d: f64) -> PyResult<()> {
        self.set("sim", "duration", serde_json::json!(d))
    }

    /// Times at which the inputs change, s.
    fn event_times(&self) -> Vec<f64> {
        self.inner.event_times()
    }

    /// The inputs in force at time `t` (s), as `Sim.step` takes them:
    /// `forces` (cables,) N, `external` (n, 6) forces and moments in N and
    /// N·m (world frame), `lock` (bool).
    fn inputs_at<'py>(&self, py: Python<'py>, t: f64) -> PyResult<Bound<'py, PyDict>> {
        let inputs = self.inner.inputs_at(t);
        let n = self.inner.robot.guiders;
        let mut ext = vec![0.0; n * 6];
        for e in &inputs.external {
            if (1..=n).contains(&e.guider) {
                for k in 0..3 {
                    ext[(e.guider - 1) * 6 + k] += e.force[k];
                }
            }
        }
        for m in &inputs.moments {
            if (1..=n).contains(&m.guider) {
                for k in 0..3 {
                    ext[(m.guider - 1) * 6 + 3 + k] += m.moment[k];
                }
            }
        }
        let d = PyDict::new(py);
        d.set_item(
            "forces",
            array(py, &[inputs.motor_forces.len()], inputs.motor_forces)?,
        )?;
        d.set_item("external", array(py, &[n, 6], ext)?)?;
        d.set_item("lock", inputs.lock)?;
        Ok(d)
    }

    /// One section (`robot`, `model`, `sim`, `effects`) as a dict.
    fn section<'py>(&self, py: Python<'py>, name: String) -> PyResult<Bound<'py, PyAny>> {
        let name = name.as_str();
        if !SECTIONS.contains(&name) {
            return Err(input_err(format!(
                "section `{name}`: expected one of {}",
                SECTIONS.join(", ")
            )));
        }
        json_to_py(py, &section_value(&self.inner, name)?)
    }

    /// Read one key of a section.
    fn get<'py>(
        &self,
        py: Python<'py>,
        section: String,
        key: String,
    ) -> PyResult<Bound<'py, PyAny>> {
        let v = section_value(&self.inner, &section)?;
        match v.get(&key) {
            Some(x) => json_to_py(py, x),
            None => Err(pyo3::exceptions::PyAttributeError::new_err(format!(
                "[{section}] has no key `{key}`"
            ))),
        }
    }

    /// Set one key of a section; the whole scenario is validated again
    /// (ScenarioError on a bad value or an unknown key).
    fn set_value(
        &mut self,
        py: Python<'_>,
        section: String,
        key: String,
        value: &Bound<'_, PyAny>,
    ) -> PyResult<()> {
        let v = py_to_json(py, value, &format!("[{section}] {key}"))?;
        self.set(&section, &key, v)
    }
}

impl Scenario {
    fn set(&mut self, section: &str, key: &str, value: serde_json::Value) -> PyResult<()> {
        if !SECTIONS.contains(&section) {
            return Err(input_err(format!(
                "section `{section}`: expected one of {}",
                SECTIONS.join(", ")
            )));
        }
        let mut v = section_value(&self.inner, section)?;
        let Some(map) = v.as_object_mut() else {
            return Err(scenario_err(format!("[{section}] is not a table")));
        };
        if !map.contains_key(key) {
            let mut keys: Vec<&String> = map.keys().collect();
            keys.sort();
            return Err(pyo3::exceptions::PyAttributeError::new_err(format!(
                "[{section}] has no key `{key}`: expected one of {}",
                keys.iter()
                    .map(|k| k.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            )));
        }
        map.insert(key.to_string(), value);
        let mut sc = self.inner.clone();
        let bad = |e: serde_json::Error| ScenarioError::new_err(format!("[{section}] {key}: {e}"));
        match section {
            "robot" => sc.robot = serde_json::from_value(v).map_err(bad)?,
            "model" => sc.model = serde_json::from_value(v).map_err(bad)?,
            "sim" => sc.sim = serde_json::from_value(v).map_err(bad)?,
            _ => sc.effects = serde_json::from_value(v).map_err(bad)?,
        }
        self.inner = revalidate(&sc, &format!("scenario {:?}, [{section}] {key}", sc.name))?;
        Ok(())
    }
}

/// A `Scenario`, a built-in name or a path.
fn scenario_of(obj: &Bound<'_, PyAny>) -> PyResult<RsScenario> {
    if let Ok(s) = obj.extract::<PyRef<'_, Scenario>>() {
        return Ok(s.inner.clone());
    }
    if obj.extract::<String>().is_ok() || obj.hasattr("__fspath__")? {
        return Ok(Scenario::load(obj)?.inner);
    }
    Err(input_err(format!(
        "scenario: expected a srcbot.Scenario, a built-in name or a path, got {}",
        obj.get_type().name()?
    )))
}

fn integrator_of(name: &str) -> PyResult<sim::IntegratorKind> {
    serde_json::from_value(serde_json::Value::String(name.to_string()))
        .map_err(|e| input_err(format!("integrator `{name}`: {e}")))
}

/// The scenario with the CLI's overrides (`--dt`, `--duration`,
/// `--integrator`), as `srcbot simulate` applies them.
fn with_overrides(
    mut sc: RsScenario,
    dt: Option<f64>,
    duration: Option<f64>,
    integrator: Option<&str>,
) -> PyResult<RsScenario> {
    if let Some(dt) = dt {
        sc.sim.integration.dt = dt;
    }
    if let Some(i) = integrator {
        sc.sim.integration.integrator = integrator_of(i)?;
    }
    if let Some(d) = duration {
        if !(d.is_finite() && d >= 0.0) {
            return Err(input_err(format!(
                "duration {d}: expected a duration ≥ 0 in s"
            )));
        }
        sc.sim.duration = d;
    }
    Ok(sc)
}

// ---------------------------------------------------------------- stepping

/// A run: the model and the crate's one run loop (`sim::Runner`: the state,
/// the scratch memory, the input-side effects), as `sim::run::run_streaming`
/// sets them up.
struct Engine {
    model: Model,
    runner: Runner,
    /// The inputs of the last step (shaped), or the first inputs before one.
    last: Inputs,
}

impl Engine {
    fn new(sc: &RsScenario) -> PyResult<Self> {
        let model = sc
            .model()
            .map_err(|e| ScenarioError::new_err(format!("{}: {e}", sc.name)))?;
        let runner = Runner::for_scenario(&model, sc).map_err(sim_err)?;
        // The initial state was solved under the forces of the robot's past.
        let mut first = sc.inputs_at(0.0);
        if runner.shapes_inputs() && sc.sim.initial == sim::InitialCondition::FirstInputs {
            first.motor_forces = runner.applied().to_vec();
        }
        Ok(Self {
            model,
            runner,
            last: first,
        })
    }

    /// One step under `inputs` (their motor forces through the input-side
    /// effects first).
    fn step(&mut self, inputs: Inputs) -> Result<(), sim::SimError> {
        self.last = self.runner.step(&self.model, inputs)?;
        Ok(())
    }

    fn observe(&mut self, inputs: &Inputs) -> Result<Observation, sim::SimError> {
        self.runner.observe(&self.model, inputs)
    }

    fn state(&self) -> &State {
        self.runner.state()
    }
}

/// Observations as flat columns (the CSV's quantities, guider 1 first).
#[derive(Default)]
struct Trace {
    n: usize,
    cables: usize,
    t: Vec<f64>,
    pos: Vec<f64>,
    rot: Vec<f64>,
    theta: Vec<f64>,
    phi: Vec<f64>,
    psi: Vec<f64>,
    length: Vec<f64>,
    cable_length: Vec<f64>,
    cable_tension: Vec<f64>,
    energy: Vec<f64>,
    kinetic: Vec<f64>,
    elastic: Vec<f64>,
    gravity: Vec<f64>,
    locked: Vec<bool>,
}

impl Trace {
    fn new(n: usize, cables: usize) -> Self {
        Self {
            n,
            cables,
            ..Self::default()
        }
    }

    fn push(&mut self, o: &Observation) {
        self.t.push(o.t);
        for (p, s) in o.world_from_guider.iter().zip(&o.segments) {
            self.pos
                .extend([p.translation.x, p.translation.y, p.translation.z]);
            for a in 0..3 {
                for b in 0..3 {
                    self.rot.push(p.rotation[(a, b)]);
                }
            }
            self.theta.push(s.theta);
            self.phi.push(s.phi);
            self.psi.push(s.psi);
            self.length.push(s.length);
        }
        self.cable_length.extend(&o.cable_length);
        self.cable_tension.extend(&o.cable_tension_top);
        self.energy.push(o.energy.total());
        self.kinetic.push(o.energy.kinetic);
        self.elastic.push(o.energy.elastic);
        self.gravity.push(o.energy.gravity);
        self.locked.extend(&o.locked);
    }

    /// The columns as numpy arrays; `squeeze` drops the time axis (one
    /// observation).
    fn into_dict<'py>(self, py: Python<'py>, squeeze: bool) -> PyResult<Bound<'py, PyDict>> {
        let (n, c) = (self.n, self.cables);
        let tt = self.t.len();
        let lead = |rest: &[usize]| -> Vec<usize> {
            if squeeze {
                rest.to_vec()
            } else {
                std::iter::once(tt).chain(rest.iter().copied()).collect()
            }
        };
        let d = PyDict::new(py);
        if squeeze {
            d.set_item("t", self.t.first().copied().unwrap_or(0.0))?;
        } else {
            d.set_item("t", array(py, &[tt], self.t)?)?;
        }
        d.set_item("guider_positions", array(py, &lead(&[n, 3]), self.pos)?)?;
        d.set_item("guider_rotations", array(py, &lead(&[n, 3, 3]), self.rot)?)?;
        d.set_item("theta", array(py, &lead(&[n]), self.theta)?)?;
        d.set_item("phi", array(py, &lead(&[n]), self.phi)?)?;
        d.set_item("psi", array(py, &lead(&[n]), self.psi)?)?;
        d.set_item("length", array(py, &lead(&[n]), self.length)?)?;
        d.set_item("cable_length", array(py, &lead(&[c]), self.cable_length)?)?;
        d.set_item("cable_tension", array(py, &lead(&[c]), self.cable_tension)?)?;
        if squeeze {
            d.set_item("energy", self.energy[0])?;
            let e = PyDict::new(py);
            e.set_item("kinetic", self.kinetic[0])?;
            e.set_item("elastic", self.elastic[0])?;
            e.set_item("gravity", self.gravity[0])?;
            d.set_item("energy_terms", e)?;
        } else {
            d.set_item("energy", array(py, &[tt], self.energy)?)?;
            d.set_item("energy_kinetic", array(py, &[tt], self.kinetic)?)?;
            d.set_item("energy_elastic", array(py, &[tt], self.elastic)?)?;
            d.set_item("energy_gravity", array(py, &[tt], self.gravity)?)?;
        }
        let locked = numpy::PyArray::from_vec(py, self.locked);
        d.set_item("locked", locked.reshape(lead(&[n]))?)?;
        Ok(d)
    }
}

/// Why a run stopped early.
enum Stop {
    Sim(sim::SimError),
    Py(PyErr),
}

impl From<sim::SimError> for Stop {
    fn from(e: sim::SimError) -> Self {
        Stop::Sim(e)
    }
}

impl Stop {
    fn into_py(self, name: &str) -> PyErr {
        match self {
            Stop::Sim(e) => SimulationError::new_err(format!("simulating {name}: {e}")),
            Stop::Py(e) => e,
        }
    }
}

/// Ctrl-C (on the main thread) or a sibling's failure (`cancel`).
fn interrupted(cancel: &AtomicBool) -> Result<(), Stop> {
    if cancel.load(Ordering::Relaxed) {
        return Err(Stop::Py(pyo3::exceptions::PyKeyboardInterrupt::new_err(
            "cancelled: another run of simulate_many failed or was interrupted",
        )));
    }
    Python::attach(|py| py.check_signals()).map_err(|e| {
        cancel.store(true, Ordering::Relaxed);
        Stop::Py(e)
    })
}

/// How often a caller waiting for [`interruptible`]'s job looks for Ctrl-C.
const SIGNAL_POLL: std::time::Duration = std::time::Duration::from_millis(20);

/// Runs `job` on a thread of its own while the calling thread, without the
/// GIL, looks for Ctrl-C every [`SIGNAL_POLL`]: on a signal the signal's
/// exception (KeyboardInterrupt) is raised. With `cancel`, it is set first
/// and the job, which looks at it, is waited for (it ends within one of its
/// simulations' [`srcbot::discrepancy::predict::CANCEL_EVERY`] steps, or
/// the end of a workflow stage); without, the job has no stop of its own
/// and finishes in the background, its result dropped. A panic in the job
/// is an exception.
fn interruptible<T: Send + 'static>(
    py: Python<'_>,
    cancel: Option<Cancel>,
    job: impl FnOnce() -> T + Send + 'static,
) -> PyResult<T> {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::Builder::new()
        .name("srcbot-py-job".into())
        .spawn(move || {
            let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(job));
            let _ = tx.send(r);
        })
        .map_err(|e| SimulationError::new_err(format!("starting a worker thread: {e}")))?;
    let panicked = |_| pyo3::panic::PanicException::new_err("the run panicked (a bug in srcbot)");
    py.detach(move || {
        loop {
            match rx.recv_timeout(SIGNAL_POLL) {
                Ok(r) => return r.map_err(panicked),
                Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
                    return Err(SimulationError::new_err(
                        "the worker thread ended without a result",
                    ));
                }
                Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
            }
            if let Err(e) = Python::attach(|py| py.check_signals()) {
                if let Some(c) = &cancel {
                    c.cancel();
                    let _ = rx.recv();
                }
                return Err(e);
            }
        }
    })
}

/// `srcbot simulate`'s loop (`sim::run::run_streaming`): observations at
/// t = 0, every `every` steps and at the last step. Called without the GIL.
fn run_scenario(sc: &RsScenario, every: u64, cancel: &AtomicBool) -> Result<Trace, Stop> {
    let mut e = Engine::new(sc).map_err(Stop::Py)?;
    let dt = e.model.integration().dt;
    let steps = checked_step_count(sc.sim.duration, dt, "duration")
        .map_err(|x| Stop::Sim(sim::SimError::Input(x.to_string())))?;
    let mut trace = Trace::new(e.model.guiders(), e.model.cable_count());
    let first = e.last.clone();
    trace.push(&e.observe(&first)?);
    let every = every.max(1);
    for k in 1..=steps {
        e.step(sc.inputs_at(e.state().t))?;
        if k % every == 0 || k == steps {
            // Shaped forces have memory: report those of the step just taken.
            let next = if e.runner.shapes_inputs() {
                e.last.clone()
            } else {
                sc.inputs_at(e.state().t)
            };
            trace.push(&e.observe(&next)?);
        }
        if k % SIGNAL_EVERY == 0 {
            interrupted(cancel)?;
        }
    }
    Ok(trace)
}

/// Run one scenario (see `srcbot.simulate`); a dict of arrays.
#[pyfunction]
#[pyo3(signature = (scenario, dt = None, duration = None, integrator = None, every = 1))]
fn simulate<'py>(
    py: Python<'py>,
    scenario: &Bound<'py, PyAny>,
    dt: Option<f64>,
    duration: Option<f64>,
    integrator: Option<String>,
    every: u64,
) -> PyResult<Bound<'py, PyDict>> {
    if every == 0 {
        return Err(input_err("every 0: expected a whole number ≥ 1"));
    }
    let sc = with_overrides(scenario_of(scenario)?, dt, duration, integrator.as_deref())?;
    let cancel = AtomicBool::new(false);
    let trace = py
        .detach(|| run_scenario(&sc, every, &cancel))
        .map_err(|s| s.into_py(&sc.name))?;
    trace.into_dict(py, false)
}

/// Run many scenarios on `threads` threads (default: the machine's cores)
/// without the GIL; results in input order, each equal to a sequential run.
#[pyfunction]
#[pyo3(signature = (scenarios, threads = None, dt = None, duration = None, integrator = None, every = 1))]
fn simulate_many<'py>(
    py: Python<'py>,
    scenarios: &Bound<'py, PyAny>,
    threads: Option<usize>,
    dt: Option<f64>,
    duration: Option<f64>,
    integrator: Option<String>,
    every: u64,
) -> PyResult<Bound<'py, PyList>> {
    if every == 0 {
        return Err(input_err("every 0: expected a whole number ≥ 1"));
    }
    let mut list = Vec::new();
    for obj in scenarios.try_iter()? {
        list.push(with_overrides(
            scenario_of(&obj?)?,
            dt,
            duration,
            integrator.as_deref(),
        )?);
    }
    let threads = match threads {
        Some(0) => return Err(input_err("threads 0: expected at least 1")),
        Some(t) => t,
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    }
    .min(list.len().max(1));
    let next = AtomicUsize::new(0);
    let cancel = AtomicBool::new(false);
    let results: Vec<Result<Trace, Stop>> = py.detach(|| {
        let work = || {
            let mut done = Vec::new();
            loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(sc) = list.get(i) else { break };
                let r = run_scenario(sc, every, &cancel);
                if r.is_err() {
                    cancel.store(true, Ordering::Relaxed);
                }
                done.push((i, r));
            }
            done
        };
        let mut all: Vec<(usize, Result<Trace, Stop>)> = std::thread::scope(|s| {
            let helpers: Vec<_> = (1..threads).map(|_| s.spawn(work)).collect();
            // This thread works too (it is the one that sees Ctrl-C).
            let mut mine = work();
            for h in helpers {
                match h.join() {
                    Ok(d) => mine.extend(d),
                    Err(p) => std::panic::resume_unwind(p),
                }
            }
            mine
        });
        all.sort_by_key(|(i, _)| *i);
        all.into_iter().map(|(_, r)| r).collect()
    });
    // The first real failure, not a sibling's cancellation.
    let mut errors: Vec<(usize, Stop)> = Vec::new();
    let mut traces = Vec::new();
    for (i, r) in results.into_iter().enumerate() {
        match r {
            Ok(t) => traces.push(t),
            Err(e) => errors.push((i, e)),
        }
    }
    if !errors.is_empty() {
        let pick = errors
            .iter()
            .position(|(_, e)| matches!(e, Stop::Sim(_)))
            .unwrap_or(0);
        let (i, e) = errors.swap_remove(pick);
        return Err(e.into_py(&format!("scenario {i} ({})", list[i].name)));
    }
    let out = PyList::empty(py);
    for t in traces {
        out.append(t.into_dict(py, false)?)?;
    }
    Ok(out)
}

/// A model stepped one step at a time (see `srcbot.Sim`).
#[pyclass(module = "srcbot._srcbot", name = "Sim")]
struct Sim {
    scenario: RsScenario,
    engine: Engine,
    lock: bool,
}

impl Sim {
    fn inputs(
        &self,
        py: Python<'_>,
        forces: &Bound<'_, PyAny>,
        external: Option<&Bound<'_, PyAny>>,
        lock: Option<bool>,
    ) -> PyResult<Inputs> {
        let motor_forces = tensions(py, forces, self.engine.model.cable_count(), "forces")?;
        let (external, moments) = match external {
            Some(x) if !x.is_none() => loads(py, x, self.engine.model.guiders(), "external")?,
            _ => (Vec::new(), Vec::new()),
        };
        Ok(Inputs {
            motor_forces,
            external,
            moments,
            lock: lock.unwrap_or(self.lock),
        })
    }
}

#[pymethods]
impl Sim {
    /// Start at the scenario's initial condition (as `srcbot simulate`
    /// does), optionally with another step (s) or integrator.
    #[new]
    #[pyo3(signature = (scenario, dt = None, integrator = None))]
    fn new(
        scenario: &Bound<'_, PyAny>,
        dt: Option<f64>,
        integrator: Option<String>,
    ) -> PyResult<Self> {
        let sc = with_overrides(scenario_of(scenario)?, dt, None, integrator.as_deref())?;
        let engine = Engine::new(&sc)?;
        let lock = sc.inputs_at(0.0).lock;
        Ok(Self {
            scenario: sc,
            engine,
            lock,
        })
    }

    /// Advance `n` steps of dt under motor `forces` ((cables,) N, ≥ 0),
    /// `external` loads ((n, 3) N or (n, 6) N and N·m, world frame) and the
    /// switchable guiders' `lock` (None: as before). Input-side effects of
    /// the scenario act on the forces. Releases the GIL for n > 1.
    #[pyo3(signature = (forces, external = None, lock = None, n = 1))]
    fn step(
        &mut self,
        py: Python<'_>,
        forces: &Bound<'_, PyAny>,
        external: Option<&Bound<'_, PyAny>>,
        lock: Option<bool>,
        n: u64,
    ) -> PyResult<()> {
        let inputs = self.inputs(py, forces, external, lock)?;
        self.lock = inputs.lock;
        let name = self.scenario.name.clone();
        let fail = |e: sim::SimError| SimulationError::new_err(format!("stepping {name}: {e}"));
        if n <= 1 {
            return self.engine.step(inputs).map_err(fail);
        }
        let engine = &mut self.engine;
        let cancel = AtomicBool::new(false);
        py.detach(|| {
            for k in 1..=n {
                engine.step(inputs.clone())?;
                if k % SIGNAL_EVERY == 0 {
                    interrupted(&cancel)?;
                }
            }
            Ok::<(), Stop>(())
        })
        .map_err(|s| match s {
            Stop::Sim(e) => fail(e),
            Stop::Py(e) => e,
        })
    }

    /// The observation now: poses, segment shapes, cable lengths and
    /// tensions, energies. Tensions depend on the motor forces: by default
    /// those of the last step (after input-side effects); pass `forces`
    /// (and `external`, `lock`) to observe under others, as `srcbot
    /// simulate` observes under the schedule's next inputs.
    #[pyo3(signature = (forces = None, external = None, lock = None))]
    fn observe<'py>(
        &mut self,
        py: Python<'py>,
        forces: Option<&Bound<'py, PyAny>>,
        external: Option<&Bound<'py, PyAny>>,
        lock: Option<bool>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let inputs = match forces {
            Some(f) if !f.is_none() => self.inputs(py, f, external, lock)?,
            _ => self.engine.last.clone(),
        };
        let o = self.engine.observe(&inputs).map_err(sim_err)?;
        let mut t = Trace::new(self.engine.model.guiders(), self.engine.model.cable_count());
        t.push(&o);
        t.into_dict(py, true)
    }

    /// Back to the initial condition (time 0, input-side effects reset).
    fn reset(&mut self) -> PyResult<()> {
        self.engine = Engine::new(&self.scenario)?;
        self.lock = self.scenario.inputs_at(0.0).lock;
        Ok(())
    }

    /// Simulated time, s.
    #[getter]
    fn time(&self) -> f64 {
        self.engine.state().t
    }

    /// Steps taken since the start.
    #[getter]
    fn steps(&self) -> u64 {
        self.engine.state().step
    }

    /// The step, s.
    #[getter]
    fn dt(&self) -> f64 {
        self.engine.model.integration().dt
    }

    /// Number of guiders.
    #[getter]
    fn guiders(&self) -> usize {
        self.engine.model.guiders()
    }

    /// Number of cables.
    #[getter]
    fn cables(&self) -> usize {
        self.engine.model.cable_count()
    }

    /// The scenario this simulation runs.
    #[getter]
    fn scenario(&self) -> Scenario {
        Scenario {
            inner: self.scenario.clone(),
        }
    }

    /// The state: `t` (s), `step`, generalised positions `q` and velocities
    /// `v` (per segment: bending vector u_x, u_y in rad, twist ψ in rad,
    /// chord in m; and their rates), and each guider's lock pose (None when
    /// free). Assigning a dict of the same form sets it.
    #[getter]
    fn state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = self.engine.state();
        let d = PyDict::new(py);
        d.set_item("t", s.t)?;
        d.set_item("step", s.step)?;
        d.set_item("q", array(py, &[s.q.len()], s.q.clone())?)?;
        d.set_item("v", array(py, &[s.v.len()], s.v.clone())?)?;
        let locks = PyList::empty(py);
        for l in &s.locks {
            match l {
                Some(q) => locks.append(array(py, &[q.len()], q.clone())?)?,
                None => locks.append(py.None())?,
            }
        }
        d.set_item("locks", locks)?;
        Ok(d)
    }

    #[setter]
    fn set_state(&mut self, py: Python<'_>, d: &Bound<'_, PyDict>) -> PyResult<()> {
        let mut s = self.engine.state().clone();
        let get = |k: &str| {
            d.get_item(k)?.ok_or_else(|| {
                input_err(format!(
                    "state: missing `{k}` (expected t, step, q, v, locks)"
                ))
            })
        };
        s.t = get("t")?.extract()?;
        s.step = get("step")?.extract()?;
        for (k, dst) in [("q", &mut s.q), ("v", &mut s.v)] {
            let (shape, v) = floats(py, &get(k)?, &format!("state {k}"))?;
            if shape != [dst.len()] {
                return Err(input_err(format!(
                    "state {k}: shape {}: expected ({},)",
                    shape_text(&shape),
                    dst.len()
                )));
            }
            check_finite(&v, &format!("state {k}"))?;
            *dst = v;
        }
        let locks = get("locks")?;
        let mut new_locks = Vec::new();
        for (i, l) in locks.try_iter()?.enumerate() {
            let l = l?;
            new_locks.push(if l.is_none() {
                None
            } else {
                let (_, v) = floats(py, &l, &format!("state locks[{i}]"))?;
                check_finite(&v, &format!("state locks[{i}]"))?;
                Some(v)
            });
        }
        if new_locks.len() != s.locks.len() {
            return Err(input_err(format!(
                "state locks: {} entries: expected {} (one per guider)",
                new_locks.len(),
                s.locks.len()
            )));
        }
        s.locks = new_locks;
        if !s.t.is_finite() {
            return Err(input_err("state t: expected a finite time in s"));
        }
        self.engine.runner.set_state(s);
        Ok(())
    }
}

// ---------------------------------------------------------------- statics

/// The static equilibrium under `tensions` (N per cable) and loads on the
/// top guider (`tip_force` N, `tip_moment` N·m, world frame) or on every
/// guider (`external`, (n, 3) or (n, 6)).
#[pyfunction]
#[pyo3(signature = (scenario, tensions, tip_force = None, tip_moment = None, external = None))]
fn statics<'py>(
    py: Python<'py>,
    scenario: &Bound<'py, PyAny>,
    tensions: &Bound<'py, PyAny>,
    tip_force: Option<&Bound<'py, PyAny>>,
    tip_moment: Option<&Bound<'py, PyAny>>,
    external: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let sc = scenario_of(scenario)?;
    let model = sc
        .model()
        .map_err(|e| ScenarioError::new_err(format!("{}: {e}", sc.name)))?;
    let n = model.guiders();
    let motor_forces = self::tensions(py, tensions, model.cable_count(), "tensions")?;
    let (mut ext, mut moments) = match external {
        Some(x) if !x.is_none() => loads(py, x, n, "external")?,
        _ => (Vec::new(), Vec::new()),
    };
    if let Some(f) = tip_force.filter(|f| !f.is_none()) {
        ext.push(ExternalForce {
            guider: n,
            force: vector3(py, f, "tip_force")?,
        });
    }
    if let Some(m) = tip_moment.filter(|m| !m.is_none()) {
        moments.push(ExternalMoment {
            guider: n,
            moment: vector3(py, m, "tip_moment")?,
        });
    }
    let inputs = Inputs {
        motor_forces,
        external: ext,
        moments,
        lock: false,
    };
    // The Newton solve has no stop of its own: on Ctrl-C it finishes in
    // the background (within its iteration cap), its result dropped.
    let (model, state, obs) = interruptible(py, None, move || {
        let state = model.equilibrium(&inputs)?;
        let mut ws = model.workspace();
        let obs = model.observe(&state, &inputs, &mut ws)?;
        Ok::<_, sim::SimError>((model, state, obs))
    })?
    .map_err(|e| SimulationError::new_err(format!("static equilibrium of {}: {e}", sc.name)))?;
    let mut t = Trace::new(n, model.cable_count());
    t.push(&obs);
    let d = t.into_dict(py, true)?;
    d.set_item("q", array(py, &[state.q.len()], state.q)?)?;
    Ok(d)
}

// ---------------------------------------------------------------- measured

/// Measured runs as columns: `t` first, then each channel (NaN where a
/// sample is missing), in the CSV's order; and each channel's declared
/// resolution.
fn measured_dict<'py>(
    py: Python<'py>,
    m: &Measured,
) -> PyResult<(Bound<'py, PyDict>, Bound<'py, PyDict>)> {
    let d = PyDict::new(py);
    d.set_item("t", array(py, &[m.times.len()], m.times.clone())?)?;
    let res = PyDict::new(py);
    for c in &m.channels {
        let v: Vec<f64> = c.values.iter().map(|x| x.unwrap_or(f64::NAN)).collect();
        d.set_item(c.name(), array(py, &[v.len()], v)?)?;
        if let Some(r) = c.resolution {
            res.set_item(c.name(), r)?;
        }
    }
    Ok((d, res))
}

fn measured_err(e: impl std::fmt::Display) -> PyErr {
    MeasuredError::new_err(e.to_string())
}

/// A measured run from a CSV path, or from columns (a dict of equal-length
/// arrays, or the columns of a DataFrame: NaN for a missing sample), read
/// by the CSV reader (same checks, same messages; `file` names it).
fn measured_of(py: Python<'_>, obj: &Bound<'_, PyAny>) -> PyResult<(Measured, Option<String>)> {
    if obj.extract::<String>().is_ok() || obj.hasattr("__fspath__")? {
        let path: String = obj.str()?.extract()?;
        let m = Measured::load(std::path::Path::new(&path)).map_err(measured_err)?;
        return Ok((m, Some(path)));
    }
    let (file, items) = if obj.hasattr("to_dict")? && obj.hasattr("columns")? {
        let cols = obj.getattr("columns")?;
        let mut items = Vec::new();
        for c in cols.try_iter()? {
            let c = c?;
            let col = obj.get_item(&c)?.call_method0("to_numpy")?;
            items.push((c.str()?.extract::<String>()?, col));
        }
        ("<measured DataFrame>", items)
    } else if let Ok(d) = obj.cast::<PyDict>() {
        let mut items = Vec::new();
        for (k, v) in d.iter() {
            items.push((k.str()?.extract::<String>()?, v));
        }
        ("<measured dict>", items)
    } else {
        return Err(input_err(format!(
            "measured: expected a CSV path, a dict of arrays or a pandas DataFrame, got {}",
            obj.get_type().name()?
        )));
    };
    let mut cols: Vec<(String, Vec<f64>)> = Vec::new();
    for (name, v) in items {
        let (shape, v) = floats(py, &v, &format!("measured column `{name}`"))?;
        if shape.len() != 1 {
            return Err(MeasuredError::new_err(format!(
                "{file}: column `{name}` has shape {}: expected one value per sample",
                shape_text(&shape)
            )));
        }
        if let Some((first, f)) = cols.first()
            && f.len() != v.len()
        {
            return Err(MeasuredError::new_err(format!(
                "{file}: column `{name}` has {} samples but `{first}` has {}: expected equal lengths",
                v.len(),
                f.len()
            )));
        }
        cols.push((name, v));
    }
    // CSV text for the reader (through the csv crate's writer): row k + 2
    // is sample k (after the header), NaN an empty cell.
    let mut text = srcbot::csvio::Text::new("");
    text.names(&cols.iter().map(|c| c.0.as_str()).collect::<Vec<_>>());
    let rows = cols.first().map_or(0, |c| c.1.len());
    for k in 0..rows {
        text.values(cols.iter().map(|(_, v)| Some(v[k]).filter(|x| !x.is_nan())));
    }
    let text = text.finish();
    let m = Measured::from_csv(&text, file).map_err(measured_err)?;
    Ok((m, None))
}

/// Read a measured CSV into columns.
#[pyfunction]
fn read_measured<'py>(
    py: Python<'py>,
    path: &Bound<'py, PyAny>,
) -> PyResult<(Bound<'py, PyDict>, Bound<'py, PyDict>)> {
    let (m, _) = measured_of(py, path)?;
    measured_dict(py, &m)
}

/// Columns (a dict or a DataFrame) as measured-CSV text.
#[pyfunction]
fn measured_to_csv(py: Python<'_>, measured: &Bound<'_, PyAny>) -> PyResult<String> {
    Ok(measured_of(py, measured)?.0.to_csv())
}

fn effects_of(
    py: Python<'_>,
    sc: &RsScenario,
    effects: Option<&Bound<'_, PyDict>>,
) -> PyResult<sim::Effects> {
    let mut fx = sim::Effects::default();
    if let Some(d) = effects {
        for (k, v) in d.iter() {
            let name: String = k.extract()?;
            let (_, vals) = floats(py, &v, &format!("effect {name}"))?;
            let text = format!(
                "{name}={}",
                vals.iter()
                    .map(|x| format!("{x:?}"))
                    .collect::<Vec<_>>()
                    .join(",")
            );
            library::parse_assignment(&mut fx, &text, &sc.robot)
                .map_err(|m| input_err(format!("effect {m}")))?;
        }
    }
    fx.validate(&sc.robot)
        .map_err(|e| input_err(format!("effects: {e}")))?;
    Ok(fx)
}

/// A synthetic measured run (see `srcbot.synth`): the columns and their
/// declared resolutions, the same draws as `srcbot synth`.
#[pyfunction]
#[pyo3(signature = (scenario, effects = None, noise = 3e-4, noise_theta = 3e-3, seed = 1, observe = "top".to_string(), rate = 100.0, dropout = 0.02))]
#[allow(clippy::too_many_arguments)]
fn synth<'py>(
    py: Python<'py>,
    scenario: &Bound<'py, PyAny>,
    effects: Option<&Bound<'py, PyDict>>,
    noise: f64,
    noise_theta: f64,
    seed: u64,
    observe: String,
    rate: f64,
    dropout: f64,
) -> PyResult<(Bound<'py, PyDict>, Bound<'py, PyDict>)> {
    let sc = scenario_of(scenario)?;
    let fx = effects_of(py, &sc, effects)?;
    let observe = Observe::parse(&observe).map_err(|m| input_err(format!("observe {m}")))?;
    let opts = SynthOptions {
        effects: fx,
        noise,
        noise_theta,
        seed,
        observe,
        rate,
        dropout,
        ..SynthOptions::default()
    };
    let name = sc.name.clone();
    let cancel = opts.cancel.clone();
    let m = interruptible(py, Some(cancel), move || {
        srcbot::discrepancy::synth::synth(&sc, &opts)
    })?
    .map_err(|e| SimulationError::new_err(format!("synthesising {name}: {e}")))?;
    measured_dict(py, &m)
}

/// The discrepancy workflow (see `srcbot.discrepancy`): summary.json's
/// content as JSON text, and the augmented scenario's TOML.
#[pyfunction]
#[pyo3(signature = (scenario, measured, out = None, validation = "events".to_string(), holdout = 1.0 / 3.0, max_effects = 3, register = false, only = None, threads = 2, discover = true))]
#[allow(clippy::too_many_arguments)]
fn discrepancy(
    py: Python<'_>,
    scenario: &Bound<'_, PyAny>,
    measured: &Bound<'_, PyAny>,
    out: Option<std::path::PathBuf>,
    validation: String,
    holdout: f64,
    max_effects: usize,
    register: bool,
    only: Option<Vec<String>>,
    threads: usize,
    discover: bool,
) -> PyResult<(String, String)> {
    let scenario_path: Option<String> = match scenario.extract::<String>() {
        Ok(s) if sim::scenario::builtin(&s).is_none() => Some(s),
        _ => None,
    };
    let sc = scenario_of(scenario)?;
    let (m, measured_path) = measured_of(py, measured)?;
    let file = measured_path.clone().unwrap_or_else(|| "<measured>".into());
    m.check_guiders(sc.robot.guiders, &file)
        .map_err(measured_err)?;
    m.check_cables(sc.robot.cable_count(), &file)
        .map_err(measured_err)?;
    let validation = match validation.as_str() {
        "events" => ValidationScheme::Events,
        "tail" => ValidationScheme::Tail(holdout),
        v => {
            return Err(input_err(format!(
                "validation `{v}`: expected `events` or `tail`"
            )));
        }
    };
    let mut opts = Options {
        validation,
        max_effects,
        threads,
        register,
        discover,
        ..Options::default()
    };
    if let Some(only) = only {
        opts.candidates = Vec::new();
        for name in &only {
            let Some(s) = library::spec(name.trim()).filter(|s| !s.nuisance) else {
                return Err(input_err(format!(
                    "only {name}: unknown effect: expected one of {} (measurement_frame is fitted with register=True)",
                    library::candidate_names().join(", ")
                )));
            };
            opts.candidates.push(s.name);
        }
    }
    if let Some(dir) = &out
        && dir.exists()
        && !dir.is_dir()
    {
        return Err(input_err(format!(
            "out {}: a file of that name exists; expected a folder for the report (it is created if missing)",
            dir.display()
        )));
    }
    srcbot::discrepancy::memory::check_fits(
        &srcbot::discrepancy::memory::Size::of(
            &m,
            srcbot::discrepancy::workflow::screening_columns(&sc, &opts),
        ),
        srcbot::discrepancy::memory::available_bytes(),
    )
    .map_err(|e| pyo3::exceptions::PyMemoryError::new_err(format!("{file}: {e}")))?;
    let cancel = opts.cancel.clone();
    let (sc, m, o) = interruptible(py, Some(cancel), move || {
        let o = run_workflow(&sc, &m, &opts, &|_, _, _| {});
        (sc, m, o)
    })?;
    let result = py.detach(|| {
        let o = o.map_err(|e| format!("discrepancy workflow on {}: {e}", sc.name))?;
        if let Some(dir) = &out {
            let mut inputs: Vec<&std::path::Path> = Vec::new();
            if let Some(p) = &scenario_path {
                inputs.push(std::path::Path::new(p));
            }
            if let Some(p) = &measured_path {
                inputs.push(std::path::Path::new(p));
            }
            report::write_report(dir, &sc, &m, &o, &inputs)
                .map_err(|e| format!("writing the report to {}: {e}", dir.display()))?;
        }
        let summary = serde_json::to_string(&report::summary(&m, &o)).map_err(|e| e.to_string())?;
        let mut aug = sc.clone();
        aug.effects = o.effects.clone();
        let aug = aug.to_toml().map_err(|e| e.to_string())?;
        Ok::<_, String>((summary, aug))
    });
    result.map_err(SimulationError::new_err)
}

// ---------------------------------------------------------------- matrix

fn matrix_opts(json: &str) -> PyResult<matrix::MatrixOptions> {
    serde_json::from_str(json).map_err(|e| input_err(format!("matrix options: {e}")))
}

/// The matrix's default options as JSON.
#[pyfunction]
fn matrix_default_options() -> PyResult<String> {
    serde_json::to_string(&matrix::MatrixOptions::default()).map_err(|e| input_err(e.to_string()))
}

/// Calibrate one scenario of the matrix (JSON), or None for an unknown name.
#[pyfunction]
fn matrix_calibrate(py: Python<'_>, scenario: String, options: String) -> PyResult<Option<String>> {
    let opts = matrix_opts(&options)?;
    let cal = py.detach(|| matrix::calibrate(&scenario, &opts));
    cal.map(|c| serde_json::to_string(&c).map_err(|e| input_err(e.to_string())))
        .transpose()
}

/// Every case from the calibrations (JSON texts), in the bench's order.
#[pyfunction]
fn matrix_cases(calibrations: Vec<String>, options: String) -> PyResult<Vec<String>> {
    let opts = matrix_opts(&options)?;
    let cals = calibrations
        .iter()
        .map(|c| serde_json::from_str(c).map_err(|e| input_err(format!("calibration: {e}"))))
        .collect::<PyResult<Vec<matrix::Calibration>>>()?;
    matrix::cases(&cals, &opts)
        .iter()
        .map(|c| serde_json::to_string(c).map_err(|e| input_err(e.to_string())))
        .collect()
}

/// Run and score one case (JSON); None when the bench would skip it.
#[pyfunction]
fn matrix_run_case(py: Python<'_>, case: String, options: String) -> PyResult<Option<String>> {
    let opts = matrix_opts(&options)?;
    let case: matrix::Case =
        serde_json::from_str(&case).map_err(|e| input_err(format!("case: {e}")))?;
    let r = py.detach(|| matrix::run_case(&case, &opts));
    r.map(|r| serde_json::to_string(&r).map_err(|e| input_err(e.to_string())))
        .transpose()
}

/// The scores (JSON) and the bench's closing text of scored cases.
#[pyfunction]
fn matrix_summary(results: Vec<String>, elapsed_s: f64) -> PyResult<(String, String)> {
    let rs = results
        .iter()
        .map(|r| serde_json::from_str(r).map_err(|e| input_err(format!("case result: {e}"))))
        .collect::<PyResult<Vec<matrix::CaseResult>>>()?;
    let s = matrix::score(&rs);
    let json = serde_json::to_string(&s).map_err(|e| input_err(e.to_string()))?;
    Ok((json, matrix::summary_text(&s, elapsed_s)))
}

/// Panics on purpose, so the tests can check that a Rust panic reaches
/// Python as an exception instead of aborting the interpreter.
#[pyfunction]
fn _panic_for_tests(in_worker_thread: bool) {
    if in_worker_thread {
        std::thread::scope(|s| {
            if let Err(p) = s
                .spawn(|| -> u8 { panic!("a panic in a worker thread") })
                .join()
            {
                std::panic::resume_unwind(p);
            }
        });
    }
    panic!("a panic in the calling thread");
}

/// Names of the library's candidate effects.
#[pyfunction]
fn effect_names() -> Vec<&'static str> {
    library::candidate_names()
}

#[pymodule]
fn _srcbot(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("SrcbotError", py.get_type::<SrcbotError>())?;
    m.add("ScenarioError", py.get_type::<ScenarioError>())?;
    m.add("MeasuredError", py.get_type::<MeasuredError>())?;
    m.add("SimulationError", py.get_type::<SimulationError>())?;
    m.add("InputError", py.get_type::<InputError>())?;
    m.add_class::<Scenario>()?;
    m.add_class::<Sim>()?;
    for f in [
        wrap_pyfunction!(simulate, m)?,
        wrap_pyfunction!(simulate_many, m)?,
        wrap_pyfunction!(statics, m)?,
        wrap_pyfunction!(synth, m)?,
        wrap_pyfunction!(discrepancy, m)?,
        wrap_pyfunction!(read_measured, m)?,
        wrap_pyfunction!(measured_to_csv, m)?,
        wrap_pyfunction!(effect_names, m)?,
        wrap_pyfunction!(matrix_default_options, m)?,
        wrap_pyfunction!(matrix_calibrate, m)?,
        wrap_pyfunction!(matrix_cases, m)?,
        wrap_pyfunction!(matrix_run_case, m)?,
        wrap_pyfunction!(matrix_summary, m)?,
        wrap_pyfunction!(_panic_for_tests, m)?,
    ] {
        m.add_function(f)?;
    }
    Ok(())
}
