"""ZohPlant with a Python right-hand side against the closed form of a linear system, and
the closed-loop runner with an LpvMpc or a Python controller, including callbacks that
raise."""

import math

import numpy as np
import pytest

import gpmpc

TS = 0.1


class CallbackFailure(Exception):
    pass


def test_rk4_of_a_python_rhs_matches_the_exponential_of_a_linear_system():
    a = np.array([[0.0, 1.0], [-2.0, -0.3]])
    plant = gpmpc.ZohPlant(2, 1, lambda t, x, u: a @ x + np.array([0.0, u[0]]), TS, substeps=10)
    x = np.array([1.0, -0.5])
    # Closed form of x' = Ax + b u with u held: x(Ts) = e^{A Ts} x + A^-1 (e^{A Ts} - I) b u.
    w, v = np.linalg.eig(a * TS)
    e = (v @ np.diag(np.exp(w)) @ np.linalg.inv(v)).real
    want = e @ x + np.linalg.solve(a, (e - np.eye(2)) @ np.array([0.0, 0.7]))
    # RK4's global error O(h^4) with h = 0.01: about 1e-10 here.
    np.testing.assert_allclose(plant.step(0.0, x, [0.7]), want, atol=1e-9)


def integrator_loop(controller, steps=30, reference=None):
    plant = gpmpc.ZohPlant(1, 1, lambda t, x, u: (u[0],), TS, substeps=2)
    reference = reference if reference is not None else (lambda k: (math.sin(0.1 * k),))
    return gpmpc.run_closed_loop(plant, controller, reference, [0.0], steps, horizon=5)


def test_a_python_controller_runs_in_closed_loop_and_is_logged():
    # u = (r(k+1) - x) / Ts makes the integrator hit the reference one step later.
    result = integrator_loop(lambda k, x, window: ((window[0, 0] - x[0]) / TS,))
    log, metrics = result.log, result.metrics
    assert log.completed and log.states.shape == (1, 30) and metrics.steps == 30
    np.testing.assert_allclose(log.states[0, 1:], np.sin(0.1 * np.arange(1, 30)), atol=1e-12)
    assert metrics.tracking_error_max == pytest.approx(0.0, abs=1e-12)


def test_a_reference_array_equals_the_reference_function():
    columns = np.array([[math.sin(0.1 * k) for k in range(40)]])
    controller = lambda k, x, window: ((window[0, 0] - x[0]) / TS,)
    a = integrator_loop(controller, reference=columns).log.states
    b = integrator_loop(controller).log.states
    np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="the reference array has 40 columns"):
        integrator_loop(controller, steps=36, reference=columns)


@pytest.mark.parametrize("where", ["controller", "plant", "reference"])
def test_an_exception_in_any_callback_stops_the_run_and_propagates(where):
    def raise_at(k):
        if k == 7:
            raise CallbackFailure(f"{where} failed")

    def controller(k, x, window):
        if where == "controller":
            raise_at(k)
        return (0.1,)

    def rhs(t, x, u):
        if where == "plant":
            raise_at(round(t / TS))
        return (u[0],)

    def reference(k):
        if where == "reference":
            raise_at(k)
        return (0.0,)

    plant = gpmpc.ZohPlant(1, 1, rhs, TS, substeps=1)
    with pytest.raises(CallbackFailure, match=f"{where} failed"):
        gpmpc.run_closed_loop(plant, controller, reference, [0.0], 20, horizon=3)


def test_an_lpv_controller_runs_its_cpp_step_in_the_loop():
    nominal = gpmpc.NominalDynamics(1, 1, lambda x, u: (x[0] + TS * u[0],),
                                    lambda x, u: [[1.0, TS]])
    problem = gpmpc.MpcProblem(gpmpc.GpSystem(nominal), 5).set_weights([[100.0]], [[0.01]])
    lpv = gpmpc.LpvMpc(problem)
    plant = gpmpc.ZohPlant(1, 1, lambda t, x, u: (u[0],), TS, substeps=2)
    result = gpmpc.run_closed_loop(plant, lpv, lambda k: (1.0,), [0.0], 20)
    assert result.log.completed and result.metrics.controller_failures == 0
    assert abs(result.log.final_state[0] - 1.0) < 0.05
    assert all(s == "converged" for s in result.log.status)
