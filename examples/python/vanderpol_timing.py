#!/usr/bin/python3
"""Time per input of LpvMpc.step called from Python, with f and jac in Python, against the
C++ Van der Pol example's LPV-EM row, measured side by side on the same model.

Usage: vanderpol_timing.py BUILD_DIR/examples/vanderpol/vanderpol [--steps 700] [--repeats 3]
(PYTHONPATH must reach the package: docs/python.md.) Each repeat runs the C++ program's
LPV-EM loop, then the same loop in Python on the model file the program wrote; the Python
time is the wall-clock time of each lpv.step() call (the C++ one the step's own timer). The
best mean of the repeats is taken for each, and their ratio printed.
"""
import argparse
import json
import pathlib
import subprocess
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import vanderpol  # noqa: E402  (the example beside this script)


def cpp_row(program, steps, out):
    subprocess.run([program, "--out", out, "--controllers", "LPV-EM", "--steps", str(steps),
                    "--no-plots"], check=True, capture_output=True)
    return json.loads((pathlib.Path(out) / "summary.json").read_text())["controllers"][0]


def python_loop(model, steps):
    """Mean wall-clock seconds per lpv.step() over a closed loop, and the max error."""
    lpv = vanderpol.make_controller(model)
    plant = vanderpol.gpmpc.ZohPlant(2, 1, vanderpol.plant_rhs, vanderpol.TS, substeps=20)
    x, elapsed, error = np.array(vanderpol.reference(0)), 0.0, 0.0
    for k in range(steps):
        window = np.array([vanderpol.reference(k + i) for i in range(1, vanderpol.HORIZON + 1)]).T
        start = time.perf_counter()
        u = lpv.step(x, window).input
        elapsed += time.perf_counter() - start
        error = max(error, np.abs(np.array(vanderpol.reference(k)) - x).max())
        x = plant.step(vanderpol.TS * k, x, u)
    return elapsed / steps, error


def main():
    parser = argparse.ArgumentParser(description="LpvMpc.step from Python vs C++ (Van der Pol)")
    parser.add_argument("program", help="the C++ example, BUILD_DIR/examples/vanderpol/vanderpol")
    parser.add_argument("--steps", type=int, default=700)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    cpp, python = [], []
    with tempfile.TemporaryDirectory() as out:
        for _ in range(args.repeats):
            row = cpp_row(args.program, args.steps, out)
            cpp.append(row["time_per_input_mean_s"])
            model = vanderpol.gpmpc.load_model(str(pathlib.Path(out) / "friction.gp.json"))
            seconds, error = python_loop(model, args.steps)
            python.append(seconds)
            print(f"C++ {1e3 * cpp[-1]:.3f} ms, Python {1e3 * seconds:.3f} ms per input "
                  f"(max error C++ {row['tracking_error_max']:.6g}, Python {error:.6g})")
    print(f"best of {args.repeats}: C++ {1e3 * min(cpp):.3f} ms, Python {1e3 * min(python):.3f} "
          f"ms per input over {args.steps} steps; ratio Python / C++ = {min(python) / min(cpp):.2f}")


if __name__ == "__main__":
    main()
