// The Ipopt NMPC reference (NL-EM, NL-Taylor): NmpcController, its settings and its result.
// Built with Ipopt only. It differentiates f in the AD scalars, so it runs on dynamics
// compiled in C++ (the example systems, gpmpc.examples); dynamics from Python callables are
// refused when the controller is built.
#include "gpmpc/mpc/nmpc.hpp"

#include <pybind11/stl.h>

#include <memory>
#include <optional>
#include <stdexcept>
#include <string>

#include "common.hpp"
#include "gpmpc/sim/nmpc_controller_adapter.hpp"
#include "settings.hpp"

namespace gpmpc::python {
namespace {

SettingsFields<NmpcSettings> nmpc_fields() {
  SettingsFields<NmpcSettings> f;
  f.add("method", &NmpcSettings::method, "NL-EM ('exact') or NL-Taylor ('taylor').")
      .add("max_iterations", &NmpcSettings::max_iterations, "Ipopt's max_iter.")
      .add("tolerance", &NmpcSettings::tolerance, "Ipopt's tol.")
      .add("max_cpu_time_s", &NmpcSettings::max_cpu_time_s, "Ipopt's max_cpu_time.")
      .add("print_level", &NmpcSettings::print_level, "Ipopt's print_level (0: silent).")
      .add("hessian", &NmpcSettings::hessian,
           "The Hessian of the Lagrangian: NmpcHessian.limited_memory or gauss_newton.")
      .add("initial_barrier", &NmpcSettings::initial_barrier,
           "Ipopt's mu_init, the barrier parameter of the first iteration (> 0).")
      .add("string_options", &NmpcSettings::string_options,
           "More Ipopt options (a dict, applied last; assign a new dict to change it).")
      .add("integer_options", &NmpcSettings::integer_options, "As string_options, integers.")
      .add("numeric_options", &NmpcSettings::numeric_options, "As string_options, floats.");
  return f;
}

// The NMPC differentiates f by running it in the AD scalar Jet2 (NominalLinearizationTpl of
// an AD scalar). f from Python has only its double version: its AD versions throw
// std::logic_error without calling Python. One linearisation in an AD scalar at the origin,
// the way the NMPC's derivatives run f, finds that out at setup, before Ipopt would meet it
// inside a solve (as a failed step). A C++ f is evaluated once more, at setup; a C++ f that
// throws a std::logic_error there is refused the same way, with its own message.
void require_automatic_derivatives(const MpcProblem& problem) {
  const NominalDynamics& f = problem.system().nominal();
  const Index nx = f.state_dim(), nu = f.input_dim();
  const VectorX<Jet> x = VectorX<Jet>::Constant(nx, Jet(0.0)),
                     u = VectorX<Jet>::Constant(nu, Jet(0.0));
  VectorX<Jet> x_next(nx);
  MatrixX<Jet> jacobian(nx, nx + nu);
  try {
    NominalLinearizationTpl<Jet>(f).linearize(x, u, x_next, jacobian);
  } catch (const std::logic_error& e) {
    throw py::value_error(
        std::string("NmpcController: the problem's nominal dynamics cannot run in the AD "
                    "scalars the NMPC differentiates with: ") +
        e.what() +
        ". The NMPC runs on dynamics compiled in C++, such as the example systems' "
        "(gpmpc.examples); dynamics written in Python work with LpvMpc");
  }
}

// An NmpcController with the buffers of arguments that are not in Eigen's layout. A step runs
// no Python code (the dynamics are C++), so it releases the GIL.
class PyNmpcController {
 public:
  PyNmpcController(const MpcProblem& problem, NmpcSettings settings) {
    require_automatic_derivatives(problem);
    nmpc_.emplace(problem, std::move(settings));
  }

  NmpcResult step(const Array& state, const Array& reference) {
    const MpcProblem& p = nmpc_->problem();
    const VectorView x = vector_view(state, "x", p.system().state_dim(), state_buffer_);
    const MatrixView r = matrix_view(reference, "reference", p.system().output_dim(), p.horizon(),
                                     reference_buffer_);
    py::gil_scoped_release unlocked;
    return nmpc_->step(x, r);
  }

  void set_initial_plan(const Array& plan) {
    const MpcProblem& p = nmpc_->problem();
    nmpc_->set_initial_plan(to_matrix(plan, "plan", p.system().input_dim(), p.horizon()));
  }

  NmpcController& controller() { return *nmpc_; }

 private:
  std::optional<NmpcController> nmpc_;
  VectorXd state_buffer_;
  MatrixXd reference_buffer_;
};

}  // namespace

std::optional<Controller> nmpc_loop_controller(py::handle controller) {
  if (!py::isinstance<PyNmpcController>(controller)) return std::nullopt;
  return make_controller(controller.cast<PyNmpcController&>().controller());
}

void bind_nmpc(py::module_& m) {
  py::enum_<NmpcHessian>(m, "NmpcHessian", "How Ipopt gets the Hessian of the Lagrangian.")
      .value("limited_memory", NmpcHessian::limited_memory,
             "Ipopt's L-BFGS approximation (the default).")
      .value("gauss_newton", NmpcHessian::gauss_newton,
             "The tracking and input terms' curvature through the sensitivities: the better "
             "choice for a least-squares tracking cost without trace terms.");

  py::enum_<NmpcStatus>(m, "NmpcStatus", "How an NMPC step ended.")
      .value("success", NmpcStatus::success)
      .value("acceptable", NmpcStatus::acceptable)
      .value("max_iterations", NmpcStatus::max_iterations)
      .value("infeasible", NmpcStatus::infeasible)
      .value("solver_failed", NmpcStatus::solver_failed)
      .value("invalid_input", NmpcStatus::invalid_input);

  py::class_<NmpcSettings> settings(m, "NmpcSettings",
                                    "Options of NmpcController (Ipopt's), keyword by keyword.");
  nmpc_fields().bind(settings);

  py::class_<NmpcResult>(m, "NmpcResult",
                         "One NMPC step's outcome (a copy: the next step does not change it).")
      .def_readonly("status", &NmpcResult::status)
      .def_readonly("solver_message", &NmpcResult::solver_message, "Ipopt's return status.")
      .def_readonly("input", &NmpcResult::input, "u(k), nu: finite and inside the input box.")
      .def_readonly("plan", &NmpcResult::plan,
                    "mu_u(0..Np-1), nu x Np (the fallback plan after a failure).")
      .def_readonly("cost", &NmpcResult::cost, "(20) of the plan.")
      .def_readonly("iterations", &NmpcResult::iterations, "Ipopt iterations.")
      .def_readonly("total_time_s", &NmpcResult::total_time_s, "Wall time of the step.")
      .def_readonly("used_fallback", &NmpcResult::used_fallback,
                    "The plan is the shifted previous plan, clipped to the input box.")
      .def_readonly("max_slack", &NmpcResult::max_slack,
                    "The largest slack of the soft state constraints (0 when hard).")
      .def_readonly("chance_level_capped", &NmpcResult::chance_level_capped)
      .def("__repr__", [](const NmpcResult& r) {
        return std::string("<gpmpc.NmpcResult: ") + to_string(r.status) + ", " +
               std::to_string(r.iterations) + " iterations, " +
               std::to_string(1e3 * r.total_time_s) + " ms>";
      });

  py::class_<PyNmpcController>(m, "NmpcController", R"doc(
The NMPC reference (22) solved by Ipopt (NL-EM, NL-Taylor) on an MpcProblem (kept alive).

Ipopt gets exact first derivatives from automatic differentiation of f, so the problem's
nominal dynamics must be compiled in C++ for the AD scalars: the example systems'
(gpmpc.examples.vanderpol.system). Dynamics from Python callables raise ValueError here.
step(x, reference) returns an NmpcResult; failures are statuses, as in C++.)doc")
      .def(py::init([](const MpcProblem& problem, const std::optional<NmpcSettings>& settings) {
             return std::make_unique<PyNmpcController>(problem, settings.value_or(NmpcSettings{}));
           }),
           py::arg("problem"), py::arg("settings") = py::none(), py::keep_alive<1, 2>())
      .def("step", &PyNmpcController::step, py::arg("x"), py::arg("reference"), R"doc(
One control step at the measured state x (nx) for the reference r(k+1..k+Np) (ny x Np,
column i-1 = r(k+i)), from the previous plan shifted by one stage. Returns the NmpcResult:
status, input, plan, iterations, cost, total_time_s, used_fallback, max_slack. A failure
(or a state or reference with NaN) is its status, with the shifted previous plan applied;
arguments of the wrong shape raise ValueError.)doc")
      .def("set_initial_plan", &PyNmpcController::set_initial_plan, py::arg("plan"),
           "The plan (nu x Np) the next step starts from, unshifted.")
      .def(
          "reset", [](PyNmpcController& c) { c.controller().reset(); },
          "Forgets the plan: the next step starts from zero, clipped to the input box.")
      .def_property_readonly(
          "problem",
          [](PyNmpcController& c) -> const MpcProblem& { return c.controller().problem(); },
          py::return_value_policy::reference_internal);
}

}  // namespace gpmpc::python
