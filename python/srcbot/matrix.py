"""The hidden-effect matrix of ``cargo bench --bench discrepancy`` (same
cases, same scoring, same output lines), fanned out one case per task:

    python -m srcbot.matrix [--ray ADDRESS|local] [--processes N]
        [--scenarios a,b] [--seeds N] [--noise 0.0003,0.001] [--pairs N]
        [--triples N] [--only single,pair,triple,null,out] [--dt S]
        [--threads N] [--json FILE]

Without ``--ray`` the cases run in local processes (``--processes``,
default: the machine's cores). With ``--ray auto`` or ``--ray
ray://HOST:10001`` they run on that Ray cluster (every node needs this
package installed); ``--ray local`` starts a Ray instance on this machine.

The steps (each a pure function, see ``srcbot::discrepancy::matrix``):
calibrate each scenario (one task per scenario), enumerate the cases from
the calibrations (here, in order: the random pairs and triples depend on
it), then run and score each case (one task per case). The ``CASE`` lines
are printed in the bench's order, then the bench's summary.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from typing import Any, Callable, Dict, List, Optional, Sequence

from . import _srcbot


def default_options() -> Dict[str, Any]:
    """The matrix's defaults (every paper scenario and excite, 5 seeds, two
    noise levels, 6 pairs and 3 triples, the scenarios' own step)."""
    return json.loads(_srcbot.matrix_default_options())


def _opts(options: Optional[Dict[str, Any]]) -> str:
    o = default_options()
    for k, v in (options or {}).items():
        if k not in o:
            raise _srcbot.InputError(f"matrix option `{k}`: expected one of {', '.join(sorted(o))}")
        o[k] = v
    return json.dumps(o)


def calibrate(scenario: str, options: str) -> Optional[str]:
    """One scenario's calibration (JSON), or None for an unknown name."""
    return _srcbot.matrix_calibrate(scenario, options)


def run_case(case: str, options: str) -> Optional[str]:
    """One case run and scored (JSON), or None when the bench skips it."""
    return _srcbot.matrix_run_case(case, options)


def cases(calibrations: Sequence[str], options: str) -> List[str]:
    return _srcbot.matrix_cases(list(calibrations), options)


def summary(results: Sequence[str], elapsed_s: float):
    """The scores (a dict) and the bench's closing text."""
    scores, text = _srcbot.matrix_summary(list(results), elapsed_s)
    return json.loads(scores), text


Mapper = Callable[[Callable[[str, str], Optional[str]], List[str], str], List[Optional[str]]]


def sequential_map(f, items: List[str], options: str) -> List[Optional[str]]:
    return [f(x, options) for x in items]


def process_map(processes: Optional[int] = None) -> Mapper:
    def run(f, items: List[str], options: str) -> List[Optional[str]]:
        if not items:
            return []
        with ProcessPoolExecutor(max_workers=processes) as ex:
            return list(ex.map(f, items, [options] * len(items)))

    return run


def ray_map(address: Optional[str] = None, init: bool = True, **init_kwargs: Any) -> Mapper:
    """One Ray task per item. ``address``: ``local`` (a Ray instance on this
    machine), ``auto`` (the cluster this machine belongs to) or
    ``ray://HOST:PORT``. With ``init=False`` the caller has called
    ``ray.init`` already."""
    import ray

    if init and not ray.is_initialized():
        if address in (None, "local"):
            ray.init(**init_kwargs)
        else:
            ray.init(address=address, **init_kwargs)

    @ray.remote
    def task(name: str, item: str, options: str) -> Optional[str]:
        from srcbot import matrix as m

        return getattr(m, name)(item, options)

    def run(f, items: List[str], options: str) -> List[Optional[str]]:
        opts_ref = ray.put(options)
        return ray.get([task.remote(f.__name__, x, opts_ref) for x in items])

    return run


def run_matrix(options: Optional[Dict[str, Any]] = None, mapper: Mapper = sequential_map, out=None):
    """Run the matrix with ``mapper`` (sequential, :func:`process_map` or
    :func:`ray_map`); print the CASE lines and the summary to ``out`` (None:
    print nothing). Returns ``(scores, results)``: the tallies as a dict and
    each scored case (a dict, in the bench's order)."""
    opts = _opts(options)
    started = time.monotonic()
    names = json.loads(opts)["scenarios"]
    cals = mapper(calibrate, list(names), opts)
    known = []
    for name, c in zip(names, cals):
        if c is None:
            if out is not None:
                print(f"unknown scenario {name}", file=out)
        else:
            known.append(c)
    all_cases = cases(known, opts)
    results = [r for r in mapper(run_case, all_cases, opts) if r is not None]
    if out is not None:
        for r in results:
            print(json.loads(r)["line"], file=out)
    scores, text = summary(results, time.monotonic() - started)
    if out is not None:
        print(text, end="", file=out)
    return scores, [json.loads(r) for r in results]


def main(argv: Optional[Sequence[str]] = None) -> int:
    p = argparse.ArgumentParser(prog="python -m srcbot.matrix", description=__doc__.split("\n\n")[0])
    p.add_argument("--ray", metavar="ADDRESS", help="`local`, `auto` or ray://HOST:PORT; without it, local processes")
    p.add_argument("--processes", type=int, default=None, help="local worker processes (default: the cores)")
    p.add_argument("--scenarios", help="comma-separated built-in scenarios")
    p.add_argument("--seeds", type=int)
    p.add_argument("--noise", help="comma-separated position noise levels, m")
    p.add_argument("--pairs", type=int)
    p.add_argument("--triples", type=int)
    p.add_argument("--only", help="comma-separated kinds: single, pair, triple, null, out")
    p.add_argument("--dt", type=float, help="one step (s, with ROS2) for truth and fits")
    p.add_argument("--threads", type=int, help="threads of each workflow run")
    p.add_argument("--json", metavar="FILE", help="also write the scores and the scored cases as JSON")
    a = p.parse_args(argv)
    o: Dict[str, Any] = {}
    if a.scenarios:
        o["scenarios"] = [s for s in a.scenarios.split(",") if s]
    if a.noise:
        o["noise"] = [float(x) for x in a.noise.split(",") if x]
    if a.only:
        o["only"] = [s for s in a.only.split(",") if s]
    for k in ("seeds", "pairs", "triples", "dt", "threads"):
        if getattr(a, k) is not None:
            o[k] = getattr(a, k)
    if a.ray:
        mapper = ray_map(a.ray)
    else:
        mapper = process_map(a.processes)
    scores, results = run_matrix(o, mapper, out=sys.stdout)
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"scores": scores, "cases": results}, f, indent=1)
    return 0


if __name__ == "__main__":
    # Through the package's module, so that worker processes find the task
    # functions under `srcbot.matrix` rather than `__main__`.
    from srcbot.matrix import main as _main

    sys.exit(_main())
