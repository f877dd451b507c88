"""The stage-structured QP from Python: RiccatiSolver and CondensingSolver against each other
and against the QP condensed here with numpy and solved densely; bad data."""

import numpy as np
import pytest

import gpmpc

NX, NU, NP = 3, 2, 8


def random_stage_qp(rng, x0_scale=0.2):
    """A random stage QP; from a small x0 the input box can keep x[0] below its bound 0.3."""
    qp = gpmpc.StageQp(NX, NU, NP)
    qp.x0 = x0_scale * rng.normal(size=NX)
    a = np.eye(NX) + 0.1 * rng.normal(size=(NX, NX))
    b = rng.normal(size=(NX, NU))
    for i in range(NP):
        s = qp.stage(i)
        s.A, s.B, s.c = a, b, 0.05 * rng.normal(size=NX)
        m = rng.normal(size=(NX, NX))
        s.Q, s.R = m @ m.T, np.diag(rng.uniform(0.5, 2, NU))
        s.q, s.r = rng.normal(size=NX), rng.normal(size=NU)
        s.u_lower, s.u_upper = np.full(NU, -0.5), np.full(NU, 0.5)
        if i > 0:
            s.x_upper = np.array([0.3, np.inf, np.inf])
        if i == 3:  # one polytopic row on the state and input
            s.D, s.E = np.array([[1.0, -1.0, 0.5]]), np.array([[0.2, 0.0]])
            s.lower, s.upper = np.array([-0.4]), np.array([0.4])
    qp.terminal.Q = 5 * np.eye(NX)
    return qp


def condensed(qp):
    """The dense QP in U = (u0, ..., u_{Np-1}) by eliminating the states with numpy."""
    n = NP * NU
    # x_i = F_i x0 + G_i U + h_i
    f_i, g_i, h_i = np.eye(NX), np.zeros((NX, n)), np.zeros(NX)
    h, lin, const_rows, lower, upper, states = np.zeros((n, n)), np.zeros(n), [], [], [], []
    lb, ub = [], []
    for i in range(NP + 1):
        x_map, x_off = g_i, f_i @ qp.x0 + h_i  # x_i = x_map U + x_off
        if i < NP:
            s = qp.stage(i)
            q_mat, q_vec = s.Q, s.q
            sel = np.zeros((NU, n))
            sel[:, i * NU:(i + 1) * NU] = np.eye(NU)
            h += sel.T @ s.R @ sel
            lin += sel.T @ s.r
            lb += list(s.u_lower)
            ub += list(s.u_upper)
            for row in range(s.D.shape[0]):
                const_rows.append(s.D[row] @ x_map + s.E[row] @ sel)
                lower.append(s.lower[row] - s.D[row] @ x_off)
                upper.append(s.upper[row] - s.D[row] @ x_off)
            bounds = (s.x_lower, s.x_upper)
        else:
            q_mat, q_vec, bounds = qp.terminal.Q, qp.terminal.q, (qp.terminal.x_lower,
                                                                  qp.terminal.x_upper)
        h += x_map.T @ q_mat @ x_map
        lin += x_map.T @ (q_mat @ x_off + q_vec)
        for c in range(NX):
            if i > 0 and (np.isfinite(bounds[0][c]) or np.isfinite(bounds[1][c])):
                const_rows.append(x_map[c])
                lower.append(bounds[0][c] - x_off[c])
                upper.append(bounds[1][c] - x_off[c])
        if i < NP:
            f_i, g_i, h_i = s.A @ f_i, s.A @ g_i + s.B @ sel, s.A @ h_i + s.c
        states.append((x_map, x_off))
    return gpmpc.DenseQp(0.5 * (h + h.T), lin, np.array(const_rows), lower, upper, lb, ub)


@pytest.mark.parametrize("seed", range(4))
def test_both_stage_solvers_find_the_condensed_problems_solution(seed):
    qp = random_stage_qp(np.random.default_rng(seed))
    qp.validate()
    solutions = []
    for solver in (gpmpc.RiccatiSolver(), gpmpc.CondensingSolver()):
        solver.setup(qp)
        s = solver.solve()
        assert s.status == gpmpc.QpStatus.optimal
        assert s.u.shape == (NP * NU,) and s.x.shape == (NX, NP + 1)
        np.testing.assert_allclose(s.x[:, 0], qp.x0, atol=1e-12)
        solutions.append(s.u)
        warm = solver.solve(warm=True)
        np.testing.assert_allclose(warm.u, s.u, atol=1e-9)
    dense = gpmpc.DenseQpSolver(condensed(qp)).solve()
    assert dense.status == gpmpc.QpStatus.optimal
    for u in solutions:
        np.testing.assert_allclose(u, dense.x, atol=1e-7)


def test_an_infeasible_stage_qp_is_infeasible_for_every_solver():
    # x0[0] = 2: the input box cannot bring x[0] below 0.3 at the next stage.
    qp = random_stage_qp(np.random.default_rng(3))
    qp.x0 = np.array([2.0, -2.5, 0.4])
    assert gpmpc.DenseQpSolver(condensed(qp)).solve().status == gpmpc.QpStatus.infeasible
    for solver in (gpmpc.RiccatiSolver(), gpmpc.CondensingSolver()):
        solver.setup(qp)
        assert solver.solve().status == gpmpc.QpStatus.infeasible


def test_bad_stage_data_raise_value_error_naming_the_stage():
    qp = random_stage_qp(np.random.default_rng(9))
    qp.stage(2).B = np.zeros((NX, NU + 1))
    with pytest.raises(ValueError, match="stage 2"):
        qp.validate()
    with pytest.raises(ValueError, match="stage 2"):
        gpmpc.RiccatiSolver().setup(qp)
    with pytest.raises(IndexError, match="stage 8 of a horizon of 8"):
        qp.stage(NP)
