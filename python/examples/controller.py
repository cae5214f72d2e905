"""Hold the tip of the SRC-Bot at a target while something pushes it.

A PID controller on the tip's horizontal position closes a 1 kHz loop
around ``srcbot.Sim``: each step it reads the tip (``Sim.observe``), turns
the error into cable tensions on top of feed-forward ones and steps the
model. The target is the pose the robot reaches statically under the
feed-forward tensions (``srcbot.statics``); after 1 s to settle, a 0.15 N
sideways force pushes the tip from t = 1 s to 3 s.

    python python/examples/controller.py [--plot controller.png]

Prints the tip's error with and without the feedback loop.
"""

import argparse

import numpy as np

import srcbot

# Cable k's hole sits at angle 2πk/3 (0°, 120°, 240°): pulling it bends the
# robot toward that direction.
DIRECTIONS = np.array([[np.cos(a), np.sin(a)] for a in 2 * np.pi * np.arange(3) / 3])


def run(feedback, duration=6.0, push=(0.0, 0.15, 0.0), kp=200.0, ki=600.0, kd=20.0, settle=1.0):
    """The tip's trajectory after ``settle`` s (t, tip xyz, target) under the
    controller; ``feedback=False`` keeps the feed-forward tensions alone."""
    sc = srcbot.Scenario.load("default")
    f0 = np.array([3.0, 1.0, 1.0])  # N: the feed-forward tensions
    target = srcbot.statics(sc, f0)["guider_positions"][-1]
    sim = srcbot.Sim(sc)
    n = sim.guiders
    integral = np.zeros(2)
    previous = None
    ts, tips = [], []
    external = np.zeros((n, 3))
    while sim.time < duration:
        t = sim.time
        tip = sim.observe()["guider_positions"][-1]
        forces = f0
        if feedback:
            e = target[:2] - tip[:2]  # m, horizontal error
            de = np.zeros(2) if previous is None else (e - previous) / sim.dt
            previous = e
            integral += e * sim.dt
            u = kp * e + ki * integral + kd * de  # N along the error
            forces = np.clip(f0 + DIRECTIONS @ u, 0.0, 20.0)
        external[-1] = push if 1.0 + settle <= t < 3.0 + settle else 0.0
        sim.step(forces, external=external)
        if t >= settle:
            ts.append(t - settle)
            tips.append(tip)
    return np.array(ts), np.array(tips), target


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--plot", help="write a figure of the tip's error (needs matplotlib)")
    a = p.parse_args(argv)
    out = {}
    for label, fb in (("feed-forward only", False), ("PID feedback", True)):
        t, tip, target = run(fb)
        err = np.linalg.norm(tip[:, :2] - target[:2], axis=1)
        pushed = (t >= 2.0) & (t < 3.0)
        out[label] = (t, err)
        print(f"{label:18s}: tip error while pushed (2-3 s) {1e3 * err[pushed].max():6.2f} mm max, "
              f"{1e3 * err[t >= 4.5].max():5.2f} mm from 4.5 s")
    if a.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(7, 3.2))
        for label, (t, err) in out.items():
            ax.plot(t, 1e3 * err, label=label)
        ax.axvspan(1.0, 3.0, color="0.9", label="0.15 N push")
        ax.set_xlabel("t (s)")
        ax.set_ylabel("tip error (mm)")
        ax.legend()
        fig.tight_layout()
        fig.savefig(a.plot, dpi=120)
    return out


if __name__ == "__main__":
    main()
