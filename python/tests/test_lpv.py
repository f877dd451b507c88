"""LpvMpc from Python on a Van der Pol oscillator with a GP term and Python f and jac: the
result against its own prediction, layouts, settings, bad inputs, and callbacks that raise
(the exception propagates and the controller stays usable)."""

import math

import numpy as np
import pytest

import gpmpc
from support import random_model_json

TS, NP = 0.05, 15


class CallbackFailure(Exception):
    pass


class Dynamics:
    """Van der Pol's Euler step; fail_at = n makes the n-th call of f (or jac) raise."""

    def __init__(self, fail_f_at=None, fail_jac_at=None):
        self.calls_f = self.calls_jac = 0
        self.fail_f_at, self.fail_jac_at = fail_f_at, fail_jac_at

    def f(self, x, u):
        self.calls_f += 1
        if self.calls_f == self.fail_f_at:
            raise CallbackFailure(f"f failed at call {self.calls_f}")
        p, v = x.tolist()
        return (p + TS * v, v + TS * ((1 - p * p) * v - p + u[0]))

    def jac(self, x, u):
        self.calls_jac += 1
        if self.calls_jac == self.fail_jac_at:
            raise CallbackFailure("jac failed")
        p, v = x.tolist()
        return [[1, TS, 0], [TS * (-2 * p * v - 1), 1 + TS * (1 - p * p), TS]]


MODEL = gpmpc.GpModel.from_json(random_model_json(np.random.default_rng(3), 1, [12]))


def controller(dynamics=None, input_box=None, rate_limit=None, **settings):
    dynamics = dynamics or Dynamics()
    nominal = gpmpc.NominalDynamics(2, 1, dynamics.f, dynamics.jac)
    system = gpmpc.GpSystem(nominal, MODEL, bd=[[0.0], [TS]], selection=[[0.0, 1.0, 0.0]])
    problem = gpmpc.MpcProblem(system, NP)
    problem.set_weights(np.diag([100.0, 1.0]), [[0.1]]).set_variance_cost(False)
    if input_box is not None:
        problem.set_input_constraints(gpmpc.Polytope.box([-input_box], [input_box]), 0.95)
    if rate_limit is not None:
        problem.set_input_rate_limits([rate_limit])
    return gpmpc.LpvMpc(problem, gpmpc.LpvSettings(em_mean_gradient=True, **settings))


def reference(k0=0):
    t = TS * np.arange(k0 + 1, k0 + NP + 1)
    return np.vstack([np.sin(t), np.cos(t)])


X0 = np.array([0.2, 0.9])


def same_result(a, b):
    assert a.status == b.status and a.iterations == b.iterations
    np.testing.assert_array_equal(a.plan, b.plan)
    np.testing.assert_array_equal(a.input, b.input)


def test_the_result_is_the_plan_whose_simulation_has_the_reported_merit():
    lpv = controller()
    r = lpv.step(X0, reference())
    assert r.status == gpmpc.LpvStatus.converged, r
    assert r.plan.shape == (1, NP) and r.input.shape == (1,)
    np.testing.assert_array_equal(r.input, r.plan[:, 0])
    prediction = lpv.prediction()
    np.testing.assert_array_equal(prediction["input_mean"].T, r.plan)
    np.testing.assert_array_equal(prediction["state_mean"][0], X0)
    # The merit is the cost (20) of that simulation (no trace terms, no constraints).
    error = reference() - prediction["state_mean"][1:].T
    cost = 100 * np.sum(error[0] ** 2) + np.sum(error[1] ** 2) + 0.1 * np.sum(r.plan ** 2)
    assert r.merit == pytest.approx(cost, rel=1e-12)
    assert r.total_time_s >= r.qp_time_s > 0


def test_inputs_stay_in_the_box_of_the_input_constraints():
    r = controller(input_box=0.5).step(X0, 20 * reference())
    assert np.all(np.abs(r.plan) <= 0.5 + 1e-9)


def test_every_layout_of_the_reference_gives_the_same_step():
    r = reference()
    want = controller().step(X0, np.ascontiguousarray(r))
    for layout in (np.asfortranarray(r), r.tolist(), np.repeat(r, 2, axis=1)[:, ::2]):
        same_result(want, controller().step(X0.tolist(), layout))


@pytest.mark.parametrize("failure", [dict(fail_f_at=40), dict(fail_jac_at=25), dict(fail_f_at=1)])
def test_a_callback_exception_propagates_and_the_controller_stays_usable(failure):
    dynamics = Dynamics()
    lpv = controller(dynamics)
    lpv.step(X0, reference())  # a warm plan, which the failure must discard
    dynamics.calls_f = dynamics.calls_jac = 0
    dynamics.fail_f_at, dynamics.fail_jac_at = failure.get("fail_f_at"), failure.get("fail_jac_at")
    with pytest.raises(CallbackFailure):
        lpv.step(X0, reference(1))
    # No Python code ran after the failure, and the next step is a first step again.
    assert dynamics.calls_f <= (failure.get("fail_f_at") or 10 ** 9)
    same_result(controller().step(X0, reference(1)), lpv.step(X0, reference(1)))


def test_a_callback_of_the_wrong_shape_raises_value_error_at_construction():
    nominal = gpmpc.NominalDynamics(2, 1, lambda x, u: (0.0, 0.0, 0.0))
    problem = gpmpc.MpcProblem(gpmpc.GpSystem(nominal), NP)
    with pytest.raises(ValueError, match=r"f\(x, u\) returned shape \(3,\), expected \(2,\)"):
        gpmpc.LpvMpc(problem).step(X0, reference())


def test_bad_inputs():
    lpv = controller()
    with pytest.raises(ValueError, match=r"x must have 2 entries, got shape \(3,\)"):
        lpv.step(np.zeros(3), reference())
    with pytest.raises(ValueError, match=r"reference must have shape \(2, 15\), got \(15, 2\)"):
        lpv.step(X0, reference().T)
    # A measured state that is not finite is a status (as in C++): the input stays finite.
    r = lpv.step([math.nan, 0.0], reference())
    assert r.status == gpmpc.LpvStatus.invalid_input and np.isfinite(r.input).all()
    with pytest.raises(ValueError, match="plan"):
        lpv.set_plan(np.zeros((2, NP)))


def test_settings_fields_are_attributes_and_keywords():
    s = gpmpc.LpvSettings(method="taylor", max_iterations=3, cold_start=gpmpc.ColdStart.nominal_plan)
    assert s.method == gpmpc.MomentMethod.taylor and s.max_iterations == 3
    assert s.scheduling_tolerance == 1e-3 and math.isinf(s.time_budget_s)
    s.qp.max_iterations = 7  # the nested settings by reference
    assert s.qp.max_iterations == 7
    assert "max_iterations=3" in repr(s)
    with pytest.raises(TypeError, match="unexpected keyword argument 'max_iteration'"):
        gpmpc.LpvSettings(max_iteration=3)
    with pytest.raises(ValueError, match="unknown moment method"):
        gpmpc.LpvSettings(method="newton")
    # One QP per step; the first step, without a plan to shift, iterates (cold_start_iterations).
    lpv = controller(max_iterations=1)
    assert lpv.settings.max_iterations == 1
    assert lpv.step(X0, reference()).iterations > 1
    assert lpv.step(X0, reference()).iterations == 1
    lpv = controller(max_iterations=1, cold_start_iterations=1)
    assert lpv.step(X0, reference()).iterations == 1


def test_rate_limits_bound_every_applied_change():
    x = np.array([1.0, 0.0])

    def largest_change(lpv, u_before):
        changes = []
        for k in range(8):
            u = lpv.step(x, reference(k)).input[0]
            changes.append(abs(u - u_before))
            u_before = u
        return max(changes)

    assert largest_change(controller(), 0.0) > 0.3  # else the limit shows nothing
    lpv = controller(rate_limit=0.1)
    lpv.set_previous_input([0.0])
    assert largest_change(lpv, 0.0) <= 0.1 * (1 + 1e-12)
    with pytest.raises(ValueError, match="must be >= 0"):
        controller(rate_limit=-1.0)
    with pytest.raises(ValueError, match="u"):
        lpv.set_previous_input([0.0, 1.0])
