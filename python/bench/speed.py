"""Speed of the Python package against the Rust core; prints figures and
ratios, asserts nothing (timings depend on the machine and its load).

    python python/bench/speed.py [--steps N] [--runs N] [--duration S] [--threads N]

1. ``Sim.step`` called from Python once per step, against the same steps
   taken in one Rust loop (``Sim.step(forces, n=N)``, which never returns to
   Python between steps): the cost of crossing into Python and reading the
   forces array each step. Target: at most 2x.
2. ``simulate_many`` of ``--runs`` Fig 6(b) runs (their full 15 s at 1 ms by
   default) on ``--threads`` threads, against the same runs one after the
   other. Target on 2 threads: at most 0.6x the sequential time.

Each timing is the best of ``--repeat`` tries (the least disturbed by other
processes). The CPU time per run and the CPU/wall ratios tell a busy machine
from a slow implementation: on 2 threads with a core each, CPU/wall is about
2; near 1, other processes held the second core and the wall-time ratio
says nothing about the threads.
"""

import argparse
import os
import time

import numpy as np

import srcbot


def best(f, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return min(times)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", type=int, default=20000)
    p.add_argument("--runs", type=int, default=100)
    p.add_argument("--duration", type=float, default=None, help="s of each run (default: Fig 6(b)'s 15 s)")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--repeat", type=int, default=3)
    a = p.parse_args()

    sc = srcbot.Scenario.load("fig6b")
    forces = np.array([3.0, 1.0, 0.0])
    n = a.steps

    def rust_loop():
        srcbot.Sim(sc).step(forces, n=n)

    def python_loop():
        sim = srcbot.Sim(sc)
        step = sim.step
        for _ in range(n):
            step(forces)

    def python_loop_observe():
        sim = srcbot.Sim(sc)
        for _ in range(n):
            sim.step(forces)
            sim.observe()

    start = best(lambda: srcbot.Sim(sc), a.repeat)
    t_rust = best(rust_loop, a.repeat) - start
    t_py = best(python_loop, a.repeat) - start
    t_obs = best(python_loop_observe, a.repeat) - start
    print(f"fig6b, {sc.guiders} guiders, dt = {sc.dt} s, {n} steps (cores: {os.cpu_count()})")
    print(f"  Rust step loop:             {1e6 * t_rust / n:8.2f} µs/step")
    print(f"  Sim.step from Python:       {1e6 * t_py / n:8.2f} µs/step   ratio {t_py / t_rust:.2f}x (target ≤ 2x)")
    print(f"  Sim.step + Sim.observe:     {1e6 * t_obs / n:8.2f} µs/step   (a controller reading the pose each step)")

    many = [sc] * a.runs
    kw = dict(duration=a.duration, every=100)
    cpu_seq = []

    def sequential():
        c0 = time.process_time()
        for s in many:
            srcbot.simulate(s, **kw)
        cpu_seq.append(time.process_time() - c0)

    t_seq = best(sequential, max(1, a.repeat - 2))
    cpu = []

    def parallel():
        c0 = time.process_time()
        srcbot.simulate_many(many, threads=a.threads, **kw)
        cpu.append(time.process_time() - c0)

    t_par = best(parallel, max(1, a.repeat - 2))
    d = a.duration if a.duration is not None else sc.duration
    print(f"{a.runs} Fig 6(b) runs of {d} s:")
    print(f"  sequential:                 {t_seq:8.2f} s")
    print(f"  simulate_many, {a.threads} threads:   {t_par:8.2f} s   ratio {t_par / t_seq:.2f}x (target ≤ 0.6x on 2 threads)")
    # CPU time over wall time: about the thread count when every thread had
    # a core of its own; about 1 when other processes held the other cores.
    print(f"  CPU time per run:           {min(cpu_seq) / a.runs:8.3f} s sequential, {min(cpu) / a.runs:.3f} s in simulate_many")
    print(f"  CPU time / wall time:       {min(cpu_seq) / t_seq:8.2f} sequential, {min(cpu) / t_par:.2f} in simulate_many "
          f"(load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)")


if __name__ == "__main__":
    main()
