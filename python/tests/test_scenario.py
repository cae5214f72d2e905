"""Scenario: loading, TOML round trips, attribute access, pickling, errors."""

import pickle
import subprocess
import sys

import pytest

import srcbot


def test_builtins_load_and_round_trip_through_toml():
    names = srcbot.Scenario.builtins()
    assert "fig6b" in names and "excite" in names
    for name in names:
        sc = srcbot.Scenario.load(name)
        back = srcbot.Scenario.from_toml(sc.to_toml())
        assert back == sc, name
        assert back.to_toml() == sc.to_toml()


def test_load_a_file(tmp_path):
    p = tmp_path / "mine.toml"
    p.write_text(srcbot.Scenario.load("fig6b").to_toml())
    assert srcbot.Scenario.load(p) == srcbot.Scenario.load("fig6b")
    assert srcbot.Scenario(p) == srcbot.Scenario("fig6b") != srcbot.Scenario()
    assert srcbot.Scenario.load(str(p)).name == "fig6b"


def test_attribute_access_reads_and_validates_writes():
    sc = srcbot.Scenario.load("fig6b")
    assert sc.guiders == 5 and sc.cables == 3
    ei = sc.robot.bending_stiffness
    assert isinstance(ei, float) and ei > 0
    assert sc.sim.dt == sc.dt
    assert sc.effects.actuation_delay == 0.0
    sc.effects.actuation_delay = 0.03
    assert sc.effects.actuation_delay == 0.03
    sc.robot.bending_stiffness = 2 * ei
    assert sc.robot.bending_stiffness == 2 * ei
    # The change reaches the TOML and the model.
    assert "actuation_delay = 0.03" in sc.to_toml()
    assert srcbot.Scenario.load("fig6b") != sc
    with pytest.raises(srcbot.ScenarioError, match=r'^scenario "fig6b", \[robot\] bending_stiffness: `robot.bending_stiffness` = -1'):
        sc.robot.bending_stiffness = -1.0
    with pytest.raises(srcbot.ScenarioError, match=r"\[effects\] stiffness_scale: .*expected"):
        sc.effects.stiffness_scale = [1.0, 1.0, 1.0]
    with pytest.raises(AttributeError, match="no key `bending_stiffnes`"):
        sc.robot.bending_stiffnes = 1.0
    with pytest.raises(AttributeError):
        sc.robot.no_such_key
    # A failed write leaves the scenario as it was.
    assert sc.robot.bending_stiffness == 2 * ei
    sc.duration = 1.5
    assert sc.duration == 1.5 and sc.sim.duration == 1.5
    assert "bending_stiffness" in sc.robot.keys()


def test_copy_is_independent():
    sc = srcbot.Scenario.load("fig6b")
    c = sc.copy()
    c.effects.actuation_delay = 0.01
    assert sc.effects.actuation_delay == 0.0


def test_pickle_round_trip_and_in_another_process(tmp_path):
    sc = srcbot.Scenario.load("excite")
    sc.effects.actuation_delay = 0.02
    back = pickle.loads(pickle.dumps(sc))
    assert back == sc and back.to_toml() == sc.to_toml()
    # Another interpreter reads the same bytes into the same scenario.
    p = tmp_path / "sc.pkl"
    p.write_bytes(pickle.dumps(sc))
    code = f"import pickle, srcbot; s = pickle.load(open({str(p)!r}, 'rb')); print(s.effects.actuation_delay, s.name)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["0.02", "excite"]


def test_a_shortened_run_keeps_its_schedule_as_the_cli_duration_does():
    # Fig 6(b) has actuation at 5 s and a push from 8 s: a 1 s run cuts
    # them, as `srcbot simulate fig6b --duration 1` does, and the scenario
    # still pickles; as a file, the same TOML is refused with the entry's
    # line and the run's end.
    sc = srcbot.Scenario.load("fig6b")
    sc.duration = 1.0
    back = pickle.loads(pickle.dumps(sc))
    assert back == sc and back.duration == 1.0
    text = sc.to_toml()
    line = next(k for k, l in enumerate(text.splitlines()) if l.startswith("t = 5.0")) + 1
    with pytest.raises(srcbot.ScenarioError, match=rf"^short.toml:{line}: actuation entry 2: .*after the run's end \(sim.duration = 1 s\)"):
        srcbot.Scenario.from_toml(text, "short.toml")


def test_toml_errors_name_file_and_line():
    text = srcbot.Scenario.load("fig6b").to_toml()
    lines = text.splitlines()
    i = next(k for k, l in enumerate(lines) if l.startswith("bending_stiffness"))
    lines[i] = "bending_stiffness = -3.0"
    with pytest.raises(srcbot.ScenarioError, match=rf"^mine.toml:{i + 1}: .*bending_stiffness"):
        srcbot.Scenario.from_toml("\n".join(lines), "mine.toml")


def test_another_versions_toml_is_an_error_with_its_line():
    # A key this version does not know (as a newer or older file has) is
    # refused, naming the line, not silently dropped.
    text = srcbot.Scenario.load("fig6b").to_toml()
    lines = text.splitlines()
    i = next(k for k, l in enumerate(lines) if l.strip() == "[sim]")
    lines.insert(i + 1, 'solver = "implicit-v2"')
    with pytest.raises(srcbot.ScenarioError, match=rf"^v2.toml:{i + 2}:\d+: unknown field `solver`"):
        srcbot.Scenario.from_toml("\n".join(lines), "v2.toml")
    with pytest.raises(srcbot.ScenarioError, match="no such file, and not a built-in"):
        srcbot.Scenario.load("no_such_scenario")
    with pytest.raises(srcbot.ScenarioError):
        srcbot.Scenario.from_toml("this is = not [ toml")


def test_errors_are_value_errors_with_a_common_base():
    for e in (srcbot.ScenarioError, srcbot.MeasuredError, srcbot.SimulationError, srcbot.InputError):
        assert issubclass(e, srcbot.SrcbotError) and issubclass(e, ValueError)


def test_inputs_at_follows_the_schedule():
    sc = srcbot.Scenario.load("fig6b")
    t = sc.event_times()
    assert t == sorted(t)
    a = sc.inputs_at(0.0)
    assert a["forces"].shape == (3,) and a["external"].shape == (5, 6)
    assert a["lock"] in (True, False)
    late = sc.inputs_at(sc.duration)
    assert late["forces"].shape == (3,)
