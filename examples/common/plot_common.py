"""What the examples' plotting scripts share: reading the CSV files the programs write, the
95 % quantile of their bands, and saving a plot into the results folder (and, on request, a
small copy for the documentation).

A script next to its example imports it with
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "common"))
    import plot_common
"""
import csv
import os
import sys

Z95 = 1.959963984540054  # two-sided 95 % quantile of the standard normal


def read(path):
    """The columns of a CSV file with a header row: {column name: [float, ...]}; {} if the file
    has no data rows."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return {key: [float(r[key]) for r in rows] for key in rows[0]} if rows else {}


class Plots:
    """Where one example's plots go: RESULTS_DIR/<name>.png (150 dpi) and, with an IMG_DIR,
    a small copy IMG_DIR/<example>-<name>.png (60 dpi) such as docs/img/ holds."""

    def __init__(self, example, results_dir, img_dir=None):
        self.example = example
        self.results_dir = results_dir
        self.img_dir = img_dir

    @classmethod
    def from_command_line(cls, example, usage):
        """From the arguments `RESULTS_DIR [IMG_DIR]`; exits with `usage` on any others."""
        if len(sys.argv) not in (2, 3):
            sys.exit(usage)
        return cls(example, sys.argv[1], sys.argv[2] if len(sys.argv) == 3 else None)

    def save(self, fig, name):
        """Writes `fig` as the plot `name` (and its small copy)."""
        fig.savefig(os.path.join(self.results_dir, name + ".png"), dpi=150)
        if self.img_dir:
            fig.savefig(os.path.join(self.img_dir, "%s-%s.png" % (self.example, name)), dpi=60)
