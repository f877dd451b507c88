#!/usr/bin/python3
"""Van der Pol with unknown friction (the paper's 5.2) in Python: LPV-EM with f and its
Jacobian written in Python, on the settings of examples/vanderpol (docs/python.md).

Usage: vanderpol.py [--model friction.gp.json] [--steps 700]
Without --model the friction GP is fitted to 30 noisy samples drawn here; with the model file
the C++ example wrote (vanderpol --out DIR: DIR/friction.gp.json) it runs that example's LPV-EM row.
"""
import argparse
import math

import numpy as np

import gpmpc

TS, HORIZON, OMEGA = 0.02, 50, 2 * math.pi / 7


def friction(v):  # Coulomb 1, static 2.5, Stribeck velocity 0.4, smoothing 0.1, viscous 0.5
    bump = math.exp(-(v / 0.4) * (v / 0.4))
    return -(1.0 + (2.5 - 1.0) * bump) * math.tanh(v / 0.1) - 0.5 * v


def plant_rhs(t, x, u):  # (46): the plant, friction included
    p, v = x.tolist()
    return (v, (1 - p * p) * v - p + u.item(0) + friction(v))


def f(x, u):  # (48): the explicit Euler step of the nominal model
    p, v = x.tolist()
    return (p + TS * v, v + TS * ((1.0 - p * p) * v - p + u.item(0)))


def jac(x, u):  # [df/dx df/du], as rows (an array works too; tuples are the cheapest)
    p, v = x.tolist()
    return ((1.0, TS, 0.0), (TS * (-2.0 * p * v - 1.0), 1.0 + TS * (1.0 - p * p), TS))


def reference(k):
    t = TS * k
    return (1.5 * math.sin(OMEGA * t) + 0.5 * math.sin(2 * OMEGA * t),
            1.5 * OMEGA * math.cos(OMEGA * t) + OMEGA * math.cos(2 * OMEGA * t))


def fit_friction(seed=46, points=30):
    rng = np.random.default_rng(seed)
    v = np.where(np.arange(points) * 3 < points, rng.normal(0, 0.3, points), rng.uniform(-3, 3, points))
    z = np.array([friction(s) for s in v]) + rng.normal(0, 0.6, points)
    return gpmpc.fit_model(v[:, None], z, restarts=4, variance_threshold=0)


def make_controller(model):
    """The LPV-EM controller of examples/vanderpol on `model` (its objects kept alive by it)."""
    dynamics = gpmpc.NominalDynamics(2, 1, f, jac)
    system = gpmpc.GpSystem(dynamics, model, bd=[[0.0], [TS]], selection=[[0.0, 1.0, 0.0]])
    problem = gpmpc.MpcProblem(system, HORIZON).set_weights(1e4 * np.eye(2), [[0.1]])
    problem.set_variance_cost(False)
    settings = gpmpc.LpvSettings(method="exact", em_mean_gradient=True, max_iterations=10,
                                 acceleration_iterations=5, acceleration_tolerance=1e-3)
    return gpmpc.LpvMpc(problem, settings)


def run(model, steps=700):
    plant = gpmpc.ZohPlant(2, 1, plant_rhs, TS, substeps=20)
    return gpmpc.run_closed_loop(plant, make_controller(model), reference, reference(0), steps)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", help="friction model file (gpmpc.gp/1); default: fit one")
    parser.add_argument("--steps", type=int, default=700)
    args = parser.parse_args()
    model = gpmpc.load_model(args.model) if args.model else fit_friction()
    m = run(model, args.steps).metrics
    print(f"LPV-EM: max |r - x| = {m.tracking_error_max:.6g}, iterations {m.iterations_mean:.2f}, "
          f"{1e3 * m.cycle_time_mean_s:.3f} ms per input (max {1e3 * m.cycle_time_max_s:.3f})")
