#!/usr/bin/env python3
"""Plots of the Van der Pol example, like the paper's Fig. 6-8.

usage: plot.py RESULTS_DIR [IMG_DIR]

With IMG_DIR, small copies of the plots go there as vanderpol-<plot>.png (docs/img/ of the
repository holds the README's).

Reads friction.csv, training.csv and <controller>.csv (written by the `vanderpol` program)
from RESULTS_DIR and writes there:
  friction.png     the true friction, the GP mean with its 95 % band, the training samples (Fig. 6)
  tracking.png     position, velocity and input of every controller vs the reference (Fig. 7)
  phase.png        the phase plot of the controlled oscillator and of the free one (Fig. 8)
"""
import json
import os
import sys

import matplotlib

matplotlib.use("Agg")  # no display needed
import matplotlib.pyplot as plt  # noqa: E402

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "common"))
from plot_common import Z95, Plots, read  # noqa: E402


def friction_plot(plots):
    d = plots.results_dir
    grid, samples = read(os.path.join(d, "friction.csv")), read(os.path.join(d, "training.csv"))
    v, mean = grid["velocity"], grid["gp_mean"]
    fig, ax = plt.subplots(figsize=(6.4, 4))
    lo = [m - Z95 * s for m, s in zip(mean, grid["gp_std"])]
    hi = [m + Z95 * s for m, s in zip(mean, grid["gp_std"])]
    ax.fill_between(v, lo, hi, color="tab:blue", alpha=0.25, label="GP 95 % band (latent)")
    ax.plot(v, mean, color="tab:blue", label="GP mean")
    ax.plot(v, grid["friction"], "k", lw=1.5, label="true friction $g_d(x_2)$")
    ax.plot(samples["velocity"], samples["target"], "k.", ms=8, label="training samples")
    ax.set_xlabel("velocity $x_2$")
    ax.set_ylabel("friction")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    plots.save(fig, "friction")


def tracking_plot(plots, runs):
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    first = next(iter(runs.values()))
    axes[0].plot(first["t"], first["r1"], "r--", lw=1.5, label="reference")
    axes[1].plot(first["t"], first["r2"], "r--", lw=1.5, label="reference")
    for name, log in runs.items():
        axes[0].plot(log["t"], log["x1"], lw=1, label=name)
        axes[1].plot(log["t"], log["x2"], lw=1, label=name)
        axes[2].step(log["t"], log["u1"], where="post", lw=1, label=name)
    for ax, label in zip(axes, ["position $x_1$", "velocity $x_2$", "input $u$"]):
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8, ncol=3)
    axes[2].set_xlabel("time [s]")
    fig.tight_layout()
    plots.save(fig, "tracking")


def limit_cycle(with_friction, friction):
    """The free oscillator (u = 0) from (0.5, 0) by RK4, 30 s; the last 10 s are the cycle."""
    def f(x):
        g = friction(x[1]) if with_friction else 0.0
        return (x[1], (1 - x[0] ** 2) * x[1] - x[0] + g)
    x, h, path = (0.5, 0.0), 0.005, []
    for k in range(6000):
        k1 = f(x)
        k2 = f((x[0] + h / 2 * k1[0], x[1] + h / 2 * k1[1]))
        k3 = f((x[0] + h / 2 * k2[0], x[1] + h / 2 * k2[1]))
        k4 = f((x[0] + h * k3[0], x[1] + h * k3[1]))
        x = (x[0] + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]),
             x[1] + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]))
        if k >= 4000:
            path.append(x)
    return [p[0] for p in path], [p[1] for p in path]


def phase_plot(plots, runs):
    grid = read(os.path.join(plots.results_dir, "friction.csv"))
    # The true friction, interpolated from the grid the program wrote (same formula as C++).
    v_grid, g_grid = grid["velocity"], grid["friction"]

    def friction(v):
        if v <= v_grid[0] or v >= v_grid[-1]:
            i = 0 if v <= v_grid[0] else len(v_grid) - 2
        else:
            i = min(int((v - v_grid[0]) / (v_grid[1] - v_grid[0])), len(v_grid) - 2)
        a = (v - v_grid[i]) / (v_grid[i + 1] - v_grid[i])
        return (1 - a) * g_grid[i] + a * g_grid[i + 1]

    fig, ax = plt.subplots(figsize=(6, 5))
    x1, x2 = limit_cycle(False, friction)
    ax.plot(x1, x2, color="tab:blue", lw=1, label="free, no friction: the limit cycle")
    x1, x2 = limit_cycle(True, friction)
    ax.plot(x1, x2, color="tab:red", lw=1, label="free, with friction (from (0.5, 0))")
    first = next(iter(runs.values()))
    ax.plot(first["r1"], first["r2"], "k--", lw=1, label="reference")
    for name, log in runs.items():
        ax.plot(log["x1"], log["x2"], ":", lw=1.5, label=name)
    ax.set_xlabel("position $x_1$")
    ax.set_ylabel("velocity $x_2$")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    plots.save(fig, "phase")


def main():
    plots = Plots.from_command_line("vanderpol", __doc__)
    d = plots.results_dir
    # The controllers of the last run (older CSVs in the folder are not plotted).
    with open(os.path.join(d, "summary.json")) as f:
        names = [c["name"] for c in json.load(f)["controllers"]]
    runs = {n: read(os.path.join(d, n + ".csv")) for n in names}
    friction_plot(plots)
    if runs:
        tracking_plot(plots, runs)
        phase_plot(plots, runs)


if __name__ == "__main__":
    main()
