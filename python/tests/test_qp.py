"""DenseQpSolver on random numpy QPs, checked by their KKT conditions (a certificate that
does not trust the solver) and by numpy's solution of the unconstrained problem."""

import numpy as np
import pytest

import gpmpc


def random_qp(rng, n, m):
    a = rng.normal(size=(n, n))
    h = a @ a.T + n * np.eye(n)
    f = rng.normal(size=n) * 5
    rows = rng.normal(size=(m, n))
    return dict(H=h, f=f, A=rows, lower=-np.abs(rng.normal(size=m)) - 0.1,
                upper=np.abs(rng.normal(size=m)) + 0.1, lb=-np.full(n, 0.8), ub=np.full(n, 0.8))


def assert_kkt(qp, r, tol):
    x = r.x
    h, f, a = qp["H"], qp["f"], qp["A"]
    # Stationarity with the signed multipliers: H x + f + A'y_rows + y_bounds = 0.
    np.testing.assert_allclose(h @ x + f + a.T @ r.y_rows + r.y_bounds, 0, atol=tol)
    ax = a @ x
    assert np.all(ax >= qp["lower"] - tol) and np.all(ax <= qp["upper"] + tol)
    assert np.all(x >= qp["lb"] - tol) and np.all(x <= qp["ub"] + tol)
    # Complementarity: y > 0 only at the upper side, y < 0 only at the lower side.
    for y, value, lo, up in ((r.y_rows, ax, qp["lower"], qp["upper"]),
                             (r.y_bounds, x, qp["lb"], qp["ub"])):
        assert np.all((y <= tol) | (np.abs(value - up) <= tol))
        assert np.all((y >= -tol) | (np.abs(value - lo) <= tol))


@pytest.mark.parametrize("seed", range(5))
def test_random_qps_satisfy_their_kkt_conditions(seed):
    rng = np.random.default_rng(seed)
    qp = random_qp(rng, 6 + seed, 4 + 2 * seed)
    solver = gpmpc.DenseQpSolver(gpmpc.DenseQp(**qp))
    r = solver.solve()
    assert r.status == gpmpc.QpStatus.optimal
    assert_kkt(qp, r, 1e-8 * (1 + np.abs(qp["f"]).max()))
    assert r.objective == pytest.approx(0.5 * r.x @ qp["H"] @ r.x + qp["f"] @ r.x, rel=1e-12)
    # A warm start from the optimal active set finds the same point without more work.
    warm = solver.solve(warm=True)
    np.testing.assert_allclose(warm.x, r.x, atol=1e-10)
    assert warm.iterations <= r.iterations


def test_without_constraints_the_solution_is_numpys():
    rng = np.random.default_rng(11)
    qp = random_qp(rng, 5, 0)
    r = gpmpc.DenseQpSolver(gpmpc.DenseQp(qp["H"], qp["f"])).solve()
    np.testing.assert_allclose(r.x, np.linalg.solve(qp["H"], -qp["f"]), rtol=1e-12, atol=1e-12)


def test_update_takes_new_vectors_and_row_major_data_equals_column_major():
    rng = np.random.default_rng(12)
    qp = random_qp(rng, 6, 5)
    fortran = {k: np.asfortranarray(v) for k, v in qp.items()}
    solver = gpmpc.DenseQpSolver(gpmpc.DenseQp(**qp))
    np.testing.assert_array_equal(solver.solve().x,
                                  gpmpc.DenseQpSolver(gpmpc.DenseQp(**fortran)).solve().x)
    qp["f"] = -qp["f"]
    solver.update(gpmpc.DenseQp(**qp), matrices=False)
    r = solver.solve(warm=True)
    assert r.status == gpmpc.QpStatus.optimal
    assert_kkt(qp, r, 1e-8 * (1 + np.abs(qp["f"]).max()))


def test_failures_are_statuses_and_bad_data_raise_value_error():
    infeasible = gpmpc.DenseQp(np.eye(2), [0.0, 0.0], A=[[1.0, 1.0]], lower=[3.0], ub=[1.0, 1.0])
    assert gpmpc.DenseQpSolver(infeasible).solve().status == gpmpc.QpStatus.infeasible
    indefinite = gpmpc.DenseQp(np.diag([1.0, -1.0]), [0.0, 0.0])
    assert gpmpc.DenseQpSolver(indefinite).solve().status == gpmpc.QpStatus.not_convex
    with pytest.raises(ValueError, match="dense QP: H is not symmetric"):
        gpmpc.DenseQp([[1.0, 0.5], [0.0, 1.0]], [0.0, 0.0])
    with pytest.raises(ValueError, match=r"f must have 2 entries"):
        gpmpc.DenseQp(np.eye(2), [0.0])
    with pytest.raises(ValueError, match="dense QP: lb has a NaN"):
        gpmpc.DenseQp(np.eye(2), [0.0, 0.0], lb=[np.nan, 0.0])
    s = gpmpc.QpSettings(max_iterations=1)
    r = gpmpc.DenseQpSolver(gpmpc.DenseQp(**random_qp(np.random.default_rng(1), 8, 8)), s).solve()
    assert r.status == gpmpc.QpStatus.max_iterations
