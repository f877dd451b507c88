"""The Van der Pol example (the paper's 5.2, examples/vanderpol) from its C++ setup: the
friction data and GP, the prediction model and the MPC problem, and the settings of the C++
program's rows, so that Python runs NL-EM and NL-Taylor (gpmpc.NmpcController) and the LPV
rows (gpmpc.LpvMpc) on the very model the C++ program controls.

    s = vanderpol.Settings()
    model = vanderpol.fit_friction_model(*vanderpol.training_data(
        s.training_points, s.noise_variance, s.seed))
    problem = vanderpol.problem(vanderpol.system(model, s.sampling_period), s)
    nmpc = gpmpc.NmpcController(problem, vanderpol.nmpc_settings(s, "NL-EM"))
"""

from .. import _gpmpc

_native = getattr(getattr(_gpmpc, "examples", None), "vanderpol", None)
if _native is None:
    raise ImportError("gpmpc.examples.vanderpol needs gpmpc built with Ipopt and the examples "
                      "(GPMPC_WITH_IPOPT=ON, GPMPC_BUILD_EXAMPLES=ON; Debian: "
                      "coinor-libipopt-dev)")

Settings = _native.Settings
friction = _native.friction
plant = _native.plant
reference = _native.reference
training_data = _native.training_data
fit_friction_model = _native.fit_friction_model
system = _native.system
problem = _native.problem
nmpc_settings = _native.nmpc_settings
lpv_settings = _native.lpv_settings

__all__ = ["Settings", "friction", "plant", "reference", "training_data", "fit_friction_model",
           "system", "problem", "nmpc_settings", "lpv_settings"]
