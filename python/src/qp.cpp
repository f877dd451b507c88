// The dense dual active-set QP solver on numpy QPs, its settings and statuses.
#include <pybind11/stl.h>

#include <optional>

#include "common.hpp"
#include "gpmpc/qp/dense/solver.hpp"
#include "settings.hpp"

namespace gpmpc::python {
namespace {

SettingsFields<qp::Settings> qp_fields() {
  SettingsFields<qp::Settings> f;
  f.add("max_iterations", &qp::Settings::max_iterations, "Iteration limit.")
      .add("primal_tolerance", &qp::Settings::primal_tolerance)
      .add("dual_tolerance", &qp::Settings::dual_tolerance)
      .add("singular_tolerance", &qp::Settings::singular_tolerance)
      .add("definite_tolerance", &qp::Settings::definite_tolerance)
      .add("ignored_resets", &qp::Settings::ignored_resets)
      .add("ignored_violation_factor", &qp::Settings::ignored_violation_factor)
      .add("refinement_steps", &qp::Settings::refinement_steps)
      .add("refinement_threshold", &qp::Settings::refinement_threshold)
      .add("implicit_decoupled_bounds", &qp::Settings::implicit_decoupled_bounds);
  return f;
}

// A side of a bound vector: the array given, or ±∞ of the size it must have.
VectorXd bound_or(const std::optional<Array>& a, const char* name, Index size, double fill) {
  return a ? to_vector(*a, name, size) : VectorXd::Constant(size, fill);
}

qp::dense::Qp make_qp(const Array& h, const Array& f, const std::optional<Array>& a,
                      const std::optional<Array>& lower, const std::optional<Array>& upper,
                      const std::optional<Array>& lb, const std::optional<Array>& ub,
                      double constant) {
  qp::dense::Qp qp;
  qp.H = to_matrix(h, "H");
  const Index n = qp.H.rows();
  qp.f = to_vector(f, "f", n);
  qp.A = a ? to_matrix(*a, "A", -1, n) : MatrixXd(0, n);
  const Index m = qp.A.rows();
  qp.lower = bound_or(lower, "lower", m, -qp::infinity);
  qp.upper = bound_or(upper, "upper", m, qp::infinity);
  qp.lb = bound_or(lb, "lb", n, -qp::infinity);
  qp.ub = bound_or(ub, "ub", n, qp::infinity);
  qp.constant = constant;
  qp.validate();
  return qp;
}

}  // namespace

void bind_qp(py::module_& m) {
  py::enum_<qp::Status>(m, "QpStatus", "Exit flag of a QP solve.")
      .value("optimal", qp::Status::optimal)
      .value("infeasible", qp::Status::infeasible)
      .value("max_iterations", qp::Status::max_iterations)
      .value("not_set_up", qp::Status::not_set_up)
      .value("not_convex", qp::Status::not_convex)
      .value("invalid_data", qp::Status::invalid_data);

  py::class_<qp::Settings> settings(m, "QpSettings",
                                    "Settings of the QP solvers (docs/qp.md), keyword by keyword.");
  qp_fields().bind(settings);

  py::class_<qp::dense::Qp>(m, "DenseQp", R"doc(
min 1/2 x'Hx + f'x + constant  s.t.  lower <= A x <= upper,  lb <= x <= ub.

H is n x n symmetric positive definite, A m x n (None: no rows); a missing bound is
infinite (no bound). The arrays are copied and checked (ValueError naming the field).)doc")
      .def(py::init(&make_qp), py::arg("H"), py::arg("f"), py::arg("A") = py::none(),
           py::arg("lower") = py::none(), py::arg("upper") = py::none(), py::arg("lb") = py::none(),
           py::arg("ub") = py::none(), py::arg("constant") = 0.0)
      .def_readonly("H", &qp::dense::Qp::H)
      .def_readonly("f", &qp::dense::Qp::f)
      .def_readonly("A", &qp::dense::Qp::A)
      .def_readonly("lower", &qp::dense::Qp::lower)
      .def_readonly("upper", &qp::dense::Qp::upper)
      .def_readonly("lb", &qp::dense::Qp::lb)
      .def_readonly("ub", &qp::dense::Qp::ub)
      .def_readonly("constant", &qp::dense::Qp::constant)
      .def_property_readonly("n", &qp::dense::Qp::n)
      .def_property_readonly("m", &qp::dense::Qp::m);

  py::class_<qp::dense::Result>(m, "DenseQpResult", "A dense solve's outcome (a copy).")
      .def_readonly("status", &qp::dense::Result::status)
      .def_readonly("x", &qp::dense::Result::x, "The solution, n.")
      .def_readonly("objective", &qp::dense::Result::objective)
      .def_readonly("iterations", &qp::dense::Result::iterations)
      .def_readonly("y_bounds", &qp::dense::Result::y_bounds,
                    "Signed multipliers of lb <= x <= ub (> 0: upper side active).")
      .def_readonly("y_rows", &qp::dense::Result::y_rows,
                    "Signed multipliers of lower <= A x <= upper.");

  py::class_<qp::dense::Solver>(m, "DenseQpSolver", R"doc(
The dense dual active-set solver (Goldfarb-Idnani in DAQP's form; docs/qp.md). Set up with
a DenseQp (factorises H); update() takes new data of the same sizes; solve(warm=True)
starts from the active set of the previous solve. Solves never raise: failures are the
result's status.)doc")
      .def(py::init([](const qp::dense::Qp& qp, const std::optional<qp::Settings>& settings) {
             return std::make_unique<qp::dense::Solver>(qp, settings.value_or(qp::Settings{}));
           }),
           py::arg("qp"), py::arg("settings") = py::none())
      .def(
          "update",
          [](qp::dense::Solver& s, const qp::dense::Qp& qp, bool matrices) {
            s.update(qp, matrices ? qp::Change::all : qp::Change::vectors);
          },
          py::arg("qp"), py::arg("matrices") = true,
          "New data of the set-up sizes; matrices=False takes only f, the bounds and the "
          "constant (H and A must be unchanged).")
      .def(
          "solve",
          [](qp::dense::Solver& s, bool warm) {
            if (warm) {
              const qp::ActiveSet active = s.result().active;
              s.solve(active);
            } else {
              s.solve();
            }
            return s.result();
          },
          py::arg("warm") = false, "Solves; returns a DenseQpResult.")
      .def_property_readonly("n", &qp::dense::Solver::n)
      .def_property_readonly("m", &qp::dense::Solver::m);
}

}  // namespace gpmpc::python
