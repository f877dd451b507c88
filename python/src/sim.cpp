// ZohPlant from a Python right-hand side and the closed-loop runner.
#include <pybind11/stl.h>

#include <limits>
#include <optional>

#include "common.hpp"
#include "gpmpc/sim/closed_loop.hpp"

namespace gpmpc::python {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// F(t, x, u) → ẋ of Python as ZohPlant's dynamics. As with the nominal dynamics, an exception
// is kept pending and C++ gets NaN: the closed loop then stops (its state is not finite).
ZohPlant make_plant(Index nx, Index nu, py::function rhs, double ts, int substeps) {
  auto dynamics = [nx, rhs = std::move(rhs)](double t, const VectorXd& x, const VectorXd& u,
                                             VectorXd& xdot) {
    if (!CallbackError::pending()) {
      try {
        const py::object result = rhs(t, copy_to_array(x), copy_to_array(u));
        if (read_vector_result(result, nx, "the plant's rhs(t, x, u)", xdot)) return;
      } catch (py::error_already_set& error) {
        CallbackError::store(error);
      }
    }
    xdot.setConstant(kNaN);
  };
  return ZohPlant(nx, nu, std::move(dynamics), ts, substeps);
}

// The controller of a closed loop: an LpvMpc or an NmpcController (the C++ step, its horizon
// and C), or a Python callable (k, x, window) → u.
Controller make_loop_controller(const py::object& controller, Index nu) {
  if (std::optional<Controller> lpv = lpv_loop_controller(controller)) return std::move(*lpv);
#ifdef GPMPC_PYTHON_WITH_NMPC
  if (std::optional<Controller> nmpc = nmpc_loop_controller(controller)) return std::move(*nmpc);
#endif
  if (!PyCallable_Check(controller.ptr()))
    throw py::type_error(
        "controller must be an LpvMpc, an NmpcController or a callable (k, x, reference) -> u");
  py::function step = controller;
  return Controller([step, nu](Index k, const VectorXd& x, const MatrixXd& window) {
    ControllerOutput o;
    if (CallbackError::pending()) return o;  // an empty input: rejected, the last one held
    try {
      const py::object result = step(k, copy_to_array(x), MatrixXd(window));
      o.input.resize(nu);
      if (!read_vector_result(result, nu, "the controller", o.input)) o.input.resize(0);
    } catch (py::error_already_set& error) {
      CallbackError::store(error);
      o.input.resize(0);
    }
    o.status = "python";
    return o;
  });
}

// r(k) from a Python callable k → r, or column k of an array (ny × at least N + Np + 1).
ReferenceGenerator make_reference(const py::object& reference) {
  if (PyCallable_Check(reference.ptr())) {
    py::function generator = reference;
    return [generator](Index k, Eigen::Ref<VectorXd> r) {
      if (!CallbackError::pending()) {
        try {
          const py::object result = generator(k);
          if (read_vector_result(result, r.size(), "the reference", r)) return;
        } catch (py::error_already_set& error) {
          CallbackError::store(error);
        }
      }
      r.setConstant(kNaN);
    };
  }
  MatrixXd columns = to_matrix(reference.cast<Array>(), "reference");
  return [columns = std::move(columns)](Index k, Eigen::Ref<VectorXd> r) {
    if (k >= columns.cols())
      throw std::invalid_argument("run_closed_loop: the reference array has " +
                                  std::to_string(columns.cols()) + " columns, r(" +
                                  std::to_string(k) + ") is needed");
    r = columns.col(k);
  };
}

}  // namespace

void bind_sim(py::module_& m) {
  py::class_<ZohPlant>(m, "ZohPlant", R"doc(
A continuous-time plant xdot = rhs(t, x, u) of Python under zero-order hold: step() holds u
over one sampling period ts and integrates by `substeps` classic RK4 steps.)doc")
      .def(py::init(&make_plant), py::arg("nx"), py::arg("nu"), py::arg("rhs"), py::arg("ts"),
           py::arg("substeps") = 10)
      .def(
          "step",
          [](ZohPlant& p, double t, const Array& x, const Array& u) {
            VectorXd next(p.state_dim());
            const VectorXd xv = to_vector(x, "x", p.state_dim());
            const VectorXd uv = to_vector(u, "u", p.input_dim());
            with_callbacks([&] { p.step(t, xv, uv, next); });
            return next;
          },
          py::arg("t"), py::arg("x"), py::arg("u"), "x(t + ts) from x(t) = x under u.")
      .def_property_readonly("state_dim", &ZohPlant::state_dim)
      .def_property_readonly("input_dim", &ZohPlant::input_dim)
      .def_property_readonly("sampling_period", &ZohPlant::sampling_period)
      .def_property_readonly("substeps", &ZohPlant::substeps);

  py::class_<ClosedLoopLog>(m, "ClosedLoopLog", "Trajectories of a run; column k = step k.")
      .def_readonly("sampling_period", &ClosedLoopLog::sampling_period)
      .def_readonly("time", &ClosedLoopLog::time)
      .def_readonly("states", &ClosedLoopLog::states, "x(k), nx x N.")
      .def_readonly("inputs", &ClosedLoopLog::inputs, "Applied u(k), nu x N.")
      .def_readonly("references", &ClosedLoopLog::references, "r(k), ny x N.")
      .def_readonly("final_state", &ClosedLoopLog::final_state, "x(N).")
      .def_readonly("iterations", &ClosedLoopLog::iterations)
      .def_readonly("qp_time_s", &ClosedLoopLog::qp_time_s)
      .def_readonly("simulation_time_s", &ClosedLoopLog::simulation_time_s)
      .def_readonly("total_time_s", &ClosedLoopLog::total_time_s)
      .def_readonly("ok", &ClosedLoopLog::ok)
      .def_readonly("rejected", &ClosedLoopLog::rejected)
      .def_readonly("converged", &ClosedLoopLog::converged)
      .def_readonly("status", &ClosedLoopLog::status)
      .def_readonly("completed", &ClosedLoopLog::completed);

  py::class_<ClosedLoopMetrics>(m, "ClosedLoopMetrics", "The paper's closed-loop figures.")
      .def_readonly("tracking_error_max", &ClosedLoopMetrics::tracking_error_max,
                    "max over k0 <= k < N of |r(k) - C x(k)|_inf.")
      .def_readonly("cycle_time_mean_s", &ClosedLoopMetrics::cycle_time_mean_s)
      .def_readonly("cycle_time_max_s", &ClosedLoopMetrics::cycle_time_max_s)
      .def_readonly("cycle_time_p99_s", &ClosedLoopMetrics::cycle_time_p99_s)
      .def_readonly("iterations_mean", &ClosedLoopMetrics::iterations_mean)
      .def_readonly("iterations_std", &ClosedLoopMetrics::iterations_std)
      .def_readonly("qp_time_mean_s", &ClosedLoopMetrics::qp_time_mean_s)
      .def_readonly("simulation_time_mean_s", &ClosedLoopMetrics::simulation_time_mean_s)
      .def_readonly("steps", &ClosedLoopMetrics::steps)
      .def_readonly("controller_failures", &ClosedLoopMetrics::controller_failures)
      .def_readonly("rejected_inputs", &ClosedLoopMetrics::rejected_inputs)
      .def_readonly("not_converged_steps", &ClosedLoopMetrics::not_converged_steps);

  py::class_<ClosedLoopResult>(m, "ClosedLoopResult")
      .def_readonly("log", &ClosedLoopResult::log)
      .def_readonly("metrics", &ClosedLoopResult::metrics);

  m.def(
      "run_closed_loop",
      [](ZohPlant& plant, const py::object& controller, const py::object& reference,
         const Array& x0, Index steps, Index horizon, Index k0,
         const std::optional<Array>& initial_input) {
        ClosedLoopSettings settings;
        settings.steps = steps;
        settings.horizon = horizon;
        settings.k0 = k0;
        if (initial_input) settings.initial_input = to_vector(*initial_input, "initial_input");
        const ReferenceGenerator generator = make_reference(reference);
        const Controller loop_controller = make_loop_controller(controller, plant.input_dim());
        const VectorXd x = to_vector(x0, "x0", plant.state_dim());
        try {
          return with_callbacks(
              [&] { return run_closed_loop(plant, loop_controller, generator, x, settings); });
        } catch (py::error_already_set&) {
          if (py::hasattr(controller, "reset")) controller.attr("reset")();
          throw;
        }
      },
      py::arg("plant"), py::arg("controller"), py::arg("reference"), py::arg("x0"),
      py::arg("steps"), py::arg("horizon") = 0, py::arg("k0") = 0,
      py::arg("initial_input") = py::none(), R"doc(
Runs `steps` control steps of `controller` on `plant` (a ZohPlant) from x0.

controller is an LpvMpc or an NmpcController (its C++ step runs; horizon and C are its
problem's) or a callable
(k, x, reference_window) -> u, which needs horizon=Np. reference is a callable k -> r(k)
(ny entries) or an array whose column k is r(k) (at least steps + Np + 1 columns). Inputs
that are not finite are held as in C++ (log.rejected). An exception raised by any callback
stops the run and propagates. Returns a ClosedLoopResult (log and metrics).)doc");
}

}  // namespace gpmpc::python
