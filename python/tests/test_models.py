"""GpModel from Python: fit, predict against the gpmpc CLI, save/load, from_sklearn against
scikit-learn, and the errors of bad data and malformed files."""

import json
import pickle
import subprocess
import warnings

import numpy as np
import pytest

import gpmpc
from support import cli_path, random_model_json, run_cli


def cli_predict(tmp_path, model_path, points, noise):
    csv = tmp_path / "points.csv"
    csv.write_text("\n".join(",".join(repr(float(v)) for v in p) for p in points) + "\n")
    args = ["predict", "--model", model_path, "--points", csv] + (["--noise"] if noise else [])
    out = run_cli(*args)
    return np.array(out["mean"]), np.array(out["variance"])


def test_predict_matches_the_cli_in_every_layout(tmp_path):
    rng = np.random.default_rng(1)
    path = tmp_path / "model.json"
    path.write_text(random_model_json(rng, 3, [15, 0, 7]))
    model = gpmpc.load_model(str(path))
    points = rng.uniform(-2, 2, (9, 3))
    for noise in (False, True):
        want_mean, want_var = cli_predict(tmp_path, path, points, noise)
        for layout in (np.ascontiguousarray(points), np.asfortranarray(points), points.tolist(),
                       np.repeat(points, 2, axis=1)[:, ::2]):
            mean, var = model.predict(layout, noise=noise)
            assert mean.shape == (9, 3) and var.shape == (9, 3)
            np.testing.assert_allclose(mean, want_mean, rtol=1e-14, atol=1e-15)
            np.testing.assert_allclose(var, want_var, rtol=1e-14, atol=1e-15)


def test_fit_save_load_round_trip_predicts_bitwise_the_same(tmp_path):
    rng = np.random.default_rng(2)
    w = rng.uniform(-1, 1, (60, 2))
    z = np.column_stack([np.sin(3 * w[:, 0]) * w[:, 1], np.cos(2 * w[:, 1])])
    z += 0.01 * rng.normal(size=z.shape)
    model = gpmpc.fit_model(w, z, restarts=1, seed=3, max_dictionary_size=40)
    assert (model.input_dim, model.output_dim) == (2, 2)
    assert model.output(0)["dictionary_size"] <= 40
    path = str(tmp_path / "fitted.json")
    model.save(path)
    again = gpmpc.load_model(path)
    assert again.to_json() == model.to_json()
    x = rng.uniform(-1, 1, (5, 2))
    for a, b in zip(model.predict(x), again.predict(x)):
        np.testing.assert_array_equal(a, b)
    # The CLI fits the same model from the same doubles (a CSV with round-trip digits).
    csv = tmp_path / "data.csv"
    csv.write_text("a,b,y1,y2\n" + "\n".join(",".join(repr(float(v)) for v in row)
                                            for row in np.column_stack([w, z])) + "\n")
    cli_model = tmp_path / "cli.json"
    out = subprocess.run([cli_path(), "fit", "--data", csv, "--inputs", "a,b", "--outputs",
                          "y1,y2", "-o", cli_model, "--restarts", "1", "--seed", "3",
                          "--max-dictionary", "40"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    for a, b in zip(model.predict(x), gpmpc.load_model(str(cli_model)).predict(x)):
        np.testing.assert_array_equal(a, b)


def test_fit_gives_each_output_its_own_dictionary_size():
    rng = np.random.default_rng(4)
    w = rng.uniform(-1, 1, (50, 2))
    z = np.column_stack([np.sin(3 * w[:, 0]), np.cos(2 * w[:, 1]) * w[:, 0]])
    model = gpmpc.fit_model(w, z, variance_threshold=0, dictionary_sizes=[9, 4])
    assert [model.output(i)["dictionary_size"] for i in range(2)] == [9, 4]
    with pytest.raises(ValueError, match="dictionary_sizes has 1 entries"):
        gpmpc.fit_model(w, z, dictionary_sizes=[9])


def test_fit_report_is_the_cli_json_report(tmp_path):
    rng = np.random.default_rng(5)
    w = rng.uniform(-2, 2, (120, 2))
    z = -2 * w[:, 0] ** 3 - 0.4 * w[:, 1] * np.abs(w[:, 1]) + 0.05 * rng.normal(size=120)
    csv = tmp_path / "duffing.csv"
    csv.write_text("p,v,z\n" + "\n".join(",".join(repr(float(v)) for v in row)
                                        for row in np.column_stack([w, z])) + "\n")
    for options, cli_options in (({}, []), ({"max_dictionary_size": 4}, ["--max-dictionary", "4"])):
        model, reports = gpmpc.fit_model_with_report(w, z, **options)
        assert model.to_json() == gpmpc.fit_model(w, z, **options).to_json()
        out = subprocess.run([cli_path(), "fit", "--data", csv, "--inputs", "p,v", "--outputs",
                              "z", "-o", tmp_path / "m.json", "--json"] + cli_options,
                             capture_output=True, text=True)
        assert out.returncode == 0, out.stderr
        want = json.loads(out.stdout)["outputs"][0]
        (report,) = reports
        for key in ("dictionary_size", "dictionary_stop", "rows_rmse", "held_out",
                    "reference_size", "reference_gap", "reference_std", "warning"):
            assert report[key] == want[key], key
        if options:  # cut short by the cap: the warning, on stderr too, names the sparse GP
            assert report["dictionary_stop"] == "max_size"
            assert "sparse GP on inducing points" in report["warning"]
            assert out.stderr == "gpmpc fit: warning: output 'z': " + report["warning"] + "\n"
        else:
            assert report["warning"] is None and out.stderr == ""


def test_fit_refuses_unusable_data_with_the_cpp_message():
    rng = np.random.default_rng(3)
    w = np.column_stack([rng.normal(size=20), np.full(20, 2.5)])
    with pytest.raises(ValueError, match="input column 1 is constant"):
        gpmpc.fit_model(w, rng.normal(size=20))
    with pytest.raises(ValueError, match="NaN"):
        gpmpc.fit_model(np.array([[0.0], [np.nan], [1.0]]), np.zeros(3))
    with pytest.raises(ValueError, match=r"Z must have shape \(20, any\)"):
        gpmpc.fit_model(rng.normal(size=(20, 1)), np.zeros((19, 2)))
    with pytest.raises(TypeError, match="unexpected keyword argument 'restart'"):
        gpmpc.fit_model(rng.normal(size=(20, 1)), rng.normal(size=20), restart=3)


def test_malformed_files_raise_value_error_and_missing_ones_os_error(tmp_path):
    rng = np.random.default_rng(4)
    text = random_model_json(rng, 2, [3]).replace('"lengthscales": [', '"lengthscales": [1.0, ')
    bad = tmp_path / "bad.json"
    bad.write_text(text)
    with pytest.raises(ValueError, match=r"bad.json: outputs\[0\].lengthscales: expected 2"):
        gpmpc.load_model(str(bad))
    with pytest.raises(ValueError):
        gpmpc.GpModel.from_json("{ not json")
    with pytest.raises(OSError, match="missing.json"):
        gpmpc.load_model(str(tmp_path / "missing.json"))


def test_predict_refuses_wrong_sizes_and_nan():
    model = gpmpc.GpModel.from_json(random_model_json(np.random.default_rng(5), 2, [4]))
    with pytest.raises(ValueError, match=r"X must have shape \(any, 2\), got \(3, 3\)"):
        model.predict(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="X contains NaN"):
        model.predict([[0.0, np.nan]])


try:
    from sklearn import gaussian_process as sklearn
    from sklearn.gaussian_process import kernels
except ImportError:  # the tests above run without scikit-learn, the ones below are skipped
    sklearn = None
needs_sklearn = pytest.mark.skipif(sklearn is None, reason="scikit-learn is not installed")


def fitted_regressor(rng, kernel, normalize_y, columns=1):
    x = rng.uniform(-2, 2, (25, 2))
    y = np.column_stack([np.sin(x[:, 0] + c) + 0.3 * x[:, 1] for c in range(columns)])
    y += 0.05 * rng.normal(size=y.shape)
    gpr = sklearn.GaussianProcessRegressor(kernel, normalize_y=normalize_y, random_state=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return gpr.fit(x, y if columns > 1 else y[:, 0])


@needs_sklearn
def test_from_sklearn_predicts_as_sklearn_and_as_the_import_script(tmp_path):
    rng = np.random.default_rng(6)
    k = kernels.ConstantKernel(1.0) * kernels.RBF([1.0, 1.0]) + kernels.WhiteKernel(0.01)
    regressors = [fitted_regressor(rng, k, True), fitted_regressor(rng, k, False, columns=2)]
    model = gpmpc.from_sklearn(regressors)
    assert model.output_dim == 3
    x = rng.uniform(-2, 2, (8, 2))
    mean, var = model.predict(x, noise=True)
    column = 0
    for gpr in regressors:
        m, s = gpr.predict(x, return_std=True)
        m, s = m.reshape(len(x), -1), s.reshape(len(x), -1)
        for c in range(m.shape[1]):
            np.testing.assert_allclose(mean[:, column], m[:, c], rtol=1e-9, atol=1e-9)
            # sklearn's std includes the WhiteKernel's noise (not alpha): noise=True adds both.
            alpha_var = gpr.alpha * (gpr._y_train_std[c] if np.ndim(gpr._y_train_std) else
                                     gpr._y_train_std) ** 2
            np.testing.assert_allclose(var[:, column], s[:, c] ** 2 + alpha_var, rtol=1e-8)
            column += 1
    # The same text as the import script writes from the pickle.
    pkl = tmp_path / "regressors.pkl"
    pkl.write_bytes(pickle.dumps(regressors))
    from gpmpc import _import_sklearn
    assert model.to_json() == gpmpc.GpModel.from_json(_import_sklearn.convert(str(pkl))).to_json()
    single = gpmpc.from_sklearn(regressors[0])
    assert single.output_dim == 1


@needs_sklearn
def test_from_sklearn_names_an_unsupported_kernel():
    gpr = fitted_regressor(np.random.default_rng(7), kernels.Matern(), False)
    with pytest.raises(ValueError, match="unsupported kernel Matern"):
        gpmpc.from_sklearn(gpr)
