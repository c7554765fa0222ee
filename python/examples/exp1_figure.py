"""Experiment 1's figure (README: docs/figures/fig5_exp1.png) from Python.

Runs experiment 1 on the simulator through the generated controller
(``tfa.exp1()``: circle R_eff = 6.5 cm, v_d = 4 cm/s, scenario 1 vs 2, d1
rejected from t = 5 s) and plots the normal force error of each scenario
over its following phase, with scenario 1's exact steady state and eq. 33.

Usage: python python/examples/exp1_figure.py [OUT.png]   (default exp1.png)
"""

import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import tfa  # noqa: E402

REJECT_AT = 5.0


def main(out="exp1.png"):
    e = tfa.exp1()
    p = e["paper_point"]
    fig, axes = plt.subplots(2, 1, figsize=(12, 8))
    fig.suptitle(f"Experiment 1: circle, v_d = {p['v_d'] * 100:.0f} cm/s")
    panels = [
        (axes[0], e["s1"], "Scenario 1 ({tf} fixed to {tcp})"),
        (axes[1], e["s2"], "Scenario 2 ({tf} free about z_tcp)"),
    ]
    for ax, run, title in panels:
        log = run["log"]
        follow = log["phase"] == 3
        ax.plot(log["t"][follow], log["force_error"][follow], color="#1060c0", lw=2,
                label="simulated")
        ax.axvline(REJECT_AT, color="0.3", ls="--")
        ax.annotate("d1 rejection on", (REJECT_AT, 1), xycoords=("data", "axes fraction"),
                    xytext=(4, -12), textcoords="offset points", color="0.4")
        ax.set_title(title)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("force error f_d - f_x [N]")
        ax.grid(True, color="0.9")
    axes[0].axhline(p["exact"], color="#d02020", ls="--", lw=2,
                    label=f"exact steady state {p['exact']:.2f} N (ideal robot {p['ideal']:.2f} N)")
    axes[0].axhline(p["eq33"], color="#109040", ls="--", lw=2, label=f"eq. 33 {p['eq33']:.2f} N")
    for ax, _, _ in panels:
        ax.legend(loc="upper right")
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    s1 = e["s1"]
    print(f"wrote {out}: scenario 1 steady error {s1['before']['mean']:.2f} N "
          f"(exact {p['exact']:.2f} N, eq. 33 {p['eq33']:.2f} N), "
          f"{s1['after']['mean']:.2f} N with d1; {s1['stop']}")


if __name__ == "__main__":
    main(*sys.argv[1:2])
