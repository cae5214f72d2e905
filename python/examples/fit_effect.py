"""From a scenario to a fitted effect, in numpy: simulate Fig 6(b), make a
measured run in which the motors act 30 ms late, let the discrepancy
workflow find the delay, and plot the measured, nominal and augmented tips.

    python python/examples/fit_effect.py [--out fit.png] [--report DIR]
"""

import argparse
from pathlib import Path

import numpy as np

import srcbot


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "docs" / "fit.png"))
    p.add_argument("--report", help="also write the report folder here")
    a = p.parse_args(argv)

    sc = srcbot.Scenario.load("fig6b")
    # A measured run: the top guider at 100 Hz, 0.3 mm noise, 2% dropouts,
    # from a robot whose motors act 30 ms late.
    measured = srcbot.synth(sc, effects={"actuation_delay": 0.03}, seed=5, as_frame=False)
    report = srcbot.discrepancy(sc, measured, out=a.report)
    print(report["verdict"])
    print("fitted:", report["parameters"], "95% CI:", report["ci95"])
    print(f"judging-window gap {report['gap_before_mm']:.2f} mm -> {report['gap_after_mm']:.2f} mm")

    nominal = srcbot.simulate(sc, every=10)
    augmented = srcbot.simulate(report.augmented, every=10)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t, x = measured["t"], measured[f"g{sc.guiders}_x"]
    nom = np.interp(t, nominal.t, nominal.tip[:, 0])
    aug = np.interp(t, augmented.t, augmented.tip[:, 0])
    label = f"augmented ({', '.join(report['effects']) or 'no effect'})"
    fig = plt.figure(figsize=(9, 6))
    whole = fig.add_subplot(2, 2, (1, 2))
    zoom = fig.add_subplot(2, 2, 3)
    resid = fig.add_subplot(2, 2, 4)
    for ax in (whole, zoom):
        ax.plot(t, 1e3 * x, "o", ms=2.5, color="0.2", zorder=3, label="measured")
        ax.plot(nominal.t, 1e3 * nominal.tip[:, 0], color="tab:blue", label="nominal")
        ax.plot(augmented.t, 1e3 * augmented.tip[:, 0], "--", color="tab:red", label=label)
        ax.set_ylabel("tip x (mm)")
    whole.legend(loc="lower right", fontsize=8)
    fitted = ", ".join(f"{k} = {v:.4g}" for k, v in report["parameters"].items())
    whole.set_title(f"{report['verdict']} (fitted {fitted})", fontsize=9)
    zoom.set_xlim(4.95, 5.45)
    zoom.set_ylim(-140, 90)
    zoom.set_title("cables 2 and 3 pull at 5 s", fontsize=9)
    zoom.set_xlabel("t (s)")
    resid.plot(t, 1e3 * (x - nom), ".", ms=2, color="tab:blue", label="measured - nominal")
    resid.plot(t, 1e3 * (x - aug), ".", ms=2, color="tab:red", label="measured - augmented")
    resid.set_xlabel("t (s)")
    resid.set_ylabel("residual x (mm)")
    resid.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(a.out, dpi=110)
    print("wrote", a.out)
    return report


if __name__ == "__main__":
    main()
