"""The hidden-effect matrix: Ray and local processes against a sequential
run of the same cases (a small subset that takes seconds per case: one
short scenario, the null runs of two seeds at two noise levels, a coarse
step, and an unknown scenario name)."""

import json
import subprocess
import sys

import pytest

from srcbot import matrix

SMALL = {
    "scenarios": ["load_30deg_top", "no_such_scenario"],
    "seeds": 2,
    "noise": [0.0003, 0.001],
    "only": ["null"],
    "dt": 0.004,
    "threads": 1,
}


@pytest.fixture(scope="module")
def sequential():
    return matrix.run_matrix(SMALL, matrix.sequential_map)


def test_sequential_run_scores_every_case(sequential):
    scores, results = sequential
    # Seeds 1 and 2 at each noise level, in the bench's order.
    assert [r["line"].split(" truth=")[0] for r in results] == [
        "CASE load_30deg_top noise=0.0003 seed=1",
        "CASE load_30deg_top noise=0.0003 seed=2",
        "CASE load_30deg_top noise=0.001 seed=1",
        "CASE load_30deg_top noise=0.001 seed=2",
    ]
    assert all(r["category"] == "Null" for r in results)
    assert scores["nulls"]["total"] == 4
    assert scores["nulls"]["right"] == sum(r["ok"] for r in results)
    assert scores["single"]["total"] == 0


def test_ray_matrix_equals_sequential(sequential):
    import ray
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        scores, results = matrix.run_matrix(SMALL, matrix.ray_map(init=False))
    finally:
        ray.shutdown()
    assert results == sequential[1]
    assert scores == sequential[0]


def test_cli_in_local_processes_prints_the_bench_lines(sequential, tmp_path):
    # Seed 1 at 1 mm alone: its line and score equal the sequential run's.
    out = tmp_path / "scores.json"
    p = subprocess.run(
        [sys.executable, "-m", "srcbot.matrix", "--processes", "2", "--scenarios", ",".join(SMALL["scenarios"]),
         "--seeds", "1", "--noise", "0.001", "--only", "null", "--dt", "0.004", "--threads", "1",
         "--json", str(out)],
        capture_output=True, text=True, timeout=600,
    )
    assert p.returncode == 0, p.stderr
    lines = p.stdout.splitlines()
    case = sequential[1][2]
    assert lines[0] == "unknown scenario no_such_scenario"
    assert lines[1] == case["line"]
    assert lines[2] == "" and lines[3].startswith("== hidden-effect matrix (")
    assert lines[4].startswith("single effects right: – (target")
    assert f'nulls "agrees": {int(case["ok"])}/1 = ' in p.stdout
    saved = json.loads(out.read_text())
    assert saved["cases"] == [case]
