"""Shared by the package's tests: the gpmpc CLI (the independent reference of the bindings),
random models as gpmpc.gp/1 text, and the paths ctest passes in the environment."""

import json
import os
import subprocess

import numpy as np
import pytest

from gpmpc import _import_sklearn


def cli_path():
    path = os.environ.get("GPMPC_CLI")
    if not path:
        pytest.skip("GPMPC_CLI (the gpmpc command) is not set: run through ctest")
    return path


def run_cli(*args):
    """The JSON the gpmpc CLI prints for `args` (it must succeed)."""
    out = subprocess.run([cli_path(), *map(str, args)], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


def numbers(values):
    """Comma-separated round-trip text of doubles, as the CLI takes them."""
    return ",".join(repr(float(v)) for v in np.ravel(values))


def random_model_json(rng, input_dim, sizes, scaled=True):
    """gpmpc.gp/1 text of a random model: one output per entry of `sizes` (its dictionary size),
    hyperparameters and scalings drawn from `rng`, inputs in [-2, 2]^D."""
    outputs = []
    for i, n in enumerate(sizes):
        outputs.append({
            "name": f"output {i}",
            "signal_std": rng.uniform(0.5, 2.0),
            "lengthscales": rng.uniform(0.5, 2.0, input_dim),
            "noise_std": rng.uniform(0.05, 0.3),
            "prior_mean": rng.normal() if scaled else 0.0,
            "output_scale": rng.uniform(0.5, 3.0) if scaled else 1.0,
            "inputs": rng.uniform(-2, 2, (n, input_dim)),
            "targets": rng.normal(size=n),
        })
    return _import_sklearn.model_json(outputs, input_dim, "random test model")


def random_psd(rng, dim, scale):
    """A random symmetric PSD matrix of that size (rank-deficient one time in three)."""
    rank = dim if rng.uniform() < 2 / 3 else max(1, dim - 1)
    a = rng.normal(size=(dim, rank)) * scale
    return a @ a.T
