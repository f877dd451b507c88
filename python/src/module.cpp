// The module gpmpc._gpmpc: every component, bound in its own translation unit.
#include "common.hpp"
#include "gpmpc/version.hpp"

PYBIND11_MODULE(_gpmpc, m) {
  using namespace gpmpc::python;
  m.doc() = "gpmpc's C++ core (import gpmpc, not this module).";
  m.attr("__version__") = gpmpc::version;
  bind_models(m);
  bind_moments(m);
  bind_qp(m);
  bind_stage_qp(m);
  bind_dynamics(m);
  bind_mpc(m);
  bind_sim(m);
#ifdef GPMPC_PYTHON_WITH_NMPC
  bind_nmpc(m);
  bind_examples(m);
#endif
}
