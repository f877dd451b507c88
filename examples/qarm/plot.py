#!/usr/bin/env python3
"""Plots of the QArm example (the paper's Fig. 3, 4 and 5) from the CSV files that `qarm`
writes into its output folder: end-effector paths against the reference in 3-D, the
scheduling difference of each LPV iteration (log scale), and the predictions at k = 0 with
95.45 % bands (with --joint-limits, the position limits dotted in each joint's colour).
Usage: plot.py OUTPUT_FOLDER"""
import json
import math
import os
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "common"))
from plot_common import read  # noqa: E402


def end_effector_paths(out, names):
    fig = plt.figure(figsize=(5 * len(names), 5))
    for i, name in enumerate(names):
        d = read(os.path.join(out, name + "_end_effector.csv"))
        ax = fig.add_subplot(1, len(names), i + 1, projection="3d")
        ax.plot(d["rx"], d["ry"], d["rz"], "k--", label="reference")
        ax.plot(d["x"], d["y"], d["z"], "b-", label=name)
        ax.plot([d["x"][0]], [d["y"][0]], [d["z"][0]], "bo")
        ax.set_xlabel("x (m)"); ax.set_ylabel("y (m)"); ax.set_zlabel("z (m)")
        ax.set_title(name)
        ax.legend()
    fig.tight_layout()
    fig.savefig(os.path.join(out, "fig3_end_effector.png"), dpi=120)


def scheduling(out, name, steps=30):
    path = os.path.join(out, name + "_scheduling.csv")
    if not os.path.exists(path):
        return
    d = read(path)
    fig, ax = plt.subplots(figsize=(12, 4))
    x, pos = 0, []
    for k, diff, acc in zip(d["k"], d["difference"], d["accelerated"]):
        if k >= steps:
            break
        pos.append((x, max(diff, 1e-16), acc))
        x += 1
    ax.bar([p[0] for p in pos], [p[1] for p in pos],
           color=["tab:blue" if p[2] else "tab:orange" for p in pos])
    ax.axhline(1e-3, color="r", label="εp")
    ax.set_yscale("log")
    ax.set_xlabel("LPV iteration (first %d control steps); blue: scheduled on the QP's prediction" % steps)
    ax.set_ylabel("scheduling difference (29)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(os.path.join(out, "fig4_scheduling_%s.png" % name), dpi=120)


# The arm's position limits in degrees (qarm_model.cpp, joint_limits()).
JOINT_LIMITS_DEG = [(-170, 170), (-85, 85), (-95, 75), (-160, 160)]


def joint_limits_constrained(out):
    try:
        with open(os.path.join(out, "summary.json")) as f:
            return json.load(f)["figures"].get("joint_limits") == 1
    except (OSError, ValueError, KeyError):
        return False


def predictions(out, names):
    names = [n for n in names if os.path.exists(os.path.join(out, n + "_prediction.csv"))]
    if not names:
        return
    limits = joint_limits_constrained(out)
    fig, axes = plt.subplots(2, len(names), figsize=(6 * len(names), 7), squeeze=False)
    for c, name in enumerate(names):
        d = read(os.path.join(out, name + "_prediction.csv"))
        i = d["i"]
        for j in range(1, 5):
            m, s = d["x%d" % j], d["x%d_std" % j]
            line, = axes[0][c].plot(i, m, label="q%d" % j)
            if limits and j <= 3:  # the wrist's ±160° would flatten the other joints' scale
                for bound in JOINT_LIMITS_DEG[j - 1]:
                    axes[0][c].axhline(math.radians(bound), color=line.get_color(), ls=":")
            axes[0][c].fill_between(i, [a - 2 * b for a, b in zip(m, s)],
                                    [a + 2 * b for a, b in zip(m, s)], alpha=0.3)
            m, s = d["u%d" % j], d["u%d_std" % j]
            axes[1][c].step(i, m, where="post", label="u%d" % j)
            axes[1][c].fill_between(i, [a - 2 * b for a, b in zip(m, s)],
                                    [a + 2 * b for a, b in zip(m, s)], alpha=0.3, step="post")
        axes[1][c].axhline(10, color="k", ls="--"); axes[1][c].axhline(-10, color="k", ls="--")
        axes[0][c].set_title("%s: prediction at k = 0 (±2σ)" % name)
        axes[0][c].set_ylabel("joint angle (rad)"); axes[1][c].set_ylabel("input (rad/s²)")
        axes[1][c].set_xlabel("stage i")
        axes[0][c].legend(); axes[1][c].legend()
    fig.tight_layout()
    fig.savefig(os.path.join(out, "fig5_predictions.png"), dpi=120)


def main():
    out = sys.argv[1] if len(sys.argv) > 1 else "qarm-results"
    names = [n for n in ["LTI-Oracle", "LTI", "NL-Taylor", "LPV-EM", "LPV-EM-acc", "LPV-EM-RTI"]
             if os.path.exists(os.path.join(out, n + "_end_effector.csv"))]
    end_effector_paths(out, [n for n in names if n in ("NL-Taylor", "LPV-EM", "LTI")] or names)
    for n in ("LPV-EM", "LPV-EM-acc"):
        scheduling(out, n)
    predictions(out, [n for n in names
                      if n in ("NL-Taylor", "LPV-EM", "LPV-EM-acc", "LPV-EM-RTI")])


if __name__ == "__main__":
    main()
