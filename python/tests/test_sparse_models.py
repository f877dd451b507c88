"""Sparse (inducing-point) GPs from the libraries users train them with, through the model
file's inducing form (docs/model-format.md, "Sparse GPs from other libraries"): GPflow's SGPR
(VFE), GPRFITC (FITC) and whitened SVGP, each against a numpy implementation of that library's
predictive equations. Neither library is packaged here; the equations are GPflow's
(gpflow.models.SGPR.predict_f, GPRFITC.predict_f, gpflow.conditionals with whiten=True)."""

import json

import numpy as np
import pytest

import gpmpc

JITTER = 1e-8  # gpmpc's kInducingJitter, relative to signal_std^2


def se_kernel(a, b, signal_std, lengthscales):
    d = (a[:, None, :] - b[None, :, :]) / lengthscales
    return signal_std**2 * np.exp(-0.5 * np.sum(d * d, axis=2))


def sparse_file(u, mean, cov_cholesky, signal_std, lengthscales, noise_std):
    output = {"kernel": "se_ard", "signal_std": signal_std,
              "lengthscales": list(lengthscales), "noise_std": noise_std,
              "inducing_inputs": u.tolist(), "inducing_mean": list(mean),
              "inducing_cov_cholesky": np.tril(cov_cholesky).tolist()}
    return json.dumps({"format": "gpmpc.gp/1", "input_dim": u.shape[1], "outputs": [output]})


class Problem:
    """300 noisy rows of a smooth 2-D function, 25 inducing inputs, 40 test points."""

    def __init__(self, seed):
        rng = np.random.default_rng(seed)
        self.x = rng.uniform(-2, 2, (300, 2))
        self.y = np.sin(self.x[:, 0]) * np.cos(0.7 * self.x[:, 1]) + 0.1 * rng.normal(size=300)
        self.u = rng.uniform(-2, 2, (25, 2))
        self.test = rng.uniform(-2.5, 2.5, (40, 2))
        self.signal_std, self.lengthscales, self.noise_std = 0.9, np.array([1.1, 1.4]), 0.1
        kuu = self.kernel(self.u, self.u)
        self.chol_uu = np.linalg.cholesky(kuu + JITTER * self.signal_std**2 * np.eye(25))
        self.cond = np.linalg.cond(kuu + JITTER * self.signal_std**2 * np.eye(25), 1)

    def kernel(self, a, b):
        return se_kernel(a, b, self.signal_std, self.lengthscales)

    def tolerance(self):
        # The rounding of the triangular solves and sums, amplified by cond(Kuu + jitter).
        return 100 * 25 * np.finfo(float).eps * self.cond * self.signal_std**2


def collapsed_posterior(p, fitc):
    """GPflow's SGPR (fitc=False) or GPRFITC (fitc=True) predictive, and the inducing posterior
    u ~ N(m, S) it implies: Lambda = noise^2 (VFE) or diag(Kff - Qff) + noise^2 (FITC),
    A = L^-1 Kuf Lambda^-1/2, B = I + A A^T, c = LB^-1 A Lambda^-1/2 y; the predictive is
    mean = (LB^-1 L^-1 k)^T c, var = kss - |L^-1 k|^2 + |LB^-1 L^-1 k|^2, and m = L LB^-T c,
    S = L B^-1 L^T."""
    l = p.chol_uu
    kuf = p.kernel(p.u, p.x)
    v = np.linalg.solve(l, kuf)
    lam = np.full(len(p.y), p.noise_std**2)
    if fitc:
        lam += p.signal_std**2 - np.sum(v * v, axis=0)
    a = v / np.sqrt(lam)
    b = np.eye(len(p.u)) + a @ a.T
    lb = np.linalg.cholesky(b)
    c = np.linalg.solve(lb, a @ (p.y / np.sqrt(lam)))
    tmp1 = np.linalg.solve(l, p.kernel(p.u, p.test))
    tmp2 = np.linalg.solve(lb, tmp1)
    mean = tmp2.T @ c
    var = p.signal_std**2 - np.sum(tmp1 * tmp1, axis=0) + np.sum(tmp2 * tmp2, axis=0)
    m = l @ np.linalg.solve(lb.T, c)
    s = l @ np.linalg.solve(b, l.T)
    return mean, var, m, np.linalg.cholesky(0.5 * (s + s.T))


@pytest.mark.parametrize("fitc", [False, True], ids=["sgpr_vfe", "gprfitc"])
def test_collapsed_sparse_gps_predict_as_gpflow(fitc):
    p = Problem(3)
    mean, var, m, ls = collapsed_posterior(p, fitc)
    model = gpmpc.GpModel.from_json(
        sparse_file(p.u, m, ls, p.signal_std, p.lengthscales, p.noise_std))
    assert model.output(0)["sparse"]
    got_mean, got_var = model.predict(p.test)
    tol = p.tolerance()
    np.testing.assert_allclose(got_mean[:, 0], mean, rtol=0, atol=tol)
    np.testing.assert_allclose(got_var[:, 0], var, rtol=0, atol=tol)
    _, got_noisy = model.predict(p.test, noise=True)
    np.testing.assert_allclose(got_noisy[:, 0], var + p.noise_std**2, rtol=0, atol=tol)


def test_whitened_svgp_predicts_as_gpflow():
    """SVGP with whiten=True: u = L v, v ~ N(q_mu, q_sqrt q_sqrt^T), so m = L q_mu and
    L_S = L q_sqrt (lower triangular as the product of two). GPflow's conditional:
    mean = (L^-1 k)^T q_mu, var = kss - |L^-1 k|^2 + |q_sqrt^T L^-1 k|^2."""
    p = Problem(5)
    rng = np.random.default_rng(7)
    q_mu = rng.normal(size=25)
    q_sqrt = np.tril(0.3 * rng.normal(size=(25, 25)))
    np.fill_diagonal(q_sqrt, np.abs(np.diag(q_sqrt)) + 0.05)
    a = np.linalg.solve(p.chol_uu, p.kernel(p.u, p.test))
    mean = a.T @ q_mu
    var = p.signal_std**2 - np.sum(a * a, axis=0) + np.sum((q_sqrt.T @ a) ** 2, axis=0)
    model = gpmpc.GpModel.from_json(sparse_file(
        p.u, p.chol_uu @ q_mu, p.chol_uu @ q_sqrt, p.signal_std, p.lengthscales, p.noise_std))
    got_mean, got_var = model.predict(p.test)
    np.testing.assert_allclose(got_mean[:, 0], mean, rtol=0, atol=p.tolerance())
    np.testing.assert_allclose(got_var[:, 0], var, rtol=0, atol=p.tolerance())


def test_a_malformed_inducing_form_is_refused_naming_the_field():
    p = Problem(9)
    factor = np.eye(25)
    factor[0, 3] = 0.5
    with pytest.raises(ValueError, match=r"inducing_cov_cholesky\[0\]\[3\]: must be 0"):
        gpmpc.GpModel.from_json(
            json.dumps({"format": "gpmpc.gp/1", "input_dim": 2, "outputs": [{
                "kernel": "se_ard", "signal_std": 1, "lengthscales": [1, 1], "noise_std": 0.1,
                "inducing_inputs": p.u.tolist(), "inducing_mean": [0.0] * 25,
                "inducing_cov_cholesky": factor.tolist()}]}))


def test_fit_model_fits_a_sparse_gp_on_every_row():
    rng = np.random.default_rng(11)
    w = rng.uniform(-3, 3, (500, 1))
    z = np.sin(w[:, 0]) + 0.05 * rng.normal(size=500)
    model, reports = gpmpc.fit_model_with_report(w, z, sparse="fitc", inducing=12)
    assert model.output(0)["sparse"] and model.output(0)["dictionary_size"] == 12
    assert reports[0]["dictionary_stop"] == "inducing_points"
    assert reports[0]["points_used"] == 500
    test = np.linspace(-2.5, 2.5, 11)[:, None]
    mean, _ = model.predict(test)
    np.testing.assert_allclose(mean[:, 0], np.sin(test[:, 0]), atol=0.1)
    # The model file keeps the inducing form, and a reload predicts bitwise the same.
    again = gpmpc.GpModel.from_json(model.to_json())
    np.testing.assert_array_equal(again.predict(test)[0], mean)


def test_fit_model_refuses_sparse_options_without_sparse():
    w = np.linspace(-1, 1, 30)[:, None]
    with pytest.raises(ValueError, match="inducing and optimize_inducing need sparse"):
        gpmpc.fit_model(w, np.sin(w[:, 0]), inducing=5)
    with pytest.raises(ValueError, match="sparse: "):
        gpmpc.fit_model(w, np.sin(w[:, 0]), sparse="svgp")


def test_gpytorch_sgpr_mean_and_its_nystrom_variance():
    """GPyTorch's SGPR is an ExactGP with InducingPointKernel, the Nyström kernel
    Q(x, x') = k(x, U) Kuu^-1 k(U, x'): its predictive mean is the SGPR (VFE) mean, and its
    variance Q** - Q*f (Qff + noise^2 I)^-1 Qf* lacks the VFE predictive's
    signal_std^2 - k^T Kuu^-1 k."""
    p = Problem(13)
    _, _, m, ls = collapsed_posterior(p, fitc=False)
    kuu = p.chol_uu @ p.chol_uu.T
    kus, kuf = p.kernel(p.u, p.test), p.kernel(p.u, p.x)
    q_sf = kus.T @ np.linalg.solve(kuu, kuf)
    q_ff = kuf.T @ np.linalg.solve(kuu, kuf)
    c = np.linalg.cholesky(q_ff + p.noise_std**2 * np.eye(len(p.y)))
    a = np.linalg.solve(c, q_sf.T)
    mean = a.T @ np.linalg.solve(c, p.y)
    nystrom_var = np.sum(kus * np.linalg.solve(kuu, kus), axis=0) - np.sum(a * a, axis=0)
    model = gpmpc.GpModel.from_json(
        sparse_file(p.u, m, ls, p.signal_std, p.lengthscales, p.noise_std))
    got_mean, got_var = model.predict(p.test)
    # The dense N x N solve of this reference rounds with cond(Qff + noise^2 I) as well.
    tol = p.tolerance() + 100 * len(p.y) * np.finfo(float).eps * np.linalg.cond(c) ** 2
    np.testing.assert_allclose(got_mean[:, 0], mean, rtol=0, atol=tol)
    gap = p.signal_std**2 - np.sum(kus * np.linalg.solve(kuu, kus), axis=0)
    np.testing.assert_allclose(got_var[:, 0] - gap, nystrom_var, rtol=0, atol=tol)
