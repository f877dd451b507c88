#!/usr/bin/python3
"""Convert a fitted scikit-learn GaussianProcessRegressor into a gpmpc.gp/1 model file.

Usage: scripts/import_sklearn.py MODEL.pkl -o MODEL.json

MODEL.pkl holds one fitted sklearn.gaussian_process.GaussianProcessRegressor, or a Python list
of them (one model output per regressor and per target column, in order; all on the same
inputs). Each kernel must be ConstantKernel * RBF (an isotropic length scale or one per input),
optionally + WhiteKernel, in either operand order. The mapping (docs/model-format.md):

    signal_std   = sqrt(constant_value)
    lengthscales = length_scale (repeated D times if isotropic)
    noise_std    = sqrt(alpha + noise_level)      (both sit on the Gram diagonal)
    prior_mean   = _y_train_mean, output_scale = _y_train_std   (normalize_y; else 0 and 1)
    inputs       = X_train_, targets = y_train_ (sklearn stores the normalised targets)

The dictionary is every training point. Unpickling runs code from the file: convert only
pickles you trust. Exit status: 0 success, 2 unusable input (an unsupported kernel, which the
message names; an unfitted regressor; a per-sample alpha; a file that cannot be read), 1 an
internal failure.

Needs python3-sklearn (scripts/install-deps.sh), i.e. the Debian interpreter /usr/bin/python3.
"""

import argparse
import json
import math
import pickle
import sys

EXIT_INPUT = 2
FORMAT = "gpmpc.gp/1"


class InputError(Exception):
    """The input cannot be converted; the message says why."""


def number(x):
    """A finite double as JSON, with the shortest digits that parse back to the same bits."""
    x = float(x)
    if not math.isfinite(x):
        raise InputError(f"value {x!r} is not finite")
    return json.dumps(x)


def kernel_parts(kernel):
    """(ConstantKernel or None, RBF, WhiteKernel or None) of [C *] RBF [+ WhiteKernel]."""
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel, Product, Sum, WhiteKernel

    def unsupported(part):
        expected = "ConstantKernel * RBF [+ WhiteKernel]"
        where = "" if part is kernel else f" in {kernel!r}"
        return InputError(
            f"unsupported kernel {type(part).__name__} ({part!r}){where}: expected {expected}")

    # Exact types, not isinstance: Matern derives from RBF.
    def is_a(part, *classes):
        return type(part) in classes

    white = None
    product = kernel
    if is_a(kernel, Sum):
        if is_a(kernel.k2, WhiteKernel):
            product, white = kernel.k1, kernel.k2
        elif is_a(kernel.k1, WhiteKernel):
            product, white = kernel.k2, kernel.k1
        else:
            raise unsupported(kernel.k2 if is_a(kernel.k1, Product, RBF) else kernel.k1)
    if is_a(product, RBF):
        return None, product, white
    if not is_a(product, Product):
        raise unsupported(product)
    for constant, rbf in ((product.k1, product.k2), (product.k2, product.k1)):
        if is_a(constant, ConstantKernel) and is_a(rbf, RBF):
            return constant, rbf, white
    bad = product.k2 if is_a(product.k1, ConstantKernel, RBF) else product.k1
    raise unsupported(bad)


def regressor_outputs(gpr, index, input_dim):
    """The gpmpc outputs (dicts) of one fitted regressor: one per column of its targets."""
    import numpy as np
    from sklearn.gaussian_process import GaussianProcessRegressor

    where = f"regressor {index}"
    if not isinstance(gpr, GaussianProcessRegressor):  # a subclass predicts the same way
        raise InputError(f"{where}: expected a GaussianProcessRegressor, got {type(gpr).__name__}")
    if not hasattr(gpr, "X_train_"):
        raise InputError(f"{where}: not fitted (no X_train_)")
    try:
        constant, rbf, white = kernel_parts(gpr.kernel_)
    except InputError as e:
        raise InputError(f"{where}: {e}") from None

    x = np.asarray(gpr.X_train_, dtype=float)
    if x.ndim != 2:
        raise InputError(f"{where}: X_train_ must be 2-D (samples x inputs), got {x.ndim}-D")
    n, dim = x.shape
    if input_dim is not None and dim != input_dim:
        raise InputError(f"{where}: {dim} inputs, but regressor 0 has {input_dim}")

    signal_variance = 1.0 if constant is None else float(constant.constant_value)
    if not signal_variance > 0:
        raise InputError(f"{where}: ConstantKernel constant_value must be > 0, got "
                         f"{signal_variance!r}")
    ell = np.atleast_1d(np.asarray(rbf.length_scale, dtype=float))
    if ell.size == 1:
        ell = np.full(dim, ell[0])
    if ell.size != dim:
        raise InputError(f"{where}: RBF has {ell.size} length scales for {dim} inputs")

    alpha = np.asarray(gpr.alpha, dtype=float)
    if alpha.ndim > 0 and alpha.size > 0 and np.any(alpha != alpha.flat[0]):
        raise InputError(f"{where}: alpha differs between samples (a per-sample noise), which "
                         "gpmpc.gp/1 cannot represent: one noise_std per output")
    alpha = float(alpha.flat[0]) if alpha.size else 0.0
    noise_level = 0.0 if white is None else float(white.noise_level)

    y = np.asarray(gpr.y_train_, dtype=float)
    columns = y.reshape(n, -1)
    k = columns.shape[1]
    means = np.broadcast_to(np.asarray(gpr._y_train_mean, dtype=float).reshape(-1), (k,))
    stds = np.broadcast_to(np.asarray(gpr._y_train_std, dtype=float).reshape(-1), (k,))

    outputs = []
    for c in range(k):
        name = f"regressor {index}" + (f" column {c}" if y.ndim == 2 else "")
        outputs.append({
            "name": name,
            "signal_std": math.sqrt(signal_variance),
            "lengthscales": [float(v) for v in ell],
            "noise_std": math.sqrt(alpha + noise_level),
            "prior_mean": float(means[c]),
            "output_scale": float(stds[c]),
            "inputs": x,
            "targets": columns[:, c],
        })
    return dim, outputs


def model_json(outputs, input_dim, description):
    """gpmpc.gp/1 text in the layout of gpmpc::to_json (one dictionary point per line)."""
    row = lambda values: "[" + ", ".join(number(v) for v in values) + "]"
    lines = ["{", f'  "format": {json.dumps(FORMAT)},',
             f'  "description": {json.dumps(description)},', f'  "input_dim": {input_dim},',
             '  "outputs": [']
    for i, o in enumerate(outputs):
        lines += ["    {", '      "kernel": "se_ard",', f'      "name": {json.dumps(o["name"])},',
                  f'      "signal_std": {number(o["signal_std"])},',
                  f'      "lengthscales": {row(o["lengthscales"])},',
                  f'      "noise_std": {number(o["noise_std"])},']
        # Written only where they differ from the defaults, as gpmpc::to_json does.
        m, s = o["prior_mean"], o["output_scale"]
        if m != 0 or math.copysign(1.0, m) < 0:
            lines.append(f'      "prior_mean": {number(m)},')
        if s != 1:
            lines.append(f'      "output_scale": {number(s)},')
        if len(o["inputs"]):
            lines.append('      "inputs": [')
            lines.append(",\n".join("        " + row(p) for p in o["inputs"]))
            lines.append("      ],")
        else:
            lines.append('      "inputs": [],')
        lines += [f'      "targets": {row(o["targets"])}', "    }" + ("," if i + 1 < len(outputs) else "")]
    lines += ["  ]", "}"]
    return "\n".join(lines) + "\n"


def convert(pickle_path):
    """The gpmpc.gp/1 text of the regressor(s) pickled in `pickle_path`."""
    try:
        import sklearn  # noqa: F401  (unpickling needs it; say so plainly if it is missing)
    except ImportError:
        raise InputError("scikit-learn is not installed for this interpreter ("
                         f"{sys.executable}): install python3-sklearn") from None
    try:
        with open(pickle_path, "rb") as f:
            loaded = pickle.load(f)
    except OSError as e:
        raise InputError(f"cannot read '{pickle_path}': {e.strerror}") from None
    except (pickle.UnpicklingError, EOFError, AttributeError, ImportError) as e:
        raise InputError(f"'{pickle_path}' is not a readable pickle: {e}") from None
    regressors = loaded if isinstance(loaded, list) else [loaded]
    if not regressors:
        raise InputError(f"'{pickle_path}' holds an empty list")
    return convert_regressors(regressors)


def convert_regressors(regressors):
    """The gpmpc.gp/1 text of a non-empty list of fitted regressors (also gpmpc.from_sklearn)."""
    if not regressors:
        raise InputError("no regressor to convert (an empty list)")
    input_dim, outputs, kernels = None, [], []
    for i, gpr in enumerate(regressors):
        input_dim, outs = regressor_outputs(gpr, i, input_dim)
        outputs += outs
        kernels.append(repr(gpr.kernel_))
    description = ("scikit-learn GaussianProcessRegressor (kernel " + "; ".join(kernels) +
                   ") converted by scripts/import_sklearn.py")
    return model_json(outputs, input_dim, description)


def main(argv):
    parser = argparse.ArgumentParser(
        description="Convert a pickled, fitted scikit-learn GaussianProcessRegressor (or a "
        "list of them) into a gpmpc.gp/1 model file.")
    parser.add_argument("pickle", metavar="MODEL.pkl")
    parser.add_argument("-o", "--out", metavar="MODEL.json", required=True)
    args = parser.parse_args(argv)
    try:
        text = convert(args.pickle)
        try:
            with open(args.out, "w", encoding="utf-8") as f:
                f.write(text)
        except OSError as e:
            raise InputError(f"cannot write '{args.out}': {e.strerror}") from None
    except InputError as e:
        print(f"import_sklearn: {e}", file=sys.stderr)
        return EXIT_INPUT
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
