// The stage-structured MPC QP and its two solvers (Riccati, condensing + dense), as LpvMpc
// uses them; in their own translation unit, compiled beside the dense solver's.
#include <pybind11/stl.h>

#include <memory>
#include <optional>

#include "common.hpp"
#include "gpmpc/qp/dense/stage_solver.hpp"
#include "gpmpc/qp/sparse/stage_solver.hpp"

namespace gpmpc::python {
namespace {

qp::StageSolution solve(qp::StageQpSolver& solver, bool warm) {
  if (warm) {
    const qp::ActiveSet active = solver.solution().active;
    solver.solve(active);
  } else {
    solver.solve();
  }
  return solver.solution();
}

}  // namespace

void bind_stage_qp(py::module_& m) {
  py::class_<qp::Stage> stage(m, "QpStage", R"doc(
Stage i of a StageQp: x(i+1) = A x + B u + c, the cost 1/2 x'Qx + q'x + 1/2 u'Ru + r'u + u'Sx,
the rows lower <= D x + E u <= upper and the boxes of u and x (docs/qp.md). Attributes are
copied to and from numpy arrays.)doc");
  stage.def_readwrite("A", &qp::Stage::A, "nx x nx");
  stage.def_readwrite("B", &qp::Stage::B, "nx x nu");
  stage.def_readwrite("c", &qp::Stage::c, "nx");
  stage.def_readwrite("Q", &qp::Stage::Q, "nx x nx, symmetric PSD");
  stage.def_readwrite("R", &qp::Stage::R, "nu x nu, symmetric PD");
  stage.def_readwrite("S", &qp::Stage::S, "nu x nx, or 0 x 0 for none");
  stage.def_readwrite("q", &qp::Stage::q, "nx");
  stage.def_readwrite("r", &qp::Stage::r, "nu");
  stage.def_readwrite("D", &qp::Stage::D, "nc x nx");
  stage.def_readwrite("E", &qp::Stage::E, "nc x nu");
  stage.def_readwrite("lower", &qp::Stage::lower, "nc");
  stage.def_readwrite("upper", &qp::Stage::upper, "nc");
  stage.def_readwrite("u_lower", &qp::Stage::u_lower, "nu");
  stage.def_readwrite("u_upper", &qp::Stage::u_upper, "nu");
  stage.def_readwrite("x_lower", &qp::Stage::x_lower, "nx (all -inf at stage 0)");
  stage.def_readwrite("x_upper", &qp::Stage::x_upper, "nx (all +inf at stage 0)");
  stage.def_readwrite("soft_linear", &qp::Stage::soft_linear, "nc or empty");
  stage.def_readwrite("soft_quadratic", &qp::Stage::soft_quadratic, "nc or empty");

  py::class_<qp::TerminalStage>(m, "QpTerminalStage", "The terminal stage of a StageQp.")
      .def_readwrite("Q", &qp::TerminalStage::Q)
      .def_readwrite("q", &qp::TerminalStage::q)
      .def_readwrite("D", &qp::TerminalStage::D)
      .def_readwrite("lower", &qp::TerminalStage::lower)
      .def_readwrite("upper", &qp::TerminalStage::upper)
      .def_readwrite("x_lower", &qp::TerminalStage::x_lower)
      .def_readwrite("x_upper", &qp::TerminalStage::x_upper)
      .def_readwrite("soft_linear", &qp::TerminalStage::soft_linear)
      .def_readwrite("soft_quadratic", &qp::TerminalStage::soft_quadratic);

  py::class_<qp::StageQp>(m, "StageQp", R"doc(
The stage-structured MPC QP over Np stages with the states as variables (docs/qp.md).
StageQp(nx, nu, horizon) starts with A = I and every other datum zero or unbounded; set the
data of stage(i) and terminal, then give it to a RiccatiSolver or a CondensingSolver.)doc")
      .def(py::init(&qp::StageQp::sized), py::arg("nx"), py::arg("nu"), py::arg("horizon"))
      .def_readonly("nx", &qp::StageQp::nx)
      .def_readonly("nu", &qp::StageQp::nu)
      .def_readwrite("x0", &qp::StageQp::x0, "The given initial state, nx.")
      .def_property_readonly("horizon", &qp::StageQp::horizon, "Np")
      .def(
          "stage",
          [](qp::StageQp& p, Index i) -> qp::Stage& {
            if (i < 0 || i >= p.horizon())
              throw py::index_error("stage " + std::to_string(i) + " of a horizon of " +
                                    std::to_string(p.horizon()));
            return p.stages[std::size_t(i)];
          },
          py::arg("i"), py::return_value_policy::reference_internal,
          "Stage i (0 <= i < Np), by reference.")
      .def_readwrite("terminal", &qp::StageQp::terminal, "The terminal stage, by reference.")
      .def("validate", &qp::StageQp::validate,
           "Raises ValueError naming the stage and field of the first problem.");

  py::class_<qp::StageSolution>(m, "StageQpSolution", "A stage solve's outcome (a copy).")
      .def_readonly("status", &qp::StageSolution::status)
      .def_readonly("u", &qp::StageSolution::u, "The inputs u(0..Np-1) stacked, Np nu.")
      .def_readonly("x", &qp::StageSolution::x, "The states x(0..Np), nx x (Np + 1).")
      .def_readonly("objective", &qp::StageSolution::objective)
      .def_readonly("iterations", &qp::StageSolution::iterations)
      .def_readonly("slack", &qp::StageSolution::slack, "Slacks of the soft rows.")
      .def_readonly("max_slack", &qp::StageSolution::max_slack);

  py::class_<qp::StageQpSolver>(m, "StageQpSolver", R"doc(
A solver of StageQp (RiccatiSolver or CondensingSolver: the same calls, the same solution).
setup() validates (ValueError) and sizes; update() takes data of the same structure; solve()
never raises: failures are the solution's status.)doc")
      .def(
          "setup",
          [](qp::StageQpSolver& s, const qp::StageQp& qp,
             const std::optional<qp::Settings>& settings) {
            s.setup(qp, settings.value_or(qp::Settings{}));
          },
          py::arg("qp"), py::arg("settings") = py::none())
      .def(
          "update",
          [](qp::StageQpSolver& s, const qp::StageQp& qp, bool matrices) {
            s.update(qp, matrices ? qp::Change::all : qp::Change::vectors);
          },
          py::arg("qp"), py::arg("matrices") = true,
          "New data of the set-up structure; matrices=False takes only the vectors.")
      .def("solve", &solve, py::arg("warm") = false,
           "Solves (warm=True: from the previous active set); returns a StageQpSolution.");
  py::class_<qp::RiccatiSolver, qp::StageQpSolver>(
      m, "RiccatiSolver", "The dual active set on the stage form by Riccati recursions.")
      .def(py::init<>());
  py::class_<qp::CondensingSolver, qp::StageQpSolver>(m, "CondensingSolver",
                                                      "Condensing, then the dense dual active set.")
      .def(py::init<>());
}

}  // namespace gpmpc::python
