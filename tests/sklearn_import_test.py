#!/usr/bin/python3
"""scripts/import_sklearn.py against scikit-learn itself (a ctest test, tests/CMakeLists.txt).

Fits GaussianProcessRegressors on random data (fixed seeds), converts them, evaluates the
converted model with the gpmpc CLI and checks, at random points, that
  mean                      = scikit-learn's predict(X, return_std=True) mean,
  variance (without noise)  = std² − output_scale² · WhiteKernel noise_level,
to 1e-9 relative; and that an unsupported kernel is refused with exit status 2 and its name.

Usage: sklearn_import_test.py --cli BUILD/gpmpc --importer scripts/import_sklearn.py --workdir DIR
Exit status 77 (ctest SKIP_RETURN_CODE) if scikit-learn is not installed.
"""

import argparse
import json
import math
import os
import pickle
import subprocess
import sys
import warnings

SKIP = 77
TOLERANCE = 1e-9

try:
    import numpy as np
    from sklearn.exceptions import ConvergenceWarning
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel, Matern, WhiteKernel
except ImportError as e:
    print(f"skipped: scikit-learn is not available to {sys.executable} ({e})")
    sys.exit(SKIP)


def predict(cli, model_path, points):
    """Posterior means and latent variances (points × outputs) of a gpmpc model at `points`.

    One `gpmpc predict --at` call per point; the only place that runs the CLI for predictions.
    """
    means, variances = [], []
    for p in points:
        at = ",".join(repr(float(v)) for v in p)
        out = subprocess.run([cli, "predict", "--model", model_path, "--at", at],
                             capture_output=True, text=True, check=True)
        result = json.loads(out.stdout)
        means.append(result["mean"])
        variances.append(result["variance"])
    return np.array(means), np.array(variances)


def sklearn_reference(gpr, points):
    """scikit-learn's mean and its predictive variance less the WhiteKernel noise (points ×
    outputs), scaled back to the units of y as sklearn scales its variance."""
    mean, std = gpr.predict(points, return_std=True)
    mean = mean.reshape(len(points), -1)
    var = (std ** 2).reshape(len(points), -1)
    kernel = gpr.kernel_
    noise_level = 0.0
    for part in (getattr(kernel, "k1", None), getattr(kernel, "k2", None)):
        if isinstance(part, WhiteKernel):
            noise_level = part.noise_level
    scale = np.broadcast_to(np.asarray(gpr._y_train_std, dtype=float).reshape(-1),
                            (mean.shape[1],))
    return mean, var - scale ** 2 * noise_level


def run_importer(importer, pickle_path, json_path):
    return subprocess.run([sys.executable, importer, pickle_path, "-o", json_path],
                          capture_output=True, text=True)


def relative_error(a, b):
    return abs(a - b) / max(abs(a), abs(b), sys.float_info.min)


def smooth_data(rng, n, dim, offset, scale, columns=None):
    x = rng.uniform(-2.0, 2.0, size=(n, dim))
    freq = rng.normal(size=(dim, 3))
    f = np.sin(x @ freq).sum(axis=1)
    k = 1 if columns is None else columns
    y = np.stack([offset + scale * (np.roll(f, c) if c else f) + 0.1 * scale *
                  rng.normal(size=n) for c in range(k)], axis=1)
    return x, (y[:, 0] if columns is None else y)


def fit(kernel, x, y, normalize_y, alpha=1e-10):
    gpr = GaussianProcessRegressor(kernel=kernel, alpha=alpha, normalize_y=normalize_y,
                                   n_restarts_optimizer=0, random_state=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)  # a bound reached is fine here
        return gpr.fit(x, y)


def cases():
    """(name, regressor or list of regressors) on random data with fixed seeds."""
    rng = np.random.default_rng(20240611)
    out = []
    x, y = smooth_data(rng, 30, 2, 0.0, 1.0)
    out.append(("isotropic", fit(ConstantKernel(1.0) * RBF(1.0) + WhiteKernel(0.1), x, y, False)))
    x, y = smooth_data(rng, 40, 3, 5.0, 3.0)
    out.append(("ard_normalize_y",
                fit(ConstantKernel(1.0) * RBF([1.0, 1.0, 1.0]) + WhiteKernel(0.1), x, y, True)))
    x, y = smooth_data(rng, 35, 3, -2.0, 0.5)
    out.append(("ard_alpha_normalize_y",
                fit(ConstantKernel(1.0) * RBF([1.0, 2.0, 0.5]) + WhiteKernel(0.05), x, y, True,
                    alpha=0.05)))
    x, y = smooth_data(rng, 25, 2, 1.0, 2.0)
    out.append(("isotropic_alpha_operands_swapped",
                fit(WhiteKernel(0.1) + RBF(1.0) * ConstantKernel(2.0), x, y, False, alpha=0.02)))
    x, y = smooth_data(rng, 30, 2, 3.0, 4.0, columns=2)
    out.append(("two_target_columns_normalize_y",
                fit(ConstantKernel(1.0) * RBF([1.0, 1.0]) + WhiteKernel(0.1), x, y, True)))
    x1, y1 = smooth_data(rng, 30, 3, 0.0, 1.0)
    x2, y2 = smooth_data(rng, 20, 3, 10.0, 0.2)
    out.append(("list_of_two", [
        fit(ConstantKernel(1.0) * RBF(1.0) + WhiteKernel(0.1), x1, y1, False),
        fit(ConstantKernel(1.0) * RBF([1.0, 1.0, 1.0]) + WhiteKernel(0.1), x2, y2, True,
            alpha=0.01),
    ]))
    return out


def check_case(name, regressors, args, rng):
    """Returns the number of mismatches (0 = the converted model is sklearn's posterior)."""
    pkl = os.path.join(args.workdir, name + ".pkl")
    model = os.path.join(args.workdir, name + ".json")
    with open(pkl, "wb") as f:
        pickle.dump(regressors, f)
    result = run_importer(args.importer, pkl, model)
    if result.returncode != 0:
        print(f"FAIL {name}: importer exited {result.returncode}: {result.stderr.strip()}")
        return 1
    regs = regressors if isinstance(regressors, list) else [regressors]
    dim = regs[0].X_train_.shape[1]
    points = rng.uniform(-2.5, 2.5, size=(8, dim))
    got_mean, got_var = predict(args.cli, model, points)
    refs = [sklearn_reference(g, points) for g in regs]
    want_mean = np.hstack([r[0] for r in refs])
    want_var = np.hstack([r[1] for r in refs])
    if got_mean.shape != want_mean.shape:
        print(f"FAIL {name}: {got_mean.shape[1]} outputs, expected {want_mean.shape[1]}")
        return 1
    bad, worst = 0, 0.0
    for what, got, want in (("mean", got_mean, want_mean), ("variance", got_var, want_var)):
        for (p, o), g in np.ndenumerate(got):
            err = relative_error(g, want[p, o])
            worst = max(worst, err)
            if err > TOLERANCE:
                bad += 1
                print(f"FAIL {name}: {what} of output {o} at {points[p].tolist()}: gpmpc {g!r}, "
                      f"scikit-learn {want[p, o]!r} (relative error {err:.3g})")
    print(f"{'ok  ' if bad == 0 else 'FAIL'} {name}: {got.shape[1]} output(s), {len(points)} "
          f"points, largest relative error {worst:.3g}")
    return bad


def check_refused_kernel(args):
    """An unsupported kernel: exit status 2, and the message names it."""
    rng = np.random.default_rng(7)
    x, y = smooth_data(rng, 20, 2, 0.0, 1.0)
    gpr = fit(ConstantKernel(1.0) * Matern(1.0, nu=1.5) + WhiteKernel(0.1), x, y, False)
    pkl = os.path.join(args.workdir, "matern.pkl")
    with open(pkl, "wb") as f:
        pickle.dump(gpr, f)
    out_path = os.path.join(args.workdir, "matern.json")
    if os.path.exists(out_path):
        os.remove(out_path)
    result = run_importer(args.importer, pkl, out_path)
    ok = (result.returncode == 2 and "Matern" in result.stderr and result.stdout == "" and
          not os.path.exists(out_path))
    print(f"{'ok  ' if ok else 'FAIL'} refused Matern kernel: exit {result.returncode}, "
          f"message {result.stderr.strip()!r}")
    return 0 if ok else 1


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--cli", required=True)
    parser.add_argument("--importer", required=True)
    parser.add_argument("--workdir", required=True)
    args = parser.parse_args()
    os.makedirs(args.workdir, exist_ok=True)
    rng = np.random.default_rng(99)
    failures = sum(check_case(name, regs, args, rng) for name, regs in cases())
    failures += check_refused_kernel(args)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
