"""examples/python/vanderpol.py reproduces the LPV-EM row of the C++ example
(examples/vanderpol): on the model the C++ program fitted (its seed and settings), the
Python loop with Python f, jac and plant reaches the same max tracking error to 1e-6 and the
same iterations; and the example's own fit (numpy's samples) tracks the reference."""

import importlib.util
import json
import os
import pathlib
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
STEPS = 700  # the example's whole run: 0.3 s in C++


def load_example():
    spec = importlib.util.spec_from_file_location("vanderpol_example",
                                                  ROOT / "examples/python/vanderpol.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_python_lpv_em_row_is_the_cpp_one(tmp_path):
    program = os.environ.get("GPMPC_VANDERPOL")
    if not program:
        pytest.skip("the C++ Van der Pol example is not built (GPMPC_VANDERPOL unset)")
    subprocess.run([program, "--out", str(tmp_path), "--controllers", "LPV-EM", "--steps",
                    str(STEPS), "--no-plots"], check=True, capture_output=True)
    row = json.loads((tmp_path / "summary.json").read_text())["controllers"][0]
    assert row["name"] == "LPV-EM" and row["steps"] == STEPS

    example = load_example()
    model = example.gpmpc.load_model(str(tmp_path / "friction.gp.json"))
    metrics = example.run(model, STEPS).metrics
    assert abs(metrics.tracking_error_max - row["tracking_error_max"]) <= 1e-6
    assert metrics.iterations_mean == pytest.approx(row["iterations_mean"], abs=1e-9)
    assert metrics.controller_failures == row["controller_failures"] == 0


def test_the_example_tracks_with_the_friction_it_fits_itself():
    example = load_example()
    model = example.fit_friction()
    assert model.input_dim == 1 and model.output(0)["dictionary_size"] == 30
    metrics = example.run(model, 150).metrics  # through the reference's first fast part
    # The C++ example's tests ask the same of every controller (vanderpol_test).
    assert metrics.tracking_error_max < 0.1 and metrics.controller_failures == 0
