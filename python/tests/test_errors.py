"""Bad input is a Python exception with a clear message, never a crash; a
Rust panic surfaces as an exception."""

import numpy as np
import pytest

import srcbot
from srcbot import _srcbot


@pytest.fixture
def sim():
    return srcbot.Sim("fig6b")


@pytest.mark.parametrize(
    "forces, match",
    [
        ([1.0, 2.0], r"forces: shape \(2,\): expected \(3,\)"),
        ([1.0, 2.0, 3.0, 4.0], r"forces: shape \(4,\): expected \(3,\)"),
        ([[1.0, 2.0, 3.0]], r"forces: shape \(1, 3\): expected \(3,\)"),
        ([1.0, np.nan, 0.0], r"forces: element 1 is NaN: expected finite"),
        ([1.0, 0.0, np.inf], r"forces: element 2 is inf: expected finite"),
        ([1.0, -0.5, 0.0], r"forces: element 1 is -0.5: expected a tension ≥ 0 N"),
        (["a", "b", "c"], r"forces: expected numbers"),
        ([1.0, [2.0], 3.0], r"forces: expected numbers"),
    ],
)
def test_bad_forces(sim, forces, match):
    with pytest.raises(srcbot.InputError, match=match):
        sim.step(forces)
    # The simulation did not move and still steps.
    assert sim.time == 0.0
    sim.step([1.0, 0.0, 0.0])
    assert sim.steps == 1


def test_integer_and_float32_forces_are_cast(sim):
    sim.step(np.array([1, 0, 0]))
    sim.step(np.array([1, 0, 0], dtype=np.float32))
    assert sim.steps == 2


def test_bad_external_loads(sim):
    with pytest.raises(srcbot.InputError, match=r"external: shape \(5, 4\): expected \(5, 3\)"):
        sim.step([0, 0, 0], external=np.zeros((5, 4)))
    with pytest.raises(srcbot.InputError, match=r"external: shape \(3,\)"):
        sim.step([0, 0, 0], external=[1.0, 2.0, 3.0])
    ext = np.zeros((5, 3))
    ext[3, 1] = np.nan
    with pytest.raises(srcbot.InputError, match="external: element 10 is NaN"):
        sim.step([0, 0, 0], external=ext)


def test_bad_statics_input():
    with pytest.raises(srcbot.InputError, match="tensions: element 0 is -1"):
        srcbot.statics("fig6b", [-1.0, 0.0, 0.0])
    with pytest.raises(srcbot.InputError, match=r"tip_force: shape \(2,\)"):
        srcbot.statics("fig6b", [0.0, 0.0, 0.0], tip_force=[1.0, 2.0])
    with pytest.raises(srcbot.InputError, match="tip_moment: element 2 is NaN"):
        srcbot.statics("fig6b", [0.0, 0.0, 0.0], tip_moment=[0.0, 0.0, np.nan])


def test_bad_options():
    with pytest.raises(srcbot.InputError, match="integrator `euler`"):
        srcbot.simulate("fig6b", duration=0.01, integrator="euler")
    with pytest.raises(srcbot.InputError, match="duration -1"):
        srcbot.simulate("fig6b", duration=-1.0)
    with pytest.raises(srcbot.InputError, match="every 0"):
        srcbot.simulate("fig6b", duration=0.01, every=0)
    with pytest.raises(srcbot.InputError, match="scenario: expected a srcbot.Scenario"):
        srcbot.simulate(42)
    with pytest.raises(srcbot.InputError, match="threads 0"):
        srcbot.simulate_many(["fig6b"], threads=0)
    with pytest.raises(srcbot.ScenarioError, match="dt"):
        srcbot.simulate("fig6b", dt=-0.001)
    with pytest.raises(srcbot.InputError, match="effect `no_such_effect`: unknown effect"):
        srcbot.synth("fig6b", effects={"no_such_effect": 1.0})
    with pytest.raises(srcbot.InputError, match="observe `sideways`"):
        srcbot.synth("fig6b", observe="sideways")
    with pytest.raises(srcbot.InputError, match="unknown option"):
        srcbot.discrepancy("fig6b", {"t": [0.0]}, max_effect=2)


def test_a_diverging_run_is_a_simulation_error():
    # RK4 at a 0.1 s step is far outside its stability region on this robot.
    with pytest.raises(srcbot.SimulationError, match="simulating fig6b: state diverged at t = "):
        srcbot.simulate("fig6b", dt=0.1, integrator="rk4", duration=5.0)


@pytest.mark.parametrize("in_worker_thread", [False, True])
def test_a_rust_panic_is_an_exception(in_worker_thread):
    with pytest.raises(BaseException) as e:
        _srcbot._panic_for_tests(in_worker_thread)
    assert type(e.value).__name__ == "PanicException"
    assert "a panic in" in str(e.value)
    # The interpreter goes on.
    assert srcbot.Scenario.load("fig6b").guiders == 5
