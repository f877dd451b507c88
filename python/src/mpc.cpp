// LpvMpc (Algorithm 1), its settings and its result.
#include <pybind11/stl.h>

#include <memory>
#include <optional>

#include "common.hpp"
#include "gpmpc/mpc/lpv_mpc.hpp"
#include "gpmpc/sim/lpv_mpc_adapter.hpp"
#include "settings.hpp"

namespace gpmpc::python {
namespace {

// The fields of LpvSettings as attributes and keywords (the clock stays the steady clock:
// a Python clock would run inside the step's timers).
SettingsFields<LpvSettings> lpv_fields() {
  SettingsFields<LpvSettings> f;
  f.add("method", &LpvSettings::method, "LPV-EM ('exact') or LPV-Taylor ('taylor').")
      .add("scheduling_tolerance", &LpvSettings::scheduling_tolerance,
           "eps_p: stop when the scheduling changes by less (29).")
      .add("max_iterations", &LpvSettings::max_iterations, "nloop: QPs per control step.")
      .add("acceleration_iterations", &LpvSettings::acceleration_iterations,
           "nacc: early iterations that may schedule on the QP's states (31).")
      .add("acceleration_tolerance", &LpvSettings::acceleration_tolerance, "eps_acc of (32).")
      .add("em_mean_gradient", &LpvSettings::em_mean_gradient,
           "LPV-EM: the exact mean's gradient in A(p) (Newton on the mean dynamics).")
      .add("line_search_trials", &LpvSettings::line_search_trials,
           "Step lengths 1, 1/2, ... tried before an iteration is rejected (0: none).")
      .add("constraint_penalty", &LpvSettings::constraint_penalty,
           "rho of the merit's l1 penalty on the tightened constraints.")
      .add("cold_start", &LpvSettings::cold_start, "The start of a step without a plan.")
      .add("cold_start_iterations", &LpvSettings::cold_start_iterations,
           "A step without a plan to shift runs up to max(max_iterations, this) QPs.")
      .add("time_budget_s", &LpvSettings::time_budget_s,
           "A control step's time budget in seconds (inf: none).")
      .add("qp", &LpvSettings::qp, "Settings of the QP solver (a QpSettings, by reference).");
  return f;
}

// An LpvMpc with the problem it refers to, and the buffers of arguments that are not in
// Eigen's layout. A step whose callback raised resets the controller (its next step starts
// as a first one) before the exception reaches Python.
class PyLpvMpc {
 public:
  PyLpvMpc(const MpcProblem& problem, LpvSettings settings) {
    with_callbacks([&] { lpv_.emplace(problem, std::move(settings)); });
  }

  LpvResult step(const Array& state, const Array& reference) {
    const MpcProblem& p = lpv_->problem();
    const VectorView x = vector_view(state, "x", p.system().state_dim(), state_buffer_);
    const MatrixView r = matrix_view(reference, "reference", p.system().output_dim(), p.horizon(),
                                     reference_buffer_);
    try {
      return with_callbacks([&]() -> const LpvResult& { return lpv_->step(x, r); });
    } catch (py::error_already_set&) {
      lpv_->reset();
      throw;
    }
  }

  LpvMpc& controller() { return *lpv_; }

 private:
  std::optional<LpvMpc> lpv_;
  VectorXd state_buffer_;
  MatrixXd reference_buffer_;
};

py::dict trajectory_dict(const Trajectory& t) {
  const Index n = t.horizon(), nx = Index(t.state_mean.front().size()),
              nu = t.input_mean.empty() ? 0 : Index(t.input_mean.front().size());
  py::array_t<double> mean({n + 1, nx}), cov({n + 1, nx, nx}), input({n, nu});
  auto m = mean.mutable_unchecked<2>();
  auto c = cov.mutable_unchecked<3>();
  auto u = input.mutable_unchecked<2>();
  for (Index i = 0; i <= n; ++i)
    for (Index a = 0; a < nx; ++a) {
      m(i, a) = t.state_mean[std::size_t(i)][a];
      for (Index b = 0; b < nx; ++b) c(i, a, b) = t.state_cov[std::size_t(i)](a, b);
    }
  for (Index i = 0; i < n; ++i)
    for (Index a = 0; a < nu; ++a) u(i, a) = t.input_mean[std::size_t(i)][a];
  py::dict d;
  d["state_mean"] = mean;
  d["state_cov"] = cov;
  d["input_mean"] = input;
  d["status"] = std::string(to_string(t.status));
  return d;
}

}  // namespace

std::optional<Controller> lpv_loop_controller(py::handle controller) {
  if (!py::isinstance<PyLpvMpc>(controller)) return std::nullopt;
  return make_controller(controller.cast<PyLpvMpc&>().controller());
}

void bind_mpc(py::module_& m) {
  py::enum_<ColdStart>(m, "ColdStart", "How a control step without a plan starts.")
      .value("rest", ColdStart::rest, "The linearisation at rest, (28).")
      .value("nominal_plan", ColdStart::nominal_plan,
             "The plan of the nominal model's LTI-MPC, when its merit is lower.");

  py::enum_<LpvStatus>(m, "LpvStatus", "How a control step of Algorithm 1 ended.")
      .value("converged", LpvStatus::converged)
      .value("not_converged", LpvStatus::not_converged)
      .value("qp_failed", LpvStatus::qp_failed)
      .value("propagation_failed", LpvStatus::propagation_failed)
      .value("invalid_input", LpvStatus::invalid_input)
      .value("deadline", LpvStatus::deadline);

  py::class_<LpvSettings> settings(m, "LpvSettings",
                                   "Options of Algorithm 1 (docs/mpc.md), keyword by keyword.");
  lpv_fields().bind(settings);

  py::class_<LpvResult>(m, "LpvResult",
                        "One control step's outcome (a copy: the next step does not change it).")
      .def_readonly("status", &LpvResult::status)
      .def_readonly("qp_status", &LpvResult::qp_status, "Of the last QP solved.")
      .def_readonly("input", &LpvResult::input, "u(k), nu: finite and inside the input box.")
      .def_readonly("plan", &LpvResult::plan, "mu_u(0..Np-1), nu x Np.")
      .def_readonly("iterations", &LpvResult::iterations, "QPs solved in this step.")
      .def_readonly("scheduling_difference", &LpvResult::scheduling_difference)
      .def_readonly("accelerated", &LpvResult::accelerated)
      .def_readonly("step_length", &LpvResult::step_length)
      .def_readonly("merit", &LpvResult::merit)
      .def_readonly("nominal_start", &LpvResult::nominal_start)
      .def_readonly("max_slack", &LpvResult::max_slack)
      .def_readonly("inaccurate_stages", &LpvResult::inaccurate_stages)
      .def_readonly("chance_level_capped", &LpvResult::chance_level_capped)
      .def_readonly("qp_time_s", &LpvResult::qp_time_s)
      .def_readonly("simulation_time_s", &LpvResult::simulation_time_s)
      .def_readonly("total_time_s", &LpvResult::total_time_s)
      .def("__repr__", [](const LpvResult& r) {
        return std::string("<gpmpc.LpvResult: ") + to_string(r.status) + ", " +
               std::to_string(r.iterations) + " iterations, " +
               std::to_string(1e3 * r.total_time_s) + " ms>";
      });

  py::class_<PyLpvMpc>(m, "LpvMpc", R"doc(
Iterated LPV-MPC, the paper's Algorithm 1, on an MpcProblem (kept alive).

step(x, reference) runs one control step at the measured state x (nx) for the reference
r(k+1..k+Np) (ny x Np) and returns an LpvResult. Failures are statuses, as in C++; an
exception raised by a Python callback of the dynamics propagates, after which the controller
is reset (its next step starts without a plan).)doc")
      .def(py::init([](const MpcProblem& problem, const std::optional<LpvSettings>& settings) {
             return std::make_unique<PyLpvMpc>(problem, settings.value_or(LpvSettings{}));
           }),
           py::arg("problem"), py::arg("settings") = py::none(), py::keep_alive<1, 2>())
      .def("step", &PyLpvMpc::step, py::arg("x"), py::arg("reference"), R"doc(
One control step at the measured state x (nx) for the reference r(k+1..k+Np) (ny x Np,
column i-1 = r(k+i)). Returns the LpvResult: input, plan, iterations, status and the times
(qp_time_s, simulation_time_s, total_time_s). A failure is its status (the input is still
finite and in the box); an exception of a Python callback propagates and resets the
controller; arguments of the wrong shape raise ValueError.)doc")
      .def(
          "reset", [](PyLpvMpc& l) { l.controller().reset(); },
          "Forgets the plan and the input applied last: the next step starts from (28), its "
          "first move not rate-limited.")
      .def(
          "set_previous_input",
          [](PyLpvMpc& l, const Array& u) {
            l.controller().set_previous_input(
                to_vector(u, "u", l.controller().problem().system().input_dim()));
          },
          py::arg("u"), "The input u(k-1) applied last, for the next first move's rate limit.")
      .def(
          "set_plan",
          [](PyLpvMpc& l, const Array& plan) {
            const MpcProblem& p = l.controller().problem();
            l.controller().set_plan(to_matrix(plan, "plan", p.system().input_dim(), p.horizon()));
          },
          py::arg("plan"), "The plan (nu x Np) the next step starts from, unshifted.")
      .def(
          "prediction", [](PyLpvMpc& l) { return trajectory_dict(l.controller().prediction()); },
          "The propagated prediction (12) of the last applied plan: a dict of state_mean "
          "(Np+1 x nx), state_cov (Np+1 x nx x nx), input_mean (Np x nu) and status.")
      .def_property_readonly(
          "settings", [](PyLpvMpc& l) { return l.controller().settings(); },
          "A copy of the settings in use.");
}

}  // namespace gpmpc::python
