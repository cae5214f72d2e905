"""The examples run and do what their docs say."""

import importlib.util
from pathlib import Path

import numpy as np

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def load(name):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_controller_holds_the_tip_against_the_push(tmp_path):
    out = load("controller").main(["--plot", str(tmp_path / "c.png")])
    t, free = out["feed-forward only"]
    t2, held = out["PID feedback"]
    assert np.array_equal(t, t2)
    pushed = (t >= 2.0) & (t < 3.0)  # the push is on (1-3 s), past its first second
    # Without feedback the 0.15 N push moves the tip by more than 10 mm; the
    # loop holds it within a tenth of a millimetre-scale band.
    assert free[pushed].max() > 10e-3
    assert held[pushed].max() < 0.05 * free[pushed].max()
    assert held[t >= 4.5].max() < 1e-3
    assert (tmp_path / "c.png").stat().st_size > 1000


def test_fit_effect_names_the_hidden_delay_and_draws_the_figure(tmp_path):
    out = tmp_path / "fit.png"
    report = load("fit_effect").main(["--out", str(out)])
    assert report["verdict_kind"] == "explained"
    assert report["effects"] == ["actuation_delay"]
    assert abs(report["parameters"]["actuation_delay"] - 0.03) < 0.003
    assert out.stat().st_size > 10_000
