"""Shared fixtures: the srcbot CLI binary the bit-for-bit tests compare with.

The binary is the one `cargo build --release` makes; `.ci/run` names it in
SRCBOT_BIN. Without it the comparisons fail (they are never skipped)."""

import csv
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest


def _find_bin():
    env = os.environ.get("SRCBOT_BIN")
    if env:
        return Path(env), "SRCBOT_BIN"
    target = os.environ.get("CARGO_TARGET_DIR")
    if target:
        return Path(target) / "release" / "srcbot", "CARGO_TARGET_DIR"
    return Path(__file__).resolve().parents[2] / "target" / "release" / "srcbot", "the repository's target/"


@pytest.fixture(scope="session")
def srcbot_bin():
    path, origin = _find_bin()
    if not (path.is_file() and os.access(path, os.X_OK)):
        pytest.fail(
            f"the srcbot CLI binary is not at {path} (from {origin}): build it with "
            "`cargo build --release` and set SRCBOT_BIN to its path",
            pytrace=False,
        )
    return str(path)


@pytest.fixture
def cli(srcbot_bin):
    """Run the CLI; fail with its stderr when it exits non-zero."""

    def run(*args):
        p = subprocess.run([srcbot_bin, *map(str, args)], capture_output=True, text=True, timeout=600)
        if p.returncode != 0:
            pytest.fail(f"srcbot {' '.join(map(str, args))} exited {p.returncode}:\n{p.stderr}")
        return p

    return run


def read_csv(path):
    """A CSV's columns by name ('#' lines skipped; an empty cell is NaN).
    Python's float() reads Rust's shortest round-trip numbers exactly."""
    with open(path, newline="") as f:
        rows = [r for r in csv.reader(f) if r and not r[0].startswith("#")]
    header, body = rows[0], rows[1:]
    return {
        name: np.array([float(r[i]) if r[i] != "" else np.nan for r in body])
        for i, name in enumerate(header)
    }


def bits_equal(a, b):
    """Equal bit for bit (NaN where the other is NaN)."""
    a = np.ascontiguousarray(a, dtype=np.float64)
    b = np.ascontiguousarray(b, dtype=np.float64)
    return a.shape == b.shape and bool(np.array_equal(a.view(np.uint64), b.view(np.uint64)))
