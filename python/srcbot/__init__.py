"""srcbot: simulate, step, fit and analyse the switchable rigid-continuum
robot (SRC-Bot) from numpy.

Every quantity is SI (m, s, N, N·m, rad, J), as in the ``srcbot`` CLI.
Guider arrays run from guider 1 (the lowest) to guider n (the tip); cable
arrays follow the robot's cable order.

- :class:`Scenario` -- robot, model, ``[sim]``, ``[effects]`` and the input
  schedule; ``Scenario.load("fig6b")`` or a TOML path; picklable.
- :func:`simulate` -- one run, as ``srcbot simulate``: a :class:`Trajectory`.
- :func:`simulate_many` -- many runs on a thread pool without the GIL.
- :class:`Sim` -- step the model from your own controller.
- :func:`statics` -- the static equilibrium under cable tensions and loads.
- :func:`synth` -- a synthetic measured run, as ``srcbot synth``.
- :func:`discrepancy` -- the discrepancy workflow, as ``srcbot discrepancy``.
- ``python -m srcbot.matrix`` -- the hidden-effect matrix, locally or on Ray.
"""

from __future__ import annotations

import json
import os
from typing import Any, Dict, Iterable, List, Mapping, Optional, Sequence, Union

import numpy as np

from . import _srcbot
from ._srcbot import (
    InputError,
    MeasuredError,
    ScenarioError,
    SimulationError,
    SrcbotError,
    effect_names,
)

__all__ = [
    "Scenario",
    "Sim",
    "Trajectory",
    "Report",
    "simulate",
    "simulate_many",
    "statics",
    "synth",
    "discrepancy",
    "read_measured",
    "effect_names",
    "SrcbotError",
    "ScenarioError",
    "MeasuredError",
    "SimulationError",
    "InputError",
]

PathLike = Union[str, "os.PathLike[str]"]

__version__ = "0.1.0"


class _Section:
    """Attribute access to one table of a scenario (``robot``, ``model``,
    ``sim``, ``effects``): reading a key gives its value, assigning one
    validates the whole scenario again (ScenarioError on a bad value,
    AttributeError on an unknown key). Nested lists (sections, cables) are
    copies: assign the whole key to change them."""

    __slots__ = ("_scenario", "_name")

    def __init__(self, scenario: "Scenario", name: str):
        object.__setattr__(self, "_scenario", scenario)
        object.__setattr__(self, "_name", name)

    def __getattr__(self, key: str) -> Any:
        if key.startswith("__"):
            raise AttributeError(key)
        return self._scenario._inner.get(self._name, key)

    def __setattr__(self, key: str, value: Any) -> None:
        if isinstance(value, np.ndarray):
            value = value.tolist()
        elif isinstance(value, np.generic):
            value = value.item()
        self._scenario._inner.set_value(self._name, key, value)

    def __getitem__(self, key: str) -> Any:
        return self.__getattr__(key)

    def __setitem__(self, key: str, value: Any) -> None:
        self.__setattr__(key, value)

    def to_dict(self) -> Dict[str, Any]:
        return self._scenario._inner.section(self._name)

    def keys(self) -> List[str]:
        return list(self.to_dict().keys())

    def __dir__(self) -> List[str]:
        return self.keys()

    def __repr__(self) -> str:
        return f"[{self._name}] {self.to_dict()!r}"


class Scenario:
    """A scenario: the robot (``.robot``), the formulation (``.model``),
    the ``[sim]`` settings (``.sim``), the ``[effects]`` (``.effects``) and
    the input schedule. Sections read and write by attribute::

        sc = srcbot.Scenario.load("fig6b")
        sc.robot.bending_stiffness          # N·m/rad
        sc.effects.actuation_delay = 0.03   # s, validated at once

    Picklable (as TOML), so it travels to worker processes.
    """

    __slots__ = ("_inner",)

    def __init__(self, source: Union["_srcbot.Scenario", PathLike] = "default"):
        """A built-in scenario by name or a TOML file (as :meth:`load`)."""
        if isinstance(source, _srcbot.Scenario):
            self._inner = source
        else:
            self._inner = _srcbot.Scenario.load(os.fspath(source))

    @classmethod
    def load(cls, path_or_builtin: PathLike) -> "Scenario":
        """A built-in scenario by name (see :meth:`builtins`) or a TOML file."""
        return cls(_srcbot.Scenario.load(os.fspath(path_or_builtin)))

    @classmethod
    def from_toml(cls, text: str, file: str = "<string>") -> "Scenario":
        """Parse and validate TOML text; ``file`` names it in errors."""
        return cls(_srcbot.Scenario.from_toml(text, file))

    @staticmethod
    def builtins() -> List[str]:
        return _srcbot.Scenario.builtins()

    def to_toml(self) -> str:
        return self._inner.to_toml()

    def copy(self) -> "Scenario":
        return Scenario(self._inner.copy())

    def inputs_at(self, t: float) -> Dict[str, Any]:
        """The schedule's inputs at time ``t`` (s), as :meth:`Sim.step`
        takes them: ``forces`` (cables,) N, ``external`` (n, 6) N and N·m,
        ``lock``."""
        return self._inner.inputs_at(t)

    def event_times(self) -> List[float]:
        return self._inner.event_times()

    @property
    def name(self) -> str:
        return self._inner.name

    @property
    def description(self) -> str:
        return self._inner.description

    @property
    def guiders(self) -> int:
        return self._inner.guiders

    @property
    def cables(self) -> int:
        return self._inner.cables

    @property
    def dt(self) -> float:
        return self._inner.dt

    @dt.setter
    def dt(self, value: float) -> None:
        self._inner.dt = value

    @property
    def duration(self) -> float:
        return self._inner.duration

    @duration.setter
    def duration(self, value: float) -> None:
        self._inner.duration = value

    @property
    def robot(self) -> _Section:
        return _Section(self, "robot")

    @property
    def model(self) -> _Section:
        return _Section(self, "model")

    @property
    def sim(self) -> _Section:
        return _Section(self, "sim")

    @property
    def effects(self) -> _Section:
        return _Section(self, "effects")

    @classmethod
    def _unpickle(cls, text: str, file: str) -> "Scenario":
        """A pickled scenario back from its TOML, checked as a scenario set
        from Python is (its schedule may run past a shortened duration)."""
        return cls(_srcbot.Scenario._unpickle(text, file))

    def __reduce__(self):
        return (Scenario._unpickle, (self.to_toml(), "<pickled scenario>"))

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Scenario) and self._inner == other._inner

    def __repr__(self) -> str:
        return repr(self._inner)


def _raw(scenario: Union[Scenario, PathLike]) -> Union["_srcbot.Scenario", str]:
    if isinstance(scenario, Scenario):
        return scenario._inner
    if isinstance(scenario, (str, os.PathLike)):
        return os.fspath(scenario)
    raise InputError(
        f"scenario: expected a srcbot.Scenario, a built-in name or a path, got {type(scenario).__name__}"
    )


class Trajectory:
    """A run's observations, one row per sample time:

    - ``t`` (T,) s;
    - ``guider_positions`` (T, n, 3) m and ``guider_rotations`` (T, n, 3, 3)
      (guider to world), world frame;
    - ``theta``, ``phi``, ``psi`` (T, n) rad and ``length`` (T, n) m, per
      segment (bending angle, bending plane, twist, arc length);
    - ``cable_length`` (T, cables) m and ``cable_tension`` (T, cables) N
      (top span);
    - ``energy`` (T,) J, and its terms ``energy_kinetic``,
      ``energy_elastic``, ``energy_gravity``;
    - ``locked`` (T, n) bool.
    """

    def __init__(self, columns: Mapping[str, Any]):
        self._c = dict(columns)
        for k, v in self._c.items():
            setattr(self, k, v)

    @property
    def tip(self) -> np.ndarray:
        """The top guider's position (T, 3), m."""
        return self.guider_positions[:, -1, :]

    @property
    def guiders(self) -> int:
        return self.guider_positions.shape[1]

    @property
    def cables(self) -> int:
        return self.cable_length.shape[1]

    def __len__(self) -> int:
        return len(self.t)

    def keys(self) -> List[str]:
        return list(self._c)

    def __getitem__(self, key: str) -> np.ndarray:
        return self._c[key]

    def to_dict(self) -> Dict[str, np.ndarray]:
        """The columns of ``srcbot simulate``'s CSV, by its names (``t``,
        ``g<i>_x`` .. ``g<i>_len``, ``cable<k>_len``, ``cable<k>_tension``,
        ``energy``), in its order."""
        out: Dict[str, np.ndarray] = {"t": self.t}
        for i in range(self.guiders):
            for q, arr in (
                ("x", self.guider_positions[:, i, 0]),
                ("y", self.guider_positions[:, i, 1]),
                ("z", self.guider_positions[:, i, 2]),
                ("theta", self.theta[:, i]),
                ("phi", self.phi[:, i]),
                ("psi", self.psi[:, i]),
                ("len", self.length[:, i]),
            ):
                out[f"g{i + 1}_{q}"] = arr
        for k in range(self.cables):
            out[f"cable{k + 1}_len"] = self.cable_length[:, k]
        for k in range(self.cables):
            out[f"cable{k + 1}_tension"] = self.cable_tension[:, k]
        out["energy"] = self.energy
        return out

    def to_pandas(self):
        """The CSV's columns as a DataFrame (needs pandas)."""
        import pandas as pd

        return pd.DataFrame(self.to_dict())

    def __repr__(self) -> str:
        return f"Trajectory({len(self)} samples, {self.guiders} guiders, {self.cables} cables)"


def simulate(
    scenario: Union[Scenario, PathLike],
    dt: Optional[float] = None,
    duration: Optional[float] = None,
    integrator: Optional[str] = None,
    every: int = 1,
) -> Trajectory:
    """Run ``scenario`` for its duration, as ``srcbot simulate`` does (bit for
    bit its CSV's values), observing at t = 0, every ``every`` steps and at
    the end. ``dt`` (s), ``duration`` (s) and ``integrator`` (``ros2``,
    ``ros34pw2``, ``rk4``, ...) override the scenario's. The GIL is released;
    Ctrl-C stops the run (KeyboardInterrupt)."""
    return Trajectory(_srcbot.simulate(_raw(scenario), dt, duration, integrator, every))


def simulate_many(
    scenarios: Iterable[Union[Scenario, PathLike]],
    threads: Optional[int] = None,
    dt: Optional[float] = None,
    duration: Optional[float] = None,
    integrator: Optional[str] = None,
    every: int = 1,
) -> List[Trajectory]:
    """:func:`simulate` for each scenario, on ``threads`` threads (default:
    the machine's cores) with the GIL released. Results come in input order
    and equal sequential runs bit for bit. The first failure is raised."""
    raws = [_raw(s) for s in scenarios]
    return [Trajectory(c) for c in _srcbot.simulate_many(raws, threads, dt, duration, integrator, every)]


class Sim:
    """A model stepped by the caller, MuJoCo style::

        sim = srcbot.Sim("fig6b")
        while sim.time < 1.0:
            sim.step([2.0, 0.0, 0.0])          # motor forces, N
        tip = sim.observe()["guider_positions"][-1]

    It starts where ``srcbot simulate`` starts (the scenario's initial
    condition) and applies the scenario's input-side effects to the forces,
    so feeding it the schedule (``scenario.inputs_at(sim.time)``) reproduces
    :func:`simulate` bit for bit.
    """

    def __init__(self, scenario: Union[Scenario, PathLike], dt: Optional[float] = None, integrator: Optional[str] = None):
        self._sim = _srcbot.Sim(_raw(scenario), dt, integrator)

    def step(self, forces, external=None, lock: Optional[bool] = None, n: int = 1) -> None:
        """Advance ``n`` steps of :attr:`dt` under motor ``forces``
        ((cables,) N, each ≥ 0), ``external`` loads ((n, 3) N or (n, 6) N
        and N·m per guider, world frame) and ``lock`` (the switchable
        guiders; None keeps the last value)."""
        self._sim.step(forces, external, lock, n)

    def observe(self, forces=None, external=None, lock=None) -> Dict[str, Any]:
        """The observation now (one row of :class:`Trajectory`, without the
        time axis, plus ``energy_terms``). Tensions are those under the last
        step's forces, or under ``forces`` when given."""
        return self._sim.observe(forces, external, lock)

    def reset(self) -> None:
        """Back to the initial condition."""
        self._sim.reset()

    @property
    def state(self) -> Dict[str, Any]:
        """``t``, ``step``, positions ``q`` and velocities ``v`` (per segment
        u_x, u_y, ψ in rad and the chord in m, and their rates), ``locks``."""
        return self._sim.state

    @state.setter
    def state(self, value: Dict[str, Any]) -> None:
        self._sim.state = value

    @property
    def time(self) -> float:
        return self._sim.time

    @property
    def steps(self) -> int:
        return self._sim.steps

    @property
    def dt(self) -> float:
        return self._sim.dt

    @property
    def guiders(self) -> int:
        return self._sim.guiders

    @property
    def cables(self) -> int:
        return self._sim.cables

    @property
    def scenario(self) -> Scenario:
        return Scenario(self._sim.scenario)

    def __repr__(self) -> str:
        return f"Sim(t = {self.time:.6g} s, {self.guiders} guiders, dt = {self.dt:g} s)"


def statics(
    scenario: Union[Scenario, PathLike],
    tensions,
    tip_force=None,
    tip_moment=None,
    external=None,
) -> Dict[str, Any]:
    """The static equilibrium under cable ``tensions`` ((cables,) N, ≥ 0), a
    ``tip_force`` (3,) N and ``tip_moment`` (3,) N·m on the top guider and
    ``external`` loads per guider ((n, 3) or (n, 6)), world frame. Returns
    the pose as arrays (``guider_positions`` (n, 3), ``theta`` (n,) ...,
    ``q``)."""
    return _srcbot.statics(_raw(scenario), tensions, tip_force, tip_moment, external)


def _frame(columns: Dict[str, np.ndarray], resolution: Dict[str, float], as_frame: Optional[bool]):
    if as_frame is None:
        try:
            import pandas  # noqa: F401
        except ImportError:
            as_frame = False
        else:
            as_frame = True
    if not as_frame:
        return columns
    import pandas as pd

    df = pd.DataFrame(columns)
    df.attrs["resolution"] = dict(resolution)
    return df


def synth(
    scenario: Union[Scenario, PathLike],
    effects: Optional[Mapping[str, Any]] = None,
    noise: float = 3e-4,
    seed: int = 1,
    observe: str = "top",
    noise_theta: float = 3e-3,
    rate: float = 100.0,
    dropout: float = 0.02,
    as_frame: Optional[bool] = None,
):
    """A synthetic measured run of ``scenario`` with hidden ``effects``
    (``{"actuation_delay": 0.03, "segment_stiffness": [1, 0.9, ...]}``), the
    same draws as ``srcbot synth``: position ``noise`` (m per axis),
    ``noise_theta`` (rad), ``seed``, ``observe`` (``top``, ``all``,
    ``cables``, ``top+cables``), sample ``rate`` (Hz), ``dropout``
    probability. The columns of the measured CSV (``t``, ``g<i>_x`` ..., NaN
    where a sample is missing): a DataFrame when pandas is installed (or
    ``as_frame=True``), else a dict of arrays."""
    cols, res = _srcbot.synth(
        _raw(scenario), dict(effects) if effects else None, noise, noise_theta, seed, observe, rate, dropout
    )
    return _frame(cols, res, as_frame)


def read_measured(path: PathLike, as_frame: Optional[bool] = None):
    """A measured CSV as columns (a DataFrame when pandas is installed)."""
    cols, res = _srcbot.read_measured(os.fspath(path))
    return _frame(cols, res, as_frame)


class Report(dict):
    """The discrepancy workflow's summary: the same dict as ``summary.json``
    (``verdict_kind``, ``verdict``, ``effects``, ``parameters``, ``ci95``,
    ``gaps``, ...), with the augmented scenario (the nominal one plus the
    fitted effects) as :attr:`augmented`."""

    augmented: Scenario

    def __init__(self, summary: Dict[str, Any], augmented: Scenario):
        super().__init__(summary)
        self.augmented = augmented


def discrepancy(
    scenario: Union[Scenario, PathLike],
    measured,
    out: Optional[PathLike] = None,
    **options: Any,
) -> Report:
    """Run the discrepancy workflow on ``measured`` (a CSV path, a dict of
    arrays or a DataFrame, with the measured CSV's column names) against
    ``scenario``. With ``out``, write the report folder as ``srcbot
    discrepancy --out`` does. Options (as the CLI's flags): ``validation``
    (``events`` or ``tail``), ``holdout``, ``max_effects``, ``register``,
    ``only`` (effect names), ``threads``, ``discover`` (default True: search
    the dictionary of generalised-force terms when no library set explains
    the run; the CLI's ``--no-discover`` is ``discover=False``). The GIL is
    released."""
    allowed = {"validation", "holdout", "max_effects", "register", "only", "threads", "discover"}
    unknown = sorted(set(options) - allowed)
    if unknown:
        raise InputError(f"discrepancy: unknown option(s) {', '.join(unknown)}: expected {', '.join(sorted(allowed))}")
    if isinstance(measured, os.PathLike):
        measured = os.fspath(measured)
    only = options.pop("only", None)
    if isinstance(only, str):
        only = [s for s in only.split(",") if s.strip()]
    summary, aug = _srcbot.discrepancy(
        _raw(scenario),
        measured,
        os.fspath(out) if out is not None else None,
        options.get("validation", "events"),
        options.get("holdout", 1.0 / 3.0),
        options.get("max_effects", 3),
        options.get("register", False),
        list(only) if only is not None else None,
        options.get("threads", 2),
        bool(options.get("discover", True)),
    )
    return Report(json.loads(summary), Scenario.from_toml(aug, "<augmented scenario>"))
