"""Ctrl-C (SIGINT) interrupts the long calls: discrepancy, synth, statics.

Each call is started long (10 s or more of wall time on a 2-core machine),
SIGINT is sent to this process 0.5 s in, and the call must raise
KeyboardInterrupt within a bound far below its own length."""

import os
import signal
import threading
import time

import pytest

import srcbot


def _long_call(call):
    if call == "discrepancy":
        # The whole library on Fig 6(b): 10 s or more.
        measured = srcbot.synth("fig6b", effects={"actuation_delay": 0.03}, seed=2, as_frame=False)
        return lambda: srcbot.discrepancy("fig6b", measured)
    if call == "synth":
        sc = srcbot.Scenario.load("fig6b")
        sc.duration = 1000.0  # 10^6 steps: 10 s or more
        return lambda: srcbot.synth(sc, as_frame=False)
    sc = srcbot.Scenario.load("fig6b")
    sc.robot.guiders = 200  # a dense Newton solve of about 5 s
    return lambda: srcbot.statics(sc, [1.0, 0.0, 0.0])


@pytest.mark.parametrize("call", ["discrepancy", "synth", "statics"])
def test_sigint_interrupts_a_long_call(call):
    run = _long_call(call)
    # Python's own SIGINT handler, whatever this process inherited (a
    # background job of a non-interactive shell starts with SIGINT ignored).
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    timer = threading.Timer(0.5, lambda: os.kill(os.getpid(), signal.SIGINT))
    t0 = time.perf_counter()
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            run()
        wall = time.perf_counter() - t0
    finally:
        timer.cancel()
        signal.signal(signal.SIGINT, previous)
    # The signal is looked for every 20 ms; a cancelled workflow or synth
    # ends within one simulation's 100 steps or one workflow stage, a
    # statics solve is left to finish in the background: well within 3 s
    # of the signal, against 5 s or more for the call itself.
    assert wall < 3.5, f"{call} stopped {wall:.2f} s after its start"
