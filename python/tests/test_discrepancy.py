"""synth and discrepancy against `srcbot synth` and `srcbot discrepancy`."""

import json

import numpy as np
import pandas as pd
import pytest

import srcbot
from conftest import bits_equal, read_csv


def columns(x):
    return {k: np.asarray(x[k]) for k in x} if isinstance(x, dict) else {k: x[k].to_numpy() for k in x.columns}


@pytest.mark.parametrize("observe", ["top", "top+cables", "all"])
def test_synth_equals_the_cli(cli, tmp_path, observe):
    out = tmp_path / "m.csv"
    cli("synth", "fig6b", "--effect", "actuation_delay=0.03", "--effect", "base_tilt=0.002,-0.001",
        "--seed", "7", "--observe", observe, "--noise", "0.0005", "--out", out)
    ref = read_csv(out)
    got = srcbot.synth("fig6b", effects={"actuation_delay": 0.03, "base_tilt": [0.002, -0.001]},
                       seed=7, observe=observe, noise=0.0005, as_frame=False)
    assert list(got) == list(ref)
    for k in ref:
        assert bits_equal(got[k], ref[k]), k
    # Dropouts are NaN, and reading the CLI's file gives the same columns.
    assert any(np.isnan(v).any() for k, v in got.items() if k != "t")
    back = srcbot.read_measured(out, as_frame=False)
    for k in ref:
        assert bits_equal(back[k], ref[k]), k


def test_synth_gives_a_dataframe_with_pandas():
    df = srcbot.synth("fig6b", seed=2)
    assert isinstance(df, pd.DataFrame)
    assert list(df.columns) == ["t", "g5_x", "g5_y", "g5_z"]
    d = srcbot.synth("fig6b", seed=2, as_frame=False)
    for k in d:
        assert bits_equal(df[k].to_numpy(), d[k]), k
    other = srcbot.synth("fig6b", seed=3, as_frame=False)
    assert not bits_equal(other["g5_x"], d["g5_x"])


# A short run and two candidates keep the workflow to seconds.
SCENARIO = "load_30deg_top"
ONLY = "actuation_delay,stiffness_scale"


@pytest.fixture(scope="module")
def measured(tmp_path_factory):
    d = tmp_path_factory.mktemp("measured")
    m = srcbot.synth(SCENARIO, effects={"stiffness_scale": [1.15, 1.0]}, seed=4, as_frame=False)
    p = d / "measured.csv"
    p.write_text(srcbot._srcbot.measured_to_csv(m))
    return m, p


def without_wall(s):
    s = dict(s)
    s.pop("wall_s")
    return s


def test_discrepancy_equals_the_cli_and_writes_the_report(cli, tmp_path, measured):
    m, path = measured
    cli("discrepancy", SCENARIO, path, "--out", tmp_path / "cli", "--only", ONLY, "--quiet")
    ref = json.loads((tmp_path / "cli" / "summary.json").read_text())
    rep = srcbot.discrepancy(SCENARIO, path, out=tmp_path / "py", only=ONLY)
    assert without_wall(rep) == without_wall(ref)
    assert rep["verdict_kind"] == "explained" and rep["effects"] == ["stiffness_scale"]
    # The hidden 15% stiffer bending is found within its 95% half-width.
    fit, ci = rep["parameters"]["stiffness_scale[0]"], rep["ci95"]["stiffness_scale[0]"]
    assert abs(fit - 1.15) <= ci
    written = json.loads((tmp_path / "py" / "summary.json").read_text())
    assert without_wall(written) == without_wall(ref)
    for f in ("report.md", "augmented.toml", "scenario.toml", "measured.csv", "tracks.png", "residuals.svg"):
        assert (tmp_path / "py" / f).is_file(), f
    # The augmented scenario carries the fitted effect, and equals the CLI's
    # augmented.toml (less its comment line).
    assert rep.augmented.effects.stiffness_scale[0] == fit
    cli_aug = (tmp_path / "cli" / "augmented.toml").read_text().split("\n", 1)[1]
    assert rep.augmented == srcbot.Scenario.from_toml(cli_aug)


def test_discrepancy_takes_a_dict_or_a_dataframe(measured):
    m, path = measured
    a = srcbot.discrepancy(SCENARIO, path, only=ONLY)
    b = srcbot.discrepancy(SCENARIO, m, only=ONLY)
    c = srcbot.discrepancy(srcbot.Scenario.load(SCENARIO), pd.DataFrame(m), only=ONLY.split(","))
    assert without_wall(a) == without_wall(b) == without_wall(c)


def test_measured_errors(measured):
    m, _ = measured
    df = pd.DataFrame(m)
    df["g5_w"] = 0.0
    with pytest.raises(srcbot.MeasuredError, match=r"unknown column `g5_w`: expected `t`"):
        srcbot.discrepancy(SCENARIO, df)
    with pytest.raises(srcbot.MeasuredError, match="has 3 samples but `t` has"):
        srcbot.discrepancy(SCENARIO, dict(m, g5_x=np.zeros(3)))
    bad = dict(m)
    bad["t"] = bad["t"][::-1].copy()
    with pytest.raises(srcbot.MeasuredError, match="<measured dict>:"):
        srcbot.discrepancy(SCENARIO, bad)
    with pytest.raises(srcbot.MeasuredError, match="no_such.csv"):
        srcbot.discrepancy(SCENARIO, "no_such.csv")
    with pytest.raises(srcbot.InputError, match="expected a CSV path, a dict"):
        srcbot.discrepancy(SCENARIO, 3.0)


TERM_TOML = """
[[effects.term]]
kind = "constant"
chamber = 3
dof = "axial"
value = -30.0
"""


def test_a_term_reads_simulates_and_bad_ones_raise():
    # A constant axial force of -30 N on chamber 3 shortens it by 30/K:
    # the top guider sits lower by about that much (K = 5136 N/m: 5.8 mm).
    base = srcbot.Scenario.load("default")
    sc = srcbot.Scenario.from_toml(base.to_toml() + TERM_TOML)
    terms = sc.effects.term
    assert len(terms) == 1 and terms[0]["kind"] == "constant" and terms[0]["chamber"] == 3
    z0 = srcbot.simulate(base, duration=0.2).guider_positions[-1, -1, 2]
    z1 = srcbot.simulate(sc, duration=0.2).guider_positions[-1, -1, 2]
    assert 5.0e-3 < z0 - z1 < 6.5e-3, (z0, z1)
    # Chamber 9 of 5: the file's line and what was expected.
    with pytest.raises(srcbot.ScenarioError, match=r"effects\.term\[0\]\.chamber"):
        srcbot.Scenario.from_toml(base.to_toml() + TERM_TOML.replace("chamber = 3", "chamber = 9"))


def test_discover_is_an_option():
    with pytest.raises(srcbot.InputError, match="discover"):
        srcbot.discrepancy("fig6b", {"t": [0.0]}, no_such_option=1)
