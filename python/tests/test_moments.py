"""MomentEvaluator against the gpmpc CLI (`gpmpc moments`) on random models, every method,
with and without noise; layouts, statuses and bad sizes."""

import numpy as np
import pytest

import gpmpc
from support import numbers, random_model_json, random_psd, run_cli

METHODS = ["exact", "taylor", "mean"]


def cli_moments(path, mean, cov, method, noise):
    args = ["moments", "--model", path, "--mean", numbers(mean), "--cov", numbers(cov),
            "--method", method] + (["--noise"] if noise else [])
    return run_cli(*args)


@pytest.mark.parametrize("seed", range(6))
def test_moments_match_the_cli_on_random_models(tmp_path, seed):
    rng = np.random.default_rng(seed)
    dim, nz = 1 + seed % 3, 1 + (seed // 2) % 3
    text = random_model_json(rng, dim, rng.integers(0, 25, nz))
    path = tmp_path / "model.json"
    path.write_text(text)
    model = gpmpc.load_model(str(path))
    mean = rng.uniform(-1.5, 1.5, dim)
    cov = random_psd(rng, dim, 0.4)
    for noise in (False, True):
        evaluator = gpmpc.MomentEvaluator(model, noise=noise)
        for method in METHODS:
            got = evaluator.evaluate(method, mean, cov)
            want = cli_moments(path, mean, cov, method, noise)
            assert got.status == gpmpc.MomentStatus.success
            # The same C++ evaluation on the same doubles: equal to rounding of the layout.
            scale = 1 + np.abs(want["cov"]).max()
            np.testing.assert_allclose(got.mean, want["mean"], rtol=0, atol=1e-13 * scale)
            np.testing.assert_allclose(got.cov, want["cov"], rtol=0, atol=1e-13 * scale)
            np.testing.assert_allclose(got.cross_cov, want["cross_cov"], rtol=0,
                                       atol=1e-13 * scale)
            assert got.mean.shape == (nz,) and got.cov.shape == (nz, nz)
            assert got.cross_cov.shape == (dim, nz)


def test_every_layout_of_the_arguments_gives_the_same_moments():
    # (A transposed covariance would not show: the evaluator symmetrises; the layouts of
    # non-symmetric matrices are checked by predict and LpvMpc.step.)
    rng = np.random.default_rng(7)
    model = gpmpc.GpModel.from_json(random_model_json(rng, 3, [12, 5]))
    cov = random_psd(rng, 3, 0.5) + np.diag([0.1, 0.0, 0.2])
    mean = np.array([0.1, -0.2, 0.3])
    evaluator = gpmpc.MomentEvaluator(model)
    c_order = evaluator.evaluate("exact", mean, np.ascontiguousarray(cov))
    f_order = evaluator.evaluate("exact", mean, np.asfortranarray(cov))
    strided = evaluator.evaluate("exact", np.repeat(mean, 2)[::2], cov.tolist())
    for other in (f_order, strided):
        np.testing.assert_array_equal(c_order.mean, other.mean)
        np.testing.assert_array_equal(c_order.cov, other.cov)
        np.testing.assert_array_equal(c_order.cross_cov, other.cross_cov)


def test_out_reuses_the_result_and_methods_convert_from_strings():
    rng = np.random.default_rng(8)
    model = gpmpc.GpModel.from_json(random_model_json(rng, 2, [6]))
    evaluator = gpmpc.MomentEvaluator(model)
    out = evaluator.make_result()
    first = evaluator.evaluate(gpmpc.MomentMethod.taylor, [0.1, 0.2], np.eye(2) * 0.1, out=out)
    assert first is out
    view = out.mean
    evaluator.evaluate("taylor", [0.3, 0.2], np.eye(2) * 0.1, out=out)
    assert view[0] == out.mean[0]  # the arrays view the result's storage
    with pytest.raises(ValueError, match="unknown moment method 'simpson'"):
        evaluator.evaluate("simpson", [0.1, 0.2], np.eye(2))


def test_rejected_inputs_are_statuses_with_zeroed_moments():
    rng = np.random.default_rng(9)
    model = gpmpc.GpModel.from_json(random_model_json(rng, 2, [6, 3]))
    evaluator = gpmpc.MomentEvaluator(model)
    cases = {
        gpmpc.MomentStatus.input_not_finite: ([np.nan, 0.0], np.eye(2)),
        gpmpc.MomentStatus.covariance_not_symmetric: ([0.0, 0.0], [[1.0, 0.5], [0.0, 1.0]]),
        gpmpc.MomentStatus.covariance_not_psd: ([0.0, 0.0], [[1.0, 0.0], [0.0, -1.0]]),
    }
    for status, (mean, cov) in cases.items():
        r = evaluator.evaluate("exact", mean, cov)
        assert r.status == status
        assert not r.mean.any() and not r.cov.any() and not r.cross_cov.any()


def test_wrong_sizes_raise_value_error():
    rng = np.random.default_rng(10)
    evaluator = gpmpc.MomentEvaluator(gpmpc.GpModel.from_json(random_model_json(rng, 2, [4])))
    with pytest.raises(ValueError, match=r"mean must have 2 entries, got shape \(3,\)"):
        evaluator.evaluate("exact", [0.0, 0.0, 0.0], np.eye(2))
    with pytest.raises(ValueError, match=r"cov must have shape \(2, 2\), got \(3, 3\)"):
        evaluator.evaluate("exact", [0.0, 0.0], np.eye(3))
    with pytest.raises(ValueError, match="cov must be a 2-D array"):
        evaluator.evaluate("exact", [0.0, 0.0], np.zeros(4))


def test_sklearn_import_of_an_ill_conditioned_model_keeps_its_moments():
    """A scikit-learn fit with normalize_y on dense data with a small noise (cond(K) ~ 1e10):
    the exact variance tends to the point variance as Sigma -> 0, agrees with sampling of the
    model's own predictive at a moderate Sigma, and is flagged where it is not resolved."""
    sklearn = pytest.importorskip("sklearn")  # noqa: F841
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

    rng = np.random.default_rng(3)
    x = rng.uniform(-1.5, 1.5, size=(200, 2))
    y = -2 * x[:, 0] ** 3 - 0.4 * x[:, 1] * np.abs(x[:, 1]) + 0.01 * rng.standard_normal(200)
    kernel = ConstantKernel(1.0, (1e-3, 1e6)) * RBF([1.0, 1.0], (1e-2, 1e4)) + WhiteKernel(
        1e-2, (1e-10, 1e1))
    gp = GaussianProcessRegressor(kernel, normalize_y=True, random_state=0).fit(x, y)
    model = gpmpc.from_sklearn(gp)
    assert model.output(0)["gram_condition"] > 1e8  # the case this test is about
    ev = gpmpc.MomentEvaluator(model, noise=False)
    mu = np.array([0.3, -0.2])
    _, point = model.predict(mu[None, :])
    tiny = ev.evaluate("exact", mu, 1e-12 * np.eye(2))
    assert tiny.status == gpmpc.MomentStatus.success
    assert abs(tiny.cov[0, 0] - point[0, 0]) <= 1e-4 * point[0, 0]
    # At Sigma = 1e-4 I: E[var(w)] + Var[mean(w)] by sampling w (the variance varies little,
    # the mean's variance dominates). 5 standard errors of the sample variance.
    sigma = 1e-4 * np.eye(2)
    moments = ev.evaluate("exact", mu, sigma)
    assert moments.status == gpmpc.MomentStatus.success
    w = rng.multivariate_normal(mu, sigma, size=20000)
    mean, var = model.predict(w)
    total = var[:, 0].mean() + mean[:, 0].var(ddof=1)
    se = np.sqrt(2.0 / len(w)) * mean[:, 0].var(ddof=1) + var[:, 0].std() / np.sqrt(len(w))
    assert abs(moments.cov[0, 0] - total) <= 5 * se
