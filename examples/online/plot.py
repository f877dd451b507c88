#!/usr/bin/env python3
"""Plots of the online-learning example.

usage: plot.py RESULTS_DIR [IMG_DIR]

With IMG_DIR, small copies of the plots go there as online-<plot>.png (docs/img/ of the
repository holds those of the documentation).

Reads summary.json, <controller>.csv, learning.csv, friction_snapshots.csv,
dictionary_snapshots.csv, friction_offline.csv and start_samples.csv (written by the `online`
program) from RESULTS_DIR and writes there:
  error.png      the tracking error max(|r1 - x1|, |r2 - x2|) over time of both controllers
                 with the period boundaries, its first second, its root mean square per
                 period, and the online GP's dictionary size
  friction.png   the online GP's friction (mean and 95 % band) against the true friction at a
                 few instants of the run, its dictionary points, and the offline GP's mean
"""
import json
import os
import sys

import matplotlib

matplotlib.use("Agg")  # no display needed
import matplotlib.pyplot as plt  # noqa: E402

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "common"))
from plot_common import Z95, Plots, read  # noqa: E402


def tracking_error(log):
    return [max(abs(r1 - x1), abs(r2 - x2))
            for r1, x1, r2, x2 in zip(log["r1"], log["x1"], log["r2"], log["x2"])]


def error_plot(plots, runs, summary, learning, zoom_s=1.0):
    period_s = summary["figures"]["steps_per_period"] * summary["figures"]["sampling_period_s"]
    periods = int(summary["figures"]["periods"])
    fig = plt.figure(figsize=(8, 6.5), layout="constrained")
    grid = fig.add_gridspec(3, 2, height_ratios=[3, 2, 1.2], width_ratios=[3, 2])
    ax = fig.add_subplot(grid[0, :])
    ax_zoom = fig.add_subplot(grid[1:, 1])
    ax_rms = fig.add_subplot(grid[1, 0])
    ax_dict = fig.add_subplot(grid[2, 0], sharex=ax_rms)
    for name, log in runs.items():
        e = tracking_error(log)
        ax.plot(log["t"], e, lw=0.8, label=name)
        ax_zoom.plot([t for t in log["t"] if t <= zoom_s], e[:sum(t <= zoom_s for t in log["t"])],
                     ".-", lw=0.8, ms=3, label=name)
        # The root mean square of the error per period.
        n = len(e) // periods
        rms = [(sum(x * x for x in e[p * n:(p + 1) * n]) / n) ** 0.5 for p in range(periods)]
        ax_rms.plot([p + 0.5 for p in range(periods)], rms, "o-", label=name)
    for p in range(1, periods):
        ax.axvline(p * period_s, color="0.5", ls=":", lw=1)
    ax.set_yscale("log")
    ax.set_ylabel(r"$\|r - x\|_\infty$")
    ax.set_xlabel("time [s] (dotted: period boundaries)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title("tracking error", fontsize=9)
    ax_zoom.set_title("the first %.1f s" % zoom_s, fontsize=9)
    ax_zoom.set_xlabel("time [s]")
    ax_zoom.grid(alpha=0.3)
    ax_rms.set_ylabel("rms error\nper period")
    ax_rms.set_yscale("log")
    ax_rms.grid(alpha=0.3, which="both")
    ax_rms.tick_params(labelbottom=False)
    ax_dict.step([k / n for k in learning["k"]], learning["dictionary_size"], where="post",
                 color="tab:orange")
    ax_dict.set_ylabel("online GP\npoints")
    ax_dict.set_xlabel("periods of the reference")
    ax_dict.set_xticks(range(0, periods + 1))
    ax_dict.grid(alpha=0.3)
    plots.save(fig, "error")


def split_by_step(table):
    """{step: {column: [...]}} from a long table with a `step` column."""
    out = {}
    for i, step in enumerate(table["step"]):
        rows = out.setdefault(int(step), {k: [] for k in table})
        for k in table:
            rows[k].append(table[k][i])
    return out


def friction_plot(plots, ts):
    d = plots.results_dir
    grids = split_by_step(read(os.path.join(d, "friction_snapshots.csv")))
    dicts = split_by_step(read(os.path.join(d, "dictionary_snapshots.csv")))
    offline = read(os.path.join(d, "friction_offline.csv"))
    start = read(os.path.join(d, "start_samples.csv"))
    steps = sorted(grids)
    cols = 2 if len(steps) > 1 else 1
    rows = (len(steps) + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(4.6 * cols, 3.4 * rows), sharex=True,
                             sharey=True, squeeze=False)
    for ax, step in zip(axes.flat, steps):
        g = grids[step]
        v, mean = g["velocity"], g["gp_mean"]
        lo = [m - Z95 * s for m, s in zip(mean, g["gp_std"])]
        hi = [m + Z95 * s for m, s in zip(mean, g["gp_std"])]
        ax.fill_between(v, lo, hi, color="tab:blue", alpha=0.25, label="online GP 95 % band")
        ax.plot(v, mean, color="tab:blue", label="online GP mean")
        ax.plot(v, g["friction"], "k", lw=1.5, label="true friction $g_d$")
        ax.plot(offline["velocity"], offline["gp_mean"], color="tab:green", ls="--", lw=1,
                label="offline GP mean (30 samples)")
        if step in dicts:
            ax.plot(dicts[step]["velocity"], dicts[step]["target"], ".", color="tab:orange",
                    ms=5, label="dictionary")
        if step == 0 and start:
            ax.plot(start["velocity"], start["target"], "o", mfc="none", color="k", ms=7,
                    label="start samples")
        n = len(dicts.get(step, {}).get("velocity", []))
        ax.set_title("step %d (t = %.2f s): %d points" % (step, step * ts, n), fontsize=9)
        ax.set_ylim(-5, 5)
        ax.grid(alpha=0.3)
    for ax in axes.flat[len(steps):]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel("velocity $x_2$")
    for ax in axes[:, 0]:
        ax.set_ylabel("friction")
    axes.flat[0].legend(loc="upper right", fontsize=7)
    fig.tight_layout()
    plots.save(fig, "friction")


def main():
    plots = Plots.from_command_line("online", __doc__)
    d = plots.results_dir
    with open(os.path.join(d, "summary.json")) as f:
        summary = json.load(f)
    runs = {c["name"]: read(os.path.join(d, c["name"] + ".csv")) for c in summary["controllers"]}
    learning = read(os.path.join(d, "learning.csv"))
    error_plot(plots, runs, summary, learning)
    friction_plot(plots, summary["figures"]["sampling_period_s"])


if __name__ == "__main__":
    main()
