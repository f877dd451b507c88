"""NominalDynamics from Python callables (the Jacobian given or by central differences),
GpSystem and MpcProblem: values, shapes, and the errors of bad callbacks and bad data."""

import math

import numpy as np
import pytest

import gpmpc

TS = 0.05


def f(x, u):
    return np.array([x[0] + TS * x[1], x[1] + TS * (math.sin(x[0]) * x[1] + u[0] * u[1]),
                     x[2] * math.exp(-TS * u[0])])


def jac(x, u):
    e = math.exp(-TS * u[0])
    return np.array([[1, TS, 0, 0, 0],
                     [TS * math.cos(x[0]) * x[1], 1 + TS * math.sin(x[0]), 0, TS * u[1], TS * u[0]],
                     [0, 0, e, -TS * x[2] * e, 0]])


class CallbackFailure(Exception):
    pass


def test_the_jacobian_is_the_given_one_or_central_differences():
    x, u = np.array([0.3, -1.2, 2.0]), np.array([0.7, -0.4])
    analytic = gpmpc.NominalDynamics(3, 2, f, jac)
    differenced = gpmpc.NominalDynamics(3, 2, f)
    value, j = analytic.linearize(x, u)
    np.testing.assert_array_equal(value, f(x, u))
    np.testing.assert_array_equal(j, jac(x, u))
    value_fd, j_fd = differenced.linearize(x, u)
    np.testing.assert_array_equal(value_fd, value)
    # Central differences with h = eps^(1/3) max(1, |w|): error O(h^2 |f'''|) ~ 1e-10 here.
    np.testing.assert_allclose(j_fd, j, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(analytic.evaluate(x, u), f(x, u))


def test_callbacks_may_return_lists_tuples_and_any_layout():
    fortran = gpmpc.NominalDynamics(3, 2, lambda x, u: f(x, u).tolist(),
                                    lambda x, u: np.asfortranarray(jac(x, u)))
    rows = gpmpc.NominalDynamics(3, 2, lambda x, u: tuple(f(x, u)),
                                 lambda x, u: tuple(tuple(r) for r in jac(x, u)))
    x, u = np.array([0.1, 0.2, 0.3]), np.array([1.0, 2.0])
    for dynamics in (fortran, rows):
        value, j = dynamics.linearize(x, u)
        np.testing.assert_array_equal(value, f(x, u))
        np.testing.assert_array_equal(j, jac(x, u))
    with pytest.raises(ValueError, match=r"jac\(x, u\) returned shape \(3, 4\)"):
        gpmpc.NominalDynamics(3, 2, f, lambda x, u: ((0.0,) * 4,) * 3).linearize(x, u)


def test_a_raising_callback_propagates_its_exception():
    def bad_f(x, u):
        raise CallbackFailure("f failed at x = %g" % x[0])

    def bad_jac(x, u):
        raise CallbackFailure("jac failed")

    x, u = np.zeros(3), np.zeros(2)
    with pytest.raises(CallbackFailure, match="f failed at x = 0"):
        gpmpc.NominalDynamics(3, 2, bad_f).evaluate(x, u)
    with pytest.raises(CallbackFailure, match="jac failed"):
        gpmpc.NominalDynamics(3, 2, f, bad_jac).linearize(x, u)
    # Central differences stop at the first failure of f.
    with pytest.raises(CallbackFailure):
        gpmpc.NominalDynamics(3, 2, bad_f).linearize(x, u)


def test_callbacks_returning_the_wrong_shape_raise_value_error():
    x, u = np.zeros(3), np.zeros(2)
    with pytest.raises(ValueError, match=r"f\(x, u\) returned shape \(2,\), expected \(3,\)"):
        gpmpc.NominalDynamics(3, 2, lambda x, u: np.zeros(2)).evaluate(x, u)
    with pytest.raises(ValueError, match=r"jac\(x, u\) returned shape \(3, 3\), expected \(3, 5\)"):
        gpmpc.NominalDynamics(3, 2, f, lambda x, u: np.eye(3)).linearize(x, u)
    with pytest.raises(TypeError):  # float("a") in the sequence: the conversion's own error
        gpmpc.NominalDynamics(3, 2, lambda x, u: ("a", 1.0, 2.0)).evaluate(x, u)
    with pytest.raises(ValueError, match=r"x must have 3 entries, got shape \(2,\)"):
        gpmpc.NominalDynamics(3, 2, f).evaluate(np.zeros(2), u)


def test_system_and_problem_refuse_bad_data_with_the_cpp_message():
    dynamics = gpmpc.NominalDynamics(3, 2, f, jac)
    model = gpmpc.GpModel.from_json(
        '{"format": "gpmpc.gp/1", "input_dim": 1, "outputs": [{"kernel": "se_ard", '
        '"signal_std": 1, "lengthscales": [1], "noise_std": 0.1, "inputs": [[0.5]], '
        '"targets": [1.0]}]}')
    with pytest.raises(ValueError, match="Bd must be 3 x 1, got 2 x 1"):
        gpmpc.GpSystem(dynamics, model, bd=[[0.0], [1.0]], selection=[[0, 1, 0, 0, 0]])
    with pytest.raises(ValueError, match=r"S \(GP input selection\) must be 1 x 5"):
        gpmpc.GpSystem(dynamics, model, bd=[[0.0], [1.0], [0.0]], selection=[[0, 1, 0]])
    system = gpmpc.GpSystem(dynamics, model, bd=[[0.0], [1.0], [0.0]], selection=[[0, 1, 0, 0, 0]])
    with pytest.raises(ValueError, match="C contains NaN or Inf"):
        system.set_output_matrix([[np.nan, 0, 0]])
    system.set_output_matrix([[1.0, 0, 0], [0, 0, 1.0]])
    assert system.output_dim == 2 and system.has_gp
    problem = gpmpc.MpcProblem(system, 10)
    with pytest.raises(ValueError, match="Q is not symmetric"):
        problem.set_weights([[1.0, 0.5], [0.0, 1.0]], np.eye(2))
    with pytest.raises(ValueError, match="R must be 2 x 2"):
        problem.set_weights(np.eye(2), np.eye(3))
    with pytest.raises(ValueError, match="horizon must be >= 1"):
        gpmpc.MpcProblem(system, 0)
    with pytest.raises(ValueError, match="state dimension must be >= 1"):
        gpmpc.NominalDynamics(0, 1, f)
