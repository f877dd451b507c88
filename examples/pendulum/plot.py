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
import glob
import os
import sys

import matplotlib

matplotlib.use("Agg")  # no display needed
import matplotlib.pyplot as plt  # noqa: E402

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "common"))
from plot_common import Z95, Plots, read  # noqa: E402

NOT_RUNS = {"friction", "training", "log"}


def friction_plot(plots):
    d = plots.results_dir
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
    plots.save(fig, "friction")


def tracking_plot(plots):
    d = plots.results_dir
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
    plots.save(fig, "tracking")


def main():
    plots = Plots.from_command_line("pendulum", __doc__)
    friction_plot(plots)
    tracking_plot(plots)


if __name__ == "__main__":
    main()
