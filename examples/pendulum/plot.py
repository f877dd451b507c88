#!/usr/bin/env python3
"""Plots of the pendulum example.

usage: plot.py RESULTS_DIR [IMG_DIR]

With IMG_DIR, small copies of the plots go there as pendulum-<plot>.png (docs/img/ of the
repository holds the README's).

Reads friction.csv, training.csv and <controller>.csv (written by the `pendulum` program) from
RESULTS_DIR and writes there:
  friction.png   the residual the GP learns (−τf), its mean with a 95 % band, the training data
  tracking.png   angle, velocity (with the speed limit) and torque of every controller
"""
import csv
import glob
import os
import sys

import matplotlib

matplotlib.use("Agg")  # no display needed
import matplotlib.pyplot as plt  # noqa: E402

Z95 = 1.959963984540054  # two-sided 95 % quantile of the standard normal
IMG_DIR = None  # where small copies of the plots go, if anywhere


def save(fig, d, name):
    fig.savefig(os.path.join(d, name + ".png"), dpi=150)
    if IMG_DIR:
        fig.savefig(os.path.join(IMG_DIR, "%s-%s.png" % ("pendulum", name)), dpi=60)
NOT_RUNS = {"friction", "training", "log"}


def read(path):
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return {key: [float(r[key]) for r in rows] for key in rows[0]} if rows else {}


def friction_plot(d):
    grid, data = read(os.path.join(d, "friction.csv")), read(os.path.join(d, "training.csv"))
    w, mean = grid["omega"], grid["gp_mean"]
    fig, ax = plt.subplots(figsize=(6.4, 4))
    ax.plot(data["omega"], data["z"], ".", color="0.6", ms=3, label="residual targets z(k)")
    lo = [m - Z95 * s for m, s in zip(mean, grid["gp_std"])]
    hi = [m + Z95 * s for m, s in zip(mean, grid["gp_std"])]
    ax.fill_between(w, lo, hi, color="tab:blue", alpha=0.25, label="GP 95 % band (latent)")
    ax.plot(w, mean, color="tab:blue", label="GP mean")
    ax.plot(w, grid["true_residual"], "k", lw=1.2, label=r"truth $-\tau_f(\omega)$")
    ax.set_xlabel(r"velocity $\omega$ [rad/s]")
    ax.set_ylabel("friction acceleration [rad/s²]")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    save(fig, d, "friction")


def tracking_plot(d):
    runs = {}
    for path in sorted(glob.glob(os.path.join(d, "*.csv"))):
        name = os.path.splitext(os.path.basename(path))[0]
        if name not in NOT_RUNS:
            runs[name] = read(path)
    if not runs:
        return
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    first = next(iter(runs.values()))
    axes[0].plot(first["t"], first["r1"], "r--", lw=1.5, label="reference")
    for limit in (-2.5, 2.5):
        axes[1].axhline(limit, color="r", ls=":", lw=1)
    for name, log in runs.items():
        axes[0].plot(log["t"], log["x1"], lw=1, label=name)
        axes[1].plot(log["t"], log["x2"], lw=1, label=name)
        axes[2].step(log["t"], log["u1"], where="post", lw=1, label=name)
    for ax, label in zip(axes, [r"angle $\theta$ [rad]", r"velocity $\omega$ [rad/s]",
                                "torque $u$ [N m]"]):
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8)
    axes[2].set_xlabel("time [s]")
    fig.tight_layout()
    save(fig, d, "tracking")


def main():
    global IMG_DIR
    if len(sys.argv) not in (2, 3):
        sys.exit(__doc__)
    IMG_DIR = sys.argv[2] if len(sys.argv) == 3 else None
    friction_plot(sys.argv[1])
    tracking_plot(sys.argv[1])


if __name__ == "__main__":
    main()
