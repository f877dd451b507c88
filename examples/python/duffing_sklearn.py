#!/usr/bin/python3
"""A Duffing oscillator p' = v, v' = -p + u + g(p, v) whose residual g = -2p^3 - 0.4 v|v| the
nominal model lacks, learned from 200 noisy samples by (a) scikit-learn (ConstantKernel *
RBF(ARD) + WhiteKernel, normalize_y), imported with from_sklearn: a model with cond(K) near
1e10, and (b) gpmpc.fit_model's defaults. LPV-EM and LPV-Taylor with an input box and a soft
speed limit track p = sin(0.8 t) for 300 steps; the last row has no GP. First, the exact
moments of (a) at small input covariances against the point variance and Taylor.

Usage: duffing_sklearn.py (PYTHONPATH must reach the package: docs/python.md; scikit-learn is
Debian's python3-sklearn, for /usr/bin/python3).
"""
import numpy as np

import gpmpc
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import ConstantKernel, RBF, WhiteKernel

def g(p, v):
    return -2 * p**3 - 0.4 * v * np.abs(v)

rng = np.random.default_rng(3)
X = rng.uniform(-1.5, 1.5, size=(200, 2))
y = g(X[:, 0], X[:, 1]) + 0.05 * rng.standard_normal(200)
k = ConstantKernel(1.0, (1e-3, 1e6)) * RBF([1.0, 1.0], (1e-2, 1e4)) + WhiteKernel(1e-2, (1e-10, 1e1))
sk = GaussianProcessRegressor(k, normalize_y=True, n_restarts_optimizer=2, random_state=0).fit(X, y)
imported = gpmpc.from_sklearn(sk)
fitted = gpmpc.fit_model(X, y)
for name, model in (("sklearn import", imported), ("fit_model default", fitted)):
    o = model.output(0)
    print(f"{name}: signal_std {o['signal_std']:.4g}, noise_std {o['noise_std']:.4g}, "
          f"dictionary {o['dictionary_size']}, cond(K) {o['gram_condition']:.3g}")
mu = np.array([0.3, -0.2])
ev = gpmpc.MomentEvaluator(imported, noise=False)
_, pv = imported.predict(mu[None, :])
print(f"sklearn import at mu = {mu}: point variance {pv[0, 0]:.6e}")
for s in [1e-12, 1e-6, 1e-4, 9e-4, 1e-2]:
    r = ev.evaluate("exact", mu, s * np.eye(2))
    t = ev.evaluate("taylor", mu, s * np.eye(2))
    print(f"  Sigma = {s:.0e} I: exact {r.cov[0, 0]:.6e} (bound {r.variance_error_bound[0]:.2e}, "
          f"{r.status.name}), Taylor {t.cov[0, 0]:.6e}")

ts = 0.05
def f(x, u):
    return np.array([x[0] + ts * x[1], x[1] + ts * (-x[0] + u[0])])
def rhs(t, x, u):
    return np.array([x[1], -x[0] + u[0] + g(x[0], x[1])])
rows = [("LPV-EM, sklearn import", imported, "exact"), ("LPV-Taylor, sklearn import", imported, "taylor"),
        ("LPV-EM, fit_model default", fitted, "exact"), ("LPV-EM, no GP", None, "exact")]
K0 = 20  # the tracking error is taken after the first second's transient
print("| controller | process noise std | not converged | failures | steps with inaccurate stages "
      "| max error, k >= 20 | ms per step |")
print("|---|---|---|---|---|---|---|")
for (name, model, method), noise in [(row, n) for n in (0.0, 0.01) for row in rows]:
    dyn = gpmpc.NominalDynamics(2, 1, f)
    if model is None:
        system = gpmpc.GpSystem(dyn)
    else:
        system = gpmpc.GpSystem(dyn, model, bd=np.array([[0.0], [ts]]),
                                selection=np.array([[1.0, 0, 0], [0, 1.0, 0]]))
    system.set_output_matrix(np.array([[1.0, 0.0]]))
    system.set_process_noise(np.diag([0.0, noise**2]))
    problem = gpmpc.MpcProblem(system, 25).set_weights(np.array([[100.0]]), np.array([[0.01]]))
    problem.set_input_constraints(gpmpc.Polytope.box(np.array([-4.0]), np.array([4.0])), 0.95)
    problem.set_state_constraints(gpmpc.Polytope.box(np.array([-1e3, -1.2]), np.array([1e3, 1.2])),
                                  0.9, soft=(100.0, 1000.0))
    lpv = gpmpc.LpvMpc(problem, gpmpc.LpvSettings(method=method))
    plant = gpmpc.ZohPlant(2, 1, rhs, ts, substeps=10)
    x = np.zeros(2)
    not_conv = fails = inacc_steps = 0
    err = 0.0
    times = []
    for kk in range(300):
        ref = np.array([[np.sin(0.8 * ts * (kk + i + 1)) for i in range(25)]])
        r = lpv.step(x, ref)
        times.append(r.total_time_s)
        if r.status != gpmpc.LpvStatus.converged:
            not_conv += 1
        if r.status not in (gpmpc.LpvStatus.converged, gpmpc.LpvStatus.not_converged):
            fails += 1
        if r.inaccurate_stages > 0:
            inacc_steps += 1
        x = plant.step(ts * kk, x, r.input)
        if kk + 1 >= K0:
            err = max(err, abs(x[0] - np.sin(0.8 * ts * (kk + 1))))
    print(f"| {name} | {noise} | {not_conv} of 300 | {fails} | {inacc_steps} | {err:.4g} | "
          f"{1e3 * np.mean(times):.3f} |")
