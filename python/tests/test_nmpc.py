"""The Ipopt NMPC from Python on the Van der Pol example system (gpmpc.examples.vanderpol):
over the first closed-loop steps, NL-EM and NL-Taylor in a Python loop reproduce the rows the
C++ program writes (states, inputs, Ipopt iterations) bitwise, and so does LPV-EM on the same
system; dynamics written in Python and malformed arguments are refused with ValueError."""

import os
import subprocess

import numpy as np
import pytest

import gpmpc

vanderpol = pytest.importorskip("gpmpc.examples.vanderpol",
                                reason="gpmpc was built without Ipopt: no NMPC")

STEPS = 30  # NL-EM about 60 ms per step, NL-Taylor about 6 ms
ROWS = ["NL-EM", "NL-Taylor", "LPV-EM"]


@pytest.fixture(scope="module")
def settings():
    s = vanderpol.Settings()
    s.steps = STEPS
    return s


@pytest.fixture(scope="module")
def problem(settings):
    data = vanderpol.training_data(settings.training_points, settings.noise_variance,
                                   settings.seed)
    model = vanderpol.fit_friction_model(*data)
    return vanderpol.problem(vanderpol.system(model, settings.sampling_period), settings)


@pytest.fixture(scope="module")
def cpp_rows(tmp_path_factory):
    """{row: (k, x1, x2, u1, iterations) columns} of the C++ program's CSVs."""
    program = os.environ.get("GPMPC_VANDERPOL")
    if not program:
        pytest.skip("the C++ Van der Pol example is not built (GPMPC_VANDERPOL unset)")
    out = tmp_path_factory.mktemp("vanderpol")
    subprocess.run([program, "--out", str(out), "--controllers", ",".join(ROWS), "--steps",
                    str(STEPS), "--no-plots"], check=True, capture_output=True)
    rows = {}
    for name in ROWS:
        table = np.genfromtxt(out / f"{name}.csv", delimiter=",", names=True)
        rows[name] = table
    return rows


def python_loop(settings, controller_step):
    """The C++ example's closed loop (its plant, reference and start) with the controller
    stepped from Python; returns the run and the iterations of every step."""
    ts = settings.sampling_period
    iterations = []

    def control(k, x, window):
        result = controller_step(x, window)
        iterations.append(result.iterations)
        return result.input

    run = gpmpc.run_closed_loop(vanderpol.plant(ts), control, lambda k: vanderpol.reference(ts * k),
                                vanderpol.reference(0.0), settings.steps,
                                horizon=settings.horizon)
    return run, np.array(iterations)


@pytest.mark.parametrize("row", ROWS)
def test_the_python_loop_reproduces_the_cpp_row(row, settings, problem, cpp_rows):
    if row.startswith("NL"):
        nmpc = gpmpc.NmpcController(problem, vanderpol.nmpc_settings(settings, row))
        step = nmpc.step
    else:
        lpv = gpmpc.LpvMpc(problem, vanderpol.lpv_settings(settings, row))
        step = lpv.step
    run, iterations = python_loop(settings, step)
    cpp = cpp_rows[row]
    assert run.log.states.shape == (2, STEPS) and len(cpp) == STEPS
    # The same C++ computation on the same numbers: equal to the last bit (the CSV holds 17
    # significant digits, which round-trip).
    np.testing.assert_array_equal(run.log.states[0], cpp["x1"])
    np.testing.assert_array_equal(run.log.states[1], cpp["x2"])
    np.testing.assert_array_equal(run.log.inputs[0], cpp["u1"])
    np.testing.assert_array_equal(iterations, cpp["iterations"])
    assert run.metrics.controller_failures == 0


def test_run_closed_loop_steps_the_nmpc_in_cpp(settings, problem, cpp_rows):
    nmpc = gpmpc.NmpcController(problem, vanderpol.nmpc_settings(settings, "NL-Taylor"))
    ts = settings.sampling_period
    run = gpmpc.run_closed_loop(vanderpol.plant(ts), nmpc, lambda k: vanderpol.reference(ts * k),
                                vanderpol.reference(0.0), settings.steps)
    cpp = cpp_rows["NL-Taylor"]
    np.testing.assert_array_equal(run.log.states, np.vstack([cpp["x1"], cpp["x2"]]))
    np.testing.assert_array_equal(run.log.inputs[0], cpp["u1"])
    np.testing.assert_array_equal(run.log.iterations, cpp["iterations"])


def test_a_step_reports_what_the_nmpc_did(settings, problem):
    nmpc = gpmpc.NmpcController(problem, vanderpol.nmpc_settings(settings, "NL-Taylor"))
    ts = settings.sampling_period
    x = vanderpol.reference(0.0)
    window = np.column_stack([vanderpol.reference(ts * i)
                              for i in range(1, settings.horizon + 1)])
    result = nmpc.step(x, window)
    assert result.status == gpmpc.NmpcStatus.success and not result.used_fallback
    assert result.plan.shape == (1, settings.horizon)
    assert result.input[0] == result.plan[0, 0]
    assert result.iterations > 0 and result.total_time_s > 0 and result.max_slack == 0
    assert result.cost > 0
    # Started from its own solution, the same step converges where it starts.
    nmpc.set_initial_plan(result.plan)
    again = nmpc.step(x, window)
    assert again.status == gpmpc.NmpcStatus.success and again.iterations <= result.iterations
    np.testing.assert_allclose(again.plan, result.plan, rtol=0, atol=1e-6)


def test_python_dynamics_are_refused_at_construction():
    dynamics = gpmpc.NominalDynamics(2, 1, lambda x, u: x + 0.1 * np.r_[x[1], u[0]])
    problem = gpmpc.MpcProblem(gpmpc.GpSystem(dynamics), 5)
    with pytest.raises(ValueError, match="dynamics written in Python work with LpvMpc"):
        gpmpc.NmpcController(problem)
    gpmpc.LpvMpc(problem).step(np.zeros(2), np.zeros((2, 5)))  # which they do


def test_malformed_arguments_raise_and_bad_numbers_are_statuses(settings, problem):
    with pytest.raises(ValueError, match="initial_barrier"):
        gpmpc.NmpcController(problem, gpmpc.NmpcSettings(initial_barrier=0.0))
    with pytest.raises(TypeError, match="unexpected keyword argument 'tol'"):
        gpmpc.NmpcSettings(tol=1e-6)
    with pytest.raises(ValueError, match="unknown controller 'LPV-EM'"):
        vanderpol.nmpc_settings(settings, "LPV-EM")
    with pytest.raises(ValueError, match="ts must be > 0"):
        vanderpol.system(vanderpol.fit_friction_model(*vanderpol.training_data(5, 0.1, 1)), 0.0)

    nmpc = gpmpc.NmpcController(problem, vanderpol.nmpc_settings(settings, "NL-Taylor"))
    window = np.zeros((2, settings.horizon))
    with pytest.raises(ValueError, match="x"):
        nmpc.step(np.zeros(3), window)
    with pytest.raises(ValueError, match="reference"):
        nmpc.step(np.zeros(2), window[:, 1:])
    with pytest.raises(ValueError, match="plan"):
        nmpc.set_initial_plan(np.zeros((2, settings.horizon)))
    result = nmpc.step(np.array([np.nan, 0.0]), window)
    assert result.status == gpmpc.NmpcStatus.invalid_input and result.used_fallback
    assert np.isfinite(result.input).all()
