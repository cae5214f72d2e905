"""simulate, Sim and simulate_many against the CLI and each other, bit for
bit; the GIL released; Ctrl-C."""

import _thread
import signal
import threading
import time

import numpy as np
import pytest

import srcbot
from conftest import bits_equal, read_csv

# A scenario file that exercises every input the step takes: motor forces,
# an external force and moment window, a lock, and input-side effects (the
# delay and the first-order lag act through the input shaper).
SHAPED = """
name = "shaped"
[sim]
dt = 0.001
duration = 0.6
[effects]
actuation_delay = 0.02
[[actuation]]
t = 0.0
forces = [0.5, 0.0, 0.0]
[[actuation]]
t = 0.1
forces = [4.0, 1.0, 0.0]
[[actuation]]
t = 0.35
forces = [0.0, 3.0, 2.0]
[[external]]
t_start = 0.2
t_end = 0.4
guider = 4
force = [0.0, 0.3, 0.0]
moment = [0.0, 0.0, 0.01]
[[lock]]
t = 0.3
locked = true
"""


def shaped():
    return srcbot.Scenario.from_toml(SHAPED, "shaped.toml")


def assert_trajectories_equal(a, b):
    for k in ("t", "guider_positions", "guider_rotations", "theta", "phi", "psi", "length",
              "cable_length", "cable_tension", "energy", "energy_kinetic"):
        assert bits_equal(a[k], b[k]), k
    assert np.array_equal(a["locked"], b["locked"])


def test_result_shapes_and_pandas():
    r = srcbot.simulate("fig6b", duration=0.05, every=10)
    n, c = 5, 3
    assert r.t.shape == (6,) and r.t[0] == 0.0 and abs(r.t[-1] - 0.05) < 1e-12
    assert r.guider_positions.shape == (6, n, 3)
    assert r.guider_rotations.shape == (6, n, 3, 3)
    for k in ("theta", "phi", "psi", "length", "locked"):
        assert getattr(r, k).shape == (6, n), k
    assert r.cable_length.shape == (6, c) and r.cable_tension.shape == (6, c)
    assert r.energy.shape == (6,)
    assert r.tip.shape == (6, 3)
    # Each rotation is orthonormal (the model's poses are rigid transforms).
    R = r.guider_rotations
    eye = np.einsum("tnij,tnkj->tnik", R, R)
    assert np.allclose(eye, np.eye(3), atol=1e-12)
    df = r.to_pandas()
    assert list(df.columns)[:4] == ["t", "g1_x", "g1_y", "g1_z"]
    assert list(df.columns)[-1] == "energy" and len(df) == 6


@pytest.mark.parametrize("name", ["fig6b", "load_30deg_top", "excite"])
def test_simulate_equals_the_cli_csv(cli, tmp_path, name):
    out = tmp_path / "run.csv"
    cli("simulate", name, "--duration", "0.3", "--every", "3", "--out", out)
    csv = read_csv(out)
    r = srcbot.simulate(name, duration=0.3, every=3)
    cols = r.to_dict()
    assert list(cols) == list(csv)
    for k in csv:
        assert bits_equal(cols[k], csv[k]), k


def test_simulate_with_overrides_and_shaped_inputs_equals_the_cli(cli, tmp_path):
    p = tmp_path / "shaped.toml"
    p.write_text(SHAPED)
    out = tmp_path / "run.csv"
    cli("simulate", p, "--dt", "0.002", "--integrator", "ros34pw2", "--out", out)
    csv = read_csv(out)
    cols = srcbot.simulate(p, dt=0.002, integrator="ros34pw2").to_dict()
    assert list(cols) == list(csv)
    for k in csv:
        assert bits_equal(cols[k], csv[k]), k


def step_loop(sc, shaper_active):
    """simulate's loop written against Sim: the schedule's inputs each step,
    observed under the next inputs (or the shaped ones, with input-side
    effects, as the CLI does)."""
    sim = srcbot.Sim(sc)
    obs = [sim.observe()]
    steps = int(np.ceil(sc.duration / sc.dt - 1e-9))
    for _ in range(steps):
        sim.step(**sc.inputs_at(sim.time))
        obs.append(sim.observe() if shaper_active else sim.observe(**sc.inputs_at(sim.time)))
    stack = lambda k: np.array([o[k] for o in obs])
    cols = {k: stack(k) for k in obs[0] if k != "energy_terms"}
    cols["energy_kinetic"] = np.array([o["energy_terms"]["kinetic"] for o in obs])
    return cols, sim


def test_sim_step_loop_equals_simulate():
    sc = srcbot.Scenario.load("fig6b")
    sc.duration = 0.4
    cols, sim = step_loop(sc, shaper_active=False)
    r = srcbot.simulate(sc)
    assert_trajectories_equal(cols, r)
    assert sim.steps == len(r) - 1 and sim.time == r.t[-1]


def test_sim_step_loop_with_input_side_effects_equals_simulate():
    sc = shaped()
    cols, _ = step_loop(sc, shaper_active=True)
    assert_trajectories_equal(cols, srcbot.simulate(sc))


def test_step_n_equals_n_single_steps_and_reset_starts_again():
    a, b = srcbot.Sim("fig6b"), srcbot.Sim("fig6b")
    f = [3.0, 0.5, 0.0]
    a.step(f, n=200)
    for _ in range(200):
        b.step(f)
    sa, sb = a.state, b.state
    assert sa["step"] == sb["step"] == 200
    assert bits_equal(sa["q"], sb["q"]) and bits_equal(sa["v"], sb["v"])
    first = srcbot.Sim("fig6b").state
    a.reset()
    assert a.time == 0.0 and bits_equal(a.state["q"], first["q"])


def test_state_round_trip_replays_bit_for_bit():
    sim = srcbot.Sim("fig6b")
    sim.step([2.0, 0.0, 1.0], n=50)
    saved = sim.state
    sim.step([0.0, 4.0, 0.0], n=30)
    after = sim.observe()["guider_positions"]
    sim.state = saved
    assert sim.steps == 50
    sim.step([0.0, 4.0, 0.0], n=30)
    assert bits_equal(sim.observe()["guider_positions"], after)
    with pytest.raises(srcbot.InputError, match=r"state q: shape \(3,\)"):
        sim.state = dict(saved, q=np.zeros(3))


def test_external_load_and_lock_change_the_motion():
    free, pushed = srcbot.Sim("fig6b"), srcbot.Sim("fig6b")
    push = np.zeros((5, 3))
    push[-1] = [0.0, 0.5, 0.0]  # N on the tip, +y
    for _ in range(300):
        free.step([0.0, 0.0, 0.0])
        pushed.step([0.0, 0.0, 0.0], external=push)
    dy = pushed.observe()["guider_positions"][-1, 1] - free.observe()["guider_positions"][-1, 1]
    assert dy > 1e-3, "a +y push on the tip moves it toward +y"
    # The chambers lock once compressed past the lock gap.
    locked = srcbot.Sim("lock_demo")
    locked.step([10.0, 10.0, 10.0], n=1000)
    assert not locked.observe()["locked"].any()
    locked.step([10.0, 10.0, 10.0], lock=True)
    locked.step([0.0, 0.0, 0.0])  # lock=None keeps it
    assert locked.observe()["locked"].any()
    locked.step([0.0, 0.0, 0.0], lock=False)
    assert not locked.observe()["locked"].any()


def test_simulate_many_equals_sequential_runs():
    scs = []
    for k, name in enumerate(["fig6b", "excite", "load_30deg_top", "fig6b", "inplane_a"]):
        sc = srcbot.Scenario.load(name)
        sc.duration = 0.25
        sc.effects.actuation_delay = 0.005 * k
        scs.append(sc)
    scs.append(shaped())
    seq = [srcbot.simulate(s) for s in scs]
    for threads in (1, 2, 3):
        par = srcbot.simulate_many(scs, threads=threads)
        assert len(par) == len(seq)
        for a, b in zip(par, seq):
            assert_trajectories_equal(a, b)
    assert srcbot.simulate_many([]) == []


def test_simulate_many_raises_the_failing_runs_error():
    good = srcbot.Scenario.load("fig6b")
    good.duration = 0.05
    bad = srcbot.Scenario.load("fig6b")
    bad.dt = 0.1
    bad.sim.integrator = "rk4"
    bad.duration = 5.0
    with pytest.raises(srcbot.SimulationError, match=r"scenario 1 \(fig6b\)"):
        srcbot.simulate_many([good, bad, good], threads=2)


class Counter(threading.Thread):
    """Counts in pure Python until stopped: it can only advance while no
    other thread holds the GIL."""

    def __init__(self):
        super().__init__(daemon=True)
        self.n = 0
        self.stop = False

    def run(self):
        while not self.stop:
            self.n += 1


@pytest.mark.parametrize("call", ["simulate", "simulate_many", "step"])
def test_a_second_thread_runs_during_a_long_call(call):
    sc = srcbot.Scenario.load("fig6b")
    sc.duration = 4.0
    c = Counter()
    c.start()
    time.sleep(0.05)
    before, t0 = c.n, time.perf_counter()
    if call == "simulate":
        srcbot.simulate(sc, every=100)
    elif call == "simulate_many":
        srcbot.simulate_many([sc, sc], threads=2, every=100)
    else:
        srcbot.Sim(sc).step([1.0, 0.0, 0.0], n=4000)
    during, wall = c.n - before, time.perf_counter() - t0
    c.stop = True
    c.join()
    assert wall > 0.05, f"the call took {wall:.3f} s: too short to tell"
    # With the GIL held for the whole call the counter could not move (at
    # most a few counts at the switches before and after).
    assert during > 10_000, f"the counter advanced {during} times in {wall:.2f} s"


@pytest.mark.parametrize("call", ["simulate", "simulate_many", "step"])
def test_ctrl_c_interrupts_a_long_run(call):
    sc = srcbot.Scenario.load("fig6b")
    sc.duration = 1000.0  # 10^6 steps: 10 s or more of wall time
    # Python's own SIGINT handler, whatever this process inherited (a
    # background job of a non-interactive shell starts with SIGINT ignored).
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    timer = threading.Timer(0.3, _thread.interrupt_main)
    t0 = time.perf_counter()
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            if call == "simulate":
                srcbot.simulate(sc, every=1000)
            elif call == "simulate_many":
                srcbot.simulate_many([sc, sc, sc], threads=2, every=1000)
            else:
                srcbot.Sim(sc).step([1.0, 0.0, 0.0], n=1_000_000)
        wall = time.perf_counter() - t0
    finally:
        timer.cancel()
        signal.signal(signal.SIGINT, previous)
    # Checked every 2048 steps (about 30 ms): it stops within a second of
    # the interrupt, far before the run's end.
    assert wall < 3.0, f"stopped after {wall:.2f} s"
