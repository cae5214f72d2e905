"""statics: the equilibrium against the dynamics settled at rest."""

import numpy as np
import pytest

import srcbot


def settle(sc, forces, external=None, seconds=32.0):
    sim = srcbot.Sim(sc)
    sim.step(forces, external=external, n=int(seconds / sim.dt))
    return sim.observe()


def test_equilibrium_matches_the_settled_dynamics():
    # Reference: the dynamic model under constant inputs, rung down for
    # 32 s (its slowest mode, lightly damped, is still at 2e-5 m after 16 s
    # and below 1e-7 m after 32 s). The statics solve the force balance by
    # Newton: the two agree to 1e-6 m, far below the millimetre scale of the
    # bend (the gap is the leftover motion).
    sc = srcbot.Scenario.load("fig6b")
    f = np.array([3.0, 0.0, 0.5])
    eq = srcbot.statics(sc, f)
    ref = settle(sc, f)
    assert eq["guider_positions"].shape == (5, 3)
    assert eq["theta"].shape == (5,) and eq["q"].ndim == 1
    assert np.max(np.abs(eq["guider_positions"] - ref["guider_positions"])) < 1e-6
    assert eq["guider_positions"][-1, 0] > 0.01, "cable 1 (at 0°) bends the robot toward +x"


def test_tip_force_and_moment():
    sc = srcbot.Scenario.load("fig6b")
    zero = srcbot.statics(sc, [0.0, 0.0, 0.0])
    push = srcbot.statics(sc, [0.0, 0.0, 0.0], tip_force=[0.0, 0.2, 0.0])
    assert push["guider_positions"][-1, 1] - zero["guider_positions"][-1, 1] > 1e-3
    # A tip force equals the same force in the per-guider table.
    ext = np.zeros((5, 3))
    ext[-1] = [0.0, 0.2, 0.0]
    same = srcbot.statics(sc, [0.0, 0.0, 0.0], external=ext)
    assert np.array_equal(same["guider_positions"], push["guider_positions"])
    ref = settle(sc, [0.0, 0.0, 0.0], external=ext)
    assert np.max(np.abs(push["guider_positions"] - ref["guider_positions"])) < 1e-6
    twist = srcbot.statics(sc, [0.0, 0.0, 0.0], tip_moment=[0.0, 0.0, 0.005])
    assert abs(twist["psi"]).sum() > abs(zero["psi"]).sum() + 1e-4
